# fastcal_twin: the simulated as-built FAST, site calibration and model updating.
add_library(fastcal_twin twin.cc site_calibration.cc model_update.cc measurements.cc)
target_include_directories(fastcal_twin PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/fastcal>)
target_link_libraries(fastcal_twin PUBLIC fastcal_util fastcal_calib fastcal_models fastcal_linalg fmt::fmt Ceres::ceres)
