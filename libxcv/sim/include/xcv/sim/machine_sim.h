// MachineSim: the simulated machine for closed-loop runs. It holds the MuJoCo front
// (front_model.h), the hydraulic cylinders (hydraulics.h) and the machine's own low-level joint
// controller, and exposes what the on-board computer sees: every Step(theta_target) advances one
// 10 ms control period and returns the sensor readings (IMU angles and rates, cylinder
// pressures), like the real machine whose manufacturer PI loop tracks the joint targets.
//
// Per control period:
//  1. The machine's PI on the ABSOLUTE angles as the IMUs report them (the readings of the
//     previous Step): e = theta_target - theta_meas (wrapped into [-pi, pi]), w = w_ff + Kp e + z,
//     z += Ki e dt unless that would drive a cylinder that hit relief or its flow limit in the
//     period further into it (conditional-integration anti-windup). Like the manufacturer's loop,
//     which moves the valve spools, the PI output w is a joint-rate demand [rad/s] (valve openings
//     in joint terms). w_ff is an optional joint-rate feed-forward [rad/s] (the rate of the target,
//     as an automation interface that takes position and velocity references would accept; zero
//     by default, as the expert's lever commands have none).
//     With valve_time_constant > 0 the spools follow w as a first-order lag, and the lagged
//     opening takes w's place below.
//  2. w -> relative rates T w -> cylinder speed demands v_i = m_i(theta_meas) (T w)_i, capped
//     by the flow limit -> valve stall forces F_i = b_i v_i (b = valve damping, hydraulics.h).
//     As torques conjugate to the absolute angles this is tau = D(theta) w with
//     D = T^T diag(b_i m_i^2) T: a PI with the valves' pose-dependent gain, and the forces are
//     exactly the inverse of Kinematics::JointTorquesFromCylinderForces of tau. There is no
//     derivative term and no gravity feed-forward: the damping is the valves' (F = F_stall - b v,
//     a plant property), the load is carried by the integrator. Optionally (off by default) a
//     static gravity-compensation force from the mass priors is added, as a controller that
//     knows its own front could do.
//  3. Physics substeps (period / timestep of them): each applies
//     F = ValveForce(stall force, cylinder speed) to the tendon actuators, asks the contact
//     model (if any) for the wrench on the bucket and applies it (xfrc_applied at the bucket
//     COM, with the moment of the force about the COM).
//  4. Readings at the end of the period: true values plus seeded Gaussian noise.
//
// Reset(theta0) puts the front at rest at theta0 with the four-bar assembled exactly and, by
// default, the PI integrators preloaded with the rate demand whose stall forces are MuJoCo's
// static holding forces (the machine was holding that pose), so a run starts in equilibrium.
//
// Everything is deterministic: same config, options, seed and inputs give bit-identical
// readings. Step is noexcept and never allocates. Not thread-safe; one instance per thread.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <random>
#include <string>

#include "xcv/kinematics.h"
#include "xcv/machine_config.h"
#include "xcv/sim/bucket_contact.h"
#include "xcv/sim/front_model.h"
#include "xcv/sim/hydraulics.h"
#include "xcv/status.h"
#include "xcv/types.h"

namespace xcv::sim {

struct MachineSimOptions {
  FrontModelOptions front;       ///< MuJoCo model (physics timestep, damping, link masses)
  double control_period = 0.01;  ///< [s]; an integer multiple of front.timestep
  /// PI gains per absolute joint (boom, arm, bucket): joint-rate demand per angle error [1/s]
  /// and per integrated error [1/s^2]. The defaults place the closed-loop poles near a
  /// critically damped pair at 3 rad/s where the valves are stiff (D >> J s).
  Vec3 kp = Vec3(6.0, 6.0, 6.0);
  Vec3 ki = Vec3(9.0, 9.0, 9.0);
  /// Valve damping b = A^2 / K_c per cylinder group (boom, arm, bucket) [N s/m], > 0; see
  /// hydraulics.h. Stiff valves: holding the boom against gravity takes a speed demand of a few
  /// cm/s.
  Vec3 valve_damping = Vec3(1.0e7, 6.0e6, 3.0e6);
  /// Flow limit per cylinder group: largest cylinder speed demand [m/s], > 0.
  Vec3 max_cylinder_speed = Vec3(0.4, 0.5, 0.5);
  /// Time constant T of the valve spools [s], in [0, 1]: the opening that sets the stall forces
  /// follows the PI's rate demand w as a first-order lag, exact for w held over each control
  /// period: the state s_k = a s_(k-1) + (1 - a) w_k (a = exp(-period / T)), and the forces of
  /// period k from the lag's mean over it, w_k + (T / period)(1 - a)(s_(k-1) - w_k). 0: the
  /// spools follow at once (the shipped data set's machine). A robustness knob for closed-loop
  /// runs (xcv-eval --valve-lag), not identified from any valve.
  double valve_time_constant = 0.0;
  /// Add the static gravity torque of the mass priors at the measured angles to the valve
  /// stall forces (as cylinder forces through the moment arms).
  bool gravity_compensation = false;
  /// Reset preloads the integrators so that the stall forces equal MuJoCo's static holding
  /// forces (StaticHoldingForces) at the reset pose.
  bool preload_integrators = true;
  double angle_noise = 1.0e-3;    ///< IMU angle noise sigma [rad]
  double rate_noise = 5.0e-3;     ///< IMU rate noise sigma [rad/s]
  /// Largest pressure_noise and pressure_offset accepted [Pa], 10 MPa (a third of the relief
  /// pressure; at 1e300 every round faulted pressure_out_of_range before it began).
  static constexpr double kMaxPressureNoise = 1.0e7;
  double pressure_noise = 1.0e5;  ///< pressure sensor noise sigma [Pa]
  /// Sigma of a constant offset on each of the six pressure sensors [Pa] (a calibration error):
  /// drawn once from `seed` when the machine is built, the same after every Reset. 0: none
  /// (the shipped data set's sensors).
  double pressure_offset = 0.0;
  /// Sigma of a constant offset on each of the three IMU angles [rad] (a mounting or
  /// calibration error), drawn like pressure_offset. The machine's own joint controller reads
  /// the same IMUs, so it holds the offset pose. 0: none.
  double angle_offset = 0.0;
  std::uint64_t seed = 1;         ///< noise seed

