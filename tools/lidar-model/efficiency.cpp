// lidar-model efficiency: eta(z) and the signal strength of one scene on a list or a grid
// of altitudes, by the exact model, the Monte Carlo ray tracer or the blur-disk estimate.
#include "lidar/model/efficiency.hpp"

#include <algorithm>
#include <array>
#include <vector>

#include "commands.hpp"
#include "lidar/model/monte_carlo.hpp"
#include "records.hpp"
#include "scene_options.hpp"

namespace lidar::cli {
namespace {

// The fiber's axial offset: the one optics option that simulate and plan take from the
// stage positions instead.
constexpr std::array kQOption{
    OptionSpec{"--q-um", "UM", "fiber face offset q from the infinity focus, um (> 0: beyond it)",
               "2240"},
};

constexpr std::array kMethodOptions{
    OptionSpec{"--z-m", "LIST|START:STOP:STEP",
               "altitudes, m: Z1,Z2,... or a grid START + i*STEP up to STOP (included when on "
               "the grid; the default is 4096 bins of 3.75 m)",
               "3.75:15360:3.75"},
    OptionSpec{"--method", "exact|mc|blur",
               "exact model, Monte Carlo ray trace (slow: beam x mirror points rays per "
               "altitude), or the blur-disk estimate of Eq. (33)",
               "exact"},
    OptionSpec{"--tol", "ABS", "exact only: absolute tolerance on eta (dimensionless)", "1e-10"},
    OptionSpec{"--seed", "N", "mc only: random seed", "1"},
    OptionSpec{"--beam-points", "N", "mc only: points over the beam cross-section", "200"},
    OptionSpec{"--mirror-points", "N", "mc only: points on the mirror per beam point", "100000"},
    OptionSpec{"--details", "",
               "add columns: exact: error (estimate, absolute), path (closed_form, radial_1d, "
               "offset_1d, nested_2d, or interpolated: a dense stretch of the grid, from a "
               "verified interpolant in 1/z), cone (acceptance cone evaluated), evaluations "
               "(integrand calls); mc: rays (traced)",
               ""},
    OptionSpec{"--format", "csv|json", "output format: CSV with a header line, or JSON lines",
               "csv"},
    OptionSpec{"--help", "", "print this help and exit", ""},
};

constexpr auto kOptions = join_options(kOpticsOptions, kQOption, kMisalignmentOptions,
                                       kBeamProfileOptions, kMethodOptions);

constexpr std::string_view kDescription =
    "Capture efficiency eta(z) of one scene and the relative signal strength\n"
    "signal = eta * (1000 m / z)^2, one row per altitude: columns z_m, eta, signal, plus\n"
    "stderr (1-sigma statistical error of eta) for --method mc; --details adds more.\n"
    "The defaults are the scene of the paper's Fig. 6. Numbers are written in full\n"
    "(shortest form that reads back to the same double).";

enum class Method { exact, mc, blur };

Method method_of(const ParsedOptions& options) {
    const auto name = options.choice("--method", {"exact", "mc", "blur"});
    const Method method = name == "exact" ? Method::exact
                          : name == "mc"  ? Method::mc
                                          : Method::blur;
    // Options that the chosen method would silently ignore are mistakes.
    const auto only_for = [&](std::string_view option, Method m, std::string_view m_name) {
        if (method != m && options.given(option)) {
            throw UsageError(std::string(option),
                             "applies only to --method " + std::string(m_name));
        }
    };
    only_for("--tol", Method::exact, "exact");
    for (const std::string_view o : {"--seed", "--beam-points", "--mirror-points"}) {
        only_for(o, Method::mc, "mc");
    }
    if (method == Method::blur && options.given("--details")) {
        throw UsageError("--details", "has nothing to add for --method blur");
    }
    return method;
}

// The optics options with --q-um; parsed in the order of the table.
model::Scene scene_of(const ParsedOptions& options) {
    const Optics optics = optics_of(options);
    return optics.scene(alignment_of(options, options.number("--q-um") / kUmPerM));
}

std::vector<std::string_view> keys_of(Method method, bool details) {
    std::vector<std::string_view> keys{"z_m", "eta", "signal"};
    if (method == Method::mc) keys.emplace_back("stderr");
    if (details && method == Method::exact) {
        keys.insert(keys.end(), {"error", "path", "cone", "evaluations"});
    }
    if (details && method == Method::mc) keys.emplace_back("rays");
    return keys;
}

// The exact model evaluates the grid in blocks, so that memory stays bounded on long grids
// and output starts early; every altitude has been checked before the first block.
void write_exact(const model::Scene& scene, double tolerance, std::span<const double> z,
                 bool details, RecordWriter& writer) {
    const model::ExactModel exact(scene, model::ExactOptions{.tolerance = tolerance});
    constexpr std::size_t kBlock = 4096;
    std::vector<Cell> cells;
    for (std::size_t begin = 0; begin < z.size(); begin += kBlock) {
        const auto block = z.subspan(begin, std::min(kBlock, z.size() - begin));
        const auto results = exact.on_grid(block);
        for (std::size_t i = 0; i < block.size(); ++i) {
            const model::EfficiencyResult& r = results[i];
            cells.assign({block[i], r.eta, model::signal_strength(r.eta, block[i])});
            if (details) {
                cells.insert(cells.end(), {r.error_estimate, model::to_string(r.path),
                                           r.cone_applied, std::uint64_t{r.evaluations}});
            }
            writer.write(cells);
        }
    }
}

// The ray tracer validates its options on the first call, which comes before any output.
void write_monte_carlo(const model::Scene& scene, const model::MonteCarloOptions& mc,
                       std::span<const double> z, bool details, RecordWriter& writer) {
    std::vector<Cell> cells;
    for (const double zi : z) {
        const model::MonteCarloResult r = model::trace_efficiency(scene, zi, mc);
        cells.assign({zi, r.eta, model::signal_strength(r.eta, zi), r.standard_error});
        if (details) cells.emplace_back(r.rays);
        writer.write(cells);
        writer.flush();  // each altitude takes a while: let the user see it
    }
}

void write_blur(const model::Scene& scene, std::span<const double> z, RecordWriter& writer) {
    std::vector<Cell> cells;
    for (const double zi : z) {
        const double eta = model::blur_disk_efficiency(scene, zi);
        cells.assign({zi, eta, model::signal_strength(eta, zi)});
        writer.write(cells);
    }
}

void run(const ParsedOptions& options, std::FILE* out) {
    // Everything the command line says is checked before the first record is written: the
    // scene and every altitude here, the method's own options (--tol, the ray counts) as the
    // method starts.
    const Method method = method_of(options);
    const Format format = format_from_name(options.choice("--format", {"csv", "json"}));
    const bool details = options.given("--details");
    const model::Scene scene = scene_of(options);
    const std::vector<double> z = parse_altitudes("--z-m", options.text("--z-m"));
    for (const double zi : z) model::check_altitude(scene, zi);

    RecordWriter writer(out, format, keys_of(method, details));
    switch (method) {
        case Method::exact:
            write_exact(scene, options.number("--tol"), z, details, writer);
            break;
        case Method::mc: {
            const model::MonteCarloOptions mc{.beam_points = options.count("--beam-points"),
                                              .mirror_points = options.count("--mirror-points"),
                                              .seed = options.count("--seed")};
            write_monte_carlo(scene, mc, z, details, writer);
            break;
        }
        case Method::blur:
            write_blur(scene, z, writer);
            break;
    }
    writer.finish();
}

}  // namespace

const Command& efficiency_command() {
    static constexpr Command kCommand{"efficiency", "efficiency [options]", kDescription, kOptions,
                                      run};
    return kCommand;
}

}  // namespace lidar::cli
