// Tests of AngleRateFilter (xcv/angle_rates.h) against the first-order step response: a joint
// turning at a constant rate w from the first sample (uneven steps, across the +-pi wrap) reads
// y(t) = w (1 - exp(-2 pi fc t)) exactly, since every step's difference is w and the filter is
// discretised exactly for each step. Samples that are not finite or not after the last are not
// taken; Reset starts over; Update does not allocate.
#include "xcv/angle_rates.h"

#include <cmath>
#include <limits>

#include <gtest/gtest.h>

#include "support/alloc_guard.h"

namespace xcv {
namespace {

TEST(AngleRateFilter, FollowsTheFirstOrderStepResponseOverUnevenStepsAndTheWrap) {
  const double w = 0.7, fc = 2.0;
  AngleRateFilter filter(fc);
  double t = 0.0, worst = 0.0;
  for (int k = 0; k < 300; ++k) {
    const Vec3 theta(0.2 + w * t, std::remainder(3.0 + w * t, 2.0 * kPi), -1.0);  // wraps at pi
    const Vec3 r = filter.Update(t, theta);
    const double expected = w * (1.0 - std::exp(-2.0 * kPi * fc * t));
    worst = std::max({worst, std::abs(r(0) - expected), std::abs(r(1) - expected), std::abs(r(2))});
    t += 0.008 + 0.004 * (k % 3);  // 8, 12, 16 ms
  }
  EXPECT_LT(worst, 1e-12);
  EXPECT_NEAR(filter.rate()(0), w, 1e-9);  // settled after 3 s at 2 Hz
}

TEST(AngleRateFilter, SkipsBadSamplesAndStartsOverOnReset) {
  AngleRateFilter filter(1.0);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  filter.Update(0.0, Vec3::Zero());
  const Vec3 r = filter.Update(0.01, Vec3(0.01, 0.0, 0.0));
  EXPECT_GT(r(0), 0.0);
  EXPECT_EQ(filter.Update(0.01, Vec3(5.0, 5.0, 5.0)), r);   // time not advancing
  EXPECT_EQ(filter.Update(0.005, Vec3(5.0, 5.0, 5.0)), r);  // time going back
  EXPECT_EQ(filter.Update(0.02, Vec3(nan, 0.0, 0.0)), r);   // not finite
  EXPECT_EQ(filter.Update(nan, Vec3::Zero()), r);
  // The next good sample differences against the last taken one (0.01 s, 0.01 rad).
  const double a = 1.0 - std::exp(-2.0 * kPi * 1.0 * 0.01);
  const Vec3 next = filter.Update(0.02, Vec3(0.02, 0.0, 0.0));
  EXPECT_NEAR(next(0), r(0) + a * (1.0 - r(0)), 1e-15);
  filter.Reset();
  EXPECT_EQ(filter.rate(), Vec3::Zero());
  EXPECT_EQ(filter.Update(1.0, Vec3(3.0, 3.0, 3.0)), Vec3::Zero());  // the first sample again

  // A sub-normal step: the difference overflows to inf, and 0 x inf made every later rate NaN.
  AngleRateFilter tiny(1.0);
  tiny.Update(0.0, Vec3::Zero());
  EXPECT_EQ(tiny.Update(1e-320, Vec3(0.01, 0.0, 0.0)), Vec3::Zero());  // not taken
  const Vec3 after = tiny.Update(0.01, Vec3(0.01, 0.0, 0.0));
  EXPECT_NEAR(after(0), a * 1.0, 1e-15);  // differenced against the sample at 0
  EXPECT_TRUE(after.allFinite());
}

// A cut-off outside (0, kMaxCutoff] gives NaN rates from the start and after Reset, whatever
// the samples (the planner then faults with not_finite); the bounds themselves are valid.
TEST(AngleRateFilter, AnInvalidCutoffGivesNaNRates) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (const double fc : {0.0, -0.5, nan, AngleRateFilter::kMaxCutoff * 1.001, HUGE_VAL}) {
    SCOPED_TRACE(fc);
    AngleRateFilter filter(fc);
    EXPECT_FALSE(filter.valid());
    EXPECT_FALSE(AngleRateFilter::IsValidCutoff(fc));
    EXPECT_TRUE(filter.rate().array().isNaN().all());
    for (int k = 0; k < 5; ++k) {
      EXPECT_TRUE(filter.Update(0.01 * k, Vec3::Constant(0.01 * k)).array().isNaN().all());
    }
    filter.Reset();
    EXPECT_TRUE(filter.rate().array().isNaN().all());
  }
  for (const double fc : {1e-6, AngleRateFilter::kMaxCutoff}) {
    AngleRateFilter filter(fc);
    EXPECT_TRUE(filter.valid());
    EXPECT_EQ(filter.Update(0.0, Vec3::Zero()), Vec3::Zero());
  }
}

TEST(AngleRateFilter, UpdateDoesNotAllocate) {
  AngleRateFilter filter(0.5);
  testing::AllocationGuard guard;
  for (int k = 0; k < 1000; ++k) filter.Update(0.01 * k, Vec3::Constant(0.001 * k));
  EXPECT_EQ(guard.allocations(), 0u);
}

}  // namespace
}  // namespace xcv
