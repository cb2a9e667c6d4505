// The registry entries of the simulated instrument: the [sim] back-end (time_scale, the
// hidden truth [sim.truth]) and the simulated stage axis, trigger and digitizer, each with
// its table ([stage.axis.sim], [trigger.sim], [digitizer.sim]). config/README.md lists the
// keys.
#include <lidar/config/section.hpp>
#include <lidar/drivers/registry.hpp>
#include <lidar/model/signal.hpp>
#include <limits>

#include "backend.hpp"

namespace lidar::drivers::entries {

namespace {

using config::above;
using config::closed;
using sim::SimBackend;

constexpr std::string_view kBackend = "sim";

SimBackend& backend_of(BuildContext& ctx) {
    return static_cast<SimBackend&>(ctx.backend(kBackend));
}

// --- [sim] -----------------------------------------------------------------------------------

class BackendConfigured final : public BackendConfig {
  public:
    explicit BackendConfigured(sim::SimBackendSettings s) : s_(std::move(s)) {}
    std::unique_ptr<Backend> make() const override { return std::make_unique<SimBackend>(s_); }

  private:
    sim::SimBackendSettings s_;
};

std::shared_ptr<const BackendConfig> read_backend(config::Section& s, const ReadContext& /*ctx*/) {
    sim::SimBackendSettings b;
    // One clock for the stage, the trigger and the digitizer.
    b.time_scale = s.number("time_scale", b.time_scale, closed(1e-3, 1e4));
    config::Section t = s.sub("truth");
    s.finish();
    auto& x = b.truth;
    x.s0_um = t.number("s0_um", x.s0_um, closed(-1e6, 1e6, "um"));
    x.sign = t.sign("sign", x.sign);
    // Decentres in um, as people type lateral offsets.
    x.fiber_dx_m = 1e-6 * t.number("fiber_dx_um", 1e6 * x.fiber_dx_m, closed(-1e6, 1e6, "um"));
    x.fiber_dy_m = 1e-6 * t.number("fiber_dy_um", 1e6 * x.fiber_dy_m, closed(-1e6, 1e6, "um"));
    x.tilt_x_rad = t.number("tilt_x_rad", x.tilt_x_rad, closed(-0.1, 0.1, "rad"));
    x.tilt_y_rad = t.number("tilt_y_rad", x.tilt_y_rad, closed(-0.1, 0.1, "rad"));
    t.finish();
    return std::make_shared<BackendConfigured>(std::move(b));
}

// --- [stage.axis.sim] ------------------------------------------------------------------------

class AxisConfigured final : public AxisDriverConfig {
  public:
    AxisConfigured(Axis axis, sim::SimAxisSettings m, sim::SimAxisControllerSettings l)
        : axis_(axis), mechanism_(m), link_(std::move(l)) {}
    std::unique_ptr<AxisController> make(BuildContext& ctx) const override {
        return backend_of(ctx).make_axis(axis_, mechanism_, link_);
    }

