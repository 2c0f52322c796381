// Tests of the front kinematics against independent computations: a link-frame transform chain
// for the forward map and the cylinder lengths, finite differences for the Jacobian and the
// moment arms, virtual work for the torque map, and brute force over the joint box for the
// working range of the published machine.
#include "xcv/kinematics.h"

#include <cmath>
#include <cstdio>
#include <limits>
#include <memory>
#include <random>

#include <gtest/gtest.h>

#include "xcv/joint_plan.h"
#include "xcv/machine_config.h"
#include "xcv/types.h"

#include "support/alloc_guard.h"
#include "support/shipped_machine.h"

namespace xcv {
namespace {

constexpr double kDeg = kPi / 180.0;

const MachineConfig& Config() { return testing::ShippedMachine(); }

const Kinematics& Kin() {
  static const Kinematics kin(Config());
  return kin;
}

double Lerp(const JointRange& r, double t) { return r.min + t * (r.max - r.min); }

// Absolute angles of the grid point (i, j, k) of an n^3 grid over the joint-limit box.
Vec3 GridTheta(int i, int j, int k, int n) {
  const JointLimits& l = Config().joint_limits;
  const double d = static_cast<double>(n - 1);
  const Vec3 rel(Lerp(l.boom, i / d), Lerp(l.arm, j / d), Lerp(l.bucket, k / d));
  return Vec3(rel.x(), rel.x() + rel.y(), rel.x() + rel.y() + rel.z());
}

Vec3 RandomTheta(std::mt19937* rng) {
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const JointLimits& l = Config().joint_limits;
  const Vec3 rel(Lerp(l.boom, u(*rng)), Lerp(l.arm, u(*rng)), Lerp(l.bucket, u(*rng)));
  return Kin().Absolute(rel);
}

double AngleDiff(double a, double b) { return std::remainder(a - b, 2.0 * kPi); }

// Independent forward chain: link frames as rigid transforms (origin, rotation).
struct Chain {
  Vec2 p1, p2, p3, tooth, k_arm_frame_base;
  Mat2 r1, r2, r3;
};

Chain IndependentChain(const Vec3& th) {
  const MachineConfig& c = Config();
  Chain ch;
  ch.r1 = Rot2(th.x());
  ch.r2 = Rot2(th.y());
  ch.r3 = Rot2(th.z());
  ch.p1 = c.boom_foot;
  ch.p2 = ch.p1 + ch.r1 * Vec2(c.boom_length, 0.0);
  ch.p3 = ch.p2 + ch.r2 * Vec2(c.arm_length, 0.0);
  ch.tooth = ch.p3 + ch.r3 * c.bucket.tooth;
  ch.k_arm_frame_base = ch.p2 + ch.r2 * c.bucket_cylinder.base;
  return ch;
}

TEST(Kinematics, ForwardMatchesTransformChain) {
  const Kinematics& kin = Kin();
  const MachineConfig& c = Config();
  // Stretched straight out: tooth at P1 + (l1 + l2 + l3, 0).
  const Vec3 q0 = kin.Forward(Vec3::Zero());
  EXPECT_NEAR(q0.x(), c.boom_foot.x() + 6.45 + 3.2 + 1.85, 1e-12);
  EXPECT_NEAR(q0.y(), c.boom_foot.y(), 1e-12);
  EXPECT_EQ(q0.z(), 0.0);
  std::mt19937 rng(7);
  for (int n = 0; n < 500; ++n) {
    const Vec3 th = RandomTheta(&rng);
    const Chain ch = IndependentChain(th);
    const Vec3 q = kin.Forward(th);
    EXPECT_NEAR(q.x(), ch.tooth.x(), 1e-12);
    EXPECT_NEAR(q.y(), ch.tooth.y(), 1e-12);
    EXPECT_EQ(q.z(), th.z());  // phi is the absolute bucket angle, unwrapped
    const FrontPoints p = kin.Pivots(th);
    EXPECT_LT((p.boom_foot - ch.p1).norm(), 1e-12);
    EXPECT_LT((p.arm_pivot - ch.p2).norm(), 1e-12);
    EXPECT_LT((p.bucket_pivot - ch.p3).norm(), 1e-12);
    EXPECT_LT((p.tooth - ch.tooth).norm(), 1e-12);
    // The four-bar closes: |G K| = guide, |K H| = push, H = P3 + R(th3) push_pin, on its branch.
    const Vec2 g = ch.p2 + ch.r2 * c.bucket_linkage.guide_pivot;
    const Vec2 h = ch.p3 + ch.r3 * c.bucket_linkage.push_pin;
    EXPECT_LT((p.push_pin - h).norm(), 1e-12);
    EXPECT_NEAR((p.linkage_joint - g).norm(), c.bucket_linkage.guide_length, 1e-12);
    EXPECT_NEAR((p.linkage_joint - h).norm(), c.bucket_linkage.push_length, 1e-12);
    const Vec2 gh = h - g, gk = p.linkage_joint - g;
    EXPECT_GT(c.bucket_linkage.branch * (gh.x() * gk.y() - gh.y() * gk.x()), 0.0);
  }
}

TEST(Kinematics, RelativeAbsoluteAndLimits) {
  const Kinematics& kin = Kin();
  const Vec3 rel(0.3, -1.2, -0.7);
  const Vec3 abs = kin.Absolute(rel);
  EXPECT_LT((abs - Vec3(0.3, -0.9, -1.6)).norm(), 1e-15);
  EXPECT_LT((kin.Relative(abs) - rel).norm(), 1e-15);
  // IMUs may report angles wrapped into (-pi, pi]: relative angles are the same.
  EXPECT_LT((kin.Relative(abs + Vec3(0.0, 2 * kPi, -2 * kPi)) - rel).norm(), 1e-12);
  EXPECT_TRUE(kin.WithinJointLimits(abs));
  const JointLimits& l = Config().joint_limits;
  EXPECT_TRUE(kin.WithinJointLimits(kin.Absolute(Vec3(l.boom.max, l.arm.min, l.bucket.max))));
  EXPECT_FALSE(kin.WithinJointLimits(kin.Absolute(Vec3(l.boom.max + 1e-6, -1.0, -1.0))));
  EXPECT_FALSE(kin.WithinJointLimits(kin.Absolute(Vec3(0.0, l.arm.max + 1e-6, -1.0))));
  EXPECT_FALSE(kin.WithinJointLimits(kin.Absolute(Vec3(0.0, -1.0, l.bucket.min - 1e-6))));
  EXPECT_FALSE(kin.WithinJointLimits(Vec3(std::nan(""), 0.0, 0.0)));
}

TEST(Kinematics, InverseOfForwardOverTheJointBox) {
  const Kinematics& kin = Kin();
  constexpr int n = 25;
  double max_err = 0.0;
  int not_ok = 0;
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < n; ++j) {
      for (int k = 0; k < n; ++k) {
        const Vec3 th = GridTheta(i, j, k, n);
        Vec3 back(9, 9, 9);
        if (kin.Inverse(kin.Forward(th), &back) != IkStatus::kOk) {
          ++not_ok;
          continue;
        }
        max_err = std::max(max_err, (back - th).cwiseAbs().maxCoeff());
      }
    }
  }
  EXPECT_EQ(not_ok, 0);
  EXPECT_LT(max_err, 1e-9);
}

