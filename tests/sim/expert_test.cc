// The scripted expert: reachable plans on the shipped machine for the training terrains, the
// cut depth it aims for, and the force plateau its easing-off produces against a simple
// depth-proportional resistance (an analytic stand-in for the soil, so the test isolates the
// operator's feedback).
#include "xcv/sim/expert.h"
#include "xcv/types.h"

#include <cmath>
#include <string>

#include <gtest/gtest.h>

#include "support/shipped_machine.h"

namespace xcv::sim {
namespace {

constexpr double kDeg = kPi / 180.0;

const MachineConfig& Machine() { return testing::ShippedMachine(); }

Terrain MakeTerrain(double slope_deg, double pit) {
  TerrainSpec spec;
  spec.slope = slope_deg * kDeg;
  spec.pit_depth = pit;
  Terrain t;
  EXPECT_TRUE(Terrain::Make(spec, &t).ok());
  return t;
}

TEST(Expert, PlansAreReachableAndDigToTheIntendedDepth) {
  const Kinematics kin(Machine());
  for (double slope : {0.0, 20.0, 28.0}) {
    for (double pit : {0.3, 0.8}) {
      // Seed 0 here: an operator without scatter, who digs to the intended depth exactly.
      for (std::uint64_t seed : {0u, 1u, 2u, 3u}) {
        const Terrain terrain = MakeTerrain(slope, pit);
        ExpertParams p;
        p.seed = seed;
        if (seed == 0) p.scatter = 0.0;
        ExpertOperator op(kin, p);
        const Status st = op.Begin(terrain, slope * kDeg, pit);
        ASSERT_TRUE(st.ok()) << st.ToString();
        double deepest = 0.0;
        int unreachable = 0;
        ExpertCommand c;
        double t = 0.0;
        for (; !c.done && t < 30.0; t += 0.01) {
          c = op.Step(t, 0.0, 0.01);
          unreachable += c.ik == IkStatus::kOk ? 0 : 1;
          // The command sent to the machine reaches the plan's pose (forward kinematics of the
          // joint targets, not the pose the expert meant).
          const Vec3 commanded = kin.Forward(c.theta_target);
          ASSERT_LT((commanded.head<2>() - c.pose_target.head<2>()).norm(), 1e-9) << t;
          ASSERT_NEAR(WrapAngle(commanded.z() - c.pose_target.z()), 0.0, 1e-9) << t;
          const Vec2 tip = c.pose_target.head<2>();
          deepest = std::max(deepest, terrain.Height(tip.x()) - tip.y());
        }
        EXPECT_TRUE(c.done);
        EXPECT_NEAR(t, op.duration(), 0.02);
        EXPECT_EQ(unreachable, 0) << "slope " << slope << " pit " << pit << " seed " << seed;
        const double intended = (p.dig_depth + p.depth_per_pit * pit);
        if (seed == 0) {
          EXPECT_NEAR(deepest, intended, 1e-9);
        } else {  // the depth's scatter is 5 % (1 sigma)
          EXPECT_GT(deepest, 0.75 * intended);
          EXPECT_LT(deepest, 1.25 * intended);
        }
        EXPECT_LT((c.pose_target.head<2>() - p.pre_swing).norm(), 1e-9);
        EXPECT_NEAR(c.swing_angle, p.swing_angle, 1e-12);
      }
    }
  }
}

TEST(Expert, EasesOffToAPlateauAtThePreferredForce) {
  const Kinematics kin(Machine());
  const Terrain terrain = MakeTerrain(0.0, 0.5);
  ExpertParams p;
  p.scatter = 0.0;
  p.start_scatter = 0.0;
  ExpertOperator op(kin, p);
  ASSERT_TRUE(op.Begin(terrain, 0.0, 0.5).ok());
  // Resistance proportional to the depth below the surface: 1.5 MN/m, so the planned depth
  // (about 0.5 m) would give about 7.5e5 N, five times the preferred level.
  const double k = 1.5e6;
  double force = 0.0, peak = 0.0, time_near_level = 0.0, max_offset = 0.0;
  for (double t = 0.0; t < op.duration(); t += 0.01) {
    const ExpertCommand c = op.Step(t, force, 0.01);
    const Vec2 tip = c.pose_target.head<2>();
    force = k * std::max(0.0, terrain.Height(tip.x()) - tip.y());
    peak = std::max(peak, force);
    max_offset = std::max(max_offset, op.depth_offset());
    if (std::abs(force - op.preferred_force()) < 0.15 * op.preferred_force())
      time_near_level += 0.01;
  }
  EXPECT_LT(peak, 1.3 * op.preferred_force());  // without easing it would reach ~5x
  EXPECT_GT(time_near_level, 1.5);              // a plateau, not a spike
  EXPECT_GT(max_offset, 0.2);  // it dug much shallower than planned to hold the level
}

TEST(Expert, OperatorsDifferBySeedButRepeatExactly) {
  const Kinematics kin(Machine());
  const Terrain terrain = MakeTerrain(20.0, 0.5);
  ExpertParams a, b;
  a.seed = 1;
  b.seed = 2;
  ExpertOperator op1(kin, a), op2(kin, b), op3(kin, a);
  ASSERT_TRUE(op1.Begin(terrain, 20 * kDeg, 0.5).ok());
  ASSERT_TRUE(op2.Begin(terrain, 20 * kDeg, 0.5).ok());
  ASSERT_TRUE(op3.Begin(terrain, 20 * kDeg, 0.5).ok());
  EXPECT_NE(op1.start_point(), op2.start_point());
  EXPECT_EQ(op1.start_point(), op3.start_point());
  EXPECT_LT((op1.start_point() - op2.start_point()).norm(), 1.0);
}

TEST(Expert, RejectsBadParams) {
  const Kinematics kin(Machine());
  const Terrain terrain = MakeTerrain(0.0, 0.5);
  ExpertParams p;
  p.dig_depth = -0.1;
  ExpertOperator op(kin, p);
  const Status st = op.Begin(terrain, 0.0, 0.5);
  EXPECT_FALSE(st.ok());
  EXPECT_NE(st.message().find("expert.dig_depth"), std::string::npos) << st.message();
}

}  // namespace
}  // namespace xcv::sim
