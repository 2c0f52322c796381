// Tests of the observer replay and the force-trace file (xcv/offline/force_trace.h), and of the
// H5Tree writer it uses (xcv/offline/h5_tree.h):
//  - H5Tree: round trip read back with the raw HDF5 C API (shapes, values, attribute types and
//    values, insertion order, the compressed path); a failed write leaves the old file as it was
//    and no temporary;
//  - replay on the shipped dig logs with parameters identified from the shipped excitation log,
//    against truth/soil_force; replay equals running MomentumObserver by hand;
//  - defined handling of rejected samples and time gaps; write -> read exact;
//  - read errors that name file, cycle and field; bad input that writes nothing.
// Figures are printed (grep "force_trace:").
#include "xcv/offline/force_trace.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <hdf5.h>
#include <unistd.h>

#include "xcv/dynamics.h"
#include "xcv/json_io.h"
#include "xcv/momentum_observer.h"
#include "xcv/offline/h5_tree.h"
#include "xcv/offline/identify.h"
#include "xcv/offline/log.h"
#include "xcv/types.h"

#include "support/h5_edit.h"
#include "support/h5_read.h"
#include "support/shipped_machine.h"
#include "support/temp_dir.h"

namespace xcv::offline {
namespace {

namespace fs = std::filesystem;

const MachineConfig& Machine() { return testing::ShippedMachine(); }

std::string TempDir() { return testing::TestTempDir("force_trace_test"); }

using testing::RawChildrenInCreationOrder;
using testing::RawDims;
using testing::RawNumberAttr;
using testing::RawStringAttr;
using testing::RawValues;
using testing::ShippedLog;

const std::vector<std::string>& ShippedDigLogs() {
  static const std::vector<std::string> names = {"dig_flat_s1.h5",    "dig_flat_s2.h5",
                                                 "dig_slope20_s1.h5", "dig_slope20_s2.h5",
                                                 "dig_slope28_s1.h5", "dig_slope28_s2.h5"};
  return names;
}

std::string ReadBytes(const std::string& path) {
  std::string bytes;
  EXPECT_TRUE(ReadTextFile(path, &bytes).ok()) << path;
  return bytes;
}

std::vector<std::string> Temporaries(const std::string& path) {
  std::vector<std::string> out;
  const fs::path p(path);
  for (const auto& e : fs::directory_iterator(p.parent_path())) {
    const std::string name = e.path().filename().string();
    if (name.rfind(p.filename().string() + ".tmp", 0) == 0) out.push_back(name);
  }
  return out;
}

void ExpectContains(const Status& s, const std::vector<std::string>& needles) {
  EXPECT_FALSE(s.ok());
  for (const std::string& n : needles) {
    EXPECT_NE(s.message().find(n), std::string::npos)
        << "missing \"" << n << "\" in " << s.message();
  }
}

// Parameters identified from the shipped excitation log (as identify_test does), also written
// to a file for RunReplay.
struct Identified {
  Status status;
  DynamicsParams params;
  std::string path;
};

const Identified& IdentifiedParams() {
  static const Identified id = [] {
    Identified out;
    IdentifyData data;
    out.status = LoadIdentifyData({ShippedLog("excitation.h5")}, Machine(), &data);
    if (!out.status.ok()) return out;
    std::vector<NamedCycle> cycles = data.cycles;
    IdentifyResult r;
    IdentifyProvenance prov;
    prov.created = "2026-01-01T00:00:00Z";
    prov.data_digest = data.digest;
    out.status = IdentifyDynamics(Machine(), cycles, IdentifyOptions(), prov, &r);
    if (!out.status.ok()) return out;
    out.params = r.params;
    out.path = TempDir() + "/dynamics.json";
    out.status = WriteDynamicsParams(out.path, out.params);
    return out;
  }();
  return id;
}

// --- H5Tree -------------------------------------------------------------------------------------

TEST(H5Tree, RoundTripWithTheRawApi) {
  H5Tree tree;
  tree.SetAttribute("", "format", "test-format");
  tree.SetAttribute("", "version", 3LL);
  tree.SetAttribute("", "scale", 0.125);
  tree.SetAttribute("", "format", std::string("test-format-2"));  // replaces, keeps position
  Eigen::Matrix<double, 2, 3> m;
  m << 1.0, 2.0, 3.0, 4.0, 5.0, -6.5;
  tree.AddMatrix("zeta/m", m);  // created first: must be listed before "alpha"
  tree.AddVector("zeta/v", {0.5, 1.5, 2.5});
  tree.AddIntVector("zeta/codes", {7, -2, 0, 1LL << 40});
  tree.SetAttribute("zeta", "label", "z");
  tree.AddVector("alpha/beta/big", std::vector<double>(5000, 0.0));  // compressed path
  std::vector<double> big(6000);
  for (std::size_t i = 0; i < big.size(); ++i) big[i] = 0.001 * static_cast<double>(i);
  tree.AddArray("alpha/beta/big", big, 2000, 3);  // replaces the dataset of the same path
  tree.AddVector("alpha/nan", {std::nan(""), 1.0});
  const std::string path = TempDir() + "/tree.h5";
  const Status s = tree.Write(path);
  ASSERT_TRUE(s.ok()) << s.ToString();
  EXPECT_TRUE(Temporaries(path).empty());

  const hid_t f = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  ASSERT_GE(f, 0);
  EXPECT_EQ(RawStringAttr(f, "format"), "test-format-2");
  EXPECT_EQ((RawNumberAttr<long long>(f, "version", H5T_INTEGER, H5T_NATIVE_LLONG)), 3);
  EXPECT_EQ((RawNumberAttr<double>(f, "scale", H5T_FLOAT, H5T_NATIVE_DOUBLE)), 0.125);
  // Attribute order as set.
  H5O_info_t oinfo;
  ASSERT_GE(H5Oget_info(f, &oinfo), 0);
  EXPECT_EQ(oinfo.num_attrs, 3u);
  // Insertion order also on the root group ("zeta" was added before "alpha").
  EXPECT_EQ(RawChildrenInCreationOrder(f), (std::vector<std::string>{"zeta", "alpha"}));
  const hid_t z = H5Gopen2(f, "zeta", H5P_DEFAULT);
  ASSERT_GE(z, 0);
  EXPECT_EQ(RawChildrenInCreationOrder(z), (std::vector<std::string>{"m", "v", "codes"}));
  EXPECT_EQ(RawStringAttr(z, "label"), "z");
  EXPECT_EQ(RawDims(z, "m"), (std::vector<hsize_t>{2, 3}));
  EXPECT_EQ((RawValues<double>(z, "m", H5T_NATIVE_DOUBLE, 6)),
            (std::vector<double>{1.0, 2.0, 3.0, 4.0, 5.0, -6.5}));  // row-major
  EXPECT_EQ(RawDims(z, "v"), (std::vector<hsize_t>{3}));
  EXPECT_EQ((RawValues<double>(z, "v", H5T_NATIVE_DOUBLE, 3)),
            (std::vector<double>{0.5, 1.5, 2.5}));
  EXPECT_EQ(RawDims(z, "codes"), (std::vector<hsize_t>{4}));
  {
    const hid_t d = H5Dopen2(z, "codes", H5P_DEFAULT);
    const hid_t t = H5Dget_type(d);
    EXPECT_EQ(H5Tget_class(t), H5T_INTEGER);
    EXPECT_EQ(H5Tget_size(t), 8u);
    EXPECT_EQ(H5Tget_sign(t), H5T_SGN_2);
    H5Tclose(t);
    H5Dclose(d);
  }
  EXPECT_EQ((RawValues<long long>(z, "codes", H5T_NATIVE_LLONG, 4)),
            (std::vector<long long>{7, -2, 0, 1LL << 40}));
  H5Gclose(z);
  const hid_t b = H5Gopen2(f, "alpha/beta", H5P_DEFAULT);
  ASSERT_GE(b, 0);
  EXPECT_EQ(RawDims(b, "big"), (std::vector<hsize_t>{2000, 3}));
  EXPECT_EQ((RawValues<double>(b, "big", H5T_NATIVE_DOUBLE, 6000)), big);
  {
    const hid_t d = H5Dopen2(b, "big", H5P_DEFAULT);
    const hid_t dcpl = H5Dget_create_plist(d);
    EXPECT_EQ(H5Pget_layout(dcpl), H5D_CHUNKED);
    EXPECT_GE(H5Pget_nfilters(dcpl), 2);  // shuffle + deflate
    H5Pclose(dcpl);
    H5Dclose(d);
  }
  H5Gclose(b);
  const std::vector<double> nan = RawValues<double>(f, "alpha/nan", H5T_NATIVE_DOUBLE, 2);
  EXPECT_TRUE(std::isnan(nan[0]));
  EXPECT_EQ(nan[1], 1.0);
  H5Fclose(f);

  // Deterministic: the same tree gives the same bytes.
  const std::string again = TempDir() + "/tree_again.h5";
  ASSERT_TRUE(tree.Write(again).ok());
  EXPECT_EQ(ReadBytes(path), ReadBytes(again));
}

TEST(H5Tree, FailedWriteLeavesTheOldFileAndNoTemporary) {
  const std::string path = TempDir() + "/keep.h5";
  H5Tree good;
  good.SetAttribute("", "format", "ok");
  good.AddVector("a/x", {1.0, 2.0});
  ASSERT_TRUE(good.Write(path).ok());
  const std::string before = ReadBytes(path);

  H5Tree both;  // "a/b" as a dataset and as a group
  both.AddVector("a/b", {1.0});
  both.AddVector("a/b/c", {2.0});
  Status s = both.Write(path);
  ExpectContains(s, {path, "a/b", "both as a group and as a dataset"});
  EXPECT_EQ(ReadBytes(path), before);
  EXPECT_TRUE(Temporaries(path).empty());

  H5Tree shape;  // 5 values for [2,3]
  shape.AddVector("ok", {1.0});
  shape.AddArray("bad", {1, 2, 3, 4, 5}, 2, 3);
  s = shape.Write(path);
  ExpectContains(s, {path, "bad", "5 values for shape [2,3]"});
  EXPECT_EQ(ReadBytes(path), before);
  EXPECT_TRUE(Temporaries(path).empty());

  H5Tree empty;  // a zero-row dataset
  empty.AddVector("e", {});
  s = empty.Write(path);
  ExpectContains(s, {path, "e"});
  EXPECT_EQ(ReadBytes(path), before);
  EXPECT_TRUE(Temporaries(path).empty());

  const Status nodir = good.Write(TempDir() + "/no/such/dir/x.h5");
  ExpectContains(nodir, {"no/such/dir/x.h5"});
}

// --- replay -------------------------------------------------------------------------------------

TEST(ForceTraceReplay, EqualsRunningTheObserverDirectly) {
  const Identified& id = IdentifiedParams();
  ASSERT_TRUE(id.status.ok()) << id.status.ToString();
  LogFile log;
  ASSERT_TRUE(ReadLog(ShippedLog("dig_slope20_s1.h5"), Machine(), &log).ok());
  const LogCycle& c = log.cycles[1];
  ForceTrace t;
  const Status s = ReplayObserver(Machine(), id.params, ReplayOptions(), c, &t);
  ASSERT_TRUE(s.ok()) << s.ToString();
  EXPECT_EQ(t.cycle_id, c.id);
  EXPECT_EQ(t.terrain, c.terrain);
  EXPECT_EQ(t.round, c.round);
  EXPECT_EQ(t.operator_name, c.operator_name);
  EXPECT_EQ(t.rates, RateSource::kJointVelocity);
  ASSERT_EQ(t.size(), c.size());
  EXPECT_EQ(t.time, c.time);

  std::unique_ptr<MomentumObserver> obs;
  ASSERT_TRUE(MomentumObserver::Create(Machine(), id.params, MomentumObserverOptions(), &obs).ok());
  PayloadWeigher weigher(50, 0.05);
  for (std::size_t k = 0; k < c.size(); ++k) {
    const auto r = static_cast<Eigen::Index>(k);
    std::array<double, 6> p;
    for (int j = 0; j < 6; ++j) p[static_cast<std::size_t>(j)] = c.cylinder_pressure(r, j);
    const ObserverStatus st = obs->Update(c.time[k], c.joint_angle.row(r).transpose(),
                                          c.joint_velocity.row(r).transpose(), p);
    ASSERT_EQ(t.status[k], st) << k;
    ASSERT_EQ(t.f_ext(r, 0), obs->output().f_ext(0)) << k;  // bit for bit
    ASSERT_EQ(t.f_ext(r, 1), obs->output().f_ext(1)) << k;
    ASSERT_EQ(t.f_ext(r, 2), obs->output().f_ext(2)) << k;
    ASSERT_EQ(t.f_xcv[k], obs->output().f_xcv) << k;
    // The last 50 samples are held (the pre-swing pose): weigh them by hand.
    if (k + 50 >= c.size())
      weigher.Add(obs->output(), c.joint_angle.row(r).transpose(),
                  c.joint_velocity.row(r).transpose());
  }
  EXPECT_EQ(t.status.front(), ObserverStatus::kStarted);
  EXPECT_EQ(t.accepted(), static_cast<int>(c.size()));
  ASSERT_TRUE(t.payload.weighed);
  ASSERT_TRUE(weigher.ready());
  EXPECT_EQ(t.payload.samples, 50);
  EXPECT_NEAR(t.payload.mass, weigher.mass(), 1e-9 * std::abs(weigher.mass()));
  EXPECT_EQ(t.payload.t_end, c.time.back());
  EXPECT_EQ(t.payload.t_begin, c.time[c.size() - 50]);
}

// Figures of a replay of the shipped digs against truth/soil_force (means over the 18 cycles).
struct ShippedFigures {
  double mag = 0.0, mag_max = 0.0;  // |F| RMS error in the dig, % of the peak force
  double dir = 0.0, dir_max = 0.0;  // direction RMS error while |F| > peak / 2 [deg]
  double pay = 0.0, pay_max = 0.0;  // payload |error|, % of rated
  double swapped = 0.0;             // direction RMS with Fx and Fy swapped (negative control)
  int cycles = 0;
};

ShippedFigures MeasureShipped(const ReplayOptions& options, const char* label) {
  ShippedFigures f;
  const Identified& id = IdentifiedParams();
  EXPECT_TRUE(id.status.ok()) << id.status.ToString();
  if (!id.status.ok()) return f;
  double seconds = 0.0;
  std::size_t samples = 0;
  for (const std::string& name : ShippedDigLogs()) {
    LogFile log;
    EXPECT_TRUE(ReadLog(ShippedLog(name), Machine(), &log).ok());
    for (const LogCycle& c : log.cycles) {
      ForceTrace t;
      const auto t0 = std::chrono::steady_clock::now();
      EXPECT_TRUE(ReplayObserver(Machine(), id.params, options, c, &t).ok());
      seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      samples += c.size();
      ForceTraceErrors e;
      const Status s = CompareWithTruth(Machine(), t, c, &e);
      EXPECT_TRUE(s.ok()) << s.ToString();
      EXPECT_EQ(t.accepted(), static_cast<int>(c.size())) << c.id;
      EXPECT_TRUE(e.has_payload_truth) << c.id;
      std::printf(
          "force_trace %s: %-14s peak %6.1f kN  |F| RMS %5.2f %% of peak  direction RMS %5.2f deg "
          "(max %5.1f)  payload %6.0f kg for %6.0f kg (%+.2f %% of rated)\n",
          label, c.id.c_str(), e.peak_force / 1e3, e.magnitude_percent, e.direction_rms_deg,
          e.direction_max_deg, t.payload.mass, e.payload_true, e.payload_percent);
      f.mag += e.magnitude_percent;
      f.dir += e.direction_rms_deg;
      f.mag_max = std::max(f.mag_max, e.magnitude_percent);
      f.dir_max = std::max(f.dir_max, e.direction_rms_deg);
      f.pay += std::abs(e.payload_percent);
      f.pay_max = std::max(f.pay_max, std::abs(e.payload_percent));
      // Negative control: the same trace with Fx and Fy swapped must fail the direction bound.
      ForceTrace bad = t;
      bad.f_ext.col(0).swap(bad.f_ext.col(1));
      ForceTraceErrors eb;
      EXPECT_TRUE(CompareWithTruth(Machine(), bad, c, &eb).ok());
      f.swapped += eb.direction_rms_deg;
      ++f.cycles;
    }
  }
  const double n = std::max(1, f.cycles);
  f.mag /= n;
  f.dir /= n;
  f.pay /= n;
  f.swapped /= n;
  std::printf(
      "force_trace %s: %d shipped digs: |F| RMS %.2f %% of peak (mean, max %.2f), direction RMS "
      "%.2f deg (mean, max %.2f), payload |error| %.2f %% of rated (mean, max %.2f); Fx/Fy "
      "swapped: direction %.1f deg; replay %.1f ms for %zu samples (%.2f us per sample)\n",
      label, f.cycles, f.mag, f.mag_max, f.dir, f.dir_max, f.pay, f.pay_max, f.swapped,
      1e3 * seconds, samples,
      1e6 * seconds / static_cast<double>(std::max<std::size_t>(1, samples)));
  return f;
}

// The shipped digs against truth/soil_force with the default observer (kTustin, 3 Hz), with
// the identified parameters. Measured: |F| RMS 3.90 % of peak (max 5.39), direction 3.49 deg
// (max 5.48), payload 0.48 % of rated (max 1.16). Issue 5's targets (5 %, 5 deg, 1 %) are
// asserted on the means; a sign error would give ~200 %, a frame error (e.g. the joint torques
// instead of the task wrench, or Fx/Fy swapped) tens of degrees.
TEST(ForceTraceReplay, ShippedDigsAgreeWithTheTrueSoilForce) {
  const ShippedFigures f = MeasureShipped(ReplayOptions(), "tustin 3 Hz");
  EXPECT_EQ(f.cycles, 18);
  EXPECT_LE(f.mag, 5.0);
  EXPECT_LT(f.mag_max, 6.0);
  EXPECT_LE(f.dir, 5.0);
  EXPECT_LT(f.dir_max, 6.0);
  EXPECT_LE(f.pay, 1.0);
  EXPECT_LT(f.pay_max, 1.5);
  EXPECT_GT(f.swapped, 20.0);
}

// CompareWithTruth's figures on a made cycle whose answers are known by hand: the dig phase
// (from |F| > 10 % of the peak to the last sample where F is not the held soil's weight), a
// rejected sample skipped, the estimate 10 % long and turned by 2 deg where |F| > peak / 2, and
// wrong estimates outside the phase that must not count.
TEST(ForceTraceCompare, FiguresOfAMadeCycleByHand) {
  constexpr int kN = 100;
  LogCycle cycle;
  cycle.id = "made";
  ForceTrace trace;
  trace.f_ext = LogMatrixX3::Zero(kN, 3);
  cycle.truth.soil_force = LogMatrixX2::Zero(kN, 2);
  cycle.truth.bucket_soil_mass.assign(kN, 0.0);
  const Vec2 dir(-0.6, 0.8);
  const double turn = 2.0 * kPi / 180.0;
  const Mat2 rot = Rot2(turn);
  for (int k = 0; k < kN; ++k) {
    cycle.time.push_back(0.01 * k);
    trace.time.push_back(0.01 * k);
    trace.status.push_back(ObserverStatus::kOk);
    Vec2 f = Vec2::Zero(), est(3e4, 0.0);  // wrong outside the dig phase
    if (k >= 20 && k < 80) {
      const bool high = k >= 30 && k < 70;
      f = (high ? 1e5 : 0.3e5) * dir;
      est = high ? Vec2(1.1 * (rot * f)) : Vec2(1.1 * f);
    } else if (k >= 80) {  // the filled bucket held: the soil's weight only
      cycle.truth.bucket_soil_mass[static_cast<std::size_t>(k)] = 2000.0;
      f = Vec2(0.0, -2000.0 * kGravity);
    }
    cycle.truth.soil_force.row(k) = f.transpose();
    trace.f_ext.row(k).head<2>() = est.transpose();
  }
  trace.status[50] = ObserverStatus::kPressureOutOfRange;  // rejected: skipped
  trace.f_ext.row(50).head<2>() = Eigen::RowVector2d(1e9, 0.0);
  trace.payload.weighed = true;
  trace.payload.mass = 2100.0;
  ForceTraceErrors e;
  ASSERT_TRUE(CompareWithTruth(Machine(), trace, cycle, &e).ok());
  EXPECT_DOUBLE_EQ(e.peak_force, 1e5);
  EXPECT_EQ(e.dig_samples, 59);        // 20..79 without 50
  EXPECT_EQ(e.direction_samples, 39);  // 30..69 without 50
  // |1.1 R f| - |f| = 0.1 |f|: 39 samples at 1e5 N, 20 at 0.3e5 N.
  const double rms = 0.1 * std::sqrt((39.0 * 1e10 + 20.0 * 0.09e10) / 59.0);
  EXPECT_NEAR(e.magnitude_rms, rms, 1e-6 * rms);
  EXPECT_NEAR(e.magnitude_percent, 100.0 * rms / 1e5, 1e-9);
  EXPECT_NEAR(e.direction_rms_deg, 2.0, 1e-9);
  EXPECT_NEAR(e.direction_max_deg, 2.0, 1e-9);
  ASSERT_TRUE(e.has_payload_truth);
  EXPECT_EQ(e.payload_true, 2000.0);
  EXPECT_NEAR(e.payload_error, 100.0, 1e-9);
  EXPECT_NEAR(e.payload_percent, 100.0 * 100.0 / Machine().bucket.rated_payload, 1e-9);
}

// The same with ObserverDiscretisation::kPeriodMean (the pressures of the shipped logs are
// means over each 10 ms period; docs/identification.md "Observer accuracy: what limits it"),
// at 3 Hz (same bandwidth as the default) and at 5 Hz (the shipped setting).
TEST(ForceTraceReplay, PeriodMeanDiscretisationOnTheShippedDigs) {
  ReplayOptions o;
  o.observer.discretisation = ObserverDiscretisation::kPeriodMean;
  const ShippedFigures f3 = MeasureShipped(o, "period_mean 3 Hz");
  o.observer.gain.setConstant(2.0 * kPi * 5.0);
  const ShippedFigures f5 = MeasureShipped(o, "period_mean 5 Hz");
  EXPECT_EQ(f3.cycles, 18);
  EXPECT_EQ(f5.cycles, 18);
  // Measured: 3 Hz 3.60 % (max 4.93) / 3.25 deg (max 4.86), payload 0.61 % (max 1.68);
  // 5 Hz 3.12 % (max 3.67) / 3.12 deg (max 4.12), payload 0.73 % (max 1.77). Period means are
  // the more accurate at either bandwidth.
  EXPECT_LT(f3.mag, 3.9);
  EXPECT_LT(f3.dir, 3.5);
  EXPECT_LT(f5.mag, 3.5);
  EXPECT_LT(f5.mag_max, 4.5);
  EXPECT_LT(f5.dir, 3.5);
  EXPECT_LT(f5.dir_max, 4.6);
  EXPECT_LT(f5.pay, 1.0);  // target: mean payload error <= 1 % of rated
  EXPECT_GT(f5.swapped, 20.0);
}

// Central differences are exact for angles linear in time, on any grid, and the wrap into
// [-pi, pi] makes an angle that crosses +-pi no different.
TEST(AngleDifferenceRates, ExactForLinearAnglesAcrossTheWrapOnJitteredTimes) {
  LogCycle c;
  const int n = 200;
  c.joint_angle.resize(n, 3);
  const Vec3 w(0.3, -0.5, 2.0);               // [rad/s]
  const Vec3 a0(kPi - 0.2, -kPi + 0.3, 0.5);  // boom and arm cross +-pi
  for (int k = 0; k < n; ++k) {
    const double t = 0.01 * k + 0.003 * std::sin(1.7 * k);  // jittered, increasing
    c.time.push_back(t);
    for (int j = 0; j < 3; ++j) c.joint_angle(k, j) = std::remainder(a0(j) + w(j) * t, 2.0 * kPi);
  }
  const LogMatrixX3 r = AngleDifferenceRates(c);
  ASSERT_EQ(r.rows(), n);
  for (int k = 0; k < n; ++k) {
    for (int j = 0; j < 3; ++j) EXPECT_NEAR(r(k, j), w(j), 1e-9) << k << " " << j;
  }
}

// On a shipped dig the differentiated rates follow the gyro rates in sign and scale: per joint
// the least-squares gain of gyro -> differences and the correlation. Measured 1.02 / 0.98 /
// 0.84 and 0.68 / 0.82 / 0.87 (boom, arm, bucket): the 1 mrad angle noise over 20 ms is about
// 0.07 rad/s, and the slow boom has the least signal. A wrong sign gives -1, a wrong unit a
// gain far from 1.
TEST(AngleDifferenceRates, FollowTheGyroRatesOnAShippedDig) {
  LogFile log;
  ASSERT_TRUE(ReadLog(ShippedLog("dig_flat_s1.h5"), Machine(), &log).ok());
  const LogCycle& c = log.cycles[0];
  const LogMatrixX3 r = AngleDifferenceRates(c);
  for (int j = 0; j < 3; ++j) {
    const Eigen::VectorXd g = c.joint_velocity.col(j);
    const Eigen::VectorXd d = r.col(j);
    const double gain = g.dot(d) / g.squaredNorm();
    const double corr =
        (g.array() - g.mean()).matrix().dot((d.array() - d.mean()).matrix()) /
        std::sqrt((g.array() - g.mean()).square().sum() * (d.array() - d.mean()).square().sum());
    std::printf("angle differences vs gyro, joint %d: gain %.3f, correlation %.3f\n", j, gain,
                corr);
    EXPECT_NEAR(gain, 1.0, 0.25) << j;
    EXPECT_GT(corr, 0.6) << j;
  }
}

TEST(ForceTraceReplay, RatesFromAngleDifferencesWithoutGyros) {
  const Identified& id = IdentifiedParams();
  ASSERT_TRUE(id.status.ok()) << id.status.ToString();
  LogFile log;
  ASSERT_TRUE(ReadLog(ShippedLog("dig_flat_s1.h5"), Machine(), &log).ok());
  LogCycle c = log.cycles[0];
  ForceTrace gyro;
  ASSERT_TRUE(ReplayObserver(Machine(), id.params, ReplayOptions(), c, &gyro).ok());
  c.joint_velocity.resize(0, 3);  // a log without gyro rates
  ForceTrace diff;
  ASSERT_TRUE(ReplayObserver(Machine(), id.params, ReplayOptions(), c, &diff).ok());
  EXPECT_EQ(diff.rates, RateSource::kAngleDifferences);
  ForceTraceErrors eg, ed;
  ASSERT_TRUE(CompareWithTruth(Machine(), gyro, c, &eg).ok());
  ASSERT_TRUE(CompareWithTruth(Machine(), diff, c, &ed).ok());
  std::printf(
      "force_trace: %s with gyro rates |F| %.2f %% / %.2f deg; with angle differences %.2f %% / "
      "%.2f deg\n",
      c.id.c_str(), eg.magnitude_percent, eg.direction_rms_deg, ed.magnitude_percent,
      ed.direction_rms_deg);
  // Differences of noisy, jittered angle samples make noisy rates and a noisier momentum:
  // measured 23.6 % / 26.3 deg against 3.0 % / 4.0 deg with gyros on this cycle. The noise
  // dominates at digging speeds: rates scaled by 2 give 47 % / 48 deg (these bounds catch a wrong
  // unit), negated rates 24 % / 27 deg (a wrong sign is not visible in this figure;
  // AngleDifferenceRates.FollowTheGyroRatesOnAShippedDig checks it).
  EXPECT_GT(ed.magnitude_percent, eg.magnitude_percent);
  EXPECT_LT(ed.magnitude_percent, 32.0);
  EXPECT_LT(ed.direction_rms_deg, 34.0);
}

// A cycle with a pressure the observer rejects and a lost stretch of samples: nothing dropped,
// statuses recorded, NaN where rejected, restart (f_ext = 0) at the gap.
LogCycle CycleWithBadSamples(const LogCycle& c, std::size_t* rejected, std::size_t* gap) {
  LogCycle out = c;
  *rejected = 300;
  // Drop samples 500..519 (0.2 s > max_dt 0.05 s).
  const std::size_t drop0 = 500, drop1 = 520, n = c.size();
  const auto keep = static_cast<Eigen::Index>(n - (drop1 - drop0));
  out.time.clear();
  out.joint_angle.resize(keep, 3);
  out.joint_velocity.resize(keep, 3);
  out.cylinder_pressure.resize(keep, 6);
  out.swing_angle.clear();
  out.truth = LogTruth();
  Eigen::Index r = 0;
  for (std::size_t k = 0; k < n; ++k) {
    if (k >= drop0 && k < drop1) continue;
    const auto kk = static_cast<Eigen::Index>(k);
    out.time.push_back(c.time[k]);
    out.joint_angle.row(r) = c.joint_angle.row(kk);
    out.joint_velocity.row(r) = c.joint_velocity.row(kk);
    out.cylinder_pressure.row(r) = c.cylinder_pressure.row(kk);
    ++r;
  }
  out.cylinder_pressure(300, 1) = 7.0e7;  // above MomentumObserverOptions::max_pressure
  *gap = drop0;
  return out;
}

TEST(ForceTraceReplay, RejectedSamplesAndGapsAreRecorded) {
  const Identified& id = IdentifiedParams();
  ASSERT_TRUE(id.status.ok()) << id.status.ToString();
  LogFile log;
  ASSERT_TRUE(ReadLog(ShippedLog("dig_flat_s2.h5"), Machine(), &log).ok());
  std::size_t rejected = 0, gap = 0;
  const LogCycle c = CycleWithBadSamples(log.cycles[0], &rejected, &gap);
  ASSERT_TRUE(ValidateCycle(c).ok());
  ForceTrace t;
  ASSERT_TRUE(ReplayObserver(Machine(), id.params, ReplayOptions(), c, &t).ok());
  ASSERT_EQ(t.size(), c.size());
  EXPECT_EQ(t.status[rejected], ObserverStatus::kPressureOutOfRange);
  EXPECT_TRUE(std::isnan(t.f_ext(static_cast<Eigen::Index>(rejected), 0)));
  EXPECT_TRUE(std::isnan(t.f_xcv[rejected]));
  EXPECT_EQ(t.status[rejected + 1], ObserverStatus::kOk);  // continues from the sample before
  EXPECT_EQ(t.status[gap], ObserverStatus::kTimeGap);
  EXPECT_EQ(t.f_ext.row(static_cast<Eigen::Index>(gap)).norm(), 0.0);  // restarted
  EXPECT_EQ(t.status[gap + 1], ObserverStatus::kOk);
  EXPECT_EQ(t.accepted(), static_cast<int>(c.size()) - 1);
  int bad = 0;
  for (ObserverStatus s : t.status) bad += (s != ObserverStatus::kOk) ? 1 : 0;
  EXPECT_EQ(bad, 3);  // started, rejected, gap

  // An excitation cycle and a cycle with a wrong shape: errors naming the cycle.
  LogFile exc;
  ASSERT_TRUE(ReadLog(ShippedLog("excitation.h5"), Machine(), &exc).ok());
  ForceTrace unchanged = t;
  ExpectContains(ReplayObserver(Machine(), id.params, ReplayOptions(), exc.cycles[0], &unchanged),
                 {"cycle " + exc.cycles[0].id, "kind", "excitation"});
  LogCycle short_p = log.cycles[0];
  short_p.cylinder_pressure.conservativeResize(10, 6);
  ExpectContains(ReplayObserver(Machine(), id.params, ReplayOptions(), short_p, &unchanged),
                 {"cycle " + short_p.id, "cylinder_pressure"});
  EXPECT_EQ(unchanged.time, t.time);
}

// --- file ---------------------------------------------------------------------------------------

bool SameDouble(double a, double b) {
  return (std::isnan(a) && std::isnan(b)) || std::memcmp(&a, &b, sizeof(double)) == 0;
}

void ExpectSameTrace(const ForceTrace& a, const ForceTrace& b) {
  EXPECT_EQ(a.cycle_id, b.cycle_id);
  EXPECT_EQ(a.kind, b.kind);
  EXPECT_EQ(a.terrain, b.terrain);
  EXPECT_EQ(a.operator_name, b.operator_name);
  EXPECT_EQ(a.round, b.round);
  EXPECT_EQ(a.log, b.log);
  EXPECT_EQ(a.log_sha256, b.log_sha256);
  EXPECT_EQ(a.rates, b.rates);
  EXPECT_EQ(a.time, b.time);
  EXPECT_EQ(a.status, b.status);
  ASSERT_EQ(a.f_ext.rows(), b.f_ext.rows());
  ASSERT_EQ(a.f_xcv.size(), b.f_xcv.size());
  for (Eigen::Index k = 0; k < a.f_ext.rows(); ++k) {
    for (int j = 0; j < 3; ++j) ASSERT_TRUE(SameDouble(a.f_ext(k, j), b.f_ext(k, j))) << k;
    ASSERT_TRUE(
        SameDouble(a.f_xcv[static_cast<std::size_t>(k)], b.f_xcv[static_cast<std::size_t>(k)]));
  }
  EXPECT_EQ(a.payload.weighed, b.payload.weighed);
  EXPECT_EQ(a.payload.mass, b.payload.mass);
  EXPECT_EQ(a.payload.spread, b.payload.spread);
  EXPECT_EQ(a.payload.t_begin, b.payload.t_begin);
  EXPECT_EQ(a.payload.t_end, b.payload.t_end);
  EXPECT_EQ(a.payload.samples, b.payload.samples);
}

struct Written {
  std::vector<ForceTrace> traces;
  ForceTraceProvenance provenance;
  std::string path;
};

const Written& WrittenFile() {
  static const Written w = [] {
    Written out;
    const Identified& id = IdentifiedParams();
    EXPECT_TRUE(id.status.ok());
    LogFile log;
    EXPECT_TRUE(ReadLog(ShippedLog("dig_flat_s1.h5"), Machine(), &log).ok());
    for (const LogCycle& c : log.cycles) {
      ForceTrace t;
      EXPECT_TRUE(ReplayObserver(Machine(), id.params, ReplayOptions(), c, &t).ok());
      t.log = ShippedLog("dig_flat_s1.h5");
      t.log_sha256 = "abc123";
      out.traces.push_back(std::move(t));
    }
    std::size_t rejected = 0, gap = 0;
    ForceTrace bad;
    EXPECT_TRUE(ReplayObserver(Machine(), id.params, ReplayOptions(),
                               CycleWithBadSamples(log.cycles[0], &rejected, &gap), &bad)
                    .ok());
    bad.cycle_id = log.cycles[0].id;  // the same id again: stored under its own group
    out.traces.push_back(std::move(bad));
    ForceTraceProvenance& p = out.provenance;
    p.tool = "force_trace_test";
    p.tool_version = "9.9";
    p.created = "2026-01-01T00:00:00Z";
    p.machine = Machine().name;
    p.dynamics_file = id.path;
    p.dynamics_sha256 = "d1g35t";
    p.dynamics_data_digest = id.params.provenance.data_digest;
    p.options.observer.gain = Vec3(10.0, 12.0, 14.0);
    p.options.observer.discretisation = ObserverDiscretisation::kPeriodMean;
    p.options.payload_window = 40;
    p.options.payload_settle = 0.25;
    out.path = TempDir() + "/forces.h5";
    const Status s = WriteForceTraces(out.path, out.traces, p);
    EXPECT_TRUE(s.ok()) << s.ToString();
    return out;
  }();
  return w;
}

TEST(ForceTraceFile, WriteReadRoundTripIsExact) {
  const Written& w = WrittenFile();
  std::vector<ForceTrace> read;
  ForceTraceProvenance prov;
  const Status s = ReadForceTraces(w.path, &read, &prov);
  ASSERT_TRUE(s.ok()) << s.ToString();
  ASSERT_EQ(read.size(), w.traces.size());
  for (std::size_t i = 0; i < read.size(); ++i) ExpectSameTrace(read[i], w.traces[i]);
  EXPECT_EQ(prov.tool, "force_trace_test");
  EXPECT_EQ(prov.tool_version, "9.9");
  EXPECT_EQ(prov.created, "2026-01-01T00:00:00Z");
  EXPECT_EQ(prov.machine, Machine().name);
  EXPECT_EQ(prov.dynamics_file, w.provenance.dynamics_file);
  EXPECT_EQ(prov.dynamics_sha256, "d1g35t");
  EXPECT_EQ(prov.dynamics_data_digest, w.provenance.dynamics_data_digest);
  EXPECT_EQ(prov.options.observer.gain, Vec3(10.0, 12.0, 14.0));
  EXPECT_EQ(prov.options.observer.max_dt, w.provenance.options.observer.max_dt);
  EXPECT_EQ(prov.options.payload_window, 40);
  EXPECT_EQ(prov.options.payload_settle, 0.25);
  EXPECT_TRUE(prov.options.use_logged_rates);
  EXPECT_EQ(prov.options.observer.discretisation, ObserverDiscretisation::kPeriodMean);

  // Layout as documented, read with the raw API.
  const hid_t f = H5Fopen(w.path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  ASSERT_GE(f, 0);
  EXPECT_EQ(RawStringAttr(f, "format"), kForceTraceFormat);
  EXPECT_EQ((RawNumberAttr<long long>(f, "version", H5T_INTEGER, H5T_NATIVE_LLONG)), 1);
  const hid_t cycles = H5Gopen2(f, "cycles", H5P_DEFAULT);
  EXPECT_EQ(RawChildrenInCreationOrder(cycles),
            (std::vector<std::string>{"000", "001", "002", "003"}));
  const hid_t g = H5Gopen2(cycles, "002", H5P_DEFAULT);
  EXPECT_EQ(RawStringAttr(g, "cycle"), w.traces[2].cycle_id);
  const auto n = static_cast<hsize_t>(w.traces[2].size());
  EXPECT_EQ(RawDims(g, "f_ext"), (std::vector<hsize_t>{n, 3}));
  EXPECT_EQ(RawDims(g, "status"), (std::vector<hsize_t>{n}));
  H5Gclose(g);
  H5Gclose(cycles);
  H5Fclose(f);

  // Deterministic.
  const std::string again = TempDir() + "/forces_again.h5";
  ASSERT_TRUE(WriteForceTraces(again, w.traces, w.provenance).ok());
  EXPECT_EQ(ReadBytes(again), ReadBytes(w.path));
}

// Copies the written file and edits it with the raw API.
std::string EditedCopy(const std::string& tag, const std::function<void(hid_t)>& edit) {
  const std::string path = TempDir() + "/" + tag + ".h5";
  fs::copy_file(WrittenFile().path, path, fs::copy_options::overwrite_existing);
  const hid_t f = H5Fopen(path.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
  EXPECT_GE(f, 0);
  edit(f);
  H5Fclose(f);
  return path;
}

void ReplaceStringAttr(hid_t obj, const char* name, const std::string& value) {
  H5Adelete(obj, name);
  const hid_t t = H5Tcopy(H5T_C_S1);
  H5Tset_size(t, value.size());
  const hid_t s = H5Screate(H5S_SCALAR);
  const hid_t a = H5Acreate2(obj, name, t, s, H5P_DEFAULT, H5P_DEFAULT);
  H5Awrite(a, t, value.data());
  H5Aclose(a);
  H5Sclose(s);
  H5Tclose(t);
}

TEST(ForceTraceFile, ReadErrorsNameFileCycleAndField) {
  const Written& w = WrittenFile();
  const std::string id = w.traces[1].cycle_id;
  std::vector<ForceTrace> out = {ForceTrace()};
  out[0].cycle_id = "sentinel";

  const std::string fmt =
      EditedCopy("wrong_format", [](hid_t f) { ReplaceStringAttr(f, "format", "xcv-log"); });
  Status s = ReadForceTraces(fmt, &out);
  ExpectContains(s, {fmt, "format", "xcv-log", kForceTraceFormat});
  EXPECT_EQ(s.code(), StatusCode::kUnsupported);

  // observer_discretisation: optional (absent = tustin, files from before it), checked if there.
  const std::string disc = EditedCopy("bad_discretisation", [](hid_t f) {
    ReplaceStringAttr(f, "observer_discretisation", "zoh");
  });
  s = ReadForceTraces(disc, &out);
  ExpectContains(s, {disc, "observer_discretisation", "zoh", "period_mean"});
  const std::string old_file =
      EditedCopy("no_discretisation", [](hid_t f) { H5Adelete(f, "observer_discretisation"); });
  std::vector<ForceTrace> old_traces;
  ForceTraceProvenance old_prov;
  s = ReadForceTraces(old_file, &old_traces, &old_prov);
  EXPECT_TRUE(s.ok()) << s.ToString();
  EXPECT_EQ(old_prov.options.observer.discretisation, ObserverDiscretisation::kTustin);

  const std::string missing =
      EditedCopy("missing_dataset", [](hid_t f) { H5Ldelete(f, "cycles/001/f_xcv", H5P_DEFAULT); });
  s = ReadForceTraces(missing, &out);
  ExpectContains(s, {missing, "cycle " + id, "/cycles/001", "f_xcv", "missing dataset"});
  EXPECT_EQ(s.code(), StatusCode::kNotFound);

  const std::size_t n = w.traces[1].size();
  const std::string shape = EditedCopy("wrong_shape", [n](hid_t f) {
    H5Ldelete(f, "cycles/001/f_ext", H5P_DEFAULT);
    const hsize_t dims[2] = {n, 2};
    std::vector<double> v(2 * n, 0.0);
    const hid_t sp = H5Screate_simple(2, dims, nullptr);
    const hid_t d = H5Dcreate2(f, "cycles/001/f_ext", H5T_IEEE_F64LE, sp, H5P_DEFAULT, H5P_DEFAULT,
                               H5P_DEFAULT);
    H5Dwrite(d, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data());
    H5Dclose(d);
    H5Sclose(sp);
  });
  s = ReadForceTraces(shape, &out);
  ExpectContains(
      s, {shape, "cycle " + id, "f_ext", "shape [" + std::to_string(n) + ",2]", "expected [N,3]"});
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);

  const std::string rows = EditedCopy("wrong_rows", [](hid_t f) {
    H5Ldelete(f, "cycles/000/f_xcv", H5P_DEFAULT);
    const hsize_t dims[1] = {7};
    std::vector<double> v(7, 0.0);
    const hid_t sp = H5Screate_simple(1, dims, nullptr);
    const hid_t d = H5Dcreate2(f, "cycles/000/f_xcv", H5T_IEEE_F64LE, sp, H5P_DEFAULT, H5P_DEFAULT,
                               H5P_DEFAULT);
    H5Dwrite(d, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data());
    H5Dclose(d);
    H5Sclose(sp);
  });
  s = ReadForceTraces(rows, &out);
  ExpectContains(s, {rows, "cycle " + w.traces[0].cycle_id, "f_xcv", "7 rows"});

  const std::string version = EditedCopy("wrong_version", [](hid_t f) {
    H5Adelete(f, "version");
    const hid_t sp = H5Screate(H5S_SCALAR);
    const hid_t a = H5Acreate2(f, "version", H5T_STD_I64LE, sp, H5P_DEFAULT, H5P_DEFAULT);
    const long long v = 2;
    H5Awrite(a, H5T_NATIVE_LLONG, &v);
    H5Aclose(a);
    H5Sclose(sp);
  });
  ExpectContains(ReadForceTraces(version, &out), {version, "version", "2 is not supported"});

  const std::string status = EditedCopy("bad_status", [](hid_t f) {
    const hid_t d = H5Dopen2(f, "cycles/001/status", H5P_DEFAULT);
    const hid_t sp = H5Dget_space(d);
    const hsize_t start[1] = {5}, count[1] = {1};
    H5Sselect_hyperslab(sp, H5S_SELECT_SET, start, nullptr, count, nullptr);
    const hid_t mem = H5Screate_simple(1, count, nullptr);
    const long long v = 42;
    H5Dwrite(d, H5T_NATIVE_LLONG, mem, sp, H5P_DEFAULT, &v);
    H5Sclose(mem);
    H5Sclose(sp);
    H5Dclose(d);
  });
  ExpectContains(ReadForceTraces(status, &out),
                 {status, "cycle " + id, "status[5]", "42 is not an observer status"});

  // f_xcv scaled (x 1000) while f_ext is not: the two disagree (it fitted F_th = 4e7 N).
  const std::string scaled = EditedCopy("scaled_f_xcv", [](hid_t f) {
    const hid_t d = H5Dopen2(f, "cycles/001/f_xcv", H5P_DEFAULT);
    const hid_t sp = H5Dget_space(d);
    std::vector<double> v(static_cast<std::size_t>(H5Sget_simple_extent_npoints(sp)));
    H5Dread(d, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data());
    for (double& x : v) x *= 1000.0;
    H5Dwrite(d, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data());
    H5Sclose(sp);
    H5Dclose(d);
  });
  ExpectContains(ReadForceTraces(scaled, &out),
                 {scaled, "cycle " + id, "f_xcv[", "not |(Fx, Fy)| / 1e5 N of f_ext["});

  const std::string attr = EditedCopy(
      "missing_attr", [](hid_t f) { H5Adelete_by_name(f, "cycles/001", "terrain", H5P_DEFAULT); });
  ExpectContains(ReadForceTraces(attr, &out), {attr, "cycle " + id, "terrain", "missing"});

  ExpectContains(ReadForceTraces(TempDir() + "/nope.h5", &out), {"nope.h5"});
  // A dig log given as the traces: named as not a force-trace file (was not_found).
  const Status log_as_traces = ReadForceTraces(ShippedLog("dig_flat_s1.h5"), &out);
  ExpectContains(log_as_traces, {"dig_flat_s1.h5", "format: missing: not an xcv-force-trace file"});
  EXPECT_EQ(log_as_traces.code(), StatusCode::kUnsupported);
  ASSERT_EQ(out.size(), 1u);  // unchanged by every failure
  EXPECT_EQ(out[0].cycle_id, "sentinel");
}

TEST(ForceTraceFile, WriteRejectsInconsistentTracesAndWritesNothing) {
  const Written& w = WrittenFile();
  const std::string path = TempDir() + "/rejected.h5";
  std::vector<ForceTrace> traces = {w.traces[0]};
  traces[0].f_xcv.pop_back();
  ExpectContains(WriteForceTraces(path, traces, w.provenance),
                 {path, "cycle " + traces[0].cycle_id, "/cycles/000", "f_xcv"});
  traces = {w.traces[0]};
  traces[0].f_ext(10, 1) = std::nan("");
  ExpectContains(WriteForceTraces(path, traces, w.provenance),
                 {path, "f_ext[10][1]", "not finite at an accepted sample"});
  traces = {w.traces[0]};
  traces[0].f_xcv[10] = -0.5;
  ExpectContains(WriteForceTraces(path, traces, w.provenance),
                 {path, "f_xcv[10]", "negative (a magnitude)"});
  for (int what = 0; what < 2; ++what) {  // finite but beyond any machine's force
    traces = {w.traces[0]};
    if (what == 0) {
      traces[0].f_xcv[10] = 1e300;
    } else {
      traces[0].f_ext(10, 0) = -2e9;
    }
    ExpectContains(WriteForceTraces(path, traces, w.provenance),
                   {path, "f_xcv[10] / f_ext[10]", "a force beyond 1e9 N"});
  }
  ExpectContains(WriteForceTraces(path, {}, w.provenance), {path, "no traces"});
  EXPECT_FALSE(fs::exists(path));
  EXPECT_TRUE(Temporaries(path).empty());
}

// --- the tool's pipeline ------------------------------------------------------------------------

ReplayRequest Request(const std::vector<std::string>& logs, const std::string& out) {
  ReplayRequest r;
  r.logs = logs;
  r.machine_path = XCV_SOURCE_DIR "/data/machine_dx380lc.json";
  r.dynamics_path = IdentifiedParams().path;
  r.output = out;
  r.provenance.created = "2026-01-01T00:00:00Z";
  return r;
}

TEST(ForceTraceRun, WritesWhatItReplayed) {
  ASSERT_TRUE(IdentifiedParams().status.ok());
  const std::string out = TempDir() + "/run/forces.h5";
  std::vector<std::string> lines;
  ReplayRequest req = Request({ShippedLog("dig_slope28_s2.h5"), ShippedLog("excitation.h5")}, out);
  req.progress = [&lines](const std::string& l) { lines.push_back(l); };
  ReplayResult r;
  const Status s = RunReplay(req, &r);
  ASSERT_TRUE(s.ok()) << s.ToString();
  ASSERT_EQ(r.traces.size(), 3u);
  EXPECT_EQ(r.skipped.size(), 4u);  // the excitation cycles
  ASSERT_EQ(lines.size(), 5u);      // the dynamics' note, 3 cycles, "wrote"
  // The fixture's dynamics file has no machine record: said once, before the cycles.
  EXPECT_EQ(lines[0], req.dynamics_path + ": " + kDynamicsNoMachineNote);
  std::vector<ForceTrace> read;
  ForceTraceProvenance prov;
  ASSERT_TRUE(ReadForceTraces(out, &read, &prov).ok());
  ASSERT_EQ(read.size(), 3u);
  for (std::size_t i = 0; i < 3; ++i) ExpectSameTrace(read[i], r.traces[i]);
  const std::string bytes = ReadBytes(ShippedLog("dig_slope28_s2.h5"));
  EXPECT_EQ(read[0].log, ShippedLog("dig_slope28_s2.h5"));
  EXPECT_EQ(read[0].log_sha256.size(), 64u);
  EXPECT_EQ(prov.dynamics_sha256.size(), 64u);
  EXPECT_EQ(prov.dynamics_file, IdentifiedParams().path);
  EXPECT_EQ(prov.dynamics_data_digest, IdentifiedParams().params.provenance.data_digest);
  EXPECT_FALSE(prov.dynamics_data_digest.empty());
  EXPECT_EQ(prov.machine, Machine().name);
  for (const ReplayCycleReport& c : r.cycles) {
    EXPECT_TRUE(c.has_truth);
    EXPECT_LT(c.errors.magnitude_percent, 15.0) << c.name;
    EXPECT_EQ(c.rejected, 0);
  }
  // A dig whose truth force is zero throughout (it never touched soil) is replayed without a
  // truth comparison; it used to refuse the whole batch.
  LogFile log;
  ASSERT_TRUE(ReadLog(ShippedLog("dig_slope28_s2.h5"), Machine(), &log).ok());
  log.cycles[0].truth.soil_force.setZero();
  const std::string no_soil = TempDir() + "/run/no_soil.h5";
  ASSERT_TRUE(WriteLog(no_soil, log).ok());
  req = Request({no_soil}, TempDir() + "/run/no_soil_forces.h5");
  ASSERT_TRUE(RunReplay(req, &r).ok());
  ASSERT_EQ(r.cycles.size(), 3u);
  EXPECT_FALSE(r.cycles[0].has_truth);
  EXPECT_TRUE(r.cycles[1].has_truth);
  EXPECT_LT(r.cycles[1].errors.magnitude_percent, 15.0);
}

// Before any work: -o may name no input (a log, also one in a log directory; the dynamics;
// the machine config); the inputs stay as they were. A cycle of unknown kind is an error naming
// the file and the cycle, not a cycle to skip.
TEST(ForceTraceRun, AnOutputNamingAnInputAndAnUnknownKindAreRefused) {
  const std::string dir = TempDir() + "/refused";
  fs::create_directories(dir + "/logs");
  const std::string log = dir + "/logs/dig.h5", dynamics = dir + "/dynamics.json";
  fs::copy_file(ShippedLog("dig_flat_s1.h5"), log);
  ASSERT_TRUE(WriteDynamicsParams(dynamics, DynamicsParamsFromPriors(Machine())).ok());
  const std::string log_bytes = ReadBytes(log), dynamics_bytes = ReadBytes(dynamics);
  ReplayRequest req = Request({dir + "/logs"}, log);
  req.dynamics_path = dynamics;
  std::vector<std::string> lines;
  req.progress = [&lines](const std::string& line) { lines.push_back(line); };
  ReplayResult r;
  Status s = RunReplay(req, &r);
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument) << s.ToString();
  EXPECT_EQ(s.message(), "-o: " + log + " is an input (logs)");
  req.output = dir + "/logs/../dynamics.json";
  s = RunReplay(req, &r);
  EXPECT_EQ(s.message(), "-o: " + req.output + " is an input (--dynamics)");
  req.output = req.machine_path;
  s = RunReplay(req, &r);
  EXPECT_EQ(s.message(), "-o: " + req.output + " is an input (--machine)");
  EXPECT_TRUE(lines.empty()) << lines.front();
  EXPECT_EQ(ReadBytes(log), log_bytes);
  EXPECT_EQ(ReadBytes(dynamics), dynamics_bytes);

  std::vector<LogCycleInfo> infos;
  ASSERT_TRUE(ListLogCycles(log, &infos).ok());
  testing::SetStringAttribute(log, "/cycles/" + infos[1].id, "kind", "foo");
  req.output = dir + "/forces.h5";
  s = RunReplay(req, &r);
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument) << s.ToString();
  ExpectContains(s, {log + ": cycle " + infos[1].id + ": kind: 'foo'"});
  EXPECT_FALSE(fs::exists(req.output));
}

TEST(ForceTraceRun, BadInputWritesNothing) {
  ASSERT_TRUE(IdentifiedParams().status.ok());
  const std::string out = TempDir() + "/bad/forces.h5";
  ReplayResult r;
  Status s = RunReplay(Request({ShippedLog("excitation.h5")}, out), &r);
  ExpectContains(s, {"no dig cycles", "excitation.h5", "0 dig, 4 other"});
  EXPECT_EQ(s.code(), StatusCode::kNotFound);
  EXPECT_FALSE(fs::exists(out));

  // A dig log whose second cycle has five pressure channels.
  const std::string five = TempDir() + "/five_channels.h5";
  fs::copy_file(ShippedLog("dig_flat_s1.h5"), five, fs::copy_options::overwrite_existing);
  std::vector<LogCycleInfo> infos;
  ASSERT_TRUE(ListLogCycles(five, &infos).ok());
  {
    const hid_t f = H5Fopen(five.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
    ASSERT_GE(f, 0);
    const std::string link = "/cycles/" + infos[1].id + "/cylinder_pressure";
    ASSERT_GE(H5Ldelete(f, link.c_str(), H5P_DEFAULT), 0);
    const hsize_t dims[2] = {infos[1].num_samples, 5};
    std::vector<double> v(infos[1].num_samples * 5, 1e6);
    const hid_t sp = H5Screate_simple(2, dims, nullptr);
    const hid_t d =
        H5Dcreate2(f, link.c_str(), H5T_IEEE_F64LE, sp, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    H5Dwrite(d, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data());
    H5Dclose(d);
    H5Sclose(sp);
    H5Fclose(f);
  }
  s = RunReplay(Request({five}, out), &r);
  ExpectContains(s, {five, "cycle " + infos[1].id, "cylinder_pressure", "expected [N,6]"});
  EXPECT_FALSE(fs::exists(out));

  // Missing dynamics file, wrong machine name in the log's config.
  ReplayRequest req = Request({ShippedLog("dig_flat_s1.h5")}, out);
  req.dynamics_path = TempDir() + "/no_dynamics.json";
  ExpectContains(RunReplay(req, &r), {"no_dynamics.json"});
  EXPECT_FALSE(fs::exists(out));
  req = Request({ShippedLog("dig_flat_s1.h5")}, out);
  req.options.payload_window = 0;
  ExpectContains(RunReplay(req, &r), {"payload_window"});
  EXPECT_FALSE(fs::exists(out));
}

}  // namespace
}  // namespace xcv::offline
