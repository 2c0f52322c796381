#include "xcv/sim/front_model.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <sstream>

#include "xcv/types.h"

namespace xcv::sim {

namespace {


double Angle(const Vec2& v) noexcept { return std::atan2(v.y(), v.x()); }

// Representative of angle `a` within pi of `ref`.
double Near(double a, double ref) noexcept { return ref + std::remainder(a - ref, 2.0 * kPi); }

bool Finite(double v) { return std::isfinite(v); }

// Round-trip formatting of doubles, so the model geometry is the config's to the last bit.
std::string Num(double v) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.17g", v);
  return buf;
}

std::string Vec(const Vec2& v) { return Num(v.x()) + " " + Num(v.y()) + " 0"; }

std::string Euler(double angle) { return "0 0 " + Num(angle); }

// Linkage hinge angles (guide: G -> K in the arm frame, push: H -> K in the bucket frame) for
// absolute angles theta. False if the four-bar does not close.
bool LinkageAngles(const Kinematics& kin, const Vec3& theta, double* guide, double* push) {
  const FrontPoints p = kin.Pivots(theta);
  if (!std::isfinite(p.linkage_joint.x()) || !std::isfinite(p.push_pin.x())) return false;
  const MachineConfig& c = kin.config();
  const Vec2 k_arm = Rot2(-theta.y()) * (p.linkage_joint - p.arm_pivot);
  const Vec2 k_bucket = Rot2(-theta.z()) * (p.linkage_joint - p.bucket_pivot);
  *guide = Angle(k_arm - c.bucket_linkage.guide_pivot);
  *push = Angle(k_bucket - c.bucket_linkage.push_pin);
  return true;
}

struct BarMass {
  double mass = 0.0;
  Vec2 com = Vec2::Zero();  // in the frame the caller chose
  double inertia = 0.0;     // about the COM
};

}  // namespace

bool FrontModelOptions::IsValid(std::string* why) const {
  auto fail = [why](const char* msg) {
    if (why != nullptr) *why = msg;
    return false;
  };
  if (!Finite(timestep) || !(timestep > 0.0) || timestep > 0.01) {
    return fail("timestep: must be in (0, 0.01] s");
  }
  if (!Finite(joint_damping) || joint_damping < 0.0) return fail("joint_damping: must be >= 0");
  if (!Finite(linkage_damping) || linkage_damping < 0.0) {
    return fail("linkage_damping: must be >= 0");
  }
  if (!Finite(linkage_mass_fraction) || !(linkage_mass_fraction >= 1e-4) ||
      linkage_mass_fraction > 0.3) {
    return fail("linkage_mass_fraction: must be in [1e-4, 0.3]");
  }
  if (!Finite(linkage_timeconst) || linkage_timeconst < 2.0 * timestep) {
    return fail("linkage_timeconst: must be >= 2 * timestep");
  }
  return true;
}

FrontReference FrontReferencePose(const MachineConfig& config) {
  const JointLimits& l = config.joint_limits;
  FrontReference ref;
  ref.rel = Vec3(0.5 * (l.boom.min + l.boom.max), 0.5 * (l.arm.min + l.arm.max),
                 0.5 * (l.bucket.min + l.bucket.max));
  const Kinematics kin(config);
  if (!LinkageAngles(kin, kin.Absolute(ref.rel), &ref.guide, &ref.push)) {
    ref.guide = ref.push = std::nan("");
  }
  return ref;
}

