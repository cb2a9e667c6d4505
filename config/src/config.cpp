// The configuration parser: TOML text -> toml++ document -> --set overrides -> typed Config.
// With src/section.cpp, the only translation units of the project that include toml++.
//
// Reading is done by Section (lidar/config/section.hpp), a view of one TOML table that knows
// the keys asked of it: every read registers its key (so an unknown key can be reported with
// the list of allowed ones), checks the type and the range, and writes the value it settled
// on (the file's or the default) into a mirror table, which becomes Config::effective_toml.
// The drivers read their own tables through the same API (lidar/drivers/registry.hpp). After a section's
// own checks the drivers' and the model's validation runs on the typed values; their
// std::invalid_argument (model::ParameterError is one) becomes a ConfigError at the
// section's header.
//
// Errors: everything here throws ConfigError, and only that.
#include <fmt/format.h>
#include <toml++/toml.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <fstream>
#include <initializer_list>
#include <lidar/config/config.hpp>
#include <lidar/config/text_file.hpp>
#include <limits>
#include <span>
#include <sstream>
#include <unordered_map>
#include <utility>

#include "readers.hpp"
#include "section_impl.hpp"

namespace lidar::config {

// readers.hpp
std::string detail::unclean_path(const std::string& path) {
    if (path.empty() || path.front() != '/') return "must be an absolute path";
    for (const auto& part : std::filesystem::path(path)) {
        if (part == "..") return "must not contain \"..\" components";
        if (part == ".") return "must not contain \".\" components";
    }
    return {};
}

namespace {

using detail::unclean_path;

// ------------------------------------------------------------------------------------------
// --set overrides

std::string trim(std::string_view s) {
    const auto b = s.find_first_not_of(" \t");
    if (b == std::string_view::npos) return {};
    const auto e = s.find_last_not_of(" \t");
    return std::string(s.substr(b, e - b + 1));
}

// The value of an override as a TOML value; what does not parse as one is a bare string.
toml::table override_value(const std::string& value) {
    try {
        toml::table doc =
            toml::parse(std::string_view("v = " + value), std::string_view(kOverrideFile));
        if (doc.size() == 1 && doc.contains("v")) return doc;
    } catch (const toml::parse_error&) {
        // not a TOML value: an unquoted string
    }
    toml::table doc;
    doc.insert("v", value);
    return doc;
}

void apply_override(toml::table& root, const std::string& text, int index, Context& ctx) {
    const Origin origin{kOverrideFile, 1, index};
    const auto eq = text.find('=');
    if (eq == std::string::npos) fail(origin, text, "expected section.key=value");
    const std::string key = trim(std::string_view(text).substr(0, eq));
    const std::string value = trim(std::string_view(text).substr(eq + 1));
    std::vector<std::string> parts;
    for (std::size_t b = 0;;) {
        const auto e = key.find('.', b);
        parts.push_back(key.substr(b, e == std::string::npos ? std::string::npos : e - b));
        if (e == std::string::npos) break;
        b = e + 1;
    }
    for (const auto& p : parts) {
        if (p.empty()) fail(origin, key, "expected a dotted key like section.key");
    }

    toml::node* cur = &root;
    std::string walked;
    for (std::size_t i = 0; i + 1 < parts.size(); ++i) {
        const std::string& part = parts[i];
        if (auto* t = cur->as_table()) {
            toml::node* next = t->get(part);
            if (next == nullptr) {
                auto [it, inserted] = t->insert_or_assign(part, toml::table{});
                (void)inserted;
                next = &it->second;
                ctx.mark_override(*next, index);
            }
            cur = next;
        } else if (auto* a = cur->as_array()) {
            if (part.find_first_not_of("0123456789") != std::string::npos) {
                fail(origin, key,
                     fmt::format("{} is an array: the next part of the key must be an index "
                                 "(0 for the first table)",
                                 walked));
            }
            const auto idx = static_cast<std::size_t>(std::stoull(part));
            if (idx < a->size()) {
                cur = a->get(idx);
            } else if (idx == a->size()) {
                a->push_back(toml::table{});
                cur = &a->back();
                ctx.mark_override(*cur, index);
            } else {
                fail(origin, key,
                     fmt::format("index {} is out of range: {} has {} elements (index {} appends "
                                 "one)",
                                 idx, walked, a->size(), a->size()));
            }
        } else {
            fail(origin, key, fmt::format("{} is a {}, not a table", walked, type_name(*cur)));
        }
        walked += (walked.empty() ? "" : ".") + part;
    }
    auto* target = cur->as_table();
    if (target == nullptr)
        fail(origin, key, fmt::format("{} is a {}, not a table", walked, type_name(*cur)));
    toml::table doc = override_value(value);
    doc.get("v")->visit([&](auto& concrete) {
        auto [it, inserted] = target->insert_or_assign(parts.back(), std::move(concrete));
        (void)inserted;
        ctx.mark_override(it->second, index);
    });
}

// ------------------------------------------------------------------------------------------
// The sections

const Names<drivers::Axis> kAxes = {
    {"z", drivers::Axis::z},     {"x", drivers::Axis::x},      {"y", drivers::Axis::y},
    {"tip", drivers::Axis::tip}, {"tilt", drivers::Axis::tilt}};

void read_motion(Section& s, drivers::AxisMotionSettings& m) {
    const drivers::AxisMotionSettings d;
    m.min_um = s.number("min_um", d.min_um, closed(-1e6, 1e6, "um"));
    m.max_um = s.number("max_um", d.max_um, closed(-1e6, 1e6, "um"));
    m.backlash_um = s.number("backlash_um", d.backlash_um, closed(0, 1e5, "um"));
    m.approach = s.choice<drivers::ApproachSide>("approach", d.approach,
                                                 {{"positive", drivers::ApproachSide::positive},
                                                  {"negative", drivers::ApproachSide::negative}});
    m.deadband_um = s.number("deadband_um", d.deadband_um, above(0, 1e4, "um"));
    m.max_retries = s.integer_as<int>("max_retries", d.max_retries, 0, 20);
    m.poll_period = s.millis("poll_ms", d.poll_period, 1, 10'000);
    m.move_timeout = s.millis("move_timeout_ms", d.move_timeout, 1, 3'600'000);
    m.home_timeout = s.millis("home_timeout_ms", d.home_timeout, 1, 3'600'000);
    m.stall_time = s.millis("stall_ms", d.stall_time, 1, 600'000);
    m.reconnect_initial = s.millis("reconnect_initial_ms", d.reconnect_initial, 1, 600'000);
    m.reconnect_max = s.millis("reconnect_max_ms", d.reconnect_max, 1, 3'600'000);
}

// The driver of one device: `driver` names one of the registry's entries (required), and
// that entry reads its own table (e.g. [stage.axis.modbus]). The selected driver's table is
// read even when absent (its defaults apply); the others only when present, so that a file
// may keep the settings of another driver at hand, and they are checked all the same.
// `before_tables` runs between the choice and the tables (the caller's own keys, finish()).
template <class Configured, class Entry, class F>
DriverChoice<Configured> read_driver(Section& s, std::span<const Entry* const> entries,
                                     const drivers::ReadContext& ctx, F&& before_tables) {
    std::vector<std::string_view> names;
    for (const Entry* e : entries) {
        names.push_back(e->name);
        s.allow({e->table});
    }
    const std::size_t chosen = s.choice_index("driver", std::nullopt, names);
    before_tables();
    DriverChoice<Configured> d;
    d.name = std::string(entries[chosen]->name);
    d.backend = std::string(entries[chosen]->backend);
    for (std::size_t i = 0; i < entries.size(); ++i) {
        const Entry& e = *entries[i];
        if (i != chosen && !s.has(e.table)) continue;
        Section table = s.sub(e.table);
        auto settings = e.read(table, ctx);
        if (i == chosen) d.settings = std::move(settings);
    }
    return d;
}

AxisConfig read_axis(Section& s, const model::SignalScene& scene) {
    AxisConfig a;
    a.motion.axis = s.choice<drivers::Axis>("axis", std::nullopt, kAxes);
    const drivers::ReadContext ctx{&scene, a.motion.axis};
    a.driver = read_driver<drivers::AxisDriverConfig>(s, drivers::stage_drivers(), ctx, [&] {
        read_motion(s, a.motion);
        s.finish();
        s.checked([&] { a.motion.validate(); });
    });
    return a;
}

StageConfig read_stage(Section& top, const model::SignalScene& scene) {
    const bool present = top.has("stage");
    Section s = top.sub("stage");
    std::vector<Section> tables = s.tables("axis");
    s.finish();
    StageConfig stage;
    std::vector<std::string> seen(5);  // by drivers::Axis
    for (auto& t : tables) {
        AxisConfig a = read_axis(t, scene);
        auto& first = seen[static_cast<std::size_t>(a.motion.axis)];
        if (!first.empty()) {
            t.fail_key("axis", fmt::format("duplicate axis {} (already configured by {})",
                                           drivers::to_string(a.motion.axis), first));
        }
        first = t.path();
        stage.axes.push_back(std::move(a));
    }
    if (seen[0].empty()) {
        const std::string msg =
            "a z (focus) axis is required: add [[stage.axis]] with axis = \"z\"";
        if (!present) fail(Origin{top.where().file, 0, 0}, "stage.axis", msg);
        s.fail_key("axis", msg);
    }
    // The lateral actuator (focus.align) is a pair: x with y (a fiber stage), or tip with
    // tilt (a beam-steering mirror), never both.
    const auto pair = [&](std::size_t a, std::size_t b, const char* what) {
        if (seen[a].empty() != seen[b].empty()) {
            s.fail_key("axis", fmt::format("{} needs both axes: {} is configured without {}", what,
                                           drivers::to_string(static_cast<drivers::Axis>(
                                               seen[a].empty() ? b : a)),
                                           drivers::to_string(static_cast<drivers::Axis>(
                                               seen[a].empty() ? a : b))));
        }
    };
    pair(1, 2, "a fiber centring stage");
    pair(3, 4, "a beam-steering mirror");
    if (!seen[1].empty() && !seen[3].empty()) {
        s.fail_key("axis",
                   "one lateral actuator at a time: x and y (fiber stage) or tip and tilt "
                   "(steering mirror), not both");
    }
    std::stable_sort(stage.axes.begin(), stage.axes.end(), [](const auto& x, const auto& y) {
        return static_cast<int>(x.motion.axis) < static_cast<int>(y.motion.axis);
    });
    return stage;
}

TriggerConfig read_trigger(Section& top) {
    Section s = top.sub("trigger");
    TriggerConfig t;
    t.driver = read_driver<drivers::TriggerDriverConfig>(s, drivers::trigger_drivers(), {},
                                                         [&] { s.finish(); });
    return t;
}

AcquisitionConfig read_acquisition(Section& top, double laser_rate_hz, double max_rate_hz) {
    Section s = top.sub("acquisition");
    AcquisitionConfig a;
    a.shots = s.integer_as<std::uint32_t>("shots", a.shots, 1, 10'000'000);
    a.rate_hz = s.number("rate_hz", laser_rate_hz, above(0, 1e6, "Hz"));
    if (a.rate_hz > max_rate_hz) {
        s.fail_key("rate_hz",
                   fmt::format("value {} is out of range; allowed range: (0, {}] Hz (the "
                               "trigger's max_rate_hz)",
                               num(a.rate_hz), num(max_rate_hz)));
    }
    a.timeout_margin = s.number("timeout_margin", a.timeout_margin, closed(1, 100));
    a.record = s.flag("record", a.record);
    s.finish();
    return a;
}

SiteConfig read_site(Section& top) {
    Section s = top.sub("site");
    SiteConfig site;
    site.name = s.text("name", site.name);
    if (site.name.empty() || site.name.size() > 8) {
        s.fail_key("name", fmt::format("\"{}\" must have 1 to 8 characters (the Licel file's "
                                       "site field)",
                                       site.name));
    }
    for (const char ch : site.name) {
        if (ch == '/' || ch == '"' || static_cast<unsigned char>(ch) <= ' ' ||
            static_cast<unsigned char>(ch) >= 0x7F) {
            s.fail_key("name", fmt::format("\"{}\" must be printable ASCII without spaces, '/' "
                                           "or '\"'",
                                           site.name));
        }
    }
    site.altitude_m = s.number("altitude_m", site.altitude_m, closed(-500, 9999, "m"));
    site.latitude_deg = s.number("latitude_deg", site.latitude_deg, closed(-90, 90, "deg"));
    site.longitude_deg = s.number("longitude_deg", site.longitude_deg, closed(-180, 180, "deg"));
    site.zenith_deg = s.number("zenith_deg", site.zenith_deg, closed(0, 180, "deg"));
    site.azimuth_deg =
        s.number("azimuth_deg", site.azimuth_deg, Range{0, 360, false, true, "deg"});
    s.finish();
    return site;
}

model::Atmosphere read_atmosphere(Section& top, double wavelength_m) {
    Section s = top.sub("atmosphere");
    enum class Kind : std::uint8_t { reference, custom };
    const Kind kind = s.choice<Kind>("model", Kind::reference,
                                     {{"reference", Kind::reference}, {"custom", Kind::custom}});
    if (kind == Kind::reference) {
        s.finish();
        // The reference boundary layer and station, at the configured laser wavelength.
        const model::Atmosphere ref = model::Atmosphere::reference();
        return s.checked([&] {
            return model::Atmosphere(wavelength_m, ref.station_altitude_m(), ref.layers());
        });
    }
    const double station = s.number("station_altitude_m", 100.0, closed(-500, 6000, "m"));
    std::vector<model::AerosolLayer> layers;
    for (auto& l : s.tables("layer")) {
        using K = model::AerosolLayer::Kind;
        model::AerosolLayer a;
        a.kind = l.choice<K>("kind", std::nullopt,
                             {{"boundary-layer", K::boundary_layer},
                              {"elevated", K::elevated},
                              {"cloud", K::cloud}});
        a.base_m = l.number("base_m", 0.0, closed(0, 50'000, "m"));
        a.top_m = l.number("top_m", a.top_m, closed(0, 50'000, "m"));
        a.edge_m = l.number("edge_m", a.edge_m, closed(0, 50'000, "m"));
        a.extinction_per_m =
            l.number("extinction_per_m", a.extinction_per_m, closed(0, 0.1, "1/m"));
        a.lidar_ratio_sr = l.number("lidar_ratio_sr", a.lidar_ratio_sr, closed(1, 200, "sr"));
        l.finish();
        layers.push_back(a);
    }
    s.finish();
    return s.checked([&] { return model::Atmosphere(wavelength_m, station, layers); });
}

model::Detector read_detector(Section& top, std::vector<std::pair<std::string, Origin>>& where) {
    Section s = top.sub("detector");
    where.emplace_back("detector", s.where());
    const auto kind =
        s.choice<model::DetectorKind>("kind", model::DetectorKind::photon_counting,
                                      {{"photon-counting", model::DetectorKind::photon_counting},
                                       {"analog", model::DetectorKind::analog}});
    model::Detector result;
    if (kind == model::DetectorKind::photon_counting) {
        model::PhotonCountingDetector d;
        d.efficiency = s.number("efficiency", d.efficiency, above(0, 1));
        d.dead_time_s = s.number("dead_time_s", d.dead_time_s, closed(0, 1e-6, "s"));
        d.dark_rate_hz = s.number("dark_rate_hz", d.dark_rate_hz, closed(0, 1e7, "Hz"));
        result = d;
    } else {
        model::AnalogDetector d;
        d.efficiency = s.number("efficiency", d.efficiency, above(0, 1));
        d.mV_per_photoelectron =
            s.number("mv_per_photoelectron", d.mV_per_photoelectron, above(0, 1e3, "mV"));
        d.excess_noise_factor =
            s.number("excess_noise_factor", d.excess_noise_factor, closed(1, 10));
        d.noise_rms_mV = s.number("noise_rms_mv", d.noise_rms_mV, closed(0, 1e3, "mV"));
        d.offset_mV = s.number("offset_mv", d.offset_mV, closed(-1e3, 1e3, "mV"));
        d.adc_bits = s.integer_as<unsigned>("adc_bits", d.adc_bits, 8, 24);
        d.input_range_mV = s.number("input_range_mv", d.input_range_mV, above(0, 1e4, "mV"));
        result = d;
    }
    s.finish();
    return result;
}

CalibrationConfig read_calibration(Section& top, const model::SignalScene& scene,
                                   const drivers::AxisMotionSettings& z) {
    Section s = top.sub("calibration");
    CalibrationConfig c;
    const double f = scene.optics().receiver().focal_length_m();
    c.channel = s.text("channel", c.channel);
    c.positions_um = s.numbers("positions_um", closed(-1e6, 1e6, "um"));
    for (std::size_t i = 0; i < c.positions_um.size(); ++i) {
        const double p = c.positions_um[i];
        if (p < z.min_um || p > z.max_um) {
            s.fail_key("positions_um",
                       fmt::format("positions_um[{}] = {} um lies outside the z axis soft limits "
                                   "[{}, {}] um",
                                   i, num(p), num(z.min_um), num(z.max_um)));
        }
    }
    if (c.positions_um.size() == 1)
        s.fail_key("positions_um",
                   "needs at least 2 positions (or none: planned from budget_shots)");
    c.shots_per_position =
        s.integer_as<std::uint32_t>("shots_per_position", c.shots_per_position, 1, 10'000'000);
    auto& p = c.plan;
    p.min_shots = s.integer_as<std::uint64_t>("min_shots", p.min_shots, 1, 1'000'000'000);
    p.budget_shots =
        s.integer_as<std::uint64_t>("budget_shots", p.budget_shots, 2, 1'000'000'000'000);
    if (p.budget_shots < 2 * p.min_shots) {
        s.fail_key("budget_shots",
                   fmt::format("value {} is out of range; allowed range: [{}, 1e12] (at least "
                               "2 * min_shots)",
                               p.budget_shots, 2 * p.min_shots));
    }
    p.s0_guess_um = s.number("s0_guess_um", p.s0_guess_um, closed(-1e6, 1e6, "um"));
    p.sign = s.sign("sign", p.sign);
    // The q range was given in mm before q had one unit everywhere: name the new key.
    for (const auto& [old_key, new_key] :
         {std::pair{"q_min_mm", "q_min_um"}, std::pair{"q_max_mm", "q_max_um"},
          std::pair{"q_step_mm", "q_step_um"}}) {
        if (s.has(old_key))
            s.fail_key(old_key, fmt::format("renamed to {} (in um: 1 mm = 1000 um)", new_key));
    }
    // q in um, as everywhere people type it (target_q_um, the API's q_um); the plan's in m.
    const Range q_um = open(-0.5e6 * f, 0.5e6 * f, "um (|q| < f/2)");
    p.q_min_m = 1e-6 * s.number("q_min_um", 1e6 * p.q_min_m, q_um);
    p.q_max_m = 1e-6 * s.number("q_max_um", 1e6 * p.q_max_m, q_um);
    if (!(p.q_max_m > p.q_min_m))
        s.fail_key("q_max_um",
                   fmt::format("must be greater than q_min_um = {}", num(1e6 * p.q_min_m)));
    const double span_um = 1e6 * (p.q_max_m - p.q_min_m);
    p.q_step_m = 1e-6 * s.number("q_step_um", 1e6 * p.q_step_m,
                                 closed(span_um / 200.0, span_um, "um (2 to 200 candidates)"));
    p.max_positions = s.integer_as<std::size_t>("max_positions", p.max_positions, 2, 10);
    std::vector<std::pair<std::string_view, model::TargetMode>> targets;
    for (const model::TargetMode m : model::kTargetModes)
        targets.emplace_back(model::to_string(m), m);
    c.target = s.choice<model::TargetMode>("target", c.target, targets);
    c.target_q_um =
        s.number("target_q_um", c.target_q_um, open(-0.5e6 * f, 0.5e6 * f, "um (|q| < f/2)"));
    c.settle_s = s.number("settle_s", c.settle_s, closed(0, 60, "s"));
    c.window_min_m = s.number("window_min_m", c.window_min_m, open(f, 1e5, "m (above f)"));
    c.window_max_m = s.number("window_max_m", c.window_max_m, open(c.window_min_m, 1e5, "m"));
    c.max_dynamic_range = s.number("max_dynamic_range", c.max_dynamic_range, open(1, 1e12));
    s.finish();
    return c;
}

MonitorConfig read_monitor(Section& top) {
    Section s = top.sub("monitor");
    MonitorConfig m;
    auto& o = m.options;
    m.enabled = s.flag("enabled", m.enabled);
    m.realign = s.flag("realign", m.realign);
    o.drift_threshold_um =
        s.number("drift_threshold_um", o.drift_threshold_um, above(0, 1e5, "um"));
    o.typical_sigma_um = s.number("typical_sigma_um", o.typical_sigma_um, above(0, 1e5, "um"));
    o.cycle_s = s.number("cycle_s", o.cycle_s, above(0, 86'400, "s"));
    o.false_alarms_per_hour =
        s.number("false_alarms_per_hour", o.false_alarms_per_hour, above(0, 60, "per hour"));
    o.lateral_excess_sigma =
        s.number("lateral_excess_sigma", o.lateral_excess_sigma, above(0, 100));
    m.dither_um = s.number("dither_um", m.dither_um, above(0, 1e4, "um"));
    m.shots_per_position =
        s.integer_as<std::uint32_t>("shots_per_position", m.shots_per_position, 1, 10'000'000);
    s.finish();
    s.checked([&] { (void)model::MisalignmentMonitor(o); });
    return m;
}

AlignmentConfig read_alignment(Section& top, const model::SignalScene& scene) {
    Section s = top.sub("alignment");
    AlignmentConfig a;
    const double f = scene.optics().receiver().focal_length_m();
    a.limit_um = s.number("limit_um", a.limit_um, above(0, 1e4, "um"));
    a.max_rounds = s.integer_as<std::uint32_t>("max_rounds", a.max_rounds, 1, 20);
    a.min_shots = s.integer_as<std::uint64_t>("min_shots", a.min_shots, 1, 1'000'000'000);
    a.budget_shots =
        s.integer_as<std::uint64_t>("budget_shots", a.budget_shots, 5, 1'000'000'000'000);
    if (a.budget_shots < 5 * a.min_shots) {
        s.fail_key("budget_shots",
                   fmt::format("value {} is out of range; allowed range: [{}, 1e12] (at least "
                               "5 * min_shots: five positions)",
                               a.budget_shots, 5 * a.min_shots));
    }
    a.max_offset_um = s.number("max_offset_um", a.max_offset_um, above(0, 1e5, "um"));
    a.steps_um = s.numbers("steps_um", Range{0, 1e4, true, false, "um"}, a.steps_um);
    if (a.steps_um.empty()) s.fail_key("steps_um", "needs at least one step");
    a.q_um = s.numbers("q_um", open(-0.1e6 * f, 0.1e6 * f, "um (|q| < f/10)"), a.q_um);
    if (a.q_um.empty()) s.fail_key("q_um", "needs at least one offset");
    s.finish();
    return a;
}

ApiConfig read_api(Section& top) {
    Section s = top.sub("api");
    ApiConfig a;
    a.unix_socket = s.text("unix_socket", a.unix_socket);
    if (a.unix_socket.size() > 107)
        s.fail_key("unix_socket", "must be an absolute path of at most 107 characters");
    if (const auto why = unclean_path(a.unix_socket); !why.empty()) s.fail_key("unix_socket", why);
    // The mode: an octal string ("0660") or a TOML integer (0o660); emitted as a string.
    unsigned mode = a.socket_mode;
    if (s.is_string("socket_mode")) {
        const std::string text = s.text("socket_mode", "");
        if (text.empty() || text.size() > 4 ||
            text.find_first_not_of("01234567") != std::string::npos ||
            std::stoul(text, nullptr, 8) > 0777) {
            s.fail_key("socket_mode", fmt::format("value \"{}\" is out of range; allowed range: "
                                                  "octal \"0000\" to \"0777\"",
                                                  text));
        }
        mode = static_cast<unsigned>(std::stoul(text, nullptr, 8));
    } else {
        mode = s.integer_as<unsigned>("socket_mode", mode, 0, 0777);
    }
    a.socket_mode = mode;
    s.emit("socket_mode", fmt::format("{:04o}", mode));
    a.socket_group = s.text("socket_group", a.socket_group);
    a.tcp_enabled = s.flag("tcp_enabled", a.tcp_enabled);
    a.tcp_address = s.text("tcp_address", a.tcp_address);
    a.tcp_port = s.integer_as<int>("tcp_port", a.tcp_port, 1, 65535);
    a.operator_token_file = s.text("operator_token_file", a.operator_token_file);
    if (!a.operator_token_file.empty()) {
        if (const auto why = unclean_path(a.operator_token_file); !why.empty())
            s.fail_key("operator_token_file", why);
    }
    a.max_message_bytes = s.integer_as<std::size_t>("max_message_bytes", a.max_message_bytes, 1024,
                                                    16 << 20, "bytes");
    a.max_clients = s.integer_as<std::size_t>("max_clients", a.max_clients, 1, 4096);
    a.max_tcp_clients = s.integer_as<std::size_t>("max_tcp_clients", a.max_tcp_clients, 1, 4096);
    a.max_tcp_clients_per_address = s.integer_as<std::size_t>(
        "max_tcp_clients_per_address", a.max_tcp_clients_per_address, 1, 4096);
    a.max_queued_messages =
        s.integer_as<std::size_t>("max_queued_messages", a.max_queued_messages, 1, 1'000'000);
    a.max_queued_bytes = s.integer_as<std::size_t>("max_queued_bytes", a.max_queued_bytes,
                                                   64 << 10, 1 << 30, "bytes");
    a.line_timeout_s = s.number("line_timeout_s", a.line_timeout_s, closed(0.1, 3600.0, "s"));
    a.tcp_idle_timeout_s =
        s.number("tcp_idle_timeout_s", a.tcp_idle_timeout_s, closed(1.0, 86400.0, "s"));
    s.finish();
    if (a.tcp_enabled && a.tcp_address.empty()) s.fail_key("tcp_address", "must not be empty");
    return a;
}

WebConfig read_web(Section& top, const ApiConfig& api) {
    Section s = top.sub("web");
    WebConfig w;
    w.enabled = s.flag("enabled", w.enabled);
    w.address = s.text("address", w.address);
    w.port = s.integer_as<int>("port", w.port, 1, 65535);
    w.allowed_origins = s.strings("allowed_origins", w.allowed_origins, 255);
    for (std::size_t i = 0; i < w.allowed_origins.size(); ++i) {
        // What a browser sends in Origin: scheme://host[:port], nothing after it.
        const std::string& o = w.allowed_origins[i];
        const auto scheme_end = o.find("://");
        const std::string scheme = scheme_end == std::string::npos ? "" : o.substr(0, scheme_end);
        const std::string rest = scheme_end == std::string::npos ? "" : o.substr(scheme_end + 3);
        if ((scheme != "http" && scheme != "https") || rest.empty() ||
            rest.find_first_of("/?#@ ") != std::string::npos) {
            s.fail_key("allowed_origins",
                       fmt::format("element {} \"{}\" is not an origin: scheme://host[:port] with "
                                   "scheme http or https and no path (\"https://lidar.example.org\")",
                                   i, o));
        }
    }
    w.max_connections = s.integer_as<std::size_t>("max_connections", w.max_connections, 1, 4096);
    w.max_connections_per_address = s.integer_as<std::size_t>(
        "max_connections_per_address", w.max_connections_per_address, 1, 4096);
    w.max_header_bytes = s.integer_as<std::size_t>("max_header_bytes", w.max_header_bytes, 1024,
                                                   1 << 20, "bytes");
    w.request_timeout_s =
        s.number("request_timeout_s", w.request_timeout_s, closed(0.1, 3600.0, "s"));
    s.finish();
    if (w.enabled && w.address.empty()) s.fail_key("address", "must not be empty");
    if (w.enabled && api.tcp_enabled && w.port == api.tcp_port && w.address == api.tcp_address)
        s.fail_key("port", fmt::format("{} is api.tcp_port on the same address: give the web page "
                                       "a port of its own",
                                       w.port));
    return w;
}

DigitizerConfig read_digitizer(Section& top, const model::SignalScene& scene) {
    Section s = top.sub("digitizer");
    DigitizerConfig d;
    d.driver = read_driver<drivers::DigitizerDriverConfig>(s, drivers::digitizer_drivers(),
                                                           {&scene}, [&] { s.finish(); });
    return d;
}

// Every back-end's top-level section, whether or not a driver uses it (its defaults then).
std::vector<BackendChoice> read_backends(Section& top, const model::SignalScene& scene) {
    std::vector<BackendChoice> result;
    for (const drivers::BackendEntry* e : drivers::backends()) {
        Section s = top.sub(e->table);
        result.push_back({std::string(e->name), e->read(s, {&scene})});
    }
    return result;
}

Config build(const toml::table& root, const Context& ctx) {
    Config c;
    c.source = ctx.file();
    toml::table out;
    Section top = make_section(ctx, &root, "", out, Origin{ctx.file(), 0, 0});
    top.allow({"receiver", "fiber", "beam", "laser", "sampling", "detector", "sky", "atmosphere",
               "stage", "trigger", "digitizer", "acquisition", "site", "calibration", "monitor", "alignment", "api",
               "web", "mqtt", "service", "logging", "sim"});
    top.finish();  // unknown sections first

    // The scene. Section origins by name, for the model's errors ("laser.wavelength").
    std::vector<std::pair<std::string, Origin>> where;
    Section rs = top.sub("receiver");
    const double D = rs.number("mirror_diameter_m", 0.40, above(0, 100, "m"));
    const double f = rs.number("focal_length_m", 1.00, above(0, 1000, "m"));
    const double Do = rs.number("obstruction_diameter_m", 0.05, Range{0, 100, false, true, "m"});
    rs.finish();
    const auto receiver = rs.checked([&] { return model::Receiver(D, f, Do); });

    Section fs = top.sub("fiber");
    const double df = fs.number("core_diameter_m", 1e-3, above(0, 1, "m"));
    const double na = fs.number("numerical_aperture", 0.2, open(0, 1));
    fs.finish();
    const auto fiber = fs.checked([&] { return model::Fiber(df, na); });

    Section bs = top.sub("beam");
    const double Dt = bs.number("diameter_m", 0.05, closed(0, 100, "m"));
    const double theta = bs.number("divergence_rad", 0.09e-3, closed(0, 0.1, "rad"));
    const auto profile = bs.choice<model::BeamProfile>(
        "profile", model::BeamProfile::gaussian,
        {{"gaussian", model::BeamProfile::gaussian}, {"top-hat", model::BeamProfile::top_hat}});
    const double k = bs.number("truncation", 1.0, closed(0.1, 1000));
    bs.finish();
    const auto beam = bs.checked([&] { return model::Beam(Dt, theta, profile, k); });

    Section ls = top.sub("laser");
    where.emplace_back("laser", ls.where());
    const double wl_nm = ls.number("wavelength_nm", 532.0, closed(200, 2200, "nm"));
    const double energy = ls.number("pulse_energy_j", 2e-6, above(0, 10, "J"));
    const double tau = ls.number("pulse_duration_s", 10e-9, closed(0, 1e-6, "s"));
    const double rate = ls.number("repetition_rate_hz", 4000.0, above(0, 1e6, "Hz"));
    ls.finish();
    const auto laser = ls.checked([&] { return model::Laser(wl_nm * 1e-9, energy, tau, rate); });

    Section ss = top.sub("sampling");
    const double dt = ss.number("sample_interval_s", 25e-9, closed(1e-10, 1e-5, "s"));
    const auto bins = ss.integer_as<std::size_t>("bins", 4096, 16, 65536);
    const double r0 = ss.number("first_bin_range_m", 0.0, closed(0, 1e4, "m"));
    ss.finish();
    const auto sampling = ss.checked([&] { return model::Sampling(dt, bins, r0); });

    const model::Detector detector = read_detector(top, where);

    Section ks = top.sub("sky");
    where.emplace_back("sky", ks.where());
    model::SkyBackground sky;
    sky.radiance_W_per_m2_sr_nm = ks.number("radiance_w_per_m2_sr_nm", sky.radiance_W_per_m2_sr_nm,
                                            closed(0, 10, "W/(m^2 sr nm)"));
    sky.filter_bandwidth_nm =
        ks.number("filter_bandwidth_nm", sky.filter_bandwidth_nm, above(0, 100, "nm"));
    ks.finish();

    const model::Atmosphere atmosphere = read_atmosphere(top, wl_nm * 1e-9);

    c.trigger = read_trigger(top);
    c.acquisition = read_acquisition(top, rate, c.trigger.driver.settings->max_rate_hz());

    try {
        c.scene =
            model::SignalScene(model::Scene(receiver, fiber, beam, model::Alignment{}), atmosphere,
                               laser, sampling, detector, sky, c.acquisition.shots);
    } catch (const model::ParameterError& e) {
        // "detector.efficiency", "sky.radiance", "laser.wavelength": the section it names.
        const std::string section = e.parameter().substr(0, e.parameter().find('.'));
        Origin o{ctx.file(), 0, 0};
        for (const auto& [name, origin] : where) {
            if (name == section) o = origin;
        }
        fail(o, section, e.what());
    } catch (const std::invalid_argument& e) {
        fail(Origin{ctx.file(), 0, 0}, "", e.what());
    }

    c.stage = read_stage(top, c.scene);
    c.backends = read_backends(top, c.scene);
    c.digitizer = read_digitizer(top, c.scene);
    c.site = read_site(top);
    c.calibration = read_calibration(top, c.scene, c.stage.axes.front().motion);
    c.monitor = read_monitor(top);
    c.alignment = read_alignment(top, c.scene);
    c.api = read_api(top);
    c.web = read_web(top, c.api);
    c.mqtt = detail::read_mqtt(top);

    Section sv = top.sub("service");
    const std::string state_dir = sv.text("state_dir", c.state_dir.string());
    if (const auto why = unclean_path(state_dir); !why.empty()) sv.fail_key("state_dir", why);
    c.state_dir = state_dir;
    sv.finish();

    Section lg = top.sub("logging");
    const Names<std::string_view> levels = {{"trace", "trace"},
                                            {"debug", "debug"},
                                            {"info", "info"},
                                            {"warn", "warn"},
                                            {"error", "error"}};
    c.logging.level =
        std::string(lg.choice<std::string_view>("level", std::string_view("info"), levels));
    c.logging.journald = lg.flag("journald", c.logging.journald);
    lg.finish();

    std::ostringstream text;
    text << "# Effective configuration of lidar-focusd (from " << c.source
         << "), defaults filled in.\n"
         << out << '\n';
    c.effective_toml = text.str();
    return c;
}

}  // namespace

Config parse(std::string_view toml_text, const std::string& source,
             const std::vector<std::string>& overrides) {
    Context ctx(source);
    toml::table root;
    try {
        root = toml::parse(toml_text, std::string_view(source));
    } catch (const toml::parse_error& e) {
        throw ConfigError(source, static_cast<int>(e.source().begin.line),
                          static_cast<int>(e.source().begin.column), "",
                          "TOML syntax error: " + std::string(e.description()));
    }
    for (std::size_t i = 0; i < overrides.size(); ++i)
        apply_override(root, overrides[i], static_cast<int>(i + 1), ctx);
    return build(root, ctx);
}

Config load(const std::filesystem::path& file, const std::vector<std::string>& overrides) {
    std::string text;
    try {
        text = read_regular_file(file, max_config_bytes);
    } catch (const FileError& e) {
        // FileError's text starts with the path; ConfigError names it itself.
        const std::string what = e.what();
        const std::string prefix = file.string() + ": ";
        throw ConfigError(file.string(), 0, 0, "",
                          "cannot read the configuration file: " +
                              (what.starts_with(prefix) ? what.substr(prefix.size()) : what));
    }
    return parse(text, file.string(), overrides);
}

Config default_config(const std::vector<std::string>& overrides) {
    return parse(default_config_text(), "<embedded default>", overrides);
}

}  // namespace lidar::config
