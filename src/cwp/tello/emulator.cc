#include "cwp/tello/emulator.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "cwp/core/error.h"
#include "cwp/core/hash.h"
#include "cwp/tello/pose_source.h"

namespace cwp {
namespace {

constexpr double kPhysicsDt = 0.005;  // [s] real-time step of the emulated drone
constexpr double kLandSpeed = 0.5;    // [m/s]
constexpr double kClimbSpeed = 0.8;   // [m/s]

struct Delayed {
  double due_s;
  UdpEndpoint to;
  std::vector<std::uint8_t> bytes;
};

// Sends every queued datagram that is due at `now_s` (queues are in due order).
void SendDue(const UdpSocket& socket, std::deque<Delayed>* queue, double now_s) {
  while (!queue->empty() && queue->front().due_s <= now_s) {
    socket.SendTo(queue->front().to, queue->front().bytes.data(), queue->front().bytes.size());
    queue->pop_front();
  }
}

}  // namespace

const char* EmulatorPhaseName(EmulatorPhase p) {
  switch (p) {
    case EmulatorPhase::kLanded:
      return "landed";
    case EmulatorPhase::kTakingOff:
      return "taking off";
    case EmulatorPhase::kFlying:
      return "flying";
    case EmulatorPhase::kLanding:
      return "landing";
    case EmulatorPhase::kStopped:
      return "motors stopped";
  }
  return "?";
}

void TelloEmulatorFaults::Validate() const {
  CWP_THROW_IF(!(state_loss >= 0 && state_loss <= 1), "faults.state_loss must be in [0, 1], got ",
               state_loss);
  CWP_THROW_IF(!(video_loss >= 0 && video_loss <= 1), "faults.video_loss must be in [0, 1], got ",
               video_loss);
  CWP_THROW_IF(!(delay_s >= 0 && delay_s <= 10), "faults.delay_s must be in [0, 10], got ",
               delay_s);
  CWP_THROW_IF(std::isfinite(battery_pct) && !(battery_pct >= 0 && battery_pct <= 100),
               "faults.battery_pct must be in [0, 100], got ", battery_pct);
  CWP_THROW_IF(!(reply_delay_s >= 0 && reply_delay_s <= 30),
               "faults.reply_delay_s must be in [0, 30], got ", reply_delay_s);
  CWP_THROW_IF(drop_emergencies < 0, "faults.drop_emergencies must be >= 0, got ",
               drop_emergencies);
}

void TelloEmulatorOptions::Validate() const {
  ValidateEndpoint("emulator.ip", ip, command_port);
  ValidateEndpoint("emulator.client_ip", client_ip, state_port);
  ValidateEndpoint("emulator.video_port", client_ip, video_port);
  ValidateEndpoint("emulator.mocap", mocap_ip, mocap_port);
  CWP_THROW_IF(!(state_rate_hz > 0 && state_rate_hz <= 100),
               "emulator.state_rate_hz must be in (0, 100], got ", state_rate_hz);
  video.Validate();
  CWP_THROW_IF(max_datagram < 16 || max_datagram > 65507,
               "emulator.max_datagram must be in [16, 65507]");
  CWP_THROW_IF(!ground_W.allFinite(), "emulator.ground_W must be finite");
  CWP_THROW_IF(!(takeoff_height_m > 0.1 && takeoff_height_m < 5),
               "emulator.takeoff_height_m must be in (0.1, 5), got ", takeoff_height_m);
  rc.Validate();
  params.Validate();
  CWP_THROW_IF(!(auto_land_s > 0), "emulator.auto_land_s must be > 0");
  CWP_THROW_IF(!(battery_pct >= 0 && battery_pct <= 100),
               "emulator.battery_pct must be in [0, 100]");
  CWP_THROW_IF(!(battery_drain_pct_per_min >= 0),
               "emulator.battery_drain_pct_per_min must be >= 0");
  CWP_THROW_IF(!(mocap_rate_hz > 0 && mocap_rate_hz <= 500),
               "emulator.mocap_rate_hz must be in (0, 500]");
  faults.Validate();
}

TelloEmulator::TelloEmulator(const TelloEmulatorOptions& options, RenderFn render)
    : options_(options),
      render_(std::move(render)),
      start_(std::chrono::steady_clock::now()),
      quad_(options.params,
            [&] {
              QuadrotorOptions q = options.quadrotor;
              q.yaw_rad = options.rc.heading_rad;
              return q;
            }()),
      rng_(options.seed) {
  options_.Validate();
  command_socket_ = std::make_unique<UdpSocket>(options_.ip, options_.command_port);
  out_socket_ = std::make_unique<UdpSocket>(options_.ip, 0);
  quad_.Reset(options_.ground_W);
  battery_pct_ = options_.battery_pct;
  faults_ = options_.faults;
  reply_delay_s_ = faults_.reply_delay_s;
  duplicate_replies_ = faults_.duplicate_replies;
}

TelloEmulator::~TelloEmulator() { Stop(); }

double TelloEmulator::Now() const {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
}

void TelloEmulator::Start() {
  if (command_thread_.joinable()) return;
  stop_ = false;
  command_thread_ = std::thread([this] { CommandLoop(); });
  physics_thread_ = std::thread([this] { PhysicsLoop(); });
  video_thread_ = std::thread([this] { VideoLoop(); });
}

void TelloEmulator::Stop() {
  stop_ = true;
  for (std::thread* t : {&command_thread_, &physics_thread_, &video_thread_})
    if (t->joinable()) t->join();
}

void TelloEmulator::SetClientPorts(int state_port, int video_port, int mocap_port) {
  if (mocap_port > 0) {
    ValidateEndpoint("emulator.mocap_port", options_.mocap_ip, mocap_port);
    options_.mocap_port = mocap_port;
  }
  CWP_THROW_IF(command_thread_.joinable(), "SetClientPorts after Start()");
  ValidateEndpoint("emulator.state_port", options_.client_ip, state_port);
  ValidateEndpoint("emulator.video_port", options_.client_ip, video_port);
  options_.state_port = state_port;
  options_.video_port = video_port;
}

void TelloEmulator::SetFaults(const TelloEmulatorFaults& faults) {
  faults.Validate();
  {
    std::lock_guard<std::mutex> lock(reply_mutex_);
    reply_delay_s_ = faults.reply_delay_s;
    duplicate_replies_ = faults.duplicate_replies;
  }
  std::lock_guard<std::mutex> lock(mutex_);
  faults_ = faults;
}

EmulatorSnapshot TelloEmulator::Snapshot() const {
  std::lock_guard<std::mutex> lock(mutex_);
  EmulatorSnapshot s = counters_;
  s.t_s = Now();
  s.phase = phase_;
  s.vehicle = quad_.state();
  s.battery_pct = battery_pct_;
  return s;
}

std::vector<EmulatorCommand> TelloEmulator::Commands() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return commands_;
}

