#include "xcv/offline/mlp_trainer.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <ctime>
#include <limits>
#include <set>
#include <utility>

// The batched forward/backward pass is written once with GCC/Clang vector extensions, for a
// vector of L doubles, and compiled three times: L = 2 without target attributes (SSE2 on
// x86-64, whatever the target offers elsewhere), L = 4 for AVX2 + FMA and L = 8 for AVX-512,
// the last two selected at run time. Eigen is not used inside the kernels: its packet width is
// fixed per translation unit, and Eigen templates instantiated with AVX enabled would leak into
// other translation units through the linker.
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#define XCV_TRAINER_X86 1
#else
#define XCV_TRAINER_X86 0
#endif

#define XCV_ALWAYS_INLINE inline __attribute__((always_inline))

namespace xcv::offline {
namespace {

constexpr int kIn = Mlp::kInputs;
constexpr int kH1 = Mlp::kHidden1;
constexpr int kH2 = Mlp::kHidden2;
constexpr int kOut = Mlp::kOutputs;

// Flat parameter vector: each block in Eigen's (column-major) storage order, so element (r, c)
// of w1 is p[kW1 + c * kH1 + r].
constexpr int kW1 = 0;
constexpr int kB1 = kW1 + kH1 * kIn;
constexpr int kW2 = kB1 + kH1;
constexpr int kB2 = kW2 + kH2 * kH1;
constexpr int kW3 = kB2 + kH2;
constexpr int kB3 = kW3 + kOut * kH2;
constexpr int kParams = kB3 + kOut;

// Batches are padded with zero-weight samples to a multiple of this (two 8-lane vectors).
constexpr int kPad = 16;

using Clock = std::chrono::steady_clock;

double Seconds(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}

// ---------------------------------------------------------------------------------------------
// Kernels

template <int L>
struct Simd {
  typedef double D __attribute__((vector_size(8 * L)));
  typedef std::uint64_t U __attribute__((vector_size(8 * L)));
};

// Vectors are passed by reference only: by value they would change the ABI of these (inlined)
// helpers between the target variants (-Wpsabi).
template <class V>
XCV_ALWAYS_INLINE void Load(const double* p, V* v) {
  std::memcpy(v, p, sizeof(V));
}
template <class V>
XCV_ALWAYS_INLINE void Store(double* p, const V& v) {
  std::memcpy(p, &v, sizeof(V));
}
template <class V>
XCV_ALWAYS_INLINE double HorizontalSum(const V& v) {
  double s = v[0];
  for (unsigned l = 1; l < sizeof(V) / sizeof(double); ++l) s += v[l];
  return s;
}

// exp(2x) for x clamped to +-20 (where tanh is +-1 in double): Cody-Waite reduction
// 2x = k ln2 + r, |r| <= ln2 / 2, a polynomial for exp(r) and 2^k built in the exponent bits.
template <int L>
XCV_ALWAYS_INLINE void ExpOfTwice(const typename Simd<L>::D& x, typename Simd<L>::D* e) {
  using V = typename Simd<L>::D;
  using U = typename Simd<L>::U;
  constexpr double kMagic = 0x1.8p52;  // adding it rounds to an integer held in the low bits
  constexpr double kLog2e = 1.4426950408889634;
  constexpr double kLn2Hi = 0x1.62e42fefa3800p-1;
  constexpr double kLn2Lo = 0x1.ef35793c76730p-45;
  V y = 2.0 * x;
  y = y < -40.0 ? -40.0 : y;
  y = y > 40.0 ? 40.0 : y;
  const V t = y * kLog2e + kMagic;
  const V k = t - kMagic;
  const V r = (y - k * kLn2Hi) - k * kLn2Lo;
  // exp(r): near-minimax (Chebyshev) polynomial of degree 11, truncation error 3e-18
  V p = r * 2.5110049204818658e-08 + 2.763265472252779e-07;
  p = p * r + 2.755724088722987e-06;
  p = p * r + 2.4801485441561313e-05;
  p = p * r + 0.00019841269890076403;
  p = p * r + 0.0013888888952352863;
  p = p * r + 0.008333333333319589;
  p = p * r + 0.04166666666648795;
  p = p * r + 0.1666666666666668;
  p = p * r + 0.5000000000000019;
  p = p * r + 1.0;
  p = p * r + 1.0;
  const U scale = ((U)t + 1023) << 52;  // 2^k: k + 1023 in the exponent field
  *e = p * (V)scale;
}

// tanh(x) = 1 - 2 / (exp(2x) + 1), the runtime's formula, for two vectors with one division
// (the divider is the bottleneck of the forward pass): 2 / d0 = d1 * 2 / (d0 d1); d0 d1 <=
// (e^40 + 1)^2 cannot overflow. Within 1e-15 of std::tanh (absolute; measured 7e-16).
template <int L>
XCV_ALWAYS_INLINE void TanhPairInPlace(typename Simd<L>::D* x0, typename Simd<L>::D* x1) {
  using V = typename Simd<L>::D;
  V e0, e1;
  ExpOfTwice<L>(*x0, &e0);
  ExpOfTwice<L>(*x1, &e1);
  const V d0 = e0 + 1.0;
  const V d1 = e1 + 1.0;
  const V q = 2.0 / (d0 * d1);
  *x0 = 1.0 - q * d1;
  *x1 = 1.0 - q * d0;
}

template <int L>
XCV_ALWAYS_INLINE void ActivatePairInPlace(Activation act, typename Simd<L>::D* z0,
                                           typename Simd<L>::D* z1) {
  using V = typename Simd<L>::D;
  if (act == Activation::kTanh) {
    TanhPairInPlace<L>(z0, z1);
  } else if (act == Activation::kRelu) {
    *z0 = *z0 > 0.0 ? *z0 : V{};
    *z1 = *z1 > 0.0 ? *z1 : V{};
  }
}

// d = dL/da -> dL/dz for a = act(z), from a.
template <int L>
XCV_ALWAYS_INLINE void ScaleByDerivative(Activation act, const typename Simd<L>::D& a,
                                         typename Simd<L>::D* d) {
  using V = typename Simd<L>::D;
  if (act == Activation::kTanh) {
    *d = *d * (1.0 - a * a);
  } else if (act == Activation::kRelu) {
    *d = a > 0.0 ? *d : V{};  // torch: zero gradient at z = 0 as well
  }
}

// One batch in sample-contiguous rows of `stride` doubles: row c of x is feature c of every
// sample. `padded` samples are processed (a multiple of kPad; the padding has weight 0).
struct BatchView {
  const double* x;  // [kIn][stride] normalised inputs
  const double* t;  // [kOut][stride] normalised targets
  const double* w;  // [stride] per-sample loss weight (0 in the padding)
  double* a1;       // [kH1][stride] scratch
  double* a2;       // [kH2][stride]
  double* dz1;      // [kH1][stride]
  double* dz2;      // [kH2][stride]
  int stride;
  int padded;
  Activation act1;
  Activation act2;
};

// Returns S = sum_n w_n sum_k (y_kn - t_kn)^2 and, if kGrad, writes dS/2 / dp to g[kParams].
template <int L, bool kGrad>
XCV_ALWAYS_INLINE double RunBatch(const double* p, const BatchView& b, double* g) {
  using V = typename Simd<L>::D;
  const int s = b.stride;
  const int np = b.padded;
  const double* w1 = p + kW1;
  const double* b1 = p + kB1;
  const double* w2 = p + kW2;
  const double* b2 = p + kB2;
  const double* w3 = p + kW3;
  const double* b3 = p + kB3;
  // Register blocking: AVX-512 has 32 vector registers, the others 16.
  constexpr int kRows = L >= 8 ? 8 : 4;
  constexpr int kCols = L >= 8 ? 4 : 2;

  // Layer 1: a1 = act1(W1 x + b1), four units per pass over the inputs.
  for (int j0 = 0; j0 < kH1; j0 += 4) {
    for (int n = 0; n < np; n += L) {
      V x0, x1, x2;
      Load(b.x + n, &x0);
      Load(b.x + s + n, &x1);
      Load(b.x + 2 * s + n, &x2);
      V z[4];
#pragma GCC unroll 4
      for (int r = 0; r < 4; ++r) {
        const int j = j0 + r;
        z[r] = b1[j] + w1[j] * x0 + w1[kH1 + j] * x1 + w1[2 * kH1 + j] * x2;
      }
      ActivatePairInPlace<L>(b.act1, &z[0], &z[1]);
      ActivatePairInPlace<L>(b.act1, &z[2], &z[3]);
#pragma GCC unroll 4
      for (int r = 0; r < 4; ++r) Store(b.a1 + (j0 + r) * s + n, z[r]);
    }
  }

  // Layer 2: a2 = act2(W2 a1 + b2), register blocks of kRows units x 2 vectors of samples.
  for (int i0 = 0; i0 < kH2; i0 += kRows) {
    for (int n = 0; n < np; n += 2 * L) {
      V acc[kRows][2];
#pragma GCC unroll 8
      for (int r = 0; r < kRows; ++r) {
        acc[r][0] = V{} + b2[i0 + r];
        acc[r][1] = acc[r][0];
      }
      for (int j = 0; j < kH1; ++j) {
        V a0, a1;
        Load(b.a1 + j * s + n, &a0);
        Load(b.a1 + j * s + n + L, &a1);
#pragma GCC unroll 8
        for (int r = 0; r < kRows; ++r) {
          const double wv = w2[j * kH2 + i0 + r];
          acc[r][0] += wv * a0;
          acc[r][1] += wv * a1;
        }
      }
#pragma GCC unroll 8
      for (int r = 0; r < kRows; ++r) {
        ActivatePairInPlace<L>(b.act2, &acc[r][0], &acc[r][1]);
        Store(b.a2 + (i0 + r) * s + n, acc[r][0]);
        Store(b.a2 + (i0 + r) * s + n + L, acc[r][1]);
      }
    }
  }

  // Output layer and loss; with kGrad also dL/dW3, dL/db3 and dz2 = dL/dz2.
  V loss{};
  V g3[kOut][kH2 + 1];
  if (kGrad) {
    for (int o = 0; o < kOut; ++o) {
      for (int i = 0; i <= kH2; ++i) g3[o][i] = V{};
    }
  }
  for (int n = 0; n < np; n += L) {
    V a[kH2];
#pragma GCC unroll 16
    for (int i = 0; i < kH2; ++i) Load(b.a2 + i * s + n, &a[i]);
    V y0 = V{} + b3[0];
    V y1 = V{} + b3[1];
#pragma GCC unroll 16
    for (int i = 0; i < kH2; ++i) {
      y0 += w3[2 * i] * a[i];
      y1 += w3[2 * i + 1] * a[i];
    }
    V wt, t0, t1;
    Load(b.w + n, &wt);
    Load(b.t + n, &t0);
    Load(b.t + s + n, &t1);
    const V r0 = y0 - t0;
    const V r1 = y1 - t1;
    const V d0 = wt * r0;
    const V d1 = wt * r1;
    loss += d0 * r0 + d1 * r1;
    if (kGrad) {
#pragma GCC unroll 16
      for (int i = 0; i < kH2; ++i) {
        g3[0][i] += d0 * a[i];
        g3[1][i] += d1 * a[i];
        V da = w3[2 * i] * d0 + w3[2 * i + 1] * d1;
        ScaleByDerivative<L>(b.act2, a[i], &da);
        Store(b.dz2 + i * s + n, da);
      }
      g3[0][kH2] += d0;
      g3[1][kH2] += d1;
    }
  }
  if (!kGrad) return HorizontalSum(loss);

  for (int i = 0; i < kH2; ++i) {
    g[kW3 + 2 * i] = HorizontalSum(g3[0][i]);
    g[kW3 + 2 * i + 1] = HorizontalSum(g3[1][i]);
  }
  g[kB3] = HorizontalSum(g3[0][kH2]);
  g[kB3 + 1] = HorizontalSum(g3[1][kH2]);

  // dL/dW2 = dz2 a1^T (blocks of 4 x kCols dot products over the batch), dL/db2 = sum dz2.
  for (int i0 = 0; i0 < kH2; i0 += 4) {
    for (int j0 = 0; j0 < kH1; j0 += kCols) {
      V acc[4][kCols];
#pragma GCC unroll 4
      for (int r = 0; r < 4; ++r) {
#pragma GCC unroll 4
        for (int c = 0; c < kCols; ++c) acc[r][c] = V{};
      }
      for (int n = 0; n < np; n += L) {
        V a[kCols];
#pragma GCC unroll 4
        for (int c = 0; c < kCols; ++c) Load(b.a1 + (j0 + c) * s + n, &a[c]);
#pragma GCC unroll 4
        for (int r = 0; r < 4; ++r) {
          V d;
          Load(b.dz2 + (i0 + r) * s + n, &d);
#pragma GCC unroll 4
          for (int c = 0; c < kCols; ++c) acc[r][c] += d * a[c];
        }
      }
#pragma GCC unroll 4
      for (int r = 0; r < 4; ++r) {
#pragma GCC unroll 4
        for (int c = 0; c < kCols; ++c) {
          g[kW2 + (j0 + c) * kH2 + i0 + r] = HorizontalSum(acc[r][c]);
        }
      }
    }
  }
  for (int i = 0; i < kH2; ++i) {
    V sum{};
    for (int n = 0; n < np; n += L) {
      V d;
      Load(b.dz2 + i * s + n, &d);
      sum += d;
    }
    g[kB2 + i] = HorizontalSum(sum);
  }

  // dz1 = (W2^T dz2) * act1'(a1), blocks of kRows units x 2 vectors.
  for (int j0 = 0; j0 < kH1; j0 += kRows) {
    for (int n = 0; n < np; n += 2 * L) {
      V acc[kRows][2];
#pragma GCC unroll 8
      for (int r = 0; r < kRows; ++r) {
        acc[r][0] = V{};
        acc[r][1] = V{};
      }
      for (int i = 0; i < kH2; ++i) {
        V d0, d1;
        Load(b.dz2 + i * s + n, &d0);
        Load(b.dz2 + i * s + n + L, &d1);
#pragma GCC unroll 8
        for (int r = 0; r < kRows; ++r) {
          const double wv = w2[(j0 + r) * kH2 + i];
          acc[r][0] += wv * d0;
          acc[r][1] += wv * d1;
        }
      }
#pragma GCC unroll 8
      for (int r = 0; r < kRows; ++r) {
        V a0, a1;
        Load(b.a1 + (j0 + r) * s + n, &a0);
        Load(b.a1 + (j0 + r) * s + n + L, &a1);
        ScaleByDerivative<L>(b.act1, a0, &acc[r][0]);
        ScaleByDerivative<L>(b.act1, a1, &acc[r][1]);
        Store(b.dz1 + (j0 + r) * s + n, acc[r][0]);
        Store(b.dz1 + (j0 + r) * s + n + L, acc[r][1]);
      }
    }
  }

  // dL/dW1 = dz1 x^T, dL/db1 = sum dz1.
  for (int j = 0; j < kH1; ++j) {
    V s0{}, s1{}, s2{}, s3{};
    for (int n = 0; n < np; n += L) {
      V d, x0, x1, x2;
      Load(b.dz1 + j * s + n, &d);
      Load(b.x + n, &x0);
      Load(b.x + s + n, &x1);
      Load(b.x + 2 * s + n, &x2);
      s0 += d * x0;
      s1 += d * x1;
      s2 += d * x2;
      s3 += d;
    }
    g[kW1 + j] = HorizontalSum(s0);
    g[kW1 + kH1 + j] = HorizontalSum(s1);
    g[kW1 + 2 * kH1 + j] = HorizontalSum(s2);
    g[kB1 + j] = HorizontalSum(s3);
  }
  return HorizontalSum(loss);
}

struct KernelOps {
  double (*loss_grad)(const double* p, const BatchView& b, double* g);
  double (*loss)(const double* p, const BatchView& b);
};

#define XCV_DEFINE_KERNELS(NAME, ATTR, LANES)                                  \
  ATTR double NAME##LossGrad(const double* p, const BatchView& b, double* g) { \
    return RunBatch<LANES, true>(p, b, g);                                     \
  }                                                                            \
  ATTR double NAME##Loss(const double* p, const BatchView& b) {                \
    return RunBatch<LANES, false>(p, b, nullptr);                              \
  }                                                                            \
  constexpr KernelOps k##NAME##Ops = {NAME##LossGrad, NAME##Loss};

