#include "cwp/flight/tello_commands.h"

#include <atomic>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <limits>
#include <nlohmann/json.hpp>
#include <set>
#include <thread>

#include "cwp/core/dataset.h"
#include "cwp/core/error.h"
#include "cwp/core/file_util.h"
#include "cwp/core/image_resize.h"
#include "cwp/dlearning/d_learning.h"
#include "cwp/flight/flight_figure.h"
#include "cwp/flight/tello_settings.h"
#include "cwp/flightdata/collect.h"
#include "cwp/flightdata/flight_dataset.h"
#include "cwp/flightdata/flight_journal.h"
#include "cwp/pipeline/camera_setup.h"
#include "cwp/pipeline/commands.h"
#include "cwp/pipeline/latent.h"
#include "cwp/render/camera_stream.h"
#include "cwp/render/image_io.h"
#include "cwp/render/scene_renderer.h"
#include "cwp/sim/scenario.h"
#include "cwp/tello/emulator.h"
#include "cwp/tello/flight.h"
#include "cwp/tello/flight_record.h"
#include "cwp/vision/encoder.h"

namespace cwp {
namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// ------------------------------------------------------------ operator aborts
// SIGINT / SIGTERM count aborts; the flight lands on the first and stops the
// motors on the second. A lock-free atomic is safe to touch in a handler.
std::atomic<int> g_aborts{0};
extern "C" void OnAbortSignal(int) { g_aborts.fetch_add(1); }

class AbortSignals {
 public:
  AbortSignals() {
    g_aborts = 0;
    struct sigaction sa {};
    sa.sa_handler = OnAbortSignal;
    sigemptyset(&sa.sa_mask);
    sa.sa_flags = 0;  // no SA_RESTART: blocking calls wake up
    sigaction(SIGINT, &sa, &old_int_);
    sigaction(SIGTERM, &sa, &old_term_);
  }
  ~AbortSignals() {
    sigaction(SIGINT, &old_int_, nullptr);
    sigaction(SIGTERM, &old_term_, nullptr);
  }

 private:
  struct sigaction old_int_ {
  }, old_term_{};
};

// The learned image controller of `cwp fly` and `cwp replay` (pipeline/latent.h):
// u = c(psi(I) - s*) with s* the code of the target image.
LatentImageController LoadLatentController(const fs::path& policy_dir, const fs::path& encoder_dir,
                                           const fs::path& target_file) {
  // Loaded in this order, so that the first missing input is the one reported.
  Policy policy = Policy::Load(policy_dir);
  ImageEncoder encoder = ImageEncoder::Load(encoder_dir);
  const GrayImage target = ReadGrayImage(target_file);
  return LatentImageController::WithTarget(
      std::move(encoder), std::move(policy), target,
      "--policy " + policy_dir.string() + " with --encoder " + encoder_dir.string());
}

std::string V3(const Eigen::Vector3d& v) {
  char b[96];
  std::snprintf(b, sizeof b, "(%+.2f, %+.2f, %+.2f)", v.x(), v.y(), v.z());
  return b;
}

// Prints safety events as they happen and a status line every second.
class FlightLog {
 public:
  FlightLog(bool quiet, const TelloFlight* flight) : quiet_(quiet), flight_(flight) {}
  void Tick(const FlightTick& k, const std::string& extra) {
    if (quiet_) return;
    const std::vector<SafetyEvent> ev = flight_->events();
    for (; printed_ < ev.size(); ++printed_)
      std::fprintf(stderr, "[safety] t %6.2f s  %-9s %s\n", ev[printed_].t_s,
                   SafetyActionName(ev[printed_].action), ev[printed_].reason.c_str());
    if (k.obs.t_s - last_status_ < 1.0) return;
    last_status_ = k.obs.t_s;
    // Datagrams from senders that are not the drone (or the mocap bridge): each
    // new sender once.
    const FlightSummary s = flight_->summary();
    const std::pair<const char*, const DroppedDatagrams*> streams[] = {
        {"state", &s.link.state_dropped},
        {"video", &s.link.video_dropped},
        {"replies", &s.link.replies_dropped},
        {"mocap", &s.mocap_dropped}};
    for (const auto& [name, d] : streams)
      for (const std::string& who : d->senders)
        if (warned_.insert(std::string(name) + " " + who).second)
          std::fprintf(
              stderr, "[link] warning: dropping %s datagrams from %s (not the configured sender)\n",
              name, who.c_str());
    const double bat = k.obs.state ? k.obs.state->state.battery_pct : kNaN;
    std::fprintf(stderr, "[%s] t %6.2f s  %s  sent %s m/s  battery %.0f%%  position %s (%s)\n",
                 k.segment.c_str(), k.obs.t_s, extra.c_str(), V3(k.decision.v_W).c_str(), bat,
                 k.obs.position_W ? V3(*k.obs.position_W).c_str() : "unknown",
                 PositionSourceName(k.obs.position_source));
  }

