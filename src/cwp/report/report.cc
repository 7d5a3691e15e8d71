#include "cwp/report/report.h"

#include <unistd.h>

#include <cmath>
#include <cstdio>

#include "cwp/core/error.h"
#include "cwp/core/file_util.h"
#include "cwp/version.h"

namespace cwp {
using json = nlohmann::json;

nlohmann::json ProvenanceJson(const std::string& command) {
  return {{"program", kProgram}, {"command", command}};
}

bool StderrIsTerminal() { return isatty(fileno(stderr)) != 0; }

std::string FormatDuration(double s) {
  char buf[32];
  if (!std::isfinite(s) || s < 0) return "?";
  if (s >= 3600)
    std::snprintf(buf, sizeof(buf), "%dh%02dm", static_cast<int>(s / 3600),
                  static_cast<int>(s / 60) % 60);
  else if (s >= 60)
    std::snprintf(buf, sizeof(buf), "%dm%02ds", static_cast<int>(s / 60), static_cast<int>(s) % 60);
  else
    std::snprintf(buf, sizeof(buf), "%.0fs", s);
  return buf;
}

void WriteJson(const std::filesystem::path& path, const json& j) {
  WriteFileAtomic(path, j.dump(2) + "\n");
}

void CheckOutputDirectory(const std::filesystem::path& out) {
  CWP_THROW_IF(out.empty(), "--out: an output directory is required");
  std::error_code ec;
  CWP_THROW_IF(std::filesystem::exists(out, ec) && !std::filesystem::is_directory(out, ec),
               out.string(), ": exists and is not a directory");
}

json WithFormat(json j, const std::string& format, int schema_version) {
  j["format"] = format;
  j["schema_version"] = schema_version;
  return j;
}
}  // namespace cwp
