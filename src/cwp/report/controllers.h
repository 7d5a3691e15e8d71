#pragma once
// The one registry of the controllers a run evaluates: their names in configs and
// outputs, their labels in the report and the tables, and how each one flies.
// `cwp run` (stages, evaluation), the report, `cwp tables` and `cwp evaluate`
// read it; adding a controller is one row here.
#include <string>
#include <vector>

namespace cwp {

struct ControllerInfo {
  std::string name;          ///< in configs and outputs, e.g. "td3bc"
  std::string report_label;  ///< in report.html, e.g. "TD3+BC (images)"
  std::string table_label;   ///< in `cwp tables`, e.g. "TD3+BC (alpha 2.5)"
  /// How `cwp evaluate` flies it: "pbvs" (true position), "photometric" (images),
  /// "mlvs" (the encoder's position branch), "dlearning" or "ddpg" (a latent
  /// policy: D-learning's, or an RL actor's).
  std::string flies_as;
  bool learned = false;  ///< a policy trained on the latent data, one per seed
  bool rl = false;       ///< a reinforcement-learning baseline (`cwp train-rl`)
};

/// Every controller, in the order the report and the tables list them.
const std::vector<ControllerInfo>& Controllers();
/// The registry's row of `name`; throws cwp::Error listing the names otherwise.
const ControllerInfo& ControllerNamed(const std::string& name);
/// Whether `name` is a controller of the registry.
bool IsController(const std::string& name);
/// The names of the controllers for which `pick` holds, in registry order.
std::vector<std::string> ControllerNames(bool (*pick)(const ControllerInfo&) = nullptr);
/// The `cwp evaluate --controller` names: pbvs, photometric, mlvs, dlearning
/// (and ddpg, an alias of dlearning for an RL actor).
bool IsEvaluateController(const std::string& name);

}  // namespace cwp
