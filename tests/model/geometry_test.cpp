// Plane geometry behind the capture fraction: disk overlaps at extreme size ratios.
#include "geometry.hpp"

#include <cmath>
#include <cstdint>

#include <gtest/gtest.h>

namespace lidar::model::detail {
namespace {

constexpr double kPiD = kPi<double>;

// Closed form for two equal disks of radius r, centres d apart, in long double (it
// cancels badly near d = 2r; the extra digits keep it a valid reference there).
double equal_lens(double r, double d) {
    const long double R = r, L = d;
    return static_cast<double>(2.0L * R * R * std::acos(L / (2.0L * R)) -
                               0.5L * L * std::sqrt(4.0L * R * R - L * L));
}

TEST(Geometry, UMinusSinUIsAccurateOnBothSidesOfTheSeriesSwitch) {
    for (const long double u : {1e-8L, 1e-3L, 0.1L, 0.4999L, 0.5L, 0.5001L, 3.0L, 6.2L}) {
        const long double ref = u_minus_sin_u<long double>(u);
        // Relative agreement to 1e-15 between the double and long double evaluations.
        EXPECT_NEAR(u_minus_sin_u(static_cast<double>(u)) / static_cast<double>(ref), 1.0,
                    1e-15)
            << static_cast<double>(u);
    }
    EXPECT_NEAR(u_minus_sin_u(1e-8) / (1e-24 / 6.0), 1.0, 1e-15);
}

TEST(Geometry, LensAreaLimitsAndSymmetricCase) {
    EXPECT_EQ(lens_area(1.0, 2.0, 3.0), 0.0);               // externally tangent
    EXPECT_EQ(lens_area(1.0, 2.0, 5.0), 0.0);               // disjoint
    EXPECT_DOUBLE_EQ(lens_area(1.0, 2.0, 1.0), kPiD);       // internally tangent
    EXPECT_DOUBLE_EQ(lens_area(1.0, 2.0, 0.0), kPiD);       // concentric
    EXPECT_EQ(lens_area(0.0, 2.0, 0.0), 0.0);               // empty disk
    for (const double d : {1e-9, 0.1, 0.5, 1.0, 1.5, 1.999}) {
        EXPECT_NEAR(lens_area(1.0, 1.0, d), equal_lens(1.0, d), 2e-15) << d;
    }
    EXPECT_DOUBLE_EQ(lens_area(0.3, 0.7, 0.6), lens_area(0.7, 0.3, 0.6));
}

TEST(Geometry, LensAreaKeepsRelativePrecisionForATinyDiskOnABigOnesEdge) {
    // A disk of radius eps centred on the edge of a unit disk: half its area, less a
    // curvature correction of order eps^3. Compare relative to the tiny area.
    for (const double eps : {1e-3, 1e-6, 1e-9}) {
        const double a = lens_area(eps, 1.0, 1.0);
        const long double ref = lens_area<long double>(eps, 1.0L, 1.0L);
        EXPECT_NEAR(a / static_cast<double>(ref), 1.0, 1e-9) << eps;
        EXPECT_NEAR(a / (0.5 * kPiD * eps * eps), 1.0, 2.0 * eps) << eps;
    }
}

TEST(Geometry, GreenAreaMatchesLensForTwoDisks) {
    std::uint64_t state = 12345;
    const auto next = [&] {
        state = state * 6364136223846793005ULL + 1442695040888963407ULL;
        return static_cast<double>(state >> 11) * 0x1.0p-53;
    };
    for (int i = 0; i < 2000; ++i) {
        const Disk<double> a{next(), next(), 0.05 + next()};
        const Disk<double> b{next(), next(), 0.05 + next()};
        const double d = std::hypot(a.x - b.x, a.y - b.y);
        const double lens = lens_area(a.r, b.r, d);
        const double green = disks_intersection_area<double, 2>({a, b});
        EXPECT_NEAR(green, lens, 1e-13) << i;
    }
}

TEST(Geometry, GreenAreaThreeDisks) {
    // Nested: the smallest disk inside both others.
    EXPECT_NEAR((disks_intersection_area<double, 3>({Disk<double>{0, 0, 3}, {0.5, 0, 2}, {0.6, 0, 0.5}})),
                kPiD * 0.25, 1e-14);
    // One disk disjoint from another: empty.
    EXPECT_EQ((disks_intersection_area<double, 3>({Disk<double>{0, 0, 1}, {0.5, 0, 1}, {3, 0, 0.5}})), 0.0);
    // Coincident disks count once.
    EXPECT_NEAR((disks_intersection_area<double, 3>({Disk<double>{0, 0, 1}, {0, 0, 1}, {1, 0, 1}})),
                equal_lens(1.0, 1.0), 1e-14);
    // Three unit disks with centres on an equilateral triangle of side 1 (Reuleaux area).
    const double h = std::sqrt(3.0) / 2.0;
    const double reuleaux = 0.5 * (kPiD - std::sqrt(3.0));
    EXPECT_NEAR((disks_intersection_area<double, 3>({Disk<double>{0, 0, 1}, {1, 0, 1}, {0.5, h, 1}})),
                reuleaux, 1e-14);
}

}  // namespace
}  // namespace lidar::model::detail
