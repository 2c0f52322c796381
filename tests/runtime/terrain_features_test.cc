// Terrain task parameters against known truth: exact recovery from noise-free points sampled
// from eq. (8), the simulator's terrains seen by its LiDAR (roughness, range noise, dropouts),
// gross outliers, determinism, bad input and the allocation guard.
#include "xcv/terrain_features.h"

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "xcv/sim/lidar.h"
#include "xcv/sim/terrain.h"
#include "xcv/types.h"

#include "support/alloc_guard.h"

namespace xcv {
namespace {

constexpr double kDeg = kPi / 180.0;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// Uniform in [0, 1) from the raw 64-bit output, identical on every platform.
double Uniform(std::mt19937_64& rng) { return static_cast<double>(rng() >> 11) * 0x1.0p-53; }

TerrainFeatureExtractor MakeExtractor(const TerrainFeatureParams& params = TerrainFeatureParams(),
                                      std::size_t max_points = 100000) {
  TerrainFeatureExtractor ex;
  const Status st = ex.Init(params, max_points);
  EXPECT_TRUE(st.ok()) << st.ToString();
  return ex;
}

// Noise-free points of `truth` from x0 to x1: one abscissa per profile bin (so that every bin's
// median is an exact sample of the surface), each repeated at five lateral positions.
std::vector<double> ModelPoints(const TerrainSurface& truth, double x0, double x1,
                                const TerrainFeatureParams& p) {
  std::vector<double> xyz;
  long last_bin = -1;
  for (double x = x0; x <= x1; x += 0.0005) {
    const double y = truth.Height(x);
    const double u = p.ray_binning
                         ? (std::atan2(p.sensor_y - y, x - p.sensor_x) + 0.5 * kPi) / p.bin_angle
                         : (x - p.x_min) / p.bin_width;
    const long bin = static_cast<long>(std::floor(u));
    const double frac = u - static_cast<double>(bin);
    if (bin == last_bin || frac < 0.3 || frac > 0.7) continue;  // well inside one new bin
    last_bin = bin;
    for (double z : {-1.2, -0.6, 0.0, 0.6, 1.2}) xyz.insert(xyz.end(), {x, y, z});
  }
  return xyz;
}

void ExpectRecovers(const TerrainSurface& truth, const TerrainFeatures& f, double x1_reported,
                    double x2_reported, double tol) {
  ASSERT_EQ(f.status, TerrainFeatureStatus::kOk) << TerrainFeatureStatusName(f.status);
  EXPECT_NEAR(f.slope, std::atan(truth.a), tol);
  EXPECT_NEAR(f.depth, truth.d, tol);
  EXPECT_NEAR(f.surface.a, truth.a, tol);
  EXPECT_NEAR(f.surface.b, truth.b, tol);
  EXPECT_NEAR(f.surface.x1, x1_reported, tol);
  EXPECT_NEAR(f.surface.x2, x2_reported, tol);
  if (truth.d > 0.0) {
    EXPECT_NEAR(f.surface.x_o, truth.x_o, tol);
    EXPECT_NEAR(f.surface.c, truth.c, tol);
  }
  EXPECT_LT(f.rms_residual, tol);
  EXPECT_EQ(f.inlier_bins, f.bins_used);
}

// Largest error of the identifiable parameters (x_o and c mean nothing without a pit).
double MaxError(const TerrainSurface& truth, const TerrainFeatures& f) {
  const bool pit = truth.d > 0.0;
  const double e[] = {std::abs(f.surface.a - truth.a), std::abs(f.surface.b - truth.b),
                      std::abs(f.surface.d - truth.d),
                      pit ? std::abs(f.surface.x_o - truth.x_o) : 0.0,
                      pit ? std::abs(f.surface.c - truth.c) : 0.0};
  double m = 0.0;
  for (double v : e) m = std::max(m, v);
  return m;
}

TEST(TerrainSurface, HeightIsEquation8) {
  const TerrainSurface s{0.3, -1.5, 5.0, 9.0, 0.4, 7.0, 1.8};
  for (double x : {2.0, 5.0, 6.3, 7.0, 8.8, 9.0, 12.0}) {
    const double clamped = std::min(std::max(x, 5.0), 9.0);
    const double expected = 0.3 * clamped - 1.5 - 0.4 * std::exp(-(x - 7.0) * (x - 7.0) / 1.8);
    EXPECT_DOUBLE_EQ(s.Height(x), expected) << x;
  }
  EXPECT_DOUBLE_EQ(s.PitSigma(), std::sqrt(0.9));
  const double xs[3] = {4.0, 7.0, 10.0};
  double ys[3];
  EvaluateTerrainSurface(s, xs, 3, ys);
  for (int i = 0; i < 3; ++i) EXPECT_DOUBLE_EQ(ys[i], s.Height(xs[i]));
  EvaluateTerrainSurface(s, nullptr, 3, ys);  // no-op
  TerrainSurface bad = s;
  bad.c = 0.0;
  EXPECT_TRUE(std::isnan(bad.Height(7.0)));
  EXPECT_TRUE(std::isnan(s.Height(kNaN)));
}

TEST(TerrainFeatureParams, ValidationNamesTheField) {
  std::string why;
  EXPECT_TRUE(TerrainFeatureParams().IsValid(&why)) << why;
  auto expect_bad = [](TerrainFeatureParams p, const std::string& field) {
    std::string msg;
    EXPECT_FALSE(p.IsValid(&msg)) << field;
    EXPECT_NE(msg.find(field), std::string::npos) << msg;
    TerrainFeatureExtractor ex;
    const Status st = ex.Init(p, 100);
    EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
    EXPECT_NE(st.message().find(field), std::string::npos) << st.message();
    EXPECT_FALSE(ex.initialized());
  };
  TerrainFeatureParams p;
  p.x_max = 2.0;
  expect_bad(p, "x_max");
  p = TerrainFeatureParams();
  p.z_min = kNaN;
  expect_bad(p, "z_min");
  p = TerrainFeatureParams();
  p.sensor_x = 3.5;
  expect_bad(p, "sensor_x");
  p = TerrainFeatureParams();
  p.bin_angle = 1e-6;
  expect_bad(p, "bin_angle");
  p = TerrainFeatureParams();
  p.min_bins = 5;
  expect_bad(p, "min_bins");
  p = TerrainFeatureParams();
  p.pit_sigma_max = 0.2;
  expect_bad(p, "pit_sigma_max");
  p = TerrainFeatureParams();
  p.starts = 0;
  expect_bad(p, "starts");
  p = TerrainFeatureParams();
  p.max_non_finite_fraction = 1.5;
  expect_bad(p, "max_non_finite_fraction");
  p = TerrainFeatureParams();
  p.max_lm_trials = TerrainFeatureParams::kMaxLmTrials + 1;  // Begin's time is the model's
  expect_bad(p, "max_lm_trials");
  TerrainFeatureExtractor ex;
  EXPECT_EQ(ex.Init(TerrainFeatureParams(), 0).code(), StatusCode::kInvalidArgument);
}

// Points sampled exactly from eq. (8): every parameter comes back to rounding.
TEST(TerrainFeatures, RecoversNoiseFreeModelExactly) {
  const TerrainFeatureParams params;
  TerrainFeatureExtractor ex = MakeExtractor(params);
  const double pi_deg = kDeg;
  struct Case {
    const char* name;
    TerrainSurface truth;
    double x0, x1;  // sampled extent [m]
    double x1_reported, x2_reported;
  };
  const double a18 = std::tan(18.0 * pi_deg), a25 = std::tan(25.0 * pi_deg);
  const Case cases[] = {
      // Toe and crest inside the profile.
      {"toe and crest",
       {a18, 0.2 - a18 * 5.3, 5.3, 9.6, 0.45, 7.4, 2.0 * 0.9 * 0.9},
       4.03,
       10.8,
       5.3,
       9.6},
      // The slope continues beyond the ROI: x2 is reported at the ROI edge.
      {"slope beyond ROI",
       {a25, -a25 * 5.6, 5.6, 14.0, 0.6, 8.0, 2.0 * 1.1 * 1.1},
       4.4,
       10.2,
       5.6,
       params.x_max},
      // Flat ground with a pit: both breakpoints at the ROI edges.
      {"flat with pit",
       {0.0, -0.1, 0.0, 20.0, 0.7, 8.3, 2.0 * 1.3 * 1.3},
       4.5,
       11.0,
       params.x_min,
       params.x_max},
      // A slope without a pit: d = 0.
      {"no pit", {a18, 0.1 - a18 * 6.0, 6.0, 14.0, 0.0, 8.0, 2.0}, 4.5, 10.0, 6.0, params.x_max},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    const std::vector<double> xyz = ModelPoints(c.truth, c.x0, c.x1, params);
    TerrainFeatures f;
    ex.Extract(xyz.data(), xyz.size() / 3, &f);
    // The brief asks 1e-6; the fit converges to ~1e-11.
    ExpectRecovers(c.truth, f, c.x1_reported, c.x2_reported, 1e-8);
    std::printf("[ noise-free ] %-16s bins %3d  max parameter error %.1e  slope error %.1e rad\n",
                c.name, f.bins_used, MaxError(c.truth, f),
                std::abs(f.slope - std::atan(c.truth.a)));
  }
}

TEST(TerrainFeatures, RecoversNoiseFreeModelWithXBins) {
  TerrainFeatureParams params;
  params.ray_binning = false;
  TerrainFeatureExtractor ex = MakeExtractor(params);
  const double a = std::tan(20.0 * kDeg);
  const TerrainSurface truth{a, 0.3 - a * 5.5, 5.5, 9.5, 0.5, 7.5, 2.0};
  const std::vector<double> xyz = ModelPoints(truth, 4.2, 10.9, params);
  TerrainFeatures f;
  ex.Extract(xyz.data(), xyz.size() / 3, &f);
  ExpectRecovers(truth, f, 5.5, 9.5, 1e-8);
}

// ---------------------------------------------------------------------------------------------
// The simulator's terrains scanned by its LiDAR.

struct SimCase {
  double slope_deg, depth, center, sigma;
  std::uint64_t seed;
};

struct SimScan {
  sim::Terrain terrain;
  sim::LidarScan scan;
};

SimScan MakeScan(const SimCase& c, bool rough = true, bool noisy = true) {
  sim::TerrainSpec ts;
  ts.slope = c.slope_deg * kDeg;
  ts.pit_depth = c.depth;
  ts.pit_center = c.center;
  ts.pit_width = c.sigma;
  ts.seed = c.seed;
  if (!rough) ts.roughness = ts.lateral = 0.0;
  SimScan s;
  EXPECT_TRUE(sim::Terrain::Make(ts, &s.terrain).ok());
  sim::LidarSpec ls;  // the default mount: range noise 3 cm, dropouts 2 %
  ls.seed = c.seed;
  if (!noisy) ls.range_noise = ls.dropout = 0.0;
  sim::Lidar lidar;
  EXPECT_TRUE(sim::Lidar::Make(ls, &lidar).ok());
  lidar.Scan(s.terrain, 0, &s.scan);
  return s;
}

// Terrains whose pit the scanner sees whole (a 28 deg slope is seen up to x ~ 9.5 m, so its pit
// sits nearer), three seeds each (roughness, pit skew, noise and dropouts).
std::vector<SimCase> SimCases() {
  std::vector<SimCase> out;
  const SimCase base[] = {{0.0, 0.5, 8.5, 1.2, 0},  {10.0, 0.5, 8.5, 1.2, 0},
                          {10.0, 0.8, 8.5, 1.2, 0}, {20.0, 0.3, 7.5, 1.2, 0},
                          {20.0, 0.5, 7.5, 1.0, 0}, {28.0, 0.8, 7.5, 1.0, 0}};
  for (const SimCase& b : base) {
    for (std::uint64_t seed = 1; seed <= 3; ++seed) {
      SimCase c = b;
      c.seed = seed;
      out.push_back(c);
    }
  }
  return out;
}

TEST(TerrainFeatures, NoiseFreeSmoothSimulatedScansAreExactToTheSensorModel) {
  // Smooth terrain (no roughness, no lateral variation) and a noise-free scanner: only the
  // scanner's sampling separates the profile from eq. (8) (and the pit's seeded skew).
  TerrainFeatureExtractor ex = MakeExtractor();
  double worst_slope = 0.0, worst_depth = 0.0;
  for (const SimCase& c : SimCases()) {
    const SimScan s = MakeScan(c, false, false);
    TerrainFeatures f;
    ASSERT_EQ(ex.Extract(s.scan.points, &f), TerrainFeatureStatus::kOk);
    worst_slope = std::max(worst_slope, std::abs(f.slope / kDeg - c.slope_deg));
    worst_depth = std::max(worst_depth, std::abs(f.depth - c.depth));
  }
  std::printf("[ smooth sim ] worst slope error %.3f deg, depth error %.4f m\n", worst_slope,
              worst_depth);
  EXPECT_LT(worst_slope, 0.08);
  EXPECT_LT(worst_depth, 0.01);
}

// Range noise moves a return along its ray: bins along rays keep each ring's footprint intact,
// x bins cut its edges and tilt it (on smooth terrain the difference is all the sensor's).
TEST(TerrainFeatures, RayBinningRemovesTheRangeNoiseBias) {
  TerrainFeatureParams xbins;
  xbins.ray_binning = false;
  TerrainFeatureExtractor ray = MakeExtractor(), xbin = MakeExtractor(xbins);
  double err[2] = {0.0, 0.0}, rms[2] = {0.0, 0.0};  // ray bins, x bins
  int n = 0;
  for (std::uint64_t seed = 1; seed <= 3; ++seed) {
    for (const SimCase& base : {SimCase{28.0, 0.8, 7.5, 1.0, 0}, SimCase{28.0, 0.5, 8.5, 1.2, 0},
                                SimCase{20.0, 0.5, 7.5, 1.0, 0}}) {
      SimCase c = base;
      c.seed = seed;
      const SimScan s = MakeScan(c, /*rough=*/false, /*noisy=*/true);
      TerrainFeatures fr, fx;
      ASSERT_EQ(ray.Extract(s.scan.points, &fr), TerrainFeatureStatus::kOk);
      ASSERT_EQ(xbin.Extract(s.scan.points, &fx), TerrainFeatureStatus::kOk);
      err[0] += std::abs(fr.slope / kDeg - c.slope_deg);
      err[1] += std::abs(fx.slope / kDeg - c.slope_deg);
      rms[0] += fr.rms_residual;
      rms[1] += fx.rms_residual;
      ++n;
    }
  }
  std::printf(
      "[ binning ] smooth terrain, 3 cm range noise: mean slope error %.2f deg, profile rms %.1f "
      "mm along rays; %.2f deg, %.1f mm in x bins\n",
      err[0] / n, 1e3 * rms[0] / n, err[1] / n, 1e3 * rms[1] / n);
  EXPECT_LT(err[0] / n, 0.3);
  EXPECT_LT(err[0], err[1]);
  EXPECT_LT(2.0 * rms[0], rms[1]);
}

TEST(TerrainFeatures, TrialBudgetBoundsTheWork) {
  TerrainFeatureParams params;
  params.max_lm_trials = 40;
  TerrainFeatureExtractor ex = MakeExtractor(params);
  const SimScan s = MakeScan({20.0, 0.5, 7.5, 1.0, 1});
  TerrainFeatures f;
  EXPECT_EQ(ex.Extract(s.scan.points, &f), TerrainFeatureStatus::kOk);
  EXPECT_LE(f.iterations, 40);
  EXPECT_TRUE(std::isfinite(f.slope));
}

TEST(TerrainFeatures, SimulatedScansMatchTerrainTruth) {
  TerrainFeatureExtractor ex = MakeExtractor();
  double worst_slope = 0.0, worst_depth = 0.0, sum_slope = 0.0, sum_depth = 0.0;
  int n = 0;
  for (const SimCase& c : SimCases()) {
    const SimScan s = MakeScan(c);
    TerrainFeatures f;
    ASSERT_EQ(ex.Extract(s.scan.points, &f), TerrainFeatureStatus::kOk);
    const double es = f.slope / kDeg - c.slope_deg, ed = f.depth - c.depth;
    std::printf(
        "[ sim scan ] slope %4.1f deg pit %.1f m at %.1f m seed %d: slope error %+.2f deg, depth "
        "error %+.3f m (returns %zu, ROI %zu, bins %d, inliers %d, rms %.3f m)\n",
        c.slope_deg, c.depth, c.center, static_cast<int>(c.seed), es, ed, s.scan.size(),
        f.roi_points, f.bins_used, f.inlier_bins, f.rms_residual);
    // Per scan: the brief's 1.0 deg / 0.08 m, tightened to what these scans achieve.
    EXPECT_LT(std::abs(es), 0.85) << c.slope_deg << " " << c.depth << " seed " << c.seed;
    EXPECT_LT(std::abs(ed), 0.06) << c.slope_deg << " " << c.depth << " seed " << c.seed;
    worst_slope = std::max(worst_slope, std::abs(es));
    worst_depth = std::max(worst_depth, std::abs(ed));
    sum_slope += std::abs(es);
    sum_depth += std::abs(ed);
    ++n;
  }
  std::printf(
      "[ sim scan ] %d scans: slope error mean %.2f max %.2f deg, depth error mean %.3f "
      "max %.3f m\n",
      n, sum_slope / n, worst_slope, sum_depth / n, worst_depth);
  EXPECT_LT(sum_slope / n, 0.4);
  EXPECT_LT(sum_depth / n, 0.03);
}

// Gross outliers 1-3 m above or below the surface anywhere in the ROI.
TerrainPoints WithOutliers(const SimScan& s, std::size_t count, std::uint64_t seed) {
  const Eigen::Index m = s.scan.points.rows();
  TerrainPoints p(m + static_cast<Eigen::Index>(count), 3);
  p.topRows(m) = s.scan.points;
  std::mt19937_64 rng(seed);
  for (std::size_t k = 0; k < count; ++k) {
    const double x = 3.0 + 8.0 * Uniform(rng), z = -1.5 + 3.0 * Uniform(rng);
    const double off = (1.0 + 2.0 * Uniform(rng)) * (Uniform(rng) < 0.5 ? -1.0 : 1.0);
    p.row(m + static_cast<Eigen::Index>(k)) << x, s.terrain.Height3(x, z) + off, z;
  }
  return p;
}

TEST(TerrainFeatures, GrossOutliersBarelyMoveTheAnswer) {
  TerrainFeatureExtractor ex = MakeExtractor(TerrainFeatureParams(), 60000);
  const SimCase cases[] = {{0.0, 0.5, 8.5, 1.2, 1},
                           {10.0, 0.5, 8.5, 1.2, 2},
                           {20.0, 0.5, 7.5, 1.0, 3},
                           {28.0, 0.8, 7.5, 1.0, 1}};
  double worst[2][2] = {{0.0, 0.0}, {0.0, 0.0}};  // [5 % of the ROI, 5 % of the scan][slope, d]
  for (const SimCase& c : cases) {
    const SimScan s = MakeScan(c);
    TerrainFeatures clean;
    ASSERT_EQ(ex.Extract(s.scan.points, &clean), TerrainFeatureStatus::kOk);
    const std::size_t counts[2] = {clean.roi_points / 20, s.scan.size() / 20};
    for (int k = 0; k < 2; ++k) {
      const TerrainPoints p = WithOutliers(s, counts[k], 7 + c.seed);
      TerrainFeatures f;
      ASSERT_EQ(ex.Extract(p, &f), TerrainFeatureStatus::kOk);
      const double ds = std::abs(f.slope - clean.slope) / kDeg;
      const double dd = std::abs(f.depth - clean.depth);
      worst[k][0] = std::max(worst[k][0], ds);
      worst[k][1] = std::max(worst[k][1], dd);
      if (k == 0) {
        EXPECT_LT(ds, 0.5) << c.slope_deg;
        EXPECT_LT(dd, 0.05) << c.slope_deg;
      }
      if (k == 1) {
        EXPECT_GT(f.bins_used, f.inlier_bins);  // outlier bins were formed and rejected
      }
    }
  }
  std::printf("[ outliers ] 5%% of the ROI returns: answer moved by <= %.3f deg, %.4f m\n",
              worst[0][0], worst[0][1]);
  std::printf("[ outliers ] 5%% of all returns (~35%% of the ROI): moved by <= %.3f deg, %.4f m\n",
              worst[1][0], worst[1][1]);
  // Tightened to what is achieved (the brief asks 0.5 deg / 0.05 m for 5 % of the ROI).
  EXPECT_LT(worst[0][0], 0.15);
  EXPECT_LT(worst[0][1], 0.01);
  EXPECT_LT(worst[1][0], 0.2);
  EXPECT_LT(worst[1][1], 0.02);
}

bool BitIdentical(const TerrainFeatures& a, const TerrainFeatures& b) {
  const double va[] = {a.slope,      a.depth,        a.surface.a,     a.surface.b,
                       a.surface.x1, a.surface.x2,   a.surface.d,     a.surface.x_o,
                       a.surface.c,  a.rms_residual, a.residual_scale};
  const double vb[] = {b.slope,      b.depth,        b.surface.a,     b.surface.b,
                       b.surface.x1, b.surface.x2,   b.surface.d,     b.surface.x_o,
                       b.surface.c,  b.rms_residual, b.residual_scale};
  return std::memcmp(va, vb, sizeof va) == 0 && a.status == b.status &&
         a.roi_points == b.roi_points && a.non_finite_points == b.non_finite_points &&
         a.bins_used == b.bins_used && a.inlier_bins == b.inlier_bins && a.passes == b.passes &&
         a.iterations == b.iterations;
}

TEST(TerrainFeatures, DeterministicBitIdentical) {
  const SimScan s = MakeScan({20.0, 0.5, 7.5, 1.0, 2});
  const TerrainPoints noisy = WithOutliers(s, 800, 11);
  TerrainFeatureExtractor ex = MakeExtractor();
  TerrainFeatureExtractor other = MakeExtractor();
  for (const TerrainPoints* p : {&s.scan.points, &noisy}) {
    TerrainFeatures a, b, c;
    ASSERT_EQ(ex.Extract(*p, &a), TerrainFeatureStatus::kOk);
    ASSERT_EQ(ex.Extract(*p, &b), TerrainFeatureStatus::kOk);
    ASSERT_EQ(other.Extract(p->data(), static_cast<std::size_t>(p->rows()), &c),
              TerrainFeatureStatus::kOk);
    EXPECT_TRUE(BitIdentical(a, b));
    EXPECT_TRUE(BitIdentical(a, c));
  }
}

TEST(TerrainFeatures, BlockOfAMatrixGivesTheSameAnswer) {
  const SimScan s = MakeScan({10.0, 0.5, 8.5, 1.2, 1});
  TerrainPoints padded(s.scan.points.rows() + 50, 3);
  padded.setConstant(kNaN);
  padded.bottomRows(s.scan.points.rows()) = s.scan.points;
  TerrainFeatureExtractor ex = MakeExtractor();
  TerrainFeatures a, b;
  ex.Extract(s.scan.points, &a);
  ex.Extract(padded.bottomRows(s.scan.points.rows()), &b);
  EXPECT_EQ(a.status, TerrainFeatureStatus::kOk);
  EXPECT_TRUE(BitIdentical(a, b));
}

// ---------------------------------------------------------------------------------------------
// Bad input gives a status, never undefined behaviour.

void ExpectFailureOutputs(const TerrainFeatures& f) {
  EXPECT_TRUE(std::isnan(f.slope));
  EXPECT_TRUE(std::isnan(f.depth));
  EXPECT_TRUE(std::isnan(f.surface.a));
  EXPECT_TRUE(std::isnan(f.rms_residual));
}

TEST(TerrainFeatures, BadInputGivesTheDocumentedStatus) {
  TerrainFeatureExtractor ex = MakeExtractor(TerrainFeatureParams(), 50000);
  TerrainFeatures f;

  // Not initialised, null points, too many points, null output.
  TerrainFeatureExtractor uninit;
  const double one[3] = {5.0, 0.0, 0.0};
  EXPECT_EQ(uninit.Extract(one, 1, &f), TerrainFeatureStatus::kInvalidInput);
  EXPECT_EQ(f.status, TerrainFeatureStatus::kInvalidInput);
  ExpectFailureOutputs(f);
  EXPECT_EQ(ex.Extract(nullptr, 10, &f), TerrainFeatureStatus::kInvalidInput);
  EXPECT_EQ(ex.Extract(one, 1, nullptr), TerrainFeatureStatus::kInvalidInput);
  std::vector<double> big(3 * 50001, 1.0);
  EXPECT_EQ(ex.Extract(big.data(), 50001, &f), TerrainFeatureStatus::kInvalidInput);

  // Empty scan.
  EXPECT_EQ(ex.Extract(nullptr, 0, &f), TerrainFeatureStatus::kTooFewPoints);
  ExpectFailureOutputs(f);
  EXPECT_EQ(f.roi_points, 0u);

  // All points outside the ROI (behind, beside, beyond).
  const SimScan s = MakeScan({20.0, 0.5, 7.5, 1.0, 1});
  TerrainPoints outside = s.scan.points;
  for (Eigen::Index i = 0; i < outside.rows(); ++i) {
    const double x = outside(i, 0), z = outside(i, 2);
    if (x >= 3.0 && x <= 11.0 && std::abs(z) <= 1.5) outside(i, 2) = 1.6 + std::abs(z);
  }
  EXPECT_EQ(ex.Extract(outside, &f), TerrainFeatureStatus::kTooFewPoints);
  EXPECT_EQ(f.roi_points, 0u);
  ExpectFailureOutputs(f);

  // Too few points: 40 ROI returns (< min_roi_points), then many returns in a 1 m strip
  // (profile extent < min_profile_extent).
  std::vector<double> few;
  for (Eigen::Index i = 0; i < s.scan.points.rows() && few.size() < 3 * 40; ++i) {
    const double x = s.scan.points(i, 0), z = s.scan.points(i, 2);
    if (x >= 3.0 && x <= 11.0 && std::abs(z) <= 1.5) {
      few.insert(few.end(), {x, s.scan.points(i, 1), z});
    }
  }
  EXPECT_EQ(ex.Extract(few.data(), few.size() / 3, &f), TerrainFeatureStatus::kTooFewPoints);
  EXPECT_EQ(f.roi_points, 40u);
  std::vector<double> strip;
  for (Eigen::Index i = 0; i < s.scan.points.rows(); ++i) {
    const double x = s.scan.points(i, 0), z = s.scan.points(i, 2);
    if (x >= 6.0 && x <= 7.0 && std::abs(z) <= 1.5) {
      strip.insert(strip.end(), {x, s.scan.points(i, 1), z});
    }
  }
  EXPECT_EQ(ex.Extract(strip.data(), strip.size() / 3, &f), TerrainFeatureStatus::kTooFewPoints);
  EXPECT_GT(f.roi_points, 100u);

  // NaN and infinite points are skipped and counted: the answer equals that of the scan without
  // them.
  TerrainPoints holes = s.scan.points;
  TerrainPoints kept(holes.rows(), 3);
  Eigen::Index nkept = 0;
  std::size_t nbad = 0;
  for (Eigen::Index i = 0; i < holes.rows(); ++i) {
    if (i % 10 == 3) {
      holes(i, i % 3) = (i % 20 == 3) ? kNaN : std::numeric_limits<double>::infinity();
      ++nbad;
    } else {
      kept.row(nkept++) = holes.row(i);
    }
  }
  TerrainFeatures with_holes, without;
  EXPECT_EQ(ex.Extract(holes, &with_holes), TerrainFeatureStatus::kOk);
  EXPECT_EQ(ex.Extract(kept.topRows(nkept), &without), TerrainFeatureStatus::kOk);
  EXPECT_EQ(with_holes.non_finite_points, nbad);
  EXPECT_EQ(without.non_finite_points, 0u);
  EXPECT_EQ(with_holes.slope, without.slope);
  EXPECT_EQ(with_holes.depth, without.depth);
  EXPECT_EQ(with_holes.surface.x_o, without.surface.x_o);

  // Mostly non-finite (a sensor fault): kNotFinite.
  TerrainPoints nan_scan = s.scan.points;
  for (Eigen::Index i = 0; i < nan_scan.rows(); ++i) {
    if (i % 4 != 0) nan_scan(i, 1) = kNaN;
  }
  EXPECT_EQ(ex.Extract(nan_scan, &f), TerrainFeatureStatus::kNotFinite);
  ExpectFailureOutputs(f);
  nan_scan.setConstant(kNaN);
  EXPECT_EQ(ex.Extract(nan_scan, &f), TerrainFeatureStatus::kNotFinite);
  EXPECT_EQ(f.non_finite_points, static_cast<std::size_t>(nan_scan.rows()));

  // Absurd but finite values: ignored by the height band, never overflow.
  TerrainPoints huge = s.scan.points;
  for (Eigen::Index i = 0; i < huge.rows(); i += 7) huge(i, 1) = 1e300;
  EXPECT_EQ(ex.Extract(huge, &f), TerrainFeatureStatus::kOk);
  EXPECT_NEAR(f.slope / kDeg, 20.0, 1.0);

  // Status names.
  EXPECT_STREQ(TerrainFeatureStatusName(TerrainFeatureStatus::kOk), "ok");
  EXPECT_STREQ(TerrainFeatureStatusName(TerrainFeatureStatus::kTooFewPoints), "too_few_points");
  EXPECT_STREQ(TerrainFeatureStatusName(TerrainFeatureStatus::kNotFinite), "not_finite");
  EXPECT_STREQ(TerrainFeatureStatusName(TerrainFeatureStatus::kFitFailed), "fit_failed");
  EXPECT_STREQ(TerrainFeatureStatusName(TerrainFeatureStatus::kInvalidInput), "invalid_input");
}

TEST(TerrainFeatures, ExtractDoesNotAllocate) {
  const SimScan s = MakeScan({28.0, 0.8, 7.5, 1.0, 1});
  const TerrainPoints noisy = WithOutliers(s, s.scan.size() / 20, 5);  // runs the second pass
  const std::vector<double> empty;
  TerrainFeatureExtractor ex = MakeExtractor(TerrainFeatureParams(), 60000);
  TerrainFeatures f, g, h;
  {
    testing::AllocationGuard guard;
    ex.Extract(s.scan.points, &f);
    ex.Extract(noisy, &g);
    ex.Extract(noisy.data(), static_cast<std::size_t>(noisy.rows()), &g);
    ex.Extract(nullptr, 0, &h);
    EXPECT_EQ(guard.allocations(), 0u);
  }
  EXPECT_EQ(f.status, TerrainFeatureStatus::kOk);
  EXPECT_EQ(g.status, TerrainFeatureStatus::kOk);
  EXPECT_EQ(g.passes, 2);
  EXPECT_EQ(h.status, TerrainFeatureStatus::kTooFewPoints);
}

TEST(TerrainFeatures, ProfileAccessorsDescribeTheLastScan) {
  const SimScan s = MakeScan({10.0, 0.5, 8.5, 1.2, 1});
  TerrainFeatureExtractor ex = MakeExtractor();
  TerrainFeatures f;
  ASSERT_EQ(ex.Extract(s.scan.points, &f), TerrainFeatureStatus::kOk);
  ASSERT_EQ(ex.profile_size(), f.bins_used);
  std::size_t returns = 0;
  int inliers = 0;
  for (int i = 0; i < ex.profile_size(); ++i) {
    if (i > 0) {
      EXPECT_GE(ex.profile_x(i), ex.profile_x(i - 1));
    }
    EXPECT_GE(ex.profile_count(i), ex.params().min_points_per_bin);
    returns += static_cast<std::size_t>(ex.profile_count(i));
    inliers += ex.profile_weight(i) > 0.0 ? 1 : 0;
    // The fitted surface passes near every inlier bin.
    if (ex.profile_weight(i) > 0.0) {
      EXPECT_NEAR(f.surface.Height(ex.profile_x(i)), ex.profile_y(i), 0.25);
    }
  }
  EXPECT_LE(returns, f.roi_points);
  EXPECT_EQ(inliers, f.inlier_bins);
}

}  // namespace
}  // namespace xcv
