#include "xcv/offline/shadow.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <map>
#include <utility>

#include "xcv/angle_rates.h"
#include "xcv/json_io.h"
#include "xcv/offline/common_goal.h"
#include "xcv/offline/h5_tree.h"
#include "xcv/offline/tool_checks.h"

#include "text_util.h"

namespace xcv::offline {
namespace {

namespace fs = std::filesystem;

PlannerInput SampleAt(const LogCycle& c, const LogMatrixX3& rates, std::size_t k) {
  const auto i = static_cast<Eigen::Index>(k);
  PlannerInput in;
  in.time = c.time[k];
  in.theta = c.joint_angle.row(i).transpose();
  in.theta_d = rates.row(i).transpose();
  for (std::size_t j = 0; j < in.pressure.size(); ++j) {
    in.pressure[j] = c.cylinder_pressure(i, static_cast<Eigen::Index>(j));
  }
  return in;
}

// Row `row` of the traces: the planner's output at `time` with the logged tooth.
void Record(const PlannerOutput& o, const NominalPlan& plan, double time, Eigen::Index row,
            ShadowCycle* s) {
  s->time.push_back(time);
  s->state.push_back(static_cast<long long>(o.state));
  s->reason.push_back(static_cast<long long>(o.reason));
  s->f_xcv.push_back(o.f_xcv);
  s->f_modulation.push_back(o.f_modulation);
  s->tip_target.row(row) = o.tip_target.transpose();
  s->plan.row(row) =
      plan.position[static_cast<std::size_t>(std::clamp(o.step, 0, plan.steps))].transpose();
}

Json Pair(const Vec2& v) { return Json::array({v.x(), v.y()}); }
Json Triple(const Vec3& v) { return Json::array({v.x(), v.y(), v.z()}); }

// "done at t = 9.31 s", "fault (pressure_out_of_range) at t = 4.20 s", ...
std::string EndText(const ShadowCycle& s) {
  if (s.end_state == PlannerState::kDigging) {
    return Format("still digging when the log ends at t = %.2f s", s.end_time);
  }
  std::string text = PlannerStateName(s.end_state);
  if (s.end_state != PlannerState::kDone) {
    text += Format(" (%s)", PlannerReasonName(s.end_reason));
  }
  return text + Format(" at t = %.2f s", s.end_time);
}

// The traces file of RunShadow (see shadow.h), as the bytes of the HDF5 file.
Status ShadowTracesImage(const std::string& path, const std::string& model_path, const Model& model,
                         const std::vector<ShadowCycle>& cycles, std::string* image) {
  H5Tree tree;
  tree.SetAttribute("", "format", "xcv-shadow-traces");
  tree.SetAttribute("", "version", 1LL);
  tree.SetAttribute("", "model", model_path);
  tree.SetAttribute("", "retreat_factor", model.planner.retreat_factor);
  for (std::size_t i = 0; i < cycles.size(); ++i) {
    const ShadowCycle& s = cycles[i];
    const std::string g = Format("cycles/%03zu", i);
    tree.SetAttribute(g, "name", s.name);
    tree.SetAttribute(g, "terrain", s.terrain);
    tree.SetAttribute(g, "skipped", s.skipped);
    if (s.time.empty()) continue;
    tree.SetAttribute(g, "f_threshold", s.f_threshold);
    tree.SetAttribute(g, "end_state", PlannerStateName(s.end_state));
    tree.SetAttribute(g, "end_reason", PlannerReasonName(s.end_reason));
    tree.AddVector(g + "/time", s.time);
    tree.AddIntVector(g + "/state", s.state);
    tree.AddIntVector(g + "/reason", s.reason);
    tree.AddVector(g + "/f_xcv", s.f_xcv);
    tree.AddVector(g + "/f_modulation", s.f_modulation);
    tree.AddMatrix(g + "/tip_target", s.tip_target);
    tree.AddMatrix(g + "/tooth_measured", s.tooth_measured);
    tree.AddMatrix(g + "/plan", s.plan);
  }
  return tree.Image(path, image);
}

}  // namespace

double DistanceToPath(const Vec2& p, const Eigen::Ref<const LogMatrixX2>& path) {
  double best = (path.row(0).transpose() - p).norm();
  for (Eigen::Index i = 0; i + 1 < path.rows(); ++i) {
    const Vec2 a = path.row(i).transpose();
    const Vec2 ab = path.row(i + 1).transpose() - a;
    const double len2 = ab.squaredNorm();
    const double t = len2 > 0.0 ? std::clamp((p - a).dot(ab) / len2, 0.0, 1.0) : 0.0;
    best = std::min(best, (a + t * ab - p).norm());
  }
  return best;
}

LogMatrixX3 FilteredDifferenceRates(const LogCycle& cycle, double cutoff) {
  AngleRateFilter filter(cutoff);
  LogMatrixX3 rates(cycle.joint_angle.rows(), 3);
  for (Eigen::Index k = 0; k < rates.rows(); ++k) {
    rates.row(k) =
        filter.Update(cycle.time[static_cast<std::size_t>(k)], cycle.joint_angle.row(k).transpose())
            .transpose();
  }
  return rates;
}

bool ShadowOptions::IsValid(std::string* why) const {
  if (!(entry_height >= -1.0 && entry_height <= 1.0)) {
    if (why != nullptr) *why = "entry_height: must be in [-1, 1] m";
    return false;
  }
  if (!(rate_filter == 0.0 || AngleRateFilter::IsValidCutoff(rate_filter))) {
    if (why != nullptr) {
      *why = Format("rate_filter: must be 0 (off) or in (0, %g] Hz", AngleRateFilter::kMaxCutoff);
    }
    return false;
  }
  return true;
}

Status ShadowCycleRun(const ShadowOptions& options, const LogCycle& cycle, Planner* planner,
                      ShadowCycle* out) {
  std::string why;
  if (!options.IsValid(&why)) return Invalid("shadow options: " + why);
  if (cycle.kind != "dig") {
    return Invalid("cycle " + cycle.id + ": kind \"" + cycle.kind + "\", not a dig cycle");
  }
  // Shapes only: the values go to the planner as they are, whose checks are what this shows.
  const auto n = static_cast<Eigen::Index>(cycle.size());
  if (n < 2 || cycle.joint_angle.rows() != n || cycle.cylinder_pressure.rows() != n ||
      (cycle.joint_velocity.rows() != 0 && cycle.joint_velocity.rows() != n)) {
    return Invalid(
        Format("cycle %s: time, joint_angle, joint_velocity and cylinder_pressure "
               "need N >= 2 rows each (%lld, %lld, %lld, %lld)",
               cycle.id.c_str(), static_cast<long long>(n),
               static_cast<long long>(cycle.joint_angle.rows()),
               static_cast<long long>(cycle.joint_velocity.rows()),
               static_cast<long long>(cycle.cylinder_pressure.rows())));
  }
  ShadowCycle s;
  s.name = cycle.id;
  s.terrain = cycle.terrain;
  s.samples = static_cast<int>(cycle.size());
  const bool logged = options.use_logged_rates && cycle.joint_velocity.rows() > 0;
  s.rates = logged ? RateSource::kJointVelocity : RateSource::kAngleDifferences;
  s.rate_filter = options.rate_filter;
  const LogMatrixX3 rates = options.rate_filter > 0.0
                                ? FilteredDifferenceRates(cycle, options.rate_filter)
                            : logged ? cycle.joint_velocity
                                     : AngleDifferenceRates(cycle);
  std::vector<double> dts(cycle.size() - 1);
  for (std::size_t k = 0; k + 1 < cycle.size(); ++k) dts[k] = cycle.time[k + 1] - cycle.time[k];
  s.sample_period = Median(&dts);
  const double step = planner->model().trajectory.dmp.dt;
  // Off by more than the planner's clock tolerance (faster by more ends in steps_too_fast).
  if (!(std::abs(s.sample_period - step) <= PlannerOptions::kPlanClockTolerance * step)) {
    s.warning = Format(
        "logged every %.4g s, the planner steps every %.4g s: its plan runs %.2fx as fast as the "
        "log's time (the machine is to call Step every %.4g s; a log more than 10 %% faster "
        "ends in steps_too_fast)",
        s.sample_period, step, step / s.sample_period, step);
  }
  // Unfiltered differences make every shipped dig retreat (docs/shadow_mode.md): said on the
  // console too, not only in the report's rates field.
  if (s.rates == RateSource::kAngleDifferences && !(options.rate_filter > 0.0)) {
    s.warning += std::string(s.warning.empty() ? "" : "; ") +
                 (cycle.joint_velocity.rows() > 0 ? "" : "no joint_velocity in the log: ") +
                 "joint rates from unfiltered angle differences, noise the observer reads as "
                 "force (all 18 shipped digs retreat so); --rate-filter 0.5 filters them";
  }
  const int modulation = options.modulation ? 1 : 0;
  const Kinematics& kin = *planner->kinematics();
  // The logged tooth of every sample (forward kinematics), once.
  LogMatrixX2 teeth(n, 2);
  for (Eigen::Index k = 0; k < n; ++k) {
    teeth.row(k) = kin.Forward(cycle.joint_angle.row(k).transpose()).head<2>().transpose();
  }
  const auto tooth_at = [&teeth](std::size_t k) -> Vec2 {
    return teeth.row(static_cast<Eigen::Index>(k)).transpose();
  };

  if (cycle.terrain_scan.rows() == 0) {
    s.skipped = "no terrain_scan: the planner begins from a scan";
    *out = std::move(s);
    return Status::Ok();
  }
  // The planner's ground of this scan, from a first Begin at the first sample the planner
  // takes (only the scan counts; a damaged sample before the entry is not the dig's).
  std::size_t entry = 0;
  PlannerState first = PlannerState::kFault;
  for (; entry < cycle.size(); ++entry) {
    planner->Reset();
    first = planner->Begin(cycle.terrain_scan, SampleAt(cycle, rates, entry), modulation);
    const PlannerReason reason = planner->output().reason;
    if (first == PlannerState::kDigging ||
        (reason != PlannerReason::kNotFinite && reason != PlannerReason::kRateOutOfRange)) {
      break;
    }
  }
  if (entry == cycle.size()) {  // no sample taken: sample 0's fault
    entry = 0;
    planner->Reset();
    planner->Begin(cycle.terrain_scan, SampleAt(cycle, rates, 0), modulation);
  }
  if (first == PlannerState::kDigging) {
    // The first sample whose tooth is at or below the ground (+ entry_height).
    const TerrainProfile& ground = *planner->profile();
    const auto below = [&](std::size_t k) {
      const Vec2 tooth = tooth_at(k);
      return tooth.y() <= ground.Height(tooth.x()) + options.entry_height;  // NaN: false
    };
    while (entry < cycle.size() && !below(entry)) ++entry;
    if (entry == cycle.size()) {
      planner->Reset();
      s.skipped = "the tooth never reaches the planner's ground of the scan";
      *out = std::move(s);
      return Status::Ok();
    }
    planner->Reset();
    planner->Begin(cycle.terrain_scan, SampleAt(cycle, rates, entry), modulation);
  }
  const PlannerOutput& o = planner->output();
  s.begin_index = static_cast<int>(entry);
  s.begin_time = cycle.time[entry];
  s.begin_state = o.state;
  s.begin_reason = o.reason;
  s.tooth = tooth_at(entry);
  s.end_index = s.begin_index;
  s.end_time = s.begin_time;
  s.end_state = o.state;
  s.end_reason = o.reason;
  s.end_sample = SampleAt(cycle, rates, entry);
  if (o.state == PlannerState::kDigging) {
    s.task = planner->task();
    s.task_in_range = planner->task_in_range();
    s.start = planner->start();
    s.plan_cut_area = planner->plan_cut_area();
    s.plan_deepening = planner->plan_deepening();
    s.f_threshold = o.f_threshold;
  }
  const auto rows = static_cast<Eigen::Index>(cycle.size() - entry);
  s.tip_target.resize(rows, 2);
  s.plan.resize(rows, 2);
  const NominalPlan& plan = *planner->nominal();
  Record(o, plan, s.begin_time, 0, &s);

  const bool truth = cycle.truth.soil_force.rows() == static_cast<Eigen::Index>(cycle.size());
  double truth_peak = 0.0, truth_sq = 0.0;
  std::vector<double> step_us;
  for (std::size_t k = entry + 1; k < cycle.size() && o.state == PlannerState::kDigging; ++k) {
    const PlannerInput in = SampleAt(cycle, rates, k);
    const auto t0 = std::chrono::steady_clock::now();
    planner->Step(in);
    const auto t1 = std::chrono::steady_clock::now();
    step_us.push_back(std::chrono::duration<double, std::micro>(t1 - t0).count());
    ++s.steps;
    Record(o, plan, in.time, static_cast<Eigen::Index>(k - entry), &s);
    s.end_index = static_cast<int>(k);
    s.end_time = in.time;
    s.end_state = o.state;
    s.end_reason = o.reason;
    s.end_sample = in;
    if (o.state != PlannerState::kDigging) break;
    if (o.f_xcv > s.f_peak) {
      s.f_peak = o.f_xcv;
      s.f_peak_time = in.time;
    }
    const double dt = in.time - cycle.time[k - 1];
    if (o.f_xcv > s.f_threshold) {
      s.above_time += dt;
      s.excess += (o.f_xcv - s.f_threshold) * dt;
    }
    if (truth) {
      const double f = cycle.truth.soil_force.row(static_cast<Eigen::Index>(k)).norm();
      truth_peak = std::max(truth_peak, f);
      truth_sq += std::pow(kForceScale * o.f_xcv - f, 2);
    }
  }
  const int digging_steps = s.end_state == PlannerState::kDigging ? s.steps : s.steps - 1;
  if (truth && digging_steps > 0 && truth_peak > 0.0) {
    s.truth_rms_percent = 100.0 * std::sqrt(truth_sq / digging_steps) / truth_peak;
  }
  s.tip_target.conservativeResize(s.end_index - s.begin_index + 1, 2);
  s.tooth_measured = teeth.middleRows(s.begin_index, s.end_index - s.begin_index + 1);
  s.plan.conservativeResize(s.end_index - s.begin_index + 1, 2);
  if (s.begin_state == PlannerState::kDigging) {
    // Every point of the plan against the expert's path from Begin to the end of the log (the
    // traces stop at the end state).
    const auto expert = teeth.bottomRows(rows);
    double sq = 0.0;
    for (int k = 0; k <= plan.steps; ++k) {
      const double d = DistanceToPath(plan.position[static_cast<std::size_t>(k)], expert);
      sq += d * d;
      s.plan_path_max = std::max(s.plan_path_max, d);
    }
    s.plan_path_rms = std::sqrt(sq / (plan.steps + 1));
  }
  s.step_median_us = step_us.empty() ? 0.0 : Median(&step_us);
  s.step_max_us = step_us.empty() ? 0.0 : *std::max_element(step_us.begin(), step_us.end());
  *out = std::move(s);
  return Status::Ok();
}

Json ShadowReportToJson(const ShadowRequest& req, const Model& model, const ShadowResult& r) {
  Json cycles = Json::array();
  std::map<std::string, int> reasons;
  for (const ShadowCycle& s : r.cycles) {
    Json c = {{"name", s.name},
              {"terrain", s.terrain},
              {"samples", s.samples},
              {"rates", s.rate_filter > 0.0 ? "filtered_differences" : RateSourceName(s.rates)},
              {"rate_filter", s.rate_filter},
              {"sample_period", s.sample_period},
              {"warning", s.warning},
              {"skipped", s.skipped}};
    if (s.begin_index >= 0) {
      c["begin"] = {{"index", s.begin_index},
                    {"time", s.begin_time},
                    {"state", PlannerStateName(s.begin_state)},
                    {"reason", PlannerReasonName(s.begin_reason)},
                    {"slope", s.task.slope},
                    {"depth", s.task.depth},
                    {"task_in_range", s.task_in_range},
                    {"start", Pair(s.start)},
                    {"tooth", Pair(s.tooth)},
                    {"start_distance", (s.start - s.tooth).norm()},
                    {"plan_path_rms", s.plan_path_rms},
                    {"plan_path_max", s.plan_path_max},
                    {"plan_cut_area", s.plan_cut_area},
                    {"plan_deepening", s.plan_deepening}};
      c["end"] = {{"index", s.end_index},
                  {"time", s.end_time},
                  {"state", PlannerStateName(s.end_state)},
                  {"reason", PlannerReasonName(s.end_reason)},
                  {"steps", s.steps},
                  {"sample",
                   {{"time", s.end_sample.time},
                    {"theta", Triple(s.end_sample.theta)},
                    {"theta_d", Triple(s.end_sample.theta_d)},
                    {"pressure", s.end_sample.pressure}}}};
      c["force"] = {{"threshold", s.f_threshold},
                    {"peak", s.f_peak},
                    {"peak_over_threshold", s.f_threshold > 0.0 ? s.f_peak / s.f_threshold : 0.0},
                    {"peak_time", s.f_peak_time},
                    {"above_time", s.above_time},
                    {"excess", s.excess},
                    {"retreat_level", model.planner.retreat_factor * s.f_threshold},
                    {"truth_rms_percent", s.truth_rms_percent}};
      c["step_us"] = {{"median", s.step_median_us}, {"max", s.step_max_us}};
      if (s.end_state == PlannerState::kFault || s.end_state == PlannerState::kRetreat) {
        ++reasons[PlannerReasonName(s.end_reason)];
      }
    }
    cycles.push_back(std::move(c));
  }
  Json report = {
      {"format", kShadowReportFormat},
      {"version", kShadowReportVersion},
      // As xcv-eval's report: what the numbers below are in (the terminal prints degrees).
      {"units",
       {{"slope", "rad"},
        {"depth, start, tooth, plan_path_*, plan_deepening, entry_height", "m (frame O)"},
        {"plan_cut_area", "m^2"},
        {"time, peak_time, above_time, sample_period", "s"},
        {"threshold, peak, retreat_level", "|F| / 1e5 N"},
        {"excess", "integral of max(F - F_th, 0) dt [1e5 N s]"},
        {"theta", "rad (absolute)"},
        {"theta_d", "rad/s"},
        {"pressure", "Pa"},
        {"rate_filter", "Hz"},
        {"step_us", "us"}}},
      {"model", {{"path", req.model_path}, {"description", model.provenance.description}}},
      {"options",
       {{"modulation", req.options.modulation},
        {"use_logged_rates", req.options.use_logged_rates},
        {"rate_filter", req.options.rate_filter},
        {"entry_height", req.options.entry_height}}},
      {"cycles", std::move(cycles)},
      {"skipped", r.skipped},
      {"summary",
       {{"cycles", r.cycles.size()},
        {"begun", r.begun},
        {"done", r.done},
        {"faults", r.faults},
        {"retreats", r.retreats},
        {"unfinished", r.unfinished},
        {"reasons", reasons}}}};
  return report;
}

Status RunShadow(const ShadowRequest& req, ShadowResult* result) {
  const auto say = [&req](const std::string& line) {
    if (req.progress) req.progress(line);
  };
  std::string why;
  if (!req.options.IsValid(&why)) return Invalid("shadow options: " + why);
  std::vector<std::string> files;
  XCV_RETURN_IF_ERROR(ExpandLogInputs(req.logs, &files));
  std::vector<ToolFile> inputs = {{"model", req.model_path}};
  for (const std::string& log : files) inputs.push_back({"logs", log});
  for (const std::string& log : req.logs) inputs.push_back({"logs", log});  // directories
  XCV_RETURN_IF_ERROR(CheckOutputPaths(inputs, {{"-o", req.report}, {"--traces", req.traces}}));
  for (const std::string* path : {&req.report, &req.traces}) {
    if (!path->empty()) XCV_RETURN_IF_ERROR(PrepareOutputFile(*path));
  }
  Model model;
  XCV_RETURN_IF_ERROR(ReadModel(req.model_path, &model));
  auto planner = std::make_unique<Planner>();

  // The file format's checks (shapes, finite values, time order) but not the machine's ranges:
  // an angle or a pressure out of range is for the planner's own checks to find.
  LogReadOptions read_options;
  read_options.check_machine_ranges = false;
  ShadowResult res;
  DistinctLogs distinct;
  for (const std::string& path : files) {
    LogFileImage file;
    XCV_RETURN_IF_ERROR(InspectLogFile(path, model.machine, &file));
    XCV_RETURN_IF_ERROR(distinct.Add(file));
    if (!file.machine_config_recorded) say(path + ": " + kMachineNameOnlyNote);
    const std::string file_name = fs::path(path).filename().string();
    for (const LogCycleInfo& info : file.cycles) {
      const std::string name = file_name + ":" + info.id;
      if (info.kind != "dig") {
        res.skipped.push_back(name + " (" + info.kind + ")");
        continue;
      }
      LogCycle cycle;
      XCV_RETURN_IF_ERROR(ReadLogCycle(file, info.id, model.machine, &cycle, read_options));
      // Set up for this cycle's scan, as the machine's computer would be for its scanner.
      const auto points = static_cast<std::size_t>(cycle.terrain_scan.rows());
      XCV_RETURN_IF_ERROR(
          planner->Init(model, std::max<std::size_t>(points, 1)).WithContext(req.model_path));
      ShadowCycle s;
      XCV_RETURN_IF_ERROR(ShadowCycleRun(req.options, cycle, planner.get(), &s).WithContext(path));
      s.name = name;
      std::string line = name + ": ";
      if (s.begin_index < 0) {
        line += "skipped: " + s.skipped;
      } else if (s.begin_state != PlannerState::kDigging) {
        line += Format("Begin at t = %.2f s: %s (%s)", s.begin_time,
                       PlannerStateName(s.begin_state), PlannerReasonName(s.begin_reason));
      } else {
        ++res.begun;
        line += Format(
            "T (%.1f deg, %.2f m)%s, begin at t = %.2f s %.2f m from p0(T), plan %.2f m RMS "
            "from the expert's path; %s after %d steps; "
            "F_xcv peak %.2f F_th, %.2f s above; step median %.1f us, max %.0f us",
            s.task.slope * 57.29577951308232, s.task.depth, s.task_in_range ? "" : " out of range",
            s.begin_time, (s.start - s.tooth).norm(), s.plan_path_rms, EndText(s).c_str(), s.steps,
            s.f_threshold > 0.0 ? s.f_peak / s.f_threshold : 0.0, s.above_time, s.step_median_us,
            s.step_max_us);
      }
      if (s.begin_index >= 0) {
        res.done += s.end_state == PlannerState::kDone;
        res.faults += s.end_state == PlannerState::kFault;
        res.retreats += s.end_state == PlannerState::kRetreat;
        res.unfinished += s.end_state == PlannerState::kDigging;
      }
      if (!s.warning.empty()) line += "; warning: " + s.warning;
      say(line);
      res.cycles.push_back(std::move(s));
    }
  }
  if (res.cycles.empty()) {
    std::string skipped;  // what the files held: "excitation.h5:excitation_1 (excitation), ..."
    for (const std::string& name : res.skipped) skipped += (skipped.empty() ? "" : ", ") + name;
    return NotFound("no dig cycles (kind \"dig\") in the logs given (" + skipped +
                    "): the planner digs");
  }
  // The report and the traces together, or neither.
  std::vector<FileContent> outputs;
  if (!req.report.empty()) {
    outputs.emplace_back(req.report, DumpJson(ShadowReportToJson(req, model, res), 1) + "\n");
  }
  if (!req.traces.empty()) {
    outputs.emplace_back(req.traces, "");
    XCV_RETURN_IF_ERROR(
        ShadowTracesImage(req.traces, req.model_path, model, res.cycles, &outputs.back().second));
  }
  XCV_RETURN_IF_ERROR(WriteOutputFiles(outputs));
  for (const FileContent& f : outputs) say("wrote " + f.first);
  if (result != nullptr) *result = std::move(res);
  return Status::Ok();
}

}  // namespace xcv::offline
