// MachineConfig: the geometry, hydraulics, limits and mass priors of one excavator front (boom,
// arm, bucket with its four-bar linkage). It is a model in the Pinocchio sense: loaded and
// validated once at set-up time, then shared read-only (Kinematics keeps a copy).
//
// Conventions (see docs/machine_config.md for the sketch):
//  - SI units (m, rad, kg, kg m^2, Pa, m^2, m^3). Planar: every point is (x, y).
//  - Frame O: origin at the floor centre of the machine, x forward, y up.
//  - Joint angles theta = (boom, arm, bucket) are ABSOLUTE link angles in the x-y plane,
//    measured from +x of O toward +y (as the IMUs report them). Relative joint angles are
//    rel = (th1, th2 - th1, th3 - th2); joint limits apply to the relative angles.
//  - Link frames: origin at the link's proximal pivot, x axis from that pivot to the next one,
//    y = x rotated by +90 deg. Boom: P1 -> P2 (arm pivot); arm: P2 -> P3 (bucket pivot);
//    bucket: P3 -> tooth tip.
#pragma once

#include <map>
#include <string>

#include "xcv/json_io.h"
#include "xcv/status.h"
#include "xcv/types.h"

namespace xcv {

// Plausibility bounds of ParseMachineConfig. Finite is not enough: a mass of 1e300 kg passes
// every other check and then overflows the dynamics (base parameters of 1e300, inertias of inf)
// or makes the simulator unstable, far from the file that caused it. These bounds refuse such
// magnitudes where they are read ("mass_priors.boom.mass: must be < 1e+06 kg (plausibility
// bound), got 1e+300"). They are generous for the front of any excavator: the shipped 38 t
// DX380LC has lengths and coordinates up to 6.45 m, link masses of 1.75-3.75 t, inertias of
// 600-13500 kg m^2, a 3.4 t / 1.9 m^3 bucket and 34.3 MPa relief (docs/machine_config.md).
/// [m] every length; |x|, |y| of every point. The model file's other lengths are held to it too:
/// the trajectory's goal, radius, task depths and start-model coefficients, and the task
/// extraction's ROI, sensor position, bin and grid sizes.
inline constexpr double kMachineMaxLength = 100.0;
inline constexpr double kMachineMaxMass = 1e6;      ///< [kg] link masses, rated payload
inline constexpr double kMachineMaxInertia = 1e8;   ///< [kg m^2] link inertias about the COM
inline constexpr double kMachineMaxVolume = 100.0;  ///< [m^3] rated bucket capacity
/// [Pa] main relief pressure (excavators: 30-40 MPa). Also keeps the head-side pressures of the
/// model file's observer test vectors (up to 0.54 x the relief) inside the default observer's
/// 6e7 Pa.
inline constexpr double kMachineMaxPressure = 1e8;
/// Lower plausibility bounds, against unit mistakes rather than absurd magnitudes: a main relief
/// pressure below 1 MPa (it is in bar, kPa or MPa: 343 read as Pa simulated a whole dig that
/// then failed on its own log), a cylinder bore of 1 m or more (in cm or mm: 15 m passed), and
/// a bucket whose rated payload over its rated capacity is no soil's density (in tonnes: 3.4 kg
/// for 1.9 m^3 passed). The shipped machine: 34.3 MPa, bores 0.15-0.19 m, 1789 kg/m^3.
inline constexpr double kMachineMinReliefPressure = 1e6;     ///< [Pa]
inline constexpr double kMachineMaxBore = 1.0;               ///< [m]
inline constexpr double kMachineMinPayloadDensity = 500.0;   ///< [kg/m^3]
inline constexpr double kMachineMaxPayloadDensity = 4000.0;  ///< [kg/m^3]

/// Range of one relative joint angle [rad].
struct JointRange {
  double min = 0.0;  ///< [rad]
  double max = 0.0;  ///< [rad]
};

/// Joint limits on the relative angles rel = (th1, th2 - th1, th3 - th2).
struct JointLimits {
  JointRange boom;    ///< th1 [rad]
  JointRange arm;     ///< th2 - th1 [rad]
  JointRange bucket;  ///< th3 - th2 [rad]
};

/// One hydraulic cylinder group (`count` identical cylinders acting in parallel) and its
/// attachment points. Pin-to-pin lengths are of one cylinder.
struct CylinderSpec {
  int count = 1;            ///< cylinders in parallel [-], >= 1
  double bore = 0.0;        ///< piston diameter [m]
  double rod = 0.0;         ///< rod diameter [m], < bore
  double min_length = 0.0;  ///< fully retracted pin-to-pin length [m]
  double max_length = 0.0;  ///< fully extended pin-to-pin length [m]
  /// Base (cylinder-barrel) pin [m]. Frame: boom cylinder O, arm cylinder boom frame, bucket
  /// cylinder arm frame.
  Vec2 base = Vec2::Zero();
  /// Rod-end pin [m]. Frame: boom cylinder boom frame, arm cylinder arm frame. Not used by the
  /// bucket cylinder, whose rod end is the linkage joint K (see BucketLinkage); stays zero.
  Vec2 rod_end = Vec2::Zero();

