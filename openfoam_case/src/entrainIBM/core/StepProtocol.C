/*---------------------------------------------------------------------------*\
  entrain: particle-resolved sediment transport
\*---------------------------------------------------------------------------*/

#include "core/StepProtocol.H"

#include <cmath>
#include <sstream>
#include <stdexcept>
#include <string>
#include <utility>

namespace entrain
{

void StepProtocol::begin(std::int64_t timeIndex)
{
    if (timeIndex_ >= 0 && !forcesSent_)
    {
        throw std::runtime_error
        (
            "step " + std::to_string(step_) + " ended before its forces were "
            "sent: the PIMPLE dictionary (nCorrectors, momentumPredictor) "
            "changed during the run or the solver is not pimpleFoam"
        );
    }
    timeIndex_ = timeIndex;
    ++step_;
    finalCorrects_ = 0;
    forcesSent_ = false;
    firstCorrector_ = true;
}


void StepProtocol::resumeAfter(std::int64_t step)
{
    if (step < 0)
    {
        throw std::invalid_argument("restart: step " + std::to_string(step) + "; accepted: a step >= 0");
    }
    step_ = step;
}


void StepProtocol::hold(States states)
{
    heldStates_ = std::move(states);
    held_ = true;
}


StepProtocol::States StepProtocol::take()
{
    if (!held_)
    {
        throw std::logic_error("step protocol: no STATES held for step " + std::to_string(step_));
    }
    held_ = false;
    States taken = std::move(heldStates_);
    heldStates_ = States();
    final_ = taken.final;
    return taken;
}


bool StepProtocol::finalCorrector(int finalCorrectors)
{
    if (finalCorrectors < 1)
    {
        throw std::invalid_argument
        (
            "step protocol: " + std::to_string(finalCorrectors)
          + " final correctors a step; accepted: at least 1"
        );
    }
    ++finalCorrects_;
    return finalCorrects_ == finalCorrectors;
}


void StepProtocol::checkStatesTime(std::int64_t step, double statesTime, double now, double dt)
{
    if (!(std::fabs(statesTime - now) <= 1e-6*dt))
    {
        std::ostringstream os;
        os.precision(17);
        os << "time: STATES(" << step << ") is for t = " << statesTime
           << " s; the fluid's step " << step << " ends at t = " << now
           << " s (entrainAdaptiveTimeStep: the coupler's times set the step;"
              " controlDict deltaT must be its first step)";
        throw std::runtime_error(os.str());
    }
}


double StepProtocol::nextDeltaT(std::int64_t step, double statesTime, double now)
{
    const double next = statesTime - now;
    if (!std::isfinite(next) || !(next > 0))
    {
        std::ostringstream os;
        os.precision(17);
        os << "time: STATES(" << step << ") is for t = " << statesTime
           << " s, which does not follow the fluid's t = " << now
           << " s; accepted: a later, finite time";
        throw std::runtime_error(os.str());
    }
    return next;
}

} // namespace entrain
