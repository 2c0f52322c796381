// Speed of the planner's 100 Hz step and of the bucket angle, on the shipped model
// (models/dx380lc.json). The inputs are recorded once from the simulated machine following the
// planner over a whole dig of the flat training terrain, then replayed: every step of
// every dig is timed on its own, and the median, 99th percentile and worst step are reported as
// counters (the targets: median <= 5 us, worst <= 50 us), with the slowest step of the
// dig as the median over the digs (what the algorithm costs without preemption). The step runs
// with the model's bucket schedule (/0), with the Sec. III-C rule on the same inputs (/1) and
// with the schedule and a deepened plan (/2, planner.min_cut_area), all on a dig recorded
// without soil (no force: the modulation never acts); and with the schedule on a dig recorded
// in loam (/3: the soil's force modulates the dig, the tracking relief included; the
// counter modulated is the fraction of steps with a non-zero coupling term);
// BM_FixedKernel times a fixed arithmetic kernel the same way, in the same run: the machine's
// own worst case for a step of that length.
// Run: build/release/bench/xcv_planner_bench [--benchmark_repetitions=5]
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <vector>

#include <benchmark/benchmark.h>

#include "xcv/planner.h"
#include "xcv/sim/dataset.h"
#include "xcv/sim/lidar.h"
#include "xcv/sim/machine_sim.h"
#include "xcv/sim/soil.h"
#include "xcv/sim/terrain.h"

