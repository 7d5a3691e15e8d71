#include "cwp/flightdata/flight_dataset.h"

#include <hdf5.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <functional>
#include <nlohmann/json.hpp>
#include <system_error>

#include "cwp/core/error.h"
#include "cwp/core/file_util.h"
#include "cwp/core/input_limits.h"
#include "cwp/core/json_strict.h"
#include "cwp/flightdata/flight_journal.h"

namespace cwp {
namespace {

constexpr const char* kFormatName = "cwp-flightdata";
constexpr int kDeflateLevel = 4;
constexpr hsize_t kNumericChunkRows = 1024;
constexpr hsize_t kMaxImageChunkFrames = 64;
constexpr hsize_t kImageChunkBytes = 2u << 20;

void SilenceHdf5() { H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr); }

/// Owns one HDF5 identifier of any kind.
class H5Id {
 public:
  H5Id() = default;
  explicit H5Id(hid_t id) : id_(id) {}
  ~H5Id() { reset(); }
  H5Id(H5Id&& o) noexcept : id_(o.id_) { o.id_ = -1; }
  H5Id& operator=(H5Id&& o) noexcept {
    if (this != &o) {
      reset();
      id_ = o.id_;
      o.id_ = -1;
    }
    return *this;
  }
  H5Id(const H5Id&) = delete;
  H5Id& operator=(const H5Id&) = delete;
  hid_t get() const { return id_; }
  bool ok() const { return id_ >= 0; }
  void reset() {
    if (id_ >= 0) H5Idec_ref(id_);
    id_ = -1;
  }
  hid_t release() {
    const hid_t id = id_;
    id_ = -1;
    return id;
  }

 private:
  hid_t id_ = -1;
};

H5Id StringType() {
  H5Id t(H5Tcopy(H5T_C_S1));
  H5Tset_size(t.get(), H5T_VARIABLE);
  H5Tset_cset(t.get(), H5T_CSET_UTF8);
  return t;
}

// ---------------------------------------------------------------- writing helpers

/// Group creation properties without modification times, so the same data gives
/// the same file bytes.
H5Id UntimedGroup() {
  H5Id gcpl(H5Pcreate(H5P_GROUP_CREATE));
  H5Pset_obj_track_times(gcpl.get(), false);
  return gcpl;
}

/// A dataset extendable along its first dimension, written in whole chunks from a
/// row buffer (so no chunk is recompressed).
class RowDataset {
 public:
  RowDataset() = default;
  RowDataset(hid_t loc, const std::string& name, hid_t file_type, hid_t mem_type, size_t elem_bytes,
             std::vector<hsize_t> row_shape, hsize_t chunk_rows, const std::string& file)
      : mem_type_(mem_type),
        row_shape_(std::move(row_shape)),
        chunk_rows_(chunk_rows),
        name_(name),
        file_(file) {
    row_elems_ = 1;
    for (hsize_t d : row_shape_) row_elems_ *= d;
    row_bytes_ = row_elems_ * elem_bytes;
    const int rank = 1 + static_cast<int>(row_shape_.size());
    std::vector<hsize_t> dims(rank, 0), maxd(rank), chunk(rank);
    maxd[0] = H5S_UNLIMITED;
    chunk[0] = chunk_rows_;
    for (int i = 1; i < rank; ++i) dims[i] = maxd[i] = chunk[i] = row_shape_[i - 1];
    H5Id space(H5Screate_simple(rank, dims.data(), maxd.data()));
    H5Id dcpl(H5Pcreate(H5P_DATASET_CREATE));
    H5Id dapl(H5Pcreate(H5P_DATASET_ACCESS));
    bool ok =
        space.ok() && dcpl.ok() && dapl.ok() && H5Pset_chunk(dcpl.get(), rank, chunk.data()) >= 0 &&
        H5Pset_obj_track_times(dcpl.get(), false) >= 0 &&  // reproducible bytes
        H5Pset_fletcher32(dcpl.get()) >= 0 && H5Pset_deflate(dcpl.get(), kDeflateLevel) >= 0 &&
        H5Pset_chunk_cache(dapl.get(), 521, 8u << 20, 1.0) >= 0;
    if (ok) {
      ds_ = H5Id(H5Dcreate2(loc, name.c_str(), file_type, space.get(), H5P_DEFAULT, dcpl.get(),
                            dapl.get()));
      ok = ds_.ok();
    }
    CWP_THROW_IF(!ok, file_, ": cannot create HDF5 dataset ", name_);
    buffer_.reserve(chunk_rows_ * row_bytes_);
  }

  void Append(const void* rows, hsize_t count = 1) {
    const auto* p = static_cast<const unsigned char*>(rows);
    for (hsize_t r = 0; r < count; ++r) {
      buffer_.insert(buffer_.end(), p + r * row_bytes_, p + (r + 1) * row_bytes_);
      if (buffer_.size() >= chunk_rows_ * row_bytes_) Flush();
    }
  }

  void Flush() {
    if (buffer_.empty()) return;
    const hsize_t n = buffer_.size() / row_bytes_;
    const int rank = 1 + static_cast<int>(row_shape_.size());
    std::vector<hsize_t> newd(rank), start(rank, 0), count(rank);
    newd[0] = rows_ + n;
    start[0] = rows_;
    count[0] = n;
    for (int i = 1; i < rank; ++i) newd[i] = count[i] = row_shape_[i - 1];
    bool ok = H5Dset_extent(ds_.get(), newd.data()) >= 0;
    if (ok) {
      H5Id fs(H5Dget_space(ds_.get()));
      H5Id ms(H5Screate_simple(rank, count.data(), nullptr));
      ok = fs.ok() && ms.ok() &&
           H5Sselect_hyperslab(fs.get(), H5S_SELECT_SET, start.data(), nullptr, count.data(),
                               nullptr) >= 0 &&
           H5Dwrite(ds_.get(), mem_type_, ms.get(), fs.get(), H5P_DEFAULT, buffer_.data()) >= 0;
    }
    CWP_THROW_IF(!ok, file_, ": cannot write HDF5 dataset ", name_, " (disk full?)");
    rows_ += n;
    buffer_.clear();
  }

  hsize_t rows() const { return rows_ + buffer_.size() / row_bytes_; }
  void Close() { ds_.reset(); }

