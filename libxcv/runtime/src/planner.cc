#include "xcv/planner.h"

#include <algorithm>
#include <cmath>

#include "xcv/types.h"

namespace xcv {
namespace {

// The planner's reason for a sample the observer refused (its own checks name most of these
// first; the observer's limits, e.g. max_dt below max_sensor_age, can be tighter).
PlannerReason ObserverReason(ObserverStatus status) noexcept {
  switch (status) {
    case ObserverStatus::kNotFinite:
      return PlannerReason::kNotFinite;
    case ObserverStatus::kPressureOutOfRange:
      return PlannerReason::kPressureOutOfRange;
    case ObserverStatus::kStaleTimestamp:
    case ObserverStatus::kTimeWentBackwards:
      return PlannerReason::kTimeWentBackwards;
    case ObserverStatus::kTimeGap:
      return PlannerReason::kStaleInput;
    default:
      return PlannerReason::kObserverFault;
  }
}

// Terrain profile grid of the bucket angle: 2 cm from 1 m to 15 m in front of the swing axis.
constexpr double kProfileX0 = 1.0;
constexpr double kProfileDx = 0.02;
constexpr int kProfileNodes = 701;
// Profile bins copied from the extractor (more are dropped; a scan gives a few hundred).
constexpr int kMaxProfileBins = 4096;
// Heading for the first bucket angle: the nominal plan's velocity this many steps in.
constexpr int kHeadingStep = 20;
// The recovery trusts the nominal plan: only for tasks within these margins of the trained
// range (beyond them the plan is the network's extrapolation; slope35, about 5 deg outside,
// peaked at 1.66 F_th with the recovery and 1.34 without). The margins keep a re-scan of the
// trained ground (1e-6 deg outside after round 2 of slope28) and a trench a little deeper.
constexpr double kRecoverySlopeMargin = 2.0 * kPi / 180.0;  // [rad]
constexpr double kRecoveryDepthMargin = 0.1;                // [m]
// planner.min_cut_area: the largest offset below the plan [m] (each point goes down by at most
// PlannerOptions::min_cut_depth_factor times its own depth below the scan), the phase over which it
// ramps in (0 before u = kDeepenStart, full from kDeepenFull: the plunge stays as planned, the drag
// goes deeper; docs/evaluation.md) and the bisection steps that find it (resolution 0.3 m / 2^20).
constexpr double kDeepenMax = 0.3;
constexpr double kDeepenStart = 0.2;
constexpr double kDeepenFull = 0.35;
constexpr int kDeepenIterations = 20;

bool Finite(const Vec3& v) noexcept { return v.allFinite(); }

}  // namespace

const char* PlannerStateName(PlannerState state) noexcept {
  switch (state) {
    case PlannerState::kIdle:
      return "idle";
    case PlannerState::kDigging:
      return "digging";
    case PlannerState::kDone:
      return "done";
    case PlannerState::kRetreat:
      return "retreat";
    case PlannerState::kFault:
      return "fault";
  }
  return "unknown";
}

const char* PlannerReasonName(PlannerReason reason) noexcept {
  switch (reason) {
    case PlannerReason::kNone:
      return "none";
    case PlannerReason::kNotInitialised:
      return "not_initialised";
    case PlannerReason::kNotDigging:
      return "not_digging";
    case PlannerReason::kAlreadyDigging:
      return "already_digging";
    case PlannerReason::kScanUnusable:
      return "scan_unusable";
    case PlannerReason::kStartUnreachable:
      return "start_unreachable";
    case PlannerReason::kPlanFailed:
      return "plan_failed";
    case PlannerReason::kNotFinite:
      return "not_finite";
    case PlannerReason::kTimeWentBackwards:
      return "time_went_backwards";
    case PlannerReason::kStaleInput:
      return "stale_input";
    case PlannerReason::kAngleOutOfRange:
      return "angle_out_of_range";
    case PlannerReason::kPressureOutOfRange:
      return "pressure_out_of_range";
    case PlannerReason::kObserverFault:
      return "observer_fault";
    case PlannerReason::kForceLimit:
      return "force_limit";
    case PlannerReason::kTargetUnreachable:
      return "target_unreachable";
    case PlannerReason::kRateOutOfRange:
      return "rate_out_of_range";
    case PlannerReason::kStepsTooFast:
      return "steps_too_fast";
    case PlannerReason::kInvalidOptions:
      return "invalid_options";
    case PlannerReason::kNotAtStart:
      return "not_at_start";
  }
  return "unknown";
}

const char* PlannerOptions::Error() const noexcept {
  static_assert(kMaxMinCutDepthFactor == 100.0 && kMaxAngleMargin == 0.5,
                "the messages below name the bounds");
  if (!(angle_margin >= 0.0 && angle_margin <= kMaxAngleMargin)) {
    return "angle_margin must be in [0, 0.5] [rad]";
  }
  if (!(max_joint_rate > 0.0)) return "max_joint_rate must be > 0 [rad/s]";
  if (!(std::isfinite(retreat_lift) && retreat_lift >= 0.0)) {
    return "retreat_lift must be finite and >= 0 [m]";
  }
  if (!(min_cut_depth_factor >= 1.0 && min_cut_depth_factor <= kMaxMinCutDepthFactor)) {
    return "min_cut_depth_factor must be in [1, 100]";
  }
  if (!(max_plan_lead >= 1.0)) return "max_plan_lead must be >= 1 DMP step";
  if (!(max_start_error > 0.0)) return "max_start_error must be > 0 [rad] (infinity: off)";
  return nullptr;
}

Planner::Planner() = default;
Planner::~Planner() = default;

Status Planner::Init(const Model& model, std::size_t max_scan_points) {
  // Whatever follows replaces part of the state: a dig in progress ends here, held at its last
  // target, and stays ended if Init fails (Step would have gone on with a half-set model). Out
  // of a dig the state is left as it is (a fault's target would be a default pose).
  ready_ = false;
  if (out_.state == PlannerState::kDigging) {
    Fail(PlannerState::kFault, PlannerReason::kNotInitialised);
  }
  std::string why;
  if (!model.planner.IsValid(&why)) {
    return Status::Error(StatusCode::kInvalidArgument, "planner." + why);
  }
  if (!options_.bucket.IsValid(&why)) {
    return Status::Error(StatusCode::kInvalidArgument, "bucket angle options: " + why);
  }
  if (const char* bad = options_.Error()) {
    return Status::Error(StatusCode::kInvalidArgument, std::string("planner options: ") + bad);
  }
  model_ = model;
  params_ = model.planner;
  options_.modulation = params_.modulation;
  dig_options_ = options_;  // checked above; what Step reads until the first Begin
  kin_ = std::make_unique<Kinematics>(model_.machine);
  XCV_RETURN_IF_ERROR(
      MomentumObserver::Create(model_.machine, model_.dynamics, model_.observer, &observer_));
  extractor_ = std::make_unique<DigTaskExtractor>();
  // The settings T was extracted with in training (xcv-train), so the machine's T is the same.
  XCV_RETURN_IF_ERROR(extractor_->Init(model_.dig_task, max_scan_points).WithContext("dig_task"));
  plan_ = std::make_unique<NominalPlan>();
  plain_ = std::make_unique<NominalPlan>();
  profile_ = std::make_unique<TerrainProfile>();
  ground_ = std::make_unique<TerrainProfile>();
  profile_x_.assign(kMaxProfileBins, 0.0);
  profile_y_.assign(kMaxProfileBins, 0.0);
  triangle_ = CollisionTriangle::FromBucket(model_.machine.bucket);
  // Idle, the last target still held (a default pose before the first dig).
  const PlannerOutput held = out_;
  out_ = PlannerOutput{};
  out_.reason = PlannerReason::kNone;
  out_.theta_target = held.theta_target;
  out_.has_target = held.has_target && kin_->WithinJointLimits(held.theta_target);
  out_.tip_target = held.tip_target;
  out_.phi = held.phi;
  ready_ = true;
  return Status::Ok();
}

PlannerState Planner::Fail(PlannerState state, PlannerReason reason) noexcept {
  out_.state = state;
  out_.reason = reason;
  out_.theta_d_target = Vec3::Zero();
  return state;
}

void Planner::Reset() noexcept {
  out_.state = PlannerState::kIdle;
  out_.theta_d_target = Vec3::Zero();
  out_.reason = ready_ ? PlannerReason::kNone : PlannerReason::kNotInitialised;
}

PlannerState Planner::Begin(const Eigen::Ref<const TerrainPoints>& scan, const PlannerInput& now,
                            int modulation) noexcept {
  if (!ready_) return Fail(PlannerState::kFault, PlannerReason::kNotInitialised);
  if (out_.state == PlannerState::kDigging) {
    return Fail(PlannerState::kFault, PlannerReason::kAlreadyDigging);
  }
  // options() may have changed since Init: checked, then copied for this dig (Step reads the
  // copy; a change during the dig takes effect at the next Begin).
  if (options_.Error() != nullptr || !options_.bucket.Valid()) {
    return Fail(PlannerState::kFault, PlannerReason::kInvalidOptions);
  }
  dig_options_ = options_;
  modulation_ = modulation < 0 ? dig_options_.modulation : modulation > 0;
  if (!std::isfinite(now.time) || !Finite(now.theta) || !Finite(now.theta_d)) {
    return Fail(PlannerState::kFault, PlannerReason::kNotFinite);
  }
  for (double p : now.pressure) {  // before the scan's extraction and the plan (milliseconds)
    if (!std::isfinite(p)) return Fail(PlannerState::kFault, PlannerReason::kNotFinite);
  }
  if (now.theta_d.cwiseAbs().maxCoeff() > dig_options_.max_joint_rate) {
    return Fail(PlannerState::kFault, PlannerReason::kRateOutOfRange);
  }
  // As Step checks it (a boom 0.49 rad past its limit began, and the first Step faulted).
  if (!AnglesInRange(now.theta)) return Fail(PlannerState::kFault, PlannerReason::kAngleOutOfRange);
  if (extractor_->Extract(scan, &task_) != TerrainFeatureStatus::kOk) {
    return Fail(PlannerState::kFault, PlannerReason::kScanUnusable);
  }
  const TrajectoryModel& tm = model_.trajectory;
  // A threshold the model's fit makes infinite (or 0) far outside its range would switch the
  // retreat and the modulation off for this dig.
  const double f_threshold = tm.force_threshold.Predict(task_.task) / kForceScale;
  if (!(std::isfinite(f_threshold) && f_threshold > 0.0)) {
    return Fail(PlannerState::kFault, PlannerReason::kPlanFailed);
  }
  in_range_ = tm.task_range.Contains(task_.task);
  recover_ = params_.recovery_time > 0.0 &&
             tm.task_range.Near(task_.task, kRecoverySlopeMargin, kRecoveryDepthMargin);
  // The terrain the bucket angle sees: the trench profile of this scan.
  const TerrainFeatureExtractor& trench = extractor_->trench();
  const int n = std::min(trench.profile_size(), kMaxProfileBins);
  for (int i = 0; i < n; ++i) {
    profile_x_[static_cast<std::size_t>(i)] = trench.profile_x(i);
    profile_y_[static_cast<std::size_t>(i)] = trench.profile_y(i);
  }
  const TerrainFeatureParams& roi = model_.dig_task.extractor;
  if (!PlannerGroundProfile(profile_x_.data(), profile_y_.data(), n, task_.ground.surface,
                            roi.x_min, roi.x_max, profile_.get())) {
    return Fail(PlannerState::kFault, PlannerReason::kScanUnusable);
  }
  *ground_ = *profile_;
  // p0(T) on the scanned surface: a demo's dig starts where its tooth reaches the scanned
  // surface (xcv-train's segmentation), neither in the air nor inside the ground.
  start_ = tm.start_model.Predict(task_.task);
  const double surface = profile_->Height(start_.x());  // NaN off the profile: kept
  if (dig_options_.start_on_surface && std::isfinite(surface)) start_.y() = surface;
  deepen_ = 0.0;  // plan_ is about to be replaced: plain_ no longer its twin
  if (tm.Rollout(task_.task, start_, plan_.get()) != DmpStatus::kOk) {
    return Fail(PlannerState::kFault, PlannerReason::kPlanFailed);
  }
  // planner.min_cut_area: a plan that cuts less than that is deepened below the scan (the
  // preview too, so the recovery and the evaluation see the plan the dig follows).
  const auto points = static_cast<std::size_t>(plan_->steps) + 1;
  cut_area_ = CutArea(*ground_, plan_->position.data(), points);
  if (params_.min_cut_area > 0.0 && cut_area_ > 0.0 && cut_area_ < params_.min_cut_area) {
    // The network's plan deepened by deepen_ into `scratch` (each point reads only its own),
    // which becomes the plan; plain_ then keeps the network's.
    NominalPlan& scratch = *plain_;
    scratch = *plan_;  // steps, velocities and phases; the positions are rewritten below
    const auto deepen = [this, points, &scratch] {
      for (std::size_t k = 0; k < points; ++k) {
        scratch.position[k] = Deepened(plan_->position[k], static_cast<int>(k));
      }
    };
    // The cut grows with the offset: bisect for the one that cuts min_cut_area (kDeepenMax if
    // even that cuts less).
    double lo = 0.0;
    double hi = kDeepenMax;
    for (int i = 0; i < kDeepenIterations; ++i) {
      deepen_ = 0.5 * (lo + hi);
      deepen();
      const bool short_of_it =
          CutArea(*ground_, scratch.position.data(), points) < params_.min_cut_area;
      (short_of_it ? lo : hi) = deepen_;
    }
    deepen_ = hi;
    deepen();
    plan_.swap(plain_);
    // Its velocities: the network's plus the offset's rate, as Step's targets have them.
    for (std::size_t k = 1; k < points; ++k) {
      const int step = static_cast<int>(k);
      plan_->velocity[k] = plain_->velocity[k] + PlanOffsetRate(step, PlanOffset(step));
    }
  }
  // First bucket angle: the schedule's at u = 0, or the rule's for the plan's early heading;
  // the start pose must be reachable.
  scheduled_ = !tm.bucket_schedule.empty() && !dig_options_.bucket_rule;
  steps_ = 0;
  const int hk = std::min(kHeadingStep, plan_->steps);
  // The previous angle: the rule unwraps its answer near it, the schedule starts its search
  // from it (tooth straight down: the bucket pivot is in reach).
  const BucketAngleResult b = WantedPhi(start_, plan_->velocity[static_cast<std::size_t>(hk)],
                                        scheduled_ ? -kPi / 2.0 : -kPi);
  // Outside the joint limits (the bucket at its stop), the nearest reachable angle.
  Vec3 pose;
  double phi0 = b.phi;
  if (!NearestReachablePhi(*kin_, start_, b.phi, ReachablePhiSearch{}, &phi0, &pose)) {
    return Fail(PlannerState::kFault, PlannerReason::kStartUnreachable);
  }
  start_pose_ = pose;
  const Vec3 start_error = WrapAngles(kin_->Relative(now.theta) - kin_->Relative(pose));
  if (!(start_error.cwiseAbs().maxCoeff() <= dig_options_.max_start_error)) {
    return Fail(PlannerState::kFault, PlannerReason::kNotAtStart);
  }
  if (dmp_.Reset(tm.dmp, start_, tm.goal) != DmpStatus::kOk) {
    return Fail(PlannerState::kFault, PlannerReason::kPlanFailed);
  }
  const ObserverStatus os = observer_->Reset(now.time, now.theta, now.theta_d, now.pressure);
  if (os != ObserverStatus::kOk && os != ObserverStatus::kStarted) {
    return Fail(PlannerState::kFault, ObserverReason(os));
  }
  lead_.Reset(params_.force_lead, params_.force_lead_filter, tm.dmp.dt);
  last_tip_ = start_;
  last_time_ = now.time;
  plan_lead_ = 0.0;
  out_ = PlannerOutput{};
  out_.state = PlannerState::kDigging;
  out_.reason = PlannerReason::kNone;
  out_.theta_target = pose;
  out_.has_target = true;
  out_.tip_target = start_;
  out_.phi = phi0;
  out_.bucket = phi0 == b.phi ? b.status : BucketAngleStatus::kNoReachableAngle;
  out_.f_threshold = f_threshold;
  return out_.state;
}

PlannerReason Planner::CheckInput(const PlannerInput& in) const noexcept {
  if (!std::isfinite(in.time) || !Finite(in.theta) || !Finite(in.theta_d)) {
    return PlannerReason::kNotFinite;
  }
  for (double p : in.pressure) {
    if (!std::isfinite(p)) return PlannerReason::kNotFinite;
    if (p < model_.observer.min_pressure || p > model_.observer.max_pressure) {
      return PlannerReason::kPressureOutOfRange;
    }
  }
  if (!(in.time > last_time_)) return PlannerReason::kTimeWentBackwards;
  if (in.time - last_time_ > params_.max_sensor_age) return PlannerReason::kStaleInput;
  if (!AnglesInRange(in.theta)) return PlannerReason::kAngleOutOfRange;
  if (in.theta_d.cwiseAbs().maxCoeff() > dig_options_.max_joint_rate) {
    return PlannerReason::kRateOutOfRange;
  }
  return PlannerReason::kNone;
}

bool Planner::AnglesInRange(const Vec3& theta) const noexcept {
  const Vec3 rel = kin_->Relative(theta);
  const JointLimits& lim = model_.machine.joint_limits;
  const JointRange ranges[3] = {lim.boom, lim.arm, lim.bucket};
  for (int j = 0; j < 3; ++j) {
    if (!(rel(j) >= ranges[j].min - dig_options_.angle_margin &&
          rel(j) <= ranges[j].max + dig_options_.angle_margin)) {
      return false;
    }
  }
  return true;
}

BucketAngleResult Planner::WantedPhi(const Vec2& tip, const Vec2& velocity,
                                     double last_phi) noexcept {
  if (!scheduled_) {
    return BucketAngle(tip, velocity, last_phi, *profile_, triangle_, dig_options_.bucket,
                       kin_.get());
  }
  const double u = static_cast<double>(steps_) / model_.trajectory.dmp.NominalSteps();
  BucketAngleResult r{BucketAngleStatus::kOk, last_phi};
  if (!ArmRelativePhi(*kin_, tip, model_.trajectory.bucket_schedule.Predict(u, task_.task),
                      last_phi, &r.phi)) {
    r.status = BucketAngleStatus::kNoReachableAngle;
  }
  return r;
}

bool PlannerGroundProfile(const double* xs, const double* ys, int n, const TerrainSurface& ground,
                          double x_min, double x_max, TerrainProfile* out) noexcept {
  if (out == nullptr || !out->SetFromSamples(xs, ys, n, kProfileX0, kProfileDx, kProfileNodes)) {
    return false;
  }
  // Beyond an end sample (x_e, y_e): y_e + S(x) - S(x_e), x clamped to the ROI (held beyond).
  const double x_first = xs[0], x_last = xs[n - 1];
  const double s_first = ground.Height(x_first), s_last = ground.Height(x_last);
  for (int i = 0; i < out->nodes(); ++i) {
    const double x = out->node_x(i);
    double y;
    if (x > x_last) {
      y = ys[n - 1] + ground.Height(std::min(x, std::max(x_max, x_last))) - s_last;
    } else if (x < x_first) {
      y = ys[0] + ground.Height(std::max(x, std::min(x_min, x_first))) - s_first;
    } else {
      continue;
    }
    if (!out->SetNodeHeight(i, y)) {  // the fit is not finite there
      out->Clear();
      return false;
    }
  }
  return true;
}

void Planner::HoldPose(const Vec3& theta) noexcept {
  const JointLimits& lim = model_.machine.joint_limits;
  const JointRange ranges[3] = {lim.boom, lim.arm, lim.bucket};
  Vec3 rel = kin_->Relative(theta);
  for (int j = 0; j < 3; ++j) rel(j) = std::clamp(rel(j), ranges[j].min, ranges[j].max);
  out_.theta_target = kin_->Absolute(rel);
  const Vec3 q = kin_->Forward(out_.theta_target);
  out_.tip_target = q.head<2>();
  out_.phi = q.z();
  out_.bucket = BucketAngleStatus::kNoReachableAngle;
  last_tip_ = out_.tip_target;
}

Vec2 Planner::Deepened(const Vec2& p, int step) const noexcept {
  if (!(deepen_ > 0.0)) return p;
  const double u = static_cast<double>(step) / model_.trajectory.dmp.NominalSteps();
  const double ramp = std::clamp((u - kDeepenStart) / (kDeepenFull - kDeepenStart), 0.0, 1.0);
  const double h = ground_->Height(p.x());
  if (!(h > p.y())) return p;  // above the ground or off the profile (NaN)
  return Vec2(p.x(),
              p.y() - ramp * std::min(deepen_, dig_options_.min_cut_depth_factor * (h - p.y())));
}

Vec2 Planner::PlanOffset(int step) const noexcept {
  if (!(deepen_ > 0.0)) return Vec2::Zero();
  const auto k = static_cast<std::size_t>(std::clamp(step, 0, plan_->steps));
  return plan_->position[k] - plain_->position[k];
}

Vec2 Planner::PlanOffsetRate(int step, const Vec2& offset) const noexcept {
  return (offset - PlanOffset(step - 1)) / model_.trajectory.dmp.dt;
}

bool Planner::Target(const Vec2& tip, const Vec2& velocity, bool carve) noexcept {
  // The carved profile is the rule's terrain; the schedule does not read it.
  if (carve && !scheduled_) profile_->Carve(last_tip_, tip);
  const BucketAngleResult b = carve ? WantedPhi(tip, velocity, out_.phi)
                                    : BucketAngleResult{BucketAngleStatus::kHeld, out_.phi};
  Vec3 theta;
  double phi = b.phi;
  if (params_.max_bucket_rate > 0.0) {
    const double step = params_.max_bucket_rate * model_.trajectory.dmp.dt;
    phi = out_.phi + std::clamp(phi - out_.phi, -step, step);
  }
  // Outside the joint limits (e.g. the bucket at its stop at the end of a deep drag), ride at
  // the nearest reachable angle; if none is within the search of the wanted one (the rule
  // without the rate limit can jump more than 1.6 rad from the stop), the nearest to the last
  // commanded angle, which reached the tooth one step before (the Sec. III-C rule without
  // max_bucket_rate faulted target_unreachable at step 8 of a pit start, the tooth in reach).
  const double wanted = phi;
  if (!NearestReachablePhi(*kin_, tip, wanted, ReachablePhiSearch{}, &phi, &theta) &&
      !(out_.phi != wanted &&
        NearestReachablePhi(*kin_, tip, out_.phi, ReachablePhiSearch{}, &phi, &theta))) {
    return false;
  }
  const BucketAngleStatus status =
      phi == wanted ? b.status : BucketAngleStatus::kNoReachableAngle;
  if (carve) {
    const double inv_dt = 1.0 / model_.trajectory.dmp.dt;
    for (int j = 0; j < 3; ++j) {
      out_.theta_d_target(j) = WrapAngle(theta(j) - out_.theta_target(j)) * inv_dt;
    }
  } else {
    out_.theta_d_target = Vec3::Zero();
  }
  out_.theta_target = theta;
  out_.tip_target = tip;
  out_.phi = phi;
  out_.bucket = status;
  last_tip_ = tip;
  return true;
}

const PlannerOutput& Planner::Step(const PlannerInput& in) noexcept {
  const PlannerState st = out_.state;
  if (st == PlannerState::kIdle || st == PlannerState::kFault) {
    if (st == PlannerState::kIdle) {
      out_.reason = ready_ ? PlannerReason::kNotDigging : PlannerReason::kNotInitialised;
    }
    return out_;
  }
  if (!ready_) {  // an Init failed during a retreat or after a dig: its parts are half-replaced
    Fail(PlannerState::kFault, PlannerReason::kNotInitialised);
    return out_;
  }
  const PlannerReason bad = CheckInput(in);
  if (bad != PlannerReason::kNone) {
    Fail(PlannerState::kFault, bad);
    return out_;
  }
  if (st == PlannerState::kDigging) {  // this step advances the DMP by one dmp.dt
    const double dt = model_.trajectory.dmp.dt;
    const double gap = in.time - last_time_;
    plan_lead_ = std::max(plan_lead_ + dt - (1.0 + PlannerOptions::kPlanClockTolerance) * gap, -dt);
    if (plan_lead_ > dig_options_.max_plan_lead * dt) {
      Fail(PlannerState::kFault, PlannerReason::kStepsTooFast);
      return out_;
    }
  }
  const ObserverStatus os = observer_->Update(in.time, in.theta, in.theta_d, in.pressure);
  last_time_ = in.time;
  if (os != ObserverStatus::kOk && os != ObserverStatus::kStarted) {
    Fail(PlannerState::kFault, ObserverReason(os));
    return out_;
  }
  out_.f_xcv = observer_->output().f_xcv;
  out_.f_modulation = lead_.Update(out_.f_xcv);
  if (st != PlannerState::kDigging) return out_;  // done or retreating: hold, keep observing

  const TaskParams& t = task_.task;
  // The terrain's upward normal and the observed force on the tooth (the way the ground pushes
  // the bucket) set the directions of the retreat and the modulation.
  const Vec2 normal = TerrainNormal(t.slope);
  const Vec2 f_ext = observer_->output().f_ext.head<2>();
  // The measured tooth, for the retreat and the tracking relief only (forward kinematics).
  const auto tooth = [this, &in] { return Vec2(kin_->Forward(in.theta).head<2>()); };
  if (out_.f_xcv > params_.retreat_factor * out_.f_threshold) {
    Fail(PlannerState::kRetreat, PlannerReason::kForceLimit);
    // Back off from where the tooth is (the target may be far from a stalled tooth) along the
    // observed force (blend 1; the normal without a force): away from a buried obstacle above
    // or in front of the bucket, where a lift along the normal would pull the bucket against it.
    if (!Target(tooth() + dig_options_.retreat_lift * ModulationDirection(normal, f_ext, 1.0),
                Vec2::Zero(), false)) {
      HoldPose(in.theta);  // out of reach: not the digging target ahead of the stalled tooth
    }
    return out_;
  }
  if (!modulation_) {
    out_.coupling = Vec2::Zero();
  } else if (recover_ && out_.f_modulation < params_.recovery_band * out_.f_threshold) {
    // planner.recovery_time: with the force well below the threshold (below the onset too,
    // recovery_band <= modulation_onset, so eq. 12 gives zero here), back toward the nominal
    // plan at the same step (eq. 11 integrates C into the position for good otherwise).
    const Vec2& planned = plan_->position[static_cast<std::size_t>(std::min(steps_, plan_->steps))];
    out_.coupling = RecoveryTerm(dmp_.position() + PlanOffset(steps_) - planned, dmp_.frame(),
                                 model_.trajectory.dmp, params_.recovery_time);
  } else {
    // Eq. (12)-(13) from planner.modulation_onset x F_th, along the normal turned toward the
    // observed force by planner.force_blend.
    const double onset = params_.modulation_onset * out_.f_threshold;
    out_.coupling = ModulationTerm(out_.f_modulation, onset, dmp_.frame(),
                                   ModulationDirection(normal, f_ext, params_.force_blend));
    // planner.tracking_relief: while eq. (12) acts, no lead of the target on the tooth into
    // the soil either.
    if (params_.tracking_relief > 0.0 && out_.f_modulation >= onset) {
      out_.coupling +=
          TrackingReliefTerm(dmp_.position() + PlanOffset(steps_), tooth(), f_ext, dmp_.frame(),
                             model_.trajectory.dmp, params_.tracking_relief);
    }
  }
  const Vec2 h = model_.trajectory.Shaping(dmp_.NextMidPhase(), t);
  if (dmp_.Step(h, out_.coupling) != DmpStatus::kOk) {
    Fail(PlannerState::kFault, PlannerReason::kNotFinite);
    return out_;
  }
  ++steps_;
  out_.step = steps_;
  out_.phase = dmp_.phase();
  // planner.min_cut_area: the target is the DMP's plus the deepening of the nominal plan at
  // this step, so eq. (10)-(11)'s coupling moves it as on the network's plan.
  const Vec2 offset = PlanOffset(steps_);
  if (!Target(dmp_.position() + offset, dmp_.velocity() + PlanOffsetRate(steps_, offset), true)) {
    Fail(PlannerState::kFault, PlannerReason::kTargetUnreachable);
    return out_;
  }
  if (steps_ >= model_.trajectory.dmp.NominalSteps()) {
    out_.state = PlannerState::kDone;
    out_.theta_d_target = Vec3::Zero();
  }
  return out_;
}

}  // namespace xcv
