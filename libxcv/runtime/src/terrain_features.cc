#include "xcv/terrain_features.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>

#include <Eigen/Cholesky>

#include "xcv/machine_config.h"
#include "xcv/types.h"

namespace xcv {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr int kMaxBins = 4096;
constexpr int kMaxKnots = 256;
constexpr int kMaxStarts = 16;
constexpr int kStructures = 4;
// Consistency factor of the median absolute deviation for Gaussian residuals.
constexpr double kMadToSigma = 1.482602218505602;

using Mat7 = Eigen::Matrix<double, 7, 7>;
using Vec7 = Eigen::Matrix<double, 7, 1>;

enum : int { kA = 0, kB, kD, kX1, kX2, kXo, kSigma };

double Clamp(double x, double lo, double hi) noexcept { return std::min(std::max(x, lo), hi); }

// Model of eq. (8) at x for theta = (a, b, d, x1, x2, x_o, sigma).
double Model(const Vec7& t, double x) noexcept {
  const double u = (x - t[kXo]) / t[kSigma];
  return t[kA] * Clamp(x, t[kX1], t[kX2]) + t[kB] - t[kD] * std::exp(-0.5 * u * u);
}

// Tukey biweight: weight psi(u) / u and loss rho(u) of the standardised residual u.
double TukeyWeight(double u, double c) noexcept {
  const double v = u / c;
  if (!(std::abs(v) < 1.0)) return 0.0;
  const double q = 1.0 - v * v;
  return q * q;
}
double TukeyRho(double u, double c) noexcept {
  const double v = u / c;
  if (!(std::abs(v) < 1.0)) return c * c / 6.0;
  const double q = 1.0 - v * v;
  return c * c / 6.0 * (1.0 - q * q * q);
}

// Median of v[0..n), n >= 1 (reorders v).
double MedianInPlace(double* v, int n) noexcept {
  const int k = n / 2;
  std::nth_element(v, v + k, v + n);
  const double upper = v[k];
  if (n % 2 == 1) return upper;
  return 0.5 * (*std::max_element(v, v + k) + upper);
}

int InteriorBreakpoints(int structure) noexcept { return (structure & 1) + ((structure >> 1) & 1); }

}  // namespace

