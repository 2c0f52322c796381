// Training speed of the shaping MLP (xcv::offline::TrainMlp): per-epoch time on a data set the
// size of the paper's (18 demonstrations x 800 steps = 14,400 samples), tanh, batch 256, Adam
// defaults, float64. scripts/bench_train_vs_torch.sh runs it side by side with PyTorch
// (scripts/bench_train_torch.py builds the same data from the same formula).
// Run: build/release/bench/xcv_mlp_train_bench [--benchmark_repetitions=5]
//
// BM_TrainEpochs/<kernel>/<epochs>: one iteration = one TrainMlp run of <epochs> epochs (no
// validation split, no early stopping); the reported time is the median epoch time of that
// run (manual time), counters give the losses after the last epoch.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <vector>

#include <benchmark/benchmark.h>

#include "xcv/offline/mlp_trainer.h"
#include "xcv/types.h"

namespace {

using xcv::offline::TrainerKernel;

constexpr int kDemos = 18;
constexpr int kSteps = 800;

// Demo d: slope (0, 20.38, 28.30 deg)[d % 3], depth 0.6 + 0.3 (d / 3) m, phase
// s_t = exp(-4.6 t / 799) (1 -> 0.01 over 8 s), a smooth h(s, slope, depth) plus a per-demo
// wiggle (so the loss cannot reach 0), weight (3.5 s)^2. Must match bench_train_torch.py.
const xcv::offline::MlpTrainingData& DemoData() {
  static const xcv::offline::MlpTrainingData data = [] {
    xcv::offline::MlpTrainingData d;
    const int n = kDemos * kSteps;
    d.inputs.resize(n, 3);
    d.targets.resize(n, 2);
    d.weights.resize(n);
    d.groups.resize(static_cast<std::size_t>(n));
    const double pi = xcv::kPi;
    const double slopes[3] = {0.0, 20.38 * pi / 180.0, 28.30 * pi / 180.0};
    for (int demo = 0; demo < kDemos; ++demo) {
      const double slope = slopes[demo % 3];
      const double depth = 0.6 + 0.3 * (demo / 3);
      for (int t = 0; t < kSteps; ++t) {
        const int i = demo * kSteps + t;
        const double s = std::exp(-4.6 * t / (kSteps - 1));
        d.inputs.row(i) << s, slope, depth;
        d.targets(i, 0) = 30.0 * std::sin(2.0 * pi * s) * (1.0 + slope) + 10.0 * depth * s +
                          2.0 * std::sin(13.0 * s + 0.7 * demo);
        d.targets(i, 1) = -20.0 * std::cos(pi * s) * depth + 15.0 * slope * (1.0 - s) +
                          2.0 * std::cos(11.0 * s + 1.3 * demo);
        d.weights[i] = (3.5 * s) * (3.5 * s);
        d.groups[static_cast<std::size_t>(i)] = demo;
      }
    }
    return d;
  }();
  return data;
}

void BM_TrainEpochs(benchmark::State& state) {
  const auto kernel = static_cast<TrainerKernel>(state.range(0));
  if (!xcv::offline::TrainerKernelAvailable(kernel)) {
    state.SkipWithError("kernel not supported by this CPU");
    return;
  }
  xcv::offline::TrainerOptions o;
  o.activation = xcv::Activation::kTanh;
  o.batch_size = 256;
  o.max_epochs = static_cast<int>(state.range(1));
  o.patience = 0;
  o.seed = 1;
  o.kernel = kernel;
  xcv::offline::TrainResult r;
  for (auto _ : state) {
    const xcv::Status st = xcv::offline::TrainMlp(DemoData(), o, &r);
    if (!st.ok()) {
      state.SkipWithError(st.ToString().c_str());
      return;
    }
    std::vector<double> t, cpu;
    for (const auto& e : r.history) {
      t.push_back(e.epoch_seconds);
      cpu.push_back(e.epoch_cpu_seconds);
    }
    std::sort(t.begin(), t.end());
    std::sort(cpu.begin(), cpu.end());
    state.SetIterationTime(t[t.size() / 2]);
    state.counters["min_epoch_ms"] = 1e3 * t.front();
    state.counters["median_epoch_cpu_ms"] = 1e3 * cpu[cpu.size() / 2];
  }
  state.SetLabel(xcv::offline::TrainerKernelName(r.kernel));
  state.counters["epochs"] = r.epochs;
  state.counters["steps_per_epoch"] = static_cast<double>(r.steps) / r.epochs;
  state.counters["initial_loss"] = r.initial_train_loss;
  // running mean of the last epoch's batch losses, and the full training set after it
  state.counters["last_epoch_loss"] = r.final_train_loss;
  state.counters["final_loss"] = r.best_train_loss;
  state.counters["best_epoch"] = r.best_epoch;
  state.counters["mean_epoch_ms"] = 1e3 * r.mean_epoch_seconds;
}
BENCHMARK(BM_TrainEpochs)
    ->ArgNames({"kernel", "epochs"})
    ->Args({static_cast<int>(TrainerKernel::kPortable), 20})
    ->Args({static_cast<int>(TrainerKernel::kAvx2), 20})
    ->Args({static_cast<int>(TrainerKernel::kAvx512), 20})
    ->UseManualTime()
    ->Iterations(1)
    ->Unit(benchmark::kMillisecond);

// One Adam step (forward, backward, update) on a 256-sample batch.
void BM_AdamStep256(benchmark::State& state) {
  const auto kernel = static_cast<TrainerKernel>(state.range(0));
  if (!xcv::offline::TrainerKernelAvailable(kernel)) {
    state.SkipWithError("kernel not supported by this CPU");
    return;
  }
  const auto& d = DemoData();
  std::mt19937_64 rng(3);
  xcv::Mlp start = xcv::offline::XavierInitMlp(xcv::Activation::kTanh, &rng);
  xcv::offline::MlpOptimizer opt(start, xcv::offline::AdamOptions{}, 256, kernel);
  const Eigen::Matrix<double, Eigen::Dynamic, 3> x = d.inputs.topRows(256);
  const Eigen::Matrix<double, Eigen::Dynamic, 2> h = d.targets.topRows(256) / 30.0;
  const Eigen::VectorXd w = d.weights.head(256);
  double loss = 0.0;
  for (auto _ : state) {
    if (!opt.Step(x, h, w, &loss).ok()) std::abort();
    benchmark::DoNotOptimize(loss);
  }
  state.SetLabel(xcv::offline::TrainerKernelName(opt.kernel()));
  state.SetItemsProcessed(state.iterations() * 256);
}
BENCHMARK(BM_AdamStep256)
    ->ArgName("kernel")
    ->Arg(static_cast<int>(TrainerKernel::kPortable))
    ->Arg(static_cast<int>(TrainerKernel::kAvx2))
    ->Arg(static_cast<int>(TrainerKernel::kAvx512))
    ->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();
