// The on-board planner in shadow mode over recorded dig cycles (`xcv-model shadow`): what the
// planner of a model file would have done with a machine's own sensor stream, before it is
// given the machine. Per dig cycle of an xcv-log file:
//   1. Begin: Planner::Init(model); Begin(scan, the first sample it takes: not a NaN or a rate
//      out of range) once to get the planner's ground from the cycle's terrain_scan
//      (Planner::profile()), then Reset, and Begin again at the first
//      sample whose tooth (forward kinematics of the logged angles) is at or below that ground
//      + ShadowOptions::entry_height: where the expert's dig enters the soil (xcv-train's dig
//      phase starts there too). T, its range, p0(T) and the plan are the planner's own.
//   2. Step: every later sample, as logged (time stamps, angles, rates, pressures; the rates
//      are the logged joint_velocity, or central differences of the angles as in the observer
//      replay, xcv/offline/force_trace.h, or with ShadowOptions::rate_filter the angles through
//      an AngleRateFilter, xcv/angle_rates.h), until the planner leaves kDigging (done, fault,
//      retreat: the first such sample is the cycle's end) or the log ends.
// The planner is not in control, so its modulated targets leave the expert's path within a
// second and the modulation (which reads the measured tooth) says little. What counts: whether
// it begins on this machine's scans, how far its nominal plan there is from what the expert
// dug, whether its sensor checks accept this machine's stream (which sample and which reason if
// not: a fault names its sample's values), the force its observer sees against the expert
// threshold F_th(T) and whether it would have retreated, and its step time on the computer
// this runs on.
//
// Set-up code: everything returns Status, may allocate and never throws.
#pragma once

#include <array>
#include <functional>
#include <string>
#include <vector>

#include "xcv/json_io.h"
#include "xcv/model_file.h"
#include "xcv/offline/force_trace.h"
#include "xcv/offline/log.h"
#include "xcv/planner.h"
#include "xcv/status.h"

namespace xcv::offline {

/// Value of the report's `format`.
inline constexpr const char* kShadowReportFormat = "xcv-shadow-report";
inline constexpr int kShadowReportVersion = 1;

struct ShadowOptions {
  bool modulation = true;        ///< the planner modulates (eq. 12-13); false: nominal
  bool use_logged_rates = true;  ///< joint_velocity if logged, else angle differences
  /// > 0: the rates are FilteredDifferenceRates at this cut-off [Hz] instead (what a machine
  /// without gyros can compute on board; use_logged_rates is then ignored), at most
  /// AngleRateFilter::kMaxCutoff; 0: off.
  double rate_filter = 0.0;
  /// Begin at the first sample whose tooth is at most this far above the planner's ground [m],
  /// in [-1, 1].
  double entry_height = 0.0;
  /// true if every field is in range; otherwise `why` (optional) names it.
  bool IsValid(std::string* why) const;
};

/// What the planner did with one logged dig cycle. Indices are samples of the log.
struct ShadowCycle {
  std::string name;     ///< "<log file name>:<cycle id>"
  std::string terrain;  ///< as in the log
  int samples = 0;      ///< N of the log
  RateSource rates = RateSource::kJointVelocity;  ///< unless rate_filter > 0
  double rate_filter = 0.0;                       ///< ShadowOptions::rate_filter [Hz]
  /// Median time between the log's samples [s]. The planner advances its plan by the model's
  /// DMP step (0.01 s) per Step whatever the time stamps say, as the machine is to call it
  /// every 10 ms: a log at another rate runs the plan at the wrong speed (`warning` says so).
  double sample_period = 0.0;
  std::string warning;  ///< "" or what makes the shadow run unlike the machine's

  /// Begin: the sample it was called with (-1: not called, see `skipped`), what it returned.
  int begin_index = -1;
  double begin_time = 0.0;  ///< [s]
  PlannerState begin_state = PlannerState::kIdle;
  PlannerReason begin_reason = PlannerReason::kNotInitialised;
  std::string skipped;  ///< why Begin was not called ("" if it was): no scan, no entry
  TaskParams task;      ///< T from the scan (after a kDigging Begin)
  bool task_in_range = false;
  Vec2 start = Vec2::Zero();                         ///< p0(T) on the planner's ground [m]
  Vec2 tooth = Vec2::Zero();                         ///< the logged tooth at begin_index [m]
  double plan_cut_area = 0.0, plan_deepening = 0.0;  ///< [m^2], [m] (Planner)

  /// The end: the first sample whose Step left kDigging, or the last sample (still kDigging).
  int end_index = -1;
  double end_time = 0.0;  ///< [s]
  PlannerState end_state = PlannerState::kIdle;
  PlannerReason end_reason = PlannerReason::kNotInitialised;
  PlannerInput end_sample;  ///< the sample of end_index as the planner got it
  int steps = 0;            ///< Steps called