bool TerrainFeatureParams::IsValid(std::string* why) const {
  auto fail = [why](const char* m) {
    if (why != nullptr) *why = m;
    return false;
  };
  // Every number finite; every length and coordinate (L) within the machine config's
  // plausibility bound as well: finite values such as a sensor 9e18 m up or a ramp grid step of
  // 1e308 m passed the checks below.
  struct Field {
    const char* name;
    double value;
    bool length;
  };
  constexpr bool L = true;
  const Field fields[] = {
      {"terrain_features.x_min", x_min, L},
      {"terrain_features.x_max", x_max, L},
      {"terrain_features.z_min", z_min, L},
      {"terrain_features.z_max", z_max, L},
      {"terrain_features.y_min", y_min, L},
      {"terrain_features.y_max", y_max, L},
      {"terrain_features.sensor_x", sensor_x, L},
      {"terrain_features.sensor_y", sensor_y, L},
      {"terrain_features.bin_angle", bin_angle, false},
      {"terrain_features.bin_width", bin_width, L},
      {"terrain_features.min_bin_fraction", min_bin_fraction, false},
      {"terrain_features.min_profile_extent", min_profile_extent, L},
      {"terrain_features.max_non_finite_fraction", max_non_finite_fraction, false},
      {"terrain_features.min_ramp_length", min_ramp_length, L},
      {"terrain_features.min_plateau_length", min_plateau_length, L},
      {"terrain_features.pit_sigma_min", pit_sigma_min, L},
      {"terrain_features.pit_sigma_max", pit_sigma_max, L},
      {"terrain_features.depth_prior", depth_prior, false},
      {"terrain_features.breakpoint_penalty", breakpoint_penalty, false},
      {"terrain_features.pit_margin", pit_margin, L},
      {"terrain_features.ramp_grid_step", ramp_grid_step, L},
      {"terrain_features.pit_center_grid_step", pit_center_grid_step, L},
      {"terrain_features.tukey_c", tukey_c, false},
      {"terrain_features.min_residual_scale", min_residual_scale, false},
      {"terrain_features.comparison_scale_min", comparison_scale_min, false}};
  for (const Field& f : fields) {
    if (!std::isfinite(f.value)) {
      if (why != nullptr) *why = std::string(f.name) + ": must be finite";
      return false;
    }
    if (f.length && std::abs(f.value) > kMachineMaxLength) {
      if (why != nullptr) {
        *why = std::string(f.name) + ": must be within +-" +
               std::to_string(static_cast<int>(kMachineMaxLength)) + " m (plausibility bound)";
      }
      return false;
    }
  }
  if (!(x_max > x_min)) return fail("terrain_features.x_max: must be > x_min");
  if (!(z_max > z_min)) return fail("terrain_features.z_max: must be > z_min");
  if (!(y_max > y_min)) return fail("terrain_features.y_max: must be > y_min");
  if (ray_binning) {
    if (!(sensor_x < x_min)) return fail("terrain_features.sensor_x: must be < x_min");
    if (!(bin_angle > 0.0) || kPi / bin_angle > kMaxBins) {
      return fail("terrain_features.bin_angle: must be > 0 with at most 4096 bins over pi");
    }
  } else if (!(bin_width > 0.0) || (x_max - x_min) / bin_width > kMaxBins) {
    return fail("terrain_features.bin_width: must be > 0 with at most 4096 bins in the ROI");
  }
  if (min_points_per_bin < 1) return fail("terrain_features.min_points_per_bin: must be >= 1");
  if (min_bin_fraction < 0.0 || min_bin_fraction > 1.0) {
    return fail("terrain_features.min_bin_fraction: must be in [0, 1]");
  }
  if (bin_weight_cap < 1) return fail("terrain_features.bin_weight_cap: must be >= 1");
  if (min_roi_points < 1) return fail("terrain_features.min_roi_points: must be >= 1");
  if (min_bins < 8) return fail("terrain_features.min_bins: must be >= 8 (7 parameters)");
  if (max_non_finite_fraction < 0.0 || max_non_finite_fraction > 1.0) {
    return fail("terrain_features.max_non_finite_fraction: must be in [0, 1]");
  }
  if (!(min_ramp_length > 0.0)) return fail("terrain_features.min_ramp_length: must be > 0");
  if (min_plateau_length < 0.0) return fail("terrain_features.min_plateau_length: must be >= 0");
  if (!(min_profile_extent >= min_ramp_length) || min_profile_extent > x_max - x_min) {
    return fail(
        "terrain_features.min_profile_extent: must be >= min_ramp_length and fit in the ROI");
  }
  if (!(pit_sigma_min > 0.0)) return fail("terrain_features.pit_sigma_min: must be > 0");
  if (!(pit_sigma_max > pit_sigma_min)) {
    return fail("terrain_features.pit_sigma_max: must be > pit_sigma_min");
  }
  if (pit_margin < 0.0) return fail("terrain_features.pit_margin: must be >= 0");
  if (depth_prior < 0.0) return fail("terrain_features.depth_prior: must be >= 0");
  if (breakpoint_penalty < 0.0) return fail("terrain_features.breakpoint_penalty: must be >= 0");
  if (!(ramp_grid_step > 0.0) || (x_max - x_min) / ramp_grid_step > kMaxKnots - 2) {
    return fail("terrain_features.ramp_grid_step: must be > 0 with at most 254 steps in the ROI");
  }
  if (!(pit_center_grid_step > 0.0) || (x_max - x_min) / pit_center_grid_step > kMaxKnots - 2) {
    return fail(
        "terrain_features.pit_center_grid_step: must be > 0 with at most 254 steps in the ROI");
  }
  if (pit_sigma_grid_count < 2 || pit_sigma_grid_count > 64) {
    return fail("terrain_features.pit_sigma_grid_count: must be in [2, 64]");
  }
  if (starts < 1 || starts > kMaxStarts) return fail("terrain_features.starts: must be in [1, 16]");
  if (!(tukey_c > 0.0)) return fail("terrain_features.tukey_c: must be > 0");
  if (!(min_residual_scale > 0.0)) {
    return fail("terrain_features.min_residual_scale: must be > 0");
  }
  if (!(comparison_scale_min > 0.0)) {
    return fail("terrain_features.comparison_scale_min: must be > 0");
  }
  if (max_irls_iterations < 1 || max_irls_iterations > 1000) {
    return fail("terrain_features.max_irls_iterations: must be in [1, 1000]");
  }
  if (max_lm_iterations < 1 || max_lm_iterations > 1000) {
    return fail("terrain_features.max_lm_iterations: must be in [1, 1000]");
  }
  static_assert(kMaxLmTrials == 100000, "the message names the bound");
  if (max_lm_trials < 1 || max_lm_trials > kMaxLmTrials) {
    return fail("terrain_features.max_lm_trials: must be in [1, 100000]");
  }
  return true;
}

const char* TerrainFeatureStatusName(TerrainFeatureStatus status) noexcept {
  switch (status) {
    case TerrainFeatureStatus::kOk:
      return "ok";
    case TerrainFeatureStatus::kTooFewPoints:
      return "too_few_points";
    case TerrainFeatureStatus::kNotFinite:
      return "not_finite";
    case TerrainFeatureStatus::kFitFailed:
      return "fit_failed";
    case TerrainFeatureStatus::kInvalidInput:
      return "invalid_input";
  }
  return "unknown";
}

double TerrainSurface::Height(double x) const noexcept {
  if (!(c > 0.0) || !std::isfinite(a + b + x1 + x2 + d + x_o + c + x)) return kNaN;
  const double u = x - x_o;
  return a * Clamp(x, x1, x2) + b - d * std::exp(-u * u / c);
}

double TerrainSurface::PitSigma() const noexcept { return std::sqrt(0.5 * c); }

void EvaluateTerrainSurface(const TerrainSurface& surface, const double* x, std::size_t n,
                            double* y) noexcept {
  if (x == nullptr || y == nullptr) return;
  for (std::size_t i = 0; i < n; ++i) y[i] = surface.Height(x[i]);
}