Status FrontMjcf(const MachineConfig& config, const FrontModelOptions& options, std::string* xml) {
  std::string why;
  if (!options.IsValid(&why)) {
    return Status::Error(StatusCode::kInvalidArgument, "FrontModelOptions: " + why);
  }
  const FrontReference ref = FrontReferencePose(config);
  if (!std::isfinite(ref.guide) || !std::isfinite(ref.push)) {
    return Status::Error(StatusCode::kInvalidArgument,
                         "machine config: bucket_linkage: the four-bar does not close at the "
                         "middle of the joint limits");
  }
  const MachineConfig& c = config;
  const BucketLinkage& bl = c.bucket_linkage;
  const double lg = bl.guide_length, lp = bl.push_length;

  // Split the bucket prior (which includes the linkage) into bucket body + two slender links,
  // preserving mass, COM and inertia about the COM in the reference pose (bucket frame).
  const LinkMass& prior = c.mass_priors.bucket;
  const double rel3 = ref.rel.z();
  const Vec2 p3_arm(c.arm_length, 0.0);
  BarMass guide, push;
  guide.mass = push.mass = 0.5 * options.linkage_mass_fraction * prior.mass;
  guide.inertia = guide.mass * lg * lg / 12.0;
  push.inertia = push.mass * lp * lp / 12.0;
  const Vec2 g_bucket = Rot2(-rel3) * (bl.guide_pivot - p3_arm);
  guide.com = g_bucket + Rot2(ref.guide - rel3) * Vec2(0.5 * lg, 0.0);
  push.com = bl.push_pin + Rot2(ref.push) * Vec2(0.5 * lp, 0.0);
  BarMass body;
  body.mass = prior.mass - guide.mass - push.mass;
  body.com = (prior.mass * prior.com - guide.mass * guide.com - push.mass * push.com) / body.mass;
  body.inertia = prior.inertia - body.mass * (body.com - prior.com).squaredNorm() - guide.inertia -
                 guide.mass * (guide.com - prior.com).squaredNorm() - push.inertia -
                 push.mass * (push.com - prior.com).squaredNorm();
  if (!(body.inertia > 0.01 * prior.inertia)) {
    return Status::Error(StatusCode::kInvalidArgument,
                         "FrontModelOptions: linkage_mass_fraction: the links' share of "
                         "mass_priors.bucket.inertia leaves the bucket body none");
  }

  auto inertial = [](const Vec2& com, double mass, double izz) {
    // Planar model: only izz matters; ixx = iyy = izz satisfies the triangle inequality.
    return "<inertial pos=\"" + Vec(com) + "\" mass=\"" + Num(mass) + "\" diaginertia=\"" +
           Num(izz) + " " + Num(izz) + " " + Num(izz) + "\"/>";
  };
  auto hinge = [&](const char* name, double ref_angle, double damping, const JointRange* range) {
    std::string s = std::string("<joint name=\"") + name +
                    "\" type=\"hinge\" axis=\"0 0 1\" ref=\"" + Num(ref_angle) + "\" damping=\"" +
                    Num(damping) + "\"";
    if (range != nullptr && options.joint_limits) {
      // Stiff stops (the cylinder's end cushion): 4 ms time constant, impedance up to 0.99.
      s += " limited=\"true\" range=\"" + Num(range->min) + " " + Num(range->max) +
           "\" solreflimit=\"" + Num(std::max(0.004, 2.0 * options.timestep)) +
           " 1\" solimplimit=\"0.95 0.99 0.001 0.5 2\"";
    } else {
      s += " limited=\"false\"";
    }
    return s + "/>";
  };
  auto site = [](const char* name, const Vec2& pos) {
    return std::string("<site name=\"") + name + "\" pos=\"" + Vec(pos) + "\"/>";
  };
  // Visual-only capsule between two points of a body (no mass, no contact).
  auto bar = [](const Vec2& a, const Vec2& b, double radius) {
    return "<geom type=\"capsule\" fromto=\"" + Vec(a) + " " + Vec(b) + "\" size=\"" + Num(radius) +
           "\" mass=\"0\" contype=\"0\" conaffinity=\"0\" group=\"1\"/>";
  };

  const Vec2 zero = Vec2::Zero();
  std::ostringstream x;
  x << "<mujoco model=\"xcv_front\">\n"
    << "  <compiler angle=\"radian\" inertiafromgeom=\"false\"/>\n"
    << "  <option timestep=\"" << Num(options.timestep)
    << "\" gravity=\"0 -9.81 0\" integrator=\"Euler\" solver=\"Newton\" jacobian=\"dense\""
    << " iterations=\"50\" tolerance=\"1e-12\">\n"
    << "    <flag contact=\"disable\"/>\n"
    << "  </option>\n"
    << "  <worldbody>\n"
    << "    " << site("boom_cylinder_base", c.boom_cylinder.base) << "\n"
    << "    " << bar(Vec2(c.boom_foot.x(), 0.0), c.boom_foot, 0.4) << "\n"
    << "    <body name=\"boom\" pos=\"" << Vec(c.boom_foot) << "\" euler=\"" << Euler(ref.rel.x())
    << "\">\n"
    << "      " << hinge("boom", ref.rel.x(), options.joint_damping, &c.joint_limits.boom) << "\n"
    << "      "
    << inertial(c.mass_priors.boom.com, c.mass_priors.boom.mass, c.mass_priors.boom.inertia) << "\n"
    << "      " << bar(zero, Vec2(c.boom_length, 0.0), 0.25) << "\n"
    << "      " << site("boom_cylinder_rod", c.boom_cylinder.rod_end) << "\n"
    << "      " << site("arm_cylinder_base", c.arm_cylinder.base) << "\n"
    << "      " << site("arm_pivot", Vec2(c.boom_length, 0.0)) << "\n"
    << "      <body name=\"arm\" pos=\"" << Vec(Vec2(c.boom_length, 0.0)) << "\" euler=\""
    << Euler(ref.rel.y()) << "\">\n"
    << "        " << hinge("arm", ref.rel.y(), options.joint_damping, &c.joint_limits.arm) << "\n"
    << "        "
    << inertial(c.mass_priors.arm.com, c.mass_priors.arm.mass, c.mass_priors.arm.inertia) << "\n"
    << "        " << bar(c.arm_cylinder.rod_end, p3_arm, 0.18) << "\n"
    << "        " << site("arm_cylinder_rod", c.arm_cylinder.rod_end) << "\n"
    << "        " << site("bucket_cylinder_base", c.bucket_cylinder.base) << "\n"
    << "        " << site("bucket_pivot", p3_arm) << "\n"
    << "        <body name=\"guide_link\" pos=\"" << Vec(bl.guide_pivot) << "\" euler=\""
    << Euler(ref.guide) << "\">\n"
    << "          " << hinge("guide_link", ref.guide, options.linkage_damping, nullptr) << "\n"
    << "          " << inertial(Vec2(0.5 * lg, 0.0), guide.mass, guide.inertia) << "\n"
    << "          " << bar(zero, Vec2(lg, 0.0), 0.05) << "\n"
    << "          " << site("linkage_joint", Vec2(lg, 0.0)) << "\n"
    << "          " << site("bucket_cylinder_rod", Vec2(lg, 0.0)) << "\n"
    << "        </body>\n"
    << "        <body name=\"bucket\" pos=\"" << Vec(p3_arm) << "\" euler=\"" << Euler(rel3)
    << "\">\n"
    << "          " << hinge("bucket", rel3, options.joint_damping, &c.joint_limits.bucket) << "\n"
    << "          " << inertial(body.com, body.mass, body.inertia) << "\n"
    << "          " << bar(zero, c.bucket.tooth, 0.06) << "\n"
    << "          " << bar(c.bucket.tooth, c.bucket.heel, 0.06) << "\n"
    << "          " << bar(c.bucket.heel, c.bucket.back, 0.06) << "\n"
    << "          " << bar(c.bucket.back, zero, 0.06) << "\n"
    << "          " << site("tooth", c.bucket.tooth) << "\n"
    << "          " << site("heel", c.bucket.heel) << "\n"
    << "          " << site("back", c.bucket.back) << "\n"
    << "          " << site("push_pin", bl.push_pin) << "\n"
    << "          <body name=\"push_link\" pos=\"" << Vec(bl.push_pin) << "\" euler=\""
    << Euler(ref.push) << "\">\n"
    << "            " << hinge("push_link", ref.push, options.linkage_damping, nullptr) << "\n"
    << "            " << inertial(Vec2(0.5 * lp, 0.0), push.mass, push.inertia) << "\n"
    << "            " << bar(zero, Vec2(lp, 0.0), 0.05) << "\n"
    << "            " << site("linkage_joint_push", Vec2(lp, 0.0)) << "\n"
    << "          </body>\n"
    << "        </body>\n"
    << "      </body>\n"
    << "    </body>\n"
    << "  </worldbody>\n"
    << "  <equality>\n"
    // The anchor is K in the guide link's frame; MuJoCo finds it in the push link's frame from
    // the reference pose, where the loop is assembled.
    << "    <connect name=\"linkage\" body1=\"guide_link\" body2=\"push_link\" anchor=\""
    << Vec(Vec2(lg, 0.0)) << "\" solref=\"" << Num(options.linkage_timeconst)
    << " 1\" solimp=\"0.9999 0.9999 0.001 0.5 2\"/>\n"
    << "  </equality>\n"
    << "  <tendon>\n";
  const char* names[3] = {"boom_cylinder", "arm_cylinder", "bucket_cylinder"};
  for (const char* n : names) {
    x << "    <spatial name=\"" << n << "\"><site site=\"" << n << "_base\"/><site site=\"" << n
      << "_rod\"/></spatial>\n";
  }
  x << "  </tendon>\n  <actuator>\n";
  for (const char* n : names) {
    x << "    <motor name=\"" << n << "\" tendon=\"" << n
      << "\" gear=\"1\" ctrllimited=\"false\"/>\n";
  }
  x << "  </actuator>\n</mujoco>\n";
  *xml = x.str();
  return Status::Ok();
}

