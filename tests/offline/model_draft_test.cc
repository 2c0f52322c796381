// Building a model from a trajectory-model draft (xcv-model build): the shipped draft builds with
// its numbers and the paper's defaults, and the draft's own fields (dmp.steps,
// start_model.rms_residual_m) are checked.
#include "xcv/offline/model_draft.h"

#include <string>

#include <gtest/gtest.h>

#include "xcv/json_io.h"
#include "xcv/machine_config.h"
#include "xcv/model_file.h"

namespace xcv::offline {
namespace {

const std::string kDraft = std::string(XCV_SOURCE_DIR) + "/models/example_draft.json";

class ModelDraftTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_TRUE(
        LoadMachineConfig(std::string(XCV_SOURCE_DIR) + "/data/machine_dx380lc.json", &machine_)
            .ok());
    std::string text;
    ASSERT_TRUE(ReadTextFile(kDraft, &text).ok());
    ASSERT_TRUE(ParseJson(text, kDraft, &draft_).ok());
  }
  Status Build(const Json& draft) {
    Model m;
    return ModelFromDraft(DumpJson(draft), "draft.json", machine_, &m);
  }
  void ExpectRejected(const Json& draft, const std::string& message) {
    const Status st = Build(draft);
    EXPECT_EQ(st.code(), StatusCode::kInvalidArgument) << st.ToString();
    EXPECT_EQ(st.message(), message);
  }
  MachineConfig machine_;
  Json draft_;
};

// The built model carries the draft's numbers (read here from its JSON), and where the draft
// is silent the paper's: c1 = 0.03, c2 = 0.008 (Sec. III-D) and F_th = 1.5e5 N (Sec. IV-A,
// flat ground).
TEST_F(ModelDraftTest, ShippedDraftBuildsWithItsNumbersAndThePapersDefaults) {
  Model m;
  const Status st = ModelFromDraft(DumpJson(draft_), "draft.json", machine_, &m);
  ASSERT_TRUE(st.ok()) << st.ToString();
  ASSERT_FALSE(draft_["dmp"].contains("c1"));
  ASSERT_FALSE(draft_.contains("force_threshold"));
  const TrajectoryModel& t = m.trajectory;
  EXPECT_EQ(t.dmp.tau, draft_["dmp"]["tau"].get<double>());
  EXPECT_EQ(t.dmp.dt, draft_["dmp"]["dt"].get<double>());
  EXPECT_EQ(t.dmp.alpha_y, draft_["dmp"]["alpha_y"].get<double>());
  EXPECT_EQ(t.dmp.beta_y, draft_["dmp"]["beta_y"].get<double>());
  EXPECT_EQ(t.dmp.alpha_s, draft_["dmp"]["alpha_s"].get<double>());
  EXPECT_EQ(t.dmp.c1, 0.03);
  EXPECT_EQ(t.dmp.c2, 0.008);
  EXPECT_EQ(t.force_threshold.coefficients(0), 1.5e5);
  EXPECT_EQ(t.force_threshold.coefficients(1), 0.0);
  EXPECT_EQ(t.force_threshold.coefficients(2), 0.0);
  EXPECT_EQ(t.goal.x(), draft_["goal"]["position"][0].get<double>());
  EXPECT_EQ(t.goal.y(), draft_["goal"]["position"][1].get<double>());
  EXPECT_EQ(t.goal_radius, draft_["goal"]["radius"].get<double>());
  EXPECT_EQ(t.task_range.slope_max, draft_["task_range"]["slope"][1].get<double>());
  EXPECT_EQ(t.task_range.depth_min, draft_["task_range"]["depth"][0].get<double>());
  for (int r = 0; r < 2; ++r) {
    for (int c = 0; c < 3; ++c) {
      EXPECT_EQ(t.start_model.coefficients(r, c),
                draft_["start_model"]["coefficients"][r][c].get<double>());
    }
  }
  const Json& layers = draft_["mlp"]["layers"];
  EXPECT_EQ(t.mlp.w1(5, 2), layers[0]["weight"][5][2].get<double>());
  EXPECT_EQ(t.mlp.b1(63), layers[0]["bias"][63].get<double>());
  EXPECT_EQ(t.mlp.w2(15, 63), layers[1]["weight"][15][63].get<double>());
  EXPECT_EQ(t.mlp.w3(1, 0), layers[2]["weight"][1][0].get<double>());
  EXPECT_EQ(t.mlp.b3(1), layers[2]["bias"][1].get<double>());
  EXPECT_EQ(t.mlp.output_std(0), draft_["mlp"]["output_std"][0].get<double>());
  EXPECT_EQ(t.mlp.input_mean(2), draft_["mlp"]["input_mean"][2].get<double>());
  EXPECT_EQ(m.machine.name, machine_.name);
  // A given time stamp (xcv-model build --created) is the model's and its prior dynamics':
  // the same draft then gives the same file.
  Model a, b;
  ASSERT_TRUE(
      ModelFromDraft(DumpJson(draft_), "draft.json", machine_, &a, "2026-01-01T00:00:00Z").ok());
  ASSERT_TRUE(
      ModelFromDraft(DumpJson(draft_), "draft.json", machine_, &b, "2026-01-01T00:00:00Z").ok());
  EXPECT_EQ(a.provenance.created, "2026-01-01T00:00:00Z");
  EXPECT_EQ(a.dynamics.provenance.created, "2026-01-01T00:00:00Z");
  EXPECT_EQ(SerializeModel(a), SerializeModel(b));
}