 private:
  bool quiet_;
  const TelloFlight* flight_;
  size_t printed_ = 0;
  double last_status_ = -1e300;
  std::set<std::string> warned_;
};

// FLIGHT.png beside FLIGHT.h5 (a failure to draw is reported, not fatal: the
// recording is what matters).
void WriteFigureOf(const fs::path& h5, const std::string& title, bool quiet) {
  fs::path png = h5;
  png.replace_extension(".png");
  try {
    WriteFlightFigure(png, ReadFlightDataset(h5, FrameImages::kNone), title);
    if (!quiet) std::fprintf(stderr, "[flight] figure -> %s\n", png.string().c_str());
  } catch (const Error& e) {
    std::fprintf(stderr, "[flight] warning: no figure: %s\n", e.what());
  }
}

void PrintSummary(const FlightSummary& s, const fs::path& out, bool quiet) {
  if (quiet) return;
  std::fprintf(
      stderr,
      "[flight] %s; %s; %.1f s; %zu segments; %zu safety events; max |rc| %d; video %ld frames "
      "(%ld decode errors), state %ld packets (%ld rejected), %ld reply timeouts, dropped from "
      "other "
      "senders: state %ld, video %ld, replies %ld, mocap %ld -> %s\n",
      s.end_reason.c_str(),
      s.emergency ? "EMERGENCY STOP" : (s.landed ? "landed" : "NOT confirmed landed"), s.duration_s,
      s.segments.size(), s.events.size(), s.max_abs_rc, s.link.video_frames, s.link.video_errors,
      s.link.state_packets, s.link.state_errors, s.link.reply_timeouts, s.link.state_dropped.count,
      s.link.video_dropped.count, s.link.replies_dropped.count, s.mocap_dropped.count,
      out.string().c_str());
}

// A journal left beside `out` is the only copy of a crashed flight's record:
// never truncated by the next flight.
void RefuseCrashedJournal(const fs::path& out) {
  const fs::path journal = FlightJournalPath(out);
  CWP_THROW_IF(fs::exists(journal), journal.string(),
               ": the journal of an interrupted recording; run `cwp recover-flight ", out.string(),
               "` first (or remove it)");
}

// Runs `fly` with the flight; lands on any exception after takeoff, keeps the
// recording, rethrows.
template <typename Fn>
void FlyGuarded(TelloFlight& flight, FlightDatasetWriter& writer, FlightRecorder& rec, Fn fly) {
  try {
    fly();
  } catch (...) {
    flight.Land();  // before anything else: nothing may delay the landing
    rec.End();
    if (writer.num_frames() > 0) {
      json events = FlightSummaryJson(flight.summary());
      events["error"] = "the flight was ended by an error";
      writer.SetEvents(events.dump());
      writer.Finish();
    }
    throw;
  }
}

// The out-of-distribution score's scale: R_j = max |x_j| of the latent training
// data in `latent_csv` (the score max_j |e_j| / R_j is 1 at the edge of the
// data); NaN (no check) without it.
Eigen::VectorXd LatentRange(const fs::path& latent_csv, int n) {
  Eigen::VectorXd range = Eigen::VectorXd::Constant(n, kNaN);
  if (latent_csv.empty()) return range;
  const Dataset d = ReadCsv(latent_csv);
  CWP_THROW_IF(d.n != n, "--latent ", latent_csv.string(), " has ", d.n,
               "-dimensional states, the encoder ", n);
  range.setZero();
  for (const auto& tr : d.trajectories)
    range = range.cwiseMax(tr.x.cwiseAbs().colwise().maxCoeff().transpose());
  CWP_THROW_IF(!(range.minCoeff() > 0), "--latent ", latent_csv.string(),
               ": a latent coordinate is always 0");
  return range;
}

// Image-only convergence: |e| within the latent image of a ball of `radius_m`
// around r* (phi, the encoder's position branch): the median of the six axis
// points' distances.
double LatentConvergeRadius(const ImageEncoder& encoder, const Eigen::Vector3d& r_star,
                            double radius_m) {
  const Eigen::VectorXd phi0 = encoder.EmbedPosition(r_star);
  std::vector<double> d;
  for (int k = 0; k < 3; ++k)
    for (double sgn : {-1.0, 1.0}) {
      Eigen::Vector3d p = r_star;
      p[k] += sgn * radius_m;
      d.push_back((encoder.EmbedPosition(p) - phi0).norm());
    }
  std::sort(d.begin(), d.end());
  return 0.5 * (d[2] + d[3]);
}

// Motion capture when the config asks for it (poses timestamped on the link's clock).
std::unique_ptr<MocapPoseSource> MakeMocap(const TelloSettings& t, const TelloLink& link) {
  if (t.pose_source != "mocap") return nullptr;
  return std::make_unique<MocapPoseSource>(t.mocap_ip, t.mocap_port, t.mocap_sender,
                                           [&link] { return link.Now(); });
}

// After a flight: the events into the record, which is finished when it holds
// frames, the summary printed and the flight figure written. Returns whether
// anything was recorded.
bool FinishRecord(FlightDatasetWriter& writer, const FlightSummary& s, const fs::path& record,
                  const std::string& title, bool quiet) {
  writer.SetEvents(FlightSummaryJson(s).dump());
  const bool recorded = writer.num_frames() > 0;
  if (recorded) writer.Finish();
  PrintSummary(s, recorded ? record : fs::path("(nothing recorded)"), quiet);
  if (recorded) WriteFigureOf(record, title + s.end_reason, quiet);
  return recorded;
}

}  // namespace

