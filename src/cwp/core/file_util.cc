#include "cwp/core/file_util.h"

#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <random>
#include <sstream>

#include "cwp/core/error.h"

namespace cwp {
namespace fs = std::filesystem;

void EnsureDirectory(const fs::path& dir) {
  if (dir.empty()) return;
  std::error_code ec;
  if (fs::exists(dir, ec)) {
    CWP_THROW_IF(!fs::is_directory(dir, ec), dir.string(), ": exists and is not a directory");
    return;
  }
  fs::create_directories(dir, ec);
  CWP_THROW_IF(ec, dir.string(), ": cannot create directory: ", ec.message());
}

void WriteFileAtomic(const fs::path& path, std::string_view contents) {
  EnsureDirectory(path.parent_path());
  // A unique temporary name beside the target, so rename() stays on one filesystem.
  std::random_device rd;
  const fs::path tmp = path.string() + ".tmp." + std::to_string(::getpid()) + "." +
                       std::to_string(rd() % 1000000);
  std::FILE* f = std::fopen(tmp.c_str(), "wb");
  CWP_THROW_IF(f == nullptr, path.string(), ": cannot write: ", std::strerror(errno));
  const size_t written = std::fwrite(contents.data(), 1, contents.size(), f);
  const bool ok = written == contents.size() && std::fflush(f) == 0 && ::fsync(::fileno(f)) == 0;
  const int err = errno;
  std::fclose(f);
  if (!ok) {
    std::remove(tmp.c_str());
    throw Error(internal::Concat(path.string(), ": write failed: ", std::strerror(err)));
  }
  std::error_code ec;
  fs::rename(tmp, path, ec);
  if (ec) {
    std::remove(tmp.c_str());
    throw Error(internal::Concat(path.string(), ": cannot rename into place: ", ec.message()));
  }
}

std::string ReadFile(const fs::path& path) {
  std::error_code ec;
  CWP_THROW_IF(!fs::exists(path, ec), path.string(), ": no such file");
  CWP_THROW_IF(fs::is_directory(path, ec), path.string(), ": is a directory, expected a file");
  std::ifstream in(path, std::ios::binary);
  CWP_THROW_IF(!in, path.string(), ": cannot open for reading");
  std::ostringstream out;
  out << in.rdbuf();
  CWP_THROW_IF(in.bad(), path.string(), ": read failed");
  return out.str();
}

}  // namespace cwp
