// xcv-export: the last offline step. Combines a trajectory model (an xcv-model file from
// xcv-train or xcv-model build, which carries the machine config, the trajectory, observer and
// planner sections), identified dynamics parameters (an xcv-dynamics file from xcv-identify) and
// optionally a machine config that must agree, into the one model file the machine loads, and on
// request a C++ header with the same content as constexpr data (xcv/model_data.h).
#pragma once

#include <string>
#include <vector>

#include "xcv/dynamics.h"
#include "xcv/machine_config.h"
#include "xcv/model_file.h"

namespace xcv::offline {

struct ExportOptions {
  std::string trajectory_path;  ///< xcv-model file (xcv-train / xcv-model build), required
  std::string dynamics_path;    ///< xcv-dynamics file (xcv-identify), required
  std::string machine_path;     ///< machine config that must equal the model's; "" = no check
  std::string output_path;      ///< model file (JSON) to write, required
  std::string header_path;      ///< C++ header to write; "" = none
  /// C++ namespace of the header's data ("a::b" allowed); each part an identifier and no C++
  /// keyword.
  std::string header_namespace = "xcv_model";
  /// Observer of the exported model (OverrideObserver): discretisation "tustin" or "period_mean",
  /// "" keeps the trajectory model's (xcv-train / xcv-model build: MomentumObserverOptions'
  /// default, tustin; a v2 file: tustin); bandwidth K0 / 2 pi [Hz] for every joint, 0 keeps the
  /// trajectory model's gains (default 3 Hz).
  std::string observer_discretisation;
  double observer_bandwidth = 0.0;
  /// Duration of the dig [s] (dmp.tau): 0 keeps the trajectory model's (the experts' pace,
  /// 8 s). The same path, slower or faster (the DMP's temporal scaling; the bucket schedule
  /// and the deepening run on the dig's progress): a slower dig keeps the modulation's margin
  /// on a machine with more delay than the simulator's (docs/evaluation.md, "A slower dig").
  /// At most the planner's kMaxPlanSteps DMP steps.
  double tau = 0.0;
  /// Provenance time stamp of the model ("YYYY-MM-DDTHH:MM:SSZ"); "" = now. Given, the same
  /// inputs export byte-identical files.
  std::string created;

  /// True if the required paths are set, the outputs name no input and not each other
  /// (CheckOutputPaths), and the namespace is valid; otherwise `why` (optional) names the
  /// option. (The observer options are checked by OverrideObserver, against the trajectory
  /// model's observer.)
  bool IsValid(std::string* why) const;
};

/// True if `ns` is a C++ namespace: identifiers separated by ::, none a C++20 keyword.
bool IsNamespace(const std::string& ns);

/// "" if `a` and `b` are the same machine (every field, sources included), otherwise the first
/// difference, e.g. "bucket.width: 1.55 in the trajectory model, 1.6 in data/m.json" (`a_name`,
/// `b_name` describe the two).
std::string MachineDifference(const MachineConfig& a, const std::string& a_name,
                              const MachineConfig& b, const std::string& b_name);

/// Changes `observer` as xcv-export's --observer-discretisation / --observer-bandwidth do:
/// `discretisation` "" keeps it, `bandwidth` [Hz] 0 keeps the gains, otherwise gain = 2 pi
/// bandwidth for every joint. Errors (nothing changed) name the option: an unknown name, a
/// bad bandwidth, or options that fail MomentumObserverOptions::IsValid (tustin above
/// 1 / (2 pi max_dt) = 3.2 Hz at max_dt 0.05 s). The caller recomputes the test vectors
/// (CombineModel does).
Status OverrideObserver(const std::string& discretisation, double bandwidth,
                        MomentumObserverOptions* observer);

/// The exported model: `trajectory_model`'s machine, trajectory, observer, dig_task and planner
/// sections
/// with `dynamics` in place of its dynamics, new provenance (tool xcv-export; the trajectory
/// model's description and training-data digest, plus a sentence naming the dynamics source
/// `dynamics_source`) and freshly computed test vectors. Errors: dynamics folded with other
/// link lengths than the machine's (CheckDynamicsParams), or a model that fails VerifyModel.
Status CombineModel(const Model& trajectory_model, const DynamicsParams& dynamics,
                    const std::string& dynamics_source, Model* out);

/// The C++ header of `model` (layout in xcv/model_data.h and docs/model_format.md): constexpr
/// arrays in namespace `ns` and `ns::kModelData`. `source` is the name ModelFromData uses in
/// messages (usually the header's path). Before returning, builds a ModelData over the very
/// arrays that were printed and checks that ModelFromData reproduces `model` (same payload
/// digest); an error means the header would not load.
Status ModelHeader(const Model& model, const std::string& ns, const std::string& source,
                   std::string* out);

/// The whole export: reads and checks the inputs (the machines must agree: the trajectory
/// model's, and options.machine_path's if given; the dynamics must be folded with that
/// machine's link lengths), combines, recomputes the test vectors, self-checks the JSON text by
/// parsing it like the loader and the header by ModelFromData, and only then writes the model
/// file and the header, each atomically (temporary file, then rename). On any error nothing is
/// written and existing outputs stay as they were. `exported` (optional) receives the model,
/// `notes` (optional) what the tool should tell the user (a dynamics file without a machine
/// record: kDynamicsNoMachineNote).
Status ExportModel(const ExportOptions& options, Model* exported,
                   std::vector<std::string>* notes = nullptr);

}  // namespace xcv::offline
