// Replay of the momentum observer (xcv/momentum_observer.h) over logged dig cycles, and the
// derived HDF5 file "xcv-force-trace" version 1 that holds the estimated force per cycle
// (docs/log_schema.md, "Derived: force traces"). Trajectory training and the extraction of the
// expert force threshold read these files instead of re-running the observer.
//
// Replay, sample by sample over the logged time stamps (no resampling, no filtering: what the
// on-board observer would have seen at the logged rate):
//   - rates: the logged joint_velocity (IMU gyros) if present; otherwise (or if
//     ReplayOptions::use_logged_rates is false) central differences of the logged angles over
//     the logged time stamps, (theta[k+1] - theta[k-1]) / (t[k+1] - t[k-1]), one-sided at the
//     ends. That is not causal and is noisier than gyros; ForceTrace::rates records which;
//   - status[k] is what MomentumObserver::Update returned for sample k. kOk and kStarted: f_ext[k]
//     is the observer's output. kTimeGap (a lost stretch of samples): the observer is restarted
//     at this sample with Reset, so f_ext[k] = 0 and the estimate rebuilds over ~5 / K0; if that
//     Reset fails, status[k] is the Reset's error. Any other status (not finite, pressure out of
//     range, stale or backward time, singular Jacobian): the sample is rejected, the observer
//     keeps its state, f_ext[k] and f_xcv[k] are NaN. Samples are never dropped: N equals the
//     log's N;
//   - payload: weighed with PayloadWeigher at the held pose at the end of the cycle: samples
//     after the last one that moves (any |theta_d| > payload_max_rate) plus payload_settle
//     seconds; weighed if at least payload_window accepted samples remain there (the mean of
//     the last payload_window of them).
//
// Set-up code: everything returns Status, may allocate and never throws. The file functions use
// HDF5's global state (see xcv/offline/log.h).
#pragma once

#include <functional>
#include <string>
#include <vector>

#include "xcv/dynamics.h"
#include "xcv/machine_config.h"
#include "xcv/momentum_observer.h"
#include "xcv/offline/log.h"
#include "xcv/status.h"

namespace xcv::offline {

/// Value of the root attribute `format`.
inline constexpr const char* kForceTraceFormat = "xcv-force-trace";
/// Value of the root attribute `version` that this code reads and writes.
inline constexpr int kForceTraceVersion = 1;

/// Where the rates fed to the observer come from.
enum class RateSource { kJointVelocity = 0, kAngleDifferences };
/// "joint_velocity", "angle_differences".
const char* RateSourceName(RateSource source) noexcept;
/// Parses a RateSourceName; false if unknown.
bool ParseRateSource(const std::string& name, RateSource* out) noexcept;
/// The rates of kAngleDifferences: central differences of the cycle's joint angles over its
/// logged time stamps (one-sided at the ends), each difference wrapped into [-pi, pi] (any 2 pi
/// representative of an angle is allowed) [rad/s]. Needs at least 2 samples.
LogMatrixX3 AngleDifferenceRates(const LogCycle& cycle);

/// True for the statuses whose sample carries an estimate (kOk, kStarted, kTimeGap: see the file
/// comment).
bool ObserverSampleAccepted(ObserverStatus status) noexcept;

struct ReplayOptions {
  MomentumObserverOptions observer;  ///< gains, max_dt, pressure range (validated by its IsValid)
  /// Use the logged joint_velocity when the cycle has it (else central differences of angles).
  bool use_logged_rates = true;
  int payload_window = 50;         ///< samples averaged for the payload, in [1, 512]
  /// A sample with any |theta_d| above this moves [rad/s].
  double payload_max_rate = PayloadWeigher::kDefaultMaxRate;
  double payload_settle = 0.5;     ///< wait after the last moving sample [s], >= 0

  /// True if the observer options are valid and the payload values in range; otherwise `why`
  /// (optional) names the field.
  bool IsValid(std::string* why) const;
};

/// Soil mass weighed at the final held pose.
struct PayloadEstimate {
  bool weighed = false;  ///< false: the cycle does not end with a long enough held pose
  double mass = 0.0;     ///< mean of PayloadMass over the window [kg]
  double spread = 0.0;   ///< standard deviation over the window [kg]
  double t_begin = 0.0;  ///< time of the first sample of the window [s]
  double t_end = 0.0;    ///< time of the last sample of the window [s]
  int samples = 0;       ///< samples in the window
};

/// The observer's estimate over one logged cycle. N = time.size().
struct ForceTrace {
  std::string cycle_id;       ///< id of the cycle in its log
  std::string kind;           ///< "dig"
  std::string terrain;        ///< as in the log
  std::string operator_name;  ///< as in the log
  int round = 0;              ///< as in the log
  std::string log;            ///< source log file (as given to the replay)
  std::string log_sha256;     ///< SHA-256 of the source log's bytes (hex), "" if unknown
  RateSource rates = RateSource::kJointVelocity;

  std::vector<double> time;            ///< [N] logged time stamps [s]
  LogMatrixX3 f_ext;                   ///< [N,3] (Fx [N], Fy [N], moment about the tooth [N m]),
                                       ///< frame O; NaN rows where the sample was rejected
  std::vector<double> f_xcv;           ///< [N] |(Fx, Fy)| / kForceScale [-]; NaN where rejected
  std::vector<ObserverStatus> status;  ///< [N] observer status of each sample
  PayloadEstimate payload;

