// The methods of the lidar-focusd API, bound at run time: whoever implements a method (the
// daemon; later a simulation back-end library) adds it once, with its name, who may call it,
// how it completes, a one-line summary, its typed parameters and its handler. The server
// dispatches every request from a registry; tests compare the daemon's registry with API.md
// and with lidarctl's commands. Only Boost.JSON types here: no daemon type is known.
//
// A call is checked before its handler runs: params an object or absent, the caller allowed
// (Access), no member the method does not declare, each declared one of its type and range.
// The handler then reads its parameters through Args, which cannot fail on a checked call.
//
// Threading: add() before the registry is served; call() and the look-ups on the thread that
// serves it (the daemon's event loop). Nothing here locks.
#pragma once

#include <boost/json/object.hpp>
#include <boost/json/storage_ptr.hpp>
#include <boost/json/value.hpp>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "lidar/proto/methods.hpp"
#include "lidar/proto/result.hpp"

namespace lidar::proto {

/// Who may call a method.
enum class Access : std::uint8_t {
    /// Any session, an unauthenticated TCP session too: it changes nothing on the instrument
    /// (session.authenticate and events.subscribe change only the session itself).
    read_only,
    /// A Unix-socket session, or a TCP session that presented the operator token.
    operator_role,
};

/// The JSON type of a parameter.
enum class ParamType : std::uint8_t {
    boolean,
    integer,  ///< a whole number: an integer, or a double with no fraction (1e3)
    number,   ///< a finite number
    string,
    number_array,  ///< an array of finite numbers
    string_array,
};

/// "a boolean", "an integer", "a number", "a string", "an array of numbers", "an array of
/// strings": as in the messages of a parameter of the wrong type.
[[nodiscard]] std::string_view describe(ParamType type) noexcept;

/// One named parameter of a method. Build it with the functions of namespace `param`.
struct ParamSpec {
    std::string name;
    ParamType type = ParamType::string;
    bool required = false;  ///< absent (or null) is -32602 "missing parameter 'name'"
    /// integer: the values allowed, inclusive ("must be in [1, 1000], got 0").
    std::int64_t min_integer = std::numeric_limits<std::int64_t>::min();
    std::int64_t max_integer = std::numeric_limits<std::int64_t>::max();
    /// number: the values allowed, inclusive.
    double min_number = -std::numeric_limits<double>::infinity();
    double max_number = std::numeric_limits<double>::infinity();
    /// string: the values allowed, in the order the error message lists them; empty: any.
    std::vector<std::string> choices{};
};

namespace param {

enum class Presence : std::uint8_t { optional, required };
inline constexpr Presence optional = Presence::optional;
inline constexpr Presence required = Presence::required;

[[nodiscard]] ParamSpec boolean(std::string name, Presence presence = optional);
[[nodiscard]] ParamSpec integer(std::string name, std::int64_t min, std::int64_t max,
                                Presence presence = optional);
[[nodiscard]] ParamSpec number(std::string name, Presence presence = optional);
[[nodiscard]] ParamSpec number_in(std::string name, double min, double max,
                                  Presence presence = optional);
[[nodiscard]] ParamSpec string(std::string name, Presence presence = optional);
/// A string that is one of `allowed`.
[[nodiscard]] ParamSpec choice(std::string name, std::vector<std::string> allowed,
                               Presence presence = optional);
[[nodiscard]] ParamSpec numbers(std::string name, Presence presence = optional);
[[nodiscard]] ParamSpec strings(std::string name, Presence presence = optional);

}  // namespace param

/// What a method is, apart from its handler.
struct MethodSpec {
    std::string name;
    Access access = Access::operator_role;
    Completion completion = Completion::reply;
    std::string summary{};            ///< one line, as in API.md
    std::vector<ParamSpec> params{};  ///< every parameter it takes, in API.md's order