  /// Force while digging (the planner's f_xcv = |(Fx, Fy)| / 1e5 N).
  double f_threshold = 0.0;  ///< F_th(T) / 1e5 N
  double f_peak = 0.0;       ///< largest f_xcv
  double f_peak_time = 0.0;  ///< [s]
  double above_time = 0.0;   ///< time with f_xcv > f_threshold [s]
  double excess = 0.0;       ///< sum of (f_xcv - f_threshold)+ dt [1e5 N s]
  /// RMS of 1e5 f_xcv - |truth/soil_force| over the Steps, % of the largest true force in
  /// them (-1: the log has no truth).
  double truth_rms_percent = -1.0;

  /// The nominal plan on this scan (every point, Begin to tau) against what the expert dug:
  /// RMS and largest distance of a plan point to the logged tooth's path from Begin to the
  /// log's end (DistanceToPath; in space, not in time) [m]. 0 if not begun.
  double plan_path_rms = 0.0, plan_path_max = 0.0;

  double step_median_us = 0.0, step_max_us = 0.0;  ///< wall time of Step [us]

  /// Traces from begin_index to end_index (n = end_index - begin_index + 1): the planner's
  /// output after Begin (row 0) and after each Step.
  std::vector<double> time;                 ///< [n] [s]
  std::vector<long long> state, reason;     ///< [n] PlannerState, PlannerReason codes
  std::vector<double> f_xcv, f_modulation;  ///< [n] [-]
  LogMatrixX2 tip_target;                   ///< [n,2] the planner's tooth target [m]
  LogMatrixX2 tooth_measured;               ///< [n,2] the logged tooth [m]
  /// [n,2] the nominal plan's point at the DMP step of the row (Planner::nominal(), deepening
  /// included): where the plan, unmodulated, would have the tooth [m]
  LogMatrixX2 plan;
};

/// Causal rates from the logged angles alone [rad/s]: the cycle's angles through an
/// AngleRateFilter (xcv/angle_rates.h) with cut-off `cutoff` [Hz], sample by sample (the first
/// sample's rate 0): what firmware without gyros can compute, unlike the central differences of
/// AngleDifferenceRates. cutoff > 0.
LogMatrixX3 FilteredDifferenceRates(const LogCycle& cycle, double cutoff);

/// Distance [m] from `p` to the polyline through the rows of `path` (frame O [m], at least one
/// row; one row: the distance to that point).
double DistanceToPath(const Vec2& p, const Eigen::Ref<const LogMatrixX2>& path);

/// Runs `planner` (Init with the model already done) over `cycle` as the file comment says and
/// fills `*out` (replaced). Only the shapes of the cycle are checked (N >= 2 rows of time,
/// angles, pressures, and of rates if present): its values go to the planner as they are, NaN
/// and time going back included, and its checks decide. kInvalidArgument for options out of
/// range, a cycle that is not a dig or has wrong shapes; a cycle the planner cannot begin is not
/// an error (begin_state and `skipped` say why).
Status ShadowCycleRun(const ShadowOptions& options, const LogCycle& cycle, Planner* planner,
                      ShadowCycle* out);

/// Everything `xcv-model shadow` does.
struct ShadowRequest {
  std::string model_path;         ///< model file (xcv-model v2 or v3)
  std::vector<std::string> logs;  ///< log files or directories (ExpandLogInputs)
  std::string report;             ///< JSON report to write ("" = none)
  std::string traces;             ///< HDF5 traces to write ("" = none)
  ShadowOptions options;
  std::function<void(const std::string&)> progress;  ///< a line per cycle (may be empty)
};

struct ShadowResult {
  std::vector<ShadowCycle> cycles;   ///< dig cycles in input order
  std::vector<std::string> skipped;  ///< "<log>:<id> (excitation)" cycles not replayed
  int begun = 0, done = 0, faults = 0, retreats = 0, unfinished = 0;  ///< end states
};

/// Loads the model and every dig cycle of the logs (another machine's logs are refused; read
/// with the log format's checks, but not its machine ranges: an angle outside the joint limits
/// or a pressure above the relief reaches the planner's checks instead of failing the read), runs
/// each through the planner and writes the report ("xcv-shadow-report" v1: options, per cycle
/// the fields of ShadowCycle without traces, a summary) and the traces (HDF5 through H5Tree:
/// cycles/<k>/{time, state, reason, f_xcv, f_modulation, tip_target, tooth_measured, plan} with the
/// cycle's name, terrain, skipped, f_threshold, end_state and end_reason as attributes, the
/// model's retreat_factor on the root), both atomically. Errors (nothing written): the
/// checks of CheckOutputPaths and PrepareOutputFile before any work, the model's or a log's
/// error, no dig cycle at all (kNotFound).
Status RunShadow(const ShadowRequest& req, ShadowResult* result);

/// The report RunShadow writes.
Json ShadowReportToJson(const ShadowRequest& req, const Model& model, const ShadowResult& result);

}  // namespace xcv::offline
