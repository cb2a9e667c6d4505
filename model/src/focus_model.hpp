// The focus estimator's forward model and its Fisher information. Private to
// lidar::model; used by focus.cpp (the fit) and plan.cpp (experiment design).
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "gate_kernel.hpp"
#include "lidar/model/efficiency.hpp"
#include "lidar/model/focus.hpp"

namespace lidar::model::detail {

/// H_i(q): the aligned receiver's capture efficiency averaged over each bin's gate kernel
/// with the 1/z^2 weight, for the bins listed at construction.
class ShapeModel {
  public:
    ShapeModel(const FocusInstrument& instrument, double bin_width_m, double first_bin_range_m,
               std::vector<std::size_t> bins);

    enum class Rule : std::uint8_t {
        centroid,  ///< eta at the kernel's 1/z^2-weighted centroid: one evaluation, for scans
        gate,      ///< the gate average to the tolerance: the centroid value where the second
                   ///< difference of neighbouring bins shows that it is accurate enough, the
                   ///< adaptive gate integral elsewhere
    };

    /// Fills h (one value per listed bin). Returns false when q is outside the model's
    /// range (|q| >= f/2). Adds the capture-efficiency evaluations to `evaluations`.
    bool shape(double q_m, Rule rule, double eta_tolerance, std::span<double> h,
               std::uint64_t& evaluations) const;
    /// The same for a misaligned fiber: the instrument's optics with `alignment` (its q,
    /// decentre, tilt and offset). Throws ParameterError for an alignment out of range.
    /// A non-empty `centroid` (one value per bin) receives the centroid rule's values too.
    bool shape(const AlignmentValues& alignment, Rule rule, double eta_tolerance,
               std::span<double> h, std::uint64_t& evaluations,
               std::span<double> centroid = {}) const;

    /// integral of K/z^2 over bin j's gate kernel (closed form), and the kernel's centroid.
    [[nodiscard]] double inverse_square_mass(std::size_t j) const noexcept {
        return inverse_square_mass_[j];
    }
    [[nodiscard]] double kernel_centroid_m(std::size_t j) const noexcept {
        return kernels_[j].centroid();
    }
    [[nodiscard]] double max_abs_q_m() const noexcept;

    /// Misaligned shapes take their centroids from ExactModel::on_grid (the lateral fit's
    /// choice: cheaper at tight tolerances). Off by default: the focus fit's lateral score
    /// test differences a misaligned probe with a coaxial base, and their errors must come
    /// from the same adaptive rule to cancel (with on_grid the test lost power: the focus
    /// validation's 100-um decentre was flagged in 38 of 40 trials instead of 40).
    void use_grid_centroids(bool on) noexcept { grid_centroids_ = on; }

  private:
    void centroids_on_grid(const ExactModel& model, double z_min, std::span<double> h,
                           std::vector<unsigned char>& known, std::uint64_t& evaluations) const;

    FocusInstrument instrument_;
    std::vector<std::size_t> bins_;
    std::vector<GateKernel> kernels_;
    std::vector<double> inverse_square_mass_;  // integral of K/z^2 per bin
    std::vector<double> node_;                 // integral of K/z / integral of K/z^2
    double bin_width_m_;
    double pulse_length_m_;
    bool grid_centroids_ = false;
};

/// The aligned full-capture interval [z_lo, z_hi] (z_hi may be +infinity) of a coaxial
/// scene, in closed form: the convex, piecewise-linear condition in 1/z of docs/MODEL.md.
/// Returns false when eta never reaches 1. Ignores the acceptance cone.
bool aligned_full_capture_interval(const Scene& scene, double& z_lo, double& z_hi);

/// The detector response of one profile: lambda = phi(mu) with mu the true counts.
struct Response {
    double dead_time_c = 0.0;  ///< photon counting: tau/(shots dt); 0 for analog
    [[nodiscard]] double phi(double mu) const noexcept { return mu / (1.0 + dead_time_c * mu); }
    [[nodiscard]] double phi_prime(double mu) const noexcept {
        const double d = 1.0 + dead_time_c * mu;
        return 1.0 / (d * d);
    }
};

/// Inputs of the effective Fisher information of s0 for K profiles over J bins (row
/// major, k * J + j): model mu = a_k H G_j + b_k, derivative of H with respect to s0.
struct FisherInputs {
    std::size_t profiles = 0;
    std::size_t bins = 0;
    std::span<const double> h;         // H_kj
    std::span<const double> dh_ds;     // dH_kj/ds0 (per micrometre)
    std::span<const double> g;         // G_j
    std::span<const double> a;         // a_k
    std::span<const double> b;         // b_k
    std::span<const double> variance;  // of the recorded value per (k, j); empty: Poisson (lambda)
    std::span<const unsigned char> use;  // 1 where (k, j) enters; empty: all
    std::span<const Response> response;
};

/// Information of s0 (per micrometre^2) with every G_j and a_k (k >= 1) eliminated.
/// Returns 0 when s0 is not identifiable.
[[nodiscard]] double effective_information_s0(const FisherInputs& in);

/// The same elimination for s0 and one more global parameter c whose derivative of mu is
/// `dmu_dc` (K x J): the 2 x 2 information matrix {I_ss, I_sc, I_cc} with every G_j and
/// a_k eliminated.
struct Information2 {
    double ss = 0.0;
    double sc = 0.0;
    double cc = 0.0;
};
[[nodiscard]] Information2 effective_information(const FisherInputs& in,
                                                 std::span<const double> dmu_dc);

/// The general elimination: M global parameters whose derivatives of mu over (k, j) are
/// `globals[m]` (K x J each; dh_ds is not used); returns their M x M information (row
/// major) with every G_j and a_k (k >= 1) eliminated.
[[nodiscard]] std::vector<double> eliminate_nuisances(
    const FisherInputs& in, const std::vector<std::vector<double>>& globals);

}  // namespace lidar::model::detail
