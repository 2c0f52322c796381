#include "xcv/joint_plan.h"

#include <limits>

namespace xcv {

IkStatus PlanJointAngles(const Kinematics& kin, const NominalPlan& plan,
                         const BucketAngleSchedule& schedule, JointPlan* out) noexcept {
  out->failures = 0;
  out->first_failure = -1;
  // NominalPlan is a plain struct: a steps count no Rollout gives would index past the arrays.
  if (plan.steps < 0 || plan.steps > kMaxPlanSteps) {
    out->steps = 0;
    return IkStatus::kNotFinite;
  }
  out->steps = plan.steps;
  IkStatus first = IkStatus::kOk;
  const double n = plan.steps > 0 ? static_cast<double>(plan.steps) : 1.0;
  for (int k = 0; k <= plan.steps; ++k) {
    const auto i = static_cast<std::size_t>(k);
    const Vec2& p = plan.position[i];
    out->pose[i] = Vec3(p.x(), p.y(), schedule.At(static_cast<double>(k) / n));
    Vec3 theta = Vec3::Constant(std::numeric_limits<double>::quiet_NaN());
    const IkStatus st = kin.Inverse(out->pose[i], &theta);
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

}  // namespace xcv
