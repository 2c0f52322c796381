// The force the planner's modulation acts on (an addition to the paper's eq. 12): the observed
// excavation force plus its rising rate times a lead time,
//   f_mod = f + lead * max(0, r),   r: dF/dt low-passed with time constant `filter`,
// so the modulation starts while the force is still climbing toward F_th instead of after the
// observer (a 5 Hz filter) and the machine's lag have let it pass (docs/evaluation.md: the
// plunge peaks were set in the 0.1-0.3 s before F_xcv crossed F_th). A falling force is used as
// it is (no lead): the lead only brings the modulation forward, never releases it early.
// lead = 0 gives f_mod = f, the paper's modulation.
//
// Fixed-size state; every method is noexcept and allocation-free.
#pragma once

namespace xcv {

class ForceLead {
 public:
  /// Starts over (the next Update is the first sample). `lead` [s] >= 0, `filter` [s] >= 0 (0:
  /// the raw difference quotient), `dt` [s] > 0 the sample period; the caller validates them
  /// (PlannerParams::IsValid).
  void Reset(double lead, double filter, double dt) noexcept;

  /// Adds the sample `f` (one dt after the previous) and returns f_mod. The first sample after
  /// Reset has no rate (r = 0). The planner calls it once per Step with dt = dmp.dt, as it
  /// advances the plan, whatever the sensor clock did: on samples 3.7-30 ms apart (the shipped
  /// logs' jitter) one raw difference quotient is the gap / 10 ms times the rate, which the
  /// low-pass (the shipped 0.05 s: five samples) spreads out but does not correct.
  double Update(double f) noexcept;

  /// r: the filtered rate of f [1/s] after the last Update (backward-Euler low-pass of the
  /// difference quotient: r += dt / (filter + dt) (raw - r)).
  double rate() const noexcept { return rate_; }

 private:
  double lead_ = 0.0;
  double blend_ = 1.0;
  double dt_ = 0.01;
  double last_ = 0.0;
  double rate_ = 0.0;
  bool started_ = false;
};

}  // namespace xcv