std::string FrontMjcf(const MachineConfig& config, const FrontModelOptions& options) {
  std::string xml;
  if (!FrontMjcf(config, options, &xml).ok()) xml.clear();
  return xml;
}

Status LoadMjcf(const std::string& xml, MjModelPtr* out) {
  // mjVFS holds fixed arrays of file names (megabytes): keep it off the stack.
  std::unique_ptr<mjVFS> vfs(new mjVFS);
  mj_defaultVFS(vfs.get());
  const char* name = "xcv_front.xml";
  const int size = static_cast<int>(xml.size());
  if (mj_makeEmptyFileVFS(vfs.get(), name, size + 1) != 0) {
    return Status::Error(StatusCode::kIoError, "LoadMjcf: cannot create the virtual file");
  }
  const int index = mj_findFileVFS(vfs.get(), name);
  if (index < 0) {
    mj_deleteVFS(vfs.get());
    return Status::Error(StatusCode::kIoError, "LoadMjcf: virtual file not found");
  }
  char* data = static_cast<char*>(vfs->filedata[index]);
  std::memcpy(data, xml.data(), xml.size());
  data[xml.size()] = '\0';
  char error[1024] = {0};
  mjModel* m = mj_loadXML(name, vfs.get(), error, static_cast<int>(sizeof(error)));
  mj_deleteVFS(vfs.get());
  if (m == nullptr) {
    return Status::Error(StatusCode::kParseError, std::string("MJCF: ") + error);
  }
  out->reset(m);
  return Status::Ok();
}

