#pragma once
// `cwp tables`: the README's and the report's results tables, generated from the
// outputs (a run's metrics.json, or compare.json of `cwp compare`), as markdown.
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace cwp {

/// Markdown tables of a run's metrics.json (closed loop, per iteration, ablation,
/// evidence) or of a compare.json; throws cwp::Error naming the file otherwise.
std::string ResultTables(const nlohmann::json& j, const std::string& name);

/// `cwp tables FILE...`: prints the tables of each file on `out`. Returns 0.
int RunTablesCommand(const std::vector<std::filesystem::path>& files, std::ostream& out);

}  // namespace cwp
