# pprnet_module(NAME [SHARED] DEPS dep...)
#   One library per concern: sources src/pprnet/NAME/**/*.cpp (and *.cu when
#   CUDA is enabled), target pprnet_NAME. Include paths are rooted at src/,
#   so code includes "pprnet/geometry/pose.h"; installed under
#   include/pprnet/NAME/.
include(GNUInstallDirs)
set(PPRNET_ALL_MODULES "" CACHE INTERNAL "")

function(pprnet_warnings target)
  if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
    target_compile_options(${target} PRIVATE $<$<COMPILE_LANGUAGE:CXX>:-Wall -Wextra>)
  endif()
endfunction()

function(pprnet_module name)
  cmake_parse_arguments(M "SHARED" "" "DEPS" ${ARGN})
  set(dir ${PROJECT_SOURCE_DIR}/src/pprnet/${name})
  file(GLOB_RECURSE srcs CONFIGURE_DEPENDS ${dir}/*.cpp)
  if(PPRNET_WITH_CUDA)
    file(GLOB_RECURSE cu_srcs CONFIGURE_DEPENDS ${dir}/*.cu)
    list(APPEND srcs ${cu_srcs})
  endif()
  set(target pprnet_${name})
  if(srcs)
    if(M_SHARED)
      add_library(${target} SHARED ${srcs})
    else()
      add_library(${target} STATIC ${srcs})
    endif()
    target_include_directories(${target} PUBLIC
      $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/src>
      $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
    target_link_libraries(${target} PUBLIC ${M_DEPS} OpenMP::OpenMP_CXX Threads::Threads)
    target_compile_definitions(${target} PRIVATE
      PPRNET_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
    pprnet_warnings(${target})
  else()
    add_library(${target} INTERFACE)
    target_include_directories(${target} INTERFACE
      $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/src>
      $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
    target_link_libraries(${target} INTERFACE ${M_DEPS})
  endif()
  # Installed and exported as pprnet::NAME (cmake/PprnetInstall.cmake); the
  # same name works in a build that adds pprnet as a subdirectory.
  set_target_properties(${target} PROPERTIES EXPORT_NAME ${name})
  add_library(pprnet::${name} ALIAS ${target})
  set(PPRNET_ALL_MODULES ${PPRNET_ALL_MODULES} ${target} CACHE INTERNAL "")
endfunction()

# One GoogleTest executable per concern: tests/NAME/*.cpp -> test_NAME,
# linked against pprnet_NAME (and everything it depends on).
function(pprnet_tests)
  file(GLOB dirs LIST_DIRECTORIES true ${PROJECT_SOURCE_DIR}/tests/*)
  foreach(d ${dirs})
    if(NOT IS_DIRECTORY ${d})
      continue()
    endif()
    get_filename_component(name ${d} NAME)
    if(name STREQUAL "fuzz")  # tests/fuzz: the pprnet_fuzz harness, its own CMakeLists
      continue()
    endif()
    if(NOT TARGET pprnet_${name})
      continue()
    endif()
    file(GLOB srcs CONFIGURE_DEPENDS ${d}/*.cpp)
    if(NOT srcs)
      continue()
    endif()
    # Tests may also use modules their module does not depend on (an
    # end-to-end infer test evaluates with eval): link what they include.
    set(extra "")
    foreach(src ${srcs})
      file(STRINGS ${src} lines REGEX "^[ \t]*#[ \t]*include[ \t]+\"pprnet/[a-z0-9_]+/")
      foreach(line ${lines})
        string(REGEX REPLACE ".*\"pprnet/([a-z0-9_]+)/.*" "\\1" used "${line}")
        if(TARGET pprnet_${used})
          list(APPEND extra pprnet_${used})
        endif()
      endforeach()
    endforeach()
    list(REMOVE_DUPLICATES extra)
    add_executable(test_${name} ${srcs})
    target_link_libraries(test_${name} PRIVATE pprnet_${name} ${extra} GTest::gtest
      GTest::gtest_main GTest::gmock)
    target_include_directories(test_${name} PRIVATE ${PROJECT_SOURCE_DIR}/tests)
    target_compile_definitions(test_${name} PRIVATE
      PPRNET_SHARED_DATA_DIR="${PPRNET_SHARED_DATA_DIR}"
      PPRNET_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
      PPRNET_BINARY_DIR="${PROJECT_BINARY_DIR}")
    pprnet_warnings(test_${name})
    gtest_discover_tests(test_${name} DISCOVERY_TIMEOUT 120 PROPERTIES TIMEOUT 900)
  endforeach()
endfunction()

# Google Benchmark programs: bench/NAME_bench.cpp -> bench_NAME.
function(pprnet_benchmarks)
  file(GLOB srcs CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/bench/*_bench.cpp)
  foreach(src ${srcs})
    get_filename_component(stem ${src} NAME_WE)
    string(REGEX REPLACE "_bench$" "" name ${stem})
    if(NOT TARGET pprnet_${name})
      continue()
    endif()
    add_executable(bench_${name} ${src})
    target_link_libraries(bench_${name} PRIVATE pprnet_${name} benchmark::benchmark)
    pprnet_warnings(bench_${name})
  endforeach()
endfunction()
