/*---------------------------------------------------------------------------*\
  entrain: particle-resolved sediment transport
-------------------------------------------------------------------------------
Class
    entrain::PhaseTimes

Description
    Wall seconds (std::chrono::steady_clock) the IBM library spends in each
    part of its work, summed over a run, and the number of steps:

        markers   building markers and stencils (beginStep: shapes,
                  ParticleForcing, the stencils of moving particles)
        forcing   the forcing sweeps and the spread (addSup)
        forces    force and torque sums and slip (endStep, not the send)
        exchange  sending FORCES and receiving STATES, the wait for the
                  coupler included
        reduce    the part of markers, forcing and forces spent combining
                  sums with the other ranks (SphereReduction), the wait for
                  them included: in parallel it holds the ranks' load
                  imbalance, not the library's own work

    A Scope adds the time from its construction to stop() or its end.
    json() gives the figures as one JSON object; writeFile() writes a text
    atomically (a temporary file beside it, then rename).

SourceFiles
    PhaseTimes.H (header only)

\*---------------------------------------------------------------------------*/

#ifndef entrain_PhaseTimes_H
#define entrain_PhaseTimes_H

#include <array>
#include <chrono>
#include <cstdio>
#include <stdexcept>
#include <string>

namespace entrain
{

class PhaseTimes
{
public:

    enum Phase { markers = 0, forcing, forces, exchange, reduce, nPhases };

    static const char* name(Phase phase)
    {
        static const char* const names[nPhases] =
            {"markers", "forcing", "forces", "exchange", "reduce"};
        return names[phase];
    }

    PhaseTimes() : seconds_(), steps_(0) {}

    void add(Phase phase, double seconds) { seconds_[phase] += seconds; }
    void set(Phase phase, double seconds) { seconds_[phase] = seconds; }
    double seconds(Phase phase) const { return seconds_[phase]; }

    void countStep() { ++steps_; }
    long steps() const { return steps_; }

    //- Adds the wall time from construction to stop() (or destruction)
    class Scope
    {
    public:
        Scope(PhaseTimes& times, Phase phase)
        :
            times_(&times), phase_(phase), started_(Clock::now())
        {}

        ~Scope() { stop(); }

        void stop()
        {
            if (times_)
            {
                const std::chrono::duration<double> d = Clock::now() - started_;
                times_->add(phase_, d.count());
                times_ = nullptr;
            }
        }

        Scope(const Scope&) = delete;
        Scope& operator=(const Scope&) = delete;

    private:
        typedef std::chrono::steady_clock Clock;
        PhaseTimes* times_;
        Phase phase_;
        Clock::time_point started_;
    };

    //- {"steps": N, "ranks": R, "markers_s": ..., ...} (one line)
    std::string json(int ranks) const
    {
        std::string text = "{\"steps\": " + std::to_string(steps_)
            + ", \"ranks\": " + std::to_string(ranks);
        for (int p = 0; p < nPhases; ++p)
        {
            char number[32];
            std::snprintf(number, sizeof number, "%.9g", seconds_[p]);
            text += ", \"" + std::string(name(Phase(p))) + "_s\": " + number;
        }
        return text + "}\n";
    }

    //- Write text to path through path.tmp and rename(2); throws
    //  std::runtime_error naming the file on failure
    static void writeFile(const std::string& path, const std::string& text)
    {
        const std::string tmp = path + ".tmp";
        std::FILE* f = std::fopen(tmp.c_str(), "wb");
        bool ok = f != nullptr;
        if (f)
        {
            ok = std::fwrite(text.data(), 1, text.size(), f) == text.size();
            ok = (std::fclose(f) == 0) && ok;
        }
        if (!ok || std::rename(tmp.c_str(), path.c_str()) != 0)
        {
            std::remove(tmp.c_str());
            throw std::runtime_error("cannot write " + path);
        }
    }

private:

    std::array<double, nPhases> seconds_;
    long steps_;
};

} // namespace entrain

#endif
