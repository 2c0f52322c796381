// xcv-export: combining a trajectory model with identified dynamics into the model file and the
// C++ header; machines that disagree, bad inputs and failed runs leave nothing behind.
#include "xcv/offline/export.h"

#include <filesystem>
#include <string>

#include <gtest/gtest.h>
#include <unistd.h>

#include "xcv/model_data.h"
#include "xcv/offline/model_draft.h"
#include "xcv/offline/tool_checks.h"
#include "xcv/types.h"

namespace xcv::offline {
namespace {

namespace fs = std::filesystem;

const std::string kSource = XCV_SOURCE_DIR;
const std::string kExample = kSource + "/models/example.json";
const std::string kMachine = kSource + "/data/machine_dx380lc.json";

std::string Slurp(const std::string& path) {
  std::string text;
  EXPECT_TRUE(ReadTextFile(path, &text).ok()) << path;
  return text;
}

int CountFiles(const fs::path& dir) {
  int n = 0;
  for (const auto& e : fs::directory_iterator(dir)) n += e.is_regular_file() ? 1 : 0;
  return n;
}

class ExportTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("xcv_export_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_ / "in");
    fs::create_directories(dir_ / "out");
    ASSERT_TRUE(LoadMachineConfig(kMachine, &machine_).ok());
    dynamics_ = DynamicsParamsFromPriors(machine_, Vec3(2000.0, 1500.0, 800.0),
                                         Vec3(1500.0, 1000.0, 500.0));
    dynamics_.p[kBoomJ] *= 1.02;
    dynamics_.provenance.tool = "export_test";
    dynamics_.provenance.method = "priors with friction";
    dynamics_path_ = (dir_ / "in" / "dynamics.json").string();
    ASSERT_TRUE(WriteDynamicsParams(dynamics_path_, dynamics_).ok());
    options_.trajectory_path = kExample;
    options_.dynamics_path = dynamics_path_;
    options_.machine_path = kMachine;
    options_.output_path = (dir_ / "out" / "model.json").string();
    options_.header_path = (dir_ / "out" / "model.h").string();
    options_.header_namespace = "test_model";
  }
  void TearDown() override { fs::remove_all(dir_); }

  void WriteMachine(const MachineConfig& m, const std::string& path) {
    ASSERT_TRUE(WriteFileAtomic(path, DumpJson(MachineConfigToJson(m), 1)).ok());
  }

