// The on-board digging planner (issue 6, paper Sec. III-IV): plans the nominal dig from a scan
// and, every 10 ms, estimates the excavation force and modulates the DMP so that force does not
// build up past the expert's level.
//
//   Init(model)                      set-up: allocates everything (observer, extractor, plan)
//   Begin(scan, sensors)             T from the scan (xcv/dig_task.h), terrain profile, start
//                                    p0(T) (on the scanned surface), nominal plan
//                                    (preview; deepened below the scan if it cuts less than
//                                    planner.min_cut_area); -> kDigging
//   Step(sensors) every 10 ms        checks -> observer -> F_xcv -> lead (xcv/force_lead.h)
//                                    -> C (eq. 12-13; from planner.modulation_onset x F_th,
//                                    turned toward the observed force by
//                                    planner.force_blend, plus the target's lead on the
//                                    measured tooth taken out by planner.tracking_relief;
//                                    below planner.recovery_band x F_th back toward the
//                                    nominal plan) -> DMP step
//                                    (eq. 10-11; + the plan's deepening) -> carve + bucket
//                                    angle (Sec. III-C, or
//                                    the model's bucket schedule) -> IK -> joint targets
//
// State machine:
//   kIdle --Begin ok--> kDigging --tau elapsed--> kDone
//   kDigging --bad sensor input / steps_too_fast / unreachable--> kFault (hold the last target)
//   kDigging --F > retreat_factor F_th--> kRetreat (tooth target: the measured tooth moved by
//                                         retreat_lift along the observed force, the way the
//                                         ground pushes the bucket; held; the measured
//                                         pose, clamped into the limits, if that is out of
//                                         reach)
//   kDone, kRetreat --bad sensor input--> kFault;  a failed Init, then Step --> kFault
//   any --Reset() or a successful Init--> kIdle;  Begin is accepted in kIdle, kDone, kFault and
//   kRetreat.
// A fault or retreat is latched with its reason until Begin, Reset or Init; commands stay
// defined (the last finite joint target) in every state.
//
// Runtime contract: Begin and Step are noexcept and allocation-free after Init; every size is
// fixed (NominalPlan, TerrainProfile). The start pose (Begin's p0 with the first bucket angle,
// start_pose()) must be reached by the machine before the dig: Begin does not approach it, and
// checks the machine's pose against it only with PlannerOptions::max_start_error set (off by
// default), so a first target far from the machine is the caller's to avoid (Begin, read
// start_pose(), Reset, move there, Begin again on the same scan).
//
// max_sensor_age bounds the time between consecutive samples (sample time stamps, not the
// loop's clock: a frozen sensor with fresh stamps is not seen, and one stamp covers all
// channels), so the first Step must come within it of Begin's sample.
//
// Not thread-safe: one thread calls Init, Begin, Step and Reset. Init replaces the planner's
// parts: pointers from nominal(), profile(), observer() and kinematics() are invalid after it.
// Keep the Planner (15.6 kB) and the Model (14.3 kB; sizes of this build, x86-64) as members
// or statics, not on a small task stack; Init takes about 4.3 MB of heap with the shipped
// model at the default max_scan_points (measured with mallinfo2, session 21).
#pragma once

#include <array>
#include <limits>
#include <memory>
#include <vector>

#include "xcv/bucket_angle.h"
#include "xcv/dig_task.h"
#include "xcv/force_lead.h"
#include "xcv/kinematics.h"
#include "xcv/model_file.h"
#include "xcv/momentum_observer.h"
#include "xcv/status.h"

