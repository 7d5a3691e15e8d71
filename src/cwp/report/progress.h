#pragma once
// Progress of a long operation on stderr, one convention for every command: on a
// terminal one line redrawn in place with \r (at most 4 times a second); anywhere
// else (a log file, CI) a plain line every `interval_s` and the last one, so that
// logs hold whole lines and no carriage returns. Every line has the count, the
// elapsed time and an estimate of the time left (ETA).
#include <chrono>
#include <string>

namespace cwp {

class Progress {
 public:
  /// `label` is printed in brackets ("[evaluate mlvs]"); `quiet` prints nothing.
  Progress(std::string label, bool quiet, double interval_s = 10.0);
  Progress(const Progress&) = delete;
  Progress& operator=(const Progress&) = delete;
  ~Progress();  ///< ends a redrawn line
  /// `done` of `total` units with `detail` after the counts; prints when due and
  /// always for done == total. The ETA is `eta_s` when given (>= 0), else the
  /// remaining units at the average time of the done ones.
  void Update(long done, long total, const std::string& detail = "", double eta_s = -1.0);
  /// The line for `done` of `total` after `elapsed_s` (what Update prints, without
  /// the leading \r or the newline).
  static std::string Line(const std::string& label, long done, long total, double elapsed_s,
                          const std::string& detail, double eta_s = -1.0);

 private:
  std::string label_;
  bool quiet_, tty_;
  double interval_s_;
  bool open_line_ = false;  // a redrawn line without its newline yet
  std::chrono::steady_clock::time_point start_, last_;
  bool printed_ = false;
};

/// While alive, SIGINT and SIGTERM set a flag instead of ending the process, so
/// that a long operation (collect, train-encoder) stops at a point where what it
/// made stays valid; the previous handlers come back on destruction, exceptions
/// included. One at a time.
class StopSignals {
 public:
  StopSignals();
  StopSignals(const StopSignals&) = delete;
  StopSignals& operator=(const StopSignals&) = delete;
  ~StopSignals();
  /// True once SIGINT or SIGTERM arrived.
  bool requested() const;

 private:
  void (*previous_int_)(int);
  void (*previous_term_)(int);
};

}  // namespace cwp