Status TerrainFeatureExtractor::Init(const TerrainFeatureParams& params, std::size_t max_points) {
  initialized_ = false;
  std::string why;
  if (!params.IsValid(&why)) return Status::Error(StatusCode::kInvalidArgument, why);
  if (max_points == 0 || max_points > (std::size_t{1} << 30)) {
    return Status::Error(StatusCode::kInvalidArgument,
                         "terrain_features: max_points must be in [1, 2^30]");
  }
  params_ = params;
  max_points_ = max_points;
  const double span = params.x_max - params.x_min;
  bins_ = params.ray_binning ? static_cast<int>(std::ceil(kPi / params.bin_angle - 1e-9))
                             : static_cast<int>(std::ceil(span / params.bin_width - 1e-9));
  bins_ = std::max(bins_, 1);
  knots_max_ = static_cast<int>(std::ceil(span / params.ramp_grid_step)) + 2;
  centers_max_ = static_cast<int>(std::ceil(span / params.pit_center_grid_step)) + 2;
  x_ref_ = 0.5 * (params.x_min + params.x_max);
  lo_ = params.x_min - x_ref_;
  hi_ = params.x_max - x_ref_;

  const auto nb = static_cast<std::size_t>(bins_);
  point_bin_.assign(max_points, -1);
  bin_start_.assign(nb + 1, 0);
  bin_fill_.assign(nb, 0);
  bin_x_.assign(max_points, 0.0);
  bin_y_.assign(max_points, 0.0);
  for (auto* v : {&px_, &py_, &pw_, &cx_, &cy_, &w0_, &w_, &wpass_, &scratch_}) v->assign(nb, 0.0);
  pn_.assign(nb, 0);
  order_.assign(nb, 0);
  const auto knots = static_cast<std::size_t>(knots_max_);
  knots_.assign(knots, 0.0);
  knot_lo_.assign(knots, 0);
  knot_hi_.assign(knots, 0);
  const std::size_t pairs = knots * (knots - 1) / 2;
  for (auto* v : {&pair_x1_, &pair_x2_, &pair_iaa_, &pair_iab_, &pair_ibb_, &pair_a_, &pair_b_,
                  &pair_cost_}) {
    v->assign(pairs, 0.0);
  }
  for (auto* v : {&pair_i1_, &pair_i2_, &pair_structure_}) v->assign(pairs, 0);
  centers_.assign(static_cast<std::size_t>(centers_max_), 0.0);
  sigmas_.assign(static_cast<std::size_t>(params.pit_sigma_grid_count), 0.0);
  const double ls0 = std::log(params.pit_sigma_min), ls1 = std::log(params.pit_sigma_max);
  for (int k = 0; k < params.pit_sigma_grid_count; ++k) {
    sigmas_[static_cast<std::size_t>(k)] =
        std::exp(ls0 + (ls1 - ls0) * k / (params.pit_sigma_grid_count - 1));
  }
  prefix_.assign(5 * (nb + 1), 0.0);
  gprefix_.assign(2 * (nb + 1), 0.0);
  const std::size_t cands = kStructures * (static_cast<std::size_t>(centers_max_) + 1);
  grid_best_.assign(cands, Candidate());
  grid_order_.assign(cands, 0);
  initialized_ = true;
  return Status::Ok();
}

TerrainFeatureStatus TerrainFeatureExtractor::Extract(const double* xyz, std::size_t count,
                                                      TerrainFeatures* out) noexcept {
  return Run(xyz, count, 3, out);
}

TerrainFeatureStatus TerrainFeatureExtractor::Extract(const Eigen::Ref<const TerrainPoints>& points,
                                                      TerrainFeatures* out) noexcept {
  return Run(points.data(), static_cast<std::size_t>(points.rows()), points.outerStride(), out);
}

