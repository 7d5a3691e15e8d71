#include "cwp/tello/h264_framer.h"

#include "cwp/core/error.h"

namespace cwp {

H264Framer::H264Framer(std::size_t max_datagram, std::size_t max_unit_bytes,
                       std::size_t padding_bytes)
    : max_datagram_(max_datagram), max_unit_bytes_(max_unit_bytes), padding_bytes_(padding_bytes) {
  CWP_THROW_IF(max_datagram < 1 || max_datagram > max_unit_bytes,
               "H.264 framing: max_datagram must be in [1, max_unit_bytes], got ", max_datagram);
  CWP_THROW_IF(max_unit_bytes > (64u << 20),
               "H.264 framing: max_unit_bytes must be <= 64 MiB, got ", max_unit_bytes);
  CWP_THROW_IF(padding_bytes > 4096, "H.264 framing: padding_bytes must be <= 4096, got ",
               padding_bytes);
}

bool H264Framer::Push(const std::uint8_t* data, std::size_t size) {
  if (complete_size_ > 0) {  // the previous Push handed out a unit: start a new one
    unit_.clear();
    complete_size_ = 0;
  }
  ++stats_.datagrams;
  stats_.bytes += static_cast<long>(size);
  const bool ends_unit = size < max_datagram_;
  if (discarding_) {
    stats_.dropped_bytes += static_cast<long>(size);
    if (ends_unit) discarding_ = false;
    return false;
  }
  if (size > max_unit_bytes_ - unit_.size()) {  // would pass the cap (no overflow: size() <= cap)
    ++stats_.oversized;
    stats_.dropped_bytes += static_cast<long>(unit_.size() + size);
    unit_.clear();
    discarding_ = !ends_unit;
    return false;
  }
  unit_.insert(unit_.end(), data, data + size);
  if (!ends_unit) return false;
  if (unit_.empty()) return false;  // an empty datagram after a completed unit ends nothing
  complete_size_ = unit_.size();
  unit_.resize(complete_size_ + padding_bytes_, 0);
  ++stats_.units;
  return true;
}

}  // namespace cwp
