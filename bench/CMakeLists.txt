find_package(benchmark REQUIRED)

# xcv_add_bench(<name> <source> <library>): one Google Benchmark program.
function(xcv_add_bench name source lib)
  add_executable(${name} ${source})
  target_link_libraries(${name} PRIVATE ${lib} benchmark::benchmark xcv_warnings)
  target_compile_definitions(${name} PRIVATE XCV_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endfunction()

xcv_add_bench(xcv_runtime_bench runtime_bench.cc xcv::runtime)
xcv_add_bench(xcv_sim_bench sim_bench.cc xcv::sim)
xcv_add_bench(xcv_mlp_train_bench mlp_train_bench.cc xcv::offline)
xcv_add_bench(xcv_terrain_features_bench terrain_features_bench.cc xcv::sim)
xcv_add_bench(xcv_planner_bench planner_bench.cc xcv::sim)

# Diagnostic of the soil-force chatter (plain program, not a benchmark).
add_executable(soil_chatter_diag soil_chatter_diag.cc)
target_link_libraries(soil_chatter_diag PRIVATE xcv::sim)
target_compile_definitions(soil_chatter_diag PRIVATE XCV_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
