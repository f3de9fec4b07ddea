// The library's restart file (core/RestartState): round trip, and a damaged
// file refused with its reason
#include "testing.H"
#include "core/RestartState.H"

#include <cstdio>
#include <fstream>
#include <iterator>
#include <stdexcept>
#include <string>
#include <unistd.h>

using namespace entrain;

namespace
{

std::string scratchPath(const char* name)
{
    return "/tmp/entrainIBM-test-" + std::to_string(::getpid()) + "-" + name;
}

RestartState example()
{
    RestartState s;
    s.step = 41;
    s.previousDt = 1.0/3.0;
    s.time = 0.1 + 0.2;
    s.states = {wire::ParticleState{7, 1u, 0.25, {1, 2, 3}, {4, 5, 6}, {7, 8, 9}}};
    s.previousU = {{0.1, -0.2, 1e-300}, {5, 6, 7}};
    s.previousLinear = {{1, 2, 3}};
    s.previousAngular = {{-1, -2, -3}};
    s.localSphere = {0};
    s.forcing = {{{0.5, 0.25, 0.125}, {1e-17, 0, -3}}};
    return s;
}

std::string refusal(const std::string& path)
{
    try
    {
        RestartState::read(path);
    }
    catch (const std::runtime_error& e)
    {
        return e.what();
    }
    return "";
}

}

TEST(restart_state_round_trip_and_damage)
{
    const std::string path = scratchPath("state");
    const RestartState s = example();
    s.write(path);
    CHECK(RestartState::read(path) == s);

    std::ifstream in(path, std::ios::binary);
    const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    in.close();
    // 8 magic + 8 step + 8 dt + 8 time + (8 + 8 + 8 + 8 + (8 + 72)) + (8 + 48) + (8 + 24)
    // + (8 + 24) + 8 + 8 + (8 + 48)
    CHECK(bytes.size() == 336);

    std::ofstream(path, std::ios::binary | std::ios::trunc) << bytes.substr(0, bytes.size() - 5);
    CHECK(refusal(path).find("truncated") != std::string::npos);

    std::ofstream(path, std::ios::binary | std::ios::trunc) << bytes + "x";
    CHECK(refusal(path).find("after the end") != std::string::npos);

    std::ofstream(path, std::ios::binary | std::ios::trunc) << "ENTRIBM2" + bytes.substr(8);
    CHECK(refusal(path).find("magic") != std::string::npos);

    std::remove(path.c_str());
    CHECK(refusal(path).find("cannot open") != std::string::npos);
}
