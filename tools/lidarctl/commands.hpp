// lidarctl's command table: each command, the daemon method it calls, how that method
// completes, and which of its options and arguments become which of the method's
// parameters. app.cpp builds every request from it; tests/lidarctl checks it against the
// daemon's method registry, so that a command cannot call a method or send a parameter that
// the daemon does not have. A command without a method (fleet, which asks an MQTT broker)
// does not talk to the daemon: its bindings only name the options it takes.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <lidar/proto/methods.hpp>
#include <span>
#include <string_view>

namespace lidar::ctl {

/// How the text of an option or argument becomes the JSON value of a parameter.
enum class ValueKind : std::uint8_t {
    text,     ///< a string, as given
    number,   ///< a finite number (parse_number)
    count,    ///< a whole number >= 1 (parse_positive_count)
    numbers,  ///< "A,B,C": an array of numbers (parse_number_list)
    texts,    ///< this argument and every one after it: an array of strings (none: not sent)
    off,      ///< a flag: false when given
};

/// One option ("--axis") or positional argument ("POS_UM", as the usage names it) and the
/// parameter it sets. Positional arguments are taken in the order of their bindings.
struct Binding {
    std::string_view source{};
    std::string_view param{};
    ValueKind kind = ValueKind::text;

    [[nodiscard]] bool is_option() const noexcept { return source.starts_with("--"); }
};

struct Context;  // app.cpp: what a command runs with

struct Command {
    std::string_view name;     ///< "stage move"
    std::string_view usage{};  ///< arguments and options after the name
    std::size_t min_args = 0;
    std::size_t max_args = 0;
    std::string_view method{};  ///< the daemon method the command calls; empty: none
    /// How that method ends: a long operation is awaited through its notifications.
    proto::Completion completion = proto::Completion::reply;
    /// Every option the command takes, and its arguments; empty entries at the end. (A
    /// command without a method binds its options to no parameter.)
    std::array<Binding, 6> bindings{};
    std::string_view summary{};
    int (*run)(Context&) = nullptr;
};

/// Every command, in the order --help lists them.
[[nodiscard]] std::span<const Command> commands();

/// The focus target modes that --target and MODE accept.
[[nodiscard]] std::span<const std::string_view> target_modes();

}  // namespace lidar::ctl
