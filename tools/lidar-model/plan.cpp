// lidar-model plan: the stage positions and shots that minimise the expected uncertainty
// of s0 for a scene and a shot budget (lidar::model::plan_focus_scan).
#include "lidar/model/plan.hpp"

#include <array>
#include <string>
#include <utility>
#include <vector>

#include "commands.hpp"
#include "json_writer.hpp"
#include "records.hpp"
#include "scene_options.hpp"

namespace lidar::cli {
namespace {

constexpr std::array kPlanOptions{
    OptionSpec{"--budget-shots", "N", "shots over all positions (>= 2 * --min-shots)", "", true},
    OptionSpec{"--s0-guess-um", "X",
               "guess of the infinity focus s0, around which the positions lie, um", "0"},
    kSignOption[0],
    OptionSpec{"--max-positions", "N", "designs with 2 to N positions are compared (N <= 10)", "5"},
    OptionSpec{"--q-min-um", "UM",
               "lowest candidate fiber offset q, um (with --q-max-um: the stage's travel, in q)",
               "-2000"},
    OptionSpec{"--q-max-um", "UM", "highest candidate fiber offset q, um", "4000"},
    OptionSpec{"--q-step-um", "UM", "spacing of the candidate offsets, um (at most 200 candidates)",
               "250"},
    OptionSpec{"--min-shots", "N", "fewest shots at one position", "100"},
    OptionSpec{"--format", "json|text",
               "output format: one JSON object (full precision), or aligned key value lines "
               "rounded to 6 digits",
               "json"},
    OptionSpec{"--help", "", "print this help and exit", ""},
};

// The misalignment options are not among them: the design uses the estimator's model,
// which assumes a coaxial receiver.
constexpr auto kOptions =
    join_options(kOpticsOptions, kBeamProfileOptions, kSignalOptions, kPlanOptions);

constexpr std::string_view kDescription =
    "Design of a focus scan before anything is measured: the stage positions (2 to\n"
    "--max-positions, placed around --s0-guess-um) and shots per position (the budget split\n"
    "equally) that minimise the Cramer-Rao bound of s0 for the scene, the estimator's own\n"
    "bound, so what calibrate reaches when the truth is as planned. Scene options as for\n"
    "simulate (SignalScene::reference() by default). JSON keys: positions_um, shots, q_um\n"
    "(where the positions put the fiber if s0 is the guess), expected_sigma_um (1 sigma),\n"
    "instrument_time_s (shots / repetition rate), sigma_by_positions_um {\"N\": best bound\n"
    "with exactly N positions}.";

std::string joined(const std::vector<std::string>& items) {
    std::string s;
    for (const auto& i : items) s += (s.empty() ? "" : " ") + i;
    return s;
}

void write_json(std::FILE* out, const model::FocusPlan& plan) {
    JsonWriter json;
    json.begin_object();
    json.key("positions_um").begin_array();
    for (const double s : plan.positions_um) json.value(s);
    json.end_array().key("shots").begin_array();
    for (const std::uint64_t n : plan.shots) json.value(n);
    json.end_array().key("q_um").begin_array();
    for (const double q : plan.q_m) json.value(q * kUmPerM);
    json.end_array()
        .field("expected_sigma_um", plan.expected_sigma_um)
        .field("instrument_time_s", plan.instrument_time_s)
        .key("sigma_by_positions_um")
        .begin_object();
    for (std::size_t i = 0; i < plan.sigma_by_positions_um.size(); ++i) {
        json.field(std::to_string(i + 2), plan.sigma_by_positions_um[i]);
    }
    json.end_object().end_object();
    const std::string text = json.text() + "\n";
    std::fwrite(text.data(), 1, text.size(), out);
}

void write_text(std::FILE* out, const model::FocusPlan& plan) {
    std::vector<std::string> positions;
    std::vector<std::string> shots;
    std::vector<std::string> q;
    for (const double s : plan.positions_um) positions.push_back(rounded(s));
    for (const std::uint64_t n : plan.shots) shots.push_back(std::to_string(n));
    for (const double v : plan.q_m) q.push_back(rounded(v * kUmPerM));
    std::vector<std::pair<std::string, std::string>> lines{
        {"positions_um", joined(positions)},
        {"shots", joined(shots)},
        {"q_um", joined(q)},
        {"expected_sigma_um", rounded(plan.expected_sigma_um)},
        {"instrument_time_s", rounded(plan.instrument_time_s)},
    };
    for (std::size_t i = 0; i < plan.sigma_by_positions_um.size(); ++i) {
        lines.emplace_back("sigma_by_positions_um[" + std::to_string(i + 2) + "]",
                           rounded(plan.sigma_by_positions_um[i]));
    }
    write_key_values(out, lines);
}

void run(const ParsedOptions& options, std::FILE* out) {
    options.check_required();
    const Format format = format_from_name(options.choice("--format", {"json", "text"}));
    const Optics optics = optics_of(options);
    // The plan chooses the shots per position; the scene's own count does not enter it.
    const model::SignalScene scene =
        signal_scene_of(options, optics.scene(model::AlignmentValues{}), 1);
    const model::PlanOptions plan_options{
        .budget_shots = options.count("--budget-shots"),
        .s0_guess_um = options.number("--s0-guess-um"),
        .sign = sign_of(options),
        .q_min_m = options.number("--q-min-um") / kUmPerM,
        .q_max_m = options.number("--q-max-um") / kUmPerM,
        .q_step_m = options.number("--q-step-um") / kUmPerM,
        .max_positions = options.count("--max-positions"),
        .min_shots = options.count("--min-shots"),
    };
    const model::FocusPlan plan = model::plan_focus_scan(scene, plan_options);
    if (format == Format::json) {
        write_json(out, plan);
    } else {
        write_text(out, plan);
    }
}

}  // namespace

const Command& plan_command() {
    static constexpr Command kCommand{
        "plan",
        "plan [scene options] --budget-shots N [--s0-guess-um X] [--sign +1|-1]\n"
        "[--max-positions N] [--q-min-um UM --q-max-um UM --q-step-um UM]\n"
        "[--min-shots N] [--format json|text]",
        kDescription, kOptions, run};
    return kCommand;
}

}  // namespace lidar::cli
