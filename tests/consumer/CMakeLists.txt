# A firmware project can use the runtime through find_package(xcv) or add_subdirectory; these
# tests build a tiny consumer both ways (the second with -fno-exceptions, as firmware would, and
# -Werror when this tree has it: CI's check that the runtime builds without exceptions), and a
# third way without the runtime's file functions, on the constexpr model header.
set(_run ${CMAKE_CURRENT_SOURCE_DIR}/run_consumer.sh)
add_test(NAME consumer_find_package
  COMMAND bash ${_run} package ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR}
          ${CMAKE_CURRENT_BINARY_DIR}/package)
add_test(NAME consumer_add_subdirectory_no_exceptions
  COMMAND bash ${_run} subdirectory ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR}
          ${CMAKE_CURRENT_BINARY_DIR}/subdirectory
          -DCMAKE_CXX_FLAGS=-fno-exceptions -DXCV_RUNTIME_NO_EXCEPTIONS=ON
          -DXCV_WERROR=${XCV_WERROR})
# Firmware without a filesystem: the runtime without its file functions, the model from the
# shipped constexpr header, no exceptions.
add_test(NAME consumer_header_no_file_io
  COMMAND bash ${_run} header ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR}
          ${CMAKE_CURRENT_BINARY_DIR}/header
          -DCMAKE_CXX_FLAGS=-fno-exceptions -DXCV_RUNTIME_NO_EXCEPTIONS=ON
          -DXCV_WERROR=${XCV_WERROR})
set_tests_properties(consumer_find_package consumer_add_subdirectory_no_exceptions
  consumer_header_no_file_io PROPERTIES LABELS consumer TIMEOUT 300)
# The firmware build again with clang (scripts/install-deps.sh installs it), whatever compiler
# this tree uses: clang's -Wconversion includes -Wsign-conversion, GCC's does not, so a runtime
# that GCC builds with -Werror could still fail a firmware tree built with clang.
find_program(XCV_CLANGXX NAMES clang++ clang++-14)
if(XCV_CLANGXX)
  add_test(NAME consumer_add_subdirectory_no_exceptions_clang
    COMMAND bash ${_run} subdirectory ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR}
            ${CMAKE_CURRENT_BINARY_DIR}/subdirectory_clang
            -DCMAKE_CXX_COMPILER=${XCV_CLANGXX} -DCMAKE_CXX_FLAGS=-fno-exceptions
            -DXCV_RUNTIME_NO_EXCEPTIONS=ON -DXCV_WERROR=${XCV_WERROR})
  set_tests_properties(consumer_add_subdirectory_no_exceptions_clang
    PROPERTIES LABELS consumer TIMEOUT 300)
endif()
