# fastcal_models: the model file, the geometry tables, the FAST structure and its
# form-found base state.
add_library(fastcal_models csv.cc parameters.cc model_config.cc geometry.cc reflector_model.cc model_variant.cc)
target_include_directories(fastcal_models PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/fastcal>)
target_link_libraries(fastcal_models PUBLIC fastcal_fem fastcal_geometry tomlplusplus::tomlplusplus fmt::fmt PRIVATE fastcal_util)
