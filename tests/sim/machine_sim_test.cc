// Tests of the MuJoCo front, the hydraulics and the closed-loop machine simulator against
// independent truth: xcv::Kinematics for the geometry (points, cylinder lengths) and, through
// MuJoCo's own loop-closure Jacobian, for the moment arms; hand-derived statics of the mass
// priors (sum of m g x_com moments) for the forces the PI settles to; the pressure equation for
// the hydraulics; virtual work for the external wrench.
#include "xcv/sim/machine_sim.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <string>
#include <vector>

#include <Eigen/LU>
#include <gtest/gtest.h>

#include "xcv/machine_config.h"
#include "xcv/sim/front_model.h"
#include "xcv/sim/hydraulics.h"
#include "xcv/types.h"

#include "support/alloc_guard.h"
#include "support/shipped_machine.h"

namespace xcv::sim {
namespace {

constexpr double kDeg = kPi / 180.0;

const MachineConfig& Config() { return testing::ShippedMachine(); }

const Kinematics& Kin() { return testing::ShippedKinematics(); }

// Absolute angles at fractions (a, b, c) of the boom, arm and bucket joint ranges.
Vec3 ThetaAt(double a, double b, double c) { return testing::ShippedThetaAt(a, b, c); }

std::unique_ptr<MachineSim> MakeSim(const MachineSimOptions& options = MachineSimOptions()) {
  std::unique_ptr<MachineSim> sim;
  const Status s = MachineSim::Create(Config(), options, &sim);
  EXPECT_TRUE(s.ok()) << s.ToString();
  return sim;
}

// MuJoCo's warnings are kept for the run's error message, not printed and appended to
// MUJOCO_LOG.TXT in the working directory by MuJoCo's default handler (an unstable step left one
// wherever xcv-sim ran); Create clears the last one.
TEST(MachineSim, KeepsMujocosWarningsForTheMessage) {
  const std::string log = "MUJOCO_LOG.TXT";
  const bool existed = std::ifstream(log).good();
  auto sim = MakeSim();
  ASSERT_NE(sim, nullptr);
  EXPECT_EQ(MachineSim::last_warning(), "");
  mju_warning("Nan, Inf or huge value in QACC at DOF 2. Time = 0.0030.");
  EXPECT_EQ(MachineSim::last_warning(), "Nan, Inf or huge value in QACC at DOF 2. Time = 0.0030.");
  if (!existed) {
    EXPECT_FALSE(std::ifstream(log).good());
  }
  sim = MakeSim();
  EXPECT_EQ(MachineSim::last_warning(), "");
}

Vec2 Site(const mjData& d, int site) {
  return Vec2(d.site_xpos[3 * site], d.site_xpos[3 * site + 1]);
}

// Static torques conjugate to the absolute angles that hold the mass priors against gravity
// (bucket prior lumped, as the identification assumes): tau_i = g * sum of m x-lever moments.
Vec3 PriorGravityTorque(const Vec3& th) {
  const MachineConfig& c = Config();
  const MassPriors& m = c.mass_priors;
  const double g = 9.81;
  auto lever = [](double angle, const Vec2& com) {
    return std::cos(angle) * com.x() - std::sin(angle) * com.y();
  };
  return g * Vec3(m.boom.mass * lever(th.x(), m.boom.com) +
                      (m.arm.mass + m.bucket.mass) * c.boom_length * std::cos(th.x()),
                  m.arm.mass * lever(th.y(), m.arm.com) +
                      m.bucket.mass * c.arm_length * std::cos(th.y()),
                  m.bucket.mass * lever(th.z(), m.bucket.com));
}

// The same for the model's actual mass split (bucket body + light guide and push links, whose
// COMs sit at mid-length between G, K and H from Kinematics::Pivots): tau = dV/dtheta of the
// potential V = g sum m y_com, by central differences of that closed-form potential.
Vec3 SplitGravityTorque(const mjModel& m, const FrontIndices& idx, const Vec3& th) {
  const MachineConfig& c = Config();
  const MassPriors& mp = c.mass_priors;
  const Vec2 body_com(m.body_ipos[3 * idx.body_bucket], m.body_ipos[3 * idx.body_bucket + 1]);
  auto potential = [&](const Vec3& t) {
    const FrontPoints p = Kin().Pivots(t);
    const Vec2 g = p.arm_pivot + Rot2(t.y()) * c.bucket_linkage.guide_pivot;
    double v = mp.boom.mass * (p.boom_foot + Rot2(t.x()) * mp.boom.com).y();
    v += mp.arm.mass * (p.arm_pivot + Rot2(t.y()) * mp.arm.com).y();
    v += m.body_mass[idx.body_bucket] * (p.bucket_pivot + Rot2(t.z()) * body_com).y();
    v += m.body_mass[idx.body_guide] * 0.5 * (g + p.linkage_joint).y();
    v += m.body_mass[idx.body_push] * 0.5 * (p.push_pin + p.linkage_joint).y();
    return 9.81 * v;
  };
  Vec3 tau;
  const double h = 1e-6;
  for (int i = 0; i < 3; ++i) {
    Vec3 a = th, b = th;
    a(i) += h;
    b(i) -= h;
    tau(i) = (potential(a) - potential(b)) / (2 * h);
  }
  return tau;
}

// Cylinder forces (boom, arm, bucket) whose torques are `tau_abs`: tau_rel = T^-T tau_abs,
// F = tau_rel / m.
Vec3 ForcesForTorque(const Vec3& th, const Vec3& tau_abs) {
  const Vec3 rel(tau_abs.sum(), tau_abs.y() + tau_abs.z(), tau_abs.z());
  return rel.cwiseQuotient(Kin().MomentArms(th));
}

// --- hydraulics -------------------------------------------------------------------------------

TEST(Hydraulics, PressuresReproduceForceBelowReliefAndSaturateAtIt) {
  const CylinderHydraulics c =
      MakeCylinderHydraulics(Config().bucket_cylinder, Config().hydraulics, 1e6, 0.5);
  const double relief = Config().hydraulics.main_relief_pressure;
  const double tank = Config().hydraulics.tank_pressure;
  const ForceRange r = CylinderForceRange(c);
  EXPECT_NEAR(r.max, c.head_area * relief - c.rod_area * tank, 1e-6);
  EXPECT_NEAR(r.min, c.head_area * tank - c.rod_area * relief, 1e-6);
  EXPECT_GT(r.max, 7.0e5);  // 170 mm bore at 34.3 MPa: 779 kN less the back pressure
  for (int i = -1200; i <= 1200; ++i) {
    const double f = 1.2 * (i < 0 ? -r.min : r.max) * i / 1000.0;
    const ChamberPressures p = PressuresForForce(c, f);
    EXPECT_GE(p.head, tank);
    EXPECT_GE(p.rod, tank);
    EXPECT_LE(p.head, relief);
    EXPECT_LE(p.rod, relief);
    EXPECT_TRUE(p.head == tank || p.rod == tank) << "one chamber is passive";
    const bool inside = f >= r.min && f <= r.max;
    EXPECT_EQ(p.saturated, !inside) << f;
    if (inside) {
      EXPECT_NEAR(c.head_area * p.head - c.rod_area * p.rod, f, 1e-9 * r.max) << f;
      EXPECT_EQ(p.force, f);
    } else {
      EXPECT_EQ(f > 0 ? p.head : p.rod, relief);
      EXPECT_DOUBLE_EQ(p.force, f > 0 ? r.max : r.min);
    }
  }
  const ChamberPressures nan = PressuresForForce(c, std::nan(""));
  EXPECT_TRUE(nan.saturated);
  EXPECT_EQ(nan.head, tank);
  EXPECT_EQ(nan.rod, tank);
}

TEST(Hydraulics, ValveForceIsStallForceMinusDampingClamped) {
  const CylinderHydraulics c =
      MakeCylinderHydraulics(Config().boom_cylinder, Config().hydraulics, 3e6, 0.4);
  const ForceRange r = CylinderForceRange(c);
  bool sat = true;
  EXPECT_DOUBLE_EQ(ValveForce(c, 5e5, 0.1, &sat), 5e5 - 3e5);
  EXPECT_FALSE(sat);
  EXPECT_DOUBLE_EQ(ValveForce(c, 5e6, 0.1, &sat), r.max);
  EXPECT_TRUE(sat);
  EXPECT_DOUBLE_EQ(ValveForce(c, -5e6, -0.1, &sat), r.min);
  EXPECT_TRUE(sat);
  EXPECT_EQ(ValveForce(c, std::nan(""), 0.0, &sat), 0.0);
  EXPECT_TRUE(sat);
}

// --- front model ------------------------------------------------------------------------------

TEST(FrontModel, RejectsBadOptionsAndBadXml) {
  FrontModelOptions o;
  o.timestep = -1.0;
  std::string xml;
  Status s = FrontMjcf(Config(), o, &xml);
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.message().find("timestep"), std::string::npos) << s.message();
  o = FrontModelOptions();
  o.linkage_timeconst = o.timestep;
  EXPECT_FALSE(FrontMjcf(Config(), o, &xml).ok());
  MjModelPtr m;
  s = LoadMjcf("<mujoco><worldbody><body><joint type=\"bogus\"/></body></worldbody></mujoco>", &m);
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.message().find("MJCF"), std::string::npos) << s.message();
  EXPECT_EQ(m, nullptr);

