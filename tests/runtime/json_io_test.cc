// Typed JSON access with field-path messages, Status, and atomic file output.
#include "xcv/json_io.h"

#include <cstdio>
#include <filesystem>
#include <limits>
#include <string>

#include <gtest/gtest.h>
#include <unistd.h>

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

TEST(JsonIo, MissingFileIsNamed) {
  std::string text;
  const Status st = ReadTextFile("/nonexistent/machine.json", &text);
  EXPECT_EQ(st.code(), StatusCode::kNotFound);
  EXPECT_NE(st.message().find("/nonexistent/machine.json"), std::string::npos);
}

}  // namespace
}  // namespace xcv