TEST(Kinematics, ForwardOfInverseOverTheWorkspace) {
  const Kinematics& kin = Kin();
  int ok = 0, total = 0;
  double max_err = 0.0;
  for (double x = 2.0; x <= 11.0; x += 0.25) {
    for (double y = -7.0; y <= 8.0; y += 0.25) {
      for (double phi = -5.5; phi <= 0.5; phi += 0.25) {
        ++total;
        const Vec3 q(x, y, phi);
        Vec3 th;
        const IkStatus s = kin.Inverse(q, &th);
        if (s == IkStatus::kUnreachable) continue;
        // Reached with or without respecting the limits: the pose must match exactly.
        const Vec3 back = kin.Forward(th);
        max_err = std::max(max_err, std::abs(back.x() - q.x()));
        max_err = std::max(max_err, std::abs(back.y() - q.y()));
        max_err = std::max(max_err, std::abs(AngleDiff(back.z(), q.z())));
        if (s == IkStatus::kOk) {
          ++ok;
          EXPECT_TRUE(kin.WithinJointLimits(th));
          // Another 2 pi representative of phi gives the same joint angles.
          Vec3 th2;
          ASSERT_EQ(kin.Inverse(q + Vec3(0.0, 0.0, 2 * kPi), &th2), IkStatus::kOk);
          EXPECT_LT((th2 - th).cwiseAbs().maxCoeff(), 1e-12);
        }
      }
    }
  }
  EXPECT_LT(max_err, 1e-9);
  EXPECT_GT(ok, total / 10);  // a good part of the box is workspace
}

