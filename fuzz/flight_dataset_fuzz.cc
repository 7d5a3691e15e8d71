// libFuzzer target: the HDF5 flight dataset reader (ReadFlightDataset). The
// input bytes are written to a file (in TMPDIR, one per process) that the
// reader opens as a user's DATA.h5. HDF5 itself is not under test (and not
// instrumented): our code is, namely its checks of the header attributes
// (format, version, complete, counts, image sizes, labels JSON), dataset
// shapes, offsets and the assembled trajectories. Every input gives a dataset
// that passes Validate() or a cwp::Error; any other exception or a crash is a
// bug in our code, unless the stack shows it inside libhdf5 (see
// docs/fuzzing.md).
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>

#include "cwp/core/error.h"
#include "cwp/flightdata/flight_dataset.h"

namespace {

const std::string& InputPath() {
  static const std::string path = [] {
    const char* tmp = std::getenv("TMPDIR");
    return std::string(tmp && *tmp ? tmp : "/tmp") + "/cwp_flight_dataset_fuzz_" +
           std::to_string(getpid()) + ".h5";
  }();
  static const bool cleanup = [] {
    std::atexit([] { std::remove(path.c_str()); });
    return true;
  }();
  (void)cleanup;
  return path;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string& path = InputPath();
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (!f) std::abort();
  if (size > 0 && std::fwrite(data, 1, size, f) != size) std::abort();
  std::fclose(f);
  try {
    const cwp::FlightDataset d = cwp::ReadFlightDataset(path, cwp::FrameImages::kAll);
    d.Validate(path);  // what the reader returns is valid
  } catch (const cwp::Error&) {
  }
  return 0;
}
