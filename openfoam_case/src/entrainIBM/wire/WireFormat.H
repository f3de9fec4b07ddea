/*---------------------------------------------------------------------------*\
Namespace
    entrain::wire

Description
    Encode and decode the entrain wire format, version 3 (docs/wire-format.md):
    a 48-byte little-endian header (magic "ENTR", version, kind, flags,
    count, step, time, payload bytes, courant) and a payload of fixed-size records.
    Plain C++; tested against the example messages in tests/data/wire by tests/testWire.C.

    A malformed message throws WireError whose field() is its verdict
    (docs/wire-format.md, "Verdicts"): the first of header, magic, version,
    kind, count, payload_bytes, length, text that fails. decodeHeader makes
    the checks up to payload_bytes, from the 48 header bytes alone, so that
    a receiver knows the payload is small enough before it reads any of it;
    checkPayload makes the rest. verdict() gives the same answer as the
    Python codec (workflow/exchange) on the same bytes (tests/test_fuzz_wire.py).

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

constexpr std::uint16_t version = 3;
constexpr std::size_t headerSize = 48;
constexpr std::size_t stateRecordSize = 96;
constexpr std::size_t forceRecordSize = 88;
constexpr std::uint64_t maxPayload = 1ull << 30;
constexpr std::uint32_t maxHello = 256;        // bytes of a HELLO (token or proof)
constexpr std::uint32_t maxErrorText = 1u << 16; // bytes of an ERROR text

constexpr std::uint32_t flagFinal = 1u;      // header: last step
constexpr std::uint32_t flagWrite = 2u;      // header of STATES(n): OpenFOAM writes step n
constexpr std::uint32_t flagFixed = 1u;      // state record: never moves

enum class Kind : std::uint16_t
{
    hello = 1, states = 2, forces = 3, stop = 4, error = 5
};

std::string kindName(Kind kind);

//- A malformed message; field() is the verdict, what() "field: reason"
class WireError : public std::runtime_error
{
public:
    WireError(const std::string& field, const std::string& reason)
    :
        std::runtime_error(field + ": " + reason),
        field_(field)
    {}

    const std::string& field() const { return field_; }

private:
    std::string field_;
};

struct Header
{
    Kind kind;
    std::uint32_t flags;
    std::uint32_t count;
    std::int64_t step;
    double time;
    std::uint64_t payloadBytes;
    double courant;   // FORCES: the step's largest cell Courant number; else 0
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
    Vec3 probeVelocity;   // fluid velocity at the probe point, m/s; NaN: not sampled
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
    std::int64_t step, double time, const std::vector<ParticleForce>& forces,
    double courant = 0
);
Bytes encodeStop(std::int64_t step, double time);
Bytes encodeError(std::int64_t step, double time, const std::string& text);

//- The largest count a kind may carry (records; bytes for HELLO, ERROR)
std::uint64_t maxCount(Kind kind);

//- Decode and check a header: header size, magic, version, kind, count,
//  payload_bytes, in this order
Header decodeHeader(const std::uint8_t* data, std::size_t size);

//- Check the size bytes that followed a checked header: length, text
void checkPayload(const Header& h, const std::uint8_t* payload, std::size_t size);

//- The verdict on data as one whole message: "ok" or the failing check
std::string verdict(const std::uint8_t* data, std::size_t size);

std::vector<ParticleState> decodeStates(const Header& h, const std::uint8_t* payload);
std::vector<ParticleForce> decodeForces(const Header& h, const std::uint8_t* payload);
std::string decodeText(const Header& h, const std::uint8_t* payload);

//- Whether size bytes are well-formed UTF-8 (RFC 3629: no overlong forms,
//  no surrogates, nothing above U+10FFFF), as Python's strict decoder says
bool isUtf8(const std::uint8_t* text, std::size_t size);

} // namespace wire
} // namespace entrain

#endif
