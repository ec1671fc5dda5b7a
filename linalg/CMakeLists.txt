# fastcal_linalg: sparse Cholesky (CHOLMOD) and LU (UMFPACK), the rounded
# single-precision factor and its solves, the serial-OpenMP scope, GMRES.
add_library(fastcal_linalg sparse_cholesky.cc sparse_lu.cc rounded_factor.cc rounded_solve.cc serial_openmp.cc gmres.cc)
target_include_directories(fastcal_linalg PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/fastcal>)
target_link_libraries(fastcal_linalg PUBLIC Eigen3::Eigen fmt::fmt fastcal_cholmod
  PRIVATE OpenMP::OpenMP_CXX ${CMAKE_DL_LIBS})  # serial_openmp.cc: runs CHOLMOD's OpenMP regions serially
# The single-precision triangular solves are the inner loop of every Newton-Krylov
# iteration: vectorised (-O3; the dot products' sums may be reassociated) and cloned per
# instruction-set level (rounded_solve.h).
set_source_files_properties(rounded_solve.cc PROPERTIES COMPILE_OPTIONS "-O3;-fassociative-math;-fno-signed-zeros;-fno-trapping-math")
