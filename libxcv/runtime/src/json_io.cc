#include "xcv/json_io.h"

#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>

#include <unistd.h>

namespace xcv {

Status ReadTextFile(const std::string& path, std::string* out) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return Status::Error(StatusCode::kNotFound, path + ": cannot open file for reading");
  std::ostringstream ss;
  ss << in.rdbuf();
  if (in.bad()) return Status::Error(StatusCode::kIoError, path + ": read failed");
  *out = ss.str();
  return Status::Ok();
}

Status WriteFileAtomic(const std::string& path, const std::string& content) {
  const std::string tmp = path + ".tmp." + std::to_string(static_cast<long long>(::getpid()));
  std::FILE* f = std::fopen(tmp.c_str(), "wb");
  if (f == nullptr) return Status::Error(StatusCode::kIoError, tmp + ": cannot open for writing");
  const std::size_t written = std::fwrite(content.data(), 1, content.size(), f);
  const bool flushed = std::fflush(f) == 0 && ::fsync(::fileno(f)) == 0;
  const bool closed = std::fclose(f) == 0;
  if (written != content.size() || !flushed || !closed) {
    std::remove(tmp.c_str());
    return Status::Error(StatusCode::kIoError, tmp + ": write failed");
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    std::remove(tmp.c_str());
    return Status::Error(StatusCode::kIoError, path + ": cannot rename temporary file into place");
  }
  return Status::Ok();
}

Status ParseJson(const std::string& text, const std::string& source, Json* out) {
  *out = Json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (out->is_discarded()) {
    return Status::Error(StatusCode::kParseError,
                         source + ": not valid JSON (truncated or malformed)");
  }
  return Status::Ok();
}

std::string DumpJson(const Json& value, int indent) {
  return value.dump(indent, ' ', false, Json::error_handler_t::replace);
}

std::string FieldPath(const std::string& path, const std::string& key) {
  return path.empty() ? key : path + "." + key;
}

namespace {

Status Member(const Json& obj, const std::string& path, const char* key, const Json** out) {
  if (!obj.is_object()) {
    return Status::Error(StatusCode::kInvalidArgument,
                         (path.empty() ? std::string("root") : path) + ": expected an object");
  }
  const auto it = obj.find(key);
  if (it == obj.end()) {
    return Status::Error(StatusCode::kNotFound, FieldPath(path, key) + ": missing");
  }
  *out = &*it;
  return Status::Ok();
}

Status Finite(double v, const std::string& where) {
  if (!std::isfinite(v)) {
    return Status::Error(StatusCode::kInvalidArgument, where + ": not a finite number");
  }
  return Status::Ok();
}

}  // namespace

Status GetObject(const Json& obj, const std::string& path, const char* key, const Json** out) {
  XCV_RETURN_IF_ERROR(Member(obj, path, key, out));
  if (!(*out)->is_object()) {
    return Status::Error(StatusCode::kInvalidArgument,
                         FieldPath(path, key) + ": expected an object");
  }
  return Status::Ok();
}

Status GetArray(const Json& obj, const std::string& path, const char* key, const Json** out) {
  XCV_RETURN_IF_ERROR(Member(obj, path, key, out));
  if (!(*out)->is_array()) {
    return Status::Error(StatusCode::kInvalidArgument,
                         FieldPath(path, key) + ": expected an array");
  }
  return Status::Ok();
}

Status GetNumber(const Json& obj, const std::string& path, const char* key, double* out) {
  const Json* v = nullptr;
  XCV_RETURN_IF_ERROR(Member(obj, path, key, &v));
  if (!v->is_number()) {
    return Status::Error(StatusCode::kInvalidArgument,
                         FieldPath(path, key) + ": expected a number");
  }
  *out = v->get<double>();
  return Finite(*out, FieldPath(path, key));
}

