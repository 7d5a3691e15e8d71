// Writes the binary seeds of the fuzz corpus with cwp's own writers:
//   corpus/h264_datagram/*: H.264 access units of the emulator's encoder
//     (libx264, small gray frames), split by PacketizeH264 into datagrams and
//     framed the way h264_datagram_fuzz reads them (2-byte length + bytes);
//   corpus/flight_dataset/*: tiny flight datasets from FlightDatasetWriter.
// Usage: make_seeds CORPUS_DIR (e.g. fuzz/corpus). Built only with
// -DCWP_FUZZ_SEED_TOOL=ON; the seeds it wrote are committed.
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "cwp/core/image.h"
#include "cwp/flightdata/flight_dataset.h"
#include "cwp/tello/h264.h"

namespace fs = std::filesystem;

namespace {

void WriteBytes(const fs::path& path, const std::vector<std::uint8_t>& bytes) {
  fs::create_directories(path.parent_path());
  std::ofstream(path, std::ios::binary)
      .write(reinterpret_cast<const char*>(bytes.data()),
             static_cast<std::streamsize>(bytes.size()));
}

// A checkerboard moving with `shift`, plus deterministic noise when `noisy`
// (which makes a keyframe span several datagrams).
cwp::GrayImage Pattern(int w, int h, int shift, bool noisy = false) {
  cwp::GrayImage im(w, h);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const int base = ((x + shift) / 4 + y / 4) % 2 ? 200 : 40;
      const int noise = noisy ? static_cast<int>((x * 2654435761u + y * 40503u) >> 27) : 0;
      im.pixels[static_cast<size_t>(y) * w + x] = static_cast<std::uint8_t>(base + noise);
    }
  return im;
}

// Access units of `frames` frames of w x h, as framed datagrams of max_datagram bytes.
std::vector<std::uint8_t> Stream(int w, int h, int frames, std::size_t max_datagram, bool noisy) {
  cwp::H264EncoderOptions o;
  o.width = w;
  o.height = h;
  o.gop = 30;
  o.bitrate_kbps = 100;
  cwp::H264Encoder encoder(o);
  std::vector<std::uint8_t> out;
  for (int k = 0; k < frames; ++k) {
    for (const auto& d :
         cwp::PacketizeH264(encoder.Encode(Pattern(w, h, k, noisy)), max_datagram)) {
      out.push_back(static_cast<std::uint8_t>(d.size() & 0xff));
      out.push_back(static_cast<std::uint8_t>(d.size() >> 8));
      out.insert(out.end(), d.begin(), d.end());
    }
  }
  return out;
}

void Dataset(const fs::path& path, int trajectories, int frames, int image_w, int image_h,
             bool extra) {
  cwp::FlightDatasetWriter w(path);
  w.SetMetadata(R"({"format":"cwp-flightdata","seeds":"fuzz"})", 7, Eigen::Vector3d(1.5, 0, 1.5));
  if (extra) w.SetExtraColumns({"battery_pct", "rc_b"});
  if (extra) w.SetEvents(R"([{"t":0.5,"what":"hover"}])");
  for (int k = 0; k < trajectories; ++k) {
    w.BeginTrajectory("grid_" + std::to_string(k), Eigen::Vector3d(1.0 + k, 0.2, 1.4));
    for (int i = 0; i < frames; ++i) {
      const double t = i / 30.0;
      std::vector<double> ex;
      if (extra) ex = {87.0 - i, i == 1 ? std::nan("") : 10.0 * i};
      w.AddFrame(t, Eigen::Vector3d(1.0 + k + 0.1 * i, 0.2, 1.4), Eigen::Vector3d(0.1, 0, 0),
                 Eigen::Vector4d(1, 0, 0, 0), Eigen::Vector3d(0.1, 0, 0),
                 image_w > 0 ? Pattern(image_w, image_h, i) : cwp::GrayImage{}, {}, ex);
    }
    w.EndTrajectory();
  }
  w.Finish();
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: make_seeds CORPUS_DIR\n");
    return 2;
  }
  const fs::path dir = argv[1];
  WriteBytes(dir / "h264_datagram" / "keyframe_then_p_32x32", Stream(32, 32, 3, 1460, false));
  // A keyframe larger than one datagram: full 1460-byte datagrams, then a short one.
  WriteBytes(dir / "h264_datagram" / "multi_datagram_96x64", Stream(96, 64, 2, 1460, true));
  Dataset(dir / "flight_dataset" / "numeric_2x3.h5", 2, 3, 0, 0, false);
  Dataset(dir / "flight_dataset" / "images_extra_1x2.h5", 1, 2, 8, 6, true);
  return 0;
}
