// Bucket-angle algorithm of Sec. III-C (Fig. 7): the DMP plans the tooth path (px, py) only;
// the third pose coordinate phi is chosen online as the smallest angle between the bucket's
// tooth direction and the path velocity for which the bucket's collision triangle stays clear
// of the terrain, counting the soil along the travelled path as removed. See
// docs/bucket_angle.md for the definition, the sketch, the search and its bound.
//
// Pieces:
//  - TerrainProfile: terrain heights of the digging plane on a uniform grid of at most
//    kMaxNodes nodes (fixed size, no heap), set from the eq. (8) surface or from a sampled
//    profile, and carved by the travelled tooth path.
//  - CollisionTriangle: the config's collision triangle (tooth, heel, back) of the bucket frame,
//    relative to the tooth tip.
//  - TriangleClearance / BucketAngle: the collision check and the search.
//
// Conventions are those of kinematics.h: frame O (x forward, y up), phi = absolute angle of the
// vector bucket pivot P3 -> tooth tip measured from +x toward +y. The "tooth direction" of the
// paper is this P3 -> tooth direction, so alpha = phi - heading, heading = atan2(v_y, v_x) of the
// tooth path velocity. Rotating the bucket about the fixed tooth by +alpha (counter-clockwise)
// turns the trailing shell (heel, back) from the shell side of the path (the bucket's +y side,
// which faces the soil while dragging toward the machine) toward its mouth side, i.e. lifts it.
//
// Everything after set-up is noexcept, allocation-free and bounded in time; nothing throws, so
// the file builds with -fno-exceptions.
#pragma once

#include <array>
#include <string>

#include "xcv/kinematics.h"
#include "xcv/machine_config.h"
#include "xcv/terrain_features.h"
#include "xcv/types.h"

namespace xcv {

/// Terrain height y(x) [m] of the digging plane (frame O) on the uniform grid
/// x_i = x0 + i dx, i = 0 .. nodes - 1, linear between nodes. Outside [x0, x_last] the terrain
/// is unknown (Height is NaN) and the collision check ignores it, so the grid must cover the
/// bucket's workspace. About 16 kB (kMaxNodes doubles): keep one per planner, not per step.
class TerrainProfile {
 public:
  /// Compile-time maximum number of grid nodes [-] (e.g. 2 cm cells over 40 m).
  static constexpr int kMaxNodes = 2048;

  /// Flat terrain of height `height` [m] on `nodes` nodes from `x0` [m] with spacing `dx` [m].
  /// Returns false (and leaves the profile empty) unless 2 <= nodes <= kMaxNodes, dx > 0 and
  /// every value is finite.
  bool Reset(double x0, double dx, int nodes, double height) noexcept;

  /// Samples the eq. (8) surface (TerrainFeatures::surface) at the nodes. False (profile empty)
  /// on bad grid arguments or if the surface is not finite at a node.
  bool SetFromSurface(const TerrainSurface& surface, double x0, double dx, int nodes) noexcept;

  /// Interpolates `n` >= 2 samples (xs[k] [m] ascending, ys[k] [m], all finite; e.g.
  /// TerrainFeatureExtractor::profile_x/profile_y) linearly onto the grid; nodes beyond the
  /// first/last sample take its height. Samples of equal x (the extractor's bins of a vertical
  /// face) are a vertical step: a node at that x takes the first one's height. False (profile
  /// empty) on bad arguments.
  bool SetFromSamples(const double* xs, const double* ys, int n, double x0, double dx,
                      int nodes) noexcept;

  /// Sets node `i` to `height` [m] (to build terrains in tests). False if out of range or not
  /// finite.
  bool SetNodeHeight(int i, double height) noexcept;

  /// Empties the profile (every Height is NaN).
  void Clear() noexcept { nodes_ = 0; }

