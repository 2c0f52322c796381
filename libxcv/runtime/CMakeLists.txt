# xcv::runtime - the on-board library. Depends on Eigen and nlohmann-json only (and POSIX file
# calls unless XCV_RUNTIME_FILE_IO=OFF), builds with -fno-exceptions, and can be added on its
# own with add_subdirectory(libxcv/runtime).
cmake_minimum_required(VERSION 3.16)
if(NOT DEFINED PROJECT_NAME)
  project(xcv_runtime LANGUAGES CXX)
endif()

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(nlohmann_json 3.2 REQUIRED)

option(XCV_RUNTIME_NO_EXCEPTIONS "Build the runtime with -fno-exceptions" OFF)
option(XCV_RUNTIME_FILE_IO
  "Build the runtime's file functions (src/files.cc: POSIX file calls; ReadModel, WriteModel, LoadMachineConfig, Read/WriteDynamicsParams and json_io.h's file functions); OFF for firmware without a filesystem, which loads the model from the constexpr header"
  ON)

if(NOT TARGET xcv_warnings)
  add_library(xcv_warnings INTERFACE)
  target_compile_options(xcv_warnings INTERFACE -Wall -Wextra -Wpedantic -Wshadow -Wconversion)
  if(XCV_WERROR)
    target_compile_options(xcv_warnings INTERFACE -Werror)
  endif()
endif()

add_library(xcv_runtime
  src/status.cc
  src/sha256.cc
  src/json_io.cc
  src/machine_config.cc
  src/kinematics.cc
  src/dmp.cc
  src/mlp.cc
  src/trajectory_model.cc
  src/model_file.cc
  src/model_data.cc
  src/planner_params.cc
  src/force_lead.cc
  src/angle_rates.cc
  src/joint_plan.cc
  src/terrain_features.cc
  src/dig_task.cc
  src/planner.cc
  src/dynamics.cc
  src/momentum_observer.cc
  src/bucket_angle.cc
)
if(XCV_RUNTIME_FILE_IO)
  target_sources(xcv_runtime PRIVATE src/files.cc)
endif()
add_library(xcv::runtime ALIAS xcv_runtime)
set_target_properties(xcv_runtime PROPERTIES OUTPUT_NAME xcv EXPORT_NAME runtime
  POSITION_INDEPENDENT_CODE ON)
target_compile_features(xcv_runtime PUBLIC cxx_std_17)
target_include_directories(xcv_runtime PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:include>)
target_link_libraries(xcv_runtime PUBLIC Eigen3::Eigen nlohmann_json::nlohmann_json
  PRIVATE $<BUILD_INTERFACE:xcv_warnings>)
if(XCV_RUNTIME_NO_EXCEPTIONS)
  target_compile_options(xcv_runtime PRIVATE -fno-exceptions)
endif()

if(XCV_INSTALL OR NOT DEFINED XCV_INSTALL)
  include(GNUInstallDirs)
  install(TARGETS xcv_runtime EXPORT xcvTargets
    ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
    LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
  install(DIRECTORY include/xcv DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
endif()
