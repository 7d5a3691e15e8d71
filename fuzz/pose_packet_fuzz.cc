// libFuzzer target: the motion-capture pose datagram ("cwp-pose 1 t x y z
// [qw qx qy qz]"), total: a pose with finite values and a unit quaternion, or
// an error message; never an exception or a crash.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string>
#include <string_view>

#include "cwp/tello/pose_source.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  std::string error;
  const auto pose = cwp::ParsePosePacket(text, &error);
  if (!pose) {
    if (error.empty()) std::abort();
    return 0;
  }
  if (!std::isfinite(pose->sender_t_s) || !pose->p_W.allFinite()) std::abort();
  if (pose->q_WB && !(std::abs(pose->q_WB->norm() - 1) < 1e-9)) std::abort();
  return 0;
}
