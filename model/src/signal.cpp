// Range-binned lidar return (lidar/model/signal.hpp).
//
// Expected signal, per shot, in bin i with gate kernel K_i (gate_kernel.hpp):
//     s_i = integral K_i(z) g(z) dz,  g(z) = N_0 eff A eta(z) beta(z) T(z)^2 / z^2   (1/m),
// z the range (height above the station), g = 0 for z <= f (1 + 1e-9): no real image, and
// ExactModel rejects z <= f. The kernel of a near bin can reach below the gate's start
// (by the pulse length), so the cut can fall inside a kernel: the gate integral is then
// taken from the cut (integrate_gate_above), never across the jump. eta comes from one
// ExactModel per profile (tolerance 1e-10 on eta, acceptance cone enabled). Gate integrals
// to 1e-9 relative, with an absolute floor of 1e-15 of the bin's eta = 1 value
// N_0 eff A beta T^2 dz / z^2 at the kernel centroid.
//
// Background per shot and bin: b = R_bg dt, R_bg = L_sky B A Omega eff lambda/(h c) (+ the
// dark rate for photon counting), dt the sample interval (c dt/2 = dz).
//
// Detection, N shots:
// - photon counting: n = s + b per shot, recorded mean N n/(1 + n tau_d/dt)
//   (non-paralysable dead time), variance = mean (Poisson).
// - analog: per-shot mean mV = offset + kappa (s + b) clipped to [0, full scale];
//   variance (sigma_e^2 + LSB^2/12 + kappa^2 F (s + b))/N, LSB = full scale/2^bits. A
//   clipped bin records the clipped code; its variance is that of the code's rounding,
//   LSB^2/12/N. bins_clipped counts the bins clipped at either end: at full scale, or at 0
//   when a negative offset puts the baseline below the ADC's range.
//
// Simulation: one draw per bin from random.hpp's generators, xoshiro256** seeded by
// SplitMix64(seed), bins in order: a Poisson deviate of the N-shot mean (photon counting),
// or mean + sqrt(variance) x a standard normal deviate rounded to the accumulated ADC code,
// round(x N/LSB) LSB/N, and clipped to [0, full scale] (analog). The number of random
// numbers does not grow with N. Bit-reproducible for a given expected profile.
#include "lidar/model/signal.hpp"

#include <algorithm>
#include <array>
#include <charconv>
#include <cmath>
#include <numbers>
#include <string>
#include <utility>
#include <variant>

#include "gate_kernel.hpp"
#include "lidar/model/efficiency.hpp"
#include "random.hpp"
#include "validate.hpp"

