cmake_minimum_required(VERSION 3.16)
project(xcv VERSION 0.1.0 DESCRIPTION "Expert-emulating excavation planning" LANGUAGES C CXX)

if(CMAKE_SOURCE_DIR STREQUAL PROJECT_SOURCE_DIR)
  set(XCV_TOP_LEVEL ON)
else()
  set(XCV_TOP_LEVEL OFF)
endif()

option(XCV_BUILD_TOOLS "Build the command-line tools" ${XCV_TOP_LEVEL})
option(XCV_BUILD_TESTS "Build the tests" ${XCV_TOP_LEVEL})
option(XCV_BUILD_BENCHMARKS "Build the Google Benchmark programs" ${XCV_TOP_LEVEL})
option(XCV_WERROR "Treat warnings as errors" OFF)
set(XCV_SANITIZE "" CACHE STRING "Sanitizers for every target, e.g. address,undefined")
option(XCV_INSTALL "Generate install rules and the CMake package config" ${XCV_TOP_LEVEL})

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

if(XCV_SANITIZE)
  add_compile_options(-fsanitize=${XCV_SANITIZE} -fno-omit-frame-pointer -fno-sanitize-recover=all)
  add_link_options(-fsanitize=${XCV_SANITIZE})
endif()

# The runtime carries its own warnings target so that it also builds when a firmware tree adds
# only libxcv/runtime.
add_subdirectory(libxcv/runtime)
if(NOT XCV_RUNTIME_FILE_IO AND (XCV_BUILD_TOOLS OR XCV_BUILD_TESTS OR XCV_BUILD_BENCHMARKS))
  message(FATAL_ERROR "XCV_RUNTIME_FILE_IO=OFF leaves out the runtime's file functions, which "
                      "the tools, tests and benchmarks read their inputs with: turn them off "
                      "(XCV_BUILD_TOOLS, XCV_BUILD_TESTS, XCV_BUILD_BENCHMARKS) or add only "
                      "libxcv/runtime to the firmware's build")
endif()

if(XCV_BUILD_TOOLS OR XCV_BUILD_TESTS)
  add_subdirectory(libxcv/offline)
  add_subdirectory(libxcv/sim)
endif()

if(XCV_BUILD_TOOLS)
  add_subdirectory(tools)
endif()

if(XCV_BUILD_BENCHMARKS)
  add_subdirectory(bench)
endif()

if(XCV_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()

if(XCV_INSTALL)
  include(GNUInstallDirs)
  include(CMakePackageConfigHelpers)
  install(EXPORT xcvTargets NAMESPACE xcv:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/xcv)
  configure_package_config_file(cmake/xcvConfig.cmake.in
    ${CMAKE_CURRENT_BINARY_DIR}/xcvConfig.cmake
    INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/xcv)
  write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/xcvConfigVersion.cmake
    COMPATIBILITY SameMinorVersion)
  install(FILES ${CMAKE_CURRENT_BINARY_DIR}/xcvConfig.cmake ${CMAKE_CURRENT_BINARY_DIR}/xcvConfigVersion.cmake
    DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/xcv)
  install(FILES data/machine_dx380lc.json DESTINATION ${CMAKE_INSTALL_DATADIR}/xcv)
endif()
