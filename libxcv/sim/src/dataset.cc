#include "xcv/sim/dataset.h"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>

#include "xcv/types.h"

namespace xcv::sim {
namespace {

constexpr double kDeg = kPi / 180.0;

std::string Format(const char* fmt, double a, double b, double c) {
  char buf[160];
  std::snprintf(buf, sizeof(buf), fmt, a, b, c);
  return buf;
}

}  // namespace

DatasetSpec DatasetSpec::Default() {
  DatasetSpec s;
  s.terrains = {{"flat", 0.0, 0.35, 8.6, {}},
                {"slope20", 20.38 * kDeg, 0.5, 8.8, {}},
                {"slope28", 28.30 * kDeg, 0.5, 9.0, {}}};
  s.imperfections.timestamp_jitter = 0.001;
  s.imperfections.drop_probability = 0.005;
  s.imperfections.scan_decimation = 4;
  return s;
}

Status SoilByName(const std::string& name, SoilParams* out) {
  if (name == "sand") {
    *out = SoilParams::Sand();
  } else if (name == "loam") {
    *out = SoilParams::Loam();
  } else if (name == "clay") {
    *out = SoilParams::Clay();
  } else {
    return Status::Error(StatusCode::kInvalidArgument,
                         "soil: unknown \"" + name + "\" (sand, loam, clay)");
  }
  return Status::Ok();
}

std::string DigFileName(const TerrainCase& terrain, int session) {
  return "dig_" + terrain.label + "_s" + std::to_string(session) + ".h5";
}

Status GenerateDigSession(const MachineConfig& machine, const DatasetSpec& spec,
                          std::size_t terrain_index, int session, const std::string& path,
                          const ProgressFn& progress, const DigSessionHooks& hooks) {
  if (terrain_index >= spec.terrains.size()) {
    return Status::Error(StatusCode::kInvalidArgument,
                         "dataset: no terrain " + std::to_string(terrain_index));
  }
  const TerrainCase& tc = spec.terrains[terrain_index];
  const std::uint64_t base =
      spec.seed * 1000u + terrain_index * 100u + static_cast<std::uint64_t>(session);

  TerrainSpec ts;
  ts.slope = tc.slope;
  ts.pit_depth = tc.pit_depth;
  ts.pit_center = tc.pit_center;
  ts.cut_width = machine.bucket.width;
  ts.seed = base;
  Terrain terrain;
  XCV_RETURN_IF_ERROR(Terrain::Make(ts, &terrain));
  SoilParams soil_params;
  XCV_RETURN_IF_ERROR(SoilByName(spec.soil, &soil_params));
  if (hooks.soil) hooks.soil(&soil_params);
  SoilModel soil;
  XCV_RETURN_IF_ERROR(SoilModel::Make(&terrain, machine.bucket, soil_params, tc.obstacles, &soil));
  LidarSpec ls;
  ls.seed = base;
  Lidar lidar;
  XCV_RETURN_IF_ERROR(Lidar::Make(ls, &lidar));
  MachineSimOptions mo;
  mo.seed = base;
  if (hooks.machine) hooks.machine(&mo);
  std::unique_ptr<MachineSim> sim;
  XCV_RETURN_IF_ERROR(MachineSim::Create(machine, mo, &sim));
  const std::unique_ptr<BucketContactModel> contact =
      hooks.contact ? hooks.contact(&soil, sim.get()) : nullptr;
  const Kinematics kin(machine);
  ExpertParams ep;
  ep.seed = static_cast<std::uint64_t>(session);
  ExpertOperator expert(kin, ep);

  offline::LogFile log;
  log.machine = machine.name;
  for (int round = 1; round <= spec.rounds; ++round) {
    DigCycleSpec cs;
    cs.id = tc.label + "_s" + std::to_string(session) + "_r" + std::to_string(round);
    cs.terrain_label = tc.label;
    cs.operator_name = "expert" + std::to_string(session);
    cs.soil_label = spec.soil;
    cs.round = round;
    cs.seed = base * 10u + static_cast<std::uint64_t>(round);
    cs.slope = tc.slope;
    cs.pit_depth = tc.pit_depth;
    cs.contact = contact.get();
    offline::LogCycle cycle;
    DigCycleSummary sum;
    XCV_RETURN_IF_ERROR(RunDigCycle(*sim, soil, terrain, lidar, static_cast<std::uint64_t>(round),
                                    expert, cs, spec.imperfections, &cycle, &sum));
    if (progress) {
      progress(cs.id + Format(": %.1f s, peak force %.0f kN, fill %.0f%% of rated", sum.duration,
                              sum.peak_force / 1e3,
                              100.0 * sum.fill_volume / machine.bucket.rated_capacity));
    }
    log.cycles.push_back(std::move(cycle));
  }
  return offline::WriteLog(path, log, machine);
}

Status GenerateExcitation(const MachineConfig& machine, const DatasetSpec& spec,
                          const std::string& path, const ProgressFn& progress) {
  const Kinematics kin(machine);
  MachineSimOptions mo;
  mo.seed = spec.seed;
  std::unique_ptr<MachineSim> sim;
  XCV_RETURN_IF_ERROR(MachineSim::Create(machine, mo, &sim));
  offline::LogFile log;
  log.machine = machine.name;
  for (int k = 1; k <= spec.excitation_cycles; ++k) {
    ExcitationSpec es;
    es.duration = spec.excitation_duration;
    es.seed = spec.seed * 100u + static_cast<std::uint64_t>(k);
    ExcitationTrajectory traj;
    XCV_RETURN_IF_ERROR(ExcitationTrajectory::Make(es, kin, &traj));
    offline::LogCycle cycle;
    const std::string id = "excitation_" + std::to_string(k);
    XCV_RETURN_IF_ERROR(RunExcitationCycle(*sim, traj, id, spec.imperfections, &cycle));
    if (progress) {
      progress(id + Format(": %.0f s of free motion, seed %.0f, %.0f samples", es.duration,
                           static_cast<double>(es.seed), static_cast<double>(cycle.size())));
    }
    log.cycles.push_back(std::move(cycle));
  }
  return offline::WriteLog(path, log, machine);
}

Status GenerateDataset(const MachineConfig& machine, const DatasetSpec& spec,
                       const std::string& dir, const ProgressFn& progress) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) return Status::Error(StatusCode::kIoError, dir + ": " + ec.message());
  for (std::size_t t = 0; t < spec.terrains.size(); ++t) {
    for (int s = 1; s <= spec.sessions; ++s) {
      const std::string path = dir + "/" + DigFileName(spec.terrains[t], s);
      XCV_RETURN_IF_ERROR(GenerateDigSession(machine, spec, t, s, path, progress));
      if (progress) progress("wrote " + path);
    }
  }
  const std::string path = dir + "/excitation.h5";
  XCV_RETURN_IF_ERROR(GenerateExcitation(machine, spec, path, progress));
  if (progress) progress("wrote " + path);
  return Status::Ok();
}

}  // namespace xcv::sim
