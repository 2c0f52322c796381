#include "xcv/offline/log.h"

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <climits>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <limits>
#include <map>
#include <set>
#include <utility>

#include <fcntl.h>
#include <hdf5.h>
#include <sys/stat.h>
#include <unistd.h>

#include "xcv/json_io.h"
#include "xcv/kinematics.h"
#include "xcv/model_data.h"
#include "xcv/sha256.h"

#include "h5_util.h"
#include "text_util.h"

namespace xcv::offline {
namespace {

using h5::Attribute;
using h5::CreateGroup;
using h5::Dataset;
using h5::File;
using h5::Group;
using h5::H5Handle;
using h5::Hdf5Detail;
using h5::IoError;
using h5::LinkExists;
using h5::ListMembers;
using h5::Plist;
using h5::ReadAll;
using h5::ReadIntAttribute;
using h5::ReadStringAttribute;
using h5::SilenceHdf5Errors;
using h5::Space;
using h5::Type;
using h5::WriteArray;
using h5::WriteFileAtomically;
using h5::WriteIntAttribute;
using h5::WriteStringAttribute;

// ---------------------------------------------------------------------------------------------
// Schema constants.

constexpr const char* kCycles = "cycles";
constexpr const char* kTruth = "truth";

const std::set<std::string>& CycleMembers() {
  static const std::set<std::string> names = {
      "time",        "joint_angle",  "joint_velocity",    "cylinder_pressure",
      "swing_angle", "terrain_scan", "terrain_scan_ring", kTruth};
  return names;
}

const std::set<std::string>& TruthMembers() {
  static const std::set<std::string> names = {"soil_force",        "joint_torque",
                                              "external_torque",   "bucket_soil_mass",
                                              "terrain_profile_x", "terrain_profile_y"};
  return names;
}

// ---------------------------------------------------------------------------------------------
// Messages.

std::string Num(double v) {
  char buf[40];
  std::snprintf(buf, sizeof(buf), "%.6g", v);
  return buf;
}

std::string Str(std::size_t v) { return std::to_string(static_cast<unsigned long long>(v)); }

std::string CycleContext(const std::string& id) {
  return "cycle " + (id.empty() ? std::string("<empty id>") : id) + ": ";
}

// ---------------------------------------------------------------------------------------------
// HDF5 plumbing.

Status CheckKnownMembers(hid_t group, const std::string& ctx, const std::string& prefix,
                         const std::set<std::string>& allowed) {
  std::vector<std::string> names;
  XCV_RETURN_IF_ERROR(ListMembers(group, ctx + (prefix.empty() ? "members" : prefix), &names));
  for (const std::string& name : names) {
    if (allowed.count(name) == 0) {
      return Invalid(ctx + prefix + name + ": unknown member (not in xcv-log version 1)");
    }
  }
  return Status::Ok();
}

using h5::Element;

// h5::OpenArray with the symbol of the row count in messages: M for the scan, K for the terrain
// profile, else N.
Status OpenArray(hid_t group, const std::string& field, const char* name, Element element, int rank,
                 hsize_t cols, bool required, H5Handle* dset, hsize_t* rows) {
  const char* row_symbol = std::strncmp(name, "terrain_scan", 12) == 0      ? "M"
                           : std::strncmp(name, "terrain_profile", 15) == 0 ? "K"
                                                                            : "N";
  return h5::OpenArray(group, field, name, element, rank, cols, required, row_symbol, dset, rows);
}

Status ReadVector(hid_t group, const std::string& ctx, const std::string& prefix, const char* name,
                  bool required, std::vector<double>* out) {
  const std::string field = ctx + prefix + name;
  out->clear();
  H5Handle dset;
  hsize_t rows = 0;
  XCV_RETURN_IF_ERROR(
      OpenArray(group, field, name, Element::kFloat64, 1, 1, required, &dset, &rows));
  if (!dset.valid() || rows == 0) return Status::Ok();
  out->resize(static_cast<std::size_t>(rows));
  return ReadAll(dset.get(), H5T_NATIVE_DOUBLE, out->data(), field);
}

template <int Cols>
Status ReadMatrix(hid_t group, const std::string& ctx, const std::string& prefix, const char* name,
                  bool required,
                  Eigen::Matrix<double, Eigen::Dynamic, Cols, Eigen::RowMajor>* out) {
  const std::string field = ctx + prefix + name;
  out->resize(0, Cols);
  H5Handle dset;
  hsize_t rows = 0;
  XCV_RETURN_IF_ERROR(
      OpenArray(group, field, name, Element::kFloat64, 2, Cols, required, &dset, &rows));
  if (!dset.valid() || rows == 0) return Status::Ok();
  out->resize(static_cast<Eigen::Index>(rows), Cols);
  return ReadAll(dset.get(), H5T_NATIVE_DOUBLE, out->data(), field);
}

Status ReadRing(hid_t group, const std::string& ctx, std::vector<std::uint8_t>* out) {
  const std::string field = ctx + "terrain_scan_ring";
  out->clear();
  H5Handle dset;
  hsize_t rows = 0;
  XCV_RETURN_IF_ERROR(
      OpenArray(group, field, "terrain_scan_ring", Element::kUint8, 1, 1, false, &dset, &rows));
  if (!dset.valid() || rows == 0) return Status::Ok();
  out->resize(static_cast<std::size_t>(rows));
  return ReadAll(dset.get(), H5T_NATIVE_UINT8, out->data(), field);
}

// ---------------------------------------------------------------------------------------------
// Reading.

// The root attributes besides schema and version.
struct LogRoot {
  std::string machine;
  std::optional<MachineConfig> machine_config;
};

constexpr const char* kMachineConfig = "machine_config";

// Checks the root attributes and opens /cycles. Messages carry no file prefix.
Status OpenRoot(hid_t file, LogRoot* root, H5Handle* cycles) {
  std::optional<std::string> schema;
  XCV_RETURN_IF_ERROR(ReadStringAttribute(file, "schema", "schema", false, &schema));
  if (!schema) {
    // Another xcv file (a force trace, an eval's traces) left among the logs says what it is.
    std::optional<std::string> format;
    XCV_RETURN_IF_ERROR(ReadStringAttribute(file, "format", "format", false, &format));
    if (format) {
      return Status::Error(StatusCode::kUnsupported, "schema: missing attribute: this is an '" +
                                                         *format + "' file, not an " + kLogSchema +
                                                         " file (format attribute)");
    }
    return NotFound("schema: missing attribute");
  }
  if (*schema != kLogSchema) {
    return Status::Error(StatusCode::kUnsupported,
                         "schema: '" + *schema + "' is not '" + kLogSchema + "'");
  }
  std::optional<long long> version;
  XCV_RETURN_IF_ERROR(ReadIntAttribute(file, "version", "version", true, &version));
  if (*version != kLogVersion) {
    return Status::Error(StatusCode::kUnsupported,
                         "version: " + std::to_string(*version) +
                             " is not supported (this reader reads version " +
                             std::to_string(kLogVersion) + ")");
  }
  std::optional<std::string> name;
  XCV_RETURN_IF_ERROR(ReadStringAttribute(file, "machine", "machine", true, &name));
  root->machine = std::move(*name);
  std::optional<std::string> config_text;
  XCV_RETURN_IF_ERROR(
      ReadStringAttribute(file, kMachineConfig, kMachineConfig, false, &config_text));
  root->machine_config.reset();
  if (config_text) {
    Json j;
    XCV_RETURN_IF_ERROR(ParseJson(*config_text, kMachineConfig, &j));
    MachineConfig config;
    XCV_RETURN_IF_ERROR(ParseMachineConfig(j, kMachineConfig, &config));
    if (config.name != root->machine) {
      return Invalid(std::string(kMachineConfig) + ": name \"" + config.name +
                     "\" is not the root attribute machine \"" + root->machine + "\"");
    }
    root->machine_config = std::move(config);
  }

  const int exists = LinkExists(file, kCycles);
  if (exists < 0) return IoError(std::string(kCycles) + ": cannot query group" + Hdf5Detail());
  if (exists == 0) return NotFound(std::string(kCycles) + ": missing group");
  *cycles = Group(H5Gopen2(file, kCycles, H5P_DEFAULT));
  if (!cycles->valid()) return Invalid(std::string(kCycles) + ": not a group");
  return Status::Ok();
}

Status OpenCycle(hid_t cycles, const std::string& id, H5Handle* group) {
  const std::string ctx = CycleContext(id);
  if (id.empty() || id.find('/') != std::string::npos || id == ".") {
    return Invalid(ctx + "id: not a valid cycle name");
  }
  const int exists = LinkExists(cycles, id);
  if (exists < 0) return IoError(ctx + "cannot query group" + Hdf5Detail());
  if (exists == 0) return NotFound(ctx + "no such cycle in " + kCycles);
  *group = Group(H5Gopen2(cycles, id.c_str(), H5P_DEFAULT));
  if (!group->valid()) return Invalid(ctx + "not a group (" + kCycles + "/" + id + ")");
  return Status::Ok();
}

// A cycle's kind is "dig" or "excitation"; the tools that take one kind must not mistake an
// unknown one for the other (docs/log_schema.md).
Status CheckKind(const std::string& ctx, const std::string& kind) {
  if (kind == "dig" || kind == "excitation") return Status::Ok();
  return Invalid(ctx + "kind: '" + kind + "' is not one of 'dig', 'excitation'");
}

Status ReadCycleAttributes(hid_t group, const std::string& id, LogCycleInfo* info) {
  const std::string ctx = CycleContext(id);
  info->id = id;
  std::optional<std::string> s;
  XCV_RETURN_IF_ERROR(ReadStringAttribute(group, ctx + "kind", "kind", true, &s));
  info->kind = std::move(*s);
  XCV_RETURN_IF_ERROR(CheckKind(ctx, info->kind));
  XCV_RETURN_IF_ERROR(ReadStringAttribute(group, ctx + "terrain", "terrain", true, &s));
  info->terrain = std::move(*s);
  XCV_RETURN_IF_ERROR(ReadStringAttribute(group, ctx + "operator", "operator", true, &s));
  info->operator_name = std::move(*s);
  std::optional<long long> round;
  XCV_RETURN_IF_ERROR(ReadIntAttribute(group, ctx + "round", "round", true, &round));
  if (*round < INT_MIN || *round > INT_MAX) {
    return Invalid(ctx + "round: " + std::to_string(*round) + " does not fit an int");
  }
  info->round = static_cast<int>(*round);
  XCV_RETURN_IF_ERROR(ReadStringAttribute(group, ctx + "soil", "soil", false, &info->soil));
  XCV_RETURN_IF_ERROR(ReadIntAttribute(group, ctx + "seed", "seed", false, &info->seed));
  return Status::Ok();
}

// Reads cycle `id` (types and shapes checked, values not yet validated).
Status ReadCycleData(hid_t cycles, const std::string& id, LogCycle* c) {
  const std::string ctx = CycleContext(id);
  H5Handle group;
  XCV_RETURN_IF_ERROR(OpenCycle(cycles, id, &group));
  const hid_t g = group.get();
  XCV_RETURN_IF_ERROR(CheckKnownMembers(g, ctx, "", CycleMembers()));

  LogCycleInfo info;
  XCV_RETURN_IF_ERROR(ReadCycleAttributes(g, id, &info));
  c->id = id;
  c->kind = std::move(info.kind);
  c->terrain = std::move(info.terrain);
  c->operator_name = std::move(info.operator_name);
  c->round = info.round;
  c->soil = std::move(info.soil);
  c->seed = info.seed;

  XCV_RETURN_IF_ERROR(ReadVector(g, ctx, "", "time", true, &c->time));
  XCV_RETURN_IF_ERROR(ReadMatrix<3>(g, ctx, "", "joint_angle", true, &c->joint_angle));
  XCV_RETURN_IF_ERROR(ReadMatrix<3>(g, ctx, "", "joint_velocity", false, &c->joint_velocity));
  XCV_RETURN_IF_ERROR(ReadMatrix<6>(g, ctx, "", "cylinder_pressure", true, &c->cylinder_pressure));
  XCV_RETURN_IF_ERROR(ReadVector(g, ctx, "", "swing_angle", false, &c->swing_angle));
  XCV_RETURN_IF_ERROR(ReadMatrix<3>(g, ctx, "", "terrain_scan", false, &c->terrain_scan));
  XCV_RETURN_IF_ERROR(ReadRing(g, ctx, &c->terrain_scan_ring));

  c->truth = LogTruth();
  const int has_truth = LinkExists(g, kTruth);
  if (has_truth < 0) return IoError(ctx + kTruth + ": cannot query group" + Hdf5Detail());
  if (has_truth == 1) {
    H5Handle truth = Group(H5Gopen2(g, kTruth, H5P_DEFAULT));
    if (!truth.valid()) return Invalid(ctx + kTruth + ": not a group");
    const hid_t t = truth.get();
    const std::string p = std::string(kTruth) + "/";
    XCV_RETURN_IF_ERROR(CheckKnownMembers(t, ctx, p, TruthMembers()));
    LogTruth& tr = c->truth;
    XCV_RETURN_IF_ERROR(ReadMatrix<2>(t, ctx, p, "soil_force", false, &tr.soil_force));
    XCV_RETURN_IF_ERROR(ReadMatrix<3>(t, ctx, p, "joint_torque", false, &tr.joint_torque));
    XCV_RETURN_IF_ERROR(ReadMatrix<3>(t, ctx, p, "external_torque", false, &tr.external_torque));
    XCV_RETURN_IF_ERROR(ReadVector(t, ctx, p, "bucket_soil_mass", false, &tr.bucket_soil_mass));
    XCV_RETURN_IF_ERROR(ReadVector(t, ctx, p, "terrain_profile_x", false, &tr.terrain_profile_x));
    XCV_RETURN_IF_ERROR(ReadVector(t, ctx, p, "terrain_profile_y", false, &tr.terrain_profile_y));
  }
  return Status::Ok();
}

Status ReadCycle(hid_t cycles, const std::string& id, const MachineConfig& machine,
                 const LogReadOptions& options, LogCycle* out) {
  XCV_RETURN_IF_ERROR(ReadCycleData(cycles, id, out));
  return ValidateCycle(*out, machine, options);
}

// ---------------------------------------------------------------------------------------------
// Validation.

template <typename Derived>
Status CheckFiniteMatrix(const Eigen::MatrixBase<Derived>& m, const std::string& field) {
  for (Eigen::Index i = 0; i < m.rows(); ++i) {
    for (Eigen::Index j = 0; j < m.cols(); ++j) {
      const double v = m(i, j);
      if (!std::isfinite(v)) {
        return Invalid(field + "[" + std::to_string(i) + "][" + std::to_string(j) +
                       "]: not finite (" + Num(v) + ")");
      }
    }
  }
  return Status::Ok();
}

Status CheckFiniteVector(const std::vector<double>& v, const std::string& field) {
  for (std::size_t i = 0; i < v.size(); ++i) {
    if (!std::isfinite(v[i])) {
      return Invalid(field + "[" + Str(i) + "]: not finite (" + Num(v[i]) + ")");
    }
  }
  return Status::Ok();
}

Status CheckRows(std::size_t rows, std::size_t expected, bool optional, const std::string& field,
                 const char* what) {
  if (rows == expected || (optional && rows == 0)) return Status::Ok();
  return Invalid(field + ": " + Str(rows) + " rows, expected " + Str(expected) + " (" + what + ")" +
                 (optional ? " or 0 (absent)" : ""));
}

Status CheckStrictlyIncreasing(const std::vector<double>& v, const std::string& ctx,
                               const std::string& name, const char* unit) {
  for (std::size_t i = 1; i < v.size(); ++i) {
    if (!(v[i] > v[i - 1])) {
      return Invalid(ctx + name + "[" + Str(i) + "]: " + Num(v[i]) + " " + unit +
                     " is not greater than " + name + "[" + Str(i - 1) + "] = " + Num(v[i - 1]) +
                     " " + unit + " (must be strictly increasing)");
    }
  }
  return Status::Ok();
}

Status ValidateStructure(const LogCycle& c) {
  const std::string ctx = CycleContext(c.id);
  if (c.id.empty() || c.id.find('/') != std::string::npos || c.id == "." ||
      c.id.find('\0') != std::string::npos) {
    return Invalid(ctx + "id: must be non-empty, without '/', and not \".\"");
  }
  XCV_RETURN_IF_ERROR(CheckKind(ctx, c.kind));
  const std::size_t n = c.time.size();
  if (n < 2) return Invalid(ctx + "time: " + Str(n) + " sample(s), at least 2 required");

  const char* of_time = "the length of time";
  const auto rows = [](const auto& m) { return static_cast<std::size_t>(m.rows()); };
  XCV_RETURN_IF_ERROR(CheckRows(rows(c.joint_angle), n, false, ctx + "joint_angle", of_time));
  XCV_RETURN_IF_ERROR(CheckRows(rows(c.joint_velocity), n, true, ctx + "joint_velocity", of_time));
  XCV_RETURN_IF_ERROR(
      CheckRows(rows(c.cylinder_pressure), n, false, ctx + "cylinder_pressure", of_time));
  XCV_RETURN_IF_ERROR(CheckRows(c.swing_angle.size(), n, true, ctx + "swing_angle", of_time));
  if (c.terrain_scan.rows() == 0 && !c.terrain_scan_ring.empty()) {
    return Invalid(ctx + "terrain_scan_ring: present without terrain_scan");
  }
  XCV_RETURN_IF_ERROR(CheckRows(c.terrain_scan_ring.size(), rows(c.terrain_scan), true,
                                ctx + "terrain_scan_ring", "the rows of terrain_scan"));
  const LogTruth& t = c.truth;
  XCV_RETURN_IF_ERROR(CheckRows(rows(t.soil_force), n, true, ctx + "truth/soil_force", of_time));
  XCV_RETURN_IF_ERROR(
      CheckRows(rows(t.joint_torque), n, true, ctx + "truth/joint_torque", of_time));
  XCV_RETURN_IF_ERROR(
      CheckRows(rows(t.external_torque), n, true, ctx + "truth/external_torque", of_time));
  XCV_RETURN_IF_ERROR(
      CheckRows(t.bucket_soil_mass.size(), n, true, ctx + "truth/bucket_soil_mass", of_time));
  XCV_RETURN_IF_ERROR(CheckRows(t.terrain_profile_y.size(), t.terrain_profile_x.size(), false,
                                ctx + "truth/terrain_profile_y",
                                "the length of truth/terrain_profile_x"));
  if (t.terrain_profile_x.size() == 1) {
    return Invalid(ctx + "truth/terrain_profile_x: 1 point, at least 2 required");
  }

  XCV_RETURN_IF_ERROR(CheckFiniteVector(c.time, ctx + "time"));
  XCV_RETURN_IF_ERROR(CheckFiniteMatrix(c.joint_angle, ctx + "joint_angle"));
  XCV_RETURN_IF_ERROR(CheckFiniteMatrix(c.joint_velocity, ctx + "joint_velocity"));
  XCV_RETURN_IF_ERROR(CheckFiniteMatrix(c.cylinder_pressure, ctx + "cylinder_pressure"));
  XCV_RETURN_IF_ERROR(CheckFiniteVector(c.swing_angle, ctx + "swing_angle"));
  XCV_RETURN_IF_ERROR(CheckFiniteMatrix(c.terrain_scan, ctx + "terrain_scan"));
  XCV_RETURN_IF_ERROR(CheckFiniteMatrix(t.soil_force, ctx + "truth/soil_force"));
  XCV_RETURN_IF_ERROR(CheckFiniteMatrix(t.joint_torque, ctx + "truth/joint_torque"));
  XCV_RETURN_IF_ERROR(CheckFiniteMatrix(t.external_torque, ctx + "truth/external_torque"));
  XCV_RETURN_IF_ERROR(CheckFiniteVector(t.bucket_soil_mass, ctx + "truth/bucket_soil_mass"));
  XCV_RETURN_IF_ERROR(CheckFiniteVector(t.terrain_profile_x, ctx + "truth/terrain_profile_x"));
  XCV_RETURN_IF_ERROR(CheckFiniteVector(t.terrain_profile_y, ctx + "truth/terrain_profile_y"));

  XCV_RETURN_IF_ERROR(CheckStrictlyIncreasing(c.time, ctx, "time", "s"));
  XCV_RETURN_IF_ERROR(
      CheckStrictlyIncreasing(t.terrain_profile_x, ctx, "truth/terrain_profile_x", "m"));

  for (Eigen::Index i = 0; i < c.cylinder_pressure.rows(); ++i) {
    for (Eigen::Index j = 0; j < 6; ++j) {
      const double p = c.cylinder_pressure(i, j);
      if (p < 0.0) {
        return Invalid(ctx + "cylinder_pressure[" + std::to_string(i) + "][" + std::to_string(j) +
                       "] (" + kLogPressureChannels[std::size_t(j)] + "): " + Num(p) +
                       " Pa is negative");
      }
    }
  }
  for (std::size_t i = 0; i < c.terrain_scan_ring.size(); ++i) {
    if (c.terrain_scan_ring[i] > kLogMaxScanRing) {
      return Invalid(ctx + "terrain_scan_ring[" + Str(i) +
                     "]: " + std::to_string(int(c.terrain_scan_ring[i])) + " is greater than " +
                     std::to_string(kLogMaxScanRing));
    }
  }
  return Status::Ok();
}

Status ValidateRanges(const LogCycle& c, const MachineConfig& machine,
                      const LogReadOptions& options) {
  const std::string ctx = CycleContext(c.id);
  const Kinematics kin(machine);
  const JointRange ranges[3] = {machine.joint_limits.boom, machine.joint_limits.arm,
                                machine.joint_limits.bucket};
  const char* relative_names[3] = {"th1", "th2 - th1", "th3 - th2"};
  const double margin = options.angle_margin;
  for (Eigen::Index i = 0; i < c.joint_angle.rows(); ++i) {
    const Vec3 rel = kin.Relative(c.joint_angle.row(i).transpose());
    for (int j = 0; j < 3; ++j) {
      const JointRange& r = ranges[j];
      if (rel(j) < r.min - margin || rel(j) > r.max + margin) {
        const auto k = static_cast<std::size_t>(j);
        return Invalid(ctx + "joint_angle[" + std::to_string(i) + "]: " + kLogJointNames[k] +
                       " relative angle (" + relative_names[j] + ") " + Num(rel(j)) +
                       " rad is outside the joint limits [" + Num(r.min) + ", " + Num(r.max) +
                       "] rad widened by " + Num(margin) + " rad");
      }
    }
  }
  const double relief = machine.hydraulics.main_relief_pressure;
  const double p_max = relief * (1.0 + options.pressure_margin);
  for (Eigen::Index i = 0; i < c.cylinder_pressure.rows(); ++i) {
    for (Eigen::Index j = 0; j < 6; ++j) {
      const double p = c.cylinder_pressure(i, j);
      if (p > p_max) {
        return Invalid(ctx + "cylinder_pressure[" + std::to_string(i) + "][" + std::to_string(j) +
                       "] (" + kLogPressureChannels[std::size_t(j)] + "): " + Num(p) +
                       " Pa is above " + Num(1.0 + options.pressure_margin) +
                       " x main relief pressure " + Num(relief) + " Pa = " + Num(p_max) + " Pa");
      }
    }
  }
  return Status::Ok();
}

// The units, which no machine is needed for and no use of a log can do without: pressures in
// bar or kPa read as Pa are 1e5 or 1e3 times too small, rates in deg/s 57 times too large, and
// the observer makes a plausible-looking force of either (shadow mode ran such logs "done").
Status ValidateUnits(const LogCycle& c) {
  const std::string ctx = CycleContext(c.id);
  const double largest = c.cylinder_pressure.rows() > 0 ? c.cylinder_pressure.maxCoeff() : 0.0;
  if (c.cylinder_pressure.rows() > 0 && largest < kLogMinPeakPressure) {
    return Invalid(ctx + "cylinder_pressure: the largest reading of the cycle, " + Num(largest) +
                   " Pa, is below " + Num(kLogMinPeakPressure) +
                   " Pa, less than any hydraulic return line holds: pressures are in Pa (bar "
                   "or kPa?)");
  }
  if (c.joint_velocity.rows() == 0) return Status::Ok();
  // Over windows of kLogRateWindow: the angle's change a and the rate's integral b
  // (trapezoids); per joint the least-squares gain sum(a b) / sum(a^2), which angle noise
  // does not bias as a gain on differenced angles would (0.43-0.73 on the boom of the
  // shipped logs).
  Vec3 aa = Vec3::Zero(), ab = Vec3::Zero(), travel = Vec3::Zero(), integral = Vec3::Zero();
  std::size_t start = 0;
  const std::size_t n = c.size();
  for (std::size_t i = 1; i < n; ++i) {
    const auto r = static_cast<Eigen::Index>(i);
    integral += 0.5 * (c.joint_velocity.row(r) + c.joint_velocity.row(r - 1)).transpose() *
                (c.time[i] - c.time[i - 1]);
    if (c.time[i] - c.time[start] < kLogRateWindow) continue;
    // Wrapped: a logger may report the angles in (-pi, pi] (the bucket's passes -pi in a dig).
    Vec3 a =
        (c.joint_angle.row(r) - c.joint_angle.row(static_cast<Eigen::Index>(start))).transpose();
    for (int j = 0; j < 3; ++j) a(j) = WrapAngle(a(j));
    aa += a.cwiseProduct(a);
    ab += a.cwiseProduct(integral);
    travel += a.cwiseAbs();
    integral.setZero();
    start = i;
  }
  for (int j = 0; j < 3; ++j) {
    if (travel(j) < kLogRateMinTravel) continue;
    const double gain = ab(j) / aa(j);
    if (!(gain >= 1.0 / kLogRateGainFactor && gain <= kLogRateGainFactor)) {
      return Invalid(ctx + "joint_velocity[:][" + Str(static_cast<std::size_t>(j)) + "] (" +
                     kLogJointNames[static_cast<std::size_t>(j)] + "): the rates integrate to " +
                     Num(gain) + " x the change of joint_angle over " + Num(kLogRateWindow) +
                     " s windows (allowed " + Num(1.0 / kLogRateGainFactor) + " to " +
                     Num(kLogRateGainFactor) +
                     "): rates are in rad/s, of the absolute angles (deg/s? the sign?)");
    }
  }
  return Status::Ok();
}

// Whole-file rules; `machine` null means the structural rules only.
Status ValidateLog(const LogFile& log, const MachineConfig* machine,
                   const LogReadOptions& options) {
  if (log.machine.empty()) return Invalid("machine: must not be empty");
  if (log.machine_config) {
    if (log.machine_config->name != log.machine) {
      return Invalid(std::string(kMachineConfig) + ": name \"" + log.machine_config->name +
                     "\" is not the log's machine \"" + log.machine + "\"");
    }
    // What the readers will parse: a config they refuse is not written.
    MachineConfig parsed;
    XCV_RETURN_IF_ERROR(
        ParseMachineConfig(MachineConfigToJson(*log.machine_config), kMachineConfig, &parsed));
  }
  if (machine != nullptr) {
    XCV_RETURN_IF_ERROR(CheckRecordedMachine(log.machine, log.machine_config, *machine));
  }
  if (log.cycles.empty())
    return Invalid(std::string(kCycles) + ": no cycles (at least 1 required)");
  std::set<std::string> ids;
  for (const LogCycle& c : log.cycles) {
    if (!ids.insert(c.id).second) return Invalid(CycleContext(c.id) + "id: duplicate cycle id");
    XCV_RETURN_IF_ERROR(machine != nullptr ? ValidateCycle(c, *machine, options)
                                           : ValidateCycle(c));
  }
  return Status::Ok();
}

// ---------------------------------------------------------------------------------------------
// Writing.

Status WriteVector(hid_t loc, const char* name, const std::vector<double>& v,
                   const std::string& field) {
  return WriteArray(loc, name, H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, v.data(), 1, v.size(), 1, field);
}

template <int Cols>
Status WriteMatrix(hid_t loc, const char* name,
                   const Eigen::Matrix<double, Eigen::Dynamic, Cols, Eigen::RowMajor>& m,
                   const std::string& field) {
  return WriteArray(loc, name, H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, m.data(), 2,
                    static_cast<hsize_t>(m.rows()), Cols, field);
}

Status WriteCycle(hid_t cycles, const LogCycle& c) {
  const std::string ctx = CycleContext(c.id);
  H5Handle group;
  XCV_RETURN_IF_ERROR(CreateGroup(cycles, c.id, false, ctx + "group", &group));
  const hid_t g = group.get();
  XCV_RETURN_IF_ERROR(WriteStringAttribute(g, "kind", c.kind, ctx + "kind"));
  XCV_RETURN_IF_ERROR(WriteStringAttribute(g, "terrain", c.terrain, ctx + "terrain"));
  XCV_RETURN_IF_ERROR(WriteStringAttribute(g, "operator", c.operator_name, ctx + "operator"));
  XCV_RETURN_IF_ERROR(WriteIntAttribute(g, "round", c.round, H5T_STD_I32LE, ctx + "round"));
  if (c.soil) XCV_RETURN_IF_ERROR(WriteStringAttribute(g, "soil", *c.soil, ctx + "soil"));
  if (c.seed)
    XCV_RETURN_IF_ERROR(WriteIntAttribute(g, "seed", *c.seed, H5T_STD_I64LE, ctx + "seed"));

  XCV_RETURN_IF_ERROR(WriteVector(g, "time", c.time, ctx + "time"));
  XCV_RETURN_IF_ERROR(WriteMatrix(g, "joint_angle", c.joint_angle, ctx + "joint_angle"));
  XCV_RETURN_IF_ERROR(WriteMatrix(g, "joint_velocity", c.joint_velocity, ctx + "joint_velocity"));
  XCV_RETURN_IF_ERROR(
      WriteMatrix(g, "cylinder_pressure", c.cylinder_pressure, ctx + "cylinder_pressure"));
  XCV_RETURN_IF_ERROR(WriteVector(g, "swing_angle", c.swing_angle, ctx + "swing_angle"));
  XCV_RETURN_IF_ERROR(WriteMatrix(g, "terrain_scan", c.terrain_scan, ctx + "terrain_scan"));
  XCV_RETURN_IF_ERROR(WriteArray(g, "terrain_scan_ring", H5T_STD_U8LE, H5T_NATIVE_UINT8,
                                 c.terrain_scan_ring.data(), 1, c.terrain_scan_ring.size(), 1,
                                 ctx + "terrain_scan_ring"));

  const LogTruth& t = c.truth;
  if (!t.empty()) {
    H5Handle truth;
    XCV_RETURN_IF_ERROR(CreateGroup(g, kTruth, false, ctx + kTruth, &truth));
    const hid_t h = truth.get();
    const std::string p = ctx + kTruth + "/";
    XCV_RETURN_IF_ERROR(WriteMatrix(h, "soil_force", t.soil_force, p + "soil_force"));
    XCV_RETURN_IF_ERROR(WriteMatrix(h, "joint_torque", t.joint_torque, p + "joint_torque"));
    XCV_RETURN_IF_ERROR(
        WriteMatrix(h, "external_torque", t.external_torque, p + "external_torque"));
    XCV_RETURN_IF_ERROR(
        WriteVector(h, "bucket_soil_mass", t.bucket_soil_mass, p + "bucket_soil_mass"));
    XCV_RETURN_IF_ERROR(
        WriteVector(h, "terrain_profile_x", t.terrain_profile_x, p + "terrain_profile_x"));
    XCV_RETURN_IF_ERROR(
        WriteVector(h, "terrain_profile_y", t.terrain_profile_y, p + "terrain_profile_y"));
  }
  return Status::Ok();
}

// Writes the content of the log into the open (temporary) file.
Status WriteContent(hid_t f, const LogFile& log) {
  XCV_RETURN_IF_ERROR(WriteStringAttribute(f, "schema", kLogSchema, "schema"));
  XCV_RETURN_IF_ERROR(WriteIntAttribute(f, "version", kLogVersion, H5T_STD_I32LE, "version"));
  XCV_RETURN_IF_ERROR(WriteStringAttribute(f, "machine", log.machine, "machine"));
  if (log.machine_config) {
    Json config = MachineConfigToJson(*log.machine_config);
    config.erase("sources");  // documentation; keeps the attribute small
    XCV_RETURN_IF_ERROR(WriteStringAttribute(f, kMachineConfig, DumpJson(config), kMachineConfig));
  }
  H5Handle cycles;
  XCV_RETURN_IF_ERROR(CreateGroup(f, kCycles, true, kCycles, &cycles));
  for (const LogCycle& c : log.cycles) XCV_RETURN_IF_ERROR(WriteCycle(cycles.get(), c));
  return Status::Ok();
}

Status WriteLogImpl(const std::string& path, const LogFile& log, const MachineConfig* machine,
                    const LogReadOptions& options) {
  if (machine != nullptr) {
    std::string why;
    if (!options.IsValid(&why)) return Invalid(path + ": options: " + why);
  }
  XCV_RETURN_IF_ERROR(ValidateLog(log, machine, options).WithContext(path));
  return WriteFileAtomically(path, [&log](hid_t f) { return WriteContent(f, log); });
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Public API.

Status CheckRecordedMachine(const std::string& recorded_name,
                            const std::optional<MachineConfig>& recorded,
                            const MachineConfig& machine) {
  if (recorded_name != machine.name) {
    return Invalid("log of machine \"" + recorded_name + "\", but the machine config is \"" +
                   machine.name + "\"");
  }
  MachineNumberDifference d;
  if (!recorded || !FirstMachineNumberDifference(*recorded, machine, false, 1e-9, &d)) {
    return Status::Ok();
  }
  return Invalid(std::string(kMachineConfig) + ": " + d.field + ": the log was recorded with " +
                 Json(d.a).dump() + ", the machine config it is read with has " + Json(d.b).dump() +
                 " (a log belongs to the machine it was recorded on: use that machine's config)");
}

bool IsLogFileName(const std::string& name) {
  if (name.size() < 4 || name[0] == '.') return false;
  std::string ext = name.substr(name.size() - 3);
  for (char& ch : ext) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
  return ext == ".h5";
}

Status ExpandLogInputs(const std::vector<std::string>& inputs, std::vector<std::string>* files) {
  namespace fs = std::filesystem;
  if (inputs.empty()) return NotFound("no log file given");
  std::vector<std::string> out;
  for (const std::string& in : inputs) {
    std::error_code ec;
    if (fs::is_directory(in, ec)) {
      std::vector<std::string> found;
      for (const fs::directory_entry& e : fs::directory_iterator(in, ec)) {
        if (!IsLogFileName(e.path().filename().string())) continue;
        std::error_code entry_ec;
        // A log that vanished behind a broken link (an unmounted share) must not drop out
        // of the set without a word.
        if (!e.is_regular_file(entry_ec)) {
          return NotFound(e.path().string() + ": not a regular file (a broken link?); a log " +
                          "directory holds only logs");
        }
        found.push_back(e.path());
      }
      if (ec) return IoError(in + ": cannot list the directory");
      std::sort(found.begin(), found.end());
      if (found.empty()) return NotFound(in + ": directory holds no .h5 log file");
      out.insert(out.end(), found.begin(), found.end());
    } else if (fs::exists(in, ec)) {
      out.push_back(in);
    } else {
      return NotFound(in + ": no such file or directory");
    }
  }
  // A file given twice (a directory and a file in it, two spellings, a link) would count its
  // cycles twice: a training cycle also held out, a held-out error that means nothing. By
  // device and inode, one stat per file (a file that cannot be stat'ed fails when it is read).
  std::map<std::pair<dev_t, ino_t>, std::string> seen;
  for (const std::string& file : out) {
    struct stat st {};
    if (::stat(file.c_str(), &st) != 0) continue;
    const auto [it, inserted] = seen.emplace(std::make_pair(st.st_dev, st.st_ino), file);
    if (!inserted) {
      return Invalid(file + ": the same file as " + it->second +
                     " (a log given twice: its cycles would be counted twice)");
    }
  }
  *files = std::move(out);
  return Status::Ok();
}

Status DistinctLogs::Add(const LogFileImage& file) {
  if (const auto it = by_sha256_.find(file.sha256); it != by_sha256_.end()) {
    return Invalid(file.path + ": the same content as " + it->second + " (sha256 " +
                   file.sha256.substr(0, 12) +
                   "...; a copy of a log given twice: its cycles would be counted twice)");
  }
  const std::string name = std::filesystem::path(file.path).filename().string();
  if (const auto it = by_name_.find(name); it != by_name_.end()) {
    return Invalid(file.path + ": the same file name as " + it->second +
                   " (cycles are named <file name>:<cycle> in the reports: rename one)");
  }
  by_sha256_.emplace(file.sha256, file.path);
  by_name_.emplace(name, file.path);
  return Status::Ok();
}

bool LogTruth::empty() const noexcept {
  return soil_force.rows() == 0 && joint_torque.rows() == 0 && external_torque.rows() == 0 &&
         bucket_soil_mass.empty() && terrain_profile_x.empty() && terrain_profile_y.empty();
}

bool LogReadOptions::IsValid(std::string* why) const {
  const auto fail = [why](const char* message) {
    if (why != nullptr) *why = message;
    return false;
  };
  if (!std::isfinite(angle_margin) || angle_margin < 0.0) {
    return fail("angle_margin: must be finite and >= 0 [rad]");
  }
  if (!std::isfinite(pressure_margin) || pressure_margin < 0.0) {
    return fail("pressure_margin: must be finite and >= 0");
  }
  return true;
}

Status ValidateCycle(const LogCycle& cycle) { return ValidateStructure(cycle); }

Status ValidateCycle(const LogCycle& cycle, const MachineConfig& machine,
                     const LogReadOptions& options) {
  std::string why;
  if (!options.IsValid(&why)) return Invalid("options: " + why);
  XCV_RETURN_IF_ERROR(ValidateStructure(cycle));
  XCV_RETURN_IF_ERROR(ValidateUnits(cycle));
  if (options.check_machine_ranges) XCV_RETURN_IF_ERROR(ValidateRanges(cycle, machine, options));
  return Status::Ok();
}

namespace {

// Where a log is read from: the file at `path`, or the bytes `image` read from it.
struct LogSource {
  const std::string& path;
  const std::string* image;  // null: the file
};

Status Open(const LogSource& src, H5Handle* file) {
  return src.image == nullptr ? h5::OpenFileForReading(src.path, file)
                              : h5::OpenImageForReading(src.path, *src.image, file);
}

Status ReadLogFrom(const LogSource& src, const MachineConfig& machine, LogFile* out,
                   const LogReadOptions& options) {
  const std::string& path = src.path;
  std::string why;
  if (!options.IsValid(&why)) return Invalid(path + ": options: " + why);
  SilenceHdf5Errors silence;
  H5Handle file;
  XCV_RETURN_IF_ERROR(Open(src, &file));
  LogRoot root;
  H5Handle cycles;
  XCV_RETURN_IF_ERROR(OpenRoot(file.get(), &root, &cycles).WithContext(path));
  XCV_RETURN_IF_ERROR(
      CheckRecordedMachine(root.machine, root.machine_config, machine).WithContext(path));
  LogFile log;
  log.machine = std::move(root.machine);
  log.machine_config = std::move(root.machine_config);
  std::vector<std::string> ids;
  XCV_RETURN_IF_ERROR(ListMembers(cycles.get(), kCycles, &ids).WithContext(path));
  if (ids.empty()) {
    return Invalid(path + ": " + kCycles + ": no cycles (at least 1 required)");
  }
  log.cycles.resize(ids.size());
  for (std::size_t i = 0; i < ids.size(); ++i) {
    XCV_RETURN_IF_ERROR(
        ReadCycle(cycles.get(), ids[i], machine, options, &log.cycles[i]).WithContext(path));
  }
  *out = std::move(log);
  return Status::Ok();
}

Status ReadLogCycleFrom(const LogSource& src, const std::string& id, const MachineConfig& machine,
                        LogCycle* out, const LogReadOptions& options) {
  const std::string& path = src.path;
  std::string why;
  if (!options.IsValid(&why)) return Invalid(path + ": options: " + why);
  SilenceHdf5Errors silence;
  H5Handle file;
  XCV_RETURN_IF_ERROR(Open(src, &file));
  LogRoot root;
  H5Handle cycles;
  XCV_RETURN_IF_ERROR(OpenRoot(file.get(), &root, &cycles).WithContext(path));
  XCV_RETURN_IF_ERROR(
      CheckRecordedMachine(root.machine, root.machine_config, machine).WithContext(path));
  LogCycle cycle;
  XCV_RETURN_IF_ERROR(ReadCycle(cycles.get(), id, machine, options, &cycle).WithContext(path));
  *out = std::move(cycle);
  return Status::Ok();
}

Status ListLogCyclesFrom(const LogSource& src, std::vector<LogCycleInfo>* cycles,
                         LogRoot* root_out) {
  const std::string& path = src.path;
  SilenceHdf5Errors silence;
  H5Handle file;
  XCV_RETURN_IF_ERROR(Open(src, &file));
  LogRoot root;
  H5Handle group;
  XCV_RETURN_IF_ERROR(OpenRoot(file.get(), &root, &group).WithContext(path));
  std::vector<std::string> ids;
  XCV_RETURN_IF_ERROR(ListMembers(group.get(), kCycles, &ids).WithContext(path));
  std::vector<LogCycleInfo> infos(ids.size());
  for (std::size_t i = 0; i < ids.size(); ++i) {
    const std::string ctx = CycleContext(ids[i]);
    H5Handle g;
    XCV_RETURN_IF_ERROR(OpenCycle(group.get(), ids[i], &g).WithContext(path));
    LogCycleInfo& info = infos[i];
    XCV_RETURN_IF_ERROR(ReadCycleAttributes(g.get(), ids[i], &info).WithContext(path));
    H5Handle dset;
    hsize_t rows = 0;
    XCV_RETURN_IF_ERROR(
        OpenArray(g.get(), ctx + "time", "time", Element::kFloat64, 1, 1, true, &dset, &rows)
            .WithContext(path));
    info.num_samples = static_cast<std::size_t>(rows);
    XCV_RETURN_IF_ERROR(OpenArray(g.get(), ctx + "terrain_scan", "terrain_scan", Element::kFloat64,
                                  2, 3, false, &dset, &rows)
                            .WithContext(path));
    info.num_scan_points = static_cast<std::size_t>(rows);
    const int has_truth = LinkExists(g.get(), kTruth);
    if (has_truth == 1) {
      H5Handle truth = Group(H5Gopen2(g.get(), kTruth, H5P_DEFAULT));
      H5G_info_t ginfo;
      info.has_truth = truth.valid() && H5Gget_info(truth.get(), &ginfo) >= 0 && ginfo.nlinks > 0;
    }
  }
  *cycles = std::move(infos);
  if (root_out != nullptr) *root_out = std::move(root);
  return Status::Ok();
}

}  // namespace

Status ReadLog(const std::string& path, const MachineConfig& machine, LogFile* out,
               const LogReadOptions& options) {
  return ReadLogFrom({path, nullptr}, machine, out, options);
}

Status ReadLog(const LogFileImage& file, const MachineConfig& machine, LogFile* out,
               const LogReadOptions& options) {
  return ReadLogFrom({file.path, &file.bytes}, machine, out, options);
}

Status ReadLogCycle(const std::string& path, const std::string& id, const MachineConfig& machine,
                    LogCycle* out, const LogReadOptions& options) {
  return ReadLogCycleFrom({path, nullptr}, id, machine, out, options);
}

Status ReadLogCycle(const LogFileImage& file, const std::string& id, const MachineConfig& machine,
                    LogCycle* out, const LogReadOptions& options) {
  return ReadLogCycleFrom({file.path, &file.bytes}, id, machine, out, options);
}

Status ListLogCycles(const std::string& path, std::vector<LogCycleInfo>* cycles,
                     std::string* machine) {
  LogRoot root;
  XCV_RETURN_IF_ERROR(ListLogCyclesFrom({path, nullptr}, cycles, &root));
  if (machine != nullptr) *machine = std::move(root.machine);
  return Status::Ok();
}

Status InspectLogFile(const std::string& path, const MachineConfig& machine, LogFileImage* out) {
  LogFileImage s;
  s.path = path;
  // Logs are read whole, whatever their size (kMaxTextFileBytes is for JSON inputs).
  XCV_RETURN_IF_ERROR(ReadTextFile(path, &s.bytes, std::numeric_limits<std::size_t>::max()));
  s.sha256 = Sha256Hex(s.bytes);
  LogRoot root;
  XCV_RETURN_IF_ERROR(ListLogCyclesFrom({path, &s.bytes}, &s.cycles, &root));
  XCV_RETURN_IF_ERROR(
      CheckRecordedMachine(root.machine, root.machine_config, machine).WithContext(path));
  s.machine_config_recorded = root.machine_config.has_value();
  *out = std::move(s);
  return Status::Ok();
}

Status WriteLog(const std::string& path, const LogFile& log) {
  return WriteLogImpl(path, log, nullptr, LogReadOptions());
}

Status WriteLog(const std::string& path, const LogFile& log, const MachineConfig& machine,
                const LogReadOptions& options) {
  return WriteLogImpl(path, log, &machine, options);
}

}  // namespace xcv::offline