TEST(Kinematics, InverseReportsLimitsUnreachableAndNonFinite) {
  const Kinematics& kin = Kin();
  const JointLimits& l = Config().joint_limits;
  // Reached only with the arm straighter than its limit (-20 deg relative).
  const Vec3 rel_out(0.2, -20.0 * kDeg, -60.0 * kDeg);
  Vec3 th;
  EXPECT_EQ(kin.Inverse(kin.Forward(kin.Absolute(rel_out)), &th), IkStatus::kOutsideJointLimits);
  EXPECT_LT((kin.Relative(th) - rel_out).cwiseAbs().maxCoeff(), 1e-9);  // diagnostic angles
  // Bucket opened beyond its limit, boom below its limit.
  EXPECT_EQ(kin.Inverse(kin.Forward(kin.Absolute(Vec3(0.2, -1.5, l.bucket.max + 0.1))), &th),
            IkStatus::kOutsideJointLimits);
  EXPECT_EQ(kin.Inverse(kin.Forward(kin.Absolute(Vec3(l.boom.min - 0.05, -1.5, -1.0))), &th),
            IkStatus::kOutsideJointLimits);
  // 20 m away, and a bucket pivot on top of the boom foot: no configuration at all.
  Vec3 untouched(1, 2, 3);
  EXPECT_EQ(kin.Inverse(Vec3(20.0, 0.0, -kPi / 2), &untouched), IkStatus::kUnreachable);
  const Vec2 p1 = Config().boom_foot;
  EXPECT_EQ(kin.Inverse(Vec3(p1.x() + Config().bucket.length, p1.y(), 0.0), &untouched),
            IkStatus::kUnreachable);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  EXPECT_EQ(kin.Inverse(Vec3(nan, 0.0, 0.0), &untouched), IkStatus::kNotFinite);
  EXPECT_EQ(kin.Inverse(Vec3(8.0, 0.0, inf), &untouched), IkStatus::kNotFinite);
  EXPECT_EQ(untouched, Vec3(1, 2, 3));
  EXPECT_STREQ(IkStatusName(IkStatus::kOutsideJointLimits), "outside_joint_limits");
}

TEST(Kinematics, JacobianMatchesCentralDifferences) {
  const Kinematics& kin = Kin();
  constexpr double h = 1e-6;
  std::mt19937 rng(11);
  for (int n = 0; n < 300; ++n) {
    const Vec3 th = RandomTheta(&rng);
    const Mat3 j = kin.Jacobian(th);
    Mat3 fd;
    for (int c = 0; c < 3; ++c) {
      Vec3 d = Vec3::Zero();
      d(c) = h;
      fd.col(c) = (kin.Forward(th + d) - kin.Forward(th - d)) / (2 * h);
    }
    EXPECT_LT((j - fd).norm(), 1e-6 * j.norm()) << "theta " << th.transpose();
  }
}

