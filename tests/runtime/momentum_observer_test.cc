// Tests of the momentum observer (eq. 7) against independent truth, using only the runtime:
//  - a synthetic plant, the base-parameter dynamics with known parameters integrated by RK4 at
//    1 ms, driven by a continuous PD + gravity controller and a known external torque step;
//  - the closed-form step response of the trapezoidal (Tustin) discretisation and the exact
//    continuous first-order response 1 - exp(-K0 t);
//  - virtual work (tau = J^T f) for the task-space force and F_xcv;
//  - the hydraulic area equation for the pressure path;
//  - the allocation guard for the 100 Hz path.
#include "xcv/momentum_observer.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "xcv/dynamics.h"
#include "xcv/kinematics.h"
#include "xcv/machine_config.h"
#include "xcv/types.h"

#include "support/alloc_guard.h"
#include "support/shipped_machine.h"

namespace xcv {
namespace {

constexpr double kDt = 0.01;

const MachineConfig& Config() { return testing::ShippedMachine(); }

const Kinematics& Kin() {
  static const Kinematics kin(Config());
  return kin;
}

// Plant parameters: the mass priors plus friction on the relative joints.
DynamicsParams PlantParams() {
  return DynamicsParamsFromPriors(Config(), Vec3(2000.0, 1500.0, 800.0),
                                  Vec3(1500.0, 1000.0, 500.0));
}

double Lerp(const JointRange& r, double t) { return r.min + t * (r.max - r.min); }

Vec3 ThetaAt(double a, double b, double c) {
  const JointLimits& l = Config().joint_limits;
  return Kin().Absolute(Vec3(Lerp(l.boom, a), Lerp(l.arm, b), Lerp(l.bucket, c)));
}

std::unique_ptr<MomentumObserver> MakeObserver(
    const DynamicsParams& params = PlantParams(),
    const MomentumObserverOptions& options = MomentumObserverOptions()) {
  std::unique_ptr<MomentumObserver> obs;
  const Status s = MomentumObserver::Create(Config(), params, options, &obs);
  EXPECT_TRUE(s.ok()) << s.ToString();
  return obs;
}

// Six pressures that produce the actuation torque `tau` at `theta`: tau_rel = T^-T tau, cylinder
// force F = tau_rel / moment arm, carried by the head side (F > 0) or the rod side, the other
// chamber at tank pressure.
std::array<double, 6> PressuresForTorque(const Vec3& theta, const Vec3& tau) {
  const MachineConfig& c = Config();
  const Vec3 rel(tau.sum(), tau.y() + tau.z(), tau.z());
  const Vec3 f = rel.cwiseQuotient(Kin().MomentArms(theta));
  const CylinderSpec* cyl[3] = {&c.boom_cylinder, &c.arm_cylinder, &c.bucket_cylinder};
  const double tank = c.hydraulics.tank_pressure;
  std::array<double, 6> p{};
  for (int i = 0; i < 3; ++i) {
    const double ah = cyl[i]->HeadArea(), ar = cyl[i]->RodArea();
    const std::size_t k = static_cast<std::size_t>(2 * i);
    if (f(i) >= (ah - ar) * tank) {
      p[k + 1] = tank;
      p[k] = (f(i) + ar * tank) / ah;
    } else {
      p[k] = tank;
      p[k + 1] = (ah * tank - f(i)) / ar;
    }
  }
  return p;
}

// The synthetic plant: M th_dd + C th_d + g + tau_mu = tau_u + tau_ext, integrated with RK4.
struct Plant {
  Dynamics dyn{PlantParams()};
  Vec3 theta = Vec3::Zero(), theta_d = Vec3::Zero();
  double time = 0.0;
  // Controller: gravity + PD toward ref(t) (continuous in the state, evaluated at every RK4
  // stage, so the observer's trapezoidal integral sees a smooth torque).
  Vec3 kp = Vec3::Zero(), kd = Vec3::Zero();
  Vec3 ref0 = Vec3::Zero();
  Vec3 ref_amp = Vec3::Zero();
  double ref_freq = 0.0;  // [Hz]
  Vec3 ext = Vec3::Zero();
  double ext_from = std::numeric_limits<double>::infinity();

  Plant() {
    const Mat3 m = dyn.MassMatrix(ThetaAt(0.5, 0.5, 0.5));
    const double w = 2.0 * kPi * 1.0;
    for (int i = 0; i < 3; ++i) {
      kp(i) = m(i, i) * w * w;
      kd(i) = 2.0 * m(i, i) * w;
    }
  }
  // Starts at rest: ref0 + ref_amp (1 - cos(2 pi f t)) / 2.
  Vec3 Ref(double t) const {
    return ref0 + 0.5 * ref_amp * (1.0 - std::cos(2.0 * kPi * ref_freq * t));
  }
  Vec3 Control(double t, const Vec3& th, const Vec3& w) const {
    return dyn.Gravity(th) + kp.cwiseProduct(Ref(t) - th) - kd.cwiseProduct(w);
  }
  Vec3 External(double t) const { return t >= ext_from - 1e-12 ? ext : Vec3::Zero(); }
  Vec3 Accel(double t, const Vec3& th, const Vec3& w) const {
    return dyn.ForwardDynamics(th, w, Control(t, th, w) + External(t));
  }
  // One sample period: ten RK4 steps of 1 ms.
  // Mean of the actuation torque over the last Advance (RK4 quadrature of its integral): what a
  // pressure sensor that averages over the sample period reports.
  Vec3 tau_mean = Vec3::Zero();
  void Advance() {
    const double h = 0.001;
    tau_mean.setZero();
    for (int s = 0; s < 10; ++s) {
      const Vec3 k1q = theta_d, k1v = Accel(time, theta, theta_d);
      const Vec3 k2q = theta_d + 0.5 * h * k1v;
      const Vec3 k2v = Accel(time + 0.5 * h, theta + 0.5 * h * k1q, k2q);
      const Vec3 k3q = theta_d + 0.5 * h * k2v;
      const Vec3 k3v = Accel(time + 0.5 * h, theta + 0.5 * h * k2q, k3q);
      const Vec3 k4q = theta_d + h * k3v;
      const Vec3 k4v = Accel(time + h, theta + h * k3q, k4q);
      tau_mean += 0.1 / 6.0 *
                  (Control(time, theta, theta_d) +
                   2.0 * Control(time + 0.5 * h, theta + 0.5 * h * k1q, k2q) +
                   2.0 * Control(time + 0.5 * h, theta + 0.5 * h * k2q, k3q) +
                   Control(time + h, theta + h * k3q, k4q));
      theta += h / 6.0 * (k1q + 2.0 * k2q + 2.0 * k3q + k4q);
      theta_d += h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
      time = std::round((time + h) * 1e6) / 1e6;
    }
  }
  Vec3 TauU() const { return Control(time, theta, theta_d); }
};

// Time [s] after `t0` at which the samples (t_k, r_k) first reach the fraction `level` of the
// final value `target` (per joint), interpolating log(1 - r / target) linearly between samples
// (exact for an exponential approach).
double CrossingTime(const std::vector<double>& t, const std::vector<double>& r, double target,
                    double level, double t0) {
  for (std::size_t k = 1; k < r.size(); ++k) {
    if (t[k] <= t0) continue;
    const double a = r[k - 1] / target, b = r[k] / target;
    if (a < level && b >= level) {
      const double la = std::log(std::max(1e-12, 1.0 - a)), lb = std::log(1.0 - b);
      const double lt = std::log(1.0 - level);
      return t[k - 1] + (t[k] - t[k - 1]) * (lt - la) / (lb - la) - t0;
    }
  }
  return std::nan("");
}

// --- options and set-up -----------------------------------------------------------------------

TEST(MomentumObserverOptions, DefaultsAreValidAndBadGainsRejected) {
  MomentumObserverOptions o;
  std::string why;
  EXPECT_TRUE(o.IsValid(&why)) << why;
  EXPECT_NEAR(o.gain(0), 2 * kPi * 3.0, 1e-12);
  EXPECT_LT(o.gain.maxCoeff() * o.period, 0.2);  // K0 dt well below 2
  o.gain(1) = 30.0;                              // 30 * 0.05 = 1.5 > 1
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("gain"), std::string::npos) << why;
  o.max_dt = 0.02;  // 30 * 0.02 = 0.6
  EXPECT_TRUE(o.IsValid(&why)) << why;
  o.gain(2) = -1.0;
  EXPECT_FALSE(o.IsValid(&why));
  o = MomentumObserverOptions();
  o.max_dt = 0.005;  // below the period
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("max_dt"), std::string::npos) << why;
  // A blind observer (1e-9 Hz: it read 2e-3 N peaks on the shipped digs, so the force limit
  // could never act) and an absurd one are refused in either discretisation; the bounds pass.
  for (const ObserverDiscretisation d :
       {ObserverDiscretisation::kTustin, ObserverDiscretisation::kPeriodMean}) {
    for (const double g : {2 * kPi * 1e-9, 0.999, 1e300}) {
      o = MomentumObserverOptions();
      o.discretisation = d;
      o.max_dt = 0.01;
      o.gain(1) = g;
      EXPECT_FALSE(o.IsValid(&why)) << g;
      EXPECT_NE(why.find("gain: must be in [1, 1000]"), std::string::npos) << why;
    }
    o = MomentumObserverOptions();
    o.discretisation = d;
    o.max_dt = 0.01;
    o.gain = Vec3(MomentumObserverOptions::kMinGain, 50.0, 99.0);
    EXPECT_TRUE(o.IsValid(&why)) << why;
  }
  o = MomentumObserverOptions();
  o.discretisation = ObserverDiscretisation::kPeriodMean;
  o.gain.setConstant(MomentumObserverOptions::kMaxGain);
  EXPECT_TRUE(o.IsValid(&why)) << why;

