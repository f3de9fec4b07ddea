/*---------------------------------------------------------------------------*\
Class
    entrain::ExchangeClient

Description
    The library's end of the coupler connection (rank 0 only): a Unix-domain
    or loopback TCP socket, or a directory of message files written under a
    temporary name and renamed. Address, per-run token and the coupler's
    process id come from the environment (ENTRAIN_EXCHANGE, ENTRAIN_TOKEN,
    ENTRAIN_COUPLER_PID; docs/wire-format.md).

    Every receive has a timeout; a STOP or ERROR from the coupler, a timeout,
    a malformed message, a closed connection or a coupler that is gone throws
    ExchangeError with a one-line reason. Over files the HELLO carries
    helloProof() (HMAC-SHA256 of the token, OpenSSL's libcrypto), never the
    token; message files are created 0600 and never followed as symbolic
    links. No payload is allocated beyond what the header allows (at most 1
    MiB ahead of the bytes received on a socket; the file's own size, checked
    against the header, over files).

SourceFiles
    ExchangeClient.C
\*---------------------------------------------------------------------------*/
#ifndef entrain_ExchangeClient_H
#define entrain_ExchangeClient_H

#include "../wire/WireFormat.H"

#include <memory>
#include <stdexcept>
#include <string>

#include <sys/types.h>

namespace entrain
{

class ExchangeError : public std::runtime_error
{
public:
    using std::runtime_error::runtime_error;
};

struct Message
{
    wire::Header header;
    wire::Bytes payload;
};

//- The HELLO payload over the file transport: HMAC-SHA256 keyed with the
//  token over "entrain HELLO <side> <address>", 64 lower-case hex digits;
//  side is "library" or "coupler" (the sender)
std::string helloProof
(
    const std::string& token, const std::string& side, const std::string& address
);

//- Whether the coupler is still there: kill(pid, 0) succeeds and, when the
//  coupler started this process itself, this process's parent is unchanged
class CouplerWatch
{
public:
    //- pid 0: no coupler to watch (always alive)
    explicit CouplerWatch(pid_t pid = 0);

    //- ENTRAIN_COUPLER_PID, or no watch when it is unset
    static CouplerWatch fromEnvironment();

    //- Throws ExchangeError naming the coupler and what was waited for
    void check(const std::string& what) const;

    pid_t pid() const { return pid_; }

private:
    pid_t pid_;
    pid_t parent_;
};

class ExchangeClient
{
public:
    virtual ~ExchangeClient() = default;

    //- Connect as ENTRAIN_EXCHANGE / ENTRAIN_TOKEN / ENTRAIN_COUPLER_PID say,
    //  and shake hands
    static std::unique_ptr<ExchangeClient> fromEnvironment(double timeout);

    //- Connect to an explicit address ("unix:PATH", "tcp:127.0.0.1:PORT",
    //  "file:DIR") and shake hands with the token
    static std::unique_ptr<ExchangeClient> connect
    (
        const std::string& address, const std::string& token, double timeout,
        const CouplerWatch& coupler = CouplerWatch()
    );

    //- Send one encoded message
    virtual void send(const wire::Bytes& message) = 0;

    //- Receive the message of this kind and step (STOP/ERROR throw)
    Message receive(wire::Kind kind, std::int64_t step);

    const std::string& address() const { return address_; }

protected:
    ExchangeClient(const std::string& address, double timeout, const CouplerWatch& coupler);

    //- The next message (socket) or the named one (file), within the timeout
    virtual Message next(wire::Kind kind, std::int64_t step) = 0;

    //- What a HELLO from side carries: the token (socket) or its proof (file)
    virtual std::string helloText(const std::string& token, const std::string& side) const = 0;

    void handshake(const std::string& token);

    std::string address_;
    double timeout_;
    CouplerWatch coupler_;
};

} // namespace entrain

#endif