XCV_DEFINE_KERNELS(Portable, , 2)
#if XCV_TRAINER_X86
XCV_DEFINE_KERNELS(Avx2, __attribute__((target("avx2,fma"))), 4)
XCV_DEFINE_KERNELS(Avx512, __attribute__((target("avx512f,avx512dq,avx512vl,avx2,fma"))), 8)
#endif
#undef XCV_DEFINE_KERNELS

bool CpuHasAvx2() {
#if XCV_TRAINER_X86
  __builtin_cpu_init();  // idempotent; needed if called before libgcc's own initialiser ran
  return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
#else
  return false;
#endif
}

bool CpuHasAvx512() {
#if XCV_TRAINER_X86
  return CpuHasAvx2() && __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512dq") &&
         __builtin_cpu_supports("avx512vl");
#else
  return false;
#endif
}

const KernelOps& OpsFor(TrainerKernel kernel) {
  switch (kernel) {
#if XCV_TRAINER_X86
    case TrainerKernel::kAvx2:
      return kAvx2Ops;
    case TrainerKernel::kAvx512:
      return kAvx512Ops;
#endif
    default:
      return kPortableOps;
  }
}

// ---------------------------------------------------------------------------------------------
// Parameters <-> Mlp

void MlpToParams(const Mlp& m, double* p) {
  std::copy(m.w1.data(), m.w1.data() + m.w1.size(), p + kW1);
  std::copy(m.b1.data(), m.b1.data() + m.b1.size(), p + kB1);
  std::copy(m.w2.data(), m.w2.data() + m.w2.size(), p + kW2);
  std::copy(m.b2.data(), m.b2.data() + m.b2.size(), p + kB2);
  std::copy(m.w3.data(), m.w3.data() + m.w3.size(), p + kW3);
  std::copy(m.b3.data(), m.b3.data() + m.b3.size(), p + kB3);
}

