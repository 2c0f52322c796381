// Building a model file from a "draft": a trajectory model produced outside the runtime (for
// now the synthetic example of scripts/make_example_model.py; later xcv-train's output) plus
// a machine config. The result carries provenance and freshly computed test vectors.
#pragma once

#include <string>

#include "xcv/machine_config.h"
#include "xcv/model_file.h"

namespace xcv::offline {

/// Draft JSON: {"format": "xcv-model-draft", "description": "...",
///   "dmp": {"tau", "dt", "alpha_y", "beta_y", "alpha_s", optional "steps", "c1", "c2",
///           "coupling_rate_filter"},
///   "goal": {"position": [x, y], "radius": r}, "task_range": {"slope": [lo, hi], "depth": [..]},
///   "start_model": {"description", "coefficients": [[3], [3]], optional "rms_residual_m"
///   (>= 0 [m], checked and dropped)}, "mlp": {...}, optional "fit_report" and "generator"
///   (ignored)}.
///   optional "force_threshold": {"description", "coefficients": [3], "min"}, "planner": {...}
///   and "dig_task": {...} (the model file's forms).
/// "dmp.steps", when present, must equal tau / dt (DmpParams::NominalSteps).
/// Missing coupling constants take DmpParams' defaults (the paper's c1 = 0.03, c2 = 0.008), a
/// missing force threshold the paper's flat-ground constant (ForceThresholdModel's default), a
/// missing planner section PlannerParams' defaults, a missing dig_task DigTaskParams' defaults
/// (what xcv-train uses unless told otherwise). A draft has no identified dynamics: the
/// model gets DynamicsParamsFromPriors(machine) (mass priors, no friction) and the default
/// observer options, and its provenance description says so; xcv-export replaces them with
/// identified parameters.
/// `draft_text` is hashed into provenance.training_data_digest; `source` names it in messages;
/// `created` is the provenance time stamp, the prior dynamics' too ("" = now).
Status ModelFromDraft(const std::string& draft_text, const std::string& source,
                      const MachineConfig& machine, Model* out, const std::string& created = "");

/// The sentence SetPriorDynamics appends to a model's provenance description (xcv-export removes
/// it when it puts identified parameters in).
inline constexpr const char* kPriorDynamicsNote =
    " Dynamics: NOT identified, the machine config's mass priors without friction "
    "(DynamicsParamsFromPriors); observer: default options.";

/// Gives `model` the dynamics a model has before identification: DynamicsParamsFromPriors of
/// `machine` (mass priors, no friction; its provenance says NOT identified), default observer
/// options with the period set to the model's DMP step, and appends kPriorDynamicsNote to
/// model->provenance.description. Call after the trajectory and the description are set and
/// before ComputeTestVectors (xcv-model build and xcv-train models; xcv-export replaces them).
void SetPriorDynamics(const MachineConfig& machine, Model* model);

/// "YYYY-MM-DDTHH:MM:SSZ" for now.
std::string UtcNow();

}  // namespace xcv::offline
