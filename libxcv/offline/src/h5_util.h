// HDF5 plumbing shared by the offline library's readers and writers (private header: the
// public headers do not include HDF5). Every function returns a Status whose message starts
// with the `field` it is given; nothing throws.
#pragma once

#include <functional>
#include <optional>
#include <string>
#include <vector>

#include <hdf5.h>

#include "xcv/status.h"

namespace xcv::offline::h5 {

// Datasets of at least this many elements are chunked, shuffled and gzip-compressed.
constexpr hsize_t kCompressMinElements = 4096;
constexpr unsigned kGzipLevel = 4;
// Target chunk size in elements (128 KiB of float64).
constexpr hsize_t kChunkElements = 16384;
// Most rows OpenArray accepts: 2^24, 46 h of samples at 100 Hz, 0.8 GB as [N,6] float64. A
// dataset's shape is only metadata (a chunked one of 2^40 rows with nothing written is a 4 kB
// file), and the readers size their buffers from it.
constexpr hsize_t kMaxArrayRows = hsize_t{1} << 24;

// Owns one HDF5 identifier and closes it with the matching H5?close.
class H5Handle {
 public:
  using Closer = herr_t (*)(hid_t);
  H5Handle() noexcept = default;
  H5Handle(hid_t id, Closer closer) noexcept : id_(id), closer_(closer) {}
  H5Handle(H5Handle&& other) noexcept : id_(other.id_), closer_(other.closer_) {
    other.id_ = H5I_INVALID_HID;
  }
  H5Handle& operator=(H5Handle&& other) noexcept {
    if (this != &other) {
      Close();
      id_ = other.id_;
      closer_ = other.closer_;
      other.id_ = H5I_INVALID_HID;
    }
    return *this;
  }
  H5Handle(const H5Handle&) = delete;
  H5Handle& operator=(const H5Handle&) = delete;
  ~H5Handle() { Close(); }

  hid_t get() const noexcept { return id_; }
  bool valid() const noexcept { return id_ >= 0; }
  // Closes now; false if closing failed (for a file: flushing it failed).
  bool Close() noexcept {
    if (id_ < 0) return true;
    const herr_t r = closer_(id_);
    id_ = H5I_INVALID_HID;
    return r >= 0;
  }

 private:
  hid_t id_ = H5I_INVALID_HID;
  Closer closer_ = nullptr;
};

inline H5Handle File(hid_t id) { return H5Handle(id, H5Fclose); }
inline H5Handle Group(hid_t id) { return H5Handle(id, H5Gclose); }
inline H5Handle Dataset(hid_t id) { return H5Handle(id, H5Dclose); }
inline H5Handle Space(hid_t id) { return H5Handle(id, H5Sclose); }
inline H5Handle Type(hid_t id) { return H5Handle(id, H5Tclose); }
inline H5Handle Plist(hid_t id) { return H5Handle(id, H5Pclose); }
inline H5Handle Attribute(hid_t id) { return H5Handle(id, H5Aclose); }

// Silences HDF5's automatic error printing for its lifetime and restores it afterwards.
class SilenceHdf5Errors {
 public:
  SilenceHdf5Errors() noexcept {
    H5Eget_auto2(H5E_DEFAULT, &func_, &data_);
    H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  }
  ~SilenceHdf5Errors() { H5Eset_auto2(H5E_DEFAULT, func_, data_); }
  SilenceHdf5Errors(const SilenceHdf5Errors&) = delete;
  SilenceHdf5Errors& operator=(const SilenceHdf5Errors&) = delete;

