#include "xcv/offline/identify.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <memory>
#include <numeric>
#include <string>
#include <system_error>
#include <utility>
#include <vector>

#include <Eigen/Dense>
#include <ceres/ceres.h>

#include "xcv/kinematics.h"
#include "xcv/momentum_observer.h"
#include "xcv/offline/model_draft.h"
#include "xcv/offline/tool_checks.h"
#include "xcv/sha256.h"
#include "xcv/types.h"

#include "text_util.h"

#ifndef XCV_VERSION
#define XCV_VERSION "unknown"
#endif

namespace xcv::offline {
namespace {

constexpr int kP = kNumDynamicsParams;
constexpr int kRaw = 18;
constexpr const char* kReportFormat = "xcv-identify-report";
constexpr int kReportVersion = 1;

bool Finite(double v) { return std::isfinite(v); }

std::string JoinNames(const std::vector<std::string>& v) {
  std::string s;
  for (std::size_t i = 0; i < v.size(); ++i) s += (i ? ", " : "") + v[i];
  return s;
}

std::size_t Uz(int i) { return static_cast<std::size_t>(i); }

// --- linear algebra of the stacked problem
// ---------------------------------------------------------

using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, kP, Eigen::RowMajor>;

// Solution of min |W (A p - b)| with columns scaled to unit norm: p = S x.
struct WeightedSolve {
  DynamicsVector scale;             // S (diagonal)
  DynamicsVector x;                 // scaled solution
  DynamicsVector p;                 // S x
  DynamicsVector sv;                // singular values of W A S, descending
  Eigen::Matrix<double, kP, kP> v;  // right singular vectors (columns, same order)
  double condition = 0.0;
};

// Rows of `a` are sample-major (sample k: rows 3k, 3k+1, 3k+2 for the three joints).
WeightedSolve SolveWeighted(const RowMatrix& a, const Eigen::VectorXd& b, const Vec3& w,
                            RowMatrix* as, Eigen::VectorXd* bs) {
  const Eigen::Index m = a.rows();
  *as = a;
  *bs = b;
  for (Eigen::Index r = 0; r < m; ++r) {
    const double wr = w(static_cast<Eigen::Index>(r % 3));
    as->row(r) *= wr;
    (*bs)(r) *= wr;
  }
  WeightedSolve s;
  const DynamicsVector norms = as->colwise().norm().transpose();
  const double max_norm = norms.maxCoeff();
  for (int j = 0; j < kP; ++j) {
    const double n = norms(j) > 1e-12 * max_norm && norms(j) > 0.0 ? norms(j) : 1.0;
    s.scale(j) = 1.0 / n;
  }
  for (Eigen::Index r = 0; r < m; ++r) as->row(r) = as->row(r).cwiseProduct(s.scale.transpose());
  const Eigen::MatrixXd dense = *as;
  const Eigen::HouseholderQR<Eigen::MatrixXd> qr(dense);
  // Dynamic sizes on purpose: GCC 12 reports false maybe-uninitialized warnings for the
  // fixed-size 15x15 JacobiSVD.
  const Eigen::MatrixXd r = qr.matrixQR().topRows(kP).triangularView<Eigen::Upper>();
  const Eigen::VectorXd qtb = qr.householderQ().transpose() * (*bs);
  const Eigen::JacobiSVD<Eigen::MatrixXd> svd(r, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::VectorXd sv = svd.singularValues();
  const Eigen::MatrixXd vm = svd.matrixV();
  s.sv = sv;
  s.v = vm;
  s.condition = s.sv(kP - 1) > 0.0 ? s.sv(0) / s.sv(kP - 1) : INFINITY;
  // Truncated pseudo-inverse (only matters when the caller then rejects the problem).
  const Eigen::MatrixXd um = svd.matrixU();
  DynamicsVector uq = um.transpose() * qtb.head<kP>();
  for (int j = 0; j < kP; ++j) uq(j) = s.sv(j) > 1e-14 * s.sv(0) ? uq(j) / s.sv(j) : 0.0;
  s.x = s.v * uq;
  s.p = s.scale.cwiseProduct(s.x);
  return s;
}

// "bucket.fv, bucket.fc" for the weak directions of `s`; empty if the condition is acceptable.
std::string WeakParameters(const WeightedSolve& s, double max_condition) {
  std::string out;
  for (int i = 0; i < kP; ++i) {
    if (!(s.sv(i) * max_condition < s.sv(0))) continue;
    std::vector<std::pair<double, int>> comp;
    for (int j = 0; j < kP; ++j) comp.emplace_back(std::abs(s.v(j, i)), j);
    std::sort(comp.begin(), comp.end(), [](const auto& x, const auto& y) {
      return x.first > y.first || (x.first == y.first && x.second < y.second);
    });
    std::string names;
    for (const auto& [c, j] : comp) {
      if (c < 0.25 && !names.empty()) break;
      names += (names.empty() ? "" : " + ") + Format("%.2f %s", c, kDynamicsParamNames[Uz(j)]);
    }
    out += Format("%s[singular value %.3g of %.3g: %s]", out.empty() ? "" : "; ", s.sv(i), s.sv(0),
                  names.c_str());
  }
  return out;
}

// Integrated autocorrelation time 1 + 2 sum rho_k of one residual series (initial positive
// sequence, at most 1000 lags).
double AutocorrelationTime(const std::vector<double>& r) {
  const std::size_t n = r.size();
  if (n < 10) return 1.0;
  const double mean = std::accumulate(r.begin(), r.end(), 0.0) / static_cast<double>(n);
  double c0 = 0.0;
  for (double v : r) c0 += (v - mean) * (v - mean);
  if (!(c0 > 0.0)) return 1.0;
  double tau = 1.0;
  const std::size_t max_lag = std::min<std::size_t>(1000, n / 4);
  for (std::size_t k = 1; k < max_lag; ++k) {
    double ck = 0.0;
    for (std::size_t i = 0; i + k < n; ++i) ck += (r[i] - mean) * (r[i + k] - mean);
    const double rho = ck / c0;
    if (rho <= 0.0) break;
    tau += 2.0 * rho;
  }
  return tau;
}

// Ceres: one weighted, column-scaled row of the regressor as a residual block (so the robust loss
// acts on each joint-sample residual on its own).
class RowCost final : public ceres::SizedCostFunction<1, kP> {
 public:
  RowCost(const double* row, double rhs) : row_(row), rhs_(rhs) {}
  bool Evaluate(double const* const* x, double* residuals, double** jacobians) const override {
    double r = -rhs_;
    for (int j = 0; j < kP; ++j) r += row_[j] * x[0][j];
    residuals[0] = r;
    if (jacobians != nullptr && jacobians[0] != nullptr) {
      for (int j = 0; j < kP; ++j) jacobians[0][j] = row_[j];
    }
    return true;
  }

 private:
  const double* row_;
  double rhs_;
};

// Ceres, physically consistent: the same row, as a function of the raw parameters
// q = (m, cx, cy, I about the COM) for boom, arm, bucket, then Coulomb and viscous friction
// (kRaw = 18), mapped to the base parameters as BaseParametersFromRaw does. `row` is weighted
// but not column-scaled.
class RawRowCost final : public ceres::SizedCostFunction<1, kRaw> {
 public:
  RawRowCost(const double* row, double rhs, double l1, double l2)
      : row_(row), rhs_(rhs), l1_(l1), l2_(l2) {}
  bool Evaluate(double const* const* x, double* residuals, double** jacobians) const override {
    const double* q = x[0];
    const double m1 = q[0], x1 = q[1], y1 = q[2], i1 = q[3];
    const double m2 = q[4], x2 = q[5], y2 = q[6], i2 = q[7];
    const double m3 = q[8], x3 = q[9], y3 = q[10], i3 = q[11];
    const double l1 = l1_, l2 = l2_, m23 = m2 + m3;
    const double* y = row_;
    double r = -rhs_;
    r += y[kBoomMx] * (m1 * x1 + m23 * l1) + y[kBoomMy] * (m1 * y1) +
         y[kBoomJ] * (i1 + m1 * (x1 * x1 + y1 * y1) + m23 * l1 * l1);
    r += y[kArmMx] * (m2 * x2 + m3 * l2) + y[kArmMy] * (m2 * y2) +
         y[kArmJ] * (i2 + m2 * (x2 * x2 + y2 * y2) + m3 * l2 * l2);
    r += y[kBucketMx] * (m3 * x3) + y[kBucketMy] * (m3 * y3) +
         y[kBucketJ] * (i3 + m3 * (x3 * x3 + y3 * y3));
    for (int k = 0; k < 6; ++k) r += y[kBoomFc + k] * q[12 + k];
    residuals[0] = r;
    if (jacobians != nullptr && jacobians[0] != nullptr) {
      double* g = jacobians[0];
      g[0] = y[kBoomMx] * x1 + y[kBoomMy] * y1 + y[kBoomJ] * (x1 * x1 + y1 * y1);
      g[1] = y[kBoomMx] * m1 + y[kBoomJ] * 2.0 * m1 * x1;
      g[2] = y[kBoomMy] * m1 + y[kBoomJ] * 2.0 * m1 * y1;
      g[3] = y[kBoomJ];
      const double boom_d = y[kBoomMx] * l1 + y[kBoomJ] * l1 * l1;  // d / d(m2 + m3)
      g[4] = boom_d + y[kArmMx] * x2 + y[kArmMy] * y2 + y[kArmJ] * (x2 * x2 + y2 * y2);
      g[5] = y[kArmMx] * m2 + y[kArmJ] * 2.0 * m2 * x2;
      g[6] = y[kArmMy] * m2 + y[kArmJ] * 2.0 * m2 * y2;
      g[7] = y[kArmJ];
      g[8] = boom_d + y[kArmMx] * l2 + y[kArmJ] * l2 * l2 + y[kBucketMx] * x3 + y[kBucketMy] * y3 +
             y[kBucketJ] * (x3 * x3 + y3 * y3);
      g[9] = y[kBucketMx] * m3 + y[kBucketJ] * 2.0 * m3 * x3;
      g[10] = y[kBucketMy] * m3 + y[kBucketJ] * 2.0 * m3 * y3;
      g[11] = y[kBucketJ];
      for (int k = 0; k < 6; ++k) g[12 + k] = y[kBoomFc + k];
    }
    return true;
  }

 private:
  const double* row_;
  double rhs_, l1_, l2_;
};

Json VecJson(const Vec3& v) { return Json::array({v(0), v(1), v(2)}); }

Json ErrorsJson(const TorqueErrors& e) {
  Json j = Json::object();
  j["samples"] = e.samples;
  j["joints"] = Json::array({"boom", "arm", "bucket"});
  j["rmse"] = VecJson(e.rmse);
  j["range"] = VecJson(e.range);
  j["percent_of_range"] = VecJson(e.percent);
  j["max_abs"] = VecJson(e.max_abs);
  return j;
}

}  // namespace

// --- options
// ----------------------------------------------------------------------------------------

const char* RobustLossName(RobustLoss loss) noexcept {
  switch (loss) {
    case RobustLoss::kNone:
      return "none";
    case RobustLoss::kHuber:
      return "huber";
    case RobustLoss::kCauchy:
      return "cauchy";
  }
  return "unknown";
}

bool ParseRobustLoss(const std::string& name, RobustLoss* out) noexcept {
  for (RobustLoss l : {RobustLoss::kNone, RobustLoss::kHuber, RobustLoss::kCauchy}) {
    if (name == RobustLossName(l)) {
      *out = l;
      return true;
    }
  }
  return false;
}

bool IdentifyOptions::IsValid(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why != nullptr) *why = m;
    return false;
  };
  if (!Finite(sample_rate) || sample_rate <= 0.0 || sample_rate > kMaxResampleRate) {
    return fail(Format("sample_rate: %g Hz must be in (0, %g] Hz", sample_rate, kMaxResampleRate));
  }
  if (!Finite(cutoff) || cutoff < kMinFilterCutoff || cutoff >= 0.5 * sample_rate) {
    return fail(Format("cutoff: %g Hz must be in [%g, sample_rate / 2 = %g Hz)", cutoff,
                       kMinFilterCutoff, 0.5 * sample_rate));
  }
  if (!Finite(trim) || trim < 0.0) return fail("trim: must be >= 0");
  if (!Finite(max_gap) || max_gap <= 0.0) return fail("max_gap: must be > 0");
  if (holdout < 0) return fail("holdout: must be >= 0");
  if (!Finite(saturation_margin) || saturation_margin < 0.0 || saturation_margin >= 1.0) {
    return fail("saturation_margin: must be in [0, 1)");
  }
  if (!Finite(saturation_guard) || saturation_guard < 0.0) {
    return fail("saturation_guard: must be >= 0");
  }
  if (!Finite(max_saturated_fraction) || max_saturated_fraction < 0.0 ||
      max_saturated_fraction > 1.0) {
    return fail("max_saturated_fraction: must be in [0, 1]");
  }
  if (!Finite(max_condition) || max_condition <= 1.0 || max_condition > kMaxConditionBound) {
    return fail(
        "max_condition: must be in (1, 1e8] (the refinement's normal equations square "
        "it: beyond 1e8 they keep no digit)");
  }
  if (!Finite(loss_scale) || loss_scale <= 0.0 || loss_scale > kMaxLossScale) {
    return fail(
        "loss_scale: must be in (0, 1000] robust sigmas (beyond, the loss is least "
        "squares: --loss none)");
  }
  if (max_iterations < 1) return fail("max_iterations: must be >= 1");
  if (!Finite(coulomb_velocity) || coulomb_velocity < 0.0) {
    return fail("coulomb_velocity: must be >= 0");
  }
  if (!Finite(min_inertia) || min_inertia <= 0.0) return fail("min_inertia: must be > 0");
  if (!Finite(min_mass) || min_mass <= 0.0) return fail("min_mass: must be > 0");
  return true;
}

