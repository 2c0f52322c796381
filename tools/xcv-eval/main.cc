// xcv-eval: closed-loop evaluation of the on-board planner in the simulator (issue 6, paper
// Sec. IV): every case of a terrain suite, nominal and modulated, a table on the terminal, a JSON
// report and (optionally) the 100 Hz traces in HDF5 for scripts/plot_eval.py.
#include <cmath>
#include <cstdio>
#include <exception>
#include <initializer_list>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "xcv/angle_rates.h"
#include "xcv/json_io.h"
#include "xcv/model_file.h"
#include "xcv/offline/log.h"
#include "xcv/offline/tool_checks.h"
#include "xcv/sim/evaluation.h"

#include "command_line.h"

namespace {

int Fail(const std::string& message) {
  std::fprintf(stderr, "xcv-eval: error: %s\n", message.c_str());
  return 1;
}

}  // namespace

int main(int argc, char** argv) {
  xcv::offline::RemoveTemporaryFilesOnSignal();
  CLI::App app{
      "xcv-eval: runs the planner of a model file in the simulator over a terrain suite (the\n"
      "training terrains, unseen slopes and pits, clay, a buried rock and a pipe), every case\n"
      "nominal (modulation off) and modulated, several consecutive rounds, and reports peak\n"
      "force against the expert threshold, force above it, bucket fill, weighed payload, cycle\n"
      "time, tracking and faults (docs/evaluation.md). Exit 0 if every case ran (targets missed\n"
      "are reported, not errors), 1 on errors, 2 on a bad command line."};
  app.set_version_flag("--version", std::string("xcv-eval ") + XCV_VERSION);
  const std::string kDefaultModel = "out/model.json";
  std::string model_path = kDefaultModel, suite_name = "default", cases_arg,
              report_path = "out/eval_report.json", traces_path;
  int rounds = 0;
  bool quiet = false, list = false;
  // Overrides of the model's constants, for experiments on one model
  // (xcv::sim::ApplyModelOverrides: the model file's ranges apply).
  struct Override {
    const char* flag;
    const char* field;
    const char* help;
    double value = 0.0;
    CLI::Option* option = nullptr;
    bool given() const { return option->count() > 0; }
  };
  Override overrides[] = {
      {"--c1", "dmp.c1", "coupling gain c1 of eq. (11) [m per unit C]"},
      {"--c2", "dmp.c2", "coupling gain c2 of eq. (10) [m s per unit C]"},
      {"--tau", "dmp.tau",
       "duration of the dig [s]: the model's path, slower or faster than the experts' pace that "
       "the model holds"},
      {"--bucket-rate", "planner.max_bucket_rate",
       "largest commanded bucket-angle rate [rad/s], in [0, 10] (0: unlimited)"},
      {"--force-lead", "planner.force_lead",
       "the modulation acts on F_xcv + lead * its rising rate [s] (0: the paper's F_xcv; "
       "xcv/force_lead.h)"},
      {"--force-lead-filter", "planner.force_lead_filter",
       "time constant of that rate's low-pass [s]"},
      {"--force-blend", "planner.force_blend",
       "the modulation's direction, 0 the slope normal of eq. (13), 1 the observed force's "
       "direction"},
      {"--modulation-onset", "planner.modulation_onset",
       "eq. (12) modulates above this fraction of F_th (1: the paper) [-]"},
      {"--recovery-time", "planner.recovery_time",
       "time constant of the return to the nominal plan [s] (0: off, the paper)"},
      {"--recovery-band", "planner.recovery_band",
       "the return acts below this fraction of F_th [-]"},
      {"--min-cut-area", "planner.min_cut_area",
       "deepen a plan that cuts less than this section of the scanned ground [m^2] (0: off, the "
       "paper)"},
      {"--tracking-relief", "planner.tracking_relief",
       "time constant that takes out the target's lead on the measured tooth while modulating "
       "[s] (0: off, the paper)"},
  };
  const auto overridden = [&overrides](std::initializer_list<const char*> fields) {
    for (const Override& o : overrides) {
      for (const char* f : fields) {
        if (o.given() && std::string(o.field) == f) return true;
      }
    }
    return false;
  };
  xcv::sim::EvalOptions options;
  app.add_option("--model", model_path, "model file (xcv-model v2 or v3)")->capture_default_str();
  app.add_option("--suite", suite_name, "default or quick")->capture_default_str();
  CLI::Option* cases_option =
      app.add_option("--cases", cases_arg, "only these cases of the suite (comma-separated)");
  app.add_option("--rounds", rounds,
                 "override the rounds per case (0: the suite's; at most " +
                     std::to_string(xcv::sim::kMaxRounds) + ")")
      ->check(xcv::tools::kInteger);
  app.add_option("-o,--output", report_path, "JSON report to write")
      ->capture_default_str()
      ->check(xcv::tools::kOutputPath);
  app.add_option("--traces", traces_path, "HDF5 file of traces to write (none if empty)");
  app.add_option("--hold", options.hold_time, "hold after the dig for weighing [s]")
      ->capture_default_str()
      ->check(xcv::tools::InRange(0.0, xcv::sim::EvalOptions::kMaxHoldTime));
  app.add_flag("--bucket-rule", options.planner.bucket_rule,
               "bucket angle by the Sec. III-C rule even when the model carries the experts' "
               "bucket schedule (default: the schedule if the model has one)");
  app.add_option("--min-cut-depth-factor", options.planner.min_cut_depth_factor,
                 "the minimum cut's offset lowers each plan point by at most this many times "
                 "its depth below the scan (PlannerOptions::min_cut_depth_factor; 1: at most "
                 "twice as deep)")
      ->capture_default_str()
      ->check(xcv::tools::InRange(1.0, xcv::PlannerOptions::kMaxMinCutDepthFactor));
  bool start_as_predicted = false;
  app.add_flag("--start-as-predicted", start_as_predicted,
               "start at p0(T) as the start model predicts it, above or below the scanned surface "
               "(default: on the scanned surface)");
  app.add_flag("--feedforward", options.rate_feedforward,
               "pass the planner's joint-target rate to the machine's joint controller as a "
               "feed-forward (default: position targets only)");
  app.add_option("--expert-terrains", options.expert_terrains,
                 "directory of the data set's dig logs (e.g. data/logs): each round of a "
                 "training terrain starts from the terrain its expert had that round (session "
                 "1), so planner and expert dig the same ground");  // a missing one: exit 1
  app.footer(
      "The \"override the model's\" options take the model file's ranges (docs/model_format.md: "
      "c1, c2 in [0, 1000], force_lead and force_lead_filter in [0, 1] s, ...); a value outside "
      "one is refused with the range named.");
  for (Override& o : overrides) {
    o.option = app.add_option(o.flag, o.value,
                              std::string("override the model's ") + o.field + ": " + o.help)
                   ->check(xcv::tools::kFinite);  // "" was 0: the modulation off
  }
  app.add_option("--pressure-noise", options.machine.pressure_noise,
                 "sigma of the simulated cylinder-pressure sensors' noise [Pa] (robustness of "
                 "the observer and the force lead)")
      ->capture_default_str()
      ->check(xcv::tools::InRange(0.0, xcv::sim::MachineSimOptions::kMaxPressureNoise));
  app.add_option("--pressure-offset", options.machine.pressure_offset,
                 "sigma of a constant offset on each simulated pressure sensor [Pa], the same "
                 "six offsets for every round of a case (robustness to sensor calibration)")
      ->capture_default_str()
      ->check(xcv::tools::InRange(0.0, xcv::sim::MachineSimOptions::kMaxPressureNoise));
  app.add_option("--angle-offset", options.machine.angle_offset,
                 "sigma of a constant offset on each simulated IMU angle [rad], the same three "
                 "offsets for every round of a case (robustness to IMU calibration)")
      ->capture_default_str()
      ->check(xcv::tools::InRange(0.0, 0.1));
  double command_delay = 0.0;
  app.add_option("--command-delay", command_delay,
                 "the joint targets reach the simulated machine's controller this much later "
                 "than the loop's own period [s], a multiple of the 0.01 s period up to 0.2 s "
                 "(robustness to the bus and valve delays of a real machine)")
      ->capture_default_str()
      ->check(CLI::Validator(
          [&options](std::string& text) -> std::string {
            const double period = options.machine.control_period;
            const double max = xcv::sim::EvalOptions::kMaxCommandDelay * period;
            double v = 0.0;
            try {
              v = std::stod(text);
            } catch (const std::exception&) {
              return "not a number: " + text;
            }
            const double n = std::round(v / period);
            if (v >= 0.0 && v <= max + 1e-12 && std::abs(v - n * period) <= 1e-9) return "";
            char why[96];
            std::snprintf(why, sizeof why, "must be a multiple of %g s in [0, %g] s: ", period,
                          max);
            return why + text;
          },
          "SECONDS"));
  app.add_option("--valve-lag", options.machine.valve_time_constant,
                 "time constant of the simulated valve spools behind the machine's joint "
                 "controller [s] (0: none; robustness to a slower hydraulic response)")
      ->capture_default_str()
      ->check(xcv::tools::InRange(0.0, 1.0));
  app.add_option("--rate-filter", options.rate_filter,
                 "feed the planner rates from the simulated IMU angles through a first-order "
                 "low pass at this cut-off [Hz] instead of the gyros (a machine without gyros; "
                 "0: the gyros)")
      ->capture_default_str()
      ->check(xcv::tools::InRange(0.0, xcv::AngleRateFilter::kMaxCutoff));
  CLI::Option* tare = app.add_flag(
      "--tare", options.tare,
      "weigh the payload against the empty bucket: after the loaded hold the bucket is "
      "dumped at the held pose and weighed empty there for another --hold");
  app.add_option("--tare-return-error", options.tare_return_error,
                 "with --tare: weigh the empty bucket this far [rad] off the loaded pose, on "
                 "every absolute joint angle (a machine that dumps elsewhere and comes back); "
                 "beyond the weigher's 0.02 rad the round is not weighed")
      ->capture_default_str()
      ->check(xcv::tools::InRange(-xcv::sim::EvalOptions::kMaxTareReturnError,
                                  xcv::sim::EvalOptions::kMaxTareReturnError))
      ->needs(tare);
  app.add_flag("--list", list, "list the suite's cases and exit");
  app.add_flag("-q,--quiet", quiet, "no progress lines");
  if (const int rc = xcv::tools::ParseCommandLine(app, argc, argv); rc >= 0) return rc;
  options.planner.start_on_surface = !start_as_predicted;
  options.command_delay =
      static_cast<int>(std::lround(command_delay / options.machine.control_period));
  if (std::string why; !options.IsValid(&why)) {  // named by option, before the first round
    return xcv::tools::OptionError(
        "xcv-eval", xcv::tools::NameOption(why, {{"hold_time", "--hold"},
                                                 {"command_delay", "--command-delay"},
                                                 {"tare_return_error", "--tare-return-error"},
                                                 {"rate_filter", "--rate-filter"},
                                                 {"pressure_noise", "--pressure-noise"},
                                                 {"pressure_offset", "--pressure-offset"},
                                                 {"angle_offset", "--angle-offset"},
                                                 {"valve_time_constant", "--valve-lag"}}));
  }
  // Pa, not MPa or bar: "--pressure-offset 0.1" (the docs' "sigma 0.1 MPa") ran as 0.1 Pa.
  for (const auto& [flag, value] :
       {std::pair{"--pressure-noise", options.machine.pressure_noise},
        std::pair{"--pressure-offset", options.machine.pressure_offset}}) {
    if (value > 0.0 && value < 1e3) {
      std::fprintf(stderr,
                   "xcv-eval: warning: %s %g is %g Pa, less than a pressure sensor resolves (in "
                   "Pa: 0.1 MPa is 1e5)\n",
                   flag, value, value);
    }
  }

  std::vector<xcv::sim::EvalCase> suite;
  if (suite_name == "default") {
    suite = xcv::sim::DefaultSuite();
  } else if (suite_name == "quick") {
    suite = xcv::sim::QuickSuite();
  } else {
    return xcv::tools::OptionError("xcv-eval",
                                   "--suite: unknown \"" + suite_name + "\" (default, quick)");
  }
  if (cases_option->count() > 0) {
    std::vector<xcv::sim::EvalCase> picked;
    if (xcv::Status st = xcv::sim::SelectCases(suite, suite_name, cases_arg, &picked); !st.ok()) {
      return xcv::tools::OptionError("xcv-eval", st.message());
    }
    suite = std::move(picked);
  }
  if (rounds < 0 || rounds > xcv::sim::kMaxRounds) {
    return xcv::tools::OptionError(
        "xcv-eval", "--rounds: must be in [0, " + std::to_string(xcv::sim::kMaxRounds) + "]");
  }
  if (rounds > 0) {
    for (auto& c : suite) c.rounds = rounds;
  }
  if (list) {  // the cases --cases picked and --rounds set (it listed the
               // whole suite)
    for (const auto& c : suite) {
      std::printf("%-10s %d rounds, %s soil: %s\n", c.name.c_str(), c.rounds, c.soil.c_str(),
                  c.description.c_str());
    }
    return 0;
  }
  options.traces = !traces_path.empty();
  // The outputs are checked before the run: a bad path fails now, not after the suite.
  std::vector<xcv::offline::ToolFile> inputs = {{"--model", model_path}};
  std::vector<std::string> expert_logs;
  if (!options.expert_terrains.empty()) {
    if (xcv::Status st = xcv::offline::ExpandLogInputs({options.expert_terrains}, &expert_logs);
        !st.ok()) {
      return Fail("--expert-terrains: " + st.ToString());
    }
  }
  for (const std::string& log : expert_logs) inputs.push_back({"--expert-terrains", log});
  inputs.push_back({"--expert-terrains", options.expert_terrains});  // the directory
  if (xcv::Status st =
          xcv::offline::CheckOutputPaths(inputs, {{"-o", report_path}, {"--traces", traces_path}});
      !st.ok()) {
    return Fail(st.message());
  }
  for (const std::string* out : {&report_path, &traces_path}) {
    if (out->empty()) continue;
    if (xcv::Status st = xcv::offline::PrepareOutputFile(*out); !st.ok()) {
      return Fail(st.ToString());
    }
  }

  xcv::Model model;
  if (xcv::Status st = xcv::ReadModel(model_path, &model); !st.ok()) {
    // The default is the main job's output: on a fresh checkout, say where a model is.
    const bool default_missing =
        model_path == kDefaultModel && st.code() == xcv::StatusCode::kNotFound;
    return Fail(st.ToString() + (default_missing ? " (scripts/run.sh writes it; the shipped "
                                                   "model: --model models/dx380lc.json)"
                                                 : ""));
  }
  std::vector<xcv::sim::ModelOverride> given;
  for (const Override& o : overrides) {
    if (o.given()) given.push_back({o.flag, o.field, o.value});
  }
  if (xcv::Status st = xcv::sim::ApplyModelOverrides(given, &model); !st.ok()) {
    return xcv::tools::OptionError("xcv-eval", st.message());
  }
  // The library names EvalOptions' field; the user gave the option.
  const auto name_option = [](const xcv::Status& st) {
    return std::string(xcv::StatusCodeName(st.code())) + ": " +
           xcv::tools::NameOption(st.message(), {{"expert_terrains", "--expert-terrains"}});
  };
  // Every expert log the suite will read, before the first case runs.
  if (xcv::Status st = xcv::sim::CheckExpertTerrains(model.machine, suite, options); !st.ok()) {
    return Fail(name_option(st));
  }
  const bool coupling_overridden = overridden({"dmp.c1", "dmp.c2"});
  const bool planner_overridden =
      overridden({"planner.force_lead", "planner.force_lead_filter", "planner.force_blend",
                  "planner.modulation_onset", "planner.recovery_time", "planner.recovery_band",
                  "planner.min_cut_area", "planner.tracking_relief"});
  if (!quiet) {
    std::printf("xcv-eval: coupling c1 = %g, c2 = %g%s; dig %g s%s\n", model.trajectory.dmp.c1,
                model.trajectory.dmp.c2, coupling_overridden ? " (overridden)" : "",
                model.trajectory.dmp.tau, overridden({"dmp.tau"}) ? " (overridden)" : "");
    std::printf(
        "xcv-eval: force lead %g s, filter %g s, force blend %g, onset %g x F_th, recovery %g s "
        "below %g x F_th, min cut area %g m^2, tracking relief %g s%s\n",
        model.planner.force_lead, model.planner.force_lead_filter, model.planner.force_blend,
        model.planner.modulation_onset, model.planner.recovery_time, model.planner.recovery_band,
        model.planner.min_cut_area, model.planner.tracking_relief,
        planner_overridden ? " (overridden)" : "");
    std::printf("xcv-eval: %s (%s), %zu cases, nominal and modulated\n", model_path.c_str(),
                model.provenance.description.c_str(), suite.size());
    std::fflush(stdout);
  }
  auto progress = [&](const std::string& line) {
    if (quiet) return;
    std::printf("xcv-eval:   %s\n", line.c_str());
    std::fflush(stdout);
  };

  std::vector<xcv::sim::EvalComparison> results;
  for (std::size_t i = 0; i < suite.size(); ++i) {
    const xcv::sim::EvalCase& c = suite[i];
    if (!quiet) {
      std::printf("xcv-eval: [%zu/%zu] %s: %s\n", i + 1, suite.size(), c.name.c_str(),
                  c.description.c_str());
      std::fflush(stdout);
    }
    xcv::sim::EvalComparison cmp;
    cmp.case_name = c.name;
    cmp.training_like = c.training_like;
    cmp.clean = c.clean();
    xcv::Status st = xcv::sim::RunEvalCase(model, c, false, options, &cmp.nominal, progress);
    if (st.ok()) st = xcv::sim::RunEvalCase(model, c, true, options, &cmp.modulated, progress);
    if (!st.ok()) return Fail(name_option(st));
    results.push_back(std::move(cmp));
  }

  const std::vector<xcv::sim::EvalCheck> checks = xcv::sim::CheckTargets(results);
  std::printf("\n%s\n", xcv::sim::EvalTable(results).c_str());
  int failed = 0;
  for (const auto& k : checks) {
    if (!k.pass) {
      ++failed;
      std::printf("target missed: %-8s %s = %.3f (bound %.2f)\n", k.case_name.c_str(),
                  k.target.c_str(), k.value, k.bound);
    }
  }
  std::printf("targets: %zu checked, %d missed\n", checks.size(), failed);

  xcv::Json report = xcv::sim::EvalReportToJson(results, checks);
  report["model"] = {{"path", model_path}, {"description", model.provenance.description}};
  report["suite"] = suite_name;
  report["rate_feedforward"] = options.rate_feedforward;
  report["start_as_predicted"] = !options.planner.start_on_surface;
  report["min_cut_depth_factor"] = options.planner.min_cut_depth_factor;
  report["bucket_angle"] =
      options.planner.bucket_rule || model.trajectory.bucket_schedule.empty() ? "rule" : "schedule";
  report["expert_terrains"] = options.expert_terrains;  // empty: the planner's own rounds
  report["coupling"] = {{"c1", model.trajectory.dmp.c1},
                        {"c2", model.trajectory.dmp.c2},
                        {"overridden", coupling_overridden}};
  report["tau"] = {{"tau", model.trajectory.dmp.tau}, {"overridden", overridden({"dmp.tau"})}};
  report["force_lead"] = {
      {"lead", model.planner.force_lead},
      {"filter", model.planner.force_lead_filter},
      {"overridden", overridden({"planner.force_lead", "planner.force_lead_filter"})}};
  report["force_blend"] = {{"blend", model.planner.force_blend},
                           {"overridden", overridden({"planner.force_blend"})}};
  report["modulation_onset"] = {{"onset", model.planner.modulation_onset},
                                {"overridden", overridden({"planner.modulation_onset"})}};
  report["recovery"] = {
      {"time", model.planner.recovery_time},
      {"band", model.planner.recovery_band},
      {"overridden", overridden({"planner.recovery_time", "planner.recovery_band"})}};
  report["min_cut_area"] = {{"area", model.planner.min_cut_area},
                            {"overridden", overridden({"planner.min_cut_area"})}};
  report["tracking_relief"] = {{"time", model.planner.tracking_relief},
                               {"overridden", overridden({"planner.tracking_relief"})}};
  report["pressure_noise"] = options.machine.pressure_noise;
  report["pressure_offset"] = options.machine.pressure_offset;
  report["angle_offset"] = options.machine.angle_offset;
  report["command_delay"] = options.command_delay * options.machine.control_period;
  report["valve_lag"] = options.machine.valve_time_constant;
  report["tare"] = options.tare;
  report["tare_return_error"] = options.tare_return_error;
  report["rate_filter"] = options.rate_filter;
  // The report and the traces together, or neither.
  std::vector<xcv::FileContent> files = {{report_path, xcv::DumpJson(report, 1) + "\n"}};
  if (!traces_path.empty()) {
    files.emplace_back(traces_path, "");
    if (xcv::Status st = xcv::sim::EvalTracesImage(traces_path, results, &files.back().second);
        !st.ok()) {
      return Fail(st.ToString());
    }
  }
  if (xcv::Status st = xcv::offline::WriteOutputFiles(files); !st.ok()) return Fail(st.ToString());
  for (const xcv::FileContent& f : files) std::printf("wrote %s\n", f.first.c_str());
  return 0;
}
