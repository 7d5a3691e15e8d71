// D-learning timings: one iteration of Algorithm 1 (policy evaluation: SDP + D
// fit, then policy improvement) on offline data, and the pendulum example of
// `cwp example pendulum` end to end (target: under 60 s on 2 cores).
//
//   ./dlearning_bench
#include <benchmark/benchmark.h>

#include "cwp/dlearning/d_learning.h"
#include "cwp/systems/system.h"

namespace {

cwp::Dataset CopterData(int starts) {
  cwp::MulticopterPositionSystem copter;
  cwp::RolloutOptions o;
  o.sample_period = copter.default_sample_period();
  o.horizon = copter.default_horizon();
  o.exploration_noise = 0.3;
  const cwp::Controller c0 = [&](const Eigen::VectorXd& x) { return copter.NominalControl(x); };
  return cwp::RolloutMany(copter, c0, copter.GridStarts(starts), o, 11);
}

// One offline iteration with the default options (the evaluations' programs, 500
// policy steps at batch 512), after the behaviour clone; the argument is the
// number of starts.
void BM_DLearningIteration(benchmark::State& state) {
  const cwp::Dataset data = CopterData(static_cast<int>(state.range(0)));
  cwp::DLearningOptions o;
  o.max_iterations = 1;
  cwp::IterationRecord it;
  for (auto _ : state) {
    const cwp::DLearningResult r = cwp::RunOffline(data, o);
    it = r.iterations[0];
    benchmark::DoNotOptimize(r.policy.impl_.get());
  }
  state.counters["samples"] = data.num_samples();
  state.counters["iteration_s"] = it.seconds;
  // The libtorch part, what bench/peers/dlearning_peer.py's PyTorch twin repeats.
  state.counters["improvement_s"] = it.improvement_seconds;
  state.counters["improvement_states"] = it.improvement_states;
  state.counters["state_dim"] = data.n;
  state.counters["action_dim"] = data.m;
}
BENCHMARK(BM_DLearningIteration)->Arg(27)->Arg(125)->Unit(benchmark::kSecond)->Iterations(1);

// `cwp example pendulum` without the file output: online D-learning with the
// default options, then the held-out closed-loop evaluation.
void BM_PendulumExample(benchmark::State& state) {
  cwp::PendulumSystem pendulum;
  cwp::OnlineOptions online;
  online.rollout.sample_period = pendulum.default_sample_period();
  online.rollout.horizon = pendulum.default_horizon();
  cwp::DLearningOptions o;
  double settle_ratio = 0.0;
  for (auto _ : state) {
    const cwp::DLearningResult r = cwp::RunOnline(pendulum, online, o);
    const auto starts = pendulum.RandomStarts(online.eval_starts, o.seed + 424242);
    const cwp::Controller c0 = [&](const Eigen::VectorXd& x) { return pendulum.NominalControl(x); };
    std::vector<cwp::ClosedLoopMetrics> mb, ml;
    for (const auto& tr : cwp::RolloutMany(pendulum, c0, starts, online.rollout, 1).trajectories)
      mb.push_back(cwp::EvaluateTrajectory(tr));
    for (const auto& tr :
         cwp::RolloutMany(pendulum, r.policy.AsController(), starts, online.rollout, 1)
             .trajectories)
      ml.push_back(cwp::EvaluateTrajectory(tr));
    settle_ratio =
        cwp::Summarize(ml).median_settling_time / cwp::Summarize(mb).median_settling_time;
  }
  state.counters["settling_ratio"] = settle_ratio;
}
BENCHMARK(BM_PendulumExample)->Unit(benchmark::kSecond)->Iterations(1);

}  // namespace
