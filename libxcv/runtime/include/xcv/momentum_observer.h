// Momentum-based excavation-force observer (eq. 7 of the paper), discrete at the 100 Hz rate,
// and the payload weighing that uses its steady state.
//
// With the generalised momentum p = M(theta) theta_d, the dynamics (xcv/dynamics.h) give
// p_dot = tau_u + tau_ext - tau_mu - beta, beta = g - C^T theta_d. The observer
//   r(t) = K0 (p(t) - p(0) - int_0^t (tau_u - tau_mu - beta + r) ds)
// obeys r_dot = K0 (tau_ext - r): a first-order low pass of the external torque with time
// constant 1/K0 per joint. Discretised with the trapezoidal rule over samples k-1, k
// (u = tau_u - tau_mu - beta, I = the integral):
//   I_k = I_{k-1} + dt/2 (u_{k-1} + r_{k-1} + u_k + r_k),   r_k = K0 (p_k - p_0 - I_k).
// r_k appears on both sides; solved in closed form per joint:
//   r_k = K0 (p_k - p_0 - I_{k-1} - dt/2 (u_{k-1} + r_{k-1} + u_k)) / (1 + K0 dt / 2)
//       = ((1 - K0 dt/2) r_{k-1} + K0 (p_k - p_{k-1} - dt/2 (u_{k-1} + u_k))) / (1 + K0 dt/2)
// (the second form, using r_{k-1} = K0 (p_{k-1} - p_0 - I_{k-1}), is what is computed),
// which is the bilinear (Tustin) transform of K0 / (s + K0): pole (1 - K0 dt/2)/(1 + K0 dt/2),
// positive (no ringing) while K0 dt < 2; the options keep K0 * max_dt <= 1 in this mode.
//
// That is ObserverDiscretisation::kTustin (the default), which treats every reading as the
// value AT its time stamp. Pressure sensors with an anti-alias filter (and the simulator, which
// logs the mean over each 10 ms period) report the MEAN over the period that ends at the time
// stamp; the trapezoid then integrates the actuation torque half a sample late against the
// momentum difference. ObserverDiscretisation::kPeriodMean integrates tau_u as that mean over
// the period (dt tau_u,k) and the point values tau_mu + beta with the trapezoid, so
//   e_k = (p_k - p_{k-1} - dt tau_u,k + dt/2 (tau_mu + beta)_{k-1} + dt/2 (tau_mu + beta)_k) / dt
// is the mean external torque over the period, and solves r_dot = K0 (e - r) exactly for e
// constant over the period (zero-order hold):
//   r_k = a r_{k-1} + (1 - a) e_k,   a = exp(-K0 dt),
// a pole in (0, 1) for every K0 dt > 0 (no K0 * max_dt limit in this mode). After a lost
// sample (dt > period) the one reading stands for the whole dt (an approximation).
//
// tau_u comes from the six cylinder pressures: F_i = A_head,i p_head,i - A_rod,i p_rod,i per
// cylinder group (areas of all `count` cylinders), tau_u = Kinematics::
// JointTorquesFromCylinderForces(theta, F). The estimate in the task space q = (px, py, phi) is
// f_ext = J^{-T} r with J = Kinematics::Jacobian(theta): (Fx [N], Fy [N], moment about the tooth
// [N m]), the wrench at the tooth tip that produces r. F_xcv = |(Fx, Fy)| / 1e5 N.
//
// Runtime contract: fixed-size state; Update / Reset are noexcept, allocation-free and bounded.
// Bad input (NaN / Inf, pressure out of range, a timestamp that does not advance, goes back or
// jumps more than max_dt) is reported by the status code and leaves the observer unchanged; the
// caller decides (hold, then Reset). Not thread-safe; one instance per control loop.
#pragma once

#include <array>
#include <memory>
#include <string>

#include "xcv/dynamics.h"
#include "xcv/kinematics.h"
#include "xcv/machine_config.h"
#include "xcv/status.h"
#include "xcv/types.h"