// ================================================================== fly

namespace {

// Everything `cwp fly` reads and checks before the drone is contacted.
struct FlyPlan {
  TelloSettings t;
  Eigen::Vector3d r_star;
  LatentImageController latent;
  Eigen::VectorXd range;  ///< LatentRange
  double latent_radius;   ///< LatentConvergeRadius
};

FlyPlan ReadFlyPlan(const FlyCommand& c) {
  CWP_THROW_IF(c.policy.empty(), "--policy DIR is required (from `cwp learn` or `cwp run`)");
  CWP_THROW_IF(c.encoder.empty(),
               "--encoder DIR is required (from `cwp train-encoder` or `cwp run`)");
  CWP_THROW_IF(c.target.empty(), "--target IMAGE is required (the camera's view at the goal)");
  CheckOutputDirectory(c.out);
  RefuseCrashedJournal(c.out / "flight.h5");
  const json config = LoadConfigOrEmpty(c.config);
  CheckKeys(config, {"tello", "collect"}, "", c.config);
  TelloSettings t = ParseTelloSettings(config, c.config, c.drone_ip);
  if (c.time_limit_s) {
    CWP_THROW_IF(!(*c.time_limit_s > 0), "--time-limit must be > 0, got ", *c.time_limit_s);
    t.time_limit_s = *c.time_limit_s;
  }
  const Eigen::Vector3d r_star = TargetPosition(CollectOptionsOf(config, c.config).scenario);
  LatentImageController latent = LoadLatentController(c.policy, c.encoder, c.target);
  Eigen::VectorXd range = LatentRange(c.latent, latent.encoder().options().latent_dim);
  const double radius = LatentConvergeRadius(latent.encoder(), r_star, t.converge_radius_m);
  return {t, r_star, std::move(latent), std::move(range), radius};
}

json FlyMetadata(const FlyCommand& c, const FlyPlan& p) {
  return {{"format", "cwp-flightdata"},
          {"source", "tello"},
          {"command", "fly"},
          {"policy", c.policy.string()},
          {"encoder", c.encoder.string()},
          {"target", c.target.string()},
          {"latent", c.latent.string()},
          {"latent_radius", p.latent_radius},
          {"tello", p.t.ToJson()},
          {"render",
           {{"camera_preset", "tello"},
            {"width", p.latent.width()},
            {"height", p.latent.height()},
            {"store_full_resolution", c.store_full}}}};
}

// u = c(psi(I) - s*) on every frame, with the out-of-distribution score;
// converged by motion capture when it gives the position, else in the latent
// space. `*last_e` is |e| of the latest frame.
FlightController LatentFlightController(const FlyPlan& p, double* last_e) {
  return [&p, last_e](const FlightObservation& o) -> std::optional<ControllerOutput> {
    if (!o.frame) return std::nullopt;
    ControllerOutput out;
    out.image = p.latent.Learning(*o.frame);
    const auto [e, u] = p.latent.Act(out.image);
    out.v_W = u;
    out.ood_score = (e.cwiseAbs().array() / p.range.array()).maxCoeff();
    *last_e = e.norm();
    out.metric = *last_e;
    out.converged = o.position_source == PositionSource::kMocap
                        ? (*o.position_W - p.r_star).norm() < p.t.converge_radius_m
                        : e.norm() < p.latent_radius;
    return out;
  };
}

}  // namespace

