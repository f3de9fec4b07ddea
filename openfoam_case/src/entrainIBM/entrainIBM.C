/*---------------------------------------------------------------------------*\
  entrain: particle-resolved sediment transport
\*---------------------------------------------------------------------------*/

#include "entrainIBM.H"
#include "fvMatrices.H"
#include "addToRunTimeSelectionTable.H"
#include "boundBox.H"
#include "fvcSurfaceIntegrate.H"

#include <cmath>
#include <sstream>

static_assert
(
    sizeof(Foam::vector) == sizeof(entrain::Vec3),
    "Foam::vector and entrain::Vec3 must share their layout"
);

// * * * * * * * * * * * * * Static Member Functions * * * * * * * * * * * * //

namespace Foam
{
namespace fv
{
    defineTypeNameAndDebug(entrainIBM, 0);
    addToRunTimeSelectionTable(option, entrainIBM, dictionary);
}
}

namespace
{

inline const entrain::Vec3* asVec3(const Foam::vector* p)
{
    return reinterpret_cast<const entrain::Vec3*>(p);
}

inline entrain::Vec3* asVec3(Foam::vector* p)
{
    return reinterpret_cast<entrain::Vec3*>(p);
}

inline entrain::Vec3 toVec3(const Foam::vector& v)
{
    return {v.x(), v.y(), v.z()};
}

inline Foam::vector toVector(const entrain::Vec3& v)
{
    return Foam::vector(v.x, v.y, v.z);
}

// Doubles per particle when states are broadcast to all processors
const int stateWidth = 14;

} // namespace


// * * * * * * * * * * * * Private Member Functions  * * * * * * * * * * * * //

void Foam::fv::entrainIBM::fail(const std::string& reason) const
{
    FatalErrorInFunction
        << "entrainIBM: " << reason.c_str() << exit(FatalError);
    std::abort();   // not reached
}


void Foam::fv::entrainIBM::readSettings(const dictionary& dict)
{
    rhoFluid_ = dict.get<scalar>("rhoFluid");
    try
    {
        kernel_ = entrain::DeltaKernel::fromName(dict.get<word>("kernel"));
    }
    catch (const std::exception& e)
    {
        fail(e.what());
    }
    forcingIterations_ = dict.lookupOrDefault<label>("forcingIterations", 2);
    retraction_ = dict.lookupOrDefault<scalar>("retraction", 0.4);
    courantLimit_ = dict.lookupOrDefault<scalar>("courantLimit", 0);
    {
        const word interior = dict.lookupOrDefault<word>("internalFluid", "eulerian");
        if (interior != "eulerian" && interior != "rigid")
        {
            fail("internalFluid: got '" + interior + "'; accepted: eulerian or rigid");
        }
        rigidInterior_ = interior == "rigid";
    }
    cellSize_ = dict.get<scalar>("cellSize");
    boxMin_ = dict.get<vector>("uniformBoxMin");
    boxMax_ = dict.get<vector>("uniformBoxMax");
    domainMin_ = dict.get<vector>("domainMin");
    domainMax_ = dict.get<vector>("domainMax");
    probeOffset_ = dict.get<vector>("probeOffset");
    timeout_ = dict.lookupOrDefault<scalar>("exchangeTimeout", 120);
    adaptive_ = mesh_.time().controlDict().lookupOrDefault<bool>
    (
        "entrainAdaptiveTimeStep", false
    );

    periodic_ = {{false, false, false}};
    for (const word& axis : dict.lookupOrDefault<wordList>("periodicAxes", wordList()))
    {
        if (axis == "x") periodic_[0] = true;
        else if (axis == "y") periodic_[1] = true;
        else if (axis == "z") periodic_[2] = true;
        else fail("periodicAxes: got '" + axis + "'; accepted: x, y, z");
    }
    if (forcingIterations_ < 1)
    {
        fail("forcingIterations: must be >= 1");
    }
    if (rhoFluid_ <= 0 || cellSize_ <= 0)
    {
        fail("rhoFluid and cellSize must be positive");
    }

    const dictionary& pimple = mesh_.solutionDict().subDict("PIMPLE");
    nCorrectors_ = pimple.lookupOrDefault<label>("nCorrectors", 1);
    momentumPredictor_ = pimple.lookupOrDefault<bool>("momentumPredictor", true);
}