namespace xcv {

/// Force normalisation of F_xcv [N] (paper Sec. II-D / IV).
inline constexpr double kForceScale = 1.0e5;

/// Outcome of one observer update.
enum class ObserverStatus {
  kOk = 0,
  kStarted,             ///< first sample after construction or Clear(): r = 0 from here
  kNotFinite,           ///< time, an angle, a rate or a pressure is NaN or infinite
  kPressureOutOfRange,  ///< a pressure outside [options.min_pressure, options.max_pressure]
  kStaleTimestamp,      ///< time equal to the previous sample's
  kTimeWentBackwards,   ///< time before the previous sample's
  kTimeGap,             ///< time jumped by more than options.max_dt since the previous sample
  kSingularJacobian,    ///< |det J| below 1e-6 (straight arm); f_ext not defined
};

/// Stable lower-case name, e.g. "time_went_backwards".
const char* ObserverStatusName(ObserverStatus status) noexcept;

/// How Update turns the samples into the external-torque estimate (file comment).
enum class ObserverDiscretisation {
  kTustin = 0,  ///< trapezoid on every reading (readings are values at their time stamps)
  kPeriodMean,  ///< pressures are means over the preceding period; exact zero-order hold
};

/// Stable lower-case name: "tustin", "period_mean".
const char* ObserverDiscretisationName(ObserverDiscretisation d) noexcept;
/// Parses an ObserverDiscretisationName; false (out untouched) if unknown.
bool ParseObserverDiscretisation(const std::string& name, ObserverDiscretisation* out) noexcept;

struct MomentumObserverOptions {
  /// Observer gain per absolute joint [1/s] (bandwidth K0 / 2 pi [Hz]); default 3 Hz, in
  /// [kMinGain, kMaxGain].
  Vec3 gain = Vec3::Constant(2.0 * kPi * 3.0);
  /// 1 /s (0.16 Hz, a 1 s time constant): slower, the observer is blind to a dig's force (an
  /// exported bandwidth of 1e-9 Hz read 2e-3 N peaks on the shipped digs, so the force limit
  /// could never act, and every check passed it).
  static constexpr double kMinGain = 1.0;
  /// 1000 /s (159 Hz): far above the 100 Hz samples' Nyquist rate, no filtering left.
  static constexpr double kMaxGain = 1000.0;
  /// Nominal sample period [s] (documentation and gain check).
  double period = 0.01;
  /// Largest accepted time step [s]; larger steps (lost samples) are reported as kTimeGap.
  /// gain * max_dt must stay <= 1 (well below the K0 dt < 2 of a non-ringing Tustin pole).
  double max_dt = 0.05;
  /// Plausible range of a pressure reading [Pa] (sensor offset below 0, well above relief);
  /// outside it the sample is rejected.
  double min_pressure = -1.0e5;
  double max_pressure = 6.0e7;
  /// Discretisation (file comment). In the model file's observer object since xcv-model v3;
  /// a v2 file has no field for it and gives kTustin.
  ObserverDiscretisation discretisation = ObserverDiscretisation::kTustin;

