#pragma once
// Durable output (docs/artefacts.md). Every artefact is written to a temporary
// file with a unique name beside its target, fsynced, renamed into place, and
// the directory is fsynced, so a reader (or a run resumed after kill -9 or a
// power cut) sees either the old file or the whole new one, never a torn one.
// Files that belong together (a model and its metadata) are staged together in
// a FileSet and renamed in order, the manifest (the metadata holding the
// others' SHA-256) last: until it is in place, the set does not verify.
#include <filesystem>
#include <functional>
#include <string>
#include <string_view>
#include <vector>

namespace cwp {

/// Writes `contents` to `path` atomically and durably. Creates the parent
/// directory. Throws cwp::Error naming the path on any I/O failure (the target
/// is then unchanged and the temporary removed).
void WriteFileAtomic(const std::filesystem::path& path, std::string_view contents);
/// As WriteFileAtomic, for writers that need a path (torch::save, HDF5):
/// `write(tmp)` writes the whole file at `tmp`, a fresh unique name beside
/// `path`; it is then fsynced and renamed to `path`, and the directory synced.
void WriteFileAtomicWith(const std::filesystem::path& path,
                         const std::function<void(const std::filesystem::path& tmp)>& write);
/// Creates an empty file with a unique name beside `target` (PATH.tmp.XXXXXX,
/// created exclusively, mode 0666 less the umask) and returns its path.
std::filesystem::path CreateUniqueTemp(const std::filesystem::path& target);
/// Whether `name` is a temporary of CreateUniqueTemp (NAME.tmp.XXXXXX).
bool IsAtomicTemp(const std::filesystem::path& name);
/// fsync of a file's data and metadata, and of a directory's entries. Throw
/// cwp::Error naming the path on failure.
void SyncFile(const std::filesystem::path& path);
void SyncDirectory(const std::filesystem::path& dir);
/// Renames `from` to `to` and syncs the directory of `to` (and of `from` when
/// it differs). Throws cwp::Error naming both on failure.
void RenameDurably(const std::filesystem::path& from, const std::filesystem::path& to);
/// Removes `path` (a file or a whole tree) and syncs its parent directory.
void RemoveDurably(const std::filesystem::path& path);
/// Reads a whole file. Throws cwp::Error naming the path when it cannot be read.
std::string ReadFile(const std::filesystem::path& path);
/// Creates `dir` (and parents). Throws cwp::Error if it exists as a non-directory.
void EnsureDirectory(const std::filesystem::path& dir);

/// Files committed as one unit. Add/AddWith write each file to a unique
/// temporary beside its target and fsync it; Commit renames them into place in
/// the order they were added (add the manifest last) and syncs the
/// directories. A FileSet destroyed without Commit removes its temporaries, so
/// a failure while staging (say, the JSON after the CSV) leaves no new file.
class FileSet {
 public:
  FileSet() = default;
  ~FileSet();
  FileSet(const FileSet&) = delete;
  FileSet& operator=(const FileSet&) = delete;
  /// Stages `path` with `contents`; returns its SHA-256 (hex).
  std::string Add(const std::filesystem::path& path, std::string_view contents);
  /// Stages `path` written by `write(tmp)`; returns its SHA-256 (hex).
  std::string AddWith(const std::filesystem::path& path,
                      const std::function<void(const std::filesystem::path& tmp)>& write);
  /// Renames every staged file into place, in order; throws cwp::Error on failure.
  void Commit();

 private:
  struct Staged {
    std::filesystem::path tmp, target;
  };
  std::vector<Staged> staged_;
};

}  // namespace cwp
