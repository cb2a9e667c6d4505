// Validation of lateral alignment (focus.align's model side, docs/CALIBRATION.md "Lateral
// alignment") on seeded simulations over truths the fit never saw. Prints Markdown tables
// and exits 1 when a criterion fails, so ctest runs it as a test.
//
//   align_validation [--trials N] [--seed S] [--figure FILE]
//
// Part 1, the lateral fit against its bound: one truth (decentre (200, -100) um), the
// planned cross at 200 000 shots, N seeded noise draws: RMSE of e_0 in x and y within 1.2
// times the Cramer-Rao bound (the fit's sigma on the noise-free expectation), and the CPU
// time of one fit of 5 and of 9 profiles x 4096 bins (median; <= 200 ms).
// Part 2, the alignment loop: random truths (decentres 0.05 to 0.5 mm in random directions,
// beam tilts 20 to 200 urad, and both together, among them a pair that cancels in the far
// field) at two shot budgets per lateral scan. Each trial runs what focus.align runs: plan
// the cross around the actuator's position, simulate the five profiles at the truth,
// fit, stop when |e| <= max(20 um, 2 sigma), else move to the fitted centre (a focus
// calibration follows in the daemon: here the next scan takes the lateral fit's s0 with a
// 5-um prior) and scan again, at most 3 scans; then the focus calibration at the aligned
// position (the planner's design, fit_focus). Criteria: the true residual offset <= 20 um
// in >= 95 % of trials; that calibration's s0 within 3 sigma of the truth with verdict ok
// (at most one miss: 0.27 % each by chance); the instrument time of the default receiver's
// alignment (200 000 shots) <= 5 minutes.
// The profiles come from the signal simulator (expected_profile, then Poisson draws); the
// fit models the receiver as decentred, whatever the truth's mix of decentre and tilt.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <fstream>
#include <string>
#include <thread>
#include <vector>

#include "lidar/model/focus.hpp"
#include "lidar/model/lateral.hpp"
#include "lidar/model/plan.hpp"
#include "lidar/model/signal.hpp"

using namespace lidar::model;

namespace {

constexpr double kS0 = 1200.0;
constexpr double kLimit = 20.0;
constexpr int kMaxRounds = 3;
constexpr double kFocusCalibrationShots = 200'000;  // the daemon's focus calibration

struct Args {
    int trials = 24;
    std::uint64_t seed = 20261218;
    std::string figure;
};

Args parse(int argc, char** argv) {
    Args a;
    for (int i = 1; i < argc; ++i) {
        const std::string s = argv[i];
        const auto next = [&]() -> std::string {
            if (i + 1 >= argc) {
                std::fprintf(stderr, "align_validation: error: %s needs a value\n", s.c_str());
                std::exit(2);
            }
            return argv[++i];
        };
        if (s == "--trials") {
            a.trials = std::atoi(next().c_str());
        } else if (s == "--seed") {
            a.seed = std::strtoull(next().c_str(), nullptr, 10);
        } else if (s == "--figure") {
            a.figure = next();
        } else {
            std::fprintf(stderr, "align_validation: error: unknown option %s\n", s.c_str());
            std::exit(2);
        }
    }
    if (a.trials < 10) {
        std::fprintf(stderr, "align_validation: error: --trials must be >= 10\n");
        std::exit(2);
    }
    return a;
}

// A reproducible uniform in [0, 1) from (seed, stream, index): splitmix64.
double uniform(std::uint64_t seed, std::uint64_t stream, std::uint64_t i) {
    std::uint64_t z = seed + 0x9E3779B97F4A7C15ULL * (stream * 1'000'003ULL + i + 1);
    z = (z ^ (z >> 30U)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27U)) * 0x94D049BB133111EBULL;
    z ^= z >> 31U;
    return static_cast<double>(z >> 11U) * 0x1.0p-53;
}

struct Truth {
    const char* kind;
    AlignmentValues a;  // q ignored
};

