// The focus estimator: its forward model against direct quadrature, its Fisher
// information against a dense inverse, recovery of s0 from simulated profiles, and the
// verdicts that stop a wrong number from being used.
#include <algorithm>
#include "lidar/model/focus.hpp"

#include <gtest/gtest.h>

#include <boost/math/quadrature/gauss_kronrod.hpp>
#include <cmath>
#include <random>
#include <vector>

#include "focus_model.hpp"
#include "lidar/model/design.hpp"
#include "lidar/model/efficiency.hpp"
#include "lidar/model/signal.hpp"

namespace lidar::model {
namespace {

// Profiles of `scene` with the infinity focus at s0 and the stage at `positions`; noise
// free (the expected values themselves) when seed is 0.
std::vector<Profile> profiles_of(const SignalScene& scene, double s0_um,
                                 const std::vector<double>& positions, int sign,
                                 std::uint64_t seed) {
    std::vector<Profile> out;
    for (std::size_t k = 0; k < positions.size(); ++k) {
        AlignmentValues a = scene.optics().alignment().values();
        a.q_m = sign * (positions[k] - s0_um) * 1e-6;
        const SignalScene sk = scene.with_alignment(a);
        const ExpectedProfile e = expected_profile(sk);
        if (seed == 0) {
            Profile p;
            p.kind = e.kind;
            p.shots = sk.shots();
            p.bin_width_m = sk.sampling().bin_width_m();
            p.first_bin_range_m = sk.sampling().first_bin_range_m();
            p.stage_position_um = positions[k];
            p.values = e.mean;
            out.push_back(std::move(p));
        } else {
            out.push_back(simulate_profile(sk, e, seed + k, positions[k]));
        }
    }
    return out;
}

const std::vector<double> kPositions{-500.0, 500.0, 1500.0, 2500.0};  // s0 = 0: q = -0.5 .. 2.5 mm

TEST(FocusModel, FullCaptureIntervalIsTheExactModels) {
    // Tolerance 1e-9 relative: the exact critical altitudes are bracketed to 1e-12.
    for (const double q : {0.0, 1e-3, 2.24e-3, 4e-3, -1e-3}) {
        const Scene s = Scene::paper_fig6().with_q(q);
        const auto exact = design::exact_critical_altitudes(s);
        double lo = 0.0;
        double hi = 0.0;
        const bool has = detail::aligned_full_capture_interval(s, lo, hi);
        ASSERT_EQ(has, exact.z_full_m.has_value()) << "q = " << q;
        if (!has) continue;
        EXPECT_NEAR(lo, *exact.z_full_m, 1e-9 * lo) << "q = " << q;
        if (exact.z_full_upper_m) {
            EXPECT_NEAR(hi, *exact.z_full_upper_m, 1e-9 * hi) << "q = " << q;
        } else {
            EXPECT_TRUE(std::isinf(hi)) << "q = " << q;
        }
    }
}

TEST(FocusModel, ShapeIsTheGateAverageOfEtaWeightedByInverseSquare) {
    // Against an independent adaptive Gauss-Kronrod integral of the trapezoid kernel.
    // Tolerance 2e-6: the shape is asked for an absolute 1e-7 on eta, the reference for 1e-10.
    const SignalScene scene = SignalScene::reference();
    const FocusInstrument inst = FocusInstrument::of(scene);
    const double dz = scene.sampling().bin_width_m();
    const double L = inst.pulse_length_m;
    std::vector<std::size_t> bins{3, 8, 15, 30, 60, 120, 400, 3000};
    const detail::ShapeModel model(inst, dz, 0.0, bins);
    for (const double q : {0.0, 1.5e-3, -0.8e-3}) {
        std::vector<double> h(bins.size());
        std::uint64_t evals = 0;
        ASSERT_TRUE(model.shape(q, detail::ShapeModel::Rule::gate, 1e-7, h, evals));
        const ExactModel em(inst.optics.with_q(q), ExactOptions{1e-10, true});
        for (std::size_t j = 0; j < bins.size(); ++j) {
            const double r = static_cast<double>(bins[j]) * dz;
            // K(z): box [r, r + dz] convolved with the pulse box [0, L] of unit area.
            const auto kernel = [&](double z) {
                const double lo = std::max(r, z);
                const double hi = std::min(r + dz, z + L);
                return std::max(0.0, hi - lo) / L;
            };
            const double f = inst.optics.receiver().focal_length_m();
            const auto num = [&](double z) {
                return z > f * 1.000001 ? kernel(z) * em.at(z).eta / (z * z) : 0.0;
            };
            const auto den = [&](double z) { return kernel(z) / (z * z); };
            using GK = boost::math::quadrature::gauss_kronrod<double, 61>;
            const double a = std::max(r - L, f * 1.000001);
            const double n = GK::integrate(num, a, r, 15, 1e-12) +
                             GK::integrate(num, r, r - L + dz, 15, 1e-12) +
                             GK::integrate(num, r - L + dz, r + dz, 15, 1e-12);
            const double d = GK::integrate(den, r - L, r, 15, 1e-13) +
                             GK::integrate(den, r, r - L + dz, 15, 1e-13) +
                             GK::integrate(den, r - L + dz, r + dz, 15, 1e-13);
            EXPECT_NEAR(h[j], n / d, 2e-6) << "q = " << q << ", bin " << bins[j];
        }
    }
}

TEST(FocusModel, EffectiveInformationIsTheInverseOfTheFullFisherMatrix) {
    // A small problem (3 profiles, 5 bins) whose full Fisher matrix over (s0, a_1, a_2,
    // G_1..G_5) is inverted densely: [I^-1]_00 must be 1/effective_information to 1e-9.
    const std::size_t K = 3;
    const std::size_t J = 5;
    std::mt19937_64 rng(3);
    std::uniform_real_distribution<double> u(0.2, 1.0);
    std::vector<double> h(K * J), dh(K * J), g(J), a{1.0, 0.8, 1.3}, b{5.0, 6.0, 4.0};
    for (auto& x : h) x = u(rng);
    for (auto& x : dh) x = u(rng) - 0.6;
    for (auto& x : g) x = 100.0 * u(rng);
    std::vector<detail::Response> resp(K);
    resp[1].dead_time_c = 1e-3;
    detail::FisherInputs fi;
    fi.profiles = K;
    fi.bins = J;
    fi.h = h;
    fi.dh_ds = dh;
    fi.g = g;
    fi.a = a;
    fi.b = b;
    fi.response = resp;
    const double info = detail::effective_information_s0(fi);

    const std::size_t P = 1 + (K - 1) + J;
    std::vector<double> M(P * P, 0.0);
    for (std::size_t k = 0; k < K; ++k) {
        for (std::size_t j = 0; j < J; ++j) {
            const std::size_t i = k * J + j;
            const double mu = a[k] * h[i] * g[j] + b[k];
            const double lambda = resp[k].phi(mu);
            const double dphi = resp[k].phi_prime(mu);
            std::vector<double> grad(P, 0.0);
            grad[0] = dphi * a[k] * g[j] * dh[i];
            if (k > 0) grad[k] = dphi * h[i] * g[j];
            grad[K + j] = dphi * a[k] * h[i];
            for (std::size_t p = 0; p < P; ++p) {
                for (std::size_t r = 0; r < P; ++r) M[p * P + r] += grad[p] * grad[r] / lambda;
            }
        }
    }
    // Gauss-Jordan inverse of M, column 0 only.
    std::vector<double> e(P, 0.0);
    e[0] = 1.0;
    for (std::size_t c = 0; c < P; ++c) {
        std::size_t piv = c;
        for (std::size_t r = c + 1; r < P; ++r) {
            if (std::abs(M[r * P + c]) > std::abs(M[piv * P + c])) piv = r;
        }
        for (std::size_t col = 0; col < P; ++col) std::swap(M[c * P + col], M[piv * P + col]);
        std::swap(e[c], e[piv]);
        for (std::size_t r = 0; r < P; ++r) {
            if (r == c) continue;
            const double fac = M[r * P + c] / M[c * P + c];
            for (std::size_t col = 0; col < P; ++col) M[r * P + col] -= fac * M[c * P + col];
            e[r] -= fac * e[c];
        }
    }
    const double var00 = e[0] / M[0];
    EXPECT_NEAR(1.0 / info, var00, 1e-9 * var00);
}

TEST(Focus, NoiseFreeProfilesGiveTheTruth) {
    // The expected counts themselves: any difference between the estimator's model and the
    // simulator's shows up as a bias. Allowed: 0.05 of the bound (a tenth of the issue's
    // bias budget), for the reference scene and a strong aerosol gradient in the window.
    const SignalScene ref = SignalScene::reference();
    const Atmosphere gradient(
        532e-9, 100.0,
        {AerosolLayer{AerosolLayer::Kind::boundary_layer, 0.0, 400.0, 40.0, 5e-4, 40.0},
         AerosolLayer{AerosolLayer::Kind::elevated, 700.0, 900.0, 30.0, 3e-4, 60.0}});
    for (const SignalScene& scene : {ref, ref.with_atmosphere(gradient)}) {
        const double s0 = 321.0;
        std::vector<double> pos;
        for (const double p : kPositions) pos.push_back(p + s0);
        const auto profiles = profiles_of(scene, s0, pos, +1, 0);
        const FocusFit fit = fit_focus(FocusInstrument::of(scene), profiles);
        const std::vector<std::uint64_t> shots(pos.size(), scene.shots());
        const double crb = focus_cramer_rao_um(scene, +1, s0, pos, shots);
        EXPECT_NEAR(fit.s0_um, s0, 0.05 * crb) << "crb " << crb;
        EXPECT_LT(fit.chi2, 1e-3 * fit.dof);  // no noise: the model reproduces the data
        EXPECT_NEAR(fit.crb_sigma_um, crb, 0.05 * crb);
    }
}

TEST(Focus, TheFittedModelsExpectationIsWhatTheFitCompares) {
    // What the web page plots beside the measured profiles: the model at the fit, in the
    // recorded units, bin by bin over the fit window. Noise-free data: the model reproduces
    // them (to the aligned model's own approximation in the nearest bin).
    const SignalScene scene = SignalScene::reference();
    const double s0 = 321.0;
    std::vector<double> pos;
    for (const double p : kPositions) pos.push_back(p + s0);
    {
        const auto profiles = profiles_of(scene, s0, pos, +1, 0);
        const FocusFit fit = fit_focus(FocusInstrument::of(scene), profiles);
        ASSERT_EQ(fit.window_bins.size(), fit.fit_bins);
        ASSERT_GT(fit.fit_bins, 10U);
        EXPECT_TRUE(std::is_sorted(fit.window_bins.begin(), fit.window_bins.end()));
        ASSERT_EQ(fit.profiles.size(), profiles.size());
        for (std::size_t k = 0; k < profiles.size(); ++k) {
            ASSERT_EQ(fit.profiles[k].expected.size(), fit.fit_bins);
            std::vector<double> rel;
            for (std::size_t j = 0; j < fit.fit_bins; ++j) {
                const double y = profiles[k].values[fit.window_bins[j]];
                rel.push_back(std::abs(fit.profiles[k].expected[j] - y) / std::max(y, 1.0));
            }
            std::sort(rel.begin(), rel.end());
            EXPECT_LT(rel[rel.size() / 2], 1e-4) << "profile " << k;
            EXPECT_LT(rel.back(), 0.1) << "profile " << k;
        }
    }
    // Noisy data: the Pearson chi-square of data against these expectations, over the bins
    // the fit's goodness of fit counts (signal of at least 5 counts above the background in
    // every profile), is the fit's own chi2.
    const auto profiles = profiles_of(scene, s0, pos, +1, 7);
    const FocusFit fit = fit_focus(FocusInstrument::of(scene), profiles);
    double chi2 = 0.0;
    for (std::size_t j = 0; j < fit.fit_bins; ++j) {
        bool enough = true;
        double c = 0.0;
        for (std::size_t k = 0; k < profiles.size(); ++k) {
            const double e = fit.profiles[k].expected[j];
            const double y = profiles[k].values[fit.window_bins[j]];
            if (e - fit.profiles[k].background < 5.0) enough = false;
            c += (y - e) * (y - e) / e;
        }
        if (enough) chi2 += c;
    }
    EXPECT_NEAR(chi2, fit.chi2, 0.02 * fit.chi2);
}

TEST(Focus, RecoversS0FromNoisyProfilesWithinItsSigma) {
    const SignalScene scene = SignalScene::reference();
    for (const int sign : {+1, -1}) {
        const double s0 = 5000.0;
        std::vector<double> pos;
        for (const double p : kPositions) pos.push_back(s0 + sign * p);
        const auto profiles = profiles_of(scene, s0, pos, sign, 11);
        const FocusFit fit = fit_focus(FocusInstrument::of(scene, sign), profiles);
        EXPECT_EQ(fit.verdict, FocusVerdict::ok) << fit.reason;
        EXPECT_LT(std::abs(fit.s0_um - s0), 4.0 * fit.sigma_um) << "sign " << sign;
        EXPECT_GT(fit.p_value, 1e-3);
        EXPECT_NEAR(fit.chi2_dof, 1.0, 0.1);
        ASSERT_EQ(fit.profiles.size(), pos.size());
        EXPECT_DOUBLE_EQ(fit.profiles[0].scale, 1.0);
        for (const auto& p : fit.profiles) EXPECT_NEAR(p.scale, 1.0, 0.05);  // equal laser energy
    }
}

TEST(Focus, AnalogProfilesToo) {
    const SignalScene scene = SignalScene::reference()
                                  .with_laser(Laser(532e-9, 30e-3, 10e-9, 20.0))
                                  .with_detector(AnalogDetector{})
                                  .with_shots(1200);
    const double s0 = 0.0;
    const auto profiles = profiles_of(scene, s0, kPositions, +1, 5);
    const FocusFit fit = fit_focus(FocusInstrument::of(scene), profiles);
    EXPECT_EQ(fit.verdict, FocusVerdict::ok) << fit.reason;
    EXPECT_LT(std::abs(fit.s0_um - s0), 4.0 * fit.sigma_um) << "sigma " << fit.sigma_um;
}

TEST(Focus, SaturatedProfilesSaySo) {
    const SignalScene bright =
        SignalScene::reference().with_laser(Laser(532e-9, 200e-6, 10e-9, 4000.0));
    const auto profiles = profiles_of(bright, 0.0, kPositions, +1, 3);
    const FocusFit fit = fit_focus(FocusInstrument::of(bright), profiles);
    EXPECT_EQ(fit.verdict, FocusVerdict::saturated);
    EXPECT_NE(fit.reason.find("linear range"), std::string::npos);
    std::size_t saturated = 0;
    for (const auto& p : fit.profiles) saturated += p.saturated_bins;
    EXPECT_GT(saturated, 0U);
}

TEST(Focus, MisalignedTruthIsFlaggedOrCoveredBySigma) {
    // A decentred fiber: the aligned model either says it does not fit, or its s0 stays
    // within three reported sigma of the truth.
    for (const double dx : {0.1e-3, 0.25e-3, 0.4e-3}) {
        AlignmentValues a;
        a.fiber_dx_m = dx;
        const SignalScene scene = SignalScene::reference().with_alignment(a);
        const auto profiles = profiles_of(scene, 0.0, kPositions, +1, 21);
        const FocusFit fit = fit_focus(FocusInstrument::of(scene), profiles);
        const bool flagged = fit.verdict != FocusVerdict::ok;
        EXPECT_TRUE(flagged || std::abs(fit.s0_um) < 3.0 * fit.sigma_um)
            << "dx " << dx << ": s0 " << fit.s0_um << " sigma " << fit.sigma_um << " verdict "
            << to_string(fit.verdict);
    }
}

TEST(Focus, BackgroundOnlyDataAreNotAnAnswer) {
    const SignalScene dark =
        SignalScene::reference().with_laser(Laser(532e-9, 1e-12, 10e-9, 4000.0));
    const auto profiles = profiles_of(dark, 0.0, kPositions, +1, 9);
    const FocusFit fit = fit_focus(FocusInstrument::of(dark), profiles);
    EXPECT_NE(fit.verdict, FocusVerdict::ok) << "s0 " << fit.s0_um << " sigma " << fit.sigma_um;
}

TEST(Focus, BadInputIsAnErrorThatSaysWhat) {
    const SignalScene scene = SignalScene::reference();
    const FocusInstrument inst = FocusInstrument::of(scene);
    auto profiles = profiles_of(scene, 0.0, {0.0, 1000.0}, +1, 1);
    const auto message = [&](std::vector<Profile> p, const FocusInstrument& i = FocusInstrument::of(
                                                         SignalScene::reference())) {
        try {
            (void)fit_focus(i, p);
        } catch (const FocusInputError& e) {
            return std::string(e.what());
        }
        return std::string("no error");
    };
    EXPECT_NE(message({profiles[0]}).find("at least two profiles"), std::string::npos);
    EXPECT_NE(message({profiles[0], profiles[0]}).find("distinct stage positions"),
              std::string::npos);
    auto shorter = profiles;
    shorter[1].values.resize(2048);
    EXPECT_NE(message(shorter).find("profile 1: bin count"), std::string::npos);
    auto nan = profiles;
    nan[1].values[100] = std::nan("");
    EXPECT_NE(message(nan).find("profile 1: value of bin 100 is not finite"), std::string::npos);
    auto negative = profiles;
    negative[0].values[7] = -1.0;
    EXPECT_NE(message(negative).find("profile 0: value of bin 7 is negative"), std::string::npos);
    auto analog = profiles;
    analog[0].kind = DetectorKind::analog;
    EXPECT_NE(message(analog).find("profile 0: detector kind"), std::string::npos);
    FocusInstrument bad_sign = inst;
    bad_sign.sign = 0;
    EXPECT_NE(message(profiles, bad_sign).find("sign"), std::string::npos);
}

}  // namespace
}  // namespace lidar::model