namespace xcv {

enum class PlannerState { kIdle = 0, kDigging, kDone, kRetreat, kFault };
const char* PlannerStateName(PlannerState state) noexcept;

/// Why the planner is where it is (kNone while all is well).
enum class PlannerReason {
  kNone = 0,
  kNotInitialised,    ///< Init did not succeed
  kNotDigging,        ///< Step in kIdle (the output holds; done and retreat keep observing)
  kAlreadyDigging,    ///< Begin while digging: the dig is stopped (fault), Begin again
  kScanUnusable,      ///< Begin: no task parameters from the scan
  kStartUnreachable,  ///< Begin: p0(T) has no inverse in the limits with any bucket angle
                      ///< near the first one (NearestReachablePhi)
  kPlanFailed,        ///< Begin: the nominal rollout failed, or F_th(T) is not finite and > 0
  /// a sensor value is NaN or infinite; also the DMP's step giving a non-finite state, which
  /// no input reaches after a Begin whose nominal rollout succeeded (the shaping is the
  /// rollout's, the coupling comes from range-checked sensor values): a defensive check
  kNotFinite,
  kTimeWentBackwards,   ///< sensor time not after the previous sample's
  kStaleInput,          ///< sensor time more than max_sensor_age (or the observer's max_dt)
                        ///< after the previous sample
  kAngleOutOfRange,     ///< a relative joint angle outside the limits (+ angle_margin)
  kPressureOutOfRange,  ///< a pressure outside the observer's plausible range
  kObserverFault,       ///< the observer rejected the sample otherwise (singular Jacobian)
  kForceLimit,          ///< F_xcv above retreat_factor * F_th: retreat
  kTargetUnreachable,   ///< the DMP target has no inverse kinematics within the limits
  /// an absolute joint rate above PlannerOptions::max_joint_rate (appended after the others:
  /// their codes keep their values)
  kRateOutOfRange,
  /// while digging, the plan ran more than PlannerOptions::max_plan_lead DMP steps ahead of
  /// the sensor clock (PlannerOptions::kPlanClockTolerance allowed): the caller steps faster
  /// than the plan's period, which would run the dig faster than planned (each Step advances
  /// the DMP by one dmp.dt)
  kStepsTooFast,
  /// Begin: PlannerOptions (options() may be changed after Init) fail PlannerOptions::Error or
  /// BucketAngleOptions::IsValid
  kInvalidOptions,
  /// Begin: the machine's pose (the Begin sample's angles) is more than
  /// PlannerOptions::max_start_error from the dig's start pose on some joint; start_pose() is
  /// set: move the machine there, then Begin again
  kNotAtStart,
};
const char* PlannerReasonName(PlannerReason reason) noexcept;

/// One 100 Hz sensor sample.
struct PlannerInput {
  double time = 0.0;          ///< [s], strictly increasing
  Vec3 theta = Vec3::Zero();  ///< absolute joint angles boom, arm, bucket [rad]
  /// Their rates [rad/s], from the IMUs' gyros: raw differenced angle readings are too noisy
  /// for the observer (every shipped dig retreats with them); without gyros, an
  /// AngleRateFilter at its default 0.5 Hz (xcv/angle_rates.h, docs/shadow_mode.md).
  Vec3 theta_d = Vec3::Zero();
  /// Gauge cylinder pressures [Pa] (absolute transducers read about 0.1 MPa high, which the
  /// payload weighing feels): boom head, boom rod, arm head, arm rod, bucket head, bucket rod.
  std::array<double, 6> pressure{};
};

/// What the planner commands and reports each step.
struct PlannerOutput {
  PlannerState state = PlannerState::kIdle;
  PlannerReason reason = PlannerReason::kNotInitialised;
  /// Absolute joint-angle targets [rad] (held when not digging), in Kinematics::Inverse's
  /// canonical form: th1 in [-pi, pi], th2 = th1 + rel2, th3 = th2 + rel3 with the relative
  /// angles in [-pi, pi]. Continuous along a dig, but it may be 2 pi from what a link's IMU
  /// reports (the shipped model's bucket ends its dig near -3.5 rad, which an IMU reporting in
  /// (-pi, pi] reads as +2.8): a joint controller compares target and measurement modulo
  /// 2 pi. The inputs may use any 2 pi representative (CheckInput wraps the relative angles).
  Vec3 theta_target = Vec3::Zero();
  /// theta_target is a pose this planner commanded (a Begin's start pose, a dig's target or a
  /// held pose inside the joint limits), kept through Reset and faults, and through a later
  /// Init if it lies inside the new model's joint limits. False from the first Init until a
  /// Begin succeeds: theta_target is then zero, outside the joint limits, and must not be
  /// commanded (hold the machine where it is).
  bool has_target = false;
  /// Rate of theta_target [rad/s]: its change over the last DMP step / dt while digging, zero
  /// whenever the target is held (done, retreat, fault, idle). A joint-rate feed-forward for a
  /// machine controller that takes velocity references; the shipped calibration was measured
  /// on position targets alone, and with this feed-forward the simulator's modulated peaks
  /// rise to 1.15-1.27 F_th on six of the nine clean cases (`xcv-eval --feedforward`, session
  /// 21): re-validate before using it.
  Vec3 theta_d_target = Vec3::Zero();
  Vec2 tip_target = Vec2::Zero();  ///< tooth target, frame O [m]
  double phi = 0.0;                ///< bucket angle of the target [rad]
  double f_xcv = 0.0;              ///< observed |(Fx, Fy)| / 1e5 N [-]
  /// What eq. (12) compares with planner.modulation_onset x F_th: f_xcv + planner.force_lead
  /// * its rising rate (xcv/force_lead.h); f_xcv when the lead is 0 [-]
  double f_modulation = 0.0;
  double f_threshold = 0.0;        ///< F_th(T) / 1e5 N, the expert's level [-]
  /// C in the DMP frame (eq. 13, planner.force_blend), or the recovery term (RecoveryTerm)
  Vec2 coupling = Vec2::Zero();
  double phase = 1.0;              ///< DMP phase s [-]
  int step = 0;                    ///< DMP steps since Begin
  BucketAngleStatus bucket = BucketAngleStatus::kOk;
};

struct PlannerOptions {
  /// Modulation on (eq. 12-13); default from the model's PlannerParams.
  bool modulation = true;
  /// Relative joint angles may exceed the limits by this before a fault, at Begin and at every
  /// Step [rad], in [0, kMaxAngleMargin] (a margin of 1e3 switched the check off).
  double angle_margin = 0.05;
  static constexpr double kMaxAngleMargin = 0.5;  ///< about 29 deg
  /// A measured absolute joint rate above this is a sensor fault [rad/s]. The cylinders' flow
  /// limits keep the front slow: every shipped log (digs and excitation) stays below 1.1 rad/s.
  /// Without the check a finite but absurd gyro reading (1e300 rad/s) reached the observer,
  /// whose momentum then read as an infinite force and retreated for force_limit.
  double max_joint_rate = 5.0;
  /// Step advances the DMP by one dmp.dt whatever time has passed: a caller that steps at 1 kHz
  /// on a 10 ms plan would dig ten times faster than planned. While digging, the planner keeps
  /// the plan's lead on the sensor clock allowing kPlanClockTolerance, lead += dmp.dt - (1 +
  /// kPlanClockTolerance) x (time since the previous sample), never below -1 step (late or
  /// lost samples do not buy credit for early ones), and faults with kStepsTooFast once it
  /// exceeds this many DMP steps [-]. 2 passes the shipped logs' jittered time stamps (samples
  /// 3.7-30 ms apart; their largest lead, from any sample and without the tolerance, is 0.64
  /// steps) and a loop paced by a 1024 Hz tick (9.77 ms), and stops a 1 kHz caller at its third
  /// step and one 15 % fast (8.5 ms) at its 31st. >= 1 (Init refuses less); infinity: no check.
  double max_plan_lead = 2.0;
  /// A caller's period may be this much shorter than dmp.dt for good (a clock or tick that is
  /// not quite the plan's; the dig is then that much faster) [-].
  static constexpr double kPlanClockTolerance = 0.1;
  /// Retreat: the tooth target is the measured tooth moved this far along the observed force on
  /// it, the way the ground pushes the bucket (along the terrain's upward normal if that force
  /// is zero) [m]. If no bucket angle reaches that point, the measured pose is held instead.
  double retreat_lift = 0.3;
  /// Use the Sec. III-C rule for the bucket angle even when the model carries a bucket schedule
  /// (TrajectoryModel::bucket_schedule; read at Begin).
  bool bucket_rule = false;
  /// Start on the scanned surface: p0(T) at the height of the planner's ground
  /// (PlannerGroundProfile) at its x, whether the start model predicts it above or below (the
  /// demos' digs start where the tooth reaches the scanned surface; docs/evaluation.md). false:
  /// p0(T) as the start model predicts it.
  bool start_on_surface = true;
  /// planner.min_cut_area's offset lowers each point of the plan below the scan by at most
  /// this many times its own depth below it (>= 1; 1: at most twice as deep). 3 with a 12 s dig
  /// met slope28's fill in four seeds of five instead of two (docs/evaluation.md, "Minimum
  /// cut"); not the default: at the experts' 8 s it met the buried rock harder.
  double min_cut_depth_factor = 1.0;
  static constexpr double kMaxMinCutDepthFactor = 100.0;  ///< Init refuses a larger factor
  /// Begin faults with kNotAtStart when any joint of the Begin sample's pose is more than this
  /// from the dig's start pose (relative angles, modulo 2 pi) [rad]: the first targets would
  /// otherwise pull the machine there at its joint controllers' full rate. > 0; infinity (the
  /// default): not checked, for callers that begin away from the start on purpose (shadow
  /// mode begins where the expert's tooth enters the ground). On a machine, set it (e.g. 0.05
  /// rad) and Begin, move to start_pose(), Begin again on the same scan.
  double max_start_error = std::numeric_limits<double>::infinity();
  BucketAngleOptions bucket;

