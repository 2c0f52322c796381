// Tests of the dynamics identification (xcv/offline/identify.h) against independent truth:
//  - the signal blocks against the analytic Butterworth response and exact cases;
//  - logs generated from the base-parameter model itself with known parameters (end to end:
//    pressures -> torque, resampling, filtering, least squares, Ceres, bounds);
//  - the MuJoCo model's TRUE base parameters (computed from its bodies, as
//    tests/sim/dynamics_test.cc does), on the shipped logs and on excitation logs re-simulated
//    with consistent sampling;
//  - the simulator's ground truth (soil force, soil mass) for the momentum observer fed with the
//    identified parameters;
//  - bad input: no excitation, a joint that does not move, saturated pressures, a missing
//    pressure channel; no output file in any of these cases.
//
// Figures are printed (grep "identify:"); docs/identification.md records them.
#include "xcv/offline/identify.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include <Eigen/LU>
#include <gtest/gtest.h>
#include <hdf5.h>
#include <unistd.h>

#include "xcv/dynamics.h"
#include "xcv/json_io.h"
#include "xcv/kinematics.h"
#include "xcv/momentum_observer.h"
#include "xcv/offline/log.h"
#include "xcv/sha256.h"
#include "xcv/sim/dataset.h"
#include "xcv/sim/excitation.h"
#include "xcv/sim/expert.h"
#include "xcv/sim/front_model.h"
#include "xcv/sim/machine_sim.h"
#include "xcv/sim/session.h"
#include "xcv/sim/soil.h"
#include "xcv/sim/terrain.h"
#include "xcv/types.h"

#include "support/h5_edit.h"
#include "support/shipped_machine.h"
#include "support/temp_dir.h"

