// JSON-RPC 2.0 messages of the lidar-focusd API, one JSON object per line (API.md,
// "Transport"): parsing a received line and writing the lines to send.
//
// Errors: parse_message never throws on input; whatever is wrong with a line comes back as
// a ParseFailure that carries the JSON-RPC error to answer with. The serialisers throw only
// std::bad_alloc. All functions may be called from any thread (no shared state).
#pragma once

#include <boost/json/value.hpp>
#include <cassert>
#include <optional>
#include <string>
#include <string_view>
#include <system_error>
#include <utility>
#include <variant>

#include "lidar/proto/error_codes.hpp"

namespace lidar::proto {

/// A JSON-RPC error object: {"code", "message", "data"?}.
struct RpcError {
    int code = kInternalError;
    std::string message;  ///< says what was wrong: "params must be an object, got string"
    std::optional<boost::json::value> data;
};

/// A call that expects a reply. id is a number or a string (never null here).
struct Request {
    boost::json::value id;
    std::string method;
    boost::json::value params;  ///< an object or an array; null when absent
};

/// A call without id: no reply is sent.
struct Notification {
    std::string method;
    boost::json::value params;  ///< an object or an array; null when absent
};

/// A reply: either result or error is set.
struct Response {
    boost::json::value id;  ///< null in an error reply to a request whose id was unreadable
    std::optional<boost::json::value> result;
    std::optional<RpcError> error;

    [[nodiscard]] bool ok() const noexcept { return result.has_value(); }
};

/// A line that is not a valid JSON-RPC message. Answer it with error_line(id, error).
struct ParseFailure {
    boost::json::value id;  ///< the request's id when it could be read, else null
    RpcError error;
};

using ParsedMessage = std::variant<Request, Notification, Response, ParseFailure>;

/// Parses one line (without its "\n"; a trailing "\r" and surrounding whitespace are
/// allowed). -32700 for invalid UTF-8 or malformed JSON (with the byte offset), -32600 for
/// a value that is not a request, notification or response (non-object, batch, missing or
/// wrong "jsonrpc", bad id type, missing method, params neither object nor array, a
/// response with both or neither of result and error).
[[nodiscard]] ParsedMessage parse_message(std::string_view line);

/// `{"jsonrpc":"2.0","id":ID,"result":RESULT}\n`.
[[nodiscard]] std::string result_line(const boost::json::value& id,
                                      const boost::json::value& result);

/// `{"jsonrpc":"2.0","id":ID,"error":{"code","message","data"?}}\n`. id null when the
/// request's id is unknown.
[[nodiscard]] std::string error_line(const boost::json::value& id, int code, std::string message,
                                     std::optional<boost::json::value> data = std::nullopt);
[[nodiscard]] std::string error_line(const boost::json::value& id, const RpcError& error);

/// `{"jsonrpc":"2.0","method":METHOD,"params":PARAMS}\n` (server to client).
[[nodiscard]] std::string notification_line(std::string_view method,
                                            const boost::json::value& params);

/// `{"jsonrpc":"2.0","id":ID,"method":METHOD,"params":PARAMS}\n`; params omitted when null.
[[nodiscard]] std::string request_line(const boost::json::value& id, std::string_view method,
                                       const boost::json::value& params);

/// The error object used wherever the API reports a driver error: status.get "fault",
/// stage.move_done "error", the `fault` notification and the data of -32000:
/// {"message": message, "category": code.category().name(), "code": code.value()}.
[[nodiscard]] boost::json::object error_object(const std::error_code& code,
                                               std::string_view message,
                                               boost::json::storage_ptr sp = {});

/// -32000 device error with error_object(code, message) as data; message as the text.
[[nodiscard]] RpcError device_error(const std::error_code& code, std::string message);

/// Compact JSON text of a value, on one line. Unlike boost::json::serialize, doubles are
/// written in the shortest form that reads back exactly ("1.5", not "1.5E0"), and
/// non-finite doubles (which JSON cannot express) are written as null.
[[nodiscard]] std::string to_json(const boost::json::value& value);

/// to_json, appended to `out`.
void append_json(std::string& out, const boost::json::value& value);

/// The JSON string literal of `text` (quoted and escaped), appended to `out`.
void append_json_string(std::string& out, std::string_view text);

/// "null", "boolean", "number", "string", "array" or "object", for messages.
[[nodiscard]] std::string_view type_name(const boost::json::value& value) noexcept;

}  // namespace lidar::proto
