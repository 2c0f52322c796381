// The shipped machine config (data/machine_dx380lc.json), loaded once per test binary.
#pragma once

#include <string>

#include <gtest/gtest.h>

#include "xcv/kinematics.h"
#include "xcv/machine_config.h"

namespace xcv::testing {

inline const MachineConfig& ShippedMachine() {
  static const MachineConfig config = [] {
    MachineConfig c;
    const Status s = LoadMachineConfig(XCV_SOURCE_DIR "/data/machine_dx380lc.json", &c);
    EXPECT_TRUE(s.ok()) << s.ToString();
    return c;
  }();
  return config;
}

/// Path of a file of the shipped data set, e.g. ShippedLog("excitation.h5").
inline std::string ShippedLog(const std::string& name) {
  return XCV_SOURCE_DIR "/data/logs/" + name;
}

inline const Kinematics& ShippedKinematics() {
  static const Kinematics kin(ShippedMachine());
  return kin;
}

/// Absolute angles [rad] at fractions (a, b, c) in [0, 1] of the shipped machine's boom, arm and
/// bucket joint ranges.
inline Vec3 ShippedThetaAt(double a, double b, double c) {
  const JointLimits& l = ShippedMachine().joint_limits;
  auto lerp = [](const JointRange& r, double t) { return r.min + t * (r.max - r.min); };
  return ShippedKinematics().Absolute(Vec3(lerp(l.boom, a), lerp(l.arm, b), lerp(l.bucket, c)));
}

}  // namespace xcv::testing