  private:
    Axis axis_;
    sim::SimAxisSettings mechanism_;
    sim::SimAxisControllerSettings link_;
};

void read_mechanism(config::Section& s, sim::SimAxisSettings& m) {
    const sim::SimAxisSettings d;
    m.velocity_um_s = s.number("velocity_um_s", d.velocity_um_s, above(0, 1e6, "um/s"));
    m.home_velocity_um_s =
        s.number("home_velocity_um_s", d.home_velocity_um_s, above(0, 1e6, "um/s"));
    m.accel_um_s2 = s.number("accel_um_s2", d.accel_um_s2, above(0, 1e9, "um/s^2"));
    m.steps_per_um = s.number("steps_per_um", d.steps_per_um, above(0, 1e6, "steps/um"));
    m.backlash_um = s.number("backlash_um", d.backlash_um, closed(0, 1e4, "um"));
    m.travel_min_um = s.number("travel_min_um", d.travel_min_um, closed(-1e6, 1e6, "um"));
    m.travel_max_um = s.number("travel_max_um", d.travel_max_um, closed(-1e6, 1e6, "um"));
    m.home_switch_um = s.number("home_switch_um", d.home_switch_um, closed(-1e6, 1e6, "um"));
    m.home_offset_um = s.number("home_offset_um", d.home_offset_um, closed(-1e6, 1e6, "um"));
    m.start_position_um =
        s.number("start_position_um", d.start_position_um, closed(-1e6, 1e6, "um"));
    m.noise_um = s.number("noise_um", d.noise_um, closed(0, 1e3, "um"));
    m.in_position_um = s.number("in_position_um", d.in_position_um, above(0, 1e3, "um"));
    m.seed =
        s.integer_as<std::uint64_t>("seed", d.seed, 0, std::numeric_limits<std::int64_t>::max());
}

std::shared_ptr<const AxisDriverConfig> read_axis(config::Section& s, const ReadContext& ctx) {
    sim::SimAxisSettings m;
    read_mechanism(s, m);
    const sim::SimAxisControllerSettings d;
    sim::SimAxisControllerSettings l;
    l.name = std::string(to_string(ctx.axis));
    l.response_time = s.millis("response_time_ms", d.response_time, 0, 10'000);
    l.timeout = s.millis("timeout_ms", d.timeout, 0, 60'000);
    l.can_home = s.flag("can_home", d.can_home);
    l.can_set_position = s.flag("can_set_position", d.can_set_position);
    s.finish();
    s.checked([&] { m.validate(); });
    return std::make_shared<AxisConfigured>(ctx.axis, m, std::move(l));
}

// --- [trigger.sim] ---------------------------------------------------------------------------

class TriggerConfigured final : public TriggerDriverConfig {
  public:
    explicit TriggerConfigured(sim::SimTriggerSettings s) : s_(std::move(s)) {}
    double max_rate_hz() const noexcept override { return s_.max_rate_hz; }
    std::unique_ptr<LaserTrigger> make(BuildContext& ctx) const override {
        return backend_of(ctx).make_trigger(s_, ctx.post);
    }

  private:
    sim::SimTriggerSettings s_;
};

std::shared_ptr<const TriggerDriverConfig> read_trigger(config::Section& g,
                                                        const ReadContext& /*ctx*/) {
    sim::SimTriggerSettings x;
    x.pulse_width_s = g.number("pulse_width_s", x.pulse_width_s, closed(1e-9, 1, "s"));
    x.max_rate_hz = g.number("max_rate_hz", x.max_rate_hz, above(0, 1e5, "Hz"));
    g.finish();
    g.checked([&] { x.validate(); });
    return std::make_shared<TriggerConfigured>(std::move(x));
}

// --- [digitizer.sim] -------------------------------------------------------------------------

class DigitizerConfigured final : public DigitizerDriverConfig {
  public:
    explicit DigitizerConfigured(sim::SimDigitizerSettings s) : s_(std::move(s)) {}
    std::unique_ptr<Digitizer> make(BuildContext& ctx) const override {
        return backend_of(ctx).make_digitizer(s_, ctx.post);
    }

  private:
    sim::SimDigitizerSettings s_;
};

std::shared_ptr<const DigitizerDriverConfig> read_digitizer(config::Section& m,
                                                            const ReadContext& ctx) {
    sim::SimDigitizerSettings x;
    x.seed =
        m.integer_as<std::uint64_t>("seed", x.seed, 0, std::numeric_limits<std::int64_t>::max());
    m.finish();
    // Its scene is the configured one (receiver, laser, sampling, detector, sky); its
    // truth and clock come from the back-end when it is built.
    x.scene = *ctx.scene;
    m.checked([&] { x.validate(); });
    return std::make_shared<DigitizerConfigured>(std::move(x));
}

}  // namespace

extern const BackendEntry sim_backend{kBackend, "sim", &read_backend};
extern const StageDriverEntry sim_stage{"sim", "sim", &read_axis, kBackend};
extern const TriggerDriverEntry sim_trigger{"sim", "sim", &read_trigger, kBackend};
extern const DigitizerDriverEntry sim_digitizer{"sim", "sim", &read_digitizer, kBackend};

}  // namespace lidar::drivers::entries
