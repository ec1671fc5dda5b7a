# The `fastcal` Python module (docs/python.md): pybind11 bindings of the lean query
# (fastcal_query only: no FE stack). Built against Debian's pybind11-dev and the system
# Python 3; installed in <prefix>/${FASTCAL_PYTHON_INSTALL_DIR} (beside the package).
find_package(Python3 REQUIRED COMPONENTS Interpreter Development.Module)
find_package(pybind11 REQUIRED CONFIG)
set(FASTCAL_PYTHON_INSTALL_DIR "${CMAKE_INSTALL_LIBDIR}/python3/dist-packages" CACHE STRING
    "Where the Python module is installed, relative to the prefix")
# The module is a shared object: the query closure is compiled position-independent.
set_target_properties(fastcal_query fastcal_database fastcal_mesh fastcal_geometry fastcal_util PROPERTIES POSITION_INDEPENDENT_CODE ON)
pybind11_add_module(fastcal_python fastcal_module.cc)
set_target_properties(fastcal_python PROPERTIES OUTPUT_NAME fastcal)
target_link_libraries(fastcal_python PRIVATE fastcal_query)
install(TARGETS fastcal_python LIBRARY DESTINATION ${FASTCAL_PYTHON_INSTALL_DIR})