  /// True if gains are > 0, period in (0, max_dt], gain * max_dt <= 1 for every joint (kTustin
  /// only), the discretisation is known and min_pressure < max_pressure; otherwise `why`
  /// (optional) names the field.
  bool IsValid(std::string* why) const;
};

/// Which JSON form of the options: with "discretisation" (xcv-model v3, what ...ToJson writes)
/// or without it (xcv-model v2: the field is then unknown, and the options are kTustin).
enum class ObserverJsonForm { kWithDiscretisation, kV2 };

/// Reads the options from their JSON form (payload.observer of the model file)
///   {"gain": [K0_boom, K0_arm, K0_bucket] [1/s], "period": [s], "max_dt": [s],
///    "min_pressure": [Pa], "max_pressure": [Pa], "discretisation": "tustin" | "period_mean"}
/// (every field of `form` required, unknown fields rejected) and validates them with IsValid;
/// `path` names the object in messages ("payload.observer.max_dt: must be >= period",
/// "payload.observer.discretisation: unknown \"zoh\" (tustin, period_mean)").
Status ParseMomentumObserverOptions(const Json& j, const std::string& path,
                                    MomentumObserverOptions* out,
                                    ObserverJsonForm form = ObserverJsonForm::kWithDiscretisation);
Json MomentumObserverOptionsToJson(const MomentumObserverOptions& options);

/// What the observer estimates each sample.
struct ObserverOutput {
  double time = 0.0;             ///< time of the sample [s]
  Vec3 tau_ext = Vec3::Zero();   ///< r: external torque estimate, absolute angles [N m]
  Vec3 f_ext = Vec3::Zero();     ///< J^{-T} r: (Fx [N], Fy [N], moment about tooth [N m]), frame O
  double f_xcv = 0.0;            ///< |(Fx, Fy)| / kForceScale [-]
  Vec3 tau_u = Vec3::Zero();     ///< actuation torque from the pressures [N m]
  Vec3 momentum = Vec3::Zero();  ///< p = M theta_d [kg m^2 / s]
};

/// Cylinder group forces (boom, arm, bucket) [N], positive pushing, from the six pressures
/// [Pa] (boom head, boom rod, arm head, arm rod, bucket head, bucket rod):
/// F = HeadArea() p_head - RodArea() p_rod (all cylinders of the group).
Vec3 CylinderForcesFromPressures(const MachineConfig& config,
                                 const std::array<double, 6>& pressure) noexcept;

/// Task-space wrench (Fx [N], Fy [N], M [N m]) at the tooth of joint torques `tau` [N m] at
/// absolute angles `theta` [rad]: solves J^T f = tau. Returns false (f untouched) if
/// |det J| < 1e-6.
bool TaskWrenchFromJointTorque(const Kinematics& kin, const Vec3& theta, const Vec3& tau,
                               Vec3* f) noexcept;

/// F_xcv = |(f(0), f(1))| / kForceScale for a task-space wrench f.
inline double ForceXcv(const Vec3& f) noexcept { return f.head<2>().norm() / kForceScale; }

class MomentumObserver {
 public:
  /// Builds an observer for the front `config` (validated by ParseMachineConfig) and the
  /// dynamics `params`. Errors: invalid options (message names the field) or parameters that
  /// fail CheckDynamicsParams against `config`.
  static Status Create(const MachineConfig& config, const DynamicsParams& params,
                       const MomentumObserverOptions& options,
                       std::unique_ptr<MomentumObserver>* out);

  /// One sample: time [s], absolute angles `theta` [rad], absolute rates `theta_d` [rad/s],
  /// six cylinder pressures [Pa]. The first valid sample (after Create or Clear) starts the
  /// observer (kStarted, r = 0, p_0 = M theta_d). On any error status nothing changes.
  ObserverStatus Update(double time, const Vec3& theta, const Vec3& theta_d,
                        const std::array<double, 6>& pressure) noexcept;

  /// As Update, with the actuation torque `tau_u` [N m] (conjugate to the absolute angles)
  /// given directly instead of pressures.
  ObserverStatus UpdateWithTorque(double time, const Vec3& theta, const Vec3& theta_d,
                                  const Vec3& tau_u) noexcept;

  /// Restarts at this sample: r = 0, p_0 = M(theta) theta_d, integral 0. Errors as Update (a
  /// restart accepts any finite time). On an error nothing changes.
  ObserverStatus Reset(double time, const Vec3& theta, const Vec3& theta_d,
                       const std::array<double, 6>& pressure) noexcept;
  ObserverStatus ResetWithTorque(double time, const Vec3& theta, const Vec3& theta_d,
                                 const Vec3& tau_u) noexcept;

  /// Forgets everything; the next valid Update starts the observer.
  void Clear() noexcept;

  bool started() const noexcept { return started_; }
  /// Output of the last accepted sample (zero before the first one).
  const ObserverOutput& output() const noexcept { return out_; }
  const MomentumObserverOptions& options() const noexcept { return options_; }
  const Dynamics& dynamics() const noexcept { return dyn_; }
  const Kinematics& kinematics() const noexcept { return kin_; }

 private:
  MomentumObserver(const MachineConfig& config, const DynamicsParams& params,
                   const MomentumObserverOptions& options);
  ObserverStatus Step(double time, const Vec3& theta, const Vec3& theta_d, const Vec3& tau_u,
                      bool restart) noexcept;
  ObserverStatus CheckPressures(const std::array<double, 6>& pressure) const noexcept;

