#pragma once
// Reading the files the service takes as input (its configuration, the operator token,
// its own state files) without trusting what the path names: only a regular file (after
// symbolic links) is read, never a directory, FIFO (whose open would block), socket or
// device (/dev/zero would be read without end), and never more than a size limit.
//
// Any thread. Throws FileError, whose what() is one line naming the path and what was
// wrong ("<path>: is a FIFO, not a regular file", "<path>: larger than 1048576 bytes",
// "<path>: Permission denied").
#include <cstddef>
#include <filesystem>
#include <optional>
#include <stdexcept>
#include <string>

namespace lidar::config {

struct FileError : std::runtime_error {
    FileError(const std::filesystem::path& path, const std::string& what, int error_number = 0);
    int error_number;  // errno of the failure, 0 if it was not a system call's
};

// The whole content of path, or nullopt if it does not exist (ENOENT).
std::optional<std::string> read_regular_file_if_exists(const std::filesystem::path& path,
                                                       std::size_t max_bytes);
// As above, but a missing file is a FileError too.
std::string read_regular_file(const std::filesystem::path& path, std::size_t max_bytes);

// What kind of file st_mode describes, for messages: "a directory", "a FIFO", ...
std::string describe_file_type(unsigned mode);

}  // namespace lidar::config
