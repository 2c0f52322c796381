// The offline tools' up-front checks (xcv/offline/tool_checks.h): which paths name the same
// file (spellings, links, files that do not exist yet), the refusal of an output that names an
// input or another output, non-finite numbers, and the temporary file of an interrupted HDF5
// write (in a child process that is sent SIGINT while it writes). Each tool's use of them is tested
// with the tool's library function (export_test, train_test, identify_test, force_trace_test) and
// on the command line (tests/tools).
#include "xcv/offline/tool_checks.h"

#include <atomic>
#include <chrono>
#include <cmath>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>
#include <thread>

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include "xcv/offline/h5_tree.h"

#include "support/temp_dir.h"

namespace xcv::offline {
namespace {

namespace fs = std::filesystem;

class ToolChecksTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::path(testing::TestTempDir("tool_checks_test")) /
           ::testing::UnitTest::GetInstance()->current_test_info()->name();
    fs::remove_all(dir_);
    fs::create_directories(dir_ / "sub");
    std::ofstream(Path("model.json")) << "{}";
    std::ofstream(Path("other.json")) << "{}";
  }
  std::string Path(const std::string& name) const { return (dir_ / name).string(); }

  fs::path dir_;
};

TEST_F(ToolChecksTest, SamePathSeesThroughSpellingsAndLinks) {
  const std::string model = Path("model.json");
  EXPECT_TRUE(SamePath(model, model));
  EXPECT_TRUE(SamePath(model, Path("sub/../model.json")));
  EXPECT_TRUE(SamePath(model, Path("./model.json")));
  fs::create_hard_link(model, Path("hard.json"));
  EXPECT_TRUE(SamePath(model, Path("hard.json")));
  fs::create_symlink(model, Path("soft.json"));
  EXPECT_TRUE(SamePath(Path("soft.json"), model));
  fs::create_directory_symlink(dir_ / "sub", dir_ / "sublink");
  // Files that do not exist yet: the same once the directories are resolved.
  EXPECT_TRUE(SamePath(Path("sub/new.json"), Path("sublink/new.json")));
  EXPECT_TRUE(SamePath(Path("new.json"), Path("sub/../new.json")));
  // Different files, existing or not, and the empty path.
  EXPECT_FALSE(SamePath(model, Path("other.json")));
  EXPECT_FALSE(SamePath(model, Path("sub/model.json")));
  EXPECT_FALSE(SamePath(Path("a.json"), Path("b.json")));
  EXPECT_FALSE(SamePath("", ""));
  EXPECT_FALSE(SamePath(model, ""));
}

TEST_F(ToolChecksTest, AnOutputThatNamesAnInputOrAnotherOutputIsRefusedByOption) {
  const std::string model = Path("model.json"), report = Path("report.json");
  const std::vector<ToolFile> inputs = {{"--model", model}, {"--machine", ""}};
  EXPECT_TRUE(CheckOutputPaths(inputs, {{"-o", report}, {"--traces", Path("t.h5")}}).ok());
  EXPECT_TRUE(CheckOutputPaths(inputs, {{"-o", report}, {"--traces", ""}}).ok());

  Status st = CheckOutputPaths(inputs, {{"-o", report}, {"--traces", Path("sub/../model.json")}});
  EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(st.message(), "--traces: " + Path("sub/../model.json") + " is an input (--model)");

  st = CheckOutputPaths(inputs, {{"-o", report}, {"--traces", Path("sub/../report.json")}});
  EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(st.message(), "--traces: " + Path("sub/../report.json") + " is the same file as -o");
  EXPECT_TRUE(fs::exists(model));
  EXPECT_FALSE(fs::exists(report)) << "a check writes nothing";
}

TEST(ToolChecks, NonFiniteNumbersNameTheOption) {
  EXPECT_TRUE(CheckFiniteOption("--phi-start", -100.0).ok());
  for (const double bad : {std::nan(""), std::numeric_limits<double>::infinity(),
                           -std::numeric_limits<double>::infinity()}) {
    const Status st = CheckFiniteOption("--phi-start", bad);
    EXPECT_EQ(st.code(), StatusCode::kInvalidArgument) << bad;
    EXPECT_EQ(st.message().rfind("--phi-start: ", 0), 0u) << st.message();
    EXPECT_NE(st.message().find("not a finite number"), std::string::npos) << st.message();
  }
}

// A child process writes a large HDF5 tree (tens of MB: the temporary file exists for tens of
// milliseconds) while a thread of it waits for "<out>.tmp.<pid>" to appear and then sends the
// process SIGINT. With RemoveTemporaryFilesOnSignal the child dies of SIGINT and leaves neither
// the output nor the temporary file; without it (the control) the temporary file stays. An
// earlier output at the same path is untouched either way. SIGPIPE too: a tool whose output is
// piped into `head` dies of it at its next progress line.
TEST_F(ToolChecksTest, AnInterruptedHdf5WriteLeavesNoTemporaryFile) {
  const std::string out = Path("big.h5");
  for (const auto& [sig, cleanup] :
       {std::pair{SIGINT, true}, std::pair{SIGINT, false}, std::pair{SIGPIPE, true}}) {
    SCOPED_TRACE(::testing::Message() << "signal " << sig << ", cleanup " << cleanup);
    std::ofstream(out) << "previous";
    const pid_t child = ::fork();
    ASSERT_GE(child, 0);
    if (child == 0) {
      if (cleanup) RemoveTemporaryFilesOnSignal();
      H5Tree tree;
      for (int i = 0; i < 8; ++i) {
        tree.AddVector("d" + std::to_string(i), std::vector<double>(1 << 20, 1.0 + i));
      }
      const std::string tmp = out + ".tmp." + std::to_string(static_cast<long long>(::getpid()));
      std::thread interrupt([&tmp, sig = sig] {
        const auto give_up = std::chrono::steady_clock::now() + std::chrono::seconds(20);
        while (!fs::exists(tmp) && std::chrono::steady_clock::now() < give_up) {
          std::this_thread::yield();
        }
        ::kill(::getpid(), sig);
      });
      interrupt.detach();
      (void)tree.Write(out);
      std::this_thread::sleep_for(std::chrono::seconds(5));  // the signal comes before this ends
      ::_exit(3);  // the write finished before the signal: the test cannot tell
    }
    int status = 0;
    ASSERT_EQ(::waitpid(child, &status, 0), child);
    ASSERT_TRUE(WIFSIGNALED(status)) << "child exited with " << WEXITSTATUS(status);
    EXPECT_EQ(WTERMSIG(status), sig);
    const std::string tmp = out + ".tmp." + std::to_string(static_cast<long long>(child));
    EXPECT_EQ(fs::exists(tmp), !cleanup);
    std::ifstream in(out);
    std::string text;
    in >> text;
    EXPECT_EQ(text, "previous");
    fs::remove(tmp);
  }
}

}  // namespace
}  // namespace xcv::offline
