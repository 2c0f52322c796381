// A scripted expert operator for the simulator: it looks at the terrain, picks a start point
// with human scatter, digs along a path shaped by the slope and the depth of the pit, eases off
// (digs shallower) when the force it feels exceeds its preferred level — which gives its force
// trace the plateau of Sec. IV-A — curls, booms up to a pre-swing pose and swings away.
// Operators differ slightly by seed. It commands joint-angle targets for the machine's PI loop
// every 10 ms, exactly as the planner will.
#pragma once

#include <cstdint>
#include <string>

#include "xcv/kinematics.h"
#include "xcv/sim/terrain.h"
#include "xcv/status.h"
#include "xcv/types.h"

namespace xcv::sim {

struct ExpertParams {
  double preferred_force = 1.5e5;  ///< force the operator lets build up before easing off [N]
  double preferred_force_slope = -1.0e5;  ///< change of that level per rad of slope [N/rad]
  double start_distance = 8.4;            ///< x of the start point on flat ground [m]
  double start_per_slope = 1.6;           ///< start moves out with the slope [m/rad]
  double start_per_depth = 0.3;           ///< and with the pit depth [m/m]
  double start_scatter = 0.12;            ///< human scatter of the start point (1 sigma) [m]
  double dig_depth = 0.45;                ///< nominal depth of the cut below the surface [m]
  double depth_per_pit = 0.15;            ///< deeper in a deeper pit [m/m]
  double drag_length = 2.6;               ///< length of the drag toward the machine [m]
  double drag_per_slope = 2.5;            ///< longer on a slope, where it eases off more [m/rad]
  double dig_time = 8.0;                  ///< duration of the dig (penetrate, drag, curl, lift) [s]
  double swing_time = 3.0;          ///< time from the pre-swing pose to the end of the swing [s]
  double swing_angle = 1.5;         ///< swing at the end of the cycle [rad]
  Vec2 pre_swing = Vec2(5.0, 2.6);  ///< tooth at the pre-swing pose, frame O [m]
  // The operator works the bucket lever: bucket angle relative to the arm (th3 - th2) [rad].
  double bucket_open = -0.6;      ///< at the start (open, teeth into the soil)
  double bucket_dig_end = -1.65;  ///< at the end of the drag
  double bucket_curled = -2.45;   ///< curled at the pre-swing pose
  double ease_gain = 3.0e-5;      ///< depth reduction rate per newton of excess [m/(s N)]
  double recover_rate = 0.4;      ///< how fast the depth offset decays when below the level [1/s]
  double scatter = 0.05;          ///< relative scatter of depth, drag length and timing
  std::uint64_t seed = 1;

  bool IsValid(std::string* why) const;
};

/// What the operator commands at one 10 ms tick.
struct ExpertCommand {
  Vec3 theta_target = Vec3::Zero();  ///< absolute joint-angle targets [rad]
  Vec3 pose_target = Vec3::Zero();   ///< (px, py, phi) the targets come from
  double swing_angle = 0.0;          ///< [rad]
  bool in_dig = false;               ///< between the start of penetration and the pre-swing pose
  bool done = false;                 ///< the swing has ended
  IkStatus ik = IkStatus::kOk;       ///< status of the target (an unreachable target is held)
};

class ExpertOperator {
 public:
  ExpertOperator(const Kinematics& kin, const ExpertParams& params);

  /// Plans one cycle on the terrain as it is now (rounds dig the already cut terrain). `slope`
  /// and `pit_depth` are what the operator sees of the terrain [rad], [m].
  Status Begin(const Terrain& terrain, double slope, double pit_depth);

  /// Joint angles of the start pose (above the start point, bucket open), for Reset.
  Vec3 ApproachPose() const noexcept { return approach_theta_; }

  /// The command at time t [s] since Begin, given the soil force the operator feels [N]
  /// (its magnitude) and the step dt [s].
  ExpertCommand Step(double t, double felt_force, double dt);

  /// Total duration of the cycle [s].
  double duration() const noexcept { return dig_time_ + params_.swing_time; }
  /// Depth reduction the operator has applied to ease off [m].
  double depth_offset() const noexcept { return depth_offset_; }
  double preferred_force() const noexcept { return preferred_force_; }
  const Vec2& start_point() const noexcept { return start_; }

 private:
  // (px, py, bucket angle relative to the arm) at u in [0, 1] over the dig.
  Vec3 PlanAt(double u) const;
  // Joint angles reaching tooth position `tip` with the bucket at `bucket_rel` to the arm.
  IkStatus Solve(const Vec2& tip, double bucket_rel, Vec3* theta, Vec3* pose) const;

  const Kinematics& kin_;
  ExpertParams params_;
  std::uint64_t cycle_ = 0;
  // The surface as the operator saw it at Begin: the tooth target follows it, not the live
  // surface that the cut and the spill change under the tooth every substep (chasing that made
  // the boom target jump 0.2-0.4 m and the joint loop swing relief to relief).
  Terrain seen_;
  Vec2 start_ = Vec2::Zero();
  double depth_ = 0.0, drag_ = 0.0, dig_time_ = 0.0, slope_ = 0.0;
  double preferred_force_ = 0.0;
  double depth_offset_ = 0.0;
  Vec3 approach_theta_ = Vec3::Zero();
  Vec3 last_theta_ = Vec3::Zero();
};

}  // namespace xcv::sim
