#include "xcv/offline/tool_checks.h"

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <list>
#include <system_error>
#include <vector>

#include <unistd.h>

#include "xcv/json_io.h"

#include "temporary_file.h"
#include "text_util.h"

namespace xcv::offline {

namespace fs = std::filesystem;

namespace {

// The directories PrepareOutputFile created, deepest first, and their removal at exit: rmdir
// removes only an empty directory, so a run that wrote its outputs keeps them and one that
// failed leaves none behind (a failed run left "out/a/b" standing, empty).
std::vector<std::string>& CreatedDirectories() {
  static std::vector<std::string> dirs;
  return dirs;
}

void RemoveEmptyCreatedDirectories() {
  for (const std::string& dir : CreatedDirectories()) ::rmdir(dir.c_str());
}

// Creates `dir` and its missing ancestors, remembering the ones it created.
void CreateDirectories(const fs::path& dir, std::error_code* ec) {
  std::vector<std::string> missing;
  for (fs::path p = dir; !p.empty() && !fs::exists(p, *ec); p = p.parent_path()) {
    missing.push_back(p.string());
    if (p == p.parent_path()) break;
  }
  ec->clear();
  fs::create_directories(dir, *ec);
  if (*ec || missing.empty()) return;
  // The list first: statics are destroyed in the reverse order of their construction and of
  // atexit's registrations, so the handler registered after it runs while it still exists.
  std::vector<std::string>& dirs = CreatedDirectories();
  static const bool registered = std::atexit(RemoveEmptyCreatedDirectories) == 0;
  if (!registered) return;
  dirs.insert(dirs.begin(), missing.begin(), missing.end());  // deepest first
}

}  // namespace

Status PrepareOutputFile(const std::string& path) {
  if (path.empty()) return Status::Error(StatusCode::kInvalidArgument, "empty output path");
  // Found here, not at the rename after the run (the temporary's name is cut to fit, the
  // file's own cannot be).
  const std::size_t name = fs::path(path).filename().string().size();
  if (name > kMaxFileNameBytes) {
    return Status::Error(StatusCode::kInvalidArgument,
                         path + ": file name too long (" + std::to_string(name) + " bytes, " +
                             std::to_string(kMaxFileNameBytes) + " at most)");
  }
  const fs::path parent = fs::path(path).parent_path();
  std::error_code ec;
  if (!parent.empty()) CreateDirectories(parent, &ec);
  if (ec) {
    return Status::Error(
        StatusCode::kIoError,
        path + ": " + parent.string() + ": cannot create directory (" + ec.message() + ")");
  }
  if (fs::is_directory(path, ec)) {
    return Status::Error(StatusCode::kIoError, path + ": is a directory, not a file to write");
  }
  XCV_RETURN_IF_ERROR(CheckReplaceable(path));
  const std::string probe = TemporaryFileName(path);
  std::FILE* f = std::fopen(probe.c_str(), "wb");
  if (f == nullptr) {
    const int err = errno;
    return Status::Error(StatusCode::kIoError,
                         path + ": cannot write there (" + std::strerror(err) + ")");
  }
  std::fclose(f);
  std::remove(probe.c_str());
  return Status::Ok();
}

Status WriteOutputFiles(const std::vector<FileContent>& files) {
  std::list<ScopedTemporaryFile> registered;  // not movable: a list constructs in place
  for (const FileContent& file : files) {
    registered.emplace_back(TemporaryFileName(file.first));
    registered.emplace_back(BackupFileName(file.first));  // a link: the file itself stays
  }
  return WriteFilesAtomic(files);
}

bool SamePath(const std::string& a, const std::string& b) {
  if (a.empty() || b.empty()) return false;
  std::error_code ea, eb;
  if (fs::exists(a, ea) && fs::exists(b, eb)) return fs::equivalent(a, b, ea) && !ea;
  const fs::path ca = fs::weakly_canonical(a, ea), cb = fs::weakly_canonical(b, eb);
  return !ea && !eb && ca == cb;
}

Status CheckOutputPaths(const std::vector<ToolFile>& inputs, const std::vector<ToolFile>& outputs) {
  for (std::size_t i = 0; i < outputs.size(); ++i) {
    const ToolFile& out = outputs[i];
    if (out.path.empty()) continue;
    for (const ToolFile& in : inputs) {
      if (SamePath(out.path, in.path)) {
        return Invalid(out.option + ": " + out.path + " is an input (" + in.option + ")");
      }
      // A new .h5 in an input log directory is read as a log by the next run over it (and,
      // not being one, fails that run).
      std::error_code ec;
      const fs::path parent = fs::path(out.path).parent_path();
      if (fs::path(out.path).extension() == ".h5" && fs::is_directory(in.path, ec) &&
          SamePath(parent.empty() ? "." : parent.string(), in.path)) {
        return Invalid(out.option + ": " + out.path + " is inside the log directory " + in.path +
                       " (" + in.option + "): the next run over it would read it as a log");
      }
    }
    for (std::size_t j = 0; j < i; ++j) {
      if (SamePath(out.path, outputs[j].path)) {
        return Invalid(out.option + ": " + out.path + " is the same file as " + outputs[j].option);
      }
    }
  }
  return Status::Ok();
}

Status CheckFiniteOption(const std::string& option, double value) {
  if (std::isfinite(value)) return Status::Ok();
  return Invalid(Format("%s: %g is not a finite number", option.c_str(), value));
}

}  // namespace xcv::offline
