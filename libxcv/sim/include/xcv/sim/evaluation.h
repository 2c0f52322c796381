// Closed-loop evaluation of the on-board planner (xcv/planner.h) in the simulator (issue 6,
// paper Sec. IV, Fig. 10-13): the planner digs consecutive rounds on a terrain suite, nominal
// (modulation off) and modulated, and every round is measured against the truth of the
// simulator: force above the expert's threshold F_th(T), bucket fill, payload weighed by the
// observer, cycle time, tracking and the planner's faults and retreats.
//
// One round (RunEvalCase):
//  1. scan the terrain as the shipped data set does (Lidar::Scan with frame = round, then
//     DecimateScan with the data set's decimation), so the planner sees what training saw;
//  2. Planner::Begin on the scan gives the start pose; the machine is put there at rest
//     (MachineSim::Reset, every round: the machine has just come back from the truck, as the
//     expert's cycles in session.cc start at the approach pose), the planner is reset and
//     begun again on the fresh readings;
//  3. 100 Hz: MachineSim::Step(theta_target) with the soil model attached, Planner::Step on the
//     readings, until the planner is done, retreats or faults (or max_dig_time);
//  4. hold the last target for hold_time while the planner keeps observing and
//     xcv::PayloadWeigher weighs the bucket; then the bucket is dumped (soil model) and the
//     terrain keeps its cut for the next round.
//
// Forces are normalised like F_xcv: |F| / 1e5 N. The true force is the mean external force on
// the bucket over each 10 ms period (MachineSim::mean_external_force, the log's
// truth/soil_force: soil resistance, obstacles and the payload's weight), which is what the
// observer estimates; the resistance without the payload's weight (what the expert feels) is
// reported as well. F_th is the model's force_threshold.Predict(T) for the T the planner
// extracted from the scan.
#pragma once

#include <cstdint>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include "xcv/json_io.h"
#include "xcv/model_file.h"
#include "xcv/planner.h"
#include "xcv/sim/machine_sim.h"
#include "xcv/sim/soil.h"
#include "xcv/sim/terrain.h"
#include "xcv/status.h"

namespace xcv::sim {

/// One terrain of the suite.
struct EvalCase {
  std::string name;                 ///< e.g. "slope24"
  std::string description;          ///< one line for reports
  TerrainSpec terrain;              ///< cut_width is set to the machine's bucket width
  std::string soil = "loam";        ///< sand, loam or clay (SoilByName)
  std::vector<Obstacle> obstacles;  ///< buried rocks and pipes
  int rounds = 3;                   ///< consecutive rounds on the same terrain
  std::uint64_t seed = 1;           ///< scanner and machine-noise seed (the terrain has its own)
  /// The fill target (>= 90 % of rated) applies: a terrain like the training ones.
  bool training_like = false;

