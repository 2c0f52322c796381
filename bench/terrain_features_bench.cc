// Speed of the terrain task parameters (xcv::TerrainFeatureExtractor::Extract), which runs on the
// machine at 10 Hz; target <= 5 ms for a 30k-point scan. Scans of a 20 deg slope with a 0.5 m
// pit by the simulated LiDAR: the default scanner (1800 azimuths, ~14k returns), a 4000-azimuth
// one (~30k returns), and the latter with 5 % gross outliers 1-3 m off the surface in the ROI.
// Run: build/release/bench/xcv_terrain_features_bench [--benchmark_repetitions=10]
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>

#include <benchmark/benchmark.h>

#include "xcv/sim/lidar.h"
#include "xcv/sim/terrain.h"
#include "xcv/terrain_features.h"
#include "xcv/types.h"

namespace {

constexpr double kDeg = xcv::kPi / 180.0;

void Check(const xcv::Status& st) {
  if (!st.ok()) {
    std::fprintf(stderr, "%s\n", st.ToString().c_str());
    std::abort();
  }
}

struct Scene {
  xcv::sim::Terrain terrain;
  xcv::TerrainPoints points;
};

Scene MakeScene(int azimuths, double outlier_fraction) {
  xcv::sim::TerrainSpec ts;
  ts.slope = 20.0 * kDeg;
  ts.pit_depth = 0.5;
  ts.pit_center = 7.5;
  ts.pit_width = 1.0;
  Scene s;
  Check(xcv::sim::Terrain::Make(ts, &s.terrain));
  xcv::sim::LidarSpec ls;
  ls.azimuths = azimuths;
  xcv::sim::Lidar lidar;
  Check(xcv::sim::Lidar::Make(ls, &lidar));
  xcv::sim::LidarScan scan;
  lidar.Scan(s.terrain, 0, &scan);
  const Eigen::Index m = scan.points.rows();
  const auto extra = static_cast<Eigen::Index>(outlier_fraction * static_cast<double>(m));
  s.points.resize(m + extra, 3);
  s.points.topRows(m) = scan.points;
  std::mt19937_64 rng(3);
  auto uniform = [&rng] { return static_cast<double>(rng() >> 11) * 0x1.0p-53; };
  for (Eigen::Index k = 0; k < extra; ++k) {
    const double x = 3.0 + 8.0 * uniform(), z = -1.5 + 3.0 * uniform();
    const double off = (1.0 + 2.0 * uniform()) * (uniform() < 0.5 ? -1.0 : 1.0);
    s.points.row(m + k) << x, s.terrain.Height3(x, z) + off, z;
  }
  return s;
}

void BM_Extract(benchmark::State& state) {
  const Scene scene =
      MakeScene(static_cast<int>(state.range(0)), 0.01 * static_cast<double>(state.range(1)));
  xcv::TerrainFeatureExtractor ex;
  Check(ex.Init(xcv::TerrainFeatureParams(), static_cast<std::size_t>(scene.points.rows())));
  xcv::TerrainFeatures f;
  for (auto _ : state) {
    ex.Extract(scene.points, &f);
    benchmark::DoNotOptimize(&f);
    benchmark::ClobberMemory();
  }
  if (f.status != xcv::TerrainFeatureStatus::kOk) state.SkipWithError("extraction failed");
  state.counters["points"] = static_cast<double>(scene.points.rows());
  state.counters["roi_points"] = static_cast<double>(f.roi_points);
  state.counters["bins"] = f.bins_used;
  state.counters["passes"] = f.passes;
  state.counters["lm_steps"] = f.iterations;
  state.counters["slope_deg"] = f.slope / kDeg;
  state.counters["depth_m"] = f.depth;
}
// Arguments: azimuths per revolution, gross outliers in % of the returns.
BENCHMARK(BM_Extract)
    ->Args({1800, 0})
    ->Args({4000, 0})
    ->Args({4000, 5})
    ->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