 private:
  H5E_auto2_t func_ = nullptr;
  void* data_ = nullptr;
};

// " (HDF5: <innermost error description>)" of the current error stack, or "".
std::string Hdf5Detail();

Status IoError(std::string message);

// Fixed-length, null-padded UTF-8 string attribute (no global heap: bytes depend on the value).
Status WriteStringAttribute(hid_t obj, const char* name, const std::string& value,
                            const std::string& field);
// Scalar integer attribute stored as `file_type` (e.g. H5T_STD_I32LE).
Status WriteIntAttribute(hid_t obj, const char* name, long long value, hid_t file_type,
                         const std::string& field);
// Scalar float64 attribute.
Status WriteDoubleAttribute(hid_t obj, const char* name, double value, const std::string& field);
// Group creation property list without time stamps (and, if asked, with link creation order).
Status MakeGcpl(bool track_order, H5Handle* gcpl);
Status CreateGroup(hid_t loc, const std::string& name, bool track_order, const std::string& field,
                   H5Handle* group);
// Writes `data` (C order, rows x cols if rank 2) as dataset `name`; absent if rows == 0.
// Large datasets are chunked and gzip-compressed; no time stamps.
Status WriteArray(hid_t loc, const char* name, hid_t file_type, hid_t mem_type, const void* data,
                  int rank, hsize_t rows, hsize_t cols, const std::string& field);

// Creates a new HDF5 file at "<path>.tmp.<pid>" (no time stamps, HDF5 1.8 format), lets `fill`
// write its content, closes and syncs it and renames it to `path`. On any error the file at
// `path` is left as it was and no temporary remains. HDF5's error printing is silenced while
// it runs. Messages are prefixed with `path`. `track_root_order`: the root group lists its
// members in creation order (derived files); off for logs, whose bytes must stay as they are.
Status WriteFileAtomically(const std::string& path, const std::function<Status(hid_t file)>& fill,
                           bool track_root_order = false);

// The same file made in memory: `image` receives the bytes WriteFileAtomically would write to
// `path` (for outputs written together with others, xcv/json_io.h WriteFilesAtomic). Nothing
// on disk is touched; messages are prefixed with `path`.
Status WriteFileImage(const std::string& path, const std::function<Status(hid_t file)>& fill,
                      bool track_root_order, std::string* image);

// --- reading ---------------------------------------------------------------------------------

// Opens `path` read-only after telling a missing file (kNotFound) from one that is not HDF5
// (kParseError). Messages are prefixed with `path`.
Status OpenFileForReading(const std::string& path, H5Handle* file);

// Opens, read-only and in memory, the HDF5 file whose bytes `image` were read from `path` (which
// only names it in messages: the file is not touched). kParseError if `image` does not hold an
// HDF5 signature or does not open (truncated, corrupt). HDF5 keeps its own copy of the image
// while the file is open.
Status OpenImageForReading(const std::string& path, const std::string& image, H5Handle* file);

// Exists: 1, absent: 0, error: -1 (e.g. an intermediate path component is missing).
int LinkExists(hid_t loc, const std::string& name);

// "float64", "int32", "uint8", "string", ... for messages.
std::string DescribeType(hid_t type);

// Names of the members of `group` in creation order if it is tracked, else in name order.
Status ListMembers(hid_t group, const std::string& field, std::vector<std::string>* names);

// Opens attribute `name` of `obj`; `*attr` stays invalid if it is absent and not required
// (kNotFound "<field>: missing attribute" if it is required). It must hold a single value.
Status OpenAttribute(hid_t obj, const std::string& field, const char* name, bool required,
                     H5Handle* attr);

// Scalar attributes; `*out` is nullopt if absent and not required. A string attribute may be
// fixed or variable length; an integer one any integer type that fits int64; a double one any
// float or integer type. `field` names it in messages.
Status ReadStringAttribute(hid_t obj, const std::string& field, const char* name, bool required,
                           std::optional<std::string>* out);
Status ReadIntAttribute(hid_t obj, const std::string& field, const char* name, bool required,
                        std::optional<long long>* out);
Status ReadDoubleAttribute(hid_t obj, const std::string& field, const char* name, bool required,
                           std::optional<double>* out);

enum class Element { kFloat64, kUint8, kInt64 };

// Opens dataset `name` of `group` and checks its dtype, rank and (for rank 2) column count.
// `*dset` stays invalid if it is absent and not required. `*rows` receives dims[0], at most
// kMaxArrayRows (kInvalidArgument beyond, before anything is read).
// `row_symbol` names the row count in messages ("expected [N,3]").
Status OpenArray(hid_t group, const std::string& field, const char* name, Element element, int rank,
                 hsize_t cols, bool required, const char* row_symbol, H5Handle* dset,
                 hsize_t* rows);

// Reads the whole dataset into `buf` as `mem_type`.
Status ReadAll(hid_t dset, hid_t mem_type, void* buf, const std::string& field);

}  // namespace xcv::offline::h5
