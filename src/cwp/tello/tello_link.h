#pragma once
// The Tello SDK 2.0 link (issue 6, part 1): commands to the drone's port 8889
// with their replies, the state packets on a local port (8890), the H.264 video
// on another (11111), decoded as it arrives, and the keepalive that stops the
// drone's auto-land (it lands after 15 s without a command).
//
// Threads: one receives and parses state, one receives and decodes video, one
// sends the keepalive; the caller's thread sends commands. One command is in
// flight at a time (a mutex); `rc` is sent without waiting (the drone never
// replies to it). Every address and port is an option, so tests talk to the
// emulator on 127.0.0.1 with ports of their own.
#include <atomic>
#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "cwp/core/image.h"
#include "cwp/tello/h264.h"
#include "cwp/tello/tello_protocol.h"
#include "cwp/tello/udp.h"

namespace cwp {

struct TelloLinkOptions {
  std::string drone_ip = "192.168.10.1";  ///< the Tello's address on its own Wi-Fi
  int drone_command_port = 8889;
  std::string local_ip = "0.0.0.0";       ///< where state and video are received
  int local_command_port = 0;             ///< replies come back here (0: any free port)
  int state_port = 8890;                  ///< 0: any free port (tests; see state_port())
  int video_port = 11111;                 ///< 0: any free port
  bool video = true;                      ///< receive and decode video
  double reply_timeout_s = 1.5;           ///< ordinary commands
  double motion_timeout_s = 20.0;         ///< takeoff and land reply when done
  double keepalive_s = 5.0;               ///< send `command` after this long without a send
  int max_datagram = 1460;                ///< video datagram size (a shorter one ends a frame)
  /// Throws cwp::Error naming the first invalid field.
  void Validate() const;
};

struct TelloLinkStats {
  long state_packets = 0, state_errors = 0;  ///< received; rejected by the parser
  std::string last_state_error;
  long video_datagrams = 0, video_frames = 0, video_errors = 0;
  long commands = 0, replies_ok = 0, replies_error = 0, reply_timeouts = 0, stray_replies = 0;
  long rc_sent = 0, keepalives = 0, send_failures = 0;
};

struct CommandResult {
  bool ok = false;          ///< the reply was "ok" (or a value, for queries)
  TelloReply kind = TelloReply::kInvalid;
  std::string reply;        ///< as received (trimmed)
  std::string error;        ///< "timeout after 1.5 s", "cancelled", "error ..." (empty when ok)
  double latency_s = 0;     ///< send to reply
};

struct TimedState {
  double t_s = 0;           ///< link clock when received
  TelloState state;
};

struct TimedFrame {
  double t_s = 0;           ///< link clock when decoded
  long index = 0;           ///< 1, 2, ... in decoding order
  std::shared_ptr<const GrayImage> image;
};

/// A command sent (for flight logs).
struct SentCommand {
  double t_s = 0;
  std::string text;
};

class TelloLink {
 public:
  /// Binds the sockets and starts the receiving threads. Throws cwp::Error when
  /// a port cannot be bound (e.g. another program holds 8890).
  explicit TelloLink(const TelloLinkOptions& options);
  ~TelloLink();  ///< stops the threads (sends nothing)
  TelloLink(const TelloLink&) = delete;
  TelloLink& operator=(const TelloLink&) = delete;

  /// Sends a command and waits for its reply: timeout_s < 0 picks
  /// motion_timeout_s for takeoff/land, reply_timeout_s otherwise. `cancel`,
  /// polled every 20 ms, ends the wait early (error "cancelled"). Replies that
  /// arrive for an earlier command are discarded first (counted as stray).
  CommandResult Send(const std::string& command, double timeout_s = -1,
                     const std::function<bool()>& cancel = {});
  /// Sends `rc a b c d` without waiting; false when the datagram could not be sent.
  bool SendRc(const RcCommand& rc);
  /// Sends a datagram at once, without a reply and without waiting for a command
  /// in flight (for `emergency`).
  bool SendImmediately(const std::string& command);

  /// Seconds since the link started (steady clock): the flight clock.
  double Now() const;
  std::optional<TimedState> state() const;
  std::optional<TimedFrame> frame() const;
  TelloLinkStats stats() const;
  std::vector<SentCommand> sent() const;  ///< every command sent, in order (rc included)
  const TelloLinkOptions& options() const { return options_; }
  /// The bound local ports (the options' ports, or the ones picked for 0).
  int state_port() const { return state_socket_->local_port(); }
  int video_port() const { return video_socket_ ? video_socket_->local_port() : 0; }
  int command_port() const { return command_socket_->local_port(); }

 private:
  void StateLoop();
  void VideoLoop();
  void KeepaliveLoop();
  void NoteSent(const std::string& text);

  TelloLinkOptions options_;
  UdpEndpoint drone_;
  std::chrono::steady_clock::time_point start_;
  std::unique_ptr<UdpSocket> command_socket_, state_socket_, video_socket_;
  std::mutex command_mutex_;  // one command in flight
  mutable std::mutex mutex_;  // everything below
  std::optional<TimedState> state_;
  std::optional<TimedFrame> frame_;
  TelloLinkStats stats_;
  std::vector<SentCommand> sent_;
  double last_send_s_ = -1e300;
  std::atomic<bool> stop_{false};
  std::thread state_thread_, video_thread_, keepalive_thread_;
};

}  // namespace cwp