 private:
  H5Id ds_;
  hid_t mem_type_ = -1;
  std::vector<hsize_t> row_shape_;
  hsize_t chunk_rows_ = 1;
  hsize_t row_elems_ = 1;
  size_t row_bytes_ = 1;
  hsize_t rows_ = 0;
  std::vector<unsigned char> buffer_;
  std::string name_, file_;
};

void WriteStringAttr(hid_t loc, const char* name, const std::string& value,
                     const std::string& file) {
  H5Id type = StringType();
  H5Id space(H5Screate(H5S_SCALAR));
  H5Id attr(H5Acreate2(loc, name, type.get(), space.get(), H5P_DEFAULT, H5P_DEFAULT));
  const char* p = value.c_str();
  CWP_THROW_IF(!attr.ok() || H5Awrite(attr.get(), type.get(), &p) < 0, file,
               ": cannot write HDF5 attribute ", name);
}

template <typename T>
void WriteNumAttr(hid_t loc, const char* name, hid_t file_type, hid_t mem_type,
                  const std::vector<T>& values, bool scalar, const std::string& file) {
  const hsize_t n = values.size();
  H5Id space(scalar ? H5Screate(H5S_SCALAR) : H5Screate_simple(1, &n, nullptr));
  H5Id attr(H5Acreate2(loc, name, file_type, space.get(), H5P_DEFAULT, H5P_DEFAULT));
  CWP_THROW_IF(!attr.ok() || H5Awrite(attr.get(), mem_type, values.data()) < 0, file,
               ": cannot write HDF5 attribute ", name);
}

void WriteInt64Attr(hid_t loc, const char* name, std::int64_t v, const std::string& file) {
  WriteNumAttr<std::int64_t>(loc, name, H5T_STD_I64LE, H5T_NATIVE_INT64, {v}, true, file);
}

bool AllFinite(const Eigen::Ref<const Eigen::MatrixXd>& m) { return m.allFinite(); }

// ---------------------------------------------------------------- reading helpers

[[noreturn]] void Fail(const std::string& file, const std::string& what) {
  throw Error(file + ": " + what);
}

bool HasAttr(hid_t loc, const char* name) { return H5Aexists(loc, name) > 0; }

std::string ReadStringAttr(hid_t loc, const char* name, const std::string& file) {
  if (!HasAttr(loc, name)) Fail(file, std::string("missing attribute ") + name);
  H5Id attr(H5Aopen(loc, name, H5P_DEFAULT));
  H5Id type = StringType();
  H5Id space(attr.ok() ? H5Aget_space(attr.get()) : -1);
  if (!attr.ok() || !space.ok() || H5Sget_simple_extent_npoints(space.get()) != 1)
    Fail(file, std::string("attribute ") + name + " is not a single string");
  char* buf = nullptr;
  if (H5Aread(attr.get(), type.get(), &buf) < 0 || buf == nullptr)
    Fail(file, std::string("attribute ") + name + " is not a string or is corrupt");
  std::string s(buf);
  H5free_memory(buf);
  return s;
}

template <typename T>
std::vector<T> ReadNumAttr(hid_t loc, const char* name, hid_t mem_type, const std::string& file) {
  if (!HasAttr(loc, name)) Fail(file, std::string("missing attribute ") + name);
  H5Id attr(H5Aopen(loc, name, H5P_DEFAULT));
  H5Id space(attr.ok() ? H5Aget_space(attr.get()) : -1);
  H5Id type(attr.ok() ? H5Aget_type(attr.get()) : -1);
  if (!attr.ok() || !space.ok() || !type.ok() || H5Tget_class(type.get()) == H5T_STRING)
    Fail(file, std::string("attribute ") + name + " is not numeric");
  const hssize_t n = H5Sget_simple_extent_npoints(space.get());
  if (n < 1) Fail(file, std::string("attribute ") + name + " is empty");
  std::vector<T> v(static_cast<size_t>(n));
  if (H5Aread(attr.get(), mem_type, v.data()) < 0)
    Fail(file, std::string("attribute ") + name + " cannot be read");
  return v;
}

std::int64_t ReadInt64Attr(hid_t loc, const char* name, const std::string& file) {
  const auto v = ReadNumAttr<std::int64_t>(loc, name, H5T_NATIVE_INT64, file);
  if (v.size() != 1) Fail(file, std::string("attribute ") + name + " is not a scalar");
  return v[0];
}

/// Opens dataset `name`, whose shape must be `expected`, after checking that its
/// layout and claimed size are what the file can hold (elements of T).
template <typename T>
H5Id OpenCheckedDataset(hid_t file_id, const std::string& name,
                        const std::vector<hsize_t>& expected, const std::string& file) {
  if (H5Lexists(file_id, name.c_str(), H5P_DEFAULT) <= 0) {
    // H5Lexists on "/a/b" fails when "/a" is missing; report either as missing.
    Fail(file, "missing dataset " + name);
  }
  H5Id ds(H5Dopen2(file_id, name.c_str(), H5P_DEFAULT));
  if (!ds.ok()) Fail(file, "cannot open dataset " + name + " (corrupt file)");
  H5Id space(H5Dget_space(ds.get()));
  const int rank = space.ok() ? H5Sget_simple_extent_ndims(space.get()) : -1;
  std::vector<hsize_t> dims(std::max(rank, 0));
  if (rank >= 0) H5Sget_simple_extent_dims(space.get(), dims.data(), nullptr);
  if (dims != expected) {
    auto fmt = [](const std::vector<hsize_t>& d) {
      std::string s = "(";
      for (size_t i = 0; i < d.size(); ++i) s += (i ? ", " : "") + std::to_string(d[i]);
      return s + ")";
    };
    Fail(file, "inconsistent lengths: dataset " + name + " has shape " + fmt(dims) + ", expected " +
                   fmt(expected));
  }
  // The chunk libhdf5 allocates to read any part of the dataset, and the element
  // it converts from, before the read: a damaged layout message can claim a
  // chunk of gigabytes for a dataset of a few frames.
  {
    H5Id type(H5Dget_type(ds.get()));
    const std::size_t element = type.ok() ? H5Tget_size(type.get()) : 0;
    if (element == 0 || element > kMaxHdf5ElementBytes)
      Fail(file, "dataset " + name + " has elements of " + std::to_string(element) +
                     " bytes (corrupt file)");
    H5Id dcpl(H5Dget_create_plist(ds.get()));
    if (!dcpl.ok()) Fail(file, "cannot read the layout of dataset " + name + " (corrupt file)");
    if (H5Pget_layout(dcpl.get()) == H5D_CHUNKED) {
      std::vector<hsize_t> chunk(std::max(rank, 1));
      if (H5Pget_chunk(dcpl.get(), static_cast<int>(chunk.size()), chunk.data()) != rank)
        Fail(file, "cannot read the chunks of dataset " + name + " (corrupt file)");
      std::uint64_t chunk_bytes = element;
      for (hsize_t c : chunk) {
        if (c == 0 || chunk_bytes > kMaxHdf5ChunkBytes / c) {
          chunk_bytes = kMaxHdf5ChunkBytes + 1;
          break;
        }
        chunk_bytes *= c;
      }
      if (chunk_bytes > kMaxHdf5ChunkBytes)
        Fail(file, "dataset " + name + " claims chunks over " + std::to_string(kMaxHdf5ChunkBytes) +
                       " bytes (corrupt file)");
    }
  }
  // The claimed shape against the bytes the file really holds, before anything
  // is allocated: deflate cannot expand a chunk by more than kMaxCompressionRatio,
  // so a 12 KB file cannot hold 10^9 frames (unwritten chunks store nothing).
  std::vector<std::int64_t> factors;
  for (hsize_t d : expected) factors.push_back(static_cast<std::int64_t>(d));
  factors.push_back(static_cast<std::int64_t>(sizeof(T)));
  const std::int64_t bytes = CheckedProduct(factors, file + ": dataset " + name + " shape");
  hsize_t file_bytes = 0;
  if (H5Fget_filesize(file_id, &file_bytes) < 0) Fail(file, "cannot read the file size");
  // libhdf5 allocates a chunk's stored size to read it: a damaged chunk index
  // claiming 4 GiB in a file of 34 KB made it allocate and clear 4 GiB (found by
  // the fuzzer). Nothing can store more than the file holds.
  const std::uint64_t stored = H5Dget_storage_size(ds.get());
  if (stored > file_bytes)
    Fail(file, "dataset " + name + " claims to store " + std::to_string(stored) +
                   " bytes in a file of " + std::to_string(file_bytes) + " (corrupt file)");
  constexpr std::int64_t kAlwaysAllowed = 64 << 10;  // tiny datasets compress irregularly
  if (bytes > kAlwaysAllowed && static_cast<std::uint64_t>(bytes) / kMaxCompressionRatio > stored)
    Fail(file, "dataset " + name + " claims " + std::to_string(bytes) + " bytes but stores " +
                   std::to_string(stored) + " (the file has " + std::to_string(file_bytes) +
                   "): truncated or corrupt");
  return ds;
}

/// Reads a whole dataset whose shape must be `expected`.
template <typename T>
std::vector<T> ReadDataset(hid_t file_id, const std::string& name, hid_t mem_type,
                           const std::vector<hsize_t>& expected, const std::string& file) {
  const H5Id ds = OpenCheckedDataset<T>(file_id, name, expected, file);
  size_t total = 1;
  for (hsize_t d : expected) total *= static_cast<size_t>(d);
  std::vector<T> out(total);
  if (total > 0 && H5Dread(ds.get(), mem_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, out.data()) < 0)
    Fail(file, "checksum failure or corrupt data in dataset " + name);
  return out;
}

/// Rows start, start + stride, ... (`count` of them) of the (N, h, w) image
/// dataset `ds` (named `name` in messages) as images.
std::vector<GrayImage> ReadImageRows(hid_t ds, hsize_t start_row, hsize_t count, hsize_t stride,
                                     hsize_t h, hsize_t w, const std::string& name,
                                     const std::string& file) {
  const H5Id space(H5Dget_space(ds));
  const hsize_t start[3] = {start_row, 0, 0}, step[3] = {stride, 1, 1}, rows[3] = {count, h, w};
  const hsize_t mem_dims[1] = {count * h * w};
  const H5Id mem(H5Screate_simple(1, mem_dims, nullptr));
  std::vector<std::uint8_t> bytes(static_cast<size_t>(count * h * w));
  if (!space.ok() || !mem.ok() ||
      H5Sselect_hyperslab(space.get(), H5S_SELECT_SET, start, step, rows, nullptr) < 0 ||
      H5Dread(ds, H5T_NATIVE_UINT8, mem.get(), space.get(), H5P_DEFAULT, bytes.data()) < 0)
    Fail(file, "checksum failure or corrupt data in dataset " + name);
  std::vector<GrayImage> out;
  out.reserve(static_cast<size_t>(count));
  const size_t plane = static_cast<size_t>(h * w);
  for (hsize_t i = 0; i < count; ++i) {
    GrayImage g(static_cast<int>(w), static_cast<int>(h));
    std::copy_n(bytes.data() + i * plane, plane, g.pixels.data());
    out.push_back(std::move(g));
  }
  return out;
}

/// The (N, h, w) image dataset `name` read one trajectory at a time (rows
/// [offsets[k], offsets[k+1]) into `images`(k)), so reading holds the frames once
/// plus one trajectory's rows, not twice.
void ReadImagesByTrajectory(hid_t file_id, const std::string& name, hsize_t h, hsize_t w,
                            const std::vector<std::int64_t>& offsets, const std::string& file,
                            const std::function<std::vector<GrayImage>&(size_t)>& images) {
  const hsize_t n = static_cast<hsize_t>(offsets.back());
  const H5Id ds = OpenCheckedDataset<std::uint8_t>(file_id, name, {n, h, w}, file);
  for (size_t k = 0; k + 1 < offsets.size(); ++k)
    images(k) =
        ReadImageRows(ds.get(), static_cast<hsize_t>(offsets[k]),
                      static_cast<hsize_t>(offsets[k + 1] - offsets[k]), 1, h, w, name, file);
}

Eigen::MatrixXd RowsToMatrix(const std::vector<double>& v, long row0, long n, int cols) {
  Eigen::MatrixXd m(n, cols);
  for (long i = 0; i < n; ++i)
    for (int j = 0; j < cols; ++j) m(i, j) = v[static_cast<size_t>((row0 + i) * cols + j)];
  return m;
}

}  // namespace

