#pragma once
// JSON forms of D-learning's options and iteration records (learn.json) and of a
// closed-loop summary, and the progress line of an iteration.
#include <nlohmann/json.hpp>
#include <string>

#include "cwp/dlearning/d_learning.h"
#include "cwp/lyapunov/lyapunov_json.h"
#include "cwp/systems/system.h"

namespace cwp {

nlohmann::json ToJson(const IterationRecord& r);
nlohmann::json ToJson(const DLearningOptions& o);
nlohmann::json ToJson(const ClosedLoopSummary& s);
/// One progress line for an iteration of Algorithm 1.
std::string ProgressLine(const IterationRecord& r, int max_iterations, double elapsed_s);

}  // namespace cwp
