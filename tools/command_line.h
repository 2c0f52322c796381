// The tools' shared command-line handling (CLI11): one exit code for a bad command line.
#pragma once

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <string>
#include <utility>
#include <vector>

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
  // Hex, and white space (" 010" read as 10 by one parser and as octal 8 by another).
  if (value.find_first_of("xX \t\n\r\f\v") != std::string::npos) return false;
  return !(value.size() > d + 1 && value[d] == '0' && value[d + 1] >= '0' && value[d + 1] <= '9');
}

/// Reads `value` as a finite plain decimal number into `*v`; the refusal's text otherwise.
inline std::string ReadFinite(const std::string& value, double* v) {
  if (!PlainDecimal(value)) return value + " is not a plain decimal number";
  if (!CLI::detail::lexical_cast(value, *v)) return value + " is not a number";
  if (!std::isfinite(*v)) return value + " is not a finite number";
  return std::string();
}

/// `n` plain decimal finite numbers separated by commas into out[0..n) (nothing else: no
/// spaces, no fewer or more); false otherwise (out may be partly written).
inline bool ReadFiniteList(const std::string& text, std::size_t n, double* out) {
  std::size_t start = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const std::size_t comma = text.find(',', start);
    const bool last = i + 1 == n;
    if (last != (comma == std::string::npos)) return false;
    const std::string item = text.substr(start, last ? std::string::npos : comma - start);
    if (!ReadFinite(item, &out[i]).empty()) return false;
    start = comma + 1;
  }
  return true;
}

inline CLI::Validator FiniteAtLeastZero(bool strict) {
  return CLI::Validator(
      [strict](std::string& value) -> std::string {
        double v = 0.0;
        if (std::string why = ReadFinite(value, &v); !why.empty()) return why;
        if (strict ? !(v > 0.0) : !(v >= 0.0)) {
          return value + (strict ? " is not > 0" : " is not >= 0");
        }
        return std::string();
      },
      strict ? "> 0" : ">= 0", strict ? "POSITIVE" : "NONNEGATIVE");
}

/// A finite number in [lo, hi] ("--valve-lag: 2 is not in [0, 1]"), or in (lo, hi] with
/// `lo_open` (the help then says so: "--lr" read [0, 1] and refused 0 after parsing). CLI::Range
/// let NaN through (its comparisons are false): "--valve-lag nan" reached the simulator, which
/// named its field valve_time_constant, after the run had begun.
inline CLI::Validator InRange(double lo, double hi, bool lo_open = false) {
  const auto num = [](double x) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%g", x);
    return std::string(buf);
  };
  const std::string range = (lo_open ? "(" : "[") + num(lo) + ", " + num(hi) + "]";
  return CLI::Validator(
      [lo, hi, lo_open, range](std::string& value) -> std::string {
        double v = 0.0;
        if (std::string why = ReadFinite(value, &v); !why.empty()) return why;
        if (!((lo_open ? v > lo : v >= lo) && v <= hi)) return value + " is not in " + range;
        return std::string();
      },
      range, "NUMBER");
}
/// An observer bandwidth K0 / 2 pi [Hz] inside the gains MomentumObserverOptions accepts
/// ([1, 1000] 1/s = [0.159, 159.2] Hz), with bounds that print as they are; `zero_keeps`: 0
/// too (keep the model's).
inline CLI::Validator ObserverBandwidth(bool zero_keeps) {
  return CLI::Validator(
      [zero_keeps](std::string& value) -> std::string {
        double v = 0.0;
        if (std::string why = ReadFinite(value, &v); !why.empty()) return why;
        if ((zero_keeps && v == 0.0) || (v >= 0.16 && v <= 159.0)) return std::string();
        return value + " is not in [0.16, 159]" + (zero_keeps ? " or 0" : "");
      },
      zero_keeps ? "0 or [0.16, 159]" : "[0.16, 159]", "HZ");
}