  /// True if every value is finite and in range; otherwise `why` names the field.
  bool IsValid(std::string* why) const;
};

/// What the on-board computer reads every control period.
struct SensorReadings {
  double time = 0.0;              ///< simulation time [s]
  Vec3 theta = Vec3::Zero();      ///< absolute boom, arm, bucket angles (IMU) [rad]
  Vec3 theta_dot = Vec3::Zero();  ///< absolute angular rates (IMU gyros) [rad/s]
  /// Cylinder pressures [Pa]: boom head, boom rod, arm head, arm rod, bucket head, bucket rod.
  std::array<double, 6> pressure = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
  double swing = 0.0;  ///< swing angle [rad]; no swing is simulated
};

/// Torques conjugate to the absolute angles of a planar force `force` [N] acting at `point`
/// (frame O, [m]) on the bucket, at absolute angles `theta` [rad].
Vec3 BucketForceTorques(const Kinematics& kin, const Vec3& theta, const Vec2& force,
                        const Vec2& point) noexcept;

class MachineSim {
 public:
  /// Builds the simulator for `config` (validated by ParseMachineConfig). Errors name the bad
  /// option or carry MuJoCo's compiler message. The front starts at rest in the model's
  /// reference pose (middle of the joint limits); call Reset to choose the pose.
  static Status Create(const MachineConfig& config, const MachineSimOptions& options,
                       std::unique_ptr<MachineSim>* out);

  MachineSim(const MachineSim&) = delete;
  MachineSim& operator=(const MachineSim&) = delete;

  /// The contact model called every physics substep (nullptr: none). Not owned; must outlive
  /// its use here.
  void SetContactModel(BucketContactModel* model) noexcept { contact_ = model; }

  /// Puts the front at rest at absolute angles `theta0` [rad] (time 0, controller state reset,
  /// noise restarted from `seed`). Returns false (state unchanged) if `theta0` is not finite or
  /// the four-bar cannot close there. Angles outside the joint limits are accepted (MuJoCo's
  /// limit constraints push back).
  bool Reset(const Vec3& theta0, std::uint64_t seed) noexcept;
  /// Reset with options().seed.
  bool Reset(const Vec3& theta0) noexcept { return Reset(theta0, options_.seed); }

  /// Advances one control period toward absolute joint targets `theta_target` [rad], with the
  /// joint-rate feed-forward `rate_feedforward` [rad/s] added to the PI output, and returns the
  /// readings at its end. A non-finite target holds the last finite one; a non-finite
  /// feed-forward counts as zero.
  const SensorReadings& Step(const Vec3& theta_target,
                             const Vec3& rate_feedforward = Vec3::Zero()) noexcept;

  /// Readings of the last Step (or of Reset).
  const SensorReadings& readings() const noexcept { return readings_; }

  // Ground truth (at the end of the last Step).
  double time() const noexcept;
  Vec3 theta() const noexcept;      ///< true absolute angles [rad]
  Vec3 theta_dot() const noexcept;  ///< true absolute rates [rad/s]
  /// Guide and push link hinge angles [rad] (see front_model.h).
  Vec2 linkage_angles() const noexcept;
  /// Tooth tip in frame O [m].
  Vec2 tooth() const noexcept;
  /// Cylinder group forces applied in the last substep [N] (positive pushing).
  const Vec3& cylinder_forces() const noexcept { return force_; }
  /// Valve stall forces the controller demanded in the last period (flow-limited speed demand
  /// times valve damping, plus the optional gravity compensation; may exceed relief) [N].
  const Vec3& force_demand() const noexcept { return demand_; }
  /// True pressures (same layout as SensorReadings::pressure) of the last substep [Pa].
  const std::array<double, 6>& pressures() const noexcept { return pressure_; }
  /// Whether each cylinder's force was clamped by relief in the last substep.
  const std::array<bool, 3>& saturated() const noexcept { return saturated_; }
  /// Actuation torques conjugate to the absolute angles [N m]:
  /// JointTorquesFromCylinderForces(theta(), cylinder_forces()).
  Vec3 actuation_torque() const noexcept;
  /// Wrench the contact model returned for the last substep (zero without a model).
  const BucketWrench& external_wrench() const noexcept { return wrench_; }

