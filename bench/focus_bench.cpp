// Speed of the focus-calibration path (docs/BENCHMARKS.md): one fit of five 4096-bin
// profiles of the reference scene, the expected profile the simulated digitizer computes
// per position, the experiment design and one Cramer-Rao bound.
#include <benchmark/benchmark.h>

#include <vector>

#include "lidar/model/focus.hpp"
#include "lidar/model/lateral.hpp"
#include "lidar/model/plan.hpp"
#include "lidar/model/signal.hpp"

namespace {

using namespace lidar::model;

const std::vector<double> kPositions{-500.0, 250.0, 1000.0, 1750.0, 2500.0};  // s0 = 0
// plan_focus_scan's design for the reference scene and 200 000 shots (docs/CALIBRATION.md):
// the extreme offsets blur the far field, so more bins need the exact model.
const std::vector<double> kPlanPositions{-2000.0, -1500.0, 250.0, 1750.0, 4000.0};

std::vector<Profile> reference_profiles(const SignalScene& scene,
                                        const std::vector<double>& positions) {
    std::vector<Profile> out;
    for (std::size_t k = 0; k < positions.size(); ++k) {
        const SignalScene sk = scene.with_q(positions[k] * 1e-6);
        out.push_back(simulate_profile(sk, expected_profile(sk), 100 + k, positions[k]));
    }
    return out;
}

void BM_FitFocus5x4096(benchmark::State& state) {
    const SignalScene scene = SignalScene::reference();
    const auto profiles =
        reference_profiles(scene, state.range(0) == 0 ? kPositions : kPlanPositions);
    const FocusInstrument inst = FocusInstrument::of(scene);
    FocusFit fit;
    for (auto _ : state) {
        fit = fit_focus(inst, profiles);
        benchmark::DoNotOptimize(fit);
    }
    state.counters["s0_um"] = fit.s0_um;
    state.counters["sigma_um"] = fit.sigma_um;
    state.counters["objective_evaluations"] = static_cast<double>(fit.objective_evaluations);
    state.counters["eta_evaluations"] = static_cast<double>(fit.eta_evaluations);
}
BENCHMARK(BM_FitFocus5x4096)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

// One lateral fit (fit_lateral) of 5 or 9 profiles x 4096 bins: a cross (and its diagonals)
// of 400 um around a fiber decentred by (200, -100) um, at z = s0 + 2 mm, 40 000 shots each.
void BM_FitLateral(benchmark::State& state) {
    const SignalScene scene = SignalScene::reference();
    std::vector<LateralPosition> pos{{0, 0}, {400, 0}, {-400, 0}, {0, 400}, {0, -400}};
    if (state.range(0) == 9) {
        for (const auto& p : {LateralPosition{283, 283}, LateralPosition{-283, 283},
                              LateralPosition{283, -283}, LateralPosition{-283, -283}})
            pos.push_back(p);
    }
    std::vector<Profile> profiles;
    for (std::size_t k = 0; k < pos.size(); ++k) {
        const AlignmentValues a{.q_m = 2e-3,
                                .fiber_dx_m = 200e-6 + pos[k].x * 1e-6,
                                .fiber_dy_m = -100e-6 + pos[k].y * 1e-6};
        const SignalScene sk = scene.with_alignment(a);
        profiles.push_back(simulate_profile(sk, expected_profile(sk), 200 + k, 2000.0));
    }
    LateralOptions o;
    o.s0_guess_um = 5.0;  // the truth is s0 = 0; a calibration 5 um off, sigma 5 um
    o.s0_prior_sigma_um = 5.0;
    const FocusInstrument inst = FocusInstrument::of(scene);
    LateralFit fit;
    for (auto _ : state) {
        fit = fit_lateral(inst, LateralActuator::fiber_stage, profiles, pos, o);
        benchmark::DoNotOptimize(fit);
    }
    state.counters["offset_x_um"] = fit.offset_x_um;
    state.counters["sigma_x_um"] = fit.sigma_x_um;
    state.counters["evaluations"] = static_cast<double>(fit.objective_evaluations);
}
BENCHMARK(BM_FitLateral)->Arg(5)->Arg(9)->Unit(benchmark::kMillisecond);

void BM_ExpectedProfile4096(benchmark::State& state) {
    const SignalScene scene = SignalScene::reference().with_q(1e-3);
    std::size_t refined = 0;
    for (auto _ : state) {
        const ExpectedProfile e = expected_profile(scene);
        refined = e.bins_refined;
        benchmark::DoNotOptimize(e.mean.data());
    }
    state.counters["bins_refined"] = static_cast<double>(refined);
}
BENCHMARK(BM_ExpectedProfile4096)->Unit(benchmark::kMillisecond);

void BM_CramerRao5(benchmark::State& state) {
    const SignalScene scene = SignalScene::reference();
    const std::vector<std::uint64_t> shots(kPositions.size(), scene.shots());
    double sigma = 0.0;
    for (auto _ : state) {
        sigma = focus_cramer_rao_um(scene, +1, 0.0, kPositions, shots);
        benchmark::DoNotOptimize(sigma);
    }
    state.counters["crb_um"] = sigma;
}
BENCHMARK(BM_CramerRao5)->Unit(benchmark::kMillisecond);

void BM_PlanFocusScan(benchmark::State& state) {
    const SignalScene scene = SignalScene::reference();
    PlanOptions o;
    o.budget_shots = 200'000;
    FocusPlan plan;
    for (auto _ : state) {
        plan = plan_focus_scan(scene, o);
        benchmark::DoNotOptimize(plan);
    }
    state.counters["expected_sigma_um"] = plan.expected_sigma_um;
    state.counters["positions"] = static_cast<double>(plan.positions_um.size());
}
BENCHMARK(BM_PlanFocusScan)->Unit(benchmark::kMillisecond)->Iterations(2);

}  // namespace

BENCHMARK_MAIN();
