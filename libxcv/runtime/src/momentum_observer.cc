#include "xcv/momentum_observer.h"

#include <cmath>

#include <Eigen/LU>

namespace xcv {
namespace {

constexpr double kMinJacobianDet = 1e-6;

bool Finite(const Vec3& v) noexcept { return v.allFinite(); }
// The weigher's bound on a force sample or a tare, written so that NaN fails too.
bool InForceRange(const Vec2& f) noexcept {
  return std::abs(f.x()) <= PayloadWeigher::kMaxSampleForce &&
         std::abs(f.y()) <= PayloadWeigher::kMaxSampleForce;
}

}  // namespace

const char* ObserverStatusName(ObserverStatus status) noexcept {
  switch (status) {
    case ObserverStatus::kOk:
      return "ok";
    case ObserverStatus::kStarted:
      return "started";
    case ObserverStatus::kNotFinite:
      return "not_finite";
    case ObserverStatus::kPressureOutOfRange:
      return "pressure_out_of_range";
    case ObserverStatus::kStaleTimestamp:
      return "stale_timestamp";
    case ObserverStatus::kTimeWentBackwards:
      return "time_went_backwards";
    case ObserverStatus::kTimeGap:
      return "time_gap";
    case ObserverStatus::kSingularJacobian:
      return "singular_jacobian";
  }
  return "unknown";
}

const char* ObserverDiscretisationName(ObserverDiscretisation d) noexcept {
  return d == ObserverDiscretisation::kPeriodMean ? "period_mean" : "tustin";
}

bool ParseObserverDiscretisation(const std::string& name, ObserverDiscretisation* out) noexcept {
  if (name == "tustin") {
    *out = ObserverDiscretisation::kTustin;
  } else if (name == "period_mean") {
    *out = ObserverDiscretisation::kPeriodMean;
  } else {
    return false;
  }
  return true;
}

bool MomentumObserverOptions::IsValid(std::string* why) const {
  auto fail = [why](const char* msg) {
    if (why != nullptr) *why = msg;
    return false;
  };
  if (!std::isfinite(period) || !(period > 0.0)) return fail("period: must be > 0");
  if (!std::isfinite(max_dt) || !(max_dt >= period)) return fail("max_dt: must be >= period");
  if (discretisation != ObserverDiscretisation::kTustin &&
      discretisation != ObserverDiscretisation::kPeriodMean) {
    return fail("discretisation: must be tustin or period_mean");
  }
  for (int i = 0; i < 3; ++i) {
    if (!(gain(i) >= kMinGain && gain(i) <= kMaxGain)) {  // NaN fails too
      return fail("gain: must be in [1, 1000] 1/s (0.16-159 Hz)");
    }
    if (discretisation == ObserverDiscretisation::kTustin && gain(i) * max_dt > 1.0) {
      return fail("gain: gain * max_dt must be <= 1 (K0 dt well below 2)");
    }
  }
  if (!std::isfinite(min_pressure) || !std::isfinite(max_pressure) ||
      !(min_pressure < max_pressure)) {
    return fail("max_pressure: must be finite and > min_pressure");
  }
  return true;
}

Status ParseMomentumObserverOptions(const Json& j, const std::string& path,
                                    MomentumObserverOptions* out, ObserverJsonForm form) {
  if (!j.is_object()) {
    return Status::Error(StatusCode::kInvalidArgument, path + ": expected an object");
  }
  MomentumObserverOptions o;
  if (form == ObserverJsonForm::kWithDiscretisation) {
    XCV_RETURN_IF_ERROR(CheckKnownKeys(
        j, path, {"gain", "period", "max_dt", "min_pressure", "max_pressure", "discretisation"}));
    std::string name;
    XCV_RETURN_IF_ERROR(GetString(j, path, "discretisation", &name));
    if (!ParseObserverDiscretisation(name, &o.discretisation)) {
      return Status::Error(
          StatusCode::kInvalidArgument,
          FieldPath(path, "discretisation") + ": unknown \"" + name + "\" (tustin, period_mean)");
    }
  } else {
    XCV_RETURN_IF_ERROR(
        CheckKnownKeys(j, path, {"gain", "period", "max_dt", "min_pressure", "max_pressure"}));
    o.discretisation = ObserverDiscretisation::kTustin;
  }
  XCV_RETURN_IF_ERROR(GetVec3(j, path, "gain", &o.gain));
  XCV_RETURN_IF_ERROR(GetNumber(j, path, "period", &o.period));
  XCV_RETURN_IF_ERROR(GetNumber(j, path, "max_dt", &o.max_dt));
  XCV_RETURN_IF_ERROR(GetNumber(j, path, "min_pressure", &o.min_pressure));
  XCV_RETURN_IF_ERROR(GetNumber(j, path, "max_pressure", &o.max_pressure));
  std::string why;
  if (!o.IsValid(&why)) return Status::Error(StatusCode::kInvalidArgument, FieldPath(path, why));
  *out = o;
  return Status::Ok();
}

Json MomentumObserverOptionsToJson(const MomentumObserverOptions& o) {
  return Json{{"gain", {o.gain(0), o.gain(1), o.gain(2)}},
              {"period", o.period},
              {"max_dt", o.max_dt},
              {"min_pressure", o.min_pressure},
              {"max_pressure", o.max_pressure},
              {"discretisation", ObserverDiscretisationName(o.discretisation)}};
}

Vec3 CylinderForcesFromPressures(const MachineConfig& c, const std::array<double, 6>& pr) noexcept {
  return Vec3(c.boom_cylinder.HeadArea() * pr[0] - c.boom_cylinder.RodArea() * pr[1],
              c.arm_cylinder.HeadArea() * pr[2] - c.arm_cylinder.RodArea() * pr[3],
              c.bucket_cylinder.HeadArea() * pr[4] - c.bucket_cylinder.RodArea() * pr[5]);
}

bool TaskWrenchFromJointTorque(const Kinematics& kin, const Vec3& theta, const Vec3& tau,
                               Vec3* f) noexcept {
  // J^T f = tau with J = dq/dtheta (rows px, py, phi): virtual work f . dq = tau . dtheta.
  const Mat3 j = kin.Jacobian(theta);
  const double det = j.determinant();
  if (!std::isfinite(det) || std::abs(det) < kMinJacobianDet) return false;
  *f = j.transpose().partialPivLu().solve(tau);
  return true;
}

Status MomentumObserver::Create(const MachineConfig& config, const DynamicsParams& params,
                                const MomentumObserverOptions& options,
                                std::unique_ptr<MomentumObserver>* out) {
  std::string why;
  if (!options.IsValid(&why)) {
    return Status::Error(StatusCode::kInvalidArgument, "MomentumObserverOptions: " + why);
  }
  XCV_RETURN_IF_ERROR(CheckDynamicsParams(params, config).WithContext("dynamics parameters"));
  out->reset(new MomentumObserver(config, params, options));
  return Status::Ok();
}

MomentumObserver::MomentumObserver(const MachineConfig& config, const DynamicsParams& params,
                                   const MomentumObserverOptions& options)
    : options_(options), kin_(config), dyn_(params) {}

void MomentumObserver::Clear() noexcept {
  started_ = false;
  u_prev_ = Vec3::Zero();
  fb_prev_ = Vec3::Zero();
  out_ = ObserverOutput();
}

ObserverStatus MomentumObserver::CheckPressures(
    const std::array<double, 6>& pressure) const noexcept {
  for (double p : pressure) {
    if (!std::isfinite(p)) return ObserverStatus::kNotFinite;
  }
  for (double p : pressure) {
    if (p < options_.min_pressure || p > options_.max_pressure) {
      return ObserverStatus::kPressureOutOfRange;
    }
  }
  return ObserverStatus::kOk;
}

ObserverStatus MomentumObserver::Update(double time, const Vec3& theta, const Vec3& theta_d,
                                        const std::array<double, 6>& pressure) noexcept {
  const ObserverStatus st = CheckPressures(pressure);
  if (st != ObserverStatus::kOk) return st;
  if (!Finite(theta)) return ObserverStatus::kNotFinite;
  const Vec3 forces = CylinderForcesFromPressures(kin_.config(), pressure);
  return Step(time, theta, theta_d, kin_.JointTorquesFromCylinderForces(theta, forces), false);
}

ObserverStatus MomentumObserver::UpdateWithTorque(double time, const Vec3& theta,
                                                  const Vec3& theta_d, const Vec3& tau_u) noexcept {
  return Step(time, theta, theta_d, tau_u, false);
}

ObserverStatus MomentumObserver::Reset(double time, const Vec3& theta, const Vec3& theta_d,
                                       const std::array<double, 6>& pressure) noexcept {
  const ObserverStatus st = CheckPressures(pressure);
  if (st != ObserverStatus::kOk) return st;
  if (!Finite(theta)) return ObserverStatus::kNotFinite;
  const Vec3 forces = CylinderForcesFromPressures(kin_.config(), pressure);
  return Step(time, theta, theta_d, kin_.JointTorquesFromCylinderForces(theta, forces), true);
}

ObserverStatus MomentumObserver::ResetWithTorque(double time, const Vec3& theta,
                                                 const Vec3& theta_d, const Vec3& tau_u) noexcept {
  return Step(time, theta, theta_d, tau_u, true);
}

ObserverStatus MomentumObserver::Step(double time, const Vec3& theta, const Vec3& theta_d,
                                      const Vec3& tau_u, bool restart) noexcept {
  if (!std::isfinite(time) || !Finite(theta) || !Finite(theta_d) || !Finite(tau_u)) {
    return ObserverStatus::kNotFinite;
  }
  const bool start = restart || !started_;
  double dt = 0.0;
  if (!start) {
    dt = time - out_.time;
    if (dt == 0.0) return ObserverStatus::kStaleTimestamp;
    if (dt < 0.0) return ObserverStatus::kTimeWentBackwards;
    if (dt > options_.max_dt) return ObserverStatus::kTimeGap;
  }
  // Everything below is computed before any state changes, so a rejected sample is a no-op.
  const Mat3 j = kin_.Jacobian(theta);
  const double det = j.determinant();
  if (!std::isfinite(det) || std::abs(det) < kMinJacobianDet) {
    return ObserverStatus::kSingularJacobian;
  }
  const Vec3 p = dyn_.Momentum(theta, theta_d);
  const Vec3 friction = dyn_.Friction(theta_d);
  const Vec3 beta = dyn_.Beta(theta, theta_d);
  const Vec3 u = tau_u - friction - beta;  // this order: kTustin bit-for-bit as before
  const Vec3 fb = friction + beta;
  Vec3 r = Vec3::Zero();
  if (!start) {
    const Vec3& r_prev = out_.tau_ext;
    const Vec3& p_prev = out_.momentum;
    const double h = 0.5 * dt;
    if (options_.discretisation == ObserverDiscretisation::kPeriodMean) {
      for (int i = 0; i < 3; ++i) {
        const double e = (p(i) - p_prev(i) - dt * tau_u(i) + h * (fb_prev_(i) + fb(i))) / dt;
        const double a = std::exp(-options_.gain(i) * dt);
        r(i) = a * r_prev(i) + (1.0 - a) * e;
      }
    } else {
      for (int i = 0; i < 3; ++i) {
        const double k = options_.gain(i);
        r(i) = ((1.0 - k * h) * r_prev(i) + k * (p(i) - p_prev(i) - h * (u_prev_(i) + u(i)))) /
               (1.0 + k * h);
      }
    }
  }
  const Vec3 f = j.transpose().partialPivLu().solve(r);
  // Finite but absurd inputs (a rate of 1e300 rad/s) can give a finite f whose norm overflows.
  const double f_xcv = ForceXcv(f);
  if (!Finite(r) || !Finite(f) || !std::isfinite(f_xcv)) return ObserverStatus::kNotFinite;
  started_ = true;
  u_prev_ = u;
  fb_prev_ = fb;
  out_.time = time;
  out_.tau_ext = r;
  out_.f_ext = f;
  out_.f_xcv = f_xcv;
  out_.tau_u = tau_u;
  out_.momentum = p;
  return start && !restart ? ObserverStatus::kStarted : ObserverStatus::kOk;
}

// --- PayloadWeigher ---------------------------------------------------------------------------

PayloadWeigher::PayloadWeigher(int window, double max_rate, double max_side_force,
                               double max_tare_pose_error) noexcept
    : window_(window < 1 ? 1 : (window > kMaxWindow ? kMaxWindow : window)),
      max_rate_(max_rate),
      max_side_force_(max_side_force),
      max_tare_pose_error_(max_tare_pose_error) {}

void PayloadWeigher::Clear() noexcept {
  count_ = 0;
  next_ = 0;
}

PayloadStatus PayloadWeigher::Add(const ObserverOutput& out, const Vec3& theta,
                                  const Vec3& theta_d) noexcept {
  const double m = PayloadMass(out);
  if (!InForceRange(out.f_ext.head<2>()) || !Finite(theta) || !Finite(theta_d)) {
    return PayloadStatus::kNotFinite;
  }
  if (!(theta_d.cwiseAbs().maxCoeff() <= max_rate_)) {  // a NaN bound: moving
    Clear();
    return PayloadStatus::kMoving;
  }
  samples_[static_cast<std::size_t>(next_)] = m;
  side_[static_cast<std::size_t>(next_)] = out.f_ext.x();
  poses_[static_cast<std::size_t>(next_)] = theta;
  next_ = (next_ + 1) % window_;
  if (count_ < window_) ++count_;
  return PayloadStatus::kOk;
}

double PayloadWeigher::Mean(const std::array<double, kMaxWindow>& v) const noexcept {
  const int n = count();
  if (n == 0) return 0.0;
  double s = 0.0;
  for (int i = 0; i < n; ++i) s += v[static_cast<std::size_t>(i)];
  return s / n;
}

// Samples are m = -Fy / g: against the tare, -(Fy - tare_y) / g = m + tare_y / g.
double PayloadWeigher::mass() const noexcept {
  return count() == 0 ? 0.0 : Mean(samples_) + tare_.y() / kGravity;
}

double PayloadWeigher::side_force() const noexcept {
  return count() == 0 ? 0.0 : Mean(side_) - tare_.x();
}

Vec2 PayloadWeigher::mean_force() const noexcept {
  return Vec2(Mean(side_), -kGravity * Mean(samples_));
}

// Angles are averaged as offsets from the first sample, each wrapped into [-pi, pi], so a
// window across the +-pi wrap has its mean where its samples are.
Vec3 PayloadWeigher::mean_pose() const noexcept {
  const int n = count();
  if (n == 0) return Vec3::Zero();
  const Vec3& first = poses_[0];
  Vec3 s = Vec3::Zero();
  for (int i = 0; i < n; ++i) s += WrapAngles(poses_[static_cast<std::size_t>(i)] - first);
  return first + s / n;
}

void PayloadWeigher::SetTare(const Vec2& empty_force, const Vec3& pose) noexcept {
  has_tare_ = true;
  tare_ = empty_force;
  tare_pose_ = pose;
}

double PayloadWeigher::tare_pose_error() const noexcept {
  if (!has_tare_ || count() == 0) return 0.0;
  return WrapAngles(mean_pose() - tare_pose_).cwiseAbs().maxCoeff();
}

bool PayloadWeigher::tare_matches() const noexcept {
  return !has_tare_ ||
         (InForceRange(tare_) && Finite(tare_pose_) && tare_pose_error() <= max_tare_pose_error_);
}

// Written so that a NaN bound counts as contact (never ready).
bool PayloadWeigher::contact() const noexcept {
  return count() > 0 && !(std::abs(side_force()) <= max_side_force_);
}

double PayloadWeigher::spread() const noexcept {
  const int n = count();
  if (n < 2) return 0.0;
  const double mean = Mean(samples_);
  double s = 0.0;
  for (int i = 0; i < n; ++i) {
    const double d = samples_[static_cast<std::size_t>(i)] - mean;
    s += d * d;
  }
  return std::sqrt(s / (n - 1));
}

}  // namespace xcv
