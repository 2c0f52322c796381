#include "xcv/offline/export.h"

#include <cctype>
#include <cmath>
#include <cstdio>
#include <utility>
#include <vector>

#include "xcv/model_data.h"
#include "xcv/offline/model_draft.h"
#include "xcv/offline/tool_checks.h"
#include "xcv/types.h"

#include "text_util.h"

namespace xcv::offline {
namespace {

std::string Num(double v) {
  char buf[40];
  std::snprintf(buf, sizeof(buf), "%.17g", v);
  std::string s = buf;
  // A C++ floating literal: "-0" would be the int 0 (losing the sign), "2" an int.
  if (s.find_first_of(".eEn") == std::string::npos) s += ".0";
  return s;
}

// The keywords and alternative tokens of C++20 (the header also compiles there): none can name
// a namespace.
bool IsKeyword(const std::string& s) {
  static const std::string kKeywords =
      " alignas alignof and and_eq asm auto bitand bitor bool break case catch char char8_t "
      "char16_t char32_t class compl concept const consteval constexpr constinit const_cast "
      "continue co_await co_return co_yield decltype default delete do double dynamic_cast else "
      "enum explicit export extern false float for friend goto if inline int long mutable "
      "namespace new noexcept not not_eq nullptr operator or or_eq private protected public "
      "register reinterpret_cast requires return short signed sizeof static static_assert "
      "static_cast struct switch template this thread_local throw true try typedef typeid "
      "typename union unsigned using virtual void volatile wchar_t while xor xor_eq ";
  return kKeywords.find(" " + s + " ") != std::string::npos;
}

bool IsIdentifier(const std::string& s) {
  if (s.empty() || !(std::isalpha(static_cast<unsigned char>(s[0])) || s[0] == '_')) return false;
  for (char c : s) {
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '_')) return false;
  }
  return !IsKeyword(s);
}

// A C++ string literal for UTF-8 text (octal escapes: at most 3 digits, never greedy).
std::string Quote(const std::string& s) {
  std::string out = "\"";
  for (const char ch : s) {
    const auto c = static_cast<unsigned char>(ch);
    if (c == '"' || c == '\\') {
      out += '\\';
      out += static_cast<char>(c);
    } else if (c >= 0x20 && c < 0x7f) {
      out += static_cast<char>(c);
    } else {
      char buf[8];
      std::snprintf(buf, sizeof(buf), "\\%03o", c);
      out += buf;
    }
  }
  return out + "\"";
}

// The arrays of a header, in the layout of xcv/model_data.h.
struct HeaderArrays {
  std::vector<double> machine, trajectory, bucket_schedule, mlp, dynamics, observer, dig_task,
      planner;
  std::vector<double> mlp_vectors, rollout, force_vectors, observer_vectors;
  std::vector<std::string> source_keys, source_values, dynamics_provenance, provenance;
  std::string digest;

  // A ModelData over these arrays (valid while *this and *ptrs live).
  ModelData View(const std::string& source, std::vector<std::vector<const char*>>* ptrs) const {
    auto d = [](const std::vector<double>& v) {
      return DoubleArray{v.empty() ? nullptr : v.data(), v.size()};
    };
    ptrs->clear();
    ptrs->resize(4);
    auto s = [ptrs](std::size_t slot, const std::vector<std::string>& v) {
      std::vector<const char*>& p = (*ptrs)[slot];
      for (const std::string& x : v) p.push_back(x.c_str());
      return StringArray{p.empty() ? nullptr : p.data(), p.size()};
    };
    ModelData m{};
    m.format_version = kModelVersion;
    m.source = source.c_str();
    m.payload_digest = digest.c_str();
    m.machine_name = machine_name.c_str();
    m.machine = d(machine);
    m.machine_source_keys = s(0, source_keys);
    m.machine_source_values = s(1, source_values);
    m.trajectory = d(trajectory);
    m.bucket_schedule = d(bucket_schedule);
    m.mlp_activation1 = activation1.c_str();
    m.mlp_activation2 = activation2.c_str();
    m.mlp = d(mlp);
    m.dynamics = d(dynamics);
    m.dynamics_provenance = s(2, dynamics_provenance);
    m.observer = d(observer);
    m.dig_task = d(dig_task);
    m.planner_modulation = modulation;
    m.planner = d(planner);
    m.provenance = s(3, provenance);
    m.mlp_vectors = d(mlp_vectors);
    m.rollout_every = rollout_every;
    m.rollout = d(rollout);
    m.force_threshold_vectors = d(force_vectors);
    m.observer_vectors = d(observer_vectors);
    return m;
  }

