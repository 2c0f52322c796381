// Training the shaping network of Sec. III-B (xcv::Mlp, 3 -> 64 -> 16 -> 2) in plain C++:
// Xavier initialisation, shuffled mini-batches, Adam with torch.optim.Adam's semantics,
// validation on held-out demonstration cycles, early stopping that keeps the best weights,
// optionally of an exponential moving average of the weights (weight_average_decay).
//
// The loss (DESIGN.md section 4: f-space error, i.e. h weighted by (|g - y0| s)^2). For n
// samples with inputs x_i, targets h_i [2] and weights w_i >= 0:
//
//   t_ik = (h_ik - output_mean_k) / output_std_k          normalised target
//   y_i  = W3 a2(a1(x_n,i)) + b3                           network output before de-normalisation
//   L    = 1/(2n) sum_i sum_{k=0,1} c w_i (y_ik - t_ik)^2  mean over samples and both outputs
//
// i.e. a weighted MSE in normalised output space, which equals the MSE of h with output k
// weighted by c w_i / output_std_k^2. c is TrainResult::weight_scale: n_train / sum of the
// training weights when TrainerOptions::normalize_weights (then the mean weight is 1 and a
// network that predicts the weighted mean h scores L = 1 on the training split), else 1. All
// losses reported here (batch, epoch, validation) are this L. MlpOptimizer applies the weights
// as given (c = 1).
//
// Normalisation (stored in the Mlp): input mean and std are the plain mean and population std
// of the training split's inputs; output mean and std are weighted by w (the samples the loss
// ignores, s -> 0 where h_target blows up, do not inflate them). A std below 1e-12 * max(1,
// |mean|) (a constant column, e.g. a single slope) is replaced by 1.
//
// Determinism: the same data, options and kernel give bit-identical weights and losses. The
// random stream is one std::mt19937_64(seed), used through its raw 64-bit outputs only (never
// std::*_distribution, whose output is implementation-defined): first the initial weights, then
// one Fisher-Yates shuffle of the training samples per epoch.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "xcv/mlp.h"
#include "xcv/status.h"

namespace xcv::offline {

/// Samples for the shaping network, one row each (N rows).
struct MlpTrainingData {
  /// [N x 3]: s [-] (phase), slope [rad], depth [m].
  Eigen::Matrix<double, Eigen::Dynamic, 3> inputs;
  /// [N x 2]: target h along the DMP frame axes 1, 2.
  Eigen::Matrix<double, Eigen::Dynamic, 2> targets;
  /// [N] loss weights >= 0, e.g. (|g - y0| s)^2; empty means all 1.
  Eigen::VectorXd weights;
  /// [N] group (demonstration cycle) id of each sample; empty means all in group 0.
  std::vector<int> groups;

  /// Shapes agree and every number is finite (weights also >= 0); otherwise the message names
  /// the field, row and column ("inputs[17][2]: not finite (nan)").
  Status Validate() const;
};

/// torch.optim.Adam (amsgrad = false, weight_decay = 0), per step t = 1, 2, ...:
///   m = b1 m + (1 - b1) g,  v = b2 v + (1 - b2) g^2
///   p -= (lr / (1 - b1^t)) m / (sqrt(v) / sqrt(1 - b2^t) + eps)
/// i.e. p -= lr m_hat / (sqrt(v_hat) + eps) with m_hat = m / (1 - b1^t), v_hat = v / (1 - b2^t).
struct AdamOptions {
  double learning_rate = 1e-3;
  double beta1 = 0.9;
  double beta2 = 0.999;
  double epsilon = 1e-8;

