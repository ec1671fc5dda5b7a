# Install rules and the CMake package (docs/install.md).
#
#   <prefix>/bin/fastcal                         the program
#   <prefix>/share/fastcal/models/fast/          the bundled model (found relative to the program)
#   <prefix>/share/fastcal/scripts/              the scripts the program runs, the SLURM jobs
#   <prefix>/include/fastcal/<module>/*.h        the public headers (#include "interp/interpolator.h")
#   <prefix>/lib/libfastcal_*.a                  the libraries (static)
#   <prefix>/lib/cmake/fastcal/                  find_package(fastcal): fastcal::query, fastcal::fastcal
#
# Two export sets: fastcalQueryTargets (the lean query: query, database, mesh, geometry;
# needs Eigen, fmt, HDF5, zlib) and fastcalTargets (the full toolchain; needs Ceres,
# OpenMP, SuiteSparse, toml++, nlohmann-json, spdlog, OpenSSL, cpp-httplib, ERFA).
# `find_package(fastcal COMPONENTS query)` loads only the first.
include(CMakePackageConfigHelpers)

# Stage the data in the build tree as it is installed, so that the programs of the build
# tree find it the same way (<program dir>/../share/fastcal).
set(_stage_commands COMMAND ${CMAKE_COMMAND} -E copy_directory ${PROJECT_SOURCE_DIR}/models/fast ${FASTCAL_STAGED_DATA_DIR}/models/fast)
foreach(script ${FASTCAL_SCRIPTS})
  list(APPEND _stage_commands COMMAND ${CMAKE_COMMAND} -E copy_if_different ${PROJECT_SOURCE_DIR}/scripts/${script}
       ${FASTCAL_STAGED_DATA_DIR}/scripts/${script})
endforeach()
add_custom_target(fastcal_stage_data ${_stage_commands} COMMENT "staging share/fastcal in the build tree")
add_dependencies(fastcal_util fastcal_stage_data)

# Export names: fastcal::query, fastcal::database, ... ; fastcal::fastcal is the whole toolchain.
set(FASTCAL_QUERY_TARGETS fastcal_query fastcal_database fastcal_mesh fastcal_geometry fastcal_util)
set(FASTCAL_FULL_TARGETS fastcal_linalg fastcal_cholmod fastcal_fem fastcal_ccx fastcal_models fastcal_calib fastcal_twin
    fastcal_studies fastcal_service fastcal_tracking)
foreach(t ${FASTCAL_QUERY_TARGETS} ${FASTCAL_FULL_TARGETS})
  string(REGEX REPLACE "^fastcal_" "" export_name ${t})
  set_target_properties(${t} PROPERTIES EXPORT_NAME ${export_name})
endforeach()
add_library(fastcal_toolchain INTERFACE)
target_link_libraries(fastcal_toolchain INTERFACE ${FASTCAL_QUERY_TARGETS} ${FASTCAL_FULL_TARGETS})
set_target_properties(fastcal_toolchain PROPERTIES EXPORT_NAME fastcal)

install(TARGETS fastcal RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(TARGETS ${FASTCAL_QUERY_TARGETS} EXPORT fastcalQueryTargets ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(TARGETS ${FASTCAL_FULL_TARGETS} fastcal_toolchain EXPORT fastcalTargets ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})
foreach(module util geometry linalg fem fem/ccx models mesh database interp calib twin studies service tracking)
  install(DIRECTORY ${PROJECT_SOURCE_DIR}/${module}/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/fastcal/${module} FILES_MATCHING PATTERN "*.h"
          PATTERN "ccx" EXCLUDE)
endforeach()
install(DIRECTORY ${PROJECT_SOURCE_DIR}/models/fast/ DESTINATION ${CMAKE_INSTALL_DATADIR}/fastcal/models/fast)
foreach(script ${FASTCAL_SCRIPTS})
  install(PROGRAMS ${PROJECT_SOURCE_DIR}/scripts/${script} DESTINATION ${CMAKE_INSTALL_DATADIR}/fastcal/scripts)
endforeach()
install(PROGRAMS ${PROJECT_SOURCE_DIR}/scripts/slurm/submit.sh ${PROJECT_SOURCE_DIR}/scripts/slurm/shard.sbatch
        ${PROJECT_SOURCE_DIR}/scripts/slurm/merge.sbatch DESTINATION ${CMAKE_INSTALL_DATADIR}/fastcal/scripts/slurm)

set(FASTCAL_CMAKE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/fastcal)
install(EXPORT fastcalQueryTargets NAMESPACE fastcal:: DESTINATION ${FASTCAL_CMAKE_DIR})
install(EXPORT fastcalTargets NAMESPACE fastcal:: DESTINATION ${FASTCAL_CMAKE_DIR})
configure_package_config_file(${PROJECT_SOURCE_DIR}/cmake/fastcalConfig.cmake.in ${PROJECT_BINARY_DIR}/fastcalConfig.cmake
                              INSTALL_DESTINATION ${FASTCAL_CMAKE_DIR})
write_basic_package_version_file(${PROJECT_BINARY_DIR}/fastcalConfigVersion.cmake COMPATIBILITY SameMinorVersion)
install(FILES ${PROJECT_BINARY_DIR}/fastcalConfig.cmake ${PROJECT_BINARY_DIR}/fastcalConfigVersion.cmake DESTINATION ${FASTCAL_CMAKE_DIR})