  std::string machine_name, activation1, activation2;
  bool modulation = true;
  int rollout_every = 0;
};

template <class M>
void Append(const M& m, std::vector<double>* out) {  // row-major
  for (Eigen::Index r = 0; r < m.rows(); ++r) {
    for (Eigen::Index c = 0; c < m.cols(); ++c) out->push_back(m(r, c));
  }
}

HeaderArrays ArraysOf(const Model& m) {
  HeaderArrays a;
  a.digest = ModelPayloadDigest(m);
  a.machine_name = m.machine.name;
  a.machine = MachineNumbers(m.machine);
  for (const auto& kv : m.machine.sources) {
    a.source_keys.push_back(kv.first);
    a.source_values.push_back(kv.second);
  }
  const TrajectoryModel& t = m.trajectory;
  a.trajectory = {t.dmp.tau,
                  t.dmp.dt,
                  t.dmp.alpha_y,
                  t.dmp.beta_y,
                  t.dmp.alpha_s,
                  t.dmp.c1,
                  t.dmp.c2,
                  t.dmp.coupling_rate_filter,
                  t.goal.x(),
                  t.goal.y(),
                  t.goal_radius,
                  t.task_range.slope_min,
                  t.task_range.slope_max,
                  t.task_range.depth_min,
                  t.task_range.depth_max};
  Append(t.start_model.coefficients, &a.trajectory);
  Append(t.force_threshold.coefficients, &a.trajectory);
  a.trajectory.push_back(t.force_threshold.min);
  Append(t.bucket_schedule.coefficients.topRows(t.bucket_schedule.knots), &a.bucket_schedule);
  a.activation1 = ActivationName(t.mlp.act1);
  a.activation2 = ActivationName(t.mlp.act2);
  Append(t.mlp.input_mean, &a.mlp);
  Append(t.mlp.input_std, &a.mlp);
  Append(t.mlp.output_mean, &a.mlp);
  Append(t.mlp.output_std, &a.mlp);
  Append(t.mlp.w1, &a.mlp);
  Append(t.mlp.b1, &a.mlp);
  Append(t.mlp.w2, &a.mlp);
  Append(t.mlp.b2, &a.mlp);
  Append(t.mlp.w3, &a.mlp);
  Append(t.mlp.b3, &a.mlp);
  a.dynamics = {m.dynamics.boom_length, m.dynamics.arm_length, m.dynamics.coulomb_velocity};
  a.dynamics.insert(a.dynamics.end(), m.dynamics.p.begin(), m.dynamics.p.end());
  const DynamicsProvenance& dp = m.dynamics.provenance;
  a.dynamics_provenance = {dp.tool,   dp.tool_version, dp.created,
                           dp.method, dp.data_digest,  dp.description};
  Append(m.observer.gain, &a.observer);
  a.observer.insert(a.observer.end(),
                    {m.observer.period, m.observer.max_dt, m.observer.min_pressure,
                     m.observer.max_pressure, static_cast<double>(m.observer.discretisation)});
  a.dig_task = DigTaskNumbers(m.dig_task);
  a.modulation = m.planner.modulation;
  a.planner = {m.planner.retreat_factor,   m.planner.max_sensor_age,    m.planner.max_bucket_rate,
               m.planner.force_lead,       m.planner.force_lead_filter, m.planner.force_blend,
               m.planner.modulation_onset, m.planner.recovery_time,     m.planner.recovery_band,
               m.planner.min_cut_area,     m.planner.tracking_relief};
  const Provenance& p = m.provenance;
  a.provenance = {p.tool, p.tool_version, p.created, p.description, p.training_data_digest};
  for (const MlpTestVector& v : m.mlp_vectors) {
    Append(v.input, &a.mlp_vectors);
    Append(v.output, &a.mlp_vectors);
  }
  const RolloutTestVector& r = m.rollout_vector;
  a.rollout_every = r.every;
  a.rollout = {r.task.slope, r.task.depth, r.start.x(), r.start.y()};
  for (const Vec2& q : r.positions) Append(q, &a.rollout);
  for (const ForceThresholdTestVector& v : m.force_threshold_vectors) {
    a.force_vectors.insert(a.force_vectors.end(), {v.task.slope, v.task.depth, v.threshold});
  }
  for (const ObserverTestSample& v : m.observer_vector) {
    a.observer_vectors.push_back(v.time);
    Append(v.theta, &a.observer_vectors);
    Append(v.theta_d, &a.observer_vectors);
    a.observer_vectors.insert(a.observer_vectors.end(), v.pressure.begin(), v.pressure.end());
    Append(v.f_ext, &a.observer_vectors);
  }
  return a;
}