// ================================================================ data structures

void FlightTrajectory::AddFrame(double t_s, const Eigen::Vector3d& p, const Eigen::Vector3d& v,
                                const Eigen::Vector4d& q_wxyz, const Eigen::Vector3d& cmd,
                                GrayImage image, GrayImage image_full) {
  const long n = t.size();
  t.conservativeResize(n + 1);
  t(n) = t_s;
  auto grow = [n](Eigen::MatrixXd& m, const auto& row, int cols) {
    if (n == 0) m.resize(0, cols);
    m.conservativeResize(n + 1, cols);
    m.row(n) = row.transpose();
  };
  grow(p_WB, p, 3);
  grow(v_WB, v, 3);
  grow(q_WB, q_wxyz, 4);
  grow(v_cmd, cmd, 3);
  if (!image.empty()) images.push_back(std::move(image));
  if (!image_full.empty()) images_full.push_back(std::move(image_full));
}

int FlightDataset::num_frames() const {
  int n = 0;
  for (const auto& tr : trajectories) n += tr.size();
  return n;
}

void FlightDataset::Validate(const std::string& what) const {
  int w = -1, h = -1, wf = -1, hf = -1;
  bool has_img = false, has_full = false;
  for (size_t k = 0; k < trajectories.size(); ++k) {
    const auto& tr = trajectories[k];
    const std::string where = what + ": trajectory " + std::to_string(k) + " ('" + tr.label + "')";
    const long n = tr.t.size();
    CWP_THROW_IF(n < 1, where, " has no frames");
    CWP_THROW_IF(tr.label.empty(), where, " has an empty label");
    CWP_THROW_IF(tr.p_WB.rows() != n || tr.p_WB.cols() != 3 || tr.v_WB.rows() != n ||
                     tr.v_WB.cols() != 3 || tr.q_WB.rows() != n || tr.q_WB.cols() != 4 ||
                     tr.v_cmd.rows() != n || tr.v_cmd.cols() != 3,
                 where, ": inconsistent lengths: ", n, " times but p_WB ", tr.p_WB.rows(), "x",
                 tr.p_WB.cols(), ", v_WB ", tr.v_WB.rows(), "x", tr.v_WB.cols(), ", q_WB ",
                 tr.q_WB.rows(), "x", tr.q_WB.cols(), ", v_cmd ", tr.v_cmd.rows(), "x",
                 tr.v_cmd.cols());
    CWP_THROW_IF(!tr.start.allFinite() || !tr.t.allFinite() || !AllFinite(tr.p_WB) ||
                     !AllFinite(tr.v_WB) || !AllFinite(tr.q_WB) || !AllFinite(tr.v_cmd),
                 where, " has a value that is not finite");
    for (long i = 1; i < n; ++i)
      CWP_THROW_IF(!(tr.t(i) > tr.t(i - 1)), where, ": t does not increase at frame ", i, " (",
                   tr.t(i - 1), " then ", tr.t(i), ")");
    auto check_images = [&](const std::vector<GrayImage>& imgs, bool& has, int& iw, int& ih,
                            const char* kind) {
      if (k == 0) has = !imgs.empty();
      CWP_THROW_IF(has && static_cast<long>(imgs.size()) != n, where, " has ", imgs.size(), " ",
                   kind, " for ", n, " frames");
      CWP_THROW_IF(!has && !imgs.empty(), where, " has ", kind,
                   " but the first trajectory has none");
      for (const auto& im : imgs) {
        CWP_THROW_IF(im.width < 1 || im.height < 1 ||
                         im.pixels.size() != static_cast<size_t>(im.width) * im.height,
                     where, " has a malformed ", kind, " frame (", im.width, "x", im.height, ", ",
                     im.pixels.size(), " bytes)");
        if (iw < 0) {
          iw = im.width;
          ih = im.height;
        }
        CWP_THROW_IF(im.width != iw || im.height != ih, where, ": ", kind, " frame size ", im.width,
                     "x", im.height, " differs from ", iw, "x", ih);
      }
    };
    CWP_THROW_IF(
        !(tr.extra.size() == 0 && extra_columns.empty()) &&
            (tr.extra.rows() != n || tr.extra.cols() != static_cast<long>(extra_columns.size())),
        where, ": extra channels are ", tr.extra.rows(), "x", tr.extra.cols(), " for ", n,
        " frames and ", extra_columns.size(), " columns");
    check_images(tr.images, has_img, w, h, "images");
    check_images(tr.images_full, has_full, wf, hf, "full-resolution images");
  }
  CWP_THROW_IF(r_star && !r_star->allFinite(), what, ": r_star is not finite");
}

