# Tests of tracking/ (issue 15), included from tests/CMakeLists.txt. ctest names
# "tracking/<Suite>.<Test>", labels unit / verification / cli.
function(fastcal_tracking_test name label)
  add_executable(${name} ${CMAKE_CURRENT_LIST_DIR}/${name}.cc)
  target_link_libraries(${name} PRIVATE fastcal_tracking ${ARGN} GTest::gtest_main)
  target_compile_definitions(${name} PRIVATE FASTCAL_SOURCE_DIR="${PROJECT_SOURCE_DIR}" FASTCAL_PYTHON="${SYSTEM_PYTHON3}")
  gtest_discover_tests(${name} TEST_PREFIX "tracking/" PROPERTIES LABELS ${label} DISCOVERY_TIMEOUT 60)
endfunction()
fastcal_tracking_test(tracking_astrometry_test verification)
fastcal_tracking_test(tracking_trajectory_test unit fastcal_calib)
fastcal_tracking_test(tracking_cli_test cli fastcal_calib nlohmann_json::nlohmann_json)
target_compile_definitions(tracking_cli_test PRIVATE FASTCAL_BINARY="$<TARGET_FILE:fastcal>")
add_dependencies(tracking_cli_test fastcal)
