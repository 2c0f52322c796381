// Tests of the base-parameter dynamics (xcv/dynamics.h) and of the momentum observer in the
// closed loop, against truth this project did not derive:
//  - MuJoCo's inertia matrix (mj_fullM) and bias forces (qfrc_bias, qfrc_passive) of the
//    five-hinge front with its closed bucket four-bar, projected onto the three absolute angles
//    along the loop-closure constraint;
//  - a second implementation of M and g from the raw link parameters (COM Jacobians);
//  - finite differences for dM/dt (passivity) and dp/dt;
//  - the simulator (MachineSim, noise off) with a contact model that applies a known constant
//    force at the tooth, for the observer's f_ext, and a known weight in the bucket for the
//    payload weighing.
#include "xcv/dynamics.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <string>

#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <gtest/gtest.h>
#include <unistd.h>

#include "xcv/json_io.h"
#include "xcv/kinematics.h"
#include "xcv/machine_config.h"
#include "xcv/momentum_observer.h"
#include "xcv/sim/bucket_contact.h"
#include "xcv/sim/front_model.h"
#include "xcv/sim/machine_sim.h"
#include "xcv/types.h"

#include "support/alloc_guard.h"
#include "support/shipped_machine.h"

namespace xcv {
namespace {

constexpr double kDeg = kPi / 180.0;

using sim::FrontIndices;
using sim::FrontModelOptions;
using sim::MachineSim;
using sim::MachineSimOptions;
using Mat5 = Eigen::Matrix<double, 5, 5>;
using Mat53 = Eigen::Matrix<double, 5, 3>;
using Vec5 = Eigen::Matrix<double, 5, 1>;

const MachineConfig& Config() { return testing::ShippedMachine(); }

const Kinematics& Kin() { return testing::ShippedKinematics(); }

// Absolute angles at fractions (a, b, c) of the boom, arm and bucket joint ranges.
Vec3 ThetaAt(double a, double b, double c) { return testing::ShippedThetaAt(a, b, c); }

Vec3 RandomTheta(std::mt19937* rng) {
  std::uniform_real_distribution<double> u(0.0, 1.0);
  return ThetaAt(u(*rng), u(*rng), u(*rng));
}

Vec3 RandomVec(std::mt19937* rng, double scale) {
  std::uniform_real_distribution<double> u(-scale, scale);
  return Vec3(u(*rng), u(*rng), u(*rng));
}

// --- MuJoCo ground truth ------------------------------------------------------------------------

// A compiled front model with scratch data.
struct Front {
  sim::MjModelPtr model;
  sim::MjDataPtr data;
  FrontIndices idx;
  FrontModelOptions options;
};

// `link_scale` scales the guide and push links' masses and inertias in the compiled model (1:
// the model as the simulator runs it).
Front MakeFront(const FrontModelOptions& options, double link_scale = 1.0) {
  Front f;
  f.options = options;
  Status s = sim::LoadFrontModel(Config(), options, &f.model);
  EXPECT_TRUE(s.ok()) << s.ToString();
  s = sim::FindFrontIndices(*f.model, &f.idx);
  EXPECT_TRUE(s.ok()) << s.ToString();
  mjModel* m = f.model.get();
  for (int b : {f.idx.body_guide, f.idx.body_push}) {
    m->body_mass[b] *= link_scale;
    for (int k = 0; k < 3; ++k) m->body_inertia[3 * b + k] *= link_scale;
  }
  f.data.reset(mj_makeData(f.model.get()));
  return f;
}

// The TRUE base parameters of a MuJoCo front (see sim::TrueDynamicsParams).
DynamicsParams TrueParams(const Front& f) {
  return sim::TrueDynamicsParams(Config(), *f.model, f.idx, f.options.joint_damping);
}

// dq/dtheta (5 x 3) along the loop closure at the pose in `d` (kinematics computed): the main
// hinges are the relative angles (rows T), the linkage hinges follow from J_c dq = 0 at K.
Mat53 ConstrainedBasis(const Front& f, const mjData& d) {
  const mjModel& m = *f.model;
  const FrontIndices& ix = f.idx;
  double jg[15], jp[15];
  mj_jacSite(&m, &d, jg, nullptr, ix.site_linkage_joint);
  mj_jacSite(&m, &d, jp, nullptr, ix.site_linkage_joint_push);
  Eigen::Matrix<double, 2, 5> jc;
  for (int r = 0; r < 2; ++r) {
    for (int c = 0; c < 5; ++c) jc(r, c) = jg[r * 5 + c] - jp[r * 5 + c];
  }
  Mat2 jl;
  jl.col(0) = jc.col(ix.q_guide);
  jl.col(1) = jc.col(ix.q_push);
  const int main_dof[3] = {ix.q_boom, ix.q_arm, ix.q_bucket};
  Mat53 v_rel = Mat53::Zero();
  for (int i = 0; i < 3; ++i) {
    v_rel(main_dof[i], i) = 1.0;
    const Vec2 x = -jl.inverse() * jc.col(main_dof[i]);
    v_rel(ix.q_guide, i) = x.x();
    v_rel(ix.q_push, i) = x.y();
  }
  Mat3 t;
  t << 1, 0, 0, -1, 1, 0, 0, -1, 1;
  return v_rel * t;
}

Mat53 BasisAt(const Front& f, const Vec3& theta) {
  mjData* d = f.data.get();
  EXPECT_TRUE(sim::SetFrontPose(*f.model, Kin(), f.idx, theta, d));
  mj_kinematics(f.model.get(), d);
  mj_comPos(f.model.get(), d);
  return ConstrainedBasis(f, *d);
}

// MuJoCo's dynamics projected onto the absolute angles: at the assembled pose theta, with
// qvel = V theta_d and qacc = V theta_dd + Vdot theta_d,
//   M3 = V^T M5 V,  bias3 = V^T (M5 Vdot theta_d + qfrc_bias - qfrc_passive),
//   tau = M3 theta_dd + bias3  (the torque conjugate to theta that produces the motion; the
//   loop-closure force does no work along V).
struct Projected {
  Mat3 m = Mat3::Zero();
  Vec3 bias = Vec3::Zero();     // Coriolis + gravity + hinge damping
  Vec3 gravity = Vec3::Zero();  // V^T qfrc_bias at theta_d = 0
  Vec3 tau = Vec3::Zero();
};

Projected MujocoProjected(const Front& f, const Vec3& th, const Vec3& w, const Vec3& a) {
  const mjModel& m = *f.model;
  mjData* d = f.data.get();
  // Vdot theta_d by central differences of V along theta_d (V is smooth; h^2 error ~ 1e-12).
  const double h = 1e-5;
  const Vec5 vdot_w = (BasisAt(f, th + h * w) - BasisAt(f, th - h * w)) / (2.0 * h) * w;
  Projected out;
  for (int pass = 0; pass < 2; ++pass) {
    const Mat53 v = BasisAt(f, th);
    const Vec5 qvel = pass == 0 ? Vec5(Vec5::Zero()) : Vec5(v * w);
    for (int i = 0; i < 5; ++i) d->qvel[i] = qvel(i);
    mj_forward(&m, d);
    double dense[25];
    mj_fullM(&m, dense, d->qM);
    const Mat5 m5 = Eigen::Map<const Eigen::Matrix<double, 5, 5, Eigen::RowMajor>>(dense);
    const Vec5 bias5 = Eigen::Map<const Vec5>(d->qfrc_bias);
    const Vec5 passive5 = Eigen::Map<const Vec5>(d->qfrc_passive);
    if (pass == 0) {
      out.gravity = v.transpose() * bias5;
      continue;
    }
    out.m = v.transpose() * m5 * v;
    out.bias = v.transpose() * (m5 * vdot_w + bias5 - passive5);
    out.tau = out.m * a + out.bias;
  }
  return out;
}

// --- base parameters: mapping and internal consistency -------------------------------------------

// A second implementation from the raw parameters: M = sum m J_c^T J_c + I e_i e_i^T with the COM
// Jacobians of the chain, g = sum m 9.81 J_c^T (0, 1).
void RawModel(const MassPriors& mp, const Vec3& th, Mat3* m, Vec3* g) {
  const MachineConfig& c = Config();
  const LinkMass* links[3] = {&mp.boom, &mp.arm, &mp.bucket};
  const double len[2] = {c.boom_length, c.arm_length};
  *m = Mat3::Zero();
  *g = Vec3::Zero();
  for (int i = 0; i < 3; ++i) {
    Eigen::Matrix<double, 2, 3> j = Eigen::Matrix<double, 2, 3>::Zero();
    for (int k = 0; k < i; ++k) j.col(k) = len[k] * Vec2(-std::sin(th(k)), std::cos(th(k)));
    j.col(i) = Perp(Rot2(th(i)) * links[i]->com);
    *m += links[i]->mass * j.transpose() * j;
    (*m)(i, i) += links[i]->inertia;
    *g += links[i]->mass * kGravity * j.transpose() * Vec2(0.0, 1.0);
  }
}

TEST(Dynamics, BaseParametersReproduceTheRawModel) {
  const DynamicsParams p = DynamicsParamsFromPriors(Config());
  std::string why;
  ASSERT_TRUE(p.IsValid(&why)) << why;
  const Dynamics dyn(p);
  const MassPriors& mp = Config().mass_priors;
  // The mapping by hand for one parameter: boom.j = I1 + m1 |c1|^2 + (m2 + m3) l1^2.
  EXPECT_NEAR(p.p[kBoomJ],
              mp.boom.inertia + mp.boom.mass * mp.boom.com.squaredNorm() +
                  (mp.arm.mass + mp.bucket.mass) * 6.45 * 6.45,
              1e-9);
  std::mt19937 rng(7);
  double worst_m = 0.0, worst_g = 0.0;
  for (int n = 0; n < 500; ++n) {
    const Vec3 th = RandomTheta(&rng);
    Mat3 m_raw;
    Vec3 g_raw;
    RawModel(mp, th, &m_raw, &g_raw);
    worst_m = std::max(worst_m, (dyn.MassMatrix(th) - m_raw).norm() / m_raw.norm());
    worst_g = std::max(worst_g, (dyn.Gravity(th) - g_raw).norm() / g_raw.norm());
  }
  EXPECT_LT(worst_m, 1e-13);
  EXPECT_LT(worst_g, 1e-13);
}

TEST(Dynamics, RegressorEqualsTheModelAndTheModelIsConsistent) {
  std::mt19937 rng(11);
  double worst_y = 0.0, worst_sym = 0.0, worst_skew = 0.0, worst_cct = 0.0, worst_pdot = 0.0,
         min_eig = 1e300;
  for (int n = 0; n < 300; ++n) {
    // Random physical raw parameters around the priors (masses, inertias x0.7..1.3, COMs
    // moved up to 0.3 m), random friction, and random states.
    MassPriors mp = Config().mass_priors;
    std::uniform_real_distribution<double> u(0.7, 1.3), dc(-0.3, 0.3), fr(0.0, 3000.0);
    for (LinkMass* l : {&mp.boom, &mp.arm, &mp.bucket}) {
      l->mass *= u(rng);
      l->inertia *= u(rng);
      l->com += Vec2(dc(rng), dc(rng));
    }
    DynamicsParams p = DynamicsParamsFromPriors(Config());
    p.p =
        BaseParametersFromRaw(Config().boom_length, Config().arm_length, mp.boom, mp.arm, mp.bucket,
                              Vec3(fr(rng), fr(rng), fr(rng)), Vec3(fr(rng), fr(rng), fr(rng)));
    std::string why;
    ASSERT_TRUE(p.IsValid(&why)) << why;
    p.coulomb_velocity = n % 3 == 0 ? 0.0 : 0.02;
    const Dynamics dyn(p);
    const Vec3 th = RandomTheta(&rng), w = RandomVec(&rng, 0.8), a = RandomVec(&rng, 2.0);
    const Vec3 tau = dyn.InverseDynamics(th, w, a);
    const Vec3 tau_y = dyn.Regressor(th, w, a) * p.vector();
    const Mat3 m = dyn.MassMatrix(th), c = dyn.Coriolis(th, w);
    const Vec3 direct = m * a + c * w + dyn.Gravity(th) + dyn.Friction(w);
    worst_y = std::max(worst_y, (tau_y - direct).norm() / direct.norm());
    worst_y = std::max(worst_y, (tau - direct).norm() / direct.norm());
    worst_sym = std::max(worst_sym, (m - m.transpose()).norm());
    min_eig = std::min(min_eig, Eigen::SelfAdjointEigenSolver<Mat3>(m).eigenvalues().minCoeff());
    // dM/dt along theta_d by central differences; dM/dt - 2C skew, dM/dt = C + C^T.
    const double h = 1e-6;
    const Mat3 mdot = (dyn.MassMatrix(th + h * w) - dyn.MassMatrix(th - h * w)) / (2 * h);
    const Mat3 n_mat = mdot - 2.0 * c;
    worst_skew = std::max(worst_skew, (n_mat + n_mat.transpose()).norm() / m.norm());
    worst_cct = std::max(worst_cct, (mdot - c - c.transpose()).norm() / m.norm());
    // dp/dt = tau - tau_mu - beta along theta(t) = th + w t + a t^2 / 2.
    auto p_at = [&](double t) { return dyn.Momentum(th + w * t + 0.5 * a * t * t, w + a * t); };
    const Vec3 pdot = (p_at(h) - p_at(-h)) / (2 * h);
    const Vec3 pdot_model = tau - dyn.Friction(w) - dyn.Beta(th, w);
    worst_pdot = std::max(worst_pdot, (pdot - pdot_model).norm() / tau.norm());
  }
  std::printf(
      "consistency: |Yp - (M a + C w + g + f)| <= %.2g, asym %.2g, min eig M %.4g, "
      "|sym(Mdot - 2C)| <= %.2g, |Mdot - C - C^T| <= %.2g, |pdot - (tau - f - beta)| <= "
      "%.2g\n",
      worst_y, worst_sym, min_eig, worst_skew, worst_cct, worst_pdot);
  EXPECT_LT(worst_y, 1e-13);
  EXPECT_EQ(worst_sym, 0.0);
  EXPECT_GT(min_eig, 100.0);  // kg m^2
  EXPECT_LT(worst_skew, 1e-8);
  EXPECT_LT(worst_cct, 1e-8);
  EXPECT_LT(worst_pdot, 1e-7);
}

TEST(Dynamics, FrictionActsOnTheRelativeJointRates) {
  DynamicsParams p = DynamicsParamsFromPriors(Config(), Vec3(100, 200, 300), Vec3(10, 20, 30));
  p.coulomb_velocity = 0.0;
  const Dynamics dyn(p);
  // All links turning together: no relative motion except the boom's.
  const Vec3 f = dyn.Friction(Vec3(0.5, 0.5, 0.5));
  EXPECT_NEAR(f(0), 100 + 10 * 0.5, 1e-12);
  EXPECT_NEAR(f(1), 0.0, 1e-12);
  EXPECT_NEAR(f(2), 0.0, 1e-12);
  // Only the bucket turning (absolute): bucket joint +, arm reaction -.
  const Vec3 g = dyn.Friction(Vec3(0.0, 0.0, -0.2));
  EXPECT_NEAR(g(2), -300 - 30 * 0.2, 1e-12);
  EXPECT_NEAR(g(1), 300 + 30 * 0.2, 1e-12);
  EXPECT_NEAR(g(0), 0.0, 1e-12);
  // Dissipative: power tau_mu . theta_d >= 0.
  std::mt19937 rng(3);
  for (int n = 0; n < 100; ++n) {
    const Vec3 w = RandomVec(&rng, 1.0);
    EXPECT_GE(dyn.Friction(w).dot(w), 0.0);
  }
  // Smoothed sign: tanh(v / 0.02).
  p.coulomb_velocity = 0.02;
  const Dynamics smooth(p);
  EXPECT_NEAR(smooth.Friction(Vec3(0.01, 0.01, 0.01))(0), 100 * std::tanh(0.5) + 10 * 0.01, 1e-12);
}

TEST(Dynamics, QueriesNeverAllocate) {
  const Dynamics dyn(DynamicsParamsFromPriors(Config(), Vec3(1, 2, 3), Vec3(4, 5, 6)));
  const Vec3 th = ThetaAt(0.5, 0.5, 0.5), w(0.1, -0.2, 0.3), a(1, 2, 3);
  testing::AllocationGuard guard;
  double s = 0.0;
  for (int k = 0; k < 100; ++k) {
    s += dyn.MassMatrix(th).sum() + dyn.Coriolis(th, w).sum() + dyn.Gravity(th).sum() +
         dyn.Friction(w).sum() + dyn.Beta(th, w).sum() + dyn.InverseDynamics(th, w, a).sum() +
         dyn.ForwardDynamics(th, w, a).sum() + dyn.Regressor(th, w, a).sum() +
         dyn.Momentum(th, w).sum();
  }
  EXPECT_EQ(guard.allocations(), 0u);
  EXPECT_TRUE(std::isfinite(s));
}

// --- against MuJoCo ----------------------------------------------------------------------------

struct Agreement {
  double scale = 0.0;             // max |gravity torque| over the samples (the boom's) [N m]
  Vec3 worst_tau = Vec3::Zero();  // max |Y p_true - tau_mujoco| per joint [N m]
  double worst_m = 0.0;           // max |M - M3| / |M3|
  double worst_g = 0.0;           // max |g - g3| [N m]
};

Agreement CompareWithMujoco(const Front& f, int samples, unsigned seed) {
  const DynamicsParams truth = TrueParams(f);
  const Dynamics dyn(truth);
  std::mt19937 rng(seed);
  Agreement ag;
  for (int n = 0; n < samples; ++n) {
    const Vec3 th = RandomTheta(&rng), w = RandomVec(&rng, 0.6), a = RandomVec(&rng, 1.5);
    const Projected pr = MujocoProjected(f, th, w, a);
    const Vec3 tau = dyn.Regressor(th, w, a) * truth.vector();
    ag.worst_tau = ag.worst_tau.cwiseMax((tau - pr.tau).cwiseAbs());
    ag.worst_m = std::max(ag.worst_m, (dyn.MassMatrix(th) - pr.m).norm() / pr.m.norm());
    ag.worst_g = std::max(ag.worst_g, (dyn.Gravity(th) - pr.gravity).cwiseAbs().maxCoeff());
    ag.scale = std::max(ag.scale, pr.gravity.cwiseAbs().maxCoeff());
  }
  return ag;
}

// With the linkage made massless (the guide and push links' masses and inertias scaled by
// 1e-9 in the compiled model, no linkage damping) the 3-link base-parameter model IS MuJoCo's
// constrained front: inverse dynamics agree to ~1e-9 of the gravity torque scale. This checks M,
// C, g, the friction mapping and the base-parameter folding against an independent
// implementation.
TEST(DynamicsVsMujoco, ExactWithAMasslessLinkage) {
  FrontModelOptions o;
  o.linkage_damping = 0.0;
  const Front f = MakeFront(o, 1e-9);
  const Agreement ag = CompareWithMujoco(f, 300, 5);
  std::printf(
      "MuJoCo, massless linkage: |Yp - tau| <= (%.3g, %.3g, %.3g) N m = %.2g of %.4g N m; "
      "|dM|/|M| <= %.2g, |dg| <= %.3g N m\n",
      ag.worst_tau(0), ag.worst_tau(1), ag.worst_tau(2), ag.worst_tau.maxCoeff() / ag.scale,
      ag.scale, ag.worst_m, ag.worst_g);
  EXPECT_GT(ag.scale, 3e5);
  EXPECT_LT(ag.worst_tau.maxCoeff(), 1e-8 * ag.scale);
  EXPECT_LT(ag.worst_m, 1e-8);
  EXPECT_LT(ag.worst_g, 1e-8 * ag.scale);
}

// The shipped model: guide and push links of 8.75 kg each move relative to the bucket, so a
// rigid lumping is exact only in the reference pose. The residual is the linkage's (it scales
// with the links' mass: 3.7e-13 of the scale above when they are massless): measured 0.04 % of
// the gravity torque scale (up to ~130 N m on any joint; ~0.8 % of the bucket's own gravity
// torque). Bound: 0.1 % of the scale. A least-squares fit of the base parameters to the same
// samples (what identification could reach) still leaves about 50 N m: the linkage's motion
// relative to the bucket is not in the span of the 3-link regressor.
TEST(DynamicsVsMujoco, ShippedModelWithinTheLinkageEffect) {
  const Front f = MakeFront(FrontModelOptions());
  const Agreement ag = CompareWithMujoco(f, 300, 5);
  std::printf(
      "MuJoCo, shipped linkage: |Yp - tau| <= (%.3g, %.3g, %.3g) N m = %.2g of %.4g N m; "
      "|dM|/|M| <= %.2g, |dg| <= %.3g N m\n",
      ag.worst_tau(0), ag.worst_tau(1), ag.worst_tau(2), ag.worst_tau.maxCoeff() / ag.scale,
      ag.scale, ag.worst_m, ag.worst_g);
  EXPECT_LT(ag.worst_tau.maxCoeff(), 1e-3 * ag.scale);
  // The true parameters of the shipped model are the mass priors' (FrontMjcf's split).
  const DynamicsParams truth = TrueParams(f);
  const DynamicsParams prior =
      DynamicsParamsFromPriors(Config(), Vec3::Zero(), Vec3::Constant(f.options.joint_damping));
  for (int k = 0; k < kNumDynamicsParams; ++k) {
    const std::size_t i = static_cast<std::size_t>(k);
    EXPECT_NEAR(truth.p[i], prior.p[i], 1e-9 * std::max(1.0, std::abs(prior.p[i])))
        << kDynamicsParamNames[i];
  }
  // Least-squares fit over 300 random states (Coulomb columns left out: MuJoCo has none).
  const Dynamics dyn(truth);
  std::mt19937 rng(17);
  constexpr int kN = 300;
  Eigen::Matrix<double, 3 * kN, 12> y;
  Eigen::Matrix<double, 3 * kN, 1> tau;
  for (int n = 0; n < kN; ++n) {
    const Vec3 th = RandomTheta(&rng), w = RandomVec(&rng, 0.6), a = RandomVec(&rng, 1.5);
    const DynamicsRegressor yn = dyn.Regressor(th, w, a);
    y.block<3, 9>(3 * n, 0) = yn.leftCols<9>();
    y.block<3, 3>(3 * n, 9) = yn.rightCols<3>();
    tau.segment<3>(3 * n) = MujocoProjected(f, th, w, a).tau;
  }
  const Eigen::Matrix<double, 12, 1> fit = y.colPivHouseholderQr().solve(tau);
  const double fit_worst = (y * fit - tau).cwiseAbs().maxCoeff();
  std::printf(
      "  least-squares base parameters: max residual %.3g N m; bucket.mx %.2f vs %.2f, "
      "bucket.my %.2f vs %.2f, bucket.j %.1f vs %.1f (fit vs lumped)\n",
      fit_worst, fit(kBucketMx), truth.p[kBucketMx], fit(kBucketMy), truth.p[kBucketMy],
      fit(kBucketJ), truth.p[kBucketJ]);
  EXPECT_LT(fit_worst, 1e-3 * ag.scale);
}

// --- parameter file ------------------------------------------------------------------------------

TEST(DynamicsParams, JsonRoundTripAndErrorsNameTheField) {
  DynamicsParams p = DynamicsParamsFromPriors(Config(), Vec3(1, 2, 3), Vec3(4, 5, 6));
  p.provenance.tool = "dynamics_test";
  p.provenance.tool_version = "1";
  p.provenance.created = "2026-01-01T00:00:00Z";
  p.provenance.data_digest = "abc";
  p.coulomb_velocity = 0.015;
  const Json j = DynamicsParamsToJson(p);
  EXPECT_EQ(j.value("format", ""), "xcv-dynamics");
  EXPECT_EQ(j.value("version", 0), 1);
  DynamicsParams q;
  Status s = ParseDynamicsParams(j, "dyn.json", &q);
  ASSERT_TRUE(s.ok()) << s.ToString();
  EXPECT_EQ(q.p, p.p);
  EXPECT_EQ(q.boom_length, p.boom_length);
  EXPECT_EQ(q.coulomb_velocity, 0.015);
  EXPECT_EQ(q.provenance.tool, "dynamics_test");
  EXPECT_EQ(q.provenance.method, "mass priors");
  EXPECT_EQ(q.provenance.data_digest, "abc");
  EXPECT_TRUE(CheckDynamicsParams(q, Config()).ok());

  auto expect_error = [](Json bad, const std::string& needle) {
    DynamicsParams out;
    const Status st = ParseDynamicsParams(bad, "dyn.json", &out);
    EXPECT_FALSE(st.ok()) << needle;
    EXPECT_NE(st.message().find(needle), std::string::npos) << st.message();
    EXPECT_EQ(st.message().rfind("dyn.json: ", 0), 0u) << st.message();
  };
  Json bad = j;
  bad["parameters"].erase("arm.j");
  expect_error(bad, "parameters.arm.j: missing");
  bad = j;
  bad["parameters"]["arm.k"] = 1.0;
  expect_error(bad, "parameters.arm.k: unknown");
  bad = j;
  bad["parameters"]["bucket.mx"] = "heavy";
  expect_error(bad, "parameters.bucket.mx: expected a number");
  bad = j;
  bad["format"] = "xcv-model";
  expect_error(bad, "format");
  bad = j;
  bad["version"] = 2;
  expect_error(bad, "version: 2 is not supported");
  bad = j;
  bad["provenance"].erase("tool");
  expect_error(bad, "provenance.tool: missing");
  bad = j;
  bad["parameters"]["bucket.j"] = 1.0;  // far too small: M not positive definite
  expect_error(bad, "positive definite");
  bad = j;
  bad["parameters"]["arm.fv"] = -1.0;
  expect_error(bad, "parameters.arm.fv: must be >= 0");
  bad = j;
  bad["extra"] = 1;
  expect_error(bad, "extra: unknown field");
  // Plausibility bounds: finite is not enough.
  bad = j;
  bad["parameters"]["boom.j"] = 1e300;
  expect_error(bad, "parameters.boom.j: 1e+300 is not within +-1e+09 (plausibility bound");
  bad = j;
  bad["parameters"]["arm.mx"] = -1e9;
  expect_error(bad, "parameters.arm.mx: -1e+09 is not within +-1e+09");
  bad = j;
  bad["parameters"]["bucket.fv"] = 2e9;
  expect_error(bad, "parameters.bucket.fv: 2e+09 is not within");
  bad = j;
  bad["arm_length"] = 320.0;
  expect_error(bad, "arm_length: must be in (0, 100) m");

  DynamicsParams other = p;
  other.boom_length = 6.0;
  s = CheckDynamicsParams(other, Config());
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.message().find("boom_length"), std::string::npos) << s.message();
}

TEST(DynamicsParams, WriteAndReadAFile) {
  const std::string path = "/tmp/xcv_dynamics_test_" + std::to_string(::getpid()) + ".json";
  DynamicsParams p = DynamicsParamsFromPriors(Config(), Vec3(1, 2, 3), Vec3(4, 5, 6));
  ASSERT_TRUE(WriteDynamicsParams(path, p).ok());
  DynamicsParams q;
  const Status s = ReadDynamicsParams(path, &q);
  ASSERT_TRUE(s.ok()) << s.ToString();
  EXPECT_EQ(q.p, p.p);  // doubles round-trip bit for bit
  p.p[kBoomJ] = std::nan("");
  const Status w = WriteDynamicsParams(path, p);
  EXPECT_FALSE(w.ok());
  EXPECT_NE(w.message().find("boom.j"), std::string::npos) << w.message();
  ASSERT_TRUE(ReadDynamicsParams(path, &q).ok());  // the old file is intact
  std::remove(path.c_str());
  const Status missing = ReadDynamicsParams(path, &q);
  EXPECT_FALSE(missing.ok());
  EXPECT_NE(missing.message().find(path), std::string::npos);
}

// A file may record the machine its parameters were identified on (xcv-identify writes it):
// read back bit for bit (sources dropped), compared with a config field by field.
TEST(DynamicsParams, AFileRecordsTheMachineItWasIdentifiedOn) {
  const std::string path = "/tmp/xcv_dynamics_machine_" + std::to_string(::getpid()) + ".json";
  const MachineConfig config = Config();
  const DynamicsParams p = DynamicsParamsFromPriors(config, Vec3(1, 2, 3), Vec3(4, 5, 6));
  ASSERT_TRUE(WriteDynamicsParams(path, p, &config).ok());
  DynamicsParams q;
  std::optional<MachineConfig> on;
  ASSERT_TRUE(ReadDynamicsParams(path, &q, &on).ok());
  ASSERT_TRUE(on.has_value());
  MachineConfig without_sources = config;
  without_sources.sources.clear();
  EXPECT_TRUE(*on == without_sources);
  EXPECT_EQ(q.p, p.p);
  EXPECT_TRUE(CheckDynamicsMachine(on, config).ok());
  MachineConfig heavier = config;  // priors are not the machine
  heavier.mass_priors.arm.mass *= 2.0;
  EXPECT_TRUE(CheckDynamicsMachine(on, heavier).ok());
  MachineConfig swapped = config;
  swapped.bucket_cylinder.bore += 0.01;
  const Status s = CheckDynamicsMachine(on, swapped);
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(s.message().rfind("machine: bucket_cylinder.bore: identified on ", 0), 0u)
      << s.message();
  EXPECT_TRUE(CheckDynamicsMachine(std::nullopt, swapped).ok());  // nothing recorded
  MachineConfig renamed = config;
  renamed.name = "another machine";
  EXPECT_EQ(
      CheckDynamicsMachine(on, renamed).message(),
      "machine: identified on \"" + config.name + "\", not on the machine \"another machine\"");
  // A record that is not the parameters' own machine is refused by writer and reader.
  MachineConfig longer = config;
  longer.arm_length = 3.3;
  EXPECT_FALSE(WriteDynamicsParams(path, p, &longer).ok());
  Json j = DynamicsParamsToJson(p);
  j["machine"] = MachineConfigToJson(longer);
  const Status parsed = ParseDynamicsParams(j, "d.json", &q, &on);
  EXPECT_NE(parsed.message().find("arm_length"), std::string::npos) << parsed.message();
  j["machine"] = Json::object();
  EXPECT_NE(ParseDynamicsParams(j, "d.json", &q, &on).message().find("d.json: machine"),
            std::string::npos);
  // Without a record: nothing.
  ASSERT_TRUE(WriteDynamicsParams(path, p).ok());
  ASSERT_TRUE(ReadDynamicsParams(path, &q, &on).ok());
  EXPECT_FALSE(on.has_value());
  std::remove(path.c_str());
}

// --- the observer in the simulator
// ----------------------------------------------------------------

class ConstantToothForce : public sim::BucketContactModel {
 public:
  explicit ConstantToothForce(const Vec2& f) : f_(f) {}
  sim::BucketWrench Update(const sim::BucketState& s, double) override {
    sim::BucketWrench w;
    w.force = f_;
    w.point = s.tooth;
    return w;
  }
  Vec2 f_;
};

// A weight acting at a point fixed in the bucket (the soil's centre of mass).
class BucketWeight : public sim::BucketContactModel {
 public:
  BucketWeight(double mass, const Vec2& point_bucket, const Vec2& push = Vec2::Zero())
      : mass_(mass), point_(point_bucket), push_(push) {}
  sim::BucketWrench Update(const sim::BucketState& s, double) override {
    sim::BucketWrench w;
    w.force = Vec2(0.0, -mass_ * kGravity) + push_;
    w.point = s.pivot + Rot2(s.phi) * point_;
    return w;
  }
  double mass_;
  Vec2 point_;
  Vec2 push_;  // a contact's force on top of the weight [N]
};

MachineSimOptions Quiet() {
  MachineSimOptions o;
  o.angle_noise = o.rate_noise = o.pressure_noise = 0.0;
  return o;
}

struct ForceRun {
  double worst_mag = 0.0;  // max |(|f_est| - |f|)| / |f| after the settling time
  double worst_dir = 0.0;  // max direction error [rad]
  double final_mag = 0.0;  // relative magnitude error at the end
  double final_dir = 0.0;  // direction error at the end [rad]
  double max_rate = 0.0;   // largest |theta_d| seen [rad/s]
  bool saturated = false;  // any cylinder at relief
};

// Runs the sim with a constant tooth force `f` toward targets target(t), the observer fed with
// the noise-free readings and the TRUE parameters of the sim's MuJoCo model.
template <typename Target>
ForceRun RunForce(const Vec3& th0, const Vec2& f, double seconds, Target target) {
  std::unique_ptr<MachineSim> s;
  EXPECT_TRUE(MachineSim::Create(Config(), Quiet(), &s).ok());
  Front f_model = MakeFront(s->options().front);
  const DynamicsParams truth = TrueParams(f_model);
  std::unique_ptr<MomentumObserver> obs;
  const Status st = MomentumObserver::Create(Config(), truth, MomentumObserverOptions(), &obs);
  EXPECT_TRUE(st.ok()) << st.ToString();
  ConstantToothForce contact(f);
  s->SetContactModel(&contact);
  EXPECT_TRUE(s->Reset(th0));
  const sim::SensorReadings& r0 = s->readings();
  EXPECT_EQ(obs->Update(r0.time, r0.theta, r0.theta_dot, r0.pressure), ObserverStatus::kStarted);
  ForceRun run;
  const int steps = static_cast<int>(std::lround(seconds / 0.01));
  for (int k = 1; k <= steps; ++k) {
    const sim::SensorReadings& r = s->Step(target(k * 0.01));
    EXPECT_EQ(obs->Update(r.time, r.theta, r.theta_dot, r.pressure), ObserverStatus::kOk);
    for (bool b : s->saturated()) run.saturated = run.saturated || b;
    run.max_rate = std::max(run.max_rate, r.theta_dot.cwiseAbs().maxCoeff());
    const Vec2 est = obs->output().f_ext.head<2>();
    const double mag = std::abs(est.norm() - f.norm()) / f.norm();
    const double dir =
        std::abs(std::remainder(std::atan2(est.y(), est.x()) - std::atan2(f.y(), f.x()), 2 * kPi));
    if (r.time >= 1.0) {  // 1 s: 19 observer time constants, the PI's transient mostly over
      run.worst_mag = std::max(run.worst_mag, mag);
      run.worst_dir = std::max(run.worst_dir, dir);
    }
    run.final_mag = mag;
    run.final_dir = dir;
  }
  EXPECT_TRUE(s->healthy());
  return run;
}

// Holding a pose against 1e5 N at 30 deg (forward and up, as soil pushes on a bucket dragged
// toward the machine): after the PI's transient the observer's f_ext matches the applied force.
TEST(ObserverInSim, ToothForceWhileHolding) {
  const Vec2 f(1e5 * std::cos(30 * kDeg), 1e5 * std::sin(30 * kDeg));
  const Vec3 poses[] = {ThetaAt(0.4, 0.5, 0.5), ThetaAt(0.5, 0.35, 0.4), ThetaAt(0.6, 0.7, 0.6)};
  for (const Vec3& th0 : poses) {
    const ForceRun run = RunForce(th0, f, 5.0, [&](double) { return th0; });
    std::printf(
        "sim hold: |f| error <= %.3g %% (final %.2g %%), direction <= %.3g deg (final "
        "%.2g deg), max rate %.3f rad/s, saturated %d\n",
        100 * run.worst_mag, 100 * run.final_mag, run.worst_dir / kDeg, run.final_dir / kDeg,
        run.max_rate, run.saturated);
    EXPECT_FALSE(run.saturated);
    EXPECT_LT(run.worst_mag, 0.02);
    EXPECT_LT(run.worst_dir, 2 * kDeg);
    EXPECT_LT(run.final_mag, 0.002);
    EXPECT_LT(run.final_dir, 0.2 * kDeg);
  }
}

// The same force while the PI drags the bucket slowly (arm in at 0.05 rad/s, bucket curling at
// 0.08 rad/s): viscous hinge friction and the Coriolis terms are in play.
TEST(ObserverInSim, ToothForceWhileMovingSlowly) {
  const Vec2 f(1e5 * std::cos(30 * kDeg), 1e5 * std::sin(30 * kDeg));
  const Vec3 th0 = ThetaAt(0.4, 0.6, 0.6);
  const Vec3 rate(0.0, -0.05, -0.13);  // absolute: arm -0.05, bucket relative -0.08 rad/s
  const ForceRun run = RunForce(th0, f, 5.0, [&](double t) { return Vec3(th0 + rate * t); });
  std::printf(
      "sim moving: |f| error <= %.3g %% (final %.2g %%), direction <= %.3g deg (final "
      "%.2g deg), max rate %.3f rad/s, saturated %d\n",
      100 * run.worst_mag, 100 * run.final_mag, run.worst_dir / kDeg, run.final_dir / kDeg,
      run.max_rate, run.saturated);
  EXPECT_GT(run.max_rate, 0.1);
  EXPECT_FALSE(run.saturated);
  EXPECT_LT(run.worst_mag, 0.02);
  EXPECT_LT(run.worst_dir, 2 * kDeg);
}

// Payload weighing in the sim: 3030 kg of soil (its weight acting at the shell's centroid, not at
// the tooth) in a curled bucket at a held pose; the weigher averages 0.5 s after 2 s of settling.
// Then the same load with the bucket also pushed sideways by a contact (4 kN toward the machine,
// the order of a bucket resting against the rock after a retreat): the window is in contact and
// not ready, and its side force is MuJoCo's push.
TEST(ObserverInSim, WeighsThePayloadAtAHeldPoseUnlessPushedSideways) {
  const MachineConfig& c = Config();
  const Vec2 centroid = (c.bucket.tooth + c.bucket.heel + c.bucket.back) / 3.0;
  const double mass = 3030.0;
  for (const double push : {0.0, -4000.0}) {
    SCOPED_TRACE(push);
    std::unique_ptr<MachineSim> s;
    ASSERT_TRUE(MachineSim::Create(c, Quiet(), &s).ok());
    const DynamicsParams truth = TrueParams(MakeFront(s->options().front));
    std::unique_ptr<MomentumObserver> obs;
    ASSERT_TRUE(MomentumObserver::Create(c, truth, MomentumObserverOptions(), &obs).ok());
    BucketWeight soil(mass, centroid, Vec2(push, 0.0));
    s->SetContactModel(&soil);
    const Vec3 th0 = ThetaAt(0.7, 0.35, 0.1);
    ASSERT_TRUE(s->Reset(th0));
    const sim::SensorReadings& r0 = s->readings();
    obs->Update(r0.time, r0.theta, r0.theta_dot, r0.pressure);
    PayloadWeigher weigher(50, 0.02);
    for (int k = 1; k <= 250; ++k) {
      const sim::SensorReadings& r = s->Step(th0);
      ASSERT_EQ(obs->Update(r.time, r.theta, r.theta_dot, r.pressure), ObserverStatus::kOk);
      if (r.time > 2.0 - 1e-9) weigher.Add(obs->output(), r.theta, r.theta_dot);
    }
    ASSERT_EQ(weigher.count(), 50);
    std::printf(
        "sim payload, push %.0f N: %.1f kg weighed for %.0f kg (%.3f %%), spread %.2g kg, "
        "side force %.0f N\n",
        push, weigher.mass(), mass, 100 * (weigher.mass() - mass) / mass, weigher.spread(),
        weigher.side_force());
    EXPECT_NEAR(weigher.mass(), mass, 0.01 * mass);
    EXPECT_NEAR(weigher.side_force(), push, 0.01 * mass * kGravity);
    EXPECT_EQ(weigher.contact(), push != 0.0);
    EXPECT_EQ(weigher.ready(), push == 0.0);
  }
}

}  // namespace
}  // namespace xcv
