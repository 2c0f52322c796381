// xcv-identify: identify the 15 base parameters of the front's dynamics from excitation logs
// (weighted least squares, then Ceres with a robust loss and bounds) and write the
// dynamics-parameter file the momentum observer uses, plus a JSON report.
// `xcv-identify replay` runs the momentum observer with such a file over dig logs and writes the
// estimated force per cycle into a derived HDF5 file (xcv/offline/force_trace.h).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "xcv/offline/force_trace.h"
#include "xcv/offline/identify.h"
#include "xcv/offline/tool_checks.h"
#include "xcv/types.h"

#include "command_line.h"

namespace {

int Fail(const std::string& msg) { return xcv::tools::RunError("xcv-identify", msg); }

// Per-cycle table of a replay, and the means over the cycles with truth.
void PrintReplaySummary(const xcv::offline::ReplayResult& r) {
  std::printf("\n%-32s %6s %5s %4s %9s %9s %9s %9s %9s\n", "cycle", "N", "rej", "gap", "peak kN",
              "|F| rms%", "dir rms", "dir max", "payload%");
  double mag = 0.0, dir = 0.0, pay = 0.0, mag_max = 0.0, dir_max = 0.0;
  int with_truth = 0, weighed = 0;
  for (std::size_t i = 0; i < r.cycles.size(); ++i) {
    const xcv::offline::ReplayCycleReport& c = r.cycles[i];
    const xcv::offline::ForceTraceErrors& e = c.errors;
    std::printf("%-32s %6d %5d %4d", c.name.c_str(), c.samples, c.rejected, c.gaps);
    if (c.has_truth) {
      std::printf(" %9.1f %9.2f %9.2f %9.2f", e.peak_force / 1e3, e.magnitude_percent,
                  e.direction_rms_deg, e.direction_max_deg);
      mag += e.magnitude_percent;
      dir += e.direction_rms_deg;
      mag_max = std::max(mag_max, e.magnitude_percent);
      dir_max = std::max(dir_max, e.direction_rms_deg);
      ++with_truth;
    } else {
      std::printf(" %9s %9s %9s %9s", "-", "-", "-", "-");
    }
    if (e.has_payload_truth) {
      std::printf(" %+9.2f\n", e.payload_percent);
      pay += std::abs(e.payload_percent);
      ++weighed;
    } else if (r.traces[i].payload.weighed) {
      std::printf(" %6.0f kg\n", r.traces[i].payload.mass);
    } else {
      std::printf(" %9s\n", "-");
    }
  }
  if (with_truth > 0) {
    std::printf(
        "mean over %d cycles with truth: |F| RMS error %.2f %% of peak (max %.2f), direction RMS "
        "%.2f deg (max %.2f)",
        with_truth, mag / with_truth, mag_max, dir / with_truth, dir_max);
    if (weighed > 0) std::printf(", payload |error| %.2f %% of rated", pay / weighed);
    std::printf("\n");
  }
  std::printf("replay %.1f ms for %zu cycles, %.2f s in all\n", 1e3 * r.replay_seconds,
              r.cycles.size(), r.total_seconds);
}

}  // namespace

