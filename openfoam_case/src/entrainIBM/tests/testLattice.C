// Lattice lookup and the forcing of one sphere on a full uniform lattice
#include "testing.H"
#include "core/ParticleForcing.H"
#include "core/UniformLattice.H"

using namespace entrain;

static UniformLattice fullLattice(double h, long n, std::array<bool, 3> periodic)
{
    UniformLattice lat({0, 0, 0}, {n*h, n*h, n*h}, h, periodic);
    int label = 0;
    for (long i = 0; i < n; ++i)
    for (long j = 0; j < n; ++j)
    for (long k = 0; k < n; ++k)
    {
        CHECK(lat.insert(label++, lat.centre(i, j, k), {h, h, h}));
    }
    lat.finish();
    return lat;
}

TEST(lattice_lookup_and_wrap)
{
    const double h = 0.1;
    UniformLattice lat = fullLattice(h, 10, {{true, false, false}});
    CHECK(lat.cell(0, 0, 0) == 0);
    CHECK(lat.cell(-1, 0, 0) == lat.cell(9, 0, 0));   // periodic in x
    CHECK(lat.cell(10, 3, 4) == lat.cell(0, 3, 4));
    CHECK(lat.cell(0, -1, 0) == -1);                   // wall in y
    CHECK(!lat.insert(5, {0.05, 0.05, 0.05}, {h, 2*h, h}));   // not a cube
    CHECK(!lat.insert(5, {0.07, 0.05, 0.05}, {h, h, h}));     // off the lattice
}

TEST(particle_stencils_sum_to_one_and_interpolate_linear_fields)
{
    const double h = 1.0/12, R = 0.5;
    const long n = 24;
    UniformLattice lat = fullLattice(h, n, {{false, false, false}});
    const DeltaKernel kernel(DeltaKernel::Type::roma3);
    auto shape = std::make_shared<const SphereMarkers>(R, h, 0.3);
    wire::ParticleState s{3, 0, R, {1.0123, 0.9871, 1.0444}, {0.1, -0.2, 0.3}, {0, 0, 2}};
    ParticleForcing p(s, shape);
    CHECK(p.update(s, lat, kernel));
    CHECK(!p.update(s, lat, kernel));          // unchanged: no rebuild
    CHECK_NEAR(p.localWeightSum(), p.markerCount(), 1e-9);

    // Solid volume from corner level sets within 1 % of 4/3 pi R^3
    const double V = 4.0/3.0*3.14159265358979323846*R*R*R;
    CHECK_NEAR(p.localSolidVolume()/V, 1.0, 0.01);

    // A linear field u = a + B x is interpolated exactly (zero first moment)
    std::vector<Vec3> field(n*n*n);
    for (long i = 0; i < n; ++i)
    for (long j = 0; j < n; ++j)
    for (long k = 0; k < n; ++k)
    {
        const Vec3 c = lat.centre(i, j, k);
        field[lat.cell(i, j, k)] = Vec3{1 + 2*c.x, -c.y + 0.5*c.z, 3*c.x*0 + 0.25};
    }
    std::vector<Vec3> u(p.markerCount(), Vec3{0, 0, 0});
    p.interpolate(field.data(), u.data());
    for (int l = 0; l < p.markerCount(); ++l)
    {
        const Vec3 X = s.position + p.markerOffsets()[l];
        CHECK_NEAR(u[l].x, 1 + 2*X.x, 1e-12);
        CHECK_NEAR(u[l].y, -X.y + 0.5*X.z, 1e-12);
    }

    // Spreading conserves the total force: sum_cells f h^3 = sum_l F_l dV
    auto& F = p.forcing();
    for (int l = 0; l < p.markerCount(); ++l) F[l] = Vec3{1.0 + l*1e-3, 0, -2};
    std::vector<Vec3> spread(n*n*n, Vec3{0, 0, 0});
    p.spread(F.data(), 1.0, spread.data());
    Vec3 total{0, 0, 0};
    for (const Vec3& f : spread) total += (h*h*h)*f;
    Vec3 fSum, tSum;
    p.forcingSums(fSum, tSum);
    CHECK_NEAR(total.x, fSum.x, 1e-12*std::fabs(fSum.x));
    CHECK_NEAR(total.z, fSum.z, 1e-12*std::fabs(fSum.z));
    // Rigid-body velocity at the markers
    const Vec3 r0 = p.markerOffsets()[0];
    CHECK_NEAR(p.desiredVelocity(0).x, 0.1 - 2*r0.y, 1e-15);
}

TEST(particle_across_periodic_boundary)
{
    const double h = 1.0/8, R = 0.5;
    const long n = 16;   // box of length 2, periodic in x
    UniformLattice lat = fullLattice(h, n, {{true, false, false}});
    const DeltaKernel kernel(DeltaKernel::Type::peskin4);
    auto shape = std::make_shared<const SphereMarkers>(R, h, 0.0);
    wire::ParticleState s{0, 0, R, {0.1, 1.0, 1.0}, {0, 0, 0}, {0, 0, 0}};  // straddles x = 0
    ParticleForcing p(s, shape);
    p.update(s, lat, kernel);
    CHECK_NEAR(p.localWeightSum(), p.markerCount(), 1e-9);
    const double V = 4.0/3.0*3.14159265358979323846*R*R*R;
    CHECK_NEAR(p.localSolidVolume()/V, 1.0, 0.03);
}

TEST(particle_at_a_wall_drops_the_points_beyond_it)
{
    const double h = 1.0/8, R = 0.5;
    const long n = 16;
    const DeltaKernel kernel(DeltaKernel::Type::roma3);
    auto shape = std::make_shared<const SphereMarkers>(R, h, 0.3);
    // Resting on the floor z = 0 (the bottom marker 0.3 h above it, its
    // stencil reaching 1.2 h below the floor)
    wire::ParticleState s{0, 0, R, {1.0, 1.0, R}, {0, 0, 0}, {0, 0, 0}};

    UniformLattice walled = fullLattice(h, n, {{false, false, false}});
    walled.setWalls({{false, false, true}}, {{false, false, false}});
    CHECK(walled.beyondWall(3, 3, -1));
    CHECK(!walled.beyondWall(3, 3, 0));
    ParticleForcing p(s, shape);
    p.update(s, walled, kernel);
    // Every marker's weights still sum to one: the points below the floor
    // are dropped and the rest renormalised
    CHECK_NEAR(p.localWeightSum(), p.markerCount(), 1e-9);
    std::vector<Vec3> ones(n*n*n, Vec3{1, 1, 1});
    std::vector<Vec3> u(p.markerCount(), Vec3{0, 0, 0});
    p.interpolate(ones.data(), u.data());
    for (const Vec3& x : u) CHECK_NEAR(x.z, 1.0, 1e-12);

    // The same box face inside the domain (non-uniform cells beyond it):
    // the missing weight is kept, so the completeness check fails
    UniformLattice open = fullLattice(h, n, {{false, false, false}});
    ParticleForcing q(s, shape);
    q.update(s, open, kernel);
    CHECK(q.localWeightSum() < q.markerCount() - 1.0);
}
