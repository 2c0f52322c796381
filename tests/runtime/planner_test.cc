// The on-board planner (xcv/planner.h): the nominal plan it previews is what it then commands
// without modulation; excess force bends the path along the terrain normal; the state machine,
// its reason codes and the allocation-free step. Sensor inputs are constructed from the model's
// own dynamics: static holding pressures plus a chosen external force at the tooth.
#include "xcv/planner.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <functional>
#include <limits>
#include <memory>
#include <random>
#include <utility>
#include <vector>

#include <Eigen/LU>
#include <gtest/gtest.h>

#include "xcv/dig_task.h"
#include "xcv/dynamics.h"
#include "xcv/sim/lidar.h"
#include "xcv/sim/terrain.h"
#include "xcv/types.h"

#include "support/alloc_guard.h"

namespace xcv {
namespace {

const char* kModel = XCV_SOURCE_DIR "/models/example.json";

const Model& ExampleModel() {
  static const Model m = [] {
    Model out;
    const Status s = ReadModel(kModel, &out);
    EXPECT_TRUE(s.ok()) << s.ToString();
    // A threshold of 50 kN keeps the forces of the tests within what the cylinders can hold
    // at the start pose (3 x 150 kN would need more than the relief pressure).
    out.trajectory.force_threshold.coefficients << 5.0e4, 0.0, 0.0;
    out.trajectory.force_threshold.min = 1.0e4;
    return out;
  }();
  return m;
}

// One revolution of the default LiDAR over `terrain`.
TerrainPoints ScanOf(const sim::Terrain& terrain) {
  sim::Lidar lidar;
  EXPECT_TRUE(sim::Lidar::Make(sim::LidarSpec{}, &lidar).ok());
  sim::LidarScan scan;
  lidar.Scan(terrain, 0, &scan);
  return TerrainPoints(scan.points);
}

const TerrainPoints& FlatScan() {
  static const TerrainPoints points = [] {
    sim::TerrainSpec ts;
    ts.pit_depth = 0.5;
    sim::Terrain terrain;
    EXPECT_TRUE(sim::Terrain::Make(ts, &terrain).ok());
    return ScanOf(terrain);
  }();
  return points;
}

// Pressures that hold the front at rest at `theta` against gravity while the soil pushes on the
// tooth with the wrench `f` (Fx [N], Fy [N], M [N m]): tau_u = g(theta) - J^T f.
PlannerInput Sensors(const Model& m, double time, const Vec3& theta, const Vec3& f) {
  const Kinematics kin(m.machine);
  const Dynamics dyn(m.dynamics);
  const Vec3 tau = dyn.Gravity(theta) - kin.Jacobian(theta).transpose() * f;
  Mat3 b;
  for (int i = 0; i < 3; ++i) b.col(i) = kin.JointTorquesFromCylinderForces(theta, Vec3::Unit(i));
  const Vec3 force = b.inverse() * tau;
  const CylinderSpec* cyl[3] = {&m.machine.boom_cylinder, &m.machine.arm_cylinder,
                                &m.machine.bucket_cylinder};
  PlannerInput in;
  in.time = time;
  in.theta = theta;
  for (int i = 0; i < 3; ++i) {
    if (force(i) >= 0.0) {
      in.pressure[static_cast<std::size_t>(2 * i)] = force(i) / cyl[i]->HeadArea();
    } else {
      in.pressure[static_cast<std::size_t>(2 * i + 1)] = -force(i) / cyl[i]->RodArea();
    }
  }
  return in;
}

class PlannerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const Status s = planner_.Init(ExampleModel());
    ASSERT_TRUE(s.ok()) << s.ToString();
  }
  // Begin at the start pose at rest with no soil force.
  PlannerState Begin(int modulation) {
    planner_.Reset();
    PlannerInput now = Sensors(ExampleModel(), 0.0, Vec3(0.3, -1.5, -3.0), Vec3::Zero());
    const PlannerState st = planner_.Begin(FlatScan(), now, modulation);
    pose_ = planner_.start_pose();
    return st;
  }
  // One step at time k * 10 ms at the start pose with soil wrench f.
  const PlannerOutput& StepWith(int k, const Vec3& f) {
    return planner_.Step(Sensors(ExampleModel(), 0.01 * k, pose_, f));
  }
  // Init with `model` (c1 = 3, c2 = 0), Begin, then a force ramp from 0 to 1.5 x threshold over
  // 1.5 s (+x) until C becomes non-zero; check(k, out) sees every step. Returns that step (0:
  // none within the ramp).
  template <class Check>
  int RampUntilModulated(Model model, Check check) {
    model.trajectory.dmp.c1 = 3.0;
    model.trajectory.dmp.c2 = 0.0;
    EXPECT_TRUE(planner_.Init(model).ok());
    EXPECT_EQ(Begin(1), PlannerState::kDigging);
    const double fth = planner_.output().f_threshold * kForceScale;
    for (int k = 1; k <= 150; ++k) {
      const PlannerOutput& out = StepWith(k, Vec3(1.5 * fth * k / 150.0, 0.0, 0.0));
      EXPECT_EQ(out.state, PlannerState::kDigging) << PlannerReasonName(out.reason);
      check(k, out);
      if (out.coupling.norm() > 0.0) return k;
    }
    return 0;
  }
  Planner planner_;
  Vec3 pose_ = Vec3::Zero();
};

TEST_F(PlannerTest, BeginPlansFromTheScan) {
  ASSERT_EQ(Begin(0), PlannerState::kDigging) << PlannerReasonName(planner_.output().reason);
  const TrajectoryModel& tm = ExampleModel().trajectory;
  EXPECT_NEAR(planner_.task().slope, 0.0, 2.0 * kPi / 180.0);
  EXPECT_GT(planner_.task().depth, 0.3);
  // p0(T), put on the scanned surface.
  const Vec2 p0 = tm.start_model.Predict(planner_.task());
  EXPECT_EQ(planner_.start().x(), p0.x());
  EXPECT_EQ(planner_.start().y(), planner_.profile()->Height(p0.x()));
  EXPECT_EQ(planner_.nominal()->steps, tm.dmp.NominalSteps());
  // The start pose puts the tooth on the start point.
  const Vec3 q = planner_.kinematics()->Forward(planner_.start_pose());
  EXPECT_LT((q.head<2>() - planner_.start()).norm(), 1e-9);
  // F_th of the scan's task, written out: max(min, c0 + c_slope slope + c_depth depth) [N], in
  // the planner's units of 1e5 N.
  const ForceThresholdModel& ft = tm.force_threshold;
  const double f = ft.coefficients(0) + ft.coefficients(1) * planner_.task().slope +
                   ft.coefficients(2) * planner_.task().depth;
  EXPECT_NEAR(planner_.output().f_threshold, std::max(ft.min, f) / kForceScale, 1e-12);
}

TEST_F(PlannerTest, WithoutModulationItCommandsTheNominalPlan) {
  ASSERT_EQ(Begin(0), PlannerState::kDigging);
  const NominalPlan& plan = *planner_.nominal();
  const Vec3 big_force(0.7e5, 0.2e5, 0.0);  // above the threshold, below retreat
  int k = 1;
  Vec3 last = planner_.output().theta_target;
  for (; k <= plan.steps; ++k) {
    const PlannerOutput& out = StepWith(k, big_force);
    ASSERT_NE(out.state, PlannerState::kFault) << PlannerReasonName(out.reason) << " at " << k;
    ASSERT_LT((out.tip_target - plan.position[static_cast<std::size_t>(k)]).norm(), 1e-9) << k;
    // The rate feed-forward is the target's change per step while digging, zero once done.
    const Vec3 rate =
        out.state == PlannerState::kDone ? Vec3::Zero() : Vec3((out.theta_target - last) / 0.01);
    ASSERT_LT((out.theta_d_target - rate).norm(), 1e-9) << k;
    last = out.theta_target;
    // The joint target reaches the tooth target.
    const Vec3 q = planner_.kinematics()->Forward(out.theta_target);
    ASSERT_LT((q.head<2>() - out.tip_target).norm(), 1e-9) << k;
    if (out.state == PlannerState::kDone) break;
  }
  EXPECT_EQ(k, plan.steps);
  EXPECT_EQ(planner_.state(), PlannerState::kDone);
  // Done holds and keeps observing: the force taken away and applied again after the dig shows
  // in f_xcv (the observer's first-order response, 1 s each way).
  const Vec3 held = planner_.output().theta_target;
  const PlannerOutput& after = StepWith(k + 1, Vec3::Zero());
  EXPECT_EQ(after.state, PlannerState::kDone);
  EXPECT_EQ(after.theta_target, held);
  const double f = big_force.head<2>().norm() / kForceScale;
  int j = k + 2;
  for (const int end = j + 100; j < end; ++j) StepWith(j, Vec3::Zero());
  EXPECT_LT(planner_.output().f_xcv, 0.1 * f);
  for (const int end = j + 100; j < end; ++j) StepWith(j, big_force);
  EXPECT_GT(planner_.output().f_xcv, 0.9 * f);
  EXPECT_EQ(planner_.state(), PlannerState::kDone);
  EXPECT_EQ(planner_.output().theta_target, held);
  // A new dig may begin.
  EXPECT_EQ(Begin(0), PlannerState::kDigging);
}

// The nominal plan's velocity and phase (the planner's first bucket heading reads velocity[20])
// against independent values: central differences of its positions, and the canonical system's
// closed form s(t) = exp(-alpha_s t / tau) (eq. 1).
TEST_F(PlannerTest, NominalPlanVelocityAndPhaseAreConsistent) {
  ASSERT_EQ(Begin(0), PlannerState::kDigging);
  const NominalPlan& plan = *planner_.nominal();
  const DmpParams& dmp = ExampleModel().trajectory.dmp;
  ASSERT_EQ(plan.steps, dmp.NominalSteps());
  EXPECT_EQ(plan.velocity[0], Vec2::Zero());  // at rest
  double peak = 0.0, worst = 0.0;
  for (int k = 1; k < plan.steps; ++k) {
    const auto i = static_cast<std::size_t>(k);
    const Vec2 central = (plan.position[i + 1] - plan.position[i - 1]) / (2.0 * dmp.dt);
    worst = std::max(worst, (central - plan.velocity[i]).norm());
    peak = std::max(peak, plan.velocity[i].norm());
    EXPECT_NEAR(plan.phase[i], std::exp(-dmp.alpha_s * k * dmp.dt / dmp.tau), 1e-12) << k;
  }
  EXPECT_GT(peak, 0.1);           // it moves [m/s]
  EXPECT_LT(worst, 1e-3 * peak);  // measured 7.7e-5 x peak: second-order differences
}

TEST_F(PlannerTest, ExcessForceMakesTheDigShallower) {
  // The paper's c1 = 0.03 moves the tooth by 0.7 mm in 3 s at 30 % excess force here (C enters
  // as tau dy/dt = z + c1 C with tau = 8 s); a gain of 3 makes the effect visible, and the
  // effect is linear in c1.
  Model model = ExampleModel();
  model.trajectory.dmp.c1 = 3.0;
  model.trajectory.dmp.c2 = 0.0;
  ASSERT_TRUE(planner_.Init(model).ok());
  ASSERT_EQ(Begin(1), PlannerState::kDigging);
  const NominalPlan& plan = *planner_.nominal();
  const double fth = planner_.output().f_threshold * kForceScale;
  const Vec3 force(1.3 * fth, 0.0, 0.0);  // 1.3 x threshold, resisting the drag
  const Vec2 normal(-std::sin(planner_.task().slope), std::cos(planner_.task().slope));
  double lift = 0.0;
  for (int k = 1; k <= 300; ++k) {
    const PlannerOutput& out = StepWith(k, force);
    ASSERT_EQ(out.state, PlannerState::kDigging) << PlannerReasonName(out.reason);
    // Once the observer has converged the observed force is what was applied.
    if (k == 300) {
      EXPECT_NEAR(out.f_xcv * kForceScale, 1.3 * fth, 0.02 * fth);
    }
    lift = (out.tip_target - plan.position[static_cast<std::size_t>(k)]).dot(normal);
  }
  EXPECT_GT(lift, 0.03);  // raised along the terrain normal by the modulation
  // Below the threshold nothing changes: a second dig with 0.8 x threshold follows the plan.
  ASSERT_EQ(Begin(1), PlannerState::kDigging);
  for (int k = 1; k <= 300; ++k) {
    const PlannerOutput& out = StepWith(k, Vec3(0.8 * fth, 0.0, 0.0));
    ASSERT_LT((out.tip_target - plan.position[static_cast<std::size_t>(k)]).norm(), 1e-9) << k;
  }
}

