#include "xcv/sim/dataset.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "xcv/offline/log.h"
#include "xcv/offline/tool_checks.h"
#include "xcv/types.h"

namespace xcv::sim {
namespace {

constexpr double kDeg = kPi / 180.0;

std::string Format(const char* fmt, double a, double b, double c) {
  char buf[160];
  std::snprintf(buf, sizeof(buf), fmt, a, b, c);
  return buf;
}

TerrainSpec TerrainSpecOf(const TerrainCase& tc, double cut_width, std::uint64_t seed) {
  TerrainSpec ts;
  ts.slope = tc.slope;
  ts.pit_depth = tc.pit_depth;
  ts.pit_center = tc.pit_center;
  ts.cut_width = cut_width;
  ts.seed = seed;
  return ts;
}

Status CheckSpec(const DatasetSpec& spec) {
  std::string why;
  if (!spec.IsValid(&why)) {
    return Status::Error(StatusCode::kInvalidArgument, "dataset: " + why + " (nothing written)");
  }
  return Status::Ok();
}

}  // namespace

bool DatasetSpec::IsValid(std::string* why) const {
  auto fail = [why](const std::string& m) {
    if (why != nullptr) *why = m;
    return false;
  };
  if (terrains.empty()) return fail("terrains: none given");
  if (terrains.size() > kMaxTerrains) {
    return fail("terrains: at most " + std::to_string(kMaxTerrains));
  }
  for (std::size_t i = 0; i < terrains.size(); ++i) {
    std::string sub;
    if (!TerrainSpecOf(terrains[i], TerrainSpec{}.cut_width, 0).IsValid(&sub)) {
      return fail("terrains[" + std::to_string(i) + "] (" + terrains[i].label + "): " + sub);
    }
  }
  if (sessions < 1) return fail("sessions: must be >= 1");
  if (sessions > kMaxSessions) return fail("sessions: must be <= " + std::to_string(kMaxSessions));
  if (rounds < 1) return fail("rounds: must be >= 1");
  if (rounds > kMaxRounds) {
    return fail("rounds: must be <= " + std::to_string(kMaxRounds));
  }
  SoilParams soil_params;
  if (const Status st = SoilByName(soil, &soil_params); !st.ok()) return fail(st.message());
  if (excitation_cycles < 1) return fail("excitation_cycles: must be >= 1");
  if (excitation_cycles > kMaxExcitationCycles) {
    return fail("excitation_cycles: must be <= " + std::to_string(kMaxExcitationCycles));
  }
  ExcitationSpec excitation;
  excitation.duration = excitation_duration;
  if (!(excitation_duration <= kMaxExcitationDuration) || !excitation.IsValid(nullptr)) {
    char msg[96];
    std::snprintf(msg, sizeof(msg), "excitation_duration: must be in (%g, %g] s",
                  2.0 * excitation.fade, kMaxExcitationDuration);
    return fail(msg);
  }
  if (seed > kMaxDatasetSeed) return fail("seed: must be <= " + std::to_string(kMaxDatasetSeed));
  if (!(imperfections.timestamp_jitter >= 0.0 && std::isfinite(imperfections.timestamp_jitter))) {
    return fail("imperfections.timestamp_jitter: must be finite and >= 0");
  }
  if (!(imperfections.drop_probability >= 0.0 && imperfections.drop_probability < 1.0)) {
    return fail("imperfections.drop_probability: must be in [0, 1)");
  }
  return true;
}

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

std::uint64_t DigSessionSeed(std::uint64_t seed, std::size_t terrain, int session) {
  return seed * 1000u + terrain * 100u + static_cast<std::uint64_t>(session);
}

std::uint64_t DigCycleSeed(std::uint64_t session_seed, int round) {
  return session_seed * 10u + static_cast<std::uint64_t>(round);
}

std::uint64_t ExcitationCycleSeed(std::uint64_t seed, int cycle) {
  return seed * 100u + static_cast<std::uint64_t>(cycle);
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
  XCV_RETURN_IF_ERROR(CheckSpec(spec));
  if (session < 1 || session > kMaxSessions) {
    return Status::Error(StatusCode::kInvalidArgument,
                         "session: must be in [1, " + std::to_string(kMaxSessions) + "]");
  }
  const TerrainCase& tc = spec.terrains[terrain_index];
  const std::uint64_t base = DigSessionSeed(spec.seed, terrain_index, session);

  Terrain terrain;
  XCV_RETURN_IF_ERROR(Terrain::Make(TerrainSpecOf(tc, machine.bucket.width, base), &terrain));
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
  log.machine_config = machine;
  for (int round = 1; round <= spec.rounds; ++round) {
    DigCycleSpec cs;
    cs.id = tc.label + "_s" + std::to_string(session) + "_r" + std::to_string(round);
    cs.terrain_label = tc.label;
    cs.operator_name = "expert" + std::to_string(session);
    cs.soil_label = spec.soil;
    cs.round = round;
    cs.seed = DigCycleSeed(base, round);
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
  XCV_RETURN_IF_ERROR(CheckSpec(spec));
  const Kinematics kin(machine);
  MachineSimOptions mo;
  mo.seed = spec.seed;
  std::unique_ptr<MachineSim> sim;
  XCV_RETURN_IF_ERROR(MachineSim::Create(machine, mo, &sim));
  offline::LogFile log;
  log.machine = machine.name;
  log.machine_config = machine;
  for (int k = 1; k <= spec.excitation_cycles; ++k) {
    ExcitationSpec es;
    es.duration = spec.excitation_duration;
    es.seed = ExcitationCycleSeed(spec.seed, k);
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
  XCV_RETURN_IF_ERROR(CheckSpec(spec));
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) return Status::Error(StatusCode::kIoError, dir + ": " + ec.message());
  const auto dig_path = [&](std::size_t t, int s) {
    return dir + "/" + DigFileName(spec.terrains[t], s);
  };
  const std::string excitation = dir + "/excitation.h5";
  // Every file writable before the first is replaced.
  std::vector<std::string> names = {"excitation.h5"};
  for (std::size_t t = 0; t < spec.terrains.size(); ++t) {
    for (int s = 1; s <= spec.sessions; ++s) {
      XCV_RETURN_IF_ERROR(offline::PrepareOutputFile(dig_path(t, s)));
      names.push_back(DigFileName(spec.terrains[t], s));
    }
  }
  XCV_RETURN_IF_ERROR(offline::PrepareOutputFile(excitation));
  // Logs of another set left beside this one (more sessions before) would be read with it by
  // every tool that takes the directory.
  std::vector<std::string> others;
  for (const auto& e : std::filesystem::directory_iterator(dir, ec)) {
    const std::string name = e.path().filename().string();
    if (offline::IsLogFileName(name) &&
        std::find(names.begin(), names.end(), name) == names.end()) {
      others.push_back(name);
    }
  }
  if (ec) return Status::Error(StatusCode::kIoError, dir + ": " + ec.message());
  std::sort(others.begin(), others.end());
  std::string stale;
  for (const std::string& name : others) stale += (stale.empty() ? "" : ", ") + name;
  if (!stale.empty()) {
    return Status::Error(StatusCode::kInvalidArgument,
                         dir + ": holds logs this data set would not replace (" + stale +
                             "): the tools that read the directory would take both sets; "
                             "write into an empty directory or remove them");
  }
  for (std::size_t t = 0; t < spec.terrains.size(); ++t) {
    for (int s = 1; s <= spec.sessions; ++s) {
      XCV_RETURN_IF_ERROR(GenerateDigSession(machine, spec, t, s, dig_path(t, s), progress));
      if (progress) progress("wrote " + dig_path(t, s));
    }
  }
  XCV_RETURN_IF_ERROR(GenerateExcitation(machine, spec, excitation, progress));
  if (progress) progress("wrote " + excitation);
  return Status::Ok();
}

}  // namespace xcv::sim
