// build/bin/lidar-model as users run it: a subprocess whose stdout, stderr and exit status
// are checked. Numbers are compared with the library (linked here) bit for bit where the
// tool only formats what the library computed, which also shows that the output
// round-trips; comparisons with the paper's printed Table 1 use the tolerances that
// docs/MODEL.md states and justifies.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <map>
#include <optional>
#include <set>
#include <sstream>
#include <string>
#include <string_view>
#include <utility>
#include <variant>
#include <vector>

#include "lidar/model/design.hpp"
#include "lidar/model/efficiency.hpp"
#include "lidar/model/paper_table.hpp"
#include "lidar/model/parameters.hpp"
#include "tool_run.hpp"

namespace {

namespace lm = lidar::model;

using lidar::tools_test::help_entry;
using lidar::tools_test::lines_of;
using lidar::tools_test::run_tool;
using lidar::tools_test::ToolRun;

// ---------------------------------------------------------------------------------------
// Parsing what the tool prints

std::vector<std::string> split(const std::string& line, char sep) {
    std::vector<std::string> fields;
    std::string field;
    std::istringstream in(line);
    while (std::getline(in, field, sep)) fields.push_back(field);
    if (!line.empty() && line.back() == sep) fields.emplace_back();
    return fields;
}

double to_double(const std::string& s) {
    char* end = nullptr;
    const double v = std::strtod(s.c_str(), &end);
    EXPECT_TRUE(!s.empty() && *end == '\0') << "not a number: '" << s << "'";
    return v;
}

// ---------------------------------------------------------------------------------------
// A reader for the tool's JSON lines: one flat object of numbers, null, booleans and plain
// strings (all the tool writes). Keys keep their order.

using JsonValue = std::variant<std::nullptr_t, double, bool, std::string>;
using JsonObject = std::vector<std::pair<std::string, JsonValue>>;

std::optional<JsonObject> parse_json_object(std::string_view s) {
    std::size_t i = 0;
    const auto eat = [&](char c) {
        if (i < s.size() && s[i] == c) {
            ++i;
            return true;
        }
        return false;
    };
    const auto string = [&]() -> std::optional<std::string> {
        if (!eat('"')) return std::nullopt;
        std::string out;
        while (i < s.size() && s[i] != '"') {
            if (s[i] == '\\') return std::nullopt;  // the tool never needs escapes
            out += s[i++];
        }
        if (!eat('"')) return std::nullopt;
        return out;
    };
    JsonObject obj;
    if (!eat('{')) return std::nullopt;
    if (eat('}')) return i == s.size() ? std::optional(obj) : std::nullopt;
    do {
        auto key = string();
        if (!key || !eat(':')) return std::nullopt;
        JsonValue value;
        if (s.substr(i, 4) == "null") {
            value = nullptr;
            i += 4;
        } else if (s.substr(i, 4) == "true") {
            value = true;
            i += 4;
        } else if (s.substr(i, 5) == "false") {
            value = false;
            i += 5;
        } else if (i < s.size() && s[i] == '"') {
            auto str = string();
            if (!str) return std::nullopt;
            value = *str;
        } else {
            const std::string rest(s.substr(i));
            char* end = nullptr;
            const double v = std::strtod(rest.c_str(), &end);
            if (end == rest.c_str()) return std::nullopt;
            value = v;
            i += static_cast<std::size_t>(end - rest.c_str());
        }
        obj.emplace_back(std::move(*key), std::move(value));
    } while (eat(','));
    if (!eat('}') || i != s.size()) return std::nullopt;
    return obj;
}

std::vector<std::string> keys_of(const JsonObject& obj) {
    std::vector<std::string> keys;
    for (const auto& [k, v] : obj) keys.push_back(k);
    return keys;
}

const JsonValue& field(const JsonObject& obj, const std::string& key) {
    for (const auto& [k, v] : obj) {
        if (k == key) return v;
    }
    static const JsonValue kMissing = std::string("<missing>");
    ADD_FAILURE() << "no key " << key;
    return kMissing;
}

double number(const JsonObject& obj, const std::string& key) {
    const auto& v = field(obj, key);
    if (const double* d = std::get_if<double>(&v)) return *d;
    ADD_FAILURE() << key << " is not a number";
    return std::nan("");
}

// nullopt for JSON null.
std::optional<double> optional_number(const JsonObject& obj, const std::string& key) {
    const auto& v = field(obj, key);
    if (std::holds_alternative<std::nullptr_t>(v)) return std::nullopt;
    return number(obj, key);
}

std::vector<JsonObject> json_lines(const std::string& out) {
    std::vector<JsonObject> rows;
    for (const auto& line : lines_of(out)) {
        auto obj = parse_json_object(line);
        EXPECT_TRUE(obj.has_value()) << "not a flat JSON object: " << line;
        if (obj) rows.push_back(std::move(*obj));
    }
    return rows;
}

// ---------------------------------------------------------------------------------------
// The keys the tool promises (the issue and --help document them).

const std::vector<std::string> kTable1Keys{"mirror_diameter_m",
                                           "focal_length_m",
                                           "z_o_m",
                                           "z_t_m",
                                           "z_m_m",
                                           "q_um",
                                           "z_o_approx_m",
                                           "printed_focal_length_m",
                                           "printed_z_o_m",
                                           "printed_z_t_m",
                                           "printed_z_m_m",
                                           "exact_z_m_m",
                                           "exact_q_max_capture_um",
                                           "exact_z_t_m",
                                           "exact_z_o_m",
                                           "exact_z_dark_m"};

const std::vector<std::string> kDesignArgs{
    "design", "--mirror-diameter-m",      "0.4",  "--numerical-aperture",
    "0.2",    "--core-diameter-m",        "1e-3", "--beam-diameter-m",
    "0.05",   "--obstruction-diameter-m", "0.05", "--beam-divergence-rad",
    "0.09e-3"};

// q as the tool prints it: in um.
std::optional<double> in_um(const std::optional<double>& q_m) {
    return q_m ? std::optional<double>(*q_m * 1e6) : std::nullopt;
}

std::vector<std::string> with(std::vector<std::string> args, const std::vector<std::string>& more) {
    args.insert(args.end(), more.begin(), more.end());
    return args;
}

// The exact model's counterparts as the tool documents them, computed here from the
// library for a Table 1 receiver.
struct ExactCounterparts {
    std::optional<double> z_m, q, z_t, z_o, z_dark;
};
ExactCounterparts exact_counterparts(double D, double f, double D_o, double d_f, double A_n,
                                     double D_t, double theta) {
    const lm::Scene scene(lm::Receiver(D, f, D_o), lm::Fiber(d_f, A_n),
                          lm::Beam(D_t, theta, lm::BeamProfile::gaussian, 1.0), lm::Alignment());
    ExactCounterparts e;
    e.z_m = lm::design::exact_critical_altitudes(scene).z_full_m;
    e.q = lm::design::exact_max_capture_q_m(scene);
    if (e.q) {
        const auto at_q = lm::design::exact_critical_altitudes(scene.with_q(*e.q));
        e.z_t = at_q.z_full_m;
        e.z_o = at_q.z_o_m;
        e.z_dark = at_q.z_dark_m;
    }
    return e;
}

// ---------------------------------------------------------------------------------------
// table1

TEST(Table1, JsonHasTenRowsWithExactlyTheDocumentedKeys) {
    const ToolRun r = run_tool({"table1", "--format", "json"});
    ASSERT_EQ(r.status, 0) << r.err;
    EXPECT_EQ(r.err, "");
    const auto rows = json_lines(r.out);
    ASSERT_EQ(rows.size(), 10u);
    for (std::size_t i = 0; i < rows.size(); ++i) {
        EXPECT_EQ(keys_of(rows[i]), kTable1Keys) << "row " << i;
        EXPECT_EQ(number(rows[i], "mirror_diameter_m"), lm::paper::kTable1[i].D_m);
    }
}

// The paper's equations against its printed table. Tolerances (docs/MODEL.md):
//  f: printed to 0.1 cm, and Eq. (27) gives f/D = sqrt(6) = 2.449..., so the printed
//     values are within half a unit of 0.1 cm plus rounding of the product: 0.0006 m.
//  z_o: printed to 0.1 m; Eq. (36) at the q of Eq. (21) agrees within 0.12 m, except the
//     D = 0.60 m row, whose 68.9 is 0.27 m above Eq. (36) (68.63) and looks like a
//     misprint of 68.6 (its neighbours follow the equation to 0.1 m).
//  z_t, z_m: the printed values are shifted by one focal length from Eqs. (28) and (15)
//     (z_t printed = Eq. 28 - f, z_m printed = Eq. 15 + f); the shift equals f within
//     0.05 m, i.e. within the 0.1 m printing precision of the altitudes plus the rounding
//     of f.
TEST(Table1, PaperEquationsReproduceThePrintedTable) {
    const ToolRun r = run_tool({"table1", "--format", "json"});
    ASSERT_EQ(r.status, 0) << r.err;
    const auto rows = json_lines(r.out);
    ASSERT_EQ(rows.size(), 10u);
    for (std::size_t i = 0; i < rows.size(); ++i) {
        const auto& row = rows[i];
        const auto& printed = lm::paper::kTable1[i];
        SCOPED_TRACE("D = " + std::to_string(printed.D_m));
        EXPECT_EQ(number(row, "printed_focal_length_m"), printed.f_m);
        EXPECT_EQ(number(row, "printed_z_o_m"), printed.z_o_m);
        EXPECT_EQ(number(row, "printed_z_t_m"), printed.z_t_m);
        EXPECT_EQ(number(row, "printed_z_m_m"), printed.z_m_m);

        const double f = number(row, "focal_length_m");
        EXPECT_NEAR(f, printed.f_m, 0.0006);
        EXPECT_NEAR(number(row, "z_o_m"), printed.z_o_m, printed.D_m == 0.60 ? 0.3 : 0.12);
        EXPECT_NEAR(number(row, "z_t_m") - printed.z_t_m, f, 0.05);
        EXPECT_NEAR(printed.z_m_m - number(row, "z_m_m"), f, 0.05);
    }
}

TEST(Table1, PrintsThePaperDesignAndTheExactModelBitForBit) {
    const ToolRun r = run_tool({"table1", "--format", "json"});
    ASSERT_EQ(r.status, 0) << r.err;
    const auto rows = json_lines(r.out);
    ASSERT_EQ(rows.size(), 10u);
    const auto& s = lm::paper::kTable1Scene;
    for (std::size_t i = 0; i < rows.size(); ++i) {
        const auto& row = rows[i];
        const double D = lm::paper::kTable1[i].D_m;
        SCOPED_TRACE("D = " + std::to_string(D));
        const auto p = lm::design::paper_design(D, s.A_n, s.d_f_m, s.D_t_m, s.D_o_m, s.theta_rad);
        EXPECT_EQ(number(row, "focal_length_m"), p.f_m);
        EXPECT_EQ(optional_number(row, "z_o_m"), p.z_o_m);
        EXPECT_EQ(optional_number(row, "z_t_m"), p.z_t_m);
        EXPECT_EQ(optional_number(row, "z_m_m"), p.z_m_m);
        EXPECT_EQ(optional_number(row, "q_um"), in_um(p.q_m));
        EXPECT_EQ(number(row, "z_o_approx_m"), p.z_o_approx_m);

        const auto e = exact_counterparts(D, p.f_m, s.D_o_m, s.d_f_m, s.A_n, s.D_t_m, s.theta_rad);
        EXPECT_EQ(optional_number(row, "exact_z_m_m"), e.z_m);
        EXPECT_EQ(optional_number(row, "exact_q_max_capture_um"), in_um(e.q));
        EXPECT_EQ(optional_number(row, "exact_z_t_m"), e.z_t);
        EXPECT_EQ(optional_number(row, "exact_z_o_m"), e.z_o);
        EXPECT_EQ(optional_number(row, "exact_z_dark_m"), e.z_dark);
    }
}

TEST(Table1, CsvHasTheKeysAsHeaderAndTenRows) {
    const ToolRun r = run_tool({"table1", "--format", "csv"});
    ASSERT_EQ(r.status, 0) << r.err;
    const auto lines = lines_of(r.out);
    ASSERT_EQ(lines.size(), 11u);
    EXPECT_EQ(split(lines[0], ','), kTable1Keys);
    for (std::size_t i = 1; i < lines.size(); ++i) {
        EXPECT_EQ(split(lines[i], ',').size(), kTable1Keys.size()) << lines[i];
    }
}

TEST(Table1, TextIsAnAlignedTableWithAHeader) {
    const ToolRun r = run_tool({"table1"});
    ASSERT_EQ(r.status, 0) << r.err;
    const auto lines = lines_of(r.out);
    ASSERT_EQ(lines.size(), 11u);
    EXPECT_EQ(lines[0].rfind("mirror_diameter_m", 0), 0u) << lines[0];
    for (const auto& line : lines) EXPECT_EQ(line.size(), lines[0].size()) << line;
}

// ---------------------------------------------------------------------------------------
// design

TEST(Design, JsonIsThePaperDesignBesideTheExactModel) {
    const ToolRun r = run_tool(with(kDesignArgs, {"--format", "json"}));
    ASSERT_EQ(r.status, 0) << r.err;
    const auto rows = json_lines(r.out);
    ASSERT_EQ(rows.size(), 1u);
    const auto& row = rows[0];
    // The inputs are named as the options that set them (and the configuration's keys).
    const std::vector<std::string> keys{"mirror_diameter_m",
                                        "numerical_aperture",
                                        "core_diameter_m",
                                        "beam_diameter_m",
                                        "obstruction_diameter_m",
                                        "beam_divergence_rad",
                                        "focal_length_m",
                                        "z_o_m",
                                        "z_t_m",
                                        "z_m_m",
                                        "q_um",
                                        "z_o_approx_m",
                                        "exact_z_m_m",
                                        "exact_q_max_capture_um",
                                        "exact_z_t_m",
                                        "exact_z_o_m",
                                        "exact_z_dark_m"};
    EXPECT_EQ(keys_of(row), keys);
    const auto p = lm::design::paper_design(0.4, 0.2, 1e-3, 0.05, 0.05, 0.09e-3);
    EXPECT_EQ(number(row, "focal_length_m"), p.f_m);
    EXPECT_EQ(optional_number(row, "z_t_m"), p.z_t_m);
    EXPECT_EQ(optional_number(row, "q_um"), in_um(p.q_m));
    const auto e = exact_counterparts(0.4, p.f_m, 0.05, 1e-3, 0.2, 0.05, 0.09e-3);
    EXPECT_EQ(optional_number(row, "exact_z_t_m"), e.z_t);
    EXPECT_EQ(optional_number(row, "exact_q_max_capture_um"), in_um(e.q));
    // The D = 0.40 m row of Table 1, as the table1 command prints it.
    const ToolRun t = run_tool({"table1", "--format", "json"});
    const auto table = json_lines(t.out);
    ASSERT_EQ(table.size(), 10u);
    for (const std::string k :
         {"focal_length_m", "z_o_m", "z_t_m", "z_m_m", "exact_z_t_m", "exact_z_o_m"}) {
        EXPECT_EQ(number(row, k), number(table[3], k)) << k;
    }
}

TEST(Design, WithoutObstructionThereIsNoObstructionAltitude) {
    const std::vector<std::string> args{
        "design", "--mirror-diameter-m",      "0.4",  "--numerical-aperture",
        "0.2",    "--core-diameter-m",        "1e-3", "--beam-diameter-m",
        "0.05",   "--obstruction-diameter-m", "0",    "--beam-divergence-rad",
        "0.09e-3"};
    const ToolRun json = run_tool(with(args, {"--format", "json"}));
    ASSERT_EQ(json.status, 0) << json.err;
    const auto rows = json_lines(json.out);
    ASSERT_EQ(rows.size(), 1u);
    EXPECT_TRUE(std::holds_alternative<std::nullptr_t>(field(rows[0], "z_o_m")));
    EXPECT_TRUE(std::holds_alternative<std::nullptr_t>(field(rows[0], "exact_z_o_m")));

    const ToolRun text = run_tool(args);
    ASSERT_EQ(text.status, 0) << text.err;
    bool found = false;
    for (const auto& line : lines_of(text.out)) {
        if (line.rfind("z_o, obstruction altitude", 0) == 0) {
            found = true;
            EXPECT_NE(line.find(" - "), std::string::npos) << line;
        }
    }
    EXPECT_TRUE(found) << text.out;
}

// ---------------------------------------------------------------------------------------
// efficiency

TEST(Efficiency, TheDefaultGridIsFig6On4096AltitudesIncludingStop) {
    for (const auto& args : {std::vector<std::string>{"efficiency"},
                             std::vector<std::string>{"efficiency", "--z-m", "3.75:15360:3.75"}}) {
        const ToolRun r = run_tool(args);
        ASSERT_EQ(r.status, 0) << r.err;
        const auto lines = lines_of(r.out);
        ASSERT_EQ(lines.size(), 4097u);
        EXPECT_EQ(lines[0], "z_m,eta,signal");
        EXPECT_EQ(split(lines[1], ',')[0], "3.75");
        EXPECT_EQ(split(lines[4096], ',')[0], "15360");
        // Each altitude is START + i*STEP, not an accumulated sum.
        EXPECT_EQ(to_double(split(lines[1000], ',')[0]), 3.75 + 999 * 3.75);
    }
}

TEST(Efficiency, RangesIncludeStopOnlyWhenOnTheGrid) {
    const auto count = [](const std::string& range) {
        const ToolRun r = run_tool({"efficiency", "--method", "blur", "--z-m", range});
        EXPECT_EQ(r.status, 0) << range << ": " << r.err;
        return lines_of(r.out).size() - 1;
    };
    EXPECT_EQ(count("1.5:10:2"), 5u);     // 1.5 .. 9.5
    EXPECT_EQ(count("2:10:2"), 5u);       // 2 .. 10
    EXPECT_EQ(count("1.1:1.3:0.1"), 3u);  // (1.3 - 1.1)/0.1 is not exactly 2 in doubles
    EXPECT_EQ(count("1.1:1.7:0.1"), 7u);
    EXPECT_EQ(count("5:5:1"), 1u);
    EXPECT_EQ(count("100:300:100"), 3u);
}

TEST(Efficiency, CsvHeadersAreExact) {
    const std::vector<std::pair<std::vector<std::string>, std::string>> cases{
        {{}, "z_m,eta,signal"},
        {{"--details"}, "z_m,eta,signal,error,path,cone,evaluations"},
        {{"--method", "blur"}, "z_m,eta,signal"},
        {{"--method", "mc", "--beam-points", "5", "--mirror-points", "200"},
         "z_m,eta,signal,stderr"},
        {{"--method", "mc", "--beam-points", "5", "--mirror-points", "200", "--details"},
         "z_m,eta,signal,stderr,rays"},
    };
    for (const auto& [extra, header] : cases) {
        const ToolRun r = run_tool(with({"efficiency", "--z-m", "50,300"}, extra));
        ASSERT_EQ(r.status, 0) << header << ": " << r.err;
        const auto lines = lines_of(r.out);
        ASSERT_EQ(lines.size(), 3u) << r.out;
        EXPECT_EQ(lines[0], header);
        for (std::size_t i = 1; i < lines.size(); ++i) {
            EXPECT_EQ(split(lines[i], ',').size(), split(header, ',').size()) << lines[i];
        }
    }
}

TEST(Efficiency, JsonKeysAreExact) {
    const std::vector<std::pair<std::vector<std::string>, std::vector<std::string>>> cases{
        {{}, {"z_m", "eta", "signal"}},
        {{"--details"}, {"z_m", "eta", "signal", "error", "path", "cone", "evaluations"}},
        {{"--method", "blur"}, {"z_m", "eta", "signal"}},
        {{"--method", "mc", "--beam-points", "5", "--mirror-points", "200"},
         {"z_m", "eta", "signal", "stderr"}},
    };
    for (const auto& [extra, keys] : cases) {
        const ToolRun r =
            run_tool(with({"efficiency", "--z-m", "50,300", "--format", "json"}, extra));
        ASSERT_EQ(r.status, 0) << r.err;
        const auto rows = json_lines(r.out);
        ASSERT_EQ(rows.size(), 2u);
        for (const auto& row : rows) EXPECT_EQ(keys_of(row), keys);
    }
}

// The tool prints the library's numbers in full: reading them back gives the same doubles.
TEST(Efficiency, ExactValuesRoundTripBitForBit) {
    const std::vector<double> z{1.0000001, 10, 50, 123.456, 240.8, 1000, 1e7};
    const ToolRun r = run_tool({"efficiency", "--z-m", "1.0000001,10,50,123.456,240.8,1000,1e7",
                                "--format", "json", "--details"});
    ASSERT_EQ(r.status, 0) << r.err;
    const auto rows = json_lines(r.out);
    ASSERT_EQ(rows.size(), z.size());
    const auto results = lm::ExactModel(lm::Scene::paper_fig6(), {1e-10}).on_grid(z);
    for (std::size_t i = 0; i < z.size(); ++i) {
        EXPECT_EQ(number(rows[i], "z_m"), z[i]);
        EXPECT_EQ(number(rows[i], "eta"), results[i].eta) << "z = " << z[i];
        EXPECT_EQ(number(rows[i], "signal"), lm::signal_strength(results[i].eta, z[i]));
        EXPECT_EQ(number(rows[i], "error"), results[i].error_estimate);
        EXPECT_EQ(std::get<std::string>(field(rows[i], "path")),
                  std::string(lm::to_string(results[i].path)));
        EXPECT_EQ(std::get<bool>(field(rows[i], "cone")), results[i].cone_applied);
        EXPECT_EQ(number(rows[i], "evaluations"), results[i].evaluations);
    }
}

TEST(Efficiency, OptionsReachTheScene) {
    // q and the lateral offsets in um, the model's values in m (the tool divides by 1e6,
    // which gives the double nearest to the value in m).
    const ToolRun r = run_tool({"efficiency", "--z-m",
                                "80,500",     "--format",
                                "json",       "--mirror-diameter-m",
                                "0.3",        "--focal-length-m",
                                "0.9",        "--obstruction-diameter-m",
                                "0.04",       "--beam-diameter-m",
                                "0.03",       "--beam-divergence-rad",
                                "2e-4",       "--core-diameter-m",
                                "8e-4",       "--numerical-aperture",
                                "0.22",       "--q-um",
                                "-1000",      "--fiber-dx-um",
                                "100",        "--fiber-dy-um",
                                "-50",        "--tilt-x-rad",
                                "1e-5",       "--tilt-y-rad",
                                "2e-5",       "--offset-x-um",
                                "100000",     "--offset-y-um",
                                "-50000",     "--profile",
                                "gaussian",   "--truncation",
                                "1.5",        "--tol",
                                "1e-8"});
    ASSERT_EQ(r.status, 0) << r.err;
    const auto rows = json_lines(r.out);
    ASSERT_EQ(rows.size(), 2u);
    const lm::Scene scene(lm::Receiver(0.3, 0.9, 0.04), lm::Fiber(8e-4, 0.22),
                          lm::Beam(0.03, 2e-4, lm::BeamProfile::gaussian, 1.5),
                          lm::Alignment(lm::AlignmentValues{.q_m = -1e-3,
                                                            .fiber_dx_m = 1e-4,
                                                            .fiber_dy_m = -5e-5,
                                                            .tilt_x_rad = 1e-5,
                                                            .tilt_y_rad = 2e-5,
                                                            .offset_x_m = 0.1,
                                                            .offset_y_m = -0.05}));
    const std::vector<double> z{80, 500};
    const auto results = lm::ExactModel(scene, {1e-8}).on_grid(z);
    EXPECT_EQ(number(rows[0], "eta"), results[0].eta);
    EXPECT_EQ(number(rows[1], "eta"), results[1].eta);

    const ToolRun tophat = run_tool({"efficiency", "--z-m", "80", "--format", "json", "--profile",
                                     "top-hat", "--method", "blur"});
    ASSERT_EQ(tophat.status, 0) << tophat.err;
    const auto blur_rows = json_lines(tophat.out);
    ASSERT_EQ(blur_rows.size(), 1u);
    EXPECT_EQ(number(blur_rows[0], "eta"), lm::blur_disk_efficiency(lm::Scene::paper_fig6(), 80.0));
}

TEST(Efficiency, MonteCarloRowsCarryAStandardErrorAndAreReproducible) {
    const std::vector<std::string> args{"efficiency", "--method",      "mc",  "--z-m",
                                        "50,150,300", "--beam-points", "20",  "--mirror-points",
                                        "2000",       "--format",      "json"};
    const ToolRun a = run_tool(args);
    ASSERT_EQ(a.status, 0) << a.err;
    const auto rows = json_lines(a.out);
    ASSERT_EQ(rows.size(), 3u);
    for (const auto& row : rows) {
        const double eta = number(row, "eta");
        const double se = number(row, "stderr");
        EXPECT_GE(eta, 0.0);
        EXPECT_LE(eta, 1.0);
        EXPECT_TRUE(std::isfinite(se) && se >= 0.0);
    }
    EXPECT_GT(number(rows[0], "stderr"), 0.0);  // partial capture at 50 m: not exact
    EXPECT_EQ(run_tool(args).out, a.out);       // same seed, same output
    const ToolRun other = run_tool(with(args, {"--seed", "7"}));
    ASSERT_EQ(other.status, 0) << other.err;
    EXPECT_NE(other.out, a.out);
}

// A coaxial scene takes only closed forms and the 1-D radial integral; --details shows it.
TEST(Efficiency, DetailsShowThatAnAlignedSceneNeedsNoTwoDimensionalIntegral) {
    const ToolRun r = run_tool({"efficiency", "--details"});
    ASSERT_EQ(r.status, 0) << r.err;
    const auto lines = lines_of(r.out);
    ASSERT_EQ(lines.size(), 4097u);
    std::map<std::string, int> paths;
    for (std::size_t i = 1; i < lines.size(); ++i) ++paths[split(lines[i], ',').at(4)];
    EXPECT_GT(paths["closed_form"], 0);  // eta = 1 above the transition altitude
    EXPECT_GT(paths["radial_1d"], 0);
    EXPECT_EQ(paths.size(), 2u) << "unexpected paths for a coaxial scene";

    const ToolRun misaligned = run_tool({"efficiency", "--details", "--z-m", "100,150,200",
                                         "--fiber-dx-um", "100", "--tol", "1e-8"});
    ASSERT_EQ(misaligned.status, 0) << misaligned.err;
    const auto rows = lines_of(misaligned.out);
    ASSERT_EQ(rows.size(), 4u);
    for (std::size_t i = 1; i < rows.size(); ++i) {
        const auto path = split(rows[i], ',').at(4);
        EXPECT_TRUE(path == "offset_1d" || path == "nested_2d" || path == "closed_form") << rows[i];
    }
}

// ---------------------------------------------------------------------------------------
// Errors: one line on stderr naming the option, exit status 2, nothing on stdout.

struct ErrorCase {
    std::vector<std::string> args;
    std::string subject;  // what the line must name
};

TEST(Errors, EachNamesTheOptionInOneLineWithStatus2) {
    const std::vector<ErrorCase> cases{
        {{}, ""},
        {{"frobnicate"}, "frobnicate"},
        {{"help", "frobnicate"}, "frobnicate"},
        {{"table1", "--format", "xml"}, "--format"},
        {{"table1", "--mirror-diameter-m", "1"}, "--mirror-diameter-m"},
        {{"table1", "extra"}, "extra"},
        {{"efficiency", "--bogus", "1"}, "--bogus"},
        {{"efficiency", "--mirror-diameter-m"}, "--mirror-diameter-m"},
        {{"efficiency", "--mirror-diameter-m", "--focal-length-m", "1"}, "--mirror-diameter-m"},
        {{"efficiency", "--mirror-diameter-m", "abc"}, "--mirror-diameter-m"},
        {{"efficiency", "--mirror-diameter-m", "0.4x"}, "--mirror-diameter-m"},
        {{"efficiency", "--mirror-diameter-m", ""}, "--mirror-diameter-m"},
        {{"efficiency", "--mirror-diameter-m", "nan"}, "--mirror-diameter-m"},
        {{"efficiency", "--mirror-diameter-m", "inf"}, "--mirror-diameter-m"},
        {{"efficiency", "--focal-length-m", "-inf"}, "--focal-length-m"},
        {{"efficiency", "--mirror-diameter-m", "1e999"}, "--mirror-diameter-m"},
        {{"efficiency", "--mirror-diameter-m", "0.4", "--mirror-diameter-m", "0.5"},
         "--mirror-diameter-m"},
        {{"efficiency", "--mirror-diameter-m=abc"}, "--mirror-diameter-m"},
        {{"efficiency", "--details=1"}, "--details"},
        {{"efficiency", "stray"}, "stray"},
        {{"efficiency", "--mirror-diameter-m", "0"}, "--mirror-diameter-m"},
        {{"efficiency", "--focal-length-m", "0"}, "--focal-length-m"},
        {{"efficiency", "--obstruction-diameter-m", "0.5"}, "--obstruction-diameter-m"},
        {{"efficiency", "--obstruction-diameter-m", "-0.01"}, "--obstruction-diameter-m"},
        {{"efficiency", "--beam-diameter-m", "-1"}, "--beam-diameter-m"},
        {{"efficiency", "--beam-divergence-rad", "-1e-3"}, "--beam-divergence-rad"},
        {{"efficiency", "--core-diameter-m", "0"}, "--core-diameter-m"},
        {{"efficiency", "--numerical-aperture", "1"}, "--numerical-aperture"},
        {{"efficiency", "--q-um", "600000"}, "--q-um"},
        {{"efficiency", "--focal-length-m", "0.1", "--q-um", "60000", "--z-m", "50"},
         "--q-um"},  // |q| < f/2
        {{"efficiency", "--fiber-dx-um", "2e6"}, "--fiber-dx-um"},
        {{"efficiency", "--fiber-dy-um", "-2e6"}, "--fiber-dy-um"},
        {{"efficiency", "--tilt-x-rad", "0.2"}, "--tilt-x-rad"},
        {{"efficiency", "--tilt-y-rad", "-0.2"}, "--tilt-y-rad"},
        {{"efficiency", "--offset-x-um", "1e9"}, "--offset-x-um"},
        {{"efficiency", "--offset-y-um", "-1e9"}, "--offset-y-um"},
        {{"efficiency", "--q", "1e-3"}, "--q"},  // the names without a unit are gone
        {{"efficiency", "--D", "0.4"}, "--D"},
        {{"efficiency", "--profile", "tophat"}, "--profile"},
        {{"efficiency", "--profile", "flat"}, "--profile"},
        {{"efficiency", "--truncation", "0.01"}, "--truncation"},
        {{"efficiency", "--profile", "top-hat", "--truncation", "2"}, "--truncation"},
        {{"efficiency", "--method", "fast"}, "--method"},
        {{"efficiency", "--format", "text"}, "--format"},
        {{"efficiency", "--z-m", "0.5"}, "--z-m"},       // at or below f: no real image
        {{"efficiency", "--z-m", "50,1,100"}, "--z-m"},  // every altitude checked up front
        {{"efficiency", "--z-m", "1e13"}, "--z-m"},
        {{"efficiency", "--z-m", "10:5:1"}, "--z-m"},
        {{"efficiency", "--z-m", "10:20:0"}, "--z-m"},
        {{"efficiency", "--z-m", "10:20:-1"}, "--z-m"},
        {{"efficiency", "--z-m", "10:20"}, "--z-m"},
        {{"efficiency", "--z-m", "10:20:1:2"}, "--z-m"},
        {{"efficiency", "--z-m", "2:1e9:1e-1"}, "--z-m"},  // 1e10 altitudes
        {{"efficiency", "--z-m", "10,,20"}, "--z-m"},
        {{"efficiency", "--z-m", "10,20,"}, "--z-m"},
        {{"efficiency", "--z-m", "10,x"}, "--z-m"},
        {{"efficiency", "--tol", "0"}, "--tol"},
        {{"efficiency", "--tol", "1"}, "--tol"},
        {{"efficiency", "--method", "blur", "--tol", "1e-8"}, "--tol"},
        {{"efficiency", "--seed", "3"}, "--seed"},  // mc only
        {{"efficiency", "--method", "mc", "--seed", "-1"}, "--seed"},
        {{"efficiency", "--method", "mc", "--seed", "1.5"}, "--seed"},
        {{"efficiency", "--method", "mc", "--beam-points", "0", "--z-m", "100"}, "--beam-points"},
        {{"efficiency", "--method", "mc", "--mirror-points", "0", "--z-m", "100"},
         "--mirror-points"},
        {{"efficiency", "--method", "blur", "--details"}, "--details"},
        {{"design"}, "--mirror-diameter-m"},
        {with(kDesignArgs, {"--format", "csv"}), "--format"},
        {with(kDesignArgs, {"--numerical-aperture", "0.3"}), "--numerical-aperture"},
        {{"design", "--mirror-diameter-m", "0.4", "--core-diameter-m", "1e-3", "--beam-diameter-m",
          "0.05", "--obstruction-diameter-m", "0.05", "--beam-divergence-rad", "0.09e-3"},
         "--numerical-aperture"},
        {{"design", "--mirror-diameter-m", "0.4", "--numerical-aperture", "0.2",
          "--beam-diameter-m", "0.05", "--obstruction-diameter-m", "0.05", "--beam-divergence-rad",
          "0.09e-3"},
         "--core-diameter-m"},
        {{"design", "--mirror-diameter-m", "0.4", "--numerical-aperture", "0.2",
          "--core-diameter-m", "1e-3", "--obstruction-diameter-m", "0.05", "--beam-divergence-rad",
          "0.09e-3"},
         "--beam-diameter-m"},
        {{"design", "--mirror-diameter-m", "0.4", "--numerical-aperture", "0.2",
          "--core-diameter-m", "1e-3", "--beam-diameter-m", "0.05", "--beam-divergence-rad",
          "0.09e-3"},
         "--obstruction-diameter-m"},
        {{"design", "--mirror-diameter-m", "0.4", "--numerical-aperture", "0.2",
          "--core-diameter-m", "1e-3", "--beam-diameter-m", "0.05", "--obstruction-diameter-m",
          "0.05"},
         "--beam-divergence-rad"},
        {{"design", "--mirror-diameter-m", "0.4", "--numerical-aperture", "0", "--core-diameter-m",
          "1e-3", "--beam-diameter-m", "0.05", "--obstruction-diameter-m", "0.05",
          "--beam-divergence-rad", "0.09e-3"},
         "--numerical-aperture"},
        {{"design", "--mirror-diameter-m", "0.4", "--numerical-aperture", "1e-5",
          "--core-diameter-m", "1e-3", "--beam-diameter-m", "0.05", "--obstruction-diameter-m",
          "0.05", "--beam-divergence-rad", "0.09e-3"},
         "--numerical-aperture"},  // Eq. (27) gives f = 20 km
        {{"design", "--mirror-diameter-m", "0.4", "--numerical-aperture", "0.2",
          "--core-diameter-m", "1e-3", "--beam-diameter-m", "0.05", "--obstruction-diameter-m",
          "0.5", "--beam-divergence-rad", "0.09e-3"},
         "--obstruction-diameter-m"},
        {{"design", "--mirror-diameter-m", "-0.4", "--numerical-aperture", "0.2",
          "--core-diameter-m", "1e-3", "--beam-diameter-m", "0.05", "--obstruction-diameter-m",
          "0.05", "--beam-divergence-rad", "0.09e-3"},
         "--mirror-diameter-m"},
        {{"design", "--mirror-diameter-m", "0.4", "--numerical-aperture", "0.2",
          "--core-diameter-m", "1e-3", "--beam-diameter-m", "0.05", "--obstruction-diameter-m",
          "0.05", "--beam-divergence-rad", "1"},
         "--beam-divergence-rad"},
    };
    for (const auto& c : cases) {
        std::string cmd;
        for (const auto& a : c.args) cmd += " '" + a + "'";
        SCOPED_TRACE("lidar-model" + cmd);
        const ToolRun r = run_tool(c.args);
        EXPECT_EQ(r.status, 2);
        EXPECT_EQ(r.out, "");
        const auto lines = lines_of(r.err);
        ASSERT_EQ(lines.size(), 1u) << r.err;
        const std::string prefix =
            "lidar-model: error: " + (c.subject.empty() ? "" : c.subject + ": ");
        EXPECT_EQ(lines[0].rfind(prefix, 0), 0u) << lines[0];
        EXPECT_EQ(r.err.back(), '\n');
    }
}

// An option given in um is answered in um, whatever unit the model checks it in.
TEST(Errors, OutOfRangeMessagesSpeakTheOptionsUnit) {
    const std::vector<std::pair<std::vector<std::string>, std::string>> cases{
        {{"efficiency", "--q-um", "600000"},
         "--q-um: q_um = 600000 um is out of range: must be finite and in (-500000, 500000) um"},
        {{"efficiency", "--focal-length-m", "0.1", "--q-um", "60000", "--z-m", "50"},
         "--q-um: q_um = 60000 um is out of range: must be finite and in (-50000, 50000) um"},
        {{"efficiency", "--fiber-dx-um", "2e6"},
         "--fiber-dx-um: fiber_dx_um = 2000000 um is out of range: must be finite and in "
         "[-1000000, 1000000] um"},
        {{"efficiency", "--offset-y-um", "-1e9"},
         "--offset-y-um: offset_y_um = -1000000000 um is out of range: must be finite and in "
         "[-100000000, 100000000] um"},
        {{"plan", "--budget-shots", "1000", "--q-max-um", "-3000"},
         "--q-max-um: q_max_um = -3000 um is out of range: must be finite and > q_min"},
        {{"plan", "--budget-shots", "1000", "--wavelength-nm", "100"},
         "--wavelength-nm: wavelength_nm = 100 nm is out of range: must be finite and in "
         "[200, 2200] nm"},
    };
    for (const auto& [args, line] : cases) {
        const ToolRun r = run_tool(args);
        EXPECT_EQ(r.status, 2);
        EXPECT_EQ(r.err, "lidar-model: error: " + line + "\n");
    }
}

// ---------------------------------------------------------------------------------------
// Help

const std::map<std::string, std::vector<std::string>> kOptions{
    {"table1", {"--format", "--help"}},
    {"design",
     {"--mirror-diameter-m", "--numerical-aperture", "--core-diameter-m", "--beam-diameter-m",
      "--obstruction-diameter-m", "--beam-divergence-rad", "--format", "--help"}},
    {"efficiency",
     {"--mirror-diameter-m",
      "--focal-length-m",
      "--obstruction-diameter-m",
      "--beam-diameter-m",
      "--beam-divergence-rad",
      "--core-diameter-m",
      "--numerical-aperture",
      "--q-um",
      "--fiber-dx-um",
      "--fiber-dy-um",
      "--tilt-x-rad",
      "--tilt-y-rad",
      "--offset-x-um",
      "--offset-y-um",
      "--profile",
      "--truncation",
      "--z-m",
      "--method",
      "--tol",
      "--seed",
      "--beam-points",
      "--mirror-points",
      "--details",
      "--format",
      "--help"}},
};

TEST(Help, EveryFormPrintsToStdoutWithStatus0) {
    for (const auto& args :
         std::vector<std::vector<std::string>>{{"--help"},
                                               {"-h"},
                                               {"help"},
                                               {"help", "efficiency"},
                                               {"efficiency", "--help"},
                                               {"efficiency", "--z-m", "1", "--help"},
                                               {"design", "--help"},
                                               {"table1", "--help"}}) {
        const ToolRun r = run_tool(args);
        EXPECT_EQ(r.status, 0) << args[0];
        EXPECT_EQ(r.err, "");
        EXPECT_NE(r.out.find("Usage"), std::string::npos) << r.out;
    }
}

TEST(Help, DocumentsEveryOptionWithItsDefault) {
    const ToolRun all = run_tool({"--help"});
    ASSERT_EQ(all.status, 0);
    for (const auto& [command, options] : kOptions) {
        SCOPED_TRACE(command);
        const ToolRun r = run_tool({command, "--help"});
        ASSERT_EQ(r.status, 0);
        // --help has each command's section: its heading, then the command's own help
        // but for its "Usage:" and "Options:" lines (help2man's layout, tools/lidar-model).
        const std::size_t table = r.out.find("\nOptions:\n");
        ASSERT_NE(table, std::string::npos) << r.out;
        EXPECT_NE(all.out.find("\nCommand " + std::string(command) + ":\n"), std::string::npos);
        EXPECT_NE(all.out.find(r.out.substr(table + 10)), std::string::npos)
            << "--help includes each command's options";
        for (const auto& option : options) {
            const auto entry = help_entry(r.out, option);
            ASSERT_TRUE(entry.has_value()) << option << " missing from\n" << r.out;
            if (command == "efficiency" && option != "--details" && option != "--help") {
                EXPECT_NE(entry->find("(default "), std::string::npos) << *entry;
            }
            if (command == "design" && option != "--format" && option != "--help") {
                EXPECT_NE(entry->find("(required)"), std::string::npos) << *entry;
            }
        }
    }
    // Spot checks of units and defaults.
    const ToolRun eff = run_tool({"efficiency", "--help"});
    const auto entry = [&](const std::string& option) {
        return help_entry(eff.out, option).value_or("");
    };
    EXPECT_NE(entry("--focal-length-m").find("focal length f, m (default 1.00)"),
              std::string::npos);
    EXPECT_NE(entry("--z-m").find("m: "), std::string::npos) << entry("--z-m");
    EXPECT_NE(entry("--z-m").find("(default 3.75:15360:3.75)"), std::string::npos)
        << entry("--z-m");
    EXPECT_NE(entry("--beam-divergence-rad").find("rad (default 0.09e-3)"), std::string::npos);
    EXPECT_NE(entry("--tilt-y-rad").find("rad (default 0)"), std::string::npos);
    EXPECT_NE(entry("--q-um").find("um (> 0: beyond it) (default 2240)"), std::string::npos)
        << entry("--q-um");
    EXPECT_NE(entry("--fiber-dx-um").find("um (default 0)"), std::string::npos);
    // Every line fits a terminal.
    for (const auto& line : lines_of(all.out)) EXPECT_LE(line.size(), 100u) << line;
}

}  // namespace
