#include "ExchangeClient.H"

#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <thread>

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <unistd.h>

#include <openssl/evp.h>
#include <openssl/hmac.h>

namespace entrain
{

namespace
{

using Clock = std::chrono::steady_clock;

double secondsSince(Clock::time_point t0)
{
    return std::chrono::duration<double>(Clock::now() - t0).count();
}

std::string sysError(const std::string& what)
{
    return what + ": " + std::strerror(errno);
}

//- At most this many payload bytes are allocated ahead of those received
constexpr std::size_t receiveChunk = 1u << 20;

//- How long a socket receive or a file poll sleeps at most between two
//  looks at the coupler (CouplerWatch), in ms
constexpr int watchEveryMs = 500;

// ---------------------------------------------------------------- sockets

class SocketClient : public ExchangeClient
{
public:
    SocketClient(const std::string& address, double timeout, const CouplerWatch& coupler)
    :
        ExchangeClient(address, timeout, coupler),
        fd_(-1)
    {
        if (address.rfind("unix:", 0) == 0)
        {
            const std::string path = address.substr(5);
            sockaddr_un sa{};
            if (path.size() >= sizeof(sa.sun_path))
            {
                throw ExchangeError("ENTRAIN_EXCHANGE: socket path too long: " + path);
            }
            sa.sun_family = AF_UNIX;
            std::strncpy(sa.sun_path, path.c_str(), sizeof(sa.sun_path) - 1);
            fd_ = ::socket(AF_UNIX, SOCK_STREAM, 0);
            if (fd_ < 0) throw ExchangeError(sysError("socket"));
            connectWithRetry(reinterpret_cast<sockaddr*>(&sa), sizeof sa);
        }
        else
        {
            // tcp:127.0.0.1:PORT; loopback only
            const std::string rest = address.substr(4);
            const auto colon = rest.rfind(':');
            const std::string host = rest.substr(0, colon);
            if (colon == std::string::npos || host != "127.0.0.1")
            {
                throw ExchangeError
                (
                    "ENTRAIN_EXCHANGE: got '" + address
                  + "'; accepted: tcp:127.0.0.1:PORT (loopback only)"
                );
            }
            sockaddr_in sa{};
            sa.sin_family = AF_INET;
            sa.sin_port = htons(static_cast<uint16_t>(std::atoi(rest.substr(colon + 1).c_str())));
            inet_pton(AF_INET, host.c_str(), &sa.sin_addr);
            fd_ = ::socket(AF_INET, SOCK_STREAM, 0);
            if (fd_ < 0) throw ExchangeError(sysError("socket"));
            int one = 1;
            setsockopt(fd_, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
            connectWithRetry(reinterpret_cast<sockaddr*>(&sa), sizeof sa);
        }
    }

    ~SocketClient() override
    {
        if (fd_ >= 0) ::close(fd_);
    }

    void send(const wire::Bytes& m) override
    {
        std::size_t done = 0;
        while (done < m.size())
        {
            const ssize_t n = ::send(fd_, m.data() + done, m.size() - done, MSG_NOSIGNAL);
            if (n < 0)
            {
                if (errno == EINTR) continue;
                if (errno == EPIPE || errno == ECONNRESET)
                {
                    throw ExchangeError
                    (
                        "the coupler closed the connection while the library sent to it"
                    );
                }
                throw ExchangeError(sysError("sending to the coupler"));
            }
            done += static_cast<std::size_t>(n);
        }
    }

protected:
    Message next(wire::Kind kind, std::int64_t step) override
    {
        const std::string what =
            wire::kindName(kind) + " of step " + std::to_string(step);
        const auto t0 = Clock::now();
        std::uint8_t head[wire::headerSize];
        readExactly(head, sizeof head, t0, what);
        Message m;
        m.header = wire::decodeHeader(head, sizeof head);
        // Grow the payload as its bytes arrive: a header announcing more than
        // the coupler sends costs at most one chunk.
        while (m.payload.size() < m.header.payloadBytes)
        {
            const std::size_t have = m.payload.size();
            const std::size_t chunk = static_cast<std::size_t>
            (
                std::min<std::uint64_t>(receiveChunk, m.header.payloadBytes - have)
            );
            m.payload.resize(have + chunk);
            readExactly(m.payload.data() + have, chunk, t0, what);
        }
        wire::checkPayload(m.header, m.payload.data(), m.payload.size());
        return m;
    }

private:
    void connectWithRetry(sockaddr* sa, socklen_t len)
    {
        const auto t0 = Clock::now();
        while (::connect(fd_, sa, len) != 0)
        {
            coupler_.check("the connection to " + address_);
            if (secondsSince(t0) > timeout_)
            {
                throw ExchangeError
                (
                    sysError("could not connect to the coupler at " + address_)
                );
            }
            std::this_thread::sleep_for(std::chrono::milliseconds(20));
        }
    }

    void readExactly
    (
        std::uint8_t* buf, std::size_t size, Clock::time_point t0,
        const std::string& what
    )
    {
        std::size_t done = 0;
        while (done < size)
        {
            const double left = timeout_ - secondsSince(t0);
            if (left <= 0)
            {
                throw ExchangeError
                (
                    "timed out after " + std::to_string(int(timeout_))
                  + " s waiting for " + what + " from the coupler"
                );
            }
            pollfd pfd{fd_, POLLIN, 0};
            const int r = ::poll
            (
                &pfd, 1, static_cast<int>(std::min(left*1000, double(watchEveryMs))) + 1
            );
            if (r < 0 && errno != EINTR) throw ExchangeError(sysError("poll"));
            if (r <= 0)
            {
                coupler_.check(what);
                continue;
            }
            const ssize_t n = ::recv(fd_, buf + done, size - done, 0);
            if (n == 0 || (n < 0 && errno == ECONNRESET))
            {
                throw ExchangeError
                (
                    "the coupler closed the connection while the library waited for " + what
                );
            }
            if (n < 0)
            {
                if (errno == EINTR) continue;
                throw ExchangeError(sysError("receiving " + what));
            }
            done += static_cast<std::size_t>(n);
        }
    }

    std::string helloText(const std::string& token, const std::string&) const override
    {
        return token;   // never on disk: a 0600 Unix socket or loopback TCP
    }

    int fd_;
};

// ------------------------------------------------------------------ files

class FileClient : public ExchangeClient
{
public:
    FileClient(const std::string& address, double timeout, const CouplerWatch& coupler)
    :
        ExchangeClient(address, timeout, coupler),
        dir_(address.substr(5))
    {
        // The coupler creates the directory afresh, ours alone (0700); a
        // symbolic link or a directory others can reach is not the coupler's.
        struct stat st;
        if (::lstat(dir_.c_str(), &st) != 0 || !S_ISDIR(st.st_mode))
        {
            throw ExchangeError("ENTRAIN_EXCHANGE: no directory " + dir_);
        }
        if (st.st_uid != ::geteuid() || (st.st_mode & 077) != 0)
        {
            throw ExchangeError
            (
                "ENTRAIN_EXCHANGE: directory " + dir_ + " is not owner-only (0700) "
                "and ours; the coupler creates it so"
            );
        }
    }

