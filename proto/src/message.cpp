// parse_message and the serialisers (message.hpp).
#include "lidar/proto/message.hpp"

#include <boost/json.hpp>
#include <cstdint>
#include <string>

namespace lidar::proto {
namespace {

namespace json = boost::json;

/// Offset of the first byte that is not part of well-formed UTF-8 (no overlong forms, no
/// surrogates, nothing above U+10FFFF), or npos.
std::size_t invalid_utf8_offset(std::string_view s) noexcept {
    const auto byte = [&](std::size_t i) { return static_cast<unsigned char>(s[i]); };
    const auto continuation = [&](std::size_t i) {
        return i < s.size() && (byte(i) & 0xC0U) == 0x80U;
    };
    std::size_t i = 0;
    while (i < s.size()) {
        const unsigned char b = byte(i);
        if (b < 0x80U) {
            ++i;
            continue;
        }
        std::size_t length = 0;
        unsigned char min_second = 0x80U;
        unsigned char max_second = 0xBFU;
        if (b >= 0xC2U && b <= 0xDFU) {
            length = 2;
        } else if (b >= 0xE0U && b <= 0xEFU) {
            length = 3;
            if (b == 0xE0U) min_second = 0xA0U;  // overlong
            if (b == 0xEDU) max_second = 0x9FU;  // surrogates
        } else if (b >= 0xF0U && b <= 0xF4U) {
            length = 4;
            if (b == 0xF0U) min_second = 0x90U;  // overlong
            if (b == 0xF4U) max_second = 0x8FU;  // above U+10FFFF
        } else {
            return i;
        }
        if (i + 1 >= s.size() || byte(i + 1) < min_second || byte(i + 1) > max_second) return i;
        for (std::size_t k = 2; k < length; ++k) {
            if (!continuation(i + k)) return i;
        }
        i += length;
    }
    return std::string_view::npos;
}

ParseFailure failure(int code, std::string message, json::value id = nullptr) {
    return ParseFailure{std::move(id), RpcError{code, std::move(message), std::nullopt}};
}

std::string quoted_json(const json::value& v) {
    std::string text = to_json(v);
    constexpr std::size_t kMaxShown = 40;
    if (text.size() > kMaxShown) {
        // Cut at a character boundary: the message goes back to the client as UTF-8.
        std::size_t cut = kMaxShown;
        while (cut > 0 && (static_cast<unsigned char>(text[cut]) & 0xC0U) == 0x80U) --cut;
        text = text.substr(0, cut) + "...";
    }
    return text;
}

bool valid_id(const json::value& id) {
    return id.is_string() || id.is_number();
}

// A request's id is echoed back exactly: a string, or an integer that fits 64 bits. A
// number the parser holds as a double (1.5, 1e999, 2^70) would come back changed (1e999 as
// null, 2^70 rounded), so it is refused.
bool valid_request_id(const json::value& id) {
    return id.is_string() || id.is_int64() || id.is_uint64();
}

ParsedMessage parse_response(const json::object& o) {
    const json::value* id = o.if_contains("id");
    if (id == nullptr) return failure(kInvalidRequest, "a response must have an id");
    if (!valid_id(*id) && !id->is_null()) {
        return failure(kInvalidRequest,
                       "id must be a number, a string or null, got " + std::string(type_name(*id)));
    }
    const json::value* result = o.if_contains("result");
    const json::value* error = o.if_contains("error");
    if (result != nullptr && error != nullptr) {
        return failure(kInvalidRequest, "a response must not have both result and error", *id);
    }
    Response r;
    r.id = *id;
    if (result != nullptr) {
        r.result = *result;
        return r;
    }
    if (!error->is_object()) {
        return failure(kInvalidRequest,
                       "error must be an object, got " + std::string(type_name(*error)), *id);
    }
    const json::object& e = error->get_object();
    const json::value* code = e.if_contains("code");
    const json::value* message = e.if_contains("message");
    if (code == nullptr || !code->is_int64() || code->get_int64() < INT32_MIN ||
        code->get_int64() > INT32_MAX) {
        return failure(kInvalidRequest, "error.code must be an integer", *id);
    }
    if (message == nullptr || !message->is_string()) {
        return failure(kInvalidRequest, "error.message must be a string", *id);
    }
    RpcError err{static_cast<int>(code->get_int64()), std::string(message->get_string()),
                 std::nullopt};
    if (const json::value* data = e.if_contains("data")) err.data = *data;
    r.error = std::move(err);
    return r;
}

// The lines are written as text in one buffer: no envelope object, no copy of the result
// (the reply to status.get is written for every request of every client).
constexpr std::string_view kHeader = "{\"jsonrpc\":\"2.0\"";

// `{"jsonrpc":"2.0","id":ID`, the start of every line but a notification's.
std::string line_with_id(const json::value& id) {
    std::string line(kHeader);
    line += ",\"id\":";
    append_json(line, id);
    return line;
}

}  // namespace

ParsedMessage parse_message(std::string_view line) {
    if (const std::size_t bad = invalid_utf8_offset(line); bad != std::string_view::npos) {
        return failure(kParseError, "invalid UTF-8 at byte " + std::to_string(bad));
    }
    if (line.find_first_not_of(" \t\r\n") == std::string_view::npos) {
        return failure(kParseError, "malformed JSON: empty message");
    }

    // The parser's working stack lives in this buffer (requests are shallow); only the
    // value tree is allocated.
    unsigned char scratch[512];
    json::stream_parser parser(json::storage_ptr(), json::parse_options(), scratch);
    json::error_code ec;
    const std::size_t used = parser.write_some(line.data(), line.size(), ec);
    if (ec) {
        return failure(kParseError,
                       "malformed JSON at byte " + std::to_string(used) + ": " + ec.message());
    }
    if (used < line.size()) {
        const std::size_t extra = line.find_first_not_of(" \t\r\n", used);
        if (extra != std::string_view::npos) {
            return failure(kParseError,
                           "malformed JSON: unexpected text after the JSON value at byte " +
                               std::to_string(extra));
        }
    }
    parser.finish(ec);
    if (ec || !parser.done()) {
        return failure(kParseError, "malformed JSON: the message ends inside a JSON value");
    }
    const json::value root = parser.release();

    if (!root.is_object()) {
        std::string message =
            "a message must be a JSON object, got " + std::string(type_name(root));
        if (root.is_array()) message += " (batch requests are not supported)";
        return failure(kInvalidRequest, std::move(message));
    }
    const json::object& o = root.get_object();

    // The id is read first so that later failures can be answered with it.
    const json::value* id = o.if_contains("id");
    json::value reply_id = (id != nullptr && valid_request_id(*id)) ? *id : json::value(nullptr);

    const json::value* version = o.if_contains("jsonrpc");
    if (version == nullptr) {
        return failure(kInvalidRequest, "missing \"jsonrpc\": \"2.0\"", reply_id);
    }
    if (!version->is_string() || version->get_string() != "2.0") {
        return failure(kInvalidRequest, "\"jsonrpc\" must be \"2.0\", got " + quoted_json(*version),
                       reply_id);
    }

    const json::value* method = o.if_contains("method");
    if (method == nullptr) {
        if (o.contains("result") || o.contains("error")) return parse_response(o);
        return failure(kInvalidRequest, "missing method", reply_id);
    }
    if (id != nullptr && !valid_request_id(*id)) {
        return failure(kInvalidRequest,
                       id->is_double()
                           ? "id must be a string or an integer of at most 64 bits, got " +
                                 quoted_json(*id) +
                                 " (a fraction, an exponent or out of range: it would not "
                                 "come back unchanged)"
                           : "id must be a string or an integer, got " +
                                 std::string(type_name(*id)));
    }
    if (!method->is_string()) {
        return failure(kInvalidRequest,
                       "method must be a string, got " + std::string(type_name(*method)), reply_id);
    }
    if (method->get_string().empty()) {
        return failure(kInvalidRequest, "method must not be empty", reply_id);
    }
    json::value params = nullptr;
    if (const json::value* p = o.if_contains("params")) {
        if (!p->is_object() && !p->is_array()) {
            return failure(
                kInvalidRequest,
                "params must be an object or an array, got " + std::string(type_name(*p)),
                reply_id);
        }
        params = *p;
    }
    std::string name(method->get_string());
    if (id == nullptr) return Notification{std::move(name), std::move(params)};
    return Request{*id, std::move(name), std::move(params)};
}

std::string result_line(const json::value& id, const json::value& result) {
    std::string line = line_with_id(id);
    line += ",\"result\":";
    append_json(line, result);
    line += "}\n";
    return line;
}

std::string error_line(const json::value& id, int code, std::string message,
                       std::optional<json::value> data) {
    std::string line = line_with_id(id);
    line += ",\"error\":{\"code\":";
    line += std::to_string(code);
    line += ",\"message\":";
    append_json_string(line, message);
    if (data) {
        line += ",\"data\":";
        append_json(line, *data);
    }
    line += "}}\n";
    return line;
}

std::string error_line(const json::value& id, const RpcError& error) {
    return error_line(id, error.code, error.message, error.data);
}

std::string notification_line(std::string_view method, const json::value& params) {
    std::string line(kHeader);
    line += ",\"method\":";
    append_json_string(line, method);
    line += ",\"params\":";
    append_json(line, params);
    line += "}\n";
    return line;
}

std::string request_line(const json::value& id, std::string_view method,
                         const json::value& params) {
    std::string line = line_with_id(id);
    line += ",\"method\":";
    append_json_string(line, method);
    if (!params.is_null()) {
        line += ",\"params\":";
        append_json(line, params);
    }
    line += "}\n";
    return line;
}

json::object error_object(const std::error_code& code, std::string_view message,
                          json::storage_ptr sp) {
    json::object o(3, std::move(sp));
    o["message"] = message;
    o["category"] = code.category().name();
    o["code"] = code.value();
    return o;
}

RpcError device_error(const std::error_code& code, std::string message) {
    json::value data = error_object(code, message);
    return RpcError{kDeviceError, std::move(message), std::move(data)};
}

}  // namespace lidar::proto
