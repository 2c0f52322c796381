// Terrain task parameters T = (slope, depth) from one LiDAR scan (paper Sec. III-A, eq. 8 as
// read in DESIGN.md section 4). Runs on the machine at 10 Hz.
//
// Profile. The returns inside the region of interest (ROI: x in [3, 11] m, z in [-1.5, 1.5] m of
// frame O) are flattened in z into a 1-D profile of bins, each with the median x and the median
// height y of its returns. A bin needs min_points_per_bin returns and min_bin_fraction of the
// typical count, so that scattered outliers cannot form bins of their own. By default the bins
// are intervals of the depression angle seen from the sensor (ray binning): range noise moves a
// return along its ray, so it cannot move it into another bin. With bins in x, the edges of every
// ring's footprint collect the returns that the noise pushed outwards, which tilts each footprint:
// on smooth simulated terrain with 3 cm range noise the profile's RMS residual is 5 mm along rays
// and 22 mm in x bins, and steep slopes come out flatter.
//
// Model. The profile is fitted with the clamped ramp plus Gaussian pit
//   y(x) = a clamp(x, x1, x2) + b - d exp(-(x - x_o)^2 / c),                          (8)
// and T = (atan(a), d). A breakpoint is either inside the profile (with at least
// min_plateau_length of profile beyond it) or at the ROI edge, where it has no effect on the
// data; the ramp covers at least min_ramp_length of the profile; the pit centre lies on the ramp,
// pit_margin sigmas clear of a breakpoint inside the profile; d >= 0; pit_sigma_min <= sigma <=
// pit_sigma_max with c = 2 sigma^2.
//
// Objective (robust, in units of the residual scale s):
//   sum_i w0_i rho(r_i / s) + depth_prior / 2 W0 (d / 1 m)^2 + breakpoint_penalty W0 k,
// rho the Tukey biweight, w0_i = min(returns in bin i, bin_weight_cap) the a priori weights,
// W0 = sum_i w0_i, k the number of breakpoints inside the profile. The two small penalties only
// decide between explanations that the data fit almost equally well (a flat terrain fitted with
// a short spurious ramp; a deep wide pit plus a steep ramp standing in for a shallow pit).
//
// Fit. (1) Grid by variable projection over the nonlinear parameters (x1, x2, x_o, sigma): for
// every candidate the linear parameters (a, b, d) are the weighted least-squares solution, in
// O(1) per candidate from prefix sums over the profile (Schur complement on the ramp-only fit);
// d >= 0 falls back to the ramp alone. (2) The best candidate of each breakpoint structure, then
// the best remaining (structure, pit centre) cells, start a bounded Levenberg-Marquardt
// refinement of all seven parameters inside IRLS with Tukey weights (scale 1.4826 x the
// w0-weighted median absolute residual, floored at min_residual_scale). (3) The refined start
// with the lowest objective at a common scale (the median of their scales, at least
// comparison_scale_min) wins. When that fit finds outlier bins (Tukey weight 0), the grid and
// the refinement run once more with its robust weights, so that gross outliers cannot pick the
// basin. No randomness: the same scan gives a bit-identical result.
//
// Limits (measured on the simulator, tests/runtime/terrain_features_test.cc): eq. (8) cannot
// represent the terrain's small-scale irregularity, and the ramp and the pit share the data, so
// on rough terrain (the simulator's 3 cm roughness) a pit can trade depth against slope by
// degrees; a fit to the dense, noise-free terrain does no better than the fit to the scan. A pit
// whose far flank the scanner cannot see (a 28 deg slope is seen up to x ~ 9.5 m) is worse.
//
// Model/data split: TerrainFeatureParams is configuration; TerrainFeatureExtractor holds the
// workspace, sized once by Init for a maximum point count. Extract is noexcept, allocation-free
// and deterministic.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "xcv/status.h"

namespace xcv {

struct TerrainFeatureParams {
  // ROI in frame O [m]; points outside are ignored. The y band only rejects absurd heights.
  double x_min = 3.0, x_max = 11.0;    ///< forward extent [m]
  double z_min = -1.5, z_max = 1.5;    ///< lateral extent [m]
  double y_min = -20.0, y_max = 20.0;  ///< plausible heights [m]

