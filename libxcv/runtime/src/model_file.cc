#include "xcv/model_file.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <memory>

#include "xcv/kinematics.h"
#include "xcv/sha256.h"

namespace xcv {
namespace {

constexpr int kRolloutEvery = 100;
constexpr int kObserverSamples = 8;

Status Invalid(const std::string& field, const std::string& what) {
  return Status::Error(StatusCode::kInvalidArgument, field + ": " + what);
}

Status Corrupt(const std::string& field, const std::string& what) {
  return Status::Error(StatusCode::kCorrupt, field + ": " + what);
}

std::string Index(const std::string& path, std::size_t i) {
  return path + "[" + std::to_string(i) + "]";
}

std::string Num(double v) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.17g", v);
  return buf;
}

Json ProvenanceToJson(const Provenance& p) {
  return Json{{"tool", p.tool},
              {"tool_version", p.tool_version},
              {"created", p.created},
              {"description", p.description},
              {"training_data_digest", p.training_data_digest}};
}

Status ParseProvenance(const Json& j, const std::string& path, Provenance* p) {
  XCV_RETURN_IF_ERROR(CheckKnownKeys(
      j, path, {"tool", "tool_version", "created", "description", "training_data_digest"}));
  XCV_RETURN_IF_ERROR(GetString(j, path, "tool", &p->tool));
  XCV_RETURN_IF_ERROR(GetString(j, path, "tool_version", &p->tool_version));
  XCV_RETURN_IF_ERROR(GetString(j, path, "created", &p->created));
  XCV_RETURN_IF_ERROR(GetString(j, path, "description", &p->description));
  return GetString(j, path, "training_data_digest", &p->training_data_digest);
}

Json Array(const double* v, std::size_t n) {
  Json a = Json::array();
  for (std::size_t i = 0; i < n; ++i) a.push_back(v[i]);
  return a;
}

Json TestVectorsToJson(const Model& m) {
  Json mlp = Json::array();
  for (const auto& v : m.mlp_vectors) {
    mlp.push_back(Json{{"input", Array(v.input.data(), 3)}, {"output", Array(v.output.data(), 2)}});
  }
  const RolloutTestVector& r = m.rollout_vector;
  Json positions = Json::array();
  for (const Vec2& p : r.positions) positions.push_back(Array(p.data(), 2));
  Json force = Json::array();
  for (const auto& v : m.force_threshold_vectors) {
    force.push_back(Json{{"task", {v.task.slope, v.task.depth}}, {"threshold", v.threshold}});
  }
  Json observer = Json::array();
  for (const auto& v : m.observer_vector) {
    observer.push_back(Json{{"time", v.time},
                            {"theta", Array(v.theta.data(), 3)},
                            {"theta_d", Array(v.theta_d.data(), 3)},
                            {"pressure", Array(v.pressure.data(), 6)},
                            {"f_ext", Array(v.f_ext.data(), 3)}});
  }
  return Json{{"mlp", mlp},
              {"rollout",
               {{"task", {r.task.slope, r.task.depth}},
                {"start", Array(r.start.data(), 2)},
                {"every", r.every},
                {"positions", positions}}},
              {"force_threshold", force},
              {"observer", observer}};
}

Status GetNonEmptyArray(const Json& j, const std::string& path, const char* key, const Json** out) {
  XCV_RETURN_IF_ERROR(GetArray(j, path, key, out));
  if ((*out)->empty()) return Invalid(FieldPath(path, key), "empty");
  return Status::Ok();
}

Status ParseTestVectors(const Json& j, const std::string& path, Model* m) {
  XCV_RETURN_IF_ERROR(CheckKnownKeys(j, path, {"mlp", "rollout", "force_threshold", "observer"}));
  const Json* mlp = nullptr;
  XCV_RETURN_IF_ERROR(GetNonEmptyArray(j, path, "mlp", &mlp));
  m->mlp_vectors.clear();
  for (std::size_t i = 0; i < mlp->size(); ++i) {
    const std::string vp = Index(FieldPath(path, "mlp"), i);
    MlpTestVector v;
    XCV_RETURN_IF_ERROR(CheckKnownKeys((*mlp)[i], vp, {"input", "output"}));
    XCV_RETURN_IF_ERROR(GetVec3((*mlp)[i], vp, "input", &v.input));
    XCV_RETURN_IF_ERROR(GetVec2((*mlp)[i], vp, "output", &v.output));
    m->mlp_vectors.push_back(v);
  }

  const Json* roll = nullptr;
  const std::string rp = FieldPath(path, "rollout");
  XCV_RETURN_IF_ERROR(GetObject(j, path, "rollout", &roll));
  XCV_RETURN_IF_ERROR(CheckKnownKeys(*roll, rp, {"task", "start", "every", "positions"}));
  RolloutTestVector& r = m->rollout_vector;
  double task[2];
  XCV_RETURN_IF_ERROR(GetNumbers(*roll, rp, "task", 2, task));
  r.task = TaskParams{task[0], task[1]};
  XCV_RETURN_IF_ERROR(GetVec2(*roll, rp, "start", &r.start));
  long long every = 0;
  XCV_RETURN_IF_ERROR(GetInt(*roll, rp, "every", &every));
  if (every < 1 || every > kMaxPlanSteps) {
    return Invalid(rp + ".every", "must be in [1, " + std::to_string(kMaxPlanSteps) + "]");
  }
  r.every = static_cast<int>(every);
  const Json* pos = nullptr;
  XCV_RETURN_IF_ERROR(GetArray(*roll, rp, "positions", &pos));
  r.positions.clear();
  for (std::size_t i = 0; i < pos->size(); ++i) {
    Vec2 p;
    XCV_RETURN_IF_ERROR(ReadNumbers((*pos)[i], Index(rp + ".positions", i), 2, p.data()));
    r.positions.push_back(p);
  }

  const Json* force = nullptr;
  XCV_RETURN_IF_ERROR(GetNonEmptyArray(j, path, "force_threshold", &force));
  m->force_threshold_vectors.clear();
  for (std::size_t i = 0; i < force->size(); ++i) {
    const std::string vp = Index(FieldPath(path, "force_threshold"), i);
    ForceThresholdTestVector v;
    XCV_RETURN_IF_ERROR(CheckKnownKeys((*force)[i], vp, {"task", "threshold"}));
    double t[2];
    XCV_RETURN_IF_ERROR(GetNumbers((*force)[i], vp, "task", 2, t));
    v.task = TaskParams{t[0], t[1]};
    XCV_RETURN_IF_ERROR(GetNumber((*force)[i], vp, "threshold", &v.threshold));
    m->force_threshold_vectors.push_back(v);
  }

  const Json* obs = nullptr;
  XCV_RETURN_IF_ERROR(GetNonEmptyArray(j, path, "observer", &obs));
  m->observer_vector.clear();
  for (std::size_t i = 0; i < obs->size(); ++i) {
    const std::string vp = Index(FieldPath(path, "observer"), i);
    const Json& o = (*obs)[i];
    ObserverTestSample v;
    XCV_RETURN_IF_ERROR(CheckKnownKeys(o, vp, {"time", "theta", "theta_d", "pressure", "f_ext"}));
    XCV_RETURN_IF_ERROR(GetNumber(o, vp, "time", &v.time));
    XCV_RETURN_IF_ERROR(GetVec3(o, vp, "theta", &v.theta));
    XCV_RETURN_IF_ERROR(GetVec3(o, vp, "theta_d", &v.theta_d));
    XCV_RETURN_IF_ERROR(GetNumbers(o, vp, "pressure", 6, v.pressure.data()));
    XCV_RETURN_IF_ERROR(GetVec3(o, vp, "f_ext", &v.f_ext));
    m->observer_vector.push_back(v);
  }
  return Status::Ok();
}

bool Close(double got, double expected) {
  return std::abs(got - expected) <= kTestVectorTolerance * std::max(1.0, std::abs(expected));
}

Status Mismatch(const std::string& field, const char* what, double got, double expected) {
  return Corrupt(field,
                 std::string(what) + " gives " + Num(got) + ", the file expects " + Num(expected));
}

Status CheckTestVectors(const Model& m) {
  const std::string tp = "payload.test_vectors";
  if (m.mlp_vectors.empty()) return Invalid(tp + ".mlp", "empty");
  for (std::size_t i = 0; i < m.mlp_vectors.size(); ++i) {
    const MlpTestVector& v = m.mlp_vectors[i];
    const Vec2 got = m.trajectory.mlp.Forward(v.input);
    for (int k = 0; k < 2; ++k) {
      if (!Close(got[k], v.output[k])) {
        return Mismatch(Index(Index(tp + ".mlp", i) + ".output", static_cast<std::size_t>(k)),
                        "the network", got[k], v.output[k]);
      }
    }
  }

  const RolloutTestVector& r = m.rollout_vector;
  if (r.every < 1) return Invalid(tp + ".rollout.every", "must be >= 1");
  auto plan = std::make_unique<NominalPlan>();
  const DmpStatus st = m.trajectory.Rollout(r.task, r.start, plan.get());
  if (st != DmpStatus::kOk) {
    return Corrupt(tp + ".rollout", std::string("rollout failed (") + DmpStatusName(st) + ")");
  }
  const std::size_t expected = static_cast<std::size_t>(plan->steps / r.every) + 1;
  if (r.positions.size() != expected) {
    return Corrupt(tp + ".rollout.positions", "expected " + std::to_string(expected) +
                                                  " points for " + std::to_string(plan->steps) +
                                                  " steps every " + std::to_string(r.every) +
                                                  ", got " + std::to_string(r.positions.size()));
  }
  for (std::size_t i = 0; i < r.positions.size(); ++i) {
    const Vec2& got = plan->position[i * static_cast<std::size_t>(r.every)];
    for (int k = 0; k < 2; ++k) {
      if (!Close(got[k], r.positions[i][k])) {
        return Mismatch(Index(Index(tp + ".rollout.positions", i), static_cast<std::size_t>(k)),
                        "the rollout", got[k], r.positions[i][k]);
      }
    }
  }

  if (m.force_threshold_vectors.empty()) return Invalid(tp + ".force_threshold", "empty");
  for (std::size_t i = 0; i < m.force_threshold_vectors.size(); ++i) {
    const ForceThresholdTestVector& v = m.force_threshold_vectors[i];
    const double got = m.trajectory.force_threshold.Predict(v.task);
    if (!Close(got, v.threshold)) {
      return Mismatch(Index(tp + ".force_threshold", i) + ".threshold", "the threshold model", got,
                      v.threshold);
    }
  }

  if (m.observer_vector.empty()) return Invalid(tp + ".observer", "empty");
  std::unique_ptr<MomentumObserver> obs;
  XCV_RETURN_IF_ERROR(MomentumObserver::Create(m.machine, m.dynamics, m.observer, &obs)
                          .WithContext(tp + ".observer"));
  for (std::size_t i = 0; i < m.observer_vector.size(); ++i) {
    const ObserverTestSample& v = m.observer_vector[i];
    const std::string vp = Index(tp + ".observer", i);
    const ObserverStatus os = obs->Update(v.time, v.theta, v.theta_d, v.pressure);
    if (os != ObserverStatus::kOk && os != ObserverStatus::kStarted) {
      return Corrupt(
          vp, std::string("the observer rejects the sample (") + ObserverStatusName(os) + ")");
    }
    const Vec3& got = obs->output().f_ext;
    for (int k = 0; k < 3; ++k) {
      if (!Close(got[k], v.f_ext[k])) {
        return Mismatch(Index(vp + ".f_ext", static_cast<std::size_t>(k)), "the observer", got[k],
                        v.f_ext[k]);
      }
    }
  }
  return Status::Ok();
}

// Every value and consistency check after parsing, except the machine config's own validation
// (ParseMachineConfig), then the test vectors.
Status CheckContents(const Model& m) {
  XCV_RETURN_IF_ERROR(ValidateTrajectoryModel(m.trajectory, "payload.trajectory"));
  // Every dig ends at the common goal (a model with the goal out of reach passed every check,
  // and each plan's end faulted target_unreachable).
  if (!Kinematics(m.machine).ReachesAtSomeBucketAngle(m.trajectory.goal)) {
    return Invalid("payload.trajectory.goal.position",
                   "(" + Num(m.trajectory.goal.x()) + ", " + Num(m.trajectory.goal.y()) +
                       ") m: payload.machine reaches it at no bucket angle within its joint "
                       "limits");
  }
  XCV_RETURN_IF_ERROR(CheckDynamicsParams(m.dynamics, m.machine).WithContext("payload.dynamics"));
  std::string why;
  if (!m.observer.IsValid(&why)) {
    return Status::Error(StatusCode::kInvalidArgument, FieldPath("payload.observer", why));
  }
  const double dt = m.trajectory.dmp.dt;
  if (std::abs(m.observer.period - dt) > 1e-12 * dt) {
    return Invalid("payload.observer.period", Num(m.observer.period) +
                                                  " s differs from the DMP step "
                                                  "payload.trajectory.dmp.dt = " +
                                                  Num(dt) + " s (the observer runs every step)");
  }
  if (!m.dig_task.IsValid(&why)) {
    return Status::Error(StatusCode::kInvalidArgument, FieldPath("payload.dig_task", why));
  }
  if (!m.planner.IsValid(&why)) {
    return Status::Error(StatusCode::kInvalidArgument, FieldPath("payload.planner", why));
  }
  if (m.planner.max_sensor_age < dt) {
    return Invalid("payload.planner.max_sensor_age", Num(m.planner.max_sensor_age) +
                                                         " s is shorter than one DMP step "
                                                         "payload.trajectory.dmp.dt = " +
                                                         Num(dt) + " s");
  }
  // The observer must accept every pressure the machine's hydraulics reach: a cylinder stalled
  // at relief, or a chamber at tank pressure, would otherwise fault the planner
  // (kPressureOutOfRange) in a normal dig.
  const Hydraulics& h = m.machine.hydraulics;
  if (m.observer.max_pressure < h.main_relief_pressure) {
    return Invalid("payload.observer.max_pressure",
                   Num(m.observer.max_pressure) +
                       " Pa is below payload.machine.hydraulics.main_relief_pressure = " +
                       Num(h.main_relief_pressure) + " Pa (a cylinder at relief would fault)");
  }
  if (m.observer.min_pressure > h.tank_pressure) {
    return Invalid("payload.observer.min_pressure",
                   Num(m.observer.min_pressure) +
                       " Pa is above payload.machine.hydraulics.tank_pressure = " +
                       Num(h.tank_pressure) + " Pa (a chamber at tank pressure would fault)");
  }
  return CheckTestVectors(m);
}

Json PayloadToJson(const Model& m) {
  return Json{{"machine", MachineConfigToJson(m.machine)},
              {"trajectory", TrajectoryModelToJson(m.trajectory)},
              {"dynamics", DynamicsParamsToJson(m.dynamics)},
              {"observer", MomentumObserverOptionsToJson(m.observer)},
              {"dig_task", DigTaskParamsToJson(m.dig_task)},
              {"planner", PlannerParamsToJson(m.planner)},
              {"provenance", ProvenanceToJson(m.provenance)},
              {"test_vectors", TestVectorsToJson(m)}};
}

double Lerp(double lo, double hi, int i, int n) {
  return lo + (hi - lo) * static_cast<double>(i) / static_cast<double>(n - 1);
}

Status ComputeObserverVector(Model* model) {
  std::unique_ptr<MomentumObserver> obs;
  XCV_RETURN_IF_ERROR(
      MomentumObserver::Create(model->machine, model->dynamics, model->observer, &obs)
          .WithContext("test vectors: observer"));
  const Kinematics& kin = obs->kinematics();
  const JointLimits& l = model->machine.joint_limits;
  auto at = [&](double k) {
    auto lerp = [](const JointRange& r, double t) { return r.min + t * (r.max - r.min); };
    return kin.Absolute(Vec3(lerp(l.boom, 0.45 + 0.004 * k), lerp(l.arm, 0.5 - 0.003 * k),
                             lerp(l.bucket, 0.55 + 0.005 * k)));
  };
  const double dt = model->observer.period;
  const double relief = model->machine.hydraulics.main_relief_pressure;
  const double tank = model->machine.hydraulics.tank_pressure;
  model->observer_vector.clear();
  for (int k = 0; k < kObserverSamples; ++k) {
    ObserverTestSample v;
    const double kd = static_cast<double>(k);
    v.time = kd * dt;
    v.theta = at(kd);
    v.theta_d = (at(kd + 1.0) - at(kd)) / dt;
    for (int c = 0; c < 3; ++c) {
      const double cd = static_cast<double>(c);
      v.pressure[static_cast<std::size_t>(2 * c)] = relief * (0.2 + 0.1 * cd + 0.02 * kd);
      v.pressure[static_cast<std::size_t>(2 * c + 1)] = tank + relief * (0.05 + 0.01 * cd * kd);
    }
    const ObserverStatus st = obs->Update(v.time, v.theta, v.theta_d, v.pressure);
    if (st != ObserverStatus::kOk && st != ObserverStatus::kStarted) {
      // The pressures come from the machine's hydraulics: say so, with the observer's range.
      const std::string why =
          st != ObserverStatus::kPressureOutOfRange
              ? ""
              : ": the sample's pressures, from machine.hydraulics (main_relief_pressure " +
                    Num(relief) + " Pa, tank_pressure " + Num(tank) +
                    " Pa), are outside observer [min_pressure, max_pressure] = [" +
                    Num(model->observer.min_pressure) + ", " + Num(model->observer.max_pressure) +
                    "] Pa";
      return Invalid("test vectors: observer sample " + std::to_string(k),
                     std::string("rejected (") + ObserverStatusName(st) + ")" + why);
    }
    v.f_ext = obs->output().f_ext;
    model->observer_vector.push_back(v);
  }
  return Status::Ok();
}

}  // namespace

