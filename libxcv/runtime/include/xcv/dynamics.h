// Rigid-body dynamics of the excavator front (boom, arm, bucket) in ABSOLUTE joint angles,
// written linearly in 15 identifiable base parameters (eq. 6 of the paper):
//
//   M(theta) theta_dd + C(theta, theta_d) theta_d + g(theta) + tau_mu(theta_d) = tau
//   tau = Y(theta, theta_d, theta_dd) p,   p in R^15,
//
// tau [N m] conjugate to the absolute angles theta = (th1, th2, th3) (what
// Kinematics::JointTorquesFromCylinderForces returns), gravity 9.81 m/s^2 along -y of frame O.
//
// Model. A planar open chain P1 -> P2 -> P3 of three rigid links; link i rotates with theta_i,
// its frame is the link frame of machine_config.h (origin at the proximal pivot, x toward the
// next pivot). Raw parameters per link: mass m_i, centre of mass c_i = (cx_i, cy_i) in the link
// frame, inertia I_i about the COM. With l1 = |P1 P2| (boom) and l2 = |P2 P3| (arm), the
// kinetic and potential energies depend on the raw parameters only through nine combinations,
// the INERTIAL BASE PARAMETERS (distal masses fold into the proximal links at their pivots):
//
//   boom.mx   = m1 cx1 + (m2 + m3) l1          [kg m]
//   boom.my   = m1 cy1                         [kg m]
//   boom.j    = I1 + m1 |c1|^2 + (m2 + m3) l1^2  [kg m^2] (inertia about P1 incl. distal masses)
//   arm.mx    = m2 cx2 + m3 l2                 [kg m]
//   arm.my    = m2 cy2                         [kg m]
//   arm.j     = I2 + m2 |c2|^2 + m3 l2^2       [kg m^2] (about P2)
//   bucket.mx = m3 cx3,  bucket.my = m3 cy3    [kg m]
//   bucket.j  = I3 + m3 |c3|^2                 [kg m^2] (about P3)
//
// (the masses themselves are not identifiable separately). With a_i = (mx_i, my_i),
// e(x) = (cos x, sin x) and d_ij = th_i - th_j:
//   M_ii = j_i,   M_ij = M_ji = l_i a_j . e(d_ij)  (i < j),
//   g_i  = 9.81 (mx_i cos th_i - my_i sin th_i),
//   C_ij = -D_ij theta_d_j (C_ii = 0) with D_ij = dM_ij/dth_i (D is antisymmetric), so that
//   C theta_d is purely centrifugal, dM/dt = C + C^T and dM/dt - 2 C is skew-symmetric.
//
// FRICTION acts on the RELATIVE joint rates rel_d = T theta_d, T = [1 0 0; -1 1 0; 0 -1 1]
// (the hinge pins and the cylinders that drive the relative angles; this is also what MuJoCo's
// hinge damping models): per joint k a Coulomb torque fc_k sgn(rel_d_k) and a viscous torque
// fv_k rel_d_k on relative joint k, mapped to absolute-angle torques by T^T:
//   tau_mu = T^T (Fc sgn(T theta_d) + Fv T theta_d).
// The sign is smoothed as tanh(v / coulomb_velocity) (exact sign when coulomb_velocity = 0).
// Friction base parameters: boom.fc, arm.fc, bucket.fc [N m], boom.fv, arm.fv, bucket.fv
// [N m s/rad].
//
// Parameter order (kDynamicsParamNames): boom.mx, boom.my, boom.j, arm.mx, arm.my, arm.j,
// bucket.mx, bucket.my, bucket.j, boom.fc, arm.fc, bucket.fc, boom.fv, arm.fv, bucket.fv.
//
// File format, JSON "xcv-dynamics" version 1 (written by xcv-identify, embedded in models):
//   {"format": "xcv-dynamics", "version": 1,
//    "boom_length": l1, "arm_length": l2,          // geometry the parameters were folded with
//    "coulomb_velocity": v_eps,                    // [rad/s]
//    "parameters": {"boom.mx": ..., ... all 15},
//    "provenance": {"tool", "tool_version", "created", "method", "data_digest", "description"},
//    "machine": {...}}                             // optional: the machine config identified on
// "machine" (a file's, not a model's dynamics section) is the machine config the parameters were
// identified on (MachineConfigToJson without sources; xcv-identify writes it): xcv-export and
// replay compare it with the machine they combine the parameters with (CheckDynamicsMachine),
// where the link lengths alone let a swapped bucket through.
//
// Every 100 Hz query of Dynamics is const, noexcept, allocation-free and uses fixed-size Eigen
// types. Set-up functions (parsing, validation) return Status and may allocate.
#pragma once

