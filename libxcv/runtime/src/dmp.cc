#include "xcv/dmp.h"

#include <cmath>
#include <limits>

#include <Eigen/LU>

namespace xcv {
namespace {

bool Finite(const Vec2& v) noexcept { return std::isfinite(v.x()) && std::isfinite(v.y()); }

constexpr double kMinScale = 1e-6;  // [m]

}  // namespace

// Saturates: converting a ratio beyond int's range is undefined (tau = 3 s, dt = 1e-9 s wrapped
// to a negative count, tau / dt = 2^32 to 0, which a plan-size check let through).
int DmpParams::NominalSteps() const noexcept {
  const double r = tau / dt;
  if (!(r >= 0.5)) return 0;  // NaN too
  if (r >= static_cast<double>(std::numeric_limits<int>::max())) {
    return std::numeric_limits<int>::max();
  }
  return static_cast<int>(std::lround(r));
}

bool DmpParams::IsValid(std::string* why) const {
  auto fail = [why](const char* msg) {
    if (why != nullptr) *why = msg;
    return false;
  };
  const double all[] = {tau, dt, alpha_y, beta_y, alpha_s, c1, c2, coupling_rate_filter};
  for (double v : all) {
    if (!std::isfinite(v)) return fail("dmp: all parameters must be finite");
  }
  // A dig of a few steps is no dig (--tau 0.01 exported a 1-step plan that every check passed,
  // and the evaluation reported a 0.01 s cycle at 100 % fill).
  if (!(tau >= kMinTau)) return fail("dmp.tau: must be >= 1 s");
  if (!(dt > 0.0) || dt > tau) return fail("dmp.dt: must be > 0 and <= tau");
  if (!(alpha_y > 0.0)) return fail("dmp.alpha_y: must be > 0");
  if (!(beta_y > 0.0)) return fail("dmp.beta_y: must be > 0");
  if (!(alpha_s > 0.0)) return fail("dmp.alpha_s: must be > 0");
  // Negative gains would turn the modulation around: deeper into the force that exceeds F_th.
  static_assert(kMaxCoupling == 1000.0, "the messages name the bound");
  if (!(c1 >= 0.0 && c1 <= kMaxCoupling)) return fail("dmp.c1: must be in [0, 1000]");
  if (!(c2 >= 0.0 && c2 <= kMaxCoupling)) return fail("dmp.c2: must be in [0, 1000]");
  if (!(coupling_rate_filter >= 0.0)) return fail("dmp.coupling_rate_filter: must be >= 0");
  return true;
}

const char* DmpStatusName(DmpStatus status) noexcept {
  switch (status) {
    case DmpStatus::kOk:
      return "ok";
    case DmpStatus::kInvalidParams:
      return "invalid_params";
    case DmpStatus::kDegenerateStartGoal:
      return "degenerate_start_goal";
    case DmpStatus::kNotFinite:
      return "not_finite";
  }
  return "unknown";
}

Vec2 RecoveryTerm(const Vec2& offset, const Mat2& frame, const DmpParams& params,
                  double time_constant) noexcept {
  if (!(time_constant > 0.0) || !(params.c1 > 0.0)) return Vec2::Zero();
  return (-params.tau / (params.c1 * time_constant)) * (frame.transpose() * offset);
}

Vec2 TrackingReliefTerm(const Vec2& target, const Vec2& tooth, const Vec2& f_ext, const Mat2& frame,
                        const DmpParams& params, double time_constant) noexcept {
  const double f_norm = f_ext.norm();
  if (!(f_norm > 0.0) || !std::isfinite(f_norm)) return Vec2::Zero();
  const Vec2 push = -f_ext / f_norm;
  const double lead = (target - tooth).dot(push);
  if (!(lead > 0.0)) return Vec2::Zero();
  return RecoveryTerm(lead * push, frame, params, time_constant);
}

Mat2 Expm2(const Mat2& m) noexcept {
  // exp(M) = e^mu [c I + s (M - mu I)], mu = tr/2, delta^2 = mu^2 - det.
  const double mu = 0.5 * m.trace();
  const Mat2 n = m - mu * Mat2::Identity();
  const double d2 = -n.determinant();  // (M - mu I)^2 = delta^2 I
  double c, s;
  if (std::abs(d2) < 1e-8) {
    c = 1.0 + d2 / 2.0 + d2 * d2 / 24.0;
    s = 1.0 + d2 / 6.0 + d2 * d2 / 120.0;
  } else if (d2 > 0.0) {
    // e^mu cosh d and e^mu sinh d as sums of e^(mu +- d): for a stiff, overdamped system mu is
    // about -d, where e^mu underflows to 0 and cosh d overflows (0 inf = NaN).
    // mu + d = -det(M) / (d - mu) (d^2 = mu^2 - det) without the cancellation for mu < 0.
    const double d = std::sqrt(d2);
    const double ep = std::exp(mu < 0.0 ? -m.determinant() / (d - mu) : mu + d);
    const double em = std::exp(mu - d);
    return 0.5 * (ep + em) * Mat2::Identity() + (0.5 * (ep - em) / d) * n;
  } else {
    const double w = std::sqrt(-d2);
    c = std::cos(w);
    s = std::sin(w) / w;
  }
  return std::exp(mu) * (c * Mat2::Identity() + s * n);
}

bool Dmp2::Discretisation::Set(const DmpParams& p) noexcept {
  const double k = p.alpha_y * p.beta_y;
  Mat2 a;
  a << 0.0, 1.0, -k, -p.alpha_y;
  a /= p.tau;
  phi = Expm2(a * p.dt);
  // gamma = A^-1 (phi - I); A is invertible because alpha_y beta_y > 0.
  gamma = a.inverse() * (phi - Mat2::Identity());
  decay = std::exp(-p.alpha_s * p.dt / p.tau);
  mid_decay = std::exp(-0.5 * p.alpha_s * p.dt / p.tau);
  // Gains that IsValid accepts can still be too stiff for doubles (alpha_y beta_y = 1e400).
  return phi.allFinite() && gamma.allFinite() && std::isfinite(decay) && std::isfinite(mid_decay);
}

void Dmp2::SetFrame(const Vec2& goal) noexcept {
  goal_ = goal;
  const Vec2 d = goal - start_;
  scale_ = d.norm();
  const Vec2 e1 = d / scale_;
  frame_.col(0) = e1;
  frame_.col(1) = Perp(e1);
}

DmpStatus Dmp2::Reset(const DmpParams& params, const Vec2& start, const Vec2& goal) noexcept {
  if (!Finite(start) || !Finite(goal)) return DmpStatus::kNotFinite;
  // IsValid allocates only when it fails and is asked for a message; pass nullptr here.
  if (!params.IsValid(nullptr)) return DmpStatus::kInvalidParams;
  const double distance = (goal - start).norm();
  // Finite points 1e300 apart have an infinite distance: the scale, and then every state, would
  // be inf and NaN.
  if (!std::isfinite(distance)) return DmpStatus::kNotFinite;
  if (distance < kMinScale) return DmpStatus::kDegenerateStartGoal;
  Discretisation disc;
  if (!disc.Set(params)) return DmpStatus::kInvalidParams;
  disc_ = disc;
  params_ = params;
  start_ = start;
  SetFrame(goal);
  y_.setZero();
  z_.setZero();
  c_prev_.setZero();
  c_rate_.setZero();
  s_ = 1.0;
  t_ = 0.0;
  steps_ = 0;
  return DmpStatus::kOk;
}

DmpStatus Dmp2::SetGoal(const Vec2& goal) noexcept {
  if (!Finite(goal)) return DmpStatus::kNotFinite;
  const double distance = (goal - start_).norm();
  if (!std::isfinite(distance)) return DmpStatus::kNotFinite;
  if (distance < kMinScale) return DmpStatus::kDegenerateStartGoal;
  const Vec2 p_world = position();
  const Vec2 z_world = frame_ * z_;
  const Vec2 c_world = frame_ * c_prev_;
  const Vec2 rate_world = frame_ * c_rate_;
  SetFrame(goal);
  y_ = frame_.transpose() * (p_world - start_);
  z_ = frame_.transpose() * z_world;
  c_prev_ = frame_.transpose() * c_world;
  c_rate_ = frame_.transpose() * rate_world;
  return DmpStatus::kOk;
}

DmpStatus Dmp2::SetTau(double tau) noexcept {
  if (!std::isfinite(tau)) return DmpStatus::kNotFinite;
  DmpParams p = params_;
  p.tau = tau;
  if (!p.IsValid(nullptr)) return DmpStatus::kInvalidParams;  // as Reset: tau >= kMinTau
  Discretisation disc;
  if (!disc.Set(p)) return DmpStatus::kInvalidParams;
  // Keep the world velocity (z + c1 C) / tau continuous.
  const Vec2 v = local_velocity();
  params_ = p;
  disc_ = disc;
  z_ = tau * v - params_.c1 * c_prev_;
  return DmpStatus::kOk;
}

double Dmp2::frame_angle() const noexcept { return std::atan2(frame_(1, 0), frame_(0, 0)); }

DmpStatus Dmp2::Step(const Vec2& h, const Vec2& coupling) noexcept {
  if (!Finite(h) || !Finite(coupling)) return DmpStatus::kNotFinite;
  const DmpParams& p = params_;
  // Filtered derivative of the coupling term (backward-Euler first-order low-pass).
  const Vec2 raw_rate = (coupling - c_prev_) / p.dt;
  const double blend = p.dt / (p.coupling_rate_filter + p.dt);
  const Vec2 c_rate = c_rate_ + blend * (raw_rate - c_rate_);

  const double s_mid = NextMidPhase();
  const Vec2 f = h * (scale_ * s_mid);
  const Vec2 goal_local(scale_, 0.0);
  const double k = p.alpha_y * p.beta_y;
  Vec2 y, z;
  for (int axis = 0; axis < 2; ++axis) {
    // x' = A x + u with u = (c1 C, k g + f + c2 dC/dt) / tau.
    const Vec2 u(p.c1 * coupling[axis] / p.tau,
                 (k * goal_local[axis] + f[axis] + p.c2 * c_rate[axis]) / p.tau);
    const Vec2 x(y_[axis], z_[axis]);
    const Vec2 next = disc_.phi * x + disc_.gamma * u;
    y[axis] = next[0];
    z[axis] = next[1];
  }
  // Finite inputs can still overflow (a shaping term of 1e300): the state stays as it was.
  if (!Finite(y) || !Finite(z) || !Finite(c_rate)) return DmpStatus::kNotFinite;
  y_ = y;
  z_ = z;
  c_rate_ = c_rate;
  c_prev_ = coupling;
  s_ *= disc_.decay;
  t_ += p.dt;
  if (steps_ < std::numeric_limits<int>::max()) ++steps_;  // saturates (248 days at 100 Hz)
  return DmpStatus::kOk;
}

Vec2 TerrainNormal(double slope) noexcept {
  return Vec2(-std::sin(slope), std::cos(slope));
}

Vec2 ModulationDirection(const Vec2& normal, const Vec2& f_ext, double blend) noexcept {
  const double f_norm = f_ext.norm();
  if (!(blend > 0.0) || !(f_norm > 0.0) || !std::isfinite(f_norm)) return normal;
  const Vec2 dir = (1.0 - blend) * normal + (blend / f_norm) * f_ext;
  const double dn = dir.norm();
  return dn > 1e-9 ? Vec2(dir / dn) : normal;
}

Vec2 ModulationTerm(double f_xcv, double f_threshold, const Mat2& frame,
                    const Vec2& direction) noexcept {
  const double w = f_xcv - f_threshold;
  const double c = w > 0.0 ? w : 0.0;  // eq. (12); NaN gives 0 here, callers check inputs
  return c * (frame.transpose() * direction);
}

}  // namespace xcv
