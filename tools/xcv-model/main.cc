// xcv-model: check a model file, build one from a draft and a machine config, or run its
// planner in shadow mode over recorded dig logs.
#include <algorithm>
#include <cstdio>
#include <string>

#include <CLI/CLI.hpp>

#include "xcv/angle_rates.h"
#include "xcv/machine_config.h"
#include "xcv/model_file.h"
#include "xcv/offline/model_draft.h"
#include "xcv/offline/shadow.h"
#include "xcv/offline/tool_checks.h"

#include "command_line.h"

namespace {

int Fail(const xcv::Status& st) { return xcv::tools::RunError("xcv-model", st.ToString()); }

void PrintSummary(const std::string& path, const xcv::Model& m) {
  const auto& t = m.trajectory;
  constexpr double kDeg = 57.29577951308232;
  std::printf(
      "%s: ok (format xcv-model %d; digest, %zu MLP, 1 rollout, %zu force-threshold and %zu "
      "observer test vectors verified)\n",
      path.c_str(), xcv::kModelVersion, m.mlp_vectors.size(), m.force_threshold_vectors.size(),
      m.observer_vector.size());
  std::printf("  machine      %s\n", m.machine.name.c_str());
  std::printf(
      "  dmp          tau %.3g s, dt %.3g s (%d steps), alpha_y %.4g, beta_y %.4g, "
      "alpha_s %.4g, c1 %.4g, c2 %.4g\n",
      t.dmp.tau, t.dmp.dt, t.dmp.NominalSteps(), t.dmp.alpha_y, t.dmp.beta_y, t.dmp.alpha_s,
      t.dmp.c1, t.dmp.c2);
  std::printf("  goal         (%.3f, %.3f) m, radius %.3f m\n", t.goal.x(), t.goal.y(),
              t.goal_radius);
  std::printf("  task range   slope %.1f..%.1f deg, depth %.2f..%.2f m\n",
              t.task_range.slope_min * kDeg, t.task_range.slope_max * kDeg, t.task_range.depth_min,
              t.task_range.depth_max);
  std::printf("  mlp          3-64-16-2, activations %s/%s/linear\n",
              xcv::ActivationName(t.mlp.act1), xcv::ActivationName(t.mlp.act2));
  const auto& f = t.force_threshold;
  std::printf("  threshold    F_th = max(%.4g, %.4g + %.4g slope + %.4g depth) N\n", f.min,
              f.coefficients(0), f.coefficients(1), f.coefficients(2));
  const auto& b = t.bucket_schedule;
  if (b.empty()) {
    std::printf("  bucket       Sec. III-C rule (no bucket schedule)\n");
  } else {
    const xcv::TaskParams mid{0.5 * (t.task_range.slope_min + t.task_range.slope_max),
                              0.5 * (t.task_range.depth_min + t.task_range.depth_max)};
    std::printf("  bucket       schedule of %d knots, phi - th2 %.3f -> %.3f rad (mid-range T)\n",
                b.knots, b.Predict(0.0, mid), b.Predict(1.0, mid));
  }
  std::printf("  dynamics     %s (%s %s)\n", m.dynamics.provenance.method.c_str(),
              m.dynamics.provenance.tool.c_str(), m.dynamics.provenance.created.c_str());
  std::printf("  observer     gain %.4g/%.4g/%.4g 1/s, period %.3g s, max_dt %.3g s\n",
              m.observer.gain(0), m.observer.gain(1), m.observer.gain(2), m.observer.period,
              m.observer.max_dt);
  std::printf(
      "  planner      modulation %s, retreat above %.3g x F_th, sensor age <= %.3g s, bucket "
      "rate <= %.3g rad/s, force lead %.3g s (dF/dt filter %.3g s), force blend %.3g, "
      "modulation from %.3g x F_th, recovery %.3g s below %.3g x F_th, min cut area %.3g "
      "m^2\n",
      m.planner.modulation ? "on" : "off", m.planner.retreat_factor, m.planner.max_sensor_age,
      m.planner.max_bucket_rate, m.planner.force_lead, m.planner.force_lead_filter,
      m.planner.force_blend, m.planner.modulation_onset, m.planner.recovery_time,
      m.planner.recovery_band, m.planner.min_cut_area);
  std::printf("  provenance   %s %s, %s\n", m.provenance.tool.c_str(),
              m.provenance.tool_version.c_str(), m.provenance.created.c_str());
  std::printf("  description  %s\n", m.provenance.description.c_str());
}

}  // namespace