Status LoadFrontModel(const MachineConfig& config, const FrontModelOptions& options,
                      MjModelPtr* out) {
  std::string xml;
  XCV_RETURN_IF_ERROR(FrontMjcf(config, options, &xml));
  return LoadMjcf(xml, out);
}

Status FindFrontIndices(const mjModel& model, FrontIndices* out) {
  FrontIndices idx;
  Status status;
  auto find = [&](mjtObj type, const char* name, int* id) {
    *id = mj_name2id(&model, type, name);
    if (*id < 0 && status.ok()) {
      status = Status::Error(StatusCode::kNotFound,
                             std::string("front model: element \"") + name + "\" missing");
    }
  };
  auto joint = [&](const char* name, int* qadr) {
    int id = -1;
    find(mjOBJ_JOINT, name, &id);
    *qadr = id >= 0 ? model.jnt_qposadr[id] : -1;
  };
  joint("boom", &idx.q_boom);
  joint("arm", &idx.q_arm);
  joint("bucket", &idx.q_bucket);
  joint("guide_link", &idx.q_guide);
  joint("push_link", &idx.q_push);
  find(mjOBJ_BODY, "boom", &idx.body_boom);
  find(mjOBJ_BODY, "arm", &idx.body_arm);
  find(mjOBJ_BODY, "bucket", &idx.body_bucket);
  find(mjOBJ_BODY, "guide_link", &idx.body_guide);
  find(mjOBJ_BODY, "push_link", &idx.body_push);
  find(mjOBJ_SITE, "arm_pivot", &idx.site_arm_pivot);
  find(mjOBJ_SITE, "bucket_pivot", &idx.site_bucket_pivot);
  find(mjOBJ_SITE, "tooth", &idx.site_tooth);
  find(mjOBJ_SITE, "heel", &idx.site_heel);
  find(mjOBJ_SITE, "back", &idx.site_back);
  find(mjOBJ_SITE, "push_pin", &idx.site_push_pin);
  find(mjOBJ_SITE, "linkage_joint", &idx.site_linkage_joint);
  find(mjOBJ_SITE, "linkage_joint_push", &idx.site_linkage_joint_push);
  const char* names[3] = {"boom_cylinder", "arm_cylinder", "bucket_cylinder"};
  for (int i = 0; i < 3; ++i) {
    find(mjOBJ_TENDON, names[i], &idx.tendon[i]);
    find(mjOBJ_ACTUATOR, names[i], &idx.actuator[i]);
  }
  find(mjOBJ_EQUALITY, "linkage", &idx.eq_linkage);
  if (!status.ok()) return status;
  if (model.nq != 5 || model.nv != 5) {
    return Status::Error(StatusCode::kInvalidArgument,
                         "front model: expected 5 hinge joints (nq = nv = 5)");
  }
  *out = idx;
  return Status::Ok();
}

