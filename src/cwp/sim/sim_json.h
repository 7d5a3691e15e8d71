#pragma once
// JSON forms of the simulator's settings, shared by every output that records
// how it was made (flight datasets, evaluation reports).
#include <nlohmann/json.hpp>

#include "cwp/sim/scenario.h"
#include "cwp/sim/vehicle.h"

namespace cwp {

nlohmann::json ToJson(const ScenarioOptions& s);
nlohmann::json ToJson(const QuadrotorParams& p);
/// Every field, including the seed and the held heading.
nlohmann::json ToJson(const QuadrotorOptions& o);

}  // namespace cwp
