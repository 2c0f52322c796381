# xcv::sim - the MuJoCo-based stand-in for the machine (issue 3).
find_package(mujoco REQUIRED)

add_library(xcv_sim
  src/terrain.cc
  src/lidar.cc
  src/front_model.cc
  src/hydraulics.cc
  src/machine_sim.cc
  src/soil.cc
  src/expert.cc
  src/excitation.cc
  src/session.cc
  src/dataset.cc
  src/evaluation.cc
)
add_library(xcv::sim ALIAS xcv_sim)
target_include_directories(xcv_sim PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(xcv_sim PUBLIC xcv::offline mujoco::mujoco PRIVATE xcv_warnings)