  MomentumObserverOptions options_;
  Kinematics kin_;
  Dynamics dyn_;
  // State of sample k-1. Equivalent to (p_0, I_{k-1}) through r_{k-1} = K0 (p_{k-1} - p_0 -
  // I_{k-1}), but without the ever-growing integral (no loss of precision over long runs).
  bool started_ = false;
  Vec3 u_prev_ = Vec3::Zero();   // u_{k-1} = tau_u - tau_mu - beta [N m]
  Vec3 fb_prev_ = Vec3::Zero();  // (tau_mu + beta)_{k-1} [N m]
  ObserverOutput out_;           // time, r, p of sample k-1
};

/// Outcome of adding a sample to the payload weigher.
enum class PayloadStatus {
  kOk = 0,     ///< sample added; ready() tells whether the window is full
  kMoving,     ///< some |theta_d| > max_rate: the window was emptied
  kNotFinite,  ///< the sample was ignored: not finite, or a force beyond kMaxSampleForce
};

/// Soil mass [kg] in the bucket from a steady-state observer output at a held pose (theta_d ~
/// 0, transient of about 5 / K0 over): the weight of the payload is the only external force, so
/// f_ext = (0, -m g, moment) wherever in the bucket the soil's centre of mass lies, and
/// m = -Fy / g with g = kGravity. Negative values mean the model over-predicts the front's
/// own weight (or something lifts the bucket).
inline double PayloadMass(const ObserverOutput& out) noexcept { return -out.f_ext.y() / kGravity; }

/// Averages PayloadMass over a sliding window of held-pose samples (fixed capacity, no
/// allocation). Typical use: after the dig, hold the pose, wait about 5 / K0, then Add every
/// sample until ready().
///
/// A weight is vertical: the window's mean horizontal force |mean f_ext.x| above
/// `max_side_force` means something else pushes on the bucket (it rests against the ground
/// or an obstacle), and the window is not ready however full it is (contact()). A contact
/// whose force is vertical (the bucket set straight down on flat ground) is not seen.
/// A tare holds only at its pose: a window held elsewhere is not ready either (tare_matches()).
/// The window is stored in place (about 20 kB for kMaxWindow samples of mass, side force and
/// pose): keep the weigher as a member or static, not on a small task stack.
class PayloadWeigher {
 public:
  static constexpr int kMaxWindow = 512;
  /// kMaxPlausibleForce (1e9 N, 100,000 t): no machine's observer reads that; a sample with
  /// |f_ext.x| or |f_ext.y| beyond it is refused (kNotFinite), so the window's sums and spread
  /// cannot overflow.
  static constexpr double kMaxSampleForce = kMaxPlausibleForce;

  /// `window` samples (clamped to [1, kMaxWindow]); samples with any |theta_d| above
  /// `max_rate` [rad/s] empty the window (a NaN bound: every sample); a window whose mean
  /// |f_ext.x| exceeds `max_side_force` [N] is in contact; a window whose mean pose is more
  /// than `max_tare_pose_error` [rad] (any joint) from the tare's is not weighed against it.
  explicit PayloadWeigher(int window = 50, double max_rate = kDefaultMaxRate,
                          double max_side_force = kDefaultMaxSideForce,
                          double max_tare_pose_error = kDefaultMaxTarePoseError) noexcept;

  /// 0.05 rad/s. At the held pose the simulated machine's rates (5e-3 rad/s of gyro noise and
  /// the joint loop's micro-motion, 0.014-0.015 rad/s RMS) passed a 0.02 rad/s gate so rarely
  /// that the 50-sample window filled in 26 of the closed-loop suite's 66 rounds, against 62-63
  /// at 0.05 (0.1 weighs the same; docs/evaluation.md, "Payload"). On a machine the gate has
  /// to sit above its own held-pose rate noise: check with its logs.
  static constexpr double kDefaultMaxRate = 0.05;

