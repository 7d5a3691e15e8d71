#pragma once
// Test-only: a path under the system's temporary directory that no other test
// process can be using at the same time. ctest runs every test in a process of
// its own and in parallel (-j), so a fixed name such as /tmp/cwp_x.h5 is shared by
// two tests that run together; the process id in the name keeps them apart.
#include <unistd.h>

#include <filesystem>
#include <string>
#include <string_view>

namespace cwp::testing_util {

/// <temp>/cwp_<pid>_<name>. Nothing is created or removed.
inline std::filesystem::path TestTempPath(std::string_view name) {
  return std::filesystem::temp_directory_path() /
         ("cwp_" + std::to_string(::getpid()) + "_" + std::string(name));
}

}  // namespace cwp::testing_util
