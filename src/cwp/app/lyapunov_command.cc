#include "cwp/app/lyapunov_command.h"

#include <cstdio>

#include "cwp/core/dataset.h"
#include "cwp/core/error.h"
#include "cwp/core/file_util.h"
#include "cwp/lyapunov/lyapunov_json.h"
#include "cwp/report/exit_codes.h"
#include "cwp/report/report.h"

namespace cwp {
namespace fs = std::filesystem;
using json = nlohmann::json;

int RunLyapunovCommand(const LyapunovCommand& c) {
  c.options.Validate();
  CheckOutputDirectory(c.out);
  const Dataset data = ReadCsv(c.data);
  const LyapunovSummary s = SolveLyapunov(data, c.options);
  json j = ToJson(s);
  j["data"] = c.data.string();
  j["n"] = data.n;
  j["num_trajectories"] = data.trajectories.size();
  j["options"] = ToJson(c.options);
  j["provenance"] = ProvenanceJson("lyapunov");
  // margins.csv, then lyapunov.json holding its SHA-256, committed as one set:
  // a failure while writing either leaves neither.
  FileSet set;
  j["sha256"] = {{"margins.csv", set.AddWith(c.out / "margins.csv", [&](const fs::path& tmp) {
                    WriteMarginsCsv(tmp, data, s);
                  })}};
  set.Add(c.out / "lyapunov.json", WithFormat(j, "cwp-lyapunov", 1).dump(2) + "\n");
  set.Commit();
  if (!c.quiet) std::fprintf(stderr, "[lyapunov] %s\n", s.BriefReport().c_str());
  return s.certified ? kExitOk : kExitNotCertified;
}

}  // namespace cwp
