#pragma once
// JSON forms of D-learning's options and iteration records (learn.json) and of a
// closed-loop summary, and the progress line of an iteration. The options are
// declared once each (core/options_table.h).
#include <nlohmann/json.hpp>
#include <string>

#include "cwp/core/options_table.h"
#include "cwp/dlearning/d_learning.h"
#include "cwp/lyapunov/lyapunov_json.h"
#include "cwp/systems/system.h"

namespace cwp {

nlohmann::json ToJson(const IterationRecord& r);
/// The networks, the policy evaluation (nested as "evaluation"), policy
/// improvement, the behaviour clone and Algorithm 1's loop.
const OptionsTable<DLearningOptions>& DLearningOptionsTable();
/// The online experiment's starts and rollouts (sample_period and horizon are
/// its rollout's).
const OptionsTable<OnlineOptions>& OnlineOptionsTable();

/// DLearningOptionsTable().Write(o).
nlohmann::json ToJson(const DLearningOptions& o);
nlohmann::json ToJson(const ClosedLoopSummary& s);
/// One progress line for an iteration of Algorithm 1.
std::string ProgressLine(const IterationRecord& r, int max_iterations, double elapsed_s);

}  // namespace cwp
