#include <algorithm>
#include <cmath>

#include "lidar/model/efficiency.hpp"

namespace lidar::model {

double blur_disk_efficiency(const Scene& scene, double z_m) {
    check_altitude(scene, z_m);
    const double f = scene.receiver().focal_length_m();
    const double D = scene.receiver().mirror_diameter_m();
    const double d_f = scene.fiber().core_diameter_m();
    const double w = f + scene.alignment().q_m();
    // Eq. (31): d_b = [z (f - w) + w f] D/(z f); its magnitude beyond the in-focus altitude.
    const double d_b = std::abs(z_m * (f - w) + w * f) * D / (z_m * f);
    if (d_b <= d_f) return 1.0;
    const double ratio = d_f / d_b;  // Eq. (33)
    return ratio * ratio;
}

}  // namespace lidar::model
