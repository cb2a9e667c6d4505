#pragma once
// The resident memory of a process (VmRSS in /proc/<pid>/status), in kB; 0 if it cannot be
// read. Shared by the end-to-end tests and the soak, which watch the daemon's memory.
#include <sys/types.h>

#include <fstream>
#include <string>

namespace lidar::testing {

inline long resident_kb(pid_t pid) {
    std::ifstream in("/proc/" + std::to_string(pid) + "/status");
    std::string key;
    while (in >> key) {
        if (key == "VmRSS:") {
            long kb = 0;
            in >> kb;
            return kb;
        }
        in.ignore(1 << 20, '\n');
    }
    return 0;
}

}  // namespace lidar::testing
