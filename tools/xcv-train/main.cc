// xcv-train: learn the nominal-trajectory model (DMP + MLP shaping + common goal + start-point
// model, Sec. III of the paper) from expert dig logs and write the model file, a JSON report and
// the prepared training set.
#include <cstdio>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <unistd.h>

#include "xcv/offline/tool_checks.h"
#include "xcv/offline/train.h"

#include "command_line.h"

namespace {

int Fail(const std::string& msg) { return xcv::tools::RunError("xcv-train", msg); }

// One-line progress bar on a terminal, a line every 100 epochs otherwise.
void PrintEpoch(const xcv::offline::EpochStats& e, bool tty) {
  if (tty) {
    const int width = 30;
    const int filled = e.max_epochs > 0 ? width * e.epoch / e.max_epochs : width;
    std::string bar(static_cast<std::size_t>(filled), '#');
    bar.resize(static_cast<std::size_t>(width), '.');
    std::printf("\rxcv-train: [%s] epoch %5d/%d  train %.5f  validation %.5f%s", bar.c_str(),
                e.epoch, e.max_epochs, e.train_loss, e.validation_loss, e.improved ? " *" : "  ");
    std::fflush(stdout);
  } else if (e.epoch % 100 == 0 || e.epoch == 1) {
    std::printf("xcv-train: epoch %d/%d  train %.5f  validation %.5f\n", e.epoch, e.max_epochs,
                e.train_loss, e.validation_loss);
  }
}

}  // namespace

