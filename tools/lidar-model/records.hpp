// Output of lidar-model: records with a fixed list of keys, written as an aligned text
// table, CSV (header line with the keys) or JSON (one object per line).
//
// Numbers in CSV and JSON are written in the shortest form that reads back as the same
// double (std::to_chars), so no precision is lost; text rounds to 6 significant digits
// for reading. A value that does not exist is JSON null, an empty CSV field, text "-".
// Errors: writing never throws; ok() reports a failed stream.
#pragma once

#include <cstdint>
#include <cstdio>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <variant>
#include <vector>

namespace lidar::cli {

enum class Format : std::uint8_t { text, csv, json };

/// "text", "csv" or "json".
[[nodiscard]] Format format_from_name(std::string_view name);

/// One field of a record; std::monostate: the value does not exist. Strings must outlive
/// the writer's next write() call (the callers pass literals and lidar::model::to_string).
using Cell = std::variant<std::monostate, double, std::uint64_t, bool, std::string_view>;

/// Shortest round-trip decimal form of a finite double ("0.00224", "1e-10").
[[nodiscard]] std::string round_trip(double value);
/// Six significant digits, for people ("240.812").
[[nodiscard]] std::string rounded(double value);
/// Appends s to out as a JSON string: quoted, with '"', '\\' and control characters escaped.
void append_json_string(std::string& out, std::string_view s);

/// Writes "key value" lines for people: the values start in one column, after the longest
/// key and two spaces. Never throws; the stream's error state reports failures.
void write_key_values(std::FILE* out, std::span<const std::pair<std::string, std::string>> lines);

/// Writes records to a C stream. CSV and JSON go out as they come (buffered), text is
/// held until finish() because its columns are aligned over all rows. The CSV header goes
/// out with the first record (or at finish() when there is none), so a command that fails
/// before its first record has written nothing.
class RecordWriter {
  public:
    RecordWriter(std::FILE* out, Format format, std::vector<std::string_view> keys);
    RecordWriter(const RecordWriter&) = delete;
    RecordWriter& operator=(const RecordWriter&) = delete;

    /// One record; cells.size() must equal the number of keys (std::logic_error otherwise).
    void write(std::span<const Cell> cells);
    /// Pushes what is buffered to the stream (and fflush), e.g. after each slow record.
    void flush();
    /// Writes what is held back and flushes; call it once after the last record. A writer
    /// destroyed without finish() (an error cut the command short) drops what it buffered.
    void finish();
    /// False when the stream reported a write error.
    [[nodiscard]] bool ok() const;

  private:
    void start();

    std::FILE* out_;
    Format format_;
    std::vector<std::string_view> keys_;
    std::string buffer_;
    std::vector<std::vector<std::string>> text_rows_;
    bool started_ = false;
    bool finished_ = false;
};

}  // namespace lidar::cli
