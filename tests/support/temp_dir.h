// A temporary directory for one test binary ("<tmp>/xcv_<name>_<pid>"), created on first use
// and removed when the binary ends.
#pragma once

#include <filesystem>
#include <string>
#include <system_error>

#include <gtest/gtest.h>
#include <unistd.h>

namespace xcv::testing {

inline std::string TestTempDir(const std::string& name) {
  static const std::string dir = [&name] {
    namespace fs = std::filesystem;
    const fs::path p =
        fs::temp_directory_path() / ("xcv_" + name + "_" + std::to_string(::getpid()));
    fs::create_directories(p);
    class Cleanup : public ::testing::Environment {
     public:
      explicit Cleanup(fs::path path) : path_(std::move(path)) {}
      void TearDown() override {
        std::error_code ec;
        fs::remove_all(path_, ec);
      }

     private:
      fs::path path_;
    };
    ::testing::AddGlobalTestEnvironment(new Cleanup(p));
    return p.string();
  }();
  return dir;
}

}  // namespace xcv::testing
