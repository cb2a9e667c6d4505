#include "scene_options.hpp"

#include <initializer_list>
#include <limits>
#include <string>
#include <utility>
#include <vector>

#include "lidar/model/atmosphere.hpp"

namespace lidar::cli {
namespace {

// Which option set a model parameter, for the objects that several options feed: the first
// entry whose fragment occurs in ParameterError::parameter() names the option.
using Spelling = std::initializer_list<std::pair<std::string_view, std::string_view>>;

template <class Make>
auto named(Make&& make, Spelling spelling) {
    try {
        return make();
    } catch (const model::ParameterError& e) {
        for (const auto& [fragment, option] : spelling) {
            if (e.parameter().find(fragment) != std::string::npos) {
                throw UsageError(std::string(option), e.what());
            }
        }
        throw;
    }
}

std::string quoted(std::string_view text) {
    return "'" + std::string(text) + "'";
}

std::vector<std::string_view> split(std::string_view text, char separator) {
    std::vector<std::string_view> parts;
    std::size_t begin = 0;
    while (true) {
        const auto end = text.find(separator, begin);
        parts.push_back(text.substr(begin, end - begin));
        if (end == std::string_view::npos) return parts;
        begin = end + 1;
    }
}

// --aerosol: "KIND:BASE:TOP:EDGE:EXTINCTION:RATIO;..." or "none". Only the form is checked
// here; the ranges are the Atmosphere's.
std::vector<model::AerosolLayer> aerosol_layers(std::string_view option, std::string_view text) {
    if (text == "none") return {};
    std::vector<model::AerosolLayer> layers;
    for (const std::string_view item : split(text, ';')) {
        const auto fields = split(item, ':');
        if (fields.size() != 6) {
            throw UsageError(
                std::string(option),
                "layer " + quoted(item) + " is not KIND:BASE:TOP:EDGE:EXTINCTION:RATIO (6 fields)");
        }
        model::AerosolLayer layer;
        if (fields[0] == "bl") {
            layer.kind = model::AerosolLayer::Kind::boundary_layer;
        } else if (fields[0] == "elevated") {
            layer.kind = model::AerosolLayer::Kind::elevated;
        } else if (fields[0] == "cloud") {
            layer.kind = model::AerosolLayer::Kind::cloud;
        } else {
            throw UsageError(std::string(option), "layer kind " + quoted(fields[0]) +
                                                      " is not one of bl, elevated, cloud");
        }
        layer.base_m = parse_number(option, fields[1]);
        layer.top_m = parse_number(option, fields[2]);
        layer.edge_m = parse_number(option, fields[3]);
        layer.extinction_per_m = parse_number(option, fields[4]);
        layer.lidar_ratio_sr = parse_number(option, fields[5]);
        layers.push_back(layer);
    }
    return layers;
}

model::Detector detector_of(const ParsedOptions& options) {
    const bool analog = options.choice("--detector", {"pc", "analog"}) == "analog";
    // Options that the chosen detector would silently ignore are mistakes.
    for (const std::string_view o : {"--dead-time", "--dark-rate"}) {
        if (analog && options.given(o))
            throw UsageError(std::string(o), "applies only to --detector pc");
    }
    for (const std::string_view o :
         {"--analog-gain", "--analog-noise", "--adc-bits", "--adc-range"}) {
        if (!analog && options.given(o)) {
            throw UsageError(std::string(o), "applies only to --detector analog");
        }
    }
    if (!analog) {
        model::PhotonCountingDetector pc;
        if (options.given("--efficiency")) pc.efficiency = options.number("--efficiency");
        pc.dead_time_s = options.number("--dead-time");
        pc.dark_rate_hz = options.number("--dark-rate");
        return pc;
    }
    model::AnalogDetector a;
    if (options.given("--efficiency")) a.efficiency = options.number("--efficiency");
    a.mV_per_photoelectron = options.number("--analog-gain");
    a.noise_rms_mV = options.number("--analog-noise");
    const std::uint64_t bits = options.count("--adc-bits");
    if (bits > std::numeric_limits<unsigned>::max()) {
        throw UsageError("--adc-bits", quoted(options.text("--adc-bits")) + " is too large");
    }
    a.adc_bits = static_cast<unsigned>(bits);
    a.input_range_mV = options.number("--adc-range");
    return a;
}

}  // namespace

Optics optics_of(const ParsedOptions& options) {
    const bool gaussian = options.choice("--profile", {"gaussian", "tophat"}) == "gaussian";
    if (!gaussian && options.given("--truncation")) {
        throw UsageError("--truncation", "applies only to --profile gaussian");
    }
    const model::Receiver receiver(options.number("--D"), options.number("--f"),
                                   options.number("--Do"));
    const model::Fiber fiber(options.number("--df"), options.number("--na"));
    const model::Beam beam(options.number("--Dt"), options.number("--theta"),
                           gaussian ? model::BeamProfile::gaussian : model::BeamProfile::top_hat,
                           options.number("--truncation"));
    return Optics{receiver, fiber, beam};
}

model::AlignmentValues alignment_of(const ParsedOptions& options, double q_m) {
    return model::AlignmentValues{
        .q_m = q_m,
        .fiber_dx_m = options.number("--fiber-dx"),
        .fiber_dy_m = options.number("--fiber-dy"),
        .tilt_x_rad = options.number("--tilt-x"),
        .tilt_y_rad = options.number("--tilt-y"),
        .offset_x_m = options.number("--offset-x"),
        .offset_y_m = options.number("--offset-y"),
    };
}

model::Scene Optics::scene(const model::AlignmentValues& alignment) const {
    return model::Scene(receiver, fiber, beam, model::Alignment(alignment));
}

model::SignalScene signal_scene_of(const ParsedOptions& options, const model::Scene& optics,
                                   std::uint64_t shots) {
    const double wavelength = options.number("--wavelength");
    const model::Laser laser = named(
        [&] {
            return model::Laser(wavelength, options.number("--pulse-energy"),
                                options.number("--pulse-duration"), options.number("--rep-rate"));
        },
        {{"wavelength", "--wavelength"},
         {"energy", "--pulse-energy"},
         {"duration", "--pulse-duration"},
         {"rate", "--rep-rate"}});
    const model::Sampling sampling = named(
        [&] {
            return model::Sampling(options.number("--sample-interval"), options.count("--bins"));
        },
        // The record's end (bins times the bin width) is the remaining check.
        {{"interval", "--sample-interval"}, {"", "--bins"}});
    const model::Detector detector = detector_of(options);
    const model::SkyBackground sky{.radiance_W_per_m2_sr_nm = options.number("--sky-radiance"),
                                   .filter_bandwidth_nm = options.number("--filter-bandwidth")};
    const double station = options.number("--station-altitude");
    auto layers = aerosol_layers("--aerosol", options.text("--aerosol"));
    const model::Atmosphere atmosphere =
        named([&] { return model::Atmosphere(wavelength, station, std::move(layers)); },
              {{"layers", "--aerosol"},
               {"station", "--station-altitude"},
               {"wavelength", "--wavelength"}});
    return named(
        [&] {
            return model::SignalScene(optics, atmosphere, laser, sampling, detector, sky, shots);
        },
        // Detector fields are "detector.<field>"; the most specific fragments first.
        {{"detector.efficiency", "--efficiency"},
         {"detector.dead_time", "--dead-time"},
         {"detector.dark", "--dark-rate"},
         {"detector.mV", "--analog-gain"},
         {"detector.kappa", "--analog-gain"},
         {"detector.noise", "--analog-noise"},
         {"detector.adc_bits", "--adc-bits"},
         {"detector.bits", "--adc-bits"},
         {"detector.input_range", "--adc-range"},
         {"detector.range", "--adc-range"},
         {"sky.radiance", "--sky-radiance"},
         {"sky.filter", "--filter-bandwidth"},
         {"laser.wavelength", "--wavelength"},
         {"shots", "--shots"}});
}

int sign_of(const ParsedOptions& options) {
    return options.choice("--sign", {"+1", "1", "-1"}) == "-1" ? -1 : +1;
}

std::string_view detector_kind_name(model::DetectorKind kind) noexcept {
    return kind == model::DetectorKind::analog ? "analog" : "photon_counting";
}

}  // namespace lidar::cli