// The truth's decentre-equivalent offset with the fiber stage at p (um), at fiber plane w.
std::pair<double, double> offset_um(const Truth& t, LateralPosition p, double w) {
    return {1e6 * (t.a.fiber_dx_m + t.a.tilt_x_rad * w) + p.x,
            1e6 * (t.a.fiber_dy_m + t.a.tilt_y_rad * w) + p.y};
}

std::vector<Profile> simulate(const SignalScene& scene, const Truth& t, double z_um,
                              const std::vector<LateralPosition>& pos,
                              const std::vector<std::uint64_t>& shots, std::uint64_t seed) {
    std::vector<Profile> out;
    for (std::size_t k = 0; k < pos.size(); ++k) {
        AlignmentValues a = t.a;
        a.q_m = (z_um - kS0) * 1e-6;
        a.fiber_dx_m += pos[k].x * 1e-6;
        a.fiber_dy_m += pos[k].y * 1e-6;
        const SignalScene s = scene.with_alignment(a).with_shots(shots[k]);
        out.push_back(simulate_profile(s, expected_profile(s), seed + k, z_um));
    }
    return out;
}

double cpu_seconds() {
    timespec ts{};
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

double median(std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return v.empty() ? 0.0 : v[v.size() / 2];
}

LateralOptions options(double s0_guess) {
    LateralOptions o;
    o.s0_guess_um = s0_guess;
    o.s0_prior_sigma_um = 5.0;
    return o;
}

// Part 1. Returns false when a criterion fails.
bool fit_against_bound(const Args& args, const SignalScene& scene, const LateralPlan& plan) {
    const FocusInstrument inst = FocusInstrument::of(scene);
    const Truth t{"decentre", AlignmentValues{.fiber_dx_m = 200e-6, .fiber_dy_m = -100e-6}};
    std::vector<ExpectedProfile> expected;
    std::vector<Profile> asimov;
    for (std::size_t k = 0; k < plan.positions.size(); ++k) {
        AlignmentValues a = t.a;
        a.q_m = (plan.z_um - kS0) * 1e-6;
        a.fiber_dx_m += plan.positions[k].x * 1e-6;
        a.fiber_dy_m += plan.positions[k].y * 1e-6;
        const SignalScene s = scene.with_alignment(a).with_shots(plan.shots[k]);
        expected.push_back(expected_profile(s));
        Profile p = simulate_profile(s, expected.back(), 1, plan.z_um);
        p.values = expected.back().mean;  // the noise-free expectation
        asimov.push_back(std::move(p));
    }
    const LateralFit bound = fit_lateral(inst, LateralActuator::fiber_stage, asimov,
                                         plan.positions, options(kS0));
    std::vector<double> ex(static_cast<std::size_t>(args.trials));
    std::vector<double> ey(ex.size());
    std::vector<double> ms(ex.size());
    std::atomic<int> next{0};
    const auto worker = [&] {
        for (int i = next++; i < args.trials; i = next++) {
            std::vector<Profile> prof;
            for (std::size_t k = 0; k < expected.size(); ++k) {
                AlignmentValues a = t.a;
                a.q_m = (plan.z_um - kS0) * 1e-6;
                a.fiber_dx_m += plan.positions[k].x * 1e-6;
                a.fiber_dy_m += plan.positions[k].y * 1e-6;
                const SignalScene s = scene.with_alignment(a).with_shots(plan.shots[k]);
                prof.push_back(simulate_profile(s, expected[k],
                                                args.seed + 1000 * static_cast<std::uint64_t>(i) + k,
                                                plan.z_um));
            }
            const double c0 = cpu_seconds();
            const LateralFit f = fit_lateral(inst, LateralActuator::fiber_stage, prof,
                                             plan.positions, options(kS0));
            ms[static_cast<std::size_t>(i)] = 1e3 * (cpu_seconds() - c0);
            ex[static_cast<std::size_t>(i)] = f.offset_x_um - 200.0;
            ey[static_cast<std::size_t>(i)] = f.offset_y_um + 100.0;
        }
    };
    std::thread a(worker);
    std::thread b(worker);
    a.join();
    b.join();
    const auto rmse = [](const std::vector<double>& v) {
        double s = 0.0;
        for (const double x : v) s += x * x;
        return std::sqrt(s / static_cast<double>(v.size()));
    };
    const double rx = rmse(ex) / bound.sigma_x_um;
    const double ry = rmse(ey) / bound.sigma_y_um;

    // Nine profiles: the cross and its diagonals, one fit timed.
    std::vector<LateralPosition> nine = plan.positions;
    const double d = plan.positions[1].x / std::sqrt(2.0);
    for (const auto& p : {LateralPosition{d, d}, LateralPosition{-d, d}, LateralPosition{d, -d},
                          LateralPosition{-d, -d}})
        nine.push_back(p);
    const std::vector<std::uint64_t> nine_shots(9, plan.shots[0] * 5 / 9);
    const auto prof9 = simulate(scene, t, plan.z_um, nine, nine_shots, args.seed + 7);
    std::vector<double> ms9;
    for (int i = 0; i < 3; ++i) {
        const double c0 = cpu_seconds();
        (void)fit_lateral(inst, LateralActuator::fiber_stage, prof9, nine, options(kS0));
        ms9.push_back(1e3 * (cpu_seconds() - c0));
    }
    const double t5 = median(ms);
    const double t9 = median(ms9);
    std::printf("## Lateral fit against its bound: %d seeded trials, decentre (200, -100) um\n\n",
                args.trials);
    std::printf("| axis | CRB (um) | RMSE (um) | RMSE/CRB |\n|---|---|---|---|\n");
    std::printf("| x | %.3f | %.3f | %.3f |\n", bound.sigma_x_um, rmse(ex), rx);
    std::printf("| y | %.3f | %.3f | %.3f |\n\n", bound.sigma_y_um, rmse(ey), ry);
    std::printf("Cross of %.0f um at z = s0 + %.0f um, %llu shots per position. CPU time of one "
                "fit (median): 5 profiles %.0f ms, 9 profiles %.0f ms (x 4096 bins).\n\n",
                plan.step_um, plan.z_um - kS0, static_cast<unsigned long long>(plan.shots[0]), t5,
                t9);
    bool ok = true;
    if (!(rx <= 1.2 && ry <= 1.2)) {
        std::printf("FAIL: RMSE/CRB above 1.2\n");
        ok = false;
    }
    if (!(t5 <= 200.0 && t9 <= 200.0)) {
        // Noted, not failed: a shared machine's CPU time varies (docs/BENCHMARKS.md has the
        // benchmark's medians).
        std::printf("NOTE: a fit took more than 200 ms of CPU on this machine\n");
    }
    return ok;
}

struct TrialResult {
    double start_um = 0.0;
    double residual_um = 0.0;
    int rounds = 0;
    double instrument_s = 0.0;
    double cpu_s = 0.0;
    bool within = false;
    // The focus calibration after the alignment: its error in its sigmas, and its verdict.
    double s0_error_sigmas = 0.0;
    bool s0_ok = false;
};

// The focus calibration's design for the reference scene around a guess 3 um off.
FocusPlan focus_design(const SignalScene& scene) {
    PlanOptions po;
    po.budget_shots = static_cast<std::uint64_t>(kFocusCalibrationShots);
    po.s0_guess_um = kS0 + 3.0;
    return plan_focus_scan(scene, po);
}

TrialResult align_trial(const SignalScene& scene, const Truth& t, std::uint64_t budget,
                        std::uint64_t seed, const FocusPlan& design) {
    TrialResult r;
    const FocusInstrument inst = FocusInstrument::of(scene);
    LateralPosition at{0.0, 0.0};  // the fiber stage
    double s0 = kS0 + 3.0;         // a previous calibration's, 3 um off
    const double rate = scene.laser().repetition_rate_hz();
    const double c0 = cpu_seconds();
    const double w0 = 1.0;
    const auto [sx, sy] = offset_um(t, at, w0);
    r.start_um = std::hypot(sx, sy);
    for (int round = 0; round < kMaxRounds; ++round) {
        LateralPlanOptions po;
        po.budget_shots = budget;
        po.s0_um = s0;
        po.s0_sigma_um = 5.0;
        po.centre = at;
        po.x_min = po.y_min = -1479.0;
        po.x_max = po.y_max = 1499.0;
        const LateralPlan plan = plan_lateral_scan(scene, LateralActuator::fiber_stage, po);
        const auto prof = simulate(scene, t, plan.z_um, plan.positions, plan.shots,
                                   seed + 100 * static_cast<std::uint64_t>(round));
        r.instrument_s += static_cast<double>(budget) / rate;
        ++r.rounds;
        const LateralFit f = fit_lateral(inst, LateralActuator::fiber_stage, prof, plan.positions,
                                         options(s0));
        const double ex = f.offset_x_um + at.x;
        const double ey = f.offset_y_um + at.y;
        const double measured = std::hypot(ex, ey);
        if (f.verdict != LateralVerdict::ok) break;
        if (measured <= std::max(kLimit, 2.0 * f.offset_sigma_um)) break;
        if (round + 1 == kMaxRounds) break;
        at = {std::clamp(f.centre.x, -1479.0, 1499.0), std::clamp(f.centre.y, -1479.0, 1499.0)};
        s0 = f.s0_um;
        r.instrument_s += kFocusCalibrationShots / rate;  // the focus calibration that follows
    }
    r.cpu_s = cpu_seconds() - c0;
    const double w = 1.0 + 2e-3;  // the scan's fiber plane (q ~ 2 mm)
    const auto [fx, fy] = offset_um(t, at, w);
    r.residual_um = std::hypot(fx, fy);
    r.within = r.residual_um <= kLimit;
    // The focus calibration that the daemon runs at the aligned position: its s0 against
    // the truth, as the focus validation holds it.
    std::vector<Profile> zscan;
    for (std::size_t k = 0; k < design.positions_um.size(); ++k) {
        AlignmentValues a = t.a;
        a.q_m = (design.positions_um[k] - kS0) * 1e-6;
        a.fiber_dx_m += at.x * 1e-6;
        a.fiber_dy_m += at.y * 1e-6;
        const SignalScene s = scene.with_alignment(a).with_shots(design.shots[k]);
        zscan.push_back(simulate_profile(s, expected_profile(s), seed + 900 + k,
                                         design.positions_um[k]));
    }
    const FocusFit ff = fit_focus(inst, zscan);
    r.s0_ok = ff.verdict == FocusVerdict::ok;
    r.s0_error_sigmas = ff.sigma_um > 0.0 ? (ff.s0_um - kS0) / ff.sigma_um : 1e9;
    return r;
}

std::vector<Truth> truths(const Args& args, int n) {
    std::vector<Truth> out;
    for (int i = 0; i < n; ++i) {
        const auto u = [&](int j) { return uniform(args.seed, static_cast<std::uint64_t>(i), static_cast<std::uint64_t>(j)); };
        const double phi = 2.0 * M_PI * u(0);
        const double psi = 2.0 * M_PI * u(1);
        const double d = 50e-6 + 450e-6 * u(2);
        const double a = 20e-6 + 180e-6 * u(3);
        Truth t{"", {}};
        switch (i % 4) {
            case 0:
            case 1:
                t.kind = "decentre";
                t.a.fiber_dx_m = d * std::cos(phi);
                t.a.fiber_dy_m = d * std::sin(phi);
                break;
            case 2:
                t.kind = "tilt";
                t.a.tilt_x_rad = a * std::cos(psi);
                t.a.tilt_y_rad = a * std::sin(psi);
                break;
            default:
                t.kind = "both";
                t.a.fiber_dx_m = d * std::cos(phi);
                t.a.fiber_dy_m = d * std::sin(phi);
                t.a.tilt_x_rad = a * std::cos(psi);
                t.a.tilt_y_rad = a * std::sin(psi);
                break;
        }
        out.push_back(t);
    }
    // Decentre and tilt that cancel in the far field: the image already on the fiber.
    out.push_back(Truth{"cancelling", AlignmentValues{.fiber_dx_m = -150e-6 * 1.002,
                                                      .fiber_dy_m = 80e-6 * 1.002,
                                                      .tilt_x_rad = 150e-6,
                                                      .tilt_y_rad = -80e-6}});
    return out;
}

bool alignment_loop(const Args& args, const SignalScene& scene) {
    const int n = std::max(8, args.trials / 2);
    const std::vector<Truth> ts = truths(args, n);
    bool ok = true;
    std::printf("## Alignment loop: %zu truths per budget (decentres 0.05-0.5 mm, tilts 20-200 "
                "urad, both, one cancelling pair), limit %.0f um, at most %d scans\n\n",
                ts.size(), kLimit, kMaxRounds);
    const FocusPlan design = focus_design(scene);
    std::printf("| shots per scan | within 20 um | residual median (um) | residual max (um) | "
                "scans (mean) | instrument time median (s) | max (s) | CPU per alignment (s) | "
                "s0 after: within 3 sigma, ok | max abs(s0 error)/sigma |\n");
    std::printf("|---|---|---|---|---|---|---|---|---|---|\n");
    for (const std::uint64_t budget : {100'000ULL, 200'000ULL}) {
        std::vector<TrialResult> res(ts.size());
        std::atomic<std::size_t> next{0};
        const auto worker = [&] {
            for (std::size_t i = next++; i < ts.size(); i = next++)
                res[i] = align_trial(scene, ts[i], budget, args.seed + 7919 * i + budget, design);
        };
        std::thread a(worker);
        std::thread b(worker);
        a.join();
        b.join();
        std::vector<double> resid;
        std::vector<double> inst;
        std::vector<double> cpu;
        double scans = 0.0;
        int within = 0;
        int s0_within = 0;
        double s0_worst = 0.0;
        for (std::size_t i = 0; i < res.size(); ++i) {
            s0_within += res[i].s0_ok && std::abs(res[i].s0_error_sigmas) <= 3.0 ? 1 : 0;
            s0_worst = std::max(s0_worst, std::abs(res[i].s0_error_sigmas));
            resid.push_back(res[i].residual_um);
            inst.push_back(res[i].instrument_s);
            cpu.push_back(res[i].cpu_s);
            scans += res[i].rounds;
            within += res[i].within ? 1 : 0;
            if (!res[i].within) {
                std::fprintf(stderr, "trial %zu (%s): start %.1f um, residual %.1f um after %d scans\n",
                             i, ts[i].kind, res[i].start_um, res[i].residual_um, res[i].rounds);
            }
        }
        const double frac = static_cast<double>(within) / static_cast<double>(res.size());
        std::printf("| %llu | %d of %zu (%.0f %%) | %.2f | %.2f | %.2f | %.0f | %.0f | %.1f | %d of %zu | %.2f |\n",
                    static_cast<unsigned long long>(budget), within, res.size(), 100.0 * frac,
                    median(resid), *std::max_element(resid.begin(), resid.end()),
                    scans / static_cast<double>(res.size()), median(inst),
                    *std::max_element(inst.begin(), inst.end()), median(cpu), s0_within,
                    res.size(), s0_worst);
        // At 3 sigma a miss has a chance of 0.27 %: one in the table is chance, two are not.
        if (s0_within + 1 < static_cast<int>(res.size())) {
            std::printf("FAIL: more than one focus calibration after alignment is off by over 3 sigma "
                        "or not ok\n");
            ok = false;
        }
        if (frac < 0.95) {
            std::printf("FAIL: fewer than 95 %% of the trials end within %.0f um\n", kLimit);
            ok = false;
        }
        if (budget == 200'000 && *std::max_element(inst.begin(), inst.end()) > 300.0) {
            std::printf("FAIL: an alignment at the default budget took over 5 minutes\n");
            ok = false;
        }
    }
    std::printf("\n");
    return ok;
}

// Capture against lateral position: the near-range signal (150-600 m) of an x scan through
// a decentred fiber, data and the model at the fitted offset, for docs/CALIBRATION.md.
void figure(const Args& args, const SignalScene& scene, const LateralPlan& plan) {
    const Truth t{"decentre", AlignmentValues{.fiber_dx_m = 200e-6, .fiber_dy_m = -100e-6}};
    const auto prof = simulate(scene, t, plan.z_um, plan.positions, plan.shots, args.seed + 3);
    const LateralFit f = fit_lateral(FocusInstrument::of(scene), LateralActuator::fiber_stage,
                                     prof, plan.positions, options(kS0));
    std::ofstream out(args.figure);
    out << "# x_um data model (near-range net counts 150-600 m, relative to the largest model "
           "value); fitted offset "
        << f.offset_x_um << " " << f.offset_y_um << "\n";
    const Sampling& smp = scene.sampling();
    const auto near = [&](const std::vector<double>& v, double bg) {
        double s = 0.0;
        for (std::size_t i = 0; i < v.size(); ++i) {
            const double r = smp.bin_start_m(i);
            if (r >= 150.0 && r < 600.0) s += v[i] - bg;
        }
        return s;
    };
    std::vector<std::array<double, 3>> rows;
    double top = 0.0;
    for (int i = -12; i <= 12; ++i) {
        const double x = 50.0 * i;
        const auto at = [&](double dx, double dy) {
            AlignmentValues a{.q_m = (plan.z_um - kS0) * 1e-6, .fiber_dx_m = dx, .fiber_dy_m = dy};
            return scene.with_alignment(a).with_shots(plan.shots[0]);
        };
        const SignalScene model_s = at(f.offset_x_um * 1e-6 + x * 1e-6, f.offset_y_um * 1e-6);
        const ExpectedProfile me = expected_profile(model_s);
        const double bg = me.mean.back();
        const double m = near(me.mean, bg);
        double d = std::nan("");
        if (i % 3 == 0) {  // data every 150 um
            const SignalScene truth_s = at(t.a.fiber_dx_m + x * 1e-6, t.a.fiber_dy_m);
            const Profile p = simulate_profile(truth_s, expected_profile(truth_s),
                                               args.seed + 50 + static_cast<std::uint64_t>(i + 12),
                                               plan.z_um);
            d = near(p.values, bg);
        }
        rows.push_back({x, d, m});
        top = std::max(top, m);
    }
    for (const auto& r : rows) {
        out << r[0] << " " << (std::isnan(r[1]) ? std::string("nan") : std::to_string(r[1] / top))
            << " " << r[2] / top << "\n";
    }
    std::printf("figure data: %s\n\n", args.figure.c_str());
}

}  // namespace

int main(int argc, char** argv) {
    const Args args = parse(argc, argv);
    std::setvbuf(stdout, nullptr, _IOLBF, 0);
    const SignalScene scene = SignalScene::reference();
    LateralPlanOptions po;
    po.budget_shots = 200'000;
    po.s0_um = kS0;
    po.s0_sigma_um = 5.0;
    const LateralPlan plan = plan_lateral_scan(scene, LateralActuator::fiber_stage, po);
    bool ok = fit_against_bound(args, scene, plan);
    ok = alignment_loop(args, scene) && ok;
    if (!args.figure.empty()) figure(args, scene, plan);
    std::printf("%s\n", ok ? "PASS" : "FAIL");
    return ok ? 0 : 1;
}
