// Planar kinematics of the excavator front: forward and closed-form inverse kinematics of the
// bucket tooth, the analytic Jacobian, cylinder lengths <-> joint angles (including the bucket
// four-bar), cylinder moment arms and the map from cylinder forces to joint torques.
//
// Conventions are those of machine_config.h: frame O (origin at the floor centre of the
// machine, x forward, y up), theta = (th1, th2, th3) ABSOLUTE link angles [rad] of boom, arm
// and bucket measured from +x toward +y, relative angles rel = (th1, th2 - th1, th3 - th2).
//
// Every query is const, noexcept, allocation-free and bounded in time, so the 100 Hz path may
// call it. The class is the model (a copy of a validated MachineConfig plus constants derived
// from it); it holds no scratch state and may be shared between threads.
#pragma once

#include "xcv/machine_config.h"
#include "xcv/types.h"

namespace xcv {

/// Outcome of an inverse query.
enum class IkStatus {
  kOk = 0,
  kUnreachable,         ///< no configuration of the front reaches the target
  kOutsideJointLimits,  ///< reached only with a relative angle outside the joint limits
  kNotFinite,           ///< an input is NaN or infinite
};

/// Stable lower-case name, e.g. "outside_joint_limits".
const char* IkStatusName(IkStatus status) noexcept;

/// Points of the front in frame O [m] (for plots, the simulator and collision checks).
struct FrontPoints {
  Vec2 boom_foot;      ///< P1
  Vec2 arm_pivot;      ///< P2 (boom tip)
  Vec2 bucket_pivot;   ///< P3 (arm tip)
  Vec2 tooth;          ///< bucket tooth tip
  Vec2 linkage_joint;  ///< K, joint of guide link, push link and bucket cylinder rod end
  Vec2 push_pin;       ///< H, push link pin on the bucket
};

class Kinematics {
 public:
  /// Tolerance [rad] of WithinJointLimits, so that round-off at a limit is not a violation.
  static constexpr double kLimitTolerance = 1e-9;

  /// Copies `config`, which must have passed ParseMachineConfig (not re-validated here).
  explicit Kinematics(const MachineConfig& config);

  const MachineConfig& config() const noexcept { return config_; }

  /// Bucket pose q = (px, py, phi) for absolute joint angles `theta` [rad].
  /// (px, py) [m] is the tooth tip in frame O; phi [rad] is the absolute bucket angle, the
  /// direction of the vector bucket pivot P3 -> tooth tip measured from +x toward +y. phi is
  /// returned unwrapped as theta(2), so it is continuous over the whole workspace (while
  /// digging it is typically near -pi, tooth pointing back toward the machine).
  Vec3 Forward(const Vec3& theta) const noexcept;

  /// P1, P2, P3, tooth tip, K and H in frame O [m] for absolute angles `theta` [rad]. K and H are
  /// NaN where the four-bar cannot close (never inside the joint limits of a valid config).
  FrontPoints Pivots(const Vec3& theta) const noexcept;

  /// Closed-form inverse of Forward. `q` = (px [m], py [m], phi [rad]) in frame O; any 2*pi
  /// representative of phi is accepted. Uses the arm branch of the machine (the sign of the arm
  /// relative angle inside its limits; negative for a backhoe). On kOk and kOutsideJointLimits
  /// `*theta` receives the canonical absolute angles [rad]: th1 in [-pi, pi], th2 = th1 + rel2,
  /// th3 = th2 + rel3 with rel2, rel3 in [-pi, pi] (so Forward(*theta).z() equals q.z() modulo
  /// 2*pi). On kOutsideJointLimits the angles are for diagnosis only and must not be
  /// commanded; nothing is clamped. On kUnreachable and kNotFinite `*theta` is not written.
  IkStatus Inverse(const Vec3& q, Vec3* theta) const noexcept;

  /// True if the tooth reaches `tip` (frame O [m]) within the joint limits at some bucket angle,
  /// tried every kReachPhiStep over the full turn (Inverse kOk at one of them). A plausibility
  /// check for set-up (xcv-train's common goal, the model loader's), not for the 100 Hz path.
  bool ReachesAtSomeBucketAngle(const Vec2& tip) const noexcept;
  static constexpr double kReachPhiStep = kPi / 180.0;  ///< [rad]

  /// Analytic Jacobian dq/dtheta (3x3) of Forward at absolute angles `theta` [rad]; rows
  /// (px [m], py [m], phi [rad]), columns (th1, th2, th3) [rad].
  Mat3 Jacobian(const Vec3& theta) const noexcept;

  /// Relative angles (th1, th2 - th1, th3 - th2) [rad] of absolute angles `abs` [rad], each
  /// wrapped into [-pi, pi].
  Vec3 Relative(const Vec3& abs) const noexcept;

