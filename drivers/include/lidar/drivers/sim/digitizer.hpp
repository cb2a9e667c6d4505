#pragma once
// SimDigitizer: a digitizer whose profiles come from the project's signal model
// (lidar::model::simulate_profile), for a receiver whose true alignment is hidden in the
// settings and known to tests.
//
// Convention (model/include/lidar/model/focus.hpp, docs/CALIBRATION.md): with the fiber
// face at stage coordinate z_um, the fiber sits at q = sign * (z_um - s0_um) * 1e-6 m from
// the infinity focus (q > 0 beyond it). The centring axes move the fiber face across the
// axis: fiber decentre = (fiber_dx_m + x_um * 1e-6, fiber_dy_m + y_um * 1e-6). The beam
// pointing tilt is the truth's tilt_x_rad, tilt_y_rad (model::AlignmentValues).
//
// Timing, like hardware, in device time on a SimClock (sim/clock.hpp): the one given to
// the constructor (shared with the simulated stage and trigger) or, without one, a clock
// of its own at settings.time_scale. Without a pulse counter an acquisition of N shots
// lasts N / repetition rate of device time, N / (repetition rate * time_scale) of real
// time (time_scale 0 and no clock: no waiting at all). With a pulse counter the
// acquisition sums exactly the pulses the trigger emits after it starts and ends with
// errc::timeout when they do not arrive within the request's timeout. The request's
// timeout is real time (the caller's patience, not the instrument's), whatever the scale.
//
// Faults on command: timeouts (acquisitions never finish and end with errc::timeout),
// disconnect (everything fails with errc::disconnected until clear_faults(), then open()
// recovers), corrupted data (the next n acquisitions end with errc::protocol, as a real
// driver reports a corrupt frame).
//
// Threads: the driver has one thread of its own; every public function may be called from
// any thread and returns at once; completions arrive through the Post given at
// construction. The FiberPosition and pulse-counter functions are called on the driver's
// Do not destroy the driver inside one of its own completion handlers when Post runs them
// inline (run_inline()): they run on the driver's thread, which the destructor joins.
// thread and must be thread-safe. Errors: the constructor throws std::invalid_argument
// (settings), everything else completes with a Result.
#include <cstdint>
#include <functional>
#include <lidar/drivers/digitizer.hpp>
#include <lidar/drivers/executor.hpp>
#include <lidar/drivers/sim/clock.hpp>
#include <lidar/model/signal.hpp>
#include <memory>
#include <optional>

namespace lidar::drivers::sim {

// The stage's physical fiber position, stage coordinates in micrometres.
struct FiberPosition {
    double z_um = 0.0;  // focus axis
    double x_um = 0.0;  // centring axes (0 where the stage has none)
    double y_um = 0.0;
    // A beam-steering mirror's angles, microradians: the beam turns by twice each.
    double tip_urad = 0.0;
    double tilt_urad = 0.0;
};

// The hidden truth of the simulated receiver.
struct DigitizerTruth {
    double s0_um = 0.0;       // stage z coordinate of the infinity focus
    int sign = +1;            // q = sign * (z - s0) * 1e-6 m; +1 or -1
    double fiber_dx_m = 0.0;  // fiber decentre at x = y = 0
    double fiber_dy_m = 0.0;
    double tilt_x_rad = 0.0;  // beam pointing tilt
    double tilt_y_rad = 0.0;
};

struct SimDigitizerSettings {
    // Receiver, atmosphere, laser, range gates, detector and sky. Its shots and its alignment
    // are ignored: the request gives the shots, the truth and the position give the alignment.
    model::SignalScene scene = model::SignalScene::reference();
    // Channels to record. Both empty: the scene's own detector. Otherwise each one given is
    // recorded (a photon-counting and an analog channel on the same return).
    std::optional<model::PhotonCountingDetector> photon_counting;
    std::optional<model::AnalogDetector> analog;
    DigitizerTruth truth;
    std::uint64_t seed = 1;  // profile k (from 0, since construction) uses seed + k
    // 1: real time; K > 1: K times faster; 0: as fast as the model computes. 0 or within
    // [1e-3, 1e4]. A clock given to the constructor replaces it (settings() reports the
    // clock's).
    double time_scale = 1.0;
    // The stage's physical fiber position at the time of the acquisition. Empty: fixed at
    // fixed_position.
    std::function<FiberPosition()> position;
    FiberPosition fixed_position;
    // Laser pulses emitted so far (monotonic). Empty: shots at the scene's repetition rate.
    std::function<std::uint64_t()> pulse_counter;
    std::string source = "sim";

    // Throws std::invalid_argument("sim.digitizer.<field> = <value>: must be <allowed>").
    void validate() const;
};

class SimDigitizer final : public Digitizer {
  public:
    // clock: the simulated instrument's time; null: a clock of its own at
    // settings.time_scale (none at time_scale 0). Throws std::invalid_argument
    // (settings.validate(), empty post).
    SimDigitizer(SimDigitizerSettings settings, Post post,
                 std::shared_ptr<const SimClock> clock = nullptr);
    // Ends any acquisition with errc::cancelled and joins the driver's thread.
    ~SimDigitizer() override;

    void open(OpenHandler done) override;
    void close() noexcept override;
    void acquire(const AcquisitionRequest& request, ProfileHandler done) override;
    void cancel() noexcept override;
    [[nodiscard]] DigitizerStatus status() const override;
    // Device: open() again when in the error state (a disconnect clears with
    // clear_faults() first).
    void recover(Done done) override;
    // "sim digitizer", or "sim digitizer <source>" for another source name.
    [[nodiscard]] std::string describe() const override;

    // Ends the running acquisition now with a profile of the shots summed so far (at least
    // one), as a recorder's STOP does; no effect when none runs. Any thread.
    void stop_early() noexcept;
    // Shots summed so far by the running acquisition (0 when none runs). Any thread.
    [[nodiscard]] std::uint64_t shots_so_far() const;

    // Fault injection, any thread.
    void inject_timeouts(bool on) noexcept;
    void inject_disconnect() noexcept;
    void inject_corrupt_data(std::uint32_t acquisitions) noexcept;
    void clear_faults() noexcept;

    // The model's expected profile (noise-free) for this position, with the truth applied,
    // for `shots` shots, of the first recorded channel (photon counting if both are).
    // Throws model::ParameterError when the position puts the fiber outside the model's
    // range. Any thread.
    [[nodiscard]] model::ExpectedProfile expected_at(const FiberPosition& position,
                                                     std::uint64_t shots) const;
    // The model's alignment (q, decentre, tilt) for a position. Does not throw.
    [[nodiscard]] model::AlignmentValues alignment_at(const FiberPosition& position) const noexcept;

    // The clock acquisitions are paced on; null at time_scale 0 without a clock. Any thread.
    [[nodiscard]] const std::shared_ptr<const SimClock>& clock() const noexcept;
    [[nodiscard]] const SimDigitizerSettings& settings() const noexcept;

  private:
    struct Impl;
    std::unique_ptr<Impl> impl_;
};

}  // namespace lidar::drivers::sim
