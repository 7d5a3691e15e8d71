#include "cwp/core/file_util.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <random>
#include <set>
#include <sstream>

#include "cwp/core/error.h"
#include "cwp/core/sha256.h"

namespace cwp {
namespace fs = std::filesystem;

namespace {
// Writes all of `data` to `fd`, retrying short writes and EINTR.
bool WriteAll(int fd, std::string_view data) {
  const char* p = data.data();
  size_t left = data.size();
  while (left > 0) {
    const ssize_t n = ::write(fd, p, left);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return false;
    p += n;
    left -= static_cast<size_t>(n);
  }
  return true;
}
fs::path ParentOrDot(const fs::path& p) {
  return p.has_parent_path() ? p.parent_path() : fs::path(".");
}
}  // namespace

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

fs::path CreateUniqueTemp(const fs::path& target) {
  EnsureDirectory(target.parent_path());
  // O_CREAT | O_EXCL with mode 0666 (as fopen would, less the umask; mkstemp
  // would make it 0600) under a random suffix, retried on a name collision.
  static const char kChars[] = "0123456789abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ";
  std::random_device rd;
  for (int attempt = 0; attempt < 100; ++attempt) {
    std::string name = target.string() + ".tmp.";
    for (int i = 0; i < 6; ++i) name += kChars[rd() % (sizeof(kChars) - 1)];
    const int fd = ::open(name.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
    if (fd >= 0) {
      ::close(fd);
      return name;
    }
    CWP_THROW_IF(errno != EEXIST, target.string(),
                 ": cannot create a temporary file: ", std::strerror(errno));
  }
  throw Error(target.string() + ": cannot create a temporary file: every name tried exists");
}

bool IsAtomicTemp(const fs::path& name) {
  const std::string s = name.filename().string();
  const size_t at = s.rfind(".tmp.");
  return at != std::string::npos && s.size() == at + 5 + 6;
}

void SyncFile(const fs::path& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  CWP_THROW_IF(fd < 0, path.string(), ": cannot open to sync: ", std::strerror(errno));
  const bool ok = ::fsync(fd) == 0;
  const int err = errno;
  ::close(fd);
  CWP_THROW_IF(!ok, path.string(), ": fsync failed: ", std::strerror(err));
}

void SyncDirectory(const fs::path& dir) {
  const fs::path d = dir.empty() ? fs::path(".") : dir;
  const int fd = ::open(d.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  CWP_THROW_IF(fd < 0, d.string(), ": cannot open the directory to sync: ", std::strerror(errno));
  const bool ok = ::fsync(fd) == 0;
  const int err = errno;
  ::close(fd);
  CWP_THROW_IF(!ok, d.string(), ": fsync of the directory failed: ", std::strerror(err));
}

void RenameDurably(const fs::path& from, const fs::path& to) {
  std::error_code ec;
  fs::rename(from, to, ec);
  CWP_THROW_IF(ec, to.string(), ": cannot rename ", from.string(), " into place: ", ec.message());
  SyncDirectory(ParentOrDot(to));
  if (ParentOrDot(from) != ParentOrDot(to)) SyncDirectory(ParentOrDot(from));
}

void RemoveDurably(const fs::path& path) {
  std::error_code ec;
  if (!fs::exists(fs::symlink_status(path, ec))) return;
  fs::remove_all(path, ec);
  CWP_THROW_IF(ec, path.string(), ": cannot remove: ", ec.message());
  SyncDirectory(ParentOrDot(path));
}

void WriteFileAtomic(const fs::path& path, std::string_view contents) {
  FileSet one;
  one.Add(path, contents);
  one.Commit();
}

void WriteFileAtomicWith(const fs::path& path, const std::function<void(const fs::path&)>& write) {
  FileSet one;
  one.AddWith(path, write);
  one.Commit();
}

FileSet::~FileSet() {
  std::error_code ec;
  for (const auto& s : staged_) fs::remove(s.tmp, ec);
}

std::string FileSet::Add(const fs::path& path, std::string_view contents) {
  return AddWith(path, [&](const fs::path& tmp) {
    const int fd = ::open(tmp.c_str(), O_WRONLY | O_TRUNC | O_CLOEXEC);
    CWP_THROW_IF(fd < 0, path.string(), ": cannot write: ", std::strerror(errno));
    const bool ok = WriteAll(fd, contents);
    const int err = errno;
    ::close(fd);
    CWP_THROW_IF(!ok, path.string(), ": write failed: ", std::strerror(err));
  });
}

std::string FileSet::AddWith(const fs::path& path,
                             const std::function<void(const fs::path&)>& write) {
  const fs::path tmp = CreateUniqueTemp(path);
  staged_.push_back({tmp, path});  // removed by the destructor unless committed
  write(tmp);
  SyncFile(tmp);
  return Sha256File(tmp);
}

void FileSet::Commit() {
  std::set<fs::path> dirs;
  for (const auto& s : staged_) {
    std::error_code ec;
    fs::rename(s.tmp, s.target, ec);
    CWP_THROW_IF(ec, s.target.string(), ": cannot rename into place: ", ec.message());
    dirs.insert(ParentOrDot(s.target));
  }
  staged_.clear();
  for (const auto& d : dirs) SyncDirectory(d);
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
