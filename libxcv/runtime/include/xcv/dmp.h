// Two-dimensional dynamic movement primitive with coupling (paper eq. 1-5 and 10-13).
//
// The DMP is integrated in a frame whose first axis points from the start y0 to the goal g
// (DESIGN.md section 4): e1 = (g - y0) / D with D = |g - y0|, e2 = e1 rotated by +90 deg, and
// local coordinates y_l = [e1 e2]^T (y - y0), so the local goal is (D, 0). In that frame
//   tau ds/dt   = -alpha_s s,                                   s(0) = 1          (1)
//   tau dz/dt   = alpha_y (beta_y (g_l - y_l) - z) + f + c2 dC/dt               (4, 10)
//   tau dy_l/dt = z + c1 C                                                      (5, 11)
//   f           = h(s) D s                                                      (3)
// with the same scale D on both axes, so the perpendicular axis (g_l - y0_l = 0) does not
// degenerate and a learned shape h is invariant to where the dig starts and how it is rotated.
// C is the modulation term in the DMP frame (eq. 13, see ModulationTerm); dC/dt is a low-pass
// filtered difference of successive C.
//
// Integration: each step of dt holds h, C and dC/dt constant and advances the linear part
// exactly (matrix exponential of the 2x2 spring-damper), so a zero forcing term reproduces the
// analytic solution to rounding; h is evaluated at the phase of the middle of the step
// (NextMidPhase), which makes the scheme second order in dt for a smooth h.
//
// Model/data split: DmpParams is configuration; Dmp2 is fixed-size state. Every method is
// noexcept and allocation-free.
#pragma once

#include <string>

#include "xcv/types.h"

namespace xcv {

struct DmpParams {
  /// Shortest accepted tau [s]: the experts dig in about 8 s.
  static constexpr double kMinTau = 1.0;
  /// Largest coupling gain c1, c2 accepted, far above any tuned value (the shipped model's c1 is
  /// 60; c1 = 1e300 passed every check and faulted target_unreachable in closed loop).
  static constexpr double kMaxCoupling = 1000.0;
  double tau = 8.0;       ///< temporal scale [s]; the nominal dig lasts tau, >= kMinTau
  double dt = 0.01;       ///< integration step [s] (100 Hz)
  double alpha_y = 25.0;  ///< damping gain [-]
  double beta_y = 6.25;   ///< stiffness gain [-]; alpha_y / 4 is critically damped
  double alpha_s = 4.0;   ///< phase decay [-]; s(tau) = exp(-alpha_s)
  double c1 = 0.03;       ///< coupling gain of eq. (11), velocity level [m per unit C], >= 0
  double c2 = 0.008;      ///< coupling gain of eq. (10), acceleration level [m s per unit C], >= 0
  double coupling_rate_filter = 0.05;  ///< time constant of the dC/dt low-pass [s]

  /// Number of dt steps in the nominal duration tau (rounded; 0 if tau / dt is NaN or below
  /// 0.5, INT_MAX if it is beyond int's range).
  int NominalSteps() const noexcept;
  /// True if every value is finite and in range; otherwise `why` names the field.
  bool IsValid(std::string* why) const;
};

enum class DmpStatus {
  kOk = 0,
  kInvalidParams,        ///< DmpParams::IsValid failed
  kDegenerateStartGoal,  ///< |g - y0| too small to define the frame (< 1e-6 m)
  kNotFinite,            ///< an input was NaN or infinite; the state was left unchanged
};

const char* DmpStatusName(DmpStatus status) noexcept;

class Dmp2 {
 public:
  /// Starts a movement from `start` to `goal` (frame O, [m]) at rest with phase 1.
  DmpStatus Reset(const DmpParams& params, const Vec2& start, const Vec2& goal) noexcept;

  /// Moves the goal while running. The DMP frame and scale D are recomputed from the original
  /// start and the new goal; world position and velocity stay continuous.
  DmpStatus SetGoal(const Vec2& goal) noexcept;

  /// Temporal scaling while running: a larger tau slows the movement; the world velocity stays
  /// continuous. A tau DmpParams::IsValid refuses (below kMinTau, below dt) is kInvalidParams,
  /// the DMP unchanged.
  DmpStatus SetTau(double tau) noexcept;

  /// Phase s at the middle of the next step, where the shaping term h should be evaluated.
  double NextMidPhase() const noexcept { return s_ * disc_.mid_decay; }

  /// Advances one step of dt. `h`: shaping term (2, DMP frame, dimensionless, eq. 3) evaluated
  /// at NextMidPhase(). `coupling`: modulation term C (2, DMP frame, eq. 13). Non-finite
  /// inputs, or finite ones that would make the state overflow, leave the state unchanged and
  /// return kNotFinite.
  DmpStatus Step(const Vec2& h, const Vec2& coupling) noexcept;

  /// Position [m] and velocity [m/s] in frame O.
  Vec2 position() const noexcept { return start_ + frame_ * y_; }
  Vec2 velocity() const noexcept { return frame_ * ((z_ + params_.c1 * c_prev_) / params_.tau); }
  /// Position and velocity in the DMP frame.
  const Vec2& local_position() const noexcept { return y_; }
  Vec2 local_velocity() const noexcept { return (z_ + params_.c1 * c_prev_) / params_.tau; }

