#include "xcv/model_data.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>

namespace xcv {
namespace {

// Every numeric field of MachineConfig: X(name, member) for doubles, I(name, member) for ints.
// One list for both directions, so writer and reader cannot disagree on the order.
#define XCV_MACHINE_NUMBERS(X, I)                                       \
  X("boom.foot_pivot[0]", boom_foot[0])                                 \
  X("boom.foot_pivot[1]", boom_foot[1])                                 \
  X("boom.length", boom_length)                                         \
  X("arm.length", arm_length)                                           \
  X("bucket.length", bucket.length)                                     \
  X("bucket.tooth[0]", bucket.tooth[0])                                 \
  X("bucket.tooth[1]", bucket.tooth[1])                                 \
  X("bucket.heel[0]", bucket.heel[0])                                   \
  X("bucket.heel[1]", bucket.heel[1])                                   \
  X("bucket.back[0]", bucket.back[0])                                   \
  X("bucket.back[1]", bucket.back[1])                                   \
  X("bucket.width", bucket.width)                                       \
  X("bucket.rated_capacity", bucket.rated_capacity)                     \
  X("bucket.rated_payload", bucket.rated_payload)                       \
  X("joint_limits.boom.min", joint_limits.boom.min)                     \
  X("joint_limits.boom.max", joint_limits.boom.max)                     \
  X("joint_limits.arm.min", joint_limits.arm.min)                       \
  X("joint_limits.arm.max", joint_limits.arm.max)                       \
  X("joint_limits.bucket.min", joint_limits.bucket.min)                 \
  X("joint_limits.bucket.max", joint_limits.bucket.max)                 \
  I("boom_cylinder.count", boom_cylinder.count)                         \
  X("boom_cylinder.bore", boom_cylinder.bore)                           \
  X("boom_cylinder.rod", boom_cylinder.rod)                             \
  X("boom_cylinder.min_length", boom_cylinder.min_length)               \
  X("boom_cylinder.max_length", boom_cylinder.max_length)               \
  X("boom_cylinder.base[0]", boom_cylinder.base[0])                     \
  X("boom_cylinder.base[1]", boom_cylinder.base[1])                     \
  X("boom_cylinder.rod_end[0]", boom_cylinder.rod_end[0])               \
  X("boom_cylinder.rod_end[1]", boom_cylinder.rod_end[1])               \
  I("arm_cylinder.count", arm_cylinder.count)                           \
  X("arm_cylinder.bore", arm_cylinder.bore)                             \
  X("arm_cylinder.rod", arm_cylinder.rod)                               \
  X("arm_cylinder.min_length", arm_cylinder.min_length)                 \
  X("arm_cylinder.max_length", arm_cylinder.max_length)                 \
  X("arm_cylinder.base[0]", arm_cylinder.base[0])                       \
  X("arm_cylinder.base[1]", arm_cylinder.base[1])                       \
  X("arm_cylinder.rod_end[0]", arm_cylinder.rod_end[0])                 \
  X("arm_cylinder.rod_end[1]", arm_cylinder.rod_end[1])                 \
  I("bucket_cylinder.count", bucket_cylinder.count)                     \
  X("bucket_cylinder.bore", bucket_cylinder.bore)                       \
  X("bucket_cylinder.rod", bucket_cylinder.rod)                         \
  X("bucket_cylinder.min_length", bucket_cylinder.min_length)           \
  X("bucket_cylinder.max_length", bucket_cylinder.max_length)           \
  X("bucket_cylinder.base[0]", bucket_cylinder.base[0])                 \
  X("bucket_cylinder.base[1]", bucket_cylinder.base[1])                 \
  X("bucket_linkage.guide_pivot[0]", bucket_linkage.guide_pivot[0])     \
  X("bucket_linkage.guide_pivot[1]", bucket_linkage.guide_pivot[1])     \
  X("bucket_linkage.guide_length", bucket_linkage.guide_length)         \
  X("bucket_linkage.push_pin[0]", bucket_linkage.push_pin[0])           \
  X("bucket_linkage.push_pin[1]", bucket_linkage.push_pin[1])           \
  X("bucket_linkage.push_length", bucket_linkage.push_length)           \
  I("bucket_linkage.branch", bucket_linkage.branch)                     \
  X("hydraulics.main_relief_pressure", hydraulics.main_relief_pressure) \
  X("hydraulics.tank_pressure", hydraulics.tank_pressure)               \
  X("mass_priors.boom.mass", mass_priors.boom.mass)                     \
  X("mass_priors.boom.com[0]", mass_priors.boom.com[0])                 \
  X("mass_priors.boom.com[1]", mass_priors.boom.com[1])                 \
  X("mass_priors.boom.inertia", mass_priors.boom.inertia)               \
  X("mass_priors.arm.mass", mass_priors.arm.mass)                       \
  X("mass_priors.arm.com[0]", mass_priors.arm.com[0])                   \
  X("mass_priors.arm.com[1]", mass_priors.arm.com[1])                   \
  X("mass_priors.arm.inertia", mass_priors.arm.inertia)                 \
  X("mass_priors.bucket.mass", mass_priors.bucket.mass)                 \
  X("mass_priors.bucket.com[0]", mass_priors.bucket.com[0])             \
  X("mass_priors.bucket.com[1]", mass_priors.bucket.com[1])             \
  X("mass_priors.bucket.inertia", mass_priors.bucket.inertia)

#define XCV_COUNT(name, member) +1
constexpr std::size_t kMachineNumberCount = 0 XCV_MACHINE_NUMBERS(XCV_COUNT, XCV_COUNT);
#undef XCV_COUNT

Status Invalid(const std::string& field, const std::string& what) {
  return Status::Error(StatusCode::kInvalidArgument, field + ": " + what);
}

Status CheckSize(const DoubleArray& a, const char* field, std::size_t expected) {
  if (a.size != expected) {
    return Invalid(field, "expected " + std::to_string(expected) + " numbers, the data has " +
                              std::to_string(a.size));
  }
  if (a.size > 0 && a.data == nullptr) return Invalid(field, "null data");
  return Status::Ok();
}

Status CheckStride(const DoubleArray& a, const char* field, std::size_t stride) {
  if (a.size == 0 || a.size % stride != 0) {
    return Invalid(field, "expected a positive multiple of " + std::to_string(stride) +
                              " numbers, the data has " + std::to_string(a.size));
  }
  if (a.data == nullptr) return Invalid(field, "null data");
  return Status::Ok();
}

Status GetStrings(const StringArray& a, const char* field, std::size_t expected,
                  std::vector<std::string>* out) {
  if (a.size != expected) {
    return Invalid(field, "expected " + std::to_string(expected) + " strings, the data has " +
                              std::to_string(a.size));
  }
  out->clear();
  for (std::size_t i = 0; i < a.size; ++i) {
    if (a.data == nullptr || a.data[i] == nullptr) {
      return Invalid(std::string(field) + "[" + std::to_string(i) + "]", "null string");
    }
    out->push_back(a.data[i]);
  }
  return Status::Ok();
}

Status GetString(const char* s, const char* field, std::string* out) {
  if (s == nullptr) return Invalid(field, "null string");
  *out = s;
  return Status::Ok();
}

Status GetActivation(const char* name, const char* field, Activation* out) {
  if (name != nullptr) {
    for (Activation a : {Activation::kTanh, Activation::kRelu, Activation::kLinear}) {
      if (std::string(name) == ActivationName(a)) {
        *out = a;
        return Status::Ok();
      }
    }
  }
  return Invalid(field, std::string("\"") + (name == nullptr ? "(null)" : name) +
                            "\" is not tanh, relu or linear");
}

// Reads numbers in order; the caller has checked the size.
class Reader {
 public:
  explicit Reader(const DoubleArray& a) : p_(a.data) {}
  double Next() { return *p_++; }
  template <class M>
  void Fill(M* m) {  // row-major
    for (Eigen::Index r = 0; r < m->rows(); ++r) {
      for (Eigen::Index c = 0; c < m->cols(); ++c) (*m)(r, c) = Next();
    }
  }

