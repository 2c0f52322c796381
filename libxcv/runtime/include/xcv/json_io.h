// Reading typed JSON fields with messages that name the field, and atomic file output. Used at
// set-up time by every loader of the runtime and the offline tools. Never throws: nlohmann-json
// is only called through its non-throwing entry points, so this also builds with -fno-exceptions.
#pragma once

#include <cstddef>
#include <initializer_list>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "xcv/status.h"
#include "xcv/types.h"

namespace xcv {

using Json = nlohmann::json;

/// Largest file ReadTextFile reads by default [bytes], 64 MiB: every model, draft, machine
/// config and dynamics file goes through it (the shipped models/dx380lc.json is 86 kB), so a
/// wrong path (a device, a huge file) fails at once instead of exhausting memory.
inline constexpr std::size_t kMaxTextFileBytes = std::size_t{64} << 20;

// The file functions below (ReadTextFile to WriteFilesAtomic) are defined in src/files.cc,
// which a runtime built with XCV_RUNTIME_FILE_IO=OFF leaves out (no POSIX file calls).

/// Reads a whole regular file into `out`; larger than `max_bytes` is refused before it is
/// read. Never blocks on a FIFO or reads a device: kIoError "path: is a directory", "path: not
/// a regular file", "path: 70000000 bytes, larger than the limit of 64 MiB"; kNotFound "path:
/// cannot open file for reading". Errors name the file.
Status ReadTextFile(const std::string& path, std::string* out,
                    std::size_t max_bytes = kMaxTextFileBytes);

/// Writes `content` to `path` through a temporary file in the same directory and a rename, so a
/// reader sees either the old file or the complete new one, never a half-written file. Refuses
/// a `path` that exists and is not a regular file (CheckReplaceable).
Status WriteFileAtomic(const std::string& path, const std::string& content);

/// The temporary file the atomic writers fill before the rename: "<path>.tmp.<pid>"; for a file
/// name too long for that, the name cut (at a UTF-8 character) so that the temporary's stays
/// within 255 bytes, with 12 hex digits of the path's SHA-256 before ".tmp.<pid>" to keep cut
/// names apart.
std::string TemporaryFileName(const std::string& path);

/// Longest file name (one path component) the file systems take [bytes] (NAME_MAX).
inline constexpr std::size_t kMaxFileNameBytes = 255;

/// kIoError naming `path` if it exists and is not a regular file (a device such as /dev/null, a
/// FIFO, a directory, also through a symbolic link): the rename of the atomic writers would
/// replace it with a regular file. Ok if it is absent or a regular file. The atomic writers
/// and PrepareOutputFile call it.
Status CheckReplaceable(const std::string& path);

/// A file to write: (path, content).
using FileContent = std::pair<std::string, std::string>;

/// WriteFileAtomic for files that belong together (a model and its header): every temporary is
/// written and synced before the first rename, so a failed write (a full disk) leaves every file
/// as it was and no temporary. A rename that fails after others succeeded (rare: the directory
/// changed meanwhile, an immutable file) puts those back: each file but the last that existed
/// got a second name (BackupFileName, a hard link; to the link itself for a symbolic link)
/// before the first rename; new ones are removed. Only where that fails (no hard links on the
/// file system, a rename back refused) are files left replaced; the message names them and
/// keeps each one's previous content under its second name. Outputs that are one file (by
/// name, by the temporary or second names, by inode) are refused. A process killed between two
/// renames (a window of microseconds) leaves the files before it renamed.
Status WriteFilesAtomic(const std::vector<FileContent>& files);

/// The second name WriteFilesAtomic gives a file it is about to replace, until the set is in
/// place: TemporaryFileName(path + ".old").
std::string BackupFileName(const std::string& path);

/// WriteFilesAtomic's message, when a file it replaced could not be put back, says this (and
/// names each such file and where its previous content is): callers that say "nothing
/// written" must not then.
inline constexpr const char* kFilesNotPutBack = "replaced and not put back";

/// Deepest nesting of objects and arrays ParseJson accepts (the model file's deepest value, an
/// MLP weight, sits in 8 nested objects and arrays).
inline constexpr int kMaxJsonDepth = 64;

/// Parses JSON text; `source` (a file name) is used in the error message. An object with the
/// same key twice is refused (kParseError naming the key's path, e.g. "m.json:
/// payload.machine.boom.length: duplicate key"): JSON parsers would keep only one of them.
/// Nesting deeper than kMaxJsonDepth is refused (kParseError) in memory linear in the depth.
Status ParseJson(const std::string& text, const std::string& source, Json* out);

/// Serialises `value` as JSON text (non-throwing: invalid UTF-8 is replaced).
std::string DumpJson(const Json& value, int indent = -1);

/// Typed access to member `key` of object `obj`. `path` is the dotted path of `obj` used in
/// messages ("" for the root), e.g. GetNumber(j, "boom", "length", &x) reports "boom.length".
/// Numbers must be finite. Missing members give kNotFound, wrong types kInvalidArgument.
Status GetObject(const Json& obj, const std::string& path, const char* key, const Json** out);
Status GetArray(const Json& obj, const std::string& path, const char* key, const Json** out);
Status GetNumber(const Json& obj, const std::string& path, const char* key, double* out);
/// GetNumber for an optional member: absent leaves *out as it is.
Status GetOptionalNumber(const Json& obj, const std::string& path, const char* key, double* out);
Status GetInt(const Json& obj, const std::string& path, const char* key, long long* out);
Status GetString(const Json& obj, const std::string& path, const char* key, std::string* out);
Status GetBool(const Json& obj, const std::string& path, const char* key, bool* out);
/// Reads an array of exactly `n` finite numbers into out[0..n).
Status GetNumbers(const Json& obj, const std::string& path, const char* key, std::size_t n,
                  double* out);
Status GetVec2(const Json& obj, const std::string& path, const char* key, Vec2* out);
Status GetVec3(const Json& obj, const std::string& path, const char* key, Vec3* out);

/// Reads `value` (not a member) as an array of exactly `n` finite numbers; `path` names it.
Status ReadNumbers(const Json& value, const std::string& path, std::size_t n, double* out);

/// Checks the root member "format" == `format`; kUnsupported names the value found, or says
/// the file is not a `format` file when it has none (another of the project's files, a
/// machine config given as a model: "not_found: format: missing" before).
Status CheckFormat(const Json& root, const char* format);

/// CheckFormat, then the root member "version" == `version` (kUnsupported names the value
/// found and the one this build reads).
Status CheckFormatVersion(const Json& root, const char* format, long long version);

/// Rejects members of `obj` that are not in `allowed` (catches misspelt fields).
Status CheckKnownKeys(const Json& obj, const std::string& path,
                      std::initializer_list<const char*> allowed);

/// "path.key", or "key" when path is empty.
std::string FieldPath(const std::string& path, const std::string& key);

}  // namespace xcv
