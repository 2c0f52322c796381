// Joint-space version of a nominal plan: bucket angle phi for every tip position, then inverse
// kinematics and cylinder lengths, with every point that the machine cannot reach reported.
//
// For the offline rollout (xcv-rollout), the bucket angle comes from the model's learnt bucket
// schedule (the attitude the planner commands when the model has one) or from a smooth ramp
// between two angles: the bucket angle of Sec. III-C needs the terrain and the travelled path
// and is chosen online by the planner (xcv/bucket_angle.h, xcv/planner.h). Either keeps the
// rollout honest about reachability without pretending to choose phi from the soil.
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

/// The same with the attitude of a learnt BucketSchedule for task `task` (not empty): at point
/// k the bucket angle at which the tooth points at schedule.Predict(k / steps, task) from the
/// arm (ArmRelativePhi, each point's search starting from the previous point's answer, the first
/// from -pi/2), as the planner's schedule steers it, but without its search for the nearest
/// angle within the joint limits: such points are reported, not moved. A point where no angle
/// has that attitude (the tooth out of reach) is kUnreachable. An empty schedule is refused with
/// kNotFinite (out->steps = 0). noexcept, no allocation.
IkStatus PlanJointAngles(const Kinematics& kin, const NominalPlan& plan,
                         const BucketSchedule& schedule, const TaskParams& task,
                         JointPlan* out) noexcept;

}  // namespace xcv