TEST_F(PlannerTest, ForceBlendTurnsTheModulationTowardTheObservedForce) {
  // Excess force pushing back toward the machine and up (150 deg): with planner.force_blend b
  // the dig bends along unit((1 - b) n + b f_hat) (n the slope's upward normal, f_hat the
  // applied force's direction). Both DMP axes have the same linear dynamics, so a C of fixed
  // direction moves the target off the plan along that direction.
  Model model = ExampleModel();
  model.trajectory.dmp.c1 = 3.0;
  model.trajectory.dmp.c2 = 0.0;
  const double angle = 150.0 * kPi / 180.0;
  const Vec2 f_hat(std::cos(angle), std::sin(angle));
  for (double blend : {0.0, 0.5, 1.0}) {
    SCOPED_TRACE(blend);
    model.planner.force_blend = blend;
    ASSERT_TRUE(planner_.Init(model).ok());
    ASSERT_EQ(Begin(1), PlannerState::kDigging);
    const NominalPlan& plan = *planner_.nominal();
    const double fth = planner_.output().f_threshold * kForceScale;
    const Vec2 force = 1.3 * fth * f_hat;
    Vec2 offset = Vec2::Zero();
    for (int k = 1; k <= 300; ++k) {
      const PlannerOutput& out = StepWith(k, Vec3(force.x(), force.y(), 0.0));
      ASSERT_EQ(out.state, PlannerState::kDigging) << PlannerReasonName(out.reason);
      offset = out.tip_target - plan.position[static_cast<std::size_t>(k)];
    }
    const Vec2 normal(-std::sin(planner_.task().slope), std::cos(planner_.task().slope));
    const Vec2 expected = ((1.0 - blend) * normal + blend * f_hat).normalized();
    EXPECT_GT(offset.norm(), 0.03);
    EXPECT_GT(offset.normalized().dot(expected), std::cos(2.0 * kPi / 180.0))
        << offset.transpose() << " vs " << expected.transpose();
  }
}

TEST_F(PlannerTest, RecoveryReturnsTheDigToItsPlanAfterTheForceFalls) {
  // 0.5 s at 1.3 x threshold lifts the dig off its plan; then no force. Without the recovery
  // only the DMP's own spring-damper brings the lift back (eq. 11 integrates C into the
  // position); with planner.recovery_time 0.5 s the target also moves back toward the nominal
  // plan at the same step at lift / 0.5 s, so 0.5 s later the lift is a fraction of the
  // spring's alone. Between recovery_band and the onset neither acts. For a task more than 2 deg
  // outside the trained slopes the plan is an extrapolation and the recovery stays off.
  Model model = ExampleModel();
  model.trajectory.dmp.c1 = 3.0;
  model.trajectory.dmp.c2 = 0.0;
  model.planner.force_lead = 0.0;
  double lift_at_release[3] = {0.0, 0.0, 0.0}, lift_after[3] = {0.0, 0.0, 0.0};
  double lift_half[3] = {0.0, 0.0, 0.0};
  for (int recover = 0; recover < 3; ++recover) {
    model.planner.recovery_time = recover >= 1 ? 0.5 : 0.0;
    if (recover == 2) {  // trained on 10-12 deg only; the flat scan is about 10 deg below
      model.trajectory.task_range.slope_min = 10.0 * kPi / 180.0;
      model.trajectory.task_range.slope_max = 12.0 * kPi / 180.0;
    }
    ASSERT_TRUE(planner_.Init(model).ok());
    ASSERT_EQ(Begin(1), PlannerState::kDigging);
    if (recover == 2) {
      ASSERT_FALSE(planner_.task_in_range());
    }
    const NominalPlan& plan = *planner_.nominal();
    const double fth = planner_.output().f_threshold * kForceScale;
    for (int k = 1; k <= 250; ++k) {
      const double f = k <= 50 ? 1.3 * fth : 0.0;
      const PlannerOutput& out = StepWith(k, Vec3(f, 0.0, 0.0));
      ASSERT_EQ(out.state, PlannerState::kDigging) << PlannerReasonName(out.reason);
      const double lift = (out.tip_target - plan.position[static_cast<std::size_t>(k)]).norm();
      if (k == 80) lift_at_release[recover] = lift;  // the observer has let go (5 Hz)
      if (k == 130) lift_half[recover] = lift;
      if (k == 250) lift_after[recover] = lift;
      if (out.f_modulation >= model.planner.recovery_band * out.f_threshold &&
          out.f_modulation <= model.planner.modulation_onset * out.f_threshold) {
        EXPECT_EQ(out.coupling, Vec2::Zero()) << k;
      }
    }
  }
  std::printf("planner: lift 0.3 / 0.8 / 2 s after the force %.4f / %.4f / %.4f m without "
              "the recovery, %.4f / %.4f / %.4f m with it\n",
              lift_at_release[0], lift_half[0], lift_after[0], lift_at_release[1], lift_half[1],
              lift_after[1]);
  ASSERT_GT(lift_at_release[0], 0.01);
  EXPECT_LT(lift_half[1], 0.5 * lift_half[0]);
  EXPECT_LT(lift_after[1], 0.2 * lift_after[0]);
  EXPECT_EQ(lift_half[2], lift_half[0]);
  EXPECT_EQ(lift_after[2], lift_after[0]);
}

TEST_F(PlannerTest, TrackingReliefKeepsTheTargetAtAStalledTooth) {
  // The tooth stays at the start pose (stalled) while the soil pushes it back (+x) at 1.3 x the
  // threshold; the plan drags toward the machine (-x) and runs away from it. With
  // planner.tracking_relief T the target's lead on the tooth along the push (-x) is taken out
  // at lead / T: it stays near the plan's speed x T where without the relief it grows with the
  // plan. Both DMP axes have the same linear dynamics, so the relief moves the target along the
  // push only: the height is the same as without it. Below the onset nothing acts.
  Model model = ExampleModel();
  model.trajectory.dmp.c1 = 3.0;
  model.trajectory.dmp.c2 = 0.0;
  model.planner.modulation_onset = 1.0;
  double lead[2] = {0.0, 0.0}, height[2] = {0.0, 0.0};
  for (int relief = 0; relief < 2; ++relief) {
    model.planner.tracking_relief = relief == 1 ? 0.05 : 0.0;
    ASSERT_TRUE(planner_.Init(model).ok());
    ASSERT_EQ(Begin(1), PlannerState::kDigging);
    const Vec2 tooth = Kinematics(model.machine).Forward(pose_).head<2>();
    const double fth = planner_.output().f_threshold * kForceScale;
    for (int k = 1; k <= 300; ++k) {
      const PlannerOutput& out = StepWith(k, Vec3(1.3 * fth, 0.0, 0.0));
      ASSERT_EQ(out.state, PlannerState::kDigging) << PlannerReasonName(out.reason);
      lead[relief] = tooth.x() - out.tip_target.x();
      height[relief] = out.tip_target.y();
    }
    // Below the onset (0.8 x threshold): the nominal plan, relief or not.
    ASSERT_EQ(Begin(1), PlannerState::kDigging);
    const NominalPlan& plan = *planner_.nominal();
    for (int k = 1; k <= 300; ++k) {
      const PlannerOutput& out = StepWith(k, Vec3(0.8 * fth, 0.0, 0.0));
      ASSERT_LT((out.tip_target - plan.position[static_cast<std::size_t>(k)]).norm(), 1e-9) << k;
    }
  }
  std::printf(
      "planner: lead on a stalled tooth after 3 s %.3f m without the relief, %.3f m "
      "with it\n",
      lead[0], lead[1]);
  EXPECT_GT(lead[0], 0.3);
  EXPECT_LT(std::abs(lead[1]), 0.1 * lead[0]);
  EXPECT_NEAR(height[1], height[0], 1e-9);
}

TEST_F(PlannerTest, ForceLeadBringsTheModulationForward) {
  // A force ramp. Without the lead the modulation starts when the observed force passes the
  // threshold (eq. 12); with planner.force_lead it acts on f + lead * rate (xcv/force_lead.h)
  // and starts earlier, and never acts on less than f.
  Model model = ExampleModel();
  model.planner.modulation_onset = 1.0;  // the paper's eq. (12)
  int first[2] = {0, 0};
  for (int lead = 0; lead < 2; ++lead) {
    model.planner.force_lead = lead == 1 ? 0.1 : 0.0;
    first[lead] = RampUntilModulated(model, [lead](int k, const PlannerOutput& out) {
      if (lead == 0) {
        EXPECT_EQ(out.f_modulation, out.f_xcv) << k;
      } else {
        EXPECT_GE(out.f_modulation, out.f_xcv) << k;
      }
      if (out.coupling.norm() > 0.0) {
        EXPECT_GT(out.f_modulation, out.f_threshold) << k;
      } else {
        EXPECT_LE(out.f_modulation, out.f_threshold) << k;
      }
    });
  }
  ASSERT_GT(first[0], 0);
  ASSERT_GT(first[1], 0);
  // The ramp rises by 0.01 x threshold per step: a lead of 0.1 s on its rate (1 x threshold
  // per second) brings the start forward by about 10 steps once the filter has caught up.
  std::printf("planner: modulation starts at step %d with the lead, %d without\n", first[1],
              first[0]);
  EXPECT_LT(first[1], first[0] - 5);
}

TEST_F(PlannerTest, ModulationStartsAtTheOnsetFractionOfTheThreshold) {
  // The same ramp without the lead: the modulation starts at the first step where the observed
  // force exceeds modulation_onset x F_th, with |C| = the excess over it (eq. 12), and the ramp
  // (0.01 F_th per step) reaches 0.9 / 0.7 F_th 10 / 30 steps before F_th, so the start moves
  // that much earlier (the observer's lag is the same).
  Model model = ExampleModel();
  model.planner.force_lead = 0.0;
  const double onsets[3] = {1.0, 0.9, 0.7};
  int first[3] = {0, 0, 0};
  for (int i = 0; i < 3; ++i) {
    model.planner.modulation_onset = onsets[i];
    const double onset = onsets[i];
    first[i] = RampUntilModulated(model, [onset](int k, const PlannerOutput& out) {
      const double w = out.f_xcv - onset * out.f_threshold;
      if (out.coupling.norm() > 0.0) {
        EXPECT_GT(w, 0.0) << k;
        EXPECT_NEAR(out.coupling.norm(), w, 1e-12) << k;
      } else {
        EXPECT_LE(w, 0.0) << k;
      }
    });
    ASSERT_GT(first[i], 0) << onset;
  }
  EXPECT_NEAR(first[0] - first[1], 10, 2);
  EXPECT_NEAR(first[0] - first[2], 30, 2);
}

TEST_F(PlannerTest, ForceFarAboveTheThresholdRetreats) {
  // The ground pushes the bucket back toward the machine and up at 3 x threshold: the retreat
  // target is the measured tooth moved retreat_lift that way (the applied force's direction,
  // within the observer's accuracy), not the DMP target raised.
  ASSERT_EQ(Begin(1), PlannerState::kDigging);
  const double fth = planner_.output().f_threshold * kForceScale;
  const double angle = 2.0 * kPi / 3.0;
  const Vec2 dir(std::cos(angle), std::sin(angle));
  PlannerState st = PlannerState::kDigging;
  int k = 1;
  for (; k < 200 && st == PlannerState::kDigging; ++k) {
    st = StepWith(k, Vec3(3.0 * fth * dir.x(), 3.0 * fth * dir.y(), 0)).state;
  }
  ASSERT_EQ(st, PlannerState::kRetreat);
  EXPECT_EQ(planner_.output().reason, PlannerReason::kForceLimit);
  EXPECT_EQ(planner_.output().theta_d_target, Vec3::Zero());  // the retreat target is held
  const Vec2 tooth = planner_.kinematics()->Forward(pose_).head<2>();
  const Vec2 expected = tooth + planner_.options().retreat_lift * dir;
  EXPECT_LT((planner_.output().tip_target - expected).norm(),
            planner_.options().retreat_lift * std::sin(5.0 * kPi / 180.0))
      << planner_.output().tip_target.transpose() << " vs " << expected.transpose();
  // The joint target reaches it.
  const Vec3 q = planner_.kinematics()->Forward(planner_.output().theta_target);
  EXPECT_LT((q.head<2>() - planner_.output().tip_target).norm(), 1e-9);
  // Latched: a calm sample does not resume digging.
  EXPECT_EQ(StepWith(k + 1, Vec3::Zero()).state, PlannerState::kRetreat);
}

// The retreat starts from the measured tooth, not from the target: with the tooth stalled at
// the start while the plan ran on for 3 s at half the threshold (the target then leads it by
// more than a metre), the retreat target is still the tooth moved retreat_lift along the force.
TEST_F(PlannerTest, TheRetreatStartsFromTheMeasuredToothNotTheTarget) {
  ASSERT_EQ(Begin(1), PlannerState::kDigging);
  const double fth = planner_.output().f_threshold * kForceScale;
  const double angle = 2.0 * kPi / 3.0;
  const Vec2 dir(std::cos(angle), std::sin(angle));
  int k = 1;
  for (; k <= 300; ++k) {
    ASSERT_EQ(StepWith(k, Vec3(0.5 * fth * dir.x(), 0.5 * fth * dir.y(), 0)).state,
              PlannerState::kDigging);
  }
  const Vec2 tooth = planner_.kinematics()->Forward(pose_).head<2>();
  ASSERT_GT((planner_.output().tip_target - tooth).norm(), 1.0);
  for (; k < 500 && planner_.state() == PlannerState::kDigging; ++k) {
    StepWith(k, Vec3(3.0 * fth * dir.x(), 3.0 * fth * dir.y(), 0));
  }
  ASSERT_EQ(planner_.state(), PlannerState::kRetreat);
  const Vec2 expected = tooth + planner_.options().retreat_lift * dir;
  EXPECT_LT((planner_.output().tip_target - expected).norm(),
            planner_.options().retreat_lift * std::sin(5.0 * kPi / 180.0))
      << planner_.output().tip_target.transpose() << " vs " << expected.transpose();
}

