// `mpdem run` and `mpdem plan`.
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <memory>

#include "cache.h"
#include "canonical_json.h"
#include "cli_common.h"
#include "eta.h"
#include "integrity.h"
#include "lock_file.h"
#include "mpi_executor.h"
#include "mpdem/engine/error.h"
#include "plan.h"
#include "scheduler.h"

namespace mpdem::engine {

namespace fs = std::filesystem;

namespace {

// --task-timeout's largest value (about 31 years): beyond it a timer would overflow.
constexpr double kMaxTaskTimeout = 1e9;

struct PlanArgs {
  std::string manifest;
  std::vector<std::string> stages, sets;
  std::string cache;
};

void AddPlanArgs(CLI::App* sub, PlanArgs& a) {
  sub->add_option("manifest", a.manifest, "pipeline manifest (JSON)")->required();
  sub->add_option("--stage", a.stages, "run only this stage and what it needs (repeatable)");
  sub->add_option("--set", a.sets, "override a parameter: STAGE.PARAM=VALUE (VALUE as JSON, else a string; repeatable)");
  AddCacheOption(sub, a.cache);
}

Plan MakePlan(const Registry& registry, const PlanArgs& a) {
  return BuildPlan(registry, a.manifest, PlanOptions{a.sets, a.stages});
}

// Progress: a live line on a terminal, plain log lines otherwise, nothing with -q. The ETA
// comes from EtaEstimator (eta.h): the running tasks' own progress reports and recorded wall
// times, or "ETA unknown".
class Progress final : public RunObserver {
 public:
  Progress(bool quiet, bool tty, const Plan& plan, WallTimeHistory history)
      : quiet_(quiet), tty_(tty), eta_(plan, std::move(history)) {}
  void OnTaskStarted(int index, const Task&) override { eta_.Started(index, Now()); }
  void OnTaskProgress(int index, double fraction) { eta_.Progress(index, fraction, Now()); }
  void OnTaskFinished(int index, const Task& task, const TaskRunStatus& st) override {
    eta_.Finished(index, st.status, st.seconds);
    if (st.status == "cached") return;
    if (quiet_ && st.status != "failed") return;
    ClearLine();
    std::string line = "mpdem: " + st.status + " " + task.label + " " + ShortKey(task.key);
    if (st.status == "computed" || st.status == "failed") line += " (" + FormatSeconds(st.seconds) + ")";
    if (!st.error.empty()) line += ": " + st.error;
    std::cerr << line << "\n";
  }
  void OnChildFinished(const Task& task, const TaskRunStatus& st) override {
    if (st.status == "cached" || quiet_) return;
    ClearLine();
    std::string line = "mpdem:   " + st.status + " " + task.label + " " + ShortKey(task.key);
    if (st.status == "computed" || st.status == "failed") line += " (" + FormatSeconds(st.seconds) + ")";
    if (!st.error.empty()) line += ": " + st.error;
    std::cerr << line << "\n";
  }
  void OnTick(int done, int total, const std::vector<std::string>& running, int slots,
              double elapsed) override {
    if (quiet_ || !tty_) return;
    const auto now = std::chrono::steady_clock::now();
    if (now - last_ < std::chrono::milliseconds(100) && done != total) return;
    last_ = now;
    std::string line = "[" + std::to_string(done) + "/" + std::to_string(total) + "] " + FormatSeconds(elapsed);
    if (done < total) {
      const auto eta = eta_.Remaining(slots, Now());
      line += eta ? ", ETA " + FormatSeconds(*eta)
                  : ", ETA unknown (" + std::to_string(eta_.WithoutEstimate(Now())) + " not timed yet)";
    }
    if (!running.empty()) {
      line += " | running " + std::to_string(running.size()) + ": ";
      for (std::size_t i = 0; i < running.size() && i < 3; ++i) line += (i ? ", " : "") + running[i];
      if (running.size() > 3) line += ", ...";
    }
    if (line.size() > 120) line = line.substr(0, 117) + "...";
    std::cerr << "\r\033[K" << line << std::flush;
    drawn_ = true;
  }
  void OnWarning(const std::string& message) override {
    ClearLine();
    std::cerr << "mpdem: warning: " << message << "\n";
  }
  void ClearLine() {
    if (drawn_) std::cerr << "\r\033[K" << std::flush;
    drawn_ = false;
  }

