#include "options.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <limits>
#include <optional>

namespace lidar::sim_licel {
namespace {

struct Spec {
    std::string_view name;
    std::string_view value;  // placeholder; empty: a flag
    std::string_view help;
};

constexpr Spec kSpecs[] = {
    {"--tcp", "HOST:PORT",
     "listen on HOST:PORT (required); PORT 0 picks a free port, and the\n"
     "    port chosen is printed: \"listening on HOST:PORT\""},
    {"--s0-um", "X", "hidden truth: stage z of the infinity focus, um (default 0)"},
    {"--fiber-z-um", "Z", "the fiber's stage z position, fixed, um (default 0)"},
    {"--follow-stage", "SOCKET",
     "the fiber is where the z axis of the lidar-focusd listening on this API socket is (asked "
     "with status.get at every acquisition), instead of --fiber-z-um"},
    {"--time-scale", "K",
     "1: shots at the laser's real rate; K > 1: K times faster; 0: as fast\n"
     "    as possible (default 1)"},
    {"--seed", "N", "seed of the first profile; profile k uses N + k (default 1)"},
    {"--recorder", "LIST",
     "the transient recorders installed: numbers 0..15, comma-separated\n"
     "    (default 0); each acquires the same return with its own noise"},
    {"--channels", "WHICH", "photon, analog or both (default both)"},
    {"--adc-bits", "B", "analog ADC bits reported by TRTYPE?, 12 or 16 (default 12)"},
    {"--pc-bits", "B", "photon counter bits reported by TRTYPE?, 4, 6 or 8 (default 4)"},
    {"--delay-ms", "D", "fault: every reply D ms late (default 0)"},
    {"--garbage", "",
     "fault: STAT? during an acquisition is answered with bytes that are\n    not a reply"},
    {"--crash-mid-data", "",
     "fault: the first DATA? block stops half-way and the server exits\n"
     "    (status 3), as a controller that loses power"},
    {"--appended-text", "TEXT",
     "append TEXT (printable ASCII) to every text reply, as real controllers\n"
     "    append undocumented text to some"},
    {"--version", "", "print the version and git commit and exit"},
    {"--help", "", "print this help and exit"},
};

const Spec* find_spec(std::string_view name) {
    for (const auto& s : kSpecs) {
        if (s.name == name) return &s;
    }
    return nullptr;
}

double number(std::string_view option, std::string_view text) {
    double v = 0.0;
    const auto [ptr, ec] = std::from_chars(text.data(), text.data() + text.size(), v);
    if (text.empty() || ec != std::errc{} || ptr != text.data() + text.size() ||
        !std::isfinite(v)) {
        throw UsageError(std::string(option) + ": '" + std::string(text) + "' is not a number");
    }
    return v;
}

std::uint64_t whole(std::string_view option, std::string_view text, std::uint64_t max) {
    std::uint64_t v = 0;
    const auto [ptr, ec] = std::from_chars(text.data(), text.data() + text.size(), v);
    if (text.empty() || ec != std::errc{} || ptr != text.data() + text.size()) {
        throw UsageError(std::string(option) + ": '" + std::string(text) +
                         "' is not a whole number >= 0");
    }
    if (v > max) {
        throw UsageError(std::string(option) + ": " + std::string(text) + " is larger than " +
                         std::to_string(max));
    }
    return v;
}

}  // namespace

// The layout is help2man's (man/CMakeLists.txt makes lidar-sim-licel(1) from it): "Usage:",
// an "Options:" heading, each option's text two spaces after it or on the next line.
std::string help_text() {
    std::string s =
        "Usage: lidar-sim-licel --tcp HOST:PORT [options]\n"
        "\n"
        "A Licel Ethernet controller with transient recorders, on the Licel TCP/IP command\n"
        "protocol as Licel's own client library uses it (*IDN?, CAP?, SELECT, RANGE, THRESHOLD,\n"
        "DISC, SETMAXSHOTS, LIMIT, CLEAR, START, STOP, CONTINUE, the M... commands, STAT?,\n"
        "TRTYPE?, DATA? including squared data, MPUSH on the push port HOST:PORT+1), whose\n"
        "profiles come from the simulated digitizer (the project's signal model, reference\n"
        "scene) with the fiber at a fixed stage position. Stops on SIGINT or SIGTERM. With the "
        "environment\n"
        "variable LIDAR_SIM_LICEL_TRACE set, every command received is logged on stderr.\n"
        "\n"
        "Options:\n";
    for (const auto& spec : kSpecs) {
        std::string head = "  " + std::string(spec.name);
        if (!spec.value.empty()) head += " " + std::string(spec.value);
        if (head.size() + 2 <= 24)
            head.resize(24, ' ');
        else
            head += "\n" + std::string(24, ' ');
        std::string help(spec.help);
        for (std::size_t at = help.find("\n    "); at != std::string::npos;
             at = help.find("\n    ", at + 1)) {
            help.replace(at, 5, "\n" + std::string(24, ' '));
        }
        s += head + help + "\n";
    }
    return s;
}

Options parse_options(const std::vector<std::string_view>& args) {
    Options o;
    bool have_tcp = false;
    std::vector<std::string_view> seen;
    for (std::size_t i = 0; i < args.size(); ++i) {
        std::string_view arg = args[i];
        std::optional<std::string_view> inline_value;
        if (const auto eq = arg.find('=');
            arg.rfind("--", 0) == 0 && eq != std::string_view::npos) {
            inline_value = arg.substr(eq + 1);
            arg = arg.substr(0, eq);
        }
        const Spec* spec = find_spec(arg);
        if (spec == nullptr) {
            if (arg.rfind("-", 0) == 0) throw UsageError(std::string(arg) + ": unknown option");
            throw UsageError(std::string(arg) + ": unexpected argument");
        }
        for (const auto s : seen) {
            if (s == spec->name) throw UsageError(std::string(arg) + ": given more than once");
        }
        seen.push_back(spec->name);
        std::string_view value;
        if (!spec->value.empty()) {
            if (inline_value) {
                value = *inline_value;
            } else {
                if (i + 1 >= args.size() || args[i + 1].rfind("--", 0) == 0) {
                    throw UsageError(std::string(arg) + ": missing value " +
                                     std::string(spec->value));
                }
                value = args[++i];
            }
        } else if (inline_value) {
            throw UsageError(std::string(arg) + ": takes no value");
        }
        const std::string_view n = spec->name;
        if (n == "--help") {
            o.help = true;
        } else if (n == "--version") {
            o.version = true;
        } else if (n == "--tcp") {
            const auto colon = value.rfind(':');
            if (colon == std::string_view::npos || colon == 0 || colon + 1 == value.size()) {
                throw UsageError("--tcp: '" + std::string(value) + "' is not HOST:PORT");
            }
            o.host = std::string(value.substr(0, colon));
            o.port = static_cast<std::uint16_t>(whole("--tcp", value.substr(colon + 1), 65535));
            have_tcp = true;
        } else if (n == "--s0-um") {
            o.s0_um = number(n, value);
        } else if (n == "--fiber-z-um") {
            o.fiber_z_um = number(n, value);
        } else if (n == "--follow-stage") {
            if (value.empty()) throw UsageError("--follow-stage: needs a socket path");
            o.follow_stage = std::string(value);
        } else if (n == "--time-scale") {
            o.time_scale = number(n, value);
            if (o.time_scale < 0.0) throw UsageError("--time-scale: must be >= 0");
        } else if (n == "--seed") {
            o.seed = whole(n, value, std::numeric_limits<std::uint64_t>::max());
        } else if (n == "--recorder") {
            o.recorders.clear();
            std::string_view rest = value;
            for (;;) {
                const auto comma = rest.find(',');
                const unsigned r = static_cast<unsigned>(whole(n, rest.substr(0, comma), 15));
                if (std::find(o.recorders.begin(), o.recorders.end(), r) != o.recorders.end())
                    throw UsageError("--recorder: " + std::to_string(r) + " listed twice");
                o.recorders.push_back(r);
                if (comma == std::string_view::npos) break;
                rest = rest.substr(comma + 1);
            }
            std::sort(o.recorders.begin(), o.recorders.end());
        } else if (n == "--channels") {
            if (value == "photon")
                o.channels = Channels::photon;
            else if (value == "analog")
                o.channels = Channels::analog;
            else if (value == "both")
                o.channels = Channels::both;
            else
                throw UsageError("--channels: '" + std::string(value) +
                                 "' is not photon, analog or both");
        } else if (n == "--adc-bits") {
            o.adc_bits = static_cast<unsigned>(whole(n, value, 64));
            if (o.adc_bits != 12 && o.adc_bits != 16)
                throw UsageError("--adc-bits: must be 12 or 16");
        } else if (n == "--pc-bits") {
            o.pc_bits = static_cast<unsigned>(whole(n, value, 64));
            if (o.pc_bits != 4 && o.pc_bits != 6 && o.pc_bits != 8) {
                throw UsageError("--pc-bits: must be 4, 6 or 8");
            }
        } else if (n == "--delay-ms") {
            o.delay_ms = static_cast<std::uint32_t>(whole(n, value, 3'600'000));
        } else if (n == "--garbage") {
            o.garbage = true;
        } else if (n == "--crash-mid-data") {
            o.crash_mid_data = true;
        } else if (n == "--appended-text") {
            for (const char c : value) {
                if (c < 0x20 || c > 0x7E)
                    throw UsageError("--appended-text: only printable ASCII is allowed");
            }
            o.appended_text = std::string(value);
        }
    }
    if (!o.help && !o.version && !have_tcp) {
        throw UsageError("--tcp: required option is missing");
    }
    return o;
}

}  // namespace lidar::sim_licel