  /// What is wrong with the numbers above ("max_plan_lead must be >= 1 DMP step"), nullptr if
  /// nothing. Init refuses such options and Begin faults with kInvalidOptions; Begin takes a
  /// copy that Step reads, so options() changed during a dig take effect at the next Begin
  /// (Step read them live before session 20: a NaN angle_margin set mid-dig switched the angle
  /// check off). noexcept, no allocation.
  const char* Error() const noexcept;
};

/// The planner's ground from a scan: 2 cm nodes over x = 1-15 m of frame O, linear between the
/// samples of the scan's binned trench profile (TerrainFeatureExtractor::profile_x / profile_y:
/// n >= 2 samples, x ascending). Beyond the end samples, up to x_min / x_max (the extraction's
/// ROI, DigTaskParams::extractor), it follows the ground fit `ground` (eq. 8 of the ground band
/// beside the trench, DigTask::ground.surface), continued from the end sample's height; beyond
/// x_min / x_max it holds. The scanner on the cab does not reach a steep slope's far part (the
/// samples of a 35 deg slope end at x = 8.75 m, docs/evaluation.md): held flat, the ground there
/// lay up to 2 m below the slope. What the start point, the bucket angle and
/// planner.min_cut_area see; xcv-train measures the experts' cuts on the same. False (profile
/// empty) on bad samples or a fit that is not finite where it is needed.
bool PlannerGroundProfile(const double* xs, const double* ys, int n, const TerrainSurface& ground,
                          double x_min, double x_max, TerrainProfile* out) noexcept;

class Planner {
 public:
  Planner();
  ~Planner();
  Planner(const Planner&) = delete;
  Planner& operator=(const Planner&) = delete;

