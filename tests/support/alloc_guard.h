// AllocationGuard counts heap allocations made while it is alive on this thread: every form of
// global operator new, and malloc / calloc / realloc / aligned_alloc / posix_memalign called from
// the test's objects or the static xcv libraries (Eigen's dynamic storage; alloc_guard_new.cc).
// Tests use it to prove that a 100 Hz code path never touches the heap:
//   xcv::testing::AllocationGuard guard;
//   dmp.Step(h, c);
//   EXPECT_EQ(guard.allocations(), 0);
#pragma once

#include <cstddef>

namespace xcv::testing {

class AllocationGuard {
 public:
  AllocationGuard() noexcept;
  ~AllocationGuard();
  AllocationGuard(const AllocationGuard&) = delete;
  AllocationGuard& operator=(const AllocationGuard&) = delete;

  /// Number of allocations on this thread since construction.
  std::size_t allocations() const noexcept;
  /// The part of allocations() that came through the wrapped C allocators (malloc & co.).
  std::size_t c_allocations() const noexcept;

 private:
  std::size_t start_;
  std::size_t c_start_;
};

/// Total allocations on this thread (counted by alloc_guard_new.cc).
std::size_t ThreadAllocationCount() noexcept;

}  // namespace xcv::testing
