#include "lidar/model/parameters.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <limits>
#include <string>

#include "test_support.hpp"

namespace lidar::model {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

// Construction throws ParameterError naming `name`, with the allowed range written out.
void expect_rejects(const std::string& name, const std::function<void()>& build) {
    test::expect_rejects(name, build, "must be finite and in");
}

TEST(Parameters, AcceptsThePaperScene) {
    const Scene s = Scene::paper_fig6();
    EXPECT_DOUBLE_EQ(s.receiver().mirror_diameter_m(), 0.40);
    EXPECT_DOUBLE_EQ(s.alignment().q_m(), 2.24e-3);
    EXPECT_TRUE(s.alignment().is_coaxial());
    EXPECT_DOUBLE_EQ(s.beam().diameter_at_m(1000.0), 0.05 + 0.09);
}

TEST(Parameters, ReceiverRejectsEachBadValue) {
    for (const double bad : {kNaN, kInf, -kInf, -1.0, 0.0, 101.0}) {
        expect_rejects("D", [&] { Receiver(bad, 1.0, 0.0); });
    }
    for (const double bad : {kNaN, kInf, -kInf, -1.0, 0.0, 1001.0}) {
        expect_rejects("f", [&] { Receiver(0.4, bad, 0.0); });
    }
    for (const double bad : {kNaN, kInf, -0.01, 0.4, 0.5}) {
        expect_rejects("D_o", [&] { Receiver(0.4, 1.0, bad); });
    }
    EXPECT_NO_THROW(Receiver(0.4, 1.0, 0.0));
    EXPECT_NO_THROW(Receiver(0.4, 1.0, 0.399999));
}

TEST(Parameters, FiberBeamAlignmentRejectEachBadValue) {
    for (const double bad : {kNaN, kInf, -1e-3, 0.0, 2.0}) {
        expect_rejects("d_f", [&] { Fiber(bad, 0.2); });
    }
    for (const double bad : {kNaN, 0.0, 1.0, -0.2, kInf}) {
        expect_rejects("A_n", [&] { Fiber(1e-3, bad); });
    }
    for (const double bad : {kNaN, kInf, -0.01}) {
        expect_rejects("D_t", [&] { Beam(bad, 1e-4, BeamProfile::gaussian); });
        expect_rejects("theta", [&] { Beam(0.05, bad, BeamProfile::gaussian); });
    }
    for (const double bad : {kNaN, kInf, 0.0, -1.0, 0.05, 1e4}) {
        expect_rejects("truncation", [&] { Beam(0.05, 1e-4, BeamProfile::gaussian, bad); });
    }
    // The top-hat profile has no truncation to validate.
    EXPECT_DOUBLE_EQ(Beam(0.05, 1e-4, BeamProfile::top_hat, kNaN).truncation(), 1.0);

    const std::pair<const char*, double AlignmentValues::*> fields[] = {
        {"q", &AlignmentValues::q_m},
        {"fiber_dx", &AlignmentValues::fiber_dx_m},
        {"fiber_dy", &AlignmentValues::fiber_dy_m},
        {"tilt_x", &AlignmentValues::tilt_x_rad},
        {"tilt_y", &AlignmentValues::tilt_y_rad},
        {"offset_x", &AlignmentValues::offset_x_m},
        {"offset_y", &AlignmentValues::offset_y_m},
    };
    for (const auto& [name, member] : fields) {
        for (const double bad : {kNaN, kInf, -kInf, 1e3}) {
            AlignmentValues v;
            v.*member = bad;
            expect_rejects(name, [&] { Alignment{v}; });
        }
    }
}

TEST(Parameters, SceneBoundsQByTheFocalLength) {
    const Receiver r(0.1, 0.2, 0.0);
    const Fiber fib(1e-3, 0.2);
    const Beam b(0.01, 1e-4, BeamProfile::top_hat);
    expect_rejects("q", [&] { Scene(r, fib, b, Alignment(AlignmentValues{.q_m = 0.1})); });
    expect_rejects("q", [&] { Scene(r, fib, b, Alignment(AlignmentValues{.q_m = -0.1})); });
    EXPECT_NO_THROW(Scene(r, fib, b, Alignment(AlignmentValues{.q_m = -0.05})));
    const Scene s = Scene::paper_fig6().with_q(-1e-3);
    EXPECT_DOUBLE_EQ(s.alignment().q_m(), -1e-3);
}

TEST(Parameters, AltitudeMustLieBeyondTheFocalLength) {
    const Scene s = Scene::paper_fig6();
    for (const double z : {kNaN, kInf, -5.0, 0.0, 0.5, 1.0, 2e12}) {
        expect_rejects("z", [&] { check_altitude(s, z); });
    }
    EXPECT_NO_THROW(check_altitude(s, std::nextafter(1.0, 2.0)));
    EXPECT_NO_THROW(check_altitude(s, 1e7));
}

}  // namespace
}  // namespace lidar::model
