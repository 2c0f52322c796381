#include "support/alloc_guard.h"

namespace xcv::testing {

extern thread_local std::size_t g_thread_allocations;
extern thread_local std::size_t g_thread_c_allocations;

std::size_t ThreadAllocationCount() noexcept { return g_thread_allocations; }

AllocationGuard::AllocationGuard() noexcept
    : start_(g_thread_allocations), c_start_(g_thread_c_allocations) {}
AllocationGuard::~AllocationGuard() = default;
std::size_t AllocationGuard::allocations() const noexcept { return g_thread_allocations - start_; }
std::size_t AllocationGuard::c_allocations() const noexcept {
  return g_thread_c_allocations - c_start_;
}

}  // namespace xcv::testing
