# The test suite. One executable per file tests/<module>_<what>_test.cc; its gtest
# suites begin with the module and its ctest names are "<module>/<Suite>.<Test>".
# Labels (ctest -L):
#   unit          fast checks of one piece (the whole label runs in well under a minute)
#   verification  closed-form cases on the real model, CalculiX cross-checks, convergence
#                 and FE-truth studies, calibrations over sweeps, the service's load and
#                 fault tests (minutes)
#   cli           end-to-end runs of the `fastcal` program
#   reliability   hardening (issue 17): corrupt files, torn journals, kills, disk full,
#                 overwrites, locks; each test also carries unit or cli
# scripts/test.sh runs all of them.

# fastcal_test(<file stem> <label or "label;label"> <libraries>...)
function(fastcal_test name label)
  add_executable(${name} ${name}.cc)
  target_link_libraries(${name} PRIVATE ${ARGN} GTest::gtest_main)
  target_compile_definitions(${name} PRIVATE FASTCAL_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    FASTCAL_CCX="${CCX_EXECUTABLE}" FASTCAL_PYTHON="${SYSTEM_PYTHON3}")
  string(REGEX MATCH "^[a-z]+" module ${name})
  gtest_discover_tests(${name} TEST_PREFIX "${module}/" TEST_LIST ${name}_TESTS DISCOVERY_TIMEOUT 60)
  # The labels are set after discovery (gtest_discover_tests flattens a list of them).
  file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/${name}_labels.cmake
    "if(${name}_TESTS)\n  set_tests_properties(\${${name}_TESTS} PROPERTIES LABELS \"${label}\")\nendif()\n")
  set_property(DIRECTORY APPEND PROPERTY TEST_INCLUDE_FILES ${CMAKE_CURRENT_BINARY_DIR}/${name}_labels.cmake)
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
fastcal_test(util_file_test unit fastcal_util)
fastcal_test(util_utc_time_test unit fastcal_util)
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
fastcal_test(database_journal_test "unit;reliability" fastcal_database)
fastcal_test(database_integrity_test "unit;reliability" fastcal_database fastcal_mesh HDF5::HDF5)
fastcal_test(database_fletcher32_test "unit;reliability" fastcal_database HDF5::HDF5)
fastcal_test(database_format_test unit fastcal_database fastcal_mesh HDF5::HDF5 hdf5::hdf5_hl)
fastcal_test(database_merge_test "unit;reliability" fastcal_database fastcal_mesh)
# interp/ (the query)
foreach(name interp_area_test interp_shape_test interp_locator_test interp_spline_test)
  fastcal_test(${name} unit fastcal_query fastcal_mesh)
