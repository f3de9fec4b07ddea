/*---------------------------------------------------------------------------*\
  entrain: particle-resolved sediment transport
\*---------------------------------------------------------------------------*/

#include "entrainIBM.H"
#include "PstreamReduction.H"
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

// Time's deltaTSave_ (which the next ++runTime makes deltaT0) has no setter;
// a resumed run needs it to be the last step's length, as it was (backward's
// coefficients at an adaptive step). A pointer to the protected member,
// taken through a class derived from TimeState: no cast of the object.
struct TimeStateAccess : public Foam::TimeState
{
    static Foam::scalar Foam::TimeState::* savedDeltaT()
    {
        return &TimeStateAccess::deltaTSave_;
    }
};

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
    // Every key required: the case writer writes them all (the defaults
    // are the scene's, workflow/scene/models.py)
    forcingIterations_ = dict.get<label>("forcingIterations");
    retraction_ = dict.get<scalar>("retraction");
    courantLimit_ = dict.get<scalar>("courantLimit");
    {
        const word interior = dict.get<word>("internalFluid");
        if (interior != "eulerian" && interior != "rigid")
        {
            fail("internalFluid: got '" + interior + "'; accepted: eulerian or rigid");
        }
        rigidInterior_ = interior == "rigid";
    }
    cellSize_ = dict.get<scalar>("cellSize");
    uniformBox_ = dict.get<bool>("uniformBox");
    boxMin_ = dict.get<vector>("uniformBoxMin");
    boxMax_ = dict.get<vector>("uniformBoxMax");
    domainMin_ = dict.get<vector>("domainMin");
    domainMax_ = dict.get<vector>("domainMax");
    probeOffset_ = dict.get<vector>("probeOffset");
    timeout_ = dict.get<scalar>("exchangeTimeout");
    fluidMoments_ = dict.get<bool>("fluidMoments");
    adaptive_ = mesh_.time().controlDict().get<bool>("entrainAdaptiveTimeStep");

    periodic_ = {{false, false, false}};
    for (const word& axis : dict.get<wordList>("periodicAxes"))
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
    if (!uniformBox_)
    {
        // A flow without spheres: an empty lattice (no cell registered), so
        // the ownership and the sphere set are built over nothing
        lattice_->finish();
        Info<< "entrainIBM: no uniform box (a flow without spheres)" << endl;
        return;
    }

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

    lattice_->finish();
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


void Foam::fv::entrainIBM::buildSpheres()
{
    // Every rank's box of uniform cells, gathered once
    List<labelList> boxes(Pstream::nProcs());
    const entrain::IndexBox& mine = lattice_->localBox();
    boxes[Pstream::myProcNo()] = labelList
    ({
        label(mine.lo[0]), label(mine.lo[1]), label(mine.lo[2]),
        label(mine.hi[0]), label(mine.hi[1]), label(mine.hi[2])
    });
    Pstream::gatherList(boxes);
    Pstream::scatterList(boxes);
    std::vector<entrain::IndexBox> rankBoxes(boxes.size());
    forAll(boxes, r)
    {
        for (int a = 0; a < 3; ++a)
        {
            rankBoxes[r].lo[a] = boxes[r][a];
            rankBoxes[r].hi[a] = boxes[r][3 + a];
        }
    }
    ownership_.reset(new entrain::SphereOwnership(*lattice_, kernel_, rankBoxes));
    if (Pstream::parRun())
    {
        reduction_.reset(new entrain::PstreamReduction(times_));
    }
    else
    {
        reduction_.reset(new entrain::SerialReduction());
    }
    const entrain::PointProbe::Domain domain{toVec3(domainMin_), toVec3(domainMax_), periodic_};
    spheres_.reset
    (
        new entrain::SphereSet
        (
            *lattice_, kernel_, retraction_, *ownership_, *reduction_,
            toVec3(probeOffset_), domain
        )
    );
}