void Foam::fv::entrainIBM::buildLattice()
{
    try
    {
        lattice_.reset
        (
            new entrain::UniformLattice
            (
                toVec3(boxMin_), toVec3(boxMax_), cellSize_, periodic_
            )
        );
    }
    catch (const std::exception& e)
    {
        fail(e.what());
    }

    // Box faces on the domain's walls: no fluid beyond them
    std::array<bool, 3> below, above;
    for (int a = 0; a < 3; ++a)
    {
        const scalar tol = 1e-6*cellSize_;
        below[a] = mag(boxMin_[a] - domainMin_[a]) < tol;
        above[a] = mag(boxMax_[a] - domainMax_[a]) < tol;
    }
    lattice_->setWalls(below, above);

    // One pass over the local cells: register those of the uniform box
    const pointField& points = mesh_.points();
    const cellList& cells = mesh_.cells();
    const faceList& faces = mesh_.faces();
    const vectorField& C = mesh_.C().primitiveField();
    const boundBox box(boxMin_, boxMax_);
    const scalar tol = 1e-6*cellSize_;
    label rejected = 0;

    forAll(cells, celli)
    {
        const point& c = C[celli];
        if
        (
            c.x() < boxMin_.x() || c.x() > boxMax_.x()
         || c.y() < boxMin_.y() || c.y() > boxMax_.y()
         || c.z() < boxMin_.z() || c.z() > boxMax_.z()
        )
        {
            continue;
        }
        const boundBox bb(cells[celli].points(faces, points), false);
        const vector span = bb.span();
        const bool hex = cells[celli].size() == 6;
        const bool ok = hex && lattice_->insert(celli, toVec3(c), toVec3(span));
        if (!ok && bb.min() > (boxMin_ - vector::one*tol) && bb.max() < (boxMax_ + vector::one*tol))
        {
            ++rejected;
        }
    }

    label found = lattice_->localCells();
    reduce(found, sumOp<label>());
    reduce(rejected, sumOp<label>());
    if (found != lattice_->total() || rejected)
    {
        fail
        (
            "the mesh is not uniform in uniformBoxMin/uniformBoxMax: found "
          + std::to_string(found) + " cubes of size cellSize out of "
          + std::to_string(lattice_->total()) + " (" + std::to_string(rejected)
          + " other cells inside the box). The markers need uniform cells:"
            " render the case with entrain case."
        );
    }
    Info<< "entrainIBM: uniform box " << boxMin_ << " to " << boxMax_
        << ", " << found << " cells of " << cellSize_ << " m, kernel "
        << kernel_.name().c_str() << ", " << forcingIterations_
        << " forcing iterations per corrector" << endl;
}


void Foam::fv::entrainIBM::receiveStates
(
    const label step,
    std::vector<entrain::wire::ParticleState>& states,
    scalar& time,
    bool& final
)
{
    entrain::PhaseTimes::Scope exchangeTimer(times_, entrain::PhaseTimes::exchange);
    List<scalar> packed;
    if (Pstream::master())
    {
        try
        {
            const entrain::Message m =
                exchange_->receive(entrain::wire::Kind::states, step);
            states = entrain::wire::decodeStates(m.header, m.payload.data());
            time = m.header.time;
            final = (m.header.flags & entrain::wire::flagFinal) != 0;
        }
        catch (const std::exception& e)
        {
            fail(e.what());
        }
        // The time and the FINAL flag first, then the particles
        packed.setSize(2 + stateWidth*states.size());
        packed[0] = time;
        packed[1] = final ? 1 : 0;
        label k = 2;
        for (const auto& s : states)
        {
            packed[k++] = scalar(s.id);
            packed[k++] = scalar(s.flags);
            packed[k++] = s.radius;
            for (int a = 0; a < 3; ++a) packed[k++] = s.position[a];
            for (int a = 0; a < 3; ++a) packed[k++] = s.velocity[a];
            for (int a = 0; a < 3; ++a) packed[k++] = s.angularVelocity[a];
        }
    }
    Pstream::scatter(packed);
    if (!Pstream::master())
    {
        time = packed[0];
        final = packed[1] != 0;
        states.resize((packed.size() - 2)/stateWidth);
        label k = 2;
        for (auto& s : states)
        {
            s.id = static_cast<std::int64_t>(packed[k++]);
            s.flags = static_cast<std::uint32_t>(packed[k++]);
            s.radius = packed[k++];
            for (int a = 0; a < 3; ++a) s.position[a] = packed[k++];
            for (int a = 0; a < 3; ++a) s.velocity[a] = packed[k++];
            for (int a = 0; a < 3; ++a) s.angularVelocity[a] = packed[k++];
        }
    }
}


