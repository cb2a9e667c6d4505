// The configuration parser: TOML text -> toml++ document -> --set overrides -> typed Config.
// This is the only translation unit of the project that includes toml++ (it is heavy).
//
// Reading is done by Section, a view of one TOML table that knows the keys asked of it:
// every read registers its key (so an unknown key can be reported with the list of allowed
// ones), checks the type and the range, and writes the value it settled on (the file's or
// the default) into a mirror table, which becomes Config::effective_toml. After a section's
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

namespace lidar::config {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr const char* kOverrideFile = "--set";

struct Origin {
    std::string file;
    int line = 0;
    int column = 0;
};

std::string num(double v) {
    return fmt::format("{}", v);
}

std::string type_name(const toml::node& n) {
    switch (n.type()) {
        case toml::node_type::table:
            return "table";
        case toml::node_type::array:
            return "array";
        case toml::node_type::string:
            return "string";
        case toml::node_type::integer:
            return "integer";
        case toml::node_type::floating_point:
            return "floating-point number";
        case toml::node_type::boolean:
            return "boolean";
        case toml::node_type::date:
            return "date";
        case toml::node_type::time:
            return "time";
        case toml::node_type::date_time:
            return "date-time";
        case toml::node_type::none:
            break;
    }
    return "nothing";
}

std::string join(const std::vector<std::string>& items, const char* quote = "") {
    std::string s;
    for (const auto& i : items) {
        if (!s.empty()) s += ", ";
        s += quote + i + quote;
    }
    return s;
}

// Where nodes come from: the file, or one of the --set overrides (1-based position).
class Context {
  public:
    explicit Context(std::string file) : file_(std::move(file)) {}

    // Marks a node inserted by override `index`, and everything inside it.
    void mark_override(const toml::node& n, int index) {
        overrides_[&n] = index;
        if (const auto* t = n.as_table()) {
            for (auto&& [k, v] : *t) mark_override(v, index);
        } else if (const auto* a = n.as_array()) {
            for (const auto& e : *a) mark_override(e, index);
        }
    }

    [[nodiscard]] Origin at(const toml::node& n) const {
        if (auto it = overrides_.find(&n); it != overrides_.end())
            return {kOverrideFile, 1, it->second};
        const auto& s = n.source();
        return {file_, static_cast<int>(s.begin.line), static_cast<int>(s.begin.column)};
    }
    [[nodiscard]] Origin at(const toml::key& k, const toml::node& n) const {
        if (overrides_.count(&n) != 0 || k.source().begin.line == 0) return at(n);
        return {file_, static_cast<int>(k.source().begin.line),
                static_cast<int>(k.source().begin.column)};
    }
    [[nodiscard]] const std::string& file() const noexcept { return file_; }

  private:
    std::string file_;
    std::unordered_map<const toml::node*, int> overrides_;
};

[[noreturn]] void fail(const Origin& o, const std::string& key, const std::string& message) {
    throw ConfigError(o.file, o.line, o.column, key, message);
}

// An allowed interval of a number, with its unit, for checks and messages.
struct Range {
    double lo = -kInf;
    double hi = kInf;
    bool lo_open = false;
    bool hi_open = false;
    const char* unit = "";

    [[nodiscard]] bool contains(double v) const noexcept {
        return std::isfinite(v) && (lo_open ? v > lo : v >= lo) && (hi_open ? v < hi : v <= hi);
    }
    [[nodiscard]] std::string text() const {
        std::string s;
        if (std::isfinite(lo) && std::isfinite(hi)) {
            s = fmt::format("{}{}, {}{}", lo_open ? '(' : '[', num(lo), num(hi),
                            hi_open ? ')' : ']');
        } else if (std::isfinite(lo)) {
            s = fmt::format("{} {}", lo_open ? ">" : ">=", num(lo));
        } else if (std::isfinite(hi)) {
            s = fmt::format("{} {}", hi_open ? "<" : "<=", num(hi));
        } else {
            s = "any finite number";
        }
        if (*unit != '\0') s += std::string(" ") + unit;
        return s;
    }
};

Range closed(double lo, double hi, const char* unit = "") {
    return {lo, hi, false, false, unit};
}
Range above(double lo, double hi, const char* unit = "") {
    return {lo, hi, true, false, unit};
}
Range open(double lo, double hi, const char* unit = "") {
    return {lo, hi, true, true, unit};
}

template <class E>
using Names = std::initializer_list<std::pair<std::string_view, E>>;

// One TOML table being typed. `table` is null for a section absent from the document (every
// key then takes its default).
class Section {
  public:
    Section(const Context& ctx, const toml::table* table, std::string path, toml::table& out,
            Origin where)
        : ctx_(&ctx), table_(table), path_(std::move(path)), out_(&out), where_(std::move(where)) {}

