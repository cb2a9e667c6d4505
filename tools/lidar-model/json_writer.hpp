// One JSON document built in memory: nested objects and arrays, for the commands whose
// output is not a flat record (simulate, calibrate, plan).
//
// Numbers are written as records.hpp writes them: the shortest form that reads back as the
// same double (std::to_chars), null when not finite (JSON has no NaN or infinity). Commas
// are placed by the writer; line_break() starts the next element on a new line, so that a
// large document stays readable (one profile per line) without pretty-printing every value.
// Errors: misuse (a value where a key is due, unbalanced ends) throws std::logic_error.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "records.hpp"

namespace lidar::cli {

class JsonWriter {
  public:
    JsonWriter& begin_object();
    JsonWriter& end_object();
    JsonWriter& begin_array();
    JsonWriter& end_array();
    /// The key of the next value; only inside an object.
    JsonWriter& key(std::string_view name);
    /// A number, string, boolean or null (std::monostate), as records.hpp writes JSON cells.
    JsonWriter& value(const Cell& cell);
    JsonWriter& integer(std::int64_t v);
    /// key(name) then value(cell).
    JsonWriter& field(std::string_view name, const Cell& cell);
    /// key(name) then the string `text` (a literal would otherwise convert ambiguously).
    JsonWriter& field(std::string_view name, const char* text);
    /// The next element (key or array value) starts on a new line.
    JsonWriter& line_break();

    /// The document so far; complete once every object and array has ended.
    [[nodiscard]] const std::string& text() const noexcept { return out_; }

  private:
    struct Level {
        bool object;
        bool empty = true;
        bool key_given = false;  // object only: the key of the next value is written
    };
    void before_value();
    void before_element();

    std::string out_;
    std::vector<Level> open_;
    bool started_ = false;
    bool pending_break_ = false;
};

}  // namespace lidar::cli
