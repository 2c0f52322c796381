// xcv-train's pipeline (xcv/offline/train.h): the building blocks against analytic answers and
// the runtime DMP, the whole pipeline on the shipped data set against issue 4's accuracy
// targets, determinism, and bad input.
#include "xcv/offline/train.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <unistd.h>

#include "xcv/dmp.h"
#include "xcv/json_io.h"
#include "xcv/kinematics.h"
#include "xcv/model_file.h"
#include "xcv/offline/log.h"
#include "xcv/sim/expert.h"
#include "xcv/types.h"

#include "support/h5_edit.h"
#include "support/h5_read.h"
#include "support/shipped_machine.h"
#include "support/temp_dir.h"

namespace xcv::offline {
namespace {

namespace fs = std::filesystem;
using PathMatrix = Eigen::Matrix<double, Eigen::Dynamic, 2>;

const char* kMachine = XCV_SOURCE_DIR "/data/machine_dx380lc.json";
const char* kLogs = XCV_SOURCE_DIR "/data/logs";

const MachineConfig& Machine() { return testing::ShippedMachine(); }

// A fresh, empty subdirectory `name` of the binary's temporary directory.
fs::path TempDir(const std::string& name) {
  const fs::path d = fs::path(testing::TestTempDir("train_test")) / name;
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

// A smooth dig-like path in N + 1 samples: from y0 at rest, down and along, up to the end.
PathMatrix SyntheticPath(int n, const Vec2& y0, const Vec2& end) {
  PathMatrix p(n + 1, 2);
  for (int k = 0; k <= n; ++k) {
    const double u = static_cast<double>(k) / n;
    const double ease = u * u * u * (10.0 - 15.0 * u + 6.0 * u * u);  // rest at both ends
    const Vec2 line = y0 + ease * (end - y0);
    p.row(k) = (line + Vec2(0.0, -1.2 * std::sin(kPi * ease))).transpose();
  }
  return p;
}

TEST(TrainBlocks, WarpKeepsTheSoilPartAndEndsAtTheGoal) {
  const PathMatrix p = SyntheticPath(800, Vec2(8.5, 0.0), Vec2(5.0, 2.7));
  const Vec2 goal(4.6, 2.4);
  const PathMatrix w = WarpToGoal(p, 600, goal);
  for (int k = 0; k <= 600; ++k) EXPECT_EQ((w.row(k) - p.row(k)).norm(), 0.0) << k;
  EXPECT_NEAR((w.row(800).transpose() - goal).norm(), 0.0, 1e-12);
  // Smooth hand-over: the offset's second difference stays of the order |shift| / (200 steps)^2
  // times the quintic's peak curvature (5.77), far from a kink.
  const double shift = (goal - p.row(800).transpose()).norm();
  for (int k = 599; k < 800; ++k) {
    const Eigen::RowVector2d o0 = w.row(k - 1) - p.row(k - 1), o1 = w.row(k) - p.row(k),
                             o2 = w.row(k + 1) - p.row(k + 1);
    EXPECT_LT((o2 - 2.0 * o1 + o0).norm(), 6.0 * shift / (200.0 * 200.0)) << k;
  }
}

TEST(TrainBlocks, StartAtRestZeroesTheInitialVelocityAndBoundsTheDeviation) {
  const double dt = 0.01, tb = 0.5;
  PathMatrix p(801, 2);
  const Vec2 v0(-0.4, -0.6);  // entering the soil at 0.72 m/s
  for (int k = 0; k <= 800; ++k) p.row(k) = (Vec2(8.0, 0.0) + v0 * (k * dt)).transpose();
  const PathMatrix r = StartAtRest(p, dt, tb);
  EXPECT_EQ((r.row(0) - p.row(0)).norm(), 0.0);
  const double v_start = (r.row(1) - r.row(0)).norm() / dt;
  EXPECT_LT(v_start, 0.07 * v0.norm());  // 3 dt / T_b of v0 for the discrete first step
  double max_dev = 0.0;
  for (int k = 0; k <= 800; ++k) {
    const double dev = (r.row(k) - p.row(k)).norm();
    max_dev = std::max(max_dev, dev);
    if (k * dt >= tb) {
      EXPECT_EQ(dev, 0.0) << k;
    }
  }
  EXPECT_LE(max_dev, 0.1055 * v0.norm() * tb);  // max of t (1 - t/T_b)^3 is 27/256 T_b
  EXPECT_GT(max_dev, 0.09 * v0.norm() * tb);
}

// The targets are defined so that the runtime DMP, fed h(s) at its mid-step phases (here by
// interpolation of the targets), reproduces the path it was computed from.
TEST(TrainBlocks, RuntimeDmpReproducesThePathFromItsShapingTargets) {
  DmpParams p;  // tau 8 s, dt 0.01 s: 800 steps
  const Vec2 y0(8.6, 0.3), goal(4.8, 2.5);
  const PathMatrix path = SyntheticPath(800, y0, goal);
  MlpTrainingData data;
  ASSERT_TRUE(AppendShapingTargets(path, goal, p, TaskParams{0.3, 0.5}, 7, &data).ok());
  ASSERT_EQ(data.inputs.rows(), 801);
  EXPECT_EQ(data.groups.back(), 7);
  const double scale = (goal - y0).norm();
  for (int k = 0; k <= 800; k += 100) {
    const double s = std::exp(-p.alpha_s * k * p.dt / p.tau);
    EXPECT_NEAR(data.inputs(k, 0), s, 1e-15);
    EXPECT_NEAR(data.weights(k), scale * scale * s * s, 1e-12);
    EXPECT_EQ(data.inputs(k, 1), 0.3);
  }
  Dmp2 dmp;
  ASSERT_EQ(dmp.Reset(p, y0, goal), DmpStatus::kOk);
  double sum = 0.0, worst = 0.0;
  for (int k = 0; k < 800; ++k) {
    // h at the mid-step phase: the targets are samples at s_k, interpolate in log s (= time).
    const double s_mid = dmp.NextMidPhase();
    const double kk = -std::log(s_mid) * p.tau / (p.alpha_s * p.dt);
    const int i = std::min(static_cast<int>(kk), 799);
    const double u = kk - i;
    const Vec2 h = ((1.0 - u) * data.targets.row(i) + u * data.targets.row(i + 1)).transpose();
    ASSERT_EQ(dmp.Step(h, Vec2::Zero()), DmpStatus::kOk);
    const double e = (dmp.position() - path.row(k + 1).transpose()).norm();
    sum += e * e;
    worst = std::max(worst, e);
  }
  EXPECT_LT(std::sqrt(sum / 800.0), 0.005);
  EXPECT_LT(worst, 0.01);
}

TEST(TrainBlocks, ShapingTargetsRejectABadPath) {
  DmpParams p;
  MlpTrainingData data;
  const PathMatrix short_path = PathMatrix::Zero(10, 2);
  EXPECT_FALSE(AppendShapingTargets(short_path, Vec2(1, 1), p, {}, 0, &data).ok());
  const PathMatrix path = SyntheticPath(800, Vec2(1, 1), Vec2(2, 2));
  EXPECT_FALSE(AppendShapingTargets(path, Vec2(1, 1), p, {}, 0, &data).ok());  // start on goal
}

TEST(TrainOptions, ValidationNamesTheField) {
  std::string why;
  TrainOptions o;
  EXPECT_TRUE(o.IsValid(&why)) << why;
  o.cutoff = 80.0;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("cutoff"), std::string::npos);
  // A tiny cut-off passed and overflowed the filter's pad length into an int (undefined).
  for (double tiny : {1e-7, 1e-300, 0.5 * kMinFilterCutoff}) {
    o.cutoff = tiny;
    EXPECT_FALSE(o.IsValid(&why)) << tiny;
    EXPECT_EQ(why, "cutoff: must be in [0.01, sample_rate / 2) Hz");
  }
  o.cutoff = kMinFilterCutoff;
  EXPECT_TRUE(o.IsValid(&why)) << why;
  o = TrainOptions{};
  o.trainer.batch_size = 0;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("trainer."), std::string::npos) << why;
  o = TrainOptions{};
  o.task.ground_z_min = 0.1;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("task"), std::string::npos) << why;
  for (const int knots : {1, -1, 65}) {
    o = TrainOptions{};
    o.bucket_knots = knots;
    EXPECT_FALSE(o.IsValid(&why)) << knots;
    EXPECT_NE(why.find("bucket_knots"), std::string::npos) << why;
  }
  o.bucket_knots = 0;  // no schedule: the planner uses the Sec. III-C rule
  EXPECT_TRUE(o.IsValid(&why)) << why;
  for (const double margin : {-0.01, 10.01, 1e300, std::nan("")}) {
    o = TrainOptions{};
    o.goal_margin = margin;
    EXPECT_FALSE(o.IsValid(&why)) << margin;
    EXPECT_EQ(why, "goal_margin: must be in [0, 10] m");
  }
  for (const double height : {-1.01, 1.01, 1e300, std::nan("")}) {
    o = TrainOptions{};
    o.entry_height = height;
    EXPECT_FALSE(o.IsValid(&why)) << height;
    EXPECT_EQ(why, "entry_height: must be in [-1, 1] m");
  }
  for (const double area : {0.05, 11.0, std::nan("")}) {
    o = TrainOptions{};
    o.min_cut_area = area;
    EXPECT_FALSE(o.IsValid(&why)) << area;
    EXPECT_NE(why.find("min_cut_area"), std::string::npos) << why;
  }
  for (const double area : {-1.0, 0.0, 1.2}) {
    o.min_cut_area = area;
    EXPECT_TRUE(o.IsValid(&why)) << why;
  }
  // A negative coupling gain would turn the modulation around; the field is named once.
  o = TrainOptions{};
  o.dmp.c1 = -60.0;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_EQ(why, "dmp.c1: must be in [0, 1000]");
  // A grid that does not fit the memory (xcv-identify --rate 1e9 aborted with bad_alloc).
  for (const double rate : {1e9, kMaxResampleRate * 1.01, std::nan("")}) {
    o = TrainOptions{};
    o.sample_rate = rate;
    EXPECT_FALSE(o.IsValid(&why)) << rate;
    EXPECT_EQ(why.rfind("sample_rate:", 0), 0u) << why;
  }
  o.sample_rate = kMaxResampleRate;
  EXPECT_TRUE(o.IsValid(&why)) << why;
}

