#include "xcv/angle_rates.h"

#include <cmath>
#include <limits>

namespace xcv {

AngleRateFilter::AngleRateFilter(double cutoff) noexcept : cutoff_(cutoff) { Reset(); }

void AngleRateFilter::Reset() noexcept {
  started_ = false;
  rate_ = valid() ? Vec3::Zero() : Vec3::Constant(std::numeric_limits<double>::quiet_NaN());
}

const Vec3& AngleRateFilter::Update(double time, const Vec3& theta) noexcept {
  if (!valid() || !std::isfinite(time) || !theta.allFinite()) return rate_;
  if (!started_) {
    started_ = true;
    last_time_ = time;
    last_theta_ = theta;
    rate_.setZero();
    return rate_;
  }
  const double dt = time - last_time_;
  if (!(dt > 0.0)) return rate_;
  Vec3 d;
  for (int j = 0; j < 3; ++j) d(j) = WrapAngle(theta(j) - last_theta_(j)) / dt;
  if (!d.allFinite()) return rate_;  // a step so short that the difference overflows
  const double a = 1.0 - std::exp(-2.0 * kPi * cutoff_ * dt);
  rate_ += a * (d - rate_);
  last_time_ = time;
  last_theta_ = theta;
  return rate_;
}

}  // namespace xcv
