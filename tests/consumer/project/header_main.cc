// The firmware path without a filesystem: the model from the constexpr header the exporter
// writes (models/dx380lc.h), loaded with ModelFromData (which checks its digest and test
// vectors), then the on-board planner over a whole dig (planner_run.h), in a runtime built
// with XCV_RUNTIME_FILE_IO=OFF. Exit code 0 on success.
#include <cstdio>

#include "xcv/model_data.h"

#include "dx380lc.h"
#include "planner_run.h"

int main() {
  static xcv::Model model;
  const xcv::Status st = xcv::ModelFromData(xcv_model::kModelData, &model);
  if (!st.ok()) {
    std::fprintf(stderr, "consumer_header: %s\n", st.ToString().c_str());
    return 1;
  }
  return consumer::RunPlanner(model);
}