namespace {

struct Recording {
  xcv::Model model;
  xcv::TerrainPoints scan;
  std::vector<xcv::PlannerInput> inputs;  // [0] is Begin's
};

xcv::PlannerInput InputFrom(const xcv::sim::SensorReadings& r) {
  xcv::PlannerInput in;
  in.time = r.time;
  in.theta = r.theta;
  in.theta_d = r.theta_dot;
  in.pressure = r.pressure;
  return in;
}

void Check(const xcv::Status& st) {
  if (!st.ok()) {
    std::fprintf(stderr, "%s\n", st.ToString().c_str());
    std::abort();
  }
}

std::unique_ptr<Recording> Record(bool with_soil) {
  auto r = std::make_unique<Recording>();
  Check(xcv::ReadModel(XCV_SOURCE_DIR "/models/dx380lc.json", &r->model));
  xcv::sim::TerrainSpec ts;
  ts.pit_depth = 0.5;
  ts.cut_width = r->model.machine.bucket.width;
  xcv::sim::Terrain terrain;
  Check(xcv::sim::Terrain::Make(ts, &terrain));
  xcv::sim::SoilParams loam;
  Check(xcv::sim::SoilByName("loam", &loam));
  xcv::sim::SoilModel soil;
  Check(xcv::sim::SoilModel::Make(&terrain, r->model.machine.bucket, loam, {}, &soil));
  xcv::sim::Lidar lidar;
  Check(xcv::sim::Lidar::Make(xcv::sim::LidarSpec{}, &lidar));
  xcv::sim::LidarScan scan;
  lidar.Scan(terrain, 0, &scan);
  r->scan = scan.points;
  std::unique_ptr<xcv::sim::MachineSim> sim;
  Check(xcv::sim::MachineSim::Create(r->model.machine, xcv::sim::MachineSimOptions{}, &sim));
  xcv::Planner planner;
  Check(planner.Init(r->model));
  planner.Begin(r->scan, InputFrom(sim->readings()), 1);  // for the start pose
  sim->Reset(planner.start_pose());
  planner.Reset();
  r->inputs.push_back(InputFrom(sim->readings()));
  if (planner.Begin(r->scan, r->inputs[0], 1) != xcv::PlannerState::kDigging) std::abort();
  if (with_soil) sim->SetContactModel(&soil);
  for (int k = 0; k < 900 && planner.state() == xcv::PlannerState::kDigging; ++k) {
    r->inputs.push_back(InputFrom(sim->Step(planner.output().theta_target)));
    planner.Step(r->inputs.back());
  }
  if (r->inputs.size() < 800) {
    std::fprintf(stderr, "the recorded dig stopped after %zu steps: %s\n", r->inputs.size(),
                 xcv::PlannerReasonName(planner.output().reason));
    std::abort();
  }
  sim->SetContactModel(nullptr);
  return r;
}

const Recording& Recorded(bool with_soil) {
  static const std::unique_ptr<Recording> dry = Record(false), loam = Record(true);
  return with_soil ? *loam : *dry;
}

// Times every step of every replayed dig on its own and reports the median, 99th and 99.99th
// percentile, the worst step, and the slowest step of the dig as the median over the digs of
// each step's time: a step that is slow every time is the algorithm's worst case, one slow once
// was the machine. begin() runs untimed before every dig, step(k) is step k of steps.
template <typename Begin, typename StepFn>
void TimeDigs(benchmark::State& state, std::size_t steps, Begin begin, StepFn step) {
  std::vector<double> us;  // [dig][step], every dig replays the same inputs
  us.reserve(steps * 4096);
  for (auto _ : state) {
    state.PauseTiming();
    begin();
    state.ResumeTiming();
    for (std::size_t k = 1; k <= steps; ++k) {
      const auto t0 = std::chrono::steady_clock::now();
      step(k);
      const auto t1 = std::chrono::steady_clock::now();
      us.push_back(std::chrono::duration<double, std::micro>(t1 - t0).count());
    }
  }
  const std::size_t digs = us.size() / steps;
  std::vector<double> per_dig(digs);
  double worst_step_median = 0.0;
  for (std::size_t k = 0; k < steps; ++k) {
    for (std::size_t d = 0; d < digs; ++d) per_dig[d] = us[d * steps + k];
    std::nth_element(per_dig.begin(), per_dig.begin() + digs / 2, per_dig.end());
    worst_step_median = std::max(worst_step_median, per_dig[digs / 2]);
  }
  std::sort(us.begin(), us.end());
  state.counters["steps"] = static_cast<double>(us.size());
  state.counters["median_us"] = us[us.size() / 2];
  state.counters["p99_us"] = us[us.size() * 99 / 100];
  state.counters["p9999_us"] = us[us.size() * 9999 / 10000];
  state.counters["worst_us"] = us.back();
  state.counters["slowest_step_median_us"] = worst_step_median;
  state.SetItemsProcessed(static_cast<std::int64_t>(us.size()));
}

void BM_PlannerStep(benchmark::State& state) {
  const Recording& rec = Recorded(state.range(0) == 3);
  xcv::Planner planner;
  // /2: the schedule with the plan deepened (planner.min_cut_area far above the recorded
  // dig's cut, 1.58 m^2, which the shipped minimum leaves as it is).
  xcv::Model model = rec.model;
  if (state.range(0) == 2) model.planner.min_cut_area = 10.0;
  Check(planner.Init(model));
  planner.options().bucket_rule = state.range(0) == 1;
  TimeDigs(
      state, rec.inputs.size() - 1,
      [&] {
        planner.Reset();
        planner.Begin(rec.scan, rec.inputs[0], 1);
      },
      [&](std::size_t k) {
        const xcv::PlannerOutput& out = planner.Step(rec.inputs[k]);
        benchmark::DoNotOptimize(&out);
      });
  // One more replay, untimed: how much of the dig modulates.
  planner.Reset();
  planner.Begin(rec.scan, rec.inputs[0], 1);
  std::size_t modulated = 0;
  for (std::size_t k = 1; k < rec.inputs.size(); ++k) {
    modulated += planner.Step(rec.inputs[k]).coupling.norm() > 0.0 ? 1 : 0;
  }
  state.counters["modulated"] =
      static_cast<double>(modulated) / static_cast<double>(rec.inputs.size() - 1);
}
BENCHMARK(BM_PlannerStep)
    ->ArgName("rule")
    ->Arg(0)
    ->Arg(1)
    ->Arg(2)
    ->Arg(3)
    ->Unit(benchmark::kMillisecond)
    ->MinTime(2.0);

// The machine's floor for the same measurement: a fixed arithmetic kernel of about the planner
// step's median (a chain of 200 sin calls, no memory traffic, no branches that depend on data),
// timed step by step exactly like the planner, as many steps per dig. Whatever its worst step
// exceeds its median by is the machine (preemption, hypervisor pauses), not the code.
void BM_FixedKernel(benchmark::State& state) {
  const Recording& rec = Recorded(false);
  double x = 0.5;
  TimeDigs(
      state, rec.inputs.size() - 1, [] {},
      [&](std::size_t) {
        for (int i = 0; i < 200; ++i) x = std::sin(x) + 0.5;
        benchmark::DoNotOptimize(x);
      });
}
BENCHMARK(BM_FixedKernel)->Unit(benchmark::kMillisecond)->MinTime(2.0);

// /1: with the minimum cut's bisection (planner.min_cut_area far above the recorded dig's cut).
void BM_PlannerBegin(benchmark::State& state) {
  const Recording& rec = Recorded(false);
  xcv::Planner planner;
  xcv::Model model = rec.model;
  if (state.range(0) == 1) model.planner.min_cut_area = 10.0;
  Check(planner.Init(model));
  for (auto _ : state) {
    planner.Reset();
    benchmark::DoNotOptimize(planner.Begin(rec.scan, rec.inputs[0], 1));
  }
  state.counters["scan_points"] = static_cast<double>(rec.scan.rows());
  state.counters["deepening_m"] = planner.plan_deepening();
}
BENCHMARK(BM_PlannerBegin)->ArgName("deepened")->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