// ================================================================ writer

struct FlightDatasetWriter::Impl {
  std::string file;  // PATH.part as a string, for messages
  H5Id h5;
  RowDataset t, p, v, q, cmd;
  std::optional<RowDataset> image, image_full, extra;
  std::vector<std::string> extra_columns;
  std::string events_json;
  int iw = 0, ih = 0, fw = 0, fh = 0;
  bool images_decided = false, has_image = false, has_full = false;

  std::string config_json = "{}";
  std::uint64_t seed = 0;
  std::optional<Eigen::Vector3d> r_star;

  std::vector<std::int64_t> offsets{0};
  std::vector<double> starts;
  std::vector<std::string> labels;
  bool in_trajectory = false;
  long frames = 0, traj_frames = 0;
  double last_t = 0;
  bool broken = false, finished = false;
  std::unique_ptr<FlightJournalWriter> journal;  // crash-proof copy (flight_journal.h)

  void JournalMetadata() {
    if (journal) journal->Metadata(config_json, seed, r_star, extra_columns);
  }
  void CloseAll() {
    t.Close(), p.Close(), v.Close(), q.Close(), cmd.Close();
    extra.reset();
    image.reset();
    image_full.reset();
    h5.reset();
  }
};

std::filesystem::path FlightDatasetWriter::part_path() const { return part_; }

FlightDatasetWriter::FlightDatasetWriter(const std::filesystem::path& path, bool journal)
    : path_(path), impl_(std::make_unique<Impl>()) {
  SilenceHdf5();
  CWP_THROW_IF(path.empty(), "flight dataset output path is empty");
  if (path.has_parent_path()) EnsureDirectory(path.parent_path());
  part_ = CreateUniqueTemp(path);
  impl_->file = part_path().string();
  try {
    if (journal) impl_->journal = std::make_unique<FlightJournalWriter>(FlightJournalPath(path));
    H5Id fapl(H5Pcreate(H5P_FILE_ACCESS));
    H5Pset_libver_bounds(fapl.get(), H5F_LIBVER_V18, H5F_LIBVER_LATEST);
    // The root group without modification times too: the same data, the same bytes.
    H5Id fcpl(H5Pcreate(H5P_FILE_CREATE));
    H5Pset_obj_track_times(fcpl.get(), false);
    impl_->h5 = H5Id(H5Fcreate(impl_->file.c_str(), H5F_ACC_TRUNC, fcpl.get(), fapl.get()));
    CWP_THROW_IF(!impl_->h5.ok(), impl_->file, ": cannot create the HDF5 file");
    const hid_t f = impl_->h5.get();
    H5Id g(H5Gcreate2(f, "/frames", H5P_DEFAULT, UntimedGroup().get(), H5P_DEFAULT));
    CWP_THROW_IF(!g.ok(), impl_->file, ": cannot create group /frames");
    auto num = [&](const char* name, std::vector<hsize_t> shape) {
      return RowDataset(f, name, H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, sizeof(double),
                        std::move(shape), kNumericChunkRows, impl_->file);
    };
    impl_->t = num("/frames/t", {});
    impl_->p = num("/frames/p_WB", {3});
    impl_->v = num("/frames/v_WB", {3});
    impl_->q = num("/frames/q_WB", {4});
    impl_->cmd = num("/frames/v_cmd", {3});
  } catch (...) {
    impl_->CloseAll();
    std::error_code ec;
    std::filesystem::remove(part_path(), ec);
    throw;
  }
}

FlightDatasetWriter::~FlightDatasetWriter() {
  if (!impl_ || impl_->finished) return;
  impl_->CloseAll();
  std::error_code ec;
  std::filesystem::remove(part_path(), ec);
  // The journal stays when it holds frames: RecoverFlightJournal makes the file.
  if (impl_->journal && impl_->frames == 0) {
    try {
      impl_->journal->Remove();
    } catch (const Error&) {
    }
  }
}

