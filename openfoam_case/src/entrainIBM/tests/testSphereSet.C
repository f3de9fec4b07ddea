// The forcing of several spheres split among 2 and 4 stand-in ranks gives
// the one-rank result to round-off: forces, spread forcing, solid fraction,
// with spheres across rank boundaries, across the periodic face, at a wall,
// and one moving from one rank's cells to another's (its forcing handed on).
#include "testing.H"
#include "StandInRanks.H"
#include "core/SphereSet.H"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <unistd.h>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <string>

using namespace entrain;

namespace
{

const long nx = 24, ny = 16, nz = 12;
const double h = 1.0/8;           // box 3 x 2 x 1.5, periodic in x, floor at z = 0
const double pi = 3.14159265358979323846;

long globalCell(long i, long j, long k) { return (i*ny + j)*nz + k; }

// The rank of cell (i, j, k) when split in px x py blocks
int rankOf(long i, long j, int px, int py)
{
    return static_cast<int>((i*px/nx)*py + j*py/ny);
}

UniformLattice rankLattice(int rank, int px, int py, std::vector<long>& globalOfLocal)
{
    UniformLattice lat({0, 0, 0}, {nx*h, ny*h, nz*h}, h, {{true, false, false}});
    lat.setWalls({{false, false, true}}, {{false, false, false}});
    globalOfLocal.clear();
    for (long i = 0; i < nx; ++i)
    for (long j = 0; j < ny; ++j)
    for (long k = 0; k < nz; ++k)
    {
        if (rankOf(i, j, px, py) != rank) continue;
        lat.insert(static_cast<int>(globalOfLocal.size()), lat.centre(i, j, k), {h, h, h});
        globalOfLocal.push_back(globalCell(i, j, k));
    }
    lat.finish();
    return lat;
}

Vec3 flow(const Vec3& x, double t)
{
    const double kx = 2*pi/(nx*h);
    return Vec3
    {
        std::sin(kx*x.x + t) + 0.2*x.y,
        std::cos(kx*x.x)*x.z*(1 + t),
        0.1*x.y*x.z - 0.05*t
    };
}

wire::ParticleState sphere(std::int64_t id, Vec3 c, Vec3 v, bool fixed)
{
    return wire::ParticleState{id, fixed ? wire::flagFixed : 0u, 0.3, c, v, Vec3{0, 0, 0.5}};
}

struct Result
{
    std::vector<std::vector<wire::ParticleForce>> forces;   // per step
    std::vector<Vec3> su;        // by global cell, the last step
    std::vector<double> alpha;   // by global cell
    std::vector<std::size_t> localSpheres;   // per step
    std::vector<int> cellsChanged;           // per step and rank
    std::vector<std::vector<int>> sharersOfPeriodic;   // sphere 1's sharers (if local)
    std::vector<long> handedOver;            // per step (the same on every rank)
    std::vector<std::set<int>> sentTo;       // per step and rank: the ranks it sent to
    std::vector<std::map<int, std::vector<int>>> sharers;   // per step: each sphere's sharers
};

using Steps = std::vector<std::vector<wire::ParticleState>>;

// Three steps: fixed spheres, one moving into rank 1's reach, then at rest
Steps movingSteps()
{
    std::vector<wire::ParticleState> step1 =
    {
        sphere(10, {1.5, 1.0, 0.7}, {0, 0, 0}, true),     // on both split planes
        sphere(11, {0.1, 0.5, 0.7}, {0, 0, 0}, true),     // across the periodic face
        sphere(12, {2.4, 1.5, 0.6}, {0, 0, 0}, true),
        sphere(13, {0.8, 1.2, 0.35}, {0, 0, 0}, true),    // 0.05 above the floor
        sphere(14, {0.9, 0.4, 0.75}, {0.4, 0, 0}, false)  // moves into rank 1
    };
    std::vector<wire::ParticleState> step2 = step1;
    step2[4].position = Vec3{1.9, 0.45, 0.75};   // now shared by ranks 0 and 1
    // Step 3: nothing moves (the moving sphere holds still)
    return {step1, step2, step2};
}

// The steps, two correctors each, over every stand-in rank; with
// resumeAfter k the set is saved after step k to a file (RestartState),
// dropped and rebuilt from it, as a resumed run does
Result run(int px, int py, const Steps& steps = movingSteps(), std::size_t resumeAfter = 0)
{
    const int n = px*py;
    Result result;
    result.forces.assign(steps.size(), std::vector<wire::ParticleForce>());
    result.su.assign(nx*ny*nz, Vec3{0, 0, 0});
    result.alpha.assign(nx*ny*nz, 0.0);
    result.localSpheres.assign(n*steps.size(), 0);
    result.cellsChanged.assign(n*steps.size(), -1);
    result.handedOver.assign(steps.size(), -1);
    result.sentTo.assign(n*steps.size(), std::set<int>());
    result.sharers.assign(steps.size(), std::map<int, std::vector<int>>());
    std::mutex lock;

    // Every rank's box first (gathered once at the start in the library)
    std::vector<IndexBox> boxes;
    for (int r = 0; r < n; ++r)
    {
        std::vector<long> g;
        boxes.push_back(rankLattice(r, px, py, g).localBox());
    }

    testing::runRanks(n, [&](testing::StandInRank& comm)
    {
        std::vector<long> globalOf;
        const UniformLattice lat = rankLattice(comm.rank(), px, py, globalOf);
        const DeltaKernel kernel(DeltaKernel::Type::roma3);
        const SphereOwnership own(lat, kernel, boxes);
        const PointProbe::Domain domain{{0, 0, 0}, {nx*h, ny*h, nz*h}, {{true, false, false}}};
        std::unique_ptr<SphereSet> owned
        (
            new SphereSet(lat, kernel, 0.4, own, comm, Vec3{-0.75, 0, 0.65}, domain)
        );
        const std::size_t cells = globalOf.size();
        std::unique_ptr<RestartState> restored;
        auto field = [&](double t)
        {
            std::vector<Vec3> f(cells);
            for (std::size_t c = 0; c < cells; ++c)
            {
                const long g = globalOf[c];
                const long i = g/(ny*nz), j = (g/nz)%ny, k = g%nz;
                f[c] = flow(lat.centre(i, j, k), t);
            }
            return f;
        };
        std::vector<Vec3> scratch(cells, Vec3{0, 0, 0});
        const double dt = 0.01;
        std::vector<Vec3> previous = field(-1.0);
        for (std::size_t s = 0; s < steps.size(); ++s)
        {
            SphereSet& set = *owned;
            if (restored)
            {
                set.resume(*restored);
                previous = restored->previousU;
                restored.reset();
            }
            set.update(steps[s], static_cast<long>(s) + 1);
            set.checkStencils();
            const std::vector<Vec3> u0 = field(0.1*s);
            set.startMomentum(u0.data(), false);
            set.refineForcing(u0.data(), previous.data(), s == 0 ? 1.0 : 0.5, dt, 2, scratch.data());
            const std::vector<Vec3> u1 = field(0.1*s + 0.03);
            set.refineForcing(u1.data(), nullptr, 0, dt, 2, scratch.data());
            previous = u0;
            const std::vector<Vec3> u2 = field(0.1*s + 0.05);
            const auto forces = set.forces(u2.data(), dt, 1000.0, false);
            std::vector<Vec3> su(cells, Vec3{0, 0, 0});
            set.spreadForcing(su.data());
            std::vector<double> alpha(cells, 0.0);
            set.addSolidFraction(alpha.data());
            std::lock_guard<std::mutex> guard(lock);
            if (comm.rank() == 0) result.forces[s] = forces;
            if (comm.rank() == 0) result.handedOver[s] = set.handedOver();
            result.localSpheres[n*s + comm.rank()] = set.localSpheres();
            result.cellsChanged[n*s + comm.rank()] = set.localCellsChanged() ? 1 : 0;
            result.sentTo[n*s + comm.rank()] = comm.takeSentTo();
            for (std::size_t l = 0; l < set.localSpheres(); ++l)
            {
                result.sharers[s][set.globalIndex(l)] = set.sharersOf(l);   // alike on every sharer
            }
            for (std::size_t c = 0; c < cells; ++c)
            {
                if (s + 1 == steps.size()) result.su[globalOf[c]] = su[c];
                if (s + 1 == steps.size()) result.alpha[globalOf[c]] = alpha[c];
            }
            for (std::size_t l = 0; l < set.localSpheres(); ++l)
            {
                if (s == 0 && set.globalIndex(l) == 1)
                {
                    result.sharersOfPeriodic.push_back(set.sharersOf(l));
                }
            }
            if (s + 1 == resumeAfter)
            {
                RestartState state;
                state.step = static_cast<std::int64_t>(s) + 1;
                state.previousDt = dt;
                state.previousU = previous;
                set.saveTo(state);
                const std::string path = "/tmp/entrainIBM-test-" + std::to_string(::getpid())
                    + "-" + std::to_string(px*py) + "-" + std::to_string(comm.rank()) + ".state";
                state.write(path);
                restored.reset(new RestartState(RestartState::read(path)));
                std::remove(path.c_str());
                CHECK(*restored == state);
                owned.reset(new SphereSet(lat, kernel, 0.4, own, comm, Vec3{-0.75, 0, 0.65}, domain));
            }
        }
    });
    return result;
}

void compare(const Result& one, const Result& many)
{
    double scale = 0;
    for (const auto& step : one.forces)
    {
        for (const auto& f : step) scale = std::max(scale, norm(f.force));
    }
    CHECK(scale > 0);
    for (std::size_t s = 0; s < one.forces.size(); ++s)
    {
        CHECK(!one.forces[s].empty() && many.forces[s].size() == one.forces[s].size());
        for (std::size_t p = 0; p < one.forces[s].size() && p < many.forces[s].size(); ++p)
        {
            const auto& a = one.forces[s][p];
            const auto& b = many.forces[s][p];
            CHECK(a.id == b.id);
            // Round-off of the regrouped partial sums: 1e-12 of the largest force
            CHECK_NEAR(norm(a.force - b.force), 0.0, 1e-12*scale);
            CHECK_NEAR(norm(a.torque - b.torque), 0.0, 1e-12*scale);
            CHECK_NEAR(a.slipRms, b.slipRms, 1e-12);
            // The probe's partial sums added over the ranks holding it
            CHECK_NEAR(norm(a.probeVelocity - b.probeVelocity), 0.0, 1e-12);
        }
    }
    double suScale = 0, suDiff = 0, alphaDiff = 0;
    for (std::size_t c = 0; c < one.su.size(); ++c)
    {
        suScale = std::max(suScale, norm(one.su[c]));
        suDiff = std::max(suDiff, norm(one.su[c] - many.su[c]));
        alphaDiff = std::max(alphaDiff, std::fabs(one.alpha[c] - many.alpha[c]));
    }
    CHECK(suScale > 0);
    CHECK_NEAR(suDiff, 0.0, 1e-12*suScale);
    CHECK_NEAR(alphaDiff, 0.0, 1e-14);    // no sum across ranks: the same bits
}

const Result& oneRank()
{
    static const Result r = run(1, 1);
    return r;
}

}

