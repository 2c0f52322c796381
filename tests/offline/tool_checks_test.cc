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
#include <sys/stat.h>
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

// An output path that exists and is not a regular file is refused by every writer before it
// writes: the rename replaced a FIFO, or a device behind a link ("--report /dev/null" as root
// replaced /dev/null), with a regular file. Regular files next to them are left as they were.
TEST_F(ToolChecksTest, OutputsThatAreNotRegularFilesAreRefused) {
  const std::string fifo = Path("fifo"), null_link = Path("null");
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  fs::create_symlink("/dev/null", null_link);
  std::ofstream(Path("report.json")) << "previous";
  for (const std::string& out : {fifo, null_link, Path("sub")}) {
    SCOPED_TRACE(out);
    const Status prepared = PrepareOutputFile(out);
    EXPECT_EQ(prepared.code(), StatusCode::kIoError);
    EXPECT_EQ(prepared.message().rfind(out + ": ", 0), 0u) << prepared.message();
    const Status single = WriteFileAtomic(out, "x");
    EXPECT_NE(single.message().find("not a regular file"), std::string::npos) << single.message();
    const Status both = WriteOutputFiles({{Path("report.json"), "new"}, {out, "x"}});
    EXPECT_EQ(both.code(), StatusCode::kIoError);
    H5Tree tree;
    tree.AddVector("d", {1.0});
    EXPECT_NE(tree.Write(out).message().find("not a regular file"), std::string::npos);
  }
  EXPECT_TRUE(fs::is_fifo(fifo));
  EXPECT_TRUE(fs::is_symlink(null_link));
  EXPECT_EQ(fs::read_symlink(null_link), "/dev/null");
  std::ifstream in(Path("report.json"));
  std::string text;
  in >> text;
  EXPECT_EQ(text, "previous");
  // A regular file behind a link is written (the link is replaced by the file, as before).
  std::ofstream(Path("target.json")) << "old";
  fs::create_symlink(Path("target.json"), Path("link.json"));
  EXPECT_TRUE(PrepareOutputFile(Path("link.json")).ok());
  for (const auto& e : fs::directory_iterator(dir_)) {
    EXPECT_EQ(e.path().string().find(".tmp."), std::string::npos) << e.path();
  }
}

// The directories PrepareOutputFile creates for an output are removed at exit if the run wrote
// nothing into them (a failed run left them standing), and kept with what it wrote. In child
// processes, since the removal runs at exit.
TEST_F(ToolChecksTest, DirectoriesOfAFailedRunAreRemovedAtExit) {
  for (const bool write : {false, true}) {
    SCOPED_TRACE(write);
    const std::string out = Path("made/deep/x.json");
    fs::remove_all(Path("made"));
    const pid_t child = ::fork();
    ASSERT_GE(child, 0);
    if (child == 0) {
      if (!PrepareOutputFile(out).ok()) ::_exit(4);
      if (!fs::is_directory(Path("made/deep"))) ::_exit(5);
      if (write && !WriteFileAtomic(out, "{}").ok()) ::_exit(6);
      std::exit(0);  // atexit handlers run
    }
    int status = 0;
    ASSERT_EQ(::waitpid(child, &status, 0), child);
    ASSERT_TRUE(WIFEXITED(status));
    ASSERT_EQ(WEXITSTATUS(status), 0);
    EXPECT_EQ(fs::exists(Path("made")), write);
    EXPECT_EQ(fs::exists(out), write);
  }
  // A directory that was there before is never removed, empty or not.
  const pid_t child = ::fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    if (!PrepareOutputFile(Path("sub/y.json")).ok()) ::_exit(4);
    std::exit(0);
  }
  int status = 0;
  ASSERT_EQ(::waitpid(child, &status, 0), child);
  EXPECT_TRUE(fs::is_directory(Path("sub")));
}

