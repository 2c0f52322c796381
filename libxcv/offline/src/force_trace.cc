#include "xcv/offline/force_trace.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdarg>
#include <cstdint>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <limits>
#include <memory>
#include <optional>
#include <set>
#include <utility>

#include <hdf5.h>

#include "xcv/json_io.h"
#include "xcv/offline/h5_tree.h"
#include "xcv/offline/model_draft.h"
#include "xcv/offline/tool_checks.h"
#include "xcv/sha256.h"
#include "xcv/types.h"

#include "h5_util.h"
#include "text_util.h"

#ifndef XCV_VERSION
#define XCV_VERSION "unknown"
#endif

namespace xcv::offline {
namespace {

namespace fs = std::filesystem;
constexpr double kRad2Deg = 180.0 / kPi;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr int kMaxStatusCode = static_cast<int>(ObserverStatus::kSingularJacobian);
constexpr const char* kCycles = "cycles";

std::string Str(std::size_t v) { return std::to_string(static_cast<unsigned long long>(v)); }

std::string StatusCodeList() {
  std::string s;
  for (int c = 0; c <= kMaxStatusCode; ++c) {
    s += (c ? ", " : "") + std::to_string(c) + " " +
         ObserverStatusName(static_cast<ObserverStatus>(c));
  }
  return s;
}

// Checks the rules a trace must satisfy to be written or after it is read. `ctx` prefixes
// every message ("cycle <id> (/cycles/000): ").
Status ValidateTrace(const ForceTrace& t, const std::string& ctx) {
  const std::size_t n = t.time.size();
  if (n == 0) return Invalid(ctx + "time: no samples (at least 1 required)");
  if (static_cast<std::size_t>(t.f_ext.rows()) != n) {
    return Invalid(ctx + "f_ext: " + Str(static_cast<std::size_t>(t.f_ext.rows())) +
                   " rows, expected " + Str(n) + " (the length of time)");
  }
  if (t.f_xcv.size() != n) {
    return Invalid(ctx + "f_xcv: " + Str(t.f_xcv.size()) + " values, expected " + Str(n) +
                   " (the length of time)");
  }
  if (t.status.size() != n) {
    return Invalid(ctx + "status: " + Str(t.status.size()) + " values, expected " + Str(n) +
                   " (the length of time)");
  }
  for (std::size_t k = 0; k < n; ++k) {
    if (!std::isfinite(t.time[k])) return Invalid(ctx + "time[" + Str(k) + "]: not finite");
    if (k > 0 && !(t.time[k] > t.time[k - 1])) {
      return Invalid(ctx + "time[" + Str(k) + "]: " + Format("%.6g", t.time[k]) +
                     " s is not greater than time[" + Str(k - 1) +
                     "] (must be strictly increasing)");
    }
    const int code = static_cast<int>(t.status[k]);
    if (code < 0 || code > kMaxStatusCode) {
      return Invalid(ctx + "status[" + Str(k) + "]: " + std::to_string(code) +
                     " is not an observer status (" + StatusCodeList() + ")");
    }
    if (!ObserverSampleAccepted(t.status[k])) continue;
    const auto r = static_cast<Eigen::Index>(k);
    for (int j = 0; j < 3; ++j) {
      if (!std::isfinite(t.f_ext(r, j))) {
        return Invalid(ctx + "f_ext[" + Str(k) + "][" + std::to_string(j) +
                       "]: not finite at an accepted sample (status " +
                       ObserverStatusName(t.status[k]) + ")");
      }
    }
    if (!std::isfinite(t.f_xcv[k])) {
      return Invalid(ctx + "f_xcv[" + Str(k) + "]: not finite at an accepted sample");
    }
    // A force no machine produces (kMaxPlausibleForce, 1e9 N) is a broken trace: one of 1e300 N
    // fitted a threshold of 4e304 N that every later check passed.
    if (t.f_xcv[k] * kForceScale > kMaxPlausibleForce ||
        !(t.f_ext.row(r).head<2>().cwiseAbs().maxCoeff() <= kMaxPlausibleForce)) {
      return Invalid(ctx + "f_xcv[" + Str(k) + "] / f_ext[" + Str(k) +
                     "]: a force beyond 1e9 N at an accepted sample");
    }
    // A magnitude (|(Fx, Fy)| / 1e5 N): negative traces crashed xcv-train --forces.
    if (t.f_xcv[k] < 0.0) return Invalid(ctx + "f_xcv[" + Str(k) + "]: negative (a magnitude)");
    // The magnitude of the same sample's f_ext (ForceXcv): a trace scaled or edited in one of
    // them (f_xcv x 1000 fitted F_th = 4e7 N, which no modulation or retreat would ever reach).
    const double expected = ForceXcv(Vec3(t.f_ext.row(r).transpose()));
    if (!(std::abs(t.f_xcv[k] - expected) <= 1e-9 * expected + 1e-12)) {
      return Invalid(ctx + "f_xcv[" + Str(k) + "]: " + Format("%.6g", t.f_xcv[k]) +
                     ", not |(Fx, Fy)| / 1e5 N of f_ext[" + Str(k) +
                     "] = " + Format("%.6g", expected));
    }
  }
  if (t.payload.weighed) {
    const PayloadEstimate& p = t.payload;
    if (!std::isfinite(p.mass) || !std::isfinite(p.spread) || p.spread < 0.0 ||
        !std::isfinite(p.t_begin) || !std::isfinite(p.t_end) || p.t_end < p.t_begin ||
        p.samples < 1) {
      return Invalid(ctx + "payload: weighed, but mass, spread, window or sample count invalid");
    }
  }
  return Status::Ok();
}

std::string CycleGroupName(std::size_t index) { return Format("%03zu", index); }

std::string TraceContext(const std::string& id, const std::string& group) {
  return "cycle " + (id.empty() ? std::string("<no id>") : id) + " (/" + kCycles + "/" + group +
         "): ";
}

// --- reading helpers -------------------------------------------------------------------------

Status ReqString(hid_t obj, const std::string& ctx, const char* name, std::string* out) {
  std::optional<std::string> v;
  XCV_RETURN_IF_ERROR(h5::ReadStringAttribute(obj, ctx + name, name, true, &v));
  *out = std::move(*v);
  return Status::Ok();
}

Status ReqInt(hid_t obj, const std::string& ctx, const char* name, long long* out) {
  std::optional<long long> v;
  XCV_RETURN_IF_ERROR(h5::ReadIntAttribute(obj, ctx + name, name, true, &v));
  *out = *v;
  return Status::Ok();
}

Status ReqDouble(hid_t obj, const std::string& ctx, const char* name, double* out) {
  std::optional<double> v;
  XCV_RETURN_IF_ERROR(h5::ReadDoubleAttribute(obj, ctx + name, name, true, &v));
  *out = *v;
  return Status::Ok();
}

Status ReqIntRange(hid_t obj, const std::string& ctx, const char* name, long long lo, long long hi,
                   int* out) {
  long long v = 0;
  XCV_RETURN_IF_ERROR(ReqInt(obj, ctx, name, &v));
  if (v < lo || v > hi) {
    return Invalid(ctx + name + ": " + std::to_string(v) + " is outside [" + std::to_string(lo) +
                   ", " + std::to_string(hi) + "]");
  }
  *out = static_cast<int>(v);
  return Status::Ok();
}

// Reads a float64 dataset of rank 1 ([N], cols 0) or rank 2 ([N,cols]); `expected_rows` < 0
// accepts any row count.
Status ReadDoubles(hid_t group, const std::string& ctx, const char* name, int cols,
                   long long expected_rows, std::vector<double>* out, hsize_t* rows_out) {
  h5::H5Handle dset;
  hsize_t rows = 0;
  const int rank = cols == 0 ? 1 : 2;
  XCV_RETURN_IF_ERROR(h5::OpenArray(group, ctx + name, name, h5::Element::kFloat64, rank,
                                    static_cast<hsize_t>(cols), true, "N", &dset, &rows));
  if (expected_rows >= 0 && rows != static_cast<hsize_t>(expected_rows)) {
    return Invalid(ctx + name + ": " + Str(rows) + " rows, expected " +
                   std::to_string(expected_rows) + (rank == 1 ? "" : " (the length of time)"));
  }
  out->assign(static_cast<std::size_t>(rows) * static_cast<std::size_t>(cols == 0 ? 1 : cols), 0.0);
  if (rows_out != nullptr) *rows_out = rows;
  if (rows == 0) return Status::Ok();
  return h5::ReadAll(dset.get(), H5T_NATIVE_DOUBLE, out->data(), ctx + name);
}

Status CheckMembers(hid_t group, const std::string& ctx, const std::set<std::string>& allowed) {
  std::vector<std::string> names;
  XCV_RETURN_IF_ERROR(h5::ListMembers(group, ctx + "members", &names));
  for (const std::string& name : names) {
    if (allowed.count(name) == 0) {
      return Invalid(ctx + name + ": unknown member (not in " + kForceTraceFormat + " version " +
                     std::to_string(kForceTraceVersion) + ")");
    }
  }
  return Status::Ok();
}

Status ReadTrace(hid_t cycles, const std::string& group_name, ForceTrace* t) {
  std::string ctx = TraceContext("", group_name);
  h5::H5Handle g = h5::Group(H5Gopen2(cycles, group_name.c_str(), H5P_DEFAULT));
  if (!g.valid()) return Invalid(ctx + "not a group");
  const hid_t gid = g.get();
  // The id first, so that every later message names the cycle.
  XCV_RETURN_IF_ERROR(ReqString(gid, ctx, "cycle", &t->cycle_id));
  ctx = TraceContext(t->cycle_id, group_name);
  XCV_RETURN_IF_ERROR(CheckMembers(gid, ctx, {"time", "f_ext", "f_xcv", "status"}));
  XCV_RETURN_IF_ERROR(ReqString(gid, ctx, "kind", &t->kind));
  XCV_RETURN_IF_ERROR(ReqString(gid, ctx, "terrain", &t->terrain));
  XCV_RETURN_IF_ERROR(ReqString(gid, ctx, "operator", &t->operator_name));
  XCV_RETURN_IF_ERROR(ReqIntRange(gid, ctx, "round", INT32_MIN, INT32_MAX, &t->round));
  XCV_RETURN_IF_ERROR(ReqString(gid, ctx, "log", &t->log));
  XCV_RETURN_IF_ERROR(ReqString(gid, ctx, "log_sha256", &t->log_sha256));
  std::string rates;
  XCV_RETURN_IF_ERROR(ReqString(gid, ctx, "rates", &rates));
  if (!ParseRateSource(rates, &t->rates)) {
    return Invalid(ctx + "rates: '" + rates + "' is not one of 'joint_velocity', " +
                   "'angle_differences'");
  }
  int weighed = 0;
  XCV_RETURN_IF_ERROR(ReqIntRange(gid, ctx, "payload_weighed", 0, 1, &weighed));
  t->payload.weighed = weighed == 1;
  XCV_RETURN_IF_ERROR(ReqDouble(gid, ctx, "payload_mass", &t->payload.mass));
  XCV_RETURN_IF_ERROR(ReqDouble(gid, ctx, "payload_spread", &t->payload.spread));
  XCV_RETURN_IF_ERROR(ReqDouble(gid, ctx, "payload_t_begin", &t->payload.t_begin));
  XCV_RETURN_IF_ERROR(ReqDouble(gid, ctx, "payload_t_end", &t->payload.t_end));
  XCV_RETURN_IF_ERROR(
      ReqIntRange(gid, ctx, "payload_samples", 0, PayloadWeigher::kMaxWindow, &t->payload.samples));

  hsize_t n = 0;
  XCV_RETURN_IF_ERROR(ReadDoubles(gid, ctx, "time", 0, -1, &t->time, &n));
  if (n == 0) return Invalid(ctx + "time: no samples (at least 1 required)");
  const auto nn = static_cast<long long>(n);
  std::vector<double> f;
  XCV_RETURN_IF_ERROR(ReadDoubles(gid, ctx, "f_ext", 3, nn, &f, nullptr));
  t->f_ext = Eigen::Map<const LogMatrixX3>(f.data(), static_cast<Eigen::Index>(n), 3);
  XCV_RETURN_IF_ERROR(ReadDoubles(gid, ctx, "f_xcv", 0, nn, &t->f_xcv, nullptr));
  h5::H5Handle dset;
  hsize_t rows = 0;
  XCV_RETURN_IF_ERROR(h5::OpenArray(gid, ctx + "status", "status", h5::Element::kInt64, 1, 1, true,
                                    "N", &dset, &rows));
  if (rows != n) {
    return Invalid(ctx + "status: " + Str(rows) + " values, expected " + Str(n) +
                   " (the length of time)");
  }
  std::vector<long long> codes(static_cast<std::size_t>(n));
  XCV_RETURN_IF_ERROR(h5::ReadAll(dset.get(), H5T_NATIVE_LLONG, codes.data(), ctx + "status"));
  t->status.resize(codes.size());
  for (std::size_t k = 0; k < codes.size(); ++k) {
    if (codes[k] < 0 || codes[k] > kMaxStatusCode) {
      return Invalid(ctx + "status[" + Str(k) + "]: " + std::to_string(codes[k]) +
                     " is not an observer status (" + StatusCodeList() + ")");
    }
    t->status[k] = static_cast<ObserverStatus>(codes[k]);
  }
  return ValidateTrace(*t, ctx);
}

Status ReadProvenance(hid_t file, ForceTraceProvenance* p) {
  XCV_RETURN_IF_ERROR(ReqString(file, "", "machine", &p->machine));
  XCV_RETURN_IF_ERROR(ReqString(file, "", "tool", &p->tool));
  XCV_RETURN_IF_ERROR(ReqString(file, "", "tool_version", &p->tool_version));
  XCV_RETURN_IF_ERROR(ReqString(file, "", "created", &p->created));
  XCV_RETURN_IF_ERROR(ReqString(file, "", "dynamics_file", &p->dynamics_file));
  XCV_RETURN_IF_ERROR(ReqString(file, "", "dynamics_sha256", &p->dynamics_sha256));
  XCV_RETURN_IF_ERROR(ReqString(file, "", "dynamics_data_digest", &p->dynamics_data_digest));
  ReplayOptions& o = p->options;
  XCV_RETURN_IF_ERROR(ReqDouble(file, "", "observer_period", &o.observer.period));
  XCV_RETURN_IF_ERROR(ReqDouble(file, "", "observer_max_dt", &o.observer.max_dt));
  XCV_RETURN_IF_ERROR(ReqDouble(file, "", "observer_min_pressure", &o.observer.min_pressure));
  XCV_RETURN_IF_ERROR(ReqDouble(file, "", "observer_max_pressure", &o.observer.max_pressure));
  int flag = 0;
  XCV_RETURN_IF_ERROR(ReqIntRange(file, "", "use_logged_rates", 0, 1, &flag));
  o.use_logged_rates = flag == 1;
  XCV_RETURN_IF_ERROR(
      ReqIntRange(file, "", "payload_window", 1, PayloadWeigher::kMaxWindow, &o.payload_window));
  XCV_RETURN_IF_ERROR(ReqDouble(file, "", "payload_max_rate", &o.payload_max_rate));
  XCV_RETURN_IF_ERROR(ReqDouble(file, "", "payload_settle", &o.payload_settle));
  // Optional (files written before it existed are kTustin, the only mode then).
  std::optional<std::string> disc;
  XCV_RETURN_IF_ERROR(h5::ReadStringAttribute(file, "observer_discretisation",
                                              "observer_discretisation", false, &disc));
  o.observer.discretisation = ObserverDiscretisation::kTustin;
  if (disc && !ParseObserverDiscretisation(*disc, &o.observer.discretisation)) {
    return Invalid("observer_discretisation: '" + *disc +
                   "' is not one of 'tustin', 'period_mean'");
  }
  std::vector<double> gain;
  XCV_RETURN_IF_ERROR(ReadDoubles(file, "", "observer_gain", 0, 3, &gain, nullptr));
  o.observer.gain = Vec3(gain[0], gain[1], gain[2]);
  return Status::Ok();
}

}  // namespace

// --- small public pieces -----------------------------------------------------------------------

const char* RateSourceName(RateSource source) noexcept {
  return source == RateSource::kJointVelocity ? "joint_velocity" : "angle_differences";
}

bool ParseRateSource(const std::string& name, RateSource* out) noexcept {
  if (name == "joint_velocity") {
    *out = RateSource::kJointVelocity;
  } else if (name == "angle_differences") {
    *out = RateSource::kAngleDifferences;
  } else {
    return false;
  }
  return true;
}

LogMatrixX3 AngleDifferenceRates(const LogCycle& c) {
  const auto n = static_cast<Eigen::Index>(c.size());
  LogMatrixX3 w(n, 3);
  for (Eigen::Index k = 0; k < n; ++k) {
    const Eigen::Index a = std::max<Eigen::Index>(0, k - 1);
    const Eigen::Index b = std::min<Eigen::Index>(n - 1, k + 1);
    const double dt = c.time[static_cast<std::size_t>(b)] - c.time[static_cast<std::size_t>(a)];
    for (int j = 0; j < 3; ++j) {
      w(k, j) = std::remainder(c.joint_angle(b, j) - c.joint_angle(a, j), 2.0 * kPi) / dt;
    }
  }
  return w;
}

bool ObserverSampleAccepted(ObserverStatus status) noexcept {
  return status == ObserverStatus::kOk || status == ObserverStatus::kStarted ||
         status == ObserverStatus::kTimeGap;
}

bool ReplayOptions::IsValid(std::string* why) const {
  std::string inner;
  if (!observer.IsValid(&inner)) {
    if (why != nullptr) *why = "observer." + inner;
    return false;
  }
  const auto fail = [why](const char* message) {
    if (why != nullptr) *why = message;
    return false;
  };
  if (payload_window < 1 || payload_window > PayloadWeigher::kMaxWindow) {
    return fail("payload_window: must be in [1, 512] samples");
  }
  if (!std::isfinite(payload_max_rate) || payload_max_rate <= 0.0) {
    return fail("payload_max_rate: must be finite and > 0 [rad/s]");
  }
  if (!std::isfinite(payload_settle) || payload_settle < 0.0) {
    return fail("payload_settle: must be finite and >= 0 [s]");
  }
  return true;
}

int ForceTrace::accepted() const noexcept {
  int n = 0;
  for (ObserverStatus s : status) n += ObserverSampleAccepted(s) ? 1 : 0;
  return n;
}

// --- replay ----------------------------------------------------------------------------------

Status ReplayObserver(const MachineConfig& machine, const DynamicsParams& params,
                      const ReplayOptions& options, const LogCycle& cycle, ForceTrace* out) {
  std::string why;
  if (!options.IsValid(&why)) return Invalid("replay options: " + why);
  const std::string ctx = "cycle " + cycle.id + ": ";
  if (cycle.kind != "dig") {
    return Invalid(ctx + "kind: '" + cycle.kind +
                   "' is not 'dig' (the observer replay estimates the soil force of dig cycles; "
                   "excitation cycles are for identification)");
  }
  XCV_RETURN_IF_ERROR(ValidateCycle(cycle));
  std::unique_ptr<MomentumObserver> obs;
  XCV_RETURN_IF_ERROR(MomentumObserver::Create(machine, params, options.observer, &obs));

  ForceTrace t;
  t.cycle_id = cycle.id;
  t.kind = cycle.kind;
  t.terrain = cycle.terrain;
  t.operator_name = cycle.operator_name;
  t.round = cycle.round;
  const bool logged = options.use_logged_rates && cycle.joint_velocity.rows() > 0;
  t.rates = logged ? RateSource::kJointVelocity : RateSource::kAngleDifferences;
  const LogMatrixX3 rates = logged ? cycle.joint_velocity : AngleDifferenceRates(cycle);

  const std::size_t n = cycle.size();
  const auto rows = static_cast<Eigen::Index>(n);
  t.time = cycle.time;
  t.f_ext.resize(rows, 3);
  t.f_xcv.resize(n);
  t.status.resize(n);
  // Start of the final held stretch: the sample after the last one that moves.
  std::size_t hold_from = 0;
  for (std::size_t k = 0; k < n; ++k) {
    if (rates.row(static_cast<Eigen::Index>(k)).cwiseAbs().maxCoeff() > options.payload_max_rate) {
      hold_from = k + 1;
    }
  }
  const double weigh_from =
      hold_from < n ? cycle.time[hold_from] + options.payload_settle : cycle.time.back() + 1.0;
  PayloadWeigher weigher(options.payload_window, options.payload_max_rate);
  std::vector<double> window_times;

  for (std::size_t k = 0; k < n; ++k) {
    const auto r = static_cast<Eigen::Index>(k);
    const double time = cycle.time[k];
    const Vec3 theta = cycle.joint_angle.row(r).transpose();
    const Vec3 theta_d = rates.row(r).transpose();
    std::array<double, 6> p;
    for (int j = 0; j < 6; ++j) p[static_cast<std::size_t>(j)] = cycle.cylinder_pressure(r, j);
    ObserverStatus st = obs->Update(time, theta, theta_d, p);
    if (st == ObserverStatus::kTimeGap) {
      const ObserverStatus rs = obs->Reset(time, theta, theta_d, p);
      if (!ObserverSampleAccepted(rs)) st = rs;
    }
    t.status[k] = st;
    if (ObserverSampleAccepted(st)) {
      const ObserverOutput& o = obs->output();
      t.f_ext.row(r) = o.f_ext.transpose();
      t.f_xcv[k] = o.f_xcv;
      if (time >= weigh_from && weigher.Add(o, theta, theta_d) == PayloadStatus::kOk) {
        window_times.push_back(time);
      }
    } else {
      t.f_ext.row(r).setConstant(kNaN);
      t.f_xcv[k] = kNaN;
    }
  }
  if (weigher.ready()) {
    t.payload.weighed = true;
    t.payload.mass = weigher.mass();
    t.payload.spread = weigher.spread();
    t.payload.samples = weigher.count();
    t.payload.t_end = window_times.back();
    t.payload.t_begin =
        window_times[window_times.size() - static_cast<std::size_t>(weigher.count())];
  }
  *out = std::move(t);
  return Status::Ok();
}

Status CompareWithTruth(const MachineConfig& machine, const ForceTrace& trace,
                        const LogCycle& cycle, ForceTraceErrors* out) {
  const std::string ctx = "cycle " + cycle.id + ": ";
  const LogTruth& tr = cycle.truth;
  if (tr.soil_force.rows() == 0) return NotFound(ctx + "truth/soil_force: absent");
  const std::size_t n = trace.size();
  if (static_cast<std::size_t>(tr.soil_force.rows()) != n || cycle.size() != n ||
      trace.f_ext.rows() != tr.soil_force.rows() || trace.status.size() != n) {
    return Invalid(ctx + "the trace has " + Str(n) + " samples, the cycle " + Str(cycle.size()));
  }
  const bool has_mass = tr.bucket_soil_mass.size() == n;
  ForceTraceErrors e;
  const auto rows = static_cast<Eigen::Index>(n);
  for (Eigen::Index k = 0; k < rows; ++k)
    e.peak_force = std::max(e.peak_force, tr.soil_force.row(k).norm());
  if (!(e.peak_force > 0.0)) return Invalid(ctx + "truth/soil_force: zero throughout");
  Eigen::Index first = -1, last = -1;
  for (Eigen::Index k = 0; k < rows; ++k) {
    const Vec2 f = tr.soil_force.row(k).transpose();
    const double m = has_mass ? tr.bucket_soil_mass[static_cast<std::size_t>(k)] : 0.0;
    const Vec2 weight(0.0, -m * kGravity);
    if (first < 0 && f.norm() > 0.1 * e.peak_force) first = k;
    if ((f - weight).norm() > 0.05 * e.peak_force) last = k;
  }
  double se = 0.0, sd = 0.0;
  for (Eigen::Index k = std::max<Eigen::Index>(first, 0); first >= 0 && k <= last; ++k) {
    if (!ObserverSampleAccepted(trace.status[static_cast<std::size_t>(k)])) continue;
    const Vec2 f = tr.soil_force.row(k).transpose();
    const Vec2 est = trace.f_ext.row(k).head<2>().transpose();
    se += std::pow(est.norm() - f.norm(), 2);
    ++e.dig_samples;
    if (f.norm() > 0.5 * e.peak_force) {
      const double d = std::abs(
          std::remainder(std::atan2(est.y(), est.x()) - std::atan2(f.y(), f.x()), 2.0 * kPi));
      sd += d * d;
      e.direction_max_deg = std::max(e.direction_max_deg, d * kRad2Deg);
      ++e.direction_samples;
    }
  }
  e.magnitude_rms = std::sqrt(se / std::max(1, e.dig_samples));
  e.magnitude_percent = 100.0 * e.magnitude_rms / e.peak_force;
  e.direction_rms_deg = std::sqrt(sd / std::max(1, e.direction_samples)) * kRad2Deg;
  if (trace.payload.weighed && has_mass) {
    e.has_payload_truth = true;
    e.payload_true = tr.bucket_soil_mass.back();
    e.payload_error = trace.payload.mass - e.payload_true;
    e.payload_percent = machine.bucket.rated_payload > 0.0
                            ? 100.0 * e.payload_error / machine.bucket.rated_payload
                            : 0.0;
  }
  *out = e;
  return Status::Ok();
}

// --- file ------------------------------------------------------------------------------------

Status WriteForceTraces(const std::string& path, const std::vector<ForceTrace>& traces,
                        const ForceTraceProvenance& provenance) {
  if (traces.empty()) return Invalid(path + ": " + kCycles + ": no traces (at least 1 required)");
  std::string why;
  if (!provenance.options.IsValid(&why)) return Invalid(path + ": options: " + why);
  H5Tree tree;
  const ReplayOptions& o = provenance.options;
  tree.SetAttribute("", "format", kForceTraceFormat);
  tree.SetAttribute("", "version", static_cast<long long>(kForceTraceVersion));
  tree.SetAttribute("", "machine", provenance.machine);
  tree.SetAttribute("", "tool", provenance.tool);
  tree.SetAttribute(
      "", "tool_version",
      provenance.tool_version.empty() ? std::string(XCV_VERSION) : provenance.tool_version);
  tree.SetAttribute("", "created", provenance.created.empty() ? UtcNow() : provenance.created);
  tree.SetAttribute("", "dynamics_file", provenance.dynamics_file);
  tree.SetAttribute("", "dynamics_sha256", provenance.dynamics_sha256);
  tree.SetAttribute("", "dynamics_data_digest", provenance.dynamics_data_digest);
  tree.SetAttribute("", "observer_period", o.observer.period);
  tree.SetAttribute("", "observer_max_dt", o.observer.max_dt);
  tree.SetAttribute("", "observer_min_pressure", o.observer.min_pressure);
  tree.SetAttribute("", "observer_max_pressure", o.observer.max_pressure);
  tree.SetAttribute("", "observer_discretisation",
                    std::string(ObserverDiscretisationName(o.observer.discretisation)));
  tree.SetAttribute("", "use_logged_rates", static_cast<long long>(o.use_logged_rates ? 1 : 0));
  tree.SetAttribute("", "payload_window", static_cast<long long>(o.payload_window));
  tree.SetAttribute("", "payload_max_rate", o.payload_max_rate);
  tree.SetAttribute("", "payload_settle", o.payload_settle);
  tree.SetAttribute("", "status_codes", StatusCodeList());
  tree.AddVector("observer_gain", {o.observer.gain(0), o.observer.gain(1), o.observer.gain(2)});
  for (std::size_t i = 0; i < traces.size(); ++i) {
    const ForceTrace& t = traces[i];
    const std::string name = CycleGroupName(i);
    const std::string g = std::string(kCycles) + "/" + name;
    XCV_RETURN_IF_ERROR(ValidateTrace(t, TraceContext(t.cycle_id, name)).WithContext(path));
    tree.SetAttribute(g, "cycle", t.cycle_id);
    tree.SetAttribute(g, "kind", t.kind);
    tree.SetAttribute(g, "terrain", t.terrain);
    tree.SetAttribute(g, "operator", t.operator_name);
    tree.SetAttribute(g, "round", static_cast<long long>(t.round));
    tree.SetAttribute(g, "log", t.log);
    tree.SetAttribute(g, "log_sha256", t.log_sha256);
    tree.SetAttribute(g, "rates", RateSourceName(t.rates));
    tree.SetAttribute(g, "payload_weighed", static_cast<long long>(t.payload.weighed ? 1 : 0));
    tree.SetAttribute(g, "payload_mass", t.payload.mass);
    tree.SetAttribute(g, "payload_spread", t.payload.spread);
    tree.SetAttribute(g, "payload_t_begin", t.payload.t_begin);
    tree.SetAttribute(g, "payload_t_end", t.payload.t_end);
    tree.SetAttribute(g, "payload_samples", static_cast<long long>(t.payload.samples));
    tree.AddVector(g + "/time", t.time);
    tree.AddMatrix(g + "/f_ext", t.f_ext);
    tree.AddVector(g + "/f_xcv", t.f_xcv);
    std::vector<long long> codes(t.status.size());
    for (std::size_t k = 0; k < codes.size(); ++k) codes[k] = static_cast<long long>(t.status[k]);
    tree.AddIntVector(g + "/status", std::move(codes));
  }
  return tree.Write(path);
}

Status ReadForceTraces(const std::string& path, std::vector<ForceTrace>* out,
                       ForceTraceProvenance* provenance) {
  h5::SilenceHdf5Errors silence;
  h5::H5Handle file;
  XCV_RETURN_IF_ERROR(h5::OpenFileForReading(path, &file));
  const hid_t f = file.get();
  std::optional<std::string> found;
  XCV_RETURN_IF_ERROR(
      h5::ReadStringAttribute(f, "format", "format", false, &found).WithContext(path));
  if (!found) {  // a dig log given as the traces said "not_found: format: missing attribute"
    return Status::Error(StatusCode::kUnsupported,
                         path + ": format: missing: not an " + kForceTraceFormat + " file");
  }
  const std::string& format = *found;
  if (format != kForceTraceFormat) {
    return Status::Error(StatusCode::kUnsupported,
                         path + ": format: '" + format + "' is not '" + kForceTraceFormat + "'");
  }
  long long version = 0;
  XCV_RETURN_IF_ERROR(ReqInt(f, "", "version", &version).WithContext(path));
  if (version != kForceTraceVersion) {
    return Status::Error(StatusCode::kUnsupported,
                         path + ": version: " + std::to_string(version) +
                             " is not supported (this reader reads version " +
                             std::to_string(kForceTraceVersion) + ")");
  }
  XCV_RETURN_IF_ERROR(CheckMembers(f, "", {kCycles, "observer_gain"}).WithContext(path));
  ForceTraceProvenance prov;
  XCV_RETURN_IF_ERROR(ReadProvenance(f, &prov).WithContext(path));
  const int exists = h5::LinkExists(f, kCycles);
  if (exists < 0) return h5::IoError(path + ": " + kCycles + ": cannot query group");
  if (exists == 0) return NotFound(path + ": " + kCycles + ": missing group");
  h5::H5Handle cycles = h5::Group(H5Gopen2(f, kCycles, H5P_DEFAULT));
  if (!cycles.valid()) return Invalid(path + ": " + kCycles + ": not a group");
  std::vector<std::string> names;
  XCV_RETURN_IF_ERROR(h5::ListMembers(cycles.get(), kCycles, &names).WithContext(path));
  if (names.empty()) return Invalid(path + ": " + kCycles + ": no traces (at least 1 required)");
  std::vector<ForceTrace> traces(names.size());
  for (std::size_t i = 0; i < names.size(); ++i) {
    XCV_RETURN_IF_ERROR(ReadTrace(cycles.get(), names[i], &traces[i]).WithContext(path));
  }
  *out = std::move(traces);
  if (provenance != nullptr) *provenance = std::move(prov);
  return Status::Ok();
}

// --- the tool's pipeline ---------------------------------------------------------------------

Status RunReplay(const ReplayRequest& req, ReplayResult* result) {
  const double t_start = Seconds();
  const auto say = [&req](const std::string& line) {
    if (req.progress) req.progress(line);
  };
  std::string why;
  if (!req.options.IsValid(&why)) return Invalid("replay options: " + why);
  std::vector<std::string> files;
  XCV_RETURN_IF_ERROR(ExpandLogInputs(req.logs, &files));
  // The two files first: a directory given for one is named as such (read after the output
  // check, --dynamics DIR was "-o: DIR/forces.h5 is inside the log directory DIR").
  MachineConfig machine;
  XCV_RETURN_IF_ERROR(LoadMachineConfig(req.machine_path, &machine));
  DynamicsParams params;
  std::optional<MachineConfig> identified_on;
  XCV_RETURN_IF_ERROR(ReadDynamicsParams(req.dynamics_path, &params, &identified_on));
  XCV_RETURN_IF_ERROR(CheckDynamicsMachine(identified_on, machine).WithContext(req.dynamics_path));
  XCV_RETURN_IF_ERROR(CheckDynamicsParams(params, machine).WithContext(req.dynamics_path));
  std::vector<ToolFile> inputs = {{"--machine", req.machine_path},
                                  {"--dynamics", req.dynamics_path}};
  for (const std::string& log : files) inputs.push_back({"logs", log});
  for (const std::string& log : req.logs) inputs.push_back({"logs", log});  // directories
  XCV_RETURN_IF_ERROR(CheckOutputPaths(inputs, {{"-o", req.output}}));
  if (!req.output.empty()) XCV_RETURN_IF_ERROR(PrepareOutputFile(req.output));
  if (!identified_on) say(req.dynamics_path + ": " + kDynamicsNoMachineNote);  // once accepted
  std::string dyn_bytes;
  XCV_RETURN_IF_ERROR(ReadTextFile(req.dynamics_path, &dyn_bytes));

  ReplayResult res;
  std::vector<std::string> summary;
  DistinctLogs distinct;
  for (const std::string& path : files) {
    LogFileImage file;
    XCV_RETURN_IF_ERROR(InspectLogFile(path, machine, &file));
    XCV_RETURN_IF_ERROR(distinct.Add(file));
    if (!file.machine_config_recorded) say(path + ": " + kMachineNameOnlyNote);
    const std::string& sha = file.sha256;
    const std::vector<LogCycleInfo>& infos = file.cycles;
    const std::string file_name = fs::path(path).filename().string();
    int digs = 0, other = 0;
    for (const LogCycleInfo& info : infos) {
      const std::string name = file_name + ":" + info.id;
      if (info.kind != "dig") {
        res.skipped.push_back(name + " (" + info.kind + ")");
        ++other;
        continue;
      }
      LogCycle cycle;
      XCV_RETURN_IF_ERROR(ReadLogCycle(file, info.id, machine, &cycle));
      ReplayCycleReport rep;
      rep.name = name;
      ForceTrace trace;
      const double t0 = Seconds();
      XCV_RETURN_IF_ERROR(
          ReplayObserver(machine, params, req.options, cycle, &trace).WithContext(path));
      rep.seconds = Seconds() - t0;
      res.replay_seconds += rep.seconds;
      trace.log = path;
      trace.log_sha256 = sha;
      rep.samples = static_cast<int>(trace.size());
      rep.rejected = rep.samples - trace.accepted();
      rep.gaps = static_cast<int>(
          std::count(trace.status.begin(), trace.status.end(), ObserverStatus::kTimeGap));
      // A dig that never touched soil has a truth force of zero: nothing to compare against
      // (it refused the whole batch).
      rep.has_truth =
          cycle.truth.soil_force.rows() > 0 && cycle.truth.soil_force.cwiseAbs().maxCoeff() > 0.0;
      if (rep.has_truth) {
        XCV_RETURN_IF_ERROR(CompareWithTruth(machine, trace, cycle, &rep.errors).WithContext(path));
      }
      std::string line =
          Format("%s: %d samples (%s), %d rejected, %d gaps, %.1f ms", name.c_str(), rep.samples,
                 RateSourceName(trace.rates), rep.rejected, rep.gaps, 1e3 * rep.seconds);
      if (rep.has_truth) {
        line += Format("; vs truth |F| RMS %.1f %% of peak %.0f kN, direction RMS %.1f deg",
                       rep.errors.magnitude_percent, rep.errors.peak_force / 1e3,
                       rep.errors.direction_rms_deg);
      }
      if (trace.payload.weighed) line += Format("; payload %.0f kg", trace.payload.mass);
      say(line);
      res.traces.push_back(std::move(trace));
      res.cycles.push_back(std::move(rep));
      ++digs;
    }
    summary.push_back(Format("%s: %d dig, %d other", path.c_str(), digs, other));
  }
  if (res.traces.empty()) {
    std::string list;
    for (std::size_t i = 0; i < summary.size(); ++i) list += (i ? ", " : "") + summary[i];
    return NotFound("no dig cycles (kind \"dig\") in the logs given (" + list +
                    "): the observer replay estimates the soil force of dig cycles");
  }
  if (!req.output.empty()) {
    ForceTraceProvenance prov = req.provenance;
    prov.machine = machine.name;
    prov.dynamics_file = req.dynamics_path;
    prov.dynamics_sha256 = Sha256Hex(dyn_bytes);
    prov.dynamics_data_digest = params.provenance.data_digest;
    prov.options = req.options;
    XCV_RETURN_IF_ERROR(WriteForceTraces(req.output, res.traces, prov));
    say("wrote " + req.output + " (" + std::to_string(res.traces.size()) + " cycles)");
  }
  res.total_seconds = Seconds() - t_start;
  if (result != nullptr) *result = std::move(res);
  return Status::Ok();
}

}  // namespace xcv::offline
