// Identification of the 15 base parameters of the front's dynamics (xcv/dynamics.h) from
// free-motion excitation cycles (the offline half of Sec. II-D; xcv-identify is its CLI).
//
// Pipeline (docs/identification.md):
//  1. Per cycle: measured actuation torque tau_u from the six pressures (F = A_head p_head -
//     A_rod p_rod per cylinder group, Kinematics::JointTorquesFromCylinderForces at the logged
//     angles); angles unwrapped; angles, gyro rates and torque linearly interpolated on the time
//     stamps onto a uniform grid (default 100 Hz; gaps longer than max_gap fail).
//  2. Zero-phase low pass: a 2nd-order Butterworth run forward and backward (|H|^2, -6 dB at the
//     cut-off) on the angles, the gyro rates and the torque. Accelerations by central
//     differences of the filtered rates (without gyros: rates and accelerations by central
//     differences of the filtered angles). The friction columns of the regressor are computed
//     from the unfiltered rates and then filtered like the torque, so the Coulomb steps at
//     velocity reversals match. The cycle ends (trim) are dropped, and so is every grid sample
//     within saturation_guard of a raw sample with a pressure at the relief valve.
//  3. Stacked Y p = tau over the training cycles, rows weighted per joint (1 / residual sigma of a
//     first pass weighted by the torque spread), columns scaled to unit norm. Ordinary least
//     squares by QR and an SVD of R: condition number of the scaled regressor, parameter standard
//     deviations from the residual covariance (inflated by the residuals' integrated
//     autocorrelation time: filtered residuals are not white). A condition number above
//     max_condition fails, naming the parameters of the weak directions.
//  4. Ceres from the OLS estimate with a robust loss (Huber or Cauchy, scale from the robust sigma
//     of the OLS residuals) and Ceres parameter bounds. Default: over physically consistent raw
//     link parameters (mass >= min_mass, inertia about the COM >= min_inertia, friction >= 0),
//     mapped to the base parameters, so the result always has positive pivot inertias and a
//     positive definite M; otherwise over the base parameters with bounds on the pivot inertias
//     and friction only. Single-threaded: the same input gives the same parameters bit for bit.
//  5. Torque prediction errors on the training cycles and on the held-out cycles (the last
//     `holdout` excitation cycles in input order): RMSE per joint and as % of the joint's range
//     of measured torque (max - min over the held-out samples).
//
// Set-up code: everything returns Status, may allocate, and never throws.
#pragma once

#include <array>
#include <functional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "xcv/dynamics.h"
#include "xcv/json_io.h"
#include "xcv/machine_config.h"
#include "xcv/offline/log.h"
#include "xcv/status.h"
#include "xcv/types.h"

namespace xcv::offline {

/// Robust loss of the Ceres refinement.
enum class RobustLoss { kNone = 0, kHuber, kCauchy };

/// "none", "huber", "cauchy".
const char* RobustLossName(RobustLoss loss) noexcept;
/// Parses a RobustLossName; false if unknown.
bool ParseRobustLoss(const std::string& name, RobustLoss* out) noexcept;

struct IdentifyOptions {
  /// Largest max_condition accepted: the refinement solves normal equations (condition
  /// squared), which beyond 1e8 keep no significant digit in double precision.
  static constexpr double kMaxConditionBound = 1.0e8;
  /// Largest loss_scale accepted [robust sigmas]: no residual is that far out, the loss is plain
  /// least squares there (which is --loss none).
  static constexpr double kMaxLossScale = 1.0e3;
  double sample_rate = 100.0;  ///< uniform resampling grid [Hz], <= kMaxResampleRate
  double cutoff = 2.0;         ///< low-pass cut-off [Hz], < sample_rate / 2
  double trim = 1.0;           ///< dropped at each end of a cycle after filtering [s]
  double max_gap = 0.1;        ///< longest accepted gap between time stamps [s]
  /// Take the rates from the logged joint_velocity (IMU gyros; filtered like the angles) and
  /// the accelerations from their central differences, when the log has them. Otherwise (or
  /// false) both come from central differences of the filtered angles, whose second
  /// difference amplifies the angle noise far more (sigma ~ fc^2.5 instead of fc^1.5).
  bool use_measured_rates = true;
  /// Number of excitation cycles held out of the fit (the last ones in input order), >= 0.
  int holdout = 1;
  /// A raw sample is saturated if any pressure >= main_relief_pressure * (1 - margin) [-].
  double saturation_margin = 0.01;
  /// Grid samples closer than this to a saturated raw sample are excluded [s] (the filter
  /// spreads a clipped pressure over about 1 / cutoff).
  double saturation_guard = 0.3;
  /// Identification fails if more than this fraction of the training samples is excluded for
  /// saturation [-].
  double max_saturated_fraction = 0.2;
  /// Largest accepted condition number of the column-scaled, joint-weighted regressor; above
  /// it the problem is rank deficient (the parameters of the weak directions are named).
  /// At most kMaxConditionBound: the Ceres refinement's normal equations square it.
  double max_condition = 1.0e3;
  RobustLoss loss = RobustLoss::kHuber;
  /// Robust-loss scale in units of the robust sigma (1.4826 MAD) of the weighted OLS residuals,
  /// in (0, kMaxLossScale].
  double loss_scale = 1.345;
  int max_iterations = 100;        ///< Ceres iterations, >= 1
  double coulomb_velocity = 0.02;  ///< smoothing of sgn in the friction model [rad/s], >= 0
  /// Refine in the raw parameters (per link mass, centre of mass, inertia about it), bounded
  /// to mass >= min_mass and inertia >= min_inertia, so that the result is a physical front
  /// (M positive definite everywhere, masses and inertias positive). false: refine the base
  /// parameters with bounds on the pivot inertias (>= min_inertia) and friction only (the
  /// result may then fail DynamicsParams::IsValid).
  bool physical_consistency = true;
  double min_mass = 1.0;     ///< lower bound of every link mass [kg], > 0
  double min_inertia = 1.0;  ///< lower bound of the link inertias [kg m^2], > 0