// --- the whole pipeline on the shipped data set

class ShippedTraining : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    outcome_ = new TrainOutcome;
    status_ = new Status(TrainTrajectoryModel({kLogs}, Machine(), TrainOptions{}, {}, outcome_));
  }
  static void TearDownTestSuite() {
    delete outcome_;
    delete status_;
  }
  static TrainOutcome* outcome_;
  static Status* status_;
};
TrainOutcome* ShippedTraining::outcome_ = nullptr;
Status* ShippedTraining::status_ = nullptr;

TEST_F(ShippedTraining, UsesEveryDigCycleAndHoldsOutOnePerTerrain) {
  ASSERT_TRUE(status_->ok()) << status_->ToString();
  const TrainOutcome& o = *outcome_;
  EXPECT_EQ(o.demos.size(), 18u);
  EXPECT_TRUE(o.skipped.empty());
  EXPECT_EQ(o.train.cycles, 12);
  EXPECT_EQ(o.validation.cycles, 3);
  EXPECT_EQ(o.held_out.cycles, 3);
  std::map<std::string, int> held_out_per_terrain, per_terrain;
  for (const Demo& d : o.demos) {
    ++per_terrain[d.terrain];
    if (d.role == DemoRole::kHeldOut) ++held_out_per_terrain[d.terrain];
  }
  EXPECT_EQ(per_terrain, (std::map<std::string, int>{{"flat", 6}, {"slope20", 6}, {"slope28", 6}}));
  EXPECT_EQ(held_out_per_terrain,
            (std::map<std::string, int>{{"flat", 1}, {"slope20", 1}, {"slope28", 1}}));
  for (const Demo& d : o.demos) {
    // Segments: the expert's dig is 8 s +- scatter and starts a few tenths in (approach).
    EXPECT_GT(d.t_swing - d.t_entry, 6.5) << d.name;
    EXPECT_LT(d.t_swing - d.t_entry, 9.0) << d.name;
    EXPECT_GT(d.t_entry, 0.0) << d.name;
    EXPECT_EQ(d.tip.rows(), 801);
    // Task parameters: the terrain label's slope, a trench at least as deep as the first pit.
    const double label = d.terrain == "flat" ? 0.0 : d.terrain == "slope20" ? 20.38 : 28.30;
    EXPECT_NEAR(d.task.slope * 180.0 / kPi, label, 2.5) << d.name;
    EXPECT_GT(d.task.depth, 0.2) << d.name;
    EXPECT_LT(d.task.depth, 1.4) << d.name;
    if (d.role == DemoRole::kHeldOut) {
      EXPECT_FALSE(d.outside_range) << d.name;
    }
  }
  // The goal lies in its box (that it solves eq. 9 is tested against brute force in
  // common_goal_test).
  const CommonGoalBounds& b = o.goal_bounds;
  EXPECT_GE(o.goal.goal.x(), b.x_lo);
  EXPECT_LE(o.goal.goal.x(), b.x_hi);
  EXPECT_GE(o.goal.goal.y(), b.y_lo);
  EXPECT_LE(o.goal.goal.y(), b.y_hi);
}

// Issue 4's accuracy targets. Measured (Release, this data set, seed 1): train 0.093 m, held
// out 0.156 m, start 0.087 m (held out) / 0.113 m (train).
TEST_F(ShippedTraining, ReproducesTheExpertsWithinTheIssueTargets) {
  ASSERT_TRUE(status_->ok()) << status_->ToString();
  const TrainOutcome& o = *outcome_;
  EXPECT_LE(o.held_out.mean_rms_tip_error, 0.20);
  EXPECT_LE(o.held_out.mean_start_error, 0.15);
  EXPECT_LE(o.train.mean_start_error, 0.15);
  // Issue target: <= 0.10 m; 0.093 m measured (early stopping on the moving average of the
  // weights, docs/training.md).
  EXPECT_LE(o.train.mean_rms_tip_error, 0.10);
  // The network learnt something: 15x below the loss of its initial weights.
  EXPECT_LT(o.network.best_train_loss, o.network.initial_train_loss / 15.0);
  // The figures, re-derived here from each demo's re-planned path (which ModelFileRoundTrips-
  // AndReplansTheSame checks against the model) and its normalised expert path (DemosAreThe-
  // LoggedDigPhases checks against the logs): RMS tooth distance over the 801 samples, mean
  // over the role.
  const auto recomputed = [&o](DemoRole role, double* tip, double* start) {
    int n = 0;
    *tip = *start = 0.0;
    for (const Demo& d : o.demos) {
      if (d.role != role) continue;
      ++n;
      *tip += std::sqrt((d.reproduced - d.tip).rowwise().squaredNorm().mean());
      *start += (o.trajectory.start_model.Predict(d.task) - d.tip.row(0).transpose()).norm();
    }
    *tip /= n;
    *start /= n;
  };
  double tip = 0.0, start = 0.0;
  recomputed(DemoRole::kTrain, &tip, &start);
  EXPECT_NEAR(tip, o.train.mean_rms_tip_error, 1e-12);
  EXPECT_NEAR(start, o.train.mean_start_error, 1e-12);
  recomputed(DemoRole::kHeldOut, &tip, &start);
  EXPECT_NEAR(tip, o.held_out.mean_rms_tip_error, 1e-12);
  EXPECT_NEAR(start, o.held_out.mean_start_error, 1e-12);
}

