// Typed JSON access with field-path messages, Status, and atomic file output.
#include "xcv/json_io.h"

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <string>
#include <thread>

#include <dlfcn.h>
#include <fcntl.h>
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

// Fault injection for the atomic writers: rename() onto g_fail_rename_to fails (EPERM, as an
// immutable file's would); every other rename is libc's. The writers' std::rename resolves to
// this definition in the test executable.
namespace {
std::string g_fail_rename_to, g_fail_rename_from;  // NOLINT: test-only globals
}  // namespace
extern "C" int rename(const char* from, const char* to) noexcept {
  if ((!g_fail_rename_to.empty() && g_fail_rename_to == to) ||
      (!g_fail_rename_from.empty() && g_fail_rename_from == from)) {
    errno = EPERM;
    return -1;
  }
  using Fn = int (*)(const char*, const char*);
  static const Fn real = reinterpret_cast<Fn>(::dlsym(RTLD_NEXT, "rename"));
  return real(from, to);
}

namespace xcv {
namespace {

namespace fs = std::filesystem;

Json Parse(const std::string& text) {
  Json j;
  EXPECT_TRUE(ParseJson(text, "inline", &j).ok()) << text;
  return j;
}

TEST(JsonIo, TypedAccessNamesTheField) {
  const Json j = Parse(R"({"boom": {"length": 6.45, "name": "b", "count": 2, "p": [1, 2],
                           "bad": "x", "flag": true}})");
  const Json* boom = nullptr;
  ASSERT_TRUE(GetObject(j, "", "boom", &boom).ok());
  double v = 0;
  EXPECT_TRUE(GetNumber(*boom, "boom", "length", &v).ok());
  EXPECT_EQ(v, 6.45);
  Status st = GetNumber(*boom, "boom", "width", &v);
  EXPECT_EQ(st.code(), StatusCode::kNotFound);
  EXPECT_EQ(st.message(), "boom.width: missing");
  st = GetNumber(*boom, "boom", "bad", &v);
  EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(st.message(), "boom.bad: expected a number");
  long long n = 0;
  EXPECT_TRUE(GetInt(*boom, "boom", "count", &n).ok());
  EXPECT_EQ(n, 2);
  EXPECT_FALSE(GetInt(*boom, "boom", "length", &n).ok());
  Vec2 p;
  EXPECT_TRUE(GetVec2(*boom, "boom", "p", &p).ok());
  EXPECT_EQ(p, Vec2(1, 2));
  Vec3 q;
  st = GetVec3(*boom, "boom", "p", &q);
  EXPECT_EQ(st.message(), "boom.p: expected an array of 3 numbers");
  bool flag = false;
  EXPECT_TRUE(GetBool(*boom, "boom", "flag", &flag).ok());
  EXPECT_TRUE(flag);
  std::string s;
  EXPECT_TRUE(GetString(*boom, "boom", "name", &s).ok());
  EXPECT_EQ(GetObject(*boom, "boom", "name", &boom).message(), "boom.name: expected an object");
}

TEST(JsonIo, OptionalNumbersKeepTheValueWhenAbsent) {
  const Json j = Parse(R"({"lead": 0.25, "bad": "x"})");
  double v = 7.0;
  EXPECT_TRUE(GetOptionalNumber(j, "planner", "missing", &v).ok());
  EXPECT_EQ(v, 7.0);
  EXPECT_TRUE(GetOptionalNumber(j, "planner", "lead", &v).ok());
  EXPECT_EQ(v, 0.25);
  const Status st = GetOptionalNumber(j, "planner", "bad", &v);
  EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(st.message(), "planner.bad: expected a number");
  EXPECT_EQ(v, 0.25);
}

TEST(JsonIo, ArrayElementsAreNamed) {
  const Json j = Parse(R"({"w": [[1, 2], [3, null]]})");
  double row[2];
  const Status st = ReadNumbers(j["w"][1], "w[1]", 2, row);
  EXPECT_EQ(st.message(), "w[1][1]: expected a number");
}

TEST(JsonIo, NonFiniteNumbersAreRejected) {
  Json j = Json::object();
  j["x"] = std::numeric_limits<double>::infinity();  // only possible in memory, not in text
  double v = 0;
  EXPECT_EQ(GetNumber(j, "a", "x", &v).message(), "a.x: not a finite number");
}

