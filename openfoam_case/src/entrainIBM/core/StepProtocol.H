/*---------------------------------------------------------------------------*\
  entrain: particle-resolved sediment transport
-------------------------------------------------------------------------------
Class
    entrain::StepProtocol

Description
    The library's side of the coupler's step protocol (docs/wire-format.md),
    without OpenFOAM: which fluid step is in progress, which corrector of it
    ends it, and the checks the messages of a step must pass.

    pimpleFoam calls the fv::option in every corrector. The first call of a
    new time index begins step n (begin): the step before must have sent its
    FORCES (else the PIMPLE structure changed under the library), and its
    STATES are the ones held at the end of step n - 1 (hold, take), or, for
    step 1, received then. The final-iteration correctors are counted
    (finalCorrector); the last of them (nCorrectors, plus one with the
    momentum predictor) ends the step: FORCES(n) sent (forcesSent), then,
    unless STATES(n) carried FINAL, STATES(n + 1) received and held. With the
    adaptive step the coupler's times set the fluid's clock: STATES(n) must
    be for the time step n ends at (checkStatesTime), and STATES(n + 1) for a
    later, finite one, whose distance is the next deltaT (nextDeltaT). Every
    refusal is a std::runtime_error whose message the fv::option passes to
    FatalError (the coupler reports it as the solver's failure).

    Tested on its own: tests/testStepProtocol.C.

SourceFiles
    StepProtocol.C

\*---------------------------------------------------------------------------*/

#ifndef entrain_StepProtocol_H
#define entrain_StepProtocol_H

#include "wire/WireFormat.H"

#include <cstdint>
#include <vector>

namespace entrain
{

class StepProtocol
{
public:

    //- STATES(n) as the library keeps them between two steps
    struct States
    {
        std::vector<wire::ParticleState> particles;
        double time = 0;    // t(n), s
        bool final = false; // FINAL: step n is the last
        bool write = false; // WRITE: the fluid writes step n
    };

    //- Whether a call at this time index begins a step
    bool beginsStep(std::int64_t timeIndex) const { return timeIndex != timeIndex_; }

    //- Begin the step of this time index: step() becomes n + 1. Refused when
    //  the step before ended without its FORCES.
    void begin(std::int64_t timeIndex);

    //- A resumed run: the next begin is step `step` + 1 (call before it)
    void resumeAfter(std::int64_t step);

    //- STATES(n + 1), received at the end of step n, kept for begin
    void hold(States states);
    bool holding() const { return held_; }
    //- The states held (holding() must be true); nothing is held after
    States take();

    //- The step's STATES carried FINAL (from take, or from STATES(1))
    void setFinal(bool final) { final_ = final; }
    bool finalStep() const { return final_; }

    //- The first corrector of the step (the forcing extrapolates then)
    bool firstCorrector() const { return firstCorrector_; }
    void correctorDone() { firstCorrector_ = false; }

    //- Count a final-iteration corrector: true for the one that ends the step,
    //  the `finalCorrectors`-th (nCorrectors, plus one with the momentum
    //  predictor, as the PIMPLE dictionary says now; at least 1)
    bool finalCorrector(int finalCorrectors);

    //- FORCES(n) are sent
    void forcesSent() { forcesSent_ = true; }
    bool forcesWereSent() const { return forcesSent_; }

    std::int64_t step() const { return step_; }

    //- Adaptive step: STATES(step) must be for the time the fluid's step ends
    //  at, `now`, within 1e-6 of its step `dt`
    static void checkStatesTime(std::int64_t step, double statesTime, double now, double dt);

    //- Adaptive step: the next step's deltaT, from STATES(step)'s time and the
    //  fluid's `now`; refused unless later and finite
    static double nextDeltaT(std::int64_t step, double statesTime, double now);

private:

    std::int64_t timeIndex_ = -1; // of the step in progress (-1 before the first)
    std::int64_t step_ = 0;
    int finalCorrects_ = 0;
    bool forcesSent_ = false;
    bool firstCorrector_ = false;
    bool final_ = false;
    bool held_ = false;
    States heldStates_;
};

} // namespace entrain

#endif
