// Validation of the focus estimator and the misalignment detector on seeded simulations
// (the acceptance of docs/CALIBRATION.md). Prints its tables in Markdown and exits 1 when a
// criterion fails, so ctest runs it as a test.
//
//   focus_validation [--trials N] [--seed S] [--quick] [--sweep FILE]
//
// Scenes: the reference scene; the same at a tenth of the laser energy (low signal); the
// reference with a strong aerosol gradient inside the fit window (boundary-layer top at
// 400 m with a 40-m edge, an elevated layer at 700-900 m). For each, the stage positions
// are the experiment design's (plan_focus_scan around the true s0, 200 000 shots), so the
// bound the estimator is held to is the one the planner promised.
// Criteria per scene (>= 200 trials; 1000 by default so that the bias criterion is
// decided at 3 sigma of its own sampling error): RMSE <= 1.2 CRB, |bias| <= 0.1 CRB,
// reported sigma covers the truth in 68 +- 5 % of trials, at most 1 % of verdicts other
// than ok (the fit-quality and lateral tests at p < 1e-3 each flag 0.2 % by chance).
// Misaligned truths: among trials whose verdict is ok, the RMS of error/sigma stays below 3.
// Trials run on two threads; every trial has its own seeds, so the tables do not depend on
// the threads (the library itself has none).
// Detector: standardised in-control residuals, measured false-alarm rate at a high
// setting, and detection delays for focus drifts and a lateral decentre.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <thread>
#include <vector>

#include "lidar/model/focus.hpp"
#include "lidar/model/monitor.hpp"
#include "lidar/model/plan.hpp"
#include "lidar/model/signal.hpp"

using namespace lidar::model;

namespace {

struct Args {
    int trials = 1000;
    std::uint64_t seed = 20261213;
    bool quick = false;
    std::string sweep;
    bool estimator = true;  // --part estimator|detector|all
    bool detector = true;
};

Args parse(int argc, char** argv) {
    Args a;
    for (int i = 1; i < argc; ++i) {
        const std::string s = argv[i];
        const auto next = [&]() -> std::string {
            if (i + 1 >= argc) {
                std::fprintf(stderr, "focus_validation: error: %s needs a value\n", s.c_str());
                std::exit(2);
            }
            return argv[++i];
        };
        if (s == "--trials") {
            a.trials = std::atoi(next().c_str());
        } else if (s == "--seed") {
            a.seed = std::strtoull(next().c_str(), nullptr, 10);
        } else if (s == "--quick") {
            a.quick = true;
        } else if (s == "--sweep") {
            a.sweep = next();
        } else if (s == "--part") {
            const std::string part = next();
            a.estimator = part == "all" || part == "estimator";
            a.detector = part == "all" || part == "detector";
            if (!a.estimator && !a.detector) {
                std::fprintf(
                    stderr, "focus_validation: error: --part must be estimator, detector or all\n");
                std::exit(2);
            }
        } else {
            std::fprintf(stderr, "focus_validation: error: unknown option %s\n", s.c_str());
            std::exit(2);
        }
    }
    if (a.trials < 200 && !a.quick) {
        std::fprintf(stderr, "focus_validation: error: --trials must be >= 200 (or --quick)\n");
        std::exit(2);
    }
    return a;
}

// Expected profiles of a truth at the given stage positions.
std::vector<ExpectedProfile> expected_at(const SignalScene& scene, double s0,
                                         const std::vector<double>& pos, int sign,
                                         std::vector<SignalScene>& scenes) {
    std::vector<ExpectedProfile> out;
    scenes.clear();
    for (const double s : pos) {
        AlignmentValues a = scene.optics().alignment().values();
        a.q_m = sign * (s - s0) * 1e-6;
        scenes.push_back(scene.with_alignment(a));
        out.push_back(expected_profile(scenes.back()));
    }
    return out;
}

struct Trials {
    std::vector<double> error;
    std::vector<double> sigma;
    std::vector<FocusVerdict> verdict;
    double seconds = 0.0;
};

// Runs f(0) .. f(n - 1) on up to two threads (the machines have two cores); each index
// owns its own seeds and result slot, so the results do not depend on the threads.
template <class F>
void parallel_for(int n, const F& f) {
    const unsigned threads = std::max(1U, std::min(2U, std::thread::hardware_concurrency()));
    std::vector<std::thread> pool;
    for (unsigned t = 0; t < threads; ++t) {
        pool.emplace_back([&, t] {
            for (int i = static_cast<int>(t); i < n; i += static_cast<int>(threads)) f(i);
        });
    }
    for (auto& th : pool) th.join();
}

Trials run_trials(const SignalScene& scene, const FocusInstrument& inst, double s0,
                  const std::vector<double>& pos, int n, std::uint64_t seed,
                  const FocusOptions& options = {}) {
    std::vector<SignalScene> scenes;
    const auto expected = expected_at(scene, s0, pos, inst.sign, scenes);
    Trials t;
    t.error.resize(static_cast<std::size_t>(n));
    t.sigma.resize(static_cast<std::size_t>(n));
    t.verdict.resize(static_cast<std::size_t>(n));
    std::vector<double> seconds(static_cast<std::size_t>(n));
    parallel_for(n, [&](int i) {
        std::vector<Profile> profiles;
        for (std::size_t k = 0; k < pos.size(); ++k) {
            profiles.push_back(simulate_profile(
                scenes[k], expected[k], seed + static_cast<std::uint64_t>(i) * 64 + k, pos[k]));
        }
        const auto t0 = std::chrono::steady_clock::now();
        const FocusFit fit = fit_focus(inst, profiles, options);
        const auto slot = static_cast<std::size_t>(i);
        seconds[slot] =
            std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        t.error[slot] = fit.s0_um - s0;
        t.sigma[slot] = fit.sigma_um;
        t.verdict[slot] = fit.verdict;
    });
    for (const double x : seconds) t.seconds += x;
    return t;
}

bool g_failed = false;

void check(bool ok, const char* what) {
    if (!ok) {
        g_failed = true;
        std::printf("  FAILED: %s\n", what);
    }
}

struct Summary {
    double rmse, bias, coverage, mean_sigma;
    int not_ok;
};

Summary summarise(const Trials& t) {
    Summary s{0, 0, 0, 0, 0};
    const double n = static_cast<double>(t.error.size());
    for (std::size_t i = 0; i < t.error.size(); ++i) {
        s.rmse += t.error[i] * t.error[i];
        s.bias += t.error[i];
        s.coverage += std::abs(t.error[i]) <= t.sigma[i] ? 1.0 : 0.0;
        s.mean_sigma += t.sigma[i];
        s.not_ok += t.verdict[i] == FocusVerdict::ok ? 0 : 1;
    }
    s.rmse = std::sqrt(s.rmse / n);
    s.bias /= n;
    s.coverage /= n;
    s.mean_sigma /= n;
    return s;
}

}  // namespace