void TelloEmulator::Reply(const UdpEndpoint& to, const std::string& text) {
  std::lock_guard<std::mutex> lock(reply_mutex_);
  if (reply_delay_s_ <= 0 && !duplicate_replies_) {
    command_socket_->SendTo(to, text);
    return;
  }
  const double due = Now() + reply_delay_s_;
  replies_.push_back({due, to, text});
  if (duplicate_replies_) replies_.push_back({due + 0.01, to, text});
}

void TelloEmulator::SendDueReplies() {
  std::lock_guard<std::mutex> lock(reply_mutex_);
  const double now = Now();
  while (!replies_.empty() && replies_.front().due_s <= now) {
    command_socket_->SendTo(replies_.front().to, replies_.front().text);
    replies_.pop_front();
  }
}

// Long: the SDK 2.0 command dispatcher, one branch per command, so each reply
// reads beside the SDK's text.
void TelloEmulator::CommandLoop() {
  std::vector<std::uint8_t> buf;
  UdpEndpoint from;
  while (!stop_) {
    if (!command_socket_->Receive(&buf, 0.05, &from)) continue;
    const std::string text(buf.begin(), buf.end());
    const TelloCommand c = ParseTelloCommand(text);
    std::string reply;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      const double now = Now();
      commands_.push_back({now, text.size() > 200 ? text.substr(0, 200) : text, c});
      if (faults_.ignore_commands) continue;
      using K = TelloCommand::Kind;
      if (c.kind == K::kEmergency && faults_.drop_emergencies > 0) {
        --faults_.drop_emergencies;  // lost on the way: not executed, no reply
        continue;
      }
      const bool airborne = phase_ == EmulatorPhase::kTakingOff ||
                            phase_ == EmulatorPhase::kFlying || phase_ == EmulatorPhase::kLanding;
      if (c.kind == K::kRc) {
        // Never a reply, well formed or not; a malformed one is ignored.
        if (sdk_ && c.error.empty() && phase_ == EmulatorPhase::kFlying) {
          last_command_s_ = now;
          rc_velocity_W_ = options_.rc.ToVelocity(RcCommand{c.rc});
        }
      } else if (c.kind == K::kInvalid) {
        reply = "error " + c.error;
      } else if (c.kind == K::kCommand) {
        sdk_ = true;
        last_command_s_ = now;
        reply = "ok";
      } else if (!sdk_) {
        reply = "error not in SDK mode (send 'command' first)";
      } else {
        last_command_s_ = now;
        switch (c.kind) {
          case K::kStreamOn:
            stream_ = true;
            reply = "ok";
            break;
          case K::kStreamOff:
            stream_ = false;
            reply = "ok";
            break;
          case K::kTakeoff:
            if (phase_ != EmulatorPhase::kLanded) {
              reply = phase_ == EmulatorPhase::kStopped ? "error motors stopped (emergency)"
                                                        : "error already flying";
            } else if (battery_pct_ < 10) {
              reply = "error battery low";
            } else if (pending_reply_) {
              reply = "error busy";
            } else {
              phase_ = EmulatorPhase::kTakingOff;
              phase_start_s_ = now;
              takeoff_from_W_ = quad_.state().p_WB;  // where it landed last (ground_W at first)
              quad_.Reset(takeoff_from_W_);
              rc_velocity_W_.setZero();
              pending_reply_ = from;
              ++counters_.takeoffs;
            }
            break;
          case K::kLand:
            if (!airborne || phase_ == EmulatorPhase::kLanding) {
              reply =
                  phase_ == EmulatorPhase::kLanding ? "error already landing" : "error not flying";
            } else {
              // A takeoff still climbing is abandoned without a reply (its
              // sender has stopped waiting: it sent land).
              phase_ = EmulatorPhase::kLanding;
              phase_start_s_ = now;
              counters_.last_landing_reason = "land command";
              pending_reply_ = from;
            }
            break;
          case K::kEmergency:
            if (airborne) {
              if (pending_reply_) Reply(*pending_reply_, "error motors stopped");
              pending_reply_.reset();
              phase_ = EmulatorPhase::kStopped;
              ++counters_.emergencies;
              Eigen::Vector3d p = quad_.state().p_WB;
              p.z() = options_.ground_W.z();
              quad_.Reset(p);  // it falls; the emulator puts it on the floor at once
            }
            reply = "ok";
            break;
          case K::kStop:  // hover; "works at any time"
            rc_velocity_W_.setZero();
            reply = "ok";
            break;
          case K::kSetSpeed:
            speed_cm_s_ = c.speed_cm_s;
            reply = "ok";
            break;
          case K::kQuery: {
            char b[64];
            if (c.query == "battery?")
              std::snprintf(b, sizeof b, "%d", static_cast<int>(battery_pct_));
            else if (c.query == "time?")
              std::snprintf(b, sizeof b, "%ds", static_cast<int>(flight_time_s_));
            else if (c.query == "speed?")
              std::snprintf(b, sizeof b, "%d.0", speed_cm_s_);
            else if (c.query == "wifi?")
              std::snprintf(b, sizeof b, "90");  // signal-to-noise ratio
            else if (c.query == "sdk?")
              std::snprintf(b, sizeof b, "20");
            else
              std::snprintf(b, sizeof b, "0TQZEMULATOR01");
            reply = b;
            break;
          }
          default:
            break;
        }
      }
    }
    if (!reply.empty()) Reply(from, reply);
  }
}