endforeach()
fastcal_test(interp_query_test unit fastcal_query fastcal_calib HDF5::HDF5)
fastcal_test(interp_open_test unit fastcal_query fastcal_calib HDF5::HDF5)
fastcal_test(interp_mapped_open_test unit fastcal_query fastcal_calib HDF5::HDF5)
fastcal_test(interp_edge_model_test unit fastcal_query fastcal_calib HDF5::HDF5)
fastcal_test(interp_edge_model_lazy_test unit fastcal_query fastcal_calib HDF5::HDF5)
fastcal_test(interp_released_branches_test unit fastcal_query fastcal_calib HDF5::HDF5)
fastcal_test(interp_query_reference_test unit fastcal_query fastcal_calib HDF5::HDF5)
fastcal_test(interp_edge_coupling_test unit fastcal_query fastcal_calib HDF5::HDF5)
fastcal_test(interp_unsafe_test "unit;reliability" fastcal_query fastcal_calib HDF5::HDF5)
fastcal_test(interp_fe_truth_test verification fastcal_studies)
# calib/
fastcal_test(calib_target_surface_test unit fastcal_calib)
fastcal_test(calib_coupled_system_test verification fastcal_calib)
fastcal_test(calib_calibration_test verification fastcal_calib)
fastcal_test(calib_verification_test verification fastcal_calib)
fastcal_test(calib_fixed_ear_test "verification;reliability" fastcal_calib)
fastcal_test(calib_reduced_preconditioner_test verification fastcal_calib fastcal_linalg)
fastcal_test(calib_chain_predictor_test verification fastcal_calib)
fastcal_test(calib_build_identity_test unit fastcal_calib)
fastcal_test(calib_warm_build_test "unit;reliability" fastcal_calib)
fastcal_test(calib_database_header_test unit fastcal_calib)
# twin/, studies/
fastcal_test(twin_twin_test verification fastcal_twin)
fastcal_test(twin_measurement_sigma_test unit fastcal_twin)
fastcal_test(twin_measurements_test unit fastcal_twin)
fastcal_test(studies_error_study_test verification fastcal_studies)
fastcal_test(studies_error_study_tables_test unit fastcal_studies)
fastcal_test(studies_options_test unit fastcal_studies)
# app/: the program end to end
fastcal_cli_test(cli_solve 1500 $<TARGET_FILE:fastcal> ${SYSTEM_PYTHON3} ${PROJECT_SOURCE_DIR})
fastcal_cli_test(cli_calibrate 1500 $<TARGET_FILE:fastcal> ${SYSTEM_PYTHON3})
fastcal_cli_test(cli_build 1200 $<TARGET_FILE:fastcal> ${SYSTEM_PYTHON3} ${PROJECT_SOURCE_DIR})
fastcal_cli_test(cli_error_study 900 $<TARGET_FILE:fastcal> ${SYSTEM_PYTHON3})
fastcal_cli_test(cli_twin 1500 $<TARGET_FILE:fastcal> ${SYSTEM_PYTHON3})
fastcal_cli_test(cli_measurements 600 $<TARGET_FILE:fastcal> ${SYSTEM_PYTHON3})
fastcal_cli_test(cli_survey_outliers 900 $<TARGET_FILE:fastcal> ${SYSTEM_PYTHON3})
fastcal_cli_test(cli_warm_start 1200 $<TARGET_FILE:fastcal> ${SYSTEM_PYTHON3} ${PROJECT_SOURCE_DIR})
# Issue 16 through files only: twin -> surveys -> update-model -> build --warm-start -> diff
# -> twin-open-loop, equal to twin-study's in-memory figure in the same run.
fastcal_cli_test(cli_end_to_end 1800 $<TARGET_FILE:fastcal> ${SYSTEM_PYTHON3})
fastcal_cli_test(cli_error_map 300 $<TARGET_FILE:fastcal> ${SYSTEM_PYTHON3})
fastcal_cli_test(cli_hardening 120 $<TARGET_FILE:fastcal> ${SYSTEM_PYTHON3} ${PROJECT_SOURCE_DIR})
set_tests_properties(app/cli_hardening PROPERTIES LABELS "cli;reliability")
fastcal_cli_test(cli_contract 300 $<TARGET_FILE:fastcal> ${SYSTEM_PYTHON3} ${PROJECT_SOURCE_DIR})
# kill -9 at 20 random (seeded, printed) moments of a small build and of a merge, the
# killed --overwrite rebuild, snapshots on time, disk full during build (issue 17).
fastcal_cli_test(cli_kill 600 $<TARGET_FILE:fastcal> ${SYSTEM_PYTHON3} ${PROJECT_SOURCE_DIR})
set_tests_properties(app/cli_kill PROPERTIES LABELS "cli;reliability")
# The lean query target linked alone (its link closure and its answers)
add_subdirectory(query_consumer)
# The stroke service (issue 14): servers on loopback ports chosen by the kernel, started
# and stopped by the tests themselves, bounded in time.
# The limits and endpoints are unit tests; the malformed-request storm, the reload under
# load and the memory test are load and fault tests (label verification).
foreach(entry service_limits_test:unit service_endpoints_test:unit service_guard_test:unit service_malformed_test:verification
              service_reload_test:verification)
  string(REPLACE ":" ";" parts ${entry})
  list(GET parts 0 name)
  list(GET parts 1 label)
  add_executable(${name} ${name}.cc)
  target_link_libraries(${name} PRIVATE fastcal_service fastcal_calib PkgConfig::HTTPLIB GTest::gtest_main)
  gtest_discover_tests(${name} TEST_PREFIX "service/" PROPERTIES LABELS ${label} TIMEOUT 180 DISCOVERY_TIMEOUT 60)
endforeach()
add_executable(service_make_test_db service_make_test_db.cc)
target_link_libraries(service_make_test_db PRIVATE fastcal_service fastcal_calib PkgConfig::HTTPLIB)
add_test(NAME app/cli_serve COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/cli_serve_test.sh $<TARGET_FILE:fastcal>
  $<TARGET_FILE:service_make_test_db> ${SYSTEM_PYTHON3} ${PROJECT_SOURCE_DIR})
set_tests_properties(app/cli_serve PROPERTIES LABELS cli TIMEOUT 180)
# tracking/ (issue 15)
include(${CMAKE_CURRENT_SOURCE_DIR}/tracking_tests.cmake)
# Installed and embedded (issue 13): install to a temporary prefix, move it, run the
# installed program with the source and build trees hidden, build tests/downstream
# against the package (docs/install.md).
add_test(NAME app/downstream COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/downstream/downstream_test.sh ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR})
set_tests_properties(app/downstream PROPERTIES LABELS cli TIMEOUT 900)
# scripts/slurm/ on a real single-node SLURM started by the test itself (docs/cluster.md);
# "SKIP:" when the daemons cannot start on this machine.
add_test(NAME app/slurm COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/slurm_test.sh $<TARGET_FILE:fastcal> ${SYSTEM_PYTHON3} ${PROJECT_SOURCE_DIR})
set_tests_properties(app/slurm PROPERTIES LABELS cli TIMEOUT 1500 SKIP_REGULAR_EXPRESSION "SKIP:")
# The Python module (docs/python.md): pytest by the system Python, bit for bit against `fastcal query`.
if(FASTCAL_BUILD_PYTHON)
  add_test(NAME python/pytest COMMAND ${SYSTEM_PYTHON3} -m pytest -q -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR}/python)
  set_tests_properties(python/pytest PROPERTIES LABELS cli TIMEOUT 600
    ENVIRONMENT "PYTHONPATH=$<TARGET_FILE_DIR:fastcal_python>;FASTCAL_BIN=$<TARGET_FILE:fastcal>;OMP_NUM_THREADS=2")
endif()