TEST_F(PlannerTest, BadSensorInputFaultsWithItsReasonAndHolds) {
  struct Bad {
    const char* what;
    PlannerReason reason;
    std::function<void(PlannerInput*)> edit;
  };
  const Bad cases[] = {
      {"nan angle", PlannerReason::kNotFinite,
       [](PlannerInput* in) { in->theta(1) = std::nan(""); }},
      {"time backwards", PlannerReason::kTimeWentBackwards,
       [](PlannerInput* in) { in->time -= 0.02; }},
      {"stale", PlannerReason::kStaleInput, [](PlannerInput* in) { in->time += 0.5; }},
      {"angle", PlannerReason::kAngleOutOfRange, [](PlannerInput* in) { in->theta(0) += 3.0; }},
      {"pressure", PlannerReason::kPressureOutOfRange,
       [](PlannerInput* in) { in->pressure[3] = 1e9; }},
      {"absurd rate", PlannerReason::kRateOutOfRange,
       [](PlannerInput* in) { in->theta_d(2) = 1e300; }},
      {"rate", PlannerReason::kRateOutOfRange, [](PlannerInput* in) { in->theta_d(0) = -5.01; }},
  };
  for (const Bad& b : cases) {
    ASSERT_EQ(Begin(1), PlannerState::kDigging) << b.what;
    for (int k = 1; k <= 5; ++k) StepWith(k, Vec3::Zero());
    const Vec3 held = planner_.output().theta_target;
    PlannerInput in = Sensors(ExampleModel(), 0.06, pose_, Vec3::Zero());
    b.edit(&in);
    const PlannerOutput& out = planner_.Step(in);
    EXPECT_EQ(out.state, PlannerState::kFault) << b.what;
    EXPECT_EQ(out.reason, b.reason) << b.what << ": " << PlannerReasonName(out.reason);
    EXPECT_EQ(out.theta_target, held) << b.what;
    EXPECT_EQ(out.theta_d_target, Vec3::Zero()) << b.what;
    EXPECT_TRUE(out.theta_target.allFinite()) << b.what;
    // Latched until Begin.
    EXPECT_EQ(StepWith(7, Vec3::Zero()).state, PlannerState::kFault) << b.what;
  }
}

// Each Step advances the DMP by one dmp.dt: a caller stepping faster than the plan would dig
// faster than planned. The plan's lead on the sensor clock with 10 % tolerance, counted here by
// hand (lead += dt - 1.1 gap), may reach max_plan_lead (2) steps and not more; late samples buy
// at most one step of credit; the check can be turned off (the DMP still advances one step per
// call).
TEST_F(PlannerTest, SteppingFasterThanThePlanFaultsUnlessTheCheckIsOff) {
  const double dt = ExampleModel().trajectory.dmp.dt;
  ASSERT_DOUBLE_EQ(planner_.options().max_plan_lead, 2.0);
  const auto run = [&](const std::vector<double>& gaps) {
    EXPECT_EQ(Begin(1), PlannerState::kDigging);
    double t = 0.0;
    int k = 0;
    for (double gap : gaps) {
      t += gap;
      if (planner_.Step(Sensors(ExampleModel(), t, pose_, Vec3::Zero())).state !=
          PlannerState::kDigging) {
        break;
      }
      ++k;
    }
    return k;  // steps done before the first that did not dig
  };
  ASSERT_DOUBLE_EQ(PlannerOptions::kPlanClockTolerance, 0.1);
  // Jitter: 3.7 ms, 16.3 ms, ... (lead 0.59 steps at most), 300 steps.
  std::vector<double> jitter;
  for (int k = 0; k < 300; ++k) jitter.push_back(k % 2 == 0 ? 0.37 * dt : 1.63 * dt);
  EXPECT_EQ(run(jitter), 300);
  // A loop paced by a 1024 Hz tick (10 ticks, 9.77 ms): the dig 2.4 % faster, no fault.
  EXPECT_EQ(run(std::vector<double>(700, 0.009765625)), 700);
  // 15 % fast (8.5 ms): 0.065 steps per step, 30 pass (1.95), the 31st (2.015) faults.
  EXPECT_EQ(run(std::vector<double>(100, 0.85 * dt)), 30);
  EXPECT_EQ(planner_.output().reason, PlannerReason::kStepsTooFast);
  // 1 kHz: leads 0.89, 1.78, 2.67 steps: the third step faults, held.
  EXPECT_EQ(run(std::vector<double>(10, 0.1 * dt)), 2);
  EXPECT_EQ(planner_.output().reason, PlannerReason::kStepsTooFast);
  EXPECT_EQ(planner_.output().step, 2);
  EXPECT_EQ(planner_.output().theta_d_target, Vec3::Zero());
  EXPECT_STREQ(PlannerReasonName(PlannerReason::kStepsTooFast), "steps_too_fast");
  // 4.5 ms steps after ten late ones (20 ms: lead clamped at -1): -0.495, 0.01, 0.515, 1.02,
  // 1.525 pass, 2.03 faults.
  std::vector<double> late_then_fast(10, 2.0 * dt);
  for (int k = 0; k < 20; ++k) late_then_fast.push_back(0.45 * dt);
  EXPECT_EQ(run(late_then_fast), 15);
  EXPECT_EQ(planner_.output().reason, PlannerReason::kStepsTooFast);
  // Slower than the plan (digs slower, bounded by max_sensor_age): no fault.
  EXPECT_EQ(run(std::vector<double>(100, 4.0 * dt)), 100);

  planner_.options().max_plan_lead = std::numeric_limits<double>::infinity();
  EXPECT_EQ(run(std::vector<double>(10, 0.1 * dt)), 10);
  EXPECT_EQ(planner_.output().step, 10);

  for (double bad : {0.5, -1.0, std::nan("")}) {
    Planner p;
    p.options().max_plan_lead = bad;
    const Status st = p.Init(ExampleModel());
    EXPECT_FALSE(st.ok()) << bad;
    EXPECT_NE(st.message().find("max_plan_lead"), std::string::npos) << st.message();
  }
}

// After a dig ends (done) and during a retreat the planner holds its target and keeps
// observing, but still checks every sample: a bad one faults with its reason, the target held;
// and a new Begin needs no Reset from done, retreat or fault (the fixture's Begin always
// resets, so neither was tested: the randomised test accepts either outcome).
TEST_F(PlannerTest, DoneAndRetreatStillCheckTheirInputAndBeginAgain) {
  const Vec3 start(0.3, -1.5, -3.0);
  for (const bool retreat : {false, true}) {
    ASSERT_EQ(Begin(retreat ? 1 : 0), PlannerState::kDigging);
    const double fth = planner_.output().f_threshold * kForceScale;
    const Vec3 f = retreat ? Vec3(-3.0 * fth, 1.5 * fth, 0.0) : Vec3::Zero();
    int k = 1;
    for (; k <= 900 && planner_.state() == PlannerState::kDigging; ++k) StepWith(k, f);
    const PlannerState ended = retreat ? PlannerState::kRetreat : PlannerState::kDone;
    ASSERT_EQ(planner_.state(), ended) << retreat;
    EXPECT_EQ(StepWith(k++, f).state, ended) << retreat;  // a good sample: held there
    const Vec3 held = planner_.output().theta_target;
    PlannerInput bad = Sensors(ExampleModel(), 0.01 * k, pose_, f);
    bad.theta(2) = std::nan("");
    const PlannerOutput& out = planner_.Step(bad);
    EXPECT_EQ(out.state, PlannerState::kFault) << retreat;
    EXPECT_EQ(out.reason, PlannerReason::kNotFinite) << retreat;
    EXPECT_EQ(out.theta_target, held) << retreat;
    EXPECT_TRUE(out.has_target) << retreat;
    // From the fault, and before it from done or retreat, Begin without a Reset.
    EXPECT_EQ(
        planner_.Begin(FlatScan(), Sensors(ExampleModel(), 0.01 * (k + 1), start, Vec3::Zero()), 0),
        PlannerState::kDigging)
        << retreat << ": " << PlannerReasonName(planner_.output().reason);
  }
  ASSERT_EQ(Begin(0), PlannerState::kDigging);
  for (int k = 1; k <= 900 && planner_.state() == PlannerState::kDigging; ++k) {
    StepWith(k, Vec3::Zero());
  }
  ASSERT_EQ(planner_.state(), PlannerState::kDone);
  EXPECT_EQ(planner_.Begin(FlatScan(), Sensors(ExampleModel(), 10.0, start, Vec3::Zero()), 0),
            PlannerState::kDigging);
}

TEST_F(PlannerTest, DefinedBehaviourOutsideADig) {
  Planner fresh;
  PlannerInput now = Sensors(ExampleModel(), 0.0, Vec3(0.3, -1.5, -3.0), Vec3::Zero());
  EXPECT_EQ(fresh.Begin(FlatScan(), now), PlannerState::kFault);
  EXPECT_EQ(fresh.output().reason, PlannerReason::kNotInitialised);
  // The parts Init builds are null before it (the references dereferenced null).
  EXPECT_EQ(fresh.nominal(), nullptr);
  EXPECT_EQ(fresh.profile(), nullptr);
  EXPECT_EQ(fresh.observer(), nullptr);
  EXPECT_EQ(fresh.kinematics(), nullptr);
  Planner idle;  // Step before any Init says so (it said not_digging)
  EXPECT_EQ(idle.Step(now).reason, PlannerReason::kNotInitialised);
  EXPECT_EQ(idle.state(), PlannerState::kIdle);
  EXPECT_EQ(planner_.Step(now).reason, PlannerReason::kNotDigging);
  EXPECT_EQ(planner_.state(), PlannerState::kIdle);
  ASSERT_EQ(Begin(0), PlannerState::kDigging);
  EXPECT_EQ(planner_.Begin(FlatScan(), now), PlannerState::kFault);  // a second Begin stops it
  EXPECT_EQ(planner_.output().reason, PlannerReason::kAlreadyDigging);
  TerrainPoints empty(0, 3);
  EXPECT_EQ(planner_.Begin(empty, now), PlannerState::kFault);
  EXPECT_EQ(planner_.output().reason, PlannerReason::kScanUnusable);
  PlannerInput nan_pressure = now;  // at Begin as in Step (it said observer_fault)
  nan_pressure.pressure[2] = std::nan("");
  EXPECT_EQ(planner_.Begin(FlatScan(), nan_pressure), PlannerState::kFault);
  EXPECT_EQ(planner_.output().reason, PlannerReason::kNotFinite);
}

// Init in the middle of a dig ends it, held at its last target, whether Init succeeds or not:
// a failed Init used to leave the dig running on a half-replaced model (a new observer, the
// new model's gains) with Step reporting digging.
TEST_F(PlannerTest, InitDuringADigEndsIt) {
  ASSERT_EQ(Begin(1), PlannerState::kDigging);
  for (int k = 1; k <= 50; ++k) ASSERT_EQ(StepWith(k, Vec3::Zero()).state, PlannerState::kDigging);
  const Vec3 held = planner_.output().theta_target;
  ASSERT_FALSE(planner_.Init(ExampleModel(), 0).ok());  // no scan points: refused
  // Ended by the Init itself, before any Step sees it.
  EXPECT_EQ(planner_.state(), PlannerState::kFault);
  EXPECT_EQ(planner_.output().reason, PlannerReason::kNotInitialised);
  const PlannerOutput& out = StepWith(51, Vec3::Zero());
  EXPECT_EQ(out.state, PlannerState::kFault);
  EXPECT_EQ(out.reason, PlannerReason::kNotInitialised);
  EXPECT_EQ(out.theta_target, held);
  EXPECT_EQ(out.theta_d_target, Vec3::Zero());
  EXPECT_EQ(Begin(1), PlannerState::kFault);
  EXPECT_EQ(planner_.output().reason, PlannerReason::kNotInitialised);
  // Half-replaced parts are not handed out either.
  EXPECT_EQ(planner_.nominal(), nullptr);
  EXPECT_EQ(planner_.profile(), nullptr);
  EXPECT_EQ(planner_.observer(), nullptr);
  EXPECT_EQ(planner_.kinematics(), nullptr);
  // A successful Init: a fresh planner, idle until the next Begin.
  ASSERT_TRUE(planner_.Init(ExampleModel()).ok());
  EXPECT_EQ(planner_.state(), PlannerState::kIdle);
  EXPECT_NE(planner_.nominal(), nullptr);
  EXPECT_NE(planner_.profile(), nullptr);
  EXPECT_NE(planner_.observer(), nullptr);
  EXPECT_NE(planner_.kinematics(), nullptr);
  EXPECT_EQ(Begin(1), PlannerState::kDigging);
}