// --- signal processing
// ----------------------------------------------------------------------------

Biquad ButterworthLowPass(double cutoff, double sample_rate) noexcept {
  const double k = std::tan(kPi * cutoff / sample_rate);
  const double k2 = k * k;
  const double norm = 1.0 / (1.0 + std::sqrt(2.0) * k + k2);
  Biquad f;
  f.b0 = k2 * norm;
  f.b1 = 2.0 * f.b0;
  f.b2 = f.b0;
  f.a1 = 2.0 * (k2 - 1.0) * norm;
  f.a2 = (1.0 - std::sqrt(2.0) * k + k2) * norm;
  return f;
}

namespace {

// Direct form II transposed, started in the steady state of input x[0].
void FilterForward(const Biquad& f, std::vector<double>* x) {
  if (x->empty()) return;
  const double c = (*x)[0];
  double z2 = (f.b2 - f.a2) * c;
  double z1 = (f.b1 - f.a1) * c + z2;
  for (double& v : *x) {
    const double in = v;
    const double out = f.b0 * in + z1;
    z1 = f.b1 * in - f.a1 * out + z2;
    z2 = f.b2 * in - f.a2 * out;
    v = out;
  }
}

}  // namespace

void FiltFilt(const Biquad& filter, int pad, Eigen::Ref<Eigen::VectorXd> x) {
  const auto n = static_cast<std::size_t>(x.size());
  if (n < 2) return;
  const std::size_t np = std::min(static_cast<std::size_t>(std::max(pad, 0)), n - 1);
  std::vector<double> ext(n + 2 * np);
  const double x0 = x(0), xn = x(static_cast<Eigen::Index>(n - 1));
  for (std::size_t k = 0; k < np; ++k) {
    ext[np - 1 - k] = 2.0 * x0 - x(static_cast<Eigen::Index>(k + 1));
    ext[np + n + k] = 2.0 * xn - x(static_cast<Eigen::Index>(n - 2 - k));
  }
  for (std::size_t i = 0; i < n; ++i) ext[np + i] = x(static_cast<Eigen::Index>(i));
  FilterForward(filter, &ext);
  std::reverse(ext.begin(), ext.end());
  FilterForward(filter, &ext);
  std::reverse(ext.begin(), ext.end());
  for (std::size_t i = 0; i < n; ++i) x(static_cast<Eigen::Index>(i)) = ext[np + i];
}

