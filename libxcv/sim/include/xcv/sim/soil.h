// Soil model of the simulator: the resistance of the soil to the bucket tooth from the
// fundamental earthmoving equation (Reece 1964) with McKyes' failure-wedge factors, a
// penetration resistance, bucket fill by the cut cross-section (with spill beyond the rated
// heaped capacity), the weight of the soil in the bucket, and penalty contact with buried
// obstacles (rocks, pipes). See docs/soil_model.md for the formulas and the parameter sources.
//
// Frame O (x forward, y up, SI units). The machine digs by pulling the bucket toward itself
// (tooth velocity mostly -x while in the soil).
#pragma once

#include <string>
#include <vector>

#include "xcv/machine_config.h"
#include "xcv/sim/bucket_contact.h"
#include "xcv/sim/terrain.h"
#include "xcv/status.h"
#include "xcv/types.h"

namespace xcv::sim {

/// Soil properties for the fundamental earthmoving equation, plus the model's regularisation.
/// The presets are typical textbook values (see docs/soil_model.md), not measurements.
struct SoilParams {
  static constexpr double kDegree = kPi / 180.0;  ///< [rad]

  // Defaults are the Loam() preset.
  double density = 1850.0;                      ///< in-situ (bank) bulk density rho [kg/m^3]
  double cohesion = 20.0e3;                     ///< soil cohesion c [Pa]
  double friction_angle = 30.0 * kDegree;       ///< internal friction angle phi [rad]
  double tool_friction_angle = 20.0 * kDegree;  ///< soil-tool (steel) friction angle delta [rad]
  double adhesion = 8.0e3;                      ///< soil-tool adhesion c_a [Pa]
  double surcharge = 0.0;                       ///< surcharge pressure q on the surface [Pa]
  /// Penetration resistance of the tooth for motion into the soil: force = k * depth * width
  /// [N/m^2 = N per metre of depth per metre of width].
  double penetration_stiffness = 1.5e5;
  /// v0 of the velocity ramp v / sqrt(v^2 + v0^2) applied to the cutting and penetration
  /// forces [m/s]; keeps the force continuous through v = 0 (see docs/soil_model.md for the
  /// step-size bound it implies).
  double velocity_scale = 0.05;
  /// Range the rake angle alpha is clamped to before the wedge is solved [rad]. Requires
  /// 0 < min_rake <= max_rake and max_rake + friction_angle + tool_friction_angle <= 170 deg.
  double min_rake = 20.0 * kDegree;
  double max_rake = 100.0 * kDegree;
  double gravity = 9.81;  ///< [m/s^2]

  /// Dry, dense sand: cohesionless.
  static SoilParams Sand() noexcept;
  /// Moist loam (medium).
  static SoilParams Loam() noexcept;
  /// Firm moist clay.
  static SoilParams Clay() noexcept;

  /// True if every value is finite and in range; otherwise `why` (if not null) names the field.
  bool IsValid(std::string* why) const;
};

/// Dimensionless McKyes/Reece factors of the fundamental earthmoving equation.
struct FeeFactors {
  double n_gamma = 0.0;  ///< weight factor N_gamma [-]
  double n_c = 0.0;      ///< cohesion factor N_c [-]
  double n_q = 0.0;      ///< surcharge factor N_q [-]
  double n_ca = 0.0;     ///< adhesion factor N_ca [-]
};

/// McKyes' closed forms for a flat blade of rake angle `alpha` (blade to the horizontal,
/// measured on the soil side; pi/2 = vertical blade), failure plane at `beta` to the
/// horizontal, soil friction `phi` and soil-tool friction `delta` [rad]. Valid for
/// 0 < alpha < pi, 0 < beta < pi - alpha - delta - phi; outside that the wedge does not close.
FeeFactors McKyesFactors(double alpha, double beta, double phi, double delta) noexcept;

/// Solution of the fundamental earthmoving equation for one blade.
struct FeeResult {
  bool valid = false;  ///< false if the wedge does not close (alpha + delta + phi >= pi)
  double alpha = 0.0;  ///< rake angle used [rad]
  double beta = 0.0;   ///< failure angle minimising p [rad]
  FeeFactors n;        ///< factors at beta
  /// Blade resultant P = (gamma d^2 N_gamma + c d N_c + q d N_q + c_a d N_ca) w [N], acting
  /// at delta to the blade normal.
  double p = 0.0;
  /// Horizontal soil force on the blade, against the travel direction:
  /// P sin(alpha + delta) + c_a d w cot(alpha) [N].
  double horizontal = 0.0;
  /// Vertical soil force on the blade, positive DOWN: P cos(alpha + delta) - c_a d w [N].
  double vertical = 0.0;
};

/// Solves the fundamental earthmoving equation for a blade of width `width` [m] cutting at
/// depth `depth` [m] below a horizontal surface with rake angle `alpha` [rad] in `soil`; beta
/// is chosen to minimise P by a bounded search (a 32-point scan of the admissible interval,
/// then 60 golden-section steps). depth <= 0 or width <= 0 gives a zero (valid) result.
/// Bounded time, no allocation.
FeeResult SolveFee(const SoilParams& soil, double depth, double width, double alpha) noexcept;

enum class ObstacleKind { kRock, kPipe };

/// A buried obstacle: a disc in the digging plane (a boulder, or the cross-section of a pipe
/// running across the trench). Obstacles are never cut or moved.
struct Obstacle {
  ObstacleKind kind = ObstacleKind::kRock;
  Vec2 center = Vec2::Zero();  ///< centre in frame O [m]
  double radius = 0.3;         ///< [m]
  double stiffness = 1.0e8;    ///< penalty stiffness [N/m]
  double damping = 2.0e5;      ///< penalty damping on the approach speed [N s/m]
};

/// Forces of the last Update (ground truth for tests and logs). Forces act on the bucket,
/// frame O [N].
struct SoilForces {
  Vec2 cutting = Vec2::Zero();      ///< fundamental-earthmoving-equation force, at the tooth
  Vec2 penetration = Vec2::Zero();  ///< penetration resistance, at the tooth
  Vec2 weight = Vec2::Zero();       ///< weight of the soil in the bucket, at `centroid`
  Vec2 obstacle = Vec2::Zero();     ///< sum of the obstacle contact forces
  Vec2 total = Vec2::Zero();        ///< sum of the above (= the returned wrench's force)
  Vec2 centroid = Vec2::Zero();     ///< centroid of the collision triangle [m]
  /// Moment of all forces about `centroid`, counter-clockwise positive [N m]. The returned
  /// wrench reproduces it unless the lever would exceed SoilModel::kMaxLever.
  double moment = 0.0;
  double cut_depth = 0.0;             ///< d used for cutting: surface ahead minus tooth [m]
  double penetration_depth = 0.0;     ///< d used for penetration [m]
  double velocity_factor = 0.0;       ///< |v_x| / sqrt(v_x^2 + v0^2) [-]
  FeeResult fee;                      ///< the wedge solution (before the velocity ramp)
  bool contact = false;               ///< true if any obstacle touches the triangle
  int contact_obstacle = -1;          ///< index of the most penetrated obstacle, or -1
  double obstacle_penetration = 0.0;  ///< its penetration depth [m] (0 if none)
};

class SoilModel : public BucketContactModel {
 public:
  /// The returned wrench's point is the point on the resultant's line of action nearest to
  /// the triangle centroid, but at most this far from it [m] (a near pure couple cannot be
  /// represented by one force; SoilForces::moment keeps the exact value).
  static constexpr double kMaxLever = 5.0;