void Foam::fv::entrainIBM::beginStep()
{
    if (timeIndex_ >= 0 && !forcesSent_)
    {
        fail
        (
            "step " + std::to_string(step_) + " ended before its forces were "
            "sent: the PIMPLE dictionary (nCorrectors, momentumPredictor) "
            "changed during the run or the solver is not pimpleFoam"
        );
    }
    timeIndex_ = mesh_.time().timeIndex();
    ++step_;
    finalCorrects_ = 0;
    forcesSent_ = false;
    firstCorrector_ = true;

    // STATES(1) is received here; every later one at the end of the step
    // before (endStep), which in adaptive mode set this step's deltaT from it
    std::vector<entrain::wire::ParticleState> states;
    scalar time = 0;
    if (held_)
    {
        states.swap(heldStates_);
        time = heldTime_;
        finalStep_ = heldFinal_;
        held_ = false;
    }
    else
    {
        receiveStates(step_, states, time, finalStep_);
    }
    if (adaptive_)
    {
        const scalar now = mesh_.time().value();
        const scalar dt = mesh_.time().deltaTValue();
        if (!(mag(time - now) <= 1e-6*dt))
        {
            std::ostringstream os;
            os.precision(17);
            os << "time: STATES(" << step_ << ") is for t = " << time
               << " s; the fluid's step " << step_ << " ends at t = " << now
               << " s (entrainAdaptiveTimeStep: the coupler's times set the step;"
                  " controlDict deltaT must be its first step)";
            fail(os.str());
        }
    }
    entrain::PhaseTimes::Scope markersTimer(times_, entrain::PhaseTimes::markers);
    times_.countStep();
    bool initialiseInterior = false;

    if (particles_.empty())
    {
        for (const auto& s : states)
        {
            auto& shape = shapes_[s.radius];
            if (!shape)
            {
                try
                {
                    shape = std::make_shared<const entrain::SphereMarkers>
                    (
                        s.radius, cellSize_, retraction_
                    );
                }
                catch (const std::exception& e)
                {
                    fail(e.what());
                }
            }
            particles_.emplace_back(s, shape);
        }
        probes_.resize(particles_.size());
        Info<< "entrainIBM: " << label(particles_.size()) << " particles, "
            << totalMarkers() << " markers" << endl;
        initialiseInterior = true;
    }
    else if (states.size() != particles_.size())
    {
        fail
        (
            "count: STATES of step " + std::to_string(step_) + " has "
          + std::to_string(states.size()) + " particles; expected "
          + std::to_string(particles_.size())
        );
    }

    bool rebuilt = false;
    for (std::size_t p = 0; p < particles_.size(); ++p)
    {
        if (states[p].id != particles_[p].state().id)
        {
            fail("id: particle order changed in STATES of step " + std::to_string(step_));
        }
        if (particles_[p].update(states[p], *lattice_, kernel_))
        {
            buildProbe(p);
            rebuilt = true;
        }
    }
    if (rebuilt)
    {
        checkStencils();
    }

    // Initial condition: the fluid inside each sphere moves with it (at the
    // current and the old time level, so that no impulse appears in ddt)
    if (initialiseInterior)
    {
        volVectorField& U =
            const_cast<volVectorField&>(mesh_.lookupObject<volVectorField>("U"));
        for (const auto& p : particles_)
        {
            p.imposeRigidMotion(asVec3(U.primitiveFieldRef().data()));
            p.imposeRigidMotion(asVec3(U.oldTime().primitiveFieldRef().data()));
        }
        U.correctBoundaryConditions();
    }

    // Solid momentum at the start of the first step
    const volVectorField& U = mesh_.lookupObject<volVectorField>("U");
    List<vector> momentum;
    solidMomenta(asVec3(U.primitiveField().cdata()), momentum);
    for (std::size_t p = 0; p < particles_.size(); ++p)
    {
        if (particles_[p].hasPrevious) continue;
        particles_[p].previousLinear = toVec3(momentum[2*p]);
        particles_[p].previousAngular = toVec3(momentum[2*p + 1]);
        particles_[p].hasPrevious = true;
    }
}