  fs::path dir_;
  MachineConfig machine_;
  DynamicsParams dynamics_;
  std::string dynamics_path_;
  ExportOptions options_;
};

TEST_F(ExportTest, WritesAModelWithTheIdentifiedDynamicsAndAHeader) {
  Model exported;
  const Status st = ExportModel(options_, &exported);
  ASSERT_TRUE(st.ok()) << st.ToString();
  Model back;
  ASSERT_TRUE(ReadModel(options_.output_path, &back).ok());
  EXPECT_EQ(back.dynamics.p, dynamics_.p);
  EXPECT_EQ(back.dynamics.provenance.method, "priors with friction");
  EXPECT_EQ(back.machine, machine_);
  EXPECT_EQ(back.provenance.tool, "xcv-export");
  // The trajectory model's note about prior dynamics is gone; the dynamics source is named.
  EXPECT_EQ(back.provenance.description.find(kPriorDynamicsNote), std::string::npos);
  EXPECT_NE(back.provenance.description.find(dynamics_path_), std::string::npos);
  // Sentences, not run together ("... 0 skipped Dynamics from ..." in the shipped model).
  EXPECT_NE(back.provenance.description.find(". Dynamics from " + dynamics_path_),
            std::string::npos)
      << back.provenance.description;
  EXPECT_EQ(back.provenance.description.find("  "), std::string::npos);
  EXPECT_NE(back.provenance.description.find("DEMO ONLY"), std::string::npos);
  Model example;
  ASSERT_TRUE(ReadModel(kExample, &example).ok());
  EXPECT_EQ(back.trajectory.mlp.w2, example.trajectory.mlp.w2);
  EXPECT_EQ(back.provenance.training_data_digest, example.provenance.training_data_digest);
  // The observer vectors were recomputed with the new dynamics.
  EXPECT_NE(back.observer_vector.back().f_ext, example.observer_vector.back().f_ext);
  EXPECT_EQ(SerializeModel(back), Slurp(options_.output_path));
  EXPECT_EQ(ModelPayloadDigest(back), ModelPayloadDigest(exported));

  const std::string header = Slurp(options_.header_path);
  EXPECT_NE(header.find("namespace test_model {"), std::string::npos);
  EXPECT_NE(header.find("inline constexpr xcv::ModelData kModelData = {"), std::string::npos);
  EXPECT_NE(header.find(ModelPayloadDigest(back)), std::string::npos);
  EXPECT_NE(header.find("#include \"xcv/model_data.h\""), std::string::npos);
  char w[40];
  std::snprintf(w, sizeof(w), "%.17g", back.trajectory.mlp.w1(0, 0));
  EXPECT_NE(header.find(w), std::string::npos) << "W1[0][0] printed with %.17g";
  EXPECT_EQ(CountFiles(dir_ / "out"), 2);
}

// --created: the same inputs export byte-identical files (the time stamp is the only part of
// the provenance that changes from run to run).
TEST_F(ExportTest, AGivenTimeStampMakesTheExportReproducible) {
  options_.created = "2026-01-01T00:00:00Z";
  ASSERT_TRUE(ExportModel(options_, nullptr).ok());
  const std::string json = Slurp(options_.output_path), header = Slurp(options_.header_path);
  ASSERT_TRUE(ExportModel(options_, nullptr).ok());  // over the first (the header names its path)
  EXPECT_TRUE(Slurp(options_.output_path) == json);
  EXPECT_TRUE(Slurp(options_.header_path) == header);
  Model back;
  ASSERT_TRUE(ReadModel(options_.output_path, &back).ok());
  EXPECT_EQ(back.provenance.created, "2026-01-01T00:00:00Z");
  EXPECT_NE(header.find("created 2026-01-01T00:00:00Z"), std::string::npos);
}

// --observer-discretisation / --observer-bandwidth: the exported observer and its recomputed
// test vectors; without them the trajectory model's observer is kept.
TEST_F(ExportTest, ObserverDiscretisationAndBandwidthOptions) {
  Model kept;
  ASSERT_TRUE(ExportModel(options_, &kept).ok());
  EXPECT_EQ(kept.observer.discretisation, ObserverDiscretisation::kTustin);
  EXPECT_EQ(kept.observer.gain, MomentumObserverOptions().gain);  // 3 Hz, the default
  options_.observer_discretisation = "period_mean";
  options_.observer_bandwidth = 5.0;
  Model exported;
  Status st = ExportModel(options_, &exported);
  ASSERT_TRUE(st.ok()) << st.ToString();
  Model back;
  ASSERT_TRUE(ReadModel(options_.output_path, &back).ok());
  EXPECT_EQ(back.observer.discretisation, ObserverDiscretisation::kPeriodMean);
  EXPECT_EQ(back.observer.gain, Vec3::Constant(2.0 * kPi * 5.0));
  EXPECT_EQ(back.observer.period, kept.observer.period);
  EXPECT_NE(back.observer_vector.back().f_ext, kept.observer_vector.back().f_ext);
  Json j;
  ASSERT_TRUE(ParseJson(Slurp(options_.output_path), "m", &j).ok());
  EXPECT_EQ(j["version"], 3);
  EXPECT_EQ(j["payload"]["observer"]["discretisation"], "period_mean");
  // The header holds the discretisation in the observer array's last slot.
  EXPECT_NE(Slurp(options_.header_path).find("kDigTask"), std::string::npos);
  // Exporting the exported model again keeps its observer.
  ExportOptions again = options_;
  again.trajectory_path = options_.output_path;
  again.output_path = (dir_ / "out" / "again.json").string();
  again.header_path.clear();
  again.observer_discretisation.clear();
  again.observer_bandwidth = 0.0;
  Model twice;
  ASSERT_TRUE(ExportModel(again, &twice).ok());
  EXPECT_EQ(twice.observer.discretisation, ObserverDiscretisation::kPeriodMean);
  EXPECT_EQ(twice.observer.gain, back.observer.gain);
}

// --tau: the same model digging slower; its rollout test vector (recomputed, every 100 steps)
// is the 8 s plan's path slowed down (the DMP's temporal scaling: point k of the 12 s plan is
// the 8 s plan at 2/3 of the step, to the discretisation); out of range refused, nothing
// written.
TEST_F(ExportTest, TauDigsTheSamePathSlower) {
  options_.header_path.clear();
  Model fast;
  ASSERT_TRUE(ExportModel(options_, &fast).ok());
  options_.tau = 12.0;
  Model slow;
  const Status st = ExportModel(options_, &slow);
  ASSERT_TRUE(st.ok()) << st.ToString();
  Model back;
  ASSERT_TRUE(ReadModel(options_.output_path, &back).ok());
  EXPECT_EQ(back.trajectory.dmp.tau, 12.0);
  EXPECT_EQ(back.trajectory.dmp.NominalSteps(), 1200);
  EXPECT_EQ(back.trajectory.mlp.w2, fast.trajectory.mlp.w2);
  const RolloutTestVector& a = fast.rollout_vector;
  const RolloutTestVector& b = back.rollout_vector;
  ASSERT_EQ(a.every, 100);
  ASSERT_EQ(b.every, 100);
  ASSERT_EQ(a.positions.size(), 9u);
  ASSERT_EQ(b.positions.size(), 13u);
  // Points 0, 3, 6, 9, 12 of the slow plan (steps 0, 300, ..., 1200) are the fast plan's
  // points 0, 2, 4, 6, 8.
  for (std::size_t k = 0; k <= 4; ++k) {
    EXPECT_LT((b.positions[3 * k] - a.positions[2 * k]).norm(), 5e-3) << k;
  }
  EXPECT_GT((b.positions[3] - a.positions[3]).norm(), 0.05);  // not the same plan in time
  for (const double bad : {25.0, -1.0, 0.001}) {
    options_.tau = bad;
    options_.output_path = (dir_ / "out" / "bad.json").string();
    const Status refused = ExportModel(options_, nullptr);
    EXPECT_EQ(refused.code(), StatusCode::kInvalidArgument) << bad;
    EXPECT_EQ(refused.message().rfind("--tau: ", 0), 0u) << refused.message();
    EXPECT_FALSE(fs::exists(options_.output_path));
  }
}

TEST_F(ExportTest, BadObserverOptionsAreNamedWithNothingWritten) {
  options_.observer_discretisation = "zoh";
  Status st = ExportModel(options_, nullptr);
  EXPECT_NE(st.message().find("--observer-discretisation: unknown \"zoh\" (tustin, period_mean)"),
            std::string::npos)
      << st.message();
  // 5 Hz is too fast for the Tustin form at max_dt 0.05 s (gain * max_dt > 1).
  options_.observer_discretisation = "tustin";
  options_.observer_bandwidth = 5.0;
  st = ExportModel(options_, nullptr);
  EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(st.message().find("--observer-bandwidth 5: payload.observer.gain"), std::string::npos)
      << st.message();
  options_.observer_discretisation.clear();  // the example model's own: tustin
  st = ExportModel(options_, nullptr);
  EXPECT_NE(st.message().find("--observer-discretisation tustin --observer-bandwidth 5"),
            std::string::npos)
      << st.message();
  options_.observer_bandwidth = -1.0;
  st = ExportModel(options_, nullptr);
  EXPECT_NE(st.message().find("--observer-bandwidth: must be"), std::string::npos) << st.message();
  EXPECT_EQ(CountFiles(dir_ / "out"), 0);
}

// A v2 trajectory model (before observer.discretisation and dig_task) exports to v3: tustin and
// DigTaskParams' defaults, as the v2 planner used.
TEST_F(ExportTest, AVersion2TrajectoryModelExportsAsVersion3) {
  options_.trajectory_path = std::string(XCV_TEST_DATA_DIR) + "/model_v2_example.json";
  Model exported;
  const Status st = ExportModel(options_, &exported);
  ASSERT_TRUE(st.ok()) << st.ToString();
  Json j;
  ASSERT_TRUE(ParseJson(Slurp(options_.output_path), "m", &j).ok());
  EXPECT_EQ(j["version"], 3);
  EXPECT_EQ(j["payload"]["observer"]["discretisation"], "tustin");
  EXPECT_EQ(j["payload"]["dig_task"], DigTaskParamsToJson(DigTaskParams{}));
}

// The header carries the v3 fields: a model with non-default ones passes the header's
// self-check (ModelFromData gives back the same payload digest, which covers both fields).
TEST_F(ExportTest, HeaderCarriesDiscretisationAndDigTask) {
  Model m;
  ASSERT_TRUE(ReadModel(kExample, &m).ok());
  m.observer.discretisation = ObserverDiscretisation::kPeriodMean;
  m.observer.gain = Vec3::Constant(31.0);
  m.dig_task.trench_half_width = 0.5;
  m.dig_task.extractor.ray_binning = false;
  m.dig_task.extractor.starts = 4;
  ASSERT_TRUE(ComputeTestVectors(&m).ok());
  std::string header;
  const Status st = ModelHeader(m, "ns", "x.h", &header);
  ASSERT_TRUE(st.ok()) << st.ToString();
  EXPECT_NE(header.find("0.5,  // trench_half_width"), std::string::npos);
  EXPECT_NE(header.find("0.0,  // extractor.ray_binning"), std::string::npos);
  EXPECT_NE(header.find("4.0,  // extractor.starts"), std::string::npos);
  EXPECT_NE(header.find("{kDigTask, sizeof(kDigTask) / sizeof(kDigTask[0])}"), std::string::npos);
  // The observer array: 8 numbers, the last the discretisation (1 = period_mean).
  EXPECT_NE(header.find("// observer: gain (3), period, max_dt, min_pressure, max_pressure, "
                        "discretisation (0 tustin, 1 period_mean) (8)"),
            std::string::npos);
  EXPECT_NE(header.find("60000000.0, 1.0,\n};"), std::string::npos);
}

TEST_F(ExportTest, MismatchingMachinesAreRejectedWithNothingWritten) {
  MachineConfig other = machine_;
  other.bucket.width = 1.6;
  const std::string path = (dir_ / "in" / "machine.json").string();
  WriteMachine(other, path);
  options_.machine_path = path;
  Status st = ExportModel(options_, nullptr);
  EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(st.message().find("the machine configs disagree: bucket.width: 1.55 in"),
            std::string::npos)
      << st.message();
  EXPECT_NE(st.message().find(path), std::string::npos) << st.message();
  EXPECT_EQ(CountFiles(dir_ / "out"), 0);

  other = machine_;
  other.name = "another excavator";
  WriteMachine(other, path);
  st = ExportModel(options_, nullptr);
  EXPECT_NE(st.message().find("name: "), std::string::npos) << st.message();
  EXPECT_EQ(CountFiles(dir_ / "out"), 0);
}

TEST_F(ExportTest, DynamicsOfAnotherMachineAreRejectedWithNothingWritten) {
  MachineConfig longer = machine_;
  longer.boom_length = 6.8;
  DynamicsParams d = DynamicsParamsFromPriors(longer);
  ASSERT_TRUE(WriteDynamicsParams(dynamics_path_, d).ok());
  const Status st = ExportModel(options_, nullptr);
  EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(st.message().find(dynamics_path_), std::string::npos) << st.message();
  EXPECT_NE(st.message().find("boom_length"), std::string::npos) << st.message();
  EXPECT_EQ(CountFiles(dir_ / "out"), 0);
}

// The link lengths let a swapped bucket through: a dynamics file that records its machine is
// compared with the trajectory model's field by field (the mass priors aside).
TEST_F(ExportTest, DynamicsIdentifiedOnAnotherBucketAreRejectedWithNothingWritten) {
  MachineConfig swapped = machine_;
  swapped.bucket.length = 1.95;
  swapped.bucket.tooth.x() = 1.95;
  ASSERT_TRUE(WriteDynamicsParams(dynamics_path_, dynamics_, &swapped).ok());
  const Status st = ExportModel(options_, nullptr);
  EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(st.message().find(dynamics_path_ +
                              " (nothing written): machine: bucket.length: "
                              "identified on 1.95, machine \"" +
                              machine_.name + "\" has 1.85"),
            std::string::npos)
      << st.message();
  EXPECT_EQ(CountFiles(dir_ / "out"), 0);
  // Identified on this machine with other priors: exported.
  MachineConfig heavier = machine_;
  heavier.mass_priors.bucket.mass += 550.0;
  ASSERT_TRUE(WriteDynamicsParams(dynamics_path_, dynamics_, &heavier).ok());
  std::vector<std::string> notes;
  const Status ok = ExportModel(options_, nullptr, &notes);
  EXPECT_TRUE(ok.ok()) << ok.ToString();
  EXPECT_TRUE(notes.empty());  // the record was compared
}

// A dynamics file without a machine record (older, or hand-made) exports, and the user is told
// that only its link lengths were compared (it was silent).
TEST_F(ExportTest, DynamicsWithoutAMachineRecordExportWithANote) {
  std::vector<std::string> notes;
  ASSERT_TRUE(ExportModel(options_, nullptr, &notes).ok());  // the fixture writes none
  ASSERT_EQ(notes.size(), 1u);
  EXPECT_EQ(notes[0], dynamics_path_ + ": " + kDynamicsNoMachineNote);
}

TEST_F(ExportTest, AFailedRunLeavesThePreviousModelInPlace) {
  ASSERT_TRUE(ExportModel(options_, nullptr).ok());
  const std::string json = Slurp(options_.output_path);
  const std::string header = Slurp(options_.header_path);
  // Broken dynamics file (truncated).
  ASSERT_TRUE(WriteFileAtomic(dynamics_path_, "{\"format\": \"xcv-dyn").ok());
  Status st = ExportModel(options_, nullptr);
  EXPECT_EQ(st.code(), StatusCode::kParseError) << st.ToString();
  EXPECT_NE(st.message().find(dynamics_path_), std::string::npos);
  // Missing trajectory model.
  ASSERT_TRUE(WriteDynamicsParams(dynamics_path_, dynamics_).ok());
  options_.trajectory_path = (dir_ / "in" / "missing.json").string();
  st = ExportModel(options_, nullptr);
  EXPECT_EQ(st.code(), StatusCode::kNotFound);
  // An invalid namespace fails before anything is written.
  options_.trajectory_path = kExample;
  options_.header_namespace = "1bad";
  st = ExportModel(options_, nullptr);
  EXPECT_NE(st.message().find("--namespace"), std::string::npos) << st.message();
  EXPECT_EQ(Slurp(options_.output_path), json);
  EXPECT_EQ(Slurp(options_.header_path), header);
  EXPECT_EQ(CountFiles(dir_ / "out"), 2) << "no temporary files left behind";
}

// PrepareOutputFile (every tool's outputs, before the work): creates the directories above the
// file, leaves nothing behind and an existing file as it was; refuses a directory and a path
// below a regular file, naming the path.
TEST_F(ExportTest, PrepareOutputFileCreatesTheDirectoryAndRefusesWhatCannotBeWritten) {
  const fs::path nested = dir_ / "new" / "deeper" / "model.json";
  ASSERT_TRUE(PrepareOutputFile(nested.string()).ok());
  EXPECT_TRUE(fs::is_directory(nested.parent_path()));
  EXPECT_TRUE(fs::is_empty(nested.parent_path())) << "the probe is removed";
  const std::string existing = (dir_ / "in" / "dynamics.json").string();
  const std::string before = Slurp(existing);
  ASSERT_TRUE(PrepareOutputFile(existing).ok());
  EXPECT_EQ(Slurp(existing), before);
  for (const std::string& bad : {(dir_ / "out").string(), existing + "/below_a_file.json"}) {
    const Status st = PrepareOutputFile(bad);
    EXPECT_EQ(st.code(), StatusCode::kIoError) << bad;
    EXPECT_NE(st.message().find(bad), std::string::npos) << st.message();
  }
  EXPECT_FALSE(PrepareOutputFile("").ok());
}

// A header that cannot be written fails the export before the model file is replaced: the
// model and its header stay the pair they were.
TEST_F(ExportTest, AnUnwritableHeaderLeavesTheModelFileAsItWas) {
  ASSERT_TRUE(ExportModel(options_, nullptr).ok());
  const std::string json = Slurp(options_.output_path);
  options_.observer_bandwidth = 2.0;                   // a different model, were it written
  options_.header_path = dynamics_path_ + "/model.h";  // below a regular file
  const Status st = ExportModel(options_, nullptr);
  EXPECT_FALSE(st.ok());
  EXPECT_NE(st.message().find(options_.header_path), std::string::npos) << st.message();
  EXPECT_NE(st.message().find("nothing written"), std::string::npos) << st.message();
  EXPECT_EQ(Slurp(options_.output_path), json);
  EXPECT_EQ(CountFiles(dir_ / "out"), 2) << "no temporary files left behind";
}

TEST_F(ExportTest, AVersion1TrajectoryModelIsRefusedWithAHint) {
  Json j;
  ASSERT_TRUE(ParseJson(Slurp(kExample), "example", &j).ok());
  j["version"] = 1;
  const std::string path = (dir_ / "in" / "v1.json").string();
  ASSERT_TRUE(WriteFileAtomic(path, DumpJson(j)).ok());
  options_.trajectory_path = path;
  const Status st = ExportModel(options_, nullptr);
  EXPECT_EQ(st.code(), StatusCode::kUnsupported);
  EXPECT_NE(st.message().find(path + ": version: 1"), std::string::npos) << st.message();
  EXPECT_NE(st.message().find("re-export"), std::string::npos) << st.message();
  EXPECT_EQ(CountFiles(dir_ / "out"), 0);
}

TEST_F(ExportTest, OptionsAreChecked) {
  std::string why;
  EXPECT_TRUE(options_.IsValid(&why)) << why;
  ExportOptions o = options_;
  o.output_path = kExample;  // would overwrite an input
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_EQ(why.rfind("-o:", 0), 0u) << why;
  o = options_;
  o.header_path = o.output_path;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_EQ(why, "--header: " + o.output_path + " is the same file as -o");
  o = options_;
  o.dynamics_path.clear();
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_EQ(why, "--dynamics: required");
  for (const char* ns : {"a::b", "_x", "xcv_model2", "integer", "classes::newer"}) {
    o = options_;
    o.header_namespace = ns;
    EXPECT_TRUE(o.IsValid(&why)) << ns;
  }
  // Not identifiers, or C++ keywords (`namespace int {` does not compile).
  for (const char* ns : {"", "a:b", "a::", "::a", "a-b", "a b", "int", "a::class", "and",
                         "xcv::new", "co_await", "namespace"}) {
    o = options_;
    o.header_namespace = ns;
    EXPECT_FALSE(o.IsValid(&why)) << ns;
    EXPECT_EQ(why.rfind("--namespace:", 0), 0u) << why;
  }
  // Without --header nothing but the model is written.
  options_.header_path.clear();
  ASSERT_TRUE(ExportModel(options_, nullptr).ok());
  EXPECT_EQ(CountFiles(dir_ / "out"), 1);
}

// An output that names an input under another spelling (or a link to it) is refused before
// anything is read: the input is left as it was and nothing is written.
TEST_F(ExportTest, AnOutputNamingAnInputIsRefusedAndTheInputKept) {
  const std::string before = Slurp(dynamics_path_);
  fs::create_symlink(dynamics_path_, dir_ / "out" / "link.json");
  for (const std::string& alias : {(dir_ / "out" / ".." / "in" / "dynamics.json").string(),
                                   (dir_ / "out" / "link.json").string()}) {
    ExportOptions o = options_;
    o.output_path = alias;
    Status st = ExportModel(o, nullptr);
    EXPECT_EQ(st.code(), StatusCode::kInvalidArgument) << alias;
    EXPECT_EQ(st.message(), "-o: " + alias + " is an input (--dynamics)");
    o = options_;
    o.header_path = alias;
    st = ExportModel(o, nullptr);
    EXPECT_EQ(st.message(), "--header: " + alias + " is an input (--dynamics)");
  }
  EXPECT_EQ(Slurp(dynamics_path_), before);
  EXPECT_FALSE(fs::exists(options_.output_path));
  EXPECT_FALSE(fs::exists(options_.header_path));
}

TEST_F(ExportTest, MachineDifferenceNamesTheField) {
  EXPECT_EQ(MachineDifference(machine_, "a", machine_, "b"), "");
  MachineConfig other = machine_;
  other.bucket_linkage.branch = -1;
  EXPECT_EQ(MachineDifference(machine_, "a", other, "b"),
            "bucket_linkage.branch: 1.0 in a, -1.0 in b");
  other = machine_;
  other.bucket.length = 1.95;  // read as written (it said 1.8500000000000001)
  EXPECT_EQ(MachineDifference(machine_, "a", other, "b"), "bucket.length: 1.85 in a, 1.95 in b");
  other = machine_;
  other.sources["boom.length"] = "changed";
  EXPECT_NE(MachineDifference(machine_, "a", other, "b").find("sources"), std::string::npos);
}

// Text from the model reaches the header only as escaped string literals: a machine name with a
// newline used to end the "// Machine:" comment and put its next line into the code
// ("#error ..." or a definition; found by a review, session 16).
TEST_F(ExportTest, TextFromTheModelCannotEscapeIntoTheHeadersCode) {
  Model m;
  ASSERT_TRUE(ReadModel(kExample, &m).ok());
  m.machine.name = "DX380\n#error \"injected\"\nstatic int injected = 1; // \\";
  ASSERT_TRUE(ComputeTestVectors(&m).ok());
  std::string header;
  const Status st = ModelHeader(m, "ns", "x.h", &header);
  ASSERT_TRUE(st.ok()) << st.ToString();
  EXPECT_NE(header.find("// Machine: \"DX380\\012#error \\\"injected\\\"\\012static int injected = "
                        "1; // \\\\\"."),
            std::string::npos)
      << header.substr(0, 400);
  // Every line outside the arrays' string literals is a comment or one of the header's own.
  std::size_t at = 0;
  while (at < header.size()) {
    const std::size_t end = header.find('\n', at);
    const std::string line = header.substr(at, end - at);
    at = end == std::string::npos ? header.size() : end + 1;
    EXPECT_NE(line.rfind("static", 0), 0u) << line;
    EXPECT_NE(line.rfind("#error", 0), 0u) << line;
    EXPECT_FALSE(!line.empty() && line.back() == '\\') << line;  // no line splice
  }
}

TEST_F(ExportTest, HeaderSelfCheckCatchesAModelThatWouldNotLoad) {
  Model m;
  ASSERT_TRUE(ReadModel(kExample, &m).ok());
  std::string header;
  ASSERT_TRUE(ModelHeader(m, "ns", "x.h", &header).ok());
  m.trajectory.mlp.b3[1] += 1e-3;  // stale test vectors
  const Status st = ModelHeader(m, "ns", "x.h", &header);
  EXPECT_EQ(st.code(), StatusCode::kCorrupt);
  EXPECT_NE(st.message().find("header self-check: x.h: payload.test_vectors.mlp"),
            std::string::npos)
      << st.message();
}

TEST_F(ExportTest, ModelFromDataReportsBadArrays) {
  // A hand-made view with a short MLP array: the size is named, nothing is built.
  Model m;
  ASSERT_TRUE(ReadModel(kExample, &m).ok());
  const std::vector<double> machine = MachineNumbers(m.machine);
  ModelData d{};
  d.format_version = kModelVersion;
  d.source = "hand.h";
  d.machine_name = "x";
  d.machine = DoubleArray{machine.data(), machine.size()};
  const std::vector<double> traj(kModelDataTrajectorySize, 1.0);
  d.trajectory = DoubleArray{traj.data(), traj.size()};
  d.mlp_activation1 = d.mlp_activation2 = "tanh";
  const std::vector<double> mlp(kModelDataMlpSize - 1, 1.0);
  d.mlp = DoubleArray{mlp.data(), mlp.size()};
  Model out;
  // A bucket schedule of one knot, or not of rows of 3, is named first.
  const std::vector<double> one_knot = {-0.6, 0.0, 0.0};
  d.bucket_schedule = DoubleArray{one_knot.data(), one_knot.size()};
  Status st = ModelFromData(d, &out);
  EXPECT_NE(st.message().find("hand.h: bucket_schedule: expected 0 or 2 to 64 rows"),
            std::string::npos)
      << st.message();
  d.bucket_schedule = DoubleArray{one_knot.data(), 2};
  st = ModelFromData(d, &out);
  EXPECT_NE(st.message().find("hand.h: bucket_schedule: expected a positive multiple of 3"),
            std::string::npos)
      << st.message();
  d.bucket_schedule = DoubleArray{nullptr, 0};
  st = ModelFromData(d, &out);
  EXPECT_EQ(st.message(), "hand.h: mlp: expected 1340 numbers, the data has 1339");
  d.mlp_activation2 = "sigmoid";
  st = ModelFromData(d, &out);
  EXPECT_NE(st.message().find("hand.h: mlp_activation2"), std::string::npos) << st.message();
  d.format_version = 1;
  st = ModelFromData(d, &out);
  EXPECT_EQ(st.code(), StatusCode::kUnsupported);
  EXPECT_NE(st.message().find("regenerate it with xcv-export"), std::string::npos);
}

}  // namespace
}  // namespace xcv::offline
