// Tests of the soil model against independent values: Rankine's passive earth pressure, a
// force balance of the failure wedge written from its geometry (not from McKyes' closed forms)
// minimised by brute force, hand computations, grid volumes and the penalty law.
#include "xcv/sim/soil.h"

#include <cmath>
#include <cstdio>
#include <limits>
#include <vector>

#include <Eigen/QR>
#include <gtest/gtest.h>

#include "support/shipped_machine.h"

#include "xcv/machine_config.h"
#include "xcv/sim/terrain.h"
#include "xcv/types.h"

#include "support/alloc_guard.h"

namespace xcv::sim {
namespace {

constexpr double kDeg = kPi / 180.0;

// Independent wedge solution: McKyes' 2-D wedge (tip at the origin, travel +x, blade leaning
// back at alpha, failure plane forward at beta) in equilibrium, solved as a 2x2 linear system
// for the blade's normal force N and the failure plane's normal force from the force vectors.
struct Balance {
  double p = 0.0;  // blade resultant (normal + friction) [N]
  double h = 0.0;  // horizontal force on the blade, against the travel [N]
  double v = 0.0;  // vertical force on the blade, down positive [N]
};

Balance WedgeBalance(const SoilParams& s, double d, double w, double alpha, double beta) {
  const Vec2 a(0.0, 0.0), b(-d / std::tan(alpha), d), c(d / std::tan(beta), d);
  const Vec2 centroid = (a + b + c) / 3.0;
  const double area = 0.5 * std::abs((b - a).x() * (c - a).y() - (b - a).y() * (c - a).x());
  const double lb = (b - a).norm(), lf = (c - a).norm();
  const Vec2 tb = (b - a) / lb, tf = (c - a) / lf;
  Vec2 nb = Perp(tb), nf = Perp(tf);
  if (nb.dot(centroid - a) < 0) nb = -nb;  // from the blade into the wedge
  if (nf.dot(centroid - a) < 0) nf = -nf;  // from the ground into the wedge
  // The wedge slides up the blade (+tb) and along the failure plane (+tf): friction, adhesion
  // and cohesion on the wedge act along -tb / -tf.
  const Vec2 gravity(0.0, -s.density * s.gravity * area * w);
  const Vec2 surcharge(0.0, -s.surcharge * (c - b).norm() * w);
  const Vec2 adhesion = -s.adhesion * lb * w * tb;
  const Vec2 cohesion = -s.cohesion * lf * w * tf;
  const Vec2 blade_dir = nb - std::tan(s.tool_friction_angle) * tb;
  const Vec2 ground_dir = nf - std::tan(s.friction_angle) * tf;
  Mat2 m;
  m.col(0) = blade_dir;
  m.col(1) = ground_dir;
  const Vec2 x = m.colPivHouseholderQr().solve(-(gravity + surcharge + adhesion + cohesion));
  const Vec2 on_blade = -(x(0) * blade_dir + adhesion);  // soil force on the blade
  Balance r;
  r.p = x(0) * blade_dir.norm();
  r.h = -on_blade.x();
  r.v = -on_blade.y();
  return r;
}

// Brute-force minimum over beta on a grid of n points of the admissible interval.
Balance BruteForceMin(const SoilParams& s, double d, double w, double alpha, int n,
                      double* beta_min) {
  const double hi = kPi - alpha - s.friction_angle - s.tool_friction_angle;
  Balance best;
  best.p = std::numeric_limits<double>::infinity();
  for (int i = 1; i < n; ++i) {
    const double beta = hi * double(i) / double(n);
    const Balance b = WedgeBalance(s, d, w, alpha, beta);
    if (b.p < best.p) {
      best = b;
      *beta_min = beta;
    }
  }
  return best;
}

double PassiveCoefficient(double phi) { return std::pow(std::tan(kPi / 4 + phi / 2), 2); }

BucketSpec Bucket() { return testing::ShippedMachine().bucket; }

Terrain FlatTerrain() {
  TerrainSpec spec;
  spec.ground_level = 0.0;
  spec.slope = 0.0;
  spec.pit_depth = 0.0;
  spec.roughness = 0.0;
  spec.lateral = 0.0;
  spec.x_min = 0.0;
  spec.x_max = 16.0;
  spec.dx = 0.02;
  spec.cut_width = 1.6;
  Terrain t;
  const Status st = Terrain::Make(spec, &t);
  EXPECT_TRUE(st.ok()) << st.ToString();
  return t;
}

// The bucket with its tooth at `tooth`, angle `phi`, translating at `v` (no rotation).
BucketState Pose(const BucketSpec& b, const Vec2& tooth, double phi, const Vec2& v) {
  BucketState s;
  s.tooth = tooth;
  s.phi = phi;
  s.pivot = tooth - b.length * Vec2(std::cos(phi), std::sin(phi));
  const Mat2 r = Rot2(phi);
  s.tooth_point = s.pivot + r * b.tooth;
  s.heel_point = s.pivot + r * b.heel;
  s.back_point = s.pivot + r * b.back;
  s.tooth_velocity = v;
  s.pivot_velocity = v;
  return s;
}

// Digging pose: tooth 60 deg below the horizontal, pointing at the machine; heel above the
// tooth path. Rake angle (tooth -> pivot against the reversed travel) = 60 deg.
constexpr double kDigPhi = -120.0 * kDeg;

SoilModel MakeModel(Terrain* t, const SoilParams& s, const std::vector<Obstacle>& obs = {},
                    const BucketSpec* bucket = nullptr) {
  SoilModel m;
  const Status st = SoilModel::Make(t, bucket != nullptr ? *bucket : Bucket(), s, obs, &m);
  EXPECT_TRUE(st.ok()) << st.ToString();
  return m;
}

// ---------------------------------------------------------------- parameters

TEST(SoilParams, PresetsAreValidAndBadValuesNamed) {
  std::string why;
  EXPECT_TRUE(SoilParams::Sand().IsValid(&why)) << why;
  EXPECT_TRUE(SoilParams::Loam().IsValid(&why)) << why;
  EXPECT_TRUE(SoilParams::Clay().IsValid(&why)) << why;
  SoilParams s = SoilParams::Loam();
  s.density = 0.0;
  EXPECT_FALSE(s.IsValid(&why));
  EXPECT_NE(why.find("soil.density"), std::string::npos) << why;
  s = SoilParams::Loam();
  s.cohesion = std::nan("");
  EXPECT_FALSE(s.IsValid(&why));
  EXPECT_NE(why.find("finite"), std::string::npos) << why;
  s = SoilParams::Loam();
  s.max_rake = 130 * kDeg;  // 130 + 30 + 20 > 170
  EXPECT_FALSE(s.IsValid(&why));
  EXPECT_NE(why.find("soil.max_rake"), std::string::npos) << why;
  s = SoilParams::Loam();
  s.adhesion = 2 * s.cohesion;
  EXPECT_FALSE(s.IsValid(&why));
  EXPECT_NE(why.find("soil.adhesion"), std::string::npos) << why;
  s = SoilParams::Loam();
  s.velocity_scale = 0.0;
  EXPECT_FALSE(s.IsValid(nullptr));
}

TEST(SoilModel, MakeRejectsBadInput) {
  Terrain t = FlatTerrain();
  SoilModel m;
  EXPECT_FALSE(SoilModel::Make(nullptr, Bucket(), SoilParams::Loam(), {}, &m).ok());
  BucketSpec b = Bucket();
  b.rated_capacity = 0.0;
  Status st = SoilModel::Make(&t, b, SoilParams::Loam(), {}, &m);
  EXPECT_FALSE(st.ok());
  EXPECT_NE(st.message().find("bucket.rated_capacity"), std::string::npos) << st.message();
  Obstacle o;
  o.radius = -1.0;
  st = SoilModel::Make(&t, Bucket(), SoilParams::Loam(), {Obstacle(), o}, &m);
  EXPECT_FALSE(st.ok());
  EXPECT_NE(st.message().find("obstacles[1].radius"), std::string::npos) << st.message();
  // An inert (default) model returns nothing.
  SoilModel inert;
  const BucketWrench w = inert.Update(Pose(Bucket(), Vec2(5, -0.5), kDigPhi, Vec2(-1, 0)), 1e-3);
  EXPECT_EQ(w.force, Vec2::Zero());
}

// ---------------------------------------------------------------- N-factors

// McKyes' closed forms against the independent wedge force balance, at fixed beta.
TEST(Fee, ClosedFormsMatchWedgeForceBalance) {
  SoilParams s = SoilParams::Loam();
  s.surcharge = 4e3;
  const double d = 0.45, w = 1.3;
  for (double alpha_deg : {25.0, 45.0, 60.0, 90.0, 100.0}) {
    const double alpha = alpha_deg * kDeg;
    const double hi = kPi - alpha - s.friction_angle - s.tool_friction_angle;
    for (double frac : {0.1, 0.3, 0.5, 0.7, 0.9}) {
      const double beta = frac * hi;
      const FeeFactors n = McKyesFactors(alpha, beta, s.friction_angle, s.tool_friction_angle);
      const double p = (s.density * s.gravity * d * d * n.n_gamma + s.cohesion * d * n.n_c +
                        s.surcharge * d * n.n_q + s.adhesion * d * n.n_ca) *
                       w;
      const Balance b = WedgeBalance(s, d, w, alpha, beta);
      EXPECT_NEAR(p, b.p, 1e-10 * std::abs(b.p)) << alpha_deg << " " << beta;
    }
  }
}

// Vertical smooth blade (alpha = 90, delta = 0, c_a = 0): Rankine's passive state. The
// minimum is at beta = 45 deg - phi/2 with N_gamma = Kp/2, N_c = 2 sqrt(Kp), N_q = Kp,
// Kp = tan^2(45 deg + phi/2), and P = (gamma d^2 Kp/2 + 2 c d sqrt(Kp) + q d Kp) w.
TEST(Fee, VerticalSmoothBladeIsRankinePassive) {
  for (double phi_deg : {0.0, 10.0, 20.0, 30.0, 40.0}) {
    SoilParams s;
    s.friction_angle = phi_deg * kDeg;
    s.tool_friction_angle = 0.0;
    s.adhesion = 0.0;
    s.cohesion = 12e3;
    s.surcharge = 5e3;
    s.density = 1850.0;
    const double d = 0.4, w = 1.55;
    const FeeResult r = SolveFee(s, d, w, 90 * kDeg);
    ASSERT_TRUE(r.valid);
    const double kp = PassiveCoefficient(s.friction_angle);
    EXPECT_NEAR(r.beta, 45 * kDeg - s.friction_angle / 2, 2e-6) << phi_deg;
    EXPECT_NEAR(r.n.n_gamma, kp / 2, 1e-9 * kp) << phi_deg;
    EXPECT_NEAR(r.n.n_c, 2 * std::sqrt(kp), 1e-9 * kp) << phi_deg;
    EXPECT_NEAR(r.n.n_q, kp, 1e-9 * kp) << phi_deg;
    EXPECT_NEAR(r.n.n_ca, std::tan(r.beta + s.friction_angle), 1e-12) << phi_deg;
    // Hand computation: 0.5 * 1850 * 9.81 * 0.4^2 * Kp + 2 * 12e3 * 0.4 * sqrt(Kp) + 5e3 * 0.4 Kp.
    const double hand =
        (0.5 * 1850.0 * 9.81 * 0.16 * kp + 2 * 12e3 * 0.4 * std::sqrt(kp) + 5e3 * 0.4 * kp) * 1.55;
    EXPECT_NEAR(r.p, hand, 1e-9 * hand) << phi_deg;
    // A vertical smooth blade takes a horizontal force only.
    EXPECT_NEAR(r.horizontal, hand, 1e-9 * hand);
    EXPECT_NEAR(r.vertical, 0.0, 1e-9 * hand);
  }
}

// The bounded search over beta against brute force on a fine grid of the force balance.
TEST(Fee, MinimisationOverBetaMatchesBruteForce) {
  struct Case {
    SoilParams soil;
    double depth, alpha_deg;
  };
  SoilParams loam_q = SoilParams::Loam();
  loam_q.surcharge = 3e3;
  const Case cases[] = {
      {SoilParams::Sand(), 0.3, 60},
      {SoilParams::Sand(), 0.6, 30},
      {SoilParams::Loam(), 0.3, 45},
      {SoilParams::Loam(), 0.6, 75},
      {SoilParams::Clay(), 0.3, 60},
      {SoilParams::Clay(), 0.6, 100},
      {loam_q, 0.5, 20},
  };
  for (const Case& c : cases) {
    const double alpha = c.alpha_deg * kDeg;
    const FeeResult r = SolveFee(c.soil, c.depth, 1.55, alpha);
    ASSERT_TRUE(r.valid);
    double beta_bf = 0.0;
    const Balance bf = BruteForceMin(c.soil, c.depth, 1.55, alpha, 200000, &beta_bf);
    EXPECT_NEAR(r.p, bf.p, 1e-9 * bf.p) << c.alpha_deg << " " << c.depth;
    EXPECT_LE(r.p, bf.p * (1 + 1e-12));  // the search finds at least the grid's minimum
    EXPECT_NEAR(r.beta, beta_bf, 1e-4) << c.alpha_deg << " " << c.depth;
    // Force components against the balance at the search's beta.
    const Balance at = WedgeBalance(c.soil, c.depth, 1.55, alpha, r.beta);
    EXPECT_NEAR(r.horizontal, at.h, 1e-9 * std::abs(at.h));
    EXPECT_NEAR(r.vertical, at.v, 1e-9 * std::abs(at.h));
  }
}

TEST(Fee, CohesionlessScalesWithDepthSquaredAndWidth) {
  const SoilParams s = SoilParams::Sand();
  const double alpha = 55 * kDeg;
  const FeeResult a = SolveFee(s, 0.3, 1.55, alpha);
  const FeeResult b = SolveFee(s, 0.6, 1.55, alpha);
  const FeeResult c = SolveFee(s, 0.3, 3.10, alpha);
  EXPECT_NEAR(b.p / a.p, 4.0, 4e-9);
  EXPECT_NEAR(b.horizontal / a.horizontal, 4.0, 4e-9);
  EXPECT_NEAR(c.p / a.p, 2.0, 2e-12);
  // With cohesion the force is linear in the width too, but not quadratic in the depth.
  const FeeResult l1 = SolveFee(SoilParams::Loam(), 0.3, 1.0, alpha);
  const FeeResult l2 = SolveFee(SoilParams::Loam(), 0.3, 2.5, alpha);
  EXPECT_NEAR(l2.p / l1.p, 2.5, 2.5e-12);
  EXPECT_EQ(SolveFee(s, 0.0, 1.55, alpha).p, 0.0);
  EXPECT_FALSE(SolveFee(s, 0.3, 1.55, 130 * kDeg).valid);  // 130 + 35 + 22 > 180
}

// Magnitudes: a 38 t machine has ~220 kN of bucket digging force (docs/machine_config.md).
TEST(Fee, MagnitudesForPresets) {
  struct Named {
    const char* name;
    SoilParams soil;
  };
  const Named soils[] = {
      {"sand", SoilParams::Sand()}, {"loam", SoilParams::Loam()}, {"clay", SoilParams::Clay()}};
  const double w = 1.55;
  std::printf("FEE, width %.2f m: P / horizontal / vertical(down) [kN], beta [deg]\n", w);
  for (const Named& n : soils) {
    for (double alpha_deg : {45.0, 60.0}) {
      for (double d : {0.3, 0.6}) {
        const FeeResult r = SolveFee(n.soil, d, w, alpha_deg * kDeg);
        std::printf("  %s alpha %2.0f deg d %.1f m: P %6.1f  H %6.1f  V %6.1f  beta %4.1f\n",
                    n.name, alpha_deg, d, r.p / 1e3, r.horizontal / 1e3, r.vertical / 1e3,
                    r.beta / kDeg);
        EXPECT_GT(r.horizontal, 2e3);
        EXPECT_LT(r.horizontal, 2.5e5);  // below the machine's digging force
      }
    }
  }
  for (double d : {0.3, 0.4, 0.5}) {
    const FeeResult r = SolveFee(SoilParams::Loam(), d, w, 60 * kDeg);
    EXPECT_GT(r.horizontal, 2e4) << d;
    EXPECT_LT(r.horizontal, 2e5) << d;
  }
}

// ---------------------------------------------------------------- forces in Update

TEST(SoilModel, NoForceAboveTheSurface) {
  Terrain t = FlatTerrain();
  SoilModel m = MakeModel(&t, SoilParams::Clay());
  const BucketWrench w = m.Update(Pose(Bucket(), Vec2(6, 0.05), kDigPhi, Vec2(-1, -0.3)), 1e-3);
  EXPECT_EQ(w.force, Vec2::Zero());
  EXPECT_EQ(m.last().cutting, Vec2::Zero());
  EXPECT_EQ(m.last().penetration, Vec2::Zero());
  EXPECT_LT(m.last().cut_depth, 0.0);
  EXPECT_FALSE(m.in_contact());
}

TEST(SoilModel, CuttingForceIsTheFeeAgainstTheMotion) {
  const BucketSpec b = Bucket();
  for (double vx : {-0.5, 0.5}) {
    Terrain t = FlatTerrain();
    SoilModel m = MakeModel(&t, SoilParams::Loam());
    // Rake 60 deg digging toward the machine, and in the mirrored pose pushing away (+x).
    const double phi = vx < 0 ? kDigPhi : -60 * kDeg;
    const BucketState st = Pose(b, Vec2(6, -0.4), phi, Vec2(vx, 0));
    const BucketWrench w = m.Update(st, 1e-3);
    const FeeResult r = SolveFee(SoilParams::Loam(), 0.4, b.width, 60 * kDeg);
    const double ramp = 0.5 / std::sqrt(0.25 + 0.05 * 0.05);
    const double sgn = vx > 0 ? 1.0 : -1.0;
    EXPECT_NEAR(m.last().cut_depth, 0.4, 1e-12);
    EXPECT_NEAR(m.last().fee.alpha, 60 * kDeg, 1e-12);
    EXPECT_NEAR(m.last().velocity_factor, ramp, 1e-15);
    EXPECT_NEAR(m.last().cutting.x(), -sgn * ramp * r.horizontal, 1e-9 * r.horizontal);
    EXPECT_NEAR(m.last().cutting.y(), -ramp * r.vertical, 1e-9 * r.horizontal);
    EXPECT_LT(m.last().cutting.dot(st.tooth_velocity), 0.0);  // dissipative
    EXPECT_EQ(m.last().penetration, Vec2::Zero());            // no vertical motion
    // Empty bucket, no obstacles: the wrench is the cutting force with its line of action
    // through the tooth.
    EXPECT_EQ(w.force, m.last().cutting);
    const Vec2 rel = w.point - st.tooth;
    EXPECT_NEAR(rel.x() * w.force.y() - rel.y() * w.force.x(), 0.0, 1e-9 * w.force.norm());
    std::printf("loam, d 0.4 m, v_x %+.1f m/s: F = (%.0f, %.0f) N\n", vx, w.force.x(), w.force.y());
  }
}

TEST(SoilModel, ContinuousThroughZeroVelocity) {
  const BucketSpec b = Bucket();
  const SoilParams s = SoilParams::Clay();
  auto force_at = [&](double vx) {
    Terrain t = FlatTerrain();
    SoilModel m = MakeModel(&t, s);
    m.Update(Pose(b, Vec2(6, -0.5), kDigPhi, Vec2(vx, 0)), 1e-3);
    return m.last().cutting;
  };
  // The largest unramped force over both travel directions bounds the jump.
  auto unramped = [&](double vx) {
    Terrain t = FlatTerrain();
    SoilModel m = MakeModel(&t, s);
    m.Update(Pose(b, Vec2(6, -0.5), kDigPhi, Vec2(vx, 0)), 1e-3);
    return std::hypot(m.last().fee.horizontal, m.last().fee.vertical);
  };
  const double fmax = std::max(unramped(-1.0), unramped(1.0));
  ASSERT_GT(fmax, 1e4);
  EXPECT_EQ(force_at(0.0), Vec2::Zero());
  for (double eps : {1e-7, 1e-5, 1e-3}) {
    const Vec2 fm = force_at(-eps), fp = force_at(eps);
    EXPECT_LE(fm.norm(), fmax * eps / s.velocity_scale * (1 + 1e-9)) << eps;
    EXPECT_LE(fp.norm(), fmax * eps / s.velocity_scale * (1 + 1e-9)) << eps;
    EXPECT_LE((fp - fm).norm(), 2 * fmax * eps / s.velocity_scale) << eps;
  }
  // Monotone ramp up to full force.
  double prev = 0.0;
  for (double v = 1e-3; v < 2.0; v *= 1.5) {
    const double f = force_at(-v).norm();
    EXPECT_GT(f, prev);
    prev = f;
  }
}

TEST(SoilModel, PenetrationResistsDownwardMotionOnly) {
  const BucketSpec b = Bucket();
  const SoilParams s = SoilParams::Loam();
  {
    Terrain t = FlatTerrain();
    SoilModel m = MakeModel(&t, s);
    m.Update(Pose(b, Vec2(6, -0.3), kDigPhi, Vec2(0, -0.2)), 1e-3);
    const double expect = s.penetration_stiffness * 0.3 * b.width * 0.2 / std::sqrt(0.04 + 0.0025);
    EXPECT_NEAR(m.last().penetration.y(), expect, 1e-9 * expect);
    EXPECT_EQ(m.last().penetration.x(), 0.0);
    EXPECT_EQ(m.last().cutting, Vec2::Zero());  // no horizontal motion
  }
  {
    Terrain t = FlatTerrain();
    SoilModel m = MakeModel(&t, s);
    m.Update(Pose(b, Vec2(6, -0.3), kDigPhi, Vec2(0, 0.2)), 1e-3);
    EXPECT_EQ(m.last().penetration, Vec2::Zero());
  }
}

// ---------------------------------------------------------------- cutting and fill

struct Drag {
  double x0, x1, depth, speed, dt;
};

// Drags the tooth straight from (x0, -depth) to (x1, -depth) at `speed` (toward -x).
void RunDrag(SoilModel* m, const BucketSpec& b, const Drag& d, double* max_fill = nullptr) {
  const double v = d.x1 < d.x0 ? -d.speed : d.speed;
  const int n = static_cast<int>(std::lround(std::abs(d.x1 - d.x0) / (d.speed * d.dt)));
  for (int i = 0; i <= n; ++i) {
    const double x = d.x0 + (d.x1 - d.x0) * double(i) / double(n);
    m->Update(Pose(b, Vec2(x, -d.depth), kDigPhi, Vec2(v, 0)), d.dt);
    if (max_fill != nullptr) *max_fill = std::max(*max_fill, m->fill_volume());
  }
}

TEST(SoilModel, HorizontalDragRemovesItsCrossSection) {
  const BucketSpec b = Bucket();
  Terrain t = FlatTerrain();
  SoilModel m = MakeModel(&t, SoilParams::Loam());
  RunDrag(&m, b, {6.0, 4.0, 0.5, 1.0, 1e-3});
  const double w = t.spec().cut_width, dx = t.spec().dx;
  // 2 m x 0.5 m, to one grid cell at each end of the cut.
  EXPECT_NEAR(t.removed_area(), 1.0, 2 * 0.5 * dx);
  EXPECT_NEAR(m.fill_volume(), 1.0 * w, 2 * 0.5 * dx * w);
  EXPECT_NEAR(m.fill_volume(), t.removed_area() * w, 1e-12);
  EXPECT_NEAR(m.cut_volume(), m.fill_volume(), 1e-12);
  EXPECT_EQ(m.spilled_volume(), 0.0);
  // The profile: cut to -0.5 strictly inside, untouched well outside.
  EXPECT_NEAR(t.Height(5.0), -0.5, 1e-12);
  EXPECT_NEAR(t.Height(4.5), -0.5, 1e-12);
  EXPECT_EQ(t.Height(3.9), 0.0);
  EXPECT_EQ(t.Height(6.1), 0.0);
  std::printf("drag 2 m x 0.5 m: removed %.4f m^2, fill %.4f m^3 (w = %.2f m)\n", t.removed_area(),
              m.fill_volume(), w);
}

TEST(SoilModel, SpillConservesSoil) {
  const BucketSpec b = Bucket();
  Terrain t = FlatTerrain();
  SoilModel m = MakeModel(&t, SoilParams::Loam());
  double max_fill = 0.0;
  RunDrag(&m, b, {7.0, 4.0, 1.0, 1.0, 1e-3}, &max_fill);
  const double w = t.spec().cut_width;
  EXPECT_LE(max_fill, b.rated_capacity);
  EXPECT_EQ(m.fill_volume(), b.rated_capacity);
  EXPECT_GT(m.spilled_volume(), 2.5);  // ~3 m^2 * 1.6 m - 1.9 m^3
  EXPECT_NEAR(m.cut_volume() - m.spilled_volume(), m.fill_volume(), 1e-9);
  // The terrain's own balance: removed minus deposits equals what is in the bucket.
  EXPECT_NEAR(t.removed_area() * w, m.fill_volume(), 1e-9);
  // And the profile agrees with it: integral of (original - current).
  double removed = 0.0;
  for (std::size_t i = 0; i < t.profile().size(); ++i) {
    removed += (t.OriginalHeight(t.GridX(i)) - t.profile()[i]) * t.spec().dx;
  }
  EXPECT_NEAR(removed * w, m.fill_volume(), 1e-9);
  // Spill lands behind the tooth (x > 4), never ahead of it.
  EXPECT_EQ(t.Height(3.9), 0.0);
  EXPECT_GT(t.Height(4.5), -1.0);
  // Dump empties the bucket.
  const double fill = m.fill_volume();
  EXPECT_EQ(m.Dump(), fill);
  EXPECT_EQ(m.fill_volume(), 0.0);
  EXPECT_EQ(m.dumped_volume(), fill);
}

TEST(SoilModel, SoilWeightActsAtTheCentroid) {
  const BucketSpec b = Bucket();
  Terrain t = FlatTerrain();
  const SoilParams s = SoilParams::Clay();
  SoilModel m = MakeModel(&t, s);
  RunDrag(&m, b, {6.0, 4.5, 0.5, 1.0, 1e-3});
  const double fill = m.fill_volume();
  ASSERT_GT(fill, 1.0);
  EXPECT_NEAR(m.soil_mass(), s.density * fill, 1e-9);
  // Lift the bucket clear of the ground, at rest.
  m.Reset();
  const BucketState st = Pose(b, Vec2(4.0, 1.5), kDigPhi, Vec2::Zero());
  const BucketWrench w = m.Update(st, 1e-3);
  EXPECT_EQ(m.fill_volume(), fill);  // nothing cut in the air
  EXPECT_NEAR(w.force.x(), 0.0, 1e-12);
  EXPECT_NEAR(w.force.y(), -s.density * s.gravity * fill, 1e-9);
  const Vec2 c = (st.tooth_point + st.heel_point + st.back_point) / 3.0;
  EXPECT_NEAR((w.point - c).norm(), 0.0, 1e-12);
  m.Dump();
  EXPECT_EQ(m.Update(st, 1e-3).force, Vec2::Zero());
}

// ---------------------------------------------------------------- obstacles

// Puts an obstacle of radius r penetrating the tooth corner by `pen` along the bucket axis.
TEST(SoilModel, RockAtTheToothPushesBackWithThePenaltyLaw) {
  const BucketSpec b = Bucket();
  const Vec2 tooth(6.0, 1.0);  // in the air: only the contact acts
  const Vec2 axis(std::cos(kDigPhi), std::sin(kDigPhi));
  for (double pen : {-0.01, 0.001, 0.01, 0.03}) {
    Terrain t = FlatTerrain();
    Obstacle rock;
    rock.kind = ObstacleKind::kRock;
    rock.radius = 0.25;
    rock.center = tooth + (rock.radius - pen) * axis;
    SoilModel m = MakeModel(&t, SoilParams::Loam(), {rock});
    const BucketWrench w = m.Update(Pose(b, tooth, kDigPhi, Vec2::Zero()), 1e-3);
    if (pen < 0) {
      EXPECT_EQ(w.force, Vec2::Zero());
      EXPECT_FALSE(m.in_contact());
      EXPECT_EQ(m.last().contact_obstacle, -1);
      continue;
    }
    const Vec2 expect = -rock.stiffness * pen * axis;
    EXPECT_NEAR((w.force - expect).norm(), 0.0, 1e-6 * expect.norm()) << pen;
    EXPECT_TRUE(m.in_contact());
    EXPECT_EQ(m.last().contact_obstacle, 0);
    EXPECT_NEAR(m.last().obstacle_penetration, pen, 1e-12);
    // Line of action through the tooth.
    const Vec2 rel = w.point - tooth;
    EXPECT_NEAR(rel.x() * w.force.y() - rel.y() * w.force.x(), 0.0, 1e-9 * w.force.norm());
  }
  // Moving into the rock adds damping on the approach speed.
  Terrain t = FlatTerrain();
  Obstacle rock;
  rock.radius = 0.25;
  rock.center = tooth + (rock.radius - 0.01) * axis;
  SoilModel m = MakeModel(&t, SoilParams::Loam(), {rock});
  m.Update(Pose(b, tooth, kDigPhi, 0.1 * axis), 1e-3);
  EXPECT_NEAR(m.last().obstacle.norm(), rock.stiffness * 0.01 + rock.damping * 0.1, 1e-3);
}

TEST(SoilModel, PipeUnderTheBottomPlatePushesItOff) {
  const BucketSpec b = Bucket();
  const Vec2 tooth(6.0, 1.0);
  const BucketState st = Pose(b, tooth, kDigPhi, Vec2::Zero());
  // Outward normal of the tooth-heel edge (away from the back point).
  const Vec2 mid = 0.5 * (st.tooth_point + st.heel_point);
  Vec2 n = Perp((st.heel_point - st.tooth_point).normalized());
  if (n.dot(st.back_point - mid) > 0) n = -n;
  for (double pen : {-0.005, 0.002, 0.02}) {
    Terrain t = FlatTerrain();
    Obstacle pipe;
    pipe.kind = ObstacleKind::kPipe;
    pipe.radius = 0.4;
    pipe.center = mid + (pipe.radius - pen) * n;
    SoilModel m = MakeModel(&t, SoilParams::Loam(),
                            {Obstacle{ObstacleKind::kRock, Vec2(0, -5), 0.3, 1e8, 2e5}, pipe});
    const BucketWrench w = m.Update(st, 1e-3);
    if (pen < 0) {
      EXPECT_EQ(w.force, Vec2::Zero());
      EXPECT_FALSE(m.in_contact());
      continue;
    }
    const Vec2 expect = -pipe.stiffness * pen * n;
    EXPECT_NEAR((w.force - expect).norm(), 0.0, 1e-6 * expect.norm()) << pen;
    EXPECT_EQ(m.last().contact_obstacle, 1);
    EXPECT_NEAR(m.last().obstacle_penetration, pen, 1e-12);
    const Vec2 rel = w.point - mid;
    EXPECT_NEAR(rel.x() * w.force.y() - rel.y() * w.force.x(), 0.0, 1e-9 * w.force.norm());
  }
  // Centre inside the triangle: the penetration keeps growing past the edge (r + distance).
  Terrain t = FlatTerrain();
  Obstacle pipe;
  pipe.kind = ObstacleKind::kPipe;
  pipe.radius = 0.1;
  pipe.center = mid - 0.05 * n;
  SoilModel m = MakeModel(&t, SoilParams::Loam(), {pipe});
  m.Update(st, 1e-3);
  EXPECT_NEAR(m.last().obstacle_penetration, 0.15, 1e-12);
  EXPECT_NEAR((m.last().obstacle - (-pipe.stiffness * 0.15 * n)).norm(), 0.0, 1e-3);
}

// ---------------------------------------------------------------- determinism, allocation

TEST(SoilModel, DeterministicAndAllocationFree) {
  const BucketSpec b = Bucket();
  auto run = [&](std::vector<double>* trace, std::vector<double>* profile, std::size_t* allocs) {
    Terrain t = FlatTerrain();
    Obstacle rock;
    rock.center = Vec2(3.6, -0.45);
    rock.radius = 0.3;
    SoilModel m = MakeModel(&t, SoilParams::Clay(), {rock});
    trace->reserve(40000);
    int contacts = 0;
    testing::AllocationGuard guard;
    for (int i = 0; i < 4000; ++i) {
      const double time = 1e-3 * i;
      const Vec2 tooth(7.0 - time, -0.2 - 0.6 * std::sin(0.8 * time));
      const Vec2 v(-1.0, -0.48 * std::cos(0.8 * time));
      const BucketWrench w = m.Update(Pose(b, tooth, kDigPhi + 0.2 * time, v), 1e-3);
      trace->push_back(w.force.x());
      trace->push_back(w.force.y());
      trace->push_back(w.point.x());
      trace->push_back(m.fill_volume());
      contacts += m.in_contact() ? 1 : 0;
    }
    *allocs = guard.allocations();
    EXPECT_GT(contacts, 0);              // the path meets the rock
    EXPECT_GT(m.spilled_volume(), 0.0);  // and overfills the bucket
    EXPECT_NEAR(t.removed_area() * t.spec().cut_width, m.fill_volume(), 1e-9);
    *profile = t.profile();
  };
  std::vector<double> a, b2, pa, pb;
  std::size_t alloc_a = 0, alloc_b = 0;
  run(&a, &pa, &alloc_a);
  run(&b2, &pb, &alloc_b);
  EXPECT_EQ(a, b2);
  EXPECT_EQ(pa, pb);
  EXPECT_EQ(alloc_a, 0u);
  EXPECT_EQ(alloc_b, 0u);
}

}  // namespace
}  // namespace xcv::sim