  MachineSimOptions so;
  so.control_period = 0.0105;
  std::unique_ptr<MachineSim> sim;
  s = MachineSim::Create(Config(), so, &sim);
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.message().find("control_period"), std::string::npos) << s.message();
}

TEST(FrontModel, MassesAndInertiaMatchThePriors) {
  MjModelPtr m;
  ASSERT_TRUE(LoadFrontModel(Config(), FrontModelOptions(), &m).ok());
  FrontIndices idx;
  ASSERT_TRUE(FindFrontIndices(*m, &idx).ok());
  const MassPriors& p = Config().mass_priors;
  EXPECT_DOUBLE_EQ(m->body_mass[idx.body_boom], p.boom.mass);
  EXPECT_DOUBLE_EQ(m->body_mass[idx.body_arm], p.arm.mass);
  const double bucket_total =
      m->body_mass[idx.body_bucket] + m->body_mass[idx.body_guide] + m->body_mass[idx.body_push];
  EXPECT_NEAR(bucket_total, p.bucket.mass, 1e-9);
  EXPECT_NEAR(m->body_mass[idx.body_guide], 0.005 * p.bucket.mass, 1e-9);
  // In the reference pose, bucket + links have the prior's COM and inertia about it.
  MjDataPtr d(mj_makeData(m.get()));
  mj_forward(m.get(), d.get());
  const int bodies[3] = {idx.body_bucket, idx.body_guide, idx.body_push};
  Vec2 com = Vec2::Zero();
  for (int b : bodies) com += m->body_mass[b] * Vec2(d->xipos[3 * b], d->xipos[3 * b + 1]);
  com /= bucket_total;
  const FrontReference ref = FrontReferencePose(Config());
  const Vec3 th = Kin().Absolute(ref.rel);
  const FrontPoints pts = Kin().Pivots(th);
  const Vec2 prior_com = pts.bucket_pivot + Rot2(th.z()) * p.bucket.com;
  EXPECT_NEAR((com - prior_com).norm(), 0.0, 1e-9);
  double inertia = 0.0;
  for (int b : bodies) {
    const Vec2 c(d->xipos[3 * b], d->xipos[3 * b + 1]);
    inertia += m->body_inertia[3 * b + 2] + m->body_mass[b] * (c - prior_com).squaredNorm();
  }
  EXPECT_NEAR(inertia, p.bucket.inertia, 1e-6);
}