namespace xcv::offline {
namespace {

namespace fs = std::filesystem;
constexpr double kRad2Deg = 180.0 / kPi;

const MachineConfig& Machine() { return testing::ShippedMachine(); }

std::size_t Uz(int i) { return static_cast<std::size_t>(i); }

std::string TempDir() { return testing::TestTempDir("identify_test"); }

using testing::ShippedLog;

// The TRUE base parameters of the simulator's MuJoCo front (see sim::TrueDynamicsParams).
const DynamicsParams& TrueParams() {
  static const DynamicsParams truth = [] {
    const sim::FrontModelOptions options;
    sim::MjModelPtr model;
    EXPECT_TRUE(sim::LoadFrontModel(Machine(), options, &model).ok());
    sim::FrontIndices ix;
    EXPECT_TRUE(sim::FindFrontIndices(*model, &ix).ok());
    return sim::TrueDynamicsParams(Machine(), *model, ix, options.joint_damping);
  }();
  return truth;
}

// --- logs generated from the base-parameter model itself
// -------------------------------------------

struct SyntheticSpec {
  double duration = 40.0;  // [s]
  std::uint64_t seed = 1;
  bool bucket_fixed = false;  // the bucket's relative angle never moves
  double jitter = 0.001;      // time-stamp jitter sigma [s]
  double drop = 0.005;        // dropped-sample probability
};

// Band-limited motion of the relative angles (3 harmonics 0.05-0.3 Hz per joint, inside the
// excitation box), torques from Dynamics::InverseDynamics with `params`, pressures from the
// torques (the active chamber carries the force, the other one sits at tank pressure).
// Samples at the true 10 ms instants, stamped with jittered times (as the simulator's logger).
LogCycle SyntheticCycle(const DynamicsParams& params, const SyntheticSpec& spec) {
  const MachineConfig& mc = Machine();
  const Kinematics kin(mc);
  const Dynamics dyn(params);
  std::mt19937_64 rng(spec.seed);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  const Vec3 lo(0.5, -2.3, -2.0), hi(0.95, -1.1, 0.1);
  const double freqs[3] = {0.05, 0.13, 0.27};
  double amp[3][3], phase[3][3];
  for (int j = 0; j < 3; ++j) {
    for (int h = 0; h < 3; ++h) {
      amp[j][h] = (spec.bucket_fixed && j == 2) ? 0.0 : 0.5 * (hi(j) - lo(j)) / 3.0;
      phase[j][h] = 2.0 * kPi * u01(rng);
    }
  }
  const double t_p = mc.hydraulics.tank_pressure;
  const CylinderSpec* cyl[3] = {&mc.boom_cylinder, &mc.arm_cylinder, &mc.bucket_cylinder};
  LogCycle c;
  c.id = "synthetic_" + std::to_string(spec.seed);
  c.kind = "excitation";
  c.terrain = "none";
  c.operator_name = "synthetic";
  c.round = 0;
  const int n = static_cast<int>(std::lround(spec.duration / 0.01)) + 1;
  std::normal_distribution<double> gauss(0.0, 1.0);
  std::vector<int> keep;
  for (int k = 0; k < n; ++k) {
    if (k == 0 || k == n - 1 || u01(rng) >= spec.drop) keep.push_back(k);
  }
  const auto rows = static_cast<Eigen::Index>(keep.size());
  c.joint_angle.resize(rows, 3);
  c.joint_velocity.resize(rows, 3);
  c.cylinder_pressure.resize(rows, 6);
  c.truth.joint_torque.resize(rows, 3);
  for (Eigen::Index r = 0; r < rows; ++r) {
    const double t = 0.01 * keep[static_cast<std::size_t>(r)];
    Vec3 rel, rel_d, rel_dd;
    for (int j = 0; j < 3; ++j) {
      rel(j) = 0.5 * (lo(j) + hi(j));
      rel_d(j) = rel_dd(j) = 0.0;
      for (int h = 0; h < 3; ++h) {
        const double w = 2.0 * kPi * freqs[h];
        rel(j) += amp[j][h] * std::sin(w * t + phase[j][h]);
        rel_d(j) += amp[j][h] * w * std::cos(w * t + phase[j][h]);
        rel_dd(j) -= amp[j][h] * w * w * std::sin(w * t + phase[j][h]);
      }
    }
    const Vec3 th = kin.Absolute(rel);
    const Vec3 w(rel_d(0), rel_d(0) + rel_d(1), rel_d(0) + rel_d(1) + rel_d(2));
    const Vec3 a(rel_dd(0), rel_dd(0) + rel_dd(1), rel_dd(0) + rel_dd(1) + rel_dd(2));
    const Vec3 tau = dyn.InverseDynamics(th, w, a);
    const Vec3 tau_rel(tau(0) + tau(1) + tau(2), tau(1) + tau(2), tau(2));
    const Vec3 arms = kin.MomentArms(th);
    for (int j = 0; j < 3; ++j) {
      const double f = tau_rel(j) / arms(j);
      const double ah = cyl[j]->HeadArea(), ar = cyl[j]->RodArea();
      double ph = t_p, pr = t_p;
      if (f >= 0.0) {
        ph = (f + ar * t_p) / ah;
      } else {
        pr = (-f + ah * t_p) / ar;
      }
      c.cylinder_pressure(r, 2 * j) = ph;
      c.cylinder_pressure(r, 2 * j + 1) = pr;
    }
    c.joint_angle.row(r) = th.transpose();
    c.joint_velocity.row(r) = w.transpose();
    c.truth.joint_torque.row(r) = tau.transpose();
    const double jit = std::clamp(spec.jitter * gauss(rng), -0.004, 0.004);
    c.time.push_back(t + (r == 0 ? 0.0 : jit));
  }
  return c;
}

// A physical parameter set with friction (the mass priors plus Coulomb and viscous friction).
DynamicsParams SyntheticParams() {
  return DynamicsParamsFromPriors(Machine(), Vec3(2000.0, 1500.0, 800.0),
                                  Vec3(1500.0, 1000.0, 500.0));
}

std::vector<NamedCycle> Named(const std::vector<LogCycle>& cycles) {
  std::vector<NamedCycle> out;
  for (const LogCycle& c : cycles) out.push_back({"mem:" + c.id, c});
  return out;
}

std::string WriteSyntheticLog(const std::string& name, const std::vector<LogCycle>& cycles) {
  LogFile log;
  log.machine = Machine().name;
  log.cycles = cycles;
  const std::string path = TempDir() + "/" + name;
  const Status s = WriteLog(path, log, Machine());
  EXPECT_TRUE(s.ok()) << s.ToString();
  return path;
}

// RunIdentify into the temp dir; the outputs must not exist afterwards when it fails.
Status RunInto(const std::vector<std::string>& logs, const std::string& tag,
               const IdentifyOptions& options, IdentifyResult* result, std::string* params_out,
               std::string* report_out) {
  IdentifyRequest req;
  req.logs = logs;
  req.machine_path = XCV_SOURCE_DIR "/data/machine_dx380lc.json";
  req.params_out = TempDir() + "/" + tag + "/dynamics.json";
  req.report_out = TempDir() + "/" + tag + "/report.json";
  req.options = options;
  req.provenance.created = "2026-01-01T00:00:00Z";
  *params_out = req.params_out;
  *report_out = req.report_out;
  return RunIdentify(req, result);
}

void ExpectFailsAndWritesNothing(const std::vector<std::string>& logs, const std::string& tag,
                                 const IdentifyOptions& options,
                                 const std::vector<std::string>& needles,
                                 Status* status = nullptr) {
  IdentifyResult r;
  std::string params, report;
  const Status s = RunInto(logs, tag, options, &r, &params, &report);
  EXPECT_FALSE(s.ok());
  for (const std::string& n : needles) {
    EXPECT_NE(s.message().find(n), std::string::npos)
        << "missing \"" << n << "\" in: " << s.message();
  }
  EXPECT_FALSE(fs::exists(params)) << params;
  EXPECT_FALSE(fs::exists(report)) << report;
  std::printf("identify: [%s] %s\n", tag.c_str(), s.ToString().c_str());
  if (status != nullptr) *status = s;
}

// --- signal processing
// ------------------------------------------------------------------------------

TEST(IdentifySignal, ForwardBackwardButterworthHasTheAnalyticGainAndNoPhase) {
  const double fs = 100.0, fc = 2.0;
  const Biquad f = ButterworthLowPass(fc, fs);
  EXPECT_NEAR((f.b0 + f.b1 + f.b2) / (1.0 + f.a1 + f.a2), 1.0, 1e-12);  // unit DC gain
  const int n = 8000;
  for (double freq : {0.05, 0.3, 1.0, 2.0, 4.0, 10.0}) {
    Eigen::VectorXd x(n), y(n);
    for (int k = 0; k < n; ++k) x(k) = std::sin(2.0 * kPi * freq * k / fs + 0.3);
    y = x;
    FiltFilt(f, 150, y);
    // Bilinear Butterworth: |H|^2 = 1 / (1 + (tan(pi f / fs) / tan(pi fc / fs))^4), applied twice
    // (forward and backward) in amplitude, i.e. |H|^2 overall, with zero phase.
    const double ratio = std::tan(kPi * freq / fs) / std::tan(kPi * fc / fs);
    const double gain = 1.0 / (1.0 + std::pow(ratio, 4));
    double worst = 0.0;
    for (int k = n / 4; k < 3 * n / 4; ++k) worst = std::max(worst, std::abs(y(k) - gain * x(k)));
    EXPECT_LT(worst, 1e-6) << freq << " Hz";
  }
  Eigen::VectorXd c = Eigen::VectorXd::Constant(500, 3.5);
  FiltFilt(f, 150, c);
  EXPECT_LT((c.array() - 3.5).abs().maxCoeff(), 1e-12);
  Eigen::VectorXd ramp(2000);
  for (int k = 0; k < 2000; ++k) ramp(k) = 0.01 * k - 4.0;
  Eigen::VectorXd rf = ramp;
  FiltFilt(f, 150, rf);
  EXPECT_LT((rf - ramp).cwiseAbs().maxCoeff(), 1e-6);  // odd reflection continues the ramp
}

TEST(IdentifySignal, LinearInterpolationIsExactOnLinesAndHeldOutside) {
  const std::vector<double> t = {0.0, 0.013, 0.02, 0.041, 0.05};
  Eigen::VectorXd x(5);
  for (int i = 0; i < 5; ++i) x(i) = 2.0 - 3.0 * t[Uz(i)];
  const std::vector<double> tq = {-1.0, 0.0, 0.005, 0.03, 0.0499, 0.05, 2.0};
  Eigen::VectorXd y(7);
  InterpolateLinear(t, x, tq, y);
  for (int q = 1; q < 6; ++q) EXPECT_NEAR(y(q), 2.0 - 3.0 * tq[Uz(q)], 1e-14);
  EXPECT_EQ(y(0), x(0));
  EXPECT_EQ(y(6), x(4));
}

// The grid against counting by hand: 8 s at 100 Hz from t0 = 0.3 s has 801 samples ending on
// t1, also when t1 is a rounding error short of it (0.3 + 0.01 * 800 computed in steps); a
// span beyond kMaxResampledSamples or a negative one is refused before anything is allocated.
TEST(IdentifySignal, UniformGridCountsTheSamplesAndRefusesHugeSpans) {
  std::vector<double> grid;
  ASSERT_TRUE(UniformGrid(0.3, 8.3, 100.0, &grid).ok());
  ASSERT_EQ(grid.size(), 801u);
  EXPECT_NEAR(grid.back(), 8.3, 1e-12);
  EXPECT_NEAR(grid[400] - grid[399], 0.01, 1e-12);
  double t1 = 0.3;
  for (int k = 0; k < 800; ++k) t1 += 0.01;
  ASSERT_TRUE(UniformGrid(0.3, std::nextafter(8.3, 0.0), 100.0, &grid).ok());
  EXPECT_EQ(grid.size(), 801u);
  ASSERT_TRUE(UniformGrid(0.3, t1, 100.0, &grid).ok());
  EXPECT_EQ(grid.size(), 801u) << t1 - 8.3;
  ASSERT_TRUE(UniformGrid(0.3, 8.295, 100.0, &grid).ok());
  EXPECT_EQ(grid.size(), 800u);
  ASSERT_TRUE(UniformGrid(2.0, 2.0, 100.0, &grid).ok());
  EXPECT_EQ(grid.size(), 1u);
  grid.assign(3, 1.0);
  for (double t : {1e6, -0.5, std::nan("")}) {
    const Status st = UniformGrid(0.0, t, 1000.0, &grid);
    EXPECT_FALSE(st.ok()) << t;
    EXPECT_NE(st.message().find("spans more than 67108864 samples at 1000 Hz"), std::string::npos)
        << st.message();
    EXPECT_EQ(grid.size(), 3u);  // untouched
  }
}

// The friction block of CycleRegressor (from PreparedCycle::friction) is Dynamics::Regressor's
// when the friction signals are computed from the same rates.
TEST(IdentifySignal, CycleRegressorFrictionBlockMatchesTheDynamicsRegressor) {
  DynamicsParams p = SyntheticParams();
  const Dynamics dyn(p);
  PreparedCycle c;
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const Eigen::Index n = 50;
  c.theta.resize(n, 3);
  c.theta_d.resize(n, 3);
  c.theta_dd.resize(n, 3);
  c.friction.resize(n, 6);
  for (Eigen::Index k = 0; k < n; ++k) {
    for (int j = 0; j < 3; ++j) {
      c.theta(k, j) = u(rng);
      c.theta_d(k, j) = 0.3 * u(rng);
      c.theta_dd(k, j) = u(rng);
    }
    const Vec3 w = c.theta_d.row(k).transpose();
    const Vec3 rel(w(0), w(1) - w(0), w(2) - w(1));
    for (int j = 0; j < 3; ++j) {
      c.friction(k, j) = std::tanh(rel(j) / p.coulomb_velocity);
      c.friction(k, 3 + j) = rel(j);
    }
  }
  double worst = 0.0;
  for (Eigen::Index k = 0; k < n; ++k) {
    const Vec3 th = c.theta.row(k).transpose(), w = c.theta_d.row(k).transpose(),
               a = c.theta_dd.row(k).transpose();
    worst = std::max(worst,
                     (CycleRegressor(dyn, c, k) - dyn.Regressor(th, w, a)).cwiseAbs().maxCoeff());
  }
  EXPECT_LT(worst, 1e-12);
}

// --- model-generated logs
// --------------------------------------------------------------------------

// The pipeline recovers known parameters from logs the base-parameter model generated (with
// time-stamp jitter and dropped samples, no noise): what is left is the filtering of a
// nonlinear regressor and the jitter.
TEST(IdentifySynthetic, RecoversKnownParametersAndIsDeterministic) {
  const DynamicsParams truth = SyntheticParams();
  std::vector<LogCycle> cycles;
  for (std::uint64_t s = 1; s <= 3; ++s) cycles.push_back(SyntheticCycle(truth, {40.0, s}));
  IdentifyOptions o;
  IdentifyResult r1, r2;
  const Status s1 = IdentifyDynamics(Machine(), Named(cycles), o, {}, &r1);
  ASSERT_TRUE(s1.ok()) << s1.ToString();
  const Status s2 = IdentifyDynamics(Machine(), Named(cycles), o, {}, &r2);
  ASSERT_TRUE(s2.ok()) << s2.ToString();
  EXPECT_EQ(r1.params.p, r2.params.p);  // bit for bit
  std::printf(
      "identify: synthetic: condition %.3g, held-out RMSE %.3g/%.3g/%.3g %% of range, "
      "Ceres %d iterations (%s)\n",
      r1.condition_number, r1.holdout.percent(0), r1.holdout.percent(1), r1.holdout.percent(2),
      r1.ceres.iterations, r1.ceres.termination.c_str());
  double worst = 0.0;
  for (int k = 0; k < kNumDynamicsParams; ++k) {
    const double rel = std::abs(r1.params.p[Uz(k)] - truth.p[Uz(k)]) / std::abs(truth.p[Uz(k)]);
    worst = std::max(worst, rel);
    std::printf("identify:   %-10s %12.6g true %12.6g (%+.3f %%), OLS std dev %.3g\n",
                kDynamicsParamNames[Uz(k)], r1.params.p[Uz(k)], truth.p[Uz(k)], 100.0 * rel,
                r1.std_dev(k));
  }
  (void)worst;
  // Measured: the nine inertial parameters within 0.08 %, Coulomb within 0.6 %, viscous within
  // 6 % (boom.fv: the boom turns slowly against 3e5 N m of gravity; its std dev is 67).
  for (int k = 0; k < kNumDynamicsParams; ++k) {
    const double tol = k < kBoomFc ? 0.002 : 0.1;
    EXPECT_NEAR(r1.params.p[Uz(k)], truth.p[Uz(k)], tol * std::abs(truth.p[Uz(k)]))
        << kDynamicsParamNames[Uz(k)];
  }
  for (int j = 0; j < 3; ++j) EXPECT_LT(r1.holdout.percent(j), 0.1) << j;  // measured 0.02-0.04
  EXPECT_TRUE(r1.ols_physical);
  EXPECT_TRUE(r1.ceres.usable);
  EXPECT_TRUE(r1.params.IsValid(nullptr));
}

// --- bad input
// ----------------------------------------------------------------------------------------

TEST(IdentifyBadInput, NoExcitationCycles) {
  // A dig log only.
  ExpectFailsAndWritesNothing({ShippedLog("dig_flat_s1.h5")}, "no_excitation", {},
                              {"no excitation cycles", "dig_flat_s1.h5", "3 dig"});
  // In memory: dig cycles only.
  LogCycle dig = SyntheticCycle(SyntheticParams(), {20.0, 5});
  dig.kind = "dig";
  IdentifyResult r;
  const Status s = IdentifyDynamics(Machine(), Named({dig}), {}, {}, &r);
  EXPECT_EQ(s.code(), StatusCode::kNotFound);
  EXPECT_NE(s.message().find("no excitation cycles"), std::string::npos) << s.message();
  // An empty directory, a missing file.
  fs::create_directories(TempDir() + "/empty_dir");
  ExpectFailsAndWritesNothing({TempDir() + "/empty_dir"}, "empty_dir", {}, {"no .h5 log"});
  ExpectFailsAndWritesNothing({TempDir() + "/nope.h5"}, "missing_file", {},
                              {"nope.h5", "no such file"});
}

TEST(IdentifyBadInput, RankDeficientWhenTheBucketDoesNotMove) {
  std::vector<LogCycle> cycles;
  for (std::uint64_t s = 11; s <= 13; ++s) {
    SyntheticSpec spec;
    spec.seed = s;
    spec.bucket_fixed = true;
    cycles.push_back(SyntheticCycle(SyntheticParams(), spec));
  }
  const std::vector<std::string> needles = {"rank-deficient", "bucket.fc", "bucket.fv",
                                            "bucket joint barely moves"};
  IdentifyResult r;
  const Status s = IdentifyDynamics(Machine(), Named(cycles), {}, {}, &r);
  ASSERT_FALSE(s.ok());
  for (const std::string& n : needles) {
    EXPECT_NE(s.message().find(n), std::string::npos) << n << " in " << s.message();
  }
  const std::string path = WriteSyntheticLog("bucket_fixed.h5", cycles);
  ExpectFailsAndWritesNothing({path}, "rank_deficient", {}, needles);
}

TEST(IdentifyBadInput, SaturatedPressuresAreExcludedAndTooManyFail) {
  const double relief = Machine().hydraulics.main_relief_pressure;
  std::vector<LogCycle> cycles;
  for (std::uint64_t s = 21; s <= 23; ++s)
    cycles.push_back(SyntheticCycle(SyntheticParams(), {40.0, s}));
  // A few samples at relief (arm rod side, 0.5 s in the middle of the first cycle): excluded.
  std::vector<LogCycle> few = cycles;
  for (Eigen::Index k = 2000; k < 2050; ++k) few[0].cylinder_pressure(k, 3) = relief;
  IdentifyResult r;
  Status s = IdentifyDynamics(Machine(), Named(few), {}, {}, &r);
  ASSERT_TRUE(s.ok()) << s.ToString();
  EXPECT_GE(r.saturated_raw, 49);        // a dropped sample or so
  EXPECT_GT(r.excluded_saturated, 100);  // 0.5 s plus 0.3 s guard on each side at 100 Hz
  EXPECT_LT(r.excluded_saturated, 120);
  EXPECT_LT(r.holdout.percent.maxCoeff(), 0.1);
  // A third of the training data at relief: fails, names the channel, nothing written.
  std::vector<LogCycle> many = cycles;
  for (int c = 0; c < 2; ++c) {
    for (Eigen::Index k = 0; k < many[Uz(c)].cylinder_pressure.rows(); k += 3) {
      many[Uz(c)].cylinder_pressure(k, 4) = relief;
    }
  }
  s = IdentifyDynamics(Machine(), Named(many), {}, {}, &r);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("saturated pressures"), std::string::npos) << s.message();
  EXPECT_NE(s.message().find("bucket_head"), std::string::npos) << s.message();
  const std::string path = WriteSyntheticLog("saturated.h5", many);
  ExpectFailsAndWritesNothing({path}, "saturated", {}, {"saturated pressures", "bucket_head"});
}

// Raw HDF5 edit (independent of the code under test) of a valid log.
void ReplacePressure(const std::string& file, const std::string& cycle, int columns) {
  const hid_t f = H5Fopen(file.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
  ASSERT_GE(f, 0);
  const std::string link = "/cycles/" + cycle + "/cylinder_pressure";
  ASSERT_GE(H5Ldelete(f, link.c_str(), H5P_DEFAULT), 0);
  if (columns > 0) {
    const hsize_t dims[2] = {100, static_cast<hsize_t>(columns)};
    std::vector<double> v(100 * static_cast<std::size_t>(columns), 1e6);
    const hid_t space = H5Screate_simple(2, dims, nullptr);
    const hid_t d =
        H5Dcreate2(f, link.c_str(), H5T_IEEE_F64LE, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    ASSERT_GE(d, 0);
    ASSERT_GE(H5Dwrite(d, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data()), 0);
    H5Dclose(d);
    H5Sclose(space);
  }
  H5Fclose(f);
}

TEST(IdentifyBadInput, MissingPressureChannelsSurfaceTheLogReadersMessage) {
  std::vector<LogCycle> cycles;
  for (std::uint64_t s = 31; s <= 32; ++s)
    cycles.push_back(SyntheticCycle(SyntheticParams(), {20.0, s}));
  const std::string five = WriteSyntheticLog("five_channels.h5", cycles);
  ReplacePressure(five, cycles[1].id, 5);
  Status st;
  ExpectFailsAndWritesNothing({five}, "five_channels", {},
                              {"five_channels.h5", cycles[1].id, "cylinder_pressure"}, &st);
  EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
  const std::string none = WriteSyntheticLog("no_pressure.h5", cycles);
  ReplacePressure(none, cycles[0].id, 0);
  ExpectFailsAndWritesNothing({none}, "no_pressure", {},
                              {"no_pressure.h5", cycles[0].id, "cylinder_pressure"}, &st);
  EXPECT_EQ(st.code(), StatusCode::kNotFound);
}

TEST(IdentifyBadInput, OptionsHoldoutAndGaps) {
  std::vector<LogCycle> cycles = {SyntheticCycle(SyntheticParams(), {20.0, 41})};
  IdentifyResult r;
  Status s = IdentifyDynamics(Machine(), Named(cycles), {}, {}, &r);  // holdout 1 of 1
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("holdout 1 leaves no excitation cycle"), std::string::npos)
      << s.message();
  IdentifyOptions o;
  o.holdout = 0;
  s = IdentifyDynamics(Machine(), Named(cycles), o, {}, &r);
  EXPECT_TRUE(s.ok()) << s.ToString();
  o.cutoff = 60.0;
  s = IdentifyDynamics(Machine(), Named(cycles), o, {}, &r);
  EXPECT_NE(s.message().find("cutoff"), std::string::npos) << s.message();
  // A tiny cut-off passed and overflowed the filter's pad length into an int (undefined).
  o.cutoff = 1e-7;
  s = IdentifyDynamics(Machine(), Named(cycles), o, {}, &r);
  EXPECT_NE(s.message().find("cutoff: 1e-07 Hz must be in [0.01,"), std::string::npos)
      << s.message();
  o.cutoff = IdentifyOptions().cutoff;
  // A 0.5 s hole in the time stamps.
  LogCycle gap = cycles[0];
  for (std::size_t k = 1000; k < gap.time.size(); ++k) gap.time[k] += 0.5;
  o = IdentifyOptions();
  o.holdout = 0;
  s = IdentifyDynamics(Machine(), Named({gap}), o, {}, &r);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("gap of 0.5"), std::string::npos) << s.message();
  // Gaps within a (huge) max_gap, but a span that no grid holds: refused, not allocated.
  LogCycle long_span = cycles[0];
  for (double& t : long_span.time) t *= 1e9;
  o.max_gap = 1e300;
  s = IdentifyDynamics(Machine(), Named({long_span}), o, {}, &r);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("more than 67108864 samples at 100 Hz"), std::string::npos)
      << s.message();
}

