// Fixed-size vector types shared by the runtime. SI units throughout; frame O has its origin at
// the floor centre of the machine, x forward, y up (the digging plane is x-y).
#pragma once

#include <cmath>

#include <Eigen/Core>

namespace xcv {

using Vec2 = Eigen::Vector2d;
using Vec3 = Eigen::Vector3d;
using Mat2 = Eigen::Matrix2d;
using Mat3 = Eigen::Matrix3d;

/// pi, the one definition for the library, tools and tests.
inline constexpr double kPi = 3.14159265358979323846;

/// 1e9 N (100,000 t), thousands of times any excavator's force: a force (an observer sample, a
/// force trace value, a force-threshold coefficient) beyond it is a broken input, refused.
inline constexpr double kMaxPlausibleForce = 1e9;

/// Rotation by `angle` [rad] in the x-y plane.
inline Mat2 Rot2(double angle) noexcept {
  const double c = std::cos(angle), s = std::sin(angle);
  Mat2 r;
  r << c, -s, s, c;
  return r;
}

/// `a` [rad] wrapped into [-pi, pi].
inline double WrapAngle(double a) noexcept { return std::remainder(a, 2.0 * kPi); }

/// Each of the three angles [rad] wrapped into [-pi, pi].
inline Vec3 WrapAngles(const Vec3& a) noexcept {
  return Vec3(WrapAngle(a(0)), WrapAngle(a(1)), WrapAngle(a(2)));
}

/// `v` rotated by +90 degrees.
inline Vec2 Perp(const Vec2& v) noexcept { return Vec2(-v.y(), v.x()); }

}  // namespace xcv
