find_package(benchmark REQUIRED)

add_executable(xcv_runtime_bench runtime_bench.cc)
target_link_libraries(xcv_runtime_bench PRIVATE xcv::runtime benchmark::benchmark xcv_warnings)
target_compile_definitions(xcv_runtime_bench PRIVATE XCV_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

add_executable(xcv_sim_bench sim_bench.cc)
target_link_libraries(xcv_sim_bench PRIVATE xcv::sim benchmark::benchmark xcv_warnings)
target_compile_definitions(xcv_sim_bench PRIVATE XCV_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

add_executable(xcv_mlp_train_bench mlp_train_bench.cc)
target_link_libraries(xcv_mlp_train_bench PRIVATE xcv::offline benchmark::benchmark xcv_warnings)
target_compile_definitions(xcv_mlp_train_bench PRIVATE XCV_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

add_executable(xcv_terrain_features_bench terrain_features_bench.cc)
target_link_libraries(xcv_terrain_features_bench PRIVATE xcv::sim benchmark::benchmark xcv_warnings)
target_compile_definitions(xcv_terrain_features_bench PRIVATE XCV_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

add_executable(xcv_planner_bench planner_bench.cc)
target_link_libraries(xcv_planner_bench PRIVATE xcv::sim benchmark::benchmark xcv_warnings)
target_compile_definitions(xcv_planner_bench PRIVATE XCV_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
