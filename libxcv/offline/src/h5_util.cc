#include "h5_util.h"

#include <cerrno>
#include <climits>
#include <cstdio>
#include <cstring>
#include <utility>

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include "xcv/json_io.h"

#include "temporary_file.h"
#include "text_util.h"

namespace xcv::offline::h5 {
namespace {

herr_t InnermostError(unsigned n, const H5E_error2_t* err, void* data) {
  if (n == 0 && err != nullptr && err->desc != nullptr) {
    *static_cast<std::string*>(data) = err->desc;
  }
  return 0;
}

Status SyncFile(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY);
  if (fd < 0) return IoError("cannot reopen " + path + ": " + std::strerror(errno));
  const bool synced = ::fsync(fd) == 0;
  ::close(fd);
  if (!synced) return IoError("cannot sync " + path + ": " + std::strerror(errno));
  return Status::Ok();
}

}  // namespace

std::string Hdf5Detail() {
  std::string desc;
  H5Ewalk2(H5E_DEFAULT, H5E_WALK_UPWARD, InnermostError, &desc);
  return desc.empty() ? std::string() : " (HDF5: " + desc + ")";
}

Status IoError(std::string message) {
  return Status::Error(StatusCode::kIoError, std::move(message));
}

Status WriteStringAttribute(hid_t obj, const char* name, const std::string& value,
                            const std::string& field) {
  // Fixed-length, null-padded UTF-8: no global heap, so the bytes depend on the value only.
  H5Handle type = Type(H5Tcopy(H5T_C_S1));
  H5Handle space = Space(H5Screate(H5S_SCALAR));
  const std::size_t size = value.empty() ? 1 : value.size();
  std::string buf = value;
  buf.resize(size, '\0');
  if (!type.valid() || !space.valid() || H5Tset_size(type.get(), size) < 0 ||
      H5Tset_strpad(type.get(), H5T_STR_NULLPAD) < 0 ||
      H5Tset_cset(type.get(), H5T_CSET_UTF8) < 0) {
    return IoError(field + ": cannot make string type" + Hdf5Detail());
  }
  H5Handle attr =
      Attribute(H5Acreate2(obj, name, type.get(), space.get(), H5P_DEFAULT, H5P_DEFAULT));
  if (!attr.valid() || H5Awrite(attr.get(), type.get(), buf.data()) < 0) {
    return IoError(field + ": cannot write attribute" + Hdf5Detail());
  }
  return Status::Ok();
}

namespace {

Status WriteScalarAttribute(hid_t obj, const char* name, hid_t file_type, hid_t mem_type,
                            const void* value, const std::string& field) {
  H5Handle space = Space(H5Screate(H5S_SCALAR));
  if (!space.valid()) return IoError(field + ": cannot make dataspace" + Hdf5Detail());
  H5Handle attr =
      Attribute(H5Acreate2(obj, name, file_type, space.get(), H5P_DEFAULT, H5P_DEFAULT));
  if (!attr.valid() || H5Awrite(attr.get(), mem_type, value) < 0) {
    return IoError(field + ": cannot write attribute" + Hdf5Detail());
  }
  return Status::Ok();
}

}  // namespace

Status WriteIntAttribute(hid_t obj, const char* name, long long value, hid_t file_type,
                         const std::string& field) {
  return WriteScalarAttribute(obj, name, file_type, H5T_NATIVE_LLONG, &value, field);
}

Status WriteDoubleAttribute(hid_t obj, const char* name, double value, const std::string& field) {
  return WriteScalarAttribute(obj, name, H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, &value, field);
}

Status MakeGcpl(bool track_order, H5Handle* gcpl) {
  *gcpl = Plist(H5Pcreate(H5P_GROUP_CREATE));
  if (!gcpl->valid() || H5Pset_obj_track_times(gcpl->get(), false) < 0 ||
      (track_order && H5Pset_link_creation_order(
                          gcpl->get(), H5P_CRT_ORDER_TRACKED | H5P_CRT_ORDER_INDEXED) < 0)) {
    return IoError("cannot make group properties" + Hdf5Detail());
  }
  return Status::Ok();
}

