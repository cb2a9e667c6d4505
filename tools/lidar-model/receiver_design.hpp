// What `table1` and `design` print for one receiver: the paper's design procedure (Eqs. 27,
// 36, 28, 15, 21, 37) beside the exact geometric model's counterparts, as record cells
// under shared keys.
#pragma once

#include <optional>
#include <string_view>
#include <vector>

#include "lidar/model/design.hpp"
#include "lidar/model/parameters.hpp"
#include "records.hpp"

namespace lidar::cli {

/// The exact model's counterparts of the paper's critical altitudes for one receiver,
/// computed for the scene with the fiber at the infinity focus (q = 0) and at the exact
/// maximum-capture offset (design::exact_max_capture_q_m). Each is nullopt when it does not
/// exist; the q-dependent ones are nullopt when there is no maximum-capture offset.
struct ExactDesign {
    std::optional<double> z_m_m;            ///< z_full at q = 0 (cf. Eq. 15)
    std::optional<double> q_max_capture_m;  ///< cf. Eq. 21
    std::optional<double> z_t_m;            ///< z_full at that q (cf. Eq. 28)
    std::optional<double> z_o_m;            ///< obstruction altitude at that q (cf. Eq. 36)
    std::optional<double> z_dark_m;         ///< eta = 0 at and below, at that q
};

/// scene_at_focus must have q = 0. Throws what the model throws (nothing for a valid scene).
[[nodiscard]] ExactDesign exact_design(const model::Scene& scene_at_focus);

/// The scene the exact values are computed for: Receiver(D, f, D_o), Fiber(d_f, A_n),
/// Beam(D_t, theta, Gaussian truncated at its 1/e^2 diameter), coaxial, q = 0.
/// Throws ParameterError for values out of range.
[[nodiscard]] model::Scene design_scene(double D_m, double f_m, double D_o_m, double d_f_m,
                                        double A_n, double D_t_m, double theta_rad);

/// Keys of the paper's values: focal_length_m, z_o_m, z_t_m, z_m_m, q_um, z_o_approx_m (q in
/// um, as everywhere).
[[nodiscard]] std::vector<std::string_view> paper_design_keys();
void append_cells(std::vector<Cell>& cells, const model::design::PaperDesign& paper);

/// Keys of the exact values: exact_z_m_m, exact_q_max_capture_um, exact_z_t_m, exact_z_o_m,
/// exact_z_dark_m.
[[nodiscard]] std::vector<std::string_view> exact_design_keys();
void append_cells(std::vector<Cell>& cells, const ExactDesign& exact);

/// nullopt as the missing cell.
[[nodiscard]] Cell optional_cell(const std::optional<double>& value);

}  // namespace lidar::cli
