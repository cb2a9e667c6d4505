// LineFramer: cuts a byte stream into the lines of the API (one JSON-RPC message per
// "\n"-terminated line), and reports a line that grows beyond a maximum.
//
// Use: append() each chunk read from the socket, then call next() until it returns
// nullopt; then, if oversized(), reply -32006 and close the connection. The framer keeps
// at most max_line_bytes plus the last chunk, so read in chunks of bounded size.
//
// A trailing "\r" is removed from each line; empty lines are skipped. Once oversized()
// the framer yields nothing more (the stream cannot be resynchronised safely).
// Threads: one framer per connection, used by one thread at a time. Does not throw
// (except std::bad_alloc).
#pragma once

#include <cstddef>
#include <optional>
#include <string>
#include <string_view>

namespace lidar::proto {

/// Longest line the daemon accepts from a client (requests are small).
inline constexpr std::size_t kDefaultMaxLineBytes = 1024 * 1024;

class LineFramer {
  public:
    explicit LineFramer(std::size_t max_line_bytes = kDefaultMaxLineBytes) noexcept
        : max_line_bytes_(max_line_bytes) {}

    /// Adds received bytes.
    void append(std::string_view bytes);

    /// The next complete line without its "\n" (and "\r"), or nullopt when no complete
    /// line is buffered or the stream is oversized.
    [[nodiscard]] std::optional<std::string> next();

    /// next() without the copy: the line as a view into the framer's buffer, valid until the
    /// next call of append(), next() or next_view().
    [[nodiscard]] std::optional<std::string_view> next_view();

    /// A line longer than max_line_bytes (its newline not yet seen, or seen too late) was
    /// met. Lines before it have been returned by next().
    [[nodiscard]] bool oversized() const noexcept { return oversized_; }

    /// Bytes buffered that are not yet part of a returned line.
    [[nodiscard]] std::size_t pending_bytes() const noexcept { return buffer_.size() - start_; }

    [[nodiscard]] std::size_t max_line_bytes() const noexcept { return max_line_bytes_; }

  private:
    std::size_t max_line_bytes_;
    std::string buffer_;
    std::size_t start_ = 0;  // first byte not yet returned
    std::size_t scan_ = 0;   // bytes from start_ known to hold no newline
    bool oversized_ = false;
};

}  // namespace lidar::proto
