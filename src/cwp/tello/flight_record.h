#pragma once
// Real flights into the simulator's HDF5 format (flight_dataset.h), so a flight
// can be replayed and trained on like simulated data: per control tick the time,
// the position (pose source, else the last known one), the velocity from the
// state packet, the attitude (motion capture, else the state's angles), the
// velocity actually sent (after the safety layer), the learning-resolution
// image and optionally the decoded 960x720 frame, plus the extra channels of
// RealFlightColumns(). The safety events and the flight summary go to the
// file's `events` attribute (FlightSummaryJson).
#include <functional>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "cwp/flightdata/flight_dataset.h"
#include "cwp/tello/flight.h"

namespace cwp {

/// Names of the extra per-frame channels of a real flight: rc_a, rc_b, rc_c,
/// rc_d (sent), safety_action (0 fly, 1 hover, 2 land, 3 emergency),
/// v_ctrl_x/y/z (the controller's output before the safety layer, NaN when none),
/// ood_score, position_source (0 none, 1 mocap, 2 mission pad, 3 estimate),
/// battery_pct, h_cm, tof_cm, state_age_s, video_age_s, frame_index, mid,
/// pad_x_cm, pad_y_cm, pad_z_cm, pitch_deg, roll_deg, yaw_deg, flight_time_s
/// (the flight clock; the frames' t is the time since the trajectory's start,
/// as in simulated data), controller_metric (ControllerOutput::metric).
std::vector<std::string> RealFlightColumns();

class FlightRecorder {
 public:
  /// `learn_image` maps a decoded frame to the learning-resolution image (empty
  /// function: no images stored; a tick whose controller output carries the
  /// image it computed from this frame stores that one instead); `store_full` also stores the
  /// decoded frame. Declares the extra columns on `writer` (before its first frame). `heading_rad`:
  /// the drone's heading in W (RcMapping::heading_rad), for the state's velocity and angles.
  FlightRecorder(FlightDatasetWriter* writer,
                 std::function<GrayImage(const GrayImage&)> learn_image, bool store_full,
                 double heading_rad);
  void Begin(const std::string& label, const Eigen::Vector3d& start_W);
  /// Records one tick (ticks before the first frame are skipped when images are stored).
  void Record(const FlightTick& tick);
  /// Ends the trajectory; one without frames is dropped. Returns the frame count.
  long End();
  long frames() const { return total_frames_; }

 private:
  FlightDatasetWriter* writer_;
  std::function<GrayImage(const GrayImage&)> learn_image_;
  bool store_full_;
  double heading_rad_;
  bool open_ = false;
  std::string label_;
  Eigen::Vector3d start_ = Eigen::Vector3d::Zero();
  long frames_ = 0, total_frames_ = 0;
  bool begun_in_writer_ = false;
  Eigen::Vector3d last_p_ = Eigen::Vector3d::Zero();
  double last_t_ = -1e300;
  double t0_ = 0;  // flight clock at the trajectory's first frame
  long cached_index_ = -1;
  GrayImage cached_learn_;
};

/// The summary, every safety event and the link's counters, as JSON.
nlohmann::json FlightSummaryJson(const FlightSummary& s);

}  // namespace cwp
