# fastcal_query: the controller's query (docs/interpolation.md): point location, area
# coordinates, six-node shape functions, the temperature spline and the Interpolator on
# a database. Links only database, mesh and geometry: no FE stack (no Ceres, CHOLMOD,
# UMFPACK or OpenMP), tested by tests/query_consumer.
add_library(fastcal_query
  area_coordinates.cc
  shape_functions.cc
  spatial_weights.cc
  triangle_locator.cc
  temperature_spline.cc
  edge_model.cc
  interpolator.cc)
target_include_directories(fastcal_query PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/fastcal>)
target_link_libraries(fastcal_query PUBLIC fastcal_database fastcal_mesh fastcal_geometry Eigen3::Eigen fmt::fmt)