void Foam::fv::entrainIBM::receiveStates(const label step, entrain::StepProtocol::States& received)
{
    entrain::PhaseTimes::Scope exchangeTimer(times_, entrain::PhaseTimes::exchange);
    std::vector<entrain::wire::ParticleState>& states = received.particles;
    double& time = received.time;
    bool& final = received.final;
    bool& write = received.write;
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
            write = (m.header.flags & entrain::wire::flagWrite) != 0;
        }
        catch (const std::exception& e)
        {
            fail(e.what());
        }
        // The time and the FINAL and WRITE flags first, then the particles
        packed.setSize(2 + stateWidth*states.size());
        packed[0] = time;
        packed[1] = (final ? 1 : 0) + (write ? 2 : 0);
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
        final = (label(packed[1]) & 1) != 0;
        write = (label(packed[1]) & 2) != 0;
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
    if (restart_)
    {
        // A resumed run: the sphere set rebuilt at the saved STATES(n) with
        // its forcing and momenta, before STATES(n+1) moves it on
        previousDt_ = restart_->previousDt;
        std::copy(restart_->previousU.begin(), restart_->previousU.end(), previousU_.begin());
        try
        {
            protocol_.resumeAfter(restart_->step);
            spheres_->resume(*restart_);
        }
        catch (const std::exception& e)
        {
            fail(e.what());
        }
        restart_.reset();
        alphaStale_ = true;
        Info<< "entrainIBM: resumed after step " << label(protocol_.step())
            << " (the start time's uniform/entrainIBM.state)" << endl;
    }
    try
    {
        protocol_.begin(mesh_.time().timeIndex());
    }
    catch (const std::exception& e)
    {
        fail(e.what());
    }
    const label step = label(protocol_.step());

    // STATES(1) is received here; every later one at the end of the step
    // before (endStep), which in adaptive mode set this step's deltaT from it
    entrain::StepProtocol::States received;
    if (protocol_.holding())
    {
        received = protocol_.take();
    }
    else
    {
        receiveStates(step, received);
        protocol_.setFinal(received.final);
        if (received.write)
        {
            // Received after the clock moved: Time::writeOnce would write
            // the next step, not this one. The coupler never asks here.
            WarningInFunction
                << "entrainIBM: WRITE in the first STATES of a run (step " << step
                << ") ignored: only STATES received at the end of a step can ask"
                << endl;
        }
    }
    std::vector<entrain::wire::ParticleState>& states = received.particles;
    if (adaptive_)
    {
        try
        {
            entrain::StepProtocol::checkStatesTime
            (
                step, received.time, mesh_.time().value(), mesh_.time().deltaTValue()
            );
        }
        catch (const std::exception& e)
        {
            fail(e.what());
        }
    }
    entrain::PhaseTimes::Scope markersTimer(times_, entrain::PhaseTimes::markers);
    times_.countStep();
    const bool first = spheres_->spheres() == 0;
    if (!uniformBox_ && !states.empty())
    {
        fail
        (
            "STATES(" + std::to_string(step) + ") holds "
          + std::to_string(states.size()) + " spheres; the case has no uniform"
            " box (uniformBox no: a flow without spheres)"
        );
    }
    try
    {
        spheres_->update(states, step);
        spheres_->checkStencils();
    }
    catch (const std::exception& e)
    {
        fail(e.what());
    }
    if (spheres_->handedOver())
    {
        Info<< "entrainIBM: step " << step << ": forcing of "
            << label(spheres_->handedOver()) << " sphere(s) handed to ranks newly"
               " sharing them" << endl;
    }
    if (first)
    {
        const label local = spheres_->localMarkers();
        Info<< "entrainIBM: " << label(spheres_->spheres()) << " particles, "
            << label(spheres_->totalMarkers()) << " markers, at most "
            << returnReduce(local, maxOp<label>()) << " on one rank" << endl;

        // Initial condition: the fluid inside each sphere moves with it (at
        // the current and the old time level, so that no impulse appears in
        // ddt)
        volVectorField& U =
            const_cast<volVectorField&>(mesh_.lookupObject<volVectorField>("U"));
        spheres_->imposeRigidMotion(asVec3(U.primitiveFieldRef().data()));
        spheres_->imposeRigidMotion(asVec3(U.oldTime().primitiveFieldRef().data()));
        // Both levels' boundaries: on processor patches they hold the
        // neighbour's cells, which ddtCorr reads at the old level (left
        // stale, a sphere on a processor boundary saw a different first
        // step on 2 ranks: 0.5 % of its drag)
        U.correctBoundaryConditions();
        U.oldTime().correctBoundaryConditions();
    }

    // Solid momentum at the start of the first step (collective, once)
    const volVectorField& U = mesh_.lookupObject<volVectorField>("U");
    spheres_->startMomentum(asVec3(U.primitiveField().cdata()), rigidInterior_);

    // The solid fraction at the spheres' current positions (when a local
    // sphere's cells changed: fixed spheres' once)
    if (spheres_->localCellsChanged() || alphaStale_)
    {
        alphaStale_ = false;
        scalarField& alpha = alphaSolid_.primitiveFieldRef();
        alpha = 0;
        spheres_->addSolidFraction(alpha.data());
    }
}