Status UniformGrid(double t0, double t1, double rate, std::vector<double>* grid) {
  const double dt = 1.0 / rate;
  const double span = std::floor((t1 - t0) / dt + 1e-9);
  if (!(span >= 0.0 && span < kMaxResampledSamples)) {
    return Invalid(Format("time: %.6g s spans more than %.0f samples at %g Hz (or is negative)",
                          t1 - t0, kMaxResampledSamples, rate));
  }
  const auto m = static_cast<std::size_t>(span) + 1;
  grid->resize(m);
  for (std::size_t k = 0; k < m; ++k) (*grid)[k] = t0 + static_cast<double>(k) * dt;
  return Status::Ok();
}

void InterpolateLinear(const std::vector<double>& t, const Eigen::Ref<const Eigen::VectorXd>& x,
                       const std::vector<double>& tq, Eigen::Ref<Eigen::VectorXd> out) {
  const std::size_t n = t.size();
  std::size_t i = 0;
  for (std::size_t q = 0; q < tq.size(); ++q) {
    const double tt = tq[q];
    const auto oq = static_cast<Eigen::Index>(q);
    if (n == 0) {
      out(oq) = 0.0;
      continue;
    }
    if (tt <= t.front()) {
      out(oq) = x(0);
      continue;
    }
    if (tt >= t.back()) {
      out(oq) = x(static_cast<Eigen::Index>(n - 1));
      continue;
    }
    if (tt < t[i]) i = 0;  // queries need not be sorted (they are in practice)
    while (i + 2 < n && t[i + 1] <= tt) ++i;
    const double u = (tt - t[i]) / (t[i + 1] - t[i]);
    const auto ii = static_cast<Eigen::Index>(i);
    out(oq) = (1.0 - u) * x(ii) + u * x(ii + 1);
  }
}

// --- loading
// -----------------------------------------------------------------------------------------

Status LoadIdentifyData(const std::vector<std::string>& inputs, const MachineConfig& machine,
                        IdentifyData* out) {
  namespace fs = std::filesystem;
  std::vector<std::string> files;
  XCV_RETURN_IF_ERROR(ExpandLogInputs(inputs, &files));
  IdentifyData data;
  std::string listing;
  std::vector<std::string> summary;
  DistinctLogs distinct;
  for (const std::string& path : files) {
    IdentifyInputFile f;
    f.path = path;
    LogFileImage log_file;
    XCV_RETURN_IF_ERROR(InspectLogFile(path, machine, &log_file));
    XCV_RETURN_IF_ERROR(distinct.Add(log_file));
    f.sha256 = log_file.sha256;
    f.machine_config_recorded = log_file.machine_config_recorded;
    listing += f.sha256 + "  " + fs::path(path).filename().string() + "\n";
    const std::vector<LogCycleInfo>& infos = log_file.cycles;
    f.cycles = static_cast<int>(infos.size());
    int digs = 0;
    for (const LogCycleInfo& info : infos) {
      if (info.kind != "excitation") {
        ++digs;
        continue;
      }
      NamedCycle nc;
      nc.name = fs::path(path).filename().string() + ":" + info.id;
      XCV_RETURN_IF_ERROR(ReadLogCycle(log_file, info.id, machine, &nc.cycle));
      data.cycles.push_back(std::move(nc));
      ++f.excitation_cycles;
    }
    summary.push_back(Format("%s: %d excitation, %d dig", path.c_str(), f.excitation_cycles, digs));
    data.files.push_back(std::move(f));
  }
  if (data.cycles.empty()) {
    return Status::Error(StatusCode::kNotFound,
                         "no excitation cycles (kind \"excitation\") in the logs given (" +
                             JoinNames(summary) +
                             "): identification needs free-motion excitation cycles (xcv-sim "
                             "excitation, or the machine's identification routine)");
  }
  data.digest = Sha256Hex(listing);
  *out = std::move(data);
  return Status::Ok();
}

// --- preprocessing
// -------------------------------------------------------------------------------------

