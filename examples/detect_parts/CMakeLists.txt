# An application using an installed pprnet:
#   cmake -S examples/detect_parts -B build-example -DCMAKE_PREFIX_PATH=/path/to/prefix
#   cmake --build build-example
cmake_minimum_required(VERSION 3.18)
project(detect_parts LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

find_package(pprnet 0.1 REQUIRED)
if(NOT pprnet_WITH_TORCH)
  message(FATAL_ERROR "this pprnet was built without LibTorch (PPRNET_WITH_TORCH=OFF)")
endif()

add_executable(detect_parts main.cpp)
# pprnet::infer is enough here; pprnet::pprnet links every module.
target_link_libraries(detect_parts PRIVATE pprnet::infer)
