// to_json and type_name (message.hpp).
#include <algorithm>
#include <array>
#include <boost/json.hpp>
#include <charconv>
#include <cmath>
#include <cstring>
#include <exception>
#include <string>

#include "lidar/proto/message.hpp"

namespace lidar::proto {
namespace {

namespace json = boost::json;

// Appends to a std::string through a pointer into storage grown ahead of the writes:
// std::string's push_back and append check and grow on every call, and they are most of the
// time of writing a reply that way. The string holds the written bytes again on destruction,
// or, when an exception (std::bad_alloc) ends the write, what it held before.
class Writer {
  public:
    explicit Writer(std::string& out)
        : out_(out), start_(out.size()), used_(start_), exceptions_(std::uncaught_exceptions()) {}
    ~Writer() { out_.resize(std::uncaught_exceptions() > exceptions_ ? start_ : used_); }
    Writer(const Writer&) = delete;
    Writer& operator=(const Writer&) = delete;

    // Room for n more bytes; commit() what was written there.
    char* room(std::size_t n) {
        if (out_.size() - used_ < n) grow(n);
        return out_.data() + used_;
    }
    void commit(std::size_t n) noexcept { used_ += n; }

    void put(char c) {
        *room(1) = c;
        commit(1);
    }
    void put(std::string_view text) {
        if (text.empty()) return;
        std::memcpy(room(text.size()), text.data(), text.size());
        commit(text.size());
    }

  private:
    // Out of line: the writes above stay small enough to be inlined.
    [[gnu::noinline]] void grow(std::size_t n) {
        out_.resize(std::max(2 * out_.size(), used_ + n + 256));
    }

    std::string& out_;
    std::size_t start_;
    std::size_t used_;
    int exceptions_;
};

void write_double(Writer& w, double d) {
    if (!std::isfinite(d)) {
        w.put("null");
        return;
    }
    constexpr std::size_t kMax = 32;
    char* begin = w.room(kMax);
    const auto [end, ec] = std::to_chars(begin, begin + kMax, d);
    const std::string_view text(begin, static_cast<std::size_t>(end - begin));
    w.commit(text.size());
    // Keep the number a double when read back: "100" would come back as an integer.
    if (text.find_first_of(".eE") == std::string_view::npos) w.put(".0");
}

template <class Int>
void write_integer(Writer& w, Int value) {
    constexpr std::size_t kMax = 24;
    char* begin = w.room(kMax);
    const auto [end, ec] = std::to_chars(begin, begin + kMax, value);
    w.commit(static_cast<std::size_t>(end - begin));
}

// A JSON string literal, escaped in place. Runs of bytes that need no escape are copied in
// one piece (a status reply is mostly such runs). Bytes >= 0x80 pass through: the API's text
// is UTF-8 and parse_message checks it.
constexpr std::array<bool, 256> kNeedsEscape = [] {
    std::array<bool, 256> table{};
    for (std::size_t c = 0; c < 0x20; ++c) table[c] = true;
    table['"'] = true;
    table['\\'] = true;
    return table;
}();

void write_string(Writer& w, std::string_view s) {
    w.put('"');
    std::size_t run = 0;  // start of the bytes not yet copied
    for (std::size_t i = 0; i < s.size(); ++i) {
        const auto c = static_cast<unsigned char>(s[i]);
        if (!kNeedsEscape[c]) continue;
        w.put(s.substr(run, i - run));
        run = i + 1;
        switch (c) {
            case '"':
                w.put("\\\"");
                break;
            case '\\':
                w.put("\\\\");
                break;
            case '\n':
                w.put("\\n");
                break;
            case '\r':
                w.put("\\r");
                break;
            case '\t':
                w.put("\\t");
                break;
            case '\b':
                w.put("\\b");
                break;
            case '\f':
                w.put("\\f");
                break;
            default: {
                static constexpr char kHex[] = "0123456789abcdef";
                const char escape[] = {'\\', 'u', '0', '0', kHex[c >> 4], kHex[c & 0xF]};
                w.put(std::string_view(escape, sizeof escape));
            }
        }
    }
    w.put(s.substr(run));
    w.put('"');
}

void write_value(Writer& w, const json::value& v) {
    switch (v.kind()) {
        case json::kind::null:
            w.put("null");
            return;
        case json::kind::bool_:
            w.put(v.get_bool() ? std::string_view("true") : std::string_view("false"));
            return;
        case json::kind::int64:
            write_integer(w, v.get_int64());
            return;
        case json::kind::uint64:
            write_integer(w, v.get_uint64());
            return;
        case json::kind::double_:
            write_double(w, v.get_double());
            return;
        case json::kind::string:
            write_string(w, std::string_view(v.get_string()));
            return;
        case json::kind::array: {
            w.put('[');
            bool first = true;
            for (const json::value& item : v.get_array()) {
                if (!first) w.put(',');
                first = false;
                write_value(w, item);
            }
            w.put(']');
            return;
        }
        case json::kind::object: {
            w.put('{');
            bool first = true;
            for (const json::key_value_pair& kv : v.get_object()) {
                if (!first) w.put(',');
                first = false;
                write_string(w, std::string_view(kv.key()));
                w.put(':');
                write_value(w, kv.value());
            }
            w.put('}');
            return;
        }
    }
}

}  // namespace

void append_json(std::string& out, const json::value& value) {
    Writer w(out);
    write_value(w, value);
}

void append_json_string(std::string& out, std::string_view text) {
    Writer w(out);
    write_string(w, text);
}

std::string to_json(const json::value& value) {
    std::string out;
    append_json(out, value);
    return out;
}

std::string_view type_name(const json::value& value) noexcept {
    switch (value.kind()) {
        case json::kind::null:
            return "null";
        case json::kind::bool_:
            return "boolean";
        case json::kind::int64:
        case json::kind::uint64:
        case json::kind::double_:
            return "number";
        case json::kind::string:
            return "string";
        case json::kind::array:
            return "array";
        case json::kind::object:
            return "object";
    }
    return "value";
}

}  // namespace lidar::proto
