// Bounded reads of regular files only (see text_file.hpp).
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <lidar/config/text_file.hpp>
#include <utility>

namespace lidar::config {

FileError::FileError(const std::filesystem::path& path, const std::string& what, int error)
    : std::runtime_error(path.string() + ": " + what), error_number(error) {}

std::string describe_file_type(unsigned mode) {
    switch (mode & S_IFMT) {
        case S_IFREG:
            return "a regular file";
        case S_IFDIR:
            return "a directory";
        case S_IFIFO:
            return "a FIFO";
        case S_IFSOCK:
            return "a socket";
        case S_IFCHR:
            return "a character device";
        case S_IFBLK:
            return "a block device";
        case S_IFLNK:
            return "a symbolic link";
        default:
            return "not a regular file";
    }
}

namespace {

class Fd {
  public:
    explicit Fd(int fd) noexcept : fd_(fd) {}
    Fd(const Fd&) = delete;
    Fd& operator=(const Fd&) = delete;
    ~Fd() {
        if (fd_ >= 0) ::close(fd_);
    }
    [[nodiscard]] int get() const noexcept { return fd_; }

  private:
    int fd_;
};

}  // namespace

std::optional<std::string> read_regular_file_if_exists(const std::filesystem::path& path,
                                                       std::size_t max_bytes) {
    // O_NONBLOCK: opening a FIFO must not wait for a writer; the type is checked next.
    Fd fd(::open(path.c_str(), O_RDONLY | O_NONBLOCK | O_CLOEXEC | O_NOCTTY));
    if (fd.get() < 0) {
        const int error = errno;
        if (error == ENOENT) return std::nullopt;
        throw FileError(path, std::strerror(error), error);
    }
    struct stat st {};
    if (::fstat(fd.get(), &st) != 0) {
        const int error = errno;
        throw FileError(path, std::strerror(error), error);
    }
    if (!S_ISREG(st.st_mode))
        throw FileError(path, "is " + describe_file_type(st.st_mode) + ", not a regular file");
    if (static_cast<unsigned long long>(st.st_size) > max_bytes)
        throw FileError(path, "larger than " + std::to_string(max_bytes) + " bytes (" +
                                  std::to_string(st.st_size) + ")");
    std::string text;
    text.reserve(static_cast<std::size_t>(st.st_size));
    char buffer[65536];
    for (;;) {
        const ssize_t n = ::read(fd.get(), buffer, sizeof buffer);
        if (n < 0) {
            const int error = errno;
            if (error == EINTR) continue;
            throw FileError(path, std::strerror(error), error);
        }
        if (n == 0) break;
        // A file that grows while it is read is held to the same limit.
        if (text.size() + static_cast<std::size_t>(n) > max_bytes)
            throw FileError(path, "larger than " + std::to_string(max_bytes) + " bytes");
        text.append(buffer, static_cast<std::size_t>(n));
    }
    return text;
}

std::string read_regular_file(const std::filesystem::path& path, std::size_t max_bytes) {
    auto text = read_regular_file_if_exists(path, max_bytes);
    if (!text) throw FileError(path, "no such file", ENOENT);
    return std::move(*text);
}

}  // namespace lidar::config
