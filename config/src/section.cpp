// Section (section.hpp) over toml++: the reads, their checks and the effective
// configuration they write.
#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "section_impl.hpp"

namespace lidar::config {

std::string num(double v) {
    return fmt::format("{}", v);
}

std::string join(const std::vector<std::string>& items, const char* quote) {
    std::string s;
    for (const auto& i : items) {
        if (!s.empty()) s += ", ";
        s += quote + i + quote;
    }
    return s;
}

bool Range::contains(double v) const noexcept {
    return std::isfinite(v) && (lo_open ? v > lo : v >= lo) && (hi_open ? v < hi : v <= hi);
}

std::string Range::text() const {
    std::string s;
    if (std::isfinite(lo) && std::isfinite(hi)) {
        s = fmt::format("{}{}, {}{}", lo_open ? '(' : '[', num(lo), num(hi), hi_open ? ')' : ']');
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

void fail(const Origin& o, const std::string& key, const std::string& message) {
    throw ConfigError(o.file, o.line, o.column, key, message);
}

// --- Context -------------------------------------------------------------------------------

void Context::mark_override(const toml::node& n, int index) {
    overrides_[&n] = index;
    if (const auto* t = n.as_table()) {
        for (auto&& [k, v] : *t) mark_override(v, index);
    } else if (const auto* a = n.as_array()) {
        for (const auto& e : *a) mark_override(e, index);
    }
}

Origin Context::at(const toml::node& n) const {
    if (auto it = overrides_.find(&n); it != overrides_.end()) return {kOverrideFile, 1, it->second};
    const auto& s = n.source();
    return {file_, static_cast<int>(s.begin.line), static_cast<int>(s.begin.column)};
}

Origin Context::at(const toml::key& k, const toml::node& n) const {
    if (overrides_.count(&n) != 0 || k.source().begin.line == 0) return at(n);
    return {file_, static_cast<int>(k.source().begin.line),
            static_cast<int>(k.source().begin.column)};
}

// --- Section::Impl ---------------------------------------------------------------------------

void Section::Impl::know(std::string_view key) {
    if (std::find(known.begin(), known.end(), key) == known.end()) known.emplace_back(key);
}

const toml::node* Section::Impl::find(std::string_view key) {
    know(key);
    return table != nullptr ? table->get(key) : nullptr;
}

double Section::Impl::to_number(std::string_view key, const toml::node& n) const {
    if (const auto* i = n.as_integer()) return static_cast<double>(i->get());
    if (const auto* f = n.as_floating_point()) return f->get();
    wrong_type(n, key, "a number");
}

void Section::Impl::wrong_type(const toml::node& n, std::string_view key,
                               const std::string& expected) const {
    fail(ctx->at(n), key_path(key), "expected " + expected + ", got " + type_name(n));
}

void Section::Impl::out_of_range(const toml::node& n, std::string_view key,
                                 const std::string& value, const std::string& allowed) const {
    fail(ctx->at(n), key_path(key),
         fmt::format("value {} is out of range; allowed range: {}", value, allowed));
}

// --- Section ---------------------------------------------------------------------------------

Section::Section(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Section::Section(Section&&) noexcept = default;
Section& Section::operator=(Section&&) noexcept = default;
Section::~Section() = default;

const std::string& Section::path() const noexcept {
    return impl_->path;
}
const Origin& Section::where() const noexcept {
    return impl_->where;
}
bool Section::present() const noexcept {
    return impl_->table != nullptr;
}
std::string Section::key_path(std::string_view key) const {
    return impl_->key_path(key);
}

void Section::allow(std::initializer_list<std::string_view> keys) {
    for (auto k : keys) impl_->know(k);
}

bool Section::is_string(std::string_view key) {
    const toml::node* n = impl_->find(key);
    return n != nullptr && n->is_string();
}

void Section::emit(std::string_view key, std::string value) {
    impl_->out->insert_or_assign(key, std::move(value));
}

bool Section::has(std::string_view key) {
    impl_->know(key);
    return impl_->table != nullptr && impl_->table->contains(key);
}

Origin Section::origin_of(std::string_view key) const {
    const toml::node* n = impl_->table != nullptr ? impl_->table->get(key) : nullptr;
    return n != nullptr ? impl_->ctx->at(*n) : impl_->where;
}

void Section::fail_key(std::string_view key, const std::string& message) const {
    fail(origin_of(key), key_path(key), message);
}

void Section::fail_section(const std::string& message) const {
    fail(impl_->where, impl_->path, message);
}

double Section::number(std::string_view key, double def, const Range& r) {
    double v = def;
    if (const toml::node* n = impl_->find(key)) {
        v = impl_->to_number(key, *n);
        if (!r.contains(v)) impl_->out_of_range(*n, key, num(v), r.text());
    } else if (!r.contains(v)) {
        // A range that follows other keys (window_max_m above window_min_m, |q| < f/2)
        // can exclude the default: running with it would be a value the file could not
        // give, and effective_toml would not read back.
        fail_key(key, fmt::format("the default {} is out of range here; allowed range: {}; "
                                  "set it",
                                  num(v), r.text()));
    }
    impl_->out->insert_or_assign(key, v);
    return v;
}

std::int64_t Section::integer(std::string_view key, std::int64_t def, std::int64_t lo,
                              std::int64_t hi, const char* unit) {
    std::int64_t v = def;
    if (const toml::node* n = impl_->find(key)) {
        const auto* i = n->as_integer();
        if (i == nullptr) impl_->wrong_type(*n, key, "an integer");
        v = i->get();
        if (v < lo || v > hi) {
            std::string allowed = fmt::format("[{}, {}]", lo, hi);
            if (*unit != '\0') allowed += std::string(" ") + unit;
            impl_->out_of_range(*n, key, std::to_string(v), allowed);
        }
    }
    impl_->out->insert_or_assign(key, v);
    return v;
}

int Section::sign(std::string_view key, int def) {
    const auto v = integer(key, def, -1, 1);
    if (v == 0) fail_key(key, "value 0 is not allowed; allowed values: 1, -1");
    return static_cast<int>(v);
}

bool Section::flag(std::string_view key, bool def) {
    bool v = def;
    if (const toml::node* n = impl_->find(key)) {
        const auto* b = n->as_boolean();
        if (b == nullptr) impl_->wrong_type(*n, key, "a boolean (true or false)");
        v = b->get();
    }
    impl_->out->insert_or_assign(key, v);
    return v;
}

std::string Section::text(std::string_view key, std::string def) {
    std::string v = std::move(def);
    if (const toml::node* n = impl_->find(key)) {
        const auto* s = n->as_string();
        if (s == nullptr) impl_->wrong_type(*n, key, "a string");
        v = s->get();
    }
    impl_->out->insert_or_assign(key, v);
    return v;
}

std::size_t Section::choice_index(std::string_view key, std::optional<std::size_t> def,
                                  const std::vector<std::string_view>& names) {
    std::vector<std::string> allowed(names.begin(), names.end());
    std::optional<std::size_t> v = def;
    if (const toml::node* n = impl_->find(key)) {
        const auto* s = n->as_string();
        if (s == nullptr) impl_->wrong_type(*n, key, "a string");
        v.reset();
        for (std::size_t i = 0; i < names.size(); ++i) {
            if (names[i] == s->get()) v = i;
        }
        if (!v) {
            fail(impl_->ctx->at(*n), key_path(key),
                 fmt::format("value \"{}\" is not allowed; allowed values: {}", s->get(),
                             join(allowed, "\"")));
        }
    } else if (!v) {
        fail(impl_->where, key_path(key),
             fmt::format("required key is missing; allowed values: {}", join(allowed, "\"")));
    }
    impl_->out->insert_or_assign(key, std::string(names[*v]));
    return *v;
}

std::vector<double> Section::numbers(std::string_view key, const Range& r) {
    std::vector<double> v;
    toml::array out;
    if (const toml::node* n = impl_->find(key)) {
        const auto* a = n->as_array();
        if (a == nullptr) impl_->wrong_type(*n, key, "an array of numbers");
        for (std::size_t i = 0; i < a->size(); ++i) {
            const toml::node& e = *a->get(i);
            const std::string element = fmt::format("{}[{}]", key, i);
            const double x = impl_->to_number(element, e);
            if (!r.contains(x)) impl_->out_of_range(e, element, num(x), r.text());
            v.push_back(x);
            out.push_back(x);
        }
    }
    impl_->out->insert_or_assign(key, std::move(out));
    return v;
}

std::vector<double> Section::numbers(std::string_view key, const Range& r,
                                     std::vector<double> def) {
    if (impl_->find(key) != nullptr) return numbers(key, r);
    toml::array out;
    for (const double x : def) out.push_back(x);
    impl_->out->insert_or_assign(key, std::move(out));
    return def;
}

std::vector<std::uint16_t> Section::u16s(std::string_view key, std::vector<std::uint16_t> def,
                                         std::int64_t lo) {
    std::vector<std::uint16_t> v = std::move(def);
    if (const toml::node* n = impl_->find(key)) {
        const auto* a = n->as_array();
        if (a == nullptr) impl_->wrong_type(*n, key, "an array of integers");
        v.clear();
        for (std::size_t i = 0; i < a->size(); ++i) {
            const toml::node& e = *a->get(i);
            const std::string element = fmt::format("{}[{}]", key, i);
            const auto* x = e.as_integer();
            if (x == nullptr) impl_->wrong_type(e, element, "an integer");
            if (x->get() < lo || x->get() > 0xFFFF)
                impl_->out_of_range(e, element, std::to_string(x->get()),
                                    fmt::format("[{}, 65535]", lo));
            v.push_back(static_cast<std::uint16_t>(x->get()));
        }
    }
    toml::array out;
    for (const auto x : v) out.push_back(static_cast<std::int64_t>(x));
    impl_->out->insert_or_assign(key, std::move(out));
    return v;
}

std::vector<std::string> Section::strings(std::string_view key, std::vector<std::string> def,
                                          std::size_t max_length) {
    std::vector<std::string> v = std::move(def);
    if (const toml::node* n = impl_->find(key)) {
        const auto* a = n->as_array();
        if (a == nullptr) impl_->wrong_type(*n, key, "an array of strings");
        v.clear();
        for (std::size_t i = 0; i < a->size(); ++i) {
            const toml::node& e = *a->get(i);
            const std::string element = fmt::format("{}[{}]", key, i);
            const auto* x = e.as_string();
            if (x == nullptr) impl_->wrong_type(e, element, "a string");
            if (x->get().size() > max_length)
                impl_->out_of_range(e, element, fmt::format("{} characters", x->get().size()),
                                    fmt::format("at most {} characters", max_length));
            v.push_back(x->get());
        }
    }
    toml::array out;
    for (const auto& x : v) out.push_back(x);
    impl_->out->insert_or_assign(key, std::move(out));
    return v;
}

Section Section::sub(std::string_view key) {
    const toml::table* t = nullptr;
    Origin w = impl_->where;
    if (const toml::node* n = impl_->find(key)) {
        t = n->as_table();
        if (t == nullptr) impl_->wrong_type(*n, key, "a table");
        const Origin o = impl_->ctx->at(*n);
        if (o.line > 0) w = o;  // implicit tables ([a.b] defines a) have no position
    }
    auto [it, inserted] = impl_->out->insert_or_assign(key, toml::table{});
    (void)inserted;
    return make_section(*impl_->ctx, t, key_path(key), *it->second.as_table(), w);
}

std::vector<Section> Section::tables(std::string_view key) {
    std::vector<Section> result;
    const toml::node* n = impl_->find(key);
    if (n == nullptr) return result;
    const auto* a = n->as_array();
    if (a == nullptr)
        impl_->wrong_type(*n, key, fmt::format("an array of tables ([[{}]])", key_path(key)));
    auto [it, inserted] = impl_->out->insert_or_assign(key, toml::array{});
    (void)inserted;
    toml::array& out = *it->second.as_array();
    for (std::size_t i = 0; i < a->size(); ++i) {
        const toml::node& e = *a->get(i);
        const std::string name = fmt::format("{}.{}", key, i);
        const auto* t = e.as_table();
        if (t == nullptr) impl_->wrong_type(e, name, "a table");
        out.push_back(toml::table{});
        result.push_back(
            make_section(*impl_->ctx, t, key_path(name), *out.back().as_table(), impl_->ctx->at(e)));
    }
    return result;
}

void Section::finish() const {
    if (impl_->table == nullptr) return;
    for (auto&& [k, v] : *impl_->table) {
        const auto& known = impl_->known;
        if (std::find(known.begin(), known.end(), k.str()) != known.end()) continue;
        const std::string where =
            impl_->path.empty() ? "at the top level" : "in [" + impl_->path + "]";
        fail(impl_->ctx->at(k, v), key_path(k.str()),
             fmt::format("unknown key; the keys allowed {} are: {}", where, join(known)));
    }
}

}  // namespace lidar::config
