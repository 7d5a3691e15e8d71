#include "cwp/tello/tello_link.h"

#include <algorithm>
#include <cstdio>

#include "cwp/core/error.h"

namespace cwp {

void TelloLinkOptions::Validate() const {
  ValidateEndpoint("link.drone", drone_ip, drone_command_port);
  ValidateEndpoint("link.local", local_ip, local_command_port);
  ValidateEndpoint("link.state_port", local_ip, state_port);
  ValidateEndpoint("link.video_port", local_ip, video_port);
  CWP_THROW_IF(drone_command_port == 0, "link.drone_command_port must not be 0");
  CWP_THROW_IF(state_port != 0 && state_port == video_port,
               "link.state_port and link.video_port must differ, got ", state_port, " twice");
  CWP_THROW_IF(!(reply_timeout_s > 0), "link.reply_timeout_s must be > 0, got ", reply_timeout_s);
  CWP_THROW_IF(!(motion_timeout_s > 0), "link.motion_timeout_s must be > 0, got ", motion_timeout_s);
  CWP_THROW_IF(!(keepalive_s > 0 && keepalive_s < 15), "link.keepalive_s must be in (0, 15) (the drone lands "
               "after 15 s without a command), got ", keepalive_s);
  CWP_THROW_IF(max_datagram < 16 || max_datagram > 65507, "link.max_datagram must be in [16, 65507], got ",
               max_datagram);
}

TelloLink::TelloLink(const TelloLinkOptions& options)
    : options_(options), start_(std::chrono::steady_clock::now()) {
  options_.Validate();
  drone_ = {options_.drone_ip, options_.drone_command_port};
  command_socket_ = std::make_unique<UdpSocket>(options_.local_ip, options_.local_command_port);
  state_socket_ = std::make_unique<UdpSocket>(options_.local_ip, options_.state_port);
  if (options_.video) video_socket_ = std::make_unique<UdpSocket>(options_.local_ip, options_.video_port);
  state_thread_ = std::thread([this] { StateLoop(); });
  if (options_.video) video_thread_ = std::thread([this] { VideoLoop(); });
  keepalive_thread_ = std::thread([this] { KeepaliveLoop(); });
}

TelloLink::~TelloLink() {
  stop_ = true;
  for (std::thread* t : {&state_thread_, &video_thread_, &keepalive_thread_})
    if (t->joinable()) t->join();
}

double TelloLink::Now() const {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
}

void TelloLink::NoteSent(const std::string& text) {
  std::lock_guard<std::mutex> lock(mutex_);
  last_send_s_ = Now();
  sent_.push_back({last_send_s_, text});
}

CommandResult TelloLink::Send(const std::string& command, double timeout_s, const std::function<bool()>& cancel) {
  if (timeout_s < 0)
    timeout_s = (command == "takeoff" || command == "land") ? options_.motion_timeout_s : options_.reply_timeout_s;
  std::lock_guard<std::mutex> one(command_mutex_);
  CommandResult r;
  const int stray = command_socket_->Drain();
  NoteSent(command);
  const double t0 = Now();
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stats_.stray_replies += stray;
    ++stats_.commands;
  }
  if (!command_socket_->SendTo(drone_, command)) {
    std::lock_guard<std::mutex> lock(mutex_);
    ++stats_.send_failures;
    r.error = "cannot send '" + command + "' to " + drone_.ToString();
    return r;
  }
  std::vector<std::uint8_t> buf;
  UdpEndpoint from;
  while (true) {
    const double left = t0 + timeout_s - Now();
    if (left <= 0) {
      std::lock_guard<std::mutex> lock(mutex_);
      ++stats_.reply_timeouts;
      char b[64];
      std::snprintf(b, sizeof b, "timeout after %.1f s", timeout_s);
      r.error = b;
      return r;
    }
    if (cancel && cancel()) {
      r.error = "cancelled";
      return r;
    }
    if (!command_socket_->Receive(&buf, std::min(left, 0.02), &from)) continue;
    if (from.ip != drone_.ip) continue;  // not the drone
    std::string text(buf.begin(), buf.end());
    r.kind = ClassifyTelloReply(text);
    while (!text.empty() && (text.back() == '\r' || text.back() == '\n' || text.back() == '\0')) text.pop_back();
    if (r.kind == TelloReply::kInvalid) {
      std::lock_guard<std::mutex> lock(mutex_);
      ++stats_.stray_replies;
      continue;
    }
    r.reply = text.size() > 120 ? text.substr(0, 120) : text;
    r.latency_s = Now() - t0;
    std::lock_guard<std::mutex> lock(mutex_);
    if (r.kind == TelloReply::kError) {
      ++stats_.replies_error;
      r.error = r.reply;
    } else {
      ++stats_.replies_ok;
      r.ok = r.kind == TelloReply::kOk || command.back() == '?';
      if (!r.ok) r.error = "unexpected reply '" + r.reply + "'";
    }
    return r;
  }
}

