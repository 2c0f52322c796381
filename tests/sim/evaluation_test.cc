// Closed-loop evaluation (issue 6): the planner of the shipped model (models/dx380lc.json, the
// main job's output on the shipped data) digs the flat training terrain once nominal and once
// modulated; the issue's targets are checked on it. XCV_EVAL_MODEL names another model file.
#include "xcv/sim/evaluation.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <limits>
#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include <gtest/gtest.h>

#include "xcv/offline/common_goal.h"
#include "xcv/offline/log.h"

#include "support/h5_edit.h"
#include "support/temp_dir.h"

namespace xcv::sim {
namespace {

const std::string kSource = XCV_SOURCE_DIR;

// The shipped model (scripts/run.sh --ship: identify, replay, train with the force threshold,
// the bucket schedule and c1 = 60, export), or the file XCV_EVAL_MODEL names. The planner runs
// with its default options (bucket schedule, start on the scanned surface).
Status BuildModel(Model* model) {
  const char* env = std::getenv("XCV_EVAL_MODEL");
  const std::string path =
      env != nullptr && *env != '\0' ? std::string(env) : kSource + "/models/dx380lc.json";
  return ReadModel(path, model);
}

EvalCase FlatCase() {
  for (EvalCase c : DefaultSuite()) {
    if (c.name == "flat") {
      c.rounds = 1;
      return c;
    }
  }
  return EvalCase{};
}

// Built once per process. ctest runs every test in its own process, so everything that needs
// the model and the closed-loop runs is one test (FlatTrainingTerrain) with one section each.
struct Fixture {
  Model model;
  EvalComparison result;
};

const Fixture& Shared() {
  static const std::unique_ptr<Fixture> f = [] {
    auto p = std::make_unique<Fixture>();
    const Status st = BuildModel(&p->model);
    EXPECT_TRUE(st.ok()) << st.ToString();
    if (!st.ok()) return p;
    const EvalCase c = FlatCase();
    p->result.case_name = c.name;
    p->result.training_like = c.training_like;
    p->result.clean = c.clean();
    Status s = RunEvalCase(p->model, c, false, EvalOptions{}, &p->result.nominal);
    EXPECT_TRUE(s.ok()) << s.ToString();
    if (s.ok()) s = RunEvalCase(p->model, c, true, EvalOptions{}, &p->result.modulated);
    EXPECT_TRUE(s.ok()) << s.ToString();
    return p;
  }();
  return *f;
}

TEST(EvaluationTest, SuitesHaveTheIssuesCases) {
  const std::vector<EvalCase> suite = DefaultSuite();
  int training = 0, obstacles = 0, clay = 0;
  for (const EvalCase& c : suite) {
    EXPECT_EQ(c.rounds, 3) << c.name;
    training += c.training_like ? 1 : 0;
    obstacles += c.clean() ? 0 : 1;
    clay += c.soil == "clay" ? 1 : 0;
  }
  EXPECT_EQ(training, 3);
  EXPECT_EQ(obstacles, 2);
  EXPECT_EQ(clay, 1);
  EXPECT_EQ(QuickSuite().size(), 3u);
}

// xcv-eval --cases: the named cases in the list's order; an empty list or name, an unknown
// name and a name given twice are errors naming --cases (they ran 0 cases, or one twice).
TEST(EvaluationTest, SelectCasesTakesEachNamedCaseOnce) {
  const std::vector<EvalCase> suite = QuickSuite();
  std::vector<EvalCase> picked;
  ASSERT_TRUE(SelectCases(suite, "quick", "rock,flat", &picked).ok());
  ASSERT_EQ(picked.size(), 2u);
  EXPECT_EQ(picked[0].name, "rock");
  EXPECT_EQ(picked[1].name, "flat");
  for (const auto& [names, message] : std::vector<std::pair<std::string, std::string>>{
           {",", "--cases: empty case name in \",\""},
           {"", "--cases: empty case name in \"\""},
           {"flat,", "--cases: empty case name in \"flat,\""},
           {"slope20,slope20", "--cases: slope20 given twice"},
           {"flat,slope24", "--cases: no case \"slope24\" in suite quick"}}) {
    std::vector<EvalCase> out = picked;
    const Status st = SelectCases(suite, "quick", names, &out);
    EXPECT_EQ(st.code(), StatusCode::kInvalidArgument) << names;
    EXPECT_EQ(st.message().rfind(message, 0), 0u) << st.message();
    EXPECT_EQ(out.size(), 2u) << "unchanged on error";
  }
}

// xcv-eval's overrides obey the model file's rules and name the option; a failed override
// changes nothing (negative and NaN values were ignored, inf made every Begin fail).
TEST(EvaluationTest, ModelOverridesFollowTheModelFilesRules) {
  Model model;
  ASSERT_TRUE(BuildModel(&model).ok());
  const double inf = std::numeric_limits<double>::infinity(), nan = std::nan("");
  struct Bad {
    ModelOverride o;
    std::string message;
  };
  const Bad bad[] = {
      {{"--c1", "dmp.c1", -60.0}, "--c1: -60: dmp.c1: must be in [0, 1000]"},
      {{"--c1", "dmp.c1", 1e300}, "--c1: 1e+300: dmp.c1: must be in [0, 1000]"},
      {{"--c1", "dmp.c1", inf}, "--c1: inf is not a finite number"},
      {{"--c2", "dmp.c2", -1.0}, "--c2: -1: dmp.c2: must be in [0, 1000]"},
      {{"--c2", "dmp.c2", nan}, "--c2: nan is not a finite number"},
      {{"--force-lead", "planner.force_lead", -1.0},
       "--force-lead: -1: planner.force_lead: must be in [0, 1] s"},
      {{"--force-lead", "planner.force_lead", 2.0},
       "--force-lead: 2: planner.force_lead: must be in [0, 1] s"},
      {{"--force-lead-filter", "planner.force_lead_filter", nan},
       "--force-lead-filter: nan is not a finite number"},
      {{"--force-blend", "planner.force_blend", nan}, "--force-blend: nan is not a finite number"},
      {{"--modulation-onset", "planner.modulation_onset", nan},
       "--modulation-onset: nan is not a finite number"},
      {{"--recovery-time", "planner.recovery_time", -1.0},
       "--recovery-time: -1: planner.recovery_time: must be 0 (off) or in [0.05, 10] s"},
      {{"--recovery-band", "planner.recovery_band", nan},
       "--recovery-band: nan is not a finite number"},
      {{"--min-cut-area", "planner.min_cut_area", -1.0},
       "--min-cut-area: -1: planner.min_cut_area: must be 0 (off) or in [0.1, 10] m^2"},
      {{"--bucket-rate", "planner.max_bucket_rate", -1.0},
       "--bucket-rate: -1: planner.max_bucket_rate: must be in [0, 10] rad/s (0: no limit)"},
      // 1e300 was taken: no limit, where 0 says so.
      {{"--bucket-rate", "planner.max_bucket_rate", 1e300},
       "--bucket-rate: 1e+300: planner.max_bucket_rate: must be in [0, 10] rad/s (0: no limit)"},
      {{"--x", "planner.modulation", 1.0},
       "--x: planner.modulation is not a model number that can be overridden"},
      {{"--x", "dmp.alpha_y", 1.0},
       "--x: dmp.alpha_y is not a model number that can be overridden"},
      {{"--tau", "dmp.tau", -1.0}, "--tau: -1: dmp.tau: must be >= 1 s"},
      // A 1-step dig (reported as a 0.01 s cycle at 100 % fill before).
      {{"--tau", "dmp.tau", 0.01}, "--tau: 0.01: dmp.tau: must be >= 1 s"},
      {{"--tau", "dmp.tau", 25.0},
       "--tau: 25: dmp.tau: must be at most 20 s (the planner's 2000 steps of dmp.dt)"},
  };
  for (const Bad& b : bad) {
    Model m = model;
    const Status st = ApplyModelOverrides({b.o}, &m);
    EXPECT_EQ(st.code(), StatusCode::kInvalidArgument) << b.o.option;
    EXPECT_EQ(st.message(), b.message);
    EXPECT_EQ(m.trajectory.dmp.c1, model.trajectory.dmp.c1);
    EXPECT_EQ(m.planner.force_lead, model.planner.force_lead);
  }
  // A rule between two fields: the onset alone below the model's recovery band is refused;
  // with a band below it, both apply.
  ASSERT_GT(model.planner.recovery_band, 0.5);
  Model m = model;
  Status st = ApplyModelOverrides({{"--modulation-onset", "planner.modulation_onset", 0.5}}, &m);
  EXPECT_EQ(st.message(),
            "--modulation-onset 0.5: planner.recovery_band: must be in [0, modulation_onset = "
            "0.5]");
  st = ApplyModelOverrides({{"--modulation-onset", "planner.modulation_onset", 0.5},
                            {"--recovery-band", "planner.recovery_band", 0.4},
                            {"--c1", "dmp.c1", 0.0},
                            {"--bucket-rate", "planner.max_bucket_rate", 0.0},
                            {"--tau", "dmp.tau", 12.0}},
                           &m);
  ASSERT_TRUE(st.ok()) << st.ToString();
  EXPECT_EQ(m.planner.modulation_onset, 0.5);
  EXPECT_EQ(m.planner.recovery_band, 0.4);
  EXPECT_EQ(m.trajectory.dmp.c1, 0.0);
  EXPECT_EQ(m.planner.max_bucket_rate, 0.0);
  EXPECT_EQ(m.trajectory.dmp.tau, 12.0);
  EXPECT_EQ(m.trajectory.dmp.NominalSteps(), 1200);
  EXPECT_EQ(m.trajectory.dmp.c2, model.trajectory.dmp.c2);
  EXPECT_EQ(m.planner.force_lead, model.planner.force_lead);
}

// Target: no fault on a clean terrain; the planner finishes its plan (tau = 8 s).
void NoFaultOnCleanTrainingTerrain([[maybe_unused]] const Model* model,
                                   const EvalComparison* result) {
  for (const EvalRun* run : {&result->nominal, &result->modulated}) {
    const EvalRound& r = run->rounds[0];
    EXPECT_TRUE(r.begun);
    EXPECT_FALSE(r.fault) << r.reason;
    EXPECT_FALSE(r.retreat) << r.reason;
    EXPECT_FALSE(r.timed_out);
    EXPECT_EQ(r.end_state, "done");
    EXPECT_NEAR(r.cycle_time, model->trajectory.dmp.tau, 0.02);
    EXPECT_TRUE(r.in_range);
    // The round reports the plan's cut and the minimum cut's deepening of it.
    EXPECT_GT(r.plan_cut_area, 0.5);
    if (r.plan_cut_area >= model->planner.min_cut_area) {
      EXPECT_EQ(r.plan_deepening, 0.0);
    } else {  // the offset [m] that makes the plan cut the minimum, at most 0.3 m
      EXPECT_GT(r.plan_deepening, 0.0);
      EXPECT_LE(r.plan_deepening, 0.3);
    }
  }
}

// Target: bucket fill >= 90 % of rated on a training terrain (measured: 100 % in both modes).
void FillsTheBucketOnTrainingTerrain([[maybe_unused]] const Model* model,
                                     const EvalComparison* result) {
  EXPECT_GE(result->nominal.rounds[0].fill, 0.90);
  EXPECT_GE(result->modulated.rounds[0].fill, 0.90);
  EXPECT_LE(result->modulated.rounds[0].fill, 1.0 + 1e-9);  // spill beyond rated
}

// Target: modulated peak <= 1.15 F_th. Round 1 on flat ground, shipped model (the experts'
// bucket schedule, c1 = 60, start on the scanned surface): measured 0.95 F_th in both modes
// (met); over three rounds it is not (ThreeRoundsOnFlatGround, docs/evaluation.md).
void ModulatedPeakWithinTarget([[maybe_unused]] const Model* model, const EvalComparison* result) {
  const double peak = result->modulated.peak_ratio();
  EXPECT_LE(peak, 1.15);
  EXPECT_LE(peak, result->nominal.peak_ratio());
}

// Target: accumulated excess at least 4x lower modulated than nominal. Round 1 on flat ground
// stays below F_th in both modes (measured: no excess in either), which meets it, but as 0 <= 0:
// what can fail here is a modulated dig that adds an excess the nominal one does not have; the
// ratio itself is asserted where the nominal rounds exceed F_th (ThreeRoundsOnFlatGround).
void ExcessRatioWithinTarget([[maybe_unused]] const Model* model, const EvalComparison* result) {
  EXPECT_LE(result->modulated.excess(), result->nominal.excess() / 4.0);
}

// The metrics agree with the traces they come from, and the observer sees the true force.
void MetricsMatchTraces([[maybe_unused]] const Model* model, const EvalComparison* result) {
  for (const EvalRun* run : {&result->nominal, &result->modulated}) {
    const EvalRound& r = run->rounds[0];
    const EvalTrace& t = r.trace;
    const std::size_t n = t.time.size();
    ASSERT_GT(n, 800u);
    ASSERT_EQ(t.f_true.size(), n);
    ASSERT_EQ(t.f_observed.size(), n);
    ASSERT_EQ(t.f_modulation.size(), n);
    // The force lead only ever adds (xcv/force_lead.h).
    for (std::size_t i = 0; i < n; ++i) ASSERT_GE(t.f_modulation[i], t.f_observed[i]) << i;
    ASSERT_EQ(t.tooth_x.size(), n);
    double peak = 0.0, excess = 0.0, above = 0.0;
    for (std::size_t i = 0; i < n; ++i) {
      peak = std::max(peak, t.f_true[i]);
      const double e = t.f_true[i] - t.f_threshold[i];
      if (e > 0.0) {
        excess += e * 0.01;
        above += 0.01;
      }
    }
    EXPECT_DOUBLE_EQ(peak, r.peak_true);
    EXPECT_NEAR(excess, r.excess_true, 1e-9);
    EXPECT_NEAR(above, r.time_above_true, 1e-9);
    // The hold after the dig: hold_time of samples, the tooth at rest.
    EXPECT_NEAR(t.time.back() - r.cycle_time, EvalOptions{}.hold_time, 0.011);
    // Observer vs truth: peaks within 10 % (the observer's low pass; the shipped period-mean
    // 5 Hz observer read the suite's flat rounds within 1-4 %; 40 % before).
    EXPECT_NEAR(r.peak_observed, r.peak_true, 0.1 * r.peak_true);
    EXPECT_EQ(r.f_threshold,
              model->trajectory.force_threshold.Predict(TaskParams{r.slope, r.depth}) / 1e5);
    // The true payload at the end is the bucket's soil: its volume times loam's density, and
    // the fill that volume over the rated capacity.
    EXPECT_NEAR(r.payload_true, r.fill_volume * 1850.0, 1e-6);
    EXPECT_NEAR(r.fill, r.fill_volume / model->machine.bucket.rated_capacity, 1e-12);
  }
}

void ReportAndTargets([[maybe_unused]] const Model* model, const EvalComparison* result) {
  const std::vector<EvalComparison> results = {*result};
  const std::vector<EvalCheck> checks = CheckTargets(results);
  ASSERT_EQ(checks.size(), 4u);  // peak, excess, fill (training-like), faults (clean)
  // Round 1 on flat ground meets all four (with no excess in either mode, the excess check
  // passes although the ratio is 1).
  for (const EvalCheck& k : checks) EXPECT_TRUE(k.pass) << k.target << " = " << k.value;
  const Json j = EvalReportToJson(results, checks);
  EXPECT_EQ(j["format"], "xcv-eval-report");
  ASSERT_EQ(j["cases"].size(), 1u);
  EXPECT_EQ(j["cases"][0]["modulated"]["rounds"].size(), 1u);
  EXPECT_DOUBLE_EQ(j["cases"][0]["nominal"]["excess"].get<double>(), result->nominal.excess());
  EXPECT_NE(EvalTable(results).find("flat"), std::string::npos);
}

// Traces of a run where one round's Begin failed (no plan, no samples) are still written: the
// failed round keeps its attributes and terrain profiles. (It was refused as an empty dataset.)
void TracesWithARoundThatDidNotBegin([[maybe_unused]] const Model* model,
                                     const EvalComparison* result) {
  EvalComparison c = *result;
  EvalRound failed;
  failed.round = 2;
  failed.end_state = "fault";
  failed.reason = "start_unreachable";
  failed.fault = true;
  failed.profile_x = c.nominal.rounds[0].profile_x;
  failed.profile_before = c.nominal.rounds[0].profile_after;
  failed.profile_after = failed.profile_before;
  c.nominal.rounds.push_back(failed);
  const std::string path = testing::TestTempDir("evaluation") + "/traces.h5";
  std::string image;
  const Status st = EvalTracesImage(path, {c}, &image);
  ASSERT_TRUE(st.ok()) << st.ToString();
  ASSERT_TRUE(WriteFileAtomic(path, image).ok());
  // Read back: the failed round's group, its attributes and its profile are in the file.
  testing::H5Id f(H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose);
  ASSERT_GE(f.id, 0);
  const std::string g = "cases/" + c.case_name + "/nominal/round_2";
  ASSERT_GT(H5Lexists(f.id, ("cases/" + c.case_name).c_str(), H5P_DEFAULT), 0);
  ASSERT_GT(H5Lexists(f.id, ("cases/" + c.case_name + "/nominal").c_str(), H5P_DEFAULT), 0);
  ASSERT_GT(H5Lexists(f.id, g.c_str(), H5P_DEFAULT), 0);
  for (const char* a : {"begun", "end_state", "reason"}) {
    EXPECT_GT(H5Aexists_by_name(f.id, g.c_str(), a, H5P_DEFAULT), 0) << a;
  }
  testing::H5Id d(H5Dopen2(f.id, (g + "/profile_x").c_str(), H5P_DEFAULT), H5Dclose);
  ASSERT_GE(d.id, 0);
  testing::H5Id space(H5Dget_space(d.id), H5Sclose);
  hsize_t n = 0;
  ASSERT_EQ(H5Sget_simple_extent_dims(space.id, &n, nullptr), 1);
  EXPECT_EQ(n, failed.profile_x.size());
  EXPECT_LE(H5Lexists(f.id, (g + "/time").c_str(), H5P_DEFAULT), 0);  // no samples, no trace
}

// The run's aggregates over hand-made rounds: tracking is the mean over the rounds that began,
// the payload error the mean |weighed - true| over those whose weigher filled its window (NaN,
// JSON null and "-" in the table if none did); the table carries both tables' columns.
TEST(EvaluationTest, AggregatesOverTheRoundsThatBeganAndWereWeighed) {
  EvalRound weighed, unweighed, failed;
  weighed.round = 1;
  weighed.begun = true;
  weighed.payload_ready = true;
  weighed.payload_true = 1000.0;
  weighed.payload_weighed = 1012.0;
  weighed.tracking_rms = 0.1;
  weighed.time_above_true = 0.25;
  unweighed = weighed;
  unweighed.round = 2;
  unweighed.payload_ready = false;
  unweighed.payload_weighed = 0.0;  // a weigher that never filled: not counted
  unweighed.tracking_rms = 0.3;
  unweighed.time_above_true = 0.5;
  failed.round = 3;  // Begin failed: in no aggregate
  failed.tracking_rms = 9.0;
  failed.payload_ready = true;
  failed.payload_weighed = 1e6;
  EvalComparison c;
  c.case_name = "made";
  c.nominal.rounds = {weighed, unweighed, failed};
  c.modulated.rounds = {unweighed};
  c.modulated.modulation = true;
  EXPECT_DOUBLE_EQ(c.nominal.mean_tracking_rms(), 0.2);
  EXPECT_DOUBLE_EQ(c.nominal.mean_payload_error(), 12.0);
  EXPECT_EQ(c.nominal.payload_weighed_rounds(), 1);
  EXPECT_DOUBLE_EQ(c.nominal.time_above(), 0.75);
  EXPECT_TRUE(std::isnan(c.modulated.mean_payload_error()));
  EXPECT_EQ(c.modulated.payload_weighed_rounds(), 0);
  const Json j = EvalReportToJson({c}, {});
  EXPECT_DOUBLE_EQ(j["cases"][0]["nominal"]["mean_payload_error"].get<double>(), 12.0);
  EXPECT_DOUBLE_EQ(j["cases"][0]["nominal"]["mean_tracking_rms"].get<double>(), 0.2);
  EXPECT_TRUE(j["cases"][0]["modulated"]["mean_payload_error"].is_null());
  // The suite's summary over every round of every case (here one case, twice).
  const Json twice = EvalReportToJson({c, c}, {});
  EXPECT_DOUBLE_EQ(twice["summary"]["time_above_nominal"].get<double>(), 1.5);
  EXPECT_DOUBLE_EQ(twice["summary"]["mean_payload_error_nominal"].get<double>(), 12.0);
  EXPECT_DOUBLE_EQ(twice["summary"]["mean_tracking_rms_nominal"].get<double>(), 0.2);
  EXPECT_TRUE(twice["summary"]["mean_payload_error_modulated"].is_null());
  EXPECT_EQ(twice["summary"]["faults"].get<int>(), 2);  // the failed Begin, twice
  const std::string table = EvalTable({c});
  for (const char* want :
       {"above F_th [s]", "payload err [kg]", "tracking RMS [m]", "|     0.75     0.50 |",
        "|       12        - |", "|      0.200      0.300 |", "\nall        |"}) {
    EXPECT_NE(table.find(want), std::string::npos) << want << "\n" << table;
  }
}

// The verdict behind xcv-eval's "targets: N missed": each target at its bound passes and just
// past it fails, by hand-made rounds whose aggregates are known; checks apply where the issue
// says (fill on training-like cases, faults on clean ones).
TEST(EvaluationTest, CheckTargetsFailsEachTargetJustPastItsBound) {
  const auto round = [](double peak, double excess, double fill, bool fault) {
    EvalRound r;
    r.begun = true;
    r.f_threshold = 2.0;  // a power of two: the ratios are the numbers given, exactly
    r.peak_true = peak * 2.0;
    r.excess_true = excess;
    r.fill = fill;
    r.fault = fault;
    return r;
  };
  const auto made = [&](const std::string& name, double peak, double nominal_excess, double excess,
                        double fill, bool fault) {
    EvalComparison c;
    c.case_name = name;
    c.training_like = true;
    c.clean = true;
    c.nominal.rounds = {round(2.0, nominal_excess, 0.95, false)};
    c.modulated.modulation = true;
    // Two rounds: the peak is the larger, the excess the sum.
    c.modulated.rounds = {round(peak, 0.5 * excess, fill, fault),
                          round(0.5 * peak, 0.5 * excess, fill, false)};
    return c;
  };
  const EvalTargets t;  // 1.15, 4, 0.90
  const std::vector<EvalComparison> cases = {
      made("at_bounds", 1.15, 4.0, 1.0, 0.90, false),
      made("peak", 1.151, 4.0, 1.0, 0.95, false),
      made("excess", 1.0, 3.99, 1.0, 0.95, false),
      made("fill", 1.0, 4.0, 1.0, 0.95, false),
      made("fault", 1.0, 4.0, 1.0, 0.95, true),
      made("no_excess", 1.0, 0.0, 0.0, 0.95, false),     // neither run exceeds: met
      made("nominal_none", 1.0, 0.0, 0.1, 0.95, false),  // only the modulated: ratio 0
  };
  std::vector<EvalComparison> with_fill = cases;
  with_fill[3].modulated.rounds[1].fill = 0.848;  // the mean, 0.899, fails; the first round not
  const std::vector<EvalCheck> checks = CheckTargets(with_fill, t);
  ASSERT_EQ(checks.size(), 4 * cases.size());
  const std::map<std::string, std::string> fails = {{"peak", "modulated peak / F_th"},
                                                    {"excess", "excess nominal / modulated"},
                                                    {"fill", "modulated mean fill"},
                                                    {"fault", "faults (both modes)"},
                                                    {"nominal_none", "excess nominal / modulated"}};
  for (const EvalCheck& c : checks) {
    const auto it = fails.find(c.case_name);
    const bool want = it == fails.end() || it->second != c.target;
    EXPECT_EQ(c.pass, want) << c.case_name << ": " << c.target << " " << c.value;
  }
  EXPECT_NEAR(checks[0].value, 1.15, 1e-12);           // the larger round's peak
  EXPECT_NEAR(checks[1].value, 4.0, 1e-12);            // nominal / the sum of the modulated rounds
  EXPECT_NEAR(checks[4 * 3 + 2].value, 0.899, 1e-12);  // the mean over the rounds
  EXPECT_EQ(checks[3].value, 0.0);
  // A nominal fault fails a clean case too; neither fill nor faults apply off their kinds.
  EvalComparison nominal_fault = cases[0];
  nominal_fault.nominal.rounds[0].fault = true;
  EvalComparison obstacle = with_fill[3];  // its fill would fail on a training terrain
  obstacle.training_like = false;
  obstacle.clean = false;
  obstacle.modulated.rounds[0].fault = true;
  const std::vector<EvalCheck> more = CheckTargets({nominal_fault, obstacle}, t);
  ASSERT_EQ(more.size(), 6u);
  EXPECT_FALSE(more[3].pass);
  EXPECT_EQ(more[3].value, 1.0);
  for (std::size_t k = 4; k < more.size(); ++k) EXPECT_TRUE(more[k].pass) << more[k].target;
}

TEST(EvaluationTest, FlatTrainingTerrain) {
  const Fixture& f = Shared();
  ASSERT_EQ(f.result.nominal.rounds.size(), 1u);
  ASSERT_EQ(f.result.modulated.rounds.size(), 1u);
  const Model* m = &f.model;
  const EvalComparison* r = &f.result;
  {
    SCOPED_TRACE("no fault on a clean terrain");
    NoFaultOnCleanTrainingTerrain(m, r);
  }
  {
    SCOPED_TRACE("fill on a training terrain");
    FillsTheBucketOnTrainingTerrain(m, r);
  }
  {
    SCOPED_TRACE("modulated peak");
    ModulatedPeakWithinTarget(m, r);
  }
  {
    SCOPED_TRACE("excess ratio");
    ExcessRatioWithinTarget(m, r);
  }
  {
    SCOPED_TRACE("metrics vs traces");
    MetricsMatchTraces(m, r);
  }
  {
    SCOPED_TRACE("report");
    ReportAndTargets(m, r);
  }
  {
    SCOPED_TRACE("traces with a round that did not begin");
    TracesWithARoundThatDidNotBegin(m, r);
  }
}

// Three consecutive rounds on flat ground, nominal and modulated.
// Target: no fault on a clean terrain, over consecutive rounds. The nominal plan's third round on
// flat ground ends its drag with the bucket asked to open past its stop; the planner rides at the
// nearest reachable angle (NearestReachablePhi) instead of faulting (target_unreachable before).
// Shipped model (the experts' bucket schedule, c1 = 60, start on the scanned surface, force lead
// 0.1 s, force blend 0.5, modulation from 0.9 F_th, recovery 0.5 s below 0.6 F_th, minimum cut
// 1.46 m^2 as an offset), measured: modulated peak 1.02 F_th (target 1.15: met; nominal 1.64),
// excess 0.001 vs 0.598 x 1e5 N s nominal (target 4x: met), fill 100 % in every round of both
// modes. Asserted: the peak, excess and fill targets. Without the lead (planner.force_lead = 0,
// eq. 12 on F_xcv) the same model peaks at 1.20 F_th with 0.042 x 1e5 N s; with the Sec. III-C
// rule instead of the schedule (PlannerOptions::bucket_rule) at 1.14 F_th with 0.027 x 1e5 N s
// and fills 82 %:
// the shipped planner must beat both.
TEST(EvaluationTest, ThreeRoundsOnFlatGround) {
  Model model;
  const Status st = BuildModel(&model);
  ASSERT_TRUE(st.ok()) << st.ToString();
  EvalCase c = FlatCase();
  c.rounds = 3;
  EvalOptions options;
  options.traces = false;
  EvalRun nominal, modulated;
  ASSERT_TRUE(RunEvalCase(model, c, false, options, &nominal).ok());
  ASSERT_TRUE(RunEvalCase(model, c, true, options, &modulated).ok());
  for (const EvalRun* run : {&nominal, &modulated}) {
    ASSERT_EQ(run->rounds.size(), 3u);
    // A round may end in a retreat (force above retreat_factor F_th, the planner's defined
    // answer), never in a fault.
    for (const EvalRound& r : run->rounds) {
      EXPECT_TRUE(r.begun) << "round " << r.round << ": " << r.reason;
      EXPECT_FALSE(r.fault) << "round " << r.round << ": " << r.reason;
      EXPECT_TRUE(r.end_state == "done" || (r.end_state == "retreat" && r.reason == "force_limit"))
          << "round " << r.round << ": " << r.end_state << " " << r.reason;
      // The planner's ground from the scan against the simulator's terrain over x = 4.7-10 m
      // (the ground the scanner's rings reach): within centimetres on the flat ground of round
      // 1; on a trench the same, except the near wall's shadow, where the scan's profile runs
      // along the ray over the wall's edge (measured 0.33-0.62 m above the wall).
      ASSERT_EQ(r.profile_scanned.size(), r.profile_x.size());
      std::vector<double> error;
      for (std::size_t i = 0; i < r.profile_x.size(); ++i) {
        if (r.profile_x[i] > 4.7 && r.profile_x[i] < 10.0) {
          error.push_back(r.profile_scanned[i] - r.profile_before[i]);
        }
      }
      ASSERT_GT(error.size(), 100u);
      const double above = *std::max_element(error.begin(), error.end());
      for (double& e : error) e = std::abs(e);
      EXPECT_LT(offline::Median(&error), 0.05) << "round " << r.round;
      if (r.round == 1) {
        EXPECT_LT(*std::max_element(error.begin(), error.end()), 0.05);
      } else {
        EXPECT_GT(above, 0.25) << "round " << r.round;
      }
    }
  }
  std::printf(
      "evaluation: flat x3 peak %.3f / %.3f F_th, excess %.3f / %.3f (nominal / modulated)\n",
      nominal.peak_ratio(), modulated.peak_ratio(), nominal.excess(), modulated.excess());
  EXPECT_LT(modulated.excess(), nominal.excess() / 4.0);
  EXPECT_LE(modulated.peak_ratio(), 1.15);
  EXPECT_GE(modulated.mean_fill(), 0.9);
  // The same three rounds, modulated, without one of the planner's additions.
  const auto without = [&](const char* what, auto change) {
    Model m = model;
    change(&m.planner);
    EvalRun run;
    EXPECT_TRUE(RunEvalCase(m, c, true, options, &run).ok());
    std::printf(
        "evaluation: flat x3 modulated without the %s: peak %.3f F_th, excess %.3f, "
        "fill %.2f\n",
        what, run.peak_ratio(), run.excess(), run.mean_fill());
    return run;
  };
  ASSERT_GT(model.planner.force_lead, 0.0);
  const EvalRun paper = without("force lead", [](PlannerParams* p) { p->force_lead = 0.0; });
  EXPECT_LT(modulated.peak_ratio(), paper.peak_ratio());
  EXPECT_LE(modulated.excess(), paper.excess());  // both 0 with the tracking relief
  ASSERT_GT(model.planner.tracking_relief, 0.0);
  const EvalRun held =
      without("tracking relief", [](PlannerParams* p) { p->tracking_relief = 0.0; });
  EXPECT_LT(modulated.peak_ratio(), held.peak_ratio());
  ASSERT_GE(model.trajectory.bucket_schedule.knots, 2);
  options.planner.bucket_rule = true;
  EvalRun rule;
  ASSERT_TRUE(RunEvalCase(model, c, true, options, &rule).ok());
  std::printf(
      "evaluation: flat x3 modulated, Sec. III-C rule: peak %.3f F_th, excess %.3f, fill "
      "%.2f\n",
      rule.peak_ratio(), rule.excess(), rule.mean_fill());
  EXPECT_LT(modulated.peak_ratio(), rule.peak_ratio());
  EXPECT_LT(modulated.excess(), rule.excess());
  EXPECT_GT(modulated.mean_fill(), rule.mean_fill());
}

// EvalOptions::expert_terrains: each round of a training terrain starts from the ground its
// expert had (the log's truth/terrain_profile), not from the planner's previous round.
TEST(EvaluationTest, ExpertTerrainsStartEachRoundFromTheExpertsGround) {
  Model model;
  ASSERT_TRUE(BuildModel(&model).ok());
  EvalCase c = FlatCase();
  c.rounds = 2;
  EvalOptions options;
  options.expert_terrains = kSource + "/data/logs";
  EvalRun run;
  const Status st = RunEvalCase(model, c, false, options, &run);
  ASSERT_TRUE(st.ok()) << st.ToString();
  offline::LogFile expert_log;
  ASSERT_TRUE(
      offline::ReadLog(kSource + "/data/logs/dig_flat_s1.h5", model.machine, &expert_log).ok());
  ASSERT_EQ(run.rounds.size(), 2u);
  for (std::size_t k = 0; k < 2; ++k) {
    const auto& truth = expert_log.cycles[k].truth;
    const EvalRound& r = run.rounds[k];
    double worst = 0.0;
    for (std::size_t i = 0; i < r.profile_x.size(); ++i) {
      // The log's profile is linear between its 5 cm samples.
      const double x = r.profile_x[i];
      std::size_t j = 1;
      while (j + 1 < truth.terrain_profile_x.size() && truth.terrain_profile_x[j] < x) ++j;
      const double x0 = truth.terrain_profile_x[j - 1], x1 = truth.terrain_profile_x[j];
      const double w = std::clamp((x - x0) / (x1 - x0), 0.0, 1.0);
      const double h = truth.terrain_profile_y[j - 1] +
                       (truth.terrain_profile_y[j] - truth.terrain_profile_y[j - 1]) * w;
      worst = std::max(worst, std::abs(r.profile_before[i] - h));
    }
    // Within the grid's re-interpolation (2 cm nodes under 5 cm samples, steep trench walls).
    EXPECT_LT(worst, 0.03) << "round " << k + 1;
    // The expert's own round on this ground, from its log.
    double peak = 0.0, mass = 0.0;
    for (Eigen::Index i = 0; i < truth.soil_force.rows(); ++i) {
      peak = std::max(peak, std::hypot(truth.soil_force(i, 0), truth.soil_force(i, 1)) / 1e5);
    }
    for (double m : truth.bucket_soil_mass) mass = std::max(mass, m);
    EXPECT_DOUBLE_EQ(r.expert_peak, peak) << "round " << k + 1;
    EXPECT_NEAR(r.expert_fill, mass / (1850.0 * model.machine.bucket.rated_capacity), 1e-12);
  }
  // Without the option there is no expert to compare with.
  EXPECT_TRUE(std::isnan(EvalRound{}.expert_peak));
  // Round 2 starts from the expert's ground, not from what the planner's round 1 left.
  const double changed = (Eigen::Map<const Eigen::VectorXd>(
                              run.rounds[1].profile_before.data(),
                              static_cast<Eigen::Index>(run.rounds[1].profile_before.size())) -
                          Eigen::Map<const Eigen::VectorXd>(
                              run.rounds[0].profile_after.data(),
                              static_cast<Eigen::Index>(run.rounds[0].profile_after.size())))
                             .cwiseAbs()
                             .maxCoeff();
  EXPECT_GT(changed, 0.1);
  // A directory without the case's log is an error naming the file.
  options.expert_terrains = testing::TestTempDir("no_logs");
  const Status bad = RunEvalCase(model, c, false, options, &run);
  EXPECT_FALSE(bad.ok());
  EXPECT_NE(bad.ToString().find("dig_flat_s1.h5"), std::string::npos) << bad.ToString();
  // The case's log of other ground or soil is refused, named (a slope20 log under the flat name
  // ran the flat case on slope20 ground; a clay dig was compared with the loam case).
  const std::string dir = testing::TestTempDir("other_ground");
  const std::string copy = dir + "/dig_flat_s1.h5";
  for (const auto& [attribute, value] : {std::pair{"terrain", "slope20"}, {"soil", "clay"}}) {
    std::filesystem::copy_file(kSource + "/data/logs/dig_flat_s1.h5", copy,
                               std::filesystem::copy_options::overwrite_existing);
    testing::SetStringAttribute(copy, "cycles/flat_s1_r1", attribute, value);
    options.expert_terrains = dir;
    const Status other = RunEvalCase(model, c, false, options, &run);
    EXPECT_EQ(other.code(), StatusCode::kInvalidArgument) << attribute;
    EXPECT_NE(other.message().find(std::string("cycle flat_s1_r1: ") + attribute + " \"" + value +
                                   "\", not the case's"),
              std::string::npos)
        << other.message();
  }
  // Round 1 of the case digs the expert's round 1 ground: a cycle of another round refused.
  std::filesystem::copy_file(kSource + "/data/logs/dig_flat_s1.h5", copy,
                             std::filesystem::copy_options::overwrite_existing);
  const long long round = 2;
  testing::SetAttribute(copy, "cycles/flat_s1_r1", "round", H5T_STD_I64LE, H5T_NATIVE_LLONG,
                        &round);
  const Status reordered = RunEvalCase(model, c, false, options, &run);
  EXPECT_EQ(reordered.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(reordered.message().find("cycle flat_s1_r1 is round 2, not the case's round 1"),
            std::string::npos)
      << reordered.message();
}

// EvalOptions::command_delay: the machine drives toward each target `command_delay` periods
// after the planner gave it. Nominal (the planner's targets are then a function of time alone:
// no coupling), the first 0.6 s of the flat round with and without a 50 ms delay: the planner
// gives the same targets, and the true tooth leaves its start 5 periods later.
// The first 0.6 s of a dig, no hold: what the delay and rate-filter tests look at.
EvalOptions StartOfDig() {
  EvalOptions options;
  options.hold_time = 0.0;
  options.max_dig_time = 0.6;
  return options;
}

TEST(EvaluationTest, CommandDelayHoldsTheTargetsBackByWholePeriods) {
  Model model;
  ASSERT_TRUE(BuildModel(&model).ok());
  EvalOptions options = StartOfDig();
  const auto departure = [](const EvalTrace& t, double distance) {
    for (std::size_t k = 0; k < t.time.size(); ++k) {
      if (std::hypot(t.tooth_x[k] - t.tooth_x[0], t.tooth_y[k] - t.tooth_y[0]) > distance) {
        return static_cast<int>(k);
      }
    }
    return -1;
  };
  EvalRun prompt, late;
  ASSERT_TRUE(RunEvalCase(model, FlatCase(), false, options, &prompt).ok());
  options.command_delay = 5;
  ASSERT_TRUE(RunEvalCase(model, FlatCase(), false, options, &late).ok());
  const EvalTrace& a = prompt.rounds.at(0).trace;
  const EvalTrace& b = late.rounds.at(0).trace;
  ASSERT_EQ(a.time.size(), b.time.size());
  ASSERT_GE(a.time.size(), 60u);
  for (std::size_t k = 0; k < a.time.size(); ++k) {
    ASSERT_NEAR(a.target_x[k], b.target_x[k], 1e-9) << k;
    ASSERT_NEAR(a.target_y[k], b.target_y[k], 1e-9) << k;
  }
  // The machine sat 5 periods longer with its noise, so a single crossing may come a period
  // off (measured: 5 to 6): the median over the crossings is the delay.
  std::vector<double> lag;
  for (const double distance : {0.005, 0.01, 0.02, 0.03, 0.04, 0.05}) {
    const int k0 = departure(a, distance);
    const int k5 = departure(b, distance);
    ASSERT_GT(k0, 0) << distance;
    ASSERT_GT(k5, 0) << distance;
    std::printf("evaluation: the tooth %.3f m from its start after %d / %d periods\n", distance, k0,
                k5);
    lag.push_back(k5 - k0);
  }
  EXPECT_EQ(offline::Median(&lag), 5.0);
  // The delay line has room for kMaxCommandDelay periods and no more.
  std::string why;
  options.command_delay = EvalOptions::kMaxCommandDelay;
  EXPECT_TRUE(options.IsValid(&why)) << why;
  for (const int bad : {-1, EvalOptions::kMaxCommandDelay + 1}) {
    options.command_delay = bad;
    EXPECT_FALSE(options.IsValid(&why));
    EXPECT_NE(why.find("command_delay"), std::string::npos) << why;
    EXPECT_FALSE(RunEvalCase(model, FlatCase(), false, options, &late).ok());
  }
  options.command_delay = 0;
  for (const double bad : {-1.0, 60.0, std::numeric_limits<double>::quiet_NaN()}) {
    options.rate_filter = bad;
    EXPECT_FALSE(options.IsValid(&why)) << bad;
    EXPECT_NE(why.find("rate_filter"), std::string::npos) << why;
  }
  options.rate_filter = 0.0;
  // A profile spacing too small to move x (1e-300 m: the recording loop never ended).
  for (const double bad : {1e-300, 0.0, 5e-4, 2.0, std::numeric_limits<double>::quiet_NaN()}) {
    options.profile_dx = bad;
    EXPECT_FALSE(options.IsValid(&why)) << bad;
    EXPECT_EQ(why, "profile_dx: must be in [0.001, 1] m") << bad;
  }
  options.profile_dx = 1e-3;
  EXPECT_TRUE(options.IsValid(&why)) << why;
}

// EvalOptions::rate_filter: the planner's rates come from the IMU angles (AngleRateFilter), not
// the gyros. The simulated angles carry 1e-3 rad of white noise, the gyros 5e-3 rad/s: a
// difference quotient every 10 ms has 0.14 rad/s of noise, which a 50 Hz filter passes almost
// whole and a 0.5 Hz one cuts to about a tenth, and the observer reads it as force. So at the
// start of a dig (the first 0.6 s, the tooth hardly moving) the observed force's scatter grows
// with the cut-off: 50 Hz well above the gyros', 0.5 Hz well below 50 Hz.
TEST(EvaluationTest, RateFilterFeedsThePlannerRatesFromTheAngles) {
  Model model;
  ASSERT_TRUE(BuildModel(&model).ok());
  EvalOptions options = StartOfDig();
  const auto scatter = [&](double cutoff) {
    options.rate_filter = cutoff;
    EvalRun run;
    EXPECT_TRUE(RunEvalCase(model, FlatCase(), false, options, &run).ok());
    const std::vector<double>& f = run.rounds.at(0).trace.f_observed;
    // Differences between neighbouring samples: the noise, not the force's slow rise.
    double sq = 0.0;
    for (std::size_t k = 1; k < f.size(); ++k) sq += (f[k] - f[k - 1]) * (f[k] - f[k - 1]);
    return std::sqrt(sq / static_cast<double>(f.size() - 1));
  };
  const double gyros = scatter(0.0), fast = scatter(50.0), slow = scatter(0.5);
  std::printf(
      "evaluation: F_xcv sample-to-sample scatter %.4f (gyros), %.4f (50 Hz), %.4f "
      "(0.5 Hz)\n",
      gyros, fast, slow);
  EXPECT_GT(fast, 3.0 * gyros);
  EXPECT_LT(slow, fast / 3.0);
}

// EvalOptions::tare in closed loop, with 0.3 MPa pressure sensor offsets (the flat case's
// draw): untared the observer reads the offsets as a side force of kN and the weigher refuses
// the window; tared at the loaded pose the soil model's true mass is weighed within 1 % of the
// rated payload (measured 17.7 kg); an empty bucket held `tare_return_error` off the loaded
// pose gives that pose error (the machine's PI holds the commanded angles: 10.1 / 50.1 mrad
// for 10 / 50) and beyond the weigher's 0.02 rad the round is not weighed.
TEST(EvaluationTest, TareWeighsAgainstTheEmptyBucketOnlyAtItsPose) {
  Model model;
  ASSERT_TRUE(BuildModel(&model).ok());
  EvalOptions options;
  options.traces = false;
  options.machine.pressure_offset = 3e5;
  const auto round = [&](const EvalOptions& o) {
    EvalRun run;
    EXPECT_TRUE(RunEvalCase(model, FlatCase(), false, o, &run).ok());
    EXPECT_EQ(run.rounds.size(), 1u);
    return run.rounds.empty() ? EvalRound{} : run.rounds[0];
  };
  const EvalRound untared = round(options);
  EXPECT_TRUE(untared.payload_contact);
  EXPECT_GT(std::abs(untared.payload_side_force), PayloadWeigher::kDefaultMaxSideForce);
  EXPECT_FALSE(untared.payload_ready);
  options.tare = true;
  const EvalRound tared = round(options);
  ASSERT_TRUE(tared.payload_tared);
  EXPECT_TRUE(tared.payload_ready);
  EXPECT_GT(tared.payload_true, 1000.0);
  EXPECT_LT(std::abs(tared.payload_weighed - tared.payload_true),
            0.01 * model.machine.bucket.rated_payload);
  EXPECT_LT(tared.payload_tare_pose_error, 1e-3);
  for (const double e : {0.01, 0.05}) {
    SCOPED_TRACE(e);
    options.tare_return_error = e;
    const EvalRound away = round(options);
    ASSERT_TRUE(away.payload_tared);
    EXPECT_NEAR(away.payload_tare_pose_error, e, 1e-3);
    EXPECT_EQ(away.payload_ready, e <= PayloadWeigher::kDefaultMaxTarePoseError);
    std::printf("evaluation: tare %.2f rad off the pose: pose error %.4f rad, %s, %+.1f kg\n", e,
                away.payload_tare_pose_error, away.payload_ready ? "weighed" : "refused",
                away.payload_weighed - away.payload_true);
  }
  std::string why;
  options.tare = false;
  EXPECT_FALSE(options.IsValid(&why));
  EXPECT_NE(why.find("needs tare"), std::string::npos) << why;
  options.tare = true;
  options.tare_return_error = 0.3;
  EXPECT_FALSE(options.IsValid(&why));
  EXPECT_NE(why.find("tare_return_error"), std::string::npos) << why;
}

}  // namespace
}  // namespace xcv::sim