    [[nodiscard]] const std::string& path() const noexcept { return path_; }
    [[nodiscard]] const Origin& where() const noexcept { return where_; }
    [[nodiscard]] bool present() const noexcept { return table_ != nullptr; }
    [[nodiscard]] std::string key_path(std::string_view key) const {
        return path_.empty() ? std::string(key) : path_ + "." + std::string(key);
    }

    // Declares keys allowed without reading them yet.
    void allow(std::initializer_list<std::string_view> keys) {
        for (auto k : keys) know(k);
    }
    bool is_string(std::string_view key) {
        const toml::node* n = find(key);
        return n != nullptr && n->is_string();
    }
    // Replaces the value emitted for a key.
    void emit(std::string_view key, std::string value) {
        out_->insert_or_assign(key, std::move(value));
    }
    bool has(std::string_view key) {
        know(key);
        return table_ != nullptr && table_->contains(key);
    }
    // The key's value position, or the section's when the key is absent.
    [[nodiscard]] Origin origin_of(std::string_view key) const {
        const toml::node* n = table_ != nullptr ? table_->get(key) : nullptr;
        return n != nullptr ? ctx_->at(*n) : where_;
    }
    [[noreturn]] void fail_key(std::string_view key, const std::string& message) const {
        fail(origin_of(key), key_path(key), message);
    }
    [[noreturn]] void fail_section(const std::string& message) const {
        fail(where_, path_, message);
    }

    double number(std::string_view key, double def, const Range& r) {
        double v = def;
        if (const toml::node* n = find(key)) {
            v = to_number(key, *n);
            if (!r.contains(v)) out_of_range(*n, key, num(v), r.text());
        } else if (!r.contains(v)) {
            // A range that follows other keys (window_max_m above window_min_m, |q| < f/2)
            // can exclude the default: running with it would be a value the file could not
            // give, and effective_toml would not read back.
            fail_key(key, fmt::format("the default {} is out of range here; allowed range: {}; "
                                      "set it",
                                      num(v), r.text()));
        }
        out_->insert_or_assign(key, v);
        return v;
    }

    std::int64_t integer(std::string_view key, std::int64_t def, std::int64_t lo, std::int64_t hi,
                         const char* unit = "") {
        std::int64_t v = def;
        if (const toml::node* n = find(key)) {
            const auto* i = n->as_integer();
            if (i == nullptr) wrong_type(*n, key, "an integer");
            v = i->get();
            if (v < lo || v > hi) {
                std::string allowed = fmt::format("[{}, {}]", lo, hi);
                if (*unit != '\0') allowed += std::string(" ") + unit;
                out_of_range(*n, key, std::to_string(v), allowed);
            }
        }
        out_->insert_or_assign(key, v);
        return v;
    }

    template <class T>
    T integer_as(std::string_view key, T def, std::int64_t lo, std::int64_t hi,
                 const char* unit = "") {
        return static_cast<T>(integer(key, static_cast<std::int64_t>(def), lo, hi, unit));
    }

    std::chrono::milliseconds millis(std::string_view key, std::chrono::milliseconds def,
                                     std::int64_t lo, std::int64_t hi) {
        return std::chrono::milliseconds(integer(key, def.count(), lo, hi, "ms"));
    }

    // +1 or -1.
    int sign(std::string_view key, int def) {
        const auto v = integer(key, def, -1, 1);
        if (v == 0) fail_key(key, "value 0 is not allowed; allowed values: 1, -1");
        return static_cast<int>(v);
    }

    bool flag(std::string_view key, bool def) {
        bool v = def;
        if (const toml::node* n = find(key)) {
            const auto* b = n->as_boolean();
            if (b == nullptr) wrong_type(*n, key, "a boolean (true or false)");
            v = b->get();
        }
        out_->insert_or_assign(key, v);
        return v;
    }

