add_library(fastcal_fem
  structure.cc elements.cc assembler.cc serial_openmp.cc rounded_solve.cc rounded_factor.cc sparse_cholesky.cc sparse_lu.cc equilibrium.cc form_finding.cc ccx_deck.cc ccx_results.cc)
target_include_directories(fastcal_fem PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(fastcal_fem PUBLIC Eigen3::Eigen fmt::fmt Ceres::ceres PRIVATE fastcal_cholmod
  OpenMP::OpenMP_CXX ${CMAKE_DL_LIBS})  # serial_openmp.cc: runs CHOLMOD's OpenMP regions serially
# The single-precision triangular solves are the inner loop of every Newton-Krylov
# iteration: vectorised (-O3; the dot products' sums may be reassociated) and cloned per
# instruction-set level (rounded_solve.h).
set_source_files_properties(rounded_solve.cc PROPERTIES COMPILE_OPTIONS "-O3;-fassociative-math;-fno-signed-zeros;-fno-trapping-math")
