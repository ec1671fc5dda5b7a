# A downstream project: finds an installed fastcal (find_package(fastcal)) and builds
# two programs against it, one on the lean query alone (fastcal::query) and one on the
# full toolchain (fastcal::fastcal). Configured and run by downstream_test.sh against a
# temporary install prefix; not part of the fastcal build itself.
cmake_minimum_required(VERSION 3.18)
project(fastcal_downstream LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)

find_package(fastcal 0.1 REQUIRED COMPONENTS query)
# The same program as the fastcal build's own lean-query consumer (one source).
add_executable(downstream_query ${CMAKE_CURRENT_SOURCE_DIR}/../query_consumer/query_consumer.cc)
target_link_libraries(downstream_query PRIVATE fastcal::query)

find_package(fastcal 0.1 REQUIRED COMPONENTS toolchain)
add_executable(downstream_model downstream_model.cc)
target_link_libraries(downstream_model PRIVATE fastcal::fastcal)