// Outputs are checked before any work: one must be given, none may name an input (a log, also
// one in a log directory; the machine config) or the other output, and an out-of-range
// resampling rate (1e9 Hz aborted with bad_alloc) is refused by name. No progress line, the
// inputs as they were, nothing written.
TEST(IdentifyBadInput, OutputsAndRateAreCheckedBeforeTheWork) {
  const std::string dir = TempDir() + "/outputs";
  fs::create_directories(dir + "/logs");
  const std::string log = dir + "/logs/excitation.h5", machine = dir + "/machine.json";
  fs::copy_file(WriteSyntheticLog("outputs.h5", {SyntheticCycle(SyntheticParams(), {20.0, 51})}),
                log);
  fs::copy_file(XCV_SOURCE_DIR "/data/machine_dx380lc.json", machine);
  std::string log_bytes, machine_bytes;
  ASSERT_TRUE(ReadTextFile(log, &log_bytes).ok());
  ASSERT_TRUE(ReadTextFile(machine, &machine_bytes).ok());
  IdentifyRequest base;
  base.logs = {dir + "/logs"};
  base.machine_path = machine;
  base.params_out = dir + "/dynamics.json";
  base.report_out = dir + "/report.json";
  const auto refused = [&](const IdentifyRequest& req, const std::string& message) {
    IdentifyRequest r = req;
    std::vector<std::string> lines;
    r.progress = [&lines](const std::string& line) { lines.push_back(line); };
    const Status st = RunIdentify(r, nullptr);
    EXPECT_EQ(st.code(), StatusCode::kInvalidArgument) << st.ToString();
    EXPECT_EQ(st.message().substr(0, message.size()), message);
    EXPECT_TRUE(lines.empty()) << lines.front();
  };
  IdentifyRequest req = base;
  req.params_out = log;
  refused(req, "-o: " + log + " is an input (--logs)");
  req = base;
  req.logs = {log};
  req.report_out = dir + "/logs/../logs/excitation.h5";
  refused(req, "--report: " + req.report_out + " is an input (--logs)");
  req = base;
  req.params_out = machine;
  refused(req, "-o: " + machine + " is an input (--machine)");
  req = base;
  req.report_out = req.params_out;
  refused(req, "--report: " + req.params_out + " is the same file as -o");
  req = base;
  req.params_out.clear();
  req.report_out.clear();
  refused(req, "no output path given");
  req = base;
  req.options.sample_rate = 1e9;
  refused(req, "options: sample_rate: 1e+09 Hz must be in (0, 1000] Hz");
  std::string after;
  ASSERT_TRUE(ReadTextFile(log, &after).ok());
  EXPECT_EQ(after, log_bytes);
  ASSERT_TRUE(ReadTextFile(machine, &after).ok());
  EXPECT_EQ(after, machine_bytes);
  EXPECT_FALSE(fs::exists(base.params_out));
  EXPECT_FALSE(fs::exists(base.report_out));
  // A report alone is an output.
  req = base;
  req.params_out.clear();
  req.options.holdout = 0;
  ASSERT_TRUE(RunIdentify(req, nullptr).ok());
  EXPECT_TRUE(fs::exists(base.report_out));
}

