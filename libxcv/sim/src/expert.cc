#include "xcv/sim/expert.h"

#include <algorithm>
#include <cmath>
#include <random>

#include "xcv/sim/random.h"

namespace xcv::sim {
namespace {

// Smooth 0 -> 1 on [a, b] with zero slope at both ends.
double Smooth(double u, double a, double b) {
  const double w = std::clamp((u - a) / (b - a), 0.0, 1.0);
  return w * w * (3.0 - 2.0 * w);
}

}  // namespace

bool ExpertParams::IsValid(std::string* why) const {
  auto fail = [why](const char* m) {
    if (why != nullptr) *why = m;
    return false;
  };
  const double all[] = {preferred_force, preferred_force_slope, start_distance, start_per_slope,
                        start_per_depth, start_scatter,         dig_depth,      depth_per_pit,
                        drag_length,     drag_per_slope,        dig_time,       swing_time,
                        swing_angle,     pre_swing.x(),         pre_swing.y(),  bucket_open,
                        bucket_dig_end,  bucket_curled,         ease_gain,      recover_rate,
                        scatter};
  for (double v : all) {
    if (!std::isfinite(v)) return fail("expert: every value must be finite");
  }
  if (!(preferred_force > 0.0)) return fail("expert.preferred_force: must be > 0");
  if (!(dig_depth > 0.0)) return fail("expert.dig_depth: must be > 0");
  if (!(drag_length > 0.0)) return fail("expert.drag_length: must be > 0");
  if (!(dig_time >= 2.0)) return fail("expert.dig_time: must be >= 2 s");
  if (!(swing_time > 0.0)) return fail("expert.swing_time: must be > 0");
  if (start_scatter < 0.0 || scatter < 0.0 || scatter > 0.3) {
    return fail("expert.scatter: must be in [0, 0.3] (and start_scatter >= 0)");
  }
  if (ease_gain < 0.0 || recover_rate < 0.0) return fail("expert.ease_gain: must be >= 0");
  return true;
}

ExpertOperator::ExpertOperator(const Kinematics& kin, const ExpertParams& params)
    : kin_(kin), params_(params) {}

Status ExpertOperator::Begin(const Terrain& terrain, double slope, double pit_depth) {
  std::string why;
  if (!params_.IsValid(&why)) return Status::Error(StatusCode::kInvalidArgument, why);
  if (!std::isfinite(slope) || !std::isfinite(pit_depth)) {
    return Status::Error(StatusCode::kInvalidArgument,
                         "expert: slope and pit depth must be finite");
  }
  // Each cycle of an operator draws new scatter from (seed, cycle number).
  std::mt19937_64 rng(params_.seed * 0x9E3779B97F4A7C15ull + ++cycle_);
  const ExpertParams& p = params_;
  seen_ = terrain;
  slope_ = slope;
  const double x0 = p.start_distance + p.start_per_slope * slope + p.start_per_depth * pit_depth +
                    p.start_scatter * Gauss(rng);
  start_ = Vec2(x0, terrain.Height(x0));
  depth_ = (p.dig_depth + p.depth_per_pit * pit_depth) * (1.0 + p.scatter * Gauss(rng));
  drag_ = (p.drag_length + p.drag_per_slope * slope) * (1.0 + p.scatter * Gauss(rng));
  dig_time_ = p.dig_time * (1.0 + 0.5 * p.scatter * Gauss(rng));
  preferred_force_ =
      std::max(0.3 * p.preferred_force, p.preferred_force + p.preferred_force_slope * slope) *
      (1.0 + p.scatter * Gauss(rng));
  depth_offset_ = 0.0;
  // Approach: 0.4 m above the start point, bucket open.
  Vec3 pose;
  const IkStatus st =
      Solve(Vec2(start_.x(), start_.y() + 0.4), p.bucket_open, &approach_theta_, &pose);
  if (st != IkStatus::kOk) {
    return Status::Error(StatusCode::kInvalidArgument,
                         std::string("expert: the approach pose above x = ") + std::to_string(x0) +
                             " m is not reachable (" + IkStatusName(st) + ")");
  }
  last_theta_ = approach_theta_;
  return Status::Ok();
}

IkStatus ExpertOperator::Solve(const Vec2& tip, double bucket_rel, Vec3* theta, Vec3* pose) const {
  // phi = th2 + bucket_rel, and th2 depends on phi through the bucket pivot: a fixed-point
  // iteration on phi. It contracts by about half a step on this machine, so the 12 steps leave
  // the tooth's angle up to 3e-4 rad from the plan's bucket angle (a person's hand is coarser;
  // more steps would change the shipped logs). *pose is the pose *theta reaches.
  double phi = -1.5707963267948966;  // tooth straight down: the bucket pivot is reachable
  double reached = phi;
  IkStatus st = IkStatus::kUnreachable;
  for (int i = 0; i < 12; ++i) {
    Vec3 th;
    st = kin_.Inverse(Vec3(tip.x(), tip.y(), phi), &th);
    if (st == IkStatus::kUnreachable || st == IkStatus::kNotFinite) break;
    const double next = th.y() + bucket_rel;
    *theta = th;
    reached = phi;
    if (std::abs(next - phi) < 1e-10) break;
    phi = next;
  }
  *pose = Vec3(tip.x(), tip.y(), reached);
  return st;
}

Vec3 ExpertOperator::PlanAt(double u) const {
  const ExpertParams& p = params_;
  // Phases of the dig over u in [0, 1]: penetrate (0 - 0.22), drag (0.12 - 0.72), curl and
  // lift to the pre-swing pose (0.66 - 1).
  const double x_pen = start_.x() - 0.25;
  const double x_end = x_pen - drag_;
  const double pen = Smooth(u, 0.0, 0.22);
  const double drag = Smooth(u, 0.12, 0.72);
  const double lift = Smooth(u, 0.66, 1.0);
  const double x_dig = start_.x() + (x_pen - start_.x()) * pen + (x_end - x_pen) * drag;
  // Depth under the current surface: in, held, then out; eased by the force feedback.
  const double depth_now = std::max(0.0, depth_ - depth_offset_) * pen * (1.0 - lift);
  const double y_dig = seen_.Height(x_dig) - depth_now;
  const double x = x_dig + (p.pre_swing.x() - x_dig) * lift;
  const double y = y_dig + (p.pre_swing.y() - y_dig) * lift;
  const double bucket = p.bucket_open + (p.bucket_dig_end - p.bucket_open) * Smooth(u, 0.05, 0.75) +
                        (p.bucket_curled - p.bucket_dig_end) * Smooth(u, 0.7, 1.0);
  return Vec3(x, y, bucket);
}

ExpertCommand ExpertOperator::Step(double t, double felt_force, double dt) {
  ExpertCommand c;
  const double u = std::clamp(t / dig_time_, 0.0, 1.0);
  // Easing off: above the preferred level the operator raises the path, below it returns.
  const double excess = std::isfinite(felt_force) ? felt_force - preferred_force_ : 0.0;
  if (excess > 0.0) {
    depth_offset_ += params_.ease_gain * excess * dt;
  } else {
    depth_offset_ -= params_.recover_rate * depth_offset_ * dt;
  }
  depth_offset_ = std::clamp(depth_offset_, 0.0, depth_);
  const Vec3 plan = PlanAt(u);
  c.in_dig = t < dig_time_;
  c.ik = Solve(plan.head<2>(), plan.z(), &c.theta_target, &c.pose_target);
  if (c.ik != IkStatus::kOk) {
    c.theta_target = last_theta_;  // a person holds the levers where they cannot go further
  }
  last_theta_ = c.theta_target;
  const double ts = t - dig_time_;
  c.swing_angle = params_.swing_angle * Smooth(ts, 0.0, params_.swing_time);
  c.done = ts >= params_.swing_time;
  return c;
}

}  // namespace xcv::sim
