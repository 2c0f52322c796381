// xcv-sim: the simulated machine. Generates expert-like dig logs and excitation logs in the
// xcv-log v1 schema (docs/log_schema.md).
#include <cmath>
#include <cstdio>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include <CLI/CLI.hpp>

#include "xcv/machine_config.h"
#include "xcv/offline/tool_checks.h"
#include "xcv/sim/dataset.h"
#include "xcv/types.h"

#include "command_line.h"

namespace {

constexpr double kDeg = xcv::kPi / 180.0;

// Bounds of --rock / --pipe [m]: the buried obstacles of the suite are 0.15-0.25 m across a
// trench a few metres from the machine.
constexpr double kMaxObstacleRadius = 1.0;
constexpr double kMaxObstacleOffset = 50.0;

int Fail(const xcv::Status& st) { return xcv::tools::RunError("xcv-sim", st.ToString()); }

void Progress(const std::string& line) {
  std::printf("xcv-sim: %s\n", line.c_str());
  std::fflush(stdout);
}

}  // namespace

int main(int argc, char** argv) {
  xcv::offline::RemoveTemporaryFilesOnSignal();
  CLI::App app{
      "xcv-sim: MuJoCo excavator front with hydraulics, a soil model (fundamental earthmoving\n"
      "equation) on a terrain that keeps its cuts, a VLP-16-like LiDAR and a scripted expert\n"
      "operator. Writes logs in the xcv-log v1 schema (docs/log_schema.md), with the\n"
      "simulator's ground truth under truth/. Same seeds, same files."};
  app.set_version_flag("--version", std::string("xcv-sim ") + XCV_VERSION);
  app.require_subcommand(1);
  std::string machine_path = "data/machine_dx380lc.json";
  app.add_option("--machine", machine_path, "machine config JSON")->capture_default_str();

  xcv::sim::DatasetSpec spec = xcv::sim::DatasetSpec::Default();
  std::string out_dir = "data/logs";
  CLI::App* dataset = app.add_subcommand(
      "dataset", "Generate the shipped data set: dig cycles on flat ground and two slopes "
                 "(20.4 and 28.3 deg), consecutive rounds, sessions of different operators, and "
                 "excitation cycles for identification.");
  dataset->add_option("-o,--out", out_dir, "output directory")
      ->capture_default_str()
      ->check(xcv::tools::kOutputPath);
  dataset->add_option("--sessions", spec.sessions, "operators (sessions), 1 to 99")
      ->capture_default_str()
      ->check(xcv::tools::kInteger);
  dataset->add_option("--rounds", spec.rounds, "consecutive rounds per terrain, 1 to 9")
      ->capture_default_str()
      ->check(xcv::tools::kInteger);
  dataset->add_option("--soil", spec.soil, "sand, loam or clay")->capture_default_str();
  dataset->add_option("--excitation-cycles", spec.excitation_cycles, "free-motion cycles, 1 to 99")
      ->capture_default_str()
      ->check(xcv::tools::kInteger);
  dataset->add_option("--excitation-duration", spec.excitation_duration, "[s] each, in (6, 3600]")
      ->capture_default_str()
      ->check(xcv::tools::kFinite);
  dataset->add_option("--seed", spec.seed, "master seed")
      ->capture_default_str()
      ->check(xcv::tools::kSeed);

  double slope_deg = 20.0, pit = 0.5;
  int session = 1;
  std::string dig_out = "out/dig.h5";
  std::vector<std::string> rocks, pipes;
  CLI::App* dig = app.add_subcommand("dig", "Expert dig cycles on one terrain.");
  // Degrees within the terrain's +-1.2 rad (--slope 89 was refused in radians).
  dig->add_option("--slope", slope_deg, "slope angle [deg]")
      ->capture_default_str()
      ->check(xcv::tools::InRange(-68.0, 68.0));
  dig->add_option("--pit", pit, "pit depth [m]")
      ->capture_default_str()
      ->check(xcv::tools::InRange(0.0, 5.0));
  dig->add_option("--rounds", spec.rounds, "consecutive rounds, 1 to 9")
      ->capture_default_str()
      ->check(xcv::tools::kInteger);
  dig->add_option("--soil", spec.soil, "sand, loam or clay")->capture_default_str();
  dig->add_option("--operator", session, "operator (expert seed)")
      ->capture_default_str()
      ->check(xcv::tools::InRange(1, xcv::sim::kMaxSessions));
  dig->add_option("--seed", spec.seed, "master seed")
      ->capture_default_str()
      ->check(xcv::tools::kSeed);
  dig->add_option(
         "--rock", rocks,
         "buried rock X,Y,RADIUS in frame O [m], |X|, |Y| <= 50, RADIUS in (0, 1] (repeatable)")
      ->take_all();
  dig->add_option("--pipe", pipes,
                  "buried pipe across the trench X,Y,RADIUS [m], bounds as --rock (repeatable)")
      ->take_all();
  dig->add_option("-o,--out", dig_out, "log file")
      ->capture_default_str()
      ->check(xcv::tools::kOutputPath);

  std::string exc_out = "out/excitation.h5";
  CLI::App* exc = app.add_subcommand("excitation", "Free-motion excitation cycles.");
  exc->add_option("--cycles", spec.excitation_cycles, "cycles, 1 to 99")
      ->capture_default_str()
      ->check(xcv::tools::kInteger);
  exc->add_option("--duration", spec.excitation_duration, "[s] each, in (6, 3600]")
      ->capture_default_str()
      ->check(xcv::tools::kFinite);
  exc->add_option("--seed", spec.seed, "master seed")
      ->capture_default_str()
      ->check(xcv::tools::kSeed);
  exc->add_option("-o,--out", exc_out, "log file")
      ->capture_default_str()
      ->check(xcv::tools::kOutputPath);
  // --machine is the tool's: accepted after the subcommand too ("xcv-sim dig --machine m.json"
  // was "arguments were not expected").
  for (CLI::App* sub : {dataset, dig, exc}) {
    sub->fallthrough();
    sub->footer("Also --machine FILE, the machine config (JSON, default " + machine_path +
                "), before or after the subcommand.");
  }

  if (const int rc = xcv::tools::ParseCommandLine(app, argc, argv); rc >= 0) return rc;

  xcv::MachineConfig machine;
  xcv::Status st = xcv::LoadMachineConfig(machine_path, &machine);
  if (!st.ok()) return Fail(st);

  if (*dig) {
    spec.terrains = {{"slope" + std::to_string(static_cast<int>(std::lround(slope_deg))),
                      slope_deg * kDeg, pit, 8.6 + 0.4 * std::sin(slope_deg * kDeg), {}}};
    for (const auto& [list, kind] : {std::pair{&rocks, xcv::sim::ObstacleKind::kRock},
                                     std::pair{&pipes, xcv::sim::ObstacleKind::kPipe}}) {
      const char* option = kind == xcv::sim::ObstacleKind::kRock ? "--rock" : "--pipe";
      for (const std::string& text : *list) {
        double v[3] = {0, 0, 0};  // plain decimal numbers (sscanf took "0x10" and " 7")
        const bool plain = xcv::tools::ReadFiniteList(text, 3, v);
        const double x = v[0], y = v[1], r = v[2];
        // Bounds before the simulation: a 5 m rock simulated its round and then failed its own
        // log's joint-limit check, a 100 m pipe made the physics unstable.
        if (!plain || !(std::abs(x) <= kMaxObstacleOffset && std::abs(y) <= kMaxObstacleOffset) ||
            !(r > 0.0 && r <= kMaxObstacleRadius)) {
          return xcv::tools::OptionError(
              "xcv-sim", std::string(option) + ": \"" + text +
                             "\" is not X,Y,RADIUS [m] with |X|, |Y| <= 50 and RADIUS in (0, 1]");
        }
        xcv::sim::Obstacle o;
        o.kind = kind;
        o.center = xcv::Vec2(x, y);
        o.radius = r;
        spec.terrains[0].obstacles.push_back(o);
      }
    }
  }
  // Every option is checked before anything is simulated or written.
  if (std::string why; !spec.IsValid(&why)) {
    // The fields each subcommand sets, by its options.
    std::vector<std::pair<const char*, const char*>> options;
    if (*dataset) {
      options = {{"sessions", "--sessions"},
                 {"rounds", "--rounds"},
                 {"soil", "--soil"},
                 {"excitation_cycles", "--excitation-cycles"},
                 {"excitation_duration", "--excitation-duration"},
                 {"seed", "--seed"}};
    } else if (*dig) {
      options = {{"rounds", "--rounds"},
                 {"soil", "--soil"},
                 {"terrain.slope", "--slope"},
                 {"terrain.pit_depth", "--pit"},
                 {"seed", "--seed"}};
    } else {
      options = {{"excitation_cycles", "--cycles"},
                 {"excitation_duration", "--duration"},
                 {"seed", "--seed"}};
    }
    return xcv::tools::OptionError("xcv-sim", xcv::tools::NameOption(why, options));
  }

  if (*dataset) {
    st = xcv::sim::GenerateDataset(machine, spec, out_dir, Progress);
  } else {
    const std::string& out = *dig ? dig_out : exc_out;
    st = xcv::offline::CheckOutputPaths({{"--machine", machine_path}}, {{"-o", out}});
    if (st.ok()) st = xcv::offline::PrepareOutputFile(out);
    if (!st.ok()) return Fail(st);
    st = *dig ? xcv::sim::GenerateDigSession(machine, spec, 0, session, out, Progress)
              : xcv::sim::GenerateExcitation(machine, spec, out, Progress);
    if (st.ok()) Progress("wrote " + out);
  }
  return st.ok() ? 0 : Fail(st);
}
