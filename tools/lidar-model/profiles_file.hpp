// The profiles file that `simulate` writes and `calibrate` reads: one JSON document
//   {"format":"lidar-focus-profiles","version":2,
//    "instrument":{...},   what the estimator knows (lidar::model::FocusInstrument)
//    "profiles":[...],     one accumulated profile per stage position (lidar::model::Profile)
//    "truth":{...}}        what produced them (simulate only); calibrate never reads it
// Keys of "instrument" (named as the configuration's keys and lidar-model's options,
// docs/GLOSSARY.md): mirror_diameter_m, focal_length_m, obstruction_diameter_m,
// core_diameter_m, numerical_aperture, beam_diameter_m, beam_divergence_rad, profile
// ("gaussian"|"top-hat"), truncation, detector, pulse_length_m, sample_interval_s,
// wavelength_nm, repetition_rate_hz, sign (+1 or -1: q = sign (s - s0), q and s in um).
// "detector": {"kind":"photon-counting", efficiency, dead_time_s, dark_rate_hz} or
// {"kind":"analog", efficiency, mv_per_photoelectron, excess_noise_factor, noise_rms_mv,
// offset_mv, adc_bits, input_range_mv}. Each profile: position_um (the stage position),
// shots, bin_width_m, first_bin_range_m, kind, values (photon counting: counts summed over
// the shots; analog: mean mV per shot). The unit is in every key.
// Version 1, which the previous release wrote, is read too: its optics keys were the
// paper's symbols (D_m, f_m, Do_m, df_m, na, Dt_m, theta_rad), its profile "tophat", its
// detector kind "photon_counting", its analog keys mV_per_photoelectron, noise_rms_mV,
// offset_mV, input_range_mV and its profiles' stage_position_um.
// Numbers are written in the shortest form that reads back as the same double, and read
// back exactly (std::from_chars), so a file reproduces the doubles that were simulated.
#pragma once

#include <cstdint>
#include <stdexcept>
#include <string_view>
#include <vector>

#include "json_writer.hpp"
#include "lidar/model/focus.hpp"
#include "lidar/model/signal.hpp"

namespace lidar::cli {

inline constexpr std::string_view kProfilesFormat = "lidar-focus-profiles";
/// The version written; read_profile_set reads 1 and this one.
inline constexpr std::int64_t kProfilesVersion = 2;

/// The value of "instrument" (json must be where a value is due). The wavelength (written in
/// nm) and repetition_rate_hz are for people and other tools; the estimator does not need
/// them.
void write_instrument(JsonWriter& json, const model::FocusInstrument& instrument,
                      double wavelength_m, double repetition_rate_hz);

/// One element of "profiles".
void write_profile(JsonWriter& json, const model::Profile& profile);

/// A problem in a profiles document; what() starts with the place: a JSON path
/// ("profiles[2].values[17]: expected a number, got a string") or, for text that is not
/// JSON, "line 3, column 17 (byte 80): ...".
class ProfilesFileError : public std::runtime_error {
  public:
    using std::runtime_error::runtime_error;
};

/// What calibrate reads from a profiles document: "instrument" and "profiles" only.
struct ProfileSet {
    model::FocusInstrument instrument;
    std::vector<model::Profile> profiles;
};

/// Parses and checks a profiles document (version 1 or 2): the format and version, every field's
/// presence and type, the instrument's values (by the model's own parameter checks), each profile's
/// detector kind and bin count (equal to the first profile's) and, for photon counting,
/// non-negative counts. Unknown keys are ignored. Throws ProfilesFileError.
[[nodiscard]] ProfileSet read_profile_set(std::string_view text);

}  // namespace lidar::cli
