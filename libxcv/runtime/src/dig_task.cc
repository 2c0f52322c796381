#include "xcv/dig_task.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace xcv {

bool DigTaskParams::IsValid(std::string* why) const {
  auto fail = [why](const char* m) {
    if (why != nullptr) *why = m;
    return false;
  };
  if (!(trench_half_width > 0.0 && trench_half_width < ground_z_min &&
        ground_z_min < ground_z_max && std::isfinite(ground_z_max))) {
    return fail("dig task bands: need 0 < trench_half_width < ground_z_min < ground_z_max");
  }
  TerrainFeatureParams p = extractor;
  p.z_min = -1.0;
  p.z_max = 1.0;
  std::string sub;
  if (!p.IsValid(&sub)) {
    if (why != nullptr) *why = "extractor." + sub;
    return false;
  }
  return true;
}

Status DigTaskExtractor::Init(const DigTaskParams& params, std::size_t max_points) {
  std::string why;
  if (!params.IsValid(&why)) return Status::Error(StatusCode::kInvalidArgument, why);
  // Both bands are folded onto z = 0 before extraction.
  TerrainFeatureParams p = params.extractor;
  p.z_min = -0.5;
  p.z_max = 0.5;
  XCV_RETURN_IF_ERROR(ground_.Init(p, max_points));
  XCV_RETURN_IF_ERROR(trench_.Init(p, max_points));
  ground_points_.resize(static_cast<Eigen::Index>(max_points), 3);
  trench_points_.resize(static_cast<Eigen::Index>(max_points), 3);
  params_ = params;
  max_points_ = max_points;
  return Status::Ok();
}

TerrainFeatureStatus DigTaskExtractor::Extract(const Eigen::Ref<const TerrainPoints>& points,
                                               DigTask* out) noexcept {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  *out = DigTask{};
  out->task = TaskParams{nan, nan};
  if (max_points_ == 0 || static_cast<std::size_t>(points.rows()) > max_points_) {
    out->status = TerrainFeatureStatus::kInvalidInput;
    return out->status;
  }
  Eigen::Index ng = 0, nt = 0;
  for (Eigen::Index i = 0; i < points.rows(); ++i) {
    const double z = std::abs(points(i, 2));
    if (z <= params_.trench_half_width) {
      trench_points_.row(nt) << points(i, 0), points(i, 1), 0.0;
      ++nt;
    } else if (z >= params_.ground_z_min && z <= params_.ground_z_max) {
      ground_points_.row(ng) << points(i, 0), points(i, 1), 0.0;
      ++ng;
    } else if (!std::isfinite(z)) {  // counted by the extractor as non-finite
      ground_points_.row(ng) = points.row(i);
      ++ng;
    }
  }
  out->status = ground_.Extract(ground_points_.data(), static_cast<std::size_t>(ng), &out->ground);
  if (out->status != TerrainFeatureStatus::kOk) return out->status;
  TerrainFeatures trench;
  out->trench_status =
      trench_.Extract(trench_points_.data(), static_cast<std::size_t>(nt), &trench);
  out->trench_bins = trench_.profile_size();
  const int n = trench_.profile_size();
  if (n < params_.extractor.min_bins) {
    out->status = TerrainFeatureStatus::kTooFewPoints;
    return out->status;
  }
  TerrainSurface ramp = out->ground.surface;
  ramp.d = 0.0;
  auto below = [&](int i) { return ramp.Height(trench_.profile_x(i)) - trench_.profile_y(i); };
  double depth = -std::numeric_limits<double>::infinity();
  for (int i = 1; i + 1 < n; ++i) {
    const double held = std::min({below(i - 1), below(i), below(i + 1)});
    if (held > depth) {
      depth = held;
      out->trench_x = trench_.profile_x(i);
    }
  }
  out->task = TaskParams{out->ground.slope, std::max(0.0, depth)};
  return out->status;
}

}  // namespace xcv
