// Raw HDF5 readers for tests, independent of the code under test (offline::H5Tree and the
// log reader): attributes, dataset dims and values, children in creation order.
#pragma once

#include <cstring>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <hdf5.h>

namespace xcv::testing {

inline std::string RawStringAttr(hid_t obj, const char* name) {
  const hid_t a = H5Aopen(obj, name, H5P_DEFAULT);
  EXPECT_GE(a, 0) << name;
  if (a < 0) return "";
  const hid_t t = H5Aget_type(a);
  EXPECT_EQ(H5Tget_class(t), H5T_STRING) << name;
  std::string buf(H5Tget_size(t) + 1, '\0');
  H5Aread(a, t, buf.data());
  buf.resize(std::strlen(buf.c_str()));
  H5Tclose(t);
  H5Aclose(a);
  return buf;
}

template <typename T>
T RawNumberAttr(hid_t obj, const char* name, H5T_class_t cls, hid_t mem) {
  const hid_t a = H5Aopen(obj, name, H5P_DEFAULT);
  EXPECT_GE(a, 0) << name;
  T v{};
  if (a < 0) return v;
  const hid_t t = H5Aget_type(a);
  EXPECT_EQ(H5Tget_class(t), cls) << name;
  EXPECT_EQ(H5Tget_size(t), 8u) << name;
  H5Aread(a, mem, &v);
  H5Tclose(t);
  H5Aclose(a);
  return v;
}

// Dataset dims and values (float64 or int64 read as double / long long).
inline std::vector<hsize_t> RawDims(hid_t loc, const char* name) {
  const hid_t d = H5Dopen2(loc, name, H5P_DEFAULT);
  EXPECT_GE(d, 0) << name;
  if (d < 0) return {};
  const hid_t s = H5Dget_space(d);
  const int rank = H5Sget_simple_extent_ndims(s);
  std::vector<hsize_t> dims(static_cast<std::size_t>(rank));
  H5Sget_simple_extent_dims(s, dims.data(), nullptr);
  H5Sclose(s);
  H5Dclose(d);
  return dims;
}

// The n values of dataset `name`; a dataset of another size fails the test and reads nothing.
template <typename T>
std::vector<T> RawValues(hid_t loc, const char* name, hid_t mem, std::size_t n) {
  std::vector<T> v(n);
  const hid_t d = H5Dopen2(loc, name, H5P_DEFAULT);
  EXPECT_GE(d, 0) << name;
  if (d < 0) return v;
  const hid_t s = H5Dget_space(d);
  const hssize_t points = H5Sget_simple_extent_npoints(s);
  H5Sclose(s);
  EXPECT_EQ(points, static_cast<hssize_t>(n)) << name;
  if (points == static_cast<hssize_t>(n)) {
    EXPECT_GE(H5Dread(d, mem, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data()), 0);
  }
  H5Dclose(d);
  return v;
}

inline std::vector<std::string> RawChildrenInCreationOrder(hid_t group) {
  H5G_info_t info;
  H5Gget_info(group, &info);
  std::vector<std::string> names;
  for (hsize_t i = 0; i < info.nlinks; ++i) {
    char buf[256];
    const ssize_t n = H5Lget_name_by_idx(group, ".", H5_INDEX_CRT_ORDER, H5_ITER_INC, i, buf,
                                         sizeof(buf), H5P_DEFAULT);
    EXPECT_GT(n, 0);
    names.emplace_back(buf);
  }
  return names;
}

}  // namespace xcv::testing
