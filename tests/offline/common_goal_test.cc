#include "xcv/offline/common_goal.h"
#include "xcv/types.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include <gtest/gtest.h>

namespace xcv::offline {
namespace {

constexpr double kDeg = kPi / 180.0;

// ---------------------------------------------------------------------------------------------
// Independent truth: brute force over a grid, with p_r = median of the distances at each grid
// point (the exact optimum of sum_i |d_i - p_r| over p_r for a fixed goal).

double TruthObjective(const std::vector<Vec2>& starts, double gx, double gy) {
  std::vector<double> d;
  for (const Vec2& p : starts) d.push_back(std::hypot(p.x() - gx, p.y() - gy));
  std::sort(d.begin(), d.end());
  const std::size_t n = d.size();
  const double r = n % 2 == 1 ? d[n / 2] : 0.5 * (d[n / 2 - 1] + d[n / 2]);
  double sum = 0.0;
  for (const double v : d) sum += std::abs(v - r);
  return sum;
}

struct GridMin {
  Vec2 goal = Vec2::Zero();
  double objective = std::numeric_limits<double>::infinity();
};

// Grid over [x0, x1] x [y0, y1] with both end points included and spacing at most h.
GridMin BruteForce(const std::vector<Vec2>& starts, double x0, double x1, double y0, double y1,
                   double h) {
  const int nx = static_cast<int>(std::ceil((x1 - x0) / h - 1e-9));
  const int ny = static_cast<int>(std::ceil((y1 - y0) / h - 1e-9));
  GridMin best;
  for (int i = 0; i <= nx; ++i) {
    const double gx = i == nx ? x1 : x0 + (x1 - x0) * i / nx;
    for (int j = 0; j <= ny; ++j) {
      const double gy = j == ny ? y1 : y0 + (y1 - y0) * j / ny;
      const double f = TruthObjective(starts, gx, gy);
      if (f < best.objective) {
        best.objective = f;
        best.goal = Vec2(gx, gy);
      }
    }
  }
  return best;
}

GridMin BruteForce(const std::vector<Vec2>& starts, const CommonGoalBounds& b, double h) {
  return BruteForce(starts, b.x_lo, b.x_hi, b.y_lo, b.y_hi, h);
}

// Points exactly on the circle (centre c, radius r) at the given angles [rad].
std::vector<Vec2> OnCircle(const Vec2& c, double r, const std::vector<double>& angles) {
  std::vector<Vec2> pts;
  for (const double a : angles) pts.push_back(c + r * Vec2(std::cos(a), std::sin(a)));
  return pts;
}

// n angles from a0 to a1 [rad], unevenly spaced (deterministic), the end points included.
std::vector<double> Angles(double a0, double a1, int n) {
  std::vector<double> a;
  for (int i = 0; i < n; ++i) {
    const double u = static_cast<double>(i) / (n - 1);
    const double w = u + (i > 0 && i < n - 1 ? 0.3 * std::sin(7.0 * u) / (n - 1) : 0.0);
    a.push_back(a0 + (a1 - a0) * w);
  }
  return a;
}

// Uniform in [lo, hi) from the raw mt19937 output (whose sequence the standard fixes).
double Uniform(std::mt19937* rng, double lo, double hi) {
  return lo + (hi - lo) * static_cast<double>((*rng)()) / 4294967296.0;
}

double Gaussian(std::mt19937* rng) {  // Box-Muller
  const double u1 = 1.0 - Uniform(rng, 0.0, 1.0);
  const double u2 = Uniform(rng, 0.0, 1.0);
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * kPi * u2);
}

CommonGoalBounds Box(double x_lo, double x_hi, double y_lo, double y_hi) {
  CommonGoalBounds b;
  b.x_lo = x_lo;
  b.x_hi = x_hi;
  b.y_lo = y_lo;
  b.y_hi = y_hi;
  return b;
}

bool Inside(const Vec2& g, const CommonGoalBounds& b) {
  return g.x() >= b.x_lo && g.x() <= b.x_hi && g.y() >= b.y_lo && g.y() <= b.y_hi;
}

// ---------------------------------------------------------------------------------------------

struct CircleCase {
  Vec2 centre;
  double radius;
  double a0_deg, a1_deg;
  int n;
};

TEST(CommonGoal, RecoversCentreOfStartsOnACircle) {
  // Arcs through the region where an excavator's dig starts (x 7.5..10 m, y -0.5..1.5 m), plus
  // one wide arc.
  const CircleCase cases[] = {
      {{4.5, 0.2}, 4.5, -10.0, 20.0, 6},   {{6.0, -1.0}, 3.0, 10.0, 60.0, 12},
      {{3.0, 3.0}, 6.5, -40.0, -20.0, 18}, {{5.0, 0.5}, 4.0, -28.0, 14.0, 9},
      {{4.2, -0.3}, 4.2, -60.0, 70.0, 15},
  };
  const CommonGoalBounds box = Box(2.0, 7.0, -2.0, 4.0);
  for (const CircleCase& c : cases) {
    SCOPED_TRACE("centre (" + std::to_string(c.centre.x()) + ", " + std::to_string(c.centre.y()) +
                 "), n " + std::to_string(c.n));
    const std::vector<Vec2> starts =
        OnCircle(c.centre, c.radius, Angles(c.a0_deg * kDeg, c.a1_deg * kDeg, c.n));
    CommonGoalResult res;
    const auto t0 = std::chrono::steady_clock::now();
    ASSERT_TRUE(SolveCommonGoal(starts, box, &res).ok());
    const double ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    EXPECT_LT((res.goal - c.centre).norm(), 1e-6);
    EXPECT_NEAR(res.radius, c.radius, 1e-6);
    EXPECT_LT(res.objective, 1e-6);
    EXPECT_NEAR(res.objective, TruthObjective(starts, res.goal.x(), res.goal.y()), 1e-12);
    EXPECT_GT(res.evaluations, 0);
    EXPECT_NE(res.algorithm.find("NLOPT_LD_SLSQP"), std::string::npos);
    std::printf(
        "circle n=%2d: goal error %.2e m, radius error %.2e m, objective %.2e, %d evals, "
        "%.2f ms\n",
        c.n, (res.goal - c.centre).norm(), std::abs(res.radius - c.radius), res.objective,
        res.evaluations, ms);
  }
}

// Compares the solver with a brute-force grid of spacing h over the same box: the solver must
// do at least as well as the grid, and lie within one grid diagonal of the grid's best point, or
// (for a flat minimum) match its objective to what a grid cell can explain.
void ExpectMatchesGrid(const std::vector<Vec2>& starts, const CommonGoalBounds& box, double h,
                       CommonGoalResult* out) {
  CommonGoalResult res;
  const auto t0 = std::chrono::steady_clock::now();
  ASSERT_TRUE(SolveCommonGoal(starts, box, &res).ok());
  const double ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  ASSERT_TRUE(Inside(res.goal, box));
  EXPECT_NEAR(res.objective, TruthObjective(starts, res.goal.x(), res.goal.y()), 1e-12);

  const GridMin grid = BruteForce(starts, box, h);
  // Local brute force: a grid of spacing h/20 (1 mm) over +-2h around the solver's goal.
  const double hf = h / 20.0;
  const GridMin local = BruteForce(
      starts, std::max(box.x_lo, res.goal.x() - 2 * h), std::min(box.x_hi, res.goal.x() + 2 * h),
      std::max(box.y_lo, res.goal.y() - 2 * h), std::min(box.y_hi, res.goal.y() + 2 * h), hf);

  EXPECT_LE(res.objective, grid.objective + 1e-9);   // no better basin anywhere on the grid
  EXPECT_LE(res.objective, local.objective + 1e-9);  // a minimum at 1 mm resolution
  const double dist = (res.goal - grid.goal).norm();
  // A flat (ill-conditioned) minimum: the grid cannot resolve where along the valley the goal
  // lies. Then the solver's goal and the grid's must be in one basin: the objective on the
  // segment between them never rises above the grid minimum.
  double seg_max = -std::numeric_limits<double>::infinity();
  for (int k = 0; k <= 1000; ++k) {
    const Vec2 g = res.goal + (grid.goal - res.goal) * (k / 1000.0);
    seg_max = std::max(seg_max, TruthObjective(starts, g.x(), g.y()));
  }
  const bool near = dist <= h * std::sqrt(2.0);
  const bool same_basin = seg_max <= grid.objective + 1e-9;
  EXPECT_TRUE(near || same_basin) << "goal " << res.goal.transpose() << " grid "
                                  << grid.goal.transpose() << " f " << res.objective << " grid f "
                                  << grid.objective << " max on segment " << seg_max;
  std::printf(
      "  n=%zu goal (%.4f, %.4f) r %.4f f %.6f | grid h=%.0f mm: |g-g_grid| %6.2f mm%s, "
      "f_grid-f %.1e | 1 mm local grid: f_local-f %.1e | %d evals, %.1f ms\n",
      starts.size(), res.goal.x(), res.goal.y(), res.radius, res.objective, h * 1e3, dist * 1e3,
      near ? "" : " (flat valley)", grid.objective - res.objective, local.objective - res.objective,
      res.evaluations, ms);
  if (out != nullptr) *out = res;
}

TEST(CommonGoal, MatchesBruteForceGridOnScatteredStarts) {
  // The paper's 18 demos: start points scattered over the dig region. Box: where the digs end.
  const CommonGoalBounds box = Box(3.0, 7.0, -1.0, 2.0);
  constexpr double kH = 0.02;
  for (std::uint32_t seed = 1; seed <= 6; ++seed) {
    SCOPED_TRACE("seed " + std::to_string(seed));
    std::mt19937 rng(seed);
    std::vector<Vec2> starts;
    for (int i = 0; i < 18; ++i) {
      starts.emplace_back(Uniform(&rng, 7.5, 10.0), Uniform(&rng, -0.5, 1.5));
    }
    ExpectMatchesGrid(starts, box, kH, nullptr);
  }
}

TEST(CommonGoal, MatchesBruteForceGridOnNoisyArc) {
  // Start points near an arc around (5, 0.3) with 5 cm of noise, as a human operator scatters.
  const CommonGoalBounds box = Box(3.0, 7.0, -1.0, 2.0);
  constexpr double kH = 0.02;
  for (std::uint32_t seed = 11; seed <= 16; ++seed) {
    SCOPED_TRACE("seed " + std::to_string(seed));
    std::mt19937 rng(seed);
    std::vector<Vec2> starts;
    for (int i = 0; i < 18; ++i) {
      const double a = Uniform(&rng, -25.0, 20.0) * kDeg;
      const double r = 3.8 + 0.05 * Gaussian(&rng);
      starts.push_back(Vec2(5.0, 0.3) + r * Vec2(std::cos(a), std::sin(a)));
    }
    CommonGoalResult res;
    ExpectMatchesGrid(starts, box, kH, &res);
  }
}

TEST(CommonGoal, NeverWorseThanBruteForceGridOnRandomInstances) {
  // The objective is non-convex with local minima centimetres apart; check the multi-start
  // against the 2 cm grid on many instances: scattered starts, noisy arcs of varied radius, span
  // and noise, and random small boxes (often excluding the unconstrained optimum).
  std::mt19937 rng(2024);
  constexpr double kH = 0.02;
  int instances = 0, worse = 0;
  double worst = -std::numeric_limits<double>::infinity();
  int evaluations = 0;
  double ms = 0.0;
  for (int it = 0; it < 45; ++it) {
    const int type = it % 3;
    const int n = 3 + static_cast<int>(rng() % 28);
    const Vec2 c(Uniform(&rng, 3.0, 7.0), Uniform(&rng, -1.0, 2.0));
    const double radius = Uniform(&rng, 2.0, 6.0), a0 = Uniform(&rng, -60.0, 20.0) * kDeg;
    const double span = Uniform(&rng, 10.0, 120.0) * kDeg, noise = Uniform(&rng, 0.0, 0.2);
    std::vector<Vec2> starts;
    for (int i = 0; i < n; ++i) {
      if (type == 0) {
        starts.emplace_back(Uniform(&rng, 7.5, 10.0), Uniform(&rng, -0.5, 1.5));
      } else {
        const double a = a0 + span * Uniform(&rng, 0.0, 1.0);
        const double r = radius + noise * Uniform(&rng, -1.0, 1.0);
        starts.push_back(c + r * Vec2(std::cos(a), std::sin(a)));
      }
    }
    CommonGoalBounds box = Box(3.0, 7.0, -1.0, 2.0);
    if (type == 2) {
      box.x_lo = Uniform(&rng, 3.0, 5.0);
      box.x_hi = box.x_lo + Uniform(&rng, 0.3, 2.0);
      box.y_lo = Uniform(&rng, -1.0, 1.0);
      box.y_hi = box.y_lo + Uniform(&rng, 0.3, 2.0);
    }
    CommonGoalResult res;
    const auto t0 = std::chrono::steady_clock::now();
    ASSERT_TRUE(SolveCommonGoal(starts, box, &res).ok());
    ms += std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    evaluations += res.evaluations;
    ASSERT_TRUE(Inside(res.goal, box));
    const GridMin grid = BruteForce(starts, box, kH);
    const double excess = res.objective - grid.objective;
    EXPECT_LE(excess, 1e-9) << "instance " << it << " n " << n << " goal " << res.goal.transpose()
                            << " grid " << grid.goal.transpose();
    worst = std::max(worst, excess);
    ++instances;
    if (excess > 1e-9) ++worse;
  }
  std::printf(
      "%d random instances: %d worse than the grid, max f - f_grid %.1e, mean %.0f evals, "
      "mean %.2f ms\n",
      instances, worse, worst, static_cast<double>(evaluations) / instances, ms / instances);
}

TEST(CommonGoal, OptimumOnTheBoundaryOfTheBox) {
  constexpr double kH = 0.02;
  const Vec2 centre(5.0, 0.5);
  const std::vector<Vec2> starts = OnCircle(centre, 4.0, Angles(-28.0 * kDeg, 14.0 * kDeg, 12));
  {
    SCOPED_TRACE("x_lo excludes the centre");
    const CommonGoalBounds box = Box(5.5, 7.0, -1.0, 2.0);
    CommonGoalResult res;
    ExpectMatchesGrid(starts, box, kH, &res);
    EXPECT_NEAR(res.goal.x(), box.x_lo, 1e-9);
    EXPECT_GT(res.objective, 1e-3);
  }
  {
    SCOPED_TRACE("y_hi excludes the centre");
    const CommonGoalBounds box = Box(3.0, 7.0, -1.0, 0.2);
    CommonGoalResult res;
    ExpectMatchesGrid(starts, box, kH, &res);
    EXPECT_NEAR(res.goal.y(), box.y_hi, 1e-9);
  }
  {
    SCOPED_TRACE("corner");
    const CommonGoalBounds box = Box(3.0, 4.6, 0.9, 2.0);
    CommonGoalResult res;
    ExpectMatchesGrid(starts, box, kH, &res);
    EXPECT_TRUE(std::abs(res.goal.x() - box.x_hi) < 1e-9 ||
                std::abs(res.goal.y() - box.y_lo) < 1e-9)
        << res.goal.transpose();
  }
  {
    SCOPED_TRACE("scattered starts, x_hi binding");
    std::mt19937 rng(7);
    std::vector<Vec2> scattered;
    for (int i = 0; i < 18; ++i) {
      const double a = Uniform(&rng, -25.0, 20.0) * kDeg;
      const double r = 3.8 + 0.05 * Gaussian(&rng);
      scattered.push_back(Vec2(5.0, 0.3) + r * Vec2(std::cos(a), std::sin(a)));
    }
    const CommonGoalBounds box = Box(3.0, 4.5, -1.0, 2.0);
    CommonGoalResult res;
    ExpectMatchesGrid(scattered, box, kH, &res);
    EXPECT_NEAR(res.goal.x(), box.x_hi, 1e-9);
  }
}

TEST(CommonGoal, TwoStartsAreEquidistant) {
  const std::vector<Vec2> starts = {Vec2(8.0, 0.0), Vec2(9.0, 1.0)};
  CommonGoalResult res;
  ASSERT_TRUE(SolveCommonGoal(starts, Box(3.0, 7.0, -1.0, 2.0), &res).ok());
  EXPECT_NEAR((starts[0] - res.goal).norm(), (starts[1] - res.goal).norm(), 1e-9);
  EXPECT_LT(res.objective, 1e-9);
}

TEST(CommonGoal, IsDeterministic) {
  std::mt19937 rng(3);
  std::vector<Vec2> starts;
  for (int i = 0; i < 18; ++i)
    starts.emplace_back(Uniform(&rng, 7.5, 10.0), Uniform(&rng, -0.5, 1.5));
  const CommonGoalBounds box = Box(3.0, 7.0, -1.0, 2.0);
  CommonGoalResult a, b;
  ASSERT_TRUE(SolveCommonGoal(starts, box, &a).ok());
  ASSERT_TRUE(SolveCommonGoal(starts, box, &b).ok());
  EXPECT_EQ(a.goal.x(), b.goal.x());
  EXPECT_EQ(a.goal.y(), b.goal.y());
  EXPECT_EQ(a.radius, b.radius);
  EXPECT_EQ(a.objective, b.objective);
  EXPECT_EQ(a.evaluations, b.evaluations);
}

TEST(CommonGoal, RejectsBadInput) {
  const CommonGoalBounds box = Box(3.0, 7.0, -1.0, 2.0);
  const std::vector<Vec2> good = {Vec2(8.0, 0.0), Vec2(9.0, 1.0), Vec2(8.5, 1.2)};
  CommonGoalResult res;

  Status s = SolveCommonGoal({}, box, &res);
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("at least 2 start points, got 0"), std::string::npos) << s.message();