// A successful Init ends whatever was going on in kIdle with the last target still held (it
// reset the target to the zero pose, which a controller following output() would have driven
// to); a failed Init after a dig (here during a retreat, which keeps observing) faults the
// next Step instead of letting it observe with the half-replaced observer.
TEST_F(PlannerTest, InitHoldsTheLastTargetAndAFailedOneFaultsARetreat) {
  ASSERT_EQ(Begin(1), PlannerState::kDigging);
  for (int k = 1; k <= 20; ++k) StepWith(k, Vec3::Zero());
  const Vec3 held = planner_.output().theta_target;
  const Vec2 held_tip = planner_.output().tip_target;
  ASSERT_GT(held.norm(), 1.0);
  ASSERT_TRUE(planner_.Init(ExampleModel()).ok());
  EXPECT_EQ(planner_.state(), PlannerState::kIdle);
  EXPECT_EQ(planner_.output().theta_target, held);
  EXPECT_EQ(planner_.output().tip_target, held_tip);
  EXPECT_EQ(planner_.output().theta_d_target, Vec3::Zero());

  ASSERT_EQ(Begin(1), PlannerState::kDigging);
  const double fth = planner_.output().f_threshold * kForceScale;
  int k = 1;
  while (k < 300 && StepWith(k, Vec3(0.0, 3.0 * fth, 0.0)).state == PlannerState::kDigging) ++k;
  ASSERT_EQ(planner_.state(), PlannerState::kRetreat);
  const Vec3 retreat = planner_.output().theta_target;
  ASSERT_FALSE(planner_.Init(ExampleModel(), 0).ok());  // fails after the observer was replaced
  const PlannerOutput& out = StepWith(k + 1, Vec3::Zero());
  EXPECT_EQ(out.state, PlannerState::kFault);
  EXPECT_EQ(out.reason, PlannerReason::kNotInitialised);
  EXPECT_EQ(out.theta_target, retreat);
}

// A retreat whose target no bucket angle reaches (retreat_lift 50 m here; on a machine the
// tooth near full reach with the force pointing outward) holds the measured pose instead of
// the last digging target ahead of the stalled tooth, which it kept before.
TEST_F(PlannerTest, AnUnreachableRetreatHoldsTheMeasuredPose) {
  planner_.options().retreat_lift = 50.0;
  ASSERT_EQ(Begin(1), PlannerState::kDigging);
  const double fth = planner_.output().f_threshold * kForceScale;
  int k = 1;
  while (k < 300 && StepWith(k, Vec3(0.0, 3.0 * fth, 0.0)).state == PlannerState::kDigging) ++k;
  ASSERT_EQ(planner_.state(), PlannerState::kRetreat);
  EXPECT_EQ(planner_.output().reason, PlannerReason::kForceLimit);
  const Vec3 tooth = planner_.kinematics()->Forward(pose_);
  EXPECT_LT((planner_.output().tip_target - tooth.head<2>()).norm(), 1e-9);
  const Vec3 q = planner_.kinematics()->Forward(planner_.output().theta_target);
  EXPECT_LT((q - tooth).norm(), 1e-9);
  EXPECT_NEAR(planner_.output().phi, tooth.z(), 1e-12);
  EXPECT_EQ(planner_.output().bucket, BucketAngleStatus::kNoReachableAngle);
  EXPECT_EQ(planner_.output().theta_d_target, Vec3::Zero());
  const Vec3 held = planner_.output().theta_target;
  EXPECT_EQ(StepWith(k + 1, Vec3::Zero()).theta_target, held);
}

// Options changed through options() during a dig take effect at the next Begin, which checks
// them: Step reads Begin's copy. Before, Step read them live: a 50 m retreat_lift set mid-dig
// held the pose here instead of retreating, and a NaN angle_margin set mid-dig let a joint
// angle past its limit through (NaN compares false).
TEST_F(PlannerTest, OptionsChangedDuringADigTakeEffectAtTheNextBegin) {
  // A joint angle past its limit by 1 mrad more than the margin, during a dig with the margin
  // set to NaN after Begin: still angle_out_of_range.
  ASSERT_EQ(Begin(1), PlannerState::kDigging);
  const double margin = planner_.options().angle_margin;
  planner_.options().angle_margin = std::nan("");
  Vec3 rel = planner_.kinematics()->Relative(planner_.start_pose());
  rel(1) = planner_.model().machine.joint_limits.arm.max + margin + 1e-3;
  const Vec3 past = planner_.kinematics()->Absolute(rel);
  EXPECT_EQ(planner_.Step(Sensors(ExampleModel(), 0.01, past, Vec3::Zero())).reason,
            PlannerReason::kAngleOutOfRange);
  planner_.Reset();
  planner_.options().angle_margin = margin;

  const double lift = planner_.options().retreat_lift;
  ASSERT_EQ(Begin(1), PlannerState::kDigging);
  planner_.options().retreat_lift = 50.0;  // unreachable: see AnUnreachableRetreatHolds...
  planner_.options().angle_margin = std::nan("");
  const double fth = planner_.output().f_threshold * kForceScale;
  const Vec2 dir(0.0, 1.0);
  int k = 1;
  while (k < 300 &&
         StepWith(k, 3.0 * fth * Vec3(dir.x(), dir.y(), 0.0)).state == PlannerState::kDigging) {
    ++k;
  }
  ASSERT_EQ(planner_.state(), PlannerState::kRetreat);
  EXPECT_EQ(planner_.output().reason, PlannerReason::kForceLimit);
  const Vec2 tooth = planner_.kinematics()->Forward(pose_).head<2>();
  EXPECT_LT((planner_.output().tip_target - (tooth + lift * dir)).norm(),
            lift * std::sin(5.0 * kPi / 180.0))
      << planner_.output().tip_target.transpose();
  EXPECT_NE(planner_.output().bucket, BucketAngleStatus::kNoReachableAngle);
  // The next Begin checks them: NaN refused.
  planner_.Reset();
  EXPECT_EQ(Begin(1), PlannerState::kFault);
  EXPECT_EQ(planner_.output().reason, PlannerReason::kInvalidOptions);
}

// Options that would switch a check off (NaN compares false) or make no sense are refused by
// Init, and by Begin once changed through options() after Init.
TEST_F(PlannerTest, BadOptionsAreRefusedAtInitAndAtBegin) {
  const double inf = std::numeric_limits<double>::infinity();
  struct Bad {
    const char* field;
    std::function<void(PlannerOptions*)> edit;
  };
  const Bad cases[] = {
      {"angle_margin", [](PlannerOptions* o) { o->angle_margin = std::nan(""); }},
      {"angle_margin", [](PlannerOptions* o) { o->angle_margin = -0.1; }},
      {"angle_margin", [](PlannerOptions* o) { o->angle_margin = 0.5 + 1e-9; }},  // 1e3: no check
      {"max_joint_rate", [](PlannerOptions* o) { o->max_joint_rate = std::nan(""); }},
      {"max_joint_rate", [](PlannerOptions* o) { o->max_joint_rate = 0.0; }},
      {"retreat_lift", [inf](PlannerOptions* o) { o->retreat_lift = inf; }},
      {"retreat_lift", [](PlannerOptions* o) { o->retreat_lift = -1.0; }},
      {"min_cut_depth_factor", [](PlannerOptions* o) { o->min_cut_depth_factor = 0.5; }},
      {"max_plan_lead", [](PlannerOptions* o) { o->max_plan_lead = std::nan(""); }},
      {"coarse_samples", [](PlannerOptions* o) { o->bucket.coarse_samples = 1; }},
  };
  for (const Bad& b : cases) {
    Planner p;
    b.edit(&p.options());
    const Status st = p.Init(ExampleModel());
    EXPECT_FALSE(st.ok()) << b.field;
    EXPECT_NE(st.message().find(b.field), std::string::npos) << st.message();
    ASSERT_EQ(Begin(1), PlannerState::kDigging);
    const PlannerOptions good = planner_.options();
    planner_.Reset();
    b.edit(&planner_.options());
    EXPECT_EQ(Begin(1), PlannerState::kFault) << b.field;
    EXPECT_EQ(planner_.output().reason, PlannerReason::kInvalidOptions) << b.field;
    planner_.options() = good;
  }
  EXPECT_STREQ(PlannerReasonName(PlannerReason::kInvalidOptions), "invalid_options");
  PlannerOptions infinite;
  infinite.max_joint_rate = inf;  // no rate check: allowed
  infinite.max_plan_lead = inf;
  EXPECT_EQ(infinite.Error(), nullptr);
  PlannerOptions widest;
  widest.angle_margin = PlannerOptions::kMaxAngleMargin;
  EXPECT_EQ(widest.Error(), nullptr);
}

// Begin checks its sample as Step checks each of its samples, each bad input with its reason,
// and a failed Begin gives no target: a boom 1 mrad past its widened limit (it began, and the
// first Step faulted), a straight arm (outside its limits; it was observer_fault), a rate just
// past max_joint_rate, a pressure past the observer's range, a time that is not finite. At the
// bound itself (1 mrad inside) the angle passes.
TEST(PlannerModel, BadInputAtBeginFaultsWithItsReason) {
  const Model m = ExampleModel();
  const Vec3 start(0.3, -1.5, -3.0);
  struct Bad {
    const char* what;
    PlannerReason reason;
    std::function<void(const Kinematics&, PlannerInput*)> edit;
  };
  const auto boom_past = [&m](double past) {
    return [&m, past](const Kinematics& kin, PlannerInput* in) {
      Vec3 rel = kin.Relative(in->theta);
      rel(0) = m.machine.joint_limits.boom.max + PlannerOptions{}.angle_margin + past;
      in->theta = kin.Absolute(rel);
    };
  };
  const Bad cases[] = {
      {"boom past its limit", PlannerReason::kAngleOutOfRange, boom_past(1e-3)},
      {"straight arm", PlannerReason::kAngleOutOfRange,
       [](const Kinematics& kin, PlannerInput* in) {
         Vec3 rel = kin.Relative(in->theta);
         rel(1) = 0.0;
         in->theta = kin.Absolute(rel);
       }},
      {"rate", PlannerReason::kRateOutOfRange,
       [](const Kinematics&, PlannerInput* in) { in->theta_d(1) = 5.01; }},
      {"pressure", PlannerReason::kPressureOutOfRange,
       [](const Kinematics&, PlannerInput* in) { in->pressure[2] = 1e9; }},
      {"time", PlannerReason::kNotFinite,
       [](const Kinematics&, PlannerInput* in) { in->time = std::nan(""); }},
  };
  for (const Bad& b : cases) {
    Planner p;
    ASSERT_TRUE(p.Init(m).ok());
    PlannerInput in = Sensors(m, 0.0, start, Vec3::Zero());
    b.edit(*p.kinematics(), &in);
    EXPECT_EQ(p.Begin(FlatScan(), in, 1), PlannerState::kFault) << b.what;
    EXPECT_EQ(p.output().reason, b.reason)
        << b.what << ": " << PlannerReasonName(p.output().reason);
    EXPECT_FALSE(p.output().has_target) << b.what;
  }
  Planner p;
  ASSERT_TRUE(p.Init(m).ok());
  PlannerInput in = Sensors(m, 0.0, start, Vec3::Zero());
  boom_past(-1e-3)(*p.kinematics(), &in);
  p.Begin(FlatScan(), in, 1);
  EXPECT_NE(p.output().reason, PlannerReason::kAngleOutOfRange);
}

// The sensor checks at their bounds, 1 ms / 1 mrad either side: a gap of max_sensor_age
// passes and one 1 ms longer is stale (max_sensor_age set below the observer's own max_dt, so the
// planner's check is the one tested); a joint angle angle_margin past its upper limit passes and 1
// mrad further is out of range (the tests before used a 0.5 s gap and +3 rad).
TEST(PlannerModel, SensorChecksHoldAtTheirBounds) {
  Model m = ExampleModel();
  m.planner.max_sensor_age = m.observer.max_dt - 0.01;  // inside the observer's gap limit
  const Vec3 pose(0.3, -1.5, -3.0);
  const auto second_step = [&m, &pose](double gap, int joint, double past_limit) {
    Planner p;
    const Status st = p.Init(m);
    EXPECT_TRUE(st.ok()) << st.ToString();
    EXPECT_EQ(p.Begin(FlatScan(), Sensors(m, 0.0, pose, Vec3::Zero()), 1), PlannerState::kDigging);
    Vec3 theta = p.start_pose();
    if (joint >= 0) {
      const JointLimits& lim = m.machine.joint_limits;
      const JointRange ranges[3] = {lim.boom, lim.arm, lim.bucket};
      Vec3 rel = p.kinematics()->Relative(theta);
      rel(joint) = ranges[joint].max + p.options().angle_margin + past_limit;
      theta = p.kinematics()->Absolute(rel);
    }
    return p.Step(Sensors(m, gap, theta, Vec3::Zero())).reason;
  };
  const double age = m.planner.max_sensor_age;
  EXPECT_EQ(second_step(age - 1e-3, -1, 0.0), PlannerReason::kNone);
  EXPECT_EQ(second_step(age + 1e-3, -1, 0.0), PlannerReason::kStaleInput);
  for (int j = 0; j < 3; ++j) {
    EXPECT_EQ(second_step(0.01, j, -1e-3), PlannerReason::kNone) << j;
    EXPECT_EQ(second_step(0.01, j, 1e-3), PlannerReason::kAngleOutOfRange) << j;
  }
}