#include <array>
#include <optional>
#include <string>

#include <Eigen/Core>

#include "xcv/json_io.h"
#include "xcv/machine_config.h"
#include "xcv/status.h"
#include "xcv/types.h"

namespace xcv {

inline constexpr int kNumDynamicsParams = 15;
inline constexpr const char* kDynamicsFormat = "xcv-dynamics";
inline constexpr int kDynamicsVersion = 1;
/// Gravitational acceleration of the model [m/s^2], along -y of frame O (as in the simulator).
inline constexpr double kGravity = 9.81;
/// Plausibility bound on every base parameter: |p| < 1e9 in SI units (kg m, kg m^2, N m,
/// N m s/rad). Finite is not enough: boom.j = 1e300 passes the other checks and then makes the
/// observer's payload estimates 1e300 kg. The shipped 38 t front has |p| <= 2e5 (boom.j, about
/// I + m l^2 of the whole front about the boom foot); even 1e6 kg at 30 m gives 9e8 kg m^2.
inline constexpr double kMaxDynamicsParam = 1e9;

/// Index of each base parameter in DynamicsParams::p.
enum DynamicsParamIndex : int {
  kBoomMx = 0,
  kBoomMy,
  kBoomJ,
  kArmMx,
  kArmMy,
  kArmJ,
  kBucketMx,
  kBucketMy,
  kBucketJ,
  kBoomFc,
  kArmFc,
  kBucketFc,
  kBoomFv,
  kArmFv,
  kBucketFv,
};

/// Names of the 15 base parameters in index order (see the file comment for their meaning).
inline constexpr std::array<const char*, kNumDynamicsParams> kDynamicsParamNames = {
    "boom.mx",  "boom.my", "boom.j", "arm.mx",    "arm.my",  "arm.j",  "bucket.mx", "bucket.my",
    "bucket.j", "boom.fc", "arm.fc", "bucket.fc", "boom.fv", "arm.fv", "bucket.fv"};

using DynamicsVector = Eigen::Matrix<double, kNumDynamicsParams, 1>;
/// Regressor Y (3 x 15): tau = Y p.
using DynamicsRegressor = Eigen::Matrix<double, 3, kNumDynamicsParams>;

/// Where a parameter set came from.
struct DynamicsProvenance {
  std::string tool;          ///< program that wrote it, e.g. "xcv-identify"
  std::string tool_version;  ///< version of that program
  std::string created;       ///< ISO 8601 UTC
  std::string method;        ///< e.g. "mass priors", "least squares on 4 excitation cycles"
  std::string data_digest;   ///< sha256 over the identification data, or "" if none
  std::string description;   ///< free text
};

/// The base parameters of one front, the geometry they were folded with, and provenance.
struct DynamicsParams {
  std::array<double, kNumDynamicsParams> p{};  ///< base parameters, units in the file comment
  double boom_length = 0.0;                    ///< l1 = |P1 P2| used in the folding [m]
  double arm_length = 0.0;                     ///< l2 = |P2 P3| used in the folding [m]
  double coulomb_velocity = 0.02;  ///< smoothing of sgn(rel_d), tanh(v / this) [rad/s], >= 0
  DynamicsProvenance provenance;