TEST(sphere_set_one_rank_sees_every_sphere)
{
    const Result& one = oneRank();
    CHECK(one.localSpheres[0] == 5);
    // The solid fraction integrates to the five spheres' volume 4/3 pi R^3
    // each, 5.6 to 5.9 % short at this coarse 4.8 cells per diameter (the
    // corner level-set estimate, measured per sphere): between 0.93 and 0.96
    double volume = 0;
    for (double a : one.alpha) volume += a*h*h*h;
    const double expected = 5*4.0/3.0*pi*0.3*0.3*0.3;
    CHECK(volume/expected > 0.93 && volume/expected < 0.96);
    double most = 0;
    for (double a : one.alpha) most = std::max(most, a);
    CHECK_NEAR(most, 1.0, 1e-12);      // cells inside a sphere are solid
    // The fluid is not at rest in the spheres: forces are not zero
    CHECK(norm(one.forces[0][0].force) > 0);
    // Every probe lies in the uniform box: sampled, and near the flow there
    // (the kernel reproduces this smooth field to 2 % of its scale, ~1)
    for (const auto& f : one.forces[0])
    {
        CHECK(std::isfinite(f.probeVelocity.x));
    }
    const Vec3 X0 = Vec3{1.5, 1.0, 0.7} + 0.6*Vec3{-0.75, 0, 0.65};
    CHECK_NEAR(norm(one.forces[0][0].probeVelocity - flow(X0, 0.05)), 0.0, 0.02);
    // The solid fraction changes with the first build and the moving
    // sphere's step, not when nothing moves
    CHECK(one.cellsChanged == std::vector<int>({1, 1, 0}));
}