TelloState TelloEmulator::StateNow() const {
  const VehicleState& v = quad_.state();
  TelloState s;
  const Eigen::Matrix3d R = v.q_WB.toRotationMatrix();
  // Z-Y-X Euler angles of the body (FLU) in W; yaw relative to the held heading.
  const double yaw = std::atan2(R(1, 0), R(0, 0)) - options_.rc.heading_rad;
  const double pitch = std::asin(std::clamp(-R(2, 0), -1.0, 1.0));
  const double roll = std::atan2(R(2, 1), R(2, 2));
  constexpr double kDeg = 180.0 / 3.14159265358979323846;
  s.pitch_deg = pitch * kDeg;  // about the body y axis (left): + nose down (the SDK gives no sign)
  s.roll_deg = roll * kDeg;
  s.yaw_deg = std::remainder(yaw, 2 * 3.14159265358979323846) * kDeg;
  s.vg_dm_s = StateVelocityDm(v.v_WB, options_.rc.heading_rad);
  const double h = v.p_WB.z() - options_.ground_W.z();
  s.h_cm = phase_ == EmulatorPhase::kLanded || phase_ == EmulatorPhase::kStopped ? 0 : h * 100;
  s.tof_cm = 10 + std::max(0.0, h) * 100;
  s.battery_pct = battery_pct_;
  s.baro_m = 100.0 + v.p_WB.z();
  s.motor_time_s = flight_time_s_;
  s.templ_c = 60 + flight_time_s_ / 30;
  s.temph_c = s.templ_c + 2;
  s.accel_mg = Eigen::Vector3d(0, 0, -1000);
  if (options_.mission_pad) {
    s.has_mission_pad = true;
    const Eigen::Vector3d d = v.p_WB - options_.pad_W;
    const bool seen = (phase_ == EmulatorPhase::kFlying || phase_ == EmulatorPhase::kLanding) &&
                      d.head<2>().norm() < 1.0 && d.z() > 0.3 && d.z() < 2.5;
    s.mid = seen ? 1 : -1;
    s.pad_xyz_cm = seen ? Eigen::Vector3d(d * 100) : Eigen::Vector3d(-100, -100, -100);
    s.mpry_deg =
        seen ? Eigen::Vector3d(s.pitch_deg, s.roll_deg, s.yaw_deg) : Eigen::Vector3d::Zero();
  }
  return s;
}