TEST(Kinematics, CylinderLengthsMatchAttachmentGeometry) {
  const Kinematics& kin = Kin();
  const MachineConfig& c = Config();
  std::mt19937 rng(3);
  for (int n = 0; n < 300; ++n) {
    const Vec3 th = RandomTheta(&rng);
    const Chain ch = IndependentChain(th);
    const Vec3 len = kin.CylinderLengths(th);
    const Vec2 boom_rod = ch.p1 + ch.r1 * c.boom_cylinder.rod_end;
    EXPECT_NEAR(len.x(), (boom_rod - c.boom_cylinder.base).norm(), 1e-12);
    const Vec2 arm_base = ch.p1 + ch.r1 * c.arm_cylinder.base;
    const Vec2 arm_rod = ch.p2 + ch.r2 * c.arm_cylinder.rod_end;
    EXPECT_NEAR(len.y(), (arm_rod - arm_base).norm(), 1e-12);
    EXPECT_NEAR(len.z(), (kin.Pivots(th).linkage_joint - ch.k_arm_frame_base).norm(), 1e-12);
    // Inside the stroke everywhere inside the joint limits.
    EXPECT_GE(len.x(), c.boom_cylinder.min_length);
    EXPECT_LE(len.x(), c.boom_cylinder.max_length);
    EXPECT_GE(len.y(), c.arm_cylinder.min_length);
    EXPECT_LE(len.y(), c.arm_cylinder.max_length);
    EXPECT_GE(len.z(), c.bucket_cylinder.min_length);
    EXPECT_LE(len.z(), c.bucket_cylinder.max_length);
  }
}

TEST(Kinematics, CylinderLengthsRoundTripOverTheJointBox) {
  const Kinematics& kin = Kin();
  constexpr int n = 25;
  double max_angle_err = 0.0, max_len_err = 0.0;
  int not_ok = 0;
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < n; ++j) {
      for (int k = 0; k < n; ++k) {
        const Vec3 th = GridTheta(i, j, k, n);
        const Vec3 len = kin.CylinderLengths(th);
        Vec3 back;
        if (kin.JointAnglesFromCylinderLengths(len, &back) != IkStatus::kOk) {
          ++not_ok;
          continue;
        }
        max_angle_err = std::max(max_angle_err, (back - th).cwiseAbs().maxCoeff());
        max_len_err =
            std::max(max_len_err, (kin.CylinderLengths(back) - len).cwiseAbs().maxCoeff());
      }
    }
  }
  EXPECT_EQ(not_ok, 0);
  EXPECT_LT(max_angle_err, 1e-9);
  EXPECT_LT(max_len_err, 1e-9);
}

TEST(Kinematics, CylinderLengthInverseReportsFailures) {
  const Kinematics& kin = Kin();
  const Vec3 mid = kin.CylinderLengths(kin.Absolute(Vec3(0.2, -1.5, -1.0)));
  Vec3 th(1, 2, 3);
  EXPECT_EQ(kin.JointAnglesFromCylinderLengths(Vec3(10.0, mid.y(), mid.z()), &th),
            IkStatus::kUnreachable);
  EXPECT_EQ(kin.JointAnglesFromCylinderLengths(Vec3(mid.x(), 0.1, mid.z()), &th),
            IkStatus::kUnreachable);
  EXPECT_EQ(kin.JointAnglesFromCylinderLengths(Vec3(mid.x(), mid.y(), 6.0), &th),
            IkStatus::kUnreachable);
  EXPECT_EQ(kin.JointAnglesFromCylinderLengths(Vec3(mid.x(), std::nan(""), mid.z()), &th),
            IkStatus::kNotFinite);
  EXPECT_EQ(th, Vec3(1, 2, 3));
  // Boom raised 4 deg beyond its limit: assemblable, but outside the limits.
  const JointLimits& l = Config().joint_limits;
  const Vec3 rel_out(l.boom.max + 4 * kDeg, -1.5, -1.0);
  const Vec3 len_out = kin.CylinderLengths(kin.Absolute(rel_out));
  EXPECT_EQ(kin.JointAnglesFromCylinderLengths(len_out, &th), IkStatus::kOutsideJointLimits);
  EXPECT_LT((kin.Relative(th) - rel_out).cwiseAbs().maxCoeff(), 1e-9);
}

