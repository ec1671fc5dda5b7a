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
# The query's inner loops (one pass over the table rows for the strokes and their rate,
# the geometric strokes of the 2226 nodes) are vectorised and cloned per instruction-set
# level (interpolator.cc). Value-preserving flags: -O3 (no reassociation), no FMA
# contraction (every clone and the -O2 build give the same bits), no errno or trap
# semantics for sqrt and the branch-free selects.
set_source_files_properties(interpolator.cc PROPERTIES COMPILE_OPTIONS "-O3;-fno-math-errno;-fno-trapping-math;-ffp-contract=off")