  static constexpr const std::array<const char*, kNumDynamicsParams>& names() noexcept {
    return kDynamicsParamNames;
  }
  DynamicsVector vector() const noexcept { return Eigen::Map<const DynamicsVector>(p.data()); }
  void set_vector(const DynamicsVector& v) noexcept { Eigen::Map<DynamicsVector>(p.data()) = v; }

  /// True if the values are finite, |p| < kMaxDynamicsParam, the lengths in
  /// (0, kMachineMaxLength), the pivot inertias positive, the friction
  /// coefficients and coulomb_velocity >= 0, and M(theta) is positive definite for every
  /// configuration (checked exactly on the 2x2 minors and on a 72 x 72 grid of the relative
  /// angles for the determinant). Otherwise `why` (optional) names the field.
  bool IsValid(std::string* why) const;
};

/// Base parameters from raw link parameters (see the file comment for the mapping).
/// `boom_length`, `arm_length` [m]; `boom`, `arm`, `bucket`: mass [kg], COM in the link frame
/// [m], inertia about the COM [kg m^2] (the bucket including its linkage, lumped); `coulomb`
/// [N m] and `viscous` [N m s/rad] per relative joint (boom, arm, bucket).
std::array<double, kNumDynamicsParams> BaseParametersFromRaw(
    double boom_length, double arm_length, const LinkMass& boom, const LinkMass& arm,
    const LinkMass& bucket, const Vec3& coulomb = Vec3::Zero(),
    const Vec3& viscous = Vec3::Zero()) noexcept;

/// DynamicsParams from the mass priors and link lengths of `config`, with the given friction
/// (method "mass priors"). The starting point of the identification.
DynamicsParams DynamicsParamsFromPriors(const MachineConfig& config,
                                        const Vec3& coulomb = Vec3::Zero(),
                                        const Vec3& viscous = Vec3::Zero());

/// Checks that `params` was folded with the link lengths of `config` (1e-9 m) and is valid.
/// The message names the field ("boom_length: parameters folded with 6.4 m, machine has 6.45 m").
Status CheckDynamicsParams(const DynamicsParams& params, const MachineConfig& config);

/// JSON of the "xcv-dynamics" v1 format (see the file comment).
Json DynamicsParamsToJson(const DynamicsParams& params);

/// Reads and validates the "xcv-dynamics" v1 object `j`; `source` prefixes every message,
/// which names the field ("dyn.json: parameters.arm.j: missing"). `machine` (optional) receives
/// the file's "machine" section, validated (ParseMachineConfig), or nothing if it has none.
/// Never throws.
Status ParseDynamicsParams(const Json& j, const std::string& source, DynamicsParams* out,
                           std::optional<MachineConfig>* machine = nullptr);

/// Reads a file written by WriteDynamicsParams. Errors name the file. Not in a runtime built
/// with XCV_RUNTIME_FILE_IO=OFF.
Status ReadDynamicsParams(const std::string& path, DynamicsParams* out,
                          std::optional<MachineConfig>* machine = nullptr);

/// Checks that parameters identified on `identified_on` (a dynamics file's "machine", if it has
/// one) belong to `config`: every geometry field equal (FirstMachineNumberDifference, relative
/// 1e-9; not the mass priors); otherwise kInvalidArgument naming the field and both values
/// ("machine: bucket.length: identified on 1.95, machine \"X\" has 1.85"). Nothing to compare
/// without a record (older files): CheckDynamicsParams' link lengths are all there is.
Status CheckDynamicsMachine(const std::optional<MachineConfig>& identified_on,
                            const MachineConfig& config);
/// What the tools say of a dynamics file without a machine record (as kMachineNameOnlyNote of
/// a log without machine_config): it passed on its link lengths alone.
inline constexpr const char* kDynamicsNoMachineNote =
    "records no machine (an older or hand-made file): matched to the machine config by the "
    "link lengths it was folded with alone";

/// Validates `params` and writes it atomically (temporary file, then rename), with `machine`
/// (optional) as the file's "machine" section. Not in a runtime built with
/// XCV_RUNTIME_FILE_IO=OFF.
Status WriteDynamicsParams(const std::string& path, const DynamicsParams& params,
                           const MachineConfig* machine = nullptr);
/// The text WriteDynamicsParams writes (validated; `path` names the file in the message), for
/// a writer of several files at once.
Status DynamicsParamsText(const std::string& path, const DynamicsParams& params, std::string* text,
                          const MachineConfig* machine = nullptr);

/// The dynamics model of one front for one parameter set. A model in the Pinocchio sense:
/// const after construction, no scratch state, may be shared between threads.
class Dynamics {
 public:
  /// `params` should have passed CheckDynamicsParams (not re-validated here). Keeps the
  /// parameters, link lengths and coulomb_velocity of `params` (not the provenance).
  explicit Dynamics(const DynamicsParams& params) noexcept;

