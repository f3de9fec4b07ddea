/*---------------------------------------------------------------------------*\
  entrain: particle-resolved sediment transport
-------------------------------------------------------------------------------
Class
    Foam::fv::entrainIBM

Group
    grpFvOptionsSources

Description
    Immersed-boundary direct forcing of spheres for incompressible
    pimpleFoam, coupled every time step to the entrain coupler.

    Each time step the coupler's STATES message gives the spheres' positions,
    velocities and angular velocities. In every PIMPLE outer corrector the
    Lagrangian forcing at the markers is refined by `forcingIterations`
    sweeps of interpolate -> correct -> spread (multi-direct forcing, Luo et
    al. 2007) and added to the momentum equation as an explicit source, so it
    enters UEqn.H() and the pressure flux. The forcing is kept from one
    corrector and step to the next; in the first corrector of a step it is
    corrected against the extrapolated velocity u(n-1) + r (u(n-1) - u(n-2)),
    r = dt(n)/dt(n-1) (2 u(n-1) - u(n-2) at a fixed step), which
    damps what would otherwise be an undamped double integrator. After the last pressure corrector
    of the final outer corrector the hydrodynamic force and torque of each
    sphere are summed,

        F = -rho sum_l F_l dV_l + rho d/dt int_Vp u dV,

    the second term from the Eulerian velocity inside the sphere (Kempe &
    Froehlich 2012; internalFluid eulerian) or from the particle's own
    motion, rho V du_p/dt (Uhlmann 2005; internalFluid rigid), and sent
    back as FORCES, with each sphere's probe velocity: the fluid velocity at
    x_p + D probeOffset, interpolated with the markers' kernel at the end of
    the step (NaN outside the domain or the uniform box).

    In parallel each rank keeps markers and stencils only for the spheres
    whose stencils or covered cells reach its uniform cells (the boxes of
    every rank's uniform cells are gathered once at the start); a sphere's
    partial sums are combined only among the ranks sharing it, by
    non-blocking point-to-point messages, and the per-sphere forces are
    summed as one array per step (core/SphereSet.H).

    The covered-cell solid fraction of the spheres is written as the field
    alphaSolid at OpenFOAM's write times (docs/outputs.md), the spread
    forcing as ibmForce.

    Checkpoints and resume: STATES(n) with the WRITE flag (received at the
    end of step n-1) makes OpenFOAM write step n (Time::writeOnce, so the
    write is the end-of-step runTime.write(), after the turbulence
    correction); at every write time the library writes what it carries
    from step to step (core/RestartState.H) to <time>/uniform/entrainIBM.state,
    and a run started from a time holding that file continues from it
    exactly (docs/reliability.md, "Resume").

    This class only reads its dictionary, talks to OpenFOAM (fields, mesh,
    Pstream) and forwards to plain C++ classes: DeltaKernel, UniformLattice,
    SphereOwnership, SphereSet (over SphereMarkers, ParticleForcing and
    PointProbe), ExchangeClient. Every key is required: the case writer (workflow/case.py)
    writes them all, so the defaults live in one place, the scene.

Usage
    \verbatim
    entrainIBM
    {
        type              entrainIBM;
        fields            (U);
        rhoFluid          1000;        // kg/m^3
        kernel            roma3;       // roma3 | peskin4
        forcingIterations 2;
        fluidMoments      no;          // yes: keep fluidU, fluidUU ((1 - alphaSolid) U, U U) for fieldAverage
        retraction        0.4;         // cells
        courantLimit      1;           // stop, "unstable", above this Courant number (0: off)
        // controlDict: entrainAdaptiveTimeStep yes; (or no, required) makes
        // the coupler's STATES times set the time step (setDeltaT)
        internalFluid     eulerian;    // or rigid: the fluid inside as the particle moves
        cellSize          6.25e-4;     // m
        uniformBox        yes;         // no: a flow without spheres (no lattice)
        uniformBoxMin     (-0.01 -0.01 -0.01);
        uniformBoxMax     ( 0.01  0.01  0.01);
        domainMin         (-0.1 -0.1 -0.1);
        domainMax         ( 0.2  0.1  0.1);
        periodicAxes      ();          // subset of (x y z)
        probeOffset       (-0.75 0 0.65); // probe point from the centre, in diameters
        exchangeTimeout   120;         // s
    }
    \endverbatim

SourceFiles
    entrainIBM.C

\*---------------------------------------------------------------------------*/

#ifndef entrainIBM_H
#define entrainIBM_H

#include "fvOption.H"
#include "volFields.H"

#include "core/DeltaKernel.H"
#include "core/PhaseTimes.H"
#include "core/RestartState.H"
#include "core/SphereOwnership.H"
#include "core/SphereReduction.H"
#include "core/SphereSet.H"
#include "core/StepProtocol.H"
#include "core/UniformLattice.H"
#include "exchange/ExchangeClient.H"

#include <memory>
#include <vector>

