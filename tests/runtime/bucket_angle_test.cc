// Tests of the bucket-angle algorithm (Sec. III-C) on constructed terrains with answers known
// in closed form (flat ground, planes, a step, carved paths), against an independent brute-force
// scan with a dense-sampling collision check, for invariances, the joint limits of the shipped
// machine, bad input and heap use. The per-call time is printed, never asserted.
#include "xcv/bucket_angle.h"
#include "xcv/types.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "support/alloc_guard.h"
#include "support/shipped_machine.h"

namespace xcv {
namespace {

constexpr double kDeg = kPi / 180.0;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kDx = 0.02;  // profile cell [m]

const CollisionTriangle& Triangle() {
  static const CollisionTriangle t =
      CollisionTriangle::FromBucket(testing::ShippedMachine().bucket);
  return t;
}

// Resolution of the default search [rad]: coarse step / 2^bisection_steps.
double Resolution(const BucketAngleOptions& o) {
  return o.max_angle / (o.coarse_samples - 1) / std::pow(2.0, o.bisection_steps);
}

// The flat-ground answer by hand: moving toward the machine (heading pi) the heel offset from
// the tooth is -R(alpha) heel_b, of height 0.9 sin(alpha) - 1.05 cos(alpha) for the shipped
// bucket (heel_b = heel - tooth = (-0.9, 1.05)); it reaches the path at tan(alpha) = 1.05 / 0.9,
// i.e. the bottom plate lies along the path. The back then is well above it.
double FlatAnswer() { return std::atan2(Triangle().heel.y(), -Triangle().heel.x()); }

double Wrap(double a) { return std::remainder(a, 2.0 * kPi); }

// 40 m of flat ground at height y0 [m] from x = -10 m.
TerrainProfile Flat(double y0) {
  TerrainProfile p;
  EXPECT_TRUE(p.Reset(-10.0, kDx, 2000, y0));
  return p;
}

// Carves the straight path from `from` to `to` in 100 Hz steps of about 1 cm.
void CarveLine(TerrainProfile* p, const Vec2& from, const Vec2& to) {
  const int steps = std::max(1, static_cast<int>(std::ceil((to - from).norm() / 0.01)));
  Vec2 prev = from;
  for (int k = 1; k <= steps; ++k) {
    const Vec2 cur = from + (to - from) * (static_cast<double>(k) / steps);
    EXPECT_TRUE(p->Carve(prev, cur));
    prev = cur;
  }
}

void ExpectBounded(const BucketAngleResult& r, const BucketAngleOptions& o) {
  EXPECT_LE(r.checks, 2 * (o.coarse_samples + o.bisection_steps));
  EXPECT_LE(r.ik_calls, o.coarse_samples + o.bisection_steps + 1);
}

// --- Independent collision check: dense samples along the triangle's edges against a terrain
// function, plus terrain nodes strictly inside the triangle. ---------------------------------

template <typename Terrain>
bool BruteClear(const Vec2& tooth, double phi, const Terrain& terrain, double x_lo, double x_hi,
                double tol) {
  const Mat2 r = Rot2(phi);
  const Vec2 v[3] = {tooth, tooth + r * Triangle().heel, tooth + r * Triangle().back};
  constexpr int kSamples = 1000;
  for (int e = 0; e < 3; ++e) {
    const Vec2& a = v[e];
    const Vec2& b = v[(e + 1) % 3];
    for (int s = 0; s <= kSamples; ++s) {
      const Vec2 q = a + (b - a) * (static_cast<double>(s) / kSamples);
      if (q.x() < x_lo || q.x() > x_hi) continue;
      if (q.y() < terrain(q.x()) - tol) return false;
    }
  }
  // Terrain nodes inside the triangle (sharp peaks between edge samples).
  const double lo = std::max(x_lo, std::min({v[0].x(), v[1].x(), v[2].x()}));
  const double hi = std::min(x_hi, std::max({v[0].x(), v[1].x(), v[2].x()}));
  for (double x = std::ceil(lo / kDx) * kDx; x <= hi; x += kDx) {
    const Vec2 q(x, terrain(x));
    double sign = 0.0;
    bool inside = true;
    for (int e = 0; e < 3; ++e) {
      const Vec2 ab = v[(e + 1) % 3] - v[e];
      const double c = (ab.x() * (q.y() - v[e].y()) - ab.y() * (q.x() - v[e].x())) / ab.norm();
      if (e == 0) sign = c > 0 ? 1.0 : -1.0;
      if (c * sign < tol) inside = false;
    }
    if (inside) return false;
  }
  return true;
}

// --- Geometry ---------------------------------------------------------------------------------

TEST(CollisionTriangle, FromConfigMatchesTheBucketOfTheKinematics) {
  const MachineConfig& c = testing::ShippedMachine();
  const Kinematics& kin = testing::ShippedKinematics();
  const CollisionTriangle& t = Triangle();
  EXPECT_EQ(t.heel, c.bucket.heel - c.bucket.tooth);
  EXPECT_EQ(t.back, c.bucket.back - c.bucket.tooth);
  EXPECT_NEAR(t.Diameter(), std::max({t.heel.norm(), t.back.norm(), (t.heel - t.back).norm()}),
              0.0);
  // Heel and back placed from the tooth agree with the bucket frame placed from P3.
  for (double f : {0.1, 0.5, 0.9}) {
    const Vec3 theta = testing::ShippedThetaAt(0.4, f, 1.0 - f);
    const FrontPoints pts = kin.Pivots(theta);
    const double phi = kin.Forward(theta).z();
    const Mat2 r = Rot2(phi);
    EXPECT_LT((t.HeelAt(pts.tooth, phi) - (pts.bucket_pivot + r * c.bucket.heel)).norm(), 1e-12);
    EXPECT_LT((t.BackAt(pts.tooth, phi) - (pts.bucket_pivot + r * c.bucket.back)).norm(), 1e-12);
  }
  // The shipped numbers, for the hand computations below.
  EXPECT_NEAR(t.heel.x(), -0.9, 1e-12);
  EXPECT_NEAR(t.heel.y(), 1.05, 1e-12);
  EXPECT_NEAR(FlatAnswer(), 49.3987 * kDeg, 1e-5);
}

TEST(TerrainProfile, GridSetUpAndHeight) {
  TerrainProfile p;
  EXPECT_TRUE(p.empty());
  EXPECT_TRUE(std::isnan(p.Height(0.0)));
  EXPECT_FALSE(p.Reset(0.0, 0.0, 10, 0.0));
  EXPECT_FALSE(p.Reset(0.0, 0.1, 1, 0.0));
  EXPECT_FALSE(p.Reset(0.0, 0.1, TerrainProfile::kMaxNodes + 1, 0.0));
  EXPECT_FALSE(p.Reset(kNaN, 0.1, 10, 0.0));
  EXPECT_FALSE(p.Reset(0.0, 0.1, 10, kNaN));
  EXPECT_TRUE(p.empty());
  ASSERT_TRUE(p.Reset(1.0, 0.5, 5, 2.0));
  EXPECT_EQ(p.nodes(), 5);
  EXPECT_DOUBLE_EQ(p.x_last(), 3.0);
  ASSERT_TRUE(p.SetNodeHeight(2, 3.0));
  EXPECT_FALSE(p.SetNodeHeight(5, 0.0));
  EXPECT_FALSE(p.SetNodeHeight(0, kNaN));
  EXPECT_DOUBLE_EQ(p.Height(1.75), 2.5);
  EXPECT_DOUBLE_EQ(p.Height(2.0), 3.0);
  EXPECT_DOUBLE_EQ(p.Height(3.0), 2.0);
  EXPECT_TRUE(std::isnan(p.Height(0.99)));
  EXPECT_TRUE(std::isnan(p.Height(3.01)));

  // Eq. (8) surface: nodes exact, between nodes within the curvature bound of the pit.
  TerrainSurface s;
  s.a = std::tan(10 * kDeg);
  s.b = -0.8;
  s.x1 = 4.0;
  s.x2 = 9.0;
  s.d = 1.0;
  s.x_o = 6.5;
  s.c = 2.0 * 0.8 * 0.8;
  ASSERT_TRUE(p.SetFromSurface(s, 2.0, kDx, 600));
  for (int i = 0; i < p.nodes(); i += 37) EXPECT_DOUBLE_EQ(p.node_height(i), s.Height(p.node_x(i)));
  // |y''| <= a jump... the pit's curvature d / sigma^2, so the chord error <= d dx^2 / (8 sigma^2).
  const double bound = s.d * kDx * kDx / (8.0 * 0.8 * 0.8) + 1e-12;
  for (double x = 6.0; x < 7.0; x += 0.0037) {
    EXPECT_NEAR(p.Height(x), s.Height(x), bound) << x;
  }
  TerrainSurface bad = s;
  bad.c = 0.0;
  EXPECT_FALSE(p.SetFromSurface(bad, 2.0, kDx, 600));
  EXPECT_TRUE(p.empty());

  // Sampled profile (e.g. the extractor's bins): linear in between, flat beyond.
  const double xs[] = {3.0, 4.0, 6.0};
  const double ys[] = {0.0, 1.0, 0.0};
  ASSERT_TRUE(p.SetFromSamples(xs, ys, 3, 2.0, 0.25, 25));
  EXPECT_DOUBLE_EQ(p.Height(2.0), 0.0);
  EXPECT_DOUBLE_EQ(p.Height(3.5), 0.5);
  EXPECT_DOUBLE_EQ(p.Height(5.0), 0.5);
  EXPECT_DOUBLE_EQ(p.Height(8.0), 0.0);
  // Two bins at one x (a vertical face; Begin refused such a scan as scan_unusable): a step,
  // the node at that x on the first one's height.
  const double tied_x[] = {3.0, 4.0, 4.0, 6.0};
  const double tied_y[] = {0.0, 1.0, 2.0, 0.0};
  ASSERT_TRUE(p.SetFromSamples(tied_x, tied_y, 4, 2.0, 0.25, 25));
  EXPECT_DOUBLE_EQ(p.Height(3.5), 0.5);
  EXPECT_DOUBLE_EQ(p.Height(4.0), 1.0);
  EXPECT_DOUBLE_EQ(p.Height(5.0), 1.0);
  EXPECT_DOUBLE_EQ(p.Height(4.5), 1.5);
  for (int i = 0; i < p.nodes(); ++i) EXPECT_TRUE(std::isfinite(p.node_height(i))) << i;
  const double end_x[] = {3.0, 6.0, 6.0};  // a tie at the last sample: the first one's height
  ASSERT_TRUE(p.SetFromSamples(end_x, tied_y, 3, 2.0, 0.25, 25));
  EXPECT_DOUBLE_EQ(p.Height(6.0), 1.0);
  EXPECT_DOUBLE_EQ(p.Height(7.0), 2.0);
  ASSERT_TRUE(p.SetFromSamples(xs, ys, 3, 2.0, 0.25, 25));
  // Every failure leaves the profile empty, whatever it held.
  const double unsorted[] = {3.0, 2.9, 6.0};
  auto fails_empty = [&](bool result) {
    EXPECT_FALSE(result);
    EXPECT_TRUE(p.empty());
    ASSERT_TRUE(p.SetFromSamples(xs, ys, 3, 2.0, 0.25, 25));
  };
  fails_empty(p.SetFromSamples(unsorted, ys, 3, 2.0, 0.25, 25));
  fails_empty(p.SetFromSamples(xs, ys, 1, 2.0, 0.25, 25));
  fails_empty(p.SetFromSamples(nullptr, ys, 3, 2.0, 0.25, 25));
  fails_empty(p.SetFromSamples(xs, ys, 3, 2.0, 0.0, 25));
  fails_empty(p.Reset(0.0, 0.1, 10, kNaN));
  fails_empty(p.Reset(0.0, 0.1, 1, 0.0));
  // Grids whose index arithmetic (x - x0) / dx overflows: a length beyond the doubles
  // (-1e308 .. 1.05e308) and a cell so small its inverse is infinite.
  fails_empty(p.Reset(-1e308, 1e305, TerrainProfile::kMaxNodes, 0.0));
  fails_empty(p.Reset(0.0, 5e-324, TerrainProfile::kMaxNodes, 0.0));
}

// A grid of 1e-12 m cells is valid, but a 1 m triangle over it reaches x whose cell index,
// about 1e12, does not fit an int: the indices are clamped before the conversion (undefined
// behaviour before, which the sanitizer build's float-cast-overflow check reports), and the
// answer stays defined.
TEST(BucketAngle, TinyCellsGiveDefinedAnswers) {
  TerrainProfile p;
  ASSERT_TRUE(p.Reset(6.0, 1e-12, TerrainProfile::kMaxNodes, 0.0));
  const BucketAngleResult r =
      BucketAngle(Vec2(6.0, 0.0), Vec2(-1.0, 0.0), -2.0, p, Triangle(), BucketAngleOptions());
  EXPECT_TRUE(std::isfinite(r.phi));
  EXPECT_TRUE(std::isnan(p.Height(1e308)));
  EXPECT_DOUBLE_EQ(p.Height(6.0), 0.0);
}

// CutArea against closed forms: a box-shaped dig, a parabola below flat ground and below a
// slope (the integral of the depth over x), paths above or off the ground, a second pass.
TEST(CutArea, MatchesTheClosedFormSections) {
  TerrainProfile flat;
  ASSERT_TRUE(flat.Reset(0.0, 0.02, 701, 0.0));  // y = 0 over x = 0-14 m
  // Down 0.5 m at x = 2, drag to x = 5, up: 3 m x 0.5 m (the vertical legs add nothing).
  const Vec2 box[] = {{2.0, 0.0}, {2.0, -0.5}, {5.0, -0.5}, {5.0, 0.0}};
  EXPECT_NEAR(CutArea(flat, box, 4), 1.5, 1e-12);
  // The same drag the other way (toward the machine, as a dig goes) cuts the same.
  const Vec2 back[] = {{5.0, 0.0}, {5.0, -0.5}, {2.0, -0.5}, {2.0, 0.0}};
  EXPECT_NEAR(CutArea(flat, back, 4), 1.5, 1e-12);
  // y = -(x - 2)(6 - x) / 4 on [2, 6]: the integral of the depth is 4^3 / 24 = 8/3 m^2; 801
  // points, the trapezoid rule's error (4^3 / 12 / 800^2 x |y''| = 0.5) is about 4e-6.
  std::vector<Vec2> parabola(801);
  for (std::size_t k = 0; k < parabola.size(); ++k) {
    const double x = 2.0 + 4.0 * static_cast<double>(k) / 800.0;
    parabola[k] = Vec2(x, -(x - 2.0) * (6.0 - x) / 4.0);
  }
  EXPECT_NEAR(CutArea(flat, parabola.data(), parabola.size()), 8.0 / 3.0, 1e-5);
  // Below a 20 deg slope through (2, 0): the same parabola hung from the slope cuts the same.
  TerrainProfile slope;
  ASSERT_TRUE(slope.Reset(0.0, 0.02, 701, 0.0));
  const double a = std::tan(20.0 * kDeg);
  for (int i = 0; i < slope.nodes(); ++i) {
    ASSERT_TRUE(slope.SetNodeHeight(i, a * (slope.node_x(i) - 2.0)));
  }
  std::vector<Vec2> hung = parabola;
  for (Vec2& p : hung) p.y() += a * (p.x() - 2.0);
  EXPECT_NEAR(CutArea(slope, hung.data(), hung.size()), 8.0 / 3.0, 1e-5);
  // Above the ground: nothing; half of the box above: half of it.
  std::vector<Vec2> above = parabola;
  for (Vec2& p : above) p.y() = 1.0 - p.y();
  EXPECT_EQ(CutArea(flat, above.data(), above.size()), 0.0);
  const Vec2 half[] = {{2.0, -0.5}, {3.5, -0.5}, {3.5, 0.5}, {5.0, 0.5}};
  EXPECT_NEAR(CutArea(flat, half, 4), 0.75, 1e-12);
  // Off the profile (x > 14 m) a point's depth is 0: a segment from 1 m deep at x = 13 to off
  // the profile at x = 16 counts as a trapezoid from 1 to 0 over 3 m.
  const Vec2 off[] = {{13.0, -1.0}, {16.0, -1.0}};
  EXPECT_NEAR(CutArea(flat, off, 2), 1.5, 1e-12);
  const Vec2 inside_then_off[] = {{12.0, -1.0}, {14.0, -1.0}, {16.0, -1.0}};
  EXPECT_NEAR(CutArea(flat, inside_then_off, 3), 2.0 + 0.5 * 2.0, 1e-12);
  // A second pass over the same x counts again.
  const Vec2 twice[] = {{2.0, -0.5}, {5.0, -0.5}, {2.0, -0.5}};
  EXPECT_NEAR(CutArea(flat, twice, 3), 3.0, 1e-12);
  // Degenerate input.
  EXPECT_EQ(CutArea(flat, box, 1), 0.0);
  EXPECT_EQ(CutArea(flat, nullptr, 4), 0.0);
  const Vec2 nan_point[] = {{2.0, -0.5}, {kNaN, -0.5}, {5.0, -0.5}};
  EXPECT_EQ(CutArea(flat, nan_point, 3), 0.0);
  EXPECT_EQ(CutArea(TerrainProfile{}, box, 4), 0.0);
}

TEST(TerrainProfile, CarveRemovesTheSoilUnderThePathOnly) {
  TerrainProfile p = Flat(0.0);
  // Above the surface: nothing changes.
  EXPECT_TRUE(p.Carve(Vec2(5.0, 0.5), Vec2(3.0, 0.2)));
  for (int i = 0; i < p.nodes(); ++i) ASSERT_EQ(p.node_height(i), 0.0);
  // Steps much shorter than a cell still carve every node they pass (shared end points).
  Vec2 prev(6.0, -0.3);
  for (int k = 1; k <= 1000; ++k) {
    const Vec2 cur(6.0 - 0.001 * k, -0.3 - 0.0001 * k);  // 1 mm steps, descending
    ASSERT_TRUE(p.Carve(prev, cur));
    prev = cur;
  }
  for (int i = 0; i < p.nodes(); ++i) {
    const double x = p.node_x(i);
    if (x >= 5.0 + 1e-9 && x <= 6.0 - 1e-9) {
      EXPECT_NEAR(p.node_height(i), -0.3 - 0.1 * (6.0 - x), 1e-9) << x;
    } else if (x < 5.0 - 1e-9 || x > 6.0 + 1e-9) {
      EXPECT_EQ(p.node_height(i), 0.0) << x;
    }
  }
  // A shallower pass later raises nothing.
  EXPECT_TRUE(p.Carve(Vec2(5.5, -0.1), Vec2(5.2, -0.1)));
  EXPECT_NEAR(p.Height(5.4), -0.36, 1e-9);
  EXPECT_FALSE(p.Carve(Vec2(kNaN, 0.0), Vec2(1.0, 0.0)));
  // Finite but far off the grid (the node range's conversion to int overflowed): a segment
  // from 5.0 to 1e300 carves the nodes from 5.0 on at its height, one beside the grid nothing.
  TerrainProfile far = Flat(0.0);
  EXPECT_TRUE(far.Carve(Vec2(5.0, -0.5), Vec2(1e300, -0.5)));
  EXPECT_TRUE(far.Carve(Vec2(-1e300, 0.5), Vec2(-1e299, -2.0)));
  EXPECT_TRUE(far.Carve(Vec2(1e299, -2.0), Vec2(1e300, -2.0)));
  for (int i = 0; i < far.nodes(); ++i) {
    EXPECT_EQ(far.node_height(i), far.node_x(i) >= 5.0 - 1e-9 ? -0.5 : 0.0) << far.node_x(i);
  }
  TerrainProfile empty;
  EXPECT_FALSE(empty.Carve(Vec2(0.0, 0.0), Vec2(1.0, 0.0)));
}

TEST(TriangleClearance, HandComputedHeights) {
  const TerrainProfile p = Flat(0.0);
  const Vec2 tooth(6.0, 0.0);
  // Heading pi, alpha = 0: the heel is 1.05 m below the tooth, the lowest point.
  EXPECT_NEAR(TriangleClearance(tooth, kPi, p, Triangle()), -1.05, 1e-12);
  // Tooth 2 m up: the heel is 0.95 m above the ground.
  EXPECT_NEAR(TriangleClearance(Vec2(6.0, 2.0), kPi, p, Triangle()), 0.95, 1e-12);
  // Bottom plate along the ground: touching (the tooth and the heel at 0).
  EXPECT_NEAR(TriangleClearance(tooth, kPi + FlatAnswer(), p, Triangle()), 0.0, 1e-12);
  // Non-finite input.
  EXPECT_TRUE(std::isnan(TriangleClearance(Vec2(kNaN, 0.0), kPi, p, Triangle())));
  EXPECT_TRUE(std::isnan(TriangleClearance(tooth, kNaN, p, Triangle())));
  // No overlap with the profile: nothing to hit.
  EXPECT_TRUE(std::isinf(TriangleClearance(Vec2(100.0, 0.0), kPi, p, Triangle())));
}

// --- Known answers ----------------------------------------------------------------------------

TEST(BucketAngle, FlatGroundHorizontalMotionGivesTheBottomPlateAngle) {
  const BucketAngleOptions o;
  const double res = Resolution(o);
  for (double x : {4.0, 6.0, 6.013, 8.37}) {
    const TerrainProfile p = Flat(0.0);
    const BucketAngleResult r = BucketAngle(Vec2(x, 0.0), Vec2(-0.8, 0.0), -kPi, p, Triangle(), o);
    ASSERT_EQ(r.status, BucketAngleStatus::kOk) << x;
    EXPECT_GE(r.alpha, FlatAnswer() - o.tolerance) << x;
    EXPECT_LE(r.alpha, FlatAnswer() + res + 1e-12) << x;
    EXPECT_DOUBLE_EQ(r.alpha_clear, r.alpha);
    EXPECT_NEAR(r.phi, -kPi + r.alpha, 1e-12);  // unwrapped next to last_phi = -pi
    EXPECT_GE(r.clearance, -o.tolerance);
    EXPECT_EQ(r.ik_calls, 0);
    ExpectBounded(r, o);
  }
}

TEST(BucketAngle, CarvingTheTravelledPathChangesTheAnswerAsExpected) {
  const BucketAngleOptions o;
  const double res = Resolution(o);
  const Vec2 tooth(6.0, -0.3);
  const Vec2 v(-1.0, 0.0);
  // Buried in intact soil: the shell cannot clear the soil behind the tooth.
  TerrainProfile p = Flat(0.0);
  BucketAngleResult r = BucketAngle(tooth, v, -kPi, p, Triangle(), o);
  EXPECT_EQ(r.status, BucketAngleStatus::kNoClearAngle);
  EXPECT_TRUE(std::isnan(r.alpha_clear));
  EXPECT_DOUBLE_EQ(r.alpha, o.max_angle);  // fallback: the range limit
  EXPECT_LT(r.clearance, 0.0);
  ExpectBounded(r, o);

  // Horizontal pass at the tooth's depth: as on the surface.
  CarveLine(&p, Vec2(9.0, -0.3), tooth);
  r = BucketAngle(tooth, v, -kPi, p, Triangle(), o);
  ASSERT_EQ(r.status, BucketAngleStatus::kOk);
  EXPECT_NEAR(r.alpha, FlatAnswer() + 0.5 * res, 0.5 * res + o.tolerance);

  // Same tooth and velocity, but the tooth came up from 0.6 m along y = -0.3 - 0.15 (x - 6):
  // the bottom plate may follow that line, alpha = flat - atan(0.15).
  p = Flat(0.0);
  CarveLine(&p, Vec2(8.0, -0.6), tooth);
  r = BucketAngle(tooth, v, -kPi, p, Triangle(), o);
  ASSERT_EQ(r.status, BucketAngleStatus::kOk);
  EXPECT_NEAR(r.alpha, FlatAnswer() - std::atan(0.15) + 0.5 * res, 0.5 * res + 1e-5);

  // It came down from -0.1 along y = -0.3 + 0.1 (x - 6): alpha = flat + atan(0.1).
  p = Flat(0.0);
  CarveLine(&p, Vec2(8.0, -0.1), tooth);
  r = BucketAngle(tooth, v, -kPi, p, Triangle(), o);
  ASSERT_EQ(r.status, BucketAngleStatus::kOk);
  EXPECT_NEAR(r.alpha, FlatAnswer() + std::atan(0.1) + 0.5 * res, 0.5 * res + 1e-5);

  // Off a grid node the tooth point still counts as removed soil.
  p = Flat(0.0);
  const Vec2 off(6.013, -0.3);
  CarveLine(&p, Vec2(9.0, -0.3), off);
  r = BucketAngle(off, v, -kPi, p, Triangle(), o);
  ASSERT_EQ(r.status, BucketAngleStatus::kOk);
  EXPECT_NEAR(r.alpha, FlatAnswer() + 0.5 * res, 0.5 * res + o.tolerance);
}

TEST(BucketAngle, SlopedPlanes) {
  const BucketAngleOptions o;
  const double res = Resolution(o);
  const Vec2 tooth(6.0, 0.0);
  for (double beta_deg : {-20.0, -10.0, 10.0, 20.0}) {
    const double beta = beta_deg * kDeg;
    TerrainProfile p = Flat(0.0);
    for (int i = 0; i < p.nodes(); ++i) {
      ASSERT_TRUE(p.SetNodeHeight(i, std::tan(beta) * (p.node_x(i) - tooth.x())));
    }
    // Moving along the plane toward the machine: the whole picture is the flat one rotated by
    // beta, and alpha is measured from the velocity, so alpha is the flat answer.
    const Vec2 along(-std::cos(beta), -std::sin(beta));
    BucketAngleResult r = BucketAngle(tooth, along, -kPi, p, Triangle(), o);
    ASSERT_EQ(r.status, BucketAngleStatus::kOk) << beta_deg;
    EXPECT_NEAR(r.alpha, FlatAnswer() + 0.5 * res, 0.5 * res + 1e-5) << beta_deg;
    EXPECT_NEAR(Wrap(r.phi - (std::atan2(along.y(), along.x()) + FlatAnswer())), 0.0, res + 1e-5);
    // Moving horizontally over the plane: the bottom plate follows the plane behind the
    // tooth, alpha = flat + beta (the plane rises behind the tooth for beta > 0).
    r = BucketAngle(tooth, Vec2(-1.0, 0.0), -kPi, p, Triangle(), o);
    ASSERT_EQ(r.status, BucketAngleStatus::kOk) << beta_deg;
    EXPECT_NEAR(r.alpha, FlatAnswer() + beta + 0.5 * res, 0.5 * res + 1e-5) << beta_deg;
  }
}

// Angle alpha in [lo, hi] at which the corner q (relative to the tooth) lies on the edge
// heel-back, from (R(phi) n) . q = c with n the edge normal in the bucket frame.
double EdgeThroughPoint(const Vec2& q, double heading, double lo, double hi, double* t_edge) {
  const Vec2 hb = Triangle().heel, bb = Triangle().back;
  const Vec2 n = Perp(bb - hb);
  const double c = n.dot(hb);
  const double nu = std::atan2(n.y(), n.x()), theta = std::atan2(q.y(), q.x());
  const double w = std::acos(c / (n.norm() * q.norm()));
  double best = kNaN;
  for (double phi : {theta - nu + w, theta - nu - w}) {
    double a = Wrap(phi - heading);
    if (a < 0) a += 2 * kPi;
    if (a >= lo && a <= hi && !(a >= best)) best = a;
  }
  const Vec2 qb = Rot2(-(heading + best)) * q;  // q in the bucket frame
  *t_edge = (qb - hb).dot(bb - hb) / (bb - hb).squaredNorm();
  return best;
}

TEST(BucketAngle, StepBehindTheToothIsClearedByTheHeelBackEdge) {
  const BucketAngleOptions o;
  const double res = Resolution(o);
  const Vec2 tooth(6.0, 0.0);
  double previous = 0.0;
  for (double height : {0.3, 0.4, 0.5, 0.6, 0.7}) {
    const double d = 1.5;  // the step's corner is at (tooth.x + d, height)
    TerrainProfile p = Flat(0.0);
    for (int i = 0; i < p.nodes(); ++i) {
      if (p.node_x(i) >= tooth.x() + d - 1e-9) {
        ASSERT_TRUE(p.SetNodeHeight(i, height));
      }
    }
    const BucketAngleResult r = BucketAngle(tooth, Vec2(-1.0, 0.0), -kPi, p, Triangle(), o);
    ASSERT_EQ(r.status, BucketAngleStatus::kOk) << height;
    double t_edge = 0.0;
    const double expected =
        EdgeThroughPoint(Vec2(d, height), kPi, FlatAnswer(), 0.5 * kPi, &t_edge);
    if (std::isnan(expected)) {
      // Low step: the flat answer already clears it.
      EXPECT_NEAR(r.alpha, FlatAnswer() + 0.5 * res, 0.5 * res + 1e-5) << height;
    } else {
      EXPECT_GT(t_edge, 0.0);  // the contact is on the edge itself, not beyond a vertex
      EXPECT_LT(t_edge, 1.0);
      EXPECT_NEAR(r.alpha, expected + 0.5 * res, 0.5 * res + 1e-5) << height;
      EXPECT_GT(r.alpha, FlatAnswer() + 1e-3) << height;
    }
    EXPECT_GE(r.alpha, previous) << "a higher step needs at least the same angle";
    previous = r.alpha;
  }
}

// --- Brute force ------------------------------------------------------------------------------

TEST(BucketAngle, FastSearchAgreesWithAFineBruteForceScan) {
  // Undulating ground, carved by a curved dig path; at points of the path, the fast search
  // against a 2e-4 rad scan of an independent check on the exact carved terrain
  // min(ground, path).
  BucketAngleOptions o;
  auto ground = [](double x) { return 0.25 * std::sin(1.3 * x) + 0.05 * x; };
  std::vector<Vec2> points;
  for (int k = 0; k <= 500; ++k) {
    const double s = k / 500.0;
    points.emplace_back(9.5 - 4.5 * s, ground(9.5) + 0.2 - 1.5 * std::sin(kPi * s) - 0.4 * s);
  }
  const auto path = [&points](int k) -> const Vec2& { return points[static_cast<std::size_t>(k)]; };
  int compared = 0;
  double worst = 0.0;
  for (int stop : {120, 200, 260, 330, 400, 470}) {
    TerrainProfile p;
    ASSERT_TRUE(p.Reset(0.0, kDx, 800, 0.0));
    for (int i = 0; i < p.nodes(); ++i) ASSERT_TRUE(p.SetNodeHeight(i, ground(p.node_x(i))));
    for (int k = 1; k <= stop; ++k) p.Carve(path(k - 1), path(k));
    const Vec2 tooth = path(stop);
    const Vec2 v = (path(stop) - path(stop - 1)) * 100.0;
    // Exact carved terrain seen by the brute force: the ground (linear between the grid nodes,
    // as the profile stores it) lowered to the travelled polyline.
    TerrainProfile ground_grid;
    ASSERT_TRUE(ground_grid.Reset(0.0, kDx, 800, 0.0));
    for (int i = 0; i < p.nodes(); ++i) ground_grid.SetNodeHeight(i, ground(p.node_x(i)));
    auto terrain = [&](double x) {
      double y = ground_grid.Height(x);
      for (int k = 1; k <= stop; ++k) {
        const Vec2& a = path(k - 1);
        const Vec2& b = path(k);
        const double lo = std::min(a.x(), b.x()), hi = std::max(a.x(), b.x());
        if (x < lo || x > hi || hi - lo < 1e-12) continue;
        y = std::min(y, a.y() + (x - a.x()) / (b.x() - a.x()) * (b.y() - a.y()));
      }
      return y;
    };
    const double heading = std::atan2(v.y(), v.x());
    double brute = kNaN;
    for (double a = 0.0; a <= o.max_angle; a += 2e-4) {
      if (BruteClear(tooth, heading + a, terrain, p.x0(), p.x_last(), 2e-4)) {
        brute = a;
        break;
      }
    }
    const BucketAngleResult r = BucketAngle(tooth, v, -kPi, p, Triangle(), o);
    ExpectBounded(r, o);
    if (std::isnan(brute)) {
      EXPECT_EQ(r.status, BucketAngleStatus::kNoClearAngle) << stop;
      continue;
    }
    ASSERT_EQ(r.status, BucketAngleStatus::kOk) << stop;
    // The brute force tolerates 0.2 mm (its samples are about 2 mm apart), the fast search 1 um.
    EXPECT_NEAR(r.alpha, brute, 1e-3) << "path point " << stop;
    // And the fast answer passes the independent check, to the grid's resolution: between a
    // carved and an uncarved node the grid's chord lies below min(ground, path) by up to
    // dx |slope difference| / 4 (here < 1 cm).
    EXPECT_TRUE(BruteClear(tooth, heading + r.alpha, terrain, p.x0(), p.x_last(), 1e-2)) << stop;
    worst = std::max(worst, std::abs(r.alpha - brute));
    ++compared;
  }
  EXPECT_GE(compared, 4);
  std::printf("[ info     ] fast vs brute force: %d points, max |d alpha| = %.2e rad\n", compared,
              worst);
}

// --- Properties -------------------------------------------------------------------------------

TEST(BucketAngle, ToothFarAboveGroundGivesZeroAngle) {
  const BucketAngleOptions o;
  const TerrainProfile p = Flat(0.0);
  for (const Vec2& v : {Vec2(-1.0, 0.0), Vec2(-0.3, -1.0), Vec2(1.0, 0.2), Vec2(0.0, 1.0)}) {
    const BucketAngleResult r = BucketAngle(Vec2(6.0, 3.0), v, 0.0, p, Triangle(), o);
    ASSERT_EQ(r.status, BucketAngleStatus::kOk);
    EXPECT_EQ(r.alpha, 0.0);
    EXPECT_EQ(r.checks, 1);
    EXPECT_NEAR(Wrap(r.phi - std::atan2(v.y(), v.x())), 0.0, 1e-12);
    EXPECT_GT(r.clearance, 3.0 - Triangle().Diameter());
  }
}

TEST(BucketAngle, InvariantToSpeedAndToShiftsByWholeCells) {
  const BucketAngleOptions o;
  TerrainProfile p = Flat(0.0);
  CarveLine(&p, Vec2(8.0, -0.1), Vec2(6.0, -0.3));
  const BucketAngleResult a = BucketAngle(Vec2(6.0, -0.3), Vec2(-1.0, 0.1), 0.0, p, Triangle(), o);
  const BucketAngleResult b = BucketAngle(Vec2(6.0, -0.3), Vec2(-0.1, 0.01), 0.0, p, Triangle(), o);
  ASSERT_EQ(a.status, BucketAngleStatus::kOk);
  EXPECT_DOUBLE_EQ(a.alpha, b.alpha);
  // The same terrain shifted by 50 cells and up by 0.7 m.
  TerrainProfile q = Flat(0.7);
  CarveLine(&q, Vec2(9.0, 0.6), Vec2(7.0, 0.4));
  const BucketAngleResult c = BucketAngle(Vec2(7.0, 0.4), Vec2(-1.0, 0.1), 0.0, q, Triangle(), o);
  ASSERT_EQ(c.status, BucketAngleStatus::kOk);
  EXPECT_NEAR(c.alpha, a.alpha, 1e-9);
  // phi is unwrapped next to last_phi.
  const BucketAngleResult d =
      BucketAngle(Vec2(6.0, -0.3), Vec2(-1.0, 0.1), 4.0 * kPi, p, Triangle(), o);
  EXPECT_NEAR(d.phi, a.phi + 4.0 * kPi, 1e-9);
  EXPECT_LE(std::abs(d.phi - 4.0 * kPi), kPi);
}

TEST(BucketAngle, FinerSearchNeverAnswersBelowTheBoundary) {
  // A clear answer stays clear; more bisection steps move it down toward the boundary.
  TerrainProfile p = Flat(0.0);
  CarveLine(&p, Vec2(8.0, -0.5), Vec2(6.0, -0.3));
  BucketAngleOptions coarse, fine;
  coarse.bisection_steps = 4;
  fine.bisection_steps = 30;
  const Vec2 tooth(6.0, -0.3), v(-1.0, -0.05);
  const BucketAngleResult a = BucketAngle(tooth, v, 0.0, p, Triangle(), coarse);
  const BucketAngleResult b = BucketAngle(tooth, v, 0.0, p, Triangle(), fine);
  ASSERT_EQ(a.status, BucketAngleStatus::kOk);
  ASSERT_EQ(b.status, BucketAngleStatus::kOk);
  EXPECT_GE(a.alpha, b.alpha);
  EXPECT_LE(a.alpha - b.alpha, Resolution(coarse));
  EXPECT_GE(a.clearance, -coarse.tolerance);
  EXPECT_GE(b.clearance, -fine.tolerance);
  EXPECT_LT(TriangleClearance(tooth, std::atan2(v.y(), v.x()) + b.alpha - 1e-5, p, Triangle()),
            -fine.tolerance);
}

// --- Joint limits -----------------------------------------------------------------------------

TEST(BucketAngle, RespectsTheJointLimitsOfTheShippedMachine) {
  const Kinematics& kin = testing::ShippedKinematics();
  const BucketAngleOptions o;
  const double res = Resolution(o);
  int limited = 0, unreachable = 0, plain = 0;
  for (double y = -4.0; y <= 1.0; y += 0.5) {
    for (double x = 2.0; x <= 11.0; x += 0.5) {
      const TerrainProfile p = Flat(y);  // the tooth on the surface
      const Vec2 tooth(x, y);
      const BucketAngleResult r = BucketAngle(tooth, Vec2(-1.0, 0.0), -kPi, p, Triangle(), o, &kin);
      ExpectBounded(r, o);
      Vec3 theta;
      const double heading = kPi;
      if (r.status == BucketAngleStatus::kOk) {
        EXPECT_EQ(kin.Inverse(Vec3(x, y, r.phi), &theta), IkStatus::kOk) << x << " " << y;
        EXPECT_GE(r.clearance, -o.tolerance);
        EXPECT_GE(r.alpha, r.alpha_clear);
        if (r.alpha > r.alpha_clear + 1e-9) {
          ++limited;
          // Every angle between the clear one and the answer is outside the limits.
          for (double a = r.alpha_clear; a < r.alpha - 2.0 * res; a += 0.2 * kDeg) {
            EXPECT_NE(kin.Inverse(Vec3(x, y, heading + a), &theta), IkStatus::kOk) << a;
          }
        } else {
          ++plain;
        }
      } else {
        ASSERT_EQ(r.status, BucketAngleStatus::kNoReachableAngle) << x << " " << y;
        ++unreachable;
        EXPECT_DOUBLE_EQ(r.alpha, r.alpha_clear);
        // No clear coarse sample above the clear angle is reachable.
        for (int k = 0; k < o.coarse_samples; ++k) {
          const double a = o.max_angle * k / (o.coarse_samples - 1);
          if (a < r.alpha_clear) continue;
          const bool reach = kin.Inverse(Vec3(x, y, heading + a), &theta) == IkStatus::kOk;
          const bool clear = TriangleClearance(tooth, heading + a, p, Triangle()) >= -o.tolerance;
          EXPECT_FALSE(reach && clear) << x << " " << y << " " << a;
        }
      }
    }
  }
  EXPECT_GT(plain, 50);
  EXPECT_GT(limited, 5);
  EXPECT_GT(unreachable, 5);
  std::printf("[ info     ] shipped workspace: %d ok, %d raised by joint limits, %d unreachable\n",
              plain, limited, unreachable);
}

TEST(NearestReachablePhi, AgreesWithABruteForceScanOverTheShippedWorkspace) {
  const Kinematics& kin = testing::ShippedKinematics();
  const ReachablePhiSearch search;
  const double range = search.step * ReachablePhiSearch::kMaxSteps;
  int moved = 0, kept = 0, none = 0, gaps = 0;
  for (double y = -4.0; y <= 2.0; y += 0.5) {
    for (double x = 3.0; x <= 11.5; x += 0.5) {
      for (double phi = -3.0; phi <= 0.5; phi += 0.35) {
        const Vec2 tooth(x, y);
        // Brute force: the reachable angle nearest phi on a 5e-4 rad grid over the search range.
        double best = std::numeric_limits<double>::infinity();
        Vec3 th;
        for (double d = 0.0; d <= range; d += 5e-4) {
          for (const double p : {phi - d, phi + d}) {
            if (kin.Inverse(Vec3(x, y, p), &th) == IkStatus::kOk && d < std::abs(best - phi)) {
              best = p;
            }
          }
          if (std::isfinite(best)) break;
        }
        double got = 99.0;
        Vec3 theta = Vec3::Constant(99.0);
        const bool ok = NearestReachablePhi(kin, tooth, phi, search, &got, &theta);
        if (!std::isfinite(best)) {
          EXPECT_FALSE(ok) << x << " " << y << " " << phi;
          EXPECT_EQ(got, 99.0);
          ++none;
          continue;
        }
        ASSERT_TRUE(ok) << x << " " << y << " " << phi;
        // The answer is reachable, its joint angles are the inverse, and it is as near as the
        // brute-force one (within the search resolution plus the brute-force grid).
        Vec3 check;
        ASSERT_EQ(kin.Inverse(Vec3(x, y, got), &check), IkStatus::kOk);
        EXPECT_LT((check - theta).norm(), 1e-12);
        // Within the resolution, except where the reachable angles have a gap narrower than
        // the coarse step (documented): there within the step, and rare.
        const double miss = std::abs(std::abs(got - phi) - std::abs(best - phi));
        EXPECT_LT(miss, search.step) << x << " " << y << " " << phi;
        if (miss > search.resolution + 5e-4) ++gaps;
        if (got == phi) {
          ++kept;
        } else {
          ++moved;
        }
      }
    }
  }
  EXPECT_GT(kept, 100);
  EXPECT_GT(moved, 100);
  EXPECT_GT(none, 10);
  EXPECT_LE(gaps, moved / 100);
  std::printf("[ info     ] nearest reachable phi: %d kept, %d moved (%d past a gap), %d out of "
              "reach\n", kept, moved, gaps, none);
}

TEST(NearestReachablePhi, BadInputReturnsFalseAndLeavesTheOutputs) {
  const Kinematics& kin = testing::ShippedKinematics();
  double phi = 7.0;
  Vec3 theta = Vec3::Constant(7.0);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(NearestReachablePhi(kin, Vec2(nan, 0.0), -1.5, {}, &phi, &theta));
  EXPECT_FALSE(NearestReachablePhi(kin, Vec2(7.0, 0.0), nan, {}, &phi, &theta));
  EXPECT_FALSE(NearestReachablePhi(kin, Vec2(7.0, 0.0), -1.5, {0.0, 1e-3}, &phi, &theta));
  EXPECT_FALSE(NearestReachablePhi(kin, Vec2(7.0, 0.0), -1.5, {0.1, 0.0}, &phi, &theta));
  EXPECT_FALSE(NearestReachablePhi(kin, Vec2(30.0, 0.0), -1.5, {}, &phi, &theta));  // far away
  EXPECT_EQ(phi, 7.0);
  EXPECT_EQ(theta, Vec3::Constant(7.0));
  // A resolution below the doubles' spacing still ends (bounded bisection) with a reachable angle.
  Vec3 check;
  ASSERT_NE(kin.Inverse(Vec3(6.0, -1.8, 0.0), &check), IkStatus::kOk);  // so the search runs
  ASSERT_TRUE(NearestReachablePhi(kin, Vec2(6.0, -1.8), 0.0, {0.1, 1e-300}, &phi, &theta));
  EXPECT_EQ(kin.Inverse(Vec3(6.0, -1.8, phi), &check), IkStatus::kOk);
}

// --- Bad input and statuses --------------------------------------------------------------------

// ArmRelativePhi against its definition, phi - th2(tooth, phi) = q (mod 2 pi), checked through
// the inverse and the forward kinematics, and against a brute-force scan for the root over the
// shipped workspace: wherever the scan finds one in reach of the guess, the search finds it.
TEST(ArmRelativePhi, SolvesTheArmRelativeAttitudeOverTheShippedWorkspace) {
  const Kinematics kin(testing::ShippedMachine());
  auto residual = [&](const Vec2& tooth, double phi, double q, double* r) {
    Vec3 th;
    const IkStatus st = kin.Inverse(Vec3(tooth.x(), tooth.y(), phi), &th);
    if (st != IkStatus::kOk && st != IkStatus::kOutsideJointLimits) return false;
    *r = std::remainder(phi - th.y() - q, 2.0 * kPi);
    return true;
  };
  int solved = 0, rooted = 0;
  for (double x = 4.0; x <= 10.01; x += 0.5) {
    for (double y = -2.5; y <= 2.01; y += 0.5) {
      for (double q : {-2.45, -1.65, -0.6}) {
        const Vec2 tooth(x, y);
        // Brute force: a sign change of the residual (away from its +-pi wrap) on a 1 mrad grid
        // over the reachable interval around the guess -pi/2 (a local search cannot cross a
        // gap of the reach).
        bool root = false;
        for (const double dir : {-1.0, 1.0}) {
          double prev = 0.0;
          if (!residual(tooth, -kPi / 2.0, q, &prev)) break;
          for (double d = 1e-3; d <= kPi && !root; d += 1e-3) {
            double r = 0.0;
            if (!residual(tooth, -kPi / 2.0 + dir * d, q, &r)) break;
            if (prev * r <= 0.0 && std::abs(prev - r) < 0.1) root = true;
            prev = r;
          }
        }
        double phi = 0.0;
        const bool ok = ArmRelativePhi(kin, tooth, q, -kPi / 2.0, &phi);
        rooted += root ? 1 : 0;
        if (root) {
          EXPECT_TRUE(ok) << x << " " << y << " " << q;
        }
        if (!ok) continue;
        ++solved;
        Vec3 th;
        const IkStatus st = kin.Inverse(Vec3(x, y, phi), &th);
        ASSERT_TRUE(st == IkStatus::kOk || st == IkStatus::kOutsideJointLimits);
        const Vec3 pose = kin.Forward(th);
        EXPECT_LT((pose.head<2>() - tooth).norm(), 1e-9);
        EXPECT_LT(std::abs(std::remainder(pose.z() - th.y() - q, 2.0 * kPi)), 1e-9)
            << x << " " << y << " " << q;
      }
    }
  }
  EXPECT_GT(rooted, 150);  // of 13 x 10 x 3 = 390: the scan found roots over much of it
  EXPECT_GE(solved, rooted);
}

TEST(ArmRelativePhi, BadInputReturnsFalseAndLeavesTheOutput) {
  const Kinematics kin(testing::ShippedMachine());
  const double nan = std::numeric_limits<double>::quiet_NaN();
  double phi = 7.0;
  EXPECT_FALSE(ArmRelativePhi(kin, Vec2(nan, 0.0), -1.0, -1.5, &phi));
  EXPECT_FALSE(ArmRelativePhi(kin, Vec2(7.0, 0.0), nan, -1.5, &phi));
  EXPECT_FALSE(ArmRelativePhi(kin, Vec2(7.0, 0.0), -1.0, nan, &phi));
  EXPECT_FALSE(ArmRelativePhi(kin, Vec2(40.0, 0.0), -1.0, -1.5, &phi));  // out of reach
  EXPECT_EQ(phi, 7.0);
}

TEST(BucketAngle, BadInputGivesDefinedStatuses) {
  const BucketAngleOptions o;
  const TerrainProfile p = Flat(0.0);
  const Vec2 tooth(6.0, 0.0);
  BucketAngleResult r = BucketAngle(Vec2(kNaN, 0.0), Vec2(-1.0, 0.0), -2.0, p, Triangle(), o);
  EXPECT_EQ(r.status, BucketAngleStatus::kNotFinite);
  EXPECT_EQ(r.phi, -2.0);
  r = BucketAngle(tooth, Vec2(-1.0, std::numeric_limits<double>::infinity()), -2.0, p, Triangle(),
                  o);
  EXPECT_EQ(r.status, BucketAngleStatus::kNotFinite);
  // Standing still: hold the last angle; without one there is nothing to hold.
  r = BucketAngle(tooth, Vec2::Zero(), -2.0, p, Triangle(), o);
  EXPECT_EQ(r.status, BucketAngleStatus::kHeld);
  EXPECT_EQ(r.phi, -2.0);
  EXPECT_TRUE(std::isnan(r.alpha));
  r = BucketAngle(tooth, Vec2(1e-4, 0.0), -2.0, p, Triangle(), o);
  EXPECT_EQ(r.status, BucketAngleStatus::kHeld);
  r = BucketAngle(tooth, Vec2::Zero(), kNaN, p, Triangle(), o);
  EXPECT_EQ(r.status, BucketAngleStatus::kNotFinite);
  // Moving with no last angle is fine: phi in (-pi, pi].
  r = BucketAngle(tooth, Vec2(-1.0, 0.0), kNaN, p, Triangle(), o);
  EXPECT_EQ(r.status, BucketAngleStatus::kOk);
  EXPECT_LE(std::abs(r.phi), kPi);
  // Empty profile, bad options, bad triangle.
  r = BucketAngle(tooth, Vec2(-1.0, 0.0), -2.0, TerrainProfile(), Triangle(), o);
  EXPECT_EQ(r.status, BucketAngleStatus::kInvalidInput);
  EXPECT_EQ(r.phi, -2.0);
  BucketAngleOptions bad = o;
  bad.coarse_samples = 1;
  r = BucketAngle(tooth, Vec2(-1.0, 0.0), -2.0, p, Triangle(), bad);
  EXPECT_EQ(r.status, BucketAngleStatus::kInvalidInput);
  CollisionTriangle nan_tri = Triangle();
  nan_tri.heel.x() = kNaN;
  r = BucketAngle(tooth, Vec2(-1.0, 0.0), -2.0, p, nan_tri, o);
  EXPECT_EQ(r.status, BucketAngleStatus::kInvalidInput);
  // The tooth beyond the profile: computed from the part over it, flagged.
  TerrainProfile short_p;
  ASSERT_TRUE(short_p.Reset(6.5, kDx, 200, 0.0));
  r = BucketAngle(tooth, Vec2(-1.0, 0.0), -2.0, short_p, Triangle(), o);
  EXPECT_EQ(r.status, BucketAngleStatus::kOutsideProfile);
  EXPECT_GE(r.clearance, -o.tolerance);

  EXPECT_STREQ(BucketAngleStatusName(BucketAngleStatus::kOk), "ok");
  EXPECT_STREQ(BucketAngleStatusName(BucketAngleStatus::kNoClearAngle), "no_clear_angle");
  EXPECT_STREQ(BucketAngleStatusName(BucketAngleStatus::kNoReachableAngle), "no_reachable_angle");
  EXPECT_STREQ(BucketAngleStatusName(BucketAngleStatus::kOutsideProfile), "outside_profile");
  EXPECT_STREQ(BucketAngleStatusName(BucketAngleStatus::kHeld), "held");
  EXPECT_STREQ(BucketAngleStatusName(BucketAngleStatus::kNotFinite), "not_finite");
  EXPECT_STREQ(BucketAngleStatusName(BucketAngleStatus::kInvalidInput), "invalid_input");
}

TEST(BucketAngleOptions, IsValidNamesTheField) {
  std::string why;
  EXPECT_TRUE(BucketAngleOptions().IsValid(&why));
  auto check = [&](BucketAngleOptions o, const char* field) {
    EXPECT_FALSE(o.IsValid(&why));
    EXPECT_FALSE(o.Valid());
    EXPECT_EQ(why.rfind(field, 0), 0u) << why;
  };
  BucketAngleOptions o;
  o.max_angle = 0.0;
  check(o, "max_angle");
  o = BucketAngleOptions();
  o.max_angle = 4.0;
  check(o, "max_angle");
  o = BucketAngleOptions();
  o.coarse_samples = BucketAngleOptions::kMaxCoarseSamples + 1;
  check(o, "coarse_samples");
  o = BucketAngleOptions();
  o.bisection_steps = -1;
  check(o, "bisection_steps");
  o = BucketAngleOptions();
  o.tolerance = kNaN;
  check(o, "tolerance");
  o = BucketAngleOptions();
  o.min_speed = -1.0;
  check(o, "min_speed");
}

// --- Heap and time ----------------------------------------------------------------------------

// A dig over a carved profile at 100 Hz: carve, then the bucket angle, each step.
struct DigRun {
  std::vector<double> micros;
  int max_checks = 0;
  int failures = 0;
};

void Dig(const Kinematics* kin, DigRun* run, TerrainProfile* p) {
  const BucketAngleOptions o;
  Vec2 prev(9.0, 0.5);
  double last = -kPi;
  for (int k = 0; k <= 800; ++k) {
    const double s = k / 800.0;
    const Vec2 tooth(9.0 - 4.5 * s, 0.5 - 1.6 * std::sin(kPi * s) - 0.3 * s);
    const Vec2 v = (tooth - prev) * 100.0;
    const auto t0 = std::chrono::steady_clock::now();
    p->Carve(prev, tooth);
    const BucketAngleResult r = BucketAngle(tooth, v, last, *p, Triangle(), o, kin);
    const auto t1 = std::chrono::steady_clock::now();
    if (run != nullptr) {
      run->micros.push_back(std::chrono::duration<double, std::micro>(t1 - t0).count());
      run->max_checks = std::max(run->max_checks, r.checks);
      if (r.status != BucketAngleStatus::kOk && r.status != BucketAngleStatus::kHeld) {
        ++run->failures;
        std::printf("step %d tooth (%.3f, %.3f) v (%.3f, %.3f): %s\n", k, tooth.x(), tooth.y(),
                    v.x(), v.y(), BucketAngleStatusName(r.status));
      }
    }
    last = r.phi;
    prev = tooth;
  }
}

TEST(BucketAngle, PerStepCallsDoNotAllocate) {
  TerrainProfile p = Flat(0.0);
  const Kinematics* kin = &testing::ShippedKinematics();  // built (allocates) before the guard
  (void)Triangle();
  testing::AllocationGuard guard;
  Dig(kin, nullptr, &p);
  (void)TriangleClearance(Vec2(6.0, 0.0), kPi, p, Triangle());
  double phi = 0.0;
  Vec3 theta;
  (void)NearestReachablePhi(*kin, Vec2(6.0, -1.8), 0.0, {}, &phi, &theta);
  EXPECT_EQ(guard.allocations(), 0u);
}

TEST(BucketAngle, ReportsThePerCallTime) {
  for (int with_kin = 0; with_kin < 2; ++with_kin) {
    TerrainProfile p = Flat(0.0);
    DigRun run;
    run.micros.reserve(801);
    Dig(with_kin ? &testing::ShippedKinematics() : nullptr, &run, &p);
    std::vector<double> t = run.micros;
    std::sort(t.begin(), t.end());
    std::printf(
        "[ info     ] carve + bucket angle per 10 ms step (%s, dx = %.2f m): median %.2f us, "
        "p99 %.2f us, max %.2f us; at most %d checks\n",
        with_kin ? "with joint limits" : "terrain only", kDx, t[t.size() / 2],
        t[t.size() * 99 / 100], t.back(), run.max_checks);
    EXPECT_EQ(run.failures, 0);
  }
}

}  // namespace
}  // namespace xcv