TEST(JsonIo, UnknownKeysAreRejected) {
  const Json j = Parse(R"({"length": 1, "lenght": 2})");
  const Status st = CheckKnownKeys(j, "arm", {"length"});
  EXPECT_EQ(st.message(), "arm.lenght: unknown field");
  EXPECT_TRUE(CheckKnownKeys(j, "arm", {"length", "lenght"}).ok());
}

TEST(JsonIo, TruncatedTextIsAParseError) {
  Json j;
  const Status st = ParseJson(R"({"a": [1, 2)", "model.json", &j);
  EXPECT_EQ(st.code(), StatusCode::kParseError);
  EXPECT_NE(st.message().find("model.json"), std::string::npos);
  EXPECT_NE(st.message().find("unexpected end of input"), std::string::npos) << st.message();
}

// A text that is not JSON says where (all of them said "truncated or malformed", NaN,
// Infinity and 1e999 in a valid file too): the line and column of the offending character,
// counted by hand below.
TEST(JsonIo, ParseErrorsSayWhere) {
  const struct {
    const char* text;
    const char* where;
  } cases[] = {
      {"{\n  \"a\": 1,\n  \"b\": NaN\n}", "line 3, column 8"},
      {"{\"a\": [1, Infinity]}", "line 1, column 11"},
      {"{\"a\": 1e999}", "number overflow parsing '1e999'"},
      {"{\"a\": 1,, \"b\": 2}", "line 1, column 9"},
  };
  for (const auto& c : cases) {
    Json j;
    const Status st = ParseJson(c.text, "m.json", &j);
    EXPECT_EQ(st.code(), StatusCode::kParseError) << c.text;
    EXPECT_EQ(st.message().rfind("m.json: not valid JSON: ", 0), 0u) << st.message();
    EXPECT_NE(st.message().find(c.where), std::string::npos) << st.message();
  }
}

// Bytes that are not printable ASCII (a damaged or binary file) are shown as \xNN in the
// message, not written raw to the user's terminal.
TEST(JsonIo, ParseErrorsShowUnprintableBytesEscaped) {
  Json j;
  const Status st = ParseJson("{\"a\": \"b\xfe\xff\"}", "m.json", &j);
  ASSERT_EQ(st.code(), StatusCode::kParseError);
  for (const char c : st.message()) {
    EXPECT_TRUE(c >= 0x20 && c < 0x7f) << static_cast<int>(static_cast<unsigned char>(c));
  }
  EXPECT_NE(st.message().find("'\"b\\xfe"), std::string::npos) << st.message();
}

TEST(JsonIo, StatusFormatting) {
  const Status st = Status::Error(StatusCode::kCorrupt, "digest mismatch").WithContext("m.json");
  EXPECT_EQ(st.ToString(), "corrupt: m.json: digest mismatch");
  EXPECT_EQ(Status::Ok().WithContext("x").ToString(), "ok");
}