 private:
  const double* p_;
};

Status MachineFromNumbers(const DoubleArray& a, MachineConfig* c) {
  XCV_RETURN_IF_ERROR(CheckSize(a, "machine", kMachineNumberCount));
  std::size_t i = 0;
  Status st = Status::Ok();
  auto to_int = [&](const char* name, double v, int* out) {
    if (!(v == std::floor(v)) || std::abs(v) > 1e9) {
      if (st.ok()) st = Invalid(std::string("machine.") + name, "expected an integer");
      return;
    }
    *out = static_cast<int>(v);
  };
#define XCV_READ(name, member) c->member = a.data[i++];
#define XCV_READ_INT(name, member) to_int(name, a.data[i++], &c->member);
  XCV_MACHINE_NUMBERS(XCV_READ, XCV_READ_INT)
#undef XCV_READ
#undef XCV_READ_INT
  return st;
}

Status Build(const ModelData& d, Model* out) {
  if (d.format_version != kModelVersion) {
    return Status::Error(StatusCode::kUnsupported,
                         "format_version: " + std::to_string(d.format_version) +
                             " is not supported (this build reads version " +
                             std::to_string(kModelVersion) + "): regenerate it with xcv-export");
  }
  Model m;
  std::vector<std::string> strings;

  XCV_RETURN_IF_ERROR(GetString(d.machine_name, "machine_name", &m.machine.name));
  XCV_RETURN_IF_ERROR(MachineFromNumbers(d.machine, &m.machine));
  std::vector<std::string> keys, values;
  XCV_RETURN_IF_ERROR(
      GetStrings(d.machine_source_keys, "machine_source_keys", d.machine_source_keys.size, &keys));
  XCV_RETURN_IF_ERROR(
      GetStrings(d.machine_source_values, "machine_source_values", keys.size(), &values));
  for (std::size_t i = 0; i < keys.size(); ++i) m.machine.sources[keys[i]] = values[i];

  XCV_RETURN_IF_ERROR(CheckSize(d.trajectory, "trajectory", kModelDataTrajectorySize));
  TrajectoryModel& t = m.trajectory;
  Reader tr(d.trajectory);
  t.dmp.tau = tr.Next();
  t.dmp.dt = tr.Next();
  t.dmp.alpha_y = tr.Next();
  t.dmp.beta_y = tr.Next();
  t.dmp.alpha_s = tr.Next();
  t.dmp.c1 = tr.Next();
  t.dmp.c2 = tr.Next();
  t.dmp.coupling_rate_filter = tr.Next();
  t.goal.x() = tr.Next();
  t.goal.y() = tr.Next();
  t.goal_radius = tr.Next();
  t.task_range.slope_min = tr.Next();
  t.task_range.slope_max = tr.Next();
  t.task_range.depth_min = tr.Next();
  t.task_range.depth_max = tr.Next();
  tr.Fill(&t.start_model.coefficients);
  tr.Fill(&t.force_threshold.coefficients);
  t.force_threshold.min = tr.Next();
  if (d.bucket_schedule.size != 0) {
    XCV_RETURN_IF_ERROR(CheckStride(d.bucket_schedule, "bucket_schedule", 3));
  }
  const std::size_t knots = d.bucket_schedule.size / 3;
  if (knots == 1 || knots > static_cast<std::size_t>(kMaxBucketKnots)) {
    return Invalid("bucket_schedule", "expected 0 or 2 to " + std::to_string(kMaxBucketKnots) +
                                          " rows of 3 numbers, the data has " +
                                          std::to_string(knots));
  }
  t.bucket_schedule.knots = static_cast<int>(knots);
  for (std::size_t i = 0; i < d.bucket_schedule.size; ++i) {
    t.bucket_schedule.coefficients(static_cast<Eigen::Index>(i / 3),
                                   static_cast<Eigen::Index>(i % 3)) = d.bucket_schedule.data[i];
  }

  XCV_RETURN_IF_ERROR(GetActivation(d.mlp_activation1, "mlp_activation1", &t.mlp.act1));
  XCV_RETURN_IF_ERROR(GetActivation(d.mlp_activation2, "mlp_activation2", &t.mlp.act2));
  XCV_RETURN_IF_ERROR(CheckSize(d.mlp, "mlp", kModelDataMlpSize));
  Reader mr(d.mlp);
  mr.Fill(&t.mlp.input_mean);
  mr.Fill(&t.mlp.input_std);
  mr.Fill(&t.mlp.output_mean);
  mr.Fill(&t.mlp.output_std);
  mr.Fill(&t.mlp.w1);
  mr.Fill(&t.mlp.b1);
  mr.Fill(&t.mlp.w2);
  mr.Fill(&t.mlp.b2);
  mr.Fill(&t.mlp.w3);
  mr.Fill(&t.mlp.b3);

  XCV_RETURN_IF_ERROR(CheckSize(d.dynamics, "dynamics", kModelDataDynamicsSize));
  Reader dr(d.dynamics);
  m.dynamics.boom_length = dr.Next();
  m.dynamics.arm_length = dr.Next();
  m.dynamics.coulomb_velocity = dr.Next();
  for (double& p : m.dynamics.p) p = dr.Next();
  XCV_RETURN_IF_ERROR(GetStrings(d.dynamics_provenance, "dynamics_provenance", 6, &strings));
  m.dynamics.provenance =
      DynamicsProvenance{strings[0], strings[1], strings[2], strings[3], strings[4], strings[5]};

  XCV_RETURN_IF_ERROR(CheckSize(d.observer, "observer", kModelDataObserverSize));
  Reader orr(d.observer);
  orr.Fill(&m.observer.gain);
  m.observer.period = orr.Next();
  m.observer.max_dt = orr.Next();
  m.observer.min_pressure = orr.Next();
  m.observer.max_pressure = orr.Next();
  const double disc = orr.Next();
  if (disc == static_cast<double>(ObserverDiscretisation::kTustin)) {
    m.observer.discretisation = ObserverDiscretisation::kTustin;
  } else if (disc == static_cast<double>(ObserverDiscretisation::kPeriodMean)) {
    m.observer.discretisation = ObserverDiscretisation::kPeriodMean;
  } else {
    return Invalid("observer[7]", "discretisation " + std::to_string(disc) +
                                      " is not 0 (tustin) or 1 (period_mean)");
  }
  XCV_RETURN_IF_ERROR(
      DigTaskParamsFromNumbers(d.dig_task.data, d.dig_task.size, "dig_task", &m.dig_task));

  XCV_RETURN_IF_ERROR(CheckSize(d.planner, "planner", kModelDataPlannerSize));
  m.planner.modulation = d.planner_modulation;
  m.planner.retreat_factor = d.planner.data[0];
  m.planner.max_sensor_age = d.planner.data[1];
  m.planner.max_bucket_rate = d.planner.data[2];
  m.planner.force_lead = d.planner.data[3];
  m.planner.force_lead_filter = d.planner.data[4];
  m.planner.force_blend = d.planner.data[5];
  m.planner.modulation_onset = d.planner.data[6];
  m.planner.recovery_time = d.planner.data[7];
  m.planner.recovery_band = d.planner.data[8];
  m.planner.min_cut_area = d.planner.data[9];
  m.planner.tracking_relief = d.planner.data[10];

  XCV_RETURN_IF_ERROR(GetStrings(d.provenance, "provenance", 5, &strings));
  m.provenance = Provenance{strings[0], strings[1], strings[2], strings[3], strings[4]};

  XCV_RETURN_IF_ERROR(CheckStride(d.mlp_vectors, "mlp_vectors", kModelDataMlpVectorStride));
  for (std::size_t i = 0; i < d.mlp_vectors.size; i += kModelDataMlpVectorStride) {
    const double* v = d.mlp_vectors.data + i;
    m.mlp_vectors.push_back(MlpTestVector{Vec3(v[0], v[1], v[2]), Vec2(v[3], v[4])});
  }
  if (d.rollout.size < 6 || d.rollout.size % 2 != 0 || d.rollout.data == nullptr) {
    return Invalid("rollout", "expected 4 + 2 n numbers (n >= 1), the data has " +
                                  std::to_string(d.rollout.size));
  }
  RolloutTestVector& r = m.rollout_vector;
  r.task = TaskParams{d.rollout.data[0], d.rollout.data[1]};
  r.start = Vec2(d.rollout.data[2], d.rollout.data[3]);
  r.every = d.rollout_every;
  for (std::size_t i = 4; i < d.rollout.size; i += 2) {
    r.positions.emplace_back(d.rollout.data[i], d.rollout.data[i + 1]);
  }
  XCV_RETURN_IF_ERROR(CheckStride(d.force_threshold_vectors, "force_threshold_vectors",
                                  kModelDataForceVectorStride));
  for (std::size_t i = 0; i < d.force_threshold_vectors.size; i += kModelDataForceVectorStride) {
    const double* v = d.force_threshold_vectors.data + i;
    m.force_threshold_vectors.push_back(ForceThresholdTestVector{TaskParams{v[0], v[1]}, v[2]});
  }
  XCV_RETURN_IF_ERROR(
      CheckStride(d.observer_vectors, "observer_vectors", kModelDataObserverVectorStride));
  for (std::size_t i = 0; i < d.observer_vectors.size; i += kModelDataObserverVectorStride) {
    const double* v = d.observer_vectors.data + i;
    ObserverTestSample s;
    s.time = v[0];
    s.theta = Vec3(v[1], v[2], v[3]);
    s.theta_d = Vec3(v[4], v[5], v[6]);
    for (std::size_t k = 0; k < 6; ++k) s.pressure[k] = v[7 + k];
    s.f_ext = Vec3(v[13], v[14], v[15]);
    m.observer_vector.push_back(s);
  }

  XCV_RETURN_IF_ERROR(VerifyModel(m));
  std::string digest;
  XCV_RETURN_IF_ERROR(GetString(d.payload_digest, "payload_digest", &digest));
  const std::string actual = ModelPayloadDigest(m);
  if (actual != digest) {
    return Status::Error(StatusCode::kCorrupt,
                         "payload_digest: the data give a payload with sha256 " + actual +
                             ", the header was written from " + digest +
                             " (the header was edited or written by another xcv version)");
  }
  *out = std::move(m);
  return Status::Ok();
}

}  // namespace

Status ModelFromData(const ModelData& data, Model* out) {
  const std::string source = data.source != nullptr ? data.source : "<model data>";
  return Build(data, out).WithContext(source);
}

std::vector<std::string> MachineNumberNames() {
  std::vector<std::string> names;
#define XCV_NAME(name, member) names.emplace_back(name);
  XCV_MACHINE_NUMBERS(XCV_NAME, XCV_NAME)
#undef XCV_NAME
  return names;
}

std::vector<double> MachineNumbers(const MachineConfig& c) {
  std::vector<double> v;
#define XCV_VALUE(name, member) v.push_back(static_cast<double>(c.member));
  XCV_MACHINE_NUMBERS(XCV_VALUE, XCV_VALUE)
#undef XCV_VALUE
  return v;
}

bool FirstMachineNumberDifference(const MachineConfig& a, const MachineConfig& b,
                                  bool with_mass_priors, double relative_tolerance,
                                  MachineNumberDifference* out) {
  const std::vector<std::string> names = MachineNumberNames();
  const std::vector<double> va = MachineNumbers(a), vb = MachineNumbers(b);
  for (std::size_t i = 0; i < names.size(); ++i) {
    if (!with_mass_priors && names[i].rfind("mass_priors.", 0) == 0) continue;
    if (std::abs(va[i] - vb[i]) <=
        relative_tolerance * std::max(std::abs(va[i]), std::abs(vb[i]))) {
      continue;
    }
    *out = {names[i], va[i], vb[i]};
    return true;
  }
  return false;
}

}  // namespace xcv