  /// Total piston (head-side) area of the group, count * pi/4 * bore^2 [m^2].
  double HeadArea() const noexcept;
  /// Total annulus (rod-side) area of the group, count * pi/4 * (bore^2 - rod^2) [m^2].
  double RodArea() const noexcept;
};

/// Bucket four-bar: ground link P3-G on the arm, guide (rocker) link G-K, push (connecting)
/// link K-H, and the bucket crank P3-H. The bucket cylinder drives the joint K.
struct BucketLinkage {
  Vec2 guide_pivot = Vec2::Zero();  ///< G in the arm frame [m]
  double guide_length = 0.0;        ///< |G K| [m]
  Vec2 push_pin = Vec2::Zero();     ///< H in the bucket frame [m]
  double push_length = 0.0;         ///< |K H| [m]
  /// Which intersection of the circles (G, guide_length) and (H, push_length) is K: the sign
  /// (+1 or -1) of cross(H - G, K - G).
  int branch = 1;
};

/// Bucket geometry. The collision triangle (tooth, heel, back) is in the bucket frame.
struct BucketSpec {
  double length = 0.0;          ///< |P3 tooth| [m]
  Vec2 tooth = Vec2::Zero();    ///< tooth tip [m]; must equal (length, 0)
  Vec2 heel = Vec2::Zero();     ///< heel (rear end of the bottom plate) [m]
  Vec2 back = Vec2::Zero();     ///< rear top of the shell [m]
  double width = 0.0;           ///< cutting width [m]
  double rated_capacity = 0.0;  ///< rated heaped capacity [m^3]
  double rated_payload = 0.0;   ///< rated payload [kg]
};

/// Hydraulic supply pressures [Pa].
struct Hydraulics {
  double main_relief_pressure = 0.0;  ///< [Pa]
  double tank_pressure = 0.0;         ///< return / back pressure [Pa], < main relief
};

/// Prior for the rigid-body parameters of one link (identification starts from these).
struct LinkMass {
  double mass = 0.0;        ///< [kg]
  Vec2 com = Vec2::Zero();  ///< centre of mass in the link frame [m]
  double inertia = 0.0;     ///< moment of inertia about the centre of mass, z axis [kg m^2]
};

struct MassPriors {
  LinkMass boom;
  LinkMass arm;
  LinkMass bucket;  ///< bucket including its linkage
};

/// Longest MachineConfig::name accepted [bytes].
inline constexpr std::size_t kMaxMachineNameBytes = 256;

/// The machine model. Build it with ParseMachineConfig / LoadMachineConfig, which validate it;
/// Kinematics assumes a validated config.
struct MachineConfig {
  std::string name;
  Vec2 boom_foot = Vec2::Zero();  ///< boom foot pivot P1 in frame O [m]
  double boom_length = 0.0;       ///< |P1 P2| [m]
  double arm_length = 0.0;        ///< |P2 P3| [m]
  BucketSpec bucket;
  JointLimits joint_limits;
  CylinderSpec boom_cylinder;
  CylinderSpec arm_cylinder;
  CylinderSpec bucket_cylinder;
  BucketLinkage bucket_linkage;
  Hydraulics hydraulics;
  MassPriors mass_priors;
  /// Provenance: field path (e.g. "boom.length") -> "spec: ..." or "assumption: ...".
  /// Optional; when present every key must name a numeric field of the config.
  std::map<std::string, std::string> sources;
};

/// Field-by-field equality (doubles compared exactly, sources included).
bool operator==(const MachineConfig& a, const MachineConfig& b) noexcept;
inline bool operator!=(const MachineConfig& a, const MachineConfig& b) noexcept {
  return !(a == b);
}

/// Reads and validates a machine config from `j`. `source` (a file name or "<memory>") prefixes
/// every error message, which names the offending field, e.g.
/// "machine.json: boom_cylinder.bore: must be > 0". Every number is finite and within the
/// plausibility bounds above (lengths, masses, inertias, capacity, relief pressure in (0, max);
/// points within +-kMachineMaxLength), and the mass priors fold into valid dynamics
/// (DynamicsParams::IsValid of DynamicsParamsFromPriors, xcv/dynamics.h). Besides per-field
/// checks it verifies that each cylinder stays inside its stroke over its joint's limit range,
/// that the cylinder length is strictly monotonic there, and that the bucket four-bar closes
/// over the whole bucket range.
/// On error `*out` is unspecified.
Status ParseMachineConfig(const Json& j, const std::string& source, MachineConfig* out);

/// Reads the JSON file at `path` and calls ParseMachineConfig; errors name the file. Not in a
/// runtime built with XCV_RUNTIME_FILE_IO=OFF.
Status LoadMachineConfig(const std::string& path, MachineConfig* out);

/// Serialises `c` in the format ParseMachineConfig reads; ParseMachineConfig of the result
/// reproduces `c` exactly (doubles are kept bit for bit).
Json MachineConfigToJson(const MachineConfig& c);

}  // namespace xcv