int RunFlyCommand(const FlyCommand& c) {
  const FlyPlan p = ReadFlyPlan(c);
  const TelloSettings& t = p.t;
  const fs::path record_file = c.out / "flight.h5";
  if (!c.quiet)
    std::fprintf(stderr,
                 "[fly] policy %s, encoder %s (%dx%d -> %d), target %s; converge at |e| < %.3g "
                 "(%.0f cm at r*)%s; out-of-distribution check %s; drone %s:%d\n",
                 c.policy.string().c_str(), c.encoder.string().c_str(), p.latent.width(),
                 p.latent.height(), p.latent.encoder().options().latent_dim,
                 c.target.string().c_str(), p.latent_radius, 100 * t.converge_radius_m,
                 t.pose_source == "mocap" ? " or by motion capture" : "",
                 c.latent.empty() ? "OFF (no --latent)" : "on", t.link.drone_ip.c_str(),
                 t.link.drone_command_port);
  AbortSignals signals;
  TelloLink link(t.link);
  const std::unique_ptr<MocapPoseSource> mocap = MakeMocap(t, link);
  // Journaled: a crash of this process keeps every frame (RecoverFlightJournal).
  FlightDatasetWriter writer(record_file, /*journal=*/true);
  writer.SetMetadata(FlyMetadata(c, p).dump(), 0, p.r_star);
  // The recorder stores the image the controller looked at (ControllerOutput::image),
  // resizing only frames the controller did not see.
  FlightRecorder rec(
      &writer, [&p](const GrayImage& f) { return p.latent.Learning(f); }, c.store_full,
      t.flight.rc.heading_rad);
  TelloFlight flight(link, t.flight, mocap.get(), &g_aborts);
  FlightLog log(c.quiet, &flight);
  double last_e = kNaN;
  const FlightController controller = LatentFlightController(p, &last_e);
  flight.Connect();  // throws before anything flies
  if (!c.quiet)
    std::fprintf(stderr, "[fly] connected; taking off (Ctrl-C: land; twice: stop the motors)\n");
  SegmentResult seg;
  FlyGuarded(flight, writer, rec, [&] {
    flight.Takeoff();
    rec.Begin("fly_0", flight.last_position().value_or(Eigen::Vector3d::Zero()));
    seg = flight.Servo("fly", controller, t.time_limit_s, [&](const FlightTick& k) {
      rec.Record(k);
      char b[64];
      std::snprintf(b, sizeof b, "|e| %.3f", last_e);
      log.Tick(k, b);
    });
    flight.Land();  // first: closing the recording waits
    rec.End();
  });
  const FlightSummary s = flight.summary();
  FinishRecord(writer, s, record_file, "cwp fly: " + seg.end_reason + ", ", c.quiet);
  if (!c.quiet)
    std::fprintf(stderr, "[fly] %s after %.1f s%s\n", seg.converged ? "converged" : "NOT converged",
                 seg.duration_s, seg.converged ? "" : (" (" + seg.end_reason + ")").c_str());
  return s.emergency || !s.landed ? 3 : 0;
}

// ================================================================== collect-real

