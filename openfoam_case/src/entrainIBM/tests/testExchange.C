// The library's end of the exchange (ExchangeClient) against a coupler
// played by the test: the HELLO proof, file modes, the liveness watch, and
// what a malformed or vanished peer does.
#include "testing.H"
#include "exchange/ExchangeClient.H"

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <iterator>
#include <thread>

#include <fcntl.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <unistd.h>

using namespace entrain;

namespace
{

const std::string token = "0123456789abcdef0123456789abcdef";

using Clock = std::chrono::steady_clock;

double since(Clock::time_point t0)
{
    return std::chrono::duration<double>(Clock::now() - t0).count();
}

//- A fresh 0700 directory under $TMPDIR (mkdtemp creates it 0700)
std::string freshDir()
{
    const char* base = std::getenv("TMPDIR");
    std::string pattern = std::string(base && *base ? base : "/tmp") + "/entrainIBM-test-XXXXXX";
    std::vector<char> buf(pattern.begin(), pattern.end());
    buf.push_back('\0');
    const char* made = ::mkdtemp(buf.data());
    return made ? std::string(made) : std::string();
}

void removeTree(const std::string& dir)
{
    const std::string command = "rm -rf '" + dir + "'";
    if (std::system(command.c_str()) != 0) std::cerr << "could not remove " << dir << "\n";
}

void writeFile(const std::string& path, const wire::Bytes& bytes, mode_t mode = 0600)
{
    const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, mode);
    if (fd >= 0)
    {
        if (::write(fd, bytes.data(), bytes.size()) != ssize_t(bytes.size())) std::cerr << "short write\n";
        ::close(fd);
    }
}

wire::Bytes readFile(const std::string& path)
{
    std::ifstream f(path, std::ios::binary);
    return wire::Bytes(std::istreambuf_iterator<char>(f), {});
}

//- The coupler's answer to the library's HELLO over files, put in place first
void placeCouplerHello(const std::string& dir)
{
    writeFile(dir + "/hello-coupler.bin", wire::encodeHello(helloProof(token, "coupler", "file:" + dir)));
}

std::string errorOfConnect(const std::string& address, double timeout, const CouplerWatch& w = CouplerWatch())
{
    try
    {
        ExchangeClient::connect(address, token, timeout, w);
    }
    catch (const std::exception& e)
    {
        return e.what();
    }
    return "";
}

bool contains(const wire::Bytes& haystack, const std::string& needle)
{
    return std::search(haystack.begin(), haystack.end(), needle.begin(), needle.end()) != haystack.end();
}

} // namespace


// The known answer is tests/data/wire/hello-file.bin, written by
// make_examples.py with Python's hmac: the same proof from OpenSSL.
TEST(exchange_hello_proof_matches_the_example_bytes)
{
    const std::string proof = helloProof(token, "library", "file:/run/exchange");
    CHECK(proof.size() == 64);
    std::ifstream f(testing::dataDir + "/hello-file.bin", std::ios::binary);
    const wire::Bytes example(std::istreambuf_iterator<char>(f), {});
    CHECK(wire::encodeHello(proof) == example);
    CHECK(helloProof(token, "coupler", "file:/run/exchange") != proof);
    CHECK(helloProof(token, "library", "file:/run/other") != proof);
}

TEST(exchange_file_client_writes_0600_files_without_the_token)
{
    const std::string dir = freshDir();
    CHECK(!dir.empty());
    placeCouplerHello(dir);
    const mode_t old = ::umask(0);   // modes must not depend on the umask
    std::string error;
    try
    {
        auto client = ExchangeClient::connect("file:" + dir, token, 5.0);
        client->send(wire::encodeStop(3, 0.0));
    }
    catch (const std::exception& e)
    {
        error = e.what();
    }
    ::umask(old);
    CHECK(error.empty());
    for (const char* name : {"/hello-library.bin", "/stop-library.bin"})
    {
        struct stat st;
        CHECK(::lstat((dir + name).c_str(), &st) == 0);
        CHECK((st.st_mode & 0777) == 0600);
        CHECK(!contains(readFile(dir + name), token));
    }
    CHECK(::access((dir + "/hello-coupler.bin").c_str(), F_OK) != 0);   // consumed
    removeTree(dir);
}

