#include "scene_options.hpp"

#include <algorithm>
#include <array>
#include <cstdio>
#include <initializer_list>
#include <limits>
#include <string>
#include <utility>
#include <vector>

#include "lidar/model/atmosphere.hpp"

namespace lidar::cli {
namespace {

// Which option set a model parameter, for the objects that several options feed: the first
// entry whose fragment occurs in ParameterError::parameter() names the option. A parameter
// that the option gives in another unit (the wavelength in nm) is reported in that unit.
using Spelling = std::initializer_list<std::pair<std::string_view, std::string_view>>;

template <class Make>
auto named(Make&& make, Spelling spelling) {
    try {
        return make();
    } catch (const model::ParameterError& e) {
        for (const auto& [fragment, option] : spelling) {
            if (e.parameter().find(fragment) != std::string::npos) {
                if (const ScaledParameter* p = scaled_parameter(e.parameter())) {
                    throw UsageError(std::string(option), message_in_unit(e, *p));
                }
                throw UsageError(std::string(option), e.what());
            }
        }
        throw;
    }
}

// Up to 12 significant digits: a value converted from the model's unit reads as typed
// (2500, not 2500.0000000000005).
std::string in_unit(double value) {
    std::array<char, 64> buf{};
    std::snprintf(buf.data(), buf.size(), "%.12g", value);
    return buf.data();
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

// --aerosol: "KIND:BASE:TOP:EDGE:EXTINCTION:RATIO;..." or "none"; KIND as the
// configuration's [[atmosphere.layer]] kind. Only the form is checked here; the ranges are
// the Atmosphere's.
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
        if (fields[0] == "boundary-layer") {
            layer.kind = model::AerosolLayer::Kind::boundary_layer;
        } else if (fields[0] == "elevated") {
            layer.kind = model::AerosolLayer::Kind::elevated;
        } else if (fields[0] == "cloud") {
            layer.kind = model::AerosolLayer::Kind::cloud;
        } else {
            throw UsageError(std::string(option),
                             "layer kind " + quoted(fields[0]) +
                                 " is not one of boundary-layer, elevated, cloud");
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
    const bool analog = options.choice("--detector", {"photon-counting", "analog"}) == "analog";
    // Options that the chosen detector would silently ignore are mistakes.
    for (const std::string_view o : {"--dead-time-s", "--dark-rate-hz"}) {
        if (analog && options.given(o))
            throw UsageError(std::string(o), "applies only to --detector photon-counting");
    }
    for (const std::string_view o :
         {"--mv-per-photoelectron", "--noise-rms-mv", "--adc-bits", "--input-range-mv"}) {
        if (!analog && options.given(o)) {
            throw UsageError(std::string(o), "applies only to --detector analog");
        }
    }
    if (!analog) {
        model::PhotonCountingDetector pc;
        if (options.given("--efficiency")) pc.efficiency = options.number("--efficiency");
        pc.dead_time_s = options.number("--dead-time-s");
        pc.dark_rate_hz = options.number("--dark-rate-hz");
        return pc;
    }
    model::AnalogDetector a;
    if (options.given("--efficiency")) a.efficiency = options.number("--efficiency");
    a.mV_per_photoelectron = options.number("--mv-per-photoelectron");
    a.noise_rms_mV = options.number("--noise-rms-mv");
    const std::uint64_t bits = options.count("--adc-bits");
    if (bits > std::numeric_limits<unsigned>::max()) {
        throw UsageError("--adc-bits", quoted(options.text("--adc-bits")) + " is too large");
    }
    a.adc_bits = static_cast<unsigned>(bits);
    a.input_range_mV = options.number("--input-range-mv");
    return a;
}

}  // namespace

const ScaledParameter* scaled_parameter(std::string_view parameter) noexcept {
    for (const ScaledParameter& p : kScaledParameters) {
        if (p.parameter == parameter) return &p;
    }
    return nullptr;
}

std::string range_in_unit(const std::string& allowed, double scale, std::string_view unit) {
    // The model's ranges read "finite and in [LO, HI]" (or with open ends).
    constexpr std::string_view kRange = "finite and in ";
    const std::string_view a = allowed;
    const auto comma = a.find(", ");
    if (!a.starts_with(kRange) || a.size() < kRange.size() + 2 || comma == std::string_view::npos) {
        return allowed;  // not a range: the model's words stand
    }
    const char open = a[kRange.size()];
    const char close = a.back();
    const std::string_view lo = a.substr(kRange.size() + 1, comma - kRange.size() - 1);
    const std::string_view hi = a.substr(comma + 2, a.size() - comma - 3);
    try {
        return std::string(kRange) + open + in_unit(scale * parse_number("", lo)) + ", " +
               in_unit(scale * parse_number("", hi)) + close + " " + std::string(unit);
    } catch (const UsageError&) {
        return allowed;
    }
}

std::string message_in_unit(const model::ParameterError& e, const ScaledParameter& scaled) {
    std::string name(scaled.option.substr(2));  // --q-um: q_um
    std::replace(name.begin(), name.end(), '-', '_');
    const std::string unit(scaled.unit);
    return name + " = " + in_unit(scaled.scale * e.value()) + " " + unit +
           " is out of range: must be " + range_in_unit(e.allowed(), scaled.scale, unit);
}

Optics optics_of(const ParsedOptions& options) {
    const bool gaussian = options.choice("--profile", {"gaussian", "top-hat"}) == "gaussian";
    if (!gaussian && options.given("--truncation")) {
        throw UsageError("--truncation", "applies only to --profile gaussian");
    }
    const model::Receiver receiver(options.number("--mirror-diameter-m"),
                                   options.number("--focal-length-m"),
                                   options.number("--obstruction-diameter-m"));
    const model::Fiber fiber(options.number("--core-diameter-m"),
                             options.number("--numerical-aperture"));
    const model::Beam beam(options.number("--beam-diameter-m"),
                           options.number("--beam-divergence-rad"),
                           gaussian ? model::BeamProfile::gaussian : model::BeamProfile::top_hat,
                           options.number("--truncation"));
    return Optics{receiver, fiber, beam};
}

model::AlignmentValues alignment_of(const ParsedOptions& options, double q_m) {
    return model::AlignmentValues{
        .q_m = q_m,
        .fiber_dx_m = options.number("--fiber-dx-um") / kUmPerM,
        .fiber_dy_m = options.number("--fiber-dy-um") / kUmPerM,
        .tilt_x_rad = options.number("--tilt-x-rad"),
        .tilt_y_rad = options.number("--tilt-y-rad"),
        .offset_x_m = options.number("--offset-x-um") / kUmPerM,
        .offset_y_m = options.number("--offset-y-um") / kUmPerM,
    };
}

model::Scene Optics::scene(const model::AlignmentValues& alignment) const {
    return model::Scene(receiver, fiber, beam, model::Alignment(alignment));
}

model::SignalScene signal_scene_of(const ParsedOptions& options, const model::Scene& optics,
                                   std::uint64_t shots) {
    // Division by the exact 1e9 gives the double nearest to the typed value in m.
    const double wavelength = options.number("--wavelength-nm") / 1e9;
    const model::Laser laser = named(
        [&] {
            return model::Laser(wavelength, options.number("--pulse-energy-j"),
                                options.number("--pulse-duration-s"),
                                options.number("--repetition-rate-hz"));
        },
        {{"wavelength", "--wavelength-nm"},
         {"energy", "--pulse-energy-j"},
         {"duration", "--pulse-duration-s"},
         {"rate", "--repetition-rate-hz"}});
    const model::Sampling sampling = named(
        [&] {
            return model::Sampling(options.number("--sample-interval-s"), options.count("--bins"));
        },
        // The record's end (bins times the bin width) is the remaining check.
        {{"interval", "--sample-interval-s"}, {"", "--bins"}});
    const model::Detector detector = detector_of(options);
    const model::SkyBackground sky{
        .radiance_W_per_m2_sr_nm = options.number("--sky-radiance-w-per-m2-sr-nm"),
        .filter_bandwidth_nm = options.number("--filter-bandwidth-nm")};
    const double station = options.number("--station-altitude-m");
    auto layers = aerosol_layers("--aerosol", options.text("--aerosol"));
    const model::Atmosphere atmosphere =
        named([&] { return model::Atmosphere(wavelength, station, std::move(layers)); },
              {{"layers", "--aerosol"},
               {"station", "--station-altitude-m"},
               {"wavelength", "--wavelength-nm"}});
    return named(
        [&] {
            return model::SignalScene(optics, atmosphere, laser, sampling, detector, sky, shots);
        },
        // Detector fields are "detector.<field>"; the most specific fragments first.
        {{"detector.efficiency", "--efficiency"},
         {"detector.dead_time", "--dead-time-s"},
         {"detector.dark", "--dark-rate-hz"},
         {"detector.mV", "--mv-per-photoelectron"},
         {"detector.kappa", "--mv-per-photoelectron"},
         {"detector.noise", "--noise-rms-mv"},
         {"detector.adc_bits", "--adc-bits"},
         {"detector.bits", "--adc-bits"},
         {"detector.input_range", "--input-range-mv"},
         {"detector.range", "--input-range-mv"},
         {"sky.radiance", "--sky-radiance-w-per-m2-sr-nm"},
         {"sky.filter", "--filter-bandwidth-nm"},
         {"laser.wavelength", "--wavelength-nm"},
         {"shots", "--shots"}});
}

int sign_of(const ParsedOptions& options) {
    return options.choice("--sign", {"+1", "1", "-1"}) == "-1" ? -1 : +1;
}

std::string_view detector_kind_name(model::DetectorKind kind) noexcept {
    return kind == model::DetectorKind::analog ? "analog" : "photon-counting";
}

}  // namespace lidar::cli
