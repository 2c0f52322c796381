#include "xcv/json_io.h"

#include <cmath>
#include <functional>
#include <set>
#include <utility>
#include <vector>

namespace xcv {

namespace {

// Follows the parser's events to name the first key that an object repeats (the parser itself
// keeps the last value silently): one frame per open object or array, up to kMaxJsonDepth of
// them (each frame holds its path, so a file of 20,000 nested arrays took 0.8 GB here, and
// dumping or walking such a value recurses once per level).
class DuplicateKeyFinder {
 public:
  bool operator()(int /*depth*/, Json::parse_event_t event, Json& parsed) {
    switch (event) {
      case Json::parse_event_t::object_start:
      case Json::parse_event_t::array_start: {
        if (beyond_ > 0 || frames_.size() == static_cast<std::size_t>(kMaxJsonDepth)) {
          ++beyond_;  // too deep: only its levels are counted
          too_deep_ = true;
          break;
        }
        Frame f;
        f.object = event == Json::parse_event_t::object_start;
        f.path = ElementPath();
        frames_.push_back(std::move(f));
        break;
      }
      case Json::parse_event_t::key: {
        if (beyond_ > 0) break;
        Frame& f = frames_.back();
        f.key = *parsed.get_ptr<const std::string*>();
        if (!f.keys.insert(f.key).second && !found_) {
          found_ = true;
          duplicate_ = FieldPath(f.path, f.key);
        }
        break;
      }
      case Json::parse_event_t::value:
        if (beyond_ == 0 && !frames_.empty() && !frames_.back().object) ++frames_.back().next;
        break;
      case Json::parse_event_t::object_end:
      case Json::parse_event_t::array_end:
        if (beyond_ > 0) {
          --beyond_;
        } else {
          frames_.pop_back();
        }
        break;
    }
    return true;
  }
  bool too_deep() const { return too_deep_; }
  bool found() const { return found_; }
  /// Path of the first repeated key.
  const std::string& duplicate() const { return duplicate_; }

 private:
  struct Frame {
    bool object = false;
    std::string path;
    std::set<std::string> keys;  // objects: the keys so far
    std::string key;             // objects: the last key
    std::size_t next = 0;        // arrays: index of the next element
  };
  // Path of the object or array that starts now, inside the innermost open one.
  std::string ElementPath() {
    if (frames_.empty()) return "";
    Frame& f = frames_.back();
    if (f.object) return FieldPath(f.path, f.key);
    return f.path + "[" + std::to_string(f.next++) + "]";
  }
  std::vector<Frame> frames_;
  std::size_t beyond_ = 0;  // objects and arrays open beyond kMaxJsonDepth (no frames)
  bool too_deep_ = false;
  bool found_ = false;
  std::string duplicate_;
};

}  // namespace

// Where a text that is not JSON goes wrong: the parser's own message ("parse error at line 3,
// column 12: syntax error while parsing value - invalid literal; last read: '"a": N'"), read
// by a SAX pass that keeps nothing (run only after the parse failed).
namespace {
class ErrorLocator : public nlohmann::json_sax<Json> {
 public:
  bool null() override { return true; }
  bool boolean(bool) override { return true; }
  bool number_integer(number_integer_t) override { return true; }
  bool number_unsigned(number_unsigned_t) override { return true; }
  bool number_float(number_float_t, const string_t&) override { return true; }
  bool string(string_t&) override { return true; }
  bool binary(binary_t&) override { return true; }
  bool start_object(std::size_t) override { return true; }
  bool key(string_t&) override { return true; }
  bool end_object() override { return true; }
  bool start_array(std::size_t) override { return true; }
  bool end_array() override { return true; }
  bool parse_error(std::size_t, const std::string&,
                   const nlohmann::detail::exception& ex) override {
    message_ = ex.what();
    const std::size_t tag = message_.find("] ");  // "[json.exception.parse_error.101] "
    if (message_.rfind("[json.exception.", 0) == 0 && tag != std::string::npos) {
      message_ = message_.substr(tag + 2);
    }
    return false;
  }
  const std::string& message() const { return message_; }

 private:
  std::string message_;
};
}  // namespace

Status ParseJson(const std::string& text, const std::string& source, Json* out) {
  DuplicateKeyFinder finder;
  *out = Json::parse(text, std::ref(finder), /*allow_exceptions=*/false);
  if (out->is_discarded()) {
    ErrorLocator locator;
    Json::sax_parse(text, &locator);
    std::string where = locator.message();
    if (where.empty()) where = "truncated or malformed";
    constexpr std::size_t kMaxMessage = 240;  // the last token read can be a whole long string
    if (where.size() > kMaxMessage) where = where.substr(0, kMaxMessage) + "...";
    // The last token read is quoted in the message: bytes outside printable ASCII (a damaged
    // file, a binary one) as \xNN, not raw on the user's terminal.
    std::string shown;
    for (const char c : where) {
      const auto b = static_cast<unsigned char>(c);
      if (b >= 0x20 && b < 0x7f) {
        shown += c;
      } else {
        static constexpr char kHex[] = "0123456789abcdef";
        shown += "\\x";
        shown += kHex[b >> 4];
        shown += kHex[b & 0xf];
      }
    }
    return Status::Error(StatusCode::kParseError, source + ": not valid JSON: " + shown);
  }
  if (finder.too_deep()) {
    *out = Json();
    return Status::Error(StatusCode::kParseError, source +
                                                      ": objects and arrays nested deeper than " +
                                                      std::to_string(kMaxJsonDepth) + " levels");
  }
  if (finder.found()) {
    *out = Json();
    return Status::Error(StatusCode::kParseError,
                         source + ": " + finder.duplicate() + ": duplicate key");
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

Status CheckFormat(const Json& root, const char* format) {
  if (!root.is_object()) return Status::Error(StatusCode::kParseError, "expected an object");
  if (!root.contains("format")) {
    return Status::Error(StatusCode::kUnsupported,
                         std::string("format: missing: not an ") + format + " file");
  }
  std::string found;
  XCV_RETURN_IF_ERROR(GetString(root, "", "format", &found));
  if (found != format) {
    return Status::Error(StatusCode::kUnsupported, "format: \"" + found + "\" is not " + format);
  }
  return Status::Ok();
}

Status CheckFormatVersion(const Json& root, const char* format, long long version) {
  XCV_RETURN_IF_ERROR(CheckFormat(root, format));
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