// The observer's own limits can be tighter than the planner's: with max_dt 20 ms (below
// max_sensor_age, 50 ms) a 30 ms gap is the observer's time gap, reported as stale input (it was
// observer_fault).
TEST(PlannerModel, TheObserversTimeGapIsStaleInput) {
  Model m = ExampleModel();
  m.observer.max_dt = 0.02;
  Planner p;
  ASSERT_TRUE(p.Init(m).ok());
  const Vec3 pose(0.3, -1.5, -3.0);
  ASSERT_EQ(p.Begin(FlatScan(), Sensors(m, 0.0, pose, Vec3::Zero()), 1), PlannerState::kDigging);
  const Vec3 start = p.start_pose();
  ASSERT_EQ(p.Step(Sensors(m, 0.01, start, Vec3::Zero())).state, PlannerState::kDigging);
  EXPECT_EQ(p.Step(Sensors(m, 0.04, start, Vec3::Zero())).reason, PlannerReason::kStaleInput);
}

// The minimum cut deepens the nominal plan; the target is the DMP's position plus that plan's
// deepening at the step, so the coupling of eq. (10)-(11) moves it as on the network's plan.
// Four planners in lockstep on the same samples, with and without a minimum cut, with and
// without a force of 1.5 F_th for 40 steps from the first step of the ramp where the deepening's
// depth term binds (where the deepening is smaller than ramp * offset), then 20 steps without:
// the deepened target moves as the plain one to rounding. Until session 20 the deepening was
// applied to the DMP's position and, where its depth term binds, moved the target 1 + ramp
// times as far as the DMP vertically (1.48 here); session 20 divided the coupling by that gain
// at each step, which left 1.10 as the ramp grew. The recovery is on and acts after the force
// (it compares the target with the plan, both deepened alike; the task range is widened so that
// the flat ground's T is near it); the tracking relief is off (it compares the target with the
// measured tooth, the same pose for all four).
TEST(PlannerModel, TheMinimumCutDoesNotScaleTheModulation) {
  Model plain = ExampleModel();
  plain.trajectory.dmp.c1 = 3.0;
  plain.trajectory.dmp.c2 = 0.0;
  plain.planner.tracking_relief = 0.0;
  plain.planner.min_cut_area = 0.0;
  plain.planner.recovery_time = 0.5;  // the shipped recovery, for a T the range holds
  plain.planner.recovery_band = 0.6;
  plain.trajectory.task_range.depth_min = -0.5;
  Model deep = plain;
  deep.planner.min_cut_area = 5.0;  // more than the plan cuts: the largest offset
  Planner p[4];                     // plain / deep, without / with the force
  for (int i = 0; i < 4; ++i) ASSERT_TRUE(p[i].Init(i < 2 ? plain : deep).ok());
  const PlannerInput now = Sensors(plain, 0.0, Vec3(0.3, -1.5, -3.0), Vec3::Zero());
  static const TerrainPoints shallow = [] {  // flat ground: the plan runs 6-8 cm below it
    sim::TerrainSpec ts;
    ts.pit_depth = 0.0;
    sim::Terrain terrain;
    EXPECT_TRUE(sim::Terrain::Make(ts, &terrain).ok());
    return ScanOf(terrain);
  }();
  for (Planner& q : p) ASSERT_EQ(q.Begin(shallow, now, 1), PlannerState::kDigging);
  const double d = p[2].plan_deepening();
  ASSERT_GT(d, 0.0);
  // The deepened preview's velocities are the network's plus the offset's rate.
  const NominalPlan& net = *p[0].nominal();
  const NominalPlan& deepened = *p[2].nominal();
  double offset_rate_max = 0.0;
  for (int j = 1; j <= net.steps; ++j) {
    const auto i = static_cast<std::size_t>(j);
    const Vec2 rate = ((deepened.position[i] - net.position[i]) -
                       (deepened.position[i - 1] - net.position[i - 1])) /
                      plain.trajectory.dmp.dt;
    offset_rate_max = std::max(offset_rate_max, rate.norm());
    ASSERT_LT((deepened.velocity[i] - net.velocity[i] - rate).norm(), 1e-9) << j;
  }
  EXPECT_GT(offset_rate_max, 0.01);  // the offset does move
  const Vec3 pose = p[0].start_pose();
  const double f = 1.5 * p[0].output().f_threshold * kForceScale;
  // Unforced, the plain planner's target is its plan and the deepened one's lies ramp * min(d,
  // its depth below the ground) below it: the depth term binds where that is less than ramp * d.
  const auto ramp = [](int k) { return std::clamp((k / 800.0 - 0.2) / 0.15, 0.0, 1.0); };
  const auto binds = [&](int k) {
    const double offset = p[0].output().tip_target.y() - p[2].output().tip_target.y();
    return ramp(k) > 0.1 && offset > 0.01 && offset < ramp(k) * d - 0.01;
  };
  int k = 1, start = 0;
  double largest = 0.0;  // of the lift
  bool recovered = false;  // the recovery acted on the deepened planner after the force
  for (; k < 800 && (start == 0 || k < start + 61); ++k) {
    const bool force = start > 0 && k <= start + 40;
    const PlannerInput none = Sensors(plain, 0.01 * k, pose, Vec3::Zero());
    const PlannerInput pushed = Sensors(plain, 0.01 * k, pose, Vec3(0.0, f, 0.0));
    for (int i = 0; i < 4; ++i) {
      ASSERT_EQ(p[i].Step(i % 2 == 1 && force ? pushed : none).state, PlannerState::kDigging) << k;
    }
    if (start == 0 && binds(k)) start = k;
    const PlannerOutput& o3 = p[3].output();
    recovered = recovered || (start > 0 && k > start + 40 && o3.coupling.norm() > 0.0 &&
                              o3.f_modulation < deep.planner.recovery_band * o3.f_threshold);
    const Vec2 moved_plain = p[1].output().tip_target - p[0].output().tip_target;
    const Vec2 moved_deep = p[3].output().tip_target - p[2].output().tip_target;
    largest = std::max(largest, moved_plain.y());
    ASSERT_NEAR(moved_deep.x(), moved_plain.x(), 1e-9) << "step " << k;
    ASSERT_NEAR(moved_deep.y(), moved_plain.y(), 1e-9)
        << "step " << k << ", ramp " << ramp(k) << ", plain " << moved_plain.transpose()
        << ", deep " << moved_deep.transpose();
  }
  ASSERT_GT(start, 0) << "no step of the ramp where the depth term binds";
  ASSERT_TRUE(binds(k - 1));  // still at the end
  EXPECT_GT(largest, 0.01);   // the modulation lifted the target
  EXPECT_TRUE(recovered);
}

// Until a Begin succeeds there is no target to command: the default theta_target (zero) is
// outside the arm's joint limits. has_target says so, through failed Begins, Reset and a
// second Init, and stays set once a Begin has commanded the start pose.
TEST(PlannerModel, NoTargetToCommandUntilABeginSucceeds) {
  const Model m = ExampleModel();
  Planner p;
  ASSERT_TRUE(p.Init(m).ok());
  const Kinematics kin(m.machine);
  EXPECT_FALSE(p.output().has_target);
  EXPECT_FALSE(kin.WithinJointLimits(p.output().theta_target));  // why it must not be sent
  const PlannerInput now = Sensors(m, 0.0, Vec3(0.3, -1.5, -3.0), Vec3::Zero());
  const TerrainPoints few = FlatScan().topRows(3);
  EXPECT_EQ(p.Begin(few, now, 1), PlannerState::kFault);
  EXPECT_EQ(p.output().reason, PlannerReason::kScanUnusable);
  EXPECT_FALSE(p.output().has_target);
  p.Reset();
  ASSERT_TRUE(p.Init(m).ok());
  EXPECT_FALSE(p.output().has_target);
  ASSERT_EQ(p.Begin(FlatScan(), now, 1), PlannerState::kDigging);
  EXPECT_TRUE(p.output().has_target);
  EXPECT_TRUE(kin.WithinJointLimits(p.output().theta_target));
  EXPECT_EQ(p.output().theta_target, p.start_pose());
  EXPECT_EQ(p.Begin(few, now, 1), PlannerState::kFault);  // already digging: held
  p.Reset();
  EXPECT_EQ(p.Begin(few, now, 1), PlannerState::kFault);  // the scan: held
  ASSERT_TRUE(p.Init(m).ok());
  EXPECT_TRUE(p.output().has_target);
  EXPECT_EQ(p.output().theta_target, p.start_pose());
}

// PlannerOptions::max_start_error: a Begin away from the start pose faults not_at_start with
// the start pose set, and the same scan begins once the machine stands there (the documented
// procedure); off (infinity) by default. Not a number is refused.
TEST(PlannerModel, BeginAwayFromTheStartPoseFaultsWhenAsked) {
  const Model m = ExampleModel();
  Planner p;
  ASSERT_TRUE(p.Init(m).ok());
  const Vec3 away(0.3, -1.5, -3.0);
  EXPECT_EQ(p.Begin(FlatScan(), Sensors(m, 0.0, away, Vec3::Zero()), 1),
            PlannerState::kDigging);  // unchecked by default
  const Vec3 start = p.start_pose();
  const Kinematics kin(m.machine);
  const double error = WrapAngles(kin.Relative(away) - kin.Relative(start)).cwiseAbs().maxCoeff();
  ASSERT_GT(error, 0.1);  // the test's premise: `away` is far from the start
  p.Reset();
  p.options().max_start_error = 0.05;
  EXPECT_EQ(p.Begin(FlatScan(), Sensors(m, 1.0, away, Vec3::Zero()), 1), PlannerState::kFault);
  EXPECT_EQ(p.output().reason, PlannerReason::kNotAtStart);
  EXPECT_STREQ(PlannerReasonName(p.output().reason), "not_at_start");
  EXPECT_EQ(p.start_pose(), start);
  // Within the tolerance on every joint (relative angles 0.03 / -0.03 / 0.03 rad off), in
  // another 2 pi representative: digging.
  const Vec3 near = start + Vec3(0.03, 0.0, 0.03) + Vec3(0.0, 0.0, 2.0 * kPi);
  EXPECT_EQ(p.Begin(FlatScan(), Sensors(m, 2.0, near, Vec3::Zero()), 1), PlannerState::kDigging);
  p.Reset();
  p.options().max_start_error = std::nan("");
  EXPECT_EQ(p.Begin(FlatScan(), Sensors(m, 3.0, start, Vec3::Zero()), 1), PlannerState::kFault);
  EXPECT_EQ(p.output().reason, PlannerReason::kInvalidOptions);
}

// A force threshold the model's fit makes infinite for this scan's T would switch the retreat
// and the modulation off (f > inf never holds): Begin refuses the dig.
TEST(PlannerModel, AnInfiniteThresholdFailsTheBegin) {
  Model m = ExampleModel();
  m.trajectory.force_threshold.coefficients << 1.5e308, 1.5e308, 1.5e308;
  Planner p;
  ASSERT_TRUE(p.Init(m).ok());
  const PlannerInput now = Sensors(m, 0.0, Vec3(0.3, -1.5, -3.0), Vec3::Zero());
  EXPECT_EQ(p.Begin(FlatScan(), now, 1), PlannerState::kFault);
  EXPECT_EQ(p.output().reason, PlannerReason::kPlanFailed);
  EXPECT_TRUE(std::isfinite(p.output().f_threshold));
}

