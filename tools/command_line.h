// The tools' shared command-line handling (CLI11): one exit code for a bad command line.
#pragma once

#include <CLI/CLI.hpp>

namespace xcv::tools {

/// Exit code of a bad command line (unknown option, missing or out-of-range value, extra
/// argument), whatever CLI11's own code for it; errors of the run itself exit 1.
inline constexpr int kUsageError = 2;

/// Parses the command line. Returns -1 when the tool should run, otherwise the code main
/// returns after CLI11 printed what it had to: 0 after --help or --version, kUsageError (the
/// message on stderr) for a bad command line.
inline int ParseCommandLine(CLI::App& app, int argc, char** argv) {
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : kUsageError;
  }
  return -1;
}

}  // namespace xcv::tools
