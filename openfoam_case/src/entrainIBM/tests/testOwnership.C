// Which stand-in ranks share a sphere, and the dense cell lookup per rank
#include "testing.H"
#include "core/SphereOwnership.H"

#include <algorithm>

using namespace entrain;

namespace
{

// Lattice n^3 of cell h, cells with i in [iLo, iHi) registered (labels in order)
UniformLattice slab(double h, long n, long iLo, long iHi, std::array<bool, 3> periodic)
{
    UniformLattice lat({0, 0, 0}, {n*h, n*h, n*h}, h, periodic);
    int label = 0;
    for (long i = iLo; i < iHi; ++i)
    for (long j = 0; j < n; ++j)
    for (long k = 0; k < n; ++k)
    {
        lat.insert(label++, lat.centre(i, j, k), {h, h, h});
    }
    lat.finish();
    return lat;
}

std::vector<int> sharers(const SphereOwnership& own, Vec3 c, double R)
{
    std::vector<int> out;
    own.sharers(c, R, out);
    return out;
}

}

TEST(lattice_dense_lookup_of_a_slab)
{
    const double h = 0.1;
    const UniformLattice lat = slab(h, 10, 4, 7, {{true, false, false}});
    CHECK(lat.localBox().lo[0] == 4 && lat.localBox().hi[0] == 7);
    CHECK(lat.localBox().lo[1] == 0 && lat.localBox().hi[1] == 10);
    CHECK(lat.localCells() == 300);
    CHECK(lat.cell(4, 0, 0) == 0);
    CHECK(lat.cell(4, 0, 1) == 1);
    CHECK(lat.cell(5, 0, 0) == 100);
    CHECK(lat.cell(3, 0, 0) == -1);       // another rank's
    CHECK(lat.cell(7, 0, 0) == -1);
    CHECK(lat.cell(14, 2, 3) == lat.cell(4, 2, 3));   // periodic in x
    CHECK(lat.cell(5, -1, 0) == -1);      // beyond the wall in y
}

TEST(ownership_follows_the_boxes_of_the_ranks)
{
    // 16^3 cells of h = 1/16 split in two along x at 0.5, roma3 (+-1.5 cells)
    const double h = 1.0/16, R = 0.125;
    const DeltaKernel kernel(DeltaKernel::Type::roma3);
    const UniformLattice a = slab(h, 16, 0, 8, {{false, false, false}});
    const UniformLattice b = slab(h, 16, 8, 16, {{false, false, false}});
    const SphereOwnership own(a, kernel, {a.localBox(), b.localBox()});
    CHECK(sharers(own, {0.2, 0.5, 0.5}, R) == std::vector<int>({0}));
    CHECK(sharers(own, {0.8, 0.5, 0.5}, R) == std::vector<int>({1}));
    CHECK(sharers(own, {0.5, 0.5, 0.5}, R) == std::vector<int>({0, 1}));
    // The reach is conservative: stencils ending 1.4 h short of rank 1's
    // cells still count it a sharer (a margin for round-off)
    CHECK(sharers(own, {0.5 - R - 1.4*h, 0.5, 0.5}, R) == std::vector<int>({0, 1}));
    // Far enough (more than the support plus the margin): one rank only
    CHECK(sharers(own, {0.5 - R - 6*h, 0.5, 0.5}, R) == std::vector<int>({0}));
    // An empty box shares nothing
    IndexBox none{{{0, 0, 0}}, {{0, 0, 0}}};
    const SphereOwnership three(a, kernel, {a.localBox(), none, b.localBox()});
    CHECK(sharers(three, {0.5, 0.5, 0.5}, R) == std::vector<int>({0, 2}));
}

TEST(ownership_across_a_periodic_face)
{
    const double h = 1.0/16, R = 0.125;
    const DeltaKernel kernel(DeltaKernel::Type::peskin4);
    const UniformLattice a = slab(h, 16, 0, 8, {{true, false, false}});
    const UniformLattice b = slab(h, 16, 8, 16, {{true, false, false}});
    const SphereOwnership periodic(a, kernel, {a.localBox(), b.localBox()});
    // Centre at x = 0.05: its stencils wrap to x near 1, rank 1's cells
    CHECK(sharers(periodic, {0.05, 0.5, 0.5}, R) == std::vector<int>({0, 1}));
    // and a centre beyond the face (x = 1.02, wrapped 0.02) the same
    CHECK(sharers(periodic, {1.02, 0.5, 0.5}, R) == std::vector<int>({0, 1}));
    // Not periodic: the wall ends the reach
    const UniformLattice c = slab(h, 16, 0, 8, {{false, false, false}});
    const UniformLattice d = slab(h, 16, 8, 16, {{false, false, false}});
    const SphereOwnership walled(c, kernel, {c.localBox(), d.localBox()});
    CHECK(sharers(walled, {0.2, 0.5, 0.5}, R) == std::vector<int>({0}));
}
