#include "lidar/model/parameters.hpp"

#include <array>
#include <charconv>
#include <cmath>

namespace lidar::model {
namespace {

// Shortest text that reads back as the same double: "0.06", not "0.059999999999999998".
std::string shortest(double value) {
    std::array<char, 32> buf{};
    const auto res = std::to_chars(buf.data(), buf.data() + buf.size(), value);
    return std::string(buf.data(), res.ptr);
}

std::string describe(const std::string& parameter, double value, const std::string& allowed) {
    return parameter + " = " + shortest(value) + " is out of range: must be " + allowed;
}

// Checks lo <= value <= hi (or lo < value when open_lo, value < hi when open_hi) and
// finiteness, and throws ParameterError with the interval written out.
void require(const char* name, double value, double lo, double hi, bool open_lo, bool open_hi) {
    const bool ok = std::isfinite(value) && (open_lo ? value > lo : value >= lo) &&
                    (open_hi ? value < hi : value <= hi);
    if (ok) return;
    const std::string allowed = std::string("finite and in ") + (open_lo ? "(" : "[") +
                                shortest(lo) + ", " + shortest(hi) + (open_hi ? ")" : "]");
    throw ParameterError(name, value, allowed);
}

}  // namespace

ParameterError::ParameterError(std::string parameter, double value, std::string allowed)
    : std::invalid_argument(describe(parameter, value, allowed)),
      parameter_(std::move(parameter)),
      allowed_(std::move(allowed)),
      value_(value) {}

Receiver::Receiver(double mirror_diameter_m, double focal_length_m, double obstruction_diameter_m)
    : D_(mirror_diameter_m), f_(focal_length_m), D_o_(obstruction_diameter_m) {
    require("D", D_, 0.0, 100.0, true, false);
    require("f", f_, 0.0, 1000.0, true, false);
    require("D_o", D_o_, 0.0, D_, false, true);
}

Fiber::Fiber(double core_diameter_m, double numerical_aperture)
    : d_f_(core_diameter_m), A_n_(numerical_aperture) {
    require("d_f", d_f_, 0.0, 1.0, true, false);
    require("A_n", A_n_, 0.0, 1.0, true, true);
}

Beam::Beam(double initial_diameter_m, double divergence_rad, BeamProfile profile,
           double truncation)
    : D_t_(initial_diameter_m), theta_(divergence_rad), profile_(profile), k_(truncation) {
    require("D_t", D_t_, 0.0, 100.0, false, false);
    require("theta", theta_, 0.0, 0.1, false, false);
    if (profile_ == BeamProfile::gaussian) {
        require("truncation", k_, 0.1, 1000.0, false, false);
    } else {
        k_ = 1.0;
    }
}

Alignment::Alignment(const AlignmentValues& values) : v_(values) {
    require("q", v_.q_m, -0.5, 0.5, true, true);
    require("fiber_dx", v_.fiber_dx_m, -1.0, 1.0, false, false);
    require("fiber_dy", v_.fiber_dy_m, -1.0, 1.0, false, false);
    require("tilt_x", v_.tilt_x_rad, -0.1, 0.1, false, false);
    require("tilt_y", v_.tilt_y_rad, -0.1, 0.1, false, false);
    require("offset_x", v_.offset_x_m, -100.0, 100.0, false, false);
    require("offset_y", v_.offset_y_m, -100.0, 100.0, false, false);
}

bool Alignment::is_coaxial() const noexcept {
    return v_.fiber_dx_m == 0.0 && v_.fiber_dy_m == 0.0 && v_.tilt_x_rad == 0.0 &&
           v_.tilt_y_rad == 0.0 && v_.offset_x_m == 0.0 && v_.offset_y_m == 0.0;
}

Scene::Scene(Receiver receiver, Fiber fiber, Beam beam, Alignment alignment)
    : receiver_(receiver), fiber_(fiber), beam_(beam), alignment_(alignment) {
    const double f = receiver_.focal_length_m();
    require("q", alignment_.q_m(), -0.5 * f, 0.5 * f, true, true);
}

Scene Scene::with_q(double q_m) const {
    AlignmentValues v = alignment_.values();
    v.q_m = q_m;
    return Scene(receiver_, fiber_, beam_, Alignment(v));
}

Scene Scene::paper_fig6() {
    return Scene(Receiver(0.40, 1.00, 0.05), Fiber(1e-3, 0.2),
                 Beam(0.05, 0.09e-3, BeamProfile::gaussian, 1.0),
                 Alignment(AlignmentValues{.q_m = 2.24e-3}));
}

void check_altitude(const Scene& scene, double z_m) {
    require("z", z_m, scene.receiver().focal_length_m(), 1e12, true, false);
}

}  // namespace lidar::model
