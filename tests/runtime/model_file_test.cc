// The model file: round trip, and one test per kind of bad input (each must be rejected with a
// status that names the problem, never abort).
#include "xcv/model_file.h"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <iterator>
#include <limits>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <unistd.h>

#include "xcv/planner.h"
#include "xcv/sha256.h"
#include "xcv/types.h"

namespace xcv {
namespace {

namespace fs = std::filesystem;

Model MakeModel() {
  Model m;
  Status st =
      LoadMachineConfig(std::string(XCV_SOURCE_DIR) + "/data/machine_dx380lc.json", &m.machine);
  EXPECT_TRUE(st.ok()) << st.ToString();
  std::string text;
  EXPECT_TRUE(ReadTextFile(std::string(XCV_TEST_DATA_DIR) + "/mlp_golden_tanh.json", &text).ok());
  Json golden;
  EXPECT_TRUE(ParseJson(text, "golden", &golden).ok());
  st = ParseMlp(golden["mlp"], "mlp", &m.trajectory.mlp);
  EXPECT_TRUE(st.ok()) << st.ToString();
  // The golden network's outputs are large (tens); scale them down to a plausible shaping.
  m.trajectory.mlp.output_std *= 0.05;
  m.trajectory.goal = Vec2(5.0, 2.5);
  m.trajectory.goal_radius = 4.2;
  m.trajectory.task_range = TaskRange{0.0, 0.5, 0.5, 1.5};
  m.trajectory.start_model.coefficients << 8.8, 1.0, 0.2, 0.0, 2.5, -1.0;
  m.trajectory.force_threshold.coefficients << 1.5e5, -1.2e5, 2.0e4;
  m.trajectory.force_threshold.min = 6.0e4;
  m.dynamics =
      DynamicsParamsFromPriors(m.machine, Vec3(2000.0, 1500.0, 800.0), Vec3(1500.0, 1000.0, 500.0));
  m.planner.retreat_factor = 2.5;
  m.provenance = Provenance{"model_file_test", "0", "2026-01-01T00:00:00Z", "test", ""};
  st = ComputeTestVectors(&m, 3);
  EXPECT_TRUE(st.ok()) << st.ToString();
  return m;
}

// Re-signs a modified payload, so that a test reaches the checks behind the digest.
std::string Resign(Json file) {
  file["digest"]["value"] = Sha256Hex(DumpJson(file["payload"]));
  return DumpJson(file, 1);
}

Json AsJson(const std::string& text) {
  Json j;
  EXPECT_TRUE(ParseJson(text, "t", &j).ok());
  return j;
}

void ExpectRejected(const std::string& text, StatusCode code, const std::string& fragment) {
  Model m;
  const Status st = ParseModel(text, "model.json", &m);
  EXPECT_EQ(st.code(), code) << st.ToString();
  EXPECT_NE(st.message().find(fragment), std::string::npos) << st.ToString();
  EXPECT_EQ(st.message().rfind("model.json: ", 0), 0u) << "names the file: " << st.message();
}

class ModelFileTest : public ::testing::Test {
 protected:
  void SetUp() override {
    model_ = MakeModel();
    text_ = SerializeModel(model_);
  }
  Model model_;
  std::string text_;
};

TEST_F(ModelFileTest, RoundTripReproducesTheModel) {
  Model back;
  const Status st = ParseModel(text_, "model.json", &back);
  ASSERT_TRUE(st.ok()) << st.ToString();
  EXPECT_EQ(back.trajectory.mlp.w2, model_.trajectory.mlp.w2);
  EXPECT_EQ(back.trajectory.goal, model_.trajectory.goal);
  EXPECT_EQ(back.trajectory.start_model.coefficients, model_.trajectory.start_model.coefficients);
  EXPECT_EQ(back.machine.name, model_.machine.name);
  EXPECT_EQ(back.mlp_vectors.size(), 27u);
  EXPECT_EQ(back.rollout_vector.positions.size(), 9u);  // steps 0, 100, ..., 800
  EXPECT_EQ(back.force_threshold_vectors.size(), 11u);  // 3 x 3 grid + 2 outside
  EXPECT_EQ(back.observer_vector.size(), 8u);
  EXPECT_EQ(back.trajectory.force_threshold.coefficients,
            model_.trajectory.force_threshold.coefficients);
  EXPECT_EQ(back.trajectory.force_threshold.min, 6.0e4);
  EXPECT_EQ(back.dynamics.p, model_.dynamics.p);
  EXPECT_EQ(back.dynamics.provenance.method, "mass priors");
  EXPECT_EQ(back.observer.gain, model_.observer.gain);
  EXPECT_EQ(back.observer.max_pressure, model_.observer.max_pressure);
  EXPECT_EQ(back.planner.retreat_factor, 2.5);
  EXPECT_TRUE(back.planner.modulation);
  EXPECT_EQ(back.planner.max_sensor_age, 0.05);
  EXPECT_EQ(SerializeModel(back), text_);
  EXPECT_EQ(ModelPayloadDigest(back), AsJson(text_)["digest"]["value"].get<std::string>());
  EXPECT_TRUE(VerifyModel(back).ok());
}

TEST_F(ModelFileTest, TestVectorsCoverEverySection) {
  // The observer vector starts the observer and then sees real external-force estimates.
  const auto& obs = model_.observer_vector;
  EXPECT_EQ(obs[0].f_ext, Vec3::Zero());
  EXPECT_GT(obs.back().f_ext.head<2>().norm(), 1e3);
  for (std::size_t i = 1; i < obs.size(); ++i) EXPECT_GT(obs[i].time, obs[i - 1].time);
  // The two force-threshold points outside the range: one hits the floor, one does not.
  const auto& f = model_.force_threshold_vectors;
  const ForceThresholdTestVector& low = f[f.size() - 2];
  const ForceThresholdTestVector& high = f[f.size() - 1];
  // Against the affine law written out from the fixture's coefficients (1.5e5, -1.2e5, 2e4) and
  // floor 6e4, not against Predict, which computed the vectors.
  const auto by_hand = [](const TaskParams& t) {
    return std::max(1.5e5 - 1.2e5 * t.slope + 2.0e4 * t.depth, 6.0e4);
  };
  for (const ForceThresholdTestVector& v : f) {
    EXPECT_NEAR(v.threshold, by_hand(v.task), 1e-9 * v.threshold) << v.task.slope;
  }
  EXPECT_EQ(high.threshold, 6.0e4);  // 1.5e5 - 1.8e5 + 7e4 < floor
  EXPECT_GT(low.threshold, 6.0e4);
  // The MLP vectors: the 3 x 3 x 3 grid over s in [0, 1] and the fixture's task range (slope
  // 0-0.5 rad, depth 0.5-1.5 m), each point once (written out, not from ComputeTestVectors).
  ASSERT_EQ(model_.mlp_vectors.size(), 27u);
  for (double s : {0.0, 0.5, 1.0}) {
    for (double slope : {0.0, 0.25, 0.5}) {
      for (double depth : {0.5, 1.0, 1.5}) {
        int found = 0;
        for (const MlpTestVector& v : model_.mlp_vectors) {
          found += (v.input - Vec3(s, slope, depth)).norm() < 1e-12;
        }
        EXPECT_EQ(found, 1) << s << " " << slope << " " << depth;
      }
    }
  }
  // The rollout vector: at the range's centre (0.25 rad, 1.0 m), from the start model's point
  // there by hand, (8.8 + 0.25 + 0.2, 2.5 x 0.25 - 1.0), every `every` steps of the 800.
  const RolloutTestVector& r = model_.rollout_vector;
  EXPECT_NEAR(r.task.slope, 0.25, 1e-15);
  EXPECT_NEAR(r.task.depth, 1.0, 1e-15);
  EXPECT_LT((r.start - Vec2(9.25, -0.375)).norm(), 1e-12);
  ASSERT_GT(r.every, 0);
  ASSERT_EQ(r.positions.size(), static_cast<std::size_t>(800 / r.every + 1));
  EXPECT_LT((r.positions.front() - r.start).norm(), 1e-12);
}

TEST(ForceThresholdModel, DefaultIsThePapersFlatGroundConstantWithAFloor) {
  ForceThresholdModel f;
  EXPECT_EQ(f.Predict(TaskParams{0.0, 1.0}), 1.5e5);
  EXPECT_EQ(f.Predict(TaskParams{0.4, 0.2}), 1.5e5);
  EXPECT_TRUE(f.IsValid(nullptr));
  f.coefficients << 1.5e5, -2.0e5, 0.0;  // 1.0e5 N at 0.25 rad
  EXPECT_DOUBLE_EQ(f.Predict(TaskParams{0.25, 1.0}), 1.0e5);
  EXPECT_EQ(f.Predict(TaskParams{2.0, 1.0}), f.min);
  std::string why;
  f.min = 0.0;
  EXPECT_FALSE(f.IsValid(&why));
  EXPECT_NE(why.find("min"), std::string::npos);
  f.min = 1.0;
  f.coefficients(2) = std::nan("");
  EXPECT_FALSE(f.IsValid(&why));
  EXPECT_NE(why.find("coefficients"), std::string::npos);
}

TEST(PlannerParams, DefaultsAndChecks) {
  PlannerParams p;
  EXPECT_TRUE(p.modulation);
  EXPECT_EQ(p.retreat_factor, 2.0);
  EXPECT_EQ(p.max_sensor_age, 0.05);
  EXPECT_TRUE(p.IsValid(nullptr));
  std::string why;
  p.retreat_factor = 1.0;
  EXPECT_FALSE(p.IsValid(&why));
  EXPECT_EQ(why.rfind("retreat_factor", 0), 0u) << why;
  p = PlannerParams();
  p.max_sensor_age = 0.0;
  EXPECT_FALSE(p.IsValid(&why));
  EXPECT_EQ(why.rfind("max_sensor_age", 0), 0u) << why;
  p.max_sensor_age = std::nan("");
  EXPECT_FALSE(p.IsValid(nullptr));
  PlannerParams back;
  p = PlannerParams();
  p.modulation = false;
  p.force_lead = 0.25;
  p.force_lead_filter = 0.02;
  p.modulation_onset = 0.8;
  p.recovery_time = 1.5;
  p.recovery_band = 0.4;
  p.min_cut_area = 1.25;
  p.tracking_relief = 0.2;
  ASSERT_TRUE(ParsePlannerParams(PlannerParamsToJson(p), "planner", &back).ok());
  EXPECT_FALSE(back.modulation);
  EXPECT_EQ(back.retreat_factor, p.retreat_factor);
  EXPECT_EQ(back.force_lead, 0.25);
  EXPECT_EQ(back.force_lead_filter, 0.02);
  EXPECT_EQ(back.force_blend, p.force_blend);
  EXPECT_EQ(back.modulation_onset, 0.8);
  EXPECT_EQ(back.recovery_time, 1.5);
  EXPECT_EQ(back.recovery_band, 0.4);
  EXPECT_EQ(back.min_cut_area, 1.25);
  EXPECT_EQ(back.tracking_relief, 0.2);
  // A file written before the lead: the paper's modulation (no lead), the default filter.
  Json old = PlannerParamsToJson(p);
  old.erase("force_lead");
  old.erase("force_lead_filter");
  old.erase("force_blend");
  old.erase("modulation_onset");
  old.erase("recovery_time");
  old.erase("recovery_band");
  old.erase("min_cut_area");
  old.erase("tracking_relief");
  ASSERT_TRUE(ParsePlannerParams(old, "planner", &back).ok());
  EXPECT_EQ(back.min_cut_area, 0.0);
  EXPECT_EQ(back.tracking_relief, 0.0);
  EXPECT_EQ(back.force_lead, 0.0);
  EXPECT_EQ(back.force_blend, 0.0);
  EXPECT_EQ(back.modulation_onset, 1.0);
  EXPECT_EQ(back.recovery_time, 0.0);
  EXPECT_EQ(back.recovery_band, PlannerParams{}.recovery_band);
  EXPECT_EQ(back.force_lead_filter, PlannerParams{}.force_lead_filter);
  p.force_lead = -0.1;
  EXPECT_FALSE(p.IsValid(&why));
  EXPECT_EQ(why.rfind("force_lead:", 0), 0u) << why;
  p.force_lead = 0.1;
  p.force_lead_filter = 1.5;
  EXPECT_FALSE(p.IsValid(&why));
  EXPECT_EQ(why.rfind("force_lead_filter:", 0), 0u) << why;
  p.force_lead_filter = 0.05;
  p.force_blend = -0.5;
  EXPECT_FALSE(p.IsValid(&why));
  EXPECT_EQ(why.rfind("force_blend:", 0), 0u) << why;
  p.force_blend = 0.5;
  p.modulation_onset = 0.4;
  EXPECT_FALSE(p.IsValid(&why));
  EXPECT_EQ(why.rfind("modulation_onset:", 0), 0u) << why;
  p.modulation_onset = 0.9;
  p.recovery_time = 0.01;  // shorter than a few steps: rejected
  EXPECT_FALSE(p.IsValid(&why));
  EXPECT_EQ(why.rfind("recovery_time:", 0), 0u) << why;
  p.recovery_time = 0.5;
  p.recovery_band = 0.95;  // above the onset
  EXPECT_FALSE(p.IsValid(&why));
  EXPECT_EQ(why.rfind("recovery_band:", 0), 0u) << why;
  p.recovery_band = 0.6;
  p.min_cut_area = 0.05;  // below any bucket's section: rejected
  EXPECT_FALSE(p.IsValid(&why));
  EXPECT_EQ(why.rfind("min_cut_area:", 0), 0u) << why;
  p.min_cut_area = -1.0;
  EXPECT_FALSE(p.IsValid(&why));
  p.min_cut_area = 1.25;
  for (double bad : {0.01, -0.05, 1.5, std::nan("")}) {  // 0.01: one control period
    p.tracking_relief = bad;
    EXPECT_FALSE(p.IsValid(&why)) << bad;
    EXPECT_EQ(why.rfind("tracking_relief:", 0), 0u) << why;
  }
  Json wrong = PlannerParamsToJson(PlannerParams{});
  wrong["min_cut_area"] = 20.0;
  const Status st = ParsePlannerParams(wrong, "payload.planner", &back);
  EXPECT_NE(st.message().find("payload.planner.min_cut_area"), std::string::npos)
      << st.ToString();
}

TEST(MomentumObserverOptionsJson, RoundTripAndNamedErrors) {
  MomentumObserverOptions o;
  o.gain = Vec3(10.0, 12.0, 14.0);
  o.max_pressure = 4.0e7;
  MomentumObserverOptions back;
  ASSERT_TRUE(ParseMomentumObserverOptions(MomentumObserverOptionsToJson(o), "obs", &back).ok());
  EXPECT_EQ(back.gain, o.gain);
  EXPECT_EQ(back.max_pressure, o.max_pressure);
  Json j = MomentumObserverOptionsToJson(o);
  j["max_dt"] = 0.001;
  const Status st = ParseMomentumObserverOptions(j, "obs", &back);
  EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(st.message().rfind("obs.max_dt", 0), 0u) << st.ToString();
}

TEST_F(ModelFileTest, WriteIsAtomicAndKeepsTheOldFileOnFailure) {
  const fs::path dir = fs::temp_directory_path() / ("xcv_model_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const std::string path = (dir / "m.json").string();
  ASSERT_TRUE(WriteModel(path, model_).ok());
  Model back;
  ASSERT_TRUE(ReadModel(path, &back).ok());
  // A broken model (NaN weight) is refused and the good file stays as it was.
  Model bad = model_;
  bad.trajectory.mlp.w1(4, 1) = std::nan("");
  const Status st = WriteModel(path, bad);
  EXPECT_FALSE(st.ok());
  std::string after;
  ASSERT_TRUE(ReadTextFile(path, &after).ok());
  EXPECT_EQ(after, text_);
  // Stale test vectors are refused too.
  Model stale = model_;
  stale.trajectory.mlp.b3[0] += 1e-3;
  EXPECT_EQ(WriteModel(path, stale).code(), StatusCode::kCorrupt);
  int files = 0;
  for (const auto& e : fs::directory_iterator(dir)) files += e.is_regular_file() ? 1 : 0;
  EXPECT_EQ(files, 1);
  fs::remove_all(dir);
}

TEST_F(ModelFileTest, TruncatedFile) {
  ExpectRejected(text_.substr(0, text_.size() / 2), StatusCode::kParseError, "not valid JSON");
  ExpectRejected("", StatusCode::kParseError, "not valid JSON");
}

TEST_F(ModelFileTest, WrongFormatOrVersion) {
  Json j = AsJson(text_);
  j["version"] = 4;  // newer than this build
  ExpectRejected(DumpJson(j), StatusCode::kUnsupported,
                 "version: 4 is not supported (this build reads versions 2 to 3; the file is "
                 "newer than this build)");
  j["version"] = 0;
  ExpectRejected(DumpJson(j), StatusCode::kUnsupported, "version: 0 is not supported");
  j["version"] = 1;  // the first format: told to re-export
  ExpectRejected(DumpJson(j), StatusCode::kUnsupported, "version: 1 is the first model format");
  ExpectRejected(DumpJson(j), StatusCode::kUnsupported, "re-export the model with xcv-export");
  j = AsJson(text_);
  j["format"] = "xcv-log";
  ExpectRejected(DumpJson(j), StatusCode::kUnsupported, "format");
  j = AsJson(text_);
  j.erase("version");
  ExpectRejected(DumpJson(j), StatusCode::kNotFound, "version: missing");
  // Another file without a format (a machine config given as the model): named as not a model
  // file (was not_found: "format: missing").
  j = AsJson(text_);
  j.erase("format");
  ExpectRejected(DumpJson(j), StatusCode::kUnsupported, "format: missing: not an xcv-model file");
}

TEST_F(ModelFileTest, ChangedByteFailsTheDigest) {
  // Change one digit of one weight, keeping the JSON valid.
  std::string text = text_;
  const std::size_t at = text.find("\"weight\"");
  ASSERT_NE(at, std::string::npos);
  std::size_t digit = text.find_first_of("123456789", at + 12);
  ASSERT_NE(digit, std::string::npos);
  text[digit] = text[digit] == '9' ? '8' : static_cast<char>(text[digit] + 1);
  ExpectRejected(text, StatusCode::kCorrupt, "digest.value");
}

TEST_F(ModelFileTest, WrongShapes) {
  Json j = AsJson(text_);
  j["payload"]["trajectory"]["mlp"]["layers"][1]["weight"].erase(3);
  ExpectRejected(Resign(j), StatusCode::kInvalidArgument,
                 "payload.trajectory.mlp.layers[1].weight: expected 16 rows");
  j = AsJson(text_);
  j["payload"]["trajectory"]["mlp"]["layers"][0]["out"] = 32;
  ExpectRejected(Resign(j), StatusCode::kInvalidArgument, "payload.trajectory.mlp.layers[0]");
  j = AsJson(text_);
  j["payload"]["trajectory"]["goal"]["position"] = {1.0};
  ExpectRejected(Resign(j), StatusCode::kInvalidArgument, "payload.trajectory.goal.position");
}

// A common goal the front cannot reach (every plan ends there) is refused before the test
// vectors (which a model written that way would carry consistently).
TEST_F(ModelFileTest, CommonGoalOutOfReach) {
  const Kinematics kin(model_.machine);
  // Reached: the tooth of a pose in the middle of every joint range (forward kinematics).
  const JointLimits& lim = model_.machine.joint_limits;
  const Vec3 mid((lim.boom.min + lim.boom.max) / 2, (lim.arm.min + lim.arm.max) / 2,
                 (lim.bucket.min + lim.bucket.max) / 2);
  EXPECT_TRUE(kin.ReachesAtSomeBucketAngle(kin.Forward(kin.Absolute(mid)).head<2>()));
  EXPECT_TRUE(kin.ReachesAtSomeBucketAngle(model_.trajectory.goal));
  // Not reached: 72 m from the machine's origin, more than five times the front's length.
  const Vec2 far(40.0, 60.0);
  ASSERT_GT(far.norm(), 5.0 * (model_.machine.boom_length + model_.machine.arm_length));
  EXPECT_FALSE(kin.ReachesAtSomeBucketAngle(far));
  // Not reached within the joint limits, though the links reach it: a point the IK solves
  // only outside the limits (kOutsideJointLimits at some angle, kOk at none of 3600).
  bool found = false;
  for (double x = -12.0; x <= 12.0 && !found; x += 0.5) {
    for (double y = -8.0; y <= 12.0 && !found; y += 0.5) {
      bool outside = false, ok = false;
      for (int k = 0; k < 3600 && !ok; ++k) {
        Vec3 theta;
        const IkStatus st = kin.Inverse(Vec3(x, y, k * kPi / 1800.0), &theta);
        outside = outside || st == IkStatus::kOutsideJointLimits;
        ok = st == IkStatus::kOk;
      }
      if (outside && !ok) {
        found = true;
        EXPECT_FALSE(kin.ReachesAtSomeBucketAngle(Vec2(x, y))) << x << ", " << y;
      }
    }
  }
  EXPECT_TRUE(found);
  Json j = AsJson(text_);
  j["payload"]["trajectory"]["goal"]["position"] = {far.x(), far.y()};
  ExpectRejected(Resign(j), StatusCode::kInvalidArgument,
                 "payload.trajectory.goal.position: (40, 60) m: payload.machine reaches it at "
                 "no bucket angle within its joint limits");
}

TEST_F(ModelFileTest, NanWeight) {
  // JSON has no NaN: a writer that emits one produces null (nlohmann) or a bare NaN token.
  Json j = AsJson(text_);
  j["payload"]["trajectory"]["mlp"]["layers"][2]["weight"][0][5] = nullptr;
  ExpectRejected(Resign(j), StatusCode::kInvalidArgument,
                 "payload.trajectory.mlp.layers[2].weight[0][5]: expected a number");
  std::string text = text_;
  const std::size_t at = text.find("\"bias\"");
  const std::size_t num = text.find_first_of("-0123456789", at);
  const std::size_t end = text.find_first_of(",]", num);
  text.replace(num, end - num, "NaN");
  ExpectRejected(text, StatusCode::kParseError, "not valid JSON");
}

TEST_F(ModelFileTest, TestVectorsThatNoLongerMatch) {
  Json j = AsJson(text_);
  double& out = j["payload"]["test_vectors"]["mlp"][7]["output"][1].get_ref<double&>();
  out += 1e-6;
  ExpectRejected(Resign(j), StatusCode::kCorrupt, "payload.test_vectors.mlp[7].output[1]");
  j = AsJson(text_);
  j["payload"]["trajectory"]["dmp"]["alpha_y"] = 24.0;  // the rollout vector catches DMP edits
  ExpectRejected(Resign(j), StatusCode::kCorrupt, "payload.test_vectors.rollout.positions[1]");
  // The rollout vector's sampling: a point short of steps / every + 1, or an `every` the
  // reader refuses (outside [1, kMaxPlanSteps]).
  j = AsJson(text_);
  Json& rollout = j["payload"]["test_vectors"]["rollout"];
  const std::size_t points = rollout["positions"].size();
  rollout["positions"].erase(points - 1);
  ExpectRejected(Resign(j), StatusCode::kCorrupt,
                 "payload.test_vectors.rollout.positions: expected " + std::to_string(points) +
                     " points for ");
  for (const long long every : {0LL, static_cast<long long>(kMaxPlanSteps) + 1}) {
    j = AsJson(text_);
    j["payload"]["test_vectors"]["rollout"]["every"] = every;
    ExpectRejected(Resign(j), StatusCode::kInvalidArgument,
                   "payload.test_vectors.rollout.every: must be in [1, " +
                       std::to_string(kMaxPlanSteps) + "]");
  }
}

TEST_F(ModelFileTest, BadForceThreshold) {
  Json j = AsJson(text_);
  j["payload"]["trajectory"]["force_threshold"]["min"] = 0.0;
  ExpectRejected(Resign(j), StatusCode::kInvalidArgument,
                 "payload.trajectory.force_threshold.min: must be finite and in (0, 1e9]");
  // Finite but absurd: what one 1e300 N force sample fitted (xcv-train then wrote it, every
  // tool loaded it, and the evaluation's targets passed against a threshold of 4e304 N).
  for (int i = 0; i < 3; ++i) {
    j = AsJson(text_);
    j["payload"]["trajectory"]["force_threshold"]["coefficients"][i] = i == 1 ? -4.2e304 : 3.9e304;
    ExpectRejected(Resign(j), StatusCode::kInvalidArgument,
                   "payload.trajectory.force_threshold.coefficients[" + std::to_string(i) +
                       "]: must be finite and within +-1e9");
  }
  j = AsJson(text_);
  j["payload"]["trajectory"]["force_threshold"]["min"] = 2e9;
  ExpectRejected(Resign(j), StatusCode::kInvalidArgument,
                 "payload.trajectory.force_threshold.min: must be finite and in (0, 1e9]");
  j = AsJson(text_);
  j["payload"]["trajectory"]["force_threshold"]["coefficients"] = {1.5e5, 0.0};
  ExpectRejected(Resign(j), StatusCode::kInvalidArgument,
                 "payload.trajectory.force_threshold.coefficients");
  j = AsJson(text_);
  j["payload"]["trajectory"].erase("force_threshold");
  ExpectRejected(Resign(j), StatusCode::kNotFound, "payload.trajectory.force_threshold: missing");
  j = AsJson(text_);
  j["payload"]["trajectory"]["force_threshold"]["scale"] = 1.0;
  ExpectRejected(Resign(j), StatusCode::kInvalidArgument,
                 "payload.trajectory.force_threshold.scale: unknown field");
  // A changed coefficient is caught by the force-threshold test vectors.
  j = AsJson(text_);
  j["payload"]["trajectory"]["force_threshold"]["coefficients"][0] = 1.4e5;
  ExpectRejected(Resign(j), StatusCode::kCorrupt, "payload.test_vectors.force_threshold[0]");
  j = AsJson(text_);
  j["payload"]["test_vectors"]["force_threshold"][4]["threshold"] = 1.0e5;
  ExpectRejected(Resign(j), StatusCode::kCorrupt,
                 "payload.test_vectors.force_threshold[4].threshold: the threshold model gives");
  j = AsJson(text_);
  j["payload"]["test_vectors"]["force_threshold"] = Json::array();
  ExpectRejected(Resign(j), StatusCode::kInvalidArgument,
                 "payload.test_vectors.force_threshold: empty");
}

// The optional bucket schedule: linear between knots of affine-in-T values, clamped outside
// [0, 1]; round trip through the file; bad shapes and values named by field; absent when empty.
TEST(BucketSchedule, InterpolatesItsKnotsAffinelyInTheTask) {
  BucketSchedule b;
  b.knots = 5;
  for (int k = 0; k < 5; ++k) b.coefficients.row(k) << -0.5 - 0.4 * k, 0.1 * k, -0.2;
  const TaskParams t{0.3, 0.8};
  auto knot = [&](int k) { return -0.5 - 0.4 * k + 0.1 * k * 0.3 - 0.2 * 0.8; };
  for (int k = 0; k < 5; ++k) EXPECT_NEAR(b.Predict(k / 4.0, t), knot(k), 1e-15) << k;
  EXPECT_NEAR(b.Predict(0.3, t), knot(1) + 0.2 * (knot(2) - knot(1)), 1e-15);
  EXPECT_EQ(b.Predict(-1.0, t), b.Predict(0.0, t));
  EXPECT_EQ(b.Predict(2.0, t), b.Predict(1.0, t));
  // Defined for any input: NaN for a NaN time (its conversion to a knot index was undefined)
  // and for a schedule of fewer than two knots (it indexed row -2 or -1).
  EXPECT_TRUE(std::isnan(b.Predict(std::nan(""), t)));
  EXPECT_EQ(b.Predict(-std::numeric_limits<double>::infinity(), t), b.Predict(0.0, t));
  for (int knots : {0, 1, kMaxBucketKnots + 1, -3}) {
    BucketSchedule odd = b;
    odd.knots = knots;
    EXPECT_TRUE(std::isnan(odd.Predict(0.5, t))) << knots;
  }
}

TEST_F(ModelFileTest, BucketScheduleRoundTripsAndBadOnesAreNamed) {
  EXPECT_FALSE(AsJson(text_)["payload"]["trajectory"].contains("bucket_schedule"));
  Model with = model_;
  with.trajectory.bucket_schedule.knots = 3;
  with.trajectory.bucket_schedule.coefficients.topRows(3) << -0.6, 0.1, 0.0, -1.6, 0.2, -0.1, -2.4,
      0.0, 0.05;
  const std::string text = SerializeModel(with);
  Model back;
  const Status st = ParseModel(text, "model.json", &back);
  ASSERT_TRUE(st.ok()) << st.ToString();
  EXPECT_EQ(back.trajectory.bucket_schedule.knots, 3);
  EXPECT_EQ(back.trajectory.bucket_schedule.coefficients,
            with.trajectory.bucket_schedule.coefficients);
  EXPECT_EQ(SerializeModel(back), text);
  const std::string field = "payload.trajectory.bucket_schedule.coefficients";
  Json j = AsJson(text);
  j["payload"]["trajectory"]["bucket_schedule"]["coefficients"] = Json::array({{-0.6, 0.0, 0.0}});
  ExpectRejected(Resign(j), StatusCode::kInvalidArgument, field + ": expected 2 to 64 rows");
  j = AsJson(text);
  j["payload"]["trajectory"]["bucket_schedule"]["coefficients"][1] = {-1.6, 0.2};
  ExpectRejected(Resign(j), StatusCode::kInvalidArgument, field + "[1]");
  j = AsJson(text);
  j["payload"]["trajectory"]["bucket_schedule"]["coefficients"] = Json::array();
  for (int k = 0; k < 65; ++k) {
    j["payload"]["trajectory"]["bucket_schedule"]["coefficients"].push_back({-1.0, 0.0, 0.0});
  }
  ExpectRejected(Resign(j), StatusCode::kInvalidArgument, field + ": expected 2 to 64 rows");
  j = AsJson(text);
  j["payload"]["trajectory"]["bucket_schedule"]["knots"] = 3;
  ExpectRejected(Resign(j), StatusCode::kInvalidArgument,
                 "payload.trajectory.bucket_schedule.knots: unknown field");
  // A NaN, and an attitude of more than two turns, are named.
  for (const double odd : {std::nan(""), 4.0 * kPi + 0.01}) {
    Model bad_model = with;
    bad_model.trajectory.bucket_schedule.coefficients(1, 2) = odd;
    const Status bad = VerifyModel(bad_model);
    EXPECT_FALSE(bad.ok());
    EXPECT_NE(bad.message().find("bucket_schedule.coefficients: must be within +-4 pi rad"),
              std::string::npos)
        << bad.ToString();
  }
}

TEST_F(ModelFileTest, BadDynamics) {
  Json j = AsJson(text_);
  j["payload"]["dynamics"]["parameters"].erase("arm.j");
  ExpectRejected(Resign(j), StatusCode::kNotFound, "payload.dynamics: parameters.arm.j: missing");
  j = AsJson(text_);
  j["payload"]["dynamics"]["boom_length"] = 6.0;  // folded with another boom
  ExpectRejected(Resign(j), StatusCode::kInvalidArgument, "payload.dynamics: boom_length");
  j = AsJson(text_);
  j["payload"]["dynamics"]["parameters"]["boom.j"] = -1.0;
  ExpectRejected(Resign(j), StatusCode::kInvalidArgument, "payload.dynamics: ");
  j = AsJson(text_);
  j["payload"]["dynamics"]["format"] = "xcv-model";
  ExpectRejected(Resign(j), StatusCode::kUnsupported, "payload.dynamics: format");
  j = AsJson(text_);
  j["payload"].erase("dynamics");
  ExpectRejected(Resign(j), StatusCode::kNotFound, "payload.dynamics: missing");
  // Other friction: the observer test vectors no longer match.
  j = AsJson(text_);
  j["payload"]["dynamics"]["parameters"]["arm.fv"] = 900.0;
  ExpectRejected(Resign(j), StatusCode::kCorrupt, "payload.test_vectors.observer[");
}

TEST_F(ModelFileTest, BadObserverOptions) {
  Json j = AsJson(text_);
  j["payload"]["observer"]["gain"] = {20.0, 200.0, 20.0};  // gain * max_dt > 1
  ExpectRejected(Resign(j), StatusCode::kInvalidArgument, "payload.observer.gain");
  j = AsJson(text_);
  j["payload"]["observer"]["period"] = 0.02;  // not the DMP step
  ExpectRejected(Resign(j), StatusCode::kInvalidArgument,
                 "payload.observer.period: 0.02 s differs from the DMP step");
  j = AsJson(text_);
  j["payload"]["observer"].erase("max_pressure");
  ExpectRejected(Resign(j), StatusCode::kNotFound, "payload.observer.max_pressure: missing");
  j = AsJson(text_);
  j["payload"]["observer"]["bandwidth"] = 3.0;
  ExpectRejected(Resign(j), StatusCode::kInvalidArgument,
                 "payload.observer.bandwidth: unknown field");
  j = AsJson(text_);
  j["payload"]["observer"]["gain"][1] = 15.0;  // valid, but the observer vector disagrees
  ExpectRejected(Resign(j), StatusCode::kCorrupt, "payload.test_vectors.observer[");
}

TEST_F(ModelFileTest, BadPlannerParams) {
  Json j = AsJson(text_);
  j["payload"]["planner"]["retreat_factor"] = 0.5;
  ExpectRejected(Resign(j), StatusCode::kInvalidArgument,
                 "payload.planner.retreat_factor: must be finite and > 1");
  j = AsJson(text_);
  j["payload"]["planner"]["max_bucket_rate"] = -0.1;
  ExpectRejected(Resign(j), StatusCode::kInvalidArgument, "payload.planner.max_bucket_rate");
  j["payload"]["planner"]["max_bucket_rate"] = 0.7;
  j["payload"]["planner"]["max_sensor_age"] = 2.0;
  ExpectRejected(Resign(j), StatusCode::kInvalidArgument, "payload.planner.max_sensor_age");
  j = AsJson(text_);
  j["payload"]["planner"]["max_sensor_age"] = 0.005;  // shorter than one step
  ExpectRejected(Resign(j), StatusCode::kInvalidArgument,
                 "payload.planner.max_sensor_age: 0.0050000000000000001 s is shorter than one "
                 "DMP step");
  j = AsJson(text_);
  j["payload"]["planner"]["force_lead"] = 2.0;
  ExpectRejected(Resign(j), StatusCode::kInvalidArgument,
                 "payload.planner.force_lead: must be in [0, 1] s");
  j = AsJson(text_);
  j["payload"]["planner"]["force_blend"] = 1.5;
  ExpectRejected(Resign(j), StatusCode::kInvalidArgument,
                 "payload.planner.force_blend: must be in [0, 1]");
  j = AsJson(text_);
  j["payload"]["planner"]["modulation_onset"] = 1.2;
  ExpectRejected(Resign(j), StatusCode::kInvalidArgument,
                 "payload.planner.modulation_onset: must be in [0.5, 1]");
  j = AsJson(text_);
  j["payload"]["planner"]["recovery_time"] = -1.0;
  ExpectRejected(Resign(j), StatusCode::kInvalidArgument,
                 "payload.planner.recovery_time: must be 0 (off) or in [0.05, 10] s");
  j = AsJson(text_);
  j["payload"]["planner"]["force_lead_filter"] = "0.05";
  ExpectRejected(Resign(j), StatusCode::kInvalidArgument, "payload.planner.force_lead_filter");
  j = AsJson(text_);
  j["payload"]["planner"]["modulation"] = 1;
  ExpectRejected(Resign(j), StatusCode::kInvalidArgument, "payload.planner.modulation");
  j = AsJson(text_);
  j["payload"]["planner"].erase("modulation");
  ExpectRejected(Resign(j), StatusCode::kNotFound, "payload.planner.modulation: missing");
  j = AsJson(text_);
  j["payload"]["planner"]["hold_time"] = 1.0;
  ExpectRejected(Resign(j), StatusCode::kInvalidArgument,
                 "payload.planner.hold_time: unknown field");
  j = AsJson(text_);
  j["payload"].erase("planner");
  ExpectRejected(Resign(j), StatusCode::kNotFound, "payload.planner: missing");
}

TEST_F(ModelFileTest, BadObserverTestVectors) {
  Json j = AsJson(text_);
  double& f = j["payload"]["test_vectors"]["observer"][3]["f_ext"][1].get_ref<double&>();
  f *= 1.0 + 1e-6;
  ExpectRejected(Resign(j), StatusCode::kCorrupt,
                 "payload.test_vectors.observer[3].f_ext[1]: the observer gives");
  j = AsJson(text_);
  j["payload"]["test_vectors"]["observer"][5]["time"] = 0.0;  // time goes back
  ExpectRejected(Resign(j), StatusCode::kCorrupt,
                 "payload.test_vectors.observer[5]: the observer rejects the sample "
                 "(time_went_backwards)");
  j = AsJson(text_);
  j["payload"]["test_vectors"]["observer"][2]["pressure"] = {1.0, 2.0};
  ExpectRejected(Resign(j), StatusCode::kInvalidArgument,
                 "payload.test_vectors.observer[2].pressure: expected an array of 6 numbers");
  j = AsJson(text_);
  j["payload"]["test_vectors"]["observer"] = Json::array();
  ExpectRejected(Resign(j), StatusCode::kInvalidArgument, "payload.test_vectors.observer: empty");
  j = AsJson(text_);
  j["payload"]["test_vectors"].erase("observer");
  ExpectRejected(Resign(j), StatusCode::kNotFound, "payload.test_vectors.observer: missing");
}

TEST_F(ModelFileTest, VerifyModelChecksInMemoryModels) {
  EXPECT_TRUE(VerifyModel(model_).ok());
  Model m = model_;
  m.planner.retreat_factor = 0.0;
  Status st = VerifyModel(m);
  EXPECT_NE(st.message().find("payload.planner.retreat_factor"), std::string::npos) << st.message();
  m = model_;
  m.machine.bucket.width = -1.0;
  st = VerifyModel(m);
  EXPECT_NE(st.message().find("payload.machine"), std::string::npos) << st.message();
  m = model_;
  m.trajectory.force_threshold.coefficients(1) = 0.0;  // stale vectors
  EXPECT_EQ(VerifyModel(m).code(), StatusCode::kCorrupt);
  m = model_;
  m.dynamics = DynamicsParams();
  EXPECT_FALSE(ComputeTestVectors(&m).ok());
}

TEST_F(ModelFileTest, BadMachineConfigIsNamed) {
  Json j = AsJson(text_);
  j["payload"]["machine"].erase("name");
  Model m;
  const Status st = ParseModel(Resign(j), "model.json", &m);
  EXPECT_FALSE(st.ok());
  EXPECT_NE(st.message().find("payload.machine"), std::string::npos) << st.ToString();
}

// A dynamics file's record of its machine is no part of a model (whose machine is
// payload.machine): refused, not silently dropped.
TEST_F(ModelFileTest, ADynamicsMachineRecordIsRefused) {
  Json j = AsJson(text_);
  j["payload"]["dynamics"]["machine"] = j["payload"]["machine"];
  ExpectRejected(Resign(j), StatusCode::kInvalidArgument,
                 "payload.dynamics.machine: not part of a model");
}

TEST_F(ModelFileTest, UnknownFieldsAreRejected) {
  Json j = AsJson(text_);
  j["payload"]["trajectory"]["dmp"]["alpha_z"] = 1.0;
  ExpectRejected(Resign(j), StatusCode::kInvalidArgument,
                 "payload.trajectory.dmp.alpha_z: unknown field");
  // Outside the payload too (the digest does not cover it).
  j = AsJson(text_);
  j["digest"]["foo"] = "bar";
  ExpectRejected(DumpJson(j), StatusCode::kInvalidArgument, "digest.foo: unknown field");
}

// A repeated key would hide one of its values (JSON parsers keep the last one), inside the
// payload even from the digest, which is computed over what was parsed.
TEST_F(ModelFileTest, DuplicateKeysAreRejected) {
  const auto with = [this](const std::string& from, const std::string& to) {
    std::string text = text_;
    const std::size_t at = text.find(from);
    EXPECT_NE(at, std::string::npos) << from;
    return at == std::string::npos ? text : text.replace(at, from.size(), to);
  };
  ExpectRejected(with("\"format\": \"xcv-model\"", "\"format\": 1, \"format\": \"xcv-model\""),
                 StatusCode::kParseError, "model.json: format: duplicate key");
  ExpectRejected(
      with("\"algorithm\": \"sha256\"", "\"algorithm\": \"x\", \"algorithm\": \"sha256\""),
      StatusCode::kParseError, "model.json: digest.algorithm: duplicate key");
  ExpectRejected(with("\"length\": 6.45", "\"length\": 60.0, \"length\": 6.45"),
                 StatusCode::kParseError, "model.json: payload.machine.boom.length: duplicate key");
}

// The descriptions are required strings (docs/model_format.md: every field but
// trajectory.bucket_schedule is required), in every section that has one.
TEST_F(ModelFileTest, DescriptionsAreRequiredStrings) {
  Model with = model_;
  with.trajectory.bucket_schedule.knots = 2;
  with.trajectory.bucket_schedule.coefficients.topRows(2) << -0.6, 0.1, 0.0, -2.4, 0.0, 0.05;
  const std::string text = SerializeModel(with);
  for (const char* section : {"start_model", "force_threshold", "bucket_schedule"}) {
    const std::string field = std::string("payload.trajectory.") + section + ".description";
    Json j = AsJson(text);
    j["payload"]["trajectory"][section]["description"] = 3;
    ExpectRejected(Resign(j), StatusCode::kInvalidArgument, field + ": expected a string");
    j["payload"]["trajectory"][section]["description"] = Json::array({"p0", "C"});
    ExpectRejected(Resign(j), StatusCode::kInvalidArgument, field + ": expected a string");
    j["payload"]["trajectory"][section].erase("description");
    ExpectRejected(Resign(j), StatusCode::kNotFound, field + ": missing");
    // Any text is fine: it is for the reader.
    j["payload"]["trajectory"][section]["description"] = "";
    Model m;
    const Status st = ParseModel(Resign(j), "model.json", &m);
    EXPECT_TRUE(st.ok()) << st.ToString();
  }
}

// The observer test vectors' pressures come from the machine's hydraulics: a rejection says so.
TEST_F(ModelFileTest, ObserverVectorOutsideThePressureRangeNamesTheMachine) {
  Model m = model_;
  m.observer.max_pressure = 1e7;  // below the shipped machine's pressures (relief 34.3 MPa)
  const Status st = ComputeTestVectors(&m, 3);
  EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(st.message(),
            "test vectors: observer sample 0: rejected (pressure_out_of_range): the sample's "
            "pressures, from machine.hydraulics (main_relief_pressure 34300000 Pa, tank_pressure "
            "500000 Pa), are outside observer [min_pressure, max_pressure] = [-100000, 10000000] "
            "Pa");
}

// The observer's pressure range must cover what the hydraulics reach (relief, tank): values
// between the test vectors' pressures (up to 0.54 x relief) and relief passed before.
TEST_F(ModelFileTest, ObserverPressureRangeCoversTheHydraulics) {
  Json j = AsJson(text_);
  j["payload"]["observer"]["max_pressure"] = 3.0e7;  // relief 34.3 MPa
  ExpectRejected(Resign(j), StatusCode::kInvalidArgument,
                 "payload.observer.max_pressure: 30000000 Pa is below "
                 "payload.machine.hydraulics.main_relief_pressure = 34300000 Pa");
  j = AsJson(text_);
  j["payload"]["observer"]["min_pressure"] = 6.0e5;  // tank 0.5 MPa
  ExpectRejected(Resign(j), StatusCode::kInvalidArgument,
                 "payload.observer.min_pressure: 600000 Pa is above "
                 "payload.machine.hydraulics.tank_pressure = 500000 Pa");
}

// Finite but absurd dynamics and machine values are refused where they are read, naming the
// field, instead of giving payload estimates of 1e300 kg later.
TEST_F(ModelFileTest, AbsurdMagnitudesAreRejected) {
  Json j = AsJson(text_);
  j["payload"]["dynamics"]["parameters"]["boom.j"] = 1e300;
  ExpectRejected(Resign(j), StatusCode::kInvalidArgument,
                 "payload.dynamics: parameters.boom.j: 1e+300 is not within +-1e+09");
  j = AsJson(text_);
  j["payload"]["machine"]["mass_priors"]["boom"]["mass"] = 1e300;
  ExpectRejected(Resign(j), StatusCode::kInvalidArgument,
                 "payload.machine: mass_priors.boom.mass: must be < 1e+06 kg");
  // The trajectory's and the task extraction's lengths (session 13: these loaded).
  j = AsJson(text_);
  j["payload"]["trajectory"]["start_model"]["coefficients"][0][2] = 9.2e18;
  ExpectRejected(Resign(j), StatusCode::kInvalidArgument,
                 "payload.trajectory.start_model.coefficients: must be within +-100 m per unit of "
                 "(1, slope, depth) (plausibility bound)");
  j = AsJson(text_);
  j["payload"]["trajectory"]["goal"]["position"][1] = -100.5;
  ExpectRejected(Resign(j), StatusCode::kInvalidArgument,
                 "payload.trajectory.goal.position: must be within +-100 m");
  j = AsJson(text_);
  j["payload"]["trajectory"]["task_range"]["slope"][1] = 1.6;
  ExpectRejected(Resign(j), StatusCode::kInvalidArgument,
                 "payload.trajectory.task_range: slopes must be within +-pi/2 rad");
  j = AsJson(text_);
  j["payload"]["dig_task"]["extractor"]["sensor_y"] = 9.2e18;
  ExpectRejected(
      Resign(j), StatusCode::kInvalidArgument,
      "payload.dig_task.extractor.sensor_y: must be within +-100 m (plausibility bound)");
  // Step counts beyond int's range (tau / dt = 2^32 used to wrap to 0 steps and load; 2^32 +
  // 800 to an 800-step dig of 1.9 ns steps).
  for (const double dt : {1e-9, 8.0 / (4294967296.0 + 800.0)}) {
    j = AsJson(text_);
    j["payload"]["trajectory"]["dmp"]["tau"] = dt == 1e-9 ? 4.294967296 : 8.0;
    j["payload"]["trajectory"]["dmp"]["dt"] = dt;
    ExpectRejected(Resign(j), StatusCode::kInvalidArgument,
                   "payload.trajectory.dmp.tau: must be at most");
  }
  Model wrapped = model_;
  wrapped.trajectory.dmp.tau = 3.0;
  wrapped.trajectory.dmp.dt = 1e-9;
  EXPECT_EQ(VerifyModel(wrapped).code(), StatusCode::kInvalidArgument);
  auto plan = std::make_unique<NominalPlan>();
  plan->steps = 17;
  EXPECT_EQ(wrapped.trajectory.Rollout(TaskParams{0.3, 0.8}, Vec2(8.0, -0.5), plan.get()),
            DmpStatus::kInvalidParams);
  EXPECT_EQ(plan->steps, 0);
  // The shipped models are far inside the dynamics' bound.
  for (const char* name : {"dx380lc.json", "example.json"}) {
    Model m;
    const Status st = ReadModel(std::string(XCV_SOURCE_DIR) + "/models/" + name, &m);
    ASSERT_TRUE(st.ok()) << st.ToString();
    for (double p : m.dynamics.p) EXPECT_LT(std::abs(p), 1e-3 * kMaxDynamicsParam) << name;
  }
}

// v3: the observer's discretisation and the dig-task settings survive the round trip.
TEST_F(ModelFileTest, RoundTripOfDiscretisationAndDigTask) {
  EXPECT_EQ(AsJson(text_)["version"], 3);
  Model m = model_;
  m.observer.discretisation = ObserverDiscretisation::kPeriodMean;
  m.observer.gain = Vec3::Constant(2.0 * kPi * 5.0);  // > 1 / max_dt
  m.dig_task.trench_half_width = 0.45;
  m.dig_task.ground_z_min = 0.8;
  m.dig_task.ground_z_max = 2.5;
  m.dig_task.extractor.depth_prior = 0.25;
  m.dig_task.extractor.ray_binning = false;
  m.dig_task.extractor.min_bins = 14;
  m.dig_task.extractor.max_lm_trials = 3000;
  ASSERT_TRUE(ComputeTestVectors(&m, 3).ok());
  const std::string text = SerializeModel(m);
  const Json j = AsJson(text);
  EXPECT_EQ(j["payload"]["observer"]["discretisation"], "period_mean");
  EXPECT_EQ(j["payload"]["dig_task"]["trench_half_width"], 0.45);
  EXPECT_EQ(j["payload"]["dig_task"]["extractor"]["ray_binning"], false);
  EXPECT_EQ(j["payload"]["dig_task"]["extractor"]["min_bins"], 14);
  EXPECT_FALSE(j["payload"]["dig_task"]["extractor"].contains("z_min"));  // the bands set it
  Model back;
  const Status st = ParseModel(text, "model.json", &back);
  ASSERT_TRUE(st.ok()) << st.ToString();
  EXPECT_EQ(back.observer.discretisation, ObserverDiscretisation::kPeriodMean);
  EXPECT_EQ(back.observer.gain, m.observer.gain);
  EXPECT_EQ(DigTaskNumbers(back.dig_task), DigTaskNumbers(m.dig_task));
  EXPECT_EQ(back.dig_task.extractor.min_bins, 14);
  EXPECT_FALSE(back.dig_task.extractor.ray_binning);
  EXPECT_EQ(SerializeModel(back), text);
  // The embedded observer vector was computed with the period-mean form: the same samples
  // through a Tustin observer give other forces, so the file no longer verifies.
  EXPECT_NE(m.observer_vector.back().f_ext, model_.observer_vector.back().f_ext);
  Json tustin = j;
  tustin["payload"]["observer"]["discretisation"] = "tustin";
  tustin["payload"]["observer"]["gain"] = {10.0, 10.0, 10.0};
  ExpectRejected(Resign(tustin), StatusCode::kCorrupt, "payload.test_vectors.observer[");
}

TEST_F(ModelFileTest, BadDiscretisationAndDigTaskAreNamed) {
  Json j = AsJson(text_);
  j["payload"]["observer"]["discretisation"] = "zoh";
  ExpectRejected(Resign(j), StatusCode::kInvalidArgument,
                 "payload.observer.discretisation: unknown \"zoh\" (tustin, period_mean)");
  j = AsJson(text_);
  j["payload"]["observer"].erase("discretisation");  // required in v3
  ExpectRejected(Resign(j), StatusCode::kNotFound, "payload.observer.discretisation: missing");
  j = AsJson(text_);
  j["payload"].erase("dig_task");
  ExpectRejected(Resign(j), StatusCode::kNotFound, "payload.dig_task: missing");
  j = AsJson(text_);
  j["payload"]["dig_task"]["ground_z_max"] = 0.5;  // below ground_z_min
  ExpectRejected(Resign(j), StatusCode::kInvalidArgument, "payload.dig_task.ground_z_max: ");
  j = AsJson(text_);
  j["payload"]["dig_task"]["trench_half_width"] = 1.2;  // overlaps the ground band
  ExpectRejected(Resign(j), StatusCode::kInvalidArgument, "payload.dig_task.trench_half_width: ");
  j = AsJson(text_);
  j["payload"]["dig_task"]["extractor"]["tukey_c"] = -1.0;
  ExpectRejected(Resign(j), StatusCode::kInvalidArgument, "payload.dig_task.extractor.tukey_c");
  j = AsJson(text_);
  j["payload"]["dig_task"]["extractor"]["min_bins"] = 12.5;
  ExpectRejected(Resign(j), StatusCode::kInvalidArgument,
                 "payload.dig_task.extractor.min_bins: expected an integer");
  j = AsJson(text_);
  j["payload"]["dig_task"]["extractor"]["ray_binning"] = 1;
  ExpectRejected(Resign(j), StatusCode::kInvalidArgument, "payload.dig_task.extractor.ray_binning");
  j = AsJson(text_);
  j["payload"]["dig_task"]["extractor"]["z_min"] = -1.0;  // the bands replace it
  ExpectRejected(Resign(j), StatusCode::kInvalidArgument,
                 "payload.dig_task.extractor.z_min: unknown field");
  j = AsJson(text_);
  j["payload"]["dig_task"]["extractor"].erase("starts");
  ExpectRejected(Resign(j), StatusCode::kNotFound, "payload.dig_task.extractor.starts: missing");
}

// A version-2 file: no discretisation (tustin), no dig_task (DigTaskParams' defaults).
TEST_F(ModelFileTest, Version2FilesStillRead) {
  Json j = AsJson(text_);
  j["version"] = 2;
  j["payload"]["observer"].erase("discretisation");
  j["payload"].erase("dig_task");
  Model back;
  Status st = ParseModel(Resign(j), "model.json", &back);
  ASSERT_TRUE(st.ok()) << st.ToString();
  EXPECT_EQ(back.observer.discretisation, ObserverDiscretisation::kTustin);
  EXPECT_EQ(DigTaskNumbers(back.dig_task), DigTaskNumbers(DigTaskParams{}));
  EXPECT_EQ(back.observer.gain, model_.observer.gain);
  // Written again, it is a v3 file with both fields.
  EXPECT_EQ(AsJson(SerializeModel(back))["version"], 3);
  EXPECT_EQ(AsJson(SerializeModel(back))["payload"]["observer"]["discretisation"], "tustin");
  // The v3 fields are unknown in a v2 file.
  Json bad = j;
  bad["payload"]["observer"]["discretisation"] = "tustin";
  ExpectRejected(Resign(bad), StatusCode::kInvalidArgument,
                 "payload.observer.discretisation: unknown field");
  bad = j;
  bad["payload"]["dig_task"] = DigTaskParamsToJson(DigTaskParams{});
  ExpectRejected(Resign(bad), StatusCode::kInvalidArgument, "payload.dig_task: unknown field");

  // The shipped example model as the v2 writer wrote it (models/example.json before v3).
  const std::string v2_path = std::string(XCV_TEST_DATA_DIR) + "/model_v2_example.json";
  std::string text;
  ASSERT_TRUE(ReadTextFile(v2_path, &text).ok());
  ASSERT_EQ(AsJson(text)["version"], 2);
  st = ReadModel(v2_path, &back);
  ASSERT_TRUE(st.ok()) << st.ToString();
  EXPECT_EQ(back.observer.discretisation, ObserverDiscretisation::kTustin);
  EXPECT_EQ(DigTaskNumbers(back.dig_task), DigTaskNumbers(DigTaskParams{}));
  EXPECT_TRUE(VerifyModel(back).ok());
}

TEST(ModelFile, MissingFileIsNamed) {
  Model m;
  const Status st = ReadModel("/nonexistent/model.json", &m);
  EXPECT_EQ(st.code(), StatusCode::kNotFound);
  EXPECT_NE(st.message().find("/nonexistent/model.json"), std::string::npos);
}

// ReadModel reads through ReadTextFile (json_io_test tests it in full): no device, no directory.
TEST(ModelFile, NonRegularFilesAreNamed) {
  Model m;
  Status st = ReadModel("/dev/null", &m);
  EXPECT_EQ(st.message(), "/dev/null: not a regular file");
  st = ReadModel(std::string(XCV_SOURCE_DIR) + "/models", &m);
  EXPECT_EQ(st.message(), std::string(XCV_SOURCE_DIR) + "/models: is a directory");
}

TEST(ModelFile, ShippedExampleModelLoads) {
  Model m;
  const Status st = ReadModel(std::string(XCV_SOURCE_DIR) + "/models/example.json", &m);
  ASSERT_TRUE(st.ok()) << st.ToString();
  EXPECT_FALSE(m.provenance.description.empty());
  std::string text;
  ASSERT_TRUE(ReadTextFile(std::string(XCV_SOURCE_DIR) + "/models/example.json", &text).ok());
  EXPECT_EQ(AsJson(text)["version"], kModelVersion);  // regenerated with the v3 writer
}

// The shipped model was trained and identified on the shipped logs: its provenance digests are
// those of `sha256sum` listings of data/logs (all logs for training, excitation.h5 for the
// dynamics). Regenerated logs without a re-shipped model fail here (session 19 added an
// attribute to every log and left the model naming the older files).
TEST(ModelFile, ShippedModelNamesTheShippedLogs) {
  const std::string logs = std::string(XCV_SOURCE_DIR) + "/data/logs/";
  const auto listing = [&logs](std::initializer_list<const char*> names) {
    std::string out;
    for (const char* name : names) {
      std::string bytes;
      EXPECT_TRUE(ReadTextFile(logs + name, &bytes).ok()) << name;
      out += Sha256Hex(bytes) + "  " + name + "\n";
    }
    return Sha256Hex(out);
  };
  Model m;
  const Status st = ReadModel(std::string(XCV_SOURCE_DIR) + "/models/dx380lc.json", &m);
  ASSERT_TRUE(st.ok()) << st.ToString();
  EXPECT_EQ(m.provenance.training_data_digest,
            listing({"dig_flat_s1.h5", "dig_flat_s2.h5", "dig_slope20_s1.h5", "dig_slope20_s2.h5",
                     "dig_slope28_s1.h5", "dig_slope28_s2.h5", "excitation.h5"}));
  EXPECT_EQ(m.dynamics.provenance.data_digest, listing({"excitation.h5"}));
}

// A model that loads gives a planner whose outputs stay finite: Init, Begin on a synthetic scan
// of flat ground with a 0.5 m pit (x = 3-11 m, z = +-1.5 m), 30 steps at the start pose.
// Returns whether the dig began.
bool ExpectDefinedPlanner(const Model& model, const std::string& what) {
  std::vector<Vec3> points;
  for (double x = 3.0; x <= 11.0; x += 0.05) {
    for (double z = -1.5; z <= 1.5; z += 0.1) {
      points.emplace_back(x, x > 5.0 && x < 8.0 && std::abs(z) < 0.8 ? -0.5 : 0.0, z);
    }
  }
  TerrainPoints scan(static_cast<Eigen::Index>(points.size()), 3);
  for (std::size_t i = 0; i < points.size(); ++i) {
    scan.row(static_cast<Eigen::Index>(i)) = points[i].transpose();
  }
  Planner planner;
  if (!planner.Init(model).ok()) return false;  // refused at set-up: defined
  PlannerInput in;
  in.theta = Vec3(0.3, -1.5, -3.0);
  if (planner.Begin(scan, in) != PlannerState::kDigging) return false;
  in.theta = planner.start_pose();
  for (int k = 1; k <= 30; ++k) {
    in.time = 0.01 * k;
    const PlannerOutput& out = planner.Step(in);
    EXPECT_TRUE(out.theta_target.allFinite() && std::isfinite(out.f_xcv) &&
                std::isfinite(out.f_modulation) && std::isfinite(out.phi))
        << what << " step " << k;
  }
  return true;
}

// Randomised structural damage behind a valid digest (a hand edit re-signed, a buggy writer):
// seeded mutations of the shipped model's payload, each re-signed so that it reaches the checks
// behind the digest. At a random node: a number becomes 0, -1, +-1e308, 1e-308, 2^63, 2.5, a
// string, null, true, [] or {}; an array loses, gains or has its element wrapped; an object
// loses a key, gains an unknown one, or becomes an array. Every mutation must come back as a
// status (never an abort or, under the sanitizers, a bad access), an error must name the file
// and a field of the payload, and a file that still loads must pass VerifyModel.
TEST(ModelFileRobustness, RandomisedDamageIsRejectedWithAFieldNamed) {
  std::string text;
  ASSERT_TRUE(ReadTextFile(std::string(XCV_SOURCE_DIR) + "/models/dx380lc.json", &text).ok());
  const Json original = AsJson(text);
  {
    Model m;
    ASSERT_TRUE(ParseModel(text, "model.json", &m).ok());
    ASSERT_TRUE(ExpectDefinedPlanner(m, "the shipped model"));  // the scan is a usable one
  }
  // Every node of the payload, as a JSON pointer.
  std::vector<Json::json_pointer> nodes;
  const std::function<void(const Json&, const Json::json_pointer&)> collect =
      [&](const Json& j, const Json::json_pointer& at) {
        nodes.push_back(at);
        if (j.is_object()) {
          for (auto it = j.begin(); it != j.end(); ++it) collect(it.value(), at / it.key());
        } else if (j.is_array()) {
          // Long arrays (weights, test vectors): a few elements stand for the rest.
          const std::size_t n = j.size();
          for (std::size_t i = 0; i<n; i += n> 8 ? n / 4 : 1) collect(j[i], at / i);
        }
      };
  collect(original["payload"], Json::json_pointer("/payload"));
  ASSERT_GT(nodes.size(), 300u);
  std::mt19937_64 rng(20261222);
  const auto pick = [&](std::size_t n) {
    return static_cast<std::size_t>(std::uniform_int_distribution<std::size_t>(0, n - 1)(rng));
  };
  const Json leaves[] = {0,   -1,  1e308,   -1e308, 1e-308,        9223372036854775807.0 + 1.0,
                         2.5, "x", nullptr, true,   Json::array(), Json::object()};
  int rejected = 0, loaded = 0, began = 0;
  for (int trial = 0; trial < 300; ++trial) {
    Json file = original;
    const Json::json_pointer at = nodes[pick(nodes.size())];
    Json& node = file[at];
    if (node.is_array() && !node.empty() && pick(2) == 0) {
      switch (pick(3)) {
        case 0:
          node.erase(pick(node.size()));
          break;
        case 1:
          node.push_back(node[0]);
          break;
        default:
          node[0] = Json::array({node[0]});
          break;
      }
    } else if (node.is_object() && !node.empty() && pick(2) == 0) {
      switch (pick(3)) {
        case 0:
          node.erase(std::next(node.begin(), static_cast<long>(pick(node.size()))));
          break;
        case 1:
          node["no_such_field"] = 1;
          break;
        default:
          node = Json::array({node});
          break;
      }
    } else {
      node = leaves[pick(std::size(leaves))];
    }
    Model m;
    const Status st = ParseModel(Resign(file), "model.json", &m);
    if (st.ok()) {
      ++loaded;
      EXPECT_TRUE(VerifyModel(m).ok()) << at.to_string();
      std::printf("model file robustness: loaded with %s = %s\n", at.to_string().c_str(),
                  DumpJson(file[at]).substr(0, 60).c_str());
      began += ExpectDefinedPlanner(m, at.to_string());
      continue;
    }
    ++rejected;
    EXPECT_EQ(st.message().rfind("model.json: ", 0), 0u) << at.to_string() << ": " << st.message();
    EXPECT_NE(st.message().find("payload"), std::string::npos)
        << at.to_string() << ": " << st.message();
  }
  std::printf(
      "model file robustness: %d damaged payloads rejected, %d still loaded (%d of them "
      "began a dig)\n",
      rejected, loaded, began);
  EXPECT_GT(rejected, 250);
}

}  // namespace
}  // namespace xcv
