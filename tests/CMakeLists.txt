# The test suite. One executable per file tests/<module>_<what>_test.cc; its gtest
# suites begin with the module and its ctest names are "<module>/<Suite>.<Test>".
# Labels (ctest -L):
#   unit          fast checks of one piece (the whole label runs in well under a minute)
#   verification  closed-form cases on the real model, CalculiX cross-checks, convergence
#                 and FE-truth studies, calibrations over sweeps (minutes)
#   cli           end-to-end runs of the `fastcal` program
# scripts/test.sh runs all of them.

# fastcal_test(<file stem> <label> <libraries>...)
function(fastcal_test name label)
  add_executable(${name} ${name}.cc)
  target_link_libraries(${name} PRIVATE ${ARGN} GTest::gtest_main)
  target_compile_definitions(${name} PRIVATE FASTCAL_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    FASTCAL_CCX="${CCX_EXECUTABLE}" FASTCAL_PYTHON="${SYSTEM_PYTHON3}")
  string(REGEX MATCH "^[a-z]+" module ${name})
  gtest_discover_tests(${name} TEST_PREFIX "${module}/" PROPERTIES LABELS ${label} DISCOVERY_TIMEOUT 60)
endfunction()

# fastcal_cli_test(<script stem> <timeout s> <arguments>...): tests/<stem>_test.sh
function(fastcal_cli_test name timeout)
  add_test(NAME app/${name} COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/${name}_test.sh ${ARGN})
  set_tests_properties(app/${name} PROPERTIES LABELS cli TIMEOUT ${timeout})
endfunction()

# util/
fastcal_test(util_parse_test unit fastcal_util)
fastcal_test(util_process_test unit fastcal_util)
fastcal_test(util_csv_table_test unit fastcal_util)
fastcal_test(util_random_test unit fastcal_util)
# geometry/, linalg/
fastcal_test(geometry_paraboloid_test unit fastcal_geometry)
fastcal_test(geometry_sphere_test unit fastcal_geometry)
fastcal_test(linalg_sparse_cholesky_test unit fastcal_linalg fastcal_fem)
fastcal_test(linalg_serial_openmp_test unit fastcal_linalg OpenMP::OpenMP_CXX)
# fem/, fem/ccx/
fastcal_test(fem_elements_test unit fastcal_fem)
fastcal_test(fem_assembler_test unit fastcal_fem)
fastcal_test(fem_equilibrium_test unit fastcal_fem)
fastcal_test(fem_equilibrium_slack_test unit fastcal_fem)
fastcal_test(fem_form_finding_test verification fastcal_fem)
fastcal_test(fem_ccx_deck_test verification fastcal_ccx)
fastcal_test(fem_ccx_peer_test verification fastcal_models fastcal_ccx)
# models/
fastcal_test(models_input_test unit fastcal_models)
fastcal_test(models_base_state_test verification fastcal_models)
# mesh/
foreach(name mesh_layout_test mesh_validation_test mesh_temperature_test)
  fastcal_test(${name} unit fastcal_mesh)
endforeach()
# database/
fastcal_test(database_temperature_list_test unit fastcal_query)
# interp/ (the query)
foreach(name interp_area_test interp_shape_test interp_locator_test interp_spline_test)
  fastcal_test(${name} unit fastcal_query fastcal_mesh)
endforeach()
fastcal_test(interp_query_test unit fastcal_query fastcal_calib HDF5::HDF5)
fastcal_test(interp_open_test unit fastcal_query fastcal_calib HDF5::HDF5)
fastcal_test(interp_fe_truth_test verification fastcal_studies)
# calib/
fastcal_test(calib_target_surface_test unit fastcal_calib)
fastcal_test(calib_coupled_system_test verification fastcal_calib)
fastcal_test(calib_calibration_test verification fastcal_calib)
fastcal_test(calib_build_identity_test unit fastcal_calib)
# twin/, studies/
fastcal_test(twin_twin_test verification fastcal_twin)
fastcal_test(twin_measurement_sigma_test unit fastcal_twin)
fastcal_test(twin_measurements_test unit fastcal_twin)
fastcal_test(studies_error_study_test verification fastcal_studies)
fastcal_test(studies_error_study_tables_test unit fastcal_studies)
# app/: the program end to end
fastcal_cli_test(cli_solve 1500 $<TARGET_FILE:fastcal> ${SYSTEM_PYTHON3} ${PROJECT_SOURCE_DIR})
fastcal_cli_test(cli_calibrate 1500 $<TARGET_FILE:fastcal> ${SYSTEM_PYTHON3})
fastcal_cli_test(cli_build 1200 $<TARGET_FILE:fastcal> ${SYSTEM_PYTHON3} ${PROJECT_SOURCE_DIR})
fastcal_cli_test(cli_error_study 900 $<TARGET_FILE:fastcal> ${SYSTEM_PYTHON3})
fastcal_cli_test(cli_twin 1500 $<TARGET_FILE:fastcal> ${SYSTEM_PYTHON3})
fastcal_cli_test(cli_measurements 600 $<TARGET_FILE:fastcal> ${SYSTEM_PYTHON3})
fastcal_cli_test(cli_warm_start 600 $<TARGET_FILE:fastcal> ${SYSTEM_PYTHON3})
fastcal_cli_test(cli_error_map 300 $<TARGET_FILE:fastcal> ${SYSTEM_PYTHON3})
# The lean query target linked alone (its link closure and its answers)
add_subdirectory(query_consumer)
# The stroke service (issue 14): servers on loopback ports chosen by the kernel, started
# and stopped by the tests themselves, bounded in time.
foreach(name service_limits_test service_endpoints_test service_malformed_test service_reload_test)
  add_executable(${name} ${name}.cc)
  target_link_libraries(${name} PRIVATE fastcal_service fastcal_calib PkgConfig::HTTPLIB GTest::gtest_main)
  gtest_discover_tests(${name} TEST_PREFIX "service/" PROPERTIES LABELS unit TIMEOUT 180 DISCOVERY_TIMEOUT 60)
endforeach()
add_executable(service_make_test_db service_make_test_db.cc)
target_link_libraries(service_make_test_db PRIVATE fastcal_service fastcal_calib PkgConfig::HTTPLIB)
add_test(NAME app/cli_serve COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/cli_serve_test.sh $<TARGET_FILE:fastcal>
  $<TARGET_FILE:service_make_test_db> ${SYSTEM_PYTHON3} ${PROJECT_SOURCE_DIR})
set_tests_properties(app/cli_serve PROPERTIES LABELS cli TIMEOUT 180)
# tracking/ (issue 15)
include(${CMAKE_CURRENT_SOURCE_DIR}/tracking_tests.cmake)
