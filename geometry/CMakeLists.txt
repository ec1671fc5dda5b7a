# fastcal_geometry: spherical geometry of apex directions, the working paraboloid and
# S_G from a small parameter struct. Eigen and fmt only.
add_library(fastcal_geometry spherical_geometry.cc paraboloid.cc)
target_include_directories(fastcal_geometry PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/fastcal>)
target_link_libraries(fastcal_geometry PUBLIC Eigen3::Eigen fmt::fmt)
