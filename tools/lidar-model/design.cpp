// lidar-model design: the receiver the paper's design procedure gives for a mirror, a fiber
// and a beam, beside the exact geometric model's values.
#include <array>
#include <string>

#include "commands.hpp"
#include "receiver_design.hpp"

namespace lidar::cli {
namespace {

constexpr std::array kOptions{
    OptionSpec{"--D", "M", "mirror (equivalent lens) diameter D, m", "", true},
    OptionSpec{"--na", "X", "fiber numerical aperture A_n (dimensionless); sets f by Eq. (27)", "",
               true},
    OptionSpec{"--df", "M", "fiber core diameter d_f, m", "", true},
    OptionSpec{"--Dt", "M", "beam diameter D_t where it leaves the receiver, m", "", true},
    OptionSpec{"--Do", "M", "central obstruction diameter D_o, m (0: none)", "", true},
    OptionSpec{"--theta", "RAD", "full beam divergence theta, rad", "", true},
    OptionSpec{"--format", "text|json",
               "output format: a table, or one JSON object (full precision)", "text"},
    OptionSpec{"--help", "", "print this help and exit", ""},
};

constexpr std::string_view kDescription =
    "The paper's design procedure for one receiver: f (Eq. 27), the maximum-capture fiber\n"
    "offset q (Eq. 21), z_o (Eq. 36 at that q; Eq. 37 approximation), z_t (Eq. 28) and z_m\n"
    "(Eq. 15), beside the exact geometric model's counterparts (the same as in table1) for\n"
    "a coaxial Gaussian beam truncated at its 1/e^2 diameter. JSON keys: the inputs D_m,\n"
    "A_n, d_f_m, D_t_m, D_o_m, theta_rad, then the keys of table1 without printed_*.";

struct Inputs {
    double D_m, A_n, d_f_m, D_t_m, D_o_m, theta_rad;
};

void write_json(std::FILE* out, const Inputs& in, const model::design::PaperDesign& paper,
                const ExactDesign& exact) {
    std::vector<std::string_view> keys{"D_m", "A_n", "d_f_m", "D_t_m", "D_o_m", "theta_rad"};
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
        std::optional<double> paper, exact;
    };
    const std::array lines{
        Line{"f, focal length (Eq. 27; used by both)", paper.f_m, paper.f_m},
        Line{"q, maximum-capture fiber offset (Eq. 21)", paper.q_m, exact.q_max_capture_m},
        Line{"z_o, obstruction altitude at q (Eq. 36)", paper.z_o_m, exact.z_o_m},
        Line{"z_o approximation f D_o/d_f (Eq. 37)", paper.z_o_approx_m, std::nullopt},
        Line{"z_t, full capture from, at q (Eq. 28)", paper.z_t_m, exact.z_t_m},
        Line{"z_m, full capture from, at q = 0 (Eq. 15)", paper.z_m_m, exact.z_m_m},
        Line{"z_dark, eta = 0 at and below, at q", std::nullopt, exact.z_dark_m},
    };
    std::fprintf(out, "%-44s %14s %14s\n", "quantity (m)", "paper", "exact model");
    for (const Line& l : lines) {
        std::fprintf(out, "%-44s %14s %14s\n", l.quantity, text_of(l.paper).c_str(),
                     text_of(l.exact).c_str());
    }
}

void run(const ParsedOptions& options, std::FILE* out) {
    options.check_required();
    const Inputs in{options.number("--D"),  options.number("--na"), options.number("--df"),
                    options.number("--Dt"), options.number("--Do"), options.number("--theta")};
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
            throw UsageError("--na",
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
        "design", "design --D M --na X --df M --Dt M --Do M --theta RAD [--format text|json]",
        kDescription, kOptions, run};
    return kCommand;
}

}  // namespace lidar::cli
