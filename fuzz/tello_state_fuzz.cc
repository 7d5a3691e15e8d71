// libFuzzer target: the Tello state packet parser (port 8890), which is total:
// every input gives a state or an error, never an exception or a crash.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string_view>

#include "cwp/tello/tello_protocol.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view packet(reinterpret_cast<const char*>(data), size);
  const cwp::TelloStateParse r = cwp::ParseTelloState(packet);
  // A rejection always says why; an accepted state holds only finite numbers.
  if (r.ok != r.error.empty()) std::abort();
  if (r.ok) {
    const cwp::TelloState& s = r.state;
    if (!s.vg_dm_s.allFinite() || !s.accel_mg.allFinite() || !s.mpry_deg.allFinite() ||
        !s.pad_xyz_cm.allFinite() ||
        !std::isfinite(s.pitch_deg + s.roll_deg + s.yaw_deg + s.h_cm + s.battery_pct))
      std::abort();
    // The emulator's formatter and the velocity conversion take any parsed state.
    if (cwp::FormatTelloState(s).empty()) std::abort();
    if (!cwp::StateVelocityW(s, 3.14159).allFinite()) std::abort();
  }
  return 0;
}