  std::unique_ptr<MomentumObserver> obs;
  o = MomentumObserverOptions();
  o.gain(0) = std::nan("");
  Status s = MomentumObserver::Create(Config(), PlantParams(), o, &obs);
  EXPECT_FALSE(s.ok());
  EXPECT_EQ(obs, nullptr);
  DynamicsParams wrong = PlantParams();
  wrong.arm_length = 2.9;  // folded with another arm
  s = MomentumObserver::Create(Config(), wrong, MomentumObserverOptions(), &obs);
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.message().find("arm_length"), std::string::npos) << s.message();
}

TEST(MomentumObserverOptions, PeriodMeanHasNoGainTimesMaxDtLimit) {
  MomentumObserverOptions o;
  std::string why;
  EXPECT_EQ(o.discretisation, ObserverDiscretisation::kTustin);  // the old behaviour
  o.gain.setConstant(2 * kPi * 5.0);                             // K0 max_dt = 1.57
  EXPECT_FALSE(o.IsValid(&why));
  o.discretisation = ObserverDiscretisation::kPeriodMean;  // pole exp(-K0 dt) in (0, 1)
  EXPECT_TRUE(o.IsValid(&why)) << why;
  o.gain(1) = 0.0;
  EXPECT_FALSE(o.IsValid(&why));
  o = MomentumObserverOptions();
  o.discretisation = static_cast<ObserverDiscretisation>(7);
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("discretisation"), std::string::npos) << why;
  ObserverDiscretisation d = ObserverDiscretisation::kTustin;
  EXPECT_TRUE(ParseObserverDiscretisation("period_mean", &d));
  EXPECT_EQ(d, ObserverDiscretisation::kPeriodMean);
  EXPECT_STREQ(ObserverDiscretisationName(d), "period_mean");
  EXPECT_FALSE(ParseObserverDiscretisation("zoh", &d));
  EXPECT_EQ(d, ObserverDiscretisation::kPeriodMean);
  // The JSON form carries it (xcv-model v3): the round trip keeps tustin.
  MomentumObserverOptions back;
  back.discretisation = ObserverDiscretisation::kPeriodMean;
  ASSERT_TRUE(
      ParseMomentumObserverOptions(MomentumObserverOptionsToJson(o), "observer", &back).ok());
  EXPECT_EQ(back.discretisation, ObserverDiscretisation::kTustin);
  MomentumObserverOptions pm = o;
  pm.discretisation = ObserverDiscretisation::kPeriodMean;
  Json j = MomentumObserverOptionsToJson(pm);
  EXPECT_EQ(j["discretisation"], "period_mean");
  ASSERT_TRUE(ParseMomentumObserverOptions(j, "observer", &back).ok());
  EXPECT_EQ(back.discretisation, ObserverDiscretisation::kPeriodMean);
  // The v2 form has no such field (unknown there) and gives tustin.
  Status st = ParseMomentumObserverOptions(j, "observer", &back, ObserverJsonForm::kV2);
  EXPECT_EQ(st.message(), "observer.discretisation: unknown field");
  j.erase("discretisation");
  ASSERT_TRUE(ParseMomentumObserverOptions(j, "observer", &back, ObserverJsonForm::kV2).ok());
  EXPECT_EQ(back.discretisation, ObserverDiscretisation::kTustin);
  st = ParseMomentumObserverOptions(j, "observer", &back);
  EXPECT_EQ(st.message(), "observer.discretisation: missing");
  j["discretisation"] = "zoh";
  st = ParseMomentumObserverOptions(j, "observer", &back);
  EXPECT_EQ(st.message(), "observer.discretisation: unknown \"zoh\" (tustin, period_mean)");
}

// --- step response -----------------------------------------------------------------------------

// A held pose (theta_d = 0) whose actuation balances gravity and a torque step tau_ext sampled
// from t = 0 on (none at t = -dt): the observer is then exactly the Tustin (trapezoidal) filter
// of the samples, r_k = T (1 - z^k / (1 + a)), a = K0 dt / 2, z = (1 - a) / (1 + a). The exact
// continuous first-order response to the input the trapezoid assumes (linear from 0 at -dt to T
// at 0) is T (1 - (1 - e^{-K0 dt}) / (K0 dt) e^{-K0 t}); the two differ by O((K0 dt)^2).
struct HeldStepErrors {
  double tustin = 0.0;  // max |r - Tustin closed form| / |T|
  double exact = 0.0;   // max |r - continuous response| / |T|
  double a = 0.0;       // K0 dt / 2 of joint 0
};

