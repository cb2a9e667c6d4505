// Tests of the range-binned signal (lidar/model/signal.hpp) and of the reproducible samplers
// behind simulate_profile (model/src/random.hpp, private).
//
// Statistical tests are z-scores against exact moments with |z| <= 5 (a correct sampler
// fails one with probability 6e-7; every draw is seeded, so a passing test passes for ever)
// or chi-square tests against the exact law with chi^2 <= dof + 5 sqrt(2 dof). Every
// other tolerance is stated where it is used.
#include "lidar/model/signal.hpp"

#include <gtest/gtest.h>

#include "test_support.hpp"

#include <algorithm>
#include <bit>
#include <boost/math/quadrature/gauss_kronrod.hpp>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <functional>
#include <iostream>
#include <limits>
#include <numbers>
#include <string>
#include <vector>

#include "gate_kernel.hpp"
#include "lidar/model/efficiency.hpp"
#include "random.hpp"

namespace lidar::model {
namespace {

using test::expect_rejects;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// The reference scene and its expected profile, computed once for the whole file.
const SignalScene& reference_scene() {
    static const SignalScene scene = SignalScene::reference();
    return scene;
}
const ExpectedProfile& reference_profile() {
    static const ExpectedProfile profile = expected_profile(reference_scene());
    return profile;
}

SignalScene with_sampling(const SignalScene& s, const Sampling& sampling) {
    return SignalScene(s.optics(), s.atmosphere(), s.laser(), sampling, s.detector(), s.sky(),
                       s.shots());
}

// Signal photoelectrons per shot and metre at range z, from the public pieces: the lidar
// equation of the header with a given eta.
double lidar_equation(const SignalScene& s, double z, double eta) {
    const Atmosphere& atm = s.atmosphere();
    const double efficiency = std::visit([](const auto& d) { return d.efficiency; }, s.detector());
    return s.laser().photons_per_pulse() * efficiency * s.collecting_area_m2() * eta *
           atm.backscatter_per_m_sr(z) * atm.two_way_transmission(z) / (z * z);
}

// ---------------------------------------------------------------------------------------
// Laser, sampling, scene

TEST(Signal, LaserAndSamplingDerivedQuantities) {
    const Laser laser(532e-9, 2e-6, 10e-9, 4000.0);
    EXPECT_DOUBLE_EQ(laser.pulse_length_m(), 0.5 * 299792458.0 * 10e-9);  // 1.499 m
    // E lambda/(h c) = 2e-6 * 532e-9 / (6.62607015e-34 * 299792458) = 5.3563e12 photons.
    EXPECT_NEAR(laser.photons_per_pulse() / 5.356300028e12, 1.0, 1e-9);
    const Sampling smp(25e-9, 4096, 30.0);
    EXPECT_DOUBLE_EQ(smp.bin_width_m(), 3.74740572500);
    EXPECT_DOUBLE_EQ(smp.bin_start_m(0), 30.0);
    EXPECT_DOUBLE_EQ(smp.bin_start_m(10), 30.0 + 10.0 * smp.bin_width_m());
    EXPECT_DOUBLE_EQ(smp.bin_centre_m(10), 30.0 + 10.5 * smp.bin_width_m());
    EXPECT_EQ(smp.bins(), 4096U);
}

TEST(Signal, ValidationNamesTheParameter) {
    for (double bad : {0.1e-6, 2.3e-6, kNaN}) {
        expect_rejects("wavelength", [&] { Laser(bad, 1e-3, 1e-8, 10.0); });
    }
    for (double bad : {0.0, 11.0, kNaN})
        expect_rejects("pulse_energy", [&] { Laser(532e-9, bad, 1e-8, 10.0); });
    for (double bad : {-1e-9, 2e-6})
        expect_rejects("pulse_duration", [&] { Laser(532e-9, 1e-3, bad, 10.0); });
    for (double bad : {0.0, 2e6})
        expect_rejects("repetition_rate", [&] { Laser(532e-9, 1e-3, 1e-8, bad); });
    for (double bad : {1e-11, 2e-5, kNaN})
        expect_rejects("sample_interval", [&] { Sampling(bad, 100); });
    for (std::size_t bad : {std::size_t{15}, std::size_t{65537}})
        expect_rejects("bins", [&] { Sampling(25e-9, bad); });
    for (double bad : {-1.0, 10001.0})
        expect_rejects("first_bin_range", [&] { Sampling(25e-9, 100, bad); });
    // 65536 bins of 3.75 m end at 245 km.
    expect_rejects("first_bin_range+bins*bin_width", [] { Sampling(25e-9, 65536); });
    EXPECT_NO_THROW(Sampling(1e-10, 16));
    EXPECT_NO_THROW(Sampling(25e-9, 21000, 1000.0));  // ends at 79.7 km

    const SignalScene& r = reference_scene();
    const auto scene_with = [&](Detector d) { return r.with_detector(d); };
    for (double bad : {0.0, 1.5, kNaN}) {
        expect_rejects("detector.efficiency",
                       [&] { scene_with(PhotonCountingDetector{.efficiency = bad}); });
        expect_rejects("detector.efficiency",
                       [&] { scene_with(AnalogDetector{.efficiency = bad}); });
    }
    expect_rejects("detector.dead_time_s",
                   [&] { scene_with(PhotonCountingDetector{.dead_time_s = 2e-6}); });
    expect_rejects("detector.dark_rate_hz",
                   [&] { scene_with(PhotonCountingDetector{.dark_rate_hz = -1.0}); });
    expect_rejects("detector.mV_per_photoelectron",
                   [&] { scene_with(AnalogDetector{.mV_per_photoelectron = 0.0}); });
    expect_rejects("detector.excess_noise_factor",
                   [&] { scene_with(AnalogDetector{.excess_noise_factor = 0.9}); });
    expect_rejects("detector.noise_rms_mV",
                   [&] { scene_with(AnalogDetector{.noise_rms_mV = -0.1}); });
    expect_rejects("detector.offset_mV", [&] { scene_with(AnalogDetector{.offset_mV = 1001.0}); });
    for (unsigned bad : {7U, 25U})
        expect_rejects("detector.adc_bits", [&] { scene_with(AnalogDetector{.adc_bits = bad}); });
    expect_rejects("detector.input_range_mV",
                   [&] { scene_with(AnalogDetector{.input_range_mV = 0.0}); });
    for (double bad : {-1e-6, 11.0}) {
        expect_rejects("sky.radiance",
                       [&] { (void)r.with_sky(SkyBackground{.radiance_W_per_m2_sr_nm = bad}); });
    }
    expect_rejects("sky.filter_bandwidth",
                   [&] { (void)r.with_sky(SkyBackground{.filter_bandwidth_nm = 0.0}); });
    for (std::uint64_t bad : {std::uint64_t{0}, std::uint64_t{2'000'000'000}}) {
        expect_rejects("shots", [&] { (void)r.with_shots(bad); });
    }
    expect_rejects("laser.wavelength",
                   [&] { (void)r.with_laser(Laser(534e-9, 2e-6, 1e-8, 4000.0)); });
    EXPECT_NO_THROW((void)r.with_laser(Laser(532.9e-9, 2e-6, 1e-8, 4000.0)));
}

TEST(Signal, ReferenceSceneIsAsDocumented) {
    const SignalScene& s = reference_scene();
    EXPECT_EQ(s.optics().receiver().mirror_diameter_m(), 0.40);
    EXPECT_EQ(s.optics().receiver().focal_length_m(), 1.00);
    EXPECT_EQ(s.optics().alignment().q_m(), 0.0);
    EXPECT_TRUE(s.optics().alignment().is_coaxial());
    EXPECT_EQ(s.laser().pulse_energy_J(), 2e-6);
    EXPECT_EQ(s.laser().repetition_rate_hz(), 4000.0);
    EXPECT_EQ(s.sampling().bins(), 4096U);
    EXPECT_EQ(s.detector_kind(), DetectorKind::photon_counting);
    EXPECT_EQ(s.shots(), 40000U);
    // A = pi (0.4^2 - 0.05^2)/4, Omega = pi (0.5e-3/1.0)^2.
    EXPECT_DOUBLE_EQ(s.collecting_area_m2(), std::numbers::pi * (0.16 - 0.0025) / 4.0);
    EXPECT_DOUBLE_EQ(s.field_of_view_sr(), std::numbers::pi * 0.25e-6);
    // The modifiers change their part only.
    const SignalScene q = s.with_q(2e-3);
    EXPECT_EQ(q.optics().alignment().q_m(), 2e-3);
    EXPECT_EQ(q.shots(), s.shots());
    EXPECT_EQ(s.with_alignment(AlignmentValues{.tilt_x_rad = 1e-5})
                  .optics()
                  .alignment()
                  .values()
                  .tilt_x_rad,
              1e-5);
    EXPECT_EQ(s.with_shots(7).shots(), 7U);
    EXPECT_EQ(s.with_detector(AnalogDetector{}).detector_kind(), DetectorKind::analog);
}

// The numbers of the reference scene (printed for the calibration notes) and its
// photon-counting linearity: observed/true > 0.97 in every bin.
TEST(Signal, ReferenceProfileNumbers) {
    const SignalScene& s = reference_scene();
    const ExpectedProfile& e = reference_profile();
    ASSERT_EQ(e.mean.size(), 4096U);
    ASSERT_EQ(e.signal_pe.size(), 4096U);
    EXPECT_EQ(e.kind, DetectorKind::photon_counting);
    EXPECT_EQ(e.shots, 40000U);
    const double shots = static_cast<double>(s.shots());
    std::size_t peak = 0;
    double min_ratio = 1.0;
    for (std::size_t i = 0; i < e.mean.size(); ++i) {
        if (e.signal_pe[i] > e.signal_pe[peak]) peak = i;
        const double n = e.signal_pe[i] + e.background_pe[i];
        min_ratio = std::min(min_ratio, e.mean[i] / (shots * n));
        EXPECT_TRUE(std::isfinite(e.mean[i]) && e.mean[i] > 0.0) << i;
    }
    const auto t0 = std::chrono::steady_clock::now();
    constexpr int kRepeats = 3;
    std::size_t refined = 0;
    for (int r = 0; r < kRepeats; ++r) refined += expected_profile(s).bins_refined;
    const double ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count() /
        kRepeats;
    const double n_peak = e.signal_pe[peak] + e.background_pe[peak];
    std::cout << "[reference] peak signal " << e.signal_pe[peak] << " pe per shot-bin at "
              << s.sampling().bin_centre_m(peak) << " m (true counts " << n_peak << ", observed "
              << e.mean[peak] / shots << " per shot-bin; " << n_peak * shots << " true counts over "
              << s.shots() << " shots)\n"
              << "[reference] background " << e.background_pe[0] << " counts per shot-bin ("
              << s.background_rate_hz() << " /s), " << e.background_pe[0] * shots
              << " per bin over the shots\n"
              << "[reference] signal at 1 km " << e.signal_pe[266] << ", at 15 km "
              << e.signal_pe[4095] << " pe per shot-bin\n"
              << "[reference] min observed/true " << min_ratio << ", bins refined "
              << e.bins_refined << ", expected_profile " << ms << " ms\n";
    EXPECT_GT(min_ratio, 0.97);
    EXPECT_EQ(refined, kRepeats * e.bins_refined);  // deterministic
    // Peak where eta/z^2 peaks, below the infinity focus's full-capture altitude (484 m).
    EXPECT_GT(s.sampling().bin_centre_m(peak), 150.0);
    EXPECT_LT(s.sampling().bin_centre_m(peak), 484.0);
    // Sky 1e-4 W/(m^2 sr nm) * 0.5 nm * A * Omega * eff * lambda/(h c) + 100 /s dark.
    const double sky = 1e-4 * 0.5 * s.collecting_area_m2() * s.field_of_view_sr() * 5e-4 * 532e-9 /
                       (kPlanck_J_s * kSpeedOfLight_m_per_s);
    EXPECT_NEAR(s.background_rate_hz(), sky + 100.0, 1e-9 * sky);
    EXPECT_DOUBLE_EQ(e.background_pe[100], s.background_rate_hz() * 25e-9);
}

// ---------------------------------------------------------------------------------------
// The gate integrals

// Far-range bins (eta = 1 beyond the infinity focus's full capture at 484 m): the lidar
// equation integrated over the gate kernel. (1) Against an independent adaptive
// Gauss-Kronrod integral of K(z) g(z) split at the kernel's corners: 1e-9 relative, the
// accuracy the header promises. (2) Against the lidar equation at the kernel's centroid:
// the gate average differs from the centroid value by g'' Var(K)/2 (Var = (dz^2 + L^2)/12),
// so with that term the residual is of fourth order, below 1e-7 beyond the boundary
// layer's edge (its 100-m scale gives the largest fourth derivative); without it the
// difference stays within 1.2 |g''| Var/2.
TEST(Signal, FarRangeBinsFollowTheLidarEquation) {
    const SignalScene& s = reference_scene();
    const ExpectedProfile& e = reference_profile();
    const double dz = s.sampling().bin_width_m();
    const double L = s.laser().pulse_length_m();
    const double var = (dz * dz + L * L) / 12.0;
    const auto g = [&](double z) { return lidar_equation(s, z, 1.0); };
    for (std::size_t i = 140; i < 4096; i += 37) {
        const detail::GateKernel k(s.sampling().bin_start_m(i), dz, L);
        double ref = 0.0;
        for (const auto& p : k.pieces()) {
            if (!(p.b > p.a)) continue;
            const auto weighted = [&](double z) {
                return (p.wa + (p.wb - p.wa) * (z - p.a) / (p.b - p.a)) * g(z);
            };
            ref += boost::math::quadrature::gauss_kronrod<double, 31>::integrate(weighted, p.a, p.b,
                                                                                 10, 1e-13);
        }
        EXPECT_NEAR(e.signal_pe[i] / ref, 1.0, 1e-9) << "bin " << i;
        const double c = k.centroid();
        const double h = 5.0;
        const double g2 = (g(c + h) - 2.0 * g(c) + g(c - h)) / (h * h);
        const double curvature_term = 0.5 * g2 * var * dz;
        EXPECT_LE(std::abs(e.signal_pe[i] - g(c) * dz),
                  1.2 * std::abs(curvature_term) + 1e-9 * e.signal_pe[i])
            << "bin " << i;
        if (c > 2500.0) {
            EXPECT_NEAR((g(c) * dz + curvature_term) / e.signal_pe[i], 1.0, 1e-7) << "bin " << i;
        }
    }
}

// Near-field bins against the same independent integral with the model's eta (one
// ExactModel at 1e-10, as the profile uses): 1e-9 relative, and the bins straddling the
// focal length integrated from f only.
TEST(Signal, NearFieldBinsMatchTheGateIntegralOfTheExactModel) {
    const SignalScene& s = reference_scene();
    const ExpectedProfile& e = reference_profile();
    const ExactModel model(s.optics(), ExactOptions{1e-10, true});
    const double f = s.optics().receiver().focal_length_m();
    const double dz = s.sampling().bin_width_m();
    const double L = s.laser().pulse_length_m();
    const auto g = [&](double z) {
        return z > f * (1.0 + 1e-9) ? lidar_equation(s, z, model.at(z).eta) : 0.0;
    };
    for (std::size_t i : {0U, 1U, 2U, 4U, 8U, 20U, 60U, 100U, 128U}) {
        const detail::GateKernel k(s.sampling().bin_start_m(i), dz, L);
        double ref = 0.0;
        for (const auto& p : k.pieces()) {
            const double a = std::max(p.a, f * (1.0 + 1e-9));
            if (!(p.b > a)) continue;
            const auto weighted = [&](double z) {
                return (p.wa + (p.wb - p.wa) * (z - p.a) / (p.b - p.a)) * g(z);
            };
            ref += boost::math::quadrature::gauss_kronrod<double, 15>::integrate(weighted, a, p.b,
                                                                                 8, 1e-12);
        }
        EXPECT_NEAR(e.signal_pe[i] / ref, 1.0, 1e-9) << "bin " << i;
    }
}

// The near field (z < 20 m) curves too fast for the base rules at 1e-9: every bin of a
// 1.25-m grid from 0 to 20 m is refined (the first because it straddles f = 1 m). A
// far-range grid with eta = 1 and no layer edge is not refined at all.
TEST(Signal, NearFieldBinsAreRefinedFarBinsAreNot) {
    const SignalScene& s = reference_scene();
    const double dt_125 = 2.0 * 1.25 / kSpeedOfLight_m_per_s;
    const ExpectedProfile near = expected_profile(with_sampling(s, Sampling(dt_125, 16, 0.0)));
    EXPECT_EQ(near.bins_refined, 16U);
    const ExpectedProfile far = expected_profile(with_sampling(s, Sampling(25e-9, 16, 5000.0)));
    EXPECT_EQ(far.bins_refined, 0U);
    // The reference grid refines the near field and the region below full capture only.
    EXPECT_GE(reference_profile().bins_refined, 5U);
    EXPECT_LE(reference_profile().bins_refined, 140U);
}

// A grid wholly below the focal length has no signal: the profile is the background alone.
TEST(Signal, ZeroSignalSceneReturnsOnlyBackground) {
    const SignalScene s = with_sampling(reference_scene(), Sampling(1e-10, 64, 0.0));  // 0.96 m
    const ExpectedProfile e = expected_profile(s);
    const double b = s.background_rate_hz() * 1e-10;
    const double shots = static_cast<double>(s.shots());
    EXPECT_EQ(e.bins_refined, 0U);
    for (std::size_t i = 0; i < 64; ++i) {
        EXPECT_EQ(e.signal_pe[i], 0.0);
        EXPECT_EQ(e.background_pe[i], b);
        EXPECT_DOUBLE_EQ(e.mean[i], shots * b / (1.0 + b * 4e-9 / 1e-10));
    }
    // Simulated: Poisson counts of the background mean (0.026 per bin): a 64-bin sum of
    // 1.7 expected counts, so at most a handful.
    const Profile p = simulate_profile(s, e, 5);
    double total = 0.0;
    for (double v : p.values) {
        EXPECT_EQ(v, std::floor(v));
        total += v;
    }
    EXPECT_LE(total, 12.0);  // P(Poisson(1.7) > 12) ~ 1e-7
}

// ---------------------------------------------------------------------------------------
// Background

// The sky background scales with the fiber's field of view (d_f^2) and the collecting area,
// and does not depend on the focus. Dark counts are zero here to see the sky part alone.
TEST(Signal, BackgroundScalesWithFieldOfViewAndAreaNotWithFocus) {
    const SignalScene base =
        reference_scene().with_detector(PhotonCountingDetector{.dark_rate_hz = 0.0});
    const auto optics = [](double D, double d_f, double q) {
        return Scene(Receiver(D, 1.0, 0.05), Fiber(d_f, 0.2),
                     Beam(0.05, 0.09e-3, BeamProfile::gaussian),
                     Alignment(AlignmentValues{.q_m = q}));
    };
    const auto rate = [&](const Scene& o) {
        return SignalScene(o, base.atmosphere(), base.laser(), base.sampling(), base.detector(),
                           base.sky(), 1)
            .background_rate_hz();
    };
    const double r0 = rate(optics(0.4, 1e-3, 0.0));
    EXPECT_NEAR(rate(optics(0.4, 2e-3, 0.0)) / r0, 4.0, 1e-12);
    EXPECT_NEAR(rate(optics(0.4, 0.5e-3, 0.0)) / r0, 0.25, 1e-12);
    EXPECT_NEAR(rate(optics(0.8, 1e-3, 0.0)) / r0, (0.64 - 0.0025) / (0.16 - 0.0025), 1e-12);
    EXPECT_EQ(rate(optics(0.4, 1e-3, 2.5e-3)), r0);
    EXPECT_EQ(rate(optics(0.4, 1e-3, -1e-3)), r0);
    // Linear in radiance and bandwidth; dark counts add for photon counting only.
    EXPECT_NEAR(
        base.with_sky(SkyBackground{.radiance_W_per_m2_sr_nm = 2e-4}).background_rate_hz() / r0,
        2.0, 1e-12);
    EXPECT_NEAR(base.with_sky(SkyBackground{.filter_bandwidth_nm = 2.0}).background_rate_hz() / r0,
                4.0, 1e-12);
    EXPECT_NEAR(reference_scene().background_rate_hz() - r0, 100.0, 1e-9);
    const SignalScene analog = base.with_detector(AnalogDetector{.efficiency = 5e-4});
    EXPECT_NEAR(analog.background_rate_hz() / r0, 1.0, 1e-12);
    // In the profile: the same per-bin background whatever q.
    const ExpectedProfile a = expected_profile(with_sampling(base, Sampling(25e-9, 16, 3000.0)));
    const ExpectedProfile b =
        expected_profile(with_sampling(base.with_q(2e-3), Sampling(25e-9, 16, 3000.0)));
    EXPECT_EQ(a.background_pe, b.background_pe);
    EXPECT_DOUBLE_EQ(a.background_pe[3], r0 * 25e-9);
}

// ---------------------------------------------------------------------------------------
// Detection

// Non-paralysable dead time: recorded mean N n/(1 + n tau_d/dt), variance = mean. At 1000
// times the pulse energy the near-field bins saturate (n ~ 25 per 25-ns bin).
TEST(Signal, PhotonCountingDeadTimeLaw) {
    const SignalScene s = reference_scene().with_laser(Laser(532e-9, 2e-3, 10e-9, 4000.0));
    const ExpectedProfile e = expected_profile(s);
    const double shots = static_cast<double>(s.shots());
    double min_ratio = 1.0;
    for (std::size_t i = 0; i < e.mean.size(); ++i) {
        const double n = e.signal_pe[i] + e.background_pe[i];
        EXPECT_NEAR(e.mean[i], shots * n / (1.0 + n * 4e-9 / 25e-9), 1e-12 * e.mean[i]) << i;
        EXPECT_EQ(e.variance[i], e.mean[i]);
        min_ratio = std::min(min_ratio, e.mean[i] / (shots * n));
    }
    EXPECT_LT(min_ratio, 0.3);
    // The signal itself is linear in the pulse energy.
    EXPECT_NEAR(e.signal_pe[200] / reference_profile().signal_pe[200], 1000.0, 1e-9);
    // Without dead time the mean is the true count.
    const ExpectedProfile ideal =
        expected_profile(s.with_detector(PhotonCountingDetector{.dead_time_s = 0.0}));
    for (std::size_t i = 0; i < ideal.mean.size(); i += 101) {
        EXPECT_DOUBLE_EQ(ideal.mean[i], shots * (ideal.signal_pe[i] + ideal.background_pe[i]));
    }
}

// Analog detection: per-shot mean offset + kappa n_pe clipped to [0, full scale], the
// variance (sigma_e^2 + LSB^2/12 + kappa^2 F n_pe)/N, or LSB^2/12/N for a clipped bin;
// simulated values on the accumulated ADC code grid LSB/N, within [0, full scale].
TEST(Signal, AnalogClippingAndQuantisation) {
    const AnalogDetector det{.mV_per_photoelectron = 100.0};  // the near field clips at 500 mV
    const SignalScene s = reference_scene().with_detector(det);
    const ExpectedProfile e = expected_profile(s);
    EXPECT_EQ(e.kind, DetectorKind::analog);
    const double shots = static_cast<double>(s.shots());
    const double lsb = 500.0 / 4096.0;
    std::size_t clipped = 0;
    for (std::size_t i = 0; i < e.mean.size(); ++i) {
        const double pe = e.signal_pe[i] + e.background_pe[i];
        const double mV = 2.0 + 100.0 * pe;
        if (mV >= 500.0) {
            ++clipped;
            EXPECT_EQ(e.mean[i], 500.0);
            EXPECT_DOUBLE_EQ(e.variance[i], lsb * lsb / 12.0 / shots);
        } else {
            EXPECT_DOUBLE_EQ(e.mean[i], mV);
            EXPECT_DOUBLE_EQ(e.variance[i], (0.09 + lsb * lsb / 12.0 + 1e4 * 1.2 * pe) / shots);
        }
    }
    EXPECT_EQ(e.bins_clipped, clipped);
    EXPECT_GT(clipped, 10U);
    EXPECT_LT(clipped, 200U);
    // Analog efficiency 0.1 is 200 times the photon counter's 5e-4: the same optics.
    EXPECT_NEAR(e.signal_pe[300] / reference_profile().signal_pe[300], 200.0, 1e-9);

    const Profile p = simulate_profile(s, e, 99, 1234.5);
    EXPECT_EQ(p.kind, DetectorKind::analog);
    EXPECT_EQ(p.stage_position_um, 1234.5);
    double chi2 = 0.0;
    std::size_t free_bins = 0;
    for (std::size_t i = 0; i < p.values.size(); ++i) {
        const double codes = p.values[i] * shots / lsb;
        EXPECT_NEAR(codes, std::round(codes), 1e-6 * std::max(1.0, codes)) << i;
        EXPECT_GE(p.values[i], 0.0);
        EXPECT_LE(p.values[i], 500.0);
        const double sigma = std::sqrt(e.variance[i]);
        if (e.mean[i] == 500.0) {
            EXPECT_GE(p.values[i], 500.0 - 6.0 * sigma - lsb / shots) << i;
        } else {
            // Rounding to the code grid adds (LSB/N)^2/12, far below the variance here.
            chi2 += (p.values[i] - e.mean[i]) * (p.values[i] - e.mean[i]) / e.variance[i];
            ++free_bins;
        }
    }
    const double dof = static_cast<double>(free_bins);
    EXPECT_LT(std::abs(chi2 - dof), 5.0 * std::sqrt(2.0 * dof)) << chi2 << " for " << dof;

    // One shot: values are whole codes of the 12-bit ADC.
    const SignalScene one = s.with_shots(1);
    const Profile p1 = simulate_profile(one, expected_profile(one), 3);
    for (double v : p1.values) EXPECT_EQ(v / lsb, std::round(v / lsb));

    // A negative offset clips at 0, where the signal is weakest.
    const SignalScene low = reference_scene().with_detector(
        AnalogDetector{.mV_per_photoelectron = 1.0, .offset_mV = -0.1});
    const ExpectedProfile el = expected_profile(low);
    EXPECT_EQ(el.mean[4095], 0.0);
    EXPECT_GT(el.bins_clipped, 100U);
}

// ---------------------------------------------------------------------------------------
// Simulation

TEST(Signal, SimulationIsReproducibleAndSeedDependent) {
    const SignalScene& s = reference_scene();
    const ExpectedProfile& e = reference_profile();
    const Profile a = simulate_profile(s, e, 2024, 17.0);
    const Profile b = simulate_profile(s, e, 2024, 17.0);
    const Profile c = simulate_profile(s, e, 2025, 17.0);
    ASSERT_EQ(a.values.size(), 4096U);
    std::size_t differ = 0;
    for (std::size_t i = 0; i < a.values.size(); ++i) {
        EXPECT_EQ(std::bit_cast<std::uint64_t>(a.values[i]),
                  std::bit_cast<std::uint64_t>(b.values[i]));
        differ += a.values[i] != c.values[i] ? 1U : 0U;
    }
    EXPECT_GT(differ, 3000U);  // most bins hold several counts: another seed moves them
    EXPECT_EQ(a.kind, DetectorKind::photon_counting);
    EXPECT_EQ(a.shots, 40000U);
    EXPECT_EQ(a.bin_width_m, s.sampling().bin_width_m());
    EXPECT_EQ(a.first_bin_range_m, 0.0);
    EXPECT_EQ(a.stage_position_um, 17.0);
    // Pinned: the generator, the samplers and their order must give these numbers on every
    // platform and in later versions (update them only for an intended change of method).
    double sum = 0.0;
    for (double v : a.values) sum += v;
    EXPECT_EQ(sum, 192794.0);
    EXPECT_EQ(a.values[0], 5.0);
    EXPECT_EQ(a.values[70], 1047.0);
    EXPECT_EQ(a.values[4095], 6.0);
}

// Counts scatter as Poisson about the expected mean: chi-square over the 4096 bins.
TEST(Signal, SimulatedCountsFollowThePoissonLaw) {
    const ExpectedProfile& e = reference_profile();
    const Profile p = simulate_profile(reference_scene(), e, 77);
    double chi2 = 0.0;
    double total = 0.0;
    double expected_total = 0.0;
    for (std::size_t i = 0; i < p.values.size(); ++i) {
        EXPECT_EQ(p.values[i], std::floor(p.values[i]));
        chi2 += (p.values[i] - e.mean[i]) * (p.values[i] - e.mean[i]) / e.variance[i];
        total += p.values[i];
        expected_total += e.mean[i];
    }
    const double dof = static_cast<double>(p.values.size());
    // E chi2 = n; its variance is sum (2 + 1/mu_i): 2n plus the small-mean excess.
    double var = 0.0;
    for (double m : e.mean) var += 2.0 + 1.0 / m;
    EXPECT_LT(std::abs(chi2 - dof), 5.0 * std::sqrt(var)) << chi2;
    EXPECT_LT(std::abs(total - expected_total), 5.0 * std::sqrt(expected_total));
}

// ---------------------------------------------------------------------------------------
// The samplers (random.hpp)

detail::Xoshiro256StarStar rng_for(std::uint64_t seed) {
    detail::SplitMix64 seeder(seed);
    return detail::Xoshiro256StarStar::seeded(seeder);
}

// Sample mean and variance of n Poisson draws against mu: z-scores with the sampling
// standard deviations sqrt(mu/n) and sqrt((mu + 2 mu^2)/n) (the fourth central moment of
// the Poisson law is mu + 3 mu^2).
TEST(Signal, PoissonSamplerMeanAndVariance) {
    struct Case {
        double mu;
        std::size_t n;
    };
    for (const Case c :
         {Case{0.5, 200000}, Case{3.7, 200000}, Case{9.99, 200000}, Case{10.0, 200000},
          Case{30.0, 200000}, Case{1e4, 200000}, Case{1e12, 50000}}) {
        auto rng = rng_for(1000 + static_cast<std::uint64_t>(c.mu));
        double mean = 0.0;
        double m2 = 0.0;
        for (std::size_t i = 0; i < c.n; ++i) {
            const double k = detail::poisson(rng, c.mu);
            ASSERT_EQ(k, std::floor(k));
            ASSERT_GE(k, 0.0);
            const double d = k - mean;  // Welford
            mean += d / static_cast<double>(i + 1);
            m2 += d * (k - mean);
        }
        const double n = static_cast<double>(c.n);
        const double variance = m2 / (n - 1.0);
        const double z_mean = (mean - c.mu) / std::sqrt(c.mu / n);
        const double z_var = (variance - c.mu) / std::sqrt((c.mu + 2.0 * c.mu * c.mu) / n);
        EXPECT_LT(std::abs(z_mean), 5.0) << "mu = " << c.mu << ": mean " << mean;
        EXPECT_LT(std::abs(z_var), 5.0) << "mu = " << c.mu << ": variance " << variance;
    }
    auto rng = rng_for(1);
    EXPECT_EQ(detail::poisson(rng, 0.0), 0.0);
    EXPECT_EQ(detail::poisson(rng, -1.0), 0.0);
    EXPECT_EQ(detail::poisson(rng, kNaN), 0.0);
}

// The whole law, not only two moments: chi-square of the histogram against the exact
// probabilities, cells merged until each expects at least 20 draws. This is what tells an
// exact method from a normal approximation (at mu = 30 a rounded normal gives chi^2 near
// 2300 for 4e5 draws, against a limit of about 70).
TEST(Signal, PoissonSamplerFollowsTheExactLaw) {
    for (double mu : {0.5, 3.7, 9.99, 10.0, 30.0, 1e4}) {
        auto rng = rng_for(77 + static_cast<std::uint64_t>(mu * 100.0));
        constexpr std::size_t kDraws = 400000;
        const double sd = std::sqrt(mu);
        const double lo = std::max(0.0, std::floor(mu - 8.0 * sd - 5.0));
        const std::size_t span = static_cast<std::size_t>(16.0 * sd + 12.0);
        std::vector<double> counts(span + 2, 0.0);  // [0]: below lo, [span + 1]: above
        for (std::size_t i = 0; i < kDraws; ++i) {
            const double k = detail::poisson(rng, mu);
            const double cell = k - lo + 1.0;
            counts[cell < 1.0 ? 0 : std::min(span + 1, static_cast<std::size_t>(cell))] += 1.0;
        }
        const auto pmf = [&](double k) {
            return std::exp(-mu + k * std::log(mu) - std::lgamma(k + 1.0));
        };
        std::vector<double> expect(span + 2, 0.0);
        double inside = 0.0;
        for (std::size_t j = 1; j <= span; ++j) {
            expect[j] = kDraws * pmf(lo + static_cast<double>(j) - 1.0);
            inside += expect[j];
        }
        double below = 0.0;
        for (double k = 0.0; k < lo; k += 1.0) below += kDraws * pmf(k);
        expect[0] = below;
        expect[span + 1] = std::max(0.0, kDraws - inside - below);
        // Merge cells to >= 20 expected.
        double chi2 = 0.0;
        double e_acc = 0.0;
        double o_acc = 0.0;
        int cells = 0;
        for (std::size_t j = 0; j < expect.size(); ++j) {
            e_acc += expect[j];
            o_acc += counts[j];
            if (e_acc >= 20.0 || j + 1 == expect.size()) {
                if (e_acc > 0.0) {
                    chi2 += (o_acc - e_acc) * (o_acc - e_acc) / e_acc;
                    ++cells;
                }
                e_acc = 0.0;
                o_acc = 0.0;
            }
        }
        const double dof = cells - 1.0;
        EXPECT_LT(chi2, dof + 5.0 * std::sqrt(2.0 * dof))
            << "mu = " << mu << ", " << cells << " cells";
    }
}

// The log-probability in PTRS's acceptance test, against the textbook form in long double
// (64-bit mantissa: its own error is ~1e-19 times the 3e13-sized terms at mu = 1e12, hence
// the looser comparison there). In double the textbook form would be off by ~3e-3 at
// mu = 1e12; the statistical tests could not see an error that small.
TEST(Signal, PoissonLogProbabilityIsAccurate) {
    for (double mu : {10.0, 30.0, 1e4, 1e8, 1e12}) {
        const double sd = std::sqrt(mu);
        for (double t : {-6.0, -2.5, -1.0, 0.0, 0.3, 1.0, 4.0, 9.0}) {
            const double k = std::max(0.0, std::floor(mu + t * sd));
            const long double lk = k;
            const long double ref = -static_cast<long double>(mu) +
                                    lk * std::log(static_cast<long double>(mu)) -
                                    std::lgamma(lk + 1.0L);
            const double tol = mu > 1e6 ? 1e-19 * 40.0 * mu : 1e-12;
            EXPECT_NEAR(detail::poisson_detail::log_probability(k, mu), static_cast<double>(ref),
                        tol)
                << "mu = " << mu << ", k = " << k;
        }
    }
    // Small k (the direct branch) and k = 0.
    EXPECT_NEAR(detail::poisson_detail::log_probability(0.0, 12.5), -12.5, 1e-15);
    EXPECT_NEAR(detail::poisson_detail::log_probability(15.0, 12.5),
                -12.5 + 15.0 * std::log(12.5) - std::lgamma(16.0), 1e-13);
    EXPECT_NEAR(detail::poisson_detail::log_probability(16.0, 12.5),
                -12.5 + 16.0 * std::log(12.5) - std::lgamma(17.0), 1e-13);
}

TEST(Signal, NormalSamplerMoments) {
    auto rng = rng_for(31337);
    constexpr std::size_t kDraws = 400000;
    double s1 = 0.0;
    double s2 = 0.0;
    double s4 = 0.0;
    double beyond2 = 0.0;
    for (std::size_t i = 0; i < kDraws; ++i) {
        const double x = detail::standard_normal(rng);
        s1 += x;
        s2 += x * x;
        s4 += x * x * x * x;
        beyond2 += std::abs(x) > 2.0 ? 1.0 : 0.0;
    }
    const double n = static_cast<double>(kDraws);
    EXPECT_LT(std::abs(s1 / n) / std::sqrt(1.0 / n), 5.0);
    EXPECT_LT(std::abs(s2 / n - 1.0) / std::sqrt(2.0 / n), 5.0);
    EXPECT_LT(std::abs(s4 / n - 3.0) / std::sqrt(96.0 / n), 5.0);  // Var x^4 = 105 - 9
    const double p2 = std::erfc(2.0 / std::sqrt(2.0));             // 0.0455
    EXPECT_LT(std::abs(beyond2 / n - p2) / std::sqrt(p2 * (1.0 - p2) / n), 5.0);
}

// Our log (no libm) within 2 ulp of std::log, over 32 binades and the range the samplers use.
TEST(Signal, PortableLogMatchesTheLibraryLog) {
    auto rng = rng_for(4);
    int worst = 0;
    for (int i = 0; i < 200000; ++i) {
        const double x =
            std::ldexp(0.5 + 0.5 * rng.uniform01(), static_cast<int>(rng.next() % 64) - 40);
        const double ours = detail::log_positive(x);
        const double lib = std::log(x);
        const double ulp = std::nextafter(std::abs(lib), 1e300) - std::abs(lib);
        worst = std::max(worst, static_cast<int>(std::abs(ours - lib) / ulp));
        ASSERT_LE(std::abs(ours - lib), 2.0 * ulp) << x;
    }
    EXPECT_EQ(detail::log_positive(1.0), 0.0);
    EXPECT_NEAR(detail::log_positive(5e-324), std::log(5e-324), 1e-12);
    EXPECT_LE(worst, 2);
}

// Pinned first draws of each sampler for one seed (see SimulationIsReproducibleAndSeedDependent).
TEST(Signal, SamplersArePinnedForAFixedSeed) {
    auto rng = rng_for(42);
    EXPECT_EQ(rng.uniform01(), 0x1.5780b2e0c2ecp-4);
    EXPECT_EQ(rng.uniform01(), 0x1.84136619b444ep-2);
    EXPECT_EQ(detail::standard_normal(rng), 0x1.c5e21f7812a4ep-3);
    EXPECT_EQ(detail::standard_normal(rng), 0x1.db514bfac5b4ep-2);
    EXPECT_EQ(detail::poisson(rng, 0.5), 1.0);
    EXPECT_EQ(detail::poisson(rng, 3.7), 4.0);
    EXPECT_EQ(detail::poisson(rng, 30.0), 33.0);
    EXPECT_EQ(detail::poisson(rng, 1e4), 10095.0);
    EXPECT_EQ(detail::poisson(rng, 1e12), 1000000626052.0);
}

}  // namespace
}  // namespace lidar::model
