// Internal (drift, report): the task results of a LOCK file or of a MANIFEST. A manifest is
// run first with the local executor (cached tasks are reused, so a finished pipeline costs
// only the lookup); a lock is read as it is, its artifacts looked up in the cache by key.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "mpdem/engine/stage.h"

namespace mpdem::engine {

struct TaskResult {
  std::string stage, label, kind, key,
      status;  // status as in the lock: computed|cached|failed|skipped
  Json summary = Json::object();
  std::filesystem::path artifact;  // published file; empty when not ok or not in the cache
};

struct Results {
  std::filesystem::path source;
  bool from_lock = false;
  std::string run_status;  // the lock's or the run's: ok|failed|interrupted
  std::vector<TaskResult> tasks;
};

struct ResultsOptions {
  std::string cache;            // --cache (else $MPDEM_CACHE, else .mpdem/)
  int jobs = 1;                 // parallel tasks when a manifest has to run
  bool need_artifacts = false;  // a lock: find each ok task's artifact in the cache
};

// Throws UserError when the file is neither a lock nor a manifest, or is invalid.
Results LoadResults(const Registry& registry, const std::filesystem::path& path,
                    const ResultsOptions& options);

}  // namespace mpdem::engine