HeldStepErrors HeldStep(double dt) {
  MomentumObserverOptions o;
  o.period = dt;
  auto obs = MakeObserver(PlantParams(), o);
  const Vec3 th = ThetaAt(0.4, 0.6, 0.5);
  const Vec3 tau_ext(3.0e5, -1.2e5, 4.0e4);
  const Dynamics& dyn = obs->dynamics();
  EXPECT_EQ(obs->UpdateWithTorque(-dt, th, Vec3::Zero(), dyn.Gravity(th)),
            ObserverStatus::kStarted);
  const Vec3 k0 = obs->options().gain;
  HeldStepErrors e;
  e.a = 0.5 * k0(0) * dt;
  const int n = static_cast<int>(std::lround(1.0 / dt));
  for (int k = 0; k < n; ++k) {
    const double t = k * dt;
    EXPECT_EQ(obs->UpdateWithTorque(t, th, Vec3::Zero(), dyn.Gravity(th) - tau_ext),
              ObserverStatus::kOk);
    for (int i = 0; i < 3; ++i) {
      const double a = 0.5 * k0(i) * dt, z = (1.0 - a) / (1.0 + a);
      const double tustin = tau_ext(i) * (1.0 - std::pow(z, k) / (1.0 + a));
      const double kdt = k0(i) * dt;
      const double exact = tau_ext(i) * (1.0 - (1.0 - std::exp(-kdt)) / kdt * std::exp(-k0(i) * t));
      const double r = obs->output().tau_ext(i);
      e.tustin = std::max(e.tustin, std::abs(r - tustin) / std::abs(tau_ext(i)));
      e.exact = std::max(e.exact, std::abs(r - exact) / std::abs(tau_ext(i)));
    }
  }
  EXPECT_LT((obs->output().tau_ext - tau_ext).norm(), 1e-5 * tau_ext.norm());
  return e;
}

TEST(MomentumObserver, HeldPoseStepIsTheTustinFilterOfTheFirstOrderLowPass) {
  const HeldStepErrors e10 = HeldStep(0.01);
  const HeldStepErrors e5 = HeldStep(0.005);
  std::printf(
      "held step: |r - Tustin| <= %.2g T; |r - continuous| <= %.3g T at 100 Hz, "
      "%.3g T at 200 Hz (ratio %.2f)\n",
      std::max(e10.tustin, e5.tustin), e10.exact, e5.exact, e10.exact / e5.exact);
  EXPECT_LT(e10.tustin, 1e-12);
  EXPECT_LT(e5.tustin, 1e-12);
  EXPECT_LT(e10.exact, 0.35 * e10.a * e10.a);  // 0.25 % of the step at 100 Hz
  EXPECT_GT(e10.exact / e5.exact, 3.3);        // second order in K0 dt
  EXPECT_LT(e10.exact / e5.exact, 4.5);
}

// kPeriodMean at a held pose (theta_d = 0, so p = 0 and tau_mu + beta = g): the actuation
// reported at t_k is the mean over (t_{k-1}, t_k], e_k = g - tau_u,k is the mean external torque
// over the period and r_k = a r_{k-1} + (1 - a) e_k, a = exp(-K0 dt), is the continuous
// first-order response sampled exactly. Step (external torque T from t_0 - dt on; the sample at
// t_0 is the first whose period holds it): r(t_k) = T (1 - exp(-K0 (t_k - t_0 + dt))).
// Ramp (tau_ext = c (t - t_0 + dt), period means e_k = c dt (k + 1/2) for k = 0, 1, ...):
// r_k = alpha + beta k - q - (alpha - beta - q) a^(k+1), q = beta a / (1 - a), with
// beta = c dt, alpha = c dt / 2, r = 0 at the start sample k = -1 (the recursion's closed form;
// its steady lag behind the ramp is
// c (dt a / (1 - a) + dt / 2) -> c / K0 as K0 dt -> 0). Both to 1e-12, and per-joint gains.
TEST(MomentumObserver, PeriodMeanHeldPoseStepAndRampMatchTheClosedForms) {
  MomentumObserverOptions o;
  o.discretisation = ObserverDiscretisation::kPeriodMean;
  o.gain = 2.0 * kPi * Vec3(3.0, 5.0, 12.0);  // K0 max_dt up to 3.8: fine in this mode
  const Vec3 th = ThetaAt(0.4, 0.6, 0.5);
  const Vec3 step(3.0e5, -1.2e5, 4.0e4);
  const Vec3 slope(2.0e5, 1.0e5, -3.0e4);  // [N m / s]
  const double dt = 0.01;
  for (int kind = 0; kind < 2; ++kind) {
    auto obs = MakeObserver(PlantParams(), o);
    const Dynamics& dyn = obs->dynamics();
    ASSERT_EQ(obs->UpdateWithTorque(-dt, th, Vec3::Zero(), dyn.Gravity(th)),
              ObserverStatus::kStarted);
    double err = 0.0;
    for (int k = 0; k < 200; ++k) {
      const double t = k * dt;
      const Vec3 e = kind == 0 ? step : Vec3(slope * dt * (k + 0.5));
      ASSERT_EQ(obs->UpdateWithTorque(t, th, Vec3::Zero(), dyn.Gravity(th) - e),
                ObserverStatus::kOk);
      for (int i = 0; i < 3; ++i) {
        const double a = std::exp(-o.gain(i) * dt);
        double expected = 0.0, scale = 0.0;
        if (kind == 0) {
          expected = step(i) * (1.0 - std::exp(-o.gain(i) * (t + dt)));
          scale = std::abs(step(i));
        } else {
          const double beta = slope(i) * dt, alpha = 0.5 * beta, q = beta * a / (1.0 - a);
          expected = alpha + beta * k - q - (alpha - beta - q) * std::pow(a, k + 1);
          scale = std::abs(slope(i)) * 2.0;  // the ramp's value after 2 s
        }
        err = std::max(err, std::abs(obs->output().tau_ext(i) - expected) / scale);
      }
    }
    std::printf("period mean, held %s: |r - closed form| <= %.2g of the %s\n",
                kind == 0 ? "step" : "ramp", err, kind == 0 ? "step" : "ramp's final value");
    EXPECT_LT(err, 1e-12) << (kind == 0 ? "step" : "ramp");
    if (kind == 1) {
      // Steady lag behind the ramp ~ 1 / K0 per joint.
      for (int i = 0; i < 3; ++i) {
        const double ramp_now = slope(i) * (1.99 + dt);
        const double lag = (ramp_now - obs->output().tau_ext(i)) / slope(i);
        EXPECT_NEAR(lag, 1.0 / o.gain(i), 0.06 / o.gain(i)) << "joint " << i;
      }
    }
  }
}

// The same held step in both modes when the actuation is a period mean (the pressure reading of
// the period that holds the step): the trapezoid takes half of the first period's reading, the
// period-mean form all of it, so kTustin reaches half the step later. The difference of the 50 %
// crossing times is measured and bounded: about dt / 2 = 5 ms.
TEST(MomentumObserver, TustinLagsHalfAPeriodOnPeriodMeanPressures) {
  const Vec3 th = ThetaAt(0.4, 0.6, 0.5);
  const Vec3 step(3.0e5, -1.2e5, 4.0e4);
  double t50[2] = {0.0, 0.0};
  for (int mode = 0; mode < 2; ++mode) {
    MomentumObserverOptions o;
    o.discretisation =
        mode == 0 ? ObserverDiscretisation::kTustin : ObserverDiscretisation::kPeriodMean;
    auto obs = MakeObserver(PlantParams(), o);
    const Dynamics& dyn = obs->dynamics();
    ASSERT_EQ(obs->UpdateWithTorque(-0.01, th, Vec3::Zero(), dyn.Gravity(th)),
              ObserverStatus::kStarted);
    std::vector<double> t, r;
    t.push_back(-0.01);
    r.push_back(0.0);
    for (int k = 0; k < 100; ++k) {
      ASSERT_EQ(obs->UpdateWithTorque(0.01 * k, th, Vec3::Zero(), dyn.Gravity(th) - step),
                ObserverStatus::kOk);
      t.push_back(0.01 * k);
      r.push_back(obs->output().tau_ext(0));
    }
    // The step acts from -dt on (it is in the reading at t = 0, the mean over (-dt, 0]).
    t50[mode] = CrossingTime(t, r, step(0), 0.5, -0.01 - 1e-9);
  }
  std::printf(
      "held step on period-mean readings, 50 %% after: tustin %.1f ms, period mean %.1f "
      "ms (ln 2 / K0 = %.1f ms)\n",
      1e3 * t50[0], 1e3 * t50[1], 1e3 * std::log(2.0) / (2 * kPi * 3.0));
  EXPECT_NEAR(t50[1], std::log(2.0) / (2 * kPi * 3.0), 1e-4);
  EXPECT_NEAR(t50[0] - t50[1], 0.005, 0.001);
}