    [[nodiscard]] bool read_only() const noexcept { return access == Access::read_only; }
    /// Starts a long operation: the reply {"operation": id} comes at once.
    [[nodiscard]] bool long_running() const noexcept { return completion != Completion::reply; }
    /// The parameter named `param_name`, or nullptr.
    [[nodiscard]] const ParamSpec* param(std::string_view param_name) const noexcept;
};

/// Who calls, as the server knows it.
struct CallContext {
    std::uint64_t session = 0;  ///< the calling session (the daemon's SessionId); 0: none
    bool is_operator = false;   ///< may call Access::operator_role methods
    /// An arena for a result that is serialised when it is replied and never kept
    /// (status.get). It lives until the handler returns: only a reply given before that may
    /// use it. Default: the heap.
    boost::json::storage_ptr scratch{};
};

/// Sends the result, or the error, of one call. Call it exactly once, at once or later, on
/// the thread that serves the registry.
using Reply = std::function<void(Result<boost::json::object>)>;
/// Runs a checked call: `params` is an object (empty when the request had none).
using Handler =
    std::function<void(const boost::json::object& params, const CallContext& context, Reply reply)>;

/// A Handler for a method that answers before it returns: `answer(params, context)` gives
/// the result or the error to reply.
template <class Answer>
[[nodiscard]] Handler at_once(Answer answer) {
    return
        [answer = std::move(answer)](const boost::json::object& params, const CallContext& context,
                                     Reply reply) { reply(answer(params, context)); };
}

/// Reads the params of a call that MethodRegistry::call has checked. A parameter that is
/// absent or null reads as nullopt; so does a member of another type than the one asked for
/// (which a checked call has only when the handler asks for a type its spec does not declare).
class Args {
  public:
    explicit Args(const boost::json::object& params) noexcept : params_(&params) {}

    [[nodiscard]] std::optional<bool> boolean(std::string_view name) const;
    [[nodiscard]] std::optional<std::int64_t> integer(std::string_view name) const;
    [[nodiscard]] std::optional<double> number(std::string_view name) const;
    [[nodiscard]] std::optional<std::string> string(std::string_view name) const;
    [[nodiscard]] std::optional<std::vector<double>> numbers(std::string_view name) const;
    [[nodiscard]] std::optional<std::vector<std::string>> strings(std::string_view name) const;

  private:
    [[nodiscard]] const boost::json::value* find(std::string_view name) const noexcept;

    const boost::json::object* params_;
};

class MethodRegistry {
  public:
    MethodRegistry();
    ~MethodRegistry();
    MethodRegistry(const MethodRegistry&) = delete;
    MethodRegistry& operator=(const MethodRegistry&) = delete;

    /// Binds `spec` to `handler`. Throws std::logic_error naming the method when its name is
    /// empty or already taken, the handler is empty, a parameter is declared twice, or a
    /// read-only method would start a long operation (a read-only session cannot own one).
    void add(MethodSpec spec, Handler handler);

    /// The method named `name`, or nullptr.
    [[nodiscard]] const MethodSpec* find(std::string_view name) const noexcept;
    /// Every method, in the order added.
    [[nodiscard]] std::vector<const MethodSpec*> methods() const;
    [[nodiscard]] std::size_t size() const noexcept { return entries_.size(); }

    /// Answers one call through `reply`, exactly once: -32602 when params is neither an
    /// object nor null; -32601 "unknown method 'x'"; -32002 for an operator method without
    /// context.is_operator; -32602 when params do not match the spec (check_params);
    /// otherwise whatever the handler replies, at once or later.
    void call(std::string_view method, const boost::json::value& params, const CallContext& context,
              Reply reply) const;

    /// `params` against `spec`: an object or null; no member it does not declare ("unknown
    /// parameter 'positon_um' (stage.move takes: axis, position_um)"); each declared one
    /// absent or null when optional, else of its type ("parameter 'shots' must be an integer,
    /// got string"), range ("parameter 'limit' must be in [1, 1000], got 0") and choices.
    /// Parameters are checked in the spec's order; the first problem is returned.
    [[nodiscard]] static Status check_params(const MethodSpec& spec,
                                             const boost::json::value& params);

  private:
    struct Entry;
    std::vector<std::unique_ptr<Entry>> entries_;
};

}  // namespace lidar::proto