namespace {

// A PBVS controller to `goal` on the measured positions (never the estimate),
// converged within `radius` [m].
FlightController PbvsTo(const Eigen::Vector3d& goal, double radius, const PbvsOptions& pbvs) {
  return [goal, radius, pbvs](const FlightObservation& ob) -> std::optional<ControllerOutput> {
    if (!ob.position_W || ob.position_source == PositionSource::kEstimate) return std::nullopt;
    ControllerOutput out;
    out.v_W = PbvsCommand(*ob.position_W, goal, pbvs);
    out.metric = (*ob.position_W - goal).norm();
    out.converged = out.metric < radius;
    return out;
  };
}

// The flights of `cwp collect-real` after takeoff: to each start, then by PBVS
// to r*, recorded; until the starts end or the flight cannot continue. Returns
// (recorded, converged) trajectories.
std::pair<int, int> FlyCollection(TelloFlight& flight, FlightRecorder& rec, FlightLog& log,
                                  const std::vector<Eigen::Vector3d>& starts,
                                  const Eigen::Vector3d& r_star, const CollectOptions& o,
                                  const CollectRealSettings& cr, bool quiet) {
  int recorded = 0, converged = 0;
  for (size_t k = 0; k < starts.size() && flight.can_continue(); ++k) {
    const std::string label = "real" + std::to_string(k);
    const SegmentResult go = flight.Servo(
        "reposition " + std::to_string(k), PbvsTo(starts[k], cr.reposition_radius_m, o.pbvs),
        cr.reposition_time_s, [&](const FlightTick& tk) { log.Tick(tk, "to start"); });
    if (!flight.can_continue()) break;
    if (!go.converged && !quiet)
      std::fprintf(stderr,
                   "[collect-real] start %zu not reached within %.0f s; recording from where it "
                   "is\n",
                   k, cr.reposition_time_s);
    rec.Begin(label, flight.last_position().value_or(starts[k]));
    const SegmentResult seg = flight.Servo(label, PbvsTo(r_star, o.converge_radius_m, o.pbvs),
                                           o.max_duration_s, [&](const FlightTick& tk) {
                                             rec.Record(tk);
                                             log.Tick(tk, "to r*");
                                           });
    if (rec.End() > 0) ++recorded;
    converged += seg.converged ? 1 : 0;
    if (!quiet)
      std::fprintf(stderr, "[collect-real] trajectory %zu/%zu: %s after %.1f s\n", k + 1,
                   starts.size(), seg.converged ? "converged" : seg.end_reason.c_str(),
                   seg.duration_s);
  }
  return {recorded, converged};
}

}  // namespace