/// A whole number in plain decimal (CLI11 read "010" as 8, "0x10" as 16, " 5" as 5 and "" as 0
/// for an int option); its range is the option's own check.
inline const CLI::Validator kInteger = CLI::Validator(
    [](std::string& value) -> std::string {
      const std::size_t d = !value.empty() && (value[0] == '+' || value[0] == '-') ? 1 : 0;
      if (value.size() <= d || !PlainDecimal(value) ||
          value.find_first_not_of("0123456789", d) != std::string::npos) {
        return "\"" + value + "\" is not a whole number in plain decimal";
      }
      return std::string();
    },
    "", "INT");

/// An output that is always written: not empty (-o '' failed later, with exit 1 or 2 by tool).
inline const CLI::Validator kOutputPath = CLI::Validator(
    [](std::string& value) -> std::string {
      return value.empty() ? std::string("empty output path (this output is always written)")
                           : std::string();
    },
    "", "PATH");

/// Any finite number (CLI11 took "nan" and "inf" for a double).
inline const CLI::Validator kFinite = CLI::Validator(
    [](std::string& value) -> std::string {
      double v = 0.0;
      return ReadFinite(value, &v);
    },
    "finite", "NUMBER");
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

/// `why` of a library's options check (IsValid: "trainer.adam.learning_rate: must be finite and
/// > 0") with the option that sets the field it names in front, in place of the field if the
/// message starts with it ("--lr: must be finite and > 0"). `options` pairs field and option; a
/// message that names none of the fields is returned as it is.
inline std::string NameOption(const std::string& why,
                              const std::vector<std::pair<const char*, const char*>>& options) {
  for (const auto& [field, option] : options) {
    const std::string key = std::string(field) + ":";
    if (why.rfind(key, 0) == 0) return option + why.substr(key.size() - 1);
    if (why.find(key) != std::string::npos) return option + (": " + why);
  }
  return why;
}

/// Exit code of a bad command line: what CLI11 refuses (unknown option, missing value, not a
/// number, a value its validators refuse, extra argument), whatever CLI11's own code for it, and
/// an option value the tool's or the library's own checks refuse after parsing (OptionError).
/// Errors of the run (files, their content, the computation) exit 1.
inline constexpr int kUsageError = 2;

/// A refused option value found after parsing: "<tool>: error: <message>" on stderr, returns
/// kUsageError (the same option refused by CLI11 for one value and by a range check for
/// another exited 2 and 1).
inline int OptionError(const char* tool, const std::string& message) {
  std::fflush(stdout);  // after the progress lines, also when both go to one file
  std::fprintf(stderr, "%s: error: %s\n", tool, message.c_str());
  return kUsageError;
}

/// The app ParseCommandLine parsed last: RunError reads its options' defaults.
inline const CLI::App*& ParsedApp() {
  static const CLI::App* app = nullptr;
  return app;
}

/// " (PATH is the default of --opt, ...)" if `message` reports a file that cannot be opened or
/// does not exist under the relative default path of an option (of `app` or of the subcommand
/// run) that the command line did not give, "" otherwise: run from another directory,
/// "data/logs/excitation.h5: no such file or directory" did not say whose path it was.
inline std::string DefaultPathHint(const CLI::App& app, const std::string& message) {
  if (message.find("no such file") == std::string::npos &&
      message.find("cannot open") == std::string::npos) {
    return "";
  }
  // The subcommand's options first (xcv-identify replay's --dynamics, not the app's --output).
  std::vector<const CLI::App*> apps;
  for (const CLI::App* sub : app.get_subcommands()) apps.push_back(sub);
  apps.push_back(&app);
  for (const CLI::App* a : apps) {
    for (const CLI::Option* o : a->get_options()) {
      std::string d = o->get_default_str();  // a one-path list prints as "[path]"
      if (d.size() > 2 && d.front() == '[' && d.back() == ']' && d.find(',') == std::string::npos) {
        d = d.substr(1, d.size() - 2);
      }
      if (o->count() > 0 || d.empty() || d[0] == '/' ||
          message.find(d + ":") == std::string::npos) {
        continue;
      }
      std::error_code ec;
      const std::string cwd = std::filesystem::current_path(ec).string();
      return " (" + d + " is the default of " + o->get_name() +
             ", a path from the working directory" + (cwd.empty() ? "" : " " + cwd) +
             ": run from the repository's root or give " + o->get_name() + ")";
    }
  }
  return "";
}