// "inline constexpr double kName[] = {...};" with `per_line` numbers per line, or with one
// number and its name per line when `names` is given.
void PrintDoubles(const char* name, const char* comment, const std::vector<double>& v,
                  std::size_t per_line, const std::vector<std::string>* names, std::string* out) {
  if (v.empty()) return;  // no zero-size arrays in C++: DoubleRef gives {nullptr, 0}
  *out += std::string("// ") + comment + " (" + std::to_string(v.size()) + ")\n";
  *out += std::string("inline constexpr double ") + name + "[] = {\n";
  for (std::size_t i = 0; i < v.size(); ++i) {
    if (names != nullptr) {
      *out += "    " + Num(v[i]) + ",  // " + (*names)[i] + "\n";
      continue;
    }
    if (i % per_line == 0) *out += "    ";
    *out += Num(v[i]) + ",";
    *out += (i % per_line == per_line - 1 || i + 1 == v.size()) ? "\n" : " ";
  }
  *out += "};\n\n";
}

void PrintStrings(const char* name, const char* comment, const std::vector<std::string>& v,
                  std::string* out) {
  if (v.empty()) return;
  *out += std::string("// ") + comment + " (" + std::to_string(v.size()) + ")\n";
  *out += std::string("inline constexpr const char* ") + name + "[] = {\n";
  for (const std::string& s : v) *out += "    " + Quote(s) + ",\n";
  *out += "};\n\n";
}

std::string DoubleRef(const char* name, const std::vector<double>& v) {
  if (v.empty()) return "{nullptr, 0}";
  return std::string("{") + name + ", sizeof(" + name + ") / sizeof(" + name + "[0])}";
}

std::string StringRef(const char* name, const std::vector<std::string>& v) {
  if (v.empty()) return "{nullptr, 0}";
  return std::string("{") + name + ", sizeof(" + name + ") / sizeof(" + name + "[0])}";
}

