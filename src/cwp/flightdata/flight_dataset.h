#pragma once
// Recorded flights of the visual-servoing scenario: per camera
// frame the time, position, velocity, attitude, commanded velocity and image, in
// memory and as an HDF5 file.
//
// HDF5 layout (format_version 1). Frames of all trajectories are concatenated in
// flat datasets; trajectory k owns frames [offset[k], offset[k+1]).
//
//   /                       attributes:
//       format            string  "cwp-flightdata"
//       format_version    int64   1
//       config            string  JSON: how the data was made (CollectOptions, renderer)
//       seed              uint64
//       num_trajectories  int64   T
//       num_frames        int64   N
//       r_star            float64[3]  (only when known) desired position r* [m] in W
//       image_width, image_height            int64, 0 when no images are stored
//       full_image_width, full_image_height  int64, 0 when no full-resolution images
//       complete          int64   1 — written LAST, just before the file is closed
//   /trajectories/offset    int64   (T+1)      offset[0] = 0, offset[T] = N
//   /trajectories/start     float64 (T, 3)     start position [m] in W
//   /trajectories           attribute labels: string, JSON array of T labels
//   /frames/t               float64 (N)        time since the trajectory start [s]
//   /frames/p_WB            float64 (N, 3)     position [m] in W
//   /frames/v_WB            float64 (N, 3)     velocity [m/s] in W
//   /frames/q_WB            float64 (N, 4)     attitude quaternion (w, x, y, z), B -> W
//   /frames/v_cmd           float64 (N, 3)     commanded velocity sent at t [m/s] in W
//   /frames/image           uint8 (N, H, W)    only when images are stored
//   /frames/image_full      uint8 (N, Hf, Wf)  only when full-resolution images are stored
//   /frames/extra           float64 (N, K)     optional per-frame channels (real flights:
//                                              rc sent, safety action, battery, ...), with
//                                              attribute columns: string, JSON array of K names;
//                                              NaN means "not known at that frame"
//   /                       attribute events: string, JSON (optional; real flights: an
//                                              object, the flight summary with its safety
//                                              decisions and link events)
//
// Every dataset is chunked, deflate-compressed (level 4) and carries a fletcher32
// checksum, so a corrupted chunk fails to read instead of returning wrong data.
// Image chunks hold up to 64 frames (fewer for large frames, ~2 MiB per chunk).
//
// Crash safety: the writer writes a temporary file with a unique name beside
// PATH (PATH.tmp.XXXXXX, part_path()), sets `complete` last, closes and fsyncs
// the file, then renames it to PATH and syncs the directory. A writer destroyed
// without Finish() deletes its temporary. The reader refuses a file without
// `complete`, so an interrupted collection never passes for a whole one. A
// writer made with `journal` also appends every call to PATH.journal
// (flight_journal.h), from which RecoverFlightJournal rebuilds the file after a
// crash (the flight record of `cwp fly`); Finish() removes the journal.
#include <Eigen/Core>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "cwp/core/dataset.h"
#include "cwp/core/image.h"

namespace cwp {

inline constexpr int kFlightDataFormatVersion = 1;

/// One flight: N camera frames. Row i of every matrix is frame i.
struct FlightTrajectory {
  std::string label;
  Eigen::Vector3d start = Eigen::Vector3d::Zero();  ///< start position [m] in W
  Eigen::VectorXd t;                                ///< (N) [s], strictly increasing
  Eigen::MatrixXd p_WB;                             ///< (N x 3) [m]
  Eigen::MatrixXd v_WB;                             ///< (N x 3) [m/s]
  Eigen::MatrixXd q_WB;                             ///< (N x 4) quaternion w, x, y, z
  Eigen::MatrixXd v_cmd;                            ///< (N x 3) commanded velocity [m/s]
  std::vector<GrayImage> images;       ///< empty, or N frames at the learning resolution
  std::vector<GrayImage> images_full;  ///< empty, or N full-resolution frames
  Eigen::MatrixXd
      extra;  ///< (N x K) extra channels (FlightDataset::extra_columns); 0 x 0 when none

  int size() const { return static_cast<int>(t.size()); }
  /// Appends one frame (images may be empty when not stored; extra channels are
  /// left empty: fill `extra` directly when the dataset has them).
  void AddFrame(double t_s, const Eigen::Vector3d& p, const Eigen::Vector3d& v,
                const Eigen::Vector4d& q_wxyz, const Eigen::Vector3d& cmd, GrayImage image = {},
                GrayImage image_full = {});
};

struct FlightDataset {
  std::string config_json = "{}";  ///< how the data was made
  std::uint64_t seed = 0;
  std::optional<Eigen::Vector3d> r_star;  ///< desired position [m], when known
  std::vector<FlightTrajectory> trajectories;
  std::vector<std::string> extra_columns;  ///< names of the extra per-frame channels (may be empty)
  std::string
      events_json;  ///< JSON of the events (real flights: the summary object); empty when none

