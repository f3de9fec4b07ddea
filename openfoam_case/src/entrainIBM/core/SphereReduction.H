/*---------------------------------------------------------------------------*\
Class
    entrain::SphereReduction

Description
    The communication SphereSet needs, and nothing else: a point-to-point
    exchange of double buffers with a few neighbour ranks (the ranks that
    share a sphere with this one), and an element-wise sum of one array over
    all ranks (per-sphere force, torque and momentum, once per step). The
    OpenFOAM shim implements it with non-blocking Pstream messages and
    reduce; the unit tests with stand-in ranks (threads in one process);
    SerialReduction is the one-rank case.

SourceFiles
    SphereReduction.H (header only)
\*---------------------------------------------------------------------------*/
#ifndef entrain_SphereReduction_H
#define entrain_SphereReduction_H

#include <stdexcept>
#include <vector>

namespace entrain
{

class SphereReduction
{
public:
    virtual ~SphereReduction() {}

    virtual int rank() const = 0;
    virtual int ranks() const = 0;

    //- Send send[i] to rank neighbours[i] and receive recv[i] from it, for
    //  every i. recv[i] comes sized by the caller to the length expected
    //  (both sides know it); a different length is an error. Only the ranks
    //  named take part: a rank with no neighbours returns at once.
    virtual void exchange
    (
        const std::vector<int>& neighbours,
        const std::vector<std::vector<double>>& send,
        std::vector<std::vector<double>>& recv
    ) = 0;

    //- values[i] = sum over all ranks of values[i]; every rank gets the
    //  same bits. Collective: every rank calls it with the same length.
    virtual void sumAll(std::vector<double>& values) = 0;
};


//- One rank: nothing to exchange, the sum is the value
class SerialReduction
:
    public SphereReduction
{
public:
    int rank() const { return 0; }
    int ranks() const { return 1; }

    void exchange
    (
        const std::vector<int>& neighbours,
        const std::vector<std::vector<double>>&,
        std::vector<std::vector<double>>&
    )
    {
        if (!neighbours.empty())
        {
            throw std::logic_error("SerialReduction: one rank has no neighbours");
        }
    }

    void sumAll(std::vector<double>&) {}
};

} // namespace entrain

#endif
