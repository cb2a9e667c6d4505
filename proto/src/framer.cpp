// LineFramer (framer.hpp).
#include "lidar/proto/framer.hpp"

namespace lidar::proto {

void LineFramer::append(std::string_view bytes) {
    if (oversized_) return;
    // Drop what has been returned before growing the buffer.
    if (start_ > 0 && (start_ == buffer_.size() || start_ >= buffer_.size() / 2)) {
        buffer_.erase(0, start_);
        start_ = 0;
    }
    buffer_.append(bytes);
}

std::optional<std::string> LineFramer::next() {
    if (auto line = next_view()) return std::string(*line);
    return std::nullopt;
}

std::optional<std::string_view> LineFramer::next_view() {
    while (!oversized_) {
        const std::size_t newline = buffer_.find('\n', start_ + scan_);
        if (newline == std::string::npos) {
            scan_ = buffer_.size() - start_;
            // A CR at the end may be the first half of the CR LF that ends the line, and
            // is then no part of it: a line of exactly the maximum must not be refused
            // because a read ended between its CR and its LF.
            const bool cr_last = buffer_.back() == '\r';
            if (scan_ > max_line_bytes_ + (cr_last ? 1 : 0)) oversized_ = true;
            return std::nullopt;
        }
        std::size_t end = newline;
        if (end > start_ && buffer_[end - 1] == '\r') --end;
        const std::size_t length = end - start_;
        if (length > max_line_bytes_) {
            oversized_ = true;
            return std::nullopt;
        }
        const std::string_view line(buffer_.data() + start_, length);
        start_ = newline + 1;
        scan_ = 0;
        if (!line.empty()) return line;
    }
    return std::nullopt;
}

}  // namespace lidar::proto
