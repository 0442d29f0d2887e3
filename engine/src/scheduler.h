// The scheduler: walks a Plan, reuses cached results, claims and hands ready tasks to an
// Executor, records every outcome in the cache, skips the dependents of failed tasks.
#pragma once

#include <string>
#include <vector>

#include "cache.h"
#include "executor.h"
#include "plan.h"

namespace mpdem::engine {

struct RunOptions {
  int threads_per_task = 1;  // OpenMP budget handed to each task
  bool force = false;        // recompute every task of the plan, cached or not
  double claim_poll_s = 0.1; // how often a task claimed by another process is re-checked
  // Plans the sub-pipeline evaluations tasks ask for (null: they fail as invalid).
  const Registry* registry = nullptr;
};

struct TaskRunStatus {
  std::string status;  // "computed", "cached", "failed", "skipped" (or "pending" if interrupted)
  double seconds = 0.0;
  std::string error;
  TaskRecord record;  // filled for computed, cached and failed tasks
};

// A task of a sub-pipeline evaluation (docs/design.md §7.8): one row per (parent, evaluation,
// task). From this run, or from the index for a parent the run took from the cache.
struct ChildTaskStatus {
  std::string parent_key, parent_label;
  int evaluation = 0;   // the parent's evaluations are numbered from 0 in the order asked for
  Json values;          // the evaluation's placeholder values
  // This run: computed, cached, failed, skipped. Recorded: cached, failed, missing (no record).
  std::string status;
  double seconds = 0.0;
  std::string error;
  // The task: its record where there is one, else what identifies it (key, stage, label,
  // kind, version, params, inputs; a missing one: key and label).
  TaskRecord record;
};

struct RunResult {
  std::string run_id;
  std::string status;  // "ok", "failed", "interrupted"
  std::vector<TaskRunStatus> tasks;  // parallel to Plan::tasks
  // The children of the plan's tasks, each parent's in evaluation order, depth first.
  std::vector<ChildTaskStatus> children;
  double seconds = 0.0;
  // Why the run stopped before its tasks were done when the cache could not be written
  // (e.g. "cache index ...: no space left on device"); "" otherwise. The status is then "failed".
  std::string error;
};

// What a run reports while it goes; `index` is the task's index in Plan::tasks.
class RunObserver {
 public:
  virtual ~RunObserver() = default;
  virtual void OnTaskStarted(int /*index*/, const Task& /*task*/) {}
  virtual void OnTaskFinished(int /*index*/, const Task& /*task*/, const TaskRunStatus& /*status*/) {}
  // A task of a sub-pipeline evaluation finished (its label names the parent and evaluation).
  virtual void OnChildFinished(const Task& /*task*/, const TaskRunStatus& /*status*/) {}
  // slots: how many tasks the executor runs at once now.
  virtual void OnTick(int /*done*/, int /*total*/, const std::vector<std::string>& /*running*/,
                      int /*slots*/, double /*elapsed_s*/) {}
  // Something the user must know that does not fail the run (an artifact set aside).
  virtual void OnWarning(const std::string& /*message*/) {}
};

// Holds the cache shared for the run (Cache::HoldShared), so that gc waits for it.
RunResult RunPlan(const Plan& plan, Cache& cache, Executor& executor, const RunOptions& options,
                  RunObserver* observer);

std::string NewRunId();

}  // namespace mpdem::engine
