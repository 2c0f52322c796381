// Everything of the runtime that touches the filesystem, in one place: reading and atomically
// writing text files (POSIX open / fstat / read / fsync / rename), and the file entry points of
// the model, the machine config and the dynamics parameters. Built unless
// XCV_RUNTIME_FILE_IO=OFF, for firmware without a filesystem, which loads its model from the
// constexpr header (xcv/model_data.h, ModelFromData) and parses text it reads itself.
#include <cerrno>
#include <cstdio>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include "xcv/dynamics.h"
#include "xcv/json_io.h"
#include "xcv/machine_config.h"
#include "xcv/model_file.h"
#include "xcv/sha256.h"

namespace xcv {

// --- text files --------------------------------------------------------------------------------

Status ReadTextFile(const std::string& path, std::string* out, std::size_t max_bytes) {
  // O_NONBLOCK: opening a FIFO without a writer must not wait for one (it is refused below).
  const int fd = ::open(path.c_str(), O_RDONLY | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0) return Status::Error(StatusCode::kNotFound, path + ": cannot open file for reading");
  const auto fail = [fd, &path](const std::string& what) {
    ::close(fd);
    return Status::Error(StatusCode::kIoError, path + ": " + what);
  };
  struct stat st {};
  if (::fstat(fd, &st) != 0) return fail("cannot stat");
  if (S_ISDIR(st.st_mode)) return fail("is a directory");
  if (!S_ISREG(st.st_mode)) return fail("not a regular file");
  const std::string limit = max_bytes % (std::size_t{1} << 20) == 0
                                ? std::to_string(max_bytes >> 20) + " MiB"
                                : std::to_string(max_bytes) + " bytes";
  const auto too_large = [&](unsigned long long size) {
    return fail(std::to_string(size) + " bytes, larger than the limit of " + limit);
  };
  if (st.st_size < 0 || static_cast<unsigned long long>(st.st_size) > max_bytes) {
    return too_large(static_cast<unsigned long long>(st.st_size));
  }
  std::string text;
  text.reserve(static_cast<std::size_t>(st.st_size));
  std::string buf(std::size_t{1} << 16, '\0');  // on the heap: firmware stacks are small
  for (;;) {
    const ssize_t n = ::read(fd, &buf[0], buf.size());
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) return fail("read failed");
    if (n == 0) break;
    // The file may have grown since fstat.
    if (static_cast<std::size_t>(n) > max_bytes - text.size()) {
      return too_large(text.size() + static_cast<std::size_t>(n));
    }
    text.append(buf, 0, static_cast<std::size_t>(n));
  }
  ::close(fd);
  *out = std::move(text);
  return Status::Ok();
}

namespace {

// Writes and syncs `content` to `tmp`; removes it on failure.
Status WriteTemporary(const std::string& tmp, const std::string& content) {
  std::FILE* f = std::fopen(tmp.c_str(), "wb");
  if (f == nullptr) return Status::Error(StatusCode::kIoError, tmp + ": cannot open for writing");
  const std::size_t written = std::fwrite(content.data(), 1, content.size(), f);
  const bool flushed = std::fflush(f) == 0 && ::fsync(::fileno(f)) == 0;
  const bool closed = std::fclose(f) == 0;
  if (written != content.size() || !flushed || !closed) {
    std::remove(tmp.c_str());
    return Status::Error(StatusCode::kIoError, tmp + ": write failed");
  }
  return Status::Ok();
}

}  // namespace

std::string TemporaryFileName(const std::string& path) {
  const std::string suffix = ".tmp." + std::to_string(static_cast<long long>(::getpid()));
  // A file name near the 255-byte limit must not fail for its temporary's: its name is cut,
  // at a UTF-8 character boundary, and told apart from other cut names by a hash of the whole
  // path (two long names that share their first 240 bytes shared one temporary).
  constexpr std::size_t kMaxName = kMaxFileNameBytes;
  const std::size_t slash = path.find_last_of('/');
  const std::size_t name = slash == std::string::npos ? 0 : slash + 1;
  if (path.size() - name + suffix.size() <= kMaxName) return path + suffix;
  const std::string tag = "." + Sha256Hex(path).substr(0, 12);
  std::size_t end = name + (kMaxName - suffix.size() - tag.size());
  while (end > name && (static_cast<unsigned char>(path[end]) & 0xC0) == 0x80) --end;
  return path.substr(0, end) + tag + suffix;
}

std::string BackupFileName(const std::string& path) { return TemporaryFileName(path + ".old"); }

Status CheckReplaceable(const std::string& path) {
  struct stat st {};
  // Absent, or unreachable (the write says why).
  if (::stat(path.c_str(), &st) != 0) return Status::Ok();
  if (S_ISREG(st.st_mode)) return Status::Ok();
  return Status::Error(StatusCode::kIoError,
                       path + ": exists and is not a regular file (" +
                           (S_ISDIR(st.st_mode)    ? "a directory"
                            : S_ISCHR(st.st_mode)  ? "a character device"
                            : S_ISBLK(st.st_mode)  ? "a block device"
                            : S_ISFIFO(st.st_mode) ? "a FIFO"
                            : S_ISSOCK(st.st_mode) ? "a socket"
                                                   : "not a file") +
                           "): outputs are written by renaming a temporary file over the path, "
                           "which would replace it; name a regular file");
}

Status WriteFileAtomic(const std::string& path, const std::string& content) {
  return WriteFilesAtomic({{path, content}});
}

