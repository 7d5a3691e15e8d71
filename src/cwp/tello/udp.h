#pragma once
// A small IPv4 UDP socket (POSIX): the only network code of cwp. Addresses are
// dotted quads ("127.0.0.1", "0.0.0.0" to bind all interfaces).
#include <cstdint>
#include <string>
#include <vector>

namespace cwp {

struct UdpEndpoint {
  std::string ip = "127.0.0.1";
  int port = 0;
  bool operator==(const UdpEndpoint& o) const { return ip == o.ip && port == o.port; }
  std::string ToString() const { return ip + ":" + std::to_string(port); }
};

class UdpSocket {
 public:
  /// Binds to ip:port (port 0: any free port). Throws cwp::Error naming the
  /// address when the socket cannot be created or bound (e.g. port in use).
  UdpSocket(const std::string& ip, int port);
  ~UdpSocket();
  UdpSocket(const UdpSocket&) = delete;
  UdpSocket& operator=(const UdpSocket&) = delete;

  /// Sends one datagram; false on failure (the caller counts it; UDP is lossy).
  bool SendTo(const UdpEndpoint& to, const void* data, std::size_t size) const;
  bool SendTo(const UdpEndpoint& to, const std::string& text) const {
    return SendTo(to, text.data(), text.size());
  }
  /// Waits up to timeout_s (>= 0) for one datagram; false on timeout. `from`, if
  /// given, receives the sender.
  bool Receive(std::vector<std::uint8_t>* data, double timeout_s, UdpEndpoint* from = nullptr) const;
  /// Discards every datagram already queued; returns how many.
  int Drain() const;
  /// The bound local port.
  int local_port() const { return port_; }

 private:
  int fd_ = -1;
  int port_ = 0;
};

/// Throws cwp::Error unless `ip` is a dotted-quad IPv4 address and 0 <= port <= 65535.
void ValidateEndpoint(const std::string& what, const std::string& ip, int port);

}  // namespace cwp