TEST(exchange_file_client_refuses_a_directory_others_can_reach_or_a_symlink)
{
    const std::string dir = freshDir();
    ::chmod(dir.c_str(), 0777);
    CHECK(errorOfConnect("file:" + dir, 1.0).find("not owner-only (0700)") != std::string::npos);
    ::chmod(dir.c_str(), 0700);
    const std::string link = dir + "-link";
    CHECK(::symlink(dir.c_str(), link.c_str()) == 0);
    CHECK(errorOfConnect("file:" + link, 1.0).find("no directory") != std::string::npos);
    ::unlink(link.c_str());
    removeTree(dir);
}

TEST(exchange_file_client_does_not_follow_a_symlinked_message)
{
    const std::string dir = freshDir();
    const std::string target = dir + "/target";
    writeFile(target, wire::encodeHello(helloProof(token, "coupler", "file:" + dir)));
    CHECK(::symlink(target.c_str(), (dir + "/hello-coupler.bin").c_str()) == 0);
    CHECK(errorOfConnect("file:" + dir, 2.0).find("symbolic link") != std::string::npos);
    CHECK(::access(target.c_str(), F_OK) == 0);   // the target is left alone
    removeTree(dir);
}

TEST(exchange_file_client_refuses_a_wrong_proof_and_a_short_file)
{
    const std::string dir = freshDir();
    writeFile(dir + "/hello-coupler.bin", wire::encodeHello(token));   // the token, not the proof
    CHECK(errorOfConnect("file:" + dir, 2.0).find("another token") != std::string::npos);
    // a STATES header announcing 1000 records in a file of 48 bytes (a header alone): refused
    // from the file's size, before the 96 kB are allocated
    placeCouplerHello(dir);
    auto client = ExchangeClient::connect("file:" + dir, token, 2.0);
    wire::Bytes states = wire::encodeStates(1, 0.001, 0, std::vector<wire::ParticleState>(1000));
    states.resize(wire::headerSize);
    writeFile(dir + "/states-00000001.bin", states);
    std::string field;
    try { client->receive(wire::Kind::states, 1); }
    catch (const wire::WireError& e) { field = e.field(); }
    CHECK(field == "length");
    removeTree(dir);
}

// The coupler dies while the library polls for a file: the library stops
// within a second or two (CouplerWatch), not after the 30 s timeout.
TEST(exchange_file_client_stops_when_the_coupler_pid_is_gone)
{
    const std::string dir = freshDir();
    const pid_t coupler = ::fork();
    if (coupler == 0)
    {
        ::usleep(700000);   // the "coupler": gone after 0.7 s
        ::_exit(0);
    }
    std::thread reaper([coupler] { int status; ::waitpid(coupler, &status, 0); });
    const auto t0 = Clock::now();
    const std::string error = errorOfConnect("file:" + dir, 30.0, CouplerWatch(coupler));
    const double waited = since(t0);
    reaper.join();
    CHECK(error.find("the coupler (pid " + std::to_string(coupler) + ") is gone") != std::string::npos);
    // 0.7 s of life, then at most one 50 ms poll: well under 3 s
    CHECK(waited > 0.6);
    CHECK(waited < 3.0);
    removeTree(dir);
}

TEST(exchange_coupler_pid_from_the_environment_is_checked)
{
    ::setenv("ENTRAIN_COUPLER_PID", "12x", 1);
    std::string error;
    try { CouplerWatch::fromEnvironment(); }
    catch (const ExchangeError& e) { error = e.what(); }
    CHECK(error.rfind("ENTRAIN_COUPLER_PID: got '12x'; accepted:", 0) == 0);
    ::setenv("ENTRAIN_COUPLER_PID", std::to_string(::getpid()).c_str(), 1);
    CHECK(CouplerWatch::fromEnvironment().pid() == ::getpid());
    ::unsetenv("ENTRAIN_COUPLER_PID");
    CHECK(CouplerWatch::fromEnvironment().pid() == 0);
}

