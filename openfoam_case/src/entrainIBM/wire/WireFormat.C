#include "WireFormat.H"

#include <cstring>

namespace entrain
{
namespace wire
{

namespace
{

// Explicit little-endian packing, independent of the host's byte order.
template<class UInt>
void putUInt(Bytes& b, UInt v)
{
    for (std::size_t i = 0; i < sizeof(UInt); ++i)
    {
        b.push_back(static_cast<std::uint8_t>(v >> (8*i)));
    }
}

template<class UInt>
UInt getUInt(const std::uint8_t* p)
{
    UInt v = 0;
    for (std::size_t i = 0; i < sizeof(UInt); ++i)
    {
        v |= static_cast<UInt>(p[i]) << (8*i);
    }
    return v;
}

void putDouble(Bytes& b, double d)
{
    std::uint64_t u;
    std::memcpy(&u, &d, sizeof u);
    putUInt<std::uint64_t>(b, u);
}

double getDouble(const std::uint8_t* p)
{
    const std::uint64_t u = getUInt<std::uint64_t>(p);
    double d;
    std::memcpy(&d, &u, sizeof d);
    return d;
}

void putVec(Bytes& b, const Vec3& v)
{
    putDouble(b, v.x); putDouble(b, v.y); putDouble(b, v.z);
}

Vec3 getVec(const std::uint8_t* p)
{
    return {getDouble(p), getDouble(p + 8), getDouble(p + 16)};
}

Bytes header
(
    Kind kind, std::uint32_t flags, std::uint32_t count,
    std::int64_t step, double time, std::uint64_t payloadBytes,
    double courant = 0
)
{
    Bytes b;
    b.reserve(headerSize + payloadBytes);
    b.push_back('E'); b.push_back('N'); b.push_back('T'); b.push_back('R');
    putUInt<std::uint16_t>(b, version);
    putUInt<std::uint16_t>(b, static_cast<std::uint16_t>(kind));
    putUInt<std::uint32_t>(b, flags);
    putUInt<std::uint32_t>(b, count);
    putUInt<std::uint64_t>(b, static_cast<std::uint64_t>(step));
    putDouble(b, time);
    putUInt<std::uint64_t>(b, payloadBytes);
    putDouble(b, courant);
    return b;
}

std::size_t recordSize(Kind kind)
{
    switch (kind)
    {
        case Kind::states: return stateRecordSize;
        case Kind::forces: return forceRecordSize;
        case Kind::stop: return 0;
        default: return 1;   // hello, error: count is in bytes
    }
}

} // namespace

std::string kindName(Kind kind)
{
    switch (kind)
    {
        case Kind::hello: return "HELLO";
        case Kind::states: return "STATES";
        case Kind::forces: return "FORCES";
        case Kind::stop: return "STOP";
        case Kind::error: return "ERROR";
    }
    return "UNKNOWN";
}

Bytes encodeHello(const std::string& token)
{
    Bytes b = header(Kind::hello, 0, token.size(), 0, 0.0, token.size());
    b.insert(b.end(), token.begin(), token.end());
    return b;
}

Bytes encodeStates
(
    std::int64_t step, double time, std::uint32_t flags,
    const std::vector<ParticleState>& states
)
{
    Bytes b = header
    (
        Kind::states, flags, states.size(), step, time,
        states.size()*stateRecordSize
    );
    for (const auto& s : states)
    {
        putUInt<std::uint64_t>(b, static_cast<std::uint64_t>(s.id));
        putUInt<std::uint32_t>(b, s.flags);
        putUInt<std::uint32_t>(b, 0);
        putDouble(b, s.radius);
        putVec(b, s.position);
        putVec(b, s.velocity);
        putVec(b, s.angularVelocity);
    }
    return b;
}

Bytes encodeForces
(
    std::int64_t step, double time, const std::vector<ParticleForce>& forces,
    double courant
)
{
    Bytes b = header
    (
        Kind::forces, 0, forces.size(), step, time,
        forces.size()*forceRecordSize, courant
    );
    for (const auto& f : forces)
    {
        putUInt<std::uint64_t>(b, static_cast<std::uint64_t>(f.id));
        putVec(b, f.force);
        putVec(b, f.torque);
        putDouble(b, f.slipRms);
        putVec(b, f.probeVelocity);
    }
    return b;
}

Bytes encodeStop(std::int64_t step, double time)
{
    return header(Kind::stop, 0, 0, step, time, 0);
}

Bytes encodeError(std::int64_t step, double time, const std::string& text)
{
    Bytes b = header(Kind::error, 0, text.size(), step, time, text.size());
    b.insert(b.end(), text.begin(), text.end());
    return b;
}

std::uint64_t maxCount(Kind kind)
{
    switch (kind)
    {
        case Kind::hello: return maxHello;
        case Kind::error: return maxErrorText;
        case Kind::stop: return 0;
        default: return maxPayload/recordSize(kind);
    }
}


Header decodeHeader(const std::uint8_t* p, std::size_t size)
{
    if (size < headerSize)
    {
        throw WireError
        (
            "header", std::to_string(size) + " bytes, shorter than the 48-byte header"
        );
    }
    if (std::memcmp(p, "ENTR", 4) != 0)
    {
        throw WireError("magic", "not 'ENTR'");
    }
    const std::uint16_t v = getUInt<std::uint16_t>(p + 4);
    if (v != version)
    {
        throw WireError("version", "got " + std::to_string(v) + "; accepted: " + std::to_string(version));
    }
    const std::uint16_t k = getUInt<std::uint16_t>(p + 6);
    if (k < 1 || k > 5)
    {
        throw WireError("kind", "got " + std::to_string(k) + "; accepted: 1 to 5");
    }
    Header h;
    h.kind = static_cast<Kind>(k);
    h.flags = getUInt<std::uint32_t>(p + 8);
    h.count = getUInt<std::uint32_t>(p + 12);
    h.step = static_cast<std::int64_t>(getUInt<std::uint64_t>(p + 16));
    h.time = getDouble(p + 24);
    h.payloadBytes = getUInt<std::uint64_t>(p + 32);
    h.courant = getDouble(p + 40);
    const std::uint64_t least = h.kind == Kind::hello ? 1 : 0;
    if (h.count < least || h.count > maxCount(h.kind))
    {
        throw WireError
        (
            "count",
            "got " + std::to_string(h.count) + " for " + kindName(h.kind)
          + "; accepted: " + std::to_string(least) + " to "
          + std::to_string(maxCount(h.kind))
        );
    }
    if (h.payloadBytes != std::uint64_t(h.count)*recordSize(h.kind))
    {
        throw WireError
        (
            "payload_bytes",
            std::to_string(h.payloadBytes) + " does not match count "
          + std::to_string(h.count) + " of " + kindName(h.kind)
        );
    }
    return h;
}


bool isUtf8(const std::uint8_t* s, std::size_t size)
{
    std::size_t i = 0;
    while (i < size)
    {
        const std::uint8_t c = s[i];
        if (c < 0x80)
        {
            ++i;
            continue;
        }
        // The lead byte gives the length and the range of the second byte
        // (RFC 3629, section 4): what excludes overlong forms, surrogates
        // and code points above U+10FFFF.
        std::size_t n;
        std::uint8_t lo = 0x80, hi = 0xBF;
        if (c >= 0xC2 && c <= 0xDF) { n = 2; }
        else if (c == 0xE0) { n = 3; lo = 0xA0; }
        else if (c >= 0xE1 && c <= 0xEC) { n = 3; }
        else if (c == 0xED) { n = 3; hi = 0x9F; }
        else if (c >= 0xEE && c <= 0xEF) { n = 3; }
        else if (c == 0xF0) { n = 4; lo = 0x90; }
        else if (c >= 0xF1 && c <= 0xF3) { n = 4; }
        else if (c == 0xF4) { n = 4; hi = 0x8F; }
        else { return false; }
        if (size - i < n || s[i + 1] < lo || s[i + 1] > hi)
        {
            return false;
        }
        for (std::size_t j = 2; j < n; ++j)
        {
            if (s[i + j] < 0x80 || s[i + j] > 0xBF) return false;
        }
        i += n;
    }
    return true;
}


void checkPayload(const Header& h, const std::uint8_t* p, std::size_t size)
{
    if (size != h.payloadBytes)
    {
        throw WireError
        (
            "length",
            "header announces " + std::to_string(h.payloadBytes)
          + " payload bytes; " + std::to_string(size) + " follow it"
        );
    }
    if (h.kind == Kind::hello)
    {
        for (std::size_t i = 0; i < size; ++i)
        {
            if (p[i] >= 0x80)
            {
                throw WireError
                (
                    "text", "HELLO text is not ascii (byte " + std::to_string(i) + ")"
                );
            }
        }
    }
    if (h.kind == Kind::error && !isUtf8(p, size))
    {
        throw WireError("text", "ERROR text is not utf-8");
    }
}


std::string verdict(const std::uint8_t* data, std::size_t size)
{
    try
    {
        const Header h = decodeHeader(data, size);
        checkPayload(h, data + headerSize, size - headerSize);
    }
    catch (const WireError& e)
    {
        return e.field();
    }
    return "ok";
}


std::vector<ParticleState> decodeStates(const Header& h, const std::uint8_t* p)
{
    if (h.kind != Kind::states)
    {
        throw WireError("kind", "got " + kindName(h.kind) + "; expected STATES");
    }
    std::vector<ParticleState> out(h.count);
    for (std::uint32_t i = 0; i < h.count; ++i, p += stateRecordSize)
    {
        ParticleState& s = out[i];
        s.id = static_cast<std::int64_t>(getUInt<std::uint64_t>(p));
        s.flags = getUInt<std::uint32_t>(p + 8);
        s.radius = getDouble(p + 16);
        s.position = getVec(p + 24);
        s.velocity = getVec(p + 48);
        s.angularVelocity = getVec(p + 72);
    }
    return out;
}

std::vector<ParticleForce> decodeForces(const Header& h, const std::uint8_t* p)
{
    if (h.kind != Kind::forces)
    {
        throw WireError("kind", "got " + kindName(h.kind) + "; expected FORCES");
    }
    std::vector<ParticleForce> out(h.count);
    for (std::uint32_t i = 0; i < h.count; ++i, p += forceRecordSize)
    {
        ParticleForce& f = out[i];
        f.id = static_cast<std::int64_t>(getUInt<std::uint64_t>(p));
        f.force = getVec(p + 8);
        f.torque = getVec(p + 32);
        f.slipRms = getDouble(p + 56);
        f.probeVelocity = getVec(p + 64);
    }
    return out;
}

std::string decodeText(const Header& h, const std::uint8_t* p)
{
    return std::string(reinterpret_cast<const char*>(p), h.payloadBytes);
}

} // namespace wire
} // namespace entrain
