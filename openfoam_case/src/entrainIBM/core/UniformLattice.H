/*---------------------------------------------------------------------------*\
Class
    entrain::UniformLattice

Description
    The uniform Cartesian part of the mesh as an integer lattice: cell
    (i, j, k) has its centre at origin + (i + 1/2, j + 1/2, k + 1/2) h and
    0 <= i < n[0] etc. Cells are registered once (O(cells)); a lookup by
    index is a hash probe, so kernel stencils never scan the mesh. Axes
    flagged periodic wrap their indices, so stencils cross cyclic boundaries.
    A lattice point absent from this processor returns -1. A box face that
    lies on a wall of the domain (setWalls) has no fluid beyond it: lattice
    points there are `beyondWall`, which the kernel stencils may drop, unlike
    points beyond a face inside the domain (non-uniform cells).

SourceFiles
    UniformLattice.C
\*---------------------------------------------------------------------------*/
#ifndef entrain_UniformLattice_H
#define entrain_UniformLattice_H

#include "Vec3.H"

#include <array>
#include <cstdint>
#include <unordered_map>

namespace entrain
{

class UniformLattice
{
public:
    //- Box [boxMin, boxMax] of uniform cells of size h; periodic axes wrap
    UniformLattice
    (
        const Vec3& boxMin,
        const Vec3& boxMax,
        double h,
        const std::array<bool, 3>& periodic
    );

    //- Mark the box faces that lie on walls of the domain: below[a] for the
    //  face at the lower end of axis a, above[a] for the upper one
    void setWalls(const std::array<bool, 3>& below, const std::array<bool, 3>& above);

    //- Whether (i, j, k) lies outside the box beyond a wall of the domain
    bool beyondWall(long i, long j, long k) const;

    //- Register a local cell; returns false when the cell is not a cube of
    //  size h centred on a lattice point inside the box (tolerance 1e-6 h)
    bool insert(int cellLabel, const Vec3& centre, const Vec3& extent);

    //- Local cell label at lattice index (wrapped on periodic axes), or -1
    int cell(long i, long j, long k) const;

    //- Centre of lattice cell (i, j, k) (not wrapped)
    Vec3 centre(long i, long j, long k) const;

    long total() const { return n_[0]*n_[1]*n_[2]; }

    double h() const { return h_; }
    const Vec3& origin() const { return origin_; }

    long localCells() const { return static_cast<long>(cells_.size()); }

private:
    bool wrap(long& i, int axis) const;
    std::int64_t key(long i, long j, long k) const;

    Vec3 origin_;
    double h_;
    std::array<long, 3> n_;
    std::array<bool, 3> periodic_;
    std::array<bool, 3> wallBelow_;
    std::array<bool, 3> wallAbove_;
    std::unordered_map<std::int64_t, int> cells_;
};

} // namespace entrain

#endif