TEST(Kinematics, MomentArmsMatchFiniteDifferences) {
  const Kinematics& kin = Kin();
  constexpr double h = 1e-6;
  std::mt19937 rng(5);
  for (int n = 0; n < 500; ++n) {
    const Vec3 th = RandomTheta(&rng);
    const Vec3 rel = kin.Relative(th);
    const Vec3 m = kin.MomentArms(th);
    for (int i = 0; i < 3; ++i) {
      Vec3 d = Vec3::Zero();
      d(i) = h;
      const double fd = (kin.CylinderLengths(kin.Absolute(rel + d))(i) -
                         kin.CylinderLengths(kin.Absolute(rel - d))(i)) /
                        (2 * h);
      EXPECT_NEAR(m(i), fd, 1e-6 * std::abs(fd)) << "joint " << i << " rel " << rel.transpose();
    }
    // Boom cylinder raises the boom; arm and bucket cylinders curl in when extending.
    EXPECT_GT(m.x(), 0.1);
    EXPECT_LT(m.y(), -0.1);
    EXPECT_LT(m.z(), -0.1);
  }
}

TEST(Kinematics, TorquesFromCylinderForcesDoVirtualWork) {
  const Kinematics& kin = Kin();
  std::mt19937 rng(9);
  std::uniform_real_distribution<double> force(-1e6, 1e6), step(-1.0, 1.0);
  for (int n = 0; n < 300; ++n) {
    const Vec3 th = RandomTheta(&rng);
    const Vec3 f(force(rng), force(rng), force(rng));
    const Vec3 tau = kin.JointTorquesFromCylinderForces(th, f);
    // Small random motion of the absolute angles: tau . dtheta equals the work F . dL of the
    // cylinders (central difference, exact to second order).
    const Vec3 dth = 1e-6 * Vec3(step(rng), step(rng), step(rng));
    const Vec3 dl = 0.5 * (kin.CylinderLengths(th + dth) - kin.CylinderLengths(th - dth));
    const double work_cyl = f.dot(dl);
    const double work_joint = tau.dot(dth);
    EXPECT_NEAR(work_joint, work_cyl,
                1e-6 * (std::abs(f.x()) + std::abs(f.y()) + std::abs(f.z())) * dth.norm());
    // And by construction from the moment arms.
    const Vec3 m = kin.MomentArms(th);
    EXPECT_NEAR(tau.z(), f.z() * m.z(), 1e-9 * std::abs(f.z()));
    EXPECT_NEAR(tau.x(), f.x() * m.x() - f.y() * m.y(), 1e-9 * f.norm());
  }
  // Only the boom cylinder pushing: it loads the boom only.
  const Vec3 t =
      kin.JointTorquesFromCylinderForces(kin.Absolute(Vec3(0.0, -1.5, -1.0)), Vec3(1e6, 0.0, 0.0));
  EXPECT_GT(t.x(), 0.0);
  EXPECT_EQ(t.y(), 0.0);
  EXPECT_EQ(t.z(), 0.0);
}

TEST(Kinematics, QueriesDoNotAllocate) {
  const Kinematics& kin = Kin();
  const Vec3 th = kin.Absolute(Vec3(0.1, -1.4, -1.2));
  double sink = 0.0;
  xcv::testing::AllocationGuard g;
  const Vec3 q = kin.Forward(th);
  Vec3 back;
  sink += static_cast<double>(kin.Inverse(q, &back));
  sink += kin.Jacobian(th).sum();
  const Vec3 len = kin.CylinderLengths(th);
  sink += static_cast<double>(kin.JointAnglesFromCylinderLengths(len, &back));
  sink += kin.MomentArms(th).sum();
  sink += kin.JointTorquesFromCylinderForces(th, Vec3(1e5, 2e5, 3e5)).sum();
  sink += kin.Pivots(th).linkage_joint.sum();
  sink += kin.WithinJointLimits(th) ? 1.0 : 0.0;
  EXPECT_EQ(g.allocations(), 0u);
  EXPECT_TRUE(std::isfinite(sink));
}

