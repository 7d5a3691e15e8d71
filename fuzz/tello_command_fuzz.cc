// libFuzzer target: the text of the Tello command link, both ways: the command
// grammar the emulator accepts (rc stick commands, queries) and the reply
// classification the flight stack applies to what the drone answers. Both are
// total: no exception, no crash, an rc command always within [-100, 100].
#include <array>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string_view>

#include "cwp/tello/tello_protocol.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  const cwp::TelloCommand c = cwp::ParseTelloCommand(text);
  // Invalid commands say why; a malformed rc is still rc (never answered), with
  // its error and zero sticks.
  if (c.kind == cwp::TelloCommand::Kind::kInvalid && c.error.empty()) std::abort();
  if (c.kind != cwp::TelloCommand::Kind::kInvalid && c.kind != cwp::TelloCommand::Kind::kRc &&
      !c.error.empty())
    std::abort();
  if (c.kind == cwp::TelloCommand::Kind::kRc && !c.error.empty() &&
      c.rc != std::array<int, 4>{0, 0, 0, 0})
    std::abort();
  if (c.kind == cwp::TelloCommand::Kind::kRc && c.error.empty()) {
    for (int v : c.rc)
      if (v < -100 || v > 100) std::abort();
    // What the link sends for a parsed rc command parses back to the same values.
    cwp::RcCommand rc;
    rc.v = c.rc;
    const cwp::TelloCommand back = cwp::ParseTelloCommand(rc.ToString());
    if (back.kind != cwp::TelloCommand::Kind::kRc || back.rc != c.rc) std::abort();
  }
  const cwp::TelloReply reply = cwp::ClassifyTelloReply(text);
  if (reply != cwp::TelloReply::kOk && reply != cwp::TelloReply::kError &&
      reply != cwp::TelloReply::kValue && reply != cwp::TelloReply::kInvalid)
    std::abort();
  return 0;
}