  /// Absolute angles (r1, r1 + r2, r1 + r2 + r3) [rad] of relative angles `rel` [rad]
  /// (not wrapped).
  Vec3 Absolute(const Vec3& rel) const noexcept;

  /// True if every relative angle of absolute angles `theta` [rad] lies within the joint
  /// limits (widened by kLimitTolerance). False for NaN.
  bool WithinJointLimits(const Vec3& theta) const noexcept;

  /// Pin-to-pin lengths (boom, arm, bucket) [m] of one cylinder of each group at absolute angles
  /// `theta` [rad]. The boom length depends on th1 only, the arm length on th2 - th1, the bucket
  /// length on th3 - th2 through the four-bar (NaN where the four-bar cannot close).
  Vec3 CylinderLengths(const Vec3& theta) const noexcept;

  /// Inverse of CylinderLengths in closed form (law of cosines and circle intersections, using
  /// the assembly branches of the machine). `lengths` (boom, arm, bucket) [m]. On kOk and
  /// kOutsideJointLimits `*theta` receives the absolute angles [rad] (th1 in [-pi, pi]);
  /// kUnreachable if the front cannot be assembled at these lengths, kNotFinite for NaN/inf
  /// input (`*theta` not written in both cases). Lengths are not checked against the stroke.
  IkStatus JointAnglesFromCylinderLengths(const Vec3& lengths, Vec3* theta) const noexcept;

  /// Moment arms m_i = dL_i / d rel_i [m/rad] at absolute angles `theta` [rad] (L = cylinder
  /// length of CylinderLengths, rel = relative angles). By virtual work a cylinder force F_i [N]
  /// (positive pushing, F = A_head p_head - A_rod p_rod) exerts the torque tau_rel_i = F_i m_i
  /// [N m] on relative joint i, positive in the direction of increasing rel_i. For the bucket m
  /// follows from implicit differentiation of the four-bar closure. Negative for the arm and
  /// bucket of a backhoe: extending those cylinders curls them in.
  Vec3 MomentArms(const Vec3& theta) const noexcept;

  /// Joint torques [N m] conjugate to the ABSOLUTE angles theta, produced by cylinder forces
  /// `forces` (boom, arm, bucket) [N] (each the total of its group, positive pushing) at
  /// absolute angles `theta` [rad]. With rel = T theta, T = [1 0 0; -1 1 0; 0 -1 1], this is
  /// tau_abs = T^T tau_rel = (t1 - t2, t2 - t3, t3) with tau_rel = forces .* MomentArms(theta),
  /// so tau_abs . dtheta = forces . dL for any small dtheta. These are the torques of the
  /// absolute-angle dynamics M(theta) theta_ddot + ... = tau used by the observer.
  Vec3 JointTorquesFromCylinderForces(const Vec3& theta, const Vec3& forces) const noexcept;

 private:
  // A cylinder between a point u fixed in the parent frame and a point v = R(rel) v0 on the
  // child link, both relative to the joint pivot: L^2 = |u|^2 + |v0|^2 - 2 |u| |v0| cos(delta)
  // with delta = rel + angle(v0) - angle(u).
  struct PivotCylinder {
    Vec2 u = Vec2::Zero();   // base relative to the joint pivot, parent frame [m]
    Vec2 v0 = Vec2::Zero();  // rod end relative to the pivot at rel = 0 [m]
    double u_norm = 0.0;
    double v_norm = 0.0;
    double offset = 0.0;  // angle(u) - angle(v0) [rad]: rel = offset + delta
    double sign = 1.0;    // sign of delta over the joint range
  };

  double PivotLength(const PivotCylinder& c, double rel) const noexcept;
  double PivotMomentArm(const PivotCylinder& c, double rel) const noexcept;
  double PivotAngle(const PivotCylinder& c, double length) const noexcept;  // NaN if impossible
  // Four-bar in the arm frame (origin P2). Returns false if it cannot close.
  bool LinkagePoints(double rel3, Vec2* k, Vec2* h) const noexcept;

  MachineConfig config_;
  PivotCylinder boom_cyl_;
  PivotCylinder arm_cyl_;
  Vec2 bucket_pivot_arm_ = Vec2::Zero();  // P3 in the arm frame, (arm_length, 0)
  double push_radius_ = 0.0;              // |P3 H|
  double push_angle_ = 0.0;               // angle of H in the bucket frame
  double k_branch_from_length_ = 1.0;     // K = circle(C, L) ^ circle(G, guide): this sign
  double h_branch_from_k_ = 1.0;          // H = circle(K, push) ^ circle(P3, |P3 H|): this sign
  double arm_branch_ = -1.0;              // sign of the arm relative angle
};

}  // namespace xcv
