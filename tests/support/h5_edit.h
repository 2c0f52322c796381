// Raw HDF5 edits that craft bad files for tests, independent of the code under test (the
// log reader and writer refuse to produce them).
#pragma once

#include <functional>
#include <string>

#include <gtest/gtest.h>
#include <hdf5.h>

namespace xcv::testing {

struct H5Id {
  hid_t id;
  herr_t (*close)(hid_t);
  H5Id(hid_t i, herr_t (*c)(hid_t)) : id(i), close(c) {}
  H5Id(const H5Id&) = delete;
  H5Id& operator=(const H5Id&) = delete;
  ~H5Id() {
    if (id >= 0) close(id);
  }
};

// Opens `file` read-write and runs `edit` on it.
inline void EditFile(const std::string& file, const std::function<void(hid_t)>& edit) {
  H5Id f(H5Fopen(file.c_str(), H5F_ACC_RDWR, H5P_DEFAULT), H5Fclose);
  ASSERT_GE(f.id, 0) << file;
  edit(f.id);
}

// Sets attribute `name` of `object` to a scalar of `file_type` written from `mem_type`/`value`.
inline void SetAttribute(const std::string& file, const std::string& object, const char* name,
                         hid_t file_type, hid_t mem_type, const void* value) {
  EditFile(file, [&](hid_t f) {
    H5Id obj(H5Oopen(f, object.c_str(), H5P_DEFAULT), H5Oclose);
    ASSERT_GE(obj.id, 0) << object;
    if (H5Aexists(obj.id, name) > 0) {
      ASSERT_GE(H5Adelete(obj.id, name), 0);
    }
    H5Id space(H5Screate(H5S_SCALAR), H5Sclose);
    H5Id a(H5Acreate2(obj.id, name, file_type, space.id, H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
    ASSERT_GE(a.id, 0) << name;
    ASSERT_GE(H5Awrite(a.id, mem_type, value), 0);
  });
}

// Fixed-length (`vlen` false, as numpy bytes) or variable-length (as h5py str) string attribute.
inline void SetStringAttribute(const std::string& file, const std::string& object, const char* name,
                               const std::string& value, bool vlen = false) {
  H5Id type(H5Tcopy(H5T_C_S1), H5Tclose);
  if (vlen) {
    H5Tset_size(type.id, H5T_VARIABLE);
    H5Tset_cset(type.id, H5T_CSET_UTF8);
    const char* p = value.c_str();
    SetAttribute(file, object, name, type.id, type.id, &p);
  } else {
    H5Tset_size(type.id, value.size() + 1);
    SetAttribute(file, object, name, type.id, type.id, value.c_str());
  }
}

}  // namespace xcv::testing
