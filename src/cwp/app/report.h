#pragma once
// JSON forms of the summaries, shared by the commands and the reports.
#include <Eigen/Core>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

#include "cwp/dlearning/d_learning.h"
#include "cwp/lyapunov/lyapunov_program.h"
#include "cwp/systems/system.h"

namespace cwp {

nlohmann::json MatrixToJson(const Eigen::MatrixXd& m);  ///< nested list, rows first
/// {"program": "cwp <version>", "command": command}: who wrote an output.
nlohmann::json ProvenanceJson(const std::string& command);
/// A duration for progress lines: "42s", "3m07s", "1h05m"; "?" when unknown.
std::string FormatDuration(double seconds);
/// True when stderr is a terminal (progress bars may then redraw with \r).
bool StderrIsTerminal();
nlohmann::json ToJson(const LyapunovOptions& o);
/// Every field of the summary except the per-sample margins (see WriteMarginsCsv).
nlohmann::json ToJson(const LyapunovSummary& s);
nlohmann::json ToJson(const PolicyEvaluationOptions& o);
/// The joint policy evaluation: P, Q, R, eta, the fit, held-out evidence, violations.
nlohmann::json ToJson(const PolicyEvaluation& e);
nlohmann::json ToJson(const IterationRecord& r);
nlohmann::json ToJson(const DLearningOptions& o);
nlohmann::json ToJson(const ClosedLoopSummary& s);
/// traj,sample,t,rate,margin for every constraint of the solve.
void WriteMarginsCsv(const std::filesystem::path& path, const Dataset& data,
                     const LyapunovSummary& s);
/// Writes `j` (pretty, newline-terminated) atomically.
void WriteJson(const std::filesystem::path& path, const nlohmann::json& j);
/// `j` with the top-level "format" and "schema_version" every JSON output carries,
/// so that a consumer can tell what it reads (docs/schemas/FORMAT.schema.json).
nlohmann::json WithFormat(nlohmann::json j, const std::string& format, int schema_version);
/// One progress line for an iteration of Algorithm 1.
std::string ProgressLine(const IterationRecord& r, int max_iterations, double elapsed_s);

}  // namespace cwp
