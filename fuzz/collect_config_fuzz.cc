// libFuzzer target: the JSON collect config (the "collect" section of the
// collect, fly and run configs: scenario, PBVS, vehicle, exploration), read
// the way the CLI reads it: nlohmann's parser, then CollectOptionsFromJson.
// Invalid JSON is a json::exception (parse_error, or out_of_range for a number
// like 1e400), which the CLI's ParseConfig turns into a cwp::Error naming the file;
// a parsed document gives options that pass Validate() or a cwp::Error naming
// the key. Any other exception or a crash is a bug.
#include <cstddef>
#include <cstdint>
#include <nlohmann/json.hpp>

#include "cwp/core/error.h"
#include "cwp/flightdata/collect.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(data, data + size);
  } catch (const nlohmann::json::exception&) {
    return 0;
  }
  cwp::CollectOptions o;
  try {
    o = cwp::CollectOptionsFromJson(j);
  } catch (const cwp::Error&) {
    return 0;
  }
  // What was accepted is valid, and written back the way datasets record it, it
  // reads again (an exception here escapes: libFuzzer reports it as a crash).
  o.Validate();
  cwp::CollectOptionsFromJson(cwp::CollectOptionsToJson(o)).Validate();
  return 0;
}
