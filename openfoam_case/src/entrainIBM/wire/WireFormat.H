/*---------------------------------------------------------------------------*\
Namespace
    entrain::wire

Description
    Encode and decode the entrain wire format, version 1 (docs/wire-format.md):
    a 40-byte little-endian header (magic "ENTR", version, kind, flags,
    count, step, time, payload bytes) and a payload of fixed-size records.
    Plain C++; tested against the example messages in tests/data/wire by tests/testWire.C.

SourceFiles
    WireFormat.C
\*---------------------------------------------------------------------------*/
#ifndef entrain_WireFormat_H
#define entrain_WireFormat_H

#include "../core/Vec3.H"

#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

namespace entrain
{
namespace wire
{

constexpr std::uint16_t version = 1;
constexpr std::size_t headerSize = 40;
constexpr std::size_t stateRecordSize = 96;
constexpr std::size_t forceRecordSize = 64;
constexpr std::uint64_t maxPayload = 1ull << 30;

constexpr std::uint32_t flagFinal = 1u;      // header: last step
constexpr std::uint32_t flagFixed = 1u;      // state record: never moves

enum class Kind : std::uint16_t
{
    hello = 1, states = 2, forces = 3, stop = 4, error = 5
};

std::string kindName(Kind kind);

//- A malformed message; what() names the offending field
class WireError : public std::runtime_error
{
public:
    using std::runtime_error::runtime_error;
};

struct Header
{
    Kind kind;
    std::uint32_t flags;
    std::uint32_t count;
    std::int64_t step;
    double time;
    std::uint64_t payloadBytes;
};

struct ParticleState
{
    std::int64_t id;
    std::uint32_t flags;
    double radius;
    Vec3 position;
    Vec3 velocity;
    Vec3 angularVelocity;
};

struct ParticleForce
{
    std::int64_t id;
    Vec3 force;
    Vec3 torque;
    double slipRms;
};

using Bytes = std::vector<std::uint8_t>;

Bytes encodeHello(const std::string& token);
Bytes encodeStates
(
    std::int64_t step, double time, std::uint32_t flags,
    const std::vector<ParticleState>& states
);
Bytes encodeForces
(
    std::int64_t step, double time, const std::vector<ParticleForce>& forces
);
Bytes encodeStop(std::int64_t step, double time);
Bytes encodeError(std::int64_t step, double time, const std::string& text);

//- Decode and check a header (magic, version, kind, payload size)
Header decodeHeader(const std::uint8_t* data, std::size_t size);

std::vector<ParticleState> decodeStates(const Header& h, const std::uint8_t* payload);
std::vector<ParticleForce> decodeForces(const Header& h, const std::uint8_t* payload);
std::string decodeText(const Header& h, const std::uint8_t* payload);

} // namespace wire
} // namespace entrain

#endif
