// Table 1 of the paper as printed (1-mm fiber, NA 0.2, D_o = D_t = 5 cm, theta = 0.09 mrad),
// converted to metres. The values are data to compare against, never inputs to the model.
#pragma once

#include <array>

namespace lidar::model::paper {

struct Table1Row {
    double D_m;    ///< mirror diameter
    double f_m;    ///< focal length (printed to 0.1 cm)
    double z_o_m;  ///< Eq. (36)
    double z_t_m;  ///< Eq. (28)
    double z_m_m;  ///< Eq. (15)
};

/// The scene shared by every row.
struct Table1Scene {
    double d_f_m = 1e-3;
    double A_n = 0.2;
    double D_o_m = 0.05;
    double D_t_m = 0.05;
    double theta_rad = 0.09e-3;
};

inline constexpr Table1Scene kTable1Scene{};

inline constexpr std::array<Table1Row, 10> kTable1{{
    {0.10, 0.245, 8.2, 18.5, 37.8},
    {0.20, 0.490, 19.8, 63.6, 128.6},
    {0.30, 0.735, 31.8, 137.0, 276.1},
    {0.40, 0.980, 44.0, 240.8, 484.5},
    {0.50, 1.225, 56.3, 377.3, 758.3},
    {0.60, 1.470, 68.9, 549.0, 1102.4},
    {0.70, 1.715, 80.9, 758.6, 1522.4},
    {0.80, 1.960, 93.3, 1009.2, 2024.3},
    {0.90, 2.205, 105.6, 1304.1, 2614.9},
    {1.00, 2.449, 118.0, 1647.2, 3301.8},
}};

}  // namespace lidar::model::paper
