// The seam between the scheduler and the place a task runs: the scheduler hands ready tasks
// (TaskJob) to an Executor and records the TaskOutcome it gets back. LocalExecutor forks one
// child process per task (crash isolation); an MPI executor would send the same job to a
// worker rank, which calls RunTaskJob and sends the outcome back.
#pragma once

#include <filesystem>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "artifact_store.h"
#include "mpdem/engine/stage.h"

namespace mpdem::engine {

struct TaskJob {
  int index = -1;  // the scheduler's task index, echoed in the outcome
  const StageKind* kind = nullptr;
  std::string key, stage, label;
  Json params;       // resolved (absolute file paths)
  Json lock_params;  // recorded in provenance
  Json input_keys;   // {role: key | [keys]}
  std::map<std::string, std::vector<InputArtifact>> inputs;
  int threads = 1;
  std::filesystem::path cache_dir;
};

struct TaskOutcome {
  int index = -1;
  bool ok = false;
  std::string error;
  PublishedArtifact artifact;
  Json summary = Json::object();
  Json provenance = Json::object();
  double seconds = 0.0;
  // Keys of inputs whose artifact was not the recorded file when the task went to read it (the
  // task did not run; the scheduler sets them aside and recomputes them first).
  std::vector<std::string> bad_inputs;
};

// An outcome on the wire (the local executor's pipe from a task's process, the MPI
// executor's messages from a worker); the scheduler's index travels beside it.
Json TaskOutcomeToJson(const TaskOutcome& outcome);
TaskOutcome TaskOutcomeFromJson(const Json& j, int index);

// Sub-pipeline evaluations a running task asks for (StageContext::Evaluate): the executor
// hands the request to the scheduler (Executor::TakeRequests), which plans and runs them and
// answers with one EvaluationResult each (Executor::Reply). Wire form of a request:
// {"fragment": F, "values": [V, ...]}; of a reply: [EvaluationResultToJson, ...].
struct SubpipelineRequest {
  int index = -1;  // the asking task's scheduler index
  Json request;
};
Json EvaluationResultToJson(const EvaluationResult& result);
EvaluationResult EvaluationResultFromJson(const Json& j);
Json InputArtifactToJson(const InputArtifact& a);
InputArtifact InputArtifactFromJson(const Json& j);

// Log lines a running task emits (level, message), forwarded by the executor.
using TaskLogSink = std::function<void(const TaskJob& job, const std::string& level,
                                       const std::string& message)>;

class Executor {
 public:
  virtual ~Executor() = default;
  virtual int slots() const = 0;    // tasks it can run at once
  virtual int running() const = 0;  // tasks started and not yet returned
  // Of those, the ones computing: a task waiting for its sub-pipeline evaluations lends its
  // slot to them (the scheduler starts tasks while active() < slots()).
  virtual int active() const { return running(); }
  // Requests of running tasks for sub-pipeline evaluations that arrived since the last call
  // (Wait returns early when one arrives). The task waits until Reply.
  virtual std::vector<SubpipelineRequest> TakeRequests() { return {}; }
  // Answers the request of the running task `index` (ignored when it is no longer running).
  virtual void Reply(int /*index*/, const Json& /*reply*/) {}
  virtual void Start(TaskJob job) = 0;
  // Waits up to timeout_s for tasks to finish; returns those that did (maybe none).
  virtual std::vector<TaskOutcome> Wait(double timeout_s) = 0;
  // Stops every running task (interrupt); their outcomes are dropped.
  virtual void CancelAll() = 0;
};

// Runs a job in the calling process: checks every input's file digest against its record
// (a mismatch: ok = false, bad_inputs), sets the OpenMP thread budget, calls StageKind::Run,
// publishes the artifact with the data digest of each input as consumed in its provenance.
// Never throws: failures come back as ok = false.
// `subpipelines` serves StageContext::Evaluate (null: the task cannot evaluate any).
TaskOutcome RunTaskJob(const TaskJob& job, const TaskLogSink& log, SubpipelineRunner* subpipelines = nullptr);

struct LocalExecutorOptions {
  int slots = 1;
  double task_timeout_s = 0.0;  // 0: none
  TaskLogSink log;
};
std::unique_ptr<Executor> MakeLocalExecutor(LocalExecutorOptions options);

}  // namespace mpdem::engine
