#pragma once
// The units of a long `cwp run` stage that have finished (a baseline's
// training, one controller's evaluation), recorded as each one finishes so that
// a rerun of the same stage after a kill or a machine's shutdown skips them
// instead of starting over (docs/artefacts.md, "Resume after kill -9"). The
// record is one journal file per process of a job, in the stage's own
// directory; it carries the stage's key (its configuration and every earlier
// stage's), so a journal of other inputs is never resumed, and the stage
// removes its journals once it completes.
#include <filesystem>
#include <mutex>
#include <set>
#include <string>

namespace cwp {

/// The units recorded in `dir`'s journals under `key`. Empty when there is no
/// journal, or when any of them holds another key, is damaged or unreadable:
/// the stage then starts over, and `why` (when given) says why if a journal
/// was there.
std::set<std::string> FinishedUnits(const std::filesystem::path& dir, const std::string& key,
                                    std::string* why = nullptr);

/// Removes every journal in `dir` (durably), leaving the stage's other files.
void RemoveJournals(const std::filesystem::path& dir);

/// One process's journal, `dir`/journal-RANK.json. Thread-safe: the jobs of a
/// pool finish on several threads.
class StageJournal {
 public:
  /// Starts from the units `rank` recorded under `key` before (a resumed
  /// stage), or from none.
  StageJournal(std::filesystem::path dir, int rank, std::string key);
  /// Records `unit` as finished. Call it after the unit's files are written
  /// (they are durable then): the journal is rewritten atomically and durably,
  /// so a kill leaves either the record before or after.
  void Finish(const std::string& unit);

 private:
  std::filesystem::path path_;
  std::string key_;
  std::mutex mutex_;
  std::set<std::string> units_;
};

}  // namespace cwp