// MuJoCo's body/site positions and tendon lengths equal Kinematics over a grid of the joint box
// (limits included).
TEST(FrontModel, GeometryMatchesKinematicsOverTheJointBox) {
  MachineSimOptions o;
  auto sim = MakeSim(o);
  const FrontIndices& idx = sim->indices();
  const mjData& d = sim->data();
  const int n = 7;
  double worst_point = 0.0, worst_length = 0.0;
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < n; ++j) {
      for (int k = 0; k < n; ++k) {
        const Vec3 th = ThetaAt(i / (n - 1.0), j / (n - 1.0), k / (n - 1.0));
        ASSERT_TRUE(sim->Reset(th));
        const FrontPoints p = Kin().Pivots(th);
        const Vec3 len = Kin().CylinderLengths(th);
        const std::pair<int, Vec2> checks[] = {{idx.site_arm_pivot, p.arm_pivot},
                                               {idx.site_bucket_pivot, p.bucket_pivot},
                                               {idx.site_tooth, p.tooth},
                                               {idx.site_push_pin, p.push_pin},
                                               {idx.site_linkage_joint, p.linkage_joint},
                                               {idx.site_linkage_joint_push, p.linkage_joint}};
        for (const auto& c : checks) {
          const double err = (Site(d, c.first) - c.second).norm();
          worst_point = std::max(worst_point, err);
          ASSERT_LT(err, 1e-6) << "site " << c.first << " at " << th.transpose();
        }
        // Body origins of the hinges: P1, P2, P3, G (arm frame), H.
        EXPECT_LT(
            (Vec2(d.xpos[3 * idx.body_arm], d.xpos[3 * idx.body_arm + 1]) - p.arm_pivot).norm(),
            1e-6);
        EXPECT_LT(
            (Vec2(d.xpos[3 * idx.body_bucket], d.xpos[3 * idx.body_bucket + 1]) - p.bucket_pivot)
                .norm(),
            1e-6);
        const Vec2 g = p.arm_pivot + Rot2(th.y()) * Config().bucket_linkage.guide_pivot;
        EXPECT_LT((Vec2(d.xpos[3 * idx.body_guide], d.xpos[3 * idx.body_guide + 1]) - g).norm(),
                  1e-6);
        EXPECT_LT(
            (Vec2(d.xpos[3 * idx.body_push], d.xpos[3 * idx.body_push + 1]) - p.push_pin).norm(),
            1e-6);
        // The bucket body is rotated by th3 (its x axis points at the tooth).
        EXPECT_NEAR(std::atan2(d.xmat[9 * idx.body_bucket + 3], d.xmat[9 * idx.body_bucket]),
                    std::remainder(th.z(), 2 * kPi), 1e-9);
        for (int c = 0; c < 3; ++c) {
          const double err = std::abs(d.ten_length[idx.tendon[c]] - len(c));
          worst_length = std::max(worst_length, err);
          ASSERT_LT(err, 1e-6) << "cylinder " << c << " at " << th.transpose();
        }
        EXPECT_TRUE(sim->theta().isApprox(th, 1e-12));
      }
    }
  }
  std::printf("geometry: worst point error %.3g m, worst cylinder length error %.3g m\n",
              worst_point, worst_length);
}

// MuJoCo's actuator moment arms equal Kinematics::MomentArms. For the bucket the tendon acts on
// the guide link; the moment on the bucket hinge follows from the constrained motion of the
// four-bar, dq/drel3, which is computed from MuJoCo's own equality-constraint Jacobian (efc_J).
TEST(FrontModel, ActuatorMomentArmsMatchKinematics) {
  auto sim = MakeSim();
  const mjModel& m = sim->model();
  const mjData& d = sim->data();
  const FrontIndices& idx = sim->indices();
  ASSERT_FALSE(mj_isSparse(&m));
  const int nv = m.nv;
  const int n = 6;
  double worst = 0.0;
  MjDataPtr fd(mj_makeData(&m));
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < n; ++j) {
      for (int k = 0; k < n; ++k) {
        // Strictly inside the limits, so that only the equality constraint is active.
        const Vec3 th = ThetaAt(0.02 + 0.96 * i / (n - 1.0), 0.02 + 0.96 * j / (n - 1.0),
                                0.02 + 0.96 * k / (n - 1.0));
        ASSERT_TRUE(sim->Reset(th));
        const Vec3 expected = Kin().MomentArms(th);
        const double* am = d.actuator_moment;
        // Boom and arm: the tendon spans one hinge.
        for (int c = 0; c < 2; ++c) {
          const int q = c == 0 ? idx.q_boom : idx.q_arm;
          const double got = am[idx.actuator[c] * nv + q];
          const double rel_err = std::abs(got - expected(c)) / std::abs(expected(c));
          worst = std::max(worst, rel_err);
          EXPECT_LT(rel_err, 1e-4) << "cylinder " << c << " at " << th.transpose();
          for (int q2 = 0; q2 < nv; ++q2) {
            if (q2 != q) {
              EXPECT_NEAR(am[idx.actuator[c] * nv + q2], 0.0, 1e-12);
            }
          }
        }
        // Bucket: rows of the connect constraint in efc_J (x, y; the z row vanishes).
        std::vector<int> rows;
        for (int r = 0; r < d.nefc; ++r) {
          if (d.efc_type[r] == mjCNSTR_EQUALITY && d.efc_id[r] == idx.eq_linkage) rows.push_back(r);
        }
        ASSERT_EQ(rows.size(), 3u);
        // Solve J[:, (guide, push)] x = -J[:, bucket] in least squares (normal equations).
        Mat2 a = Mat2::Zero();
        Vec2 b = Vec2::Zero();
        for (int r : rows) {
          const double* row = d.efc_J + r * nv;
          const Vec2 jl(row[idx.q_guide], row[idx.q_push]);
          a += jl * jl.transpose();
          b -= jl * row[idx.q_bucket];
          EXPECT_NEAR(row[idx.q_boom], 0.0, 1e-12);
          EXPECT_NEAR(row[idx.q_arm], 0.0, 1e-12);
        }
        const Vec2 x = a.inverse() * b;  // (dq_guide, dq_push) per unit rel3
        const double* arow = am + idx.actuator[2] * nv;
        const double got =
            arow[idx.q_bucket] + arow[idx.q_guide] * x.x() + arow[idx.q_push] * x.y();
        const double rel_err = std::abs(got - expected.z()) / std::abs(expected.z());
        worst = std::max(worst, rel_err);
        EXPECT_LT(rel_err, 1e-4) << "bucket at " << th.transpose() << ": " << got << " vs "
                                 << expected.z();
        // Second opinion: central difference of MuJoCo's tendon length along assembled poses.
        const double h = 1e-5;
        double len[2];
        for (int s = 0; s < 2; ++s) {
          const Vec3 ths = th + Vec3(0.0, 0.0, s == 0 ? h : -h);
          ASSERT_TRUE(SetFrontPose(m, Kin(), idx, ths, fd.get()));
          mj_forward(&m, fd.get());
          len[s] = fd->ten_length[idx.tendon[2]];
        }
        EXPECT_NEAR((len[0] - len[1]) / (2 * h), expected.z(), 1e-4 * std::abs(expected.z()));
      }
    }
  }
  std::printf("moment arms: worst relative error vs Kinematics::MomentArms %.3g\n", worst);
}