// The format is checked first: a machine config given as the draft was refused for its first
// field ("arm: unknown field"), a draft of another format names both formats.
TEST_F(ModelDraftTest, AnotherFileIsNamedByItsFormat) {
  std::string text;
  ASSERT_TRUE(ReadTextFile(std::string(XCV_SOURCE_DIR) + "/data/machine_dx380lc.json", &text).ok());
  Model m;
  Status st = ModelFromDraft(text, "machine.json", machine_, &m);
  EXPECT_EQ(st.code(), StatusCode::kUnsupported);
  EXPECT_EQ(st.message(), "machine.json: format: missing: not an xcv-model-draft file");
  Json d = draft_;
  d["format"] = "xcv-model";
  d["unknown"] = 1;
  st = Build(d);
  EXPECT_EQ(st.code(), StatusCode::kUnsupported);
  EXPECT_EQ(st.message(), "draft.json: format: \"xcv-model\" is not xcv-model-draft");
}

// dmp.steps is optional; present, it must be tau / dt whatever its sign.
TEST_F(ModelDraftTest, StepsMustEqualTheNominalSteps) {
  ASSERT_EQ(draft_["dmp"]["steps"], 800);
  for (const int steps : {-1, -800, 0, 123, 801}) {
    Json d = draft_;
    d["dmp"]["steps"] = steps;
    ExpectRejected(
        d, "draft.json: dmp.steps: " + std::to_string(steps) + " does not equal tau / dt = 800");
  }
  Json d = draft_;
  d["dmp"].erase("steps");
  EXPECT_TRUE(Build(d).ok());
  d["dmp"]["steps"] = 800.0;
  const Status st = Build(d);
  EXPECT_EQ(st.message(), "draft.json: dmp.steps: expected an integer");
}

// The start model's fit residual is for the draft's reader; optional, a finite RMS >= 0.
TEST_F(ModelDraftTest, RmsResidualMustBeANonNegativeNumber) {
  ASSERT_TRUE(draft_["start_model"].contains("rms_residual_m"));
  Json d = draft_;
  d["start_model"]["rms_residual_m"] = -1.0;
  ExpectRejected(d, "draft.json: start_model.rms_residual_m: must be >= 0 [m], got -1.0");
  d["start_model"]["rms_residual_m"] = "small";
  ExpectRejected(d, "draft.json: start_model.rms_residual_m: expected a number");
  d["start_model"]["rms_residual_m"] = 0.0;
  EXPECT_TRUE(Build(d).ok());
  d["start_model"].erase("rms_residual_m");
  EXPECT_TRUE(Build(d).ok());
}

// The draft's sections are the model file's forms: their descriptions are required strings.
TEST_F(ModelDraftTest, DescriptionsAreRequiredStrings) {
  Json d = draft_;
  d["start_model"]["description"] = 1;
  ExpectRejected(d, "draft.json: start_model.description: expected a string");
  d = draft_;
  d["force_threshold"] = {{"coefficients", {1.5e5, 0.0, 0.0}}, {"min", 5e4}};
  const Status st = Build(d);
  EXPECT_EQ(st.message(), "draft.json: force_threshold.description: missing");
  d["force_threshold"]["description"] = "F_th";
  EXPECT_TRUE(Build(d).ok());
}

}  // namespace
}  // namespace xcv::offline