// The synthetic plant holds a pose with gravity + PD and is hit by a tooth wrench step, 1e5 N
// at 30 deg and 3e4 N m (tau_ext = J^T f). The plant moves under the load (about 0.1 rad); the
// observer's estimate reaches 63.2 % of the step after 1/K0 and converges to it; f_ext recovers f.
TEST(MomentumObserver, SyntheticPlantStepConvergesWithTimeConstantOneOverK0) {
  Plant plant;
  const Vec3 th0 = ThetaAt(0.45, 0.55, 0.5);
  plant.theta = plant.ref0 = th0;
  // 1e5 N at 30 deg at the tooth and 3e4 N m about it (so that the bucket step is not small).
  const Vec3 f(1e5 * std::cos(30 * kPi / 180), 1e5 * std::sin(30 * kPi / 180), 3e4);
  const Vec3 tau_ext = Kin().Jacobian(th0).transpose() * f;
  plant.ext = tau_ext;
  plant.ext_from = 1.0;
  auto obs = MakeObserver();
  ASSERT_EQ(obs->UpdateWithTorque(plant.time, plant.theta, plant.theta_d, plant.TauU()),
            ObserverStatus::kStarted);
  std::vector<double> t;
  std::vector<Vec3> r;
  double max_before = 0.0;
  for (int k = 0; k < 400; ++k) {
    plant.Advance();
    ASSERT_EQ(obs->UpdateWithTorque(plant.time, plant.theta, plant.theta_d, plant.TauU()),
              ObserverStatus::kOk);
    t.push_back(plant.time);
    r.push_back(obs->output().tau_ext);
    if (plant.time < 1.0) max_before = std::max(max_before, obs->output().tau_ext.norm());
  }
  const double moved = (plant.theta - th0).cwiseAbs().maxCoeff();
  EXPECT_GT(moved, 0.02);  // the plant really moved under the load
  EXPECT_LT(max_before, 1e-6 * tau_ext.norm());
  const double k0 = obs->options().gain(0);
  for (int i = 0; i < 3; ++i) {
    std::vector<double> ri;
    for (const Vec3& v : r) ri.push_back(v(i));
    const double t63 = CrossingTime(t, ri, tau_ext(i), 1.0 - std::exp(-1.0), 1.0);
    std::printf("joint %d: step %.4g N m, 63%% after %.2f ms (1/K0 = %.2f ms), final error %.2g\n",
                i, tau_ext(i), 1e3 * t63, 1e3 / k0,
                std::abs(ri.back() - tau_ext(i)) / std::abs(tau_ext(i)));
    EXPECT_NEAR(t63, 1.0 / k0, 0.02 / k0) << "joint " << i;
    EXPECT_NEAR(ri.back(), tau_ext(i), 1e-4 * tau_ext.norm()) << "joint " << i;
  }
  // The task-space force at the (moved) pose: the plant's tau_ext is fixed in joint space, so
  // compare with J(theta)^-T tau_ext at the final pose, and the magnitude with 1e5 N.
  Vec3 f_expected;
  ASSERT_TRUE(TaskWrenchFromJointTorque(Kin(), plant.theta, tau_ext, &f_expected));
  EXPECT_LT((obs->output().f_ext - f_expected).head<2>().norm(), 1e-3 * 1e5);
  std::printf("plant moved %.3f rad; f_ext (%.0f, %.0f) N, F_xcv %.4f\n", moved,
              obs->output().f_ext.x(), obs->output().f_ext.y(), obs->output().f_xcv);
}

// No external torque while the plant tracks a 0.3 Hz cosine on all joints (0.4 rad peak to
// peak, speeds up to 0.4 rad/s, friction reversing): the estimate stays near zero, limited by the
// O(dt^2) trapezoidal error.
TEST(MomentumObserver, ZeroExternalTorqueGivesNearZeroEstimateWhileMoving) {
  Plant plant;
  plant.ref0 = plant.theta = ThetaAt(0.5, 0.5, 0.5);
  plant.ref_amp = Vec3(0.4, -0.4, 0.4);
  plant.ref_freq = 0.3;
  auto obs = MakeObserver();
  ASSERT_EQ(obs->UpdateWithTorque(plant.time, plant.theta, plant.theta_d, plant.TauU()),
            ObserverStatus::kStarted);
  Vec3 worst = Vec3::Zero(), tau_max = Vec3::Zero();
  double max_rate = 0.0, max_fxcv = 0.0;
  for (int k = 0; k < 1000; ++k) {
    plant.Advance();
    ASSERT_EQ(obs->UpdateWithTorque(plant.time, plant.theta, plant.theta_d, plant.TauU()),
              ObserverStatus::kOk);
    worst = worst.cwiseMax(obs->output().tau_ext.cwiseAbs());
    tau_max = tau_max.cwiseMax(plant.TauU().cwiseAbs());
    max_rate = std::max(max_rate, plant.theta_d.cwiseAbs().maxCoeff());
    max_fxcv = std::max(max_fxcv, obs->output().f_xcv);
  }
  std::printf(
      "zero ext: max |r| = (%.3g, %.3g, %.3g) N m, max |tau_u| = (%.3g, %.3g, %.3g) N m, "
      "max F_xcv %.2g, max rate %.2f rad/s\n",
      worst(0), worst(1), worst(2), tau_max(0), tau_max(1), tau_max(2), max_fxcv, max_rate);
  EXPECT_GT(max_rate, 0.3);
  // 5e-5 of the gravity torque scale (the boom's), F_xcv below 2e-4 (20 N).
  for (int i = 0; i < 3; ++i) EXPECT_LT(worst(i), 5e-5 * tau_max.maxCoeff()) << "joint " << i;
  EXPECT_LT(max_fxcv, 2e-4);
}

// A model error is what the observer reports as "external": with the bucket's first moment 10 %
// too small, the held-pose estimate is exactly the gravity torque the model misses.
TEST(MomentumObserver, ModelErrorAppearsAsExternalTorque) {
  DynamicsParams model = PlantParams();
  model.p[kBucketMx] *= 0.9;
  model.p[kBucketMy] *= 0.9;
  auto obs = MakeObserver(model);
  const Dynamics truth(PlantParams());
  const Vec3 th = ThetaAt(0.3, 0.7, 0.2);
  for (int k = 0; k < 200; ++k) {
    obs->UpdateWithTorque(k * kDt, th, Vec3::Zero(), truth.Gravity(th));
  }
  // The actuation holds the true weight; the model explains less, so the rest looks like an
  // external torque lifting the bucket: r = g_model - g_true.
  const Vec3 expected = obs->dynamics().Gravity(th) - truth.Gravity(th);
  EXPECT_GT(std::abs(expected(2)), 100.0);
  EXPECT_LT((obs->output().tau_ext - expected).norm(), 1e-6 * std::abs(expected(2)));
}

// --- pressures, task-space force, F_xcv ----------------------------------------------------------

