// The temporary file an atomic HDF5 writer is filling, for RemoveTemporaryFilesOnSignal
// (xcv/offline/tool_checks.h): a fixed slot the signal handler can read without allocating.
#pragma once

#include <string>

namespace xcv::offline {

/// Registers `path` as the temporary file being written for the scope's lifetime (one at a
/// time: the tools write their outputs one after the other; a nested one is not registered).
/// On SIGINT, SIGTERM or SIGHUP, once RemoveTemporaryFilesOnSignal was called, the handler
/// removes it.
class ScopedTemporaryFile {
 public:
  explicit ScopedTemporaryFile(const std::string& path) noexcept;
  ~ScopedTemporaryFile();
  ScopedTemporaryFile(const ScopedTemporaryFile&) = delete;
  ScopedTemporaryFile& operator=(const ScopedTemporaryFile&) = delete;

 private:
  bool registered_ = false;
};

}  // namespace xcv::offline
