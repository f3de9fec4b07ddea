#include "RestartState.H"

#include <cstdio>
#include <cstring>
#include <fstream>
#include <iterator>
#include <stdexcept>

namespace entrain
{

namespace
{

const char magic[8] = {'E', 'N', 'T', 'R', 'I', 'B', 'M', '1'};

void putCount(std::string& out, std::int64_t n)
{
    out.append(reinterpret_cast<const char*>(&n), sizeof n);
}

void putVectors(std::string& out, const std::vector<Vec3>& v)
{
    putCount(out, static_cast<std::int64_t>(v.size()));
    out.append(reinterpret_cast<const char*>(v.data()), v.size()*sizeof(Vec3));
}

struct Reader
{
    const std::string& bytes;
    const std::string& path;
    std::size_t at;

    void take(void* into, std::size_t n)
    {
        if (bytes.size() - at < n)
        {
            throw std::runtime_error(path + ": truncated at byte " + std::to_string(at));
        }
        std::memcpy(into, bytes.data() + at, n);
        at += n;
    }

    std::int64_t count()
    {
        std::int64_t n = 0;
        take(&n, sizeof n);
        if (n < 0 || static_cast<std::uint64_t>(n) > (bytes.size() - at))
        {
            throw std::runtime_error(path + ": bad count " + std::to_string(n) + " at byte "
                                     + std::to_string(at - sizeof n));
        }
        return n;
    }

    std::vector<Vec3> vectors()
    {
        std::vector<Vec3> v(static_cast<std::size_t>(count()));
        take(v.data(), v.size()*sizeof(Vec3));
        return v;
    }
};

bool same(const std::vector<Vec3>& a, const std::vector<Vec3>& b)
{
    return a.size() == b.size()
        && (a.empty() || std::memcmp(a.data(), b.data(), a.size()*sizeof(Vec3)) == 0);
}

} // namespace


static_assert(sizeof(Vec3) == 3*sizeof(double), "Vec3 must be three packed doubles");


void RestartState::write(const std::string& path) const
{
    std::string out(magic, sizeof magic);
    putCount(out, step);
    out.append(reinterpret_cast<const char*>(&previousDt), sizeof previousDt);
    out.append(reinterpret_cast<const char*>(&time), sizeof time);
    putCount(out, static_cast<std::int64_t>(states.size()));
    for (const auto& p : states)
    {
        const std::int64_t flags = p.flags;
        putCount(out, p.id);
        putCount(out, flags);
        out.append(reinterpret_cast<const char*>(&p.radius), sizeof p.radius);
        putVectors(out, {p.position, p.velocity, p.angularVelocity});
    }
    putVectors(out, previousU);
    putVectors(out, previousLinear);
    putVectors(out, previousAngular);
    putCount(out, static_cast<std::int64_t>(localSphere.size()));
    for (std::size_t s = 0; s < localSphere.size(); ++s)
    {
        putCount(out, localSphere[s]);
        putVectors(out, forcing.at(s));
    }
    const std::string partial = path + ".partial";
    {
        std::ofstream f(partial, std::ios::binary | std::ios::trunc);
        f.write(out.data(), static_cast<std::streamsize>(out.size()));
        f.flush();
        if (!f)
        {
            throw std::runtime_error(partial + ": could not write");
        }
    }
    if (std::rename(partial.c_str(), path.c_str()) != 0)
    {
        throw std::runtime_error(path + ": could not rename " + partial + " to it");
    }
}


RestartState RestartState::read(const std::string& path)
{
    std::ifstream f(path, std::ios::binary);
    if (!f)
    {
        throw std::runtime_error(path + ": cannot open");
    }
    const std::string bytes((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
    Reader in{bytes, path, 0};
    char head[sizeof magic];
    in.take(head, sizeof head);
    if (std::memcmp(head, magic, sizeof magic) != 0)
    {
        throw std::runtime_error(path + ": not an entrainIBM state (magic)");
    }
    RestartState s;
    in.take(&s.step, sizeof s.step);
    in.take(&s.previousDt, sizeof s.previousDt);
    in.take(&s.time, sizeof s.time);
    const std::int64_t spheres = in.count();
    for (std::int64_t k = 0; k < spheres; ++k)
    {
        wire::ParticleState p{};
        std::int64_t flags = 0;
        in.take(&p.id, sizeof p.id);
        in.take(&flags, sizeof flags);
        p.flags = static_cast<std::uint32_t>(flags);
        in.take(&p.radius, sizeof p.radius);
        const std::vector<Vec3> v = in.vectors();
        if (v.size() != 3)
        {
            throw std::runtime_error(path + ": sphere " + std::to_string(k) + " has "
                                     + std::to_string(v.size()) + " vectors; expected 3");
        }
        p.position = v[0];
        p.velocity = v[1];
        p.angularVelocity = v[2];
        s.states.push_back(p);
    }
    s.previousU = in.vectors();
    s.previousLinear = in.vectors();
    s.previousAngular = in.vectors();
    const std::int64_t local = in.count();
    for (std::int64_t k = 0; k < local; ++k)
    {
        std::int64_t g = 0;
        in.take(&g, sizeof g);
        s.localSphere.push_back(g);
        s.forcing.push_back(in.vectors());
    }
    if (in.at != bytes.size())
    {
        throw std::runtime_error(path + ": " + std::to_string(bytes.size() - in.at)
                                 + " bytes after the end");
    }
    return s;
}


bool operator==(const RestartState& a, const RestartState& b)
{
    if (a.step != b.step || std::memcmp(&a.previousDt, &b.previousDt, sizeof(double)) != 0
     || std::memcmp(&a.time, &b.time, sizeof(double)) != 0
     || !same(a.previousU, b.previousU) || !same(a.previousLinear, b.previousLinear)
     || !same(a.previousAngular, b.previousAngular) || a.localSphere != b.localSphere
     || a.forcing.size() != b.forcing.size() || a.states.size() != b.states.size())
    {
        return false;
    }
    for (std::size_t s = 0; s < a.states.size(); ++s)
    {
        const auto& p = a.states[s];
        const auto& q = b.states[s];
        if (p.id != q.id || p.flags != q.flags || !same({p.position, p.velocity, p.angularVelocity},
            {q.position, q.velocity, q.angularVelocity}) || std::memcmp(&p.radius, &q.radius, sizeof(double)))
        {
            return false;
        }
    }
    for (std::size_t s = 0; s < a.forcing.size(); ++s)
    {
        if (!same(a.forcing[s], b.forcing[s])) return false;
    }
    return true;
}

} // namespace entrain