  /// Removes the soil the tooth passed through moving from `from` to `to` (frame O, [m]):
  /// every node x_i within [min(from.x, to.x), max(from.x, to.x)] gets
  /// h_i = min(h_i, y of the segment at x_i). Nodes above the segment are untouched, so
  /// carving above the surface does nothing. Call once per step with the previous and the
  /// current tooth position; consecutive segments share their end points, so every node the
  /// path crosses is carved even when a step is shorter than dx. Non-finite input or an empty
  /// profile: nothing happens (returns false). At most nodes() node updates.
  bool Carve(const Vec2& from, const Vec2& to) noexcept;

  /// Height [m] at x [m] (linear between nodes); NaN outside [x0, x_last] or when empty.
  double Height(double x) const noexcept;

  bool empty() const noexcept { return nodes_ == 0; }
  int nodes() const noexcept { return nodes_; }
  double x0() const noexcept { return x0_; }                           ///< [m]
  double dx() const noexcept { return dx_; }                           ///< [m]
  double x_last() const noexcept { return x0_ + dx_ * (nodes_ - 1); }  ///< [m]
  double node_x(int i) const noexcept { return x0_ + dx_ * i; }        ///< [m]
  double node_height(int i) const noexcept { return h_[Index(i)]; }    ///< [m]
  /// The nodes() heights [m], contiguous.
  const double* node_heights() const noexcept { return h_.data(); }

 private:
  static std::size_t Index(int i) noexcept { return static_cast<std::size_t>(i); }
  bool SetGrid(double x0, double dx, int nodes) noexcept;

  int nodes_ = 0;
  double x0_ = 0.0;
  double dx_ = 1.0;
  std::array<double, kMaxNodes> h_{};
};

/// The section [m^2] a path of `n` points (frame O [m]) cuts out of `ground`: the sum over its
/// segments of |dx| times the mean depth of their end points below the ground (max(0, h - y);
/// 0 where the ground is NaN, i.e. off the profile). What the path would remove if the bucket
/// kept all of it; a path that passes the same x twice below the ground counts it twice. The
/// planner's minimum cut (planner.min_cut_area) and xcv-train's measure of the experts' cuts.
/// 0 for n < 2 or any non-finite point. At most n height look-ups.
double CutArea(const TerrainProfile& ground, const Vec2* points, std::size_t n) noexcept;

/// Collision triangle of the bucket: the config's triangle (tooth, heel, back) of the bucket
/// frame (origin P3, x toward the tooth; BucketSpec), stored relative to the tooth tip because
/// the search rotates the bucket about the tooth. The tooth vertex is the origin.
struct CollisionTriangle {
  Vec2 heel = Vec2::Zero();  ///< bucket.heel - bucket.tooth, bucket frame [m]
  Vec2 back = Vec2::Zero();  ///< bucket.back - bucket.tooth, bucket frame [m]

  /// From a validated config (non-degenerate triangle, tooth = (length, 0)).
  static CollisionTriangle FromBucket(const BucketSpec& bucket) noexcept;

  /// Heel and back in frame O [m] for the tooth tip at `tooth` [m] and bucket angle `phi` [rad].
  Vec2 HeelAt(const Vec2& tooth, double phi) const noexcept;
  Vec2 BackAt(const Vec2& tooth, double phi) const noexcept;

