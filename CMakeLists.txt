cmake_minimum_required(VERSION 3.22)
project(roomtrace VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
set(CMAKE_ARCHIVE_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)

option(ROOMTRACE_TESTS "Build the tests" ON)
option(ROOMTRACE_BENCH "Build the benchmarks" ON)
option(ROOMTRACE_FUZZ "Build libFuzzer targets (needs clang)" OFF)

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
endif()

add_compile_options(-Wall -Wextra)
# x86-64-v2 (SSE4.2 and POPCNT, every x86-64 CPU since 2009): floor() becomes one instruction
# instead of a libm call (the passes take cell indices of every point). No FMA, so every
# result keeps its bits (the `large` model and reconstructed.ply byte for byte the same).
if(CMAKE_SYSTEM_PROCESSOR MATCHES "^(x86_64|AMD64)$")
  add_compile_options(-march=x86-64-v2)
endif()
# Debug runs the whole suite under AddressSanitizer + UBSan; -O1 keeps it several times
# faster than -O0 with the same checks (the suite generates and scans whole rooms).
set(CMAKE_CXX_FLAGS_DEBUG "-g -O1" CACHE STRING "Debug flags" FORCE)
set(RT_SAN_FLAGS -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
add_compile_options("$<$<CONFIG:Debug>:${RT_SAN_FLAGS}>")
add_link_options("$<$<CONFIG:Debug>:${RT_SAN_FLAGS}>")
if(ROOMTRACE_FUZZ)
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

find_package(nlohmann_json 3 REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(CLI11 REQUIRED)
find_package(Threads REQUIRED)
find_package(pugixml REQUIRED)
find_library(LZF_LIBRARY lzf REQUIRED)
find_path(LZF_INCLUDE_DIR lzf.h PATH_SUFFIXES liblzf REQUIRED)

add_subdirectory(schemas)
add_subdirectory(pipeline)
add_subdirectory(export)
add_subdirectory(server)
add_subdirectory(cli)

if(ROOMTRACE_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
if(ROOMTRACE_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(ROOMTRACE_BENCH)
  add_subdirectory(tests/bench)
endif()