  std::size_t size() const noexcept { return time.size(); }
  /// Number of samples with ObserverSampleAccepted(status).
  int accepted() const noexcept;
};

/// Runs a fresh MomentumObserver (Create with `machine`, `params`, options.observer) over every
/// sample of `cycle` as the file comment describes and fills `*out` (replaced; unchanged on
/// error). `out->log` / `log_sha256` are left empty for the caller. Errors: invalid options,
/// parameters that do not fit the machine, a cycle that is not a dig (kind "excitation"), or one
/// that fails ValidateCycle (a missing pressure channel, wrong shapes, ...); messages name the
/// cycle.
Status ReplayObserver(const MachineConfig& machine, const DynamicsParams& params,
                      const ReplayOptions& options, const LogCycle& cycle, ForceTrace* out);

/// Errors of a trace against the simulator's truth (same definitions as the observer tests):
/// the dig phase runs from the first sample with |F| > 10 % of the peak true force to the last
/// one where F differs from the soil weight (truth/bucket_soil_mass; without it: from 0) by
/// more than 5 % of the peak. Rejected samples are skipped.
struct ForceTraceErrors {
  double peak_force = 0.0;         ///< max |truth/soil_force| over the cycle [N]
  int dig_samples = 0;             ///< accepted samples in the dig phase
  double magnitude_rms = 0.0;      ///< RMS of |F_est| - |F| in the dig phase [N]
  double magnitude_percent = 0.0;  ///< 100 magnitude_rms / peak_force [%]
  int direction_samples = 0;       ///< dig-phase samples with |F| > peak / 2
  double direction_rms_deg = 0.0;  ///< RMS angle between F_est and F there [deg]
  double direction_max_deg = 0.0;  ///< largest such angle [deg]
  bool has_payload_truth = false;  ///< trace weighed and truth/bucket_soil_mass present
  double payload_true = 0.0;       ///< truth/bucket_soil_mass at the end [kg]
  double payload_error = 0.0;      ///< weighed - true [kg]
  double payload_percent = 0.0;    ///< 100 payload_error / rated payload [%]
};

/// Compares `trace` with the truth of `cycle` (the cycle it was replayed from). kNotFound if
/// the cycle has no truth/soil_force; kInvalidArgument if the lengths differ or the truth
/// force is zero throughout.
Status CompareWithTruth(const MachineConfig& machine, const ForceTrace& trace,
                        const LogCycle& cycle, ForceTraceErrors* out);

/// What a force-trace file records about how it was made.
struct ForceTraceProvenance {
  std::string tool = "xcv-identify";
  std::string tool_version;          ///< "" -> the library version
  std::string created;               ///< ISO 8601 UTC ("" -> now when writing)
  std::string machine;               ///< MachineConfig::name of the machine replayed
  std::string dynamics_file;         ///< the xcv-dynamics file used (as given)
  std::string dynamics_sha256;       ///< SHA-256 of its bytes (hex)
  std::string dynamics_data_digest;  ///< its provenance.data_digest (identification data)
  ReplayOptions options;             ///< observer and payload options of the replay
};

/// Writes `traces` (at least one; every trace N >= 1 with consistent lengths, accepted samples
/// finite) to `path` through H5Tree (atomic: on any error the file at `path` is left as it was
/// and no temporary remains). Cycles are stored as /cycles/000, /cycles/001, ... in the given
/// order (cycle ids of different logs may coincide). Errors name the file and the cycle.
Status WriteForceTraces(const std::string& path, const std::vector<ForceTrace>& traces,
                        const ForceTraceProvenance& provenance);

/// Reads a force-trace file into `*out` (and `*provenance` if non-null); both unchanged on
/// error. Checks format and version, every attribute, dataset, dtype and shape, status codes,
/// strictly increasing time and finite estimates at accepted samples. Errors name the file,
/// the cycle and the field, e.g. "out/forces.h5: cycle flat_s1_r1 (/cycles/000): f_ext: shape
/// [1137,2], expected [N,3]"; codes as ReadLog's.
Status ReadForceTraces(const std::string& path, std::vector<ForceTrace>* out,
                       ForceTraceProvenance* provenance = nullptr);

/// Everything `xcv-identify replay` does.
struct ReplayRequest {
  std::vector<std::string> logs;  ///< log files or directories (ExpandLogInputs)
  std::string machine_path;       ///< machine config JSON
  std::string dynamics_path;      ///< xcv-dynamics file
  std::string output;             ///< force-trace file to write ("" = none)
  ReplayOptions options;
  ForceTraceProvenance provenance;  ///< tool, version, created; the rest is filled in
  std::function<void(const std::string&)> progress;  ///< progress lines (may be empty)
};

/// One replayed cycle.
struct ReplayCycleReport {
  std::string name;  ///< "<log file name>:<cycle id>"
  int samples = 0, rejected = 0, gaps = 0;
  bool has_truth = false;   ///< the log has a truth soil force that is not zero throughout
  ForceTraceErrors errors;  ///< valid if has_truth
  double seconds = 0.0;     ///< replay time of the cycle [s]
};

struct ReplayResult {
  std::vector<ForceTrace> traces;         ///< dig cycles in input order
  std::vector<ReplayCycleReport> cycles;  ///< same order
  std::vector<std::string> skipped;       ///< "<log>:<id> (excitation)" cycles not replayed
  double replay_seconds = 0.0;            ///< observer time over all cycles [s]
  double total_seconds = 0.0;             ///< including reading and writing [s]
};

/// Loads the machine, the dynamics and every dig cycle of the logs (excitation cycles are
/// skipped and listed), replays, compares with truth where the log has it, and writes the
/// force-trace file (parent directories created). Errors (nothing written): invalid options,
/// an output that names an input (a log, also one in a log directory; the dynamics; the
/// machine config; CheckOutputPaths, before any work), a machine, dynamics or log error (the log
/// reader's message: file, cycle, field, e.g. a missing pressure channel), logs of another machine,
/// or no dig cycle at all (kNotFound).
Status RunReplay(const ReplayRequest& request, ReplayResult* result);

}  // namespace xcv::offline
