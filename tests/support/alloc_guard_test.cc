// The guard must see an allocation, or every "no allocation" test elsewhere proves nothing:
// each way the code under test could reach the heap is counted.
#include "support/alloc_guard.h"

#include <cstdint>
#include <cstdlib>
#include <memory>
#include <new>
#include <vector>

#include <Eigen/Core>
#include <gtest/gtest.h>

#include "xcv/dig_task.h"

namespace {

TEST(AllocationGuard, CountsHeapAllocations) {
  xcv::testing::AllocationGuard guard;
  auto v = std::make_unique<std::vector<double>>(100);
  EXPECT_GE(guard.allocations(), 2u);
}

// Eigen's dynamic-size storage comes from std::malloc (Eigen/src/Core/util/Memory.h), not from
// operator new: the guard counted none of these before it wrapped the C allocators.
TEST(AllocationGuard, CountsEigenDynamicStorage) {
  const Eigen::Vector3d x(1.0, 2.0, 3.0);
  xcv::testing::AllocationGuard guard;
  Eigen::MatrixXd m = Eigen::MatrixXd::Constant(50, 50, 0.5);
  EXPECT_GE(guard.allocations(), 1u);
  const std::size_t after_matrix = guard.allocations();
  const double s = (m * m).sum();  // a dynamic temporary
  EXPECT_GT(guard.allocations(), after_matrix);
  EXPECT_DOUBLE_EQ(s, 2500.0 * 50.0 * 0.25);
  const std::size_t after_product = guard.allocations();
  m.conservativeResize(50, 60);  // more columns of a column-major matrix: realloc
  EXPECT_GT(guard.allocations(), after_product);
  const std::size_t after_resize = guard.allocations();
  const Eigen::Vector3d y = 2.0 * x;  // fixed size: none
  EXPECT_EQ(guard.allocations(), after_resize);
  EXPECT_EQ(y.z(), 6.0);
}

// The wrappers reach into the static xcv libraries (the calls the guarded tests make), not only
// into the test's own code: DigTaskExtractor::Init sizes its Eigen point buffers in the runtime
// library.
TEST(AllocationGuard, CountsMallocInsideTheLibraries) {
  xcv::DigTaskExtractor extractor;
  xcv::testing::AllocationGuard guard;
  ASSERT_TRUE(extractor.Init(xcv::DigTaskParams{}, 1000).ok());
  EXPECT_GE(guard.c_allocations(), 2u);  // two [1000, 3] matrices
  EXPECT_GE(guard.allocations(), guard.c_allocations());
}

TEST(AllocationGuard, CountsTheCAllocators) {
  xcv::testing::AllocationGuard guard;
  void* a = std::malloc(64);
  EXPECT_EQ(guard.allocations(), 1u);
  void* b = std::calloc(8, 8);
  EXPECT_EQ(guard.allocations(), 2u);
  a = std::realloc(a, 128);
  EXPECT_EQ(guard.allocations(), 3u);
  void* c = std::aligned_alloc(64, 128);
  EXPECT_EQ(guard.allocations(), 4u);
  void* d = nullptr;
  ASSERT_EQ(posix_memalign(&d, 64, 128), 0);
  EXPECT_EQ(guard.allocations(), 5u);
  for (void* p : {a, b, c, d}) {
    EXPECT_NE(p, nullptr);
    std::free(p);
  }
  EXPECT_EQ(guard.allocations(), 5u);  // free is not an allocation
}

struct alignas(64) OverAligned {
  double v[8];
};

TEST(AllocationGuard, CountsAlignedNew) {
  xcv::testing::AllocationGuard guard;
  auto one = std::make_unique<OverAligned>();
  EXPECT_EQ(guard.allocations(), 1u);
  EXPECT_EQ(reinterpret_cast<std::uintptr_t>(one.get()) % 64, 0u);
  auto many = std::make_unique<OverAligned[]>(3);
  EXPECT_EQ(guard.allocations(), 2u);
  EXPECT_EQ(reinterpret_cast<std::uintptr_t>(many.get()) % 64, 0u);
  OverAligned* none = new (std::nothrow) OverAligned;
  EXPECT_EQ(guard.allocations(), 3u);
  delete none;
}

TEST(AllocationGuard, ZeroWithoutAllocation) {
  xcv::testing::AllocationGuard guard;
  double x[16] = {};
  for (int i = 0; i < 16; ++i) x[i] = i * 0.5;
  EXPECT_EQ(guard.allocations(), 0u);
  EXPECT_EQ(x[3], 1.5);
}

}  // namespace
