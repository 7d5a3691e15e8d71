#include "cwp/pipeline/run_command.h"

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <set>

#include "cwp/core/error.h"
#include "cwp/core/file_util.h"
#include "cwp/core/hash.h"
#include "cwp/core/json_seal.h"
#include "cwp/core/json_strict.h"
#include "cwp/core/thread_budget.h"
#include "cwp/flightdata/collect.h"
#include "cwp/learn/job_channel.h"
#include "cwp/learn/job_pool.h"
#include "cwp/learn/threads.h"
#include "cwp/pipeline/camera_setup.h"
#include "cwp/pipeline/commands.h"
#include "cwp/pipeline/encoder_commands.h"
#include "cwp/pipeline/latent.h"
#include "cwp/pipeline/online_command.h"
#include "cwp/pipeline/run_config.h"
#include "cwp/pipeline/sim_commands.h"
#include "cwp/pipeline/stage_journal.h"
#include "cwp/report/controllers.h"
#include "cwp/report/report.h"
#include "cwp/report/run_report.h"

namespace cwp {
namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

constexpr const char* kStages[] = {"collect",   "encoder",  "latent", "dlearning",
                                   "baselines", "evaluate", "report", nullptr};
constexpr int kVersion = 3;  // bump when a stage's meaning changes
const std::vector<std::string> kControllers = ControllerNames();
const std::vector<std::string> kRl = ControllerNames([](const ControllerInfo& c) { return c.rl; });
bool IsRl(const std::string& k) { return IsController(k) && ControllerNamed(k).rl; }

// The options of one baseline: the published defaults of its algorithm, then the
// section's common keys, then its own object (e.g. "cql": {"cql_samples": 4}),
// both read by RlOptionsTable; the section's other keys (the algorithm list, the
// workers, each algorithm's object, ddpg_online's rounds) are read elsewhere.
RlOptions RlOptionsFromJson(const json& section, const std::string& algo, const fs::path& file) {
  const auto options_only = [](json j) {
    for (const char* k : {"algorithms", "workers", "rounds", "flights_per_round"}) j.erase(k);
    for (const auto& a : kRl) j.erase(a);
    return j;
  };
  RlOptions o = RlOptions::Defaults(ParseRlAlgorithm(algo == "ddpg_online" ? "ddpg" : algo));
  o = RlOptionsTable().Read(options_only(section), file.string(), "baselines", o);
  if (section.contains(algo)) {
    CWP_THROW_IF(!section[algo].is_object(), file.string(), ": baselines.", algo,
                 " must be an object");
    o = RlOptionsTable().Read(options_only(section[algo]), file.string(), "baselines." + algo, o);
  }
  try {
    o.Validate();
  } catch (const Error& e) {
    throw Error(file.string() + ": " + e.what());
  }
  return o;
}

// Runs the baselines stage's `jobs` on `workers` threads (RunJobPool), printing
// each job's end unless `quiet`. In a job of several processes, `job` tells a
// worker process to start no more jobs once rank 0 has failed the stage.
void RunJobs(const std::vector<PoolJob>& jobs, int workers, bool quiet,
             const JobChannel* job = nullptr) {
  JobPoolOptions o;
  o.workers = workers;
  if (job)
    o.stop_reason = [job] {
      return job->RankZeroFailedThisStep() ? std::string("rank 0 failed the stage; this process")
                                           : std::string();
    };
  if (!quiet)
    o.on_done = [n = jobs.size()](const PoolJob& j, int done, double elapsed_s) {
      std::fprintf(stderr, "[run] baselines: %d/%zu done (%s) after %s\n", done, n, j.name.c_str(),
                   FormatDuration(elapsed_s).c_str());
    };
  RunJobPool(jobs, o);
}

std::string Hash(const std::string& s) { return Hex64(Fnv1a64(s.data(), s.size())); }

// The index of stage `name`, given by option `flag` (--from, --until).
int StageIndex(const std::string& name, const char* flag) {
  for (int i = 0; kStages[i]; ++i)
    if (name == kStages[i]) return i;
  std::string all;
  for (int i = 0; kStages[i]; ++i) all += std::string(i ? ", " : "") + kStages[i];
  throw Error(std::string(flag) + " '" + name + "' is not a stage (stages: " + all + ")");
}

// The last stage to run: --until's, else the last.
int LastStage(const RunCommand& c) {
  return c.until.empty() ? static_cast<int>(std::size(kStages)) - 2
                         : StageIndex(c.until, "--until");
}

// D-learning's options for one seed: the dlearning section's, with the noise
// floor derived (or given) in latent_sampling.json.
DLearningOptions DLearningForSeed(const RunDLearningSection& d, const json& sampling,
                                  std::uint64_t seed) {
  DLearningOptions lo = d.options;
  lo.seed = seed;
  lo.evaluation.lyapunov.min_state_norm =
      JsonNumber(sampling.at("floor"), "latent_sampling.json: floor", JsonRange::Closed(0, 1e6));
  return lo;
}

// Where the policy of a learned controller for one seed lives.
fs::path DLearningSeedDir(const fs::path& dir, const std::vector<std::uint64_t>& seeds,
                          std::uint64_t seed) {
  return seed == seeds.front() ? dir / "policy"
                               : dir / "seeds" / "dlearning" / ("seed" + std::to_string(seed));
}
fs::path PolicyDir(const fs::path& dir, const std::vector<std::uint64_t>& seeds,
                   const std::string& k, std::uint64_t seed) {
  if (k == "dlearning") return DLearningSeedDir(dir, seeds, seed);
  if (k == "clone") return DLearningSeedDir(dir, seeds, seed) / "initial_policy";
  return dir / "baselines" / k / ("seed" + std::to_string(seed));
}
bool IsLearned(const std::string& k) { return IsController(k) && ControllerNamed(k).learned; }

// Removes the temporaries a killed writer left among `paths` (inside the
// directories, and beside the files).
void RemoveStaleTemps(const std::vector<fs::path>& paths) {
  std::error_code ec;
  for (const auto& p : paths) {
    std::vector<fs::path> stale;
    if (fs::is_directory(p, ec)) {
      for (const auto& e : fs::recursive_directory_iterator(p, ec))
        if (IsAtomicTemp(e.path())) stale.push_back(e.path());
    } else if (fs::is_directory(p.parent_path(), ec)) {
      for (const auto& e : fs::directory_iterator(p.parent_path(), ec))
        if (IsAtomicTemp(e.path()) &&
            e.path().filename().string().rfind(p.filename().string() + ".tmp.", 0) == 0)
          stale.push_back(e.path());
    }
    for (const auto& f : stale) fs::remove(f, ec);
  }
}

// The run's configuration, read and checked before any stage runs.
struct RunPlan {
  json config, collect, encoder, latent, dlearn, baselines, evaluate;  ///< as written
  RunLatentSection latent_s;
  RunDLearningSection dlearn_s;
  RunEvaluateSection evaluate_s;
  std::vector<std::uint64_t> seeds;     ///< of every learned controller; the first is D-learning's
  std::vector<std::string> algorithms;  ///< the RL baselines trained
  std::map<std::string, RlOptions> rl_options;
  int workers = 2;    ///< baselines trained at once (within the thread budget)
  CollectOptions co;  ///< the collection's (its scenario is the evaluation's)
};

// The seeds of every learned controller (D-learning, its clone and each baseline).
std::vector<std::uint64_t> ReadSeeds(const json& config, const json& dlearn, const fs::path& file) {
  std::vector<std::uint64_t> seeds;
  if (!config.contains("seeds")) return {dlearn.value("seed", 1ULL)};
  CWP_THROW_IF(!config["seeds"].is_array() || config["seeds"].empty(), file.string(),
               ": seeds must be a non-empty array of positive integers");
  for (const auto& v : config["seeds"]) {
    CWP_THROW_IF(!v.is_number_unsigned() || v.get<std::uint64_t>() < 1, file.string(),
                 ": seeds must be a non-empty array of positive integers, got ", v.dump());
    CWP_THROW_IF(std::find(seeds.begin(), seeds.end(), v.get<std::uint64_t>()) != seeds.end(),
                 file.string(), ": seeds: ", v.dump(), " appears twice");
    seeds.push_back(v.get<std::uint64_t>());
  }
  CWP_THROW_IF(
      dlearn.contains("seed"), file.string(),
      ": dlearning.seed and seeds are both given; the first of seeds is D-learning's seed");
  return seeds;
}

std::vector<std::string> ReadAlgorithms(const json& baselines, const fs::path& file) {
  CWP_THROW_IF(!baselines.is_object(), file.string(), ": baselines must be an object");
  if (!baselines.contains("algorithms")) return kRl;
  CWP_THROW_IF(!baselines["algorithms"].is_array(), file.string(),
               ": baselines.algorithms must be an array");
  std::vector<std::string> algorithms;
  for (const auto& a : baselines["algorithms"]) {
    CWP_THROW_IF(!a.is_string() || !IsRl(a.get<std::string>()), file.string(),
                 ": baselines.algorithms: ", a.dump(),
                 " is not one of bc, ddpg, ddpg_online, td3bc, iql, cql");
    algorithms.push_back(a.get<std::string>());
  }
  return algorithms;
}

// The perturbed camera conditions the evaluate section asks for: (key, its
// camera.stream keys), those given and not empty.
std::vector<std::pair<const char*, const json*>> PerturbedConditions(const RunEvaluateSection& e) {
  std::vector<std::pair<const char*, const json*>> out;
  if (!e.perturbed.empty()) out.emplace_back("perturbed", &e.perturbed);
  if (!e.perturbed_outside.empty()) out.emplace_back("perturbed_outside", &e.perturbed_outside);
  return out;
}

// The collection, camera and encoder sections, and the evaluation's cameras:
// a typo fails here, not an hour in. Errors name `file`.
CollectOptions CheckCollectionSections(const RunPlan& p, const RunCommand& c) {
  CollectOptions co;
  try {
    co = CollectOptionsFromJson(p.collect.value("collect", json::object()));
    const CameraSetup cam = ParseCameraSetup(p.collect, c.config, co.scenario, c.scene, co.seed);
    const EncoderTrainOptions eo = EncoderOptionsFromJson(p.encoder, c.config);
    eo.Validate();
    CWP_THROW_IF(
        eo.encoder.input_width != cam.learn.width || eo.encoder.input_height != cam.learn.height,
        "encoder.encoder.input_width/height ", eo.encoder.input_width, "x", eo.encoder.input_height,
        " differ from the collected frames ", cam.learn.width, "x", cam.learn.height,
        " (collect.camera.width/height)");
    for (const auto& [key, stream] : PerturbedConditions(p.evaluate_s)) {
      json with_stream = p.collect;
      with_stream["camera"]["stream"] = *stream;
      ParseCameraSetup(with_stream, c.config.string() + " (evaluate." + key + ")", co.scenario,
                       c.scene, co.seed);
    }
  } catch (const Error& e) {
    const std::string what = e.what();
    if (what.rfind(c.config.string(), 0) == 0) throw;
    throw Error(c.config.string() + ": " + what);
  }
  return co;
}

// Every RL baseline evaluate.controllers names must be trained.
void CheckControllersTrained(const RunPlan& p, const fs::path& file) {
  for (const auto& k : p.evaluate_s.controllers)
    CWP_THROW_IF(IsRl(k) && !p.rl_options.count(k), file.string(), ": evaluate.controllers: '", k,
                 "' is not trained (add it to baselines.algorithms)");
}

RunPlan ReadRunPlan(const RunCommand& c) {
  RunPlan p;
  p.config = ParseConfig(c.config);
  CheckKeys(p.config,
            {"seeds", "collect", "encoder", "latent", "dlearning", "baselines", "evaluate"}, "",
            c.config);
  p.collect = p.config.value("collect", json::object());
  p.encoder = p.config.value("encoder", json::object());
  p.latent = p.config.value("latent", json::object());
  p.dlearn = p.config.value("dlearning", json::object());
  p.baselines = p.config.value("baselines", json::object());
  p.evaluate = p.config.value("evaluate", json::object());
  p.latent_s = RunLatentTable().Read(p.latent, c.config.string(), "latent");
  p.dlearn_s = ReadRunDLearning(p.dlearn, c.config.string());
  p.evaluate_s = RunEvaluateTable().Read(p.evaluate, c.config.string(), "evaluate");
  p.seeds = ReadSeeds(p.config, p.dlearn, c.config);
  p.algorithms = ReadAlgorithms(p.baselines, c.config);
  for (const auto& a : p.algorithms) p.rl_options[a] = RlOptionsFromJson(p.baselines, a, c.config);
  // Within the thread budget, so that the stage's progress line says what runs.
  p.workers = BudgetedThreads(
      JsonObject(p.baselines, c.config.string(), "baselines").Int("workers", 2, 1, 256));
  CheckKeys(p.collect, {"collect", "camera", "scene"}, "collect", c.config);
  p.co = CheckCollectionSections(p, c);
  CheckControllersTrained(p, c.config);
  CWP_THROW_IF(p.dlearn_s.mode == "online" && p.seeds.size() > 1, c.config.string(),
               ": several seeds need dlearning.mode offline (online flights per seed are not "
               "budgeted)");
  return p;
}

// Where a run's outputs are.
struct RunFiles {
  explicit RunFiles(const fs::path& d)
      : dir(d),
        data(d / "data.h5"),
        encoder(d / "encoder"),
        latent_csv(d / "latent.csv"),
        policy(d / "policy"),
        ablation(d / "policy_no_trust_region"),
        baselines(d / "baselines"),
        eval(d / "eval") {}
  fs::path dir, data, encoder, latent_csv, policy, ablation, baselines, eval;
  fs::path Config(const std::string& name) const { return dir / "config" / (name + ".json"); }
  fs::path Stamp(int stage) const {
    return dir / "stages" / (std::string(kStages[stage]) + ".json");
  }
};

// What a stage reads and writes.
struct StageContext {
  const RunCommand& c;
  const RunPlan& p;
  const RunFiles& f;
  bool resume = false;        ///< not forced by --from: the encoder may resume from its checkpoint
  JobChannel* job = nullptr;  ///< a job of several processes: rank 0 runs every stage, the others
                              ///< join the split ones
  std::string key;            ///< the stage's cache key (rank 0; the others learn it)
  /// Neither forced by --from nor after a stage that ran: the baselines and the
  /// evaluation keep the units an earlier run of theirs finished (rank 0).
  bool keep_units = false;
  bool writer() const { return !job || job->rank() == 0; }
};

// How long a process of a job waits for rank 0 to reach the next stage: the
// stages between the distributed ones (D-learning, the baselines) take hours at
// paper scale. A rank 0 that dies closes the store and ends the wait at once.
constexpr double kStageWait_s = 7 * 24 * 3600.0;

void CollectStage(const StageContext& x) {
  const fs::path cfg = x.f.Config("collect");
  WriteFileAtomic(cfg, x.p.collect.dump(1) + "\n");
  CollectCommand cc;
  cc.config = cfg;
  cc.out = x.f.dir;  // writes dir/data.h5
  cc.scene = x.c.scene;
  cc.quiet = x.c.quiet;
  RunCollectCommand(cc);
}

void EncoderStage(const StageContext& x) {
  // The other processes of a job read the same section from a file of their own.
  const fs::path cfg = x.writer() ? x.f.Config("encoder")
                                  : fs::temp_directory_path() /
                                        ("cwp_run_" + std::to_string(::getpid()) + "_encoder.json");
  WriteFileAtomic(cfg, x.p.encoder.dump(1) + "\n");
  TrainEncoderCommand tc;
  tc.data = x.f.data;
  tc.out = x.f.encoder;
  tc.config = cfg;
  tc.quiet = x.c.quiet;
  tc.job = x.job;
  tc.continue_hint = "rerun cwp run to continue from there";
  tc.resume = x.resume && fs::exists(x.f.encoder / "checkpoint.json");
  if (x.job) {
    if (!x.writer()) {
      RunTrainEncoderCommand(tc);
      fs::remove(cfg);
      return;
    }
    // A job of several processes trains from the start (TrainEncoder refuses
    // to resume across processes).
    if (tc.resume && !x.c.quiet)
      std::fprintf(stderr, "[run] encoder: %d processes; training from scratch\n", x.job->size());
    if (tc.resume) fs::remove_all(x.f.encoder);
    tc.resume = false;
  }
  try {
    RunTrainEncoderCommand(tc);
  } catch (const EncoderCheckpointError& e) {
    if (!tc.resume) throw;
    // A checkpoint of other options or data, or a damaged one: start over. Any
    // other failure (an interruption, a full disk) ends the stage with the
    // checkpoint kept for the next run.
    if (!x.c.quiet)
      std::fprintf(stderr, "[run] encoder: cannot resume (%s); training from scratch\n", e.what());
    fs::remove_all(x.f.encoder);
    tc.resume = false;
    RunTrainEncoderCommand(tc);
  }
}

// Every frame encoded once; the stride and the noise floor derived from the
// encoder's jitter on this data (docs/pipeline.md), unless given.
void LatentStage(const StageContext& x) {
  const fs::path frames_csv = x.f.dir / "latent_frames.csv";
  WriteLatentCsv(x.f.data, x.f.encoder, frames_csv, 1, x.c.quiet);
  const Dataset frames = ReadCsv(frames_csv);
  const RunLatentSection& latent = x.p.latent_s;
  const double snr = latent.snr;
  const LatentSampling derived = DeriveLatentSampling(frames, snr);
  const bool stride_given = latent.stride > 0;
  const bool floor_given = latent.min_state_norm >= 0;
  const int stride = stride_given ? latent.stride : derived.stride;
  const double floor = floor_given ? latent.min_state_norm : derived.floor;
  WriteCsv(x.f.latent_csv, SubsampleLatent(frames, stride));
  WriteJson(x.f.dir / "latent_sampling.json",
            {{"format", "cwp-latent-sampling"},
             {"schema_version", 1},
             {"stride", stride},
             {"floor", floor},
             {"stride_source", stride_given ? "config" : "derived"},
             {"floor_source", floor_given ? "config" : "derived"},
             {"derived_stride", derived.stride},
             {"derived_floor", derived.floor},
             {"jitter_sigma", derived.jitter_sigma},
             {"chord_median", derived.chord_median},
             {"frame_period_s", derived.frame_period_s},
             {"snr", snr},
             {"frames", derived.frames},
             {"rule",
              "floor = snr * sigma * sqrt(n); stride = smallest s with median |e(i+s) - e(i)| >= "
              "snr * sigma * sqrt(2n) above the floor; sigma from second differences at the frame "
              "rate"}});
  if (!x.c.quiet)
    std::fprintf(
        stderr, "[run] latent: jitter %.3g per component -> noise floor %.3g, stride %d (%.2f s)\n",
        derived.jitter_sigma, floor, stride, stride * derived.frame_period_s);
}

// Rank 0 removes a stage's earlier outputs before any process writes into them;
// in a job that is a step, so a failure there ends the stage on every process.
void ClearForTheStage(const StageContext& x, const std::vector<fs::path>& dirs) {
  auto clear = [&] {
    if (x.writer())
      for (const auto& d : dirs) fs::remove_all(d);
    return std::string();
  };
  if (x.job)
    x.job->Step(clear, {});
  else
    clear();
}

// The units of a stage that resumes unit by unit (the baselines' jobs, the
// evaluations) this process must still run, and its journal of those it ends.
class StageUnits {
 public:
  StageUnits(std::set<std::string> finished, std::unique_ptr<StageJournal> journal)
      : finished_(std::move(finished)), journal_(std::move(journal)) {}
  bool Finished(const std::string& unit) const { return finished_.count(unit) > 0; }
  /// Records `unit`, which wrote `dir`, as finished (a process without a
  /// journal records nothing).
  void Finish(const std::string& unit, const fs::path& dir) const {
    if (journal_) journal_->Finish(unit, dir);
  }