void FlightDatasetWriter::SetMetadata(std::string config_json, std::uint64_t seed,
                                      std::optional<Eigen::Vector3d> r_star) {
  CWP_THROW_IF(r_star && !r_star->allFinite(), impl_->file, ": r_star is not finite");
  impl_->config_json = std::move(config_json);
  impl_->seed = seed;
  impl_->r_star = r_star;
  impl_->JournalMetadata();
}

void FlightDatasetWriter::SetExtraColumns(std::vector<std::string> names) {
  Impl& m = *impl_;
  CWP_THROW_IF(m.frames > 0 || m.in_trajectory || m.extra, m.file,
               ": SetExtraColumns after the first frame");
  if (names.empty()) return;
  for (const auto& n : names) CWP_THROW_IF(n.empty(), m.file, ": an extra column name is empty");
  m.extra.emplace(m.h5.get(), "/frames/extra", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, sizeof(double),
                  std::vector<hsize_t>{static_cast<hsize_t>(names.size())}, kNumericChunkRows,
                  m.file);
  m.extra_columns = std::move(names);
  m.JournalMetadata();
}

void FlightDatasetWriter::SetEvents(std::string events_json) {
  impl_->events_json = std::move(events_json);
  if (impl_->journal) impl_->journal->Events(impl_->events_json);
}

int FlightDatasetWriter::num_trajectories() const { return static_cast<int>(impl_->labels.size()); }
long FlightDatasetWriter::num_frames() const { return impl_->frames; }

void FlightDatasetWriter::BeginTrajectory(const std::string& label, const Eigen::Vector3d& start) {
  Impl& m = *impl_;
  CWP_THROW_IF(m.finished || m.broken, m.file, ": writer is finished or failed");
  CWP_THROW_IF(m.in_trajectory, m.file, ": BeginTrajectory('", label, "') before EndTrajectory");
  CWP_THROW_IF(label.empty(), m.file, ": trajectory label is empty");
  CWP_THROW_IF(!start.allFinite(), m.file, ": trajectory '", label, "' start is not finite");
  m.in_trajectory = true;
  m.traj_frames = 0;
  m.labels.push_back(label);
  m.starts.insert(m.starts.end(), start.data(), start.data() + 3);
  if (m.journal) m.journal->BeginTrajectory(label, start);
}

void FlightDatasetWriter::AddFrame(double t_s, const Eigen::Vector3d& p, const Eigen::Vector3d& v,
                                   const Eigen::Vector4d& q_wxyz, const Eigen::Vector3d& cmd,
                                   const GrayImage& image, const GrayImage& image_full,
                                   const std::vector<double>& extra) {
  Impl& m = *impl_;
  CWP_THROW_IF(extra.size() != m.extra_columns.size(), m.file, ": frame has ", extra.size(),
               " extra values for ", m.extra_columns.size(), " extra columns");
  CWP_THROW_IF(!m.in_trajectory, m.file, ": AddFrame outside BeginTrajectory/EndTrajectory");
  const std::string& label = m.labels.back();
  CWP_THROW_IF(!std::isfinite(t_s) || !p.allFinite() || !v.allFinite() || !q_wxyz.allFinite() ||
                   !cmd.allFinite(),
               m.file, ": trajectory '", label, "' frame ", m.traj_frames,
               " has a value that is not finite");
  CWP_THROW_IF(m.traj_frames > 0 && !(t_s > m.last_t), m.file, ": trajectory '", label,
               "': t does not increase at frame ", m.traj_frames, " (", m.last_t, " then ", t_s,
               ")");
  auto check = [&](const GrayImage& im, const char* kind) {
    CWP_THROW_IF(!im.empty() && (im.width < 1 || im.height < 1 ||
                                 im.pixels.size() != static_cast<size_t>(im.width) * im.height),
                 m.file, ": malformed ", kind, " (", im.width, "x", im.height, ", ",
                 im.pixels.size(), " bytes)");
  };
  check(image, "image");
  check(image_full, "full-resolution image");
  if (!m.images_decided) {
    m.images_decided = true;
    auto create = [&](const GrayImage& im, const char* name, std::optional<RowDataset>& ds, int& w,
                      int& h) {
      if (im.empty()) return false;
      w = im.width;
      h = im.height;
      const hsize_t bytes = static_cast<hsize_t>(w) * h;
      const hsize_t chunk = std::clamp<hsize_t>(kImageChunkBytes / bytes, 1, kMaxImageChunkFrames);
      ds.emplace(m.h5.get(), name, H5T_STD_U8LE, H5T_NATIVE_UINT8, 1,
                 std::vector<hsize_t>{static_cast<hsize_t>(h), static_cast<hsize_t>(w)}, chunk,
                 m.file);
      return true;
    };
    try {
      m.has_image = create(image, "/frames/image", m.image, m.iw, m.ih);
      m.has_full = create(image_full, "/frames/image_full", m.image_full, m.fw, m.fh);
    } catch (...) {
      m.broken = true;
      throw;
    }
  }
  auto match = [&](const GrayImage& im, bool has, int w, int h, const char* kind) {
    CWP_THROW_IF(has && im.empty(), m.file, ": trajectory '", label, "' frame ", m.traj_frames,
                 " has no ", kind, " but the dataset stores them");
    CWP_THROW_IF(!has && !im.empty(), m.file, ": trajectory '", label, "' frame ", m.traj_frames,
                 " has a ", kind, " but the first frame had none");
    CWP_THROW_IF(has && (im.width != w || im.height != h), m.file, ": trajectory '", label,
                 "' frame ", m.traj_frames, ": ", kind, " size ", im.width, "x", im.height,
                 " differs from ", w, "x", h);
  };
  match(image, m.has_image, m.iw, m.ih, "image");
  match(image_full, m.has_full, m.fw, m.fh, "full-resolution image");
  try {
    m.t.Append(&t_s);
    m.p.Append(p.data());
    m.v.Append(v.data());
    m.q.Append(q_wxyz.data());
    m.cmd.Append(cmd.data());
    if (m.extra) m.extra->Append(extra.data());
    if (m.has_image) m.image->Append(image.pixels.data());
    if (m.has_full) m.image_full->Append(image_full.pixels.data());
    if (m.journal) m.journal->Frame(t_s, p, v, q_wxyz, cmd, image, image_full, extra);
  } catch (...) {
    m.broken = true;
    throw;
  }
  m.last_t = t_s;
  ++m.traj_frames;
  ++m.frames;
}

void FlightDatasetWriter::EndTrajectory() {
  Impl& m = *impl_;
  CWP_THROW_IF(!m.in_trajectory, m.file, ": EndTrajectory without BeginTrajectory");
  CWP_THROW_IF(m.traj_frames < 1, m.file, ": trajectory '", m.labels.back(), "' has no frames");
  m.in_trajectory = false;
  m.offsets.push_back(m.frames);
  if (m.journal) m.journal->EndTrajectory();
}