  /// Bins along rays (see the file comment); needs the sensor origin in frame O, with
  /// sensor_x < x_min. Otherwise bins of bin_width in x.
  bool ray_binning = true;
  double sensor_x = 1.2;       ///< sensor origin x in frame O [m] (default LiDAR mount)
  double sensor_y = 3.1;       ///< sensor origin y in frame O [m]
  double bin_angle = 0.003;    ///< angle bin [rad] (2.4 cm on flat ground at 5 m, 10 cm at 11 m)
  double bin_width = 0.05;     ///< x bin without ray binning [m]
  int min_points_per_bin = 3;  ///< a bin with fewer returns is empty [-]
  /// A bin with fewer returns than this fraction of the typical count (that of the bin holding
  /// the median return) is empty too: scattered outliers make sparse bins of their own [-].
  double min_bin_fraction = 0.1;
  int bin_weight_cap = 30;          ///< a priori bin weight = min(returns, cap) [-]
  int min_roi_points = 50;          ///< fewer finite ROI returns: kTooFewPoints [-]
  int min_bins = 12;                ///< fewer filled bins: kTooFewPoints [-] (>= 8)
  double min_profile_extent = 2.0;  ///< filled bins spanning less: kTooFewPoints [m]
  /// More than this fraction of the scan non-finite: kNotFinite (a sensor fault); fewer are
  /// skipped. Use 1 for organised clouds whose no-returns are NaN [-].
  double max_non_finite_fraction = 0.5;

  double min_ramp_length = 1.0;     ///< min(x2, last bin) - max(x1, first bin) >= this [m]
  double min_plateau_length = 0.5;  ///< profile beyond a breakpoint inside the profile [m]
  bool pit_on_ramp = true;          ///< keep x_o within the ramp's part of the profile
  /// With pit_on_ramp, x_o keeps this many sigmas from a breakpoint inside the profile [-].
  double pit_margin = 1.0;
  double pit_sigma_min = 0.3;  ///< bounds of the pit's sigma = sqrt(c / 2) [m]
  double pit_sigma_max = 3.0;
  double depth_prior = 0.1;          ///< see the objective in the file comment [-]
  double breakpoint_penalty = 0.05;  ///< see the objective in the file comment [-]

  double ramp_grid_step = 0.25;        ///< grid spacing of x1 and x2 [m]
  double pit_center_grid_step = 0.25;  ///< grid spacing of x_o [m]
  int pit_sigma_grid_count = 8;        ///< sigma grid, log-spaced over the bounds [-] (>= 2)
  int starts = 6;                      ///< refined grid candidates per pass [-] (1..16)

  double tukey_c = 4.685;            ///< Tukey biweight tuning constant [-]
  double min_residual_scale = 1e-6;  ///< floor of the robust residual scale [m]
  /// Floor of the common scale at which the refined starts are compared: the misfit expected
  /// of eq. (8) on real terrain (LiDAR range accuracy, small-scale irregularity) [m].
  double comparison_scale_min = 0.02;
  int max_irls_iterations = 8;  ///< weight updates per start [-]
  int max_lm_iterations = 10;   ///< Levenberg-Marquardt steps per weight update [-]
  /// Budget of Levenberg-Marquardt trial steps per Extract (all starts and passes); bounds the
  /// worst case (a scan typically takes 500-1600) [-]; at most kMaxLmTrials, so that a model
  /// file cannot make Begin's extraction take minutes.
  int max_lm_trials = 4000;
  static constexpr int kMaxLmTrials = 100000;