  // Means over the substeps of the last control period. The pressure sensors report these
  // (plus noise): they average over their 10 ms sample period, which keeps the 1 kHz physics
  // (valve and soil switching) from aliasing into the 100 Hz readings, and the logger records
  // the same means as ground truth so that truth and readings describe the same interval.
  /// Mean chamber pressures [Pa] (layout of SensorReadings::pressure).
  const std::array<double, 6>& mean_pressures() const noexcept { return mean_pressure_; }
  /// Mean actuation torques conjugate to the absolute angles [N m].
  const Vec3& mean_actuation_torque() const noexcept { return mean_actuation_; }
  /// Mean external force on the bucket [N], frame O.
  const Vec2& mean_external_force() const noexcept { return mean_external_force_; }
  /// Mean torques of the external wrench conjugate to the absolute angles [N m].
  const Vec3& mean_external_torque() const noexcept { return mean_external_torque_; }
  /// The pressure sensors' constant offsets (MachineSimOptions::pressure_offset) [Pa].
  const std::array<double, 6>& pressure_offsets() const noexcept { return offset_; }
  /// The IMU angles' constant offsets (MachineSimOptions::angle_offset) [rad].
  const Vec3& angle_offsets() const noexcept { return angle_offset_; }
  /// PI integrator state (joint-rate demand) [rad/s].
  const Vec3& integrator() const noexcept { return integrator_; }
  /// False once MuJoCo has reported bad qpos / qvel / qacc (the run is invalid).
  bool healthy() const noexcept;
  /// MuJoCo's last warning on this thread ("" if none since the last Create): its text, which
  /// MuJoCo would otherwise print and append to MUJOCO_LOG.TXT in the working directory.
  static std::string last_warning();

  /// Cylinder forces [N] that hold the current pose at rest against gravity alone, from
  /// MuJoCo's generalized gravity projected onto the constrained motion of the four-bar.
  Vec3 StaticHoldingForces() const noexcept;

  const MachineSimOptions& options() const noexcept { return options_; }
  const Kinematics& kinematics() const noexcept { return kin_; }
  const mjModel& model() const noexcept { return *model_; }
  const mjData& data() const noexcept { return *data_; }
  const FrontIndices& indices() const noexcept { return idx_; }
  const std::array<CylinderHydraulics, 3>& cylinders() const noexcept { return cylinders_; }

 private:
  MachineSim(const MachineConfig& config, const MachineSimOptions& options);
  void Substep() noexcept;
  void Sample() noexcept;
  double Gauss() noexcept;
  Vec3 GravityCompensation(const Vec3& theta) const noexcept;

  MachineSimOptions options_;
  Kinematics kin_;
  MjModelPtr model_;
  MjDataPtr data_;
  FrontIndices idx_;
  std::array<CylinderHydraulics, 3> cylinders_;
  int substeps_ = 10;
  BucketContactModel* contact_ = nullptr;
  std::mt19937_64 rng_;

  Vec3 target_ = Vec3::Zero();
  Vec3 integrator_ = Vec3::Zero();
  std::array<double, 6> offset_{};  // pressure sensor offsets [Pa] (pressure_offset)
  Vec3 angle_offset_ = Vec3::Zero();  // IMU angle offsets [rad] (angle_offset)
  Vec3 spool_ = Vec3::Zero();         // the spools' lag state at the end of the period [rad/s]
  Vec3 demand_ = Vec3::Zero();     // valve stall forces of this period [N]
  Vec3 arm_ = Vec3::Zero();        // moment arms at the measured angles [m/rad]
  Vec3 bias_ = Vec3::Zero();       // gravity-compensation forces [N]
  Vec3 limit_dir_ = Vec3::Zero();  // per cylinder: +-1 if relief / flow limit bound, or 0
  Vec3 force_ = Vec3::Zero();
  std::array<double, 6> pressure_ = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
  std::array<bool, 3> saturated_ = {false, false, false};
  BucketWrench wrench_;
  SensorReadings readings_;
  std::array<double, 6> mean_pressure_ = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
  Vec3 mean_actuation_ = Vec3::Zero();
  Vec2 mean_external_force_ = Vec2::Zero();
  Vec3 mean_external_torque_ = Vec3::Zero();
};

}  // namespace xcv::sim
