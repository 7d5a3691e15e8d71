#include "cwp/flightdata/flight_dataset.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <hdf5.h>
#include <sys/wait.h>
#include <unistd.h>

#include <fstream>
#include <random>

#include "cwp/core/error.h"
#include "cwp/core/test_paths.h"
#include "cwp/core/test_temp.h"

namespace cwp {
namespace {

namespace fs = std::filesystem;

bool TempLeft(const fs::path& target) { return cwp::testing_util::TemporaryLeftBeside(target); }
using ::testing::HasSubstr;

class FlightDatasetTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("cwp_flightdata_test_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  fs::path dir_;
};

GrayImage RandomImage(int w, int h, std::mt19937& rng) {
  GrayImage im(w, h);
  for (auto& p : im.pixels) p = static_cast<std::uint8_t>(rng() & 0xff);
  return im;
}

/// Three trajectories of 70, 5 and 100 frames (image chunks straddle trajectories).
FlightDataset MakeData(bool images, bool full = false) {
  FlightDataset d;
  d.config_json = R"({"collect":{"seed":42},"note":"ünïcode ok"})";
  d.seed = 0xfedcba9876543210ull;
  d.r_star = Eigen::Vector3d(1.5, 0.0, 1.5);
  std::mt19937 rng(7);
  std::normal_distribution<double> n(0, 1);
  const int lens[3] = {70, 5, 100};
  for (int k = 0; k < 3; ++k) {
    FlightTrajectory tr;
    tr.label = "traj_" + std::to_string(k);
    tr.start = Eigen::Vector3d(n(rng), n(rng), n(rng));
    for (int i = 0; i < lens[k]; ++i) {
      Eigen::Vector4d q(n(rng), n(rng), n(rng), n(rng));
      q.normalize();
      tr.AddFrame(i / 30.0 + 1e-3 * k, Eigen::Vector3d(n(rng), n(rng), n(rng)),
                  Eigen::Vector3d(n(rng), n(rng), n(rng)), q,
                  Eigen::Vector3d(n(rng), n(rng), n(rng)),
                  images ? RandomImage(16, 12, rng) : GrayImage{},
                  full ? RandomImage(40, 30, rng) : GrayImage{});
    }
    d.trajectories.push_back(std::move(tr));
  }
  return d;
}

void ExpectSame(const FlightDataset& a, const FlightDataset& b) {
  EXPECT_EQ(a.config_json, b.config_json);
  EXPECT_EQ(a.seed, b.seed);
  ASSERT_EQ(a.r_star.has_value(), b.r_star.has_value());
  if (a.r_star) {
    EXPECT_EQ(*a.r_star, *b.r_star);
  }
  ASSERT_EQ(a.trajectories.size(), b.trajectories.size());
  for (size_t k = 0; k < a.trajectories.size(); ++k) {
    const auto &x = a.trajectories[k], &y = b.trajectories[k];
    EXPECT_EQ(x.label, y.label);
    EXPECT_EQ(x.start, y.start);
    EXPECT_EQ(x.t, y.t);  // exact
    EXPECT_EQ(x.p_WB, y.p_WB);
    EXPECT_EQ(x.v_WB, y.v_WB);
    EXPECT_EQ(x.q_WB, y.q_WB);
    EXPECT_EQ(x.v_cmd, y.v_cmd);
    ASSERT_EQ(x.images.size(), y.images.size());
    for (size_t i = 0; i < x.images.size(); ++i) {
      EXPECT_EQ(x.images[i].width, y.images[i].width);
      EXPECT_EQ(x.images[i].height, y.images[i].height);
      EXPECT_EQ(x.images[i].pixels, y.images[i].pixels);
    }
    ASSERT_EQ(x.images_full.size(), y.images_full.size());
    for (size_t i = 0; i < x.images_full.size(); ++i)
      EXPECT_EQ(x.images_full[i].pixels, y.images_full[i].pixels);
  }
}

std::string ReadError(const fs::path& p) {
  try {
    ReadFlightDataset(p, FrameImages::kAll);
  } catch (const Error& e) {
    return e.what();
  }
  return "no error";
}

/// Opens a file read-write with HDF5 and runs `f` on it.
template <typename F>
void EditHdf5(const fs::path& p, F f) {
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  const hid_t file = H5Fopen(p.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
  ASSERT_GE(file, 0);
  f(file);
  ASSERT_GE(H5Fclose(file), 0);
}

void SetInt64Attr(hid_t file, const char* name, std::int64_t v) {
  const hid_t a = H5Aopen(file, name, H5P_DEFAULT);
  ASSERT_GE(a, 0);
  ASSERT_GE(H5Awrite(a, H5T_NATIVE_INT64, &v), 0);
  H5Aclose(a);
}

TEST_F(FlightDatasetTest, RoundTripIsExactWithImages) {
  const FlightDataset d = MakeData(true, true);
  const fs::path p = dir_ / "sub" / "data.h5";
  WriteFlightDataset(p, d);
  EXPECT_TRUE(fs::exists(p));
  EXPECT_FALSE(TempLeft(p));
  const FlightDataset r = ReadFlightDataset(p, FrameImages::kAll);
  ExpectSame(d, r);
  EXPECT_EQ(r.num_frames(), 175);
  // Numeric-only reading skips the images.
  const FlightDataset n = ReadFlightDataset(p, FrameImages::kNone);
  EXPECT_TRUE(n.trajectories[0].images.empty());
  EXPECT_EQ(n.trajectories[2].p_WB, d.trajectories[2].p_WB);
  // The default reads the learning-resolution frames, not the full-resolution ones.
  const FlightDataset l = ReadFlightDataset(p);
  for (size_t k = 0; k < d.trajectories.size(); ++k) {
    ASSERT_EQ(l.trajectories[k].images.size(), d.trajectories[k].images.size());
    for (size_t i = 0; i < l.trajectories[k].images.size(); ++i)
      EXPECT_EQ(l.trajectories[k].images[i].pixels, d.trajectories[k].images[i].pixels);
    EXPECT_TRUE(l.trajectories[k].images_full.empty());
  }
  EXPECT_FALSE(d.trajectories[0].images_full.empty());
}

TEST_F(FlightDatasetTest, FrameReaderReadsOneTrajectoryAtAStride) {
  const FlightDataset d = MakeData(true, true);
  const fs::path p = dir_ / "frames.h5";
  WriteFlightDataset(p, d);
  const FlightFrameReader reader(p);
  ASSERT_EQ(reader.num_trajectories(), static_cast<int>(d.trajectories.size()));
  EXPECT_EQ(reader.width(), d.trajectories[0].images[0].width);
  EXPECT_EQ(reader.height(), d.trajectories[0].images[0].height);
  const TrajectoryFrames from_file = FramesOf(reader), in_memory = FramesInMemory(d);
  for (int k = 0; k < reader.num_trajectories(); ++k)
    for (int stride : {1, 2, 3, 7, 1000}) {
      const std::vector<GrayImage> a = from_file(k, stride), b = in_memory(k, stride);
      const int n = d.trajectories[k].size();
      ASSERT_EQ(static_cast<int>(a.size()), (n + stride - 1) / stride) << k << " " << stride;
      ASSERT_EQ(a.size(), b.size());
      for (size_t i = 0; i < a.size(); ++i) {
        EXPECT_EQ(a[i].pixels, b[i].pixels) << k << " " << stride << " " << i;
        EXPECT_EQ(a[i].pixels, d.trajectories[k].images[i * stride].pixels);
      }
    }
  // Bad requests and files without frames: one-line errors naming what is wrong.
  auto error = [](auto f) {
    try {
      f();
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(error([&] { reader.Read(3); }).find("trajectory 3 out of range (the file has 3)"),
            std::string::npos);
  EXPECT_NE(error([&] { reader.Read(0, 0); }).find("stride must be >= 1"), std::string::npos);
  EXPECT_NE(error([&] { in_memory(-1, 1); }).find("trajectory -1 out of range"), std::string::npos);
  WriteFlightDataset(dir_ / "numeric.h5", MakeData(false));
  const std::string none = error([&] { FlightFrameReader r(dir_ / "numeric.h5"); });
  EXPECT_NE(none.find("numeric.h5: no images"), std::string::npos) << none;
  WriteFlightDataset(dir_ / "empty.h5", FlightDataset{});
  EXPECT_NE(
      error([&] { FlightFrameReader r(dir_ / "empty.h5"); }).find("empty.h5: no trajectories"),
      std::string::npos);
  EXPECT_NE(error([&] { FlightFrameReader r(dir_ / "absent.h5"); }).find("no such file"),
            std::string::npos);
  const FlightDataset numeric = ReadFlightDataset(dir_ / "numeric.h5");
  EXPECT_NE(error([&] { FramesInMemory(numeric)(0, 1); }).find("has no images"), std::string::npos);
}

TEST_F(FlightDatasetTest, RoundTripWithoutImagesAndEmpty) {
  FlightDataset d = MakeData(false);
  d.r_star.reset();
  WriteFlightDataset(dir_ / "a.h5", d);
  ExpectSame(d, ReadFlightDataset(dir_ / "a.h5", FrameImages::kAll));
  FlightDataset empty;
  WriteFlightDataset(dir_ / "e.h5", empty);
  ExpectSame(empty, ReadFlightDataset(dir_ / "e.h5", FrameImages::kAll));
}

TEST_F(FlightDatasetTest, StreamingWriterMatchesWholeWriter) {
  const FlightDataset d = MakeData(true);
  const fs::path p = dir_ / "s.h5";
  {
    FlightDatasetWriter w(p);
    w.SetMetadata(d.config_json, d.seed, d.r_star);
    for (const auto& tr : d.trajectories) {
      w.BeginTrajectory(tr.label, tr.start);
      for (int i = 0; i < tr.size(); ++i)
        w.AddFrame(tr.t(i), tr.p_WB.row(i).transpose(), tr.v_WB.row(i).transpose(),
                   tr.q_WB.row(i).transpose(), tr.v_cmd.row(i).transpose(), tr.images[i]);
      w.EndTrajectory();
    }
    EXPECT_TRUE(fs::exists(w.part_path()));
    EXPECT_FALSE(fs::exists(p));
    EXPECT_EQ(w.num_frames(), 175);
    w.Finish();
  }
  ExpectSame(d, ReadFlightDataset(p, FrameImages::kAll));
}

TEST_F(FlightDatasetTest, WriterRejectsInconsistentFrames) {
  FlightDatasetWriter w(dir_ / "bad.h5");
  std::mt19937 rng(1);
  const Eigen::Vector3d z = Eigen::Vector3d::Zero();
  const Eigen::Vector4d q(1, 0, 0, 0);
  w.BeginTrajectory("a", z);
  w.AddFrame(0.0, z, z, q, z, RandomImage(8, 8, rng));
  EXPECT_THROW(w.AddFrame(0.1, z, z, q, z, RandomImage(8, 9, rng)), Error);  // size changed
  EXPECT_THROW(w.AddFrame(0.1, z, z, q, z), Error);                          // image missing
  EXPECT_THROW(w.AddFrame(0.0, z, z, q, z, RandomImage(8, 8, rng)), Error);  // t not increasing
  EXPECT_THROW(w.AddFrame(0.2, Eigen::Vector3d(NAN, 0, 0), z, q, z, RandomImage(8, 8, rng)), Error);
  EXPECT_THROW(w.Finish(), Error);  // inside a trajectory
}

TEST_F(FlightDatasetTest, WriterDestroyedWithoutFinishLeavesNothing) {
  const fs::path p = dir_ / "DATA.h5";
  {
    FlightDatasetWriter w(p);
    w.AddTrajectory(MakeData(true).trajectories[0]);
    EXPECT_TRUE(fs::exists(w.part_path()));
  }
  EXPECT_FALSE(fs::exists(p));
  EXPECT_FALSE(TempLeft(p));
}

TEST_F(FlightDatasetTest, CrashedWriterLeavesARefusedPartFile) {
  const fs::path p = dir_ / "DATA.h5";
  const pid_t pid = ::fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    // The child "crashes" in the middle of a collection: no Finish, no destructor.
    auto* w = new FlightDatasetWriter(p);
    const FlightDataset d = MakeData(true);
    w->AddTrajectory(d.trajectories[0]);
    w->AddTrajectory(d.trajectories[2]);
    H5Fflush(H5F_OBJ_ALL, H5F_SCOPE_GLOBAL);  // as much on disk as possible
    ::_exit(0);
  }
  int status = 0;
  ::waitpid(pid, &status, 0);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_FALSE(fs::exists(p));
  fs::path part;
  for (const auto& f : fs::directory_iterator(dir_))
    if (f.path().filename().string().rfind("DATA.h5.tmp.", 0) == 0) part = f.path();
  ASSERT_FALSE(part.empty()) << "the crashed writer's temporary";
  const std::string e = ReadError(part);
  EXPECT_THAT(e, HasSubstr(part.filename().string() + ": "));
  EXPECT_THAT(e, ::testing::AnyOf(HasSubstr("incomplete dataset"), HasSubstr("cannot open"),
                                  HasSubstr("not a cwp flight dataset")));
}

TEST_F(FlightDatasetTest, MissingCompleteAttributeIsRefused) {
  const fs::path p = dir_ / "x.h5";
  WriteFlightDataset(p, MakeData(true));
  EditHdf5(p, [](hid_t f) { ASSERT_GE(H5Adelete(f, "complete"), 0); });
  EXPECT_EQ(ReadError(p), p.string() + ": incomplete dataset: the collection was interrupted");
}

TEST_F(FlightDatasetTest, TruncatedFileIsRefused) {
  const fs::path p = dir_ / "x.h5";
  WriteFlightDataset(p, MakeData(true));
  const auto size = fs::file_size(p);
  for (double frac : {0.01, 0.5, 0.99}) {
    const fs::path q = dir_ / ("t" + std::to_string(frac) + ".h5");
    fs::copy_file(p, q);
    fs::resize_file(q, static_cast<std::uintmax_t>(size * frac));
    const std::string e = ReadError(q);
    EXPECT_THAT(e, HasSubstr(q.string() + ": ")) << frac;
    EXPECT_THAT(e, ::testing::AnyOf(HasSubstr("truncated"), HasSubstr("not an HDF5 file"))) << frac;
    EXPECT_EQ(e.find('\n'), std::string::npos);
  }
}

TEST_F(FlightDatasetTest, FlippedByteInImageDataFailsTheChecksum) {
  const fs::path p = dir_ / "x.h5";
  WriteFlightDataset(p, MakeData(true));
  haddr_t addr = 0;
  hsize_t size = 0;
  EditHdf5(p, [&](hid_t f) {
    const hid_t ds = H5Dopen2(f, "/frames/image", H5P_DEFAULT);
    ASSERT_GE(ds, 0);
    hsize_t offset[3];
    unsigned mask = 0;
    const hid_t space = H5Dget_space(ds);
    hsize_t nchunks = 0;
    ASSERT_GE(H5Dget_num_chunks(ds, space, &nchunks), 0);
    EXPECT_EQ(nchunks, 3u);  // 175 frames, 64 per chunk
    ASSERT_GE(H5Dget_chunk_info(ds, space, 1, offset, &mask, &addr, &size), 0);
    EXPECT_EQ(offset[0], 64u);
    H5Sclose(space);
    H5Dclose(ds);
  });
  ASSERT_GT(size, 16u);
  {
    std::fstream f(p, std::ios::in | std::ios::out | std::ios::binary);
    f.seekg(static_cast<std::streamoff>(addr + size / 2));
    char c = 0;
    f.read(&c, 1);
    c = static_cast<char>(c ^ 0x10);
    f.seekp(static_cast<std::streamoff>(addr + size / 2));
    f.write(&c, 1);
  }
  EXPECT_EQ(ReadError(p),
            p.string() + ": checksum failure or corrupt data in dataset /frames/image");
  // The numeric data alone is still readable.
  EXPECT_NO_THROW(ReadFlightDataset(p, FrameImages::kNone));
}

TEST_F(FlightDatasetTest, OtherBadFilesAreRefusedWithOneLine) {
  EXPECT_EQ(ReadError(dir_ / "none.h5"), (dir_ / "none.h5").string() + ": no such file");
  { std::ofstream(dir_ / "text.h5") << "traj,t,x1\n"; }
  EXPECT_EQ(ReadError(dir_ / "text.h5"), (dir_ / "text.h5").string() + ": not an HDF5 file");

  const fs::path v = dir_ / "v.h5";
  WriteFlightDataset(v, MakeData(false));
  EditHdf5(v, [](hid_t f) { SetInt64Attr(f, "format_version", 2); });
  EXPECT_THAT(ReadError(v), HasSubstr("unsupported format version 2"));

  const fs::path n = dir_ / "n.h5";
  WriteFlightDataset(n, MakeData(false));
  EditHdf5(n, [](hid_t f) { SetInt64Attr(f, "num_frames", 176); });
  EXPECT_THAT(ReadError(n), HasSubstr("inconsistent lengths"));

  const fs::path t = dir_ / "t.h5";
  WriteFlightDataset(t, MakeData(false));
  EditHdf5(t, [](hid_t f) { SetInt64Attr(f, "num_trajectories", 2); });
  EXPECT_THAT(ReadError(t), HasSubstr("inconsistent lengths"));
}

// Makes a small file claim `frames` frames: the count attribute, the last
// trajectory offset and the extent of every /frames dataset (the new chunks are
// never written, so the file stays a few KB).
void ClaimFrames(const fs::path& p, std::int64_t frames) {
  EditHdf5(p, [&](hid_t f) {
    SetInt64Attr(f, "num_frames", frames);
    const hid_t off = H5Dopen2(f, "/trajectories/offset", H5P_DEFAULT);
    ASSERT_GE(off, 0);
    std::int64_t offsets[4] = {0, 0, 0, 0};
    ASSERT_GE(H5Dread(off, H5T_NATIVE_INT64, H5S_ALL, H5S_ALL, H5P_DEFAULT, offsets), 0);
    offsets[3] = frames;
    ASSERT_GE(H5Dwrite(off, H5T_NATIVE_INT64, H5S_ALL, H5S_ALL, H5P_DEFAULT, offsets), 0);
    H5Dclose(off);
    for (const auto& [name, cols] :
         std::vector<std::pair<const char*, hsize_t>>{{"/frames/t", 0},
                                                      {"/frames/p_WB", 3},
                                                      {"/frames/v_WB", 3},
                                                      {"/frames/q_WB", 4},
                                                      {"/frames/v_cmd", 3}}) {
      const hid_t ds = H5Dopen2(f, name, H5P_DEFAULT);
      ASSERT_GE(ds, 0) << name;
      const hsize_t dims[2] = {static_cast<hsize_t>(frames), cols};
      ASSERT_GE(H5Dset_extent(ds, dims), 0) << name;
      H5Dclose(ds);
    }
  });
}

TEST_F(FlightDatasetTest, SmallFileClaimingAFrameCountPastTheCapIsRefused) {
  const fs::path p = dir_ / "claims_1e9.h5";
  WriteFlightDataset(p, MakeData(false));
  ClaimFrames(p, 1'000'000'000);
  EXPECT_LT(fs::file_size(p), 64u << 10);
  EXPECT_EQ(ReadError(p), p.string() +
                              ": num_frames 1000000000 or num_trajectories 3 exceeds the limit of "
                              "100000000 frames and 10000000 trajectories");
}

TEST_F(FlightDatasetTest, SmallFileClaimingMoreFramesThanItStoresIsRefused) {
  const fs::path p = dir_ / "claims_5e6.h5";
  WriteFlightDataset(p, MakeData(false));
  ClaimFrames(p, 5'000'000);
  const auto size = fs::file_size(p);
  EXPECT_LT(size, 64u << 10);
  const std::string e = ReadError(p);
  EXPECT_THAT(e, HasSubstr(p.string() + ": dataset /frames/t claims 40000000 bytes but stores "));
  EXPECT_THAT(e, HasSubstr("(the file has " + std::to_string(size) + "): truncated or corrupt"));
  EXPECT_EQ(e.find('\n'), std::string::npos);
}

// A dataset of a few frames whose layout claims chunks of 72 MiB: libhdf5 would
// allocate and clear a whole chunk to read it (the fuzzer's timeout); the reader
// refuses the layout before reading. /frames/t is replaced by such a dataset
// (unlimited extent, so HDF5 accepts a chunk longer than the data).
TEST_F(FlightDatasetTest, ChunksPastTheCapAreRefusedBeforeTheRead) {
  const fs::path p = dir_ / "huge_chunks.h5";
  const FlightDataset d = MakeData(false);
  WriteFlightDataset(p, d);
  const hsize_t n = static_cast<hsize_t>(d.num_frames());
  EditHdf5(p, [&](hid_t f) {
    ASSERT_GE(H5Ldelete(f, "/frames/t", H5P_DEFAULT), 0);
    const hsize_t dims[1] = {n}, maxdims[1] = {H5S_UNLIMITED}, chunk[1] = {9u << 20};  // x 8 B
    const hid_t space = H5Screate_simple(1, dims, maxdims);
    const hid_t dcpl = H5Pcreate(H5P_DATASET_CREATE);
    ASSERT_GE(H5Pset_chunk(dcpl, 1, chunk), 0);
    const hid_t ds =
        H5Dcreate2(f, "/frames/t", H5T_IEEE_F64LE, space, H5P_DEFAULT, dcpl, H5P_DEFAULT);
    ASSERT_GE(ds, 0);
    H5Dclose(ds);  // nothing written: the chunk is never allocated here
    H5Pclose(dcpl);
    H5Sclose(space);
  });
  EXPECT_EQ(ReadError(p), p.string() + ": dataset /frames/t claims chunks over 67108864 bytes " +
                              "(corrupt file)");
}

// The fuzzer's input (fuzz/libhdf5/chunk_size_4gib.h5): the chunk index of
// /trajectories/offset claims 4294967295 stored bytes in a 34 KB file; libhdf5
// would allocate and clear 4 GiB to read it.
TEST_F(FlightDatasetTest, ADatasetStoringMoreThanTheFileIsRefusedBeforeTheRead) {
  const std::string p =
      std::string(cwp::testing_util::SourceDir()) + "/fuzz/libhdf5/chunk_size_4gib.h5";
  EXPECT_EQ(ReadError(p), p + ": dataset /trajectories/offset claims to store 4294967295 bytes " +
                              "in a file of 34502 (corrupt file)");
}

TEST_F(FlightDatasetTest, ImageSidesPastTheCapAreRefused) {
  const fs::path p = dir_ / "wide.h5";
  WriteFlightDataset(p, MakeData(true));
  EditHdf5(p, [](hid_t f) {
    SetInt64Attr(f, "image_width", 65536);
    SetInt64Attr(f, "image_height", 65537);
  });
  EXPECT_THAT(ReadError(p), HasSubstr(": image size 65536x65537 / full 0x0 exceeds the limit of "
                                      "8192 px a side"));
}

TEST_F(FlightDatasetTest, ToTrajectoryDatasetIsTheFoundationFormat) {
  const FlightDataset d = MakeData(false);
  const Dataset ds = ToTrajectoryDataset(d);
  EXPECT_NO_THROW(ds.Validate());
  EXPECT_EQ(ds.n, 3);
  EXPECT_EQ(ds.m, 3);
  ASSERT_EQ(ds.trajectories.size(), 3u);
  EXPECT_EQ(ds.trajectories[1].label, "traj_1");
  EXPECT_EQ(ds.trajectories[2].x.row(4), d.trajectories[2].p_WB.row(4) - d.r_star->transpose());
  EXPECT_EQ(ds.trajectories[2].u, d.trajectories[2].v_cmd);
  const std::string csv = FormatCsv(ds);
  EXPECT_EQ(csv.substr(0, csv.find('\n')), "traj,t,x1,x2,x3,u1,u2,u3");
  WriteCsv(dir_ / "d.csv", ds);
  EXPECT_EQ(ReadCsv(dir_ / "d.csv").num_samples(), 175);
  FlightDataset no_r = d;
  no_r.r_star.reset();
  EXPECT_THROW(ToTrajectoryDataset(no_r), Error);
  EXPECT_NO_THROW(ToTrajectoryDataset(no_r, Eigen::Vector3d(1, 2, 3)));
}

}  // namespace
}  // namespace cwp