void FlightDatasetWriter::AddTrajectory(const FlightTrajectory& tr) {
  FlightDataset one;
  one.trajectories.push_back(tr);  // cheap enough relative to compression; keeps one check
  one.extra_columns = impl_->extra_columns;
  one.Validate(impl_->file);
  CWP_THROW_IF(tr.extra.cols() != static_cast<long>(impl_->extra_columns.size()) ||
                   (tr.extra.size() > 0 && tr.extra.rows() != tr.size()),
               impl_->file, ": trajectory '", tr.label, "' has ", tr.extra.cols(),
               " extra channels, the writer ", impl_->extra_columns.size());
  BeginTrajectory(tr.label, tr.start);
  std::vector<double> extra(impl_->extra_columns.size());
  for (int i = 0; i < tr.size(); ++i) {
    for (size_t k = 0; k < extra.size(); ++k) extra[k] = tr.extra(i, static_cast<long>(k));
    AddFrame(tr.t(i), tr.p_WB.row(i).transpose(), tr.v_WB.row(i).transpose(),
             tr.q_WB.row(i).transpose(), tr.v_cmd.row(i).transpose(),
             tr.images.empty() ? GrayImage{} : tr.images[i],
             tr.images_full.empty() ? GrayImage{} : tr.images_full[i], extra);
  }
  EndTrajectory();
}

void FlightDatasetWriter::Finish() {
  Impl& m = *impl_;
  CWP_THROW_IF(m.finished, m.file, ": Finish called twice");
  CWP_THROW_IF(m.broken, m.file, ": an earlier write failed; the dataset is incomplete");
  CWP_THROW_IF(m.in_trajectory, m.file, ": Finish inside trajectory '", m.labels.back(), "'");
  try {
    const hid_t f = m.h5.get();
    m.t.Flush(), m.p.Flush(), m.v.Flush(), m.q.Flush(), m.cmd.Flush();
    if (m.extra) {
      m.extra->Flush();
      H5Id ds(H5Dopen2(f, "/frames/extra", H5P_DEFAULT));
      CWP_THROW_IF(!ds.ok(), m.file, ": cannot reopen /frames/extra");
      WriteStringAttr(ds.get(), "columns", nlohmann::json(m.extra_columns).dump(), m.file);
    }
    if (!m.events_json.empty()) WriteStringAttr(f, "events", m.events_json, m.file);
    if (m.image) m.image->Flush();
    if (m.image_full) m.image_full->Flush();
    {
      H5Id g(H5Gcreate2(f, "/trajectories", H5P_DEFAULT, UntimedGroup().get(), H5P_DEFAULT));
      CWP_THROW_IF(!g.ok(), m.file, ": cannot create group /trajectories");
      RowDataset off(f, "/trajectories/offset", H5T_STD_I64LE, H5T_NATIVE_INT64,
                     sizeof(std::int64_t), {}, std::max<hsize_t>(1, m.offsets.size()), m.file);
      off.Append(m.offsets.data(), m.offsets.size());
      off.Flush();
      RowDataset st(f, "/trajectories/start", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, sizeof(double),
                    {3}, std::max<hsize_t>(1, m.labels.size()), m.file);
      st.Append(m.starts.data(), m.labels.size());
      st.Flush();
      WriteStringAttr(g.get(), "labels", nlohmann::json(m.labels).dump(), m.file);
    }
    WriteStringAttr(f, "format", kFormatName, m.file);
    WriteInt64Attr(f, "format_version", kFlightDataFormatVersion, m.file);
    WriteStringAttr(f, "config", m.config_json, m.file);
    WriteNumAttr<std::uint64_t>(f, "seed", H5T_STD_U64LE, H5T_NATIVE_UINT64, {m.seed}, true,
                                m.file);
    WriteInt64Attr(f, "num_trajectories", static_cast<std::int64_t>(m.labels.size()), m.file);
    WriteInt64Attr(f, "num_frames", m.frames, m.file);
    if (m.r_star)
      WriteNumAttr<double>(f, "r_star", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE,
                           {m.r_star->x(), m.r_star->y(), m.r_star->z()}, false, m.file);
    WriteInt64Attr(f, "image_width", m.iw, m.file);
    WriteInt64Attr(f, "image_height", m.ih, m.file);
    WriteInt64Attr(f, "full_image_width", m.fw, m.file);
    WriteInt64Attr(f, "full_image_height", m.fh, m.file);
    WriteInt64Attr(f, "complete", 1, m.file);  // last
    m.t.Close(), m.p.Close(), m.v.Close(), m.q.Close(), m.cmd.Close();
    m.extra.reset();
    m.image.reset();
    m.image_full.reset();
    const hid_t fid = m.h5.release();
    CWP_THROW_IF(H5Fclose(fid) < 0, m.file, ": cannot close the HDF5 file (disk full?)");
    SyncFile(part_path());
    RenameDurably(part_path(), path_);
    if (m.journal) m.journal->Remove();  // the HDF5 file is in place
  } catch (...) {
    m.broken = true;
    m.CloseAll();
    std::error_code ec;
    std::filesystem::remove(part_path(), ec);
    m.finished = true;  // nothing left for the destructor
    throw;
  }
  m.finished = true;
}

void WriteFlightDataset(const std::filesystem::path& path, const FlightDataset& data) {
  data.Validate(path.string());
  FlightDatasetWriter w(path);
  w.SetMetadata(data.config_json, data.seed, data.r_star);
  w.SetExtraColumns(data.extra_columns);
  if (!data.events_json.empty()) w.SetEvents(data.events_json);
  for (const auto& tr : data.trajectories) w.AddTrajectory(tr);
  w.Finish();
}

// ================================================================ reader

namespace {

// Opens `path` after checking it is a complete cwp flight dataset of this
// format version.
H5Id OpenFlightFile(const std::filesystem::path& path) {
  SilenceHdf5();
  const std::string file = path.string();
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) Fail(file, "no such file");
  if (!std::filesystem::is_regular_file(path, ec)) Fail(file, "not a regular file");
  if (H5Fis_hdf5(file.c_str()) <= 0) Fail(file, "not an HDF5 file");
  H5Id h5(H5Fopen(file.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT));
  if (!h5.ok()) Fail(file, "cannot open the HDF5 file: truncated or corrupt");
  const hid_t f = h5.get();
  if (!HasAttr(f, "format") || ReadStringAttr(f, "format", file) != kFormatName)
    Fail(file, "not a cwp flight dataset (no format attribute 'cwp-flightdata')");
  if (!HasAttr(f, "complete") || ReadInt64Attr(f, "complete", file) != 1)
    Fail(file, "incomplete dataset: the collection was interrupted");
  const std::int64_t version = ReadInt64Attr(f, "format_version", file);
  if (version != kFlightDataFormatVersion)
    Fail(file, "unsupported format version " + std::to_string(version) + " (this build reads " +
                   std::to_string(kFlightDataFormatVersion) + ")");
  return h5;
}

