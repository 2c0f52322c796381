#include "xcv/sim/machine_sim.h"

#include <cmath>
#include <cstdio>

#include <Eigen/LU>

#include "xcv/sim/random.h"
#include "xcv/types.h"

namespace xcv::sim {

namespace {


bool Finite(double v) noexcept { return std::isfinite(v); }
bool Finite(const Vec3& v) noexcept { return v.allFinite(); }

Vec2 SitePos(const mjData& d, int site) noexcept {
  return Vec2(d.site_xpos[3 * site], d.site_xpos[3 * site + 1]);
}

// rel-torque of abs-torque: tau_abs = T^T tau_rel  =>  tau_rel = T^-T tau_abs.
Vec3 RelativeTorque(const Vec3& tau_abs) noexcept {
  return Vec3(tau_abs.x() + tau_abs.y() + tau_abs.z(), tau_abs.y() + tau_abs.z(), tau_abs.z());
}

}  // namespace

bool MachineSimOptions::IsValid(std::string* why) const {
  auto fail = [why](const std::string& msg) {
    if (why != nullptr) *why = msg;
    return false;
  };
  std::string front_why;
  if (!front.IsValid(&front_why)) return fail("front." + front_why);
  if (!Finite(control_period) || !(control_period > 0.0)) {
    return fail("control_period: must be > 0");
  }
  const double n = control_period / front.timestep;
  if (std::abs(n - std::round(n)) > 1e-6 || std::round(n) < 1.0) {
    return fail("control_period: must be an integer multiple of front.timestep");
  }
  for (int i = 0; i < 3; ++i) {
    if (!Finite(kp(i)) || kp(i) < 0.0) return fail("kp: must be finite and >= 0");
    if (!Finite(ki(i)) || ki(i) < 0.0) return fail("ki: must be finite and >= 0");
    if (!Finite(valve_damping(i)) || !(valve_damping(i) > 0.0)) {
      return fail("valve_damping: must be finite and > 0");
    }
    if (!Finite(max_cylinder_speed(i)) || !(max_cylinder_speed(i) > 0.0)) {
      return fail("max_cylinder_speed: must be finite and > 0");
    }
  }
  if (!Finite(angle_noise) || angle_noise < 0.0) return fail("angle_noise: must be >= 0");
  if (!Finite(rate_noise) || rate_noise < 0.0) return fail("rate_noise: must be >= 0");
  static_assert(kMaxPressureNoise == 1.0e7, "the messages name the bound");
  if (!(pressure_noise >= 0.0 && pressure_noise <= kMaxPressureNoise)) {
    return fail("pressure_noise: must be in [0, 1e7] Pa");
  }
  if (!(pressure_offset >= 0.0 && pressure_offset <= kMaxPressureNoise)) {
    return fail("pressure_offset: must be in [0, 1e7] Pa");
  }
  if (!(angle_offset >= 0.0 && angle_offset <= 0.1)) {
    return fail("angle_offset: must be in [0, 0.1] rad");
  }
  if (!(valve_time_constant >= 0.0 && valve_time_constant <= 1.0)) {
    return fail("valve_time_constant: must be in [0, 1] s");
  }
  return true;
}

MachineSim::MachineSim(const MachineConfig& config, const MachineSimOptions& options)
    : options_(options), kin_(config) {
  // The sensors' calibration errors: six pressure offsets, then three angle offsets, from the
  // machine's seed alone (the same after every Reset).
  std::mt19937_64 calibration(SplitMix64(options_.seed ^ 0x6f66667365747321ULL));
  for (double& o : offset_) o = options_.pressure_offset * sim::Gauss(calibration);
  for (int i = 0; i < 3; ++i) angle_offset_(i) = options_.angle_offset * sim::Gauss(calibration);
}

namespace {

// MuJoCo's warnings (an unstable step: "Nan, Inf or huge value in QACC ... Time = 0.0030.") go
// to the run's own error message, not to stdout and a MUJOCO_LOG.TXT left in the working
// directory by MuJoCo's default handler.
thread_local char g_last_warning[512] = "";

void KeepMujocoWarning(const char* message) {
  std::snprintf(g_last_warning, sizeof(g_last_warning), "%s", message);
}

}  // namespace

std::string MachineSim::last_warning() { return g_last_warning; }

Status MachineSim::Create(const MachineConfig& config, const MachineSimOptions& options,
                          std::unique_ptr<MachineSim>* out) {
  static const bool routed = [] {
    mju_user_warning = KeepMujocoWarning;
    return true;
  }();
  (void)routed;
  g_last_warning[0] = '\0';
  std::string why;
  if (!options.IsValid(&why)) {
    return Status::Error(StatusCode::kInvalidArgument, "MachineSimOptions: " + why);
  }
  std::unique_ptr<MachineSim> sim(new MachineSim(config, options));
  XCV_RETURN_IF_ERROR(LoadFrontModel(config, options.front, &sim->model_));
  XCV_RETURN_IF_ERROR(FindFrontIndices(*sim->model_, &sim->idx_));
  sim->data_.reset(mj_makeData(sim->model_.get()));
  if (sim->data_ == nullptr) {
    return Status::Error(StatusCode::kInvalidArgument, "MachineSim: mj_makeData failed");
  }
  const CylinderSpec* specs[3] = {&config.boom_cylinder, &config.arm_cylinder,
                                  &config.bucket_cylinder};
  for (int i = 0; i < 3; ++i) {
    sim->cylinders_[static_cast<std::size_t>(i)] = MakeCylinderHydraulics(
        *specs[i], config.hydraulics, options.valve_damping(i), options.max_cylinder_speed(i));
  }
  sim->substeps_ = static_cast<int>(std::lround(options.control_period / options.front.timestep));
  const FrontReference ref = FrontReferencePose(config);
  if (!sim->Reset(sim->kin_.Absolute(ref.rel))) {
    return Status::Error(StatusCode::kInvalidArgument,
                         "MachineSim: cannot assemble the front in its reference pose");
  }
  *out = std::move(sim);
  return Status::Ok();
}

double MachineSim::time() const noexcept { return data_->time; }

Vec3 MachineSim::theta() const noexcept {
  const double* q = data_->qpos;
  return kin_.Absolute(Vec3(q[idx_.q_boom], q[idx_.q_arm], q[idx_.q_bucket]));
}

Vec3 MachineSim::theta_dot() const noexcept {
  const double* v = data_->qvel;
  return kin_.Absolute(Vec3(v[idx_.q_boom], v[idx_.q_arm], v[idx_.q_bucket]));
}

Vec2 MachineSim::linkage_angles() const noexcept {
  return Vec2(data_->qpos[idx_.q_guide], data_->qpos[idx_.q_push]);
}

Vec2 MachineSim::tooth() const noexcept { return kin_.Forward(theta()).head<2>(); }

Vec3 MachineSim::actuation_torque() const noexcept {
  return kin_.JointTorquesFromCylinderForces(theta(), force_);
}

bool MachineSim::healthy() const noexcept {
  return data_->warning[mjWARN_BADQPOS].number == 0 && data_->warning[mjWARN_BADQVEL].number == 0 &&
         data_->warning[mjWARN_BADQACC].number == 0;
}

Vec3 MachineSim::StaticHoldingForces() const noexcept {
  const mjModel& m = *model_;
  const mjData& d = *data_;
  const int nv = m.nv;  // 5, checked by FindFrontIndices
  // Loop-closure Jacobian J_c = d(K on guide - K on push)/dq (rows x, y; z is identically 0).
  double jg[3 * 5], jp[3 * 5];
  mj_jacSite(&m, &d, jg, nullptr, idx_.site_linkage_joint);
  mj_jacSite(&m, &d, jp, nullptr, idx_.site_linkage_joint_push);
  Eigen::Matrix<double, 2, 5> jc;
  for (int r = 0; r < 2; ++r) {
    for (int c = 0; c < nv; ++c) jc(r, c) = jg[r * nv + c] - jp[r * nv + c];
  }
  Mat2 jl;
  jl.col(0) = jc.col(idx_.q_guide);
  jl.col(1) = jc.col(idx_.q_push);
  const Mat2 jl_inv = jl.inverse();
  // V: dq / d rel_i along the constrained motion (columns boom, arm, bucket).
  Eigen::Matrix<double, 5, 3> v = Eigen::Matrix<double, 5, 3>::Zero();
  const int main_dof[3] = {idx_.q_boom, idx_.q_arm, idx_.q_bucket};
  for (int i = 0; i < 3; ++i) {
    v(main_dof[i], i) = 1.0;
    const Vec2 x = -jl_inv * jc.col(main_dof[i]);
    v(idx_.q_guide, i) = x.x();
    v(idx_.q_push, i) = x.y();
  }
  // Generalized gravity force Q_g = sum_b J_com,b^T m_b g.
  Eigen::Matrix<double, 5, 1> qg = Eigen::Matrix<double, 5, 1>::Zero();
  double jb[3 * 5];
  for (int b = 1; b < m.nbody; ++b) {
    mj_jacBodyCom(&m, &d, jb, nullptr, b);
    for (int c = 0; c < nv; ++c) {
      double s = 0.0;
      for (int r = 0; r < 3; ++r) s += jb[r * nv + c] * m.opt.gravity[r];
      qg(c) += m.body_mass[b] * s;
    }
  }
  // Actuator moments along the constrained motion: (A V)^T F = -V^T Q_g.
  Mat3 av;
  for (int a = 0; a < 3; ++a) {
    for (int i = 0; i < 3; ++i) {
      double s = 0.0;
      for (int c = 0; c < nv; ++c) s += d.actuator_moment[idx_.actuator[a] * nv + c] * v(c, i);
      av(a, i) = s;
    }
  }
  const Vec3 rhs = -(v.transpose() * qg);
  return av.transpose().partialPivLu().solve(rhs);
}

Vec3 MachineSim::GravityCompensation(const Vec3& th) const noexcept {
  const MachineConfig& c = kin_.config();
  const MassPriors& mp = c.mass_priors;
  const double g = -model_->opt.gravity[1];
  auto lever = [](double angle, const Vec2& com) { return (Rot2(angle) * com).x(); };
  const double t1 = mp.boom.mass * lever(th.x(), mp.boom.com) +
                    (mp.arm.mass + mp.bucket.mass) * c.boom_length * std::cos(th.x());
  const double t2 =
      mp.arm.mass * lever(th.y(), mp.arm.com) + mp.bucket.mass * c.arm_length * std::cos(th.y());
  const double t3 = mp.bucket.mass * lever(th.z(), mp.bucket.com);
  return g * Vec3(t1, t2, t3);
}

bool MachineSim::Reset(const Vec3& theta0, std::uint64_t seed) noexcept {
  if (!Finite(theta0)) return false;
  const FrontPoints p = kin_.Pivots(theta0);
  if (!p.linkage_joint.allFinite()) return false;
  mjModel* m = model_.get();
  mjData* d = data_.get();
  mj_resetData(m, d);
  SetFrontPose(*m, kin_, idx_, theta0, d);
  mj_forward(m, d);

  rng_.seed(seed);
  target_ = theta0;
  wrench_ = BucketWrench();
  demand_ = Vec3::Zero();
  integrator_ = Vec3::Zero();
  arm_ = kin_.MomentArms(theta0);
  bias_ = Vec3::Zero();
  if (options_.gravity_compensation) {
    bias_ = RelativeTorque(GravityCompensation(theta0)).cwiseQuotient(arm_);
  }
  if (options_.preload_integrators) {
    // The rate demand whose valve stall forces hold the pose (see Step).
    demand_ = StaticHoldingForces();
    Vec3 w_rel;
    for (int i = 0; i < 3; ++i) {
      const double b = cylinders_[static_cast<std::size_t>(i)].valve_damping;
      w_rel(i) = (demand_(i) - bias_(i)) / (b * arm_(i));
    }
    integrator_ = kin_.Absolute(w_rel);
  }
  spool_ = integrator_;  // at rest: the opening that holds the pose
  for (int i = 0; i < 3; ++i) {
    const std::size_t k = static_cast<std::size_t>(i);
    const double f = ValveForce(cylinders_[k], demand_(i), 0.0, &saturated_[k]);
    force_(i) = f;
    d->ctrl[idx_.actuator[i]] = f;
    const ChamberPressures cp = PressuresForForce(cylinders_[k], f);
    pressure_[2 * k] = cp.head;
    pressure_[2 * k + 1] = cp.rod;
  }
  mean_pressure_ = pressure_;
  mean_actuation_ = actuation_torque();
  mean_external_force_ = Vec2::Zero();
  mean_external_torque_ = Vec3::Zero();
  Sample();
  return true;
}

const SensorReadings& MachineSim::Step(const Vec3& theta_target,
                                       const Vec3& rate_feedforward) noexcept {
  if (Finite(theta_target)) target_ = theta_target;
  const double dt = options_.control_period;
  const Vec3 th = readings_.theta;
  // Angle errors wrapped into [-pi, pi]: any 2 pi representative of a target is the same pose.
  Vec3 e;
  for (int i = 0; i < 3; ++i) e(i) = std::remainder(target_(i) - th(i), 2.0 * kPi);
  // PI (+ feed-forward): absolute joint-rate demand (the valve openings, in joint terms).
  const Vec3 w_ff = Finite(rate_feedforward) ? rate_feedforward : Vec3::Zero();
  const Vec3 w_pi = w_ff + options_.kp.cwiseProduct(e) + integrator_;
  // The spools: a first-order lag of the demand held over the period. The forces are set once
  // per period, from the lag's mean over it; the state moves on to its value at the end.
  Vec3 w_cmd = w_pi;
  if (options_.valve_time_constant > 0.0) {
    const double tc = options_.valve_time_constant;
    const double a = std::exp(-dt / tc);
    w_cmd = w_pi + (tc / dt) * (1.0 - a) * (spool_ - w_pi);
    spool_ = a * spool_ + (1.0 - a) * w_pi;
  } else {
    spool_ = w_pi;
  }
  // Relative rates -> cylinder speed demands (flow-limited) -> valve stall forces b v_cmd.
  const Vec3 w_rel(w_cmd.x(), w_cmd.y() - w_cmd.x(), w_cmd.z() - w_cmd.y());
  arm_ = kin_.MomentArms(th);
  bias_ = Vec3::Zero();
  if (options_.gravity_compensation) {
    bias_ = RelativeTorque(GravityCompensation(th)).cwiseQuotient(arm_);
  }
  for (int i = 0; i < 3; ++i) {
    const double v_cmd = arm_(i) * w_rel(i);
    bool limited = false;
    double f = StallForce(cylinders_[static_cast<std::size_t>(i)], v_cmd, &limited) + bias_(i);
    if (!Finite(f)) f = 0.0;
    demand_(i) = f;
    limit_dir_(i) = limited ? (v_cmd > 0.0 ? 1.0 : -1.0) : 0.0;
  }
  std::array<double, 6> p_sum = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
  Vec3 act_sum = Vec3::Zero(), ext_sum = Vec3::Zero();
  Vec2 force_sum = Vec2::Zero();
  for (int s = 0; s < substeps_; ++s) {
    Substep();
    for (std::size_t k = 0; k < 6; ++k) p_sum[k] += pressure_[k];
    const Vec3 th_s = theta();
    act_sum += kin_.JointTorquesFromCylinderForces(th_s, force_);
    force_sum += wrench_.force;
    ext_sum += BucketForceTorques(kin_, th_s, wrench_.force, wrench_.point);
  }
  const double inv = 1.0 / static_cast<double>(substeps_);
  for (std::size_t k = 0; k < 6; ++k) mean_pressure_[k] = p_sum[k] * inv;
  mean_actuation_ = act_sum * inv;
  mean_external_force_ = force_sum * inv;
  mean_external_torque_ = ext_sum * inv;
  // Conditional integration (anti-windup): an integrator is frozen while its increment would
  // drive a cylinder that hit relief or the flow limit in this period further into the limit.
  // The increment dz_j of absolute joint j moves cylinder j's speed demand by m_j dz_j and
  // cylinder j + 1's by -m_{j+1} dz_j (w_rel = T w).
  const Vec3 dz = dt * options_.ki.cwiseProduct(e);
  for (int j = 0; j < 3; ++j) {
    bool freeze = limit_dir_(j) != 0.0 && arm_(j) * dz(j) * limit_dir_(j) > 0.0;
    if (j < 2) {
      freeze =
          freeze || (limit_dir_(j + 1) != 0.0 && -arm_(j + 1) * dz(j) * limit_dir_(j + 1) > 0.0);
    }
    if (!freeze && Finite(dz(j))) integrator_(j) += dz(j);
  }
  Sample();
  return readings_;
}

void MachineSim::Substep() noexcept {
  const mjModel* m = model_.get();
  mjData* d = data_.get();
  mj_step1(m, d);
  for (int i = 0; i < 3; ++i) {
    const std::size_t k = static_cast<std::size_t>(i);
    const CylinderHydraulics& c = cylinders_[k];
    const int a = idx_.actuator[i];
    const double v = d->actuator_velocity[a];
    const double f = ValveForce(c, demand_(i), v, &saturated_[k]);
    force_(i) = f;
    d->ctrl[a] = f;
    if (saturated_[k]) limit_dir_(i) = f > 0.0 ? 1.0 : -1.0;
  }
  double* xfrc = d->xfrc_applied + 6 * idx_.body_bucket;
  if (contact_ != nullptr) {
    BucketState st;
    st.time = d->time;
    const double* q = d->qvel;
    const Vec3 w = kin_.Absolute(Vec3(q[idx_.q_boom], q[idx_.q_arm], q[idx_.q_bucket]));
    const double* qp = d->qpos;
    const Vec3 th = kin_.Absolute(Vec3(qp[idx_.q_boom], qp[idx_.q_arm], qp[idx_.q_bucket]));
    const Vec2 p1 = kin_.config().boom_foot;
    const Vec2 p2 = SitePos(*d, idx_.site_arm_pivot);
    st.pivot = SitePos(*d, idx_.site_bucket_pivot);
    st.tooth = SitePos(*d, idx_.site_tooth);
    st.pivot_velocity = w.x() * Perp(p2 - p1) + w.y() * Perp(st.pivot - p2);
    st.tooth_velocity = st.pivot_velocity + w.z() * Perp(st.tooth - st.pivot);
    st.phi = th.z();
    st.phi_rate = w.z();
    st.tooth_point = st.tooth;
    st.heel_point = SitePos(*d, idx_.site_heel);
    st.back_point = SitePos(*d, idx_.site_back);
    wrench_ = contact_->Update(st, m->opt.timestep);
    const Vec2 com(d->xipos[3 * idx_.body_bucket], d->xipos[3 * idx_.body_bucket + 1]);
    const Vec2 r = wrench_.point - com;
    const bool ok = wrench_.force.allFinite() && r.allFinite();
    xfrc[0] = ok ? wrench_.force.x() : 0.0;
    xfrc[1] = ok ? wrench_.force.y() : 0.0;
    xfrc[2] = 0.0;
    xfrc[3] = 0.0;
    xfrc[4] = 0.0;
    xfrc[5] = ok ? r.x() * wrench_.force.y() - r.y() * wrench_.force.x() : 0.0;
  } else {
    for (int i = 0; i < 6; ++i) xfrc[i] = 0.0;
  }
  mj_step2(m, d);
  for (std::size_t k = 0; k < 3; ++k) {
    const ChamberPressures cp = PressuresForForce(cylinders_[k], force_(static_cast<int>(k)));
    pressure_[2 * k] = cp.head;
    pressure_[2 * k + 1] = cp.rod;
  }
}

Vec3 BucketForceTorques(const Kinematics& kin, const Vec3& theta, const Vec2& force,
                        const Vec2& point) noexcept {
  // point = P1 + L1 e(th1) + L2 e(th2) + (point - P3), the last part rigid with th3, so
  // d point / d th_j = perp of the lever arm of each link, and tau_j = (d point/d th_j) . F.
  const FrontPoints p = kin.Pivots(theta);
  const Vec2 d1 = Perp(p.arm_pivot - p.boom_foot);
  const Vec2 d2 = Perp(p.bucket_pivot - p.arm_pivot);
  const Vec2 d3 = Perp(point - p.bucket_pivot);
  return Vec3(d1.dot(force), d2.dot(force), d3.dot(force));
}

double MachineSim::Gauss() noexcept {
  return sim::Gauss(rng_);
}

void MachineSim::Sample() noexcept {
  readings_.time = data_->time;
  const Vec3 th = theta(), w = theta_dot();
  for (int i = 0; i < 3; ++i) {
    readings_.theta(i) = th(i) + angle_offset_(i) + options_.angle_noise * Gauss();
  }
  for (int i = 0; i < 3; ++i) readings_.theta_dot(i) = w(i) + options_.rate_noise * Gauss();
  for (std::size_t k = 0; k < 6; ++k) {
    const double p = mean_pressure_[k] + offset_[k] + options_.pressure_noise * Gauss();
    readings_.pressure[k] = p > 0.0 ? p : 0.0;
  }
  readings_.swing = 0.0;
}

}  // namespace xcv::sim
