#include "xcv/kinematics.h"

#include <cmath>
#include <limits>

#include "xcv/types.h"

namespace xcv {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

Vec2 Dir(double a) noexcept { return Vec2(std::cos(a), std::sin(a)); }

double Cross(const Vec2& a, const Vec2& b) noexcept { return a.x() * b.y() - a.y() * b.x(); }

double Angle(const Vec2& v) noexcept { return std::atan2(v.y(), v.x()); }

double SignOf(double v) noexcept { return v < 0.0 ? -1.0 : 1.0; }

// The intersection x of circles (c1, r1) and (c2, r2) with sign(cross(c2 - c1, x - c1)) =
// branch. Returns false if the circles do not intersect (tangency counts as intersecting).
bool CircleIntersection(const Vec2& c1, double r1, const Vec2& c2, double r2, double branch,
                        Vec2* x) noexcept {
  const Vec2 d = c2 - c1;
  const double e = d.norm();
  if (!(e > 0.0)) return false;
  const double a = (r1 * r1 - r2 * r2 + e * e) / (2.0 * e);
  const double h2 = r1 * r1 - a * a;
  // Tangency up to round-off still counts; a real gap does not.
  if (!(h2 >= -1e-12 * r1 * r1)) return false;
  const double h = std::sqrt(h2 > 0.0 ? h2 : 0.0);
  *x = c1 + (a / e) * d + (branch * h / e) * Perp(d);
  return true;
}

bool AllFinite(const Vec3& v) noexcept {
  return std::isfinite(v.x()) && std::isfinite(v.y()) && std::isfinite(v.z());
}

}  // namespace

const char* IkStatusName(IkStatus status) noexcept {
  switch (status) {
    case IkStatus::kOk:
      return "ok";
    case IkStatus::kUnreachable:
      return "unreachable";
    case IkStatus::kOutsideJointLimits:
      return "outside_joint_limits";
    case IkStatus::kNotFinite:
      return "not_finite";
  }
  return "unknown";
}

Kinematics::Kinematics(const MachineConfig& config) : config_(config) {
  const MachineConfig& c = config_;
  const JointLimits& lim = c.joint_limits;

  // Boom cylinder: pivot P1, base fixed in O, rod end on the boom.
  boom_cyl_.u = c.boom_cylinder.base - c.boom_foot;
  boom_cyl_.v0 = c.boom_cylinder.rod_end;
  // Arm cylinder: pivot P2 = (boom_length, 0) in the boom frame, rod end on the arm.
  arm_cyl_.u = c.arm_cylinder.base - Vec2(c.boom_length, 0.0);
  arm_cyl_.v0 = c.arm_cylinder.rod_end;
  const double mid_rel[2] = {0.5 * (lim.boom.min + lim.boom.max),
                             0.5 * (lim.arm.min + lim.arm.max)};
  PivotCylinder* cyls[2] = {&boom_cyl_, &arm_cyl_};
  for (int i = 0; i < 2; ++i) {
    PivotCylinder& pc = *cyls[i];
    pc.u_norm = pc.u.norm();
    pc.v_norm = pc.v0.norm();
    pc.offset = Angle(pc.u) - Angle(pc.v0);
    // delta = rel - offset keeps one sign over the joint range of a valid config.
    pc.sign = SignOf(std::sin(mid_rel[i] - pc.offset));
  }

  arm_branch_ = SignOf(0.5 * (lim.arm.min + lim.arm.max));

  bucket_pivot_arm_ = Vec2(c.arm_length, 0.0);
  push_radius_ = c.bucket_linkage.push_pin.norm();
  push_angle_ = Angle(c.bucket_linkage.push_pin);
  Vec2 k, h;
  if (LinkagePoints(0.5 * (lim.bucket.min + lim.bucket.max), &k, &h)) {
    const Vec2& base = c.bucket_cylinder.base;
    const Vec2& g = c.bucket_linkage.guide_pivot;
    k_branch_from_length_ = SignOf(Cross(g - base, k - base));
    h_branch_from_k_ = SignOf(Cross(bucket_pivot_arm_ - k, h - k));
  }
}

Vec3 Kinematics::Relative(const Vec3& abs) const noexcept {
  return Vec3(WrapAngle(abs.x()), WrapAngle(abs.y() - abs.x()), WrapAngle(abs.z() - abs.y()));
}