int TerrainFeatureExtractor::BuildProfile(const double* xyz, std::size_t count,
                                          std::ptrdiff_t stride, std::size_t* roi_points,
                                          std::size_t* non_finite) noexcept {
  const TerrainFeatureParams& p = params_;
  const double inv_w = 1.0 / p.bin_width;
  const double inv_a = 1.0 / p.bin_angle;
  std::fill(bin_fill_.begin(), bin_fill_.end(), 0);
  std::size_t roi = 0, bad = 0;
  for (std::size_t i = 0; i < count; ++i) {
    const double* q = xyz + static_cast<std::ptrdiff_t>(i) * stride;
    const double x = q[0], y = q[1], z = q[2];
    point_bin_[i] = -1;
    if (!std::isfinite(x) || !std::isfinite(y) || !std::isfinite(z)) {
      ++bad;
      continue;
    }
    if (x < p.x_min || x > p.x_max || z < p.z_min || z > p.z_max || y < p.y_min || y > p.y_max) {
      continue;
    }
    // Ray binning: the depression angle, in (-pi/2, pi/2) since x > sensor_x.
    const double u = p.ray_binning
                         ? (std::atan2(p.sensor_y - y, x - p.sensor_x) + 0.5 * kPi) * inv_a
                         : (x - p.x_min) * inv_w;
    const int b = std::min(std::max(static_cast<int>(u), 0), bins_ - 1);
    point_bin_[i] = b;
    ++bin_fill_[static_cast<std::size_t>(b)];
    ++roi;
  }
  *roi_points = roi;
  *non_finite = bad;
  // Group the ROI returns by bin (counting sort, stable in input order).
  bin_start_[0] = 0;
  for (std::size_t k = 0; k < static_cast<std::size_t>(bins_); ++k) {
    bin_start_[k + 1] = bin_start_[k] + bin_fill_[k];
    bin_fill_[k] = bin_start_[k];
  }
  for (std::size_t i = 0; i < count; ++i) {
    const int b = point_bin_[i];
    if (b < 0) continue;
    const double* q = xyz + static_cast<std::ptrdiff_t>(i) * stride;
    const auto slot = static_cast<std::size_t>(bin_fill_[static_cast<std::size_t>(b)]++);
    bin_x_[slot] = q[0];
    bin_y_[slot] = q[1];
  }
  // A bin also needs min_bin_fraction of the typical count: the count of the bin holding the
  // median return (of the bins passing min_points_per_bin). The scanner fills the bins its
  // rings cross densely, while scattered outliers make sparse bins of their own.
  int candidates = 0;
  double total = 0.0;
  for (std::size_t k = 0; k < static_cast<std::size_t>(bins_); ++k) {
    const int m = bin_start_[k + 1] - bin_start_[k];
    if (m >= p.min_points_per_bin) {
      scratch_[static_cast<std::size_t>(candidates++)] = m;
      total += m;
    }
  }
  std::sort(scratch_.begin(), scratch_.begin() + candidates);
  double median_count = 0.0, acc = 0.0;
  for (int i = 0; i < candidates; ++i) {
    median_count = scratch_[static_cast<std::size_t>(i)];
    acc += median_count;
    if (acc >= 0.5 * total) break;
  }
  const double min_count =
      std::max(static_cast<double>(p.min_points_per_bin), p.min_bin_fraction * median_count);
  int n = 0;
  for (std::size_t k = 0; k < static_cast<std::size_t>(bins_); ++k) {
    const int begin = bin_start_[k], m = bin_start_[k + 1] - begin;
    if (static_cast<double>(m) < min_count) continue;
    const auto j = static_cast<std::size_t>(n++);
    cx_[j] = MedianInPlace(bin_x_.data() + begin, m);
    cy_[j] = MedianInPlace(bin_y_.data() + begin, m);
    pn_[j] = m;
  }
  // Angle bins run from far to near and need not be monotonic in x: order by x (ties by bin).
  for (int i = 0; i < n; ++i) order_[static_cast<std::size_t>(i)] = i;
  std::sort(order_.begin(), order_.begin() + n, [this](int i, int j) {
    const double xi = cx_[static_cast<std::size_t>(i)], xj = cx_[static_cast<std::size_t>(j)];
    return xi < xj || (xi == xj && i < j);
  });
  for (int i = 0; i < n; ++i) {
    const auto k = static_cast<std::size_t>(order_[static_cast<std::size_t>(i)]);
    px_[static_cast<std::size_t>(i)] = cx_[k];
    py_[static_cast<std::size_t>(i)] = cy_[k];
    order_[static_cast<std::size_t>(i)] = pn_[k];
  }
  for (int i = 0; i < n; ++i)
    pn_[static_cast<std::size_t>(i)] = order_[static_cast<std::size_t>(i)];
  return n;
}

double TerrainFeatureExtractor::WeightedCost(const Theta& t, double kappa) const noexcept {
  double cost = kappa * t[kD] * t[kD];
  for (int i = 0; i < profile_size_; ++i) {
    const auto k = static_cast<std::size_t>(i);
    const double r = cy_[k] - Model(t, cx_[k]);
    cost += w_[k] * r * r;
  }
  return cost;
}

double TerrainFeatureExtractor::ResidualScale(const Theta& t) noexcept {
  for (int i = 0; i < profile_size_; ++i) {
    const auto k = static_cast<std::size_t>(i);
    scratch_[k] = std::abs(cy_[k] - Model(t, cx_[k]));
  }
  // Weighted median of |r| with the a priori weights: bins of many returns count more, so that
  // a crowd of sparse outlier bins cannot inflate the scale.
  const int n = profile_size_;
  for (int i = 0; i < n; ++i) order_[static_cast<std::size_t>(i)] = i;
  std::sort(order_.begin(), order_.begin() + n, [this](int i, int j) {
    const double ri = scratch_[static_cast<std::size_t>(i)],
                 rj = scratch_[static_cast<std::size_t>(j)];
    return ri < rj || (ri == rj && i < j);
  });
  double acc = 0.0, med = 0.0;
  for (int i = 0; i < n; ++i) {
    const auto k = static_cast<std::size_t>(order_[static_cast<std::size_t>(i)]);
    acc += w0_[k];
    med = scratch_[k];
    if (acc >= 0.5 * w0_sum_) break;
  }
  const double s = kMadToSigma * med;
  return std::isfinite(s) ? std::max(s, params_.min_residual_scale) : params_.min_residual_scale;
}

void TerrainFeatureExtractor::TukeyWeights(const Theta& t, double scale,
                                           std::vector<double>* w) const noexcept {
  for (int i = 0; i < profile_size_; ++i) {
    const auto k = static_cast<std::size_t>(i);
    const double r = cy_[k] - Model(t, cx_[k]);
    (*w)[k] = w0_[k] * TukeyWeight(r / scale, params_.tukey_c);
  }
}

double TerrainFeatureExtractor::Objective(const Candidate& c, double scale) const noexcept {
  const Theta& t = c.theta;
  double cost = w0_sum_ * (0.5 * params_.depth_prior * t[kD] * t[kD] +
                           params_.breakpoint_penalty * InteriorBreakpoints(c.structure));
  for (int i = 0; i < profile_size_; ++i) {
    const auto k = static_cast<std::size_t>(i);
    const double r = cy_[k] - Model(t, cx_[k]);
    cost += w0_[k] * TukeyRho(r / scale, params_.tukey_c);
  }
  return cost;
}

