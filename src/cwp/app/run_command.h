#pragma once
// `cwp run CONFIG --out DIR` (issue 5): the paper's section-4 system end to end —
// collect (PBVS) -> train the encoder -> latent dataset e = s(I) - s(I*) ->
// offline D-learning in the latent space -> closed-loop evaluation of the image
// controller u = c(s(I) - s(I*)) and the baselines -> report.
//
// Every stage writes its artefacts under DIR and a stamp DIR/stages/STAGE.json
// with a key hashed from its configuration section and the keys of the stages
// before it; a stage whose stamp key matches (and whose outputs exist) is
// skipped, so a rerun after an edit redoes only what changed. `--from STAGE`
// reruns from STAGE on. An interrupted encoder stage resumes from its last
// epoch checkpoint. Each stage is one of the standalone commands (collect,
// train-encoder, encode-dataset, learn, evaluate), with the same outputs.
#include <filesystem>
#include <string>

namespace cwp {

struct RunCommand {
  std::filesystem::path config, out;
  std::string from;   ///< "" or a stage name: rerun from it
  std::string scene;  ///< --scene FILE: the painting (collect, evaluation)
  bool quiet = false;
};
/// The stage names, in order.
const char* const* RunStageNames();
int RunPipelineCommand(const RunCommand& c);

}  // namespace cwp
