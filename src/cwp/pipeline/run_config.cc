#include "cwp/pipeline/run_config.h"

#include "cwp/core/error.h"
#include "cwp/dlearning/dlearning_json.h"
#include "cwp/report/controllers.h"

namespace cwp {

RunEvaluateSection::RunEvaluateSection()
    : controllers(ControllerNames()), grid_controllers(ControllerNames()) {}

const OptionsTable<RunLatentSection>& RunLatentTable() {
  static const OptionsTable<RunLatentSection> t = [] {
    using S = RunLatentSection;
    OptionsTable<S> t("latent");
    t.FieldOrWord("stride", &S::stride, "auto", 0,
                  "frames between kept samples, or the smallest whose median chord clears the "
                  "noise (docs/pipeline.md)",
                  JsonRange::Closed(1, 1'000'000));
    t.FieldOrWord("min_state_norm", &S::min_state_norm, "auto", -1.0,
                  "the noise floor: samples with |e| below it are excluded from the "
                  "certificates, or snr times the encoder's jitter",
                  JsonRange::Closed(0, 1e6));
    t.Field("snr", &S::snr, "signal-to-noise ratio of the derived stride and floor",
            JsonRange::OpenClosed(0, 1e6));
    return t;
  }();
  return t;
}

const OptionsTable<RunDLearningSection>& RunDLearningTable() {
  static const OptionsTable<RunDLearningSection> t = [] {
    using S = RunDLearningSection;
    OptionsTable<S> t("dlearning");
    t.Choice("mode", &S::mode, {"offline", "online"},
             "offline: Algorithm 1 on the collected log; online: each iteration flies the "
             "candidate and learns from the flights too");
    t.Field("ablation", &S::ablation, "also learn without the trust region (offline)");
    t.Inline(&S::options, DLearningOptionsTable());
    return t;
  }();
  return t;
}

const OptionsTable<RunEvaluateSection>& RunEvaluateTable() {
  static const OptionsTable<RunEvaluateSection> t = [] {
    using S = RunEvaluateSection;
    const JsonRange count = JsonRange::Closed(0, 100'000);
    OptionsTable<S> t("evaluate");
    t.Choice("vehicle", &S::vehicle, {"kinematic", "quadrotor"},
             "the simulated vehicle every controller flies");
    t.Field("random_starts", &S::random_starts, "held-out starts in the training box", count);
    t.FieldOrWord("perturbed_starts", &S::perturbed_starts, "random_starts", -1,
                  "held-out starts of each perturbed camera condition, or as many as "
                  "random_starts",
                  count);
    t.Field("seed", &S::seed, "of the starts and of every run");
    t.Field("no_grid", &S::no_grid, "fly no training grid");
    t.Field("horizon_s", &S::horizon_s, "every run flies this long, so final errors compare [s]",
            JsonRange::OpenClosed(0, 3600));
    t.Field("extrapolation_starts", &S::extrapolation_starts,
            "starts outside the training box, inside it scaled by extrapolation_scale", count);
    t.Field("extrapolation_scale", &S::extrapolation_scale, "see extrapolation_starts",
            JsonRange::Open(1, 100));
    t.Field("threads", &S::threads, "runs in parallel", JsonRange::Closed(1, 1024));
    t.Strings("controllers", &S::controllers, "the controllers evaluated", ControllerNames());
    t.Strings("grid_controllers", &S::grid_controllers,
              "those of them that also fly the training grid (clean condition)", ControllerNames());
    t.Object("camera", &S::camera,
             "camera keys over the encoder's camera (docs/config-reference.md, camera.stream)");
    t.Object("perturbed", &S::perturbed,
             "camera.stream keys of a perturbed condition within the encoder's training "
             "augmentations; {}: none");
    t.Object("perturbed_outside", &S::perturbed_outside,
             "camera.stream keys of a condition outside them; {}: none");
    return t;
  }();
  return t;
}

RunDLearningSection ReadRunDLearning(const nlohmann::json& j, const std::string& file) {
  if (j.is_object()) {
    CWP_THROW_IF(j.contains("iterations"), file,
                 ": dlearning.iterations is named max_iterations (the key policy.json records)");
    CWP_THROW_IF(j.contains("threads"), file,
                 ": dlearning.threads is named num_threads (the key policy.json records)");
    const auto ev = j.find("evaluation");
    CWP_THROW_IF(ev != j.end() && ev->is_object() && ev->contains("lyapunov") &&
                     (*ev)["lyapunov"].is_object() && (*ev)["lyapunov"].contains("min_state_norm"),
                 file,
                 ": dlearning.evaluation.lyapunov.min_state_norm is the latent stage's noise "
                 "floor: set latent.min_state_norm");
  }
  return RunDLearningTable().Read(j, file, "dlearning");
}

}  // namespace cwp
