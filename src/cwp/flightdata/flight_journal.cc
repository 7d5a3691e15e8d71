#include "cwp/flightdata/flight_journal.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>

#include "cwp/core/error.h"
#include "cwp/core/file_util.h"
#include "cwp/core/json_strict.h"
#include "cwp/core/sha256.h"

namespace cwp {
namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

constexpr char kMagic[8] = {'C', 'W', 'P', 'J', 'R', 'N', 'L', '1'};
enum RecordType : std::uint32_t {
  kMetadata = 1,
  kBegin = 2,
  kFrame = 3,
  kEnd = 4,
  kEvents = 5,
};
constexpr std::uint32_t kMaxRecordBytes = 1u << 30;
constexpr long kFramesPerSync = 64;

template <typename T>
void Put(std::string& out, const T& v) {
  out.append(reinterpret_cast<const char*>(&v), sizeof(T));
}
void PutImage(std::string& out, const GrayImage& im) {
  Put<std::uint32_t>(out, static_cast<std::uint32_t>(im.empty() ? 0 : im.width));
  Put<std::uint32_t>(out, static_cast<std::uint32_t>(im.empty() ? 0 : im.height));
  if (!im.empty()) out.append(reinterpret_cast<const char*>(im.pixels.data()), im.pixels.size());
}

// Reads from a payload, failing (as a torn record would) past its end.
class Cursor {
 public:
  explicit Cursor(const std::string& s) : s_(s) {}
  template <typename T>
  T Get() {
    T v;
    Take(&v, sizeof(T));
    return v;
  }
  GrayImage Image() {
    const std::uint32_t w = Get<std::uint32_t>(), h = Get<std::uint32_t>();
    GrayImage im;
    if (w == 0 || h == 0) return im;
    im.width = static_cast<int>(w);
    im.height = static_cast<int>(h);
    im.pixels.resize(static_cast<size_t>(w) * h);
    Take(im.pixels.data(), im.pixels.size());
    return im;
  }

 private:
  void Take(void* dst, size_t n) {
    CWP_THROW_IF(pos_ + n > s_.size(), "frame record shorter than its content");
    std::memcpy(dst, s_.data() + pos_, n);
    pos_ += n;
  }
  const std::string& s_;
  size_t pos_ = 0;
};

// One trajectory's frames, gathered row by row and turned into matrices once.
struct OpenTrajectory {
  FlightTrajectory tr;
  std::vector<double> t, rows, extra;  // rows: p(3) v(3) q(4) cmd(3) per frame
  size_t k = 0;
  void Close(std::vector<FlightTrajectory>& out) {
    const long n = static_cast<long>(t.size());
    if (n == 0) return;
    using RowMajor = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
    const Eigen::Map<const RowMajor> m(rows.data(), n, 13);
    tr.t = Eigen::Map<const Eigen::VectorXd>(t.data(), n);
    tr.p_WB = m.middleCols(0, 3);
    tr.v_WB = m.middleCols(3, 3);
    tr.q_WB = m.middleCols(6, 4);
    tr.v_cmd = m.middleCols(10, 3);
    if (k > 0) tr.extra = Eigen::Map<const RowMajor>(extra.data(), n, static_cast<long>(k));
    out.push_back(std::move(tr));
  }
};

}  // namespace

fs::path FlightJournalPath(const fs::path& record) { return record.string() + ".journal"; }

FlightJournalWriter::FlightJournalWriter(const fs::path& path) : path_(path) {
  EnsureDirectory(path.parent_path());
  fd_ = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_APPEND | O_CLOEXEC, 0666);
  CWP_THROW_IF(fd_ < 0, path.string(),
               ": cannot create the flight journal: ", std::strerror(errno));
  CWP_THROW_IF(::write(fd_, kMagic, sizeof(kMagic)) != static_cast<ssize_t>(sizeof(kMagic)),
               path.string(), ": cannot write the flight journal: ", std::strerror(errno));
  Sync();
  SyncDirectory(path.has_parent_path() ? path.parent_path() : fs::path("."));
}

FlightJournalWriter::~FlightJournalWriter() {
  if (fd_ >= 0) ::close(fd_);
}

