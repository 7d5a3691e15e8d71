#pragma once
// Test-only: the source and build trees of the build that made the test (from
// the generated test_paths.cc, linked into every test by cwp_add_test).

namespace cwp::testing_util {

/// The repository's root (CMake's PROJECT_SOURCE_DIR), absolute.
const char* SourceDir();
/// The build directory (CMake's PROJECT_BINARY_DIR), absolute.
const char* BinaryDir();

}  // namespace cwp::testing_util