Vec3 Kinematics::Absolute(const Vec3& rel) const noexcept {
  return Vec3(rel.x(), rel.x() + rel.y(), rel.x() + rel.y() + rel.z());
}

bool Kinematics::WithinJointLimits(const Vec3& theta) const noexcept {
  const Vec3 rel = Relative(theta);
  const JointRange* r[3] = {&config_.joint_limits.boom, &config_.joint_limits.arm,
                            &config_.joint_limits.bucket};
  for (int i = 0; i < 3; ++i) {
    const double v = rel(i);
    if (!(v >= r[i]->min - kLimitTolerance && v <= r[i]->max + kLimitTolerance)) return false;
  }
  return true;
}

Vec3 Kinematics::Forward(const Vec3& theta) const noexcept {
  const Vec2 tip = config_.boom_foot + config_.boom_length * Dir(theta.x()) +
                   config_.arm_length * Dir(theta.y()) + config_.bucket.length * Dir(theta.z());
  return Vec3(tip.x(), tip.y(), theta.z());
}

FrontPoints Kinematics::Pivots(const Vec3& theta) const noexcept {
  FrontPoints p;
  p.boom_foot = config_.boom_foot;
  p.arm_pivot = p.boom_foot + config_.boom_length * Dir(theta.x());
  p.bucket_pivot = p.arm_pivot + config_.arm_length * Dir(theta.y());
  p.tooth = p.bucket_pivot + config_.bucket.length * Dir(theta.z());
  Vec2 k, h;
  const double rel3 = WrapAngle(theta.z() - theta.y());
  if (LinkagePoints(rel3, &k, &h)) {
    const Mat2 r = Rot2(theta.y());
    p.linkage_joint = p.arm_pivot + r * k;
    p.push_pin = p.arm_pivot + r * h;
  } else {
    p.linkage_joint = Vec2(kNaN, kNaN);
    p.push_pin = Vec2(kNaN, kNaN);
  }
  return p;
}

bool Kinematics::ReachesAtSomeBucketAngle(const Vec2& tip) const noexcept {
  const int n = static_cast<int>(std::lround(2.0 * kPi / kReachPhiStep));
  for (int k = 0; k < n; ++k) {
    Vec3 theta;
    if (Inverse(Vec3(tip.x(), tip.y(), -kPi + k * kReachPhiStep), &theta) == IkStatus::kOk) {
      return true;
    }
  }
  return false;
}

IkStatus Kinematics::Inverse(const Vec3& q, Vec3* theta) const noexcept {
  if (!AllFinite(q)) return IkStatus::kNotFinite;
  const double l1 = config_.boom_length, l2 = config_.arm_length;
  const double phi = q.z();
  const Vec2 p3 = Vec2(q.x(), q.y()) - config_.bucket.length * Dir(phi);
  const Vec2 w = p3 - config_.boom_foot;
  const double d = w.norm();
  if (d > l1 + l2 || d < std::abs(l1 - l2)) return IkStatus::kUnreachable;
  // Law of cosines for the relative arm angle: d^2 = l1^2 + l2^2 + 2 l1 l2 cos(rel2).
  double c2 = (d * d - l1 * l1 - l2 * l2) / (2.0 * l1 * l2);
  c2 = c2 > 1.0 ? 1.0 : (c2 < -1.0 ? -1.0 : c2);  // round-off only: reachability checked above
  const double rel2 = arm_branch_ * std::acos(c2);
  // P3 in the boom frame is (l1 + l2 cos rel2, l2 sin rel2); rotate it onto w.
  const double th1 = WrapAngle(Angle(w) - std::atan2(l2 * std::sin(rel2), l1 + l2 * c2));
  const double th2 = th1 + rel2;
  const double th3 = th2 + WrapAngle(phi - th2);
  *theta = Vec3(th1, th2, th3);
  return WithinJointLimits(*theta) ? IkStatus::kOk : IkStatus::kOutsideJointLimits;
}

Mat3 Kinematics::Jacobian(const Vec3& theta) const noexcept {
  const double len[3] = {config_.boom_length, config_.arm_length, config_.bucket.length};
  Mat3 j;
  for (int i = 0; i < 3; ++i) {
    const double a = theta(i);
    j(0, i) = -len[i] * std::sin(a);
    j(1, i) = len[i] * std::cos(a);
    j(2, i) = 0.0;
  }
  j(2, 2) = 1.0;
  return j;
}

