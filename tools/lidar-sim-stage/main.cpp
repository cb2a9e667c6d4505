// build/bin/lidar-sim-stage: a Modbus slave (RTU or TCP, libmodbus) that exposes one
// controller's register map, backed by the simulated stage mechanism. Users dry-run their
// configuration against it; the tests drive the Modbus driver against it.
//
// Faults are injected at run time through lines on standard input (see --help), so a
// test or a user can stall the motor, cut the power, slow or garble the answers while a
// client is connected. One client is served at a time (TCP); the next is accepted when it
// leaves.
#include <arpa/inet.h>
#include <modbus/modbus.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <iostream>
#include <lidar/core/version.hpp>
#include <lidar/drivers/sim/stage.hpp>
#include <mutex>
#include <random>
#include <span>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "emulation.hpp"
#include "request.hpp"

namespace {

using lidar::drivers::sim::MechanismFault;
using lidar::drivers::sim::SimAxisSettings;
using lidar::drivers::sim::SimClock;
using lidar::drivers::sim::SimStageMechanism;
using lidar::tools::simstage::answer_request;
using lidar::tools::simstage::decode_request;
using lidar::tools::simstage::Emulation;
using lidar::tools::simstage::Request;

// request.hpp spells the exception codes out without libmodbus; they must be its own.
static_assert(lidar::tools::simstage::kIllegalFunction == MODBUS_EXCEPTION_ILLEGAL_FUNCTION);
static_assert(lidar::tools::simstage::kIllegalDataAddress == MODBUS_EXCEPTION_ILLEGAL_DATA_ADDRESS);
static_assert(lidar::tools::simstage::kIllegalDataValue == MODBUS_EXCEPTION_ILLEGAL_DATA_VALUE);

// The layout is help2man's (man/CMakeLists.txt makes lidar-sim-stage(1) from it): "Usage:"
// and "  or:" lines, an "Options:" heading, two spaces between an option and its text.
constexpr const char* kUsage =
    R"(Usage: lidar-sim-stage --preset NAME --tcp HOST:PORT [options]
  or:  lidar-sim-stage --preset NAME --rtu DEVICE --baud N --parity N|E|O [options]

A Modbus slave exposing the register map of one motor controller, backed by the
simulated focus stage. Once ready, it prints a line "listening on ...".

Options:
  --preset NAME          the controller: oriental-az, leadshine-pr or applied-motion
  --tcp HOST:PORT        listen on TCP (port 0 picks a free port; the real one is printed)
  --rtu DEVICE           serve Modbus RTU on a serial device or pseudo-terminal; answers
                         are paced at the wire time of --baud, since a pseudo-terminal has
                         none
  --baud N               RTU bit rate (default 115200)
  --parity N|E|O         RTU parity (default N)
  --stop-bits 1|2        RTU stop bits (default 1)
  --unit-id N            Modbus unit id, 1..247 (default 1)
  --steps-per-um X       motor steps per um (default: the preset's)
  --velocity-um-s V      the mechanism's run speed, um/s (default 5000)
  --accel-um-s2 A        its acceleration, um/s^2 (default 50000)
  --backlash-um B        its lost motion between motor and carriage, um (default 0)
  --noise-um S           the RMS noise of its position read-back, um (default 0)
  --start-position-um P  its position at power-on, um (default 1234)
  --seed N               seed of the read-back noise (default 1)
  --time-scale X         the mechanism moves X times faster than real time, X in
                         [0.001, 10000] (default 1: real time); the link's timing stays
                         real
  --version              print the version and git commit and exit
  --help                 print this help and exit

Commands on standard input (one per line):
  state              print the simulated mechanism's state
  slow MS            delay every answer by MS milliseconds (0: off)
  silent             stop answering (requests time out)
  garbage            answer every request with random bytes
  exception CODE     answer every request with Modbus exception CODE
  drop               close the client's TCP connection
  clear              end slow/silent/garbage/exception
  stall | power-loss | alarm CODE | lost-steps UM     mechanism faults
  quit               exit
)";

struct Options {
    std::string preset;
    bool tcp = false;
    std::string host = "127.0.0.1";
    int port = 0;
    std::string device;
    int baud = 115200;
    char parity = 'N';
    int stop_bits = 1;
    int unit_id = 1;
    double steps_per_um = 0.0;
    double time_scale = 1.0;
    SimAxisSettings mech;
};

[[noreturn]] void usage_error(const std::string& what) {
    std::fprintf(stderr, "lidar-sim-stage: %s\n%s", what.c_str(), kUsage);
    std::exit(2);
}

double number(const std::string& flag, const std::string& text) {
    try {
        std::size_t used = 0;
        const double v = std::stod(text, &used);
        if (used != text.size()) throw std::invalid_argument(text);
        return v;
    } catch (const std::exception&) {
        usage_error(flag + " needs a number, got '" + text + "'");
    }
}

int integer(const std::string& flag, const std::string& text) {
    const double v = number(flag, text);
    if (v != static_cast<double>(static_cast<int>(v)))
        usage_error(flag + " needs an integer, got '" + text + "'");
    return static_cast<int>(v);
}

Options parse(int argc, char** argv) {
    Options o;
    bool rtu = false;
    for (int i = 1; i < argc; ++i) {
        const std::string a = argv[i];
        if (a == "--help" || a == "-h") {
            std::fputs(kUsage, stdout);
            std::exit(0);
        }
        if (a == "--version") {
            std::printf("%s\n", lidar::version_line("lidar-sim-stage").c_str());
            std::exit(0);
        }
        if (i + 1 >= argc) usage_error(a + " needs a value");
        const std::string v = argv[++i];
        if (a == "--preset") {
            o.preset = v;
        } else if (a == "--tcp") {
            const auto colon = v.rfind(':');
            if (colon == std::string::npos) usage_error("--tcp needs HOST:PORT, got '" + v + "'");
            o.tcp = true;
            o.host = v.substr(0, colon);
            o.port = integer("--tcp port", v.substr(colon + 1));
            if (o.port < 0 || o.port > 65535) usage_error("--tcp port must be in 0..65535");
        } else if (a == "--rtu") {
            rtu = true;
            o.device = v;
        } else if (a == "--baud") {
            o.baud = integer(a, v);
        } else if (a == "--parity") {
            if (v != "N" && v != "E" && v != "O")
                usage_error("--parity must be N, E or O, got '" + v + "'");
            o.parity = v[0];
        } else if (a == "--stop-bits") {
            o.stop_bits = integer(a, v);
            if (o.stop_bits != 1 && o.stop_bits != 2) usage_error("--stop-bits must be 1 or 2");
        } else if (a == "--unit-id") {
            o.unit_id = integer(a, v);
            if (o.unit_id < 1 || o.unit_id > 247) usage_error("--unit-id must be in 1..247");
        } else if (a == "--steps-per-um") {
            o.steps_per_um = number(a, v);
        } else if (a == "--velocity-um-s") {
            o.mech.velocity_um_s = number(a, v);
        } else if (a == "--accel-um-s2") {
            o.mech.accel_um_s2 = number(a, v);
        } else if (a == "--backlash-um") {
            o.mech.backlash_um = number(a, v);
        } else if (a == "--noise-um") {
            o.mech.noise_um = number(a, v);
        } else if (a == "--start-position-um") {
            o.mech.start_position_um = number(a, v);
        } else if (a == "--time-scale") {
            o.time_scale = number(a, v);
            if (!(o.time_scale >= SimClock::kMinTimeScale &&
                  o.time_scale <= SimClock::kMaxTimeScale))
                usage_error("--time-scale must be in [0.001, 10000], got '" + v + "'");
        } else if (a == "--seed") {
            o.mech.seed = static_cast<std::uint64_t>(integer(a, v));
        } else {
            usage_error("unknown option " + a);
        }
    }
    if (o.preset.empty()) usage_error("--preset is required");
    if (o.tcp == rtu) usage_error("give exactly one of --tcp and --rtu");
    if (o.steps_per_um == 0.0)
        o.steps_per_um = lidar::tools::simstage::default_steps_per_um(o.preset);
    if (!(o.steps_per_um > 0.0)) usage_error("--steps-per-um must be > 0");
    try {
        o.mech.validate();
    } catch (const std::invalid_argument& e) {
        usage_error(e.what());
    }
    return o;
}

// Link faults, set from the stdin thread and read by the serving loop.
struct Faults {
    std::atomic<int> slow_ms{0};
    std::atomic<bool> silent{false};
    std::atomic<bool> garbage{false};
    std::atomic<int> exception{0};
    std::atomic<bool> drop{false};
    std::atomic<bool> quit{false};
};

void control_loop(Faults& f, SimStageMechanism& mech) {
    std::string line;
    while (std::getline(std::cin, line)) {
        std::istringstream in(line);
        std::string cmd;
        in >> cmd;
        double arg = 0.0;
        in >> arg;
        if (cmd == "state") {
            const auto s = mech.state(false);
            std::printf(
                "state physical_um=%.4f motor_um=%.4f counter_um=%.4f target_um=%.4f busy=%d "
                "alarm=%d "
                "alarm_code=%u homed=%d moves=%llu stopped_ns=%lld\n",
                mech.physical_position_um(), mech.motor_position_um(), s.counter_um, s.target_um,
                s.busy, s.alarm, s.alarm_code, s.homed,
                static_cast<unsigned long long>(mech.moves_started()),
                static_cast<long long>(std::chrono::duration_cast<std::chrono::nanoseconds>(
                                           mech.last_stop_time().time_since_epoch())
                                           .count()));
        } else if (cmd == "slow") {
            f.slow_ms = static_cast<int>(arg);
        } else if (cmd == "silent") {
            f.silent = true;
        } else if (cmd == "garbage") {
            f.garbage = true;
        } else if (cmd == "exception") {
            f.exception = static_cast<int>(arg);
        } else if (cmd == "drop") {
            f.drop = true;
        } else if (cmd == "clear") {
            f.slow_ms = 0;
            f.silent = false;
            f.garbage = false;
            f.exception = 0;
        } else if (cmd == "stall") {
            mech.inject(MechanismFault::stall);
        } else if (cmd == "power-loss") {
            mech.inject(MechanismFault::power_loss);
        } else if (cmd == "alarm") {
            mech.inject(MechanismFault::alarm, arg);
        } else if (cmd == "lost-steps") {
            mech.inject(MechanismFault::lost_steps, arg);
        } else if (cmd == "quit") {
            break;
        } else if (!cmd.empty()) {
            std::printf("error unknown command '%s'\n", cmd.c_str());
        }
        if (!cmd.empty() && cmd != "state") std::printf("ok %s\n", cmd.c_str());
        std::fflush(stdout);
    }
    f.quit = true;
}

struct ModbusDeleter {
    void operator()(modbus_t* ctx) const {
        modbus_close(ctx);
        modbus_free(ctx);
    }
};
using ModbusPtr = std::unique_ptr<modbus_t, ModbusDeleter>;
struct MappingDeleter {
    void operator()(modbus_mapping_t* m) const { modbus_mapping_free(m); }
};

// Serves requests on a connected context until the client leaves or a quit/drop.
void serve(modbus_t* ctx, modbus_mapping_t* map, Emulation& emu, Faults& faults, std::mt19937& rng,
           int pace_baud, double bits_per_char) {
    std::vector<std::uint8_t> query(MODBUS_MAX_ADU_LENGTH);
    const int header = modbus_get_header_length(ctx);
    modbus_set_indication_timeout(ctx, 0, 100000);  // wake every 100 ms to see commands
    while (!faults.quit) {
        if (faults.drop.exchange(false)) return;
        const int rc = modbus_receive(ctx, query.data());
        if (rc == 0) continue;  // addressed to another unit
        if (rc < 0) {
            if (errno == ETIMEDOUT) continue;
            if (errno == EMBBADCRC || errno == EMBBADDATA) {
                modbus_flush(ctx);
                continue;
            }
            return;  // client gone
        }
        if (faults.silent) continue;
        if (const int ms = faults.slow_ms; ms > 0)
            std::this_thread::sleep_for(std::chrono::milliseconds(ms));
        if (faults.garbage) {
            std::vector<std::uint8_t> junk(8 + rng() % 8);
            for (auto& b : junk) b = static_cast<std::uint8_t>(rng());
            if (write(modbus_get_socket(ctx), junk.data(), junk.size()) < 0) return;
            continue;
        }
        if (const int code = faults.exception; code > 0) {
            modbus_reply_exception(ctx, query.data(), static_cast<unsigned>(code));
            continue;
        }
        // Decoding and answering live in request.cpp, where the fuzz tests reach them.
        const std::span<const std::uint8_t> frame(query.data(), static_cast<std::size_t>(rc));
        const Request request = decode_request(frame, header);
        if (pace_baud > 0) {
            // A real serial line: the request and the answer take their time on the wire
            // (11 bits per character with parity or 2 stop bits, 10 without, plus the 3.5
            // character silence that ends each frame). A pseudo-terminal has no baud rate.
            const int answer = request.function == 0x03 ? 5 + 2 * request.count : 8;
            const double chars = rc + answer + 7.0;
            std::this_thread::sleep_for(
                std::chrono::duration<double>(chars * bits_per_char / pace_baud));
        }
        if (auto exc = answer_request(request, frame, header, emu, map->tab_registers)) {
            modbus_reply_exception(ctx, query.data(), static_cast<unsigned>(*exc));
            continue;
        }
        // A failed answer means the client is gone; after a read, the next receive sees it.
        if (modbus_reply(ctx, query.data(), rc, map) < 0 && request.function != 0x03) return;
    }
}

}  // namespace

