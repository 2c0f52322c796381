// Running whole cycles in the simulator and recording them as the machine would log them
// (schema xcv-log v1, see docs/log_schema.md): a scripted expert's dig on a terrain with soil,
// LiDAR scan before the cycle and ground truth, or a free-motion excitation cycle.
#pragma once

#include <cstdint>
#include <string>

#include "xcv/offline/log.h"
#include "xcv/sim/excitation.h"
#include "xcv/sim/expert.h"
#include "xcv/sim/lidar.h"
#include "xcv/sim/machine_sim.h"
#include "xcv/sim/soil.h"
#include "xcv/sim/terrain.h"

namespace xcv::sim {

/// Imperfections of the logger on top of the sensor noise of MachineSimOptions.
struct LogImperfections {
  double timestamp_jitter = 0.0;  ///< sigma of the time-stamp jitter [s] (clipped to 0.4 dt)
  double drop_probability = 0.0;  ///< probability that a sample is missing from the log [-]
  int scan_decimation = 4;        ///< keep every k-th azimuth of the scan (rings kept)
  std::uint64_t seed = 1;
};

/// Labels and the terrain as the operator sees it.
struct DigCycleSpec {
  std::string id, terrain_label, operator_name, soil_label;
  int round = 0;
  std::uint64_t seed = 0;  ///< recorded in the log
  double slope = 0.0;      ///< slope angle the operator sees [rad]
  double pit_depth = 0.0;  ///< pit depth the operator sees [m]
  double max_time = 40.0;  ///< abort the cycle if it has not ended by then [s]
  /// Contact model the machine uses during the cycle instead of the soil model itself, e.g. a
  /// diagnostic recorder that delegates to it (bench/soil_chatter_diag); nullptr: the soil
  /// model. The soil model still gives the felt force, the fill and the payload.
  BucketContactModel* contact = nullptr;
};

/// What a dig cycle did, for reports and tests.
struct DigCycleSummary {
  double duration = 0.0;        ///< [s]
  double peak_force = 0.0;      ///< peak excavation force (soil + obstacles, no payload) [N]
  double fill_volume = 0.0;     ///< soil in the bucket at the end of the dig [m^3]
  double payload = 0.0;         ///< its mass [kg]
  int unreachable_targets = 0;  ///< expert targets the IK could not reach (held instead)
  std::size_t scan_points = 0;
};

/// Runs one expert dig: scans the terrain, lets the operator plan on it, resets the machine to
/// the operator's approach pose, runs at 100 Hz until the swing has ended, empties the bucket
/// (dump at the truck) and writes the cycle with ground truth into `out`. The terrain keeps the
/// cut for the next round.
Status RunDigCycle(MachineSim& sim, SoilModel& soil, Terrain& terrain, const Lidar& lidar,
                   std::uint64_t scan_frame, ExpertOperator& expert, const DigCycleSpec& spec,
                   const LogImperfections& imperfections, offline::LogCycle* out,
                   DigCycleSummary* summary = nullptr);

/// Runs a free-motion excitation cycle along `trajectory` (no contact model) and writes it.
Status RunExcitationCycle(MachineSim& sim, const ExcitationTrajectory& trajectory,
                          const std::string& id, const LogImperfections& imperfections,
                          offline::LogCycle* out);

}  // namespace xcv::sim
