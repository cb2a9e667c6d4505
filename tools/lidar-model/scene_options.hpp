// The scene options that several commands share, as option tables (which are also their
// --help) and the model objects they build: the optics of a receiver (efficiency, simulate,
// plan) and the signal chain of a range-binned return (simulate, plan).
//
// The optics defaults are the paper's Fig. 6 receiver; the signal defaults are those of
// lidar::model::SignalScene::reference() (a 532-nm, 2-uJ, 10-ns, 4-kHz laser, 40-MHz photon
// counting over 4096 bins, the reference atmosphere, night sky), whose optics are the same
// receiver with the fiber at the infinity focus.
// Errors: UsageError naming the option for malformed or out-of-range values; a
// ParameterError that no single option explains (|q| < f/2, for example) passes through.
#pragma once

#include <algorithm>
#include <array>
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

#include "cli.hpp"
#include "lidar/model/parameters.hpp"
#include "lidar/model/signal.hpp"

namespace lidar::cli {

/// One table from several, in order (a command's table is its --help).
template <std::size_t... N>
constexpr std::array<OptionSpec, (N + ...)> join_options(
    const std::array<OptionSpec, N>&... parts) {
    std::array<OptionSpec, (N + ...)> joined{};
    std::size_t next = 0;
    ((std::copy(parts.begin(), parts.end(), joined.begin() + next), next += N), ...);
    return joined;
}

/// Receiver, fiber and beam size, named as the configuration's [receiver], [fiber] and
/// [beam] keys (docs/GLOSSARY.md).
inline constexpr std::array kOpticsOptions{
    OptionSpec{"--mirror-diameter-m", "M", "mirror (equivalent lens) diameter D, m", "0.40"},
    OptionSpec{"--focal-length-m", "M", "focal length f, m", "1.00"},
    OptionSpec{"--obstruction-diameter-m", "M", "central obstruction diameter D_o, m (0: none)",
               "0.05"},
    OptionSpec{"--beam-diameter-m", "M", "beam diameter D_t where it leaves the receiver, m",
               "0.05"},
    OptionSpec{"--beam-divergence-rad", "RAD", "full beam divergence theta, rad", "0.09e-3"},
    OptionSpec{"--core-diameter-m", "M", "fiber core diameter d_f, m", "1e-3"},
    OptionSpec{"--numerical-aperture", "X", "fiber numerical aperture A_n (dimensionless)", "0.2"},
};

/// Fiber decentre, beam tilt and beam offset. Lateral offsets are in um, like q and the
/// stage positions.
inline constexpr std::array kMisalignmentOptions{
    OptionSpec{"--fiber-dx-um", "UM", "fiber decentre in x, um", "0"},
    OptionSpec{"--fiber-dy-um", "UM", "fiber decentre in y, um", "0"},
    OptionSpec{"--tilt-x-rad", "RAD", "beam pointing tilt in x, rad", "0"},
    OptionSpec{"--tilt-y-rad", "RAD", "beam pointing tilt in y, rad", "0"},
    OptionSpec{"--offset-x-um", "UM", "beam lateral offset in x (biaxial), um", "0"},
    OptionSpec{"--offset-y-um", "UM", "beam lateral offset in y (biaxial), um", "0"},
};

/// The beam's intensity profile: --profile --truncation (the configuration's [beam] profile
/// and truncation).
inline constexpr std::array kBeamProfileOptions{
    OptionSpec{"--profile", "gaussian|top-hat",
               "beam profile; for gaussian D_t + theta z is the 1/e^2 diameter", "gaussian"},
    OptionSpec{"--truncation", "K",
               "gaussian only: profile cut at K times the 1/e^2 radius (dimensionless)", "1"},
};

/// Laser, digitizer, detector, sky and atmosphere of a range-binned return, named as the
/// configuration's [laser], [sampling], [detector], [sky] and [atmosphere] keys.
inline constexpr std::array kSignalOptions{
    OptionSpec{"--wavelength-nm", "NM", "laser wavelength, nm (also the atmosphere's)", "532"},
    OptionSpec{"--pulse-energy-j", "J", "laser pulse energy, J", "2e-6"},
    OptionSpec{"--pulse-duration-s", "S", "laser pulse duration (rectangular), s", "10e-9"},
    OptionSpec{"--repetition-rate-hz", "HZ", "laser repetition rate, Hz", "4000"},
    OptionSpec{"--sample-interval-s", "S",
               "digitizer sample interval, s (range bin c dt/2; the first bin starts at range 0)",
               "25e-9"},
    OptionSpec{"--bins", "N", "range bins per profile", "4096"},
    OptionSpec{"--detector", "photon-counting|analog",
               "photon counting (Poisson counts with non-paralysable dead time) or analog "
               "(PMT current through an ADC; excess noise factor 1.2 and baseline 2 mV)",
               "photon-counting"},
    OptionSpec{"--efficiency", "X",
               "photoelectrons per photon at the mirror (dimensionless; default 5e-4 with "
               "photon-counting, 0.1 with analog)",
               ""},
    OptionSpec{"--dead-time-s", "S", "photon-counting only: non-paralysable dead time, s", "4e-9"},
    OptionSpec{"--dark-rate-hz", "HZ", "photon-counting only: dark count rate, Hz", "100"},
    OptionSpec{"--mv-per-photoelectron", "MV",
               "analog only: bin-mean signal per photoelectron in the bin (kappa), mV", "5e-4"},
    OptionSpec{"--noise-rms-mv", "MV", "analog only: electronic noise per sample, rms mV", "0.3"},
    OptionSpec{"--adc-bits", "N", "analog only: ADC resolution, bits", "12"},
    OptionSpec{"--input-range-mv", "MV", "analog only: ADC full scale, mV (samples clip there)",
               "500"},
    OptionSpec{"--sky-radiance-w-per-m2-sr-nm", "L",
               "sky spectral radiance, W/(m2 sr nm) (clear day ~0.05)", "1e-4"},
    OptionSpec{"--filter-bandwidth-nm", "NM", "interference filter bandwidth, nm", "0.5"},
    OptionSpec{"--station-altitude-m", "M", "lidar station altitude above sea level, m", "100"},
    OptionSpec{"--aerosol", "LIST",
               "aerosol layers KIND:BASE:TOP:EDGE:EXTINCTION:RATIO separated by ';' (KIND "
               "boundary-layer|elevated|cloud; base, top and 16-84 % edge width in m above the "
               "station, extinction in 1/m, lidar ratio in sr; a boundary layer has base 0), or "
               "none",
               "boundary-layer:0:1500:200:1e-4:50"},
};

/// The stage's direction, shared by simulate and plan (calibrate reads it from the file).
inline constexpr std::array kSignOption{
    OptionSpec{"--sign", "+1|-1",
               "stage direction: at stage position s (um) the fiber sits at q = sign (s - s0) "
               "from the infinity focus s0 (q in um)",
               "+1"},
};

/// Micrometres per metre: q, lateral offsets and stage positions are typed and printed in
/// um, the model computes in m.
inline constexpr double kUmPerM = 1e6;

/// The model's parameters that options give in another unit than the model's SI one:
/// the parameter as ParameterError::parameter() names it, the option, the factor from the
/// model's unit to the option's and the option's unit.
struct ScaledParameter {
    std::string_view parameter;
    std::string_view option;
    double scale;
    std::string_view unit;
};
inline constexpr std::array kScaledParameters{
    ScaledParameter{"q", "--q-um", kUmPerM, "um"},
    ScaledParameter{"fiber_dx", "--fiber-dx-um", kUmPerM, "um"},
    ScaledParameter{"fiber_dy", "--fiber-dy-um", kUmPerM, "um"},
    ScaledParameter{"offset_x", "--offset-x-um", kUmPerM, "um"},
    ScaledParameter{"offset_y", "--offset-y-um", kUmPerM, "um"},
    ScaledParameter{"wavelength", "--wavelength-nm", 1e9, "nm"},
    ScaledParameter{"laser.wavelength", "--wavelength-nm", 1e9, "nm"},
    ScaledParameter{"plan.q_min_m", "--q-min-um", kUmPerM, "um"},
    ScaledParameter{"plan.q_max_m", "--q-max-um", kUmPerM, "um"},
    ScaledParameter{"plan.q_step_m", "--q-step-um", kUmPerM, "um"},
    ScaledParameter{"target.q_m", "--target-q-um", kUmPerM, "um"},
};

/// A model's range "finite and in [LO, HI]" (open ends as given) in another unit: the bounds
/// times `scale`, followed by `unit`. Any other condition is returned as it is.
[[nodiscard]] std::string range_in_unit(const std::string& allowed, double scale,
                                        std::string_view unit);

/// A ParameterError's message in the unit of the option that gives the parameter: "NAME =
/// VALUE UNIT is out of range: must be ALLOWED", NAME the option's quantity (q_um for
/// --q-um), a range "finite and in [LO, HI]" rescaled and given the unit (other conditions,
/// such as "|q| < f/2", as the model states them).
[[nodiscard]] std::string message_in_unit(const model::ParameterError& e,
                                          const ScaledParameter& scaled);

/// The scaling of `parameter`, or nullptr when options give it in the model's unit.
[[nodiscard]] const ScaledParameter* scaled_parameter(std::string_view parameter) noexcept;

/// --sign as +1 or -1.
[[nodiscard]] int sign_of(const ParsedOptions& options);

/// The receiver, fiber and beam of the optics and beam-profile options.
struct Optics {
    model::Receiver receiver;
    model::Fiber fiber;
    model::Beam beam;

    /// Scene(receiver, fiber, beam, Alignment(alignment)). Throws ParameterError.
    [[nodiscard]] model::Scene scene(const model::AlignmentValues& alignment) const;
};

/// Reads kOpticsOptions and kBeamProfileOptions (--truncation only with gaussian).
/// Throws UsageError, and ParameterError for a value out of range (named by the model's
/// symbol, which app.cpp turns into the option).
[[nodiscard]] Optics optics_of(const ParsedOptions& options);

/// kMisalignmentOptions (um and rad) with the axial offset q_m (m), for model::Alignment.
[[nodiscard]] model::AlignmentValues alignment_of(const ParsedOptions& options, double q_m);

/// The signal scene of kSignalOptions around `optics`, with `shots` accumulated shots.
/// Throws UsageError naming the option (detector options given for the other detector
/// kind, malformed --aerosol, values out of range).
[[nodiscard]] model::SignalScene signal_scene_of(const ParsedOptions& options,
                                                 const model::Scene& optics, std::uint64_t shots);

/// "photon-counting" or "analog", as the configuration, --detector and the profiles file
/// name detector kinds.
[[nodiscard]] std::string_view detector_kind_name(model::DetectorKind kind) noexcept;

}  // namespace lidar::cli