int main(int argc, char** argv) {
    const Options o = parse(argc, argv);
    auto mech =
        std::make_shared<SimStageMechanism>(o.mech, std::make_shared<SimClock>(o.time_scale));
    auto emu = lidar::tools::simstage::make_emulation(o.preset, mech, o.steps_per_um);
    if (!emu)
        usage_error("unknown preset '" + o.preset +
                    "' (oriental-az, leadshine-pr, applied-motion)");
    std::unique_ptr<modbus_mapping_t, MappingDeleter> map(
        modbus_mapping_new_start_address(0, 0, 0, 0, 0, 0xFFFF, 0, 0));
    if (!map) {
        std::fprintf(stderr, "lidar-sim-stage: cannot allocate the register image\n");
        return 1;
    }
    Faults faults;
    std::thread control([&] { control_loop(faults, *mech); });
    control.detach();
    std::mt19937 rng(static_cast<std::mt19937::result_type>(o.mech.seed));

    if (o.tcp) {
        ModbusPtr ctx(modbus_new_tcp(o.host.c_str(), o.port));
        if (!ctx) usage_error("cannot use --tcp " + o.host);
        const int listener = modbus_tcp_listen(ctx.get(), 1);
        if (listener < 0) {
            std::fprintf(stderr, "lidar-sim-stage: cannot listen on %s:%d: %s\n", o.host.c_str(),
                         o.port, modbus_strerror(errno));
            return 1;
        }
        sockaddr_in bound{};
        socklen_t len = sizeof bound;
        getsockname(listener, reinterpret_cast<sockaddr*>(&bound), &len);
        std::printf("listening on tcp %s:%d preset %s unit %d steps_per_um %g\n", o.host.c_str(),
                    ntohs(bound.sin_port), o.preset.c_str(), o.unit_id, o.steps_per_um);
        std::fflush(stdout);
        while (!faults.quit) {
            timeval tv{0, 200000};
            fd_set fds;
            FD_ZERO(&fds);
            FD_SET(listener, &fds);
            if (select(listener + 1, &fds, nullptr, nullptr, &tv) <= 0) continue;
            int client = listener;
            if (modbus_tcp_accept(ctx.get(), &client) < 0) continue;
            serve(ctx.get(), map.get(), *emu, faults, rng, 0, 0.0);
            close(modbus_get_socket(ctx.get()));
            modbus_set_socket(ctx.get(), -1);
        }
        close(listener);
    } else {
        ModbusPtr ctx(modbus_new_rtu(o.device.c_str(), o.baud, o.parity, 8, o.stop_bits));
        if (!ctx) usage_error("cannot use --rtu " + o.device + ": " + modbus_strerror(errno));
        modbus_set_slave(ctx.get(), o.unit_id);
        if (modbus_connect(ctx.get()) != 0) {
            std::fprintf(stderr, "lidar-sim-stage: cannot open %s: %s\n", o.device.c_str(),
                         modbus_strerror(errno));
            return 1;
        }
        std::printf("listening on rtu %s %d %c %d preset %s unit %d steps_per_um %g\n",
                    o.device.c_str(), o.baud, o.parity, o.stop_bits, o.preset.c_str(), o.unit_id,
                    o.steps_per_um);
        std::fflush(stdout);
        const double bits = (o.parity != 'N' || o.stop_bits == 2) ? 11.0 : 10.0;
        while (!faults.quit) serve(ctx.get(), map.get(), *emu, faults, rng, o.baud, bits);
    }
    return 0;
}