namespace lidar::model {
namespace {

using detail::require;
using detail::shortest;

double detector_efficiency(const Detector& detector) noexcept {
    return std::visit([](const auto& d) { return d.efficiency; }, detector);
}

// The ADC's least significant bit, mV.
double lsb_mV(const AnalogDetector& d) noexcept {
    return std::ldexp(d.input_range_mV, -static_cast<int>(d.adc_bits));
}

// Tolerance of eta (absolute) and of the gate integrals: relative 1e-9, with an absolute
// floor of 1e-15 of the bin's eta = 1 value (it only matters where eta < 1e-6). eta's
// requested tolerance is looser than that floor, but its true error is 1e3-1e7 times below
// the request and varies smoothly with z within a quadrature pattern, so the refinement
// converges (checked on aligned, misaligned and cone scenes); where it could not, the gate
// integral's evaluation budget bounds the cost.
constexpr double kEtaTolerance = 1e-10;
constexpr double kGateRelTol = 1e-9;
constexpr double kGateAbsTolFraction = 1e-15;
// eta is zero at and below f (1 + kImageMargin): no real image (ExactModel rejects z <= f).
constexpr double kImageMargin = 1e-9;

}  // namespace

void PhotonCountingDetector::validate() const {
    detail::require("detector.efficiency", efficiency, 0.0, 1.0, true, false);
    detail::require("detector.dead_time_s", dead_time_s, 0.0, 1e-6);
    detail::require("detector.dark_rate_hz", dark_rate_hz, 0.0, 1e7);
}

void AnalogDetector::validate() const {
    detail::require("detector.efficiency", efficiency, 0.0, 1.0, true, false);
    detail::require("detector.mV_per_photoelectron", mV_per_photoelectron, 0.0, 1e3, true, false);
    detail::require("detector.excess_noise_factor", excess_noise_factor, 1.0, 10.0);
    detail::require("detector.noise_rms_mV", noise_rms_mV, 0.0, 1e3);
    detail::require("detector.offset_mV", offset_mV, -1e3, 1e3);
    detail::require("detector.adc_bits", static_cast<double>(adc_bits), 8.0, 24.0);
    detail::require("detector.input_range_mV", input_range_mV, 0.0, 1e4, true, false);
}

void SkyBackground::validate() const {
    detail::require("sky.radiance", radiance_W_per_m2_sr_nm, 0.0, 10.0);
    detail::require("sky.filter_bandwidth", filter_bandwidth_nm, 0.0, 100.0, true, false);
}

// ---------------------------------------------------------------------------------------
// Laser and Sampling

Laser::Laser(double wavelength_m, double pulse_energy_J, double pulse_duration_s,
             double repetition_rate_hz)
    : wavelength_m_(wavelength_m),
      energy_J_(pulse_energy_J),
      duration_s_(pulse_duration_s),
      rate_hz_(repetition_rate_hz) {
    require("wavelength", wavelength_m_, 0.2e-6, 2.2e-6);
    require("pulse_energy", energy_J_, 0.0, 10.0, true, false);
    require("pulse_duration", duration_s_, 0.0, 1e-6);
    require("repetition_rate", rate_hz_, 0.0, 1e6, true, false);
}

double Laser::pulse_length_m() const noexcept {
    return 0.5 * kSpeedOfLight_m_per_s * duration_s_;
}

double Laser::photons_per_pulse() const noexcept {
    return energy_J_ * wavelength_m_ / (kPlanck_J_s * kSpeedOfLight_m_per_s);
}

Sampling::Sampling(double sample_interval_s, std::size_t bins, double first_bin_range_m)
    : dt_s_(sample_interval_s), bins_(bins), r0_m_(first_bin_range_m) {
    require("sample_interval", dt_s_, 1e-10, 1e-5);
    require("bins", static_cast<double>(bins_), 16.0, 65536.0);
    require("first_bin_range", r0_m_, 0.0, 10000.0);
    const double end = r0_m_ + static_cast<double>(bins_) * bin_width_m();
    if (!(end <= kMaxHeight_m)) {
        throw ParameterError("first_bin_range+bins*bin_width", end,
                             "at most 80000 m (the last bin must end within the modelled "
                             "atmosphere)");
    }
}

double Sampling::bin_width_m() const noexcept {
    return 0.5 * kSpeedOfLight_m_per_s * dt_s_;
}

double Sampling::bin_start_m(std::size_t i) const noexcept {
    return r0_m_ + static_cast<double>(i) * bin_width_m();
}

double Sampling::bin_centre_m(std::size_t i) const noexcept {
    return r0_m_ + (static_cast<double>(i) + 0.5) * bin_width_m();
}

// ---------------------------------------------------------------------------------------
// SignalScene

SignalScene::SignalScene(Scene optics, Atmosphere atmosphere, Laser laser, Sampling sampling,
                         Detector detector, SkyBackground sky, std::uint64_t shots)
    : optics_(std::move(optics)),
      atmosphere_(std::move(atmosphere)),
      laser_(laser),
      sampling_(sampling),
      detector_(detector),
      sky_(sky),
      shots_(shots) {
    std::visit([](const auto& d) { d.validate(); }, detector_);
    sky_.validate();
    if (shots_ < 1 || shots_ > 1'000'000'000) {
        throw ParameterError("shots", static_cast<double>(shots_), "an integer in [1, 1000000000]");
    }
    const double atm_wavelength = atmosphere_.wavelength_m();
    if (!(std::abs(laser_.wavelength_m() - atm_wavelength) <= 1e-9)) {
        throw ParameterError(
            "laser.wavelength", laser_.wavelength_m(),
            "within 1 nm of the atmosphere's wavelength " + shortest(atm_wavelength) + " m");
    }
}

SignalScene SignalScene::reference() {
    Scene optics(Receiver(0.40, 1.00, 0.05), Fiber(1e-3, 0.2),
                 Beam(0.05, 0.09e-3, BeamProfile::gaussian, 1.0), Alignment{});
    return SignalScene(std::move(optics), Atmosphere::reference(),
                       Laser(532e-9, 2e-6, 10e-9, 4000.0), Sampling(25e-9, 4096, 0.0),
                       PhotonCountingDetector{}, SkyBackground{}, 40'000);
}

DetectorKind SignalScene::detector_kind() const noexcept {
    return std::holds_alternative<AnalogDetector>(detector_) ? DetectorKind::analog
                                                             : DetectorKind::photon_counting;
}

SignalScene SignalScene::with_q(double q_m) const {
    return SignalScene(optics_.with_q(q_m), atmosphere_, laser_, sampling_, detector_, sky_,
                       shots_);
}

SignalScene SignalScene::with_alignment(const AlignmentValues& alignment) const {
    Scene optics(optics_.receiver(), optics_.fiber(), optics_.beam(), Alignment(alignment));
    return SignalScene(std::move(optics), atmosphere_, laser_, sampling_, detector_, sky_, shots_);
}

SignalScene SignalScene::with_shots(std::uint64_t shots) const {
    return SignalScene(optics_, atmosphere_, laser_, sampling_, detector_, sky_, shots);
}

SignalScene SignalScene::with_laser(Laser laser) const {
    return SignalScene(optics_, atmosphere_, laser, sampling_, detector_, sky_, shots_);
}

SignalScene SignalScene::with_atmosphere(Atmosphere atmosphere) const {
    return SignalScene(optics_, std::move(atmosphere), laser_, sampling_, detector_, sky_, shots_);
}

SignalScene SignalScene::with_detector(Detector detector) const {
    return SignalScene(optics_, atmosphere_, laser_, sampling_, detector, sky_, shots_);
}

SignalScene SignalScene::with_sky(SkyBackground sky) const {
    return SignalScene(optics_, atmosphere_, laser_, sampling_, detector_, sky, shots_);
}

double SignalScene::collecting_area_m2() const noexcept {
    const double D = optics_.receiver().mirror_diameter_m();
    const double D_o = optics_.receiver().obstruction_diameter_m();
    return 0.25 * std::numbers::pi * (D * D - D_o * D_o);
}

double SignalScene::field_of_view_sr() const noexcept {
    const double half_angle =
        0.5 * optics_.fiber().core_diameter_m() / optics_.receiver().focal_length_m();
    return std::numbers::pi * half_angle * half_angle;
}

double SignalScene::background_rate_hz() const noexcept {
    // W/(m^2 sr nm) * nm * m^2 * sr = W; photons/s = W lambda/(h c).
    const double power_W = sky_.radiance_W_per_m2_sr_nm * sky_.filter_bandwidth_nm *
                           collecting_area_m2() * field_of_view_sr();
    const double photons_per_s =
        power_W * laser_.wavelength_m() / (kPlanck_J_s * kSpeedOfLight_m_per_s);
    double rate = photons_per_s * detector_efficiency(detector_);
    if (const auto* pc = std::get_if<PhotonCountingDetector>(&detector_)) rate += pc->dark_rate_hz;
    return rate;
}

// ---------------------------------------------------------------------------------------
// Expected and simulated profiles

ExpectedProfile expected_profile(const SignalScene& scene) {
    const Sampling& smp = scene.sampling();
    const Atmosphere& atm = scene.atmosphere();
    const std::size_t n = smp.bins();
    const double dz = smp.bin_width_m();
    const double dt = smp.sample_interval_s();
    const double pulse_m = scene.laser().pulse_length_m();
    const double z_cut = scene.optics().receiver().focal_length_m() * (1.0 + kImageMargin);
    const double photoelectrons_per_m = scene.laser().photons_per_pulse() *
                                        detector_efficiency(scene.detector()) *
                                        scene.collecting_area_m2();  // times beta T^2 eta / z^2

    ExpectedProfile out;
    out.kind = scene.detector_kind();
    out.shots = scene.shots();
    out.signal_pe.assign(n, 0.0);
    out.background_pe.assign(n, scene.background_rate_hz() * dt);
    out.mean.assign(n, 0.0);
    out.variance.assign(n, 0.0);

    const ExactModel model(scene.optics(), ExactOptions{kEtaTolerance, true});
    // The return without the capture efficiency, per shot and metre of range.
    const auto geometric_return = [&](double z) {
        return photoelectrons_per_m * atm.backscatter_per_m_sr(z) * atm.two_way_transmission(z) /
               (z * z);
    };
    const auto g = [&](double z) {
        if (!(z > z_cut)) return 0.0;
        return model.at(z).eta * geometric_return(z);
    };
    for (std::size_t i = 0; i < n; ++i) {
        const detail::GateKernel kernel(smp.bin_start_m(i), dz, pulse_m);
        if (!(kernel.hi() > z_cut)) continue;  // wholly at or below the focal length
        const double z_scale = std::max(kernel.centroid(), z_cut);
        const double abs_tol = kGateAbsTolFraction * geometric_return(z_scale) * dz;
        const detail::GateIntegral gi =
            detail::integrate_gate_above(kernel, z_cut, g, kGateRelTol, abs_tol);
        out.signal_pe[i] = std::max(0.0, gi.value);
        if (gi.refined) ++out.bins_refined;
    }

    const double shots = static_cast<double>(scene.shots());
    if (const auto* pc = std::get_if<PhotonCountingDetector>(&scene.detector())) {
        const double dead_fraction = pc->dead_time_s / dt;  // tau_d / t_bin
        for (std::size_t i = 0; i < n; ++i) {
            const double true_counts = out.signal_pe[i] + out.background_pe[i];
            out.mean[i] = shots * true_counts / (1.0 + true_counts * dead_fraction);
            out.variance[i] = out.mean[i];
        }
    } else {
        const auto& an = std::get<AnalogDetector>(scene.detector());
        const double lsb = lsb_mV(an);
        const double rounding_var = lsb * lsb / 12.0;
        const double electronic_var = an.noise_rms_mV * an.noise_rms_mV;
        const double kappa = an.mV_per_photoelectron;
        for (std::size_t i = 0; i < n; ++i) {
            const double pe = out.signal_pe[i] + out.background_pe[i];
            const double mV = an.offset_mV + kappa * pe;
            if (mV >= an.input_range_mV || mV <= 0.0) {
                out.mean[i] = std::clamp(mV, 0.0, an.input_range_mV);
                out.variance[i] = rounding_var / shots;
                ++out.bins_clipped;
            } else {
                out.mean[i] = mV;
                out.variance[i] =
                    (electronic_var + rounding_var + kappa * kappa * an.excess_noise_factor * pe) /
                    shots;
            }
        }
    }
    return out;
}

Profile simulate_profile(const SignalScene& scene, const ExpectedProfile& expected,
                         std::uint64_t seed, double stage_position_um) {
    Profile p;
    p.kind = scene.detector_kind();
    p.shots = scene.shots();
    p.bin_width_m = scene.sampling().bin_width_m();
    p.first_bin_range_m = scene.sampling().first_bin_range_m();
    p.stage_position_um = stage_position_um;
    const std::size_t n = expected.mean.size();
    p.values.assign(n, 0.0);

    detail::SplitMix64 seeder(seed);
    detail::Xoshiro256StarStar rng = detail::Xoshiro256StarStar::seeded(seeder);
    if (p.kind == DetectorKind::photon_counting) {
        for (std::size_t i = 0; i < n; ++i) p.values[i] = detail::poisson(rng, expected.mean[i]);
        return p;
    }
    const auto& an = std::get<AnalogDetector>(scene.detector());
    const double lsb = lsb_mV(an);
    const double shots = static_cast<double>(scene.shots());
    for (std::size_t i = 0; i < n; ++i) {
        const double variance = i < expected.variance.size() ? expected.variance[i] : 0.0;
        const double sigma = std::sqrt(std::max(0.0, variance));
        const double x = expected.mean[i] + sigma * detail::standard_normal(rng);
        const double code_sum = std::round(x * shots / lsb);  // accumulated ADC code
        p.values[i] = std::clamp(code_sum * lsb / shots, 0.0, an.input_range_mV);
    }
    return p;
}

}  // namespace lidar::model
