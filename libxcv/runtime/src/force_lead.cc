#include "xcv/force_lead.h"

namespace xcv {

void ForceLead::Reset(double lead, double filter, double dt) noexcept {
  lead_ = lead;
  dt_ = dt;
  blend_ = dt / (filter + dt);
  last_ = 0.0;
  rate_ = 0.0;
  started_ = false;
}

double ForceLead::Update(double f) noexcept {
  if (started_) rate_ += blend_ * ((f - last_) / dt_ - rate_);
  started_ = true;
  last_ = f;
  return rate_ > 0.0 ? f + lead_ * rate_ : f;
}

}  // namespace xcv
