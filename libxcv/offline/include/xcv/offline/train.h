// Learning the nominal-trajectory model of Sec. III from expert dig logs (xcv-train is its CLI;
// docs/training.md walks through every step with the figures on the shipped data).
//
// Pipeline, per dig cycle:
//  1. Terrain task parameters T = (slope, depth) from the cycle's LiDAR scan with the runtime's
//     code (xcv/dig_task.h over eq. 8 of xcv/terrain_features.h), the same the machine runs:
//     the slope of the ground beside the trench, the depth of the trench below it.
//  2. Angles unwrapped, resampled onto a uniform grid (default 100 Hz; longer gaps than max_gap
//     skip the cycle), smoothed by a zero-phase Butterworth low pass; tooth tip by forward
//     kinematics.
//  3. Dig phase: from the first grid sample where the tooth is at or below the scanned surface
//     (the trench's binned profile, linearly interpolated) to the start of the swing (the
//     swing angle leaves its initial value by swing_threshold).
//  4. Time normalisation: the dig phase resampled onto steps + 1 samples over tau (800 steps over
//     8 s by default), i.e. the time axis is stretched, the path is kept.
// Then over all demos:
//  5. Common goal p_g of eq. (9) (NLopt, common_goal.h) from the start points of the training
//     demos, in a box around the demos' end points.
//  6. Warping: each demo is moved smoothly to end at p_g by an offset that is zero while the
//     tooth is in the soil and grows with a quintic smoothstep from the last in-soil sample to
//     the end: p_w(k) = p(k) + w(k) (p_g - p(N)).
//  6b. Start at rest: the expert's tooth enters the soil moving, but the DMP (and the machine)
//     starts from rest. Without a correction a perfect h still leaves 0.05-0.10 m RMS error
//     (the lost initial velocity takes about a second to recover). The first rest_start_time of
//     each demo gets the offset o(t) = -v0 t (1 - t / T_b)^3 (v0: the demo's initial velocity):
//     zero velocity at t = 0, C2-continuous hand-over at T_b, at most 0.105 |v0| T_b off the path.
//  7. Shaping targets in each demo's start->goal frame (xcv/dmp.h): with local position y,
//     velocity v and acceleration a of the warped demo (central differences on the normalised
//     grid), f = tau^2 a - alpha_y (beta_y (g_l - y) - tau v), h = f / (D s), sample weight
//     (D s)^2, s = exp(-alpha_s t / tau). DESIGN.md section 4 calls the loss the f-space error;
//     it is that error in the network's normalised outputs (mlp_trainer.h): output k weighs
//     1 / output_std_k^2 more, about 3x more along the start->goal axis on the shipped data.
//  8. The MLP (s, slope, depth) -> h trained with mlp_trainer.h; validation cycles for early
//     stopping; held-out cycles take no part in any fit (goal, start model, network, range).
//  9. Start-point model p0(T): least squares, affine in (1, slope, depth).
// 10. Evaluation: each demo is re-planned with the model (TrajectoryModel::Rollout) from its own
//     start (shape error) and from the start model's prediction (what the machine would do).
//
// Set-up code: everything returns Status, may allocate, and never throws.
#pragma once

#include <functional>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "xcv/dig_task.h"
#include "xcv/json_io.h"
#include "xcv/machine_config.h"
#include "xcv/model_file.h"
#include "xcv/offline/common_goal.h"
#include "xcv/offline/force_trace.h"
#include "xcv/offline/log.h"
#include "xcv/offline/mlp_trainer.h"
#include "xcv/status.h"
#include "xcv/trajectory_model.h"

