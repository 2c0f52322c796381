#include "xcv/sim/terrain.h"

#include <algorithm>
#include <cmath>
#include <random>

#include "xcv/sim/random.h"
#include <utility>

namespace xcv::sim {
namespace {

constexpr double kTwoPi = 6.28318530717958647692;


}  // namespace

bool TerrainSpec::IsValid(std::string* why) const {
  auto fail = [why](const char* m) {
    if (why != nullptr) *why = m;
    return false;
  };
  const std::pair<const char*, double> fields[] = {
      {"terrain.ground_level", ground_level}, {"terrain.slope", slope},
      {"terrain.slope_start", slope_start},   {"terrain.slope_end", slope_end},
      {"terrain.pit_depth", pit_depth},       {"terrain.pit_center", pit_center},
      {"terrain.pit_width", pit_width},       {"terrain.roughness", roughness},
      {"terrain.lateral", lateral},           {"terrain.cut_width", cut_width},
      {"terrain.x_min", x_min},               {"terrain.x_max", x_max},
      {"terrain.dx", dx}};
  for (const auto& [name, v] : fields) {
    if (!std::isfinite(v)) {
      if (why != nullptr) *why = std::string(name) + ": must be finite";
      return false;
    }
  }
  if (std::abs(slope) >= 1.2) return fail("terrain.slope: must be within +-1.2 rad");
  if (!(slope_end > slope_start)) return fail("terrain.slope_end: must be > slope_start");
  if (pit_depth < 0.0) return fail("terrain.pit_depth: must be >= 0");
  if (!(pit_width > 0.0)) return fail("terrain.pit_width: must be > 0");
  if (roughness < 0.0) return fail("terrain.roughness: must be >= 0");
  if (lateral < 0.0) return fail("terrain.lateral: must be >= 0");
  if (!(cut_width > 0.0)) return fail("terrain.cut_width: must be > 0");
  if (!(dx > 0.0) || !(x_max > x_min + 10 * dx)) return fail("terrain.dx/x_max: bad grid");
  if ((x_max - x_min) / dx > 1e6) return fail("terrain.dx: grid too fine (> 1e6 points)");
  return true;
}

Status Terrain::Make(const TerrainSpec& spec, Terrain* out) {
  std::string why;
  if (!spec.IsValid(&why)) return Status::Error(StatusCode::kInvalidArgument, why);
  Terrain t;
  t.spec_ = spec;
  std::mt19937_64 rng(spec.seed);
  // Smooth irregularity: a few sinusoids with wavelengths between 0.6 m and 4 m.
  std::array<std::array<double, 3>, 6> rough{};
  for (auto& m : rough) {
    const double wavelength = 0.6 + 3.4 * Uniform01(rng);
    m = {spec.roughness * (0.3 + 0.7 * Uniform01(rng)) / 2.0, kTwoPi / wavelength,
         kTwoPi * Uniform01(rng)};
  }
  // The pit is irregular: a seeded tilt makes one flank steeper than the other.
  const double pit_skew = 0.25 * (Uniform01(rng) - 0.5);
  for (int i = 0; i < 4; ++i) {
    const double wavelength = 0.8 + 2.0 * Uniform01(rng);
    t.lateral_modes_.push_back({spec.lateral * (0.3 + 0.7 * Uniform01(rng)) / 2.0,
                                kTwoPi / wavelength, kTwoPi / (0.7 + 2.0 * Uniform01(rng)),
                                kTwoPi * Uniform01(rng)});
  }
  const auto n =
      static_cast<std::size_t>(std::floor((spec.x_max - spec.x_min) / spec.dx + 1e-9)) + 1;
  t.height_.resize(n);
  const double a = std::tan(spec.slope);
  for (std::size_t i = 0; i < n; ++i) {
    const double x = t.GridX(i);
    const double ramp = a * (std::clamp(x, spec.slope_start, spec.slope_end) - spec.slope_start);
    const double u = (x - spec.pit_center) / spec.pit_width;
    const double pit = spec.pit_depth * std::exp(-0.5 * u * u) * (1.0 + pit_skew * u);
    double r = 0.0;
    for (const auto& m : rough) r += m[0] * std::sin(m[1] * x + m[2]);
    t.height_[i] = spec.ground_level + ramp - pit + r;
  }
  t.original_ = t.height_;
  *out = std::move(t);
  return Status::Ok();
}

double Terrain::Interp(const std::vector<double>& h, double x) const noexcept {
  const double u = (x - spec_.x_min) / spec_.dx;
  if (!(u > 0.0)) return h.front();
  const double last = static_cast<double>(h.size() - 1);
  if (u >= last) return h.back();
  const auto i = static_cast<std::size_t>(u);
  const double w = u - static_cast<double>(i);
  return h[i] * (1.0 - w) + h[i + 1] * w;
}

double Terrain::Height(double x) const noexcept { return Interp(height_, x); }
double Terrain::OriginalHeight(double x) const noexcept { return Interp(original_, x); }

double Terrain::Lateral(double x, double z) const noexcept {
  double v = 0.0;
  for (const auto& m : lateral_modes_) v += m[0] * std::sin(m[1] * x + m[2] * z + m[3]);
  return v;
}

double Terrain::Height3(double x, double z) const noexcept {
  const double base = std::abs(z) <= 0.5 * spec_.cut_width ? Height(x) : OriginalHeight(x);
  return base + Lateral(x, z);
}

double Terrain::CutToSegment(const Vec2& a, const Vec2& b) noexcept {
  if (!a.allFinite() || !b.allFinite()) return 0.0;
  const double x0 = std::min(a.x(), b.x()), x1 = std::max(a.x(), b.x());
  const double lo = std::ceil((x0 - spec_.x_min) / spec_.dx);
  const double hi = std::floor((x1 - spec_.x_min) / spec_.dx);
  const double last = static_cast<double>(height_.size() - 1);
  double removed = 0.0;
  for (double k = std::max(lo, 0.0); k <= std::min(hi, last); k += 1.0) {
    const auto i = static_cast<std::size_t>(k);
    const double x = GridX(i);
    const double w = x1 > x0 ? (x - a.x()) / (b.x() - a.x()) : 0.0;
    const double y = x1 > x0 ? a.y() + w * (b.y() - a.y()) : std::min(a.y(), b.y());
    if (height_[i] > y) {
      removed += (height_[i] - y) * spec_.dx;
      height_[i] = y;
    }
  }
  removed_area_ += removed;
  return removed;
}

void Terrain::Deposit(double x0, double x1, double area) noexcept {
  if (!(x1 > x0) || !(area > 0.0) || !std::isfinite(area)) return;
  const double lo = std::max(0.0, std::ceil((x0 - spec_.x_min) / spec_.dx));
  const double hi =
      std::min(static_cast<double>(height_.size() - 1), std::floor((x1 - spec_.x_min) / spec_.dx));
  if (hi < lo) return;
  const double per = area / ((hi - lo + 1.0) * spec_.dx);
  for (double k = lo; k <= hi; k += 1.0) height_[static_cast<std::size_t>(k)] += per;
  removed_area_ -= area;
}

Status Terrain::SetProfile(const std::vector<double>& xs, const std::vector<double>& ys) {
  auto fail = [](const std::string& m) {
    return Status::Error(StatusCode::kInvalidArgument, "terrain profile: " + m);
  };
  if (xs.size() != ys.size()) {
    return fail(std::to_string(xs.size()) + " x values but " + std::to_string(ys.size()) +
                " heights");
  }
  if (xs.size() < 2) return fail("at least 2 samples are needed");
  for (std::size_t k = 0; k < xs.size(); ++k) {
    if (!std::isfinite(xs[k]) || !std::isfinite(ys[k])) {
      return fail("sample " + std::to_string(k) + " is not finite");
    }
    if (k > 0 && !(xs[k] > xs[k - 1])) {
      return fail("x must be strictly ascending (sample " + std::to_string(k) + ")");
    }
  }
  std::size_t k = 1;
  for (std::size_t i = 0; i < height_.size(); ++i) {
    const double x = GridX(i);
    while (k + 1 < xs.size() && xs[k] < x) ++k;
    const double w = std::clamp((x - xs[k - 1]) / (xs[k] - xs[k - 1]), 0.0, 1.0);
    height_[i] = ys[k - 1] + (ys[k] - ys[k - 1]) * w;
  }
  return Status::Ok();
}

}  // namespace xcv::sim
