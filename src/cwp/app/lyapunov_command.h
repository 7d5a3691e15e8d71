#pragma once
// `cwp lyapunov`: part of the program itself (cwp_cli), with no libtorch or ViSP
// (command_table.h).
#include <filesystem>

#include "cwp/lyapunov/lyapunov_program.h"

namespace cwp {

struct LyapunovCommand {
  std::filesystem::path data, out;
  LyapunovOptions options;
  bool quiet = false;
};
/// `cwp lyapunov`: DIR/lyapunov.json and DIR/margins.csv (written certified or
/// not). Returns kExitOk when certified, kExitNotCertified otherwise.
int RunLyapunovCommand(const LyapunovCommand& c);

}  // namespace cwp
