// Whole files in and out for the commands that read or write documents (simulate,
// calibrate).
//
// Errors: a file that cannot be opened, created or renamed into place is the command
// line's mistake (UsageError naming the option, exit status 2); a write that fails once
// the file exists (a full disk, an I/O error) is a FileError (exit status 1).
#pragma once

#include <string>
#include <string_view>

namespace lidar::cli {

/// Writes `content` to `path` so that a reader sees either the old file or the whole new
/// one: into "<path>.tmp-<pid>" beside it, flushed to the disk (fsync), then renamed over
/// `path`, then the directory is synced so that the rename survives a crash. On any error
/// the temporary file is removed: nothing is left behind and an existing `path` is intact.
void write_file_atomically(std::string_view option, const std::string& path,
                           std::string_view content);

/// The whole content of `path`, or of standard input for "-".
[[nodiscard]] std::string read_whole_file(std::string_view option, const std::string& path);

}  // namespace lidar::cli
