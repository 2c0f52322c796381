// The DMP against analytic solutions of the spring-damper, its invariances, the coupling term's
// analytic steady state, its order of accuracy, and the allocation guard.
#include "xcv/dmp.h"

#include <cmath>
#include <limits>
#include <vector>

#include <gtest/gtest.h>

#include "xcv/types.h"

#include "support/alloc_guard.h"

namespace xcv {
namespace {


// A smooth, non-trivial shaping term of the phase.
Vec2 TestShape(double s) {
  return Vec2(40.0 * std::sin(3.0 * kPi * s), -25.0 * std::cos(2.0 * kPi * s) + 10.0);
}

std::vector<Vec2> Roll(const DmpParams& p, const Vec2& start, const Vec2& goal, int steps,
                       bool shaped, const Vec2& coupling = Vec2::Zero()) {
  Dmp2 d;
  EXPECT_EQ(d.Reset(p, start, goal), DmpStatus::kOk);
  std::vector<Vec2> out{d.position()};
  for (int k = 0; k < steps; ++k) {
    const Vec2 h = shaped ? TestShape(d.NextMidPhase()) : Vec2::Zero();
    EXPECT_EQ(d.Step(h, coupling), DmpStatus::kOk);
    out.push_back(d.position());
  }
  return out;
}

// Free response of x'' + 2 sigma x' + wn^2 x = 0 from x(0) = e0, x'(0) = 0.
double FreeResponse(double e0, double sigma, double wn2, double t) {
  const double wd2 = wn2 - sigma * sigma;
  if (std::abs(wd2) < 1e-12) return (e0 + sigma * e0 * t) * std::exp(-sigma * t);
  if (wd2 > 0) {
    const double wd = std::sqrt(wd2);
    return std::exp(-sigma * t) * (e0 * std::cos(wd * t) + sigma * e0 / wd * std::sin(wd * t));
  }
  const double r = std::sqrt(-wd2);
  const double a = (e0 * (sigma + r)) / (2 * r), b = e0 - a;  // e^{(-sigma+r)t}, e^{(-sigma-r)t}
  const double slow = -wn2 / (sigma + r);  // -sigma + r, without the cancellation of a stiff one
  return a * std::exp(slow * t) + b * std::exp((-sigma - r) * t);
}

void ExpectZeroForcingMatchesAnalytic(const DmpParams& p) {
  const Vec2 start(8.5, 0.3), goal(5.0, 2.6);
  const int steps = 1200;
  const auto path = Roll(p, start, goal, steps, false);
  const double sigma = p.alpha_y / (2.0 * p.tau);
  const double wn2 = p.alpha_y * p.beta_y / (p.tau * p.tau);
  const Vec2 dir = (goal - start).normalized();
  const double dist = (goal - start).norm();
  double worst = 0.0;
  for (int k = 0; k <= steps; ++k) {
    const double t = k * p.dt;
    const double e = FreeResponse(-dist, sigma, wn2, t);  // local axis-1 error y - g
    const Vec2 expected = goal + e * dir;
    const double error = (path[static_cast<std::size_t>(k)] - expected).norm();
    if (!(error <= worst)) worst = error;  // a NaN is kept (std::max would drop it)
  }
  EXPECT_LT(worst, 1e-10) << "alpha_y " << p.alpha_y << " beta_y " << p.beta_y;
}

TEST(Dmp, ZeroForcingMatchesAnalyticCriticallyDamped) {
  ExpectZeroForcingMatchesAnalytic(DmpParams{});
}

TEST(Dmp, ZeroForcingMatchesAnalyticWithPaperGains) {
  DmpParams p;  // the paper's printed gains (Sec. V): alpha = 5, beta = sqrt(20), underdamped
  p.alpha_y = 5.0;
  p.beta_y = std::sqrt(20.0);
  ExpectZeroForcingMatchesAnalytic(p);
}

TEST(Dmp, ZeroForcingMatchesAnalyticOverdamped) {
  DmpParams p;
  p.beta_y = 2.0;
  ExpectZeroForcingMatchesAnalytic(p);
}

// Gains IsValid accepts but stiff enough that e^(mu) underflows and cosh(d) overflows in the
// matrix exponential of one step (mu = -alpha_y dt / (2 tau) = -812 here): the exact
// discretisation stayed NaN and Reset and Step reported ok. Now it matches the analytic
// response; gains whose product overflows (k = inf) are refused.
TEST(Dmp, ZeroForcingMatchesAnalyticWhenVeryStiff) {
  DmpParams p;
  p.alpha_y = 1.3e6;
  p.beta_y = 1.0;
  ExpectZeroForcingMatchesAnalytic(p);
  p.alpha_y = p.beta_y = 1e200;
  ASSERT_TRUE(p.IsValid(nullptr));
  Dmp2 d;
  EXPECT_EQ(d.Reset(p, Vec2(8.0, 0.0), Vec2(5.0, 2.0)), DmpStatus::kInvalidParams);
}

TEST(Dmp, ConvergesToGoalWithShapingTerm) {
  const DmpParams p;
  const Vec2 start(9.0, -0.5), goal(5.0, 2.5);
  const auto path = Roll(p, start, goal, 3 * p.NominalSteps(), true);
  // The shaping term must actually bend the path away from the straight line...
  double max_off = 0.0;
  const Vec2 n = Perp((goal - start).normalized());
  for (const Vec2& q : path) max_off = std::max(max_off, std::abs(n.dot(q - start)));
  EXPECT_GT(max_off, 0.3);
  // ...and the attractor must still bring it to the goal once s has decayed.
  EXPECT_LT((path.back() - goal).norm(), 1e-4);
}

TEST(Dmp, ShapeInvariantUnderRotationScalingAndTranslation) {
  const DmpParams p;
  const Vec2 start(8.0, 0.0), goal(5.0, 2.0);
  const auto base = Roll(p, start, goal, p.NominalSteps(), true);
  for (double angle : {0.7, -2.1, kPi / 2}) {
    for (double k : {0.5, 2.0}) {
      const Mat2 r = Rot2(angle);
      const Vec2 shift(-3.0, 4.0);
      const Vec2 start2 = start + shift;
      const Vec2 goal2 = start2 + k * r * (goal - start);
      const auto moved = Roll(p, start2, goal2, p.NominalSteps(), true);
      double worst = 0.0;
      for (std::size_t i = 0; i < base.size(); ++i) {
        const Vec2 expected = start2 + k * r * (base[i] - start);
        worst = std::max(worst, (moved[i] - expected).norm());
      }
      EXPECT_LT(worst, 1e-9 * k * 10.0) << "angle " << angle << " scale " << k;
    }
  }
}

TEST(Dmp, VerticalStartGoalDoesNotDegenerate) {
  // Start straight below the goal: in a fixed x/y formulation the x axis has g - y0 = 0 and
  // its shaping term vanishes. In the start->goal frame the perpendicular axis keeps its shape.
  const DmpParams p;
  const auto path = Roll(p, Vec2(6.0, -1.0), Vec2(6.0, 2.0), p.NominalSteps(), true);
  double max_dx = 0.0;
  for (const Vec2& q : path) {
    ASSERT_TRUE(q.allFinite());
    max_dx = std::max(max_dx, std::abs(q.x() - 6.0));
  }
  EXPECT_GT(max_dx, 0.1);
}

TEST(Dmp, ConstantCouplingGivesAnalyticSteadyStateOffset) {
  // Steady state of eq. (10)-(11) with constant C and s -> 0: z = -c1 C, and
  // alpha (beta (g - y) - z) = 0, so y = g + c1 C / beta (in the DMP frame).
  DmpParams p;
  p.c1 = 0.2;  // larger than the paper's 0.03 so the offset is far above rounding
  const Vec2 start(8.0, 0.0), goal(5.0, 2.0);
  const Vec2 c(2.0, -3.0);
  Dmp2 d;
  ASSERT_EQ(d.Reset(p, start, goal), DmpStatus::kOk);
  for (int k = 0; k < 6000; ++k) ASSERT_EQ(d.Step(TestShape(d.NextMidPhase()), c), DmpStatus::kOk);
  const Vec2 expected_local = Vec2(d.scale(), 0.0) + p.c1 * c / p.beta_y;
  EXPECT_NEAR(d.local_position().x(), expected_local.x(), 1e-9);
  EXPECT_NEAR(d.local_position().y(), expected_local.y(), 1e-9);
  EXPECT_NEAR((d.position() - goal).norm(), (p.c1 * c / p.beta_y).norm(), 1e-9);
  EXPECT_LT(d.velocity().norm(), 1e-9);
}

TEST(Dmp, AccelerationLevelCouplingRespondsToChangeOnly) {
  // c2 acts on dC/dt: with c1 = 0 a constant C leaves no steady-state offset, but a step of C
  // deflects the path transiently.
  DmpParams p;
  p.c1 = 0.0;
  p.c2 = 0.5;
  const Vec2 start(8.0, 0.0), goal(5.0, 2.0);
  const auto free_path = Roll(p, start, goal, 3000, false);
  const auto coupled = Roll(p, start, goal, 3000, false, Vec2(0.0, 5.0));
  double max_dev = 0.0;
  for (std::size_t i = 0; i < free_path.size(); ++i) {
    max_dev = std::max(max_dev, (coupled[i] - free_path[i]).norm());
  }
  EXPECT_GT(max_dev, 1e-3);
  EXPECT_LT((coupled.back() - goal).norm(), 1e-9);
}

TEST(Dmp, SecondOrderConvergenceInStepSize) {
  const Vec2 start(8.0, 0.0), goal(5.0, 2.0);
  auto at = [&](double dt, double t) {
    DmpParams p;
    p.dt = dt;
    const int steps = static_cast<int>(std::lround(t / dt));
    return Roll(p, start, goal, steps, true).back();
  };
  const double t_end = 4.0;
  const Vec2 reference = at(1e-4, t_end);
  const double e1 = (at(0.02, t_end) - reference).norm();
  const double e2 = (at(0.01, t_end) - reference).norm();
  const double e3 = (at(0.005, t_end) - reference).norm();
  EXPECT_GT(e1 / e2, 3.5);
  EXPECT_LT(e1 / e2, 4.5);
  EXPECT_GT(e2 / e3, 3.5);
  EXPECT_LT(e2 / e3, 4.5);
  EXPECT_LT(e2, 1e-3);  // at 100 Hz the discretisation error stays below a millimetre
}

TEST(Dmp, TemporalScalingTracesTheSamePathSlower) {
  // tau = 16 at dt = 0.01 is the same discrete system as tau = 8 at dt = 0.005.
  DmpParams fast;
  fast.dt = 0.005;
  DmpParams slow;
  slow.tau = 16.0;
  const Vec2 start(8.0, 0.0), goal(5.0, 2.0);
  const auto a = Roll(fast, start, goal, 1600, true);
  const auto b = Roll(slow, start, goal, 1600, true);
  double worst = 0.0;
  for (std::size_t i = 0; i < a.size(); ++i) worst = std::max(worst, (a[i] - b[i]).norm());
  EXPECT_LT(worst, 1e-11);
}

TEST(Dmp, SetTauKeepsVelocityContinuous) {
  Dmp2 d;
  ASSERT_EQ(d.Reset(DmpParams{}, Vec2(8.0, 0.0), Vec2(5.0, 2.0)), DmpStatus::kOk);
  for (int k = 0; k < 200; ++k) d.Step(TestShape(d.NextMidPhase()), Vec2(0.0, 1.0));
  const Vec2 v = d.velocity(), p = d.position();
  ASSERT_EQ(d.SetTau(12.0), DmpStatus::kOk);
  EXPECT_LT((d.velocity() - v).norm(), 1e-12);
  EXPECT_LT((d.position() - p).norm(), 1e-12);
  EXPECT_EQ(d.SetTau(-1.0), DmpStatus::kInvalidParams);
  // Below kMinTau (which Reset refuses) but above dt: refused too (0.02 was taken).
  EXPECT_EQ(d.SetTau(0.02), DmpStatus::kInvalidParams);
  EXPECT_EQ(d.SetTau(DmpParams::kMinTau - 1e-9), DmpStatus::kInvalidParams);
  EXPECT_EQ(d.SetTau(std::nan("")), DmpStatus::kNotFinite);
  EXPECT_LT((d.velocity() - v).norm(), 1e-12);  // the refusals changed nothing
  EXPECT_EQ(d.params().tau, 12.0);
}

TEST(Dmp, GoalChangeWhileRunning) {
  const DmpParams p;
  const Vec2 start(8.0, 0.0), goal(5.0, 2.0), goal2(4.5, 3.0);
  // Changing the goal before the first step is the same as planning to it.
  Dmp2 a, b;
  ASSERT_EQ(a.Reset(p, start, goal), DmpStatus::kOk);
  ASSERT_EQ(a.SetGoal(goal2), DmpStatus::kOk);
  ASSERT_EQ(b.Reset(p, start, goal2), DmpStatus::kOk);
  for (int k = 0; k < 800; ++k) {
    a.Step(TestShape(a.NextMidPhase()), Vec2::Zero());
    b.Step(TestShape(b.NextMidPhase()), Vec2::Zero());
  }
  EXPECT_LT((a.position() - b.position()).norm(), 1e-12);
  // Mid-run: position and velocity are continuous and the new goal is reached.
  Dmp2 d;
  ASSERT_EQ(d.Reset(p, start, goal), DmpStatus::kOk);
  for (int k = 0; k < 300; ++k) d.Step(TestShape(d.NextMidPhase()), Vec2::Zero());
  const Vec2 pos = d.position(), vel = d.velocity();
  ASSERT_EQ(d.SetGoal(goal2), DmpStatus::kOk);
  EXPECT_LT((d.position() - pos).norm(), 1e-12);
  EXPECT_LT((d.velocity() - vel).norm(), 1e-12);
  for (int k = 0; k < 2500; ++k) d.Step(TestShape(d.NextMidPhase()), Vec2::Zero());
  EXPECT_LT((d.position() - goal2).norm(), 1e-4);
}

// A goal change under a coupling term (the planner couples every step): without shaping the
// DMP is, in world coordinates, the linear ODE tau p' = z + c1 C, tau z' = alpha beta (g - p) -
// alpha z + c2 dC/dt toward the current goal, whatever its frame; C is given in the world and
// passed in the DMP's frame, dC/dt is the DMP's filtered difference (computed here in the
// world). Integrated by RK4 at dt / 20, the goal switching at step 300, the DMP must follow it
// to 1e-9 m: SetGoal must carry the last C and its filtered rate into the new frame (leaving
// either in the old frame failed no test).
TEST(Dmp, GoalChangeUnderCouplingFollowsTheWorldOde) {
  DmpParams p;
  p.c1 = 3.0;
  p.c2 = 0.5;
  p.coupling_rate_filter = 0.1;
  const Vec2 start(8.0, 0.0), goal(5.0, 2.0), goal2(4.5, 3.5);
  Dmp2 d;
  ASSERT_EQ(d.Reset(p, start, goal), DmpStatus::kOk);
  const auto coupling = [](int k) { return Vec2(0.3 * std::sin(0.02 * k), 0.2 + 0.001 * k); };
  const double kk = p.alpha_y * p.beta_y, blend = p.dt / (p.coupling_rate_filter + p.dt);
  Vec2 y = Vec2::Zero(), z = Vec2::Zero(), c_prev = Vec2::Zero(), rate = Vec2::Zero();
  Vec2 g = goal - start;
  double worst = 0.0;
  for (int k = 1; k <= 600; ++k) {
    if (k == 301) {
      ASSERT_EQ(d.SetGoal(goal2), DmpStatus::kOk);
      g = goal2 - start;
    }
    const Vec2 c = coupling(k);
    ASSERT_EQ(d.Step(Vec2::Zero(), d.frame().transpose() * c), DmpStatus::kOk);
    rate += blend * ((c - c_prev) / p.dt - rate);
    c_prev = c;
    const auto rhs = [&](const Vec2& yy, const Vec2& zz, Vec2* dy, Vec2* dz) {
      *dy = (zz + p.c1 * c) / p.tau;
      *dz = (kk * (g - yy) - p.alpha_y * zz + p.c2 * rate) / p.tau;
    };
    const double h = p.dt / 20.0;
    for (int i = 0; i < 20; ++i) {
      Vec2 k1, k1z, k2, k2z, k3, k3z, k4, k4z;
      rhs(y, z, &k1, &k1z);
      rhs(y + 0.5 * h * k1, z + 0.5 * h * k1z, &k2, &k2z);
      rhs(y + 0.5 * h * k2, z + 0.5 * h * k2z, &k3, &k3z);
      rhs(y + h * k3, z + h * k3z, &k4, &k4z);
      y += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
      z += h / 6.0 * (k1z + 2.0 * k2z + 2.0 * k3z + k4z);
    }
    worst = std::max(worst, (d.position() - start - y).norm());
  }
  EXPECT_LT(worst, 1e-9);
  EXPECT_GT((goal2 - goal).norm(), 1.0);  // the frames differ (by 11 degrees)
}

// tau / dt beyond int's range saturates (the cast was undefined: tau 3 s with dt 1e-9 s wrapped
// to -1294967296 steps, tau / dt = 2^32 to 0, and both passed the plan-size checks).
TEST(Dmp, NominalStepsSaturatesInsteadOfWrapping) {
  DmpParams p;
  EXPECT_EQ(p.NominalSteps(), 800);
  p.dt = 1e-9;
  for (double tau : {3.0, 4.294967296, 8.0, 1e300}) {
    p.tau = tau;
    EXPECT_EQ(p.NominalSteps(), std::numeric_limits<int>::max()) << tau;
  }
  p.tau = 8.0;
  p.dt = 8.0 / (4294967296.0 + 800.0);  // wrapped to 800 steps
  EXPECT_EQ(p.NominalSteps(), std::numeric_limits<int>::max());
  p.dt = 0.0;
  p.tau = 0.0;
  EXPECT_EQ(p.NominalSteps(), 0);  // NaN
  p.tau = 8.0;
  EXPECT_EQ(p.NominalSteps(), std::numeric_limits<int>::max());  // inf
}

TEST(Dmp, RejectsBadInputWithoutChangingState) {
  Dmp2 d;
  EXPECT_EQ(d.Reset(DmpParams{}, Vec2(5.0, 2.0), Vec2(5.0, 2.0)), DmpStatus::kDegenerateStartGoal);
  EXPECT_EQ(d.Reset(DmpParams{}, Vec2(std::nan(""), 2.0), Vec2(5.0, 2.0)), DmpStatus::kNotFinite);
  // Finite, but so far apart that the distance overflows (a rollout of NaN reported kOk).
  EXPECT_EQ(d.Reset(DmpParams{}, Vec2(1e300, 1e300), Vec2(5.0, 2.0)), DmpStatus::kNotFinite);
  EXPECT_EQ(d.Reset(DmpParams{}, Vec2(-1e300, 0.0), Vec2(1e300, 0.0)), DmpStatus::kNotFinite);
  DmpParams bad;
  bad.dt = -0.01;
  EXPECT_EQ(d.Reset(bad, Vec2(8.0, 0.0), Vec2(5.0, 2.0)), DmpStatus::kInvalidParams);
  std::string why;
  EXPECT_FALSE(bad.IsValid(&why));
  EXPECT_NE(why.find("dmp.dt"), std::string::npos) << why;
  // Negative coupling gains would push the tooth deeper into the excess force (eq. 10-11);
  // absurd ones (1e300) passed every check.
  for (double DmpParams::*gain : {&DmpParams::c1, &DmpParams::c2}) {
    for (const double bad_gain : {-1e-3, 1000.001, 1e300}) {
      DmpParams p;
      p.*gain = bad_gain;
      EXPECT_FALSE(p.IsValid(&why));
      EXPECT_EQ(why, gain == &DmpParams::c1 ? "dmp.c1: must be in [0, 1000]"
                                            : "dmp.c2: must be in [0, 1000]");
      EXPECT_EQ(d.Reset(p, Vec2(8.0, 0.0), Vec2(5.0, 2.0)), DmpStatus::kInvalidParams);
    }
    for (const double good_gain : {0.0, 1000.0}) {
      DmpParams p;
      p.*gain = good_gain;
      EXPECT_TRUE(p.IsValid(&why)) << why;
    }
  }

  ASSERT_EQ(d.Reset(DmpParams{}, Vec2(8.0, 0.0), Vec2(5.0, 2.0)), DmpStatus::kOk);
  d.Step(Vec2(1.0, 1.0), Vec2::Zero());
  const Vec2 before = d.position();
  const int steps = d.steps();
  EXPECT_EQ(d.Step(Vec2(std::nan(""), 0.0), Vec2::Zero()), DmpStatus::kNotFinite);
  EXPECT_EQ(d.Step(Vec2::Zero(), Vec2(0.0, INFINITY)), DmpStatus::kNotFinite);
  EXPECT_EQ(d.steps(), steps);
  EXPECT_EQ(d.position(), before);
  // Finite, but the state would overflow (it became inf with kOk): refused, unchanged.
  EXPECT_EQ(d.Step(Vec2(1.7e308, 0.0), Vec2::Zero()), DmpStatus::kNotFinite);
  EXPECT_EQ(d.steps(), steps);
  EXPECT_EQ(d.position(), before);
  EXPECT_TRUE(d.velocity().allFinite());
  EXPECT_EQ(d.SetGoal(Vec2(8.0, 0.0)), DmpStatus::kDegenerateStartGoal);
  EXPECT_EQ(d.SetGoal(Vec2(-1e308, 1e308)), DmpStatus::kNotFinite);
  EXPECT_EQ(d.position(), before);
}

TEST(Dmp, PhaseFollowsCanonicalSystem) {
  const DmpParams p;
  Dmp2 d;
  ASSERT_EQ(d.Reset(p, Vec2(8.0, 0.0), Vec2(5.0, 2.0)), DmpStatus::kOk);
  for (int k = 0; k < 800; ++k) d.Step(Vec2::Zero(), Vec2::Zero());
  EXPECT_NEAR(d.phase(), std::exp(-p.alpha_s * 8.0 / p.tau), 1e-13);
  EXPECT_NEAR(d.time(), 8.0, 1e-9);
}

TEST(Dmp, StepDoesNotAllocate) {
  Dmp2 d;
  ASSERT_EQ(d.Reset(DmpParams{}, Vec2(8.0, 0.0), Vec2(5.0, 2.0)), DmpStatus::kOk);
  testing::AllocationGuard guard;
  for (int k = 0; k < 800; ++k) {
    d.Step(TestShape(d.NextMidPhase()), Vec2(0.1, 0.2));
  }
  d.SetGoal(Vec2(4.0, 3.0));
  d.SetTau(9.0);
  d.Reset(DmpParams{}, Vec2(8.0, 0.0), Vec2(5.0, 2.0));
  EXPECT_EQ(guard.allocations(), 0u);
}

TEST(Dmp, ModulationTermIsNormalToTheSlopeAndOnlyForExcessForce) {
  Dmp2 d;
  ASSERT_EQ(d.Reset(DmpParams{}, Vec2(8.0, 0.0), Vec2(5.0, 2.0)), DmpStatus::kOk);
  const double slope = 0.35;
  const Vec2 n = TerrainNormal(slope);
  EXPECT_EQ(ModulationTerm(0.9, 1.0, d.frame(), n), Vec2::Zero());
  EXPECT_EQ(ModulationTerm(1.0, 1.0, d.frame(), n), Vec2::Zero());
  const Vec2 c = ModulationTerm(1.6, 1.0, d.frame(), n);
  // Eq. (13) in the DMP frame, written with the frame's angle as the paper does.
  const double a = d.frame_angle() - slope;
  EXPECT_NEAR(c.x(), 0.6 * std::sin(a), 1e-12);
  EXPECT_NEAR(c.y(), 0.6 * std::cos(a), 1e-12);
  const Vec2 world = d.frame() * c;
  EXPECT_NEAR(world.x(), -0.6 * std::sin(slope), 1e-12);
  EXPECT_NEAR(world.y(), 0.6 * std::cos(slope), 1e-12);
  // Perpendicular to the ground line (cos slope, sin slope) and pointing up.
  EXPECT_NEAR(world.dot(Vec2(std::cos(slope), std::sin(slope))), 0.0, 1e-12);
  EXPECT_GT(world.y(), 0.0);
}

TEST(Dmp, ModulationDirectionBisectsTheNormalAndTheForce) {
  const Vec2 n = TerrainNormal(0.0);  // straight up
  const Vec2 back(-3.0e5, 0.0);       // the ground pushes the bucket back (-x)
  EXPECT_EQ(ModulationDirection(n, back, 0.0), n);
  EXPECT_NEAR((ModulationDirection(n, back, 1.0) - Vec2(-1.0, 0.0)).norm(), 0.0, 1e-15);
  // Equal weights on two perpendicular unit vectors: 45 deg between them, unit length.
  const Vec2 half = ModulationDirection(n, back, 0.5);
  EXPECT_NEAR(half.x(), -std::sqrt(0.5), 1e-15);
  EXPECT_NEAR(half.y(), std::sqrt(0.5), 1e-15);
  // No force, a non-finite force, or a force straight against the normal: the normal.
  EXPECT_EQ(ModulationDirection(n, Vec2::Zero(), 0.5), n);
  EXPECT_EQ(ModulationDirection(n, Vec2(std::nan(""), 1.0), 0.5), n);
  EXPECT_EQ(ModulationDirection(n, Vec2(0.0, -2.0), 0.5), n);
}

TEST(Dmp, RecoveryTermMovesThePositionBackAtOffsetOverTheTimeConstant) {
  Dmp2 d;
  DmpParams p;
  p.c1 = 3.0;
  ASSERT_EQ(d.Reset(p, Vec2(8.0, 0.0), Vec2(5.0, 2.0)), DmpStatus::kOk);
  const Vec2 offset(0.05, 0.12);
  const Vec2 c = RecoveryTerm(offset, d.frame(), p, 0.5);
  // Eq. (11): the coupling's share of dy/dt is c1 C / tau (DMP frame); in frame O it must be
  // -offset / 0.5 s.
  EXPECT_LT((d.frame() * (p.c1 * c / p.tau) + offset / 0.5).norm(), 1e-14);
  EXPECT_EQ(RecoveryTerm(offset, d.frame(), p, 0.0), Vec2::Zero());
  p.c1 = 0.0;
  EXPECT_EQ(RecoveryTerm(offset, d.frame(), p, 0.5), Vec2::Zero());
}

TEST(Dmp, RecoveryPullsADisplacedDmpBackLikeTheLinearOde) {
  // Two DMPs with the same shape and goal; b is pushed off by a constant C for 0.5 s, then
  // pulled back with RecoveryTerm (held over each step, as the planner applies it). Their
  // difference (e, e_z) obeys, per axis, tau e' = e_z + c1 C, tau e_z' = -alpha beta e - alpha
  // e_z (c2 = 0): integrated here with RK4 at dt / 20, independent of Dmp2's exact
  // discretisation.
  DmpParams p;
  p.c1 = 3.0;
  p.c2 = 0.0;
  const double time_constant = 0.5;
  Dmp2 a, b;
  ASSERT_EQ(a.Reset(p, Vec2(8.0, 0.0), Vec2(5.0, 2.0)), DmpStatus::kOk);
  ASSERT_EQ(b.Reset(p, Vec2(8.0, 0.0), Vec2(5.0, 2.0)), DmpStatus::kOk);
  const Vec2 push(0.0, 0.4);
  for (int k = 0; k < 50; ++k) {
    a.Step(TestShape(a.NextMidPhase()), Vec2::Zero());
    b.Step(TestShape(b.NextMidPhase()), push);
  }
  Vec2 e = b.local_position() - a.local_position();
  Vec2 ez = p.tau * (b.local_velocity() - a.local_velocity()) - p.c1 * push;
  const double e0 = e.norm();
  ASSERT_GT(e0, 0.01);
  const auto rhs = [&p](const Vec2& y, const Vec2& yz, const Vec2& c, Vec2* dy, Vec2* dyz) {
    *dy = (yz + p.c1 * c) / p.tau;
    *dyz = (-p.alpha_y * p.beta_y * y - p.alpha_y * yz) / p.tau;
  };
  for (int k = 0; k < 150; ++k) {
    const Vec2 offset = b.position() - a.position();
    const Vec2 c = RecoveryTerm(offset, b.frame(), p, time_constant);
    a.Step(TestShape(a.NextMidPhase()), Vec2::Zero());
    b.Step(TestShape(b.NextMidPhase()), c);
    const double h = p.dt / 20.0;
    for (int i = 0; i < 20; ++i) {
      Vec2 k1, k1z, k2, k2z, k3, k3z, k4, k4z;
      rhs(e, ez, c, &k1, &k1z);
      rhs(e + 0.5 * h * k1, ez + 0.5 * h * k1z, c, &k2, &k2z);
      rhs(e + 0.5 * h * k2, ez + 0.5 * h * k2z, c, &k3, &k3z);
      rhs(e + h * k3, ez + h * k3z, c, &k4, &k4z);
      e += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
      ez += h / 6.0 * (k1z + 2.0 * k2z + 2.0 * k3z + k4z);
    }
    ASSERT_LT((b.local_position() - a.local_position() - e).norm(), 1e-6 * e0) << k;
  }
  // 1.5 s = 3 time constants later the displacement is a small fraction of what it was.
  EXPECT_LT((b.position() - a.position()).norm(), 0.1 * e0);
}

TEST(Dmp, TrackingReliefTermTakesOutTheLeadAlongThePushOnly) {
  Dmp2 d;
  DmpParams p;
  p.c1 = 3.0;
  ASSERT_EQ(d.Reset(p, Vec2(8.0, 0.0), Vec2(5.0, 2.0)), DmpStatus::kOk);
  // The ground pushes the bucket back and up; the tooth pushes the other way, push = (3, -1) /
  // sqrt(10). The target is 0.2 m ahead and 0.13 m below the tooth: lead = (0.6 + 0.13) /
  // sqrt(10) along the push.
  const Vec2 f_ext(-3.0e5, 1.0e5), tooth(6.0, 1.0), target(6.2, 0.87);
  const Vec2 push = Vec2(3.0, -1.0) / std::sqrt(10.0);
  const double lead = 0.73 / std::sqrt(10.0);
  const Vec2 c = TrackingReliefTerm(target, tooth, f_ext, d.frame(), p, 0.05);
  // Eq. (11): the coupling's share of dy/dt is c1 C / tau (DMP frame); in frame O it must be
  // -lead push / 0.05 s, nothing across the push.
  const Vec2 rate = d.frame() * (p.c1 * c / p.tau);
  EXPECT_LT((rate + lead * push / 0.05).norm(), 1e-13);
  EXPECT_NEAR(rate.dot(Vec2(push.y(), -push.x())), 0.0, 1e-13);
  // A target behind the tooth (no lead), no force, a NaN force or no time constant: zero.
  EXPECT_EQ(TrackingReliefTerm(tooth - 0.1 * push, tooth, f_ext, d.frame(), p, 0.05), Vec2::Zero());
  EXPECT_EQ(TrackingReliefTerm(target, tooth, Vec2::Zero(), d.frame(), p, 0.05), Vec2::Zero());
  EXPECT_EQ(TrackingReliefTerm(target, tooth, Vec2(std::nan(""), 1.0), d.frame(), p, 0.05),
            Vec2::Zero());
  EXPECT_EQ(TrackingReliefTerm(target, tooth, f_ext, d.frame(), p, 0.0), Vec2::Zero());
}

TEST(Dmp, Expm2MatchesSeries) {
  for (const Mat2& m : {Mat2((Mat2() << 0.1, 0.3, -0.7, -0.2).finished()),
                        Mat2((Mat2() << 0.0, 0.01, -0.0625, -0.05).finished()),
                        Mat2((Mat2() << 1.0, 2.0, 0.5, -1.0).finished())}) {
    Mat2 sum = Mat2::Identity(), term = Mat2::Identity();
    for (int k = 1; k < 40; ++k) {
      term = term * m / static_cast<double>(k);
      sum += term;
    }
    EXPECT_LT((Expm2(m) - sum).norm(), 1e-14);
  }
}

}  // namespace
}  // namespace xcv