void Foam::fv::entrainIBM::refineForcing(const volVectorField& U)
{
    const scalar dt = mesh_.time().deltaTValue();
    const entrain::Vec3* u = asVec3(U.primitiveField().cdata());

    // In the first corrector of a step U is still the last step's velocity,
    // and the forcing kept from that step will change it again by about as
    // much as it changed in that step: extrapolate at the markers' current
    // positions, u(n) ~ u(n-1) + r (u(n-1) - u(n-2)), r = dt(n)/dt(n-1)
    // (at a fixed step r = 1 and this is 2 u(n-1) - u(n-2) to the bit). Without this the
    // kept forcing and its correction e/dt form an undamped double
    // integrator (the slip oscillates over several steps after a change of
    // the rigid velocity).
    const bool extrapolate = protocol_.firstCorrector() && protocol_.step() > 1;
    const scalar r = extrapolate ? dt/previousDt_ : 0;
    spheres_->refineForcing
    (
        u, extrapolate ? previousU_.data() : nullptr, r, dt, forcingIterations_,
        scratch_.data()
    );
    if (protocol_.firstCorrector())
    {
        std::copy(u, u + mesh_.nCells(), previousU_.begin());
    }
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
    const label step = label(protocol_.step());
    const scalar dt = mesh_.time().deltaTValue();
    const entrain::Vec3* u = asVec3(U.primitiveField().cdata());
    // Every step: the coupler's adaptive step follows it (FORCES carries it)
    courant_ = checkCourant(dt);
    entrain::PhaseTimes::Scope forcesTimer(times_, entrain::PhaseTimes::forces);

    const std::vector<entrain::wire::ParticleForce> forces =
        spheres_->forces(u, dt, rhoFluid_, rigidInterior_);
    scalar maxSlip = 0;
    for (const auto& f : forces) maxSlip = max(maxSlip, f.slipRms);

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
                    step, mesh_.time().value(), forces, courant_
                )
            );
        }
        catch (const std::exception& e)
        {
            fail(e.what());
        }
    }
    protocol_.forcesSent();
    previousDt_ = dt;
    if (fluidMoments_)
    {
        updateFluidMoments(U);
    }
    if (protocol_.finalStep())
    {
        writeTimes();
    }
    if (mesh_.time().writeTime())
    {
        writeRestart();
    }

    if (!forces.empty())
    {
        Info<< "entrainIBM: step " << step << " F[0] = "
            << toVector(forces[0].force) << " N, max slip " << maxSlip
            << " m/s" << endl;
    }

    // STATES(n+1) now, unless this was the last step: in adaptive mode its
    // time sets the next step before pimpleFoam advances the clock
    if (!protocol_.finalStep())
    {
        entrain::StepProtocol::States next;
        receiveStates(step + 1, next);
        const bool write = next.write;
        const scalar nextTime = next.time;
        protocol_.hold(std::move(next));
        if (write)
        {
            // Before the clock moves: the end-of-step runTime.write() of
            // step n + 1 writes it (after the turbulence correction)
            const_cast<Time&>(mesh_.time()).writeOnce();
        }
        if (adaptive_)
        {
            scalar next = 0;
            try
            {
                next = entrain::StepProtocol::nextDeltaT(step + 1, nextTime, mesh_.time().value());
            }
            catch (const std::exception& e)
            {
                fail(e.what());
            }
            const_cast<Time&>(mesh_.time()).setDeltaT(next, false);
            Info<< "entrainIBM: step " << step << " Courant " << courant_
                << ", next step " << next << " s" << endl;
        }
    }
}


void Foam::fv::entrainIBM::updateFluidMoments(const volVectorField& U)
{
    // The step's final U and the solid fraction of the step's positions;
    // fieldAverage samples them after the step, as it samples U
    const scalarField fluid(1.0 - alphaSolid_.primitiveField());
    fluidU_->primitiveFieldRef() = fluid*U.primitiveField();
    fluidUU_->primitiveFieldRef() = fluid*sqr(U.primitiveField());
    fluidU_->correctBoundaryConditions();
    fluidUU_->correctBoundaryConditions();
}


void Foam::fv::entrainIBM::writeRestart() const
{
    // Every rank its own: processorN/<time>/uniform in a decomposed case
    entrain::RestartState state;
    state.step = protocol_.step();
    state.previousDt = previousDt_;
    state.time = mesh_.time().value();
    state.previousU = previousU_;
    spheres_->saveTo(state);
    const fileName dir = mesh_.time().timePath()/"uniform";
    mkDir(dir);
    try
    {
        state.write(dir/"entrainIBM.state");
    }
    catch (const std::exception& e)
    {
        fail(e.what());
    }
}


