// The MLP trainer against independent truth: central finite differences of the runtime's own
// Mlp::Forward (gradients), torch.optim.Adam (scripts/gen_adam_golden.py: losses and weights
// after 1 and 5 steps), a known smooth function (training), and exact bookkeeping checks
// (determinism, held-out groups, early stopping, normalisation, errors, no allocation).
#include "xcv/offline/mlp_trainer.h"
#include "xcv/types.h"

#include <cmath>
#include <cstdio>
#include <cstring>
#include <random>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "support/alloc_guard.h"

namespace xcv::offline {
namespace {

using InputsM = Eigen::Matrix<double, Eigen::Dynamic, 3>;
using TargetsM = Eigen::Matrix<double, Eigen::Dynamic, 2>;

std::vector<TrainerKernel> AvailableKernels() {
  std::vector<TrainerKernel> k;
  for (TrainerKernel c : {TrainerKernel::kPortable, TrainerKernel::kAvx2, TrainerKernel::kAvx512}) {
    if (TrainerKernelAvailable(c)) k.push_back(c);
  }
  return k;
}

Json LoadJson(const std::string& name) {
  std::string text;
  const std::string path = std::string(XCV_TEST_DATA_DIR) + "/" + name;
  EXPECT_TRUE(ReadTextFile(path, &text).ok()) << path;
  Json j;
  EXPECT_TRUE(ParseJson(text, path, &j).ok()) << path;
  return j;
}

double Uniform(std::mt19937_64* rng, double lo, double hi) {
  return lo + (hi - lo) * static_cast<double>((*rng)() >> 11) * 0x1.0p-53;
}

// A network with random weights and biases and non-trivial normalisation.
Mlp RandomMlp(Activation act, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  Mlp m = XavierInitMlp(act, &rng);
  for (int i = 0; i < m.b1.size(); ++i) m.b1[i] = Uniform(&rng, -0.3, 0.3);
  for (int i = 0; i < m.b2.size(); ++i) m.b2[i] = Uniform(&rng, -0.3, 0.3);
  for (int i = 0; i < m.b3.size(); ++i) m.b3[i] = Uniform(&rng, -0.3, 0.3);
  m.input_mean = Vec3(0.5, 0.3, 1.2);
  m.input_std = Vec3(0.29, 0.2, 0.7);
  m.output_mean = Vec2(3.0, -1.5);
  m.output_std = Vec2(40.0, 25.0);
  return m;
}

struct Batch {
  InputsM x;
  TargetsM h;
  Eigen::VectorXd w;
};

Batch RandomBatch(int n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  Batch b{InputsM(n, 3), TargetsM(n, 2), Eigen::VectorXd(n)};
  for (int i = 0; i < n; ++i) {
    b.x(i, 0) = Uniform(&rng, 0.0, 1.0);
    b.x(i, 1) = Uniform(&rng, 0.0, 0.6);
    b.x(i, 2) = Uniform(&rng, 0.0, 2.5);
    b.h(i, 0) = Uniform(&rng, -60.0, 60.0);
    b.h(i, 1) = Uniform(&rng, -40.0, 40.0);
    b.w[i] = Uniform(&rng, 0.1, 2.0);
  }
  return b;
}

// The loss of the file comment, computed independently with the runtime's Mlp::Forward.
double ReferenceLoss(const Mlp& m, const Batch& b) {
  double sum = 0.0;
  for (int i = 0; i < b.x.rows(); ++i) {
    const Vec2 h = m.Forward(b.x.row(i).transpose());
    for (int k = 0; k < 2; ++k) {
      const double y = (h[k] - m.output_mean[k]) / m.output_std[k];
      const double t = (b.h(i, k) - m.output_mean[k]) / m.output_std[k];
      sum += b.w[i] * (y - t) * (y - t);
    }
  }
  return sum / (2.0 * static_cast<double>(b.x.rows()));
}

// Smallest |pre-activation| of either hidden layer over the batch (relu kinks).
double MinAbsPreActivation(const Mlp& m, const Batch& b) {
  double worst = 1e300;
  for (int i = 0; i < b.x.rows(); ++i) {
    const Vec3 xn = (b.x.row(i).transpose() - m.input_mean).cwiseQuotient(m.input_std);
    const Eigen::Matrix<double, 64, 1> z1 = m.w1 * xn + m.b1;
    worst = std::min(worst, z1.cwiseAbs().minCoeff());
    const Eigen::Matrix<double, 16, 1> z2 = m.w2 * z1.cwiseMax(0.0) + m.b2;
    worst = std::min(worst, z2.cwiseAbs().minCoeff());
  }
  return worst;
}

// max |analytic - fd| / max |fd| over one parameter block, with central differences of
// ReferenceLoss.
template <typename Block>
double BlockFdError(Mlp m, Block Mlp::*block, const Block& analytic, const Batch& b) {
  double max_err = 0.0, max_fd = 0.0;
  for (int i = 0; i < (m.*block).size(); ++i) {
    double& p = (m.*block).data()[i];
    const double p0 = p;
    const double step = 1e-5 * std::max(1.0, std::abs(p0));
    p = p0 + step;
    const double lp = ReferenceLoss(m, b);
    p = p0 - step;
    const double lm = ReferenceLoss(m, b);
    p = p0;
    const double fd = (lp - lm) / (2.0 * step);
    max_err = std::max(max_err, std::abs(analytic.data()[i] - fd));
    max_fd = std::max(max_fd, std::abs(fd));
  }
  return max_err / max_fd;
}

void CheckGradient(Activation act, TrainerKernel kernel) {
  const Mlp m = RandomMlp(act, 11);
  const Batch b = RandomBatch(13, 12);
  if (act == Activation::kRelu) {
    // Finite differences across a kink would be wrong, not the gradient. A step of 1e-5 moves
    // a pre-activation by at most 1e-5 * max(1, |layer input|) < 1e-4 here.
    ASSERT_GT(MinAbsPreActivation(m, b), 1e-4);
  }
  MlpOptimizer opt(m, AdamOptions{}, 32, kernel);
  ASSERT_EQ(opt.kernel(), kernel);
  double loss = 0.0;
  MlpGradient g;
  ASSERT_TRUE(opt.LossAndGradient(b.x, b.h, b.w, &loss, &g).ok());
  EXPECT_NEAR(loss, ReferenceLoss(m, b), 1e-13 * ReferenceLoss(m, b));
  const double errors[] = {BlockFdError(m, &Mlp::w1, g.w1, b), BlockFdError(m, &Mlp::b1, g.b1, b),
                           BlockFdError(m, &Mlp::w2, g.w2, b), BlockFdError(m, &Mlp::b2, g.b2, b),
                           BlockFdError(m, &Mlp::w3, g.w3, b), BlockFdError(m, &Mlp::b3, g.b3, b)};
  const char* names[] = {"w1", "b1", "w2", "b2", "w3", "b3"};
  double worst = 0.0;
  for (int k = 0; k < 6; ++k) {
    EXPECT_LE(errors[k], 1e-6) << names[k] << " " << ActivationName(act) << " "
                               << TrainerKernelName(kernel);
    worst = std::max(worst, errors[k]);
  }
  std::printf("gradient check %s/%s: worst relative error %.3g\n", ActivationName(act),
              TrainerKernelName(kernel), worst);
  ::testing::Test::RecordProperty(
      std::string("fd_error_") + ActivationName(act) + "_" + TrainerKernelName(kernel),
      std::to_string(worst));
}

TEST(MlpTrainer, GradientMatchesFiniteDifferencesTanh) {
  for (TrainerKernel k : AvailableKernels()) CheckGradient(Activation::kTanh, k);
}

TEST(MlpTrainer, GradientMatchesFiniteDifferencesRelu) {
  for (TrainerKernel k : AvailableKernels()) CheckGradient(Activation::kRelu, k);
}

TEST(MlpTrainer, KernelsAgree) {
  const Batch b = RandomBatch(200, 5);  // not a multiple of the padding
  for (Activation act : {Activation::kTanh, Activation::kRelu}) {
    const Mlp m = RandomMlp(act, 6);
    MlpOptimizer ref(m, AdamOptions{}, 256, TrainerKernel::kPortable);
    double l0 = 0.0;
    MlpGradient g0;
    ASSERT_TRUE(ref.LossAndGradient(b.x, b.h, b.w, &l0, &g0).ok());
    for (TrainerKernel k : AvailableKernels()) {
      MlpOptimizer opt(m, AdamOptions{}, 256, k);
      double l = 0.0;
      MlpGradient g;
      ASSERT_TRUE(opt.LossAndGradient(b.x, b.h, b.w, &l, &g).ok());
      EXPECT_NEAR(l, l0, 1e-14 * l0) << TrainerKernelName(k);
      EXPECT_LE((g.w1 - g0.w1).cwiseAbs().maxCoeff(), 1e-13 * g0.w1.cwiseAbs().maxCoeff());
      EXPECT_LE((g.w2 - g0.w2).cwiseAbs().maxCoeff(), 1e-13 * g0.w2.cwiseAbs().maxCoeff());
      EXPECT_LE((g.w3 - g0.w3).cwiseAbs().maxCoeff(), 1e-13 * g0.w3.cwiseAbs().maxCoeff());
      EXPECT_LE((g.b1 - g0.b1).cwiseAbs().maxCoeff(), 1e-13 * g0.b1.cwiseAbs().maxCoeff());
    }
  }
}

TEST(MlpTrainer, LossMatchesRuntimeForwardOverManyBatches) {
  const Batch b = RandomBatch(1000, 21);  // 1000 = 3 x 256 + 232
  for (Activation act : {Activation::kTanh, Activation::kRelu}) {
    const Mlp m = RandomMlp(act, 22);
    MlpOptimizer opt(m, AdamOptions{}, 256);
    double loss = 0.0;
    ASSERT_TRUE(opt.Loss(b.x, b.h, b.w, &loss).ok());
    const double ref = ReferenceLoss(m, b);
    EXPECT_NEAR(loss, ref, 1e-13 * ref);
  }
}

// ---------------------------------------------------------------------------------------------
// torch.optim.Adam golden steps

void ReadBatch(const Json& j, Batch* b) {
  const Json& in = j["inputs"];
  const int n = static_cast<int>(in.size());
  b->x.resize(n, 3);
  b->h.resize(n, 2);
  b->w.resize(n);
  for (int i = 0; i < n; ++i) {
    Vec3 x;
    Vec2 h;
    ASSERT_TRUE(ReadNumbers(in[static_cast<std::size_t>(i)], "inputs", 3, x.data()).ok());
    ASSERT_TRUE(
        ReadNumbers(j["targets"][static_cast<std::size_t>(i)], "targets", 2, h.data()).ok());
    b->x.row(i) = x.transpose();
    b->h.row(i) = h.transpose();
    b->w[i] = j["weights"][static_cast<std::size_t>(i)].get<double>();
  }
}

double MaxAbsDiff(const Mlp& a, const Mlp& b) {
  double d = (a.w1 - b.w1).cwiseAbs().maxCoeff();
  d = std::max(d, (a.b1 - b.b1).cwiseAbs().maxCoeff());
  d = std::max(d, (a.w2 - b.w2).cwiseAbs().maxCoeff());
  d = std::max(d, (a.b2 - b.b2).cwiseAbs().maxCoeff());
  d = std::max(d, (a.w3 - b.w3).cwiseAbs().maxCoeff());
  d = std::max(d, (a.b3 - b.b3).cwiseAbs().maxCoeff());
  return d;
}

TEST(MlpTrainer, AdamStepsMatchPyTorch) {
  const Json golden = LoadJson("adam_golden.json");
  ASSERT_EQ(golden["cases"].size(), 2u);
  for (TrainerKernel kernel : AvailableKernels()) {
    for (const Json& c : golden["cases"]) {
      const std::string name = c["name"].get<std::string>();
      Mlp start;
      const Status st = ParseMlp(c["initial"], name + ".initial", &start);
      ASSERT_TRUE(st.ok()) << st.ToString();
      AdamOptions adam;
      adam.learning_rate = c["adam"]["learning_rate"].get<double>();
      adam.beta1 = c["adam"]["beta1"].get<double>();
      adam.beta2 = c["adam"]["beta2"].get<double>();
      adam.epsilon = c["adam"]["epsilon"].get<double>();
      MlpOptimizer opt(start, adam, 64, kernel);
      std::size_t next_after = 0;
      double worst_weight = 0.0, worst_loss = 0.0, moved = 0.0;
      for (std::size_t s = 0; s < c["batches"].size(); ++s) {
        Batch b;
        ReadBatch(c["batches"][s], &b);
        double loss = 0.0;
        ASSERT_TRUE(opt.Step(b.x, b.h, b.w, &loss).ok());
        const double want = c["losses"][s].get<double>();
        worst_loss = std::max(worst_loss, std::abs(loss - want) / want);
        EXPECT_NEAR(loss, want, 1e-12 * want) << name << " step " << s + 1;
        const Json& after = c["after"];
        if (next_after < after.size() && after[next_after]["steps"].get<std::size_t>() == s + 1) {
          Mlp want_mlp;
          ASSERT_TRUE(ParseMlp(after[next_after]["mlp"], "after", &want_mlp).ok());
          const double d = MaxAbsDiff(opt.mlp(), want_mlp);
          EXPECT_LE(d, 1e-10) << name << " after " << s + 1 << " steps";
          worst_weight = std::max(worst_weight, d);
          moved = std::max(moved, MaxAbsDiff(start, want_mlp));
          ++next_after;
        }
      }
      EXPECT_EQ(next_after, c["after"].size());
      EXPECT_EQ(opt.steps(), static_cast<long long>(c["batches"].size()));
      // the weights really moved (the comparison is not trivially satisfied)
      EXPECT_GT(moved, 1e-3);
      std::printf(
          "adam golden %s/%s: max |w - w_torch| %.3g, max rel loss diff %.3g, "
          "max weight change %.3g\n",
          name.c_str(), TrainerKernelName(kernel), worst_weight, worst_loss, moved);
      ::testing::Test::RecordProperty("adam_max_abs_diff_" + name + "_" + TrainerKernelName(kernel),
                                      std::to_string(worst_weight));
    }
  }
}

TEST(MlpTrainer, AdamFirstStepIsLrTimesSign) {
  // Independent of torch: after one step m_hat = g, v_hat = g^2, so each weight moves by
  // -lr g / (|g| + eps).
  const Mlp m = RandomMlp(Activation::kTanh, 31);
  const Batch b = RandomBatch(40, 32);
  AdamOptions adam;
  adam.learning_rate = 0.01;
  MlpOptimizer opt(m, adam, 64);
  double loss = 0.0;
  MlpGradient g;
  ASSERT_TRUE(opt.LossAndGradient(b.x, b.h, b.w, &loss, &g).ok());
  ASSERT_TRUE(opt.Step(b.x, b.h, b.w).ok());
  const Eigen::Matrix<double, 16, 64> want =
      m.w2.array() - adam.learning_rate * g.w2.array() / (g.w2.array().abs() + adam.epsilon);
  EXPECT_LE((opt.mlp().w2 - want).cwiseAbs().maxCoeff(), 1e-15);
}

TEST(MlpTrainer, StepDoesNotAllocate) {
  const Batch b = RandomBatch(256, 41);
  MlpOptimizer opt(RandomMlp(Activation::kTanh, 42), AdamOptions{}, 256);
  ASSERT_TRUE(opt.Step(b.x, b.h, b.w).ok());
  double loss = 0.0;
  xcv::testing::AllocationGuard guard;
  for (int i = 0; i < 5; ++i) ASSERT_TRUE(opt.Step(b.x, b.h, b.w, &loss).ok());
  EXPECT_EQ(guard.allocations(), 0u);
}

// ---------------------------------------------------------------------------------------------
// Training

// h of a smooth, DMP-like shaping term, in the units of the real targets (tens).
Vec2 KnownH(double s, double slope, double depth) {
  const double pi = kPi;
  return Vec2(30.0 * std::sin(2.0 * pi * s) * (1.0 + slope) + 10.0 * depth * s,
              -20.0 * std::cos(pi * s) * depth + 15.0 * slope * (1.0 - s));
}

// `cycles` demonstrations of `steps` samples: phase s = exp(-3 t / steps), slope and depth
// per cycle, weight (D s)^2 with D = 3, group = cycle.
MlpTrainingData KnownData(int cycles, int steps) {
  MlpTrainingData d;
  const int n = cycles * steps;
  d.inputs.resize(n, 3);
  d.targets.resize(n, 2);
  d.weights.resize(n);
  d.groups.resize(static_cast<std::size_t>(n));
  const double slopes[] = {0.0, 0.3557, 0.4939};
  for (int c = 0; c < cycles; ++c) {
    const double slope = slopes[c % 3];
    const double depth = 0.8 + 0.4 * ((c / 3) % 4);
    for (int t = 0; t < steps; ++t) {
      const int i = c * steps + t;
      const double s = std::exp(-3.0 * t / steps);
      d.inputs.row(i) << s, slope, depth;
      d.targets.row(i) = KnownH(s, slope, depth).transpose();
      d.weights[i] = (3.0 * s) * (3.0 * s);
      d.groups[static_cast<std::size_t>(i)] = c;
    }
  }
  return d;
}

bool SameWeights(const Mlp& a, const Mlp& b) {
  auto eq = [](const auto& x, const auto& y) {
    return std::memcmp(x.data(), y.data(), sizeof(double) * static_cast<std::size_t>(x.size())) ==
           0;
  };
  return eq(a.w1, b.w1) && eq(a.b1, b.b1) && eq(a.w2, b.w2) && eq(a.b2, b.b2) && eq(a.w3, b.w3) &&
         eq(a.b3, b.b3) && eq(a.input_mean, b.input_mean) && eq(a.input_std, b.input_std) &&
         eq(a.output_mean, b.output_mean) && eq(a.output_std, b.output_std);
}

// Loss of `m` on the rows of `groups` in `d`, via Mlp::Forward, with weights scaled by c.
double ReferenceSplitLoss(const Mlp& m, const MlpTrainingData& d, const std::vector<int>& groups,
                          bool in, double c) {
  Batch b{InputsM(0, 3), TargetsM(0, 2), Eigen::VectorXd(0)};
  std::vector<int> rows;
  for (int i = 0; i < d.inputs.rows(); ++i) {
    const bool member = std::find(groups.begin(), groups.end(),
                                  d.groups[static_cast<std::size_t>(i)]) != groups.end();
    if (member == in) rows.push_back(i);
  }
  const int n = static_cast<int>(rows.size());
  b.x.resize(n, 3);
  b.h.resize(n, 2);
  b.w.resize(n);
  for (int r = 0; r < n; ++r) {
    b.x.row(r) = d.inputs.row(rows[static_cast<std::size_t>(r)]);
    b.h.row(r) = d.targets.row(rows[static_cast<std::size_t>(r)]);
    b.w[r] = c * d.weights[rows[static_cast<std::size_t>(r)]];
  }
  return ReferenceLoss(m, b);
}

TEST(MlpTrainer, LearnsKnownFunction) {
  const MlpTrainingData d = KnownData(12, 150);
  TrainerOptions o;
  o.batch_size = 64;
  o.max_epochs = 400;
  o.patience = 60;
  o.adam.learning_rate = 3e-3;
  o.seed = 7;
  o.validation_groups = {4};
  int calls = 0;
  double last_elapsed = 0.0;
  o.progress = [&](const EpochStats& st) {
    ++calls;
    EXPECT_EQ(st.epoch, calls);
    EXPECT_EQ(st.max_epochs, 400);
    EXPECT_GE(st.elapsed_seconds, last_elapsed);
    last_elapsed = st.elapsed_seconds;
  };
  TrainResult r;
  const Status st = TrainMlp(d, o, &r);
  ASSERT_TRUE(st.ok()) << st.ToString();
  EXPECT_EQ(calls, r.epochs);
  EXPECT_EQ(r.history.size(), static_cast<std::size_t>(r.epochs));
  EXPECT_EQ(r.train_samples, 11 * 150);
  EXPECT_EQ(r.validation_samples, 150);
  EXPECT_EQ(r.train_groups, 11);
  EXPECT_EQ(r.validation_groups, 1);
  EXPECT_EQ(r.steps, static_cast<long long>(r.epochs) * 26);  // ceil(1650 / 64)
  const double train_gain = r.initial_train_loss / r.best_train_loss;
  const double val_gain = r.initial_validation_loss / r.best_validation_loss;
  std::printf(
      "known function: %d epochs (best %d), train loss %.4g -> %.4g (%.0fx), "
      "validation %.4g -> %.4g (%.0fx), %.3f ms/epoch (%s)\n",
      r.epochs, r.best_epoch, r.initial_train_loss, r.best_train_loss, train_gain,
      r.initial_validation_loss, r.best_validation_loss, val_gain, 1e3 * r.mean_epoch_seconds,
      TrainerKernelName(r.kernel));
  EXPECT_GT(train_gain, 100.0);
  EXPECT_GT(val_gain, 30.0);  // an unseen cycle (interpolated slope/depth)
  // The returned network, evaluated by the runtime in physical units, has the reported losses.
  EXPECT_NEAR(ReferenceSplitLoss(r.mlp, d, {4}, false, r.weight_scale), r.best_train_loss,
              1e-12 * r.best_train_loss);
  EXPECT_NEAR(ReferenceSplitLoss(r.mlp, d, {4}, true, r.weight_scale), r.best_validation_loss,
              1e-12 * r.best_validation_loss);
  std::string why;
  EXPECT_TRUE(r.mlp.IsValid(&why)) << why;
}

TEST(MlpTrainer, EarlyStoppingRestoresBestEpoch) {
  // The validation cycle has negated targets: the better the fit of the training cycles, the
  // worse the validation loss, so it has an early minimum.
  MlpTrainingData d = KnownData(9, 100);
  for (int i = 0; i < d.inputs.rows(); ++i) {
    if (d.groups[static_cast<std::size_t>(i)] == 2) d.targets.row(i) *= -1.0;
  }
  TrainerOptions o;
  o.batch_size = 32;
  o.max_epochs = 300;
  o.patience = 8;
  o.adam.learning_rate = 3e-3;
  o.validation_groups = {2};
  TrainResult r;
  ASSERT_TRUE(TrainMlp(d, o, &r).ok());
  EXPECT_TRUE(r.stopped_early);
  EXPECT_EQ(r.epochs, r.best_epoch + o.patience);
  ASSERT_GE(r.best_epoch, 1);
  double min_val = 1e300;
  int argmin = 0;
  for (const EpochStats& e : r.history) {
    if (e.validation_loss < min_val) {
      min_val = e.validation_loss;
      argmin = e.epoch;
    }
    EXPECT_EQ(e.improved, e.epoch == argmin && e.validation_loss == min_val);
  }
  EXPECT_EQ(argmin, r.best_epoch);
  // The returned weights are the best epoch's, not the last: re-evaluated, they give exactly
  // that epoch's validation loss, which is below the last epoch's.
  EXPECT_EQ(r.best_validation_loss,
            r.history[static_cast<std::size_t>(r.best_epoch - 1)].validation_loss);
  EXPECT_LT(r.best_validation_loss, r.final_validation_loss);
  EXPECT_NEAR(ReferenceSplitLoss(r.mlp, d, {2}, true, r.weight_scale), r.best_validation_loss,
              1e-12 * r.best_validation_loss);
}

TEST(MlpTrainer, WeightAverageIsTheMovingAverageOfTheLiveWeights) {
  // One Adam step per epoch (the batch holds the whole training split), so the live weights
  // after epoch k are those of a run without averaging that stops at k.
  const MlpTrainingData d = KnownData(6, 40);
  TrainerOptions o;
  o.batch_size = 200;
  o.patience = 0;
  o.adam.learning_rate = 1e-3;
  o.validation_groups = {1};
  std::vector<Mlp> live;
  TrainResult plain;
  for (int k = 1; k <= 3; ++k) {
    o.max_epochs = k;
    ASSERT_TRUE(TrainMlp(d, o, &plain).ok());
    ASSERT_EQ(plain.best_epoch, k);  // the validation loss falls: the last epoch is returned
    live.push_back(plain.mlp);
  }
  const double decay = 0.6;
  o.weight_average_decay = decay;
  TrainResult avg;
  ASSERT_TRUE(TrainMlp(d, o, &avg).ok());
  ASSERT_EQ(avg.best_epoch, 3);
  EXPECT_EQ(avg.steps, 3);
  // avg_1 = w_1, avg_k = decay avg_(k-1) + (1 - decay) w_k (torch AveragedModel, EMA).
  auto mix = [decay](const auto& a, const auto& w) {
    return (decay * a + (1.0 - decay) * w).eval();
  };
  Mlp want = live[0];
  for (std::size_t k = 1; k < 3; ++k) {
    want.w1 = mix(want.w1, live[k].w1);
    want.b1 = mix(want.b1, live[k].b1);
    want.w2 = mix(want.w2, live[k].w2);
    want.b2 = mix(want.b2, live[k].b2);
    want.w3 = mix(want.w3, live[k].w3);
    want.b3 = mix(want.b3, live[k].b3);
  }
  EXPECT_LE(MaxAbsDiff(avg.mlp, want), 1e-15);
  EXPECT_GT(MaxAbsDiff(avg.mlp, live[2]), 1e-6);  // really an average, not the last weights
  // Adam steps the live weights as without averaging: the same batch losses, to the bit; the
  // validation loss is the average's.
  ASSERT_EQ(avg.history.size(), plain.history.size());
  for (std::size_t e = 0; e < avg.history.size(); ++e) {
    EXPECT_EQ(avg.history[e].train_loss, plain.history[e].train_loss) << e;
  }
  EXPECT_EQ(avg.history[0].validation_loss, plain.history[0].validation_loss);
  EXPECT_NE(avg.history[2].validation_loss, plain.history[2].validation_loss);
  EXPECT_NEAR(ReferenceSplitLoss(avg.mlp, d, {1}, true, avg.weight_scale), avg.best_validation_loss,
              1e-12 * avg.best_validation_loss);
  // Out of range.
  o.weight_average_decay = 1.0;
  EXPECT_FALSE(TrainMlp(d, o, &avg).ok());
}

TEST(MlpTrainer, SameSeedIsBitIdenticalOtherSeedDiffers) {
  const MlpTrainingData d = KnownData(6, 120);
  for (TrainerKernel k : AvailableKernels()) {
    TrainerOptions o;
    o.batch_size = 50;
    o.max_epochs = 15;
    o.validation_groups = {1};
    o.kernel = k;
    o.seed = 123;
    TrainResult a, b, c;
    ASSERT_TRUE(TrainMlp(d, o, &a).ok());
    ASSERT_TRUE(TrainMlp(d, o, &b).ok());
    o.seed = 124;
    ASSERT_TRUE(TrainMlp(d, o, &c).ok());
    EXPECT_EQ(a.kernel, k);
    EXPECT_TRUE(SameWeights(a.mlp, b.mlp)) << TrainerKernelName(k);
    ASSERT_EQ(a.history.size(), b.history.size());
    for (std::size_t e = 0; e < a.history.size(); ++e) {
      EXPECT_EQ(a.history[e].train_loss, b.history[e].train_loss);
      EXPECT_EQ(a.history[e].validation_loss, b.history[e].validation_loss);
    }
    EXPECT_FALSE(SameWeights(a.mlp, c.mlp));
    EXPECT_NE(a.history.back().train_loss, c.history.back().train_loss);
    EXPECT_GT((a.mlp.w2 - c.mlp.w2).cwiseAbs().maxCoeff(), 1e-2);
  }
}

TEST(MlpTrainer, HeldOutGroupsDoNotAffectTraining) {
  const MlpTrainingData clean = KnownData(6, 100);
  MlpTrainingData corrupt = clean;
  for (int i = 0; i < corrupt.inputs.rows(); ++i) {
    if (corrupt.groups[static_cast<std::size_t>(i)] == 3) {
      corrupt.targets.row(i) = corrupt.targets.row(i) * 100.0 + Eigen::RowVector2d(5e3, -7e3);
      corrupt.inputs(i, 2) += 50.0;  // also far outside the input range
      corrupt.weights[i] *= 1e3;
    }
  }
  TrainerOptions o;
  o.batch_size = 40;
  o.max_epochs = 10;
  o.validation_groups = {3};
  TrainResult a, b;
  ASSERT_TRUE(TrainMlp(clean, o, &a).ok());
  ASSERT_TRUE(TrainMlp(corrupt, o, &b).ok());
  // Normalisation, shuffles and steps saw only the training groups: identical to the bit.
  EXPECT_TRUE(SameWeights(a.mlp, b.mlp));
  EXPECT_EQ(a.weight_scale, b.weight_scale);
  for (std::size_t e = 0; e < a.history.size(); ++e) {
    EXPECT_EQ(a.history[e].train_loss, b.history[e].train_loss);
  }
  // ... while the corruption is really there, in the validation loss.
  EXPECT_GT(b.final_validation_loss, 1e4 * a.final_validation_loss);
  // Holding out a different group instead makes the corrupted cycle part of training.
  o.validation_groups = {0};
  TrainResult c, e;
  ASSERT_TRUE(TrainMlp(clean, o, &c).ok());
  ASSERT_TRUE(TrainMlp(corrupt, o, &e).ok());
  EXPECT_FALSE(SameWeights(c.mlp, e.mlp));
}

TEST(MlpTrainer, NormalisationFromTrainingSplit) {
  const MlpTrainingData d = KnownData(6, 50);
  TrainerOptions o;
  o.max_epochs = 1;
  o.validation_groups = {5};
  TrainResult r;
  ASSERT_TRUE(TrainMlp(d, o, &r).ok());
  const int n = 250;  // groups 0..4
  Vec3 mean = d.inputs.topRows(n).colwise().mean().transpose();
  Vec3 sd =
      ((d.inputs.topRows(n).rowwise() - mean.transpose()).array().square().colwise().sum() / n)
          .sqrt()
          .transpose();
  // slope takes three values, depth two over groups 0..4: non-degenerate
  EXPECT_LE((r.mlp.input_mean - mean).cwiseAbs().maxCoeff(), 1e-14);
  EXPECT_LE((r.mlp.input_std - sd).cwiseAbs().maxCoeff(), 1e-14);
  const Eigen::VectorXd w = d.weights.head(n);
  const Vec2 om =
      (d.targets.topRows(n).array().colwise() * w.array()).colwise().sum().transpose() / w.sum();
  Vec2 osd;
  for (int k = 0; k < 2; ++k) {
    osd[k] = std::sqrt((w.array() * (d.targets.col(k).head(n).array() - om[k]).square()).sum() /
                       w.sum());
  }
  EXPECT_LE((r.mlp.output_mean - om).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LE((r.mlp.output_std - osd).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_NEAR(r.weight_scale, n / w.sum(), 1e-15 * r.weight_scale);

  // A constant input column (a single slope) gets std 1 instead of 0.
  MlpTrainingData flat = d;
  flat.inputs.col(1).setConstant(0.3557);
  ASSERT_TRUE(TrainMlp(flat, o, &r).ok());
  EXPECT_EQ(r.mlp.input_std[1], 1.0);
  EXPECT_NEAR(r.mlp.input_mean[1], 0.3557, 1e-15);
}

TEST(MlpTrainer, XavierInitFromRawMersenneTwister) {
  std::mt19937_64 rng(99);
  const Mlp m = XavierInitMlp(Activation::kRelu, &rng);
  EXPECT_EQ(m.act1, Activation::kRelu);
  EXPECT_EQ(m.act2, Activation::kRelu);
  std::mt19937_64 ref(99);
  std::vector<double> u(64 * 3 + 16 * 64 + 2 * 16);
  for (double& v : u) v = static_cast<double>(ref() >> 11) / 9007199254740992.0;
  const double a1 = std::sqrt(6.0 / 67.0), a2 = std::sqrt(6.0 / 80.0), a3 = std::sqrt(6.0 / 18.0);
  EXPECT_EQ(m.w1(0, 0), a1 * (2.0 * u[0] - 1.0));
  EXPECT_EQ(m.w1(0, 1), a1 * (2.0 * u[1] - 1.0));  // row by row
  EXPECT_EQ(m.w1(1, 0), a1 * (2.0 * u[3] - 1.0));
  EXPECT_EQ(m.w2(0, 0), a2 * (2.0 * u[192] - 1.0));
  EXPECT_EQ(m.w3(1, 15), a3 * (2.0 * u.back() - 1.0));
  EXPECT_LE(m.w1.cwiseAbs().maxCoeff(), a1);
  EXPECT_LE(m.w2.cwiseAbs().maxCoeff(), a2);
  EXPECT_LE(m.w3.cwiseAbs().maxCoeff(), a3);
  EXPECT_TRUE(m.b1.isZero(0.0) && m.b2.isZero(0.0) && m.b3.isZero(0.0));
  // U(-a, a) has variance a^2 / 3: 1024 samples give it within ~10 %
  const double var = m.w2.array().square().mean();
  EXPECT_NEAR(var, a2 * a2 / 3.0, 0.12 * a2 * a2 / 3.0);
}

// ---------------------------------------------------------------------------------------------
// Errors

void ExpectError(const MlpTrainingData& d, const TrainerOptions& o, const std::string& what) {
  TrainResult r;
  const Status st = TrainMlp(d, o, &r);
  EXPECT_FALSE(st.ok());
  EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(st.message().find(what), std::string::npos) << st.message();
}

TEST(MlpTrainer, ErrorsNameTheProblem) {
  const MlpTrainingData good = KnownData(3, 20);
  TrainerOptions o;
  o.max_epochs = 2;
  {
    MlpTrainingData d = good;
    d.targets.conservativeResize(59, 2);
    ExpectError(d, o, "shape mismatch: targets has 59 rows, inputs 60");
  }
  {
    MlpTrainingData d = good;
    d.weights.conservativeResize(10);
    ExpectError(d, o, "shape mismatch: weights has 10 entries");
  }
  {
    MlpTrainingData d = good;
    d.groups.pop_back();
    ExpectError(d, o, "shape mismatch: groups has 59 entries");
  }
  {
    MlpTrainingData d = good;
    d.inputs(17, 2) = std::nan("");
    ExpectError(d, o, "inputs[17][2]: not finite (nan)");
  }
  {
    MlpTrainingData d = good;
    d.targets(3, 1) = HUGE_VAL;
    ExpectError(d, o, "targets[3][1]: not finite (inf)");
  }
  {
    MlpTrainingData d = good;
    d.weights[4] = -1.0;
    ExpectError(d, o, "weights[4]: -1");
  }
  {
    MlpTrainingData d = good;
    d.inputs.resize(0, 3);
    d.targets.resize(0, 2);
    d.weights.resize(0);
    d.groups.clear();
    ExpectError(d, o, "no samples");
  }
  {
    TrainerOptions bad = o;
    bad.validation_groups = {0, 1, 2};
    ExpectError(good, bad, "empty training split");
    bad.validation_groups = {7};
    ExpectError(good, bad, "validation group 7 does not occur");
  }
  {
    MlpTrainingData d = good;
    for (int i = 0; i < 20; ++i) d.weights[i] = 0.0;
    TrainerOptions bad = o;
    bad.validation_groups = {1, 2};
    ExpectError(d, bad, "weights sum to 0");
  }
  {
    TrainerOptions bad = o;
    bad.batch_size = 0;
    ExpectError(good, bad, "trainer options: batch_size");
    std::string why;
    EXPECT_FALSE(bad.IsValid(&why));
    EXPECT_NE(why.find("batch_size"), std::string::npos);
    bad = o;
    bad.adam.beta2 = 1.0;
    ExpectError(good, bad, "adam.beta2");
    bad = o;
    bad.activation = Activation::kLinear;
    ExpectError(good, bad, "activation");
    bad = o;
    bad.max_epochs = 0;
    ExpectError(good, bad, "max_epochs");
    EXPECT_TRUE(o.IsValid(&why));
  }
  {
    MlpOptimizer opt(RandomMlp(Activation::kTanh, 1), AdamOptions{}, 8);
    const Batch b = RandomBatch(9, 2);
    const Status st = opt.Step(b.x, b.h, b.w);
    EXPECT_NE(st.message().find("batch of 9 rows > max_batch_size 8"), std::string::npos)
        << st.message();
    const Status st2 = opt.Step(b.x.topRows(4), b.h.topRows(3), b.w.head(4));
    EXPECT_NE(st2.message().find("shape mismatch"), std::string::npos) << st2.message();
    Mlp broken = RandomMlp(Activation::kTanh, 1);
    broken.input_std[0] = 0.0;
    MlpOptimizer bad(broken, AdamOptions{}, 8);
    EXPECT_NE(bad.Step(b.x.topRows(4), b.h.topRows(4), b.w.head(4)).message().find("input_std"),
              std::string::npos);
  }
}

}  // namespace
}  // namespace xcv::offline
