#pragma once
// Online D-learning from images (Algorithm 1 with flights): c_0 is PBVS
// (its flights are the collected dataset in the latent space); each iteration
// flies the candidate controller u = c(s(I) - s(I*)) in the simulator from the
// training grid, from rendered images, adds its flights to the data and
// re-solves policy evaluation (dlearning/d_learning.h, RunOnlineWithFlights).
#include <filesystem>
#include <string>

#include "cwp/dlearning/d_learning.h"
#include "cwp/rl/offline_rl.h"
#include "cwp/sim/scenario.h"

namespace cwp {

struct OnlineImagesCommand {
  std::filesystem::path latent_csv;  ///< c_0's flights in the latent space (`cwp encode-dataset`)
  std::filesystem::path encoder;     ///< a `cwp train-encoder` directory
  std::filesystem::path out;         ///< as `cwp learn`, plus DIR/online/flights_<k>.csv
  DLearningOptions options;
  std::string vehicle = "quadrotor";  ///< the simulated vehicle of the flights
  ScenarioOptions scenario = ScenarioOptions::RealFlight();  ///< its training grid are the starts
  int stride = 15;              ///< record every n-th frame, as the latent dataset
  unsigned long long seed = 1;  ///< flights (vehicle noise, camera stream)
  std::string scene;            ///< overrides the painting image
  int flight_threads = 1;       ///< flights in parallel (as EvaluateCommand::threads)
  bool quiet = false;
};
int RunOnlineImagesCommand(const OnlineImagesCommand& c);

/// Online DDPG from images, the paper's DDPG learning by interaction: the replay
/// buffer starts with the logged flights (the same data as every other method);
/// the step budget is split over `rounds`; after each round but the last, the
/// current actor flies `flights_per_round` held-out-box starts in the simulator
/// with Gaussian exploration (RlOptions::exploration_sigma of the action bound
/// per component, clipped to it), and those flights join the buffer.
struct OnlineRlCommand {
  std::filesystem::path latent_csv;  ///< the logged flights in the latent space
  std::filesystem::path encoder;     ///< a `cwp train-encoder` directory
  std::filesystem::path out;         ///< as `cwp train-rl`, report.json with "online"
  RlOptions options;                 ///< algorithm ddpg
  std::string vehicle = "quadrotor";
  ScenarioOptions scenario = ScenarioOptions::RealFlight();  ///< the box of the starts
  int stride = 15;  ///< record every n-th frame, as the latent dataset
  int rounds = 4;
  int flights_per_round = 10;
  double time_limit_s = 15.0;   ///< per flight (stops once converged)
  unsigned long long seed = 1;  ///< starts, vehicle noise, exploration
  std::string scene;
  bool quiet = true;
};
int RunOnlineRlCommand(const OnlineRlCommand& c);

}  // namespace cwp
