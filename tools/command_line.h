// The tools' shared command-line handling (CLI11): one exit code for a bad command line.
#pragma once

#include <cmath>
#include <string>

#include <CLI/CLI.hpp>

namespace xcv::tools {

/// A finite number above 0 (`strict`) or at least 0. CLI11's PositiveNumber and
/// NonNegativeNumber said "Value 0 not in range 0.000000 to 1797693134862315708145...", the
/// largest double in 309 digits, and let inf through to that message too.
/// CLI11 reads integers in base 0 (strtoll): "010" is 8 and "0x10" 16 for an int option while a
/// check reads them as 10 and refuses or takes them differently. Refused: a leading 0 before
/// another digit, and hex.
inline bool PlainDecimal(const std::string& value) {
  const std::size_t d = !value.empty() && (value[0] == '+' || value[0] == '-') ? 1 : 0;
  if (value.find_first_of("xX") != std::string::npos) return false;
  return !(value.size() > d + 1 && value[d] == '0' && value[d + 1] >= '0' && value[d + 1] <= '9');
}

inline CLI::Validator FiniteAtLeastZero(bool strict) {
  return CLI::Validator(
      [strict](std::string& value) -> std::string {
        double v = 0.0;
        if (!PlainDecimal(value)) return value + " is not a plain decimal number";
        if (!CLI::detail::lexical_cast(value, v)) return value + " is not a number";
        if (!std::isfinite(v)) return value + " is not a finite number";
        if (strict ? !(v > 0.0) : !(v >= 0.0)) {
          return value + (strict ? " is not > 0" : " is not >= 0");
        }
        return std::string();
      },
      strict ? "> 0" : ">= 0", strict ? "POSITIVE" : "NONNEGATIVE");
}
inline const CLI::Validator kPositive = FiniteAtLeastZero(true);
inline const CLI::Validator kNonNegative = FiniteAtLeastZero(false);

/// A UTC time stamp as the tools write them, "YYYY-MM-DDTHH:MM:SSZ" ("garbage" was recorded as
/// the provenance's time).
inline const CLI::Validator kUtcTimestamp = CLI::Validator(
    [](std::string& value) -> std::string {
      const char* shape = "dddd-dd-ddTdd:dd:ddZ";
      bool ok = value.size() == 20;
      for (std::size_t i = 0; ok && i < value.size(); ++i) {
        ok = shape[i] == 'd' ? (value[i] >= '0' && value[i] <= '9') : value[i] == shape[i];
      }
      if (ok) {
        const int month = std::stoi(value.substr(5, 2)), day = std::stoi(value.substr(8, 2));
        const int hour = std::stoi(value.substr(11, 2)), minute = std::stoi(value.substr(14, 2));
        const int second = std::stoi(value.substr(17, 2));
        const int year = std::stoi(value.substr(0, 4));
        const bool leap = (year % 4 == 0 && year % 100 != 0) || year % 400 == 0;
        const int days[12] = {31, leap ? 29 : 28, 31, 30, 31, 30, 31, 31, 30, 31, 30, 31};
        ok = month >= 1 && month <= 12 && day >= 1 && day <= days[month - 1] && hour <= 23 &&
             minute <= 59 && second <= 59;
      }
      return ok ? std::string() : value + " is not a UTC time stamp YYYY-MM-DDTHH:MM:SSZ";
    },
    "YYYY-MM-DDTHH:MM:SSZ", "UTC");

/// A seed: decimal digits only, below 10^18 (CLI11 read "-1" into a std::uint64_t as
/// 18446744073709551615 and saturated 99999999999999999999999 to it, both recorded as given;
/// "010" would be 8).
inline const CLI::Validator kSeed = CLI::Validator(
    [](std::string& value) -> std::string {
      if (value.empty() || value.size() > 18 || !PlainDecimal(value) ||
          value.find_first_not_of("0123456789") != std::string::npos) {
        return value + " is not a seed (decimal digits, at most 18)";
      }
      return std::string();
    },
    "< 10^18", "SEED");

/// Exit code of a bad command line as CLI11 sees it (unknown option, missing value, not a
/// number, a value its validators refuse, extra argument), whatever CLI11's own code for it.
/// The tools' own checks of option values (after parsing: NaN, unknown names, ranges that the
/// library checks) exit 1 with the option named, as errors of the run do.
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