TEST(MomentumObserver, PressurePathEqualsTorquePath) {
  const MachineConfig& c = Config();
  // F = A_head p_head - A_rod p_rod with the areas of all cylinders of the group (2 boom
  // cylinders).
  const std::array<double, 6> pr = {20e6, 1e6, 3e6, 15e6, 8e6, 0.5e6};
  const Vec3 f = CylinderForcesFromPressures(c, pr);
  const double a_head_boom = 2 * kPi / 4 * 0.150 * 0.150;
  const double a_rod_boom = 2 * kPi / 4 * (0.150 * 0.150 - 0.105 * 0.105);
  EXPECT_NEAR(f(0), a_head_boom * 20e6 - a_rod_boom * 1e6, 1e-6);
  EXPECT_NEAR(f(1), kPi / 4 * 0.19 * 0.19 * 3e6 - kPi / 4 * (0.19 * 0.19 - 0.13 * 0.13) * 15e6,
              1e-6);
  EXPECT_NEAR(f(2), kPi / 4 * 0.17 * 0.17 * 8e6 - kPi / 4 * (0.17 * 0.17 - 0.115 * 0.115) * 0.5e6,
              1e-6);

  Plant plant;
  plant.ref0 = plant.theta = ThetaAt(0.5, 0.5, 0.5);
  plant.ref_amp = Vec3(0.1, 0.1, -0.1);
  plant.ref_freq = 0.5;
  plant.ext = Vec3(2e5, -5e4, 2e4);
  plant.ext_from = 0.5;
  auto a = MakeObserver();
  auto b = MakeObserver();
  double worst = 0.0;
  for (int k = 0; k < 200; ++k) {
    const Vec3 tau = plant.TauU();
    const std::array<double, 6> p = PressuresForTorque(plant.theta, tau);
    for (double v : p) ASSERT_GE(v, c.hydraulics.tank_pressure - 1e-6);
    a->Update(plant.time, plant.theta, plant.theta_d, p);
    b->UpdateWithTorque(plant.time, plant.theta, plant.theta_d, tau);
    EXPECT_LT((a->output().tau_u - tau).norm(), 1e-9 * tau.norm());
    worst = std::max(worst, (a->output().tau_ext - b->output().tau_ext).norm());
    plant.Advance();
  }
  EXPECT_LT(worst, 1e-6 * plant.ext.norm());
  EXPECT_NEAR(a->output().tau_ext(0), plant.ext(0), 0.01 * plant.ext.norm());
}

TEST(MomentumObserver, TaskSpaceForceAndFxcvFromAKnownToothWrench) {
  auto obs = MakeObserver();
  const Vec3 th = ThetaAt(0.35, 0.6, 0.4);
  // 1.2e5 N at 200 deg (pushing back and down on the tooth) and 5 kN m about the tooth.
  const double ang = 200 * kPi / 180;
  const Vec3 f(1.2e5 * std::cos(ang), 1.2e5 * std::sin(ang), 5e3);
  const Vec3 tau = Kin().Jacobian(th).transpose() * f;
  Vec3 back;
  ASSERT_TRUE(TaskWrenchFromJointTorque(Kin(), th, tau, &back));
  EXPECT_LT((back - f).norm(), 1e-9 * f.norm());
  EXPECT_NEAR(ForceXcv(f), 1.2, 1e-12);
  const Dynamics& dyn = obs->dynamics();
  for (int k = 0; k < 300; ++k) {
    obs->UpdateWithTorque(k * kDt, th, Vec3::Zero(), dyn.Gravity(th) - tau);
  }
  EXPECT_LT((obs->output().f_ext - f).head<2>().norm(), 1e-6 * 1.2e5);
  EXPECT_NEAR(obs->output().f_ext.z(), 5e3, 1e-3);
  EXPECT_NEAR(obs->output().f_xcv, 1.2, 1e-8);
  EXPECT_NEAR(obs->output().f_xcv, obs->output().f_ext.head<2>().norm() / 1e5, 1e-15);
}

// --- bad input ----------------------------------------------------------------------------------

bool SameOutput(const ObserverOutput& a, const ObserverOutput& b) {
  return a.time == b.time && a.tau_ext == b.tau_ext && a.f_ext == b.f_ext && a.f_xcv == b.f_xcv &&
         a.tau_u == b.tau_u && a.momentum == b.momentum;
}

TEST(MomentumObserver, BadInputIsReportedAndLeavesTheStateUnchanged) {
  Plant plant;
  plant.ref0 = plant.theta = ThetaAt(0.5, 0.5, 0.5);
  plant.ref_amp = Vec3(0.1, 0.1, 0.1);
  plant.ref_freq = 0.4;
  plant.ext = Vec3(1e5, 1e4, 1e3);
  plant.ext_from = 0.2;
  auto obs = MakeObserver();
  auto ref = MakeObserver();  // sees only the good samples
  const double nan = std::nan(""), inf = std::numeric_limits<double>::infinity();
  int rejected = 0;
  for (int k = 0; k < 100; ++k) {
    const std::array<double, 6> p = PressuresForTorque(plant.theta, plant.TauU());
    const ObserverStatus s0 = obs->Update(plant.time, plant.theta, plant.theta_d, p);
    ref->Update(plant.time, plant.theta, plant.theta_d, p);
    ASSERT_EQ(s0, k == 0 ? ObserverStatus::kStarted : ObserverStatus::kOk);
    if (k % 10 == 5) {
      const ObserverOutput before = obs->output();
      const double t = plant.time;
      std::array<double, 6> bad_p = p;
      bad_p[3] = nan;
      std::array<double, 6> neg_p = p;
      neg_p[1] = -5e6;
      std::array<double, 6> big_p = p;
      big_p[4] = 1e9;
      const Vec3 bad_th(plant.theta.x(), nan, plant.theta.z());
      const Vec3 bad_w(inf, 0.0, 0.0);
      const double t_next = t + kDt;
      EXPECT_EQ(obs->Update(t_next, bad_th, plant.theta_d, p), ObserverStatus::kNotFinite);
      EXPECT_EQ(obs->Update(t_next, plant.theta, bad_w, p), ObserverStatus::kNotFinite);
      // Finite but absurd: the momentum is finite, the force's norm overflows.
      EXPECT_EQ(obs->Update(t_next, plant.theta, Vec3(0.0, 0.0, 1e300), p),
                ObserverStatus::kNotFinite);
      EXPECT_EQ(obs->Update(t_next, plant.theta, plant.theta_d, bad_p), ObserverStatus::kNotFinite);
      EXPECT_EQ(obs->Update(nan, plant.theta, plant.theta_d, p), ObserverStatus::kNotFinite);
      EXPECT_EQ(obs->Update(t_next, plant.theta, plant.theta_d, neg_p),
                ObserverStatus::kPressureOutOfRange);
      EXPECT_EQ(obs->Update(t_next, plant.theta, plant.theta_d, big_p),
                ObserverStatus::kPressureOutOfRange);
      EXPECT_EQ(obs->Update(t, plant.theta, plant.theta_d, p), ObserverStatus::kStaleTimestamp);
      EXPECT_EQ(obs->Update(t - 0.003, plant.theta, plant.theta_d, p),
                ObserverStatus::kTimeWentBackwards);
      EXPECT_EQ(obs->Update(t + 0.2, plant.theta, plant.theta_d, p), ObserverStatus::kTimeGap);
      EXPECT_EQ(obs->UpdateWithTorque(t_next, plant.theta, plant.theta_d, Vec3(nan, 0, 0)),
                ObserverStatus::kNotFinite);
      EXPECT_EQ(obs->Reset(t_next, plant.theta, plant.theta_d, bad_p), ObserverStatus::kNotFinite);
      // Reset checks the pressures' range as Update does (removing its check failed no test).
      EXPECT_EQ(obs->Reset(t_next, plant.theta, plant.theta_d, neg_p),
                ObserverStatus::kPressureOutOfRange);
      EXPECT_EQ(obs->Reset(t_next, plant.theta, plant.theta_d, big_p),
                ObserverStatus::kPressureOutOfRange);
      // Straight arm: the Jacobian is singular.
      const Vec3 straight(0.3, 0.3, -1.0);
      EXPECT_EQ(obs->Update(t_next, straight, plant.theta_d, p), ObserverStatus::kSingularJacobian);
      ++rejected;
      EXPECT_TRUE(SameOutput(obs->output(), before));
    }
    plant.Advance();
  }
  EXPECT_EQ(rejected, 10);  // the loop reached the rejections every 10th period
  // The rejected samples left no trace: bit-identical to the observer that never saw them.
  EXPECT_TRUE(SameOutput(obs->output(), ref->output()));
  EXPECT_GT(obs->output().tau_ext.norm(), 0.5 * plant.ext.norm());
  EXPECT_STREQ(ObserverStatusName(ObserverStatus::kTimeWentBackwards), "time_went_backwards");
  EXPECT_STREQ(ObserverStatusName(ObserverStatus::kStaleTimestamp), "stale_timestamp");
}