// Long: the real-time loop's tick (rc to velocity, the quadrotor step, auto-land
// and battery, the state and motion-capture datagrams with their injected
// faults and delays), whose steps share the tick's time and random draws.
void TelloEmulator::PhysicsLoop() {
  std::deque<Delayed> queue;
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  const UdpEndpoint state_to{options_.client_ip, options_.state_port};
  const UdpEndpoint mocap_to{options_.mocap_ip, options_.mocap_port};
  double next_state = 0, next_mocap = 0;
  std::string last_mocap;
  auto tick = std::chrono::steady_clock::now();
  while (!stop_) {
    tick += std::chrono::microseconds(static_cast<long>(kPhysicsDt * 1e6));
    std::this_thread::sleep_until(tick);
    std::optional<UdpEndpoint> reply_to;
    std::string reply;
    std::string state_packet, mocap_packet;
    double delay = 0;
    bool send_state = false;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      const double now = Now();
      const Eigen::Vector3d hover =
          takeoff_from_W_ + Eigen::Vector3d(0, 0, options_.takeoff_height_m);
      const Eigen::Vector3d p = quad_.state().p_WB;
      Eigen::Vector3d v = Eigen::Vector3d::Zero();
      auto land = [&](const std::string& why) {
        phase_ = EmulatorPhase::kLanding;
        phase_start_s_ = now;
        counters_.last_landing_reason = why;
      };
      switch (phase_) {
        case EmulatorPhase::kTakingOff:
          v = 2.0 * (hover - p);
          if (v.norm() > kClimbSpeed) v *= kClimbSpeed / v.norm();
          if ((hover - p).norm() < 0.03 || now - phase_start_s_ > 8) {
            phase_ = EmulatorPhase::kFlying;
            rc_velocity_W_.setZero();
            last_command_s_ = now;
            if (pending_reply_) reply_to = pending_reply_, reply = "ok";
            pending_reply_.reset();
          }
          break;
        case EmulatorPhase::kFlying:
          v = rc_velocity_W_;
          if (now - last_command_s_ > options_.auto_land_s) {
            char b[80];
            std::snprintf(b, sizeof b, "auto-land: no command for %.0f s", options_.auto_land_s);
            land(b);
          } else if (battery_pct_ < 10) {
            land("battery below 10%");
          }
          break;
        case EmulatorPhase::kLanding:
          v = Eigen::Vector3d(0, 0, -kLandSpeed);
          if (p.z() <= options_.ground_W.z() + 0.01) {
            phase_ = EmulatorPhase::kLanded;
            ++counters_.landings;
            quad_.Reset(Eigen::Vector3d(p.x(), p.y(), options_.ground_W.z()));
            if (pending_reply_) reply_to = pending_reply_, reply = "ok";
            pending_reply_.reset();
          }
          break;
        default:
          break;
      }
      if (phase_ == EmulatorPhase::kTakingOff || phase_ == EmulatorPhase::kFlying ||
          phase_ == EmulatorPhase::kLanding) {
        quad_.Advance(v, kPhysicsDt);
        flight_time_s_ += kPhysicsDt;
        battery_pct_ =
            std::max(0.0, battery_pct_ - options_.battery_drain_pct_per_min / 60.0 * kPhysicsDt);
      }
      if (std::isfinite(faults_.battery_pct)) battery_pct_ = faults_.battery_pct;
      if (sdk_ && now >= next_state) {
        next_state = now + 1.0 / options_.state_rate_hz;
        if (!faults_.state_silent && uni(rng_) >= faults_.state_loss) {
          state_packet = FormatTelloState(StateNow());
          send_state = true;
          ++counters_.state_sent;
        }
      }
      delay = faults_.delay_s;
      if (options_.mocap_port > 0 && now >= next_mocap) {
        next_mocap = now + 1.0 / options_.mocap_rate_hz;
        const VehicleState& s = quad_.state();
        if (!faults_.mocap_frozen || last_mocap.empty())
          last_mocap = FormatPosePacket(now, s.p_WB, s.q_WB);
        if (!faults_.mocap_silent) mocap_packet = last_mocap;
      }
    }
    if (reply_to) Reply(*reply_to, reply);
    SendDueReplies();
    const double now = Now();
    if (send_state)
      queue.push_back({now + delay, state_to, {state_packet.begin(), state_packet.end()}});
    if (!mocap_packet.empty()) out_socket_->SendTo(mocap_to, mocap_packet);
    SendDue(*out_socket_, &queue, now);
  }
}

