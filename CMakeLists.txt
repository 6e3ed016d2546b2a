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
option(PPRNET_INSTALL "Generate the install rules (cmake --install)" ${PPRNET_TOP_LEVEL})
option(PPRNET_TCMALLOC "Link the pprnet program with tcmalloc (libgoogle-perftools-dev)" ON)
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
# sources are found by glob; its dependencies are declared here, in one place:
# exactly the modules and wrapped libraries its sources include
# (scripts/check_deps.py, the CTest test check_deps, fails on a difference).
# ---------------------------------------------------------------------------
pprnet_module(core     DEPS Eigen3::Eigen nlohmann_json::nlohmann_json spdlog::spdlog fmt::fmt)
pprnet_module(geometry DEPS pprnet_core nanoflann::nanoflann)
pprnet_module(io       DEPS pprnet_core pprnet_geometry pprnet_assimp PNG::PNG)
pprnet_module(draw     DEPS pprnet_core pprnet_geometry pprnet_io)
pprnet_module(eval     DEPS pprnet_core pprnet_geometry pprnet_io nanoflann::nanoflann)
pprnet_module(sim      DEPS pprnet_core pprnet_geometry pprnet_io pprnet_bullet)
pprnet_module(render   DEPS pprnet_core pprnet_geometry pprnet_io pprnet_draw pprnet_embree)
pprnet_module(cloud    DEPS pprnet_core pprnet_geometry pprnet_io pprnet_nanoflann)
pprnet_module(data     DEPS pprnet_core pprnet_geometry pprnet_io pprnet_cloud pprnet_render pprnet_sim)
pprnet_module(cluster  DEPS pprnet_core pprnet_geometry)
pprnet_module(registration DEPS pprnet_core pprnet_geometry nanoflann::nanoflann)
pprnet_module(grasp    DEPS pprnet_core pprnet_geometry)
pprnet_module(baseline DEPS pprnet_core pprnet_geometry pprnet_io pprnet_cloud pprnet_data
              pprnet_registration pprnet_opencv)
if(PPRNET_WITH_TORCH)
  # Ops register themselves with the dispatcher from static initialisers:
  # a shared library keeps the linker from dropping them.
  pprnet_module(ops    SHARED DEPS pprnet_torch)
  pprnet_module(model  DEPS pprnet_core pprnet_geometry pprnet_io pprnet_ops pprnet_torch)
  pprnet_module(train  DEPS pprnet_core pprnet_geometry pprnet_io pprnet_cloud pprnet_data
                pprnet_draw pprnet_model pprnet_ops pprnet_torch)
  pprnet_module(infer  DEPS pprnet_core pprnet_geometry pprnet_io pprnet_cloud pprnet_cluster
                pprnet_data pprnet_draw pprnet_grasp pprnet_model pprnet_registration pprnet_render
                pprnet_torch)
  pprnet_module(serve  DEPS pprnet_core pprnet_io pprnet_cloud pprnet_data pprnet_infer pprnet_httplib)
  pprnet_module(benchmark DEPS pprnet_core pprnet_io pprnet_data pprnet_eval pprnet_infer
                pprnet_baseline)
endif()

# ---------------------------------------------------------------------------
# The CLI: apps/pprnet/main.cpp plus one cmd_*.cpp per subcommand; each
# command file registers itself (see apps/pprnet/command.h).
# ---------------------------------------------------------------------------
file(GLOB PPRNET_CLI_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/apps/pprnet/*.cpp)
# The commands that need LibTorch (the network), left out of a torch-free
# build; files are named after their commands (cmd_bench_net.cpp: `pprnet
# bench net`).
set(PPRNET_TORCH_COMMANDS bench_net bench_predict bench_train benchmark fit model predict serve train)
if(NOT PPRNET_WITH_TORCH)
  foreach(c ${PPRNET_TORCH_COMMANDS})
    list(REMOVE_ITEM PPRNET_CLI_SOURCES ${PROJECT_SOURCE_DIR}/apps/pprnet/cmd_${c}.cpp)
  endforeach()
endif()
add_executable(pprnet ${PPRNET_CLI_SOURCES})
target_include_directories(pprnet PRIVATE ${PROJECT_SOURCE_DIR}/apps/pprnet)
# Where `pprnet fit` finds the shipped networks it starts from when run from
# the build tree (installed: share/pprnet/models beside bin/).
# (cmd_fit.cpp only: a definition on the target would recompile every command.)
set_source_files_properties(${PROJECT_SOURCE_DIR}/apps/pprnet/cmd_fit.cpp PROPERTIES
                            COMPILE_DEFINITIONS PPRNET_SOURCE_MODELS_DIR="${PROJECT_SOURCE_DIR}/models")
target_link_libraries(pprnet PRIVATE ${PPRNET_ALL_MODULES} CLI11::CLI11)
pprnet_warnings(pprnet)
# glibc's malloc hands every tensor above its mmap threshold back to the
# kernel when freed, so each training step page-faults its activations in
# again (a third of the step in system time); tcmalloc keeps them. A
# fast-preset training step: 116 → 94 ms per sample from the allocator alone,
# 49 ms with the oneDNN convolutions (docs/performance.md).
if(PPRNET_TCMALLOC)
  find_library(PPRNET_TCMALLOC_LIB NAMES tcmalloc_minimal libtcmalloc_minimal.so.4)
  if(PPRNET_TCMALLOC_LIB)
    target_link_libraries(pprnet PRIVATE ${PPRNET_TCMALLOC_LIB})
    message(STATUS "pprnet: linking the program with ${PPRNET_TCMALLOC_LIB}")
  else()
    message(WARNING "pprnet: tcmalloc not found (apt-get install libgoogle-perftools-dev); "
                    "training runs about 20 % slower with glibc's malloc")
  endif()
endif()

include(PprnetInstall)

if(PPRNET_BUILD_TESTS)
  enable_testing()
  include(GoogleTest)
  pprnet_tests()
  # The link graph declared above is the include graph of src/pprnet/.
  find_package(Python3 COMPONENTS Interpreter)
  if(Python3_Interpreter_FOUND)
    add_test(NAME check_deps
             COMMAND ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/scripts/check_deps.py
                     ${PROJECT_SOURCE_DIR})
  endif()
  add_subdirectory(tests/fuzz)
  add_test(NAME cli_runs_plot
           COMMAND bash ${PROJECT_SOURCE_DIR}/tests/cli/runs_plot.sh $<TARGET_FILE:pprnet>)
  set_tests_properties(cli_runs_plot PROPERTIES TIMEOUT 60 LABELS cli)
  if(PPRNET_WITH_TORCH)
    # The CLI's own recipes, end to end (shell: they kill and resume processes).
    add_test(NAME cli_fit_resume
             COMMAND bash ${PROJECT_SOURCE_DIR}/tests/cli/fit_resume.sh $<TARGET_FILE:pprnet>)
    set_tests_properties(cli_fit_resume PROPERTIES TIMEOUT 600 LABELS cli)
    add_test(NAME cli_fit_mixed
             COMMAND bash ${PROJECT_SOURCE_DIR}/tests/cli/fit_mixed.sh $<TARGET_FILE:pprnet>
                     ${PROJECT_SOURCE_DIR}/models)
    set_tests_properties(cli_fit_mixed PROPERTIES TIMEOUT 600 LABELS cli)
  endif()
endif()
if(PPRNET_BUILD_BENCH)
  pprnet_benchmarks()
endif()