void ParamsToMlp(const double* p, Mlp* m) {
  std::copy(p + kW1, p + kB1, m->w1.data());
  std::copy(p + kB1, p + kW2, m->b1.data());
  std::copy(p + kW2, p + kB2, m->w2.data());
  std::copy(p + kB2, p + kW3, m->b2.data());
  std::copy(p + kW3, p + kB3, m->w3.data());
  std::copy(p + kB3, p + kParams, m->b3.data());
}

void ParamsToGradient(const double* g, MlpGradient* out) {
  std::copy(g + kW1, g + kB1, out->w1.data());
  std::copy(g + kB1, g + kW2, out->b1.data());
  std::copy(g + kW2, g + kB2, out->w2.data());
  std::copy(g + kB2, g + kW3, out->b2.data());
  std::copy(g + kW3, g + kB3, out->w3.data());
  std::copy(g + kB3, g + kParams, out->b3.data());
}

int RoundUp(int n, int m) { return (n + m - 1) / m * m; }

// ---------------------------------------------------------------------------------------------
// Core: parameters, Adam state and batch buffers, shared by MlpOptimizer and TrainMlp.

class Core {
 public:
  Core(const Mlp& start, const AdamOptions& adam, int max_batch, TrainerKernel kernel)
      : mlp_(start),
        adam_(adam),
        max_batch_(std::max(1, max_batch)),
        stride_(RoundUp(max_batch_, kPad)),
        kernel_(ResolveTrainerKernel(kernel)),
        ops_(&OpsFor(kernel_)),
        params_(kParams),
        m_(kParams, 0.0),
        v_(kParams, 0.0),
        grad_(kParams, 0.0) {
    if (!TrainerKernelAvailable(kernel_)) {
      kernel_ = TrainerKernel::kPortable;
      ops_ = &OpsFor(kernel_);
    }
    MlpToParams(start, params_.data());
    // x, t, w, a1, a2, dz1, dz2, aligned to 64 bytes.
    const int rows = kIn + kOut + 1 + 2 * kH1 + 2 * kH2;
    storage_.assign(static_cast<std::size_t>(rows) * static_cast<std::size_t>(stride_) + 8, 0.0);
    double* base = storage_.data();
    const auto addr = reinterpret_cast<std::uintptr_t>(base);
    base += ((64 - addr % 64) % 64) / sizeof(double);
    x_ = base;
    t_ = x_ + kIn * stride_;
    w_ = t_ + kOut * stride_;
    a1_ = w_ + stride_;
    a2_ = a1_ + kH1 * stride_;
    dz1_ = a2_ + kH2 * stride_;
    dz2_ = dz1_ + kH1 * stride_;
  }

