// Integration tests: the real link code, decoder, safety layer and flight runner
// against the emulator on loopback (ports picked by the OS), in real time.
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>
#include <random>
#include <thread>

#include "cwp/core/error.h"
#include "cwp/core/image_resize.h"
#include "cwp/core/test_paths.h"
#include "cwp/flightdata/flight_dataset.h"
#include "cwp/sim/scenario.h"
#include "cwp/tello/emulator.h"
#include "cwp/tello/flight.h"
#include "cwp/tello/flight_record.h"

namespace cwp {
namespace {

namespace fs = std::filesystem;
using namespace std::chrono_literals;

const Eigen::Vector3d kTarget(1.5, 0.0, 1.5);

// A camera looking at a random texture that shifts with the position, with
// per-frame sensor noise (a real camera never repeats a frame exactly).
RenderFn TestCamera(int w, int h) {
  auto texture = std::make_shared<GrayImage>(2 * w, 2 * h);
  std::mt19937_64 rng(5);
  for (auto& p : texture->pixels) p = static_cast<std::uint8_t>(60 + rng() % 140);
  auto frame = std::make_shared<std::uint64_t>(0);
  return [=](const VehicleState& s) {
    GrayImage im(w, h);
    const int u0 = std::clamp(static_cast<int>(w / 2 + s.p_WB.y() * 200), 0, w);
    const int v0 = std::clamp(static_cast<int>(h / 2 - (s.p_WB.z() - 1.5) * 200), 0, h);
    std::mt19937_64 noise(++*frame);
    for (int v = 0; v < h; ++v)
      for (int u = 0; u < w; ++u)
        im.at(u, v) = static_cast<std::uint8_t>(std::clamp<int>(
            texture->at(u0 + u, v0 + v) + static_cast<int>(noise() % 7) - 3, 0, 255));
    return im;
  };
}

struct Rig {
  std::unique_ptr<TelloEmulator> emu;
  std::unique_ptr<TelloLink> link;
  std::unique_ptr<MocapPoseSource> mocap;
  explicit Rig(TelloEmulatorOptions eo = {}, TelloLinkOptions lo = {}, bool with_mocap = true) {
    eo.ip = eo.client_ip = eo.mocap_ip = "127.0.0.1";
    eo.command_port = 0;
    if (eo.video.width == 960)
      eo.video.width = 480, eo.video.height = 360;  // lighter for fault tests
    emu = std::make_unique<TelloEmulator>(eo, TestCamera(eo.video.width, eo.video.height));
    lo.drone_ip = lo.local_ip = "127.0.0.1";
    lo.drone_command_port = emu->command_port();
    lo.state_port = lo.video_port = 0;
    lo.reply_timeout_s = std::min(lo.reply_timeout_s, 1.0);
    link = std::make_unique<TelloLink>(lo);
    int mocap_port = 0;
    if (with_mocap) {
      TelloLink* l = link.get();
      mocap = std::make_unique<MocapPoseSource>(
          "127.0.0.1", 0, SenderFilter{"127.0.0.1", emu->out_port()}, [l] { return l->Now(); });
      mocap_port = mocap->port();
    }
    emu->SetClientPorts(link->state_port(), link->video_port(), mocap_port);
    emu->Start();
  }
  ~Rig() {
    mocap.reset();  // its thread reads the link's clock
    link.reset();
    emu->Stop();
  }
  // The time at which the emulator first received `text` at or after t_emu.
  double FirstCommand(const std::string& text, double after_emu_s) const {
    for (const auto& c : emu->Commands())
      if (c.t_s >= after_emu_s && c.text == text) return c.t_s;
    return -1;
  }
  int MaxAbsRc() const {
    int m = 0;
    for (const auto& c : emu->Commands())
      if (c.parsed.kind == TelloCommand::Kind::kRc)
        for (int v : c.parsed.rc) m = std::max(m, std::abs(v));
    return m;
  }
};

FlightController Pbvs(std::atomic<bool>* broken = nullptr) {
  return [broken](const FlightObservation& o) -> std::optional<ControllerOutput> {
    if (!o.position_W || o.position_source != PositionSource::kMocap) return std::nullopt;
    ControllerOutput out;
    out.v_W = PbvsCommand(*o.position_W, kTarget, PbvsOptions{});
    out.converged = (*o.position_W - kTarget).norm() < 0.05;
    if (broken && *broken) out.v_W = Eigen::Vector3d(NAN, 0, 0);
    return out;
  };
}

FlightOptions TestFlight() {
  FlightOptions f;
  f.control_rate_hz = 30;
  f.converge_hold_s = 1.0;
  return f;
}

TEST(TelloFlight, FullFlightTakeoffServoLandRecordedAt960x720) {
  // The drone's 960x720 video at 30 fps (the Rig of the fault tests uses 480x360).
  TelloEmulatorOptions eo;
  eo.ip = eo.client_ip = eo.mocap_ip = "127.0.0.1";
  eo.command_port = 0;
  TelloEmulator emu(eo, TestCamera(960, 720));
  TelloLinkOptions lo;
  lo.drone_ip = lo.local_ip = "127.0.0.1";
  lo.drone_command_port = emu.command_port();
  lo.state_port = lo.video_port = 0;
  TelloLink link(lo);
  MocapPoseSource mocap("127.0.0.1", 0, SenderFilter{"127.0.0.1", emu.out_port()},
                        [&] { return link.Now(); });
  emu.SetClientPorts(link.state_port(), link.video_port(), mocap.port());
  emu.Start();

  const fs::path out =
      fs::path(cwp::testing_util::BinaryDir()) / "test_out" / "tello_full_flight.h5";
  fs::remove(out);
  FlightDatasetWriter writer(out);
  writer.SetMetadata(R"({"test":"full flight"})", 1, kTarget);
  FlightRecorder rec(
      &writer, [](const GrayImage& f) { return ResizeArea(f, 64, 48); }, false,
      RcMapping{}.heading_rad);
  std::atomic<int> aborts{0};
  TelloFlight flight(link, TestFlight(), &mocap, &aborts);
  flight.Connect();
  const auto f0 = link.frame();
  ASSERT_TRUE(f0);
  EXPECT_EQ(f0->image->width, 960);
  EXPECT_EQ(f0->image->height, 720);
  flight.Takeoff();
  EXPECT_EQ(emu.Snapshot().phase, EmulatorPhase::kFlying);
  rec.Begin("pbvs_real_0", *flight.last_position());
  const SegmentResult seg =
      flight.Servo("pbvs", Pbvs(), 25.0, [&](const FlightTick& t) { rec.Record(t); });
  rec.End();
  flight.Land();
  const FlightSummary s = flight.summary();
  writer.SetEvents(FlightSummaryJson(s).dump());
  writer.Finish();

  EXPECT_TRUE(seg.converged) << seg.end_reason;
  EXPECT_LT(seg.time_to_converge_s, 12.0);
  EXPECT_TRUE(s.landed);
  EXPECT_FALSE(s.emergency);
  const EmulatorSnapshot e = emu.Snapshot();
  EXPECT_EQ(e.phase, EmulatorPhase::kLanded);
  EXPECT_EQ(e.takeoffs, 1);
  EXPECT_EQ(e.landings, 1);
  EXPECT_LT((e.vehicle.p_WB.head<2>() - kTarget.head<2>()).norm(), 0.08);
  // The link kept up with the video: most frames sent were decoded, and no
  // command ever exceeded the speed limit's rc (0.5 m/s -> 50).
  EXPECT_GT(s.link.video_frames, 0.8 * e.frames_sent - 10);
  EXPECT_EQ(s.link.state_errors, 0);
  EXPECT_LE(s.max_abs_rc, 50);
  int max_rc = 0;
  for (const auto& c : emu.Commands())
    if (c.parsed.kind == TelloCommand::Kind::kRc)
      for (int v : c.parsed.rc) max_rc = std::max(max_rc, std::abs(v));
  EXPECT_LE(max_rc, 50);
  EXPECT_GT(max_rc, 20) << "the flight moved";

  // The recording reads back in the simulator's format.
  const FlightDataset d = ReadFlightDataset(out);
  ASSERT_EQ(d.trajectories.size(), 1u);
  const FlightTrajectory& tr = d.trajectories[0];
  EXPECT_GT(tr.size(), 100);
  ASSERT_EQ(tr.images.size(), static_cast<size_t>(tr.size()));
  EXPECT_EQ(tr.images[0].width, 64);
  EXPECT_EQ(d.extra_columns, RealFlightColumns());
  EXPECT_EQ(tr.extra.rows(), tr.size());
  EXPECT_LT((tr.p_WB.bottomRows<1>().transpose() - kTarget).norm(), 0.06);
  EXPECT_EQ(tr.extra(tr.size() - 1, 9), 1.0) << "position from motion capture";
  const auto events = nlohmann::json::parse(d.events_json);
  EXPECT_TRUE(events["landed"].get<bool>());
  EXPECT_EQ(events["segments"][0]["end_reason"], "converged");
}

// Flies PBVS towards r* and switches `fault` on 1.5 s into the servo segment;
// returns the segment and the injection time (emulator clock).
struct FaultRun {
  SegmentResult seg;
  FlightSummary summary;
  double inject_emu_s = 0;
};
FaultRun FlyWithFault(Rig& rig, const std::function<void()>& inject,
                      FlightOptions fo = TestFlight(), const std::atomic<int>* aborts = nullptr,
                      FlightController ctrl = Pbvs(), double limit_s = 12) {
  TelloFlight flight(*rig.link, fo, rig.mocap.get(), aborts);
  flight.Connect();
  flight.Takeoff();
  FaultRun r;
  std::thread injector([&] {
    std::this_thread::sleep_for(1500ms);
    r.inject_emu_s = rig.emu->Now();
    inject();
  });
  r.seg = flight.Servo("fault", ctrl, limit_s);
  injector.join();
  flight.Land();
  r.summary = flight.summary();
  return r;
}

void ExpectHoverThenLand(const Rig& rig, const FaultRun& r, double hover_within_s,
                         double land_within_s) {
  const double hover = rig.FirstCommand("rc 0 0 0 0", r.inject_emu_s);
  const double land = rig.FirstCommand("land", r.inject_emu_s);
  ASSERT_GT(hover, 0) << "no hover after the fault";
  ASSERT_GT(land, 0) << "no land after the fault";
  EXPECT_LE(hover - r.inject_emu_s, hover_within_s);
  EXPECT_LE(land - r.inject_emu_s, land_within_s);
  EXPECT_TRUE(r.seg.stopped) << r.seg.end_reason;
  EXPECT_TRUE(r.summary.landed);
  EXPECT_LE(rig.MaxAbsRc(), 50);
}

// Stated times (defaults): lost state or video -> hover after 0.5 s, land after
// 2.0 s; the bounds below add 0.5 s for the 10 Hz state, the 30 Hz ticks and a
// loaded test machine.
TEST(TelloFlight, SilentVideoHoversThenLands) {
  Rig rig;
  const FaultRun r = FlyWithFault(rig, [&] {
    TelloEmulatorFaults f;
    f.video_silent = true;
    rig.emu->SetFaults(f);
  });
  ExpectHoverThenLand(rig, r, 1.0, 2.5);
  EXPECT_NE(r.seg.end_reason.find("video"), std::string::npos) << r.seg.end_reason;
  EXPECT_EQ(rig.emu->Snapshot().phase, EmulatorPhase::kLanded);
}

TEST(TelloFlight, FrozenFrameCountsAsLostVideo) {
  Rig rig;
  const FaultRun r = FlyWithFault(rig, [&] {
    TelloEmulatorFaults f;
    f.frozen_frame = true;
    rig.emu->SetFaults(f);
  });
  ExpectHoverThenLand(rig, r, 1.0, 2.5);
  EXPECT_NE(r.seg.end_reason.find("video"), std::string::npos) << r.seg.end_reason;
}

TEST(TelloFlight, SilentStateHoversThenLands) {
  Rig rig;
  const FaultRun r = FlyWithFault(rig, [&] {
    TelloEmulatorFaults f;
    f.state_silent = true;
    rig.emu->SetFaults(f);
  });
  ExpectHoverThenLand(rig, r, 1.0, 2.5);
  EXPECT_NE(r.seg.end_reason.find("state"), std::string::npos) << r.seg.end_reason;
}

TEST(TelloFlight, LowBatteryLandsWithinHalfASecond) {
  Rig rig;
  const FaultRun r = FlyWithFault(rig, [&] {
    TelloEmulatorFaults f;
    f.battery_pct = 15;
    rig.emu->SetFaults(f);
  });
  const double land = rig.FirstCommand("land", r.inject_emu_s);
  ASSERT_GT(land, 0);
  EXPECT_LE(land - r.inject_emu_s, 0.5 + 0.3);
  EXPECT_NE(r.seg.end_reason.find("battery 15%"), std::string::npos) << r.seg.end_reason;
  EXPECT_TRUE(r.summary.landed);
}

TEST(TelloFlight, BadControllerOutputHoversThenLandsAfterMaxHover) {
  Rig rig;
  std::atomic<bool> broken{false};
  FlightOptions fo = TestFlight();
  fo.safety.max_hover_s = 1.0;
  const FaultRun r = FlyWithFault(
      rig, [&] { broken = true; }, fo, nullptr, Pbvs(&broken));
  ExpectHoverThenLand(rig, r, 0.3, 1.0 + 0.5);
  EXPECT_NE(r.seg.end_reason.find("bad output"), std::string::npos) << r.seg.end_reason;
}

TEST(TelloFlight, OperatorAbortLandsAndASecondAbortStopsTheMotors) {
  Rig rig;
  std::atomic<int> aborts{0};
  TelloFlight flight(*rig.link, TestFlight(), rig.mocap.get(), &aborts);
  flight.Connect();
  flight.Takeoff();
  std::thread op([&] {
    std::this_thread::sleep_for(1000ms);
    aborts = 1;  // Ctrl-C
  });
  const SegmentResult seg = flight.Servo("abort", Pbvs(), 10);
  op.join();
  EXPECT_EQ(seg.end_reason, "safety: land (operator abort)");
  std::thread op2([&] {
    std::this_thread::sleep_for(300ms);
    aborts = 2;  // Ctrl-C again while landing
  });
  const double t_land = rig.emu->Now();
  flight.Land();
  op2.join();
  const FlightSummary s = flight.summary();
  EXPECT_TRUE(s.emergency);
  EXPECT_FALSE(s.landed);
  std::this_thread::sleep_for(200ms);  // the emulator's command thread receives it
  const double em = rig.FirstCommand("emergency", t_land);
  ASSERT_GT(em, 0) << s.end_reason;
  EXPECT_LE(em - t_land, 0.3 + 0.2);
  EXPECT_EQ(rig.emu->Snapshot().emergencies, 1);
  EXPECT_EQ(rig.emu->Snapshot().phase, EmulatorPhase::kStopped);
}

TEST(TelloFlight, AbortDuringTakeoffLandsAndTakeoffStartsWhereItLanded) {
  Rig rig;
  std::atomic<int> aborts{0};
  {
    TelloFlight flight(*rig.link, TestFlight(), rig.mocap.get(), &aborts);
    flight.Connect();
    std::thread op([&] {
      std::this_thread::sleep_for(300ms);
      aborts = 1;
    });
    try {
      flight.Takeoff();
      ADD_FAILURE() << "takeoff ignored the abort";
    } catch (const Error& e) {
      EXPECT_EQ(std::string(e.what()), "aborted by the operator during takeoff; landed");
    }
    op.join();
    EXPECT_EQ(rig.emu->Snapshot().phase, EmulatorPhase::kLanded);
  }
  // A full flight after it: servo sideways, land, take off again from there.
  aborts = 0;
  TelloFlight flight(*rig.link, TestFlight(), rig.mocap.get(), &aborts);
  flight.Connect();
  flight.Takeoff();
  EXPECT_TRUE(flight.Servo("pbvs", Pbvs(), 15).converged);
  flight.Land();
  const Eigen::Vector3d landed = rig.emu->Snapshot().vehicle.p_WB;
  EXPECT_LT((landed.head<2>() - kTarget.head<2>()).norm(), 0.08);
  TelloFlight again(*rig.link, TestFlight(), rig.mocap.get(), &aborts);
  again.Connect();
  again.Takeoff();
  const Eigen::Vector3d up = rig.emu->Snapshot().vehicle.p_WB;
  EXPECT_LT((up.head<2>() - landed.head<2>()).norm(), 0.05) << "took off where it stood";
  again.Land();
}

TEST(TelloFlight, LossAndDelayAreToleratedWithoutStopping) {
  Rig rig;
  const FaultRun r = FlyWithFault(
      rig,
      [&] {
        TelloEmulatorFaults f;
        f.state_loss = 0.1;
        f.video_loss = 0.01;
        f.delay_s = 0.15;
        rig.emu->SetFaults(f);
      },
      TestFlight(), nullptr, Pbvs(), 15);
  EXPECT_TRUE(r.seg.converged) << r.seg.end_reason;
  EXPECT_FALSE(r.seg.stopped);
  EXPECT_TRUE(r.summary.landed);
  EXPECT_LE(rig.MaxAbsRc(), 50);
}

// The link alone (a flight's watchdog sends rc all the time, which keeps the
// drone up by itself): the keepalive stops the auto-land, its absence lands.
TEST(TelloFlight, KeepaliveStopsTheAutoLandAndItsAbsenceLands) {
  TelloEmulatorOptions eo;
  eo.auto_land_s = 2.0;
  TelloLinkOptions lo;
  lo.keepalive_s = 0.5;
  {
    Rig rig(eo, lo, false);
    ASSERT_TRUE(rig.link->Send("command").ok);
    ASSERT_TRUE(rig.link->Send("takeoff").ok);
    std::this_thread::sleep_for(3500ms);  // nothing sent but the keepalive
    EXPECT_EQ(rig.emu->Snapshot().phase, EmulatorPhase::kFlying);
    EXPECT_GT(rig.link->stats().keepalives, 3);
    EXPECT_TRUE(rig.link->Send("land").ok);
  }
  lo.keepalive_s = 10;
  Rig rig(eo, lo, false);
  ASSERT_TRUE(rig.link->Send("command").ok);
  ASSERT_TRUE(rig.link->Send("takeoff").ok);
  std::this_thread::sleep_for(4000ms);
  const EmulatorSnapshot s = rig.emu->Snapshot();
  EXPECT_EQ(s.phase, EmulatorPhase::kLanded);
  EXPECT_EQ(s.last_landing_reason, "auto-land: no command for 2 s");
}

TEST(TelloFlight, SilentDroneFailsToConnectWithAClearError) {
  TelloEmulatorOptions eo;
  eo.faults.ignore_commands = true;
  TelloLinkOptions lo;
  lo.reply_timeout_s = 0.3;
  Rig rig(eo, lo, false);
  TelloFlight flight(*rig.link, TestFlight(), nullptr, nullptr);
  try {
    flight.Connect();
    FAIL() << "connected to a silent drone";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("did not accept 'command' (timeout after 0.3 s)"),
              std::string::npos)
        << e.what();
  }
  EXPECT_EQ(rig.link->stats().reply_timeouts, 3);
  EXPECT_EQ(rig.emu->Snapshot().takeoffs, 0);
}

TEST(TelloFlight, CommandRepliesAndErrorsThroughTheLink) {
  Rig rig({}, {}, false);
  CommandResult r = rig.link->Send("takeoff");
  EXPECT_FALSE(r.ok);
  EXPECT_EQ(r.kind, TelloReply::kError);  // not in SDK mode yet
  EXPECT_TRUE(rig.link->Send("command").ok);
  r = rig.link->Send("battery?");
  EXPECT_TRUE(r.ok);
  EXPECT_EQ(r.reply, "87");
  r = rig.link->Send("flip x");
  EXPECT_FALSE(r.ok);
  EXPECT_NE(r.error.find("unknown command"), std::string::npos) << r.error;
  EXPECT_EQ(rig.link->Send("land").error, "error not flying");
}

// Fuzz the link's reply handling: a fake drone answers every command with
// random bytes; the link must never crash and must classify or time out.
TEST(TelloLinkFuzz, RandomRepliesNeverCrashTheLink) {
  UdpSocket fake("127.0.0.1", 0);
  TelloLinkOptions lo;
  lo.drone_ip = lo.local_ip = "127.0.0.1";
  lo.drone_command_port = fake.local_port();
  lo.state_port = lo.video_port = 0;
  lo.reply_timeout_s = 0.05;
  lo.late_reply_s = 0;  // a lost reply is not owed (else every Send after a timeout waits for it)
  lo.duplicate_window_s = 0.005;
  TelloLink link(lo);
  UdpSocket noise("127.0.0.1", 0);
  std::atomic<bool> stop{false};
  std::thread drone([&] {
    std::mt19937_64 rng(99);
    std::vector<std::uint8_t> buf;
    UdpEndpoint from;
    while (!stop) {
      if (!fake.Receive(&buf, 0.02, &from)) continue;
      const int replies = static_cast<int>(rng() % 3);
      for (int k = 0; k < replies; ++k) {
        std::vector<std::uint8_t> r(rng() % 80);
        for (auto& b : r)
          b = static_cast<std::uint8_t>(rng() % 4 == 0 ? rng() : "ok error 87\r\n"[rng() % 13]);
        fake.SendTo(from, r.data(), r.size());
      }
      // Garbage to the state and video ports too.
      std::vector<std::uint8_t> g(rng() % 1500);
      for (auto& b : g) b = static_cast<std::uint8_t>(rng());
      noise.SendTo({"127.0.0.1", link.state_port()}, g.data(), g.size());
      noise.SendTo({"127.0.0.1", link.video_port()}, g.data(), g.size());
    }
  });
  int ok = 0, err = 0, timeouts = 0;
  for (int i = 0; i < 200; ++i) {
    const CommandResult r = link.Send(i % 2 ? "command" : "battery?");
    if (r.ok)
      ++ok;
    else if (r.error.rfind("timeout", 0) == 0)
      ++timeouts;
    else
      ++err;
  }
  stop = true;
  drone.join();
  EXPECT_EQ(ok + err + timeouts, 200);
  EXPECT_GT(timeouts, 0);
  const TelloLinkStats s = link.stats();
  EXPECT_GT(s.state_packets, 50);
  EXPECT_EQ(s.state_errors, s.state_packets) << "random bytes are never a valid state";
}

// ------------------------------------------------------------------ the link

// The answer the emulator gives `text` from a client that follows the SDK
// document (one UDP socket for commands and replies); "" when none arrives
// within wait_s.
std::string Ask(const UdpSocket& client, int port, const std::string& text, double wait_s = 0.5) {
  client.SendTo({"127.0.0.1", port}, text);
  std::vector<std::uint8_t> buf;
  if (!client.Receive(&buf, wait_s)) return "";
  return std::string(buf.begin(), buf.end());
}

bool IsInteger(const std::string& s, int lo, int hi) {
  if (s.empty() || s.size() > 6) return false;
  for (char c : s)
    if (c < '0' || c > '9') return false;
  const int v = std::stoi(s);
  return v >= lo && v <= hi;
}

TEST(TelloEmulator, RepliesLikeTheSdkDocument) {
  TelloEmulatorOptions eo;
  eo.ip = eo.client_ip = "127.0.0.1";
  eo.command_port = 0;
  eo.state_port = eo.video_port = 9;  // discard: this client reads only replies
  TelloEmulator emu(eo, {});
  emu.Start();
  const UdpSocket client("127.0.0.1", 0);
  const int port = emu.command_port();
  EXPECT_EQ(Ask(client, port, "command"), "ok");
  // rc is never answered, well formed or not (a reply would be read by a
  // client as the answer to its next query).
  for (const char* rc : {"rc 0 0 0 0", "rc 10 -10 0 0", "rc 1 2", "rc 500 0 0 0", "rc"})
    EXPECT_EQ(Ask(client, port, rc, 0.3), "") << rc;
  EXPECT_TRUE(IsInteger(Ask(client, port, "battery?"), 0, 100));
  EXPECT_EQ(Ask(client, port, "speed?"), "100.0");
  EXPECT_EQ(Ask(client, port, "speed 50"), "ok");
  EXPECT_EQ(Ask(client, port, "speed?"), "50.0");
  EXPECT_EQ(Ask(client, port, "time?"), "0s");
  EXPECT_TRUE(IsInteger(Ask(client, port, "wifi?"), 0, 100));
  EXPECT_EQ(Ask(client, port, "sdk?"), "20");
  EXPECT_FALSE(Ask(client, port, "sn?").empty());
  EXPECT_EQ(Ask(client, port, "stop"), "ok");
  EXPECT_EQ(Ask(client, port, "speed 5").rfind("error", 0), 0u);
  EXPECT_EQ(Ask(client, port, "bogus").rfind("error", 0), 0u);
  EXPECT_EQ(Ask(client, port, "land"), "error not flying");
  // Nothing left over: every reply above answered its own command.
  std::vector<std::uint8_t> buf;
  EXPECT_FALSE(client.Receive(&buf, 0.2));
}

TEST(TelloLink, ALateReplyIsNotTakenForTheNextCommand) {
  Rig rig({}, {}, false);
  ASSERT_TRUE(rig.link->Send("command").ok);
  TelloEmulatorFaults f;
  f.reply_delay_s = 1.3;  // > the 1.0 s reply timeout, < timeout + late_reply_s
  rig.emu->SetFaults(f);
  const CommandResult late = rig.link->Send("battery?");
  EXPECT_EQ(late.error, "timeout after 1.0 s");
  rig.emu->SetFaults({});
  // The battery value arrives 0.3 s into the next command's wait: it must not
  // answer sdk?, and sdk?'s own answer must.
  const CommandResult sdk = rig.link->Send("sdk?");
  EXPECT_TRUE(sdk.ok) << sdk.error;
  EXPECT_EQ(sdk.reply, "20");
  const CommandResult speed = rig.link->Send("speed?");
  EXPECT_EQ(speed.reply, "100.0");
  EXPECT_EQ(rig.link->stats().late_replies, 1);
}

TEST(TelloLink, DuplicatedRepliesAreDiscarded) {
  Rig rig({}, {}, false);
  TelloEmulatorFaults f;
  f.duplicate_replies = true;  // every reply twice, 10 ms apart
  rig.emu->SetFaults(f);
  EXPECT_EQ(rig.link->Send("command").reply, "ok");
  EXPECT_EQ(rig.link->Send("sdk?").reply, "20");
  EXPECT_EQ(rig.link->Send("speed 40").reply, "ok");
  EXPECT_EQ(rig.link->Send("speed?").reply, "40.0");
  EXPECT_EQ(rig.link->Send("time?").reply, "0s");
  std::this_thread::sleep_for(100ms);
  const TelloLinkStats s = rig.link->stats();
  EXPECT_EQ(s.replies_ok, 5);
  EXPECT_EQ(s.stray_replies, 5) << "each duplicate is discarded, never an answer";
}

// A host on the same network (127.0.0.2 here) sends a low battery state, junk
// video, "ok" replies and motion-capture poses far outside the geofence, all
// through the flight: each is dropped and counted, and the flight converges.
TEST(TelloLink, SpoofedStateVideoRepliesAndPosesFromAnotherHostAreDropped) {
  Rig rig;
  TelloFlight flight(*rig.link, TestFlight(), rig.mocap.get(), nullptr);
  flight.Connect();
  flight.Takeoff();
  const UdpSocket spoofer("127.0.0.2", 0);
  std::atomic<bool> stop{false};
  std::thread spoof([&] {
    TelloState low;
    low.battery_pct = 5;
    const std::string state = FormatTelloState(low);
    const std::string pose =
        FormatPosePacket(1e6, Eigen::Vector3d(9, 9, 9), Eigen::Quaterniond::Identity());
    std::vector<std::uint8_t> junk(1460, 0x17);
    while (!stop) {
      spoofer.SendTo({"127.0.0.1", rig.link->state_port()}, state);
      spoofer.SendTo({"127.0.0.1", rig.link->video_port()}, junk.data(), junk.size());
      spoofer.SendTo({"127.0.0.1", rig.link->command_port()}, "ok");
      spoofer.SendTo({"127.0.0.1", rig.mocap->port()}, pose);
      std::this_thread::sleep_for(20ms);
    }
  });
  const SegmentResult seg = flight.Servo("spoofed", Pbvs(), 15);
  flight.Land();
  stop = true;
  spoof.join();
  const FlightSummary s = flight.summary();
  EXPECT_TRUE(seg.converged) << seg.end_reason;
  EXPECT_TRUE(s.landed);
  for (const SafetyEvent& e : s.events)
    EXPECT_EQ(e.reason.find("battery"), std::string::npos) << e.reason;
  const std::string who = "127.0.0.2:" + std::to_string(spoofer.local_port());
  for (const DroppedDatagrams* d :
       {&s.link.state_dropped, &s.link.video_dropped, &s.link.replies_dropped, &s.mocap_dropped}) {
    EXPECT_GT(d->count, 100);
    ASSERT_EQ(d->senders.size(), 1u);
    EXPECT_EQ(d->senders[0], who);
  }
  EXPECT_EQ(s.link.state_errors, 0);
  EXPECT_EQ(s.link.state_sender, "127.0.0.1:" + std::to_string(rig.emu->out_port()));
}

TEST(TelloLink, PinnedSourcePortsDropTheSameHostsOtherPrograms) {
  TelloEmulatorOptions eo;
  TelloLinkOptions lo;
  lo.state_source_port = 1;  // not the emulator's: every state is dropped
  lo.video = false;
  Rig rig(eo, lo, false);
  ASSERT_TRUE(rig.link->Send("command").ok);
  std::this_thread::sleep_for(500ms);
  const TelloLinkStats s = rig.link->stats();
  EXPECT_EQ(s.state_packets, 0);
  EXPECT_GT(s.state_dropped.count, 2);
  EXPECT_FALSE(rig.link->state());
}

// ------------------------------------------------------ the watchdog's faults

// The controller stops returning (a stuck policy): the watchdog, on its own
// thread, hovers once the output is older than stale_output_s and lands after
// max_hover_s, while the controller is still stuck.
TEST(TelloFlight, StuckControllerHoversWithinTheWatchdogBoundThenLands) {
  Rig rig;
  std::atomic<bool> stuck{false};
  const FlightController base = Pbvs();
  const FlightController ctrl = [&](const FlightObservation& o) {
    if (stuck) std::this_thread::sleep_for(4000ms);
    return base(o);
  };
  FlightOptions fo = TestFlight();
  fo.safety.max_hover_s = 1.0;
  const FaultRun r = FlyWithFault(
      rig, [&] { stuck = true; }, fo, nullptr, ctrl);
  const double hover = rig.FirstCommand("rc 0 0 0 0", r.inject_emu_s) - r.inject_emu_s;
  const double land = rig.FirstCommand("land", r.inject_emu_s) - r.inject_emu_s;
  std::printf("stuck controller: hover %.3f s, land %.3f s after the stall\n", hover, land);
  RecordProperty("hover_after_stall_s", std::to_string(hover));
  RecordProperty("land_after_stall_s", std::to_string(land));
  // stale_output_s 0.3 + one frame (33 ms) + one watchdog tick (33 ms) + slack.
  EXPECT_GT(hover, 0.2);
  EXPECT_LE(hover, 0.3 + 0.2);
  // + max_hover_s 1.0.
  EXPECT_LE(land, 0.3 + 1.0 + 0.3);
  EXPECT_LT(land, 4.0) << "landed while the controller was still stuck";
  EXPECT_TRUE(r.summary.landed);
  EXPECT_NE(r.seg.end_reason.find("watchdog"), std::string::npos) << r.seg.end_reason;
}

TEST(TelloFlight, EmergencyIsRepeatedUntilTheDroneConfirms) {
  Rig rig;
  std::atomic<int> aborts{0};
  TelloFlight flight(*rig.link, TestFlight(), rig.mocap.get(), &aborts);
  flight.Connect();
  flight.Takeoff();
  TelloEmulatorFaults f;
  f.drop_emergencies = 2;  // the first two are lost on the way
  rig.emu->SetFaults(f);
  std::thread op([&] {
    std::this_thread::sleep_for(500ms);
    aborts = 2;
  });
  const double t0 = rig.emu->Now();
  const SegmentResult seg = flight.Servo("emergency", Pbvs(), 10);
  op.join();
  flight.Land();
  const FlightSummary s = flight.summary();
  EXPECT_TRUE(s.emergency);
  EXPECT_EQ(s.emergency_sent, 3);
  EXPECT_EQ(s.end_reason, "emergency: second operator abort");
  int received = 0;
  for (const auto& c : rig.emu->Commands()) received += c.t_s >= t0 && c.text == "emergency";
  EXPECT_EQ(received, 3);
  EXPECT_EQ(rig.emu->Snapshot().phase, EmulatorPhase::kStopped);
  EXPECT_TRUE(seg.stopped);
}

TEST(TelloFlight, LostMotionCaptureHoversThenLands) {
  Rig rig;
  const FaultRun r = FlyWithFault(rig, [&] {
    TelloEmulatorFaults f;
    f.mocap_silent = true;
    rig.emu->SetFaults(f);
  });
  // Pose older than pose_timeout_s 0.3: PBVS has no position, its output ages
  // (stale_output_s 0.3): hover; pose lost for lost_land_s 2.0: land.
  ExpectHoverThenLand(rig, r, 1.0, 2.5);
  EXPECT_NE(r.seg.end_reason.find("pose lost"), std::string::npos) << r.seg.end_reason;
}

TEST(TelloFlight, FrozenMotionCaptureCountsAsLost) {
  Rig rig;
  const FaultRun r = FlyWithFault(rig, [&] {
    TelloEmulatorFaults f;
    f.mocap_frozen = true;  // the same packet again and again
    rig.emu->SetFaults(f);
  });
  ExpectHoverThenLand(rig, r, 1.0, 2.5);
  EXPECT_NE(r.seg.end_reason.find("pose lost"), std::string::npos) << r.seg.end_reason;
  EXPECT_GT(r.summary.mocap_stale, 50);
}

}  // namespace
}  // namespace cwp