void TerrainFeatureExtractor::Project(Theta* t, int structure) const noexcept {
  Theta& v = *t;
  const double len = params_.min_ramp_length, plat = params_.min_plateau_length;
  const bool in1 = (structure & 1) != 0, in2 = (structure & 2) != 0;
  v[kD] = std::max(v[kD], 0.0);
  v[kSigma] = Clamp(v[kSigma], params_.pit_sigma_min, params_.pit_sigma_max);
  // A breakpoint outside the profile sits at the ROI edge; one inside keeps min_plateau_length
  // of profile beyond it and min_ramp_length of profile on the ramp.
  if (in1) {
    v[kX1] = Clamp(v[kX1], first_ + plat, (in2 ? last_ - plat : last_) - len);
  } else {
    v[kX1] = lo_;
  }
  const double e1 = in1 ? v[kX1] : first_;
  if (in2) {
    v[kX2] = Clamp(v[kX2], e1 + len, last_ - plat);
  } else {
    v[kX2] = hi_;
  }
  const double e2 = in2 ? v[kX2] : last_;
  if (params_.pit_on_ramp) {
    // The pit lies on the ramp, pit_margin sigmas clear of a breakpoint inside the profile.
    const double margin = params_.pit_margin * v[kSigma];
    const double lo = in1 ? e1 + margin : e1, hi = in2 ? e2 - margin : e2;
    v[kXo] = lo <= hi ? Clamp(v[kXo], lo, hi) : 0.5 * (lo + hi);
  } else {
    v[kXo] = Clamp(v[kXo], lo_, hi_);
  }
}

