// lidar-model table1: the paper's Table 1 recomputed from its equations, beside the printed
// values and the exact geometric model.
#include <array>

#include "commands.hpp"
#include "lidar/model/paper_table.hpp"
#include "receiver_design.hpp"

namespace lidar::cli {
namespace {

constexpr std::array kOptions{
    OptionSpec{"--format", "text|csv|json",
               "output format: an aligned table rounded to 6 digits, or CSV / JSON lines in full "
               "precision",
               "text"},
    OptionSpec{"--help", "", "print this help and exit", ""},
};

constexpr std::string_view kDescription =
    "Table 1 of the paper (1-mm fiber of NA 0.2, D_o = D_t = 5 cm, theta = 0.09 mrad), one\n"
    "row per mirror diameter, in metres but q in micrometres (the unit is in each key):\n"
    "  mirror_diameter_m      mirror diameter D\n"
    "  focal_length_m, z_o_m, z_t_m, z_m_m, q_um, z_o_approx_m\n"
    "                         the paper's equations: f (Eq. 27), z_o (Eq. 36 at the q of\n"
    "                         Eq. 21), z_t (Eq. 28), z_m (Eq. 15), q (Eq. 21), z_o ~ f D_o/d_f\n"
    "                         (Eq. 37)\n"
    "  printed_focal_length_m, printed_z_o_m, printed_z_t_m, printed_z_m_m\n"
    "                         the values as printed in the paper\n"
    "  exact_z_m_m            exact model, fiber at the infinity focus: lowest altitude of\n"
    "                         full capture (eta = 1)\n"
    "  exact_q_max_capture_um\n"
    "                         exact maximum-capture offset: lowest full capture that lasts\n"
    "                         to infinity\n"
    "  exact_z_t_m, exact_z_o_m, exact_z_dark_m\n"
    "                         exact model at that offset: lowest altitude of full capture,\n"
    "                         highest altitude at which the obstruction's shadow covers the\n"
    "                         core for some beam point, highest altitude of eta = 0\n"
    "The exact scene uses the paper's f (Eq. 27) and a Gaussian beam truncated at its 1/e^2\n"
    "diameter. A value that does not exist is '-' in text, empty in CSV, null in JSON.";

void run(const ParsedOptions& options, std::FILE* out) {
    const Format format = format_from_name(options.choice("--format", {"text", "csv", "json"}));

    std::vector<std::string_view> keys{"mirror_diameter_m"};
    for (const auto k : paper_design_keys()) keys.push_back(k);
    for (const std::string_view k :
         {"printed_focal_length_m", "printed_z_o_m", "printed_z_t_m", "printed_z_m_m"}) {
        keys.emplace_back(k);
    }
    for (const auto k : exact_design_keys()) keys.push_back(k);

    RecordWriter writer(out, format, keys);
    const auto& s = model::paper::kTable1Scene;
    std::vector<Cell> cells;
    for (const auto& row : model::paper::kTable1) {
        const auto paper =
            model::design::paper_design(row.D_m, s.A_n, s.d_f_m, s.D_t_m, s.D_o_m, s.theta_rad);
        const auto scene =
            design_scene(row.D_m, paper.f_m, s.D_o_m, s.d_f_m, s.A_n, s.D_t_m, s.theta_rad);
        cells.assign({row.D_m});
        append_cells(cells, paper);
        cells.insert(cells.end(), {row.f_m, row.z_o_m, row.z_t_m, row.z_m_m});
        append_cells(cells, exact_design(scene));
        writer.write(cells);
    }
    writer.finish();
}

}  // namespace

const Command& table1_command() {
    static constexpr Command kCommand{"table1", "table1 [--format text|csv|json]", kDescription,
                                      kOptions, run};
    return kCommand;
}

}  // namespace lidar::cli