namespace xcv::offline {

/// Role of a demonstration cycle in training.
enum class DemoRole {
  kTrain,       ///< fits the goal, the start model, the network and the task range
  kValidation,  ///< as kTrain, but its samples only steer early stopping of the network
  kHeldOut,     ///< takes no part in any fit; evaluated only
};
/// "train", "validation", "held_out".
const char* DemoRoleName(DemoRole role) noexcept;

struct TrainOptions {
  // --- preprocessing
  double sample_rate = 100.0;      ///< uniform grid [Hz], <= kMaxResampleRate
  double cutoff = 3.0;             ///< zero-phase low pass on the angles [Hz], < sample_rate / 2
  double max_gap = 0.1;            ///< a longer gap between time stamps skips the cycle [s]
  double entry_height = 0.0;       ///< the tooth has entered when tip_y <= surface + this [m]
  double swing_threshold = 0.005;  ///< the swing starts when |swing - swing(0)| > this [rad]
  double min_dig_duration = 2.0;   ///< shorter dig phases skip the cycle [s]
  double max_dig_duration = 20.0;  ///< longer dig phases skip the cycle [s]
  /// A dig phase whose tooth path is shorter skips the cycle [m] (a frozen log: the shipped
  /// experts' paths are several metres; one frozen cycle among them took the model's training
  /// error from 0.09 to 0.15 m with exit 0).
  double min_dig_path = 1.0;
  /// DMP constants of the model; tau and dt fix the normalisation (tau / dt steps, <=
  /// kMaxPlanSteps).
  DmpParams dmp;
  /// Task parameters from the scan (xcv/dig_task.h: ground slope beside the trench, trench
  /// depth below it).
  DigTaskParams task;
  // --- common goal
  /// Box of eq. (9). If not valid (the default, all zero), the box around the end points of the
  /// training demos widened by goal_margin on every side is used.
  CommonGoalBounds goal_bounds;
  double goal_margin = 0.1;      ///< [m]
  double rest_start_time = 0.5;  ///< T_b of step 6b [s]; 0 disables
  // --- roles
  /// Cycles held out of every fit, by name ("<file>:<cycle id>" or the bare cycle id). Empty and
  /// default_holdout: per terrain label with at least 3 cycles, the one of median trench depth
  /// (lower median), so that held-out cycles lie inside the trained range.
  std::vector<std::string> held_out;
  bool default_holdout = true;
  /// Validation cycles (by name). Empty: the last non-held-out cycle of each terrain label that
  /// has at least three training cycles.
  std::vector<std::string> validation;
  // --- network
  /// validation_groups is set by TrainTrajectoryModel. Defaults chosen on the shipped data
  /// (docs/training.md): batches of 1024 at a learning rate of 5e-3 fit the training demos
  /// closer before the validation loss turns than 256 at 1e-3; early stopping on the moving
  /// average of the weights (decay 0.995, about 20 epochs) instead of the noisy live weights
  /// fits them closer still (training tip error 0.092 vs 0.103 m, seed 1).
  TrainerOptions trainer = DefaultTrainer();
  static TrainerOptions DefaultTrainer() {
    TrainerOptions t;
    t.max_epochs = 3000;
    t.patience = 600;
    t.batch_size = 1024;
    t.adam.learning_rate = 5e-3;
    t.weight_average_decay = 0.995;
    return t;
  }
  // --- start model
  double start_ridge = 1e-6;  ///< Tikhonov term of the start-model fit (slope and depth) [m^2]
  /// Knots of the bucket schedule (TrajectoryModel::bucket_schedule, the demos' phi - th2 over
  /// the normalised dig, affine in T, fitted like the start model); 0: none (the planner uses
  /// the Sec. III-C rule). 41: one knot per 0.2 s of an 8 s dig.
  int bucket_knots = 41;
  /// The model's planner.min_cut_area [m^2]: < 0 the median of the fitted demos' cuts (the
  /// experts' tooth paths on their scans, CutArea on PlannerGroundProfile), 0 off, > 0 this.
  double min_cut_area = -1.0;

