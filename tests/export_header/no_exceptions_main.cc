// Firmware-like use of a generated model header: no filesystem, no JSON text, -fno-exceptions.
// Builds the model from the constexpr data (which runs every check and test vector), plans the
// nominal dig at the task-range centre and evaluates the force threshold. Exit 0 on success.
#include <cstdio>
#include <memory>

#include "xcv/model_data.h"

#include "example_model.h"

int main() {
  xcv::Model model;
  const xcv::Status st = xcv::ModelFromData(xcv_export_test::example::kModelData, &model);
  if (!st.ok()) {
    std::fprintf(stderr, "export_header_no_exceptions: %s\n", st.ToString().c_str());
    return 1;
  }
  const xcv::TaskRange& r = model.trajectory.task_range;
  const xcv::TaskParams task{0.5 * (r.slope_min + r.slope_max), 0.5 * (r.depth_min + r.depth_max)};
  auto plan = std::make_unique<xcv::NominalPlan>();
  if (model.trajectory.Rollout(task, model.trajectory.start_model.Predict(task), plan.get()) !=
      xcv::DmpStatus::kOk) {
    return 1;
  }
  const xcv::Vec2 end = plan->position[static_cast<std::size_t>(plan->steps)];
  std::printf("export_header_no_exceptions: %s, %d steps, end (%.3f, %.3f), F_th %.4g N\n",
              model.machine.name.c_str(), plan->steps, end.x(), end.y(),
              model.trajectory.force_threshold.Predict(task));
  return (end - model.trajectory.goal).norm() < 0.5 ? 0 : 1;
}