  int max_batch() const { return max_batch_; }
  int stride() const { return stride_; }
  TrainerKernel kernel() const { return kernel_; }
  long long steps() const { return steps_; }
  const Mlp& mlp() const { return mlp_; }
  const std::vector<double>& params() const { return params_; }
  const double* grad() const { return grad_.data(); }
  void set_params(const std::vector<double>& p) { params_ = p; }

  // Rows of the batch buffer; callers fill samples [0, n) of each.
  double* x_row(int c) { return x_ + c * stride_; }
  double* t_row(int k) { return t_ + k * stride_; }
  double* w_row() { return w_; }

  // S = sum_n w_n |y_n - t_n|^2 over the n samples in the buffers (n <= max_batch), and its
  // half-gradient in grad().
  double LossGrad(int n) {
    const BatchView b = Pad(n);
    return ops_->loss_grad(params_.data(), b, grad_.data());
  }
  double LossOnly(int n) {
    const BatchView b = Pad(n);
    return ops_->loss(params_.data(), b);
  }
  // torch.optim.Adam's _single_tensor_adam (1.13), operation by operation; Eigen's packet
  // sqrt and division, the same for every kernel.
  void AdamStep() {
    ++steps_;
    const double t = static_cast<double>(steps_);
    const double b1 = adam_.beta1, b2 = adam_.beta2;
    const double step_size = adam_.learning_rate / (1.0 - std::pow(b1, t));
    const double bias_correction2_sqrt = std::sqrt(1.0 - std::pow(b2, t));
    Eigen::Map<Eigen::ArrayXd> p(params_.data(), kParams), m(m_.data(), kParams),
        v(v_.data(), kParams);
    const Eigen::Map<const Eigen::ArrayXd> g(grad_.data(), kParams);
    m = m * b1 + (1.0 - b1) * g;
    v = v * b2 + (1.0 - b2) * g * g;
    p = p + (-step_size) * (m / (v.sqrt() / bias_correction2_sqrt + adam_.epsilon));
  }
  void SyncMlp() { ParamsToMlp(params_.data(), &mlp_); }

