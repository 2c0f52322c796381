#include "xcv/offline/log.h"

#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <initializer_list>
#include <iterator>
#include <limits>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <hdf5.h>

#include "xcv/kinematics.h"
#include "xcv/machine_config.h"
#include "xcv/offline/h5_tree.h"
#include "xcv/sha256.h"

#include "support/h5_edit.h"

namespace xcv::offline {
namespace {

namespace fs = std::filesystem;

constexpr std::size_t kN = 1500;  // 15 s at 100 Hz: the [N,3] and [N,6] datasets are compressed
constexpr std::size_t kM = 5000;  // scan points

// ---------------------------------------------------------------------------------------------
// Raw HDF5 access used to craft bad files, independent of the code under test
// (support/h5_edit.h, and more here).
using testing::EditFile;
using testing::H5Id;
using testing::SetAttribute;
using testing::SetStringAttribute;

void RemoveLink(const std::string& file, const std::string& link) {
  EditFile(file, [&](hid_t f) { ASSERT_GE(H5Ldelete(f, link.c_str(), H5P_DEFAULT), 0) << link; });
}

// Replaces (or creates) dataset `link` with a contiguous one of `dims` and `file_type`.
void ReplaceDataset(const std::string& file, const std::string& link, hid_t file_type,
                    hid_t mem_type, const std::vector<hsize_t>& dims, const void* data) {
  EditFile(file, [&](hid_t f) {
    if (H5Lexists(f, link.c_str(), H5P_DEFAULT) > 0) {
      ASSERT_GE(H5Ldelete(f, link.c_str(), H5P_DEFAULT), 0);
    }
    H5Id space(H5Screate_simple(static_cast<int>(dims.size()), dims.data(), nullptr), H5Sclose);
    H5Id d(H5Dcreate2(f, link.c_str(), file_type, space.id, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT),
           H5Dclose);
    ASSERT_GE(d.id, 0) << link;
    ASSERT_GE(H5Dwrite(d.id, mem_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, data), 0);
  });
}

void ReplaceDoubles(const std::string& file, const std::string& link,
                    const std::vector<hsize_t>& dims, const std::vector<double>& data) {
  ReplaceDataset(file, link, H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, dims, data.data());
}

// Reads float64 dataset `link`, sets element `flat_index` (C order) to `value`, writes it back.
void SetDoubleAt(const std::string& file, const std::string& link, std::size_t flat_index,
                 double value) {
  EditFile(file, [&](hid_t f) {
    H5Id d(H5Dopen2(f, link.c_str(), H5P_DEFAULT), H5Dclose);
    ASSERT_GE(d.id, 0) << link;
    H5Id space(H5Dget_space(d.id), H5Sclose);
    const auto n = static_cast<std::size_t>(H5Sget_simple_extent_npoints(space.id));
    ASSERT_LT(flat_index, n);
    std::vector<double> v(n);
    ASSERT_GE(H5Dread(d.id, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data()), 0);
    v[flat_index] = value;
    ASSERT_GE(H5Dwrite(d.id, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data()), 0);
  });
}

void SetUint8At(const std::string& file, const std::string& link, std::size_t index,
                std::uint8_t value) {
  EditFile(file, [&](hid_t f) {
    H5Id d(H5Dopen2(f, link.c_str(), H5P_DEFAULT), H5Dclose);
    ASSERT_GE(d.id, 0) << link;
    H5Id space(H5Dget_space(d.id), H5Sclose);
    std::vector<std::uint8_t> v(static_cast<std::size_t>(H5Sget_simple_extent_npoints(space.id)));
    ASSERT_LT(index, v.size());
    ASSERT_GE(H5Dread(d.id, H5T_NATIVE_UINT8, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data()), 0);
    v[index] = value;
    ASSERT_GE(H5Dwrite(d.id, H5T_NATIVE_UINT8, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data()), 0);
  });
}

void RemoveAttribute(const std::string& file, const std::string& object, const char* name) {
  EditFile(file, [&](hid_t f) {
    ASSERT_GE(H5Adelete_by_name(f, object.c_str(), name, H5P_DEFAULT), 0) << object << " " << name;
  });
}

void SetIntAttribute(const std::string& file, const std::string& object, const char* name,
                     long long value) {
  SetAttribute(file, object, name, H5T_STD_I64LE, H5T_NATIVE_LLONG, &value);
}

long long OpenHdf5Objects() {
  return static_cast<long long>(H5Fget_obj_count(H5F_OBJ_ALL, H5F_OBJ_ALL));
}

std::string ReadBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

template <typename T>
bool SameBits(const T* a, const T* b, std::size_t n) {
  return n == 0 || std::memcmp(a, b, n * sizeof(T)) == 0;
}

template <typename M>
void ExpectSameMatrix(const M& a, const M& b, const char* what) {
  ASSERT_EQ(a.rows(), b.rows()) << what;
  EXPECT_TRUE(SameBits(a.data(), b.data(), static_cast<std::size_t>(a.size()))) << what;
}

template <typename T>
void ExpectSameVector(const std::vector<T>& a, const std::vector<T>& b, const char* what) {
  ASSERT_EQ(a.size(), b.size()) << what;
  EXPECT_TRUE(SameBits(a.data(), b.data(), a.size())) << what;
}

void ExpectSameCycle(const LogCycle& a, const LogCycle& b) {
  EXPECT_EQ(a.id, b.id);
  EXPECT_EQ(a.kind, b.kind);
  EXPECT_EQ(a.terrain, b.terrain);
  EXPECT_EQ(a.operator_name, b.operator_name);
  EXPECT_EQ(a.round, b.round);
  EXPECT_EQ(a.soil, b.soil);
  EXPECT_EQ(a.seed, b.seed);
  ExpectSameVector(a.time, b.time, "time");
  ExpectSameMatrix(a.joint_angle, b.joint_angle, "joint_angle");
  ExpectSameMatrix(a.joint_velocity, b.joint_velocity, "joint_velocity");
  ExpectSameMatrix(a.cylinder_pressure, b.cylinder_pressure, "cylinder_pressure");
  ExpectSameVector(a.swing_angle, b.swing_angle, "swing_angle");
  ExpectSameMatrix(a.terrain_scan, b.terrain_scan, "terrain_scan");
  ExpectSameVector(a.terrain_scan_ring, b.terrain_scan_ring, "terrain_scan_ring");
  ExpectSameMatrix(a.truth.soil_force, b.truth.soil_force, "truth/soil_force");
  ExpectSameMatrix(a.truth.joint_torque, b.truth.joint_torque, "truth/joint_torque");
  ExpectSameMatrix(a.truth.external_torque, b.truth.external_torque, "truth/external_torque");
  ExpectSameVector(a.truth.bucket_soil_mass, b.truth.bucket_soil_mass, "truth/bucket_soil_mass");
  ExpectSameVector(a.truth.terrain_profile_x, b.truth.terrain_profile_x, "truth/profile_x");
  ExpectSameVector(a.truth.terrain_profile_y, b.truth.terrain_profile_y, "truth/profile_y");
}

// ---------------------------------------------------------------------------------------------

class LogTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const Status s =
        LoadMachineConfig(std::string(XCV_SOURCE_DIR) + "/data/machine_dx380lc.json", &machine_);
    ASSERT_TRUE(s.ok()) << s.ToString();
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = fs::path(::testing::TempDir()) / (std::string("xcv_log_test_") + info->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    path_ = (dir_ / "log.h5").string();
  }
  void TearDown() override {
    // Every handle is closed on every path, including the rejections.
    EXPECT_EQ(OpenHdf5Objects(), 0);
    fs::remove_all(dir_);
  }

