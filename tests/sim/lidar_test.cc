// The LiDAR against the scanner geometry: flat-ground returns on the plane and per-ring counts
// from the closed-form azimuth interval of each ring's cone, the first ring on a planar slope
// from the ray-plane intersection, range noise and dropout statistics, ring elevations,
// determinism, decimation, the trench of a cut, and the first crossing of every ray against a
// brute-force fine march (grazing rays included).
#include "xcv/sim/lidar.h"
#include "xcv/types.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <functional>
#include <limits>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

namespace xcv::sim {
namespace {

constexpr double kDeg = kPi / 180.0;

Terrain MakeTerrain(const TerrainSpec& spec) {
  Terrain t;
  const Status st = Terrain::Make(spec, &t);
  EXPECT_TRUE(st.ok()) << st.ToString();
  return t;
}

Lidar MakeLidar(const LidarSpec& spec) {
  Lidar l;
  const Status st = Lidar::Make(spec, &l);
  EXPECT_TRUE(st.ok()) << st.ToString();
  return l;
}

TerrainSpec FlatSpec(double ground) {
  TerrainSpec s;
  s.ground_level = ground;
  s.roughness = 0.0;
  s.lateral = 0.0;
  s.slope = 0.0;
  s.pit_depth = 0.0;
  return s;
}

// The paper's default shape: flat ground, a slope from x1 = 5.5 m, an irregular pit.
TerrainSpec TypicalSpec() {
  TerrainSpec s;
  s.slope = 25.0 * kDeg;
  s.pit_depth = 0.6;
  return s;
}

LidarSpec NoiseFree() {
  LidarSpec s;
  s.range_noise = 0.0;
  s.dropout = 0.0;
  return s;
}

// Ray direction in frame O from the documented scanner geometry.
Vec3 Direction(double elevation, double azimuth, double pitch) {
  const double sx = std::cos(elevation) * std::cos(azimuth), sy = std::sin(elevation);
  const double sz = std::cos(elevation) * std::sin(azimuth);
  return Vec3(std::cos(pitch) * sx - std::sin(pitch) * sy,
              std::sin(pitch) * sx + std::cos(pitch) * sy, sz);
}

double Elevation(const LidarSpec& s, int ring) {
  return s.min_elevation + (s.max_elevation - s.min_elevation) * ring / (s.rings - 1);
}

double WrapAngle(double a) { return std::remainder(a, 2.0 * kPi); }

std::size_t Key(int ring, int azimuth) {
  return static_cast<std::size_t>(azimuth) * 256u + static_cast<std::size_t>(ring);
}

std::map<std::size_t, Vec3> ByRay(const LidarScan& scan) {
  std::map<std::size_t, Vec3> m;
  for (std::size_t i = 0; i < scan.size(); ++i) {
    m[Key(scan.ring[i], scan.azimuth[i])] = scan.points.row(static_cast<Eigen::Index>(i));
  }
  return m;
}

std::vector<std::size_t> CountPerRing(const LidarScan& scan, int rings) {
  std::vector<std::size_t> n(static_cast<std::size_t>(rings), 0);
  for (std::uint8_t r : scan.ring) ++n[r];
  return n;
}

TEST(LidarTest, SpecIsValidatedNamingTheField) {
  std::string why;
  EXPECT_TRUE(LidarSpec{}.IsValid(&why)) << why;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const std::vector<std::pair<std::function<void(LidarSpec&)>, std::string>> cases = {
      {[nan](LidarSpec& s) { s.mount_position.y() = nan; }, "lidar.mount_position"},
      {[](LidarSpec& s) { s.mount_pitch = 2.0; }, "lidar.mount_pitch"},
      {[](LidarSpec& s) { s.rings = 0; }, "lidar.rings"},
      {[](LidarSpec& s) { s.rings = 257; }, "lidar.rings"},
      {[](LidarSpec& s) { s.min_elevation = 1.6; }, "lidar.min_elevation"},
      {[](LidarSpec& s) { s.max_elevation = s.min_elevation; }, "lidar.max_elevation"},
      {[](LidarSpec& s) { s.azimuths = 0; }, "lidar.azimuths"},
      {[](LidarSpec& s) { s.azimuths = 70000; }, "lidar.azimuths"},
      {[](LidarSpec& s) { s.min_range = -0.1; }, "lidar.min_range"},
      {[](LidarSpec& s) { s.max_range = 0.4; }, "lidar.max_range"},
      {[](LidarSpec& s) { s.range_noise = -0.01; }, "lidar.range_noise"},
      {[nan](LidarSpec& s) { s.range_noise = nan; }, "lidar.range_noise"},
      {[](LidarSpec& s) { s.dropout = 1.1; }, "lidar.dropout"},
      {[nan](LidarSpec& s) { s.dropout = nan; }, "lidar.dropout"},
  };
  for (const auto& [mutate, field] : cases) {
    LidarSpec s;
    mutate(s);
    why.clear();
    EXPECT_FALSE(s.IsValid(&why)) << field;
    EXPECT_NE(why.find(field), std::string::npos) << "got '" << why << "', want " << field;
    EXPECT_FALSE(s.IsValid(nullptr));
    Lidar l;
    const Status st = Lidar::Make(s, &l);
    EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
    EXPECT_EQ(st.message(), why);
  }
}

TEST(LidarTest, RayDirectionsFollowTheMountGeometry) {
  const LidarSpec s;
  const Lidar l = MakeLidar(s);
  for (int r = 0; r < s.rings; ++r) {
    EXPECT_NEAR(l.RingElevation(r), (-15.0 + 2.0 * r) * kDeg, 1e-15);
    for (int j = 0; j < s.azimuths; j += 7) {
      const Vec3 d = l.RayDirection(r, j);
      EXPECT_NEAR(d.norm(), 1.0, 1e-15);
      EXPECT_NEAR(
          (d - Direction(Elevation(s, r), 2.0 * kPi * j / s.azimuths, s.mount_pitch)).norm(), 0.0,
          1e-15);
    }
    // Straight ahead the pitch just adds to the elevation, in the x-y plane.
    const Vec3 ahead = l.RayDirection(r, 0);
    EXPECT_NEAR(ahead.x(), std::cos(l.RingElevation(r) + s.mount_pitch), 1e-15);
    EXPECT_NEAR(ahead.y(), std::sin(l.RingElevation(r) + s.mount_pitch), 1e-15);
    EXPECT_EQ(ahead.z(), 0.0);
  }
}

// On flat ground a ray of elevation e at azimuth a returns iff d_y(e, a) <= -h / max_range with
// d_y = sin(p) cos(e) cos(a) + cos(p) sin(e): for p < 0, iff cos(a) >= c* = (h / R + cos(p)
// sin(e)) / (-sin(p) cos(e)), i.e. on the azimuth interval |a| <= acos(c*).
TEST(LidarTest, FlatGroundPointsLieOnThePlaneWithTheAnalyticCountPerRing) {
  const double ground = 0.25;
  const Terrain terrain = MakeTerrain(FlatSpec(ground));
  const LidarSpec s = NoiseFree();
  ASSERT_LT(s.mount_pitch, 0.0);
  const Lidar lidar = MakeLidar(s);
  LidarScan scan;
  lidar.Scan(terrain, 0, &scan);
  ASSERT_GT(scan.size(), 1000u);
  EXPECT_EQ(scan.rays, 28800u);
  EXPECT_EQ(scan.dropped, 0u);
  ASSERT_EQ(static_cast<std::size_t>(scan.points.rows()), scan.size());
  ASSERT_EQ(scan.azimuth.size(), scan.size());
  const Vec3 o = s.mount_position;
  const double h = o.y() - ground;
  for (std::size_t i = 0; i < scan.size(); ++i) {
    const Vec3 p = scan.points.row(static_cast<Eigen::Index>(i));
    EXPECT_NEAR(p.y(), ground, 1e-3) << i;
    // On its own ray.
    const Vec3 d = Direction(Elevation(s, scan.ring[i]), 2.0 * kPi * scan.azimuth[i] / s.azimuths,
                             s.mount_pitch);
    EXPECT_LT((p - o).cross(d).norm(), 1e-9) << i;
    EXPECT_GT((p - o).dot(d), 0.0);
    EXPECT_LE((p - o).norm(), s.max_range + 1e-9);
  }
  const std::vector<std::size_t> counts = CountPerRing(scan, s.rings);
  const double step = 2.0 * kPi / s.azimuths;
  std::size_t total = 0;
  for (int r = 0; r < s.rings; ++r) {
    const double e = Elevation(s, r);
    const double c_star = (h / s.max_range + std::cos(s.mount_pitch) * std::sin(e)) /
                          (-std::sin(s.mount_pitch) * std::cos(e));
    std::size_t expected = 0;
    if (c_star <= -1.0) {
      expected = static_cast<std::size_t>(s.azimuths);
    } else if (c_star <= 1.0) {
      const double half = std::acos(c_star);
      expected = 1 + 2 * static_cast<std::size_t>(std::floor(half / step));
    }
    EXPECT_EQ(counts[static_cast<std::size_t>(r)], expected) << "ring " << r;
    total += expected;
  }
  EXPECT_EQ(scan.size(), total);
  std::printf("flat ground, noise-free: %zu returns of %zu rays\n", scan.size(), scan.rays);
}

TEST(LidarTest, FirstRingOnASlopeSatisfiesTheRamp) {
  TerrainSpec ts = FlatSpec(0.1);
  ts.slope = 20.0 * kDeg;
  ts.slope_start = 2.0;  // ring 0 lands on the ramp ahead
  ts.slope_end = 14.0;
  const Terrain terrain = MakeTerrain(ts);
  const LidarSpec s = NoiseFree();
  const Lidar lidar = MakeLidar(s);
  LidarScan scan;
  lidar.Scan(terrain, 0, &scan);
  const double a = std::tan(ts.slope);
  auto ramp = [&](double x) {
    return ts.ground_level + a * (std::clamp(x, ts.slope_start, ts.slope_end) - ts.slope_start);
  };
  std::size_t on_ramp = 0;
  bool found_ahead = false;
  const Vec3 o = s.mount_position;
  for (std::size_t i = 0; i < scan.size(); ++i) {
    if (scan.ring[i] != 0) continue;
    const Vec3 p = scan.points.row(static_cast<Eigen::Index>(i));
    EXPECT_NEAR(p.y(), ramp(p.x()), 1e-3) << "x " << p.x();
    if (p.x() > ts.slope_start + 0.05 && p.x() < ts.slope_end) ++on_ramp;
    if (scan.azimuth[i] == 0) {
      // Straight ahead: intersection of the ray (elevation e0 + pitch) with the ramp's line.
      const double g = Elevation(s, 0) + s.mount_pitch;
      const double t = (ts.ground_level + a * (o.x() - ts.slope_start) - o.y()) /
                       (std::sin(g) - a * std::cos(g));
      const Vec3 expected = o + t * Vec3(std::cos(g), std::sin(g), 0.0);
      ASSERT_GT(expected.x(), ts.slope_start);
      EXPECT_NEAR((p - expected).norm(), 0.0, 1e-3);
      found_ahead = true;
    }
  }
  EXPECT_TRUE(found_ahead);
  EXPECT_GT(on_ramp, 300u);
}

// The residual of each return along its own ray: the range to the surface crossing nearest to
// the return, found by bisection on the ray, subtracted from the measured range.
TEST(LidarTest, RangeNoiseHasTheSpecifiedSigma) {
  const Terrain terrain = MakeTerrain(TypicalSpec());
  LidarSpec s;
  s.dropout = 0.0;
  const Lidar lidar = MakeLidar(s);
  LidarScan scan;
  lidar.Scan(terrain, 3, &scan);
  const Vec3 o = s.mount_position;
  auto gap = [&](const Vec3& d, double t) {
    const Vec3 p = o + t * d;
    return p.y() - terrain.Height3(p.x(), p.z());
  };
  std::vector<double> res;
  for (std::size_t i = 0; i < scan.size(); ++i) {
    const Vec3 p = scan.points.row(static_cast<Eigen::Index>(i));
    const double t_meas = (p - o).norm();
    const Vec3 d = (p - o) / t_meas;
    const double g = 1e-3;
    const double hx =
        (terrain.Height3(p.x() + g, p.z()) - terrain.Height3(p.x() - g, p.z())) / (2 * g);
    const double hz =
        (terrain.Height3(p.x(), p.z() + g) - terrain.Height3(p.x(), p.z() - g)) / (2 * g);
    if (std::abs(d.y() - hx * d.x() - hz * d.z()) < 0.1) continue;  // grazing: skip
    double lo = t_meas - 0.3, hi = t_meas + 0.3;
    if (!(gap(d, lo) > 0.0 && gap(d, hi) < 0.0)) continue;
    while (hi - lo > 1e-7) {
      const double mid = 0.5 * (lo + hi);
      (gap(d, mid) > 0.0 ? lo : hi) = mid;
    }
    res.push_back(t_meas - 0.5 * (lo + hi));
  }
  ASSERT_GT(res.size(), 0.7 * static_cast<double>(scan.size()));
  const double n = static_cast<double>(res.size());
  double mean = 0.0, var = 0.0, in1 = 0.0, in2 = 0.0;
  for (double r : res) mean += r / n;
  for (double r : res) {
    var += (r - mean) * (r - mean) / (n - 1.0);
    in1 += std::abs(r) < s.range_noise ? 1.0 : 0.0;
    in2 += std::abs(r) < 2.0 * s.range_noise ? 1.0 : 0.0;
  }
  const double sd = std::sqrt(var);
  std::printf("range residuals: n %zu mean %.5f m std %.5f m\n", res.size(), mean, sd);
  EXPECT_NEAR(sd, s.range_noise, 0.1 * s.range_noise);
  EXPECT_LT(std::abs(mean), 4.0 * s.range_noise / std::sqrt(n));
  // Gaussian: 68.27 % within one sigma, 95.45 % within two (4 binomial sigmas of tolerance).
  EXPECT_NEAR(in1 / n, 0.6827, 4.0 * std::sqrt(0.6827 * 0.3173 / n));
  EXPECT_NEAR(in2 / n, 0.9545, 4.0 * std::sqrt(0.9545 * 0.0455 / n));

  // The noise moves a return along its ray only: against the noise-free scan of the same frame.
  LidarSpec quiet = s;
  quiet.range_noise = 0.0;
  LidarScan clean;
  MakeLidar(quiet).Scan(terrain, 3, &clean);
  const auto clean_by_ray = ByRay(clean);
  for (std::size_t i = 0; i < scan.size(); ++i) {
    const auto it = clean_by_ray.find(Key(scan.ring[i], scan.azimuth[i]));
    if (it == clean_by_ray.end()) continue;  // pushed below min or beyond max range
    const Vec3 p = scan.points.row(static_cast<Eigen::Index>(i));
    EXPECT_LT((p - o).normalized().cross((it->second - o).normalized()).norm(), 1e-9);
    EXPECT_LT(std::abs((p - o).norm() - (it->second - o).norm()), 8.0 * s.range_noise);
  }
}

TEST(LidarTest, DropoutFractionMatchesTheProbability) {
  const Terrain terrain = MakeTerrain(FlatSpec(0.0));
  LidarScan full;
  MakeLidar(NoiseFree()).Scan(terrain, 0, &full);
  const double n0 = static_cast<double>(full.size());
  for (double p : {0.02, 0.3}) {
    LidarSpec s = NoiseFree();
    s.dropout = p;
    LidarScan scan;
    MakeLidar(s).Scan(terrain, 0, &scan);
    const double missing = (n0 - static_cast<double>(scan.size())) / n0;
    std::printf("dropout %.2f: missing fraction %.4f of %.0f\n", p, missing, n0);
    EXPECT_NEAR(missing, p, 4.0 * std::sqrt(p * (1.0 - p) / n0));
    EXPECT_EQ(scan.dropped + scan.size(), full.size());
    // The surviving returns are exactly the noise-free ones.
    const auto all = ByRay(full);
    for (std::size_t i = 0; i < scan.size(); ++i) {
      const auto it = all.find(Key(scan.ring[i], scan.azimuth[i]));
      ASSERT_NE(it, all.end());
      EXPECT_EQ(Vec3(scan.points.row(static_cast<Eigen::Index>(i))), it->second);
    }
  }
  LidarSpec dead = NoiseFree();
  dead.dropout = 1.0;
  LidarScan none;
  MakeLidar(dead).Scan(terrain, 0, &none);
  EXPECT_EQ(none.size(), 0u);
  EXPECT_EQ(none.points.rows(), 0);
}

TEST(LidarTest, DeterministicInSeedAndFrame) {
  const Terrain terrain = MakeTerrain(TypicalSpec());
  const LidarSpec s;
  LidarScan a, b, c;
  MakeLidar(s).Scan(terrain, 5, &a);
  MakeLidar(s).Scan(terrain, 5, &b);
  EXPECT_EQ(a.points, b.points);
  EXPECT_EQ(a.ring, b.ring);
  EXPECT_EQ(a.azimuth, b.azimuth);
  EXPECT_EQ(a.dropped, b.dropped);
  // Reusing the output buffers gives the same scan.
  MakeLidar(s).Scan(MakeTerrain(FlatSpec(0.0)), 0, &c);
  MakeLidar(s).Scan(terrain, 5, &c);
  EXPECT_EQ(c.points, a.points);
  EXPECT_EQ(c.frame, 5u);
  auto differs = [&a](const LidarScan& other) {
    if (other.ring != a.ring || other.azimuth != a.azimuth) return true;
    return (other.points - a.points).cwiseAbs().maxCoeff() > 1e-3;
  };
  LidarSpec s2 = s;
  s2.seed = 2;
  LidarScan d, e;
  MakeLidar(s2).Scan(terrain, 5, &d);
  MakeLidar(s).Scan(terrain, 6, &e);
  EXPECT_TRUE(differs(d));
  EXPECT_TRUE(differs(e));
}

TEST(LidarTest, RingIndicesMatchElevationAndFiringOrder) {
  const Terrain terrain = MakeTerrain(TypicalSpec());
  const LidarSpec s;
  LidarScan scan;
  MakeLidar(s).Scan(terrain, 0, &scan);
  const Vec3 o = s.mount_position;
  const double c = std::cos(s.mount_pitch), sn = std::sin(s.mount_pitch);
  std::vector<bool> seen(16, false);
  for (std::size_t i = 0; i < scan.size(); ++i) {
    ASSERT_LT(scan.ring[i], 16);
    ASSERT_LT(scan.azimuth[i], 1800);
    seen[scan.ring[i]] = true;
    const Vec3 d = (Vec3(scan.points.row(static_cast<Eigen::Index>(i))) - o).normalized();
    const Vec3 ds(c * d.x() + sn * d.y(), -sn * d.x() + c * d.y(), d.z());  // back to frame S
    EXPECT_NEAR(std::asin(ds.y()), (-15.0 + 2.0 * scan.ring[i]) * kDeg, 1e-9) << i;
    EXPECT_NEAR(WrapAngle(std::atan2(ds.z(), ds.x()) - 0.2 * kDeg * scan.azimuth[i]), 0.0, 1e-9);
    if (i > 0) {
      const bool ordered =
          scan.azimuth[i] > scan.azimuth[i - 1] ||
          (scan.azimuth[i] == scan.azimuth[i - 1] && scan.ring[i] > scan.ring[i - 1]);
      EXPECT_TRUE(ordered) << i;
    }
  }
  for (int r = 0; r < 16; ++r) EXPECT_TRUE(seen[static_cast<std::size_t>(r)]) << r;
}

// On the typical terrain the returns are the flat-ground ones (the ground ahead only rises, and
// rays rising forward meet the slope and its plateau) minus dropouts. Prints count and time.
TEST(LidarTest, DefaultScanOfATypicalTerrain) {
  const Terrain terrain = MakeTerrain(TypicalSpec());
  const LidarSpec s;
  const Lidar lidar = MakeLidar(s);
  LidarScan scan;
  lidar.Scan(terrain, 0, &scan);  // warm-up
  const int runs = 5;
  const std::clock_t c0 = std::clock();
  const auto t0 = std::chrono::steady_clock::now();
  for (int k = 0; k < runs; ++k) lidar.Scan(terrain, static_cast<std::uint64_t>(k), &scan);
  const double ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count() /
      runs;
  const double cpu_ms = 1e3 * static_cast<double>(std::clock() - c0) / CLOCKS_PER_SEC / runs;
  LidarScan flat;
  MakeLidar(NoiseFree()).Scan(MakeTerrain(FlatSpec(0.0)), 0, &flat);
  const double base = static_cast<double>(flat.size()) * (1.0 - s.dropout);
  std::printf(
      "default scan, typical terrain: %zu points of %zu rays (flat ground: %zu), "
      "%.1f ms wall, %.1f ms cpu per scan\n",
      scan.size(), scan.rays, flat.size(), ms, cpu_ms);
  EXPECT_GT(static_cast<double>(scan.size()), 0.98 * base);
  EXPECT_LT(static_cast<double>(scan.size()), 1.10 * base);
  // Points in the ROI of Sec. III-A (x 3..11 m, |z| <= 1.5 m) from every ring.
  std::vector<std::size_t> roi(16, 0);
  for (std::size_t i = 0; i < scan.size(); ++i) {
    const double x = scan.points(static_cast<Eigen::Index>(i), 0);
    const double z = scan.points(static_cast<Eigen::Index>(i), 2);
    if (x >= 3.0 && x <= 11.0 && std::abs(z) <= 1.5) ++roi[scan.ring[i]];
  }
  for (int r = 0; r < 16; ++r) EXPECT_GT(roi[static_cast<std::size_t>(r)], 50u) << "ring " << r;
}

TEST(LidarTest, DecimationKeepsEveryRing) {
  const Terrain terrain = MakeTerrain(TypicalSpec());
  LidarScan scan, dec, same;
  MakeLidar(LidarSpec{}).Scan(terrain, 0, &scan);
  ASSERT_TRUE(DecimateScan(scan, 4, &dec).ok());
  ASSERT_TRUE(DecimateScan(scan, 1, &same).ok());
  EXPECT_EQ(same.points, scan.points);
  EXPECT_EQ(same.ring, scan.ring);
  EXPECT_FALSE(DecimateScan(scan, 0, &same).ok());
  EXPECT_FALSE(DecimateScan(scan, 2, &scan).ok());
  const auto full = CountPerRing(scan, 16), kept = CountPerRing(dec, 16);
  for (std::size_t r = 0; r < 16; ++r) {
    EXPECT_GT(kept[r], 0u) << r;
    EXPECT_NEAR(static_cast<double>(kept[r]), 0.25 * static_cast<double>(full[r]),
                0.03 * static_cast<double>(full[r]) + 3.0)
        << r;
  }
  // The kept rows are the original rows of every 4th azimuth, in order.
  std::size_t k = 0;
  for (std::size_t i = 0; i < scan.size(); ++i) {
    if (scan.azimuth[i] % 4 != 0) continue;
    ASSERT_LT(k, dec.size());
    EXPECT_EQ(dec.ring[k], scan.ring[i]);
    EXPECT_EQ(dec.azimuth[k], scan.azimuth[i]);
    EXPECT_EQ(dec.points.row(static_cast<Eigen::Index>(k)),
              scan.points.row(static_cast<Eigen::Index>(i)));
    ++k;
  }
  EXPECT_EQ(k, dec.size());
  EXPECT_EQ(dec.frame, scan.frame);
}

TEST(LidarTest, CutTrenchShowsOnlyInsideTheCutWidth) {
  const TerrainSpec ts = FlatSpec(0.0);
  const Terrain before = MakeTerrain(ts);
  Terrain after = before;
  const double removed = after.CutToSegment(Vec2(6.0, -0.5), Vec2(8.0, -0.5));
  ASSERT_NEAR(removed, 1.0, 0.011);
  const LidarSpec s = NoiseFree();
  const Lidar lidar = MakeLidar(s);
  LidarScan a, b;
  lidar.Scan(before, 0, &a);
  lidar.Scan(after, 0, &b);
  const double half = 0.5 * ts.cut_width, tol = 2e-3;
  std::size_t below = 0, floor = 0, changed = 0;
  for (std::size_t i = 0; i < b.size(); ++i) {
    const Vec3 p = b.points.row(static_cast<Eigen::Index>(i));
    if (std::abs(p.z()) > half + tol) {
      EXPECT_NEAR(p.y(), 0.0, 1e-3) << p.transpose();
    }
    if (p.y() < -0.01) {
      ++below;
      EXPECT_LE(std::abs(p.z()), half + tol) << p.transpose();
      EXPECT_GE(p.x(), 6.0 - ts.dx - tol);
      EXPECT_LE(p.x(), 8.0 + ts.dx + tol);
      EXPECT_GE(p.y(), -0.5 - 1e-3);
    }
    if (std::abs(p.y() + 0.5) < 1e-3) ++floor;
  }
  EXPECT_GT(below, 50u);
  EXPECT_GT(floor, 20u);
  // A lowered strip can only lengthen rays that landed in it.
  const auto old = ByRay(a);
  for (std::size_t i = 0; i < b.size(); ++i) {
    const auto it = old.find(Key(b.ring[i], b.azimuth[i]));
    ASSERT_NE(it, old.end());
    const Vec3 p = b.points.row(static_cast<Eigen::Index>(i));
    if ((p - it->second).norm() < 1e-9) continue;
    ++changed;
    EXPECT_LE(std::abs(p.z()), half + tol);
    EXPECT_LE(std::abs(it->second.z()), half + tol);
    EXPECT_GT((p - s.mount_position).norm(), (it->second - s.mount_position).norm());
  }
  EXPECT_GE(changed, below);  // every return below the old ground is a lengthened ray
  std::printf("trench: %zu returns below the ground, %zu on its floor, %zu changed\n", below, floor,
              changed);
}

// Crossings of a ray with the surface found by a brute-force march of `step`: the entry range of
// each stretch below the surface, up to and including the first that goes `deep` below it (all
// before it are touches that come back out shallower than that).
struct Crossings {
  std::vector<double> entries;
  bool deep = false;
};

Crossings BruteForce(const Terrain& terrain, const Vec3& o, const Vec3& d, double max_range,
                     double h_top, double step, double deep) {
  auto gap = [&](double t) {
    const Vec3 p = o + t * d;
    return p.y() - terrain.Height3(p.x(), p.z());
  };
  Crossings c;
  bool inside = false;
  double min_gap = 0.0;
  for (double t = 0.0; t <= max_range; t += step) {
    if (!inside && d.y() >= 0.0 && o.y() + t * d.y() > h_top) return c;
    const double g = gap(t);
    if (!inside && g <= 0.0) {
      double lo = t - step, hi = t;
      while (hi - lo > 1e-6) {
        const double mid = 0.5 * (lo + hi);
        (gap(mid) > 0.0 ? lo : hi) = mid;
      }
      c.entries.push_back(0.5 * (lo + hi));
      inside = true;
      min_gap = g;
    } else if (inside) {
      min_gap = std::min(min_gap, g);
      if (g > 0.0) inside = false;
    }
    if (inside && min_gap <= -deep) break;
  }
  c.deep = inside;
  return c;
}

// Every `stride`-th azimuth of a noise-free scan of `terrain` against a brute-force march of
// 5 mm steps. The scanner must return the first entry; it may pass a touch that stays within
// 2 mm of the surface (then it must return a later entry, or nothing if the ray never goes
// deeper). Returns the number of rays that returned the first entry; `later` counts the others.
int CheckAgainstBruteForce(const Terrain& terrain, const LidarSpec& s, int stride, int* later) {
  LidarScan scan;
  MakeLidar(s).Scan(terrain, 0, &scan);
  const auto hits = ByRay(scan);
  double h_top = -1e9;
  for (double x = -1.0; x <= 17.0; x += 0.01) h_top = std::max(h_top, terrain.OriginalHeight(x));
  h_top += 3.0 * terrain.spec().lateral;
  const Vec3 o = s.mount_position;
  int first = 0;
  *later = 0;
  for (int j = 0; j < s.azimuths; j += stride) {
    for (int r = 0; r < s.rings; ++r) {
      const Vec3 d = Direction(Elevation(s, r), 2.0 * kPi * j / s.azimuths, s.mount_pitch);
      const Crossings c = BruteForce(terrain, o, d, s.max_range, h_top, 0.005, 2e-3);
      const auto it = hits.find(Key(r, j));
      const std::string ray = "ring " + std::to_string(r) + " az " + std::to_string(j);
      if (it == hits.end()) {
        EXPECT_FALSE(c.deep) << ray << ": missed the crossing at " << c.entries.back();
        continue;
      }
      if (c.entries.empty()) {
        ADD_FAILURE() << ray << ": no crossing expected";
        continue;
      }
      const double range = (it->second - o).norm();
      if (std::abs(range - c.entries.front()) <= 2e-3) {
        ++first;
        continue;
      }
      ++*later;
      bool matches = false;
      for (double e : c.entries) matches = matches || std::abs(range - e) <= 2e-3;
      EXPECT_TRUE(matches) << ray << ": range " << range << ", first entry " << c.entries.front();
    }
  }
  return first;
}

// A rough terrain with a slope, a pit and a cut trench: grazing rays on the plateau and the
// flanks, the trench walls.
TEST(LidarTest, FirstCrossingMatchesABruteForceMarch) {
  TerrainSpec ts;
  ts.slope = 30.0 * kDeg;
  ts.pit_depth = 0.8;
  ts.roughness = 0.06;
  ts.lateral = 0.08;
  Terrain terrain = MakeTerrain(ts);
  ASSERT_GT(terrain.CutToSegment(Vec2(4.0, -0.6), Vec2(7.5, 0.3)), 0.5);
  int later = 0;
  const int first = CheckAgainstBruteForce(terrain, NoiseFree(), 18, &later);
  EXPECT_GT(first, 500);
  EXPECT_LE(later, 2);
}

// A scanner lowered into a deep trench: rays that rise can only be stopped by the walls, which
// the slope bound of the surface does not see.
TEST(LidarTest, ScannerInATrenchSeesItsWalls) {
  TerrainSpec ts = FlatSpec(0.0);
  ts.roughness = 0.03;
  Terrain terrain = MakeTerrain(ts);
  ASSERT_GT(terrain.CutToSegment(Vec2(2.0, -4.0), Vec2(14.0, -4.0)), 40.0);
  LidarSpec s = NoiseFree();
  s.mount_position = Vec3(8.0, -2.0, 0.0);
  s.mount_pitch = 0.0;
  int later = 0;
  const int first = CheckAgainstBruteForce(terrain, s, 25, &later);
  EXPECT_GT(first, 1000);
  EXPECT_EQ(later, 0);
  // Straight to the side every ring meets the wall at |z| = cut_width / 2.
  LidarScan scan;
  MakeLidar(s).Scan(terrain, 0, &scan);
  const auto hits = ByRay(scan);
  const double half = 0.5 * ts.cut_width;
  for (int r = 0; r < s.rings; ++r) {
    const double e = Elevation(s, r);
    for (const auto& [j, side] : {std::pair<int, double>(450, 1.0), {1350, -1.0}}) {
      const auto it = hits.find(Key(r, j));
      ASSERT_NE(it, hits.end()) << "ring " << r << " az " << j;
      const Vec3 expected = s.mount_position + Vec3(0.0, half * std::tan(e), side * half);
      EXPECT_NEAR((it->second - expected).norm(), 0.0, 2e-3) << "ring " << r << " az " << j;
    }
  }
}

}  // namespace
}  // namespace xcv::sim