// --- closed loop ------------------------------------------------------------------------------

MachineSimOptions Quiet() {
  MachineSimOptions o;
  o.angle_noise = o.rate_noise = o.pressure_noise = 0.0;
  return o;
}

// The PI, started with empty integrators (the front sags first), settles to cylinder forces that
// reproduce the gravity torque of the mass priors.
TEST(MachineSim, PiSettlesToTheGravityForcesOfTheMassPriors) {
  MachineSimOptions o = Quiet();
  o.preload_integrators = false;
  auto sim = MakeSim(o);
  const Vec3 poses[] = {ThetaAt(0.5, 0.5, 0.5), ThetaAt(0.3, 0.7, 0.3), ThetaAt(0.7, 0.3, 0.8),
                        ThetaAt(0.4, 0.45, 0.15), ThetaAt(0.6, 0.6, 0.6)};
  double worst = 0.0;
  for (const Vec3& th0 : poses) {
    ASSERT_TRUE(sim->Reset(th0));
    double sag = 0.0;
    for (int s = 0; s < 1000; ++s) {
      sim->Step(th0);
      sag = std::max(sag, (sim->theta() - th0).cwiseAbs().maxCoeff());
    }
    ASSERT_TRUE(sim->healthy());
    const Vec3 th = sim->theta();
    EXPECT_LT((th - th0).cwiseAbs().maxCoeff(), 1e-6) << "settled on target";
    EXPECT_LT(sim->theta_dot().norm(), 1e-6);
    const Vec3 got = sim->cylinder_forces();
    // Against the lumped mass priors: 1 % of the force, plus 0.1 % of the cylinder's full scale
    // for the near-balanced joints (where the light links' motion relative to the bucket, which
    // the lumped prior ignores, dominates a small force).
    const Vec3 expected = ForcesForTorque(th, PriorGravityTorque(th));
    // Against the model's actual mass split: 0.1 %.
    const Vec3 exact = ForcesForTorque(th, SplitGravityTorque(sim->model(), sim->indices(), th));
    for (int c = 0; c < 3; ++c) {
      const double scale = CylinderForceRange(sim->cylinders()[static_cast<std::size_t>(c)]).max;
      if (std::abs(expected(c)) > 0.02 * scale) {
        worst = std::max(worst, std::abs(got(c) - expected(c)) / std::abs(expected(c)));
      }
      EXPECT_LT(std::abs(got(c) - expected(c)), 0.01 * std::abs(expected(c)) + 1e-3 * scale)
          << "cylinder " << c << " at " << th0.transpose() << ": " << got(c) << " N vs "
          << expected(c) << " N";
      EXPECT_LT(std::abs(got(c) - exact(c)), 1e-3 * std::abs(exact(c)) + 1.0)
          << "cylinder " << c << " at " << th0.transpose() << ": " << got(c) << " N vs " << exact(c)
          << " N";
    }
    // MuJoCo's own projected statics agree with what the PI found.
    EXPECT_TRUE(sim->StaticHoldingForces().isApprox(got, 1e-6));
    // The actuation torque is the gravity torque (conjugate to the absolute angles).
    const Vec3 tau = sim->actuation_torque(), tau_g = PriorGravityTorque(th);
    EXPECT_LT((tau - tau_g).norm(), 0.01 * tau_g.norm());
    std::printf(
        "statics: sag %.2f deg, forces %.0f %.0f %.0f N, lumped priors %.0f %.0f %.0f N, "
        "exact split %.0f %.0f %.0f N\n",
        sag / kDeg, got(0), got(1), got(2), expected(0), expected(1), expected(2), exact(0),
        exact(1), exact(2));
  }
  std::printf(
      "statics: worst relative force error vs lumped mass priors (forces above 2 %% of "
      "full scale) %.3g\n",
      worst);
}

// The optional gravity compensation (mass priors) has the right sign and size: started with
// empty integrators, the front barely sags.
TEST(MachineSim, GravityCompensationHoldsThePoseWithoutIntegrator) {
  MachineSimOptions o = Quiet();
  o.preload_integrators = false;
  o.gravity_compensation = true;
  auto sim = MakeSim(o);
  const Vec3 th0 = ThetaAt(0.3, 0.7, 0.3);
  ASSERT_TRUE(sim->Reset(th0));
  double sag = 0.0;
  for (int s = 0; s < 500; ++s) {
    sim->Step(th0);
    sag = std::max(sag, (sim->theta() - th0).cwiseAbs().maxCoeff());
  }
  EXPECT_LT(sag, 0.02 * kDeg);
  EXPECT_LT((sim->theta() - th0).cwiseAbs().maxCoeff(), 1e-6);
  EXPECT_TRUE(sim->StaticHoldingForces().isApprox(sim->cylinder_forces(), 1e-6));
}

// Commanded past a joint limit, the front stops at the limit (the MuJoCo hinge range stands for
// the cylinder's end stop) with the cylinder at relief.
TEST(MachineSim, JointLimitsAreHardStops) {
  auto sim = MakeSim(Quiet());
  const JointLimits& l = Config().joint_limits;
  const Vec3 th0 = ThetaAt(0.5, 0.5, 0.97);  // bucket 5 deg from fully open
  ASSERT_TRUE(sim->Reset(th0));
  double worst = 0.0;
  for (int s = 0; s < 300; ++s) {
    sim->Step(th0 + Vec3(0.0, 0.0, 0.3));
    worst = std::max(worst, Kin().Relative(sim->theta()).z() - l.bucket.max);
  }
  ASSERT_TRUE(sim->healthy());
  EXPECT_LT(worst, 0.1 * kDeg);
  EXPECT_NEAR(Kin().Relative(sim->theta()).z(), l.bucket.max, 0.05 * kDeg);
  // Opening pulls the bucket cylinder: the rod side at relief.
  EXPECT_EQ(sim->pressures()[5], Config().hydraulics.main_relief_pressure);
}

