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

/// Whether a writer's temporary of `target` (TARGET.tmp.XXXXXX, file_util.h) is
/// left beside it.
inline bool TemporaryLeftBeside(const std::filesystem::path& target) {
  std::error_code ec;
  for (const auto& e : std::filesystem::directory_iterator(target.parent_path(), ec))
    if (e.path().filename().string().rfind(target.filename().string() + ".tmp.", 0) == 0)
      return true;
  return false;
}

}  // namespace cwp::testing_util
