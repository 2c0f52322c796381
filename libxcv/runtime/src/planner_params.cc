#include "xcv/planner_params.h"

#include <cmath>

namespace xcv {

bool PlannerParams::IsValid(std::string* why) const {
  auto fail = [why](const std::string& msg) {
    if (why != nullptr) *why = msg;
    return false;
  };
  if (!std::isfinite(retreat_factor) || !(retreat_factor > 1.0)) {
    return fail("retreat_factor: must be finite and > 1");
  }
  if (!std::isfinite(max_sensor_age) || !(max_sensor_age > 0.0) || max_sensor_age > 1.0) {
    return fail("max_sensor_age: must be in (0, 1] s");
  }
  if (!std::isfinite(max_bucket_rate) || max_bucket_rate < 0.0 ||
      max_bucket_rate > kMaxBucketRate) {
    return fail("max_bucket_rate: must be in [0, 10] rad/s (0: no limit)");
  }
  if (!std::isfinite(force_lead) || force_lead < 0.0 || force_lead > 1.0) {
    return fail("force_lead: must be in [0, 1] s");
  }
  if (!std::isfinite(force_lead_filter) || force_lead_filter < 0.0 || force_lead_filter > 1.0) {
    return fail("force_lead_filter: must be in [0, 1] s");
  }
  if (!std::isfinite(force_blend) || force_blend < 0.0 || force_blend > 1.0) {
    return fail("force_blend: must be in [0, 1]");
  }
  if (!std::isfinite(modulation_onset) || modulation_onset < 0.5 || modulation_onset > 1.0) {
    return fail("modulation_onset: must be in [0.5, 1]");
  }
  if (!std::isfinite(recovery_time) || recovery_time < 0.0 || recovery_time > 10.0 ||
      (recovery_time > 0.0 && recovery_time < 0.05)) {
    return fail("recovery_time: must be 0 (off) or in [0.05, 10] s");
  }
  if (!std::isfinite(recovery_band) || recovery_band < 0.0 ||
      recovery_band > modulation_onset) {
    return fail(
        "recovery_band: must be in [0, modulation_onset = " + Json(modulation_onset).dump() + "]");
  }
  if (!std::isfinite(min_cut_area) || min_cut_area < 0.0 || min_cut_area > 10.0 ||
      (min_cut_area > 0.0 && min_cut_area < 0.1)) {
    return fail("min_cut_area: must be 0 (off) or in [0.1, 10] m^2");
  }
  if (!std::isfinite(tracking_relief) || tracking_relief < 0.0 || tracking_relief > 1.0 ||
      (tracking_relief > 0.0 && tracking_relief < 0.02)) {
    return fail("tracking_relief: must be 0 (off) or in [0.02, 1] s");
  }
  return true;
}

Status ParsePlannerParams(const Json& j, const std::string& path, PlannerParams* out) {
  if (!j.is_object()) {
    return Status::Error(StatusCode::kInvalidArgument, path + ": expected an object");
  }
  XCV_RETURN_IF_ERROR(
      CheckKnownKeys(j, path,
                     {"modulation", "retreat_factor", "max_sensor_age", "max_bucket_rate",
                      "force_lead", "force_lead_filter", "force_blend", "modulation_onset",
                      "recovery_time", "recovery_band", "min_cut_area", "tracking_relief"}));
  PlannerParams p;
  // Files written before the lead, the blend, the onset, the recovery, the cut area and the
  // tracking relief: the paper's planner (the lead's filter and the recovery band keep their
  // defaults; min_cut_area's default is already 0).
  p.force_lead = 0.0;
  p.force_blend = 0.0;
  p.modulation_onset = 1.0;
  p.recovery_time = 0.0;
  p.tracking_relief = 0.0;
  XCV_RETURN_IF_ERROR(GetBool(j, path, "modulation", &p.modulation));
  XCV_RETURN_IF_ERROR(GetNumber(j, path, "retreat_factor", &p.retreat_factor));
  XCV_RETURN_IF_ERROR(GetNumber(j, path, "max_sensor_age", &p.max_sensor_age));
  XCV_RETURN_IF_ERROR(GetNumber(j, path, "max_bucket_rate", &p.max_bucket_rate));
  XCV_RETURN_IF_ERROR(GetOptionalNumber(j, path, "force_lead", &p.force_lead));
  XCV_RETURN_IF_ERROR(GetOptionalNumber(j, path, "force_lead_filter", &p.force_lead_filter));
  XCV_RETURN_IF_ERROR(GetOptionalNumber(j, path, "force_blend", &p.force_blend));
  XCV_RETURN_IF_ERROR(GetOptionalNumber(j, path, "modulation_onset", &p.modulation_onset));
  XCV_RETURN_IF_ERROR(GetOptionalNumber(j, path, "recovery_time", &p.recovery_time));
  XCV_RETURN_IF_ERROR(GetOptionalNumber(j, path, "recovery_band", &p.recovery_band));
  XCV_RETURN_IF_ERROR(GetOptionalNumber(j, path, "min_cut_area", &p.min_cut_area));
  XCV_RETURN_IF_ERROR(GetOptionalNumber(j, path, "tracking_relief", &p.tracking_relief));
  std::string why;
  if (!p.IsValid(&why)) return Status::Error(StatusCode::kInvalidArgument, FieldPath(path, why));
  *out = p;
  return Status::Ok();
}

Json PlannerParamsToJson(const PlannerParams& p) {
  return Json{{"modulation", p.modulation},
              {"retreat_factor", p.retreat_factor},
              {"max_sensor_age", p.max_sensor_age},
              {"max_bucket_rate", p.max_bucket_rate},
              {"force_lead", p.force_lead},
              {"force_lead_filter", p.force_lead_filter},
              {"force_blend", p.force_blend},
              {"modulation_onset", p.modulation_onset},
              {"recovery_time", p.recovery_time},
              {"recovery_band", p.recovery_band},
              {"min_cut_area", p.min_cut_area},
              {"tracking_relief", p.tracking_relief}};
}

}  // namespace xcv