  // A realistic cycle of n samples at 100 Hz, inside the machine's joint and pressure ranges.
  // `full`: every optional dataset, attribute and the simulator truth; otherwise the minimum.
  LogCycle MakeCycle(const std::string& id, std::size_t n, bool full) const {
    const Kinematics kin(machine_);
    LogCycle c;
    c.id = id;
    c.kind = full ? "dig" : "excitation";
    c.terrain = "slope_pit_03";
    c.operator_name = "expert_a";
    c.round = 3;
    c.time.resize(n);
    c.joint_angle.resize(static_cast<Eigen::Index>(n), 3);
    c.cylinder_pressure.resize(static_cast<Eigen::Index>(n), 6);
    if (full) {
      c.soil = "clay_loam";
      c.seed = 1234567890123LL;
      c.joint_velocity.resize(static_cast<Eigen::Index>(n), 3);
      c.swing_angle.resize(n);
      c.truth.soil_force.resize(static_cast<Eigen::Index>(n), 2);
      c.truth.joint_torque.resize(static_cast<Eigen::Index>(n), 3);
      c.truth.external_torque.resize(static_cast<Eigen::Index>(n), 3);
      c.truth.bucket_soil_mass.resize(n);
    }
    for (std::size_t k = 0; k < n; ++k) {
      const auto i = static_cast<Eigen::Index>(k);
      const double t = 0.37 + 0.01 * static_cast<double>(k);
      c.time[k] = t;
      const Vec3 rel(0.2 + 0.3 * std::sin(0.5 * t), -1.2 + 0.4 * std::sin(0.7 * t + 0.3),
                     -1.5 + 0.5 * std::sin(0.9 * t));
      c.joint_angle.row(i) = kin.Absolute(rel).transpose();
      for (Eigen::Index j = 0; j < 6; ++j) {
        c.cylinder_pressure(i, j) =
            1.6e7 + 1.2e7 * std::sin(0.3 * t + 0.7 * static_cast<double>(j));
      }
      if (full) {
        const Vec3 rel_dot(0.15 * std::cos(0.5 * t), 0.28 * std::cos(0.7 * t + 0.3),
                           0.45 * std::cos(0.9 * t));
        c.joint_velocity.row(i) = kin.Absolute(rel_dot).transpose();
        c.swing_angle[k] = 0.1 * std::sin(0.2 * t);
        c.truth.soil_force.row(i) << -2.0e4 * std::sin(t), 1.5e4 * std::cos(t);
        c.truth.joint_torque.row(i) << 4.1e5 + 1e4 * std::sin(t), -1.2e5, 3.3e4 * std::cos(t);
        c.truth.external_torque.row(i) << -1e4 * std::sin(t), 2e3, 1e3 * std::cos(2 * t);
        c.truth.bucket_soil_mass[k] = 1500.0 * (1.0 + std::sin(0.1 * t));
      }
    }
    if (full) {
      c.terrain_scan.resize(static_cast<Eigen::Index>(kM), 3);
      c.terrain_scan_ring.resize(kM);
      for (std::size_t k = 0; k < kM; ++k) {
        const double u = static_cast<double>(k) / static_cast<double>(kM);
        c.terrain_scan.row(static_cast<Eigen::Index>(k)) << 2.0 + 10.0 * u,
            -0.5 + 0.1 * std::sin(40.0 * u), -3.0 + 6.0 * std::fmod(17.0 * u, 1.0);
        c.terrain_scan_ring[k] = static_cast<std::uint8_t>(k % 16);
      }
      for (int k = 0; k <= 800; ++k) {
        c.truth.terrain_profile_x.push_back(0.02 * k);
        c.truth.terrain_profile_y.push_back(-0.3 * std::exp(-std::pow(0.02 * k - 8.5, 2) / 2.88));
      }
    }
    return c;
  }

  LogFile MakeLog(bool full) const {
    LogFile log;
    log.machine = machine_.name;
    log.cycles.push_back(MakeCycle("000", kN, full));
    return log;
  }

  // Writes the full one-cycle log to path_ (the starting point of every rejection test).
  void WriteValid(bool full = true) {
    const Status s = WriteLog(path_, MakeLog(full));
    ASSERT_TRUE(s.ok()) << s.ToString();
  }

  Status Read(LogFile* out = nullptr, const LogReadOptions& options = {}) const {
    LogFile local;
    return ReadLog(path_, machine_, out != nullptr ? out : &local, options);
  }

  // Asserts the code, the file name and every one of `parts` in the message.
  void ExpectRejected(const Status& s, StatusCode code,
                      std::initializer_list<std::string> parts) const {
    EXPECT_EQ(s.code(), code) << s.ToString();
    EXPECT_EQ(s.message().rfind(path_ + ": ", 0), 0u) << "file not named first: " << s.message();
    for (const std::string& part : parts) {
      EXPECT_NE(s.message().find(part), std::string::npos)
          << "'" << part << "' not in: " << s.message();
    }
  }

  std::vector<std::string> DirEntries() const {
    std::vector<std::string> names;
    for (const auto& e : fs::directory_iterator(dir_)) names.push_back(e.path().filename());
    return names;
  }