  /// No buried obstacles: the no-fault target applies.
  bool clean() const noexcept { return obstacles.empty(); }
};

/// The full suite: the three training terrains (the shipped data set's, session 1 seeds),
/// unseen slopes (10, 24 deg inside the trained range, 35 deg outside), unseen pits on flat
/// ground (0.3 m, 0.8 m), clay, a buried rock and a buried pipe; three rounds each.
std::vector<EvalCase> DefaultSuite();
/// A short suite for smoke runs: flat and slope20 training terrains and the rock, one round.
std::vector<EvalCase> QuickSuite();

/// The cases of `suite` (named `suite_name` in messages) that the comma-separated `names` list,
/// in the list's order (xcv-eval --cases). kInvalidArgument naming --cases for an empty list or
/// name (",", "a,,b"), a name not in the suite, and a name given twice.
Status SelectCases(const std::vector<EvalCase>& suite, const std::string& suite_name,
                   const std::string& names, std::vector<EvalCase>* out);

/// One change of a model constant for an experiment on the same model (xcv-eval's --c1,
/// --force-lead, ...): `field` is "dmp.c1" or "dmp.c2" (payload.trajectory.dmp) or
/// "planner.<number>" (a number of PlannerParams, e.g. "planner.force_lead").
struct ModelOverride {
  std::string option;  ///< names the override in messages, e.g. "--force-lead"
  std::string field;
  double value = 0.0;
};

/// Applies `overrides` to `model` under the model file's own rules (DmpParams::IsValid,
/// ParsePlannerParams / PlannerParams::IsValid), so an override can give the model nothing its
/// file could not hold. kInvalidArgument (`*model` unchanged) naming the option for a value that
/// is not finite or out of range ("--force-lead: -1: planner.force_lead: must be in [0, 1] s"),
/// an unknown field, or overrides that together break a rule between fields
/// (planner.recovery_band <= planner.modulation_onset).
Status ApplyModelOverrides(const std::vector<ModelOverride>& overrides, Model* model);

struct EvalOptions {
  /// Hold after the dig for the payload weighing [s]. 1.5 s was too short: the machine still
  /// settles (PI lag) and the weigher read about +50 %; after 4 s it reads within 1-2 %.
  double hold_time = 4.0;
  static constexpr double kMaxHoldTime = 60.0;  ///< IsValid refuses a longer hold_time [s]
  double max_dig_time = 30.0;  ///< a round's dig is cut off after this [s] (reported)
  /// Keep every k-th azimuth of the scan (the data set's decimation; see dataset.cc).
  int scan_decimation = 4;
  int weigher_window = 50;  ///< PayloadWeigher window [samples]
  double weigher_max_rate = PayloadWeigher::kDefaultMaxRate;  ///< PayloadWeigher rate limit [rad/s]
  bool traces = true;  ///< record the 100 Hz traces
  /// Simulated machine (noise, PI); its seed is replaced by the case's.
  MachineSimOptions machine;
  /// Spacing of the recorded terrain profiles [m], in [0.001, 1].
  double profile_dx = 0.05;
  /// Largest commanded bucket-angle rate of the planner [rad/s] (PlannerParams); < 0 keeps
  /// the model's, 0 is unlimited; finite.
  double max_bucket_rate = -1.0;
  /// Pass the planner's joint-target rate (PlannerOutput::theta_d_target) to the machine's
  /// joint controller as a rate feed-forward (MachineSim::Step); false: position targets only.
  bool rate_feedforward = false;
  /// Control periods by which the joint targets (and their feed-forward) reach the machine's
  /// joint controller late, in [0, kMaxCommandDelay]. 0: the planner's target of period k
  /// drives period k + 1 (the loop's own one-period delay: readings at the end of a period,
  /// targets for the next). A stand-in for what a real machine adds between the on-board
  /// computer and the cylinders (bus, valve electronics, spool travel): a robustness check,
  /// not a model of any valve.
  int command_delay = 0;
  static constexpr int kMaxCommandDelay = 20;
  /// Tare the weighing: after the loaded hold the bucket is dumped where it is held and the
  /// empty bucket is weighed for another hold_time at the same pose; the payload is the loaded
  /// window against the empty one (PayloadWeigher::SetTare). The soil leaves in place (a real
  /// machine dumps elsewhere and must come back to the pose: tare_return_error).
  bool tare = false;
  /// With `tare`: the empty bucket is held this far [rad] from the loaded pose, on every
  /// absolute joint angle (the machine's return to the pose after a dump elsewhere); 0: the
  /// same pose. |value| at most kMaxTareReturnError.
  double tare_return_error = 0.0;
  static constexpr double kMaxTareReturnError = 0.2;
  /// > 0: the planner's rates are the IMU angles through an AngleRateFilter with this cut-off
  /// [Hz] (xcv/angle_rates.h; a machine without gyros) instead of the simulated gyros; 0: the
  /// gyros. At most AngleRateFilter::kMaxCutoff.
  double rate_filter = 0.0;
  /// The planner's run-time options (bucket rule or schedule, start on the surface, ...), set
  /// before its Init; `modulation` is each run's.
  PlannerOptions planner;
  /// Directory of the data set's dig logs (e.g. data/logs). If set, round k of a training-like
  /// case starts from the terrain the expert of session 1 had in its round k (the log's
  /// truth/terrain_profile; file DigFileName(case, 1)) instead of the planner's own earlier
  /// rounds: planner against expert on the same ground. Other cases are unaffected.
  std::string expert_terrains;