    void send(const wire::Bytes& m) override
    {
        const wire::Header h = wire::decodeHeader(m.data(), m.size());
        const std::string name = fileName(h.kind, h.step, "library");
        const std::string tmp = dir_ + "/." + name + ".tmp";
        const std::string dst = dir_ + "/" + name;
        const int flags = O_WRONLY | O_CREAT | O_EXCL | O_NOFOLLOW | O_CLOEXEC;
        int fd = ::open(tmp.c_str(), flags, 0600);
        if (fd < 0 && errno == EEXIST)
        {
            ::unlink(tmp.c_str());   // left by a run that died while writing
            fd = ::open(tmp.c_str(), flags, 0600);
        }
        if (fd < 0) throw ExchangeError(sysError("creating " + tmp));
        std::size_t done = 0;
        while (done < m.size())
        {
            const ssize_t n = ::write(fd, m.data() + done, m.size() - done);
            if (n < 0 && errno == EINTR) continue;
            if (n < 0)
            {
                const std::string reason = sysError("writing " + tmp);
                ::close(fd);
                throw ExchangeError(reason);
            }
            done += static_cast<std::size_t>(n);
        }
        if (::close(fd) != 0) throw ExchangeError(sysError("writing " + tmp));
        if (std::rename(tmp.c_str(), dst.c_str()) != 0)
        {
            throw ExchangeError(sysError("renaming " + tmp));
        }
    }

protected:
    Message next(wire::Kind kind, std::int64_t step) override
    {
        const std::string want = dir_ + "/" + fileName(kind, step, "coupler");
        const std::string stop = dir_ + "/" + fileName(wire::Kind::stop, 0, "coupler");
        const std::string err = dir_ + "/" + fileName(wire::Kind::error, 0, "coupler");
        const std::string what = wire::kindName(kind) + " of step " + std::to_string(step);
        const auto t0 = Clock::now();
        int sleepMs = 1;
        for (;;)
        {
            for (const std::string* path : {&want, &stop, &err})
            {
                Message m;
                if (readFile(*path, m)) return m;
            }
            coupler_.check(what);
            if (secondsSince(t0) > timeout_)
            {
                throw ExchangeError
                (
                    "timed out after " + std::to_string(int(timeout_))
                  + " s waiting for " + want
                );
            }
            std::this_thread::sleep_for(std::chrono::milliseconds(sleepMs));
            sleepMs = std::min(50, sleepMs*2);
        }
    }

