#pragma once
// The exit codes of every `cwp` command (README "Exit codes"; checked for each
// command by cli_test).
#include <cstdio>
#include <exception>
#include <string>

namespace cwp {

inline constexpr int kExitOk = 0;            ///< done (help and --version too)
inline constexpr int kExitBadInput = 1;      ///< bad input or a failure: one line "cwp: error: ..."
inline constexpr int kExitUsage = 2;         ///< unknown or missing option, bad option value
inline constexpr int kExitNotCertified = 3;  ///< `cwp lyapunov`: ran, the data are not certified

/// Prints "cwp: error: " and the first line of e.what() on stderr; returns
/// kExitBadInput.
inline int ReportError(const std::exception& e) {
  const std::string what = e.what();
  std::fprintf(stderr, "cwp: error: %s\n", what.substr(0, what.find('\n')).c_str());
  return kExitBadInput;
}

}  // namespace cwp
