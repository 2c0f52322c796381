// The model file, JSON format "xcv-model" version 3: everything the on-board planner needs in
// one versioned, self-checking file (docs/model_format.md describes every field).
//
//   {"format": "xcv-model", "version": 3,
//    "payload": {"machine": {...machine config...},
//                "trajectory": {"dmp", "goal", "task_range", "start_model", "force_threshold",
//                               "mlp"},
//                "dynamics": {...an "xcv-dynamics" v1 object, as xcv-identify writes it...},
//                "observer": {"gain", "period", "max_dt", "min_pressure", "max_pressure",
//                             "discretisation"},
//                "dig_task": {"trench_half_width", "ground_z_min", "ground_z_max",
//                             "extractor": {...}},
//                "planner": {"modulation", "retreat_factor", "max_sensor_age",
//                            "max_bucket_rate"},
//                "provenance": {"tool", "tool_version", "created", "description",
//                               "training_data_digest"},
//                "test_vectors": {"mlp": [{"input": [s, slope, depth], "output": [h1, h2]}...],
//                                 "rollout": {"task": [slope, depth], "start": [x, y],
//                                             "every": K, "positions": [[x, y]...]},
//                                 "force_threshold": [{"task": [slope, depth],
//                                                      "threshold": F}...],
//                                 "observer": [{"time", "theta": [3], "theta_d": [3],
//                                               "pressure": [6], "f_ext": [3]}...]}},
//    "digest": {"algorithm": "sha256", "value": "<hex of the compact payload serialisation>"}}
//
// Version 2 files (no observer.discretisation, no dig_task) are still read: their observer is
// kTustin and their dig_task DigTaskParams' defaults. Writers write version 3.
//
// Loading checks, in order: readable file, well-formed JSON, format name and version (a version
// 1 file is refused with a message that says to re-export it), digest over the payload, every
// field and shape, finite values and ranges, consistency between the sections (dynamics folded
// with the machine's link lengths, observer period = DMP step, sensor age >= DMP step), and
// finally re-computes the embedded test vectors (MLP outputs, a nominal rollout, the force
// threshold, and a short run of the momentum observer) and compares them. Every failure is a
// Status whose message names the file and the field; nothing aborts the host process. Loading
// allocates: call it at set-up, never on the 100 Hz path.
#pragma once

#include <array>
#include <string>
#include <vector>

#include "xcv/dig_task.h"
#include "xcv/dynamics.h"
#include "xcv/json_io.h"
#include "xcv/machine_config.h"
#include "xcv/momentum_observer.h"
#include "xcv/planner_params.h"
#include "xcv/status.h"
#include "xcv/trajectory_model.h"

namespace xcv {

inline constexpr const char* kModelFormat = "xcv-model";
inline constexpr int kModelVersion = 3;  ///< what the writers write
/// The oldest version the loader still reads (v2: no observer.discretisation, no dig_task).
inline constexpr int kOldestModelVersion = 2;

struct Provenance {
  std::string tool;  ///< program that wrote the file
  std::string tool_version;
  std::string created;               ///< ISO 8601 UTC
  std::string description;           ///< what the model was trained on, in words
  std::string training_data_digest;  ///< sha256 over the training inputs, or "" if none
};

struct MlpTestVector {
  Vec3 input = Vec3::Zero();   ///< (s, slope [rad], depth [m])
  Vec2 output = Vec2::Zero();  ///< expected h
};

struct RolloutTestVector {
  TaskParams task;
  Vec2 start = Vec2::Zero();  ///< frame O [m]
  int every = 100;            ///< positions[i] is the plan at step i * every
  std::vector<Vec2> positions;
};

struct ForceThresholdTestVector {
  TaskParams task;
  double threshold = 0.0;  ///< expected F_th(task) [N]
};

/// One sample fed to a MomentumObserver built from the model's machine, dynamics and observer
/// options, in order from a fresh observer, and its expected output.
struct ObserverTestSample {
  double time = 0.0;                 ///< [s]
  Vec3 theta = Vec3::Zero();         ///< absolute joint angles [rad]
  Vec3 theta_d = Vec3::Zero();       ///< absolute joint rates [rad/s]
  std::array<double, 6> pressure{};  ///< cylinder pressures [Pa] (MomentumObserver::Update order)
  Vec3 f_ext = Vec3::Zero();         ///< expected (Fx [N], Fy [N], moment [N m]), frame O
};

struct Model {
  MachineConfig machine;
  TrajectoryModel trajectory;
  DynamicsParams dynamics;
  MomentumObserverOptions observer;
  /// Task extraction settings xcv-train used; the planner's DigTaskExtractor uses the same.
  DigTaskParams dig_task;
  PlannerParams planner;
  Provenance provenance;
  std::vector<MlpTestVector> mlp_vectors;
  RolloutTestVector rollout_vector;
  std::vector<ForceThresholdTestVector> force_threshold_vectors;
  std::vector<ObserverTestSample> observer_vector;
};

/// Tolerance of the embedded test-vector check, relative to max(1, |expected|).
inline constexpr double kTestVectorTolerance = 1e-9;

/// Fills every test vector of `model` from the model itself: mlp_vectors (a grid over s and the
/// task range, `per_axis` points per input), rollout_vector (the task-range centre, started at
/// the start model's prediction), force_threshold_vectors (a per_axis x per_axis grid over the
/// task range and two points outside it) and observer_vector (8 samples of a slow motion around
/// the middle of the joint ranges with varying pressures). The machine, dynamics and observer
/// options must be valid. Call before WriteModel whenever any value changes.
Status ComputeTestVectors(Model* model, int per_axis = 5);

/// Every check the loader makes after parsing, on an in-memory model: the machine config (as
/// ParseMachineConfig), every section's values, the consistency between sections, and the
/// embedded test vectors re-computed and compared. Messages name the field ("payload.observer.
/// period: ..."), not a file.
Status VerifyModel(const Model& model);

/// sha256 (lower-case hex) of the compact serialisation of the payload: the file's digest.value.
std::string ModelPayloadDigest(const Model& model);

/// The full file text (payload, digest) of `model`.
std::string SerializeModel(const Model& model);

/// Writes the model atomically (temporary file, then rename), and only after the text passed
/// every check of the loader. Not in a runtime built with XCV_RUNTIME_FILE_IO=OFF.
Status WriteModel(const std::string& path, const Model& model);

/// Parses file text; `source` names the file in messages.
Status ParseModel(const std::string& text, const std::string& source, Model* out);

/// Reads and fully checks a model file. Not in a runtime built with XCV_RUNTIME_FILE_IO=OFF
/// (ParseModel of text read otherwise, or ModelFromData of the constexpr header).
Status ReadModel(const std::string& path, Model* out);

}  // namespace xcv
