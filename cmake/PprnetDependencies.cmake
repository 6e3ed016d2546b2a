# All third-party dependencies come from the system (Debian packages);
# nothing is downloaded at configure or build time. Those of the library are
# found by pprnetFindDependencies.cmake (shipped with the installed package,
# so find_package(pprnet) finds them again); some are wrapped here in an
# interface target named pprnet_<dep> so modules declare what they use
# (exported as pprnet::dep_<dep>).
set(pprnet_WITH_TORCH ${PPRNET_WITH_TORCH})
include(pprnetFindDependencies)
find_package(CLI11 REQUIRED)

add_library(pprnet_nanoflann INTERFACE)
target_link_libraries(pprnet_nanoflann INTERFACE nanoflann::nanoflann)

add_library(pprnet_assimp INTERFACE)
if(TARGET assimp::assimp)
  target_link_libraries(pprnet_assimp INTERFACE assimp::assimp)
else()
  target_include_directories(pprnet_assimp INTERFACE ${ASSIMP_INCLUDE_DIRS})
  target_link_libraries(pprnet_assimp INTERFACE ${ASSIMP_LIBRARIES})
endif()

# Bullet: the double-precision build is used: the single-precision one hides
# interpenetrations of several millimetres between hulls at part scale
# (SPEC 7).
find_library(PPRNET_HACD64 NAMES HACD-float64 REQUIRED)
add_library(pprnet_bullet INTERFACE)
target_link_libraries(pprnet_bullet INTERFACE PkgConfig::BULLET64 ${PPRNET_HACD64})
target_compile_definitions(pprnet_bullet INTERFACE BT_USE_DOUBLE_PRECISION)

add_library(pprnet_embree INTERFACE)
if(TARGET embree)
  target_link_libraries(pprnet_embree INTERFACE embree)
else()
  target_include_directories(pprnet_embree INTERFACE ${EMBREE_INCLUDE_DIRS})
  target_link_libraries(pprnet_embree INTERFACE ${EMBREE_LIBRARY})
endif()

find_path(PPRNET_HTTPLIB_INCLUDE httplib.h REQUIRED)
add_library(pprnet_httplib INTERFACE)
target_include_directories(pprnet_httplib INTERFACE ${PPRNET_HTTPLIB_INCLUDE})
target_link_libraries(pprnet_httplib INTERFACE Threads::Threads)
# Debian ships cpp-httplib split: httplib.h declares, libcpp-httplib.so defines.
find_library(PPRNET_HTTPLIB_LIBRARY cpp-httplib)
if(PPRNET_HTTPLIB_LIBRARY)
  target_link_libraries(pprnet_httplib INTERFACE ${PPRNET_HTTPLIB_LIBRARY})
  # The library was built with these (its cpp-httplib.pc says so); without
  # them our view of its classes is smaller than the library's (Client loses
  # `is_ssl_`), and a Client on the stack is overwritten past its end.
  pkg_check_modules(PPRNET_HTTPLIB_PC QUIET cpp-httplib)
  foreach(flag ${PPRNET_HTTPLIB_PC_CFLAGS_OTHER})
    if(flag MATCHES "^-DCPPHTTPLIB_")
      string(REGEX REPLACE "^-D" "" def "${flag}")
      target_compile_definitions(pprnet_httplib INTERFACE ${def})
    endif()
  endforeach()
endif()

add_library(pprnet_opencv INTERFACE)
target_include_directories(pprnet_opencv INTERFACE ${OpenCV_INCLUDE_DIRS})
target_link_libraries(pprnet_opencv INTERFACE ${OpenCV_LIBS})

set(PPRNET_DEP_WRAPPERS pprnet_nanoflann pprnet_assimp pprnet_bullet pprnet_embree pprnet_httplib
    pprnet_opencv)
if(PPRNET_WITH_TORCH)
  add_library(pprnet_torch INTERFACE)
  target_link_libraries(pprnet_torch INTERFACE ${TORCH_LIBRARIES} OpenMP::OpenMP_CXX)
  # TORCH_CXX_FLAGS carries the ABI flag of the LibTorch found.
  separate_arguments(PPRNET_TORCH_FLAGS UNIX_COMMAND "${TORCH_CXX_FLAGS}")
  target_compile_options(pprnet_torch INTERFACE ${PPRNET_TORCH_FLAGS})
  list(APPEND PPRNET_DEP_WRAPPERS pprnet_torch)
  set(PPRNET_WITH_CUDA OFF)
  if(TORCH_CUDA_LIBRARIES OR CUDA_FOUND)
    include(CheckLanguage)
    check_language(CUDA)
    if(CMAKE_CUDA_COMPILER)
      enable_language(CUDA)
      set(PPRNET_WITH_CUDA ON)
      target_compile_definitions(pprnet_torch INTERFACE PPRNET_WITH_CUDA=1)
    endif()
  endif()
  message(STATUS "pprnet: LibTorch ${Torch_VERSION}, CUDA kernels: ${PPRNET_WITH_CUDA}")
endif()

if(PPRNET_BUILD_TESTS)
  find_package(GTest REQUIRED)
endif()
if(PPRNET_BUILD_BENCH)
  find_package(benchmark REQUIRED)
endif()