void Foam::fv::entrainIBM::checkStencils() const
{
    List<scalar> sums(2*particles_.size(), Zero);
    for (std::size_t p = 0; p < particles_.size(); ++p)
    {
        sums[2*p] = particles_[p].localWeightSum();
        sums[2*p + 1] = particles_[p].localSolidVolume();
    }
    Pstream::listCombineGather(sums, plusEqOp<scalar>());
    Pstream::listCombineScatter(sums);
    for (std::size_t p = 0; p < particles_.size(); ++p)
    {
        const auto& s = particles_[p].state();
        const scalar expected = particles_[p].markerCount();
        const scalar volume = 4.0/3.0*constant::mathematical::pi*pow3(s.radius);
        // All stencil weights found (beyond-wall points renormalised away);
        // the covered volume may fall short only where a wall cuts the sphere
        if
        (
            mag(sums[2*p] - expected) > 1e-8*expected
         || sums[2*p + 1] > 1.1*volume
         || sums[2*p + 1] < 0.5*volume
        )
        {
            fail
            (
                "particle " + std::to_string(s.id) + " at ("
              + std::to_string(s.position.x) + ", " + std::to_string(s.position.y)
              + ", " + std::to_string(s.position.z) + "): its markers' kernel "
                "stencils reach cells outside the uniform box (refined_box); "
                "enlarge mesh.refinement_margin or mesh.refined_box"
            );
        }
    }
}


void Foam::fv::entrainIBM::solidMomenta
(
    const entrain::Vec3* u,
    List<vector>& momentum
) const
{
    momentum.setSize(2*particles_.size());
    momentum = Zero;
    if (rigidInterior_)
    {
        // Uhlmann (2005): the fluid inside moves with the particle, so its
        // momentum per unit density is V u_p and (2/5) R^2 V omega_p
        for (std::size_t p = 0; p < particles_.size(); ++p)
        {
            const auto& s = particles_[p].state();
            const scalar volume = 4.0/3.0*constant::mathematical::pi*pow3(s.radius);
            momentum[2*p] = volume*toVector(s.velocity);
            momentum[2*p + 1] = 0.4*sqr(s.radius)*volume*toVector(s.angularVelocity);
        }
        return;
    }
    for (std::size_t p = 0; p < particles_.size(); ++p)
    {
        entrain::Vec3 lin, ang;
        particles_[p].solidMomentum(u, lin, ang);
        momentum[2*p] = toVector(lin);
        momentum[2*p + 1] = toVector(ang);
    }
    Pstream::listCombineGather(momentum, plusEqOp<vector>());
    Pstream::listCombineScatter(momentum);
}


void Foam::fv::entrainIBM::buildProbe(const std::size_t p)
{
    const auto& s = particles_[p].state();
    const entrain::PointProbe::Domain domain{toVec3(domainMin_), toVec3(domainMax_), periodic_};
    probes_[p].build
    (
        s.position + (2*s.radius)*toVec3(probeOffset_), *lattice_, kernel_, domain
    );
}


void Foam::fv::entrainIBM::probeVelocities
(
    const entrain::Vec3* u,
    List<vector>& out
) const
{
    // Per particle: sum w u (3) and sum w (1) over this processor's part of
    // the stencil, added over processors as the other per-particle sums
    List<scalar> sums(4*probes_.size(), Zero);
    for (std::size_t p = 0; p < probes_.size(); ++p)
    {
        entrain::Vec3 weighted;
        double weight;
        probes_[p].partialSums(u, weighted, weight);
        for (int a = 0; a < 3; ++a) sums[4*p + a] = weighted[a];
        sums[4*p + 3] = weight;
    }
    Pstream::listCombineGather(sums, plusEqOp<scalar>());
    out.setSize(probes_.size());
    for (std::size_t p = 0; p < probes_.size(); ++p)
    {
        const entrain::Vec3 weighted{sums[4*p], sums[4*p + 1], sums[4*p + 2]};
        out[p] = toVector(probes_[p].value(weighted, sums[4*p + 3]));
    }
}


