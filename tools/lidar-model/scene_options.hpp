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

/// Receiver, fiber and beam size: --D --f --Do --Dt --theta --df --na.
inline constexpr std::array kOpticsOptions{
    OptionSpec{"--D", "M", "mirror (equivalent lens) diameter D, m", "0.40"},
    OptionSpec{"--f", "M", "focal length f, m", "1.00"},
    OptionSpec{"--Do", "M", "central obstruction diameter D_o, m (0: none)", "0.05"},
    OptionSpec{"--Dt", "M", "beam diameter D_t where it leaves the receiver, m", "0.05"},
    OptionSpec{"--theta", "RAD", "full beam divergence theta, rad", "0.09e-3"},
    OptionSpec{"--df", "M", "fiber core diameter d_f, m", "1e-3"},
    OptionSpec{"--na", "X", "fiber numerical aperture A_n (dimensionless)", "0.2"},
};

/// Fiber decentre, beam tilt and beam offset: --fiber-dx --fiber-dy --tilt-x --tilt-y
/// --offset-x --offset-y.
inline constexpr std::array kMisalignmentOptions{
    OptionSpec{"--fiber-dx", "M", "fiber decentre in x, m", "0"},
    OptionSpec{"--fiber-dy", "M", "fiber decentre in y, m", "0"},
    OptionSpec{"--tilt-x", "RAD", "beam pointing tilt in x, rad", "0"},
    OptionSpec{"--tilt-y", "RAD", "beam pointing tilt in y, rad", "0"},
    OptionSpec{"--offset-x", "M", "beam lateral offset in x (biaxial), m", "0"},
    OptionSpec{"--offset-y", "M", "beam lateral offset in y (biaxial), m", "0"},
};

/// The beam's intensity profile: --profile --truncation.
inline constexpr std::array kBeamProfileOptions{
    OptionSpec{"--profile", "gaussian|tophat",
               "beam profile; for gaussian D_t + theta z is the 1/e^2 diameter", "gaussian"},
    OptionSpec{"--truncation", "K",
               "gaussian only: profile cut at K times the 1/e^2 radius (dimensionless)", "1"},
};

/// Laser, digitizer, detector, sky and atmosphere of a range-binned return.
inline constexpr std::array kSignalOptions{
    OptionSpec{"--wavelength", "M", "laser wavelength, m (also the atmosphere's)", "532e-9"},
    OptionSpec{"--pulse-energy", "J", "laser pulse energy, J", "2e-6"},
    OptionSpec{"--pulse-duration", "S", "laser pulse duration (rectangular), s", "10e-9"},
    OptionSpec{"--rep-rate", "HZ", "laser repetition rate, Hz", "4000"},
    OptionSpec{"--sample-interval", "S",
               "digitizer sample interval, s (range bin c dt/2; the first bin starts at range 0)",
               "25e-9"},
    OptionSpec{"--bins", "N", "range bins per profile", "4096"},
    OptionSpec{"--detector", "pc|analog",
               "photon counting (Poisson counts with non-paralysable dead time) or analog "
               "(PMT current through an ADC; excess noise factor 1.2 and baseline 2 mV)",
               "pc"},
    OptionSpec{"--efficiency", "X",
               "photoelectrons per photon at the mirror (dimensionless; default 5e-4 with pc, "
               "0.1 with analog)",
               ""},
    OptionSpec{"--dead-time", "S", "pc only: non-paralysable dead time, s", "4e-9"},
    OptionSpec{"--dark-rate", "HZ", "pc only: dark count rate, Hz", "100"},
    OptionSpec{"--analog-gain", "MV",
               "analog only: bin-mean signal per photoelectron in the bin (kappa), mV", "5e-4"},
    OptionSpec{"--analog-noise", "MV", "analog only: electronic noise per sample, rms mV", "0.3"},
    OptionSpec{"--adc-bits", "N", "analog only: ADC resolution, bits", "12"},
    OptionSpec{"--adc-range", "MV", "analog only: ADC full scale, mV (samples clip there)", "500"},
    OptionSpec{"--sky-radiance", "L", "sky spectral radiance, W/(m2 sr nm) (clear day ~0.05)",
               "1e-4"},
    OptionSpec{"--filter-bandwidth", "NM", "interference filter bandwidth, nm", "0.5"},
    OptionSpec{"--station-altitude", "M", "lidar station altitude above sea level, m", "100"},
    OptionSpec{"--aerosol", "LIST",
               "aerosol layers KIND:BASE:TOP:EDGE:EXTINCTION:RATIO separated by ';' (KIND "
               "bl|elevated|cloud; base, top and 16-84 % edge width in m above the station, "
               "extinction in 1/m, lidar ratio in sr; a bl has base 0), or none",
               "bl:0:1500:200:1e-4:50"},
};

/// The stage's direction, shared by simulate and plan (calibrate reads it from the file).
inline constexpr std::array kSignOption{
    OptionSpec{"--sign", "+1|-1",
               "stage direction: at stage position s (um) the fiber sits at q = sign (s - s0) "
               "1e-6 m from the infinity focus s0",
               "+1"},
};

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

/// kMisalignmentOptions with the axial offset q_m, for model::Alignment.
[[nodiscard]] model::AlignmentValues alignment_of(const ParsedOptions& options, double q_m);

/// The signal scene of kSignalOptions around `optics`, with `shots` accumulated shots.
/// Throws UsageError naming the option (detector options given for the other detector
/// kind, malformed --aerosol, values out of range).
[[nodiscard]] model::SignalScene signal_scene_of(const ParsedOptions& options,
                                                 const model::Scene& optics, std::uint64_t shots);

/// "photon_counting" or "analog", as the profiles file names detector kinds.
[[nodiscard]] std::string_view detector_kind_name(model::DetectorKind kind) noexcept;

}  // namespace lidar::cli