Status PrepareCycle(const MachineConfig& machine, const NamedCycle& named,
                    const IdentifyOptions& options, PreparedCycle* out) {
  const LogCycle& c = named.cycle;
  const std::string where = "cycle " + named.name;
  const std::size_t n = c.size();
  if (n < 3) return Invalid(where + ": " + std::to_string(n) + " samples, need at least 3");
  const auto ni = static_cast<Eigen::Index>(n);
  if (c.joint_angle.rows() != ni || c.cylinder_pressure.rows() != ni) {
    return Invalid(where + ": joint_angle / cylinder_pressure rows differ from the time stamps");
  }
  for (std::size_t i = 0; i + 1 < n; ++i) {
    const double gap = c.time[i + 1] - c.time[i];
    if (!(gap > 0.0)) return Invalid(where + Format(": time[%zu]: not increasing", i + 1));
    if (gap > options.max_gap) {
      return Invalid(where + Format(": time: gap of %.3f s between samples %zu and %zu (t = %.3f "
                                    "s) exceeds max_gap %.3f s; resampling would invent data",
                                    gap, i, i + 1, c.time[i], options.max_gap));
    }
  }
  const Kinematics kin(machine);
  PreparedCycle p;
  p.name = named.name;
  p.raw_samples = static_cast<int>(n);

  // Raw: unwrapped angles, measured torque, saturation flags.
  Eigen::MatrixX3d theta_raw = c.joint_angle;
  for (int j = 0; j < 3; ++j) {
    double offset = 0.0;
    for (Eigen::Index i = 1; i < ni; ++i) {
      const double d = c.joint_angle(i, j) - c.joint_angle(i - 1, j);
      offset -= 2.0 * kPi * std::round(d / (2.0 * kPi));
      theta_raw(i, j) = c.joint_angle(i, j) + offset;
    }
  }
  Eigen::MatrixX3d tau_raw(ni, 3);
  const double sat = machine.hydraulics.main_relief_pressure * (1.0 - options.saturation_margin);
  std::vector<double> saturated_times;
  for (Eigen::Index i = 0; i < ni; ++i) {
    std::array<double, 6> pr{};
    bool s = false;
    for (int k = 0; k < 6; ++k) {
      pr[Uz(k)] = c.cylinder_pressure(i, k);
      if (pr[Uz(k)] >= sat) {
        s = true;
        ++p.saturated_channel[Uz(k)];
      }
    }
    if (s) saturated_times.push_back(c.time[static_cast<std::size_t>(i)]);
    const Vec3 f = CylinderForcesFromPressures(machine, pr);
    const Vec3 th = theta_raw.row(i).transpose();
    tau_raw.row(i) = kin.JointTorquesFromCylinderForces(th, f).transpose();
  }
  p.saturated_raw = static_cast<int>(saturated_times.size());
  const bool truth = c.truth.joint_torque.rows() == ni;

  // Uniform grid.
  p.dt = 1.0 / options.sample_rate;
  p.t0 = c.time.front();
  std::vector<double> tg;
  if (const Status st = UniformGrid(p.t0, c.time.back(), options.sample_rate, &tg); !st.ok()) {
    return Invalid(where + ": " + st.message());
  }
  const std::size_t m = tg.size();
  const auto mi = static_cast<Eigen::Index>(m);
  if (m < 5) return Invalid(where + ": shorter than 5 grid samples");
  p.theta.resize(mi, 3);
  p.tau.resize(mi, 3);
  p.tau_raw.resize(mi, 3);
  if (truth) p.tau_truth.resize(mi, 3);
  const Biquad filter = ButterworthLowPass(options.cutoff, options.sample_rate);
  const int pad = static_cast<int>(std::ceil(3.0 * options.sample_rate / options.cutoff));
  Eigen::VectorXd col(mi);
  for (int j = 0; j < 3; ++j) {
    InterpolateLinear(c.time, theta_raw.col(j), tg, col);
    FiltFilt(filter, pad, col);
    p.theta.col(j) = col;
    InterpolateLinear(c.time, tau_raw.col(j), tg, col);
    p.tau_raw.col(j) = col;
    FiltFilt(filter, pad, col);
    p.tau.col(j) = col;
    if (truth) {
      const Eigen::VectorXd tj = c.truth.joint_torque.col(j);
      InterpolateLinear(c.time, tj, tg, col);
      FiltFilt(filter, pad, col);
      p.tau_truth.col(j) = col;
    }
  }
  // Rates: filtered gyro rates, or central differences of the filtered angles; accelerations:
  // central differences of the rates (for the angle route: the second difference).
  p.theta_d.setZero(mi, 3);
  p.theta_dd.setZero(mi, 3);
  p.measured_rates = options.use_measured_rates && c.joint_velocity.rows() == ni;
  if (p.measured_rates) {
    for (int j = 0; j < 3; ++j) {
      const Eigen::VectorXd wj = c.joint_velocity.col(j);
      InterpolateLinear(c.time, wj, tg, col);
      FiltFilt(filter, pad, col);
      p.theta_d.col(j) = col;
    }
    for (Eigen::Index k = 1; k + 1 < mi; ++k) {
      p.theta_dd.row(k) = (p.theta_d.row(k + 1) - p.theta_d.row(k - 1)) / (2.0 * p.dt);
    }
  } else {
    for (Eigen::Index k = 1; k + 1 < mi; ++k) {
      p.theta_d.row(k) = (p.theta.row(k + 1) - p.theta.row(k - 1)) / (2.0 * p.dt);
      p.theta_dd.row(k) =
          (p.theta.row(k + 1) - 2.0 * p.theta.row(k) + p.theta.row(k - 1)) / (p.dt * p.dt);
    }
  }
  // Friction signals from the unfiltered rates, then filtered like the torque.
  {
    Eigen::MatrixX3d w_unf(mi, 3);
    if (p.measured_rates) {
      for (int j = 0; j < 3; ++j) {
        const Eigen::VectorXd wj = c.joint_velocity.col(j);
        InterpolateLinear(c.time, wj, tg, col);
        w_unf.col(j) = col;
      }
    } else {
      w_unf = p.theta_d;
      w_unf.row(0) = p.theta_d.row(1);
      w_unf.row(mi - 1) = p.theta_d.row(mi - 2);
    }
    p.friction.resize(mi, 6);
    const double eps = options.coulomb_velocity;
    for (Eigen::Index k = 0; k < mi; ++k) {
      const Vec3 rel(w_unf(k, 0), w_unf(k, 1) - w_unf(k, 0), w_unf(k, 2) - w_unf(k, 1));
      for (int j = 0; j < 3; ++j) {
        p.friction(k, j) = eps > 0.0 ? std::tanh(rel(j) / eps)
                                     : (rel(j) > 0.0   ? 1.0
                                        : rel(j) < 0.0 ? -1.0
                                                       : 0.0);
        p.friction(k, 3 + j) = rel(j);
      }
    }
    for (int j = 0; j < 6; ++j) {
      col = p.friction.col(j);
      FiltFilt(filter, pad, col);
      p.friction.col(j) = col;
    }
  }
  p.theta_d.row(0) = p.theta_d.row(1);
  p.theta_d.row(mi - 1) = p.theta_d.row(mi - 2);
  p.theta_dd.row(0) = p.theta_dd.row(1);
  p.theta_dd.row(mi - 1) = p.theta_dd.row(mi - 2);

  // Samples used: inside the trim, away from saturation.
  p.use.assign(m, 0);
  const double t_end = c.time.back();
  for (std::size_t k = 1; k + 1 < m; ++k) {
    p.use[k] = tg[k] - p.t0 >= options.trim - 1e-9 && t_end - tg[k] >= options.trim - 1e-9;
  }
  std::vector<char> sat_grid(m, 0);
  for (double ts : saturated_times) {
    const double lo = (ts - options.saturation_guard - p.t0) / p.dt;
    const double hi = (ts + options.saturation_guard - p.t0) / p.dt;
    const auto k0 = static_cast<long long>(std::max(0.0, std::ceil(lo - 1e-9)));
    const auto k1 =
        static_cast<long long>(std::min(static_cast<double>(m - 1), std::floor(hi + 1e-9)));
    for (long long k = k0; k <= k1; ++k) sat_grid[static_cast<std::size_t>(k)] = 1;
  }
  for (std::size_t k = 0; k < m; ++k) {
    if (p.use[k] && sat_grid[k]) {
      p.use[k] = 0;
      ++p.excluded_saturated;
    }
    p.used += p.use[k];
  }
  if (p.used == 0 && p.excluded_saturated == 0) {
    return Invalid(where + Format(": no samples left after trimming %.2f s at each end (the "
                                  "cycle is %.2f s long)",
                                  options.trim, t_end - p.t0));
  }
  *out = std::move(p);
  return Status::Ok();
}

// --- evaluation
// ------------------------------------------------------------------------------------------

DynamicsRegressor CycleRegressor(const Dynamics& dynamics, const PreparedCycle& c,
                                 Eigen::Index k) noexcept {
  const Vec3 th = c.theta.row(k).transpose(), w = c.theta_d.row(k).transpose(),
             a = c.theta_dd.row(k).transpose();
  DynamicsRegressor y = dynamics.Regressor(th, w, a);
  // tau_mu = T^T (Fc s + Fv rel_d), T^T = [1 -1 0; 0 1 -1; 0 0 1]: joint k's friction acts
  // +1 on absolute row k and -1 on row k - 1.
  y.rightCols<6>().setZero();
  for (int j = 0; j < 3; ++j) {
    for (int kind = 0; kind < 2; ++kind) {
      const double v = c.friction(k, 3 * kind + j);
      const int column = kBoomFc + 3 * kind + j;
      y(j, column) = v;
      if (j > 0) y(j - 1, column) = -v;
    }
  }
  return y;
}

