#include "cwp/app/run_command.h"

#include <chrono>
#include <cstdio>
#include <fstream>

#include <nlohmann/json.hpp>

#include "cwp/app/camera_setup.h"
#include "cwp/app/commands.h"
#include "cwp/app/encoder_commands.h"
#include "cwp/app/run_report.h"
#include "cwp/app/sim_commands.h"
#include "cwp/core/error.h"
#include "cwp/core/hash.h"
#include "cwp/core/file_util.h"

namespace cwp {
namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

constexpr const char* kStages[] = {"collect", "encoder", "latent", "dlearning", "evaluate", "report", nullptr};
constexpr int kVersion = 1;  // bump when a stage's meaning changes

std::string Hash(const std::string& s) { return Hex64(Fnv1a64(s.data(), s.size())); }

int StageIndex(const std::string& name) {
  for (int i = 0; kStages[i]; ++i)
    if (name == kStages[i]) return i;
  std::string all;
  for (int i = 0; kStages[i]; ++i) all += std::string(i ? ", " : "") + kStages[i];
  throw Error("--from '" + name + "' is not a stage (stages: " + all + ")");
}

}  // namespace

const char* const* RunStageNames() { return kStages; }

int RunPipelineCommand(const RunCommand& c) {
  const json config = ParseConfig(c.config);
  CheckKeys(config, {"collect", "encoder", "latent", "dlearning", "evaluate"}, "", c.config);
  const json collect = config.value("collect", json::object());
  const json encoder = config.value("encoder", json::object());
  const json latent = config.value("latent", json::object());
  const json dlearn = config.value("dlearning", json::object());
  const json evaluate = config.value("evaluate", json::object());
  CheckKeys(latent, {"stride", "min_state_norm"}, "latent", c.config);
  CheckKeys(dlearn, {"iterations", "seed", "hidden", "d_steps", "policy_steps", "trust_region", "threads"},
            "dlearning", c.config);
  CheckKeys(evaluate, {"vehicle", "random_starts", "seed", "controllers", "no_grid", "camera"}, "evaluate",
            c.config);
  CWP_THROW_IF(c.out.empty(), "--out: an output directory is required");
  const int from = c.from.empty() ? static_cast<int>(std::size(kStages)) : StageIndex(c.from);
  // Validate the evaluation's controller list up front (no partial pipeline on a typo).
  std::vector<std::string> controllers = {"dlearning", "mlvs", "pbvs", "photometric"};
  if (evaluate.contains("controllers")) {
    CWP_THROW_IF(!evaluate["controllers"].is_array(), c.config.string(), ": evaluate.controllers must be an array");
    controllers = evaluate["controllers"].get<std::vector<std::string>>();
    for (const auto& k : controllers)
      CWP_THROW_IF(k != "dlearning" && k != "mlvs" && k != "pbvs" && k != "photometric", c.config.string(),
                   ": evaluate.controllers: '", k, "' is not one of dlearning, mlvs, pbvs, photometric");
  }

  const fs::path dir = c.out;
  EnsureDirectory(dir / "stages");
  EnsureDirectory(dir / "config");
  const json sections[] = {json{{"collect", collect}, {"scene", c.scene}}, encoder, latent, dlearn,
                           json{{"evaluate", evaluate}, {"scene", c.scene}}, json::object()};
  const fs::path data = dir / "data.h5", enc_dir = dir / "encoder", latent_csv = dir / "latent.csv",
                 policy_dir = dir / "policy", eval_dir = dir / "eval";
  const std::vector<fs::path> outputs[] = {{data},
                                           {enc_dir / "encoder.json", enc_dir / "encoder_report.json"},
                                           {latent_csv},
                                           {policy_dir / "policy.json", policy_dir / "report.json"},
                                           {eval_dir},
                                           {dir / "report.html", dir / "metrics.json"}};
  std::string key = Hash("cwp-run v" + std::to_string(kVersion));
  const auto t_all = std::chrono::steady_clock::now();
  json timings = json::object();
  for (int s = 0; kStages[s]; ++s) {
    const std::string name = kStages[s];
    key = Hash(key + "|" + name + "|" + sections[s].dump());
    const fs::path stamp = dir / "stages" / (name + ".json");
    bool fresh = s < from && fs::exists(stamp);
    if (fresh) {
      try {
        fresh = json::parse(ReadFile(stamp)).value("key", "") == key;
      } catch (const std::exception&) {
        fresh = false;
      }
    }
    for (const auto& o : outputs[s]) fresh = fresh && fs::exists(o);
    if (fresh) {
      if (!c.quiet) std::fprintf(stderr, "[run] %-9s up to date (skipped)\n", name.c_str());
      timings[name] = "cached";
      continue;
    }
    fs::remove(stamp);
    if (!c.quiet) std::fprintf(stderr, "[run] %-9s ...\n", name.c_str());
    const auto t0 = std::chrono::steady_clock::now();
    if (name == "collect") {
      const fs::path cfg = dir / "config" / "collect.json";
      WriteFileAtomic(cfg, collect.dump(1) + "\n");
      CollectCommand cc;
      cc.config = cfg;
      cc.out = data;
      cc.scene = c.scene;
      cc.quiet = c.quiet;
      RunCollectCommand(cc);
    } else if (name == "encoder") {
      const fs::path cfg = dir / "config" / "encoder.json";
      WriteFileAtomic(cfg, encoder.dump(1) + "\n");
      TrainEncoderCommand tc;
      tc.data = data;
      tc.out = enc_dir;
      tc.config = cfg;
      tc.quiet = c.quiet;
      tc.resume = fs::exists(enc_dir / "checkpoint.json") && s < from;
      try {
        RunTrainEncoderCommand(tc);
      } catch (const Error& e) {
        if (!tc.resume) throw;
        // A checkpoint of other options or data: start over.
        if (!c.quiet) std::fprintf(stderr, "[run] encoder: cannot resume (%s); training from scratch\n", e.what());
        fs::remove_all(enc_dir);
        tc.resume = false;
        RunTrainEncoderCommand(tc);
      }
    } else if (name == "latent") {
      RunEncodeDatasetCommand(data, enc_dir, latent_csv, latent.value("stride", 15));
    } else if (name == "dlearning") {
      LearnCommand lc;
      lc.data = latent_csv;
      lc.out = policy_dir;
      lc.quiet = c.quiet;
      lc.options.max_iterations = dlearn.value("iterations", lc.options.max_iterations);
      lc.options.seed = dlearn.value("seed", lc.options.seed);
      lc.options.hidden = dlearn.value("hidden", lc.options.hidden);
      lc.options.d_steps = dlearn.value("d_steps", lc.options.d_steps);
      lc.options.policy_steps = dlearn.value("policy_steps", lc.options.policy_steps);
      lc.options.trust_region = dlearn.value("trust_region", lc.options.trust_region);
      lc.options.num_threads = dlearn.value("threads", lc.options.num_threads);
      lc.options.lyapunov.min_state_norm = latent.value("min_state_norm", 0.05);
      RunLearnCommand(lc);
    } else if (name == "evaluate") {
      fs::remove_all(eval_dir);
      const fs::path tmp = dir / "eval.part";
      fs::remove_all(tmp);
      fs::path cam_cfg;
      if (evaluate.contains("camera")) {
        cam_cfg = dir / "config" / "evaluate_camera.json";
        // The encoder's camera and scene, with the configured stream on top.
        const json rep = ParseConfig(enc_dir / "encoder_report.json");
        json cfg = ConfigFromRenderJson(rep.at("render"));
        for (const auto& [k, v] : evaluate["camera"].items()) cfg["camera"][k] = v;
        WriteFileAtomic(cam_cfg, cfg.dump(1) + "\n");
      }
      for (const auto& k : controllers) {
        EvaluateCommand ec;
        ec.controller = k;
        ec.vehicle = evaluate.value("vehicle", ec.vehicle);
        ec.random_starts = evaluate.value("random_starts", ec.random_starts);
        ec.seed = evaluate.value("seed", ec.seed);
        ec.no_grid = evaluate.value("no_grid", false);
        ec.encoder = enc_dir;
        ec.policy = policy_dir;
        ec.scene = c.scene;
        if (k != "pbvs") ec.config = cam_cfg;
        ec.out = tmp / k;
        ec.quiet = c.quiet;
        RunEvaluateCommand(ec);
      }
      fs::rename(tmp, eval_dir);
    } else if (name == "report") {
      WriteRunReport(dir, controllers, config);
    }
    const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    timings[name] = secs;
    WriteFileAtomic(stamp, json{{"stage", name}, {"key", key}, {"seconds", secs}}.dump(1) + "\n");
    if (!c.quiet) std::fprintf(stderr, "[run] %-9s done in %.1f s\n", name.c_str(), secs);
  }
  if (!c.quiet)
    std::fprintf(stderr, "[run] finished in %.1f s -> %s/report.html\n",
                 std::chrono::duration<double>(std::chrono::steady_clock::now() - t_all).count(),
                 dir.string().c_str());
  return 0;
}

}  // namespace cwp
