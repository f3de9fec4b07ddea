/*---------------------------------------------------------------------------*\
Class
    entrain::SphereSet

Description
    The spheres of one rank and the direct-forcing algorithm over them.

    STATES give every sphere (the same order every step); a rank keeps
    markers, stencils and Lagrangian forcing only for the spheres it shares
    (SphereOwnership): memory O(local markers). A FIXED sphere's stencils
    are built once; a moving sphere's when it moves, and when it comes into
    a rank's reach its forcing is sent there by the lowest of its former
    sharers, so the forcing persists wherever the sphere goes. A FIXED
    sphere may be released (its flag cleared: run.release_time): every rank
    receives the same STATES, so all see the release in the same step and
    take the sphere as a moving one there (sharers from its new position,
    forcing handed to new sharers, stencils rebuilt if it moved). A radius
    that changes, a FIXED sphere that moves and a free sphere made FIXED
    are refused.

    Partial sums of a sphere (the kernel interpolation at its markers in
    every forcing sweep, its solid momentum, the weight checks) are combined
    only among the ranks sharing it (SphereReduction::exchange with those
    neighbours), summed in ascending rank order so that every sharer holds
    the same bits. Per-sphere force, torque, slip and momentum go out as one
    array per step (SphereReduction::sumAll), each sphere's row filled by its
    lowest sharer. Per step O(local markers x stencil + covered cells) plus
    O(spheres) for the scan of the states.

    Each sphere's probe point, x_p + D probeOffset (PointProbe), is held by
    the ranks whose boxes its stencil can reach (SphereOwnership of the
    point, reach 0), which need not share the sphere; their partial sums go
    out in the sphere's row of the per-step array, so the probe costs no
    message of its own.

SourceFiles
    SphereSet.C
\*---------------------------------------------------------------------------*/
#ifndef entrain_SphereSet_H
#define entrain_SphereSet_H

#include "DeltaKernel.H"
#include "ParticleForcing.H"
#include "PointProbe.H"
#include "RestartState.H"
#include "SphereMarkers.H"
#include "SphereOwnership.H"
#include "SphereReduction.H"
#include "UniformLattice.H"
#include "../wire/WireFormat.H"

#include <map>
#include <memory>
#include <vector>

namespace entrain
{

class SphereSet
{
public:
    //- lattice: this rank's cells; ownership: every rank's boxes. Both and
    //  the reduction must outlive the set. probeOffset: the probe point
    //  from the centre, in diameters; domain: where a probe can sample.
    SphereSet
    (
        const UniformLattice& lattice,
        const DeltaKernel& kernel,
        double retraction,
        const SphereOwnership& ownership,
        SphereReduction& reduction,
        const Vec3& probeOffset,
        const PointProbe::Domain& domain
    );

    //- Take STATES of every sphere (same count and ids as the first time).
    //  Keeps the local spheres, (re)builds their stencils, hands forcing to
    //  new sharers. Collective among the ranks that share a moving (or
    //  released) sphere. Throws std::runtime_error ("count: ...", "id: ...",
    //  "flags: ...", a sphere outside every rank's cells) on all ranks alike,
    //  before any exchange.
    void update(const std::vector<wire::ParticleState>& states, long step);

    //- The stencils built by the last update reach every weight (beyond-wall
    //  points renormalised away) and cover about the sphere's volume;
    //  collective among the sharers of those spheres. Throws
    //  std::runtime_error naming the first sphere that fails.
    void checkStencils();

    std::size_t spheres() const { return states_.size(); }

    //- Whether the last update rebuilt a local sphere's stencils or changed
    //  the set of local spheres (then the solid fraction changed here)
    bool localCellsChanged() const { return localCellsChanged_; }
    std::size_t localSpheres() const { return local_.size(); }
    long localMarkers() const { return markerStart_.empty() ? 0 : markerStart_.back(); }

    //- Markers of all spheres (from their count formula, nothing built)
    long totalMarkers() const { return totalMarkers_; }

    //- Spheres of the last update that came into the reach of a rank not
    //  sharing them before (their forcing handed over); the same on every
    //  rank, no communication
    long handedOver() const { return handedOver_; }