double Kinematics::PivotLength(const PivotCylinder& c, double rel) const noexcept {
  return (Rot2(rel) * c.v0 - c.u).norm();
}

double Kinematics::PivotMomentArm(const PivotCylinder& c, double rel) const noexcept {
  // L = |v - u| with v = R(rel) v0, dv/drel = Perp(v).
  const Vec2 v = Rot2(rel) * c.v0;
  const Vec2 s = v - c.u;
  return s.dot(Perp(v)) / s.norm();
}

double Kinematics::PivotAngle(const PivotCylinder& c, double length) const noexcept {
  const double cd =
      (c.u_norm * c.u_norm + c.v_norm * c.v_norm - length * length) / (2.0 * c.u_norm * c.v_norm);
  if (!(cd >= -1.0 && cd <= 1.0)) return kNaN;
  return WrapAngle(c.offset + c.sign * std::acos(cd));
}

bool Kinematics::LinkagePoints(double rel3, Vec2* k, Vec2* h) const noexcept {
  const BucketLinkage& bl = config_.bucket_linkage;
  *h = bucket_pivot_arm_ + Rot2(rel3) * bl.push_pin;
  return CircleIntersection(bl.guide_pivot, bl.guide_length, *h, bl.push_length,
                            static_cast<double>(bl.branch), k);
}

Vec3 Kinematics::CylinderLengths(const Vec3& theta) const noexcept {
  const Vec3 rel = Relative(theta);
  Vec2 k, h;
  const double bucket =
      LinkagePoints(rel.z(), &k, &h) ? (k - config_.bucket_cylinder.base).norm() : kNaN;
  return Vec3(PivotLength(boom_cyl_, rel.x()), PivotLength(arm_cyl_, rel.y()), bucket);
}

IkStatus Kinematics::JointAnglesFromCylinderLengths(const Vec3& lengths,
                                                    Vec3* theta) const noexcept {
  if (!AllFinite(lengths)) return IkStatus::kNotFinite;
  const double rel1 = PivotAngle(boom_cyl_, lengths.x());
  const double rel2 = PivotAngle(arm_cyl_, lengths.y());
  if (std::isnan(rel1) || std::isnan(rel2)) return IkStatus::kUnreachable;
  const BucketLinkage& bl = config_.bucket_linkage;
  Vec2 k, h;
  if (!(lengths.z() > 0.0) ||
      !CircleIntersection(config_.bucket_cylinder.base, lengths.z(), bl.guide_pivot,
                          bl.guide_length, k_branch_from_length_, &k) ||
      !CircleIntersection(k, bl.push_length, bucket_pivot_arm_, push_radius_, h_branch_from_k_,
                          &h)) {
    return IkStatus::kUnreachable;
  }
  const double rel3 = WrapAngle(Angle(h - bucket_pivot_arm_) - push_angle_);
  *theta = Absolute(Vec3(rel1, rel2, rel3));
  return WithinJointLimits(*theta) ? IkStatus::kOk : IkStatus::kOutsideJointLimits;
}

Vec3 Kinematics::MomentArms(const Vec3& theta) const noexcept {
  const Vec3 rel = Relative(theta);
  double bucket = kNaN;
  Vec2 k, h;
  if (LinkagePoints(rel.z(), &k, &h)) {
    // Closure |K - G| = guide, |K - H| = push with dH/drel3 = Perp(H - P3):
    //   (K - G) . dK = 0 and (K - H) . (dK - dH) = 0  =>  dK = ((K - H) . dH) / cross(K - G,
    //   K - H) * Perp(K - G).
    const Vec2 a = k - config_.bucket_linkage.guide_pivot;
    const Vec2 b = k - h;
    const Vec2 dh = Perp(h - bucket_pivot_arm_);
    const Vec2 dk = (b.dot(dh) / Cross(a, b)) * Perp(a);
    const Vec2 s = k - config_.bucket_cylinder.base;
    bucket = s.dot(dk) / s.norm();
  }
  return Vec3(PivotMomentArm(boom_cyl_, rel.x()), PivotMomentArm(arm_cyl_, rel.y()), bucket);
}

Vec3 Kinematics::JointTorquesFromCylinderForces(const Vec3& theta,
                                                const Vec3& forces) const noexcept {
  const Vec3 tau_rel = forces.cwiseProduct(MomentArms(theta));
  return Vec3(tau_rel.x() - tau_rel.y(), tau_rel.y() - tau_rel.z(), tau_rel.z());
}

}  // namespace xcv