// The file's counts and image sizes, each checked against the input limits.
struct FlightHeader {
  std::int64_t T = 0, N = 0, iw = 0, ih = 0, fw = 0, fh = 0;
};

// The root attributes: config (a JSON object), seed, r_star into `data`; the
// counts and image sizes returned.
FlightHeader ReadFlightHeader(hid_t f, const std::string& file, FlightDataset& data) {
  data.config_json = ReadStringAttr(f, "config", file);
  // Readers of the dataset parse this again; check it once, strictly, here.
  if (!ParseJsonStrict(data.config_json, file + ": attribute config").is_object())
    Fail(file, "attribute config is not a JSON object");
  {
    const auto s = ReadNumAttr<std::uint64_t>(f, "seed", H5T_NATIVE_UINT64, file);
    if (s.size() != 1) Fail(file, "attribute seed is not a scalar");
    data.seed = s[0];
  }
  if (HasAttr(f, "r_star")) {
    const auto r = ReadNumAttr<double>(f, "r_star", H5T_NATIVE_DOUBLE, file);
    if (r.size() != 3) Fail(file, "attribute r_star does not have 3 values");
    data.r_star = Eigen::Vector3d(r[0], r[1], r[2]);
  }
  FlightHeader h;
  const std::int64_t T = h.T = ReadInt64Attr(f, "num_trajectories", file);
  const std::int64_t N = h.N = ReadInt64Attr(f, "num_frames", file);
  if (T < 0 || N < 0) Fail(file, "inconsistent lengths: negative trajectory or frame count");
  if (N > kMaxFrames || T > kMaxTrajectories)
    Fail(file, "num_frames " + std::to_string(N) + " or num_trajectories " + std::to_string(T) +
                   " exceeds the limit of " + std::to_string(kMaxFrames) + " frames and " +
                   std::to_string(kMaxTrajectories) + " trajectories");
  const std::int64_t iw = h.iw = ReadInt64Attr(f, "image_width", file);
  const std::int64_t ih = h.ih = ReadInt64Attr(f, "image_height", file);
  const std::int64_t fw = h.fw = ReadInt64Attr(f, "full_image_width", file);
  const std::int64_t fh = h.fh = ReadInt64Attr(f, "full_image_height", file);
  if (iw < 0 || ih < 0 || fw < 0 || fh < 0 || (iw == 0) != (ih == 0) || (fw == 0) != (fh == 0))
    Fail(file, "inconsistent image size attributes");
  for (const std::int64_t side : {iw, ih, fw, fh})
    if (side > kMaxImageSide)
      Fail(file, "image size " + std::to_string(iw) + "x" + std::to_string(ih) + " / full " +
                     std::to_string(fw) + "x" + std::to_string(fh) + " exceeds the limit of " +
                     std::to_string(kMaxImageSide) + " px a side");

  return h;
}

// /trajectories' labels (a JSON string array), one per trajectory.
std::vector<std::string> ReadTrajectoryLabels(hid_t f, const std::string& file, std::int64_t T) {
  std::vector<std::string> labels;
  {
    H5Id g(H5Gopen2(f, "/trajectories", H5P_DEFAULT));
    if (!g.ok()) Fail(file, "missing group /trajectories");
    try {
      labels =
          ParseJsonStrict(ReadStringAttr(g.get(), "labels", file), file + ": /trajectories labels")
              .get<std::vector<std::string>>();
    } catch (const nlohmann::json::exception& e) {
      Fail(file,
           std::string("attribute /trajectories labels is not a JSON string array: ") + e.what());
    }
  }
  if (static_cast<std::int64_t>(labels.size()) != T)
    Fail(file, "inconsistent lengths: " + std::to_string(labels.size()) + " labels for " +
                   std::to_string(T) + " trajectories");
  return labels;
}

// /frames/extra (N x columns) and its column names into data.extra_columns;
// empty when the file has none.
std::vector<double> ReadExtraColumns(hid_t f, const std::string& file, hsize_t n,
                                     FlightDataset& data) {
  std::vector<double> extra;
  if (H5Lexists(f, "/frames/extra", H5P_DEFAULT) > 0) {
    H5Id ds(H5Dopen2(f, "/frames/extra", H5P_DEFAULT));
    if (!ds.ok() || !HasAttr(ds.get(), "columns"))
      Fail(file, "/frames/extra has no columns attribute");
    try {
      data.extra_columns = ParseJsonStrict(ReadStringAttr(ds.get(), "columns", file),
                                           file + ": /frames/extra columns")
                               .get<std::vector<std::string>>();
    } catch (const nlohmann::json::exception& e) {
      Fail(file,
           std::string("attribute /frames/extra columns is not a JSON string array: ") + e.what());
    }
    if (data.extra_columns.empty()) Fail(file, "/frames/extra has no columns");
    if (static_cast<std::int64_t>(data.extra_columns.size()) > kMaxExtraColumns)
      Fail(file, "/frames/extra has " + std::to_string(data.extra_columns.size()) +
                     " columns, more than the limit of " + std::to_string(kMaxExtraColumns));
    extra = ReadDataset<double>(f, "/frames/extra", H5T_NATIVE_DOUBLE,
                                {n, static_cast<hsize_t>(data.extra_columns.size())}, file);
  }
  return extra;
}

// /trajectories/offset, checked to cut the N frames into T non-empty trajectories.
std::vector<std::int64_t> ReadOffsets(hid_t f, const std::string& file, const FlightHeader& hd) {
  std::vector<std::int64_t> offsets = ReadDataset<std::int64_t>(
      f, "/trajectories/offset", H5T_NATIVE_INT64, {static_cast<hsize_t>(hd.T) + 1}, file);
  if (offsets[0] != 0 || offsets[hd.T] != hd.N)
    Fail(file, "inconsistent lengths: trajectory offsets do not span the " + std::to_string(hd.N) +
                   " frames");
  for (std::int64_t k = 0; k < hd.T; ++k)
    if (offsets[k + 1] <= offsets[k])
      Fail(file, "inconsistent lengths: trajectory " + std::to_string(k) + " has no frames");
  return offsets;
}

// The frames of the file, cut into trajectories at `offsets`.
struct FlightFrames {
  std::vector<std::int64_t> offsets;
  std::vector<double> starts, tt, p, v, q, c, extra;
};

void AssembleTrajectories(const FlightHeader& hd, const std::vector<std::string>& labels,
                          const FlightFrames& fr, FlightDataset& data) {
  const std::int64_t T = hd.T;
  const auto& [offsets, starts, tt, p, v, q, c, extra] = fr;
  data.trajectories.resize(static_cast<size_t>(T));
  for (std::int64_t k = 0; k < T; ++k) {
    FlightTrajectory& tr = data.trajectories[k];
    const long r0 = offsets[k], len = offsets[k + 1] - offsets[k];
    tr.label = labels[k];
    tr.start = Eigen::Vector3d(starts[3 * k], starts[3 * k + 1], starts[3 * k + 2]);
    tr.t = Eigen::Map<const Eigen::VectorXd>(tt.data() + r0, len);
    tr.p_WB = RowsToMatrix(p, r0, len, 3);
    tr.v_WB = RowsToMatrix(v, r0, len, 3);
    tr.q_WB = RowsToMatrix(q, r0, len, 4);
    tr.v_cmd = RowsToMatrix(c, r0, len, 3);
    if (!extra.empty())
      tr.extra = RowsToMatrix(extra, r0, len, static_cast<int>(data.extra_columns.size()));
  }
}

}  // namespace

