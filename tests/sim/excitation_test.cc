// Excitation trajectories: inside the box and the joint limits, at rest at both ends, band
// limited, clear of the ground, and covering the range (what identification needs).
#include "xcv/sim/excitation.h"
#include "xcv/types.h"

#include <cmath>
#include <string>

#include <gtest/gtest.h>

#include "support/shipped_machine.h"

namespace xcv::sim {
namespace {

Kinematics Kin() { return Kinematics(testing::ShippedMachine()); }

TEST(Excitation, StaysInTheBoxAndCoversIt) {
  const Kinematics kin = Kin();
  for (std::uint64_t seed : {1u, 2u, 3u, 4u}) {
    ExcitationSpec spec;
    spec.seed = seed;
    ExcitationTrajectory e;
    const Status st = ExcitationTrajectory::Make(spec, kin, &e);
    ASSERT_TRUE(st.ok()) << st.ToString();
    Vec3 lo = Vec3::Constant(1e9), hi = Vec3::Constant(-1e9);
    double min_y = 1e9;
    for (double t = 0.0; t <= spec.duration; t += 0.01) {
      const Vec3 th = e.At(t);
      const Vec3 rel = kin.Relative(th);
      lo = lo.cwiseMin(rel);
      hi = hi.cwiseMax(rel);
      EXPECT_TRUE(kin.WithinJointLimits(th));
      min_y = std::min(min_y, kin.Forward(th).y());
    }
    for (int j = 0; j < 3; ++j) {
      EXPECT_GE(lo[j], spec.rel_min[j] - 1e-12);
      EXPECT_LE(hi[j], spec.rel_max[j] + 1e-12);
      EXPECT_GT(hi[j] - lo[j], 0.5 * (spec.rel_max[j] - spec.rel_min[j])) << "joint " << j;
    }
    EXPECT_GE(min_y, spec.min_tooth_height);
  }
}

TEST(Excitation, StartsAndEndsAtRest) {
  const Kinematics kin = Kin();
  ExcitationTrajectory e;
  ASSERT_TRUE(ExcitationTrajectory::Make(ExcitationSpec{}, kin, &e).ok());
  const double h = 1e-5, d = e.spec().duration;
  double vmax = 0.0;
  for (double t = 1.0; t < d - 1.0; t += 0.1) {
    vmax = std::max(vmax, ((e.At(t + h) - e.At(t - h)) / (2 * h)).norm());
  }
  // One-sided second-order differences at both ends.
  const Vec3 v0 = (-3 * e.At(0.0) + 4 * e.At(h) - e.At(2 * h)) / (2 * h);
  const Vec3 v1 = (3 * e.At(d) - 4 * e.At(d - h) + e.At(d - 2 * h)) / (2 * h);
  EXPECT_LT(v0.norm(), 1e-3 * vmax);
  EXPECT_LT(v1.norm(), 1e-3 * vmax);
  EXPECT_GT(vmax, 0.05);                           // rad/s: it does move
  EXPECT_LT((e.At(0.0) - e.At(d)).norm(), 1e-12);  // both at the box centre
}

TEST(Excitation, IsBandLimited) {
  // Ten harmonics of 0.05 Hz asked for, up to 0.5 Hz, with max_frequency 0.3 Hz: the six up
  // to 0.3 Hz are kept and the rest dropped. Each relative angle is projected onto sin and
  // cos at every multiple of the base frequency up to 0.6 Hz (a discrete Fourier transform
  // over two whole periods of the base, without the fade, so the projections are exact):
  // nothing above max_frequency, every harmonic below it present.
  const Kinematics kin = Kin();
  ExcitationSpec spec;
  spec.fade = 0.0;
  spec.duration = 40.0;
  spec.harmonics = 10;
  ExcitationTrajectory e;
  ASSERT_TRUE(ExcitationTrajectory::Make(spec, kin, &e).ok());
  const int n = 4000;  // samples, 0.01 s apart
  const double dt = spec.duration / n;
  const Vec3 centre = 0.5 * (spec.rel_min + spec.rel_max);
  for (int j = 0; j < 3; ++j) {
    const double half = 0.5 * (spec.rel_max[j] - spec.rel_min[j]);
    for (int k = 1; k <= 12; ++k) {
      const double w = 2 * kPi * spec.base_frequency * k;
      double s_sum = 0.0, c_sum = 0.0;
      for (int i = 0; i < n; ++i) {
        const double t = i * dt;
        const double v = kin.Relative(e.At(t))[j] - centre[j];
        s_sum += v * std::sin(w * t);
        c_sum += v * std::cos(w * t);
      }
      const double amplitude = 2.0 / n * std::hypot(s_sum, c_sum);
      if (spec.base_frequency * k > spec.max_frequency + 1e-12) {
        EXPECT_LT(amplitude, 1e-9 * half) << "joint " << j << ", harmonic " << k;
      } else {
        EXPECT_GT(amplitude, 1e-3 * half) << "joint " << j << ", harmonic " << k;
      }
    }
  }
}

TEST(Excitation, RejectsABoxThatHitsTheGround) {
  const Kinematics kin = Kin();
  ExcitationSpec spec;
  spec.rel_min = Vec3(-0.7, -1.0, -2.0);  // boom down, arm stretched: tooth in the ground
  spec.rel_max = Vec3(-0.3, -0.7, 0.1);
  ExcitationTrajectory e;
  const Status st = ExcitationTrajectory::Make(spec, kin, &e);
  EXPECT_FALSE(st.ok());
  EXPECT_NE(st.message().find("min_tooth_height"), std::string::npos) << st.message();
}

}  // namespace
}  // namespace xcv::sim