// A cycle of unknown kind is an error naming the file and the cycle, not a cycle to skip
// (docs/log_schema.md: kInvalidArgument).
TEST(IdentifyBadInput, AnUnknownCycleKindIsAnError) {
  std::vector<LogCycle> cycles;
  for (std::uint64_t s = 61; s <= 62; ++s) {
    cycles.push_back(SyntheticCycle(SyntheticParams(), {20.0, s}));
  }
  const std::string path = WriteSyntheticLog("unknown_kind.h5", cycles);
  testing::SetStringAttribute(path, "/cycles/" + cycles[1].id, "kind", "foo");
  Status st;
  ExpectFailsAndWritesNothing({path}, "unknown_kind", {},
                              {path + ": cycle " + cycles[1].id + ": kind: 'foo'"}, &st);
  EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
}

// --- the shipped excitation logs
// ----------------------------------------------------------------------

struct Shipped {
  Status status;
  IdentifyResult result;
  std::string params_path, report_path;
  double seconds = 0.0;
};

const Shipped& ShippedIdentification() {
  static const Shipped s = [] {
    Shipped out;
    const auto t0 = std::chrono::steady_clock::now();
    out.status = RunInto({ShippedLog("excitation.h5")}, "shipped", {}, &out.result,
                         &out.params_path, &out.report_path);
    out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return out;
  }();
  return s;
}

