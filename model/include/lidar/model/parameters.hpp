// Validated parameters of the capture-efficiency model.
//
// Conventions (docs/MODEL.md, "Conventions"): SI units throughout (metres, radians; the
// tools, the configuration and the API give q and offsets in um, docs/GLOSSARY.md); axis z
// along the receiver axis towards the sky; the collecting mirror is an equivalent thin lens
// of focal length f at z = 0; the fiber face lies at w = f + q behind it, q > 0 beyond the
// infinity focus. Symbols are the paper's (Jenness et al., Appl. Opt.
// 1997): D, f, D_o, D_t, theta, d_f, A_n.
//
// Every constructor checks its arguments and throws ParameterError naming the parameter
// and its allowed range; NaN and infinities never reach the maths. Objects are immutable
// values once built, so any object that exists is valid.
#pragma once

#include <stdexcept>
#include <string>

namespace lidar::model {

/// Thrown when a parameter is NaN, infinite or out of range. what() reads
/// "<name> = <value> is out of range: must be <allowed>".
class ParameterError : public std::invalid_argument {
public:
    ParameterError(std::string parameter, double value, std::string allowed);
    [[nodiscard]] const std::string& parameter() const noexcept { return parameter_; }
    [[nodiscard]] const std::string& allowed() const noexcept { return allowed_; }
    [[nodiscard]] double value() const noexcept { return value_; }

private:
    std::string parameter_;
    std::string allowed_;
    double value_;
};

/// Collecting optics: mirror (equivalent lens) of diameter D and focal length f with a
/// centred obstruction (the diagonal transmitter mirror) of diameter D_o.
class Receiver {
public:
    /// Throws ParameterError unless 0 < D <= 100 m, 0 < f <= 1000 m, 0 <= D_o < D.
    Receiver(double mirror_diameter_m, double focal_length_m, double obstruction_diameter_m);

    [[nodiscard]] double mirror_diameter_m() const noexcept { return D_; }
    [[nodiscard]] double focal_length_m() const noexcept { return f_; }
    [[nodiscard]] double obstruction_diameter_m() const noexcept { return D_o_; }

private:
    double D_;
    double f_;
    double D_o_;
};

/// Optical fiber: core diameter d_f and numerical aperture A_n.
class Fiber {
public:
    /// Throws ParameterError unless 0 < d_f <= 1 m and 0 < A_n < 1.
    Fiber(double core_diameter_m, double numerical_aperture);

    [[nodiscard]] double core_diameter_m() const noexcept { return d_f_; }
    [[nodiscard]] double numerical_aperture() const noexcept { return A_n_; }

private:
    double d_f_;
    double A_n_;
};

enum class BeamProfile {
    top_hat,   ///< uniform over the diameter D_z
    gaussian,  ///< D_z is the 1/e^2 intensity diameter; truncated at truncation*D_z/2
};

/// Transmitted beam: diameter D_t at the lens plane and full divergence theta, so that
/// D_z = D_t + theta*z (Eq. 2).
class Beam {
public:
    /// Throws ParameterError unless 0 <= D_t <= 100 m, 0 <= theta <= 0.1 rad and, for the
    /// Gaussian profile, 0.1 <= truncation <= 1000 (ignored for the top-hat profile).
    Beam(double initial_diameter_m, double divergence_rad, BeamProfile profile,
         double truncation = 1.0);

    [[nodiscard]] double initial_diameter_m() const noexcept { return D_t_; }
    [[nodiscard]] double divergence_rad() const noexcept { return theta_; }
    [[nodiscard]] BeamProfile profile() const noexcept { return profile_; }
    /// k in "truncated at k*D_z/2"; 1 for the top-hat profile.
    [[nodiscard]] double truncation() const noexcept { return k_; }
    /// Eq. (2): D_z = D_t + theta*z.
    [[nodiscard]] double diameter_at_m(double z_m) const noexcept { return D_t_ + theta_ * z_m; }

private:
    double D_t_;
    double theta_;
    BeamProfile profile_;
    double k_;
};

/// Fiber position and misalignment. q: axial offset of the fiber face from the infinity
/// focus (> 0 beyond it); fiber decentre (dx, dy) in the fiber plane; beam pointing tilt
/// (ax, ay) and lateral offset (bx, by), which put the beam centre at altitude z at
/// (bx + ax*z, by + ay*z).
struct AlignmentValues {
    double q_m = 0.0;
    double fiber_dx_m = 0.0;
    double fiber_dy_m = 0.0;
    double tilt_x_rad = 0.0;
    double tilt_y_rad = 0.0;
    double offset_x_m = 0.0;
    double offset_y_m = 0.0;
};

class Alignment {
public:
    /// Throws ParameterError unless |q| < 0.5 m, |fiber_dx|, |fiber_dy| <= 1 m,
    /// |tilt| <= 0.1 rad and |offset| <= 100 m (each component). The receiver-dependent
    /// bound |q| < f/2 is checked by Scene.
    explicit Alignment(const AlignmentValues& values = {});

    [[nodiscard]] const AlignmentValues& values() const noexcept { return v_; }
    [[nodiscard]] double q_m() const noexcept { return v_.q_m; }
    /// True when fiber, beam centre and axis coincide at every altitude.
    [[nodiscard]] bool is_coaxial() const noexcept;

private:
    AlignmentValues v_;
};

/// Everything the capture-efficiency model needs.
class Scene {
public:
    /// Throws ParameterError unless |q| < f/2 (the fiber plane stays near the focus).
    Scene(Receiver receiver, Fiber fiber, Beam beam, Alignment alignment);

    [[nodiscard]] const Receiver& receiver() const noexcept { return receiver_; }
    [[nodiscard]] const Fiber& fiber() const noexcept { return fiber_; }
    [[nodiscard]] const Beam& beam() const noexcept { return beam_; }
    [[nodiscard]] const Alignment& alignment() const noexcept { return alignment_; }

    /// The same scene with the fiber at another axial offset q.
    [[nodiscard]] Scene with_q(double q_m) const;

    /// The scene of the paper's Fig. 6: D = 0.40 m, f = 1.00 m, D_o = D_t = 0.05 m,
    /// theta = 0.09 mrad, 1-mm fiber of NA 0.2 at q = 2.24 mm, Gaussian beam truncated at
    /// its 1/e^2 diameter.
    [[nodiscard]] static Scene paper_fig6();

private:
    Receiver receiver_;
    Fiber fiber_;
    Beam beam_;
    Alignment alignment_;
};

/// Checks an altitude for the model: throws ParameterError("z", ...) unless
/// f < z <= 1e12 m. Altitudes at or below f have no real image (Eq. 6).
void check_altitude(const Scene& scene, double z_m);

}  // namespace lidar::model
