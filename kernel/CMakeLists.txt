# The render kernel: links neither SimGrid nor Python (checked below).
file(GLOB SORTLAST_KERNEL_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/io/*.cpp ${CMAKE_CURRENT_SOURCE_DIR}/generators/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/util/*.cpp)
add_library(sortlast_kernel STATIC ${SORTLAST_KERNEL_SOURCES})
target_include_directories(sortlast_kernel PUBLIC ${PROJECT_SOURCE_DIR})
target_compile_options(sortlast_kernel PRIVATE ${SORTLAST_ARCH_FLAGS})
set_target_properties(sortlast_kernel PROPERTIES POSITION_INDEPENDENT_CODE ON)
target_link_libraries(sortlast_kernel
  PUBLIC glm::glm Threads::Threads pugixml::pugixml
  PRIVATE sortlast_warnings OpenEXR::OpenEXR PNG::PNG ZLIB::ZLIB LibArchive::LibArchive
          PkgConfig::LZO2)

get_target_property(_kernel_links sortlast_kernel LINK_LIBRARIES)
foreach(_lib IN LISTS _kernel_links)
  if(_lib MATCHES "[Ss]im[Gg]rid|[Pp]ython|pybind11")
    message(FATAL_ERROR "sortlast_kernel must not link ${_lib}: the kernel builds without "
      "SimGrid and Python")
  endif()
endforeach()

# The `sortlast` executable is defined in sim/CMakeLists.txt: its `run` command needs the
# simulator, while everything in this directory stays free of SimGrid.
