# pprnet_fuzz: the mutation fuzzer over pprnet's file parsers (docs/robustness.md).
# Torch-free: it links the io module and compiles the point-file parser
# (src/pprnet/infer/point_file.cpp, no torch) directly, so it builds with
# PPRNET_WITH_TORCH=OFF too. CTest runs each family for a few seconds.
add_executable(pprnet_fuzz ${CMAKE_CURRENT_SOURCE_DIR}/pprnet_fuzz.cpp
                           ${PROJECT_SOURCE_DIR}/src/pprnet/infer/point_file.cpp)
target_link_libraries(pprnet_fuzz PRIVATE pprnet_io)
target_include_directories(pprnet_fuzz PRIVATE ${PROJECT_SOURCE_DIR}/src)
pprnet_warnings(pprnet_fuzz)
set_target_properties(pprnet_fuzz PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
set(PPRNET_FUZZ_SECONDS 3 CACHE STRING "Seconds per family of the fuzz_* tests")
foreach(family mesh cloud png camera json)
  add_test(NAME fuzz_${family}
           COMMAND pprnet_fuzz ${family} --seconds ${PPRNET_FUZZ_SECONDS} --seed 1
                   --crash-dir ${PROJECT_BINARY_DIR}/fuzz-crashes)
  set_tests_properties(fuzz_${family} PROPERTIES LABELS fuzz TIMEOUT 120)
endforeach()
