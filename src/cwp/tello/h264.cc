#include "cwp/tello/h264.h"

#include <algorithm>
#include <cstring>
#include <mutex>

extern "C" {
#include <libavcodec/avcodec.h>
#include <libavutil/log.h>
#include <libavutil/opt.h>
}

#include "cwp/core/error.h"

namespace cwp {
namespace {

void QuietLibav() {
  static std::once_flag once;
  std::call_once(once, [] { av_log_set_level(AV_LOG_QUIET); });
}

GrayImage LumaOf(const AVFrame* f) {
  GrayImage im(f->width, f->height);
  for (int y = 0; y < f->height; ++y)
    std::memcpy(&im.pixels[static_cast<size_t>(y) * f->width],
                f->data[0] + static_cast<ptrdiff_t>(y) * f->linesize[0],
                static_cast<size_t>(f->width));
  return im;
}

}  // namespace

struct H264Decoder::Impl {
  const AVCodec* codec = nullptr;
  AVCodecParserContext* parser = nullptr;
  AVCodecContext* ctx = nullptr;
  AVPacket* packet = nullptr;
  AVFrame* frame = nullptr;
  std::vector<std::uint8_t> padded;  // input copy with AV_INPUT_BUFFER_PADDING_SIZE zeros
  H264Framer framer;                 // FeedDatagram's access units
  explicit Impl(std::size_t max_datagram)
      : framer(max_datagram, 4u << 20, AV_INPUT_BUFFER_PADDING_SIZE) {}
  void Decode(AVPacket* pkt, H264DecoderStats* stats, std::vector<GrayImage>* out) {
    if (avcodec_send_packet(ctx, pkt) < 0) {
      ++stats->errors;
      return;
    }
    while (true) {
      const int r = avcodec_receive_frame(ctx, frame);
      if (r == AVERROR(EAGAIN) || r == AVERROR_EOF) break;
      if (r < 0) {
        ++stats->errors;
        break;
      }
      if (frame->decode_error_flags != 0) ++stats->errors;
      out->push_back(LumaOf(frame));
      ++stats->frames;
    }
  }
  ~Impl() {
    if (parser) av_parser_close(parser);
    if (ctx) avcodec_free_context(&ctx);
    if (packet) av_packet_free(&packet);
    if (frame) av_frame_free(&frame);
  }
};

H264Decoder::H264Decoder(std::size_t max_datagram, std::int64_t max_pixels)
    : impl_(std::make_unique<Impl>(max_datagram)) {
  CWP_THROW_IF(max_pixels < 16 * 16 || max_pixels > std::int64_t{8192} * 8192,
               "H.264 decoder: max_pixels must be in [256, 8192^2], got ", max_pixels);
  QuietLibav();
  impl_->codec = avcodec_find_decoder(AV_CODEC_ID_H264);
  CWP_THROW_IF(!impl_->codec, "libavcodec has no H.264 decoder");
  impl_->parser = av_parser_init(AV_CODEC_ID_H264);
  impl_->ctx = avcodec_alloc_context3(impl_->codec);
  impl_->packet = av_packet_alloc();
  impl_->frame = av_frame_alloc();
  CWP_THROW_IF(!impl_->parser || !impl_->ctx || !impl_->packet || !impl_->frame,
               "cannot allocate the H.264 decoder");
  impl_->ctx->thread_count = 1;
  impl_->ctx->flags |= AV_CODEC_FLAG_LOW_DELAY;
  impl_->ctx->max_pixels = max_pixels;
  CWP_THROW_IF(avcodec_open2(impl_->ctx, impl_->codec, nullptr) < 0,
               "cannot open the H.264 decoder");
}

H264Decoder::~H264Decoder() = default;

void H264Decoder::Feed(const std::uint8_t* data, std::size_t size, std::vector<GrayImage>* out) {
  stats_.bytes += static_cast<long>(size);
  Impl& m = *impl_;
  // av_parser_parse2 may read up to AV_INPUT_BUFFER_PADDING_SIZE bytes past the
  // input: parse a zero-padded copy.
  if (data != nullptr) {
    m.padded.assign(data, data + size);
    m.padded.resize(size + AV_INPUT_BUFFER_PADDING_SIZE, 0);
    data = m.padded.data();
  }
  while (size > 0 || data == nullptr) {
    std::uint8_t* pdata = nullptr;
    int psize = 0;
    const int used = av_parser_parse2(m.parser, m.ctx, &pdata, &psize, data, static_cast<int>(size),
                                      AV_NOPTS_VALUE, AV_NOPTS_VALUE, 0);
    if (used < 0) {
      ++stats_.errors;
      return;
    }
    if (psize > 0) {
      m.packet->data = pdata;
      m.packet->size = psize;
      m.Decode(m.packet, &stats_, out);
    }
    if (data == nullptr) break;  // flush call
    data += used;
    size -= static_cast<std::size_t>(used);
  }
}

void H264Decoder::FeedDatagram(const std::uint8_t* data, std::size_t size,
                               std::vector<GrayImage>* out) {
  stats_.bytes += static_cast<long>(size);
  Impl& m = *impl_;
  const long oversized = m.framer.stats().oversized;
  const bool complete = m.framer.Push(data, size);
  stats_.errors += m.framer.stats().oversized - oversized;
  if (!complete) return;
  // The framer keeps AV_INPUT_BUFFER_PADDING_SIZE zeros after the unit; the
  // decoder only reads them, the const_cast is libavcodec's non-const API.
  m.packet->data = const_cast<std::uint8_t*>(m.framer.unit_data());
  m.packet->size = static_cast<int>(m.framer.unit_size());
  m.Decode(m.packet, &stats_, out);
  m.packet->data = nullptr;
  m.packet->size = 0;
}

const H264FramerStats& H264Decoder::framer_stats() const { return impl_->framer.stats(); }

void H264Decoder::Flush(std::vector<GrayImage>* out) {
  Feed(nullptr, 0, out);
  Impl& m = *impl_;
  avcodec_send_packet(m.ctx, nullptr);
  while (avcodec_receive_frame(m.ctx, m.frame) == 0) {
    out->push_back(LumaOf(m.frame));
    ++stats_.frames;
  }
  avcodec_flush_buffers(m.ctx);
}

void H264EncoderOptions::Validate() const {
  CWP_THROW_IF(width < 16 || height < 16 || width % 2 || height % 2,
               "video size must be even and >= 16, got ", width, "x", height);
  CWP_THROW_IF(!(fps > 0 && fps <= 120), "video fps must be in (0, 120], got ", fps);
  CWP_THROW_IF(gop < 1, "video gop must be >= 1, got ", gop);
  CWP_THROW_IF(bitrate_kbps < 50, "video bitrate_kbps must be >= 50, got ", bitrate_kbps);
}

struct H264Encoder::Impl {
  AVCodecContext* ctx = nullptr;
  AVFrame* frame = nullptr;
  AVPacket* packet = nullptr;
  ~Impl() {
    if (ctx) avcodec_free_context(&ctx);
    if (frame) av_frame_free(&frame);
    if (packet) av_packet_free(&packet);
  }
};

H264Encoder::H264Encoder(const H264EncoderOptions& options)
    : impl_(std::make_unique<Impl>()), options_(options) {
  options.Validate();
  QuietLibav();
  const AVCodec* codec = avcodec_find_encoder_by_name("libx264");
  CWP_THROW_IF(!codec, "libavcodec was built without libx264 (Debian's libavcodec59 has it)");
  Impl& m = *impl_;
  m.ctx = avcodec_alloc_context3(codec);
  m.frame = av_frame_alloc();
  m.packet = av_packet_alloc();
  CWP_THROW_IF(!m.ctx || !m.frame || !m.packet, "cannot allocate the H.264 encoder");
  m.ctx->width = options.width;
  m.ctx->height = options.height;
  const int fps = std::max(1, static_cast<int>(std::lround(options.fps)));
  m.ctx->time_base = AVRational{1, fps};
  m.ctx->framerate = AVRational{fps, 1};
  m.ctx->pix_fmt = AV_PIX_FMT_YUV420P;
  m.ctx->gop_size = options.gop;
  m.ctx->max_b_frames = 0;
  m.ctx->bit_rate = static_cast<int64_t>(options.bitrate_kbps) * 1000;
  m.ctx->thread_count = 1;
  av_opt_set(m.ctx->priv_data, "preset", "ultrafast", 0);
  av_opt_set(m.ctx->priv_data, "tune", "zerolatency", 0);
  CWP_THROW_IF(avcodec_open2(m.ctx, codec, nullptr) < 0, "cannot open the libx264 encoder");
  m.frame->format = AV_PIX_FMT_YUV420P;
  m.frame->width = options.width;
  m.frame->height = options.height;
  CWP_THROW_IF(av_frame_get_buffer(m.frame, 0) < 0, "cannot allocate an encoder frame");
}

H264Encoder::~H264Encoder() = default;

std::vector<std::uint8_t> H264Encoder::Encode(const GrayImage& im) {
  CWP_THROW_IF(im.width != options_.width || im.height != options_.height ||
                   im.pixels.size() != static_cast<size_t>(im.width) * im.height,
               "H.264 encoder takes ", options_.width, "x", options_.height, " frames, got ",
               im.width, "x", im.height);
  Impl& m = *impl_;
  CWP_THROW_IF(av_frame_make_writable(m.frame) < 0, "encoder frame is not writable");
  for (int y = 0; y < im.height; ++y)
    std::memcpy(m.frame->data[0] + static_cast<ptrdiff_t>(y) * m.frame->linesize[0],
                &im.pixels[static_cast<size_t>(y) * im.width], static_cast<size_t>(im.width));
  for (int p = 1; p <= 2; ++p)
    for (int y = 0; y < im.height / 2; ++y)
      std::memset(m.frame->data[p] + static_cast<ptrdiff_t>(y) * m.frame->linesize[p], 128,
                  static_cast<size_t>(im.width / 2));
  m.frame->pts = index_++;
  m.frame->pict_type = force_key_ ? AV_PICTURE_TYPE_I : AV_PICTURE_TYPE_NONE;
  m.frame->key_frame = force_key_ ? 1 : 0;
  force_key_ = false;
  CWP_THROW_IF(avcodec_send_frame(m.ctx, m.frame) < 0, "libx264 rejected a frame");
  std::vector<std::uint8_t> out;
  while (avcodec_receive_packet(m.ctx, m.packet) == 0) {
    out.insert(out.end(), m.packet->data, m.packet->data + m.packet->size);
    av_packet_unref(m.packet);
  }
  return out;
}

std::vector<std::vector<std::uint8_t>> PacketizeH264(const std::vector<std::uint8_t>& au,
                                                     std::size_t max_datagram) {
  CWP_THROW_IF(max_datagram < 16, "datagram size must be >= 16, got ", max_datagram);
  std::vector<std::vector<std::uint8_t>> out;
  for (std::size_t i = 0; i < au.size(); i += max_datagram)
    out.emplace_back(au.begin() + static_cast<ptrdiff_t>(i),
                     au.begin() + static_cast<ptrdiff_t>(std::min(au.size(), i + max_datagram)));
  // The receiver ends a unit at a short datagram: a unit that fills its last
  // datagram exactly gets one trailing zero byte (allowed after a NAL unit).
  if (!out.empty() && out.back().size() == max_datagram) out.push_back({0});
  return out;
}

}  // namespace cwp