int main(int argc, char** argv) {
  xcv::offline::RemoveTemporaryFilesOnSignal();
  CLI::App app{
      "xcv-identify: identify the rigid-body and friction base parameters of the excavator\n"
      "front (boom, arm, bucket; 15 parameters of eq. 6, see xcv/dynamics.h) from free-motion\n"
      "excitation cycles of xcv-log files (dig cycles in the inputs are skipped).\n"
      "Each cycle is resampled onto a uniform grid; angles, gyro rates and the torque from the\n"
      "pressures are low-pass filtered forward and backward (zero phase); accelerations come\n"
      "from central differences; samples at the relief pressure are excluded. A weighted\n"
      "least-squares fit (condition number and parameter standard deviations reported) starts\n"
      "a Ceres refinement with a robust loss over physically consistent link parameters\n"
      "(masses and inertias bounded positive, friction >= 0). The last --holdout excitation\n"
      "cycles are kept out of the fit and used to report the torque prediction error.\n"
      "Writes the parameter file (xcv-dynamics v1, with provenance) and a JSON report, both\n"
      "atomically; on any failure nothing is written and the exit code is 1.\n"
      "Details: docs/identification.md."};
  app.set_version_flag("--version", std::string("xcv-identify ") + XCV_VERSION);
  xcv::offline::IdentifyRequest req;
  req.logs = {"data/logs/excitation.h5"};
  req.machine_path = "data/machine_dx380lc.json";
  req.params_out = "out/dynamics.json";
  req.report_out = "out/identify_report.json";
  xcv::offline::IdentifyOptions& o = req.options;
  std::string loss = xcv::offline::RobustLossName(o.loss);
  bool quiet = false;
  app.add_option("--logs", req.logs,
                 "excitation log files (xcv-log v1) or directories of *.h5 logs")
      ->capture_default_str();
  app.add_option("--machine", req.machine_path, "machine config (JSON)")->capture_default_str();
  app.add_option("-o,--output", req.params_out, "dynamics-parameter file to write (\"\" for none)")
      ->capture_default_str();
  app.add_option("--report", req.report_out, "JSON report to write (\"\" for none)")
      ->capture_default_str();
  app.add_option("--holdout", o.holdout,
                 "number of excitation cycles (the last ones) held out of the fit for the "
                 "prediction-error report")
      ->capture_default_str()
      ->check(xcv::tools::kNonNegative);
  app.add_option("--cutoff", o.cutoff,
                 "low-pass cut-off [Hz] (zero-phase Butterworth, order 2), in [0.01, --rate / 2)")
      ->capture_default_str()
      ->check(xcv::tools::kPositive);
  app.add_option("--rate", o.sample_rate, "resampling rate [Hz]")
      ->capture_default_str()
      ->check(xcv::tools::InRange(1.0, xcv::offline::kMaxResampleRate));
  app.add_option("--trim", o.trim, "seconds dropped at each end of a cycle")
      ->capture_default_str()
      ->check(xcv::tools::InRange(0.0, 3600.0));
  app.add_option("--loss", loss, "robust loss of the Ceres refinement")
      ->capture_default_str()
      ->check(CLI::IsMember({"huber", "cauchy", "none"}));
  app.add_option("--loss-scale", o.loss_scale,
                 "robust-loss scale in units of the robust sigma of the least-squares residuals, "
                 "in (0, 1000]")
      ->capture_default_str()
      ->check(xcv::tools::kPositive);
  app.add_option("--max-iterations", o.max_iterations, "Ceres iterations")
      ->capture_default_str()
      ->check(xcv::tools::kPositive);
  app.add_option("--max-condition", o.max_condition,
                 "largest accepted condition number of the scaled regressor, in (1, 1e8]")
      ->capture_default_str()
      ->check(xcv::tools::kFinite);
  app.add_option("--max-saturated", o.max_saturated_fraction,
                 "largest fraction of training samples that may be excluded for saturated "
                 "pressures")
      ->capture_default_str()
      ->check(xcv::tools::InRange(0.0, 1.0));
  bool angle_rates = false, base_parameters = false;
  app.add_flag("--angle-rates", angle_rates,
               "differentiate the filtered angles for the rates even if the log has gyro rates");
  app.add_flag("--base-parameters", base_parameters,
               "refine the 15 base parameters with bounds on pivot inertias and friction only "
               "(instead of physically consistent link parameters); fails if the result is not "
               "physical");
  app.add_option("--created", req.provenance.created,
                 "provenance time stamp (ISO 8601 UTC; default: now)")
      ->check(xcv::tools::kUtcTimestamp);
  app.add_flag("-q,--quiet", quiet, "no progress lines");

  // --- replay mode ---
  CLI::App* replay = app.add_subcommand(
      "replay",
      "Replay the momentum observer (eq. 7) with an identified xcv-dynamics file over the dig\n"
      "cycles of xcv-log files and write the estimated force per cycle (time, f_ext = (Fx, Fy,\n"
      "moment), F_xcv, observer status, payload at the final held pose) to a derived HDF5 file\n"
      "(xcv-force-trace v1, docs/log_schema.md). Excitation cycles are skipped. Where a log\n"
      "has truth/soil_force, the per-cycle magnitude and direction errors are printed.\n"
      "On any failure nothing is written and the exit code is 1.");
  xcv::offline::ReplayRequest rr;
  rr.machine_path = "data/machine_dx380lc.json";
  rr.dynamics_path = "out/dynamics.json";
  rr.output = "out/forces.h5";
  xcv::offline::ReplayOptions& ro = rr.options;
  double bandwidth = ro.observer.gain(0) / (2.0 * xcv::kPi);
  bool replay_angle_rates = false;
  replay->add_option("logs", rr.logs, "dig log files (xcv-log v1) or directories of *.h5 logs")
      ->required();
  replay->add_option("--dynamics", rr.dynamics_path, "dynamics-parameter file (xcv-dynamics v1)")
      ->capture_default_str();
  replay->add_option("--machine", rr.machine_path, "machine config (JSON)")->capture_default_str();
  replay->add_option("-o,--output", rr.output, "force-trace file to write (\"\" for none)")
      ->capture_default_str();
  replay
      ->add_option("--bandwidth", bandwidth,
                   "observer bandwidth K0 / 2 pi [Hz], the same for every joint; with tustin at "
                   "most 1 / (2 pi --max-dt)")
      ->capture_default_str()
      ->check(xcv::tools::ObserverBandwidth(false));
  std::string discretisation = xcv::ObserverDiscretisationName(ro.observer.discretisation);
  replay
      ->add_option("--discretisation", discretisation,
                   "tustin (readings are values at their time stamps) or period_mean (pressures "
                   "are means over the preceding period; exact zero-order hold)")
      ->capture_default_str()
      ->check(CLI::IsMember({"tustin", "period_mean"}));
  replay
      ->add_option("--max-dt", ro.observer.max_dt,
                   "largest accepted time step [s]; longer gaps restart the observer")
      ->capture_default_str()
      ->check(xcv::tools::InRange(0.01, 1.0));  // at least the 100 Hz period
  replay
      ->add_option("--payload-window", ro.payload_window,
                   "samples averaged for the payload at the final held pose")
      ->capture_default_str()
      ->check(xcv::tools::InRange(1, 512));
  replay
      ->add_option("--payload-settle", ro.payload_settle,
                   "wait after the last moving sample before weighing [s]")
      ->capture_default_str()
      ->check(xcv::tools::InRange(0.0, 60.0));  // 1e300: no cycle weighed, without a word
  replay->add_flag("--angle-rates", replay_angle_rates,
                   "rates from central differences of the logged angles even if the log has "
                   "gyro rates");
  replay
      ->add_option("--created", rr.provenance.created,
                   "provenance time stamp (ISO 8601 UTC; default: now)")
      ->check(xcv::tools::kUtcTimestamp);
  replay->add_flag("-q,--quiet", quiet, "no progress lines");
  app.require_subcommand(0, 1);
  if (const int rc = xcv::tools::ParseCommandLine(app, argc, argv); rc >= 0) return rc;

  if (*replay) {
    ro.observer.gain.setConstant(2.0 * xcv::kPi * bandwidth);
    if (!xcv::ParseObserverDiscretisation(discretisation, &ro.observer.discretisation)) {
      return xcv::tools::OptionError("xcv-identify", "--discretisation: unknown " + discretisation);
    }
    if (std::string why; !ro.IsValid(&why)) {
      return xcv::tools::OptionError(
          "xcv-identify", xcv::tools::NameOption(why, {{"observer.gain", "--bandwidth, --max-dt"},
                                                       {"observer.max_dt", "--max-dt"},
                                                       {"payload_window", "--payload-window"},
                                                       {"payload_settle", "--payload-settle"}}));
    }
    ro.use_logged_rates = !replay_angle_rates;
    rr.provenance.tool = "xcv-identify replay";
    rr.provenance.tool_version = XCV_VERSION;
    if (!quiet) {
      rr.progress = [](const std::string& line) {
        std::printf("xcv-identify replay: %s\n", line.c_str());
      };
    }
    xcv::offline::ReplayResult result;
    const xcv::Status st = xcv::offline::RunReplay(rr, &result);
    if (!st.ok()) return Fail(st.ToString() + " (no force-trace file written)");
    if (!quiet) PrintReplaySummary(result);
    return 0;
  }

  if (req.params_out.empty() && req.report_out.empty()) {  // as xcv-eval -o '': a bad command line
    return xcv::tools::OptionError("xcv-identify",
                                   "no output path given (-o and --report are both empty)");
  }
  if (!xcv::offline::ParseRobustLoss(loss, &o.loss)) {
    return xcv::tools::OptionError("xcv-identify", "--loss: unknown " + loss);
  }
  if (std::string why; !o.IsValid(&why)) {
    return xcv::tools::OptionError(
        "xcv-identify", xcv::tools::NameOption(why, {{"sample_rate", "--rate"},
                                                     {"cutoff", "--cutoff"},
                                                     {"trim", "--trim"},
                                                     {"holdout", "--holdout"},
                                                     {"max_saturated_fraction", "--max-saturated"},
                                                     {"max_condition", "--max-condition"},
                                                     {"loss_scale", "--loss-scale"},
                                                     {"max_iterations", "--max-iterations"}}));
  }
  o.use_measured_rates = !angle_rates;
  o.physical_consistency = !base_parameters;
  req.provenance.tool = "xcv-identify";
  req.provenance.tool_version = XCV_VERSION;
  if (!quiet) {
    req.progress = [](const std::string& line) { std::printf("xcv-identify: %s\n", line.c_str()); };
  }
  xcv::offline::IdentifyResult result;
  const xcv::Status st = xcv::offline::RunIdentify(req, &result);
  if (!st.ok()) return Fail(st.ToString() + " (no parameter file written)");
  // A usable but unconverged refinement is written (the report records its termination); say
  // so even with -q: it was silent.
  if (result.ceres.termination != "CONVERGENCE") {
    std::fprintf(stderr,
                 "xcv-identify: warning: the Ceres refinement stopped with %s after %d iterations "
                 "(--max-iterations %d): the parameters written are its last iterate\n",
                 result.ceres.termination.c_str(), result.ceres.iterations, o.max_iterations);
  }
  return 0;
}
