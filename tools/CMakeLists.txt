find_package(CLI11 REQUIRED)

# xcv_add_tool(<name> <sources...>): a thin command-line shell over the libraries.
function(xcv_add_tool name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE xcv::offline CLI11::CLI11 xcv_warnings)
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})  # command_line.h
  target_compile_definitions(${name} PRIVATE XCV_VERSION="${PROJECT_VERSION}")
  install(TARGETS ${name} RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
endfunction()

include(GNUInstallDirs)
xcv_add_tool(xcv-model xcv-model/main.cc)
xcv_add_tool(xcv-rollout xcv-rollout/main.cc)
xcv_add_tool(xcv-identify xcv-identify/main.cc)
xcv_add_tool(xcv-export xcv-export/main.cc)
xcv_add_tool(xcv-train xcv-train/main.cc)
xcv_add_tool(xcv-sim xcv-sim/main.cc)
target_link_libraries(xcv-sim PRIVATE xcv::sim)
xcv_add_tool(xcv-eval xcv-eval/main.cc)
target_link_libraries(xcv-eval PRIVATE xcv::sim)
