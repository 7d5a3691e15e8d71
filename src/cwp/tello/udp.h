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

/// Who may send to a socket: one address and one port (port 0: any port of
/// that address). UDP carries no authentication; this keeps out every other
/// host and program, not a sender that forges the source address.
struct SenderFilter {
  std::string ip;
  int port = 0;
  bool Accepts(const UdpEndpoint& from) const {
    return from.ip == ip && (port == 0 || from.port == port);
  }
  std::string ToString() const {
    return ip + ":" + (port == 0 ? std::string("*") : std::to_string(port));
  }
};

/// Datagrams refused by a SenderFilter: how many, and the distinct senders
/// (the first kMaxSenders of them, "ip:port").
struct DroppedDatagrams {
  static constexpr std::size_t kMaxSenders = 8;
  long count = 0;
  std::vector<std::string> senders;
  /// Counts one; true when `from` is a new sender, now listed (worth a log line).
  bool Note(const UdpEndpoint& from);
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
  bool Receive(std::vector<std::uint8_t>* data, double timeout_s,
               UdpEndpoint* from = nullptr) const;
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
