# A tiny firmware-like program that uses the runtime either through an installed package
# (XCV_CONSUMER_MODE=package, find_package(xcv)) or by adding the runtime's source directory
# (XCV_CONSUMER_MODE=subdirectory, add_subdirectory(libxcv/runtime)).
cmake_minimum_required(VERSION 3.16)
project(xcv_consumer LANGUAGES CXX)

set(XCV_CONSUMER_MODE "package" CACHE STRING "package or subdirectory")
if(XCV_CONSUMER_MODE STREQUAL "package")
  find_package(xcv 0.1 REQUIRED)
elseif(XCV_CONSUMER_MODE STREQUAL "subdirectory")
  add_subdirectory(${XCV_RUNTIME_DIR} xcv_runtime)
else()
  message(FATAL_ERROR "XCV_CONSUMER_MODE must be package or subdirectory")
endif()

# XCV_CONSUMER_HEADER_DIR: the directory of a model header (dx380lc.h) to build
# consumer_header, the firmware path without a filesystem, instead of consumer.
set(XCV_CONSUMER_HEADER_DIR "" CACHE PATH "directory of dx380lc.h (builds consumer_header)")
if(XCV_CONSUMER_HEADER_DIR)
  add_executable(consumer_header header_main.cc)
  target_include_directories(consumer_header PRIVATE ${XCV_CONSUMER_HEADER_DIR})
  target_link_libraries(consumer_header PRIVATE xcv::runtime)
else()
  add_executable(consumer main.cc)
  target_link_libraries(consumer PRIVATE xcv::runtime)
endif()
