// Typed parameter access (params.hpp).
#include "lidar/proto/params.hpp"

#include <boost/json.hpp>
#include <cmath>
#include <limits>

namespace lidar::proto {
namespace {

namespace json = boost::json;

std::string param(std::string_view name) {
    return "parameter '" + std::string(name) + "'";
}

RpcError wrong_type(std::string_view name, std::string_view expected, const json::value& got) {
    return invalid_params(param(name) + " must be " + std::string(expected) + ", got " +
                          std::string(type_name(got)));
}

/// The parameter's value, nullptr when absent or null; an error when params itself is not
/// an object.
Result<const json::value*> lookup(const json::value& params, std::string_view name) {
    if (params.is_null()) return static_cast<const json::value*>(nullptr);
    if (!params.is_object()) {
        return invalid_params("params must be an object (named parameters), got " +
                              std::string(type_name(params)));
    }
    const json::value* v = params.get_object().if_contains(name);
    if (v != nullptr && v->is_null()) v = nullptr;
    return v;
}

RpcError missing(std::string_view name) {
    return invalid_params("missing " + param(name));
}

Result<double> as_number(const json::value& v, const std::string& what) {
    if (!v.is_number()) {
        return invalid_params(what + " must be a number, got " + std::string(type_name(v)));
    }
    const double d = v.to_number<double>();
    if (!std::isfinite(d)) return invalid_params(what + " must be a finite number");
    return d;
}

Result<std::int64_t> as_integer(const json::value& v, std::string_view name, std::int64_t min,
                                std::int64_t max) {
    std::int64_t i = 0;
    if (v.is_int64()) {
        i = v.get_int64();
    } else if (v.is_uint64()) {
        // The parser keeps only numbers above INT64_MAX as uint64. A negative max must not
        // be converted: as uint64 it would let them through, wrapped to negative values.
        if (max < 0 || v.get_uint64() > static_cast<std::uint64_t>(max)) {
            return invalid_params(param(name) + " must be at most " + std::to_string(max));
        }
        i = static_cast<std::int64_t>(v.get_uint64());
    } else if (v.is_double()) {
        const double d = v.get_double();
        // 2^63 is exactly representable; every double below it with no fraction fits.
        constexpr double kTwo63 = 9223372036854775808.0;
        if (!std::isfinite(d) || std::floor(d) != d || d >= kTwo63 || d < -kTwo63) {
            return invalid_params(param(name) + " must be a whole number, got " + to_json(v));
        }
        i = static_cast<std::int64_t>(d);
    } else {
        return wrong_type(name, "an integer", v);
    }
    if (i < min || i > max) {
        std::string range = max == std::numeric_limits<std::int64_t>::max()
                                ? "at least " + std::to_string(min)
                                : "in [" + std::to_string(min) + ", " + std::to_string(max) + "]";
        return invalid_params(param(name) + " must be " + range + ", got " + std::to_string(i));
    }
    return i;
}

}  // namespace

RpcError invalid_params(std::string message) {
    return RpcError{kInvalidParams, std::move(message), std::nullopt};
}

Status check_params(const json::value& params, std::string_view method,
                    std::initializer_list<std::string_view> allowed) {
    if (params.is_null()) return {};
    if (!params.is_object()) {
        return invalid_params("params must be an object (named parameters), got " +
                              std::string(type_name(params)));
    }
    for (const json::key_value_pair& kv : params.get_object()) {
        bool known = false;
        for (const std::string_view a : allowed) known = known || a == kv.key();
        if (known) continue;
        std::string list;
        for (const std::string_view a : allowed)
            list += (list.empty() ? "" : ", ") + std::string(a);
        return invalid_params("unknown parameter '" + std::string(kv.key()) + "' (" +
                              std::string(method) +
                              (allowed.size() == 0 ? " takes none)" : " takes: " + list + ")"));
    }
    return {};
}

Result<std::optional<double>> get_optional_number(const json::value& params,
                                                  std::string_view name) {
    auto v = lookup(params, name);
    if (!v) return v.error();
    if (v.value() == nullptr) return std::optional<double>();
    auto d = as_number(*v.value(), param(name));
    if (!d) return d.error();
    return std::optional<double>(d.value());
}

Result<double> get_number(const json::value& params, std::string_view name) {
    auto v = get_optional_number(params, name);
    if (!v) return v.error();
    if (!v.value()) return missing(name);
    return *v.value();
}

Result<std::optional<std::int64_t>> get_optional_integer(const json::value& params,
                                                         std::string_view name, std::int64_t min,
                                                         std::int64_t max) {
    auto v = lookup(params, name);
    if (!v) return v.error();
    if (v.value() == nullptr) return std::optional<std::int64_t>();
    auto i = as_integer(*v.value(), name, min, max);
    if (!i) return i.error();
    return std::optional<std::int64_t>(i.value());
}

Result<std::int64_t> get_integer(const json::value& params, std::string_view name, std::int64_t min,
                                 std::int64_t max) {
    auto v = get_optional_integer(params, name, min, max);
    if (!v) return v.error();
    if (!v.value()) return missing(name);
    return *v.value();
}

Result<std::optional<std::string>> get_optional_string(const json::value& params,
                                                       std::string_view name) {
    auto v = lookup(params, name);
    if (!v) return v.error();
    if (v.value() == nullptr) return std::optional<std::string>();
    if (!v.value()->is_string()) return wrong_type(name, "a string", *v.value());
    return std::optional<std::string>(std::string(v.value()->get_string()));
}

Result<std::string> get_string(const json::value& params, std::string_view name) {
    auto v = get_optional_string(params, name);
    if (!v) return v.error();
    if (!v.value()) return missing(name);
    return std::move(*v.value());
}

Result<std::optional<std::string>> get_optional_choice(
    const json::value& params, std::string_view name,
    std::initializer_list<std::string_view> allowed) {
    auto v = get_optional_string(params, name);
    if (!v || !v.value()) return v;
    for (const std::string_view a : allowed) {
        if (a == *v.value()) return v;
    }
    std::string list;
    for (const std::string_view a : allowed) list += (list.empty() ? "" : ", ") + std::string(a);
    return invalid_params(param(name) + " must be one of " + list + ", got '" + *v.value() + "'");
}

Result<std::optional<bool>> get_optional_bool(const json::value& params, std::string_view name) {
    auto v = lookup(params, name);
    if (!v) return v.error();
    if (v.value() == nullptr) return std::optional<bool>();
    if (!v.value()->is_bool()) return wrong_type(name, "a boolean", *v.value());
    return std::optional<bool>(v.value()->get_bool());
}

Result<std::optional<std::vector<double>>> get_optional_number_array(const json::value& params,
                                                                     std::string_view name) {
    auto v = lookup(params, name);
    if (!v) return v.error();
    if (v.value() == nullptr) return std::optional<std::vector<double>>();
    if (!v.value()->is_array()) return wrong_type(name, "an array of numbers", *v.value());
    const json::array& a = v.value()->get_array();
    std::vector<double> out;
    out.reserve(a.size());
    for (std::size_t i = 0; i < a.size(); ++i) {
        auto d = as_number(a[i], param(name) + " item " + std::to_string(i));
        if (!d) return d.error();
        out.push_back(d.value());
    }
    return std::optional<std::vector<double>>(std::move(out));
}

Result<std::vector<double>> get_number_array(const json::value& params, std::string_view name) {
    auto v = get_optional_number_array(params, name);
    if (!v) return v.error();
    if (!v.value()) return missing(name);
    return std::move(*v.value());
}

Result<std::optional<std::vector<std::string>>> get_optional_string_array(const json::value& params,
                                                                          std::string_view name) {
    auto v = lookup(params, name);
    if (!v) return v.error();
    if (v.value() == nullptr) return std::optional<std::vector<std::string>>();
    if (!v.value()->is_array()) return wrong_type(name, "an array of strings", *v.value());
    std::vector<std::string> out;
    const json::array& a = v.value()->get_array();
    for (std::size_t i = 0; i < a.size(); ++i) {
        if (!a[i].is_string()) {
            return invalid_params(param(name) + " item " + std::to_string(i) +
                                  " must be a string, got " + std::string(type_name(a[i])));
        }
        out.emplace_back(a[i].get_string());
    }
    return std::optional<std::vector<std::string>>(std::move(out));
}

Result<std::optional<std::int64_t>> get_optional_operation(const json::value& params,
                                                           std::string_view name) {
    return get_optional_integer(params, name, 1, std::numeric_limits<std::int64_t>::max());
}

}  // namespace lidar::proto
