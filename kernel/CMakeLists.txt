# The render kernel: one static library per stage folder (kernel/README.md), none linking SimGrid
# or Python. What each stage may use is the table in kernel/layout.cmake; the configure checks
# it below, for the libraries each stage links and for every #include of the folder's sources
# (a forbidden one stops the configure, naming file and line).
include(${CMAKE_CURRENT_SOURCE_DIR}/layout.cmake)

# sortlast_kernel_stage(<stage> <glob>...): the library sortlast_<stage> of the sources matching
# the globs (relative to this folder), with the kernel's common settings.
function(sortlast_kernel_stage stage)
  list(TRANSFORM ARGN PREPEND ${CMAKE_CURRENT_SOURCE_DIR}/)
  file(GLOB sources CONFIGURE_DEPENDS ${ARGN})
  add_library(sortlast_${stage} STATIC ${sources})
  target_include_directories(sortlast_${stage} PUBLIC ${PROJECT_SOURCE_DIR})
  target_compile_options(sortlast_${stage} PRIVATE ${SORTLAST_ARCH_FLAGS})
  set_target_properties(sortlast_${stage} PROPERTIES POSITION_INDEPENDENT_CODE ON)
endfunction()

# util/*.cpp as a glob: new utilities join the library without an edit here.
sortlast_kernel_stage(util util/*.cpp)
target_link_libraries(sortlast_util PUBLIC pugixml::pugixml PRIVATE sortlast_warnings)

sortlast_kernel_stage(render render/*.cpp)
target_link_libraries(sortlast_render PUBLIC sortlast_util glm::glm Threads::Threads
  PRIVATE sortlast_warnings OpenEXR::OpenEXR PNG::PNG ZLIB::ZLIB)

sortlast_kernel_stage(data data/*.cpp data/io/*.cpp data/generators/*.cpp)
target_link_libraries(sortlast_data PUBLIC sortlast_render sortlast_util
  PRIVATE sortlast_warnings ZLIB::ZLIB LibArchive::LibArchive)
# DICOM series (data/io/dicom.cpp) through GDCM: Debian's libgdcm-dev, config mode. Its headers
# are system headers here, so that the project's warnings do not apply to them.
find_package(GDCM 3 CONFIG REQUIRED)
target_include_directories(sortlast_data SYSTEM PRIVATE ${GDCM_INCLUDE_DIRS})
target_link_libraries(sortlast_data PRIVATE gdcmMSFF)

sortlast_kernel_stage(scene scene/*.cpp)
target_link_libraries(sortlast_scene PUBLIC sortlast_data sortlast_render sortlast_util
  PRIVATE sortlast_warnings)

sortlast_kernel_stage(verify verify/*.cpp)
target_link_libraries(sortlast_verify PUBLIC sortlast_render sortlast_util
  PRIVATE sortlast_warnings)

sortlast_kernel_stage(cluster cluster/*.cpp cluster/strategies/*.cpp)
target_link_libraries(sortlast_cluster PUBLIC sortlast_render sortlast_util
  PRIVATE sortlast_warnings PkgConfig::LZO2)

# The whole kernel, for the simulator, the tests and the bindings.
add_library(sortlast_kernel INTERFACE)
foreach(_stage IN LISTS SORTLAST_KERNEL_STAGES)
  target_link_libraries(sortlast_kernel INTERFACE sortlast_${_stage})
endforeach()

sortlast_check_kernel_links()
sortlast_check_kernel_includes(${CMAKE_CURRENT_SOURCE_DIR})

# The `sortlast` executable is defined in sim/CMakeLists.txt (its sources are in sim/cli/): every
# subcommand lives there, while everything in this directory stays free of SimGrid.
