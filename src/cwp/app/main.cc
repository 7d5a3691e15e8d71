// cwp: Control with Patterns. Learns controllers with Lyapunov evidence from data
// (Quan, Cai, Wang: "Control with Patterns: A D-learning Method", CoRL 2024).
#include <CLI/CLI.hpp>
#include <cstdio>
#include <functional>
#include <iostream>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "cwp/app/command_table.h"
#include "cwp/core/error.h"
#include "cwp/report/exit_codes.h"
#include "cwp/report/tables.h"
#include "cwp/systems/system.h"
#include "cwp/version.h"

namespace {

// --threads means the same for every command: the threads (cores) it may keep busy.
constexpr const char* kThreadsHelp = "threads the command uses (0: all cores)";

void AddLyapunovFlags(CLI::App* cmd, cwp::LyapunovOptions* o) {
  cmd->add_option("--w", o->w, "weight of the conditioning term sigma against eta/rho")
      ->capture_default_str();
  cmd->add_option("--min-state-norm", o->min_state_norm,
                  "exclude samples with |x| below this (sensor noise floor)")
      ->capture_default_str();
  cmd->add_option("--solver", o->solver, "SDP solver: dense (built-in interior point) or sdpa")
      ->transform(CLI::CheckedTransformer(
          std::map<std::string, cwp::LyapunovSolver>{{"dense", cwp::LyapunovSolver::kDenseIpm},
                                                     {"sdpa", cwp::LyapunovSolver::kSdpa}},
          CLI::ignore_case));
  cmd->add_option("--eta-tolerance", o->eta_tolerance,
                  "certification margin on eta/rho (dimensionless)")
      ->capture_default_str();
}

void AddLearningFlags(CLI::App* cmd, cwp::DLearningOptions* o) {
  cmd->add_option("--iterations", o->max_iterations, "iteration cap of Algorithm 1")
      ->capture_default_str();
  cmd->add_option("--seed", o->seed, "seed of every random generator")->capture_default_str();
  cmd->add_option("--hidden", o->hidden, "hidden width of the policy perceptron")
      ->capture_default_str();
  cmd->add_option("--policy-steps", o->policy_steps, "policy-improvement Adam steps per iteration")
      ->capture_default_str();
  cmd->add_option("--bc-steps", o->bc_steps, "Adam steps of the behaviour clone c_0")
      ->capture_default_str();
  cmd->add_option(
         "--trust-region", o->trust_region,
         "allowed policy change per iteration, fraction of the action bound (< 0: derived from "
         "the data's spread of actions around c_0)")
      ->capture_default_str();
  cmd->add_option("--trust-weight", o->trust_weight,
                  "weight of the trust-region penalty (0: no trust region)")
      ->capture_default_str();
  cmd->add_option("--form", o->evaluation.form,
                  "decrease certified and maximized: norm (D <= -eta|x|^2) or rate (D <= -eta V)")
      ->transform(CLI::CheckedTransformer(
          std::map<std::string, cwp::DecreaseForm>{{"norm", cwp::DecreaseForm::kNorm},
                                                   {"rate", cwp::DecreaseForm::kRate}},
          CLI::ignore_case));
  cmd->add_option("--ridge", o->evaluation.ridge,
                  "Tikhonov weight of the D fit (< 0: cross-validated)")
      ->capture_default_str();
  cmd->add_option("--holdout-every", o->evaluation.holdout_every,
                  "hold every k-th trajectory out of the fit, as evidence (0: none)")
      ->capture_default_str();
  cmd->add_option("--threads", o->num_threads, kThreadsHelp)->capture_default_str();
  AddLyapunovFlags(cmd, &o->evaluation.lyapunov);
}

// What the parsed command line runs: set by the callback of the subcommand given.
// The commands that need libtorch or ViSP go through the command module
// (command_table.h); cwp::Commands() loads it on first use.
using Runner = std::function<int()>;

// The Lyapunov program on a trajectory CSV (run by the program itself).
void AddLyapunov(CLI::App& app, Runner& run) {
  auto lyap = std::make_shared<cwp::LyapunovCommand>();
  auto form = std::make_shared<std::string>("difference");
  auto* c_lyap = app.add_subcommand(
      "lyapunov", "learn a quadratic Lyapunov function V = x'Px from trajectories (SDP)");
  c_lyap->add_option("--data", lyap->data, "trajectory CSV (traj,t,x1..xn[,dx1..dxn],u1..um)")
      ->required();
  c_lyap->add_option("--out", lyap->out, "output directory")->required();
  c_lyap->add_option("--form", *form, "difference (consecutive samples) or derivative (dx columns)")
      ->check(CLI::IsMember({"difference", "derivative"}))
      ->capture_default_str();
  c_lyap->add_flag("--quiet", lyap->quiet, "no progress on stderr");
  AddLyapunovFlags(c_lyap, &lyap->options);
  c_lyap->callback([&run, lyap, form] {
    run = [lyap, form] {
      lyap->options.form =
          *form == "derivative" ? cwp::LyapunovForm::kDerivative : cwp::LyapunovForm::kDifference;
      return cwp::RunLyapunovCommand(*lyap);
    };
  });
}

// Offline D-learning and the reinforcement-learning baselines.
void AddLearningCommands(CLI::App& app, Runner& run) {
  auto learn = std::make_shared<cwp::LearnCommand>();
  auto* c_learn = app.add_subcommand("learn", "offline D-learning on a trajectory CSV");
  c_learn
      ->add_option("--data", learn->data,
                   "trajectory CSV with actions; repeat for one file per policy")
      ->required();
  c_learn->add_option("--out", learn->out, "output directory")->required();
  c_learn->add_flag("--quiet", learn->quiet, "no progress on stderr");
  AddLearningFlags(c_learn, &learn->options);
  c_learn->callback([&run, learn] { run = [learn] { return cwp::Commands().learn(*learn); }; });

  auto ddpg = std::make_shared<cwp::TrainRlCommand>();
  auto rl_algorithm = std::make_shared<std::string>("ddpg");
  auto* c_ddpg = app.add_subcommand("train-rl",
                                    "a reinforcement-learning baseline (bc, ddpg, td3bc, iql, cql) "
                                    "on a trajectory CSV (reward -(|x|^2/X2 + rho |u|^2/U2))");
  c_ddpg->alias("train-ddpg");
  c_ddpg
      ->add_option("--algorithm", *rl_algorithm,
                   "bc | ddpg | td3bc | iql | cql (published defaults: docs/baselines.md)")
      ->capture_default_str();
  c_ddpg->add_option("--data", ddpg->data, "trajectory CSV with actions")->required();
  c_ddpg->add_option("--out", ddpg->out, "output directory")->required();
  c_ddpg->add_option("--steps", ddpg->options.steps, "gradient steps")->capture_default_str();
  c_ddpg->add_option("--batch", ddpg->options.batch_size, "minibatch size")->capture_default_str();
  c_ddpg->add_option("--actor-lr", ddpg->options.actor_learning_rate,
                     "actor Adam learning rate (default 3e-4; cql 1e-4)");
  c_ddpg->add_option("--critic-lr", ddpg->options.critic_learning_rate, "critic Adam learning rate")
      ->capture_default_str();
  c_ddpg->add_option("--tau", ddpg->options.tau, "soft target update rate")->capture_default_str();
  c_ddpg->add_option("--gamma", ddpg->options.gamma, "discount per transition")
      ->capture_default_str();
  c_ddpg
      ->add_option("--action-weight", ddpg->options.action_weight,
                   "rho: weight of |u|^2 in the reward")
      ->capture_default_str();
  c_ddpg
      ->add_option("--bc-steps", ddpg->options.behaviour_clone_steps,
                   "behaviour-cloning warm start of the actor (help, named in the report)")
      ->capture_default_str();
  c_ddpg->add_flag("--clip-targets", ddpg->options.clip_targets,
                   "clip TD targets to the return range (help, named in the report)");
  c_ddpg->add_option("--hidden", ddpg->options.hidden, "hidden width of actor and critics")
      ->capture_default_str();
  c_ddpg->add_option("--seed", ddpg->options.seed, "seed")->capture_default_str();
  c_ddpg->add_option("--threads", ddpg->options.num_threads, kThreadsHelp)->capture_default_str();
  c_ddpg->add_flag("--quiet", ddpg->quiet, "no progress on stderr");
  c_ddpg->callback([&run, ddpg, rl_algorithm, c_ddpg] {
    const bool actor_lr_given = c_ddpg->count("--actor-lr") > 0;
    run = [ddpg, rl_algorithm, actor_lr_given] {
      return cwp::Commands().train_rl(*ddpg, *rl_algorithm, actor_lr_given);
    };
  });
}

// A learned policy on a pipe, and online D-learning on a built-in system.
void AddPolicyCommands(CLI::App& app, Runner& run) {
  auto policy_dir = std::make_shared<std::string>();
  auto* c_act = app.add_subcommand(
      "act", "stream states (CSV x1..xn on stdin) through a learned policy to actions on stdout");
  c_act->add_option("--policy", *policy_dir, "directory written by cwp learn or cwp example")
      ->required();
  c_act->callback([&run, policy_dir] {
    run = [policy_dir] { return cwp::Commands().act(*policy_dir, std::cin, std::cout); };
  });

  auto example = std::make_shared<cwp::ExampleCommand>();
  example->online.rollout.sample_period = 0;  // 0: the system's default
  example->online.rollout.horizon = 0;
  auto* c_example = app.add_subcommand(
      "example", "online D-learning on a built-in system, with a closed-loop evaluation");
  c_example->add_option("name", example->system, "linear | pendulum | multicopter")
      ->required()
      ->check(CLI::IsMember(cwp::SystemNames()));
  c_example->add_option("--out", example->out, "output directory")->required();
  c_example->add_option("--grid", example->online.grid_starts, "training start states")
      ->capture_default_str();
  c_example->add_option("--eval-starts", example->online.eval_starts, "held-out start states")
      ->capture_default_str();
  c_example
      ->add_option("--noise", example->online.exploration_noise,
                   "exploration noise (relative, proportional to |x|)")
      ->capture_default_str();
  c_example->add_option("--horizon", example->online.rollout.horizon,
                        "rollout duration [s] (0: system default)");
  c_example->add_flag("--quiet", example->quiet, "no progress on stderr");
  AddLearningFlags(c_example, &example->options);
  c_example->callback(
      [&run, example] { run = [example] { return cwp::Commands().example(*example); }; });
}

// Logs and comparisons on the built-in systems, and the tables.
void AddSystemCommands(CLI::App& app, Runner& run) {
  auto log = std::make_shared<cwp::LogCommand>();
  auto* c_log = app.add_subcommand(
      "log",
      "an exploratory log of a built-in system: c_0 (or --policy) plus exploration noise, as CSV");
  c_log->add_option("name", log->system, "linear | pendulum | multicopter")
      ->required()
      ->check(CLI::IsMember(cwp::SystemNames()));
  c_log->add_option("--out", log->out, "output directory (log.csv, log.json: the configuration)")
      ->required();
  c_log->add_option("--policy", log->policy, "log this learned policy instead of c_0");
  c_log->add_option("--exploration", log->exploration, "proportional | white | held | ou")
      ->check(CLI::IsMember({"proportional", "white", "held", "ou"}))
      ->capture_default_str();
  c_log->add_option("--noise", log->noise, "exploration level, relative to the action bound")
      ->capture_default_str();
  c_log->add_option("--hold", log->hold_s, "held noise: seconds a value is held")
      ->capture_default_str();
  c_log->add_option("--tau", log->tau_s, "ou noise: correlation time [s]")->capture_default_str();
  c_log->add_option("--grid", log->grid, "start states (the system's training grid)")
      ->capture_default_str();
  c_log->add_option("--horizon", log->horizon_s, "trajectory duration [s] (0: system default)");
  c_log->add_option("--seed", log->seed, "seed of the noise")->capture_default_str();
  c_log->add_flag("--quiet", log->quiet, "no progress on stderr");
  c_log->callback([&run, log] { run = [log] { return cwp::Commands().log(*log); }; });

  auto compare = std::make_shared<cwp::CompareCommand>();
  auto* c_compare = app.add_subcommand("compare",
                                       "fly a learned policy beside c_0, its behaviour clone and "
                                       "the LQR optimum on a built-in system");
  c_compare->add_option("name", compare->system, "linear | pendulum | multicopter")
      ->required()
      ->check(CLI::IsMember(cwp::SystemNames()));
  c_compare->add_option("--policy", compare->policy, "a `cwp learn` output directory")->required();
  c_compare->add_option("--out", compare->out, "output directory (compare.json)")->required();
  c_compare
      ->add_option("--starts", compare->starts,
                   "held-out starts inside the box, and as many outside")
      ->capture_default_str();
  c_compare->add_option("--seed", compare->seed, "seed of the held-out starts")
      ->capture_default_str();
  c_compare
      ->add_option("--extrapolation", compare->extrapolation,
                   "outside starts on the box scaled by this")
      ->capture_default_str();
  c_compare->add_option("--horizon", compare->horizon_s,
                        "rollout duration [s] (0: system default)");
  c_compare->add_flag("--quiet", compare->quiet, "no progress on stderr");
  c_compare->callback(
      [&run, compare] { run = [compare] { return cwp::Commands().compare(*compare); }; });

  auto table_files = std::make_shared<std::vector<std::string>>();
  auto* c_tables = app.add_subcommand(
      "tables",
      "print the results tables (markdown) of a run's metrics.json or of compare.json files");
  c_tables
      ->add_option("files", *table_files, "metrics.json (cwp run) or compare.json (cwp compare)")
      ->required();
  c_tables->callback([&run, table_files] {
    run = [table_files] {
      return cwp::RunTablesCommand({table_files->begin(), table_files->end()}, std::cout);
    };
  });
  auto* c_config_ref = app.add_subcommand(
      "config-reference", "print the reference of every configuration key (Markdown)");
  c_config_ref->callback(
      [&run] { run = [] { return cwp::Commands().config_reference(std::cout); }; });
}

// The simulator's datasets: collection, CSV export, contact sheets.
void AddDatasetCommands(CLI::App& app, Runner& run) {
  auto collect = std::make_shared<cwp::CollectCommand>();
  auto* c_collect = app.add_subcommand(
      "collect", "fly PBVS from every grid start in the simulator and record an HDF5 dataset");
  c_collect->add_option("--config", collect->config, "JSON config (collect, camera, scene)")
      ->required();
  c_collect->add_option("--out", collect->out, "output directory (data.h5)")->required();
  c_collect->add_option("--scene", collect->scene, "painting image (default assets/klimt.png)");
  c_collect->add_flag("--no-images", collect->no_images, "numeric data only");
  c_collect->add_flag("--quiet", collect->quiet, "no progress on stderr");
  c_collect->callback(
      [&run, collect] { run = [collect] { return cwp::Commands().collect(*collect); }; });

  auto export_data = std::make_shared<std::string>(), export_out = std::make_shared<std::string>();
  auto* c_export = app.add_subcommand("export-csv",
                                      "write a flight dataset's numeric columns as trajectory CSV");
  c_export->add_option("--data", *export_data, "DATA.h5")->required();
  c_export->add_option("--out", *export_out, "output directory (data.csv: traj,t,x1..x3,u1..u3)")
      ->required();
  c_export->callback([&run, export_data, export_out] {
    run = [export_data, export_out] {
      return cwp::Commands().export_csv(*export_data, *export_out);
    };
  });

  auto sheet_data = std::make_shared<std::string>(), sheet_out = std::make_shared<std::string>();
  auto sheet_traj = std::make_shared<int>(0), sheet_frames = std::make_shared<int>(16);
  auto* c_sheet =
      app.add_subcommand("contact-sheet", "PNG of frames along one trajectory of a dataset");
  c_sheet->add_option("--data", *sheet_data, "DATA.h5")->required();
  c_sheet->add_option("--out", *sheet_out, "output directory (contact_sheet.png)")->required();
  c_sheet->add_option("--traj", *sheet_traj, "trajectory index")->capture_default_str();
  c_sheet->add_option("--frames", *sheet_frames, "frames on the sheet")->capture_default_str();
  c_sheet->callback([&run, sheet_data, sheet_out, sheet_traj, sheet_frames] {
    run = [sheet_data, sheet_out, sheet_traj, sheet_frames] {
      return cwp::Commands().contact_sheet(*sheet_data, *sheet_out, *sheet_traj, *sheet_frames);
    };
  });
}

// --world-size, --rank, --master of a command that runs as one process of a
// distributed job (docs/distributed.md); unset, the launcher's environment.
void AddJobFlags(CLI::App& c, const std::string& what, int& world_size, int& rank,
                 std::string& master) {
  c.add_option("--world-size", world_size, what + " (default: WORLD_SIZE, else 1)");
  c.add_option("--rank", rank, "this process in [0, world size)")->capture_default_str();
  c.add_option("--master", master, "ADDR:PORT of rank 0 (default: MASTER_ADDR:MASTER_PORT)");
}

// The closed-loop evaluation harness.
void AddEvaluate(CLI::App& app, Runner& run) {
  auto evaluate = std::make_shared<cwp::EvaluateCommand>();
  auto* c_eval = app.add_subcommand("evaluate", "closed-loop evaluation harness in the simulator");
  c_eval
      ->add_option("--controller", evaluate->controller,
                   "pbvs | photometric | mlvs | dlearning | ddpg")
      ->capture_default_str();
  c_eval->add_option("--policy", evaluate->policy,
                     "for dlearning / ddpg: a `cwp learn` / `cwp train-ddpg` directory trained on "
                     "`cwp encode-dataset` data");
  c_eval->add_option("--encoder", evaluate->encoder,
                     "for mlvs: a `cwp train-encoder` output directory");
  c_eval->add_option("--vehicle", evaluate->vehicle, "quadrotor | kinematic")
      ->capture_default_str();
  c_eval->add_option("--preset", evaluate->preset, "real | sim")->capture_default_str();
  c_eval->add_option("--random-starts", evaluate->random_starts, "held-out random starts")
      ->capture_default_str();
  c_eval->add_option("--seed", evaluate->seed, "seed")->capture_default_str();
  c_eval
      ->add_option("--extrapolation-starts", evaluate->extrapolation_starts,
                   "starts outside the training box, inside it scaled by --extrapolation-scale")
      ->capture_default_str();
  c_eval
      ->add_option("--extrapolation-scale", evaluate->extrapolation_scale,
                   "see --extrapolation-starts")
      ->capture_default_str();
  c_eval
      ->add_option(
          "--horizon", evaluate->horizon_s,
          "fly every run to this horizon [s] (final error at a fixed time); 0: stop once converged")
      ->capture_default_str();
  c_eval->add_flag("--no-grid", evaluate->no_grid,
                   "held-out random starts only (skip the training grid)");
  c_eval
      ->add_option("--config", evaluate->config,
                   "JSON with camera (incl. camera.stream perturbations) and scene, as for collect")
      ->check(CLI::ExistingFile);
  c_eval->add_option("--scene", evaluate->scene, "painting image (default assets/klimt.png)");
  c_eval
      ->add_option("--threads", evaluate->threads,
                   std::string(kThreadsHelp) + "; runs fly in parallel, one libtorch thread each")
      ->capture_default_str();
  c_eval->add_option("--out", evaluate->out, "output directory (rank 0 writes it)")->required();
  c_eval->add_flag("--quiet", evaluate->quiet, "no progress on stderr");
  AddJobFlags(*c_eval, "processes the runs are split across", evaluate->world_size, evaluate->rank,
              evaluate->master);
  c_eval->callback(
      [&run, evaluate] { run = [evaluate] { return cwp::Commands().evaluate(*evaluate); }; });
}

// The image encoder: training and the latent dataset.
void AddEncoderCommands(CLI::App& app, Runner& run) {
  auto train_enc = std::make_shared<cwp::TrainEncoderCommand>();
  auto* c_train_enc = app.add_subcommand(
      "train-encoder", "learn the image encoder by metric learning on a flight dataset");
  c_train_enc->add_option("--data", train_enc->data, "DATA.h5 with images")->required();
  c_train_enc->add_option("--out", train_enc->out, "output directory")->required();
  c_train_enc->add_option("--config", train_enc->config, "JSON {encoder: {...}, training: {...}}")
      ->check(CLI::ExistingFile);
  c_train_enc->add_flag("--resume", train_enc->resume, "continue from DIR's last checkpoint");
  c_train_enc->add_option("--epochs", train_enc->epochs, "epochs (overrides the config)");
  c_train_enc->add_option("--seed", train_enc->seed, "seed (overrides the config)");
  c_train_enc->add_option("--threads", train_enc->threads, kThreadsHelp)->capture_default_str();
  c_train_enc->add_flag("--quiet", train_enc->quiet, "no progress on stderr");
  AddJobFlags(*c_train_enc, "data-parallel processes", train_enc->world_size, train_enc->rank,
              train_enc->master);
  c_train_enc->add_flag(
      "--shard-batchnorm", train_enc->shard_batchnorm,
      "BatchNorm over each process's shard (fewer collectives, another objective)");
  c_train_enc->callback([&run, train_enc] {
    run = [train_enc] { return cwp::Commands().train_encoder(*train_enc); };
  });

  auto enc_data = std::make_shared<std::string>(), enc_encoder = std::make_shared<std::string>(),
       enc_out = std::make_shared<std::string>();
  auto enc_stride = std::make_shared<int>(1);
  auto* c_encode = app.add_subcommand(
      "encode-dataset",
      "latent dataset x = s(I) - s(I*), u = v_cmd as trajectory CSV (for lyapunov / learn)");
  c_encode->add_option("--data", *enc_data, "DATA.h5 with images")->required();
  c_encode->add_option("--encoder", *enc_encoder, "a `cwp train-encoder` directory")->required();
  c_encode->add_option("--out", *enc_out, "output directory (latent.csv)")->required();
  c_encode->add_option("--stride", *enc_stride, "use every n-th frame")->capture_default_str();
  auto enc_quiet = std::make_shared<bool>(false);
  c_encode->add_flag("--quiet", *enc_quiet, "no progress on stderr");
  c_encode->callback([&run, enc_data, enc_encoder, enc_out, enc_stride, enc_quiet] {
    run = [enc_data, enc_encoder, enc_out, enc_stride, enc_quiet] {
      return cwp::Commands().encode_dataset(*enc_data, *enc_encoder, *enc_out, *enc_stride,
                                            *enc_quiet);
    };
  });
}

// The paper's experiment end to end.
void AddRun(CLI::App& app, Runner& run) {
  auto run_cmd = std::make_shared<cwp::RunCommand>();
  auto* c_run = app.add_subcommand("run",
                                   "the paper's visual-servoing experiment end to end: collect, "
                                   "encoder, D-learning, DDPG, evaluation, report");
  c_run->add_option("--config", run_cmd->config, "JSON config (configs/run_default.json)")
      ->required()
      ->check(CLI::ExistingFile);
  c_run->add_option("--out", run_cmd->out, "output directory")->required();
  c_run->add_option(
      "--from", run_cmd->from,
      "rerun from this stage: collect, encoder, latent, dlearning, baselines, evaluate, report");
  c_run->add_option("--until", run_cmd->until,
                    "stop after this stage (a later run continues from the next one)");
  c_run->add_option("--scene", run_cmd->scene, "painting image (default assets/klimt.png)");
  c_run->add_flag("--check", run_cmd->check,
                  "validate the config and print which stages would run; run nothing");
  c_run->add_flag("--quiet", run_cmd->quiet, "no progress on stderr");
  AddJobFlags(*c_run,
              "processes of the job (the encoder, D-learning, baselines and evaluation are split)",
              run_cmd->world_size, run_cmd->rank, run_cmd->master);
  c_run->callback([&run, run_cmd] { run = [run_cmd] { return cwp::Commands().run(*run_cmd); }; });
}

// The Tello flights: the learned controller and PBVS data collection.
void AddFlightCommands(CLI::App& app, Runner& run) {
  auto fly = std::make_shared<cwp::FlyCommand>();
  auto fly_time = std::make_shared<double>(0.0);
  auto* c_fly = app.add_subcommand(
      "fly",
      "fly a Tello EDU with the learned image controller: takeoff, servo to the target view, land");
  c_fly->add_option("--policy", fly->policy, "latent policy directory (`cwp run` OUT/policy)")
      ->required();
  c_fly->add_option("--encoder", fly->encoder, "encoder directory (`cwp run` OUT/encoder)")
      ->required();
  c_fly
      ->add_option("--target", fly->target,
                   "image of the camera's view at the goal (any size; resized)")
      ->required();
  c_fly->add_option("--latent", fly->latent,
                    "the policy's latent training CSV (`cwp run` OUT/latent.csv): enables the "
                    "out-of-distribution check");
  c_fly->add_option("--config", fly->config, "JSON with a \"tello\" section (configs/tello.json)")
      ->check(CLI::ExistingFile);
  c_fly
      ->add_option("--out", fly->out,
                   "output directory (flight.h5: the recording, flight-data format)")
      ->required();
  auto* fly_time_opt =
      c_fly->add_option("--time-limit", *fly_time, "servo time limit [s] (overrides the config)");
  c_fly->add_option("--drone", fly->drone_ip,
                    "drone IPv4 address (overrides the config; default 192.168.10.1)");
  c_fly->add_flag("--record-full", fly->store_full, "also record the decoded 960x720 frames");
  c_fly->add_flag("--quiet", fly->quiet, "no progress on stderr");
  c_fly->callback([&run, fly, fly_time, fly_time_opt] {
    if (*fly_time_opt) fly->time_limit_s = *fly_time;
    run = [fly] { return cwp::Commands().fly(*fly); };
  });

  auto collect_real = std::make_shared<cwp::CollectRealCommand>();
  auto* c_creal = app.add_subcommand("collect-real",
                                     "PBVS flights of a Tello EDU from the grid starts, positions "
                                     "from motion capture or mission pads");
  c_creal->add_option("--config", collect_real->config, "JSON (configs/tello_collect_real.json)")
      ->required()
      ->check(CLI::ExistingFile);
  c_creal->add_option("--out", collect_real->out, "output directory (data.h5)")->required();
  c_creal->add_option("--drone", collect_real->drone_ip,
                      "drone IPv4 address (overrides the config)");
  c_creal->add_flag("--quiet", collect_real->quiet, "no progress on stderr");
  c_creal->callback([&run, collect_real] {
    run = [collect_real] { return cwp::Commands().collect_real(*collect_real); };
  });
}

// The Tello emulator.
void AddEmulator(CLI::App& app, Runner& run) {
  auto emulator = std::make_shared<cwp::TelloEmulatorCommand>();
  auto emu_ground = std::make_shared<std::vector<double>>();
  auto* c_emu = app.add_subcommand("tello-emulator",
                                   "a Tello EDU on loopback: SDK 2.0 protocol, simulated dynamics, "
                                   "960x720 H.264 video of the scene");
  c_emu
      ->add_option("--config", emulator->config,
                   "JSON with tello.rc, emulator, camera, scene sections")
      ->check(CLI::ExistingFile);
  c_emu->add_option("--encoder", emulator->encoder,
                    "render the camera and scene this encoder was trained on");
  c_emu->add_option("--scene", emulator->scene, "painting image (default assets/klimt.png)");
  c_emu->add_option("--ip", emulator->ip, "address the emulated drone listens on")
      ->capture_default_str();
  c_emu->add_option("--command-port", emulator->command_port, "command port")
      ->capture_default_str();
  c_emu->add_option("--client-ip", emulator->client_ip, "where state, video and mocap go")
      ->capture_default_str();
  c_emu->add_option("--state-port", emulator->state_port, "client's state port")
      ->capture_default_str();
  c_emu->add_option("--video-port", emulator->video_port, "client's video port")
      ->capture_default_str();
  c_emu
      ->add_option("--mocap-port", emulator->mocap_port,
                   "client's motion-capture port (0: no mocap stream)")
      ->capture_default_str();
  c_emu->add_option("--ground", *emu_ground, "where the drone stands before takeoff: x y z [m]")
      ->expected(3);
  c_emu->add_option("--duration", emulator->duration_s, "stop after this long [s] (0: at Ctrl-C)")
      ->capture_default_str();
  c_emu->add_flag("--quiet", emulator->quiet, "no progress on stderr");
  c_emu->callback([&run, emulator, emu_ground] {
    if (emu_ground->size() == 3)
      emulator->ground_W = Eigen::Vector3d((*emu_ground)[0], (*emu_ground)[1], (*emu_ground)[2]);
    run = [emulator] { return cwp::Commands().emulator(*emulator); };
  });
}

// Offline tools on flight records and the simulated camera.
void AddFlightTools(CLI::App& app, Runner& run) {
  auto replay = std::make_shared<cwp::ReplayCommand>();
  auto* c_replay = app.add_subcommand("replay",
                                      "run an image controller on a recorded flight's frames "
                                      "offline; CSV of its commands beside the recorded ones");
  c_replay
      ->add_option("--data", replay->data,
                   "FLIGHT.h5 from cwp fly / collect-real (or any dataset with images)")
      ->required();
  c_replay->add_option("--policy", replay->policy, "latent policy directory")->required();
  c_replay->add_option("--encoder", replay->encoder, "encoder directory")->required();
  c_replay->add_option("--target", replay->target, "target image")->required();
  c_replay->add_option("--out", replay->out, "output directory (replay.csv)")->required();
  c_replay->add_flag("--quiet", replay->quiet, "no progress on stderr");
  c_replay->callback(
      [&run, replay] { run = [replay] { return cwp::Commands().replay(*replay); }; });

  auto recover = std::make_shared<cwp::RecoverFlightCommand>();
  auto* c_recover = app.add_subcommand(
      "recover-flight",
      "write FLIGHT.h5 of an interrupted cwp fly / collect-real from FLIGHT.h5.journal");
  c_recover->add_option("FLIGHT", recover->record, "the flight record to write (FLIGHT.h5)")
      ->required();
  c_recover->add_flag("--quiet", recover->quiet, "no progress on stderr");
  c_recover->callback(
      [&run, recover] { run = [recover] { return cwp::Commands().recover_flight(*recover); }; });

  auto render = std::make_shared<cwp::RenderCommand>();
  auto render_at = std::make_shared<std::vector<double>>();
  auto* c_render = app.add_subcommand(
      "render", "the simulated camera's frame at a position facing the painting, as PNG");
  c_render->add_option("--config", render->config, "JSON with camera and scene (as for collect)")
      ->check(CLI::ExistingFile);
  c_render->add_option("--encoder", render->encoder,
                       "use the camera and scene this encoder was trained on");
  c_render->add_option("--scene", render->scene, "painting image (default assets/klimt.png)");
  c_render->add_option("--at", *render_at, "camera position x y z [m] (default r* = 1.5 0 1.5)")
      ->expected(3);
  c_render->add_flag("--full", render->full,
                     "the camera's full resolution (default: the learning resolution)");
  c_render->add_option("--out", render->out, "output directory (render.png)")->required();
  c_render->callback([&run, render, render_at] {
    if (render_at->size() == 3)
      render->at_W = Eigen::Vector3d((*render_at)[0], (*render_at)[1], (*render_at)[2]);
    run = [render] { return cwp::Commands().render(*render); };
  });
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "cwp - Control with Patterns: learn controllers with Lyapunov evidence from data "
      "(D-learning)"};
  app.require_subcommand(1);
  app.set_version_flag("--version", cwp::kProgram);
  Runner run;
  for (auto add :
       {AddLyapunov, AddLearningCommands, AddPolicyCommands, AddSystemCommands, AddDatasetCommands,
        AddEvaluate, AddEncoderCommands, AddRun, AddFlightCommands, AddEmulator, AddFlightTools})
    add(app, run);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // CLI11 prints the message (or the help); its own codes (105-109) are folded
    // into the one usage code.
    return app.exit(e) == 0 ? cwp::kExitOk : cwp::kExitUsage;
  }
  try {
    return run ? run() : cwp::kExitOk;
  } catch (const std::exception& e) {
    return cwp::ReportError(e);
  }
}
