#include "cwp/core/distributed_options.h"

#include <cstdlib>
#include <string>

#include "cwp/core/error.h"

namespace cwp {
namespace {

int ParseInt(const std::string& text, const std::string& what, int lo, int hi) {
  size_t used = 0;
  long v = 0;
  try {
    v = std::stol(text, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  CWP_THROW_IF(used == 0 || used != text.size() || v < lo || v > hi, what,
               " must be an integer in [", lo, ", ", hi, "], got '", text, "'");
  return static_cast<int>(v);
}

}  // namespace

void DistributedOptions::Validate() const {
  CWP_THROW_IF(world_size < 1 || world_size > 4096,
               "distributed: world size must be in [1, 4096], got ", world_size);
  CWP_THROW_IF(rank < 0 || rank >= world_size, "distributed: rank must be in [0, ", world_size,
               "), got ", rank);
  CWP_THROW_IF(!(timeout_s > 0), "distributed: timeout must be positive, got ", timeout_s);
  CWP_THROW_IF(!(silence_s > 0), "distributed: the silence limit must be positive, got ",
               silence_s);
  if (!enabled()) return;
  CWP_THROW_IF(master.empty(), "distributed: a world of ", world_size,
               " processes needs the master's ADDR:PORT (--master or MASTER_ADDR/MASTER_PORT)");
  const size_t colon = master.rfind(':');
  CWP_THROW_IF(colon == std::string::npos || colon == 0,
               "distributed: master must be ADDR:PORT, got '", master, "'");
  ParseInt(master.substr(colon + 1), "distributed: the master's port", 1, 65535);
}

std::string DistributedOptions::host() const { return master.substr(0, master.rfind(':')); }

int DistributedOptions::port() const {
  return ParseInt(master.substr(master.rfind(':') + 1), "distributed: the master's port", 1, 65535);
}

DistributedOptions DistributedOptions::FromEnvironment() {
  DistributedOptions o;
  const char* world = std::getenv("WORLD_SIZE");
  if (!world) return o;
  o.world_size = ParseInt(world, "WORLD_SIZE", 1, 4096);
  const char* rank = std::getenv("RANK");
  o.rank = rank ? ParseInt(rank, "RANK", 0, o.world_size - 1) : 0;
  const char* addr = std::getenv("MASTER_ADDR");
  const char* port = std::getenv("MASTER_PORT");
  if (o.enabled()) {
    CWP_THROW_IF(!addr || !port, "WORLD_SIZE is ", o.world_size,
                 " but MASTER_ADDR or MASTER_PORT is not set");
    ParseInt(port, "MASTER_PORT", 1, 65535);
    o.master = addr;
    o.master += ":";
    o.master += port;
  }
  o.Validate();
  return o;
}

DistributedOptions DistributedOptions::FromFlagsOrEnvironment(int world_size, int rank,
                                                              const std::string& master) {
  DistributedOptions d = FromEnvironment();
  if (world_size > 0) {
    d.world_size = world_size;
    d.rank = rank;
    d.master = master;
  }
  d.Validate();
  return d;
}

}  // namespace cwp
