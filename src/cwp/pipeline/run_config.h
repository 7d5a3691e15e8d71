#pragma once
// The `latent`, `dlearning` and `evaluate` sections of a `cwp run` config, each
// declared once (core/options_table.h): strict reading, the checks, and their
// rows in docs/config-reference.md. The stages read these structs; the cache
// keys hash the sections as written (pipeline/run_command.cc).
#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "cwp/core/options_table.h"
#include "cwp/dlearning/d_learning.h"

namespace cwp {

/// How the encoded frames become the latent dataset (docs/pipeline.md).
struct RunLatentSection {
  int stride = 0;                ///< frames between kept samples; 0: derived ("auto")
  double min_state_norm = -1.0;  ///< the noise floor |e| [latent units]; < 0: derived ("auto")
  double snr = 3.0;              ///< signal-to-noise ratio the derivations ask for
};

/// D-learning in the run: DLearningOptions under their own keys (the ones
/// policy.json records), and how the run uses them.
struct RunDLearningSection {
  std::string mode = "offline";  ///< offline (Algorithm 1 on the log) or online (flights)
  bool ablation = true;          ///< also learn without the trust region
  /// Its evaluation.lyapunov.min_state_norm is the latent stage's floor, not
  /// configurable here (latent.min_state_norm is).
  DLearningOptions options;
};

/// The closed-loop evaluation: which controllers fly which starts in which
/// camera conditions.
struct RunEvaluateSection {
  std::string vehicle = "quadrotor";
  int random_starts = 20;                     ///< held-out starts of the clean condition
  int perturbed_starts = -1;                  ///< of each perturbed condition; < 0: random_starts
  std::uint64_t seed = 1;                     ///< of the starts and of every run
  bool no_grid = false;                       ///< fly no training grid at all
  double horizon_s = 15.0;                    ///< every run flies this long [s]
  int extrapolation_starts = 10;              ///< starts outside the training box (clean condition)
  double extrapolation_scale = 1.5;           ///< their box: the training box scaled by this
  int threads = 1;                            ///< runs in parallel
  std::vector<std::string> controllers;       ///< evaluated (default: every controller)
  std::vector<std::string> grid_controllers;  ///< also fly the training grid (default: all)
  nlohmann::json camera = nlohmann::json::object();             ///< camera keys over the encoder's
  nlohmann::json perturbed = nlohmann::json::object();          ///< camera.stream keys; {}: none
  nlohmann::json perturbed_outside = nlohmann::json::object();  ///< the same, outside training
  RunEvaluateSection();
};

const OptionsTable<RunLatentSection>& RunLatentTable();
const OptionsTable<RunDLearningSection>& RunDLearningTable();
const OptionsTable<RunEvaluateSection>& RunEvaluateTable();

/// Reads the `dlearning` section `j` (FILE names it in errors): the table's
/// keys, with the renamed keys and the floor set elsewhere refused by name.
RunDLearningSection ReadRunDLearning(const nlohmann::json& j, const std::string& file);

}  // namespace cwp