    std::string helloText(const std::string& token, const std::string& side) const override
    {
        return helloProof(token, side, address_);
    }

private:
    static std::string fileName(wire::Kind kind, std::int64_t step, const char* side)
    {
        char buf[64];
        switch (kind)
        {
            case wire::Kind::hello:
                std::snprintf(buf, sizeof buf, "hello-%s.bin", side); break;
            case wire::Kind::stop:
                std::snprintf(buf, sizeof buf, "stop-%s.bin", side); break;
            case wire::Kind::error:
                std::snprintf(buf, sizeof buf, "error-%s.bin", side); break;
            case wire::Kind::states:
                std::snprintf(buf, sizeof buf, "states-%08lld.bin", static_cast<long long>(step)); break;
            case wire::Kind::forces:
                std::snprintf(buf, sizeof buf, "forces-%08lld.bin", static_cast<long long>(step)); break;
        }
        return buf;
    }

    //- Read exactly size bytes at the file's current offset
    static void readAll(int fd, std::uint8_t* buf, std::size_t size, const std::string& path)
    {
        std::size_t done = 0;
        while (done < size)
        {
            const ssize_t n = ::read(fd, buf + done, size - done);
            if (n < 0 && errno == EINTR) continue;
            if (n <= 0)
            {
                throw ExchangeError
                (
                    n < 0 ? sysError("reading " + path) : "length: file " + path + " shrank while read"
                );
            }
            done += static_cast<std::size_t>(n);
        }
    }

    //- The message in path, consumed; false if there is no such file. The
    //  header is checked before the payload is allocated, and the file's
    //  size against the header.
    bool readFile(const std::string& path, Message& m)
    {
        const int fd = ::open(path.c_str(), O_RDONLY | O_NOFOLLOW | O_CLOEXEC);
        if (fd < 0)
        {
            if (errno == ENOENT) return false;
            throw ExchangeError
            (
                errno == ELOOP
              ? path + " is a symbolic link, not a message of the coupler"
              : sysError("opening " + path)
            );
        }
        struct Closer { int fd; ~Closer() { ::close(fd); } } closer{fd};
        ::unlink(path.c_str());   // consumed, whatever it holds
        struct stat st;
        if (::fstat(fd, &st) != 0) throw ExchangeError(sysError("reading " + path));
        if (!S_ISREG(st.st_mode))
        {
            throw ExchangeError(path + " is not a regular file");
        }
        const std::size_t size = static_cast<std::size_t>(st.st_size);
        std::uint8_t head[wire::headerSize];
        const std::size_t headBytes = std::min(size, wire::headerSize);
        readAll(fd, head, headBytes, path);
        m.header = wire::decodeHeader(head, headBytes);
        if (size - wire::headerSize != m.header.payloadBytes)
        {
            throw wire::WireError
            (
                "length",
                "file " + path + " holds " + std::to_string(size - wire::headerSize)
              + " payload bytes; its header announces "
              + std::to_string(m.header.payloadBytes)
            );
        }
        m.payload.resize(m.header.payloadBytes);
        readAll(fd, m.payload.data(), m.payload.size(), path);
        wire::checkPayload(m.header, m.payload.data(), m.payload.size());
        return true;
    }

