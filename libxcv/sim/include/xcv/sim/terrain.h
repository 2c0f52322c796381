// Terrain of the simulator: a height profile in the digging plane (the bucket-width slice that
// the bucket cuts and that keeps its cuts from round to round) plus a fixed lateral variation
// that only the scanner sees. Generator for the paper's default shape (Sec. III-A): flat ground,
// a slope, and an irregular pit, all seeded and deterministic.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "xcv/status.h"
#include "xcv/types.h"

namespace xcv::sim {

/// Most consecutive rounds the generators and the evaluation dig on one terrain
/// (DatasetSpec::rounds, EvalCase::rounds): a round's seed is its session's or case's seed x 10 +
/// round (DigCycleSeed, the evaluation's round seed), so with 10 or more a round drew another
/// session's or case's noise (100 were allowed: slope10's round 11 was slope24's round 1).
inline constexpr int kMaxRounds = 9;

struct TerrainSpec {
  double ground_level = 0.0;  ///< height of the flat ground in front of the toe [m]
  double slope = 0.0;         ///< slope angle [rad]; the slope rises away from the machine
  double slope_start = 5.5;   ///< x1: toe of the slope [m]
  double slope_end = 14.0;    ///< x2: top of the slope, flat beyond [m]
  double pit_depth = 0.0;     ///< d: depth of the Gaussian pit [m] (>= 0)
  double pit_center = 8.5;    ///< x_o [m]
  /// sigma of the pit [m]: the pit is d exp(-u^2 / 2) (1 + k u), u = (x - x_o) / sigma, with a
  /// seeded tilt |k| <= 0.125 that makes it irregular (eq. 8's c is 2 sigma^2).
  double pit_width = 1.2;
  double roughness = 0.03;  ///< scale of the seeded smooth irregularity (peaks reach ~1.5x) [m]
  double lateral = 0.04;    ///< scale of the lateral (z) variation seen by the scanner [m]
  double cut_width = 1.6;   ///< width of the slice the bucket cuts (bucket width) [m]
  double x_min = 0.0, x_max = 16.0;  ///< extent of the profile [m]
  double dx = 0.02;                  ///< profile grid spacing [m]
  std::uint64_t seed = 1;

  /// True if every value is finite and in range; otherwise `why` names the field.
  bool IsValid(std::string* why) const;
};

class Terrain {
 public:
  /// Builds the profile of `spec`. Errors name the bad field.
  static Status Make(const TerrainSpec& spec, Terrain* out);

  const TerrainSpec& spec() const noexcept { return spec_; }

  /// Current height of the digging-plane profile at x [m] (linear interpolation; clamped to
  /// the ends outside [x_min, x_max]).
  double Height(double x) const noexcept;
  /// Height before any cut.
  double OriginalHeight(double x) const noexcept;
  /// Height seen by the scanner at (x, z): the cut profile inside |z| <= cut_width / 2, the
  /// original outside, plus the lateral variation.
  double Height3(double x, double z) const noexcept;

  /// Lowers the profile to the segment a -> b (frame O, [m]) wherever the profile is above it,
  /// and returns the removed cross-section area [m^2] (times the cut width gives the volume).
  double CutToSegment(const Vec2& a, const Vec2& b) noexcept;

  /// Raises the profile by `area` [m^2] spread evenly over [x0, x1] (spilled soil).
  void Deposit(double x0, double x1, double area) noexcept;

  /// Replaces the current profile by the samples (xs ascending, at least 2, all finite; e.g. a
  /// log's truth/terrain_profile), linear between them and held at the ends; the original
  /// profile, the lateral variation and removed_area() stay. Errors name the bad sample; on an
  /// error the profile is unchanged.
  Status SetProfile(const std::vector<double>& xs, const std::vector<double>& ys);

  /// Cross-section area [m^2] removed so far (sum of cuts minus deposits).
  double removed_area() const noexcept { return removed_area_; }

  /// Profile grid (for logs and plots).
  const std::vector<double>& profile() const noexcept { return height_; }
  double GridX(std::size_t i) const noexcept { return spec_.x_min + spec_.dx * double(i); }

 private:
  double Interp(const std::vector<double>& h, double x) const noexcept;
  double Lateral(double x, double z) const noexcept;

  TerrainSpec spec_;
  std::vector<double> height_;
  std::vector<double> original_;
  // Lateral variation: a few seeded 2-D sinusoids (amplitude, kx, kz, phase).
  std::vector<std::array<double, 4>> lateral_modes_;
  double removed_area_ = 0.0;
};

}  // namespace xcv::sim