  /// True if every value is finite and in range; otherwise `why` names the field.
  bool IsValid(std::string* why) const;
};

enum class TerrainFeatureStatus {
  kOk = 0,
  kTooFewPoints,  ///< too few ROI returns, filled bins or profile extent (e.g. an empty scan)
  kNotFinite,     ///< more than max_non_finite_fraction of the points had a NaN/inf coordinate
  kFitFailed,     ///< no well-posed grid candidate, or the refined fit was not finite
  kInvalidInput,  ///< not initialised, null points with count > 0, or count > max_points
};

/// Stable lower-case name, e.g. "too_few_points".
const char* TerrainFeatureStatusName(TerrainFeatureStatus status) noexcept;

/// Fitted surface of eq. (8) in the x-y plane of frame O.
struct TerrainSurface {
  double a = 0.0;    ///< ramp gradient dy/dx [-]
  double b = 0.0;    ///< offset [m]: y = a x + b on the ramp
  double x1 = 0.0;   ///< start (toe) of the ramp [m]
  double x2 = 0.0;   ///< end of the ramp [m]
  double d = 0.0;    ///< pit depth [m] (>= 0)
  double x_o = 0.0;  ///< pit centre [m]
  double c = 1.0;    ///< pit width of eq. (8) [m^2]; c = 2 sigma^2

  /// y(x) [m] at x [m] in frame O; NaN if c <= 0 or anything is not finite.
  double Height(double x) const noexcept;
  /// Pit sigma = sqrt(c / 2) [m].
  double PitSigma() const noexcept;
};

/// Evaluates `surface` at `n` abscissae x [m] into y [m] (frame O; for plots and the bucket
/// angle). Null pointers do nothing.
void EvaluateTerrainSurface(const TerrainSurface& surface, const double* x, std::size_t n,
                            double* y) noexcept;

struct TerrainFeatures {
  TerrainFeatureStatus status = TerrainFeatureStatus::kInvalidInput;
  double slope = 0.0;           ///< theta_slope = atan(a) [rad]; NaN unless kOk
  double depth = 0.0;           ///< d [m]; NaN unless kOk
  TerrainSurface surface;       ///< all fitted parameters; NaN unless kOk
  double rms_residual = 0.0;    ///< RMS profile residual over the inlier bins [m]; NaN unless kOk
  double residual_scale = 0.0;  ///< robust residual scale of the fit [m]; NaN unless kOk
  std::size_t roi_points = 0;   ///< finite returns inside the ROI [-]
  std::size_t non_finite_points = 0;  ///< skipped points with a NaN or infinite coordinate [-]
  int bins_used = 0;                  ///< filled profile bins [-]
  int inlier_bins = 0;                ///< filled bins with a non-zero Tukey weight in the fit [-]
  int passes = 0;      ///< grid + refinement passes run (2 when outliers were found) [-]
  int iterations = 0;  ///< Levenberg-Marquardt trial steps over all starts and passes [-]
};

/// [M, 3] points in frame O [m], one row (x, y, z) per return, as the LiDAR gives them.
using TerrainPoints = Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>;

class TerrainFeatureExtractor {
 public:
  /// Validates `params` and sizes the workspace for scans of up to `max_points` points.
  /// Allocates; call once at set-up. Errors name the bad field.
  Status Init(const TerrainFeatureParams& params, std::size_t max_points);

  /// Extracts T from `count` points at `xyz`: row-major [count, 3] (x, y, z) in frame O [m].
  /// Points with a NaN or infinite coordinate are skipped and counted. Returns the status, also
  /// stored in `out` (which must not be null). noexcept, no allocation, deterministic.
  TerrainFeatureStatus Extract(const double* xyz, std::size_t count, TerrainFeatures* out) noexcept;
  /// Same for an [M, 3] row-major matrix or a block of one (any outer stride). An argument of
  /// another layout would make Eigen copy it, which allocates: pass a TerrainPoints.
  TerrainFeatureStatus Extract(const Eigen::Ref<const TerrainPoints>& points,
                               TerrainFeatures* out) noexcept;

  bool initialized() const noexcept { return initialized_; }
  const TerrainFeatureParams& params() const noexcept { return params_; }
  std::size_t max_points() const noexcept { return max_points_; }

