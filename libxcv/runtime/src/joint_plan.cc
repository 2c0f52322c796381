#include "xcv/joint_plan.h"

#include <cmath>
#include <limits>

#include "xcv/bucket_angle.h"
#include "xcv/types.h"

namespace xcv {
namespace {

// A plan refused whole: nothing filled.
IkStatus Refuse(JointPlan* out) noexcept {
  out->steps = 0;
  out->failures = 0;
  out->first_failure = -1;
  return IkStatus::kNotFinite;
}

// Fills `out` from `plan` with the bucket angle phi_at(k, tip, previous phi) of each point (NaN:
// no angle, reported as kUnreachable).
template <typename PhiAt>
IkStatus FillJointPlan(const Kinematics& kin, const NominalPlan& plan, PhiAt phi_at,
                       JointPlan* out) noexcept {
  // NominalPlan is a plain struct: a steps count no Rollout gives would index past the arrays.
  if (plan.steps < 0 || plan.steps > kMaxPlanSteps) return Refuse(out);
  out->failures = 0;
  out->first_failure = -1;
  out->steps = plan.steps;
  IkStatus first = IkStatus::kOk;
  double phi = -kPi / 2.0;
  for (int k = 0; k <= plan.steps; ++k) {
    const auto i = static_cast<std::size_t>(k);
    const Vec2& p = plan.position[i];
    const double next = phi_at(k, p, phi);
    out->pose[i] = Vec3(p.x(), p.y(), next);
    Vec3 theta = Vec3::Constant(std::numeric_limits<double>::quiet_NaN());
    IkStatus st = IkStatus::kUnreachable;
    if (std::isfinite(next)) {
      st = kin.Inverse(out->pose[i], &theta);
      phi = next;
    }
    out->theta[i] = theta;
    out->cylinder_length[i] = kin.CylinderLengths(theta);
    out->status[i] = st;
    if (st != IkStatus::kOk) {
      if (out->failures++ == 0) {
        out->first_failure = k;
        first = st;
      }
    }
  }
  return first;
}

}  // namespace

IkStatus PlanJointAngles(const Kinematics& kin, const NominalPlan& plan,
                         const BucketAngleSchedule& schedule, JointPlan* out) noexcept {
  const double n = plan.steps > 0 ? static_cast<double>(plan.steps) : 1.0;
  return FillJointPlan(
      kin, plan,
      [&](int k, const Vec2&, double) noexcept { return schedule.At(static_cast<double>(k) / n); },
      out);
}

IkStatus PlanJointAngles(const Kinematics& kin, const NominalPlan& plan,
                         const BucketSchedule& schedule, const TaskParams& task,
                         JointPlan* out) noexcept {
  if (schedule.empty()) return Refuse(out);
  const double n = plan.steps > 0 ? static_cast<double>(plan.steps) : 1.0;
  return FillJointPlan(
      kin, plan,
      [&](int k, const Vec2& tip, double last_phi) noexcept {
        double phi = std::numeric_limits<double>::quiet_NaN();
        ArmRelativePhi(kin, tip, schedule.Predict(static_cast<double>(k) / n, task), last_phi,
                       &phi);
        return phi;
      },
      out);
}

}  // namespace xcv