  double phase() const noexcept { return s_; }
  double time() const noexcept { return t_; }
  int steps() const noexcept { return steps_; }
  /// theta_DMP: angle of the frame's first axis from +x [rad].
  double frame_angle() const noexcept;
  /// D = |g - y0| [m].
  double scale() const noexcept { return scale_; }
  const Vec2& start() const noexcept { return start_; }
  const Vec2& goal() const noexcept { return goal_; }
  const DmpParams& params() const noexcept { return params_; }
  /// Columns e1, e2 of the DMP frame in frame O.
  const Mat2& frame() const noexcept { return frame_; }

 private:
  // The exact discretisation of eq. (1)-(2) over one dt: x_k+1 = phi x_k + gamma u_k, and the
  // phase's decay over a step and half a step.
  struct Discretisation {
    Mat2 phi = Mat2::Identity();
    Mat2 gamma = Mat2::Zero();
    double decay = 1.0;
    double mid_decay = 1.0;
    // From `params` (IsValid); false if a value is not finite (gains too stiff for doubles).
    bool Set(const DmpParams& params) noexcept;
  };
  void SetFrame(const Vec2& goal) noexcept;

  DmpParams params_;
  Vec2 start_ = Vec2::Zero();
  Vec2 goal_ = Vec2::UnitX();
  Mat2 frame_ = Mat2::Identity();
  double scale_ = 1.0;
  Vec2 y_ = Vec2::Zero();       // local position
  Vec2 z_ = Vec2::Zero();       // local scaled velocity state
  Vec2 c_prev_ = Vec2::Zero();  // last coupling term (local)
  Vec2 c_rate_ = Vec2::Zero();  // filtered dC/dt (local)
  double s_ = 1.0;
  double t_ = 0.0;
  int steps_ = 0;
  Discretisation disc_;
};

/// The terrain's upward normal n = (-sin slope, cos slope) in frame O (slope counter-clockwise
/// from +x [rad]): the direction that makes the dig shallower (Sec. IV-B, Fig. 9).
Vec2 TerrainNormal(double slope) noexcept;

/// The direction of the modulation in frame O (unit): the paper's normal n (blend = 0), turned
/// toward the direction of the observed force on the tooth f_ext (the way the ground pushes the
/// bucket) as unit((1 - blend) n + blend f_ext / |f_ext|) (planner.force_blend, an addition to
/// the paper). n itself when blend <= 0, f_ext is zero or not finite, or the two cancel.
Vec2 ModulationDirection(const Vec2& normal, const Vec2& f_ext, double blend) noexcept;

/// Eq. (12)-(13): the modulation term in the DMP frame. w = f_xcv - f_threshold (normalised
/// force, dimensionless); only excess force (w > 0) modulates, C = max(w, 0). The term points
/// along `direction` (unit, frame O; the paper: TerrainNormal), expressed in the DMP frame
/// whose axes are the columns of `frame` (Dmp2::frame): C_DMP = C frame^T direction. With the
/// normal this is C (sin(theta_dmp - theta_slope), cos(theta_dmp - theta_slope)); the paper
/// prints -sin for the first component, which is the same vector with theta measured
/// clockwise; we follow the stated intent (C perpendicular to the ground), which tests check
/// in frame O. A NaN w gives zero: callers validate the force before this point.
Vec2 ModulationTerm(double f_xcv, double f_threshold, const Mat2& frame,
                    const Vec2& direction) noexcept;

/// The coupling term that pulls a modulated DMP back onto its nominal plan (planner.recovery_time,
/// an addition to the paper): `offset` = DMP position - nominal plan position at the same step
/// (frame O, [m]); through eq. (11) the term moves the position by -offset / time_constant per
/// second, i.e. C = -(tau / (c1 time_constant)) frame^T offset (c2 of eq. 10 acts on its rate
/// as on any C). Zero if time_constant or c1 is not > 0.
Vec2 RecoveryTerm(const Vec2& offset, const Mat2& frame, const DmpParams& params,
                  double time_constant) noexcept;

/// The coupling term that takes out the target's lead on the measured tooth into the soil
/// (planner.tracking_relief, an addition to the paper). With p = -f_ext / |f_ext| the way the
/// tooth pushes the soil, lead = (target - tooth) . p; if lead > 0 the term is RecoveryTerm of
/// lead p: the position moves back toward the tooth along p at lead / time_constant per second,
/// and nothing changes across p (the plan's drag along the cut goes on). Zero if lead <= 0,
/// f_ext is zero or not finite, or RecoveryTerm is zero.
Vec2 TrackingReliefTerm(const Vec2& target, const Vec2& tooth, const Vec2& f_ext, const Mat2& frame,
                        const DmpParams& params, double time_constant) noexcept;

/// exp(m) of a real 2x2 matrix in closed form (Cayley-Hamilton).
Mat2 Expm2(const Mat2& m) noexcept;

}  // namespace xcv