void Foam::fv::entrainIBM::readRestart()
{
    const fileName path = mesh_.time().timePath()/"uniform"/"entrainIBM.state";
    const label here = isFile(path) ? 1 : 0;
    const label ranks = returnReduce(here, sumOp<label>());
    if (ranks == 0)
    {
        return;
    }
    if (ranks != Pstream::nProcs())
    {
        fail
        (
            "restart: " + std::to_string(ranks) + " of " + std::to_string(Pstream::nProcs())
          + " ranks have " + std::string(path.name()) + " in the start time; resume needs all or none"
        );
    }
    try
    {
        restart_.reset(new entrain::RestartState(entrain::RestartState::read(path)));
    }
    catch (const std::exception& e)
    {
        fail(e.what());
    }
    // The clock as it was, not as the directory's 12-digit name gives it
    // back: the next step's time (value + deltaT) and an adaptive step's
    // deltaT (next STATES time - now) then come out as uninterrupted
    Time& runTime = const_cast<Time&>(mesh_.time());
    const scalar named = runTime.value();
    if (!(mag(restart_->time - named) <= 1e-9*max(mag(named), restart_->previousDt)))
    {
        std::ostringstream os;
        os.precision(17);
        os << "restart: " << std::string(path) << " is of t = " << restart_->time
           << " s; the start time is " << named << " s";
        fail(os.str());
    }
    runTime.setTime(restart_->time, runTime.timeIndex());
    runTime.*TimeStateAccess::savedDeltaT() = restart_->previousDt;
    if (label(restart_->previousU.size()) != mesh_.nCells())
    {
        fail
        (
            "restart: " + std::string(path) + " holds " + std::to_string(restart_->previousU.size())
          + " cells; the mesh has " + std::to_string(mesh_.nCells())
        );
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
    forcingIterations_(0),  // these three: every one set by readSettings (each key required)
    retraction_(0),
    courantLimit_(0),
    rigidInterior_(false),
    cellSize_(0),
    uniformBox_(true),
    boxMin_(Zero),
    boxMax_(Zero),
    domainMin_(Zero),
    domainMax_(Zero),
    periodic_{{false, false, false}},
    probeOffset_(Zero),
    timeout_(0),
    fluidMoments_(false),
    adaptive_(false),
    nCorrectors_(1),
    momentumPredictor_(true),
    courant_(0),
    previousDt_(0),
    alphaStale_(false),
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
    ),
    alphaSolid_
    (
        IOobject
        (
            "alphaSolid",
            mesh.time().timeName(),
            mesh,
            IOobject::NO_READ,
            IOobject::AUTO_WRITE
        ),
        mesh,
        dimensionedScalar(dimless, Zero)
    )
{
    coeffs_.readEntry("fields", fieldNames_);
    applied_.setSize(fieldNames_.size(), false);
    readSettings(coeffs_);
    if (fluidMoments_)
    {
        auto field = [&](const word& name) { return IOobject(name, mesh.time().timeName(), mesh,
            IOobject::NO_READ, IOobject::NO_WRITE); };
        fluidU_.reset(new volVectorField(field("fluidU"), mesh, dimensionedVector(dimVelocity, Zero)));
        fluidUU_.reset
        (
            new volSymmTensorField(field("fluidUU"), mesh, dimensionedSymmTensor(sqr(dimVelocity), Zero))
        );
    }
    buildLattice();
    buildSpheres();
    readRestart();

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
    if (protocol_.beginsStep(mesh_.time().timeIndex()))
    {
        beginStep();
    }
    entrain::PhaseTimes::Scope forcingTimer(times_, entrain::PhaseTimes::forcing);

    const volVectorField& U = eqn.psi();
    refineForcing(U);
    protocol_.correctorDone();

    // Spread into the viewing field itself and add that (m/s^2, which is
    // eqn.dimensions()/dimVolume): no second field of nCells per corrector
    vectorField& su = ibmForce_.primitiveFieldRef();
    su = Zero;
    spheres_->spreadForcing(asVec3(su.data()));
    eqn += ibmForce_();
}


void Foam::fv::entrainIBM::correct(volVectorField& U)
{
    if (!mesh_.data::template lookupOrDefault<bool>("finalIteration", false))
    {
        return;
    }
    if (protocol_.finalCorrector(int(nCorrectors_ + (momentumPredictor_ ? 1 : 0))))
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
