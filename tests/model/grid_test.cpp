// ExactModel::on_grid on dense grids: the verified Chebyshev interpolation in 1/z
// (docs/MODEL.md, "Dense grids") against the extended-precision reference at every
// altitude, and the paths it leaves where interpolation cannot be trusted.
#include <algorithm>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "lidar/model/efficiency.hpp"
#include "test_support.hpp"

namespace lidar::model {
namespace {

using test::fig6_with;
using test::NamedScene;

// Misaligned scenes, each of which integrates at (almost) every altitude.
std::vector<NamedScene> misaligned() {
    using BP = BeamProfile;
    return {
        {"decentre and tilt", Scene(Receiver(0.40, 1.00, 0.05), Fiber(1e-3, 0.2),
                                    Beam(0.05, 0.09e-3, BP::gaussian, 1.0),
                                    Alignment({.q_m = 2.24e-3, .fiber_dx_m = 2e-4, .tilt_x_rad = 5e-5}))},
        {"decentred top-hat", fig6_with({.q_m = 1e-3, .fiber_dx_m = 4e-4}, BP::top_hat)},
        {"tilt only", fig6_with({.q_m = 2.24e-3, .tilt_y_rad = -1.5e-4})},
        {"wide truncation", fig6_with({.q_m = 2.24e-3, .tilt_x_rad = 1e-4}, BP::gaussian, 8.0)},
        {"far off", fig6_with({.q_m = 2.24e-3, .fiber_dx_m = 4.5e-4, .fiber_dy_m = 2e-4})},
    };
}

// 1024 bins of 15 m, 15 m .. 15.36 km, in a shuffled order (on_grid takes any order).
std::vector<double> dense_grid() {
    std::vector<double> z;
    for (int i = 1; i <= 1024; ++i) z.push_back(15.0 * i);
    std::mt19937 rng(7);
    std::shuffle(z.begin(), z.end(), rng);
    return z;
}

TEST(DenseGrid, EveryAltitudeIsWithinItsEstimateAndTheTolerance) {
    const std::vector<double> z = dense_grid();
    for (const auto& [name, scene] : misaligned()) {
        std::vector<long double> reference;
        for (const double zi : z) reference.push_back(exact_efficiency_extended(scene, zi, 1e-16L).eta);
        for (const double tol : {1e-6, 1e-8, 1e-10}) {
            const auto grid = ExactModel(scene, ExactOptions{tol}).on_grid(z);
            ASSERT_EQ(grid.size(), z.size());
            std::size_t interpolated = 0;
            for (std::size_t i = 0; i < z.size(); ++i) {
                const EfficiencyResult& r = grid[i];
                const double error = static_cast<double>(
                    std::abs(static_cast<long double>(r.eta) - reference[i]));
                EXPECT_LE(error, r.error_estimate)
                    << name << " tol " << tol << " z " << z[i] << " " << to_string(r.path);
                EXPECT_LE(r.error_estimate, tol) << name << " z " << z[i];
                EXPECT_TRUE(r.converged) << name << " z " << z[i];
                EXPECT_GE(r.eta, 0.0);
                EXPECT_LE(r.eta, 1.0);
                if (r.path == Path::interpolated) ++interpolated;
            }
            // The far field is where the grid is dense: most of it is interpolated.
            EXPECT_GT(interpolated, z.size() / 2) << name << " tol " << tol;
        }
    }
}

// Interpolated or not, the grid gives what at() gives, to the two estimates.
TEST(DenseGrid, AgreesWithAltitudeByAltitude) {
    const Scene scene = misaligned().front().scene;
    std::vector<double> z;
    for (int i = 1; i <= 4096; i += 1) z.push_back(3.75 * i);
    const ExactModel m(scene, ExactOptions{1e-8});
    const auto grid = m.on_grid(z);
    std::size_t interpolated = 0;
    for (std::size_t i = 0; i < z.size(); i += 7) {
        const EfficiencyResult one = m.at(z[i]);
        EXPECT_LE(std::abs(one.eta - grid[i].eta), one.error_estimate + grid[i].error_estimate)
            << z[i];
        if (grid[i].path == Path::interpolated) ++interpolated;
        else EXPECT_EQ(grid[i].path, one.path) << z[i];
    }
    EXPECT_GT(interpolated, 0U);
}

// A hostile grid: 60 000 altitudes crowded into a millimetre, a few hundred spread over
// the range, in random order. It completes, and every sampled altitude agrees with at().
TEST(DenseGrid, ACrowdedUnevenGridIsHandledAndAgrees) {
    const Scene scene = misaligned().front().scene;
    std::vector<double> z;
    for (int i = 0; i < 60000; ++i) z.push_back(1000.0 + 1e-3 * i / 60000.0);
    for (int i = 1; i <= 400; ++i) z.push_back(40.0 * i);
    std::mt19937 rng(11);
    std::shuffle(z.begin(), z.end(), rng);
    const ExactModel m(scene, ExactOptions{1e-8});
    const auto grid = m.on_grid(z);
    ASSERT_EQ(grid.size(), z.size());
    for (std::size_t i = 0; i < z.size(); i += 97) {
        const EfficiencyResult one = m.at(z[i]);
        EXPECT_LE(std::abs(one.eta - grid[i].eta), one.error_estimate + grid[i].error_estimate)
            << z[i];
        EXPECT_TRUE(grid[i].converged) << z[i];
    }
}

// Short grids, repeats and closed-form stretches are evaluated altitude by altitude.
TEST(DenseGrid, ShortGridsAndClosedFormsAreNotInterpolated) {
    const Scene scene = misaligned().front().scene;
    const ExactModel m(scene, ExactOptions{1e-8});
    std::vector<double> short_grid;
    for (int i = 1; i < 64; ++i) short_grid.push_back(200.0 * i);
    for (const auto& r : m.on_grid(short_grid)) EXPECT_NE(r.path, Path::interpolated);
    // One altitude 100 times: no stretch of distinct altitudes to interpolate.
    const std::vector<double> same(100, 2000.0);
    const auto repeated = m.on_grid(same);
    for (const auto& r : repeated) {
        EXPECT_NE(r.path, Path::interpolated);
        EXPECT_EQ(r.eta, repeated.front().eta);
    }
    // The aligned Fig. 6 grid: full capture is a closed form at every one of its altitudes.
    std::vector<double> fig6;
    for (int i = 1; i <= 4096; ++i) fig6.push_back(3.75 * i);
    for (const auto& r : ExactModel(Scene::paper_fig6()).on_grid(fig6))
        EXPECT_NE(r.path, Path::interpolated);
}

}  // namespace
}  // namespace lidar::model
