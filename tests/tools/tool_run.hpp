// Running build/bin/lidar-model as a subprocess for the tools_tests: its exit status,
// stdout and stderr, with stdout and stderr sent to files (no pipes to drain, no deadlock).
#pragma once

#include <optional>
#include <string>
#include <vector>

namespace lidar::tools_test {

struct ToolRun {
    int status = -1;  // exit status; -1 when killed by a signal
    std::string out;
    std::string err;
};

/// Runs lidar-model with `args`; standard input is `stdin_path` when given, else /dev/null.
[[nodiscard]] ToolRun run_tool(const std::vector<std::string>& args,
                               const std::string& stdin_path = "");

/// The content of a file ("" when it cannot be read).
[[nodiscard]] std::string slurp(const std::string& path);

[[nodiscard]] std::vector<std::string> lines_of(const std::string& text);

/// The help entry of an option: the line that starts with "  --name" and the indented
/// lines that continue it (descriptions are wrapped), joined with single spaces.
[[nodiscard]] std::optional<std::string> help_entry(const std::string& help, const std::string& option);

}  // namespace lidar::tools_test