// The working range of the shipped geometry against the DX380LC class figures with a 3.2 m
// arm: about 11.1 m reach at ground level and about 7.3 m digging depth.
TEST(Kinematics, WorkingRangeMatchesPublishedClassFigures) {
  const Kinematics& kin = Kin();
  const JointLimits& l = Config().joint_limits;
  constexpr int n = 121;
  double reach = 0.0, depth = 0.0;
  for (int j = 0; j < n; ++j) {
    for (int k = 0; k < n; ++k) {
      double prev_x = 0.0, prev_y = 0.0;
      for (int i = 0; i < n; ++i) {
        const double t = i / (n - 1.0);
        const Vec3 rel(Lerp(l.boom, t), Lerp(l.arm, j / (n - 1.0)), Lerp(l.bucket, k / (n - 1.0)));
        const Vec3 q = kin.Forward(kin.Absolute(rel));
        depth = std::max(depth, -q.y());
        // Ground crossing between consecutive boom samples: interpolate x at y = 0.
        if (i > 0 && (prev_y > 0.0) != (q.y() > 0.0)) {
          const double s = prev_y / (prev_y - q.y());
          reach = std::max(reach, prev_x + s * (q.x() - prev_x));
        }
        prev_x = q.x();
        prev_y = q.y();
      }
    }
  }
  std::printf("[ working  ] max reach at ground level %.3f m, max digging depth %.3f m\n", reach,
              depth);
  RecordProperty("reach_at_ground_m", std::to_string(reach));
  RecordProperty("dig_depth_m", std::to_string(depth));
  EXPECT_NEAR(reach, 11.1, 0.1 * 11.1);
  EXPECT_NEAR(depth, 7.3, 0.1 * 7.3);
  // The second implementation (scripts/design_geometry.py, exact ground solve) gives 11.364 m
  // and 7.399 m for the shipped file.
  EXPECT_NEAR(reach, 11.364, 0.02);
  EXPECT_NEAR(depth, 7.399, 0.01);
}

// The joint plan of a straight 20-step path against forward kinematics (each point's angles
// give back its pose), a point out of reach reported as the first failure, and a steps count
// that no Rollout gives refused instead of indexing past the arrays.
TEST(JointPlan, AnglesGiveBackThePosesAndBadStepCountsAreRefused) {
  const Kinematics& kin = Kin();
  const Vec3 a = kin.Forward(kin.Absolute(Vec3(0.3, -1.6, -1.0)));
  const Vec3 b = kin.Forward(kin.Absolute(Vec3(0.1, -1.2, -1.4)));
  auto plan = std::make_unique<NominalPlan>();
  plan->steps = 20;
  for (int k = 0; k <= 20; ++k) {
    plan->position[static_cast<std::size_t>(k)] = (a + (b - a) * (k / 20.0)).head<2>();
  }
  const BucketAngleSchedule schedule{a.z(), b.z()};
  auto joints = std::make_unique<JointPlan>();
  ASSERT_EQ(PlanJointAngles(kin, *plan, schedule, joints.get()), IkStatus::kOk);
  EXPECT_EQ(joints->steps, 20);
  EXPECT_EQ(joints->failures, 0);
  for (int k = 0; k <= 20; ++k) {
    const auto i = static_cast<std::size_t>(k);
    // The pose written out by hand (the plan's point, the smoothstep of the bucket angle), not
    // read back from joints->pose, which PlanJointAngles wrote itself.
    const double u = k / 20.0;
    const Vec3 q((a + (b - a) * u).x(), (a + (b - a) * u).y(),
                 a.z() + (b.z() - a.z()) * (3.0 * u * u - 2.0 * u * u * u));
    EXPECT_LT((joints->pose[i] - q).norm(), 1e-12) << k;
    EXPECT_LT((kin.Forward(joints->theta[i]) - q).norm(), 1e-9) << k;
    EXPECT_LT((joints->cylinder_length[i] - kin.CylinderLengths(joints->theta[i])).norm(), 1e-12);
  }
  EXPECT_NEAR(joints->pose[10].z(), 0.5 * (a.z() + b.z()), 1e-12);  // the smoothstep's midpoint
  plan->position[7] = Vec2(40.0, 0.0);
  EXPECT_EQ(PlanJointAngles(kin, *plan, schedule, joints.get()), IkStatus::kUnreachable);
  EXPECT_EQ(joints->first_failure, 7);
  EXPECT_EQ(joints->failures, 1);
  for (int steps : {-1, kMaxPlanSteps + 1, 1 << 30}) {
    plan->steps = steps;
    EXPECT_EQ(PlanJointAngles(kin, *plan, schedule, joints.get()), IkStatus::kNotFinite) << steps;
    EXPECT_EQ(joints->steps, 0);
  }
}