// Gravity torque of `p` minus that of `q` over the used samples of `cycles`: RMS per joint [N m].
Vec3 GravityDifference(const DynamicsParams& p, const DynamicsParams& q,
                       const std::vector<PreparedCycle>& cycles) {
  const Dynamics dp(p), dq(q);
  Vec3 s2 = Vec3::Zero();
  int n = 0;
  for (const PreparedCycle& c : cycles) {
    for (Eigen::Index k = 0; k < c.theta.rows(); ++k) {
      if (!c.use[static_cast<std::size_t>(k)]) continue;
      const Vec3 th = c.theta.row(k).transpose();
      s2 += (dp.Gravity(th) - dq.Gravity(th)).cwiseAbs2();
      ++n;
    }
  }
  return (s2 / std::max(1, n)).cwiseSqrt();
}

TEST(IdentifyShipped, IdentifiesTheShippedExcitationLogs) {
  const Shipped& s = ShippedIdentification();
  ASSERT_TRUE(s.status.ok()) << s.status.ToString();
  const IdentifyResult& r = s.result;
  const DynamicsParams& truth = TrueParams();
  // Files: a valid parameter file with provenance, a report.
  DynamicsParams read;
  std::optional<MachineConfig> identified_on;
  ASSERT_TRUE(ReadDynamicsParams(s.params_path, &read, &identified_on).ok());
  EXPECT_EQ(read.p, r.params.p);
  ASSERT_TRUE(identified_on.has_value());  // the machine config it was identified with
  MachineConfig machine = Machine();
  machine.sources.clear();
  EXPECT_TRUE(*identified_on == machine);
  EXPECT_EQ(read.provenance.tool, "xcv-identify");
  EXPECT_EQ(read.provenance.created, "2026-01-01T00:00:00Z");
  std::string bytes;
  ASSERT_TRUE(ReadTextFile(ShippedLog("excitation.h5"), &bytes).ok());
  EXPECT_EQ(read.provenance.data_digest, Sha256Hex(Sha256Hex(bytes) + "  excitation.h5\n"));
  EXPECT_TRUE(CheckDynamicsParams(read, Machine()).ok());
  std::string text;
  Json report;
  ASSERT_TRUE(ReadTextFile(s.report_path, &text).ok());
  ASSERT_TRUE(ParseJson(text, s.report_path, &report).ok());
  EXPECT_EQ(report.value("format", ""), "xcv-identify-report");
  EXPECT_TRUE(report.contains("torque_errors") && report["torque_errors"].contains("holdout"));
  EXPECT_TRUE(report.contains("ceres") && report.contains("conditioning"));
  // Each figure under its own name: the held-out errors of the Ceres fit, not the OLS ones;
  // each parameter's value and its OLS estimate.
  for (const auto& [key, e] : {std::pair<const char*, const TorqueErrors*>{"train", &r.train},
                               {"holdout", &r.holdout},
                               {"holdout_unfiltered", &r.holdout_raw},
                               {"holdout_ols", &r.holdout_ols}}) {
    const Json& j = report["torque_errors"][key];
    EXPECT_EQ(j["samples"].get<int>(), e->samples) << key;
    for (int i = 0; i < 3; ++i) {
      EXPECT_EQ(j["rmse"][i].get<double>(), e->rmse(i)) << key << " " << i;
      EXPECT_EQ(j["percent_of_range"][i].get<double>(), e->percent(i)) << key << " " << i;
    }
  }
  EXPECT_TRUE(r.holdout.rmse != r.holdout_ols.rmse);  // the fits differ: a swap would show
  for (int k = 0; k < kNumDynamicsParams; ++k) {
    const Json& p = report["parameters"][kDynamicsParamNames[static_cast<std::size_t>(k)]];
    EXPECT_EQ(p["value"].get<double>(), r.params.p[static_cast<std::size_t>(k)]) << k;
    EXPECT_EQ(p["ols"].get<double>(), r.ols(k)) << k;
  }
  EXPECT_EQ(report["conditioning"]["condition_number"].get<double>(), r.condition_number);

  std::printf(
      "identify: shipped: %zu train + %zu held-out cycles, %d + %d samples; condition "
      "number %.3g; Ceres (%s, %s loss) %d iterations, cost %.6g -> %.6g, %s; active "
      "bounds:",
      r.train_cycles.size(), r.holdout_cycles.size(), r.train_samples, r.holdout_samples,
      r.condition_number, r.ceres.parametrization.c_str(), r.ceres.loss.c_str(), r.ceres.iterations,
      r.ceres.initial_cost, r.ceres.final_cost, r.ceres.termination.c_str());
  for (const std::string& b : r.ceres.active_bounds) std::printf(" %s", b.c_str());
  std::printf(
      "\nidentify: shipped: identification %.2f s (RunIdentify incl. reading and writing "
      "%.2f s; issue target <= 10 s)\n",
      r.timings.total, s.seconds);
  const TorqueErrors t_truth =
      EvaluateTorque(truth, std::vector<PreparedCycle>(r.prepared.end() - 1, r.prepared.end()), 0);
  std::printf(
      "identify: shipped: held-out torque RMSE %.0f/%.0f/%.0f N m = %.2f/%.2f/%.2f %% of "
      "range (target <= 3 %%); OLS (not physical: %s) %.2f/%.2f/%.2f %%; the TRUE "
      "parameters %.2f/%.2f/%.2f %%; vs unfiltered torque %.2f/%.2f/%.2f %%\n",
      r.holdout.rmse(0), r.holdout.rmse(1), r.holdout.rmse(2), r.holdout.percent(0),
      r.holdout.percent(1), r.holdout.percent(2), r.ols_problem.c_str(), r.holdout_ols.percent(0),
      r.holdout_ols.percent(1), r.holdout_ols.percent(2), t_truth.percent(0), t_truth.percent(1),
      t_truth.percent(2), r.holdout_raw.percent(0), r.holdout_raw.percent(1),
      r.holdout_raw.percent(2));
  for (int k = 0; k < kNumDynamicsParams; ++k) {
    const std::size_t i = Uz(k);
    std::printf("identify:   %-10s %12.6g  +- %-9.3g OLS %12.6g  true %12.6g (%+.1f %%)\n",
                kDynamicsParamNames[i], r.params.p[i], r.std_dev(k), r.ols(k), truth.p[i],
                100.0 * (r.params.p[i] - truth.p[i]) / std::max(1.0, std::abs(truth.p[i])));
  }
  const Vec3 grav = GravityDifference(r.params, truth, r.prepared);
  std::printf(
      "identify: shipped: gravity torque vs the true model: RMS %.0f/%.0f/%.0f N m = "
      "%.2f/%.2f/%.2f %% of the held-out torque range\n",
      grav(0), grav(1), grav(2), 100 * grav(0) / r.holdout.range(0),
      100 * grav(1) / r.holdout.range(1), 100 * grav(2) / r.holdout.range(2));

  // Measured (defaults: cut-off 2 Hz, gyro rates, physically consistent Ceres): 1.14/1.97/1.01
  // % of range, the TRUE parameters 1.13/1.96/1.01 %. (Before the simulator logged pressures
  // averaged over each 10 ms period, the last of ten substeps under-reported the inertial
  // torque and the arm reached only 5.4 %; IdentifySampling below shows that effect.)
  EXPECT_LT(r.holdout.percent(0), 3.0);
  EXPECT_LT(r.holdout.percent(1), 3.0);  // measured 1.14/1.97/1.01 % (target <= 3 %)
  EXPECT_LT(r.holdout.percent(2), 3.0);
  for (int j = 0; j < 3; ++j) EXPECT_LT(r.holdout.percent(j), t_truth.percent(j) + 0.2) << j;
  EXPECT_LT(r.condition_number, 30.0);
  // The well-excited parameters: the first moments (gravity) of the three links.
  for (int k : {kBoomMx, kArmMx, kBucketMx, kBucketMy}) {
    EXPECT_NEAR(r.params.p[Uz(k)], truth.p[Uz(k)], 0.03 * std::abs(truth.p[Uz(k)]))
        << kDynamicsParamNames[Uz(k)];
  }
  for (int j = 0; j < 3; ++j) EXPECT_LT(grav(j), 0.01 * r.holdout.range(j)) << j;
  // Inertias: biased low by the sampling artefact; within 35 % (measured -6/-12/-29 %).
  for (int k : {kBoomJ, kArmJ, kBucketJ}) {
    EXPECT_NEAR(r.params.p[Uz(k)], truth.p[Uz(k)], 0.35 * truth.p[Uz(k)])
        << kDynamicsParamNames[Uz(k)];
  }
  EXPECT_NEAR(r.params.p[kBucketFv], truth.p[kBucketFv], 0.15 * truth.p[kBucketFv]);
}

