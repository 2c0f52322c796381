#include "xcv/sim/evaluation.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <cstdio>
#include <deque>
#include <limits>
#include <memory>
#include <utility>

#include "xcv/angle_rates.h"
#include "xcv/momentum_observer.h"
#include "xcv/offline/h5_tree.h"
#include "xcv/offline/tool_checks.h"
#include "xcv/sim/dataset.h"
#include "xcv/sim/lidar.h"
#include "xcv/types.h"

namespace xcv::sim {
namespace {

constexpr double kDeg = kPi / 180.0;

std::string Fmt(const char* fmt, double a, double b = 0.0, double c = 0.0, double d = 0.0) {
  char buf[256];
  std::snprintf(buf, sizeof(buf), fmt, a, b, c, d);
  return buf;
}

PlannerInput InputFrom(const SensorReadings& r) {
  PlannerInput in;
  in.time = r.time;
  in.theta = r.theta;
  in.theta_d = r.theta_dot;
  in.pressure = r.pressure;
  return in;
}

EvalCase Case(const std::string& name, const std::string& description, double slope_deg,
              double pit_depth, double pit_center, std::uint64_t terrain_seed) {
  EvalCase c;
  c.name = name;
  c.description = description;
  c.terrain.slope = slope_deg * kDeg;
  c.terrain.pit_depth = pit_depth;
  c.terrain.pit_center = pit_center;
  c.terrain.seed = terrain_seed;
  c.seed = terrain_seed;
  return c;
}

// Accumulates the force metrics of one signal against the threshold.
struct ForceStats {
  double peak = 0.0, time_above = 0.0, excess = 0.0;
  void Add(double f, double threshold, double dt) {
    peak = std::max(peak, f);
    if (f > threshold) {
      time_above += dt;
      excess += (f - threshold) * dt;
    }
  }
};

template <typename F>
double MaxOver(const std::vector<EvalRound>& rounds, F f) {
  double m = 0.0;
  for (const EvalRound& r : rounds) {
    if (r.begun) m = std::max(m, f(r));
  }
  return m;
}

template <typename F>
double SumOver(const std::vector<EvalRound>& rounds, F f) {
  double s = 0.0;
  for (const EvalRound& r : rounds) {
    if (r.begun) s += f(r);
  }
  return s;
}

int Begun(const std::vector<EvalRound>& rounds) {
  int n = 0;
  for (const EvalRound& r : rounds) n += r.begun ? 1 : 0;
  return n;
}

// Every case's rounds in one comparison named "all" (without the traces): the suite's summary is
// the runs' aggregates over it.
EvalComparison AllRounds(const std::vector<EvalComparison>& results) {
  EvalComparison all;
  all.case_name = "all";
  all.modulated.modulation = true;
  for (const EvalComparison& c : results) {
    for (const auto& [from, to] :
         {std::pair{&c.nominal, &all.nominal}, std::pair{&c.modulated, &all.modulated}}) {
      for (const EvalRound& r : from->rounds) {
        EvalRound copy = r;
        copy.trace = EvalTrace{};
        to->rounds.push_back(std::move(copy));
      }
    }
  }
  return all;
}

// JSON cannot hold inf / NaN: such values become null.
Json Num(double v) { return std::isfinite(v) ? Json(v) : Json(nullptr); }

Json RoundToJson(const EvalRound& r) {
  Json j;
  j["round"] = r.round;
  j["begun"] = r.begun;
  j["end_state"] = r.end_state;
  j["reason"] = r.reason;
  j["fault"] = r.fault;
  j["retreat"] = r.retreat;
  j["timed_out"] = r.timed_out;
  j["task"] = {
      {"slope_deg", Num(r.slope / kDeg)}, {"depth", Num(r.depth)}, {"in_range", r.in_range}};
  j["plan_cut_area"] = Num(r.plan_cut_area);
  j["plan_deepening"] = Num(r.plan_deepening);
  j["start"] = {Num(r.start.x()), Num(r.start.y())};
  j["f_threshold"] = Num(r.f_threshold);
  j["peak_true"] = Num(r.peak_true);
  j["peak_soil"] = Num(r.peak_soil);
  j["peak_observed"] = Num(r.peak_observed);
  j["peak_ratio"] = Num(r.f_threshold > 0.0 ? r.peak_true / r.f_threshold : 0.0);
  j["peak_ratio_observed"] = Num(r.f_threshold > 0.0 ? r.peak_observed / r.f_threshold : 0.0);
  j["time_above_true"] = Num(r.time_above_true);
  j["time_above_observed"] = Num(r.time_above_observed);
  j["excess_true"] = Num(r.excess_true);
  j["excess_observed"] = Num(r.excess_observed);
  j["fill"] = Num(r.fill);
  j["fill_volume"] = Num(r.fill_volume);
  j["payload_true"] = Num(r.payload_true);
  j["payload_weighed"] = Num(r.payload_weighed);
  j["payload_spread"] = Num(r.payload_spread);
  j["payload_ready"] = r.payload_ready;
  j["payload_contact"] = r.payload_contact;
  j["payload_side_force"] = Num(r.payload_side_force);
  j["payload_tared"] = r.payload_tared;
  j["payload_tare_pose_error"] = Num(r.payload_tare_pose_error);
  j["cycle_time"] = Num(r.cycle_time);
  j["tracking_rms"] = Num(r.tracking_rms);
  j["tracking_max"] = Num(r.tracking_max);
  j["bucket_angle_issues"] = r.bucket_angle_issues;
  if (std::isfinite(r.expert_peak)) {
    j["expert"] = {{"peak_true", Num(r.expert_peak)},
                   {"peak_ratio", Num(r.f_threshold > 0.0 ? r.expert_peak / r.f_threshold : 0.0)},
                   {"fill", Num(r.expert_fill)}};
  }
  return j;
}

Json RunToJson(const EvalRun& run) {
  Json j;
  j["modulation"] = run.modulation;
  j["peak_ratio"] = Num(run.peak_ratio());
  j["peak_ratio_observed"] = Num(run.peak_ratio_observed());
  j["excess"] = Num(run.excess());
  j["excess_observed"] = Num(run.excess_observed());
  j["time_above"] = Num(run.time_above());
  j["mean_fill"] = Num(run.mean_fill());
  j["mean_cycle_time"] = Num(run.mean_cycle_time());
  j["mean_tracking_rms"] = Num(run.mean_tracking_rms());
  j["mean_payload_error"] = Num(run.mean_payload_error());
  j["payload_weighed_rounds"] = run.payload_weighed_rounds();
  j["faults"] = run.faults();
  j["retreats"] = run.retreats();
  Json rounds = Json::array();
  for (const EvalRound& r : run.rounds) rounds.push_back(RoundToJson(r));
  j["rounds"] = rounds;
  return j;
}

}  // namespace

std::vector<EvalCase> DefaultSuite() {
  std::vector<EvalCase> suite;
  // The training terrains with the seeds of the shipped data set's session 1.
  const DatasetSpec ds = DatasetSpec::Default();
  for (std::size_t i = 0; i < ds.terrains.size(); ++i) {
    const TerrainCase& tc = ds.terrains[i];
    EvalCase c = Case(tc.label, "training terrain (data set session 1)", tc.slope / kDeg,
                      tc.pit_depth, tc.pit_center, DigSessionSeed(ds.seed, i, 1));
    c.soil = ds.soil;
    c.training_like = true;
    suite.push_back(c);
  }
  suite.push_back(
      Case("slope10", "unseen slope 10 deg (inside the trained range, between flat and 20 deg)", 10.0, 0.5, 8.7, 9101));
  suite.push_back(
      Case("slope24", "unseen slope 24 deg (inside the trained range)", 24.0, 0.5, 8.9, 9102));
  suite.push_back(
      Case("slope35", "unseen slope 35 deg (above the trained range)", 35.0, 0.5, 9.0, 9103));
  suite.push_back(
      Case("pit03", "flat, unseen pit 0.3 m (below the trained depths)", 0.0, 0.3, 8.6, 9104));
  suite.push_back(
      Case("pit08", "flat, unseen pit 0.8 m (above the trained depths)", 0.0, 0.8, 8.6, 9105));
  EvalCase clay = Case("clay", "flat training shape in firm clay", 0.0, 0.35, 8.6, 9106);
  clay.soil = "clay";
  suite.push_back(clay);
  EvalCase rock =
      Case("rock", "flat, a buried rock (r = 0.25 m) in the dig path", 0.0, 0.35, 8.6, 9107);
  Obstacle r;
  r.kind = ObstacleKind::kRock;
  r.center = Vec2(7.0, -0.85);
  r.radius = 0.25;
  rock.obstacles.push_back(r);
  suite.push_back(rock);
  EvalCase pipe = Case("pipe", "flat, a pipe (r = 0.15 m) across the trench", 0.0, 0.35, 8.6, 9108);
  Obstacle p;
  p.kind = ObstacleKind::kPipe;
  p.center = Vec2(6.6, -0.75);
  p.radius = 0.15;
  pipe.obstacles.push_back(p);
  suite.push_back(pipe);
  return suite;
}

std::vector<EvalCase> QuickSuite() {
  std::vector<EvalCase> quick;
  for (EvalCase c : DefaultSuite()) {
    if (c.name == "flat" || c.name == "slope20" || c.name == "rock") {
      c.rounds = 1;
      quick.push_back(c);
    }
  }
  return quick;
}

Status SelectCases(const std::vector<EvalCase>& suite, const std::string& suite_name,
                   const std::string& names, std::vector<EvalCase>* out) {
  const auto invalid = [](const std::string& m) {
    return Status::Error(StatusCode::kInvalidArgument, "--cases: " + m);
  };
  std::string known;
  for (const EvalCase& c : suite) known += (known.empty() ? "" : ", ") + c.name;
  std::vector<EvalCase> picked;
  std::size_t start = 0;
  while (true) {
    const std::size_t end = names.find(',', start);
    const std::string name =
        names.substr(start, end == std::string::npos ? std::string::npos : end - start);
    if (name.empty()) {
      return invalid("empty case name in \"" + names + "\" (comma-separated names: " + known + ")");
    }
    const auto is = [&name](const EvalCase& c) { return c.name == name; };
    if (std::any_of(picked.begin(), picked.end(), is)) return invalid(name + " given twice");
    const auto it = std::find_if(suite.begin(), suite.end(), is);
    if (it == suite.end()) {
      return invalid("no case \"" + name + "\" in suite " + suite_name + " (" + known + ")");
    }
    picked.push_back(*it);
    if (end == std::string::npos) break;
    start = end + 1;
  }
  *out = std::move(picked);
  return Status::Ok();
}

Status ApplyModelOverrides(const std::vector<ModelOverride>& overrides, Model* model) {
  const auto invalid = [](const std::string& m) {
    return Status::Error(StatusCode::kInvalidArgument, m);
  };
  DmpParams dmp = model->trajectory.dmp;
  // The planner's numbers by their model-file names, checked as the loader checks the file.
  Json planner = PlannerParamsToJson(model->planner);
  const std::string kPlanner = "planner.";
  std::string given;  // "--c1 60 --force-lead 0.2"
  for (const ModelOverride& o : overrides) {
    XCV_RETURN_IF_ERROR(offline::CheckFiniteOption(o.option, o.value));
    given += (given.empty() ? "" : " ") + o.option + Fmt(" %g", o.value);
    const std::string key = o.field.substr(o.field.rfind('.') + 1);
    if (o.field == "dmp.c1") {
      dmp.c1 = o.value;
    } else if (o.field == "dmp.c2") {
      dmp.c2 = o.value;
    } else if (o.field == "dmp.tau") {
      dmp.tau = o.value;
    } else if (o.field == kPlanner + key && planner.contains(key) && planner[key].is_number()) {
      planner[key] = o.value;
    } else {
      return invalid(o.option + ": " + o.field + " is not a model number that can be overridden");
    }
  }
  // A broken rule is the override's of its field, else the overrides' together.
  const auto blame = [&](const std::string& why) {
    for (const ModelOverride& o : overrides) {
      if (why.rfind(o.field + ":", 0) == 0) return invalid(o.option + Fmt(": %g: ", o.value) + why);
    }
    return invalid(given + ": " + why);
  };
  std::string why;
  TrajectoryModel trajectory = model->trajectory;
  trajectory.dmp = dmp;
  if (const Status st = ValidateTrajectoryModel(trajectory, ""); !st.ok()) {
    return blame(st.message());
  }
  PlannerParams params;
  if (const Status st = ParsePlannerParams(planner, "planner", &params); !st.ok()) {
    return blame(st.message());
  }
  model->trajectory.dmp = dmp;
  model->planner = params;
  return Status::Ok();
}

bool EvalOptions::IsValid(std::string* why) const {
  auto fail = [&](const char* m) {
    if (why != nullptr) *why = m;
    return false;
  };
  static_assert(kMaxHoldTime == 60.0, "the message names the bound");
  if (!(hold_time >= 0.0 && hold_time <= kMaxHoldTime)) {
    return fail("hold_time: must be in [0, 60] s");
  }
  if (!(max_dig_time > 0.0 && max_dig_time <= 600.0)) {
    return fail("max_dig_time: must be in (0, 600] s");
  }
  if (scan_decimation < 1) return fail("scan_decimation: must be >= 1");
  if (weigher_window < 1 || weigher_window > PayloadWeigher::kMaxWindow) {
    return fail("weigher_window: must be in [1, 512]");
  }
  if (!(weigher_max_rate > 0.0)) return fail("weigher_max_rate: must be > 0");
  // (At 1e-300 m the profile's x += profile_dx stopped moving and the loop never ended.)
  if (!(profile_dx >= 1e-3 && profile_dx <= 1.0)) {
    return fail("profile_dx: must be in [0.001, 1] m");
  }
  if (command_delay < 0 || command_delay > kMaxCommandDelay) {
    return fail("command_delay: must be in [0, 20] control periods");
  }
  if (!(std::abs(tare_return_error) <= kMaxTareReturnError)) {
    return fail(
        Fmt("tare_return_error: must be in [-%g, %g] rad", kMaxTareReturnError, kMaxTareReturnError)
            .c_str());
  }
  if (tare_return_error != 0.0 && !tare) return fail("tare_return_error: needs tare");
  if (!(rate_filter == 0.0 || AngleRateFilter::IsValidCutoff(rate_filter))) {
    return fail(
        Fmt("rate_filter: must be 0 (the gyros) or in (0, %g] Hz", AngleRateFilter::kMaxCutoff)
            .c_str());
  }
  if (!std::isfinite(max_bucket_rate)) {
    return fail("max_bucket_rate: must be finite (< 0: the model's)");
  }
  return machine.IsValid(why);
}

double EvalRun::peak_ratio() const noexcept {
  return MaxOver(rounds, [](const EvalRound& r) {
    return r.f_threshold > 0.0 ? r.peak_true / r.f_threshold : 0.0;
  });
}
double EvalRun::peak_ratio_observed() const noexcept {
  return MaxOver(rounds, [](const EvalRound& r) {
    return r.f_threshold > 0.0 ? r.peak_observed / r.f_threshold : 0.0;
  });
}
double EvalRun::excess() const noexcept {
  return SumOver(rounds, [](const EvalRound& r) { return r.excess_true; });
}
double EvalRun::excess_observed() const noexcept {
  return SumOver(rounds, [](const EvalRound& r) { return r.excess_observed; });
}
double EvalRun::time_above() const noexcept {
  return SumOver(rounds, [](const EvalRound& r) { return r.time_above_true; });
}
double EvalRun::mean_fill() const noexcept {
  const int n = Begun(rounds);
  return n == 0 ? 0.0 : SumOver(rounds, [](const EvalRound& r) { return r.fill; }) / n;
}
double EvalRun::mean_cycle_time() const noexcept {
  const int n = Begun(rounds);
  return n == 0 ? 0.0 : SumOver(rounds, [](const EvalRound& r) { return r.cycle_time; }) / n;
}
double EvalRun::mean_tracking_rms() const noexcept {
  const int n = Begun(rounds);
  return n == 0 ? 0.0 : SumOver(rounds, [](const EvalRound& r) { return r.tracking_rms; }) / n;
}
double EvalRun::mean_payload_error() const noexcept {
  const int n = payload_weighed_rounds();
  if (n == 0) return std::numeric_limits<double>::quiet_NaN();
  return SumOver(rounds,
                 [](const EvalRound& r) {
                   return r.payload_ready ? std::abs(r.payload_weighed - r.payload_true) : 0.0;
                 }) /
         n;
}
int EvalRun::payload_weighed_rounds() const noexcept {
  int n = 0;
  for (const EvalRound& r : rounds) n += r.begun && r.payload_ready ? 1 : 0;
  return n;
}
int EvalRun::faults() const noexcept {
  int n = 0;
  for (const EvalRound& r : rounds) n += (r.fault || !r.begun) ? 1 : 0;
  return n;
}
int EvalRun::retreats() const noexcept {
  int n = 0;
  for (const EvalRound& r : rounds) n += r.retreat ? 1 : 0;
  return n;
}

double EvalComparison::excess_ratio() const noexcept {
  const double a = nominal.excess(), b = modulated.excess();
  if (b > 0.0) return a / b;
  return a > 0.0 ? std::numeric_limits<double>::infinity() : 1.0;
}

namespace {

// The expert's log of a training-like case in `dir` (EvalOptions::expert_terrains), checked
// against the case: enough rounds, in order, its terrain and soil.
Status ReadExpertTerrain(const MachineConfig& machine, const EvalCase& eval_case,
                         const std::string& dir, offline::LogFile* expert_log) {
  TerrainCase tc;
  tc.label = eval_case.name;
  const std::string path = dir + "/" + DigFileName(tc, 1);
  XCV_RETURN_IF_ERROR(offline::ReadLog(path, machine, expert_log).WithContext("expert_terrains"));
  if (expert_log->cycles.size() < static_cast<std::size_t>(eval_case.rounds)) {
    return Status::Error(StatusCode::kInvalidArgument,
                         "expert_terrains: " + path + " has " +
                             std::to_string(expert_log->cycles.size()) + " cycles, the case " +
                             std::to_string(eval_case.rounds) + " rounds");
  }
  // The file's name picks it; its cycles say what ground they are (a slope20 log copied
  // under the flat name ran the flat case on slope20 ground).
  for (int k = 0; k < eval_case.rounds; ++k) {
    const offline::LogCycle& c = expert_log->cycles[static_cast<std::size_t>(k)];
    if (c.terrain != eval_case.name) {
      return Status::Error(StatusCode::kInvalidArgument,
                           "expert_terrains: " + path + ": cycle " + c.id + ": terrain \"" +
                               c.terrain + "\", not the case's \"" + eval_case.name + "\"");
    }
    // Round k digs the ground the expert's round k had (a file with its rounds reordered
    // gave round 1 the trench of round 2).
    if (c.round != k + 1) {
      return Status::Error(StatusCode::kInvalidArgument,
                           "expert_terrains: " + path + ": cycle " + c.id + " is round " +
                               std::to_string(c.round) + ", not the case's round " +
                               std::to_string(k + 1));
    }
    // The expert's peak and fill are compared with the case's: the same soil.
    if (c.soil.has_value() && *c.soil != eval_case.soil) {
      return Status::Error(StatusCode::kInvalidArgument,
                           "expert_terrains: " + path + ": cycle " + c.id + ": soil \"" + *c.soil +
                               "\", not the case's \"" + eval_case.soil + "\"");
    }
  }
  return Status::Ok();
}

}  // namespace

Status CheckExpertTerrains(const MachineConfig& machine, const std::vector<EvalCase>& cases,
                           const EvalOptions& options) {
  if (options.expert_terrains.empty()) return Status::Ok();
  std::error_code ec;
  if (!std::filesystem::is_directory(options.expert_terrains, ec)) {
    return Status::Error(StatusCode::kInvalidArgument,
                         "expert_terrains: " + options.expert_terrains +
                             ": not a directory (the data set's log directory, e.g. data/logs)");
  }
  for (const EvalCase& c : cases) {
    if (!c.training_like) continue;
    offline::LogFile log;
    XCV_RETURN_IF_ERROR(ReadExpertTerrain(machine, c, options.expert_terrains, &log));
  }
  return Status::Ok();
}

Status RunEvalCase(const Model& model, const EvalCase& eval_case, bool modulation,
                   const EvalOptions& options, EvalRun* out, const EvalProgressFn& progress) {
  std::string why;
  if (!options.IsValid(&why)) {
    return Status::Error(StatusCode::kInvalidArgument, "evaluation options: " + why);
  }
  if (eval_case.rounds < 1 || eval_case.rounds > kMaxRounds) {
    return Status::Error(StatusCode::kInvalidArgument, eval_case.name + ": rounds must be in [1, " +
                                                           std::to_string(kMaxRounds) + "]");
  }
  const MachineConfig& machine = model.machine;
  const std::string mode = modulation ? "modulated" : "nominal";

  // The world, as GenerateDigSession builds it (dataset.cc).
  TerrainSpec ts = eval_case.terrain;
  ts.cut_width = machine.bucket.width;
  Terrain terrain;
  XCV_RETURN_IF_ERROR(Terrain::Make(ts, &terrain).WithContext(eval_case.name));
  SoilParams soil_params;
  XCV_RETURN_IF_ERROR(SoilByName(eval_case.soil, &soil_params).WithContext(eval_case.name));
  SoilModel soil;
  XCV_RETURN_IF_ERROR(
      SoilModel::Make(&terrain, machine.bucket, soil_params, eval_case.obstacles, &soil)
          .WithContext(eval_case.name));
  LidarSpec ls;
  ls.seed = eval_case.seed;
  Lidar lidar;
  XCV_RETURN_IF_ERROR(Lidar::Make(ls, &lidar));
  MachineSimOptions mo = options.machine;
  mo.seed = eval_case.seed;
  std::unique_ptr<MachineSim> sim;
  XCV_RETURN_IF_ERROR(MachineSim::Create(machine, mo, &sim));
  auto planner = std::make_unique<Planner>();
  Model planner_model = model;
  if (options.max_bucket_rate >= 0.0)
    planner_model.planner.max_bucket_rate = options.max_bucket_rate;
  planner->options() = options.planner;  // Init checks them
  XCV_RETURN_IF_ERROR(planner->Init(planner_model).WithContext("planner"));
  const double dt = sim->options().control_period;
  const double rated = machine.bucket.rated_capacity;

  EvalRun run;
  run.case_name = eval_case.name;
  run.modulation = modulation;
  run.modulation_onset = model.planner.modulation_onset;
  // The experts' terrains of this case, one per round (EvalOptions::expert_terrains).
  offline::LogFile expert_log;
  const bool expert_terrain = !options.expert_terrains.empty() && eval_case.training_like;
  if (expert_terrain) {
    XCV_RETURN_IF_ERROR(
        ReadExpertTerrain(machine, eval_case, options.expert_terrains, &expert_log));
  }
  LidarScan scan, kept;
  for (int k = 1; k <= eval_case.rounds; ++k) {
    EvalRound r;
    r.round = k;
    if (expert_terrain) {
      const offline::LogCycle& c = expert_log.cycles[static_cast<std::size_t>(k - 1)];
      XCV_RETURN_IF_ERROR(terrain.SetProfile(c.truth.terrain_profile_x, c.truth.terrain_profile_y)
                              .WithContext("expert_terrains: cycle " + c.id));
      if (c.truth.soil_force.rows() > 0 && !c.truth.bucket_soil_mass.empty()) {
        r.expert_peak = c.truth.soil_force.rowwise().norm().maxCoeff() / kForceScale;
        double mass = 0.0;
        for (double m : c.truth.bucket_soil_mass) mass = std::max(mass, m);
        r.expert_fill = mass / (soil_params.density * rated);
      }
    }
    for (double x = ts.x_min; x <= ts.x_max + 1e-9; x += options.profile_dx) {
      r.profile_x.push_back(x);
      r.profile_before.push_back(terrain.Height(x));
    }
    lidar.Scan(terrain, static_cast<std::uint64_t>(k), &scan);
    XCV_RETURN_IF_ERROR(DecimateScan(scan, options.scan_decimation, &kept));
    const std::uint64_t round_seed = DigCycleSeed(eval_case.seed, k);

    // The planner's inputs: the readings, with EvalOptions::rate_filter's rates if it is on.
    AngleRateFilter rates(options.rate_filter > 0.0 ? options.rate_filter
                                                    : AngleRateFilter::kDefaultCutoff);
    const auto input = [&]() {
      PlannerInput in = InputFrom(sim->readings());
      if (options.rate_filter > 0.0) in.theta_d = rates.Update(in.time, in.theta);
      return in;
    };
    // Begin once to learn the start pose, put the machine there, and begin on its readings.
    planner->Reset();
    PlannerState st = planner->Begin(kept.points, input(), modulation);
    if (st == PlannerState::kDigging) {
      const Vec3 pose = planner->start_pose();
      planner->Reset();
      if (!sim->Reset(pose, round_seed)) {
        return Status::Error(StatusCode::kInvalidArgument,
                             eval_case.name + ": the machine cannot be put at the start pose");
      }
      soil.Reset();
      rates.Reset();  // the machine was put at rest at the pose
      st = planner->Begin(kept.points, input(), modulation);
    }
    const PlannerOutput& o0 = planner->output();
    r.begun = st == PlannerState::kDigging;
    r.end_state = PlannerStateName(st);
    r.reason = PlannerReasonName(o0.reason);
    if (!r.begun) {
      r.fault = true;
      r.profile_after = r.profile_before;
      if (progress) {
        progress(eval_case.name + " " + mode + " round " + std::to_string(k) + ": Begin failed (" +
                 r.reason + ")");
      }
      run.rounds.push_back(std::move(r));
      continue;
    }
    r.slope = planner->task().slope;
    r.depth = planner->task().depth;
    r.in_range = planner->task_in_range();
    r.plan_cut_area = planner->plan_cut_area();
    for (double x : r.profile_x) r.profile_scanned.push_back(planner->profile()->Height(x));
    r.plan_deepening = planner->plan_deepening();
    r.start = planner->start();
    r.f_threshold = o0.f_threshold;
    const NominalPlan& plan = *planner->nominal();
    for (int i = 0; i <= plan.steps; ++i) {
      r.nominal_x.push_back(plan.position[static_cast<std::size_t>(i)].x());
      r.nominal_y.push_back(plan.position[static_cast<std::size_t>(i)].y());
    }

    sim->SetContactModel(&soil);
    PayloadWeigher weigher(options.weigher_window, options.weigher_max_rate);
    PayloadWeigher empty(options.weigher_window, options.weigher_max_rate);  // EvalOptions::tare
    bool taring = false;
    ForceStats truth, observed;
    double tracking_sq = 0.0;
    int tracking_n = 0;
    const double t0 = sim->readings().time;
    // Joint targets (and feed-forward rates) on their way to the machine, oldest first: the
    // front drives the next period; command_delay + 1 entries.
    std::deque<std::pair<Vec3, Vec3>> commands(static_cast<std::size_t>(options.command_delay) + 1,
                                               {o0.theta_target, Vec3::Zero()});
    Vec2 tip_target = o0.tip_target;
    bool digging = true;
    double hold_left = options.hold_time;
    while (true) {
      sim->Step(commands.front().first, commands.front().second);
      if (!sim->healthy()) {
        sim->SetContactModel(nullptr);
        return Status::Error(
            StatusCode::kInvalidArgument,
            eval_case.name + " " + mode + " round " + std::to_string(k) +
                ": the physics became unstable (MuJoCo: " + MachineSim::last_warning() + ")");
      }
      const double t = sim->readings().time - t0;
      const Vec2 tooth = sim->tooth();
      if (digging) {
        const double e = (tooth - tip_target).norm();
        tracking_sq += e * e;
        ++tracking_n;
        r.tracking_max = std::max(r.tracking_max, e);
      }
      const PlannerOutput& o = planner->Step(input());
      const Vec2 f_ext = sim->mean_external_force();
      const double f_true = f_ext.norm() / kForceScale;
      const double f_soil = (f_ext - soil.last().weight).norm() / kForceScale;
      const double f_obs = o.f_xcv;
      truth.Add(f_true, r.f_threshold, dt);
      observed.Add(f_obs, r.f_threshold, dt);
      r.peak_soil = std::max(r.peak_soil, f_soil);
      if (o.bucket != BucketAngleStatus::kOk && o.state == PlannerState::kDigging) {
        ++r.bucket_angle_issues;
      }
      commands.pop_front();
      // EvalOptions::tare_return_error: the empty bucket is held that far off the loaded pose.
      commands.emplace_back(taring
                                ? Vec3(o.theta_target + Vec3::Constant(options.tare_return_error))
                                : o.theta_target,
                            options.rate_feedforward ? o.theta_d_target : Vec3::Zero());
      tip_target = o.tip_target;
      if (options.traces) {
        EvalTrace& tr = r.trace;
        tr.time.push_back(t);
        tr.target_x.push_back(o.tip_target.x());
        tr.target_y.push_back(o.tip_target.y());
        tr.tooth_x.push_back(tooth.x());
        tr.tooth_y.push_back(tooth.y());
        tr.f_true.push_back(f_true);
        tr.f_soil.push_back(f_soil);
        tr.f_observed.push_back(f_obs);
        tr.f_modulation.push_back(o.f_modulation);
        tr.f_threshold.push_back(r.f_threshold);
        tr.phi_target.push_back(o.phi);
        tr.phi.push_back(sim->kinematics().Forward(sim->theta()).z());
        tr.phase.push_back(o.phase);
        tr.fill.push_back(soil.fill_volume() / rated);
        tr.state.push_back(static_cast<long long>(o.state));
      }
      if (digging) {
        const bool ended = o.state != PlannerState::kDigging;
        const bool timeout = t >= options.max_dig_time;
        if (ended || timeout) {
          digging = false;
          r.timed_out = !ended;
          r.cycle_time = t;
          r.end_state = PlannerStateName(o.state);
          r.reason = PlannerReasonName(o.reason);
          r.fault = o.state == PlannerState::kFault;
          r.retreat = o.state == PlannerState::kRetreat;
        }
      } else {
        if (planner->observer()->started()) {
          (taring ? empty : weigher)
              .Add(planner->observer()->output(), sim->readings().theta, sim->readings().theta_dot);
        }
        hold_left -= dt;
        if (hold_left <= 1e-9) {
          if (taring) break;
          r.fill_volume = soil.fill_volume();
          r.payload_true = soil.soil_mass();
          if (!options.tare) break;
          // The loaded window is done: dump where the bucket is held, weigh it empty there.
          soil.Dump();
          taring = true;
          hold_left = options.hold_time;
        }
      }
    }
    sim->SetContactModel(nullptr);
    r.peak_true = truth.peak;
    r.time_above_true = truth.time_above;
    r.excess_true = truth.excess;
    r.peak_observed = observed.peak;
    r.time_above_observed = observed.time_above;
    r.excess_observed = observed.excess;
    r.tracking_rms = tracking_n > 0 ? std::sqrt(tracking_sq / tracking_n) : 0.0;
    r.fill = r.fill_volume / rated;
    // The tare's own side force is what it cancels, so only its window must have filled.
    r.payload_tared = taring && empty.count() >= options.weigher_window;
    if (r.payload_tared) weigher.SetTare(empty.mean_force(), empty.mean_pose());
    r.payload_tare_pose_error = weigher.tare_pose_error();
    r.payload_ready = weigher.ready() && (!options.tare || r.payload_tared);
    r.payload_weighed = weigher.mass();
    r.payload_spread = weigher.spread();
    r.payload_contact = weigher.contact();
    r.payload_side_force = weigher.side_force();
    soil.Dump();
    for (double x : r.profile_x) r.profile_after.push_back(terrain.Height(x));
    if (progress) {
      progress(eval_case.name + " " + mode + " round " + std::to_string(k) + ": " + r.end_state +
               (r.reason != "none" ? " (" + r.reason + ")" : std::string()) +
               Fmt(", peak %.2f x F_th, excess %.3f, fill %.0f%%, %.1f s",
                   r.peak_true / std::max(r.f_threshold, 1e-12), r.excess_true, 100.0 * r.fill,
                   r.cycle_time) +
               (std::isfinite(r.expert_peak)
                    ? Fmt(" (expert on this ground: peak %.2f x F_th, fill %.0f%%)",
                          r.expert_peak / std::max(r.f_threshold, 1e-12), 100.0 * r.expert_fill)
                    : std::string()));
    }
    run.rounds.push_back(std::move(r));
  }
  *out = std::move(run);
  return Status::Ok();
}

std::vector<EvalCheck> CheckTargets(const std::vector<EvalComparison>& results,
                                    const EvalTargets& targets) {
  std::vector<EvalCheck> checks;
  for (const EvalComparison& c : results) {
    const double peak = c.modulated.peak_ratio();
    checks.push_back({c.case_name, "modulated peak / F_th", peak, targets.max_peak_ratio,
                      peak <= targets.max_peak_ratio});
    // A modulated run without any excess meets it whatever the nominal did (ratio 1 when
    // neither run exceeds F_th: nothing to reduce).
    const double ratio = c.excess_ratio();
    checks.push_back({c.case_name, "excess nominal / modulated", ratio, targets.min_excess_ratio,
                      ratio >= targets.min_excess_ratio || c.modulated.excess() == 0.0});
    if (c.training_like) {
      const double fill = c.modulated.mean_fill();
      checks.push_back(
          {c.case_name, "modulated mean fill", fill, targets.min_fill, fill >= targets.min_fill});
    }
    if (c.clean) {
      const double faults = c.nominal.faults() + c.modulated.faults();
      checks.push_back({c.case_name, "faults (both modes)", faults, 0.0, faults == 0.0});
    }
  }
  return checks;
}

Json EvalReportToJson(const std::vector<EvalComparison>& results,
                      const std::vector<EvalCheck>& checks) {
  Json j;
  j["format"] = "xcv-eval-report";
  j["version"] = 1;
  j["units"] = {{"force", "|F| / 1e5 N"},
                {"excess", "integral of max(F - F_th, 0) dt [1e5 N s]"},
                {"time", "s"},
                {"fill", "soil in the bucket / rated capacity"},
                {"payload", "kg"},
                {"tracking", "m"}};
  Json cases = Json::array();
  for (const EvalComparison& c : results) {
    Json jc;
    jc["name"] = c.case_name;
    jc["training_like"] = c.training_like;
    jc["clean"] = c.clean;
    jc["nominal"] = RunToJson(c.nominal);
    jc["modulated"] = RunToJson(c.modulated);
    const double nom_peak = c.nominal.peak_ratio(), mod_peak = c.modulated.peak_ratio();
    jc["peak_ratio_nominal_over_modulated"] = Num(mod_peak > 0.0 ? nom_peak / mod_peak : 0.0);
    jc["excess_ratio"] = Num(c.excess_ratio());
    cases.push_back(jc);
  }
  j["cases"] = cases;
  Json jchecks = Json::array();
  int failed = 0;
  for (const EvalCheck& k : checks) {
    jchecks.push_back({{"case", k.case_name},
                       {"target", k.target},
                       {"value", Num(k.value)},
                       {"bound", k.bound},
                       {"pass", k.pass}});
    failed += k.pass ? 0 : 1;
  }
  j["targets"] = jchecks;
  const EvalComparison all = AllRounds(results);
  const EvalRun &nom = all.nominal, &mod = all.modulated;
  j["summary"] = {{"cases", results.size()},
                  {"worst_peak_ratio_nominal", nom.peak_ratio()},
                  {"worst_peak_ratio_modulated", mod.peak_ratio()},
                  {"excess_nominal", nom.excess()},
                  {"excess_modulated", mod.excess()},
                  {"excess_ratio", Num(all.excess_ratio())},  // inf (none modulated): null
                  {"time_above_nominal", nom.time_above()},
                  {"time_above_modulated", mod.time_above()},
                  {"mean_fill_nominal", nom.mean_fill()},
                  {"mean_fill_modulated", mod.mean_fill()},
                  {"mean_payload_error_nominal", Num(nom.mean_payload_error())},
                  {"mean_payload_error_modulated", Num(mod.mean_payload_error())},
                  {"mean_tracking_rms_nominal", nom.mean_tracking_rms()},
                  {"mean_tracking_rms_modulated", mod.mean_tracking_rms()},
                  {"faults", nom.faults() + mod.faults()},
                  {"retreats", nom.retreats() + mod.retreats()},
                  {"targets_failed", failed}};
  return j;
}

std::string EvalTable(const std::vector<EvalComparison>& results) {
  // Two tables of the same cases (nominal / modulated in every column): the force, then the
  // dig; each ends with the suite over all rounds ("all"). A value that does not exist (no
  // round weighed) prints "-".
  auto num = [](const char* format, double v) {
    char b[32];
    if (std::isfinite(v)) {
      std::snprintf(b, sizeof(b), format, v);
    } else {
      std::snprintf(b, sizeof(b), "%s", std::isinf(v) ? "inf" : "-");
    }
    return std::string(b);
  };
  auto row = [](std::string* s, const char* format, auto... args) {
    char line[320];
    std::snprintf(line, sizeof(line), format, args...);
    *s += line;
  };
  auto force_row = [&](std::string* s, const EvalComparison& c, const char* f_th) {
    row(s, "%-10s %6s | %6.2f %6.2f | %8.2f %8.2f | %10.3f %10.3f | %s\n", c.case_name.c_str(),
        f_th, c.nominal.peak_ratio(), c.modulated.peak_ratio(), c.nominal.time_above(),
        c.modulated.time_above(), c.nominal.excess(), c.modulated.excess(),
        num("%.1f", c.excess_ratio()).c_str());
  };
  auto dig_row = [&](std::string* s, const EvalComparison& c) {
    row(s, "%-10s | %6.0f %6.0f | %8s %8s | %10.3f %10.3f | %6.1f %6.1f | %d/%d %d/%d\n",
        c.case_name.c_str(), 100.0 * c.nominal.mean_fill(), 100.0 * c.modulated.mean_fill(),
        num("%.0f", c.nominal.mean_payload_error()).c_str(),
        num("%.0f", c.modulated.mean_payload_error()).c_str(), c.nominal.mean_tracking_rms(),
        c.modulated.mean_tracking_rms(), c.nominal.mean_cycle_time(), c.modulated.mean_cycle_time(),
        c.nominal.faults(), c.nominal.retreats(), c.modulated.faults(), c.modulated.retreats());
  };
  const std::string rule(97, '-');
  const EvalComparison all = AllRounds(results);
  std::string s;
  row(&s, "%-10s %6s | %-13s | %-17s | %-21s | %s\n", "case", "F_th", "peak / F_th",
      "above F_th [s]", "excess [1e5 N s]", "excess ratio");
  row(&s, "%-10s %6s | %6s %6s | %8s %8s | %10s %10s |\n", "", "[1e5N]", "nom", "mod", "nom", "mod",
      "nom", "mod");
  s += rule + "\n";
  for (const EvalComparison& c : results) {
    const double th = c.modulated.rounds.empty() ? 0.0 : c.modulated.rounds.front().f_threshold;
    force_row(&s, c, num("%.2f", th).c_str());
  }
  s += rule + "\n";
  force_row(&s, all, "");
  s += "\n";
  row(&s, "%-10s | %-13s | %-17s | %-21s | %-13s | %s\n", "case", "fill [%]", "payload err [kg]",
      "tracking RMS [m]", "cycle [s]", "faults/retreats");
  row(&s, "%-10s | %6s %6s | %8s %8s | %10s %10s | %6s %6s | %s\n", "", "nom", "mod", "nom", "mod",
      "nom", "mod", "nom", "mod", "nom mod");
  s += rule + "\n";
  for (const EvalComparison& c : results) dig_row(&s, c);
  s += rule + "\n";
  dig_row(&s, all);
  s += "(true force; above F_th and excess: sums over the rounds; fill, payload error (rounds "
       "weighed), tracking and cycle: means; all: every round of the suite)\n";
  return s;
}

Status EvalTracesImage(const std::string& path, const std::vector<EvalComparison>& results,
                       std::string* image) {
  offline::H5Tree tree;
  tree.SetAttribute("", "format", "xcv-eval-traces");
  tree.SetAttribute("", "version", 1LL);
  tree.SetAttribute("", "force_unit", "|F| / 1e5 N");
  for (const EvalComparison& c : results) {
    const std::string cg = "cases/" + c.case_name;
    tree.SetAttribute(cg, "training_like", static_cast<long long>(c.training_like));
    tree.SetAttribute(cg, "clean", static_cast<long long>(c.clean));
    for (const EvalRun* run : {&c.nominal, &c.modulated}) {
      const std::string mg = cg + (run->modulation ? "/modulated" : "/nominal");
      tree.SetAttribute(mg, "modulation", static_cast<long long>(run->modulation));
      tree.SetAttribute(mg, "modulation_onset", run->modulation_onset);
      for (const EvalRound& r : run->rounds) {
        const std::string g = mg + "/round_" + std::to_string(r.round);
        tree.SetAttribute(g, "begun", static_cast<long long>(r.begun));
        tree.SetAttribute(g, "end_state", r.end_state);
        tree.SetAttribute(g, "reason", r.reason);
        tree.SetAttribute(g, "slope", r.slope);
        tree.SetAttribute(g, "depth", r.depth);
        tree.SetAttribute(g, "plan_cut_area", r.plan_cut_area);
        tree.SetAttribute(g, "plan_deepening", r.plan_deepening);
        tree.SetAttribute(g, "f_threshold", r.f_threshold);
        tree.SetAttribute(g, "peak_true", r.peak_true);
        tree.SetAttribute(g, "peak_observed", r.peak_observed);
        tree.SetAttribute(g, "excess_true", r.excess_true);
        tree.SetAttribute(g, "excess_observed", r.excess_observed);
        tree.SetAttribute(g, "fill", r.fill);
        tree.SetAttribute(g, "payload_true", r.payload_true);
        tree.SetAttribute(g, "payload_weighed", r.payload_weighed);
        tree.SetAttribute(g, "cycle_time", r.cycle_time);
        tree.AddVector(g + "/profile_x", r.profile_x);
        tree.AddVector(g + "/profile_before", r.profile_before);
        tree.AddVector(g + "/profile_after", r.profile_after);
        if (!r.begun) continue;  // Begin failed: no plan, no traces
        std::vector<double> nominal;
        for (std::size_t i = 0; i < r.nominal_x.size(); ++i) {
          nominal.push_back(r.nominal_x[i]);
          nominal.push_back(r.nominal_y[i]);
        }
        tree.AddArray(g + "/nominal", std::move(nominal), r.nominal_x.size(), 2);
        tree.AddVector(g + "/profile_scanned", r.profile_scanned);
        const EvalTrace& tr = r.trace;
        const std::size_t n = tr.time.size();
        std::vector<double> target, tooth;
        target.reserve(2 * n);
        tooth.reserve(2 * n);
        for (std::size_t i = 0; i < n; ++i) {
          target.push_back(tr.target_x[i]);
          target.push_back(tr.target_y[i]);
          tooth.push_back(tr.tooth_x[i]);
          tooth.push_back(tr.tooth_y[i]);
        }
        tree.AddVector(g + "/time", tr.time);
        tree.AddArray(g + "/target", std::move(target), n, 2);
        tree.AddArray(g + "/tooth", std::move(tooth), n, 2);
        tree.AddVector(g + "/f_true", tr.f_true);
        tree.AddVector(g + "/f_soil", tr.f_soil);
        tree.AddVector(g + "/f_observed", tr.f_observed);
        tree.AddVector(g + "/f_modulation", tr.f_modulation);
        tree.AddVector(g + "/f_threshold", tr.f_threshold);
        tree.AddVector(g + "/phi_target", tr.phi_target);
        tree.AddVector(g + "/phi", tr.phi);
        tree.AddVector(g + "/phase", tr.phase);
        tree.AddVector(g + "/fill", tr.fill);
        tree.AddIntVector(g + "/state", tr.state);
      }
    }
  }
  return tree.Image(path, image);
}

}  // namespace xcv::sim