bool SetFrontPose(const mjModel& model, const Kinematics& kin, const FrontIndices& idx,
                  const Vec3& theta, mjData* d) noexcept {
  double guide = 0.0, push = 0.0;
  if (!LinkageAngles(kin, theta, &guide, &push)) return false;
  const Vec3 rel = kin.Relative(theta);
  d->qpos[idx.q_boom] = rel.x();
  d->qpos[idx.q_arm] = rel.y();
  d->qpos[idx.q_bucket] = rel.z();
  d->qpos[idx.q_guide] = Near(guide, model.qpos0[idx.q_guide]);
  d->qpos[idx.q_push] = Near(push, model.qpos0[idx.q_push]);
  for (int i = 0; i < model.nv; ++i) d->qvel[i] = 0.0;
  return true;
}

namespace {

// Mass, COM (in the frame of body `frame_body`) and z inertia about the COM of body `b` in the
// current pose of `d`, from MuJoCo's world quantities.
LinkMass BodyInFrame(const mjModel& m, const mjData& d, int b, int frame_body) {
  const Vec2 origin(d.xpos[3 * frame_body], d.xpos[3 * frame_body + 1]);
  const double angle = std::atan2(d.xmat[9 * frame_body + 3], d.xmat[9 * frame_body]);
  LinkMass lm;
  lm.mass = m.body_mass[b];
  lm.com = Rot2(-angle) * (Vec2(d.xipos[3 * b], d.xipos[3 * b + 1]) - origin);
  // z-z entry of R diag(I) R^T with R = ximat (row-major 3x3).
  const double* r = d.ximat + 9 * b;
  lm.inertia = 0.0;
  for (int k = 0; k < 3; ++k) lm.inertia += r[6 + k] * r[6 + k] * m.body_inertia[3 * b + k];
  return lm;
}

// Bodies lumped rigidly (mass, COM, parallel-axis inertia), all expressed in the same frame.
LinkMass Lump(const LinkMass* parts, int n) {
  LinkMass s;
  Vec2 moment = Vec2::Zero();
  for (int i = 0; i < n; ++i) {
    s.mass += parts[i].mass;
    moment += parts[i].mass * parts[i].com;
  }
  s.com = moment / s.mass;
  for (int i = 0; i < n; ++i) {
    s.inertia += parts[i].inertia + parts[i].mass * (parts[i].com - s.com).squaredNorm();
  }
  return s;
}

}  // namespace

DynamicsParams TrueDynamicsParams(const MachineConfig& config, const mjModel& model,
                                  const FrontIndices& ix, double joint_damping) {
  MjDataPtr data(mj_makeData(&model));
  mjData* d = data.get();
  mj_resetData(&model, d);  // qpos = qpos0
  mj_forward(&model, d);
  const LinkMass parts[3] = {BodyInFrame(model, *d, ix.body_bucket, ix.body_bucket),
                             BodyInFrame(model, *d, ix.body_guide, ix.body_bucket),
                             BodyInFrame(model, *d, ix.body_push, ix.body_bucket)};
  DynamicsParams p = DynamicsParamsFromPriors(config);
  p.p = BaseParametersFromRaw(config.boom_length, config.arm_length,
                              BodyInFrame(model, *d, ix.body_boom, ix.body_boom),
                              BodyInFrame(model, *d, ix.body_arm, ix.body_arm), Lump(parts, 3),
                              Vec3::Zero(), Vec3::Constant(joint_damping));
  p.provenance.method = "MuJoCo model bodies (linkage lumped at qpos0)";
  return p;
}

}  // namespace xcv::sim
