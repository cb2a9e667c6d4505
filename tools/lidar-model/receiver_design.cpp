#include "receiver_design.hpp"

namespace lidar::cli {

namespace md = lidar::model::design;

namespace {

// q is printed in um, as everywhere (docs/GLOSSARY.md).
std::optional<double> in_um(const std::optional<double>& q_m) {
    return q_m ? std::optional<double>(*q_m * 1e6) : std::nullopt;
}

}  // namespace

ExactDesign exact_design(const model::Scene& scene_at_focus) {
    ExactDesign out;
    out.z_m_m = md::exact_critical_altitudes(scene_at_focus).z_full_m;
    out.q_max_capture_m = md::exact_max_capture_q_m(scene_at_focus);
    if (out.q_max_capture_m) {
        const auto at_q = md::exact_critical_altitudes(scene_at_focus.with_q(*out.q_max_capture_m));
        out.z_t_m = at_q.z_full_m;
        out.z_o_m = at_q.z_o_m;
        out.z_dark_m = at_q.z_dark_m;
    }
    return out;
}

model::Scene design_scene(double D_m, double f_m, double D_o_m, double d_f_m, double A_n,
                          double D_t_m, double theta_rad) {
    return model::Scene(model::Receiver(D_m, f_m, D_o_m), model::Fiber(d_f_m, A_n),
                        model::Beam(D_t_m, theta_rad, model::BeamProfile::gaussian, 1.0),
                        model::Alignment());
}

std::vector<std::string_view> paper_design_keys() {
    return {"focal_length_m", "z_o_m", "z_t_m", "z_m_m", "q_um", "z_o_approx_m"};
}

void append_cells(std::vector<Cell>& cells, const model::design::PaperDesign& paper) {
    cells.insert(cells.end(),
                 {paper.f_m, optional_cell(paper.z_o_m), optional_cell(paper.z_t_m),
                  optional_cell(paper.z_m_m), optional_cell(in_um(paper.q_m)), paper.z_o_approx_m});
}

std::vector<std::string_view> exact_design_keys() {
    return {"exact_z_m_m", "exact_q_max_capture_um", "exact_z_t_m", "exact_z_o_m",
            "exact_z_dark_m"};
}

void append_cells(std::vector<Cell>& cells, const ExactDesign& exact) {
    cells.insert(
        cells.end(),
        {optional_cell(exact.z_m_m), optional_cell(in_um(exact.q_max_capture_m)),
         optional_cell(exact.z_t_m), optional_cell(exact.z_o_m), optional_cell(exact.z_dark_m)});
}

Cell optional_cell(const std::optional<double>& value) {
    if (value) return *value;
    return std::monostate{};
}

}  // namespace lidar::cli
