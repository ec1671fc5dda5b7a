# fastcal_ccx: the model as a CalculiX deck and CalculiX's results read back (the
# independent check of the FE solver).
add_library(fastcal_ccx ccx_deck.cc ccx_results.cc)
target_include_directories(fastcal_ccx PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/fastcal>)
target_link_libraries(fastcal_ccx PUBLIC fastcal_fem fastcal_util fmt::fmt)