  /// Set-up from a loaded model (ReadModel checked it): builds the observer (model.observer,
  /// its discretisation included), the task extractor (model.dig_task, the settings of
  /// training; for scans of up to `max_scan_points`), the fixed-size plan and profile.
  /// Allocates.
  Status Init(const Model& model, std::size_t max_scan_points = 40000);

  /// Starts a dig. From the scan ([M, 3] frame O): T (xcv/dig_task.h), the terrain profile (the
  /// trench's), p0 = start_model(T) (on that profile, PlannerOptions::start_on_surface),
  /// the nominal plan (nominal()), the DMP at p0 at rest; the
  /// observer restarts at `now`. Returns kDigging, or kFault with the reason. noexcept, no
  /// allocation for a TerrainPoints or a block of one (a scan in another layout, e.g. a
  /// column-major matrix, is copied by the Eigen::Ref at the call, which allocates).
  /// `modulation` < 0 keeps PlannerOptions::modulation, 0 off, 1 on.
  PlannerState Begin(const Eigen::Ref<const TerrainPoints>& scan, const PlannerInput& now,
                     int modulation = -1) noexcept;

  /// One 100 Hz step (see the file comment). noexcept, no allocation, bounded.
  const PlannerOutput& Step(const PlannerInput& in) noexcept;

  /// Back to kIdle (the last target is kept in output()).
  void Reset() noexcept;

