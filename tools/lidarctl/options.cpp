// CommandLine and number parsing (options.hpp).
#include "options.hpp"

#include <algorithm>
#include <array>
#include <charconv>
#include <cmath>

#include "errors.hpp"

namespace lidar::ctl {
namespace {

constexpr auto kOptions = std::to_array<OptionSpec>({
    {"--socket", "PATH",
     "Unix socket of lidar-focusd (default $LIDAR_FOCUSD_SOCKET, else "
     "/run/lidar-focusd/api.sock)"},
    {"--tcp", "HOST:PORT", "connect over TCP instead (read-only without --token-file)"},
    {"--token-file", "FILE", "operator token for a TCP session (first line of FILE)"},
    {"--json", "", "print the result as JSON instead of text"},
    {"--no-wait", "", "do not wait for a long operation to end; print its id"},
    {"--timeout-s", "S", "seconds to wait for the connection and each reply (default 10)"},
    {"--help", "", "print this help"},
    {"--version", "", "print lidarctl's version and git commit (lidarctl version: the daemon's too)"},
    {"--axis", "AXIS", "stage axis: z (default), x, y, tip or tilt"},
    {"--rate-hz", "HZ", "laser repetition rate for laser start, Hz (default: the configured rate)"},
    {"--shots", "N", "laser shots per profile"},
    {"--no-record", "", "do not save the acquired profile to a file"},
    {"--positions-um", "A,B,C", "stage positions of the focus scan, um"},
    {"--target", "MODE", "focus target: infinity, max-capture, dynamic-range or given-q"},
    {"--target-q-um", "Q", "fiber offset q for the given-q target, um"},
    {"--limit", "N", "most calibrations to list"},
    {"--max-rounds", "N", "most lateral scans of focus align (default: the configured)"},
    {"--limit-um", "U", "lateral offset limit of focus align, um (default: the configured)"},
    {"--z-m", "Z1,Z2,...", "ranges, m"},
    {"--q-um", "Q", "fiber offset q from the infinity focus, um"},
    {"--mqtt", "HOST:PORT", "fleet: the MQTT broker the instruments publish to ([IPv6]:PORT)"},
    {"--watch", "", "fleet: keep running, print the table again when it changes"},
    {"--prefix", "P", "fleet: the base topic the instruments publish under (default homie)"},
    {"--user", "NAME", "fleet: user name at the broker"},
    {"--password-file", "FILE", "fleet: the broker password (first line of FILE; with --user)"},
    {"--tls-ca", "FILE", "fleet: TLS to the broker, its certificate verified against this CA"},
});

constexpr auto kGlobal = std::to_array<std::string_view>(
    {"--socket", "--tcp", "--token-file", "--json", "--no-wait", "--timeout-s", "--help",
     "--version"});

std::string quoted(std::string_view text) {
    return "'" + std::string(text) + "'";
}

}  // namespace

std::span<const OptionSpec> option_table() {
    return kOptions;
}

bool is_global_option(std::string_view name) {
    return std::any_of(kGlobal.begin(), kGlobal.end(),
                       [&](std::string_view g) { return g == name; });
}

CommandLine::CommandLine(std::span<const std::string_view> args) {
    bool options_ended = false;
    for (std::size_t i = 0; i < args.size(); ++i) {
        const std::string_view arg = args[i];
        if (options_ended || !arg.starts_with("--") || arg.size() == 2) {
            if (arg == "--" && !options_ended) {
                options_ended = true;
                continue;
            }
            if (arg == "-h") {
                options_.emplace_back("--help", "");
                continue;
            }
            words_.push_back(arg);
            continue;
        }
        std::string_view name = arg;
        std::optional<std::string_view> inline_value;
        if (const auto eq = arg.find('='); eq != std::string_view::npos) {
            name = arg.substr(0, eq);
            inline_value = arg.substr(eq + 1);
        }
        const auto spec = std::find_if(kOptions.begin(), kOptions.end(),
                                       [&](const OptionSpec& s) { return s.name == name; });
        if (spec == kOptions.end()) throw UsageError(std::string(name) + ": unknown option");
        if (given(name)) throw UsageError(std::string(name) + ": given more than once");
        std::string_view value;
        if (spec->value_name.empty()) {
            if (inline_value) throw UsageError(std::string(name) + ": takes no value");
        } else if (inline_value) {
            value = *inline_value;
        } else if (i + 1 < args.size() && !args[i + 1].starts_with("--")) {
            value = args[++i];
        } else {
            throw UsageError(std::string(name) + ": needs a value (" +
                             std::string(spec->value_name) + ")");
        }
        options_.emplace_back(name, value);
    }
}

bool CommandLine::given(std::string_view name) const {
    return std::any_of(options_.begin(), options_.end(),
                       [&](const auto& o) { return o.first == name; });
}

std::optional<std::string_view> CommandLine::value(std::string_view name) const {
    for (const auto& [n, v] : options_) {
        if (n == name) return v;
    }
    return std::nullopt;
}

std::vector<std::string_view> CommandLine::given_names() const {
    std::vector<std::string_view> names;
    for (const auto& o : options_) names.push_back(o.first);
    return names;
}

double parse_number(std::string_view subject, std::string_view text) {
    std::string_view digits = text;
    if (digits.starts_with('+')) digits.remove_prefix(1);
    double value = 0.0;
    const char* const end = digits.data() + digits.size();
    const auto [ptr, ec] = std::from_chars(digits.data(), end, value);
    if (digits.empty() || ec != std::errc{} || ptr != end || !std::isfinite(value)) {
        throw UsageError(std::string(subject) + ": " + quoted(text) + " is not a number");
    }
    return value;
}

std::int64_t parse_positive_count(std::string_view subject, std::string_view text) {
    std::int64_t value = 0;
    const char* const end = text.data() + text.size();
    const auto [ptr, ec] = std::from_chars(text.data(), end, value);
    if (text.empty() || ec != std::errc{} || ptr != end || value < 1) {
        throw UsageError(std::string(subject) + ": " + quoted(text) +
                         " is not a whole number >= 1");
    }
    return value;
}

std::vector<double> parse_number_list(std::string_view subject, std::string_view text) {
    std::vector<double> values;
    std::size_t begin = 0;
    while (true) {
        const auto comma = text.find(',', begin);
        const std::string_view item = text.substr(begin, comma - begin);
        if (item.empty()) {
            throw UsageError(std::string(subject) + ": empty item in the list " + quoted(text));
        }
        values.push_back(parse_number(subject, item));
        if (comma == std::string_view::npos) return values;
        begin = comma + 1;
    }
}

}  // namespace lidar::ctl
