#include "xcv/offline/model_draft.h"

#include <cmath>
#include <cstdio>
#include <ctime>
#include <string>

#include "xcv/sha256.h"

namespace xcv::offline {

std::string UtcNow() {
  const std::time_t now = std::time(nullptr);
  std::tm utc{};
  gmtime_r(&now, &utc);
  char buf[32];
  std::strftime(buf, sizeof(buf), "%Y-%m-%dT%H:%M:%SZ", &utc);
  return buf;
}

void SetPriorDynamics(const MachineConfig& machine, Model* model) {
  model->dynamics = DynamicsParamsFromPriors(machine);
  DynamicsProvenance& p = model->dynamics.provenance;
  p.tool = model->provenance.tool;
  p.tool_version = model->provenance.tool_version;
  p.created = model->provenance.created;
  p.description += "; NOT identified, no friction: replace with identified parameters (xcv-export)";
  model->observer = MomentumObserverOptions();
  model->observer.period = model->trajectory.dmp.dt;
  model->provenance.description += kPriorDynamicsNote;
}

Status ModelFromDraft(const std::string& draft_text, const std::string& source,
                      const MachineConfig& machine, Model* out, const std::string& created) {
  Json draft;
  XCV_RETURN_IF_ERROR(ParseJson(draft_text, source, &draft));
  Status st = [&]() -> Status {
    // The format first: a machine config given as the draft failed on "arm: unknown field".
    XCV_RETURN_IF_ERROR(CheckFormat(draft, "xcv-model-draft"));
    XCV_RETURN_IF_ERROR(CheckKnownKeys(
        draft, "",
        {"format", "description", "dmp", "goal", "task_range", "start_model", "force_threshold",
         "mlp", "planner", "dig_task", "fit_report", "generator"}));
    std::string description;
    XCV_RETURN_IF_ERROR(GetString(draft, "", "description", &description));
    const Json* dmp_in = nullptr;
    XCV_RETURN_IF_ERROR(GetObject(draft, "", "dmp", &dmp_in));
    Json dmp = *dmp_in;
    const DmpParams defaults;
    if (!dmp.contains("c1")) dmp["c1"] = defaults.c1;
    if (!dmp.contains("c2")) dmp["c2"] = defaults.c2;
    if (!dmp.contains("coupling_rate_filter")) {
      dmp["coupling_rate_filter"] = defaults.coupling_rate_filter;
    }
    const bool has_steps = dmp.contains("steps");
    long long steps = 0;
    if (has_steps) {
      XCV_RETURN_IF_ERROR(GetInt(dmp, "dmp", "steps", &steps));
      dmp.erase("steps");
    }
    Json traj = Json::object();
    traj["dmp"] = dmp;
    for (const char* key : {"goal", "task_range", "start_model", "mlp"}) {
      const Json* v = nullptr;
      XCV_RETURN_IF_ERROR(GetObject(draft, "", key, &v));
      traj[key] = *v;
    }
    // Fit statistics of the start model are for the draft's reader, not part of the model;
    // optional, a finite RMS >= 0 [m].
    if (traj["start_model"].contains("rms_residual_m")) {
      double rms = 0.0;
      XCV_RETURN_IF_ERROR(GetNumber(traj["start_model"], "start_model", "rms_residual_m", &rms));
      if (!(rms >= 0.0)) {
        return Status::Error(StatusCode::kInvalidArgument,
                             "start_model.rms_residual_m: must be >= 0 [m], got " +
                                 DumpJson(traj["start_model"]["rms_residual_m"]));
      }
      traj["start_model"].erase("rms_residual_m");
    }
    const bool has_force = draft.contains("force_threshold");
    if (has_force) {
      const Json* v = nullptr;
      XCV_RETURN_IF_ERROR(GetObject(draft, "", "force_threshold", &v));
      traj["force_threshold"] = *v;
    } else {
      traj["force_threshold"] = TrajectoryModelToJson(TrajectoryModel())["force_threshold"];
    }
    Model m;
    if (draft.contains("planner")) {
      const Json* v = nullptr;
      XCV_RETURN_IF_ERROR(GetObject(draft, "", "planner", &v));
      XCV_RETURN_IF_ERROR(ParsePlannerParams(*v, "planner", &m.planner));
    }
    if (draft.contains("dig_task")) {
      const Json* v = nullptr;
      XCV_RETURN_IF_ERROR(GetObject(draft, "", "dig_task", &v));
      XCV_RETURN_IF_ERROR(ParseDigTaskParams(*v, "dig_task", &m.dig_task));
    }
    XCV_RETURN_IF_ERROR(ParseTrajectoryModel(traj, "", &m.trajectory));
    if (has_steps && steps != m.trajectory.dmp.NominalSteps()) {
      return Status::Error(StatusCode::kInvalidArgument,
                           "dmp.steps: " + std::to_string(steps) + " does not equal tau / dt = " +
                               std::to_string(m.trajectory.dmp.NominalSteps()));
    }
    m.machine = machine;
    m.provenance.tool = "xcv-model build";
    m.provenance.tool_version = XCV_VERSION;
    m.provenance.created = created.empty() ? UtcNow() : created;
    m.provenance.description =
        description + " Force threshold: " +
        (has_force ? std::string("from the draft.")
                   : std::string("the paper's flat-ground constant 1.5e5 N (floor 5e4 N), "
                                 "not learned."));
    SetPriorDynamics(machine, &m);
    m.provenance.training_data_digest = "sha256:" + Sha256Hex(draft_text);
    XCV_RETURN_IF_ERROR(ComputeTestVectors(&m));
    *out = std::move(m);
    return Status::Ok();
  }();
  return st.WithContext(source);
}

}  // namespace xcv::offline