Foam::label Foam::fv::entrainIBM::totalMarkers() const
{
    label n = 0;
    for (const auto& p : particles_) n += p.markerCount();
    return n;
}


void Foam::fv::entrainIBM::interpolateAll
(
    const entrain::Vec3* field,
    List<vector>& out
) const
{
    out = Zero;
    label offset = 0;
    for (const auto& p : particles_)
    {
        p.interpolate(field, asVec3(out.data() + offset));
        offset += p.markerCount();
    }
    Pstream::listCombineGather(out, plusEqOp<vector>());
    Pstream::listCombineScatter(out);
}


void Foam::fv::entrainIBM::refineForcing(const volVectorField& U)
{
    const scalar dt = mesh_.time().deltaTValue();
    const label nm = totalMarkers();
    const entrain::Vec3* u = asVec3(U.primitiveField().cdata());

    // Velocity at the markers from the latest iterate of U
    List<vector> uBase(nm);
    interpolateAll(u, uBase);

    // In the first corrector of a step U is still the last step's velocity,
    // and the forcing kept from that step will change it again by about as
    // much as it changed in that step: extrapolate at the markers' current
    // positions, u(n) ~ u(n-1) + r (u(n-1) - u(n-2)), r = dt(n)/dt(n-1)
    // (at a fixed step r = 1 and this is 2 u(n-1) - u(n-2) to the bit). Without this the
    // kept forcing and its correction e/dt form an undamped double
    // integrator (the slip oscillates over several steps after a change of
    // the rigid velocity).
    if (firstCorrector_)
    {
        if (step_ > 1)
        {
            List<vector> uOlder(nm);
            interpolateAll(previousU_.data(), uOlder);
            const scalar r = dt/mesh_.time().deltaT0Value();
            forAll(uBase, m)
            {
                uBase[m] = (1 + r)*uBase[m] - r*uOlder[m];
            }
        }
        std::copy(u, u + mesh_.nCells(), previousU_.begin());
    }

    // Forcing increments of this corrector, refined by sweeps in which the
    // effect of the increment on u is taken as dt*spread(dF)
    List<vector> dF(nm, Zero);
    List<vector> uCorr(nm, Zero);
    entrain::Vec3* scratch = scratch_.data();

    for (label sweep = 0; sweep < forcingIterations_; ++sweep)
    {
        if (sweep > 0)
        {
            for (const auto& p : particles_) p.clear(scratch);
            label offset = 0;
            for (const auto& p : particles_)
            {
                p.spread(asVec3(dF.cdata() + offset), dt, scratch);
                offset += p.markerCount();
            }
            interpolateAll(scratch, uCorr);
        }
        label offset = 0;
        for (const auto& p : particles_)
        {
            for (int l = 0; l < p.markerCount(); ++l)
            {
                const vector ud = toVector(p.desiredVelocity(l));
                dF[offset + l] += (ud - uBase[offset + l] - uCorr[offset + l])/dt;
            }
            offset += p.markerCount();
        }
    }

    label offset = 0;
    for (auto& p : particles_)
    {
        auto& F = p.forcing();
        for (int l = 0; l < p.markerCount(); ++l)
        {
            F[l] += toVec3(dF[offset + l]);
        }
        offset += p.markerCount();
    }
    for (const auto& p : particles_) p.clear(scratch);
}


Foam::scalar Foam::fv::entrainIBM::checkCourant(scalar dt) const
{
    // The Courant number as pimpleFoam reports it: half the summed face
    // flux magnitudes of a cell over its volume, times dt
    const surfaceScalarField& phi = mesh_.lookupObject<surfaceScalarField>("phi");
    const scalarField co
    (
        0.5*dt*fvc::surfaceSum(mag(phi))().primitiveField()/mesh_.V().field()
    );
    const label worst = co.size() ? findMax(co) : -1;
    const scalar local = worst >= 0 ? co[worst] : 0;
    const scalar coMax = returnReduce(local, maxOp<scalar>());
    if (courantLimit_ > 0 && coMax > courantLimit_)
    {
        std::ostringstream os;
        os.precision(3);
        os << "unstable: the fluid Courant number " << coMax << " exceeds its limit "
           << courantLimit_ << " (run.max_courant)";
        if (local == coMax)
        {
            const vector& c = mesh_.C()[worst];
            os << " at (" << c.x() << ", " << c.y() << ", " << c.z() << ") m";
        }
        fail(os.str());
    }
    return coMax;
}


