// Allocation failure on demand, for tests of exception guarantees. The test binary that
// links failing_allocation.cpp replaces the global operator new and delete; they behave as
// usual until armed.
#pragma once

namespace lidar::test {

/// n >= 0: the allocation after the next n on this thread throws std::bad_alloc, once.
/// -1: no failure.
void fail_allocation_after(int n) noexcept;

}  // namespace lidar::test
