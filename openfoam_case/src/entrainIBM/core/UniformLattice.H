/*---------------------------------------------------------------------------*\
Class
    entrain::UniformLattice

Description
    The uniform Cartesian part of the mesh as an integer lattice: cell
    (i, j, k) has its centre at origin + (i + 1/2, j + 1/2, k + 1/2) h and
    0 <= i < n[0] etc. Cells are registered once (insert, then finish:
    O(local cells)); a lookup by index is one read of a dense array over the
    bounding box of this processor's cells (localBox), so kernel stencils
    never scan the mesh and memory stays O(local cells) for a compact
    decomposition. Axes flagged periodic wrap their indices, so stencils
    cross cyclic boundaries. A lattice point absent from this processor
    returns -1. A box face that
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
#include <vector>

namespace entrain
{

//- Cells [lo, hi) of the lattice on each axis; empty when lo >= hi somewhere
struct IndexBox
{
    std::array<long, 3> lo;
    std::array<long, 3> hi;

    bool empty() const
    {
        return !(lo[0] < hi[0] && lo[1] < hi[1] && lo[2] < hi[2]);
    }
};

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
    //  size h centred on a lattice point inside the box (tolerance 1e-6 h).
    //  Lookups see it after finish().
    bool insert(int cellLabel, const Vec3& centre, const Vec3& extent);

    //- Build the dense index of the registered cells, once, after the
    //  inserts (the list of inserts is freed: the index holds them)
    void finish();

    //- Local cell label at lattice index (wrapped on periodic axes), or -1
    int cell(long i, long j, long k) const
    {
        if (!wrap(i, 0) || !wrap(j, 1) || !wrap(k, 2)) return -1;
        if
        (
            i < box_.lo[0] || i >= box_.hi[0]
         || j < box_.lo[1] || j >= box_.hi[1]
         || k < box_.lo[2] || k >= box_.hi[2]
        )
        {
            return -1;
        }
        return dense_
        [
            ((i - box_.lo[0])*span_[1] + (j - box_.lo[1]))*span_[2]
          + (k - box_.lo[2])
        ];
    }

    //- Bounding box of this processor's registered cells (after finish)
    const IndexBox& localBox() const { return box_; }

    //- Cells per axis of the whole lattice
    const std::array<long, 3>& cellsPerAxis() const { return n_; }

    bool periodic(int axis) const { return periodic_[axis]; }

    //- Centre of lattice cell (i, j, k) (not wrapped)
    Vec3 centre(long i, long j, long k) const;

    long total() const { return n_[0]*n_[1]*n_[2]; }

    double h() const { return h_; }
    const Vec3& origin() const { return origin_; }

    //- The cells added before finish()
    long localCells() const { return localCells_; }

private:
    bool wrap(long& i, int axis) const
    {
        if (periodic_[axis])
        {
            i %= n_[axis];
            if (i < 0) i += n_[axis];
            return true;
        }
        return i >= 0 && i < n_[axis];
    }

    Vec3 origin_;
    double h_;
    std::array<long, 3> n_;
    std::array<bool, 3> periodic_;
    std::array<bool, 3> wallBelow_;
    std::array<bool, 3> wallAbove_;
    struct Entry { long i, j, k; int cell; };
    std::vector<Entry> pending_;  // the cells added, until finish() indexes them
    long localCells_;
    IndexBox box_;
    std::array<long, 3> span_;
    std::vector<int> dense_;
};

} // namespace entrain

#endif
