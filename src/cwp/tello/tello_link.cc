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
  CWP_THROW_IF(!(motion_timeout_s > 0), "link.motion_timeout_s must be > 0, got ",
               motion_timeout_s);
  CWP_THROW_IF(!(keepalive_s > 0 && keepalive_s < 15),
               "link.keepalive_s must be in (0, 15) (the drone lands "
               "after 15 s without a command), got ",
               keepalive_s);
  CWP_THROW_IF(max_datagram < 16 || max_datagram > 65507,
               "link.max_datagram must be in [16, 65507], got ", max_datagram);
  CWP_THROW_IF(state_source_port < 0 || state_source_port > 65535,
               "link.state_source_port must be in [0, 65535], got ", state_source_port);
  CWP_THROW_IF(video_source_port < 0 || video_source_port > 65535,
               "link.video_source_port must be in [0, 65535], got ", video_source_port);
  CWP_THROW_IF(!(late_reply_s >= 0 && late_reply_s <= 30),
               "link.late_reply_s must be in [0, 30], got ", late_reply_s);
  CWP_THROW_IF(!(duplicate_window_s >= 0 && duplicate_window_s <= 1),
               "link.duplicate_window_s must be in [0, 1], got ", duplicate_window_s);
}

TelloLink::TelloLink(const TelloLinkOptions& options)
    : options_(options), start_(std::chrono::steady_clock::now()) {
  options_.Validate();
  drone_ = {options_.drone_ip, options_.drone_command_port};
  reply_from_ = {options_.drone_ip, options_.drone_command_port};
  state_from_ = {options_.drone_ip, options_.state_source_port};
  video_from_ = {options_.drone_ip, options_.video_source_port};
  command_socket_ = std::make_unique<UdpSocket>(options_.local_ip, options_.local_command_port);
  state_socket_ = std::make_unique<UdpSocket>(options_.local_ip, options_.state_port);
  if (options_.video)
    video_socket_ = std::make_unique<UdpSocket>(options_.local_ip, options_.video_port);
  state_thread_ = std::thread([this] { StateLoop(); });
  if (options_.video) video_thread_ = std::thread([this] { VideoLoop(); });
  reply_thread_ = std::thread([this] { ReplyLoop(); });
  keepalive_thread_ = std::thread([this] { KeepaliveLoop(); });
}

