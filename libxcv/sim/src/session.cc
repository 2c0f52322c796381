#include "xcv/sim/session.h"

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include "xcv/sim/random.h"

namespace xcv::sim {
namespace {

// One recorded sample before imperfections.
struct Sample {
  double time = 0.0;
  Vec3 theta, theta_dot;
  std::array<double, 6> pressure{};
  double swing = 0.0;
  Vec2 soil_force = Vec2::Zero();
  Vec3 joint_torque = Vec3::Zero(), external_torque = Vec3::Zero();
  double soil_mass = 0.0;
};

Sample Record(const MachineSim& sim, double swing) {
  const SensorReadings& r = sim.readings();
  Sample s;
  s.time = r.time;
  s.theta = r.theta;
  s.theta_dot = r.theta_dot;
  s.pressure = r.pressure;
  s.swing = swing;
  // Truth over the same 10 ms the pressure readings average over.
  s.joint_torque = sim.mean_actuation_torque();
  s.soil_force = sim.mean_external_force();
  s.external_torque = sim.mean_external_torque();
  return s;
}

// Writes samples into `out`, dropping some and jittering time stamps (kept increasing).
void Fill(const std::vector<Sample>& samples, const LogImperfections& imp, double dt, bool truth,
          offline::LogCycle* out) {
  std::mt19937_64 rng(imp.seed * 0x9E3779B97F4A7C15ull + 17);
  std::vector<std::size_t> keep;
  for (std::size_t i = 0; i < samples.size(); ++i) {
    const bool edge = i == 0 || i + 1 == samples.size();
    if (edge || Uniform01(rng) >= imp.drop_probability) keep.push_back(i);
  }
  const auto n = static_cast<Eigen::Index>(keep.size());
  out->time.resize(keep.size());
  out->joint_angle.resize(n, 3);
  out->joint_velocity.resize(n, 3);
  out->cylinder_pressure.resize(n, 6);
  out->swing_angle.resize(keep.size());
  if (truth) {
    out->truth.soil_force.resize(n, 2);
    out->truth.joint_torque.resize(n, 3);
    out->truth.external_torque.resize(n, 3);
    out->truth.bucket_soil_mass.resize(keep.size());
  }
  const double max_jitter = 0.4 * dt;
  for (Eigen::Index k = 0; k < n; ++k) {
    const Sample& s = samples[keep[static_cast<std::size_t>(k)]];
    const double jitter = std::clamp(imp.timestamp_jitter * Gauss(rng), -max_jitter, max_jitter);
    out->time[static_cast<std::size_t>(k)] = s.time + (imp.timestamp_jitter > 0.0 ? jitter : 0.0);
    out->joint_angle.row(k) = s.theta.transpose();
    out->joint_velocity.row(k) = s.theta_dot.transpose();
    for (int c = 0; c < 6; ++c) {
      out->cylinder_pressure(k, c) = s.pressure[static_cast<std::size_t>(c)];
    }
    out->swing_angle[static_cast<std::size_t>(k)] = s.swing;
    if (truth) {
      out->truth.soil_force.row(k) = s.soil_force.transpose();
      out->truth.joint_torque.row(k) = s.joint_torque.transpose();
      out->truth.external_torque.row(k) = s.external_torque.transpose();
      out->truth.bucket_soil_mass[static_cast<std::size_t>(k)] = s.soil_mass;
    }
  }
}

}  // namespace

Status RunDigCycle(MachineSim& sim, SoilModel& soil, Terrain& terrain, const Lidar& lidar,
                   std::uint64_t scan_frame, ExpertOperator& expert, const DigCycleSpec& spec,
                   const LogImperfections& imp, offline::LogCycle* out, DigCycleSummary* summary) {
  DigCycleSummary sum;
  offline::LogCycle cycle;
  cycle.id = spec.id;
  cycle.kind = "dig";
  cycle.terrain = spec.terrain_label;
  cycle.operator_name = spec.operator_name;
  cycle.round = spec.round;
  cycle.soil = spec.soil_label;
  cycle.seed = static_cast<long long>(spec.seed);

  // The scan before the cycle, decimated for storage (rings kept), and the true profile.
  LidarScan scan, kept;
  lidar.Scan(terrain, scan_frame, &scan);
  XCV_RETURN_IF_ERROR(DecimateScan(scan, std::max(1, imp.scan_decimation), &kept));
  cycle.terrain_scan = kept.points;
  cycle.terrain_scan_ring = kept.ring;
  sum.scan_points = kept.size();
  for (double x = terrain.spec().x_min; x <= terrain.spec().x_max + 1e-9; x += 0.05) {
    cycle.truth.terrain_profile_x.push_back(x);
    cycle.truth.terrain_profile_y.push_back(terrain.Height(x));
  }

  XCV_RETURN_IF_ERROR(expert.Begin(terrain, spec.slope, spec.pit_depth).WithContext(spec.id));
  if (!sim.Reset(expert.ApproachPose(), spec.seed)) {
    return Status::Error(StatusCode::kInvalidArgument,
                         spec.id + ": the machine cannot be put at the approach pose");
  }
  soil.Reset();
  sim.SetContactModel(spec.contact != nullptr ? spec.contact : &soil);
  const double dt = sim.options().control_period;
  std::vector<Sample> samples;
  samples.push_back(Record(sim, 0.0));
  double felt = 0.0;
  bool dug = false;
  for (double t = 0.0; t < spec.max_time; t += dt) {
    const ExpertCommand c = expert.Step(t, felt, dt);
    sum.unreachable_targets += c.ik == IkStatus::kOk ? 0 : 1;
    if (c.done) break;
    sim.Step(c.theta_target);
    if (!sim.healthy()) {
      sim.SetContactModel(nullptr);
      return Status::Error(
          StatusCode::kInvalidArgument,
          spec.id + ": the physics became unstable in the control period from t = " +
              std::to_string(t) + " s (MuJoCo: " + MachineSim::last_warning() + ")");
    }
    const SoilForces& f = soil.last();
    // The operator feels the resistance of the soil and obstacles, not the payload's weight.
    felt = (f.total - f.weight).norm();
    sum.peak_force = std::max(sum.peak_force, felt);
    Sample s = Record(sim, c.swing_angle);
    s.soil_mass = soil.soil_mass();
    samples.push_back(s);
    if (!c.in_dig && !dug) {
      dug = true;
      sum.fill_volume = soil.fill_volume();
      sum.payload = soil.soil_mass();
    }
  }
  sim.SetContactModel(nullptr);
  if (!dug) {
    return Status::Error(StatusCode::kInvalidArgument,
                         spec.id + ": the cycle did not finish its dig within max_time");
  }
  soil.Dump();
  sum.duration = samples.back().time - samples.front().time;
  LogImperfections cycle_imp = imp;
  cycle_imp.seed = imp.seed * 1000003u + spec.seed;
  Fill(samples, cycle_imp, dt, /*truth=*/true, &cycle);
  *out = std::move(cycle);
  if (summary != nullptr) *summary = sum;
  return Status::Ok();
}

Status RunExcitationCycle(MachineSim& sim, const ExcitationTrajectory& trajectory,
                          const std::string& id, const LogImperfections& imp,
                          offline::LogCycle* out) {
  offline::LogCycle cycle;
  cycle.id = id;
  cycle.kind = "excitation";
  cycle.terrain = "none";
  cycle.operator_name = "excitation";
  cycle.round = 0;
  cycle.seed = static_cast<long long>(trajectory.spec().seed);
  sim.SetContactModel(nullptr);
  if (!sim.Reset(trajectory.At(0.0), trajectory.spec().seed)) {
    return Status::Error(StatusCode::kInvalidArgument, id + ": cannot reset to the start pose");
  }
  const double dt = sim.options().control_period;
  std::vector<Sample> samples;
  samples.push_back(Record(sim, 0.0));
  const double duration = trajectory.spec().duration;
  for (double t = dt; t <= duration + 1e-9; t += dt) {
    sim.Step(trajectory.At(t));
    if (!sim.healthy()) {
      return Status::Error(
          StatusCode::kInvalidArgument,
          id + ": the physics became unstable in the control period from t = " + std::to_string(t) +
              " s (MuJoCo: " + MachineSim::last_warning() + ")");
    }
    samples.push_back(Record(sim, 0.0));
  }
  LogImperfections cycle_imp = imp;
  cycle_imp.seed = imp.seed * 1000003u + trajectory.spec().seed;
  Fill(samples, cycle_imp, dt, /*truth=*/true, &cycle);
  cycle.truth.soil_force.resize(0, 2);  // no contact in free motion
  cycle.truth.bucket_soil_mass.clear();
  *out = std::move(cycle);
  return Status::Ok();
}

}  // namespace xcv::sim