int main(int argc, char** argv) {
  xcv::offline::RemoveTemporaryFilesOnSignal();
  CLI::App app{
      "xcv-train: learn the expert-emulating nominal trajectory (Sec. III) from dig cycles of\n"
      "xcv-log files (excitation cycles are ignored). Per cycle: task parameters T = (slope,\n"
      "depth) from the LiDAR scan (eq. 8, the runtime's extractor); angles resampled to a\n"
      "uniform grid and filtered forward-backward; the dig phase from the tooth entering the\n"
      "scanned surface to the start of the swing, time-normalised to tau / dt steps (800 over\n"
      "8 s). Then the common goal of eq. 9 (NLopt), a smooth warp of each demo to it outside the\n"
      "soil, DMP shaping targets in the start->goal frame, the 3-64-16-2 network trained with\n"
      "Adam on the f-space error with held-out validation cycles and early stopping, and the\n"
      "start-point model p0(T). Per terrain the cycle of median depth is held out of every fit\n"
      "and reported separately. Writes the training set (HDF5), the report (JSON) and the model\n"
      "(xcv-model) atomically, the model last; on any failure nothing is written and the exit\n"
      "code is 1. Details: docs/training.md; plots: scripts/plot_training.py."};
  app.set_version_flag("--version", std::string("xcv-train ") + XCV_VERSION);
  xcv::offline::TrainRequest req;
  req.logs = {"data/logs"};
  req.machine_path = "data/machine_dx380lc.json";
  req.model_out = "out/trajectory.json";
  req.report_out = "out/train_report.json";
  req.training_set_out = "out/training_set.h5";
  xcv::offline::TrainOptions& o = req.options;
  std::vector<double> goal_box;
  bool quiet = false, no_holdout = false;
  app.add_option("logs", req.logs, "log files (xcv-log v1) or directories of *.h5 logs")
      ->capture_default_str();
  app.add_option("--machine", req.machine_path, "machine config (JSON)")->capture_default_str();
  app.add_option("-o,--output", req.model_out, "model file to write (xcv-model)")
      ->capture_default_str()
      ->check(xcv::tools::kOutputPath);
  app.add_option("--report", req.report_out, "JSON report to write (\"\" for none)")
      ->capture_default_str();
  app.add_option("--training-set", req.training_set_out,
                 "HDF5 training set and trajectories for plots (\"\" for none)")
      ->capture_default_str();
  app.add_option("--description", req.description, "provenance text for the model");
  app.add_option("--forces", req.force_traces,
                 "observer force traces of the same digs (xcv-identify replay) for the expert "
                 "force threshold F_th(T); without it the paper's 1.5e5 N is kept");
  app.add_option("--holdout", o.held_out,
                 "cycles held out of every fit (\"file.h5:id\" or \"id\"); default: per terrain "
                 "the cycle of median trench depth");
  app.add_flag("--no-holdout", no_holdout, "train on every cycle (no held-out figures)");
  app.add_option("--validation", o.validation,
                 "cycles for early stopping; default: the last training cycle of each terrain");
  app.add_option("--goal-box", goal_box,
                 "box of eq. 9: x_lo x_hi y_lo y_hi [m]; default: the demos' end points +- "
                 "--goal-margin")
      ->expected(4)
      ->check(xcv::tools::InRange(-100.0, 100.0));
  app.add_option("--goal-margin", o.goal_margin, "[m]")
      ->capture_default_str()
      ->check(xcv::tools::InRange(0.0, 10.0));
  app.add_option(
         "--rest-start", o.rest_start_time,
         "blend each demo's first seconds to start at rest like the DMP [s], below tau / 2; 0: off")
      ->capture_default_str()
      ->check(xcv::tools::kFinite);
  app.add_option("--cutoff", o.cutoff,
                 "low-pass cut-off of the angles [Hz], in [0.01, half the 100 Hz grid)")
      ->capture_default_str()
      ->check(xcv::tools::kPositive);
  app.add_option("--entry-height", o.entry_height,
                 "the dig starts when the tooth is this far above the scanned surface [m]")
      ->capture_default_str()
      ->check(xcv::tools::InRange(-1.0, 1.0));
  app.add_option("--tau", o.dmp.tau,
                 "duration of the normalised dig [s], >= 1 and at most 2000 steps of dmp.dt")
      ->capture_default_str()
      ->check(xcv::tools::kFinite);
  app.add_option(
         "--c1", o.dmp.c1,
         "coupling gain of the modulation at the velocity level, eq. (11) [m per unit "
         "C], in [0, 1000]; default the paper's (see docs/evaluation.md for what it does here)")
      ->capture_default_str()
      ->check(xcv::tools::kFinite);
  app.add_option("--c2", o.dmp.c2,
                 "coupling gain at the acceleration level, eq. (10), in [0, 1000]")
      ->capture_default_str()
      ->check(xcv::tools::kFinite);
  app.add_option("--bucket-knots", o.bucket_knots,
                 "knots of the experts' bucket schedule the planner follows (0: none, the "
                 "planner uses the Sec. III-C rule; docs/bucket_angle.md), 0 or 2 to 64")
      ->capture_default_str()
      ->check(xcv::tools::kInteger);
  app.add_option(
         "--min-cut-area", o.min_cut_area,
         "the model's planner.min_cut_area [m^2]: the planner deepens a plan that cuts "
         "less of the scanned ground; < 0: the experts' median cut, 0: off, else in [0.1, 10]")
      ->capture_default_str()
      ->check(xcv::tools::kFinite);
  app.add_option("--epochs", o.trainer.max_epochs, "maximum epochs, >= 1")
      ->capture_default_str()
      ->check(xcv::tools::kInteger);
  app.add_option("--patience", o.trainer.patience, "early-stopping patience [epochs], >= 0")
      ->capture_default_str()
      ->check(xcv::tools::kInteger);
  app.add_option("--batch", o.trainer.batch_size, "mini-batch size, 1 to 1048576")
      ->capture_default_str()
      ->check(xcv::tools::kInteger);
  app.add_option("--lr", o.trainer.adam.learning_rate, "Adam learning rate")
      ->capture_default_str()
      ->check(xcv::tools::InRange(0.0, 1.0, true));  // 10 trained a 0.63 m model, 1e300 "diverged"
  app.add_option("--weight-average", o.trainer.weight_average_decay,
                 "decay of the moving average of the weights that validation, early stopping "
                 "and the model use (per Adam step); 0: the live weights")
      ->capture_default_str()
      ->check(xcv::tools::InRange(0.0, 0.999999));
  app.add_option("--seed", o.trainer.seed, "seed of the initial weights and shuffles")
      ->capture_default_str()
      ->check(xcv::tools::kSeed);
  app.add_option("--created", req.created,
                 "provenance time stamp of the model (ISO 8601 UTC; default: now)")
      ->check(xcv::tools::kUtcTimestamp);
  app.add_flag("-q,--quiet", quiet, "no progress output");
  if (const int rc = xcv::tools::ParseCommandLine(app, argc, argv); rc >= 0) return rc;

  if (goal_box.size() == 4) {
    o.goal_bounds = {goal_box[0], goal_box[1], goal_box[2], goal_box[3]};
    std::string why;
    if (!o.goal_bounds.IsValid(&why)) {
      return xcv::tools::OptionError("xcv-train", "--goal-box: " + why);
    }
  }
  if (no_holdout) {
    if (!o.held_out.empty()) {
      return xcv::tools::OptionError("xcv-train", "--no-holdout: conflicts with --holdout");
    }
    o.default_holdout = false;
  }
  // The options' own checks, named by the option that sets each field ("--lr: must be finite and
  // > 0", not "options: trainer.adam.learning_rate: ...").
  if (std::string why; !o.IsValid(&why)) {
    return xcv::tools::OptionError(
        "xcv-train",
        xcv::tools::NameOption(why, {{"goal_margin", "--goal-margin"},
                                     {"rest_start_time", "--rest-start"},
                                     {"cutoff", "--cutoff"},
                                     {"entry_height", "--entry-height"},
                                     {"dmp.tau", "--tau"},
                                     {"dmp.c1", "--c1"},
                                     {"dmp.c2", "--c2"},
                                     {"bucket_knots", "--bucket-knots"},
                                     {"min_cut_area", "--min-cut-area"},
                                     {"trainer.max_epochs", "--epochs"},
                                     {"trainer.patience", "--patience"},
                                     {"trainer.batch_size", "--batch"},
                                     {"trainer.adam.learning_rate", "--lr"},
                                     {"trainer.weight_average_decay", "--weight-average"}}) +
            " (nothing written)");
  }
  const bool tty = isatty(fileno(stdout)) != 0;
  if (!quiet) {
    req.callbacks.message = [tty](const std::string& line) {
      std::printf("%sxcv-train: %s\n", tty ? "\r\033[K" : "", line.c_str());
    };
    req.callbacks.epoch = [tty](const xcv::offline::EpochStats& e) { PrintEpoch(e, tty); };
  }
  const xcv::Status st = xcv::offline::RunTrain(req, nullptr);
  if (!st.ok()) {
    // Outputs are replaced together or not at all (WriteFilesAtomic), unless putting one back
    // failed too: then the message names it.
    const bool partial = st.message().find(xcv::kFilesNotPutBack) != std::string::npos;
    return Fail(st.ToString() + (partial ? "" : " (nothing written)"));
  }
  return 0;
}
