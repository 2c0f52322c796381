// Machine logs: the HDF5 format "xcv-log" version 1 (docs/log_schema.md) that the simulator and
// the real machine write and that identification and training read. A LogFile is plain data;
// ReadLog validates everything it loads (shapes, dtypes, finiteness, time order and, against a
// MachineConfig, joint and pressure ranges) and reports errors that name the file, the cycle and
// the field, e.g.
//   "logs/a.h5: cycle 003: cylinder_pressure[120][4] (bucket_head): -2.1e+05 Pa is negative".
// WriteLog applies the same rules before it writes, through a temporary file and a rename.
//
// HDF5 is an implementation detail: this header does not include it. The functions use HDF5's
// global state (error printing is silenced while they run), so do not call them concurrently
// unless the HDF5 library is built thread-safe.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "xcv/machine_config.h"
#include "xcv/status.h"

namespace xcv::offline {

/// Value of the root attribute `schema`.
inline constexpr const char* kLogSchema = "xcv-log";
/// Value of the root attribute `version` that this code reads and writes.
inline constexpr int kLogVersion = 1;

/// Row-major dynamic-height matrices; rows are samples (or points), memory layout is that of the
/// HDF5 dataset (C order).
using LogMatrixX2 = Eigen::Matrix<double, Eigen::Dynamic, 2, Eigen::RowMajor>;
using LogMatrixX3 = Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>;
using LogMatrixX6 = Eigen::Matrix<double, Eigen::Dynamic, 6, Eigen::RowMajor>;

/// Names of the joint_angle / joint_velocity / joint_torque columns.
inline constexpr std::array<const char*, 3> kLogJointNames = {"boom", "arm", "bucket"};
/// Names of the cylinder_pressure columns.
inline constexpr std::array<const char*, 6> kLogPressureChannels = {
    "boom_head", "boom_rod", "arm_head", "arm_rod", "bucket_head", "bucket_rod"};
/// Largest value of terrain_scan_ring (a 16-ring LiDAR).
inline constexpr int kLogMaxScanRing = 15;
/// A cycle's largest cylinder_pressure must reach this [Pa]: readings in bar or kPa read as Pa
/// are 1e5 or 1e3 times too small (at most 0.5 kPa / 50 kPa below 1.1 x 45 MPa, a relief
/// above any excavator's) and are refused. The return side alone is at tank pressure (0.5 MPa
/// on the DX380LC); the shipped cycles peak at 16-35 MPa.
inline constexpr double kLogMinPeakPressure = 1e5;
/// The logged joint_velocity, integrated over windows of kLogRateWindow, must give the change
/// of joint_angle over the same windows within this factor (a least-squares gain in [1 /
/// factor, factor]), for every joint that moves at least kLogRateMinTravel in those windows:
/// rates in deg/s read as rad/s (57x), of the wrong sign (-1x) or of the relative angles are
/// refused. The shipped logs give 0.89-1.10 on the digs, 0.999-1.003 on the excitation.
inline constexpr double kLogRateGainFactor = 2.0;
inline constexpr double kLogRateWindow = 0.5;     ///< [s]
inline constexpr double kLogRateMinTravel = 0.2;  ///< sum of |angle change| per window [rad]
/// Highest rate of the uniform grids that identification and training resample logs onto
/// (IdentifyOptions, TrainOptions::sample_rate) [Hz]: ten times the logs' 100 Hz. A finer grid
/// adds nothing but memory (a grid of 1e9 Hz does not fit it).
inline constexpr double kMaxResampleRate = 1000.0;
/// Lowest low-pass cut-off of those grids (IdentifyOptions, TrainOptions::cutoff) [Hz]: the
/// zero-phase filter pads each end by 3 / cutoff seconds.
inline constexpr double kMinFilterCutoff = 0.01;
/// Most samples one cycle is resampled onto: 2^26 (a day at 1000 Hz); a cycle whose time span
/// needs more (its gaps are bounded by max_gap, not its length) is refused, not allocated.
inline constexpr double kMaxResampledSamples = 67108864.0;

/// Simulator ground truth of one cycle (group `truth/`); real machine logs have none. Every
/// member is optional on its own: an empty member (0 rows / 0 elements) is absent from the file.
struct LogTruth {
  LogMatrixX2 soil_force;                 ///< [N,2] force of the soil on the bucket, frame O [N]
  LogMatrixX3 joint_torque;               ///< [N,3] actuation torques, conjugate to the
                                          ///< absolute angles (boom, arm, bucket) [N m]
  LogMatrixX3 external_torque;            ///< [N,3] external joint torques, same convention [N m]
  std::vector<double> bucket_soil_mass;   ///< [N] soil held in the bucket [kg]
  std::vector<double> terrain_profile_x;  ///< [K] digging-plane profile before the cycle,
                                          ///< strictly increasing x [m]
  std::vector<double> terrain_profile_y;  ///< [K] profile height at terrain_profile_x [m]

