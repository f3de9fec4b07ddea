// PhaseTimes: the library's own wall-time split (core/PhaseTimes.H)
#include "testing.H"
#include "core/PhaseTimes.H"

#include <chrono>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <thread>

#include <unistd.h>

using namespace entrain;

static void sleepMs(int ms)
{
    std::this_thread::sleep_for(std::chrono::milliseconds(ms));
}

TEST(phase_times_scope_adds_its_wall_time_to_its_phase_only)
{
    PhaseTimes t;
    {
        PhaseTimes::Scope s(t, PhaseTimes::forcing);
        sleepMs(30);
    }
    // sleep_for waits at least 30 ms; the upper bound allows a loaded machine
    CHECK(t.seconds(PhaseTimes::forcing) >= 0.030);
    CHECK(t.seconds(PhaseTimes::forcing) < 0.030 + 0.5);
    CHECK(t.seconds(PhaseTimes::markers) == 0.0);
    CHECK(t.seconds(PhaseTimes::forces) == 0.0);
    CHECK(t.seconds(PhaseTimes::exchange) == 0.0);
}

TEST(phase_times_accumulate_and_stop_ends_a_scope_early)
{
    PhaseTimes t;
    for (int i = 0; i < 2; ++i)
    {
        PhaseTimes::Scope s(t, PhaseTimes::markers);
        sleepMs(20);
        s.stop();
        s.stop();      // a second stop adds nothing
        sleepMs(40);   // after stop: not counted
    }
    CHECK(t.seconds(PhaseTimes::markers) >= 0.040);
    // 2 x 40 ms after the stops would push it past 0.12 s if they counted
    CHECK(t.seconds(PhaseTimes::markers) < 0.040 + 0.08);
}

TEST(phase_times_steps_and_json)
{
    PhaseTimes t;
    t.countStep();
    t.countStep();
    t.set(PhaseTimes::markers, 0.5);
    t.set(PhaseTimes::forcing, 1.25);
    t.add(PhaseTimes::forces, 2e-6);
    t.set(PhaseTimes::exchange, 3);
    CHECK(t.steps() == 2);
    CHECK(std::string(PhaseTimes::name(PhaseTimes::exchange)) == "exchange");
    CHECK
    (
        t.json(4)
     == "{\"steps\": 2, \"ranks\": 4, \"markers_s\": 0.5, \"forcing_s\": 1.25, "
        "\"forces_s\": 2e-06, \"exchange_s\": 3, \"reduce_s\": 0}\n"
    );
}

TEST(phase_times_write_file_replaces_atomically)
{
    char dir[] = "/tmp/entrainPhaseTimesXXXXXX";
    CHECK(mkdtemp(dir) != nullptr);
    const std::string path = std::string(dir) + "/entrainIBM-times.json";
    PhaseTimes::writeFile(path, "old\n");
    PhaseTimes::writeFile(path, "{\"steps\": 1}\n");
    std::ifstream in(path);
    std::stringstream text;
    text << in.rdbuf();
    CHECK(text.str() == "{\"steps\": 1}\n");
    CHECK(access((path + ".tmp").c_str(), F_OK) != 0);   // no temporary left

    bool threw = false;
    try { PhaseTimes::writeFile(std::string(dir) + "/no/such/dir/x.json", "x"); }
    catch (const std::runtime_error& e)
    {
        threw = std::string(e.what()).find("cannot write") != std::string::npos;
    }
    CHECK(threw);
    std::remove(path.c_str());
    rmdir(dir);
}