int TerrainFeatureExtractor::GridStarts(const std::vector<double>& w, double scale,
                                        Candidate* starts) noexcept {
  const TerrainFeatureParams& p = params_;
  const int n = profile_size_;
  const auto nn = static_cast<std::size_t>(n);
  // Prefix sums over the profile of w, w x, w x^2, w y, w x y.
  double* pw = prefix_.data();
  double* pwx = pw + (nn + 1);
  double* pwxx = pwx + (nn + 1);
  double* pwy = pwxx + (nn + 1);
  double* pwxy = pwy + (nn + 1);
  pw[0] = pwx[0] = pwxx[0] = pwy[0] = pwxy[0] = 0.0;
  double syy = 0.0;
  for (std::size_t i = 0; i < nn; ++i) {
    const double wi = w[i], x = cx_[i], y = cy_[i];
    pw[i + 1] = pw[i] + wi;
    pwx[i + 1] = pwx[i] + wi * x;
    pwxx[i + 1] = pwxx[i] + wi * x * x;
    pwy[i + 1] = pwy[i] + wi * y;
    pwxy[i + 1] = pwxy[i] + wi * x * y;
    syy += wi * y * y;
  }
  const double sw = pw[nn], swy = pwy[nn];
  if (!(sw > 0.0)) return 0;

  // Knots from the first to the last profile bin; x1 at the first knot or x2 at the last means
  // that breakpoint is outside the profile (at the ROI edge).
  const double len = p.min_ramp_length, plat = p.min_plateau_length;
  int knots = 0;
  for (; knots < knots_max_ - 1; ++knots) {
    const double v = first_ + p.ramp_grid_step * knots;
    if (v >= last_ - 1e-9) break;
    knots_[static_cast<std::size_t>(knots)] = v;
  }
  knots_[static_cast<std::size_t>(knots++)] = last_;
  for (std::size_t k = 0; k < static_cast<std::size_t>(knots); ++k) {
    const double v = knots_[k];
    knot_lo_[k] = static_cast<int>(std::lower_bound(cx_.begin(), cx_.begin() + n, v) - cx_.begin());
    knot_hi_[k] = static_cast<int>(std::upper_bound(cx_.begin(), cx_.begin() + n, v) - cx_.begin());
  }

  // Penalties of the objective in units of the weighted sum of squares: 2 s^2 x (normalised).
  const double s2 = scale * scale;
  const double kappa = p.depth_prior * w0_sum_ * s2;
  const double structure_cost = 2.0 * p.breakpoint_penalty * w0_sum_ * s2;

  // Ramp pairs: sums of the ramp column r = clamp(x, x1, x2) and the ramp-only (d = 0) fit.
  const int centers_n = [&] {
    int m = 0;
    for (; m < centers_max_; ++m) {
      const double v = first_ + p.pit_center_grid_step * m;
      if (v > last_ + 1e-9) break;
      centers_[static_cast<std::size_t>(m)] = v;
    }
    return m;
  }();
  const auto slots = static_cast<std::size_t>(centers_n) + 1;  // pit centres + ramp only
  for (std::size_t k = 0; k < kStructures * slots; ++k) grid_best_[k].cost = kInf;
  std::size_t pairs = 0;
  for (int i = 0; i < knots; ++i) {
    for (int j = i + 1; j < knots; ++j) {
      const auto ki = static_cast<std::size_t>(i), kj = static_cast<std::size_t>(j);
      const double x1 = knots_[ki], x2 = knots_[kj];
      const bool in1 = i > 0, in2 = j < knots - 1;
      if (x2 - x1 < len - 1e-9) continue;
      if (in1 && x1 < first_ + plat - 1e-9) continue;
      if (in2 && x2 > last_ - plat + 1e-9) continue;
      const auto i1 = static_cast<std::size_t>(knot_lo_[ki]);
      const auto i2 = static_cast<std::size_t>(knot_hi_[kj]);
      const double srr = x1 * x1 * pw[i1] + (pwxx[i2] - pwxx[i1]) + x2 * x2 * (sw - pw[i2]);
      const double sr1 = x1 * pw[i1] + (pwx[i2] - pwx[i1]) + x2 * (sw - pw[i2]);
      const double sry = x1 * pwy[i1] + (pwxy[i2] - pwxy[i1]) + x2 * (swy - pwy[i2]);
      const double det = srr * sw - sr1 * sr1;
      if (!(det > 1e-10 * srr * sw)) continue;  // no profile on the ramp
      const double a = (sry * sw - sr1 * swy) / det;
      const double b = (srr * swy - sr1 * sry) / det;
      const int structure = (in1 ? 1 : 0) | (in2 ? 2 : 0);
      const double cost = syy - a * sry - b * swy + structure_cost * InteriorBreakpoints(structure);
      pair_x1_[pairs] = x1;
      pair_x2_[pairs] = x2;
      pair_i1_[pairs] = static_cast<int>(i1);
      pair_i2_[pairs] = static_cast<int>(i2);
      pair_structure_[pairs] = structure;
      pair_iaa_[pairs] = sw / det;
      pair_iab_[pairs] = -sr1 / det;
      pair_ibb_[pairs] = srr / det;
      pair_a_[pairs] = a;
      pair_b_[pairs] = b;
      pair_cost_[pairs] = cost;
      ++pairs;
      Candidate& best = grid_best_[static_cast<std::size_t>(structure) * slots + slots - 1];
      if (cost < best.cost) {
        best.cost = cost;
        best.structure = structure;
        best.theta << a, b, 0.0, x1, x2, 0.5 * ((in1 ? x1 : first_) + (in2 ? x2 : last_)),
            sigmas_[0];
      }
    }
  }

  // Pit candidates: for every centre and sigma, the pit column added to every pair's fit.
  double* pg = gprefix_.data();
  double* pxg = pg + (nn + 1);
  for (int m = 0; m < centers_n; ++m) {
    const double xo = centers_[static_cast<std::size_t>(m)];
    for (const double sigma : sigmas_) {
      pg[0] = pxg[0] = 0.0;
      double sgg = 0.0, sgy = 0.0;
      const double inv = 1.0 / sigma;
      for (std::size_t i = 0; i < nn; ++i) {
        const double u = (cx_[i] - xo) * inv;
        const double g = u * u < 80.0 ? std::exp(-0.5 * u * u) : 0.0;
        const double wg = w[i] * g;
        pg[i + 1] = pg[i] + wg;
        pxg[i + 1] = pxg[i] + wg * cx_[i];
        sgg += wg * g;
        sgy += wg * cy_[i];
      }
      const double sg1 = pg[nn];
      if (!(sgg > 1e-9 * sw)) continue;  // the pit sees (almost) no profile
      for (std::size_t q = 0; q < pairs; ++q) {
        const double x1 = pair_x1_[q], x2 = pair_x2_[q];
        if (p.pit_on_ramp) {
          const int st = pair_structure_[q];
          const double margin = p.pit_margin * sigma;
          if (xo < x1 + ((st & 1) ? margin : 0.0) - 1e-9) continue;
          if (xo > x2 - ((st & 2) ? margin : 0.0) + 1e-9) continue;
        }
        const auto i1 = static_cast<std::size_t>(pair_i1_[q]);
        const auto i2 = static_cast<std::size_t>(pair_i2_[q]);
        // Pit column added to the ramp-only fit (Schur complement): coefficient t / S, the
        // cost drops by t^2 / S; t >= 0 would be a bump (the ramp-only fit covers d = 0).
        const double srg = x1 * pg[i1] + (pxg[i2] - pxg[i1]) + x2 * (sg1 - pg[i2]);
        const double ca = pair_iaa_[q] * srg + pair_iab_[q] * sg1;
        const double cb = pair_iab_[q] * srg + pair_ibb_[q] * sg1;
        const double schur = sgg + kappa - (srg * ca + sg1 * cb);
        const double t = sgy - (srg * pair_a_[q] + sg1 * pair_b_[q]);
        if (!(schur > 1e-9 * sgg) || !(t < 0.0)) continue;
        const double cost = pair_cost_[q] - t * t / schur;
        Candidate& best = grid_best_[static_cast<std::size_t>(pair_structure_[q]) * slots +
                                     static_cast<std::size_t>(m)];
        if (cost < best.cost) {
          const double gamma = t / schur;
          best.cost = cost;
          best.structure = pair_structure_[q];
          best.theta << pair_a_[q] - gamma * ca, pair_b_[q] - gamma * cb, -gamma, x1, x2, xo, sigma;
        }
      }
    }
  }

  // Starts: the best of every structure, then the best remaining (structure, centre) cells.
  const int cells = static_cast<int>(kStructures * slots);
  int finite = 0;
  for (int k = 0; k < cells; ++k) {
    if (std::isfinite(grid_best_[static_cast<std::size_t>(k)].cost)) {
      grid_order_[static_cast<std::size_t>(finite++)] = k;
    }
  }
  std::sort(grid_order_.begin(), grid_order_.begin() + finite, [this](int i, int j) {
    const double ci = grid_best_[static_cast<std::size_t>(i)].cost;
    const double cj = grid_best_[static_cast<std::size_t>(j)].cost;
    return ci < cj || (ci == cj && i < j);
  });
  int count = 0;
  bool taken_structure[kStructures] = {false, false, false, false};
  for (int pass = 0; pass < 2; ++pass) {
    for (int k = 0; k < finite && count < p.starts; ++k) {
      int& cell = grid_order_[static_cast<std::size_t>(k)];
      if (cell < 0) continue;
      const Candidate& c = grid_best_[static_cast<std::size_t>(cell)];
      if (pass == 0 && taken_structure[c.structure]) continue;
      taken_structure[c.structure] = true;
      starts[count] = c;
      Project(&starts[count].theta, c.structure);
      ++count;
      cell = -1;
    }
  }
  return count;
}