std::string HeaderText(const HeaderArrays& a, const Model& m, const std::string& ns,
                       const std::string& source) {
  std::string h;
  h += "// Generated by xcv-export " XCV_VERSION " - do not edit. Model \"xcv-model\" version " +
       std::to_string(kModelVersion) + ", payload sha256\n//   " + a.digest +
       "\n// (the JSON model file with this digest holds the same numbers), created " +
       m.provenance.created + ".\n// Machine: " + Quote(m.machine.name) + ".\n";
  h += "//\n// Build the model at set-up time, without a filesystem or JSON text:\n";
  h += "//   xcv::Model model;\n";
  h += "//   xcv::Status st = xcv::ModelFromData(" + ns + "::kModelData, &model);\n";
  h += "// which runs the loader's checks and the embedded test vectors (xcv/model_data.h has the\n"
       "// layout of every array; every double is printed with %.17g and round-trips exactly).\n";
  h += "#pragma once\n\n#include \"xcv/model_data.h\"\n\n// clang-format off\nnamespace " + ns +
       " {\n\n";
  const std::vector<std::string> names = MachineNumberNames();
  PrintDoubles("kMachine", "machine config, numeric fields", a.machine, 1, &names, &h);
  PrintStrings("kMachineSourceKeys", "machine config sources: field", a.source_keys, &h);
  PrintStrings("kMachineSourceValues", "machine config sources: source", a.source_values, &h);
  PrintDoubles("kTrajectory",
               "trajectory: dmp (tau, dt, alpha_y, beta_y, alpha_s, c1, c2, "
               "coupling_rate_filter), goal (x, y, radius), task range (slope min, max, depth "
               "min, max), start model (2 x 3), force threshold (c0, c_slope, c_depth, min)",
               a.trajectory, 4, nullptr, &h);
  PrintDoubles("kBucketSchedule",
               "bucket schedule: knots x (c0, c_slope, c_depth) of phi - th2 [rad], row-major",
               a.bucket_schedule, 3, nullptr, &h);
  PrintDoubles("kMlp",
               "shaping MLP: input_mean, input_std, output_mean, output_std, W1 (64 x 3), b1, "
               "W2 (16 x 64), b2, W3 (2 x 16), b3; row-major",
               a.mlp, 3, nullptr, &h);
  PrintDoubles("kDynamics",
               "dynamics: boom_length, arm_length, coulomb_velocity, 15 base parameters",
               a.dynamics, 3, nullptr, &h);
  PrintStrings("kDynamicsProvenance",
               "dynamics provenance: tool, tool_version, created, method, data_digest, "
               "description",
               a.dynamics_provenance, &h);
  PrintDoubles("kObserver",
               "observer: gain (3), period, max_dt, min_pressure, max_pressure, discretisation "
               "(0 tustin, 1 period_mean)",
               a.observer, 3, nullptr, &h);
  const std::vector<std::string> task_names = DigTaskNumberNames();
  PrintDoubles("kDigTask", "dig task extraction (DigTaskParams)", a.dig_task, 1, &task_names, &h);
  PrintDoubles("kPlanner",
               "planner: retreat_factor, max_sensor_age, max_bucket_rate, force_lead, "
               "force_lead_filter, force_blend, modulation_onset, recovery_time, recovery_band, "
               "min_cut_area, tracking_relief",
               a.planner, 11, nullptr, &h);
  PrintStrings("kProvenance",
               "provenance: tool, tool_version, created, description, training_data_digest",
               a.provenance, &h);
  PrintDoubles("kMlpVectors", "test vectors: MLP, rows of (s, slope, depth, h1, h2)", a.mlp_vectors,
               5, nullptr, &h);
  PrintDoubles("kRollout",
               "test vector: rollout task (slope, depth), start (x, y), then positions (x, y)",
               a.rollout, 4, nullptr, &h);
  PrintDoubles("kForceThresholdVectors",
               "test vectors: force threshold, rows of (slope, depth, F_th)", a.force_vectors, 3,
               nullptr, &h);
  PrintDoubles("kObserverVectors",
               "test vectors: observer, rows of (time, theta (3), theta_d (3), pressure (6), "
               "f_ext (3))",
               a.observer_vectors, 4, nullptr, &h);
  h += "inline constexpr xcv::ModelData kModelData = {\n";
  h += "    " + std::to_string(kModelVersion) + ",  // format_version\n";
  h += "    " + Quote(source) + ",  // source\n";
  h += "    " + Quote(a.digest) + ",  // payload_digest\n";
  h += "    " + Quote(a.machine_name) + ",  // machine_name\n";
  h += "    " + DoubleRef("kMachine", a.machine) + ",\n";
  h += "    " + StringRef("kMachineSourceKeys", a.source_keys) + ",\n";
  h += "    " + StringRef("kMachineSourceValues", a.source_values) + ",\n";
  h += "    " + DoubleRef("kTrajectory", a.trajectory) + ",\n";
  h += "    " + DoubleRef("kBucketSchedule", a.bucket_schedule) + ",\n";
  h += "    " + Quote(a.activation1) + ",  // mlp_activation1\n";
  h += "    " + Quote(a.activation2) + ",  // mlp_activation2\n";
  h += "    " + DoubleRef("kMlp", a.mlp) + ",\n";
  h += "    " + DoubleRef("kDynamics", a.dynamics) + ",\n";
  h += "    " + StringRef("kDynamicsProvenance", a.dynamics_provenance) + ",\n";
  h += "    " + DoubleRef("kObserver", a.observer) + ",\n";
  h += "    " + DoubleRef("kDigTask", a.dig_task) + ",\n";
  h += std::string("    ") + (a.modulation ? "true" : "false") + ",  // planner_modulation\n";
  h += "    " + DoubleRef("kPlanner", a.planner) + ",\n";
  h += "    " + StringRef("kProvenance", a.provenance) + ",\n";
  h += "    " + DoubleRef("kMlpVectors", a.mlp_vectors) + ",\n";
  h += "    " + std::to_string(a.rollout_every) + ",  // rollout_every\n";
  h += "    " + DoubleRef("kRollout", a.rollout) + ",\n";
  h += "    " + DoubleRef("kForceThresholdVectors", a.force_vectors) + ",\n";
  h += "    " + DoubleRef("kObserverVectors", a.observer_vectors) + ",\n";
  h += "};\n\n}  // namespace " + ns + "\n// clang-format on\n";
  return h;
}

}  // namespace