  bool IsValid(std::string* why) const;
};

/// 100 Hz traces of one round (dig and hold), all of the same length.
struct EvalTrace {
  std::vector<double> time;                ///< since the round's Begin [s]
  std::vector<double> target_x, target_y;  ///< commanded tooth (planner), frame O [m]
  std::vector<double> tooth_x, tooth_y;    ///< true tooth at the end of the period [m]
  std::vector<double> f_true;              ///< |true external force| / 1e5 N [-]
  std::vector<double> f_soil;              ///< same without the payload's weight [-]
  std::vector<double> f_observed;          ///< planner's F_xcv [-]
  std::vector<double> f_modulation;        ///< what eq. (12) compared with F_th (force lead) [-]
  std::vector<double> f_threshold;         ///< F_th(T) / 1e5 N [-]
  std::vector<double> phi_target, phi;     ///< commanded and true bucket angle [rad]
  std::vector<double> phase;               ///< DMP phase s [-]
  std::vector<double> fill;                ///< soil in the bucket / rated capacity [-]
  std::vector<long long> state;            ///< PlannerState as an integer
};

/// What one round did.
struct EvalRound {
  int round = 0;          ///< 1-based
  bool begun = false;     ///< Begin succeeded
  std::string end_state;  ///< PlannerStateName at the end of the dig
  std::string reason;     ///< PlannerReasonName ("none" unless fault / retreat)
  bool fault = false, retreat = false, timed_out = false;
  double slope = 0.0, depth = 0.0;   ///< T the planner extracted [rad], [m]
  bool in_range = false;             ///< T inside the model's trained range
  double plan_cut_area = 0.0;        ///< the network's plan's cut of the scan [m^2]
  double plan_deepening = 0.0;       ///< planner.min_cut_area's offset below it [m] (0: none)
  Vec2 start = Vec2::Zero();         ///< p0(T) [m]
  double f_threshold = 0.0;          ///< F_th(T) / 1e5 N [-]
  double peak_true = 0.0;            ///< peak true force [-]
  double peak_soil = 0.0;            ///< peak force without the payload's weight [-]
  double peak_observed = 0.0;        ///< peak F_xcv [-]
  double time_above_true = 0.0;      ///< time with the true force above F_th [s]
  double time_above_observed = 0.0;  ///< same for F_xcv [s]
  double excess_true = 0.0;          ///< int max(F - F_th, 0) dt, true force [1e5 N s]
  double excess_observed = 0.0;      ///< same for F_xcv [1e5 N s]
  double fill = 0.0;                 ///< soil in the bucket at the end / rated capacity [-]
  double fill_volume = 0.0;          ///< [m^3]
  double payload_true = 0.0;         ///< true soil mass in the bucket [kg]
  double payload_weighed = 0.0;      ///< PayloadWeigher mean at the end of the hold [kg]
  double payload_spread = 0.0;       ///< its standard deviation [kg]
  bool payload_ready = false;        ///< the weigher's window was full and not in contact
  bool payload_contact = false;      ///< the weigher saw a side force (PayloadWeigher::contact)
  double payload_side_force = 0.0;   ///< the window's mean observed f_ext.x [N]
  /// EvalOptions::tare: weighed against the empty bucket's window at the same pose (false: the
  /// tare was off, or its window did not fill, and then payload_ready is false too).
  bool payload_tared = false;
  /// With the tare: how far the loaded window's mean pose was from the empty one's [rad]
  /// (PayloadWeigher::tare_pose_error; beyond max_tare_pose_error the round is not ready).
  double payload_tare_pose_error = 0.0;
  double cycle_time = 0.0;           ///< Begin to the end of the dig [s]
  double tracking_rms = 0.0;         ///< RMS |commanded - true tooth| during the dig [m]
  double tracking_max = 0.0;         ///< its maximum [m]
  int bucket_angle_issues = 0;       ///< steps whose bucket angle was not kOk
  /// With EvalOptions::expert_terrains: the expert's own round on the same ground (its log):
  /// peak of truth/soil_force / 1e5 N, like peak_true [-], and its fill, the largest
  /// truth/bucket_soil_mass / (soil density x rated capacity) [-]. NaN otherwise.
  double expert_peak = std::numeric_limits<double>::quiet_NaN();
  double expert_fill = std::numeric_limits<double>::quiet_NaN();
  std::vector<double> profile_x;                      ///< terrain profile before the round, x [m]
  std::vector<double> profile_before, profile_after;  ///< heights [m]
  /// The planner's ground from this round's scan (Planner::profile) at profile_x [m]; NaN off
  /// the scanned extent. Empty if Begin failed.
  std::vector<double> profile_scanned;
  std::vector<double> nominal_x, nominal_y;  ///< the nominal plan's tooth path [m]
  EvalTrace trace;
};

/// One case in one mode.
struct EvalRun {
  std::string case_name;
  bool modulation = false;
  /// planner.modulation_onset of the run's model: eq. (12) modulates above this x F_th [-]
  double modulation_onset = 1.0;
  std::vector<EvalRound> rounds;

