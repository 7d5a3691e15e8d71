#pragma once
// What a `cwp run` stage wrote and what of it can be trusted on a rerun.
//
// A manifest is the SHA-256 of every file a stage (or one unit of it) wrote; the
// stage's stamp holds one, and a stage is skipped only when it verifies.
//
// A journal records the units of a long stage that have finished (a baseline's
// training, one controller's evaluation) as each one finishes, with the
// manifest of the unit's directory, so that a rerun of the same stage after a
// kill or a machine's shutdown keeps them instead of starting over
// (docs/artefacts.md, "Resume after kill -9"). There is one journal file per
// process of a job that writes units, in the stage's own directory; it carries
// the stage's key (its configuration and every earlier stage's), so a journal
// of other inputs is never resumed, and the stage removes its journals once it
// completes.
#include <filesystem>
#include <mutex>
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <vector>

namespace cwp {

/// The SHA-256 of every regular file under `paths` (files, or directories taken
/// whole; absent ones are skipped), keyed by the path relative to `base`.
/// Temporaries of a killed writer (NAME.tmp.XXXXXX) are not outputs.
nlohmann::json FileManifest(const std::filesystem::path& base,
                            const std::vector<std::filesystem::path>& paths);
/// Throws cwp::Error naming the first file of `manifest` (FileManifest's, under
/// `base`) that is missing or whose SHA-256 differs; `listed_in` names the file
/// that holds the manifest.
void VerifyFileManifest(const std::filesystem::path& base, const nlohmann::json& manifest,
                        const std::filesystem::path& listed_in);

/// The units recorded in `dir`'s journals under `key` whose files are all there
/// as recorded. None when there is no journal, or when any of them holds
/// another key or is damaged or unreadable: the stage then starts over. A unit
/// whose files changed or went missing is left out, to be run again. `notes`
/// (when given) gets one line for each journal refused and each unit left out.
std::set<std::string> FinishedUnits(const std::filesystem::path& dir, const std::string& key,
                                    std::vector<std::string>* notes = nullptr);

/// Removes every journal in `dir` (durably), leaving the stage's other files.
/// Throws cwp::Error naming a journal it cannot remove.
void RemoveJournals(const std::filesystem::path& dir);

/// One process's journal, `dir`/journal-RANK.json. Thread-safe: the jobs of a
/// pool finish on several threads.
class StageJournal {
 public:
  /// Starts from the units `rank` recorded under `key` before (a resumed
  /// stage), or from none (no journal, or one FinishedUnits refuses).
  StageJournal(std::filesystem::path dir, int rank, std::string key);
  /// Records `unit` as finished with the manifest of `unit_dir`, the directory
  /// it wrote. Call it once the unit's files are written (they are durable
  /// then): the journal is rewritten atomically and durably, so a kill leaves
  /// the record either before or after. Throws cwp::Error when it cannot write.
  void Finish(const std::string& unit, const std::filesystem::path& unit_dir);

 private:
  std::filesystem::path dir_, path_;
  std::string key_;
  std::mutex mutex_;
  nlohmann::json units_ = nlohmann::json::object();  ///< name -> {dir, sha256}
};

}  // namespace cwp
