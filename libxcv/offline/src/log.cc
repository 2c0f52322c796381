#include "xcv/offline/log.h"

#include <cerrno>
#include <climits>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <set>
#include <utility>

#include <fcntl.h>
#include <hdf5.h>
#include <sys/stat.h>
#include <unistd.h>

#include "h5_util.h"
#include "xcv/kinematics.h"

namespace xcv::offline {
namespace {

using h5::H5Handle;
using h5::File;
using h5::Group;
using h5::Dataset;
using h5::Space;
using h5::Type;
using h5::Plist;
using h5::Attribute;
using h5::SilenceHdf5Errors;
using h5::Hdf5Detail;
using h5::IoError;
using h5::WriteStringAttribute;
using h5::WriteIntAttribute;
using h5::CreateGroup;
using h5::WriteArray;
using h5::WriteFileAtomically;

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

Status Invalid(std::string message) {
  return Status::Error(StatusCode::kInvalidArgument, std::move(message));
}
Status NotFound(std::string message) {
  return Status::Error(StatusCode::kNotFound, std::move(message));
}

// ---------------------------------------------------------------------------------------------
// HDF5 plumbing.

// Exists: 1, absent: 0, error: -1 (e.g. an intermediate path component is missing).
int LinkExists(hid_t loc, const std::string& name) {
  const htri_t r = H5Lexists(loc, name.c_str(), H5P_DEFAULT);
  return r > 0 ? 1 : (r == 0 ? 0 : -1);
}

std::string DescribeType(hid_t type) {
  const std::size_t bits = 8 * H5Tget_size(type);
  switch (H5Tget_class(type)) {
    case H5T_INTEGER:
      return (H5Tget_sign(type) == H5T_SGN_NONE ? "uint" : "int") + Str(bits);
    case H5T_FLOAT:
      return "float" + Str(bits);
    case H5T_STRING:
      return "string";
    case H5T_COMPOUND:
      return "compound";
    case H5T_ENUM:
      return "enum";
    case H5T_ARRAY:
      return "array";
    default:
      return "non-numeric";
  }
}

// Names of the members of `group` in creation order if it is tracked, else in name order.
Status ListMembers(hid_t group, const std::string& field, std::vector<std::string>* names) {
  names->clear();
  H5G_info_t info;
  if (H5Gget_info(group, &info) < 0) return IoError(field + ": cannot list members" + Hdf5Detail());
  H5_index_t index = H5_INDEX_NAME;
  {
    H5Handle gcpl = Plist(H5Gget_create_plist(group));
    unsigned flags = 0;
    if (gcpl.valid() && H5Pget_link_creation_order(gcpl.get(), &flags) >= 0 &&
        (flags & H5P_CRT_ORDER_INDEXED) != 0) {
      index = H5_INDEX_CRT_ORDER;
    }
  }
  for (hsize_t i = 0; i < info.nlinks; ++i) {
    const ssize_t n =
        H5Lget_name_by_idx(group, ".", index, H5_ITER_INC, i, nullptr, 0, H5P_DEFAULT);
    if (n < 0) return IoError(field + ": cannot list members" + Hdf5Detail());
    std::string name(static_cast<std::size_t>(n) + 1, '\0');
    if (H5Lget_name_by_idx(group, ".", index, H5_ITER_INC, i, name.data(), name.size(),
                           H5P_DEFAULT) < 0) {
      return IoError(field + ": cannot list members" + Hdf5Detail());
    }
    name.resize(static_cast<std::size_t>(n));
    names->push_back(std::move(name));
  }
  return Status::Ok();
}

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

// Opens attribute `name` of `obj`; `*attr` stays invalid if it is absent and not required.
Status OpenAttribute(hid_t obj, const std::string& field, const char* name, bool required,
                     H5Handle* attr) {
  const htri_t exists = H5Aexists(obj, name);
  if (exists < 0) return IoError(field + ": cannot query attribute" + Hdf5Detail());
  if (exists == 0) {
    return required ? NotFound(field + ": missing attribute") : Status::Ok();
  }
  *attr = Attribute(H5Aopen(obj, name, H5P_DEFAULT));
  if (!attr->valid()) return IoError(field + ": cannot open attribute" + Hdf5Detail());
  H5Handle space = Space(H5Aget_space(attr->get()));
  if (!space.valid() || H5Sget_simple_extent_npoints(space.get()) != 1) {
    return Invalid(field + ": expected a single value");
  }
  return Status::Ok();
}

// Reads string attribute `name` (fixed or variable length). `field` names it in messages.
Status ReadStringAttribute(hid_t obj, const std::string& field, const char* name, bool required,
                           std::optional<std::string>* out) {
  out->reset();
  H5Handle attr;
  XCV_RETURN_IF_ERROR(OpenAttribute(obj, field, name, required, &attr));
  if (!attr.valid()) return Status::Ok();
  H5Handle ftype = Type(H5Aget_type(attr.get()));
  if (!ftype.valid()) return IoError(field + ": cannot read attribute type" + Hdf5Detail());
  if (H5Tget_class(ftype.get()) != H5T_STRING) {
    return Invalid(field + ": dtype " + DescribeType(ftype.get()) + ", expected a string");
  }
  const htri_t is_vlen = H5Tis_variable_str(ftype.get());
  if (is_vlen < 0) return IoError(field + ": cannot read attribute type" + Hdf5Detail());
  if (is_vlen > 0) {
    H5Handle mtype = Type(H5Tcopy(H5T_C_S1));
    if (!mtype.valid() || H5Tset_size(mtype.get(), H5T_VARIABLE) < 0 ||
        H5Tset_cset(mtype.get(), H5Tget_cset(ftype.get())) < 0) {
      return IoError(field + ": cannot make string type" + Hdf5Detail());
    }
    char* value = nullptr;
    if (H5Aread(attr.get(), mtype.get(), &value) < 0) {
      return IoError(field + ": cannot read attribute" + Hdf5Detail());
    }
    *out = std::string(value != nullptr ? value : "");
    H5free_memory(value);
    return Status::Ok();
  }
  const std::size_t size = H5Tget_size(ftype.get());
  H5Handle mtype = Type(H5Tcopy(ftype.get()));
  std::string buf(size + 1, '\0');
  if (!mtype.valid() || H5Aread(attr.get(), mtype.get(), buf.data()) < 0) {
    return IoError(field + ": cannot read attribute" + Hdf5Detail());
  }
  buf.resize(std::strlen(buf.c_str()));
  if (H5Tget_strpad(ftype.get()) == H5T_STR_SPACEPAD) {
    while (!buf.empty() && buf.back() == ' ') buf.pop_back();
  }
  *out = std::move(buf);
  return Status::Ok();
}

Status ReadIntAttribute(hid_t obj, const std::string& field, const char* name, bool required,
                        std::optional<long long>* out) {
  out->reset();
  H5Handle attr;
  XCV_RETURN_IF_ERROR(OpenAttribute(obj, field, name, required, &attr));
  if (!attr.valid()) return Status::Ok();
  H5Handle ftype = Type(H5Aget_type(attr.get()));
  if (!ftype.valid()) return IoError(field + ": cannot read attribute type" + Hdf5Detail());
  if (H5Tget_class(ftype.get()) != H5T_INTEGER) {
    return Invalid(field + ": dtype " + DescribeType(ftype.get()) + ", expected an integer");
  }
  if (H5Tget_sign(ftype.get()) == H5T_SGN_NONE && H5Tget_size(ftype.get()) >= 8) {
    unsigned long long u = 0;
    if (H5Aread(attr.get(), H5T_NATIVE_ULLONG, &u) < 0) {
      return IoError(field + ": cannot read attribute" + Hdf5Detail());
    }
    if (u > static_cast<unsigned long long>(LLONG_MAX)) {
      return Invalid(field + ": " + std::to_string(u) + " does not fit a signed 64-bit integer");
    }
    *out = static_cast<long long>(u);
    return Status::Ok();
  }
  long long v = 0;
  if (H5Aread(attr.get(), H5T_NATIVE_LLONG, &v) < 0) {
    return IoError(field + ": cannot read attribute" + Hdf5Detail());
  }
  *out = v;
  return Status::Ok();
}

enum class Element { kFloat64, kUint8 };

// Opens dataset `name` of `group` and checks its dtype, rank and (for rank 2) column count.
// `*dset` stays invalid if it is absent and not required. `*rows` receives dims[0].
Status OpenArray(hid_t group, const std::string& field, const char* name, Element element, int rank,
                 hsize_t cols, bool required, H5Handle* dset, hsize_t* rows) {
  // Symbol of the row count in messages: M for the scan, K for the terrain profile, else N.
  const std::string row_symbol = std::strncmp(name, "terrain_scan", 12) == 0      ? "M"
                                 : std::strncmp(name, "terrain_profile", 15) == 0 ? "K"
                                                                                  : "N";
  *rows = 0;
  const int exists = LinkExists(group, name);
  if (exists < 0) return IoError(field + ": cannot query dataset" + Hdf5Detail());
  if (exists == 0) return required ? NotFound(field + ": missing dataset") : Status::Ok();
  *dset = Dataset(H5Dopen2(group, name, H5P_DEFAULT));
  if (!dset->valid()) return Invalid(field + ": not a dataset");

  H5Handle type = Type(H5Dget_type(dset->get()));
  if (!type.valid()) return IoError(field + ": cannot read dtype" + Hdf5Detail());
  const H5T_class_t cls = H5Tget_class(type.get());
  const std::size_t size = H5Tget_size(type.get());
  const bool type_ok = element == Element::kFloat64 ? (cls == H5T_FLOAT && size == 8)
                                                    : (cls == H5T_INTEGER && size == 1 &&
                                                       H5Tget_sign(type.get()) == H5T_SGN_NONE);
  if (!type_ok) {
    return Invalid(field + ": dtype " + DescribeType(type.get()) + ", expected " +
                   (element == Element::kFloat64 ? "float64" : "uint8"));
  }

  H5Handle space = Space(H5Dget_space(dset->get()));
  if (!space.valid()) return IoError(field + ": cannot read shape" + Hdf5Detail());
  const int ndims = H5Sget_simple_extent_ndims(space.get());
  const std::string expected =
      rank == 1 ? "[" + row_symbol + "]" : "[" + row_symbol + "," + Str(cols) + "]";
  if (ndims != rank) {
    return Invalid(field + ": rank " + std::to_string(ndims) + ", expected " + expected);
  }
  hsize_t dims[2] = {0, 0};
  H5Sget_simple_extent_dims(space.get(), dims, nullptr);
  if (rank == 2 && dims[1] != cols) {
    return Invalid(field + ": shape [" + Str(dims[0]) + "," + Str(dims[1]) + "], expected " +
                   expected);
  }
  *rows = dims[0];
  return Status::Ok();
}

Status ReadAll(hid_t dset, hid_t mem_type, void* buf, const std::string& field) {
  if (H5Dread(dset, mem_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, buf) < 0) {
    return IoError(field + ": cannot read dataset" + Hdf5Detail());
  }
  return Status::Ok();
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

// Opens `path` read-only after telling a missing file from one that is not HDF5.
Status OpenLogFile(const std::string& path, H5Handle* file) {
  struct stat st;
  if (::stat(path.c_str(), &st) != 0) {
    return Status::Error(errno == ENOENT ? StatusCode::kNotFound : StatusCode::kIoError,
                         path + ": cannot open: " + std::strerror(errno));
  }
  if (!S_ISREG(st.st_mode)) return IoError(path + ": not a regular file");
  if (::access(path.c_str(), R_OK) != 0) {
    return IoError(path + ": cannot open: " + std::strerror(errno));
  }
  const htri_t is_hdf5 = H5Fis_hdf5(path.c_str());
  if (is_hdf5 <= 0) {
    return Status::Error(StatusCode::kParseError, path + ": not an HDF5 file" + Hdf5Detail());
  }
  *file = File(H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT));
  if (!file->valid()) {
    return Status::Error(StatusCode::kParseError,
                         path + ": cannot open as HDF5 (truncated or corrupt)" + Hdf5Detail());
  }
  return Status::Ok();
}

// Checks the root attributes and opens /cycles. Messages carry no file prefix.
Status OpenRoot(hid_t file, std::string* machine, H5Handle* cycles) {
  std::optional<std::string> schema;
  XCV_RETURN_IF_ERROR(ReadStringAttribute(file, "schema", "schema", true, &schema));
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
  *machine = std::move(*name);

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

Status ReadCycleAttributes(hid_t group, const std::string& id, LogCycleInfo* info) {
  const std::string ctx = CycleContext(id);
  info->id = id;
  std::optional<std::string> s;
  XCV_RETURN_IF_ERROR(ReadStringAttribute(group, ctx + "kind", "kind", true, &s));
  info->kind = std::move(*s);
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
  if (c.kind != "dig" && c.kind != "excitation") {
    return Invalid(ctx + "kind: '" + c.kind + "' is not one of 'dig', 'excitation'");
  }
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

// Whole-file rules; `machine` null means the structural rules only.
Status ValidateLog(const LogFile& log, const MachineConfig* machine,
                   const LogReadOptions& options) {
  if (log.machine.empty()) return Invalid("machine: must not be empty");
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
  if (options.check_machine_ranges) XCV_RETURN_IF_ERROR(ValidateRanges(cycle, machine, options));
  return Status::Ok();
}

Status ReadLog(const std::string& path, const MachineConfig& machine, LogFile* out,
               const LogReadOptions& options) {
  std::string why;
  if (!options.IsValid(&why)) return Invalid(path + ": options: " + why);
  SilenceHdf5Errors silence;
  H5Handle file;
  XCV_RETURN_IF_ERROR(OpenLogFile(path, &file));
  LogFile log;
  H5Handle cycles;
  XCV_RETURN_IF_ERROR(OpenRoot(file.get(), &log.machine, &cycles).WithContext(path));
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

Status ReadLogCycle(const std::string& path, const std::string& id, const MachineConfig& machine,
                    LogCycle* out, const LogReadOptions& options) {
  std::string why;
  if (!options.IsValid(&why)) return Invalid(path + ": options: " + why);
  SilenceHdf5Errors silence;
  H5Handle file;
  XCV_RETURN_IF_ERROR(OpenLogFile(path, &file));
  std::string machine_name;
  H5Handle cycles;
  XCV_RETURN_IF_ERROR(OpenRoot(file.get(), &machine_name, &cycles).WithContext(path));
  LogCycle cycle;
  XCV_RETURN_IF_ERROR(ReadCycle(cycles.get(), id, machine, options, &cycle).WithContext(path));
  *out = std::move(cycle);
  return Status::Ok();
}

Status ListLogCycles(const std::string& path, std::vector<LogCycleInfo>* cycles,
                     std::string* machine) {
  SilenceHdf5Errors silence;
  H5Handle file;
  XCV_RETURN_IF_ERROR(OpenLogFile(path, &file));
  std::string machine_name;
  H5Handle group;
  XCV_RETURN_IF_ERROR(OpenRoot(file.get(), &machine_name, &group).WithContext(path));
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
  if (machine != nullptr) *machine = std::move(machine_name);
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
