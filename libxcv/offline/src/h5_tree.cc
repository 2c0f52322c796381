#include "xcv/offline/h5_tree.h"

#include <algorithm>
#include <utility>

#include "h5_util.h"

namespace xcv::offline {
namespace {

std::pair<std::string, std::string> SplitParent(const std::string& path) {
  const std::size_t slash = path.rfind('/');
  if (slash == std::string::npos) return {"", path};
  return {path.substr(0, slash), path.substr(slash + 1)};
}

void AddChild(H5Tree::Node* node, const std::string& child) {
  if (std::find(node->children.begin(), node->children.end(), child) == node->children.end()) {
    node->children.push_back(child);
  }
}

}  // namespace

H5Tree::Node& H5Tree::Group(const std::string& path) {
  auto it = groups_.find(path);
  if (it != groups_.end()) return it->second;
  if (!path.empty()) AddChild(&Group(SplitParent(path).first), path);
  return groups_[path];
}

void H5Tree::SetAttr(const std::string& group, const std::string& name, Attribute value) {
  Node& node = Group(group);
  for (auto& a : node.attributes) {
    if (a.first == name) {
      a.second = std::move(value);
      return;
    }
  }
  node.attributes.emplace_back(name, std::move(value));
}

void H5Tree::SetAttribute(const std::string& group, const std::string& name,
                          const std::string& value) {
  SetAttr(group, name, value);
}
void H5Tree::SetAttribute(const std::string& group, const std::string& name, const char* value) {
  SetAttr(group, name, std::string(value));
}
void H5Tree::SetAttribute(const std::string& group, const std::string& name, double value) {
  SetAttr(group, name, value);
}
void H5Tree::SetAttribute(const std::string& group, const std::string& name, long long value) {
  SetAttr(group, name, value);
}

void H5Tree::AddDataset(const std::string& path, Array array) {
  AddChild(&Group(SplitParent(path).first), path);
  datasets_[path] = std::move(array);
}

void H5Tree::AddArray(const std::string& path, std::vector<double> values, std::size_t rows,
                      std::size_t cols) {
  Array a;
  a.doubles = std::move(values);
  a.rows = rows;
  a.cols = cols;
  AddDataset(path, std::move(a));
}

void H5Tree::AddVector(const std::string& path, std::vector<double> values) {
  const std::size_t n = values.size();
  AddArray(path, std::move(values), n, 0);
}

void H5Tree::AddIntVector(const std::string& path, std::vector<long long> values) {
  Array a;
  a.rows = values.size();
  a.ints = std::move(values);
  a.is_int = true;
  AddDataset(path, std::move(a));
}

namespace {

Status WriteNode(hid_t loc, const std::string& path,
                 const std::map<std::string, H5Tree::Node>& groups,
                 const std::map<std::string, H5Tree::Array>& datasets) {
  const H5Tree::Node& node = groups.at(path);
  for (const auto& [name, value] : node.attributes) {
    const std::string field = (path.empty() ? "" : path + ":") + name;
    if (name.empty()) return Status::Error(StatusCode::kInvalidArgument, "empty attribute name");
    if (const auto* s = std::get_if<std::string>(&value)) {
      XCV_RETURN_IF_ERROR(h5::WriteStringAttribute(loc, name.c_str(), *s, field));
    } else if (const auto* d = std::get_if<double>(&value)) {
      XCV_RETURN_IF_ERROR(h5::WriteDoubleAttribute(loc, name.c_str(), *d, field));
    } else {
      XCV_RETURN_IF_ERROR(h5::WriteIntAttribute(loc, name.c_str(), std::get<long long>(value),
                                                H5T_STD_I64LE, field));
    }
  }
  for (const std::string& child : node.children) {
    const std::string name = SplitParent(child).second;
    if (name.empty()) {
      return Status::Error(StatusCode::kInvalidArgument, child + ": empty name in the path");
    }
    const bool is_group = groups.count(child) > 0;
    const auto ds = datasets.find(child);
    if (is_group && ds != datasets.end()) {
      return Status::Error(StatusCode::kInvalidArgument,
                           child + ": used both as a group and as a dataset");
    }
    if (is_group) {
      h5::H5Handle g;
      XCV_RETURN_IF_ERROR(h5::CreateGroup(loc, name, true, child, &g));
      XCV_RETURN_IF_ERROR(WriteNode(g.get(), child, groups, datasets));
      continue;
    }
    const H5Tree::Array& a = ds->second;
    const std::size_t expected = a.cols == 0 ? a.rows : a.rows * a.cols;
    const std::size_t have = a.is_int ? a.ints.size() : a.doubles.size();
    if (have != expected || a.rows == 0) {
      return Status::Error(StatusCode::kInvalidArgument,
                           child + ": " + std::to_string(have) + " values for shape [" +
                               std::to_string(a.rows) + "," + std::to_string(a.cols) + "]");
    }
    const int rank = a.cols == 0 ? 1 : 2;
    if (a.is_int) {
      XCV_RETURN_IF_ERROR(h5::WriteArray(loc, name.c_str(), H5T_STD_I64LE, H5T_NATIVE_LLONG,
                                         a.ints.data(), rank, a.rows, a.cols, child));
    } else {
      XCV_RETURN_IF_ERROR(h5::WriteArray(loc, name.c_str(), H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE,
                                         a.doubles.data(), rank, a.rows, a.cols, child));
    }
  }
  return Status::Ok();
}

}  // namespace

Status H5Tree::Write(const std::string& path) const {
  return h5::WriteFileAtomically(
      path, [this](hid_t f) { return WriteNode(f, "", groups_, datasets_); },
      /*track_root_order=*/true);
}

Status H5Tree::Image(const std::string& path, std::string* image) const {
  return h5::WriteFileImage(
      path, [this](hid_t f) { return WriteNode(f, "", groups_, datasets_); },
      /*track_root_order=*/true, image);
}

}  // namespace xcv::offline