TEST(MomentumObserver, ResetRestartsFromTheCurrentMomentum) {
  Plant plant;
  plant.ref0 = plant.theta = ThetaAt(0.5, 0.5, 0.5);
  plant.ref_amp = Vec3(0.2, 0.2, 0.2);
  plant.ref_freq = 0.3;
  plant.ext = Vec3(1e5, 2e4, 5e3);
  plant.ext_from = 0.0;
  auto obs = MakeObserver();
  for (int k = 0; k < 150; ++k) {
    obs->UpdateWithTorque(plant.time, plant.theta, plant.theta_d, plant.TauU());
    plant.Advance();
  }
  EXPECT_GT(obs->output().tau_ext.norm(), 0.9 * plant.ext.norm());
  // Restart mid-motion (theta_d != 0): r = 0, p_0 = M theta_d, then the same transient as a
  // fresh observer started at this sample.
  ASSERT_GT(plant.theta_d.norm(), 0.05);
  EXPECT_EQ(obs->ResetWithTorque(plant.time, plant.theta, plant.theta_d, plant.TauU()),
            ObserverStatus::kOk);
  EXPECT_EQ(obs->output().tau_ext, Vec3::Zero());
  EXPECT_LT(
      (obs->output().momentum - obs->dynamics().MassMatrix(plant.theta) * plant.theta_d).norm(),
      1e-9);
  auto fresh = MakeObserver();
  EXPECT_EQ(fresh->UpdateWithTorque(plant.time, plant.theta, plant.theta_d, plant.TauU()),
            ObserverStatus::kStarted);
  for (int k = 0; k < 100; ++k) {
    plant.Advance();
    obs->UpdateWithTorque(plant.time, plant.theta, plant.theta_d, plant.TauU());
    fresh->UpdateWithTorque(plant.time, plant.theta, plant.theta_d, plant.TauU());
    EXPECT_TRUE(SameOutput(obs->output(), fresh->output())) << k;
  }
  // A reset accepts an earlier time (a new run); Clear makes the next sample a start.
  EXPECT_EQ(obs->ResetWithTorque(0.0, plant.theta, plant.theta_d, plant.TauU()),
            ObserverStatus::kOk);
  obs->Clear();
  EXPECT_FALSE(obs->started());
  EXPECT_EQ(obs->UpdateWithTorque(-5.0, plant.theta, plant.theta_d, plant.TauU()),
            ObserverStatus::kStarted);
}

// kPeriodMean on the moving plant with the actuation reported as its mean over each period
// (no external torque; 0.3 Hz cosine on all joints, friction reversing): near zero, and closer
// to zero than kTustin on the same readings, which integrates them half a period late.
TEST(MomentumObserver, PeriodMeanOnPeriodMeanTorqueIsNearZeroWhileMoving) {
  double worst[2] = {0.0, 0.0};
  double scale = 0.0;
  for (int mode = 0; mode < 2; ++mode) {
    Plant plant;
    plant.ref0 = plant.theta = ThetaAt(0.5, 0.5, 0.5);
    plant.ref_amp = Vec3(0.2, -0.2, 0.2);
    plant.ref_freq = 0.3;
    MomentumObserverOptions o;
    o.discretisation =
        mode == 0 ? ObserverDiscretisation::kTustin : ObserverDiscretisation::kPeriodMean;
    auto obs = MakeObserver(PlantParams(), o);
    ASSERT_EQ(obs->UpdateWithTorque(plant.time, plant.theta, plant.theta_d, plant.TauU()),
              ObserverStatus::kStarted);
    for (int k = 0; k < 500; ++k) {
      plant.Advance();
      ASSERT_EQ(obs->UpdateWithTorque(plant.time, plant.theta, plant.theta_d, plant.tau_mean),
                ObserverStatus::kOk);
      worst[mode] = std::max(worst[mode], obs->output().tau_ext.cwiseAbs().maxCoeff());
      scale = std::max(scale, (plant.tau_mean - plant.dyn.Gravity(plant.theta)).norm());
    }
  }
  std::printf(
      "moving plant, period-mean torque, no external torque: max |r| tustin %.4g, "
      "period mean %.4g N m (dynamic torque up to %.4g N m)\n",
      worst[0], worst[1], scale);
  EXPECT_LT(worst[1], 1e-4 * scale);
  EXPECT_LT(worst[1], 0.1 * worst[0]);
}

TEST(MomentumObserver, UpdateNeverAllocates) {
  for (int mode = 0; mode < 2; ++mode) {
    Plant plant;
    plant.ref0 = plant.theta = ThetaAt(0.5, 0.5, 0.5);
    plant.ref_amp = Vec3(0.2, 0.2, 0.2);
    plant.ref_freq = 0.3;
    MomentumObserverOptions o;
    o.discretisation =
        mode == 0 ? ObserverDiscretisation::kTustin : ObserverDiscretisation::kPeriodMean;
    auto obs = MakeObserver(PlantParams(), o);
    PayloadWeigher weigher;
    std::array<std::array<double, 6>, 200> pr;
    std::array<Vec3, 200> th, w;
    std::array<double, 200> t;
    for (std::size_t k = 0; k < pr.size(); ++k) {
      pr[k] = PressuresForTorque(plant.theta, plant.TauU());
      th[k] = plant.theta;
      w[k] = plant.theta_d;
      t[k] = plant.time;
      plant.Advance();
    }
    testing::AllocationGuard guard;
    int ok = 0;
    for (std::size_t k = 0; k < pr.size(); ++k) {
      ok += obs->Update(t[k], th[k], w[k], pr[k]) == ObserverStatus::kOk;
      obs->Update(t[k], th[k], w[k], pr[k]);  // stale: rejected
      weigher.Add(obs->output(), th[k], w[k]);
    }
    obs->Reset(t[0], th[0], w[0], pr[0]);
    obs->Clear();
    const double m = weigher.mass() + weigher.spread();
    EXPECT_EQ(guard.allocations(), 0u);
    EXPECT_EQ(ok, 199);
    EXPECT_TRUE(std::isfinite(m));
  }
}

// --- payload weighing ----------------------------------------------------------------------------

