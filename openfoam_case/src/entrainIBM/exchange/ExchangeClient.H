/*---------------------------------------------------------------------------*\
Class
    entrain::ExchangeClient

Description
    The library's end of the coupler connection (rank 0 only): a Unix-domain
    or loopback TCP socket, or a directory of message files written under a
    temporary name and renamed. Address and per-run token come from the
    environment (ENTRAIN_EXCHANGE, ENTRAIN_TOKEN; docs/wire-format.md).
    Every receive has a timeout; a STOP or ERROR from the coupler, a timeout
    or a malformed message throws ExchangeError with a one-line reason.

SourceFiles
    ExchangeClient.C
\*---------------------------------------------------------------------------*/
#ifndef entrain_ExchangeClient_H
#define entrain_ExchangeClient_H

#include "../wire/WireFormat.H"

#include <memory>
#include <stdexcept>
#include <string>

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

class ExchangeClient
{
public:
    virtual ~ExchangeClient() = default;

    //- Connect as ENTRAIN_EXCHANGE / ENTRAIN_TOKEN say, and shake hands
    static std::unique_ptr<ExchangeClient> fromEnvironment(double timeout);

    //- Connect to an explicit address ("unix:PATH", "tcp:127.0.0.1:PORT",
    //  "file:DIR") and shake hands with the token
    static std::unique_ptr<ExchangeClient> connect
    (
        const std::string& address, const std::string& token, double timeout
    );

    //- Send one encoded message
    virtual void send(const wire::Bytes& message) = 0;

    //- Receive the message of this kind and step (STOP/ERROR throw)
    Message receive(wire::Kind kind, std::int64_t step);

    const std::string& address() const { return address_; }

protected:
    ExchangeClient(const std::string& address, double timeout);

    //- The next message (socket) or the named one (file), within the timeout
    virtual Message next(wire::Kind kind, std::int64_t step) = 0;

    void handshake(const std::string& token);

    std::string address_;
    double timeout_;
};

} // namespace entrain

#endif
