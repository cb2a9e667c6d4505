#pragma once
// What a build of lidar-focus is: the package version and the git commit it was built from.
// Every program prints both with --version and the daemon reports them in version.get, so
// that a record, a log or a bug report names the exact code. Both are fixed when the tree
// is built (core/CMakeLists.txt, cmake/git_version.cmake); see docs/DEPLOYMENT.md.

#include <string>
#include <string_view>

namespace lidar {

/// The package version: the project's version, or the Debian package's full version
/// ("0.1.0-1") in a package build.
std::string_view package_version();

/// The commit the build was made from: 12 hex digits, "-dirty" appended when tracked files
/// differed from it; "unknown" for a tree that is not a git checkout and was given none.
std::string_view git_commit();

/// The --version line of a program: "PROGRAM VERSION (git COMMIT)".
std::string version_line(std::string_view program);

}  // namespace lidar