    std::string text(std::string_view key, std::string def) {
        std::string v = std::move(def);
        if (const toml::node* n = find(key)) {
            const auto* s = n->as_string();
            if (s == nullptr) wrong_type(*n, key, "a string");
            v = s->get();
        }
        out_->insert_or_assign(key, v);
        return v;
    }

    // One of `names`; required when `def` is empty.
    template <class E>
    E choice(std::string_view key, std::optional<E> def, Names<E> names) {
        return choice(key, def,
                      std::span<const std::pair<std::string_view, E>>(names.begin(), names.size()));
    }
    template <class E>
    E choice(std::string_view key, std::optional<E> def,
             std::span<const std::pair<std::string_view, E>> names) {
        std::vector<std::string> allowed;
        for (const auto& [name, value] : names) allowed.emplace_back(name);
        std::optional<E> v = def;
        if (const toml::node* n = find(key)) {
            const auto* s = n->as_string();
            if (s == nullptr) wrong_type(*n, key, "a string");
            v.reset();
            for (const auto& [name, value] : names) {
                if (name == s->get()) v = value;
            }
            if (!v) {
                fail(ctx_->at(*n), key_path(key),
                     fmt::format("value \"{}\" is not allowed; allowed values: {}", s->get(),
                                 join(allowed, "\"")));
            }
        } else if (!v) {
            fail(where_, key_path(key),
                 fmt::format("required key is missing; allowed values: {}", join(allowed, "\"")));
        }
        for (const auto& [name, value] : names) {
            if (value == *v) {
                out_->insert_or_assign(key, std::string(name));
                break;
            }
        }
        return *v;
    }

    std::vector<double> numbers(std::string_view key, const Range& r) {
        std::vector<double> v;
        toml::array out;
        if (const toml::node* n = find(key)) {
            const auto* a = n->as_array();
            if (a == nullptr) wrong_type(*n, key, "an array of numbers");
            for (std::size_t i = 0; i < a->size(); ++i) {
                const toml::node& e = *a->get(i);
                const std::string element = fmt::format("{}[{}]", key, i);
                const double x = to_number(element, e);
                if (!r.contains(x)) out_of_range(e, element, num(x), r.text());
                v.push_back(x);
                out.push_back(x);
            }
        }
        out_->insert_or_assign(key, std::move(out));
        return v;
    }

    std::vector<std::uint16_t> u16s(std::string_view key, std::vector<std::uint16_t> def,
                                    std::int64_t lo) {
        std::vector<std::uint16_t> v = std::move(def);
        if (const toml::node* n = find(key)) {
            const auto* a = n->as_array();
            if (a == nullptr) wrong_type(*n, key, "an array of integers");
            v.clear();
            for (std::size_t i = 0; i < a->size(); ++i) {
                const toml::node& e = *a->get(i);
                const std::string element = fmt::format("{}[{}]", key, i);
                const auto* x = e.as_integer();
                if (x == nullptr) wrong_type(e, element, "an integer");
                if (x->get() < lo || x->get() > 0xFFFF)
                    out_of_range(e, element, std::to_string(x->get()),
                                 fmt::format("[{}, 65535]", lo));
                v.push_back(static_cast<std::uint16_t>(x->get()));
            }
        }
        toml::array out;
        for (const auto x : v) out.push_back(static_cast<std::int64_t>(x));
        out_->insert_or_assign(key, std::move(out));
        return v;
    }

    // A subtable (absent: an empty section of defaults).
    Section sub(std::string_view key) {
        const toml::table* t = nullptr;
        Origin w = where_;
        if (const toml::node* n = find(key)) {
            t = n->as_table();
            if (t == nullptr) wrong_type(*n, key, "a table");
            const Origin o = ctx_->at(*n);
            if (o.line > 0) w = o;  // implicit tables ([a.b] defines a) have no position
        }
        auto [it, inserted] = out_->insert_or_assign(key, toml::table{});
        (void)inserted;
        return Section(*ctx_, t, key_path(key), *it->second.as_table(), w);
    }

    // The tables of an array of tables ([[key]]), named "<path>.<key>.<index>".
    std::vector<Section> tables(std::string_view key) {
        std::vector<Section> result;
        const toml::node* n = find(key);
        if (n == nullptr) return result;
        const auto* a = n->as_array();
        if (a == nullptr)
            wrong_type(*n, key, fmt::format("an array of tables ([[{}]])", key_path(key)));
        auto [it, inserted] = out_->insert_or_assign(key, toml::array{});
        (void)inserted;
        toml::array& out = *it->second.as_array();
        for (std::size_t i = 0; i < a->size(); ++i) {
            const toml::node& e = *a->get(i);
            const std::string name = fmt::format("{}.{}", key, i);
            const auto* t = e.as_table();
            if (t == nullptr) wrong_type(e, name, "a table");
            out.push_back(toml::table{});
            result.emplace_back(*ctx_, t, key_path(name), *out.back().as_table(), ctx_->at(e));
        }
        return result;
    }

