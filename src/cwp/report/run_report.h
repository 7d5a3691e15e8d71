#pragma once
// The report of `cwp run`: DIR/metrics.json, PNG figures and a self-contained
// DIR/report.html (figures embedded as base64, opens offline).
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace cwp {

/// Reads DIR/eval/<controller>/evaluation.json for every controller,
/// DIR/policy/report.json and DIR/encoder/encoder_report.json, and writes
/// DIR/eval/perturbed/<controller>/evaluation.json where present, and writes
/// DIR/metrics.json, DIR/figures/{servo_error,trajectories,lyapunov_along_runs,
/// v_pca,one_flight}.png and DIR/report.html.
void WriteRunReport(const std::filesystem::path& dir, const std::vector<std::string>& controllers,
                    const nlohmann::json& config);

/// RFC 4648 base64 of `bytes`.
std::string Base64(const std::string& bytes);

}  // namespace cwp
