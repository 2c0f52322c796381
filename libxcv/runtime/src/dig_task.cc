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
  if (!(std::isfinite(trench_half_width) && trench_half_width > 0.0 &&
        trench_half_width < ground_z_min)) {
    return fail("trench_half_width: must be finite, > 0 and < ground_z_min");
  }
  if (!(std::isfinite(ground_z_max) && ground_z_min < ground_z_max)) {
    return fail("ground_z_max: must be finite and > ground_z_min");
  }
  TerrainFeatureParams p = extractor;
  p.z_min = -1.0;
  p.z_max = 1.0;
  std::string sub;
  if (!p.IsValid(&sub)) {
    // TerrainFeatureParams names its fields "terrain_features.<field>"; here they are
    // "extractor.<field>" (the model file's payload.dig_task.extractor).
    const std::string prefix = "terrain_features.";
    if (sub.rfind(prefix, 0) == 0) sub.erase(0, prefix.size());
    if (why != nullptr) *why = "extractor." + sub;
    return false;
  }
  return true;
}

namespace {

// The fields of DigTaskParams in the model file, in order: D(member) for doubles, I(member) for
// ints, B(member) for bools. The bands first, then the extractor's settings without z_min /
// z_max (the bands replace them). A new TerrainFeatureParams field must be added here.
#define XCV_DIG_TASK_BANDS(D) D(trench_half_width) D(ground_z_min) D(ground_z_max)
#define XCV_DIG_TASK_EXTRACTOR(D, I, B)                                                            \
  D(x_min)                                                                                         \
  D(x_max)                                                                                         \
  D(y_min) D(y_max) B(ray_binning) D(sensor_x) D(sensor_y) D(bin_angle) D(bin_width)               \
      I(min_points_per_bin) D(min_bin_fraction) I(bin_weight_cap) I(min_roi_points) I(min_bins)    \
          D(min_profile_extent) D(max_non_finite_fraction) D(min_ramp_length)                      \
              D(min_plateau_length) B(pit_on_ramp) D(pit_margin) D(pit_sigma_min) D(pit_sigma_max) \
                  D(depth_prior) D(breakpoint_penalty) D(ramp_grid_step) D(pit_center_grid_step)   \
                      I(pit_sigma_grid_count) I(starts) D(tukey_c) D(min_residual_scale)           \
                          D(comparison_scale_min) I(max_irls_iterations) I(max_lm_iterations)      \
                              I(max_lm_trials)

// Number of entries of DigTaskNumbers.
#define XCV_ONE(m) +1
constexpr std::size_t kDigTaskNumberCount =
    0 XCV_DIG_TASK_BANDS(XCV_ONE) XCV_DIG_TASK_EXTRACTOR(XCV_ONE, XCV_ONE, XCV_ONE);
#undef XCV_ONE

Status Invalid(const std::string& field, const std::string& what) {
  return Status::Error(StatusCode::kInvalidArgument, field + ": " + what);
}

Status Validated(const DigTaskParams& p, const std::string& path, DigTaskParams* out) {
  std::string why;
  if (!p.IsValid(&why)) return Status::Error(StatusCode::kInvalidArgument, FieldPath(path, why));
  *out = p;
  return Status::Ok();
}

Status ToInt(long long v, const std::string& field, int* out) {
  if (v < -1000000000LL || v > 1000000000LL) return Invalid(field, "out of range");
  *out = static_cast<int>(v);
  return Status::Ok();
}

}  // namespace