// The joint plan with a learnt bucket schedule (xcv-rollout's default): a two-knot schedule
// made from two poses chosen by their joint angles, so its ends must give back those poses'
// bucket angles; in between every point's tooth points at the schedule's attitude from the
// arm (checked through the inverse kinematics of the written pose); a tooth out of reach is
// reported as unreachable, an empty schedule refused, and nothing is allocated.
TEST(JointPlan, LearntScheduleGivesItsAttitudeFromTheArm) {
  const Kinematics& kin = Kin();
  const Vec3 ta = kin.Absolute(Vec3(0.3, -1.6, -1.0)), tb = kin.Absolute(Vec3(0.1, -1.2, -1.4));
  const Vec3 a = kin.Forward(ta), b = kin.Forward(tb);
  const TaskParams task{0.3, 1.2};
  BucketSchedule schedule;
  schedule.knots = 2;
  // Row k: c0 + c_slope slope + c_depth depth = the pose's phi - th2.
  schedule.coefficients.row(0) << a.z() - ta.y() - (0.2 * 0.3 - 0.1 * 1.2), 0.2, -0.1;
  schedule.coefficients.row(1) << b.z() - tb.y() - (-0.4 * 0.3 + 0.3 * 1.2), -0.4, 0.3;
  auto plan = std::make_unique<NominalPlan>();
  plan->steps = 20;
  for (int k = 0; k <= 20; ++k) {
    plan->position[static_cast<std::size_t>(k)] = (a + (b - a) * (k / 20.0)).head<2>();
  }
  auto joints = std::make_unique<JointPlan>();
  {
    xcv::testing::AllocationGuard guard;
    ASSERT_EQ(PlanJointAngles(kin, *plan, schedule, task, joints.get()), IkStatus::kOk);
    EXPECT_EQ(guard.allocations(), 0u);
  }
  EXPECT_NEAR(WrapAngle(joints->pose[0].z() - a.z()), 0.0, 1e-9);
  EXPECT_NEAR(WrapAngle(joints->pose[20].z() - b.z()), 0.0, 1e-9);
  EXPECT_LT((joints->theta[0] - ta).cwiseAbs().maxCoeff(), 1e-8);
  EXPECT_LT((joints->theta[20] - tb).cwiseAbs().maxCoeff(), 1e-8);
  for (int k = 0; k <= 20; ++k) {
    const auto i = static_cast<std::size_t>(k);
    const double u = k / 20.0;
    const double wanted = (1.0 - u) * (a.z() - ta.y()) + u * (b.z() - tb.y());
    Vec3 th;
    ASSERT_EQ(kin.Inverse(joints->pose[i], &th), IkStatus::kOk) << k;
    EXPECT_NEAR(WrapAngle(joints->pose[i].z() - th.y() - wanted), 0.0, 1e-9) << k;
    EXPECT_LT((kin.Forward(joints->theta[i]) - joints->pose[i]).norm(), 1e-9) << k;
    EXPECT_EQ(joints->pose[i].head<2>(), plan->position[i]) << k;
  }
  plan->position[7] = Vec2(40.0, 0.0);
  EXPECT_EQ(PlanJointAngles(kin, *plan, schedule, task, joints.get()), IkStatus::kUnreachable);
  EXPECT_EQ(joints->first_failure, 7);
  EXPECT_EQ(joints->failures, 1);
  EXPECT_EQ(joints->status[8], IkStatus::kOk);  // the search went on from point 6's answer
  EXPECT_EQ(PlanJointAngles(kin, *plan, BucketSchedule{}, task, joints.get()),
            IkStatus::kNotFinite);
  EXPECT_EQ(joints->steps, 0);
}

}  // namespace
}  // namespace xcv