  MachineConfig machine_;
  fs::path dir_;
  std::string path_;
};

// ---------------------------------------------------------------------------------------------
// Round trips and writer behaviour.

TEST_F(LogTest, RoundTripWithAllOptionalPartsIsBitExact) {
  const LogFile log = MakeLog(true);
  ASSERT_TRUE(WriteLog(path_, log).ok());
  LogFile back;
  const Status s = Read(&back);
  ASSERT_TRUE(s.ok()) << s.ToString();
  EXPECT_EQ(back.machine, machine_.name);
  ASSERT_EQ(back.cycles.size(), 1u);
  ExpectSameCycle(back.cycles[0], log.cycles[0]);
  EXPECT_FALSE(back.cycles[0].truth.empty());
}

TEST_F(LogTest, RoundTripWithoutOptionalPartsKeepsThemAbsent) {
  const LogFile log = MakeLog(false);
  ASSERT_TRUE(WriteLog(path_, log).ok());
  LogFile back;
  const Status s = Read(&back);
  ASSERT_TRUE(s.ok()) << s.ToString();
  ASSERT_EQ(back.cycles.size(), 1u);
  const LogCycle& c = back.cycles[0];
  ExpectSameCycle(c, log.cycles[0]);
  EXPECT_FALSE(c.soil.has_value());
  EXPECT_FALSE(c.seed.has_value());
  EXPECT_EQ(c.joint_velocity.rows(), 0);
  EXPECT_TRUE(c.swing_angle.empty());
  EXPECT_EQ(c.terrain_scan.rows(), 0);
  EXPECT_TRUE(c.terrain_scan_ring.empty());
  EXPECT_TRUE(c.truth.empty());
  EXPECT_EQ(c.kind, "excitation");
  // Absent parts are absent from the file, not empty datasets.
  EditFile(path_, [](hid_t f) {
    EXPECT_EQ(H5Lexists(f, "/cycles/000/joint_velocity", H5P_DEFAULT), 0);
    EXPECT_EQ(H5Lexists(f, "/cycles/000/truth", H5P_DEFAULT), 0);
    EXPECT_EQ(H5Aexists_by_name(f, "/cycles/000", "soil", H5P_DEFAULT), 0);
  });
}

TEST_F(LogTest, RoundTripKeepsCycleOrderAndPartialTruth) {
  LogFile log;
  log.machine = machine_.name;
  log.cycles.push_back(MakeCycle("010", 300, true));
  log.cycles.push_back(MakeCycle("002", 200, false));
  log.cycles.push_back(MakeCycle("excitation_a", 50, false));
  log.cycles[1].truth.soil_force.setConstant(200, 2, 125.0);  // truth with one member only
  log.cycles[1].seed = -7;
  ASSERT_TRUE(WriteLog(path_, log).ok());
  LogFile back;
  const Status s = Read(&back);
  ASSERT_TRUE(s.ok()) << s.ToString();
  ASSERT_EQ(back.cycles.size(), 3u);
  for (std::size_t i = 0; i < 3; ++i) ExpectSameCycle(back.cycles[i], log.cycles[i]);
}

TEST_F(LogTest, SameLogGivesByteIdenticalFiles) {
  const LogFile log = MakeLog(true);
  const std::string a = (dir_ / "a.h5").string(), b = (dir_ / "b.h5").string();
  ASSERT_TRUE(WriteLog(a, log).ok());
  ASSERT_TRUE(WriteLog(b, log).ok());
  const std::string bytes = ReadBytes(a);
  EXPECT_GT(bytes.size(), 1000u);
  EXPECT_TRUE(bytes == ReadBytes(b));
  // Overwriting in place and writing what was read back give the same bytes too.
  ASSERT_TRUE(WriteLog(a, log).ok());
  EXPECT_TRUE(bytes == ReadBytes(a));
  LogFile back;
  ASSERT_TRUE(ReadLog(a, machine_, &back).ok());
  ASSERT_TRUE(WriteLog(b, back).ok());
  EXPECT_TRUE(bytes == ReadBytes(b));
}

// A derived file made in memory (H5Tree::Image, what xcv-train writes with its other outputs)
// has the bytes H5Tree::Write puts on disk, compressed datasets and attributes included, and
// touches nothing on disk.
TEST_F(LogTest, AnH5TreeImageHasTheBytesOfTheWrittenFile) {
  H5Tree tree;
  tree.SetAttribute("", "format", "test");
  tree.SetAttribute("g", "n", 7LL);
  tree.AddVector("g/big", std::vector<double>(100000, 0.25));
  tree.AddMatrix("m", Eigen::Matrix2d::Identity());
  tree.AddIntVector("ints", {1, 2, 3});
  const std::string path = (dir_ / "tree.h5").string();
  const std::string not_written = (dir_ / "image.h5").string();
  ASSERT_TRUE(tree.Write(path).ok());
  std::string image;
  ASSERT_TRUE(tree.Image(not_written, &image).ok());
  EXPECT_FALSE(fs::exists(not_written));
  const std::string bytes = ReadBytes(path);
  EXPECT_GT(bytes.size(), 1000u);
  EXPECT_EQ(image.size(), bytes.size());
  EXPECT_TRUE(image == bytes);
}

TEST_F(LogTest, LargeDatasetsAreShuffledAndGzipped) {
  WriteValid();
  EditFile(path_, [](hid_t f) {
    const auto filters = [f](const char* link) {
      H5Id d(H5Dopen2(f, link, H5P_DEFAULT), H5Dclose);
      H5Id dcpl(H5Dget_create_plist(d.id), H5Pclose);
      std::vector<H5Z_filter_t> out;
      for (int i = 0; i < H5Pget_nfilters(dcpl.id); ++i) {
        unsigned flags = 0;
        std::size_t nelem = 1;
        unsigned level = 0;
        out.push_back(H5Pget_filter2(dcpl.id, static_cast<unsigned>(i), &flags, &nelem, &level, 0,
                                     nullptr, nullptr));
        if (out.back() == H5Z_FILTER_DEFLATE) {
          EXPECT_EQ(level, 4u);
        }
      }
      return out;
    };
    const std::vector<H5Z_filter_t> compressed = {H5Z_FILTER_SHUFFLE, H5Z_FILTER_DEFLATE};
    EXPECT_EQ(filters("/cycles/000/cylinder_pressure"), compressed);
    EXPECT_EQ(filters("/cycles/000/terrain_scan"), compressed);
    EXPECT_TRUE(filters("/cycles/000/time").empty());  // 1500 elements: contiguous
  });
}

TEST_F(LogTest, WriteLogRefusesInvalidLogAndKeepsExistingFile) {
  WriteValid();
  const std::string before = ReadBytes(path_);
  LogFile bad = MakeLog(true);
  bad.cycles[0].cylinder_pressure(120, 4) = -2.1e5;
  const Status s = WriteLog(path_, bad);
  ExpectRejected(s, StatusCode::kInvalidArgument,
                 {"cycle 000", "cylinder_pressure[120][4]", "bucket_head", "negative"});
  EXPECT_TRUE(ReadBytes(path_) == before);
  EXPECT_EQ(DirEntries(), std::vector<std::string>{"log.h5"});  // no temporary file left

  LogFile dup = MakeLog(false);
  dup.cycles.push_back(dup.cycles[0]);
  ExpectRejected(WriteLog(path_, dup), StatusCode::kInvalidArgument, {"cycle 000", "id"});
  LogFile no_machine = MakeLog(false);
  no_machine.machine.clear();
  ExpectRejected(WriteLog(path_, no_machine), StatusCode::kInvalidArgument, {"machine"});
  LogFile no_cycles;
  no_cycles.machine = "m";
  ExpectRejected(WriteLog(path_, no_cycles), StatusCode::kInvalidArgument, {"cycles"});
  LogFile bad_id = MakeLog(false);
  bad_id.cycles[0].id = "a/b";
  ExpectRejected(WriteLog(path_, bad_id), StatusCode::kInvalidArgument, {"cycle a/b", "id"});
  EXPECT_TRUE(ReadBytes(path_) == before);
  EXPECT_EQ(DirEntries(), std::vector<std::string>{"log.h5"});
}

TEST_F(LogTest, WriteLogWithMachineChecksRanges) {
  LogFile log = MakeLog(false);
  log.cycles[0].cylinder_pressure(30, 1) = 1.2 * machine_.hydraulics.main_relief_pressure;
  EXPECT_TRUE(WriteLog(path_, log).ok());  // structural rules only
  ExpectRejected(WriteLog(path_, log, machine_), StatusCode::kInvalidArgument,
                 {"cycle 000", "cylinder_pressure[30][1]", "boom_rod"});
}

// ---------------------------------------------------------------------------------------------
// The machine a log was recorded on (root attribute machine_config).

// Logs were matched to machine configs by name alone: a config with the reference name but a
// longer bucket produced logs that xcv-identify and xcv-shadow read with the shipped config (the
// fit ran on the wrong kinematics). A log now records its config and every reader compares it.
TEST_F(LogTest, ALogRecordsItsMachineConfigAndIsReadOnlyWithThatGeometry) {
  LogFile log = MakeLog(true);
  log.machine_config = machine_;
  ASSERT_FALSE(machine_.sources.empty());
  ASSERT_TRUE(WriteLog(path_, log, machine_).ok());
  LogFile back;
  ASSERT_TRUE(Read(&back).ok());
  ASSERT_TRUE(back.machine_config.has_value());
  MachineConfig without_sources = machine_;
  without_sources.sources.clear();
  EXPECT_TRUE(*back.machine_config == without_sources);  // bit for bit, documentation dropped
  LogFileImage image;
  ASSERT_TRUE(InspectLogFile(path_, machine_, &image).ok());
  EXPECT_TRUE(image.machine_config_recorded);

  // Mass priors are priors (identification estimates the masses): another prior reads the log.
  MachineConfig heavier = machine_;
  heavier.mass_priors.bucket.mass += 550.0;
  heavier.sources.clear();
  EXPECT_TRUE(ReadLog(path_, heavier, &back).ok());
  // A rounding of the printed numbers is the same machine, a millimetre is not.
  MachineConfig rounded = machine_;
  rounded.boom_length *= 1.0 + 1e-12;
  EXPECT_TRUE(ReadLog(path_, rounded, &back).ok());

  struct Case {
    std::function<void(MachineConfig*)> edit;
    std::string field, recorded, given;
  };
  const Case cases[] = {
      {[](MachineConfig* m) { m->bucket.length = 1.95; }, "bucket.length", "1.85", "1.95"},
      {[](MachineConfig* m) { m->boom_length += 1e-3; }, "boom.length", "6.45", "6.451"},
      {[](MachineConfig* m) { m->boom_foot.y() = 2.15; }, "boom.foot_pivot[1]", "2.05", "2.15"},
      {[](MachineConfig* m) { m->arm_cylinder.bore = 0.2; }, "arm_cylinder.bore", "0.19", "0.2"},
  };
  back.machine = "kept";  // a refused read leaves its output as it was
  for (const Case& c : cases) {
    MachineConfig other = machine_;
    c.edit(&other);
    const std::string want = "machine_config: " + c.field + ": the log was recorded with " +
                             c.recorded + ", the machine config it is read with has " + c.given;
    ExpectRejected(ReadLog(path_, other, &back), StatusCode::kInvalidArgument, {want});
    LogCycle cycle;
    ExpectRejected(ReadLogCycle(path_, "000", other, &cycle), StatusCode::kInvalidArgument, {want});
    ExpectRejected(InspectLogFile(path_, other, &image), StatusCode::kInvalidArgument, {want});
    ExpectRejected(ReadLog(image, other, &back), StatusCode::kInvalidArgument, {want});
    // The writer refuses to record a log for one machine as another's.
    const std::string other_path = (dir_ / "other.h5").string();
    const Status w = WriteLog(other_path, log, other);
    EXPECT_NE(w.message().find(want), std::string::npos) << w.ToString();
    EXPECT_FALSE(fs::exists(other_path));
  }
  EXPECT_EQ(back.machine, "kept");

  // A log without the attribute (older logs, other writers) is matched by the name alone.
  ASSERT_TRUE(WriteLog(path_, MakeLog(true)).ok());
  MachineConfig longer = machine_;
  longer.bucket.length = 1.95;
  EXPECT_TRUE(ReadLog(path_, longer, &back).ok());
  EXPECT_FALSE(back.machine_config.has_value());
  ASSERT_TRUE(InspectLogFile(path_, longer, &image).ok());
  EXPECT_FALSE(image.machine_config_recorded);
}

TEST_F(LogTest, RejectsAMachineConfigAttributeThatIsNotTheLogsMachine) {
  WriteValid();
  SetStringAttribute(path_, "/", "machine_config", "{\"name\": ");
  ExpectRejected(Read(), StatusCode::kParseError, {"machine_config"});
  Json j = MachineConfigToJson(machine_);
  j["bucket"]["width"] = -1.0;
  SetStringAttribute(path_, "/", "machine_config", j.dump());
  ExpectRejected(Read(), StatusCode::kInvalidArgument, {"machine_config", "bucket.width"});
  j = MachineConfigToJson(machine_);
  j["name"] = "another machine";
  SetStringAttribute(path_, "/", "machine_config", j.dump());
  ExpectRejected(Read(), StatusCode::kInvalidArgument,
                 {"machine_config: name \"another machine\" is not the root attribute machine"});
  LogFileImage image;
  ExpectRejected(InspectLogFile(path_, machine_, &image), StatusCode::kInvalidArgument,
                 {"another machine"});
  LogFile log = MakeLog(false);
  log.machine_config = machine_;
  log.machine_config->name = "another machine";
  const std::string other_path = (dir_ / "other.h5").string();
  EXPECT_EQ(WriteLog(other_path, log).code(), StatusCode::kInvalidArgument);
  EXPECT_FALSE(fs::exists(other_path));
  // A config the readers would refuse is not written.
  log.machine_config = machine_;
  log.machine_config->bucket.width = -1.0;
  const Status w = WriteLog(other_path, log);
  EXPECT_NE(w.message().find("machine_config: bucket.width"), std::string::npos) << w.ToString();
  EXPECT_FALSE(fs::exists(other_path));
}

TEST_F(LogTest, WriteLogReportsUnwritableDirectoryAndLeavesNothing) {
  const std::string bad = (dir_ / "missing_dir" / "log.h5").string();
  const Status s = WriteLog(bad, MakeLog(false));
  EXPECT_EQ(s.code(), StatusCode::kIoError) << s.ToString();
  EXPECT_EQ(s.message().rfind(bad + ": ", 0), 0u) << s.message();
  EXPECT_TRUE(DirEntries().empty());
}

TEST_F(LogTest, ListsCyclesWithoutLoadingThem) {
  LogFile log;
  log.machine = machine_.name;
  log.cycles.push_back(MakeCycle("001", 300, true));
  log.cycles.push_back(MakeCycle("000", 200, false));
  ASSERT_TRUE(WriteLog(path_, log).ok());
  std::vector<LogCycleInfo> infos;
  std::string name;
  const Status s = ListLogCycles(path_, &infos, &name);
  ASSERT_TRUE(s.ok()) << s.ToString();
  EXPECT_EQ(name, machine_.name);
  ASSERT_EQ(infos.size(), 2u);
  EXPECT_EQ(infos[0].id, "001");
  EXPECT_EQ(infos[0].kind, "dig");
  EXPECT_EQ(infos[0].terrain, "slope_pit_03");
  EXPECT_EQ(infos[0].operator_name, "expert_a");
  EXPECT_EQ(infos[0].round, 3);
  EXPECT_EQ(infos[0].soil, std::optional<std::string>("clay_loam"));
  EXPECT_EQ(infos[0].seed, std::optional<long long>(1234567890123LL));
  EXPECT_EQ(infos[0].num_samples, 300u);
  EXPECT_EQ(infos[0].num_scan_points, kM);
  EXPECT_TRUE(infos[0].has_truth);
  EXPECT_EQ(infos[1].id, "000");
  EXPECT_EQ(infos[1].num_samples, 200u);
  EXPECT_EQ(infos[1].num_scan_points, 0u);
  EXPECT_FALSE(infos[1].has_truth);
  EXPECT_FALSE(infos[1].soil.has_value());
}

TEST_F(LogTest, ReadsOneCycle) {
  LogFile log;
  log.machine = machine_.name;
  log.cycles.push_back(MakeCycle("000", 200, false));
  log.cycles.push_back(MakeCycle("001", 300, true));
  ASSERT_TRUE(WriteLog(path_, log).ok());
  LogCycle c;
  const Status s = ReadLogCycle(path_, "001", machine_, &c);
  ASSERT_TRUE(s.ok()) << s.ToString();
  ExpectSameCycle(c, log.cycles[1]);
  ExpectRejected(ReadLogCycle(path_, "007", machine_, &c), StatusCode::kNotFound, {"cycle 007"});
}

TEST_F(LogTest, AcceptsVariableLengthStringsAsH5pyWritesThem) {
  WriteValid();
  SetStringAttribute(path_, "/", "machine", machine_.name, /*vlen=*/true);
  SetStringAttribute(path_, "/cycles/000", "kind", "excitation", /*vlen=*/true);
  LogFile back;
  const Status s = Read(&back);
  ASSERT_TRUE(s.ok()) << s.ToString();
  EXPECT_EQ(back.machine, machine_.name);
  EXPECT_EQ(back.cycles[0].kind, "excitation");
}

TEST_F(LogTest, ReadLogLeavesOutputUntouchedOnError) {
  WriteValid();
  SetDoubleAt(path_, "/cycles/000/time", 10, std::nan(""));
  LogFile out;
  out.machine = "previous";
  EXPECT_FALSE(Read(&out).ok());
  EXPECT_EQ(out.machine, "previous");
  EXPECT_TRUE(out.cycles.empty());
}

TEST_F(LogTest, RejectsInvalidOptions) {
  WriteValid();
  LogReadOptions options;
  options.angle_margin = -0.1;
  std::string why;
  EXPECT_FALSE(options.IsValid(&why));
  EXPECT_NE(why.find("angle_margin"), std::string::npos);
  ExpectRejected(Read(nullptr, options), StatusCode::kInvalidArgument, {"angle_margin"});
}

TEST_F(LogTest, ValidateCycleNamesCycleAndField) {
  LogCycle c = MakeCycle("004", 100, true);
  EXPECT_TRUE(ValidateCycle(c).ok());
  EXPECT_TRUE(ValidateCycle(c, machine_).ok());
  c.terrain_scan.resize(0, 3);
  const Status s = ValidateCycle(c);
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(s.message(), "cycle 004: terrain_scan_ring: present without terrain_scan");
  c = MakeCycle("004", 100, false);
  c.joint_angle(42, 0) = machine_.joint_limits.boom.min - 0.2;  // boom relative angle = th1
  EXPECT_TRUE(ValidateCycle(c).ok());                           // no machine: no range check
  const Status r = ValidateCycle(c, machine_);
  EXPECT_EQ(r.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(r.message().rfind("cycle 004: joint_angle[42]: boom relative angle", 0), 0u)
      << r.message();
  // Pressures in bar or kPa (read as Pa: 1e5, 1e3 times too small) are refused; just above the
  // threshold, 0.1 MPa, they pass.
  for (const double unit : {1e5, 1e3}) {
    c = MakeCycle("004", 100, false);
    c.cylinder_pressure /= unit;
    EXPECT_TRUE(ValidateCycle(c).ok());
    const Status p = ValidateCycle(c, machine_);
    EXPECT_EQ(p.code(), StatusCode::kInvalidArgument) << unit;
    EXPECT_NE(p.message().find("cycle 004: cylinder_pressure: the largest reading of the cycle"),
              std::string::npos)
        << p.message();
    EXPECT_NE(p.message().find("(bar or kPa?)"), std::string::npos) << p.message();
  }
  c = MakeCycle("004", 100, false);
  c.cylinder_pressure *= (1.0 + 1e-9) * kLogMinPeakPressure / c.cylinder_pressure.maxCoeff();
  EXPECT_TRUE(ValidateCycle(c, machine_).ok());
}

// Rates in other units than rad/s of the logged angles are refused against the angles
// themselves: the test cycle's rates are the angles' exact derivatives (gain 1); in deg/s
// (57.3x), of the wrong sign, or just past the factor 2 either way they fail, naming the
// joint; just inside it they pass, and so does a joint that hardly moves, whatever its rates.
TEST_F(LogTest, RatesInOtherUnitsThanTheAnglesAreRefused) {
  const LogCycle good = MakeCycle("004", 1000, true);  // 10 s: every joint travels > 0.2 rad
  ASSERT_TRUE(ValidateCycle(good, machine_).ok());
  const double deg = 180.0 / kPi;
  for (const double scale : {deg, -1.0, 2.0 * 1.02, 0.5 / 1.02}) {
    LogCycle c = good;
    c.joint_velocity.col(1) *= scale;
    EXPECT_TRUE(ValidateCycle(c).ok());  // no machine: the structure only
    const Status st = ValidateCycle(c, machine_);
    EXPECT_EQ(st.code(), StatusCode::kInvalidArgument) << scale;
    EXPECT_EQ(
        st.message().rfind("cycle 004: joint_velocity[:][1] (arm): the rates integrate to ", 0), 0u)
        << st.message();
    EXPECT_NE(st.message().find("(deg/s? the sign?)"), std::string::npos) << st.message();
  }
  LogCycle c = good;
  c.joint_velocity.col(1) *= deg;
  EXPECT_NE(ValidateCycle(c, machine_).message().find("integrate to 57."), std::string::npos);
  for (const double scale : {2.0 / 1.02, 0.5 * 1.02}) {
    c = good;
    c.joint_velocity.col(2) *= scale;
    EXPECT_TRUE(ValidateCycle(c, machine_).ok()) << scale;
  }
  // A joint at rest (the boom's angle held) is not judged: any rates pass for it.
  c = good;
  c.joint_angle.col(0).setConstant(good.joint_angle(0, 0));
  c.joint_velocity.col(0) *= deg;
  EXPECT_TRUE(ValidateCycle(c, machine_).ok()) << ValidateCycle(c, machine_).message();
  // Angles reported in (-pi, pi] judge the same (the bucket's, which pass -pi, wrapped there).
  c = good;
  for (Eigen::Index i = 0; i < c.joint_angle.rows(); ++i) {
    c.joint_angle(i, 2) = WrapAngle(c.joint_angle(i, 2));  // it passes -pi in this cycle
  }
  ASSERT_GT(c.joint_angle.col(2).maxCoeff() - c.joint_angle.col(2).minCoeff(), 5.0);
  EXPECT_TRUE(ValidateCycle(c, machine_).ok()) << ValidateCycle(c, machine_).message();
  // Without rates (they are optional) nothing is compared.
  c = good;
  c.joint_velocity.resize(0, 3);
  EXPECT_TRUE(ValidateCycle(c, machine_).ok());
}

// ---------------------------------------------------------------------------------------------
// Rejections: one test each; the message names the file, the cycle and the field.

TEST_F(LogTest, RejectsMissingFile) {
  ExpectRejected(Read(), StatusCode::kNotFound, {"cannot open"});
}

TEST_F(LogTest, RejectsFileThatIsNotHdf5) {
  std::ofstream(path_) << "{\"schema\": \"xcv-log\"}\n";
  ExpectRejected(Read(), StatusCode::kParseError, {"not an HDF5 file"});
}

TEST_F(LogTest, RejectsMissingRootAttribute) {
  WriteValid();
  RemoveAttribute(path_, "/", "version");
  ExpectRejected(Read(), StatusCode::kNotFound, {"version", "missing attribute"});
}

TEST_F(LogTest, RejectsWrongSchemaName) {
  WriteValid();
  SetStringAttribute(path_, "/", "schema", "xcv-model");
  ExpectRejected(Read(), StatusCode::kUnsupported, {"schema", "xcv-model"});
}

// Another xcv file among the logs (a force trace, an eval's traces: HDF5 with a `format` and no
// `schema`) says what it is; it was "schema: missing attribute" (not_found).
TEST_F(LogTest, RejectsOtherXcvFileByItsFormat) {
  WriteValid();
  RemoveAttribute(path_, "/", "schema");
  ExpectRejected(Read(), StatusCode::kNotFound, {"schema: missing attribute"});
  SetStringAttribute(path_, "/", "format", "xcv-force-trace");
  ExpectRejected(Read(), StatusCode::kUnsupported,
                 {"schema: missing attribute: this is an 'xcv-force-trace' file, not an xcv-log"});
}

TEST_F(LogTest, RejectsWrongVersion) {
  WriteValid();
  SetIntAttribute(path_, "/", "version", 2);
  ExpectRejected(Read(), StatusCode::kUnsupported, {"version", "2"});
}

TEST_F(LogTest, RejectsRootAttributeOfWrongType) {
  WriteValid();
  SetStringAttribute(path_, "/", "version", "1");
  ExpectRejected(Read(), StatusCode::kInvalidArgument, {"version", "string"});
}

TEST_F(LogTest, RejectsMissingCyclesGroup) {
  WriteValid();
  RemoveLink(path_, "/cycles");
  ExpectRejected(Read(), StatusCode::kNotFound, {"cycles", "missing group"});
}

TEST_F(LogTest, RejectsFileWithoutCycles) {
  WriteValid();
  RemoveLink(path_, "/cycles/000");
  ExpectRejected(Read(), StatusCode::kInvalidArgument, {"cycles", "no cycles"});
}

TEST_F(LogTest, RejectsMissingCycleAttribute) {
  WriteValid();
  RemoveAttribute(path_, "/cycles/000", "operator");
  ExpectRejected(Read(), StatusCode::kNotFound, {"cycle 000", "operator", "missing attribute"});
}

TEST_F(LogTest, RejectsMissingRequiredDataset) {
  WriteValid();
  RemoveLink(path_, "/cycles/000/cylinder_pressure");
  ExpectRejected(Read(), StatusCode::kNotFound,
                 {"cycle 000", "cylinder_pressure", "missing dataset"});
}

TEST_F(LogTest, RejectsWrongRank) {
  WriteValid();
  std::vector<double> t(kN);
  for (std::size_t i = 0; i < kN; ++i) t[i] = 0.01 * static_cast<double>(i);
  ReplaceDoubles(path_, "/cycles/000/time", {kN, 1}, t);
  ExpectRejected(Read(), StatusCode::kInvalidArgument, {"cycle 000", "time", "rank 2"});
}

TEST_F(LogTest, RejectsRowCountMismatchBetweenDatasets) {
  WriteValid();
  ReplaceDoubles(path_, "/cycles/000/joint_angle", {kN - 1, 3},
                 std::vector<double>(3 * (kN - 1), 0.1));
  ExpectRejected(Read(), StatusCode::kInvalidArgument,
                 {"cycle 000", "joint_angle", "1499 rows", "1500"});
}

TEST_F(LogTest, RejectsWrongColumnCount) {
  WriteValid();
  ReplaceDoubles(path_, "/cycles/000/cylinder_pressure", {kN, 5}, std::vector<double>(5 * kN, 1e6));
  ExpectRejected(Read(), StatusCode::kInvalidArgument,
                 {"cycle 000", "cylinder_pressure", "[1500,5]", "[N,6]"});
}

TEST_F(LogTest, RejectsIntegerWhereFloat64IsRequired) {
  WriteValid();
  std::vector<long long> t(kN);
  for (std::size_t i = 0; i < kN; ++i) t[i] = static_cast<long long>(i);
  ReplaceDataset(path_, "/cycles/000/time", H5T_STD_I64LE, H5T_NATIVE_LLONG, {kN}, t.data());
  ExpectRejected(Read(), StatusCode::kInvalidArgument,
                 {"cycle 000", "time", "int64", "expected float64"});
}

TEST_F(LogTest, RejectsStringWhereFloat64IsRequired) {
  WriteValid();
  H5Id type(H5Tcopy(H5T_C_S1), H5Tclose);
  H5Tset_size(type.id, 8);
  const std::vector<char> text(8 * kN, 'x');
  ReplaceDataset(path_, "/cycles/000/swing_angle", type.id, type.id, {kN}, text.data());
  ExpectRejected(Read(), StatusCode::kInvalidArgument,
                 {"cycle 000", "swing_angle", "string", "expected float64"});
}

TEST_F(LogTest, RejectsNaN) {
  WriteValid();
  SetDoubleAt(path_, "/cycles/000/joint_velocity", 7 * 3 + 2, std::nan(""));
  ExpectRejected(Read(), StatusCode::kInvalidArgument,
                 {"cycle 000", "joint_velocity[7][2]", "not finite"});
}

TEST_F(LogTest, RejectsInfinity) {
  WriteValid();
  SetDoubleAt(path_, "/cycles/000/truth/soil_force", 3 * 2 + 1,
              std::numeric_limits<double>::infinity());
  ExpectRejected(Read(), StatusCode::kInvalidArgument,
                 {"cycle 000", "truth/soil_force[3][1]", "not finite"});
}

TEST_F(LogTest, RejectsTimeNotStrictlyIncreasing) {
  WriteValid();
  const LogCycle c = MakeCycle("000", kN, true);
  SetDoubleAt(path_, "/cycles/000/time", 57, c.time[56]);
  ExpectRejected(Read(), StatusCode::kInvalidArgument,
                 {"cycle 000", "time[57]", "not greater than time[56]"});
}

TEST_F(LogTest, RejectsFewerThanTwoSamples) {
  WriteValid(/*full=*/false);
  const LogCycle c = MakeCycle("000", 1, false);
  ReplaceDoubles(path_, "/cycles/000/time", {1}, c.time);
  ReplaceDoubles(path_, "/cycles/000/joint_angle", {1, 3},
                 std::vector<double>(c.joint_angle.data(), c.joint_angle.data() + 3));
  ReplaceDoubles(path_, "/cycles/000/cylinder_pressure", {1, 6},
                 std::vector<double>(c.cylinder_pressure.data(), c.cylinder_pressure.data() + 6));
  ExpectRejected(Read(), StatusCode::kInvalidArgument,
                 {"cycle 000", "time", "1 sample", "at least 2"});
}

TEST_F(LogTest, RejectsJointAngleOutsideLimits) {
  WriteValid();
  const LogCycle c = MakeCycle("000", kN, true);
  const Kinematics kin(machine_);
  Vec3 rel = kin.Relative(c.joint_angle.row(120).transpose());
  const auto write_row = [&](const Vec3& r) {
    const Vec3 theta = kin.Absolute(r);
    for (std::size_t j = 0; j < 3; ++j) {
      SetDoubleAt(path_, "/cycles/000/joint_angle", 120 * 3 + j, theta(Eigen::Index(j)));
    }
  };
  // Inside the margin (0.05 rad) the sample is accepted.
  rel.y() = machine_.joint_limits.arm.max + 0.04;
  write_row(rel);
  EXPECT_TRUE(Read().ok()) << Read().ToString();
  rel.y() = machine_.joint_limits.arm.max + 0.1;
  write_row(rel);
  ExpectRejected(Read(), StatusCode::kInvalidArgument,
                 {"cycle 000", "joint_angle[120]", "arm", "joint limits"});
  LogReadOptions lax;
  lax.check_machine_ranges = false;
  EXPECT_TRUE(Read(nullptr, lax).ok());
}

TEST_F(LogTest, RejectsNegativePressure) {
  WriteValid();
  SetDoubleAt(path_, "/cycles/000/cylinder_pressure", 120 * 6 + 4, -2.1e5);
  ExpectRejected(Read(), StatusCode::kInvalidArgument,
                 {"cycle 000", "cylinder_pressure[120][4]", "bucket_head", "negative"});
}

TEST_F(LogTest, RejectsPressureAboveRelief) {
  WriteValid();
  const double relief = machine_.hydraulics.main_relief_pressure;
  SetDoubleAt(path_, "/cycles/000/cylinder_pressure", 30 * 6 + 1, 1.05 * relief);
  EXPECT_TRUE(Read().ok());  // relief overshoot within 10 %
  SetDoubleAt(path_, "/cycles/000/cylinder_pressure", 30 * 6 + 1, 1.2 * relief);
  ExpectRejected(Read(), StatusCode::kInvalidArgument,
                 {"cycle 000", "cylinder_pressure[30][1]", "boom_rod", "main relief"});
}

TEST_F(LogTest, RejectsWrongKind) {
  WriteValid();
  SetStringAttribute(path_, "/cycles/000", "kind", "digging");
  ExpectRejected(Read(), StatusCode::kInvalidArgument, {"cycle 000", "kind", "digging"});
}

// A tool reads the bytes it hashed: after InspectLogFile the log on disk is replaced (and then
// removed), and the image still reads the original cycle, whose bytes its SHA-256 is of.
TEST_F(LogTest, AnInspectedLogIsReadFromTheBytesItHashed) {
  const LogFile original = MakeLog(true);
  ASSERT_TRUE(WriteLog(path_, original).ok());
  const std::string bytes = ReadBytes(path_);
  LogFileImage image;
  const Status s = InspectLogFile(path_, machine_, &image);
  ASSERT_TRUE(s.ok()) << s.ToString();
  EXPECT_EQ(image.path, path_);
  EXPECT_TRUE(image.bytes == bytes);
  EXPECT_EQ(image.sha256, Sha256Hex(bytes));
  ASSERT_EQ(image.cycles.size(), 1u);
  EXPECT_EQ(image.cycles[0].num_samples, kN);

  LogFile changed = MakeLog(true);
  changed.cycles[0].round = 7;
  changed.cycles[0].joint_angle(3, 1) += 1e-3;
  ASSERT_TRUE(WriteLog(path_, changed).ok());
  LogFile from_file;
  ASSERT_TRUE(Read(&from_file).ok());
  EXPECT_EQ(from_file.cycles[0].round, 7);  // the file did change

  LogFile from_image;
  ASSERT_TRUE(ReadLog(image, machine_, &from_image).ok());
  ASSERT_EQ(from_image.cycles.size(), 1u);
  ExpectSameCycle(from_image.cycles[0], original.cycles[0]);
  fs::remove(path_);
  LogCycle one;
  const Status c = ReadLogCycle(image, "000", machine_, &one);
  ASSERT_TRUE(c.ok()) << c.ToString();
  ExpectSameCycle(one, original.cycles[0]);
  ExpectRejected(ReadLogCycle(image, "001", machine_, &one), StatusCode::kNotFound, {"cycle 001"});

  // Bytes that are not a log: named by the file they came from.
  LogFileImage bad = image;
  bad.bytes = "{\"schema\": \"xcv-log\"}\n";
  ExpectRejected(ReadLog(bad, machine_, &from_image), StatusCode::kParseError,
                 {"not an HDF5 file"});
  bad.bytes = bytes.substr(0, bytes.size() / 2);
  ExpectRejected(ReadLogCycle(bad, "000", machine_, &one), StatusCode::kParseError,
                 {"truncated or corrupt"});
  bad.bytes.clear();
  ExpectRejected(ReadLog(bad, machine_, &from_image), StatusCode::kParseError,
                 {"not an HDF5 file"});
  ExpectSameCycle(from_image.cycles[0], original.cycles[0]);  // unchanged on error
}

// A log directory's *.h5 entries: a broken link is an error naming it (the log behind it
// dropped out of the set without a word), .H5 counts, other files, hidden files and
// sub-directories do not.
TEST_F(LogTest, ALogDirectoryWithABrokenLinkIsRefused) {
  const fs::path dir = fs::path(path_).parent_path() / "dir";
  fs::create_directories(dir / "sub");
  ASSERT_TRUE(WriteLog((dir / "a.h5").string(), MakeLog(true)).ok());
  LogFile other = MakeLog(true);
  other.cycles[0].round = 7;
  ASSERT_TRUE(WriteLog((dir / "B.H5").string(), other).ok());
  std::ofstream((dir / "notes.txt").string()) << "not a log";
  std::ofstream((dir / "sub" / "c.h5").string()) << "not read";
  fs::create_symlink("user@host.1234", dir / ".#a.h5");  // an editor's lock file: not a log
  std::vector<std::string> files;
  ASSERT_TRUE(ExpandLogInputs({dir.string()}, &files).ok());
  EXPECT_EQ(files, (std::vector<std::string>{(dir / "B.H5").string(), (dir / "a.h5").string()}));
  fs::create_symlink(dir / "unmounted" / "d.h5", dir / "d.h5");
  const Status st = ExpandLogInputs({dir.string()}, &files);
  EXPECT_EQ(st.code(), StatusCode::kNotFound);
  EXPECT_EQ(st.message().rfind((dir / "d.h5").string() + ": not a regular file", 0), 0u)
      << st.message();
}

// A log given twice is refused, named, however it is spelt (a directory and a file in it, a
// "dir/../" spelling, a link), and so is a copy under another name (by content): xcv-train
// trained on a cycle it also held out.
TEST_F(LogTest, ALogGivenTwiceIsRefused) {
  ASSERT_TRUE(WriteLog(path_, MakeLog(true)).ok());
  const fs::path file(path_), dir = file.parent_path();
  const std::string spelt = (dir / ".." / dir.filename() / file.filename()).string();
  const std::string link = (dir / "link.h5").string(), copy = (dir / "copy.h5").string();
  fs::create_symlink(file, link);
  std::vector<std::string> files = {"sentinel"};
  for (const std::vector<std::string>& inputs : std::vector<std::vector<std::string>>{
           {path_, path_}, {dir.string(), path_}, {path_, spelt}, {path_, link}}) {
    const Status st = ExpandLogInputs(inputs, &files);
    EXPECT_EQ(st.code(), StatusCode::kInvalidArgument) << inputs[1];
    EXPECT_EQ(st.message().rfind(inputs[1] + ": the same file as ", 0), 0u) << st.message();
    EXPECT_NE(st.message().find("a log given twice"), std::string::npos) << st.message();
  }
  EXPECT_EQ(files, std::vector<std::string>{"sentinel"});  // unchanged on error
  fs::remove(link);
  fs::copy_file(file, copy);
  ASSERT_TRUE(ExpandLogInputs({path_, copy}, &files).ok());
  DistinctLogs distinct;
  LogFileImage a, b;
  ASSERT_TRUE(InspectLogFile(path_, machine_, &a).ok());
  ASSERT_TRUE(InspectLogFile(copy, machine_, &b).ok());
  EXPECT_TRUE(distinct.Add(a).ok());
  const Status st = distinct.Add(b);
  EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(st.message().rfind(copy + ": the same content as " + path_, 0), 0u) << st.message();
  LogFile other = MakeLog(true);
  other.cycles[0].round = 9;
  ASSERT_TRUE(WriteLog(copy, other).ok());
  ASSERT_TRUE(InspectLogFile(copy, machine_, &b).ok());
  EXPECT_TRUE(distinct.Add(b).ok());  // different bytes
  // Another log of the same file name in another directory: its cycles would share their names
  // ("log.h5:000") with the first's in the reports and in --holdout.
  const fs::path elsewhere = dir / "elsewhere";
  fs::create_directories(elsewhere);
  const std::string same_name = (elsewhere / file.filename()).string();
  other.cycles[0].round = 8;
  ASSERT_TRUE(WriteLog(same_name, other).ok());
  LogFileImage c;
  ASSERT_TRUE(InspectLogFile(same_name, machine_, &c).ok());
  const Status named = distinct.Add(c);
  EXPECT_EQ(named.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(named.message().rfind(same_name + ": the same file name as " + path_, 0), 0u)
      << named.message();
  fs::remove(copy);
}

// Listing (what the tools that take one kind of cycle read first) rejects it too: an unknown
// kind is an error, not a cycle of the other kind to skip.
TEST_F(LogTest, ListingRejectsAnUnknownKind) {
  LogFile log = MakeLog(false);
  log.cycles.push_back(MakeCycle("001", 200, false));
  ASSERT_TRUE(WriteLog(path_, log).ok());
  SetStringAttribute(path_, "/cycles/001", "kind", "foo");
  std::vector<LogCycleInfo> infos;
  ExpectRejected(ListLogCycles(path_, &infos), StatusCode::kInvalidArgument,
                 {"cycle 001: kind: 'foo' is not one of 'dig', 'excitation'"});
  EXPECT_TRUE(infos.empty());
  LogFileImage summary;
  ExpectRejected(InspectLogFile(path_, machine_, &summary), StatusCode::kInvalidArgument,
                 {"cycle 001", "kind", "foo"});
}

// A dataset's shape is metadata: a chunked `time` of 2^40 rows with nothing written is a few kB,
// and the reader sized its buffer from it (std::bad_alloc: xcv-train aborted).
TEST_F(LogTest, RejectsAShapeBeyondTheRowLimitBeforeAllocating) {
  WriteValid();
  EditFile(path_, [](hid_t f) {
    const char* link = "/cycles/000/time";
    ASSERT_GE(H5Ldelete(f, link, H5P_DEFAULT), 0);
    const hsize_t dims[1] = {hsize_t{1} << 40};
    const hsize_t chunk[1] = {1024};
    H5Id space(H5Screate_simple(1, dims, nullptr), H5Sclose);
    H5Id dcpl(H5Pcreate(H5P_DATASET_CREATE), H5Pclose);
    ASSERT_GE(H5Pset_chunk(dcpl.id, 1, chunk), 0);
    H5Id d(H5Dcreate2(f, link, H5T_IEEE_F64LE, space.id, H5P_DEFAULT, dcpl.id, H5P_DEFAULT),
           H5Dclose);
    ASSERT_GE(d.id, 0);
  });
  EXPECT_LT(fs::file_size(path_), 4u << 20);
  ExpectRejected(Read(), StatusCode::kInvalidArgument,
                 {"cycle 000", "time", "1099511627776 rows, more than the limit of 16777216"});
  std::vector<LogCycleInfo> infos;
  ExpectRejected(ListLogCycles(path_, &infos), StatusCode::kInvalidArgument,
                 {"cycle 000", "time", "rows, more than the limit"});
}

TEST_F(LogTest, RejectsTerrainScanThatIsNotMx3) {
  WriteValid();
  ReplaceDoubles(path_, "/cycles/000/terrain_scan", {kM, 2}, std::vector<double>(2 * kM, 1.0));
  ExpectRejected(Read(), StatusCode::kInvalidArgument,
                 {"cycle 000", "terrain_scan", "[5000,2]", "[M,3]"});
}

TEST_F(LogTest, RejectsTerrainScanRingOfWrongLength) {
  WriteValid();
  const std::vector<std::uint8_t> ring(kM - 1, 3);
  ReplaceDataset(path_, "/cycles/000/terrain_scan_ring", H5T_STD_U8LE, H5T_NATIVE_UINT8, {kM - 1},
                 ring.data());
  ExpectRejected(Read(), StatusCode::kInvalidArgument,
                 {"cycle 000", "terrain_scan_ring", "4999 rows", "5000"});
}

TEST_F(LogTest, RejectsTerrainScanRingAbove15) {
  WriteValid();
  SetUint8At(path_, "/cycles/000/terrain_scan_ring", 7, 16);
  ExpectRejected(Read(), StatusCode::kInvalidArgument,
                 {"cycle 000", "terrain_scan_ring[7]", "16", "15"});
}

TEST_F(LogTest, RejectsTerrainScanRingOfWrongDtype) {
  WriteValid();
  const std::vector<long long> ring(kM, 3);
  ReplaceDataset(path_, "/cycles/000/terrain_scan_ring", H5T_STD_I64LE, H5T_NATIVE_LLONG, {kM},
                 ring.data());
  ExpectRejected(Read(), StatusCode::kInvalidArgument,
                 {"cycle 000", "terrain_scan_ring", "int64", "expected uint8"});
}

TEST_F(LogTest, RejectsUnknownMember) {
  WriteValid();
  ReplaceDoubles(path_, "/cycles/000/joint_velocities", {kN, 3}, std::vector<double>(3 * kN));
  ExpectRejected(Read(), StatusCode::kInvalidArgument,
                 {"cycle 000", "joint_velocities", "unknown member"});
}

TEST_F(LogTest, RejectsTruthProfileThatIsNotIncreasing) {
  WriteValid();
  SetDoubleAt(path_, "/cycles/000/truth/terrain_profile_x", 400, 0.0);
  ExpectRejected(Read(), StatusCode::kInvalidArgument,
                 {"cycle 000", "truth/terrain_profile_x[400]", "strictly increasing"});
}

}  // namespace
}  // namespace xcv::offline
