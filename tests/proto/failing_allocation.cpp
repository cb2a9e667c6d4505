// Replacement global operator new/delete with a failure armed by fail_allocation_after().
// In a file of its own, so that no caller is compiled together with the replacement.
#include "failing_allocation.hpp"

#include <cstdlib>
#include <new>

namespace {
thread_local int g_fail_after = -1;
}  // namespace

namespace lidar::test {
void fail_allocation_after(int n) noexcept {
    g_fail_after = n;
}
}  // namespace lidar::test

void* operator new(std::size_t size) {
    if (g_fail_after == 0) {
        g_fail_after = -1;
        throw std::bad_alloc();
    }
    if (g_fail_after > 0) --g_fail_after;
    if (void* p = std::malloc(size == 0 ? 1 : size)) return p;
    throw std::bad_alloc();
}

void operator delete(void* p) noexcept {
    std::free(p);
}

void operator delete(void* p, std::size_t) noexcept {
    std::free(p);
}