/// An error of the run: "<tool>: error: <message>" (with DefaultPathHint) on stderr; returns 1.
inline int RunError(const char* tool, const std::string& message) {
  const std::string hint = ParsedApp() != nullptr ? DefaultPathHint(*ParsedApp(), message) : "";
  std::fflush(stdout);  // after the progress lines, also when both go to one file
  std::fprintf(stderr, "%s: error: %s%s\n", tool, message.c_str(), hint.c_str());
  return 1;
}

/// Parses the command line. Returns -1 when the tool should run, otherwise the code main
/// returns after CLI11 printed what it had to: 0 after --help or --version, kUsageError (the
/// message on stderr) for a bad command line.
///
/// `--name=` of an option that takes a value is the empty value, as `--name ""` is: CLI11 took
/// the next argument for it (`--report= -q` wrote the report to a file named -q, the flag
/// lost). Flags (`--quiet=`) and arguments after `--` are left to CLI11. `-o=x` (a short option
/// with '=') is refused: CLI11, like getopt, reads the value "=x". A misspelt subcommand is named
/// with the choices ("unknown subcommand frob (one of: check, build, shadow)").
inline int ParseCommandLine(CLI::App& app, int argc, char** argv) {
  // The option `name` ("--report") of the app or of any of its subcommands takes a value.
  const std::function<bool(CLI::App&, const std::string&)> takes_value =
      [&takes_value](CLI::App& a, const std::string& name) {
        if (const CLI::Option* o = a.get_option_no_throw(name)) return o->get_expected_max() > 0;
        for (CLI::App* sub : a.get_subcommands([](CLI::App*) { return true; })) {
          if (takes_value(*sub, name)) return true;
        }
        return false;
      };
  const std::string tool = argc > 0 ? std::filesystem::path(argv[0]).filename().string() : "";
  std::vector<std::string> args;
  bool options = true;
  for (int i = 0; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--") options = false;
    // "-o=x" is the value "=x" to CLI11 (as to getopt); nobody means a file named "=x".
    if (options && i > 0 && a.size() >= 3 && a[0] == '-' && a[1] != '-' && a[2] == '=' &&
        takes_value(app, a.substr(0, 2))) {
      return OptionError(tool.c_str(),
                         a + ": write " + a.substr(0, 2) + " VALUE (a short option takes no '=')");
    }
    const bool empty_value = options && i > 0 && a.size() > 3 && a.compare(0, 2, "--") == 0 &&
                             a.back() == '=' && a.find('=') == a.size() - 1 &&
                             takes_value(app, a.substr(0, a.size() - 1));
    if (empty_value) {
      args.push_back(a.substr(0, a.size() - 1));
      args.emplace_back();
    } else {
      args.push_back(a);
    }
  }
  std::vector<char*> ptrs;
  for (std::string& a : args) ptrs.push_back(a.data());
  ParsedApp() = &app;
  try {
    app.parse(static_cast<int>(ptrs.size()), ptrs.data());
  } catch (const CLI::ParseError& e) {
    // A misspelt subcommand is "A subcommand is required" to CLI11: name it and the choices.
    const std::vector<CLI::App*> subs = app.get_subcommands([](CLI::App*) { return true; });
    if (dynamic_cast<const CLI::RequiredError*>(&e) != nullptr && !subs.empty() &&
        app.get_require_subcommand_min() > 0 && app.get_subcommands().empty()) {
      for (std::size_t i = 1; i < args.size(); ++i) {
        if (args[i].empty() || args[i][0] == '-') continue;
        if (args[i - 1].size() > 1 && args[i - 1][0] == '-' && takes_value(app, args[i - 1])) {
          continue;  // an option's value
        }
        std::string names;
        for (const CLI::App* sub : subs) names += (names.empty() ? "" : ", ") + sub->get_name();
        return OptionError(tool.c_str(),
                           "unknown subcommand " + args[i] + " (one of: " + names + ")");
      }
    }
    return app.exit(e) == 0 ? 0 : kUsageError;
  }
  return -1;
}

}  // namespace xcv::tools
