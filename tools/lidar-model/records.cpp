#include "records.hpp"

#include <algorithm>
#include <array>
#include <charconv>
#include <cmath>
#include <stdexcept>

namespace lidar::cli {
namespace {

constexpr std::size_t kFlushBytes = 1 << 16;

struct CellText {
    Format format;
    std::string operator()(std::monostate /*missing*/) const {
        return format == Format::json ? "null" : format == Format::text ? "-" : "";
    }
    std::string operator()(double v) const {
        if (!std::isfinite(v)) return (*this)(std::monostate{});  // JSON has no NaN or inf
        return format == Format::text ? rounded(v) : round_trip(v);
    }
    std::string operator()(std::uint64_t v) const { return std::to_string(v); }
    std::string operator()(bool v) const { return v ? "true" : "false"; }
    std::string operator()(std::string_view v) const {
        if (format != Format::json) return std::string(v);
        std::string s;
        append_json_string(s, v);
        return s;
    }
};

}  // namespace

// JSON strings: the tool mostly writes identifiers, but escape what JSON requires anyway.
void append_json_string(std::string& out, std::string_view s) {
    out += '"';
    for (const char c : s) {
        if (c == '"' || c == '\\') {
            out += '\\';
            out += c;
        } else if (static_cast<unsigned char>(c) < 0x20) {
            std::array<char, 8> esc{};
            std::snprintf(esc.data(), esc.size(), "\\u%04x", static_cast<unsigned>(c));
            out += esc.data();
        } else {
            out += c;
        }
    }
    out += '"';
}

Format format_from_name(std::string_view name) {
    if (name == "csv") return Format::csv;
    if (name == "json") return Format::json;
    if (name == "text") return Format::text;
    throw std::logic_error("unknown format name: " + std::string(name));
}

std::string round_trip(double value) {
    std::array<char, 32> buf{};
    const auto [ptr, ec] = std::to_chars(buf.data(), buf.data() + buf.size(), value);
    if (ec != std::errc{}) throw std::logic_error("to_chars failed");
    return {buf.data(), ptr};
}

std::string rounded(double value) {
    std::array<char, 32> buf{};
    std::snprintf(buf.data(), buf.size(), "%.6g", value);
    return buf.data();
}

void write_key_values(std::FILE* out, std::span<const std::pair<std::string, std::string>> lines) {
    std::size_t width = 0;
    for (const auto& line : lines) width = std::max(width, line.first.size());
    std::string text;
    for (const auto& [key, value] : lines) {
        text += key;
        text.append(width - key.size() + 2, ' ');
        text += value;
        text += '\n';
    }
    std::fwrite(text.data(), 1, text.size(), out);
}

RecordWriter::RecordWriter(std::FILE* out, Format format, std::vector<std::string_view> keys)
    : out_(out), format_(format), keys_(std::move(keys)) {}

void RecordWriter::start() {
    if (started_) return;
    started_ = true;
    if (format_ != Format::csv) return;
    for (std::size_t i = 0; i < keys_.size(); ++i) {
        if (i > 0) buffer_ += ',';
        buffer_ += keys_[i];
    }
    buffer_ += '\n';
}

void RecordWriter::write(std::span<const Cell> cells) {
    if (cells.size() != keys_.size()) throw std::logic_error("record does not match its keys");
    start();
    const CellText as_text{format_};
    switch (format_) {
        case Format::text: {
            auto& row = text_rows_.emplace_back();
            for (const Cell& c : cells) row.push_back(std::visit(as_text, c));
            return;
        }
        case Format::csv:
            for (std::size_t i = 0; i < cells.size(); ++i) {
                if (i > 0) buffer_ += ',';
                buffer_ += std::visit(as_text, cells[i]);
            }
            break;
        case Format::json:
            buffer_ += '{';
            for (std::size_t i = 0; i < cells.size(); ++i) {
                if (i > 0) buffer_ += ',';
                append_json_string(buffer_, keys_[i]);
                buffer_ += ':';
                buffer_ += std::visit(as_text, cells[i]);
            }
            buffer_ += '}';
            break;
    }
    buffer_ += '\n';
    if (buffer_.size() >= kFlushBytes) {
        std::fwrite(buffer_.data(), 1, buffer_.size(), out_);
        buffer_.clear();
    }
}

void RecordWriter::flush() {
    std::fwrite(buffer_.data(), 1, buffer_.size(), out_);
    buffer_.clear();
    std::fflush(out_);
}

void RecordWriter::finish() {
    if (finished_) return;
    finished_ = true;
    start();
    if (format_ == Format::text) {
        // Right-aligned columns, two spaces apart, under a header of the keys.
        std::vector<std::size_t> width(keys_.size());
        for (std::size_t i = 0; i < keys_.size(); ++i) width[i] = keys_[i].size();
        for (const auto& row : text_rows_) {
            for (std::size_t i = 0; i < row.size(); ++i) {
                width[i] = std::max(width[i], row[i].size());
            }
        }
        const auto append_line = [&](auto&& field) {
            for (std::size_t i = 0; i < keys_.size(); ++i) {
                const std::string_view f = field(i);
                buffer_.append(width[i] - f.size() + (i > 0 ? 2 : 0), ' ');
                buffer_ += f;
            }
            buffer_ += '\n';
        };
        append_line([&](std::size_t i) { return keys_[i]; });
        for (const auto& row : text_rows_) {
            append_line([&](std::size_t i) { return std::string_view(row[i]); });
        }
        text_rows_.clear();
    }
    flush();
}

bool RecordWriter::ok() const {
    return std::ferror(out_) == 0;
}

}  // namespace lidar::cli
