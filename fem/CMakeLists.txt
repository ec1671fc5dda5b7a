# fastcal_fem: structure, elements, assembler, equilibrium, form-finding. Knows nothing
# of files, HDF5 or the command line.
add_library(fastcal_fem structure.cc elements.cc assembler.cc equilibrium.cc form_finding.cc)
target_include_directories(fastcal_fem PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/fastcal>)
target_link_libraries(fastcal_fem PUBLIC fastcal_linalg Eigen3::Eigen fmt::fmt Ceres::ceres PRIVATE OpenMP::OpenMP_CXX)
add_subdirectory(ccx)
