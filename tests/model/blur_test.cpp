// The paper's uniform blur-disk estimate, Eq. (33), and how far it is from the exact model.
#include <cmath>

#include <gtest/gtest.h>

#include "lidar/model/design.hpp"
#include "lidar/model/efficiency.hpp"

namespace lidar::model {
namespace {

TEST(BlurDisk, IsEquation33AtTheInfinityFocus) {
    const Scene s = Scene::paper_fig6().with_q(0.0);
    for (const double z : {10.0, 50.0, 100.0, 200.0}) {
        EXPECT_NEAR(blur_disk_efficiency(s, z),
                    std::min(1.0, design::blur_disk_efficiency_eq33(z, 1.0, 0.4, 1e-3)), 1e-15);
    }
    EXPECT_EQ(blur_disk_efficiency(s, 400.0), 1.0);  // d_b = fD/z = 1 mm at 400 m
}

TEST(BlurDisk, UsesEquation31ForTheFiberBehindTheFocus) {
    const Scene s = Scene::paper_fig6();  // q = 2.24 mm
    const double z = 100.0, f = 1.0, w = 1.00224, D = 0.4;
    const double d_b = (z * (f - w) + w * f) * D / (z * f);
    EXPECT_NEAR(blur_disk_efficiency(s, z), (1e-3 / d_b) * (1e-3 / d_b), 1e-15);
    // At the in-focus altitude the blur vanishes.
    EXPECT_EQ(blur_disk_efficiency(s, w * f / 2.24e-3), 1.0);
}

TEST(BlurDisk, OverestimatesTheNearFieldThatTheExactModelResolves) {
    // The estimate ignores the obstruction and the beam's Gaussian profile (Sec. 4-5): in
    // the Fig. 6 scene it lies above the exact model below full capture, by a factor that
    // reaches about 20 at 5 m. docs/MODEL.md tabulates the error.
    const Scene s = Scene::paper_fig6();
    const ExactModel m(s);
    for (const double z : {5.0, 20.0, 50.0, 100.0, 200.0}) {
        EXPECT_GT(blur_disk_efficiency(s, z), m.at(z).eta) << z;
    }
    EXPECT_GT(blur_disk_efficiency(s, 5.0) / m.at(5.0).eta, 10.0);
}

}  // namespace
}  // namespace lidar::model
