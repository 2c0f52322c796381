// A program built against a C++ header that xcv-export generated at build time: the model it
// gives (ModelFromData, no JSON text) must equal the JSON model that the same export wrote,
// number by number and in every output, to 1e-12 (in fact bit for bit).
#include <algorithm>
#include <cmath>
#include <memory>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "xcv/model_data.h"
#include "xcv/model_file.h"
#include "xcv/types.h"

#include "example_model.h"

namespace xcv {
namespace {

constexpr double kTol = 1e-12;

const Model& FromHeader() {
  static const Model m = [] {
    Model out;
    const Status st = ModelFromData(xcv_export_test::example::kModelData, &out);
    EXPECT_TRUE(st.ok()) << st.ToString();
    return out;
  }();
  return m;
}

const Model& FromJson() {
  static const Model m = [] {
    Model out;
    const Status st = ReadModel(XCV_EXPORTED_JSON, &out);
    EXPECT_TRUE(st.ok()) << st.ToString();
    return out;
  }();
  return m;
}

::testing::AssertionResult Near(double a, double b) {
  if (std::abs(a - b) <= kTol * std::max(1.0, std::abs(b))) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << a << " vs " << b;
}

template <class A, class B>
void ExpectAllNear(const A& a, const B& b, const std::string& what) {
  ASSERT_EQ(a.size(), b.size()) << what;
  for (Eigen::Index i = 0; i < static_cast<Eigen::Index>(a.size()); ++i) {
    EXPECT_TRUE(Near(a.data()[i], b.data()[i])) << what << "[" << i << "]";
  }
}

TEST(ExportHeader, BuildsAndPassesItsSelfCheck) {
  Model m;
  const Status st = ModelFromData(xcv_export_test::example::kModelData, &m);
  ASSERT_TRUE(st.ok()) << st.ToString();
  EXPECT_EQ(xcv_export_test::example::kModelData.format_version, kModelVersion);
}

TEST(ExportHeader, SamePayloadAsTheJsonModel) {
  EXPECT_EQ(ModelPayloadDigest(FromHeader()), ModelPayloadDigest(FromJson()));
  EXPECT_EQ(SerializeModel(FromHeader()), SerializeModel(FromJson()));
  EXPECT_STREQ(xcv_export_test::example::kModelData.payload_digest,
               ModelPayloadDigest(FromJson()).c_str());
}

TEST(ExportHeader, EveryNumberMatches) {
  const Model& h = FromHeader();
  const Model& j = FromJson();
  EXPECT_TRUE(h.machine == j.machine);
  ExpectAllNear(MachineNumbers(h.machine), MachineNumbers(j.machine), "machine");
  const TrajectoryModel &a = h.trajectory, &b = j.trajectory;
  const double da[] = {a.dmp.tau,
                       a.dmp.dt,
                       a.dmp.alpha_y,
                       a.dmp.beta_y,
                       a.dmp.alpha_s,
                       a.dmp.c1,
                       a.dmp.c2,
                       a.dmp.coupling_rate_filter,
                       a.goal_radius,
                       a.task_range.slope_min,
                       a.task_range.slope_max,
                       a.task_range.depth_min,
                       a.task_range.depth_max,
                       a.force_threshold.min};
  const double db[] = {b.dmp.tau,
                       b.dmp.dt,
                       b.dmp.alpha_y,
                       b.dmp.beta_y,
                       b.dmp.alpha_s,
                       b.dmp.c1,
                       b.dmp.c2,
                       b.dmp.coupling_rate_filter,
                       b.goal_radius,
                       b.task_range.slope_min,
                       b.task_range.slope_max,
                       b.task_range.depth_min,
                       b.task_range.depth_max,
                       b.force_threshold.min};
  for (std::size_t i = 0; i < sizeof(da) / sizeof(da[0]); ++i) EXPECT_TRUE(Near(da[i], db[i])) << i;
  ExpectAllNear(a.goal, b.goal, "goal");
  ExpectAllNear(a.start_model.coefficients, b.start_model.coefficients, "start_model");
  ExpectAllNear(a.force_threshold.coefficients, b.force_threshold.coefficients, "force_threshold");
  EXPECT_EQ(a.bucket_schedule.knots, b.bucket_schedule.knots);
  ExpectAllNear(a.bucket_schedule.coefficients, b.bucket_schedule.coefficients, "bucket_schedule");
  ExpectAllNear(a.mlp.w1, b.mlp.w1, "w1");
  ExpectAllNear(a.mlp.b1, b.mlp.b1, "b1");
  ExpectAllNear(a.mlp.w2, b.mlp.w2, "w2");
  ExpectAllNear(a.mlp.b2, b.mlp.b2, "b2");
  ExpectAllNear(a.mlp.w3, b.mlp.w3, "w3");
  ExpectAllNear(a.mlp.b3, b.mlp.b3, "b3");
  ExpectAllNear(a.mlp.input_mean, b.mlp.input_mean, "input_mean");
  ExpectAllNear(a.mlp.input_std, b.mlp.input_std, "input_std");
  ExpectAllNear(a.mlp.output_mean, b.mlp.output_mean, "output_mean");
  ExpectAllNear(a.mlp.output_std, b.mlp.output_std, "output_std");
  EXPECT_EQ(a.mlp.act1, b.mlp.act1);
  EXPECT_EQ(a.mlp.act2, b.mlp.act2);
  ExpectAllNear(h.dynamics.p, j.dynamics.p, "dynamics");
  EXPECT_TRUE(Near(h.dynamics.boom_length, j.dynamics.boom_length));
  EXPECT_TRUE(Near(h.dynamics.arm_length, j.dynamics.arm_length));
  EXPECT_TRUE(Near(h.dynamics.coulomb_velocity, j.dynamics.coulomb_velocity));
  EXPECT_EQ(h.dynamics.provenance.method, j.dynamics.provenance.method);
  ExpectAllNear(h.observer.gain, j.observer.gain, "observer.gain");
  EXPECT_TRUE(Near(h.observer.period, j.observer.period));
  EXPECT_TRUE(Near(h.observer.max_dt, j.observer.max_dt));
  EXPECT_TRUE(Near(h.observer.min_pressure, j.observer.min_pressure));
  EXPECT_TRUE(Near(h.observer.max_pressure, j.observer.max_pressure));
  EXPECT_EQ(h.observer.discretisation, j.observer.discretisation);
  // The export ran with --observer-discretisation period_mean --observer-bandwidth 5
  // (CMakeLists.txt), so the non-default value is what both carry.
  EXPECT_EQ(j.observer.discretisation, ObserverDiscretisation::kPeriodMean);
  ExpectAllNear(h.observer.gain, Vec3(Vec3::Constant(2.0 * kPi * 5.0)), "gain");
  EXPECT_EQ(DigTaskNumbers(h.dig_task), DigTaskNumbers(j.dig_task));
  EXPECT_EQ(h.dig_task.extractor.ray_binning, j.dig_task.extractor.ray_binning);
  EXPECT_EQ(h.dig_task.extractor.max_lm_trials, j.dig_task.extractor.max_lm_trials);
  EXPECT_EQ(h.planner.modulation, j.planner.modulation);
  EXPECT_TRUE(Near(h.planner.retreat_factor, j.planner.retreat_factor));
  EXPECT_TRUE(Near(h.planner.max_sensor_age, j.planner.max_sensor_age));
  EXPECT_TRUE(Near(h.planner.max_bucket_rate, j.planner.max_bucket_rate));
  EXPECT_TRUE(Near(h.planner.force_lead, j.planner.force_lead));
  EXPECT_TRUE(Near(h.planner.force_lead_filter, j.planner.force_lead_filter));
  EXPECT_TRUE(Near(h.planner.force_blend, j.planner.force_blend));
  EXPECT_TRUE(Near(h.planner.modulation_onset, j.planner.modulation_onset));
  EXPECT_TRUE(Near(h.planner.recovery_time, j.planner.recovery_time));
  EXPECT_TRUE(Near(h.planner.recovery_band, j.planner.recovery_band));
  EXPECT_TRUE(Near(h.planner.min_cut_area, j.planner.min_cut_area));
  EXPECT_TRUE(Near(h.planner.tracking_relief, j.planner.tracking_relief));
  EXPECT_EQ(h.provenance.description, j.provenance.description);
  EXPECT_EQ(h.provenance.created, j.provenance.created);
  // Embedded test vectors.
  ASSERT_EQ(h.mlp_vectors.size(), j.mlp_vectors.size());
  for (std::size_t i = 0; i < h.mlp_vectors.size(); ++i) {
    ExpectAllNear(h.mlp_vectors[i].input, j.mlp_vectors[i].input, "mlp_vectors.input");
    ExpectAllNear(h.mlp_vectors[i].output, j.mlp_vectors[i].output, "mlp_vectors.output");
  }
  ASSERT_EQ(h.rollout_vector.positions.size(), j.rollout_vector.positions.size());
  for (std::size_t i = 0; i < h.rollout_vector.positions.size(); ++i) {
    ExpectAllNear(h.rollout_vector.positions[i], j.rollout_vector.positions[i], "rollout");
  }
  ASSERT_EQ(h.observer_vector.size(), j.observer_vector.size());
  for (std::size_t i = 0; i < h.observer_vector.size(); ++i) {
    ExpectAllNear(h.observer_vector[i].f_ext, j.observer_vector[i].f_ext, "observer.f_ext");
    ExpectAllNear(h.observer_vector[i].pressure, j.observer_vector[i].pressure, "pressure");
  }
}

// The v3 arrays are checked: the observer's discretisation slot, the dig-task numbers.
TEST(ExportHeader, BadV3ArraysAreNamed) {
  namespace ex = xcv_export_test::example;
  ModelData d = ex::kModelData;
  std::vector<double> obs(ex::kObserver, ex::kObserver + kModelDataObserverSize);
  ASSERT_EQ(ex::kModelData.observer.size, kModelDataObserverSize);
  EXPECT_EQ(obs.back(), 1.0);  // period_mean
  obs.back() = 2.0;
  d.observer = DoubleArray{obs.data(), obs.size()};
  Model m;
  Status st = ModelFromData(d, &m);
  EXPECT_NE(st.message().find("observer[7]: discretisation 2"), std::string::npos) << st.message();
  obs.back() = 0.0;  // tustin: the embedded (period-mean) observer vectors no longer match
  st = ModelFromData(d, &m);
  EXPECT_EQ(st.code(), StatusCode::kInvalidArgument) << st.message();  // 5 Hz is too fast
  d = ex::kModelData;
  std::vector<double> task(ex::kDigTask, ex::kDigTask + ex::kModelData.dig_task.size);
  d.dig_task = DoubleArray{task.data(), task.size() - 1};
  st = ModelFromData(d, &m);
  EXPECT_NE(st.message().find("dig_task: expected " + std::to_string(task.size()) + " numbers"),
            std::string::npos)
      << st.message();
  task[0] = 0.55;  // trench_half_width: valid, but not the payload the header was written from
  d.dig_task = DoubleArray{task.data(), task.size()};
  st = ModelFromData(d, &m);
  EXPECT_EQ(st.code(), StatusCode::kCorrupt);
  EXPECT_NE(st.message().find("payload_digest"), std::string::npos) << st.message();
}

TEST(ExportHeader, SameOutputs) {
  const Model& h = FromHeader();
  const Model& j = FromJson();
  const TaskRange& r = j.trajectory.task_range;
  for (int i = 0; i <= 10; ++i) {
    for (int k = 0; k <= 4; ++k) {
      // Inside and outside the trained range.
      const TaskParams t{r.slope_min - 0.1 + (r.slope_max - r.slope_min + 0.2) * k / 4.0,
                         r.depth_min - 0.2 + (r.depth_max - r.depth_min + 0.4) * k / 4.0};
      ExpectAllNear(h.trajectory.Shaping(i / 10.0, t), j.trajectory.Shaping(i / 10.0, t), "h");
      EXPECT_TRUE(
          Near(h.trajectory.force_threshold.Predict(t), j.trajectory.force_threshold.Predict(t)));
    }
  }
  auto ph = std::make_unique<NominalPlan>();
  auto pj = std::make_unique<NominalPlan>();
  for (const TaskParams& t : {TaskParams{r.slope_min, r.depth_max}, TaskParams{r.slope_max, 1.0}}) {
    const Vec2 start = j.trajectory.start_model.Predict(t);
    ExpectAllNear(h.trajectory.start_model.Predict(t), start, "start");
    ASSERT_EQ(h.trajectory.Rollout(t, start, ph.get()), DmpStatus::kOk);
    ASSERT_EQ(j.trajectory.Rollout(t, start, pj.get()), DmpStatus::kOk);
    ASSERT_EQ(ph->steps, pj->steps);
    for (int k = 0; k <= ph->steps; ++k) {
      const auto i = static_cast<std::size_t>(k);
      ASSERT_TRUE(Near(ph->position[i].x(), pj->position[i].x())) << k;
      ASSERT_TRUE(Near(ph->position[i].y(), pj->position[i].y())) << k;
    }
  }
  // The observers built from either model agree on the embedded samples.
  std::unique_ptr<MomentumObserver> oh, oj;
  ASSERT_TRUE(MomentumObserver::Create(h.machine, h.dynamics, h.observer, &oh).ok());
  ASSERT_TRUE(MomentumObserver::Create(j.machine, j.dynamics, j.observer, &oj).ok());
  for (const ObserverTestSample& s : j.observer_vector) {
    oh->Update(s.time, s.theta, s.theta_d, s.pressure);
    oj->Update(s.time, s.theta, s.theta_d, s.pressure);
    ExpectAllNear(oh->output().f_ext, oj->output().f_ext, "f_ext");
  }
}

}  // namespace
}  // namespace xcv