TorqueErrors EvaluateTorque(const DynamicsParams& params, const std::vector<PreparedCycle>& cycles,
                            int reference) {
  const Dynamics dyn(params);
  const DynamicsVector pv = params.vector();
  TorqueErrors e;
  Vec3 sum2 = Vec3::Zero();
  Vec3 lo = Vec3::Constant(INFINITY), hi = Vec3::Constant(-INFINITY);
  for (const PreparedCycle& c : cycles) {
    const Eigen::MatrixX3d* ref = reference == 0   ? &c.tau
                                  : reference == 1 ? &c.tau_raw
                                                   : &c.tau_truth;
    if (ref->rows() != c.theta.rows()) continue;
    for (Eigen::Index k = 0; k < c.theta.rows(); ++k) {
      if (!c.use[static_cast<std::size_t>(k)]) continue;
      const Vec3 r = ref->row(k).transpose();
      const Vec3 d = CycleRegressor(dyn, c, k) * pv - r;
      sum2 += d.cwiseAbs2();
      e.max_abs = e.max_abs.cwiseMax(d.cwiseAbs());
      lo = lo.cwiseMin(r);
      hi = hi.cwiseMax(r);
      ++e.samples;
    }
  }
  if (e.samples == 0) return e;
  e.rmse = (sum2 / static_cast<double>(e.samples)).cwiseSqrt();
  e.range = hi - lo;
  for (int j = 0; j < 3; ++j)
    e.percent(j) = e.range(j) > 0.0 ? 100.0 * e.rmse(j) / e.range(j) : 0.0;
  return e;
}

// --- identification
// --------------------------------------------------------------------------------------

