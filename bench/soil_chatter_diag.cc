// Diagnostic (not a benchmark): runs the shipped data set's expert digs exactly as
// GenerateDigSession / RunDigCycle do, but records every physics substep of the soil contact
// (tooth state, FEE cutting, penetration, weight, lever, valve forces, MuJoCo limit forces) to
// a CSV, and prints per-round summaries (duration, peak felt force, fill). Used to find the
// cause of the soil-force chatter (docs/soil_model.md, "Chatter").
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
#include "xcv/sim/expert.h"
#include "xcv/sim/machine_sim.h"
#include "xcv/sim/soil.h"
#include "xcv/sim/terrain.h"

namespace {

using namespace xcv;
using namespace xcv::sim;

// Wraps the soil model: same wrench, every substep recorded.
class Recorder : public BucketContactModel {
 public:
  Recorder(SoilModel* soil, const MachineSim* sim, std::FILE* out) : soil_(soil), sim_(sim), out_(out) {}
  int round = 0;
  BucketWrench Update(const BucketState& s, double dt) override {
    const BucketWrench w = soil_->Update(s, dt);
    const SoilForces& f = soil_->last();
    const mjData& d = sim_->data();
    const mjModel& m = sim_->model();
    double lim = 0.0, eq = 0.0;
    for (int i = 0; i < d.nefc; ++i) {
      if (d.efc_type[i] == mjCNSTR_LIMIT_JOINT) lim += std::abs(d.efc_force[i]);
      if (d.efc_type[i] == mjCNSTR_EQUALITY) eq += std::abs(d.efc_force[i]);
    }
    (void)m;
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
    std::fprintf(stderr, "usage: %s TERRAIN SESSION ROUNDS OUT.csv [dt] [v0] [pen_stiffness_factor]\n", argv[0]);
    return 2;
  }
  const std::size_t terrain_index = std::strtoul(argv[1], nullptr, 10);
  const int session = std::atoi(argv[2]);
  const int rounds = std::atoi(argv[3]);
  const double timestep = argc > 5 ? std::atof(argv[5]) : 0.001;
  const double v0 = argc > 6 ? std::atof(argv[6]) : 0.05;
  const double pen_factor = argc > 7 ? std::atof(argv[7]) : 1.0;

  MachineConfig machine;
  Status st = LoadMachineConfig(XCV_SOURCE_DIR "/data/machine_dx380lc.json", &machine);
  if (!st.ok()) {
    std::fprintf(stderr, "%s\n", st.ToString().c_str());
    return 1;
  }
  const DatasetSpec spec = DatasetSpec::Default();
  const TerrainCase& tc = spec.terrains[terrain_index];
  const std::uint64_t base =
      spec.seed * 1000u + terrain_index * 100u + static_cast<std::uint64_t>(session);
  TerrainSpec ts;
  ts.slope = tc.slope;
  ts.pit_depth = tc.pit_depth;
  ts.pit_center = tc.pit_center;
  ts.cut_width = machine.bucket.width;
  ts.seed = base;
  Terrain terrain;
  st = Terrain::Make(ts, &terrain);
  SoilParams sp;
  SoilByName(spec.soil, &sp);
  sp.velocity_scale = v0;
  sp.penetration_stiffness *= pen_factor;
  SoilModel soil;
  st = SoilModel::Make(&terrain, machine.bucket, sp, tc.obstacles, &soil);
  if (!st.ok()) {
    std::fprintf(stderr, "%s\n", st.ToString().c_str());
    return 1;
  }
  MachineSimOptions mo;
  mo.seed = base;
  mo.front.timestep = timestep;
  // Machine overrides for the diagnosis (environment): no sensor noise, valve damping and PI
  // gain factors.
  if (const char* e = std::getenv("XCV_DIAG_NO_NOISE"); e != nullptr && std::atoi(e) != 0) {
    mo.angle_noise = mo.rate_noise = mo.pressure_noise = 0.0;
  }
  if (const char* e = std::getenv("XCV_DIAG_VALVE")) mo.valve_damping *= std::atof(e);
  if (const char* e = std::getenv("XCV_DIAG_KP")) mo.kp *= std::atof(e);
  std::unique_ptr<MachineSim> sim;
  st = MachineSim::Create(machine, mo, &sim);
  if (!st.ok()) {
    std::fprintf(stderr, "%s\n", st.ToString().c_str());
    return 1;
  }
  const Kinematics kin(machine);
  ExpertParams ep;
  ep.seed = static_cast<std::uint64_t>(session);
  ExpertOperator expert(kin, ep);

  std::FILE* out = std::fopen(argv[4], "w");
  std::fprintf(out,
               "round,t,x,y,vx,vy,phi,phi_rate,cut_x,cut_y,pen_y,weight_y,fx,fy,cut_depth,pen_depth,"
               "ramp,fee_h,fee_v,fill,lever,cyl_boom,cyl_arm,cyl_bucket,sat,lim,eq,alpha\n");
  Recorder rec(&soil, sim.get(), out);
  for (int round = 1; round <= rounds; ++round) {
    rec.round = round;
    const std::uint64_t seed = base * 10u + static_cast<std::uint64_t>(round);
    st = expert.Begin(terrain, tc.slope, tc.pit_depth);
    if (!st.ok() || !sim->Reset(expert.ApproachPose(), seed)) {
      std::fprintf(stderr, "round %d: cannot begin\n", round);
      return 1;
    }
    soil.Reset();
    sim->SetContactModel(&rec);
    const double dt = sim->options().control_period;
    double felt = 0.0, peak = 0.0, fill = 0.0, t_dig = 0.0, t_end = 0.0;
    bool dug = false;
    for (double t = 0.0; t < 40.0; t += dt) {
      const ExpertCommand c = expert.Step(t, felt, dt);
      if (c.done) break;
      sim->Step(c.theta_target);
      if (!sim->healthy()) {
        std::fprintf(stderr, "round %d: unstable at %.3f\n", round, t);
        return 1;
      }
      const SoilForces& f = soil.last();
      felt = (f.total - f.weight).norm();
      peak = std::max(peak, felt);
      t_end = sim->time();
      if (!c.in_dig && !dug) {
        dug = true;
        fill = soil.fill_volume();
        t_dig = sim->time();
      }
    }
    sim->SetContactModel(nullptr);
    soil.Dump();
    std::printf("round %d: duration %.2f s, dig ended %.2f s, peak felt %.1f kN, fill %.1f %%\n",
                round, t_end, t_dig, peak / 1e3, 100.0 * fill / machine.bucket.rated_capacity);
  }
  std::fclose(out);
  return 0;
}
