#include "cwp/report/controllers.h"

#include "cwp/core/error.h"

namespace cwp {

const std::vector<ControllerInfo>& Controllers() {
  static const std::vector<ControllerInfo> kControllers = {
      {"dlearning", "D-learning (images)", "**D-learning, images only**", "dlearning", true, false},
      {"clone", "c_0: behaviour clone of the data (images)",
       "c_0: behaviour clone of the data, images only", "dlearning", true, false},
      {"bc", "behaviour cloning (images)", "behaviour cloning (BC)", "ddpg", true, true},
      {"ddpg", "DDPG (images)", "DDPG (offline, same latent data)", "ddpg", true, true},
      {"ddpg_online", "DDPG, online in the simulator (images)",
       "DDPG (online: the logged data + its own flights)", "ddpg", true, true},
      {"td3bc", "TD3+BC (images)", "TD3+BC (alpha 2.5)", "ddpg", true, true},
      {"iql", "IQL (images)", "IQL (expectile 0.7, beta 3)", "ddpg", true, true},
      {"cql", "CQL (images)", "CQL (alpha 10)", "ddpg", true, true},
      {"mlvs", "MLVS (images)", "MLVS on the same encoder", "mlvs", false, false},
      {"pbvs", "PBVS (true position)", "PBVS, true position (the logging controller)", "pbvs",
       false, false},
      {"photometric", "photometric VS (images)", "photometric VS", "photometric", false, false}};
  return kControllers;
}

bool IsController(const std::string& name) {
  for (const auto& c : Controllers())
    if (c.name == name) return true;
  return false;
}

const ControllerInfo& ControllerNamed(const std::string& name) {
  for (const auto& c : Controllers())
    if (c.name == name) return c;
  std::string names;
  for (const auto& c : Controllers()) names += (names.empty() ? "" : ", ") + c.name;
  throw Error(internal::Concat("unknown controller '", name, "' (one of ", names, ")"));
}

std::vector<std::string> ControllerNames(bool (*pick)(const ControllerInfo&)) {
  std::vector<std::string> names;
  for (const auto& c : Controllers())
    if (!pick || pick(c)) names.push_back(c.name);
  return names;
}

bool IsEvaluateController(const std::string& name) {
  return name == "pbvs" || name == "photometric" || name == "mlvs" || name == "dlearning" ||
         name == "ddpg";
}

}  // namespace cwp