  // Normalises raw rows [row0, row0 + n) into the buffers with the network's normalisation;
  // weights are multiplied by `weight_factor`.
  void FillRaw(const MlpOptimizer::Inputs& in, const MlpOptimizer::Targets& tg,
               const MlpOptimizer::Weights& wt, Eigen::Index row0, int n, double weight_factor) {
    for (int c = 0; c < kIn; ++c) {
      double* dst = x_row(c);
      const double mean = mlp_.input_mean[c];
      const double sd = mlp_.input_std[c];
      for (int r = 0; r < n; ++r) dst[r] = (in(row0 + r, c) - mean) / sd;
    }
    for (int k = 0; k < kOut; ++k) {
      double* dst = t_row(k);
      const double mean = mlp_.output_mean[k];
      const double sd = mlp_.output_std[k];
      for (int r = 0; r < n; ++r) dst[r] = (tg(row0 + r, k) - mean) / sd;
    }
    for (int r = 0; r < n; ++r) w_[r] = wt[row0 + r] * weight_factor;
  }

 private:
  BatchView Pad(int n) {
    const int np = RoundUp(n, kPad);
    for (int c = 0; c < kIn; ++c) std::fill(x_row(c) + n, x_row(c) + np, 0.0);
    for (int k = 0; k < kOut; ++k) std::fill(t_row(k) + n, t_row(k) + np, 0.0);
    std::fill(w_ + n, w_ + np, 0.0);
    return BatchView{x_, t_, w_, a1_, a2_, dz1_, dz2_, stride_, np, mlp_.act1, mlp_.act2};
  }

  Mlp mlp_;
  AdamOptions adam_;
  int max_batch_;
  int stride_;
  TrainerKernel kernel_;
  const KernelOps* ops_;
  long long steps_ = 0;
  std::vector<double> params_, m_, v_, grad_;
  std::vector<double> storage_;
  double* x_ = nullptr;
  double* t_ = nullptr;
  double* w_ = nullptr;
  double* a1_ = nullptr;
  double* a2_ = nullptr;
  double* dz1_ = nullptr;
  double* dz2_ = nullptr;
};

// ---------------------------------------------------------------------------------------------
// Helpers for TrainMlp

std::uint64_t Bounded(std::mt19937_64* rng, std::uint64_t n) {
  // Uniform in [0, n) without modulo bias: reject raw values below 2^64 mod n.
  const std::uint64_t threshold = (0 - n) % n;
  for (;;) {
    const std::uint64_t r = (*rng)();
    if (r >= threshold) return r % n;
  }
}

// A split stored sample-contiguous: feature c of sample i at x[c * n + i].
struct Split {
  int n = 0;
  std::vector<double> x, t, w;
};

Status InvalidArgument(const std::string& msg) {
  return Status::Error(StatusCode::kInvalidArgument, msg);
}

const char* NonFiniteName(double v) { return std::isnan(v) ? "nan" : "inf"; }

std::string Cell(const char* field, Eigen::Index row, int col) {
  return std::string(field) + "[" + std::to_string(row) + "][" + std::to_string(col) + "]";
}

// S summed over a split, in batches of the core's size (the core's params are used).
double SplitLossSum(const Split& sp, Core* core) {
  double sum = 0.0;
  const int b = core->max_batch();
  for (int i0 = 0; i0 < sp.n; i0 += b) {
    const int nb = std::min(b, sp.n - i0);
    for (int c = 0; c < kIn; ++c) {
      std::copy_n(sp.x.data() + c * sp.n + i0, nb, core->x_row(c));
    }
    for (int k = 0; k < kOut; ++k) {
      std::copy_n(sp.t.data() + k * sp.n + i0, nb, core->t_row(k));
    }
    std::copy_n(sp.w.data() + i0, nb, core->w_row());
    sum += core->LossOnly(nb);
  }
  return sum;
}