Status IdentifyDynamics(const MachineConfig& machine, const std::vector<NamedCycle>& all_cycles,
                        const IdentifyOptions& options, const IdentifyProvenance& provenance,
                        IdentifyResult* out) {
  const double t_start = Seconds();
  std::string why;
  if (!options.IsValid(&why)) return Invalid("identify options: " + why);
  std::vector<const NamedCycle*> cycles;
  int other = 0;
  for (const NamedCycle& c : all_cycles) {
    if (c.cycle.kind == "excitation") {
      cycles.push_back(&c);
    } else {
      ++other;
    }
  }
  if (cycles.empty()) {
    return Status::Error(StatusCode::kNotFound,
                         Format("no excitation cycles among the %zu cycles given (%d of another "
                                "kind): identification needs free-motion excitation cycles",
                                all_cycles.size(), other));
  }
  const int n_cycles = static_cast<int>(cycles.size());
  if (options.holdout >= n_cycles) {
    return Invalid(
        Format("holdout %d leaves no excitation cycle to fit (%d given); hold out "
               "fewer cycles (holdout 0 evaluates on the training data only)",
               options.holdout, n_cycles));
  }
  const int n_train = n_cycles - options.holdout;
  IdentifyResult res;
  res.options = options;

  // 1-2: preprocessing.
  std::vector<PreparedCycle> prepared(Uz(n_cycles));
  for (int i = 0; i < n_cycles; ++i) {
    XCV_RETURN_IF_ERROR(PrepareCycle(machine, *cycles[Uz(i)], options, &prepared[Uz(i)]));
    (i < n_train ? res.train_cycles : res.holdout_cycles).push_back(cycles[Uz(i)]->name);
  }
  std::array<int, 6> sat_channels{};
  int train_excluded = 0, train_used = 0;
  for (int i = 0; i < n_cycles; ++i) {
    const PreparedCycle& pc = prepared[Uz(i)];
    res.saturated_raw += pc.saturated_raw;
    res.excluded_saturated += pc.excluded_saturated;
    for (int k = 0; k < 6; ++k) sat_channels[Uz(k)] += pc.saturated_channel[Uz(k)];
    if (i < n_train) {
      train_excluded += pc.excluded_saturated;
      train_used += pc.used;
    } else {
      res.holdout_samples += pc.used;
    }
  }
  res.train_samples = train_used;
  const double t_prepared = Seconds();
  {
    const int total = train_used + train_excluded;
    const double frac = total > 0 ? static_cast<double>(train_excluded) / total : 0.0;
    if (train_used == 0 || frac > options.max_saturated_fraction) {
      std::string channels;
      for (int k = 0; k < 6; ++k) {
        if (sat_channels[Uz(k)] > 0) {
          channels += Format("%s%s %d", channels.empty() ? "" : ", ", kLogPressureChannels[Uz(k)],
                             sat_channels[Uz(k)]);
        }
      }
      return Invalid(
          Format("saturated pressures: %d raw samples at the relief pressure (>= %.4g "
                 "MPa; per channel: %s); %d of %d training samples (%.1f %%) lie "
                 "within %.2f s of one and are excluded, more than the %.1f %% "
                 "allowed (max_saturated_fraction)",
                 res.saturated_raw,
                 1e-6 * machine.hydraulics.main_relief_pressure * (1.0 - options.saturation_margin),
                 channels.c_str(), train_excluded, total, 100.0 * frac, options.saturation_guard,
                 100.0 * options.max_saturated_fraction));
    }
  }

  // 3: stacked regressor.
  DynamicsParams base = DynamicsParamsFromPriors(machine);
  base.coulomb_velocity = options.coulomb_velocity;
  const Dynamics regress(base);
  const auto rows = static_cast<Eigen::Index>(3 * train_used);
  RowMatrix a(rows, kP);
  Eigen::VectorXd b(rows);
  Vec3 rel_rate2 = Vec3::Zero(), rel_lo = Vec3::Constant(INFINITY),
       rel_hi = Vec3::Constant(-INFINITY);
  Eigen::Index r = 0;
  for (int i = 0; i < n_train; ++i) {
    const PreparedCycle& pc = prepared[Uz(i)];
    for (Eigen::Index k = 0; k < pc.theta.rows(); ++k) {
      if (!pc.use[static_cast<std::size_t>(k)]) continue;
      const Vec3 th = pc.theta.row(k).transpose(), w = pc.theta_d.row(k).transpose();
      a.block<3, kP>(r, 0) = CycleRegressor(regress, pc, k);
      b.segment<3>(r) = pc.tau.row(k).transpose();
      const Vec3 rel(th(0), th(1) - th(0), th(2) - th(1));
      const Vec3 rel_d(w(0), w(1) - w(0), w(2) - w(1));
      rel_rate2 += rel_d.cwiseAbs2();
      rel_lo = rel_lo.cwiseMin(rel);
      rel_hi = rel_hi.cwiseMax(rel);
      r += 3;
    }
  }
  const Vec3 rel_rate_rms = (rel_rate2 / std::max(1, train_used)).cwiseSqrt();
  auto motion_note = [&]() {
    std::string s;
    for (int j = 0; j < 3; ++j) {
      if (rel_rate_rms(j) < 0.01 || rel_hi(j) - rel_lo(j) < 0.05) {
        s += Format("; the %s joint barely moves (relative range %.3g rad, rate RMS %.3g rad/s)",
                    kLogJointNames[Uz(j)], rel_hi(j) - rel_lo(j), rel_rate_rms(j));
      }
    }
    return s;
  };
  auto check_rank = [&](const WeightedSolve& s) -> Status {
    if (s.condition <= options.max_condition) return Status::Ok();
    return Invalid(Format("rank-deficient regressor: condition number %.3g of the scaled "
                          "regressor exceeds %.3g; poorly excited parameters ",
                          s.condition, options.max_condition) +
                   WeakParameters(s, options.max_condition) + motion_note() +
                   "; the excitation must move every joint over a wide range at varied speed");
  };

  // Pass 1: joints normalised by their torque spread; pass 2: by their residual sigma.
  Vec3 w1;
  for (int j = 0; j < 3; ++j) {
    double mean = 0.0, var = 0.0;
    for (Eigen::Index k = j; k < rows; k += 3) mean += b(k);
    mean /= std::max(1, train_used);
    for (Eigen::Index k = j; k < rows; k += 3) var += (b(k) - mean) * (b(k) - mean);
    const double sd = std::sqrt(var / std::max(1, train_used));
    w1(j) = sd > 0.0 ? 1.0 / sd : 1.0;
  }
  RowMatrix as;
  Eigen::VectorXd bs;
  const WeightedSolve s1 = SolveWeighted(a, b, w1, &as, &bs);
  XCV_RETURN_IF_ERROR(check_rank(s1));
  {
    const Eigen::VectorXd res1 = a * s1.p - b;
    Vec3 sum2 = Vec3::Zero();
    for (Eigen::Index k = 0; k < rows; ++k) sum2(k % 3) += res1(k) * res1(k);
    res.joint_sigma = (sum2 / std::max(1, train_used)).cwiseSqrt();
  }
  Vec3 w2;
  for (int j = 0; j < 3; ++j) {
    const double floor_sigma = 1e-9 / std::max(w1(j), 1e-300);
    w2(j) = 1.0 / std::max(res.joint_sigma(j), floor_sigma);
  }
  const WeightedSolve s2 = SolveWeighted(a, b, w2, &as, &bs);
  XCV_RETURN_IF_ERROR(check_rank(s2));
  res.condition_number = s2.condition;
  res.singular_values = s2.sv;
  res.ols = s2.p;
  const Eigen::VectorXd rw = as * s2.x - bs;  // weighted residuals (~ unit variance)
  {
    const double s2var =
        rw.squaredNorm() / static_cast<double>(std::max<Eigen::Index>(1, rows - kP));
    Eigen::Matrix<double, kP, kP> inv_sv2 = Eigen::Matrix<double, kP, kP>::Zero();
    for (int j = 0; j < kP; ++j) inv_sv2(j, j) = 1.0 / (s2.sv(j) * s2.sv(j));
    const Eigen::Matrix<double, kP, kP> cov_x = s2var * s2.v * inv_sv2 * s2.v.transpose();
    for (int j = 0; j < kP; ++j) res.std_dev_white(j) = s2.scale(j) * std::sqrt(cov_x(j, j));
    // Integrated autocorrelation time of the residuals, per training cycle and joint.
    double tau_sum = 0.0, weight = 0.0;
    std::size_t at = 0;
    for (int i = 0; i < n_train; ++i) {
      const auto len = static_cast<std::size_t>(prepared[Uz(i)].used);
      for (int j = 0; j < 3; ++j) {
        std::vector<double> series(len);
        for (std::size_t k = 0; k < len; ++k) {
          series[k] = rw(static_cast<Eigen::Index>(3 * (at + k) + Uz(j)));
        }
        tau_sum += AutocorrelationTime(series) * static_cast<double>(len);
        weight += static_cast<double>(len);
      }
      at += len;
    }
    res.autocorrelation_factor = weight > 0.0 ? std::max(1.0, tau_sum / weight) : 1.0;
    res.std_dev = res.std_dev_white * std::sqrt(res.autocorrelation_factor);
  }
  const double t_ols = Seconds();

  // 4: Ceres refinement with a robust loss and bounds, from the OLS estimate.
  std::vector<double> abs_r(static_cast<std::size_t>(rows));
  for (Eigen::Index k = 0; k < rows; ++k) abs_r[static_cast<std::size_t>(k)] = std::abs(rw(k));
  std::nth_element(abs_r.begin(), abs_r.begin() + static_cast<long>(abs_r.size() / 2), abs_r.end());
  const double sigma_robust = 1.4826 * abs_r[abs_r.size() / 2];
  const double loss_scale = options.loss_scale * (sigma_robust > 0.0 ? sigma_robust : 1.0);
  std::unique_ptr<ceres::LossFunction> loss;
  if (options.loss == RobustLoss::kHuber) loss = std::make_unique<ceres::HuberLoss>(loss_scale);
  if (options.loss == RobustLoss::kCauchy) loss = std::make_unique<ceres::CauchyLoss>(loss_scale);
  ceres::Solver::Options so;
  so.linear_solver_type = ceres::DENSE_NORMAL_CHOLESKY;
  so.max_num_iterations = options.max_iterations;
  so.num_threads = 1;
  so.function_tolerance = 1e-12;
  so.gradient_tolerance = 1e-14;
  so.parameter_tolerance = 1e-12;
  so.logging_type = ceres::SILENT;
  so.minimizer_progress_to_stdout = false;
  ceres::Solver::Summary summary;
  ceres::Problem::Options po;
  po.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  DynamicsParams params = base;
  const double l1 = machine.boom_length, l2 = machine.arm_length;
  if (options.physical_consistency) {
    // Raw parameters (per link m, cx, cy, I about the COM; friction), bounded m >= min_mass,
    // I >= min_inertia, friction >= 0: every point of the search space is a physical front.
    // Start: the OLS estimate written with the priors' masses (exact where that is feasible).
    const MassPriors& mp = machine.mass_priors;
    const double m[3] = {mp.boom.mass, mp.arm.mass, mp.bucket.mass};
    std::array<double, kRaw> q{};
    const double m23 = m[1] + m[2];
    const DynamicsVector& o = res.ols;
    const Vec2 c3(o(kBucketMx) / m[2], o(kBucketMy) / m[2]);
    const Vec2 c2((o(kArmMx) - m[2] * l2) / m[1], o(kArmMy) / m[1]);
    const Vec2 c1((o(kBoomMx) - m23 * l1) / m[0], o(kBoomMy) / m[0]);
    const double i3 = o(kBucketJ) - m[2] * c3.squaredNorm();
    const double i2 = o(kArmJ) - m[1] * c2.squaredNorm() - m[2] * l2 * l2;
    const double i1 = o(kBoomJ) - m[0] * c1.squaredNorm() - m23 * l1 * l1;
    const Vec2 cs[3] = {c1, c2, c3};
    const double is[3] = {i1, i2, i3};
    for (int i = 0; i < 3; ++i) {
      q[Uz(4 * i)] = std::max(m[i], options.min_mass);
      q[Uz(4 * i + 1)] = cs[i].x();
      q[Uz(4 * i + 2)] = cs[i].y();
      q[Uz(4 * i + 3)] = std::max(is[i], options.min_inertia);
    }
    for (int k = 0; k < 6; ++k) q[Uz(12 + k)] = std::max(0.0, o(kBoomFc + k));
    Eigen::Matrix<double, Eigen::Dynamic, kP, Eigen::RowMajor> aw = as;
    for (Eigen::Index k = 0; k < rows; ++k)
      aw.row(k) = as.row(k).cwiseQuotient(s2.scale.transpose());
    ceres::Problem problem(po);
    for (Eigen::Index k = 0; k < rows; ++k) {
      problem.AddResidualBlock(new RawRowCost(aw.row(k).data(), bs(k), l1, l2), loss.get(),
                               q.data());
    }
    for (int i = 0; i < 3; ++i) {
      problem.SetParameterLowerBound(q.data(), 4 * i, options.min_mass);
      problem.SetParameterLowerBound(q.data(), 4 * i + 3, options.min_inertia);
    }
    for (int k = 12; k < kRaw; ++k) problem.SetParameterLowerBound(q.data(), k, 0.0);
    ceres::Solve(so, &problem, &summary);
    LinkMass links[3];
    for (int i = 0; i < 3; ++i) {
      links[i].mass = q[Uz(4 * i)];
      links[i].com = Vec2(q[Uz(4 * i + 1)], q[Uz(4 * i + 2)]);
      links[i].inertia = q[Uz(4 * i + 3)];
      const double* b4 = &q[Uz(4 * i)];
      const double lo[2] = {options.min_mass, options.min_inertia};
      const char* what[2] = {"mass", "inertia"};
      for (int t = 0; t < 2; ++t) {
        const double v = b4[t == 0 ? 0 : 3];
        if (v <= lo[t] * (1.0 + 1e-9) + 1e-12) {
          res.ceres.active_bounds.push_back(std::string(kLogJointNames[Uz(i)]) + "." + what[t]);
        }
      }
    }
    for (int k = 0; k < 6; ++k) {
      if (q[Uz(12 + k)] <= 0.0) res.ceres.active_bounds.push_back(kDynamicsParamNames[Uz(9 + k)]);
    }
    params.p = BaseParametersFromRaw(l1, l2, links[0], links[1], links[2],
                                     Vec3(q[12], q[13], q[14]), Vec3(q[15], q[16], q[17]));
    res.raw = {links[0], links[1], links[2]};
  } else {
    // Base parameters (column-scaled), bounded pivot inertias and friction.
    DynamicsVector lower = DynamicsVector::Constant(-INFINITY);
    for (int j : {kBoomJ, kArmJ, kBucketJ}) lower(j) = options.min_inertia;
    for (int j = kBoomFc; j <= kBucketFv; ++j) lower(j) = 0.0;
    std::array<double, kP> x{};
    for (int j = 0; j < kP; ++j) {
      const double lb = lower(j) / s2.scale(j);
      x[Uz(j)] = std::isfinite(lb) ? std::max(s2.x(j), lb) : s2.x(j);
    }
    ceres::Problem problem(po);
    for (Eigen::Index k = 0; k < rows; ++k) {
      problem.AddResidualBlock(new RowCost(as.row(k).data(), bs(k)), loss.get(), x.data());
    }
    for (int j = 0; j < kP; ++j) {
      const double lb = lower(j) / s2.scale(j);
      if (std::isfinite(lb)) problem.SetParameterLowerBound(x.data(), j, lb);
    }
    ceres::Solve(so, &problem, &summary);
    for (int j = 0; j < kP; ++j) {
      params.p[Uz(j)] = s2.scale(j) * x[Uz(j)];
      const double lb = lower(j);
      if (std::isfinite(lb) && params.p[Uz(j)] <= lb * (1.0 + 1e-9) + 1e-12) {
        res.ceres.active_bounds.push_back(kDynamicsParamNames[Uz(j)]);
      }
    }
  }
  res.ceres.parametrization = options.physical_consistency ? "raw" : "base";
  res.ceres.loss = RobustLossName(options.loss);
  res.ceres.loss_scale = options.loss == RobustLoss::kNone ? 0.0 : loss_scale;
  res.ceres.iterations = summary.num_successful_steps + summary.num_unsuccessful_steps;
  res.ceres.initial_cost = summary.initial_cost;
  res.ceres.final_cost = summary.final_cost;
  res.ceres.termination = ceres::TerminationTypeToString(summary.termination_type);
  res.ceres.message = summary.message;
  res.ceres.usable = summary.IsSolutionUsable();
  if (!res.ceres.usable) {
    return Invalid("Ceres refinement failed: " + res.ceres.termination + ": " + summary.message);
  }
  {
    DynamicsParams ols = base;
    ols.set_vector(res.ols);
    std::string ols_why;
    res.ols_physical = ols.IsValid(&ols_why);
    res.ols_problem = res.ols_physical ? "" : ols_why;
  }
  if (!params.IsValid(&why)) {
    return Invalid("identified parameters are not physical: " + why);
  }
  const double t_ceres = Seconds();

  // 5: evaluation.
  std::vector<PreparedCycle> train(prepared.begin(), prepared.begin() + n_train);
  std::vector<PreparedCycle> hold(prepared.begin() + n_train, prepared.end());
  res.train = EvaluateTorque(params, train, 0);
  res.has_truth = true;
  for (const PreparedCycle& pc : prepared) res.has_truth = res.has_truth && pc.tau_truth.rows() > 0;
  if (!hold.empty()) {
    res.holdout = EvaluateTorque(params, hold, 0);
    res.holdout_raw = EvaluateTorque(params, hold, 1);
    if (res.has_truth) res.holdout_truth = EvaluateTorque(params, hold, 2);
    DynamicsParams ols = base;
    ols.set_vector(res.ols);
    res.holdout_ols = EvaluateTorque(ols, hold, 0);
  }
  const double t_eval = Seconds();

  params.provenance.tool = provenance.tool;
  params.provenance.tool_version =
      provenance.tool_version.empty() ? std::string(XCV_VERSION) : provenance.tool_version;
  params.provenance.created = provenance.created.empty() ? UtcNow() : provenance.created;
  params.provenance.method = Format(
      "weighted least squares then Ceres (%s loss, bounds) on %d excitation cycles; %.0f Hz grid, "
      "%.3g Hz zero-phase Butterworth (order 2, forward-backward) on angles and torque",
      RobustLossName(options.loss), n_train, options.sample_rate, options.cutoff);
  params.provenance.data_digest = provenance.data_digest;
  const TorqueErrors& shown = hold.empty() ? res.train : res.holdout;
  params.provenance.description = Format(
      "train: %s; held out: %s; %s torque RMSE %.3g/%.3g/%.3g %% of range (boom/arm/"
      "bucket); condition number %.3g",
      JoinNames(res.train_cycles).c_str(),
      hold.empty() ? "none" : JoinNames(res.holdout_cycles).c_str(),
      hold.empty() ? "training" : "held-out", shown.percent(0), shown.percent(1), shown.percent(2),
      res.condition_number);
  res.params = params;
  res.prepared = std::move(prepared);
  res.timings.prepare = t_prepared - t_start;
  res.timings.ols = t_ols - t_prepared;
  res.timings.ceres = t_ceres - t_ols;
  res.timings.evaluate = t_eval - t_ceres;
  res.timings.total = t_eval - t_start;
  *out = std::move(res);
  return Status::Ok();
}

