/*---------------------------------------------------------------------------*\
Class
    entrain::SphereOwnership

Description
    Which processors ("ranks") share a sphere: those whose local uniform
    cells (UniformLattice::localBox, gathered from every rank once at the
    start) meet the lattice cells the sphere can touch, its markers' kernel
    stencils and the cells it covers. The answer depends only on the
    sphere's centre and radius and on the boxes, so every rank computes the
    same sharers for every sphere without communicating; a rank keeps
    markers and stencils only for the spheres it shares.

    The reach is conservative (a rank may share a sphere and hold no stencil
    entry of it; it then adds zeros). Periodic axes compare the reach with
    the boxes shifted by one lattice length either way, so a sphere near a
    periodic face is shared with the rank across it.

SourceFiles
    SphereOwnership.C
\*---------------------------------------------------------------------------*/
#ifndef entrain_SphereOwnership_H
#define entrain_SphereOwnership_H

#include "DeltaKernel.H"
#include "UniformLattice.H"

#include <vector>

namespace entrain
{

class SphereOwnership
{
public:
    //- The lattice's geometry, the kernel's support and every rank's box
    //  (index: rank; an empty box shares nothing)
    SphereOwnership
    (
        const UniformLattice& lattice,
        const DeltaKernel& kernel,
        std::vector<IndexBox> rankBoxes
    );

    //- Lattice cells [lo, hi) that the stencils of points within `reach`
    //  of centre, and the cells a sphere of that radius covers, can touch
    //  (not wrapped)
    IndexBox reach(const Vec3& centre, double reach) const;

    //- Ranks (ascending) sharing a sphere whose interpolation points lie
    //  within `reach` of centre (its radius; more with a probe point)
    void sharers(const Vec3& centre, double reach, std::vector<int>& out) const;

    int ranks() const { return static_cast<int>(boxes_.size()); }

private:
    Vec3 origin_;
    double h_;
    double halfWidth_;
    int points_;
    std::array<long, 3> n_;
    std::array<bool, 3> periodic_;
    std::vector<IndexBox> boxes_;
};

} // namespace entrain

#endif
