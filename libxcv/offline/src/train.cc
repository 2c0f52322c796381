#include "xcv/offline/train.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>
#include <map>
#include <memory>
#include <utility>

#include <Eigen/Cholesky>

#include "xcv/bucket_angle.h"
#include "xcv/kinematics.h"
#include "xcv/offline/common_goal.h"
#include "xcv/offline/h5_tree.h"
#include "xcv/offline/identify.h"
#include "xcv/offline/model_draft.h"
#include "xcv/offline/tool_checks.h"
#include "xcv/planner.h"
#include "xcv/sha256.h"
#include "xcv/types.h"

#include "text_util.h"

namespace xcv::offline {
namespace {

constexpr const char* kReportFormat = "xcv-train-report";
constexpr int kReportVersion = 1;
constexpr const char* kTrainingSetFormat = "xcv-training-set";
constexpr int kTrainingSetVersion = 1;

using PathMatrix = Eigen::Matrix<double, Eigen::Dynamic, 2>;

// Quintic smoothstep on [0, 1]: zero first and second derivatives at both ends.
double Smoothstep5(double u) {
  u = std::clamp(u, 0.0, 1.0);
  return u * u * u * (10.0 + u * (-15.0 + 6.0 * u));
}

// Linear interpolation of the profile (ascending x) at x; held constant outside.
double ProfileAt(const std::vector<double>& px, const std::vector<double>& py, double x) {
  if (x <= px.front()) return py.front();
  if (x >= px.back()) return py.back();
  const auto it = std::upper_bound(px.begin(), px.end(), x);
  const std::size_t i = static_cast<std::size_t>(it - px.begin());
  const double u = (x - px[i - 1]) / (px[i] - px[i - 1]);
  return (1.0 - u) * py[i - 1] + u * py[i];
}

// Rows at fractional sample index q of `m` (rows at uniform spacing), linear.
Vec3 RowAt(const Eigen::MatrixX3d& m, double q) {
  const double qmax = static_cast<double>(m.rows() - 1);
  q = std::clamp(q, 0.0, qmax);
  const auto i = static_cast<Eigen::Index>(std::min(std::floor(q), qmax - 1.0));
  const double u = q - static_cast<double>(i);
  return ((1.0 - u) * m.row(i) + u * m.row(i + 1)).transpose();
}

// Central differences (one-sided at the ends) of rows at spacing h.
PathMatrix Derivative(const PathMatrix& p, double h) {
  const Eigen::Index n = p.rows();
  PathMatrix d(n, 2);
  for (Eigen::Index k = 0; k < n; ++k) {
    if (k == 0) {
      d.row(k) = (p.row(1) - p.row(0)) / h;
    } else if (k == n - 1) {
      d.row(k) = (p.row(n - 1) - p.row(n - 2)) / h;
    } else {
      d.row(k) = (p.row(k + 1) - p.row(k - 1)) / (2.0 * h);
    }
  }
  return d;
}

double RmsDistance(const PathMatrix& a, const PathMatrix& b, Eigen::Index rows, double* max) {
  double sum = 0.0, mx = 0.0;
  for (Eigen::Index k = 0; k < rows; ++k) {
    const double e = (a.row(k) - b.row(k)).norm();
    sum += e * e;
    mx = std::max(mx, e);
  }
  if (max != nullptr) *max = mx;
  return std::sqrt(sum / static_cast<double>(std::max<Eigen::Index>(rows, 1)));
}

// True if `name` ("<file>:<id>" or the bare id) names the cycle `cycle` ("<file>:<id>").
bool NamesCycle(const std::string& name, const std::string& cycle) {
  return name == cycle || name == cycle.substr(cycle.rfind(':') + 1);
}

bool Listed(const std::vector<std::string>& names, const Demo& d) {
  return std::any_of(names.begin(), names.end(),
                     [&d](const std::string& name) { return NamesCycle(name, d.name); });
}

// Why a cycle cannot be a demo, or "" if it can; fills `demo` (name, task, segment, tip).
std::string PrepareDemo(const Kinematics& kin, const LogCycle& c, const TrainOptions& o,
                        DigTaskExtractor* extractor, Demo* demo) {
  if (c.terrain_scan.rows() == 0) return "no terrain_scan: the task parameters need a scan";
  if (c.swing_angle.size() != c.size()) return "no swing_angle: the end of the dig is the swing";
  if (static_cast<std::size_t>(c.terrain_scan.rows()) > extractor->max_points()) {
    const Status init = extractor->Init(o.task, static_cast<std::size_t>(c.terrain_scan.rows()));
    if (!init.ok()) return "task: " + init.message();
  }
  DigTask& task = demo->scan;
  if (extractor->Extract(c.terrain_scan, &task) != TerrainFeatureStatus::kOk) {
    return Format(
        "terrain_scan: task parameters not found (%s; ground band %zu returns in the "
        "region of interest, trench profile %d bins)",
        TerrainFeatureStatusName(task.status), task.ground.roi_points, task.trench_bins);
  }
  demo->task = task.task;
  const TerrainFeatureExtractor& trench = extractor->trench();
  demo->profile_x.clear();
  demo->profile_y.clear();
  for (int i = 0; i < trench.profile_size(); ++i) {
    demo->profile_x.push_back(trench.profile_x(i));
    demo->profile_y.push_back(trench.profile_y(i));
  }

  std::vector<double> grid;
  Eigen::MatrixX3d theta;
  const Status smooth = SmoothAngles(c, o, &grid, &theta);
  if (!smooth.ok()) return smooth.message();
  const auto m = static_cast<Eigen::Index>(grid.size());
  // (tooth x, y, phi - th2): the tooth by forward kinematics and its direction relative to the
  // arm (the bucket schedule's angle), unwrapped over time.
  Eigen::MatrixX3d tip(m, 3);
  for (Eigen::Index i = 0; i < m; ++i) {
    const Vec3 q = kin.Forward(theta.row(i).transpose());
    double rel = std::remainder(q.z() - theta(i, 1), 2.0 * kPi);
    if (i > 0) rel = tip(i - 1, 2) + std::remainder(rel - tip(i - 1, 2), 2.0 * kPi);
    tip.row(i) = Eigen::RowVector3d(q.x(), q.y(), rel);
  }
  // Start of the swing, on the raw time stamps.
  // (Time stamps may be negative, relative to a trigger: "not found" is NaN, not -1.)
  double t_swing = std::numeric_limits<double>::quiet_NaN();
  for (std::size_t i = 0; i < c.size(); ++i) {
    if (std::abs(c.swing_angle[i] - c.swing_angle[0]) > o.swing_threshold) {
      t_swing = c.time[i];
      break;
    }
  }
  if (std::isnan(t_swing)) return "no dig phase: the swing angle never leaves its initial value";
  const double dt = 1.0 / o.sample_rate;
  const auto swing_index = static_cast<Eigen::Index>(std::floor((t_swing - grid[0]) / dt));
  Eigen::Index entry = -1;
  for (Eigen::Index i = 0; i < std::min(swing_index, m); ++i) {
    if (tip(i, 1) <= ProfileAt(demo->profile_x, demo->profile_y, tip(i, 0)) + o.entry_height) {
      entry = i;
      break;
    }
  }
  if (entry < 0) {
    return Format(
        "no dig phase: the tooth never reaches the scanned surface before the swing "
        "starts at t = %.2f s",
        t_swing);
  }
  demo->t_entry = grid[static_cast<std::size_t>(entry)];
  demo->t_swing = t_swing;
  const double duration = t_swing - demo->t_entry;
  if (duration < o.min_dig_duration || duration > o.max_dig_duration) {
    return Format("dig phase of %.2f s (t = %.2f to %.2f s) outside [%.1f, %.1f] s", duration,
                  demo->t_entry, t_swing, o.min_dig_duration, o.max_dig_duration);
  }
  // Time normalisation onto steps + 1 samples.
  const int steps = o.dmp.NominalSteps();
  demo->tip.resize(steps + 1, 2);
  demo->bucket.resize(steps + 1);
  const double q0 = static_cast<double>(entry);
  const double q1 = (t_swing - grid[0]) / dt;
  demo->exit_step = 0;
  for (int k = 0; k <= steps; ++k) {
    const double q = q0 + (q1 - q0) * static_cast<double>(k) / steps;
    const Vec3 row = RowAt(tip, q);
    demo->tip.row(k) = row.head<2>().transpose();
    demo->bucket(k) = row.z();
    if (demo->tip(k, 1) <=
        ProfileAt(demo->profile_x, demo->profile_y, demo->tip(k, 0)) + o.entry_height) {
      demo->exit_step = k;
    }
  }
  double path = 0.0;
  for (int k = 1; k <= steps; ++k) path += (demo->tip.row(k) - demo->tip.row(k - 1)).norm();
  if (!(path >= o.min_dig_path)) {
    return Format("the tooth moves %.3f m in the dig phase (t = %.2f to %.2f s), less than %.2f m",
                  path, demo->t_entry, t_swing, o.min_dig_path);
  }
  return "";
}

// Least squares of `targets` (one row per demo) on (1, slope, depth) with a small ridge on the
// slope and depth columns: the coefficients, one row per target column.
Eigen::MatrixX3d AffineInTask(const std::vector<const Demo*>& demos, const Eigen::MatrixXd& targets,
                              double ridge) {
  Eigen::Matrix3d ata = Eigen::Matrix3d::Zero();
  Eigen::Matrix3Xd atb = Eigen::Matrix3Xd::Zero(3, targets.cols());
  for (std::size_t i = 0; i < demos.size(); ++i) {
    const Vec3 a(1.0, demos[i]->task.slope, demos[i]->task.depth);
    ata += a * a.transpose();
    atb += a * targets.row(static_cast<Eigen::Index>(i));
  }
  ata(1, 1) += ridge;
  ata(2, 2) += ridge;
  return ata.ldlt().solve(atb).transpose();
}

// p0 = C (1, slope, depth).
StartModel FitStartModel(const std::vector<const Demo*>& demos, double ridge) {
  Eigen::MatrixXd starts(demos.size(), 2);
  for (std::size_t i = 0; i < demos.size(); ++i) {
    starts.row(static_cast<Eigen::Index>(i)) = demos[i]->tip.row(0);
  }
  StartModel model;
  model.coefficients = AffineInTask(demos, starts, ridge);
  return model;
}

// What `path` (rows (x, y), frame O) cuts out of `ground` (a demo's scan as the planner sees it,
// PlannerGroundProfile), as the planner measures its own plan (planner.min_cut_area).
double CutOf(const TerrainProfile& ground, const Eigen::Matrix<double, Eigen::Dynamic, 2>& path) {
  std::vector<Vec2> points(static_cast<std::size_t>(path.rows()));
  for (Eigen::Index k = 0; k < path.rows(); ++k) {
    points[static_cast<std::size_t>(k)] = path.row(k).transpose();
  }
  return CutArea(ground, points.data(), points.size());
}

// planner.min_cut_area's range (PlannerParams::IsValid) for `area`; empty if it is valid.
std::string MinCutAreaError(double area) {
  PlannerParams p;
  p.min_cut_area = area;
  std::string why;
  return p.IsValid(&why) ? std::string() : why;
}

// The demos' phi - th2 at `knots` points of the normalised time, each affine in the task.
BucketSchedule FitBucketSchedule(const std::vector<const Demo*>& demos, int knots, double ridge) {
  BucketSchedule schedule;
  if (knots == 0 || demos.empty()) return schedule;
  Eigen::MatrixXd values(demos.size(), knots);
  for (std::size_t i = 0; i < demos.size(); ++i) {
    const Eigen::VectorXd& b = demos[i]->bucket;
    const double last = static_cast<double>(b.size() - 1);
    for (int k = 0; k < knots; ++k) {
      const double q = last * k / (knots - 1);
      const auto j = static_cast<Eigen::Index>(std::min(std::floor(q), last - 1.0));
      const double w = q - static_cast<double>(j);
      values(static_cast<Eigen::Index>(i), k) = (1.0 - w) * b(j) + w * b(j + 1);
    }
  }
  schedule.knots = knots;
  schedule.coefficients.topRows(knots) = AffineInTask(demos, values, ridge);
  return schedule;
}

RoleErrors Summarise(const std::vector<Demo>& demos, DemoRole role) {
  RoleErrors e;
  for (const Demo& d : demos) {
    if (d.role != role) continue;
    ++e.cycles;
    e.mean_rms_tip_error += d.rms_tip_error;
    e.max_rms_tip_error = std::max(e.max_rms_tip_error, d.rms_tip_error);
    e.mean_start_error += d.start_error;
    e.max_start_error = std::max(e.max_start_error, d.start_error);
    e.mean_rms_planned_error += d.rms_planned_error;
    e.mean_rms_bucket_error += d.rms_bucket_error;
  }
  if (e.cycles > 0) {
    e.mean_rms_tip_error /= e.cycles;
    e.mean_start_error /= e.cycles;
    e.mean_rms_planned_error /= e.cycles;
    e.mean_rms_bucket_error /= e.cycles;
  }
  return e;
}

PathMatrix PlanPositions(const NominalPlan& plan) {
  PathMatrix p(plan.steps + 1, 2);
  for (int k = 0; k <= plan.steps; ++k) p.row(k) = plan.position[static_cast<std::size_t>(k)];
  return p;
}

// Every name of `names` (option `option`) must name a usable dig cycle: the demo's
// "<file>:<id>" or its bare id.
Status CheckCycleNames(const std::vector<std::string>& names, const char* option,
                       const std::vector<Demo>& demos, const std::vector<SkippedCycle>& skipped) {
  for (const std::string& name : names) {
    if (std::any_of(demos.begin(), demos.end(),
                    [&name](const Demo& d) { return NamesCycle(name, d.name); })) {
      continue;
    }
    for (const SkippedCycle& c : skipped) {
      if (NamesCycle(name, c.name)) {
        return Invalid(
            Format("%s: \"%s\" is a skipped cycle (%s)", option, name.c_str(), c.reason.c_str()));
      }
    }
    return Invalid(
        Format("%s: no dig cycle \"%s\" in the logs (a cycle is named \"<file>:<id>\" "
               "or \"<id>\")",
               option, name.c_str()));
  }
  return Status::Ok();
}

// Errors name the option: a name that matches no usable dig cycle, or a validation cycle that
// is held out.
Status AssignRoles(const TrainOptions& o, const std::vector<SkippedCycle>& skipped,
                   std::vector<Demo>* demos) {
  XCV_RETURN_IF_ERROR(CheckCycleNames(o.held_out, "--holdout", *demos, skipped));
  XCV_RETURN_IF_ERROR(CheckCycleNames(o.validation, "--validation", *demos, skipped));
  std::map<std::string, std::vector<Demo*>> by_terrain;
  for (Demo& d : *demos) by_terrain[d.terrain].push_back(&d);
  for (Demo& d : *demos) d.role = DemoRole::kTrain;
  if (!o.held_out.empty()) {
    for (Demo& d : *demos) {
      if (Listed(o.held_out, d)) d.role = DemoRole::kHeldOut;
    }
  } else if (o.default_holdout) {
    // Per terrain the cycle of median trench depth: held-out cycles test interpolation inside
    // the trained range (outside it the model extrapolates and says so).
    for (auto& [terrain, list] : by_terrain) {
      if (list.size() < 3) continue;
      std::vector<Demo*> by_depth = list;
      std::stable_sort(by_depth.begin(), by_depth.end(),
                       [](const Demo* a, const Demo* b) { return a->task.depth < b->task.depth; });
      by_depth[(by_depth.size() - 1) / 2]->role = DemoRole::kHeldOut;
    }
  }
  if (!o.validation.empty()) {
    for (Demo& d : *demos) {
      if (!Listed(o.validation, d)) continue;
      if (d.role == DemoRole::kHeldOut) {
        return Invalid("--validation: " + d.name + " is held out (" +
                       (o.held_out.empty() ? std::string("by default: per terrain the cycle of "
                                                         "median depth; see --no-holdout")
                                           : std::string("--holdout")) +
                       ")");
      }
      d.role = DemoRole::kValidation;
    }
    return Status::Ok();
  }
  for (auto& [terrain, list] : by_terrain) {
    std::vector<Demo*> train;
    for (Demo* d : list) {
      if (d->role == DemoRole::kTrain) train.push_back(d);
    }
    if (train.size() >= 3) train.back()->role = DemoRole::kValidation;
  }
  return Status::Ok();
}

}  // namespace

const char* DemoRoleName(DemoRole role) noexcept {
  switch (role) {
    case DemoRole::kTrain:
      return "train";
    case DemoRole::kValidation:
      return "validation";
    case DemoRole::kHeldOut:
      return "held_out";
  }
  return "unknown";
}

bool TrainOptions::IsValid(std::string* why) const {
  auto fail = [why](const std::string& m) {
    if (why != nullptr) *why = m;
    return false;
  };
  if (!(sample_rate > 0.0 && sample_rate <= kMaxResampleRate)) {
    return fail(Format("sample_rate: must be in (0, %g] Hz", kMaxResampleRate));
  }
  if (!(cutoff >= kMinFilterCutoff && cutoff < 0.5 * sample_rate)) {
    return fail(Format("cutoff: must be in [%g, sample_rate / 2) Hz", kMinFilterCutoff));
  }
  if (!(max_gap > 0.0 && std::isfinite(max_gap))) return fail("max_gap: must be > 0");
  // As shadow mode's: 1e300 m trained (the dig "started" at the first sample).
  if (!(std::abs(entry_height) <= 1.0)) return fail("entry_height: must be in [-1, 1] m");
  if (!(swing_threshold > 0.0 && std::isfinite(swing_threshold))) {
    return fail("swing_threshold: must be > 0");
  }
  if (!(min_dig_duration > 0.0 && max_dig_duration > min_dig_duration &&
        std::isfinite(max_dig_duration))) {
    return fail("min_dig_duration / max_dig_duration: need 0 < min < max");
  }
  if (!(min_dig_path >= 0.0 && std::isfinite(min_dig_path))) {
    return fail("min_dig_path: must be finite and >= 0 [m]");
  }
  std::string sub;
  if (!task.IsValid(&sub)) return fail("task: " + sub);
  if (!dmp.IsValid(&sub)) return fail(sub);  // "dmp.tau: ..."
  if (dmp.NominalSteps() < 10 || dmp.NominalSteps() > kMaxPlanSteps) {
    return fail("dmp.tau: must give 10 to " + std::to_string(kMaxPlanSteps) +
                " steps of dmp.dt (the planner's plan length)");
  }
  // A box of 1e300 m "diverged at epoch 1", which blamed the learning rate.
  if (!(goal_margin >= 0.0 && goal_margin <= 10.0))
    return fail("goal_margin: must be in [0, 10] m");
  if (!(rest_start_time >= 0.0 && rest_start_time < 0.5 * dmp.tau)) {
    return fail("rest_start_time: must be in [0, tau / 2)");
  }
  if (!(start_ridge >= 0.0 && std::isfinite(start_ridge))) return fail("start_ridge: must be >= 0");
  if (bucket_knots != 0 && (bucket_knots < 2 || bucket_knots > kMaxBucketKnots)) {
    return fail("bucket_knots: must be 0 or in [2, 64]");
  }
  if (!std::isfinite(min_cut_area)) return fail("min_cut_area: must be finite");
  if (min_cut_area >= 0.0 && !MinCutAreaError(min_cut_area).empty()) {
    return fail(MinCutAreaError(min_cut_area) + " (or < 0: the experts')");
  }
  TrainerOptions t = trainer;
  t.validation_groups.clear();
  if (!t.IsValid(&sub)) return fail("trainer." + sub);
  return true;
}

Status SmoothAngles(const LogCycle& c, const TrainOptions& o, std::vector<double>* grid_time,
                    Eigen::MatrixX3d* theta) {
  const std::size_t n = c.size();
  if (n < 3) return Invalid(Format("%zu samples, need at least 3", n));
  for (std::size_t i = 0; i + 1 < n; ++i) {
    const double gap = c.time[i + 1] - c.time[i];
    if (gap > o.max_gap) {
      return Invalid(Format("time: gap of %.3f s after t = %.3f s exceeds max_gap %.3f s", gap,
                            c.time[i], o.max_gap));
    }
  }
  std::vector<double> grid;
  XCV_RETURN_IF_ERROR(UniformGrid(c.time.front(), c.time.back(), o.sample_rate, &grid));
  const auto mi = static_cast<Eigen::Index>(grid.size());
  const auto ni = static_cast<Eigen::Index>(n);
  Eigen::MatrixX3d out(mi, 3);
  const Biquad lp = ButterworthLowPass(o.cutoff, o.sample_rate);
  const int pad = static_cast<int>(3.0 * o.sample_rate / o.cutoff);
  for (int j = 0; j < 3; ++j) {
    Eigen::VectorXd raw(ni);
    double offset = 0.0;
    raw(0) = c.joint_angle(0, j);
    for (Eigen::Index i = 1; i < ni; ++i) {
      const double d = c.joint_angle(i, j) - c.joint_angle(i - 1, j);
      offset -= 2.0 * kPi * std::round(d / (2.0 * kPi));
      raw(i) = c.joint_angle(i, j) + offset;
    }
    Eigen::VectorXd col(mi);
    InterpolateLinear(c.time, raw, grid, col);
    FiltFilt(lp, pad, col);
    out.col(j) = col;
  }
  *grid_time = std::move(grid);
  *theta = std::move(out);
  return Status::Ok();
}

PathMatrix WarpToGoal(const PathMatrix& path, int keep_until, const Vec2& goal) {
  const Eigen::Index n = path.rows() - 1;
  PathMatrix out = path;
  const Eigen::RowVector2d shift = goal.transpose() - path.row(n);
  const double k0 = std::clamp(static_cast<double>(keep_until), 0.0, static_cast<double>(n - 1));
  for (Eigen::Index k = 0; k <= n; ++k) {
    const double u = (static_cast<double>(k) - k0) / (static_cast<double>(n) - k0);
    out.row(k) += Smoothstep5(u) * shift;
  }
  return out;
}

PathMatrix StartAtRest(const PathMatrix& path, double dt, double blend_time) {
  PathMatrix out = path;
  if (!(blend_time > 0.0) || path.rows() < 2) return out;
  const Eigen::RowVector2d v0 = (path.row(1) - path.row(0)) / dt;
  for (Eigen::Index k = 0; k < path.rows(); ++k) {
    const double t = static_cast<double>(k) * dt;
    if (t >= blend_time) break;
    const double w = 1.0 - t / blend_time;
    out.row(k) -= v0 * (t * w * w * w);
  }
  return out;
}

Status AppendShapingTargets(const PathMatrix& path, const Vec2& goal, const DmpParams& p,
                            const TaskParams& task, int group, MlpTrainingData* data) {
  const int steps = p.NominalSteps();
  if (path.rows() != steps + 1) {
    return Invalid(Format("path has %td rows, the DMP needs %d", path.rows(), steps + 1));
  }
  const Vec2 y0 = path.row(0).transpose();
  const Vec2 delta = goal - y0;
  const double scale = delta.norm();
  if (!(scale > 1e-6)) return Invalid("start on the goal: the DMP frame is undefined");
  Mat2 frame;
  frame.col(0) = delta / scale;
  frame.col(1) = Vec2(-frame(1, 0), frame(0, 0));
  PathMatrix local(steps + 1, 2);
  for (int k = 0; k <= steps; ++k) {
    local.row(k) = (frame.transpose() * (path.row(k).transpose() - y0)).transpose();
  }
  const PathMatrix v = Derivative(local, p.dt);
  const PathMatrix a = Derivative(v, p.dt);
  const Vec2 goal_local(scale, 0.0);
  const Eigen::Index r0 = data->inputs.rows();
  const Eigen::Index rows = r0 + steps + 1;
  data->inputs.conservativeResize(rows, 3);
  data->targets.conservativeResize(rows, 2);
  data->weights.conservativeResize(rows);
  for (int k = 0; k <= steps; ++k) {
    const double t = k * p.dt;
    const double s = std::exp(-p.alpha_s * t / p.tau);
    const Vec2 y = local.row(k).transpose();
    const Vec2 f = p.tau * p.tau * a.row(k).transpose() -
                   p.alpha_y * (p.beta_y * (goal_local - y) - p.tau * v.row(k).transpose());
    const Eigen::Index r = r0 + k;
    data->inputs.row(r) << s, task.slope, task.depth;
    data->targets.row(r) = (f / (scale * s)).transpose();
    data->weights(r) = (scale * s) * (scale * s);
    data->groups.push_back(group);
  }
  return Status::Ok();
}

Status TrainTrajectoryModel(const std::vector<std::string>& inputs, const MachineConfig& machine,
                            const TrainOptions& options, const TrainCallbacks& callbacks,
                            TrainOutcome* result) {
  namespace fs = std::filesystem;
  const double t_start = Seconds();
  auto say = [&callbacks](const std::string& m) {
    if (callbacks.message) callbacks.message(m);
  };
  std::string why;
  if (!options.IsValid(&why)) return Invalid("options: " + why);
  TrainOutcome out;
  out.dig_task = options.task;
  XCV_RETURN_IF_ERROR(ExpandLogInputs(inputs, &out.files));

  const Kinematics kin(machine);
  DigTaskExtractor extractor;
  XCV_RETURN_IF_ERROR(extractor.Init(options.task, 40000).WithContext("task"));
  std::string listing;
  DistinctLogs distinct;
  for (const std::string& path : out.files) {
    LogFileImage file;
    XCV_RETURN_IF_ERROR(InspectLogFile(path, machine, &file));
    XCV_RETURN_IF_ERROR(distinct.Add(file));
    const std::string file_name = fs::path(path).filename().string();
    listing += file.sha256 + "  " + file_name + "\n";
    out.file_sha256.push_back(file.sha256);
    LogFile log;
    XCV_RETURN_IF_ERROR(ReadLog(file, machine, &log));
    int used = 0, digs = 0;
    for (const LogCycle& c : log.cycles) {
      if (c.kind != "dig") continue;
      ++digs;
      Demo d;
      d.name = file_name + ":" + c.id;
      d.cycle_id = c.id;
      d.log_sha256 = file.sha256;
      d.terrain = c.terrain;
      d.operator_name = c.operator_name;
      d.round = c.round;
      const std::string reason = PrepareDemo(kin, c, options, &extractor, &d);
      if (!reason.empty()) {
        out.skipped.push_back({d.name, reason});
        say("skip " + d.name + ": " + reason);
        continue;
      }
      ++used;
      out.demos.push_back(std::move(d));
    }
    say(Format("read %s: %d dig cycles, %d used", path.c_str(), digs, used));
    if (!file.machine_config_recorded) say(path + ": " + kMachineNameOnlyNote);
  }
  out.data_digest = Sha256Hex(listing);
  out.load_seconds = Seconds() - t_start;
  const double t_prepare = Seconds();

  XCV_RETURN_IF_ERROR(AssignRoles(options, out.skipped, &out.demos));
  std::vector<const Demo*> fit;  // train + validation
  for (const Demo& d : out.demos) {
    if (d.role != DemoRole::kHeldOut) fit.push_back(&d);
  }
  if (fit.size() < 2) {
    std::string detail =
        Format("%zu usable dig cycles, %zu skipped", out.demos.size(), out.skipped.size());
    // Held-out cycles (--holdout, or the one per terrain chosen by default) are not fitted.
    const std::size_t held = out.demos.size() - fit.size();
    if (held > 0) detail += Format(", %zu of them held out (--holdout)", held);
    for (const SkippedCycle& s : out.skipped) detail += "; " + s.name + ": " + s.reason;
    return Status::Error(StatusCode::kNotFound, "fewer than 2 demos to train on (" + detail + ")");
  }

  // Common goal.
  out.goal_bounds = options.goal_bounds;
  if (!out.goal_bounds.IsValid(nullptr)) {
    const double inf = std::numeric_limits<double>::infinity();
    CommonGoalBounds b{inf, -inf, inf, -inf};
    for (const Demo* d : fit) {
      const Eigen::Index n = d->tip.rows() - 1;
      b.x_lo = std::min(b.x_lo, d->tip(n, 0));
      b.x_hi = std::max(b.x_hi, d->tip(n, 0));
      b.y_lo = std::min(b.y_lo, d->tip(n, 1));
      b.y_hi = std::max(b.y_hi, d->tip(n, 1));
    }
    const double m = std::max(options.goal_margin, 0.01);
    out.goal_bounds = CommonGoalBounds{b.x_lo - m, b.x_hi + m, b.y_lo - m, b.y_hi + m};
  }
  std::vector<Vec2> starts;
  for (const Demo* d : fit) starts.push_back(d->tip.row(0).transpose());
  XCV_RETURN_IF_ERROR(
      SolveCommonGoal(starts, out.goal_bounds, &out.goal).WithContext("common goal (eq. 9)"));
  say(Format("common goal (%.3f, %.3f) m, radius %.3f m, objective %.4f m", out.goal.goal.x(),
             out.goal.goal.y(), out.goal.radius, out.goal.objective));
  // Every dig ends at the goal: the front must reach it (a --goal-box of 40-60 m trained a model
  // whose plans ended out of reach; the model loader refuses such a model too).
  if (!kin.ReachesAtSomeBucketAngle(out.goal.goal)) {
    return Invalid(
        Format("common goal (%.3f, %.3f) m: the front reaches it at no bucket angle "
               "within its joint limits (goal box x [%g, %g], y [%g, %g] m)",
               out.goal.goal.x(), out.goal.goal.y(), out.goal_bounds.x_lo, out.goal_bounds.x_hi,
               out.goal_bounds.y_lo, out.goal_bounds.y_hi));
  }

  // Warping and shaping targets for every demo (held-out ones too, for inspection).
  for (std::size_t i = 0; i < out.demos.size(); ++i) {
    Demo& d = out.demos[i];
    d.warped = StartAtRest(WarpToGoal(d.tip, d.exit_step, out.goal.goal), options.dmp.dt,
                           options.rest_start_time);
    d.goal_offset = (out.goal.goal - d.tip.row(d.tip.rows() - 1).transpose()).norm();
    XCV_RETURN_IF_ERROR(AppendShapingTargets(d.warped, out.goal.goal, options.dmp, d.task,
                                             static_cast<int>(i), &out.data)
                            .WithContext(d.name));
  }
  out.prepare_seconds = Seconds() - t_prepare;

  // Network: train on the train demos, validate on the validation demos; held-out rows removed.
  const double t_train = Seconds();
  MlpTrainingData data;
  std::vector<Eigen::Index> keep;
  for (Eigen::Index r = 0; r < out.data.inputs.rows(); ++r) {
    if (out.demos[static_cast<std::size_t>(out.data.groups[static_cast<std::size_t>(r)])].role !=
        DemoRole::kHeldOut) {
      keep.push_back(r);
    }
  }
  const auto kept = static_cast<Eigen::Index>(keep.size());
  data.inputs.resize(kept, 3);
  data.targets.resize(kept, 2);
  data.weights.resize(kept);
  for (Eigen::Index i = 0; i < kept; ++i) {
    const Eigen::Index r = keep[static_cast<std::size_t>(i)];
    data.inputs.row(i) = out.data.inputs.row(r);
    data.targets.row(i) = out.data.targets.row(r);
    data.weights(i) = out.data.weights(r);
    data.groups.push_back(out.data.groups[static_cast<std::size_t>(r)]);
  }
  TrainerOptions topt = options.trainer;
  topt.validation_groups.clear();
  for (std::size_t i = 0; i < out.demos.size(); ++i) {
    if (out.demos[i].role == DemoRole::kValidation)
      topt.validation_groups.push_back(static_cast<int>(i));
  }
  topt.progress = callbacks.epoch;
  XCV_RETURN_IF_ERROR(TrainMlp(data, topt, &out.network).WithContext("network"));
  out.train_seconds = Seconds() - t_train;

  // The model.
  const double t_eval = Seconds();
  TrajectoryModel& tm = out.trajectory;
  tm.dmp = options.dmp;
  tm.goal = out.goal.goal;
  tm.goal_radius = out.goal.radius;
  tm.mlp = out.network.mlp;
  tm.start_model = FitStartModel(fit, options.start_ridge);
  tm.bucket_schedule = FitBucketSchedule(fit, options.bucket_knots, options.start_ridge);
  TaskRange& range = tm.task_range;
  range.slope_min = range.depth_min = std::numeric_limits<double>::infinity();
  range.slope_max = range.depth_max = -std::numeric_limits<double>::infinity();
  for (const Demo* d : fit) {
    range.slope_min = std::min(range.slope_min, d->task.slope);
    range.slope_max = std::max(range.slope_max, d->task.slope);
    range.depth_min = std::min(range.depth_min, d->task.depth);
    range.depth_max = std::max(range.depth_max, d->task.depth);
  }

  // Evaluation.
  auto plan = std::make_unique<NominalPlan>();
  auto ground = std::make_unique<TerrainProfile>();  // each demo's scan, as the planner sees it
  const TerrainFeatureParams& roi = options.task.extractor;  // the ground's ROI bounds
  for (Demo& d : out.demos) {
    const bool scanned = PlannerGroundProfile(
        d.profile_x.data(), d.profile_y.data(), static_cast<int>(d.profile_x.size()),
        d.scan.ground.surface, roi.x_min, roi.x_max, ground.get());
    const Eigen::Index rows = d.tip.rows();
    const DmpStatus st = tm.Rollout(d.task, d.tip.row(0).transpose(), plan.get());
    if (st != DmpStatus::kOk || plan->steps + 1 != rows) {
      return Status::Error(StatusCode::kInvalidArgument,
                           d.name + ": rollout failed (" + DmpStatusName(st) + ")");
    }
    d.reproduced = PlanPositions(*plan);
    d.rms_tip_error = RmsDistance(d.reproduced, d.tip, rows, &d.max_tip_error);
    d.rms_in_soil_error = RmsDistance(d.reproduced, d.tip, d.exit_step + 1, nullptr);
    d.rms_warped_error = RmsDistance(d.reproduced, d.warped, rows, nullptr);
    const Vec2 p0 = tm.start_model.Predict(d.task);
    d.start_error = (p0 - d.tip.row(0).transpose()).norm();
    if (tm.Rollout(d.task, p0, plan.get()) == DmpStatus::kOk) {
      d.planned = PlanPositions(*plan);
      d.rms_planned_error = RmsDistance(d.planned, d.tip, rows, nullptr);
      d.planned_cut_area = scanned ? CutOf(*ground, d.planned) : 0.0;
    }
    d.cut_area = scanned ? CutOf(*ground, d.tip) : 0.0;
    d.outside_range = !range.Contains(d.task);
    if (!tm.bucket_schedule.empty()) {
      double sum = 0.0;
      for (Eigen::Index k = 0; k < rows; ++k) {
        const double e = tm.bucket_schedule.Predict(
                             static_cast<double>(k) / static_cast<double>(rows - 1), d.task) -
                         d.bucket(k);
        sum += e * e;
      }
      d.rms_bucket_error = std::sqrt(sum / static_cast<double>(rows));
    }
  }
  // planner.min_cut_area: the experts' median cut (the fitted demos').
  std::vector<double> cuts;
  for (const Demo* d : fit) cuts.push_back(d->cut_area);
  const auto [cut_min, cut_max] = std::minmax_element(cuts.begin(), cuts.end());
  const double cut_lo = *cut_min, cut_hi = *cut_max;
  out.expert_cut_area = Median(&cuts);
  out.min_cut_area = options.min_cut_area < 0.0 ? out.expert_cut_area : options.min_cut_area;
  if (const std::string bad = MinCutAreaError(out.min_cut_area); !bad.empty()) {
    return Status::Error(StatusCode::kInvalidArgument,
                         Format("the experts' median cut is %.3g m^2 (%s): check the scans' "
                                "profiles, or set min_cut_area",
                                out.min_cut_area, bad.c_str()));
  }
  say(Format("experts' cut of their scans: median %.3f m^2 (%.3f to %.3f); planner.min_cut_area "
             "%.3f m^2",
             out.expert_cut_area, cut_lo, cut_hi, out.min_cut_area));
  out.train = Summarise(out.demos, DemoRole::kTrain);
  out.validation = Summarise(out.demos, DemoRole::kValidation);
  out.held_out = Summarise(out.demos, DemoRole::kHeldOut);
  out.evaluate_seconds = Seconds() - t_eval;
  out.total_seconds = Seconds() - t_start;
  *result = std::move(out);
  return Status::Ok();
}

Status FitForceThreshold(const std::vector<ForceTrace>& traces, const std::string& source,
                         double plateau_fraction, TrainOutcome* o) {
  namespace fs = std::filesystem;
  // By the log's content and the cycle (two logs of one name in two directories are two logs),
  // else by "<file name>:<cycle id>" (traces or demos without a hash).
  std::map<std::string, const ForceTrace*> by_name, by_content;
  for (const ForceTrace& t : traces) {
    by_name[fs::path(t.log).filename().string() + ":" + t.cycle_id] = &t;
    if (!t.log_sha256.empty()) by_content[t.log_sha256 + ":" + t.cycle_id] = &t;
  }
  std::vector<const Demo*> fit;
  std::string missing, without_force;  // train and validation demos without a trace / a plateau
  const auto add = [](std::string* list, const std::string& name) {
    *list += (list->empty() ? "" : ", ") + name;
  };
  for (Demo& d : o->demos) {
    d.has_force = false;
    const bool fitted = d.role != DemoRole::kHeldOut;
    const auto same =
        d.log_sha256.empty() ? by_content.end() : by_content.find(d.log_sha256 + ":" + d.cycle_id);
    const auto named = by_name.find(d.name);
    if (same == by_content.end() && named == by_name.end()) {
      if (fitted) add(&missing, d.name);
      continue;
    }
    const ForceTrace& t = same != by_content.end() ? *same->second : *named->second;
    if (!d.log_sha256.empty() && t.log_sha256 != d.log_sha256) {
      return Status::Error(StatusCode::kInvalidArgument,
                           source + ": cycle " + d.name + ": log_sha256 " +
                               t.log_sha256.substr(0, 12) + "... is not the log's (" +
                               d.log_sha256.substr(0, 12) +
                               "...): traced from another version of it; replay it again");
    }
    std::vector<double> f;
    for (std::size_t i = 0; i < t.size(); ++i) {
      if (t.time[i] >= d.t_entry && t.time[i] <= d.t_swing && std::isfinite(t.f_xcv[i])) {
        f.push_back(t.f_xcv[i] * kForceScale);
      }
    }
    d.force_peak = f.empty() ? 0.0 : *std::max_element(f.begin(), f.end());
    // Fewer than 10 samples in the dig, or no force at all (a peak of 0 or less).
    if (f.size() < 10 || !(d.force_peak > 0.0)) {
      if (fitted) add(&without_force, d.name);
      continue;
    }
    std::vector<double> top;
    for (double v : f) {
      if (v >= plateau_fraction * d.force_peak) top.push_back(v);
    }
    std::nth_element(top.begin(), top.begin() + static_cast<std::ptrdiff_t>(top.size() / 2),
                     top.end());
    d.force_plateau = top[top.size() / 2];
    d.has_force = true;
    if (fitted) fit.push_back(&d);
  }
  if (fit.empty()) {
    std::string demos, have;
    for (const Demo& d : o->demos) demos += (demos.empty() ? "" : ", ") + d.name;
    for (const auto& [name, t] : by_name) have += (have.empty() ? "" : ", ") + name;
    return Status::Error(
        StatusCode::kNotFound,
        source + ": no force trace of a fitted demo (demos: " + demos + "; traces: " + have + ")");
  }
  if (!missing.empty()) {  // fitted on the others without a word before
    return Status::Error(StatusCode::kNotFound,
                         source + ": no force trace of the train / validation demos " + missing +
                             " (traces of other logs: replay these logs)");
  }
  if (!without_force.empty()) {
    return Status::Error(StatusCode::kInvalidArgument,
                         source + ": no force plateau in the dig of the train / validation demos " +
                             without_force +
                             " (fewer than 10 trace samples between entry and swing, or no "
                             "force)");
  }
  ForceThresholdModel& th = o->trajectory.force_threshold;
  double lowest = fit.front()->force_plateau;
  Eigen::Matrix3d ata = Eigen::Matrix3d::Zero();
  Eigen::Vector3d atb = Eigen::Vector3d::Zero();
  double mean = 0.0;
  for (const Demo* d : fit) {
    const Vec3 a(1.0, d->task.slope, d->task.depth);
    ata += a * a.transpose();
    atb += a * d->force_plateau;
    mean += d->force_plateau / static_cast<double>(fit.size());
    lowest = std::min(lowest, d->force_plateau);
  }
  if (fit.size() >= 4) {
    ata(1, 1) += 1e-6;
    ata(2, 2) += 1e-6;
    th.coefficients = ata.ldlt().solve(atb).transpose();
  } else {
    th.coefficients << mean, 0.0, 0.0;
  }
  th.min = 0.5 * lowest;
  double sum = 0.0;
  for (const Demo* d : fit) {
    const double e = d->force_plateau - th.Predict(d->task);
    sum += e * e;
  }
  o->force_threshold_rms = std::sqrt(sum / static_cast<double>(fit.size()));
  o->force_threshold_source = "force traces " + source;
  return Status::Ok();
}

Status ModelFromOutcome(const TrainOutcome& outcome, const MachineConfig& machine,
                        const std::string& description, Model* model, const std::string& created) {
  Model m;
  m.machine = machine;
  m.trajectory = outcome.trajectory;
  m.dig_task = outcome.dig_task;
  m.planner.min_cut_area = outcome.min_cut_area;
  m.provenance.tool = "xcv-train";
#ifdef XCV_VERSION
  m.provenance.tool_version = XCV_VERSION;
#endif
  m.provenance.created = created.empty() ? UtcNow() : created;
  m.provenance.description = description;
  m.provenance.training_data_digest = outcome.data_digest;
  // Not identified here: the mass priors; xcv-export puts in what xcv-identify found.
  SetPriorDynamics(machine, &m);
  if (outcome.observer) m.observer = *outcome.observer;
  XCV_RETURN_IF_ERROR(ComputeTestVectors(&m));
  *model = std::move(m);
  return Status::Ok();
}

namespace {

Json RoleJson(const RoleErrors& e) {
  return Json{{"cycles", e.cycles},
              {"mean_rms_tip_error_m", e.mean_rms_tip_error},
              {"max_rms_tip_error_m", e.max_rms_tip_error},
              {"mean_start_error_m", e.mean_start_error},
              {"max_start_error_m", e.max_start_error},
              {"mean_rms_planned_error_m", e.mean_rms_planned_error},
              {"mean_rms_bucket_error_rad", e.mean_rms_bucket_error}};
}

}  // namespace

Json TrainReportToJson(const TrainOutcome& o, const TrainOptions& options) {
  Json files = Json::array();
  for (std::size_t i = 0; i < o.files.size(); ++i) {
    files.push_back({{"path", o.files[i]}, {"sha256", o.file_sha256[i]}});
  }
  Json skipped = Json::array();
  for (const SkippedCycle& s : o.skipped)
    skipped.push_back({{"cycle", s.name}, {"reason", s.reason}});
  Json demos = Json::array();
  for (const Demo& d : o.demos) {
    demos.push_back({{"cycle", d.name},
                     {"terrain", d.terrain},
                     {"operator", d.operator_name},
                     {"round", d.round},
                     {"role", DemoRoleName(d.role)},
                     {"slope_deg", d.task.slope * 180.0 / kPi},
                     {"depth_m", d.task.depth},
                     {"ground_rms_residual_m", d.scan.ground.rms_residual},
                     {"trench_deepest_x_m", d.scan.trench_x},
                     {"t_entry_s", d.t_entry},
                     {"t_swing_s", d.t_swing},
                     {"dig_duration_s", d.t_swing - d.t_entry},
                     {"exit_step", d.exit_step},
                     {"start", {d.tip(0, 0), d.tip(0, 1)}},
                     {"goal_offset_m", d.goal_offset},
                     {"cut_area_m2", d.cut_area},
                     {"planned_cut_area_m2", d.planned_cut_area},
                     {"rms_tip_error_m", d.rms_tip_error},
                     {"max_tip_error_m", d.max_tip_error},
                     {"rms_in_soil_error_m", d.rms_in_soil_error},
                     {"rms_warped_error_m", d.rms_warped_error},
                     {"start_error_m", d.start_error},
                     {"rms_planned_error_m", d.rms_planned_error},
                     {"rms_bucket_error_rad", d.rms_bucket_error},
                     {"outside_task_range", d.outside_range},
                     {"force_peak_N", d.has_force ? Json(d.force_peak) : Json(nullptr)},
                     {"force_plateau_N", d.has_force ? Json(d.force_plateau) : Json(nullptr)}});
  }
  const TrainResult& n = o.network;
  const TrajectoryModel& tm = o.trajectory;
  return Json{
      {"format", kReportFormat},
      {"version", kReportVersion},
      {"inputs", files},
      {"training_data_digest", o.data_digest},
      {"skipped", skipped},
      {"demos", demos},
      {"goal",
       {{"position", {o.goal.goal.x(), o.goal.goal.y()}},
        {"radius_m", o.goal.radius},
        {"objective_m", o.goal.objective},
        {"evaluations", o.goal.evaluations},
        {"algorithm", o.goal.algorithm},
        {"bounds",
         {o.goal_bounds.x_lo, o.goal_bounds.x_hi, o.goal_bounds.y_lo, o.goal_bounds.y_hi}}}},
      {"task_range",
       {{"slope_deg",
         {tm.task_range.slope_min * 180.0 / kPi, tm.task_range.slope_max * 180.0 / kPi}},
        {"depth_m", {tm.task_range.depth_min, tm.task_range.depth_max}}}},
      {"cut_area",
       {{"expert_median_m2", o.expert_cut_area}, {"min_cut_area_m2", o.min_cut_area}}},
      {"force_threshold",
       {{"source", o.force_threshold_source},
        {"coefficients",
         {tm.force_threshold.coefficients(0), tm.force_threshold.coefficients(1),
          tm.force_threshold.coefficients(2)}},
        {"min_N", tm.force_threshold.min},
        {"plateau_rms_N", o.force_threshold_rms},
        {"observer",
         o.observer
             ? Json{{"discretisation", ObserverDiscretisationName(o.observer->discretisation)},
                    {"gain", {o.observer->gain(0), o.observer->gain(1), o.observer->gain(2)}}}
             : Json()}}},
      {"network",
       {{"kernel", TrainerKernelName(n.kernel)},
        {"epochs", n.epochs},
        {"best_epoch", n.best_epoch},
        {"stopped_early", n.stopped_early},
        {"train_samples", n.train_samples},
        {"validation_samples", n.validation_samples},
        {"initial_train_loss", n.initial_train_loss},
        {"best_train_loss", n.best_train_loss},
        {"best_validation_loss",
         std::isnan(n.best_validation_loss) ? Json(nullptr) : Json(n.best_validation_loss)},
        {"mean_epoch_seconds", n.mean_epoch_seconds},
        {"seed", options.trainer.seed},
        {"batch_size", options.trainer.batch_size},
        {"learning_rate", options.trainer.adam.learning_rate},
        {"weight_average_decay", options.trainer.weight_average_decay}}},
      {"errors",
       {{"train", RoleJson(o.train)},
        {"validation", RoleJson(o.validation)},
        {"held_out", RoleJson(o.held_out)}}},
      {"timings_s",
       {{"load", o.load_seconds},
        {"prepare", o.prepare_seconds},
        {"train", o.train_seconds},
        {"evaluate", o.evaluate_seconds},
        {"total", o.total_seconds}}}};
}

Status TrainingSetImage(const std::string& path, const TrainOutcome& o, std::string* image) {
  H5Tree tree;
  tree.SetAttribute("", "format", kTrainingSetFormat);
  tree.SetAttribute("", "version", static_cast<long long>(kTrainingSetVersion));
  tree.SetAttribute("", "training_data_digest", o.data_digest);
  tree.SetAttribute("", "columns_inputs", "s, slope [rad], depth [m]");
  tree.SetAttribute("", "columns_targets", "h along the DMP frame axes 1 (start->goal), 2");
  tree.AddMatrix("samples/inputs", o.data.inputs);
  tree.AddMatrix("samples/targets", o.data.targets);
  tree.AddMatrix("samples/weights", o.data.weights);
  tree.AddIntVector("samples/groups",
                    std::vector<long long>(o.data.groups.begin(), o.data.groups.end()));
  tree.AddMatrix("goal", o.trajectory.goal.transpose());
  for (std::size_t i = 0; i < o.demos.size(); ++i) {
    const Demo& d = o.demos[i];
    const std::string g = Format("demos/%03zu", i);
    tree.SetAttribute(g, "cycle", d.name);
    tree.SetAttribute(g, "terrain", d.terrain);
    tree.SetAttribute(g, "round", static_cast<long long>(d.round));
    tree.SetAttribute(g, "role", DemoRoleName(d.role));
    tree.SetAttribute(g, "slope", d.task.slope);
    tree.SetAttribute(g, "depth", d.task.depth);
    tree.SetAttribute(g, "exit_step", static_cast<long long>(d.exit_step));
    tree.SetAttribute(g, "rms_tip_error", d.rms_tip_error);
    tree.AddMatrix(g + "/tip", d.tip);
    tree.AddMatrix(g + "/warped", d.warped);
    tree.AddMatrix(g + "/reproduced", d.reproduced);
    if (d.planned.rows() > 0) tree.AddMatrix(g + "/planned", d.planned);
    tree.AddVector(g + "/profile_x", d.profile_x);
    tree.AddVector(g + "/profile_y", d.profile_y);
  }
  // Plans for task parameters between and around the training ones (Fig. 6).
  const TrajectoryModel& tm = o.trajectory;
  const TaskRange& r = tm.task_range;
  auto plan = std::make_unique<NominalPlan>();
  int u = 0;
  for (int is = 0; is < 5; ++is) {
    for (int id = 0; id < 3; ++id) {
      const TaskParams t{r.slope_min + (r.slope_max - r.slope_min) * is / 4.0,
                         r.depth_min + (r.depth_max - r.depth_min) * id / 2.0};
      if (tm.Rollout(t, tm.start_model.Predict(t), plan.get()) != DmpStatus::kOk) continue;
      const std::string g = Format("unseen/%03d", u++);
      tree.SetAttribute(g, "slope", t.slope);
      tree.SetAttribute(g, "depth", t.depth);
      tree.AddMatrix(g + "/planned", PlanPositions(*plan));
    }
  }
  return tree.Image(path, image);
}

Status RunTrain(const TrainRequest& req, TrainOutcome* outcome) {
  auto say = [&req](const std::string& m) {
    if (req.callbacks.message) req.callbacks.message(m);
  };
  if (req.model_out.empty()) return Invalid("no model output path given");
  if (std::string why; !req.options.IsValid(&why)) return Invalid("options: " + why);
  std::vector<std::string> logs;
  XCV_RETURN_IF_ERROR(ExpandLogInputs(req.logs, &logs));
  std::vector<ToolFile> inputs = {{"--machine", req.machine_path}, {"--forces", req.force_traces}};
  for (const std::string& log : logs) inputs.push_back({"logs", log});
  for (const std::string& log : req.logs) inputs.push_back({"logs", log});  // directories
  XCV_RETURN_IF_ERROR(CheckOutputPaths(inputs, {{"-o", req.model_out},
                                                {"--report", req.report_out},
                                                {"--training-set", req.training_set_out}}));
  for (const std::string* out : {&req.model_out, &req.report_out, &req.training_set_out}) {
    if (!out->empty()) XCV_RETURN_IF_ERROR(PrepareOutputFile(*out));
  }
  MachineConfig machine;
  XCV_RETURN_IF_ERROR(LoadMachineConfig(req.machine_path, &machine));
  // The force traces are read before the training: a file that is not one fails now, not
  // after the network's epochs. Whether they match the demos is known only after.
  std::vector<ForceTrace> traces;
  ForceTraceProvenance prov;
  if (!req.force_traces.empty()) {
    XCV_RETURN_IF_ERROR(ReadForceTraces(req.force_traces, &traces, &prov));
  }
  TrainOutcome o;
  XCV_RETURN_IF_ERROR(TrainTrajectoryModel(req.logs, machine, req.options, req.callbacks, &o));
  if (!req.force_traces.empty()) {
    XCV_RETURN_IF_ERROR(FitForceThreshold(traces, req.force_traces, 0.7, &o));
    o.observer = prov.options.observer;
    say(Format("observer of the model: the force traces' (%s, gain %.3g %.3g %.3g 1/s)",
               ObserverDiscretisationName(o.observer->discretisation), o.observer->gain(0),
               o.observer->gain(1), o.observer->gain(2)));
    const Eigen::Matrix<double, 1, 3>& c = o.trajectory.force_threshold.coefficients;
    say(
        Format("force threshold from %s: F_th = %.4g N %+.4g N/rad slope %+.4g N/m depth "
               "(floor %.4g N), plateau residual RMS %.3g N",
               req.force_traces.c_str(), c(0), c(1), c(2), o.trajectory.force_threshold.min,
               o.force_threshold_rms));
  } else {
    o.force_threshold_source = "default (the paper's flat-ground 1.5e5 N; no --forces given)";
    say("force threshold: " + o.force_threshold_source);
  }
  const TrainResult& n = o.network;
  say(
      Format("network: %d epochs (best %d%s), loss %.4g -> train %.4g, validation %.4g, "
             "%.2f ms per epoch (%s)",
             n.epochs, n.best_epoch, n.stopped_early ? ", stopped early" : "", n.initial_train_loss,
             n.best_train_loss, n.best_validation_loss, 1e3 * n.mean_epoch_seconds,
             TrainerKernelName(n.kernel)));
  for (const Demo& d : o.demos) {
    say(
        Format("  %-28s %-10s slope %5.1f deg depth %5.2f m  dig %.2f s  tip RMS %.3f m  "
               "start %.3f m%s",
               d.name.c_str(), DemoRoleName(d.role), d.task.slope * 180.0 / kPi, d.task.depth,
               d.t_swing - d.t_entry, d.rms_tip_error, d.start_error,
               d.outside_range ? "  (outside the trained range)" : ""));
  }
  auto role = [&say](const char* name, const RoleErrors& e) {
    if (e.cycles == 0) return;
    say(
        Format("%s (%d cycles): tip RMS mean %.3f m (max %.3f), start mean %.3f m (max %.3f), "
               "planned from p0(T) %.3f m, bucket schedule RMS %.3f rad",
               name, e.cycles, e.mean_rms_tip_error, e.max_rms_tip_error, e.mean_start_error,
               e.max_start_error, e.mean_rms_planned_error, e.mean_rms_bucket_error));
  };
  role("train", o.train);
  role("validation", o.validation);
  role("held out", o.held_out);

  std::string description = req.description;
  if (description.empty()) {
    int fit = 0;
    for (const Demo& d : o.demos) fit += d.role != DemoRole::kHeldOut ? 1 : 0;
    description = Format("xcv-train on %zu log files: %d demos fitted, %zu held out, %zu skipped.",
                         o.files.size(), fit, o.demos.size() - static_cast<std::size_t>(fit),
                         o.skipped.size());
  }
  Model model;
  XCV_RETURN_IF_ERROR(ModelFromOutcome(o, machine, description, &model, req.created));
  std::string model_text = SerializeModel(model);
  Model check;
  XCV_RETURN_IF_ERROR(ParseModel(model_text, req.model_out, &check).WithContext("self-check"));
  std::vector<FileContent> files;
  if (!req.training_set_out.empty()) {
    std::string image;
    XCV_RETURN_IF_ERROR(TrainingSetImage(req.training_set_out, o, &image));
    files.emplace_back(req.training_set_out, std::move(image));
  }
  if (!req.report_out.empty()) {
    files.emplace_back(req.report_out, DumpJson(TrainReportToJson(o, req.options), 2) + "\n");
  }
  files.emplace_back(req.model_out, std::move(model_text));
  XCV_RETURN_IF_ERROR(WriteOutputFiles(files));
  for (const FileContent& f : files) say("wrote " + f.first);
  say(Format("training took %.2f s (load %.2f, prepare %.2f, network %.2f, evaluate %.2f)",
             o.total_seconds, o.load_seconds, o.prepare_seconds, o.train_seconds,
             o.evaluate_seconds));
  if (outcome != nullptr) *outcome = std::move(o);
  return Status::Ok();
}

}  // namespace xcv::offline