// A bucket wrench from the contact model (force at the heel, a point away from the COM) is
// applied with the right moment: the settled actuation torque is gravity minus J^T f.
class ConstantForce : public BucketContactModel {
 public:
  explicit ConstantForce(const Vec2& f) : f_(f) {}
  BucketWrench Update(const BucketState& s, double dt) override {
    calls_ += 1;
    dt_ = dt;
    last_ = s;
    BucketWrench w;
    w.force = f_;
    w.point = s.heel_point;
    return w;
  }
  Vec2 f_;
  int calls_ = 0;
  double dt_ = 0.0;
  BucketState last_;
};

TEST(MachineSim, ExternalWrenchActsAtItsPoint) {
  auto sim = MakeSim(Quiet());
  ConstantForce contact(Vec2(-40e3, 60e3));
  sim->SetContactModel(&contact);
  const Vec3 th0 = ThetaAt(0.5, 0.5, 0.4);
  ASSERT_TRUE(sim->Reset(th0));
  for (int s = 0; s < 800; ++s) sim->Step(th0);
  EXPECT_EQ(contact.calls_, 800 * 10);
  EXPECT_DOUBLE_EQ(contact.dt_, 0.001);
  const Vec3 th = sim->theta();
  EXPECT_LT((th - th0).cwiseAbs().maxCoeff(), 1e-6);
  // State passed to the contact model agrees with the kinematics.
  const FrontPoints p = Kin().Pivots(th);
  EXPECT_LT((contact.last_.tooth - p.tooth).norm(), 1e-5);
  EXPECT_LT((contact.last_.pivot - p.bucket_pivot).norm(), 1e-5);
  EXPECT_NEAR(contact.last_.phi, th.z(), 1e-5);
  const Vec2 heel = p.bucket_pivot + Rot2(th.z()) * Config().bucket.heel;
  EXPECT_LT((contact.last_.heel_point - heel).norm(), 1e-5);
  // Virtual work: tau_ext_i = f . d heel / d theta_i.
  const Vec2 f = contact.f_;
  const Vec3 tau_ext(f.dot(Perp(p.arm_pivot - p.boom_foot)),
                     f.dot(Perp(p.bucket_pivot - p.arm_pivot)), f.dot(Perp(heel - p.bucket_pivot)));
  const Vec3 expected = PriorGravityTorque(th) - tau_ext;
  const Vec3 got = sim->actuation_torque();
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(got(i), expected(i), 0.01 * std::abs(expected(i))) << "joint " << i;
  }
  EXPECT_EQ(sim->external_wrench().force, f);
  // The period means the logger records as truth: at rest they are the instantaneous values.
  EXPECT_LT((sim->mean_external_force() - f).norm(), 1e-9);
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(sim->mean_external_torque()(i), tau_ext(i), 1e-6 * tau_ext.norm()) << i;
    EXPECT_NEAR(sim->mean_actuation_torque()(i), got(i), 1e-3 * got.norm()) << i;
  }
}

// The external torques by finite differences of the force's point of action, carried rigidly
// with the bucket: tau_j = F . d point / d theta_j.
TEST(MachineSim, BucketForceTorquesAreTheVirtualWorkOfTheForce) {
  const Vec3 th = ThetaAt(0.3, 0.6, 0.2);
  const Vec2 force(-35e3, 72e3);
  const FrontPoints p0 = Kin().Pivots(th);
  const Vec2 local = Rot2(-th.z()) * (Vec2(0.4, -0.3) + p0.tooth - p0.bucket_pivot);
  const auto point = [&](const Vec3& q) {
    const FrontPoints p = Kin().Pivots(q);
    return Vec2(p.bucket_pivot + Rot2(q.z()) * local);
  };
  const Vec3 tau = BucketForceTorques(Kin(), th, force, point(th));
  const double h = 1e-6;
  for (int j = 0; j < 3; ++j) {
    Vec3 a = th, b = th;
    a(j) += h;
    b(j) -= h;
    const double fd = force.dot((point(a) - point(b)) / (2.0 * h));
    EXPECT_NEAR(tau(j), fd, 1e-6 * std::abs(fd) + 1e-3) << "joint " << j;
  }
}

// The bucket state handed to the contact model is consistent: its velocities are the time
// derivatives of its positions (finite differences over the substeps while the front moves).
class Recorder : public BucketContactModel {
 public:
  BucketWrench Update(const BucketState& s, double) override {
    states.push_back(s);
    return BucketWrench();
  }
  std::vector<BucketState> states;
};

TEST(MachineSim, ContactStateVelocitiesAreDerivativesOfPositions) {
  auto sim = MakeSim(Quiet());
  Recorder rec;
  rec.states.reserve(2000);
  sim->SetContactModel(&rec);
  const Vec3 th0 = ThetaAt(0.5, 0.5, 0.5);
  ASSERT_TRUE(sim->Reset(th0));
  for (int s = 0; s < 150; ++s) sim->Step(th0 + Vec3(0.15, -0.3, 0.5));
  ASSERT_EQ(rec.states.size(), 1500u);
  double max_speed = 0.0, worst = 0.0, worst_phi = 0.0;
  for (std::size_t k = 1; k < rec.states.size(); ++k) {
    const BucketState& a = rec.states[k - 1];
    const BucketState& b = rec.states[k];
    const double dt = b.time - a.time;
    ASSERT_NEAR(dt, 0.001, 1e-12);
    // Semi-implicit Euler: q_k = q_{k-1} + dt qdot_k, so the difference quotient of a point is
    // its velocity at k up to O(dt |v|^2 / L) (exact for the angle).
    EXPECT_NEAR((b.phi - a.phi) / dt, b.phi_rate, 1e-9);
    const Vec2 v_fd = (b.tooth - a.tooth) / dt, v = b.tooth_velocity;
    const Vec2 p_fd = (b.pivot - a.pivot) / dt, p = b.pivot_velocity;
    max_speed = std::max(max_speed, b.tooth_velocity.norm());
    worst = std::max(worst, std::max((v_fd - v).norm(), (p_fd - p).norm()));
    worst_phi = std::max(worst_phi, std::abs(b.phi_rate));
  }
  EXPECT_GT(max_speed, 0.5);  // the test moves the bucket
  EXPECT_LT(worst, 0.01 * max_speed);
  EXPECT_GT(worst_phi, 0.3);
}

