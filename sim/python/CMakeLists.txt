# The Python module `_sortlast` and the package `sortlast` around it. The binding sources (of the
# kernel's types and of the simulator's) live here and are compiled only into this module, so the
# kernel and simulator libraries stay free of Python. The importable package is assembled in
# the build tree (build/python/sortlast: the .py files and the extension); bootstrap.sh points
# the project's venv at it, and `pip install .` (scikit-build-core) installs the same files.
if(NOT SORTLAST_PYTHON_MODULE)
  return()
endif()

set(SORTLAST_PYTHON_PACKAGE_DIR ${PROJECT_BINARY_DIR}/python/sortlast)
file(GLOB SORTLAST_BINDING_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
# NO_EXTRAS: no link-time optimisation or stripping; the bindings are not the hot path and the
# link stays quick on a 2-core machine.
pybind11_add_module(_sortlast MODULE NO_EXTRAS ${SORTLAST_BINDING_SOURCES})
target_include_directories(_sortlast PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(_sortlast PRIVATE sortlast_sim sortlast_warnings)
# Unity batches of four: a binding source spends most of its compile (~11 s of CPU here) parsing
# pybind11, so the seven sources in two batches (one per core of a 2-core CI machine) take about
# half the CPU time (41 s against ~80 s).
set_target_properties(_sortlast PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${SORTLAST_PYTHON_PACKAGE_DIR}
                                           UNITY_BUILD ON UNITY_BUILD_BATCH_SIZE 4)

# The pure-Python part, copied on every build so that edits reach the build tree's package.
file(GLOB SORTLAST_PYTHON_FILES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/sortlast/*.py)
set(_copied "")
foreach(_file IN LISTS SORTLAST_PYTHON_FILES)
  get_filename_component(_name ${_file} NAME)
  add_custom_command(OUTPUT ${SORTLAST_PYTHON_PACKAGE_DIR}/${_name}
    COMMAND ${CMAKE_COMMAND} -E copy_if_different ${_file} ${SORTLAST_PYTHON_PACKAGE_DIR}/${_name}
    DEPENDS ${_file} VERBATIM)
  list(APPEND _copied ${SORTLAST_PYTHON_PACKAGE_DIR}/${_name})
endforeach()
add_custom_target(sortlast_python_package ALL DEPENDS ${_copied})
add_dependencies(_sortlast sortlast_python_package)

# `pip install .`: scikit-build-core installs the .py files itself (pyproject.toml,
# wheel.packages); the extension goes next to them.
if(SKBUILD)
  install(TARGETS _sortlast LIBRARY DESTINATION sortlast)
endif()
