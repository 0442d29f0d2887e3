// Integrity of recorded artifacts (docs/design.md §7.4): an artifact is used only while it is
// the file that was recorded. Every run checks a cached task's artifact cheaply (its path, that
// it is a regular file, its size and identity against the index); the file digest is checked
// whenever the identity differs, whenever an artifact is read as a task's input (RunTaskJob)
// or exported, and by `mpdem verify`. A mismatch sets the artifact aside and forgets its record,
// so that the task is recomputed.
#pragma once

#include <filesystem>
#include <optional>
#include <string>

#include "cache.h"

namespace mpdem::engine {

struct ArtifactStat {
  long long size = 0;
  std::string identity;  // "inode:mtime_ns:ctime_ns": changes when the file is rewritten or replaced
};

// lstat of a file: nullopt (and *why) unless it is a regular file (a symbolic link is refused:
// the tool never follows one out of the cache).
std::optional<ArtifactStat> StatArtifact(const std::filesystem::path& file, std::string* why);

// Where a record's artifact must be: artifacts/<k0k1>/<key>.h5 under the cache. "" when the
// record says so, else why not (a damaged or edited index could name any file).
std::string ArtifactPathProblem(const TaskRecord& record);

// "" when the record's artifact is the recorded file, else the problem. full = false: path,
// type, size and identity, and the digest only when the identity differs (a copied cache): an
// equal digest then updates the recorded identity. full = true: the digest always.
std::string CheckArtifact(Cache& cache, const TaskRecord& record, bool full);

// Moves a record's artifact (if any) to <cache>/quarantine/ and removes the record, so the next
// run recomputes the task. Returns where the file went ("" when there was none to move).
std::filesystem::path SetAside(Cache& cache, const TaskRecord& record);

// Directory of set-aside files under a cache.
inline constexpr const char* kQuarantineDir = "quarantine";

}  // namespace mpdem::engine
