# CTest layout:kernel-includes: the kernel's dependency check (kernel/layout.cmake), the one the
# configure runs, must pass on the repository's tree and must stop a configure on a copy of it
# with forbidden includes, naming each file, line and include.
#   cmake -DSOURCE_DIR=<repository> -DWORK_DIR=<scratch folder> -P tests/layout/layout_check.cmake
cmake_minimum_required(VERSION 3.25)
foreach(var SOURCE_DIR WORK_DIR)
  if(NOT ${var})
    message(FATAL_ERROR "layout_check.cmake needs -D${var}=...")
  endif()
endforeach()
include(${SOURCE_DIR}/kernel/layout.cmake)

# 1. The repository's own tree is clean.
sortlast_scan_kernel_includes(${SOURCE_DIR}/kernel violations)
if(violations)
  string(REPLACE ";" "\n  " listed "${violations}")
  message(FATAL_ERROR "the kernel's includes break kernel/layout.cmake:\n  ${listed}")
endif()

# 2. A copy of the kernel's sources, and a project whose configure runs the check as
# kernel/CMakeLists.txt does.
set(tree ${WORK_DIR}/tree)
file(REMOVE_RECURSE ${WORK_DIR})
file(COPY ${SOURCE_DIR}/kernel DESTINATION ${tree}
  FILES_MATCHING PATTERN "*.h" PATTERN "*.cpp" PATTERN "layout.cmake")
file(WRITE ${WORK_DIR}/project/CMakeLists.txt
  "cmake_minimum_required(VERSION 3.25)\n"
  "project(layout_check NONE)\n"
  "include(${tree}/kernel/layout.cmake)\n"
  "sortlast_check_kernel_includes(${tree}/kernel)\n")

function(configure_copy result_var output_var)
  file(REMOVE_RECURSE ${WORK_DIR}/project/build)
  execute_process(COMMAND ${CMAKE_COMMAND} -S ${WORK_DIR}/project -B ${WORK_DIR}/project/build
    RESULT_VARIABLE result OUTPUT_VARIABLE out ERROR_VARIABLE err)
  set(${result_var} ${result} PARENT_SCOPE)
  set(${output_var} "${out}${err}" PARENT_SCOPE)
endfunction()

configure_copy(result output)
if(NOT result EQUAL 0)
  message(FATAL_ERROR "the configure of the unchanged copy failed:\n${output}")
endif()

# 3. Forbidden includes appended to the copy: each must be reported at its line.
#   render/ must never include cluster/; util/ includes nothing else in kernel/; no stage
#   includes the simulator.
set(cases
  "render/raycaster.h|kernel/cluster/communicator.h|render/ may include util, not cluster/"
  "util/error.h|kernel/render/image.h|util/ may include no other stage, not render/"
  "data/dataset.cpp|sim/runner.h|the kernel builds without the simulator")
set(expected "")
foreach(case IN LISTS cases)
  string(REPLACE "|" ";" fields "${case}")
  list(GET fields 0 file)
  list(GET fields 1 include)
  list(GET fields 2 reason)
  file(READ ${tree}/kernel/${file} content)
  string(REGEX MATCHALL "\n" newlines "${content}")
  list(LENGTH newlines line)
  math(EXPR line "${line} + 1")
  file(APPEND ${tree}/kernel/${file} "#include \"${include}\"\n")
  list(APPEND expected "kernel/${file}:${line}: #include \"${include}\": ${reason}")
endforeach()

configure_copy(result output)
if(result EQUAL 0)
  message(FATAL_ERROR "the configure accepted forbidden includes:\n${output}")
endif()
foreach(message IN LISTS expected)
  string(FIND "${output}" "${message}" found)
  if(found EQUAL -1)
    message(FATAL_ERROR "the configure failed without reporting\n  ${message}\n"
      "Its output:\n${output}")
  endif()
endforeach()
message(STATUS "layout check: the tree is clean; a copy with forbidden includes fails the "
  "configure:\n${output}")
