# fastcal_database: the HDF5 database format (docs/database.md), the rule for a
# temperature list, the build journal and the merge of shards. No model code: HDF5 (and its
# high-level library for the dimension scales), the paraboloid (geometry),
# zlib, the layout (mesh) and fmt.
add_library(fastcal_database database.cc mapped_memory.cc diff.cc fletcher32.cc journal.cc merge.cc temperature_list.cc)
target_include_directories(fastcal_database PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/fastcal>)
target_link_libraries(fastcal_database PUBLIC fastcal_mesh fmt::fmt PRIVATE fastcal_util fastcal_geometry HDF5::HDF5 hdf5::hdf5_hl ZLIB::ZLIB)
# The Fletcher-32 block sums vectorise at -O3 (4-5 GB/s per core here, ~10x the -O2 loop).
set_source_files_properties(fletcher32.cc PROPERTIES COMPILE_OPTIONS "-O3")