namespace
{

//- A one-connection coupler on a Unix socket: echoes the HELLO, then sends
//  `after` and closes the connection
struct SocketCoupler
{
    std::string path;
    int listener;
    std::thread thread;

    SocketCoupler(const std::string& dir, const wire::Bytes& after)
    :
        path(dir + "/c.sock"),
        listener(::socket(AF_UNIX, SOCK_STREAM, 0))
    {
        sockaddr_un sa{};
        sa.sun_family = AF_UNIX;
        std::strncpy(sa.sun_path, path.c_str(), sizeof(sa.sun_path) - 1);
        if (::bind(listener, reinterpret_cast<sockaddr*>(&sa), sizeof sa) != 0 || ::listen(listener, 1) != 0)
        {
            std::cerr << "SocketCoupler: " << std::strerror(errno) << "\n";
        }
        thread = std::thread([this, after]
        {
            const int fd = ::accept(listener, nullptr, nullptr);
            std::uint8_t hello[wire::headerSize + 32];
            std::size_t got = 0;
            while (got < sizeof hello)
            {
                const ssize_t n = ::recv(fd, hello + got, sizeof hello - got, 0);
                if (n <= 0) break;
                got += std::size_t(n);
            }
            const wire::Bytes reply = wire::encodeHello(token);
            if (::send(fd, reply.data(), reply.size(), MSG_NOSIGNAL) < 0) std::cerr << "send\n";
            if (!after.empty() && ::send(fd, after.data(), after.size(), MSG_NOSIGNAL) < 0) std::cerr << "send\n";
            ::close(fd);
        });
    }

    ~SocketCoupler()
    {
        thread.join();
        ::close(listener);
    }
};

long maxResidentKiB()
{
    rusage usage;
    ::getrusage(RUSAGE_SELF, &usage);
    return usage.ru_maxrss;
}

} // namespace

// A STATES header announcing 1 GiB, then the coupler closes: the library
// reports the closed connection and has allocated no more than a chunk.
TEST(exchange_socket_announcing_1gib_then_closing_allocates_a_chunk_not_1gib)
{
    const std::string dir = freshDir();
    wire::Bytes header = wire::encodeStates(1, 0.001, 0, std::vector<wire::ParticleState>(1));
    header.resize(wire::headerSize);
    const std::uint32_t count = std::uint32_t(wire::maxCount(wire::Kind::states));
    const std::uint64_t bytes = std::uint64_t(count)*wire::stateRecordSize;
    for (int i = 0; i < 4; ++i) header[12 + i] = std::uint8_t(count >> (8*i));
    for (int i = 0; i < 8; ++i) header[32 + i] = std::uint8_t(bytes >> (8*i));
    header.push_back(1);   // one byte of the payload, then nothing
    const long before = maxResidentKiB();
    std::string error;
    {
        SocketCoupler coupler(dir, header);
        try
        {
            auto client = ExchangeClient::connect("unix:" + coupler.path, token, 10.0);
            client->receive(wire::Kind::states, 1);
        }
        catch (const std::exception& e)
        {
            error = e.what();
        }
    }
    CHECK(error.find("the coupler closed the connection while the library waited for STATES of step 1") == 0);
    // 1 GiB would be ~1e6 KiB resident; a chunk is 1 MiB
    CHECK(maxResidentKiB() - before < 32*1024);
    removeTree(dir);
}

TEST(exchange_socket_closed_by_the_coupler_is_reported_as_such)
{
    const std::string dir = freshDir();
    std::string error;
    {
        SocketCoupler coupler(dir, wire::Bytes());
        try
        {
            auto client = ExchangeClient::connect("unix:" + coupler.path, token, 10.0);
            client->receive(wire::Kind::states, 1);
        }
        catch (const std::exception& e)
        {
            error = e.what();
        }
    }
    CHECK(error == "the coupler closed the connection while the library waited for STATES of step 1");
    removeTree(dir);
}