Status ComputeTestVectors(Model* model, int per_axis) {
  if (per_axis < 2) {
    return Status::Error(StatusCode::kInvalidArgument, "test vectors: per_axis must be >= 2");
  }
  XCV_RETURN_IF_ERROR(ValidateTrajectoryModel(model->trajectory, "trajectory"));
  const TaskRange& tr = model->trajectory.task_range;
  model->mlp_vectors.clear();
  for (int i = 0; i < per_axis; ++i) {
    for (int j = 0; j < per_axis; ++j) {
      for (int k = 0; k < per_axis; ++k) {
        MlpTestVector v;
        v.input = Vec3(Lerp(0.0, 1.0, i, per_axis), Lerp(tr.slope_min, tr.slope_max, j, per_axis),
                       Lerp(tr.depth_min, tr.depth_max, k, per_axis));
        v.output = model->trajectory.mlp.Forward(v.input);
        model->mlp_vectors.push_back(v);
      }
    }
  }
  RolloutTestVector& r = model->rollout_vector;
  r.task = TaskParams{0.5 * (tr.slope_min + tr.slope_max), 0.5 * (tr.depth_min + tr.depth_max)};
  r.start = model->trajectory.start_model.Predict(r.task);
  r.every = kRolloutEvery;
  auto plan = std::make_unique<NominalPlan>();
  const DmpStatus st = model->trajectory.Rollout(r.task, r.start, plan.get());
  if (st != DmpStatus::kOk) {
    return Status::Error(
        StatusCode::kInvalidArgument,
        std::string("test vectors: nominal rollout failed (") + DmpStatusName(st) + ")");
  }
  r.positions.clear();
  for (int k = 0; k <= plan->steps; k += r.every) {
    r.positions.push_back(plan->position[static_cast<std::size_t>(k)]);
  }
  model->force_threshold_vectors.clear();
  std::vector<TaskParams> tasks;
  for (int j = 0; j < per_axis; ++j) {
    for (int k = 0; k < per_axis; ++k) {
      tasks.push_back(TaskParams{Lerp(tr.slope_min, tr.slope_max, j, per_axis),
                                 Lerp(tr.depth_min, tr.depth_max, k, per_axis)});
    }
  }
  // Outside the trained range, where the floor may apply.
  tasks.push_back(TaskParams{tr.slope_min - 1.0, tr.depth_min - 2.0});
  tasks.push_back(TaskParams{tr.slope_max + 1.0, tr.depth_max + 2.0});
  for (const TaskParams& t : tasks) {
    model->force_threshold_vectors.push_back(
        ForceThresholdTestVector{t, model->trajectory.force_threshold.Predict(t)});
  }
  return ComputeObserverVector(model);
}

