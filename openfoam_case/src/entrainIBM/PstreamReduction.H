/*---------------------------------------------------------------------------*\
  entrain: particle-resolved sediment transport
-------------------------------------------------------------------------------
Class
    entrain::PstreamReduction

Description
    SphereReduction (core/SphereReduction.H) over OpenFOAM's Pstream:
    non-blocking point-to-point messages (UOPstream::write /
    UIPstream::read, waited for before returning) with the neighbour ranks
    named, and the sum of one array over all ranks (gathered to the master,
    scattered back, so that every rank holds the same bits). Both add their
    wall time to PhaseTimes::reduce. The entrainIBM shim's part of the
    parallel algorithm; the unit tests use stand-in ranks instead.

SourceFiles
    PstreamReduction.H (header only)

\*---------------------------------------------------------------------------*/

#ifndef entrain_PstreamReduction_H
#define entrain_PstreamReduction_H

#include "Pstream.H"
#include "UIPstream.H"
#include "UOPstream.H"
#include "ops.H"

#include "core/PhaseTimes.H"
#include "core/SphereReduction.H"

#include <algorithm>
#include <vector>

namespace entrain
{

// Message tag of the spheres' point-to-point exchanges (apart from
// OpenFOAM's own)
static const int sphereTag = 4711;

class PstreamReduction
:
    public SphereReduction
{
    PhaseTimes& times_;

public:
    explicit PstreamReduction(PhaseTimes& times) : times_(times) {}

    int rank() const { return Foam::Pstream::myProcNo(); }
    int ranks() const { return Foam::Pstream::nProcs(); }

    void exchange
    (
        const std::vector<int>& neighbours,
        const std::vector<std::vector<double>>& send,
        std::vector<std::vector<double>>& recv
    )
    {
        using namespace Foam;
        if (neighbours.empty()) return;
        PhaseTimes::Scope timer(times_, PhaseTimes::reduce);
        const label start = UPstream::nRequests();
        for (std::size_t i = 0; i < neighbours.size(); ++i)
        {
            if (recv[i].empty()) continue;     // both sides know the sizes
            UIPstream::read
            (
                UPstream::commsTypes::nonBlocking, neighbours[i],
                reinterpret_cast<char*>(recv[i].data()),
                recv[i].size()*sizeof(double), sphereTag
            );
        }
        for (std::size_t i = 0; i < neighbours.size(); ++i)
        {
            if (send[i].empty()) continue;
            UOPstream::write
            (
                UPstream::commsTypes::nonBlocking, neighbours[i],
                reinterpret_cast<const char*>(send[i].data()),
                send[i].size()*sizeof(double), sphereTag
            );
        }
        UPstream::waitRequests(start);
    }

    void sumAll(std::vector<double>& values)
    {
        using namespace Foam;
        if (!Pstream::parRun()) return;
        PhaseTimes::Scope timer(times_, PhaseTimes::reduce);
        List<scalar> list(values.size());
        std::copy(values.begin(), values.end(), list.begin());
        Pstream::listCombineGather(list, plusEqOp<scalar>());
        Pstream::listCombineScatter(list);
        std::copy(list.begin(), list.end(), values.begin());
    }
};

} // namespace entrain

#endif
