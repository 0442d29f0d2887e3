// The lock file a run writes beside its manifest (docs/design.md §7.6):
// everything needed to recompute the run and to compare its results.
//
// {"lock_version": 1, "manifest": ABS, "manifest_sha256", "pipeline", "code_version",
//  "run_id", "status", "created", "options": {"set": [...], "stage": [...]},
//  "tasks": [{"stage", "label", "kind", "version", "key", "params", "inputs", "status",
//             "file_sha256", "data_sha256", "summary"}],
//  "children": [{"parent": KEY, "parent_label", "evaluation": N, "values": {VAR: value}, and
//                the fields of a task}]   (sub-pipeline tasks, docs/design.md §7.8)
//  "headline": {LABEL: {"parameters": {...}, "metrics": {...}}},
//  "tolerance": {"relative": 1e-6}}
// kFile params appear as {"path": ABS, "sha256": HASH}; inputs as {role: key | [keys]}.
#pragma once

#include <filesystem>

#include "plan.h"
#include "scheduler.h"

namespace mpdem::engine {

inline constexpr double kDefaultLockRelativeTolerance = 1e-6;

// <manifest dir>/<manifest stem>.lock.json
std::filesystem::path DefaultLockPath(const std::filesystem::path& manifest);

Json BuildLock(const Plan& plan, const RunResult& result);

// Checks before anything runs that `path` can be written as an output file: it is new or a
// regular file (not a symbolic link, device, directory or FIFO), not the same file as any of
// `inputs` (the manifest), and its directory exists and is writable. Throws UserError naming
// the path; `what` names the option in messages ("--lock", "lock").
void CheckOutputPath(const std::filesystem::path& path, const std::vector<std::filesystem::path>& inputs,
                     const std::string& what);

// Atomic write (a new temporary file beside it, never an existing one; rename). Refuses a
// destination that is not a regular file. Throws UserError naming the path on failure ("no
// space left on device" when the disk is full).
void WriteJsonFile(const std::filesystem::path& path, const Json& value);

}  // namespace mpdem::engine
