# cmake --install: the module libraries and their headers
# (include/pprnet/<module>/), the pprnet CLI (bin/), the shipped models
# (share/pprnet/models/), LICENSE/NOTICE, and two ways for a program to
# use the library:
#   CMake       find_package(pprnet) → pprnet::pprnet, pprnet::<module>
#               (lib/cmake/pprnet/: config, version, targets, the
#               dependency finder)
#   pkg-config  pprnet.pc (lib/pkgconfig/)
# Both are relocatable: `cmake --install build --prefix DIR` works for any DIR.
# pprnet::pprnet (every module) also exists when pprnet is added as a
# subdirectory, where the install rules are off by default (PPRNET_INSTALL).
include(CMakePackageConfigHelpers)

set(PPRNET_INSTALL_CMAKEDIR ${CMAKE_INSTALL_LIBDIR}/cmake/pprnet)
set(PPRNET_INSTALL_MODELSDIR ${CMAKE_INSTALL_DATADIR}/pprnet/models)

# The library as one target: every module.
add_library(pprnet_library INTERFACE)
target_link_libraries(pprnet_library INTERFACE ${PPRNET_ALL_MODULES})
set_target_properties(pprnet_library PROPERTIES EXPORT_NAME pprnet)
add_library(pprnet::pprnet ALIAS pprnet_library)

foreach(w ${PPRNET_DEP_WRAPPERS})
  string(REGEX REPLACE "^pprnet_" "dep_" n ${w})
  set_target_properties(${w} PROPERTIES EXPORT_NAME ${n})
endforeach()

if(NOT PPRNET_INSTALL)
  return()
endif()

install(TARGETS ${PPRNET_ALL_MODULES} pprnet_library ${PPRNET_DEP_WRAPPERS}
  EXPORT pprnetTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
  RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(DIRECTORY ${PROJECT_SOURCE_DIR}/src/pprnet DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}
  FILES_MATCHING PATTERN "*.h" PATTERN "*.cuh")

