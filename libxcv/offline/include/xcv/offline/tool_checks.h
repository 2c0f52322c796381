// The checks every offline tool makes on its arguments before the work, so that bad input
// fails at once, names the option, and loses nothing: output paths that can be written
// (PrepareOutputFile) and that name no input and no other output (CheckOutputPaths), and numbers
// that are finite (CheckFiniteOption); and no temporary file left behind by an interrupted
// run (RemoveTemporaryFilesOnSignal).
#pragma once

#include <string>
#include <vector>

#include "xcv/json_io.h"
#include "xcv/status.h"

namespace xcv::offline {

/// Makes sure the file `path` can be written where it is asked for, before the work that
/// produces it: creates the directories above it, and creates and removes the temporary file
/// the atomic writers use ("<path>.tmp.<pid>"). An existing `path` is not touched. kIoError
/// naming `path` if it is a directory, not a regular file (CheckReplaceable) or cannot be
/// written there. The tools call it on every output before they start, so a bad path fails in a
/// second, not after the run. The directories it created are removed at exit if they are still
/// empty (a failed run leaves none behind; std::atexit, so not after a signal).
Status PrepareOutputFile(const std::string& path);

/// True if `a` and `b` name the same file: std::filesystem::equivalent when both exist (hard
/// and symbolic links included), otherwise equal std::filesystem::weakly_canonical forms
/// ("out/../m.json" and "m.json" before m.json exists). An empty path names no file.
bool SamePath(const std::string& a, const std::string& b);

/// A file a tool reads or writes and the option that names it ("-o", "--model"; "logs" for a
/// positional list of logs).
struct ToolFile {
  std::string option;
  std::string path;  ///< "" = not given (skipped)
};

/// Refuses outputs that would destroy an input or another output of the same run, before any
/// work: kInvalidArgument "-o: m.json is an input (--model)" or "--traces: x.h5 is the same file
/// as -o". Pass the files the tool actually reads (a log directory expanded with
/// ExpandLogInputs, so that an output naming a log inside it is refused) and the log
/// directories themselves: a new .h5 output inside one is refused too (the next run over the
/// directory would read it as a log). Entries with an empty path are skipped.
Status CheckOutputPaths(const std::vector<ToolFile>& inputs, const std::vector<ToolFile>& outputs);

/// kInvalidArgument "<option>: <value> is not a finite number" unless `value` is finite.
Status CheckFiniteOption(const std::string& option, double value);

/// Call once at the start of a tool's main: on SIGINT, SIGTERM, SIGHUP or SIGPIPE (output piped
/// into a reader that exits) the temporary files being filled by an atomic HDF5 writer
/// ("<output>.tmp.<pid>": logs, data sets, force traces) or by WriteOutputFiles are removed
/// before the tool dies of the signal. The outputs they would have replaced are untouched (the
/// renames had not happened). The lone JSON writer's temporary (WriteFileAtomic) is not
/// covered: it exists for milliseconds.
void RemoveTemporaryFilesOnSignal();

/// The outputs of one run, all or none (xcv/json_io.h WriteFilesAtomic: every temporary written
/// and synced before the first rename), their temporaries registered for removal on a signal.
/// A failed write leaves every previous output as it was.
Status WriteOutputFiles(const std::vector<FileContent>& files);

}  // namespace xcv::offline