Status WriteFilesAtomic(const std::vector<FileContent>& files) {
  // Every temporary and second name (below) is this run's own: one output's must not be
  // another's (outputs {X, X.old} share X's second name and X.old's temporary).
  std::set<std::string> names;
  std::set<std::pair<dev_t, ino_t>> existing;  // two spellings of one file
  for (const FileContent& file : files) {
    XCV_RETURN_IF_ERROR(CheckReplaceable(file.first));
    struct stat st {};
    const bool twice =
        !names.insert(TemporaryFileName(file.first)).second ||
        !names.insert(BackupFileName(file.first)).second ||
        (::lstat(file.first.c_str(), &st) == 0 && !existing.emplace(st.st_dev, st.st_ino).second);
    if (twice) {
      return Status::Error(StatusCode::kInvalidArgument,
                           file.first +
                               ": written twice in one run (or its temporary name is "
                               "another output's)");
    }
  }
  std::vector<std::string> tmps;
  const auto remove_from = [&tmps](std::size_t first) {
    for (std::size_t i = first; i < tmps.size(); ++i) std::remove(tmps[i].c_str());
  };
  for (const FileContent& file : files) {
    const std::string tmp = TemporaryFileName(file.first);
    const Status st = WriteTemporary(tmp, file.second);
    if (!st.ok()) {
      remove_from(0);
      return st;
    }
    tmps.push_back(tmp);
  }
  // A second name for each file about to be replaced (a hard link beside it, to the link
  // itself where the path is a symbolic link: no copy): a rename that fails after others
  // succeeded puts those back, so the set stays the old one.
  enum class Before { kAbsent, kLinked, kUnlinkable };
  std::vector<Before> before(files.size(), Before::kAbsent);
  for (std::size_t i = 0; i + 1 < files.size(); ++i) {  // the last rename has none to undo
    struct stat st {};
    if (::lstat(files[i].first.c_str(), &st) != 0) continue;  // new: undone by removing it
    const std::string b = BackupFileName(files[i].first);
    std::remove(b.c_str());
    // No hard links on this file system: that file cannot be put back.
    before[i] = ::linkat(AT_FDCWD, files[i].first.c_str(), AT_FDCWD, b.c_str(), 0) == 0
                    ? Before::kLinked
                    : Before::kUnlinkable;
  }
  const auto drop_backup = [&](std::size_t i) {
    if (before[i] == Before::kLinked) std::remove(BackupFileName(files[i].first).c_str());
  };
  for (std::size_t i = 0; i < files.size(); ++i) {
    if (std::rename(tmps[i].c_str(), files[i].first.c_str()) == 0) continue;
    remove_from(i);
    std::string kept;
    for (std::size_t j = 0; j < files.size(); ++j) {
      if (j >= i) {
        drop_backup(j);  // not replaced: its second name is not needed
        continue;
      }
      const char* path = files[j].first.c_str();
      const std::string b = BackupFileName(files[j].first);
      const bool undone = before[j] == Before::kAbsent   ? std::remove(path) == 0
                          : before[j] == Before::kLinked ? std::rename(b.c_str(), path) == 0
                                                         : false;
      if (undone) continue;
      // Replaced and not put back: the old content stays under its second name, if it has one.
      kept += (kept.empty() ? "" : ", ") + files[j].first +
              (before[j] == Before::kLinked ? " (the previous one is " + b + ")" : "");
    }
    std::string what = files[i].first + ": cannot rename temporary file into place";
    if (i > 0) {
      what += kept.empty() ? " (the outputs renamed before it were put back as they were)"
                           : std::string("; ") + kFilesNotPutBack + ": " + kept;
    }
    return Status::Error(StatusCode::kIoError, what);
  }
  for (std::size_t i = 0; i < files.size(); ++i) drop_backup(i);
  return Status::Ok();
}

// --- file entry points -------------------------------------------------------------------------

Status LoadMachineConfig(const std::string& path, MachineConfig* out) {
  std::string text;
  XCV_RETURN_IF_ERROR(ReadTextFile(path, &text));
  Json j;
  XCV_RETURN_IF_ERROR(ParseJson(text, path, &j));
  return ParseMachineConfig(j, path, out);
}

Status ReadDynamicsParams(const std::string& path, DynamicsParams* out,
                          std::optional<MachineConfig>* machine) {
  std::string text;
  XCV_RETURN_IF_ERROR(ReadTextFile(path, &text));
  Json j;
  XCV_RETURN_IF_ERROR(ParseJson(text, path, &j));
  return ParseDynamicsParams(j, path, out, machine);
}

Status WriteDynamicsParams(const std::string& path, const DynamicsParams& params,
                           const MachineConfig* machine) {
  std::string text;
  XCV_RETURN_IF_ERROR(DynamicsParamsText(path, params, &text, machine));
  return WriteFileAtomic(path, text);
}

Status WriteModel(const std::string& path, const Model& model) {
  if (model.mlp_vectors.empty() || model.rollout_vector.positions.empty() ||
      model.force_threshold_vectors.empty() || model.observer_vector.empty()) {
    return Status::Error(StatusCode::kInvalidArgument,
                         path + ": model has no test vectors (call ComputeTestVectors first)");
  }
  // The text must pass every check of the loader before it may replace an existing file.
  const std::string text = SerializeModel(model);
  Model check;
  XCV_RETURN_IF_ERROR(ParseModel(text, path + " (not written)", &check));
  return WriteFileAtomic(path, text);
}

Status ReadModel(const std::string& path, Model* out) {
  std::string text;
  XCV_RETURN_IF_ERROR(ReadTextFile(path, &text));
  return ParseModel(text, path, out);
}

}  // namespace xcv
