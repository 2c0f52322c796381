// Counting allocation functions, linked into every test executable (see tests/CMakeLists.txt):
// - the replaceable global operator new in all its forms (plain, array, nothrow and the C++17
//   aligned ones), and
// - the C allocators malloc, calloc, realloc, aligned_alloc and posix_memalign, wrapped by the
//   linker (-Wl,--wrap=malloc,...: every call from the test's own objects and the static xcv
//   libraries goes to __wrap_malloc, which counts and calls the real one). Eigen allocates a
//   dynamic-size matrix with std::malloc, not operator new, so without these a MatrixXd
//   temporary on a 100 Hz path would pass every "no allocation" test.
// All forward to the C library, so sanitizers still see every allocation. Calls from shared
// libraries (libstdc++, MuJoCo) to malloc itself are not wrapped; libstdc++'s operator new
// calls are counted as operator new.
#include <cstdlib>
#include <new>

namespace xcv::testing {
thread_local std::size_t g_thread_allocations = 0;
thread_local std::size_t g_thread_c_allocations = 0;  // the C allocators' share of the above
}

namespace {
void CountC() {
  ++xcv::testing::g_thread_allocations;
  ++xcv::testing::g_thread_c_allocations;
}
}  // namespace

extern "C" {
void* __real_malloc(std::size_t size);
void* __real_calloc(std::size_t n, std::size_t size);
void* __real_realloc(void* p, std::size_t size);
void* __real_aligned_alloc(std::size_t alignment, std::size_t size);
int __real_posix_memalign(void** p, std::size_t alignment, std::size_t size);

void* __wrap_malloc(std::size_t size) {
  CountC();
  return __real_malloc(size);
}
void* __wrap_calloc(std::size_t n, std::size_t size) {
  CountC();
  return __real_calloc(n, size);
}
void* __wrap_realloc(void* p, std::size_t size) {
  CountC();
  return __real_realloc(p, size);
}
void* __wrap_aligned_alloc(std::size_t alignment, std::size_t size) {
  CountC();
  return __real_aligned_alloc(alignment, size);
}
int __wrap_posix_memalign(void** p, std::size_t alignment, std::size_t size) {
  CountC();
  return __real_posix_memalign(p, alignment, size);
}
}

namespace {
void* CountedAllocNoThrow(std::size_t size) noexcept {
  ++xcv::testing::g_thread_allocations;
  return __real_malloc(size == 0 ? 1 : size);
}
void* CountedAlloc(std::size_t size) {
  void* p = CountedAllocNoThrow(size);
  if (p == nullptr) throw std::bad_alloc();
  return p;
}
void* CountedAlignedAllocNoThrow(std::size_t size, std::align_val_t alignment) noexcept {
  ++xcv::testing::g_thread_allocations;
  const std::size_t a = static_cast<std::size_t>(alignment);
  void* p = nullptr;
  const std::size_t at_least = a < sizeof(void*) ? sizeof(void*) : a;
  return __real_posix_memalign(&p, at_least, size == 0 ? 1 : size) == 0 ? p : nullptr;
}
void* CountedAlignedAlloc(std::size_t size, std::align_val_t alignment) {
  void* p = CountedAlignedAllocNoThrow(size, alignment);
  if (p == nullptr) throw std::bad_alloc();
  return p;
}
}  // namespace

void* operator new(std::size_t size) { return CountedAlloc(size); }
void* operator new[](std::size_t size) { return CountedAlloc(size); }
void* operator new(std::size_t size, const std::nothrow_t&) noexcept {
  return CountedAllocNoThrow(size);
}
void* operator new[](std::size_t size, const std::nothrow_t&) noexcept {
  return CountedAllocNoThrow(size);
}
void* operator new(std::size_t size, std::align_val_t a) { return CountedAlignedAlloc(size, a); }
void* operator new[](std::size_t size, std::align_val_t a) { return CountedAlignedAlloc(size, a); }
void* operator new(std::size_t size, std::align_val_t a, const std::nothrow_t&) noexcept {
  return CountedAlignedAllocNoThrow(size, a);
}
void* operator new[](std::size_t size, std::align_val_t a, const std::nothrow_t&) noexcept {
  return CountedAlignedAllocNoThrow(size, a);
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
void operator delete(void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete(void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
