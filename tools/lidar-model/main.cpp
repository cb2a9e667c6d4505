// build/bin/lidar-model: see `lidar-model --help`.
#include <cstdio>
#include <string_view>
#include <vector>

#include "app.hpp"

int main(int argc, char** argv) {
    const std::vector<std::string_view> args(argv + (argc > 0 ? 1 : 0), argv + argc);
    return lidar::cli::run(args, stdout, stderr);
}
