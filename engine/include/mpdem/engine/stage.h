// Stage kinds: the unit of work the engine knows. A stage library (calibrate/, validate/)
// implements StageKind for each kind and registers it by name in a Registry from its
// Register...Stages() function, called explicitly by the executable (static
// self-registration is silently dropped by linkers). The engine knows nothing else of them.
#pragma once

#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <ostream>
#include <string>
#include <vector>

#include "mpdem/engine/artifact.h"
#include "mpdem/engine/error.h"

namespace mpdem::engine {

// Parameter types in a manifest. kFile is a path (resolved relative to the manifest's
// directory); its content hash, not its path or time, enters the task key. kAny leaves the
// check to StageKind::Check (e.g. a loading case that is a name or an array of 12 rates).
enum class ParamType { kBool, kInteger, kNumber, kString, kArray, kObject, kFile, kAny };
std::string ToString(ParamType type);
std::optional<ParamType> ParamTypeFromString(const std::string& name);

struct ParamSpec {
  std::string name;
  ParamType type = ParamType::kNumber;
  Json default_value;  // filled in when the manifest omits the parameter; null allowed
  std::string unit;    // SI unit ("m", "Pa", "N", "s", "1" for dimensionless, "" if n/a)
  std::optional<double> minimum;  // inclusive bounds for kInteger/kNumber
  std::optional<double> maximum;
  bool exclusive_minimum = false;  // true: value must be > minimum
  bool exclusive_maximum = false;
  std::vector<std::string> choices;  // allowed values for kString (empty: any string)
  bool nullable = false;             // null is an allowed value
  bool required = false;             // no default: the manifest must give it
  std::string doc;                   // one line
};

struct InputSpec {
  std::string role;
  bool required = true;
  // many = false: exactly one artifact per task; an upstream stage with k tasks then gives
  // k tasks of this stage (map). many = true: every task of the upstream stage(s) arrives
  // under this role (fan-in), e.g. every loading case of a PD sweep into one fit.
  bool many = false;
  std::vector<std::string> kinds;  // accepted upstream kinds (empty: any)
  std::string doc;
};

// One upstream artifact handed to a task.
struct InputArtifact {
  std::string key;
  std::string stage;  // manifest stage name
  std::string label;  // task label, e.g. "pd[case=uniaxial]"
  std::string kind;
  int version = 0;
  std::filesystem::path file;  // published HDF5 artifact
  Json params;                 // resolved params of the upstream task
  Json summary;
  std::string file_sha256;     // as recorded: the engine checks the file against it before the task runs
  std::string data_sha256;
  ArtifactReader Open() const { return ArtifactReader(file); }
};

class Logger {
 public:
  explicit Logger(std::function<void(const std::string& level, const std::string& message)> sink)
      : sink_(std::move(sink)) {}
  void Info(const std::string& message) const { sink_("info", message); }
  void Warn(const std::string& message) const { sink_("warning", message); }
  // The share of the task's work done so far, in (0, 1] (a load step k of n, a stress
  // reached of the target): the run's ETA scales the task's elapsed time by it. Not printed.
  void Progress(double fraction) const;

