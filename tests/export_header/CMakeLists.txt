# Programs built against a C++ model header that xcv-export writes at build time (a custom
# command), from the shipped example model and the hand-made dynamics file here. The gtest
# compares every number and the MLP, rollout, force-threshold and observer outputs with the JSON
# model that the same run wrote (exported with the period-mean observer at 5 Hz, so the header's
# non-default discretisation is compared too); the second program is firmware-like
# (-fno-exceptions, no gtest).
set(_gen ${CMAKE_CURRENT_BINARY_DIR}/generated)
set(_json ${_gen}/example_model.json)
set(_header ${_gen}/example_model.h)
add_custom_command(
  OUTPUT ${_json} ${_header}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${_gen}
  COMMAND xcv-export --trajectory ${PROJECT_SOURCE_DIR}/models/example.json
          --dynamics ${CMAKE_CURRENT_SOURCE_DIR}/dynamics.json
          --machine ${PROJECT_SOURCE_DIR}/data/machine_dx380lc.json
          --observer-discretisation period_mean --observer-bandwidth 5
          -o ${_json} --header ${_header} --namespace xcv_export_test::example
  DEPENDS xcv-export ${PROJECT_SOURCE_DIR}/models/example.json
          ${CMAKE_CURRENT_SOURCE_DIR}/dynamics.json ${PROJECT_SOURCE_DIR}/data/machine_dx380lc.json
  COMMENT "xcv-export: generating the model header for export_header_test"
  VERBATIM)

xcv_add_test(export_header_test header_test.cc ${_header})
target_include_directories(export_header_test PRIVATE ${_gen})
target_compile_definitions(export_header_test PRIVATE XCV_EXPORTED_JSON="${_json}")

add_executable(export_header_no_exceptions no_exceptions_main.cc ${_header})
target_include_directories(export_header_no_exceptions PRIVATE ${_gen})
target_link_libraries(export_header_no_exceptions PRIVATE xcv::runtime xcv_warnings)
target_compile_options(export_header_no_exceptions PRIVATE -fno-exceptions)
add_test(NAME export_header_no_exceptions COMMAND export_header_no_exceptions)

# The committed header of the shipped model against the committed JSON model.
xcv_add_test(shipped_header_test shipped_header_test.cc)
target_include_directories(shipped_header_test PRIVATE ${PROJECT_SOURCE_DIR}/models)
