# fastcal_studies: the interpolation-error studies (Figure 7, the map, convergence, the
# aperture edge) and the paper's section 4 with the end-to-end error.
add_library(fastcal_studies error_study.cc error_study_tables.cc map_truths.cc twin_study.cc)
target_include_directories(fastcal_studies PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/fastcal>)
target_link_libraries(fastcal_studies PUBLIC fastcal_util fastcal_query fastcal_calib fastcal_twin fastcal_mesh fmt::fmt)