// The planner builds its observer and its task extractor from the model (xcv-model v3:
// payload.observer.discretisation and payload.dig_task), not from defaults.
TEST(PlannerModel, UsesTheModelsObserverDiscretisationAndDigTask) {
  Model m = ExampleModel();
  m.observer.discretisation = ObserverDiscretisation::kPeriodMean;
  m.observer.gain = Vec3::Constant(2.0 * kPi * 5.0);  // tustin: too fast
  ASSERT_TRUE(ComputeTestVectors(&m).ok());
  Planner p;
  ASSERT_TRUE(p.Init(m).ok());
  EXPECT_EQ(p.observer()->options().discretisation, ObserverDiscretisation::kPeriodMean);
  EXPECT_EQ(p.observer()->options().gain, m.observer.gain);
  Planner tustin;
  ASSERT_TRUE(tustin.Init(ExampleModel()).ok());
  EXPECT_EQ(tustin.observer()->options().discretisation, ObserverDiscretisation::kTustin);

  const PlannerInput now = Sensors(ExampleModel(), 0.0, Vec3(0.3, -1.5, -3.0), Vec3::Zero());
  ASSERT_EQ(tustin.Begin(FlatScan(), now, 0), PlannerState::kDigging);
  const TaskParams defaults = tustin.task();
  // Other bands (as if xcv-train had been run with them): the planner's T is what an extractor
  // with those settings gives on the same scan, and not the defaults' T.
  Model banded = ExampleModel();
  banded.dig_task.trench_half_width = 0.3;
  banded.dig_task.ground_z_min = 1.2;
  banded.dig_task.ground_z_max = 2.5;
  DigTaskExtractor reference;
  ASSERT_TRUE(reference.Init(banded.dig_task, 40000).ok());
  DigTask expected;
  ASSERT_EQ(reference.Extract(FlatScan(), &expected), TerrainFeatureStatus::kOk);
  Planner pb;
  ASSERT_TRUE(pb.Init(banded).ok());
  ASSERT_EQ(pb.Begin(FlatScan(), now, 0), PlannerState::kDigging);
  EXPECT_EQ(pb.task().slope, expected.task.slope);
  EXPECT_EQ(pb.task().depth, expected.task.depth);
  EXPECT_TRUE(pb.task().slope != defaults.slope || pb.task().depth != defaults.depth);
  // Settings under which this scan is unusable make Begin fail where the defaults plan.
  Model strict = ExampleModel();
  strict.dig_task.extractor.min_roi_points = 1000000000;
  Planner ps;
  ASSERT_TRUE(ps.Init(strict).ok());
  EXPECT_EQ(ps.Begin(FlatScan(), now, 0), PlannerState::kFault);
  EXPECT_EQ(ps.output().reason, PlannerReason::kScanUnusable);
  // Invalid settings are refused at Init, naming the section.
  strict.dig_task.ground_z_max = 0.1;
  const Status st = ps.Init(strict);
  EXPECT_FALSE(st.ok());
  EXPECT_EQ(st.message().rfind("dig_task: ", 0), 0u) << st.message();
}

// A start model that predicts p0 above or below the ground starts on the scanned surface
// instead (the simulated terrain's height there, to the scan's resolution);
// PlannerOptions::start_on_surface = false keeps p0(T) as predicted.
TEST(PlannerStart, OnTheScannedSurface) {
  sim::TerrainSpec ts;
  ts.pit_depth = 0.5;
  sim::Terrain terrain;
  ASSERT_TRUE(sim::Terrain::Make(ts, &terrain).ok());
  for (const double lift : {0.5, -0.5}) {
    for (const bool on_surface : {true, false}) {
      Model model = ExampleModel();
      model.trajectory.start_model.coefficients(1, 0) += lift;
      Planner planner;
      ASSERT_TRUE(planner.Init(model).ok());
      planner.options().start_on_surface = on_surface;
      const PlannerInput now = Sensors(model, 0.0, Vec3(0.3, -1.5, -3.0), Vec3::Zero());
      ASSERT_EQ(planner.Begin(FlatScan(), now, 0), PlannerState::kDigging)
          << PlannerReasonName(planner.output().reason);
      const Vec2 p0 = model.trajectory.start_model.Predict(planner.task());
      const double ground = terrain.Height(p0.x());
      EXPECT_EQ(planner.start().x(), p0.x());
      if (on_surface) {
        EXPECT_NEAR(planner.start().y(), ground, 0.03) << lift;
        EXPECT_EQ(planner.start().y(), planner.profile()->Height(p0.x()));
      } else {
        EXPECT_EQ(planner.start().y(), p0.y()) << lift;
      }
      // The case is the one it claims.
      EXPECT_TRUE(lift > 0.0 ? p0.y() > ground + 0.3 : p0.y() < ground - 0.05) << p0.y();
      // The plan starts where the planner starts.
      EXPECT_LT((planner.nominal()->position[0] - planner.start()).norm(), 1e-12);
    }
  }
}

// PlannerGroundProfile against hand-computed heights: linear between the samples; beyond them
// the ground fit continued from the end sample's height up to the ROI bounds, held beyond; a
// fit that is not finite where it is needed, or bad samples, leave the profile empty.
TEST(PlannerGround, FollowsTheGroundFitBeyondTheScannedSamples) {
  const double xs[] = {4.0, 6.0, 8.0};
  const double ys[] = {0.0, 0.5, 1.5};
  TerrainSurface fit;  // y = 0.7 clamp(x, 5, 12) - 3 (no pit): 0.7 per metre beyond x = 8
  fit.a = 0.7;
  fit.b = -3.0;
  fit.x1 = 5.0;
  fit.x2 = 12.0;
  fit.d = 0.0;
  TerrainProfile p;
  ASSERT_TRUE(PlannerGroundProfile(xs, ys, 3, fit, 3.0, 11.0, &p));
  EXPECT_NEAR(p.Height(5.0), 0.25, 1e-12);  // between samples
  EXPECT_NEAR(p.Height(7.0), 1.0, 1e-12);
  EXPECT_NEAR(p.Height(9.0), 1.5 + 0.7, 1e-12);   // beyond the last sample: the fit's slope
  EXPECT_NEAR(p.Height(11.0), 1.5 + 2.1, 1e-12);  // to the ROI's end
  EXPECT_NEAR(p.Height(13.0), 1.5 + 2.1, 1e-12);  // held beyond it
  EXPECT_NEAR(p.Height(3.5), 0.0, 1e-12);         // before the first: the fit is flat there
  fit.x1 = 2.0;  // a ramp down to the ROI's start: followed before the first sample too
  ASSERT_TRUE(PlannerGroundProfile(xs, ys, 3, fit, 3.0, 11.0, &p));
  EXPECT_NEAR(p.Height(3.5), -0.35, 1e-12);
  EXPECT_NEAR(p.Height(2.0), -0.7, 1e-12);  // held below x_min = 3
  fit.c = 0.0;                              // not finite (eq. 8 needs c > 0)
  EXPECT_FALSE(PlannerGroundProfile(xs, ys, 3, fit, 3.0, 11.0, &p));
  EXPECT_TRUE(p.empty());
  fit.c = 1.0;
  ASSERT_TRUE(PlannerGroundProfile(xs, ys, 3, fit, 3.0, 11.0, &p));
  EXPECT_FALSE(PlannerGroundProfile(xs, ys, 1, fit, 3.0, 11.0, &p));
  EXPECT_TRUE(p.empty());
  EXPECT_FALSE(PlannerGroundProfile(xs, ys, 3, fit, 3.0, 11.0, nullptr));
}

// The scanner on the cab does not reach the far part of a 35 deg slope: the trench profile's
// samples end metres short of the ROI's end. There the planner's ground follows the simulated
// slope (within the fit's error) where holding the last sample's height would lie far below it
// (0.7 m per metre).
TEST(PlannerGround, ASteepSlopeBeyondTheScanFollowsTheTerrain) {
  sim::TerrainSpec ts;
  ts.slope = 35.0 * kPi / 180.0;
  ts.pit_depth = 0.5;
  sim::Terrain terrain;
  ASSERT_TRUE(sim::Terrain::Make(ts, &terrain).ok());
  const Model& model = ExampleModel();
  DigTaskExtractor extractor;
  ASSERT_TRUE(extractor.Init(model.dig_task, 40000).ok());
  DigTask task;
  ASSERT_EQ(extractor.Extract(ScanOf(terrain), &task), TerrainFeatureStatus::kOk);
  const TerrainFeatureExtractor& trench = extractor.trench();
  std::vector<double> xs, ys;
  for (int i = 0; i < trench.profile_size(); ++i) {
    xs.push_back(trench.profile_x(i));
    ys.push_back(trench.profile_y(i));
  }
  const double x_last = xs.back(), x_max = model.dig_task.extractor.x_max;
  ASSERT_LT(x_last, x_max - 1.5);  // the case it claims: 1.5 m and more unseen
  TerrainProfile ground;
  ASSERT_TRUE(PlannerGroundProfile(xs.data(), ys.data(), static_cast<int>(xs.size()),
                                   task.ground.surface, model.dig_task.extractor.x_min, x_max,
                                   &ground));
  for (double x = x_last + 0.1; x <= x_max; x += 0.1) {
    const double beyond = x - x_last;
    // Within the fit's gradient error (0.12, about 4 deg at 35 deg; the fit reads 33 deg) + 3 cm
    EXPECT_LT(std::abs(ground.Height(x) - terrain.Height(x)), 0.12 * beyond + 0.03) << x;
    EXPECT_GT(terrain.Height(x) - ys.back(), 0.6 * beyond) << x;  // held flat: far below
  }
}

// planner.min_cut_area: a plan that cuts A < min_cut_area of the scanned ground is deepened:
// each point below the ground by min(d, its depth), ramped in from u = 0.2 to 0.35, with the
// offset d that makes the deepened plan cut min_cut_area (CutArea measured here on the preview),
// at most 0.3 m; points above the ground stay; the preview is the deepened plan and, without
// modulation, the dig commands it; a minimum below the plan's own cut changes nothing.
TEST(PlannerCut, MinCutAreaDeepensAPlanThatCutsLess) {
  Model model = ExampleModel();
  const PlannerInput now = Sensors(model, 0.0, Vec3(0.3, -1.5, -3.0), Vec3::Zero());
  Planner plain;
  ASSERT_TRUE(plain.Init(model).ok());
  ASSERT_EQ(plain.Begin(FlatScan(), now, 0), PlannerState::kDigging);
  const NominalPlan& base = *plain.nominal();
  const auto points = static_cast<std::size_t>(base.steps) + 1;
  const double a0 = plain.plan_cut_area();
  EXPECT_EQ(a0, CutArea(*plain.profile(), base.position.data(), points));
  ASSERT_GT(a0, 0.2);  // the example's plan digs into the flat scan
  EXPECT_EQ(plain.plan_deepening(), 0.0);
  int below = 0;  // points of the deepened part of the plan below the ground
  for (const double factor : {1.2, 3.0, 0.8}) {
    model.planner.min_cut_area = factor * a0;
    Planner p;
    ASSERT_TRUE(p.Init(model).ok());
    ASSERT_EQ(p.Begin(FlatScan(), now, 0), PlannerState::kDigging);
    EXPECT_EQ(p.plan_cut_area(), a0);
    const double deepening = p.plan_deepening();
    const NominalPlan& plan = *p.nominal();
    const double cut = CutArea(*plain.profile(), plan.position.data(), points);
    if (factor < 1.0) {
      EXPECT_EQ(deepening, 0.0);
    } else if (factor == 1.2) {  // reachable: the preview cuts the minimum
      EXPECT_GT(deepening, 0.01);
      EXPECT_LT(deepening, 0.3);
      EXPECT_NEAR(cut, model.planner.min_cut_area, 1e-4 * a0);
    } else {  // 3x is out of reach: the largest offset, and it still cuts less
      EXPECT_NEAR(deepening, 0.3, 1e-6);
      EXPECT_LT(cut, model.planner.min_cut_area);
      EXPECT_GT(cut, a0 * 1.2);
    }
    // PlannerOptions::min_cut_depth_factor 3: each point may go three times its depth down,
    // so the same minimum cuts at least as much, with a smaller offset where both reach it.
    Planner steep;
    steep.options().min_cut_depth_factor = 3.0;
    ASSERT_TRUE(steep.Init(model).ok());
    ASSERT_EQ(steep.Begin(FlatScan(), now, 0), PlannerState::kDigging);
    const NominalPlan& steep_plan = *steep.nominal();
    const double steep_cut = CutArea(*plain.profile(), steep_plan.position.data(), points);
    EXPECT_GE(steep_cut, cut - 1e-4 * a0);
    EXPECT_LE(steep.plan_deepening(), deepening + 1e-6);
    int shallow = 0;  // deepened points where the factor changes the drop (the check can fail)
    for (std::size_t k = 0; k < points; ++k) {
      const Vec2& q = base.position[k];
      const double u = static_cast<double>(k) / base.steps;
      const double ramp = std::clamp((u - 0.2) / 0.15, 0.0, 1.0);
      const double h = plain.profile()->Height(q.x());
      const double y = h > q.y() ? q.y() - ramp * std::min(deepening, h - q.y()) : q.y();
      const double d3 = steep.plan_deepening();
      const double y3 = h > q.y() ? q.y() - ramp * std::min(d3, 3.0 * (h - q.y())) : q.y();
      ASSERT_NEAR(steep_plan.position[k].y(), y3, 1e-12) << k;
      if (ramp > 0.0 && h > q.y() && h - q.y() < d3) ++shallow;
      if (deepening == 0.0) {
        ASSERT_EQ(plan.position[k], q) << k;
      } else {
        ASSERT_EQ(plan.position[k].x(), q.x()) << k;
        ASSERT_NEAR(plan.position[k].y(), y, 1e-12) << k;
      }
      if (ramp == 1.0 && h > q.y() + 0.05) ++below;
    }
    if (steep.plan_deepening() > 0.0) {
      EXPECT_GT(shallow, 10);
    }
    // Without modulation the dig commands the deepened preview.
    Vec3 pose = p.start_pose();
    for (int k = 1; k <= plan.steps; ++k) {
      const PlannerOutput& out = p.Step(Sensors(model, 0.01 * k, pose, Vec3::Zero()));
      ASSERT_NE(out.state, PlannerState::kFault) << PlannerReasonName(out.reason) << " at " << k;
      ASSERT_LT((out.tip_target - plan.position[static_cast<std::size_t>(k)]).norm(), 1e-9) << k;
      if (out.state == PlannerState::kDone) break;
    }
    EXPECT_EQ(p.state(), PlannerState::kDone);
  }
  EXPECT_GT(below, 100);  // the check above saw a deepened drag
  for (const double bad : {0.5, 101.0, std::nan("")}) {
    Planner p;
    p.options().min_cut_depth_factor = bad;
    const Status st = p.Init(model);
    EXPECT_FALSE(st.ok()) << bad;
    EXPECT_NE(st.message().find("min_cut_depth_factor"), std::string::npos) << st.ToString();
  }
}

