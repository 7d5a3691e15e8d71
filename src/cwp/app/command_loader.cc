// Commands(): loads the command module with dlopen (command_table.h).
#include <dlfcn.h>
#include <unistd.h>

#include <cstring>
#include <string>
#include <system_error>
#include <vector>

#include "cwp/app/command_table.h"
#include "cwp/core/error.h"
#include "cwp/version.h"

namespace cwp {
namespace {

namespace fs = std::filesystem;

fs::path ProgramDirectory() {
  std::error_code ec;
  const fs::path self = fs::read_symlink("/proc/self/exe", ec);
  return ec ? fs::path() : self.parent_path();
}

const CommandTable& LoadTable() {
  const fs::path dir = ProgramDirectory();
  // CWP_MODULE_RELATIVE_PATH: the module's installed place relative to the
  // installed program (set by CMake from CMAKE_INSTALL_BINDIR and LIBDIR).
  const std::vector<fs::path> candidates = {dir / "libcwp_commands.so",
                                            dir / CWP_MODULE_RELATIVE_PATH};
  std::string tried;
  for (const fs::path& path : candidates) {
    std::error_code ec;
    if (!fs::exists(path, ec)) {
      tried += (tried.empty() ? "" : ", ") + path.lexically_normal().string() + " (missing)";
      continue;
    }
    // RTLD_GLOBAL: the libraries the module brings in (OpenBLAS under libtorch)
    // must be visible to dlsym(RTLD_DEFAULT, ...) (learn/threads.cc); the
    // module itself exports one symbol.
    void* handle = dlopen(path.c_str(), RTLD_NOW | RTLD_GLOBAL);
    if (handle == nullptr) {
      const char* why = dlerror();
      tried += (tried.empty() ? "" : ", ") + path.lexically_normal().string() + " (" +
               (why ? why : "dlopen failed") + ")";
      continue;
    }
    using Entry = const CommandTable* (*)();
    auto entry = reinterpret_cast<Entry>(dlsym(handle, "cwp_command_table_v1"));
    CWP_THROW_IF(entry == nullptr, path.string(), ": not a cwp command module (no ",
                 "cwp_command_table_v1)");
    const CommandTable* table = entry();
    CWP_THROW_IF(table == nullptr || table->abi != kCommandTableAbi ||
                     std::strcmp(table->version, kVersion) != 0,
                 path.string(), ": a command module of another build (",
                 table ? table->version : "?", ", table ", table ? table->abi : 0,
                 "); this program is ", kVersion, ", table ", kCommandTableAbi);
    return *table;  // the module stays loaded until the program exits
  }
  throw Error(internal::Concat("cannot load the command module libcwp_commands.so: tried ", tried));
}

}  // namespace

const CommandTable& Commands() {
  static const CommandTable& table = LoadTable();
  return table;
}

}  // namespace cwp
