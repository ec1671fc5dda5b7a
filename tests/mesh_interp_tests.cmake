# Tests of mesh/ and interp/ (branch geom), included from tests/CMakeLists.txt.
# One executable per file; ctest names "<module>/<Suite>.<Test>".
foreach(name mesh_sphere_test mesh_layout_test mesh_validation_test
             mesh_temperature_test interp_area_test interp_shape_test
             interp_locator_test interp_spline_test)
  add_executable(${name} ${CMAKE_CURRENT_LIST_DIR}/${name}.cc)
  target_link_libraries(${name} PRIVATE fastcal_query fastcal_mesh GTest::gtest_main)
  string(REGEX MATCH "^[a-z]+" prefix ${name})
  gtest_discover_tests(${name} TEST_PREFIX "${prefix}/")
endforeach()