Status ParseDigTaskParams(const Json& j, const std::string& path, DigTaskParams* out) {
  if (!j.is_object()) return Invalid(path, "expected an object");
#define XCV_KEY(m) #m,
  XCV_RETURN_IF_ERROR(CheckKnownKeys(j, path, {XCV_DIG_TASK_BANDS(XCV_KEY) "extractor"}));
  const Json* ex = nullptr;
  XCV_RETURN_IF_ERROR(GetObject(j, path, "extractor", &ex));
  const std::string ep = FieldPath(path, "extractor");
  XCV_RETURN_IF_ERROR(CheckKnownKeys(*ex, ep, {XCV_DIG_TASK_EXTRACTOR(XCV_KEY, XCV_KEY, XCV_KEY)}));
#undef XCV_KEY
  DigTaskParams p;
  long long i = 0;
#define XCV_BAND(m) XCV_RETURN_IF_ERROR(GetNumber(j, path, #m, &p.m));
  XCV_DIG_TASK_BANDS(XCV_BAND)
#undef XCV_BAND
#define XCV_D(m) XCV_RETURN_IF_ERROR(GetNumber(*ex, ep, #m, &p.extractor.m));
#define XCV_I(m)                                \
  XCV_RETURN_IF_ERROR(GetInt(*ex, ep, #m, &i)); \
  XCV_RETURN_IF_ERROR(ToInt(i, FieldPath(ep, #m), &p.extractor.m));
#define XCV_B(m) XCV_RETURN_IF_ERROR(GetBool(*ex, ep, #m, &p.extractor.m));
  XCV_DIG_TASK_EXTRACTOR(XCV_D, XCV_I, XCV_B)
#undef XCV_D
#undef XCV_I
#undef XCV_B
  return Validated(p, path, out);
}

Json DigTaskParamsToJson(const DigTaskParams& p) {
  Json j = Json::object();
  Json ex = Json::object();
#define XCV_BAND(m) j[#m] = p.m;
#define XCV_FIELD(m) ex[#m] = p.extractor.m;
  XCV_DIG_TASK_BANDS(XCV_BAND)
  XCV_DIG_TASK_EXTRACTOR(XCV_FIELD, XCV_FIELD, XCV_FIELD)
#undef XCV_BAND
#undef XCV_FIELD
  j["extractor"] = ex;
  return j;
}

std::vector<std::string> DigTaskNumberNames() {
  std::vector<std::string> names;
#define XCV_BAND(m) names.emplace_back(#m);
#define XCV_FIELD(m) names.emplace_back("extractor." #m);
  XCV_DIG_TASK_BANDS(XCV_BAND)
  XCV_DIG_TASK_EXTRACTOR(XCV_FIELD, XCV_FIELD, XCV_FIELD)
#undef XCV_BAND
#undef XCV_FIELD
  return names;
}

std::vector<double> DigTaskNumbers(const DigTaskParams& p) {
  std::vector<double> v;
#define XCV_BAND(m) v.push_back(p.m);
#define XCV_D(m) v.push_back(p.extractor.m);
#define XCV_I(m) v.push_back(static_cast<double>(p.extractor.m));
#define XCV_B(m) v.push_back(p.extractor.m ? 1.0 : 0.0);
  XCV_DIG_TASK_BANDS(XCV_BAND)
  XCV_DIG_TASK_EXTRACTOR(XCV_D, XCV_I, XCV_B)
#undef XCV_BAND
#undef XCV_D
#undef XCV_I
#undef XCV_B
  return v;
}

Status DigTaskParamsFromNumbers(const double* v, std::size_t n, const std::string& path,
                                DigTaskParams* out) {
  if (n != kDigTaskNumberCount || (n > 0 && v == nullptr)) {
    return Invalid(path, "expected " + std::to_string(kDigTaskNumberCount) +
                             " numbers, the data has " + std::to_string(n));
  }
  DigTaskParams p;
  std::size_t k = 0;
  const std::string ep = FieldPath(path, "extractor");
  auto integral = [&](const char* name, double x) -> Status {
    if (!(x == std::floor(x)) || std::abs(x) > 1e9) {
      return Invalid(FieldPath(ep, name), "expected an integer");
    }
    return Status::Ok();
  };
#define XCV_BAND(m) p.m = v[k++];
#define XCV_D(m) p.extractor.m = v[k++];
#define XCV_I(m)                           \
  XCV_RETURN_IF_ERROR(integral(#m, v[k])); \
  p.extractor.m = static_cast<int>(v[k++]);
#define XCV_B(m)                                                                        \
  if (v[k] != 0.0 && v[k] != 1.0) return Invalid(FieldPath(ep, #m), "expected 0 or 1"); \
  p.extractor.m = v[k++] == 1.0;
  XCV_DIG_TASK_BANDS(XCV_BAND)
  XCV_DIG_TASK_EXTRACTOR(XCV_D, XCV_I, XCV_B)
#undef XCV_BAND
#undef XCV_D
#undef XCV_I
#undef XCV_B
  return Validated(p, path, out);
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
