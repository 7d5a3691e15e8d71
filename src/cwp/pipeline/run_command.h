#pragma once
// `cwp run --config CONFIG --out DIR`: the paper's section-4 system end to end —
// collect (PBVS) -> train the encoder -> latent dataset e = s(I) - s(I*) ->
// D-learning in the latent space (offline on the dataset, or online: flying each
// candidate from images, online_command.h) -> the DDPG baseline on the same
// latent data -> closed-loop evaluation of the image controllers u = c(s(I) -
// s(I*)) and the baselines, with clean and (evaluate.perturbed) perturbed
// images -> report.
//
// Every stage writes its artefacts under DIR and a stamp DIR/stages/STAGE.json
// with a key hashed from its configuration section and the keys of the stages
// before it; a stage whose stamp key matches (and whose outputs exist) is
// skipped, so a rerun after an edit redoes only what changed; a stage that runs
// makes every later stage run. `--from STAGE` reruns from STAGE on. The stamp is
// written last, so an interrupted stage is rerun on the next call (its partial
// outputs are replaced: evaluation writes to DIR/eval.part and renames); an
// interrupted encoder stage resumes from its last epoch checkpoint, and the
// baselines and evaluation stages keep the jobs and evaluations they finished
// (stage_journal.h) unless --from forces them. Each stage is one of the
// standalone commands (collect, train-encoder, encode-dataset, learn, evaluate), with the same
// outputs.
#include <filesystem>
#include <string>

namespace cwp {

struct RunCommand {
  std::filesystem::path config, out;
  std::string from;    ///< "" or a stage name: rerun from it
  std::string until;   ///< "" or a stage name: stop after it (the later stages do not run)
  std::string scene;   ///< --scene FILE: the painting (collect, evaluation)
  bool check = false;  ///< --check: validate the config, print each stage's status, run nothing
  bool quiet = false;
  /// A job of several processes (docs/distributed.md): rank 0 runs the
  /// pipeline and writes --out, the others join the encoder's training and the
  /// evaluation's rollouts, reading rank 0's files from the same --out (a shared
  /// directory). world_size 0: WORLD_SIZE, RANK, MASTER_ADDR, MASTER_PORT.
  int world_size = 0;
  int rank = 0;
  std::string master;
};
/// The stage names, in order.
const char* const* RunStageNames();
int RunPipelineCommand(const RunCommand& c);

}  // namespace cwp
