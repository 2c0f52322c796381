// The temporary file an atomic HDF5 writer is filling, for RemoveTemporaryFilesOnSignal
// (xcv/offline/tool_checks.h): a fixed slot the signal handler can read without allocating.
#pragma once

#include <string>

namespace xcv::offline {

/// Registers `path` as a temporary file being written for the scope's lifetime (up to kSlots at
/// a time: the outputs of one run written together, WriteOutputFiles; more are not
/// registered). On SIGINT, SIGTERM, SIGHUP or SIGPIPE, once RemoveTemporaryFilesOnSignal was
/// called, the handler removes them.
class ScopedTemporaryFile {
 public:
  static constexpr int kSlots = 16;
  explicit ScopedTemporaryFile(const std::string& path) noexcept;
  ~ScopedTemporaryFile();
  ScopedTemporaryFile(const ScopedTemporaryFile&) = delete;
  ScopedTemporaryFile& operator=(const ScopedTemporaryFile&) = delete;

 private:
  int slot_ = -1;  // -1: not registered
};

}  // namespace xcv::offline