double SplitLoss(const Split& sp, Core* core) {
  if (sp.n == 0) return std::numeric_limits<double>::quiet_NaN();
  return SplitLossSum(sp, core) / (2.0 * sp.n);
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Public API

const char* TrainerKernelName(TrainerKernel kernel) noexcept {
  switch (kernel) {
    case TrainerKernel::kAuto:
      return "auto";
    case TrainerKernel::kPortable:
      return "portable";
    case TrainerKernel::kAvx2:
      return "avx2";
    case TrainerKernel::kAvx512:
      return "avx512";
  }
  return "unknown";
}

bool TrainerKernelAvailable(TrainerKernel kernel) noexcept {
  switch (kernel) {
    case TrainerKernel::kAuto:
    case TrainerKernel::kPortable:
      return true;
    case TrainerKernel::kAvx2:
      return CpuHasAvx2();
    case TrainerKernel::kAvx512:
      return CpuHasAvx512();
  }
  return false;
}

TrainerKernel ResolveTrainerKernel(TrainerKernel kernel) noexcept {
  if (kernel != TrainerKernel::kAuto) return kernel;
  if (CpuHasAvx512()) return TrainerKernel::kAvx512;
  if (CpuHasAvx2()) return TrainerKernel::kAvx2;
  return TrainerKernel::kPortable;
}

Status MlpTrainingData::Validate() const {
  const Eigen::Index n = inputs.rows();
  if (n < 1) return InvalidArgument("training data: no samples (inputs has 0 rows)");
  if (n > std::numeric_limits<int>::max() / 2) {
    return InvalidArgument("training data: too many samples (" + std::to_string(n) + ")");
  }
  if (targets.rows() != n) {
    return InvalidArgument("training data: shape mismatch: targets has " +
                           std::to_string(targets.rows()) + " rows, inputs " + std::to_string(n));
  }
  if (weights.size() != 0 && weights.size() != n) {
    return InvalidArgument("training data: shape mismatch: weights has " +
                           std::to_string(weights.size()) + " entries, inputs " +
                           std::to_string(n) + " rows");
  }
  if (!groups.empty() && static_cast<Eigen::Index>(groups.size()) != n) {
    return InvalidArgument("training data: shape mismatch: groups has " +
                           std::to_string(groups.size()) + " entries, inputs " + std::to_string(n) +
                           " rows");
  }
  for (Eigen::Index r = 0; r < n; ++r) {
    for (int c = 0; c < kIn; ++c) {
      if (!std::isfinite(inputs(r, c))) {
        return InvalidArgument("training data: " + Cell("inputs", r, c) + ": not finite (" +
                               NonFiniteName(inputs(r, c)) + ")");
      }
    }
    for (int k = 0; k < kOut; ++k) {
      if (!std::isfinite(targets(r, k))) {
        return InvalidArgument("training data: " + Cell("targets", r, k) + ": not finite (" +
                               NonFiniteName(targets(r, k)) + ")");
      }
    }
    if (weights.size() != 0) {
      const double w = weights[r];
      if (!std::isfinite(w)) {
        return InvalidArgument("training data: weights[" + std::to_string(r) + "]: not finite (" +
                               NonFiniteName(w) + ")");
      }
      if (w < 0.0) {
        return InvalidArgument("training data: weights[" + std::to_string(r) +
                               "]: " + std::to_string(w) + " < 0");
      }
    }
  }
  return Status::Ok();
}

bool AdamOptions::IsValid(std::string* why) const {
  auto fail = [why](const std::string& msg) {
    if (why != nullptr) *why = msg;
    return false;
  };
  if (!(std::isfinite(learning_rate) && learning_rate > 0.0)) {
    return fail("adam.learning_rate: must be finite and > 0");
  }
  if (!(beta1 >= 0.0 && beta1 < 1.0)) return fail("adam.beta1: must be in [0, 1)");
  if (!(beta2 >= 0.0 && beta2 < 1.0)) return fail("adam.beta2: must be in [0, 1)");
  if (!(std::isfinite(epsilon) && epsilon > 0.0)) {
    return fail("adam.epsilon: must be finite and > 0");
  }
  return true;
}

bool TrainerOptions::IsValid(std::string* why) const {
  auto fail = [why](const std::string& msg) {
    if (why != nullptr) *why = msg;
    return false;
  };
  if (activation != Activation::kTanh && activation != Activation::kRelu) {
    return fail("activation: must be tanh or relu");
  }
  if (batch_size < 1 || batch_size > (1 << 20)) {
    return fail("batch_size: " + std::to_string(batch_size) + " not in [1, 1048576]");
  }
  if (max_epochs < 1) return fail("max_epochs: " + std::to_string(max_epochs) + " < 1");
  if (patience < 0) return fail("patience: " + std::to_string(patience) + " < 0");
  if (!(min_relative_improvement >= 0.0 && min_relative_improvement < 1.0)) {
    return fail("min_relative_improvement: must be in [0, 1)");
  }
  if (!adam.IsValid(why)) return false;
  if (!(weight_average_decay >= 0.0 && weight_average_decay < 1.0)) {
    return fail("weight_average_decay: must be in [0, 1)");
  }
  if (!TrainerKernelAvailable(kernel)) {
    return fail(std::string("kernel: ") + TrainerKernelName(kernel) +
                " is not supported by this CPU or build");
  }
  return true;
}

Mlp XavierInitMlp(Activation activation, std::mt19937_64* rng) {
  Mlp m;
  m.act1 = activation;
  m.act2 = activation;
  auto fill = [rng](auto* w) {
    const double fan_in = static_cast<double>(w->cols());
    const double fan_out = static_cast<double>(w->rows());
    const double a = std::sqrt(6.0 / (fan_in + fan_out));
    for (Eigen::Index r = 0; r < w->rows(); ++r) {
      for (Eigen::Index c = 0; c < w->cols(); ++c) {
        const double u = static_cast<double>((*rng)() >> 11) * 0x1.0p-53;
        (*w)(r, c) = a * (2.0 * u - 1.0);
      }
    }
  };
  fill(&m.w1);
  fill(&m.w2);
  fill(&m.w3);
  return m;
}

// ---------------------------------------------------------------------------------------------
// MlpOptimizer

struct MlpOptimizer::Impl {
  Impl(const Mlp& start, const AdamOptions& adam, int max_batch, TrainerKernel kernel)
      : core(start, adam, max_batch, kernel) {
    std::string why;
    if (!start.IsValid(&why)) {
      init_error = InvalidArgument("MlpOptimizer: start network: " + why);
    } else if (!adam.IsValid(&why)) {
      init_error = InvalidArgument("MlpOptimizer: " + why);
    } else if (max_batch < 1) {
      init_error =
          InvalidArgument("MlpOptimizer: max_batch_size " + std::to_string(max_batch) + " < 1");
    }
  }

  Status Check(const Inputs& in, const Targets& tg, const Weights& wt, bool batch) const {
    if (!init_error.ok()) return init_error;
    const Eigen::Index n = in.rows();
    if (tg.rows() != n || wt.size() != n) {
      return InvalidArgument("MlpOptimizer: shape mismatch: inputs " + std::to_string(n) +
                             " rows, targets " + std::to_string(tg.rows()) + ", weights " +
                             std::to_string(wt.size()));
    }
    if (n < 1) return InvalidArgument("MlpOptimizer: empty batch");
    if (batch && n > core.max_batch()) {
      return InvalidArgument("MlpOptimizer: batch of " + std::to_string(n) +
                             " rows > max_batch_size " + std::to_string(core.max_batch()));
    }
    return Status::Ok();
  }

  Core core;
  Status init_error;
};

MlpOptimizer::MlpOptimizer(const Mlp& start, const AdamOptions& adam, int max_batch_size,
                           TrainerKernel kernel)
    : impl_(std::make_unique<Impl>(start, adam, max_batch_size, kernel)) {}
MlpOptimizer::~MlpOptimizer() = default;
MlpOptimizer::MlpOptimizer(MlpOptimizer&&) noexcept = default;
MlpOptimizer& MlpOptimizer::operator=(MlpOptimizer&&) noexcept = default;

Status MlpOptimizer::LossAndGradient(const Inputs& inputs, const Targets& targets,
                                     const Weights& weights, double* loss, MlpGradient* gradient) {
  XCV_RETURN_IF_ERROR(impl_->Check(inputs, targets, weights, true));
  const int n = static_cast<int>(inputs.rows());
  Core& core = impl_->core;
  core.FillRaw(inputs, targets, weights, 0, n, 1.0 / n);
  const double s = core.LossGrad(n);
  if (loss != nullptr) *loss = 0.5 * s;
  if (gradient != nullptr) ParamsToGradient(core.grad(), gradient);
  return Status::Ok();
}

Status MlpOptimizer::Step(const Inputs& inputs, const Targets& targets, const Weights& weights,
                          double* loss) {
  XCV_RETURN_IF_ERROR(impl_->Check(inputs, targets, weights, true));
  const int n = static_cast<int>(inputs.rows());
  Core& core = impl_->core;
  core.FillRaw(inputs, targets, weights, 0, n, 1.0 / n);
  const double s = core.LossGrad(n);
  core.AdamStep();
  core.SyncMlp();
  if (loss != nullptr) *loss = 0.5 * s;
  return Status::Ok();
}

Status MlpOptimizer::Loss(const Inputs& inputs, const Targets& targets, const Weights& weights,
                          double* loss) {
  XCV_RETURN_IF_ERROR(impl_->Check(inputs, targets, weights, false));
  Core& core = impl_->core;
  const Eigen::Index n = inputs.rows();
  double sum = 0.0;
  for (Eigen::Index i0 = 0; i0 < n; i0 += core.max_batch()) {
    const int nb = static_cast<int>(std::min<Eigen::Index>(core.max_batch(), n - i0));
    core.FillRaw(inputs, targets, weights, i0, nb, 1.0);
    sum += core.LossOnly(nb);
  }
  *loss = sum / (2.0 * static_cast<double>(n));
  return Status::Ok();
}

const Mlp& MlpOptimizer::mlp() const { return impl_->core.mlp(); }
long long MlpOptimizer::steps() const { return impl_->core.steps(); }
int MlpOptimizer::max_batch_size() const { return impl_->core.max_batch(); }
TrainerKernel MlpOptimizer::kernel() const { return impl_->core.kernel(); }

// ---------------------------------------------------------------------------------------------
// TrainMlp

Status TrainMlp(const MlpTrainingData& data, const TrainerOptions& options, TrainResult* result) {
  const Clock::time_point t_start = Clock::now();
  *result = TrainResult();
  std::string why;
  if (!options.IsValid(&why)) return InvalidArgument("trainer options: " + why);
  XCV_RETURN_IF_ERROR(data.Validate());

  // Split by group.
  const int n_all = static_cast<int>(data.inputs.rows());
  auto group_of = [&data](int i) {
    return data.groups.empty() ? 0 : data.groups[static_cast<std::size_t>(i)];
  };
  const std::set<int> held_out(options.validation_groups.begin(), options.validation_groups.end());
  std::set<int> train_groups, val_groups;
  std::vector<int> train_rows, val_rows;
  for (int i = 0; i < n_all; ++i) {
    const int g = group_of(i);
    if (held_out.count(g) != 0) {
      val_rows.push_back(i);
      val_groups.insert(g);
    } else {
      train_rows.push_back(i);
      train_groups.insert(g);
    }
  }
  for (int g : held_out) {
    if (val_groups.count(g) == 0) {
      return InvalidArgument("trainer: validation group " + std::to_string(g) +
                             " does not occur in the data");
    }
  }
  if (train_rows.empty()) {
    return InvalidArgument("trainer: empty training split (all " + std::to_string(n_all) +
                           " samples are in validation groups)");
  }
  auto weight_of = [&data](int i) { return data.weights.size() == 0 ? 1.0 : data.weights[i]; };
  double train_weight_sum = 0.0;
  for (int i : train_rows) train_weight_sum += weight_of(i);
  if (!(train_weight_sum > 0.0)) {
    return InvalidArgument("trainer: the training split's weights sum to 0");
  }

  // Normalisation from the training split.
  const int ntr = static_cast<int>(train_rows.size());
  // The initial weights, then the shuffles, come from one random stream.
  std::mt19937_64 rng(options.seed);
  Mlp net = XavierInitMlp(options.activation, &rng);
  {
    auto floor_std = [](double mean, double var) {
      const double sd = std::sqrt(std::max(var, 0.0));
      return sd < 1e-12 * std::max(1.0, std::abs(mean)) ? 1.0 : sd;
    };
    for (int c = 0; c < kIn; ++c) {
      double mean = 0.0;
      for (int i : train_rows) mean += data.inputs(i, c);
      mean /= ntr;
      double var = 0.0;
      for (int i : train_rows) var += (data.inputs(i, c) - mean) * (data.inputs(i, c) - mean);
      var /= ntr;
      net.input_mean[c] = mean;
      net.input_std[c] = floor_std(mean, var);
    }
    for (int k = 0; k < kOut; ++k) {
      double mean = 0.0;
      for (int i : train_rows) mean += weight_of(i) * data.targets(i, k);
      mean /= train_weight_sum;
      double var = 0.0;
      for (int i : train_rows) {
        var += weight_of(i) * (data.targets(i, k) - mean) * (data.targets(i, k) - mean);
      }
      var /= train_weight_sum;
      net.output_mean[k] = mean;
      net.output_std[k] = floor_std(mean, var);
    }
  }
  result->weight_scale = options.normalize_weights ? ntr / train_weight_sum : 1.0;

  auto make_split = [&](const std::vector<int>& rows, Split* sp) {
    sp->n = static_cast<int>(rows.size());
    const std::size_t n = rows.size();
    sp->x.resize(kIn * n);
    sp->t.resize(kOut * n);
    sp->w.resize(n);
    for (std::size_t r = 0; r < n; ++r) {
      const int i = rows[r];
      for (int c = 0; c < kIn; ++c) {
        sp->x[static_cast<std::size_t>(c) * n + r] =
            (data.inputs(i, c) - net.input_mean[c]) / net.input_std[c];
      }
      for (int k = 0; k < kOut; ++k) {
        sp->t[static_cast<std::size_t>(k) * n + r] =
            (data.targets(i, k) - net.output_mean[k]) / net.output_std[k];
      }
      sp->w[r] = weight_of(i) * result->weight_scale;
    }
  };
  Split train, val;
  make_split(train_rows, &train);
  make_split(val_rows, &val);

  Core core(net, options.adam, options.batch_size, options.kernel);
  result->kernel = core.kernel();
  result->train_samples = ntr;
  result->validation_samples = val.n;
  result->train_groups = static_cast<int>(train_groups.size());
  result->validation_groups = static_cast<int>(val_groups.size());
  result->initial_train_loss = SplitLoss(train, &core);
  result->initial_validation_loss = SplitLoss(val, &core);
  result->setup_seconds = Seconds(t_start, Clock::now());

  const bool has_val = val.n > 0;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  double best_monitored = std::numeric_limits<double>::infinity();
  std::vector<double> best_params = core.params();
  // The weight average (weight_average_decay > 0) and, while validation runs on it, the live
  // weights.
  const bool averaging = options.weight_average_decay > 0.0;
  const double decay = options.weight_average_decay;
  std::vector<double> average, live;
  std::vector<int> perm(static_cast<std::size_t>(ntr));
  const int b = options.batch_size;
  Status status = Status::Ok();
  result->history.reserve(static_cast<std::size_t>(std::min(options.max_epochs, 100000)));

  for (int epoch = 1; epoch <= options.max_epochs; ++epoch) {
    const Clock::time_point t0 = Clock::now();
    const std::clock_t c0 = std::clock();
    for (int i = 0; i < ntr; ++i) perm[static_cast<std::size_t>(i)] = i;
    for (int i = ntr - 1; i > 0; --i) {
      const auto j = static_cast<std::size_t>(Bounded(&rng, static_cast<std::uint64_t>(i) + 1));
      std::swap(perm[static_cast<std::size_t>(i)], perm[j]);
    }
    double loss_sum = 0.0;
    for (int i0 = 0; i0 < ntr; i0 += b) {
      const int nb = std::min(b, ntr - i0);
      const int* idx = perm.data() + i0;
      const std::size_t n = static_cast<std::size_t>(ntr);
      for (int c = 0; c < kIn; ++c) {
        double* dst = core.x_row(c);
        const double* src = train.x.data() + static_cast<std::size_t>(c) * n;
        for (int r = 0; r < nb; ++r) dst[r] = src[idx[r]];
      }
      for (int k = 0; k < kOut; ++k) {
        double* dst = core.t_row(k);
        const double* src = train.t.data() + static_cast<std::size_t>(k) * n;
        for (int r = 0; r < nb; ++r) dst[r] = src[idx[r]];
      }
      double* wdst = core.w_row();
      const double inv_nb = 1.0 / nb;
      for (int r = 0; r < nb; ++r) wdst[r] = train.w[static_cast<std::size_t>(idx[r])] * inv_nb;
      // batch loss = S / 2 (weights already divided by nb); weighted by nb in the epoch mean
      loss_sum += 0.5 * core.LossGrad(nb) * nb;
      core.AdamStep();
      if (averaging) {
        const std::vector<double>& w = core.params();
        if (core.steps() == 1) {
          average = w;
        } else {
          for (std::size_t q = 0; q < average.size(); ++q) {
            average[q] = decay * average[q] + (1.0 - decay) * w[q];
          }
        }
      }
    }
    if (averaging) {
      live = core.params();
      core.set_params(average);
    }
    EpochStats st;
    st.epoch = epoch;
    st.max_epochs = options.max_epochs;
    st.train_loss = loss_sum / ntr;
    st.validation_loss = has_val ? SplitLoss(val, &core) : nan;
    // Without validation the monitored loss is the epoch's train loss, or with averaging the
    // average's loss on the whole training split.
    const double monitored =
        has_val ? st.validation_loss : (averaging ? SplitLoss(train, &core) : st.train_loss);
    if (averaging) core.set_params(live);
    if (!std::isfinite(st.train_loss) || (has_val && !std::isfinite(st.validation_loss))) {
      status =
          InvalidArgument("trainer: diverged at epoch " + std::to_string(epoch) + " (train loss " +
                          std::to_string(st.train_loss) + ", validation loss " +
                          std::to_string(st.validation_loss) + "); try a smaller learning rate");
    } else if (monitored < best_monitored * (1.0 - options.min_relative_improvement)) {
      st.improved = true;
      best_monitored = monitored;
      best_params = averaging ? average : core.params();
      result->best_epoch = epoch;
    }
    const Clock::time_point t1 = Clock::now();
    st.epoch_seconds = Seconds(t0, t1);
    st.epoch_cpu_seconds = static_cast<double>(std::clock() - c0) / CLOCKS_PER_SEC;
    st.elapsed_seconds = Seconds(t_start, t1);
    result->history.push_back(st);
    result->epochs = epoch;
    result->train_seconds += st.epoch_seconds;
    result->final_train_loss = st.train_loss;
    result->final_validation_loss = st.validation_loss;
    if (options.progress) options.progress(st);
    if (!status.ok()) break;
    if (options.patience > 0 && epoch - result->best_epoch >= options.patience &&
        epoch < options.max_epochs) {
      result->stopped_early = true;
      break;
    }
  }

  result->steps = core.steps();
  result->mean_epoch_seconds = result->epochs > 0 ? result->train_seconds / result->epochs : 0;
  core.set_params(best_params);
  ParamsToMlp(best_params.data(), &net);
  result->mlp = net;
  if (result->best_epoch > 0) {
    result->best_train_loss = SplitLoss(train, &core);
    result->best_validation_loss = SplitLoss(val, &core);
  } else {
    result->best_train_loss = result->initial_train_loss;
    result->best_validation_loss = result->initial_validation_loss;
  }
  return status;
}

}  // namespace xcv::offline