int RunCollectRealCommand(const CollectRealCommand& c) {
  CWP_THROW_IF(c.config.empty(), "--config FILE is required (see configs/tello_collect_real.json)");
  CheckOutputDirectory(c.out);
  const fs::path record_file = c.out / "data.h5";
  RefuseCrashedJournal(record_file);
  const json config = ParseConfig(c.config);
  CheckKeys(config, {"tello", "collect", "collect_real", "camera", "scene"}, "", c.config);
  TelloSettings t = ParseTelloSettings(config, c.config, c.drone_ip);
  CWP_THROW_IF(t.pose_source == "none", c.config.string(),
               ": tello.pose.source must be mocap or mission_pad: PBVS needs positions");
  const CollectOptions o = CollectOptionsOf(config, c.config);
  const CollectRealSettings cr = CollectRealSettingsTable().Read(
      config.value("collect_real", json::object()), c.config.string(), "collect_real");
  const CameraSetup cam = ParseCameraSetup(config, c.config, o.scenario, "", o.seed);
  const Eigen::Vector3d r_star = TargetPosition(o.scenario);
  std::vector<Eigen::Vector3d> starts = GridStarts(o.scenario);
  if (cr.max_starts > 0 && static_cast<int>(starts.size()) > cr.max_starts)
    starts.resize(cr.max_starts);
  t.flight.need_video = cr.images || cr.store_full_resolution;
  t.flight.converge_hold_s = o.converge_hold_s;

  json render = cam.ToJson();
  render["store_full_resolution"] = cr.store_full_resolution;
  const json meta = {{"format", "cwp-flightdata"},
                     {"source", "tello"},
                     {"command", "collect-real"},
                     {"collect", CollectOptionsToJson(o)},
                     {"render", cr.images ? render : json(nullptr)},
                     {"tello", t.ToJson()},
                     {"collect_real", CollectRealSettingsTable().Write(cr)}};
  AbortSignals signals;
  TelloLink link(t.link);
  const std::unique_ptr<MocapPoseSource> mocap = MakeMocap(t, link);
  // Journaled: a crash of this process keeps every frame (RecoverFlightJournal).
  FlightDatasetWriter writer(record_file, /*journal=*/true);
  writer.SetMetadata(meta.dump(), o.seed, r_star);
  std::function<GrayImage(const GrayImage&)> learn;
  if (cr.images)
    learn = [w = cam.learn.width, h = cam.learn.height](const GrayImage& f) {
      return ResizeArea(f, w, h);
    };
  FlightRecorder rec(&writer, learn, cr.store_full_resolution, t.flight.rc.heading_rad);
  TelloFlight flight(link, t.flight, mocap.get(), &g_aborts);
  FlightLog log(c.quiet, &flight);
  flight.Connect();
  if (!c.quiet)
    std::fprintf(
        stderr,
        "[collect-real] connected; %zu starts, r* %s, positions from %s (Ctrl-C: land; twice: stop "
        "the motors)\n",
        starts.size(), V3(r_star).c_str(), t.pose_source.c_str());
  int recorded = 0, converged = 0;
  FlyGuarded(flight, writer, rec, [&] {
    flight.Takeoff();
    std::tie(recorded, converged) = FlyCollection(flight, rec, log, starts, r_star, o, cr, c.quiet);
    flight.Land();
  });
  const FlightSummary s = flight.summary();
  writer.SetEvents(FlightSummaryJson(s).dump());
  CWP_THROW_IF(writer.num_frames() == 0, "no trajectory was recorded (", s.end_reason, "); no ",
               record_file.string(), " written");
  writer.Finish();
  PrintSummary(s, record_file, c.quiet);
  WriteFigureOf(record_file, "cwp collect-real: " + s.end_reason, c.quiet);
  if (!c.quiet)
    std::fprintf(stderr,
                 "[collect-real] %d trajectories recorded (%d converged), %ld frames -> %s\n",
                 recorded, converged, writer.num_frames(), record_file.string().c_str());
  return s.emergency || !s.landed ? 3 : 0;
}

// ================================================================== recover-flight

int RunRecoverFlightCommand(const RecoverFlightCommand& c) {
  CWP_THROW_IF(c.record.empty(), "FLIGHT.h5 is required");
  CWP_THROW_IF(fs::exists(c.record), c.record.string(),
               ": exists; the recovery would replace it (move it away first)");
  const long frames = RecoverFlightJournal(c.record);
  if (!c.quiet)
    std::fprintf(stderr, "[recover-flight] %ld frames from %s -> %s\n", frames,
                 FlightJournalPath(c.record).string().c_str(), c.record.string().c_str());
  return 0;
}

// ================================================================== emulator

namespace {

// The emulator's camera: the scene rendered at render_scale of the video size
// and enlarged to it, with sensor noise.
RenderFn EmulatorCamera(const CameraSetup& cam, const EmulatorSettings& es) {
  const TelloEmulatorOptions& o = es.emulator;
  const double render_scale = es.render_scale, noise = es.noise_sigma;
  // ViSP renders 960x720 in ~93 ms here (10 fps); by default the scene is
  // rendered at half resolution and enlarged (area weights) to the video size,
  // which keeps the 30 fps stream on two cores and gives the controller, which
  // area-averages down to 64x48, the same picture.
  const CameraIntrinsics render_cam =
      cam.full.Scaled(std::max(16, static_cast<int>(std::lround(cam.full.width * render_scale))),
                      std::max(16, static_cast<int>(std::lround(cam.full.height * render_scale))));
  const SceneRenderer renderer(cam.scene, render_cam);
  RenderFn camera = renderer.MakeRenderFn(CameraMount());
  if (noise > 0) {
    CameraStreamOptions so;
    so.perturbation.noise_sigma = noise;  // sensor noise: a live camera never repeats a frame
    camera = MakeCameraStream(camera, render_cam, CameraMount(), so, o.seed);
  }
  if (render_cam.width != o.video.width || render_cam.height != o.video.height) {
    const int k = o.video.width / render_cam.width;
    if (k * render_cam.width == o.video.width && k * render_cam.height == o.video.height)
      camera = [camera, k](const VehicleState& s) { return UpscaleInteger(camera(s), k); };
    else
      camera = [camera, w = o.video.width, h = o.video.height](const VehicleState& s) {
        return ResizeArea(camera(s), w, h);
      };
  }
  return camera;
}

// Reports the emulator's phase until SIGINT/SIGTERM or `duration_s` (> 0).
void WatchEmulator(const TelloEmulator& emu, double duration_s, bool quiet) {
  const auto t0 = std::chrono::steady_clock::now();
  EmulatorPhase last = EmulatorPhase::kLanded;
  double last_print = 0;
  while (g_aborts.load() == 0) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    const double t = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (duration_s > 0 && t >= duration_s) break;
    const EmulatorSnapshot s = emu.Snapshot();
    if (!quiet && (s.phase != last || t - last_print > 5)) {
      std::fprintf(
          stderr,
          "[tello-emulator] t %6.1f s  %-14s p %s  battery %.0f%%  frames %ld  state %ld%s%s\n", t,
          EmulatorPhaseName(s.phase), V3(s.vehicle.p_WB).c_str(), s.battery_pct, s.frames_sent,
          s.state_sent,
          s.phase == EmulatorPhase::kLanded && !s.last_landing_reason.empty() ? "  last landing: "
                                                                              : "",
          s.phase == EmulatorPhase::kLanded ? s.last_landing_reason.c_str() : "");
      last = s.phase;
      last_print = t;
    }
  }
}

}  // namespace

