// lidar-model simulate: range-binned profiles of one scene at several stage positions, as
// a profiles file for calibrate (profiles_file.hpp).
#include <array>
#include <charconv>
#include <cstdint>
#include <string>
#include <system_error>
#include <vector>

#include "commands.hpp"
#include "file_io.hpp"
#include "json_writer.hpp"
#include "lidar/model/focus.hpp"
#include "lidar/model/signal.hpp"
#include "profiles_file.hpp"
#include "records.hpp"
#include "scene_options.hpp"

namespace lidar::cli {
namespace {

// The most stage positions one file may hold (each costs tens of milliseconds).
constexpr std::size_t kMaxPositions = 1000;
// SignalScene's range of accumulated shots.
constexpr std::uint64_t kMaxShots = 1'000'000'000;

constexpr std::array kSimulateOptions{
    OptionSpec{"--true-s0-um", "X", "stage coordinate of the infinity focus s0 to simulate, um", "",
               true},
    OptionSpec{"--positions-um", "LIST",
               "stage positions S1,S2,... of the profiles, um (two or more for calibrate)", "",
               true},
    OptionSpec{"--shots", "N", "shots accumulated per profile, 1 to 1e9", "", true},
    OptionSpec{"--seed", "N",
               "random seed: the profile at the k-th position (k = 0, 1, ...) is drawn with seed "
               "N + k",
               "", true},
    kSignOption[0],
    OptionSpec{"--out", "FILE",
               "profiles file to write (as FILE.tmp-PID, then renamed over FILE: never half "
               "written); - for standard output",
               "", true},
    OptionSpec{"--help", "", "print this help and exit", ""},
};

constexpr auto kOptions = join_options(kOpticsOptions, kMisalignmentOptions, kBeamProfileOptions,
                                       kSignalOptions, kSimulateOptions);

constexpr std::string_view kDescription =
    "Simulated lidar returns for a focus calibration: at each stage position s_k the fiber\n"
    "sits at q_k = sign (s_k - s0) (in um), the expected range-binned profile follows from\n"
    "the lidar equation with the exact capture efficiency (and the misalignment options),\n"
    "and one accumulated profile is drawn around it (Poisson counts, or Gaussian analog\n"
    "samples through the ADC) with seed N + k: the same options give the same file.\n"
    "Writes one JSON document {\"format\":\"lidar-focus-profiles\",\"version\":2,\n"
    "\"instrument\":{...},\"profiles\":[...],\"truth\":{...}}: the instrument as the\n"
    "estimator knows it, one profile per position (4096 bins by default), and the truth\n"
    "(s0, misalignment, seeds, atmosphere, laser, sky), which calibrate never reads.\n"
    "The defaults are SignalScene::reference(): the Fig. 6 receiver, a 532-nm 2-uJ 4-kHz\n"
    "laser, 40-MHz photon counting to 15.36 km, a 1.5-km boundary layer, night sky.\n"
    "Numbers are written in full (shortest form that reads back to the same double).";

// A stage coordinate for a message: the shortest fixed-point form ("600000", not "6e+05"),
// which reads back as the same double.
std::string micrometres(double um) {
    std::array<char, 400> buf{};
    const auto [ptr, ec] =
        std::to_chars(buf.data(), buf.data() + buf.size(), um, std::chars_format::fixed);
    return ec == std::errc{} ? std::string(buf.data(), ptr) : round_trip(um);
}

std::string_view aerosol_kind_name(model::AerosolLayer::Kind kind) {
    switch (kind) {
        case model::AerosolLayer::Kind::boundary_layer:
            return "boundary-layer";
        case model::AerosolLayer::Kind::elevated:
            return "elevated";
        case model::AerosolLayer::Kind::cloud:
            return "cloud";
    }
    return "unknown";
}

// What produced the profiles, for tests and people: calibrate must not need any of it.
void write_truth(JsonWriter& json, double s0_um, const model::AlignmentValues& misalignment,
                 std::uint64_t seed, const model::SignalScene& scene,
                 const std::vector<model::SignalScene>& at) {
    json.begin_object()
        .field("s0_um", s0_um)
        .field("fiber_dx_um", misalignment.fiber_dx_m * kUmPerM)
        .field("fiber_dy_um", misalignment.fiber_dy_m * kUmPerM)
        .field("tilt_x_rad", misalignment.tilt_x_rad)
        .field("tilt_y_rad", misalignment.tilt_y_rad)
        .field("offset_x_um", misalignment.offset_x_m * kUmPerM)
        .field("offset_y_um", misalignment.offset_y_m * kUmPerM)
        .field("seed", seed);
    json.key("profile_seeds").begin_array();
    for (std::size_t k = 0; k < at.size(); ++k) json.value(seed + k);
    json.end_array();
    json.key("q_um").begin_array();
    for (const auto& s : at) json.value(s.optics().alignment().q_m() * kUmPerM);
    json.end_array();

    json.line_break().key("scene").begin_object();
    const model::Laser& laser = scene.laser();
    json.field("pulse_energy_j", laser.pulse_energy_J())
        .field("pulse_duration_s", laser.pulse_duration_s())
        .field("photons_per_pulse", laser.photons_per_pulse())
        .field("bins", std::uint64_t{scene.sampling().bins()})
        .field("collecting_area_m2", scene.collecting_area_m2())
        .field("field_of_view_sr", scene.field_of_view_sr())
        .field("sky_radiance_w_per_m2_sr_nm", scene.sky().radiance_W_per_m2_sr_nm)
        .field("filter_bandwidth_nm", scene.sky().filter_bandwidth_nm)
        .field("background_rate_hz", scene.background_rate_hz())
        .field("station_altitude_m", scene.atmosphere().station_altitude_m());
    json.key("aerosol").begin_array();
    for (const model::AerosolLayer& l : scene.atmosphere().layers()) {
        json.begin_object()
            .field("kind", aerosol_kind_name(l.kind))
            .field("base_m", l.base_m)
            .field("top_m", l.top_m)
            .field("edge_m", l.edge_m)
            .field("extinction_per_m", l.extinction_per_m)
            .field("lidar_ratio_sr", l.lidar_ratio_sr)
            .end_object();
    }
    json.end_array().end_object().end_object();
}

void run(const ParsedOptions& options, std::FILE* out) {
    // Everything is checked before the first profile is computed (the slow part), and the
    // file is written only once all of it is ready.
    options.check_required();
    const Optics optics = optics_of(options);
    const model::AlignmentValues misalignment = alignment_of(options, 0.0);
    const model::Scene aligned_at_focus = optics.scene(misalignment);
    const double s0_um = options.number("--true-s0-um");
    const std::vector<double> positions_um = parse_number_list(
        "--positions-um", options.text("--positions-um"), "position", kMaxPositions);
    const std::uint64_t shots = options.count("--shots");
    if (shots < 1 || shots > kMaxShots) {
        throw UsageError("--shots", "'" + std::string(options.text("--shots")) +
                                        "' is out of range: must be 1 to 1e9");
    }
    const std::uint64_t seed = options.count("--seed");
    const int sign = sign_of(options);
    const std::string path(options.text("--out"));
    const model::SignalScene scene = signal_scene_of(options, aligned_at_focus, shots);

    // The scene at each position: q_k = sign (s_k - s0) um must keep |q| < f/2.
    std::vector<model::SignalScene> at;
    at.reserve(positions_um.size());
    for (const double s : positions_um) {
        model::AlignmentValues a = misalignment;
        a.q_m = static_cast<double>(sign) * (s - s0_um) * 1e-6;
        try {
            (void)optics.scene(a);
        } catch (const model::ParameterError& e) {
            if (e.parameter() != "q") throw;
            throw UsageError("--positions-um",
                             "stage position " + micrometres(s) + " um with --true-s0-um " +
                                 micrometres(s0_um) + " puts the fiber at q = " +
                                 micrometres(static_cast<double>(sign) * (s - s0_um)) +
                                 " um, out of range: must be " +
                                 range_in_unit(e.allowed(), kUmPerM, "um") + " (|q| < f/2)");
        }
        at.push_back(scene.with_alignment(a));
    }

    JsonWriter json;
    json.begin_object()
        .field("format", kProfilesFormat)
        .key("version")
        .integer(kProfilesVersion)
        .line_break()
        .key("instrument");
    write_instrument(json, model::FocusInstrument::of(scene, sign), scene.laser().wavelength_m(),
                     scene.laser().repetition_rate_hz());
    json.line_break().key("profiles").begin_array();
    for (std::size_t k = 0; k < at.size(); ++k) {
        const model::ExpectedProfile expected = model::expected_profile(at[k]);
        json.line_break();
        write_profile(json, model::simulate_profile(at[k], expected, seed + k, positions_um[k]));
    }
    json.end_array().line_break().key("truth");
    write_truth(json, s0_um, misalignment, seed, scene, at);
    json.end_object();

    std::string text = json.text();
    text += '\n';
    if (path == "-") {
        std::fwrite(text.data(), 1, text.size(), out);
    } else {
        write_file_atomically("--out", path, text);
    }
}

}  // namespace

const Command& simulate_command() {
    static constexpr Command kCommand{
        "simulate",
        "simulate [scene options] --true-s0-um X --positions-um S1,S2,... --shots N\n"
        "--seed N [--sign +1|-1] --out FILE",
        kDescription, kOptions, run};
    return kCommand;
}

}  // namespace lidar::cli
