// Joint-space version of a nominal plan: bucket angle phi for every tip position, then inverse
// kinematics and cylinder lengths, with every point that the machine cannot reach reported.
//
// The bucket angle here comes from a fixed schedule (phi moves smoothly from phi_start to
// phi_end over the plan), for the offline rollout (xcv-rollout): the bucket angle of Sec.
// III-C needs the terrain and the travelled path and is chosen online by the planner
// (xcv/bucket_angle.h, xcv/planner.h); this keeps the rollout honest about reachability
// without pretending to choose phi from the soil.
#pragma once

#include <array>

#include "xcv/kinematics.h"
#include "xcv/trajectory_model.h"

namespace xcv {

/// phi(u) = phi_start + (phi_end - phi_start) * (3u^2 - 2u^3), u = k / steps in [0, 1] [rad].
struct BucketAngleSchedule {
  double phi_start = 0.0;  ///< [rad], absolute bucket angle (see Kinematics::Forward)
  double phi_end = 0.0;    ///< [rad]
  double At(double u) const noexcept {
    const double w = u * u * (3.0 - 2.0 * u);
    return phi_start + (phi_end - phi_start) * w;
  }
};

/// Large (about 150 kB): allocate once at set-up.
struct JointPlan {
  int steps = 0;
  std::array<Vec3, kMaxPlanSteps + 1> pose;             ///< q = (px, py, phi)
  std::array<Vec3, kMaxPlanSteps + 1> theta;            ///< absolute joint angles [rad]
  std::array<Vec3, kMaxPlanSteps + 1> cylinder_length;  ///< boom, arm, bucket [m]
  std::array<IkStatus, kMaxPlanSteps + 1> status;
  int failures = 0;        ///< points whose status is not kOk
  int first_failure = -1;  ///< index of the first such point, or -1
};

/// Fills `out` from `plan` with the bucket angle of `schedule`. Returns kOk when every point is
/// reachable within the joint limits, else the status of the first point that is not (its
/// theta is then for diagnosis only). A plan whose steps lies outside [0, kMaxPlanSteps] is
/// refused with kNotFinite (out->steps = 0, nothing else filled). noexcept, no allocation.
IkStatus PlanJointAngles(const Kinematics& kin, const NominalPlan& plan,
                         const BucketAngleSchedule& schedule, JointPlan* out) noexcept;

}  // namespace xcv
