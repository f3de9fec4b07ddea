/*---------------------------------------------------------------------------*\
Class
    entrain::PointProbe

Description
    The fluid velocity at one point (a sphere's probe, ibm.probe_offset in
    the scene), interpolated with the delta kernel exactly as at the markers
    (appendKernelStencil): a linear field is reproduced away from walls.

    Each processor holds the part of the stencil in its own cells and gives
    its partial sums, sum_c w_c u_c and sum_c w_c; summed over processors
    (as the other per-particle sums), fromSums() turns them into the velocity:
    NaN when the point lies outside the domain (beyond a non-periodic
    face), or when the stencil was not all found (it reaches cells outside
    the uniform box), since the kernel needs the uniform lattice there.
    Built once for a fixed sphere, rebuilt whenever the sphere moves; the
    cost is O(stencil), 27 or 64 cells.

SourceFiles
    PointProbe.C
\*---------------------------------------------------------------------------*/
#ifndef entrain_PointProbe_H
#define entrain_PointProbe_H

#include "DeltaKernel.H"
#include "UniformLattice.H"
#include "Vec3.H"

#include <array>
#include <vector>

namespace entrain
{

class PointProbe
{
public:
    //- The box of the domain; axes flagged periodic have no outside
    struct Domain
    {
        Vec3 min;
        Vec3 max;
        std::array<bool, 3> periodic;
    };

    PointProbe();

    //- The stencil of point X in this processor's cells
    void build
    (
        const Vec3& X,
        const UniformLattice& lattice,
        const DeltaKernel& kernel,
        const Domain& domain
    );

    //- Whether the point lies inside the domain (on its non-periodic axes)
    bool inDomain() const { return inDomain_; }

    //- This processor's partial sums: sum w u over its stencil cells, and sum w
    void partialSums(const Vec3* field, Vec3& weighted, double& weight) const;

    //- The velocity from the sums over all processors, on any rank (one
    //  that need not hold the probe too): NaN when the weights found do not
    //  sum to one (within 1e-8); a probe outside the domain has no stencil,
    //  so its weight is 0 and its velocity NaN
    static Vec3 fromSums(const Vec3& weighted, double weight);

private:
    bool inDomain_;
    std::vector<int> cell_;
    std::vector<double> weight_;
};

} // namespace entrain

#endif