// The tooth is tethered by a stiff spring (a buried obstacle) and the bucket is commanded to
// curl 0.3 rad further: the bucket cylinder pushes until its head pressure reaches relief (never
// beyond) and the force plateaus; the integrator does not wind up.
class Tether : public BucketContactModel {
 public:
  Tether(const Vec2& anchor, double k, double c) : anchor_(anchor), k_(k), c_(c) {}
  BucketWrench Update(const BucketState& s, double) override {
    BucketWrench w;
    w.point = s.tooth;
    w.force = -k_ * (s.tooth - anchor_) - c_ * s.tooth_velocity;
    return w;
  }
  Vec2 anchor_;
  double k_, c_;
};

TEST(MachineSim, ReliefCapsThePressureAndTheForcePlateaus) {
  auto sim = MakeSim();
  const Vec3 th0 = ThetaAt(0.5, 0.5, 0.5);
  ASSERT_TRUE(sim->Reset(th0));
  Tether tether(sim->tooth(), 2e7, 1e5);
  sim->SetContactModel(&tether);
  const Vec3 target = th0 - Vec3(0.0, 0.0, 0.3);
  const double relief = Config().hydraulics.main_relief_pressure;
  const double f_max = CylinderForceRange(sim->cylinders()[2]).max;
  std::vector<double> force, pressure;
  double max_violation = 0.0;
  for (int s = 0; s < 400; ++s) {
    const SensorReadings& r = sim->Step(target);
    for (double p : sim->pressures()) EXPECT_LE(p, relief);
    for (double p : sim->pressures()) EXPECT_GE(p, 0.0);
    (void)r;
    force.push_back(sim->cylinder_forces().z());
    pressure.push_back(sim->pressures()[4]);
    const mjData& d = sim->data();
    max_violation = std::max(max_violation, (Site(d, sim->indices().site_linkage_joint) -
                                             Site(d, sim->indices().site_linkage_joint_push))
                                                .norm());
  }
  ASSERT_TRUE(sim->healthy());
  // Plateau over the last 2 s: head pressure exactly at relief, force at its maximum.
  for (std::size_t s = 200; s < force.size(); ++s) {
    EXPECT_EQ(pressure[s], relief) << "step " << s;
    EXPECT_DOUBLE_EQ(force[s], f_max) << "step " << s;
  }
  EXPECT_TRUE(sim->saturated()[2]);
  EXPECT_GT(sim->force_demand().z(), 0.0);
  EXPECT_LT((sim->tooth() - tether.anchor_).norm(), f_max / 2e7 * 2.0);  // moved mm, not more
  std::printf("relief: bucket force plateau %.0f N at %.2f MPa; loop-closure violation %.3g m\n",
              force.back(), pressure.back() / 1e6, max_violation);
  EXPECT_LT(max_violation, 1e-4);
  // Anti-windup: released, the bucket returns to th0 promptly.
  sim->SetContactModel(nullptr);
  for (int s = 0; s < 150; ++s) sim->Step(th0);
  EXPECT_LT((sim->theta() - th0).cwiseAbs().maxCoeff(), 0.5 * kDeg);
}

// A 0.1 rad step on each absolute joint (the others hold) is tracked to within 0.5 deg after
// 2 s, at several poses, with sensor noise on.
TEST(MachineSim, TracksJointStepsWithinHalfADegreeAfterTwoSeconds) {
  auto sim = MakeSim();
  const Vec3 poses[] = {ThetaAt(0.5, 0.5, 0.5), ThetaAt(0.2, 0.8, 0.3), ThetaAt(0.8, 0.2, 0.7),
                        ThetaAt(0.85, 0.85, 0.85)};
  const char* names[3] = {"boom", "arm", "bucket"};
  for (const Vec3& th0 : poses) {
    for (int j = 0; j < 3; ++j) {
      ASSERT_TRUE(sim->Reset(th0));
      Vec3 target = th0;
      target(j) += 0.1;
      double t10 = -1.0, t90 = -1.0, overshoot = 0.0, late = 0.0;
      for (int s = 1; s <= 300; ++s) {
        sim->Step(target);
        const Vec3 th = sim->theta();
        const double y = (th(j) - th0(j)) / 0.1;
        if (t10 < 0 && y >= 0.1) t10 = s * 0.01;
        if (t90 < 0 && y >= 0.9) t90 = s * 0.01;
        overshoot = std::max(overshoot, y - 1.0);
        if (s >= 200) late = std::max(late, (th - target).cwiseAbs().maxCoeff());
      }
      ASSERT_TRUE(sim->healthy());
      EXPECT_LT(late, 0.5 * kDeg) << names[j] << " step at " << th0.transpose();
      std::printf(
          "step %-6s at rel %6.1f %6.1f %6.1f deg: rise (10-90%%) %.2f s, overshoot "
          "%4.1f %%, max error after 2 s %.3f deg\n",
          names[j], Kin().Relative(th0).x() / kDeg, Kin().Relative(th0).y() / kDeg,
          Kin().Relative(th0).z() / kDeg, t90 - t10, 100 * overshoot, late / kDeg);
    }
  }
}

// The valves turn a joint-rate demand into motion, so passing the target's rate as a
// feed-forward leaves the PI only the disturbances: a 0.2 rad/s ramp on each joint is tracked
// with a far smaller error than by the PI alone (which lags until its integrator catches up).
TEST(MachineSim, RateFeedForwardRemovesMostOfTheRampLag) {
  auto sim = MakeSim();
  const Vec3 th0 = ThetaAt(0.5, 0.5, 0.5);
  const char* names[3] = {"boom", "arm", "bucket"};
  for (int j = 0; j < 3; ++j) {
    double rms[2] = {0.0, 0.0};
    for (int ff = 0; ff < 2; ++ff) {
      ASSERT_TRUE(sim->Reset(th0));
      Vec3 rate = Vec3::Zero();
      rate(j) = 0.2;
      double sq = 0.0;
      for (int s = 1; s <= 100; ++s) {
        const Vec3 target = th0 + rate * (0.01 * s);
        sim->Step(target, ff ? rate : Vec3::Zero());
        sq += (sim->theta()(j) - target(j)) * (sim->theta()(j) - target(j));
      }
      ASSERT_TRUE(sim->healthy());
      rms[ff] = std::sqrt(sq / 100.0);
    }
    std::printf("ramp %-6s 0.2 rad/s: RMS lag %.3f deg without, %.3f deg with feed-forward\n",
                names[j], rms[0] / kDeg, rms[1] / kDeg);
    EXPECT_LT(rms[1], 0.3 * rms[0]) << names[j];
  }
  // A non-finite feed-forward counts as zero.
  ASSERT_TRUE(sim->Reset(th0));
  const Vec3 a = sim->Step(th0, Vec3::Constant(std::nan(""))).theta;
  ASSERT_TRUE(sim->Reset(th0));
  const Vec3 b = sim->Step(th0).theta;
  EXPECT_EQ(a, b);
}