 private:
  double Now() const { return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0_).count(); }
  bool quiet_, tty_;
  bool drawn_ = false;
  EtaEstimator eta_;
  std::chrono::steady_clock::time_point t0_ = std::chrono::steady_clock::now();
  std::chrono::steady_clock::time_point last_{};
};

// ", sub-pipelines: N tasks (a computed, b cached, c failed)" when the run's tasks have children.
std::string ChildCounts(const RunResult& result) {
  if (result.children.empty()) return "";
  std::map<std::string, int> counts;
  for (const auto& c : result.children) ++counts[c.status];
  std::string out = "; sub-pipelines: " + std::to_string(result.children.size()) + " tasks (";
  bool first = true;
  for (const auto& [status, n] : counts) {
    out += (first ? "" : ", ") + std::to_string(n) + " " + status;
    first = false;
  }
  return out + ")";
}

int DoRun(const Registry& registry, MpiRunSupport& mpi, const PlanArgs& a, int jobs, int threads_per_task,
          double timeout_s, bool force, bool json, bool quiet, const std::string& lock_option) {
  if (auto status = mpi.StartOrServe(registry)) return *status;  // worker ranks serve and return
  if (jobs < 1) throw UserError("-j " + std::to_string(jobs) + ": must be >= 1");
  if (threads_per_task < 0) throw UserError("--threads-per-task must be >= 1");
  if (!(timeout_s >= 0 && timeout_s <= kMaxTaskTimeout)) {
    char shown[32];
    std::snprintf(shown, sizeof shown, "%g", timeout_s);  // inf and nan too
    throw UserError(std::string("--task-timeout ") + shown + ": must be a number of seconds in [0, " +
                    FormatNumber(kMaxTaskTimeout) + "] (0: no timeout)");
  }
  const Plan plan = MakePlan(registry, a);  // user errors stop here: nothing written yet
  const fs::path lock_path = lock_option.empty() ? DefaultLockPath(plan.manifest_path) : fs::path(lock_option);
  CheckOutputPath(lock_path, {plan.manifest_path}, lock_option.empty() ? "lock" : "--lock");
  Cache cache(ResolveCacheDir(a.cache), true);

  const bool tty = isatty(STDERR_FILENO) != 0;
  Progress progress(quiet, tty, plan, HistoryFromWallTimes(cache.WallTimes()));
  LocalExecutorOptions eo;
  eo.slots = jobs;
  eo.task_timeout_s = timeout_s;
  eo.log = [&](const TaskJob& job, const std::string& level, const std::string& message) {
    if (level == "progress") {
      char* end = nullptr;
      const double f = std::strtod(message.c_str(), &end);
      if (end != message.c_str() && job.index < static_cast<int>(plan.tasks.size()))
        progress.OnTaskProgress(job.index, f);  // the ETA counts the plan's own tasks
      return;
    }
    if (quiet && level != "warning") return;
    progress.ClearLine();
    std::cerr << "[" << job.label << "] " << (level == "output" ? "" : level + ": ") << message << "\n";
  };
  auto executor = mpi.active() ? mpi.MakeExecutor(timeout_s, eo.log) : MakeLocalExecutor(eo);
  RunOptions ro;
  ro.force = force;
  ro.registry = &registry;
  ro.threads_per_task = threads_per_task > 0   ? threads_per_task
                        : mpi.active()           ? mpi.DefaultThreadsPerTask()
                                                 : std::max(1, AvailableCores() / jobs);
  if (!mpi.active()) WarnIfOversubscribed(jobs, ro.threads_per_task);
  RunResult result = RunPlan(plan, cache, *executor, ro, &progress);
  progress.ClearLine();
  std::string lock_error;
  try {
    WriteJsonFile(lock_path, BuildLock(plan, result));
  } catch (const UserError& e) {
    lock_error = e.what();
    result.status = "failed";
  }

  std::map<std::string, int> counts;
  for (const auto& t : result.tasks) ++counts[t.status];
  if (json) {
    Json tasks = Json::array();
    for (std::size_t i = 0; i < plan.tasks.size(); ++i) {
      const auto& st = result.tasks[i];
      Json t = {{"stage", plan.tasks[i].stage}, {"label", plan.tasks[i].label}, {"key", plan.tasks[i].key},
                {"status", st.status}, {"seconds", st.seconds}};
      if (!st.error.empty()) t["error"] = st.error;
      tasks.push_back(t);
    }
    Json children = Json::array();
    for (const auto& c : result.children) {
      Json j = {{"parent", c.parent_key}, {"parent_label", c.parent_label}, {"evaluation", c.evaluation},
                {"values", c.values}, {"label", c.record.label}, {"key", c.record.key}, {"status", c.status},
                {"seconds", c.seconds}};
      if (!c.error.empty()) j["error"] = c.error;
      children.push_back(j);
    }
    Json summary = {{"status", result.status == "ok" ? "ok" : "failed"},
                    {"run_id", result.run_id},
                    {"lock", lock_error.empty() ? Json(fs::absolute(lock_path).string()) : Json(nullptr)},
                    {"seconds", result.seconds},
                    {"tasks", tasks},
                    {"children", children}};
    if (!result.error.empty() || !lock_error.empty())
      summary["error"] = result.error.empty() ? lock_error : result.error;
    std::cout << summary.dump() << "\n";
  }
  if (!result.error.empty()) std::cerr << "mpdem: run stopped: " << result.error << "\n";
  if (!lock_error.empty()) std::cerr << "mpdem: lock not written: " << lock_error << "\n";
  if (!quiet || result.status != "ok")
    std::cerr << "mpdem: " << result.status << ": " << plan.tasks.size() << " tasks, " << counts["computed"]
              << " computed, " << counts["cached"] << " cached, " << counts["failed"] << " failed, "
              << counts["skipped"] << " skipped" << ChildCounts(result) << " in " << FormatSeconds(result.seconds)
              << (lock_error.empty() ? "; lock " + lock_path.string() : std::string("; no lock written")) << "\n";
  return result.status == "ok" ? 0 : 1;
}

// What differs between a task to compute and the last recorded one of the same label (else
// stage): kind version, each resolved parameter, each input key.
Json Explain(const Task& t, const Plan& plan, Cache* cache) {
  Json out = Json::array();
  if (!cache) return Json::array({"no cache yet: every task is new"});
  std::optional<TaskRecord> prev;
  auto same_label = cache->FindLabel(t.label);
  for (auto& r : same_label)
    if (r.key != t.key && r.stage == t.stage) {
      prev = r;
      break;
    }
  if (!prev) prev = cache->LastOfStage(t.stage, t.key);
  if (!prev) return Json::array({"no earlier task of stage '" + t.stage + "' is recorded"});
  out.push_back("compared with " + prev->label + " " + ShortKey(prev->key) + " (" + prev->status + ")");
  if (prev->kind != t.kind) out.push_back("kind: " + prev->kind + " -> " + t.kind);
  if (prev->version != t.version)
    out.push_back("version: " + std::to_string(prev->version) + " -> " + std::to_string(t.version));
  std::set<std::string> names;
  for (auto it = t.lock_params.begin(); it != t.lock_params.end(); ++it) names.insert(it.key());
  for (auto it = prev->params.begin(); it != prev->params.end(); ++it) names.insert(it.key());
  for (const auto& n : names) {
    const Json a = prev->params.contains(n) ? prev->params[n] : Json("(absent)");
    const Json b = t.lock_params.contains(n) ? t.lock_params[n] : Json("(absent)");
    if (CanonicalJson(a) != CanonicalJson(b)) out.push_back("params." + n + ": " + a.dump() + " -> " + b.dump());
  }
  const Json inputs = t.InputKeys(plan.tasks);
  std::set<std::string> roles;
  for (auto it = inputs.begin(); it != inputs.end(); ++it) roles.insert(it.key());
  for (auto it = prev->inputs.begin(); it != prev->inputs.end(); ++it) roles.insert(it.key());
  for (const auto& r : roles) {
    const Json a = prev->inputs.contains(r) ? prev->inputs[r] : Json(nullptr);
    const Json b = inputs.contains(r) ? inputs[r] : Json(nullptr);
    if (a != b) out.push_back("inputs." + r + ": changed (an upstream task changed)");
  }
  if (out.size() == 1) out.push_back("no resolved field differs (the earlier record " +
                                     std::string(prev->status == "failed" ? "failed" : "is missing its artifact") + ")");
  return out;
}

// What `plan --explain` says of a task's sub-pipeline evaluations (docs/design.md §7.8): those
// its kind declares, planned now (each child cached or to compute), and those an earlier run
// of the task recorded (evaluations decided while it ran, such as an optimiser's steps, are
// known no other way). Lines for the text form; `json` gets {"known", "recorded"}.
std::vector<std::string> ExplainChildren(const Registry& registry, const Task& t, const Plan& plan, Cache* cache,
                                         Json& json) {
  std::vector<std::string> lines;
  auto is_cached = [&](const std::string& key) {
    if (!cache) return false;
    for (const auto& r : cache->FindOk({key}))
      if (StatArtifact(cache->ArtifactFile(r), nullptr)) return true;
    return false;
  };
  Json known = Json::array();
  int evaluation = 0;
  for (const SubpipelineDecl& sub : t.stage_kind->Subpipelines(t.params)) {
    int cached = 0, to_compute = 0;
    for (const Json& values : sub.evaluations) {
      const Plan p = PlanEvaluation(registry, sub.fragment, values, plan.manifest_display, "", "",
                                    plan.manifest_path.parent_path());
      Json children = Json::array();
      std::string line = "  e" + std::to_string(evaluation) + " " + values.dump() + ":";
      for (Task c : p.tasks) {
        MakeChildOf(c, t, evaluation);
        const bool hit = is_cached(c.key);
        (hit ? cached : to_compute)++;
        children.push_back({{"label", c.label}, {"key", c.key}, {"cached", hit}});
        line += std::string(" ") + (hit ? "cached " : "compute ") + c.label + " " + ShortKey(c.key) + ";";
      }
      line.pop_back();
      known.push_back({{"evaluation", evaluation}, {"values", values}, {"tasks", children}});
      if (evaluation < 20) lines.push_back(line);
      ++evaluation;
    }
    if (evaluation > 20) lines.push_back("  ... " + std::to_string(evaluation - 20) + " more evaluations");
    lines.insert(lines.begin(), "sub-pipeline evaluations known before the run (parameter " + sub.param + "): " +
                                    std::to_string(sub.evaluations.size()) + ", their tasks " +
                                    std::to_string(cached) + " cached, " + std::to_string(to_compute) + " to compute");
  }
  Json recorded = Json::array();
  if (cache) {
    std::map<std::string, int> counts;
    std::set<int> evaluations;
    for (const ChildRecord& c : cache->Children(t.key)) {
      const std::string status = is_cached(c.child) ? "cached" : cache->Find(c.child) ? "failed" : "missing";
      ++counts[status];
      evaluations.insert(c.evaluation);
      recorded.push_back({{"evaluation", c.evaluation}, {"values", c.values}, {"label", c.label}, {"key", c.child},
                          {"status", status}});
    }
    if (!recorded.empty())
      lines.push_back("recorded by an earlier run of this task (evaluations decided while it ran included): " +
                      std::to_string(evaluations.size()) + " evaluations, " + std::to_string(recorded.size()) +
                      " tasks: " + std::to_string(counts["cached"]) + " cached, " + std::to_string(counts["failed"]) +
                      " failed, " + std::to_string(counts["missing"]) + " missing");
    else if (!known.empty())
      lines.push_back("no earlier run of this task recorded evaluations (those decided while it runs are not known before)");
  }
  if (!known.empty() || !recorded.empty()) json = {{"known", known}, {"recorded", recorded}};
  return lines;
}

std::string DotEscape(const std::string& s) {
  std::string out;
  for (char c : s) {
    if (c == '"' || c == '\\') out.push_back('\\');
    out.push_back(c);
  }
  return out;
}

int DoPlan(const Registry& registry, const PlanArgs& a, bool json, bool dot, bool explain) {
  const Plan plan = MakePlan(registry, a);
  std::unique_ptr<Cache> cache;
  const fs::path dir = ResolveCacheDir(a.cache);
  if (fs::exists(dir / "index.sqlite")) cache = std::make_unique<Cache>(dir, false);
  std::set<std::string> cached;
  if (cache) {
    std::vector<std::string> keys;
    for (const auto& t : plan.tasks) keys.push_back(t.key);
    for (const auto& r : cache->FindOk(keys))
      if (StatArtifact(cache->ArtifactFile(r), nullptr)) cached.insert(r.key);
  }
  if (dot) {
    std::cout << "digraph mpdem {\n  rankdir=LR;\n  node [shape=box, style=filled, fontname=\"Helvetica\"];\n";
    for (const auto& t : plan.tasks)
      std::cout << "  \"" << t.key << "\" [label=\"" << DotEscape(t.label) << "\\n" << DotEscape(t.kind) << "\\n"
                << ShortKey(t.key) << "\", fillcolor=\"" << (cached.count(t.key) ? "palegreen" : "lightgoldenrod1")
                << "\"];\n";
    for (const auto& t : plan.tasks)
      for (const auto& [role, ups] : t.inputs)
        for (int u : ups)
          std::cout << "  \"" << plan.tasks[u].key << "\" -> \"" << t.key << "\" [label=\"" << DotEscape(role) << "\"];\n";
    std::cout << "}\n";
    return 0;
  }
  if (json) {
    Json tasks = Json::array();
    for (const auto& t : plan.tasks) {
      Json deps = Json::array();
      for (int d : t.deps) deps.push_back(plan.tasks[d].label);
      Json j = {{"stage", t.stage}, {"label", t.label}, {"kind", t.kind}, {"version", t.version},
                {"key", t.key}, {"cached", cached.count(t.key) > 0}, {"params", t.lock_params},
                {"inputs", t.InputKeys(plan.tasks)}, {"depends_on", deps}, {"coords", t.coords}};
      if (explain && !cached.count(t.key)) j["explain"] = Explain(t, plan, cache.get());
      if (explain) {
        Json children;
        ExplainChildren(registry, t, plan, cache.get(), children);
        if (!children.is_null()) j["children"] = children;
      }
      tasks.push_back(j);
    }
    std::cout << Json{{"manifest", plan.manifest_path.string()}, {"pipeline", plan.pipeline},
                      {"cache", fs::absolute(dir).string()}, {"tasks", tasks}}
                     .dump(2)
              << "\n";
    return 0;
  }
  std::cout << "plan " << a.manifest << ": " << plan.tasks.size() << " tasks, " << cached.size() << " cached, "
            << plan.tasks.size() - cached.size() << " to compute\n";
  for (const auto& t : plan.tasks) {
    const bool c = cached.count(t.key) > 0;
    std::cout << "  " << (c ? "cached " : "compute") << "  " << ShortKey(t.key) << "  " << t.label << "  (" << t.kind
              << " v" << t.version << ")\n";
    if (explain && !c)
      for (const auto& line : Explain(t, plan, cache.get())) std::cout << "             " << line.get<std::string>() << "\n";
    if (explain) {
      Json children;
      for (const auto& line : ExplainChildren(registry, t, plan, cache.get(), children))
        std::cout << "             " << line << "\n";
    }
  }
  return 0;
}

}  // namespace

