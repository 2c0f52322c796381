// Derived HDF5 files (training sets, force traces): an in-memory tree of groups, float64 and
// int64 datasets and scalar attributes, written in one go through a temporary file and a rename.
// Plot scripts read these files with h5py; the tree keeps insertion order, so the file lists
// groups and datasets in the order they were added. Output is deterministic (no time stamps).
//
//   H5Tree tree;
//   tree.SetAttribute("", "format", "xcv-training-set");
//   tree.AddMatrix("cycles/flat_s1_r1/tip", tip);   // creates the groups on the way
//   XCV_RETURN_IF_ERROR(tree.Write("out/training_set.h5"));
#pragma once

#include <cstddef>
#include <map>
#include <string>
#include <variant>
#include <vector>

#include <Eigen/Core>

#include "xcv/status.h"

namespace xcv::offline {

class H5Tree {
 public:
  /// Scalar attribute `name` on the group `group` ("" is the root; created if absent).
  void SetAttribute(const std::string& group, const std::string& name, const std::string& value);
  void SetAttribute(const std::string& group, const std::string& name, const char* value);
  void SetAttribute(const std::string& group, const std::string& name, double value);
  void SetAttribute(const std::string& group, const std::string& name, long long value);

  /// Dataset at `path` ("group/.../name") of rows x cols float64 values in row-major order;
  /// cols == 0 makes a 1-D dataset of `rows` values. Replaces a dataset of the same path.
  void AddArray(const std::string& path, std::vector<double> values, std::size_t rows,
                std::size_t cols);
  void AddVector(const std::string& path, std::vector<double> values);
  void AddIntVector(const std::string& path, std::vector<long long> values);
  /// Any Eigen matrix, stored [rows, cols] as it prints (row-major on disk).
  template <typename Derived>
  void AddMatrix(const std::string& path, const Eigen::DenseBase<Derived>& m) {
    std::vector<double> v(static_cast<std::size_t>(m.size()));
    for (Eigen::Index r = 0; r < m.rows(); ++r) {
      for (Eigen::Index c = 0; c < m.cols(); ++c) {
        v[static_cast<std::size_t>(r * m.cols() + c)] = static_cast<double>(m(r, c));
      }
    }
    AddArray(path, std::move(v), static_cast<std::size_t>(m.rows()),
             static_cast<std::size_t>(m.cols()));
  }

  /// Writes the tree to `path` atomically: on error the file at `path` is left as it was and
  /// the message names it. Fails (kInvalidArgument) if a path is both a group and a dataset or
  /// a name is empty.
  Status Write(const std::string& path) const;
  /// The bytes Write(path) would write, made in memory (nothing on disk is touched; `path`
  /// names the file in messages).
  Status Image(const std::string& path, std::string* image) const;

  struct Array {
    std::vector<double> doubles;
    std::vector<long long> ints;  // used instead of `doubles` if is_int
    bool is_int = false;
    std::size_t rows = 0, cols = 0;  // cols == 0: 1-D
  };
  using Attribute = std::variant<std::string, double, long long>;
  struct Node {
    std::vector<std::pair<std::string, Attribute>> attributes;
    std::vector<std::string> children;  // full paths of subgroups and datasets, in order
  };

 private:
  Node& Group(const std::string& path);
  void SetAttr(const std::string& group, const std::string& name, Attribute value);
  void AddDataset(const std::string& path, Array array);

  std::map<std::string, Node> groups_{{"", Node{}}};
  std::map<std::string, Array> datasets_;
};

}  // namespace xcv::offline