Status GetOptionalNumber(const Json& obj, const std::string& path, const char* key, double* out) {
  if (!obj.is_object() || !obj.contains(key)) return Status::Ok();
  return GetNumber(obj, path, key, out);
}

Status GetInt(const Json& obj, const std::string& path, const char* key, long long* out) {
  const Json* v = nullptr;
  XCV_RETURN_IF_ERROR(Member(obj, path, key, &v));
  if (!v->is_number_integer()) {
    return Status::Error(StatusCode::kInvalidArgument,
                         FieldPath(path, key) + ": expected an integer");
  }
  *out = v->get<long long>();
  return Status::Ok();
}

Status GetString(const Json& obj, const std::string& path, const char* key, std::string* out) {
  const Json* v = nullptr;
  XCV_RETURN_IF_ERROR(Member(obj, path, key, &v));
  if (!v->is_string()) {
    return Status::Error(StatusCode::kInvalidArgument,
                         FieldPath(path, key) + ": expected a string");
  }
  *out = v->get<std::string>();
  return Status::Ok();
}

Status GetBool(const Json& obj, const std::string& path, const char* key, bool* out) {
  const Json* v = nullptr;
  XCV_RETURN_IF_ERROR(Member(obj, path, key, &v));
  if (!v->is_boolean()) {
    return Status::Error(StatusCode::kInvalidArgument,
                         FieldPath(path, key) + ": expected true or false");
  }
  *out = v->get<bool>();
  return Status::Ok();
}

Status ReadNumbers(const Json& value, const std::string& path, std::size_t n, double* out) {
  if (!value.is_array() || value.size() != n) {
    return Status::Error(StatusCode::kInvalidArgument,
                         path + ": expected an array of " + std::to_string(n) + " numbers");
  }
  for (std::size_t i = 0; i < n; ++i) {
    const std::string where = path + "[" + std::to_string(i) + "]";
    if (!value[i].is_number()) {
      return Status::Error(StatusCode::kInvalidArgument, where + ": expected a number");
    }
    out[i] = value[i].get<double>();
    XCV_RETURN_IF_ERROR(Finite(out[i], where));
  }
  return Status::Ok();
}

Status GetNumbers(const Json& obj, const std::string& path, const char* key, std::size_t n,
                  double* out) {
  const Json* v = nullptr;
  XCV_RETURN_IF_ERROR(Member(obj, path, key, &v));
  return ReadNumbers(*v, FieldPath(path, key), n, out);
}

Status GetVec2(const Json& obj, const std::string& path, const char* key, Vec2* out) {
  return GetNumbers(obj, path, key, 2, out->data());
}

Status GetVec3(const Json& obj, const std::string& path, const char* key, Vec3* out) {
  return GetNumbers(obj, path, key, 3, out->data());
}

Status CheckFormatVersion(const Json& root, const char* format, long long version) {
  std::string found;
  XCV_RETURN_IF_ERROR(GetString(root, "", "format", &found));
  if (found != format) {
    return Status::Error(StatusCode::kUnsupported, "format: \"" + found + "\" is not " + format);
  }
  long long v = 0;
  XCV_RETURN_IF_ERROR(GetInt(root, "", "version", &v));
  if (v != version) {
    return Status::Error(StatusCode::kUnsupported, "version: " + std::to_string(v) +
                                                       " is not supported (this build reads " +
                                                       "version " + std::to_string(version) + ")");
  }
  return Status::Ok();
}

Status CheckKnownKeys(const Json& obj, const std::string& path,
                      std::initializer_list<const char*> allowed) {
  if (!obj.is_object()) return Status::Ok();
  for (auto it = obj.begin(); it != obj.end(); ++it) {
    bool known = false;
    for (const char* a : allowed) known = known || it.key() == a;
    if (!known) {
      return Status::Error(StatusCode::kInvalidArgument,
                           FieldPath(path, it.key()) + ": unknown field");
    }
  }
  return Status::Ok();
}

}  // namespace xcv
