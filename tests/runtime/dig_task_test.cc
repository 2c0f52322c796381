// DigTaskExtractor (xcv/dig_task.h) on the simulator's terrains scanned by its LiDAR: the ground
// slope beside a trench and the trench depth below it, against the terrain's ground truth.
#include "xcv/dig_task.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>

#include <gtest/gtest.h>

#include "xcv/sim/lidar.h"
#include "xcv/sim/terrain.h"
#include "xcv/types.h"

#include "support/alloc_guard.h"

namespace xcv {
namespace {

constexpr double kDeg = kPi / 180.0;

struct Case {
  double slope_deg, pit_depth;
  double cut_depth;  // a trench cut this far below the original surface over x in [6.5, 9] m
  std::uint64_t seed;
};

struct Scanned {
  sim::TerrainSpec spec;
  sim::Terrain terrain;
  TerrainPoints points;
};

Scanned Make(const Case& c) {
  Scanned s;
  s.spec.slope = c.slope_deg * kDeg;
  s.spec.pit_depth = c.pit_depth;
  s.spec.pit_center = 8.0;
  s.spec.seed = c.seed;
  EXPECT_TRUE(sim::Terrain::Make(s.spec, &s.terrain).ok());
  if (c.cut_depth > 0.0) {
    // A trench like a dig leaves: down at 9 m, along, up at 6.5 m.
    const double x0 = 9.0, x1 = 6.5;
    const Vec2 a(x0 + 0.3, s.terrain.OriginalHeight(x0 + 0.3));
    const Vec2 b(x0, s.terrain.OriginalHeight(x0) - c.cut_depth);
    const Vec2 d(x1, s.terrain.OriginalHeight(x1) - c.cut_depth);
    const Vec2 e(x1 - 0.3, s.terrain.OriginalHeight(x1 - 0.3));
    s.terrain.CutToSegment(a, b);
    s.terrain.CutToSegment(b, d);
    s.terrain.CutToSegment(d, e);
  }
  sim::LidarSpec ls;
  ls.seed = c.seed;
  sim::Lidar lidar;
  EXPECT_TRUE(sim::Lidar::Make(ls, &lidar).ok());
  sim::LidarScan scan;
  lidar.Scan(s.terrain, 0, &scan);
  s.points = scan.points;
  return s;
}

// Deepest point of the trench below the ground's ramp (without the pit), from the terrain.
double TrueDepth(const Scanned& s) {
  const double a = std::tan(s.spec.slope);
  double depth = 0.0;
  for (double x = 4.0; x <= 10.5; x += 0.02) {
    const double ramp =
        s.spec.ground_level +
        a * (std::clamp(x, s.spec.slope_start, s.spec.slope_end) - s.spec.slope_start);
    depth = std::max(depth, ramp - s.terrain.Height(x));
  }
  return depth;
}

TEST(DigTask, GroundSlopeAndTrenchDepthMatchTheTerrain) {
  const Case cases[] = {{0.0, 0.5, 0.0, 1},  {0.0, 0.5, 0.9, 2},  {0.0, 0.4, 1.3, 3},
                        {20.0, 0.5, 0.0, 4}, {20.0, 0.5, 0.8, 5}, {20.0, 0.5, 1.2, 6},
                        {28.0, 0.5, 0.7, 7}, {10.0, 0.3, 1.0, 8}};
  DigTaskExtractor ex;
  ASSERT_TRUE(ex.Init(DigTaskParams{}, 40000).ok());
  for (const Case& c : cases) {
    const Scanned s = Make(c);
    DigTask t;
    ASSERT_EQ(ex.Extract(s.points, &t), TerrainFeatureStatus::kOk)
        << c.slope_deg << " deg, cut " << c.cut_depth;
    const double depth = TrueDepth(s);
    // The eq. 8 fit on the uncut ground beside the trench: the terrain's slope.
    EXPECT_NEAR(t.task.slope, c.slope_deg * kDeg, 1.5 * kDeg)
        << c.slope_deg << " deg, cut " << c.cut_depth;
    // Uncut: the pit, through 3 cm roughness and range noise. Cut: the scanner looks into the
    // trench from 3.1 m up, so its near wall hides part of the bottom and the deepest point
    // seen lies up to ~0.25 m above the true one (worst: 28 deg, where the slope also limits
    // the view).
    EXPECT_NEAR(t.task.depth, depth, c.cut_depth > 0.0 ? 0.25 : 0.1)
        << c.slope_deg << " deg, cut " << c.cut_depth;
    EXPECT_LE(t.task.depth, depth + 0.1) << c.slope_deg << " deg, cut " << c.cut_depth;
    // The trench fitted by eq. 8 alone would not give the ground's slope once it is cut deep.
    EXPECT_GT(t.trench_bins, 12);
  }
}

TEST(DigTask, DeeperTrenchReadsDeeper) {
  DigTaskExtractor ex;
  ASSERT_TRUE(ex.Init(DigTaskParams{}, 40000).ok());
  for (double slope : {0.0, 20.0}) {
    double last = 0.0;
    for (double cut : {0.0, 0.6, 0.9, 1.2}) {
      const Scanned s = Make({slope, 0.5, cut, 11});
      DigTask t;
      ASSERT_EQ(ex.Extract(s.points, &t), TerrainFeatureStatus::kOk) << slope << " " << cut;
      EXPECT_GT(t.task.depth, last + 0.1) << slope << " deg, cut " << cut;
      EXPECT_NEAR(t.task.slope, slope * kDeg, 1.5 * kDeg) << slope << " deg, cut " << cut;
      last = t.task.depth;
    }
  }
}

TEST(DigTask, ExtractDoesNotAllocate) {
  DigTaskExtractor ex;
  ASSERT_TRUE(ex.Init(DigTaskParams{}, 40000).ok());
  const Scanned s = Make({20.0, 0.5, 0.8, 9});
  DigTask t;
  ex.Extract(s.points, &t);  // warm
  testing::AllocationGuard guard;
  const TerrainFeatureStatus st = ex.Extract(s.points, &t);
  EXPECT_EQ(guard.allocations(), 0u);
  EXPECT_EQ(st, TerrainFeatureStatus::kOk);
}

TEST(DigTask, DefinedStatusesOnBadInput) {
  DigTaskExtractor ex;
  DigTask t;
  TerrainPoints few(10, 3);
  few.setZero();
  EXPECT_EQ(ex.Extract(few, &t), TerrainFeatureStatus::kInvalidInput);  // not initialised
  ASSERT_TRUE(ex.Init(DigTaskParams{}, 100).ok());
  TerrainPoints many(101, 3);
  many.setZero();
  EXPECT_EQ(ex.Extract(many, &t), TerrainFeatureStatus::kInvalidInput);  // over max_points
  EXPECT_TRUE(std::isnan(t.task.slope));
  EXPECT_EQ(ex.Extract(few, &t), TerrainFeatureStatus::kTooFewPoints);
  EXPECT_TRUE(std::isnan(t.task.depth));
  // Only the trench band: the ground beside it is missing.
  const Scanned s = Make({0.0, 0.5, 0.8, 10});
  TerrainPoints trench(s.points.rows(), 3);
  Eigen::Index n = 0;
  for (Eigen::Index i = 0; i < s.points.rows(); ++i) {
    if (std::abs(s.points(i, 2)) < 0.5) trench.row(n++) = s.points.row(i);
  }
  DigTaskExtractor big;
  ASSERT_TRUE(big.Init(DigTaskParams{}, 40000).ok());
  EXPECT_EQ(big.Extract(trench.topRows(n), &t), TerrainFeatureStatus::kTooFewPoints);
}

// Randomised scans (the extraction runs on the machine on every scan it is given): seeded
// simulated terrains (slope 0-40 deg, pit 0-1.2 m, roughness 0-0.1 m, trench cuts 0-1.5 m),
// each scanned and then damaged in one of eight ways (as scanned; 1-30 % of the points NaN or
// infinite; 5 % gross outliers up to 50 m away; every point moved by 1e6 m; a vertical wall of
// points; all points on one spot; a random cloud in the ROI; only the first 0-80 points). Every
// call returns a status without allocating; kOk comes with finite task parameters (slope within
// +-pi/2, depth >= 0), anything else with NaN ones; the trench's x lies in the ROI when kOk.
TEST(DigTask, RandomisedScansGiveAStatusAndFiniteTasks) {
  DigTaskExtractor ex;
  ASSERT_TRUE(ex.Init(DigTaskParams{}, 40000).ok());
  std::mt19937_64 rng(20261222);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  const auto pick = [&](int n) { return static_cast<int>(unit(rng) * n) % n; };
  int ok = 0, failed = 0;
  for (int trial = 0; trial < 48; ++trial) {
    const Case c{40.0 * unit(rng), 1.2 * unit(rng), unit(rng) < 0.5 ? 1.5 * unit(rng) : 0.0,
                 static_cast<std::uint64_t>(trial + 100)};
    Scanned s = Make(c);
    TerrainPoints& p = s.points;
    const int kind = trial % 8;
    switch (kind) {
      case 1: {
        const double fraction = 0.01 + 0.29 * unit(rng);
        const double odd[] = {std::nan(""), HUGE_VAL, -HUGE_VAL};
        for (Eigen::Index i = 0; i < p.rows(); ++i) {
          if (unit(rng) < fraction) p(i, pick(3)) = odd[pick(3)];
        }
        break;
      }
      case 2:
        for (Eigen::Index i = 0; i < p.rows(); ++i) {
          if (unit(rng) < 0.05) p(i, pick(3)) += 100.0 * (unit(rng) - 0.5);
        }
        break;
      case 3:
        p.array() += 1e6;
        break;
      case 4:
        for (Eigen::Index i = 0; i < p.rows(); ++i) {
          p.row(i) << 7.0, 4.0 * unit(rng) - 2.0, 3.0 * unit(rng) - 1.5;
        }
        break;
      case 5:
        p.rowwise() = p.row(p.rows() / 2);
        break;
      case 6:
        for (Eigen::Index i = 0; i < p.rows(); ++i) {
          p.row(i) << 3.0 + 8.0 * unit(rng), 4.0 * unit(rng) - 2.0, 3.0 * unit(rng) - 1.5;
        }
        break;
      case 7:
        p = p.topRows(std::min<Eigen::Index>(p.rows(), pick(81))).eval();
        break;
      default:
        break;
    }
    DigTask t;
    TerrainFeatureStatus st;
    {
      testing::AllocationGuard guard;
      st = ex.Extract(p, &t);
      ASSERT_EQ(guard.allocations(), 0u) << trial;
    }
    ASSERT_EQ(st, t.status) << trial;
    if (st == TerrainFeatureStatus::kOk) {
      ++ok;
      ASSERT_TRUE(std::isfinite(t.task.slope) && std::isfinite(t.task.depth)) << trial;
      EXPECT_LT(std::abs(t.task.slope), 0.5 * kPi) << trial;
      EXPECT_GE(t.task.depth, 0.0) << trial;
      EXPECT_GE(t.trench_x, ex.params().extractor.x_min) << trial;
      EXPECT_LE(t.trench_x, ex.params().extractor.x_max) << trial;
    } else {
      ++failed;
      EXPECT_TRUE(std::isnan(t.task.slope) && std::isnan(t.task.depth)) << trial;
    }
    // Undamaged scans of these terrains are all usable.
    if (kind == 0) {
      EXPECT_EQ(st, TerrainFeatureStatus::kOk) << trial << ": " << c.slope_deg;
    }
  }
  std::printf("dig task robustness: %d scans gave T, %d a failure status\n", ok, failed);
  EXPECT_GT(ok, 8);
  EXPECT_GT(failed, 8);
}

TEST(DigTaskParams, ValidationNamesTheField) {
  std::string why;
  DigTaskParams p;
  EXPECT_TRUE(p.IsValid(&why)) << why;
  p.trench_half_width = 1.0;  // overlaps the ground band
  EXPECT_FALSE(p.IsValid(&why));
  EXPECT_NE(why.find("trench_half_width"), std::string::npos) << why;
  p = DigTaskParams{};
  p.extractor.tukey_c = -1.0;
  EXPECT_FALSE(p.IsValid(&why));
  EXPECT_NE(why.find("extractor."), std::string::npos) << why;
  DigTaskExtractor ex;
  EXPECT_FALSE(ex.Init(p, 100).ok());
  p = DigTaskParams{};
  p.ground_z_max = 0.5;
  EXPECT_FALSE(p.IsValid(&why));
  EXPECT_EQ(why.rfind("ground_z_max: ", 0), 0u) << why;
}

// The model file's form (payload.dig_task) and the header's numbers: one field list, every
// field of either form comes back.
TEST(DigTaskParams, JsonAndNumbersRoundTrip) {
  DigTaskParams p;
  p.trench_half_width = 0.5;
  p.ground_z_min = 0.7;
  p.ground_z_max = 2.0;
  p.extractor.x_max = 10.0;
  p.extractor.ray_binning = false;
  p.extractor.pit_on_ramp = false;
  p.extractor.min_bins = 15;
  p.extractor.max_lm_trials = 2500;
  p.extractor.comparison_scale_min = 0.03;
  const std::vector<double> v = DigTaskNumbers(p);
  const std::vector<std::string> names = DigTaskNumberNames();
  ASSERT_EQ(v.size(), names.size());
  EXPECT_EQ(names.front(), "trench_half_width");
  EXPECT_EQ(names.back(), "extractor.max_lm_trials");
  EXPECT_NE(v, DigTaskNumbers(DigTaskParams{}));
  DigTaskParams back;
  ASSERT_TRUE(ParseDigTaskParams(DigTaskParamsToJson(p), "t", &back).ok());
  EXPECT_EQ(DigTaskNumbers(back), v);
  EXPECT_FALSE(back.extractor.ray_binning);
  EXPECT_EQ(back.extractor.min_bins, 15);
  EXPECT_EQ(back.extractor.x_max, 10.0);
  DigTaskParams from_numbers;
  ASSERT_TRUE(DigTaskParamsFromNumbers(v.data(), v.size(), "d", &from_numbers).ok());
  EXPECT_EQ(DigTaskNumbers(from_numbers), v);
  EXPECT_EQ(from_numbers.extractor.max_lm_trials, 2500);
  // Every JSON field is one number (the extractor's z_min / z_max are not in either form).
  const Json j = DigTaskParamsToJson(p);
  EXPECT_EQ(j.size() - 1 + j["extractor"].size(), v.size());
}

TEST(DigTaskParams, BadNumbersAreNamed) {
  std::vector<double> v = DigTaskNumbers(DigTaskParams{});
  DigTaskParams out;
  Status st = DigTaskParamsFromNumbers(v.data(), v.size() - 1, "dig_task", &out);
  EXPECT_NE(st.message().find("dig_task: expected " + std::to_string(v.size()) + " numbers"),
            std::string::npos)
      << st.message();
  const std::vector<std::string> names = DigTaskNumberNames();
  auto at = [&](const std::string& name) {
    return static_cast<std::size_t>(std::find(names.begin(), names.end(), name) - names.begin());
  };
  std::vector<double> w = v;
  w[at("extractor.min_bins")] = 12.5;
  st = DigTaskParamsFromNumbers(w.data(), w.size(), "dig_task", &out);
  EXPECT_EQ(st.message(), "dig_task.extractor.min_bins: expected an integer");
  w = v;
  w[at("extractor.ray_binning")] = 2.0;
  st = DigTaskParamsFromNumbers(w.data(), w.size(), "dig_task", &out);
  EXPECT_EQ(st.message(), "dig_task.extractor.ray_binning: expected 0 or 1");
  w = v;
  w[at("ground_z_min")] = 0.1;  // below the trench band
  st = DigTaskParamsFromNumbers(w.data(), w.size(), "dig_task", &out);
  EXPECT_EQ(st.message().rfind("dig_task.trench_half_width: ", 0), 0u) << st.message();
}

}  // namespace
}  // namespace xcv
