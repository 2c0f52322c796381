// Diagnostic (not a benchmark): runs the shipped data set's expert digs through
// GenerateDigSession itself (DigSessionHooks), records every physics substep of the soil
// contact (tooth state, FEE cutting, penetration, weight, lever, valve forces, MuJoCo limit
// forces) to a CSV, writes the session's log next to it (OUT.csv.h5) and prints the per-round
// summaries (duration, peak felt force, fill). Used to find the cause of the soil-force
// chatter (docs/soil_model.md, "Chatter").
//
// Run: build/bench/soil_chatter_diag TERRAIN(0 flat,1 slope20,2 slope28) SESSION ROUNDS
//        OUT.csv [timestep=0.001] [velocity_scale=0.05] [penetration_stiffness_factor=1]
//      environment: XCV_DIAG_NO_NOISE=1, XCV_DIAG_VALVE=<valve damping factor>,
//      XCV_DIAG_KP=<PI kp factor>. Analysis: scripts/soil_chatter.py OUT.csv
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <string>

#include <mujoco/mujoco.h>

#include "xcv/machine_config.h"
#include "xcv/sim/dataset.h"
#include "xcv/sim/machine_sim.h"
#include "xcv/sim/soil.h"

namespace {

using namespace xcv;
using namespace xcv::sim;

// Wraps the soil model: same wrench, every substep recorded.
class Recorder : public BucketContactModel {
 public:
  Recorder(SoilModel* soil, const MachineSim* sim, std::FILE* out)
      : soil_(soil), sim_(sim), out_(out) {}
  int round = 0;
  BucketWrench Update(const BucketState& s, double dt) override {
    const BucketWrench w = soil_->Update(s, dt);
    const SoilForces& f = soil_->last();
    const mjData& d = sim_->data();
    double lim = 0.0, eq = 0.0;
    for (int i = 0; i < d.nefc; ++i) {
      if (d.efc_type[i] == mjCNSTR_LIMIT_JOINT) lim += std::abs(d.efc_force[i]);
      if (d.efc_type[i] == mjCNSTR_EQUALITY) eq += std::abs(d.efc_force[i]);
    }
    const Vec3& cf = sim_->cylinder_forces();
    const auto& sat = sim_->saturated();
    const Vec2 lever = w.point - f.centroid;
    if (out_ != nullptr) {
      std::fprintf(out_,
                   "%d,%.4f,%.5f,%.5f,%.5f,%.5f,%.5f,%.5f,%.1f,%.1f,%.1f,%.1f,%.1f,%.1f,%.5f,%.5f,"
                   "%.4f,%.1f,%.1f,%.4f,%.5f,%.1f,%.1f,%.1f,%d%d%d,%.1f,%.1f,%.4f\n",
                   round, s.time, s.tooth.x(), s.tooth.y(), s.tooth_velocity.x(),
                   s.tooth_velocity.y(), s.phi, s.phi_rate, f.cutting.x(), f.cutting.y(),
                   f.penetration.y(), f.weight.y(), w.force.x(), w.force.y(), f.cut_depth,
                   f.penetration_depth, f.velocity_factor, f.fee.horizontal, f.fee.vertical,
                   soil_->fill_volume(), lever.norm(), cf.x(), cf.y(), cf.z(), sat[0] ? 1 : 0,
                   sat[1] ? 1 : 0, sat[2] ? 1 : 0, lim, eq, f.fee.alpha);
    }
    return w;
  }

 private:
  SoilModel* soil_;
  const MachineSim* sim_;
  std::FILE* out_;
};

}  // namespace

int main(int argc, char** argv) {
  if (argc < 5) {
    std::fprintf(stderr,
                 "usage: %s TERRAIN SESSION ROUNDS OUT.csv [dt] [v0] [pen_stiffness_factor]\n",
                 argv[0]);
    return 2;
  }
  const std::size_t terrain_index = std::strtoul(argv[1], nullptr, 10);
  const int session = std::atoi(argv[2]);
  const double timestep = argc > 5 ? std::atof(argv[5]) : 0.001;
  const double v0 = argc > 6 ? std::atof(argv[6]) : 0.05;
  const double pen_factor = argc > 7 ? std::atof(argv[7]) : 1.0;

  MachineConfig machine;
  Status st = LoadMachineConfig(XCV_SOURCE_DIR "/data/machine_dx380lc.json", &machine);
  if (!st.ok()) {
    std::fprintf(stderr, "%s\n", st.ToString().c_str());
    return 1;
  }
  DatasetSpec spec = DatasetSpec::Default();
  spec.rounds = std::atoi(argv[3]);
  std::FILE* out = std::fopen(argv[4], "w");
  if (out == nullptr) {
    std::fprintf(stderr, "cannot write %s\n", argv[4]);
    return 1;
  }
  std::fprintf(
      out,
      "round,t,x,y,vx,vy,phi,phi_rate,cut_x,cut_y,pen_y,weight_y,fx,fy,cut_depth,pen_depth,"
      "ramp,fee_h,fee_v,fill,lever,cyl_boom,cyl_arm,cyl_bucket,sat,lim,eq,alpha\n");
  Recorder* recorder = nullptr;
  DigSessionHooks hooks;
  hooks.soil = [&](SoilParams* sp) {
    sp->velocity_scale = v0;
    sp->penetration_stiffness *= pen_factor;
  };
  // Machine overrides for the diagnosis (environment): no sensor noise, valve damping and PI
  // gain factors.
  hooks.machine = [&](MachineSimOptions* mo) {
    mo->front.timestep = timestep;
    if (const char* e = std::getenv("XCV_DIAG_NO_NOISE"); e != nullptr && std::atoi(e) != 0) {
      mo->angle_noise = mo->rate_noise = mo->pressure_noise = 0.0;
    }
    if (const char* e = std::getenv("XCV_DIAG_VALVE")) mo->valve_damping *= std::atof(e);
    if (const char* e = std::getenv("XCV_DIAG_KP")) mo->kp *= std::atof(e);
  };
  hooks.contact = [&](SoilModel* soil, const MachineSim* sim) {
    auto r = std::make_unique<Recorder>(soil, sim, out);
    r->round = 1;
    recorder = r.get();
    return std::unique_ptr<BucketContactModel>(std::move(r));
  };
  // GenerateDigSession reports once per round, after it ran ("<id>: ...").
  const auto progress = [&](const std::string& line) {
    std::printf("%s\n", line.c_str());
    if (recorder != nullptr) ++recorder->round;
  };
  const std::string log = std::string(argv[4]) + ".h5";
  st = GenerateDigSession(machine, spec, terrain_index, session, log, progress, hooks);
  std::fclose(out);
  if (!st.ok()) {
    std::fprintf(stderr, "%s\n", st.ToString().c_str());
    return 1;
  }
  return 0;
}
