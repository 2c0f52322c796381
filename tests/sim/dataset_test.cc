// The shipped data set: a part of it regenerated here must match the committed files, the
// generator must be deterministic to the byte, and the logs must carry what identification and
// training need (validated schema, scans, ground truth that agrees with itself).
#include "xcv/sim/dataset.h"

#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iterator>
#include <set>
#include <string>

#include <gtest/gtest.h>
#include <unistd.h>

#include "support/shipped_machine.h"

namespace xcv::sim {
namespace {

namespace fs = std::filesystem;

const MachineConfig& Machine() { return testing::ShippedMachine(); }

std::string Bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

class DatasetTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("xcv_dataset_" + std::to_string(::getpid()));
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  fs::path dir_;
};

TEST_F(DatasetTest, RegeneratedSessionMatchesTheCommittedFile) {
  const MachineConfig machine = Machine();
  const DatasetSpec spec = DatasetSpec::Default();
  const std::size_t terrain = 1;  // slope20
  const std::string name = DigFileName(spec.terrains[terrain], 2);
  const std::string path = (dir_ / name).string();
  ASSERT_TRUE(GenerateDigSession(machine, spec, terrain, 2, path).ok());
  offline::LogFile fresh, shipped;
  ASSERT_TRUE(offline::ReadLog(path, machine, &fresh).ok());
  const std::string committed = std::string(XCV_SOURCE_DIR) + "/data/logs/" + name;
  const Status st = offline::ReadLog(committed, machine, &shipped);
  ASSERT_TRUE(st.ok()) << st.ToString();
  ASSERT_EQ(fresh.cycles.size(), shipped.cycles.size());
  for (std::size_t c = 0; c < fresh.cycles.size(); ++c) {
    const auto& a = fresh.cycles[c];
    const auto& b = shipped.cycles[c];
    EXPECT_EQ(a.id, b.id);
    ASSERT_EQ(a.size(), b.size()) << a.id;
    // Same machine kind, same binary: identical up to rounding in libm.
    EXPECT_LT((a.joint_angle - b.joint_angle).cwiseAbs().maxCoeff(), 1e-9) << a.id;
    EXPECT_LT((a.cylinder_pressure - b.cylinder_pressure).cwiseAbs().maxCoeff(), 1e-2) << a.id;
    EXPECT_LT((a.terrain_scan - b.terrain_scan).cwiseAbs().maxCoeff(), 1e-9) << a.id;
    EXPECT_LT((a.truth.soil_force - b.truth.soil_force).cwiseAbs().maxCoeff(), 1e-3) << a.id;
  }
}

// Every field is checked before anything is simulated or written (xcv-sim dataset --sessions 0
// wrote only excitation.h5; --excitation-cycles 0 failed only after replacing every dig file).
TEST_F(DatasetTest, ABadSpecIsRefusedBeforeAnythingIsWritten) {
  EXPECT_TRUE(DatasetSpec::Default().IsValid(nullptr));
  const std::string marker = (dir_ / DigFileName(DatasetSpec::Default().terrains[0], 1)).string();
  std::ofstream(marker) << "an older log";
  struct Bad {
    std::function<void(DatasetSpec*)> edit;
    std::string field;
  };
  const Bad bad[] = {
      {[](DatasetSpec* s) { s->sessions = 0; }, "sessions: must be >= 1"},
      {[](DatasetSpec* s) { s->sessions = -1; }, "sessions: must be >= 1"},
      {[](DatasetSpec* s) { s->rounds = 0; }, "rounds: must be >= 1"},
      {[](DatasetSpec* s) { s->soil = "peat"; }, "soil: unknown"},
      {[](DatasetSpec* s) { s->excitation_cycles = 0; }, "excitation_cycles: must be >= 1"},
      {[](DatasetSpec* s) { s->excitation_duration = std::nan(""); }, "excitation_duration: "},
      {[](DatasetSpec* s) { s->excitation_duration = 5.0; }, "excitation_duration: "},
      {[](DatasetSpec* s) { s->excitation_duration = 1e9; }, "excitation_duration: "},
      {[](DatasetSpec* s) { s->terrains[1].slope = std::nan(""); },
       "terrains[1] (slope20): terrain.slope: must be finite"},
      {[](DatasetSpec* s) { s->terrains.clear(); }, "terrains: "},
      {[](DatasetSpec* s) { s->imperfections.drop_probability = 1.0; },
       "imperfections.drop_probability"},
      {[](DatasetSpec* s) { s->sessions = 100; }, "sessions: must be <= 99"},
      {[](DatasetSpec* s) { s->rounds = 10; }, "rounds: must be <= 9"},
      {[](DatasetSpec* s) { s->excitation_cycles = 100; }, "excitation_cycles: must be <= 99"},
      {[](DatasetSpec* s) { s->seed = kMaxDatasetSeed + 1; }, "seed: must be <= "},
      {[](DatasetSpec* s) { s->terrains.resize(kMaxTerrains + 1, s->terrains[0]); },
       "terrains: at most 10"},
  };
  for (const Bad& b : bad) {
    DatasetSpec spec = DatasetSpec::Default();
    b.edit(&spec);
    std::string why;
    EXPECT_FALSE(spec.IsValid(&why)) << b.field;
    EXPECT_EQ(why.rfind(b.field, 0), 0u) << why;
    const Status st = GenerateDataset(Machine(), spec, dir_.string());
    EXPECT_EQ(st.code(), StatusCode::kInvalidArgument) << st.ToString();
    EXPECT_NE(st.message().find(b.field), std::string::npos) << st.message();
    const std::string excitation = (dir_ / "excitation.h5").string();
    EXPECT_EQ(GenerateExcitation(Machine(), spec, excitation).code(), StatusCode::kInvalidArgument);
    EXPECT_FALSE(fs::exists(excitation));
  }
  // Only the older file: nothing replaced, nothing added.
  EXPECT_EQ(Bytes(marker), "an older log");
  EXPECT_EQ(std::distance(fs::directory_iterator(dir_), fs::directory_iterator()), 1);
}

// Logs of another set in the directory (a second session before) are refused, not left
// beside the new set for the trainer to read with it; other files do not matter.
TEST_F(DatasetTest, LogsOfAnotherSetInTheDirectoryAreRefused) {
  DatasetSpec spec = DatasetSpec::Default();
  spec.sessions = 1;
  const std::string stale = (dir_ / DigFileName(spec.terrains[0], 2)).string();
  std::ofstream(stale) << "an older log";
  std::ofstream((dir_ / "notes.txt").string()) << "not a log";
  std::ofstream((dir_ / "OLD.H5").string()) << "a log, as the readers take it";
  const Status st = GenerateDataset(Machine(), spec, dir_.string());
  EXPECT_EQ(st.code(), StatusCode::kInvalidArgument) << st.ToString();
  EXPECT_NE(st.message().find("would not replace (OLD.H5, dig_flat_s2.h5)"), std::string::npos)
      << st.message();
  EXPECT_EQ(std::distance(fs::directory_iterator(dir_), fs::directory_iterator()), 3);
  EXPECT_EQ(Bytes(stale), "an older log");
}

TEST_F(DatasetTest, SameSeedGivesTheIdenticalFile) {
  const MachineConfig machine = Machine();
  DatasetSpec spec = DatasetSpec::Default();
  spec.rounds = 2;
  const std::string a = (dir_ / "a.h5").string(), b = (dir_ / "b.h5").string();
  ASSERT_TRUE(GenerateDigSession(machine, spec, 0, 1, a).ok());
  ASSERT_TRUE(GenerateDigSession(machine, spec, 0, 1, b).ok());
  EXPECT_EQ(Bytes(a), Bytes(b));
  spec.seed += 1;
  ASSERT_TRUE(GenerateDigSession(machine, spec, 0, 1, b).ok());
  EXPECT_NE(Bytes(a), Bytes(b));
}

TEST_F(DatasetTest, ShippedSetHasTheCyclesTheIssueAsksFor) {
  const MachineConfig machine = Machine();
  const DatasetSpec spec = DatasetSpec::Default();
  int digs = 0, excitations = 0;
  double excitation_time = 0.0;
  for (const auto& e : fs::directory_iterator(std::string(XCV_SOURCE_DIR) + "/data/logs")) {
    if (e.path().extension() != ".h5") continue;
    offline::LogFile log;
    const Status st = offline::ReadLog(e.path().string(), machine, &log);
    ASSERT_TRUE(st.ok()) << st.ToString();
    // Each records the machine it was recorded on, which ReadLog compared with the config.
    EXPECT_TRUE(log.machine_config.has_value()) << e.path();
    for (const auto& c : log.cycles) {
      if (c.kind == "dig") {
        ++digs;
        EXPECT_GT(c.terrain_scan.rows(), 2000) << c.id;
        EXPECT_EQ(c.terrain_scan_ring.size(), static_cast<std::size_t>(c.terrain_scan.rows()));
        EXPECT_FALSE(c.truth.soil_force.rows() == 0) << c.id;
        EXPECT_EQ(c.swing_angle.size(), c.size());
        EXPECT_GT(c.swing_angle.back(), 1.0) << "the cycle ends with a swing: " << c.id;
      } else {
        ++excitations;
        excitation_time += c.time.back() - c.time.front();
      }
    }
  }
  EXPECT_EQ(digs, static_cast<int>(spec.terrains.size()) * spec.sessions * spec.rounds);
  EXPECT_EQ(digs, 18);
  EXPECT_GE(excitations, 1);
  EXPECT_GE(excitation_time, 120.0);  // a few minutes of free motion
}

TEST_F(DatasetTest, GroundTruthAgreesWithItself) {
  // In a dig the soil mass never exceeds the rated capacity (and reaches at least half of it)
  // and the soil force is zero before contact. (The free-motion torques against MuJoCo's are
  // checked by the identification's tests, tests/offline/identify_test.cc.)
  const MachineConfig machine = Machine();
  offline::LogFile log;
  ASSERT_TRUE(offline::ReadLog(std::string(XCV_SOURCE_DIR) + "/data/logs/dig_flat_s1.h5", machine,
                               &log).ok());
  const double capacity_mass = machine.bucket.rated_capacity * SoilParams::Loam().density;
  for (const auto& c : log.cycles) {
    double max_mass = 0.0;
    for (double m : c.truth.bucket_soil_mass) max_mass = std::max(max_mass, m);
    EXPECT_LE(max_mass, capacity_mass * (1 + 1e-9)) << c.id;
    EXPECT_GT(max_mass, 0.5 * capacity_mass) << c.id;
    EXPECT_LT(c.truth.soil_force.row(0).norm(), 1e-9) << "the bucket starts clear of the soil";
  }
}

// Every cycle draws its own noise: within the spec's bounds each derived seed decodes back to
// its arguments (so none wraps and no two are equal), over neighbouring master seeds and the
// largest too.
TEST(DatasetSeeds, AreDistinctWithinTheBounds) {
  std::set<std::uint64_t> cycles, excitations;
  std::size_t count = 0;
  for (const std::uint64_t seed : {std::uint64_t{0}, std::uint64_t{1}, std::uint64_t{2026},
                                   kMaxDatasetSeed - 1, kMaxDatasetSeed}) {
    for (std::size_t t = 0; t < kMaxTerrains; ++t) {
      for (int s = 1; s <= kMaxSessions; ++s) {
        const std::uint64_t base = DigSessionSeed(seed, t, s);
        ASSERT_EQ(base / 1000, seed);
        ASSERT_EQ(base % 1000, t * 100 + static_cast<std::uint64_t>(s));
        for (int r = 1; r <= kMaxRounds; ++r) {
          const std::uint64_t c = DigCycleSeed(base, r);
          ASSERT_EQ(c / 10, base);
          ASSERT_EQ(c % 10, static_cast<std::uint64_t>(r));
          cycles.insert(c);
          ++count;
        }
      }
    }
    for (int k = 1; k <= kMaxExcitationCycles; ++k) {
      const std::uint64_t e = ExcitationCycleSeed(seed, k);
      ASSERT_EQ(e / 100, seed);
      excitations.insert(e);
    }
  }
  EXPECT_EQ(cycles.size(), count);
  EXPECT_EQ(excitations.size(), 5u * kMaxExcitationCycles);
  // What the old bounds (100 rounds) allowed: operator 1's round 11 is operator 2's round 1.
  EXPECT_EQ(DigCycleSeed(DigSessionSeed(2026, 0, 1), 11),
            DigCycleSeed(DigSessionSeed(2026, 0, 2), 1));
}

}  // namespace
}  // namespace xcv::sim