    std::string dir_;
};

} // namespace


std::string helloProof
(
    const std::string& token, const std::string& side, const std::string& address
)
{
    // OpenSSL's HMAC (libcrypto): a well-kept implementation of RFC 2104 and
    // SHA-256, rather than one written here.
    const std::string label = "entrain HELLO " + side + " " + address;
    unsigned char mac[EVP_MAX_MD_SIZE];
    unsigned int macSize = 0;
    if
    (
        !HMAC
        (
            EVP_sha256(), token.data(), static_cast<int>(token.size()),
            reinterpret_cast<const unsigned char*>(label.data()), label.size(),
            mac, &macSize
        )
    )
    {
        throw ExchangeError("HELLO: OpenSSL's HMAC-SHA256 failed");
    }
    static const char digits[] = "0123456789abcdef";
    std::string hex;
    for (unsigned int i = 0; i < macSize; ++i)
    {
        hex += digits[mac[i] >> 4];
        hex += digits[mac[i] & 15];
    }
    return hex;
}


CouplerWatch::CouplerWatch(pid_t pid)
:
    pid_(pid),
    parent_(::getppid())
{}


CouplerWatch CouplerWatch::fromEnvironment()
{
    const char* text = std::getenv("ENTRAIN_COUPLER_PID");
    if (!text || !*text)
    {
        return CouplerWatch();
    }
    char* end = nullptr;
    errno = 0;
    const long long pid = std::strtoll(text, &end, 10);
    if (errno != 0 || *end != '\0' || pid <= 0 || pid != static_cast<pid_t>(pid) || *text == '+')
    {
        throw ExchangeError
        (
            std::string("ENTRAIN_COUPLER_PID: got '") + text
          + "'; accepted: the coupler's process id, a positive integer"
        );
    }
    return CouplerWatch(static_cast<pid_t>(pid));
}


void CouplerWatch::check(const std::string& what) const
{
    if (pid_ <= 0)
    {
        return;
    }
    // ESRCH: gone. EPERM: the number now belongs to another user's process,
    // so the coupler (this user's) is gone too. A coupler that started this
    // process itself and died leaves it to another parent (serial runs; this
    // also sees a coupler that is a zombie, or whose number was reused).
    const bool gone =
        ::kill(pid_, 0) != 0 || (parent_ == pid_ && ::getppid() != parent_);
    if (gone)
    {
        throw ExchangeError
        (
            "the coupler (pid " + std::to_string(pid_) + ") is gone; the library "
            "stops instead of waiting for " + what
        );
    }
}


ExchangeClient::ExchangeClient
(
    const std::string& address, double timeout, const CouplerWatch& coupler
)
:
    address_(address),
    timeout_(timeout),
    coupler_(coupler)
{}


std::unique_ptr<ExchangeClient> ExchangeClient::connect
(
    const std::string& address, const std::string& token, double timeout,
    const CouplerWatch& coupler
)
{
    std::unique_ptr<ExchangeClient> c;
    if (address.rfind("unix:", 0) == 0 || address.rfind("tcp:", 0) == 0)
    {
        c.reset(new SocketClient(address, timeout, coupler));
    }
    else if (address.rfind("file:", 0) == 0)
    {
        c.reset(new FileClient(address, timeout, coupler));
    }
    else
    {
        throw ExchangeError
        (
            "ENTRAIN_EXCHANGE: got '" + address
          + "'; accepted: unix:PATH, tcp:127.0.0.1:PORT, file:DIR"
        );
    }
    c->handshake(token);
    return c;
}


std::unique_ptr<ExchangeClient> ExchangeClient::fromEnvironment(double timeout)
{
    const char* address = std::getenv("ENTRAIN_EXCHANGE");
    const char* token = std::getenv("ENTRAIN_TOKEN");
    if (!address || !*address || !token || !*token)
    {
        throw ExchangeError
        (
            "ENTRAIN_EXCHANGE and ENTRAIN_TOKEN are not set: this case runs "
            "under the entrain coupler (entrain run), which sets them"
        );
    }
    return connect(address, token, timeout, CouplerWatch::fromEnvironment());
}


void ExchangeClient::handshake(const std::string& token)
{
    send(wire::encodeHello(helloText(token, "library")));
    const Message m = receive(wire::Kind::hello, 0);
    const std::string echoed(m.payload.begin(), m.payload.end());
    if (echoed != helloText(token, "coupler"))
    {
        throw ExchangeError("HELLO: the coupler answered with another token");
    }
}


Message ExchangeClient::receive(wire::Kind kind, std::int64_t step)
{
    Message m = next(kind, step);
    if (m.header.kind == wire::Kind::stop)
    {
        throw ExchangeError
        (
            "the coupler sent STOP while the library waited for "
          + wire::kindName(kind) + " of step " + std::to_string(step)
        );
    }
    if (m.header.kind == wire::Kind::error)
    {
        throw ExchangeError
        (
            "the coupler reported an error: " + wire::decodeText(m.header, m.payload.data())
        );
    }
    if (m.header.kind != kind)
    {
        throw ExchangeError
        (
            "kind: got " + wire::kindName(m.header.kind) + "; expected "
          + wire::kindName(kind)
        );
    }
    if (kind != wire::Kind::hello && m.header.step != step)
    {
        throw ExchangeError
        (
            "step: got " + std::to_string(m.header.step) + "; expected "
          + std::to_string(step)
        );
    }
    return m;
}

} // namespace entrain