// --- report
// -----------------------------------------------------------------------------------------------

Json IdentifyReportToJson(const IdentifyResult& r) {
  Json j = Json::object();
  j["format"] = kReportFormat;
  j["version"] = kReportVersion;
  const IdentifyOptions& o = r.options;
  j["options"] = {{"sample_rate", o.sample_rate},
                  {"cutoff", o.cutoff},
                  {"trim", o.trim},
                  {"max_gap", o.max_gap},
                  {"holdout", o.holdout},
                  {"saturation_margin", o.saturation_margin},
                  {"saturation_guard", o.saturation_guard},
                  {"max_saturated_fraction", o.max_saturated_fraction},
                  {"max_condition", o.max_condition},
                  {"loss", RobustLossName(o.loss)},
                  {"loss_scale", o.loss_scale},
                  {"max_iterations", o.max_iterations},
                  {"coulomb_velocity", o.coulomb_velocity},
                  {"use_measured_rates", o.use_measured_rates},
                  {"physical_consistency", o.physical_consistency},
                  {"min_mass", o.min_mass},
                  {"min_inertia", o.min_inertia}};
  Json files = Json::array();
  for (const IdentifyInputFile& f : r.files) {
    files.push_back({{"path", f.path},
                     {"sha256", f.sha256},
                     {"cycles", f.cycles},
                     {"excitation_cycles", f.excitation_cycles}});
  }
  j["inputs"] = files;
  j["data_digest"] = r.params.provenance.data_digest;
  Json cycles = Json::array();
  for (std::size_t i = 0; i < r.prepared.size(); ++i) {
    const PreparedCycle& c = r.prepared[i];
    cycles.push_back({{"name", c.name},
                      {"role", i < r.train_cycles.size() ? "train" : "holdout"},
                      {"raw_samples", c.raw_samples},
                      {"grid_samples", static_cast<long long>(c.theta.rows())},
                      {"used_samples", c.used},
                      {"saturated_raw_samples", c.saturated_raw},
                      {"excluded_saturated_samples", c.excluded_saturated}});
  }
  j["cycles"] = cycles;
  j["samples"] = {{"train", r.train_samples},
                  {"holdout", r.holdout_samples},
                  {"saturated_raw", r.saturated_raw},
                  {"excluded_saturated", r.excluded_saturated}};
  Json sv = Json::array();
  for (int k = 0; k < kP; ++k) sv.push_back(r.singular_values(k));
  j["conditioning"] = {{"condition_number", r.condition_number},
                       {"singular_values", sv},
                       {"joint_sigma", VecJson(r.joint_sigma)},
                       {"autocorrelation_factor", r.autocorrelation_factor}};
  Json params = Json::object();
  for (int k = 0; k < kP; ++k) {
    params[kDynamicsParamNames[Uz(k)]] = {{"value", r.params.p[Uz(k)]},
                                          {"ols", r.ols(k)},
                                          {"std_dev", r.std_dev(k)},
                                          {"std_dev_white", r.std_dev_white(k)}};
  }
  j["parameters"] = params;
  j["ols_physical"] = r.ols_physical;
  if (!r.ols_physical) j["ols_problem"] = r.ols_problem;
  if (r.options.physical_consistency) {
    Json raw = Json::object();
    for (int i = 0; i < 3; ++i) {
      const LinkMass& l = r.raw[Uz(i)];
      raw[kLogJointNames[Uz(i)]] = {
          {"mass", l.mass}, {"com", {l.com.x(), l.com.y()}}, {"inertia", l.inertia}};
    }
    j["raw_parameters"] = raw;
    j["raw_parameters_note"] =
        "one physically consistent raw set producing the parameters; the split of the masses "
        "between the links is not identifiable";
  }
  j["ceres"] = {{"parametrization", r.ceres.parametrization}, {"loss", r.ceres.loss},
                {"loss_scale", r.ceres.loss_scale},           {"iterations", r.ceres.iterations},
                {"initial_cost", r.ceres.initial_cost},       {"final_cost", r.ceres.final_cost},
                {"termination", r.ceres.termination},         {"message", r.ceres.message},
                {"active_bounds", r.ceres.active_bounds}};
  j["train_cycles"] = r.train_cycles;
  j["holdout_cycles"] = r.holdout_cycles;
  Json errors = Json::object();
  errors["train"] = ErrorsJson(r.train);
  if (!r.holdout_cycles.empty()) {
    errors["holdout"] = ErrorsJson(r.holdout);
    errors["holdout_unfiltered"] = ErrorsJson(r.holdout_raw);
    errors["holdout_ols"] = ErrorsJson(r.holdout_ols);
    if (r.has_truth) errors["holdout_vs_truth"] = ErrorsJson(r.holdout_truth);
  }
  j["torque_errors"] = errors;
  j["timings"] = {{"load", r.timings.load},         {"prepare", r.timings.prepare},
                  {"ols", r.timings.ols},           {"ceres", r.timings.ceres},
                  {"evaluate", r.timings.evaluate}, {"total", r.timings.total}};
  j["dynamics"] = DynamicsParamsToJson(r.params);
  return j;
}

