// lidar-sim-licel as Licel's own client library (Licel GmbH's Licel_TCPIP_Python) talks to
// a controller: the command sequences of its examples sampleAcquis.py and mpush_example.py,
// replayed over a plain socket, with every reply checked the way that library checks it
// (docs/HARDWARE.md, "Licel's client library"): a substring test for most replies, so that
// appended text passes; "BLOCK executed" exactly; STAT? and TRTYPE? split on single spaces
// and read by position; DATA? exactly 2 n bytes and nothing else; push frames back to back,
// each starting with 0xFF 0xFF. The library's own code is not part of this project; these
// facts were read from it and checked by running its examples against lidar-sim-licel.
#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <cstdint>
#include <string>
#include <string_view>
#include <thread>
#include <vector>

#include "licel/protocol.hpp"
#include "licel/server_process.hpp"

namespace lidar::drivers::licel {
namespace {

using namespace std::chrono_literals;
using test::ServerProcess;

// A blocking client with a deadline on every read, as the library's 5 s socket timeout.
class Client {
  public:
    explicit Client(std::uint16_t port) {
        fd_ = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
        sockaddr_in a{};
        a.sin_family = AF_INET;
        a.sin_port = htons(port);
        a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
        connected_ = ::connect(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0;
    }
    ~Client() { ::close(fd_); }
    Client(const Client&) = delete;
    Client& operator=(const Client&) = delete;
    [[nodiscard]] bool connected() const { return connected_; }

    void send(std::string_view command) {
        const std::string line = std::string(command) + "\r\n";
        ASSERT_EQ(::send(fd_, line.data(), line.size(), MSG_NOSIGNAL),
                  static_cast<ssize_t>(line.size()));
    }
    // One reply line as the library's readline() gives it: up to and without the line end
    // (CR LF, LF or CR), "" on timeout or end of stream.
    std::string line() {
        std::string out;
        for (;;) {
            if (buffer_.empty() && !fill()) return out;
            const char c = buffer_.front();
            buffer_.erase(0, 1);
            if (c == '\n') return out;
            if (c == '\r') {
                if (buffer_.empty()) fill(50ms);
                if (!buffer_.empty() && buffer_.front() == '\n') buffer_.erase(0, 1);
                return out;
            }
            out += c;
        }
    }
    std::string transact(std::string_view command) {
        send(command);
        return line();
    }
    // Exactly n bytes (the library's recvall), or fewer on timeout.
    std::vector<std::uint8_t> bytes(std::size_t n) {
        while (buffer_.size() < n && fill()) {
        }
        const std::size_t k = std::min(n, buffer_.size());
        std::vector<std::uint8_t> out(buffer_.begin(), buffer_.begin() + static_cast<long>(k));
        buffer_.erase(0, k);
        return out;
    }
    // Whether anything more arrives within `quiet` (nothing must: the controller sends one
    // reply per command and nothing unsolicited).
    bool more_within(std::chrono::milliseconds quiet) { return !buffer_.empty() || fill(quiet); }

  private:
    bool fill(std::chrono::milliseconds limit = 5000ms) {
        pollfd p{fd_, POLLIN, 0};
        if (::poll(&p, 1, static_cast<int>(limit.count())) <= 0) return false;
        char chunk[65536];
        const ssize_t n = ::recv(fd_, chunk, sizeof chunk, 0);
        if (n <= 0) return false;
        buffer_.append(chunk, static_cast<std::size_t>(n));
        return true;
    }
    int fd_ = -1;
    bool connected_ = false;
    std::string buffer_;
};

bool contains(std::string_view s, std::string_view what) {
    return s.find(what) != std::string_view::npos;
}

// The library splits on single spaces (str.split(" ")), not on runs of them.
std::vector<std::string> split_single(const std::string& s) {
    std::vector<std::string> out(1);
    for (const char c : s) {
        if (c == ' ')
            out.emplace_back();
        else
            out.back() += c;
    }
    return out;
}

// STAT?: "Shots" anywhere, the shot number as the second single-space token.
long shots_of(const std::string& reply) {
    EXPECT_TRUE(contains(reply, "Shots")) << reply;
    const auto t = split_single(reply);
    if (t.size() < 2) {
        ADD_FAILURE() << "STAT? reply has no second token: " << reply;
        return -1;
    }
    return std::stol(t[1]);
}

struct TrType {
    int adc_bits = 0, pc_bits = 0;
    double bin_width = 0.0;
};
// TRTYPE?: "TRTYPE ADC Bits" anywhere; ints at tokens 3, 6, 8, a float at 10, strings at 12
// and 14, a float at 16.
TrType trtype_of(const std::string& reply) {
    EXPECT_TRUE(contains(reply, "TRTYPE ADC Bits")) << reply;
    const auto t = split_single(reply);
    TrType out;
    if (t.size() < 17) {
        ADD_FAILURE() << "TRTYPE? reply has " << t.size() << " tokens: " << reply;
        return out;
    }
    out.adc_bits = std::stoi(t[3]);
    out.pc_bits = std::stoi(t[6]);
    EXPECT_GT(std::stol(t[8]), 0) << reply;
    out.bin_width = std::stod(t[10]);
    EXPECT_FALSE(t[12].empty()) << reply;
    EXPECT_FALSE(t[14].empty()) << reply;
    (void)std::stod(t[16]);
    return out;
}

std::vector<std::uint16_t> words_of(const std::vector<std::uint8_t>& b) {
    std::vector<std::uint16_t> w(b.size() / 2);
    for (std::size_t i = 0; i < w.size(); ++i)
        w[i] = static_cast<std::uint16_t>(b[2 * i] | (b[2 * i + 1] << 8));
    return w;
}

// sampleAcquis.py with its defaults (16000 bins, -100 mV, memory A, device 0).
void replay_sample_acquisition(std::uint16_t port, unsigned adc_bits) {
    Client c(port);
    ASSERT_TRUE(c.connected());
    EXPECT_TRUE(contains(c.transact("*IDN?"), " "));
    EXPECT_TRUE(contains(c.transact("CAP?"), "CAP"));
    // listInstalledTr: every SELECT executes; a recorder is installed when STAT? says Shots.
    EXPECT_TRUE(contains(c.transact("SELECT -1"), "executed"));
    int installed = 0;
    for (int i = 0; i < 16; ++i) {
        EXPECT_TRUE(contains(c.transact("SELECT " + std::to_string(i)), "executed")) << i;
        const std::string st = c.transact("STAT?");
        ASSERT_FALSE(st.empty()) << "STAT? of recorder " << i << " unanswered";
        if (contains(st, "Shots")) ++installed;
    }
    EXPECT_EQ(installed, 1);
    EXPECT_TRUE(contains(c.transact("SELECT 0"), "executed"));
    const TrType type = trtype_of(c.transact("TRTYPE?"));
    EXPECT_EQ(type.adc_bits, static_cast<int>(adc_bits));
    EXPECT_EQ(type.pc_bits, 4);
    EXPECT_GT(type.bin_width, 0.0);
    EXPECT_TRUE(contains(c.transact("RANGE 1"), "set to -100mV"));
    EXPECT_TRUE(contains(c.transact("THRESHOLD 1"), "Damping"));
    EXPECT_TRUE(contains(c.transact("DISC 8"), "set to"));
    EXPECT_TRUE(contains(c.transact("SETMAXSHOTS 4094"), "executed"));
    EXPECT_TRUE(contains(c.transact("START"), "executed"));
    std::this_thread::sleep_for(1s);
    // stopAcquisition sends STOP twice.
    EXPECT_TRUE(contains(c.transact("STOP"), "STOP executed"));
    EXPECT_TRUE(contains(c.transact("STOP"), "executed"));
    // waitForReady(400): STAT? until a reply without "Armed".
    const auto until = std::chrono::steady_clock::now() + 400ms;
    bool ready = false;
    while (!ready && std::chrono::steady_clock::now() < until) {
        const std::string st = c.transact("STAT?");
        (void)shots_of(st);
        ready = !contains(st, "Armed");
    }
    ASSERT_TRUE(ready) << "the recorder did not return from its armed state";
    const long shots = shots_of(c.transact("STAT?"));
    EXPECT_GT(shots, 0);
    EXPECT_LE(shots, 4094);
    const auto block = [&](const char* dataset, std::uint32_t words) {
        c.send("DATA? 0 " + std::to_string(words) + " " + dataset + " A");
        auto b = c.bytes(2 * words);
        EXPECT_EQ(b.size(), 2 * words) << dataset;
        return words_of(b);
    };
    const auto lsw = block("LSW", 16001);
    const auto msw = block("MSW", 16001);
    if (adc_bits == 16 && shots > 4096) (void)block("PHM", 16001);
    const auto pc = block("PC", 16001);
    if (shots > 4096) (void)block("PHM", 16001);
    // Nothing after the binary blocks: no CR LF, nothing unsolicited.
    EXPECT_FALSE(c.more_within(200ms));
    // The data are a profile: the analog sums and the counts are not all zero.
    long analog = 0;
    long counts = 0;
    for (std::size_t i = 1; i < lsw.size(); ++i) analog += lsw[i] + msw[i];
    for (std::size_t i = 1; i < pc.size(); ++i) counts += pc[i] & 0x7FFF;
    EXPECT_GT(analog, 0);
    EXPECT_GT(counts, 0);
    // The squared data the --squared option reads (4000 bins): sum of squares * shots is
    // never below the square of the sum.
    const auto a2l = block("A2L", 4001);
    const auto a2m = block("A2M", 4001);
    const auto a2h = block("A2H", 4001);
    for (std::size_t i = 1; i < 4001; ++i) {
        const double sq = a2l[i] + 65536.0 * a2m[i] + 4294967296.0 * a2h[i];
        const double sum = lsw[i] + 65536.0 * (msw[i] & (adc_bits == 16 ? 0x0FFF : 0x00FF));
        ASSERT_GE(sq * static_cast<double>(shots), sum * sum * (1.0 - 1e-12)) << "bin " << i;
    }
}

TEST(LicelLibrary, SampleAcquisitionRunsAgainstTheSimulator) {
    ServerProcess server({"--time-scale", "20", "--adc-bits", "16"});
    replay_sample_acquisition(server.port(), 16);
}

TEST(LicelLibrary, RepliesWithAppendedTextStillPassTheLibrarysChecks) {
    ServerProcess server({"--time-scale", "20", "--appended-text", "dbg 0x1F t=12"});
    replay_sample_acquisition(server.port(), 12);
    // BLOCK is compared exactly by the library: no appended text there.
    Client c(server.port());
    ASSERT_TRUE(c.connected());
    EXPECT_EQ(c.transact("BLOCK OFF"), "BLOCK executed");
    EXPECT_EQ(c.transact("SELECT 0"), "SELECT 0 executed dbg 0x1F t=12");
}

// mpush_example.py with its Acquis.ini: recorder 0, analog and photon counting on memory A,
// 16000 bins, 150 shots per acquisition.
TEST(LicelLibrary, PushModeSendsBackToBackFramesOnThePortAboveTheCommandPort) {
    ServerProcess server({"--time-scale", "20"});
    Client c(server.port());
    Client push(static_cast<std::uint16_t>(server.port() + protocol::kPushPortOffset));
    ASSERT_TRUE(c.connected());
    ASSERT_TRUE(push.connected());
    EXPECT_TRUE(contains(c.transact("SELECT -1"), "executed"));
    // configureHardware
    for (const char* cmd :
         {"SELECT 0", "SLAVE", "CLEAR", "PRETRIG 0", "SETMAXSHOTS 4096", "FREQDIV 0 0"}) {
        EXPECT_TRUE(contains(c.transact(cmd), cmd[0] == 'F' ? "0" : "executed")) << cmd;
    }
    EXPECT_TRUE(contains(c.transact("DISC 0"), "set to"));
    EXPECT_TRUE(contains(c.transact("THRESHOLD 0"), "Damping"));
    EXPECT_TRUE(contains(c.transact("RANGE 1"), "set to -100mV"));
    EXPECT_EQ(c.transact("BLOCK OFF"), "BLOCK executed");
    EXPECT_TRUE(contains(c.transact("SELECT -1"), "executed"));
    EXPECT_TRUE(contains(c.transact("SELECT 0"), "executed"));
    (void)trtype_of(c.transact("TRTYPE?"));
    EXPECT_TRUE(contains(c.transact("SELECT -1"), "executed"));
    const std::string idn = c.transact("*IDN?");
    EXPECT_FALSE(contains(idn, "ColdFireEthernet"));  // so the timestamps are little-endian
    // The library pads the device to two characters: runs of spaces between the fields.
    EXPECT_TRUE(
        contains(c.transact("MPUSH 150  0 16000 LSW A  0 16000 MSW A  0 16000 PC A"), "executed"));
    const std::size_t frame = 2 + 4 + 3 * (2 + 2 * 16000);
    const int acquisitions = 3;
    std::uint32_t last_time = 0;
    // N acquisitions need N + 1 frames: each is accepted when the next one's 0xFF 0xFF follows.
    const auto all = push.bytes(frame * acquisitions + 2);
    ASSERT_EQ(all.size(), frame * acquisitions + 2);
    for (int k = 0; k <= acquisitions; ++k) {
        const std::size_t at = frame * static_cast<std::size_t>(k);
        ASSERT_EQ(all[at], 0xFF) << "frame " << k;
        ASSERT_EQ(all[at + 1], 0xFF) << "frame " << k;
        if (k == acquisitions) break;
        const std::uint32_t t = all[at + 2] | (all[at + 3] << 8) | (all[at + 4] << 16) |
                                (static_cast<std::uint32_t>(all[at + 5]) << 24);
        EXPECT_GT(t, 0U);
        EXPECT_GE(t, last_time);
        last_time = t;
        for (int d = 0; d < 3; ++d) {
            const std::size_t word = at + 6 + static_cast<std::size_t>(d) * (2 + 2 * 16000);
            // The library writes the shot word minus 2 into its files: 150.
            EXPECT_EQ(all[word] | (all[word + 1] << 8), 152) << "frame " << k << " dataset " << d;
        }
        // The frame parses with the project's parser into the same layout.
        const auto request =
            protocol::parse_mpush_command("MPUSH 150  0 16000 LSW A  0 16000 MSW A  0 16000 PC A");
        ASSERT_TRUE(request.ok());
        const auto parsed =
            protocol::parse_push_frame(std::span(all).subspan(at, frame), request.value().datasets);
        ASSERT_TRUE(parsed.ok()) << parsed.error().describe();
        EXPECT_EQ(protocol::push_shots(parsed.value().shot_words[2]), 150U);
    }
    // MPushStop
    EXPECT_TRUE(contains(c.transact("SLAVE"), "executed"));
    // The command socket carried nothing but the replies.
    EXPECT_FALSE(c.more_within(100ms));
}

TEST(LicelLibrary, SeveralRecordersAreListedAndRunTogether) {
    ServerProcess server({"--time-scale", "20", "--recorder", "0,3"});
    Client c(server.port());
    ASSERT_TRUE(c.connected());
    std::vector<int> found;
    for (int i = 0; i < 16; ++i) {
        EXPECT_TRUE(contains(c.transact("SELECT " + std::to_string(i)), "executed"));
        if (contains(c.transact("STAT?"), "Shots")) found.push_back(i);
    }
    EXPECT_EQ(found, (std::vector<int>{0, 3}));
    // A recorder that is not installed is named in the refusal.
    EXPECT_TRUE(contains(c.transact("SELECT 5"), "executed"));
    EXPECT_TRUE(contains(c.transact("TRTYPE?"), "Device ID 5 is currently not supported"));
    // Both at once: SELECT a list, MCLEAR, SETMAXSHOTS on each, MSTART, MWAIT.
    for (const char* n : {"0", "3"}) {
        EXPECT_TRUE(contains(c.transact(std::string("SELECT ") + n), "executed"));
        EXPECT_TRUE(contains(c.transact("SETMAXSHOTS 500"), "executed"));
    }
    EXPECT_TRUE(contains(c.transact("SELECT 0,3"), "executed"));
    EXPECT_TRUE(contains(c.transact("MCLEAR"), "executed"));
    EXPECT_TRUE(contains(c.transact("MSTART"), "executed"));
    EXPECT_TRUE(contains(c.transact("MWAIT 20000"), "executed"));
    for (const char* n : {"0", "3"}) {
        EXPECT_TRUE(contains(c.transact(std::string("SELECT ") + n), "executed"));
        EXPECT_EQ(shots_of(c.transact("STAT?")), 500) << n;
    }
    // CONTINUE adds shots to the memory; START begins again from zero.
    EXPECT_TRUE(contains(c.transact("SELECT 3"), "executed"));
    EXPECT_TRUE(contains(c.transact("CONTINUE"), "executed"));
    EXPECT_TRUE(contains(c.transact("SELECT 3"), "executed"));
    EXPECT_TRUE(contains(c.transact("MWAIT 20000"), "executed"));
    EXPECT_EQ(shots_of(c.transact("STAT?")), 1000);
    // Refusals name what was wrong.
    EXPECT_TRUE(contains(c.transact("DISC 64"), "failed"));
    EXPECT_TRUE(contains(c.transact("RANGE 7"), "failed"));
    EXPECT_TRUE(contains(c.transact("SELECT 16"), "failed"));
    EXPECT_TRUE(contains(c.transact("MPUSH 100 9 100 PC A"), "Device ID 9"));
    EXPECT_TRUE(contains(c.transact("MPUSH 100 0 100 XX A"), "dataset 'XX' is unknown"));
    EXPECT_TRUE(contains(c.transact("FROB"), "unknown command"));
}

}  // namespace
}  // namespace lidar::drivers::licel