// A file name near the 255-byte limit is written: its temporary's name is cut to fit (the
// ".tmp.<pid>" suffix made it 'File name too long').
TEST_F(ToolChecksTest, AFileNameNearTheLimitIsWritten) {
  const std::string out = Path(std::string(250, 'a') + ".json");
  ASSERT_TRUE(PrepareOutputFile(out).ok());
  ASSERT_TRUE(WriteOutputFiles({{out, "model"}}).ok());
  EXPECT_TRUE(fs::exists(out));
  const std::string tmp = fs::path(TemporaryFileName(out)).filename().string();
  EXPECT_LE(tmp.size(), 255u);
  EXPECT_EQ(tmp.substr(tmp.size() - 5 - std::to_string(::getpid()).size(), 5), ".tmp.");
  H5Tree tree;
  tree.AddVector("d", {1.0});
  EXPECT_TRUE(tree.Write(Path(std::string(252, 'b') + ".h5")).ok());
  // Two long names alike in their first 246 bytes, written together: each gets its own content
  // (they shared one temporary: the second write went over the first, the first rename put it
  // at the first path).
  const std::string stem = Path(std::string(246, 'c'));
  ASSERT_NE(TemporaryFileName(stem + ".json"), TemporaryFileName(stem + ".h5"));
  ASSERT_TRUE(WriteOutputFiles({{stem + ".json", "report"}, {stem + ".h5", "traces"}}).ok());
  for (const auto& [file, text] : {std::pair{stem + ".json", "report"}, {stem + ".h5", "traces"}}) {
    std::ifstream in(file);
    std::string got;
    in >> got;
    EXPECT_EQ(got, text);
  }
  // A cut inside a UTF-8 character steps back to its start (the name stays valid UTF-8).
  const std::string accents = Path(std::string(1, 'd') + [] {
    std::string s;
    for (int i = 0; i < 126; ++i) s += "\xc3\xa9";  // e acute, 2 bytes each: 253 bytes
    return s;
  }());
  const std::string cut = fs::path(TemporaryFileName(accents)).filename().string();
  EXPECT_LE(cut.size(), 255u);
  const std::size_t tag = cut.find('.');
  ASSERT_NE(tag, std::string::npos);
  EXPECT_EQ(tag % 2, 1u);  // 'd' and whole 2-byte characters before the hash
  ASSERT_TRUE(WriteOutputFiles({{accents, "x"}}).ok());
  EXPECT_TRUE(fs::exists(accents));
  // One output given twice is refused before anything is written.
  EXPECT_EQ(WriteOutputFiles({{Path("twice.json"), "a"}, {Path("twice.json"), "b"}}).code(),
            StatusCode::kInvalidArgument);
  EXPECT_FALSE(fs::exists(Path("twice.json")));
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
    // A run whose write finished before the signal came (the waiting thread was not scheduled
    // while the temporaries existed: the machine busy with other tests) shows nothing: run
    // again, up to 8 times (the test failed on a loaded machine).
    pid_t child = -1;
    int status = 0;
    for (int attempt = 0; attempt < 8; ++attempt) {
      std::ofstream(out) << "previous";
      std::ofstream(Path("report.json")) << "previous";
      child = ::fork();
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
        // The tools' outputs written together (a report and traces): the temporaries of both.
        std::string image;
        if (!tree.Image(out, &image).ok()) ::_exit(4);
        (void)WriteOutputFiles({{Path("report.json"), std::string(64 << 20, 'r')}, {out, image}});
        std::this_thread::sleep_for(std::chrono::seconds(5));  // the signal comes before this ends
        ::_exit(3);  // the write finished before the signal: the test cannot tell
      }
      ASSERT_EQ(::waitpid(child, &status, 0), child);
      // Killed after the report's rename and before the traces' (a window of microseconds
      // that a loaded machine hits: session 21), the report is new: between two renames no
      // writer is atomic across files, and the run shows nothing about the temporaries.
      const bool renamed = WIFSIGNALED(status) && std::ifstream(Path("report.json")).get() == 'r';
      if (!(WIFEXITED(status) && WEXITSTATUS(status) == 3) && !renamed) break;
      for (const std::string& f : {out, Path("report.json")}) fs::remove(f);
    }
    ASSERT_TRUE(WIFSIGNALED(status)) << "child exited with " << WEXITSTATUS(status);
    EXPECT_EQ(WTERMSIG(status), sig);
    const std::string suffix = ".tmp." + std::to_string(static_cast<long long>(child));
    const std::string tmp = out + suffix, report_tmp = Path("report.json") + suffix;
    EXPECT_EQ(fs::exists(tmp) || fs::exists(report_tmp), !cleanup);
    for (const std::string& f : {out, Path("report.json")}) {
      std::ifstream in(f);
      std::string text;
      in >> text;
      EXPECT_EQ(text, "previous") << f;
    }
    fs::remove(tmp);
    fs::remove(report_tmp);
  }
}

}  // namespace
}  // namespace xcv::offline