// --- the whole tool
// --------------------------------------------------------------------------------------

Status RunIdentify(const IdentifyRequest& req, IdentifyResult* result) {
  namespace fs = std::filesystem;
  auto say = [&](const std::string& s) {
    if (req.progress) req.progress(s);
  };
  const double t0 = Seconds();
  if (req.params_out.empty() && req.report_out.empty()) {
    return Invalid("no output path given (-o and --report are both empty)");
  }
  if (std::string why; !req.options.IsValid(&why)) return Invalid("options: " + why);
  std::vector<std::string> logs;
  XCV_RETURN_IF_ERROR(ExpandLogInputs(req.logs, &logs));
  std::vector<ToolFile> inputs = {{"--machine", req.machine_path}};
  for (const std::string& log : logs) inputs.push_back({"--logs", log});
  for (const std::string& log : req.logs) inputs.push_back({"--logs", log});  // directories
  XCV_RETURN_IF_ERROR(
      CheckOutputPaths(inputs, {{"-o", req.params_out}, {"--report", req.report_out}}));
  for (const std::string* out : {&req.params_out, &req.report_out}) {
    if (!out->empty()) XCV_RETURN_IF_ERROR(PrepareOutputFile(*out));
  }
  MachineConfig machine;
  XCV_RETURN_IF_ERROR(LoadMachineConfig(req.machine_path, &machine));
  IdentifyData data;
  XCV_RETURN_IF_ERROR(LoadIdentifyData(req.logs, machine, &data));
  for (const IdentifyInputFile& f : data.files) {
    say(Format("read %s: %d cycles, %d excitation (sha256 %.12s)", f.path.c_str(), f.cycles,
               f.excitation_cycles, f.sha256.c_str()));
    if (!f.machine_config_recorded) say(f.path + ": " + kMachineNameOnlyNote);
  }
  const double t_load = Seconds() - t0;
  IdentifyProvenance prov = req.provenance;
  prov.data_digest = data.digest;
  IdentifyResult res;
  XCV_RETURN_IF_ERROR(IdentifyDynamics(machine, data.cycles, req.options, prov, &res));
  res.files = data.files;
  res.timings.load = t_load;
  res.timings.total += t_load;
  say(
      Format("fit on %zu cycles (%d samples), held out %zu (%d samples); saturated raw samples "
             "%d, excluded %d",
             res.train_cycles.size(), res.train_samples, res.holdout_cycles.size(),
             res.holdout_samples, res.saturated_raw, res.excluded_saturated));
  say(Format("least squares: condition number %.4g (scaled), residual sigma %.4g/%.4g/%.4g N m%s",
             res.condition_number, res.joint_sigma(0), res.joint_sigma(1), res.joint_sigma(2),
             res.ols_physical ? "" : (" (not physical: " + res.ols_problem + ")").c_str()));
  say(Format(
      "ceres (%s parameters, %s loss): %d iterations, cost %.6g -> %.6g, %s; on bounds: "
      "%s",
      res.ceres.parametrization.c_str(), res.ceres.loss.c_str(), res.ceres.iterations,
      res.ceres.initial_cost, res.ceres.final_cost, res.ceres.termination.c_str(),
      res.ceres.active_bounds.empty() ? "none" : JoinNames(res.ceres.active_bounds).c_str()));
  for (int k = 0; k < kP; ++k) {
    say(Format("  %-10s %14.6g  +- %.3g", kDynamicsParamNames[Uz(k)], res.params.p[Uz(k)],
               res.std_dev(k)));
  }
  say(Format("train torque RMSE %.4g/%.4g/%.4g N m = %.3g/%.3g/%.3g %% of range", res.train.rmse(0),
             res.train.rmse(1), res.train.rmse(2), res.train.percent(0), res.train.percent(1),
             res.train.percent(2)));
  if (!res.holdout_cycles.empty()) {
    say(
        Format("held-out torque RMSE %.4g/%.4g/%.4g N m = %.3g/%.3g/%.3g %% of range (target <= "
               "3 %%)",
               res.holdout.rmse(0), res.holdout.rmse(1), res.holdout.rmse(2),
               res.holdout.percent(0), res.holdout.percent(1), res.holdout.percent(2)));
  }
  // The parameters and the report together, or neither.
  std::vector<FileContent> files;
  if (!req.params_out.empty()) {
    files.emplace_back(req.params_out, "");
    XCV_RETURN_IF_ERROR(
        DynamicsParamsText(req.params_out, res.params, &files.back().second, &machine));
  }
  if (!req.report_out.empty()) {
    files.emplace_back(req.report_out, DumpJson(IdentifyReportToJson(res), 2) + "\n");
  }
  XCV_RETURN_IF_ERROR(WriteOutputFiles(files));
  for (const FileContent& f : files) say("wrote " + f.first);
  say(Format("identification took %.2f s", res.timings.total));
  if (result != nullptr) *result = std::move(res);
  return Status::Ok();
}

}  // namespace xcv::offline
