#include "ExchangeClient.H"

#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <thread>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <unistd.h>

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

// ---------------------------------------------------------------- sockets

class SocketClient : public ExchangeClient
{
public:
    SocketClient(const std::string& address, double timeout)
    :
        ExchangeClient(address, timeout),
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
        m.payload.resize(m.header.payloadBytes);
        if (!m.payload.empty())
        {
            readExactly(m.payload.data(), m.payload.size(), t0, what);
        }
        return m;
    }

private:
    void connectWithRetry(sockaddr* sa, socklen_t len)
    {
        const auto t0 = Clock::now();
        while (::connect(fd_, sa, len) != 0)
        {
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
            const int r = ::poll(&pfd, 1, static_cast<int>(std::min(left, 1.0)*1000) + 1);
            if (r < 0 && errno != EINTR) throw ExchangeError(sysError("poll"));
            if (r <= 0) continue;
            const ssize_t n = ::recv(fd_, buf + done, size - done, 0);
            if (n == 0)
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

    int fd_;
};

// ------------------------------------------------------------------ files

class FileClient : public ExchangeClient
{
public:
    FileClient(const std::string& address, double timeout)
    :
        ExchangeClient(address, timeout),
        dir_(address.substr(5))
    {
        struct stat st;
        if (::stat(dir_.c_str(), &st) != 0 || !S_ISDIR(st.st_mode))
        {
            throw ExchangeError("ENTRAIN_EXCHANGE: no directory " + dir_);
        }
    }

    void send(const wire::Bytes& m) override
    {
        const wire::Header h = wire::decodeHeader(m.data(), m.size());
        const std::string name = fileName(h.kind, h.step, "library");
        const std::string tmp = dir_ + "/." + name + ".tmp";
        const std::string dst = dir_ + "/" + name;
        std::FILE* f = std::fopen(tmp.c_str(), "wb");
        if (!f) throw ExchangeError(sysError("writing " + tmp));
        const bool ok = std::fwrite(m.data(), 1, m.size(), f) == m.size();
        if (std::fclose(f) != 0 || !ok)
        {
            throw ExchangeError(sysError("writing " + tmp));
        }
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
        const auto t0 = Clock::now();
        int sleepMs = 1;
        for (;;)
        {
            for (const std::string* path : {&want, &stop, &err})
            {
                Message m;
                if (readFile(*path, m)) return m;
            }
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

    bool readFile(const std::string& path, Message& m)
    {
        std::FILE* f = std::fopen(path.c_str(), "rb");
        if (!f) return false;
        wire::Bytes all;
        std::uint8_t buf[65536];
        std::size_t n;
        while ((n = std::fread(buf, 1, sizeof buf, f)) > 0)
        {
            all.insert(all.end(), buf, buf + n);
        }
        std::fclose(f);
        std::remove(path.c_str());
        m.header = wire::decodeHeader(all.data(), all.size());
        if (all.size() != wire::headerSize + m.header.payloadBytes)
        {
            throw ExchangeError("payload_bytes: file " + path + " has the wrong length");
        }
        m.payload.assign(all.begin() + wire::headerSize, all.end());
        return true;
    }

    std::string dir_;
};

} // namespace


ExchangeClient::ExchangeClient(const std::string& address, double timeout)
:
    address_(address),
    timeout_(timeout)
{}


std::unique_ptr<ExchangeClient> ExchangeClient::connect
(
    const std::string& address, const std::string& token, double timeout
)
{
    std::unique_ptr<ExchangeClient> c;
    if (address.rfind("unix:", 0) == 0 || address.rfind("tcp:", 0) == 0)
    {
        c.reset(new SocketClient(address, timeout));
    }
    else if (address.rfind("file:", 0) == 0)
    {
        c.reset(new FileClient(address, timeout));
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
    return connect(address, token, timeout);
}


void ExchangeClient::handshake(const std::string& token)
{
    send(wire::encodeHello(token));
    const Message m = receive(wire::Kind::hello, 0);
    const std::string echoed(m.payload.begin(), m.payload.end());
    if (echoed != token)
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