  /// Profile of the last Extract (for plots and logs): filled bins in ascending x.
  int profile_size() const noexcept { return profile_size_; }
  /// Median x [m] and median y [m] in frame O, returns [-] and final Tukey weight [-] (0: an
  /// outlier; all 0 unless kOk) of filled bin i, 0 <= i < profile_size().
  double profile_x(int i) const noexcept { return px_[static_cast<std::size_t>(i)]; }
  double profile_y(int i) const noexcept { return py_[static_cast<std::size_t>(i)]; }
  int profile_count(int i) const noexcept { return pn_[static_cast<std::size_t>(i)]; }
  double profile_weight(int i) const noexcept { return pw_[static_cast<std::size_t>(i)]; }

 private:
  // a, b, d, x1, x2, x_o, sigma in centred coordinates (x - x_ref_, y - y_ref_).
  using Theta = Eigen::Matrix<double, 7, 1>;
  struct Candidate {
    Theta theta = Theta::Zero();
    int structure = 0;   // bit 0: x1 inside the profile, bit 1: x2 inside the profile
    double cost = 0.0;   // grid cost, then objective
    double scale = 0.0;  // robust residual scale [m]
  };

  TerrainFeatureStatus Run(const double* xyz, std::size_t count, std::ptrdiff_t stride,
                           TerrainFeatures* out) noexcept;
  int BuildProfile(const double* xyz, std::size_t count, std::ptrdiff_t stride,
                   std::size_t* roi_points, std::size_t* non_finite) noexcept;
  int GridStarts(const std::vector<double>& w, double scale, Candidate* starts) noexcept;
  void Refine(Candidate* c, int* iterations) noexcept;
  void Project(Theta* t, int structure) const noexcept;
  double WeightedCost(const Theta& t, double kappa) const noexcept;
  double ResidualScale(const Theta& t) noexcept;
  void TukeyWeights(const Theta& t, double scale, std::vector<double>* w) const noexcept;
  double Objective(const Candidate& c, double scale) const noexcept;

  TerrainFeatureParams params_;
  bool initialized_ = false;
  std::size_t max_points_ = 0;
  int bins_ = 0;                      // bins over the ROI (x) or over (-pi/2, pi/2) (angle)
  int knots_max_ = 0;                 // x1/x2 grid values
  int centers_max_ = 0;               // x_o grid values
  double x_ref_ = 0.0, y_ref_ = 0.0;  // centring of the fit [m]
  double lo_ = 0.0, hi_ = 0.0;        // ROI x bounds, centred [m]
  double first_ = 0.0, last_ = 0.0;   // profile x range, centred [m]
  double w0_sum_ = 0.0;               // W0

  // Per point and per bin (sized by Init).
  std::vector<std::int32_t> point_bin_;  // [max_points]
  std::vector<int> bin_start_;           // [bins + 1]
  std::vector<int> bin_fill_;            // [bins]
  std::vector<double> bin_x_, bin_y_;    // [max_points] returns grouped by bin

  // Profile of filled bins.
  int profile_size_ = 0;
  std::vector<double> px_, py_, pw_;         // [bins] x, y [m], final weight
  std::vector<int> pn_;                      // [bins] returns
  std::vector<double> cx_, cy_, w0_;         // [bins] centred x, y [m]; a priori weight
  std::vector<double> w_, wpass_, scratch_;  // [bins]
  std::vector<int> order_;                   // [bins]

  // Grid.
  std::vector<double> knots_, centers_, sigmas_;         // candidate values (centred) [m]
  std::vector<int> knot_lo_, knot_hi_;                   // bins with x < knot, x <= knot
  std::vector<double> pair_x1_, pair_x2_;                // [pairs] breakpoints of the sums
  std::vector<int> pair_i1_, pair_i2_, pair_structure_;  // [pairs]
  // [pairs] inverse normal matrix, solution and cost of the ramp-only fit.
  std::vector<double> pair_iaa_, pair_iab_, pair_ibb_, pair_a_, pair_b_, pair_cost_;
  std::vector<double> prefix_;        // [5 (bins + 1)] w, wx, wxx, wy, wxy
  std::vector<double> gprefix_;       // [2 (bins + 1)] wg, wxg
  std::vector<Candidate> grid_best_;  // [4 (centres + 1)] best per structure and pit centre
  std::vector<int> grid_order_;       // [4 (centres + 1)]
};

}  // namespace xcv