bool TelloLink::SendRc(const RcCommand& rc) {
  const std::string text = rc.ToString();
  NoteSent(text);
  const bool ok = command_socket_->SendTo(drone_, text);
  std::lock_guard<std::mutex> lock(mutex_);
  ++stats_.rc_sent;
  if (!ok) ++stats_.send_failures;
  return ok;
}

bool TelloLink::SendImmediately(const std::string& command) {
  NoteSent(command);
  const bool ok = command_socket_->SendTo(drone_, command);
  std::lock_guard<std::mutex> lock(mutex_);
  ++stats_.commands;
  if (!ok) ++stats_.send_failures;
  return ok;
}

void TelloLink::StateLoop() {
  std::vector<std::uint8_t> buf;
  while (!stop_) {
    if (!state_socket_->Receive(&buf, 0.05)) continue;
    const TelloStateParse p =
        ParseTelloState(std::string_view(reinterpret_cast<const char*>(buf.data()), buf.size()));
    std::lock_guard<std::mutex> lock(mutex_);
    ++stats_.state_packets;
    if (!p.ok) {
      ++stats_.state_errors;
      stats_.last_state_error = p.error;
      continue;
    }
    state_ = TimedState{Now(), p.state};
  }
}

void TelloLink::VideoLoop() {
  H264Decoder decoder;
  std::vector<std::uint8_t> buf;
  std::vector<GrayImage> frames;
  while (!stop_) {
    if (!video_socket_->Receive(&buf, 0.05)) continue;
    frames.clear();
    decoder.FeedDatagram(buf.data(), buf.size(), &frames, static_cast<std::size_t>(options_.max_datagram));
    std::lock_guard<std::mutex> lock(mutex_);
    ++stats_.video_datagrams;
    stats_.video_errors = decoder.stats().errors;
    for (GrayImage& f : frames) {
      ++stats_.video_frames;
      frame_ = TimedFrame{Now(), stats_.video_frames, std::make_shared<const GrayImage>(std::move(f))};
    }
  }
}

void TelloLink::KeepaliveLoop() {
  while (!stop_) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    double last = 0;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      last = last_send_s_;
    }
    if (last < -1e299 || Now() - last < options_.keepalive_s) continue;  // nothing sent yet: not our link
    std::unique_lock<std::mutex> one(command_mutex_, std::try_to_lock);
    if (!one.owns_lock()) continue;  // a command is in flight: it keeps the drone alive
    one.unlock();
    {
      std::lock_guard<std::mutex> lock(mutex_);
      ++stats_.keepalives;
    }
    Send("command", options_.reply_timeout_s, [this] { return stop_.load(); });
  }
}

std::optional<TimedState> TelloLink::state() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return state_;
}
std::optional<TimedFrame> TelloLink::frame() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return frame_;
}
TelloLinkStats TelloLink::stats() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return stats_;
}
std::vector<SentCommand> TelloLink::sent() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return sent_;
}

}  // namespace cwp