  // Aggregates over the rounds that began.
  double peak_ratio() const noexcept;           ///< max over rounds of peak_true / f_threshold [-]
  double peak_ratio_observed() const noexcept;  ///< same with F_xcv [-]
  double excess() const noexcept;               ///< sum of excess_true [1e5 N s]
  double excess_observed() const noexcept;      ///< sum of excess_observed [1e5 N s]
  double time_above() const noexcept;           ///< sum of time_above_true [s]
  double mean_fill() const noexcept;            ///< mean fill [-]
  double mean_cycle_time() const noexcept;      ///< [s]
  double mean_tracking_rms() const noexcept;    ///< mean of tracking_rms [m]
  /// Mean |payload_weighed - payload_true| over the rounds whose weigher filled its window
  /// (payload_ready) [kg]; NaN if none did.
  double mean_payload_error() const noexcept;
  int payload_weighed_rounds() const noexcept;  ///< rounds with payload_ready
  int faults() const noexcept;
  int retreats() const noexcept;
};

/// Progress of a long run (one line).
using EvalProgressFn = std::function<void(const std::string&)>;

/// Runs all rounds of `eval_case` on a fresh terrain with the planner of `model` (modulation
/// on or off). The planner's own faults and retreats are results, not errors; errors are set-up
/// failures (bad case, model the planner refuses) and an unstable physics step.
Status RunEvalCase(const Model& model, const EvalCase& eval_case, bool modulation,
                   const EvalOptions& options, EvalRun* out,
                   const EvalProgressFn& progress = nullptr);

/// With EvalOptions::expert_terrains set, reads and checks every training-like case's expert
/// log as RunEvalCase will (a missing or wrong file is found before the suite runs, not at the
/// case that needs it); Ok without it.
Status CheckExpertTerrains(const MachineConfig& machine, const std::vector<EvalCase>& cases,
                           const EvalOptions& options);

/// Nominal and modulated runs of one case, and their comparison.
struct EvalComparison {
  std::string case_name;
  bool training_like = false, clean = false;
  EvalRun nominal, modulated;
  /// nominal.excess() / modulated.excess(); +inf if the modulated run has no excess and the
  /// nominal one has, 1 if neither has.
  double excess_ratio() const noexcept;
};

/// The issue's targets on a set of comparisons.
struct EvalTargets {
  double max_peak_ratio = 1.15;   ///< modulated peak <= this x F_th
  double min_excess_ratio = 4.0;  ///< nominal excess >= this x modulated excess (or none)
  double min_fill = 0.90;         ///< on training-like terrains, both modes [-]
};

/// Pass / fail of one target on one case (for reports).
struct EvalCheck {
  std::string case_name, target;
  double value = 0.0, bound = 0.0;
  bool pass = false;
};

/// Checks every target on every case it applies to: peak and excess on every case, fill on
/// training-like cases (modulated run, mean over rounds), no fault on clean cases (both modes).
std::vector<EvalCheck> CheckTargets(const std::vector<EvalComparison>& results,
                                    const EvalTargets& targets = EvalTargets{});

/// The JSON report: per case, per mode and per round (no traces), the comparison, the targets
/// and an overall summary.
Json EvalReportToJson(const std::vector<EvalComparison>& results,
                      const std::vector<EvalCheck>& checks);

/// The terminal table: one line per case (nominal vs modulated).
std::string EvalTable(const std::vector<EvalComparison>& results);

/// The traces, terrain profiles and nominal paths of every round as the bytes of an HDF5 file
/// (offline::H5Tree::Image; `path` names it in messages), for xcv-eval to write with its report
/// (offline::WriteOutputFiles): cases/<case>/<nominal|modulated>/round_<k>/{time, target,
/// tooth, f_true, f_soil, f_observed, f_modulation, f_threshold, phi_target, phi, phase, fill,
/// state, profile_x, profile_before, profile_after, profile_scanned, nominal} with the round's
/// metrics as attributes.
Status EvalTracesImage(const std::string& path, const std::vector<EvalComparison>& results,
                       std::string* image);

}  // namespace xcv::sim
