# A project outside the cwp tree, built against an installed cwp: the README's
# "Use from C++" example. Built by scripts/install-test.sh (ctest InstallTree).
cmake_minimum_required(VERSION 3.25)
project(cwp_consumer LANGUAGES C CXX)
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
find_package(cwp 0.1 REQUIRED)
add_executable(certify certify.cc)
target_link_libraries(certify PRIVATE cwp::cwp)
