// lidar-model simulate, calibrate and plan as users run them: subprocesses whose files,
// stdout, stderr and exit status are checked. The library is linked here to recompute what
// the tool should print: where the tool only moves the library's numbers through a file
// and formats them, they must agree bit for bit, which also shows that the profiles file
// and the JSON output round-trip exactly.
//
// Statistical checks are deterministic: every simulated file is drawn from fixed seeds
// (profile k of `--seed S` with seed S + k), so a run either always passes or always fails.
//
// This translation unit compiles Boost.JSON's implementation for tools_tests (header-only).
#include <dirent.h>
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <boost/json/src.hpp>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <fstream>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "lidar/model/focus.hpp"
#include "lidar/model/parameters.hpp"
#include "lidar/model/plan.hpp"
#include "lidar/model/signal.hpp"
#include "tool_run.hpp"

namespace {

namespace lm = lidar::model;
namespace json = boost::json;

using lidar::tools_test::help_entry;
using lidar::tools_test::lines_of;
using lidar::tools_test::run_tool;
using lidar::tools_test::slurp;
using lidar::tools_test::ToolRun;

// ---------------------------------------------------------------------------------------
// JSON with exact numbers. Boost 1.81's parser can convert a decimal an ulp or two off, so
// bit-for-bit comparisons need std::from_chars; this handler builds Boost's DOM with it.

class ExactHandler {
  public:
    static constexpr std::size_t max_object_size = json::object::max_size();
    static constexpr std::size_t max_array_size = json::array::max_size();
    static constexpr std::size_t max_key_size = json::string::max_size();
    static constexpr std::size_t max_string_size = json::string::max_size();
    json::value_stack st;

    bool on_document_begin(json::error_code&) { return true; }
    bool on_document_end(json::error_code&) { return true; }
    bool on_object_begin(json::error_code&) { return true; }
    bool on_object_end(std::size_t n, json::error_code&) {
        st.push_object(n);
        return true;
    }
    bool on_array_begin(json::error_code&) { return true; }
    bool on_array_end(std::size_t n, json::error_code&) {
        st.push_array(n);
        return true;
    }
    bool on_key_part(json::string_view s, std::size_t, json::error_code&) {
        st.push_chars(s);
        return true;
    }
    bool on_key(json::string_view s, std::size_t, json::error_code&) {
        st.push_key(s);
        return true;
    }
    bool on_string_part(json::string_view s, std::size_t, json::error_code&) {
        st.push_chars(s);
        return true;
    }
    bool on_string(json::string_view s, std::size_t, json::error_code&) {
        st.push_string(s);
        return true;
    }
    bool on_number_part(json::string_view s, json::error_code&) {
        text_.append(s.data(), s.size());
        return true;
    }
    bool on_int64(std::int64_t i, json::string_view, json::error_code&) {
        text_.clear();
        st.push_int64(i);
        return true;
    }
    bool on_uint64(std::uint64_t u, json::string_view, json::error_code&) {
        text_.clear();
        st.push_uint64(u);
        return true;
    }
    bool on_double(double d, json::string_view s, json::error_code&) {
        text_.append(s.data(), s.size());
        double exact = d;
        (void)std::from_chars(text_.data(), text_.data() + text_.size(), exact);
        text_.clear();
        st.push_double(exact);
        return true;
    }
    bool on_bool(bool b, json::error_code&) {
        st.push_bool(b);
        return true;
    }
    bool on_null(json::error_code&) {
        st.push_null();
        return true;
    }
    bool on_comment_part(json::string_view, json::error_code&) { return true; }
    bool on_comment(json::string_view, json::error_code&) { return true; }