TEST(JsonIo, AtomicWriteReplacesWholeFileAndLeavesNoTemporary) {
  const fs::path dir = fs::temp_directory_path() / ("xcv_json_io_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const std::string path = (dir / "out.json").string();
  ASSERT_TRUE(WriteFileAtomic(path, "first").ok());
  ASSERT_TRUE(WriteFileAtomic(path, "second, longer").ok());
  std::string text;
  ASSERT_TRUE(ReadTextFile(path, &text).ok());
  EXPECT_EQ(text, "second, longer");
  int files = 0;
  for (const auto& e : fs::directory_iterator(dir)) {
    (void)e;
    ++files;
  }
  EXPECT_EQ(files, 1);
  // A write that cannot happen fails with the path and creates nothing.
  const Status st = WriteFileAtomic((dir / "missing" / "x.json").string(), "data");
  EXPECT_EQ(st.code(), StatusCode::kIoError);
  EXPECT_NE(st.message().find("missing"), std::string::npos);
  EXPECT_FALSE(fs::exists(dir / "missing"));
  fs::remove_all(dir);
}

// Files that belong together (xcv-export's model and header) are replaced together: when the
// second cannot be written the first keeps its old content (written one after the other, the
// model was new and the header old) and no temporary remains.
TEST(JsonIo, FilesWrittenTogetherAreReplacedTogetherOrNotAtAll) {
  const fs::path dir =
      fs::temp_directory_path() / ("xcv_json_io_pair_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const std::string model = (dir / "m.json").string(), header = (dir / "m.h").string();
  ASSERT_TRUE(WriteFilesAtomic({{model, "model 1"}, {header, "header 1"}}).ok());
  const std::string unwritable = (dir / "missing" / "m.h").string();
  const Status st = WriteFilesAtomic({{model, "model 2"}, {unwritable, "header 2"}});
  EXPECT_EQ(st.code(), StatusCode::kIoError);
  EXPECT_NE(st.message().find("missing"), std::string::npos) << st.message();
  std::string text;
  ASSERT_TRUE(ReadTextFile(model, &text).ok());
  EXPECT_EQ(text, "model 1");
  ASSERT_TRUE(WriteFilesAtomic({{model, "model 3"}, {header, "header 3"}}).ok());
  ASSERT_TRUE(ReadTextFile(header, &text).ok());
  EXPECT_EQ(text, "header 3");
  ASSERT_TRUE(ReadTextFile(model, &text).ok());
  EXPECT_EQ(text, "model 3");
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(dir)) names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  EXPECT_EQ(names, (std::vector<std::string>{"m.h", "m.json"}));
  fs::remove_all(dir);
}

// A rename that fails after others succeeded puts those back: the set stays the old one, a
// file that was new is gone, no temporary or second name is left (xcv-train replaced the
// report and the training set, then said "nothing written" when the model's rename failed).
TEST(JsonIo, AFailedRenamePutsTheEarlierFilesBack) {
  const fs::path dir =
      fs::temp_directory_path() / ("xcv_json_io_rollback_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  const std::string a = (dir / "a.json").string(), b = (dir / "b.h5").string(),
                    c = (dir / "c.json").string();
  ASSERT_TRUE(WriteFilesAtomic({{a, "a 1"}, {c, "c 1"}}).ok());
  const auto text = [](const std::string& path) {
    std::string t;
    return ReadTextFile(path, &t).ok() ? t : std::string("<none>");
  };
  const auto names = [&dir] {
    std::vector<std::string> n;
    for (const auto& e : fs::directory_iterator(dir)) n.push_back(e.path().filename().string());
    std::sort(n.begin(), n.end());
    return n;
  };
  g_fail_rename_to = c;  // the last of three: a replaced and b created before it fails
  Status st = WriteFilesAtomic({{a, "a 2"}, {b, "b 2"}, {c, "c 2"}});
  EXPECT_EQ(st.code(), StatusCode::kIoError);
  EXPECT_EQ(st.message(), c + ": cannot rename temporary file into place (the outputs renamed "
                              "before it were put back as they were)");
  EXPECT_EQ(text(a), "a 1");
  EXPECT_EQ(text(c), "c 1");
  EXPECT_EQ(names(), (std::vector<std::string>{"a.json", "c.json"}));
  g_fail_rename_to = a;  // the first: nothing to put back
  st = WriteFilesAtomic({{a, "a 3"}, {c, "c 3"}});
  EXPECT_EQ(st.message(), a + ": cannot rename temporary file into place");
  EXPECT_EQ(text(c), "c 1");
  g_fail_rename_to.clear();
  ASSERT_TRUE(WriteFilesAtomic({{a, "a 4"}, {b, "b 4"}, {c, "c 4"}}).ok());
  EXPECT_EQ(text(a) + text(b) + text(c), "a 4b 4c 4");
  EXPECT_EQ(names(), (std::vector<std::string>{"a.json", "b.h5", "c.json"}));
  // Putting a back fails too: it is named, and its previous content kept under its second
  // name (not removed with the others).
  g_fail_rename_to = c;
  g_fail_rename_from = BackupFileName(a);
  st = WriteFilesAtomic({{a, "a 5"}, {c, "c 5"}});
  g_fail_rename_to.clear();
  g_fail_rename_from.clear();
  EXPECT_EQ(st.message(), c + ": cannot rename temporary file into place; " + kFilesNotPutBack +
                              ": " + a + " (the previous one is " + BackupFileName(a) + ")");
  EXPECT_EQ(text(a), "a 5");
  EXPECT_EQ(text(BackupFileName(a)), "a 4");
  EXPECT_EQ(text(c), "c 4");
  fs::remove(BackupFileName(a));
  // A symbolic link (here dangling) is put back as the link it was, not removed.
  const std::string link = (dir / "link.json").string();
  fs::create_symlink("nowhere.json", link);
  g_fail_rename_to = c;
  st = WriteFilesAtomic({{link, "l 6"}, {c, "c 6"}});
  g_fail_rename_to.clear();
  EXPECT_EQ(st.code(), StatusCode::kIoError);
  EXPECT_TRUE(fs::is_symlink(link));
  EXPECT_EQ(fs::read_symlink(link), "nowhere.json");
  EXPECT_EQ(names(), (std::vector<std::string>{"a.json", "b.h5", "c.json", "link.json"}));
  // Outputs that are one file are refused before anything is written: X and X.old (X's
  // second name is X.old's temporary), and two spellings of an existing file.
  for (const std::vector<FileContent>& twice :
       {std::vector<FileContent>{{a, "x"}, {a + ".old", "y"}},
        std::vector<FileContent>{{a, "x"}, {(dir / "." / "a.json").string(), "y"}}}) {
    st = WriteFilesAtomic(twice);
    EXPECT_EQ(st.code(), StatusCode::kInvalidArgument) << twice[1].first;
    EXPECT_NE(st.message().find("written twice in one run"), std::string::npos) << st.message();
    EXPECT_EQ(text(a), "a 5");
  }
  EXPECT_EQ(names(), (std::vector<std::string>{"a.json", "b.h5", "c.json", "link.json"}));
  fs::remove_all(dir);
}

TEST(JsonIo, MissingFileIsNamed) {
  std::string text;
  const Status st = ReadTextFile("/nonexistent/machine.json", &text);
  EXPECT_EQ(st.code(), StatusCode::kNotFound);
  EXPECT_NE(st.message().find("/nonexistent/machine.json"), std::string::npos);
}

// A fresh directory for one test, removed at the end.
class TempDir {
 public:
  explicit TempDir(const std::string& name)
      : path_(fs::temp_directory_path() / (name + "_" + std::to_string(::getpid()))) {
    fs::remove_all(path_);
    fs::create_directories(path_);
  }
  ~TempDir() { fs::remove_all(path_); }
  std::string operator/(const std::string& file) const { return (path_ / file).string(); }
  std::string str() const { return path_.string(); }

 private:
  fs::path path_;
};

TEST(JsonIo, ReadTextFileRefusesDirectoriesAndDevices) {
  const TempDir dir("xcv_json_io_dir");
  std::string text = "unchanged";
  Status st = ReadTextFile(dir.str(), &text);
  EXPECT_EQ(st.code(), StatusCode::kIoError);
  EXPECT_EQ(st.message(), dir.str() + ": is a directory");
  // /dev/null reads as empty and /dev/zero without end: neither is a file of JSON.
  st = ReadTextFile("/dev/null", &text);
  EXPECT_EQ(st.code(), StatusCode::kIoError);
  EXPECT_EQ(st.message(), "/dev/null: not a regular file");
  EXPECT_EQ(text, "unchanged");
}

TEST(JsonIo, ReadTextFileRefusesAFifoWithoutWaitingForAWriter) {
  const TempDir dir("xcv_json_io_fifo");
  const std::string fifo = dir / "model.json";
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  std::atomic<bool> done{false};
  Status st;
  std::thread reader([&] {
    std::string text;
    st = ReadTextFile(fifo, &text);
    done = true;
  });
  for (int i = 0; i < 500 && !done; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  const bool returned = done;
  if (!returned) {  // blocked in open(): a writer releases it, so that the test can end
    const int w = ::open(fifo.c_str(), O_WRONLY | O_NONBLOCK);
    if (w >= 0) ::close(w);
  }
  reader.join();
  EXPECT_TRUE(returned) << "ReadTextFile blocked on a FIFO";
  EXPECT_EQ(st.code(), StatusCode::kIoError);
  EXPECT_EQ(st.message(), fifo + ": not a regular file");
}

TEST(JsonIo, ReadTextFileRefusesFilesAboveTheCap) {
  // Well above the largest shipped model.
  const auto shipped = fs::file_size(std::string(XCV_SOURCE_DIR) + "/models/dx380lc.json");
  EXPECT_GT(kMaxTextFileBytes, 100 * shipped);
  EXPECT_EQ(kMaxTextFileBytes, std::size_t{64} << 20);
  const TempDir dir("xcv_json_io_cap");
  const std::string big = dir / "big.json";
  std::FILE* f = std::fopen(big.c_str(), "wb");
  ASSERT_NE(f, nullptr);
  std::fclose(f);
  fs::resize_file(big, kMaxTextFileBytes + 1);  // sparse: costs no disk
  std::string text;
  Status st = ReadTextFile(big, &text);
  EXPECT_EQ(st.code(), StatusCode::kIoError);
  EXPECT_EQ(st.message(), big + ": 67108865 bytes, larger than the limit of 64 MiB");
  EXPECT_TRUE(text.empty());
  // The limit is inclusive, and a caller may set another one.
  const std::string small = dir / "small.json";
  ASSERT_TRUE(WriteFileAtomic(small, "0123456789a").ok());
  st = ReadTextFile(small, &text, 10);
  EXPECT_EQ(st.message(), small + ": 11 bytes, larger than the limit of 10 bytes");
  ASSERT_TRUE(ReadTextFile(small, &text, 11).ok());
  EXPECT_EQ(text, "0123456789a");
}

TEST(JsonIo, DuplicateKeysAreRefusedByPath) {
  const struct {
    const char* text;
    const char* message;
  } cases[] = {
      {R"({"x": 1, "x": 2})", "m.json: x: duplicate key"},
      {R"({"a": {"b": 1, "c": 2, "b": 1}})", "m.json: a.b: duplicate key"},
      {R"({"v": [{"x": 1}, {"y": 1, "y": 2}]})", "m.json: v[1].y: duplicate key"},
      {R"({"w": [1, [2, {"k": 1}], [{"k": 1, "k": 1}]]})", "m.json: w[2][0].k: duplicate key"},
      {R"([{"x": 1}, {"p": {"q": [0, {"r": 1, "r": 1}]}}])", "m.json: [1].p.q[1].r: duplicate key"},
  };
  for (const auto& c : cases) {
    Json j;
    const Status st = ParseJson(c.text, "m.json", &j);
    EXPECT_EQ(st.code(), StatusCode::kParseError) << c.text;
    EXPECT_EQ(st.message(), c.message) << c.text;
  }
  // The same key in different objects is no duplicate.
  const Json j = Parse(R"({"a": {"x": 1}, "b": {"x": 2, "a": [{"x": 3}, {"x": 4}]}, "x": 5})");
  EXPECT_EQ(j["b"]["a"][1]["x"], 4);
}

// Nesting beyond kMaxJsonDepth is refused: 20,000 nested arrays (40 kB) took 0.8 GB and 2.6 s
// to parse before, 100,000 more than 20 s, and dumping such a value recursed once per level.
TEST(JsonIo, DeepNestingIsRefused) {
  const auto nested = [](int depth, const char* open, const char* inner, const char* close) {
    std::string s;
    for (int i = 0; i < depth; ++i) s += open;
    s += inner;
    for (int i = 0; i < depth; ++i) s += close;
    return s;
  };
  Json j;
  ASSERT_TRUE(ParseJson(nested(kMaxJsonDepth, "[", "1", "]"), "m.json", &j).ok());
  EXPECT_EQ(DumpJson(j).size(), 2u * kMaxJsonDepth + 1);
  ASSERT_TRUE(ParseJson(nested(kMaxJsonDepth, "{\"a\":", "1", "}"), "m.json", &j).ok());
  const std::string message =
      "m.json: objects and arrays nested deeper than " + std::to_string(kMaxJsonDepth) + " levels";
  for (int depth : {kMaxJsonDepth + 1, 20000}) {
    for (const std::string& text :
         {nested(depth, "[", "1", "]"), nested(depth, "{\"a\":", "{}", "}"),
          "{\"ok\": 1, \"deep\": " + nested(depth, "[", "", "]") + ", \"x\": 1, \"x\": 2}"}) {
      const Status st = ParseJson(text, "m.json", &j);
      EXPECT_EQ(st.code(), StatusCode::kParseError) << depth;
      EXPECT_EQ(st.message(), message) << depth;
      EXPECT_TRUE(j.is_null());
    }
  }
}

}  // namespace
}  // namespace xcv