void TelloEmulator::VideoLoop() {
  std::unique_ptr<H264Encoder> encoder;
  std::deque<Delayed> queue;
  std::mt19937_64 rng(MixSeed(options_.seed, 1));
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  const UdpEndpoint to{options_.client_ip, options_.video_port};
  GrayImage last;
  bool was_streaming = false;
  auto next = std::chrono::steady_clock::now();
  const auto period = std::chrono::microseconds(static_cast<long>(1e6 / options_.video.fps));
  while (!stop_) {
    // Serve delayed datagrams while waiting for the next frame time.
    while (std::chrono::steady_clock::now() < next && !stop_) {
      SendDue(*out_socket_, &queue, Now());
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
    next += period;
    if (std::chrono::steady_clock::now() > next + 4 * period)
      next = std::chrono::steady_clock::now();  // fell behind
    bool streaming = false, frozen = false, silent = false;
    double loss = 0, delay = 0;
    VehicleState state;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      streaming = stream_ && sdk_;
      frozen = faults_.frozen_frame;
      silent = faults_.video_silent;
      loss = faults_.video_loss;
      delay = faults_.delay_s;
      state = quad_.state();
      state.t = Now();  // the vehicle's own clock restarts at every takeoff; the camera's must not
    }
    if (!streaming) {
      was_streaming = false;
      continue;
    }
    if (!encoder) encoder = std::make_unique<H264Encoder>(options_.video);
    if (!was_streaming) encoder->ForceKeyframe();  // a new viewer gets SPS/PPS at once
    was_streaming = true;
    if (!frozen || last.empty()) {
      last = render_ ? render_(state) : GrayImage(options_.video.width, options_.video.height, 128);
      if (last.width != options_.video.width || last.height != options_.video.height)
        last = GrayImage(options_.video.width, options_.video.height,
                         0);  // wrong renderer size: black
    }
    const std::vector<std::uint8_t> au = encoder->Encode(last);
    {
      std::lock_guard<std::mutex> lock(mutex_);
      ++counters_.frames_sent;
    }
    if (silent) continue;
    const double now = Now();
    for (auto& d : PacketizeH264(au, static_cast<std::size_t>(options_.max_datagram))) {
      if (uni(rng) < loss) continue;
      if (delay <= 0)
        out_socket_->SendTo(to, d.data(), d.size());
      else
        queue.push_back({now + delay, to, std::move(d)});
    }
  }
}

}  // namespace cwp