namespace Foam
{
namespace fv
{

class entrainIBM
:
    public option
{
    // Settings

        scalar rhoFluid_;
        entrain::DeltaKernel kernel_;
        label forcingIterations_;
        scalar retraction_;
        scalar courantLimit_;       // stop when the fluid Courant number exceeds it; 0: off
        bool rigidInterior_;        // internalFluid rigid: V u_p instead of int alpha u dV
        scalar cellSize_;
        bool uniformBox_;           // no: a flow without spheres on a stretched mesh (no lattice)
        vector boxMin_;
        vector boxMax_;
        vector domainMin_;
        vector domainMax_;
        std::array<bool, 3> periodic_;
        vector probeOffset_;        // probe point from the centre, in diameters
        scalar timeout_;
        bool fluidMoments_;         // fluidMoments yes: keep fluidU and fluidUU (see fluidU_)
        bool adaptive_;             // controlDict entrainAdaptiveTimeStep: the coupler's STATES
                                    // times set the step (setDeltaT); else the fixed deltaT

    // PIMPLE structure (from system/fvSolution)

        label nCorrectors_;
        bool momentumPredictor_;

    // State

        std::unique_ptr<entrain::UniformLattice> lattice_;
        std::unique_ptr<entrain::SphereOwnership> ownership_;
        std::unique_ptr<entrain::SphereReduction> reduction_;
        std::unique_ptr<entrain::SphereSet> spheres_;
        std::unique_ptr<entrain::ExchangeClient> exchange_;

        //- The step in progress, its correctors, the STATES held for the
        //  next one and the protocol's checks (core/StepProtocol.H)
        entrain::StepProtocol protocol_;

        //- The largest cell Courant number of the last step (sent in FORCES)
        scalar courant_;

        //- The length of the last step (the first corrector's ratio
        //  dt(n)/dt(n-1); Time's deltaT0 is not restored on a restart)
        scalar previousDt_;

        //- The state read at the start time of a resumed run, until its
        //  first step takes it
        std::unique_ptr<entrain::RestartState> restart_;

        //- alphaSolid must be computed at the next step whatever changed
        bool alphaStale_;

        //- Scratch field of forcing corrections (size nCells)
        std::vector<entrain::Vec3> scratch_;

        //- U at the start of the previous step, for the first-corrector
        //  extrapolation
        std::vector<entrain::Vec3> previousU_;

        //- The spread forcing, written for viewing (kinematic, m/s^2)
        volVectorField ibmForce_;

        //- Covered-cell solid fraction of the spheres (0 to 1)
        volScalarField alphaSolid_;

        //- fluidMoments yes: (1 - alphaSolid) U and (1 - alphaSolid) U U at
        //  the end of every step, for fieldAverage (the fluid-weighted running
        //  means of moving spheres); null otherwise
        std::unique_ptr<volVectorField> fluidU_;
        std::unique_ptr<volSymmTensorField> fluidUU_;

        //- Wall time of the library's parts
        entrain::PhaseTimes times_;


    // Private Member Functions

        void readSettings(const dictionary& dict);
        void buildLattice();
        //- Every rank's uniform-cell box, then the ownership and the sphere set
        void buildSpheres();
        void beginStep();
        //- STATES(step) from the coupler, broadcast to all processors with
        //  its time and its FINAL and WRITE flags
        void receiveStates(label step, entrain::StepProtocol::States& received);

        //- <time>/uniform/entrainIBM.state of the time being written
        void writeRestart() const;

        //- Read <startTime>/uniform/entrainIBM.state when every rank has
        //  one (collective); fail when only some have
        void readRestart();
        void refineForcing(const volVectorField& U);
        void endStep(const volVectorField& U);

        //- fluidU_ and fluidUU_ from U and alphaSolid (fluidMoments)
        void updateFluidMoments(const volVectorField& U);

        //- Write <case>/entrainIBM-times.json (rank 0): the max over ranks
        //  of each figure; collective, called by every rank
        void writeTimes() const;

        //- The largest cell Courant number of the step (over all
        //  processors); stop the run (fail, "unstable: ...") when it exceeds
        //  courantLimit_ > 0
        scalar checkCourant(scalar dt) const;

        [[noreturn]] void fail(const std::string& reason) const;

        entrainIBM(const entrainIBM&) = delete;
        void operator=(const entrainIBM&) = delete;

public:

    TypeName("entrainIBM");

    entrainIBM
    (
        const word& name,
        const word& modelType,
        const dictionary& dict,
        const fvMesh& mesh
    );

    virtual ~entrainIBM() = default;

    using option::addSup;
    using option::correct;

    //- Add the forcing (every outer corrector)
    virtual void addSup(fvMatrix<vector>& eqn, const label fieldi);

    //- Count corrections; after the last one of the step, send the forces
    virtual void correct(volVectorField& U);

    virtual bool read(const dictionary& dict);
};

} // namespace fv
} // namespace Foam

#endif