bool IsNamespace(const std::string& ns) {
  std::size_t start = 0;
  while (true) {
    const std::size_t end = ns.find("::", start);
    if (!IsIdentifier(ns.substr(start, end == std::string::npos ? end : end - start))) {
      return false;
    }
    if (end == std::string::npos) return true;
    start = end + 2;
  }
}

bool ExportOptions::IsValid(std::string* why) const {
  auto fail = [why](const std::string& msg) {
    if (why != nullptr) *why = msg;
    return false;
  };
  if (trajectory_path.empty()) return fail("--trajectory: required");
  if (dynamics_path.empty()) return fail("--dynamics: required");
  if (output_path.empty()) return fail("-o: required");
  if (const Status st = CheckOutputPaths({{"--trajectory", trajectory_path},
                                          {"--dynamics", dynamics_path},
                                          {"--machine", machine_path}},
                                         {{"-o", output_path}, {"--header", header_path}});
      !st.ok()) {
    return fail(st.message());
  }
  if (!IsNamespace(header_namespace)) {
    return fail("--namespace: \"" + header_namespace +
                "\" is not a C++ namespace (identifiers separated by ::, none a C++ "
                "keyword)");
  }
  return true;
}

Status OverrideObserver(const std::string& discretisation, double bandwidth,
                        MomentumObserverOptions* observer) {
  MomentumObserverOptions o = *observer;
  if (!discretisation.empty() && !ParseObserverDiscretisation(discretisation, &o.discretisation)) {
    return Status::Error(
        StatusCode::kInvalidArgument,
        "--observer-discretisation: unknown \"" + discretisation + "\" (tustin, period_mean)");
  }
  if (!std::isfinite(bandwidth) || bandwidth < 0.0) {
    return Status::Error(StatusCode::kInvalidArgument,
                         "--observer-bandwidth: must be finite and > 0 (0 keeps the gains)");
  }
  if (bandwidth > 0.0) o.gain = Vec3::Constant(2.0 * kPi * bandwidth);
  std::string why;
  if (!o.IsValid(&why)) {
    char bw[32];
    std::snprintf(bw, sizeof(bw), "%.6g", o.gain(0) / (2.0 * kPi));
    return Status::Error(StatusCode::kInvalidArgument,
                         "--observer-discretisation " +
                             std::string(ObserverDiscretisationName(o.discretisation)) +
                             " --observer-bandwidth " + bw + ": payload.observer." + why);
  }
  *observer = o;
  return Status::Ok();
}

std::string MachineDifference(const MachineConfig& a, const std::string& a_name,
                              const MachineConfig& b, const std::string& b_name) {
  if (a == b) return "";
  if (a.name != b.name) {
    return "name: \"" + a.name + "\" in " + a_name + ", \"" + b.name + "\" in " + b_name;
  }
  if (MachineNumberDifference d; FirstMachineNumberDifference(a, b, true, 0.0, &d)) {
    // Shortest round trip ("1.85", not the header literals' "1.8500000000000001").
    return d.field + ": " + Json(d.a).dump() + " in " + a_name + ", " + Json(d.b).dump() + " in " +
           b_name;
  }
  return "sources: the field sources differ between " + a_name + " and " + b_name;
}

Status CombineModel(const Model& trajectory_model, const DynamicsParams& dynamics,
                    const std::string& dynamics_source, Model* out) {
  Model m = trajectory_model;
  XCV_RETURN_IF_ERROR(CheckDynamicsParams(dynamics, m.machine)
                          .WithContext(dynamics_source + " (machine \"" + m.machine.name + "\")"));
  m.dynamics = dynamics;
  std::string description = trajectory_model.provenance.description;
  const std::string note = kPriorDynamicsNote;
  for (std::size_t at = description.find(note); at != std::string::npos;
       at = description.find(note)) {
    description.erase(at, note.size());
  }
  const DynamicsProvenance& dp = dynamics.provenance;
  // Two sentences (an older trajectory model's ends without a full stop: "... 0 skipped
  // Dynamics from ...").
  while (!description.empty() && description.back() == ' ') description.pop_back();
  if (!description.empty() && description.back() != '.') description += '.';
  description += " Dynamics from " + dynamics_source + " (" +
                 (dp.tool.empty() ? std::string("unknown tool") : dp.tool) + ", " +
                 (dp.method.empty() ? std::string("unknown method") : dp.method) + ").";
  m.provenance.tool = "xcv-export";
  m.provenance.tool_version = XCV_VERSION;
  m.provenance.created = UtcNow();
  m.provenance.description = description;
  XCV_RETURN_IF_ERROR(ComputeTestVectors(&m));
  XCV_RETURN_IF_ERROR(VerifyModel(m));
  *out = std::move(m);
  return Status::Ok();
}

