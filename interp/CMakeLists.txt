# fastcal_interp: geometry and weights of the interpolation (DESIGN §8):
# point location, area coordinates, six-node shape functions, temperature
# spline weights, and the query engine on a database (interpolator.h).
add_library(fastcal_interp
  area_coordinates.cc
  shape_functions.cc
  spatial_weights.cc
  triangle_locator.cc
  temperature_spline.cc
  interpolator.cc
  error_study.cc
  twin_study.cc)
target_include_directories(fastcal_interp PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(fastcal_interp PUBLIC fastcal_mesh fastcal_calib Eigen3::Eigen fmt::fmt)