// The shipped logs' pressures are sampled from the LAST of the ten 1 ms physics substeps of each
// 10 ms control period; the valve force b (v_cmd - v) relaxes within the period, so the samples
// miss part of the inertial force. Re-simulated without noise, the TRUE parameters reproduce the
// actuation torque to 0.1 % of range with one substep per control period and only to ~3-4 %
// with the shipped ten: the floor of any rigid-body fit to the shipped logs.
TEST(IdentifySampling, TrueParametersMatchOnlyConsistentlySampledTorque) {
  const Kinematics kin(Machine());
  sim::ExcitationSpec es;
  es.seed = 202601;
  es.duration = 30.0;
  sim::ExcitationTrajectory traj;
  ASSERT_TRUE(sim::ExcitationTrajectory::Make(es, kin, &traj).ok());
  DynamicsParams truth = TrueParams();
  truth.coulomb_velocity = 0.0;
  const Dynamics dyn(truth);
  Vec3 pct[2];
  for (int run = 0; run < 2; ++run) {
    const double period = run == 0 ? 0.01 : 0.001;
    sim::MachineSimOptions mo;
    mo.angle_noise = mo.rate_noise = mo.pressure_noise = 0.0;
    mo.control_period = period;
    std::unique_ptr<sim::MachineSim> s;
    ASSERT_TRUE(sim::MachineSim::Create(Machine(), mo, &s).ok());
    ASSERT_TRUE(s->Reset(traj.At(0.0)));
    std::vector<Vec3> th, w, tau;
    const int steps = static_cast<int>(std::lround(es.duration / period));
    for (int k = 1; k <= steps; ++k) {
      s->Step(traj.At(k * period));
      th.push_back(s->theta());
      w.push_back(s->theta_dot());
      tau.push_back(s->actuation_torque());
    }
    Vec3 se = Vec3::Zero(), lo = Vec3::Constant(1e300), hi = Vec3::Constant(-1e300);
    int n = 0;
    for (std::size_t k = 1; k + 1 < th.size(); ++k) {
      const double t = static_cast<double>(k + 1) * period;
      if (t < 3.0 || t > es.duration - 3.0) continue;
      const Vec3 a = (w[k + 1] - w[k - 1]) / (2.0 * period);
      se += (dyn.InverseDynamics(th[k], w[k], a) - tau[k]).cwiseAbs2();
      lo = lo.cwiseMin(tau[k]);
      hi = hi.cwiseMax(tau[k]);
      ++n;
    }
    pct[run] = 100.0 * (se / n).cwiseSqrt().cwiseQuotient(hi - lo);
    std::printf(
        "identify: sampling: control period %.0f ms (%d substeps): TRUE parameters vs "
        "logged actuation torque, RMSE %.2f/%.2f/%.2f %% of range\n",
        1e3 * period, static_cast<int>(std::lround(period / 0.001)), pct[run](0), pct[run](1),
        pct[run](2));
  }
  EXPECT_LT(pct[1].maxCoeff(), 0.3);  // measured 0.01/0.04/0.11 %
  EXPECT_GT(pct[0](1), 2.0);          // measured 2.9/4.4/2.8 % (60 s)
}

// --- excitation logs re-simulated with consistent sampling
// ------------------------------------------

// Excitation cycles from the simulator run with one physics substep per control period (1 kHz),
// logged at 100 Hz as block means of ten readings (an anti-alias filter: the 1 kHz valve force
// chatters), with the simulator's sensor noise and the shipped log imperfections (1 ms
// time-stamp jitter, 0.5 % dropped samples).
std::vector<LogCycle> ConsistentExcitation(int cycles, double duration) {
  const Kinematics kin(Machine());
  std::vector<LogCycle> out;
  for (int c = 1; c <= cycles; ++c) {
    sim::ExcitationSpec es;
    es.seed = 777000 + static_cast<std::uint64_t>(c);
    es.duration = duration;
    sim::ExcitationTrajectory traj;
    EXPECT_TRUE(sim::ExcitationTrajectory::Make(es, kin, &traj).ok());
    sim::MachineSimOptions mo;
    mo.control_period = 0.001;
    mo.seed = es.seed;
    std::unique_ptr<sim::MachineSim> s;
    EXPECT_TRUE(sim::MachineSim::Create(Machine(), mo, &s).ok());
    LogCycle fast;
    EXPECT_TRUE(
        sim::RunExcitationCycle(*s, traj, "consistent_" + std::to_string(c), {}, &fast).ok());
    std::mt19937_64 rng(es.seed);
    std::normal_distribution<double> gauss(0.0, 0.001);
    std::uniform_real_distribution<double> u01(0.0, 1.0);
    // 100 Hz records, each the mean of ten 1 kHz readings (the logger's anti-alias filter).
    std::vector<Eigen::Index> keep;
    const auto n = static_cast<Eigen::Index>(fast.size());
    for (Eigen::Index k = 0; k + 10 <= n; k += 10) {
      if (k == 0 || k + 20 > n || u01(rng) >= 0.005) keep.push_back(k);
    }
    LogCycle slow = fast;
    const auto m = static_cast<Eigen::Index>(keep.size());
    slow.time.resize(keep.size());
    slow.swing_angle.clear();
    slow.joint_angle.resize(m, 3);
    slow.joint_velocity.resize(m, 3);
    slow.cylinder_pressure.resize(m, 6);
    slow.truth.joint_torque.resize(m, 3);
    slow.truth.external_torque.resize(0, 3);
    for (Eigen::Index i = 0; i < m; ++i) {
      const Eigen::Index k = keep[static_cast<std::size_t>(i)];
      const double t = fast.time[static_cast<std::size_t>(k)] + 0.0045;  // block centre
      slow.time[static_cast<std::size_t>(i)] =
          t + (i == 0 ? 0.0 : std::clamp(gauss(rng), -4e-3, 4e-3));
      slow.joint_angle.row(i) = fast.joint_angle.middleRows(k, 10).colwise().mean();
      slow.joint_velocity.row(i) = fast.joint_velocity.middleRows(k, 10).colwise().mean();
      slow.cylinder_pressure.row(i) = fast.cylinder_pressure.middleRows(k, 10).colwise().mean();
      slow.truth.joint_torque.row(i) = fast.truth.joint_torque.middleRows(k, 10).colwise().mean();
    }
    EXPECT_TRUE(ValidateCycle(slow, Machine()).ok());
    out.push_back(std::move(slow));
  }
  return out;
}

struct Consistent {
  Status status;
  IdentifyResult result;
};

const Consistent& ConsistentIdentification() {
  static const Consistent c = [] {
    Consistent out;
    out.status =
        IdentifyDynamics(Machine(), Named(ConsistentExcitation(3, 60.0)), {}, {}, &out.result);
    return out;
  }();
  return c;
}

