// libFuzzer target: the JSON metadata of a trained encoder, encoder.json (read
// by ImageEncoder::Load before the weights) and checkpoint.json (read by
// TrainEncoder to resume), through their torch-free validators. The first
// input byte picks the reader; the rest is the file's text. Every input gives
// validated metadata or a cwp::Error; any other exception or a crash is a bug.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string_view>

#include "cwp/core/error.h"
#include "cwp/vision/encoder_metadata.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 1) return 0;
  const std::string_view text(reinterpret_cast<const char*>(data) + 1, size - 1);
  try {
    if (data[0] & 1) {
      const cwp::EncoderCheckpointMetadata m =
          cwp::ParseEncoderCheckpointMetadata(text, "checkpoint.json", 100000);
      if (m.epoch < 0 || m.history.size() != static_cast<std::size_t>(m.epoch)) std::abort();
    } else {
      const cwp::EncoderMetadata m = cwp::ParseEncoderMetadata(text, "encoder.json");
      m.options.Validate();  // accepted options are valid
    }
  } catch (const cwp::Error&) {
  }
  return 0;
}