  /// True if no member is present (then no `truth/` group is written).
  bool empty() const noexcept;
};

/// One excavation or excitation cycle (group `/cycles/<id>/`). N = time.size() samples.
struct LogCycle {
  std::string id;             ///< group name under /cycles, e.g. "000" (no '/', not "." or "")
  std::string kind;           ///< "dig" or "excitation"
  std::string terrain;        ///< terrain label, e.g. "slope_pit_03"
  std::string operator_name;  ///< attribute `operator`
  int round = 0;              ///< digging round within the terrain
  std::optional<std::string> soil;  ///< soil label (simulator), absent if nullopt
  std::optional<long long> seed;    ///< random seed (simulator), absent if nullopt

  std::vector<double> time;         ///< [N] strictly increasing [s], N >= 2
  LogMatrixX3 joint_angle;          ///< [N,3] ABSOLUTE link angles boom, arm, bucket [rad]
  LogMatrixX3 joint_velocity;       ///< [N,3] [rad/s], or 0 rows if absent
  LogMatrixX6 cylinder_pressure;    ///< [N,6] gauge pressures [Pa], kLogPressureChannels order
  std::vector<double> swing_angle;  ///< [N] [rad], or empty if absent
  LogMatrixX3 terrain_scan;         ///< [M,3] LiDAR points in frame O before the cycle [m],
                                    ///< or 0 rows if absent
  std::vector<std::uint8_t> terrain_scan_ring;  ///< [M] ring 0..15 of each point, or empty
  LogTruth truth;                               ///< simulator ground truth, empty for real logs

  /// Number of samples N.
  std::size_t size() const noexcept { return time.size(); }
};

/// A whole log file.
struct LogFile {
  std::string machine;           ///< root attribute `machine` (MachineConfig::name), non-empty
  std::vector<LogCycle> cycles;  ///< at least one; unique ids; written and read in this order
  /// Root attribute `machine_config` (optional): the config of the machine the log was recorded
  /// on, written as MachineConfigToJson without `sources`; its name must equal `machine`.
  /// Readers check it against the config they read with (CheckRecordedMachine).
  std::optional<MachineConfig> machine_config;
};

/// Checks that a log recorded on `recorded_name` (with config `recorded`, if the log carries one)
/// belongs to `machine`: the names are equal and every field of `recorded` except `mass_priors`
/// (priors, which identification estimates) and `sources` equals `machine`'s, numbers to a
/// relative 1e-9. Otherwise kInvalidArgument naming the first field that differs and both
/// values, e.g. "machine_config: bucket.length: the log was recorded with 1.95, the machine
/// config it is read with has 1.75". Without a recorded config only the names are compared.
Status CheckRecordedMachine(const std::string& recorded_name,
                            const std::optional<MachineConfig>& recorded,
                            const MachineConfig& machine);

/// Summary of one cycle, read without loading its datasets (see ListLogCycles).
struct LogCycleInfo {
  std::string id, kind, terrain, operator_name;  ///< as in LogCycle
  int round = 0;
  std::optional<std::string> soil;
  std::optional<long long> seed;
  std::size_t num_samples = 0;      ///< N, the length of `time`
  std::size_t num_scan_points = 0;  ///< M, 0 if there is no terrain_scan
  bool has_truth = false;           ///< the cycle has a non-empty `truth/` group
};

/// Checks applied to every cycle (by ReadLog, and by WriteLog when given a machine).
struct LogReadOptions {
  /// Check joint angles against the machine's joint limits and pressures against its relief
  /// pressure. Shapes, dtypes, finiteness, time order, non-negative pressures and the units
  /// (pressures in Pa, rates in rad/s of the logged angles) are always checked.
  bool check_machine_ranges = true;
  /// Widening of every relative joint limit on both sides [rad] (IMU noise, calibration).
  double angle_margin = 0.05;
  /// Pressures may exceed main_relief_pressure by this fraction (relief overshoot) [-].
  double pressure_margin = 0.10;