TEST(sphere_set_two_ranks_equal_one_rank)
{
    const Result two = run(2, 1);
    compare(oneRank(), two);
    // Memory per rank: neither rank holds all five spheres (12 only on rank 1)
    CHECK(two.localSpheres[0] < 5 && two.localSpheres[1] < 5);
    // Step 2 rebuilds the moving sphere on both ranks; step 3 nothing
    CHECK(two.cellsChanged == std::vector<int>({1, 1, 1, 1, 0, 0}));
    // The sphere across the periodic face x = 0 is shared by both ranks
    CHECK(two.sharersOfPeriodic.size() == 2);
    for (const auto& s : two.sharersOfPeriodic) CHECK(s == std::vector<int>({0, 1}));
}

TEST(sphere_set_four_ranks_equal_one_rank)
{
    const Result four = run(2, 2);
    compare(oneRank(), four);
    std::size_t held = 0;
    for (int r = 0; r < 4; ++r) held += four.localSpheres[r];
    CHECK(held > 5);     // shared spheres are held by each sharer
    for (int r = 0; r < 4; ++r) CHECK(four.localSpheres[r] < 5);
}

TEST(sphere_set_only_ranks_sharing_a_sphere_exchange)
{
    // Four strips along x, 0.75 wide (radius 0.3). A message in a step goes
    // only between two ranks that share one sphere in that step or the one
    // before (a moving sphere's forcing is handed from its old sharers to its
    // new ones); ranks 0 and 2 share no sphere in steps 1 and 3, so they do
    // not exchange then
    const int n = 4;
    const Result strips = run(n, 1);
    compare(oneRank(), strips);
    const std::size_t steps = strips.forces.size();
    std::size_t sent = 0;
    for (std::size_t s = 0; s < steps; ++s)
    {
        std::set<std::pair<int, int>> allowed;
        for (const std::size_t t : {s, s > 0 ? s - 1 : s})
        {
            for (const auto& sphere : strips.sharers[t])
            {
                std::set<int> ranks(sphere.second.begin(), sphere.second.end());
                if (t != s && strips.sharers[s].count(sphere.first))
                {
                    ranks.insert(strips.sharers[s].at(sphere.first).begin(), strips.sharers[s].at(sphere.first).end());
                }
                for (const int a : ranks) for (const int b : ranks) allowed.insert({a, b});
            }
        }
        for (int r = 0; r < n; ++r)
        {
            for (const int to : strips.sentTo[n*s + r]) CHECK(allowed.count({r, to}) == 1);
            sent += strips.sentTo[n*s + r].size();
        }
    }
    CHECK(sent > 0);
    for (const std::size_t s : {std::size_t(0), std::size_t(2)})
    {
        CHECK(strips.sentTo[n*s + 0].count(2) == 0 && strips.sentTo[n*s + 2].count(0) == 0);
    }
}


