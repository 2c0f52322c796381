// xcv-rollout: plan the nominal dig of a model for given task parameters, convert it to joint
// angles and cylinder lengths through inverse kinematics, print it and write a CSV to plot.
#include <cmath>
#include <cstdio>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include <CLI/CLI.hpp>

#include "xcv/joint_plan.h"
#include "xcv/model_file.h"
#include "xcv/offline/rollout_report.h"
#include "xcv/offline/tool_checks.h"
#include "xcv/types.h"

#include "command_line.h"

namespace {

constexpr double kDeg = xcv::kPi / 180.0;

int Fail(const std::string& msg) { return xcv::tools::RunError("xcv-rollout", msg); }

}  // namespace

int main(int argc, char** argv) {
  xcv::offline::RemoveTemporaryFilesOnSignal();
  CLI::App app{
      "xcv-rollout: plan a nominal dig with a trajectory model (DMP + shaping MLP) for terrain\n"
      "task parameters T = (slope, depth), from the model's start point p0(T) (or --start) to\n"
      "its common goal, then convert the bucket-tip path into joint angles and cylinder\n"
      "lengths by inverse kinematics. Prints the plan and writes a CSV for\n"
      "scripts/plot_rollout.py. Points the machine cannot reach within its joint limits are\n"
      "reported, never clamped; the exit code is then 3.\n"
      "The bucket angle follows the model's learnt bucket schedule (the experts' attitude,\n"
      "which the planner commands), or, for a model without one or when --phi-start or\n"
      "--phi-end is given, a smooth ramp from --phi-start to --phi-end. Neither is the\n"
      "terrain-aware rule of Sec. III-C, which needs the scan and is chosen on the machine."};
  app.set_version_flag("--version", std::string("xcv-rollout ") + XCV_VERSION);
  std::string model_path = "models/dx380lc.json", csv_path = "out/rollout.csv";
  double slope_deg = 20.0, depth = 1.0, phi_start_deg = -100.0, phi_end_deg = -200.0;
  std::vector<double> start;
  int every = 50;
  bool allow_extrapolation = false;
  app.add_option(
         "-m,--model", model_path,
         "model file (xcv-model v" + std::to_string(xcv::kModelVersion) + "; v2 files are read)")
      ->capture_default_str();
  app.add_option("--slope", slope_deg, "terrain slope angle [deg]")
      ->capture_default_str()
      ->check(xcv::tools::InRange(-89.0, 89.0));
  app.add_option("--depth", depth, "pit depth [m]")
      ->capture_default_str()
      ->check(xcv::tools::InRange(0.0, 10.0));
  // Bounds far outside any excavator's, so that absurd values are named here (--phi-start 1e300
  // wrote a CSV of NaNs over the previous one; --start 1e300 said only "rollout failed").
  app.add_option("--start", start, "start point x,y in frame O [m] (default: the model's p0(T))")
      ->expected(2)
      ->delimiter(',')
      ->check(xcv::tools::InRange(-1000.0, 1000.0));
  CLI::Option* phi_start_option =
      app.add_option("--phi-start", phi_start_deg,
                     "bucket angle at the start [deg], absolute (a ramp instead of the schedule)")
          ->capture_default_str()
          ->check(xcv::tools::InRange(-720.0, 720.0));
  CLI::Option* phi_end_option =
      app.add_option("--phi-end", phi_end_deg,
                     "bucket angle at the goal [deg], absolute (a ramp instead of the schedule)")
          ->capture_default_str()
          ->check(xcv::tools::InRange(-720.0, 720.0));
  app.add_option("--every", every, "print every N-th step")
      ->capture_default_str()
      ->check(xcv::tools::kPositive);
  app.add_option("-o,--csv", csv_path,
                 "CSV output, one row per 10 ms step, SI units: t [s], s [-], positions px, py, "
                 "p1..p3 and cylinder lengths [m], phi and joint angles [rad] (the table: deg)")
      ->capture_default_str()
      ->check(xcv::tools::kOutputPath);
  app.add_flag("--allow-extrapolation", allow_extrapolation,
               "plan even if T lies outside the model's trained task range");
  if (const int rc = xcv::tools::ParseCommandLine(app, argc, argv); rc >= 0) return rc;
  if (const xcv::Status st =
          xcv::offline::CheckOutputPaths({{"-m", model_path}}, {{"-o", csv_path}});
      !st.ok()) {
    return Fail(st.message());
  }
  if (const xcv::Status out = xcv::offline::PrepareOutputFile(csv_path); !out.ok()) {
    return Fail(out.ToString());
  }

  xcv::Model model;
  const xcv::Status st = xcv::ReadModel(model_path, &model);
  if (!st.ok()) return Fail(st.ToString());
  const xcv::TaskParams task{slope_deg * kDeg, depth};
  const xcv::TaskRange& range = model.trajectory.task_range;
  if (!range.Contains(task)) {
    char msg[256];
    std::snprintf(msg, sizeof(msg),
                  "T = (%.1f deg, %.2f m) is outside the trained range slope %.1f..%.1f deg, "
                  "depth %.2f..%.2f m",
                  slope_deg, depth, range.slope_min / kDeg, range.slope_max / kDeg, range.depth_min,
                  range.depth_max);
    if (!allow_extrapolation) return Fail(std::string(msg) + " (use --allow-extrapolation)");
    std::fprintf(stderr, "xcv-rollout: warning: %s\n", msg);
  }
  const xcv::Vec2 p0 =
      start.empty() ? model.trajectory.start_model.Predict(task) : xcv::Vec2(start[0], start[1]);

  auto plan = std::make_unique<xcv::NominalPlan>();
  const xcv::DmpStatus ds = model.trajectory.Rollout(task, p0, plan.get());
  if (ds != xcv::DmpStatus::kOk) {
    return Fail(std::string("rollout failed: ") + xcv::DmpStatusName(ds));
  }
  const xcv::Kinematics kin(model.machine);
  auto joints = std::make_unique<xcv::JointPlan>();
  const bool ramp = model.trajectory.bucket_schedule.empty() || phi_start_option->count() > 0 ||
                    phi_end_option->count() > 0;
  const xcv::IkStatus ik =
      ramp ? xcv::PlanJointAngles(
                 kin, *plan, xcv::BucketAngleSchedule{phi_start_deg * kDeg, phi_end_deg * kDeg},
                 joints.get())
           : xcv::PlanJointAngles(kin, *plan, model.trajectory.bucket_schedule, task, joints.get());

  std::printf(
      "xcv-rollout: %s, T = (%.1f deg, %.2f m), start (%.3f, %.3f) m -> goal (%.3f, "
      "%.3f) m, %d steps of %.0f ms\n",
      model_path.c_str(), slope_deg, depth, p0.x(), p0.y(), model.trajectory.goal.x(),
      model.trajectory.goal.y(), plan->steps, model.trajectory.dmp.dt * 1e3);
  if (ramp) {
    std::printf(
        "xcv-rollout: bucket angle: ramp %.1f -> %.1f deg%s\n", phi_start_deg, phi_end_deg,
        model.trajectory.bucket_schedule.empty() ? " (the model has no bucket schedule)" : "");
  } else {
    std::printf("xcv-rollout: bucket angle: the model's bucket schedule (%d knots)\n",
                model.trajectory.bucket_schedule.knots);
  }
  std::printf("%6s %6s %6s %8s %8s %8s %8s %8s %8s %7s %7s %7s  %s\n", "step", "t[s]", "s", "px[m]",
              "py[m]", "phi[deg]", "boom", "arm", "bucket", "Lboom", "Larm", "Lbuck", "ik");
  for (int k = 0; k <= plan->steps; ++k) {
    if (k % every != 0 && k != plan->steps) continue;
    const auto i = static_cast<std::size_t>(k);
    const xcv::Vec3& q = joints->pose[i];
    const xcv::Vec3& th = joints->theta[i];
    const xcv::Vec3& len = joints->cylinder_length[i];
    std::printf("%6d %6.2f %6.3f %8.3f %8.3f %8.1f %8.1f %8.1f %8.1f %7.3f %7.3f %7.3f  %s\n", k,
                k * model.trajectory.dmp.dt, plan->phase[i], q.x(), q.y(), q.z() / kDeg,
                th.x() / kDeg, th.y() / kDeg, th.z() / kDeg, len.x(), len.y(), len.z(),
                xcv::IkStatusName(joints->status[i]));
  }
  const xcv::Status cs =
      xcv::offline::WriteRolloutCsv(csv_path, kin, *plan, *joints, model.trajectory.dmp.dt);
  if (!cs.ok()) return Fail(cs.ToString());
  std::printf("xcv-rollout: wrote %s\n", csv_path.c_str());
  if (ik != xcv::IkStatus::kOk) {
    std::fprintf(stderr,
                 "xcv-rollout: %d of %d points not reachable within the joint limits "
                 "(first: step %d, %s)\n",
                 joints->failures, plan->steps + 1, joints->first_failure, xcv::IkStatusName(ik));
    return 3;
  }
  return 0;
}