Status CreateGroup(hid_t loc, const std::string& name, bool track_order, const std::string& field,
                   H5Handle* group) {
  H5Handle gcpl;
  XCV_RETURN_IF_ERROR(MakeGcpl(track_order, &gcpl));
  *group = Group(H5Gcreate2(loc, name.c_str(), H5P_DEFAULT, gcpl.get(), H5P_DEFAULT));
  if (!group->valid()) return IoError(field + ": cannot create group" + Hdf5Detail());
  return Status::Ok();
}

Status WriteArray(hid_t loc, const char* name, hid_t file_type, hid_t mem_type, const void* data,
                  int rank, hsize_t rows, hsize_t cols, const std::string& field) {
  if (rows == 0) return Status::Ok();
  const hsize_t dims[2] = {rows, cols};
  const hsize_t elements = rank == 1 ? rows : rows * cols;
  H5Handle space = Space(H5Screate_simple(rank, dims, nullptr));
  H5Handle dcpl = Plist(H5Pcreate(H5P_DATASET_CREATE));
  if (!space.valid() || !dcpl.valid() || H5Pset_obj_track_times(dcpl.get(), false) < 0) {
    return IoError(field + ": cannot make dataset properties" + Hdf5Detail());
  }
  if (elements >= kCompressMinElements) {
    const hsize_t per_row = rank == 1 ? 1 : cols;
    hsize_t chunk_rows = kChunkElements / per_row;
    if (chunk_rows < 1) chunk_rows = 1;
    if (chunk_rows > rows) chunk_rows = rows;
    const hsize_t chunk[2] = {chunk_rows, cols};
    if (H5Pset_chunk(dcpl.get(), rank, chunk) < 0 || H5Pset_shuffle(dcpl.get()) < 0 ||
        H5Pset_deflate(dcpl.get(), kGzipLevel) < 0) {
      return IoError(field + ": cannot set up gzip compression" + Hdf5Detail());
    }
  }
  H5Handle dset =
      Dataset(H5Dcreate2(loc, name, file_type, space.get(), H5P_DEFAULT, dcpl.get(), H5P_DEFAULT));
  if (!dset.valid() || H5Dwrite(dset.get(), mem_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, data) < 0) {
    return IoError(field + ": cannot write dataset" + Hdf5Detail());
  }
  if (!dset.Close()) return IoError(field + ": cannot write dataset" + Hdf5Detail());
  return Status::Ok();
}

namespace {

// Creates the file `name` (no time stamps, HDF5 1.8 format), on disk or, with `image`, in
// memory only (the core driver without a backing store), and lets `fill` write its content.
// With `image`: the file's bytes, as they would be on disk.
Status WriteNewFile(const std::string& name, const std::function<Status(hid_t)>& fill,
                    bool track_root_order, std::string* image) {
  if (H5Zfilter_avail(H5Z_FILTER_DEFLATE) <= 0 || H5Zfilter_avail(H5Z_FILTER_SHUFFLE) <= 0) {
    return Status::Error(StatusCode::kUnsupported,
                         "the HDF5 library lacks the gzip (deflate) or shuffle filter");
  }
  H5Handle fcpl = Plist(H5Pcreate(H5P_FILE_CREATE));
  H5Handle fapl = Plist(H5Pcreate(H5P_FILE_ACCESS));
  if (!fcpl.valid() || !fapl.valid() || H5Pset_obj_track_times(fcpl.get(), false) < 0 ||
      (track_root_order &&
       H5Pset_link_creation_order(fcpl.get(), H5P_CRT_ORDER_TRACKED | H5P_CRT_ORDER_INDEXED) < 0) ||
      H5Pset_libver_bounds(fapl.get(), H5F_LIBVER_EARLIEST, H5F_LIBVER_V18) < 0 ||
      H5Pset_fclose_degree(fapl.get(), H5F_CLOSE_STRONG) < 0 ||
      (image != nullptr && H5Pset_fapl_core(fapl.get(), 1 << 20, /*backing_store=*/0) < 0)) {
    return IoError("cannot make file properties" + Hdf5Detail());
  }
  H5Handle file = File(H5Fcreate(name.c_str(), H5F_ACC_TRUNC, fcpl.get(), fapl.get()));
  if (!file.valid()) return IoError("cannot create file " + name + Hdf5Detail());
  XCV_RETURN_IF_ERROR(fill(file.get()));
  if (image != nullptr) {
    const ssize_t size =
        H5Fflush(file.get(), H5F_SCOPE_GLOBAL) < 0 ? -1 : H5Fget_file_image(file.get(), nullptr, 0);
    if (size < 0) return IoError("cannot take the image of " + name + Hdf5Detail());
    image->resize(static_cast<std::size_t>(size));
    if (H5Fget_file_image(file.get(), image->data(), image->size()) != size) {
      return IoError("cannot take the image of " + name + Hdf5Detail());
    }
  }
  if (!file.Close()) return IoError("cannot close file " + name + Hdf5Detail());
  return Status::Ok();
}

}  // namespace