// A sphere keeps its radius and a fixed one its place, and a free one never
// becomes FIXED: each rank decides alone whether stencils and sharers
// change, so such a change is refused (one line naming the particle, on
// every rank alike, before any exchange) rather than followed. A release,
// FIXED -> free, is taken (sphere_set_release_...)
TEST(sphere_set_refuses_a_changed_radius_a_fixed_position_or_a_free_sphere_fixed)
{
    const auto refused = [](wire::ParticleState first, wire::ParticleState changed, int ranks)
    {
        std::mutex lock;
        int threw = 0;
        testing::runRanks(ranks, [&](testing::StandInRank& comm)
        {
            std::vector<IndexBox> boxes;
            for (int r = 0; r < ranks; ++r)
            {
                std::vector<long> g;
                boxes.push_back(rankLattice(r, ranks, 1, g).localBox());
            }
            std::vector<long> globalOf;
            const UniformLattice lat = rankLattice(comm.rank(), ranks, 1, globalOf);
            const DeltaKernel kernel(DeltaKernel::Type::roma3);
            const SphereOwnership own(lat, kernel, boxes);
            const PointProbe::Domain domain{{0, 0, 0}, {nx*h, ny*h, nz*h}, {{true, false, false}}};
            SphereSet set(lat, kernel, 0.4, own, comm, Vec3{-0.75, 0, 0.65}, domain);
            set.update({first}, 1);
            try
            {
                set.update({changed}, 2);
            }
            catch (const std::runtime_error& e)
            {
                std::lock_guard<std::mutex> guard(lock);
                threw += std::string(e.what()).rfind("flags: particle 7 ", 0) == 0 ? 1 : 0;
            }
        });
        return threw == ranks ? 1 : threw == 0 ? 0 : -1;   // -1: the ranks disagree
    };
    const auto fixedAt = [](Vec3 c) { return sphere(7, c, {0, 0, 0}, true); };
    const auto freeAt = [](Vec3 c) { return sphere(7, c, {0.1, 0, 0}, false); };
    for (int ranks : {1, 2})
    {
        const Vec3 c{1.5, 1.0, 0.7};   // on the plane between the two ranks
        CHECK(refused(fixedAt(c), fixedAt({1.5, 1.0, 0.75}), ranks) == 1);   // a fixed one moved
        auto bigger = fixedAt(c);
        bigger.radius = 0.31;
        CHECK(refused(fixedAt(c), bigger, ranks) == 1);
        CHECK(refused(freeAt(c), fixedAt(c), ranks) == 1);                   // free -> FIXED
        CHECK(refused(fixedAt(c), fixedAt(c), ranks) == 0);                  // unchanged: taken
        CHECK(refused(fixedAt(c), freeAt(c), ranks) == 0);                   // released: taken
        CHECK(refused(fixedAt(c), freeAt({1.6, 1.0, 0.7}), ranks) == 0);     // released, moved
    }
}


