#include "xcv/machine_config.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <set>
#include <utility>

#include "xcv/dynamics.h"
#include "xcv/kinematics.h"
#include "xcv/types.h"

namespace xcv {

namespace {

// Samples per joint range for the consistency checks (about 0.15 deg apart for 100 deg).
constexpr int kConsistencySamples = 721;
// A cylinder may exceed its stroke by this much at a joint limit (round-off of the figures).
constexpr double kStrokeTolerance = 1e-3;  // [m]
// A cylinder whose moment arm falls below this is treated as not monotonic (joint unobservable
// from the cylinder length, no force transmitted).
constexpr double kMinMomentArm = 1e-3;  // [m/rad]
// The bucket four-bar must keep its transmission angle (guide link vs push link at K) within
// [kMinTransmission, pi - kMinTransmission] so that it never reaches a dead point.
constexpr double kMinTransmission = 10.0 * kPi / 180.0;
constexpr double kToothTolerance = 1e-6;  // [m]

Status Invalid(const std::string& path, const std::string& what) {
  return Status::Error(StatusCode::kInvalidArgument, path + ": " + what);
}

std::string Fmt(const char* format, double v) {
  char buf[48];
  std::snprintf(buf, sizeof(buf), format, v);
  return buf;
}

std::string Deg(double rad) { return Fmt("%.2f", rad * 180.0 / kPi) + " deg"; }

// v in (0, max) [unit]: > 0, and below the plausibility bound `max`.
Status Bounded(double v, double max, const char* unit, const std::string& path) {
  if (!(v > 0.0)) return Invalid(path, "must be > 0");
  if (v < max) return Status::Ok();
  return Invalid(path, "must be < " + Fmt("%g", max) + " " + unit + " (plausibility bound), got " +
                           Fmt("%g", v));
}

// Both coordinates of a point within +-kMachineMaxLength [m].
Status Point(const Vec2& p, const std::string& path) {
  for (int i = 0; i < 2; ++i) {
    if (!(std::abs(p[i]) < kMachineMaxLength)) {
      return Invalid(path + "[" + std::to_string(i) + "]",
                     "must be within +-" + Fmt("%g", kMachineMaxLength) +
                         " m (plausibility bound), got " + Fmt("%g", p[i]));
    }
  }
  return Status::Ok();
}

// Member `key`: a number in (0, max) [unit].
Status GetBounded(const Json& j, const std::string& path, const char* key, double max,
                  const char* unit, double* out) {
  XCV_RETURN_IF_ERROR(GetNumber(j, path, key, out));
  return Bounded(*out, max, unit, FieldPath(path, key));
}

Status GetLength(const Json& j, const std::string& path, const char* key, double* out) {
  return GetBounded(j, path, key, kMachineMaxLength, "m", out);
}

Status GetPoint(const Json& j, const std::string& path, const char* key, Vec2* out) {
  XCV_RETURN_IF_ERROR(GetVec2(j, path, key, out));
  return Point(*out, FieldPath(path, key));
}

Json Vec2Json(const Vec2& v) { return Json::array({v.x(), v.y()}); }

// ----------------------------------------------------------------------------------------------
// Parsing of the sub-objects. Each reads and checks its own fields.

Status ParseJointRange(const Json& j, const std::string& path, JointRange* r) {
  XCV_RETURN_IF_ERROR(CheckKnownKeys(j, path, {"min", "max"}));
  XCV_RETURN_IF_ERROR(GetNumber(j, path, "min", &r->min));
  XCV_RETURN_IF_ERROR(GetNumber(j, path, "max", &r->max));
  if (r->min < -kPi || r->min > kPi) return Invalid(FieldPath(path, "min"), "must be in [-pi, pi]");
  if (r->max < -kPi || r->max > kPi) return Invalid(FieldPath(path, "max"), "must be in [-pi, pi]");
  if (!(r->min < r->max)) return Invalid(path, "min must be < max");
  return Status::Ok();
}

Status ParseCylinder(const Json& j, const std::string& path, bool has_rod_end, CylinderSpec* c) {
  if (has_rod_end) {
    XCV_RETURN_IF_ERROR(CheckKnownKeys(
        j, path, {"count", "bore", "rod", "min_length", "max_length", "base", "rod_end"}));
  } else {
    XCV_RETURN_IF_ERROR(
        CheckKnownKeys(j, path, {"count", "bore", "rod", "min_length", "max_length", "base"}));
  }
  long long count = 0;
  XCV_RETURN_IF_ERROR(GetInt(j, path, "count", &count));
  if (count < 1 || count > 8) return Invalid(FieldPath(path, "count"), "must be in [1, 8]");
  c->count = static_cast<int>(count);
  XCV_RETURN_IF_ERROR(GetLength(j, path, "bore", &c->bore));
  if (!(c->bore < kMachineMaxBore)) {
    return Invalid(FieldPath(path, "bore"), "must be < " + Fmt("%g", kMachineMaxBore) +
                                                " m (plausibility bound: in m, not cm or mm), "
                                                "got " +
                                                Fmt("%g", c->bore));
  }
  XCV_RETURN_IF_ERROR(GetLength(j, path, "rod", &c->rod));
  if (!(c->rod < c->bore)) return Invalid(FieldPath(path, "rod"), "must be < bore");
  XCV_RETURN_IF_ERROR(GetLength(j, path, "min_length", &c->min_length));
  XCV_RETURN_IF_ERROR(GetLength(j, path, "max_length", &c->max_length));
  if (!(c->min_length < c->max_length)) {
    return Invalid(FieldPath(path, "min_length"), "must be < max_length");
  }
  XCV_RETURN_IF_ERROR(GetPoint(j, path, "base", &c->base));
  c->rod_end = Vec2::Zero();
  if (has_rod_end) XCV_RETURN_IF_ERROR(GetPoint(j, path, "rod_end", &c->rod_end));
  return Status::Ok();
}

Status ParseBucket(const Json& j, const std::string& path, BucketSpec* b) {
  XCV_RETURN_IF_ERROR(CheckKnownKeys(
      j, path, {"length", "tooth", "heel", "back", "width", "rated_capacity", "rated_payload"}));
  XCV_RETURN_IF_ERROR(GetLength(j, path, "length", &b->length));
  XCV_RETURN_IF_ERROR(GetVec2(j, path, "tooth", &b->tooth));
  if ((b->tooth - Vec2(b->length, 0.0)).norm() > kToothTolerance) {
    return Invalid(FieldPath(path, "tooth"),
                   "must be the tooth tip (bucket.length, 0) in the bucket frame");
  }
  XCV_RETURN_IF_ERROR(GetPoint(j, path, "heel", &b->heel));
  XCV_RETURN_IF_ERROR(GetPoint(j, path, "back", &b->back));
  const Vec2 e1 = b->heel - b->tooth, e2 = b->back - b->tooth;
  const double area = 0.5 * std::abs(e1.x() * e2.y() - e1.y() * e2.x());
  if (!(area > 1e-3)) {
    return Invalid(path, "collision triangle (tooth, heel, back) is degenerate (area " +
                             Fmt("%.5f", area) + " m^2)");
  }
  XCV_RETURN_IF_ERROR(GetLength(j, path, "width", &b->width));
  XCV_RETURN_IF_ERROR(
      GetBounded(j, path, "rated_capacity", kMachineMaxVolume, "m^3", &b->rated_capacity));
  XCV_RETURN_IF_ERROR(
      GetBounded(j, path, "rated_payload", kMachineMaxMass, "kg", &b->rated_payload));
  const double density = b->rated_payload / b->rated_capacity;
  if (!(density >= kMachineMinPayloadDensity && density <= kMachineMaxPayloadDensity)) {
    return Invalid(FieldPath(path, "rated_payload"),
                   Fmt("%g", b->rated_payload) + " kg in " + Fmt("%g", b->rated_capacity) +
                       " m^3 is " + Fmt("%g", density) + " kg/m^3, no soil's density (" +
                       Fmt("%g", kMachineMinPayloadDensity) + " to " +
                       Fmt("%g", kMachineMaxPayloadDensity) +
                       " kg/m^3; plausibility bound: rated_payload in kg, rated_capacity in m^3)");
  }
  return Status::Ok();
}

Status ParseLinkage(const Json& j, const std::string& path, BucketLinkage* l) {
  XCV_RETURN_IF_ERROR(CheckKnownKeys(
      j, path, {"guide_pivot", "guide_length", "push_pin", "push_length", "branch"}));
  XCV_RETURN_IF_ERROR(GetPoint(j, path, "guide_pivot", &l->guide_pivot));
  XCV_RETURN_IF_ERROR(GetLength(j, path, "guide_length", &l->guide_length));
  XCV_RETURN_IF_ERROR(GetPoint(j, path, "push_pin", &l->push_pin));
  if (!(l->push_pin.norm() > 0.0)) {
    return Invalid(FieldPath(path, "push_pin"), "must not coincide with the bucket pivot");
  }
  XCV_RETURN_IF_ERROR(GetLength(j, path, "push_length", &l->push_length));
  long long branch = 0;
  XCV_RETURN_IF_ERROR(GetInt(j, path, "branch", &branch));
  if (branch != 1 && branch != -1) return Invalid(FieldPath(path, "branch"), "must be 1 or -1");
  l->branch = static_cast<int>(branch);
  return Status::Ok();
}

Status ParseLinkMass(const Json& j, const std::string& path, LinkMass* m) {
  XCV_RETURN_IF_ERROR(CheckKnownKeys(j, path, {"mass", "com", "inertia"}));
  XCV_RETURN_IF_ERROR(GetBounded(j, path, "mass", kMachineMaxMass, "kg", &m->mass));
  XCV_RETURN_IF_ERROR(GetPoint(j, path, "com", &m->com));
  return GetBounded(j, path, "inertia", kMachineMaxInertia, "kg m^2", &m->inertia);
}

// Numeric leaves of `j`: numbers and arrays of numbers, by dotted path.
void CollectNumericLeaves(const Json& j, const std::string& path, std::set<std::string>* out) {
  if (j.is_number()) {
    out->insert(path);
  } else if (j.is_array()) {
    bool all_numbers = !j.empty();
    for (const Json& e : j) all_numbers = all_numbers && e.is_number();
    if (all_numbers) out->insert(path);
  } else if (j.is_object()) {
    for (auto it = j.begin(); it != j.end(); ++it) {
      CollectNumericLeaves(it.value(), FieldPath(path, it.key()), out);
    }
  }
}

Status ParseSources(const Json& root, const MachineConfig& c,
                    std::map<std::string, std::string>* out) {
  out->clear();
  if (!root.contains("sources")) return Status::Ok();
  const Json* sources = nullptr;
  XCV_RETURN_IF_ERROR(GetObject(root, "", "sources", &sources));
  std::set<std::string> leaves;
  CollectNumericLeaves(MachineConfigToJson(c), "", &leaves);
  for (auto it = sources->begin(); it != sources->end(); ++it) {
    const std::string where = FieldPath("sources", it.key());
    if (leaves.count(it.key()) == 0) return Invalid(where, "names no numeric field of the config");
    std::string text;
    XCV_RETURN_IF_ERROR(GetString(*sources, "sources", it.key().c_str(), &text));
    if (text.rfind("spec:", 0) != 0 && text.rfind("assumption:", 0) != 0) {
      return Invalid(where, "must start with \"spec:\" or \"assumption:\"");
    }
    (*out)[it.key()] = text;
  }
  return Status::Ok();
}

// ----------------------------------------------------------------------------------------------
// Checks that need the kinematics: strokes, monotonic cylinder lengths, four-bar closure.

Status CheckConsistency(const MachineConfig& c) {
  const Kinematics kin(c);
  const JointRange ranges[3] = {c.joint_limits.boom, c.joint_limits.arm, c.joint_limits.bucket};
  const CylinderSpec* cyl[3] = {&c.boom_cylinder, &c.arm_cylinder, &c.bucket_cylinder};
  const char* joint[3] = {"boom", "arm", "bucket"};
  const char* cyl_name[3] = {"boom_cylinder", "arm_cylinder", "bucket_cylinder"};
  Vec3 mid;
  for (int i = 0; i < 3; ++i) mid(i) = 0.5 * (ranges[i].min + ranges[i].max);

  if (c.joint_limits.arm.min * c.joint_limits.arm.max <= 0.0) {
    return Invalid("joint_limits.arm",
                   "range must not contain 0 (straight arm: singular, inverse kinematics branch "
                   "ambiguous)");
  }
  // Three passes per joint so that the most basic failure is reported: the linkage must close
  // (and stay away from a dead point), then the cylinder must stay in its stroke, then its
  // length must be strictly monotonic.
  for (int i = 0; i < 3; ++i) {
    const std::string where = FieldPath("joint_limits", joint[i]);
    for (int pass = 0; pass < 3; ++pass) {
      double first_sign = 0.0;
      for (int s = 0; s < kConsistencySamples; ++s) {
        const double t = static_cast<double>(s) / static_cast<double>(kConsistencySamples - 1);
        Vec3 rel = mid;
        rel(i) = ranges[i].min + t * (ranges[i].max - ranges[i].min);
        const Vec3 theta = kin.Absolute(rel);
        const auto at = [&] { return " at " + std::string(joint[i]) + " = " + Deg(rel(i)); };
        const double len = kin.CylinderLengths(theta)(i);
        if (pass == 0) {
          if (!std::isfinite(len)) {
            return Invalid(where, "the bucket four-bar has no real solution" + at());
          }
          if (i != 2) continue;
          const FrontPoints p = kin.Pivots(theta);
          const Vec2 g = p.arm_pivot + Rot2(theta.y()) * c.bucket_linkage.guide_pivot;
          const Vec2 a = p.linkage_joint - g, b = p.linkage_joint - p.push_pin;
          const double sin_mu = (a.x() * b.y() - a.y() * b.x()) / (a.norm() * b.norm());
          if (!(std::abs(sin_mu) >= std::sin(kMinTransmission))) {
            return Invalid(where, "the bucket four-bar is near a dead point" + at() +
                                      " (transmission angle " +
                                      Deg(std::asin(std::min(1.0, std::abs(sin_mu)))) +
                                      ", minimum " + Deg(kMinTransmission) + ")");
          }
        } else if (pass == 1) {
          if (len < cyl[i]->min_length - kStrokeTolerance ||
              len > cyl[i]->max_length + kStrokeTolerance) {
            return Invalid(where, std::string(cyl_name[i]) + " length " + Fmt("%.4f", len) + " m" +
                                      at() + " is outside its stroke [" +
                                      Fmt("%.4f", cyl[i]->min_length) + ", " +
                                      Fmt("%.4f", cyl[i]->max_length) + "] m");
          }
        } else {
          const double m = kin.MomentArms(theta)(i);
          const double sign = m < 0.0 ? -1.0 : 1.0;
          if (s == 0) first_sign = sign;
          if (!(std::abs(m) >= kMinMomentArm) || sign != first_sign) {
            return Invalid(where, std::string(cyl_name[i]) +
                                      " length is not strictly monotonic over the range" + at() +
                                      " (moment arm " + Fmt("%.4f", m) +
                                      " m/rad): the joint angle cannot be recovered from it");
          }
        }
      }
    }
  }
  return Status::Ok();
}

Status ParseImpl(const Json& j, MachineConfig* c) {
  if (!j.is_object()) return Invalid("root", "expected an object");
  // Another xcv file given for the machine config (a model, a dynamics file) says what it is;
  // it was "digest: unknown field" or "arm_length: unknown field".
  if (const auto f = j.find("format"); f != j.end() && f->is_string()) {
    const std::string format = f->get<std::string>();
    return Invalid("format", "\"" + format + "\": this is an " + format +
                                 " file, not a machine config");
  }
  XCV_RETURN_IF_ERROR(CheckKnownKeys(
      j, "",
      {"name", "boom", "arm", "bucket", "joint_limits", "boom_cylinder", "arm_cylinder",
       "bucket_cylinder", "bucket_linkage", "hydraulics", "mass_priors", "sources"}));
  XCV_RETURN_IF_ERROR(GetString(j, "", "name", &c->name));
  if (c->name.empty()) return Invalid("name", "must not be empty");
  // A name goes into every log's root attributes (HDF5 compact attributes hold 64 KiB) and the
  // firmware header.
  if (c->name.size() > kMaxMachineNameBytes) {
    return Invalid("name", "longer than " + std::to_string(kMaxMachineNameBytes) + " bytes");
  }

  const Json* o = nullptr;
  XCV_RETURN_IF_ERROR(GetObject(j, "", "boom", &o));
  XCV_RETURN_IF_ERROR(CheckKnownKeys(*o, "boom", {"foot_pivot", "length"}));
  XCV_RETURN_IF_ERROR(GetPoint(*o, "boom", "foot_pivot", &c->boom_foot));
  XCV_RETURN_IF_ERROR(GetLength(*o, "boom", "length", &c->boom_length));

  XCV_RETURN_IF_ERROR(GetObject(j, "", "arm", &o));
  XCV_RETURN_IF_ERROR(CheckKnownKeys(*o, "arm", {"length"}));
  XCV_RETURN_IF_ERROR(GetLength(*o, "arm", "length", &c->arm_length));

  XCV_RETURN_IF_ERROR(GetObject(j, "", "bucket", &o));
  XCV_RETURN_IF_ERROR(ParseBucket(*o, "bucket", &c->bucket));

  XCV_RETURN_IF_ERROR(GetObject(j, "", "joint_limits", &o));
  XCV_RETURN_IF_ERROR(CheckKnownKeys(*o, "joint_limits", {"boom", "arm", "bucket"}));
  const Json* r = nullptr;
  XCV_RETURN_IF_ERROR(GetObject(*o, "joint_limits", "boom", &r));
  XCV_RETURN_IF_ERROR(ParseJointRange(*r, "joint_limits.boom", &c->joint_limits.boom));
  XCV_RETURN_IF_ERROR(GetObject(*o, "joint_limits", "arm", &r));
  XCV_RETURN_IF_ERROR(ParseJointRange(*r, "joint_limits.arm", &c->joint_limits.arm));
  XCV_RETURN_IF_ERROR(GetObject(*o, "joint_limits", "bucket", &r));
  XCV_RETURN_IF_ERROR(ParseJointRange(*r, "joint_limits.bucket", &c->joint_limits.bucket));

  XCV_RETURN_IF_ERROR(GetObject(j, "", "boom_cylinder", &o));
  XCV_RETURN_IF_ERROR(ParseCylinder(*o, "boom_cylinder", true, &c->boom_cylinder));
  XCV_RETURN_IF_ERROR(GetObject(j, "", "arm_cylinder", &o));
  XCV_RETURN_IF_ERROR(ParseCylinder(*o, "arm_cylinder", true, &c->arm_cylinder));
  XCV_RETURN_IF_ERROR(GetObject(j, "", "bucket_cylinder", &o));
  XCV_RETURN_IF_ERROR(ParseCylinder(*o, "bucket_cylinder", false, &c->bucket_cylinder));

  XCV_RETURN_IF_ERROR(GetObject(j, "", "bucket_linkage", &o));
  XCV_RETURN_IF_ERROR(ParseLinkage(*o, "bucket_linkage", &c->bucket_linkage));

  XCV_RETURN_IF_ERROR(GetObject(j, "", "hydraulics", &o));
  XCV_RETURN_IF_ERROR(CheckKnownKeys(*o, "hydraulics", {"main_relief_pressure", "tank_pressure"}));
  Hydraulics& h = c->hydraulics;
  XCV_RETURN_IF_ERROR(GetBounded(*o, "hydraulics", "main_relief_pressure", kMachineMaxPressure,
                                 "Pa", &h.main_relief_pressure));
  if (!(h.main_relief_pressure >= kMachineMinReliefPressure)) {
    return Invalid("hydraulics.main_relief_pressure",
                   "must be >= " + Fmt("%g", kMachineMinReliefPressure) +
                       " Pa (plausibility bound: in Pa, not bar, kPa or MPa), got " +
                       Fmt("%g", h.main_relief_pressure));
  }
  XCV_RETURN_IF_ERROR(GetNumber(*o, "hydraulics", "tank_pressure", &h.tank_pressure));
  if (!(h.tank_pressure >= 0.0)) return Invalid("hydraulics.tank_pressure", "must be >= 0");
  if (!(h.tank_pressure < h.main_relief_pressure)) {
    return Invalid("hydraulics.tank_pressure", "must be < main_relief_pressure");
  }

  XCV_RETURN_IF_ERROR(GetObject(j, "", "mass_priors", &o));
  XCV_RETURN_IF_ERROR(CheckKnownKeys(*o, "mass_priors", {"boom", "arm", "bucket"}));
  XCV_RETURN_IF_ERROR(GetObject(*o, "mass_priors", "boom", &r));
  XCV_RETURN_IF_ERROR(ParseLinkMass(*r, "mass_priors.boom", &c->mass_priors.boom));
  XCV_RETURN_IF_ERROR(GetObject(*o, "mass_priors", "arm", &r));
  XCV_RETURN_IF_ERROR(ParseLinkMass(*r, "mass_priors.arm", &c->mass_priors.arm));
  XCV_RETURN_IF_ERROR(GetObject(*o, "mass_priors", "bucket", &r));
  XCV_RETURN_IF_ERROR(ParseLinkMass(*r, "mass_priors.bucket", &c->mass_priors.bucket));
  // Each prior within its bounds can still fold into base parameters beyond the dynamics'
  // (1e6 kg at 90 m): identification and xcv-model build start from them.
  std::string why;
  if (!DynamicsParamsFromPriors(*c).IsValid(&why)) {
    return Invalid("mass_priors",
                   "the base parameters of the priors are not valid dynamics: " + why);
  }

  XCV_RETURN_IF_ERROR(CheckConsistency(*c));
  return ParseSources(j, *c, &c->sources);
}

bool Equal(const JointRange& a, const JointRange& b) { return a.min == b.min && a.max == b.max; }

bool Equal(const CylinderSpec& a, const CylinderSpec& b) {
  return a.count == b.count && a.bore == b.bore && a.rod == b.rod && a.min_length == b.min_length &&
         a.max_length == b.max_length && a.base == b.base && a.rod_end == b.rod_end;
}

bool Equal(const LinkMass& a, const LinkMass& b) {
  return a.mass == b.mass && a.com == b.com && a.inertia == b.inertia;
}

Json CylinderJson(const CylinderSpec& c, bool has_rod_end) {
  Json j = Json::object();
  j["count"] = c.count;
  j["bore"] = c.bore;
  j["rod"] = c.rod;
  j["min_length"] = c.min_length;
  j["max_length"] = c.max_length;
  j["base"] = Vec2Json(c.base);
  if (has_rod_end) j["rod_end"] = Vec2Json(c.rod_end);
  return j;
}

Json RangeJson(const JointRange& r) {
  Json j = Json::object();
  j["min"] = r.min;
  j["max"] = r.max;
  return j;
}

Json MassJson(const LinkMass& m) {
  Json j = Json::object();
  j["mass"] = m.mass;
  j["com"] = Vec2Json(m.com);
  j["inertia"] = m.inertia;
  return j;
}

}  // namespace

double CylinderSpec::HeadArea() const noexcept {
  return static_cast<double>(count) * 0.25 * kPi * bore * bore;
}

double CylinderSpec::RodArea() const noexcept {
  return static_cast<double>(count) * 0.25 * kPi * (bore * bore - rod * rod);
}

bool operator==(const MachineConfig& a, const MachineConfig& b) noexcept {
  const BucketSpec &ba = a.bucket, &bb = b.bucket;
  const BucketLinkage &la = a.bucket_linkage, &lb = b.bucket_linkage;
  return a.name == b.name && a.boom_foot == b.boom_foot && a.boom_length == b.boom_length &&
         a.arm_length == b.arm_length && ba.length == bb.length && ba.tooth == bb.tooth &&
         ba.heel == bb.heel && ba.back == bb.back && ba.width == bb.width &&
         ba.rated_capacity == bb.rated_capacity && ba.rated_payload == bb.rated_payload &&
         Equal(a.joint_limits.boom, b.joint_limits.boom) &&
         Equal(a.joint_limits.arm, b.joint_limits.arm) &&
         Equal(a.joint_limits.bucket, b.joint_limits.bucket) &&
         Equal(a.boom_cylinder, b.boom_cylinder) && Equal(a.arm_cylinder, b.arm_cylinder) &&
         Equal(a.bucket_cylinder, b.bucket_cylinder) && la.guide_pivot == lb.guide_pivot &&
         la.guide_length == lb.guide_length && la.push_pin == lb.push_pin &&
         la.push_length == lb.push_length && la.branch == lb.branch &&
         a.hydraulics.main_relief_pressure == b.hydraulics.main_relief_pressure &&
         a.hydraulics.tank_pressure == b.hydraulics.tank_pressure &&
         Equal(a.mass_priors.boom, b.mass_priors.boom) &&
         Equal(a.mass_priors.arm, b.mass_priors.arm) &&
         Equal(a.mass_priors.bucket, b.mass_priors.bucket) && a.sources == b.sources;
}

Status ParseMachineConfig(const Json& j, const std::string& source, MachineConfig* out) {
  MachineConfig c;
  const Status s = ParseImpl(j, &c);
  if (!s.ok()) return s.WithContext(source);
  *out = std::move(c);
  return Status::Ok();
}

Json MachineConfigToJson(const MachineConfig& c) {
  Json j = Json::object();
  j["name"] = c.name;
  j["boom"] = Json::object();
  j["boom"]["foot_pivot"] = Vec2Json(c.boom_foot);
  j["boom"]["length"] = c.boom_length;
  j["arm"] = Json::object();
  j["arm"]["length"] = c.arm_length;
  Json b = Json::object();
  b["length"] = c.bucket.length;
  b["tooth"] = Vec2Json(c.bucket.tooth);
  b["heel"] = Vec2Json(c.bucket.heel);
  b["back"] = Vec2Json(c.bucket.back);
  b["width"] = c.bucket.width;
  b["rated_capacity"] = c.bucket.rated_capacity;
  b["rated_payload"] = c.bucket.rated_payload;
  j["bucket"] = b;
  Json lim = Json::object();
  lim["boom"] = RangeJson(c.joint_limits.boom);
  lim["arm"] = RangeJson(c.joint_limits.arm);
  lim["bucket"] = RangeJson(c.joint_limits.bucket);
  j["joint_limits"] = lim;
  j["boom_cylinder"] = CylinderJson(c.boom_cylinder, true);
  j["arm_cylinder"] = CylinderJson(c.arm_cylinder, true);
  j["bucket_cylinder"] = CylinderJson(c.bucket_cylinder, false);
  Json l = Json::object();
  l["guide_pivot"] = Vec2Json(c.bucket_linkage.guide_pivot);
  l["guide_length"] = c.bucket_linkage.guide_length;
  l["push_pin"] = Vec2Json(c.bucket_linkage.push_pin);
  l["push_length"] = c.bucket_linkage.push_length;
  l["branch"] = c.bucket_linkage.branch;
  j["bucket_linkage"] = l;
  Json h = Json::object();
  h["main_relief_pressure"] = c.hydraulics.main_relief_pressure;
  h["tank_pressure"] = c.hydraulics.tank_pressure;
  j["hydraulics"] = h;
  Json m = Json::object();
  m["boom"] = MassJson(c.mass_priors.boom);
  m["arm"] = MassJson(c.mass_priors.arm);
  m["bucket"] = MassJson(c.mass_priors.bucket);
  j["mass_priors"] = m;
  if (!c.sources.empty()) {
    Json s = Json::object();
    for (const auto& kv : c.sources) s[kv.first] = kv.second;
    j["sources"] = s;
  }
  return j;
}

}  // namespace xcv
