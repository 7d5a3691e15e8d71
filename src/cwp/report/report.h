#pragma once
// The conventions every output follows: who wrote it, its format tag, how it is
// written, the output directory check and the durations of progress lines.
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

#include "cwp/core/json_write.h"

namespace cwp {

/// {"program": "cwp <version>", "command": command}: who wrote an output.
nlohmann::json ProvenanceJson(const std::string& command);
/// A duration for progress lines: "42s", "3m07s", "1h05m"; "?" when unknown.
std::string FormatDuration(double seconds);
/// True when stderr is a terminal (progress bars may then redraw with \r).
bool StderrIsTerminal();
/// Writes `j` (pretty, newline-terminated) atomically.
void WriteJson(const std::filesystem::path& path, const nlohmann::json& j);
/// `j` with the top-level "format" and "schema_version" every JSON output carries,
/// so that a consumer can tell what it reads (docs/schemas/FORMAT.schema.json).
nlohmann::json WithFormat(nlohmann::json j, const std::string& format, int schema_version);
/// Throws a cwp::Error when `out` is empty or names something other than a
/// directory (every `--out` is a directory, created when missing).
void CheckOutputDirectory(const std::filesystem::path& out);

}  // namespace cwp
