#include "xcv/sim/soil.h"

#include <algorithm>
#include <cmath>

#include "xcv/types.h"

namespace xcv::sim {
namespace {

constexpr double kDeg = SoilParams::kDegree;
// Smallest distance kept from the ends of the admissible beta interval [rad].
constexpr double kBetaMargin = 1e-6;
constexpr int kBetaScan = 32;
constexpr int kGoldenSteps = 60;
// The wedge must close with this much to spare at the largest rake angle [rad].
constexpr double kWedgeMargin = 10.0 * kDeg;
// Surface sampled this many grid cells ahead of the tooth (ahead of anything this pass cut).
constexpr double kLookaheadCells = 1.5;
// Spilled soil is spread behind the tooth over at least this length [m].
constexpr double kMinSpillSpan = 0.3;

double Cross(const Vec2& a, const Vec2& b) noexcept { return a.x() * b.y() - a.y() * b.x(); }

// P / (d w) at failure angle beta (the quantity minimised over beta).
double UnitForce(const SoilParams& s, double gamma_d, double alpha, double beta) noexcept {
  const FeeFactors n = McKyesFactors(alpha, beta, s.friction_angle, s.tool_friction_angle);
  return gamma_d * n.n_gamma + s.cohesion * n.n_c + s.surcharge * n.n_q + s.adhesion * n.n_ca;
}

// Closest point to `c` on the boundary of the triangle (a, b, d); sets *inside if c lies in it.
Vec2 ClosestOnTriangle(const Vec2& c, const Vec2& a, const Vec2& b, const Vec2& d,
                       bool* inside) noexcept {
  const Vec2* v[3] = {&a, &b, &d};
  Vec2 best = a;
  double best_d2 = (c - a).squaredNorm();
  double s[3];
  for (int i = 0; i < 3; ++i) {
    const Vec2& p = *v[i];
    const Vec2& q = *v[(i + 1) % 3];
    const Vec2 e = q - p;
    const double len2 = e.squaredNorm();
    const double t = len2 > 0.0 ? std::clamp((c - p).dot(e) / len2, 0.0, 1.0) : 0.0;
    const Vec2 x = p + t * e;
    const double d2 = (c - x).squaredNorm();
    if (d2 < best_d2) {
      best_d2 = d2;
      best = x;
    }
    s[i] = Cross(e, c - p);
  }
  *inside =
      (s[0] >= 0.0 && s[1] >= 0.0 && s[2] >= 0.0) || (s[0] <= 0.0 && s[1] <= 0.0 && s[2] <= 0.0);
  return best;
}

}  // namespace

SoilParams SoilParams::Sand() noexcept {
  SoilParams s;
  s.density = 1700.0;
  s.cohesion = 0.0;
  s.friction_angle = 35.0 * kDeg;
  s.tool_friction_angle = 22.0 * kDeg;
  s.adhesion = 0.0;
  s.surcharge = 0.0;
  s.penetration_stiffness = 1.0e5;
  return s;
}

SoilParams SoilParams::Loam() noexcept { return SoilParams(); }

SoilParams SoilParams::Clay() noexcept {
  SoilParams s;
  s.density = 1900.0;
  s.cohesion = 40.0e3;
  s.friction_angle = 15.0 * kDeg;
  s.tool_friction_angle = 10.0 * kDeg;
  s.adhesion = 15.0e3;
  s.surcharge = 0.0;
  s.penetration_stiffness = 2.5e5;
  return s;
}

bool SoilParams::IsValid(std::string* why) const {
  auto fail = [why](const char* m) {
    if (why != nullptr) *why = m;
    return false;
  };
  const double all[] = {density,
                        cohesion,
                        friction_angle,
                        tool_friction_angle,
                        adhesion,
                        surcharge,
                        penetration_stiffness,
                        velocity_scale,
                        min_rake,
                        max_rake,
                        gravity};
  for (double v : all) {
    if (!std::isfinite(v)) return fail("soil: every value must be finite");
  }
  if (!(density > 0.0)) return fail("soil.density: must be > 0");
  if (cohesion < 0.0) return fail("soil.cohesion: must be >= 0");
  if (!(friction_angle >= 0.0 && friction_angle < 60.0 * kDeg)) {
    return fail("soil.friction_angle: must be in [0, 60) deg");
  }
  if (!(tool_friction_angle >= 0.0 && tool_friction_angle < 45.0 * kDeg)) {
    return fail("soil.tool_friction_angle: must be in [0, 45) deg");
  }
  if (adhesion < 0.0) return fail("soil.adhesion: must be >= 0");
  if (adhesion > cohesion) return fail("soil.adhesion: must be <= cohesion");
  if (surcharge < 0.0) return fail("soil.surcharge: must be >= 0");
  if (penetration_stiffness < 0.0) return fail("soil.penetration_stiffness: must be >= 0");
  if (!(velocity_scale > 0.0)) return fail("soil.velocity_scale: must be > 0");
  if (!(min_rake > 0.0) || !(max_rake >= min_rake)) {
    return fail("soil.min_rake/max_rake: need 0 < min_rake <= max_rake");
  }
  if (max_rake + friction_angle + tool_friction_angle > kPi - kWedgeMargin) {
    return fail(
        "soil.max_rake: max_rake + friction_angle + tool_friction_angle must be <= 170 deg");
  }
  if (!(gravity > 0.0)) return fail("soil.gravity: must be > 0");
  return true;
}

FeeFactors McKyesFactors(double alpha, double beta, double phi, double delta) noexcept {
  const double cot_a = std::cos(alpha) / std::sin(alpha);
  const double cot_b = std::cos(beta) / std::sin(beta);
  const double cot_bp = std::cos(beta + phi) / std::sin(beta + phi);
  const double den = std::cos(alpha + delta) + std::sin(alpha + delta) * cot_bp;
  FeeFactors n;
  n.n_gamma = (cot_a + cot_b) / (2.0 * den);
  n.n_c = (1.0 + cot_b * cot_bp) / den;
  n.n_q = (cot_a + cot_b) / den;
  n.n_ca = (1.0 - cot_a * cot_bp) / den;
  return n;
}

FeeResult SolveFee(const SoilParams& soil, double depth, double width, double alpha) noexcept {
  FeeResult r;
  r.alpha = alpha;
  const double phi = soil.friction_angle, delta = soil.tool_friction_angle;
  const double beta_max = kPi - alpha - delta - phi;
  if (!(alpha > 0.0 && alpha < kPi) || !(beta_max > 4.0 * kBetaMargin)) return r;
  r.valid = true;
  if (!(depth > 0.0) || !(width > 0.0)) return r;
  const double gamma_d = soil.density * soil.gravity * depth;
  // Scan, then golden-section search in the bracket around the best scan point.
  const double lo = kBetaMargin, hi = beta_max - kBetaMargin;
  const double step = (hi - lo) / double(kBetaScan - 1);
  int best = 0;
  double best_f = UnitForce(soil, gamma_d, alpha, lo);
  for (int i = 1; i < kBetaScan; ++i) {
    const double f = UnitForce(soil, gamma_d, alpha, lo + step * double(i));
    if (f < best_f) {
      best_f = f;
      best = i;
    }
  }
  double a = lo + step * double(std::max(best - 1, 0));
  double b = lo + step * double(std::min(best + 1, kBetaScan - 1));
  constexpr double kInvPhi = 0.6180339887498948482;
  double x1 = b - kInvPhi * (b - a), x2 = a + kInvPhi * (b - a);
  double f1 = UnitForce(soil, gamma_d, alpha, x1), f2 = UnitForce(soil, gamma_d, alpha, x2);
  for (int k = 0; k < kGoldenSteps; ++k) {
    if (f1 <= f2) {
      b = x2;
      x2 = x1;
      f2 = f1;
      x1 = b - kInvPhi * (b - a);
      f1 = UnitForce(soil, gamma_d, alpha, x1);
    } else {
      a = x1;
      x1 = x2;
      f1 = f2;
      x2 = a + kInvPhi * (b - a);
      f2 = UnitForce(soil, gamma_d, alpha, x2);
    }
  }
  double beta = 0.5 * (a + b);
  double f = UnitForce(soil, gamma_d, alpha, beta);
  if (best_f < f) {  // the scan point itself (only if the minimum sits at an end)
    beta = lo + step * double(best);
    f = best_f;
  }
  r.beta = beta;
  r.n = McKyesFactors(alpha, beta, phi, delta);
  r.p = f * depth * width;
  const double adhesion_force = soil.adhesion * depth * width;  // C_a sin(alpha)
  r.horizontal = r.p * std::sin(alpha + delta) + adhesion_force * std::cos(alpha) / std::sin(alpha);
  r.vertical = r.p * std::cos(alpha + delta) - adhesion_force;
  return r;
}

Status SoilModel::Make(Terrain* terrain, const BucketSpec& bucket, const SoilParams& soil,
                       const std::vector<Obstacle>& obstacles, SoilModel* out) {
  auto bad = [](const std::string& m) { return Status::Error(StatusCode::kInvalidArgument, m); };
  if (terrain == nullptr) return bad("soil model: terrain must not be null");
  if (out == nullptr) return bad("soil model: out must not be null");
  std::string why;
  if (!soil.IsValid(&why)) return bad(why);
  if (!std::isfinite(bucket.width) || !(bucket.width > 0.0)) {
    return bad("bucket.width: must be > 0");
  }
  if (!std::isfinite(bucket.rated_capacity) || !(bucket.rated_capacity > 0.0)) {
    return bad("bucket.rated_capacity: must be > 0");
  }
  for (std::size_t i = 0; i < obstacles.size(); ++i) {
    const Obstacle& o = obstacles[i];
    const std::string where = "obstacles[" + std::to_string(i) + "]";
    if (!o.center.allFinite()) return bad(where + ".center: must be finite");
    if (!std::isfinite(o.radius) || !(o.radius > 0.0)) return bad(where + ".radius: must be > 0");
    if (!std::isfinite(o.stiffness) || !(o.stiffness > 0.0)) {
      return bad(where + ".stiffness: must be > 0");
    }
    if (!std::isfinite(o.damping) || o.damping < 0.0) {
      return bad(where + ".damping: must be >= 0");
    }
  }
  SoilModel m;
  m.terrain_ = terrain;
  m.bucket_ = bucket;
  m.soil_ = soil;
  m.obstacles_ = obstacles;
  *out = std::move(m);
  return Status::Ok();
}

double SoilModel::Dump() noexcept {
  const double v = fill_;
  dumped_total_ += v;
  fill_ = 0.0;
  return v;
}

BucketWrench SoilModel::Update(const BucketState& state, double /*dt*/) noexcept {
  last_ = SoilForces();
  BucketWrench w;
  if (terrain_ == nullptr) return w;
  const bool finite = state.tooth.allFinite() && state.tooth_velocity.allFinite() &&
                      state.pivot.allFinite() && state.pivot_velocity.allFinite() &&
                      std::isfinite(state.phi) && std::isfinite(state.phi_rate) &&
                      state.tooth_point.allFinite() && state.heel_point.allFinite() &&
                      state.back_point.allFinite();
  if (!finite) return w;

  const TerrainSpec& ts = terrain_->spec();
  const Vec2 tooth = state.tooth;
  const Vec2 centroid = (state.tooth_point + state.heel_point + state.back_point) / 3.0;
  last_.centroid = centroid;
  w.point = centroid;

  // 1. Cut along the tooth path, fill the bucket, spill the excess behind the tooth.
  if (has_prev_) {
    const double area = terrain_->CutToSegment(prev_tooth_, tooth);
    if (area > 0.0) {
      const double volume = area * ts.cut_width;
      cut_total_ += volume;
      fill_ += volume;
      if (fill_ > bucket_.rated_capacity) {
        const double spill = fill_ - bucket_.rated_capacity;
        fill_ = bucket_.rated_capacity;
        // Behind = opposite to the tooth's displacement; over the bucket's extent there.
        const double back = tooth.x() >= prev_tooth_.x() ? -1.0 : 1.0;
        // At least two grid cells beyond the offset, so Deposit always finds grid points.
        double span = 2.0 * ts.dx + std::max(kMinSpillSpan, 2.0 * ts.dx);
        for (const Vec2* p : {&state.tooth_point, &state.heel_point, &state.back_point}) {
          span = std::max(span, back * (p->x() - tooth.x()));
        }
        double x0 = tooth.x() + back * 2.0 * ts.dx, x1 = tooth.x() + back * span;
        if (x0 > x1) std::swap(x0, x1);
        const double len = std::min(x1 - x0, ts.x_max - ts.x_min);
        x0 = std::clamp(x0, ts.x_min, ts.x_max - len);
        x1 = x0 + len;
        terrain_->Deposit(x0, x1, spill / ts.cut_width);
        spilled_total_ += spill;
      }
    }
  }
  prev_tooth_ = tooth;
  has_prev_ = true;

  // 2. Cutting resistance (FEE) at the tooth. Travel direction = sign of v_x; the surface is
  // sampled ahead of the tooth, beyond the cells this pass has lowered.
  const double v0 = soil_.velocity_scale;
  const double vx = state.tooth_velocity.x();
  const double s = vx > 0.0 ? 1.0 : -1.0;
  const double ahead = kLookaheadCells * ts.dx;
  const double d_cut = terrain_->Height(tooth.x() + s * ahead) - tooth.y();
  last_.cut_depth = d_cut;
  const double ramp = std::abs(vx) / std::sqrt(vx * vx + v0 * v0);
  last_.velocity_factor = ramp;
  if (d_cut > 0.0) {
    // Blade = tooth -> pivot (direction phi + pi); alpha measured from the reversed travel
    // direction (-s, 0) toward +y.
    const Vec2 blade(-std::cos(state.phi), -std::sin(state.phi));
    const double alpha =
        std::clamp(std::atan2(blade.y(), -s * blade.x()), soil_.min_rake, soil_.max_rake);
    last_.fee = SolveFee(soil_, d_cut, bucket_.width, alpha);
    if (last_.fee.valid) {
      last_.cutting = ramp * Vec2(-s * last_.fee.horizontal, -last_.fee.vertical);
    }
  }

  // 3. Penetration resistance for motion into the soil (vertical), depth from both sides.
  const double d_pen =
      std::max(terrain_->Height(tooth.x() - ahead), terrain_->Height(tooth.x() + ahead)) -
      tooth.y();
  last_.penetration_depth = d_pen;
  const double v_in = -state.tooth_velocity.y();
  if (d_pen > 0.0 && v_in > 0.0) {
    const double pen_ramp = v_in / std::sqrt(v_in * v_in + v0 * v0);
    last_.penetration = Vec2(0.0, soil_.penetration_stiffness * d_pen * bucket_.width * pen_ramp);
  }

  // 4. Weight of the soil in the bucket, at the triangle centroid.
  last_.weight = Vec2(0.0, -soil_.density * soil_.gravity * fill_);

  // 5. Obstacles: penalty contact with the collision triangle.
  double moment = Cross(tooth - centroid, last_.cutting + last_.penetration);
  for (std::size_t i = 0; i < obstacles_.size(); ++i) {
    const Obstacle& o = obstacles_[i];
    bool inside = false;
    const Vec2 q =
        ClosestOnTriangle(o.center, state.tooth_point, state.heel_point, state.back_point, &inside);
    const Vec2 diff = q - o.center;
    const double dist = diff.norm();
    const double pen = inside ? o.radius + dist : o.radius - dist;
    if (!(pen > 0.0)) continue;
    // Direction of the force on the bucket: away from the obstacle.
    Vec2 n;
    if (dist > 1e-12) {
      n = inside ? Vec2(-diff / dist) : Vec2(diff / dist);
    } else {
      n = (centroid - o.center).normalized();
      if (!n.allFinite()) n = Vec2(0.0, 1.0);
    }
    const Vec2 vq = state.pivot_velocity + state.phi_rate * Perp(q - state.pivot);
    const double f = std::max(0.0, o.stiffness * pen - o.damping * vq.dot(n));
    const Vec2 force = f * n;
    last_.obstacle += force;
    moment += Cross(q - centroid, force);
    last_.contact = true;
    if (pen > last_.obstacle_penetration) {
      last_.obstacle_penetration = pen;
      last_.contact_obstacle = static_cast<int>(i);
    }
  }

  last_.total = last_.cutting + last_.penetration + last_.weight + last_.obstacle;
  last_.moment = moment;  // the weight acts at the centroid: no moment

  // 6. One force on the line of action of the resultant, nearest the centroid.
  w.force = last_.total;
  const double f2 = w.force.squaredNorm();
  if (f2 > 0.0) {
    Vec2 lever = (moment / f2) * Vec2(w.force.y(), -w.force.x());
    const double len = lever.norm();
    if (len > kMaxLever) lever *= kMaxLever / len;
    w.point = centroid + lever;
  }
  return w;
}

}  // namespace xcv::sim