  /// lr > 0, 0 <= b1, b2 < 1, eps > 0, all finite; otherwise `why` names the field.
  bool IsValid(std::string* why) const;
};

/// Implementation of the batched forward/backward pass. All compute the same function; the
/// vector width (and use of FMA) changes the rounding, so bit-identical results need the same
/// kernel. kAuto picks the widest one the CPU supports.
enum class TrainerKernel {
  kAuto,
  kPortable,  // 128-bit vectors (SSE2 on x86-64), any CPU
  kAvx2,      // 256-bit vectors + FMA (x86-64-v3)
  kAvx512,    // 512-bit vectors + FMA (AVX-512 F/DQ/VL)
};

/// "auto", "portable", "avx2", "avx512".
const char* TrainerKernelName(TrainerKernel kernel) noexcept;
/// True if this build and CPU can run `kernel` (kAuto and kPortable always).
bool TrainerKernelAvailable(TrainerKernel kernel) noexcept;
/// kAuto -> the widest available kernel; any other value is returned as is.
TrainerKernel ResolveTrainerKernel(TrainerKernel kernel) noexcept;

/// One completed epoch, passed to TrainerOptions::progress and kept in TrainResult::history.
struct EpochStats {
  int epoch = 0;       // 1-based
  int max_epochs = 0;  // TrainerOptions::max_epochs, for a progress bar
  /// Mean of the batch losses of this epoch weighted by batch size (each batch loss taken
  /// before its Adam step), i.e. the training loss of the live weights as they moved (not of
  /// the average, with TrainerOptions::weight_average_decay).
  double train_loss = 0.0;
  /// Loss on the validation groups after the epoch; NaN when there is no validation split.
  double validation_loss = 0.0;
  double epoch_seconds = 0.0;      // wall time of this epoch incl. validation
  double epoch_cpu_seconds = 0.0;  // process CPU time (std::clock) of the same
  double elapsed_seconds = 0.0;    // since TrainMlp was called
  bool improved = false;           // this epoch became the best so far
};

struct TrainerOptions {
  /// Hidden activation (both hidden layers): kTanh or kRelu.
  Activation activation = Activation::kTanh;
  /// Samples per Adam step; the last batch of an epoch holds the remainder.
  int batch_size = 256;
  int max_epochs = 2000;
  /// Stop after this many epochs without improvement of the monitored loss (the validation
  /// loss, or the epoch's train loss when there are no validation groups); 0 disables.
  int patience = 100;
  /// An epoch improves if monitored < best * (1 - min_relative_improvement).
  double min_relative_improvement = 0.0;
  AdamOptions adam;
  /// Exponential moving average of the weights (Polyak averaging; torch.optim.swa_utils.
  /// AveragedModel with get_ema_multi_avg_fn(decay)): after the first Adam step the average is
  /// the weights, after every later step avg = decay avg + (1 - decay) w. When > 0, the
  /// validation loss, the early stopping and the returned network use the average (without
  /// validation groups the monitored loss is then the average's loss on the training split),
  /// while Adam steps the live weights exactly as without it; 0 (the default) disables it. In
  /// [0, 1).
  double weight_average_decay = 0.0;
  std::uint64_t seed = 1;
  /// Groups held out for validation (whole cycles); each must occur in the data.
  std::vector<int> validation_groups;
  /// Scale the weights to mean 1 over the training split (see the file comment).
  bool normalize_weights = true;
  TrainerKernel kernel = TrainerKernel::kAuto;
  /// Called after every epoch (may be empty).
  std::function<void(const EpochStats&)> progress;