  int num_frames() const;
  /// Throws cwp::Error when shapes disagree, times do not increase, values are not
  /// finite, or images are present for some frames/trajectories but not others or
  /// differ in size. `what` names the data in the message.
  void Validate(const std::string& what = "flight dataset") const;
};

/// Streams trajectories into a unique temporary beside PATH; Finish() completes
/// and renames it to PATH.
/// Only one trajectory's frames are buffered at a time (and at most one chunk of
/// images), so a long collection does not hold all images in memory.
class FlightDatasetWriter {
 public:
  /// Creates the temporary (and the parent directory), and with `journal`
  /// PATH.journal. Throws cwp::Error on failure.
  explicit FlightDatasetWriter(const std::filesystem::path& path, bool journal = false);
  /// Without Finish(): closes and removes the temporary; keeps a journal that
  /// holds frames (for RecoverFlightJournal).
  ~FlightDatasetWriter();
  FlightDatasetWriter(const FlightDatasetWriter&) = delete;
  FlightDatasetWriter& operator=(const FlightDatasetWriter&) = delete;

  /// Sets the metadata written at Finish() (may be called any time before it).
  void SetMetadata(std::string config_json, std::uint64_t seed,
                   std::optional<Eigen::Vector3d> r_star = std::nullopt);

  /// Declares K extra per-frame channels (before the first frame); every frame
  /// then carries K values (NaN allowed: "unknown").
  void SetExtraColumns(std::vector<std::string> names);
  /// The events as JSON (real flights: the flight summary object), written at
  /// Finish() (may be called any time before it).
  void SetEvents(std::string events_json);

  /// Frame-by-frame interface: Begin, AddFrame..., End.
  void BeginTrajectory(const std::string& label, const Eigen::Vector3d& start);
  void AddFrame(double t_s, const Eigen::Vector3d& p, const Eigen::Vector3d& v,
                const Eigen::Vector4d& q_wxyz, const Eigen::Vector3d& cmd,
                const GrayImage& image = {}, const GrayImage& image_full = {},
                const std::vector<double>& extra = {});
  void EndTrajectory();
  /// Whole-trajectory interface (validated first).
  void AddTrajectory(const FlightTrajectory& trajectory);

  /// Writes the trajectory tables and attributes (complete last), closes, renames
  /// the temporary to PATH, removes the journal. Throws cwp::Error on failure
  /// (the temporary is then removed).
  void Finish();

  const std::filesystem::path& path() const { return path_; }
  std::filesystem::path part_path() const;
  int num_trajectories() const;
  long num_frames() const;

 private:
  struct Impl;
  std::filesystem::path path_, part_;
  std::unique_ptr<Impl> impl_;
};

/// Writes `data` (validated first) to PATH via a unique temporary + rename.
void WriteFlightDataset(const std::filesystem::path& path, const FlightDataset& data);

/// Reads a flight dataset. Throws a one-line cwp::Error naming the file when it is
/// missing, not HDF5, truncated, incomplete (no `complete` attribute), of another
/// format version, fails a checksum, or has inconsistent lengths.
/// Which frames ReadFlightDataset reads: none (numeric data only), those at the
/// learning resolution (what training and encoding use), or the full-resolution
/// ones too (stored with camera.store_full_resolution: ~100 times the bytes).
enum class FrameImages { kNone, kLearning, kAll };
/// Images are read one trajectory at a time into the trajectories (peak memory:
/// the frames read plus one trajectory's rows).
FlightDataset ReadFlightDataset(const std::filesystem::path& path,
                                FrameImages images = FrameImages::kLearning);

/// How many of frames 0, stride, 2 stride, ... a trajectory of n frames has.
inline long FramesAtStride(long n, int stride) { return (n + stride - 1) / stride; }

/// The learning-resolution frames 0, stride, 2 stride, ... of one trajectory.
/// Commands that visit the trajectories one at a time (encoder training, the
/// latent dataset) take their frames through this, so that they can read them
/// from the file instead of holding every frame.
using TrajectoryFrames = std::function<std::vector<GrayImage>(int trajectory, int stride)>;

/// Reads one trajectory's learning-resolution frames at a time from a flight
/// dataset file (a strided HDF5 hyperslab: with stride s only every s-th frame
/// is kept in memory; HDF5 still decompresses the chunks, up to 64 frames each,
/// that hold them). The file's header, trajectory offsets and image dataset are
/// checked as ReadFlightDataset checks them (the numeric datasets are not read);
/// it must hold images. Copies share the open file. Not thread-safe.
class FlightFrameReader {
 public:
  /// Throws a one-line cwp::Error naming the file (as ReadFlightDataset), also
  /// when it stores no images.
  explicit FlightFrameReader(const std::filesystem::path& path);
  int num_trajectories() const;
  int width() const;
  int height() const;
  /// Frames 0, stride, 2 stride, ... of `trajectory`; throws cwp::Error for an
  /// index out of range, a stride < 1, or a corrupt chunk.
  std::vector<GrayImage> Read(int trajectory, int stride = 1) const;

 private:
  struct Impl;
  std::shared_ptr<Impl> impl_;
};

/// The reader's frames.
TrajectoryFrames FramesOf(const FlightFrameReader& reader);
/// The frames held by `data` (read with FrameImages::kLearning or built in
/// memory); `data` must outlive the function.
TrajectoryFrames FramesInMemory(const FlightDataset& data);

/// The foundation's trajectory dataset: x = p_WB - r* (n = 3), u = v_cmd (m = 3),
/// one Trajectory per flight (label kept). Uses `r_star` when given, else
/// data.r_star, else throws cwp::Error.
Dataset ToTrajectoryDataset(const FlightDataset& data,
                            std::optional<Eigen::Vector3d> r_star = std::nullopt);

}  // namespace cwp
