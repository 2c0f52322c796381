// The planner part of the consumer programs (main.cc: a model file; header_main.cc: the
// constexpr model header, in a runtime built without file functions): Begin on a LiDAR-like
// scan of flat ground (16 rings from the cab, built here), 800 Steps of 10 ms with the front
// held at the start pose against gravity and no soil. Checks: the dig ends done without a
// fault, every target inside the joint limits, the last target the preview's end.
#pragma once

#include <cmath>
#include <cstdio>

#include <Eigen/LU>

#include "xcv/dynamics.h"
#include "xcv/kinematics.h"
#include "xcv/model_file.h"
#include "xcv/planner.h"

namespace consumer {

// One revolution of a 16-ring scanner on the cab (1.2, 3.1, -0.6) m, tilted 25 deg down, over
// flat ground at y = 0: every ray that points down returns where it meets the ground.
inline xcv::TerrainPoints FlatGroundScan() {
  const int rings = 16, azimuths = 1800;
  const double pi = std::acos(-1.0), pitch = -25.0 * pi / 180.0;
  const xcv::Vec3 origin(1.2, 3.1, -0.6);
  xcv::TerrainPoints points(rings * azimuths, 3);
  Eigen::Index n = 0;
  for (int r = 0; r < rings; ++r) {
    const double el = (-15.0 + 30.0 * r / (rings - 1)) * pi / 180.0;
    for (int j = 0; j < azimuths; ++j) {
      const double az = 2.0 * pi * j / azimuths;
      const double sx = std::cos(el) * std::cos(az), sy = std::sin(el);
      const double sz = std::cos(el) * std::sin(az);
      const xcv::Vec3 d(std::cos(pitch) * sx - std::sin(pitch) * sy,
                        std::sin(pitch) * sx + std::cos(pitch) * sy, sz);
      if (!(d.y() < -1e-3)) continue;
      const double range = -origin.y() / d.y();
      if (range > 100.0) continue;
      points.row(n++) = (origin + range * d).transpose();
    }
  }
  return points.topRows(n);
}

// Cylinder pressures that hold the front at rest at `theta` against gravity alone.
inline xcv::PlannerInput HoldingSensors(const xcv::Model& m, const xcv::Kinematics& kin,
                                        const xcv::Dynamics& dyn, double time,
                                        const xcv::Vec3& theta) {
  xcv::Mat3 b;
  for (int i = 0; i < 3; ++i) {
    b.col(i) = kin.JointTorquesFromCylinderForces(theta, xcv::Vec3::Unit(i));
  }
  const xcv::Vec3 force = b.inverse() * dyn.Gravity(theta);
  const xcv::CylinderSpec* cyl[3] = {&m.machine.boom_cylinder, &m.machine.arm_cylinder,
                                     &m.machine.bucket_cylinder};
  xcv::PlannerInput in;
  in.time = time;
  in.theta = theta;
  for (int i = 0; i < 3; ++i) {
    const auto head = static_cast<std::size_t>(2 * i);
    if (force(i) >= 0.0) {
      in.pressure[head] = force(i) / cyl[i]->HeadArea();
    } else {
      in.pressure[head + 1] = -force(i) / cyl[i]->RodArea();
    }
  }
  return in;
}

inline int RunPlanner(const xcv::Model& model) {
  static xcv::Planner planner;  // about 16 kB: not on the stack
  const xcv::Status st = planner.Init(model);
  if (!st.ok()) {
    std::fprintf(stderr, "consumer: Init: %s\n", st.ToString().c_str());
    return 1;
  }
  const xcv::Kinematics kin(model.machine);
  const xcv::Dynamics dyn(model.dynamics);
  const xcv::TerrainPoints scan = FlatGroundScan();
  const xcv::Vec3 rest(0.6, -1.2, -2.6);
  if (planner.output().has_target) return 1;  // nothing to command before a Begin
  if (planner.Begin(scan, HoldingSensors(model, kin, dyn, 0.0, rest)) !=
      xcv::PlannerState::kDigging) {
    std::fprintf(stderr, "consumer: Begin: %s\n", xcv::PlannerReasonName(planner.output().reason));
    return 1;
  }
  const xcv::Vec3 pose = planner.start_pose();
  int steps = 0;
  while (planner.state() == xcv::PlannerState::kDigging && steps < 2000) {
    ++steps;
    const xcv::PlannerOutput& out =
        planner.Step(HoldingSensors(model, kin, dyn, 0.01 * steps, pose));
    if (!out.has_target || !kin.WithinJointLimits(out.theta_target)) {
      std::fprintf(stderr, "consumer: step %d: a target outside the joint limits\n", steps);
      return 1;
    }
  }
  const xcv::PlannerOutput& out = planner.output();
  const xcv::NominalPlan& plan = *planner.nominal();
  const double miss = (out.tip_target - plan.position[static_cast<std::size_t>(plan.steps)]).norm();
  std::printf(
      "consumer: planner T = (%.1f deg, %.2f m), %d steps, %s (%s), %.1e m from the plan's "
      "end\n",
      planner.task().slope * 180.0 / std::acos(-1.0), planner.task().depth, steps,
      xcv::PlannerStateName(out.state), xcv::PlannerReasonName(out.reason), miss);
  return out.state == xcv::PlannerState::kDone && steps == plan.steps && miss < 1e-9 ? 0 : 1;
}

}  // namespace consumer
