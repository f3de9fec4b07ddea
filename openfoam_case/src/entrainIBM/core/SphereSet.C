#include "SphereSet.H"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>

namespace entrain
{

namespace
{

const double pi = 3.14159265358979323846;

// Per-sphere row of the end-of-step array: force, torque, slip, linear and
// angular solid momentum (written by the sphere's lowest sharer), and the
// probe's partial sums sum w u, sum w (added by every rank holding it)
const int rowWidth = 17;

bool contains(const std::vector<int>& sorted, int value)
{
    return std::binary_search(sorted.begin(), sorted.end(), value);
}

std::string where(const wire::ParticleState& s)
{
    std::ostringstream os;
    os << "particle " << s.id << " at (" << s.position.x << ", " << s.position.y
       << ", " << s.position.z << ")";
    return os.str();
}

} // namespace


SphereSet::SphereSet
(
    const UniformLattice& lattice,
    const DeltaKernel& kernel,
    double retraction,
    const SphereOwnership& ownership,
    SphereReduction& reduction,
    const Vec3& probeOffset,
    const PointProbe::Domain& domain
)
:
    lattice_(lattice),
    kernel_(kernel),
    retraction_(retraction),
    ownership_(ownership),
    reduction_(reduction),
    probeOffset_(probeOffset),
    domain_(domain),
    hasPrevious_(false),
    totalMarkers_(0),
    handedOver_(0),
    localCellsChanged_(false),
    markerStart_(1, 0)
{
    if (ownership.ranks() != reduction.ranks())
    {
        throw std::logic_error("SphereSet: one box per rank needed");
    }
}


std::shared_ptr<const SphereMarkers> SphereSet::shape(double radius)
{
    auto& s = shapes_[radius];
    if (!s)
    {
        s = std::make_shared<const SphereMarkers>(radius, lattice_.h(), retraction_);
    }
    return s;
}


std::vector<int> SphereSet::sharersOf(std::size_t s) const
{
    return std::vector<int>
    (
        sharerRank_.begin() + sharerStart_[s],
        sharerRank_.begin() + sharerStart_[s + 1]
    );
}


void SphereSet::update(const std::vector<wire::ParticleState>& states, long step)
{
    const bool first = states_.empty();
    const std::size_t n = states.size();
    if (!first && n != states_.size())
    {
        throw std::runtime_error
        (
            "count: STATES of step " + std::to_string(step) + " has "
          + std::to_string(n) + " particles; expected " + std::to_string(states_.size())
        );
    }
    if (first)
    {
        localOf_.assign(n, -1);
        previousLinear_.assign(n, Vec3{0, 0, 0});
        previousAngular_.assign(n, Vec3{0, 0, 0});
        totalMarkers_ = 0;
        for (const auto& s : states)
        {
            totalMarkers_ += SphereMarkers::count(s.radius, lattice_.h(), retraction_);
        }
    }
    const int me = reduction_.rank();
    handedOver_ = 0;

    // Spheres whose sharers may have changed: all the first time, then the
    // moving ones that moved (the rule of ParticleForcing::update)
    std::vector<int> changed;
    std::vector<std::vector<int>> newSharers;
    std::vector<int> oldS;
    // Forcing handed from the lowest former sharer to each new one
    std::map<int, std::vector<double>> send;
    std::map<int, std::vector<int>> expected;   // rank -> global spheres, in order
    for (std::size_t g = 0; g < n; ++g)
    {
        const auto& s = states[g];
        if (!first)
        {
            const auto& old = states_[g];
            if (s.id != old.id)
            {
                throw std::runtime_error
                (
                    "id: particle order changed in STATES of step " + std::to_string(step)
                );
            }
            // Every rank decides alone whether a sphere's sharers and stencils
            // change (here and in ParticleForcing::update), from the STATES
            // that every rank receives alike and the previous STATES: so all
            // decide the same. A radius, a fixed sphere's position or a
            // free sphere becoming FIXED is refused (the marker shape is the
            // first radius's, and a FIXED sphere's stencils are built once).
            // A release, FIXED -> free (run.release_time), is followed: the
            // sphere is taken as a moving one in this step, its sharers
            // found again from its new position and its forcing handed to
            // any new sharer, collectively, whether or not it moved.
            const bool fixedNow = s.flags & wire::flagFixed;
            const bool fixedBefore = old.flags & wire::flagFixed;
            const bool moved = norm(s.position - old.position) > 0;
            const bool released = fixedBefore && !fixedNow;
            const bool positionRefused = fixedBefore && fixedNow && moved;
            if ((fixedNow && !fixedBefore) || s.radius != old.radius || positionRefused)
            {
                throw std::runtime_error
                (
                    "flags: particle " + std::to_string(s.id) + " became FIXED, changed its radius"
                    " or, fixed, its position in STATES of step " + std::to_string(step)
                  + " (a sphere keeps its radius, a FIXED one its place, and only a release"
                    " FIXED -> free changes the flag)"
                );
            }
            if (!released && (fixedBefore || !moved)) continue;
        }
        changed.push_back(static_cast<int>(g));
        newSharers.emplace_back();
        ownership_.sharers(s.position, s.radius, newSharers.back());
        const std::vector<int>& now = newSharers.back();
        if (now.empty())
        {
            throw std::runtime_error
            (
                where(s) + ": its markers' kernel stencils reach no cell of the "
                "uniform box (refined_box); enlarge mesh.refinement_margin or "
                "mesh.refined_box"
            );
        }
        if (first) continue;
        const auto& old = states_[g];
        ownership_.sharers(old.position, old.radius, oldS);
        if (oldS.empty()) continue;
        const int sender = oldS.front();
        bool handed = false;
        for (int r : now)
        {
            if (contains(oldS, r)) continue;
            handed = true;
            if (me == sender)
            {
                const auto& F = local_[localOf_[g]].forcing();
                const double* d = &F[0].x;
                send[r].insert(send[r].end(), d, d + 3*F.size());
            }
            if (me == r)
            {
                expected[sender].push_back(static_cast<int>(g));
            }
        }
        handedOver_ += handed ? 1 : 0;
    }

    // The hand-over: one exchange with the ranks that send or receive
    std::vector<int> neighbours;
    for (const auto& kv : send) neighbours.push_back(kv.first);
    for (const auto& kv : expected)
    {
        if (!send.count(kv.first)) neighbours.push_back(kv.first);
    }
    std::sort(neighbours.begin(), neighbours.end());
    std::vector<std::vector<double>> out(neighbours.size()), in(neighbours.size());
    for (std::size_t i = 0; i < neighbours.size(); ++i)
    {
        const int r = neighbours[i];
        if (send.count(r)) out[i].swap(send[r]);
        long doubles = 0;
        if (expected.count(r))
        {
            for (int g : expected[r])
            {
                doubles += 3L*SphereMarkers::count(states[g].radius, lattice_.h(), retraction_);
            }
        }
        in[i].assign(doubles, 0.0);
    }
    reduction_.exchange(neighbours, out, in);
    std::map<int, std::vector<Vec3>> handed;   // global sphere -> its forcing
    for (std::size_t i = 0; i < neighbours.size(); ++i)
    {
        const int r = neighbours[i];
        if (!expected.count(r)) continue;
        std::size_t at = 0;
        for (int g : expected[r])
        {
            const int m = SphereMarkers::count(states[g].radius, lattice_.h(), retraction_);
            std::vector<Vec3>& F = handed[g];
            F.resize(m);
            for (int l = 0; l < m; ++l, at += 3)
            {
                F[l] = Vec3{in[i][at], in[i][at + 1], in[i][at + 2]};
            }
        }
    }

    // The new local set, in global order
    std::vector<int> global;
    std::vector<ParticleForcing> local;
    std::vector<int> sharerStart(1, 0), sharerRank;
    std::size_t c = 0;
    for (std::size_t g = 0; g < n; ++g)
    {
        const bool isChanged = c < changed.size() && changed[c] == static_cast<int>(g);
        const int was = localOf_[g];
        if (isChanged)
        {
            const std::vector<int>& now = newSharers[c++];
            if (contains(now, me))
            {
                if (was >= 0)
                {
                    local.push_back(std::move(local_[was]));
                }
                else
                {
                    local.emplace_back(states[g], shape(states[g].radius));
                    const auto it = handed.find(static_cast<int>(g));
                    if (it != handed.end()) local.back().forcing() = it->second;
                }
                global.push_back(static_cast<int>(g));
                sharerRank.insert(sharerRank.end(), now.begin(), now.end());
                sharerStart.push_back(static_cast<int>(sharerRank.size()));
            }
        }
        else if (was >= 0)
        {
            local.push_back(std::move(local_[was]));
            global.push_back(static_cast<int>(g));
            sharerRank.insert
            (
                sharerRank.end(),
                sharerRank_.begin() + sharerStart_[was],
                sharerRank_.begin() + sharerStart_[was + 1]
            );
            sharerStart.push_back(static_cast<int>(sharerRank.size()));
        }
    }
    std::fill(localOf_.begin(), localOf_.end(), -1);
    const bool setChanged = global != global_;
    global_.swap(global);
    local_.swap(local);
    sharerStart_.swap(sharerStart);
    sharerRank_.swap(sharerRank);
    markerStart_.assign(1, 0);
    rebuilt_.clear();
    for (std::size_t s = 0; s < local_.size(); ++s)
    {
        const int g = global_[s];
        localOf_[g] = static_cast<int>(s);
        if (local_[s].update(states[g], lattice_, kernel_))
        {
            rebuilt_.push_back(static_cast<int>(s));
        }
        markerStart_.push_back(markerStart_.back() + local_[s].markerCount());
    }
    localCellsChanged_ = setChanged || !rebuilt_.empty();

    // Probes of the spheres that moved (all the first time), held where
    // their stencils can reach
    std::vector<int> probeSharers;
    for (int g : changed)
    {
        const auto& s = states[g];
        const Vec3 X = s.position + (2*s.radius)*probeOffset_;
        ownership_.sharers(X, 0.0, probeSharers);
        if (contains(probeSharers, me))
        {
            probes_[g].build(X, lattice_, kernel_, domain_);
        }
        else
        {
            probes_.erase(g);
        }
    }
    states_ = states;
}


void SphereSet::combine
(
    const std::vector<int>& which,
    const std::vector<long>& offset,
    double* data
)
{
    const int me = reduction_.rank();
    std::map<int, std::vector<int>> shared;    // rank -> positions q in which
    for (std::size_t q = 0; q < which.size(); ++q)
    {
        const int s = which[q];
        for (int e = sharerStart_[s]; e < sharerStart_[s + 1]; ++e)
        {
            if (sharerRank_[e] != me) shared[sharerRank_[e]].push_back(static_cast<int>(q));
        }
    }
    if (shared.empty()) return;

    std::vector<int> neighbours;
    std::vector<std::vector<double>> out, in;
    for (const auto& kv : shared)
    {
        neighbours.push_back(kv.first);
        out.emplace_back();
        std::vector<double>& buffer = out.back();
        for (int q : kv.second)
        {
            buffer.insert(buffer.end(), data + offset[q], data + offset[q + 1]);
        }
        in.emplace_back(buffer.size(), 0.0);
    }
    reduction_.exchange(neighbours, out, in);

    // Each shared block: the sum over its sharers in ascending rank order
    std::vector<std::size_t> cursor(neighbours.size(), 0);
    std::vector<double> mine;
    for (std::size_t q = 0; q < which.size(); ++q)
    {
        const int s = which[q];
        if (sharerStart_[s + 1] - sharerStart_[s] < 2) continue;
        double* block = data + offset[q];
        const long len = offset[q + 1] - offset[q];
        mine.assign(block, block + len);
        std::fill(block, block + len, 0.0);
        for (int e = sharerStart_[s]; e < sharerStart_[s + 1]; ++e)
        {
            const int r = sharerRank_[e];
            const double* part;
            if (r == me)
            {
                part = mine.data();
            }
            else
            {
                const std::size_t i =
                    std::lower_bound(neighbours.begin(), neighbours.end(), r) - neighbours.begin();
                part = in[i].data() + cursor[i];
                cursor[i] += len;
            }
            for (long k = 0; k < len; ++k) block[k] += part[k];
        }
    }
}


void SphereSet::checkStencils()
{
    std::vector<long> offset(1, 0);
    std::vector<double> sums;
    for (int s : rebuilt_)
    {
        sums.push_back(local_[s].localWeightSum());
        sums.push_back(local_[s].localSolidVolume());
        offset.push_back(offset.back() + 2);
    }
    combine(rebuilt_, offset, sums.data());
    for (std::size_t q = 0; q < rebuilt_.size(); ++q)
    {
        const ParticleForcing& p = local_[rebuilt_[q]];
        const double expected = p.markerCount();
        const double R = p.state().radius;
        const double volume = 4.0/3.0*pi*R*R*R;
        // All stencil weights found (beyond-wall points renormalised away);
        // the covered volume may fall short only where a wall cuts the sphere
        if
        (
            std::fabs(sums[2*q] - expected) > 1e-8*expected
         || sums[2*q + 1] > 1.1*volume
         || sums[2*q + 1] < 0.5*volume
        )
        {
            throw std::runtime_error
            (
                where(p.state()) + ": its markers' kernel stencils reach cells "
                "outside the uniform box (refined_box); enlarge "
                "mesh.refinement_margin or mesh.refined_box"
            );
        }
    }
}


void SphereSet::interpolate(const Vec3* field, std::vector<Vec3>& atMarkers)
{
    atMarkers.assign(localMarkers(), Vec3{0, 0, 0});
    std::vector<int> all(local_.size());
    std::vector<long> offset(local_.size() + 1);
    for (std::size_t s = 0; s < local_.size(); ++s)
    {
        local_[s].interpolate(field, atMarkers.data() + markerStart_[s]);
        all[s] = static_cast<int>(s);
        offset[s] = 3*markerStart_[s];
    }
    offset[local_.size()] = 3*localMarkers();
    if (!atMarkers.empty())
    {
        combine(all, offset, &atMarkers[0].x);
    }
    else
    {
        combine(all, offset, nullptr);
    }
}


void SphereSet::refineForcing
(
    const Vec3* u,
    const Vec3* older,
    double ratio,
    double dt,
    int sweeps,
    Vec3* scratch
)
{
    std::vector<Vec3> uBase;
    interpolate(u, uBase);
    if (older)
    {
        std::vector<Vec3> uOlder;
        interpolate(older, uOlder);
        for (std::size_t m = 0; m < uBase.size(); ++m)
        {
            uBase[m] = (1 + ratio)*uBase[m] - ratio*uOlder[m];
        }
    }

    // Forcing increments of this corrector, refined by sweeps in which the
    // effect of the increment on u is taken as dt*spread(dF)
    const long nm = localMarkers();
    std::vector<Vec3> dF(nm, Vec3{0, 0, 0});
    std::vector<Vec3> uCorr(nm, Vec3{0, 0, 0});
    for (int sweep = 0; sweep < sweeps; ++sweep)
    {
        if (sweep > 0)
        {
            for (const auto& p : local_) p.clear(scratch);
            for (std::size_t s = 0; s < local_.size(); ++s)
            {
                local_[s].spread(dF.data() + markerStart_[s], dt, scratch);
            }
            interpolate(scratch, uCorr);
        }
        for (std::size_t s = 0; s < local_.size(); ++s)
        {
            const ParticleForcing& p = local_[s];
            const long at = markerStart_[s];
            for (int l = 0; l < p.markerCount(); ++l)
            {
                dF[at + l] += (1.0/dt)*(p.desiredVelocity(l) - uBase[at + l] - uCorr[at + l]);
            }
        }
    }
    for (std::size_t s = 0; s < local_.size(); ++s)
    {
        auto& F = local_[s].forcing();
        const long at = markerStart_[s];
        for (std::size_t l = 0; l < F.size(); ++l) F[l] += dF[at + l];
    }
    for (const auto& p : local_) p.clear(scratch);
}


void SphereSet::spreadForcing(Vec3* su) const
{
    for (const auto& p : local_) p.spread(p.forcing().data(), 1.0, su);
}


void SphereSet::addSolidFraction(double* alpha) const
{
    for (const auto& p : local_) p.addSolidFraction(alpha);
}


void SphereSet::imposeRigidMotion(Vec3* U) const
{
    for (const auto& p : local_) p.imposeRigidMotion(U);
}


void SphereSet::momenta(const Vec3* u, bool rigidInterior, std::vector<double>& out)
{
    out.assign(6*local_.size(), 0.0);
    std::vector<int> all(local_.size());
    std::vector<long> offset(local_.size() + 1);
    for (std::size_t s = 0; s < local_.size(); ++s)
    {
        all[s] = static_cast<int>(s);
        offset[s] = 6*static_cast<long>(s);
        const auto& st = local_[s].state();
        Vec3 lin, ang;
        if (rigidInterior)
        {
            // Uhlmann (2005): the fluid inside moves with the particle, so
            // its momentum per unit density is V u_p and (2/5) R^2 V omega_p
            const double V = 4.0/3.0*pi*st.radius*st.radius*st.radius;
            lin = V*st.velocity;
            ang = (0.4*st.radius*st.radius*V)*st.angularVelocity;
        }
        else
        {
            local_[s].solidMomentum(u, lin, ang);
        }
        for (int a = 0; a < 3; ++a)
        {
            out[6*s + a] = lin[a];
            out[6*s + 3 + a] = ang[a];
        }
    }
    offset[local_.size()] = 6*static_cast<long>(local_.size());
    if (!rigidInterior)
    {
        combine(all, offset, out.data());
    }
}


void SphereSet::startMomentum(const Vec3* u, bool rigidInterior)
{
    if (hasPrevious_) return;
    std::vector<double> mine;
    momenta(u, rigidInterior, mine);
    std::vector<double> rows(6*states_.size(), 0.0);
    const int me = reduction_.rank();
    for (std::size_t s = 0; s < local_.size(); ++s)
    {
        if (sharerRank_[sharerStart_[s]] != me) continue;    // its lowest sharer writes
        std::copy(&mine[6*s], &mine[6*s] + 6, &rows[6*global_[s]]);
    }
    reduction_.sumAll(rows);
    for (std::size_t g = 0; g < states_.size(); ++g)
    {
        previousLinear_[g] = Vec3{rows[6*g], rows[6*g + 1], rows[6*g + 2]};
        previousAngular_[g] = Vec3{rows[6*g + 3], rows[6*g + 4], rows[6*g + 5]};
    }
    hasPrevious_ = true;
}


void SphereSet::saveTo(RestartState& state) const
{
    state.states = states_;
    state.previousLinear = previousLinear_;
    state.previousAngular = previousAngular_;
    state.localSphere.assign(global_.begin(), global_.end());
    state.forcing.clear();
    for (const auto& p : local_) state.forcing.push_back(p.forcing());
}


void SphereSet::resume(const RestartState& state)
{
    if (!states_.empty())
    {
        throw std::runtime_error("restart: the sphere set was already in use");
    }
    update(state.states, static_cast<long>(state.step));
    if (state.previousLinear.size() != states_.size() || state.previousAngular.size() != states_.size())
    {
        throw std::runtime_error
        (
            "restart: the state holds " + std::to_string(state.previousLinear.size())
          + " spheres; STATES has " + std::to_string(states_.size())
        );
    }
    if (state.localSphere.size() != global_.size()
     || !std::equal(global_.begin(), global_.end(), state.localSphere.begin()))
    {
        throw std::runtime_error
        (
            "restart: this rank held " + std::to_string(state.localSphere.size())
          + " spheres at the checkpoint and " + std::to_string(global_.size())
          + " now (another decomposition?)"
        );
    }
    for (std::size_t s = 0; s < local_.size(); ++s)
    {
        if (state.forcing[s].size() != local_[s].forcing().size())
        {
            throw std::runtime_error
            (
                "restart: sphere " + std::to_string(states_[global_[s]].id) + " had "
              + std::to_string(state.forcing[s].size()) + " markers; now "
              + std::to_string(local_[s].forcing().size())
            );
        }
        local_[s].forcing() = state.forcing[s];
    }
    previousLinear_ = state.previousLinear;
    previousAngular_ = state.previousAngular;
    hasPrevious_ = true;
}


std::vector<wire::ParticleForce> SphereSet::forces
(
    const Vec3* u,
    double dt,
    double rhoFluid,
    bool rigidInterior
)
{
    // Slip left at the markers, and the solid momentum now
    std::vector<Vec3> uMarkers;
    interpolate(u, uMarkers);
    std::vector<double> mine;
    momenta(u, rigidInterior, mine);

    std::vector<double> rows(rowWidth*states_.size(), 0.0);
    const int me = reduction_.rank();
    for (std::size_t s = 0; s < local_.size(); ++s)
    {
        if (sharerRank_[sharerStart_[s]] != me) continue;    // its lowest sharer writes
        const ParticleForcing& p = local_[s];
        const int g = global_[s];
        Vec3 fSum, tSum;
        p.forcingSums(fSum, tSum);
        const Vec3 lin{mine[6*s], mine[6*s + 1], mine[6*s + 2]};
        const Vec3 ang{mine[6*s + 3], mine[6*s + 4], mine[6*s + 5]};
        double slip2 = 0;
        for (int l = 0; l < p.markerCount(); ++l)
        {
            const Vec3 d = p.desiredVelocity(l) - uMarkers[markerStart_[s] + l];
            slip2 += dot(d, d);
        }
        const Vec3 force = rhoFluid*((-1.0)*fSum + (1.0/dt)*(lin - previousLinear_[g]));
        const Vec3 torque = rhoFluid*((-1.0)*tSum + (1.0/dt)*(ang - previousAngular_[g]));
        double* row = &rows[rowWidth*g];
        for (int a = 0; a < 3; ++a)
        {
            row[a] = force[a];
            row[3 + a] = torque[a];
            row[7 + a] = lin[a];
            row[10 + a] = ang[a];
        }
        row[6] = std::sqrt(slip2/p.markerCount());
    }
    for (const auto& kv : probes_)
    {
        Vec3 weighted;
        double weight;
        kv.second.partialSums(u, weighted, weight);
        double* row = &rows[rowWidth*kv.first];
        for (int a = 0; a < 3; ++a) row[13 + a] = weighted[a];
        row[16] = weight;
    }
    reduction_.sumAll(rows);

    std::vector<wire::ParticleForce> result(states_.size());
    for (std::size_t g = 0; g < states_.size(); ++g)
    {
        const double* row = &rows[rowWidth*g];
        auto& f = result[g];
        f.id = states_[g].id;
        f.force = Vec3{row[0], row[1], row[2]};
        f.torque = Vec3{row[3], row[4], row[5]};
        f.slipRms = row[6];
        f.probeVelocity = PointProbe::fromSums(Vec3{row[13], row[14], row[15]}, row[16]);
        previousLinear_[g] = Vec3{row[7], row[8], row[9]};
        previousAngular_[g] = Vec3{row[10], row[11], row[12]};
    }
    return result;
}

} // namespace entrain