int RunTelloEmulatorCommand(const TelloEmulatorCommand& c) {
  json config = LoadConfigOrEmpty(c.config);
  CheckKeys(config, {"tello", "emulator", "camera", "scene", "collect", "collect_real"}, "",
            c.config);
  if (!config.contains("camera") && !c.encoder.empty()) {
    const json ec = EncoderCameraConfig(c.encoder);
    for (const char* k : {"camera", "scene"})
      if (ec.contains(k) && !config.contains(k)) config[k] = ec[k];
  }
  const TelloSettings t = ParseTelloSettings(config, c.config);
  const CameraSetup cam =
      ParseCameraSetup(config, c.config, CollectOptionsOf(config, c.config).scenario, c.scene, 1);
  EmulatorSettings es;
  es.emulator.rc = t.flight.rc;
  es = EmulatorSettingsTable().Read(config.value("emulator", json::object()), c.config.string(),
                                    "emulator", es);
  TelloEmulatorOptions& o = es.emulator;
  o.ip = c.ip;
  o.client_ip = o.mocap_ip = c.client_ip;
  o.command_port = c.command_port;
  o.state_port = c.state_port;
  o.video_port = c.video_port;
  o.mocap_port = c.mocap_port;
  if (c.ground_W) o.ground_W = *c.ground_W;
  o.video.width = cam.full.width;
  o.video.height = cam.full.height;
  CWP_THROW_IF(!(c.duration_s >= 0), "--duration must be >= 0");
  try {
    o.Validate();
  } catch (const Error& err) {
    throw Error((c.config.empty() ? std::string("emulator") : c.config.string()) + ": " +
                err.what());
  }
  const RenderFn camera = EmulatorCamera(cam, es);
  TelloEmulator emu(o, camera);
  AbortSignals signals;
  emu.Start();
  if (!c.quiet)
    std::fprintf(
        stderr,
        "[tello-emulator] listening on %s:%d; state -> %s:%d, video %dx%d H.264 -> %s:%d%s; drone "
        "on the ground at %s, takeoff to +%.2f m; scene %s\n",
        o.ip.c_str(), emu.command_port(), o.client_ip.c_str(), o.state_port, o.video.width,
        o.video.height, o.client_ip.c_str(), o.video_port,
        o.mocap_port > 0 ? (", mocap -> port " + std::to_string(o.mocap_port)).c_str() : "",
        V3(o.ground_W).c_str(), o.takeoff_height_m, cam.scene.texture_path.c_str());
  WatchEmulator(emu, c.duration_s, c.quiet);
  emu.Stop();
  const EmulatorSnapshot s = emu.Snapshot();
  if (!c.quiet)
    std::fprintf(
        stderr,
        "[tello-emulator] stopped: %d takeoffs, %d landings, %d emergencies, %ld frames, %ld state "
        "packets, %zu commands\n",
        s.takeoffs, s.landings, s.emergencies, s.frames_sent, s.state_sent, emu.Commands().size());
  return 0;
}