int main(int argc, char** argv) {
  xcv::offline::RemoveTemporaryFilesOnSignal();
  CLI::App app{
      "xcv-model: inspect and build xcv model files (JSON, format xcv-model v3; v2 files are read).\n"
      "A model file holds the machine config, DMP constants, common goal, shaping network,\n"
      "start-point and force-threshold models, dynamics parameters, observer and planner\n"
      "settings, provenance, a sha256 digest and test vectors that every loader re-computes.\n"
      "`build` gives a draft the machine's mass-prior dynamics; xcv-export puts identified\n"
      "ones in."};
  app.set_version_flag("--version", std::string("xcv-model ") + XCV_VERSION);
  app.require_subcommand(1);

  std::string check_path;
  CLI::App* check = app.add_subcommand(
      "check",
      "Load a model file with every check the on-board loader makes and summarise it. "
      "Exit 0 if it is sound, 1 otherwise.");
  check->add_option("model", check_path, "model file")->required();

  std::string draft_path, machine_path = "data/machine_dx380lc.json", out_path;
  CLI::App* build = app.add_subcommand(
      "build",
      "Build a model file from a draft (trajectory model JSON, format "
      "xcv-model-draft) and a machine config. The output is written atomically; an "
      "existing file is replaced only if the new model is complete and verified.");
  build->add_option("--draft", draft_path, "draft JSON, e.g. models/example_draft.json")
      ->required();
  build->add_option("--machine", machine_path, "machine config JSON")->capture_default_str();
  build->add_option("-o,--out", out_path, "model file to write")->required();
  std::string created;
  build
      ->add_option("--created", created,
                   "provenance time stamp (ISO 8601 UTC; default: now): the same inputs then "
                   "give byte-identical files")
      ->check(xcv::tools::kUtcTimestamp);

  xcv::offline::ShadowRequest shadow_req;
  shadow_req.report = "out/shadow_report.json";
  bool nominal = false, angle_rates = false, quiet = false;
  CLI::App* shadow = app.add_subcommand(
      "shadow",
      "Run the model's on-board planner in shadow mode over the dig cycles of xcv-log files\n"
      "(recorded on the machine, or xcv-sim's): Begin from each cycle's scan where the logged\n"
      "tooth enters the planner's ground, then a Step on every later logged sample, without\n"
      "commanding anything. Reports per cycle T, the start point and the nominal plan against\n"
      "the expert's tooth and path, how the dig ended (done, or the first fault or retreat\n"
      "with its reason and the sample's values), the observer's force against F_th and the\n"
      "step time on this computer. The planner is not in control: its modulated targets leave\n"
      "the expert's path (docs/shadow_mode.md). Faults are findings, not errors: exit 0 if every "
      "cycle ran and at least one reached Begin, 3 if none did (the report says why for each:\n"
      "nothing was shadowed), 1 on errors, 2 on a bad command line.");
  shadow->add_option("model", shadow_req.model_path, "model file")->required();
  shadow->add_option("logs", shadow_req.logs, "dig log files (xcv-log v1) or directories of logs")
      ->required();
  shadow->add_option("-o,--output", shadow_req.report, "JSON report to write (\"\" for none)")
      ->capture_default_str();
  shadow->add_option("--traces", shadow_req.traces,
                     "HDF5 file of the planner's output per sample (none if empty)");
  shadow->add_flag("--nominal", nominal, "modulation off (default: on, as the model says)");
  CLI::Option* angle_rates_flag = shadow->add_flag(
      "--angle-rates", angle_rates,
      "rates from central differences of the logged angles even if the log has "
      "gyro rates (too noisy for the observer: what a machine without gyros does)");
  shadow
      ->add_option("--rate-filter", shadow_req.options.rate_filter,
                   "rates from backward differences of the logged angles through a first-order "
                   "low pass at this cut-off [Hz] instead (causal: what a machine without gyros "
                   "can compute; 0: off)")
      ->capture_default_str()
      ->check(xcv::tools::InRange(0.0, xcv::AngleRateFilter::kMaxCutoff))
      ->excludes(angle_rates_flag);  // one source of rates (both were taken without a word)
  shadow
      ->add_option("--entry-height", shadow_req.options.entry_height,
                   "Begin where the tooth is first at most this far above the scanned ground [m]")
      ->capture_default_str()
      ->check(xcv::tools::InRange(-1.0, 1.0));
  shadow->add_flag("-q,--quiet", quiet, "no progress lines");

  if (const int rc = xcv::tools::ParseCommandLine(app, argc, argv); rc >= 0) return rc;

  if (*shadow) {
    shadow_req.options.modulation = !nominal;
    shadow_req.options.use_logged_rates = !angle_rates;
    if (!quiet) {
      shadow_req.progress = [](const std::string& line) {
        std::printf("xcv-model shadow: %s\n", line.c_str());
        std::fflush(stdout);
      };
    }
    xcv::offline::ShadowResult result;
    const xcv::Status st = xcv::offline::RunShadow(shadow_req, &result);
    if (!st.ok()) return Fail(st);
    std::printf(
        "xcv-model shadow: %zu dig cycles, %d begun: %d done, %d faults, %d retreats, %d still "
        "digging at the log's end\n",
        result.cycles.size(), result.begun, result.done, result.faults, result.retreats,
        result.unfinished);
    // Every cycle skipped before Begin (a Begin that faults is a finding): nothing was
    // shadowed (exit 0 before).
    const bool any_begin = std::any_of(result.cycles.begin(), result.cycles.end(),
                                       [](const auto& c) { return c.begin_index >= 0; });
    if (!any_begin) {
      std::fprintf(stderr,
                   "xcv-model shadow: no dig cycle reached Begin (each cycle's reason is in the "
                   "report, and above without -q): nothing was shadowed\n");
      return 3;
    }
    return 0;
  }

  if (*check) {
    xcv::Model model;
    const xcv::Status st = xcv::ReadModel(check_path, &model);
    if (!st.ok()) return Fail(st);
    PrintSummary(check_path, model);
    return 0;
  }

  xcv::Status st = xcv::offline::CheckOutputPaths(
      {{"--draft", draft_path}, {"--machine", machine_path}}, {{"-o", out_path}});
  if (st.ok()) st = xcv::offline::PrepareOutputFile(out_path);
  if (!st.ok()) return Fail(st);
  xcv::MachineConfig machine;
  st = xcv::LoadMachineConfig(machine_path, &machine);
  if (!st.ok()) return Fail(st);
  std::string draft_text;
  st = xcv::ReadTextFile(draft_path, &draft_text);
  if (!st.ok()) return Fail(st);
  xcv::Model model;
  st = xcv::offline::ModelFromDraft(draft_text, draft_path, machine, &model, created);
  if (!st.ok()) return Fail(st);
  st = xcv::WriteModel(out_path, model);
  if (!st.ok()) return Fail(st);
  std::printf("xcv-model: wrote %s\n", out_path.c_str());
  PrintSummary(out_path, model);
  return 0;
}