  /// True if every value is finite and in range; otherwise `why` (optional) names the field.
  bool IsValid(std::string* why) const;
};

/// One excitation cycle with the name it is reported under ("excitation.h5:excitation_1").
struct NamedCycle {
  std::string name;
  LogCycle cycle;
};

/// One input file and its SHA-256 (over the file bytes).
struct IdentifyInputFile {
  std::string path;
  std::string sha256;
  int cycles = 0;             ///< cycles in the file
  int excitation_cycles = 0;  ///< of which kind "excitation" (the ones used)
  bool machine_config_recorded = false;  ///< LogFileImage::machine_config_recorded
};

/// Excitation cycles gathered from log files.
struct IdentifyData {
  std::vector<IdentifyInputFile> files;
  std::vector<NamedCycle> cycles;  ///< excitation cycles only, in input order
  /// SHA-256 over the lines "<sha256>  <file name>\n" of all input files in input order.
  std::string digest;
};

/// Reads the excitation cycles of `inputs` (log files, or directories whose *.h5 files are
/// taken in name order) with ReadLogCycle against `machine`; dig cycles are skipped (listed
/// only). Errors: a missing input (kNotFound), any log error of ReadLog (its message names the
/// file, cycle and field, e.g. "cylinder_pressure: ... expected [N,6]"), or no excitation cycle
/// at all (kNotFound, naming the inputs and what they hold).
Status LoadIdentifyData(const std::vector<std::string>& inputs, const MachineConfig& machine,
                        IdentifyData* out);

/// Per-joint torque prediction errors over a set of samples.
struct TorqueErrors {
  int samples = 0;
  Vec3 rmse = Vec3::Zero();     ///< RMS of (Y p - tau) per absolute joint [N m]
  Vec3 range = Vec3::Zero();    ///< max - min of the reference torque per joint [N m]
  Vec3 percent = Vec3::Zero();  ///< 100 rmse / range [%]
  Vec3 max_abs = Vec3::Zero();  ///< largest |Y p - tau| [N m]
};

/// One excitation cycle after preprocessing (the grid quantities, columns boom, arm, bucket).
struct PreparedCycle {
  std::string name;
  double t0 = 0.0;                            ///< time of grid sample 0 [s]
  double dt = 0.0;                            ///< grid period [s]
  Eigen::MatrixX3d theta, theta_d, theta_dd;  ///< filtered angles [rad], rates, accelerations
  bool measured_rates = false;                ///< theta_d from joint_velocity (else from theta)
  /// Friction signals, filtered like the torque: columns 0-2 the smoothed signs
  /// tanh(rel_d_k / coulomb_velocity), 3-5 the relative rates rel_d_k [rad/s], computed from the
  /// UNFILTERED gyro rates (or, without gyros, from theta_d) and then filtered, so that the
  /// Coulomb steps at velocity reversals are smoothed exactly as in the filtered torque.
  Eigen::MatrixXd friction;
  Eigen::MatrixX3d tau;        ///< filtered measured torque [N m]
  Eigen::MatrixX3d tau_raw;    ///< measured torque, resampled, not filtered
  Eigen::MatrixX3d tau_truth;  ///< filtered truth/joint_torque (0 rows if the log has none)
  std::vector<char> use;       ///< 1 where the sample enters fit / evaluation
  int raw_samples = 0;
  int saturated_raw = 0;       ///< raw samples with a pressure at relief
  int excluded_saturated = 0;  ///< grid samples (inside the trim) dropped for saturation
  std::array<int, 6> saturated_channel{};  ///< raw saturated samples per pressure channel
  int used = 0;                            ///< number of ones in `use`
};

/// Step 1-2 for one cycle (see the file comment). Errors name the cycle.
Status PrepareCycle(const MachineConfig& machine, const NamedCycle& cycle,
                    const IdentifyOptions& options, PreparedCycle* out);

/// Outcome of the Ceres refinement.
struct CeresReport {
  std::string parametrization;  ///< "raw" (physically consistent) or "base"
  std::string loss;             ///< RobustLossName
  double loss_scale = 0.0;      ///< in weighted-residual units (weighted residuals ~ N m / sigma_j)
  int iterations = 0;           ///< successful + unsuccessful steps
  double initial_cost = 0.0, final_cost = 0.0;
  std::string termination;                 ///< "CONVERGENCE", "NO_CONVERGENCE", ...
  std::string message;                     ///< Ceres' message
  bool usable = false;                     ///< Ceres' IsSolutionUsable
  std::vector<std::string> active_bounds;  ///< parameters that ended on a bound (e.g.
                                           ///< "bucket.inertia", "boom.fc")
};

struct IdentifyTimings {
  double load = 0.0, prepare = 0.0, ols = 0.0, ceres = 0.0, evaluate = 0.0, total = 0.0;  ///< [s]
};

struct IdentifyResult {
  DynamicsParams params;      ///< the identified parameters (Ceres), provenance filled
  DynamicsVector ols;         ///< the (weighted) least-squares estimate
  bool ols_physical = false;  ///< the OLS estimate passes DynamicsParams::IsValid
  std::string ols_problem;    ///< why not (empty if it does)
  /// One raw parameter set (boom, arm, bucket) that produces `params` (physical_consistency
  /// only; the split between the links' masses is not identifiable, only the base parameters).
  std::array<LinkMass, 3> raw{};
  DynamicsVector std_dev;  ///< standard deviations of the estimate (autocorrelation-corrected)
  DynamicsVector std_dev_white;         ///< the same assuming white residuals
  double autocorrelation_factor = 1.0;  ///< integrated autocorrelation time [samples]
  double condition_number = 0.0;        ///< of the column-scaled weighted regressor
  DynamicsVector singular_values;       ///< of the same, descending
  Vec3 joint_sigma = Vec3::Zero();      ///< residual sigma per joint of the unweighted pass [N m]
  std::vector<std::string> train_cycles, holdout_cycles;
  std::vector<PreparedCycle> prepared;  ///< all cycles, training first
  int train_samples = 0, holdout_samples = 0;
  int saturated_raw = 0, excluded_saturated = 0;
  TorqueErrors train;          ///< identified parameters vs filtered measured torque
  TorqueErrors holdout;        ///< the same on the held-out cycles (the issue's figure)
  TorqueErrors holdout_raw;    ///< held-out, vs the unfiltered measured torque (sensor noise in)
  TorqueErrors holdout_truth;  ///< held-out, vs the filtered truth torque (if the log has it)
  TorqueErrors holdout_ols;    ///< OLS parameters, held out, vs filtered measured torque
  bool has_truth = false;
  CeresReport ceres;
  IdentifyTimings timings;
  std::vector<IdentifyInputFile> files;
  IdentifyOptions options;
};

/// Where the provenance of the parameters comes from.
struct IdentifyProvenance {
  std::string tool = "xcv-identify";
  std::string tool_version;  ///< "" -> the library version
  std::string created;       ///< ISO 8601 UTC; "" -> now
  std::string data_digest;   ///< e.g. IdentifyData::digest
};

/// Steps 1-5 on `cycles` (all of kind "excitation"; the last options.holdout are held out).
/// Errors: invalid options, no cycle or no cycle left to fit, a cycle PrepareCycle rejects, too
/// many saturated samples, a rank-deficient regressor (names the weak parameters and the joints
/// that barely move), a Ceres failure, or identified parameters that are not physical
/// (DynamicsParams::IsValid). `*out` is complete only on success.
Status IdentifyDynamics(const MachineConfig& machine, const std::vector<NamedCycle>& cycles,
                        const IdentifyOptions& options, const IdentifyProvenance& provenance,
                        IdentifyResult* out);

/// Regressor Y (3 x 15) of grid sample `k` of `cycle`: Dynamics::Regressor of the filtered
/// state, with the friction columns from `cycle.friction` (see PreparedCycle).
DynamicsRegressor CycleRegressor(const Dynamics& dynamics, const PreparedCycle& cycle,
                                 Eigen::Index k) noexcept;

/// Torque prediction errors of `params` over the used samples of `cycles`: vs the filtered
/// measured torque (`reference` 0), the unfiltered one (1) or the filtered truth (2; cycles
/// without truth are skipped).
TorqueErrors EvaluateTorque(const DynamicsParams& params, const std::vector<PreparedCycle>& cycles,
                            int reference);

/// The JSON report (format "xcv-identify-report" version 1): options, inputs, cycles, sample
/// counts, condition number, singular values, parameters (OLS, final, std dev), Ceres summary,
/// train / held-out errors, timings.
Json IdentifyReportToJson(const IdentifyResult& result);

/// Everything xcv-identify does.
struct IdentifyRequest {
  std::vector<std::string> logs;  ///< log files or directories
  std::string machine_path;       ///< machine config JSON
  std::string params_out;         ///< dynamics-parameter file to write ("" = none)
  std::string report_out;         ///< JSON report to write ("" = none)
  IdentifyOptions options;
  IdentifyProvenance provenance;                     ///< data_digest is filled from the inputs
  std::function<void(const std::string&)> progress;  ///< progress lines (may be empty)
};

/// Loads the machine and the logs, identifies, and writes the parameter file and the report
/// (atomically; parent directories are created). Before any work it checks the options and the
/// outputs: at least one output path, none naming an input (a log, also one in a log
/// directory; the machine config) or the other output (CheckOutputPaths), both writable
/// (PrepareOutputFile). On any failure nothing is written.
Status RunIdentify(const IdentifyRequest& request, IdentifyResult* result);

// --- signal processing building blocks (exposed for tests) --------------------------------------

/// Coefficients of a 2nd-order Butterworth low pass (bilinear transform with pre-warping):
/// y_k = b0 x_k + b1 x_k-1 + b2 x_k-2 - a1 y_k-1 - a2 y_k-2. `cutoff` < `sample_rate` / 2 [Hz].
struct Biquad {
  double b0 = 1.0, b1 = 0.0, b2 = 0.0, a1 = 0.0, a2 = 0.0;
};
Biquad ButterworthLowPass(double cutoff, double sample_rate) noexcept;

/// Zero-phase forward-backward filtering of `x` in place (amplitude response |H|^2, no phase).
/// The ends are padded by odd reflection over `pad` samples (clamped to size - 1; about
/// 3 sample_rate / cutoff lets the start-up transient die out) and the filter starts in the
/// steady state of the first padded value, so constants pass exactly and ramps up to the
/// transient's remainder.
void FiltFilt(const Biquad& filter, int pad, Eigen::Ref<Eigen::VectorXd> x);

/// The uniform grid t0, t0 + 1 / rate, ... up to t1 (t1 included when within 1e-9 of a grid
/// step: rounding does not drop the last sample) that identification and training resample a
/// cycle onto. kInvalidArgument ("time: ... spans more than ...") for a span of more than
/// kMaxResampledSamples grid samples or t1 < t0, before anything is allocated.
Status UniformGrid(double t0, double t1, double rate, std::vector<double>* grid);

/// Linear interpolation of the samples (t[i], x[i]) (t strictly increasing) at `tq`; held
/// constant outside [t.front(), t.back()].
void InterpolateLinear(const std::vector<double>& t, const Eigen::Ref<const Eigen::VectorXd>& x,
                       const std::vector<double>& tq, Eigen::Ref<Eigen::VectorXd> out);

}  // namespace xcv::offline
