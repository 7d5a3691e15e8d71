cmake_minimum_required(VERSION 3.25)
project(cwp VERSION 0.1.0 LANGUAGES C CXX)

# Control with Patterns (CWP): D-learning of controllers with Lyapunov evidence.
# Layer order (a lower layer never links a higher one; see docs/architecture.md):
#   core, systems, sim, plot, report, lyapunov, learn, evaluation, flightdata, render, tello,
#   dlearning, rl, vision, pipeline, flight, app (the ```layers block there is checked).

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(GNUInstallDirs)
# cwp/version.h from project(VERSION): the one place the version is written.
set(CWP_GENERATED_DIR ${PROJECT_BINARY_DIR}/generated)
configure_file(cmake/version.h.in ${CWP_GENERATED_DIR}/cwp/version.h @ONLY)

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
# oneDNN (Debian's libdnnl-dev, the library libtorch's CPU convolutions use): the
# fused inference chain of the image encoder. Found by hand: Debian's
# dnnl-config.cmake requires OpenCL (its GPU runtime), which cwp does not use.
find_path(DNNL_INCLUDE_DIR oneapi/dnnl/dnnl.hpp REQUIRED)
find_library(DNNL_LIBRARY dnnl REQUIRED)
# OpenBLAS (Debian's libopenblas-pthread-dev, the BLAS libtorch itself loads):
# the products of the policy improvement's hand-written loss and gradient.
find_path(OPENBLAS_INCLUDE_DIR cblas.h PATH_SUFFIXES openblas-pthread REQUIRED
          PATHS /usr/include/${CMAKE_LIBRARY_ARCHITECTURE} NO_DEFAULT_PATH)
find_library(OPENBLAS_LIBRARY openblas REQUIRED)
find_package(Threads REQUIRED)
# Python: the interpreter of the Python tests and the schema test, and the headers
# of the module `cwp` (python/). Debian's interpreter is the one
# scripts/install-deps.sh gives numpy, pytest, jsonschema and torch: prefer it
# over another python3 earlier on PATH (pyenv, a virtualenv).
option(CWP_BUILD_PYTHON "Build the Python module cwp (pybind11)" ON)
if(NOT Python3_EXECUTABLE AND EXISTS /usr/bin/python3)
  set(Python3_EXECUTABLE /usr/bin/python3)
endif()
if(CWP_BUILD_PYTHON)
  find_package(Python3 COMPONENTS Interpreter Development.Module REQUIRED)
else()
  find_package(Python3 COMPONENTS Interpreter REQUIRED)
endif()

add_compile_options(-Wall -Wextra)
# Warnings are errors: the supported compiler (Debian 12's GCC 12) builds the tree
# without one, and the CI must stay so. Another compiler may warn where GCC 12 does
# not: configure with -DCWP_WERROR=OFF there.
option(CWP_WERROR "Treat compiler warnings as errors" ON)
if(CWP_WERROR)
  add_compile_options(-Werror)
endif()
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
  configure_file(cmake/test_paths.cc.in ${CWP_GENERATED_DIR}/test_paths.cc @ONLY)
  add_library(cwp_test_paths STATIC ${CWP_GENERATED_DIR}/test_paths.cc)
  target_include_directories(cwp_test_paths PRIVATE ${PROJECT_SOURCE_DIR}/src)
