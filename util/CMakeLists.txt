# fastcal_util: small helpers every library may use (atomic file output, SHA-256, number lists, running a program, CSV tables with named columns, the UTC time as text).
find_package(OpenSSL REQUIRED)
add_library(fastcal_util file.cc random.cc parse.cc process.cc csv_table.cc install_dirs.cc utc_time.cc)
target_include_directories(fastcal_util PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/fastcal>)
target_link_libraries(fastcal_util PUBLIC fmt::fmt PRIVATE OpenSSL::Crypto)
