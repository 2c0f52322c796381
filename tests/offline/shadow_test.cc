// Tests of the planner's shadow mode over logged digs (xcv/offline/shadow.h), with the shipped
// model on the shipped logs:
//  - every dig begins where the logged tooth first reaches the planner's ground (brute force
//    over the samples), runs its 800 steps and ends done; the force the planner's observer
//    sees agrees with the simulator's truth/soil_force (MuJoCo's contact force, not the
//    observer's model) and, once the restart has decayed, with the offline observer replay
//    (xcv/offline/force_trace.h, which feeds MomentumObserver itself) sample by sample;
//  - a damaged sample inside the dig ends it at that sample with the reason the planner's
//    checks give it, and a force beyond retreat_factor x F_th retreats at the first sample
//    above it;
//  - cycles without a scan or without an entry are skipped with the reason, excitation cycles
//    listed; the report and traces are written atomically and name what they hold.
// Figures are printed (grep "shadow:").
#include "xcv/offline/shadow.h"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "xcv/json_io.h"
#include "xcv/model_file.h"
#include "xcv/offline/force_trace.h"
#include "xcv/offline/log.h"

#include "support/h5_edit.h"
#include "support/h5_read.h"
#include "support/shipped_machine.h"
#include "support/temp_dir.h"

namespace xcv::offline {
namespace {

namespace fs = std::filesystem;

const std::string kModel = XCV_SOURCE_DIR "/models/dx380lc.json";

const Model& ShippedModel() {
  static const Model model = [] {
    Model m;
    const Status st = ReadModel(kModel, &m);
    EXPECT_TRUE(st.ok()) << st.ToString();
    return m;
  }();
  return model;
}

// A planner of the shipped model, set up once.
Planner& ShippedPlanner() {
  static const std::unique_ptr<Planner> planner = [] {
    auto p = std::make_unique<Planner>();
    const Status st = p->Init(ShippedModel());
    EXPECT_TRUE(st.ok()) << st.ToString();
    return p;
  }();
  return *planner;
}

LogCycle ShippedCycle(const std::string& file, const std::string& id) {
  LogCycle c;
  const Status st = ReadLogCycle(testing::ShippedLog(file), id, ShippedModel().machine, &c);
  EXPECT_TRUE(st.ok()) << st.ToString();
  return c;
}

ShadowCycle Shadow(const LogCycle& cycle, const ShadowOptions& options = {}) {
  ShadowCycle s;
  const Status st = ShadowCycleRun(options, cycle, &ShippedPlanner(), &s);
  EXPECT_TRUE(st.ok()) << st.ToString();
  return s;
}

TEST(Shadow, ShippedDigsBeginAtTheEntryRunTheirPlanAndSeeTheTrueForce) {
  std::vector<std::string> files;
  ASSERT_TRUE(ExpandLogInputs({XCV_SOURCE_DIR "/data/logs"}, &files).ok());
  const Model& model = ShippedModel();
  const Kinematics kin(model.machine);
  int cycles = 0;
  double worst_truth = 0.0, worst_replay = 0.0, worst_path = 0.0;
  for (const std::string& path : files) {
    std::vector<LogCycleInfo> infos;
    ASSERT_TRUE(ListLogCycles(path, &infos).ok());
    for (const LogCycleInfo& info : infos) {
      if (info.kind != "dig") continue;
      LogCycle c;
      ASSERT_TRUE(ReadLogCycle(path, info.id, model.machine, &c).ok());
      const ShadowCycle s = Shadow(c);
      SCOPED_TRACE(info.id);
      ++cycles;
      ASSERT_EQ(s.begin_state, PlannerState::kDigging) << PlannerReasonName(s.begin_reason);
      EXPECT_EQ(s.end_state, PlannerState::kDone) << PlannerReasonName(s.end_reason);
      EXPECT_EQ(s.steps, model.trajectory.dmp.NominalSteps());
      EXPECT_EQ(s.end_index - s.begin_index, s.steps);
      EXPECT_TRUE(s.task_in_range);
      // The entry, by brute force on the planner's ground of this scan (the planner still holds
      // it: the bucket schedule does not carve).
      const TerrainProfile& ground = *ShippedPlanner().profile();
      int entry = -1;
      for (std::size_t k = 0; k < c.size() && entry < 0; ++k) {
        const Vec3 q = kin.Forward(c.joint_angle.row(static_cast<Eigen::Index>(k)).transpose());
        if (q.y() <= ground.Height(q.x())) entry = static_cast<int>(k);
      }
      EXPECT_EQ(s.begin_index, entry);
      EXPECT_DOUBLE_EQ(s.begin_time, c.time[static_cast<std::size_t>(entry)]);
      // MuJoCo's contact force: the observer's figure over the digs is 3.1 % of the peak.
      EXPECT_GT(s.truth_rms_percent, 0.0);
      EXPECT_LT(s.truth_rms_percent, 5.0);
      worst_truth = std::max(worst_truth, s.truth_rms_percent);
      // The offline replay with the model's observer from sample 0; the planner's restarted at
      // Begin, which has decayed (gain 2 pi 5 1/s) 1.5 s later.
      ReplayOptions ro;
      ro.observer = model.observer;
      ForceTrace trace;
      ASSERT_TRUE(ReplayObserver(model.machine, model.dynamics, ro, c, &trace).ok());
      int compared = 0;
      for (std::size_t i = 0; i < s.time.size(); ++i) {
        if (s.time[i] < s.begin_time + 1.5) continue;
        const std::size_t k = static_cast<std::size_t>(s.begin_index) + i;
        ASSERT_DOUBLE_EQ(trace.time[k], s.time[i]);
        const double d = std::abs(trace.f_xcv[k] - s.f_xcv[i]);
        worst_replay = std::max(worst_replay, d);
        EXPECT_LT(d, 1e-6) << "sample " << k;
        ++compared;
      }
      EXPECT_GT(compared, 600);
      // The traces: one row per sample from Begin to the end.
      EXPECT_EQ(s.time.size(), static_cast<std::size_t>(s.steps + 1));
      EXPECT_EQ(s.tooth_measured.rows(), s.steps + 1);
      EXPECT_EQ(s.tip_target.rows(), s.steps + 1);
      EXPECT_NEAR(s.tooth_measured(0, 0), s.tooth.x(), 1e-12);
      // The plan on this scan against the expert's dig: xcv-train's in-soil error of the demos
      // is 0.05 m, measured here 0.03-0.25 m RMS (in space).
      EXPECT_GT(s.plan_path_rms, 0.0);
      EXPECT_LT(s.plan_path_rms, 0.3);
      EXPECT_LE(s.plan_path_rms, s.plan_path_max);
      worst_path = std::max(worst_path, s.plan_path_rms);
      EXPECT_GT(s.f_peak, s.f_threshold);  // the experts press past their plateau
      EXPECT_LT(s.f_peak, model.planner.retreat_factor * s.f_threshold);
    }
  }
  EXPECT_EQ(cycles, 18);
  std::printf(
      "shadow: %d shipped digs done, force vs truth RMS <= %.2f %% of peak, vs the "
      "offline replay <= %.1e, the plan from the expert's path <= %.3f m RMS\n",
      cycles, worst_truth, worst_replay, worst_path);
}

TEST(Shadow, DistanceToPathIsTheNearestPointOfThePolyline) {
  // An L: (0, 0) -> (2, 0) -> (2, 1).
  LogMatrixX2 path(3, 2);
  path << 0.0, 0.0, 2.0, 0.0, 2.0, 1.0;
  EXPECT_DOUBLE_EQ(DistanceToPath(Vec2(1.0, 0.5), path), 0.5);   // above the first leg
  EXPECT_DOUBLE_EQ(DistanceToPath(Vec2(1.0, -0.3), path), 0.3);  // below it
  EXPECT_DOUBLE_EQ(DistanceToPath(Vec2(1.8, 0.5), path), 0.2);   // nearer the second leg
  EXPECT_DOUBLE_EQ(DistanceToPath(Vec2(-3.0, 4.0), path), 5.0);  // beyond the first end
  EXPECT_DOUBLE_EQ(DistanceToPath(Vec2(5.0, 5.0), path), 5.0);   // beyond the last end
  EXPECT_DOUBLE_EQ(DistanceToPath(Vec2(2.0, 0.5), path), 0.0);   // on it
  EXPECT_NEAR(DistanceToPath(Vec2(3.0, -1.0), path), std::sqrt(2.0), 1e-15);  // the corner
  // One point; a repeated point (a zero-length segment).
  EXPECT_DOUBLE_EQ(DistanceToPath(Vec2(3.0, 4.0), path.topRows(1)), 5.0);
  LogMatrixX2 still(2, 2);
  still << 1.0, 1.0, 1.0, 1.0;
  EXPECT_DOUBLE_EQ(DistanceToPath(Vec2(4.0, 5.0), still), 5.0);
}

// A shipped dig damaged at sample `k` by `damage`, shadowed.
template <typename Damage>
ShadowCycle DamagedAt(int k, Damage damage) {
  LogCycle c = ShippedCycle("dig_slope20_s1.h5", "slope20_s1_r1");
  damage(&c, static_cast<Eigen::Index>(k));
  return Shadow(c);
}

TEST(Shadow, ADamagedSampleEndsTheDigThereWithItsReason) {
  const ShadowCycle clean = Shadow(ShippedCycle("dig_slope20_s1.h5", "slope20_s1_r1"));
  ASSERT_EQ(clean.end_state, PlannerState::kDone);
  const int k = clean.begin_index + 300;
  struct Case {
    const char* what;
    PlannerReason reason;
    void (*damage)(LogCycle*, Eigen::Index);
  };
  const Case cases[] = {
      {"NaN pressure", PlannerReason::kNotFinite,
       [](LogCycle* c, Eigen::Index i) {
         c->cylinder_pressure(i, 3) = std::numeric_limits<double>::quiet_NaN();
       }},
      {"pressure of 1 GPa", PlannerReason::kPressureOutOfRange,
       [](LogCycle* c, Eigen::Index i) { c->cylinder_pressure(i, 0) = 1e9; }},
      {"boom gyro 50 rad/s", PlannerReason::kRateOutOfRange,
       [](LogCycle* c, Eigen::Index i) { c->joint_velocity(i, 0) = 50.0; }},
      {"bucket angle 3 rad off", PlannerReason::kAngleOutOfRange,
       [](LogCycle* c, Eigen::Index i) { c->joint_angle(i, 2) += 3.0; }},
      {"0.2 s lost", PlannerReason::kStaleInput,
       [](LogCycle* c, Eigen::Index i) {
         for (auto j = static_cast<std::size_t>(i); j < c->size(); ++j) c->time[j] += 0.2;
       }},
  };
  for (const Case& cs : cases) {
    SCOPED_TRACE(cs.what);
    const ShadowCycle s = DamagedAt(k, cs.damage);
    EXPECT_EQ(s.begin_index, clean.begin_index);
    EXPECT_EQ(s.end_state, PlannerState::kFault);
    EXPECT_EQ(s.end_reason, cs.reason) << PlannerReasonName(s.end_reason);
    EXPECT_EQ(s.end_index, k);
    EXPECT_EQ(s.steps, k - s.begin_index);
    EXPECT_EQ(s.time.size(), static_cast<std::size_t>(s.steps + 1));
  }
  // Damage before the entry is not the dig's: the ground comes from the first sample Begin
  // takes, and the dig begins and ends where the clean one does.
  ASSERT_GE(clean.begin_index, 2);
  LogCycle early = ShippedCycle("dig_slope20_s1.h5", "slope20_s1_r1");
  early.joint_angle(0, 1) = std::numeric_limits<double>::quiet_NaN();
  early.joint_velocity(1, 0) = 50.0;
  const ShadowCycle e = Shadow(early);
  EXPECT_EQ(e.begin_state, PlannerState::kDigging) << PlannerReasonName(e.begin_reason);
  EXPECT_EQ(e.begin_index, clean.begin_index);
  EXPECT_EQ(e.end_state, PlannerState::kDone);
  EXPECT_EQ(e.end_index, clean.end_index);
  EXPECT_EQ(e.f_peak, clean.f_peak);
  // The fault names the sample's values.
  const ShadowCycle s = DamagedAt(k, cases[0].damage);
  EXPECT_TRUE(std::isnan(s.end_sample.pressure[3]));
  EXPECT_EQ(s.end_sample.pressure[0], ShippedCycle("dig_slope20_s1.h5", "slope20_s1_r1")
                                          .cylinder_pressure(static_cast<Eigen::Index>(k), 0));
}

TEST(Shadow, AForceBeyondTheRetreatLevelRetreatsAtTheFirstSampleAboveIt) {
  // From sample k on, the arm's head-side pressure reads 12 MPa more: to the observer an
  // external torque on the arm, a force at the tooth that grows at its bandwidth.
  const ShadowCycle clean = Shadow(ShippedCycle("dig_flat_s1.h5", "flat_s1_r1"));
  const int k = clean.begin_index + 200;
  LogCycle c = ShippedCycle("dig_flat_s1.h5", "flat_s1_r1");
  for (Eigen::Index i = k; i < c.joint_angle.rows(); ++i) c.cylinder_pressure(i, 2) += 12e6;
  const ShadowCycle s = Shadow(c);
  ASSERT_EQ(s.end_state, PlannerState::kRetreat) << PlannerReasonName(s.end_reason);
  EXPECT_EQ(s.end_reason, PlannerReason::kForceLimit);
  EXPECT_GT(s.end_index, k);
  const double level = ShippedModel().planner.retreat_factor * s.f_threshold;
  EXPECT_GT(s.f_xcv.back(), level);
  for (std::size_t i = 0; i + 1 < s.f_xcv.size(); ++i) ASSERT_LE(s.f_xcv[i], level) << i;
  std::printf(
      "shadow: +12 MPa on the arm head from t = %.2f s: retreat at t = %.2f s, F_xcv "
      "%.2f against %.2f\n",
      c.time[static_cast<std::size_t>(k)], s.end_time, s.f_xcv.back(), level);
}

TEST(Shadow, WithoutGyrosOrAtAnotherRateItSaysWhatItRanOn) {
  const LogCycle c = ShippedCycle("dig_slope28_s1.h5", "slope28_s1_r1");
  const ShadowCycle gyro = Shadow(c);
  EXPECT_EQ(gyro.rates, RateSource::kJointVelocity);
  EXPECT_NEAR(gyro.sample_period, 0.01, 5e-4);
  EXPECT_TRUE(gyro.warning.empty()) << gyro.warning;
  // No gyros: central differences of the logged angles, as the offline replay takes them
  // (equal to it once the restart has decayed). Their noise reads as force: against the truth
  // the error is ten times the gyros' and the planner retreats (docs/shadow_mode.md).
  LogCycle no_gyro = c;
  no_gyro.joint_velocity.resize(0, 3);
  const ShadowCycle diff = Shadow(no_gyro);
  EXPECT_EQ(diff.rates, RateSource::kAngleDifferences);
  // Said in the cycle's warning (the console line), not only in the report's rates field.
  EXPECT_NE(diff.warning.find("no joint_velocity in the log: joint rates from unfiltered angle "
                              "differences"),
            std::string::npos)
      << diff.warning;
  ReplayOptions ro;
  ro.observer = ShippedModel().observer;
  ForceTrace trace;
  ASSERT_TRUE(
      ReplayObserver(ShippedModel().machine, ShippedModel().dynamics, ro, no_gyro, &trace).ok());
  ASSERT_EQ(trace.rates, RateSource::kAngleDifferences);
  int compared = 0;
  for (std::size_t i = 0; i < diff.time.size(); ++i) {
    if (diff.time[i] < diff.begin_time + 0.5) continue;
    const std::size_t k = static_cast<std::size_t>(diff.begin_index) + i;
    EXPECT_NEAR(diff.f_xcv[i], trace.f_xcv[k], 1e-5) << "sample " << k;
    ++compared;
  }
  EXPECT_GT(compared, 50);
  EXPECT_GT(diff.truth_rms_percent, 5.0 * gyro.truth_rms_percent);
  std::printf(
      "shadow: slope28_s1_r1 force vs truth %.2f %% with gyros, %.2f %% from angle "
      "differences (%s, %s after %.2f s)\n",
      gyro.truth_rms_percent, diff.truth_rms_percent, PlannerStateName(diff.end_state),
      PlannerReasonName(diff.end_reason), diff.end_time - diff.begin_time);
  // Causal differences through a 1 Hz low pass (--rate-filter 1): no retreat, the force close to
  // the gyros' (over the 18 shipped digs 3.6-5.7 % against 2.8-4.0 %, docs/shadow_mode.md).
  ShadowOptions filtered;
  filtered.rate_filter = 1.0;
  const ShadowCycle low = Shadow(c, filtered);
  EXPECT_EQ(low.rate_filter, 1.0);
  // Filtered differences are what a machine without gyros is to run: no warning then.
  const ShadowCycle low_no_gyro = Shadow(no_gyro, filtered);
  EXPECT_EQ(low_no_gyro.rates, RateSource::kAngleDifferences);
  EXPECT_TRUE(low_no_gyro.warning.empty()) << low_no_gyro.warning;
  EXPECT_EQ(low.end_state, PlannerState::kDone) << PlannerReasonName(low.end_reason);
  EXPECT_LT(low.truth_rms_percent, 2.5 * gyro.truth_rms_percent);
  std::printf("shadow: slope28_s1_r1 force vs truth %.2f %% from differences through 1 Hz\n",
              low.truth_rms_percent);
  // Every other sample: 50 Hz, so the plan (a DMP step of 10 ms per Step of 20 ms) runs at half
  // the log's pace.
  LogCycle half;
  half.id = c.id;
  half.kind = c.kind;
  half.terrain_scan = c.terrain_scan;
  const auto n = static_cast<Eigen::Index>((c.size() + 1) / 2);
  half.joint_angle.resize(n, 3);
  half.joint_velocity.resize(n, 3);
  half.cylinder_pressure.resize(n, 6);
  for (Eigen::Index i = 0; i < n; ++i) {
    half.time.push_back(c.time[static_cast<std::size_t>(2 * i)]);
    half.joint_angle.row(i) = c.joint_angle.row(2 * i);
    half.joint_velocity.row(i) = c.joint_velocity.row(2 * i);
    half.cylinder_pressure.row(i) = c.cylinder_pressure.row(2 * i);
  }
  const ShadowCycle fast = Shadow(half);
  EXPECT_NEAR(fast.sample_period, 0.02, 1e-3);
  EXPECT_NE(fast.warning.find("0.50x as fast"), std::string::npos) << fast.warning;
}

TEST(Shadow, CyclesItCannotBeginAreSkippedWithTheReason) {
  LogCycle c = ShippedCycle("dig_flat_s1.h5", "flat_s1_r1");
  LogCycle no_scan = c;
  no_scan.terrain_scan.resize(0, 3);
  ShadowCycle s = Shadow(no_scan);
  EXPECT_EQ(s.begin_index, -1);
  EXPECT_NE(s.skipped.find("no terrain_scan"), std::string::npos) << s.skipped;
  // The whole log 3 m higher than its scan: the tooth stays above the ground.
  LogCycle high = c;
  high.terrain_scan.col(1).array() -= 3.0;
  s = Shadow(high);
  EXPECT_EQ(s.begin_index, -1);
  EXPECT_NE(s.skipped.find("never reaches"), std::string::npos) << s.skipped;
  // A scan with nothing in it the task extraction can use: Begin's own fault.
  LogCycle sky = c;
  sky.terrain_scan.resize(5, 3);
  sky.terrain_scan.setConstant(40.0);
  s = Shadow(sky);
  EXPECT_EQ(s.begin_index, 0);
  EXPECT_EQ(s.begin_state, PlannerState::kFault);
  EXPECT_EQ(s.begin_reason, PlannerReason::kScanUnusable);
  EXPECT_EQ(s.steps, 0);
  // An excitation cycle is not a dig.
  LogCycle exc = c;
  exc.kind = "excitation";
  ShadowCycle out;
  EXPECT_EQ(ShadowCycleRun({}, exc, &ShippedPlanner(), &out).code(), StatusCode::kInvalidArgument);
  ShadowOptions bad;
  bad.entry_height = 2.0;
  EXPECT_EQ(ShadowCycleRun(bad, c, &ShippedPlanner(), &out).code(), StatusCode::kInvalidArgument);
}

TEST(Shadow, RunWritesTheReportAndTracesAndRefusesOutputsOverInputs) {
  const std::string dir = testing::TestTempDir("shadow_test");
  ShadowRequest req;
  req.model_path = kModel;
  req.logs = {testing::ShippedLog("dig_flat_s1.h5"), testing::ShippedLog("excitation.h5")};
  req.report = dir + "/report.json";
  req.traces = dir + "/traces.h5";
  ShadowResult res;
  ASSERT_TRUE(RunShadow(req, &res).ok());
  EXPECT_EQ(res.cycles.size(), 3u);
  EXPECT_EQ(res.done, 3);
  EXPECT_FALSE(res.skipped.empty());
  std::string text;
  Json report;
  ASSERT_TRUE(ReadTextFile(req.report, &text).ok());
  ASSERT_TRUE(ParseJson(text, req.report, &report).ok());
  EXPECT_EQ(report.at("format"), kShadowReportFormat);
  EXPECT_EQ(report.at("cycles").size(), 3u);
  EXPECT_EQ(report.at("cycles")[0].at("name"), "dig_flat_s1.h5:flat_s1_r1");
  EXPECT_EQ(report.at("cycles")[0].at("end").at("state"), "done");
  EXPECT_EQ(report.at("summary").at("done"), 3);
  // The units are stated (they were implicit: the terminal prints the slope in degrees); the
  // slope is the planner's task in radians, the force in 1e5 N as the planner's F_th.
  const Json& units = report.at("units");
  EXPECT_EQ(units.at("slope"), "rad");
  EXPECT_EQ(units.at("threshold, peak, retreat_level"), "|F| / 1e5 N");
  EXPECT_EQ(report.at("cycles")[0].at("begin").at("slope").get<double>(), res.cycles[0].task.slope);
  EXPECT_EQ(report.at("cycles")[0].at("force").at("threshold").get<double>(),
            res.cycles[0].f_threshold);
  // The traces, read back with the raw HDF5 API: the format, one group per cycle, and the
  // first cycle's samples as the run holds them.
  {
    testing::H5Id f(H5Fopen(req.traces.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose);
    ASSERT_GE(f.id, 0) << req.traces;
    EXPECT_EQ(testing::RawStringAttr(f.id, "format"), "xcv-shadow-traces");
    for (std::size_t i = 0; i < res.cycles.size(); ++i) {
      char group[32];
      std::snprintf(group, sizeof group, "cycles/%03zu", i);
      EXPECT_GT(H5Lexists(f.id, group, H5P_DEFAULT), 0) << group;
    }
    const ShadowCycle& c0 = res.cycles[0];
    const std::size_t n = c0.time.size();
    const auto read = [&](const std::string& name, std::size_t cols) {
      const std::string path = "cycles/000/" + name;
      const std::vector<hsize_t> dims = testing::RawDims(f.id, path.c_str());
      const std::vector<hsize_t> want = cols == 1 ? std::vector<hsize_t>{n}
                                                  : std::vector<hsize_t>{n, cols};
      EXPECT_EQ(dims, want) << name;
      return testing::RawValues<double>(f.id, path.c_str(), H5T_NATIVE_DOUBLE, n * cols);
    };
    ASSERT_GT(c0.time.size(), 100u);
    const std::vector<double> time = read("time", 1);
    const std::vector<double> f_xcv = read("f_xcv", 1);
    const std::vector<double> tip = read("tip_target", 2);  // row-major [n, 2]
    EXPECT_EQ(time, c0.time);
    EXPECT_EQ(f_xcv, c0.f_xcv);
    for (std::size_t k = 0; k < c0.time.size(); k += 50) {
      EXPECT_EQ(tip[2 * k], c0.tip_target(static_cast<Eigen::Index>(k), 0)) << k;
      EXPECT_EQ(tip[2 * k + 1], c0.tip_target(static_cast<Eigen::Index>(k), 1)) << k;
    }
    // The report's peak is the traces' largest force while digging (the step that ended the
    // dig not counted).
    double peak = 0.0;
    for (std::size_t k = 0; k < f_xcv.size(); ++k) {
      if (time[k] >= c0.begin_time && time[k] < c0.end_time) peak = std::max(peak, f_xcv[k]);
    }
    EXPECT_NEAR(peak, c0.f_peak, 1e-12);
  }
  // An output that names an input: refused before any work, nothing written.
  ShadowRequest over = req;
  over.report = dir + "/new.json";
  over.traces = testing::ShippedLog("dig_flat_s1.h5");
  const Status st = RunShadow(over, nullptr);
  EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(st.message().find("--traces"), std::string::npos) << st.message();
  EXPECT_FALSE(fs::exists(over.report));
  // Only excitation: nothing to shadow.
  over = req;
  over.logs = {testing::ShippedLog("excitation.h5")};
  over.report = dir + "/none.json";
  over.traces.clear();
  EXPECT_EQ(RunShadow(over, nullptr).code(), StatusCode::kNotFound);
  EXPECT_FALSE(fs::exists(over.report));
  // A log whose name is not UTF-8 (Latin-1 "dig_\xe9t.h5"): the report names it with U+FFFD
  // (its JSON dump threw, and the tool aborted).
  const std::string latin1 = dir + "/dig_\xe9t.h5";
  fs::copy_file(testing::ShippedLog("dig_flat_s1.h5"), latin1,
                fs::copy_options::overwrite_existing);
  over = req;
  over.logs = {latin1};
  over.report = dir + "/latin1.json";
  over.traces.clear();
  const Status named = RunShadow(over, nullptr);
  ASSERT_TRUE(named.ok()) << named.ToString();
  ASSERT_TRUE(ReadTextFile(over.report, &text).ok());
  EXPECT_NE(text.find("dig_\xef\xbf\xbdt.h5:flat_s1_r1"), std::string::npos);
}

}  // namespace
}  // namespace xcv::offline