// ================================================================== replay

int RunReplayCommand(const ReplayCommand& c) {
  CheckOutputDirectory(c.out);
  const fs::path replay_csv = c.out / "replay.csv";
  // Frames are read one trajectory at a time: a long real flight's frames need
  // not all be in memory at once.
  const FlightDataset d = ReadFlightDataset(c.data, FrameImages::kNone);
  const FlightFrameReader reader(c.data);
  CWP_THROW_IF(reader.num_trajectories() != static_cast<int>(d.trajectories.size()),
               c.data.string(), " changed while it was read");
  const LatentImageController latent = LoadLatentController(c.policy, c.encoder, c.target);
  const auto it = std::find(d.extra_columns.begin(), d.extra_columns.end(), "v_ctrl_x");
  const int c_ctrl =
      it == d.extra_columns.end() ? -1 : static_cast<int>(it - d.extra_columns.begin());
  std::string csv =
      "traj,t,e_norm,u1,u2,u3,recorded_u1,recorded_u2,recorded_u3,sent_u1,sent_u2,sent_u3\n";
  double max_diff = 0;
  long frames = 0, compared = 0;
  char row[512];
  for (size_t k = 0; k < d.trajectories.size(); ++k) {
    const FlightTrajectory& tr = d.trajectories[k];
    const std::vector<GrayImage> images = reader.Read(static_cast<int>(k));
    CWP_THROW_IF(static_cast<int>(images.size()) != tr.size(), c.data.string(),
                 " changed while it was read");
    for (int i = 0; i < tr.size(); ++i, ++frames) {
      const auto [e, u] = latent.Act(latent.Learning(images[i]));
      Eigen::Vector3d rec = Eigen::Vector3d::Constant(kNaN);
      if (c_ctrl >= 0) rec = tr.extra.row(i).segment<3>(c_ctrl).transpose();
      if (rec.allFinite()) {
        max_diff = std::max(max_diff, (u - rec).cwiseAbs().maxCoeff());
        ++compared;
      }
      std::snprintf(row, sizeof row, "%s,%.6f,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g\n",
                    tr.label.c_str(), tr.t(i), e.norm(), u(0), u(1), u(2), rec(0), rec(1), rec(2),
                    tr.v_cmd(i, 0), tr.v_cmd(i, 1), tr.v_cmd(i, 2));
      csv += row;
    }
  }
  WriteFileAtomic(replay_csv, csv);
  if (!c.quiet)
    std::fprintf(
        stderr,
        "[replay] %ld frames of %zu trajectories; %ld with a recorded controller output, largest "
        "difference %.3g m/s -> %s\n",
        frames, d.trajectories.size(), compared, max_diff, replay_csv.string().c_str());
  return 0;
}

// ================================================================== render

int RunRenderCommand(const RenderCommand& c) {
  CheckOutputDirectory(c.out);
  const fs::path image_file = c.out / "render.png";
  json config = LoadConfigOrEmpty(c.config);
  if (c.config.empty() && !c.encoder.empty()) config = EncoderCameraConfig(c.encoder);
  CheckKeys(config, {"camera", "scene", "collect", "tello", "emulator", "collect_real"}, "",
            c.config);
  const CameraSetup cam =
      ParseCameraSetup(config, c.config, CollectOptionsOf(config, c.config).scenario, c.scene, 1);
  CWP_THROW_IF(!c.at_W.allFinite(), "--at must be three finite numbers");
  // The learning-resolution frame is made as in collection (area-resized from
  // the full frame when the camera stores full frames).
  const SceneRenderer renderer(cam.scene, c.full ? cam.full : cam.render_camera());
  const RenderFn clean = renderer.MakeRenderFn(CameraMount());
  if (c.full) {
    VehicleState s;
    s.p_WB = c.at_W;
    s.q_WB = Eigen::Quaterniond(Eigen::AngleAxisd(kFacingPaintingYaw, Eigen::Vector3d::UnitZ()));
    WritePngAtomic(image_file, clean(s));
  } else {
    WritePngAtomic(image_file, DesiredImage(cam, clean, c.at_W));
  }
  return 0;
}

}  // namespace cwp
