#include "cwp/pipeline/stage_journal.h"

#include <map>
#include <utility>

#include "cwp/core/error.h"
#include "cwp/core/file_util.h"
#include "cwp/core/json_seal.h"
#include "cwp/core/json_strict.h"
#include "cwp/core/sha256.h"

namespace cwp {
namespace {
namespace fs = std::filesystem;
using nlohmann::json;

constexpr const char* kFormat = "cwp-stage-journal";
constexpr int kSchemaVersion = 2;

bool IsJournal(const fs::path& p) {
  return p.filename().string().rfind("journal-", 0) == 0 && p.extension() == ".json" &&
         !IsAtomicTemp(p);
}

std::vector<fs::path> Journals(const fs::path& dir) {
  std::vector<fs::path> files;
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return files;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.is_regular_file() && IsJournal(e.path())) files.push_back(e.path());
  return files;
}

// The units of one journal (name -> {dir, sha256}); throws cwp::Error naming
// the file when it is not a sealed journal of `key`.
json ReadJournal(const fs::path& file, const std::string& key) {
  const json j = ReadJsonFile(file);
  CheckJsonSeal(j, file);
  CWP_THROW_IF(j.value("format", "") != kFormat || j.value("schema_version", 0) != kSchemaVersion,
               file.string(), ": not a ", kFormat, " of schema version ", kSchemaVersion);
  const std::string recorded = j.value("key", "");
  CWP_THROW_IF(recorded != key, file.string(), ": recorded for other inputs (stage key ", recorded,
               ", expected ", key, ": another configuration or earlier stage)");
  CWP_THROW_IF(!j.contains("units") || !j["units"].is_object(), file.string(), ": no units");
  return j["units"];
}

}  // namespace

json FileManifest(const fs::path& base, const std::vector<fs::path>& paths) {
  std::map<std::string, std::string> files;
  auto add = [&](const fs::path& f) {
    if (!IsAtomicTemp(f)) files[fs::relative(f, base).generic_string()] = Sha256File(f);
  };
  for (const auto& p : paths) {
    if (fs::is_regular_file(p)) add(p);
    if (!fs::is_directory(p)) continue;
    for (const auto& e : fs::recursive_directory_iterator(p))
      if (e.is_regular_file()) add(e.path());
  }
  return files;
}

void VerifyFileManifest(const fs::path& base, const json& manifest, const fs::path& listed_in) {
  CWP_THROW_IF(!manifest.is_object(), listed_in.string(),
               ": no manifest (written by an older cwp)");
  for (const auto& [rel, sha] : manifest.items()) {
    const fs::path f = base / rel;
    CWP_THROW_IF(!fs::is_regular_file(f), f.string(), ": missing (listed in ", listed_in.string(),
                 ")");
    CWP_THROW_IF(!sha.is_string() || Sha256File(f) != sha.get<std::string>(), rel,
                 ": SHA-256 does not match ", listed_in.string(), " (file modified or truncated)");
  }
}

std::set<std::string> FinishedUnits(const fs::path& dir, const std::string& key,
                                    std::vector<std::string>* notes) {
  auto note = [&](const std::string& line) {
    if (notes) notes->push_back(line);
  };
  std::vector<std::pair<fs::path, json>> journals;
  try {
    for (const auto& f : Journals(dir)) journals.emplace_back(f, ReadJournal(f, key));
  } catch (const std::exception& e) {
    note(e.what());
    return {};
  }
  std::set<std::string> kept;
  for (const auto& [file, units] : journals)
    for (const auto& [name, unit] : units.items()) {
      try {
        const fs::path unit_dir = dir / unit.at("dir").get<std::string>();
        CWP_THROW_IF(unit.at("sha256").empty(), unit_dir.string(), ": no files recorded");
        VerifyFileManifest(unit_dir, unit.at("sha256"), file);
        kept.insert(name);
      } catch (const std::exception& e) {
        note("unit '" + name + "' is run again: " + e.what());
      }
    }
  return kept;
}

void RemoveJournals(const fs::path& dir) {
  for (const auto& f : Journals(dir)) RemoveDurably(f);
}

StageJournal::StageJournal(fs::path dir, int rank, std::string key)
    : dir_(std::move(dir)),
      path_(dir_ / ("journal-" + std::to_string(rank) + ".json")),
      key_(std::move(key)) {
  if (!fs::exists(path_)) return;
  try {
    units_ = ReadJournal(path_, key_);
  } catch (const std::exception&) {
    units_ = json::object();  // a journal FinishedUnits refuses counts for nothing
  }
}

void StageJournal::Finish(const std::string& unit, const fs::path& unit_dir) {
  json entry = {{"dir", unit_dir.lexically_relative(dir_).generic_string()},
                {"sha256", FileManifest(unit_dir, {unit_dir})}};
  std::lock_guard<std::mutex> lock(mutex_);
  units_[unit] = std::move(entry);
  json j = {
      {"format", kFormat}, {"schema_version", kSchemaVersion}, {"key", key_}, {"units", units_}};
  SealJson(j);
  WriteFileAtomic(path_, j.dump(1) + "\n");
}

}  // namespace cwp