  private:
    std::string text_;
};

json::value parse(const std::string& text) {
    json::basic_parser<ExactHandler> p{json::parse_options{}};
    p.handler().st.reset();
    json::error_code ec;
    const std::size_t n = p.write_some(false, text.data(), text.size(), ec);
    if (ec || n != text.size()) {
        ADD_FAILURE() << "not one JSON document (" << ec.message() << " at byte " << n
                      << "): " << text.substr(0, 200);
        return nullptr;
    }
    return p.handler().st.release();
}

double num(const json::value& v) {
    if (v.is_double()) return v.get_double();
    if (v.is_int64()) return static_cast<double>(v.get_int64());
    if (v.is_uint64()) return static_cast<double>(v.get_uint64());
    ADD_FAILURE() << "not a number: " << json::serialize(v);
    return std::nan("");
}

double num(const json::value& obj, std::string_view key) {
    const json::value* v = obj.is_object() ? obj.get_object().if_contains(key) : nullptr;
    if (v == nullptr) {
        ADD_FAILURE() << "no key " << key << " in " << json::serialize(obj).substr(0, 200);
        return std::nan("");
    }
    return num(*v);
}

std::string str(const json::value& obj, std::string_view key) {
    const json::value* v = obj.is_object() ? obj.get_object().if_contains(key) : nullptr;
    if (v == nullptr || !v->is_string()) {
        ADD_FAILURE() << "no string " << key << " in " << json::serialize(obj).substr(0, 200);
        return "";
    }
    return std::string(v->get_string().c_str());
}

std::vector<std::string> keys_of(const json::value& obj) {
    std::vector<std::string> keys;
    for (const auto& kv : obj.get_object()) keys.emplace_back(kv.key());
    return keys;
}

// ---------------------------------------------------------------------------------------
// Files and runs

// Every file a test names here is removed when the test program ends.
std::vector<std::string>& created_files() {
    static std::vector<std::string> paths;
    return paths;
}

class RemoveCreatedFiles : public ::testing::Environment {
  public:
    void TearDown() override {
        for (const auto& path : created_files()) std::remove(path.c_str());
    }
};
[[maybe_unused]] ::testing::Environment* const kRemoveCreatedFiles =
    ::testing::AddGlobalTestEnvironment(new RemoveCreatedFiles);

std::string temp_path(const std::string& name) {
    const std::string path =
        ::testing::TempDir() + "lidar_focus_cli_" + std::to_string(::getpid()) + "_" + name;
    created_files().push_back(path);
    return path;
}

void write_text(const std::string& path, const std::string& text) {
    std::ofstream(path, std::ios::binary) << text;
}

bool exists(const std::string& path) {
    struct stat st {};
    return ::stat(path.c_str(), &st) == 0;
}

// Names in a directory that start with `prefix` (leftover temporary files).
std::vector<std::string> entries_starting_with(const std::string& dir, const std::string& prefix) {
    std::vector<std::string> names;
    if (DIR* d = ::opendir(dir.c_str())) {
        while (const dirent* e = ::readdir(d)) {
            const std::string name = e->d_name;
            if (name.rfind(prefix, 0) == 0) names.push_back(name);
        }
        ::closedir(d);
    }
    return names;
}

std::vector<std::string> with(std::vector<std::string> args, const std::vector<std::string>& more) {
    args.insert(args.end(), more.begin(), more.end());
    return args;
}

// The reference-scene run of the calibration tests: four positions around s0 = 1234 um,
// q = -0.5, 0, 0.5 and 1.5 mm.
const std::vector<std::string> kReferenceRun{
    "simulate", "--true-s0-um", "1234", "--positions-um", "734,1234,1734,2734", "--shots",
    "40000",    "--seed",       "7"};
const std::vector<double> kPositions{734, 1234, 1734, 2734};
// A cheaper file for tests of the file handling (two positions).
const std::vector<std::string> kSmallRun{"simulate",       "--true-s0-um", "1234",
                                         "--positions-um", "734,1734",     "--shots",
                                         "40000",          "--seed",       "3"};

// Runs simulate with --out `name` in the temporary directory; returns the file's path.
std::string simulate(const std::vector<std::string>& args, const std::string& name) {
    const std::string path = temp_path(name);
    const ToolRun r = run_tool(with(args, {"--out", path}));
    EXPECT_EQ(r.status, 0) << r.err;
    EXPECT_EQ(r.out, "");
    EXPECT_EQ(r.err, "");
    return path;
}

ToolRun calibrate(const std::string& path, const std::vector<std::string>& more = {}) {
    return run_tool(with({"calibrate", "--profiles", path}, more));
}

// The library's profiles for `scene` at the stage positions: q_k = sign (s_k - s0) (um),
// profile k drawn with seed + k, as simulate documents.
std::vector<lm::Profile> library_profiles(const lm::SignalScene& scene, double s0_um,
                                          const std::vector<double>& positions_um, int sign,
                                          std::uint64_t seed) {
    std::vector<lm::Profile> profiles;
    for (std::size_t k = 0; k < positions_um.size(); ++k) {
        lm::AlignmentValues a = scene.optics().alignment().values();
        a.q_m = static_cast<double>(sign) * (positions_um[k] - s0_um) * 1e-6;
        const lm::SignalScene at = scene.with_alignment(a);
        profiles.push_back(
            lm::simulate_profile(at, lm::expected_profile(at), seed + k, positions_um[k]));
    }
    return profiles;
}

// ---------------------------------------------------------------------------------------
// simulate

// Named as the configuration's keys and the options (docs/GLOSSARY.md).
const std::vector<std::string> kInstrumentKeys{"mirror_diameter_m",
                                               "focal_length_m",
                                               "obstruction_diameter_m",
                                               "core_diameter_m",
                                               "numerical_aperture",
                                               "beam_diameter_m",
                                               "beam_divergence_rad",
                                               "profile",
                                               "truncation",
                                               "detector",
                                               "pulse_length_m",
                                               "sample_interval_s",
                                               "wavelength_nm",
                                               "repetition_rate_hz",
                                               "sign"};

TEST(Simulate, WritesOneDocumentWithAProfilePerPositionAndTheTruth) {
    const std::string path = simulate(kReferenceRun, "reference.json");
    EXPECT_TRUE(entries_starting_with(
                    ::testing::TempDir(),
                    "lidar_focus_cli_" + std::to_string(::getpid()) + "_reference.json.tmp")
                    .empty())
        << "temporary file left behind";
    const json::value doc = parse(slurp(path));
    ASSERT_TRUE(doc.is_object());
    EXPECT_EQ(keys_of(doc),
              (std::vector<std::string>{"format", "version", "instrument", "profiles", "truth"}));
    EXPECT_EQ(str(doc, "format"), "lidar-focus-profiles");
    EXPECT_EQ(num(doc, "version"), 2.0);

    // The instrument is the reference scene's, as the estimator knows it.
    const json::value& in = doc.at("instrument");
    EXPECT_EQ(keys_of(in), kInstrumentKeys);
    const lm::SignalScene ref = lm::SignalScene::reference();
    const lm::FocusInstrument inst = lm::FocusInstrument::of(ref, +1);
    EXPECT_EQ(num(in, "mirror_diameter_m"), inst.optics.receiver().mirror_diameter_m());
    EXPECT_EQ(num(in, "focal_length_m"), inst.optics.receiver().focal_length_m());
    EXPECT_EQ(num(in, "obstruction_diameter_m"), inst.optics.receiver().obstruction_diameter_m());
    EXPECT_EQ(num(in, "core_diameter_m"), inst.optics.fiber().core_diameter_m());
    EXPECT_EQ(num(in, "numerical_aperture"), inst.optics.fiber().numerical_aperture());
    EXPECT_EQ(num(in, "beam_diameter_m"), inst.optics.beam().initial_diameter_m());
    EXPECT_EQ(num(in, "beam_divergence_rad"), inst.optics.beam().divergence_rad());
    EXPECT_EQ(str(in, "profile"), "gaussian");
    EXPECT_EQ(num(in, "truncation"), inst.optics.beam().truncation());
    EXPECT_EQ(num(in, "pulse_length_m"), inst.pulse_length_m);
    EXPECT_EQ(num(in, "sample_interval_s"), inst.sample_interval_s);
    EXPECT_EQ(num(in, "wavelength_nm"), 532.0);
    EXPECT_EQ(num(in, "repetition_rate_hz"), ref.laser().repetition_rate_hz());
    EXPECT_EQ(num(in, "sign"), 1.0);
    const json::value& det = in.at("detector");
    const auto& pc = std::get<lm::PhotonCountingDetector>(ref.detector());
    EXPECT_EQ(keys_of(det),
              (std::vector<std::string>{"kind", "efficiency", "dead_time_s", "dark_rate_hz"}));
    EXPECT_EQ(str(det, "kind"), "photon-counting");
    EXPECT_EQ(num(det, "efficiency"), pc.efficiency);
    EXPECT_EQ(num(det, "dead_time_s"), pc.dead_time_s);
    EXPECT_EQ(num(det, "dark_rate_hz"), pc.dark_rate_hz);

    const json::array& profiles = doc.at("profiles").get_array();
    ASSERT_EQ(profiles.size(), kPositions.size());
    for (std::size_t k = 0; k < profiles.size(); ++k) {
        SCOPED_TRACE("profile " + std::to_string(k));
        const json::value& p = profiles[k];
        EXPECT_EQ(keys_of(p), (std::vector<std::string>{"position_um", "shots", "bin_width_m",
                                                        "first_bin_range_m", "kind", "values"}));
        EXPECT_EQ(num(p, "position_um"), kPositions[k]);
        EXPECT_EQ(num(p, "shots"), 40000.0);
        EXPECT_EQ(num(p, "bin_width_m"), ref.sampling().bin_width_m());
        EXPECT_EQ(num(p, "first_bin_range_m"), ref.sampling().first_bin_range_m());
        EXPECT_EQ(str(p, "kind"), "photon-counting");
        EXPECT_EQ(p.at("values").get_array().size(), 4096u);
    }

    const json::value& truth = doc.at("truth");
    EXPECT_EQ(num(truth, "s0_um"), 1234.0);
    EXPECT_EQ(num(truth, "seed"), 7.0);
    for (const char* k :
         {"fiber_dx_um", "fiber_dy_um", "tilt_x_rad", "tilt_y_rad", "offset_x_um", "offset_y_um"}) {
        EXPECT_EQ(num(truth, k), 0.0) << k;
    }
    const json::array& seeds = truth.at("profile_seeds").get_array();
    ASSERT_EQ(seeds.size(), 4u);
    for (std::size_t k = 0; k < 4; ++k) EXPECT_EQ(num(seeds[k]), 7.0 + static_cast<double>(k));
    const json::value& scene = truth.at("scene");
    EXPECT_EQ(num(scene, "pulse_energy_j"), ref.laser().pulse_energy_J());
    EXPECT_EQ(num(scene, "station_altitude_m"), ref.atmosphere().station_altitude_m());
    EXPECT_EQ(num(scene, "sky_radiance_w_per_m2_sr_nm"), ref.sky().radiance_W_per_m2_sr_nm);
    const json::array& layers = scene.at("aerosol").get_array();
    ASSERT_EQ(layers.size(), ref.atmosphere().layers().size());
    EXPECT_EQ(str(layers[0], "kind"), "boundary-layer");
    EXPECT_EQ(num(layers[0], "top_m"), ref.atmosphere().layers()[0].top_m);
    EXPECT_EQ(num(layers[0], "edge_m"), ref.atmosphere().layers()[0].edge_m);
    EXPECT_EQ(num(layers[0], "extinction_per_m"), ref.atmosphere().layers()[0].extinction_per_m);

    // Profile k is the library's draw with seed 7 + k, value for value.
    const auto expected = library_profiles(ref, 1234.0, kPositions, +1, 7);
    for (std::size_t k = 0; k < profiles.size(); ++k) {
        const json::array& values = profiles[k].at("values").get_array();
        ASSERT_EQ(values.size(), expected[k].values.size());
        std::size_t differ = 0;
        for (std::size_t i = 0; i < values.size(); ++i)
            differ += num(values[i]) != expected[k].values[i];
        EXPECT_EQ(differ, 0u) << "profile " << k;
    }
}

TEST(Simulate, SameSeedSameFileOtherSeedOtherValues) {
    const std::string a = slurp(simulate(kSmallRun, "seed3a.json"));
    const std::string b = slurp(simulate(kSmallRun, "seed3b.json"));
    EXPECT_EQ(a, b);
    // --out - writes the same document to stdout.
    const ToolRun to_stdout = run_tool(with(kSmallRun, {"--out", "-"}));
    ASSERT_EQ(to_stdout.status, 0) << to_stdout.err;
    EXPECT_EQ(to_stdout.out, a);

    std::vector<std::string> other = kSmallRun;
    other.back() = "4";
    const std::string c = slurp(simulate(other, "seed4.json"));
    const json::value da = parse(a);
    const json::value dc = parse(c);
    EXPECT_EQ(json::serialize(da.at("instrument")), json::serialize(dc.at("instrument")));
    const json::array& pa = da.at("profiles").get_array();
    const json::array& pc = dc.at("profiles").get_array();
    ASSERT_EQ(pa.size(), 2u);
    ASSERT_EQ(pc.size(), 2u);
    for (std::size_t k = 0; k < 2; ++k) {
        const json::array& va = pa[k].at("values").get_array();
        const json::array& vc = pc[k].at("values").get_array();
        ASSERT_EQ(va.size(), vc.size());
        std::size_t differ = 0;
        for (std::size_t i = 0; i < va.size(); ++i) differ += num(va[i]) != num(vc[i]);
        EXPECT_GT(differ, va.size() / 4) << "profile " << k << " barely changed with the seed";
    }
}

TEST(Simulate, OptionsReachTheFile) {
    const std::string path =
        simulate({"simulate",
                  "--true-s0-um",
                  "-50",
                  "--positions-um",
                  "100",
                  "--shots",
                  "1000",
                  "--seed",
                  "1",
                  "--sign",
                  "-1",
                  "--mirror-diameter-m",
                  "0.3",
                  "--focal-length-m",
                  "0.9",
                  "--obstruction-diameter-m",
                  "0.04",
                  "--beam-diameter-m",
                  "0.03",
                  "--beam-divergence-rad",
                  "2e-4",
                  "--core-diameter-m",
                  "8e-4",
                  "--numerical-aperture",
                  "0.22",
                  "--profile",
                  "top-hat",
                  "--fiber-dx-um",
                  "100",
                  "--tilt-y-rad",
                  "2e-5",
                  "--wavelength-nm",
                  "1064",
                  "--pulse-energy-j",
                  "5e-6",
                  "--pulse-duration-s",
                  "5e-9",
                  "--repetition-rate-hz",
                  "2000",
                  "--sample-interval-s",
                  "50e-9",
                  "--bins",
                  "512",
                  "--detector",
                  "analog",
                  "--efficiency",
                  "0.2",
                  "--mv-per-photoelectron",
                  "2e-3",
                  "--noise-rms-mv",
                  "0.1",
                  "--adc-bits",
                  "14",
                  "--input-range-mv",
                  "1000",
                  "--sky-radiance-w-per-m2-sr-nm",
                  "0.05",
                  "--filter-bandwidth-nm",
                  "1",
                  "--station-altitude-m",
                  "1500",
                  "--aerosol",
                  "boundary-layer:0:1000:100:2e-4:40;cloud:3000:3500:50:1e-3:20"},
                 "options.json");
    const json::value doc = parse(slurp(path));
    const json::value& in = doc.at("instrument");
    EXPECT_EQ(num(in, "mirror_diameter_m"), 0.3);
    EXPECT_EQ(num(in, "focal_length_m"), 0.9);
    EXPECT_EQ(num(in, "obstruction_diameter_m"), 0.04);
    EXPECT_EQ(num(in, "beam_diameter_m"), 0.03);
    EXPECT_EQ(num(in, "beam_divergence_rad"), 2e-4);
    EXPECT_EQ(num(in, "core_diameter_m"), 8e-4);
    EXPECT_EQ(num(in, "numerical_aperture"), 0.22);
    EXPECT_EQ(str(in, "profile"), "top-hat");
    EXPECT_EQ(num(in, "wavelength_nm"), 1064.0);
    EXPECT_EQ(num(in, "repetition_rate_hz"), 2000.0);
    EXPECT_EQ(num(in, "sample_interval_s"), 50e-9);
    EXPECT_EQ(num(in, "pulse_length_m"), lm::Laser(1064e-9, 5e-6, 5e-9, 2000).pulse_length_m());
    EXPECT_EQ(num(in, "sign"), -1.0);
    const json::value& det = in.at("detector");
    EXPECT_EQ(keys_of(det), (std::vector<std::string>{"kind", "efficiency", "mv_per_photoelectron",
                                                      "excess_noise_factor", "noise_rms_mv",
                                                      "offset_mv", "adc_bits", "input_range_mv"}));
    EXPECT_EQ(str(det, "kind"), "analog");
    EXPECT_EQ(num(det, "efficiency"), 0.2);
    EXPECT_EQ(num(det, "mv_per_photoelectron"), 2e-3);
    EXPECT_EQ(num(det, "excess_noise_factor"), lm::AnalogDetector{}.excess_noise_factor);
    EXPECT_EQ(num(det, "noise_rms_mv"), 0.1);
    EXPECT_EQ(num(det, "offset_mv"), lm::AnalogDetector{}.offset_mV);
    EXPECT_EQ(num(det, "adc_bits"), 14.0);
    EXPECT_EQ(num(det, "input_range_mv"), 1000.0);

    const json::array& profiles = doc.at("profiles").get_array();
    ASSERT_EQ(profiles.size(), 1u);
    EXPECT_EQ(str(profiles[0], "kind"), "analog");
    EXPECT_EQ(num(profiles[0], "shots"), 1000.0);
    EXPECT_EQ(profiles[0].at("values").get_array().size(), 512u);

    const json::value& truth = doc.at("truth");
    EXPECT_EQ(num(truth, "fiber_dx_um"), 100.0);
    EXPECT_EQ(num(truth, "tilt_y_rad"), 2e-5);
    // sign -1: q = -(100 - -50) um.
    EXPECT_DOUBLE_EQ(num(truth.at("q_um").get_array()[0]), -(100.0 - -50.0));
    const json::value& scene = truth.at("scene");
    EXPECT_EQ(num(scene, "pulse_energy_j"), 5e-6);
    EXPECT_EQ(num(scene, "pulse_duration_s"), 5e-9);
    EXPECT_EQ(num(scene, "sky_radiance_w_per_m2_sr_nm"), 0.05);
    EXPECT_EQ(num(scene, "filter_bandwidth_nm"), 1.0);
    EXPECT_EQ(num(scene, "station_altitude_m"), 1500.0);
    const json::array& layers = scene.at("aerosol").get_array();
    ASSERT_EQ(layers.size(), 2u);
    EXPECT_EQ(str(layers[1], "kind"), "cloud");
    EXPECT_EQ(num(layers[1], "base_m"), 3000.0);
    EXPECT_EQ(num(layers[1], "top_m"), 3500.0);
    EXPECT_EQ(num(layers[1], "edge_m"), 50.0);
    EXPECT_EQ(num(layers[1], "extinction_per_m"), 1e-3);
    EXPECT_EQ(num(layers[1], "lidar_ratio_sr"), 20.0);

    const std::string clean =
        simulate({"simulate", "--true-s0-um", "0", "--positions-um", "0", "--shots", "10", "--seed",
                  "1", "--bins", "64", "--aerosol", "none"},
                 "clean.json");
    EXPECT_EQ(parse(slurp(clean)).at("truth").at("scene").at("aerosol").get_array().size(), 0u);
}

// One line on stderr naming the option, exit status 2, nothing on stdout, no file.
struct ErrorCase {
    std::vector<std::string> args;
    std::string subject;
};

void expect_usage_errors(const std::vector<ErrorCase>& cases) {
    for (const auto& c : cases) {
        std::string cmd;
        for (const auto& a : c.args) cmd += " '" + a + "'";
        SCOPED_TRACE("lidar-model" + cmd);
        const ToolRun r = run_tool(c.args);
        EXPECT_EQ(r.status, 2);
        EXPECT_EQ(r.out, "");
        const auto lines = lines_of(r.err);
        ASSERT_EQ(lines.size(), 1u) << r.err;
        EXPECT_EQ(lines[0].rfind("lidar-model: error: " + c.subject + ": ", 0), 0u) << lines[0];
    }
}

TEST(Simulate, ErrorsNameTheOptionAndLeaveNoFile) {
    const std::string out = temp_path("never.json");
    const std::vector<std::string> ok = with(kSmallRun, {"--out", out});
    const auto run = [&](const std::vector<std::string>& more) { return with(ok, more); };
    // ok with one option's value replaced.
    const auto replaced = [&](const std::string& option, const std::string& value) {
        std::vector<std::string> args = ok;
        *(std::find(args.begin(), args.end(), option) + 1) = value;
        return args;
    };
    const auto without = [&](const std::string& option) {
        std::vector<std::string> args = ok;
        const auto it = std::find(args.begin(), args.end(), option);
        args.erase(it, it + 2);
        return args;
    };
    expect_usage_errors({
        {without("--true-s0-um"), "--true-s0-um"},
        {without("--positions-um"), "--positions-um"},
        {without("--shots"), "--shots"},
        {without("--seed"), "--seed"},
        {without("--out"), "--out"},
        {replaced("--positions-um", ""), "--positions-um"},
        {replaced("--positions-um", "1,,2"), "--positions-um"},
        {replaced("--positions-um", "1,x"), "--positions-um"},
        {replaced("--positions-um", "nan"), "--positions-um"},
        {replaced("--positions-um", "1,inf"), "--positions-um"},
        {replaced("--positions-um", "734,600000"), "--positions-um"},  // q = 0.6 m > f/2
        {replaced("--true-s0-um", "-500000"), "--positions-um"},       // every q beyond f/2
        {replaced("--true-s0-um", "abc"), "--true-s0-um"},
        {replaced("--shots", "0"), "--shots"},
        {replaced("--shots", "2e9"), "--shots"},
        {replaced("--shots", "1.5"), "--shots"},
        {replaced("--seed", "-1"), "--seed"},
        {run({"--sign", "2"}), "--sign"},
        {run({"--sign", "0"}), "--sign"},
        {run({"--q-um", "1000"}), "--q-um"},  // the positions set q
        {run({"--focal-length-m", "0.001", "--mirror-diameter-m", "0.0005",
              "--obstruction-diameter-m", "0"}),
         "--positions-um"},  // f/2 = 0.5 mm
        {run({"--mirror-diameter-m", "0"}), "--mirror-diameter-m"},
        {run({"--fiber-dx-um", "2e6"}), "--fiber-dx-um"},
        {run({"--profile", "top-hat", "--truncation", "2"}), "--truncation"},
        {run({"--wavelength-nm", "100"}), "--wavelength-nm"},
        {run({"--wavelength", "532e-9"}), "--wavelength"},  // the names without a unit are gone
        {run({"--detector", "pc"}), "--detector"},
        {run({"--aerosol", "bl:0:1500:200:1e-4:50"}), "--aerosol"},
        {run({"--pulse-energy-j", "0"}), "--pulse-energy-j"},
        {run({"--pulse-duration-s", "-1e-9"}), "--pulse-duration-s"},
        {run({"--repetition-rate-hz", "0"}), "--repetition-rate-hz"},
        {run({"--sample-interval-s", "1"}), "--sample-interval-s"},
        {run({"--bins", "8"}), "--bins"},
        {run({"--bins", "65536", "--sample-interval-s", "1e-5"}), "--bins"},  // beyond 80 km
        {run({"--detector", "apd"}), "--detector"},
        {run({"--efficiency", "2"}), "--efficiency"},
        {run({"--dead-time-s", "-1e-9"}), "--dead-time-s"},
        {run({"--dark-rate-hz", "-1"}), "--dark-rate-hz"},
        {run({"--detector", "analog", "--dead-time-s", "1e-9"}), "--dead-time-s"},
        {run({"--detector", "analog", "--dark-rate-hz", "10"}), "--dark-rate-hz"},
        {run({"--mv-per-photoelectron", "1e-3"}),
         "--mv-per-photoelectron"},  // pc: analog settings are mistakes
        {run({"--noise-rms-mv", "0.1"}), "--noise-rms-mv"},
        {run({"--adc-bits", "14"}), "--adc-bits"},
        {run({"--input-range-mv", "100"}), "--input-range-mv"},
        {run({"--detector", "analog", "--mv-per-photoelectron", "0"}), "--mv-per-photoelectron"},
        {run({"--detector", "analog", "--noise-rms-mv", "-1"}), "--noise-rms-mv"},
        {run({"--detector", "analog", "--adc-bits", "4"}), "--adc-bits"},
        {run({"--detector", "analog", "--adc-bits", "4294967304"}), "--adc-bits"},  // 2^32 + 8
        {run({"--detector", "analog", "--input-range-mv", "0"}), "--input-range-mv"},
        {run({"--detector", "analog", "--efficiency", "0"}), "--efficiency"},
        {run({"--sky-radiance-w-per-m2-sr-nm", "-1"}), "--sky-radiance-w-per-m2-sr-nm"},
        {run({"--filter-bandwidth-nm", "0"}), "--filter-bandwidth-nm"},
        {run({"--station-altitude-m", "9000"}), "--station-altitude-m"},
        {run({"--aerosol", "boundary-layer:0:1500:200:1e-4"}), "--aerosol"},
        {run({"--aerosol", "fog:0:1500:200:1e-4:50"}), "--aerosol"},
        {run({"--aerosol", "boundary-layer:0:1500:200:x:50"}), "--aerosol"},
        {run({"--aerosol", "boundary-layer:100:1500:200:1e-4:50"}), "--aerosol"},  // base 0
        {run({"--aerosol", "boundary-layer:0:1500:200:1e-4:50;elevated:3000:2000:10:1e-4:50"}),
         "--aerosol"},
        {run({"--aerosol", ""}), "--aerosol"},
        {{"simulate", "--true-s0-um", "0", "--positions-um", "0", "--shots", "1", "--seed", "1",
          "--out", temp_path("no-such-dir") + "/profiles.json"},
         "--out"},
    });
    EXPECT_FALSE(exists(out));
    EXPECT_FALSE(exists(temp_path("no-such-dir")));
    EXPECT_TRUE(entries_starting_with(::testing::TempDir(),
                                      "lidar_focus_cli_" + std::to_string(::getpid()) + "_never")
                    .empty());
}

TEST(Simulate, AFailedRenameLeavesNothingBehind) {
    // FILE is a directory: the temporary file is written, the rename fails, and the
    // temporary file is removed again.
    const std::string dir = temp_path("a-directory");
    ASSERT_EQ(::mkdir(dir.c_str(), 0700), 0);
    const ToolRun r = run_tool({"simulate", "--true-s0-um", "0", "--positions-um", "0", "--shots",
                                "10", "--seed", "1", "--bins", "64", "--out", dir});
    EXPECT_EQ(r.status, 2);
    EXPECT_EQ(r.err.rfind("lidar-model: error: --out: ", 0), 0u) << r.err;
    EXPECT_TRUE(
        entries_starting_with(::testing::TempDir(),
                              "lidar_focus_cli_" + std::to_string(::getpid()) + "_a-directory.tmp")
            .empty());
    ::rmdir(dir.c_str());
}

// ---------------------------------------------------------------------------------------
// calibrate

// The API's names for the same quantities (chi2_per_dof, position_um, target_q_um, ...).
const std::vector<std::string> kCalibrateKeys{
    "s0_um",        "sigma_um", "crb_sigma_um",    "chi2",    "dof",
    "chi2_per_dof", "p_value",  "lateral_score_z", "verdict", "reason",
    "fit_bins",     "profiles", "targets"};

// The check the calibration is for: on the reference scene, with s0 = 1234 um and seed 7,
// the fit is ok, within 4 sigma of the truth, with a sigma within a factor 2 of the
// experiment design's bound for these positions and shots (focus_cramer_rao_um, the bound
// plan_focus_scan minimises). The tool's numbers are the library's fit of the library's
// draws, bit for bit, and its targets the library's operating points at that s0.
TEST(Calibrate, RecoversTheFocusOfTheReferenceScene) {
    const std::string path = simulate(kReferenceRun, "calibrate-reference.json");
    const ToolRun r = calibrate(path);
    ASSERT_EQ(r.status, 0) << r.err;
    EXPECT_EQ(r.err, "");
    ASSERT_EQ(lines_of(r.out).size(), 1u) << "one JSON object on one line";
    const json::value out = parse(r.out);
    ASSERT_TRUE(out.is_object());
    EXPECT_EQ(keys_of(out), kCalibrateKeys);

    const double s0 = num(out, "s0_um");
    const double sigma = num(out, "sigma_um");
    EXPECT_EQ(str(out, "verdict"), "ok") << r.out;
    EXPECT_TRUE(out.at("reason").is_null());
    EXPECT_GT(sigma, 0.0);
    EXPECT_LT(std::abs(s0 - 1234.0), 4.0 * sigma) << "s0 = " << s0 << " +- " << sigma;
    const lm::SignalScene ref = lm::SignalScene::reference();
    const double bound =
        lm::focus_cramer_rao_um(ref, +1, 1234.0, kPositions, std::vector<std::uint64_t>(4, 40000));
    EXPECT_GT(sigma, bound / 2.0) << "design bound " << bound;
    EXPECT_LT(sigma, bound * 2.0) << "design bound " << bound;

    const lm::FocusFit fit = lm::fit_focus(lm::FocusInstrument::of(ref, +1),
                                           library_profiles(ref, 1234.0, kPositions, +1, 7));
    EXPECT_EQ(s0, fit.s0_um);
    EXPECT_EQ(sigma, fit.sigma_um);
    EXPECT_EQ(num(out, "crb_sigma_um"), fit.crb_sigma_um);
    EXPECT_EQ(num(out, "chi2"), fit.chi2);
    EXPECT_EQ(num(out, "dof"), fit.dof);
    EXPECT_EQ(num(out, "chi2_per_dof"), fit.chi2_dof);
    EXPECT_EQ(num(out, "p_value"), fit.p_value);
    EXPECT_EQ(num(out, "lateral_score_z"), fit.lateral_score_z);
    EXPECT_EQ(str(out, "verdict"), std::string(lm::to_string(fit.verdict)));
    EXPECT_EQ(num(out, "fit_bins"), static_cast<double>(fit.fit_bins));
    const json::array& profiles = out.at("profiles").get_array();
    ASSERT_EQ(profiles.size(), fit.profiles.size());
    for (std::size_t k = 0; k < profiles.size(); ++k) {
        SCOPED_TRACE("profile " + std::to_string(k));
        EXPECT_EQ(keys_of(profiles[k]),
                  (std::vector<std::string>{"position_um", "q_um", "scale", "background",
                                            "background_sigma", "saturated_bins"}));
        EXPECT_EQ(num(profiles[k], "position_um"), kPositions[k]);
        EXPECT_EQ(num(profiles[k], "q_um"), fit.profiles[k].q_m * 1e6);
        EXPECT_EQ(num(profiles[k], "scale"), fit.profiles[k].scale);
        EXPECT_EQ(num(profiles[k], "background"), fit.profiles[k].background);
        EXPECT_EQ(num(profiles[k], "saturated_bins"),
                  static_cast<double>(fit.profiles[k].saturated_bins));
    }

    // Targets at the printed s0 (the default window and limit; no --target-q-um: no given-q
    // target).
    const json::value& targets = out.at("targets");
    EXPECT_EQ(keys_of(targets),
              (std::vector<std::string>{"infinity", "max-capture", "dynamic-range"}));
    const lm::Scene optics = lm::FocusInstrument::of(ref).optics;
    for (const auto mode :
         {lm::TargetMode::infinity, lm::TargetMode::max_capture, lm::TargetMode::dynamic_range}) {
        const std::string name(lm::to_string(mode));
        SCOPED_TRACE(name);
        const lm::OperatingPoint p = lm::operating_point(optics, s0, +1, lm::TargetRequest{mode});
        const json::value& t = targets.at(name);
        EXPECT_EQ(num(t, "target_q_um"), p.q_m * 1e6);
        EXPECT_EQ(num(t, "target_position_um"), p.stage_position_um);
        ASSERT_TRUE(p.full_capture_m.has_value());
        EXPECT_EQ(num(t, "full_capture_m"), *p.full_capture_m);
        if (mode == lm::TargetMode::max_capture) {
            ASSERT_TRUE(p.paper_q_m.has_value());
            EXPECT_EQ(num(t, "paper_q_um"), *p.paper_q_m * 1e6);
        }
        if (mode == lm::TargetMode::dynamic_range) {
            ASSERT_TRUE(p.dynamic_range.has_value());
            EXPECT_EQ(num(t, "dynamic_range"), *p.dynamic_range);
            EXPECT_LE(*p.dynamic_range, 1000.0);
        }
    }
}

TEST(Calibrate, NeverReadsTheTruth) {
    const std::string path = simulate(kSmallRun, "truth.json");
    const ToolRun original = calibrate(path);
    ASSERT_EQ(original.status, 0) << original.err;

    json::value doc = parse(slurp(path));
    ASSERT_TRUE(doc.get_object().erase("truth") == 1);
    const std::string deleted = temp_path("truth-deleted.json");
    write_text(deleted, json::serialize(doc));
    const ToolRun without = calibrate(deleted);
    ASSERT_EQ(without.status, 0) << without.err;
    EXPECT_EQ(without.out, original.out);

    // A truth that contradicts everything, read from standard input.
    doc.get_object()["truth"] = json::parse(
        R"({"s0_um":-99999,"seed":"none","fiber_dx_um":5e5,"scene":null,"q_um":[1,2,3]})");
    const std::string altered = temp_path("truth-altered.json");
    write_text(altered, json::serialize(doc));
    const ToolRun changed = run_tool({"calibrate", "--profiles", "-"}, altered);
    ASSERT_EQ(changed.status, 0) << changed.err;
    EXPECT_EQ(changed.out, original.out);
}

// A profiles file as the previous release wrote it (version 1: the paper's symbols as
// keys, "tophat", "photon_counting", mV in the analog keys, stage_position_um) still
// calibrates, to the same numbers as its version-2 twin.
TEST(Calibrate, ReadsVersion1Files) {
    struct Variant {
        std::string name;
        std::vector<std::string> options;
    };
    for (const Variant& variant :
         {Variant{"photon-counting", {}},
          Variant{"analog", {"--detector", "analog", "--mv-per-photoelectron", "5e-3"}},
          Variant{"top-hat", {"--profile", "top-hat"}}}) {
        SCOPED_TRACE(variant.name);
        const bool analog = variant.name == "analog";
        const std::string path = simulate(with(kSmallRun, variant.options), "v2-" + variant.name);
        const ToolRun current = calibrate(path);
        ASSERT_EQ(current.status, 0) << current.err;

        json::value doc = parse(slurp(path));
        auto& top = doc.get_object();
        top["version"] = 1;
        auto& in = top["instrument"].get_object();
        const auto rename = [](json::object& o, std::string_view from, std::string_view to) {
            ASSERT_TRUE(o.contains(from)) << from;
            o[to] = o[from];
            o.erase(from);
        };
        rename(in, "mirror_diameter_m", "D_m");
        rename(in, "focal_length_m", "f_m");
        rename(in, "obstruction_diameter_m", "Do_m");
        rename(in, "core_diameter_m", "df_m");
        rename(in, "numerical_aperture", "na");
        rename(in, "beam_diameter_m", "Dt_m");
        rename(in, "beam_divergence_rad", "theta_rad");
        if (variant.name == "top-hat") {
            EXPECT_EQ(str(in, "profile"), "top-hat");
            in["profile"] = "tophat";
        }
        in["wavelength_m"] = num(in, "wavelength_nm") * 1e-9;
        in.erase("wavelength_nm");
        auto& det = in["detector"].get_object();
        if (analog) {
            rename(det, "mv_per_photoelectron", "mV_per_photoelectron");
            rename(det, "noise_rms_mv", "noise_rms_mV");
            rename(det, "offset_mv", "offset_mV");
            rename(det, "input_range_mv", "input_range_mV");
        } else {
            det["kind"] = "photon_counting";
        }
        for (auto& p : top["profiles"].get_array()) {
            rename(p.get_object(), "position_um", "stage_position_um");
            if (!analog) p.get_object()["kind"] = "photon_counting";
        }
        const std::string v1 = temp_path("v1-" + variant.name);
        write_text(v1, json::serialize(doc));
        const ToolRun old = calibrate(v1);
        ASSERT_EQ(old.status, 0) << old.err;
        EXPECT_EQ(old.out, current.out);

        // A version-1 file with a version-2 name is missing its version-1 key.
        in["mirror_diameter_m"] = in["D_m"];
        in.erase("D_m");
        write_text(v1, json::serialize(doc));
        const ToolRun mixed = calibrate(v1);
        EXPECT_EQ(mixed.status, 2);
        EXPECT_NE(mixed.err.find("instrument.D_m: missing"), std::string::npos) << mixed.err;
    }
}

TEST(Calibrate, SignMinusOneRoundTrip) {
    // The stage runs the other way: s = 1734 .. -266 put the fiber at q = -0.5 .. 1.5 mm.
    const std::string path =
        simulate({"simulate", "--true-s0-um", "1234", "--positions-um", "1734,1234,734,-266",
                  "--shots", "40000", "--seed", "11", "--sign", "-1"},
                 "sign.json");
    EXPECT_EQ(num(parse(slurp(path)).at("instrument"), "sign"), -1.0);
    const ToolRun r = calibrate(path);
    ASSERT_EQ(r.status, 0) << r.err;
    const json::value out = parse(r.out);
    const double s0 = num(out, "s0_um");
    const double sigma = num(out, "sigma_um");
    EXPECT_EQ(str(out, "verdict"), "ok") << r.out;
    EXPECT_LT(std::abs(s0 - 1234.0), 4.0 * sigma) << "s0 = " << s0 << " +- " << sigma;
    const std::vector<double> positions{1734, 1234, 734, -266};
    const json::array& profiles = out.at("profiles").get_array();
    ASSERT_EQ(profiles.size(), 4u);
    for (std::size_t k = 0; k < 4; ++k) {
        EXPECT_DOUBLE_EQ(num(profiles[k], "q_um"), -1.0 * (positions[k] - s0)) << k;
    }
    // The operating points move the stage the other way too: s = s0 - q (in um).
    const json::value& mc = out.at("targets").at("max-capture");
    EXPECT_GT(num(mc, "target_q_um"), 0.0);
    EXPECT_DOUBLE_EQ(num(mc, "target_position_um"), s0 + -1.0 * num(mc, "target_q_um"));
}

TEST(Calibrate, AnalogDetectorRoundTrip) {
    // A PMT gain of 5e-3 mV per photoelectron puts the near-field signal well above the
    // ADC's steps and below its full scale.
    const std::string path =
        simulate(with(kReferenceRun, {"--detector", "analog", "--mv-per-photoelectron", "5e-3"}),
                 "analog.json");
    const json::value doc = parse(slurp(path));
    EXPECT_EQ(str(doc.at("instrument").at("detector"), "kind"), "analog");
    EXPECT_EQ(str(doc.at("profiles").get_array()[0], "kind"), "analog");
    const ToolRun r = calibrate(path);
    ASSERT_EQ(r.status, 0) << r.err;
    const json::value out = parse(r.out);
    const double s0 = num(out, "s0_um");
    const double sigma = num(out, "sigma_um");
    EXPECT_LT(std::abs(s0 - 1234.0), 4.0 * sigma) << "s0 = " << s0 << " +- " << sigma;
    for (const auto& p : out.at("profiles").get_array()) EXPECT_EQ(num(p, "saturated_bins"), 0.0);

    lm::AnalogDetector detector;
    detector.mV_per_photoelectron = 5e-3;
    const lm::SignalScene scene = lm::SignalScene::reference().with_detector(detector);
    const lm::FocusFit fit = lm::fit_focus(lm::FocusInstrument::of(scene, +1),
                                           library_profiles(scene, 1234.0, kPositions, +1, 7));
    EXPECT_EQ(s0, fit.s0_um);
    EXPECT_EQ(sigma, fit.sigma_um);
    EXPECT_EQ(num(out, "chi2"), fit.chi2);
    EXPECT_EQ(str(out, "verdict"), std::string(lm::to_string(fit.verdict)));
}

TEST(Calibrate, ATargetWithoutASolutionIsReportedNotFatal) {
    const std::string path = simulate(kSmallRun, "targets.json");
    // No q meets a dynamic range of 1.0001 over 100 m .. 5 km; |q| = 0.6 m is beyond f/2.
    const std::vector<std::string> more{"--max-dynamic-range", "1.0001", "--target-q-um", "600000"};
    const ToolRun r = calibrate(path, more);
    ASSERT_EQ(r.status, 0) << r.err;
    const json::value out = parse(r.out);
    const json::value& targets = out.at("targets");
    EXPECT_EQ(keys_of(targets),
              (std::vector<std::string>{"infinity", "max-capture", "dynamic-range", "given-q"}));
    EXPECT_EQ(keys_of(targets.at("dynamic-range")), std::vector<std::string>{"error"});
    EXPECT_EQ(keys_of(targets.at("given-q")), std::vector<std::string>{"error"});
    const double s0 = num(out, "s0_um");
    const lm::Scene optics = lm::FocusInstrument::of(lm::SignalScene::reference()).optics;
    try {
        (void)lm::operating_point(
            optics, s0, +1,
            lm::TargetRequest{.mode = lm::TargetMode::dynamic_range, .max_dynamic_range = 1.0001});
        ADD_FAILURE() << "the library found a q for a dynamic range of 1.0001";
    } catch (const lm::ParameterError& e) {
        EXPECT_EQ(str(targets.at("dynamic-range"), "error"), e.what());
    }
    // The q the user typed in um is reported in um.
    EXPECT_EQ(str(targets.at("given-q"), "error"),
              "target_q_um = 600000 um is out of range: must be |q| < f/2");
    EXPECT_EQ(num(targets.at("infinity"), "target_position_um"), s0);

    // The same as text: aligned "key value" lines.
    const ToolRun text = calibrate(path, with(more, {"--format", "text"}));
    ASSERT_EQ(text.status, 0) << text.err;
    std::map<std::string, std::string> values;
    std::size_t column = 0;
    for (const auto& line : lines_of(text.out)) {
        const auto space = line.find(' ');
        ASSERT_NE(space, std::string::npos) << line;
        const auto value = line.find_first_not_of(' ', space);
        if (column == 0) column = value;
        EXPECT_EQ(value, column) << "not aligned: " << line;
        values[line.substr(0, space)] = line.substr(value);
    }
    EXPECT_EQ(values["verdict"], str(out, "verdict"));
    EXPECT_EQ(values["reason"], "-");
    EXPECT_NEAR(std::stod(values["s0_um"]), s0, 1e-5 * std::abs(s0) + 1e-9);
    EXPECT_EQ(values["profiles[1].position_um"], "1734");
    EXPECT_EQ(values["targets.infinity.target_q_um"], "0");
    EXPECT_EQ(values["targets.dynamic-range.error"], str(targets.at("dynamic-range"), "error"));
    EXPECT_EQ(values.count("targets.given-q.error"), 1u);
    EXPECT_EQ(values.count("targets.max-capture.paper_q_um"), 1u);
}

// Each broken file: exit 2, one line naming --profiles, the file and the place.
TEST(Calibrate, MalformedFilesNameThePlace) {
    const std::string good_path = simulate(kSmallRun, "malformed-base.json");
    const std::string good = slurp(good_path);
    const json::value base = parse(good);

    struct Case {
        std::string name;
        std::string text;
        std::string place;  // must appear in the message
    };
    std::vector<Case> cases;
    const auto edited = [&](const std::string& name, const std::string& place, auto&& edit) {
        json::value doc = base;
        edit(doc);
        cases.push_back({name, json::serialize(doc), place});
    };
    const auto profile = [](json::value& doc, std::size_t k) -> json::object& {
        return doc.at("profiles").get_array()[k].get_object();
    };

    cases.push_back({"not-json", "hello\n", "line 1, column 1 (byte 0): not valid JSON"});
    cases.push_back({"empty", "", "line 1, column 1 (byte 0): not valid JSON"});
    {
        // Cut in the middle of the second profile's values: the parser reaches the end.
        const std::string cut =
            good.substr(0, good.find("\"values\":[", good.find("\"position_um\":1734")) + 40);
        const auto lines = static_cast<std::size_t>(std::count(cut.begin(), cut.end(), '\n'));
        const std::size_t column = cut.size() - cut.rfind('\n');
        cases.push_back({"truncated", cut,
                         "line " + std::to_string(lines + 1) + ", column " +
                             std::to_string(column) + " (byte " + std::to_string(cut.size()) +
                             "): not valid JSON: incomplete JSON"});
    }
    {
        // NaN is not JSON: the message points at it.
        std::string text = good;
        const std::size_t at = text.find("\"values\":[") + 10;
        const std::size_t end = text.find(',', at);
        text.replace(at, end - at, "NaN");
        const auto line = static_cast<std::size_t>(std::count(
                              text.begin(), text.begin() + static_cast<std::ptrdiff_t>(at), '\n')) +
                          1;
        const std::size_t column = at - text.rfind('\n', at);
        cases.push_back({"nan", text,
                         "line " + std::to_string(line) + ", column " + std::to_string(column) +
                             " (byte " + std::to_string(at) + "): not valid JSON"});
    }
    {
        // Beyond the range of a double: valid JSON, but no number the profile can hold.
        std::string text = good;
        const std::size_t at = text.find("\"values\":[") + 10;
        text.replace(at, text.find(',', at) - at, "1e999");
        cases.push_back({"huge", text, "profiles[0].values[0]: expected a finite number"});
    }
    cases.push_back({"trailing", good + "{}", "more text after the document"});
    cases.push_back({"array", "[1,2]", "document: expected an object, got an array"});
    edited("format", "format: expected \"lidar-focus-profiles\"",
           [](json::value& d) { d.get_object()["format"] = "something-else"; });
    edited("version", "version: 3 is not supported (this tool reads versions 1 to 2)",
           [](json::value& d) { d.get_object()["version"] = 3; });
    edited("no-profiles", "profiles: missing",
           [](json::value& d) { d.get_object().erase("profiles"); });
    edited("no-instrument", "instrument: missing",
           [](json::value& d) { d.get_object().erase("instrument"); });
    edited("profiles-object", "profiles: expected an array, got an object",
           [](json::value& d) { d.get_object()["profiles"] = json::object(); });
    edited("value-string", "profiles[1].values[17]: expected a number, got a string",
           [&](json::value& d) { profile(d, 1)["values"].get_array()[17] = "x"; });
    edited("value-negative", "profiles[1].values[5]: -3 is negative",
           [&](json::value& d) { profile(d, 1)["values"].get_array()[5] = -3; });
    edited("bins-mismatch", "profiles[1].values: 4095 bins, but profiles[0] has 4096",
           [&](json::value& d) { profile(d, 1)["values"].get_array().pop_back(); });
    edited("shots-fraction", "profiles[0].shots: expected a whole number",
           [&](json::value& d) { profile(d, 0)["shots"] = 2.5; });
    edited("shots-zero", "profiles[1].shots: 0 is out of range",
           [&](json::value& d) { profile(d, 1)["shots"] = 0; });
    edited("no-position", "profiles[1].position_um: missing",
           [&](json::value& d) { profile(d, 1).erase("position_um"); });
    edited("kind", "profiles[0].kind: \"analog\" differs from the instrument's detector",
           [&](json::value& d) { profile(d, 0)["kind"] = "analog"; });
    edited("sign", "instrument.sign: expected +1 or -1",
           [](json::value& d) { d.at("instrument").get_object()["sign"] = 2; });
    edited("mirror", "instrument.mirror_diameter_m: D = -1 is out of range",
           [](json::value& d) { d.at("instrument").get_object()["mirror_diameter_m"] = -1; });
    edited("mirror-type", "instrument.mirror_diameter_m: expected a number, got null",
           [](json::value& d) { d.at("instrument").get_object()["mirror_diameter_m"] = nullptr; });
    edited("beam-profile", "instrument.profile: expected \"gaussian\" or \"top-hat\"",
           [](json::value& d) { d.at("instrument").get_object()["profile"] = "flat"; });
    edited("beam-profile-v1", "instrument.profile: expected \"gaussian\" or \"top-hat\"",
           [](json::value& d) { d.at("instrument").get_object()["profile"] = "tophat"; });
    edited("detector-kind", "instrument.detector.kind: expected \"photon-counting\" or \"analog\"",
           [](json::value& d) { d.at("instrument").at("detector").get_object()["kind"] = "pmt"; });
    edited("old-name", "instrument.mirror_diameter_m: missing", [](json::value& d) {
        auto& in = d.at("instrument").get_object();
        in["D_m"] = in["mirror_diameter_m"];
        in.erase("mirror_diameter_m");
    });
    edited(
        "detector-value", "instrument.detector: detector.dead_time_s = 1 is out of range",
        [](json::value& d) { d.at("instrument").at("detector").get_object()["dead_time_s"] = 1; });
    edited("pulse", "instrument.pulse_length_m: -1 is out of range",
           [](json::value& d) { d.at("instrument").get_object()["pulse_length_m"] = -1; });
    edited("interval", "instrument.sample_interval_s: sample_interval = 0 is out of range",
           [](json::value& d) { d.at("instrument").get_object()["sample_interval_s"] = 0; });
    // Consistency across profiles is the estimator's check (FocusInputError).
    edited("one-profile", "at least two profiles",
           [](json::value& d) { d.at("profiles").get_array().pop_back(); });
    edited("same-position", "two distinct stage positions",
           [&](json::value& d) { profile(d, 1)["position_um"] = 734; });

    for (const Case& c : cases) {
        SCOPED_TRACE(c.name);
        const std::string path = temp_path("malformed-" + c.name + ".json");
        write_text(path, c.text);
        const ToolRun r = calibrate(path);
        EXPECT_EQ(r.status, 2);
        EXPECT_EQ(r.out, "");
        const auto lines = lines_of(r.err);
        ASSERT_EQ(lines.size(), 1u) << r.err;
        EXPECT_EQ(lines[0].rfind("lidar-model: error: --profiles: '" + path + "': ", 0), 0u)
            << lines[0];
        EXPECT_NE(lines[0].find(c.place), std::string::npos) << lines[0];
    }
}

TEST(Calibrate, ErrorsNameTheOption) {
    const std::string path = temp_path("exists.json");
    write_text(path, "{}");
    expect_usage_errors({
        {{"calibrate"}, "--profiles"},
        {{"calibrate", "--profiles", temp_path("does-not-exist.json")}, "--profiles"},
        {{"calibrate", "--profiles", ::testing::TempDir()}, "--profiles"},  // a directory
        {{"calibrate", "--profiles", path, "--format", "csv"}, "--format"},
        {{"calibrate", "--profiles", path, "--target-q-um", "x"}, "--target-q-um"},
        {{"calibrate", "--profiles", path, "--q", "1e-3"}, "--q"},  // gone: --target-q-um
        {{"calibrate", "--profiles", path, "--window-min-m", "0"}, "--window-min-m"},
        {{"calibrate", "--profiles", path, "--window-max-m", "50"}, "--window-max-m"},
        {{"calibrate", "--profiles", path, "--max-dynamic-range", "1"}, "--max-dynamic-range"},
        {{"calibrate", "--profiles", path, "--truth"}, "--truth"},
    });
}

// ---------------------------------------------------------------------------------------
// plan

TEST(Plan, PrintsTheLibrarysDesign) {
    const std::vector<std::string> args{"plan", "--budget-shots",  "160000", "--s0-guess-um",
                                        "1000", "--max-positions", "3",      "--q-step-um",
                                        "500"};
    const ToolRun r = run_tool(args);
    ASSERT_EQ(r.status, 0) << r.err;
    EXPECT_EQ(r.err, "");
    const json::value out = parse(r.out);
    EXPECT_EQ(keys_of(out),
              (std::vector<std::string>{"positions_um", "shots", "q_um", "expected_sigma_um",
                                        "instrument_time_s", "sigma_by_positions_um"}));
    const json::array& positions = out.at("positions_um").get_array();
    const json::array& shots = out.at("shots").get_array();
    const json::array& q = out.at("q_um").get_array();
    EXPECT_GE(positions.size(), 2u);
    EXPECT_LE(positions.size(), 3u);
    ASSERT_EQ(shots.size(), positions.size());
    ASSERT_EQ(q.size(), positions.size());
    double total = 0.0;
    for (std::size_t i = 0; i < positions.size(); ++i) {
        total += num(shots[i]);
        EXPECT_NEAR(num(positions[i]), 1000.0 + num(q[i]), 1e-6);
    }
    EXPECT_LE(total, 160000.0);
    EXPECT_GT(num(out, "expected_sigma_um"), 0.0);
    EXPECT_EQ(num(out, "instrument_time_s"), total / 4000.0);
    EXPECT_EQ(keys_of(out.at("sigma_by_positions_um")), (std::vector<std::string>{"2", "3"}));

    const lm::FocusPlan plan = lm::plan_focus_scan(
        lm::SignalScene::reference(),
        lm::PlanOptions{
            .budget_shots = 160000, .s0_guess_um = 1000.0, .q_step_m = 0.5e-3, .max_positions = 3});
    ASSERT_EQ(positions.size(), plan.positions_um.size());
    for (std::size_t i = 0; i < positions.size(); ++i) {
        EXPECT_EQ(num(positions[i]), plan.positions_um[i]);
        EXPECT_EQ(num(shots[i]), static_cast<double>(plan.shots[i]));
        EXPECT_EQ(num(q[i]), plan.q_m[i] * 1e6);
    }
    EXPECT_EQ(num(out, "expected_sigma_um"), plan.expected_sigma_um);
    EXPECT_EQ(num(out.at("sigma_by_positions_um"), "2"), plan.sigma_by_positions_um[0]);
    EXPECT_EQ(num(out.at("sigma_by_positions_um"), "3"), plan.sigma_by_positions_um[1]);

    const ToolRun text = run_tool(with(args, {"--format", "text", "--sign", "-1"}));
    ASSERT_EQ(text.status, 0) << text.err;
    const auto lines = lines_of(text.out);
    ASSERT_EQ(lines.size(), 7u) << text.out;
    EXPECT_EQ(lines[0].rfind("positions_um ", 0), 0u);
    EXPECT_EQ(lines[3].rfind("expected_sigma_um ", 0), 0u);
    EXPECT_EQ(lines[6].rfind("sigma_by_positions_um[3] ", 0), 0u);
}

TEST(Plan, ErrorsNameTheOption) {
    const std::vector<std::string> ok{"plan", "--budget-shots", "1000"};
    expect_usage_errors({
        {{"plan"}, "--budget-shots"},
        {with(ok, {"--budget-shots", "2000"}), "--budget-shots"},  // twice
        {{"plan", "--budget-shots", "100"}, "--budget-shots"},     // < 2 * --min-shots
        {with(ok, {"--max-positions", "1"}), "--max-positions"},
        {with(ok, {"--max-positions", "11"}), "--max-positions"},
        {with(ok, {"--sign", "0"}), "--sign"},
        {with(ok, {"--s0-guess-um", "nan"}), "--s0-guess-um"},
        {with(ok, {"--q-min-um", "-600000"}), "--q-min-um"},
        {with(ok, {"--q-max-um", "-3000"}), "--q-max-um"},
        {with(ok, {"--q-step-um", "0"}), "--q-step-um"},
        {with(ok, {"--q-min", "-2e-3"}), "--q-min"},  // the names without a unit are gone
        {with(ok, {"--min-shots", "0"}), "--min-shots"},
        {with(ok, {"--format", "csv"}), "--format"},
        {with(ok, {"--fiber-dx-um", "100"}),
         "--fiber-dx-um"},  // the design assumes a coaxial receiver
        {with(ok, {"--shots", "10"}), "--shots"},
        {with(ok, {"--bins", "8"}), "--bins"},
        {with(ok, {"--detector", "photon-counting", "--adc-bits", "12"}), "--adc-bits"},
    });
}

// ---------------------------------------------------------------------------------------
// Help

const std::vector<std::string> kOpticsOptions{
    "--mirror-diameter-m",   "--focal-length-m",  "--obstruction-diameter-m", "--beam-diameter-m",
    "--beam-divergence-rad", "--core-diameter-m", "--numerical-aperture",     "--profile",
    "--truncation"};
const std::vector<std::string> kMisalignmentOptions{"--fiber-dx-um", "--fiber-dy-um",
                                                    "--tilt-x-rad",  "--tilt-y-rad",
                                                    "--offset-x-um", "--offset-y-um"};
const std::vector<std::string> kSignalOptions{"--wavelength-nm",
                                              "--pulse-energy-j",
                                              "--pulse-duration-s",
                                              "--repetition-rate-hz",
                                              "--sample-interval-s",
                                              "--bins",
                                              "--detector",
                                              "--efficiency",
                                              "--dead-time-s",
                                              "--dark-rate-hz",
                                              "--mv-per-photoelectron",
                                              "--noise-rms-mv",
                                              "--adc-bits",
                                              "--input-range-mv",
                                              "--sky-radiance-w-per-m2-sr-nm",
                                              "--filter-bandwidth-nm",
                                              "--station-altitude-m",
                                              "--aerosol"};

std::vector<std::string> joined(std::initializer_list<std::vector<std::string>> parts) {
    std::vector<std::string> all;
    for (const auto& p : parts) all.insert(all.end(), p.begin(), p.end());
    return all;
}

TEST(Help, EveryFocusCommandListsEveryOption) {
    const std::map<std::string, std::vector<std::string>> options{
        {"simulate", joined({kOpticsOptions,
                             kMisalignmentOptions,
                             kSignalOptions,
                             {"--true-s0-um", "--positions-um", "--shots", "--seed", "--sign",
                              "--out", "--help"}})},
        {"calibrate",
         {"--profiles", "--licel", "--positions-um", "--dataset", "--config", "--format",
          "--target-q-um", "--window-min-m", "--window-max-m", "--max-dynamic-range", "--help"}},
        {"plan",
         joined({kOpticsOptions,
                 kSignalOptions,
                 {"--budget-shots", "--s0-guess-um", "--sign", "--max-positions", "--q-min-um",
                  "--q-max-um", "--q-step-um", "--min-shots", "--format", "--help"}})},
    };
    const ToolRun all = run_tool({"--help"});
    ASSERT_EQ(all.status, 0);
    for (const auto& [command, list] : options) {
        SCOPED_TRACE(command);
        const ToolRun r = run_tool({command, "--help"});
        ASSERT_EQ(r.status, 0);
        EXPECT_EQ(r.err, "");
        // --help has each command's section: its heading, then the command's own help
        // but for its "Usage:" and "Options:" lines (help2man's layout, tools/lidar-model).
        const std::size_t table = r.out.find("\nOptions:\n");
        ASSERT_NE(table, std::string::npos) << r.out;
        EXPECT_NE(all.out.find("\nCommand " + std::string(command) + ":\n"), std::string::npos);
        EXPECT_NE(all.out.find(r.out.substr(table + 10)), std::string::npos)
            << "--help includes each command's options";
        EXPECT_NE(all.out.find("  lidar-model " + command + " "), std::string::npos);
        std::size_t entries = 0;
        for (const auto& line : lines_of(r.out)) entries += line.rfind("  --", 0) == 0;
        EXPECT_EQ(entries, list.size()) << "options in --help but not in the test's list";
        for (const auto& option : list) {
            EXPECT_TRUE(help_entry(r.out, option).has_value()) << option << " missing from\n"
                                                               << r.out;
        }
    }
    for (const auto& line : lines_of(all.out)) EXPECT_LE(line.size(), 100u) << line;

    // Units and defaults of the signal options (the reference scene's).
    const ToolRun sim = run_tool({"simulate", "--help"});
    const auto entry = [&](const std::string& option) {
        return help_entry(sim.out, option).value_or("");
    };
    EXPECT_NE(entry("--wavelength-nm").find("nm (also the atmosphere's) (default 532)"),
              std::string::npos)
        << entry("--wavelength-nm");
    EXPECT_NE(entry("--pulse-energy-j").find("J (default 2e-6)"), std::string::npos);
    EXPECT_NE(entry("--repetition-rate-hz").find("Hz (default 4000)"), std::string::npos);
    EXPECT_NE(entry("--sky-radiance-w-per-m2-sr-nm").find("W/(m2 sr nm)"), std::string::npos);
    EXPECT_NE(entry("--filter-bandwidth-nm").find("nm (default 0.5)"), std::string::npos);
    EXPECT_NE(entry("--efficiency").find("5e-4 with photon-counting, 0.1 with analog"),
              std::string::npos);
    EXPECT_NE(entry("--fiber-dx-um").find("um (default 0)"), std::string::npos);
    EXPECT_NE(entry("--true-s0-um").find("um (required)"), std::string::npos);
    EXPECT_NE(entry("--seed").find("N + k"), std::string::npos);
    const ToolRun cal = run_tool({"calibrate", "--help"});
    EXPECT_NE(cal.out.find("never \"truth\""), std::string::npos);

    // efficiency keeps --q-um and gains none of the signal options.
    const ToolRun eff = run_tool({"efficiency", "--help"});
    EXPECT_TRUE(help_entry(eff.out, "--q-um").has_value());
    for (const auto& option : kSignalOptions) {
        EXPECT_FALSE(help_entry(eff.out, option).has_value()) << option;
    }
}

}  // namespace
