// libFuzzer target: H.264 packet assembly and decoding (H264Decoder::FeedDatagram), the path
// every video datagram of the Tello takes: datagrams are collected into an
// access unit until a short one ends it, which is then decoded by libavcodec.
// The input is a sequence of datagrams, each a 2-byte little-endian length
// (clamped to what is left) and its bytes, so the fuzzer controls the framing
// (full-size 1460-byte datagrams continue a unit, shorter ones end it) as well
// as the bytes. libavcodec itself is not instrumented; this checks our side:
// buffering, padding, the 4 MiB cap, the counters and the decoded frames.
// Pictures are capped at 128 x 128 pixels (the seeds are 32 x 32 and 96 x 64):
// a mutated SPS otherwise makes libavcodec allocate and clear up to the
// production cap (1920 x 1088) in every input, most of the time at
// about 130 inputs/s. Our code handles a picture of any size the same way.
#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <vector>

#include "cwp/core/image.h"
#include "cwp/tello/h264.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  cwp::H264Decoder decoder(1460, 128 * 128);
  std::vector<cwp::GrayImage> frames;
  std::size_t pos = 0;
  long fed = 0;
  while (pos + 2 <= size) {
    const std::size_t want = data[pos] | (static_cast<std::size_t>(data[pos + 1]) << 8);
    pos += 2;
    const std::size_t n = std::min(want, size - pos);
    decoder.FeedDatagram(data + pos, n, &frames);
    fed += static_cast<long>(n);
    pos += n;
  }
  decoder.Flush(&frames);
  const cwp::H264DecoderStats& s = decoder.stats();
  if (s.bytes != fed || s.frames != static_cast<long>(frames.size()) || s.errors < 0) std::abort();
  for (const cwp::GrayImage& f : frames)
    if (f.width < 1 || f.height < 1 ||
        f.pixels.size() != static_cast<std::size_t>(f.width) * f.height)
      std::abort();
  return 0;
}
