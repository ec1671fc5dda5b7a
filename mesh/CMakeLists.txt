# fastcal_mesh: the trajectory-sphere layout of standard paraboloids and the
# temperature grid. Depends on geometry (and Eigen) only; knows nothing about files,
# HDF5, the FE model or the CLI.
add_library(fastcal_mesh layout.cc layout_generator.cc layout_validation.cc temperature_grid.cc)
target_include_directories(fastcal_mesh PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/fastcal>)
target_link_libraries(fastcal_mesh PUBLIC fastcal_geometry Eigen3::Eigen)
