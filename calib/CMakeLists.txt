# fastcal_calib: the target surface, the coupled system and the virtual calibration, and the database build.
add_library(fastcal_calib target_surface.cc coupled_system.cc reduced_preconditioner.cc calibration.cc chain_predictor.cc database_header.cc build.cc)
target_include_directories(fastcal_calib PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/fastcal>)
target_link_libraries(fastcal_calib PUBLIC fastcal_models fastcal_fem fastcal_database fastcal_mesh fastcal_geometry fmt::fmt
  PRIVATE fastcal_linalg fastcal_util ZLIB::ZLIB OpenMP::OpenMP_CXX)
