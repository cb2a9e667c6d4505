// build/bin/lidar-sim-licel: see `lidar-sim-licel --help`.
#include <cstdio>
#include <lidar/core/version.hpp>
#include <exception>
#include <string_view>
#include <vector>

#include "options.hpp"
#include "server.hpp"

int main(int argc, char** argv) {
    const std::vector<std::string_view> args(argv + (argc > 0 ? 1 : 0), argv + argc);
    lidar::sim_licel::Options options;
    try {
        options = lidar::sim_licel::parse_options(args);
    } catch (const lidar::sim_licel::UsageError& e) {
        std::fprintf(stderr, "lidar-sim-licel: %s\nTry 'lidar-sim-licel --help'.\n", e.what());
        return 2;
    }
    if (options.version) {
        std::printf("%s\n", lidar::version_line("lidar-sim-licel").c_str());
        return 0;
    }
    if (options.help) {
        std::fputs(lidar::sim_licel::help_text().c_str(), stdout);
        return 0;
    }
    try {
        return lidar::sim_licel::run_server(options);
    } catch (const std::exception& e) {
        std::fprintf(stderr, "lidar-sim-licel: %s\n", e.what());
        return 1;
    }
}