void TerrainFeatureExtractor::Refine(Candidate* c, int* iterations) noexcept {
  const TerrainFeatureParams& p = params_;
  Theta t = c->theta;
  const int structure = c->structure;
  Project(&t, structure);
  const int n = profile_size_;
  double s = ResidualScale(t);
  // The trial budget bounds the worst case of a whole Extract (all starts and passes).
  for (int outer = 0; outer < p.max_irls_iterations && *iterations < p.max_lm_trials; ++outer) {
    TukeyWeights(t, s, &w_);
    const double kappa = p.depth_prior * w0_sum_ * s * s;
    double cost = WeightedCost(t, kappa);
    double lambda = 1e-3;
    const Theta t_outer = t;
    for (int it = 0; it < p.max_lm_iterations; ++it) {
      // Normal equations of the weighted residuals r = y - f with F = df / dtheta.
      Mat7 h = Mat7::Zero();
      Vec7 g = Vec7::Zero();
      for (int i = 0; i < n; ++i) {
        const auto k = static_cast<std::size_t>(i);
        const double wi = w_[k];
        if (wi == 0.0) continue;
        const double x = cx_[k];
        const double u = (x - t[kXo]) / t[kSigma];
        const double e = std::exp(-0.5 * u * u);
        const double ramp = Clamp(x, t[kX1], t[kX2]);
        const double r = cy_[k] - (t[kA] * ramp + t[kB] - t[kD] * e);
        double f[7];
        f[kA] = ramp;
        f[kB] = 1.0;
        f[kD] = -e;
        f[kX1] = x < t[kX1] ? t[kA] : 0.0;
        f[kX2] = x > t[kX2] ? t[kA] : 0.0;
        f[kXo] = -t[kD] * e * u / t[kSigma];
        f[kSigma] = f[kXo] * u;
        for (int a = 0; a < 7; ++a) {
          const double wf = wi * f[a];
          g[a] += wf * r;
          for (int b = 0; b <= a; ++b) h(a, b) += wf * f[b];
        }
      }
      h(kD, kD) += kappa;  // depth prior kappa d^2
      g[kD] -= kappa * t[kD];
      for (int a = 0; a < 7; ++a) {
        for (int b = a + 1; b < 7; ++b) h(a, b) = h(b, a);
      }
      const double dmax = h.diagonal().maxCoeff();
      bool stepped = false, converged = false;
      while (lambda < 1e10 && *iterations < p.max_lm_trials) {
        Mat7 m = h;
        for (int a = 0; a < 7; ++a) m(a, a) += lambda * (h(a, a) + 1e-9 * dmax) + 1e-300;
        const Eigen::LDLT<Mat7> ldlt(m);
        const Vec7 delta = ldlt.solve(g);
        ++*iterations;
        if (ldlt.info() != Eigen::Success || !delta.allFinite()) {
          lambda *= 8.0;
          continue;
        }
        Theta trial = t + delta;
        Project(&trial, structure);
        const double trial_cost = WeightedCost(trial, kappa);
        if (trial_cost < cost) {
          const double change = (trial - t).cwiseAbs().maxCoeff();
          converged =
              change < 1e-12 * (1.0 + t.cwiseAbs().maxCoeff()) || cost - trial_cost < 1e-12 * cost;
          t = trial;
          cost = trial_cost;
          lambda = std::max(lambda * 0.25, 1e-9);
          stepped = true;
          break;
        }
        lambda *= 8.0;
      }
      if (!stepped || converged) break;  // no descent at any damping: a (bounded) minimum
    }
    s = ResidualScale(t);
    if ((t - t_outer).cwiseAbs().maxCoeff() < 1e-10 * (1.0 + t.cwiseAbs().maxCoeff())) break;
  }
  c->theta = t;
  c->scale = s;
}