// Soil of 3030 kg (the paper's 3.03 t) at a point inside the bucket (its centre of mass is not at
// the tooth): held pose, actuation = gravity of the front + the soil's weight. The weighed mass is
// the soil's, wherever its centre of mass is; the window averages and resets on motion.
// Generalised torque of `mass` of soil at a point inside the bucket (not at the tooth), x(theta)
// = P3 + R(th3) s: tau_i = F . dx/dth_i.
Vec3 SoilTorque(const Vec3& th, double mass) {
  const MachineConfig& c = Config();
  const Vec2 soil_bucket = 0.5 * (c.bucket.tooth + c.bucket.heel) + Vec2(0.0, 0.2);
  const FrontPoints fp = Kin().Pivots(th);
  const Vec2 x = fp.bucket_pivot + Rot2(th.z()) * soil_bucket;
  const Vec2 weight(0.0, -mass * kGravity);
  return Vec3(weight.dot(Perp(fp.arm_pivot - fp.boom_foot)),
              weight.dot(Perp(fp.bucket_pivot - fp.arm_pivot)),
              weight.dot(Perp(x - fp.bucket_pivot)));
}

TEST(PayloadWeigher, WeighsTheSoilFromTheSteadyStateForce) {
  auto obs = MakeObserver();
  const Vec3 th = ThetaAt(0.7, 0.3, 0.15);  // boomed up, bucket curled
  const double mass = 3030.0;
  const Vec3 tau_soil = SoilTorque(th, mass);
  const Dynamics& dyn = obs->dynamics();
  PayloadWeigher weigher(50, 0.02);
  int k = 0;
  for (; k < 60; ++k) obs->UpdateWithTorque(k * kDt, th, Vec3::Zero(), dyn.Gravity(th) - tau_soil);
  for (; k < 110; ++k) {
    // The pose is held; the weigher is handed rates below its threshold (IMU noise).
    obs->UpdateWithTorque(k * kDt, th, Vec3::Zero(), dyn.Gravity(th) - tau_soil);
    EXPECT_EQ(weigher.Add(obs->output(), th, Vec3(0.0, 0.005, -0.004)), PayloadStatus::kOk);
  }
  EXPECT_TRUE(weigher.ready());
  EXPECT_EQ(weigher.count(), 50);
  std::printf("payload: %.2f kg (true %.0f), spread %.3g kg; moment about tooth %.0f N m\n",
              weigher.mass(), mass, weigher.spread(), obs->output().f_ext.z());
  EXPECT_NEAR(weigher.mass(), mass, 0.002 * mass);  // transient of the first 0.6 s: e^-11
  EXPECT_NEAR(PayloadMass(obs->output()), mass, 1e-6 * mass);
  EXPECT_NEAR(obs->output().f_ext.x(), 0.0, 1e-6 * mass * kGravity);
  EXPECT_GT(std::abs(obs->output().f_ext.z()), 1000.0);  // the soil is not at the tooth
  EXPECT_EQ(weigher.Add(obs->output(), th, Vec3(0.0, 0.1, 0.0)), PayloadStatus::kMoving);
  EXPECT_FALSE(weigher.ready());
  EXPECT_EQ(weigher.count(), 0);
  EXPECT_EQ(weigher.mass(), 0.0);
  EXPECT_EQ(weigher.Add(obs->output(), th, Vec3(std::nan(""), 0, 0)), PayloadStatus::kNotFinite);
  EXPECT_EQ(weigher.Add(obs->output(), Vec3(0, std::nan(""), 0), Vec3::Zero()),
            PayloadStatus::kNotFinite);
  // A NaN rate bound never weighs: every sample moves.
  PayloadWeigher no_gate(1, std::nan(""));
  EXPECT_EQ(no_gate.Add(obs->output(), th, Vec3::Zero()), PayloadStatus::kMoving);
  EXPECT_FALSE(no_gate.ready());
  // Window of 3: the mean of the last three samples.
  PayloadWeigher small(3, 0.02);
  ObserverOutput o;
  const double masses[5] = {100.0, 200.0, 300.0, 400.0, 500.0};
  for (double m : masses) {
    o.f_ext.y() = -m * kGravity;
    small.Add(o, Vec3::Zero(), Vec3::Zero());
  }
  EXPECT_NEAR(small.mass(), 400.0, 1e-9);
  EXPECT_NEAR(small.spread(), 100.0, 1e-9);
  // Absurd but finite forces are refused: three samples of 1e308 N summed to inf (mass inf,
  // spread NaN) in a window reported ready.
  for (double f : {1e308, -1e308, 2.0 * PayloadWeigher::kMaxSampleForce}) {
    ObserverOutput huge;
    huge.f_ext.y() = f;
    EXPECT_EQ(small.Add(huge, Vec3::Zero(), Vec3::Zero()), PayloadStatus::kNotFinite) << f;
    huge.f_ext = Vec3(f, 0.0, 0.0);
    EXPECT_EQ(small.Add(huge, Vec3::Zero(), Vec3::Zero()), PayloadStatus::kNotFinite) << f;
  }
  EXPECT_NEAR(small.mass(), 400.0, 1e-9);  // the window is what it was
  ObserverOutput at_bound;
  at_bound.f_ext.y() = -PayloadWeigher::kMaxSampleForce;
  EXPECT_EQ(small.Add(at_bound, Vec3::Zero(), Vec3::Zero()), PayloadStatus::kOk);
  // A tare that is not finite, or beyond the bound, never weighs (a NaN tare_.y read ready
  // with a NaN mass).
  for (const Vec2& bad : {Vec2(0.0, std::nan("")), Vec2(std::nan(""), 0.0), Vec2(0.0, 1e300)}) {
    PayloadWeigher tared(3, 0.02);
    for (double m : masses) {
      o.f_ext.y() = -m * kGravity;
      tared.Add(o, Vec3::Zero(), Vec3::Zero());
    }
    ASSERT_TRUE(tared.ready());
    tared.SetTare(bad, Vec3::Zero());
    EXPECT_FALSE(tared.tare_matches()) << bad.transpose();
    EXPECT_FALSE(tared.ready()) << bad.transpose();
  }
}

// PayloadWeigher::SetTare: the same soil as above, the actuation torque read through a torque
// offset (what offsets of the pressure sensors of a few 0.1 MPa give: 6 kN m on the boom, -4 kN m
// on the arm, 1.5 kN m on the bucket). Untared the weigher reads the offset as a force (a side
// force above 1 kN: refused); against the window of the empty bucket at the same pose (a second
// observer on gravity alone plus the same offset) it weighs the soil again.
TEST(PayloadWeigher, ATareAtTheSamePoseCancelsATorqueOffset) {
  const Vec3 th = ThetaAt(0.7, 0.3, 0.15);
  const double mass = 3030.0;
  const Vec3 tau_soil = SoilTorque(th, mass);
  const Vec3 offset(6000.0, -4000.0, 1500.0);
  const auto weigh = [&](const Vec3& load) {
    auto obs = MakeObserver();
    const Vec3 tau_u = obs->dynamics().Gravity(th) - load + offset;
    PayloadWeigher w(50, 0.02);
    for (int k = 0; k < 110; ++k) {
      obs->UpdateWithTorque(k * kDt, th, Vec3::Zero(), tau_u);
      if (k >= 60) w.Add(obs->output(), th, Vec3::Zero());
    }
    return w;
  };
  PayloadWeigher loaded = weigh(tau_soil);
  const PayloadWeigher empty = weigh(Vec3::Zero());
  std::printf("payload with a torque offset: %.1f kg untared (side force %.0f N), ", loaded.mass(),
              loaded.side_force());
  EXPECT_GT(std::abs(loaded.mass() - mass), 34.0);  // 1 % of the rated payload
  EXPECT_TRUE(loaded.contact());
  ASSERT_TRUE(empty.count() == 50);
  EXPECT_EQ(loaded.tare(), Vec2::Zero());
  EXPECT_FALSE(loaded.has_tare());
  loaded.SetTare(empty.mean_force(), empty.mean_pose());
  std::printf("%.3f kg tared (true %.0f)\n", loaded.mass(), mass);
  EXPECT_NEAR(loaded.mass(), mass, 0.01);  // both windows see the same transient
  EXPECT_NEAR(loaded.side_force(), 0.0, 1.0);
  EXPECT_TRUE(loaded.ready());
  // The tare is the window's mean force without any tare; Clear keeps it.
  EXPECT_NEAR(empty.mean_force().y(), -kGravity * empty.mass(), 1e-9);
  loaded.Clear();
  EXPECT_EQ(loaded.tare(), empty.mean_force());
  EXPECT_EQ(loaded.mass(), 0.0);
}

