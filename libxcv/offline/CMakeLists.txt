# xcv::offline - the library behind the offline tools (identification, training, export).
find_package(HDF5 REQUIRED COMPONENTS C)
find_package(NLopt REQUIRED)
find_package(Ceres REQUIRED)

add_library(xcv_offline
  src/text_util.cc
  src/h5_util.cc
  src/h5_tree.cc
  src/log.cc
  src/common_goal.cc
  src/mlp_trainer.cc
  src/model_draft.cc
  src/tool_checks.cc
  src/temporary_file.cc
  src/export.cc
  src/rollout_report.cc
  src/identify.cc
  src/force_trace.cc
  src/train.cc
  src/shadow.cc
)
add_library(xcv::offline ALIAS xcv_offline)
target_include_directories(xcv_offline PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(xcv_offline PUBLIC xcv::runtime hdf5::hdf5 PRIVATE NLopt::nlopt Ceres::ceres xcv_warnings)
target_compile_definitions(xcv_offline PRIVATE XCV_VERSION="${PROJECT_VERSION}")
