cmake_minimum_required(VERSION 3.25)
project(lidar-focus VERSION 0.1.0 LANGUAGES CXX)

# Where executables land. The release preset keeps build/bin, where the README, the
# scripts and users find them (build/bin/lidar-focusd); every other preset sets
# build/<preset>/bin so that building it never replaces the release binaries. The tests
# find the executables of their own tree through this variable.
set(LIDAR_OUTPUT_DIRECTORY ${PROJECT_SOURCE_DIR}/build/bin CACHE PATH "Where executables land")
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${LIDAR_OUTPUT_DIRECTORY})
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo)
endif()

option(LIDAR_BUILD_TESTS "Build the GoogleTest suites" ON)
option(LIDAR_BUILD_BENCH "Build the Google Benchmark programs" ON)
option(LIDAR_WERROR "Treat compiler warnings as errors" OFF)

# The model is the project's number crunching: the calibration's scan planning alone (an
# exchange search, model/src/plan.cpp) takes about a second optimised and over 30 s
# unoptimised, too slow for the end-to-end tests' time limits in Debug and sanitizer
# builds. Those presets turn this on; it keeps the build type's debug info and asserts,
# and the sanitizers stay on.
option(LIDAR_OPTIMIZE_MODEL "Compile lidar::model with -O2 whatever the build type" OFF)
option(LIDAR_BUILD_FUZZERS "Build libFuzzer executables (clang; instruments every target)" OFF)

include(cmake/LidarWarnings.cmake)

# Sanitizers for every target of the tree (the asan and tsan presets): compiled in and
# linked, frames kept for readable reports. UBSan stops at its first finding (ASan and
# TSan fail the process by themselves), so that undefined behaviour fails the test that
# hit it instead of scrolling by in its output.
set(LIDAR_SANITIZE "" CACHE STRING
    "Sanitizers for every target, as for -fsanitize= (e.g. address,undefined or thread)")
if(LIDAR_SANITIZE)
  add_compile_options(-fsanitize=${LIDAR_SANITIZE} -fno-omit-frame-pointer)
  add_link_options(-fsanitize=${LIDAR_SANITIZE})
  if(LIDAR_SANITIZE MATCHES "undefined")
    add_compile_options(-fno-sanitize-recover=undefined)
  endif()
  if(LIDAR_SANITIZE MATCHES "thread")
    # GCC warns that TSan does not model std::atomic_thread_fence, which ends every Asio
    # completion handler; Asio's handlers synchronise through its scheduler's mutexes,
    # which TSan does see, so the warning (once per Asio user) says nothing here.
    add_compile_options(-Wno-tsan)
  endif()
endif()

if(LIDAR_BUILD_FUZZERS)
  # Coverage instrumentation for the code under test, everywhere; tests/fuzz links the
  # libFuzzer driver into one executable per target.
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

find_package(Boost 1.81 REQUIRED)
include(cmake/LidarInstall.cmake)

# lidar::core first: every library below links it.
add_subdirectory(core)
add_subdirectory(model)
add_subdirectory(formats)
add_subdirectory(drivers)
add_subdirectory(proto)
add_subdirectory(config)
add_subdirectory(mqtt)
add_subdirectory(daemon)
add_subdirectory(tools)
add_subdirectory(systemd)
add_subdirectory(man)
add_subdirectory(docs)

if(LIDAR_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(LIDAR_BUILD_BENCH)
  add_subdirectory(bench)
endif()
