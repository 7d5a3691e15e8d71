#pragma once
// The Tello's framing of its H.264 video: the drone sends each access unit as
// datagrams of `max_datagram` bytes, the last one shorter (PacketizeH264 in
// h264.h is the sending side). Pure byte handling, no libavcodec, so that the
// buffering of untrusted datagrams can be tested and fuzzed on its own.
#include <cstddef>
#include <cstdint>
#include <vector>

namespace cwp {

struct H264FramerStats {
  long datagrams = 0;      ///< datagrams pushed
  long bytes = 0;          ///< bytes pushed
  long units = 0;          ///< access units completed
  long oversized = 0;      ///< units dropped for growing past max_unit_bytes
  long dropped_bytes = 0;  ///< bytes of the dropped units
};

/// Collects datagrams into access units: a datagram of `max_datagram` bytes (or
/// more) continues the unit, a shorter one ends it. A unit that grows past
/// `max_unit_bytes` is dropped whole: its bytes so far and every datagram up to
/// and including the one that ends it (so the tail of a dropped unit is never
/// handed on as a unit of its own).
class H264Framer {
 public:
  /// `padding_bytes` zero bytes follow every completed unit in memory (libavcodec
  /// may read up to AV_INPUT_BUFFER_PADDING_SIZE past a packet). Throws
  /// cwp::Error unless 1 <= max_datagram <= max_unit_bytes <= 64 MiB.
  explicit H264Framer(std::size_t max_datagram = 1460, std::size_t max_unit_bytes = 4u << 20,
                      std::size_t padding_bytes = 0);
  /// Appends one datagram. Returns true when it completed an access unit, which
  /// unit_data()/unit_size() then hold until the next Push.
  bool Push(const std::uint8_t* data, std::size_t size);
  const std::uint8_t* unit_data() const { return unit_.data(); }
  std::size_t unit_size() const { return complete_size_; }
  /// Bytes of the unit being collected (0 after a completed or dropped unit).
  std::size_t pending_bytes() const { return complete_size_ == 0 ? unit_.size() : 0; }
  const H264FramerStats& stats() const { return stats_; }
  std::size_t max_datagram() const { return max_datagram_; }

 private:
  std::size_t max_datagram_, max_unit_bytes_, padding_bytes_;
  std::vector<std::uint8_t> unit_;
  std::size_t complete_size_ = 0;  // > 0 right after Push completed a unit
  bool discarding_ = false;        // inside a unit that went over the cap
  H264FramerStats stats_;
};

}  // namespace cwp
