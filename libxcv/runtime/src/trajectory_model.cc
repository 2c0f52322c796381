#include "xcv/trajectory_model.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <string>

#include "xcv/machine_config.h"

namespace xcv {

bool ForceThresholdModel::IsValid(std::string* why) const {
  for (int i = 0; i < 3; ++i) {
    if (!(std::abs(coefficients(i)) <= kMaxCoefficient)) {  // NaN fails too
      if (why != nullptr) {
        *why = "coefficients[" + std::to_string(i) + "]: must be finite and within +-1e9";
      }
      return false;
    }
  }
  if (!(min > 0.0 && min <= kMaxCoefficient)) {
    if (why != nullptr) *why = "min: must be finite and in (0, 1e9] [N]";
    return false;
  }
  return true;
}

DmpStatus TrajectoryModel::Rollout(const TaskParams& t, const Vec2& start,
                                   NominalPlan* plan) const noexcept {
  plan->steps = 0;
  if (!std::isfinite(t.slope) || !std::isfinite(t.depth)) return DmpStatus::kNotFinite;
  const int steps = dmp.NominalSteps();
  if (steps < 1 || steps > kMaxPlanSteps) return DmpStatus::kInvalidParams;
  Dmp2 d;
  const DmpStatus st = d.Reset(dmp, start, goal);
  if (st != DmpStatus::kOk) return st;
  plan->position[0] = d.position();
  plan->velocity[0] = d.velocity();
  plan->phase[0] = d.phase();
  const Vec2 no_coupling = Vec2::Zero();
  for (int k = 1; k <= steps; ++k) {
    const DmpStatus s = d.Step(Shaping(d.NextMidPhase(), t), no_coupling);
    if (s != DmpStatus::kOk) return s;
    const auto i = static_cast<std::size_t>(k);
    plan->position[i] = d.position();
    plan->velocity[i] = d.velocity();
    plan->phase[i] = d.phase();
  }
  plan->steps = steps;
  return DmpStatus::kOk;
}

double BucketSchedule::Predict(double u, const TaskParams& t) const noexcept {
  if (knots < 2 || knots > kMaxBucketKnots || std::isnan(u)) {
    return std::numeric_limits<double>::quiet_NaN();
  }
  const double x = std::clamp(u, 0.0, 1.0) * (knots - 1);
  const int i = std::min(static_cast<int>(x), knots - 2);
  const double w = x - i;
  const Vec3 a(1.0, t.slope, t.depth);
  return (1.0 - w) * coefficients.row(i).dot(a) + w * coefficients.row(i + 1).dot(a);
}

namespace {

// Member "description" of a section: required, a string (text for the reader; not kept, the
// writer writes its own).
Status CheckDescription(const Json& section, const std::string& path) {
  std::string text;
  return GetString(section, path, "description", &text);
}

}  // namespace

Status ParseTrajectoryModel(const Json& j, const std::string& path, TrajectoryModel* out) {
  XCV_RETURN_IF_ERROR(CheckKnownKeys(
      j, path,
      {"dmp", "goal", "task_range", "start_model", "force_threshold", "mlp", "bucket_schedule"}));
  TrajectoryModel m;
  const Json* dmp = nullptr;
  const std::string dp = FieldPath(path, "dmp");
  XCV_RETURN_IF_ERROR(GetObject(j, path, "dmp", &dmp));
  XCV_RETURN_IF_ERROR(CheckKnownKeys(
      *dmp, dp, {"tau", "dt", "alpha_y", "beta_y", "alpha_s", "c1", "c2", "coupling_rate_filter"}));
  XCV_RETURN_IF_ERROR(GetNumber(*dmp, dp, "tau", &m.dmp.tau));
  XCV_RETURN_IF_ERROR(GetNumber(*dmp, dp, "dt", &m.dmp.dt));
  XCV_RETURN_IF_ERROR(GetNumber(*dmp, dp, "alpha_y", &m.dmp.alpha_y));
  XCV_RETURN_IF_ERROR(GetNumber(*dmp, dp, "beta_y", &m.dmp.beta_y));
  XCV_RETURN_IF_ERROR(GetNumber(*dmp, dp, "alpha_s", &m.dmp.alpha_s));
  XCV_RETURN_IF_ERROR(GetNumber(*dmp, dp, "c1", &m.dmp.c1));
  XCV_RETURN_IF_ERROR(GetNumber(*dmp, dp, "c2", &m.dmp.c2));
  XCV_RETURN_IF_ERROR(GetNumber(*dmp, dp, "coupling_rate_filter", &m.dmp.coupling_rate_filter));

  const Json* goal = nullptr;
  const std::string gp = FieldPath(path, "goal");
  XCV_RETURN_IF_ERROR(GetObject(j, path, "goal", &goal));
  XCV_RETURN_IF_ERROR(CheckKnownKeys(*goal, gp, {"position", "radius"}));
  XCV_RETURN_IF_ERROR(GetVec2(*goal, gp, "position", &m.goal));
  XCV_RETURN_IF_ERROR(GetNumber(*goal, gp, "radius", &m.goal_radius));

  const Json* range = nullptr;
  const std::string rp = FieldPath(path, "task_range");
  XCV_RETURN_IF_ERROR(GetObject(j, path, "task_range", &range));
  XCV_RETURN_IF_ERROR(CheckKnownKeys(*range, rp, {"slope", "depth"}));
  double slope[2], depth[2];
  XCV_RETURN_IF_ERROR(GetNumbers(*range, rp, "slope", 2, slope));
  XCV_RETURN_IF_ERROR(GetNumbers(*range, rp, "depth", 2, depth));
  m.task_range = TaskRange{slope[0], slope[1], depth[0], depth[1]};

  const Json* start = nullptr;
  const std::string sp = FieldPath(path, "start_model");
  XCV_RETURN_IF_ERROR(GetObject(j, path, "start_model", &start));
  XCV_RETURN_IF_ERROR(CheckKnownKeys(*start, sp, {"description", "coefficients"}));
  XCV_RETURN_IF_ERROR(CheckDescription(*start, sp));
  const Json* coeff = nullptr;
  XCV_RETURN_IF_ERROR(GetArray(*start, sp, "coefficients", &coeff));
  if (coeff->size() != 2) {
    return Status::Error(StatusCode::kInvalidArgument,
                         sp + ".coefficients: expected 2 rows (x, y) of 3 numbers");
  }
  for (std::size_t r = 0; r < 2; ++r) {
    double row[3];
    XCV_RETURN_IF_ERROR(
        ReadNumbers((*coeff)[r], sp + ".coefficients[" + std::to_string(r) + "]", 3, row));
    for (int c = 0; c < 3; ++c) m.start_model.coefficients(static_cast<int>(r), c) = row[c];
  }

  const Json* force = nullptr;
  const std::string fp = FieldPath(path, "force_threshold");
  XCV_RETURN_IF_ERROR(GetObject(j, path, "force_threshold", &force));
  XCV_RETURN_IF_ERROR(CheckKnownKeys(*force, fp, {"description", "coefficients", "min"}));
  XCV_RETURN_IF_ERROR(CheckDescription(*force, fp));
  double fc[3];
  XCV_RETURN_IF_ERROR(GetNumbers(*force, fp, "coefficients", 3, fc));
  m.force_threshold.coefficients = Eigen::Matrix<double, 1, 3>(fc[0], fc[1], fc[2]);
  XCV_RETURN_IF_ERROR(GetNumber(*force, fp, "min", &m.force_threshold.min));

  const Json* mlp = nullptr;
  XCV_RETURN_IF_ERROR(GetObject(j, path, "mlp", &mlp));
  XCV_RETURN_IF_ERROR(ParseMlp(*mlp, FieldPath(path, "mlp"), &m.mlp));

  if (j.contains("bucket_schedule")) {
    const Json* bucket = nullptr;
    const std::string bp = FieldPath(path, "bucket_schedule");
    XCV_RETURN_IF_ERROR(GetObject(j, path, "bucket_schedule", &bucket));
    XCV_RETURN_IF_ERROR(CheckKnownKeys(*bucket, bp, {"description", "coefficients"}));
    XCV_RETURN_IF_ERROR(CheckDescription(*bucket, bp));
    const Json* rows = nullptr;
    XCV_RETURN_IF_ERROR(GetArray(*bucket, bp, "coefficients", &rows));
    if (rows->size() < 2 || rows->size() > static_cast<std::size_t>(kMaxBucketKnots)) {
      return Status::Error(StatusCode::kInvalidArgument,
                           bp + ".coefficients: expected 2 to " + std::to_string(kMaxBucketKnots) +
                               " rows of 3 numbers, got " + std::to_string(rows->size()));
    }
    m.bucket_schedule.knots = static_cast<int>(rows->size());
    for (std::size_t r = 0; r < rows->size(); ++r) {
      double row[3];
      XCV_RETURN_IF_ERROR(
          ReadNumbers((*rows)[r], bp + ".coefficients[" + std::to_string(r) + "]", 3, row));
      for (int c = 0; c < 3; ++c) m.bucket_schedule.coefficients(static_cast<int>(r), c) = row[c];
    }
  }
  XCV_RETURN_IF_ERROR(ValidateTrajectoryModel(m, path));
  *out = m;
  return Status::Ok();
}

Status ValidateTrajectoryModel(const TrajectoryModel& m, const std::string& path) {
  auto invalid = [&path](const std::string& field, const std::string& what) {
    return Status::Error(StatusCode::kInvalidArgument, FieldPath(path, field) + what);
  };
  std::string why;
  if (!m.dmp.IsValid(&why)) return invalid(why, "");
  if (m.dmp.NominalSteps() > kMaxPlanSteps) {
    char why_steps[96];
    std::snprintf(why_steps, sizeof why_steps,
                  ": must be at most %g s (the planner's %d steps of dmp.dt)",
                  kMaxPlanSteps * m.dmp.dt, kMaxPlanSteps);
    return invalid("dmp.tau", why_steps);
  }
  // Finite is not enough: a start model with a coefficient of 1e19 passed every check and only
  // showed as start_unreachable at the machine. Lengths within the machine config's plausibility
  // bound (kMachineMaxLength), attitudes within two turns.
  const auto within = [](const auto& v, double bound) {
    return v.allFinite() && v.cwiseAbs().maxCoeff() <= bound;
  };
  const std::string metres = std::to_string(static_cast<int>(kMachineMaxLength)) + " m";
  const std::string bound = " (plausibility bound)";
  if (!within(m.goal, kMachineMaxLength)) {
    return invalid("goal.position", ": must be within +-" + metres + bound);
  }
  if (!std::isfinite(m.goal_radius) || !(m.goal_radius > 0.0) ||
      m.goal_radius > kMachineMaxLength) {
    return invalid("goal.radius", ": must be in (0, " + metres + "]" + bound);
  }
  const TaskRange& r = m.task_range;
  if (!within(Vec2(r.slope_min, r.slope_max), 0.5 * kPi) ||
      !within(Vec2(r.depth_min, r.depth_max), kMachineMaxLength)) {
    return invalid("task_range",
                   ": slopes must be within +-pi/2 rad and depths within +-" + metres + bound);
  }
  if (r.slope_min > r.slope_max || r.depth_min > r.depth_max) {
    return invalid("task_range", ": min must be <= max");
  }
  if (!within(m.start_model.coefficients, kMachineMaxLength)) {
    return invalid("start_model.coefficients",
                   ": must be within +-" + metres + " per unit of (1, slope, depth)" + bound);
  }
  if (!m.force_threshold.IsValid(&why)) return invalid("force_threshold." + why, "");
  if (!m.mlp.IsValid(&why)) return invalid(why, "");
  const BucketSchedule& b = m.bucket_schedule;
  if (b.knots != 0 && (b.knots < 2 || b.knots > kMaxBucketKnots)) {
    return invalid("bucket_schedule.coefficients",
                   ": expected 0 or 2 to " + std::to_string(kMaxBucketKnots) + " knots");
  }
  // (An empty block has no maxCoeff: Eigen asserts in a build without NDEBUG.)
  if (b.knots > 0 && !within(b.coefficients.topRows(b.knots), 4.0 * kPi)) {
    return invalid("bucket_schedule.coefficients",
                   ": must be within +-4 pi rad per unit of (1, slope, depth)" + bound);
  }
  return Status::Ok();
}

Json TrajectoryModelToJson(const TrajectoryModel& m) {
  const auto& c = m.start_model.coefficients;
  const auto& f = m.force_threshold.coefficients;
  Json j{{"dmp",
          {{"tau", m.dmp.tau},
           {"dt", m.dmp.dt},
           {"alpha_y", m.dmp.alpha_y},
           {"beta_y", m.dmp.beta_y},
           {"alpha_s", m.dmp.alpha_s},
           {"c1", m.dmp.c1},
           {"c2", m.dmp.c2},
           {"coupling_rate_filter", m.dmp.coupling_rate_filter}}},
         {"goal", {{"position", {m.goal.x(), m.goal.y()}}, {"radius", m.goal_radius}}},
         {"task_range",
          {{"slope", {m.task_range.slope_min, m.task_range.slope_max}},
           {"depth", {m.task_range.depth_min, m.task_range.depth_max}}}},
         {"start_model",
          {{"description", "p0 = C (1, slope, depth)"},
           {"coefficients", {{c(0, 0), c(0, 1), c(0, 2)}, {c(1, 0), c(1, 1), c(1, 2)}}}}},
         {"force_threshold",
          {{"description", "F_th = max(min, c (1, slope, depth)) [N]"},
           {"coefficients", {f(0, 0), f(0, 1), f(0, 2)}},
           {"min", m.force_threshold.min}}},
         {"mlp", MlpToJson(m.mlp)}};
  const BucketSchedule& b = m.bucket_schedule;
  if (!b.empty()) {
    Json rows = Json::array();
    for (int k = 0; k < b.knots; ++k) {
      rows.push_back({b.coefficients(k, 0), b.coefficients(k, 1), b.coefficients(k, 2)});
    }
    j["bucket_schedule"] = {
        {"description", "phi - th2 [rad] at u = k / (knots - 1) of the dig: c_k (1, slope, depth)"},
        {"coefficients", std::move(rows)}};
  }
  return j;
}

}  // namespace xcv
