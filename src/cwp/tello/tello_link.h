#pragma once
// The Tello SDK 2.0 link: commands to the drone's port 8889 with their replies,
// the state packets on a local port (8890), the H.264 video on another (11111),
// decoded as it arrives, and the keepalive that stops the drone's auto-land (it
// lands after 15 s without a command).
//
// Senders: state, video and replies are accepted only from the drone's address
// (replies also only from its command port; state and video from the ports
// given, 0 = any port of the drone's address, since the SDK document does not
// name them). Everything else is dropped, counted and its sender listed in the
// stats. UDP has no authentication: this keeps out every other host and
// program on the Wi-Fi, not one that forges the drone's address (docs/tello.md).
//
// Replies carry no sequence number in the SDK, so the link keeps its own: every
// command waiting for a reply is an entry, in send order. A reply goes to the
// oldest entry whose kind it fits (a query takes a value or an error; any other
// command "ok" or an error), so a stray value never answers `takeoff` and a stray
// "ok" never answers `battery?`. A command whose reply timed out stays owed for
// late_reply_s; an ordinary Send first waits for owed replies (up to that
// window) and for duplicate_window_s after the last reply, so a late or a
// repeated reply is never taken for the answer to the next command. Urgent sends
// (emergency) do not wait; a reply they cannot tell from an owed one goes to the
// owed one, so the urgent command may see a timeout, never a false answer —
// except that repeats of one command are one: a reply owed to an earlier
// `emergency` confirms the `emergency` now waiting.
//
// Threads: one receives and parses state, one receives and decodes video, one
// receives replies, one sends the keepalive; the caller's thread sends
// commands. One ordinary command is in flight at a time; `rc` is sent without
// waiting (the drone never replies to it). Every address and port is an
// option, so tests talk to the emulator on 127.0.0.1 with ports of their own.
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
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
  std::string local_ip = "0.0.0.0";  ///< where state and video are received
  int local_command_port = 0;        ///< replies come back here (0: any free port)
  int state_port = 8890;             ///< 0: any free port (tests; see state_port())
  int video_port = 11111;            ///< 0: any free port
  bool video = true;                 ///< receive and decode video
  double reply_timeout_s = 1.5;      ///< ordinary commands
  double motion_timeout_s = 20.0;    ///< takeoff and land reply when done
  double keepalive_s = 5.0;          ///< send `command` after this long without a send
  int max_datagram = 1460;           ///< video datagram size (a shorter one ends a frame)
  int state_source_port = 0;         ///< state only from drone_ip and this port (0: any port)
  int video_source_port = 0;         ///< video only from drone_ip and this port (0: any port)
  double late_reply_s = 1.0;         ///< a timed-out command's reply is owed this long
  double duplicate_window_s = 0.03;  ///< quiet time after a reply before the next command
  /// Throws cwp::Error naming the first invalid field.
  void Validate() const;
};

struct TelloLinkStats {
  long state_packets = 0, state_errors = 0;  ///< received from the drone; rejected by the parser
  std::string last_state_error;
  long video_datagrams = 0, video_frames = 0, video_errors = 0;
  long commands = 0, replies_ok = 0, replies_error = 0, reply_timeouts = 0;
  long stray_replies = 0;  ///< from the drone, but no command was waiting for one of its kind
  long late_replies = 0;   ///< answers to a command that had timed out (discarded)
  long rc_sent = 0, keepalives = 0, send_failures = 0;
  /// Datagrams from senders other than the drone, per stream.
  DroppedDatagrams state_dropped, video_dropped, replies_dropped;
  std::string state_sender, video_sender;  ///< the first accepted sender of each stream ("ip:port")
};

struct CommandResult {
  bool ok = false;  ///< the reply was "ok" (or a value, for queries)
  TelloReply kind = TelloReply::kInvalid;
  std::string reply;     ///< as received (trimmed)
  std::string error;     ///< "timeout after 1.5 s", "cancelled", "error ..." (empty when ok)
  double latency_s = 0;  ///< send to reply
};

struct TimedState {
  double t_s = 0;  ///< link clock when received
  TelloState state;
};

struct TimedFrame {
  double t_s = 0;  ///< link clock when decoded
  long index = 0;  ///< 1, 2, ... in decoding order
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
  /// polled every 20 ms, ends the wait early (error "cancelled"; the reply is
  /// then owed). Before sending, waits for owed replies (at most late_reply_s)
  /// and the duplicate window; both are discarded and counted.
  CommandResult Send(const std::string& command, double timeout_s = -1,
                     const std::function<bool()>& cancel = {});
  /// Sends `rc a b c d` without waiting; false when the datagram could not be sent.
  bool SendRc(const RcCommand& rc);
  /// Sends a command at once, without waiting for a command in flight or for
  /// owed replies (for `emergency`), and waits up to timeout_s for its reply.
  CommandResult SendUrgent(const std::string& command, double timeout_s);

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
  // A command waiting for (or owing) a reply.
  struct Pending {
    long seq = 0;
    std::string command;
    bool query = false;
    bool waiting = true;  // false: timed out, the reply is owed until `owed_until_s`
    double owed_until_s = 0;
    std::optional<std::string> reply;
    TelloReply kind = TelloReply::kInvalid;
    double reply_t_s = 0;
  };
  void StateLoop();
  void VideoLoop();
  void ReplyLoop();
  void KeepaliveLoop();
  void NoteSent(const std::string& text);
  CommandResult SendAndWait(const std::string& command, double timeout_s,
                            const std::function<bool()>& cancel, bool urgent);
  void PruneOwed(double now);  // under mutex_
  bool HasOwed() const;        // under mutex_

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
  double last_reply_s_ = -1e300;
  long next_seq_ = 1;
  std::deque<std::shared_ptr<Pending>> pending_;  // send order
  std::condition_variable reply_cv_;
  SenderFilter state_from_, video_from_, reply_from_;
  std::atomic<bool> stop_{false};
  std::thread state_thread_, video_thread_, reply_thread_, keepalive_thread_;
};

}  // namespace cwp
