#pragma once
// SimClock: the time of a simulated instrument. Device time runs time_scale times faster
// than real time from the clock's epoch (the real instant it was made):
//
//   device(t_real) = epoch + (t_real - epoch) * time_scale
//
// so that simulated drivers sharing one clock (stage mechanism, trigger, digitizer) agree
// on "when" whatever the scale: a 5000 um move at 5000 um/s lasts 1 s of device time,
// i.e. 0.1 s of real time at time_scale 10; a 100 Hz pulse train emits 100 pulses per
// device second. At time_scale 1 device time is steady_clock time (CLOCK_MONOTONIC).
//
// Time points are std::chrono::steady_clock time points on the device time line (they
// coincide with real ones at the epoch); to_real() maps them back, for waits (a driver
// sleeps until the real instant at which the clock reads a device deadline) and for
// anything compared with another process's CLOCK_MONOTONIC.
//
// A clock is immutable once made, so every member is thread-safe; share it between
// drivers as std::shared_ptr<const SimClock>. Device times saturate after 146 years of
// device time since the epoch (5 days of real time at the largest scale).
#include <chrono>
#include <cmath>
#include <cstdio>
#include <memory>
#include <stdexcept>
#include <string>

namespace lidar::drivers::sim {

class SimClock {
  public:
    using time_point = std::chrono::steady_clock::time_point;
    using duration = std::chrono::steady_clock::duration;

    static constexpr double kMinTimeScale = 1e-3;
    static constexpr double kMaxTimeScale = 1e4;

    // Epoch: now. Throws std::invalid_argument naming time_scale unless it is finite and
    // within [kMinTimeScale, kMaxTimeScale].
    explicit SimClock(double time_scale = 1.0)
        : epoch_(std::chrono::steady_clock::now()), scale_(time_scale) {
        if (!std::isfinite(time_scale) || time_scale < kMinTimeScale ||
            time_scale > kMaxTimeScale) {
            char value[32];
            std::snprintf(value, sizeof value, "%g", time_scale);
            throw std::invalid_argument(std::string("sim clock: time_scale = ") + value +
                                        " must be within [0.001, 10000]");
        }
    }

    // A new clock at time_scale 1 (device time = real time), for drivers given none.
    [[nodiscard]] static std::shared_ptr<const SimClock> real_time() {
        return std::make_shared<const SimClock>(1.0);
    }

    [[nodiscard]] double time_scale() const noexcept { return scale_; }
    // The real (and device) instant at which device time started.
    [[nodiscard]] time_point epoch() const noexcept { return epoch_; }

    // Device time now.
    [[nodiscard]] time_point now() const noexcept {
        return from_real(std::chrono::steady_clock::now());
    }
    // Device seconds since the epoch.
    [[nodiscard]] double seconds() const noexcept {
        return std::chrono::duration<double>(std::chrono::steady_clock::now() - epoch_).count() *
               scale_;
    }

    // Device time at a real instant, and the real instant at which the clock reads a device
    // time; durations likewise. Exact inverses of each other up to nanosecond rounding.
    [[nodiscard]] time_point from_real(time_point real) const noexcept {
        return epoch_ + from_real(real - epoch_);
    }
    [[nodiscard]] time_point to_real(time_point device) const noexcept {
        return epoch_ + to_real(device - epoch_);
    }
    [[nodiscard]] duration to_real(duration device) const noexcept {
        return scale_ == 1.0 ? device : scaled(device, 1.0 / scale_);
    }
    [[nodiscard]] duration from_real(duration real) const noexcept {
        return scale_ == 1.0 ? real : scaled(real, scale_);
    }

  private:
    // Scales a duration, saturating at +-2^62 ticks (146 years) instead of overflowing the
    // clock's integer ticks, so that adding it to an epoch cannot overflow either.
    static duration scaled(duration d, double factor) noexcept {
        constexpr duration::rep limit = duration::rep{1} << 62U;
        const double ticks = static_cast<double>(d.count()) * factor;
        if (!(ticks < static_cast<double>(limit))) return duration(limit);
        if (!(ticks > -static_cast<double>(limit))) return duration(-limit);
        return duration(static_cast<duration::rep>(std::llround(ticks)));
    }

    time_point epoch_;
    double scale_;
};

}  // namespace lidar::drivers::sim
