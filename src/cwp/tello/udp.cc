#include "cwp/tello/udp.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstring>

#include "cwp/core/error.h"

namespace cwp {
namespace {

sockaddr_in Address(const std::string& ip, int port) {
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<std::uint16_t>(port));
  CWP_THROW_IF(inet_pton(AF_INET, ip.c_str(), &a.sin_addr) != 1, "'", ip,
               "' is not an IPv4 address (dotted quad)");
  return a;
}

}  // namespace

bool DroppedDatagrams::Note(const UdpEndpoint& from) {
  ++count;
  const std::string who = from.ToString();
  for (const std::string& s : senders)
    if (s == who) return false;
  if (senders.size() >= kMaxSenders) return false;
  senders.push_back(who);
  return true;
}

void ValidateEndpoint(const std::string& what, const std::string& ip, int port) {
  in_addr a{};
  CWP_THROW_IF(inet_pton(AF_INET, ip.c_str(), &a) != 1, what, ": '", ip,
               "' is not an IPv4 address (dotted quad)");
  CWP_THROW_IF(port < 0 || port > 65535, what, ": port ", port, " outside [0, 65535]");
}

UdpSocket::UdpSocket(const std::string& ip, int port) {
  ValidateEndpoint("UDP socket", ip, port);
  fd_ = ::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  CWP_THROW_IF(fd_ < 0, "cannot create a UDP socket: ", std::strerror(errno));
  const int big = 4 << 20;  // the video stream arrives in bursts
  ::setsockopt(fd_, SOL_SOCKET, SO_RCVBUF, &big, sizeof big);
  const sockaddr_in a = Address(ip, port);
  if (::bind(fd_, reinterpret_cast<const sockaddr*>(&a), sizeof a) != 0) {
    const int e = errno;
    ::close(fd_);
    fd_ = -1;
    throw Error("cannot bind UDP " + ip + ":" + std::to_string(port) + ": " + std::strerror(e));
  }
  sockaddr_in bound{};
  socklen_t len = sizeof bound;
  ::getsockname(fd_, reinterpret_cast<sockaddr*>(&bound), &len);
  port_ = ntohs(bound.sin_port);
}

UdpSocket::~UdpSocket() {
  if (fd_ >= 0) ::close(fd_);
}

bool UdpSocket::SendTo(const UdpEndpoint& to, const void* data, std::size_t size) const {
  const sockaddr_in a = Address(to.ip, to.port);
  return ::sendto(fd_, data, size, MSG_NOSIGNAL, reinterpret_cast<const sockaddr*>(&a), sizeof a) ==
         static_cast<ssize_t>(size);
}

bool UdpSocket::Receive(std::vector<std::uint8_t>* data, double timeout_s,
                        UdpEndpoint* from) const {
  pollfd p{fd_, POLLIN, 0};
  const int ms = static_cast<int>(std::ceil(std::max(0.0, timeout_s) * 1000.0));
  int r = 0;
  do {
    r = ::poll(&p, 1, ms);
  } while (r < 0 && errno == EINTR);
  if (r <= 0) return false;
  data->resize(65536);
  sockaddr_in src{};
  socklen_t len = sizeof src;
  const ssize_t n =
      ::recvfrom(fd_, data->data(), data->size(), 0, reinterpret_cast<sockaddr*>(&src), &len);
  if (n < 0) {
    data->clear();
    return false;
  }
  data->resize(static_cast<std::size_t>(n));
  if (from) {
    char buf[INET_ADDRSTRLEN] = {};
    ::inet_ntop(AF_INET, &src.sin_addr, buf, sizeof buf);
    from->ip = buf;
    from->port = ntohs(src.sin_port);
  }
  return true;
}

int UdpSocket::Drain() const {
  int n = 0;
  std::uint8_t buf[2048];
  while (::recv(fd_, buf, sizeof buf, MSG_DONTWAIT) >= 0) ++n;
  return n;
}

}  // namespace cwp
