#pragma once
// The simulator's settings, each declared once (core/options_table.h): reading
// from JSON with strict checks, the JSON every output records of how it was
// made (flight datasets, evaluation reports), and the documentation table
// (docs/config-reference.md).
#include <nlohmann/json.hpp>

#include "cwp/core/options_table.h"
#include "cwp/sim/scenario.h"
#include "cwp/sim/vehicle.h"

namespace cwp {

/// "preset" ("real" or "sim", applied first) and the box, grid and distances.
const OptionsTable<ScenarioOptions>& ScenarioOptionsTable();
const OptionsTable<PbvsOptions>& PbvsOptionsTable();
/// "name" ("quad450", "tello" or a custom airframe, applied first) and the airframe.
const OptionsTable<QuadrotorParams>& QuadrotorParamsTable();
/// The autopilot's gains, the physics rate and the disturbances.
const OptionsTable<QuadrotorOptions>& QuadrotorOptionsTable();

nlohmann::json ToJson(const ScenarioOptions& s);
nlohmann::json ToJson(const QuadrotorParams& p);
/// Every field, including the seed and the held heading.
nlohmann::json ToJson(const QuadrotorOptions& o);

}  // namespace cwp
