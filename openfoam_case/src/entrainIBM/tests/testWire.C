// The wire format against the shared example bytes (tests/data/wire/README.md)
#include "testing.H"
#include "wire/WireFormat.H"

#include <cmath>
#include <fstream>
#include <limits>
#include <iterator>
#include <sstream>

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
    const double nan = std::numeric_limits<double>::quiet_NaN();
    wire::ParticleForce a{7, {1.25e-3, -2.5e-4, 3.0}, {1e-7, -2e-7, 0.0}, 1.5e-4, {0.0625, -0.125, 2.5e-3}};
    wire::ParticleForce b{42, {0.0, 0.0, -9.80665}, {0, 0, 0}, 0.0, {nan, nan, nan}};
    return {a, b};
}

TEST(wire_states_decode_and_encode)
{
    const wire::Bytes bytes = readExample("states.bin");
    CHECK(wire::headerSize == 48);
    CHECK(wire::version == 3);
    CHECK(wire::forceRecordSize == 88);
    CHECK(bytes.size() == 48 + 2*96);
    const wire::Header h = wire::decodeHeader(bytes.data(), bytes.size());
    CHECK(h.kind == wire::Kind::states);
    CHECK(h.flags == wire::flagFinal);
    CHECK(h.step == 12);
    CHECK(h.time == 0.006);
    CHECK(h.count == 2);
    CHECK(h.courant == 0.0);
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

TEST(wire_states_write_flag)
{
    // Bit 1 WRITE: the fluid writes step 11 (tests/data/wire/README.md)
    const wire::Bytes bytes = readExample("states-write.bin");
    const wire::Header h = wire::decodeHeader(bytes.data(), bytes.size());
    CHECK(h.kind == wire::Kind::states);
    CHECK(h.flags == wire::flagWrite);
    CHECK((h.flags & wire::flagFinal) == 0);
    CHECK(h.step == 11);
    CHECK(h.time == 0.0055);
    CHECK(wire::encodeStates(11, 0.0055, wire::flagWrite, exampleStates()) == bytes);
}

TEST(wire_forces_decode_and_encode)
{
    const wire::Bytes bytes = readExample("forces.bin");
    const wire::Header h = wire::decodeHeader(bytes.data(), bytes.size());
    CHECK(h.kind == wire::Kind::forces);
    CHECK(bytes.size() == 48 + 2*88);
    CHECK(h.courant == 0.4375);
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
            CHECK(forces[0].probeVelocity[a] == expected[0].probeVelocity[a]);
            CHECK(std::isnan(forces[1].probeVelocity[a]));
        }
    }
    CHECK(wire::encodeForces(12, 0.006, expected, 0.4375) == bytes);
    CHECK(wire::encodeForces(12, 0.006, expected) != bytes);   // courant defaults to 0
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

static std::string fieldOf(wire::Bytes b)
{
    try { wire::decodeHeader(b.data(), b.size()); }
    catch (const wire::WireError& e) { return e.field(); }
    return "ok";
}

TEST(wire_malformed_headers_name_the_field)
{
    const wire::Bytes good = readExample("states.bin");
    wire::Bytes b = good; b[0] = 'X';
    CHECK(errorOf(b).rfind("magic", 0) == 0);
    b = good; b[4] = 1;   // version 1 (40-byte header): refused
    CHECK(errorOf(b).rfind("version", 0) == 0);
    b = good; b[4] = 2;   // version 2 (FORCES without probe_velocity): refused
    CHECK(errorOf(b).rfind("version", 0) == 0);
    b = good; b[4] = 4;
    CHECK(errorOf(b).rfind("version", 0) == 0);
    b = good; b[6] = 9;
    CHECK(errorOf(b).rfind("kind", 0) == 0);
    b = good; b[12] = 3;   // count 3 but payload of 2
    CHECK(errorOf(b).rfind("payload_bytes", 0) == 0);
    CHECK(fieldOf(b) == "payload_bytes");
    b = good; b[39] = 0x7f;
    CHECK(errorOf(b).rfind("payload_bytes", 0) == 0);
    CHECK(errorOf(wire::Bytes(good.begin(), good.begin() + 20)).rfind("header", 0) == 0);
}

// Every file of tests/data/wire/malformed gets the verdict its manifest
// names (make_examples.py writes both; the Python decoders read the same).
TEST(wire_malformed_corpus_verdicts_match_the_manifest)
{
    std::ifstream manifest(testing::dataDir + "/malformed/verdicts.txt");
    CHECK(manifest.good());
    std::string line;
    int files = 0;
    while (std::getline(manifest, line))
    {
        if (line.empty() || line[0] == '#') continue;
        std::istringstream fields(line);
        std::string name, expected;
        fields >> name >> expected;
        const wire::Bytes bytes = readExample("malformed/" + name);
        const std::string got = wire::verdict(bytes.data(), bytes.size());
        if (got != expected)
        {
            std::cerr << "  " << name << ": verdict " << got << ", manifest " << expected << "\n";
        }
        CHECK(got == expected);
        ++files;
    }
    CHECK(files >= 50);
}

TEST(wire_stop_with_a_count_is_refused_naming_count)
{
    wire::Bytes b = readExample("stop.bin");
    b[12] = 1;
    CHECK(fieldOf(b) == "count");
}

TEST(wire_hello_over_256_bytes_is_refused_before_its_payload)
{
    // The 48 header bytes alone: a HELLO announcing 1 GiB is refused from them
    const wire::Bytes hello = readExample("hello.bin");
    wire::Bytes b(hello.begin(), hello.begin() + wire::headerSize);
    b[12] = 0; b[13] = 0; b[14] = 0; b[15] = 0x40;       // count 2^30
    b[32] = 0; b[33] = 0; b[34] = 0; b[35] = 0x40;       // payload_bytes 2^30
    CHECK(fieldOf(b) == "count");
}

TEST(wire_utf8_validation_follows_rfc3629)
{
    auto ok = [](const std::string& s)
    {
        return wire::isUtf8(reinterpret_cast<const std::uint8_t*>(s.data()), s.size());
    };
    CHECK(ok(""));
    CHECK(ok("plain"));
    CHECK(ok("\xc2\xb5 \xe2\x82\xac \xf0\x9f\x98\x80 \xf4\x8f\xbf\xbf"));
    CHECK(!ok("\xc0\xaf"));            // overlong
    CHECK(!ok("\xe0\x9f\xbf"));        // overlong 3-byte
    CHECK(!ok("\xed\xa0\x80"));        // surrogate
    CHECK(!ok("\xf4\x90\x80\x80"));    // above U+10FFFF
    CHECK(!ok("\xe2\x82"));            // truncated
    CHECK(!ok("\x80"));                // lone continuation
}
