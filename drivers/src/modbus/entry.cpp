// The registry entry of the Modbus stage driver: [[stage.axis]] driver = "modbus", its
// settings in [stage.axis.modbus] (docs/HARDWARE.md, config/README.md).
#include <fmt/format.h>

#include <lidar/config/section.hpp>
#include <lidar/drivers/modbus/stage.hpp>
#include <lidar/drivers/registry.hpp>

namespace lidar::drivers::entries {

namespace {

namespace mb = modbus;
using config::above;

class Configured final : public AxisDriverConfig {
  public:
    explicit Configured(mb::Settings s) : s_(std::move(s)) {}
    std::unique_ptr<AxisController> make(BuildContext& /*ctx*/) const override {
        return mb::make_axis(s_);
    }

  private:
    mb::Settings s_;
};

mb::Link read_link(config::Section& s, const std::string& preset) {
    const auto kind = s.choice<mb::Link::Kind>(
        "kind", mb::Link::Kind::tcp, {{"rtu", mb::Link::Kind::rtu}, {"tcp", mb::Link::Kind::tcp}});
    mb::Link l = mb::default_link(preset, kind);
    l.device = s.text("device", l.device);
    l.baud = s.integer_as<int>("baud", l.baud, 1, 10'000'000, "bit/s");
    l.parity = s.choice<char>("parity", l.parity, {{"N", 'N'}, {"E", 'E'}, {"O", 'O'}});
    l.data_bits = s.integer_as<int>("data_bits", l.data_bits, 5, 8);
    l.stop_bits = s.integer_as<int>("stop_bits", l.stop_bits, 1, 2);
    l.host = s.text("host", l.host);
    l.port = s.integer_as<int>("port", l.port, 1, 65535);
    l.unit_id = s.integer_as<int>("unit_id", l.unit_id, 0, 255);
    l.response_timeout = s.millis("response_timeout_ms", l.response_timeout, 1, 10'000);
    l.retries = s.integer_as<int>("retries", l.retries, 0, 10);
    return l;
}

// Register-map fields that can be overridden simply (addresses as in the manual).
void read_map(config::Section& s, mb::RegisterMap& m) {
    m.steps_per_um = s.number("steps_per_um", m.steps_per_um, above(0, 1e9, "steps/um"));
    m.address_base = s.integer_as<std::uint32_t>("address_base", m.address_base, 0, 1'000'000);
    m.word_order = s.choice<mb::WordOrder>(
        "word_order", m.word_order,
        {{"high-first", mb::WordOrder::high_first}, {"low-first", mb::WordOrder::low_first}});
    m.position_address =
        s.integer_as<std::uint32_t>("position_address", m.position_address, 0, 1'000'000);
    m.position_input_registers = s.flag("position_input_registers", m.position_input_registers);
    m.status_address =
        s.integer_as<std::uint32_t>("status_address", m.status_address, 0, 1'000'000);
    if (s.has("alarm_code_address")) {
        m.alarm_code_address = s.integer_as<std::uint32_t>(
            "alarm_code_address", m.alarm_code_address.value_or(0), 0, 1'000'000);
    }
    m.single_write_function =
        s.integer_as<int>("single_write_function", m.single_write_function, 1, 127);
}

std::shared_ptr<const AxisDriverConfig> read(config::Section& s, const ReadContext& ctx) {
    const std::vector<std::string> names = mb::preset_names();
    // The preset is required: it is the register map.
    if (!s.has("preset")) {
        config::ConfigError e(s.where().file, s.where().line, s.where().column,
                              s.key_path("preset"),
                              "required key is missing; allowed values: " +
                                  config::join(names, "\""));
        throw e;
    }
    const std::string preset = s.text("preset", "");
    auto map = mb::preset(preset);
    if (!map) {
        s.fail_key("preset", fmt::format("value \"{}\" is not allowed; allowed values: {}", preset,
                                         config::join(names, "\"")));
    }
    mb::Settings st;
    st.name = std::string(to_string(ctx.axis));
    st.link = read_link(s, preset);
    st.failures_before_disconnect =
        s.integer_as<int>("failures_before_disconnect", st.failures_before_disconnect, 1, 100);
    st.map = *map;
    read_map(s, st.map);
    s.finish();
    s.checked([&] { st.validate(); });
    return std::make_shared<Configured>(std::move(st));
}

}  // namespace

extern const StageDriverEntry modbus_stage{"modbus", "modbus", &read};

}  // namespace lidar::drivers::entries
