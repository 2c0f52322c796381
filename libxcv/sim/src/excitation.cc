#include "xcv/sim/excitation.h"

#include <algorithm>
#include <cmath>
#include <random>

#include "xcv/sim/random.h"

namespace xcv::sim {
namespace {

constexpr double kTwoPi = 6.28318530717958647692;

double Fade(double t, double duration, double fade) {
  if (fade <= 0.0) return 1.0;
  const double w = std::clamp(std::min(t, duration - t) / fade, 0.0, 1.0);
  return w * w * (3.0 - 2.0 * w);
}

}  // namespace

bool ExcitationSpec::IsValid(std::string* why) const {
  auto fail = [why](const char* m) {
    if (why != nullptr) *why = m;
    return false;
  };
  if (!std::isfinite(duration) || !(duration > 2.0 * fade) || !(fade >= 0.0)) {
    return fail("excitation.duration: must exceed twice the fade time");
  }
  if (!(base_frequency > 0.0) || !(max_frequency >= base_frequency)) {
    return fail("excitation.base_frequency: must be > 0 and <= max_frequency");
  }
  if (harmonics < 1 || harmonics > 16) return fail("excitation.harmonics: must be in 1..16");
  for (int j = 0; j < 3; ++j) {
    if (!std::isfinite(rel_min[j]) || !std::isfinite(rel_max[j]) || !(rel_max[j] > rel_min[j])) {
      return fail("excitation.rel_min/rel_max: need min < max for every joint");
    }
  }
  return true;
}

Status ExcitationTrajectory::Make(const ExcitationSpec& spec, const Kinematics& kin,
                                  ExcitationTrajectory* out) {
  std::string why;
  if (!spec.IsValid(&why)) return Status::Error(StatusCode::kInvalidArgument, why);
  const auto& lim = kin.config().joint_limits;
  const Vec3 lo(lim.boom.min, lim.arm.min, lim.bucket.min), hi(lim.boom.max, lim.arm.max, lim.bucket.max);
  for (int j = 0; j < 3; ++j) {
    if (spec.rel_min[j] < lo[j] || spec.rel_max[j] > hi[j]) {
      return Status::Error(StatusCode::kInvalidArgument,
                           "excitation.rel_min/rel_max: joint " + std::to_string(j) +
                               " box leaves the machine's joint limits");
    }
  }
  ExcitationTrajectory e;
  e.spec_ = spec;
  e.kin_ = &kin;
  e.centre_ = 0.5 * (spec.rel_min + spec.rel_max);
  std::mt19937_64 rng(spec.seed);
  for (int k = 0; k < spec.harmonics; ++k) {
    const double f = spec.base_frequency * (k + 1);
    // Relative slack: 6 x 0.05 Hz is 0.30000000000000004 in doubles, and a harmonic at
    // max_frequency is kept.
    if (f > spec.max_frequency * (1.0 + 1e-12)) break;
    e.omega_[static_cast<std::size_t>(k)] = kTwoPi * f;
    e.harmonics_ = k + 1;
  }
  for (int j = 0; j < 3; ++j) {
    // Random amplitudes falling off with frequency, then scaled so that the sum of the
    // magnitudes (a bound on the excursion) fills 95% of the half range.
    double bound = 0.0;
    for (int k = 0; k < e.harmonics_; ++k) {
      const auto kk = static_cast<std::size_t>(k);
      const double amp = 1.0 / (1.0 + k);
      const double phase = kTwoPi * Uniform01(rng);
      e.a_[static_cast<std::size_t>(j)][kk] = amp * std::cos(phase);
      e.b_[static_cast<std::size_t>(j)][kk] = amp * std::sin(phase);
      bound += amp;
    }
    const double scale = 0.95 * 0.5 * (spec.rel_max[j] - spec.rel_min[j]) / bound;
    for (int k = 0; k < e.harmonics_; ++k) {
      e.a_[static_cast<std::size_t>(j)][static_cast<std::size_t>(k)] *= scale;
      e.b_[static_cast<std::size_t>(j)][static_cast<std::size_t>(k)] *= scale;
    }
  }
  // The tooth must stay clear of the ground over the whole motion.
  for (double t = 0.0; t <= spec.duration; t += 0.05) {
    const Vec3 q = kin.Forward(e.At(t));
    if (q.y() < spec.min_tooth_height) {
      return Status::Error(StatusCode::kInvalidArgument,
                           "excitation: the tooth comes down to y = " + std::to_string(q.y()) +
                               " m at t = " + std::to_string(t) +
                               " s (below min_tooth_height); raise rel_min of the boom");
    }
  }
  *out = e;
  return Status::Ok();
}

Vec3 ExcitationTrajectory::At(double t) const noexcept {
  const double tc = std::clamp(t, 0.0, spec_.duration);
  const double w = Fade(tc, spec_.duration, spec_.fade);
  Vec3 rel = centre_;
  for (int j = 0; j < 3; ++j) {
    double v = 0.0;
    for (int k = 0; k < harmonics_; ++k) {
      const auto kk = static_cast<std::size_t>(k);
      const double wt = omega_[kk] * tc;
      v += a_[static_cast<std::size_t>(j)][kk] * std::sin(wt) +
           b_[static_cast<std::size_t>(j)][kk] * std::cos(wt);
    }
    rel[j] += w * v;
  }
  return kin_->Absolute(rel);
}

}  // namespace xcv::sim