TerrainFeatureStatus TerrainFeatureExtractor::Run(const double* xyz, std::size_t count,
                                                  std::ptrdiff_t stride,
                                                  TerrainFeatures* out) noexcept {
  if (out == nullptr) return TerrainFeatureStatus::kInvalidInput;
  TerrainFeatures& res = *out;
  res = TerrainFeatures();
  res.slope = res.depth = res.rms_residual = res.residual_scale = kNaN;
  res.surface = TerrainSurface{kNaN, kNaN, kNaN, kNaN, kNaN, kNaN, kNaN};
  profile_size_ = 0;
  auto finish = [&res](TerrainFeatureStatus s) {
    res.status = s;
    return s;
  };
  if (!initialized_ || (xyz == nullptr && count > 0) || count > max_points_ || stride < 3) {
    return finish(TerrainFeatureStatus::kInvalidInput);
  }
  const TerrainFeatureParams& p = params_;
  const int n = BuildProfile(xyz, count, stride, &res.roi_points, &res.non_finite_points);
  profile_size_ = n;
  res.bins_used = n;
  std::fill(pw_.begin(), pw_.begin() + n, 0.0);
  if (count > 0 && static_cast<double>(res.non_finite_points) >
                       p.max_non_finite_fraction * static_cast<double>(count)) {
    return finish(TerrainFeatureStatus::kNotFinite);
  }
  if (res.roi_points < static_cast<std::size_t>(p.min_roi_points) || n < p.min_bins ||
      px_[static_cast<std::size_t>(n - 1)] - px_[0] < p.min_profile_extent) {
    return finish(TerrainFeatureStatus::kTooFewPoints);
  }

  // Centre the data: x about the ROI centre, y about the weighted mean.
  double sw = 0.0, swy = 0.0;
  for (std::size_t k = 0; k < static_cast<std::size_t>(n); ++k) {
    w0_[k] = static_cast<double>(std::min(pn_[k], p.bin_weight_cap));
    sw += w0_[k];
    swy += w0_[k] * py_[k];
  }
  y_ref_ = swy / sw;
  w0_sum_ = sw;
  for (std::size_t k = 0; k < static_cast<std::size_t>(n); ++k) {
    cx_[k] = px_[k] - x_ref_;
    cy_[k] = py_[k] - y_ref_;
    wpass_[k] = w0_[k];
  }
  first_ = cx_[0];
  last_ = cx_[static_cast<std::size_t>(n - 1)];

  Candidate cand[kMaxStarts];
  Candidate best;
  bool have_best = false;
  double grid_scale = 0.0;
  for (int pass = 0; pass < 2; ++pass) {
    // The penalties need a residual scale: none in the first grid (the refinement and the
    // comparison apply them), that of the first fit in the second.
    grid_scale = pass == 0 ? 0.0 : best.scale;
    const int m = GridStarts(wpass_, grid_scale, cand);
    if (m == 0) break;
    ++res.passes;
    double scales[kMaxStarts + 1] = {};
    int ns = 0;
    for (int k = 0; k < m; ++k) {
      Refine(&cand[k], &res.iterations);
      scales[ns++] = cand[k].scale;
    }
    if (have_best) scales[ns++] = best.scale;
    // Compare at a common scale: the median of the candidates' robust scales.
    const double s_ref = std::max(MedianInPlace(scales, ns), p.comparison_scale_min);
    double best_obj = have_best ? Objective(best, s_ref) : kInf;
    for (int k = 0; k < m; ++k) {
      if (!cand[k].theta.allFinite() || !std::isfinite(cand[k].scale)) continue;
      const double obj = Objective(cand[k], s_ref);
      if (obj < best_obj) {
        best_obj = obj;
        best = cand[k];
        have_best = true;
      }
    }
    if (!have_best) break;
    // A second pass only when the fit found outlier bins: re-grid with its robust weights.
    TukeyWeights(best.theta, best.scale, &wpass_);
    bool outliers = false;
    for (std::size_t k = 0; k < static_cast<std::size_t>(n); ++k) outliers |= wpass_[k] == 0.0;
    if (!outliers) break;
  }
  if (!have_best || !best.theta.allFinite()) return finish(TerrainFeatureStatus::kFitFailed);

  const Theta& t = best.theta;
  double ss = 0.0;
  int inliers = 0;
  for (std::size_t k = 0; k < static_cast<std::size_t>(n); ++k) {
    const double r = cy_[k] - Model(t, cx_[k]);
    pw_[k] = TukeyWeight(r / best.scale, p.tukey_c);
    if (pw_[k] > 0.0) {
      ss += r * r;
      ++inliers;
    }
  }
  TerrainSurface sf;
  sf.a = t[kA];
  sf.b = t[kB] + y_ref_ - t[kA] * x_ref_;
  sf.x1 = t[kX1] + x_ref_;
  sf.x2 = t[kX2] + x_ref_;
  sf.d = t[kD];
  sf.x_o = t[kXo] + x_ref_;
  sf.c = 2.0 * t[kSigma] * t[kSigma];
  const double rms = inliers > 0 ? std::sqrt(ss / inliers) : kNaN;
  if (!std::isfinite(sf.a + sf.b + sf.x1 + sf.x2 + sf.d + sf.x_o + sf.c + rms)) {
    std::fill(pw_.begin(), pw_.begin() + n, 0.0);
    return finish(TerrainFeatureStatus::kFitFailed);
  }
  res.surface = sf;
  res.slope = std::atan(sf.a);
  res.depth = sf.d;
  res.rms_residual = rms;
  res.residual_scale = best.scale;
  res.inlier_bins = inliers;
  return finish(TerrainFeatureStatus::kOk);
}

}  // namespace xcv
