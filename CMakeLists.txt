cmake_minimum_required(VERSION 3.18)
project(pprnet VERSION 0.1.0 LANGUAGES CXX)

# ---------------------------------------------------------------------------
# Options (prefixed PPRNET_). Tests and benchmarks build by default only when
# pprnet is the top-level project.
# ---------------------------------------------------------------------------
set(PPRNET_TOP_LEVEL OFF)
if(CMAKE_SOURCE_DIR STREQUAL PROJECT_SOURCE_DIR)
  set(PPRNET_TOP_LEVEL ON)
endif()
option(PPRNET_BUILD_TESTS "Build the GoogleTest suites" ${PPRNET_TOP_LEVEL})
option(PPRNET_BUILD_BENCH "Build the Google Benchmark programs" ${PPRNET_TOP_LEVEL})
option(PPRNET_WITH_TORCH "Build the network, training and inference (needs LibTorch)" ON)
set(PPRNET_SHARED_DATA_DIR "${PROJECT_SOURCE_DIR}/../shared/data" CACHE PATH
    "Reference data for tests (tests skip where it is absent)")

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
list(APPEND CMAKE_MODULE_PATH "${PROJECT_SOURCE_DIR}/cmake")

include(PprnetDependencies)
include(PprnetModule)

# ---------------------------------------------------------------------------
# The library, one module per concern (src/pprnet/<concern>/). Each module's
# sources are found by glob; its dependencies are declared here, in one place.
# ---------------------------------------------------------------------------
pprnet_module(core     DEPS Eigen3::Eigen nlohmann_json::nlohmann_json spdlog::spdlog fmt::fmt)
pprnet_module(geometry DEPS pprnet_core nanoflann::nanoflann)
pprnet_module(io       DEPS pprnet_geometry pprnet_assimp PNG::PNG)
pprnet_module(eval     DEPS pprnet_io pprnet_geometry)
pprnet_module(sim      DEPS pprnet_io pprnet_geometry pprnet_bullet)
pprnet_module(render   DEPS pprnet_io pprnet_geometry pprnet_embree)
pprnet_module(cloud    DEPS pprnet_io pprnet_geometry)
pprnet_module(data     DEPS pprnet_cloud pprnet_render pprnet_sim pprnet_io pprnet_geometry)
pprnet_module(cluster  DEPS pprnet_geometry)
pprnet_module(registration DEPS pprnet_geometry)
pprnet_module(grasp    DEPS pprnet_geometry)
pprnet_module(baseline DEPS pprnet_data pprnet_cloud pprnet_io pprnet_geometry pprnet_registration pprnet_opencv)
if(PPRNET_WITH_TORCH)
  # Ops register themselves with the dispatcher from static initialisers:
  # a shared library keeps the linker from dropping them.
  pprnet_module(ops    SHARED DEPS pprnet_torch)
  pprnet_module(model  DEPS pprnet_ops pprnet_geometry pprnet_io pprnet_torch)
  pprnet_module(train  DEPS pprnet_model pprnet_data pprnet_torch)
  pprnet_module(infer  DEPS pprnet_model pprnet_data pprnet_eval pprnet_cluster pprnet_registration pprnet_grasp pprnet_baseline pprnet_torch)
  pprnet_module(serve  DEPS pprnet_infer pprnet_httplib)
endif()

# ---------------------------------------------------------------------------
# The CLI: apps/pprnet/main.cpp plus one cmd_*.cpp per subcommand; each
# command file registers itself (see apps/pprnet/command.h).
# ---------------------------------------------------------------------------
file(GLOB PPRNET_CLI_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/apps/pprnet/*.cpp)
if(NOT PPRNET_WITH_TORCH)
  list(FILTER PPRNET_CLI_SOURCES EXCLUDE REGEX "cmd_torch_.*\\.cpp$")
endif()
add_executable(pprnet ${PPRNET_CLI_SOURCES})
target_include_directories(pprnet PRIVATE ${PROJECT_SOURCE_DIR}/apps/pprnet)
target_link_libraries(pprnet PRIVATE ${PPRNET_ALL_MODULES} CLI11::CLI11)
pprnet_warnings(pprnet)

if(PPRNET_BUILD_TESTS)
  enable_testing()
  include(GoogleTest)
  pprnet_tests()
  add_subdirectory(tests/fuzz)
endif()
if(PPRNET_BUILD_BENCH)
  pprnet_benchmarks()
endif()
