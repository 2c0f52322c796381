#include "h5_util.h"

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <utility>

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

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

Status WriteIntAttribute(hid_t obj, const char* name, long long value, hid_t file_type,
                         const std::string& field) {
  H5Handle space = Space(H5Screate(H5S_SCALAR));
  if (!space.valid()) return IoError(field + ": cannot make dataspace" + Hdf5Detail());
  H5Handle attr =
      Attribute(H5Acreate2(obj, name, file_type, space.get(), H5P_DEFAULT, H5P_DEFAULT));
  if (!attr.valid() || H5Awrite(attr.get(), H5T_NATIVE_LLONG, &value) < 0) {
    return IoError(field + ": cannot write attribute" + Hdf5Detail());
  }
  return Status::Ok();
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

Status WriteDoubleAttribute(hid_t obj, const char* name, double value, const std::string& field) {
  H5Handle space = Space(H5Screate(H5S_SCALAR));
  if (!space.valid()) return IoError(field + ": cannot make dataspace" + Hdf5Detail());
  H5Handle attr =
      Attribute(H5Acreate2(obj, name, H5T_IEEE_F64LE, space.get(), H5P_DEFAULT, H5P_DEFAULT));
  if (!attr.valid() || H5Awrite(attr.get(), H5T_NATIVE_DOUBLE, &value) < 0) {
    return IoError(field + ": cannot write attribute" + Hdf5Detail());
  }
  return Status::Ok();
}

namespace {

Status WriteTemporary(const std::string& tmp, const std::function<Status(hid_t)>& fill) {
  if (H5Zfilter_avail(H5Z_FILTER_DEFLATE) <= 0 || H5Zfilter_avail(H5Z_FILTER_SHUFFLE) <= 0) {
    return Status::Error(StatusCode::kUnsupported,
                         "the HDF5 library lacks the gzip (deflate) or shuffle filter");
  }
  H5Handle fcpl = Plist(H5Pcreate(H5P_FILE_CREATE));
  H5Handle fapl = Plist(H5Pcreate(H5P_FILE_ACCESS));
  if (!fcpl.valid() || !fapl.valid() || H5Pset_obj_track_times(fcpl.get(), false) < 0 ||
      H5Pset_libver_bounds(fapl.get(), H5F_LIBVER_EARLIEST, H5F_LIBVER_V18) < 0 ||
      H5Pset_fclose_degree(fapl.get(), H5F_CLOSE_STRONG) < 0) {
    return IoError("cannot make file properties" + Hdf5Detail());
  }
  H5Handle file = File(H5Fcreate(tmp.c_str(), H5F_ACC_TRUNC, fcpl.get(), fapl.get()));
  if (!file.valid()) return IoError("cannot create temporary file " + tmp + Hdf5Detail());
  XCV_RETURN_IF_ERROR(fill(file.get()));
  if (!file.Close()) return IoError("cannot close temporary file " + tmp + Hdf5Detail());
  return Status::Ok();
}

}  // namespace

Status WriteFileAtomically(const std::string& path, const std::function<Status(hid_t)>& fill) {
  const std::string tmp = path + ".tmp." + std::to_string(static_cast<long long>(::getpid()));
  Status status;
  {
    SilenceHdf5Errors silence;
    status = WriteTemporary(tmp, fill);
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

}  // namespace xcv::offline::h5
