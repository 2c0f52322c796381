// Speed of the simulated machine (xcv::sim::MachineSim): 15 s of the front (1500 control steps of
// 10 ms, 1 ms physics) following a smooth joint trajectory, without soil. The whole simulator
// incl. soil should stay within 0.75 s for those 15 s (20x real time).
// Run: build/release/bench/xcv_sim_bench [--benchmark_repetitions=10]
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <memory>

#include <benchmark/benchmark.h>

#include "xcv/machine_config.h"
#include "xcv/sim/machine_sim.h"
#include "xcv/sim/session.h"
#include "xcv/types.h"

namespace {

const xcv::MachineConfig& Config() {
  static const xcv::MachineConfig config = [] {
    xcv::MachineConfig c;
    const xcv::Status st = xcv::LoadMachineConfig(XCV_SOURCE_DIR "/data/machine_dx380lc.json", &c);
    if (!st.ok()) {
      std::fprintf(stderr, "%s\n", st.ToString().c_str());
      std::abort();
    }
    return c;
  }();
  return config;
}

std::unique_ptr<xcv::sim::MachineSim> MakeSim() {
  std::unique_ptr<xcv::sim::MachineSim> sim;
  const xcv::Status st =
      xcv::sim::MachineSim::Create(Config(), xcv::sim::MachineSimOptions(), &sim);
  if (!st.ok()) {
    std::fprintf(stderr, "%s\n", st.ToString().c_str());
    std::abort();
  }
  return sim;
}

// A dig-like smooth joint trajectory around the middle of the joint box [rad].
xcv::Vec3 Target(const xcv::Vec3& rel0, const xcv::Kinematics& kin, double t) {
  const double s = std::sin(2.0 * xcv::kPi * t / 7.5);
  const double c = std::cos(2.0 * xcv::kPi * t / 5.0);
  return kin.Absolute(rel0 + xcv::Vec3(0.2 * s, 0.4 * c, 0.5 * s * c));
}

void BM_Sim15s(benchmark::State& state) {
  auto sim = MakeSim();
  const xcv::JointLimits& l = Config().joint_limits;
  const xcv::Vec3 rel0(0.5 * (l.boom.min + l.boom.max), 0.5 * (l.arm.min + l.arm.max),
                       0.5 * (l.bucket.min + l.bucket.max));
  const xcv::Kinematics& kin = sim->kinematics();
  for (auto _ : state) {
    sim->Reset(Target(rel0, kin, 0.0));
    for (int k = 1; k <= 1500; ++k) {
      const xcv::sim::SensorReadings& r = sim->Step(Target(rel0, kin, 0.01 * k));
      benchmark::DoNotOptimize(r.theta);
    }
    if (!sim->healthy()) state.SkipWithError("simulation diverged");
  }
  state.counters["sim_s_per_wall_s"] = benchmark::Counter(
      15.0 * static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_Sim15s)->Unit(benchmark::kMillisecond);

void BM_SimStep(benchmark::State& state) {
  auto sim = MakeSim();
  const xcv::Vec3 theta0 = sim->theta();
  int k = 0;
  for (auto _ : state) {
    const xcv::sim::SensorReadings& r =
        sim->Step(theta0 + xcv::Vec3(0.1 * std::sin(0.01 * k), 0.0, 0.0));
    benchmark::DoNotOptimize(r.theta);
    if (++k == 1500) {
      sim->Reset(theta0);
      k = 0;
    }
  }
}
BENCHMARK(BM_SimStep)->Unit(benchmark::kMicrosecond);


// A whole 15 s expert dig cycle as xcv-sim runs it: LiDAR scan of the terrain, 12 s dig in
// loam with the soil model cutting the terrain every 1 ms substep, 3 s swing, recording. Each
// iteration digs a fresh copy of the terrain.
void BM_DigCycle15s(benchmark::State& state) {
  using namespace xcv::sim;
  auto sim = MakeSim();
  const xcv::Kinematics kin(Config());
  TerrainSpec ts;
  ts.slope = 0.35;
  ts.pit_depth = 0.5;
  Terrain fresh;
  if (!Terrain::Make(ts, &fresh).ok()) std::abort();
  Lidar lidar;
  if (!Lidar::Make(LidarSpec(), &lidar).ok()) std::abort();
  ExpertParams ep;
  ep.dig_time = 12.0;
  ep.swing_time = 3.0;
  DigCycleSpec cs;
  cs.id = "bench";
  cs.slope = ts.slope;
  cs.pit_depth = ts.pit_depth;
  double simulated = 0.0;
  for (auto _ : state) {
    Terrain terrain = fresh;
    SoilModel soil;
    if (!SoilModel::Make(&terrain, Config().bucket, SoilParams::Loam(), {}, &soil).ok()) {
      std::abort();
    }
    ExpertOperator expert(kin, ep);
    xcv::offline::LogCycle cycle;
    DigCycleSummary sum;
    const xcv::Status st =
        RunDigCycle(*sim, soil, terrain, lidar, 1, expert, cs, LogImperfections(), &cycle, &sum);
    if (!st.ok()) {
      state.SkipWithError(st.ToString().c_str());
      break;
    }
    simulated = sum.duration;
    benchmark::DoNotOptimize(cycle.time.data());
  }
  state.counters["simulated_s"] = simulated;
}
BENCHMARK(BM_DigCycle15s)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
