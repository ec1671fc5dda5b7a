find_package(ZLIB REQUIRED)
add_library(fastcal_calib paraboloid.cc calibration.cc gmres.cc database.cc build.cc twin.cc site_calibration.cc model_update.cc)
target_include_directories(fastcal_calib PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(fastcal_calib PUBLIC fastcal_models fastcal_fem fastcal_mesh fmt::fmt
  PRIVATE fastcal_cholmod HDF5::HDF5 ZLIB::ZLIB OpenMP::OpenMP_CXX)
