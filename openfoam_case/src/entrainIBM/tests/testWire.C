// The wire format against the shared example bytes (tests/data/wire/README.md)
#include "testing.H"
#include "wire/WireFormat.H"

#include <fstream>
#include <iterator>

using namespace entrain;

static wire::Bytes readExample(const std::string& name)
{
    std::ifstream f(testing::dataDir + "/" + name, std::ios::binary);
    return wire::Bytes(std::istreambuf_iterator<char>(f), {});
}

static std::vector<wire::ParticleState> exampleStates()
{
    wire::ParticleState a{7, 0, 0.0075, {0.01, -0.02, 0.03}, {0.1, 0.0, -0.25}, {0.0, 5.0, 0.0}};
    wire::ParticleState b{42, wire::flagFixed, 0.0005, {-1.5, 2.25, 1e-3}, {0, 0, 0}, {0, 0, 0}};
    return {a, b};
}

static std::vector<wire::ParticleForce> exampleForces()
{
    wire::ParticleForce a{7, {1.25e-3, -2.5e-4, 3.0}, {1e-7, -2e-7, 0.0}, 1.5e-4};
    wire::ParticleForce b{42, {0.0, 0.0, -9.80665}, {0, 0, 0}, 0.0};
    return {a, b};
}

TEST(wire_states_decode_and_encode)
{
    const wire::Bytes bytes = readExample("states.bin");
    CHECK(bytes.size() == 40 + 2*96);
    const wire::Header h = wire::decodeHeader(bytes.data(), bytes.size());
    CHECK(h.kind == wire::Kind::states);
    CHECK(h.flags == wire::flagFinal);
    CHECK(h.step == 12);
    CHECK(h.time == 0.006);
    CHECK(h.count == 2);
    const auto states = wire::decodeStates(h, bytes.data() + wire::headerSize);
    const auto expected = exampleStates();
    for (int p = 0; p < 2; ++p)
    {
        CHECK(states[p].id == expected[p].id);
        CHECK(states[p].flags == expected[p].flags);
        CHECK(states[p].radius == expected[p].radius);
        for (int a = 0; a < 3; ++a)
        {
            CHECK(states[p].position[a] == expected[p].position[a]);
            CHECK(states[p].velocity[a] == expected[p].velocity[a]);
            CHECK(states[p].angularVelocity[a] == expected[p].angularVelocity[a]);
        }
    }
    CHECK(wire::encodeStates(12, 0.006, wire::flagFinal, expected) == bytes);
}

TEST(wire_forces_decode_and_encode)
{
    const wire::Bytes bytes = readExample("forces.bin");
    const wire::Header h = wire::decodeHeader(bytes.data(), bytes.size());
    CHECK(h.kind == wire::Kind::forces);
    const auto forces = wire::decodeForces(h, bytes.data() + wire::headerSize);
    const auto expected = exampleForces();
    for (int p = 0; p < 2; ++p)
    {
        CHECK(forces[p].id == expected[p].id);
        CHECK(forces[p].slipRms == expected[p].slipRms);
        for (int a = 0; a < 3; ++a)
        {
            CHECK(forces[p].force[a] == expected[p].force[a]);
            CHECK(forces[p].torque[a] == expected[p].torque[a]);
        }
    }
    CHECK(wire::encodeForces(12, 0.006, expected) == bytes);
}

TEST(wire_hello_stop_error)
{
    CHECK(wire::encodeHello("0123456789abcdef0123456789abcdef") == readExample("hello.bin"));
    CHECK(wire::encodeStop(13, 0.0065) == readExample("stop.bin"));
    const wire::Bytes err = readExample("error.bin");
    CHECK(wire::encodeError(13, 0.0065, "DEM: particle 7 left the domain") == err);
    const wire::Header h = wire::decodeHeader(err.data(), err.size());
    CHECK(wire::decodeText(h, err.data() + wire::headerSize) == "DEM: particle 7 left the domain");
}

static std::string errorOf(wire::Bytes b)
{
    try { wire::decodeHeader(b.data(), b.size()); }
    catch (const wire::WireError& e) { return e.what(); }
    return "";
}

TEST(wire_malformed_headers_name_the_field)
{
    const wire::Bytes good = readExample("states.bin");
    wire::Bytes b = good; b[0] = 'X';
    CHECK(errorOf(b).rfind("magic", 0) == 0);
    b = good; b[4] = 2;
    CHECK(errorOf(b).rfind("version", 0) == 0);
    b = good; b[6] = 9;
    CHECK(errorOf(b).rfind("kind", 0) == 0);
    b = good; b[12] = 3;   // count 3 but payload of 2
    CHECK(errorOf(b).rfind("payload_bytes", 0) == 0);
    b = good; b[39] = 0x7f;
    CHECK(errorOf(b).rfind("payload_bytes", 0) == 0);
    CHECK(errorOf(wire::Bytes(good.begin(), good.begin() + 20)).rfind("header", 0) == 0);
}