void FlightJournalWriter::Append(std::uint32_t type, const std::string& payload) {
  CWP_THROW_IF(fd_ < 0, path_.string(), ": the flight journal is closed");
  CWP_THROW_IF(payload.size() > kMaxRecordBytes, path_.string(), ": record of ", payload.size(),
               " bytes is too large");
  std::string rec;
  rec.reserve(8 + payload.size() + 32);
  Put<std::uint32_t>(rec, type);
  Put<std::uint32_t>(rec, static_cast<std::uint32_t>(payload.size()));
  rec += payload;
  const auto digest = Sha256Digest(rec);
  rec.append(reinterpret_cast<const char*>(digest.data()), digest.size());
  // One write(2) per record: O_APPEND, retried on a short write.
  const char* p = rec.data();
  size_t left = rec.size();
  while (left > 0) {
    const ssize_t n = ::write(fd_, p, left);
    if (n < 0 && errno == EINTR) continue;
    CWP_THROW_IF(n <= 0, path_.string(),
                 ": cannot append to the flight journal: ", std::strerror(errno));
    p += n;
    left -= static_cast<size_t>(n);
  }
}

void FlightJournalWriter::Metadata(const std::string& config_json, std::uint64_t seed,
                                   const std::optional<Eigen::Vector3d>& r_star,
                                   const std::vector<std::string>& extra_columns) {
  json j = {{"config", config_json}, {"seed", seed}, {"extra_columns", extra_columns}};
  if (r_star) j["r_star"] = {r_star->x(), r_star->y(), r_star->z()};
  Append(kMetadata, j.dump());
}

void FlightJournalWriter::BeginTrajectory(const std::string& label, const Eigen::Vector3d& start) {
  Append(kBegin, json{{"label", label}, {"start", {start.x(), start.y(), start.z()}}}.dump());
}

void FlightJournalWriter::Frame(double t_s, const Eigen::Vector3d& p, const Eigen::Vector3d& v,
                                const Eigen::Vector4d& q_wxyz, const Eigen::Vector3d& cmd,
                                const GrayImage& image, const GrayImage& image_full,
                                const std::vector<double>& extra) {
  std::string out;
  out.reserve(14 * 8 + 4 + extra.size() * 8 + 16 + image.pixels.size() + image_full.pixels.size());
  Put(out, t_s);
  for (int i = 0; i < 3; ++i) Put(out, p(i));
  for (int i = 0; i < 3; ++i) Put(out, v(i));
  for (int i = 0; i < 4; ++i) Put(out, q_wxyz(i));
  for (int i = 0; i < 3; ++i) Put(out, cmd(i));
  Put<std::uint32_t>(out, static_cast<std::uint32_t>(extra.size()));
  for (double x : extra) Put(out, x);
  PutImage(out, image);
  PutImage(out, image_full);
  Append(kFrame, out);
  if (++frames_since_sync_ >= kFramesPerSync) Sync();
}

void FlightJournalWriter::EndTrajectory() {
  Append(kEnd, "");
  Sync();
}

void FlightJournalWriter::Events(const std::string& events_json) {
  Append(kEvents, events_json);
  Sync();
}

void FlightJournalWriter::Sync() {
  frames_since_sync_ = 0;
  CWP_THROW_IF(fd_ >= 0 && ::fdatasync(fd_) != 0, path_.string(),
               ": fdatasync of the flight journal failed: ", std::strerror(errno));
}

void FlightJournalWriter::Remove() {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
  RemoveDurably(path_);
}