# The CLI finds libpprnet_ops.so next to it, and LibTorch where it was linked.
install(TARGETS pprnet RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
set_target_properties(pprnet PROPERTIES
  INSTALL_RPATH "$ORIGIN/../${CMAKE_INSTALL_LIBDIR}" INSTALL_RPATH_USE_LINK_PATH ON)
if(TARGET pprnet_ops)
  set_target_properties(pprnet_ops PROPERTIES INSTALL_RPATH_USE_LINK_PATH ON)
endif()

install(DIRECTORY ${PROJECT_SOURCE_DIR}/models/ DESTINATION ${PPRNET_INSTALL_MODELSDIR})
install(FILES ${PROJECT_SOURCE_DIR}/LICENSE ${PROJECT_SOURCE_DIR}/NOTICE
  DESTINATION ${CMAKE_INSTALL_DOCDIR})

# --- CMake package --------------------------------------------------------
install(EXPORT pprnetTargets NAMESPACE pprnet:: DESTINATION ${PPRNET_INSTALL_CMAKEDIR})
configure_package_config_file(${PROJECT_SOURCE_DIR}/cmake/pprnetConfig.cmake.in
  ${PROJECT_BINARY_DIR}/pprnetConfig.cmake
  INSTALL_DESTINATION ${PPRNET_INSTALL_CMAKEDIR}
  PATH_VARS CMAKE_INSTALL_INCLUDEDIR CMAKE_INSTALL_BINDIR PPRNET_INSTALL_MODELSDIR)
# 0.x: a minor version may break the API.
write_basic_package_version_file(${PROJECT_BINARY_DIR}/pprnetConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES
  ${PROJECT_BINARY_DIR}/pprnetConfig.cmake
  ${PROJECT_BINARY_DIR}/pprnetConfigVersion.cmake
  ${PROJECT_SOURCE_DIR}/cmake/pprnetFindDependencies.cmake
  DESTINATION ${PPRNET_INSTALL_CMAKEDIR})

# --- pkg-config -------------------------------------------------------------
# Link flags of targets without a .pc file of their own (LibTorch, Embree,
# HACD, cpp-httplib): library files of imported targets, followed through
# their interface links; targets that a Requires entry covers are skipped.
function(_pprnet_pc_location out target)
  set(loc "")
  if(TARGET ${target})
    get_target_property(configs ${target} IMPORTED_CONFIGURATIONS)
    foreach(c ${configs})
      get_target_property(loc ${target} IMPORTED_LOCATION_${c})
      if(loc)
        break()
      endif()
    endforeach()
    if(NOT loc)
      get_target_property(loc ${target} IMPORTED_LOCATION)
    endif()
  endif()
  set(${out} "${loc}" PARENT_SCOPE)
endfunction()

function(_pprnet_pc_flatten out)
  set(result "")
  set(queue ${ARGN})
  set(seen "")
  while(queue)
    list(POP_FRONT queue item)
    if(item IN_LIST seen)
      continue()
    endif()
    list(APPEND seen "${item}")
    if(item MATCHES "^(PkgConfig::|Eigen3::|nlohmann_json::|fmt::|spdlog::|nanoflann::|assimp::|PNG::|ZLIB::|opencv_|Threads::|OpenMP::)")
      continue()
    endif()
    # LibTorch: -Wl,--no-as-needed,"$<TARGET_FILE:torch_cpu>" -Wl,--as-needed
    if(item MATCHES "^(-Wl,--no-as-needed,)?\"?\\$<TARGET_FILE:([^>]+)>\"?( -Wl,--as-needed)?$")
      _pprnet_pc_location(loc ${CMAKE_MATCH_2})
      if(loc AND CMAKE_MATCH_1)
        list(APPEND result -Wl,--no-as-needed "${loc}" -Wl,--as-needed)
      elseif(loc)
        list(APPEND result "${loc}")
      endif()
      continue()
    elseif(item MATCHES "\\$<")
      continue()
    endif()
    if(TARGET ${item})
      get_target_property(type ${item} TYPE)
      if(NOT type STREQUAL "INTERFACE_LIBRARY")
        _pprnet_pc_location(loc ${item})
        if(loc)
          list(APPEND result "${loc}")
        endif()
      endif()
      get_target_property(deps ${item} INTERFACE_LINK_LIBRARIES)
      if(deps)
        list(APPEND queue ${deps})
      endif()
    elseif(item MATCHES "^-" OR IS_ABSOLUTE "${item}")
      list(APPEND result "${item}")
    elseif(item)
      list(APPEND result "-l${item}")
    endif()
  endwhile()
  set(${out} "${result}" PARENT_SCOPE)
endfunction()

set(_libs "")
set(_modules ${PPRNET_ALL_MODULES})
list(REVERSE _modules)  # declared after their dependencies: reversed is link order
foreach(m ${_modules})
  get_target_property(type ${m} TYPE)
  if(NOT type STREQUAL "INTERFACE_LIBRARY")
    list(APPEND _libs "-l${m}")
  endif()
endforeach()
set(_flat_from pprnet_embree pprnet_httplib ${PPRNET_HACD64})
if(PPRNET_WITH_TORCH)
  list(APPEND _flat_from pprnet_torch)
endif()
_pprnet_pc_flatten(_third ${_flat_from})
list(APPEND _libs ${_third} ${OpenMP_CXX_FLAGS} -pthread)
set(_cflags ${OpenMP_CXX_FLAGS})
if(PPRNET_WITH_TORCH)
  foreach(d ${TORCH_INCLUDE_DIRS})
    if(NOT d IN_LIST CMAKE_CXX_IMPLICIT_INCLUDE_DIRECTORIES)
      list(APPEND _cflags "-I${d}")
    endif()
  endforeach()
  list(APPEND _cflags ${PPRNET_TORCH_FLAGS})
  if(PPRNET_WITH_CUDA)
    list(APPEND _cflags -DPPRNET_WITH_CUDA=1)
  endif()
endif()
list(APPEND _cflags -DBT_USE_DOUBLE_PRECISION)
list(REMOVE_DUPLICATES _cflags)
string(REPLACE ";" " " PPRNET_PC_LIBS "${_libs}")
string(REPLACE ";" " " PPRNET_PC_CFLAGS "${_cflags}")
set(PPRNET_PC_REQUIRES
    "eigen3 nlohmann_json spdlog fmt libpng assimp bullet-float64 opencv4 nanoflann")
file(RELATIVE_PATH _up /x/${CMAKE_INSTALL_LIBDIR}/pkgconfig /x)
string(REGEX REPLACE "/$" "" _up "${_up}")
set(PPRNET_PC_PREFIX "\${pcfiledir}/${_up}")
set(PPRNET_PC_LIBDIR "\${prefix}/${CMAKE_INSTALL_LIBDIR}")
set(PPRNET_PC_INCLUDEDIR "\${prefix}/${CMAKE_INSTALL_INCLUDEDIR}")
set(PPRNET_PC_MODELSDIR "\${prefix}/${PPRNET_INSTALL_MODELSDIR}")
configure_file(${PROJECT_SOURCE_DIR}/cmake/pprnet.pc.in ${PROJECT_BINARY_DIR}/pprnet.pc @ONLY)
install(FILES ${PROJECT_BINARY_DIR}/pprnet.pc DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig)