// MachineSimOptions::valve_time_constant: the spools follow the demand as a first-order lag.
// With the PI off (kp = ki = 0; the preloaded integrator holds the pose) a joint-rate step of
// 0.2 rad/s through the feed-forward, the joint's rate from MuJoCo over 1 s. A first-order lag in
// series with the front's own response adds its time constant to the step response's mean delay
// (the integral of 1 - rate / demand; mean delays of systems in series add): with T = 0.1 s
// the mean delay grows by 0.1 s on every joint, and the response is monotonic (no overshoot
// beyond 2 %).
TEST(MachineSim, ValveLagAddsItsTimeConstantToTheMeanDelay) {
  MachineSimOptions o = Quiet();
  o.kp = o.ki = Vec3::Zero();
  const Vec3 th0 = ThetaAt(0.5, 0.5, 0.5);
  const char* names[3] = {"boom", "arm", "bucket"};
  for (int j = 0; j < 3; ++j) {
    double delay[2] = {0.0, 0.0};
    for (int k = 0; k < 2; ++k) {
      o.valve_time_constant = k == 0 ? 0.0 : 0.1;
      auto sim = MakeSim(o);
      ASSERT_TRUE(sim->Reset(th0));
      Vec3 rate = Vec3::Zero();
      rate(j) = 0.2;
      double peak = 0.0;
      for (int s = 1; s <= 100; ++s) {
        sim->Step(th0, rate);
        const double y = sim->theta_dot()(j) / rate(j);
        delay[k] += (1.0 - y) * o.control_period;
        peak = std::max(peak, y);
      }
      ASSERT_TRUE(sim->healthy());
      EXPECT_LT(peak, 1.02) << names[j];
    }
    std::printf("valve lag 0.1 s, %-6s: mean delay of the rate step %.4f s without, %.4f s with\n",
                names[j], delay[0], delay[1]);
    EXPECT_NEAR(delay[1] - delay[0], 0.1, 0.01) << names[j];
  }
  o.valve_time_constant = 1.5;
  std::string why;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("valve_time_constant"), std::string::npos) << why;
}

TEST(MachineSim, DeterministicForTheSameSeedAndInputs) {
  MachineSimOptions o;
  o.seed = 42;
  auto a = MakeSim(o), b = MakeSim(o);
  const Vec3 th0 = ThetaAt(0.5, 0.5, 0.5);
  ASSERT_TRUE(a->Reset(th0));
  ASSERT_TRUE(b->Reset(th0));
  Tether ta(a->tooth(), 5e6, 5e4), tb(b->tooth(), 5e6, 5e4);
  a->SetContactModel(&ta);
  b->SetContactModel(&tb);
  std::vector<SensorReadings> first;
  for (int s = 0; s < 300; ++s) {
    const Vec3 target = th0 + 0.1 * std::sin(0.02 * s) * Vec3(1.0, -1.0, 1.5);
    const SensorReadings ra = a->Step(target);
    const SensorReadings& rb = b->Step(target);
    first.push_back(ra);
    ASSERT_EQ(ra.time, rb.time);
    for (int i = 0; i < 3; ++i) {
      ASSERT_EQ(ra.theta(i), rb.theta(i)) << s;
      ASSERT_EQ(ra.theta_dot(i), rb.theta_dot(i)) << s;
    }
    for (std::size_t i = 0; i < 6; ++i) ASSERT_EQ(ra.pressure[i], rb.pressure[i]) << s;
  }
  // Reset replays the run; another seed changes the noise only.
  ASSERT_TRUE(a->Reset(th0));
  ta.anchor_ = a->tooth();
  for (int s = 0; s < 300; ++s) {
    const Vec3 target = th0 + 0.1 * std::sin(0.02 * s) * Vec3(1.0, -1.0, 1.5);
    const SensorReadings& r = a->Step(target);
    ASSERT_EQ(r.theta, first[static_cast<std::size_t>(s)].theta) << s;
    ASSERT_EQ(r.pressure, first[static_cast<std::size_t>(s)].pressure) << s;
  }
  ASSERT_TRUE(b->Reset(th0, 43));
  EXPECT_NE(b->readings().theta, a->readings().theta);
}

TEST(MachineSim, NoiseHasTheConfiguredSigma) {
  MachineSimOptions o;
  o.angle_noise = 2e-3;
  o.rate_noise = 1e-2;
  o.pressure_noise = 2e5;
  auto sim = MakeSim(o);
  const Vec3 th0 = ThetaAt(0.4, 0.6, 0.5);
  ASSERT_TRUE(sim->Reset(th0));
  const int n = 4000;
  Vec3 sa = Vec3::Zero(), sa2 = Vec3::Zero(), sr = Vec3::Zero(), sr2 = Vec3::Zero();
  double sp = 0.0, sp2 = 0.0;
  for (int s = 0; s < n; ++s) {
    const SensorReadings& r = sim->Step(th0);
    const Vec3 ea = r.theta - sim->theta(), er = r.theta_dot - sim->theta_dot();
    sa += ea;
    sa2 += ea.cwiseProduct(ea);
    sr += er;
    sr2 += er.cwiseProduct(er);
    // Boom head side: far from zero, so the non-negativity clamp never acts.
    const double ep = r.pressure[0] - sim->mean_pressures()[0];
    sp += ep;
    sp2 += ep * ep;
    EXPECT_EQ(r.swing, 0.0);
  }
  for (int i = 0; i < 3; ++i) {
    const double ma = sa(i) / n, sda = std::sqrt(sa2(i) / n - ma * ma);
    const double mr = sr(i) / n, sdr = std::sqrt(sr2(i) / n - mr * mr);
    EXPECT_NEAR(sda, o.angle_noise, 0.1 * o.angle_noise) << i;
    EXPECT_NEAR(ma, 0.0, 4.0 * o.angle_noise / std::sqrt(n)) << i;
    EXPECT_NEAR(sdr, o.rate_noise, 0.1 * o.rate_noise) << i;
    EXPECT_NEAR(mr, 0.0, 4.0 * o.rate_noise / std::sqrt(n)) << i;
  }
  const double mp = sp / n, sdp = std::sqrt(sp2 / n - mp * mp);
  EXPECT_NEAR(sdp, o.pressure_noise, 0.1 * o.pressure_noise);
  // The held pose stays put despite the noise fed back through the PI.
  EXPECT_LT((sim->theta() - th0).cwiseAbs().maxCoeff(), 0.2 * kDeg);
}

