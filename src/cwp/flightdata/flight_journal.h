#pragma once
// The crash-proof side of a flight record: an append-only journal PATH.journal
// written beside the HDF5 file while a flight is recorded (docs/artefacts.md).
//
// Why a journal and not HDF5 alone: HDF5 keeps its B-trees and chunk index in a
// metadata cache and rewrites them in place; a process killed between two
// flushes can leave a file that does not open, and flushing after every frame
// would recompress partial chunks in the control loop. The journal only ever
// appends: each record is self-contained and carries its own SHA-256, so after
// a kill the reader keeps every complete record and drops at most a torn last
// one. A process crash loses nothing (every record is written with write(2)
// before the next tick, and the page cache outlives the process); a power cut
// loses at most the records since the last fdatasync (every 64 frames and at
// every trajectory's end). A finished recording renames its HDF5 file into
// place and then removes the journal; RecoverFlightJournal turns the journal of
// a crashed one into the HDF5 file.
//
// Layout: the 8 bytes "CWPJRNL1", then records
//   uint32 type, uint32 length, `length` payload bytes, 32 bytes SHA-256 of the
//   8 header bytes and the payload
// in the host's byte order (little-endian on every platform cwp builds for).
// Types: 1 metadata (JSON: config, seed, r_star, extra_columns), 2 begin
// trajectory (JSON: label, start), 3 frame (binary, see flight_journal.cc),
// 4 end trajectory (empty), 5 events (JSON text).
#include <Eigen/Core>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "cwp/core/image.h"
#include "cwp/flightdata/flight_dataset.h"

namespace cwp {

/// PATH.journal, the journal of the flight record PATH.
std::filesystem::path FlightJournalPath(const std::filesystem::path& record);

class FlightJournalWriter {
 public:
  /// Creates (truncates) `path` and writes the header. Throws cwp::Error.
  explicit FlightJournalWriter(const std::filesystem::path& path);
  ~FlightJournalWriter();
  FlightJournalWriter(const FlightJournalWriter&) = delete;
  FlightJournalWriter& operator=(const FlightJournalWriter&) = delete;

  void Metadata(const std::string& config_json, std::uint64_t seed,
                const std::optional<Eigen::Vector3d>& r_star,
                const std::vector<std::string>& extra_columns);
  void BeginTrajectory(const std::string& label, const Eigen::Vector3d& start);
  void Frame(double t_s, const Eigen::Vector3d& p, const Eigen::Vector3d& v,
             const Eigen::Vector4d& q_wxyz, const Eigen::Vector3d& cmd, const GrayImage& image,
             const GrayImage& image_full, const std::vector<double>& extra);
  void EndTrajectory();
  void Events(const std::string& events_json);
  /// fdatasync of the journal.
  void Sync();
  /// Closes and deletes the journal (after the HDF5 file is in place).
  void Remove();

 private:
  void Append(std::uint32_t type, const std::string& payload);
  std::filesystem::path path_;
  int fd_ = -1;
  long frames_since_sync_ = 0;
};

/// What a journal held.
struct FlightJournalContents {
  FlightDataset data;   ///< every complete trajectory, and the open one's frames
  long records = 0;     ///< complete records read
  long torn_bytes = 0;  ///< bytes after the last complete record (a torn tail)
  bool ended = false;   ///< events were recorded (the recording finished normally)
};

/// Reads every complete record of a journal. Throws a one-line cwp::Error
/// naming the file when it is missing or not a journal.
FlightJournalContents ReadFlightJournal(const std::filesystem::path& journal);

/// Writes the flight record `record` (HDF5) from its journal PATH.journal;
/// the events get "recovered_from_journal": true (and, when the recording
/// never finished, "end_reason": "recording interrupted"). Returns the number
/// of frames. Throws cwp::Error when there is no journal or it holds no frame.
long RecoverFlightJournal(const std::filesystem::path& record);

}  // namespace cwp