  /// True if the margins are finite and non-negative; otherwise `why` names the field.
  bool IsValid(std::string* why) const;
};

/// Checks the rules that need no machine: id, kind, N >= 2, row counts equal to N, finite
/// values, strictly increasing time, non-negative pressures, terrain_scan_ring of length M with
/// values <= 15, truth shapes (terrain_profile_x/y of equal length K >= 2, x strictly
/// increasing). Errors read "cycle <id>: <field>: <problem>".
Status ValidateCycle(const LogCycle& cycle);

/// ValidateCycle(cycle), the units (the cycle's largest pressure >= kLogMinPeakPressure, the
/// rates against the angles: kLogRateGainFactor) and, if options.check_machine_ranges, the
/// machine ranges: relative angles (Kinematics::Relative of joint_angle) inside
/// machine.joint_limits widened by options.angle_margin, pressures <=
/// machine.hydraulics.main_relief_pressure * (1 + options.pressure_margin).
/// kInvalidArgument if `options` is not valid.
Status ValidateCycle(const LogCycle& cycle, const MachineConfig& machine,
                     const LogReadOptions& options = {});

/// Reads and validates the whole log at `path` into `*out` (replaced; unchanged on error).
/// `machine` must have passed ParseMachineConfig, and the log must have been recorded on it
/// (CheckRecordedMachine). Errors name the file, cycle and field; codes:
/// kNotFound (no such file, missing attribute, group or dataset), kParseError (not an HDF5
/// file), kUnsupported (wrong schema or version), kInvalidArgument (wrong type, rank, shape or
/// value), kIoError (HDF5 read failure).
Status ReadLog(const std::string& path, const MachineConfig& machine, LogFile* out,
               const LogReadOptions& options = {});

/// Reads and validates only the cycle `id` of the log at `path` (as ReadLog does).
Status ReadLogCycle(const std::string& path, const std::string& id, const MachineConfig& machine,
                    LogCycle* out, const LogReadOptions& options = {});

/// Lists the cycles of the log at `path` in file order with their attributes and sizes, without
/// reading the datasets (so without validating their values). `machine` may be null; it
/// receives the root attribute `machine`. Checks schema and version, and each cycle's `kind`
/// ("dig" or "excitation": a tool that takes one kind does not skip an unknown one silently).
Status ListLogCycles(const std::string& path, std::vector<LogCycleInfo>* cycles,
                     std::string* machine = nullptr);

/// A file name a log directory's logs have: "*.h5" in any case, not a hidden file (an editor's
/// lock file ".#dig.h5" is not a log).
bool IsLogFileName(const std::string& name);

/// Expands log inputs: each entry is a log file, or a directory whose IsLogFileName entries
/// (not its sub-directories) are taken in name order. Errors: no input (kNotFound), a missing path
/// (kNotFound, naming it), a directory without .h5 files (kNotFound), a *.h5 entry that is not
/// a regular file (kNotFound: a broken link, a directory), a directory that cannot be listed
/// (kIoError), a file given
/// twice (kInvalidArgument naming both: a directory and a file in it, two spellings, a link).
Status ExpandLogInputs(const std::vector<std::string>& inputs, std::vector<std::string>* files);

/// A log file read once into memory, as offline tools take it: its bytes, their SHA-256 (for
/// provenance) and its cycles (as ListLogCycles lists them). ReadLog and ReadLogCycle on it
/// read these bytes, not the file again, so the hash a tool records names exactly the data it
/// read, even if the file changes meanwhile.
struct LogFileImage {
  std::string path;
  std::string sha256;
  std::vector<LogCycleInfo> cycles;
  std::string bytes;
  bool machine_config_recorded = false;  ///< the log carries `machine_config` (checked)
};

/// What the tools say of a log whose machine_config_recorded is false, after its path.
inline constexpr const char* kMachineNameOnlyNote =
    "records no machine_config: matched to the machine config by name alone, its geometry "
    "not checked";

/// Reads the log at `path` into memory, hashes and lists it and checks that it was written for
/// `machine` (CheckRecordedMachine; `machine_config_recorded` says whether more than the name
/// could be compared). Errors as ListLogCycles.
Status InspectLogFile(const std::string& path, const MachineConfig& machine, LogFileImage* out);

/// The logs a tool has taken so far, by content and by file name: Add refuses (kInvalidArgument
/// naming both files) a log whose bytes equal an earlier one's (a copy under another name, which
/// ExpandLogInputs cannot see) and one with an earlier one's file name in another directory
/// (their cycles, named "<file name>:<cycle>", would share names in the reports and --holdout).
class DistinctLogs {
 public:
  Status Add(const LogFileImage& file);

 private:
  std::map<std::string, std::string> by_sha256_;  // sha256 -> path
  std::map<std::string, std::string> by_name_;    // file name -> path
};

/// ReadLog and ReadLogCycle on the bytes of `file` (errors name file.path).
Status ReadLog(const LogFileImage& file, const MachineConfig& machine, LogFile* out,
               const LogReadOptions& options = {});
Status ReadLogCycle(const LogFileImage& file, const std::string& id, const MachineConfig& machine,
                    LogCycle* out, const LogReadOptions& options = {});

/// Validates `log` with the rules that need no machine (ValidateCycle(cycle), non-empty machine
/// name, at least one cycle, unique ids), then writes it to `path` through "<path>.tmp.<pid>"
/// and a rename: on any error the file at `path` is left as it was and no temporary remains.
/// Output is deterministic (no time stamps): the same LogFile gives byte-identical files.
Status WriteLog(const std::string& path, const LogFile& log);

/// As WriteLog(path, log), but validates every cycle with ValidateCycle(cycle, machine, options)
/// so that the file written is one that ReadLog with the same machine and options accepts.
Status WriteLog(const std::string& path, const LogFile& log, const MachineConfig& machine,
                const LogReadOptions& options = {});

}  // namespace xcv::offline