  /// An inert model (no terrain): Update returns a zero wrench. Use Make.
  SoilModel() = default;

  /// Builds a model that cuts `terrain` (not owned; must outlive the model) with a bucket of
  /// geometry `bucket` (width, rated_capacity used) in soil `soil`, with buried `obstacles`.
  /// Errors name the bad field.
  static Status Make(Terrain* terrain, const BucketSpec& bucket, const SoilParams& soil,
                     const std::vector<Obstacle>& obstacles, SoilModel* out);

  /// One physics substep (see BucketContactModel), in this order:
  ///  1. cuts the terrain along the tooth path from the previous call's tooth to `state.tooth`
  ///     (Terrain::CutToSegment) and adds removed area * terrain cut_width [m^3] to the fill;
  ///     fill beyond bucket.rated_capacity is deposited behind the tooth (soil is conserved);
  ///  2. cutting force at the tooth: SolveFee with depth d = surface height 1.5 grid cells
  ///     ahead of the tooth (ahead = direction of v_x) minus tooth height, width =
  ///     bucket.width, rake alpha = angle from the reversed horizontal travel direction to the
  ///     tooth -> pivot line, toward +y (clamped to [min_rake, max_rake]); horizontal part
  ///     against v_x, vertical part as in McKyes; both times |v_x| / sqrt(v_x^2 + v0^2);
  ///  3. penetration force (+y) k d w v_in / sqrt(v_in^2 + v0^2) for v_in = -v_y > 0;
  ///  4. weight of the fill, rho g V, at the collision-triangle centroid;
  ///  5. penalty contact k pen - c v_n (>= 0) between the collision triangle and every
  ///     obstacle, at the closest triangle point.
  /// `dt` [s] is not used (the model is quasi-static). Non-finite input gives a zero wrench
  /// and changes nothing. No allocation, bounded time.
  BucketWrench Update(const BucketState& state, double dt) noexcept override;

  /// Forgets the previous tooth position (next Update does not cut); call after teleporting
  /// the bucket.
  void Reset() noexcept { has_prev_ = false; }
  /// Empties the bucket; returns the dumped volume [m^3].
  double Dump() noexcept;

  double fill_volume() const noexcept { return fill_; }  ///< soil in the bucket [m^3] (bank)
  double soil_mass() const noexcept { return soil_.density * fill_; }  ///< [kg]
  double cut_volume() const noexcept { return cut_total_; }            ///< cumulative cut [m^3]
  double spilled_volume() const noexcept { return spilled_total_; }    ///< cumulative [m^3]
  double dumped_volume() const noexcept { return dumped_total_; }      ///< cumulative [m^3]
  const SoilForces& last() const noexcept { return last_; }
  bool in_contact() const noexcept { return last_.contact; }
  const SoilParams& params() const noexcept { return soil_; }
  const std::vector<Obstacle>& obstacles() const noexcept { return obstacles_; }

 private:
  Terrain* terrain_ = nullptr;
  BucketSpec bucket_;
  SoilParams soil_;
  std::vector<Obstacle> obstacles_;
  bool has_prev_ = false;
  Vec2 prev_tooth_ = Vec2::Zero();
  double fill_ = 0.0;
  double cut_total_ = 0.0;
  double spilled_total_ = 0.0;
  double dumped_total_ = 0.0;
  SoilForces last_;
};

}  // namespace xcv::sim