// run.release_time: spheres held FIXED for two steps, then released in
// step 3, one where it stood (shared by every rank: on both split planes)
// and one moved in the same step into rank 1's reach (its sharers found
// again, its forcing handed on), then both move freely. Reference: the one-
// rank run of the same steps, to round-off (1e-12 of the largest force).
Steps releaseSteps()
{
    std::vector<wire::ParticleState> held =
    {
        sphere(20, {1.5, 1.0, 0.7}, {0, 0, 0}, true),     // on both split planes
        sphere(21, {0.9, 0.4, 0.75}, {0, 0, 0}, true),    // rank 0's alone
        sphere(22, {0.1, 0.5, 0.7}, {0, 0, 0}, true),     // stays fixed, across the periodic face
        sphere(23, {2.4, 1.5, 0.6}, {0.1, 0, 0}, false)   // free throughout
    };
    std::vector<wire::ParticleState> released = held;
    released[0] = sphere(20, {1.5, 1.0, 0.7}, {0, 0, 0}, false);      // released in place
    released[1] = sphere(21, {1.9, 0.45, 0.75}, {0.2, 0, 0}, false);  // released and moved
    released[3].position = Vec3{2.41, 1.5, 0.6};
    std::vector<wire::ParticleState> moving = released;
    moving[0].position = Vec3{1.55, 1.02, 0.7};
    moving[1].position = Vec3{1.95, 0.45, 0.75};
    moving[3].position = Vec3{2.42, 1.5, 0.6};
    return {held, held, released, moving};
}

const Result& oneRankRelease()
{
    static const Result r = run(1, 1, releaseSteps());
    return r;
}

TEST(sphere_set_release_on_one_rank_rebuilds_only_what_moved)
{
    const Result& one = oneRankRelease();
    CHECK(one.forces.size() == 4 && one.forces[3].size() == 4);
    // Step 1 builds everything; step 2 nothing moved; step 3 the moved
    // release and the free sphere (the one released in place keeps its
    // stencils: the same cells and weights); step 4 three moving spheres
    CHECK(one.cellsChanged == std::vector<int>({1, 0, 1, 1}));
    CHECK(one.handedOver == std::vector<long>({0, 0, 0, 0}));   // one rank: nobody to hand to
    for (const auto& step : one.forces)
    {
        for (const auto& f : step) CHECK(std::isfinite(f.force.x) && norm(f.force) > 0);
    }
}

TEST(sphere_set_release_on_two_and_four_ranks_equals_one_rank)
{
    const Result two = run(2, 1, releaseSteps());
    compare(oneRankRelease(), two);
    // The sphere released and moved in step 3 came into rank 1's reach:
    // its forcing was handed over in that step (and the free one's never)
    CHECK(two.handedOver == std::vector<long>({0, 0, 1, 0}));
    const Result four = run(2, 2, releaseSteps());
    compare(oneRankRelease(), four);
    CHECK(four.handedOver[2] >= 1);
}


// A set saved after a step and rebuilt from the file gives the forces of the
// set that went on: bit for bit (the same sums in the same order), on one
// rank and with a sphere shared by two
TEST(sphere_set_resumed_from_its_state_equals_uninterrupted)
{
    for (int px : {1, 2})
    {
        const Result straight = run(px, 1);
        for (std::size_t after : {std::size_t(1), std::size_t(2)})
        {
            const Result resumed = run(px, 1, movingSteps(), after);
            for (std::size_t s = 0; s < straight.forces.size(); ++s)
            {
                CHECK(straight.forces[s].size() == resumed.forces[s].size());
                for (std::size_t p = 0; p < straight.forces[s].size() && p < resumed.forces[s].size(); ++p)
                {
                    const auto& a = straight.forces[s][p];
                    const auto& b = resumed.forces[s][p];
                    CHECK(a.force.x == b.force.x && a.force.y == b.force.y && a.force.z == b.force.z);
                    CHECK(a.torque.x == b.torque.x && a.torque.y == b.torque.y && a.torque.z == b.torque.z);
                    CHECK(a.slipRms == b.slipRms);
                }
            }
            for (std::size_t c = 0; c < straight.su.size(); ++c)
            {
                CHECK(straight.su[c].x == resumed.su[c].x && straight.su[c].z == resumed.su[c].z);
            }
        }
    }
}
