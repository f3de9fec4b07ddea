// The probe velocity: delta-kernel interpolation at one point (core/PointProbe)
#include "testing.H"
#include "core/PointProbe.H"
#include "core/UniformLattice.H"

#include <cmath>
#include <functional>

using namespace entrain;

namespace
{

const double h = 1.0/12;
const long n = 24;

// The lattice of [0, 2]^3, cells numbered i*n*n + j*n + k; only the cells
// for which keep(i, j, k) holds are this "processor's"
UniformLattice lattice
(
    std::array<bool, 3> periodic,
    std::function<bool(long, long, long)> keep = [](long, long, long) { return true; }
)
{
    UniformLattice lat({0, 0, 0}, {n*h, n*h, n*h}, h, periodic);
    for (long i = 0; i < n; ++i)
    for (long j = 0; j < n; ++j)
    for (long k = 0; k < n; ++k)
    {
        if (keep(i, j, k))
        {
            CHECK(lat.insert(int(i*n*n + j*n + k), lat.centre(i, j, k), {h, h, h}));
        }
    }
    lat.finish();
    return lat;
}

Vec3 linear(const Vec3& x)
{
    return Vec3{0.3 + 2*x.x - x.y, -1 + 0.5*x.z, 0.25 + x.x + x.y + x.z};
}

std::vector<Vec3> field(const UniformLattice& lat, Vec3 (*u)(const Vec3&))
{
    std::vector<Vec3> f(n*n*n);
    for (long i = 0; i < n; ++i)
    for (long j = 0; j < n; ++j)
    for (long k = 0; k < n; ++k)
    {
        f[i*n*n + j*n + k] = u(lat.centre(i, j, k));
    }
    return f;
}

Vec3 probe(const PointProbe& p, const std::vector<Vec3>& f)
{
    Vec3 s;
    double w;
    p.partialSums(f.data(), s, w);
    return PointProbe::fromSums(s, w);
}

const PointProbe::Domain box{{0, 0, 0}, {n*h, n*h, n*h}, {{false, false, false}}};

} // namespace


TEST(probe_interpolates_a_linear_field_exactly_away_from_walls)
{
    // Zero first moment and partition of unity of both kernels: a linear
    // field is reproduced to round-off (1e-12 on values of order 1)
    const UniformLattice lat = lattice({{false, false, false}});
    const auto f = field(lat, linear);
    for (const auto type : {DeltaKernel::Type::roma3, DeltaKernel::Type::peskin4})
    {
        const DeltaKernel kernel(type);
        for (const Vec3 X : {Vec3{1.0123, 0.9871, 1.0444}, Vec3{0.5, 0.5, 0.5}, Vec3{1.37, 0.61, 1.5}})
        {
            PointProbe p;
            p.build(X, lat, kernel, box);
            CHECK(p.inDomain());
            const Vec3 u = probe(p, f), exact = linear(X);
            for (int a = 0; a < 3; ++a) CHECK_NEAR(u[a], exact[a], 1e-12);
        }
    }
}


TEST(probe_partial_sums_of_two_processors_add_to_the_whole)
{
    // A stand-in for two ranks: the cells with i < 12 on one, the rest on
    // the other; the point's stencil straddles the split
    const DeltaKernel kernel(DeltaKernel::Type::roma3);
    const UniformLattice a = lattice({{false, false, false}}, [](long i, long, long) { return i < 12; });
    const UniformLattice b = lattice({{false, false, false}}, [](long i, long, long) { return i >= 12; });
    const auto f = field(a, linear);
    const Vec3 X{1.0 + 0.2*h, 0.77, 1.21};
    PointProbe pa, pb;
    pa.build(X, a, kernel, box);
    pb.build(X, b, kernel, box);
    Vec3 sa, sb;
    double wa, wb;
    pa.partialSums(f.data(), sa, wa);
    pb.partialSums(f.data(), sb, wb);
    CHECK(wa > 0.1 && wb > 0.1);                    // both hold part of it
    CHECK(std::isnan(PointProbe::fromSums(sa, wa).x));  // a part alone is no value
    const Vec3 u = PointProbe::fromSums(sa + sb, wa + wb), exact = linear(X);
    for (int c = 0; c < 3; ++c) CHECK_NEAR(u[c], exact[c], 1e-12);
}


TEST(probe_outside_the_domain_or_the_uniform_cells_is_nan)
{
    const DeltaKernel kernel(DeltaKernel::Type::roma3);
    UniformLattice walled = lattice({{false, false, false}});
    walled.setWalls({{true, true, true}}, {{true, true, true}});
    const auto f = field(walled, linear);

    // Beyond a wall: NaN, though some of its stencil lies in the fluid
    PointProbe out;
    out.build({-0.2*h, 1, 1}, walled, kernel, box);
    CHECK(!out.inDomain());
    CHECK(std::isnan(probe(out, f).x) && std::isnan(probe(out, f).z));

    // Near a wall inside: the weights beyond it are dropped and the rest
    // renormalised, so a uniform field is still exact (a linear one is not)
    PointProbe near;
    near.build({0.3*h, 1, 1}, walled, kernel, box);
    const auto uniform = field(walled, [](const Vec3&) { return Vec3{0.5, -2, 1}; });
    const Vec3 u = probe(near, uniform);
    CHECK_NEAR(u.x, 0.5, 1e-12);
    CHECK_NEAR(u.y, -2, 1e-12);

    // Inside the domain but past the uniform box (no walls on its faces):
    // part of the stencil is missing, so NaN rather than a wrong number
    const UniformLattice inner = lattice({{false, false, false}});
    const PointProbe::Domain wide{{-1, -1, -1}, {3, 3, 3}, {{false, false, false}}};
    PointProbe past;
    past.build({n*h - 0.2*h, 1, 1}, inner, kernel, wide);
    CHECK(past.inDomain());
    CHECK(std::isnan(probe(past, f).y));
}


TEST(probe_wraps_across_a_periodic_axis)
{
    // Periodic in x: a point near x = 0 takes cells at the far end; a field
    // that does not vary in x is interpolated exactly there
    const DeltaKernel kernel(DeltaKernel::Type::peskin4);
    const UniformLattice lat = lattice({{true, false, false}});
    const auto f = field(lat, [](const Vec3& x) { return Vec3{x.y, 2*x.z - x.y, 1}; });
    const PointProbe::Domain periodicX{{0, 0, 0}, {n*h, n*h, n*h}, {{true, false, false}}};
    for (const double x : {0.1*h, -0.3*h})   // inside, and outside the box along the periodic axis
    {
        PointProbe p;
        p.build({x, 0.9, 1.1}, lat, kernel, periodicX);
        CHECK(p.inDomain());
        const Vec3 u = probe(p, f);
        CHECK_NEAR(u.x, 0.9, 1e-12);
        CHECK_NEAR(u.y, 2*1.1 - 0.9, 1e-12);
    }
}