  /// Every field in range; otherwise `why` names the first bad one.
  bool IsValid(std::string* why) const;
};

struct TrainResult {
  /// The best epoch's weights with the training split's normalisation (MlpToJson writes it).
  Mlp mlp;
  TrainerKernel kernel = TrainerKernel::kPortable;  // the kernel actually used
  int epochs = 0;                                   // epochs run
  int best_epoch = 0;                               // 1-based epoch whose weights `mlp` holds
  bool stopped_early = false;                       // by patience, before max_epochs
  long long steps = 0;                              // Adam steps taken
  int train_samples = 0;
  int validation_samples = 0;
  int train_groups = 0;
  int validation_groups = 0;
  double weight_scale = 1.0;  // c in the file comment
  /// Losses of the initial (Xavier) weights on the full training / validation split.
  double initial_train_loss = 0.0;
  double initial_validation_loss = 0.0;  // NaN without a validation split
  /// Losses of the returned weights on the full training / validation split.
  double best_train_loss = 0.0;
  double best_validation_loss = 0.0;  // NaN without a validation split
  /// The last epoch's EpochStats::train_loss and validation_loss.
  double final_train_loss = 0.0;
  double final_validation_loss = 0.0;
  std::vector<EpochStats> history;
  double setup_seconds = 0.0;       // validation, normalisation, initial losses
  double train_seconds = 0.0;       // sum of epoch_seconds
  double mean_epoch_seconds = 0.0;  // train_seconds / epochs
};

/// Trains a new network on `data` (rows of the validation groups held out). On error
/// (bad options or data, empty split, loss turned non-finite) returns a Status naming the
/// problem; after divergence `result` still holds the best epoch so far.
Status TrainMlp(const MlpTrainingData& data, const TrainerOptions& options, TrainResult* result);

/// Xavier/Glorot-uniform weights (U(-a, a), a = sqrt(6 / (fan_in + fan_out))), zero biases,
/// identity normalisation. One raw std::mt19937_64 output r per weight, u = (r >> 11) * 2^-53,
/// w = a (2u - 1), drawn for w1, w2, w3 in turn, each row by row ([out][in] order).
Mlp XavierInitMlp(Activation activation, std::mt19937_64* rng);

/// Gradient of the loss L with respect to each parameter block of an Mlp (same shapes).
struct MlpGradient {
  Eigen::Matrix<double, Mlp::kHidden1, Mlp::kInputs> w1;
  Eigen::Matrix<double, Mlp::kHidden1, 1> b1;
  Eigen::Matrix<double, Mlp::kHidden2, Mlp::kHidden1> w2;
  Eigen::Matrix<double, Mlp::kHidden2, 1> b2;
  Eigen::Matrix<double, Mlp::kOutputs, Mlp::kHidden2> w3;
  Eigen::Matrix<double, Mlp::kOutputs, 1> b3;
};

/// One network under training: its weights, Adam moments and step count, and preallocated
/// batch buffers (no allocation per step). TrainMlp's building block, public for tests and
/// tools that drive training step by step. Batches use the network's own normalisation
/// (mlp().input_mean etc.) and the weights as given (c = 1).
class MlpOptimizer {
 public:
  /// `start` must be valid (Mlp::IsValid; otherwise every call returns the reason); its
  /// hidden activations (tanh, relu or linear) are used as they are. A kernel the CPU lacks
  /// falls back to kPortable (see kernel()).
  MlpOptimizer(const Mlp& start, const AdamOptions& adam, int max_batch_size,
               TrainerKernel kernel = TrainerKernel::kAuto);
  ~MlpOptimizer();
  MlpOptimizer(MlpOptimizer&&) noexcept;
  MlpOptimizer& operator=(MlpOptimizer&&) noexcept;

  using Inputs = Eigen::Ref<const Eigen::Matrix<double, Eigen::Dynamic, 3>>;
  using Targets = Eigen::Ref<const Eigen::Matrix<double, Eigen::Dynamic, 2>>;
  using Weights = Eigen::Ref<const Eigen::VectorXd>;

  /// Loss L of the current weights on a batch (B rows, 1 <= B <= max_batch_size: inputs
  /// [B x 3], targets [B x 2], weights [B]) and its gradient.
  Status LossAndGradient(const Inputs& inputs, const Targets& targets, const Weights& weights,
                         double* loss, MlpGradient* gradient);
  /// One Adam step on a batch (as above); `loss` (may be null) gets L before the step.
  Status Step(const Inputs& inputs, const Targets& targets, const Weights& weights,
              double* loss = nullptr);
  /// L of the current weights on any number of rows (>= 1), evaluated in batches.
  Status Loss(const Inputs& inputs, const Targets& targets, const Weights& weights, double* loss);

  /// The current weights (with the normalisation of `start`).
  const Mlp& mlp() const;
  long long steps() const;
  int max_batch_size() const;
  TrainerKernel kernel() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace xcv::offline