  /// The model of the last Init past its option checks (a copy; a later step of that Init may
  /// have failed: ready only after a successful one). output(), state(), options() and model()
  /// may be called at any time; the accessors from task() on read the parts Init builds and
  /// mean something after one Init has succeeded: nominal(), profile(), observer() and
  /// kinematics() return null until then (and after a failed Init).
  const Model& model() const noexcept { return model_; }
  PlannerOptions& options() noexcept { return options_; }
  const PlannerOutput& output() const noexcept { return out_; }
  PlannerState state() const noexcept { return out_.state; }
  /// After a successful Begin: T, its extraction, p0, the start pose's joint angles and the
  /// nominal plan (preview, for display and the evaluation). start_pose() is also set by a
  /// Begin that faults not_at_start (or fails after that check).
  const TaskParams& task() const noexcept { return task_.task; }
  const DigTask& dig_task() const noexcept { return task_; }
  bool task_in_range() const noexcept { return in_range_; }
  const Vec2& start() const noexcept { return start_; }
  const Vec3& start_pose() const noexcept { return start_pose_; }
  const NominalPlan* nominal() const noexcept { return ready_ ? plan_.get() : nullptr; }
  /// The scan's trench profile; carved along the dig only when the bucket angle is the rule's.
  const TerrainProfile* profile() const noexcept { return ready_ ? profile_.get() : nullptr; }
  /// The network's plan's cut of the scanned ground [m^2] (CutArea) and the offset [m] by which
  /// the plan was deepened below it for planner.min_cut_area (0: not deepened; nominal()'s
  /// positions and velocities and the targets include it, the velocities as the network's plus
  /// the offset's backward difference over dmp.dt, as Step's target rates).
  double plan_cut_area() const noexcept { return cut_area_; }
  double plan_deepening() const noexcept { return deepen_; }
  const MomentumObserver* observer() const noexcept { return ready_ ? observer_.get() : nullptr; }
  const Kinematics* kinematics() const noexcept { return ready_ ? kin_.get() : nullptr; }
  bool modulation() const noexcept { return modulation_; }
  /// Whether this dig's bucket angle follows the model's bucket schedule (else the rule).
  bool bucket_scheduled() const noexcept { return scheduled_; }

 private:
  PlannerState Fail(PlannerState state, PlannerReason reason) noexcept;
  PlannerReason CheckInput(const PlannerInput& in) const noexcept;
  // The relative angles of `theta` inside the joint limits widened by the dig's angle_margin.
  bool AnglesInRange(const Vec3& theta) const noexcept;
  bool Target(const Vec2& tip, const Vec2& velocity, bool carve) noexcept;
  // Holds the measured pose `theta` (clamped into the joint limits) as the target.
  void HoldPose(const Vec3& theta) noexcept;
  // The bucket angle the dig asks for at `tip` moving with `velocity` after `steps_` steps: the
  // schedule's (kOk; kNoReachableAngle with last_phi if it has no solution) or the rule's.
  BucketAngleResult WantedPhi(const Vec2& tip, const Vec2& velocity, double last_phi) noexcept;
  // `p` of step `step` deepened below the scanned ground for planner.min_cut_area (the offset
  // ramped in from 0 to 1 over u = 0.2-0.35); Begin builds the deepened plan with it.
  Vec2 Deepened(const Vec2& p, int step) const noexcept;
  // The deepening of the nominal plan at step `step` (clamped to the plan): plan_ - plain_,
  // zero if the plan is not deepened.
  Vec2 PlanOffset(int step) const noexcept;
  // Its rate at step `step` given `offset` = PlanOffset(step) (Step has it already), the
  // backward difference over dmp.dt: in Step's target rates and the deepened plan's velocities.
  Vec2 PlanOffsetRate(int step, const Vec2& offset) const noexcept;

  bool ready_ = false;
  Model model_;
  PlannerParams params_;
  PlannerOptions options_;
  PlannerOptions dig_options_;  // options_ as Init / the last Begin checked them: Step reads these
  std::unique_ptr<Kinematics> kin_;
  std::unique_ptr<MomentumObserver> observer_;
  std::unique_ptr<DigTaskExtractor> extractor_;
  std::unique_ptr<NominalPlan> plan_;
  // The network's plan before planner.min_cut_area's deepening (Begin's scratch while it
  // bisects for the offset); read only if deepen_ > 0.
  std::unique_ptr<NominalPlan> plain_;
  std::unique_ptr<TerrainProfile> profile_;
  std::unique_ptr<TerrainProfile> ground_;  // the scanned profile, never carved
  std::vector<double> profile_x_, profile_y_;  // trench bins for SetFromSamples, sized by Init
  CollisionTriangle triangle_;
  Dmp2 dmp_;
  ForceLead lead_;
  DigTask task_;
  bool in_range_ = false;
  bool recover_ = false;  // planner.recovery_time on and T near the trained range
  double cut_area_ = 0.0;  // [m^2] the network's plan's
  double deepen_ = 0.0;    // planner.min_cut_area's offset [m], 0: off
  bool modulation_ = true;
  bool scheduled_ = false;
  Vec2 start_ = Vec2::Zero();
  Vec3 start_pose_ = Vec3::Zero();
  Vec2 last_tip_ = Vec2::Zero();
  double last_time_ = 0.0;
  double plan_lead_ = 0.0;  // [s] the DMP's time since Begin minus the sensor clock's
  int steps_ = 0;
  PlannerOutput out_;
};

}  // namespace xcv
