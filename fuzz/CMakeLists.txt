# libFuzzer targets for every parser of cwp: a standalone project, separate from
# the main (gcc) build, configured with Debian's clang:
#
#   CC=clang CXX=clang++ cmake -S fuzz -B build-fuzz && cmake --build build-fuzz
#
# or through scripts/fuzz.sh, which also runs the targets. Only the source files
# the parsers need are compiled (no libtorch, no ViSP), all of them with
# AddressSanitizer, UndefinedBehaviorSanitizer (no recovery: any report is a
# crash) and libFuzzer's coverage instrumentation (fuzzer-no-link).
cmake_minimum_required(VERSION 3.25)
project(cwp_fuzz LANGUAGES C CXX)

if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  message(FATAL_ERROR "cwp_fuzz needs clang (libFuzzer); configure with CC=clang CXX=clang++, "
                      "got ${CMAKE_CXX_COMPILER_ID} ${CMAKE_CXX_COMPILER}")
endif()
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  # Optimized, with debug information for readable sanitizer stacks.
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()
get_filename_component(CWP_ROOT ${CMAKE_CURRENT_SOURCE_DIR}/.. ABSOLUTE)

find_program(CWP_CCACHE ccache)
if(CWP_CCACHE AND NOT CMAKE_CXX_COMPILER_LAUNCHER)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CMAKE_COMMAND} -E env CCACHE_BASEDIR=${CWP_ROOT}
      CCACHE_NOHASHDIR=true ${CWP_CCACHE})
endif()

# libFuzzer's runtime ships in libclang-rt-<version>-dev; say so instead of a link error.
execute_process(COMMAND ${CMAKE_CXX_COMPILER} -print-file-name=libclang_rt.fuzzer-x86_64.a
                OUTPUT_VARIABLE CWP_FUZZER_RT OUTPUT_STRIP_TRAILING_WHITESPACE)
if(NOT IS_ABSOLUTE "${CWP_FUZZER_RT}" OR NOT EXISTS "${CWP_FUZZER_RT}")
  execute_process(COMMAND ${CMAKE_CXX_COMPILER} -print-runtime-dir
                  OUTPUT_VARIABLE CWP_RT_DIR OUTPUT_STRIP_TRAILING_WHITESPACE)
  if(NOT EXISTS "${CWP_RT_DIR}/libclang_rt.fuzzer-x86_64.a")
    message(FATAL_ERROR "libFuzzer's runtime (libclang_rt.fuzzer-x86_64.a) is missing: "
                        "apt-get install libclang-rt-${CMAKE_CXX_COMPILER_VERSION_MAJOR}-dev "
                        "(scripts/install-deps.sh installs it)")
  endif()
endif()

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(nlohmann_json 3.11 REQUIRED)
find_package(HDF5 REQUIRED COMPONENTS C)
find_package(Threads REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBAV REQUIRED IMPORTED_TARGET libavcodec libavutil)

set(CWP_SANITIZE -fsanitize=address,undefined -fno-sanitize-recover=undefined
    -fno-omit-frame-pointer)
add_compile_options(-Wall -Wextra ${CWP_SANITIZE} -fsanitize=fuzzer-no-link)
add_link_options(${CWP_SANITIZE})

# The parsers, in one library per dependency set, compiled from the main tree.
set(SRC ${CWP_ROOT}/src/cwp)
find_package(OpenSSL REQUIRED COMPONENTS Crypto)
add_library(fuzz_core STATIC ${SRC}/core/dataset.cc ${SRC}/core/file_util.cc
            ${SRC}/core/json_strict.cc ${SRC}/core/sha256.cc)
target_include_directories(fuzz_core PUBLIC ${CWP_ROOT}/src)
target_link_libraries(fuzz_core PUBLIC Eigen3::Eigen nlohmann_json::nlohmann_json
                      PRIVATE OpenSSL::Crypto)

add_library(fuzz_tello STATIC ${SRC}/tello/tello_protocol.cc ${SRC}/tello/pose_source.cc
            ${SRC}/tello/udp.cc)
target_link_libraries(fuzz_tello PUBLIC fuzz_core Threads::Threads)

add_library(fuzz_h264_framer STATIC ${SRC}/tello/h264_framer.cc)
target_link_libraries(fuzz_h264_framer PUBLIC fuzz_core)

add_library(fuzz_h264 STATIC ${SRC}/tello/h264.cc)
target_link_libraries(fuzz_h264 PUBLIC fuzz_h264_framer PRIVATE PkgConfig::LIBAV)

add_library(fuzz_flightdata STATIC ${SRC}/flightdata/flight_dataset.cc
            ${SRC}/flightdata/flight_journal.cc ${SRC}/flightdata/collect.cc ${SRC}/sim/vehicle.cc ${SRC}/sim/scenario.cc
            ${SRC}/sim/sim_json.cc)
target_link_libraries(fuzz_flightdata PUBLIC fuzz_core nlohmann_json::nlohmann_json)
if(TARGET hdf5::hdf5)
  target_link_libraries(fuzz_flightdata PUBLIC hdf5::hdf5)
else()
  target_include_directories(fuzz_flightdata PUBLIC ${HDF5_C_INCLUDE_DIRS} ${HDF5_INCLUDE_DIRS})
  target_link_libraries(fuzz_flightdata PUBLIC ${HDF5_C_LIBRARIES})
  target_compile_definitions(fuzz_flightdata PUBLIC ${HDF5_DEFINITIONS})
endif()

add_library(fuzz_vision STATIC ${SRC}/vision/encoder_metadata.cc)
target_link_libraries(fuzz_vision PUBLIC fuzz_core nlohmann_json::nlohmann_json)

# One target per parser: fuzz/<name>_fuzz.cc, seed corpus fuzz/corpus/<name>/.
set(CWP_FUZZ_TARGETS)
function(cwp_fuzz_target name)
  add_executable(${name}_fuzz ${name}_fuzz.cc)
  target_link_libraries(${name}_fuzz PRIVATE ${ARGN})
  target_link_options(${name}_fuzz PRIVATE -fsanitize=fuzzer)
  set(CWP_FUZZ_TARGETS ${CWP_FUZZ_TARGETS} ${name} PARENT_SCOPE)
endfunction()
cwp_fuzz_target(tello_state fuzz_tello)
cwp_fuzz_target(tello_command fuzz_tello)
cwp_fuzz_target(pose_packet fuzz_tello)
cwp_fuzz_target(h264_datagram fuzz_h264)
cwp_fuzz_target(h264_framing fuzz_h264_framer)
cwp_fuzz_target(csv fuzz_core)
cwp_fuzz_target(collect_config fuzz_flightdata)
cwp_fuzz_target(flight_dataset fuzz_flightdata)
cwp_fuzz_target(encoder_metadata fuzz_vision)

# The program that wrote the binary seeds (H.264 datagrams, a small HDF5 flight
# dataset) with our own writers; off by default, the seeds are committed.
option(CWP_FUZZ_SEED_TOOL "Build make_seeds (regenerates the binary seed corpus)" OFF)
if(CWP_FUZZ_SEED_TOOL)
  add_executable(make_seeds make_seeds.cc)
  target_link_libraries(make_seeds PRIVATE fuzz_h264 fuzz_flightdata)
endif()