  /// Largest distance between two vertices [m]: bounds the triangle's x extent.
  double Diameter() const noexcept;
};

/// Smallest vertical clearance [m] of the collision triangle above the terrain, for the tooth
/// tip at `tooth` [m] and bucket angle `phi` [rad]: min over x of (lower edge of the triangle at
/// x) - (terrain at x), over the part of the triangle above the profile's x range. Negative: the
/// triangle dips below the terrain by that much. +inf if the triangle does not overlap the
/// profile in x or the profile is empty; NaN for non-finite input.
///
/// The tooth is on its own path, so the soil at the tooth is removed by definition: the
/// terrain is the carved grid with the tooth point (tooth.x, min(tooth.y, Height(tooth.x)))
/// inserted as an extra node. Both functions are piecewise linear, so the minimum is taken at
/// their breakpoints: grid nodes under the triangle, its vertices and the ends of the overlap.
/// At most ceil(Diameter() / dx) + 5 evaluations.
double TriangleClearance(const Vec2& tooth, double phi, const TerrainProfile& profile,
                         const CollisionTriangle& triangle) noexcept;

struct BucketAngleOptions {
  /// Maximum number of coarse samples (compile-time bound of the search) [-].
  static constexpr int kMaxCoarseSamples = 64;
  /// Maximum number of bisection steps [-].
  static constexpr int kMaxBisectionSteps = 40;

  /// Search range of alpha = phi - heading: [0, max_angle] [rad], 0 < max_angle <= pi.
  double max_angle = 1.5707963267948966;
  /// Coarse samples alpha_k = k max_angle / (coarse_samples - 1) [-], in [2, kMaxCoarseSamples].
  /// A clear window narrower than the step can be missed.
  int coarse_samples = 16;
  /// Bisection steps on the first coarse interval that becomes feasible [-], in
  /// [0, kMaxBisectionSteps]; the answer is within step / 2^bisection_steps above the boundary.
  int bisection_steps = 12;
  /// Penetration [m] that does not count as a collision (round-off; the tooth and, in the
  /// answer, the bottom plate touch the carved path exactly), in [0, 0.1].
  double tolerance = 1e-6;
  /// Below this tooth speed [m/s] the heading is undefined and the last angle is held, >= 0.
  double min_speed = 1e-3;

