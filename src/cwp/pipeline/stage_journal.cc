#include "cwp/pipeline/stage_journal.h"

#include <nlohmann/json.hpp>
#include <utility>
#include <vector>

#include "cwp/core/error.h"
#include "cwp/core/file_util.h"
#include "cwp/core/json_seal.h"
#include "cwp/core/json_strict.h"

namespace cwp {
namespace {
namespace fs = std::filesystem;
using nlohmann::json;

constexpr const char* kFormat = "cwp-stage-journal";

bool IsJournal(const fs::path& p) {
  const std::string name = p.filename().string();
  return name.rfind("journal-", 0) == 0 && p.extension() == ".json";
}

std::vector<fs::path> Journals(const fs::path& dir) {
  std::vector<fs::path> files;
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return files;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.is_regular_file() && IsJournal(e.path())) files.push_back(e.path());
  return files;
}

// The units of one journal; throws cwp::Error naming the file when it is not a
// sealed journal of `key`.
std::set<std::string> ReadJournal(const fs::path& file, const std::string& key) {
  const json j = ReadJsonFile(file);
  CheckJsonSeal(j, file);
  CWP_THROW_IF(j.value("format", "") != kFormat, file.string(), ": not a ", kFormat);
  CWP_THROW_IF(j.value("key", "") != key, file.string(),
               ": recorded for other inputs (another configuration or earlier stage)");
  std::set<std::string> units;
  for (const auto& u : j.at("units")) units.insert(u.get<std::string>());
  return units;
}

}  // namespace

std::set<std::string> FinishedUnits(const fs::path& dir, const std::string& key, std::string* why) {
  std::set<std::string> all;
  try {
    for (const auto& f : Journals(dir)) {
      const std::set<std::string> units = ReadJournal(f, key);
      all.insert(units.begin(), units.end());
    }
  } catch (const std::exception& e) {
    if (why) *why = e.what();
    return {};
  }
  return all;
}

void RemoveJournals(const fs::path& dir) {
  for (const auto& f : Journals(dir)) RemoveDurably(f);
}

StageJournal::StageJournal(fs::path dir, int rank, std::string key)
    : path_(std::move(dir) / ("journal-" + std::to_string(rank) + ".json")), key_(std::move(key)) {
  if (fs::exists(path_)) {
    try {
      units_ = ReadJournal(path_, key_);
    } catch (const std::exception&) {
      units_.clear();  // FinishedUnits refused it too: the stage started over
    }
  }
}

void StageJournal::Finish(const std::string& unit) {
  std::lock_guard<std::mutex> lock(mutex_);
  units_.insert(unit);
  json j = {{"format", kFormat}, {"schema_version", 1}, {"key", key_}, {"units", units_}};
  SealJson(j);
  WriteFileAtomic(path_, j.dump(1) + "\n");
}

}  // namespace cwp