Status WriteFileAtomically(const std::string& path, const std::function<Status(hid_t)>& fill,
                           bool track_root_order) {
  XCV_RETURN_IF_ERROR(CheckReplaceable(path));
  const std::string tmp = TemporaryFileName(path);
  const ScopedTemporaryFile interruptible(tmp);  // removed on SIGINT / SIGTERM / SIGHUP
  Status status;
  {
    SilenceHdf5Errors silence;
    status = WriteNewFile(tmp, fill, track_root_order, nullptr);
  }
  if (status.ok()) status = SyncFile(tmp);
  if (!status.ok()) {
    std::remove(tmp.c_str());
    return status.WithContext(path);
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    const int err = errno;
    std::remove(tmp.c_str());
    return IoError(path + ": cannot rename temporary file into place: " + std::strerror(err));
  }
  return Status::Ok();
}

Status WriteFileImage(const std::string& path, const std::function<Status(hid_t)>& fill,
                      bool track_root_order, std::string* image) {
  SilenceHdf5Errors silence;
  // The core driver without a backing store never touches `path`.
  return WriteNewFile(path, fill, track_root_order, image).WithContext(path);
}

// ---------------------------------------------------------------------------------------------
// Reading (moved from log.cc; messages unchanged).

namespace {

std::string Str(std::size_t v) { return std::to_string(static_cast<unsigned long long>(v)); }

}  // namespace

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

namespace {

// Opens attribute `name` (absent and not required: both handles stay invalid) and its file
// type, and checks that the type's class is `cls` (or, for a number, `alt`): "expected <what>".
Status OpenTypedAttribute(hid_t obj, const std::string& field, const char* name, bool required,
                          H5T_class_t cls, H5T_class_t alt, const char* what, H5Handle* attr,
                          H5Handle* ftype) {
  XCV_RETURN_IF_ERROR(OpenAttribute(obj, field, name, required, attr));
  if (!attr->valid()) return Status::Ok();
  *ftype = Type(H5Aget_type(attr->get()));
  if (!ftype->valid()) return IoError(field + ": cannot read attribute type" + Hdf5Detail());
  const H5T_class_t c = H5Tget_class(ftype->get());
  if (c != cls && c != alt) {
    return Invalid(field + ": dtype " + DescribeType(ftype->get()) + ", expected " + what);
  }
  return Status::Ok();
}

}  // namespace