endif()
# A layer's private headers live in src/cwp/<layer>/private/cwp/<layer>/ and are
# included as "cwp/<layer>/X.h" from that root, which is on the include path of
# the layer itself and of the layers docs/architecture.md lets read them (its
# `internal` lines), and of the tests and benchmarks; for every other layer the
# include does not compile.
file(GLOB CWP_PRIVATE_INCLUDE_DIRS LIST_DIRECTORIES true ${PROJECT_SOURCE_DIR}/src/cwp/*/private)
function(cwp_private_headers target)
  foreach(layer ${ARGN})
    target_include_directories(${target} PRIVATE ${PROJECT_SOURCE_DIR}/src/cwp/${layer}/private)
  endforeach()
endfunction()

# Test scheduling. ctest -j runs more tests at once than there are cores, and the
# cores are budgeted instead: every test holds one slot of ctest's "cpus"
# resource (ctest-resources.json: one slot per core, passed by scripts/test.sh)
# and may keep one thread busy (CWP_MAX_THREADS=1, core/thread_budget.h), so no
# two compute-bound tests share a core.
#   REALTIME: a gtest filter of tests that mostly wait on the clock (flights
#     against the emulator in real time use about a tenth of a core): they hold
#     no slot and run beside the others.
#   LONG: a gtest filter of the long tests, started first (COST) so that the
#     suite does not end waiting on one of them.
set(CWP_TEST_ENVIRONMENT "CWP_MAX_THREADS=1")
function(cwp_add_test name)
  if(NOT CWP_BUILD_TESTS)
    return()
  endif()
  cmake_parse_arguments(ARG "" "REALTIME;LONG" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} cwp_test_paths GTest::gtest GTest::gmock
                                        GTest::gtest_main)
  target_include_directories(${name} PRIVATE ${CWP_PRIVATE_INCLUDE_DIRS})
  set(others "")
  foreach(kind REALTIME LONG)
    if(ARG_${kind})
      list(APPEND others ${ARG_${kind}})
    endif()
  endforeach()
  list(JOIN others ":" others)
  if(NOT ARG_REALTIME STREQUAL "*")
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 120 TEST_FILTER "*-${others}"
                         PROPERTIES TIMEOUT 900 RESOURCE_GROUPS "cpus:1"
                                    ENVIRONMENT "${CWP_TEST_ENVIRONMENT}")
  endif()
  if(ARG_REALTIME)
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 120 TEST_FILTER "${ARG_REALTIME}"
                         PROPERTIES TIMEOUT 900 ENVIRONMENT "${CWP_TEST_ENVIRONMENT}")
  endif()
  if(ARG_LONG)
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 120 TEST_FILTER "${ARG_LONG}"
                         PROPERTIES TIMEOUT 1800 COST 10000 RESOURCE_GROUPS "cpus:1"
                                    ENVIRONMENT "${CWP_TEST_ENVIRONMENT}")
  endif()
endfunction()

# The tests add_test has added so far in the calling directory hold one core
# each, as cwp_add_test's (set_tests_properties reaches only the directory's own
# tests; call it at the end of each CMakeLists.txt with add_test calls).
function(cwp_tests_hold_one_core)
  get_property(tests DIRECTORY PROPERTY TESTS)
  if(tests)
    set_tests_properties(${tests} PROPERTIES RESOURCE_GROUPS "cpus:1")
    set_property(TEST ${tests} APPEND PROPERTY ENVIRONMENT "${CWP_TEST_ENVIRONMENT}")
  endif()
endfunction()

add_subdirectory(src/cwp/core)
add_subdirectory(src/cwp/systems)
add_subdirectory(src/cwp/sim)
add_subdirectory(src/cwp/plot)
add_subdirectory(src/cwp/report)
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
add_subdirectory(src/cwp/flight)
add_subdirectory(src/cwp/app)
if(CWP_BUILD_PYTHON)
  add_subdirectory(python)
endif()

# Installation: the library layers (static), their headers, the `cwp` program,
# the assets, cwpConfig.cmake (find_package(cwp) -> cwp::cwp and cwp::<layer>)
# and cwp.pc. The command-line layer (app) is the program's, not a library.
include(CMakePackageConfigHelpers)
set(CWP_INSTALL_CMAKEDIR ${CMAKE_INSTALL_LIBDIR}/cmake/cwp)
# Highest layer first: the order a static link line needs.
set(CWP_LIBRARY_LAYERS flight pipeline rl vision dlearning learn lyapunov tello evaluation
    flightdata render report plot sim systems core)
set(CWP_LIBRARY_TARGETS)
set(CWP_PC_LIBS)
foreach(layer ${CWP_LIBRARY_LAYERS})
  set_target_properties(cwp_${layer} PROPERTIES EXPORT_NAME ${layer})
  list(APPEND CWP_LIBRARY_TARGETS cwp_${layer})
  string(APPEND CWP_PC_LIBS " -lcwp_${layer}")
endforeach()
add_library(cwp_all INTERFACE)
target_link_libraries(cwp_all INTERFACE ${CWP_LIBRARY_TARGETS})
set_target_properties(cwp_all PROPERTIES EXPORT_NAME cwp)
add_library(cwp::cwp ALIAS cwp_all)
set_target_properties(cwp_hdf5 PROPERTIES EXPORT_NAME hdf5)
install(TARGETS ${CWP_LIBRARY_TARGETS} cwp_hdf5 cwp_all EXPORT cwpTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(TARGETS cwp RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(DIRECTORY src/cwp DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}
        FILES_MATCHING PATTERN "*.h" PATTERN "test_*.h" EXCLUDE PATTERN "app" EXCLUDE
        PATTERN "private" EXCLUDE)
install(FILES ${CWP_GENERATED_DIR}/cwp/version.h DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/cwp)
install(DIRECTORY assets/ DESTINATION ${CMAKE_INSTALL_DATADIR}/cwp/assets)
install(EXPORT cwpTargets NAMESPACE cwp:: DESTINATION ${CWP_INSTALL_CMAKEDIR})
configure_package_config_file(cmake/cwpConfig.cmake.in ${PROJECT_BINARY_DIR}/cwpConfig.cmake
                              INSTALL_DESTINATION ${CWP_INSTALL_CMAKEDIR})
write_basic_package_version_file(${PROJECT_BINARY_DIR}/cwpConfigVersion.cmake
                                 COMPATIBILITY SameMinorVersion)
install(FILES ${PROJECT_BINARY_DIR}/cwpConfig.cmake ${PROJECT_BINARY_DIR}/cwpConfigVersion.cmake
              cmake/FindSDPA.cmake DESTINATION ${CWP_INSTALL_CMAKEDIR})
# cwp.pc: libtorch, SDPA (with MUMPS and LAPACK) and ViSP have no pkg-config files;
# their link lines are written as this build found them.
get_filename_component(CWP_TORCH_LIBDIR ${TORCH_LIBRARY} DIRECTORY)
list(JOIN TORCH_INCLUDE_DIRS " -I" CWP_PC_CFLAGS)
set(CWP_PC_CFLAGS "-I${CWP_PC_CFLAGS}")
set(CWP_PC_LIBS_PRIVATE
    "-L${CWP_TORCH_LIBDIR} -ltorch -ltorch_cpu -lc10 ${DNNL_LIBRARY} ${OPENBLAS_LIBRARY}")
foreach(lib ${SDPA_LIBRARY} ${SDPA_DMUMPS} ${SDPA_MUMPS_COMMON} ${SDPA_MPISEQ} ${SDPA_PORD}
            ${SDPA_ESMUMPS} ${SDPA_SCOTCH} ${LAPACK_LIBRARIES})
  string(APPEND CWP_PC_LIBS_PRIVATE " ${lib}")
endforeach()
string(APPEND CWP_PC_LIBS_PRIVATE " -lgfortran -lquadmath -lvisp_vs -lvisp_visual_features"
       " -lvisp_robot -lvisp_io -lvisp_core -lpthread -ldl")
configure_file(cmake/cwp.pc.in ${PROJECT_BINARY_DIR}/cwp.pc @ONLY)
install(FILES ${PROJECT_BINARY_DIR}/cwp.pc DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig)

if(CWP_BUILD_TESTS)
  add_subdirectory(docs/schemas)  # JSON Schemas of the outputs, and their test
  # The libFuzzer targets of every parser (fuzz/, a separate clang project with
  # ASan + UBSan), built into fuzz/ here and run for 3 seconds each.
  add_test(NAME FuzzSmoke COMMAND ${CMAKE_COMMAND} -E env CWP_FUZZ_BUILD_DIR=${CMAKE_BINARY_DIR}/fuzz
                                  bash ${CMAKE_SOURCE_DIR}/scripts/fuzz.sh --smoke)
  set_tests_properties(FuzzSmoke PROPERTIES TIMEOUT 900)
  # Installs the build into a temporary prefix and builds cmake/install_test
  # against it with find_package(cwp) and with pkg-config.
  add_test(NAME InstallTree COMMAND bash ${CMAKE_SOURCE_DIR}/scripts/install-test.sh ${CMAKE_BINARY_DIR}
                                    ${Python3_EXECUTABLE})
  set_tests_properties(InstallTree PROPERTIES TIMEOUT 600)
  # Includes and CMake links of every layer against docs/architecture.md's order.
  add_test(NAME LayeringFollowsArchitecture
           COMMAND ${Python3_EXECUTABLE} ${CMAKE_SOURCE_DIR}/scripts/check-layers.py
                   --root ${CMAKE_SOURCE_DIR})
  # No library function over 80 lines without a "// Long:" reason (universal-ctags).
  add_test(NAME FunctionsAreShortOrSayWhy
           COMMAND ${Python3_EXECUTABLE} ${CMAKE_SOURCE_DIR}/scripts/check-function-length.py
                   --root ${CMAKE_SOURCE_DIR})
endif()
if(CWP_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
  add_subdirectory(bench)
endif()
if(CWP_BUILD_TESTS)
  cwp_tests_hold_one_core()
  # ctest's resource spec: one "cpus" slot per core of this machine.
  cmake_host_system_information(RESULT CWP_CORES QUERY NUMBER_OF_LOGICAL_CORES)
  file(WRITE ${PROJECT_BINARY_DIR}/ctest-resources.json
       "{\"version\": {\"major\": 1, \"minor\": 0},\n"
       " \"local\": [{\"cpus\": [{\"id\": \"0\", \"slots\": ${CWP_CORES}}]}]}\n")
  set(CTEST_RESOURCE_SPEC_FILE ${PROJECT_BINARY_DIR}/ctest-resources.json)
endif()