    //- The kernel interpolation of field (local cells) at every local
    //  marker, combined among sharers: localMarkers() entries
    void interpolate(const Vec3* field, std::vector<Vec3>& atMarkers);

    //- One PIMPLE corrector of multi-direct forcing: interpolate u at the
    //  markers (with `older` non-null: extrapolate (1 + ratio) u - ratio
    //  older), refine the forcing increment by `sweeps` sweeps of
    //  spread -> interpolate, add it to the kept forcing. scratch: a zeroed
    //  field of local cells, left zeroed.
    void refineForcing
    (
        const Vec3* u,
        const Vec3* older,
        double ratio,
        double dt,
        int sweeps,
        Vec3* scratch
    );

    //- su[cell] += the spread forcing of the local spheres (kinematic)
    void spreadForcing(Vec3* su) const;

    //- alpha[cell] += covered fraction of every local sphere
    void addSolidFraction(double* alpha) const;

    //- The fluid inside every local sphere moves with it
    void imposeRigidMotion(Vec3* U) const;

    //- The solid momentum of every sphere at the start, once (collective):
    //  the reference of the first step's d/dt of the interior momentum
    void startMomentum(const Vec3* u, bool rigidInterior);

    //- Hydrodynamic force and torque of every sphere (N, N m) at the end
    //  of a step, F = rho (-sum_l F_l dV + d/dt int_Vp u dV), and its probe
    //  velocity (NaN where not sampled), on every rank (collective: sumAll
    //  once)
    std::vector<wire::ParticleForce> forces
    (
        const Vec3* u,
        double dt,
        double rhoFluid,
        bool rigidInterior
    );

    //- The spheres' part of a restart state: the last STATES, every
    //  sphere's solid momentum at the last step's end, each local sphere's
    //  global index and forcing
    void saveTo(RestartState& state) const;

    //- A new set of a resumed run, before its first update: update with the
    //  saved STATES (collective, as update), then take back the forcing
    //  and momenta (the same spheres on this rank, as many markers each);
    //  startMomentum then does nothing. The next update, with STATES(step +
    //  1), moves stencils and hands forcing over as the uninterrupted run
    //  did. Throws std::runtime_error on a mismatch
    void resume(const RestartState& state);

    //- Global index (order in STATES) of local sphere s
    int globalIndex(std::size_t s) const { return global_[s]; }

    //- Ranks sharing local sphere s, ascending (this one included)
    std::vector<int> sharersOf(std::size_t s) const;

private:
    std::shared_ptr<const SphereMarkers> shape(double radius);

    //- Sum over the sharers of the blocks data[offset[q], offset[q+1]) of
    //  the local spheres which[q] (ascending local indices)
    void combine
    (
        const std::vector<int>& which,
        const std::vector<long>& offset,
        double* data
    );

    //- Local spheres' solid momenta (combined): 6 doubles per local sphere
    void momenta(const Vec3* u, bool rigidInterior, std::vector<double>& out);

    const UniformLattice& lattice_;
    DeltaKernel kernel_;
    double retraction_;
    const SphereOwnership& ownership_;
    SphereReduction& reduction_;
    Vec3 probeOffset_;
    PointProbe::Domain domain_;
    std::map<double, std::shared_ptr<const SphereMarkers>> shapes_;

    // Every sphere: O(spheres)
    std::vector<wire::ParticleState> states_;
    std::vector<int> localOf_;          // local index, or -1
    std::vector<Vec3> previousLinear_;  // solid momentum at the last step's end
    std::vector<Vec3> previousAngular_;
    bool hasPrevious_;
    long totalMarkers_;
    long handedOver_;
    bool localCellsChanged_;

    // Local spheres: O(local markers)
    std::vector<int> global_;
    std::vector<ParticleForcing> local_;
    std::vector<int> sharerStart_;      // CSR: sharers of local sphere s
    std::vector<int> sharerRank_;
    std::vector<long> markerStart_;     // markers of local sphere s from here
    std::vector<int> rebuilt_;          // local spheres built by the last update
    std::map<int, PointProbe> probes_;  // by global sphere: probes held here
};

} // namespace entrain

#endif
