// A firmware-like program outside the tree: loads a model file, plans a nominal dig and checks
// it ends at the model's goal, then runs the on-board planner over a whole dig
// (planner_run.h). Exit code 0 on success. Builds with and without exceptions.
#include <cstdio>
#include <memory>

#include "xcv/model_file.h"

#include "planner_run.h"

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: consumer MODEL.json\n");
    return 2;
  }
  static xcv::Model model;
  const xcv::Status st = xcv::ReadModel(argv[1], &model);
  if (!st.ok()) {
    std::fprintf(stderr, "consumer: %s\n", st.ToString().c_str());
    return 1;
  }
  const xcv::TaskParams task{
      0.5 * (model.trajectory.task_range.slope_min + model.trajectory.task_range.slope_max),
      model.trajectory.task_range.depth_min};
  auto plan = std::make_unique<xcv::NominalPlan>();
  const xcv::Vec2 start = model.trajectory.start_model.Predict(task);
  if (model.trajectory.Rollout(task, start, plan.get()) != xcv::DmpStatus::kOk) return 1;
  const xcv::Vec2 end = plan->position[static_cast<std::size_t>(plan->steps)];
  const double miss = (end - model.trajectory.goal).norm();
  std::printf("consumer: %d steps, end (%.3f, %.3f), %.3f m from the goal\n", plan->steps, end.x(),
              end.y(), miss);
  if (!(miss < 0.5)) return 1;
  return consumer::RunPlanner(model);
}
