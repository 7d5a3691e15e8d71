// libFuzzer target: the CSV trajectory reader (ParseCsv, which ReadCsv calls on
// a file's text). Every input gives a valid dataset or a cwp::Error; any other
// exception (uncaught: libFuzzer reports it as a crash) or a crash is a bug.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string>

#include "cwp/core/dataset.h"
#include "cwp/core/error.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  cwp::Dataset d;
  try {
    d = cwp::ParseCsv(text, "fuzz.csv");
  } catch (const cwp::Error&) {
    return 0;
  }
  // What the parser accepts is valid, and it formats and parses back to the same shape.
  d.Validate("fuzz.csv");
  const cwp::Dataset back = cwp::ParseCsv(cwp::FormatCsv(d), "formatted.csv");
  if (back.n != d.n || back.m != d.m || back.has_xdot != d.has_xdot ||
      back.num_samples() != d.num_samples() || back.trajectories.size() != d.trajectories.size())
    std::abort();
  return 0;
}