TEST(IdentifyConsistent, MeetsTheTargetAndFindsTheTrueParameters) {
  const Consistent& c = ConsistentIdentification();
  ASSERT_TRUE(c.status.ok()) << c.status.ToString();
  const IdentifyResult& r = c.result;
  const DynamicsParams& truth = TrueParams();
  std::printf(
      "identify: consistent sim: condition %.3g; held-out RMSE %.0f/%.0f/%.0f N m = "
      "%.2f/%.2f/%.2f %% of range (target <= 3 %%); vs truth torque %.2f/%.2f/%.2f %%; "
      "Ceres %d iterations %s\n",
      r.condition_number, r.holdout.rmse(0), r.holdout.rmse(1), r.holdout.rmse(2),
      r.holdout.percent(0), r.holdout.percent(1), r.holdout.percent(2), r.holdout_truth.percent(0),
      r.holdout_truth.percent(1), r.holdout_truth.percent(2), r.ceres.iterations,
      r.ceres.termination.c_str());
  for (int k = 0; k < kNumDynamicsParams; ++k) {
    const std::size_t i = Uz(k);
    std::printf("identify:   %-10s %12.6g  +- %-9.3g true %12.6g (%+.1f %%)\n",
                kDynamicsParamNames[i], r.params.p[i], r.std_dev(k), truth.p[i],
                100.0 * (r.params.p[i] - truth.p[i]) / std::max(1.0, std::abs(truth.p[i])));
  }
  for (int j = 0; j < 3; ++j) EXPECT_LT(r.holdout.percent(j), 3.0) << j;
  for (int k : {kBoomMx, kArmMx, kBucketMx, kBucketMy, kBoomJ, kArmJ}) {
    EXPECT_NEAR(r.params.p[Uz(k)], truth.p[Uz(k)], 0.05 * std::abs(truth.p[Uz(k)]))
        << kDynamicsParamNames[Uz(k)];
  }
  EXPECT_NEAR(r.params.p[kBucketJ], truth.p[kBucketJ], 0.15 * truth.p[kBucketJ]);
}

// --- the observer with the identified parameters on the shipped dig logs
// ------------------------------

struct DigFigures {
  double magnitude = 0.0;  // RMS (|F_est| - |F|) during the dig / peak |F| [%]
  double direction = 0.0;  // RMS direction error while |F| > peak / 2 [deg]
  double direction_max = 0.0;
  double payload = 0.0;  // (weighed - true soil mass) / rated payload [%]
  bool weighed = false;
};

// Runs the observer (default options, pressures as logged) over one dig cycle. The dig phase is
// from the first sample with |F| > 10 % of the peak to the last one where F differs from the soil
// weight by more than 5 % of the peak; weighing after 0.5 s into the swing (pose held).
DigFigures RunObserverOnDig(const DynamicsParams& params, const LogCycle& c) {
  std::unique_ptr<MomentumObserver> obs;
  const Status st = MomentumObserver::Create(Machine(), params, MomentumObserverOptions(), &obs);
  EXPECT_TRUE(st.ok()) << st.ToString();
  DigFigures fig;
  if (!st.ok()) return fig;
  const auto n = static_cast<Eigen::Index>(c.size());
  double peak = 0.0;
  for (Eigen::Index k = 0; k < n; ++k) peak = std::max(peak, c.truth.soil_force.row(k).norm());
  Eigen::Index first = -1, last = -1;
  double swing_start = -1.0;
  for (Eigen::Index k = 0; k < n; ++k) {
    const Vec2 f = c.truth.soil_force.row(k).transpose();
    const Vec2 weight(0.0, -c.truth.bucket_soil_mass[static_cast<std::size_t>(k)] * kGravity);
    if (first < 0 && f.norm() > 0.1 * peak) first = k;
    if ((f - weight).norm() > 0.05 * peak) last = k;
    if (swing_start < 0.0 && c.swing_angle[static_cast<std::size_t>(k)] > 1e-3) {
      swing_start = c.time[static_cast<std::size_t>(k)];
    }
  }
  PayloadWeigher weigher(50, 0.05);
  double se = 0.0, sd = 0.0;
  int ne = 0, nd = 0;
  for (Eigen::Index k = 0; k < n; ++k) {
    std::array<double, 6> p{};
    for (int j = 0; j < 6; ++j) p[Uz(j)] = c.cylinder_pressure(k, j);
    const double t = c.time[static_cast<std::size_t>(k)];
    const ObserverStatus os =
        obs->Update(t, c.joint_angle.row(k).transpose(), c.joint_velocity.row(k).transpose(), p);
    EXPECT_TRUE(os == ObserverStatus::kOk || os == ObserverStatus::kStarted)
        << ObserverStatusName(os) << " at " << t;
    const Vec2 f = c.truth.soil_force.row(k).transpose();
    const Vec2 est = obs->output().f_ext.head<2>();
    if (k >= first && k <= last) {
      se += std::pow(est.norm() - f.norm(), 2);
      ++ne;
      if (f.norm() > 0.5 * peak) {
        const double d = std::abs(
            std::remainder(std::atan2(est.y(), est.x()) - std::atan2(f.y(), f.x()), 2 * kPi));
        sd += d * d;
        fig.direction_max = std::max(fig.direction_max, d * kRad2Deg);
        ++nd;
      }
    }
    if (swing_start >= 0.0 && t > swing_start + 0.5) {
      weigher.Add(obs->output(), c.joint_angle.row(k).transpose(),
                  c.joint_velocity.row(k).transpose());
    }
  }
  fig.magnitude = 100.0 * std::sqrt(se / std::max(1, ne)) / peak;
  fig.direction = std::sqrt(sd / std::max(1, nd)) * kRad2Deg;
  fig.weighed = weigher.ready();
  fig.payload =
      100.0 * (weigher.mass() - c.truth.bucket_soil_mass.back()) / Machine().bucket.rated_payload;
  return fig;
}

struct DigSummary {
  double magnitude_mean = 0.0, magnitude_max = 0.0, direction_mean = 0.0, direction_max = 0.0,
         payload_mean_abs = 0.0, payload_max_abs = 0.0;
  int cycles = 0, weighed = 0;
};

DigSummary RunObserverOnShippedDigs(const DynamicsParams& params, const char* label) {
  DigSummary s;
  for (const char* name : {"dig_flat_s1.h5", "dig_flat_s2.h5", "dig_slope20_s1.h5",
                           "dig_slope20_s2.h5", "dig_slope28_s1.h5", "dig_slope28_s2.h5"}) {
    LogFile log;
    const Status st = ReadLog(ShippedLog(name), Machine(), &log);
    EXPECT_TRUE(st.ok()) << st.ToString();
    for (const LogCycle& c : log.cycles) {
      const DigFigures f = RunObserverOnDig(params, c);
      s.magnitude_mean += f.magnitude;
      s.magnitude_max = std::max(s.magnitude_max, f.magnitude);
      s.direction_mean += f.direction;
      s.direction_max = std::max(s.direction_max, f.direction);
      if (f.weighed) {
        s.payload_mean_abs += std::abs(f.payload);
        s.payload_max_abs = std::max(s.payload_max_abs, std::abs(f.payload));
        ++s.weighed;
      }
      ++s.cycles;
    }
  }
  s.magnitude_mean /= s.cycles;
  s.direction_mean /= s.cycles;
  s.payload_mean_abs /= std::max(1, s.weighed);
  std::printf(
      "identify: observer on the %d shipped digs, %s parameters: |F| RMS error %.1f %% "
      "of peak (mean; max %.1f %%; target <= 5 %%), direction RMS %.1f deg (mean; max "
      "%.1f deg; target <= 5 deg); payload error %.2f %% of rated (mean |.|; max %.2f "
      "%%; target <= 1 %%; %d of %d cycles weighed)\n",
      s.cycles, label, s.magnitude_mean, s.magnitude_max, s.direction_mean, s.direction_max,
      s.payload_mean_abs, s.payload_max_abs, s.weighed, s.cycles);
  return s;
}

