#include "tool_run.hpp"

#include <fcntl.h>
#include <gtest/gtest.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <sstream>

namespace lidar::tools_test {

std::string slurp(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    std::ostringstream s;
    s << in.rdbuf();
    return s.str();
}

std::vector<std::string> lines_of(const std::string& text) {
    std::vector<std::string> lines;
    std::istringstream in(text);
    for (std::string line; std::getline(in, line);) lines.push_back(line);
    return lines;
}

std::optional<std::string> help_entry(const std::string& help, const std::string& option) {
    const auto lines = lines_of(help);
    for (std::size_t i = 0; i < lines.size(); ++i) {
        if (lines[i].rfind("  " + option + " ", 0) != 0 && lines[i] != "  " + option) continue;
        std::string entry = lines[i];
        for (std::size_t j = i + 1; j < lines.size() && lines[j].rfind("    ", 0) == 0; ++j) {
            entry += " " + lines[j].substr(lines[j].find_first_not_of(' '));
        }
        return entry;
    }
    return std::nullopt;
}

ToolRun run_tool(const std::vector<std::string>& args, const std::string& stdin_path) {
    static int counter = 0;
    const std::string base = ::testing::TempDir() + "lidar_model_cli_" +
                             std::to_string(::getpid()) + "_" + std::to_string(counter++);
    const std::string out_path = base + ".out";
    const std::string err_path = base + ".err";

    std::vector<std::string> argv_storage{LIDAR_MODEL_EXE};
    argv_storage.insert(argv_storage.end(), args.begin(), args.end());
    std::vector<char*> argv;
    for (auto& a : argv_storage) argv.push_back(a.data());
    argv.push_back(nullptr);

    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_addopen(
        &actions, 0, stdin_path.empty() ? "/dev/null" : stdin_path.c_str(), O_RDONLY, 0);
    posix_spawn_file_actions_addopen(&actions, 1, out_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC,
                                     0600);
    posix_spawn_file_actions_addopen(&actions, 2, err_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC,
                                     0600);
    pid_t pid = 0;
    const int rc = posix_spawn(&pid, argv[0], &actions, nullptr, argv.data(), environ);
    posix_spawn_file_actions_destroy(&actions);
    ToolRun r;
    if (rc != 0) {
        ADD_FAILURE() << "cannot start " << argv[0] << ": error " << rc;
        return r;
    }
    int wstatus = 0;
    while (::waitpid(pid, &wstatus, 0) < 0) {
    }
    r.status = WIFEXITED(wstatus) ? WEXITSTATUS(wstatus) : -1;
    r.out = slurp(out_path);
    r.err = slurp(err_path);
    std::remove(out_path.c_str());
    std::remove(err_path.c_str());
    return r;
}

}  // namespace lidar::tools_test
