#include "json_writer.hpp"

#include <cmath>
#include <stdexcept>
#include <string>
#include <variant>

namespace lidar::cli {
namespace {

struct CellJson {
    std::string& out;
    void operator()(std::monostate /*missing*/) const { out += "null"; }
    void operator()(double v) const {
        if (std::isfinite(v)) {
            out += round_trip(v);
        } else {
            out += "null";
        }
    }
    void operator()(std::uint64_t v) const { out += std::to_string(v); }
    void operator()(bool v) const { out += v ? "true" : "false"; }
    void operator()(std::string_view v) const { append_json_string(out, v); }
};

}  // namespace

// Separator before a new element of the innermost container: a comma after the first,
// then the pending line break.
void JsonWriter::before_element() {
    Level& level = open_.back();
    if (!level.empty) out_ += ',';
    if (pending_break_) out_ += '\n';
    pending_break_ = false;
    level.empty = false;
}

void JsonWriter::before_value() {
    if (open_.empty()) {
        if (started_) throw std::logic_error("JSON document already complete");
        started_ = true;
        return;
    }
    Level& level = open_.back();
    if (level.object) {
        if (!level.key_given) throw std::logic_error("JSON value without a key");
        level.key_given = false;
    } else {
        before_element();
    }
}

JsonWriter& JsonWriter::begin_object() {
    before_value();
    out_ += '{';
    open_.push_back(Level{true});
    return *this;
}

JsonWriter& JsonWriter::end_object() {
    if (open_.empty() || !open_.back().object || open_.back().key_given) {
        throw std::logic_error("unbalanced JSON object");
    }
    open_.pop_back();
    pending_break_ = false;
    out_ += '}';
    return *this;
}

JsonWriter& JsonWriter::begin_array() {
    before_value();
    out_ += '[';
    open_.push_back(Level{false});
    return *this;
}

JsonWriter& JsonWriter::end_array() {
    if (open_.empty() || open_.back().object) throw std::logic_error("unbalanced JSON array");
    open_.pop_back();
    pending_break_ = false;
    out_ += ']';
    return *this;
}

JsonWriter& JsonWriter::key(std::string_view name) {
    if (open_.empty() || !open_.back().object || open_.back().key_given) {
        throw std::logic_error("JSON key outside an object or twice");
    }
    before_element();
    append_json_string(out_, name);
    out_ += ':';
    open_.back().key_given = true;
    return *this;
}

JsonWriter& JsonWriter::value(const Cell& cell) {
    before_value();
    std::visit(CellJson{out_}, cell);
    return *this;
}

JsonWriter& JsonWriter::integer(std::int64_t v) {
    before_value();
    out_ += std::to_string(v);
    return *this;
}

JsonWriter& JsonWriter::field(std::string_view name, const Cell& cell) {
    return key(name).value(cell);
}

JsonWriter& JsonWriter::field(std::string_view name, const char* text) {
    return key(name).value(Cell{std::string_view(text)});
}

JsonWriter& JsonWriter::line_break() {
    pending_break_ = true;
    return *this;
}

}  // namespace lidar::cli
