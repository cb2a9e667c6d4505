// lidar-model design: the receiver the paper's design procedure gives for a mirror, a fiber
// and a beam, beside the exact geometric model's values.
#include <array>
#include <string>

#include "commands.hpp"
#include "receiver_design.hpp"
#include "scene_options.hpp"

namespace lidar::cli {
namespace {

constexpr std::array kOptions{
    OptionSpec{"--mirror-diameter-m", "M", "mirror (equivalent lens) diameter D, m", "", true},
    OptionSpec{"--numerical-aperture", "X",
               "fiber numerical aperture A_n (dimensionless); sets f by Eq. (27)", "", true},
    OptionSpec{"--core-diameter-m", "M", "fiber core diameter d_f, m", "", true},
    OptionSpec{"--beam-diameter-m", "M", "beam diameter D_t where it leaves the receiver, m", "",
               true},
    OptionSpec{"--obstruction-diameter-m", "M", "central obstruction diameter D_o, m (0: none)", "",
               true},
    OptionSpec{"--beam-divergence-rad", "RAD", "full beam divergence theta, rad", "", true},
    OptionSpec{"--format", "text|json",
               "output format: a table, or one JSON object (full precision)", "text"},
    OptionSpec{"--help", "", "print this help and exit", ""},
};

constexpr std::string_view kDescription =
    "The paper's design procedure for one receiver: f (Eq. 27), the maximum-capture fiber\n"
    "offset q (Eq. 21), z_o (Eq. 36 at that q; Eq. 37 approximation), z_t (Eq. 28) and z_m\n"
    "(Eq. 15), beside the exact geometric model's counterparts (the same as in table1) for\n"
    "a coaxial Gaussian beam truncated at its 1/e^2 diameter. JSON keys: the inputs\n"
    "mirror_diameter_m, numerical_aperture, core_diameter_m, beam_diameter_m,\n"
    "obstruction_diameter_m, beam_divergence_rad (named as the options), then the keys of\n"
    "table1 without printed_*.";

struct Inputs {
    double D_m, A_n, d_f_m, D_t_m, D_o_m, theta_rad;
};

void write_json(std::FILE* out, const Inputs& in, const model::design::PaperDesign& paper,
                const ExactDesign& exact) {
    std::vector<std::string_view> keys{"mirror_diameter_m",      "numerical_aperture",
                                       "core_diameter_m",        "beam_diameter_m",
                                       "obstruction_diameter_m", "beam_divergence_rad"};
    for (const auto k : paper_design_keys()) keys.push_back(k);
    for (const auto k : exact_design_keys()) keys.push_back(k);
    std::vector<Cell> cells{in.D_m, in.A_n, in.d_f_m, in.D_t_m, in.D_o_m, in.theta_rad};
    append_cells(cells, paper);
    append_cells(cells, exact);
    RecordWriter writer(out, Format::json, std::move(keys));
    writer.write(cells);
    writer.finish();
}

std::string text_of(const std::optional<double>& v) {
    return v ? rounded(*v) : "-";
}

void write_text(std::FILE* out, const Inputs& in, const model::design::PaperDesign& paper,
                const ExactDesign& exact) {
    std::fprintf(out,
                 "Receiver: D = %s m, A_n = %s, d_f = %s m, D_t = %s m, D_o = %s m, "
                 "theta = %s rad\n\n",
                 rounded(in.D_m).c_str(), rounded(in.A_n).c_str(), rounded(in.d_f_m).c_str(),
                 rounded(in.D_t_m).c_str(), rounded(in.D_o_m).c_str(),
                 rounded(in.theta_rad).c_str());
    struct Line {
        const char* quantity;
        const char* unit;
        std::optional<double> paper, exact;
    };
    // q in um, as everywhere; the altitudes and f in m.
    const auto um = [](const std::optional<double>& q_m) {
        return q_m ? std::optional<double>(*q_m * kUmPerM) : std::nullopt;
    };
    const std::array lines{
        Line{"f, focal length (Eq. 27; used by both)", "m", paper.f_m, paper.f_m},
        Line{"q, maximum-capture fiber offset (Eq. 21)", "um", um(paper.q_m),
             um(exact.q_max_capture_m)},
        Line{"z_o, obstruction altitude at q (Eq. 36)", "m", paper.z_o_m, exact.z_o_m},
        Line{"z_o approximation f D_o/d_f (Eq. 37)", "m", paper.z_o_approx_m, std::nullopt},
        Line{"z_t, full capture from, at q (Eq. 28)", "m", paper.z_t_m, exact.z_t_m},
        Line{"z_m, full capture from, at q = 0 (Eq. 15)", "m", paper.z_m_m, exact.z_m_m},
        Line{"z_dark, eta = 0 at and below, at q", "m", std::nullopt, exact.z_dark_m},
    };
    std::fprintf(out, "%-44s %4s %14s %14s\n", "quantity", "unit", "paper", "exact model");
    for (const Line& l : lines) {
        std::fprintf(out, "%-44s %4s %14s %14s\n", l.quantity, l.unit, text_of(l.paper).c_str(),
                     text_of(l.exact).c_str());
    }
}

void run(const ParsedOptions& options, std::FILE* out) {
    options.check_required();
    const Inputs in{
        options.number("--mirror-diameter-m"),      options.number("--numerical-aperture"),
        options.number("--core-diameter-m"),        options.number("--beam-diameter-m"),
        options.number("--obstruction-diameter-m"), options.number("--beam-divergence-rad")};
    const Format format = format_from_name(options.choice("--format", {"text", "json"}));

    // The paper's equations take raw numbers; the model's parameter types validate them.
    const model::Fiber fiber(in.d_f_m, in.A_n);
    const auto paper =
        model::design::paper_design(in.D_m, fiber.numerical_aperture(), fiber.core_diameter_m(),
                                    in.D_t_m, in.D_o_m, in.theta_rad);
    const model::Scene scene = [&] {
        try {
            return design_scene(in.D_m, paper.f_m, in.D_o_m, in.d_f_m, in.A_n, in.D_t_m,
                                in.theta_rad);
        } catch (const model::ParameterError& e) {
            if (e.parameter() != "f") throw;
            throw UsageError("--numerical-aperture",
                             "the matched focal length f = D * 0.5 sqrt(1/A_n^2 - 1) "
                             "(Eq. 27) = " +
                                 round_trip(paper.f_m) + " m is out of range: must be " +
                                 e.allowed());
        }
    }();
    const auto exact = exact_design(scene);
    if (format == Format::json) {
        write_json(out, in, paper, exact);
    } else {
        write_text(out, in, paper, exact);
    }
}

}  // namespace

const Command& design_command() {
    static constexpr Command kCommand{
        "design",
        "design --mirror-diameter-m M --numerical-aperture X --core-diameter-m M\n"
        "--beam-diameter-m M --obstruction-diameter-m M --beam-divergence-rad RAD\n"
        "[--format text|json]",
        kDescription, kOptions, run};
    return kCommand;
}

}  // namespace lidar::cli