    // Unknown keys are errors that list the allowed ones.
    void finish() const {
        if (table_ == nullptr) return;
        for (auto&& [k, v] : *table_) {
            if (std::find(known_.begin(), known_.end(), k.str()) != known_.end()) continue;
            const std::string where = path_.empty() ? "at the top level" : "in [" + path_ + "]";
            fail(ctx_->at(k, v), key_path(k.str()),
                 fmt::format("unknown key; the keys allowed {} are: {}", where, join(known_)));
        }
    }

    // Runs a driver's or the model's validation; its std::invalid_argument becomes a
    // ConfigError at this section.
    template <class F>
    auto checked(F&& fn) const -> decltype(fn()) {
        try {
            return fn();
        } catch (const std::invalid_argument& e) {
            fail_section(e.what());
        }
    }

  private:
    void know(std::string_view key) {
        if (std::find(known_.begin(), known_.end(), key) == known_.end()) known_.emplace_back(key);
    }
    const toml::node* find(std::string_view key) {
        know(key);
        return table_ != nullptr ? table_->get(key) : nullptr;
    }
    double to_number(std::string_view key, const toml::node& n) const {
        if (const auto* i = n.as_integer()) return static_cast<double>(i->get());
        if (const auto* f = n.as_floating_point()) return f->get();
        wrong_type(n, key, "a number");
    }
    [[noreturn]] void wrong_type(const toml::node& n, std::string_view key,
                                 const std::string& expected) const {
        fail(ctx_->at(n), key_path(key), "expected " + expected + ", got " + type_name(n));
    }
    [[noreturn]] void out_of_range(const toml::node& n, std::string_view key,
                                   const std::string& value, const std::string& allowed) const {
        fail(ctx_->at(n), key_path(key),
             fmt::format("value {} is out of range; allowed range: {}", value, allowed));
    }

    const Context* ctx_;
    const toml::table* table_;
    std::string path_;
    toml::table* out_;
    Origin where_;
    std::vector<std::string> known_;
};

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
    {"z", drivers::Axis::z}, {"x", drivers::Axis::x}, {"y", drivers::Axis::y}};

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