Status VerifyModel(const Model& model) {
  MachineConfig check;
  XCV_RETURN_IF_ERROR(
      ParseMachineConfig(MachineConfigToJson(model.machine), "payload.machine", &check));
  if (check != model.machine) {
    return Invalid("payload.machine", "does not survive its own serialisation");
  }
  return CheckContents(model);
}

std::string ModelPayloadDigest(const Model& model) {
  return Sha256Hex(DumpJson(PayloadToJson(model)));
}

std::string SerializeModel(const Model& model) {
  const Json payload = PayloadToJson(model);
  Json file{{"format", kModelFormat},
            {"version", kModelVersion},
            {"payload", payload},
            {"digest", {{"algorithm", "sha256"}, {"value", Sha256Hex(DumpJson(payload))}}}};
  return DumpJson(file, 1) + "\n";
}

Status ParseModel(const std::string& text, const std::string& source, Model* out) {
  Json file;
  XCV_RETURN_IF_ERROR(ParseJson(text, source, &file));
  Status st = [&]() -> Status {
    if (!file.is_object()) return Status::Error(StatusCode::kParseError, "expected an object");
    long long version = 0;
    std::string format;
    if (GetInt(file, "", "version", &version).ok() && version == 1 &&
        GetString(file, "", "format", &format).ok() && format == kModelFormat) {
      return Status::Error(StatusCode::kUnsupported,
                           "version: 1 is the first model format, without force threshold, "
                           "dynamics, observer and planner sections; this build reads versions " +
                               std::to_string(kOldestModelVersion) + " to " +
                               std::to_string(kModelVersion) +
                               ": re-export the model with xcv-export");
    }
    XCV_RETURN_IF_ERROR(CheckFormat(file, kModelFormat));
    XCV_RETURN_IF_ERROR(GetInt(file, "", "version", &version));
    if (version < kOldestModelVersion || version > kModelVersion) {
      return Status::Error(
          StatusCode::kUnsupported,
          "version: " + std::to_string(version) + " is not supported (this build reads versions " +
              std::to_string(kOldestModelVersion) + " to " + std::to_string(kModelVersion) +
              (version > kModelVersion ? "; the file is newer than this build)" : ")"));
    }
    const bool v2 = version == 2;
    XCV_RETURN_IF_ERROR(CheckKnownKeys(file, "", {"format", "version", "payload", "digest"}));
    const Json* payload = nullptr;
    XCV_RETURN_IF_ERROR(GetObject(file, "", "payload", &payload));
    const Json* digest = nullptr;
    XCV_RETURN_IF_ERROR(GetObject(file, "", "digest", &digest));
    XCV_RETURN_IF_ERROR(CheckKnownKeys(*digest, "digest", {"algorithm", "value"}));
    std::string algorithm, value;
    XCV_RETURN_IF_ERROR(GetString(*digest, "digest", "algorithm", &algorithm));
    XCV_RETURN_IF_ERROR(GetString(*digest, "digest", "value", &value));
    if (algorithm != "sha256") {
      return Status::Error(StatusCode::kUnsupported,
                           "digest.algorithm: \"" + algorithm + "\" (expected sha256)");
    }
    const std::string actual = Sha256Hex(DumpJson(*payload));
    if (actual != value) {
      return Status::Error(StatusCode::kCorrupt,
                           "digest.value: the payload's sha256 is " + actual + ", the file says " +
                               value + " (the file was changed or damaged after it was written)");
    }
    const std::string pp = "payload";
    XCV_RETURN_IF_ERROR(CheckKnownKeys(*payload, pp,
                                       {"machine", "trajectory", "dynamics", "observer", "dig_task",
                                        "planner", "provenance", "test_vectors"}));
    if (v2 && payload->contains("dig_task")) {
      return Status::Error(StatusCode::kInvalidArgument,
                           FieldPath(pp, "dig_task") + ": unknown field (new in version 3)");
    }
    Model m;
    const Json* section = nullptr;
    XCV_RETURN_IF_ERROR(GetObject(*payload, pp, "machine", &section));
    XCV_RETURN_IF_ERROR(ParseMachineConfig(*section, "payload.machine", &m.machine));
    XCV_RETURN_IF_ERROR(GetObject(*payload, pp, "trajectory", &section));
    XCV_RETURN_IF_ERROR(ParseTrajectoryModel(*section, "payload.trajectory", &m.trajectory));
    XCV_RETURN_IF_ERROR(GetObject(*payload, pp, "dynamics", &section));
    std::optional<MachineConfig> identified_on;  // a dynamics file's record, not a model's
    XCV_RETURN_IF_ERROR(
        ParseDynamicsParams(*section, "payload.dynamics", &m.dynamics, &identified_on));
    if (identified_on) {
      return Status::Error(StatusCode::kInvalidArgument,
                           "payload.dynamics.machine: not part of a model (its machine is "
                           "payload.machine)");
    }
    XCV_RETURN_IF_ERROR(GetObject(*payload, pp, "observer", &section));
    XCV_RETURN_IF_ERROR(ParseMomentumObserverOptions(
        *section, "payload.observer", &m.observer,
        v2 ? ObserverJsonForm::kV2 : ObserverJsonForm::kWithDiscretisation));
    if (!v2) {  // v2: DigTaskParams' defaults, what xcv-train used before v3
      XCV_RETURN_IF_ERROR(GetObject(*payload, pp, "dig_task", &section));
      XCV_RETURN_IF_ERROR(ParseDigTaskParams(*section, "payload.dig_task", &m.dig_task));
    }
    XCV_RETURN_IF_ERROR(GetObject(*payload, pp, "planner", &section));
    XCV_RETURN_IF_ERROR(ParsePlannerParams(*section, "payload.planner", &m.planner));
    XCV_RETURN_IF_ERROR(GetObject(*payload, pp, "provenance", &section));
    XCV_RETURN_IF_ERROR(ParseProvenance(*section, "payload.provenance", &m.provenance));
    XCV_RETURN_IF_ERROR(GetObject(*payload, pp, "test_vectors", &section));
    XCV_RETURN_IF_ERROR(ParseTestVectors(*section, "payload.test_vectors", &m));
    XCV_RETURN_IF_ERROR(CheckContents(m));
    *out = std::move(m);
    return Status::Ok();
  }();
  return st.WithContext(source);
}

}  // namespace xcv