 private:
  std::function<void(const std::string&, const std::string&)> sink_;
};

// Sub-pipelines (docs/design.md §7.8): a stage's run may evaluate manifest fragments, each
// evaluation with its own values for the fragment's placeholders. A fragment is an object
// {"stages": {NAME: {kind, params, inputs, sweep}}} as in a manifest; any string value that is
// exactly "${VAR}" stands for the evaluation's value of VAR (any JSON value; "$${VAR}" is a
// placeholder of a fragment nested in this one, left for it). Every
// evaluation is planned by the same planner as a manifest (the same keys: an evaluation equal
// to an earlier one, or to a top-level task, is taken from the cache) and its tasks run
// through the run's scheduler and executor, within its -j, as children of the calling task.
struct EvaluationResult {
  enum class Status {
    kOk,       // every task of the evaluation computed or cached
    kFailed,   // a task failed (its error, a crash, a timeout) or was skipped after one
    kInvalid,  // the fragment did not plan with these values (a value out of bounds, ...)
  };
  Status status = Status::kFailed;
  std::string error;  // kFailed, kInvalid: what, naming the task
  // The artifacts of the evaluation's tasks by fragment stage name, in plan order (kOk: all).
  std::map<std::string, std::vector<InputArtifact>> stages;
  bool ok() const { return status == Status::kOk; }
  // The single task of a fragment stage; nullptr when absent (or not ok).
  const InputArtifact* Task(const std::string& stage) const {
    auto it = stages.find(stage);
    return it == stages.end() || it->second.empty() ? nullptr : &it->second.front();
  }
};

// What the engine gives a running task to evaluate sub-pipelines with (StageContext).
class SubpipelineRunner {
 public:
  virtual ~SubpipelineRunner() = default;
  // Evaluates `fragment` once per element of `values` ({VAR: value} each); returns the
  // results in the order of `values`, whatever order they finished in. Independent
  // evaluations run in parallel. A failed evaluation is a result, never an exception; throws
  // TaskError only when the run cannot evaluate at all (it is stopping).
  virtual std::vector<EvaluationResult> Evaluate(const Json& fragment, const std::vector<Json>& values) = 0;
};

// The fragment a stage kind will evaluate, declared from its resolved parameters
// (StageKind::Subpipelines) so that the planner checks it before anything runs, and `plan
// --explain` can say which evaluations are cached.
struct SubpipelineDecl {
  std::string param;            // the parameter holding the fragment (for messages: its JSON path)
  Json fragment;                // as written, with placeholders
  std::vector<Json> evaluations;  // values known before the run (at least one: checked)
};

struct StageContext {
  const Json& params;  // fully resolved: defaults filled, kFile values as absolute paths
  const std::map<std::string, std::vector<InputArtifact>>& inputs;  // by role
  int threads = 1;       // the executor's budget for this task; never a parameter
  std::string key;       // this task's key
  std::string label;     // this task's label
  const Logger& log;
  ArtifactWriter& artifact;
  SubpipelineRunner* subpipelines = nullptr;  // null where the task runs outside a scheduler

  // Evaluates sub-pipelines (SubpipelineRunner::Evaluate); TaskError when none can run here.
  std::vector<EvaluationResult> Evaluate(const Json& fragment, const std::vector<Json>& values) const {
    if (!subpipelines) throw TaskError(label + ": sub-pipelines cannot run here (no scheduler)");
    return subpipelines->Evaluate(fragment, values);
  }

  // Convenience: the single artifact of a many = false role, or nullptr if absent.
  const InputArtifact* Input(const std::string& role) const {
    auto it = inputs.find(role);
    if (it == inputs.end() || it->second.empty()) return nullptr;
    return &it->second.front();
  }
};

class StageKind {
 public:
  virtual ~StageKind() = default;
  virtual std::string name() const = 0;  // e.g. "pd.plate_confinement"
  // Bumped by hand when results change meaning; enters every task key of this kind.
  virtual int version() const = 0;
  virtual std::string doc() const = 0;  // one paragraph
  virtual std::vector<ParamSpec> params() const = 0;
  virtual std::vector<InputSpec> inputs() const = 0;
  // Checks beyond type/bounds/choices, on resolved params (e.g. cross-field constraints, the
  // inner structure of a kObject). Return a message whose first word is the offending
  // parameter's name (or dotted sub-path: "bounds.A"); the engine prefixes the JSON path.
  virtual std::optional<std::string> Check(const Json& /*params*/) const { return std::nullopt; }
  // The sub-pipelines Run evaluates (StageContext::Evaluate), from resolved params: each
  // fragment is planned with each known evaluation before anything runs (a malformed
  // fragment, an unknown placeholder or kind, is a user error naming its JSON path).
  virtual std::vector<SubpipelineDecl> Subpipelines(const Json& /*params*/) const { return {}; }
  // Runs the task: write arrays into ctx.artifact and return the summary (small JSON of the
  // headline results; `mpdem show` prints it, the lock file records it). Throw to fail.
  virtual Json Run(StageContext& ctx) const = 0;
};

class Registry {
 public:
  // Aborts (a bug) if the name is registered twice.
  void Register(std::unique_ptr<StageKind> kind);
  const StageKind* Find(const std::string& name) const;  // nullptr if unknown
  std::vector<std::string> Names() const;                // sorted
  // The schema `mpdem stages --json` prints: {kind: {version, doc, params: [...], inputs: [...]}}.
  Json Schemas() const;

 private:
  std::map<std::string, std::unique_ptr<StageKind>> kinds_;
};

}  // namespace mpdem::engine
