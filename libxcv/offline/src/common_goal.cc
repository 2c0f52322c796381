#include "xcv/offline/common_goal.h"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <memory>
#include <sstream>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include <Eigen/Cholesky>
#include <nlopt.h>

#include "xcv/types.h"

namespace xcv::offline {
namespace {

// Epigraph variables: x = [g_x, g_y, p_r, t_0 .. t_{n-1}].
constexpr unsigned kGx = 0;
constexpr unsigned kGy = 1;
constexpr unsigned kR = 2;
constexpr unsigned kT0 = 3;

constexpr int kMaxEvalsPerRun = 3000;
// Seeding scan of the reduced objective: kScan x kScan nodes over the box; the best
// kMaxScanSeeds discrete local minima seed the local solver.
constexpr int kScan = 41;
constexpr std::size_t kMaxScanSeeds = 6;
// Deterministic basin hopping: restarts around the incumbent at these fractions of the scan
// spacing, in 8 directions, for at most kMaxHopRounds rounds while the objective improves.
constexpr double kHopRadii[] = {1.0, 0.5, 0.25};
constexpr int kMaxHopRounds = 4;
constexpr double kConstraintTol = 1e-12;

struct OptDeleter {
  void operator()(nlopt_opt opt) const { nlopt_destroy(opt); }
};
using OptPtr = std::unique_ptr<std::remove_pointer_t<nlopt_opt>, OptDeleter>;

struct ProblemData {
  const std::vector<Vec2>* starts = nullptr;
  std::vector<double> scratch;  // distances, reordered by the median
  int evaluations = 0;
};

std::string Num(double v) {
  std::ostringstream os;
  os.precision(17);
  os << v;
  return os.str();
}

// f(g) = sum_i |d_i - median(d)|, the objective of eq. (9) minimised over p_r for fixed g.
double ReducedObjective(const std::vector<Vec2>& starts, const Vec2& g,
                        std::vector<double>* scratch, double* radius) {
  scratch->resize(starts.size());
  for (std::size_t i = 0; i < starts.size(); ++i) (*scratch)[i] = (starts[i] - g).norm();
  const double r = Median(scratch);
  double sum = 0.0;
  for (const double d : *scratch) sum += std::abs(d - r);
  if (radius != nullptr) *radius = r;
  return sum;
}

double EpigraphObjective(unsigned n, const double* x, double* grad, void* data) {
  auto* p = static_cast<ProblemData*>(data);
  ++p->evaluations;
  double sum = 0.0;
  for (unsigned j = kT0; j < n; ++j) sum += x[j];
  if (grad != nullptr) {
    grad[kGx] = grad[kGy] = grad[kR] = 0.0;
    for (unsigned j = kT0; j < n; ++j) grad[j] = 1.0;
  }
  return sum;
}

// c_{2i} = d_i - p_r - t_i <= 0 and c_{2i+1} = -(d_i - p_r) - t_i <= 0, d_i = |p_o,i - g|.
// grad is m x n, row-major. At d_i = 0 the subgradient 0 is used for the g part.
void EpigraphConstraints(unsigned m, double* result, unsigned n, const double* x, double* grad,
                         void* data) {
  const auto* p = static_cast<const ProblemData*>(data);
  const std::vector<Vec2>& starts = *p->starts;
  if (grad != nullptr) std::fill(grad, grad + static_cast<std::size_t>(m) * n, 0.0);
  for (unsigned i = 0; i < starts.size(); ++i) {
    const double dx = x[kGx] - starts[i].x();
    const double dy = x[kGy] - starts[i].y();
    const double d = std::hypot(dx, dy);
    const double e = d - x[kR];
    const double t = x[kT0 + i];
    result[2 * i] = e - t;
    result[2 * i + 1] = -e - t;
    if (grad != nullptr) {
      const double ux = d > 0.0 ? dx / d : 0.0;
      const double uy = d > 0.0 ? dy / d : 0.0;
      double* row0 = grad + static_cast<std::size_t>(2 * i) * n;
      double* row1 = row0 + n;
      row0[kGx] = ux;
      row0[kGy] = uy;
      row0[kR] = -1.0;
      row0[kT0 + i] = -1.0;
      row1[kGx] = -ux;
      row1[kGy] = -uy;
      row1[kR] = 1.0;
      row1[kT0 + i] = -1.0;
    }
  }
}

double ReducedNlopt(unsigned /*n*/, const double* x, double* /*grad*/, void* data) {
  auto* p = static_cast<ProblemData*>(data);
  ++p->evaluations;
  return ReducedObjective(*p->starts, Vec2(x[0], x[1]), &p->scratch, nullptr);
}

bool UsableResult(nlopt_result r) { return r > 0 || r == NLOPT_ROUNDOFF_LIMITED; }

Vec2 Clamp(const Vec2& g, const CommonGoalBounds& b) {
  return Vec2(std::clamp(g.x(), b.x_lo, b.x_hi), std::clamp(g.y(), b.y_lo, b.y_hi));
}

// Centre of the algebraic (Kasa) least-squares circle through `starts`: minimises
// sum_i (|p_i|^2 + a x_i + b y_i + c)^2, centre (-a/2, -b/2). False if the points are (nearly)
// collinear. Coordinates are taken relative to the mean for conditioning.
bool AlgebraicCircleCentre(const std::vector<Vec2>& starts, Vec2* centre) {
  Vec2 mean = Vec2::Zero();
  for (const Vec2& p : starts) mean += p;
  mean /= static_cast<double>(starts.size());
  Eigen::Matrix3d ata = Eigen::Matrix3d::Zero();
  Eigen::Vector3d atb = Eigen::Vector3d::Zero();
  double scale = 0.0;
  for (const Vec2& p : starts) {
    const Vec2 q = p - mean;
    const Eigen::Vector3d row(q.x(), q.y(), 1.0);
    ata += row * row.transpose();
    atb -= row * q.squaredNorm();
    scale = std::max(scale, q.squaredNorm());
  }
  if (!(scale > 0.0)) return false;
  const Eigen::LDLT<Eigen::Matrix3d> ldlt(ata);
  if (ldlt.info() != Eigen::Success || !ldlt.isPositive()) return false;
  // Reject near-singular systems (collinear points): smallest pivot relative to the largest.
  const Eigen::Vector3d piv = ldlt.vectorD().cwiseAbs();
  if (!(piv.minCoeff() > 1e-10 * piv.maxCoeff())) return false;
  const Eigen::Vector3d abc = ldlt.solve(atb);
  *centre = mean + Vec2(-0.5 * abc.x(), -0.5 * abc.y());
  return centre->allFinite();
}

// Deterministic starting points for the local solver: the algebraic circle centre clamped into
// the box, the centre of the box, and the best discrete local minima of the reduced objective
// on a kScan x kScan grid over the box (corners and edges included).
std::vector<Vec2> Seeds(const std::vector<Vec2>& starts, const CommonGoalBounds& b,
                        ProblemData* data) {
  std::vector<Vec2> seeds;
  Vec2 fit;
  if (AlgebraicCircleCentre(starts, &fit)) seeds.push_back(Clamp(fit, b));
  seeds.emplace_back(0.5 * (b.x_lo + b.x_hi), 0.5 * (b.y_lo + b.y_hi));

  auto node = [&b](int i, int j) {
    const double u = static_cast<double>(i) / (kScan - 1);
    const double v = static_cast<double>(j) / (kScan - 1);
    return Vec2(i == kScan - 1 ? b.x_hi : b.x_lo + u * (b.x_hi - b.x_lo),
                j == kScan - 1 ? b.y_hi : b.y_lo + v * (b.y_hi - b.y_lo));
  };
  double f[kScan][kScan];
  for (int i = 0; i < kScan; ++i) {
    for (int j = 0; j < kScan; ++j) {
      f[i][j] = ReducedObjective(starts, node(i, j), &data->scratch, nullptr);
      ++data->evaluations;
    }
  }
  struct Candidate {
    double f;
    int i, j;
  };
  std::vector<Candidate> minima;
  for (int i = 0; i < kScan; ++i) {
    for (int j = 0; j < kScan; ++j) {
      bool is_min = true;
      for (int di = -1; di <= 1 && is_min; ++di) {
        for (int dj = -1; dj <= 1 && is_min; ++dj) {
          const int k = i + di, l = j + dj;
          if ((di == 0 && dj == 0) || k < 0 || l < 0 || k >= kScan || l >= kScan) continue;
          // Ties go to the node that comes first, so a flat patch yields one candidate.
          if (f[k][l] < f[i][j] || (f[k][l] == f[i][j] && (k < i || (k == i && l < j)))) {
            is_min = false;
          }
        }
      }
      if (is_min) minima.push_back({f[i][j], i, j});
    }
  }
  std::stable_sort(minima.begin(), minima.end(),
                   [](const Candidate& x, const Candidate& y) { return x.f < y.f; });
  if (minima.size() > kMaxScanSeeds) minima.resize(kMaxScanSeeds);
  for (const Candidate& c : minima) seeds.push_back(node(c.i, c.j));
  return seeds;
}

Status NloptError(const char* what, nlopt_result r) {
  return Status::Error(StatusCode::kInvalidArgument, std::string("common goal: NLopt ") + what +
                                                         " failed: " + nlopt_result_to_string(r));
}

// One SLSQP run on the epigraph form from g0 (p_r = median, t_i = |d_i - p_r|). On success
// writes the final goal to *g and returns the NLopt result code.
nlopt_result RunEpigraph(ProblemData* data, const CommonGoalBounds& b, const Vec2& g0, Vec2* g) {
  const std::vector<Vec2>& starts = *data->starts;
  const unsigned n = static_cast<unsigned>(starts.size());
  const unsigned dim = kT0 + n;
  OptPtr opt(nlopt_create(NLOPT_LD_SLSQP, dim));
  if (!opt) return NLOPT_OUT_OF_MEMORY;

  std::vector<double> lb(dim, 0.0), ub(dim, HUGE_VAL);
  lb[kGx] = b.x_lo;
  ub[kGx] = b.x_hi;
  lb[kGy] = b.y_lo;
  ub[kGy] = b.y_hi;
  const std::vector<double> tol(2 * n, kConstraintTol);
  nlopt_result r = NLOPT_SUCCESS;
  if ((r = nlopt_set_lower_bounds(opt.get(), lb.data())) < 0) return r;
  if ((r = nlopt_set_upper_bounds(opt.get(), ub.data())) < 0) return r;
  if ((r = nlopt_set_min_objective(opt.get(), EpigraphObjective, data)) < 0) return r;
  if ((r = nlopt_add_inequality_mconstraint(opt.get(), 2 * n, EpigraphConstraints, data,
                                            tol.data())) < 0)
    return r;
  if ((r = nlopt_set_ftol_abs(opt.get(), 1e-15)) < 0) return r;
  if ((r = nlopt_set_xtol_abs1(opt.get(), 1e-13)) < 0) return r;
  if ((r = nlopt_set_maxeval(opt.get(), kMaxEvalsPerRun)) < 0) return r;

  std::vector<double> x(dim);
  double radius = 0.0;
  ReducedObjective(starts, g0, &data->scratch, &radius);
  x[kGx] = g0.x();
  x[kGy] = g0.y();
  x[kR] = radius;
  for (unsigned i = 0; i < n; ++i) x[kT0 + i] = std::abs((starts[i] - g0).norm() - radius);
  double f = 0.0;
  r = nlopt_optimize(opt.get(), x.data(), &f);
  *g = Vec2(x[kGx], x[kGy]);
  return r;
}

// Bounded Nelder-Mead on the reduced 2-D objective from g0; writes the best point to *g.
nlopt_result RunPolish(ProblemData* data, const CommonGoalBounds& b, const Vec2& g0, Vec2* g) {
  OptPtr opt(nlopt_create(NLOPT_LN_NELDERMEAD, 2));
  if (!opt) return NLOPT_OUT_OF_MEMORY;
  const double lb[2] = {b.x_lo, b.y_lo};
  const double ub[2] = {b.x_hi, b.y_hi};
  const double span = std::min(b.x_hi - b.x_lo, b.y_hi - b.y_lo);
  nlopt_result r = NLOPT_SUCCESS;
  if ((r = nlopt_set_lower_bounds(opt.get(), lb)) < 0) return r;
  if ((r = nlopt_set_upper_bounds(opt.get(), ub)) < 0) return r;
  if ((r = nlopt_set_min_objective(opt.get(), ReducedNlopt, data)) < 0) return r;
  if ((r = nlopt_set_initial_step1(opt.get(), std::max(1e-9, 1e-3 * span))) < 0) return r;
  if ((r = nlopt_set_ftol_abs(opt.get(), 1e-15)) < 0) return r;
  if ((r = nlopt_set_xtol_abs1(opt.get(), 1e-12)) < 0) return r;
  if ((r = nlopt_set_maxeval(opt.get(), kMaxEvalsPerRun)) < 0) return r;
  double x[2] = {g0.x(), g0.y()};
  double f = 0.0;
  r = nlopt_optimize(opt.get(), x, &f);
  *g = Vec2(x[0], x[1]);
  return r;
}

}  // namespace

double Median(std::vector<double>* d) {
  const std::size_t n = d->size();
  const auto mid = d->begin() + static_cast<std::ptrdiff_t>(n / 2);
  std::nth_element(d->begin(), mid, d->end());
  const double upper = *mid;
  if (n % 2 == 1) return upper;
  const double lower = *std::max_element(d->begin(), mid);
  return 0.5 * (lower + upper);
}

bool CommonGoalBounds::IsValid(std::string* error) const {
  auto fail = [error](const std::string& msg) {
    if (error != nullptr) *error = msg;
    return false;
  };
  const struct {
    const char* name;
    double value;
  } fields[] = {{"x_lo", x_lo}, {"x_hi", x_hi}, {"y_lo", y_lo}, {"y_hi", y_hi}};
  for (const auto& f : fields) {
    if (!std::isfinite(f.value)) return fail(std::string("bounds.") + f.name + ": not finite");
  }
  if (!(x_lo < x_hi)) {
    return fail("bounds.x_lo: " + Num(x_lo) + " must be less than bounds.x_hi " + Num(x_hi));
  }
  if (!(y_lo < y_hi)) {
    return fail("bounds.y_lo: " + Num(y_lo) + " must be less than bounds.y_hi " + Num(y_hi));
  }
  return true;
}

Status SolveCommonGoal(const std::vector<Vec2>& starts, const CommonGoalBounds& bounds,
                       CommonGoalResult* result) {
  if (result == nullptr) {
    return Status::Error(StatusCode::kInvalidArgument, "common goal: result is null");
  }
  if (starts.size() < 2) {
    return Status::Error(
        StatusCode::kInvalidArgument,
        "common goal: starts: need at least 2 start points, got " + std::to_string(starts.size()));
  }
  for (std::size_t i = 0; i < starts.size(); ++i) {
    if (!starts[i].allFinite()) {
      return Status::Error(StatusCode::kInvalidArgument,
                           "common goal: starts[" + std::to_string(i) + "]: not finite (" +
                               Num(starts[i].x()) + ", " + Num(starts[i].y()) + ")");
    }
  }
  std::string why;
  if (!bounds.IsValid(&why)) {
    return Status::Error(StatusCode::kInvalidArgument, "common goal: " + why);
  }

  ProblemData data;
  data.starts = &starts;
  data.scratch.reserve(starts.size());

  const std::vector<Vec2> seeds = Seeds(starts, bounds, &data);

  bool have_best = false;
  Vec2 best = seeds.front();
  double best_f = HUGE_VAL;
  nlopt_result last_failure = NLOPT_SUCCESS;
  int runs = 0;
  // One SLSQP run from `seed`; true if it improved the incumbent (by more than round-off).
  auto try_seed = [&](const Vec2& seed) {
    Vec2 g = seed;
    ++runs;
    const nlopt_result r = RunEpigraph(&data, bounds, seed, &g);
    if (!UsableResult(r) || !g.allFinite()) {
      last_failure = r;
      return false;
    }
    g = Clamp(g, bounds);
    const double f = ReducedObjective(starts, g, &data.scratch, nullptr);
    if (have_best && !(f < best_f - 1e-12 * (1.0 + best_f))) return false;
    best_f = f;
    best = g;
    have_best = true;
    return true;
  };
  for (const Vec2& seed : seeds) try_seed(seed);
  if (!have_best) return NloptError("NLOPT_LD_SLSQP (epigraph form)", last_failure);

  // The objective is non-convex with local minima a few centimetres apart (each sign change of
  // a residual can make one): hop around the incumbent to escape the ones the scan missed.
  const Vec2 spacing((bounds.x_hi - bounds.x_lo) / (kScan - 1),
                     (bounds.y_hi - bounds.y_lo) / (kScan - 1));
  for (int round = 0; round < kMaxHopRounds; ++round) {
    const Vec2 centre = best;
    bool improved = false;
    for (const double radius : kHopRadii) {
      for (int k = 0; k < 8; ++k) {
        const double a = 0.25 * kPi * k;
        const Vec2 hop = centre + radius * spacing.cwiseProduct(Vec2(std::cos(a), std::sin(a)));
        if (try_seed(Clamp(hop, bounds))) improved = true;
      }
    }
    if (!improved) break;
  }

  Vec2 polished = best;
  const nlopt_result pr = RunPolish(&data, bounds, best, &polished);
  if (UsableResult(pr) && polished.allFinite()) {
    polished = Clamp(polished, bounds);
    const double f = ReducedObjective(starts, polished, &data.scratch, nullptr);
    if (f < best_f) {
      best_f = f;
      best = polished;
    }
  }

  CommonGoalResult out;
  out.goal = best;
  out.objective = ReducedObjective(starts, best, &data.scratch, &out.radius);
  out.evaluations = data.evaluations;
  out.algorithm = "NLOPT_LD_SLSQP (epigraph form, " + std::to_string(runs) +
                  " runs) + NLOPT_LN_NELDERMEAD (reduced objective polish)";
  *result = std::move(out);
  return Status::Ok();
}

}  // namespace xcv::offline