void read_sim_axis(Section s, AxisConfig& a) {
    const drivers::sim::SimAxisSettings d;
    auto& m = a.sim;
    m.velocity_um_s = s.number("velocity_um_s", d.velocity_um_s, above(0, 1e6, "um/s"));
    m.home_velocity_um_s =
        s.number("home_velocity_um_s", d.home_velocity_um_s, above(0, 1e6, "um/s"));
    m.accel_um_s2 = s.number("accel_um_s2", d.accel_um_s2, above(0, 1e9, "um/s^2"));
    m.steps_per_um = s.number("steps_per_um", d.steps_per_um, above(0, 1e6, "steps/um"));
    m.backlash_um = s.number("backlash_um", d.backlash_um, closed(0, 1e4, "um"));
    m.travel_min_um = s.number("travel_min_um", d.travel_min_um, closed(-1e6, 1e6, "um"));
    m.travel_max_um = s.number("travel_max_um", d.travel_max_um, closed(-1e6, 1e6, "um"));
    m.home_switch_um = s.number("home_switch_um", d.home_switch_um, closed(-1e6, 1e6, "um"));
    m.home_offset_um = s.number("home_offset_um", d.home_offset_um, closed(-1e6, 1e6, "um"));
    m.start_position_um =
        s.number("start_position_um", d.start_position_um, closed(-1e6, 1e6, "um"));
    m.noise_um = s.number("noise_um", d.noise_um, closed(0, 1e3, "um"));
    m.in_position_um = s.number("in_position_um", d.in_position_um, above(0, 1e3, "um"));
    m.seed =
        s.integer_as<std::uint64_t>("seed", d.seed, 0, std::numeric_limits<std::int64_t>::max());
    const drivers::sim::SimAxisControllerSettings l;
    a.sim_link.name = "sim " + std::string(drivers::to_string(a.motion.axis));
    a.sim_link.response_time = s.millis("response_time_ms", l.response_time, 0, 10'000);
    a.sim_link.timeout = s.millis("timeout_ms", l.timeout, 0, 60'000);
    a.sim_link.can_home = s.flag("can_home", l.can_home);
    a.sim_link.can_set_position = s.flag("can_set_position", l.can_set_position);
    s.finish();
    s.checked([&] { m.validate(); });
}

void read_modbus(Section s, AxisConfig& a) {
    namespace mb = drivers::modbus;
    const std::vector<std::string> names = mb::preset_names();
    // The preset is required: it is the register map.
    std::string preset;
    if (!s.has("preset")) {
        fail(s.where(), s.key_path("preset"),
             "required key is missing; allowed values: " + join(names, "\""));
    }
    preset = s.text("preset", "");
    auto map = mb::preset(preset);
    if (!map) {
        s.fail_key("preset", fmt::format("value \"{}\" is not allowed; allowed values: {}", preset,
                                         join(names, "\"")));
    }
    auto& st = a.modbus;
    st.name = std::string(drivers::to_string(a.motion.axis));
    const auto kind = s.choice<mb::Link::Kind>(
        "kind", mb::Link::Kind::tcp, {{"rtu", mb::Link::Kind::rtu}, {"tcp", mb::Link::Kind::tcp}});
    mb::Link l = mb::default_link(preset, kind);
    l.device = s.text("device", l.device);
    l.baud = s.integer_as<int>("baud", l.baud, 1, 10'000'000, "bit/s");
    l.parity = s.choice<char>("parity", l.parity, {{"N", 'N'}, {"E", 'E'}, {"O", 'O'}});
    l.data_bits = s.integer_as<int>("data_bits", l.data_bits, 5, 8);
    l.stop_bits = s.integer_as<int>("stop_bits", l.stop_bits, 1, 2);
    l.host = s.text("host", l.host);
    l.port = s.integer_as<int>("port", l.port, 1, 65535);
    l.unit_id = s.integer_as<int>("unit_id", l.unit_id, 0, 255);
    l.response_timeout = s.millis("response_timeout_ms", l.response_timeout, 1, 10'000);
    l.retries = s.integer_as<int>("retries", l.retries, 0, 10);
    st.link = l;
    st.failures_before_disconnect =
        s.integer_as<int>("failures_before_disconnect", st.failures_before_disconnect, 1, 100);
    // Register-map fields that can be overridden simply (addresses as in the manual).
    st.map = *map;
    auto& m = st.map;
    m.steps_per_um = s.number("steps_per_um", m.steps_per_um, above(0, 1e9, "steps/um"));
    m.address_base = s.integer_as<std::uint32_t>("address_base", m.address_base, 0, 1'000'000);
    m.word_order = s.choice<mb::WordOrder>(
        "word_order", m.word_order,
        {{"high-first", mb::WordOrder::high_first}, {"low-first", mb::WordOrder::low_first}});
    m.position_address =
        s.integer_as<std::uint32_t>("position_address", m.position_address, 0, 1'000'000);
    m.position_input_registers = s.flag("position_input_registers", m.position_input_registers);
    m.status_address =
        s.integer_as<std::uint32_t>("status_address", m.status_address, 0, 1'000'000);
    if (s.has("alarm_code_address")) {
        m.alarm_code_address = s.integer_as<std::uint32_t>(
            "alarm_code_address", m.alarm_code_address.value_or(0), 0, 1'000'000);
    }
    m.single_write_function =
        s.integer_as<int>("single_write_function", m.single_write_function, 1, 127);
    s.finish();
    s.checked([&] { st.validate(); });
}

void read_tic(Section s, AxisConfig& a) {
    auto& t = a.tic;
    t.serial_number = s.text("serial_number", t.serial_number);
    t.product_ids = s.u16s("product_ids", t.product_ids, 1);
    t.steps_per_um = s.number("steps_per_um", t.steps_per_um, closed(0, 1e6, "microsteps/um"));
    t.command_timeout = s.millis("command_timeout_ms", t.command_timeout, 0, 60'000);
    t.control_transfer_timeout =
        s.millis("control_transfer_timeout_ms", t.control_transfer_timeout, 1, 10'000);
    t.homing_direction =
        s.choice<drivers::TicHomingDirection>("homing_direction", t.homing_direction,
                                              {{"reverse", drivers::TicHomingDirection::reverse},
                                               {"forward", drivers::TicHomingDirection::forward}});
    s.finish();
    s.checked([&] { t.validate(); });
}

AxisConfig read_axis(Section& s) {
    AxisConfig a;
    s.allow({"sim", "modbus", "tic"});
    a.motion.axis = s.choice<drivers::Axis>("axis", std::nullopt, kAxes);
    a.driver = s.choice<StageDriver>("driver", std::nullopt,
                                     {{"sim", StageDriver::sim},
                                      {"modbus", StageDriver::modbus},
                                      {"tic-usb", StageDriver::tic_usb}});
    read_motion(s, a.motion);
    s.finish();
    s.checked([&] { a.motion.validate(); });
    // The selected driver's table is read even when absent (its defaults apply); the others
    // only when present, so a file may keep settings of another driver at hand.
    if (a.driver == StageDriver::sim || s.has("sim")) read_sim_axis(s.sub("sim"), a);
    if (a.driver == StageDriver::modbus || s.has("modbus")) read_modbus(s.sub("modbus"), a);
    if (a.driver == StageDriver::tic_usb || s.has("tic")) read_tic(s.sub("tic"), a);
    return a;
}

StageConfig read_stage(Section& top) {
    const bool present = top.has("stage");
    Section s = top.sub("stage");
    std::vector<Section> tables = s.tables("axis");
    s.finish();
    StageConfig stage;
    std::vector<std::string> seen(3);
    for (auto& t : tables) {
        AxisConfig a = read_axis(t);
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
    std::stable_sort(stage.axes.begin(), stage.axes.end(), [](const auto& x, const auto& y) {
        return static_cast<int>(x.motion.axis) < static_cast<int>(y.motion.axis);
    });
    return stage;
}

TriggerConfig read_trigger(Section& top) {
    Section s = top.sub("trigger");
    TriggerConfig t;
    s.allow({"gpio", "sim"});
    t.driver = s.choice<TriggerDriver>(
        "driver", std::nullopt, {{"sim", TriggerDriver::sim}, {"gpiod", TriggerDriver::gpiod}});
    s.finish();
    if (t.driver == TriggerDriver::gpiod || s.has("gpio")) {
        Section g = s.sub("gpio");
        auto& x = t.gpio;
        const Names<drivers::GpioActiveLevel> levels = {{"high", drivers::GpioActiveLevel::high},
                                                        {"low", drivers::GpioActiveLevel::low}};
        x.chip = g.text("chip", x.chip);
        x.trigger_line = g.integer_as<unsigned>("trigger_line", x.trigger_line, 0, 4095);
        x.trigger_active = g.choice("trigger_active", std::optional(x.trigger_active), levels);
        x.pulse_width_s = g.number("pulse_width_s", x.pulse_width_s, closed(1e-9, 1, "s"));
        x.max_rate_hz = g.number("max_rate_hz", x.max_rate_hz, above(0, 1e5, "Hz"));
        x.inhibit_line = g.integer_as<unsigned>("inhibit_line", x.inhibit_line, 0, 4095);
        x.inhibit_active = g.choice("inhibit_active", std::optional(x.inhibit_active), levels);
        x.consumer = g.text("consumer", x.consumer);
        g.finish();
        g.checked([&] { x.validate(); });
    }
    if (t.driver == TriggerDriver::sim || s.has("sim")) {
        Section g = s.sub("sim");
        auto& x = t.sim;
        x.pulse_width_s = g.number("pulse_width_s", x.pulse_width_s, closed(1e-9, 1, "s"));
        x.max_rate_hz = g.number("max_rate_hz", x.max_rate_hz, above(0, 1e5, "Hz"));
        x.time_scale = g.number("time_scale", x.time_scale, closed(1e-3, 1e4));
        g.finish();
        g.checked([&] { x.validate(); });
    }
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

// Why `path` is not a clean absolute path, or empty: "." and ".." components are refused,
// so that what a reader of the file sees ("/var/lib/../../etc" looks like /var/lib) is where
// the service writes.
std::string unclean_path(const std::string& path) {
    if (path.empty() || path.front() != '/') return "must be an absolute path";
    for (const auto& part : std::filesystem::path(path)) {
        if (part == "..") return "must not contain \"..\" components";
        if (part == ".") return "must not contain \".\" components";
    }
    return {};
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

drivers::sim::DigitizerTruth read_truth(Section& top) {
    Section sim = top.sub("sim");
    Section s = sim.sub("truth");
    sim.finish();
    drivers::sim::DigitizerTruth t;
    t.s0_um = s.number("s0_um", t.s0_um, closed(-1e6, 1e6, "um"));
    t.sign = s.sign("sign", t.sign);
    t.fiber_dx_m = s.number("fiber_dx_m", t.fiber_dx_m, closed(-1, 1, "m"));
    t.fiber_dy_m = s.number("fiber_dy_m", t.fiber_dy_m, closed(-1, 1, "m"));
    t.tilt_x_rad = s.number("tilt_x_rad", t.tilt_x_rad, closed(-0.1, 0.1, "rad"));
    t.tilt_y_rad = s.number("tilt_y_rad", t.tilt_y_rad, closed(-0.1, 0.1, "rad"));
    s.finish();
    return t;
}

DigitizerConfig read_digitizer(Section& top, const model::SignalScene& scene,
                               const drivers::sim::DigitizerTruth& truth) {
    Section s = top.sub("digitizer");
    DigitizerConfig d;
    s.allow({"licel", "sim"});
    d.driver = s.choice<DigitizerDriver>(
        "driver", std::nullopt, {{"sim", DigitizerDriver::sim}, {"licel", DigitizerDriver::licel}});
    s.finish();
    if (d.driver == DigitizerDriver::licel || s.has("licel")) {
        Section l = s.sub("licel");
        auto& x = d.licel;
        x.host = l.text("host", x.host);
        x.port = l.integer_as<std::uint16_t>("port", x.port, 1, 65535);
        x.recorder = l.integer_as<unsigned>("recorder", x.recorder, 0, 15);
        x.input_range_mv = l.number("input_range_mv", x.input_range_mv, above(0, 1e4, "mV"));
        x.adc_bits = l.integer_as<unsigned>("adc_bits", x.adc_bits, 0, 24);
        x.analog = l.flag("analog", x.analog);
        x.photon_counting = l.flag("photon_counting", x.photon_counting);
        x.memory = l.choice<char>("memory", x.memory, {{"A", 'A'}, {"B", 'B'}});
        x.connect_timeout = l.millis("connect_timeout_ms", x.connect_timeout, 1, 600'000);
        x.read_timeout = l.millis("read_timeout_ms", x.read_timeout, 1, 600'000);
        x.poll_period = l.millis("poll_ms", x.poll_period, 1, 60'000);
        l.finish();
        // The range gates and the wavelength come from [sampling] and [laser].
        const auto& g = scene.sampling();
        x.bins = static_cast<std::uint32_t>(g.bins());
        x.bin_width_m = g.bin_width_m();
        x.first_bin_range_m = g.first_bin_range_m();
        x.wavelength_nm = scene.laser().wavelength_m() * 1e9;
        l.checked([&] { x.validate(); });
    }
    Section m = s.sub("sim");
    auto& x = d.sim;
    x.seed =
        m.integer_as<std::uint64_t>("seed", x.seed, 0, std::numeric_limits<std::int64_t>::max());
    x.time_scale = m.number("time_scale", x.time_scale, closed(0, 1e4));
    m.finish();
    x.scene = scene;
    x.truth = truth;
    m.checked([&] { x.validate(); });
    return d;
}

Config build(const toml::table& root, const Context& ctx) {
    Config c;
    c.source = ctx.file();
    toml::table out;
    Section top(ctx, &root, "", out, Origin{ctx.file(), 0, 0});
    top.allow({"receiver", "fiber", "beam", "laser", "sampling", "detector", "sky", "atmosphere",
               "stage", "trigger", "digitizer", "acquisition", "calibration", "monitor", "api",
               "service", "logging", "sim"});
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
    const double max_rate = c.trigger.driver == TriggerDriver::sim ? c.trigger.sim.max_rate_hz
                                                                   : c.trigger.gpio.max_rate_hz;
    c.acquisition = read_acquisition(top, rate, max_rate);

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

    c.stage = read_stage(top);
    c.truth = read_truth(top);
    c.digitizer = read_digitizer(top, c.scene, c.truth);
    c.calibration = read_calibration(top, c.scene, c.stage.axes.front().motion);
    c.monitor = read_monitor(top);
    c.api = read_api(top);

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
