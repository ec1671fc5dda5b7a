# The lean query target's contract: a program linked against fastcal_query alone opens
# a database built by `fastcal build` and answers as `fastcal query` does, and its link
# closure holds nothing of the FE stack (Ceres, CHOLMOD, UMFPACK, OpenMP, BLAS, the
# GOMP_parallel override). Checked on the link line, on ldd and on the symbols.
add_executable(query_consumer query_consumer.cc)
target_link_libraries(query_consumer PRIVATE fastcal_query)
add_test(NAME interp/query_consumer
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/query_consumer_test.sh $<TARGET_FILE:fastcal> $<TARGET_FILE:query_consumer>
          ${CMAKE_CURRENT_BINARY_DIR}/CMakeFiles/query_consumer.dir/link.txt)
set_tests_properties(interp/query_consumer PROPERTIES LABELS cli TIMEOUT 300)
