find_package(GTest REQUIRED)

# The allocation guard's malloc wrappers (support/alloc_guard_new.cc) reach only what is linked
# statically into a test: shared xcv libraries would allocate uncounted.
if(BUILD_SHARED_LIBS)
  message(FATAL_ERROR "the tests need static xcv libraries (BUILD_SHARED_LIBS=OFF): the "
                      "allocation guard counts malloc only in statically linked code")
endif()

# Allocation guard: replaces global operator new/delete in each test binary to count heap use.
add_library(xcv_test_support STATIC support/alloc_guard.cc)
target_include_directories(xcv_test_support PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(xcv_test_support PUBLIC GTest::gtest PRIVATE xcv_warnings)
target_compile_features(xcv_test_support PUBLIC cxx_std_17)

set(XCV_TEST_DATA_DIR ${CMAKE_CURRENT_SOURCE_DIR}/data)
set(XCV_SOURCE_DIR ${PROJECT_SOURCE_DIR})

# xcv_add_test(<name> [ONE_PROCESS <suite>] <sources...>): one gtest binary, registered with
# ctest test by test (one process each). The tests of a ONE_PROCESS suite are registered as one
# ctest test <suite> instead, so a costly SetUpTestSuite runs once, not once per test.
function(xcv_add_test name)
  cmake_parse_arguments(PARSE_ARGV 1 arg "" "ONE_PROCESS" "")
  add_executable(${name} ${arg_UNPARSED_ARGUMENTS})
  target_link_libraries(${name} PRIVATE xcv::runtime xcv_test_support GTest::gtest_main xcv_warnings)
  # The allocation guard's operator new must be linked into the executable itself, and the C
  # allocators wrapped (support/alloc_guard_new.cc): Eigen allocates with malloc.
  target_link_libraries(${name} PRIVATE $<TARGET_OBJECTS:xcv_alloc_guard_obj>)
  target_link_options(${name} PRIVATE
    LINKER:--wrap=malloc,--wrap=calloc,--wrap=realloc,--wrap=aligned_alloc,--wrap=posix_memalign)
  target_compile_definitions(${name} PRIVATE
    XCV_TEST_DATA_DIR="${XCV_TEST_DATA_DIR}" XCV_SOURCE_DIR="${XCV_SOURCE_DIR}")
  if(arg_ONE_PROCESS)
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 TEST_FILTER "-${arg_ONE_PROCESS}.*")
    add_test(NAME ${arg_ONE_PROCESS} COMMAND ${name} --gtest_filter=${arg_ONE_PROCESS}.*)
    # A filter that selects nothing (the suite renamed) must not pass. COST: ctest -j starts it
    # first on a fresh tree (it has no timings yet) instead of last, alone, on one core.
    set_tests_properties(${arg_ONE_PROCESS} PROPERTIES FAIL_REGULAR_EXPRESSION "Running 0 tests"
                         COST 1000)
  else()
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60)
  endif()
endfunction()

add_library(xcv_alloc_guard_obj OBJECT support/alloc_guard_new.cc)
target_include_directories(xcv_alloc_guard_obj PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(xcv_alloc_guard_obj PRIVATE xcv_warnings)
target_compile_features(xcv_alloc_guard_obj PUBLIC cxx_std_17)

include(GoogleTest)

xcv_add_test(support_test support/alloc_guard_test.cc)
xcv_add_test(status_json_test runtime/json_io_test.cc)
xcv_add_test(sha256_test runtime/sha256_test.cc)
xcv_add_test(machine_config_test runtime/machine_config_test.cc)
xcv_add_test(kinematics_test runtime/kinematics_test.cc)
xcv_add_test(dmp_test runtime/dmp_test.cc)
xcv_add_test(force_lead_test runtime/force_lead_test.cc)
xcv_add_test(angle_rates_test runtime/angle_rates_test.cc)
xcv_add_test(mlp_test runtime/mlp_test.cc)
xcv_add_test(model_file_test runtime/model_file_test.cc)

# Offline library and simulator (issue 3).
function(xcv_add_lib_test name lib)
  xcv_add_test(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE ${lib})
endfunction()
xcv_add_lib_test(log_test xcv::offline offline/log_test.cc)
xcv_add_lib_test(terrain_test xcv::sim sim/terrain_test.cc)
xcv_add_lib_test(lidar_test xcv::sim sim/lidar_test.cc)
xcv_add_lib_test(soil_test xcv::sim sim/soil_test.cc)
xcv_add_lib_test(machine_sim_test xcv::sim sim/machine_sim_test.cc)
xcv_add_lib_test(expert_test xcv::sim sim/expert_test.cc)
xcv_add_lib_test(excitation_test xcv::sim sim/excitation_test.cc)
xcv_add_lib_test(dataset_test xcv::sim sim/dataset_test.cc)

# Training pieces (issue 4) and dynamics/observer (issue 5).
xcv_add_lib_test(terrain_features_test xcv::sim runtime/terrain_features_test.cc)
xcv_add_lib_test(common_goal_test xcv::offline offline/common_goal_test.cc)
xcv_add_lib_test(mlp_trainer_test xcv::offline offline/mlp_trainer_test.cc)
xcv_add_lib_test(dig_task_test xcv::sim runtime/dig_task_test.cc)
# ShippedTraining trains on the whole shipped data set once for its six tests (6 s in release,
# about 30 s under the sanitizers).
xcv_add_lib_test(train_test xcv::offline ONE_PROCESS ShippedTraining offline/train_test.cc)
# The bucket schedule is checked against the scripted expert's lever settings (xcv/sim/expert.h).
target_link_libraries(train_test PRIVATE xcv::sim)
xcv_add_lib_test(planner_test xcv::sim runtime/planner_test.cc runtime/noexcept_test.cc)
xcv_add_test(momentum_observer_test runtime/momentum_observer_test.cc)

# Bucket angle of Sec. III-C (issue 6).
xcv_add_test(bucket_angle_test runtime/bucket_angle_test.cc)
xcv_add_lib_test(dynamics_test xcv::sim sim/dynamics_test.cc)
xcv_add_lib_test(identify_test xcv::sim offline/identify_test.cc)
xcv_add_lib_test(force_trace_test xcv::sim offline/force_trace_test.cc)
# The planner in shadow mode over the shipped logs (xcv-model shadow).
xcv_add_lib_test(shadow_test xcv::offline offline/shadow_test.cc)
# Closed-loop evaluation of the planner in the simulator (issue 6).
xcv_add_lib_test(evaluation_test xcv::sim sim/evaluation_test.cc)

# Export (issue 6): the library, and programs built against a header xcv-export generates.
xcv_add_lib_test(export_test xcv::offline offline/export_test.cc)
xcv_add_lib_test(tool_checks_test xcv::offline offline/tool_checks_test.cc)
xcv_add_lib_test(model_draft_test xcv::offline offline/model_draft_test.cc)
if(TARGET xcv-export)
  add_subdirectory(export_header)
endif()

# The command-line tools on bad input: refused by option, inputs kept, nothing written.
if(TARGET xcv-eval AND TARGET xcv-sim)
  foreach(group eval rollout model identify train export sim)
    add_test(NAME tools_bad_input_${group}
      COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/tools/bad_input_test.sh
              $<TARGET_FILE_DIR:xcv-eval> ${PROJECT_SOURCE_DIR} ${group})
  endforeach()
endif()

add_subdirectory(consumer)