// The demos the accuracy figures are measured against are the logged digs: each demo's dig
// phase, segmented and normalised by the trainer, against the log re-read here and taken
// apart by brute force (the swing's start as the first raw sample 0.005 rad off the first
// swing angle; the entry as the first raw sample whose tooth, by forward kinematics of the
// logged angles, is at or below the demo's profile; the path as those raw teeth linearly
// interpolated at 801 evenly spaced times between entry and swing). The trainer smooths the
// angles (3 Hz, forward and backward) and finds the entry on the smoothed path, so entry and
// path agree to a few samples and centimetres, not exactly.
TEST_F(ShippedTraining, DemosAreTheLoggedDigPhases) {
  ASSERT_TRUE(status_->ok()) << status_->ToString();
  const Kinematics kin(Machine());
  double worst_rms = 0.0, worst_max = 0.0, worst_entry = 0.0;
  for (const Demo& d : outcome_->demos) {
    const std::string file = d.name.substr(0, d.name.find(':'));
    LogCycle c;
    ASSERT_TRUE(ReadLogCycle(std::string(kLogs) + "/" + file, d.cycle_id, Machine(), &c).ok())
        << d.name;
    const std::size_t n = c.time.size();
    double t_swing = -1.0;
    for (std::size_t i = 0; i < n && t_swing < 0.0; ++i) {
      if (std::abs(c.swing_angle[i] - c.swing_angle[0]) > 0.005) t_swing = c.time[i];
    }
    EXPECT_EQ(d.t_swing, t_swing) << d.name;
    const auto profile = [&](double x) {  // linear, held at the ends
      const std::vector<double>& px = d.profile_x;
      const std::vector<double>& py = d.profile_y;
      if (x <= px.front()) return py.front();
      if (x >= px.back()) return py.back();
      const auto hi = std::upper_bound(px.begin(), px.end(), x) - px.begin();
      const auto lo = static_cast<std::size_t>(hi - 1);
      const double w = (x - px[lo]) / (px[lo + 1] - px[lo]);
      return (1.0 - w) * py[lo] + w * py[lo + 1];
    };
    const auto tooth_at = [&](double t) {  // raw angles, linearly interpolated
      const auto hi = static_cast<std::size_t>(std::upper_bound(c.time.begin(), c.time.end(), t) -
                                               c.time.begin());
      const std::size_t i = std::clamp<std::size_t>(hi, 1, n - 1);
      const double w = (t - c.time[i - 1]) / (c.time[i] - c.time[i - 1]);
      const Vec3 theta =
          (1.0 - w) * c.joint_angle.row(static_cast<Eigen::Index>(i - 1)).transpose() +
          w * c.joint_angle.row(static_cast<Eigen::Index>(i)).transpose();
      return Vec2(kin.Forward(theta).head<2>());
    };
    double t_entry = -1.0;
    for (std::size_t i = 0; i < n && c.time[i] < t_swing && t_entry < 0.0; ++i) {
      const Vec2 p = tooth_at(c.time[i]);
      if (p.y() <= profile(p.x())) t_entry = c.time[i];
    }
    ASSERT_GE(t_entry, c.time.front()) << d.name << ": no entry";
    worst_entry = std::max(worst_entry, std::abs(d.t_entry - t_entry));
    ASSERT_EQ(d.tip.rows(), 801) << d.name;
    double sum = 0.0, max = 0.0;
    for (int k = 0; k <= 800; ++k) {
      const double t = d.t_entry + k * (d.t_swing - d.t_entry) / 800.0;
      const double e = (Vec2(d.tip.row(k).transpose()) - tooth_at(t)).norm();
      sum += e * e;
      max = std::max(max, e);
    }
    worst_rms = std::max(worst_rms, std::sqrt(sum / 801.0));
    worst_max = std::max(worst_max, max);
  }
  std::printf("demos against the logs: entry within %.3f s, path RMS %.4f m, max %.4f m\n",
              worst_entry, worst_rms, worst_max);
  // Measured: entry within 0.087 s (the smoothed tooth crosses the profile up to 9 samples
  // from the raw one where it grazes it), path RMS 6.2 mm, max 24 mm; a path 20 ms late gives
  // RMS 27 mm, max 67 mm.
  EXPECT_LE(worst_entry, 0.1);
  EXPECT_LE(worst_rms, 0.01);
  EXPECT_LE(worst_max, 0.03);
}

// The bucket schedule recovers the scripted expert's lever (xcv/sim/expert.h, ExpertParams: phi
// - th2 from bucket_open at the start to bucket_dig_end at 75 % and bucket_curled at the end of
// its dig) from the logged joint angles: within the machine's lag of its targets. Measured:
// -0.600 / -1.654 (u = 0.7) / -2.488 rad for T = (20 deg, 0.7 m); RMS against the demos
// 0.004-0.034 rad.
TEST_F(ShippedTraining, BucketScheduleRecoversTheExpertsLever) {
  ASSERT_TRUE(status_->ok()) << status_->ToString();
  const TrainOutcome& o = *outcome_;
  const BucketSchedule& b = o.trajectory.bucket_schedule;
  ASSERT_EQ(b.knots, TrainOptions{}.bucket_knots);
  const sim::ExpertParams expert;
  for (const TaskParams t : {TaskParams{0.0, 0.4}, TaskParams{0.35, 0.7}, TaskParams{0.49, 1.0}}) {
    EXPECT_NEAR(b.Predict(0.0, t), expert.bucket_open, 0.05);
    EXPECT_NEAR(b.Predict(1.0, t), expert.bucket_curled, 0.08);
    // The dig phase starts a few tenths of a second after the expert's u = 0 (the tooth reaches
    // the surface), so the expert's u = 0.75 lies near 0.72-0.74 of the normalised dig.
    EXPECT_NEAR(b.Predict(0.73, t), expert.bucket_dig_end, 0.1);
    // The expert only ever curls: the schedule does not open the bucket again.
    for (int k = 1; k < b.knots; ++k) {
      const double u0 = (k - 1.0) / (b.knots - 1), u1 = k / (b.knots - 1.0);
      EXPECT_LE(b.Predict(u1, t), b.Predict(u0, t) + 0.02) << k;
    }
  }
  for (const Demo& d : o.demos) {
    EXPECT_EQ(d.bucket.size(), d.tip.rows());
    EXPECT_LT(d.rms_bucket_error, 0.05) << d.name;
  }
  EXPECT_GT(o.held_out.mean_rms_bucket_error, 0.0);
}

