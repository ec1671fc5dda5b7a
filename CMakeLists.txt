cmake_minimum_required(VERSION 3.18)
project(fastcal VERSION 0.1.0 LANGUAGES C CXX)

# Layering (dependencies run one way; see docs/architecture.md):
#   util, geometry, linalg -> fem (+ fem/ccx) -> models -> calib -> twin -> studies -> app
#   geometry -> mesh -> database -> interp (the query: no FE stack) -> service, studies, app
# fem knows nothing about files, HDF5 or the command line.

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_CXX_FLAGS_RELEASE "-O2 -DNDEBUG")
add_compile_options(-Wall -Wextra)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(Ceres REQUIRED)
find_package(OpenMP REQUIRED)
find_package(HDF5 REQUIRED COMPONENTS C HL)  # HL: the dimension scales (H5DS) of the database
find_package(ZLIB REQUIRED)
find_package(CLI11 REQUIRED)
find_package(tomlplusplus REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(spdlog REQUIRED)
find_package(fmt REQUIRED)
# Test-only dependencies: GoogleTest only when the tests are built. (The benchmarks are
# plain programs: they need no Google Benchmark.)
option(FASTCAL_BUILD_TESTS "Build the test suite (needs GoogleTest)" ON)
option(FASTCAL_BUILD_BENCHMARKS "Build the benchmark programs" ON)
option(FASTCAL_BUILD_PYTHON "Build the Python module (needs pybind11-dev and python3-dev)" ON)
if(FASTCAL_BUILD_TESTS)
  find_package(GTest REQUIRED)
endif()
include(GNUInstallDirs)

# SuiteSparse 5 (Debian 12) ships no CMake package: find CHOLMOD directly.
find_path(CHOLMOD_INCLUDE_DIR cholmod.h PATH_SUFFIXES suitesparse REQUIRED)
find_library(CHOLMOD_LIBRARY cholmod REQUIRED)
find_library(SUITESPARSECONFIG_LIBRARY suitesparseconfig REQUIRED)
find_library(UMFPACK_LIBRARY umfpack REQUIRED)
add_library(fastcal_cholmod INTERFACE)
target_include_directories(fastcal_cholmod INTERFACE ${CHOLMOD_INCLUDE_DIR})
target_link_libraries(fastcal_cholmod INTERFACE ${CHOLMOD_LIBRARY} ${UMFPACK_LIBRARY} ${SUITESPARSECONFIG_LIBRARY})

find_program(CCX_EXECUTABLE ccx)
find_program(SYSTEM_PYTHON3 NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)

# The data the program finds relative to itself (util/install_dirs.h): the bundled model
# and the scripts, installed in <prefix>/share/fastcal and staged in the build tree in
# <build>/share/fastcal (one level above every program of the build tree).
set(FASTCAL_STAGED_DATA_DIR "${PROJECT_BINARY_DIR}/share/fastcal")
set(FASTCAL_SCRIPTS check_equilibrium.py compare_databases.py plot_diff.py plot_error_study.py plot_tracking.py plot_twin.py)

add_subdirectory(util)
add_subdirectory(geometry)
add_subdirectory(linalg)
add_subdirectory(fem)
add_subdirectory(models)
add_subdirectory(mesh)
add_subdirectory(database)
add_subdirectory(calib)
add_subdirectory(interp)
add_subdirectory(service)
add_subdirectory(tracking)
add_subdirectory(twin)
add_subdirectory(studies)
add_subdirectory(app)
if(FASTCAL_BUILD_PYTHON)
  add_subdirectory(python)
endif()
if(FASTCAL_BUILD_TESTS)
  enable_testing()
  include(GoogleTest)
  add_subdirectory(tests)
endif()
if(FASTCAL_BUILD_BENCHMARKS)
  add_subdirectory(benchmarks)
endif()
include(cmake/install.cmake)