  /// 1 kN, 100 kg of weight: in the closed-loop suite over five network seeds (1e5 Pa of
  /// pressure noise, about 1 kN per sample) the 270 held windows on clean terrain read at most
  /// 0.35 kN (the identified model's bias), and the windows of a bucket left against the rock or
  /// the pipe after a retreat that still weighed 180-690 kg wrong read 1.25-1.7 kN
  /// (docs/evaluation.md, "Payload").
  static constexpr double kDefaultMaxSideForce = 1000.0;
  /// 0.02 rad (1.1 deg). A torque offset that reads 42 kg untared (6 / -4 / 1.5 kN m, what a
  /// few 0.1 MPa of pressure offsets give) reads 2.0-2.3 kg off against a tare taken 0.02 rad
  /// away on the boom, 10.9 kg at 0.1 rad (0.3-0.4 / 2.0 kg on the arm; ATareHoldsOnlyAtItsPose
  /// in tests/runtime/momentum_observer_test.cc); the error grows with the offset.
  static constexpr double kDefaultMaxTarePoseError = 0.02;

  /// A sample at absolute angles `theta` [rad] with rates `theta_d` [rad/s].
  PayloadStatus Add(const ObserverOutput& out, const Vec3& theta, const Vec3& theta_d) noexcept;
  void Clear() noexcept;

  /// The window is full, not in contact and at the tare's pose (if there is a tare).
  bool ready() const noexcept { return count_ >= window_ && !contact() && tare_matches(); }
  int count() const noexcept { return count_ < window_ ? count_ : window_; }
  /// Mean payload mass over the samples in the window [kg] (0 if empty), against the tare.
  double mass() const noexcept;
  /// Standard deviation of the samples in the window [kg] (0 if fewer than 2).
  double spread() const noexcept;
  /// Mean f_ext.x over the samples in the window [N] (0 if empty), against the tare.
  double side_force() const noexcept;
  /// |side_force()| > max_side_force: the bucket is pushed by something other than a weight.
  bool contact() const noexcept;

  /// Tare: the mean observed force (f_ext.x, f_ext.y) [N] of the empty bucket held at `pose`
  /// (absolute angles [rad]; another weigher's mean_force() and mean_pose() after the dump).
  /// mass() and side_force() are then measured against it, so whatever the observer reads at
  /// that pose without a payload (the identified model's bias, pressure sensor offsets)
  /// cancels; a torque offset cancels exactly only at the pose it was taken, so a window more
  /// than max_tare_pose_error from it is not ready. No tare by default; Clear() keeps it.
  void SetTare(const Vec2& empty_force, const Vec3& pose) noexcept;
  bool has_tare() const noexcept { return has_tare_; }
  const Vec2& tare() const noexcept { return tare_; }  ///< zero without a tare
  const Vec3& tare_pose() const noexcept { return tare_pose_; }
  /// max_i |mean_pose()_i - tare_pose()_i| [rad]; 0 without a tare or samples.
  double tare_pose_error() const noexcept;
  /// No tare, or a tare within kMaxSampleForce and the window within max_tare_pose_error of
  /// its pose (a NaN: false).
  bool tare_matches() const noexcept;
  /// Mean observed (f_ext.x, f_ext.y) over the window [N], without the tare (0 if empty).
  Vec2 mean_force() const noexcept;
  /// Mean absolute angles of the window's samples [rad] (0 if empty).
  Vec3 mean_pose() const noexcept;

 private:
  double Mean(const std::array<double, kMaxWindow>& v) const noexcept;

  std::array<double, kMaxWindow> samples_{};
  std::array<double, kMaxWindow> side_{};  // f_ext.x of the same samples [N]
  std::array<Vec3, kMaxWindow> poses_{};   // theta of the same samples [rad]
  int window_ = 50;
  double max_rate_ = 0.02;
  double max_side_force_ = kDefaultMaxSideForce;
  double max_tare_pose_error_ = kDefaultMaxTarePoseError;
  bool has_tare_ = false;
  Vec2 tare_ = Vec2::Zero();       // empty bucket's (f_ext.x, f_ext.y) at tare_pose_ [N]
  Vec3 tare_pose_ = Vec3::Zero();  // [rad]
  int count_ = 0;  // samples added since the last Clear (saturates at window_)
  int next_ = 0;   // ring-buffer write index
};

}  // namespace xcv