Status ModelHeader(const Model& model, const std::string& ns, const std::string& source,
                   std::string* out) {
  if (!IsNamespace(ns)) {
    return Status::Error(StatusCode::kInvalidArgument,
                         "namespace: \"" + ns + "\" is not a C++ namespace");
  }
  const HeaderArrays arrays = ArraysOf(model);
  // The header's self-check: the printed arrays must give back the model, digest and all.
  std::vector<std::vector<const char*>> ptrs;
  Model back;
  XCV_RETURN_IF_ERROR(
      ModelFromData(arrays.View(source, &ptrs), &back).WithContext("header self-check"));
  *out = HeaderText(arrays, model, ns, source);
  return Status::Ok();
}

Status ExportModel(const ExportOptions& o, Model* exported, std::vector<std::string>* notes) {
  std::string why;
  if (!o.IsValid(&why)) return Status::Error(StatusCode::kInvalidArgument, why);
  Model traj;
  XCV_RETURN_IF_ERROR(ReadModel(o.trajectory_path, &traj));
  XCV_RETURN_IF_ERROR(
      OverrideObserver(o.observer_discretisation, o.observer_bandwidth, &traj.observer)
          .WithContext("nothing written"));
  if (o.tau != 0.0) {
    traj.trajectory.dmp.tau = o.tau;
    if (const Status st = ValidateTrajectoryModel(traj.trajectory, ""); !st.ok()) {
      return Status::Error(StatusCode::kInvalidArgument,
                           Format("--tau: %g: %s; 0 keeps the model's (nothing written)", o.tau,
                                  st.message().c_str()));
    }
  }
  if (!o.machine_path.empty()) {
    MachineConfig machine;
    XCV_RETURN_IF_ERROR(LoadMachineConfig(o.machine_path, &machine));
    const std::string diff =
        MachineDifference(traj.machine, o.trajectory_path, machine, o.machine_path);
    if (!diff.empty()) {
      return Status::Error(StatusCode::kInvalidArgument,
                           "the machine configs disagree: " + diff + " (nothing written)");
    }
  }
  DynamicsParams dynamics;
  std::optional<MachineConfig> identified_on;
  XCV_RETURN_IF_ERROR(ReadDynamicsParams(o.dynamics_path, &dynamics, &identified_on));
  XCV_RETURN_IF_ERROR(CheckDynamicsMachine(identified_on, traj.machine)
                          .WithContext(o.dynamics_path + " (nothing written)"));
  if (!identified_on && notes != nullptr) {
    notes->push_back(o.dynamics_path + ": " + kDynamicsNoMachineNote);
  }
  Model model;
  XCV_RETURN_IF_ERROR(
      CombineModel(traj, dynamics, o.dynamics_path, &model).WithContext("nothing written"));
  if (!o.created.empty()) model.provenance.created = o.created;
  // Self-check of the JSON text: it must pass every check of the loader.
  const std::string text = SerializeModel(model);
  Model check;
  XCV_RETURN_IF_ERROR(ParseModel(text, o.output_path + " (not written)", &check));
  std::string header;
  if (!o.header_path.empty()) {
    XCV_RETURN_IF_ERROR(ModelHeader(model, o.header_namespace, o.header_path, &header)
                            .WithContext(o.header_path + " (nothing written)"));
  }
  // Both outputs writable before either is replaced: the model and its header stay a pair.
  XCV_RETURN_IF_ERROR(PrepareOutputFile(o.output_path).WithContext("nothing written"));
  if (!o.header_path.empty()) {
    XCV_RETURN_IF_ERROR(PrepareOutputFile(o.header_path).WithContext("nothing written"));
  }
  std::vector<FileContent> files = {{o.output_path, text}};
  if (!o.header_path.empty()) files.emplace_back(o.header_path, header);
  XCV_RETURN_IF_ERROR(WriteOutputFiles(files));  // the model and its header, or neither
  if (exported != nullptr) *exported = std::move(model);
  return Status::Ok();
}

}  // namespace xcv::offline
