#include "file_io.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <string>

#include "cli.hpp"

namespace lidar::cli {
namespace {

std::string quoted(std::string_view text) {
    return "'" + std::string(text) + "'";
}

std::string reason(int error) {
    return std::strerror(error);
}

// The directory that holds `path` ("." for a bare name), for syncing the rename.
std::string directory_of(const std::string& path) {
    const auto slash = path.find_last_of('/');
    if (slash == std::string::npos) return ".";
    if (slash == 0) return "/";
    return path.substr(0, slash);
}

// Writes all of `content` to fd, retrying partial writes and interrupted calls; returns
// 0 or the errno of the failure.
int write_all(int fd, std::string_view content) {
    const char* p = content.data();
    std::size_t left = content.size();
    while (left > 0) {
        const ssize_t n = ::write(fd, p, left);
        if (n < 0) {
            if (errno == EINTR) continue;
            return errno;
        }
        p += n;
        left -= static_cast<std::size_t>(n);
    }
    return 0;
}

}  // namespace

void write_file_atomically(std::string_view option, const std::string& path,
                           std::string_view content) {
    const std::string tmp = path + ".tmp-" + std::to_string(::getpid());
    // O_EXCL: never write through a file (or a link) that someone else put at that name.
    const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
    if (fd < 0) {
        const int e = errno;
        throw UsageError(std::string(option), "cannot create " + quoted(tmp) + ": " + reason(e));
    }
    int e = write_all(fd, content);
    const char* step = "writing";
    if (e == 0 && ::fsync(fd) != 0) {
        e = errno;
        step = "syncing";
    }
    if (::close(fd) != 0 && e == 0) {
        e = errno;
        step = "closing";
    }
    if (e != 0) {
        ::unlink(tmp.c_str());
        throw FileError(std::string(option),
                        std::string(step) + " " + quoted(tmp) + " failed: " + reason(e));
    }
    if (::rename(tmp.c_str(), path.c_str()) != 0) {
        e = errno;
        ::unlink(tmp.c_str());
        throw UsageError(std::string(option),
                         "cannot rename " + quoted(tmp) + " to " + quoted(path) + ": " + reason(e));
    }
    // The file is in place; syncing its directory makes the new name durable. A failure
    // here cannot be undone (the old file is gone), so it is not reported.
    const int dir = ::open(directory_of(path).c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
    if (dir >= 0) {
        (void)::fsync(dir);
        (void)::close(dir);
    }
}

std::string read_whole_file(std::string_view option, const std::string& path) {
    const bool standard_input = path == "-";
    std::FILE* in = standard_input ? stdin : std::fopen(path.c_str(), "rb");
    const std::string name = standard_input ? "standard input" : quoted(path);
    if (in == nullptr) {
        const int e = errno;
        throw UsageError(std::string(option), "cannot open " + name + ": " + reason(e));
    }
    std::string text;
    char buffer[1 << 16];
    std::size_t n = 0;
    while ((n = std::fread(buffer, 1, sizeof buffer, in)) > 0) text.append(buffer, n);
    const bool failed = std::ferror(in) != 0;
    const int e = errno;
    if (!standard_input) std::fclose(in);
    if (failed) throw UsageError(std::string(option), "cannot read " + name + ": " + reason(e));
    return text;
}

}  // namespace lidar::cli