// The experts' cuts (their tooth paths on their own scans' profiles), recomputed here from the
// demo's profile samples (linear, ends held) with the trapezoid rule: every expert filled a
// bucket (1.9 m^3 over a 1.55 m cut width: 1.23 m^2 of section), none cut twice that; the model's
// planner.min_cut_area is their median.
TEST_F(ShippedTraining, TheMinimumCutIsTheExpertsMedianCut) {
  ASSERT_TRUE(status_->ok()) << status_->ToString();
  const TrainOutcome& o = *outcome_;
  auto height = [](const Demo& d, double x) {
    const std::vector<double>& xs = d.profile_x;
    const std::vector<double>& ys = d.profile_y;
    if (x <= xs.front()) return ys.front();
    if (x >= xs.back()) return ys.back();
    const auto i = static_cast<std::size_t>(std::upper_bound(xs.begin(), xs.end(), x) -
                                            xs.begin());
    const double t = (x - xs[i - 1]) / (xs[i] - xs[i - 1]);
    return ys[i - 1] + t * (ys[i] - ys[i - 1]);
  };
  std::vector<double> fitted;
  for (const Demo& d : o.demos) {
    double area = 0.0;
    for (Eigen::Index k = 1; k < d.tip.rows(); ++k) {
      const double d0 = std::max(0.0, height(d, d.tip(k - 1, 0)) - d.tip(k - 1, 1));
      const double d1 = std::max(0.0, height(d, d.tip(k, 0)) - d.tip(k, 1));
      area += 0.5 * (d0 + d1) * std::abs(d.tip(k, 0) - d.tip(k - 1, 0));
    }
    EXPECT_NEAR(d.cut_area, area, 0.01 * area) << d.name;  // the planner's 2 cm grid
    EXPECT_GT(d.cut_area, 1.0) << d.name;
    EXPECT_LT(d.cut_area, 2.5) << d.name;
    EXPECT_GT(d.planned_cut_area, 0.0) << d.name;
    if (d.role != DemoRole::kHeldOut) fitted.push_back(d.cut_area);
  }
  std::sort(fitted.begin(), fitted.end());
  const std::size_t n = fitted.size();
  const double median = n % 2 == 1 ? fitted[n / 2] : 0.5 * (fitted[n / 2 - 1] + fitted[n / 2]);
  EXPECT_EQ(o.expert_cut_area, median);
  EXPECT_EQ(o.min_cut_area, median);  // TrainOptions::min_cut_area < 0: the experts'
  Model model;
  ASSERT_TRUE(ModelFromOutcome(o, Machine(), "test", &model).ok());
  EXPECT_EQ(model.planner.min_cut_area, median);
}

TEST_F(ShippedTraining, ModelFileRoundTripsAndReplansTheSame) {
  ASSERT_TRUE(status_->ok()) << status_->ToString();
  Model model;
  ASSERT_TRUE(ModelFromOutcome(*outcome_, Machine(), "test", &model).ok());
  const fs::path dir = TempDir("model");
  const std::string path = (dir / "m.json").string();
  ASSERT_TRUE(WriteModel(path, model).ok());
  Model back;
  ASSERT_TRUE(ReadModel(path, &back).ok());
  // The model carries the task-extraction settings training used (the planner's extractor
  // uses them): here TrainOptions' defaults; other settings are carried as they are.
  EXPECT_EQ(DigTaskNumbers(outcome_->dig_task), DigTaskNumbers(TrainOptions{}.task));
  EXPECT_EQ(DigTaskNumbers(back.dig_task), DigTaskNumbers(outcome_->dig_task));
  TrainOutcome banded = *outcome_;
  banded.dig_task.trench_half_width = 0.5;
  banded.dig_task.extractor.min_bins = 16;
  Model banded_model;
  ASSERT_TRUE(ModelFromOutcome(banded, Machine(), "test", &banded_model).ok());
  EXPECT_EQ(DigTaskNumbers(banded_model.dig_task), DigTaskNumbers(banded.dig_task));
  // The observer: the library default unless the threshold came from force traces, whose
  // observer (the one the threshold was learnt with) the model then runs.
  EXPECT_EQ(banded_model.observer.discretisation, MomentumObserverOptions{}.discretisation);
  EXPECT_EQ(banded_model.observer.gain, MomentumObserverOptions{}.gain);
  TrainOutcome traced = *outcome_;
  traced.observer = MomentumObserverOptions{};
  traced.observer->discretisation = ObserverDiscretisation::kPeriodMean;
  traced.observer->gain = Vec3::Constant(2.0 * kPi * 5.0);
  traced.observer->period = traced.trajectory.dmp.dt;
  Model traced_model;
  ASSERT_TRUE(ModelFromOutcome(traced, Machine(), "test", &traced_model).ok());
  EXPECT_EQ(traced_model.observer.discretisation, ObserverDiscretisation::kPeriodMean);
  EXPECT_EQ(traced_model.observer.gain, traced.observer->gain);
  auto a = std::make_unique<NominalPlan>();
  const Demo& d = outcome_->demos.front();
  ASSERT_EQ(back.trajectory.Rollout(d.task, d.tip.row(0).transpose(), a.get()), DmpStatus::kOk);
  for (int k = 0; k <= a->steps; k += 50) {
    EXPECT_NEAR((a->position[static_cast<std::size_t>(k)] - d.reproduced.row(k).transpose()).norm(),
                0.0, 1e-9)
        << k;
  }
}

