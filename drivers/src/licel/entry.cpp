// The registry entry of the Licel transient-recorder digitizer: [digitizer] driver =
// "licel", its settings in [digitizer.licel]; the range gates and the wavelength come from
// [sampling] and [laser] (docs/HARDWARE.md, config/README.md).
#include <lidar/config/section.hpp>
#include <lidar/drivers/licel/digitizer.hpp>
#include <lidar/drivers/registry.hpp>
#include <lidar/model/signal.hpp>

namespace lidar::drivers::entries {

namespace {

using config::above;

class Configured final : public DigitizerDriverConfig {
  public:
    explicit Configured(licel::LicelSettings s) : s_(std::move(s)) {}
    RecorderInfo recorder() const override {
        RecorderInfo r;
        for (const auto& c : s_.effective_channels()) {
            if (c.photon_counting) continue;
            r.analog_input_range_mv = c.input_range_mv;  // the first analog channel's
            break;
        }
        r.adc_bits = s_.adc_bits;
        return r;
    }
    std::unique_ptr<Digitizer> make(BuildContext& ctx) const override {
        return std::make_unique<licel::LicelDigitizer>(s_, ctx.post);
    }

  private:
    licel::LicelSettings s_;
};

std::shared_ptr<const DigitizerDriverConfig> read(config::Section& l, const ReadContext& ctx) {
    licel::LicelSettings x;
    x.host = l.text("host", x.host);
    x.port = l.integer_as<std::uint16_t>("port", x.port, 1, 65535);
    x.recorder = l.integer_as<unsigned>("recorder", x.recorder, 0, 15);
    x.input_range_mv = l.number("input_range_mv", x.input_range_mv, above(0, 1e4, "mV"));
    x.adc_bits = l.integer_as<unsigned>("adc_bits", x.adc_bits, 0, 24);
    x.analog = l.flag("analog", x.analog);
    x.photon_counting = l.flag("photon_counting", x.photon_counting);
    x.memory = l.choice<char>("memory", x.memory, {{"A", 'A'}, {"B", 'B'}});
    x.discriminator = l.integer_as<int>("discriminator", x.discriminator, -1, 63);
    x.threshold_high = l.flag("threshold_high", x.threshold_high);
    // [[digitizer.licel.channel]]: the instrument's channels, on one or more recorders.
    for (auto& t : l.tables("channel")) {
        licel::LicelChannel c;
        c.name = t.text("name", c.name);
        c.recorder = t.integer_as<unsigned>("recorder", c.recorder, 0, 15);
        c.memory =
            t.choice<char>("memory", c.memory, {{"A", 'A'}, {"B", 'B'}, {"C", 'C'}, {"D", 'D'}});
        c.photon_counting =
            t.choice<bool>("kind", std::nullopt, {{"photon-counting", true}, {"analog", false}});
        c.wavelength_nm = t.number("wavelength_nm", ctx.scene->laser().wavelength_m() * 1e9,
                                   above(100, 20000, "nm"));
        c.polarisation =
            t.choice<char>("polarisation", c.polarisation,
                           {{"o", 'o'}, {"p", 'p'}, {"s", 's'}, {"r", 'r'}, {"l", 'l'}});
        c.pmt_voltage_v = t.integer_as<unsigned>("pmt_voltage_v", c.pmt_voltage_v, 0, 3000, "V");
        c.discriminator = t.integer_as<int>("discriminator", c.discriminator, -1, 63);
        c.threshold_high = t.flag("threshold_high", c.threshold_high);
        c.input_range_mv = t.number("input_range_mv", c.input_range_mv, above(0, 1e4, "mV"));
        t.finish();
        x.channels.push_back(std::move(c));
    }
    x.connect_timeout = l.millis("connect_timeout_ms", x.connect_timeout, 1, 600'000);
    x.read_timeout = l.millis("read_timeout_ms", x.read_timeout, 1, 600'000);
    x.poll_period = l.millis("poll_ms", x.poll_period, 1, 60'000);
    l.finish();
    const auto& g = ctx.scene->sampling();
    x.bins = static_cast<std::uint32_t>(g.bins());
    x.bin_width_m = g.bin_width_m();
    x.first_bin_range_m = g.first_bin_range_m();
    x.wavelength_nm = ctx.scene->laser().wavelength_m() * 1e9;
    l.checked([&] { x.validate(); });
    return std::make_shared<Configured>(std::move(x));
}

}  // namespace

extern const DigitizerDriverEntry licel_digitizer{"licel", "licel", &read};

}  // namespace lidar::drivers::entries
