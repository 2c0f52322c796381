// The terrain against analytic values: the clamped slope ramp and the Gaussian pit of the
// generator, the bounds of the seeded irregularity, spec validation, exact cut areas for straight
// cuts through flat ground, area conservation of Deposit, the scanner's view outside the cut
// strip, determinism, and no heap use on the per-step calls.
#include "xcv/sim/terrain.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include <gtest/gtest.h>

#include "xcv/types.h"

#include "support/alloc_guard.h"

namespace xcv::sim {
namespace {

constexpr double kDeg = kPi / 180.0;

TerrainSpec Smooth() {
  TerrainSpec s;
  s.roughness = 0.0;
  s.lateral = 0.0;
  s.slope = 0.0;
  s.pit_depth = 0.0;
  return s;
}

Terrain MakeTerrain(const TerrainSpec& spec) {
  Terrain t;
  const Status st = Terrain::Make(spec, &t);
  EXPECT_TRUE(st.ok()) << st.ToString();
  return t;
}

double ProfileArea(const Terrain& t) {
  double a = 0.0;
  for (double h : t.profile()) a += h * t.spec().dx;
  return a;
}

TEST(TerrainTest, FlatGroundIsGroundLevelEverywhere) {
  TerrainSpec s = Smooth();
  s.ground_level = -0.35;
  const Terrain t = MakeTerrain(s);
  EXPECT_EQ(t.profile().size(), 801u);  // 16 m at 0.02 m, both ends included
  for (double x = -3.0; x <= 19.0; x += 0.137) {
    EXPECT_DOUBLE_EQ(t.Height(x), -0.35) << x;
    EXPECT_DOUBLE_EQ(t.OriginalHeight(x), -0.35) << x;
    EXPECT_DOUBLE_EQ(t.Height3(x, 2.7 - 0.3 * x), -0.35) << x;
  }
}

TEST(TerrainTest, SlopeIsTheClampedRamp) {
  TerrainSpec s = Smooth();
  s.ground_level = 0.2;
  s.slope = 22.0 * kDeg;
  s.slope_start = 5.5;  // both kinks on grid nodes, so linear interpolation is exact
  s.slope_end = 14.0;
  const Terrain t = MakeTerrain(s);
  const double a = std::tan(s.slope);
  auto ramp = [&](double x) {
    return s.ground_level + a * (std::clamp(x, s.slope_start, s.slope_end) - s.slope_start);
  };
  for (double x : {0.0, 3.0, 5.5, 5.51, 6.013, 8.5, 10.0, 13.99, 14.0, 15.0, 16.0}) {
    EXPECT_NEAR(t.Height(x), ramp(x), 1e-12) << x;
  }
  // Outside the profile the ends are held.
  EXPECT_NEAR(t.Height(-4.0), s.ground_level, 1e-12);
  EXPECT_NEAR(t.Height(30.0), s.ground_level + a * (s.slope_end - s.slope_start), 1e-12);
  EXPECT_NEAR(t.Height(16.0) - t.Height(15.0), 0.0, 1e-12);
  EXPECT_NEAR((t.Height(10.0) - t.Height(7.0)) / 3.0, a, 1e-12);
}

// The pit is d * exp(-u^2 / 2) with u = (x - x_o) / sigma, times a seeded skew (1 + k u),
// |k| <= 0.125 (see the report on terrain.cc): its symmetric part is the exact Gaussian and the
// antisymmetric part is bounded by 0.125 d |u| exp(-u^2 / 2).
TEST(TerrainTest, PitIsGaussianWithSigmaPitWidth) {
  TerrainSpec s = Smooth();
  s.pit_depth = 0.8;
  s.pit_center = 8.5;
  s.pit_width = 1.2;
  for (std::uint64_t seed : {1u, 2u, 3u, 99u}) {
    s.seed = seed;
    const Terrain t = MakeTerrain(s);
    EXPECT_NEAR(t.Height(s.pit_center), -s.pit_depth, 1e-12);
    for (int k = 1; k <= 150; ++k) {
      const double off = 0.02 * k;  // pit_center +- off are grid nodes
      const double u = off / s.pit_width;
      const double gauss = s.pit_depth * std::exp(-0.5 * u * u);
      const double lo = -t.Height(s.pit_center - off), hi = -t.Height(s.pit_center + off);
      EXPECT_NEAR(0.5 * (lo + hi), gauss, 1e-9) << "seed " << seed << " off " << off;
      EXPECT_LE(std::abs(0.5 * (hi - lo)), 0.125 * gauss * u + 1e-12) << off;
    }
    // Half depth at the Gaussian's half-width sigma * sqrt(2 ln 2).
    const double half = s.pit_width * std::sqrt(2.0 * std::log(2.0));
    const double avg = -0.5 * (t.Height(s.pit_center - half) + t.Height(s.pit_center + half));
    EXPECT_NEAR(avg, 0.5 * s.pit_depth, 2e-4);  // off-grid: interpolation error only
  }
}

TEST(TerrainTest, SlopeAndPitAdd) {
  TerrainSpec s = Smooth();
  s.slope = 20.0 * kDeg;
  s.pit_depth = 0.5;
  const Terrain t = MakeTerrain(s);
  const double ramp = std::tan(s.slope) * (s.pit_center - s.slope_start);
  EXPECT_NEAR(t.Height(s.pit_center), ramp - s.pit_depth, 1e-12);
}

TEST(TerrainTest, RoughnessIsBoundedAndScalesWithItsAmplitude) {
  TerrainSpec s = Smooth();
  s.ground_level = 1.0;
  s.roughness = 0.05;
  const Terrain t1 = MakeTerrain(s);
  s.roughness = 0.10;
  const Terrain t2 = MakeTerrain(s);
  double max_dev = 0.0;
  for (std::size_t i = 0; i < t1.profile().size(); ++i) {
    const double r1 = t1.profile()[i] - 1.0, r2 = t2.profile()[i] - 1.0;
    max_dev = std::max(max_dev, std::abs(r1));
    EXPECT_NEAR(r2, 2.0 * r1, 1e-12);  // same seed, twice the amplitude
  }
  // Six modes of amplitude <= roughness / 2 each.
  EXPECT_LE(max_dev, 3.0 * 0.05);
  EXPECT_GT(max_dev, 0.2 * 0.05);
  // Smooth: wavelengths >= 0.6 m bound the slope by 6 * (r / 2) * 2 pi / 0.6.
  for (std::size_t i = 1; i < t1.profile().size(); ++i) {
    EXPECT_LE(std::abs(t1.profile()[i] - t1.profile()[i - 1]) / s.dx, 3.0 * 0.05 * 6.2832 / 0.6);
  }
}

TEST(TerrainTest, LateralVariationIsBoundedAndOnlyInHeight3) {
  TerrainSpec s = Smooth();
  s.lateral = 0.04;
  const Terrain t = MakeTerrain(s);
  double max_dev = 0.0;
  for (double x = 0.0; x <= 16.0; x += 0.05) {
    EXPECT_DOUBLE_EQ(t.Height(x), 0.0);
    for (double z = -5.0; z <= 5.0; z += 0.05) {
      max_dev = std::max(max_dev, std::abs(t.Height3(x, z)));
    }
  }
  EXPECT_LE(max_dev, 2.0 * 0.04);  // four modes of amplitude <= lateral / 2
  EXPECT_GT(max_dev, 0.2 * 0.04);
}

TEST(TerrainTest, IsValidRejectsBadSpecsNamingTheField) {
  const std::vector<std::pair<std::function<void(TerrainSpec&)>, std::string>> cases = {
      {[](TerrainSpec& s) { s.slope = 1.3; }, "terrain.slope"},
      {[](TerrainSpec& s) { s.slope = -1.25; }, "terrain.slope"},
      {[](TerrainSpec& s) { s.slope_end = s.slope_start; }, "terrain.slope_end"},
      {[](TerrainSpec& s) { s.pit_depth = -0.1; }, "terrain.pit_depth"},
      {[](TerrainSpec& s) { s.pit_width = 0.0; }, "terrain.pit_width"},
      {[](TerrainSpec& s) { s.roughness = -0.01; }, "terrain.roughness"},
      {[](TerrainSpec& s) { s.lateral = -0.01; }, "lateral"},
      {[](TerrainSpec& s) { s.cut_width = 0.0; }, "terrain.cut_width"},
      {[](TerrainSpec& s) { s.dx = 0.0; }, "terrain.dx"},
      {[](TerrainSpec& s) { s.dx = -0.02; }, "terrain.dx"},
      {[](TerrainSpec& s) { s.x_max = s.x_min + 5 * s.dx; }, "x_max"},
      {[](TerrainSpec& s) { s.dx = 1e-6; }, "terrain.dx"},
      // Non-finite values are rejected, but the message does not name the field (reported).
      {[](TerrainSpec& s) { s.ground_level = std::numeric_limits<double>::quiet_NaN(); }, "finite"},
      {[](TerrainSpec& s) { s.dx = std::numeric_limits<double>::infinity(); }, "finite"},
  };
  std::string why;
  EXPECT_TRUE(TerrainSpec{}.IsValid(&why)) << why;
  EXPECT_TRUE(TerrainSpec{}.IsValid(nullptr));
  for (const auto& [mutate, field] : cases) {
    TerrainSpec s;
    mutate(s);
    why.clear();
    EXPECT_FALSE(s.IsValid(&why)) << field;
    EXPECT_NE(why.find(field), std::string::npos) << "got '" << why << "', want " << field;
    EXPECT_FALSE(s.IsValid(nullptr));
    Terrain t;
    const Status st = Terrain::Make(s, &t);
    EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
    EXPECT_EQ(st.message(), why);
  }
}

// SetProfile interpolates the samples onto the grid (exact for a piecewise-linear profile whose
// breakpoints are samples), holds the end values outside them, keeps the original profile, and
// rejects bad samples without touching the current one.
TEST(TerrainTest, SetProfileInterpolatesTheSamplesAndRejectsBadOnes) {
  Terrain t = MakeTerrain(Smooth());
  const double x0 = t.spec().x_min + 3.0, x1 = x0 + 2.0, x2 = x0 + 5.0;
  const std::vector<double> xs = {x0, x1, x2};
  const std::vector<double> ys = {0.5, -1.0, 0.25};
  ASSERT_TRUE(t.SetProfile(xs, ys).ok());
  const auto hat = [&](double x) {
    if (x <= x0) return 0.5;
    if (x <= x1) return 0.5 + (x - x0) * (-1.5 / 2.0);
    if (x <= x2) return -1.0 + (x - x1) * (1.25 / 3.0);
    return 0.25;
  };
  for (double x = t.spec().x_min; x <= t.spec().x_max; x += 0.137) {
    EXPECT_NEAR(t.Height(x), hat(x), 1e-9) << x;
    EXPECT_NEAR(t.OriginalHeight(x), 0.0, 1e-12) << x;
  }
  const std::vector<double> before = t.profile();
  const std::vector<std::pair<std::vector<double>, std::vector<double>>> bad = {
      {{x0, x1}, {0.0}},                                            // sizes differ
      {{x0}, {0.0}},                                                // one sample
      {{x0, x0, x2}, {0.0, 0.0, 0.0}},                              // not ascending
      {{x0, x1}, {0.0, std::numeric_limits<double>::quiet_NaN()}},  // not finite
  };
  for (const auto& [bx, by] : bad) {
    const Status st = t.SetProfile(bx, by);
    EXPECT_FALSE(st.ok());
    EXPECT_NE(st.message().find("terrain profile"), std::string::npos) << st.ToString();
    EXPECT_EQ(t.profile(), before);
  }
}

TEST(TerrainTest, HorizontalCutThroughFlatGroundRemovesTheRectangle) {
  const Terrain t0 = MakeTerrain(Smooth());
  Terrain t = t0;
  const double dx = t.spec().dx;
  // 0.5 m deep over 2 m: 1.0 m^2, to one grid cell of depth (the end nodes are both cut).
  const double removed = t.CutToSegment(Vec2(4.0, -0.5), Vec2(6.0, -0.5));
  EXPECT_NEAR(removed, 1.0, 0.5 * dx + 1e-9);
  EXPECT_DOUBLE_EQ(t.removed_area(), removed);
  EXPECT_NEAR(ProfileArea(t0) - ProfileArea(t), removed, 1e-12);
  for (double x = 4.0; x <= 6.0; x += 0.1) EXPECT_NEAR(t.Height(x), -0.5, 1e-12) << x;
  for (double x : {0.0, 3.97, 6.03, 10.0}) EXPECT_DOUBLE_EQ(t.Height(x), 0.0) << x;
  // The bucket cut lowers only the digging-plane profile, never the original.
  EXPECT_DOUBLE_EQ(t.OriginalHeight(5.0), 0.0);
  // Idempotent: the same cut again removes nothing and changes nothing.
  const std::vector<double> after = t.profile();
  EXPECT_EQ(t.CutToSegment(Vec2(4.0, -0.5), Vec2(6.0, -0.5)), 0.0);
  EXPECT_EQ(t.CutToSegment(Vec2(6.0, -0.5), Vec2(4.0, -0.5)), 0.0);  // reversed
  EXPECT_EQ(t.profile(), after);
  EXPECT_DOUBLE_EQ(t.removed_area(), removed);
}

TEST(TerrainTest, InclinedCutRemovesTheTriangle) {
  Terrain t = MakeTerrain(Smooth());
  const double dx = t.spec().dx;
  // From 0.25 m above the surface at x = 4 to 0.75 m below at x = 6: crosses y = 0 at x = 4.5,
  // leaving a triangle of 1.5 m x 0.75 m.
  const double removed = t.CutToSegment(Vec2(6.0, -0.75), Vec2(4.0, 0.25));
  EXPECT_NEAR(removed, 0.5 * 1.5 * 0.75, 0.75 * dx);
  EXPECT_NEAR(t.Height(5.0), -0.25, 1e-12);
  EXPECT_NEAR(t.Height(5.5), -0.5, 1e-12);
  EXPECT_DOUBLE_EQ(t.Height(4.3), 0.0);
  // A segment entirely above the ground removes nothing.
  EXPECT_EQ(t.CutToSegment(Vec2(7.0, 0.1), Vec2(9.0, 0.3)), 0.0);
  // Non-finite input is ignored.
  EXPECT_EQ(t.CutToSegment(Vec2(7.0, std::nan("")), Vec2(9.0, -1.0)), 0.0);
  EXPECT_DOUBLE_EQ(t.Height(8.0), 0.0);
}

TEST(TerrainTest, CutsNeverRaiseTheProfile) {
  TerrainSpec s;
  s.slope = 25.0 * kDeg;
  s.pit_depth = 0.6;
  Terrain t = MakeTerrain(s);
  std::mt19937_64 rng(7);
  auto uni = [&rng](double lo, double hi) {
    return lo + (hi - lo) * static_cast<double>(rng() >> 11) * 0x1.0p-53;
  };
  double total = 0.0;
  for (int k = 0; k < 200; ++k) {
    const std::vector<double> before = t.profile();
    const Vec2 a(uni(-1.0, 17.0), uni(-1.0, 4.0)), b(uni(-1.0, 17.0), uni(-1.0, 4.0));
    const double removed = t.CutToSegment(a, b);
    EXPECT_GE(removed, 0.0);
    double diff = 0.0;
    for (std::size_t i = 0; i < before.size(); ++i) {
      ASSERT_LE(t.profile()[i], before[i]) << "cut " << k << " raised node " << i;
      diff += (before[i] - t.profile()[i]) * s.dx;
    }
    EXPECT_NEAR(diff, removed, 1e-12);
    total += removed;
  }
  EXPECT_GT(total, 1.0);
  EXPECT_NEAR(t.removed_area(), total, 1e-9);
}

TEST(TerrainTest, DepositConservesArea) {
  TerrainSpec s;
  s.slope = 15.0 * kDeg;
  Terrain t = MakeTerrain(s);
  const double area0 = ProfileArea(t);
  const double removed = t.CutToSegment(Vec2(5.0, -0.4), Vec2(8.0, 0.2));
  ASSERT_GT(removed, 0.3);
  const std::vector<double> cut = t.profile();
  t.Deposit(9.0, 11.0, removed);
  EXPECT_NEAR(t.removed_area(), 0.0, 1e-12);
  EXPECT_NEAR(ProfileArea(t), area0, 1e-9);
  // Where it lands: an even layer on the grid nodes in [9, 11] m (101 of them), nothing
  // outside.
  int inside = 0;
  for (std::size_t i = 0; i < cut.size(); ++i) {
    const double x = t.GridX(i);
    const bool in = x >= 9.0 - 1e-9 && x <= 11.0 + 1e-9;
    inside += in ? 1 : 0;
    const double rise = in ? removed / (101 * s.dx) : 0.0;
    EXPECT_NEAR(t.profile()[i] - cut[i], rise, 1e-12) << "x = " << x;
  }
  EXPECT_EQ(inside, 101);
  // A deposit that runs off the end of the profile is kept on the part inside it.
  t.Deposit(15.0, 25.0, 0.3);
  EXPECT_NEAR(t.removed_area(), -0.3, 1e-12);
  EXPECT_NEAR(ProfileArea(t), area0 + 0.3, 1e-9);
  // Bad arguments change nothing.
  const std::vector<double> before = t.profile();
  t.Deposit(3.0, 2.0, 1.0);
  t.Deposit(2.0, 3.0, -1.0);
  t.Deposit(2.0, 3.0, std::numeric_limits<double>::infinity());
  EXPECT_EQ(t.profile(), before);
  EXPECT_NEAR(t.removed_area(), -0.3, 1e-12);
}

TEST(TerrainTest, Height3KeepsTheOriginalOutsideTheCutWidth) {
  TerrainSpec s;
  s.slope = 20.0 * kDeg;
  s.pit_depth = 0.5;
  const Terrain before = MakeTerrain(s);
  Terrain t = before;
  ASSERT_GT(t.CutToSegment(Vec2(4.0, -0.6), Vec2(9.0, 0.4)), 0.5);
  const double half = 0.5 * s.cut_width;
  for (double x = 3.0; x <= 10.0; x += 0.037) {
    for (double z : {-3.0, -half - 1e-3, half + 1e-3, 1.0, 2.5}) {
      EXPECT_DOUBLE_EQ(t.Height3(x, z), before.Height3(x, z)) << x << " " << z;
    }
    for (double z : {-half, -0.3, 0.0, 0.5, half}) {
      EXPECT_NEAR(t.Height3(x, z) - before.Height3(x, z), t.Height(x) - t.OriginalHeight(x), 1e-12)
          << x << " " << z;
    }
  }
}

TEST(TerrainTest, DeterministicInTheSeed) {
  TerrainSpec s;
  s.slope = 20.0 * kDeg;
  s.pit_depth = 0.5;
  const Terrain a = MakeTerrain(s), b = MakeTerrain(s);
  EXPECT_EQ(a.profile(), b.profile());
  for (double x = 0.0; x <= 16.0; x += 0.31) {
    EXPECT_EQ(a.Height3(x, 0.77 * x - 4.0), b.Height3(x, 0.77 * x - 4.0));
  }
  s.seed = 2;
  const Terrain c = MakeTerrain(s);
  double diff = 0.0;
  for (std::size_t i = 0; i < a.profile().size(); ++i) {
    diff = std::max(diff, std::abs(a.profile()[i] - c.profile()[i]));
  }
  EXPECT_GT(diff, 1e-3);
}

TEST(TerrainTest, QueriesAndCutsDoNotAllocate) {
  TerrainSpec s;
  s.slope = 20.0 * kDeg;
  Terrain t = MakeTerrain(s);
  double sink = 0.0;
  testing::AllocationGuard guard;
  for (double x = -1.0; x < 17.0; x += 0.1) sink += t.Height(x) + t.Height3(x, 0.3 * x);
  sink += t.CutToSegment(Vec2(5.0, 0.0), Vec2(7.0, 0.5));
  t.Deposit(9.0, 10.0, 0.1);
  EXPECT_EQ(guard.allocations(), 0u);
  EXPECT_TRUE(std::isfinite(sink));
}

}  // namespace
}  // namespace xcv::sim