// Issue 5's observer targets on the shipped dig logs with the identified parameters (default
// observer, Tustin 3 Hz). Measured: |F| 3.9 % of peak (max 5.4), direction 3.5 deg (max 5.5),
// payload 0.48 % of rated (max 1.16); the TRUE parameters give the same force figures and
// payload 0.57 %. (Before the scripted expert stopped chasing its own cut, the simulated soil
// force chattered and the same observer measured 6.4 % / 6.1 deg; docs/soil_model.md.)
TEST(IdentifyObserver, ShippedDigLogsWithTheIdentifiedParameters) {
  const Shipped& sh = ShippedIdentification();
  ASSERT_TRUE(sh.status.ok()) << sh.status.ToString();
  const DigSummary id = RunObserverOnShippedDigs(sh.result.params, "identified");
  const DigSummary tr = RunObserverOnShippedDigs(TrueParams(), "TRUE");
  EXPECT_EQ(id.weighed, id.cycles);
  EXPECT_LT(id.magnitude_mean, tr.magnitude_mean + 1.0);
  EXPECT_LT(id.direction_mean, tr.direction_mean + 1.0);
  EXPECT_LE(id.magnitude_mean, 5.0);
  EXPECT_LE(id.direction_mean, 5.0);
  EXPECT_LT(id.payload_max_abs, 1.5);
  EXPECT_LE(id.payload_mean_abs, 1.0);
}

// A flat dig re-simulated with one substep per control period, the observer run at 1 kHz on the
// sensor readings (noise on) with the parameters identified from consistently sampled
// excitation: force magnitude and direction against the soil force the simulator applied.
class RecordingContact : public sim::BucketContactModel {
 public:
  explicit RecordingContact(sim::BucketContactModel* inner) : inner_(inner) {}
  sim::BucketWrench Update(const sim::BucketState& s, double dt) override {
    last_ = inner_->Update(s, dt);
    return last_;
  }
  sim::BucketContactModel* inner_;
  sim::BucketWrench last_;
};

TEST(IdentifyObserverConsistent, ConsistentlySampledDig) {
  const Consistent& c = ConsistentIdentification();
  ASSERT_TRUE(c.status.ok()) << c.status.ToString();
  const MachineConfig& machine = Machine();
  const sim::DatasetSpec spec = sim::DatasetSpec::Default();
  const sim::TerrainCase& tc = spec.terrains[0];
  const std::uint64_t base = spec.seed * 1000u + 1u;
  sim::TerrainSpec ts;
  ts.slope = tc.slope;
  ts.pit_depth = tc.pit_depth;
  ts.pit_center = tc.pit_center;
  ts.cut_width = machine.bucket.width;
  ts.seed = base;
  sim::Terrain terrain;
  ASSERT_TRUE(sim::Terrain::Make(ts, &terrain).ok());
  sim::SoilParams sp;
  ASSERT_TRUE(sim::SoilByName(spec.soil, &sp).ok());
  sim::SoilModel soil;
  ASSERT_TRUE(sim::SoilModel::Make(&terrain, machine.bucket, sp, tc.obstacles, &soil).ok());
  const Kinematics kin(machine);
  sim::ExpertParams ep;
  ep.seed = 1;
  sim::ExpertOperator expert(kin, ep);
  ASSERT_TRUE(expert.Begin(terrain, tc.slope, tc.pit_depth).ok());
  const double period = 0.001;
  sim::MachineSimOptions mo;
  mo.seed = base;
  mo.control_period = period;
  std::unique_ptr<sim::MachineSim> simu;
  ASSERT_TRUE(sim::MachineSim::Create(machine, mo, &simu).ok());
  ASSERT_TRUE(simu->Reset(expert.ApproachPose(), base * 10u + 1u));
  soil.Reset();
  RecordingContact rec(&soil);
  simu->SetContactModel(&rec);
  MomentumObserverOptions oo;
  oo.period = period;
  oo.max_dt = 0.005;
  std::unique_ptr<MomentumObserver> obs;
  ASSERT_TRUE(MomentumObserver::Create(machine, c.result.params, oo, &obs).ok());
  const sim::SensorReadings& r0 = simu->readings();
  ASSERT_EQ(obs->Update(r0.time, r0.theta, r0.theta_dot, r0.pressure), ObserverStatus::kStarted);
  std::vector<Vec2> est, truth;
  double felt = 0.0, dig_end = -1.0;
  PayloadWeigher weigher(500, 0.05);  // 0.5 s at 1 kHz
  for (double t = 0.0; t < 30.0; t += period) {
    const sim::ExpertCommand cmd = expert.Step(t, felt, period);
    if (cmd.done) break;
    const sim::SensorReadings& r = simu->Step(cmd.theta_target);
    ASSERT_TRUE(simu->healthy());
    felt = (soil.last().total - soil.last().weight).norm();
    ASSERT_EQ(obs->Update(r.time, r.theta, r.theta_dot, r.pressure), ObserverStatus::kOk);
    if (cmd.in_dig) {
      est.push_back(obs->output().f_ext.head<2>());
      truth.push_back(rec.last_.force);
    } else if (!est.empty()) {
      if (dig_end < 0.0) dig_end = t;
      // The swing holds the pre-swing pose: weigh from 1.5 s after the dig.
      if (t > dig_end + 1.5) weigher.Add(obs->output(), r.theta, r.theta_dot);
    }
  }
  simu->SetContactModel(nullptr);
  ASSERT_TRUE(weigher.ready());
  const double payload = 100.0 * (weigher.mass() - soil.soil_mass()) / machine.bucket.rated_payload;
  std::printf(
      "identify: payload on the consistently sampled dig: %.0f kg weighed for %.0f kg, "
      "%.2f %% of rated (target <= 1 %%)\n",
      weigher.mass(), soil.soil_mass(), payload);
  EXPECT_LT(std::abs(payload), 1.0);
  ASSERT_GT(est.size(), 1000u);
  // The soil force chatters at the physics rate; the observer is a first-order low pass of
  // bandwidth K0 by design. Compare with the applied force itself and with the applied force
  // through that same low pass (what a perfect model would estimate).
  std::vector<Vec2> lp(truth.size());
  const double k0 = oo.gain(0), pole = (1.0 - 0.5 * k0 * period) / (1.0 + 0.5 * k0 * period);
  Vec2 y = truth[0], x_prev = truth[0];
  for (std::size_t k = 0; k < truth.size(); ++k) {
    y = pole * y + (1.0 - pole) * 0.5 * (truth[k] + x_prev);
    x_prev = truth[k];
    lp[k] = y;
  }
  double figs[2][2];
  for (int ref = 0; ref < 2; ++ref) {
    const std::vector<Vec2>& f = ref == 0 ? truth : lp;
    double peak = 0.0;
    for (const Vec2& v : f) peak = std::max(peak, v.norm());
    double se = 0.0, sd = 0.0;
    int nd = 0;
    for (std::size_t k = 0; k < est.size(); ++k) {
      se += std::pow(est[k].norm() - f[k].norm(), 2);
      if (f[k].norm() > 0.5 * peak) {
        const double d = std::remainder(
            std::atan2(est[k].y(), est[k].x()) - std::atan2(f[k].y(), f[k].x()), 2 * kPi);
        sd += d * d;
        ++nd;
      }
    }
    figs[ref][0] = 100.0 * std::sqrt(se / static_cast<double>(est.size())) / peak;
    figs[ref][1] = std::sqrt(sd / std::max(1, nd)) * kRad2Deg;
  }
  std::printf(
      "identify: observer (1 kHz) on a consistently sampled flat dig, identified "
      "parameters: vs the applied soil force |F| RMS error %.1f %% of peak, direction "
      "RMS %.1f deg; vs the applied force through the observer's own 3 Hz low pass "
      "%.1f %%, %.1f deg\n",
      figs[0][0], figs[0][1], figs[1][0], figs[1][1]);
  EXPECT_LT(figs[1][0], 4.0);  // measured 1.7 %
  EXPECT_LT(figs[1][1], 4.0);  // measured 1.7 deg
}

}  // namespace
}  // namespace xcv::offline