 private:
  std::set<std::string> finished_;
  std::unique_ptr<StageJournal> journal_;
};

// Prepares a stage that resumes unit by unit: rank 0 keeps the units recorded
// in `journal_dir` under this stage's key whose files verify (x.keep_units),
// and otherwise removes the stage's earlier outputs `dirs` (which hold
// `journal_dir`); in a job it then tells every process the key and the units
// kept, so that all skip the same ones. Rank 0 records the units it finishes in
// its journal; so does every other process when `workers_write` (the baselines:
// each job writes its own directory, on whichever process runs it).
StageUnits PrepareStageUnits(const StageContext& x, const char* stage, const fs::path& journal_dir,
                             const std::vector<fs::path>& dirs, bool workers_write) {
  std::set<std::string> kept;
  auto prepare = [&] {
    if (!x.writer()) return std::string();
    std::vector<std::string> notes;
    if (x.keep_units) kept = FinishedUnits(journal_dir, x.key, &notes);
    if (!x.c.quiet)
      for (const auto& n : notes) std::fprintf(stderr, "[run] %-9s %s\n", stage, n.c_str());
    if (kept.empty())
      for (const auto& d : dirs) fs::remove_all(d);
    else if (!x.c.quiet)
      std::fprintf(stderr, "[run] %-9s %zu unit(s) finished by an earlier run kept\n", stage,
                   kept.size());
    EnsureDirectory(journal_dir);
    return std::string();
  };
  std::string key = x.key;
  if (x.job) {
    x.job->Step(prepare, {});
    const json k = json::parse(x.job->Broadcast(
        std::string(stage) + "/units",
        x.writer() ? json{{"key", key}, {"units", kept}}.dump() : std::string(), kStageWait_s));
    key = k.at("key").get<std::string>();
    kept = k.at("units").get<std::set<std::string>>();
  } else {
    prepare();
  }
  const bool own_journal = workers_write || x.writer();
  return StageUnits(std::move(kept), own_journal ? std::make_unique<StageJournal>(
                                                       journal_dir, x.job ? x.job->rank() : 0, key)
                                                 : nullptr);
}

// In a job the ablation is learned by rank 1 while rank 0 learns the policy;
// each writes its own directory.
void DLearningStage(const StageContext& x) {
  const json sampling = ParseConfig(x.f.dir / "latent_sampling.json");
  const DLearningOptions lo = DLearningForSeed(x.p.dlearn_s, sampling, x.p.seeds.front());
  ClearForTheStage(x, {x.f.policy, x.f.ablation});  // no mix of an earlier mode's files
  const int rank = x.job ? x.job->rank() : 0;
  const int ablation_rank = x.job ? 1 : 0;
  const bool online = x.p.dlearn_s.mode == "online";
  LearnCommand lc;
  lc.data = {x.f.latent_csv};
  lc.out = x.f.policy;
  lc.quiet = x.c.quiet;
  lc.options = lo;
  auto part = [&] {
    if (rank == 0 && online) {
      OnlineImagesCommand oc;
      oc.latent_csv = x.f.latent_csv;
      oc.encoder = x.f.encoder;
      oc.out = x.f.policy;
      oc.options = lo;
      oc.vehicle = x.p.evaluate_s.vehicle;
      oc.scenario = x.p.co.scenario;
      oc.stride = sampling.at("stride").get<int>();
      oc.seed =
          x.p.seeds.front() * 1000003ULL + 11;  // flights: a stream apart from the evaluation's
      oc.scene = x.c.scene;
      oc.flight_threads = x.p.evaluate_s.threads;
      oc.quiet = x.c.quiet;
      RunOnlineImagesCommand(oc);
    } else if (rank == 0) {
      RunLearnCommand(lc);
    }
    if (online || !x.p.dlearn_s.ablation || rank != ablation_rank) return std::string();
    // Ablation: the same learning without the trust region and support band.
    LearnCommand ab = lc;
    ab.out = x.f.ablation;
    ab.options.trust_weight = 0.0;
    if (!x.c.quiet) std::fprintf(stderr, "[run] dlearning ablation: no trust region\n");
    RunLearnCommand(ab);
    return std::string();
  };
  if (x.job)
    x.job->Step(part, {}, kStageWait_s);
  else
    part();
}

// The job that trains baseline `a` for seed `s`.
PoolJob BaselineJob(const StageContext& x, const json& sampling, const std::string& a,
                    std::uint64_t s) {
  const fs::path out = PolicyDir(x.f.dir, x.p.seeds, a, s);
  RlOptions ro = x.p.rl_options.at(a);
  ro.seed = s;
  ro.num_threads = 1;
  const std::string name = a + " seed " + std::to_string(s);
  if (a == "ddpg_online") {
    const json own = x.p.baselines.value("ddpg_online", json::object());
    OnlineRlCommand oc;
    oc.latent_csv = x.f.latent_csv;
    oc.encoder = x.f.encoder;
    oc.out = out;
    oc.options = ro;
    oc.vehicle = x.p.evaluate_s.vehicle;
    oc.scenario = x.p.co.scenario;
    oc.stride = sampling.at("stride").get<int>();
    oc.rounds = own.value("rounds", oc.rounds);
    oc.flights_per_round = own.value("flights_per_round", oc.flights_per_round);
    oc.seed = s;
    oc.scene = x.c.scene;
    return {name, false, [oc] { RunOnlineRlCommand(oc); }};
  }
  TrainRlCommand rc;
  rc.data = x.f.latent_csv;
  rc.out = out;
  rc.options = ro;
  rc.quiet = true;
  return {name, false, [rc] { RunTrainRlCommand(rc); }};
}

// The jobs of `all` this process runs: in a job of N processes, every N-th from
// its rank (the D-learning seeds first, so that they spread too); each job
// writes its own directory, the same bytes whichever process runs it.
std::vector<PoolJob> ShareOfProcess(const std::vector<PoolJob>& all, const JobChannel* job) {
  if (!job) return all;
  std::vector<PoolJob> mine;
  for (size_t i = job->rank(); i < all.size(); i += job->size()) mine.push_back(all[i]);
  return mine;
}

// Each job of the baselines stage writes its own directory `out`, starting
// from none (a job killed before its end leaves some of its files), and is
// recorded in `units` once its files are written.
PoolJob ResumableJob(PoolJob job, const fs::path& out, const StageUnits& units) {
  job.run = [run = std::move(job.run), out, name = job.name, &units] {
    fs::remove_all(out);
    run();
    units.Finish(name, out);
  };
  return job;
}

// D-learning for the other seeds (worker 0, in order) and every baseline for
// every seed, `workers` at a time, but those an earlier run of the stage
// finished; in a job, shared out between the processes.
void BaselinesStage(const StageContext& x) {
  const StageUnits units =
      PrepareStageUnits(x, "baselines", x.f.baselines, {x.f.baselines, x.f.dir / "seeds"}, true);
  const json sampling = ParseConfig(x.f.dir / "latent_sampling.json");
  const auto& seeds = x.p.seeds;
  std::vector<PoolJob> jobs;
  for (size_t k = 1; k < seeds.size(); ++k) {
    LearnCommand lc;
    lc.data = {x.f.latent_csv};
    lc.out = DLearningSeedDir(x.f.dir, seeds, seeds[k]);
    lc.quiet = true;
    lc.options = DLearningForSeed(x.p.dlearn_s, sampling, seeds[k]);
    lc.options.num_threads = 1;
    jobs.push_back(ResumableJob(
        {"dlearning seed " + std::to_string(seeds[k]), true, [lc] { RunLearnCommand(lc); }}, lc.out,
        units));
  }
  for (const auto s : seeds)
    for (const auto& a : x.p.algorithms)
      jobs.push_back(
          ResumableJob(BaselineJob(x, sampling, a, s), PolicyDir(x.f.dir, seeds, a, s), units));
  const size_t all = jobs.size();
  std::erase_if(jobs, [&](const PoolJob& j) { return units.Finished(j.name); });
  const std::vector<PoolJob> mine = ShareOfProcess(jobs, x.job);
  if (!x.c.quiet)
    std::fprintf(stderr,
                 "[run] baselines: %zu jobs (%zu algorithms x %zu seeds, D-learning for %zu "
                 "more seeds)%s%s on %d workers\n",
                 all, x.p.algorithms.size(), seeds.size(), seeds.size() - 1,
                 jobs.size() < all ? (", " + std::to_string(jobs.size()) + " to run").c_str() : "",
                 x.job ? (", " + std::to_string(mine.size()) + " in this process").c_str() : "",
                 x.p.workers);
  if (x.job)
    x.job->Step(
        [&] {
          RunJobs(mine, x.p.workers, x.c.quiet, x.job);
          return std::string();
        },
        {}, kStageWait_s);
  else
    RunJobs(mine, x.p.workers, x.c.quiet);
  if (!x.writer()) return;
  json summary = {{"format", "cwp-run-baselines"},
                  {"schema_version", 1},
                  {"seeds", seeds},
                  {"algorithms", json::object()}};
  for (const auto& a : x.p.algorithms)
    summary["algorithms"][a] = RlOptionsJson(x.p.rl_options.at(a));
  RemoveJournals(x.f.baselines);
  WriteJson(x.f.baselines / "summary.json", summary);
}

// One camera condition of the evaluation: where its results go and the camera
// configuration it flies with ("" for the encoder's own).
struct Condition {
  fs::path out, cam_cfg;
  bool images_only;  ///< the held-out starts of the image controllers only
};

// The clean condition (the encoder's camera and scene with evaluate.camera on
// top) and a perturbed one per evaluate.perturbed (within the encoder's training
// augmentations) and evaluate.perturbed_outside (outside them).
std::vector<Condition> EvaluationConditions(const StageContext& x, const fs::path& tmp) {
  const bool write = x.writer();  // the other processes of a job read rank 0's files
  const json rep = ParseConfig(x.f.encoder / "encoder_report.json");
  json clean_cfg = ConfigFromRenderJson(rep.at("render"));
  const json& camera_override = x.p.evaluate_s.camera;
  for (auto it = camera_override.begin(); it != camera_override.end(); ++it)
    clean_cfg["camera"][it.key()] = *it;
  fs::path cam_cfg;
  if (!camera_override.empty()) {
    cam_cfg = x.f.Config("evaluate_camera");
    if (write) WriteFileAtomic(cam_cfg, clean_cfg.dump(1) + "\n");
  }
  std::vector<Condition> conditions = {{tmp, cam_cfg, false}};
  for (const auto& [key, stream] : PerturbedConditions(x.p.evaluate_s)) {
    json cfg = clean_cfg;
    for (const auto& [k, v] : stream->items()) cfg["camera"]["stream"][k] = v;
    const fs::path p = x.f.Config("evaluate_camera_" + std::string(key));
    if (write) WriteFileAtomic(p, cfg.dump(1) + "\n");
    conditions.push_back({tmp / key, p, true});
  }
  return conditions;
}

// One evaluation of controller `k`: every run to the same horizon, so that final
// errors compare; the held-out set adds starts outside the training box
// (extrapolation) on clean images when `extrapolate`.
void EvaluateController(const StageContext& x, const std::string& k, const fs::path& policy,
                        const fs::path& cam, bool grid, bool clean, const fs::path& out,
                        bool extrapolate = true) {
  const RunEvaluateSection& ev = x.p.evaluate_s;
  EvaluateCommand ec;
  ec.controller = ControllerNamed(k).flies_as;
  ec.vehicle = ev.vehicle;
  ec.random_starts = clean || ev.perturbed_starts < 0 ? ev.random_starts : ev.perturbed_starts;
  ec.extrapolation_starts = clean && extrapolate ? ev.extrapolation_starts : 0;
  ec.extrapolation_scale = ev.extrapolation_scale;
  ec.horizon_s = ev.horizon_s;
  ec.scenario = x.p.co.scenario;  // the collection's grid and box
  ec.seed = ev.seed;
  ec.threads = ev.threads;
  ec.no_grid = !grid;
  ec.encoder = x.f.encoder;
  ec.policy = policy;
  ec.scene = x.c.scene;
  if (k != "pbvs") ec.config = cam;
  ec.out = out;
  ec.quiet = x.c.quiet;
  ec.job = x.job;
  RunEvaluateCommand(ec);
}

// D-learning's policy after each iteration whose candidate was kept (the last is
// the final policy, flown anyway), and the ablation: (results subdirectory, policy).
std::vector<std::pair<std::string, fs::path>> DLearningVariants(const StageContext& x) {
  std::vector<std::pair<std::string, fs::path>> variants;
  const auto& ks = x.p.evaluate_s.controllers;
  if (std::find(ks.begin(), ks.end(), "dlearning") == ks.end()) return variants;
  const json rep = ParseConfig(x.f.policy / "report.json");
  const auto& its = rep.at("iterations");
  for (size_t k = 0; k + 1 < its.size(); ++k)
    if (its[k].at("policy_accepted").get<bool>())
      variants.emplace_back("iterations/" + std::to_string(k + 1),
                            x.f.policy / "iterations" / std::to_string(k + 1));
  if (fs::exists(x.f.ablation / "policy.json"))
    variants.emplace_back("no_trust_region", x.f.ablation);
  return variants;
}

// In a job every process walks the same evaluations in the same order, each
// split across the processes (RunEvaluateCommand); rank 0 writes them. They
// are built in eval.part/, renamed to eval/ when all are done; each one
// finished is kept for a rerun after a kill (StageUnits).
void EvaluateStage(const StageContext& x) {
  const fs::path tmp = x.f.dir / "eval.part";
  if (x.writer()) fs::remove_all(x.f.eval);
  const StageUnits units = PrepareStageUnits(x, "evaluate", tmp, {tmp}, false);
  const std::vector<Condition> conditions = EvaluationConditions(x, tmp);
  if (x.job) x.job->Broadcast("evaluate/cameras", "written", kStageWait_s);
  // One evaluation into `out`, unless an earlier run of the stage finished it.
  auto evaluate = [&](const std::string& k, const fs::path& policy, const fs::path& cam, bool grid,
                      bool clean, const fs::path& out, bool extrapolate = true) {
    const std::string unit = out.lexically_relative(tmp).generic_string();
    if (units.Finished(unit)) return;
    if (x.writer()) fs::remove_all(out);
    EvaluateController(x, k, policy, cam, grid, clean, out, extrapolate);
    if (x.writer()) units.Finish(unit, out);
  };
  for (const auto& [sub, pdir] : DLearningVariants(x))
    evaluate("dlearning", pdir, conditions.front().cam_cfg, false, true, tmp / sub, false);
  // The training grid is flown by evaluate.grid_controllers only (and never in
  // the perturbed conditions: it is the training set and would double the
  // stage's time); every controller flies the held-out starts.
  const auto& grid_controllers = x.p.evaluate_s.grid_controllers;
  const bool grid = !x.p.evaluate_s.no_grid;
  const auto& seeds = x.p.seeds;
  for (const auto& cond : conditions) {
    for (const auto& k : x.p.evaluate_s.controllers) {
      if (cond.images_only && k == "pbvs") continue;  // reads no images
      const bool on_grid =
          grid && !cond.images_only &&
          std::find(grid_controllers.begin(), grid_controllers.end(), k) != grid_controllers.end();
      evaluate(k, IsLearned(k) ? PolicyDir(x.f.dir, seeds, k, seeds.front()) : fs::path(),
               cond.cam_cfg, on_grid, !cond.images_only, cond.out / k);
    }
    // The other seeds of every learned controller, on the held-out starts.
    for (size_t si = 1; si < seeds.size(); ++si)
      for (const auto& k : x.p.evaluate_s.controllers)
        if (IsLearned(k))
          evaluate(k, PolicyDir(x.f.dir, seeds, k, seeds[si]), cond.cam_cfg, false,
                   !cond.images_only, cond.out / "seeds" / std::to_string(seeds[si]) / k);
  }
  if (x.writer()) {
    RemoveJournals(tmp);
    RenameDurably(tmp, x.f.eval);
  }
}

void ReportStage(const StageContext& x) {
  WriteRunReport(x.f.dir, x.p.evaluate_s.controllers, x.p.config);
}

using StageFn = void (*)(const StageContext&);
constexpr StageFn kStageFns[] = {CollectStage,   EncoderStage,  LatentStage, DLearningStage,
                                 BaselinesStage, EvaluateStage, ReportStage};
static_assert(std::size(kStageFns) + 1 == std::size(kStages));

// The inputs of every stage's cache key: its section of the config, with what
// else it depends on.
std::vector<json> StageSections(const RunPlan& p, const RunCommand& c) {
  return {json{{"collect", p.collect}, {"scene", c.scene}},
          p.encoder,
          p.latent,
          json{{"dlearning", p.dlearn}, {"seed", p.seeds.front()}},
          json{{"baselines", p.baselines}, {"seeds", p.seeds}, {"dlearning", p.dlearn}},
          json{{"evaluate", p.evaluate}, {"scene", c.scene}},
          json::object()};
}

// What must exist for a stage to be up to date (outputs) and everything it
// writes (files, or directories taken whole): its manifest, the stamp, lists
// the SHA-256 of every file under the latter.
struct StageFiles {
  std::vector<fs::path> outputs, owned;
};
std::vector<StageFiles> StageFileLists(const RunFiles& f) {
  const fs::path& d = f.dir;
  return {{{f.data}, {f.data, f.Config("collect")}},
          {{f.encoder / "encoder.json", f.encoder / "encoder_report.json"},
           {f.encoder, f.Config("encoder")}},
          {{f.latent_csv, d / "latent_sampling.json"},
           {d / "latent_frames.csv", f.latent_csv, d / "latent_sampling.json"}},
          {{f.policy / "policy.json", f.policy / "report.json"}, {f.policy, f.ablation}},
          {{f.baselines / "summary.json"}, {f.baselines, d / "seeds"}},
          {{f.eval},
           {f.eval, d / "eval.part", f.Config("evaluate_camera"),
            f.Config("evaluate_camera_perturbed"), f.Config("evaluate_camera_perturbed_outside")}},
          {{d / "report.html", d / "metrics.json"},
           {d / "report.html", d / "metrics.json", d / "figures"}}};
}

// Whether stage `s` can be skipped: asked for (before --from), its outputs
// there, its stamp's key `key` and every file of its manifest unchanged. Sets
// `why_not` when a stamp exists but does not hold.
bool StageIsFresh(const RunFiles& f, int s, bool before_from, const StageFiles& files,
                  const std::string& key, std::string& why_not) {
  const fs::path stamp = f.Stamp(s);
  bool fresh = before_from && fs::exists(stamp);
  for (const auto& o : files.outputs) fresh = fresh && fs::exists(o);
  if (!fresh) return false;
  try {
    const json j = ReadJsonFile(stamp);
    CheckJsonSeal(j, stamp);
    if (j.value("key", "") != key) return false;
    CWP_THROW_IF(!j.contains("sha256"), stamp.string(), ": no manifest (written by an older cwp)");
    VerifyFileManifest(f.dir, j["sha256"], stamp);
    return true;
  } catch (const std::exception& e) {
    why_not = e.what();
    return false;
  }
}

// The stamp is the stage's manifest, written last: it makes the outputs valid.
void WriteStageStamp(const RunFiles& f, int s, const std::string& key, double secs,
                     const StageFiles& files) {
  json stamp = {{"format", "cwp-run-stage"}, {"schema_version", 2},
                {"stage", kStages[s]},       {"key", key},
                {"seconds", secs},           {"sha256", FileManifest(f.dir, files.owned)}};
  SealJson(stamp);
  WriteFileAtomic(f.Stamp(s), stamp.dump(1) + "\n");
}

// The stages a job splits across its processes: the encoder's training, the
// D-learning ablation, the baselines' (and the other seeds') training jobs and
// the evaluation's rollouts. The others run on rank 0 alone.
constexpr bool kDistributedStage[] = {false, true, false, true, true, true, false};
static_assert(std::size(kDistributedStage) + 1 == std::size(kStages));

// Joins the job of --world-size/--rank/--master (or the launcher's variables),
// if any: every process must run the same config on the same --out, and see
// rank 0's files there (a shared directory; rank 0 writes a token the others
// read back).
std::unique_ptr<JobChannel> JoinJob(const RunCommand& c, const RunPlan& plan, const RunFiles& f) {
  const DistributedOptions d =
      DistributedOptions::FromFlagsOrEnvironment(c.world_size, c.rank, c.master);
  if (!d.enabled() || c.check) return nullptr;
  auto job = std::make_unique<JobChannel>(d);
  job->Agree("run (config, --scene, --from, --until, --out)",
             plan.config.dump() + "\n" + c.scene + "\n" + c.from + "\n" + c.until + "\n" +
                 fs::absolute(c.out).lexically_normal().string());
  const fs::path token_file = f.dir / "stages" / "job_token";
  const bool existed = fs::exists(f.dir);
  try {
    job->Step(
        [&] {
          if (job->rank() == 0) {
            EnsureDirectory(f.dir / "stages");
            const std::string token =
                Hash(std::to_string(::getpid()) + "|" + d.master + "|" +
                     std::to_string(std::chrono::steady_clock::now().time_since_epoch().count()));
            WriteFileAtomic(token_file, token);
            job->Broadcast("run/token", token, d.timeout_s);
          } else {
            const std::string token = job->Broadcast("run/token", "", d.timeout_s);
            CWP_THROW_IF(!fs::exists(token_file) || ReadFile(token_file) != token, "rank ",
                         job->rank(), " does not see rank 0's --out ", c.out.string(),
                         " (the processes of a run share one directory: docs/distributed.md)");
          }
          return std::string();
        },
        {});
  } catch (const std::exception&) {
    if (job->rank() == 0 && !existed) fs::remove_all(f.dir);  // nothing left behind
    throw;
  }
  if (job->rank() == 0) fs::remove(token_file);
  return job;
}

// A process of the job other than rank 0: waits for rank 0 at every stage and
// joins the distributed ones it runs; writes nothing under --out.
int FollowRankZero(const RunCommand& c, const RunPlan& plan, const RunFiles& f, JobChannel& job) {
  for (int s = 0;; ++s) {  // the stages' decisions, then the run's outcome
    const std::string decision = job.Broadcast("run/stage/" + std::to_string(s), "", kStageWait_s);
    CWP_THROW_IF(decision.rfind("failed: ", 0) == 0, "distributed run: rank 0 ", decision);
    if (!kStages[s] || decision == "done") break;  // "done" early: rank 0's --until
    if (decision != "run" || !kDistributedStage[s]) continue;
    if (!c.quiet)
      std::fprintf(stderr, "[run rank %d] %-9s joining rank 0\n", job.rank(), kStages[s]);
    ConfigureThreads(0);
    kStageFns[s](StageContext{c, plan, f, false, &job, {}, false});  // rank 0 decides
  }
  return 0;
}

// Rank 0 (or the one process): every stage in order, from its cache when fresh.
// In a job, each stage's decision is posted before the stage starts, and a
// failure is posted in place of the next decision, so that no process waits for
// a stage that will not come.
int RunStages(const RunCommand& c, const RunPlan& plan, const RunFiles& f, JobChannel* job) {
  const int from =
      c.from.empty() ? static_cast<int>(std::size(kStages)) : StageIndex(c.from, "--from");
  const int last = LastStage(c);
  const std::vector<json> sections = StageSections(plan, c);
  const std::vector<StageFiles> files = StageFileLists(f);
  std::string key = Hash("cwp-run v" + std::to_string(kVersion));
  const auto t_all = std::chrono::steady_clock::now();
  bool ran_earlier = false;
  int posted = 0;  // stage decisions posted to the job
  auto post = [&](const std::string& decision) {
    if (job) job->Broadcast("run/stage/" + std::to_string(posted), decision, kStageWait_s);
    ++posted;
  };
  try {
    for (int s = 0; kStages[s]; ++s) {
      const std::string name = kStages[s];
      if (s > last) {  // --until: the later stages are left as they are
        if (c.check) std::printf("%-9s not asked (--until %s)\n", name.c_str(), c.until.c_str());
        continue;
      }
      key = Hash(key + "|" + name + "|" + sections[s].dump());
      std::string why_not;
      // A stage that reruns invalidates every later one (its outputs are their inputs).
      const bool upstream_ran = ran_earlier;
      const bool fresh = !ran_earlier && StageIsFresh(f, s, s < from, files[s], key, why_not);
      ran_earlier = ran_earlier || !fresh;
      if (c.check) {
        std::printf("%-9s %s\n", name.c_str(), fresh ? "up to date" : "would run");
        continue;
      }
      post(fresh ? "skip" : "run");
      if (fresh) {
        if (!c.quiet) std::fprintf(stderr, "[run] %-9s up to date (skipped)\n", name.c_str());
        continue;
      }
      if (!why_not.empty() && !c.quiet)
        std::fprintf(stderr, "[run] %-9s rerun: %s\n", name.c_str(), why_not.c_str());
      // This stage's stamp and every later one go before any output changes, so a
      // kill from here on can never leave a later stage stamped on outputs that
      // are about to be replaced.
      for (int later = s; kStages[later]; ++later) RemoveDurably(f.Stamp(later));
      RemoveStaleTemps(files[s].owned);
      if (!c.quiet) std::fprintf(stderr, "[run] %-9s ...\n", name.c_str());
      // Every stage starts from the same thread settings (libtorch on all cores,
      // OpenBLAS on one), whichever stages ran before it in this process: the
      // order of floating-point sums, hence the output bytes, depend on them, and
      // a run resumed after a kill must give the bytes of an uninterrupted one.
      ConfigureThreads(0);
      const auto t0 = std::chrono::steady_clock::now();
      kStageFns[s](StageContext{c, plan, f, s < from, job, key, s < from && !upstream_ran});
      const double secs =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      WriteStageStamp(f, s, key, secs, files[s]);
      if (!c.quiet) std::fprintf(stderr, "[run] %-9s done in %.1f s\n", name.c_str(), secs);
    }
    if (!c.check) post("done");
  } catch (const std::exception& e) {
    if (job && posted < static_cast<int>(std::size(kStages)))
      post(std::string("failed: ") + e.what());
    throw;
  }
  if (c.check) return 0;
  const double total_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t_all).count();
  if (!c.quiet && kStages[last + 1])
    std::fprintf(stderr, "[run] stopped after %s (--until) in %.1f s; rerun without it to go on\n",
                 kStages[last], total_s);
  else if (!c.quiet)
    std::fprintf(stderr, "[run] finished in %.1f s -> %s/report.html\n", total_s,
                 f.dir.string().c_str());
  return 0;
}

}  // namespace

const char* const* RunStageNames() { return kStages; }

int RunPipelineCommand(const RunCommand& c) {
  const RunPlan plan = ReadRunPlan(c);
  CWP_THROW_IF(c.out.empty(), "--out: an output directory is required");
  // Unknown stages, or --from after --until, are refused before anything runs.
  const int last = LastStage(c);
  CWP_THROW_IF(!c.from.empty() && StageIndex(c.from, "--from") > last, "--from ", c.from,
               " comes after --until ", c.until, ": no stage would run");
  const RunFiles f(c.out);
  const std::unique_ptr<JobChannel> job = JoinJob(c, plan, f);
  if (job && job->rank() != 0) return FollowRankZero(c, plan, f, *job);
  if (!c.check) {
    EnsureDirectory(f.dir / "stages");
    EnsureDirectory(f.dir / "config");
  }
  return RunStages(c, plan, f, job.get());
}

}  // namespace cwp
