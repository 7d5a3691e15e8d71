#pragma once
// The learning commands (learn, train-rl, act, example), callable from the
// command module and from tests. Each throws
// cwp::Error for bad input before writing any output file.
#include <cstdint>
#include <filesystem>
#include <iosfwd>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "cwp/dlearning/d_learning.h"
#include "cwp/lyapunov/lyapunov_program.h"
#include "cwp/report/report.h"
#include "cwp/rl/offline_rl.h"

namespace cwp {

struct LearnCommand {
  std::vector<std::filesystem::path> data;  ///< one CSV per policy (or one CSV of several)
  std::filesystem::path out;
  DLearningOptions options;
  bool quiet = false;
};
/// Writes a D-learning result: DIR/{policy.*, initial_policy/, dfunction.*,
/// lyapunov.json, margins.csv (offline: of `data`), report.json (mode, options, seed,
/// iterations, certificate; plus the keys of `extra`)}.
void WriteLearnOutputs(const std::filesystem::path& out, const std::string& mode,
                       const std::string& data_label, const Dataset& data,
                       const DLearningOptions& options, const DLearningResult& r,
                       const nlohmann::json& extra);

/// Reads and concatenates trajectory CSVs of the same n, m (labels prefixed by
/// "f<k>:" when there are several files).
Dataset ReadLearningData(const std::vector<std::filesystem::path>& files);

/// `cwp learn`: offline D-learning. DIR/{lyapunov.json (the final policy's
/// evaluation), report.json, policy.pt, policy.json, dfunction.json, initial_policy/}.
int RunLearnCommand(const LearnCommand& c);

struct TrainRlCommand {
  std::filesystem::path data, out;
  RlOptions options;
  bool quiet = false;
  std::string label;  ///< progress prefix (default "train-rl <algorithm>")
};
/// `cwp train-rl`: a reinforcement-learning baseline (bc, ddpg, td3bc, iql, cql;
/// rl/offline_rl.h) on a trajectory CSV (the same data as `cwp learn`).
/// DIR/{policy.pt, policy.json (the actor, usable wherever a learned policy is),
/// critic*.pt, report.json, training.png, q_slices.png (critics only)}.
int RunTrainRlCommand(const TrainRlCommand& c);
/// Writes c.out from a trained learner (report, figures, networks); `extra` is
/// merged into report.json.
void WriteRlOutputs(const TrainRlCommand& c, const RlTrainer& t, const Dataset& data,
                    const nlohmann::json& extra);

/// `cwp act`: states (CSV, header x1..xn) on `in` -> actions (header u1..um) on
/// `out`, one flushed line per row. Bad rows throw cwp::Error naming line and column.
int RunActCommand(const std::filesystem::path& policy_dir, std::istream& in, std::ostream& out);

struct ExampleCommand {
  std::string system;
  std::filesystem::path out;
  DLearningOptions options;
  OnlineOptions online;
  bool quiet = false;
};
/// `cwp example NAME`: online D-learning on a built-in system and a closed-loop
/// comparison of c_0 and the learned policy on held-out starts.
int RunExampleCommand(const ExampleCommand& c);

}  // namespace cwp
