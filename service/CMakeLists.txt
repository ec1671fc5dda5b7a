# fastcal_service: the stroke service (docs/service.md): a resident HTTP/1.1 + JSON query
# server with safety checks, hot reload, metrics and bearer-token security. Links the
# query library only (no FE stack); HTTP by Debian's cpp-httplib (built with OpenSSL,
# zlib and brotli: its pkg-config flags must be used for a matching ABI; the service
# itself speaks plain HTTP, no TLS), JSON by nlohmann-json, TOML by toml++.
find_package(PkgConfig REQUIRED)
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET GLOBAL cpp-httplib)
find_package(Threads REQUIRED)
add_library(fastcal_service safety_limits.cc metrics.cc request.cc guarded_http.cc json_number.cc server.cc)
target_include_directories(fastcal_service PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/fastcal>)
target_link_libraries(fastcal_service PUBLIC fastcal_query nlohmann_json::nlohmann_json
  PRIVATE PkgConfig::HTTPLIB tomlplusplus::tomlplusplus spdlog::spdlog fmt::fmt Threads::Threads)