TEST(TrainRun, SameSeedSameModelAndNothingWrittenOnFailure) {
  const fs::path dir = TempDir("run");
  TrainRequest req;
  req.logs = {std::string(kLogs) + "/dig_flat_s1.h5", std::string(kLogs) + "/dig_slope20_s1.h5",
              std::string(kLogs) + "/dig_slope28_s1.h5"};
  req.machine_path = kMachine;
  req.options.trainer.max_epochs = 60;
  req.model_out = (dir / "a.json").string();
  req.report_out = (dir / "a_report.json").string();
  req.training_set_out = (dir / "a.h5").string();
  req.created = "2026-01-01T00:00:00Z";
  TrainOutcome first, second;
  ASSERT_TRUE(RunTrain(req, &first).ok());
  EXPECT_EQ(first.held_out.cycles, 3);
  ASSERT_TRUE(TrainTrajectoryModel(req.logs, Machine(), req.options, {}, &second).ok());
  EXPECT_EQ(first.network.best_train_loss, second.network.best_train_loss);
  EXPECT_TRUE(first.trajectory.mlp.w1 == second.trajectory.mlp.w1);
  EXPECT_EQ(first.trajectory.goal, second.trajectory.goal);
  Json report;
  std::string text;
  ASSERT_TRUE(ReadTextFile(req.report_out, &text).ok());
  ASSERT_TRUE(ParseJson(text, req.report_out, &report).ok());
  EXPECT_EQ(report["format"], "xcv-train-report");
  EXPECT_EQ(report["demos"].size(), 9u);
  // The report's figures are the run's, each under its own name (a figure written under
  // another's key, or another role's, would pass the shape checks).
  for (const auto& [role, e] : {std::pair<const char*, const RoleErrors*>{"train", &first.train},
                                {"validation", &first.validation},
                                {"held_out", &first.held_out}}) {
    const Json& r = report["errors"][role];
    EXPECT_EQ(r["cycles"].get<int>(), e->cycles) << role;
    EXPECT_EQ(r["mean_rms_tip_error_m"].get<double>(), e->mean_rms_tip_error) << role;
    EXPECT_EQ(r["max_rms_tip_error_m"].get<double>(), e->max_rms_tip_error) << role;
    EXPECT_EQ(r["mean_start_error_m"].get<double>(), e->mean_start_error) << role;
    EXPECT_EQ(r["max_start_error_m"].get<double>(), e->max_start_error) << role;
  }
  for (std::size_t i = 0; i < first.demos.size(); ++i) {
    const Json& r = report["demos"][i];
    const Demo& d = first.demos[i];
    EXPECT_EQ(r["cycle"].get<std::string>(), d.name);
    EXPECT_EQ(r["role"].get<std::string>(), DemoRoleName(d.role));
    EXPECT_EQ(r["rms_tip_error_m"].get<double>(), d.rms_tip_error) << d.name;
    EXPECT_EQ(r["start_error_m"].get<double>(), d.start_error) << d.name;
    EXPECT_EQ(r["t_entry_s"].get<double>(), d.t_entry) << d.name;
    EXPECT_EQ(r["t_swing_s"].get<double>(), d.t_swing) << d.name;
    EXPECT_EQ(r["depth_m"].get<double>(), d.task.depth) << d.name;
  }
  EXPECT_EQ(report["goal"]["position"][0].get<double>(), first.trajectory.goal.x());
  EXPECT_EQ(report["goal"]["position"][1].get<double>(), first.trajectory.goal.y());
  EXPECT_EQ(report["network"]["best_train_loss"].get<double>(), first.network.best_train_loss);
  // The training set, read back with the raw HDF5 API: format, the goal, and the first demo's
  // name and tooth path as the run holds them.
  {
    testing::H5Id f(H5Fopen(req.training_set_out.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose);
    ASSERT_GE(f.id, 0) << req.training_set_out;
    EXPECT_EQ(testing::RawStringAttr(f.id, "format"), "xcv-training-set");
    EXPECT_EQ(testing::RawDims(f.id, "goal"), (std::vector<hsize_t>{1, 2}));
    const std::vector<double> goal = testing::RawValues<double>(f.id, "goal", H5T_NATIVE_DOUBLE, 2);
    EXPECT_EQ(goal[0], first.trajectory.goal.x());
    EXPECT_EQ(goal[1], first.trajectory.goal.y());
    ASSERT_FALSE(first.demos.empty());
    const Demo& d = first.demos[0];
    testing::H5Id g(H5Gopen2(f.id, "demos/000", H5P_DEFAULT), H5Gclose);
    ASSERT_GE(g.id, 0);
    EXPECT_EQ(testing::RawStringAttr(g.id, "cycle"), d.name);
    const auto n = static_cast<std::size_t>(d.tip.rows());
    EXPECT_EQ(testing::RawDims(g.id, "tip"), (std::vector<hsize_t>{n, 2}));
    const std::vector<double> tip =
        testing::RawValues<double>(g.id, "tip", H5T_NATIVE_DOUBLE, 2 * n);
    for (std::size_t k = 0; k < n; k += 100) {  // row-major [n, 2]
      EXPECT_EQ(tip[2 * k], d.tip(static_cast<Eigen::Index>(k), 0)) << k;
      EXPECT_EQ(tip[2 * k + 1], d.tip(static_cast<Eigen::Index>(k), 1)) << k;
    }
  }

  // A failing run (no dig cycles: only the excitation log) leaves the model in place.
  std::string before;
  ASSERT_TRUE(ReadTextFile(req.model_out, &before).ok());
  TrainRequest bad = req;
  bad.logs = {std::string(kLogs) + "/excitation.h5"};
  bad.report_out = (dir / "b_report.json").string();
  const Status st = RunTrain(bad, nullptr);
  EXPECT_FALSE(st.ok());
  EXPECT_NE(st.message().find("fewer than 2 demos"), std::string::npos) << st.message();
  std::string after;
  ASSERT_TRUE(ReadTextFile(req.model_out, &after).ok());
  EXPECT_EQ(before, after);
  EXPECT_FALSE(fs::exists(bad.report_out));
  for (const auto& e : fs::directory_iterator(dir)) {
    EXPECT_EQ(e.path().string().find(".tmp."), std::string::npos) << e.path();
  }

  // The three outputs are replaced together: a run whose model cannot be written (its
  // temporary's name taken by a directory once the outputs were checked, as a full disk would
  // fail it) leaves the previous training set and report too, and no temporary.
  std::string set_before, report_before;
  ASSERT_TRUE(ReadTextFile(req.training_set_out, &set_before, 1 << 30).ok());
  ASSERT_TRUE(ReadTextFile(req.report_out, &report_before).ok());
  const fs::path blocked = req.model_out + ".tmp." + std::to_string(::getpid());
  TrainRequest other = req;
  other.options.trainer.max_epochs = 30;  // a different network, report and model
  int messages = 0;
  other.callbacks.message = [&](const std::string&) {  // the first comes after the checks
    if (messages++ == 0) fs::create_directory(blocked);
  };
  const Status blocked_st = RunTrain(other, nullptr);
  fs::remove(blocked);
  EXPECT_GT(messages, 3);
  EXPECT_EQ(blocked_st.code(), StatusCode::kIoError) << blocked_st.ToString();
  std::string set_after, report_after;
  ASSERT_TRUE(ReadTextFile(req.model_out, &after).ok());
  ASSERT_TRUE(ReadTextFile(req.training_set_out, &set_after, 1 << 30).ok());
  ASSERT_TRUE(ReadTextFile(req.report_out, &report_after).ok());
  EXPECT_TRUE(before == after);  // (no dump of three files on failure)
  EXPECT_TRUE(set_before == set_after);
  EXPECT_TRUE(report_before == report_after);
  for (const auto& e : fs::directory_iterator(dir)) {
    EXPECT_EQ(e.path().string().find(".tmp."), std::string::npos) << e.path();
  }
  // The same request with the same --created: the same model, byte for byte.
  TrainRequest again = req;
  again.model_out = (dir / "again.json").string();
  again.report_out.clear();
  again.training_set_out.clear();
  ASSERT_TRUE(RunTrain(again, nullptr).ok());
  std::string again_text;
  ASSERT_TRUE(ReadTextFile(again.model_out, &again_text).ok());
  EXPECT_TRUE(again_text == before);
  EXPECT_NE(before.find("\"created\": \"2026-01-01T00:00:00Z\""), std::string::npos);
  // Unblocked, the same run writes all three.
  other.callbacks.message = nullptr;
  ASSERT_TRUE(RunTrain(other, nullptr).ok());
  ASSERT_TRUE(ReadTextFile(req.report_out, &report_after).ok());
  EXPECT_TRUE(report_before != report_after);
  ASSERT_TRUE(ReadTextFile(req.model_out, &after).ok());
  EXPECT_TRUE(before != after);
}

// An output that cannot be written (a report path below a regular file) fails the run before
// any log is read or anything trained: no message at all, the error names the path, and the
// model is not written.
TEST(TrainRun, AnUnwritableOutputFailsBeforeTheWork) {
  const fs::path dir = TempDir("unwritable");
  TrainRequest req;
  req.logs = {kLogs};
  req.machine_path = kMachine;
  req.model_out = (dir / "model.json").string();
  req.report_out = std::string(kMachine) + "/report.json";
  std::vector<std::string> messages;
  req.callbacks.message = [&messages](const std::string& m) { messages.push_back(m); };
  const Status st = RunTrain(req, nullptr);
  EXPECT_EQ(st.code(), StatusCode::kIoError) << st.ToString();
  EXPECT_NE(st.message().find(req.report_out), std::string::npos) << st.message();
  EXPECT_TRUE(messages.empty()) << messages.front();
  EXPECT_FALSE(fs::exists(req.model_out));
}

// An output that names an input (a log, also one found in a log directory; the machine config;
// the force traces) or another output is refused before anything is read: no message, the
// error names the option and the file, and the inputs are left as they were.
TEST(TrainRun, AnOutputNamingAnInputIsRefusedBeforeTheWork) {
  const fs::path dir = TempDir("overwrite");
  fs::create_directories(dir / "logs");
  const std::string log = (dir / "logs" / "dig_flat_s1.h5").string();
  const std::string machine = (dir / "machine.json").string();
  const std::string forces = (dir / "forces.h5").string();
  fs::copy_file(std::string(kLogs) + "/dig_flat_s1.h5", log);
  fs::copy_file(kMachine, machine);
  std::ofstream(forces) << "not read";
  const auto bytes = [](const std::string& path) {
    std::string text;
    EXPECT_TRUE(ReadTextFile(path, &text).ok()) << path;
    return text;
  };
  const std::string log_bytes = bytes(log), machine_bytes = bytes(machine);
  TrainRequest base;
  base.logs = {(dir / "logs").string()};
  base.machine_path = machine;
  base.force_traces = forces;
  base.model_out = (dir / "model.json").string();
  base.report_out = (dir / "report.json").string();
  base.training_set_out = (dir / "training_set.h5").string();
  const std::string log_alias = (dir / "logs" / ".." / "logs" / "dig_flat_s1.h5").string();
  struct Case {
    std::string TrainRequest::*field;
    std::string path, message;
  };
  const Case cases[] = {
      {&TrainRequest::model_out, log_alias, "-o: " + log_alias + " is an input (logs)"},
      {&TrainRequest::report_out, log, "--report: " + log + " is an input (logs)"},
      {&TrainRequest::training_set_out, log, "--training-set: " + log + " is an input (logs)"},
      {&TrainRequest::model_out, machine, "-o: " + machine + " is an input (--machine)"},
      {&TrainRequest::training_set_out, forces,
       "--training-set: " + forces + " is an input (--forces)"},
      {&TrainRequest::report_out, base.model_out,
       "--report: " + base.model_out + " is the same file as -o"},
      {&TrainRequest::training_set_out, base.report_out,
       "--training-set: " + base.report_out + " is the same file as --report"},
  };
  for (const Case& c : cases) {
    TrainRequest req = base;
    req.*c.field = c.path;
    std::vector<std::string> messages;
    req.callbacks.message = [&messages](const std::string& m) { messages.push_back(m); };
    const Status st = RunTrain(req, nullptr);
    EXPECT_EQ(st.code(), StatusCode::kInvalidArgument) << st.ToString();
    EXPECT_EQ(st.message(), c.message);
    EXPECT_TRUE(messages.empty()) << messages.front();
  }
  EXPECT_EQ(bytes(log), log_bytes);
  EXPECT_EQ(bytes(machine), machine_bytes);
  EXPECT_EQ(bytes(forces), "not read");
  for (const std::string& out : {base.model_out, base.report_out, base.training_set_out}) {
    EXPECT_FALSE(fs::exists(out)) << out;
  }
}

// Writes a copy of one shipped log with its cycles changed by `edit`.
std::string EditedLog(const fs::path& dir, const std::string& name,
                      const std::function<void(LogCycle*)>& edit) {
  LogFile log;
  EXPECT_TRUE(ReadLog(std::string(kLogs) + "/dig_slope20_s1.h5", Machine(), &log).ok());
  for (LogCycle& c : log.cycles) edit(&c);
  const std::string path = (dir / name).string();
  EXPECT_TRUE(WriteLog(path, log).ok());
  return path;
}

TEST(TrainBadInput, UnusableCyclesAreSkippedWithTheirReason) {
  const fs::path dir = TempDir("bad");
  const std::string no_swing = EditedLog(dir, "no_swing.h5", [](LogCycle* c) {
    if (c->id == "slope20_s1_r1") std::fill(c->swing_angle.begin(), c->swing_angle.end(), 0.0);
  });
  const std::string sparse = EditedLog(dir, "sparse.h5", [](LogCycle* c) {
    if (c->id == "slope20_s1_r2") {
      c->terrain_scan.conservativeResize(20, 3);
      c->terrain_scan_ring.resize(20);
    }
  });
  const std::string high = EditedLog(dir, "high.h5", [](LogCycle* c) {
    // The tooth never reaches the scanned surface: lift the scan 5 m.
    if (c->id == "slope20_s1_r3") c->terrain_scan.col(1).array() -= 5.0;
  });
  const std::string frozen = EditedLog(dir, "frozen.h5", [](LogCycle* c) {
    // Every sample at the pose of sample 300 (in the soil): the tooth never moves, the swing
    // still starts. It was trained on, with exit 0 (a review's finding, session 16).
    if (c->id != "slope20_s1_r2") return;
    for (Eigen::Index i = 0; i < c->joint_angle.rows(); ++i) {
      c->joint_angle.row(i) = c->joint_angle.row(300);
    }
    c->joint_velocity.setZero();
  });
  TrainOptions o;
  o.trainer.max_epochs = 5;
  TrainOutcome out;
  const Status st = TrainTrajectoryModel({no_swing, sparse, high, frozen}, Machine(), o, {}, &out);
  ASSERT_TRUE(st.ok()) << st.ToString();
  ASSERT_EQ(out.skipped.size(), 4u);
  auto reason = [&out](const std::string& id) {
    for (const SkippedCycle& s : out.skipped) {
      if (s.name.find(id) != std::string::npos) return s.reason;
    }
    return std::string("<not skipped>");
  };
  EXPECT_NE(reason("no_swing.h5:slope20_s1_r1").find("no dig phase"), std::string::npos)
      << reason("no_swing.h5:slope20_s1_r1");
  EXPECT_NE(reason("sparse.h5:slope20_s1_r2").find("terrain_scan"), std::string::npos)
      << reason("sparse.h5:slope20_s1_r2");
  EXPECT_NE(reason("high.h5:slope20_s1_r3").find("never reaches the scanned surface"),
            std::string::npos)
      << reason("high.h5:slope20_s1_r3");
  EXPECT_NE(reason("frozen.h5:slope20_s1_r2").find("the tooth moves 0.000 m in the dig phase"),
            std::string::npos)
      << reason("frozen.h5:slope20_s1_r2");
}

// Time stamps relative to a trigger, negative before it: the same demos, their times shifted.
// The swing's start at a negative time read as "no swing" (the CLI audit of session 22: every
// cycle skipped, "no dig phase").
TEST(TrainBadInput, NegativeTimeStampsAreTimes) {
  const fs::path dir = TempDir("negative_time");
  const std::string shifted = EditedLog(dir, "shifted.h5", [](LogCycle* c) {
    for (double& t : c->time) t -= 20.0;
  });
  TrainOptions o;
  o.trainer.max_epochs = 2;
  TrainOutcome before, after;
  ASSERT_TRUE(
      TrainTrajectoryModel({std::string(kLogs) + "/dig_slope20_s1.h5"}, Machine(), o, {}, &before)
          .ok());
  const Status st = TrainTrajectoryModel({shifted}, Machine(), o, {}, &after);
  ASSERT_TRUE(st.ok()) << st.ToString();
  EXPECT_TRUE(after.skipped.empty()) << after.skipped.front().reason;
  ASSERT_EQ(after.demos.size(), before.demos.size());
  for (std::size_t i = 0; i < after.demos.size(); ++i) {
    const Demo& a = after.demos[i];
    const Demo& b = before.demos[i];
    EXPECT_LT(a.t_swing, 0.0) << a.name;  // the case: every swing starts before the trigger
    EXPECT_NEAR(a.t_swing, b.t_swing - 20.0, 1e-9) << a.name;
    EXPECT_NEAR(a.t_entry, b.t_entry - 20.0, 1e-9) << a.name;
    EXPECT_LT((a.tip - b.tip).cwiseAbs().maxCoeff(), 1e-9) << a.name;
  }
}

// --holdout / --validation names that name no usable dig cycle, and a validation cycle that is
// held out, are errors naming the option (xcv-train turned the holdout off, or validated on
// nothing, and exited 0).
TEST(TrainBadInput, HoldoutAndValidationMustNameUsableCycles) {
  const std::vector<std::string> flat = {std::string(kLogs) + "/dig_flat_s1.h5"};
  const auto fails = [](const std::vector<std::string>& logs, const TrainOptions& o,
                        std::initializer_list<std::string> parts) {
    TrainOutcome out;
    const Status st = TrainTrajectoryModel(logs, Machine(), o, {}, &out);
    EXPECT_EQ(st.code(), StatusCode::kInvalidArgument) << st.ToString();
    for (const std::string& part : parts) {
      EXPECT_NE(st.message().find(part), std::string::npos) << part << " in " << st.message();
    }
  };
  TrainOptions o;
  o.trainer.max_epochs = 5;
  o.held_out = {"nosuch"};
  fails(flat, o, {"--holdout: ", "\"nosuch\""});
  o.held_out = {"flat_s1_r1"};
  o.validation = {"dig_flat_s1.h5:nosuch"};
  fails(flat, o, {"--validation: ", "\"dig_flat_s1.h5:nosuch\""});
  o.validation = {"dig_flat_s1.h5:flat_s1_r1"};
  fails(flat, o, {"--validation: ", "dig_flat_s1.h5:flat_s1_r1 is held out (--holdout)"});
  // The default holdout holds one of the three out.
  o.held_out.clear();
  o.validation = {"flat_s1_r1", "flat_s1_r2", "flat_s1_r3"};
  fails(flat, o, {"--validation: ", "is held out (by default"});
  // A cycle that was read but skipped.
  const fs::path dir = TempDir("names");
  const std::string no_swing = EditedLog(dir, "no_swing.h5", [](LogCycle* c) {
    if (c->id == "slope20_s1_r1") std::fill(c->swing_angle.begin(), c->swing_angle.end(), 0.0);
  });
  o = TrainOptions{};
  o.trainer.max_epochs = 5;
  o.held_out = {"no_swing.h5:slope20_s1_r1"};
  fails({no_swing}, o, {"--holdout: ", "is a skipped cycle (no dig phase"});
  // Names that do name cycles train, with the roles asked for.
  o.held_out = {"flat_s1_r1"};
  o.validation = {"dig_flat_s1.h5:flat_s1_r3"};
  TrainOutcome out;
  const Status st = TrainTrajectoryModel(flat, Machine(), o, {}, &out);
  ASSERT_TRUE(st.ok()) << st.ToString();
  ASSERT_EQ(out.demos.size(), 3u);
  EXPECT_EQ(out.demos[0].role, DemoRole::kHeldOut);
  EXPECT_EQ(out.demos[1].role, DemoRole::kTrain);
  EXPECT_EQ(out.demos[2].role, DemoRole::kValidation);
}

// A goal box out of the front's reach (40-60 m) trained a model whose plans ended there, and
// xcv-model check passed it; the goal must be reachable at some bucket angle (Kinematics).
TEST(TrainBadInput, AGoalOutOfReachIsRefused) {
  TrainOptions o;
  o.trainer.max_epochs = 5;
  o.goal_bounds = {40.0, 60.0, 40.0, 60.0};
  TrainOutcome out;
  const Status st =
      TrainTrajectoryModel({std::string(kLogs) + "/dig_flat_s1.h5"}, Machine(), o, {}, &out);
  EXPECT_EQ(st.code(), StatusCode::kInvalidArgument) << st.ToString();
  for (const char* part : {"common goal (",
                           " m: the front reaches it at no bucket angle within "
                           "its joint limits (goal box x [40, 60], y [40, 60] m)"}) {
    EXPECT_NE(st.message().find(part), std::string::npos) << st.message();
  }
  // The goal box of the experts' end points (the default) is reached.
  o.goal_bounds = CommonGoalBounds{};
  EXPECT_TRUE(
      TrainTrajectoryModel({std::string(kLogs) + "/dig_flat_s1.h5"}, Machine(), o, {}, &out).ok());
}

TEST(TrainBadInput, WrongFilesAndMachinesAreNamed) {
  const fs::path dir = TempDir("wrong");
  const std::string json = (dir / "not_a_log.h5").string();
  std::ofstream(json) << "{}";
  TrainOutcome out;
  Status st = TrainTrajectoryModel({json}, Machine(), TrainOptions{}, {}, &out);
  EXPECT_FALSE(st.ok());
  EXPECT_NE(st.message().find("not_a_log.h5"), std::string::npos) << st.message();
  st = TrainTrajectoryModel({(dir / "missing").string()}, Machine(), TrainOptions{}, {}, &out);
  EXPECT_EQ(st.code(), StatusCode::kNotFound);
  MachineConfig other = Machine();
  other.name = "another machine";
  st = TrainTrajectoryModel({std::string(kLogs) + "/dig_flat_s1.h5"}, other, TrainOptions{}, {},
                            &out);
  EXPECT_FALSE(st.ok());
  EXPECT_NE(st.message().find("another machine"), std::string::npos) << st.message();
}

}  // namespace
}  // namespace xcv::offline

