# The kernel's stage folders and what each may use (kernel/README.md). One table, read by
# kernel/CMakeLists.txt at configure time (the libraries each stage links, and every #include of
# its sources) and by tests/layout/layout_check.cmake, which shows that the same check fails on a
# forbidden include.
#
# SORTLAST_KERNEL_STAGES: the folders under kernel/, each the static library sortlast_<stage>,
# every one listed after the stages it may use. SORTLAST_KERNEL_ALLOWED_<stage>: the other stages
# its sources may include and its library may link. Nothing under kernel/ may include the
# simulator (sim/), SimGrid or Python.
set(SORTLAST_KERNEL_STAGES util render data scene verify cluster)
set(SORTLAST_KERNEL_ALLOWED_util "")
set(SORTLAST_KERNEL_ALLOWED_render util)
set(SORTLAST_KERNEL_ALLOWED_data render util)
set(SORTLAST_KERNEL_ALLOWED_scene data render util)
set(SORTLAST_KERNEL_ALLOWED_verify render util)
set(SORTLAST_KERNEL_ALLOWED_cluster render util)

# Includes no kernel source may have, whatever its stage (regular expressions on the path).
set(SORTLAST_KERNEL_FORBIDDEN_INCLUDES "^sim/" "^simgrid/" "^pybind11/" "^Python\\.h$")

# The 1-based line of the first occurrence of `text` in the file `path`.
function(_sortlast_line_of path text out_var)
  file(READ "${path}" content)
  string(FIND "${content}" "${text}" position)
  set(line 0)
  if(position GREATER_EQUAL 0)
    string(SUBSTRING "${content}" 0 ${position} before)
    string(REGEX MATCHALL "\n" newlines "${before}")
    list(LENGTH newlines line)
    math(EXPR line "${line} + 1")
  endif()
  set(${out_var} ${line} PARENT_SCOPE)
endfunction()

# Why `include` (a path as written between the quotes or brackets) is not allowed in a source
# of `stage`; empty when it is allowed.
function(_sortlast_include_violation stage include out_var)
  set(reason "")
  foreach(pattern IN LISTS SORTLAST_KERNEL_FORBIDDEN_INCLUDES)
    if(include MATCHES "${pattern}")
      set(reason "the kernel builds without the simulator, SimGrid and Python")
    endif()
  endforeach()
  if(include MATCHES "^kernel/([^/]+)/")
    set(target "${CMAKE_MATCH_1}")
    list(FIND SORTLAST_KERNEL_STAGES "${target}" known)
    list(FIND SORTLAST_KERNEL_ALLOWED_${stage} "${target}" allowed)
    if(known EQUAL -1)
      set(reason "kernel/${target}/ is not a stage folder (${SORTLAST_KERNEL_STAGES})")
    elseif(NOT target STREQUAL stage AND allowed EQUAL -1)
      set(uses "${SORTLAST_KERNEL_ALLOWED_${stage}}")
      if(uses STREQUAL "")
        set(uses "no other stage")
      endif()
      string(REPLACE ";" ", " uses "${uses}")
      set(reason "${stage}/ may include ${uses}, not ${target}/")
    endif()
  elseif(include MATCHES "^kernel/[^/]+$")
    set(reason "every kernel header lives in a stage folder (kernel/<stage>/...)")
  endif()
  set(${out_var} "${reason}" PARENT_SCOPE)
endfunction()

# Scans every .h and .cpp under kernel_dir/<stage>/ for includes the table does not allow and sets
# out_var to the list of messages "kernel/<stage>/<file>:<line>: #include ...: <why>" (empty when
# the tree is clean). Files directly in kernel_dir are refused too: every source has a stage.
function(sortlast_scan_kernel_includes kernel_dir out_var)
  set(violations "")
  file(GLOB stray RELATIVE "${kernel_dir}" "${kernel_dir}/*.h" "${kernel_dir}/*.cpp")
  foreach(file IN LISTS stray)
    list(APPEND violations "kernel/${file}: not in a stage folder (${SORTLAST_KERNEL_STAGES})")
  endforeach()
  foreach(stage IN LISTS SORTLAST_KERNEL_STAGES)
    file(GLOB_RECURSE sources RELATIVE "${kernel_dir}" "${kernel_dir}/${stage}/*.h"
      "${kernel_dir}/${stage}/*.cpp")
    list(SORT sources)
    foreach(file IN LISTS sources)
      file(STRINGS "${kernel_dir}/${file}" lines REGEX "^[ \t]*#[ \t]*include[ \t]*[\"<]")
      foreach(line IN LISTS lines)
        if(NOT line MATCHES "#[ \t]*include[ \t]*[\"<]([^\">]+)[\">]")
          continue()
        endif()
        _sortlast_include_violation(${stage} "${CMAKE_MATCH_1}" reason)
        if(reason)
          _sortlast_line_of("${kernel_dir}/${file}" "${line}" number)
          string(STRIP "${line}" shown)
          list(APPEND violations "kernel/${file}:${number}: ${shown}: ${reason}")
        endif()
      endforeach()
    endforeach()
  endforeach()
  set(${out_var} "${violations}" PARENT_SCOPE)
endfunction()

# Configure-time rule: FATAL_ERROR listing every include the table does not allow.
function(sortlast_check_kernel_includes kernel_dir)
  sortlast_scan_kernel_includes("${kernel_dir}" violations)
  if(violations)
    list(LENGTH violations count)
    string(REPLACE ";" "\n  " listed "${violations}")
    message(FATAL_ERROR "kernel layout: ${count} include(s) the allowed dependencies "
      "(kernel/layout.cmake) do not permit:\n  ${listed}")
  endif()
endfunction()

# Configure-time rule for the libraries: each sortlast_<stage> links only allowed stages, and no
# kernel library links SimGrid or Python.
function(sortlast_check_kernel_links)
  foreach(stage IN LISTS SORTLAST_KERNEL_STAGES)
    get_target_property(links sortlast_${stage} LINK_LIBRARIES)
    if(NOT links)
      set(links "")
    endif()
    foreach(lib IN LISTS links)
      if(lib MATCHES "[Ss]im[Gg]rid|[Pp]ython|pybind11")
        message(FATAL_ERROR "sortlast_${stage} must not link ${lib}: the kernel builds without "
          "SimGrid and Python")
      endif()
      if(lib MATCHES "^sortlast_(.+)$" AND NOT lib STREQUAL "sortlast_warnings")
        list(FIND SORTLAST_KERNEL_ALLOWED_${stage} "${CMAKE_MATCH_1}" allowed)
        if(allowed EQUAL -1)
          message(FATAL_ERROR "sortlast_${stage} links ${lib}, which kernel/layout.cmake does "
            "not allow (${stage} may use: ${SORTLAST_KERNEL_ALLOWED_${stage}})")
        endif()
      endif()
    endforeach()
  endforeach()
endfunction()
