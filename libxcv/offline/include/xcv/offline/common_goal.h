// The common goal of eq. (9): the point p_g in a box from which the start points of all demos
// are as nearly equidistant as possible, in the L1 sense. It equalises |g - y0| across demos so
// that the DMP shaping forces of different demos share one spatial scale (DESIGN.md Sec. 4).
#pragma once

#include <string>
#include <vector>

#include "xcv/status.h"
#include "xcv/types.h"

namespace xcv::offline {

/// Median of `d`, not empty (reorders it); for an even size, the midpoint of the two middle
/// values (eq. 9's p_r; also xcv-train's experts' median cut).
double Median(std::vector<double>* d);

/// The box of eq. (9) that the goal must lie in: x_lo <= g_x <= x_hi, y_lo <= g_y <= y_hi, in
/// metres, frame O.
struct CommonGoalBounds {
  double x_lo = 0.0;
  double x_hi = 0.0;
  double y_lo = 0.0;
  double y_hi = 0.0;

  /// True if all four bounds are finite and x_lo < x_hi, y_lo < y_hi. Otherwise false, and if
  /// `error` is not null it receives a message naming the offending bound.
  bool IsValid(std::string* error) const;
};

/// The solution of eq. (9).
struct CommonGoalResult {
  Vec2 goal = Vec2::Zero();  ///< p_g [m], frame O, inside the bounds.
  /// p_r [m]: the common distance, the median of the distances |p_o,i - p_g| (for an even
  /// number of starts, the midpoint of the two middle distances; every value between them is
  /// equally optimal).
  double radius = 0.0;
  double objective = 0.0;  ///< sum_i | |p_o,i - p_g| - p_r | [m] at (goal, radius).
  int evaluations = 0;     ///< objective evaluations: seeding scan and all NLopt runs.
  std::string algorithm;   ///< the NLopt algorithms used, e.g. "NLOPT_LD_SLSQP ...".
};

/// Solves eq. (9),
///   min over p_g, p_r of  sum_i | |p_o,i - p_g| - p_r |   s.t. p_g inside `bounds`,
/// for the start points `starts` (p_o,i, n x [m], frame O, n >= 2, finite).
///
/// The non-smooth objective is solved in epigraph form with NLopt's SLSQP (variables p_g, p_r
/// and one slack t_i per start; minimise sum t_i subject to -t_i <= |p_o,i - p_g| - p_r <= t_i,
/// analytic gradients). The problem is non-convex (local minima can lie centimetres apart), so
/// SLSQP is run from a deterministic set of starting points: the algebraic least-squares circle
/// centre clamped into the box, the centre of the box, and the best discrete local minima of the
/// objective on a 41 x 41 scan of the box; then from points hopped around the incumbent (8
/// directions, 1, 1/2 and 1/4 of the scan spacing) while that improves it. The best point is
/// polished by a bounded Nelder-Mead search on the reduced objective
/// f(p_g) = sum_i |d_i - median(d)|, which is exact because the median is the optimal p_r for a
/// fixed p_g. A global optimum is not guaranteed, but the result is checked against brute-force
/// grids in the tests. Deterministic: the same input gives the same output.
///
/// Errors (kInvalidArgument): fewer than 2 starts, a non-finite start, invalid bounds; NLopt
/// failing on every starting point is reported with NLopt's result code name.
Status SolveCommonGoal(const std::vector<Vec2>& starts, const CommonGoalBounds& bounds,
                       CommonGoalResult* result);

}  // namespace xcv::offline