int main(int argc, char** argv) {
    const Args args = parse(argc, argv);
    std::setvbuf(stdout, nullptr, _IOLBF, 0);  // a table row as soon as it is known
    const int sign = +1;
    const double s0 = 1000.0;
    const SignalScene ref = SignalScene::reference();
    const Laser& l = ref.laser();
    const SignalScene low = ref.with_laser(Laser(l.wavelength_m(), 0.1 * l.pulse_energy_J(),
                                                 l.pulse_duration_s(), l.repetition_rate_hz()));
    const SignalScene gradient = ref.with_atmosphere(
        Atmosphere(532e-9, 100.0,
                   {AerosolLayer{AerosolLayer::Kind::boundary_layer, 0.0, 400.0, 40.0, 5e-4, 40.0},
                    AerosolLayer{AerosolLayer::Kind::elevated, 700.0, 900.0, 30.0, 3e-4, 60.0}}));
    struct Named {
        const char* name;
        SignalScene scene;
    };
    const std::vector<Named> scenes{
        {"reference", ref}, {"low signal (1/10)", low}, {"aerosol gradient", gradient}};

    std::vector<double> ref_positions;
    if (args.estimator) {
        std::printf("## Focus estimator: %d seeded trials per scene, true s0 = %.0f um\n\n",
                    args.trials, s0);
        std::printf(
            "| scene | positions (um) | shots each | CRB (um) | RMSE (um) | RMSE/CRB | bias/CRB | "
            "coverage | not ok | ms per fit |\n");
        std::printf("|---|---|---|---|---|---|---|---|---|---|\n");
        for (const auto& [name, scene] : scenes) {
            PlanOptions po;
            po.budget_shots = 200'000;
            po.s0_guess_um = s0;
            po.sign = sign;
            const FocusPlan plan = plan_focus_scan(scene, po);
            if (ref_positions.empty()) ref_positions = plan.positions_um;
            const FocusInstrument inst = FocusInstrument::of(scene, sign);
            const Trials t = run_trials(scene, inst, s0, plan.positions_um, args.trials, args.seed);
            const Summary s = summarise(t);
            const double crb = plan.expected_sigma_um;
            std::string pos;
            for (const double p : plan.positions_um)
                pos +=
                    (pos.empty() ? "" : ", ") + std::to_string(static_cast<long>(std::lround(p)));
            std::printf("| %s | %s | %llu | %.3f | %.3f | %.3f | %+.3f | %.1f %% | %d | %.1f |\n",
                        name, pos.c_str(), static_cast<unsigned long long>(plan.shots[0]), crb,
                        s.rmse, s.rmse / crb, s.bias / crb, 100.0 * s.coverage, s.not_ok,
                        1e3 * t.seconds / args.trials);
            if (!args.quick) {
                check(s.rmse <= 1.2 * crb, "RMSE <= 1.2 CRB");
                check(std::abs(s.bias) <= 0.1 * crb, "|bias| <= 0.1 CRB");
                check(std::abs(s.coverage - 0.68) <= 0.05, "coverage 68 +- 5 %");
                // Two tests at p < 1e-3 each (fit quality, lateral score) flag about 0.2 % of
                // aligned trials by chance; more than 1 % would mean they are not calibrated.
                check(s.not_ok <= args.trials / 100, "at most 1 % of verdicts other than ok");
            }
        }

        // Misaligned truths: flagged, or sigma honest.
        std::printf(
            "\n## Misaligned truth (reference scene, design positions): flagged or covered\n\n");
        std::printf(
            "| truth | trials | flagged | RMS(error/sigma) among ok | worst |error|/sigma among ok "
            "|\n|---|---|---|---|---|\n");
        struct Mis {
            const char* name;
            AlignmentValues a;
        };
        // Lateral fiber offsets and q in um, as the tools give them (docs/GLOSSARY.md).
        std::vector<Mis> mis{{"fiber decentre 100 um", {.fiber_dx_m = 0.1e-3}},
                             {"fiber decentre 200 um", {.fiber_dx_m = 0.2e-3}},
                             {"fiber decentre 400 um", {.fiber_dx_m = 0.4e-3}},
                             {"beam tilt 30 urad", {.tilt_x_rad = 30e-6}},
                             {"beam tilt 100 urad", {.tilt_x_rad = 100e-6}},
                             {"beam offset 5 cm (biaxial)", {.offset_x_m = 0.05}}};
        const int mis_trials = args.quick ? 5 : 40;
        for (const auto& m : mis) {
            const SignalScene scene = ref.with_alignment(m.a);
            const Trials t = run_trials(scene, FocusInstrument::of(scene, sign), s0, ref_positions,
                                        mis_trials, args.seed + 7'000'000);
            int flagged = 0;
            double ss = 0.0;
            double worst = 0.0;
            int ok = 0;
            for (std::size_t i = 0; i < t.error.size(); ++i) {
                if (t.verdict[i] != FocusVerdict::ok) {
                    ++flagged;
                    continue;
                }
                const double r = t.error[i] / t.sigma[i];
                ss += r * r;
                worst = std::max(worst, std::abs(r));
                ++ok;
            }
            const double rms = ok > 0 ? std::sqrt(ss / ok) : 0.0;
            std::printf("| %s | %d | %d | %.2f | %.2f |\n", m.name, mis_trials, flagged, rms,
                        worst);
            if (!args.quick) check(rms < 3.0, "misaligned: reported sigma not 3x too small");
        }
    }
    if (args.detector) {
        // Detector: dither cycles at the maximum-capture operating point.
        const OperatingPoint op =
            operating_point(ref.optics(), s0, sign, TargetRequest{TargetMode::max_capture});
        const std::vector<double> dither_offsets{-300.0, 0.0, 300.0};
        const auto dither_positions = [&](double s_op) {
            std::vector<double> p;
            for (const double d : dither_offsets) p.push_back(s_op + d);
            return p;
        };
        const std::vector<double> dpos = dither_positions(op.stage_position_um);
        const FocusInstrument inst = FocusInstrument::of(ref, sign);
        // Dither fits search around the calibrated s0 (the positions sit at the operating
        // point, 2.3 mm from it, outside the default interval around the positions).
        FocusOptions dither_options;
        dither_options.search_min_um = s0 - 1000.0;
        dither_options.search_max_um = s0 + 1000.0;
        const int in_control = args.quick ? 20 : 200;
        const Trials ic =
            run_trials(ref, inst, s0, dpos, in_control, args.seed + 9'000'000, dither_options);
        double mean = 0.0;
        double var = 0.0;
        double typical = 0.0;
        for (std::size_t i = 0; i < ic.error.size(); ++i) {
            mean += ic.error[i] / ic.sigma[i];
            typical += ic.sigma[i];
        }
        mean /= in_control;
        typical /= in_control;
        for (std::size_t i = 0; i < ic.error.size(); ++i)
            var += std::pow(ic.error[i] / ic.sigma[i] - mean, 2);
        var /= (in_control - 1);
        std::printf(
            "\n## Misalignment detector (dither cycles of 3 x 40 000 shots at q = %.0f um, +-300 "
            "um)\n\n",
            op.q_m * 1e6);
        std::printf(
            "In control, %d cycles: standardised s0 residual mean %.3f, sd %.3f; typical sigma "
            "%.2f um.\n\n",
            in_control, mean, std::sqrt(var), typical);
        if (!args.quick)
            check(std::abs(std::sqrt(var) - 1.0) < 0.15, "in-control residuals have unit sd");

        MonitorOptions mo;
        mo.calibrated_s0_um = s0;
        mo.typical_sigma_um = typical;
        mo.drift_threshold_um = 3.0 * typical;
        mo.cycle_s = 60.0;
        mo.false_alarms_per_hour = 1e-3;
        const MisalignmentMonitor stated(mo);
        std::printf(
            "Settings: drift threshold %.1f um (3 typical sigma), cycle %.0f s, requested false "
            "alarms %.0e per hour:"
            " h = %.2f, stated false-alarm probability per hour %.2e.\n\n",
            mo.drift_threshold_um, mo.cycle_s, mo.false_alarms_per_hour, stated.drift_threshold_h(),
            stated.false_alarm_probability_per_hour());

        // Measured false-alarm rate at a setting high enough to observe alarms.
        MonitorOptions hot = mo;
        hot.false_alarms_per_hour = 2.0;
        const int fa_runs = args.quick ? 2 : 30;
        std::vector<SignalScene> dscenes;
        const auto dexpected = expected_at(ref, s0, dpos, sign, dscenes);
        // One dither cycle's fit; run r, cycle c draw their own seeds.
        const auto cycle_fit = [&](const std::vector<ExpectedProfile>& e,
                                   const std::vector<SignalScene>& sc, const std::vector<double>& p,
                                   const FocusInstrument& in, std::uint64_t stream, int r, int c) {
            std::vector<Profile> profiles;
            const std::uint64_t base = args.seed + stream +
                                       static_cast<std::uint64_t>(r) * 1'000'000 +
                                       static_cast<std::uint64_t>(c) * 16;
            for (std::size_t k = 0; k < p.size(); ++k)
                profiles.push_back(simulate_profile(sc[k], e[k], base + k, p[k]));
            return fit_focus(in, profiles, dither_options);
        };
        std::vector<double> run_cycles(static_cast<std::size_t>(fa_runs), 0.0);
        parallel_for(fa_runs, [&](int r) {
            MisalignmentMonitor m(hot);
            for (int c = 0; c < 10'000; ++c) {
                run_cycles[static_cast<std::size_t>(r)] += 1.0;
                (void)m.update(cycle_fit(dexpected, dscenes, dpos, inst, 11'000'000'000ULL, r, c),
                               c * hot.cycle_s);
                if (m.focus_drift_alarm()) break;
            }
        });
        double cycles = 0.0;
        for (const double x : run_cycles) cycles += x;
        const double hours = cycles * hot.cycle_s / 3600.0;
        std::printf("| detector | setting | stated | measured |\n|---|---|---|---|\n");
        std::printf(
            "| focus drift, false alarms per hour | %.1f per hour requested | %.2f | %.2f (%d "
            "alarms in %.1f h) |\n",
            hot.false_alarms_per_hour,
            -std::log(1.0 - MisalignmentMonitor(hot).false_alarm_probability_per_hour()),
            fa_runs / hours, fa_runs, hours);

        // Detection delays: a step drift of s0 (the truth moves; the monitor's s0_cal stays).
        const int delay_runs = args.quick ? 2 : 25;
        for (const double drift :
             {mo.drift_threshold_um, 2.0 * mo.drift_threshold_um, 4.0 * mo.drift_threshold_um}) {
            std::vector<SignalScene> sc;
            const auto e = expected_at(ref, s0 + drift, dpos, sign, sc);
            std::vector<double> delays(static_cast<std::size_t>(delay_runs), 0.0);
            parallel_for(delay_runs, [&](int r) {
                MisalignmentMonitor m(mo);
                for (int c = 0; c < 500; ++c) {
                    (void)m.update(cycle_fit(e, sc, dpos, inst, 12'000'000'000ULL, r, c),
                                   c * mo.cycle_s);
                    if (m.focus_drift_alarm() || c == 499) {
                        delays[static_cast<std::size_t>(r)] = (c + 1) * mo.cycle_s;
                        break;
                    }
                }
            });
            double delay = 0.0;
            for (const double x : delays) delay += x;
            delay /= delay_runs;
            std::printf(
                "| focus drift %.1f um, detection delay | 1e-3 per hour | %.0f s | %.0f s (%d "
                "runs) |\n",
                drift, stated.detection_delay_s(drift), delay, delay_runs);
            if (!args.quick)
                check(delay <= 2.0 * stated.detection_delay_s(drift) + mo.cycle_s,
                      "drift delay near the stated one");
        }
        // Lateral: a fiber decentre appears at the operating point.
        for (const double dx : {0.1e-3, 0.2e-3}) {
            const SignalScene mis_scene = ref.with_alignment({.fiber_dx_m = dx});
            std::vector<SignalScene> sc;
            const auto e = expected_at(mis_scene, s0, dpos, sign, sc);
            std::vector<double> delays(static_cast<std::size_t>(delay_runs), -1.0);
            parallel_for(delay_runs, [&](int r) {
                MisalignmentMonitor m(mo);
                for (int c = 0; c < 200; ++c) {
                    (void)m.update(cycle_fit(e, sc, dpos, inst, 13'000'000'000ULL, r, c),
                                   c * mo.cycle_s);
                    if (m.lateral_alarm() || m.focus_drift_alarm()) {
                        delays[static_cast<std::size_t>(r)] = (c + 1) * mo.cycle_s;
                        break;
                    }
                }
            });
            double delay = 0.0;
            int detected = 0;
            for (const double x : delays) {
                if (x < 0.0) continue;
                delay += x;
                ++detected;
            }
            std::printf(
                "| fiber decentre %.0f um, detection delay | 1e-3 per hour | - | %s (%d of %d runs "
                "within 200 cycles) |\n",
                dx * 1e6,
                detected > 0 ? (std::to_string(static_cast<long>(delay / detected)) + " s").c_str()
                             : "none",
                detected, delay_runs);
        }
    }
    if (ref_positions.empty()) {
        PlanOptions po;
        po.budget_shots = 200'000;
        po.s0_guess_um = s0;
        ref_positions = plan_focus_scan(ref, po).positions_um;
    }
    if (!args.sweep.empty()) {
        // Uncertainty against instrument time: RMSE of 200 trials against the bound.
        std::FILE* f = std::fopen(args.sweep.c_str(), "w");
        if (f == nullptr) {
            std::fprintf(stderr, "focus_validation: error: --sweep: cannot write %s\n",
                         args.sweep.c_str());
            return 2;
        }
        std::fprintf(f, "shots_per_position,instrument_time_s,crb_um,rmse_um,mean_sigma_um\n");
        for (const std::uint64_t shots : {2'500ULL, 10'000ULL, 40'000ULL, 160'000ULL, 640'000ULL}) {
            const SignalScene sc = ref.with_shots(shots);
            const std::vector<std::uint64_t> sh(ref_positions.size(), shots);
            const double crb = focus_cramer_rao_um(sc, sign, s0, ref_positions, sh);
            const Trials t = run_trials(sc, FocusInstrument::of(sc, sign), s0, ref_positions,
                                        args.quick ? 20 : 200, args.seed + 13'000'000 + shots);
            const Summary s = summarise(t);
            std::fprintf(f, "%llu,%.1f,%.6g,%.6g,%.6g\n", static_cast<unsigned long long>(shots),
                         static_cast<double>(shots * ref_positions.size()) /
                             ref.laser().repetition_rate_hz(),
                         crb, s.rmse, s.mean_sigma);
        }
        std::fclose(f);
    }
    std::printf("\n%s\n", g_failed ? "RESULT: FAILED" : "RESULT: all criteria hold");
    return g_failed ? 1 : 0;
}
