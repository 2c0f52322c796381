#include "xcv/bucket_angle.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "xcv/types.h"

namespace xcv {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();
// Segments narrower than this [m] are treated as vertical.
constexpr double kVerticalEps = 1e-12;
// Carving reaches this far [m] beyond the ends of a segment (round-off of the node positions).
constexpr double kCarveSlack = 1e-9;

bool Finite(double v) noexcept { return std::isfinite(v); }
bool Finite(const Vec2& v) noexcept { return std::isfinite(v.x()) && std::isfinite(v.y()); }

// y of segment a-b at x (clamped to the segment); the lower end point for a vertical segment.
double SegmentY(const Vec2& a, const Vec2& b, double x) noexcept {
  const double w = b.x() - a.x();
  if (!(std::abs(w) > kVerticalEps)) return std::min(a.y(), b.y());
  const double t = std::min(std::max((x - a.x()) / w, 0.0), 1.0);
  return a.y() + t * (b.y() - a.y());
}

// Lower chain of a triangle with vertices sorted by x: v0 -> v1 -> v2 if v1 lies below the
// segment v0-v2, else v0 -> v2.
struct LowerChain {
  Vec2 v0, v1, v2;
  bool via_mid = false;

  double At(double x) const noexcept {
    if (!via_mid) return SegmentY(v0, v2, x);
    double y = kInf;
    if (x <= v1.x()) y = std::min(y, SegmentY(v0, v1, x));
    if (x >= v1.x()) y = std::min(y, SegmentY(v1, v2, x));
    return y;
  }
};

LowerChain MakeChain(Vec2 a, Vec2 b, Vec2 c) noexcept {
  if (a.x() > b.x()) std::swap(a, b);
  if (b.x() > c.x()) std::swap(b, c);
  if (a.x() > b.x()) std::swap(a, b);
  LowerChain ch;
  ch.v0 = a;
  ch.v1 = b;
  ch.v2 = c;
  ch.via_mid = b.y() < SegmentY(a, c, b.x());
  return ch;
}

// floor(v) as an int in [lo, hi] (NaN: lo), clamped before the conversion: a grid index of a
// far-off x must not overflow an int.
int FloorIndex(double v, int lo, int hi) noexcept {
  const double f = std::floor(v);
  if (!(f >= lo)) return lo;
  return f > hi ? hi : static_cast<int>(f);
}

// The terrain seen from one tooth position: the carved grid with the tooth point inserted as
// a node (in the grid cell that holds the tooth, two straight pieces through (tooth.x, th)).
// Built once per BucketAngle call; the checks only rotate the triangle.
struct ToothView {
  const double* h = nullptr;
  int n = 0;
  double x0 = 0.0, xl = 0.0, dx = 1.0, inv_dx = 1.0;
  Vec2 tooth = Vec2::Zero();
  bool has_tooth = false;
  double th = 0.0;  // terrain at the tooth: min(tooth.y, grid height)
  double cell_lo = 0.0, cell_hi = 0.0;
  double h_lo = 0.0, h_hi = 0.0;  // grid heights at the cell ends

