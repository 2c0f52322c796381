// ModelData: a model file's content as plain constant arrays, the form of the C++ header that
// `xcv-export --header` writes for firmware without a filesystem, and ModelFromData, which turns
// it into the same Model that ReadModel gives for the JSON file, without parsing any text.
//
// A generated header (docs/model_format.md, "C++ header") looks like
//
//   #include "xcv/model_data.h"
//   namespace my_model {                              // --namespace
//   inline constexpr double kMachine[] = {...};       // every double printed with %.17g
//   ...
//   inline constexpr xcv::ModelData kModelData = {xcv::kModelVersion, "models/x.h", "<sha256>",
//                                                 ...};
//   }  // namespace my_model
//
// and firmware does
//
//   xcv::Model model;
//   xcv::Status st = xcv::ModelFromData(my_model::kModelData, &model);   // set-up time
//
// Layout of the arrays (all doubles; counts are checked, a mismatch is an error):
//   machine          the numeric fields of the machine config in MachineNumberNames() order
//                    (integers such as cylinder counts as exact doubles)
//   trajectory (25)  dmp: tau, dt, alpha_y, beta_y, alpha_s, c1, c2, coupling_rate_filter;
//                    goal x, y, radius; task range slope min, max, depth min, max;
//                    start model C (2 x 3, row-major); force threshold c0, c_slope, c_depth, min
//   bucket_schedule  knots x 3: the schedule's coefficients (c0, c_slope, c_depth), row-major;
//                    empty (0) when the model has none
//   mlp (1340)       input_mean (3), input_std (3), output_mean (2), output_std (2),
//                    W1 (64 x 3), b1 (64), W2 (16 x 64), b2 (16), W3 (2 x 16), b3 (2);
//                    weights row-major [out][in] as in the JSON
//   dynamics (18)    boom_length, arm_length, coulomb_velocity, the 15 base parameters in
//                    kDynamicsParamNames order
//   observer (8)     gain (3), period, max_dt, min_pressure, max_pressure, discretisation
//                    (the ObserverDiscretisation value: 0 tustin, 1 period_mean)
//   dig_task         the numbers of DigTaskParams in DigTaskNumberNames() order (xcv/dig_task.h;
//                    integers and bools 0 / 1 as exact doubles)
//   planner (11)     retreat_factor, max_sensor_age, max_bucket_rate, force_lead,
//                    force_lead_filter, force_blend, modulation_onset, recovery_time,
//                    recovery_band, min_cut_area, tracking_relief (modulation is a bool)
//   mlp_vectors      n x 5: s, slope, depth, h1, h2
//   rollout          slope, depth, start x, start y, then positions n x 2 (every rollout_every)
//   force_threshold_vectors   n x 3: slope, depth, F_th
//   observer_vectors n x 16: time, theta (3), theta_d (3), pressure (6), f_ext (3)
// Strings: provenance (5: tool, tool_version, created, description, training_data_digest),
// dynamics provenance (6: tool, tool_version, created, method, data_digest, description),
// machine sources (keys and values, same count).
//
// ModelFromData runs the loader's checks (VerifyModel: every value, the sections' consistency,
// all embedded test vectors) and then compares the model's payload digest with the one the
// header was written from, so a header that builds and loads is bit for bit the JSON model.
#pragma once

#include <cstddef>
#include <string>
#include <vector>

#include "xcv/machine_config.h"
#include "xcv/model_file.h"
#include "xcv/status.h"

namespace xcv {

/// `size` doubles at `data` (may be nullptr when size is 0).
struct DoubleArray {
  const double* data;
  std::size_t size;
};

/// `size` NUL-terminated UTF-8 strings at `data` (may be nullptr when size is 0).
struct StringArray {
  const char* const* data;
  std::size_t size;
};

inline constexpr std::size_t kModelDataTrajectorySize = 25;
inline constexpr std::size_t kModelDataMlpSize = 1340;
inline constexpr std::size_t kModelDataDynamicsSize = 18;
inline constexpr std::size_t kModelDataObserverSize = 8;
inline constexpr std::size_t kModelDataPlannerSize = 11;
inline constexpr std::size_t kModelDataMlpVectorStride = 5;
inline constexpr std::size_t kModelDataForceVectorStride = 3;
inline constexpr std::size_t kModelDataObserverVectorStride = 16;

/// A model as constant arrays (see the file comment for the layout). A POD aggregate, so a
/// generated header can define it `constexpr`.
struct ModelData {
  int format_version;          ///< kModelVersion of the xcv that wrote the header
  const char* source;          ///< names the data in messages, e.g. the header's file name
  const char* payload_digest;  ///< ModelPayloadDigest of the exported model (= JSON digest)
  const char* machine_name;
  DoubleArray machine;
  StringArray machine_source_keys;
  StringArray machine_source_values;
  DoubleArray trajectory;
  DoubleArray bucket_schedule;
  const char* mlp_activation1;  ///< "tanh", "relu" or "linear"
  const char* mlp_activation2;
  DoubleArray mlp;
  DoubleArray dynamics;
  StringArray dynamics_provenance;
  DoubleArray observer;
  DoubleArray dig_task;
  bool planner_modulation;
  DoubleArray planner;
  StringArray provenance;
  DoubleArray mlp_vectors;
  int rollout_every;
  DoubleArray rollout;
  DoubleArray force_threshold_vectors;
  DoubleArray observer_vectors;
};

/// Builds the Model held by `data` and checks it like ReadModel (VerifyModel) plus the payload
/// digest. Errors name data.source and the field ("models/x.h: mlp: expected 1340 numbers, the
/// data has 1339"; "models/x.h: payload.test_vectors.mlp[3].output[0]: ..."). Allocates: call
/// at set-up. Never throws.
Status ModelFromData(const ModelData& data, Model* out);

/// The numeric fields of a machine config in ModelData::machine order, each named by its path
/// in the machine config JSON ("boom.foot_pivot[0]", "bucket_linkage.branch").
std::vector<std::string> MachineNumberNames();
/// The values of those fields for `config` (integers as exact doubles).
std::vector<double> MachineNumbers(const MachineConfig& config);

/// A numeric field in which two machine configs differ, with both values.
struct MachineNumberDifference {
  std::string field;  ///< as MachineNumberNames ("bucket.length")
  double a = 0.0, b = 0.0;
};
/// The first field (MachineNumberNames order) in which `a` and `b` differ by more than
/// `relative_tolerance` x the larger magnitude, skipping the mass_priors fields unless
/// `with_mass_priors` (they are priors, which identification estimates, not the machine's
/// geometry); false if none. The one comparison of logs, dynamics files and models with a config.
bool FirstMachineNumberDifference(const MachineConfig& a, const MachineConfig& b,
                                  bool with_mass_priors, double relative_tolerance,
                                  MachineNumberDifference* out);

}  // namespace xcv
