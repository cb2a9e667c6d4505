// Command line of lidar-sim-licel (see `lidar-sim-licel --help`).
//
// Errors: parse_options throws UsageError naming the option; main() prints it on stderr and
// exits with status 2.
#pragma once

#include <cstdint>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace lidar::sim_licel {

class UsageError : public std::runtime_error {
  public:
    using std::runtime_error::runtime_error;
};

enum class Channels { photon, analog, both };

struct Options {
    bool help = false;
    bool version = false;  // --version: print it and exit
    std::string host;         // --tcp HOST:PORT
    std::uint16_t port = 0;   // 0: ephemeral
    double s0_um = 0.0;       // stage z of the infinity focus (hidden truth)
    double fiber_z_um = 0.0;  // the fiber's fixed stage position
    double time_scale = 1.0;  // 1 real time, K faster, 0 as fast as possible
    std::uint64_t seed = 1;
    std::vector<unsigned> recorders{0};  // installed transient recorders, ascending
    Channels channels = Channels::both;
    unsigned adc_bits = 12;
    unsigned pc_bits = 4;
    std::uint32_t delay_ms = 0;   // every reply this late
    bool garbage = false;         // STAT? answered with bytes that are not a reply
    bool crash_mid_data = false;  // the first DATA? block stops half-way and the process exits
    std::string appended_text;    // appended to every text reply, as real controllers do
    std::string follow_stage;     // a lidar-focusd API socket: the fiber is where its z axis is
};

// args without the program name. Throws UsageError.
[[nodiscard]] Options parse_options(const std::vector<std::string_view>& args);
[[nodiscard]] std::string help_text();

}  // namespace lidar::sim_licel