FlightJournalContents ReadFlightJournal(const fs::path& journal) {
  const std::string file = journal.string();
  std::ifstream in(journal, std::ios::binary);
  CWP_THROW_IF(!fs::exists(journal) || !in, file, ": no such flight journal");
  char magic[sizeof(kMagic)] = {};
  in.read(magic, sizeof(magic));
  CWP_THROW_IF(in.gcount() != sizeof(magic) || std::memcmp(magic, kMagic, sizeof(kMagic)) != 0,
               file, ": not a cwp flight journal");
  const long size = static_cast<long>(fs::file_size(journal));
  long pos = sizeof(kMagic);
  FlightJournalContents c;
  OpenTrajectory open;
  bool in_trajectory = false;
  while (true) {
    std::uint32_t head[2];
    in.read(reinterpret_cast<char*>(head), sizeof(head));
    if (in.gcount() != sizeof(head) || head[1] > kMaxRecordBytes) break;
    std::string rec(8 + head[1] + 32, '\0');
    std::memcpy(rec.data(), head, sizeof(head));
    in.read(rec.data() + 8, head[1] + 32);
    if (in.gcount() != static_cast<std::streamsize>(head[1] + 32)) break;
    const auto digest = Sha256Digest(std::string_view(rec.data(), 8 + head[1]));
    if (std::memcmp(digest.data(), rec.data() + 8 + head[1], digest.size()) != 0) break;
    const std::string payload = rec.substr(8, head[1]);
    try {
      if (head[0] == kMetadata) {
        const json j = ParseJsonStrict(payload, "journal record");
        c.data.config_json = j.at("config").get<std::string>();
        c.data.seed = j.at("seed").get<std::uint64_t>();
        c.data.extra_columns = j.at("extra_columns").get<std::vector<std::string>>();
        if (j.contains("r_star")) {
          const auto r = j["r_star"].get<std::vector<double>>();
          CWP_THROW_IF(r.size() != 3, "r_star must have 3 values");
          c.data.r_star = Eigen::Vector3d(r[0], r[1], r[2]);
        }
      } else if (head[0] == kBegin) {
        if (in_trajectory) open.Close(c.data.trajectories);
        const json j = ParseJsonStrict(payload, "journal record");
        open = OpenTrajectory();
        open.tr.label = j.at("label").get<std::string>();
        const auto s = j.at("start").get<std::vector<double>>();
        CWP_THROW_IF(s.size() != 3, "start must have 3 values");
        open.tr.start = Eigen::Vector3d(s[0], s[1], s[2]);
        in_trajectory = true;
      } else if (head[0] == kFrame) {
        CWP_THROW_IF(!in_trajectory, "frame outside a trajectory");
        Cursor cur(payload);
        open.t.push_back(cur.Get<double>());
        for (int i = 0; i < 13; ++i) open.rows.push_back(cur.Get<double>());
        const std::uint32_t k = cur.Get<std::uint32_t>();
        CWP_THROW_IF(open.t.size() > 1 && k != open.k,
                     "frames with different numbers of extra channels");
        open.k = k;
        for (std::uint32_t i = 0; i < k; ++i) open.extra.push_back(cur.Get<double>());
        GrayImage im = cur.Image(), full = cur.Image();
        if (!im.empty()) open.tr.images.push_back(std::move(im));
        if (!full.empty()) open.tr.images_full.push_back(std::move(full));
      } else if (head[0] == kEnd) {
        if (in_trajectory) open.Close(c.data.trajectories);
        in_trajectory = false;
      } else if (head[0] == kEvents) {
        c.data.events_json = payload;
        c.ended = true;
      } else {
        throw Error("unknown record type " + std::to_string(head[0]));
      }
    } catch (const std::exception& e) {
      // An intact record that does not parse is not a torn write: refuse.
      throw Error(file + ": record " + std::to_string(c.records + 1) + " at byte " +
                  std::to_string(pos) + " is malformed: " + e.what());
    }
    pos += static_cast<long>(rec.size());
    ++c.records;
  }
  if (in_trajectory) open.Close(c.data.trajectories);
  c.torn_bytes = size - pos;
  return c;
}

long RecoverFlightJournal(const fs::path& record) {
  const fs::path journal = FlightJournalPath(record);
  FlightJournalContents c = ReadFlightJournal(journal);
  const long frames = c.data.num_frames();
  CWP_THROW_IF(frames == 0, journal.string(), ": holds no frame; nothing to recover");
  json events = json::object();
  try {
    if (!c.data.events_json.empty()) events = ParseJsonStrict(c.data.events_json, "journal events");
  } catch (const json::exception&) {
    events = json::object();
  }
  if (!events.is_object()) events = json{{"events", events}};
  events["recovered_from_journal"] = true;
  events["journal_records"] = c.records;
  events["journal_torn_bytes"] = c.torn_bytes;
  if (!c.ended) events["end_reason"] = "recording interrupted (the recording process stopped)";
  c.data.events_json = events.dump();
  WriteFlightDataset(record, c.data);
  RemoveDurably(journal);
  return frames;
}

}  // namespace cwp