// The example model with a bucket schedule like the scripted expert's lever (phi - th2 from
// -0.6 rad at the start to -2.4 rad at the end, a little steeper on slopes).
const Model& ScheduledModel() {
  static const Model m = [] {
    Model out = ExampleModel();
    BucketSchedule& b = out.trajectory.bucket_schedule;
    b.knots = 9;
    for (int k = 0; k < b.knots; ++k) b.coefficients.row(k) << -0.6 - 1.8 * k / 8.0, -0.1, 0.0;
    return out;
  }();
  return m;
}

// planner.max_bucket_rate bounds the commanded bucket angle's change per step (rate x dt)
// wherever a reachable angle exists; without it (0) the bucket schedule (1.8 rad over the 8 s
// dig) turns faster than the 0.1 rad/s limit, so the bound is what holds it. (The Sec. III-C rule
// on this pit start wants an angle beyond the bucket's stop from the first step: it rides at
// the stop, UnreachableStartAndTargetFault.)
TEST_F(PlannerTest, BucketRateLimitBoundsTheCommandedAngle) {
  const auto largest_step = [this](double rate, int* unreachable) {
    Model m = ScheduledModel();
    m.planner.max_bucket_rate = rate;
    EXPECT_TRUE(planner_.Init(m).ok());
    EXPECT_EQ(Begin(0), PlannerState::kDigging);
    double phi = planner_.output().phi, worst = 0.0;
    *unreachable = 0;
    for (int k = 1; k <= 900 && planner_.state() == PlannerState::kDigging; ++k) {
      const PlannerOutput& out = StepWith(k, Vec3::Zero());
      if (out.state != PlannerState::kDigging) break;
      if (out.bucket == BucketAngleStatus::kNoReachableAngle) {
        ++*unreachable;  // at a joint stop: the nearest reachable angle, not rate-limited
      } else {
        worst = std::max(worst, std::abs(WrapAngle(out.phi - phi)));
      }
      phi = out.phi;
    }
    EXPECT_EQ(planner_.state(), PlannerState::kDone)
        << rate << ": " << PlannerReasonName(planner_.output().reason) << " at "
        << planner_.output().step;
    return worst;
  };
  int unreachable_free = 0, unreachable = 0;
  const double free = largest_step(0.0, &unreachable_free);
  const double limit = 0.1;  // [rad/s]
  const double bounded = largest_step(limit, &unreachable);
  EXPECT_GT(free, 2.0 * limit * 0.01);  // the schedule alone turns faster than the limit
  EXPECT_LE(bounded, limit * 0.01 + 1e-12);
  EXPECT_LT(unreachable_free, 100);
  EXPECT_LT(unreachable, 100);
}

// The two geometric faults, each from a set-up that produces it (no test produced either): a
// start point beyond the front's reach (start_unreachable at Begin, nothing commanded), and a
// goal beyond it, so that the plan's tooth leaves the workspace (target_unreachable, the last
// target held, rate zero). And the fault that was not one: the Sec. III-C rule without the
// bucket-rate limit on this pit start wants an angle past the bucket's stop from the first step
// and, more than the search's 1.6 rad from any reachable one at step 8, faulted
// target_unreachable with the tooth in reach; it now rides at the angle nearest the last.
TEST_F(PlannerTest, UnreachableStartAndTargetFault) {
  Model far = ExampleModel();
  far.trajectory.start_model.coefficients(0, 0) = 25.0;  // p0.x about 25 m: beyond the reach
  ASSERT_TRUE(planner_.Init(far).ok());
  const Vec3 before = planner_.output().theta_target;
  EXPECT_EQ(Begin(0), PlannerState::kFault);
  EXPECT_EQ(planner_.output().reason, PlannerReason::kStartUnreachable);
  EXPECT_EQ(planner_.output().theta_target, before);
  EXPECT_GT(planner_.start().x(), 20.0);

  Model out_of_reach = ExampleModel();
  out_of_reach.trajectory.goal = Vec2(25.0, 0.0);
  ASSERT_TRUE(planner_.Init(out_of_reach).ok());
  ASSERT_EQ(Begin(0), PlannerState::kDigging);
  const Kinematics& kin = *planner_.kinematics();
  Vec3 last = planner_.output().theta_target;
  int k = 1;
  for (; k <= 800; ++k) {
    const PlannerOutput& out = StepWith(k, Vec3::Zero());
    if (out.state != PlannerState::kDigging) break;
    last = out.theta_target;
  }
  EXPECT_EQ(planner_.state(), PlannerState::kFault);
  EXPECT_EQ(planner_.output().reason, PlannerReason::kTargetUnreachable);
  EXPECT_EQ(planner_.output().theta_target, last);
  EXPECT_EQ(planner_.output().theta_d_target, Vec3::Zero());
  // The tooth had gone out past the reach (about 11.4 m from the boom pivot on the ground).
  EXPECT_GT(kin.Forward(last).x(), 9.0) << k;

  Model unlimited = ExampleModel();
  unlimited.planner.max_bucket_rate = 0.0;
  ASSERT_TRUE(planner_.Init(unlimited).ok());
  ASSERT_EQ(Begin(0), PlannerState::kDigging);
  int riding = 0;
  for (k = 1; k <= 900 && planner_.state() == PlannerState::kDigging; ++k) {
    const PlannerOutput& out = StepWith(k, Vec3::Zero());
    riding += out.bucket == BucketAngleStatus::kNoReachableAngle;
    if (out.state == PlannerState::kDigging || out.state == PlannerState::kDone) {
      ASSERT_LT(
          (planner_.kinematics()->Forward(out.theta_target).head<2>() - out.tip_target).norm(),
          1e-9)
          << k;
    }
  }
  EXPECT_EQ(planner_.state(), PlannerState::kDone)
      << PlannerReasonName(planner_.output().reason) << " at " << planner_.output().step;
  EXPECT_GT(riding, 8);
}

// With a schedule the commanded attitude is the schedule's, phi - th2 of the joint targets
// (forward kinematics) = BucketSchedule::Predict(step / steps, T), from the start pose on; the
// tooth still follows the plan; with PlannerOptions::bucket_rule the rule's angle is back.
TEST(PlannerSchedule, CommandsTheModelsBucketScheduleUnlessTheRuleIsAsked) {
  const Model& model = ScheduledModel();
  for (const bool rule : {false, true}) {
    Planner planner;
    ASSERT_TRUE(planner.Init(model).ok());
    planner.options().bucket_rule = rule;
    const PlannerInput now = Sensors(model, 0.0, Vec3(0.3, -1.5, -3.0), Vec3::Zero());
    ASSERT_EQ(planner.Begin(FlatScan(), now, 0), PlannerState::kDigging);
    EXPECT_EQ(planner.bucket_scheduled(), !rule);
    const BucketSchedule& b = model.trajectory.bucket_schedule;
    const Kinematics& kin = *planner.kinematics();
    const TaskParams t = planner.task();
    const int n = planner.nominal()->steps;
    auto attitude_error = [&](const Vec3& theta, int k) {
      const double rel = kin.Forward(theta).z() - theta.y();
      return std::abs(std::remainder(rel - b.Predict(static_cast<double>(k) / n, t), 2.0 * kPi));
    };
    double worst = attitude_error(planner.start_pose(), 0);
    const Vec3 pose = planner.start_pose();
    int k = 1;
    for (; k <= n; ++k) {
      const PlannerOutput& out = planner.Step(Sensors(model, 0.01 * k, pose, Vec3::Zero()));
      ASSERT_NE(out.state, PlannerState::kFault) << PlannerReasonName(out.reason) << " at " << k;
      ASSERT_LT((kin.Forward(out.theta_target).head<2>() - out.tip_target).norm(), 1e-9) << k;
      ASSERT_LT((out.tip_target - planner.nominal()->position[static_cast<std::size_t>(k)]).norm(),
                1e-9);
      if (out.bucket == BucketAngleStatus::kOk) {
        worst = std::max(worst, attitude_error(out.theta_target, k));
      }
      if (out.state == PlannerState::kDone) break;
    }
    EXPECT_EQ(k, n);
    if (rule) {
      EXPECT_GT(worst, 0.1);  // the Sec. III-C rule does not follow the lever schedule
    } else {
      EXPECT_LT(worst, 1e-8);
    }
  }
}

// A slower dig (dmp.tau 12 s instead of 8, xcv-eval --tau): the DMP's temporal scaling traces
// the same path in 1200 steps instead of 800 (up to the discretisation at dt = 0.01), deepened
// alike, and the bucket schedule, which runs on the dig's progress, gives the same attitude at
// the same point of the path.
TEST(PlannerSchedule, ASlowerDigTracesTheSamePath) {
  Model fast = ScheduledModel();
  fast.planner.min_cut_area = 10.0;  // deepened too
  Model slow = fast;
  slow.trajectory.dmp.tau = 12.0;
  Planner a, b;
  ASSERT_TRUE(a.Init(fast).ok());
  ASSERT_TRUE(b.Init(slow).ok());
  const PlannerInput now = Sensors(fast, 0.0, Vec3(0.3, -1.5, -3.0), Vec3::Zero());
  ASSERT_EQ(a.Begin(FlatScan(), now, 0), PlannerState::kDigging);
  ASSERT_EQ(b.Begin(FlatScan(), now, 0), PlannerState::kDigging);
  ASSERT_EQ(a.nominal()->steps, 800);
  ASSERT_EQ(b.nominal()->steps, 1200);
  EXPECT_GT(a.plan_deepening(), 0.0);
  EXPECT_NEAR(b.plan_deepening(), a.plan_deepening(), 1e-3);
  double worst = 0.0;
  for (int k = 0; k <= 1200; ++k) {
    const double q = 800.0 * k / 1200.0;  // the same progress on the fast plan
    const auto i = static_cast<std::size_t>(std::min(799.0, std::floor(q)));
    const Vec2 p =
        a.nominal()->position[i] +
        (q - static_cast<double>(i)) * (a.nominal()->position[i + 1] - a.nominal()->position[i]);
    worst = std::max(worst, (b.nominal()->position[static_cast<std::size_t>(k)] - p).norm());
  }
  EXPECT_LT(worst, 5e-3);
  EXPECT_GT(worst, 0.0);  // two discretisations, not one plan
  std::printf("planner: tau 12 s against 8 s, the same path to %.2f mm\n", 1e3 * worst);
}

// The Sec. III-C rule (the example model has no bucket schedule), the schedule, and the
// schedule with a deepened plan (planner.min_cut_area far above the plan's cut); all with the
// tracking relief; and the schedule with the shipped model's force lead, force blend, onset and
// recovery (the example model's planner section leaves them at the paper's 0 / 1).
enum Variant { kRule = 0, kScheduled, kDeepened, kShippedPlanner };
std::array<Model, 4> PlannerVariants() {
  std::array<Model, 4> m = {ExampleModel(), ScheduledModel(), ScheduledModel(), ScheduledModel()};
  for (Model& model : m) model.planner.tracking_relief = 0.05;
  m[kDeepened].planner.min_cut_area = 10.0;
  PlannerParams& shipped = m[kShippedPlanner].planner;
  shipped.force_lead = 0.1;
  shipped.force_lead_filter = 0.05;
  shipped.force_blend = 0.5;
  shipped.modulation_onset = 0.9;
  shipped.recovery_time = 0.5;
  shipped.recovery_band = 0.6;
  return m;
}

