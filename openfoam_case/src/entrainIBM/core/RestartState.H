/*---------------------------------------------------------------------------*\
Class
    entrain::RestartState

Description
    What the library carries from one time step to the next and what a
    resumed run needs to continue exactly as if it had not stopped: the step
    count, the last step's length (the first corrector's extrapolation ratio
    dt(n+1)/dt(n)), every sphere's state of the last step (STATES(n):
    a resumed set is rebuilt at those positions first, so that its
    sharers, stencils and hand-overs follow STATES(n+1) as they would have), the velocity of the local cells at the start of the last
    step (that extrapolation's u(n-1)), every sphere's solid momentum at the
    end of the last step (the force's d/dt of the interior momentum) and the
    Lagrangian forcing kept at the markers of each local sphere.

    One file per rank, <time>/uniform/entrainIBM.state (processorN/ in a
    decomposed case), written when OpenFOAM writes that time and read when a
    run starts from it (docs/reliability.md, "Resume"). The layout: the
    8-byte magic "ENTRIBM1", then little-endian int64 counts and float64
    values in the order of the members below; read() refuses a file of
    another magic, a short or a long one with std::runtime_error.

SourceFiles
    RestartState.C
\*---------------------------------------------------------------------------*/
#ifndef entrain_RestartState_H
#define entrain_RestartState_H

#include "Vec3.H"
#include "../wire/WireFormat.H"

#include <cstdint>
#include <string>
#include <vector>

namespace entrain
{

struct RestartState
{
    std::int64_t step = 0;
    double previousDt = 0;
    double time = 0;                        // the fluid's clock at the end of step (exact: a
                                            // time directory's name has 12 digits)
    std::vector<wire::ParticleState> states; // every sphere, STATES(step)
    std::vector<Vec3> previousU;            // local cells
    std::vector<Vec3> previousLinear;       // every sphere (per unit density)
    std::vector<Vec3> previousAngular;
    std::vector<std::int64_t> localSphere;  // global index of each local sphere
    std::vector<std::vector<Vec3>> forcing; // its markers' forcing (m/s^2)

    //- Write to path (a temporary file beside it, then rename); throws
    //  std::runtime_error naming the path when it cannot
    void write(const std::string& path) const;

    //- Read what write() wrote; throws std::runtime_error ("path: reason")
    static RestartState read(const std::string& path);
};

bool operator==(const RestartState& a, const RestartState& b);

} // namespace entrain

#endif
