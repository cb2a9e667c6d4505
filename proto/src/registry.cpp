// The method registry (registry.hpp). Parameters are checked with the helpers of params.hpp,
// so that a method's errors read the same whether the registry or a handler finds them.
#include "lidar/proto/registry.hpp"

#include <boost/json.hpp>
#include <cmath>
#include <stdexcept>

#include "lidar/proto/error_codes.hpp"
#include "lidar/proto/params.hpp"

namespace lidar::proto {

namespace json = boost::json;

namespace {

// "60" for a whole number, as a client would write it; the shortest exact form otherwise.
std::string number_text(double v) {
    if (std::floor(v) == v && std::fabs(v) < 1e15)
        return std::to_string(static_cast<std::int64_t>(v));
    return to_json(json::value(v));
}

// "parameter 's' must be in [0, 60], got 61" (or "at least", "at most" for a half range).
Status check_number_range(const ParamSpec& p, double v) {
    if (v >= p.min_number && v <= p.max_number) return {};
    std::string range;
    if (std::isinf(p.max_number)) {
        range = "at least " + number_text(p.min_number);
    } else if (std::isinf(p.min_number)) {
        range = "at most " + number_text(p.max_number);
    } else {
        range = "in [" + number_text(p.min_number) + ", " + number_text(p.max_number) + "]";
    }
    return invalid_params("parameter '" + p.name + "' must be " + range + ", got " +
                          number_text(v));
}

// As get_optional_choice: "parameter 'target' must be one of infinity, max-capture,
// dynamic-range, given-q, got 'best'".
Status check_choice(const ParamSpec& p, const std::string& v) {
    if (p.choices.empty()) return {};
    std::string list;
    for (const std::string& c : p.choices) {
        if (c == v) return {};
        list += (list.empty() ? "" : ", ") + c;
    }
    return invalid_params("parameter '" + p.name + "' must be one of " + list + ", got '" + v +
                          "'");
}

// One declared parameter: of its type, range and choices when present; present when
// required.
Status check_param(const ParamSpec& p, const json::value& params) {
    bool present = false;
    switch (p.type) {
        case ParamType::boolean: {
            auto v = get_optional_bool(params, p.name);
            if (!v) return v.error();
            present = v.value().has_value();
            break;
        }
        case ParamType::integer: {
            auto v = get_optional_integer(params, p.name, p.min_integer, p.max_integer);
            if (!v) return v.error();
            present = v.value().has_value();
            break;
        }
        case ParamType::number: {
            auto v = get_optional_number(params, p.name);
            if (!v) return v.error();
            present = v.value().has_value();
            if (present) {
                if (auto st = check_number_range(p, *v.value()); !st) return st;
            }
            break;
        }
        case ParamType::string: {
            auto v = get_optional_string(params, p.name);
            if (!v) return v.error();
            present = v.value().has_value();
            if (present) {
                if (auto st = check_choice(p, *v.value()); !st) return st;
            }
            break;
        }
        case ParamType::number_array: {
            auto v = get_optional_number_array(params, p.name);
            if (!v) return v.error();
            present = v.value().has_value();
            break;
        }
        case ParamType::string_array: {
            auto v = get_optional_string_array(params, p.name);
            if (!v) return v.error();
            present = v.value().has_value();
            break;
        }
    }
    if (!present && p.required) return invalid_params("missing parameter '" + p.name + "'");
    return {};
}

ParamSpec make(std::string name, ParamType type, param::Presence presence) {
    ParamSpec p;
    p.name = std::move(name);
    p.type = type;
    p.required = presence == param::Presence::required;
    return p;
}

[[noreturn]] void refuse(const std::string& method, const std::string& why) {
    throw std::logic_error("method registry: " + method + ": " + why);
}

void check_spec(const MethodSpec& spec) {
    if (spec.name.empty()) refuse("(no name)", "a method needs a name");
    if (spec.read_only() && spec.long_running())
        refuse(spec.name, "a read-only method cannot start a long operation");
    for (std::size_t i = 0; i < spec.params.size(); ++i) {
        const ParamSpec& p = spec.params[i];
        if (p.name.empty()) refuse(spec.name, "a parameter needs a name");
        for (std::size_t j = 0; j < i; ++j) {
            if (spec.params[j].name == p.name)
                refuse(spec.name, "parameter '" + p.name + "' declared twice");
        }
        if (p.min_integer > p.max_integer || !(p.min_number <= p.max_number))
            refuse(spec.name, "parameter '" + p.name + "' has an empty range");
        if (!p.choices.empty() && p.type != ParamType::string)
            refuse(spec.name, "parameter '" + p.name + "': only a string has choices");
    }
}

}  // namespace

std::string_view describe(ParamType type) noexcept {
    switch (type) {
        case ParamType::boolean:
            return "a boolean";
        case ParamType::integer:
            return "an integer";
        case ParamType::number:
            return "a number";
        case ParamType::string:
            return "a string";
        case ParamType::number_array:
            return "an array of numbers";
        case ParamType::string_array:
            return "an array of strings";
    }
    return "a value";
}

namespace param {

ParamSpec boolean(std::string name, Presence presence) {
    return make(std::move(name), ParamType::boolean, presence);
}

ParamSpec integer(std::string name, std::int64_t min, std::int64_t max, Presence presence) {
    ParamSpec p = make(std::move(name), ParamType::integer, presence);
    p.min_integer = min;
    p.max_integer = max;
    return p;
}

ParamSpec number(std::string name, Presence presence) {
    return make(std::move(name), ParamType::number, presence);
}

ParamSpec number_in(std::string name, double min, double max, Presence presence) {
    ParamSpec p = make(std::move(name), ParamType::number, presence);
    p.min_number = min;
    p.max_number = max;
    return p;
}

ParamSpec string(std::string name, Presence presence) {
    return make(std::move(name), ParamType::string, presence);
}

ParamSpec choice(std::string name, std::vector<std::string> allowed, Presence presence) {
    ParamSpec p = make(std::move(name), ParamType::string, presence);
    p.choices = std::move(allowed);
    return p;
}

ParamSpec numbers(std::string name, Presence presence) {
    return make(std::move(name), ParamType::number_array, presence);
}

ParamSpec strings(std::string name, Presence presence) {
    return make(std::move(name), ParamType::string_array, presence);
}

}  // namespace param

const ParamSpec* MethodSpec::param(std::string_view param_name) const noexcept {
    for (const ParamSpec& p : params) {
        if (p.name == param_name) return &p;
    }
    return nullptr;
}

// --- Args -------------------------------------------------------------------------------

const json::value* Args::find(std::string_view name) const noexcept {
    const json::value* v = params_->if_contains(name);
    return v != nullptr && !v->is_null() ? v : nullptr;
}

std::optional<bool> Args::boolean(std::string_view name) const {
    const json::value* v = find(name);
    if (v == nullptr || !v->is_bool()) return std::nullopt;
    return v->get_bool();
}

std::optional<std::int64_t> Args::integer(std::string_view name) const {
    const json::value* v = find(name);
    if (v == nullptr) return std::nullopt;
    if (v->is_int64()) return v->get_int64();
    // A checked call has a uint64 only up to the spec's max, and a double only whole and
    // within the range; anything else reads as absent rather than wrapped or truncated.
    if (v->is_uint64()) {
        if (v->get_uint64() > static_cast<std::uint64_t>(std::numeric_limits<std::int64_t>::max()))
            return std::nullopt;
        return static_cast<std::int64_t>(v->get_uint64());
    }
    if (v->is_double()) {
        const double d = v->get_double();
        constexpr double kTwo63 = 9223372036854775808.0;
        if (!std::isfinite(d) || std::floor(d) != d || d >= kTwo63 || d < -kTwo63)
            return std::nullopt;
        return static_cast<std::int64_t>(d);
    }
    return std::nullopt;
}

std::optional<double> Args::number(std::string_view name) const {
    const json::value* v = find(name);
    if (v == nullptr || !v->is_number()) return std::nullopt;
    return v->to_number<double>();
}

std::optional<std::string> Args::string(std::string_view name) const {
    const json::value* v = find(name);
    if (v == nullptr || !v->is_string()) return std::nullopt;
    return std::string(v->get_string());
}

std::optional<std::vector<double>> Args::numbers(std::string_view name) const {
    const json::value* v = find(name);
    if (v == nullptr || !v->is_array()) return std::nullopt;
    std::vector<double> out;
    out.reserve(v->get_array().size());
    for (const json::value& item : v->get_array()) {
        if (!item.is_number()) return std::nullopt;
        out.push_back(item.to_number<double>());
    }
    return out;
}

std::optional<std::vector<std::string>> Args::strings(std::string_view name) const {
    const json::value* v = find(name);
    if (v == nullptr || !v->is_array()) return std::nullopt;
    std::vector<std::string> out;
    out.reserve(v->get_array().size());
    for (const json::value& item : v->get_array()) {
        if (!item.is_string()) return std::nullopt;
        out.emplace_back(item.get_string());
    }
    return out;
}

// --- MethodRegistry ---------------------------------------------------------------------

struct MethodRegistry::Entry {
    MethodSpec spec;
    Handler handler;
};

MethodRegistry::MethodRegistry() = default;
MethodRegistry::~MethodRegistry() = default;

void MethodRegistry::add(MethodSpec spec, Handler handler) {
    check_spec(spec);
    if (find(spec.name) != nullptr) refuse(spec.name, "registered already");
    if (!handler) refuse(spec.name, "no handler");
    entries_.push_back(std::make_unique<Entry>(Entry{std::move(spec), std::move(handler)}));
}

const MethodSpec* MethodRegistry::find(std::string_view name) const noexcept {
    for (const auto& e : entries_) {
        if (e->spec.name == name) return &e->spec;
    }
    return nullptr;
}

std::vector<const MethodSpec*> MethodRegistry::methods() const {
    std::vector<const MethodSpec*> out;
    out.reserve(entries_.size());
    for (const auto& e : entries_) out.push_back(&e->spec);
    return out;
}

Status MethodRegistry::check_params(const MethodSpec& spec, const json::value& params) {
    if (!params.is_null() && !params.is_object()) {
        return invalid_params("params must be an object (named parameters), got " +
                              std::string(type_name(params)));
    }
    if (params.is_object()) {
        for (const json::key_value_pair& kv : params.get_object()) {
            if (spec.param(kv.key()) != nullptr) continue;
            std::string list;
            for (const ParamSpec& p : spec.params) list += (list.empty() ? "" : ", ") + p.name;
            return invalid_params("unknown parameter '" + std::string(kv.key()) + "' (" +
                                  spec.name +
                                  (spec.params.empty() ? " takes none)" : " takes: " + list + ")"));
        }
    }
    for (const ParamSpec& p : spec.params) {
        if (auto st = check_param(p, params); !st) return st;
    }
    return {};
}

void MethodRegistry::call(std::string_view method, const json::value& params,
                          const CallContext& context, Reply reply) const {
    if (!params.is_null() && !params.is_object()) {
        reply(invalid_params("params must be an object"));
        return;
    }
    const Entry* entry = nullptr;
    for (const auto& e : entries_) {
        if (e->spec.name == method) {
            entry = e.get();
            break;
        }
    }
    if (entry == nullptr) {
        reply(RpcError{kMethodNotFound, "unknown method '" + std::string(method) + "'", {}});
        return;
    }
    if (entry->spec.access == Access::operator_role && !context.is_operator) {
        reply(RpcError{kNotPermitted,
                       entry->spec.name + " needs the operator role: this TCP session is read-only "
                                          "(session.authenticate with the operator token)",
                       {}});
        return;
    }
    if (auto st = check_params(entry->spec, params); !st) {
        reply(st.error());
        return;
    }
    static const json::object no_params;
    entry->handler(params.is_object() ? params.get_object() : no_params, context, std::move(reply));
}

}  // namespace lidar::proto