// Reads string attribute `name` (fixed or variable length). `field` names it in messages.
Status ReadStringAttribute(hid_t obj, const std::string& field, const char* name, bool required,
                           std::optional<std::string>* out) {
  out->reset();
  H5Handle attr, ftype;
  XCV_RETURN_IF_ERROR(OpenTypedAttribute(obj, field, name, required, H5T_STRING, H5T_STRING,
                                         "a string", &attr, &ftype));
  if (!attr.valid()) return Status::Ok();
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
  H5Handle attr, ftype;
  XCV_RETURN_IF_ERROR(OpenTypedAttribute(obj, field, name, required, H5T_INTEGER, H5T_INTEGER,
                                         "an integer", &attr, &ftype));
  if (!attr.valid()) return Status::Ok();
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

Status ReadDoubleAttribute(hid_t obj, const std::string& field, const char* name, bool required,
                           std::optional<double>* out) {
  out->reset();
  H5Handle attr, ftype;
  XCV_RETURN_IF_ERROR(OpenTypedAttribute(obj, field, name, required, H5T_FLOAT, H5T_INTEGER,
                                         "a number", &attr, &ftype));
  if (!attr.valid()) return Status::Ok();
  double v = 0.0;
  if (H5Aread(attr.get(), H5T_NATIVE_DOUBLE, &v) < 0) {
    return IoError(field + ": cannot read attribute" + Hdf5Detail());
  }
  *out = v;
  return Status::Ok();
}

Status OpenArray(hid_t group, const std::string& field, const char* name, Element element, int rank,
                 hsize_t cols, bool required, const char* row_symbol, H5Handle* dset,
                 hsize_t* rows) {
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
  const H5T_sign_t sign = H5Tget_sign(type.get());
  bool type_ok = false;
  const char* expected_type = "float64";
  switch (element) {
    case Element::kFloat64:
      type_ok = cls == H5T_FLOAT && size == 8;
      break;
    case Element::kUint8:
      type_ok = cls == H5T_INTEGER && size == 1 && sign == H5T_SGN_NONE;
      expected_type = "uint8";
      break;
    case Element::kInt64:
      type_ok = cls == H5T_INTEGER && size == 8 && sign == H5T_SGN_2;
      expected_type = "int64";
      break;
  }
  if (!type_ok) {
    return Invalid(field + ": dtype " + DescribeType(type.get()) + ", expected " + expected_type);
  }

  H5Handle space = Space(H5Dget_space(dset->get()));
  if (!space.valid()) return IoError(field + ": cannot read shape" + Hdf5Detail());
  const int ndims = H5Sget_simple_extent_ndims(space.get());
  const std::string symbol = row_symbol;
  const std::string expected =
      rank == 1 ? "[" + symbol + "]" : "[" + symbol + "," + Str(cols) + "]";
  if (ndims != rank) {
    return Invalid(field + ": rank " + std::to_string(ndims) + ", expected " + expected);
  }
  hsize_t dims[2] = {0, 0};
  H5Sget_simple_extent_dims(space.get(), dims, nullptr);
  if (rank == 2 && dims[1] != cols) {
    return Invalid(field + ": shape [" + Str(dims[0]) + "," + Str(dims[1]) + "], expected " +
                   expected);
  }
  if (dims[0] > kMaxArrayRows) {
    return Invalid(field + ": " + Str(dims[0]) + " rows, more than the limit of " +
                   Str(kMaxArrayRows));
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

// Opens `path` read-only after telling a missing file from one that is not HDF5.
Status OpenFileForReading(const std::string& path, H5Handle* file) {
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

namespace {

// HDF5's superblock signature lies at byte 0 or at 512 times a power of two (a user block).
bool HasHdf5Signature(const std::string& image) {
  static constexpr char kSignature[] = "\x89HDF\r\n\x1a\n";
  constexpr std::size_t kLength = sizeof(kSignature) - 1;
  for (std::size_t at = 0; at + kLength <= image.size(); at = at == 0 ? 512 : 2 * at) {
    if (image.compare(at, kLength, kSignature, kLength) == 0) return true;
  }
  return false;
}

}  // namespace

Status OpenImageForReading(const std::string& path, const std::string& image, H5Handle* file) {
  if (!HasHdf5Signature(image)) {
    return Status::Error(StatusCode::kParseError, path + ": not an HDF5 file");
  }
  H5Handle fapl = Plist(H5Pcreate(H5P_FILE_ACCESS));
  if (!fapl.valid() || H5Pset_fapl_core(fapl.get(), 1 << 20, /*backing_store=*/0) < 0 ||
      H5Pset_file_image(fapl.get(), const_cast<char*>(image.data()), image.size()) < 0) {
    return IoError(path + ": cannot set up the in-memory file" + Hdf5Detail());
  }
  // The core driver refuses an image under the name of a file that exists on disk ("file
  // already exists"), so the image gets a name below `path`, which no file can have while
  // `path` is a regular file.
  const std::string name = path + "/in-memory-image";
  *file = File(H5Fopen(name.c_str(), H5F_ACC_RDONLY, fapl.get()));
  if (!file->valid()) {
    return Status::Error(StatusCode::kParseError,
                         path + ": cannot open as HDF5 (truncated or corrupt)" + Hdf5Detail());
  }
  return Status::Ok();
}

}  // namespace xcv::offline::h5