  /// Every value finite and in range; otherwise `why` (optional) names the field.
  bool IsValid(std::string* why) const;
};

/// One dig cycle as the pipeline prepared it. Matrices have steps + 1 rows (k = 0..steps, at
/// t = k dt of the normalised time), columns (x, y) in frame O [m].
struct Demo {
  std::string name;     ///< "<file name>:<cycle id>"
  std::string cycle_id;    ///< the cycle's id in its log
  std::string log_sha256;  ///< of the log file the cycle was read from
  std::string terrain;  ///< terrain label of the log
  std::string operator_name;
  int round = 0;
  DemoRole role = DemoRole::kTrain;
  DigTask scan;                              ///< task extraction from the cycle's scan
  TaskParams task;                           ///< T = scan.task
  std::vector<double> profile_x, profile_y;  ///< the scan's binned trench profile [m]
  double t_entry = 0.0;                      ///< log time of the tooth entering the surface [s]
  double t_swing = 0.0;                      ///< log time of the start of the swing [s]
  int exit_step = 0;                         ///< last normalised step with the tooth in the soil
  Eigen::Matrix<double, Eigen::Dynamic, 2> tip;  ///< expert tooth path, normalised
  Eigen::VectorXd bucket;  ///< tooth direction relative to the arm, phi - th2, normalised [rad]
  Eigen::Matrix<double, Eigen::Dynamic, 2> warped;      ///< warped to the goal, started at rest
  Eigen::Matrix<double, Eigen::Dynamic, 2> reproduced;  ///< model rollout from tip(0)
  Eigen::Matrix<double, Eigen::Dynamic, 2> planned;     ///< rollout from the start model
  // Errors of the trained model [m].
  double rms_tip_error = 0.0;      ///< RMS |reproduced - tip| over the dig
  double max_tip_error = 0.0;      ///< max |reproduced - tip|
  double rms_in_soil_error = 0.0;  ///< RMS over steps 0..exit_step
  double rms_warped_error = 0.0;   ///< RMS |reproduced - warped|
  double start_error = 0.0;        ///< |p0(T) - tip(0)|
  double rms_planned_error = 0.0;  ///< RMS |planned - tip|
  double rms_bucket_error = 0.0;   ///< RMS of the bucket schedule - bucket [rad] (0: none)
  double goal_offset = 0.0;        ///< |p_g - tip(N)|: how far the warp moved the end
  double cut_area = 0.0;           ///< the expert's cut of its scanned ground [m^2] (CutArea)
  double planned_cut_area = 0.0;   ///< the planned dig's (from p0(T)) of the same ground [m^2]
  bool outside_range = false;      ///< T outside the model's task range (held-out only)
  // Expert force (FitForceThreshold), from the observer's replay over the dig phase [N].
  bool has_force = false;
  double force_peak = 0.0;     ///< largest observed |(Fx, Fy)|
  double force_plateau = 0.0;  ///< level of the trapezoid's top (see FitForceThreshold)
};

/// A cycle that was read but not used, and why.
struct SkippedCycle {
  std::string name;
  std::string reason;
};

/// Figures of one role (means over its demos) [m].
struct RoleErrors {
  int cycles = 0;
  double mean_rms_tip_error = 0.0, max_rms_tip_error = 0.0;
  double mean_start_error = 0.0, max_start_error = 0.0;
  double mean_rms_planned_error = 0.0;
  double mean_rms_bucket_error = 0.0;  ///< [rad]
};

struct TrainOutcome {
  std::vector<std::string> files;  ///< input log files in order
  std::vector<std::string> file_sha256;
  std::string data_digest;  ///< sha256 over "<sha256>  <file name>\n" lines
  std::vector<Demo> demos;  ///< used cycles in input order
  std::vector<SkippedCycle> skipped;
  CommonGoalResult goal;
  CommonGoalBounds goal_bounds;  ///< the box actually used
  MlpTrainingData data;          ///< all demos' samples; groups = index into demos
  TrainResult network;
  TrajectoryModel trajectory;
  DigTaskParams dig_task;  ///< options.task, the settings T was extracted with (model dig_task)
  RoleErrors train, validation, held_out;
  /// Where trajectory.force_threshold came from: "force traces <file>" or "default (...)".
  std::string force_threshold_source;
  /// The observer of the force traces (their replay options) when the threshold came from
  /// them: the model must run the observer the threshold was learnt with. Empty: the library
  /// default (MomentumObserverOptions, period = the DMP step).
  std::optional<MomentumObserverOptions> observer;
  double force_threshold_rms = 0.0;  ///< RMS of plateau - F_th(T) over the fitted demos [N]
  double expert_cut_area = 0.0;  ///< median of the fitted demos' cut_area [m^2]
  double min_cut_area = 0.0;     ///< the model's planner.min_cut_area [m^2] (options.min_cut_area)
  double load_seconds = 0.0, prepare_seconds = 0.0, train_seconds = 0.0, evaluate_seconds = 0.0,
         total_seconds = 0.0;
};

/// Progress messages ("read flat_s1.h5: 3 dig cycles") and the trainer's epochs.
struct TrainCallbacks {
  std::function<void(const std::string&)> message;
  std::function<void(const EpochStats&)> epoch;
};

/// Runs the whole pipeline on the log files / directories `inputs` (ExpandLogInputs). Excitation
/// cycles are ignored; a dig cycle that cannot be used (no scan, scan unusable, no dig phase,
/// gaps) is skipped and listed with its reason. Errors: unreadable or invalid logs (the message
/// names file, cycle and field), a log of another machine, invalid options, a held_out or
/// validation name that names no usable dig cycle or a validation cycle that is held out (the
/// message names --holdout / --validation), fewer than two usable training demos, or a failed
/// fit.
Status TrainTrajectoryModel(const std::vector<std::string>& inputs, const MachineConfig& machine,
                            const TrainOptions& options, const TrainCallbacks& callbacks,
                            TrainOutcome* out);

/// The model file content for `outcome` (provenance from the inputs, created at `created`, ""
/// = now, its prior dynamics' too; dig_task = the settings T was extracted with; test vectors
/// computed).
Status ModelFromOutcome(const TrainOutcome& outcome, const MachineConfig& machine,
                        const std::string& description, Model* model,
                        const std::string& created = "");

/// Report "xcv-train-report" v1: inputs, skipped cycles, per-demo task, segment and errors,
/// goal, network losses and timings.
Json TrainReportToJson(const TrainOutcome& outcome, const TrainOptions& options);

/// The prepared training set and the trajectories for plots, HDF5 "xcv-training-set" v1
/// (docs/training.md): /samples/{inputs, targets, weights, groups}, /demos/<i>/{tip, warped,
/// reproduced, planned, profile_x, profile_y} with the demo's attributes, and /unseen/<i>/planned
/// for task parameters between the training ones. Made in memory: `image` receives the
/// file's bytes (`path` names it in messages; nothing on disk is touched), for RunTrain to
/// write with the other outputs.
Status TrainingSetImage(const std::string& path, const TrainOutcome& outcome, std::string* image);

/// Sec. IV-A: the expert's force rises, holds a plateau while the operator eases off, and
/// falls (a trapezoid). Per demo with a trace (matched by "<log file name>:<cycle id>"), over
/// its dig phase [t_entry, t_swing]: the peak P of the observed force and the plateau level,
/// the median of the samples at or above plateau_fraction * P. F_th(T) is then the least-squares
/// affine fit of the plateaus of the train and validation demos in (1, slope, depth) (constant
/// if fewer than 4 demos have a trace), with the floor at half the smallest plateau. Sets
/// outcome->trajectory.force_threshold and the demos' force fields. Errors: no demo matches a
/// trace (kNotFound, naming both sides); a train or validation demo without a trace (kNotFound:
/// the threshold would be fitted on the others without a word), with a trace whose log_sha256
/// is not its log's (kInvalidArgument: replayed from another version of the log), or without a
/// plateau (kInvalidArgument). Traces are matched by (log_sha256, cycle id) where both have a
/// hash, else by "<log file name>:<cycle id>".
Status FitForceThreshold(const std::vector<ForceTrace>& traces, const std::string& source,
                         double plateau_fraction, TrainOutcome* outcome);

/// What xcv-train does: load the machine, train, write the outputs.
struct TrainRequest {
  std::vector<std::string> logs;  ///< log files or directories
  std::string machine_path;       ///< machine config JSON
  std::string model_out;          ///< xcv-model file to write (required)
  std::string report_out;         ///< JSON report ("" = none)
  std::string training_set_out;   ///< HDF5 training set ("" = none)
  /// Observer force traces of the same dig cycles (xcv-identify replay) for the expert force
  /// threshold; "" keeps the default threshold (the paper's 1.5e5 N) and says so.
  std::string force_traces;
  std::string description;  ///< provenance text; "" = a summary of the inputs
  std::string created;      ///< provenance time stamp ("YYYY-MM-DDTHH:MM:SSZ"); "" = now
  TrainOptions options;
  TrainCallbacks callbacks;
};

/// Runs TrainTrajectoryModel and writes the training set, the report and the model together
/// (WriteFilesAtomic: every temporary file written and synced before the first is renamed
/// into place, the model last; parent directories are created), so a failed write (a full
/// disk) leaves the previous three as they were. Before any work it checks the options and
/// the outputs: a model path is required, and no output may name an input (a log, also one in
/// a log directory; the machine config; the force traces) or another output
/// (CheckOutputPaths), or be unwritable (PrepareOutputFile). Nothing is written unless training
/// and the model's self-check succeed, so a failed run leaves an existing model in place.
Status RunTrain(const TrainRequest& request, TrainOutcome* outcome);

/// Preprocessing step 2 on its own (for tests): angles of `cycle` on a uniform grid from its
/// first time stamp, filtered. `grid_time` [M], `theta` [M x 3] absolute angles [rad].
Status SmoothAngles(const LogCycle& cycle, const TrainOptions& options,
                    std::vector<double>* grid_time, Eigen::MatrixX3d* theta);

/// Step 6 for one path: warps rows 0..N of `path` to end at `goal`, unchanged up to `keep_until`.
Eigen::Matrix<double, Eigen::Dynamic, 2> WarpToGoal(
    const Eigen::Matrix<double, Eigen::Dynamic, 2>& path, int keep_until, const Vec2& goal);

/// Step 6b for one path with rows at spacing dt [s]: starts it at rest over `blend_time` [s].
Eigen::Matrix<double, Eigen::Dynamic, 2> StartAtRest(
    const Eigen::Matrix<double, Eigen::Dynamic, 2>& path, double dt, double blend_time);

/// Step 7 for one path (N + 1 rows at spacing params.dt, N = params.NominalSteps()): appends the
/// samples (s, T) -> h target with weight (D s)^2 to `data` under group `group`.
Status AppendShapingTargets(const Eigen::Matrix<double, Eigen::Dynamic, 2>& path, const Vec2& goal,
                            const DmpParams& params, const TaskParams& task, int group,
                            MlpTrainingData* data);

}  // namespace xcv::offline
