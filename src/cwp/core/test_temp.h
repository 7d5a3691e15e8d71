#pragma once
// Test-only helpers. A path under the system's temporary directory that no other test
// process can be using at the same time. ctest runs every test in a process of
// its own and in parallel (-j), so a fixed name such as /tmp/cwp_x.h5 is shared by
// two tests that run together; the process id in the name keeps them apart.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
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

/// A TCP port of the loopback nothing listens on now (the kernel's pick for
/// port 0), for the rendezvous of a distributed job in a test.
inline int FreeTcpPort() {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t len = sizeof a;
  const bool ok = fd >= 0 && ::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0 &&
                  ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len) == 0;
  if (fd >= 0) ::close(fd);
  return ok ? ntohs(a.sin_port) : 29500;
}

}  // namespace cwp::testing_util