  ToothView(const TerrainProfile& p, const Vec2& t) noexcept
      : h(p.node_heights()),
        n(p.nodes()),
        x0(p.x0()),
        xl(p.x_last()),
        dx(p.dx()),
        inv_dx(1.0 / p.dx()),
        tooth(t) {
    if (n >= 2 && t.x() >= x0 && t.x() <= xl) {
      const int i = Cell(t.x());
      has_tooth = true;
      cell_lo = x0 + dx * i;
      cell_hi = x0 + dx * (i + 1);
      h_lo = h[i];
      h_hi = h[i + 1];
      th = std::min(t.y(), Grid(t.x()));
    }
  }
  int Cell(double x) const noexcept { return FloorIndex((x - x0) * inv_dx, 0, n - 2); }
  // Grid interpolation at x in [x0, xl].
  double Grid(double x) const noexcept {
    const int i = Cell(x);
    const double t = (x - (x0 + dx * i)) * inv_dx;
    return h[i] + t * (h[i + 1] - h[i]);
  }
  double At(double x) const noexcept {
    if (has_tooth && x >= cell_lo && x <= cell_hi) {
      if (x <= tooth.x()) {
        const double w = tooth.x() - cell_lo;
        return w > kVerticalEps ? h_lo + (x - cell_lo) / w * (th - h_lo) : th;
      }
      const double w = cell_hi - tooth.x();
      return w > kVerticalEps ? th + (x - tooth.x()) / w * (h_hi - th) : th;
    }
    return Grid(x);
  }
};

// Clearance with an early exit: returns as soon as a breakpoint is below `stop_below` (the
// value returned is then that breakpoint's clearance, not necessarily the minimum).
// `e` = (cos phi, sin phi).
double Clearance(const ToothView& g, const Vec2& e, const CollisionTriangle& tri,
                 double stop_below) noexcept {
  if (g.n < 2) return kInf;
  auto rotate = [&e](const Vec2& v) noexcept {
    return Vec2(e.x() * v.x() - e.y() * v.y(), e.y() * v.x() + e.x() * v.y());
  };
  const Vec2 heel = g.tooth + rotate(tri.heel);
  const Vec2 back = g.tooth + rotate(tri.back);
  const LowerChain chain = MakeChain(g.tooth, heel, back);
  const double x0 = g.x0, dx = g.dx;
  const double lo = std::max(chain.v0.x(), x0);
  const double hi = std::min(chain.v2.x(), g.xl);
  if (!(lo <= hi)) return kInf;

  double best = kInf;
  auto visit = [&](double x) noexcept {
    const double c = chain.At(x) - g.At(x);
    if (c < best) best = c;
    return best < stop_below;
  };
  // Heel and back first (they usually decide), then the tooth and the clipped ends.
  for (const Vec2* v : {&heel, &back, &g.tooth}) {
    if (v->x() >= lo && v->x() <= hi && visit(v->x())) return best;
  }
  if ((lo > chain.v0.x() && visit(lo)) || (hi < chain.v2.x() && visit(hi))) return best;
  // Grid nodes under the triangle: the terrain there is the node height itself, and the lower
  // chain is one straight piece per chain segment, y = c0 + c1 i at node i (a tight loop).
  const int i_lo = -FloorIndex(-(lo - x0) * g.inv_dx, 1 - g.n, 0);  // ceil, in [0, n - 1]
  const int i_hi = FloorIndex((hi - x0) * g.inv_dx, -1, g.n - 1);
  const double* h = g.h;
  auto scan = [&](const Vec2& a, const Vec2& b, int first, int last) noexcept {
    const double w = b.x() - a.x();
    if (!(w > kVerticalEps) || first > last) return false;
    const double slope = (b.y() - a.y()) / w;
    const double c1 = slope * dx;
    const double c0 = a.y() + slope * (x0 - a.x());
    // Four independent minima per block (instruction-level parallelism), exit test per block.
    int i = first;
    double m = best;
    for (; i + 3 <= last; i += 4) {
      const double y = c0 + c1 * static_cast<double>(i);
      const double d0 = y - h[i];
      const double d1 = y + c1 - h[i + 1];
      const double d2 = y + 2.0 * c1 - h[i + 2];
      const double d3 = y + 3.0 * c1 - h[i + 3];
      m = std::min(m, std::min(std::min(d0, d1), std::min(d2, d3)));
      if (m < stop_below) {
        best = m;
        return true;
      }
    }
    for (; i <= last; ++i) m = std::min(m, c0 + c1 * static_cast<double>(i) - h[i]);
    best = m;
    return best < stop_below;
  };
  if (chain.via_mid) {
    // Nodes up to v1 on v0-v1, the rest on v1-v2.
    const int i_mid = FloorIndex((chain.v1.x() - x0) * g.inv_dx, -1, i_hi);
    if (scan(chain.v0, chain.v1, i_lo, i_mid)) return best;
    scan(chain.v1, chain.v2, std::max(i_lo, i_mid + 1), i_hi);
  } else {
    scan(chain.v0, chain.v2, i_lo, i_hi);
  }
  return best;
}

bool Reachable(const Kinematics& kin, const Vec2& tooth, double phi) noexcept {
  Vec3 theta;
  return kin.Inverse(Vec3(tooth.x(), tooth.y(), phi), &theta) == IkStatus::kOk;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// TerrainProfile

bool TerrainProfile::SetGrid(double x0, double dx, int nodes) noexcept {
  nodes_ = 0;
  if (!(Finite(x0) && Finite(dx) && dx > 0.0 && nodes >= 2 && nodes <= kMaxNodes)) return false;
  // The grid's length and 1 / dx finite too: indices are computed as (x - x0) / dx.
  if (!Finite(x0 + dx * (nodes - 1)) || !Finite(dx * (nodes - 1)) || !Finite(1.0 / dx)) {
    return false;
  }
  x0_ = x0;
  dx_ = dx;
  return true;
}

bool TerrainProfile::Reset(double x0, double dx, int nodes, double height) noexcept {
  nodes_ = 0;  // empty on every failure
  if (!Finite(height) || !SetGrid(x0, dx, nodes)) return false;
  for (int i = 0; i < nodes; ++i) h_[Index(i)] = height;
  nodes_ = nodes;
  return true;
}

bool TerrainProfile::SetFromSurface(const TerrainSurface& surface, double x0, double dx,
                                    int nodes) noexcept {
  if (!SetGrid(x0, dx, nodes)) return false;
  for (int i = 0; i < nodes; ++i) {
    const double y = surface.Height(x0 + dx * i);
    if (!Finite(y)) return false;
    h_[Index(i)] = y;
  }
  nodes_ = nodes;
  return true;
}

bool TerrainProfile::SetFromSamples(const double* xs, const double* ys, int n, double x0, double dx,
                                    int nodes) noexcept {
  nodes_ = 0;  // empty on every failure
  if (xs == nullptr || ys == nullptr || n < 2 || !SetGrid(x0, dx, nodes)) return false;
  for (int k = 0; k < n; ++k) {
    if (!Finite(xs[k]) || !Finite(ys[k])) return false;
    if (k > 0 && !(xs[k] >= xs[k - 1])) return false;
  }
  // Samples k, k + 1 bracket the node with xs[k] < x <= xs[k + 1], so equal x (a vertical
  // face in the scan, or quantised returns) never divide by zero: they make a step.
  int k = 0;
  for (int i = 0; i < nodes; ++i) {
    const double x = x0 + dx * i;
    double y;
    if (x <= xs[0]) {
      y = ys[0];
    } else if (x > xs[n - 1]) {  // a node on the last x goes through the bracket (ties)
      y = ys[n - 1];
    } else {
      while (xs[k + 1] < x) ++k;
      const double t = (x - xs[k]) / (xs[k + 1] - xs[k]);
      y = ys[k] + t * (ys[k + 1] - ys[k]);
    }
    h_[Index(i)] = y;
  }
  nodes_ = nodes;
  return true;
}

bool TerrainProfile::SetNodeHeight(int i, double height) noexcept {
  if (i < 0 || i >= nodes_ || !Finite(height)) return false;
  h_[Index(i)] = height;
  return true;
}

bool TerrainProfile::Carve(const Vec2& from, const Vec2& to) noexcept {
  if (empty() || !Finite(from) || !Finite(to)) return false;
  const Vec2& a = from.x() <= to.x() ? from : to;
  const Vec2& b = from.x() <= to.x() ? to : from;
  // Widened by kCarveSlack so that a node at an end point is carved despite round-off in
  // x0 + i dx (the segment's height is held beyond its ends).
  // Clamped before the conversion: a finite x far off the grid must not overflow an int.
  const double lo = std::ceil((a.x() - kCarveSlack - x0_) / dx_);
  const double hi = std::floor((b.x() + kCarveSlack - x0_) / dx_);
  if (hi < 0.0 || lo > nodes_ - 1) return true;  // the segment lies beside the profile
  const int i_lo = lo < 0.0 ? 0 : static_cast<int>(lo);
  const int i_hi = hi > nodes_ - 1 ? nodes_ - 1 : static_cast<int>(hi);
  for (int i = i_lo; i <= i_hi; ++i) {
    const double y = SegmentY(a, b, node_x(i));
    double& h = h_[Index(i)];
    if (y < h) h = y;
  }
  return true;
}

double TerrainProfile::Height(double x) const noexcept {
  if (empty() || !(x >= x0_ && x <= x_last())) return kNaN;
  const int i = FloorIndex((x - x0_) / dx_, 0, nodes_ - 2);
  const double t = (x - node_x(i)) / dx_;
  return h_[Index(i)] + t * (h_[Index(i + 1)] - h_[Index(i)]);
}

double CutArea(const TerrainProfile& ground, const Vec2* points, std::size_t n) noexcept {
  if (points == nullptr || n < 2 || !points[0].allFinite()) return 0.0;
  auto depth = [&ground](const Vec2& p) {
    const double h = ground.Height(p.x());
    return h > p.y() ? h - p.y() : 0.0;  // NaN (off the profile): 0
  };
  double area = 0.0;
  double d_prev = depth(points[0]);
  for (std::size_t k = 1; k < n; ++k) {
    if (!points[k].allFinite()) return 0.0;
    const double d = depth(points[k]);
    area += 0.5 * (d + d_prev) * std::abs(points[k].x() - points[k - 1].x());
    d_prev = d;
  }
  return area;
}

// ---------------------------------------------------------------------------------------------
// CollisionTriangle

CollisionTriangle CollisionTriangle::FromBucket(const BucketSpec& bucket) noexcept {
  CollisionTriangle t;
  t.heel = bucket.heel - bucket.tooth;
  t.back = bucket.back - bucket.tooth;
  return t;
}

Vec2 CollisionTriangle::HeelAt(const Vec2& tooth, double phi) const noexcept {
  return tooth + Rot2(phi) * heel;
}

Vec2 CollisionTriangle::BackAt(const Vec2& tooth, double phi) const noexcept {
  return tooth + Rot2(phi) * back;
}

double CollisionTriangle::Diameter() const noexcept {
  return std::max({heel.norm(), back.norm(), (heel - back).norm()});
}

double TriangleClearance(const Vec2& tooth, double phi, const TerrainProfile& profile,
                         const CollisionTriangle& triangle) noexcept {
  if (!Finite(tooth) || !Finite(phi) || !Finite(triangle.heel) || !Finite(triangle.back)) {
    return kNaN;
  }
  return Clearance(ToothView(profile, tooth), Vec2(std::cos(phi), std::sin(phi)), triangle, -kInf);
}

// ---------------------------------------------------------------------------------------------
// Options, status names

bool BucketAngleOptions::Valid() const noexcept { return IsValid(nullptr); }

bool BucketAngleOptions::IsValid(std::string* why) const {
  auto fail = [why](const char* msg) {
    if (why != nullptr) *why = msg;
    return false;
  };
  if (!(Finite(max_angle) && max_angle > 0.0 && max_angle <= kPi)) {
    return fail("max_angle: must be in (0, pi]");
  }
  if (coarse_samples < 2 || coarse_samples > kMaxCoarseSamples) {
    return fail("coarse_samples: must be in [2, 64]");
  }
  if (bisection_steps < 0 || bisection_steps > kMaxBisectionSteps) {
    return fail("bisection_steps: must be in [0, 40]");
  }
  if (!(Finite(tolerance) && tolerance >= 0.0 && tolerance <= 0.1)) {
    return fail("tolerance: must be in [0, 0.1] m");
  }
  if (!(Finite(min_speed) && min_speed >= 0.0)) return fail("min_speed: must be finite and >= 0");
  return true;
}

const char* BucketAngleStatusName(BucketAngleStatus status) noexcept {
  switch (status) {
    case BucketAngleStatus::kOk:
      return "ok";
    case BucketAngleStatus::kNoClearAngle:
      return "no_clear_angle";
    case BucketAngleStatus::kNoReachableAngle:
      return "no_reachable_angle";
    case BucketAngleStatus::kOutsideProfile:
      return "outside_profile";
    case BucketAngleStatus::kHeld:
      return "held";
    case BucketAngleStatus::kNotFinite:
      return "not_finite";
    case BucketAngleStatus::kInvalidInput:
      return "invalid_input";
  }
  return "unknown";
}

// ---------------------------------------------------------------------------------------------
// The search

BucketAngleResult BucketAngle(const Vec2& tooth, const Vec2& velocity, double last_phi,
                              const TerrainProfile& profile, const CollisionTriangle& triangle,
                              const BucketAngleOptions& options, const Kinematics* kin) noexcept {
  BucketAngleResult r;
  r.phi = last_phi;
  r.alpha = kNaN;
  r.alpha_clear = kNaN;
  r.clearance = kNaN;
  if (!Finite(tooth) || !Finite(velocity)) {
    r.status = BucketAngleStatus::kNotFinite;
    return r;
  }
  if (profile.empty() || !options.Valid() || !Finite(triangle.heel) || !Finite(triangle.back)) {
    r.status = BucketAngleStatus::kInvalidInput;
    return r;
  }
  const double speed = velocity.norm();
  if (!(speed >= options.min_speed) || speed == 0.0) {
    r.status = Finite(last_phi) ? BucketAngleStatus::kHeld : BucketAngleStatus::kNotFinite;
    return r;
  }
  const double heading = std::atan2(velocity.y(), velocity.x());
  const ToothView view(profile, tooth);
  const double neg_tol = -options.tolerance;
  const int n = options.coarse_samples;
  const double step = options.max_angle / static_cast<double>(n - 1);

  // A candidate alpha with e = (cos, sin) of heading + alpha. The coarse samples are reached by
  // rotating with the step, the bisection midpoints by normalising the sum of the two end
  // vectors (exact for the half angle of an interval below pi), so a search costs two sincos.
  struct Candidate {
    double alpha;
    Vec2 e;
  };
  const Vec2 e0(std::cos(heading), std::sin(heading));
  const Vec2 u_step(std::cos(step), std::sin(step));
  auto rotate = [](const Vec2& e, const Vec2& u) noexcept {
    return Vec2(e.x() * u.x() - e.y() * u.y(), e.y() * u.x() + e.x() * u.y());
  };
  auto direct = [heading](double alpha) noexcept {
    return Candidate{alpha, Vec2(std::cos(heading + alpha), std::sin(heading + alpha))};
  };

  double last_clearance = kNaN;  // of the last check
  auto clear = [&](const Candidate& c) noexcept {
    ++r.checks;
    last_clearance = Clearance(view, c.e, triangle, neg_tol);
    return last_clearance >= neg_tol;
  };
  auto reachable = [&](const Candidate& c) noexcept {
    ++r.ik_calls;
    return Reachable(*kin, tooth, heading + c.alpha);
  };
  // Smallest alpha >= sample(k_begin) for which ok holds, given that it does not hold at
  // `below` (< sample(k_begin)) unless k_begin == 0; alpha NaN if no sample holds. A feasible
  // check ran to the end, so its clearance is the full minimum: kept for the answer.
  double answer_clearance = kNaN;
  auto search = [&](int k_begin, const Candidate& below, auto&& ok) noexcept {
    Candidate prev = below;
    Candidate cur{0.0, e0};
    for (int k = 0; k < n; ++k) {
      if (k > 0) {
        if (k > k_begin) prev = cur;
        cur.alpha = k == n - 1 ? options.max_angle : step * static_cast<double>(k);
        cur.e = rotate(cur.e, u_step);
      }
      if (k < k_begin || !ok(cur)) continue;
      answer_clearance = last_clearance;
      if (k == 0) return cur;
      Candidate lo = prev, hi = cur;
      for (int it = 0; it < options.bisection_steps; ++it) {
        const Candidate mid{0.5 * (lo.alpha + hi.alpha), (lo.e + hi.e).normalized()};
        if (ok(mid)) {
          hi = mid;
          answer_clearance = last_clearance;
        } else {
          lo = mid;
        }
      }
      return hi;
    }
    return Candidate{kNaN, e0};
  };

  // Pass 1: terrain only.
  const Candidate first_clear = search(0, Candidate{0.0, e0}, clear);
  const double alpha_clear = first_clear.alpha;
  r.alpha_clear = alpha_clear;
  double alpha;
  if (!Finite(alpha_clear)) {
    r.status = BucketAngleStatus::kNoClearAngle;
    alpha = options.max_angle;
    if (kin != nullptr) {
      for (int k = n - 1; k >= 0; --k) {
        const double a = k == n - 1 ? options.max_angle : step * static_cast<double>(k);
        if (reachable(direct(a))) {
          alpha = a;
          break;
        }
      }
    }
  } else if (kin == nullptr || reachable(first_clear)) {
    r.status = BucketAngleStatus::kOk;
    alpha = alpha_clear;
  } else {
    // Pass 2: clear and reachable, from alpha_clear upward.
    int k_begin = static_cast<int>(std::ceil(alpha_clear / step));
    if (k_begin < n && step * static_cast<double>(k_begin) <= alpha_clear) ++k_begin;
    auto clear_and_reachable = [&](const Candidate& c) noexcept {
      return reachable(c) && clear(c);
    };
    const double alpha_ok =
        k_begin < n ? search(k_begin, first_clear, clear_and_reachable).alpha : kNaN;
    if (Finite(alpha_ok)) {
      r.status = BucketAngleStatus::kOk;
      alpha = alpha_ok;
    } else {
      r.status = BucketAngleStatus::kNoReachableAngle;
      alpha = alpha_clear;
    }
  }
  if (r.status == BucketAngleStatus::kOk &&
      (tooth.x() < profile.x0() || tooth.x() > profile.x_last())) {
    r.status = BucketAngleStatus::kOutsideProfile;
  }
  r.alpha = alpha;
  double phi = heading + alpha;
  phi = Finite(last_phi) ? last_phi + WrapAngle(phi - last_phi) : WrapAngle(phi);
  r.phi = phi;
  r.clearance = r.status == BucketAngleStatus::kOk || r.status == BucketAngleStatus::kOutsideProfile
                    ? answer_clearance
                    : Clearance(view, direct(alpha).e, triangle, -kInf);
  return r;
}

bool NearestReachablePhi(const Kinematics& kin, const Vec2& tooth, double phi,
                         const ReachablePhiSearch& search, double* phi_out,
                         Vec3* theta) noexcept {
  if (!Finite(tooth) || !std::isfinite(phi) || !(search.step > 0.0) ||
      !(search.resolution > 0.0) || !std::isfinite(search.step)) {
    return false;
  }
  Vec3 th;
  auto ok = [&](double p) noexcept {
    return kin.Inverse(Vec3(tooth.x(), tooth.y(), p), &th) == IkStatus::kOk;
  };
  if (ok(phi)) {
    *phi_out = phi;
    *theta = th;
    return true;
  }
  for (int k = 1; k <= ReachablePhiSearch::kMaxSteps; ++k) {
    for (const double side : {-1.0, 1.0}) {
      double good = phi + side * search.step * static_cast<double>(k);
      if (!ok(good)) continue;
      Vec3 th_good = th;
      // Bisect (bad, good] toward phi: the reachable boundary nearest phi on this side.
      double bad = phi + side * search.step * static_cast<double>(k - 1);
      for (int it = 0; it < 64 && std::abs(good - bad) > search.resolution; ++it) {
        const double mid = 0.5 * (good + bad);
        if (ok(mid)) {
          good = mid;
          th_good = th;
        } else {
          bad = mid;
        }
      }
      *phi_out = good;
      *theta = th_good;
      return true;
    }
  }
  return false;
}

bool ArmRelativePhi(const Kinematics& kin, const Vec2& tooth, double arm_relative,
                    double phi_guess, double* phi) noexcept {
  if (!Finite(tooth) || !std::isfinite(arm_relative) || !std::isfinite(phi_guess)) return false;
  // Residual r(p) = p - th2(p) - arm_relative, wrapped; false where (tooth, p) has no inverse.
  auto residual = [&](double p, double* r) noexcept {
    Vec3 th;
    const IkStatus st = kin.Inverse(Vec3(tooth.x(), tooth.y(), p), &th);
    if (st != IkStatus::kOk && st != IkStatus::kOutsideJointLimits) return false;
    *r = WrapAngle(p - th.y() - arm_relative);
    return true;
  };
  constexpr double kH = 1e-6;  // finite-difference step of the derivative [rad]
  double p = phi_guess, r = 0.0;
  if (!residual(p, &r)) return false;
  for (int it = 0; it < ArmRelativeSearch::kMaxIterations; ++it) {
    if (std::abs(r) <= ArmRelativeSearch::kTolerance) {
      *phi = p;
      return true;
    }
    // Newton on r with a one-sided difference (dr/dphi is 1 - dth2/dphi, about 1.5 on the
    // shipped machine), backtracking while the step leaves the reach or does not reduce |r|.
    double rh = 0.0, slope = 1.0;
    if (residual(p + kH, &rh)) {
      slope = (rh - r) / kH;
    } else if (residual(p - kH, &rh)) {
      slope = (r - rh) / kH;
    }
    if (!(std::abs(slope) > 1e-3) || !std::isfinite(slope)) slope = 1.0;
    double step = -r / slope, next = r;
    int half = 0;
    while (!(residual(p + step, &next) && std::abs(next) < std::abs(r))) {
      if (++half == ArmRelativeSearch::kMaxHalvings) return false;
      step *= 0.5;
    }
    p += step;
    r = next;
  }
  return false;
}

}  // namespace xcv
