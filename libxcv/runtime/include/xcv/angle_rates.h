// Joint rates from angle readings alone, for a machine without gyros: backward differences of
// the absolute angles, each wrapped into [-pi, pi], through a first-order low pass with cut-off
// `cutoff` [Hz], discretised exactly for each step:
//   d = wrap(theta[k] - theta[k-1]) / dt,   y[k] = y[k-1] + (1 - exp(-2 pi cutoff dt)) (d -
//   y[k-1]).
// Causal (no later sample), so firmware can feed it to PlannerInput::theta_d. Raw differences
// of noisy angles make the observer read their noise as force (docs/shadow_mode.md: every
// shipped dig retreats with central differences); at 0.5-1 Hz the shipped digs' force is almost
// as good as with gyros. The estimate lags the motion by about 1 / (2 pi cutoff).
//
// Fixed-size state; every method is noexcept and allocation-free.
#pragma once

#include "xcv/types.h"

namespace xcv {

class AngleRateFilter {
 public:
  /// The largest cut-off the tools accept [Hz]: above it the filter passes the angles' noise
  /// almost whole (docs/shadow_mode.md: 10 Hz already retreats).
  static constexpr double kMaxCutoff = 50.0;

  /// The cut-off measured best on the shipped digs and in closed loop (docs/shadow_mode.md,
  /// docs/evaluation.md "Without gyros"): 0.5 Hz [Hz].
  static constexpr double kDefaultCutoff = 0.5;

  /// `cutoff` [Hz] in (0, kMaxCutoff]. Any other (zero, negative, NaN, above) makes the filter
  /// invalid: every Update returns NaN rates, which the planner faults on (not_finite) at once,
  /// where a negative cut-off would otherwise diverge and a huge one pass the noise.
  explicit AngleRateFilter(double cutoff = kDefaultCutoff) noexcept;

  /// The cut-off is in (0, kMaxCutoff].
  static bool IsValidCutoff(double cutoff) noexcept {
    return cutoff > 0.0 && cutoff <= kMaxCutoff;  // NaN: false
  }
  bool valid() const noexcept { return IsValidCutoff(cutoff_); }

  /// Starts over: the next Update is the first sample (rate 0; NaN if not valid()).
  void Reset() noexcept;

  /// Adds the angles `theta` [rad] at `time` [s] and returns the rate estimate [rad/s]. A sample
  /// that is not finite, not after the previous one, or so soon after it that the difference
  /// overflows (a sub-normal step) is not taken (the estimate is kept).
  const Vec3& Update(double time, const Vec3& theta) noexcept;

  const Vec3& rate() const noexcept { return rate_; }
  double cutoff() const noexcept { return cutoff_; }

 private:
  double cutoff_ = kDefaultCutoff;
  bool started_ = false;
  double last_time_ = 0.0;
  Vec3 last_theta_ = Vec3::Zero();
  Vec3 rate_ = Vec3::Zero();
};

}  // namespace xcv
