// Speed against error of the capture-efficiency methods (docs/BENCHMARKS.md).
//
// For two scenes - the paper's Fig. 6 receiver (aligned) and the same receiver with the
// fiber decentred by 0.2 mm and the beam tilted by 50 urad (misaligned, truncated
// Gaussian: the nested 2-D path) - each benchmark evaluates a fixed set of altitudes in the
// near field, where eta is neither 0 nor 1 and every method has work to do, and reports:
//   time per altitude (the benchmark's time divided by the altitude count: see the
//   "per_altitude" counter), max_abs_error against the extended-precision reference
//   (long double, tolerance 1e-16), and for the exact method its own error estimate.
// The reference is computed once, outside the timed region.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "lidar/model/efficiency.hpp"
#include "lidar/model/monte_carlo.hpp"

namespace {

using namespace lidar::model;

Scene aligned_scene() { return Scene::paper_fig6(); }

Scene misaligned_scene() {
    return Scene(Receiver(0.40, 1.00, 0.05), Fiber(1e-3, 0.2),
                 Beam(0.05, 0.09e-3, BeamProfile::gaussian, 1.0),
                 Alignment(AlignmentValues{.q_m = 2.24e-3, .fiber_dx_m = 2e-4, .tilt_x_rad = 5e-5}));
}

// 16 altitudes log-spaced over 3 m .. 240 m, where the Fig. 6 efficiency rises from
// 1e-6 to 0.998.
std::vector<double> near_field() {
    std::vector<double> z;
    for (int i = 0; i < 16; ++i) z.push_back(3.0 * std::pow(80.0, i / 15.0));
    return z;
}

struct Reference {
    std::vector<double> z;
    std::vector<double> eta;
};

const Reference& reference(bool misaligned) {
    static const Reference refs[2] = {
        [] {
            Reference r{near_field(), {}};
            for (double z : r.z) r.eta.push_back(double(exact_efficiency_extended(aligned_scene(), z, 1e-16L).eta));
            return r;
        }(),
        [] {
            Reference r{near_field(), {}};
            for (double z : r.z) r.eta.push_back(double(exact_efficiency_extended(misaligned_scene(), z, 1e-16L).eta));
            return r;
        }(),
    };
    return refs[misaligned ? 1 : 0];
}

void set_counters(benchmark::State& state, std::size_t n_alt, double max_err, double extra_name_value,
                  const char* extra_name) {
    state.counters["max_abs_error"] = max_err;
    state.counters[extra_name] = extra_name_value;
    state.counters["per_altitude"] = benchmark::Counter(
        double(state.iterations()) * double(n_alt), benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
}

// Arguments: misaligned (0/1), -log10(tolerance).
void BM_Exact(benchmark::State& state) {
    const bool mis = state.range(0) != 0;
    const double tol = std::pow(10.0, -double(state.range(1)));
    const Reference& ref = reference(mis);
    const ExactModel model(mis ? misaligned_scene() : aligned_scene(), ExactOptions{tol});
    double max_err = 0.0, max_est = 0.0;
    for (auto _ : state) {
        for (std::size_t i = 0; i < ref.z.size(); ++i) {
            const EfficiencyResult r = model.at(ref.z[i]);
            benchmark::DoNotOptimize(r.eta);
            max_err = std::max(max_err, std::abs(r.eta - ref.eta[i]));
            max_est = std::max(max_est, r.error_estimate);
        }
    }
    set_counters(state, ref.z.size(), max_err, max_est, "max_error_estimate");
}

// Arguments: misaligned, beam points, mirror points.
void BM_MonteCarlo(benchmark::State& state) {
    const bool mis = state.range(0) != 0;
    const Reference& ref = reference(mis);
    const Scene scene = mis ? misaligned_scene() : aligned_scene();
    MonteCarloOptions opt;
    opt.beam_points = static_cast<std::uint64_t>(state.range(1));
    opt.mirror_points = static_cast<std::uint64_t>(state.range(2));
    double max_err = 0.0, max_se = 0.0;
    for (auto _ : state) {
        for (std::size_t i = 0; i < ref.z.size(); ++i) {
            opt.seed = i + 1;
            const MonteCarloResult r = trace_efficiency(scene, ref.z[i], opt);
            benchmark::DoNotOptimize(r.eta);
            max_err = std::max(max_err, std::abs(r.eta - ref.eta[i]));
            max_se = std::max(max_se, r.standard_error);
        }
    }
    set_counters(state, ref.z.size(), max_err, max_se, "max_standard_error");
    state.counters["rays"] = double(opt.beam_points * opt.mirror_points);
}

void BM_BlurDisk(benchmark::State& state) {
    const bool mis = state.range(0) != 0;
    const Reference& ref = reference(mis);
    const Scene scene = mis ? misaligned_scene() : aligned_scene();
    double max_err = 0.0;
    for (auto _ : state) {
        for (std::size_t i = 0; i < ref.z.size(); ++i) {
            const double eta = blur_disk_efficiency(scene, ref.z[i]);
            benchmark::DoNotOptimize(eta);
            max_err = std::max(max_err, std::abs(eta - ref.eta[i]));
        }
    }
    set_counters(state, ref.z.size(), max_err, 0.0, "unused");
}

// The whole 4096-bin grid of 3.75-m bins (3.75 m .. 15.36 km). Arguments: misaligned,
// -log10(tolerance), and 1 to evaluate it altitude by altitude (at(), what on_grid did
// before it interpolated dense stretches) instead of through on_grid. Counters: the
// share of interpolated altitudes and the worst error estimate.
void BM_ExactGrid4096(benchmark::State& state) {
    const bool mis = state.range(0) != 0;
    const double tol = std::pow(10.0, -static_cast<double>(state.range(1)));
    const bool one_by_one = state.range(2) != 0;
    const ExactModel model(mis ? misaligned_scene() : aligned_scene(), ExactOptions{tol});
    std::vector<double> grid;
    for (int i = 1; i <= 4096; ++i) grid.push_back(3.75 * i);
    std::vector<EfficiencyResult> r;
    for (auto _ : state) {
        if (one_by_one) {
            r.clear();
            for (const double z : grid) r.push_back(model.at(z));
        } else {
            r = model.on_grid(grid);
        }
        benchmark::DoNotOptimize(r.data());
    }
    double interpolated = 0.0;
    double worst = 0.0;
    for (const auto& x : r) {
        interpolated += x.path == Path::interpolated ? 1.0 : 0.0;
        worst = std::max(worst, x.error_estimate);
    }
    state.counters["interpolated"] = interpolated / static_cast<double>(r.size());
    state.counters["worst_estimate"] = worst;
}
void grid_args(benchmark::internal::Benchmark* b) {
    for (int mis : {0, 1})
        for (int t : {8, 10})
            for (int one : {0, 1}) b->Args({mis, t, one});
}

void exact_args(benchmark::internal::Benchmark* b) {
    for (int mis : {0, 1})
        for (int t = 3; t <= 12; ++t) b->Args({mis, t});
}
void mc_args(benchmark::internal::Benchmark* b) {
    // 1e3 .. 2e7 rays per altitude; the last is the paper's 200 x 1e5.
    for (int mis : {0, 1}) {
        b->Args({mis, 10, 100});
        b->Args({mis, 100, 100});
        b->Args({mis, 100, 1000});
        b->Args({mis, 200, 5000});
        b->Args({mis, 200, 50000});
        b->Args({mis, 200, 100000});
    }
}

BENCHMARK(BM_Exact)->Apply(exact_args)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_MonteCarlo)->Apply(mc_args)->Unit(benchmark::kMillisecond)->MinTime(0.5);
BENCHMARK(BM_BlurDisk)->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_ExactGrid4096)->Apply(grid_args)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
