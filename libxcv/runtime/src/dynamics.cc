#include "xcv/dynamics.h"

#include <cmath>
#include <cstdio>

#include <Eigen/Cholesky>
#include <Eigen/LU>

#include "xcv/model_data.h"
#include "xcv/types.h"

namespace xcv {
namespace {

std::string Num(double v, const char* format = "%.17g") {
  char buf[32];
  std::snprintf(buf, sizeof(buf), format, v);
  return buf;
}

// Relative rates rel_d = T theta_d and the map of relative-joint torques to absolute ones,
// tau_abs = T^T tau_rel.
Vec3 RelativeRates(const Vec3& w) noexcept { return Vec3(w.x(), w.y() - w.x(), w.z() - w.y()); }
Vec3 AbsoluteTorque(const Vec3& t) noexcept { return Vec3(t.x() - t.y(), t.y() - t.z(), t.z()); }

Json ProvenanceToJson(const DynamicsProvenance& p) {
  return Json{
      {"tool", p.tool},     {"tool_version", p.tool_version}, {"created", p.created},
      {"method", p.method}, {"data_digest", p.data_digest},   {"description", p.description}};
}

Status ParseProvenance(const Json& j, const std::string& path, DynamicsProvenance* p) {
  XCV_RETURN_IF_ERROR(CheckKnownKeys(
      j, path, {"tool", "tool_version", "created", "method", "data_digest", "description"}));
  XCV_RETURN_IF_ERROR(GetString(j, path, "tool", &p->tool));
  XCV_RETURN_IF_ERROR(GetString(j, path, "tool_version", &p->tool_version));
  XCV_RETURN_IF_ERROR(GetString(j, path, "created", &p->created));
  XCV_RETURN_IF_ERROR(GetString(j, path, "method", &p->method));
  XCV_RETURN_IF_ERROR(GetString(j, path, "data_digest", &p->data_digest));
  return GetString(j, path, "description", &p->description);
}

}  // namespace

bool DynamicsParams::IsValid(std::string* why) const {
  auto fail = [why](const std::string& msg) {
    if (why != nullptr) *why = msg;
    return false;
  };
  for (int k = 0; k < kNumDynamicsParams; ++k) {
    const double v = p[static_cast<std::size_t>(k)];
    const std::string name =
        std::string("parameters.") + kDynamicsParamNames[static_cast<std::size_t>(k)];
    if (!std::isfinite(v)) return fail(name + ": not a finite number");
    if (!(std::abs(v) < kMaxDynamicsParam)) {
      return fail(name + ": " + Num(v, "%g") + " is not within +-" + Num(kMaxDynamicsParam, "%g") +
                  " (plausibility bound, SI units)");
    }
  }
  // The link lengths within the machine config's plausibility bound.
  const auto length_ok = [](double l) { return l > 0.0 && l < kMachineMaxLength; };
  const std::string range = ": must be in (0, " + Num(kMachineMaxLength, "%g") + ") m";
  if (!length_ok(boom_length)) return fail("boom_length" + range);
  if (!length_ok(arm_length)) return fail("arm_length" + range);
  if (!std::isfinite(coulomb_velocity) || coulomb_velocity < 0.0) {
    return fail("coulomb_velocity: must be >= 0");
  }
  for (int k = kBoomFc; k <= kBucketFv; ++k) {
    if (p[static_cast<std::size_t>(k)] < 0.0) {
      return fail(std::string("parameters.") + kDynamicsParamNames[static_cast<std::size_t>(k)] +
                  ": must be >= 0");
    }
  }
  const char* j_names[3] = {"parameters.boom.j", "parameters.arm.j", "parameters.bucket.j"};
  const double j[3] = {p[kBoomJ], p[kArmJ], p[kBucketJ]};
  for (int i = 0; i < 3; ++i) {
    if (!(j[i] > 0.0)) return fail(std::string(j_names[i]) + ": must be > 0");
  }
  // 2x2 principal minors over all angles: j_i j_k > (l_i |a_k|)^2 (max of (a . e(d))^2).
  const double l[2] = {boom_length, arm_length};
  const Vec2 a[3] = {Vec2(p[kBoomMx], p[kBoomMy]), Vec2(p[kArmMx], p[kArmMy]),
                     Vec2(p[kBucketMx], p[kBucketMy])};
  for (int i = 0; i < 2; ++i) {
    for (int k = i + 1; k < 3; ++k) {
      const double off = l[i] * a[k].norm();
      if (!(j[i] * j[k] > off * off)) {
        return fail(std::string(j_names[i]) + ": the inertia matrix is not positive definite (" +
                    j_names[i] + " * " + j_names[k] + " <= (coupling)^2)");
      }
    }
  }
  // Determinant on a grid of the relative angles (M depends on th1 - th2 and th2 - th3 only).
  const Dynamics dyn(*this);
  constexpr int kGrid = 72;
  for (int u = 0; u < kGrid; ++u) {
    for (int v = 0; v < kGrid; ++v) {
      const double d12 = 2.0 * kPi * u / kGrid, d23 = 2.0 * kPi * v / kGrid;
      const Mat3 m = dyn.MassMatrix(Vec3(0.0, -d12, -d12 - d23));
      if (!(m.determinant() > 0.0)) {
        return fail("parameters: the inertia matrix is not positive definite at th1 - th2 = " +
                    Num(d12) + " rad, th2 - th3 = " + Num(d23) + " rad");
      }
    }
  }
  return true;
}

std::array<double, kNumDynamicsParams> BaseParametersFromRaw(
    double boom_length, double arm_length, const LinkMass& boom, const LinkMass& arm,
    const LinkMass& bucket, const Vec3& coulomb, const Vec3& viscous) noexcept {
  const double l1 = boom_length, l2 = arm_length;
  const double m23 = arm.mass + bucket.mass;
  std::array<double, kNumDynamicsParams> p{};
  p[kBoomMx] = boom.mass * boom.com.x() + m23 * l1;
  p[kBoomMy] = boom.mass * boom.com.y();
  p[kBoomJ] = boom.inertia + boom.mass * boom.com.squaredNorm() + m23 * l1 * l1;
  p[kArmMx] = arm.mass * arm.com.x() + bucket.mass * l2;
  p[kArmMy] = arm.mass * arm.com.y();
  p[kArmJ] = arm.inertia + arm.mass * arm.com.squaredNorm() + bucket.mass * l2 * l2;
  p[kBucketMx] = bucket.mass * bucket.com.x();
  p[kBucketMy] = bucket.mass * bucket.com.y();
  p[kBucketJ] = bucket.inertia + bucket.mass * bucket.com.squaredNorm();
  for (int k = 0; k < 3; ++k) {
    p[static_cast<std::size_t>(kBoomFc + k)] = coulomb(k);
    p[static_cast<std::size_t>(kBoomFv + k)] = viscous(k);
  }
  return p;
}

DynamicsParams DynamicsParamsFromPriors(const MachineConfig& config, const Vec3& coulomb,
                                        const Vec3& viscous) {
  DynamicsParams d;
  const MassPriors& m = config.mass_priors;
  d.p = BaseParametersFromRaw(config.boom_length, config.arm_length, m.boom, m.arm, m.bucket,
                              coulomb, viscous);
  d.boom_length = config.boom_length;
  d.arm_length = config.arm_length;
  d.provenance.method = "mass priors";
  d.provenance.description = "base parameters of the mass priors of machine \"" + config.name +
                             "\" (bucket linkage lumped into the bucket)";
  return d;
}

Status CheckDynamicsParams(const DynamicsParams& params, const MachineConfig& config) {
  std::string why;
  if (!params.IsValid(&why)) return Status::Error(StatusCode::kInvalidArgument, why);
  if (std::abs(params.boom_length - config.boom_length) > 1e-9) {
    return Status::Error(StatusCode::kInvalidArgument,
                         "boom_length: parameters folded with " + Json(params.boom_length).dump() +
                             " m, machine \"" + config.name + "\" has " +
                             Json(config.boom_length).dump() + " m");
  }
  if (std::abs(params.arm_length - config.arm_length) > 1e-9) {
    return Status::Error(StatusCode::kInvalidArgument,
                         "arm_length: parameters folded with " + Json(params.arm_length).dump() +
                             " m, machine \"" + config.name + "\" has " +
                             Json(config.arm_length).dump() + " m");
  }
  return Status::Ok();
}

Json DynamicsParamsToJson(const DynamicsParams& params) {
  Json values = Json::object();
  for (std::size_t k = 0; k < kDynamicsParamNames.size(); ++k) {
    values[kDynamicsParamNames[k]] = params.p[k];
  }
  return Json{{"format", kDynamicsFormat},
              {"version", kDynamicsVersion},
              {"boom_length", params.boom_length},
              {"arm_length", params.arm_length},
              {"coulomb_velocity", params.coulomb_velocity},
              {"parameters", values},
              {"provenance", ProvenanceToJson(params.provenance)}};
}

Status ParseDynamicsParams(const Json& j, const std::string& source, DynamicsParams* out,
                           std::optional<MachineConfig>* machine) {
  const Status st = [&]() -> Status {
    if (!j.is_object()) return Status::Error(StatusCode::kParseError, "expected an object");
    XCV_RETURN_IF_ERROR(CheckFormatVersion(j, kDynamicsFormat, kDynamicsVersion));
    XCV_RETURN_IF_ERROR(
        CheckKnownKeys(j, "",
                       {"format", "version", "boom_length", "arm_length", "coulomb_velocity",
                        "parameters", "provenance", "machine"}));
    std::optional<MachineConfig> identified_on;
    if (j.contains("machine")) {
      MachineConfig m;
      XCV_RETURN_IF_ERROR(ParseMachineConfig(j.at("machine"), "machine", &m));
      identified_on = std::move(m);
    }
    DynamicsParams d;
    XCV_RETURN_IF_ERROR(GetNumber(j, "", "boom_length", &d.boom_length));
    XCV_RETURN_IF_ERROR(GetNumber(j, "", "arm_length", &d.arm_length));
    XCV_RETURN_IF_ERROR(GetNumber(j, "", "coulomb_velocity", &d.coulomb_velocity));
    const Json* values = nullptr;
    XCV_RETURN_IF_ERROR(GetObject(j, "", "parameters", &values));
    for (auto it = values->begin(); it != values->end(); ++it) {
      bool known = false;
      for (const char* name : kDynamicsParamNames) known = known || it.key() == name;
      if (!known) {
        return Status::Error(StatusCode::kInvalidArgument,
                             "parameters." + it.key() + ": unknown parameter");
      }
    }
    for (std::size_t k = 0; k < kDynamicsParamNames.size(); ++k) {
      XCV_RETURN_IF_ERROR(GetNumber(*values, "parameters", kDynamicsParamNames[k], &d.p[k]));
    }
    const Json* prov = nullptr;
    XCV_RETURN_IF_ERROR(GetObject(j, "", "provenance", &prov));
    XCV_RETURN_IF_ERROR(ParseProvenance(*prov, "provenance", &d.provenance));
    std::string why;
    if (!d.IsValid(&why)) return Status::Error(StatusCode::kInvalidArgument, why);
    if (identified_on) XCV_RETURN_IF_ERROR(CheckDynamicsParams(d, *identified_on));
    *out = std::move(d);
    if (machine != nullptr) *machine = std::move(identified_on);
    return Status::Ok();
  }();
  return st.WithContext(source);
}

Status CheckDynamicsMachine(const std::optional<MachineConfig>& identified_on,
                            const MachineConfig& config) {
  if (!identified_on) return Status::Ok();
  if (identified_on->name != config.name) {
    return Status::Error(StatusCode::kInvalidArgument,
                         "machine: identified on \"" + identified_on->name +
                             "\", not on the machine \"" + config.name + "\"");
  }
  MachineNumberDifference d;
  if (!FirstMachineNumberDifference(*identified_on, config, false, 1e-9, &d)) {
    return Status::Ok();
  }
  return Status::Error(StatusCode::kInvalidArgument,
                       "machine: " + d.field + ": identified on " + Json(d.a).dump() +
                           ", machine \"" + config.name + "\" has " + Json(d.b).dump() +
                           " (dynamics belong to the machine they were identified on)");
}

Status DynamicsParamsText(const std::string& path, const DynamicsParams& params, std::string* text,
                          const MachineConfig* machine) {
  std::string why;
  if (!params.IsValid(&why)) {
    return Status::Error(StatusCode::kInvalidArgument, path + " (not written): " + why);
  }
  Json j = DynamicsParamsToJson(params);
  if (machine != nullptr) {
    XCV_RETURN_IF_ERROR(CheckDynamicsParams(params, *machine).WithContext(path + " (not written)"));
    j["machine"] = MachineConfigToJson(*machine);
    j["machine"].erase("sources");  // documentation, in the machine config file
  }
  *text = DumpJson(j, 1) + "\n";
  return Status::Ok();
}

// --- Dynamics ---------------------------------------------------------------------------------

Dynamics::Dynamics(const DynamicsParams& params) noexcept
    : p_(params.p), l_{params.boom_length, params.arm_length}, eps_(params.coulomb_velocity) {}

double Dynamics::Sign(double v) const noexcept {
  if (eps_ > 0.0) return std::tanh(v / eps_);
  return v > 0.0 ? 1.0 : (v < 0.0 ? -1.0 : 0.0);
}

Mat3 Dynamics::MassMatrix(const Vec3& th) const noexcept {
  Mat3 m;
  for (int i = 0; i < 3; ++i) m(i, i) = p_[static_cast<std::size_t>(3 * i + 2)];
  for (int i = 0; i < 2; ++i) {
    for (int k = i + 1; k < 3; ++k) {
      const double d = th(i) - th(k);
      const double x = p_[static_cast<std::size_t>(3 * k)];
      const double y = p_[static_cast<std::size_t>(3 * k + 1)];
      m(i, k) = m(k, i) = l_[i] * (x * std::cos(d) + y * std::sin(d));
    }
  }
  return m;
}

Mat3 Dynamics::MassDerivative(const Vec3& th) const noexcept {
  Mat3 dm = Mat3::Zero();
  for (int i = 0; i < 2; ++i) {
    for (int k = i + 1; k < 3; ++k) {
      const double d = th(i) - th(k);
      const double x = p_[static_cast<std::size_t>(3 * k)];
      const double y = p_[static_cast<std::size_t>(3 * k + 1)];
      dm(i, k) = l_[i] * (-x * std::sin(d) + y * std::cos(d));
      dm(k, i) = -dm(i, k);
    }
  }
  return dm;
}

Mat3 Dynamics::Coriolis(const Vec3& th, const Vec3& w) const noexcept {
  const Mat3 dm = MassDerivative(th);
  Mat3 c;
  for (int i = 0; i < 3; ++i) {
    for (int k = 0; k < 3; ++k) c(i, k) = -dm(i, k) * w(k);
  }
  return c;
}

Vec3 Dynamics::Gravity(const Vec3& th) const noexcept {
  Vec3 g;
  for (int i = 0; i < 3; ++i) {
    const double x = p_[static_cast<std::size_t>(3 * i)];
    const double y = p_[static_cast<std::size_t>(3 * i + 1)];
    g(i) = kGravity * (x * std::cos(th(i)) - y * std::sin(th(i)));
  }
  return g;
}

Vec3 Dynamics::Friction(const Vec3& w) const noexcept {
  const Vec3 v = RelativeRates(w);
  Vec3 t;
  for (int k = 0; k < 3; ++k) {
    t(k) = p_[static_cast<std::size_t>(kBoomFc + k)] * Sign(v(k)) +
           p_[static_cast<std::size_t>(kBoomFv + k)] * v(k);
  }
  return AbsoluteTorque(t);
}

Vec3 Dynamics::Beta(const Vec3& th, const Vec3& w) const noexcept {
  // (C^T w)_i = sum_k C_ki w_k = w_i sum_k D_ik w_k.
  const Vec3 dw = MassDerivative(th) * w;
  return Gravity(th) - w.cwiseProduct(dw);
}

Vec3 Dynamics::Momentum(const Vec3& th, const Vec3& w) const noexcept { return MassMatrix(th) * w; }

Vec3 Dynamics::InverseDynamics(const Vec3& th, const Vec3& w, const Vec3& a) const noexcept {
  return MassMatrix(th) * a + Coriolis(th, w) * w + Gravity(th) + Friction(w);
}

Vec3 Dynamics::ForwardDynamics(const Vec3& th, const Vec3& w, const Vec3& tau) const noexcept {
  const Vec3 rhs = tau - Coriolis(th, w) * w - Gravity(th) - Friction(w);
  return MassMatrix(th).llt().solve(rhs);
}

DynamicsRegressor Dynamics::Regressor(const Vec3& th, const Vec3& w, const Vec3& a) const noexcept {
  DynamicsRegressor y = DynamicsRegressor::Zero();
  for (int k = 0; k < 3; ++k) {
    // Gravity and the pivot inertia of link k.
    y(k, 3 * k) = kGravity * std::cos(th(k));
    y(k, 3 * k + 1) = -kGravity * std::sin(th(k));
    y(k, 3 * k + 2) = a(k);
    // Coupling of the first moment of link k with every proximal link i through l_i:
    // M_ik = l_i (mx_k cos d + my_k sin d), d = th_i - th_k, and the centrifugal terms
    // n_i = -D_ik w_k^2, n_k = D_ik w_i^2 with D_ik = l_i (-mx_k sin d + my_k cos d).
    for (int i = 0; i < k; ++i) {
      const double d = th(i) - th(k);
      const double c = std::cos(d), s = std::sin(d), li = l_[i];
      y(i, 3 * k) += li * (c * a(k) + s * w(k) * w(k));
      y(k, 3 * k) += li * (c * a(i) - s * w(i) * w(i));
      y(i, 3 * k + 1) += li * (s * a(k) - c * w(k) * w(k));
      y(k, 3 * k + 1) += li * (s * a(i) + c * w(i) * w(i));
    }
  }
  // Friction on relative joint k acts on the absolute rows as the column T^T e_k.
  const Vec3 v = RelativeRates(w);
  for (int k = 0; k < 3; ++k) {
    const double sg = Sign(v(k));
    y(k, kBoomFc + k) += sg;
    y(k, kBoomFv + k) += v(k);
    if (k > 0) {
      y(k - 1, kBoomFc + k) -= sg;
      y(k - 1, kBoomFv + k) -= v(k);
    }
  }
  return y;
}

}  // namespace xcv
