# fastcal_tracking: astrometry (ERFA) from a source and a UTC time to the apex of the
# working paraboloid, and the stroke trajectories of tracking and slewing with the
# actuators' speed and stroke limits (docs/tracking.md). Links the lean query library
# and ERFA only (plus HDF5 for the trajectory file): no FE stack (no Ceres, CHOLMOD, UMFPACK or OpenMP).
find_library(ERFA_LIBRARY erfa REQUIRED)
find_path(ERFA_INCLUDE_DIR erfa.h REQUIRED)
find_library(HDF5_HL_LIBRARY NAMES hdf5_serial_hl hdf5_hl REQUIRED)
add_library(fastcal_tracking site.cc astrometry.cc pointing.cc trajectory.cc trajectory_file.cc)
target_include_directories(fastcal_tracking PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/fastcal> ${ERFA_INCLUDE_DIR})
target_link_libraries(fastcal_tracking PUBLIC fastcal_query ${ERFA_LIBRARY} Eigen3::Eigen fmt::fmt tomlplusplus::tomlplusplus
  PRIVATE HDF5::HDF5 ${HDF5_HL_LIBRARY})
# The per-step loops over the 2226 actuators (aperture test, stroke range, speeds)
# vectorised; value-preserving flags, as interp/interpolator.cc.
set_source_files_properties(trajectory.cc PROPERTIES COMPILE_OPTIONS "-O3;-fno-math-errno;-fno-trapping-math")