namespace xcv::offline {
namespace {

// A trapezoid force (ramp up, plateau at `level`, ramp down) over [t0, t1] with a spike outside
// it, as an observer trace of the cycle `id` of log `log`.
ForceTrace Trapezoid(const std::string& log, const std::string& id, double t0, double t1,
                     double level) {
  ForceTrace t;
  t.log = "/some/dir/" + log;
  t.cycle_id = id;
  for (int i = 0; i <= 1200; ++i) {
    const double time = 0.01 * i;
    double f = 0.0;
    if (time >= t0 && time <= t1) {
      const double u = (time - t0) / (t1 - t0);
      f = level * std::min({1.0, u / 0.3, (1.0 - u) / 0.2});
    }
    if (time > t1 + 1.0 && time < t1 + 1.2) f = 5.0 * level;  // the swing: not the dig
    t.time.push_back(time);
    t.f_xcv.push_back(f / kForceScale);
  }
  return t;
}

TEST(ForceThreshold, PlateauAndAffineFitRecoverAKnownLevel) {
  TrainOutcome o;
  std::vector<ForceTrace> traces;
  const double a = 1.4e5, b = -0.9e5, c = 0.2e5;  // F = a + b slope + c depth
  int i = 0;
  for (double slope : {0.0, 0.2, 0.35, 0.5}) {
    for (double depth : {0.3, 0.7}) {
      Demo d;
      d.name = "log" + std::to_string(i) + ".h5:c";
      d.task = TaskParams{slope, depth};
      d.t_entry = 0.4;
      d.t_swing = 8.2;
      d.role = i == 3 ? DemoRole::kHeldOut : DemoRole::kTrain;
      // The held-out demo's plateau is off the plane: it must not enter the fit.
      const double level = a + b * slope + c * depth + (i == 3 ? 3.0e4 : 0.0);
      traces.push_back(Trapezoid("log" + std::to_string(i) + ".h5", "c", 0.4, 8.2, level));
      o.demos.push_back(d);
      ++i;
    }
  }
  ASSERT_TRUE(FitForceThreshold(traces, "test", 0.7, &o).ok());
  for (const Demo& d : o.demos) {
    ASSERT_TRUE(d.has_force) << d.name;
    const double level =
        a + b * d.task.slope + c * d.task.depth + (d.role == DemoRole::kHeldOut ? 3.0e4 : 0.0);
    EXPECT_NEAR(d.force_plateau, level, 1e-6 * level) << d.name;
    EXPECT_NEAR(d.force_peak, level, 1e-6 * level) << d.name;  // the spike is outside the dig
  }
  const ForceThresholdModel& th = o.trajectory.force_threshold;
  EXPECT_NEAR(th.coefficients(0), a, 1.0);
  EXPECT_NEAR(th.coefficients(1), b, 5.0);
  EXPECT_NEAR(th.coefficients(2), c, 5.0);
  EXPECT_LT(o.force_threshold_rms, 1.0);
  EXPECT_NE(o.force_threshold_source.find("test"), std::string::npos);
}

TEST(ForceThreshold, NoMatchingTraceIsNamed) {
  TrainOutcome o;
  Demo d;
  d.name = "dig.h5:c1";
  d.t_swing = 8.0;
  o.demos.push_back(d);
  const std::vector<ForceTrace> traces = {Trapezoid("other.h5", "c1", 0.4, 8.0, 1e5)};
  const Status st = FitForceThreshold(traces, "forces.h5", 0.7, &o);
  EXPECT_EQ(st.code(), StatusCode::kNotFound);
  EXPECT_NE(st.message().find("dig.h5:c1"), std::string::npos) << st.message();
  EXPECT_NE(st.message().find("other.h5:c1"), std::string::npos) << st.message();
}

// Traces that do not belong to the logs trained on are refused, not fitted around: a train
// demo without a trace (the threshold was fitted on the others without a word: its slope
// coefficient moved from 2325 to 216 N/rad when the shipped traces lost one cycle), and a trace
// of another version of the log (log_sha256 not the log's).
TEST(ForceThreshold, TracesOfOtherLogsAreRefused) {
  TrainOutcome o;
  for (const char* id : {"c1", "c2", "c3"}) {
    Demo d;
    d.name = std::string("dig.h5:") + id;
    d.log_sha256 = std::string(64, 'a');
    d.t_swing = 8.0;
    o.demos.push_back(d);
  }
  o.demos[2].role = DemoRole::kHeldOut;
  std::vector<ForceTrace> traces;
  for (const char* id : {"c1", "c2", "c3"}) {
    traces.push_back(Trapezoid("dig.h5", id, 0.4, 8.0, 1e5));
    traces.back().log_sha256 = std::string(64, 'a');
  }
  ASSERT_TRUE(FitForceThreshold(traces, "forces.h5", 0.7, &o).ok());
  // Without the held-out demo's trace: still fitted (it is not fitted on).
  ASSERT_TRUE(FitForceThreshold({traces[0], traces[1]}, "forces.h5", 0.7, &o).ok());
  Status st = FitForceThreshold({traces[0], traces[2]}, "forces.h5", 0.7, &o);
  EXPECT_EQ(st.code(), StatusCode::kNotFound);
  EXPECT_NE(st.message().find("no force trace of the train / validation demos dig.h5:c2"),
            std::string::npos)
      << st.message();
  traces[1].log_sha256 = std::string(64, 'b');
  st = FitForceThreshold(traces, "forces.h5", 0.7, &o);
  EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(st.message().find("forces.h5: cycle dig.h5:c2: log_sha256 bbbbbbbbbbbb... is not the "
                              "log's (aaaaaaaaaaaa...)"),
            std::string::npos)
      << st.message();
  // A fitted demo whose trace has no force in its dig is named too (it was skipped silently).
  traces[1].log_sha256 = std::string(64, 'a');
  for (double& f : traces[1].f_xcv) f = 0.0;
  st = FitForceThreshold(traces, "forces.h5", 0.7, &o);
  EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(st.message().find("no force plateau in the dig of the train / validation demos "
                              "dig.h5:c2"),
            std::string::npos)
      << st.message();
}

// Two logs of one file name in two directories (two demos "dig.h5:c1") each take their own
// trace, by content: the lookup by name kept one trace for both.
TEST(ForceThreshold, LogsOfOneNameTakeTheirOwnTraces) {
  TrainOutcome o;
  std::vector<ForceTrace> traces;
  for (int i = 0; i < 2; ++i) {
    Demo d;
    d.name = "dig.h5:c1";
    d.cycle_id = "c1";
    d.log_sha256 = std::string(64, i == 0 ? 'a' : 'b');
    d.t_swing = 8.0;
    o.demos.push_back(d);
    traces.push_back(
        Trapezoid("dir" + std::to_string(i) + "/dig.h5", "c1", 0.4, 8.0, i == 0 ? 1e5 : 2e5));
    traces.back().log_sha256 = d.log_sha256;
  }
  const Status st = FitForceThreshold(traces, "forces.h5", 0.7, &o);
  ASSERT_TRUE(st.ok()) << st.ToString();
  EXPECT_NEAR(o.demos[0].force_plateau, 1e5, 1e3);
  EXPECT_NEAR(o.demos[1].force_plateau, 2e5, 2e3);
}

// Traces without any positive force in the dig (the reader now refuses negative f_xcv; traces
// in memory can still hold them) have no plateau: not fitted, no crash (it read top[0] of an
// empty vector: xcv-train --forces with negated traces died on SIGSEGV).
TEST(ForceThreshold, ATraceWithoutPositiveForceIsNotFitted) {
  TrainOutcome o;
  Demo d;
  d.name = "dig.h5:c1";
  d.t_entry = 0.0;
  d.t_swing = 8.0;
  o.demos.push_back(d);
  ForceTrace t = Trapezoid("dig.h5", "c1", 0.4, 8.0, 1e5);
  for (double& f : t.f_xcv) f = -std::abs(f) - 1.0;
  const Status st = FitForceThreshold({t}, "forces.h5", 0.7, &o);
  EXPECT_FALSE(st.ok());
  EXPECT_FALSE(o.demos[0].has_force);
}

}  // namespace
}  // namespace xcv::offline
