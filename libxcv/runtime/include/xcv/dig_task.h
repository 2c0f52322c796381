// Task parameters T = (slope, depth) of Sec. III-A for a dig that may not be the first on its
// terrain. After the first round the bucket has cut a trench one bucket wide; the LiDAR sees
// both the trench and the uncut ground beside it. Eq. (8) fitted to the trench alone confuses
// the ramp with the cut (slopes off by 10-20 deg on the shipped data), so:
//   slope: eq. (8) fitted to the ground BESIDE the trench (lateral band ground_z_min <= |z| <=
//          ground_z_max, both sides folded onto the digging plane);
//   depth: how deep the trench profile (|z| <= trench_half_width) lies below that ground's
//          ramp (eq. 8 without its pit): the largest depth held by three consecutive profile
//          bins, so one spurious bin does not set it. On an uncut terrain it is the pit depth.
// Both use TerrainFeatureExtractor (xcv/terrain_features.h), so the machine and xcv-train get
// the same numbers. Model/data split as there: Init allocates, Extract is noexcept and
// allocation-free.
#pragma once

#include <cstddef>
#include <string>
#include <vector>

#include "xcv/json_io.h"
#include "xcv/status.h"
#include "xcv/terrain_features.h"
#include "xcv/trajectory_model.h"

namespace xcv {

struct DigTaskParams {
  /// Extractor settings for both bands; their z_min / z_max are replaced by the bands below.
  /// depth_prior is raised from 0.1 to 0.3: on the 18 shipped scans the ground fit then gives
  /// the terrain's slope within 1.9 deg on every cycle (with 0.1 one flat-ground scan read a
  /// 14.7 deg ramp through the pit).
  TerrainFeatureParams extractor = DefaultExtractor();
  static TerrainFeatureParams DefaultExtractor() {
    TerrainFeatureParams p;
    p.depth_prior = 0.3;
    return p;
  }
  double trench_half_width = 0.6;  ///< |z| <= this is the trench [m] (inside the bucket's cut)
  double ground_z_min = 0.9;       ///< ground band beside the trench [m] (outside the cut)
  double ground_z_max = 3.0;       ///< [m]

  /// True if the bands are ordered (0 < trench_half_width < ground_z_min < ground_z_max), finite
  /// and the extractor settings are valid; otherwise `why` names the field ("ground_z_max: ...",
  /// "extractor.tukey_c: ...").
  bool IsValid(std::string* why) const;
};

/// Reads the params from their JSON form (payload.dig_task of the model file, xcv-model v3)
///   {"trench_half_width", "ground_z_min", "ground_z_max" [m],
///    "extractor": {every TerrainFeatureParams field except z_min / z_max (the bands replace
///                  them): "x_min", ..., "ray_binning" (bool), ..., "max_lm_trials" (integer)}}
/// (every field required, unknown fields rejected) and validates them with IsValid; `path`
/// names the object in messages ("payload.dig_task.ground_z_max: ...").
Status ParseDigTaskParams(const Json& j, const std::string& path, DigTaskParams* out);
Json DigTaskParamsToJson(const DigTaskParams& params);

/// The fields of the JSON form as one list of numbers (the model header's dig_task array,
/// xcv/model_data.h): names "trench_half_width", ..., "extractor.x_min", ...; integers and bools
/// (0 / 1) as exact doubles. One list for both directions.
std::vector<std::string> DigTaskNumberNames();
std::vector<double> DigTaskNumbers(const DigTaskParams& params);
/// The inverse of DigTaskNumbers: `n` must be DigTaskNumberNames().size(), integer fields
/// integral, bools 0 or 1, and the result IsValid; errors name `path` and the field.
Status DigTaskParamsFromNumbers(const double* v, std::size_t n, const std::string& path,
                                DigTaskParams* out);

struct DigTask {
  TerrainFeatureStatus status = TerrainFeatureStatus::kInvalidInput;  ///< kOk or the first failure
  TaskParams task;         ///< (ground slope [rad], trench depth [m]); NaN unless kOk
  TerrainFeatures ground;  ///< eq. (8) fit of the ground band
  TerrainFeatureStatus trench_status = TerrainFeatureStatus::kInvalidInput;  ///< trench profile
  int trench_bins = 0;    ///< filled trench profile bins [-]
  double trench_x = 0.0;  ///< x of the deepest point of the trench [m]
};

class DigTaskExtractor {
 public:
  /// Validates `params` and sizes both extractors and the band buffers for up to `max_points`
  /// points. Allocates; call once at set-up.
  Status Init(const DigTaskParams& params, std::size_t max_points);

  /// T from one scan ([M, 3] row-major, frame O [m], M <= max_points; more points give
  /// kInvalidInput). noexcept, no allocation.
  TerrainFeatureStatus Extract(const Eigen::Ref<const TerrainPoints>& points,
                               DigTask* out) noexcept;

  const DigTaskParams& params() const noexcept { return params_; }
  std::size_t max_points() const noexcept { return max_points_; }
  /// The extractors of the last Extract, for their binned profiles (plots, the bucket angle).
  const TerrainFeatureExtractor& ground() const noexcept { return ground_; }
  const TerrainFeatureExtractor& trench() const noexcept { return trench_; }

 private:
  DigTaskParams params_;
  std::size_t max_points_ = 0;
  TerrainFeatureExtractor ground_, trench_;
  TerrainPoints ground_points_, trench_points_;
};

}  // namespace xcv