  /// True if every field is finite and in range; otherwise `why` (if not null) names the field.
  bool IsValid(std::string* why) const;
  /// Same check without the message (noexcept, used on every call).
  bool Valid() const noexcept;
};

enum class BucketAngleStatus {
  kOk = 0,            ///< smallest clear (and, with kinematics, reachable) angle
  kNoClearAngle,      ///< no clear angle in [0, max_angle]; fallback: alpha = max_angle (see doc)
  kNoReachableAngle,  ///< clear angles exist but none within the joint limits; alpha = alpha_clear
  kOutsideProfile,    ///< tooth x outside the profile; answer from the part over the profile
  kHeld,              ///< speed below min_speed: last_phi held
  kNotFinite,         ///< tooth, velocity or (when needed) last_phi not finite: last_phi returned
  kInvalidInput,      ///< empty profile or invalid options: last_phi returned
};

/// Stable lower-case name, e.g. "no_clear_angle".
const char* BucketAngleStatusName(BucketAngleStatus status) noexcept;

struct BucketAngleResult {
  BucketAngleStatus status = BucketAngleStatus::kInvalidInput;
  /// Absolute bucket angle [rad] for Kinematics::Inverse: heading + alpha, unwrapped to lie
  /// within pi of last_phi when that is finite. last_phi itself for kHeld, kNotFinite,
  /// kInvalidInput.
  double phi = 0.0;
  double alpha = 0.0;        ///< phi - heading [rad] in [0, max_angle]; NaN when not computed
  double alpha_clear = 0.0;  ///< smallest clear angle ignoring joint limits [rad]; NaN if none
  double clearance = 0.0;    ///< TriangleClearance at the answer [m]; NaN when not computed
  int checks = 0;            ///< triangle-vs-profile checks made [-]
  int ik_calls = 0;          ///< Kinematics::Inverse calls made [-]
};

/// Bucket angle of Sec. III-C for the tooth tip at `tooth` [m] moving with path velocity
/// `velocity` [m/s] (frame O) over the carved `profile` (carve it with the segment to `tooth`
/// first). `last_phi` [rad] is the previous answer (held at low speed, and the answer is
/// unwrapped near it). With `kin` (may be null), only angles whose pose (tooth, phi) has an
/// inverse within the joint limits (IkStatus::kOk) count.
///
/// Search (bounded): pass 1 checks the coarse samples of [0, max_angle] in increasing order for
/// clearance (TriangleClearance >= -tolerance) and bisects the interval below the first clear
/// one -> alpha_clear. If kin is given and alpha_clear is not reachable, pass 2 repeats this
/// from alpha_clear upward with "clear and reachable" (coarse samples, then bisection). At most
/// 2 (coarse_samples + bisection_steps) + 1 clearance checks and coarse_samples +
/// bisection_steps + 1 inverse-kinematics calls per call. Fallbacks: kNoClearAngle returns
/// alpha = max_angle, or with kin the largest reachable coarse sample (max_angle if none is);
/// kNoReachableAngle returns alpha_clear (clear, outside the limits: IK will say so).
/// noexcept, no allocation.
BucketAngleResult BucketAngle(const Vec2& tooth, const Vec2& velocity, double last_phi,
                              const TerrainProfile& profile, const CollisionTriangle& triangle,
                              const BucketAngleOptions& options,
                              const Kinematics* kin = nullptr) noexcept;

/// The reachable bucket angle nearest `phi` for the tooth at `tooth` (frame O): a pose
/// (tooth, phi') whose inverse kinematics lies within the joint limits, with |phi' - phi|
/// smallest up to `resolution` (reachable windows narrower than `step` can be missed). Used when the angle the terrain (or a rate limit) asks for is
/// out of the joint limits, e.g. the bucket opened to its stop at the end of a deep drag: the
/// bucket then rides at its limit instead of the planner faulting. Search (bounded): samples at
/// phi +- k step, k = 1..kMaxSteps, alternating sides, then bisection of the first reachable
/// sample's interval down to `resolution`. At most 2 kMaxSteps + 1 + min(64, ceil(log2(step /
/// resolution))) inverse-kinematics calls. Returns false (outputs unchanged) if no sample within
/// +- kMaxSteps step is reachable (the tooth itself is out of reach) or an input is not finite.
/// On success `*phi_out` gets phi' and `*theta` its absolute joint angles. noexcept, no
/// allocation.
struct ReachablePhiSearch {
  static constexpr int kMaxSteps = 16;
  double step = 0.1;           ///< [rad], > 0: the search covers phi +- kMaxSteps step
  double resolution = 1e-3;    ///< [rad], in (0, step]
};
bool NearestReachablePhi(const Kinematics& kin, const Vec2& tooth, double phi,
                         const ReachablePhiSearch& search, double* phi_out,
                         Vec3* theta) noexcept;

/// The bucket angle phi at which the tooth at `tooth` (frame O) points at `arm_relative` [rad]
/// from the arm, phi - th2 = arm_relative (mod 2 pi), th2 the arm's absolute angle of the pose
/// (tooth, phi): the attitude of a BucketSchedule (xcv/trajectory_model.h). th2 depends on phi
/// through the bucket pivot, so this solves phi - th2(phi) = arm_relative by Newton steps (a
/// finite-difference derivative, backtracking by halving while a step leaves the reach or does
/// not reduce the residual) from `phi_guess` (a previous answer, or -pi/2: tooth straight down),
/// to 1e-10 rad; at most 1 + kMaxIterations (2 + kMaxHalvings) inverse-kinematics calls. Joint
/// limits are not applied (NearestReachablePhi does that). Returns false (output unchanged) if
/// an input is not finite, the guess has no inverse at all, or it does not converge. noexcept,
/// no allocation.
struct ArmRelativeSearch {
  static constexpr int kMaxIterations = 12;
  static constexpr int kMaxHalvings = 8;
  static constexpr double kTolerance = 1e-10;  ///< [rad]
};
bool ArmRelativePhi(const Kinematics& kin, const Vec2& tooth, double arm_relative,
                    double phi_guess, double* phi) noexcept;

}  // namespace xcv