// MachineSimOptions::pressure_offset / angle_offset: constant sensor offsets per machine (six
// pressures, three IMU angles), the same after every Reset (a calibration error, not noise),
// drawn with the configured sigmas over machines. The joint controller reads the same IMUs, so
// the machine holds the target minus the angle offset.
TEST(MachineSim, SensorOffsetsAreConstantPerMachineWithTheConfiguredSigma) {
  MachineSimOptions o = Quiet();
  o.pressure_offset = 3e5;
  o.angle_offset = 0.01;
  const Vec3 th0 = ThetaAt(0.4, 0.6, 0.5);
  double sum = 0.0, sum2 = 0.0, asum = 0.0, asum2 = 0.0;
  int n = 0, an = 0;
  std::array<double, 6> first{};
  for (std::uint64_t seed = 1; seed <= 60; ++seed) {
    o.seed = seed;
    auto sim = MakeSim(o);
    ASSERT_TRUE(sim->Reset(th0, 7));
    const std::array<double, 6> offsets = sim->pressure_offsets();
    const Vec3 angles = sim->angle_offsets();
    for (int s = 0; s < 3; ++s) {
      const SensorReadings& r = sim->Step(th0);
      // Boom head side: far above zero, so the clamp at 0 never acts; no noise.
      EXPECT_NEAR(r.pressure[0] - sim->mean_pressures()[0], offsets[0], 1e-6);
      EXPECT_LT((r.theta - sim->theta() - angles).cwiseAbs().maxCoeff(), 1e-12);
    }
    ASSERT_TRUE(sim->Reset(th0, 8));  // another round: the same sensors
    EXPECT_EQ(sim->pressure_offsets(), offsets);
    EXPECT_EQ(sim->angle_offsets(), angles);
    if (seed == 1) first = offsets;
    if (seed == 2) {
      EXPECT_NE(offsets, first);
    }
    if (seed <= 3) {  // the PI settles where the IMUs read the target
      for (int s = 0; s < 500; ++s) sim->Step(th0);
      EXPECT_LT((sim->theta() - (th0 - angles)).cwiseAbs().maxCoeff(), 1e-4) << seed;
    }
    for (double v : offsets) {
      sum += v;
      sum2 += v * v;
      ++n;
    }
    for (int i = 0; i < 3; ++i) {
      asum += angles(i);
      asum2 += angles(i) * angles(i);
      ++an;
    }
  }
  const double mean = sum / n, sd = std::sqrt(sum2 / n - mean * mean);
  EXPECT_NEAR(sd, o.pressure_offset, 0.12 * o.pressure_offset);
  EXPECT_NEAR(mean, 0.0, 4.0 * o.pressure_offset / std::sqrt(n));
  const double amean = asum / an, asd = std::sqrt(asum2 / an - amean * amean);
  EXPECT_NEAR(asd, o.angle_offset, 0.2 * o.angle_offset);
  EXPECT_NEAR(amean, 0.0, 4.0 * o.angle_offset / std::sqrt(an));
  // 0 (the default) leaves the sensors without an offset.
  o.pressure_offset = o.angle_offset = 0.0;
  auto clean = MakeSim(o);
  ASSERT_TRUE(clean->Reset(th0));
  for (double v : clean->pressure_offsets()) EXPECT_EQ(v, 0.0);
  EXPECT_EQ(clean->angle_offsets(), Vec3::Zero());
  std::string why;
  o.pressure_offset = -1.0;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("pressure_offset"), std::string::npos) << why;
  // 1e300 Pa: every round faulted before it began (xcv-eval --pressure-offset 1e300).
  for (const double bad : {1.0e7 * (1 + 1e-12), 1e300}) {
    o.pressure_offset = bad;
    EXPECT_FALSE(o.IsValid(&why));
    EXPECT_EQ(why, "pressure_offset: must be in [0, 1e7] Pa");
    o.pressure_offset = 0.0;
    o.pressure_noise = bad;
    EXPECT_FALSE(o.IsValid(&why));
    EXPECT_EQ(why, "pressure_noise: must be in [0, 1e7] Pa");
    o.pressure_noise = 1.0e7;
    EXPECT_TRUE(o.IsValid(&why)) << why;
  }
  o.pressure_offset = 0.0;
  o.angle_offset = 0.2;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("angle_offset"), std::string::npos) << why;
}

TEST(MachineSim, StepDoesNotAllocate) {
  auto sim = MakeSim();
  ConstantForce contact(Vec2(1e3, 2e3));
  sim->SetContactModel(&contact);
  const Vec3 th0 = ThetaAt(0.5, 0.5, 0.5);
  xcv::testing::AllocationGuard guard;
  ASSERT_TRUE(sim->Reset(th0));
  for (int s = 0; s < 100; ++s) sim->Step(th0 + Vec3(0.01 * s, 0.0, 0.0));
  EXPECT_EQ(guard.allocations(), 0u);
}

TEST(MachineSim, RejectsBadInputs) {
  auto sim = MakeSim();
  const Vec3 th0 = ThetaAt(0.5, 0.5, 0.5);
  ASSERT_TRUE(sim->Reset(th0));
  // Any 2 pi representative of the target is the same pose.
  for (int s = 0; s < 50; ++s) sim->Step(th0 + Vec3(0.0, 0.0, -2 * kPi));
  EXPECT_LT((sim->theta() - th0).cwiseAbs().maxCoeff(), 0.2 * kDeg);
  EXPECT_FALSE(sim->Reset(Vec3(std::nan(""), 0.0, 0.0)));
  // A non-finite target holds the last one.
  for (int s = 0; s < 50; ++s) sim->Step(Vec3(0.0, std::nan(""), 0.0));
  EXPECT_TRUE(sim->healthy());
  EXPECT_LT((sim->theta() - th0).cwiseAbs().maxCoeff(), 0.2 * kDeg);
}

}  // namespace
}  // namespace xcv::sim
