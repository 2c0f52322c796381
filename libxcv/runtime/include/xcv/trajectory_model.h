// The learned nominal-trajectory model of Sec. III: DMP constants, the common goal of eq. (9),
// the shaping network h(s, T), the start-point model p0(T) and the expert force threshold
// F_th(T) of Sec. IV-A; and the nominal rollout that turns task parameters and a start point into
// a plan of the bucket tip of tau / dt steps (800 for the experts' 8 s at 10 ms; at most
// kMaxPlanSteps).
#pragma once

#include <array>

#include "xcv/dmp.h"
#include "xcv/json_io.h"
#include "xcv/mlp.h"
#include "xcv/status.h"
#include "xcv/types.h"

namespace xcv {

/// Terrain task parameters T of Sec. III-A.
struct TaskParams {
  double slope = 0.0;  ///< slope angle atan(a) [rad]
  double depth = 0.0;  ///< pit depth d [m]
};

/// The range of task parameters the model was trained on (inclusive).
struct TaskRange {
  double slope_min = 0.0, slope_max = 0.0;  ///< [rad]
  double depth_min = 0.0, depth_max = 0.0;  ///< [m]
  bool Contains(const TaskParams& t) const noexcept { return Near(t, 0.0, 0.0); }
  /// Inside the range widened by the margins on each side [rad, m].
  bool Near(const TaskParams& t, double slope_margin, double depth_margin) const noexcept {
    return t.slope >= slope_min - slope_margin && t.slope <= slope_max + slope_margin &&
           t.depth >= depth_min - depth_margin && t.depth <= depth_max + depth_margin;
  }
};

/// Affine start-point model p0 = C (1, slope, depth)^T, frame O [m].
struct StartModel {
  Eigen::Matrix<double, 2, 3> coefficients = Eigen::Matrix<double, 2, 3>::Zero();
  Vec2 Predict(const TaskParams& t) const noexcept {
    return coefficients * Vec3(1.0, t.slope, t.depth);
  }
};

/// The expert force threshold F_th(T) of Sec. IV-A, the plateau of the experts' excavation force
/// |(Fx, Fy)| [N]: affine in (1, slope, depth) with a floor, F_th = max(min, c (1, slope, depth)).
/// The default is the paper's flat-ground constant 1.5e5 N (it reports 1.0e5 N on slopes).
struct ForceThresholdModel {
  /// c = (F0 [N], dF/dslope [N/rad], dF/ddepth [N/m]).
  Eigen::Matrix<double, 1, 3> coefficients = Eigen::Matrix<double, 1, 3>(1.5e5, 0.0, 0.0);
  /// Floor [N], > 0: keeps the threshold positive when T extrapolates the training range.
  double min = 5.0e4;

  /// F_th(T) [N]. noexcept, no allocation.
  double Predict(const TaskParams& t) const noexcept {
    const double f = coefficients * Vec3(1.0, t.slope, t.depth);
    return f > min ? f : min;
  }
  /// Bound on |coefficients| (N, N/rad, N/m) and on min [N]: kMaxPlausibleForce, 1e9 (a trace
  /// with one force of 1e300 N fitted coefficients of 4e304 that every check passed).
  static constexpr double kMaxCoefficient = kMaxPlausibleForce;
  /// True if the coefficients are finite and within kMaxCoefficient, and min is in (0,
  /// kMaxCoefficient]; otherwise `why` (optional) names the field ("min: must be > 0").
  bool IsValid(std::string* why) const;
};

/// Upper bound on the knots of a BucketSchedule.
inline constexpr int kMaxBucketKnots = 64;

/// The experts' bucket attitude over the dig, learnt from the demonstrations (an addition to
/// the paper, which computes the angle by the Sec. III-C rule; docs/bucket_angle.md): the tooth
/// direction relative to the arm, phi - th2 [rad], at `knots` equally spaced points of the
/// normalised dig time u = k / steps in [0, 1], each affine in (1, slope, depth), linear between
/// knots. knots == 0: no schedule, the planner uses the rule.
struct BucketSchedule {
  int knots = 0;
  /// Row k: (c0 [rad], dc/dslope [rad/rad], dc/ddepth [rad/m]) at u = k / (knots - 1).
  Eigen::Matrix<double, kMaxBucketKnots, 3> coefficients =
      Eigen::Matrix<double, kMaxBucketKnots, 3>::Zero();

  bool empty() const noexcept { return knots == 0; }
  /// phi - th2 at dig time u (clamped to [0, 1]) for task T [rad]; NaN if u is NaN or knots
  /// is not in [2, kMaxBucketKnots]. noexcept, no allocation.
  double Predict(double u, const TaskParams& t) const noexcept;
};

/// Upper bound on the steps of one plan (tau / dt), so plans have a fixed size.
inline constexpr int kMaxPlanSteps = 2000;

/// A nominal plan: samples k = 0..steps at t = k dt. Large (about 80 kB): allocate once at
/// set-up, never on the 100 Hz stack.
struct NominalPlan {
  int steps = 0;
  std::array<Vec2, kMaxPlanSteps + 1> position;  ///< bucket tip, frame O [m]
  std::array<Vec2, kMaxPlanSteps + 1> velocity;  ///< [m/s]
  std::array<double, kMaxPlanSteps + 1> phase;   ///< s [-]
};

struct TrajectoryModel {
  DmpParams dmp;
  Vec2 goal = Vec2::Zero();  ///< common goal p_g, frame O [m]
  double goal_radius = 0.0;  ///< common distance p_r of eq. (9) [m]
  TaskRange task_range;
  StartModel start_model;
  ForceThresholdModel force_threshold;
  Mlp mlp;
  BucketSchedule bucket_schedule;  ///< optional (empty: the Sec. III-C rule)

  /// The shaping term h at phase s for task T.
  Vec2 Shaping(double s, const TaskParams& t) const noexcept {
    return mlp.Forward(Vec3(s, t.slope, t.depth));
  }

  /// Rolls the uncoupled DMP out from `start` to the common goal for the nominal duration.
  /// Fails (plan->steps = 0) on non-finite input, a start on the goal, or more than
  /// kMaxPlanSteps steps. noexcept, no allocation.
  DmpStatus Rollout(const TaskParams& t, const Vec2& start, NominalPlan* plan) const noexcept;
};

/// Reads the "trajectory" object of a model file (fields "dmp", "goal", "task_range",
/// "start_model", "force_threshold", "mlp", all required; "bucket_schedule" optional: {
/// "description", "coefficients": [[c0, c_slope, c_depth] x knots]}; the "description" of
/// start_model, force_threshold and bucket_schedule is a required string, read and not kept)
/// and validates it with ValidateTrajectoryModel. `path` names the object in messages
/// ("payload.trajectory").
Status ParseTrajectoryModel(const Json& j, const std::string& path, TrajectoryModel* out);
Json TrajectoryModelToJson(const TrajectoryModel& m);

/// Every value check of ParseTrajectoryModel on an in-memory model (DMP constants and the plan
/// length, goal radius > 0, task range min <= max, finite start model, force threshold, MLP,
/// bucket schedule: 0 or 2..kMaxBucketKnots knots of finite coefficients);
/// the message names the field under `path`.
Status ValidateTrajectoryModel(const TrajectoryModel& m, const std::string& path);

}  // namespace xcv