  s = SolveCommonGoal({Vec2(8.0, 0.0)}, box, &res);
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("got 1"), std::string::npos) << s.message();

  std::vector<Vec2> bad = good;
  bad[2].y() = std::numeric_limits<double>::quiet_NaN();
  s = SolveCommonGoal(bad, box, &res);
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("starts[2]: not finite"), std::string::npos) << s.message();

  bad = good;
  bad[1].x() = std::numeric_limits<double>::infinity();
  s = SolveCommonGoal(bad, box, &res);
  EXPECT_NE(s.message().find("starts[1]: not finite"), std::string::npos) << s.message();

  CommonGoalBounds b = box;
  b.y_hi = std::numeric_limits<double>::infinity();
  s = SolveCommonGoal(good, b, &res);
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("bounds.y_hi: not finite"), std::string::npos) << s.message();

  b = box;
  b.x_lo = 7.0;
  s = SolveCommonGoal(good, b, &res);
  EXPECT_NE(s.message().find("bounds.x_lo: 7 must be less than bounds.x_hi 7"), std::string::npos)
      << s.message();

  b = Box(3.0, 7.0, 2.0, -1.0);
  std::string why;
  EXPECT_FALSE(b.IsValid(&why));
  EXPECT_NE(why.find("bounds.y_lo"), std::string::npos) << why;
  EXPECT_FALSE(b.IsValid(nullptr));
  EXPECT_TRUE(box.IsValid(nullptr));

  s = SolveCommonGoal(good, box, nullptr);
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("result is null"), std::string::npos) << s.message();
}

}  // namespace
}  // namespace xcv::offline
