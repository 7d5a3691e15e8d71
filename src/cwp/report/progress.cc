#include "cwp/report/progress.h"

#include <csignal>
#include <cstdio>

#include "cwp/report/report.h"

namespace cwp {

Progress::Progress(std::string label, bool quiet, double interval_s)
    : label_(std::move(label)),
      quiet_(quiet),
      tty_(StderrIsTerminal()),
      interval_s_(interval_s),
      start_(std::chrono::steady_clock::now()),
      last_(start_) {}

Progress::~Progress() {
  if (open_line_) std::fprintf(stderr, "\n");
}

std::string Progress::Line(const std::string& label, long done, long total, double elapsed_s,
                           const std::string& detail, double eta_s) {
  const double eta = eta_s >= 0                  ? eta_s
                     : done > 0 && total >= done ? elapsed_s / done * (total - done)
                                                 : -1.0;
  std::string s = "[" + label + "] " + std::to_string(done) + "/" + std::to_string(total);
  if (!detail.empty()) s += "  " + detail;
  s += "  elapsed " + FormatDuration(elapsed_s) + "  ETA " + FormatDuration(eta);
  return s;
}

void Progress::Update(long done, long total, const std::string& detail, double eta_s) {
  if (quiet_) return;
  const auto now = std::chrono::steady_clock::now();
  const double since = std::chrono::duration<double>(now - last_).count();
  const bool last = done >= total;
  if (!last && printed_ && since < (tty_ ? 0.25 : interval_s_)) return;
  last_ = now;
  printed_ = true;
  const std::string line =
      Line(label_, done, total, std::chrono::duration<double>(now - start_).count(), detail, eta_s);
  if (tty_) {
    // Spaces clear what a longer previous line left.
    std::fprintf(stderr, "\r%s   %s", line.c_str(), last ? "\n" : "");
    open_line_ = !last;
  } else {
    std::fprintf(stderr, "%s\n", line.c_str());
  }
  std::fflush(stderr);
}

namespace {
volatile std::sig_atomic_t g_stop_requested = 0;
extern "C" void OnStopSignal(int) { g_stop_requested = 1; }
}  // namespace

StopSignals::StopSignals() {
  g_stop_requested = 0;
  previous_int_ = std::signal(SIGINT, OnStopSignal);
  previous_term_ = std::signal(SIGTERM, OnStopSignal);
}

StopSignals::~StopSignals() {
  std::signal(SIGINT, previous_int_);
  std::signal(SIGTERM, previous_term_);
}

bool StopSignals::requested() const { return g_stop_requested != 0; }

}  // namespace cwp
