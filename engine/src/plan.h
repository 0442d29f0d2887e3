// Manifest -> validated task graph and task keys (docs/design.md §7.2, §7.3).
//
// A manifest is {"pipeline": NAME, "stages": {STAGE: {"kind", "params", "inputs", "sweep"}}}.
// Each stage expands into tasks: one per point of the Cartesian product of its sweep, joined
// with the tasks of its single-artifact (map) inputs on their shared sweep coordinates.
// Every error is a UserError naming the manifest, the JSON path and the reason.
#pragma once

#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "mpdem/engine/error.h"
#include "mpdem/engine/stage.h"

namespace mpdem::engine {

struct Task {
  std::string key;    // SHA-256 hex of the canonical key document
  std::string stage;  // manifest stage name
  std::string label;  // "stage" or "stage[coord=value,...]"
  std::string kind;
  int version = 0;
  const StageKind* stage_kind = nullptr;
  Json params;       // resolved: defaults filled, kFile values as absolute paths
  Json lock_params;  // as params, kFile values as {"path": absolute, "sha256": content hash}
  Json coords;       // sweep coordinates (own and inherited): {param: value}
  // role -> upstream task indices (in Plan::tasks). many = false roles hold exactly one.
  std::map<std::string, std::vector<int>> inputs;
  std::map<std::string, bool> input_is_many;  // role -> fan-in (many) semantics
  std::vector<int> deps;                      // distinct upstream task indices, sorted
  // The canonical document whose SHA-256 is the key (kFile values as {"sha256": ...}).
  std::string key_document;

  Json InputKeys(const std::vector<Task>& all) const;  // {role: key | [keys]}
};

struct PlanOptions {
  std::vector<std::string> sets;    // "STAGE.PARAM=VALUE"
  std::vector<std::string> stages;  // --stage selection (empty: every stage)
};

struct Plan {
  std::filesystem::path manifest_path;  // absolute
  std::string manifest_display;         // as the user wrote it, for messages
  std::string manifest_sha256;
  std::string pipeline;
  std::vector<Task> tasks;  // topological order; inputs point to earlier tasks
  PlanOptions options;
};

// Reads, validates and expands a manifest file. Throws UserError.
Plan BuildPlan(const Registry& registry, const std::filesystem::path& manifest,
               const PlanOptions& options);

// Same from an already parsed document; file parameters resolve relative to base_dir.
Plan BuildPlanFromJson(const Registry& registry, const Json& manifest,
                       const std::string& display_name, const std::filesystem::path& base_dir,
                       const PlanOptions& options);

// The task key of a key document: SHA-256 over its canonical JSON.
std::string TaskKey(const std::string& kind, int version, const Json& key_params,
                    const Json& input_keys, std::string* key_document = nullptr);

// One evaluation of a sub-pipeline fragment (docs/design.md §7.8), planned as
// BuildPlanFromJson plans a manifest: the values substituted for the fragment's "${VAR}"
// placeholders, then the same checks, expansion and keys. A message reads
// "display: WHERE.JSON.PATH: why (NOTE)", WHERE being the fragment's JSON path in its
// manifest ("stages.scan.params.pipeline") and NOTE naming the task and evaluation. Throws
// UserError.
Plan PlanEvaluation(const Registry& registry, const Json& fragment, const Json& values,
                    const std::string& display, const std::string& where, const std::string& note,
                    const std::filesystem::path& base_dir);

// A task of evaluation `evaluation` of a sub-pipeline as a child of `parent`: stage
// "PARENT_STAGE/STAGE", label "PARENT_LABEL/eN/LABEL" (its key is its own: a child equal to
// a top-level task is that task).
void MakeChildOf(Task& child, const Task& parent, int evaluation);

// The fragment with an evaluation's values in place of its placeholders. Throws UserError
// "PATH: why" (PATH inside the fragment) for a placeholder without a value, a value no
// placeholder uses, a "${" inside a longer string, or a name that is not [A-Za-z_][A-Za-z0-9_]*.
// A string that starts "$${" loses its first "$" and is no placeholder: a fragment holding
// another fragment (a task of it evaluates sub-pipelines too) writes the inner one's as "$${VAR}".
Json SubstituteFragment(const Json& fragment, const Json& values);

// Levenshtein-nearest candidate, or "" when nothing is close (for "did you mean").
std::string NearestName(const std::string& name, const std::vector<std::string>& candidates);

// Limits of what a manifest may hold (stated in the errors that enforce them).
inline constexpr int kMaxJsonDepth = 64;          // nesting of arrays and objects
inline constexpr std::size_t kMaxPlanTasks = 100000;  // tasks of one plan (sweeps multiply)

// A JSON syntax error (UserError "display:line:column: invalid JSON: ...").
class JsonSyntaxError : public UserError {
 public:
  using UserError::UserError;
};

// Parses JSON text. Throws JsonSyntaxError for a syntax error, and UserError
// "display: JSON.PATH: why" for a document JSON allows but a manifest must not hold: nesting
// deeper than kMaxJsonDepth, a key twice in one object, a number that overflows a double or
// is subnormal (below 2.2e-308).
Json ParseJsonText(const std::string& text, const std::string& display_name);

}  // namespace mpdem::engine