void AddRunCommands(CLI::App& app, const Registry& registry, CommandTable& table) {
  {
    auto a = std::make_shared<PlanArgs>();
    auto jobs = std::make_shared<int>(1), threads = std::make_shared<int>(0);
    auto timeout = std::make_shared<double>(0.0);
    auto force = std::make_shared<bool>(false), json = std::make_shared<bool>(false), quiet = std::make_shared<bool>(false);
    auto lock = std::make_shared<std::string>();
    auto mpi = std::make_shared<MpiRunSupport>();
    auto* sub = app.add_subcommand("run", "run a pipeline manifest (cached tasks are reused)");
    mpi->AddOptions(sub);
    AddPlanArgs(sub, *a);
    sub->add_option("-j,--jobs", *jobs, "tasks run in parallel (default 1)");
    sub->add_option("--threads-per-task", *threads, "OpenMP threads per task (default: cores / -j)");
    sub->add_option("--task-timeout", *timeout, "fail a task that runs longer than SECONDS (default: none)");
    sub->add_flag("--force", *force, "recompute every task of the plan, even cached ones");
    sub->add_flag("--json", *json, "print one JSON object with every task's status on stdout");
    sub->add_flag("-q,--quiet", *quiet, "no progress output");
    sub->add_option("--lock", *lock, "lock file to write (default: <manifest stem>.lock.json beside the manifest)");
    table.Add(sub, [=, &registry] {
      return DoRun(registry, *mpi, *a, *jobs, *threads, *timeout, *force, *json, *quiet, *lock);
    });
  }
  {
    auto a = std::make_shared<PlanArgs>();
    auto json = std::make_shared<bool>(false), dot = std::make_shared<bool>(false), explain = std::make_shared<bool>(false);
    auto* sub = app.add_subcommand("plan", "show the tasks a run would execute, with keys and cache state");
    AddPlanArgs(sub, *a);
    sub->add_flag("--json", *json, "print the plan as JSON");
    sub->add_flag("--dot", *dot, "print the task graph in Graphviz DOT");
    sub->add_flag("--explain", *explain, "for each task to compute, what differs from the last recorded task of its stage; for a "
                "task that evaluates sub-pipelines, its evaluations (known before the run, and recorded by an "
                "earlier one)");
    table.Add(sub, [=, &registry] { return DoPlan(registry, *a, *json, *dot, *explain); });
  }
}

}  // namespace mpdem::engine
