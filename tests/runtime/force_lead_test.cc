// The modulation's force lead (xcv/force_lead.h) against closed forms: on a ramp the filtered
// rate is a geometric approach to the slope, a falling force gets no lead, a step's rate decays
// geometrically, and no allocation happens.
#include "xcv/force_lead.h"

#include <cmath>

#include <gtest/gtest.h>

#include "support/alloc_guard.h"

namespace xcv {
namespace {

constexpr double kDt = 0.01;

TEST(ForceLead, RisingRampLeadsByTheFilteredSlope) {
  // f_k = f0 + a k dt. The first sample has no rate; after it every difference quotient is a,
  // so r_k = a (1 - q^k) with q = T / (T + dt) for the low-pass r += dt / (T + dt) (raw - r).
  const double lead = 0.1, filter = 0.05, a = 3.0, f0 = 0.4;
  const double q = filter / (filter + kDt);
  ForceLead fl;
  fl.Reset(lead, filter, kDt);
  for (int k = 0; k < 200; ++k) {
    const double f = f0 + a * k * kDt;
    const double out = fl.Update(f);
    const double r = a * (1.0 - std::pow(q, k));
    EXPECT_NEAR(fl.rate(), r, 1e-9) << k;
    EXPECT_NEAR(out, f + lead * r, 1e-9) << k;
  }
  // After 40 filter time constants the lead is the slope's: f + lead * a.
  EXPECT_NEAR(fl.Update(f0 + a * 200 * kDt), f0 + a * 200 * kDt + lead * a, 1e-9);
}

TEST(ForceLead, FallingForceIsUsedAsItIs) {
  ForceLead fl;
  fl.Reset(0.1, 0.05, kDt);
  for (int k = 0; k < 100; ++k) {
    const double f = 2.0 - 1.5 * k * kDt;
    EXPECT_EQ(fl.Update(f), f) << k;
    EXPECT_LE(fl.rate(), 0.0);
  }
}

TEST(ForceLead, StepDecaysGeometricallyAndFilterZeroIsTheDifferenceQuotient) {
  const double filter = 0.05, jump = 0.5;
  const double b = kDt / (filter + kDt), q = 1.0 - b;
  ForceLead fl;
  fl.Reset(0.2, filter, kDt);
  fl.Update(1.0);
  double out = fl.Update(1.0 + jump);  // one jump, then constant
  EXPECT_NEAR(fl.rate(), b * jump / kDt, 1e-9);
  EXPECT_NEAR(out, 1.0 + jump + 0.2 * b * jump / kDt, 1e-9);
  for (int m = 1; m < 50; ++m) {
    out = fl.Update(1.0 + jump);
    EXPECT_NEAR(fl.rate(), b * jump / kDt * std::pow(q, m), 1e-9) << m;
  }
  // No filter: the rate is the last difference quotient exactly.
  fl.Reset(0.2, 0.0, kDt);
  fl.Update(0.3);
  EXPECT_NEAR(fl.Update(0.5), 0.5 + 0.2 * (0.2 / kDt), 1e-12);
  EXPECT_NEAR(fl.Update(0.5), 0.5, 1e-12);
}

TEST(ForceLead, ZeroLeadAndResetGiveTheForceItself) {
  ForceLead fl;
  fl.Reset(0.0, 0.05, kDt);
  for (int k = 0; k < 50; ++k) {
    const double f = 0.2 + std::sin(0.3 * k);
    EXPECT_EQ(fl.Update(f), f);
  }
  // Reset forgets the previous samples: the first one after it has no rate.
  fl.Reset(0.1, 0.05, kDt);
  EXPECT_EQ(fl.Update(5.0), 5.0);
  EXPECT_EQ(fl.rate(), 0.0);
}

TEST(ForceLead, UpdateDoesNotAllocate) {
  ForceLead fl;
  fl.Reset(0.1, 0.05, kDt);
  double sum = 0.0;
  {
    testing::AllocationGuard guard;
    for (int k = 0; k < 1000; ++k) sum += fl.Update(0.001 * k);
    EXPECT_EQ(guard.allocations(), 0u);
  }
  EXPECT_GT(sum, 0.0);
}

}  // namespace
}  // namespace xcv
