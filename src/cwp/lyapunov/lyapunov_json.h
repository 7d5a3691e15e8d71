#pragma once
// JSON forms of the Lyapunov program's and the policy evaluation's options and
// summaries (lyapunov.json, the evaluations inside learn.json), and margins.csv.
// The options are declared once each (core/options_table.h): their JSON, their
// range checks (Validate) and their rows in docs/config-reference.md.
#include <filesystem>
#include <nlohmann/json.hpp>

#include "cwp/core/dataset.h"
#include "cwp/core/options_table.h"
#include "cwp/lyapunov/lyapunov_program.h"
#include "cwp/lyapunov/policy_evaluation.h"

namespace cwp {

const OptionsTable<LyapunovOptions>& LyapunovOptionsTable();
/// The Lyapunov options nested as "lyapunov", and the D-function fit's.
const OptionsTable<PolicyEvaluationOptions>& PolicyEvaluationOptionsTable();

/// LyapunovOptionsTable().Write(o).
nlohmann::json ToJson(const LyapunovOptions& o);
/// Every field of the summary except the per-sample margins (see WriteMarginsCsv).
nlohmann::json ToJson(const LyapunovSummary& s);
/// PolicyEvaluationOptionsTable().Write(o).
nlohmann::json ToJson(const PolicyEvaluationOptions& o);
/// The joint policy evaluation: P, Q, R, eta, the fit, held-out evidence, violations.
nlohmann::json ToJson(const PolicyEvaluation& e);
/// traj,sample,t,rate,margin for every constraint of the solve.
void WriteMarginsCsv(const std::filesystem::path& path, const Dataset& data,
                     const LyapunovSummary& s);

}  // namespace cwp