  /// The 15 base parameters (kDynamicsParamNames order).
  const std::array<double, kNumDynamicsParams>& base_parameters() const noexcept { return p_; }
  double boom_length() const noexcept { return l_[0]; }
  double arm_length() const noexcept { return l_[1]; }
  double coulomb_velocity() const noexcept { return eps_; }

  /// Inertia matrix M (3x3, symmetric positive definite) [kg m^2] at absolute angles `theta`
  /// [rad].
  Mat3 MassMatrix(const Vec3& theta) const noexcept;

  /// Coriolis/centrifugal matrix C (3x3) [kg m^2 / s] at `theta` [rad], `theta_d` [rad/s], the
  /// factorisation with dM/dt = C + C^T (so dM/dt - 2C is skew-symmetric).
  Mat3 Coriolis(const Vec3& theta, const Vec3& theta_d) const noexcept;

  /// Gravity torque g(theta) [N m] conjugate to the absolute angles.
  Vec3 Gravity(const Vec3& theta) const noexcept;

  /// Friction torque tau_mu(theta_d) [N m] conjugate to the absolute angles, from the
  /// absolute rates `theta_d` [rad/s] (friction acts on the relative rates, see above).
  Vec3 Friction(const Vec3& theta_d) const noexcept;

  /// beta = g(theta) - C^T(theta, theta_d) theta_d [N m] of the momentum observer (eq. 7).
  Vec3 Beta(const Vec3& theta, const Vec3& theta_d) const noexcept;

  /// Generalised momentum p = M(theta) theta_d [kg m^2 / s].
  Vec3 Momentum(const Vec3& theta, const Vec3& theta_d) const noexcept;

  /// Inverse dynamics tau = M theta_dd + C theta_d + g + tau_mu [N m] at `theta` [rad],
  /// `theta_d` [rad/s], `theta_dd` [rad/s^2].
  Vec3 InverseDynamics(const Vec3& theta, const Vec3& theta_d, const Vec3& theta_dd) const noexcept;

  /// Forward dynamics theta_dd [rad/s^2] under the applied torque `tau` [N m] (all torques
  /// other than gravity and friction, e.g. actuation plus external).
  Vec3 ForwardDynamics(const Vec3& theta, const Vec3& theta_d, const Vec3& tau) const noexcept;

  /// Regressor Y (3x15) with InverseDynamics(...) = Y p for every parameter vector p (Y depends
  /// on the link lengths and coulomb_velocity only, not on p). Units: row i of
  /// Y p is a torque [N m].
  DynamicsRegressor Regressor(const Vec3& theta, const Vec3& theta_d,
                              const Vec3& theta_dd) const noexcept;

 private:
  double Sign(double v) const noexcept;
  // D_ij = dM_ij / dth_i (antisymmetric).
  Mat3 MassDerivative(const Vec3& theta) const noexcept;

  std::array<double, kNumDynamicsParams> p_{};
  double l_[2] = {0.0, 0.0};
  double eps_ = 0.0;
};

}  // namespace xcv
