#pragma once
// H.264 video of the Tello link, through Debian's libavcodec: the
// decoder the flight stack uses on the drone's port-11111 stream, the libx264
// encoder the emulator uses, and the drone's packetization. Frames are gray:
// the luma plane is the image the controllers see (chroma is dropped on
// decoding and written as neutral 128 on encoding). No libav type leaks here.
#include <cstdint>
#include <memory>
#include <vector>

#include "cwp/core/image.h"
#include "cwp/tello/h264_framer.h"

namespace cwp {

/// Counters of one decoder.
struct H264DecoderStats {
  long bytes = 0;   ///< bytes fed
  long frames = 0;  ///< pictures decoded
  long errors = 0;  ///< packets the decoder rejected (missing PPS before the
                    ///< first keyframe, corrupted slices after losses, pictures
                    ///< over max_pixels) and access units over the 4 MiB cap
};

/// Decodes an Annex-B H.264 elementary stream fed in arbitrary pieces (UDP
/// datagrams; some may be lost). Not thread-safe; one per stream.
class H264Decoder {
 public:
  /// `max_datagram`: the framing of FeedDatagram (the drone's 1460 bytes).
  /// `max_pixels`: the largest picture decoded (width x height); libavcodec
  /// refuses a larger one (counted in errors) before allocating for it. The
  /// default admits 1920 x 1088, twice every side of the Tello's 960 x 720.
  /// Throws cwp::Error if libavcodec has no H.264 decoder.
  explicit H264Decoder(std::size_t max_datagram = 1460, std::int64_t max_pixels = 1920 * 1088);
  ~H264Decoder();
  H264Decoder(const H264Decoder&) = delete;
  H264Decoder& operator=(const H264Decoder&) = delete;
  /// Feeds bytes; appends every picture completed by them to `out` (luma plane).
  void Feed(const std::uint8_t* data, std::size_t size, std::vector<GrayImage>* out);
  /// Flushes the frame still held by the parser (end of a stream).
  void Flush(std::vector<GrayImage>* out);
  /// The Tello's framing instead of the parser (H264Framer): datagrams are
  /// collected until one shorter than `max_datagram` ends the access unit, which
  /// is then decoded at once (the parser would wait for the next frame's first
  /// bytes: one frame of latency). A unit that grows past 4 MiB is dropped whole
  /// and counted as an error.
  void FeedDatagram(const std::uint8_t* data, std::size_t size, std::vector<GrayImage>* out);
  const H264DecoderStats& stats() const { return stats_; }
  const H264FramerStats& framer_stats() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  H264DecoderStats stats_;
};

struct H264EncoderOptions {
  int width = 960, height = 720;  ///< [px], even
  double fps = 30.0;
  int gop = 30;             ///< frames between keyframes (SPS/PPS repeated at each)
  int bitrate_kbps = 2000;  ///< target; libx264 ultrafast, zerolatency, no B-frames
  void Validate() const;
};

/// libx264 through libavcodec: one Annex-B access unit per frame, no delay.
class H264Encoder {
 public:
  explicit H264Encoder(const H264EncoderOptions& options);  ///< cwp::Error if no libx264
  ~H264Encoder();
  H264Encoder(const H264Encoder&) = delete;
  H264Encoder& operator=(const H264Encoder&) = delete;
  /// Encodes `frame` (options' size) and returns its bytes.
  std::vector<std::uint8_t> Encode(const GrayImage& frame);
  /// Makes the next frame a keyframe.
  void ForceKeyframe() { force_key_ = true; }

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  H264EncoderOptions options_;
  bool force_key_ = false;
  long index_ = 0;
};

/// The Tello's packetization: an access unit split into datagrams of at most
/// `max_datagram` bytes (the drone uses 1460; the last one of a frame is shorter: a unit
/// that would fill it exactly gets one more datagram holding a zero byte).
std::vector<std::vector<std::uint8_t>> PacketizeH264(const std::vector<std::uint8_t>& access_unit,
                                                     std::size_t max_datagram = 1460);

}  // namespace cwp