void Foam::fv::entrainIBM::endStep(const volVectorField& U)
{
    const scalar dt = mesh_.time().deltaTValue();
    const entrain::Vec3* u = asVec3(U.primitiveField().cdata());
    // Every step: the coupler's adaptive step follows it (FORCES carries it)
    courant_ = checkCourant(dt);
    entrain::PhaseTimes::Scope forcesTimer(times_, entrain::PhaseTimes::forces);

    // Slip left at the markers
    List<vector> uMarkers(totalMarkers());
    interpolateAll(u, uMarkers);

    // Solid momentum now
    List<vector> momentum;
    solidMomenta(u, momentum);

    // The fluid velocity at each probe (meaningful on the master, which sends)
    List<vector> probe;
    probeVelocities(u, probe);

    std::vector<entrain::wire::ParticleForce> forces(particles_.size());
    label offset = 0;
    scalar maxSlip = 0;
    for (std::size_t p = 0; p < particles_.size(); ++p)
    {
        auto& P = particles_[p];
        entrain::Vec3 fSum, tSum;
        P.forcingSums(fSum, tSum);
        const entrain::Vec3 lin = toVec3(momentum[2*p]);
        const entrain::Vec3 ang = toVec3(momentum[2*p + 1]);

        scalar slip2 = 0;
        for (int l = 0; l < P.markerCount(); ++l)
        {
            slip2 += magSqr(toVector(P.desiredVelocity(l)) - uMarkers[offset + l]);
        }
        offset += P.markerCount();

        auto& f = forces[p];
        f.id = P.state().id;
        f.force = rhoFluid_*(-1.0*fSum + (1.0/dt)*(lin - P.previousLinear));
        f.torque = rhoFluid_*(-1.0*tSum + (1.0/dt)*(ang - P.previousAngular));
        f.slipRms = std::sqrt(slip2/P.markerCount());
        f.probeVelocity = toVec3(probe[p]);
        maxSlip = max(maxSlip, f.slipRms);

        P.previousLinear = lin;
        P.previousAngular = ang;
    }

    forcesTimer.stop();
    if (Pstream::master())
    {
        entrain::PhaseTimes::Scope exchangeTimer(times_, entrain::PhaseTimes::exchange);
        try
        {
            exchange_->send
            (
                entrain::wire::encodeForces
                (
                    step_, mesh_.time().value(), forces, courant_
                )
            );
        }
        catch (const std::exception& e)
        {
            fail(e.what());
        }
    }
    forcesSent_ = true;
    if (finalStep_)
    {
        writeTimes();
    }

    if (!forces.empty())
    {
        Info<< "entrainIBM: step " << step_ << " F[0] = "
            << toVector(forces[0].force) << " N, max slip " << maxSlip
            << " m/s" << endl;
    }

    // STATES(n+1) now, unless this was the last step: in adaptive mode its
    // time sets the next step before pimpleFoam advances the clock
    if (!finalStep_)
    {
        receiveStates(step_ + 1, heldStates_, heldTime_, heldFinal_);
        held_ = true;
        if (adaptive_)
        {
            const scalar now = mesh_.time().value();
            const scalar next = heldTime_ - now;
            if (!std::isfinite(next) || !(next > 0))
            {
                std::ostringstream os;
                os.precision(17);
                os << "time: STATES(" << step_ + 1 << ") is for t = " << heldTime_
                   << " s, which does not follow the fluid's t = " << now
                   << " s; accepted: a later, finite time";
                fail(os.str());
            }
            const_cast<Time&>(mesh_.time()).setDeltaT(next, false);
            Info<< "entrainIBM: step " << step_ << " Courant " << courant_
                << ", next step " << next << " s" << endl;
        }
    }
}