FlightDataset ReadFlightDataset(const std::filesystem::path& path, FrameImages images) {
  const H5Id h5 = OpenFlightFile(path);
  const hid_t f = h5.get();
  const std::string file = path.string();
  FlightDataset data;
  const FlightHeader hd = ReadFlightHeader(f, file, data);
  const std::int64_t T = hd.T, N = hd.N;
  const std::vector<std::string> labels = ReadTrajectoryLabels(f, file, T);
  const hsize_t n = static_cast<hsize_t>(N), t = static_cast<hsize_t>(T);
  FlightFrames fr;
  fr.offsets = ReadOffsets(f, file, hd);
  fr.starts = ReadDataset<double>(f, "/trajectories/start", H5T_NATIVE_DOUBLE, {t, 3}, file);
  fr.tt = ReadDataset<double>(f, "/frames/t", H5T_NATIVE_DOUBLE, {n}, file);
  fr.p = ReadDataset<double>(f, "/frames/p_WB", H5T_NATIVE_DOUBLE, {n, 3}, file);
  fr.v = ReadDataset<double>(f, "/frames/v_WB", H5T_NATIVE_DOUBLE, {n, 3}, file);
  fr.q = ReadDataset<double>(f, "/frames/q_WB", H5T_NATIVE_DOUBLE, {n, 4}, file);
  fr.c = ReadDataset<double>(f, "/frames/v_cmd", H5T_NATIVE_DOUBLE, {n, 3}, file);
  fr.extra = ReadExtraColumns(f, file, n, data);
  if (HasAttr(f, "events")) data.events_json = ReadStringAttr(f, "events", file);
  const hsize_t ih = static_cast<hsize_t>(hd.ih), iw = static_cast<hsize_t>(hd.iw),
                fh = static_cast<hsize_t>(hd.fh), fw = static_cast<hsize_t>(hd.fw);
  AssembleTrajectories(hd, labels, fr, data);
  if (images != FrameImages::kNone && iw > 0)
    ReadImagesByTrajectory(
        f, "/frames/image", ih, iw, fr.offsets, file,
        [&](size_t k) -> std::vector<GrayImage>& { return data.trajectories[k].images; });
  if (images == FrameImages::kAll && fw > 0)
    ReadImagesByTrajectory(
        f, "/frames/image_full", fh, fw, fr.offsets, file,
        [&](size_t k) -> std::vector<GrayImage>& { return data.trajectories[k].images_full; });
  data.Validate(file);
  return data;
}

struct FlightFrameReader::Impl {
  std::string file;
  H5Id h5, ds;
  std::vector<std::int64_t> offsets;
  hsize_t h = 0, w = 0;
};

FlightFrameReader::FlightFrameReader(const std::filesystem::path& path)
    : impl_(std::make_shared<Impl>()) {
  Impl& m = *impl_;
  m.file = path.string();
  m.h5 = OpenFlightFile(path);
  FlightDataset header_only;
  const FlightHeader hd = ReadFlightHeader(m.h5.get(), m.file, header_only);
  if (hd.T == 0) Fail(m.file, "no trajectories");
  if (hd.iw == 0) Fail(m.file, "no images (collected with --no-images?)");
  m.offsets = ReadOffsets(m.h5.get(), m.file, hd);
  m.h = static_cast<hsize_t>(hd.ih);
  m.w = static_cast<hsize_t>(hd.iw);
  m.ds = OpenCheckedDataset<std::uint8_t>(m.h5.get(), "/frames/image",
                                          {static_cast<hsize_t>(hd.N), m.h, m.w}, m.file);
}

int FlightFrameReader::num_trajectories() const {
  return static_cast<int>(impl_->offsets.size()) - 1;
}
int FlightFrameReader::width() const { return static_cast<int>(impl_->w); }
int FlightFrameReader::height() const { return static_cast<int>(impl_->h); }

std::vector<GrayImage> FlightFrameReader::Read(int trajectory, int stride) const {
  const Impl& m = *impl_;
  CWP_THROW_IF(trajectory < 0 || trajectory >= num_trajectories(), m.file, ": trajectory ",
               trajectory, " out of range (the file has ", num_trajectories(), ")");
  CWP_THROW_IF(stride < 1, m.file, ": frame stride must be >= 1, got ", stride);
  const std::int64_t begin = m.offsets[trajectory], len = m.offsets[trajectory + 1] - begin;
  const hsize_t count = static_cast<hsize_t>(FramesAtStride(len, stride));
  return ReadImageRows(m.ds.get(), static_cast<hsize_t>(begin), count, static_cast<hsize_t>(stride),
                       m.h, m.w, "/frames/image", m.file);
}

TrajectoryFrames FramesOf(const FlightFrameReader& reader) {
  return [reader](int trajectory, int stride) { return reader.Read(trajectory, stride); };
}

TrajectoryFrames FramesInMemory(const FlightDataset& data) {
  return [&data](int trajectory, int stride) {
    CWP_THROW_IF(trajectory < 0 || trajectory >= static_cast<int>(data.trajectories.size()),
                 "flight dataset: trajectory ", trajectory, " out of range");
    CWP_THROW_IF(stride < 1, "flight dataset: frame stride must be >= 1, got ", stride);
    const FlightTrajectory& tr = data.trajectories[trajectory];
    CWP_THROW_IF(tr.images.empty() && tr.size() > 0, "flight dataset: trajectory ", trajectory,
                 " (", tr.label, ") has no images (collected with --no-images?)");
    std::vector<GrayImage> out;
    for (int i = 0; i < tr.size(); i += stride) out.push_back(tr.images[i]);
    return out;
  };
}

Dataset ToTrajectoryDataset(const FlightDataset& data, std::optional<Eigen::Vector3d> r_star) {
  if (!r_star) r_star = data.r_star;
  CWP_THROW_IF(!r_star, "flight dataset has no r_star; pass the desired position explicitly");
  Dataset out;
  out.n = 3;
  out.m = 3;
  for (const auto& ft : data.trajectories) {
    Trajectory tr;
    tr.label = ft.label;
    tr.t = ft.t;
    tr.x = ft.p_WB.rowwise() - r_star->transpose();
    tr.u = ft.v_cmd;
    out.trajectories.push_back(std::move(tr));
  }
  out.Validate("flight dataset as trajectories");
  return out;
}

}  // namespace cwp