TelloLink::~TelloLink() {
  stop_ = true;
  for (std::thread* t : {&state_thread_, &video_thread_, &reply_thread_, &keepalive_thread_})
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

CommandResult TelloLink::Send(const std::string& command, double timeout_s,
                              const std::function<bool()>& cancel) {
  if (timeout_s < 0)
    timeout_s = (command == "takeoff" || command == "land") ? options_.motion_timeout_s
                                                            : options_.reply_timeout_s;
  std::lock_guard<std::mutex> one(command_mutex_);
  return SendAndWait(command, timeout_s, cancel, false);
}

CommandResult TelloLink::SendUrgent(const std::string& command, double timeout_s) {
  return SendAndWait(command, timeout_s, {}, true);
}

void TelloLink::PruneOwed(double now) {
  std::erase_if(pending_, [now](const std::shared_ptr<Pending>& p) {
    return !p->waiting && now > p->owed_until_s;
  });
}

bool TelloLink::HasOwed() const {
  return std::any_of(pending_.begin(), pending_.end(),
                     [](const std::shared_ptr<Pending>& p) { return !p->waiting; });
}

CommandResult TelloLink::SendAndWait(const std::string& command, double timeout_s,
                                     const std::function<bool()>& cancel, bool urgent) {
  CommandResult r;
  std::unique_lock<std::mutex> lock(mutex_);
  // `cancel` is the caller's: called without the link's lock.
  auto cancelled = [&] {
    if (stop_) return true;
    if (!cancel) return false;
    lock.unlock();
    const bool c = cancel();
    lock.lock();
    return c;
  };
  if (!urgent) {
    // Owed replies and the duplicate window first: what arrives now is not ours.
    while (true) {
      PruneOwed(Now());
      const double quiet_until = last_reply_s_ + options_.duplicate_window_s;
      if (!HasOwed() && Now() >= quiet_until) break;
      if (cancelled()) {
        r.error = "cancelled";
        return r;
      }
      reply_cv_.wait_for(lock, std::chrono::milliseconds(5));
    }
  }
  auto entry = std::make_shared<Pending>();
  entry->seq = next_seq_++;
  entry->query = !command.empty() && command.back() == '?';
  entry->command = command;
  pending_.push_back(entry);
  ++stats_.commands;
  last_send_s_ = Now();
  sent_.push_back({last_send_s_, command});
  const double t0 = last_send_s_;
  lock.unlock();
  const bool sent = command_socket_->SendTo(drone_, command);
  lock.lock();
  auto give_up = [&](std::string why) {
    entry->waiting = false;
    entry->owed_until_s = Now() + options_.late_reply_s;
    r.error = std::move(why);
    return r;
  };
  if (!sent) {
    ++stats_.send_failures;
    std::erase(pending_, entry);
    r.error = "cannot send '" + command + "' to " + drone_.ToString();
    return r;
  }
  while (!entry->reply) {
    const double left = t0 + timeout_s - Now();
    if (left <= 0) {
      ++stats_.reply_timeouts;
      char b[64];
      std::snprintf(b, sizeof b, "timeout after %.1f s", timeout_s);
      return give_up(b);
    }
    if (cancelled()) return give_up("cancelled");
    reply_cv_.wait_for(lock, std::chrono::duration<double>(std::min(left, 0.02)));
  }
  r.kind = entry->kind;
  r.reply = *entry->reply;
  r.latency_s = entry->reply_t_s - t0;
  if (r.kind == TelloReply::kError) {
    ++stats_.replies_error;
    r.error = r.reply;
  } else {
    ++stats_.replies_ok;
    r.ok = r.kind == TelloReply::kOk || entry->query;
    if (!r.ok) r.error = "unexpected reply '" + r.reply + "'";
  }
  return r;
}

void TelloLink::ReplyLoop() {
  std::vector<std::uint8_t> buf;
  UdpEndpoint from;
  while (!stop_) {
    if (!command_socket_->Receive(&buf, 0.05, &from)) continue;
    std::lock_guard<std::mutex> lock(mutex_);
    if (!reply_from_.Accepts(from)) {
      stats_.replies_dropped.Note(from);
      continue;
    }
    std::string text(buf.begin(), buf.end());
    const TelloReply kind = ClassifyTelloReply(text);
    while (!text.empty() && (text.back() == '\r' || text.back() == '\n' || text.back() == '\0'))
      text.pop_back();
    const double now = Now();
    last_reply_s_ = now;
    PruneOwed(now);
    if (kind == TelloReply::kInvalid) {
      ++stats_.stray_replies;
      continue;
    }
    // A query answers with a value; other commands with "ok" (or "unknown
    // command ..."); an error fits both.
    auto fits = [&](const Pending& p) {
      if (kind == TelloReply::kError) return true;
      if (p.query) return kind == TelloReply::kValue;
      return kind == TelloReply::kOk || text.rfind("unknown command", 0) == 0;
    };
    auto it =
        std::find_if(pending_.begin(), pending_.end(), [&](const auto& p) { return fits(*p); });
    if (it == pending_.end()) {
      ++stats_.stray_replies;
      continue;
    }
    if (!(*it)->waiting) {
      // Repeats of one command are one: the one waiting takes the answer.
      const std::string& c = (*it)->command;
      auto w = std::find_if(pending_.begin(), pending_.end(), [&](const auto& p) {
        return p->waiting && p->command == c && fits(*p);
      });
      if (w != pending_.end()) it = w;
    }
    std::shared_ptr<Pending> p = *it;
    pending_.erase(it);
    if (!p->waiting) {
      ++stats_.late_replies;
      continue;
    }
    p->reply = text.size() > 120 ? text.substr(0, 120) : text;
    p->kind = kind;
    p->reply_t_s = now;
    reply_cv_.notify_all();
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

void TelloLink::StateLoop() {
  std::vector<std::uint8_t> buf;
  UdpEndpoint from;
  while (!stop_) {
    if (!state_socket_->Receive(&buf, 0.05, &from)) continue;
    if (!state_from_.Accepts(from)) {
      std::lock_guard<std::mutex> lock(mutex_);
      stats_.state_dropped.Note(from);
      continue;
    }
    const TelloStateParse p =
        ParseTelloState(std::string_view(reinterpret_cast<const char*>(buf.data()), buf.size()));
    std::lock_guard<std::mutex> lock(mutex_);
    ++stats_.state_packets;
    if (stats_.state_sender.empty()) stats_.state_sender = from.ToString();
    if (!p.ok) {
      ++stats_.state_errors;
      stats_.last_state_error = p.error;
      continue;
    }
    state_ = TimedState{Now(), p.state};
  }
}

void TelloLink::VideoLoop() {
  H264Decoder decoder(static_cast<std::size_t>(options_.max_datagram));
  std::vector<std::uint8_t> buf;
  std::vector<GrayImage> frames;
  UdpEndpoint from;
  while (!stop_) {
    if (!video_socket_->Receive(&buf, 0.05, &from)) continue;
    if (!video_from_.Accepts(from)) {
      std::lock_guard<std::mutex> lock(mutex_);
      stats_.video_dropped.Note(from);
      continue;
    }
    frames.clear();
    decoder.FeedDatagram(buf.data(), buf.size(), &frames);
    std::lock_guard<std::mutex> lock(mutex_);
    ++stats_.video_datagrams;
    if (stats_.video_sender.empty()) stats_.video_sender = from.ToString();
    stats_.video_errors = decoder.stats().errors;
    for (GrayImage& f : frames) {
      ++stats_.video_frames;
      frame_ =
          TimedFrame{Now(), stats_.video_frames, std::make_shared<const GrayImage>(std::move(f))};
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
    if (last < -1e299 || Now() - last < options_.keepalive_s)
      continue;  // nothing sent yet: not our link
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