void Foam::fv::entrainIBM::writeTimes() const
{
    // Every rank gets here: the endStep of the step whose STATES had FINAL
    entrain::PhaseTimes reduced(times_);
    for (int p = 0; p < entrain::PhaseTimes::nPhases; ++p)
    {
        const auto phase = entrain::PhaseTimes::Phase(p);
        reduced.set(phase, returnReduce(times_.seconds(phase), maxOp<scalar>()));
    }
    if (Pstream::master())
    {
        const fileName path = mesh_.time().globalPath()/"entrainIBM-times.json";
        try
        {
            entrain::PhaseTimes::writeFile(path, reduced.json(Pstream::nProcs()));
        }
        catch (const std::exception& e)
        {
            // Not fatal: the coupler reports the library's times as unavailable
            WarningInFunction << "entrainIBM: " << e.what() << endl;
        }
    }
}


// * * * * * * * * * * * * * * * * Constructors  * * * * * * * * * * * * * * //

Foam::fv::entrainIBM::entrainIBM
(
    const word& name,
    const word& modelType,
    const dictionary& dict,
    const fvMesh& mesh
)
:
    option(name, modelType, dict, mesh),
    rhoFluid_(0),
    kernel_(entrain::DeltaKernel::Type::roma3),
    forcingIterations_(2),
    retraction_(0.4),
    courantLimit_(0),
    rigidInterior_(false),
    cellSize_(0),
    boxMin_(Zero),
    boxMax_(Zero),
    domainMin_(Zero),
    domainMax_(Zero),
    periodic_{{false, false, false}},
    probeOffset_(Zero),
    timeout_(120),
    adaptive_(false),
    nCorrectors_(1),
    momentumPredictor_(true),
    timeIndex_(-1),
    step_(0),
    finalCorrects_(0),
    forcesSent_(false),
    firstCorrector_(false),
    finalStep_(false),
    held_(false),
    heldFinal_(false),
    heldTime_(0),
    courant_(0),
    scratch_(mesh.nCells(), entrain::Vec3{0, 0, 0}),
    previousU_(mesh.nCells(), entrain::Vec3{0, 0, 0}),
    ibmForce_
    (
        IOobject
        (
            "ibmForce",
            mesh.time().timeName(),
            mesh,
            IOobject::NO_READ,
            IOobject::AUTO_WRITE
        ),
        mesh,
        dimensionedVector(dimAcceleration, Zero)
    )
{
    coeffs_.readEntry("fields", fieldNames_);
    applied_.setSize(fieldNames_.size(), false);
    readSettings(coeffs_);
    buildLattice();

    if (Pstream::master())
    {
        try
        {
            exchange_ = entrain::ExchangeClient::fromEnvironment(timeout_);
        }
        catch (const std::exception& e)
        {
            fail(e.what());
        }
        Info<< "entrainIBM: connected to the coupler at "
            << exchange_->address().c_str() << endl;
    }
}


// * * * * * * * * * * * * * * * Member Functions  * * * * * * * * * * * * * //

void Foam::fv::entrainIBM::addSup(fvMatrix<vector>& eqn, const label fieldi)
{
    if (mesh_.time().timeIndex() != timeIndex_)
    {
        beginStep();
    }
    entrain::PhaseTimes::Scope forcingTimer(times_, entrain::PhaseTimes::forcing);

    const volVectorField& U = eqn.psi();
    refineForcing(U);
    firstCorrector_ = false;

    DimensionedField<vector, volMesh> Su
    (
        IOobject
        (
            name_ + fieldNames_[fieldi] + "Sup",
            mesh_.time().timeName(),
            mesh_,
            IOobject::NO_READ,
            IOobject::NO_WRITE
        ),
        mesh_,
        dimensionedVector(eqn.dimensions()/dimVolume, Zero)
    );
    entrain::Vec3* su = asVec3(Su.field().data());
    for (const auto& p : particles_)
    {
        p.spread(p.forcing().data(), 1.0, su);
    }
    ibmForce_.primitiveFieldRef() = Su.field();
    eqn += Su;
}


void Foam::fv::entrainIBM::correct(volVectorField& U)
{
    if (!mesh_.data::template lookupOrDefault<bool>("finalIteration", false))
    {
        return;
    }
    ++finalCorrects_;
    if (finalCorrects_ == nCorrectors_ + (momentumPredictor_ ? 1 : 0))
    {
        endStep(U);
    }
}


bool Foam::fv::entrainIBM::read(const dictionary& dict)
{
    if (option::read(dict))
    {
        readSettings(coeffs_);
        return true;
    }
    return false;
}


// ************************************************************************* //