// The Sec. III-C rule as the planner wires it, replayed step by step from public parts: the
// profile carved from each target to the next (a copy carved here must equal the planner's
// node for node), the heading of the deepened plan's velocity (the network's plus the
// deepening offset's rate: nominal()->velocity, since nothing modulates), the last angle
// commanded. Without the bucket-rate limit every step whose angle the rule found reachable
// commands exactly BucketAngle's answer. A planner that did not carve, did not move its last
// tip or headed along the network's plan alone fails (the runtime audit: each changed phi by
// 0.17-0.71 rad and no test saw it); the network's heading (a second planner's, not deepened)
// is checked to give other angles on some of these steps.
TEST(PlannerRule, CommandsTheRulesAngleOnTheCarvedProfileAlongTheDeepenedPlan) {
  Model m = ExampleModel();
  m.planner.max_bucket_rate = 0.0;
  Model deep = m;
  deep.planner.min_cut_area = 5.0;  // more than the plan cuts: deepened, the offset has a rate
  m.planner.min_cut_area = 0.0;
  const PlannerInput begin = Sensors(m, 0.0, Vec3(0.3, -1.5, -3.0), Vec3::Zero());
  Planner network;  // the same dig not deepened: the network's velocities
  network.options().bucket_rule = true;
  ASSERT_TRUE(network.Init(m).ok());
  ASSERT_EQ(network.Begin(FlatScan(), begin, 0), PlannerState::kDigging);
  ASSERT_EQ(network.plan_deepening(), 0.0);
  Planner p;
  p.options().bucket_rule = true;
  ASSERT_TRUE(p.Init(deep).ok());
  ASSERT_EQ(p.Begin(FlatScan(), begin, 0), PlannerState::kDigging);
  ASSERT_FALSE(p.bucket_scheduled());
  ASSERT_GT(p.plan_deepening(), 0.0);
  const Kinematics& kin = *p.kinematics();
  const CollisionTriangle triangle = CollisionTriangle::FromBucket(m.machine.bucket);
  auto carved = std::make_unique<TerrainProfile>(*p.profile());
  Vec2 last_tip = p.output().tip_target;
  double last_phi = p.output().phi;
  Vec3 pose = p.start_pose();
  int compared = 0, heading_matters = 0;
  for (int k = 1; k <= 800; ++k) {
    const PlannerOutput& out = p.Step(Sensors(m, 0.01 * k, pose, Vec3::Zero()));
    ASSERT_TRUE(out.state == PlannerState::kDigging || out.state == PlannerState::kDone)
        << k << ": " << PlannerReasonName(out.reason);
    ASSERT_TRUE(carved->Carve(last_tip, out.tip_target)) << k;
    for (int i = 0; i < carved->nodes(); ++i) {
      ASSERT_EQ(carved->node_height(i), p.profile()->node_height(i)) << k << " node " << i;
    }
    const auto step = static_cast<std::size_t>(k);
    const BucketAngleResult want =
        BucketAngle(out.tip_target, p.nominal()->velocity[step], last_phi, *carved, triangle,
                    p.options().bucket, &kin);
    if (out.bucket == BucketAngleStatus::kOk) {
      ASSERT_EQ(want.status, BucketAngleStatus::kOk) << k;
      ASSERT_EQ(out.phi, want.phi) << k;
      ++compared;
      const BucketAngleResult plain =
          BucketAngle(out.tip_target, network.nominal()->velocity[step], last_phi, *carved,
                      triangle, p.options().bucket, &kin);
      heading_matters += plain.phi != want.phi;  // by the bisection's 1e-5 rad, mostly
    }
    last_tip = out.tip_target;
    last_phi = out.phi;
    pose = out.theta_target;
    if (out.state == PlannerState::kDone) break;
  }
  EXPECT_GT(compared, 400);
  EXPECT_GT(heading_matters, 0) << "the deepening's rate never turned the rule's answer";
}

TEST_F(PlannerTest, BeginAndStepDoNotAllocate) {
  // Every variant, modulating (the force below is 1.4 x the threshold for the first 3 s), then
  // recovering where it can (0.2 x from there on, below the shipped recovery band).
  const std::array<Model, 4> variants = PlannerVariants();
  for (int v = kRule; v <= kShippedPlanner; ++v) {
    const Model* model = &variants[static_cast<std::size_t>(v)];
    Planner planner;
    ASSERT_TRUE(planner.Init(*model).ok());
    const PlannerInput now = Sensors(*model, 0.0, Vec3(0.3, -1.5, -3.0), Vec3::Zero());
    ASSERT_EQ(planner.Begin(FlatScan(), now, 1), PlannerState::kDigging);  // warm
    const Vec3 pose = planner.start_pose();
    planner.Reset();
    // Inputs precomputed: constructing them allocates nothing either, but keep the guard
    // honest.
    std::vector<PlannerInput> inputs;
    for (int k = 1; k <= 820; ++k) {
      const Vec3 soil = k <= 300 ? Vec3(0.7e5, 0.2e5, 0.0) : Vec3(0.1e5, 0.03e5, 0.0);
      inputs.push_back(Sensors(*model, 0.01 * k, pose, soil));
    }
    int modulated = 0, recovering = 0;  // steps with a coupling term above / below the band
    testing::AllocationGuard guard;
    planner.Begin(FlatScan(), now, 1);
    for (const PlannerInput& in : inputs) {
      const PlannerOutput& out = planner.Step(in);
      if (out.coupling.norm() > 0.0) {
        ++(out.f_modulation < 0.6 * out.f_threshold ? recovering : modulated);
      }
    }
    EXPECT_EQ(guard.allocations(), 0u);
    EXPECT_GT(modulated, 50) << v;
    EXPECT_EQ(recovering > 0, v == kShippedPlanner) << v;  // the recovery term ran, guarded
    EXPECT_EQ(planner.state(), PlannerState::kDone) << PlannerReasonName(planner.output().reason);
    EXPECT_EQ(planner.bucket_scheduled(), v != kRule);
    EXPECT_EQ(planner.plan_deepening() > 0.0, v == kDeepened);
  }
}

// Randomised sensor streams and scans (firmware contract: defined behaviour on any input). Over
// seeded random digs of every PlannerVariants(): soil wrenches up to 3 x the threshold (1.5 x in the clean digs), joint motion around the
// start pose, and on a few percent of the steps a corrupted sample (NaN / Inf / 1e300 in a random
// angle, rate or pressure, an angle far outside its limit, a negative or huge pressure, time
// repeated, going back, jumping or advancing by 1e-9 s), a second Begin or a Reset mid-dig; one dig
// in four runs clean to its end, one in eight starts from a corrupted scan. After every call: the
// state is one of the five and its reason has a name; every output is finite; the rate feed-forward
// is zero outside kDigging; once a Begin has succeeded the joint targets are inside the joint
// limits and the target's tooth is the forward kinematics of the joint targets; kDone, kRetreat and
// kFault hold their target and state until Begin or Reset; nothing allocates.
TEST(PlannerRobustness, RandomisedInputsKeepEveryOutputDefined) {
  const std::array<Model, 4> variants = PlannerVariants();
  std::mt19937_64 rng(20261222);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  const auto pick = [&](int n) { return static_cast<int>(unit(rng) * n) % n; };
  const double odd[] = {std::nan(""), HUGE_VAL, -HUGE_VAL, 1e300, -1e300};
  int steps = 0, faults = 0, retreats = 0, done = 0, begun = 0;
  for (const Model& variant : variants) {
    const Model* model = &variant;
    Planner planner;
    ASSERT_TRUE(planner.Init(*model).ok());
    const Kinematics& kin = *planner.kinematics();
    const JointLimits& lim = model->machine.joint_limits;
    const JointRange ranges[3] = {lim.boom, lim.arm, lim.bucket};
    bool targets_set = false;
    for (int dig = 0; dig < 40; ++dig) {
      // The scan: the flat one, or one corrupted copy of it (made before the guard).
      TerrainPoints scan = FlatScan();
      if (dig % 8 == 7) {
        switch (pick(4)) {
          case 0:
            scan(pick(static_cast<int>(scan.rows())), pick(3)) = odd[pick(5)];
            break;
          case 1:
            scan *= 1e6;
            break;
          case 2:
            scan = scan.topRows(3).eval();
            break;
          default:
            scan.rowwise() = scan.row(0);
            break;
        }
      }
      double t = 0.0;
      PlannerInput in = Sensors(*model, t, Vec3(0.3, -1.5, -3.0), Vec3::Zero());
      planner.Reset();
      PlannerState st;
      {
        testing::AllocationGuard guard;
        st = planner.Begin(scan, in, pick(2));
        ASSERT_EQ(guard.allocations(), 0u);
      }
      if (st == PlannerState::kDigging) ++begun;
      targets_set = targets_set || st == PlannerState::kDigging;
      const Vec3 pose = st == PlannerState::kDigging ? planner.start_pose() : in.theta;
      const double fth = planner.output().f_threshold * kForceScale;
      Vec3 wobble = Vec3::Zero();
      PlannerOutput held = planner.output();
      // One dig in four runs clean to its end (kDone), the others corrupt 4 % of their steps.
      const bool clean = dig % 4 == 0;
      for (int k = 0; k < (clean ? 820 : 300); ++k) {
        t += 0.01;
        for (int j = 0; j < 3; ++j) wobble(j) = 0.98 * wobble(j) + 0.004 * (unit(rng) - 0.5);
        const double angle = 2.0 * kPi * unit(rng);
        const double scale = (clean ? 1.5 : 3.0) * fth * unit(rng);  // retreat above 2 F_th
        const Vec3 f(scale * std::cos(angle), scale * std::sin(angle), 0.0);
        in = Sensors(*model, t, pose + wobble, f);
        for (int j = 0; j < 3; ++j) in.theta_d(j) = 0.2 * (unit(rng) - 0.5);
        if (!clean && unit(rng) < 0.04) {
          switch (pick(9)) {
            case 0:
              in.theta(pick(3)) = odd[pick(5)];
              break;
            case 1:
              in.theta_d(pick(3)) = odd[pick(5)];
              break;
            case 2:
              in.pressure[static_cast<std::size_t>(pick(6))] = odd[pick(5)];
              break;
            case 3:
              in.theta(pick(3)) += unit(rng) < 0.5 ? -4.0 : 4.0;
              break;
            case 4:
              in.pressure[static_cast<std::size_t>(pick(6))] = unit(rng) < 0.5 ? -1e7 : 1e12;
              break;
            case 5:
              in.time = t - 0.01;
              break;
            case 6:
              in.time = t - 0.5;
              break;
            case 7:
              in.time = t + 1.0;
              break;
            default:
              in.time = t - 0.01 + 1e-9;
              break;
          }
        }
        const PlannerState before = planner.state();
        const double u = clean ? 1.0 : unit(rng);
        {
          testing::AllocationGuard guard;
          if (u < 0.005) {
            planner.Reset();
          } else if (u < 0.01) {
            targets_set = planner.Begin(scan, in, 1) == PlannerState::kDigging || targets_set;
          } else {
            planner.Step(in);
          }
          ASSERT_EQ(guard.allocations(), 0u);
        }
        ++steps;
        const PlannerOutput& out = planner.output();
        const PlannerState s = out.state;
        ASSERT_STRNE(PlannerStateName(s), "unknown");
        ASSERT_STRNE(PlannerReasonName(out.reason), "unknown");
        if (s == PlannerState::kDigging) {
          ASSERT_EQ(out.reason, PlannerReason::kNone);
        }
        if (s == PlannerState::kFault) {
          ASSERT_NE(out.reason, PlannerReason::kNone);
        }
        ASSERT_TRUE(out.theta_target.allFinite() && out.theta_d_target.allFinite() &&
                    out.tip_target.allFinite() && out.coupling.allFinite())
            << "dig " << dig << " step " << k;
        ASSERT_TRUE(std::isfinite(out.phi) && std::isfinite(out.f_xcv) &&
                    std::isfinite(out.f_modulation) && std::isfinite(out.f_threshold) &&
                    std::isfinite(out.phase))
            << "dig " << dig << " step " << k << ": f_xcv " << out.f_xcv << " state "
            << PlannerStateName(s) << " " << PlannerReasonName(out.reason) << " before "
            << PlannerStateName(before) << " u " << u << " theta " << in.theta.transpose()
            << " rate " << in.theta_d.transpose() << " p " << in.pressure[0] << " "
            << in.pressure[1] << " " << in.pressure[2] << " " << in.pressure[3] << " "
            << in.pressure[4] << " " << in.pressure[5] << " t " << in.time;
        if (s != PlannerState::kDigging) {
          ASSERT_EQ(out.theta_d_target, Vec3::Zero());
        }
        ASSERT_EQ(out.has_target, targets_set) << "dig " << dig << " step " << k;
        if (targets_set) {
          const Vec3 rel = kin.Relative(out.theta_target);
          for (int j = 0; j < 3; ++j) {
            ASSERT_GE(rel(j), ranges[j].min - 1e-9) << j;
            ASSERT_LE(rel(j), ranges[j].max + 1e-9) << j;
          }
          ASSERT_LT((kin.Forward(out.theta_target).head<2>() - out.tip_target).norm(), 1e-9);
        }
        const bool latched = before == PlannerState::kDone || before == PlannerState::kRetreat ||
                             before == PlannerState::kFault;
        if (latched && u >= 0.01 && s != PlannerState::kFault) {
          ASSERT_EQ(s, before);  // kDone and kRetreat stay, or turn into a fault on bad input
        }
        if (latched && u >= 0.01) {
          ASSERT_EQ(out.theta_target, held.theta_target) << "dig " << dig << " step " << k;
          if (before == PlannerState::kFault) {
            ASSERT_EQ(out.reason, held.reason);
          }
        }
        if (s != before) {
          faults += s == PlannerState::kFault;
          retreats += s == PlannerState::kRetreat;
          done += s == PlannerState::kDone;
        }
        held = out;
      }
    }
  }
  std::printf("planner robustness: %d calls, %d digs begun, %d faults, %d retreats, %d done\n",
              steps, begun, faults, retreats, done);
  // The streams reach every end: a test that never faulted or retreated would prove little.
  EXPECT_GT(faults, 20);
  EXPECT_GT(retreats, 5);
  EXPECT_GT(begun, 80);
  EXPECT_GT(done, 10);
}

}  // namespace
}  // namespace xcv
