// StepProtocol: the step in progress, its correctors and the checks of a step's messages
// (core/StepProtocol.H), as the fv::option drives it from pimpleFoam's correctors
#include "testing.H"
#include "core/StepProtocol.H"

#include <limits>
#include <stdexcept>
#include <string>

using namespace entrain;

static std::string refusal(const std::function<void()>& call)
{
    try
    {
        call();
    }
    catch (const std::exception& e)
    {
        return e.what();
    }
    return "";
}

TEST(step_protocol_counts_steps_and_ends_each_at_its_last_final_corrector)
{
    StepProtocol p;
    CHECK(p.beginsStep(1) && p.step() == 0 && !p.holding());
    p.begin(1);
    CHECK(p.step() == 1 && p.firstCorrector() && !p.beginsStep(1) && p.beginsStep(2));
    p.correctorDone();
    CHECK(!p.firstCorrector());
    // two PISO correctors and the momentum predictor: the third final-iteration call ends the step
    CHECK(!p.finalCorrector(3));
    CHECK(!p.finalCorrector(3));
    CHECK(p.finalCorrector(3));
    p.forcesSent();
    p.begin(2);
    CHECK(p.step() == 2 && p.firstCorrector() && !p.forcesWereSent());
    CHECK(p.finalCorrector(1));  // one corrector, no predictor
    CHECK(refusal([&] { p.finalCorrector(0); }).find("accepted: at least 1") != std::string::npos);
}

TEST(step_protocol_refuses_a_step_that_ended_without_its_forces)
{
    StepProtocol p;
    p.begin(1);
    const std::string why = refusal([&] { p.begin(2); });
    CHECK(why.find("step 1 ended before its forces were sent") == 0);
    CHECK(why.find("nCorrectors, momentumPredictor") != std::string::npos);
}

TEST(step_protocol_holds_the_next_states_and_their_final_flag)
{
    StepProtocol p;
    p.begin(1);
    p.setFinal(false);
    StepProtocol::States next;
    next.particles.resize(2);
    next.particles[1].id = 7;
    next.time = 0.25;
    next.final = true;
    next.write = true;
    p.hold(next);
    CHECK(p.holding());
    p.forcesSent();
    p.begin(2);
    const StepProtocol::States taken = p.take();
    CHECK(!p.holding() && taken.particles.size() == 2 && taken.particles[1].id == 7);
    CHECK(taken.time == 0.25 && taken.write && p.finalStep());  // FINAL of STATES(2): step 2 is the last
    CHECK(refusal([&] { p.take(); }).find("no STATES held for step 2") != std::string::npos);
}

TEST(step_protocol_resumes_after_the_checkpoint_step)
{
    StepProtocol p;
    p.resumeAfter(600);
    p.begin(601);
    CHECK(p.step() == 601);
    CHECK(refusal([&] { p.resumeAfter(-1); }).find("accepted: a step >= 0") != std::string::npos);
}

TEST(step_protocol_judges_the_adaptive_times_of_states)
{
    // STATES(n) for the time the fluid's step ends at, within 1e-6 of its step
    CHECK(refusal([] { StepProtocol::checkStatesTime(3, 0.3 + 1e-8, 0.3, 0.1); }).empty());
    const std::string late = refusal([] { StepProtocol::checkStatesTime(3, 0.3 + 1e-6, 0.3, 0.1); });
    CHECK(late.find("time: STATES(3) is for t = 0.300000") == 0);  // 17 digits: the whole double
    CHECK(late.find("s; the fluid's step 3 ends at t = 0.29999999999999999 s") != std::string::npos);
    // the next step: a later, finite time
    CHECK_NEAR(StepProtocol::nextDeltaT(4, 0.45, 0.3), 0.15, 1e-15);
    const std::string back = refusal([] { StepProtocol::nextDeltaT(4, 0.3, 0.3); });
    CHECK(back.find("time: STATES(4) is for t = 0.29999999999999999 s, which does not follow the fluid's t = ")
          == 0);
    CHECK(!refusal([] { StepProtocol::nextDeltaT(4, std::numeric_limits<double>::infinity(), 0.3); }).empty());
    CHECK(!refusal([] { StepProtocol::nextDeltaT(4, std::numeric_limits<double>::quiet_NaN(), 0.3); }).empty());
}