// A tare holds only at its pose: the torque offset above reads at the tooth as J^-T(theta)
// offset, which turns with the pose. The empty bucket weighed `delta` [rad] away on one joint:
// the tared mass is off by the difference of the offset's vertical force at the two poses
// (TaskWrenchFromJointTorque, independent of the observer), and a window more than
// max_tare_pose_error from the tare's pose is not ready.
TEST(PayloadWeigher, ATareHoldsOnlyAtItsPose) {
  const Vec3 th = ThetaAt(0.7, 0.3, 0.15);
  const double mass = 3030.0;
  const Vec3 offset(6000.0, -4000.0, 1500.0);
  const auto weigh = [&](const Vec3& pose, const Vec3& load) {
    auto obs = MakeObserver();
    const Vec3 tau_u = obs->dynamics().Gravity(pose) - load + offset;
    PayloadWeigher w(50, 0.02);
    for (int k = 0; k < 110; ++k) {
      obs->UpdateWithTorque(k * kDt, pose, Vec3::Zero(), tau_u);
      if (k >= 60) {
        EXPECT_EQ(w.Add(obs->output(), pose, Vec3::Zero()), PayloadStatus::kOk);
      }
    }
    return w;
  };
  // Static: tau_ext = load - offset, so the offset alone reads m = (J^-T offset)_y / g.
  const auto offset_mass = [&](const Vec3& pose) {
    Vec3 f;
    EXPECT_TRUE(TaskWrenchFromJointTorque(Kin(), pose, offset, &f));
    return f.y() / kGravity;
  };
  PayloadWeigher loaded = weigh(th, SoilTorque(th, mass));
  EXPECT_LT((loaded.mean_pose() - th).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_TRUE(loaded.tare_matches());  // no tare
  EXPECT_EQ(loaded.tare_pose_error(), 0.0);
  for (int joint = 0; joint < 3; ++joint) {
    for (const double delta : {0.01, 0.019, 0.021, 0.05, 0.1}) {
      SCOPED_TRACE(::testing::Message() << "joint " << joint << ", " << delta << " rad");
      Vec3 there = th;
      there(joint) += delta;
      const PayloadWeigher empty = weigh(there, Vec3::Zero());
      loaded.SetTare(empty.mean_force(), empty.mean_pose());
      EXPECT_TRUE(loaded.has_tare());
      const double expected = mass + offset_mass(th) - offset_mass(there);
      EXPECT_NEAR(loaded.mass(), expected, 0.01);
      EXPECT_NEAR(loaded.tare_pose_error(), delta, 1e-12);
      const bool within = delta <= PayloadWeigher::kDefaultMaxTarePoseError;
      EXPECT_EQ(loaded.tare_matches(), within);
      EXPECT_EQ(loaded.ready(), within);
      std::printf("tare %.3f rad away on joint %d: %+.1f kg\n", delta, joint, loaded.mass() - mass);
    }
  }
  // Poses across the +-pi wrap: the mean is where the samples are, the error the short way.
  PayloadWeigher wrapped(4, 0.02);
  ObserverOutput o;
  for (const double a : {kPi - 0.01, kPi - 0.02, -kPi + 0.01, -kPi + 0.02}) {
    wrapped.Add(o, Vec3(0.1, 0.2, a), Vec3::Zero());
  }
  EXPECT_NEAR(std::remainder(wrapped.mean_pose().z() - kPi, 2.0 * kPi), 0.0, 1e-12);
  wrapped.SetTare(Vec2::Zero(), Vec3(0.1, 0.2, -kPi + 0.015));
  EXPECT_NEAR(wrapped.tare_pose_error(), 0.015, 1e-12);
  EXPECT_TRUE(wrapped.ready());
  // A tare at a pose that is not a number never matches.
  loaded.SetTare(Vec2::Zero(), Vec3(0.0, std::nan(""), 0.0));
  EXPECT_FALSE(loaded.tare_matches());
  EXPECT_FALSE(loaded.ready());
}

// A weight is vertical: a window whose mean horizontal force exceeds the bound is in contact
// (not ready however full); per-sample noise of the size the simulator's pressure noise gives
// (about 1 kN) averages out. Means computed by hand.
TEST(PayloadWeigher, AWindowWithASideForceIsNotWeighed) {
  const double mass = 3000.0;
  const auto sample = [&](double fx) {
    ObserverOutput o;
    o.f_ext = Vec3(fx, -mass * kGravity, 0.0);
    return o;
  };
  PayloadWeigher weigher(4, 0.02, 2000.0);
  for (double fx : {1500.0, -1500.0, 1000.0, -1000.0}) {
    weigher.Add(sample(fx), Vec3::Zero(), Vec3::Zero());
  }
  EXPECT_TRUE(weigher.ready());
  EXPECT_FALSE(weigher.contact());
  EXPECT_NEAR(weigher.side_force(), 0.0, 1e-9);
  EXPECT_NEAR(weigher.mass(), mass, 1e-9);
  // The bucket comes to rest against something: 2.5 kN mean over the window.
  for (double fx : {3500.0, 1500.0, 3000.0, 2000.0}) {
    weigher.Add(sample(fx), Vec3::Zero(), Vec3::Zero());
  }
  EXPECT_NEAR(weigher.side_force(), 2500.0, 1e-9);
  EXPECT_TRUE(weigher.contact());
  EXPECT_FALSE(weigher.ready());
  EXPECT_EQ(weigher.count(), 4);
  // Pulled the other way, just inside the bound: weighed again.
  for (double fx : {-1900.0, -1900.0, -2100.0, -1900.0}) {
    weigher.Add(sample(fx), Vec3::Zero(), Vec3::Zero());
  }
  EXPECT_NEAR(weigher.side_force(), -1950.0, 1e-9);
  EXPECT_TRUE(weigher.ready());
  EXPECT_EQ(weigher.Add(sample(std::nan("")), Vec3::Zero(), Vec3::Zero()),
            PayloadStatus::kNotFinite);
  EXPECT_TRUE(weigher.ready());
  // An empty window is neither in contact nor ready; a NaN bound never weighs.
  weigher.Clear();
  EXPECT_FALSE(weigher.contact());
  EXPECT_FALSE(weigher.ready());
  PayloadWeigher no_bound(1, 0.02, std::nan(""));
  no_bound.Add(sample(0.0), Vec3::Zero(), Vec3::Zero());
  EXPECT_TRUE(no_bound.contact());
  EXPECT_FALSE(no_bound.ready());
}

}  // namespace
}  // namespace xcv
