// libFuzzer target: the Tello's H.264 framing (H264Framer) without the decoder,
// so that the buffering of untrusted datagrams runs at the speed of our code
// alone (h264_datagram adds libavcodec and runs about 100 times slower). The
// first two bytes choose the datagram size (1-64) and the unit cap (datagram
// size times 1-16), so the cap is reached often; the rest is a sequence of
// datagrams, each a 1-byte length and its bytes. Every byte pushed must come out
// exactly once: in a completed unit, in a dropped one, or still pending at the
// end, and each completed unit must equal the bytes a reference framing in this
// file assembled for it.
#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <vector>

#include "cwp/tello/h264_framer.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 2) return 0;
  const std::size_t max_datagram = 1 + data[0] % 64;
  const std::size_t cap = max_datagram * (1 + data[1] % 16);
  const std::size_t padding = 8;
  cwp::H264Framer framer(max_datagram, cap, padding);
  // Reference: the unit so far, and whether the current unit is being dropped.
  std::vector<std::uint8_t> ref;
  bool dropping = false;
  long out_bytes = 0, dropped = 0, units = 0, oversized = 0;
  std::size_t pos = 2;
  while (pos < size) {
    const std::size_t n = std::min<std::size_t>(data[pos], size - pos - 1);
    const std::uint8_t* d = data + pos + 1;
    pos += 1 + n;
    const bool ends = n < max_datagram;
    bool expect_unit = false;
    if (dropping) {
      dropped += static_cast<long>(n);
      dropping = !ends;
    } else if (ref.size() + n > cap) {
      ++oversized;
      dropped += static_cast<long>(ref.size() + n);
      ref.clear();
      dropping = !ends;
    } else {
      ref.insert(ref.end(), d, d + n);
      expect_unit = ends && !ref.empty();
    }
    const bool got = framer.Push(d, n);
    if (got != expect_unit) std::abort();
    if (got) {
      if (framer.unit_size() != ref.size() || framer.unit_size() > cap ||
          std::memcmp(framer.unit_data(), ref.data(), ref.size()) != 0)
        std::abort();
      for (std::size_t k = 0; k < padding; ++k)
        if (framer.unit_data()[ref.size() + k] != 0) std::abort();
      out_bytes += static_cast<long>(ref.size());
      ++units;
      ref.clear();
    } else if (ends && !dropping) {
      ref.clear();  // an empty datagram after a unit, or the end of a dropped one
    }
  }
  const cwp::H264FramerStats& s = framer.stats();
  const long pending = static_cast<long>(framer.pending_bytes());
  if (s.units != units || s.oversized != oversized || s.dropped_bytes != dropped ||
      pending != static_cast<long>(ref.size()) || s.bytes != out_bytes + dropped + pending)
    std::abort();
  return 0;
}
