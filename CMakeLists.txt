cmake_minimum_required(VERSION 3.25)
project(cwp VERSION 0.1.0 LANGUAGES C CXX)

# Control with Patterns (CWP): D-learning of controllers with Lyapunov evidence.
# Layer order (a lower layer never links a higher one; see docs/architecture.md):
#   cwp_core -> cwp_systems -> cwp_sim -> cwp_lyapunov -> cwp_learn -> cwp_dlearning -> cwp_app

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)

# ccache, when installed, caches compilations; the base directory makes the
# cache shared by every clone and worktree of the repository (paths inside the
# source tree are hashed relative to it).
find_program(CWP_CCACHE ccache)
if(CWP_CCACHE AND NOT CMAKE_CXX_COMPILER_LAUNCHER)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CMAKE_COMMAND} -E env CCACHE_BASEDIR=${CMAKE_SOURCE_DIR}
      CCACHE_NOHASHDIR=true ${CWP_CCACHE})
  set(CMAKE_C_COMPILER_LAUNCHER ${CMAKE_CXX_COMPILER_LAUNCHER})
endif()

option(CWP_BUILD_TESTS "Build the unit tests" ON)
option(CWP_BUILD_BENCHMARKS "Build the Google Benchmark programs" ON)

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(nlohmann_json 3.11 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(Torch REQUIRED)
find_package(SDPA REQUIRED)
find_package(Threads REQUIRED)

add_compile_options(-Wall -Wextra)
# Sanitizers for the whole tree: "address,undefined" (scripts/test-sanitizers.sh)
# or "thread" (the flight stack's threads); the libraries from Debian are not
# instrumented.
set(CWP_SANITIZE "" CACHE STRING "Sanitizers to build with: address,undefined or thread (empty: none)")
if(CWP_SANITIZE)
  add_compile_options(-fsanitize=${CWP_SANITIZE} -fno-omit-frame-pointer -g1)
  if(CWP_SANITIZE MATCHES "undefined")
    add_compile_options(-fno-sanitize-recover=undefined)
  endif()
  add_link_options(-fsanitize=${CWP_SANITIZE})
endif()

# Tests: one executable per *_test.cc, next to the code it tests.
if(CWP_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  include(GoogleTest)
endif()
function(cwp_add_test name)
  if(NOT CWP_BUILD_TESTS)
    return()
  endif()
  # SERIAL: a gtest filter (e.g. "*EndToEnd*"; "*" for all) of tests that must run
  # alone: real-time flights against the emulator and the long end-to-end run,
  # whose timing a concurrent libtorch test would distort.
  cmake_parse_arguments(ARG "" "SERIAL" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} GTest::gtest GTest::gmock GTest::gtest_main)
  target_compile_definitions(${name} PRIVATE
    CWP_BINARY_DIR="${CMAKE_BINARY_DIR}" CWP_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
  if(ARG_SERIAL)
    if(NOT ARG_SERIAL STREQUAL "*")
      gtest_discover_tests(${name} DISCOVERY_TIMEOUT 120 TEST_FILTER "-${ARG_SERIAL}" PROPERTIES TIMEOUT 900)
    endif()
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 120 TEST_FILTER "${ARG_SERIAL}"
                         PROPERTIES TIMEOUT 1800 RUN_SERIAL TRUE)
  else()
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 120 PROPERTIES TIMEOUT 900)
  endif()
endfunction()

add_subdirectory(src/cwp/core)
add_subdirectory(src/cwp/systems)
add_subdirectory(src/cwp/sim)
add_subdirectory(src/cwp/plot)
add_subdirectory(src/cwp/render)
add_subdirectory(src/cwp/flightdata)
add_subdirectory(src/cwp/evaluation)
add_subdirectory(src/cwp/tello)
add_subdirectory(src/cwp/lyapunov)
add_subdirectory(src/cwp/learn)
add_subdirectory(src/cwp/dlearning)
add_subdirectory(src/cwp/rl)
add_subdirectory(src/cwp/vision)
add_subdirectory(src/cwp/pipeline)
add_subdirectory(src/cwp/app)
if(CWP_BUILD_TESTS)
  add_subdirectory(docs/schemas)  # JSON Schemas of the outputs, and their test
endif()
if(CWP_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
  add_subdirectory(bench)
endif()
