#include "scheduler.h"

#include <signal.h>
#include <unistd.h>

#include <chrono>
#include <ctime>
#include <queue>
#include <random>
#include <set>
#include <thread>

#include "integrity.h"
#include "mpdem/engine/error.h"

namespace mpdem::engine {

namespace fs = std::filesystem;

namespace {

volatile sig_atomic_t g_interrupted = 0;
void OnSignal(int) { g_interrupted = 1; }

// Installs SIGINT/SIGTERM handlers for the duration of a run, restoring the old ones.
class SignalGuard {
 public:
  SignalGuard() {
    g_interrupted = 0;
    struct sigaction sa {};
    sa.sa_handler = OnSignal;
    sigemptyset(&sa.sa_mask);
    sigaction(SIGINT, &sa, &old_int_);
    sigaction(SIGTERM, &sa, &old_term_);
  }
  ~SignalGuard() {
    sigaction(SIGINT, &old_int_, nullptr);
    sigaction(SIGTERM, &old_term_, nullptr);
  }

 private:
  struct sigaction old_int_ {}, old_term_ {};
};

enum class State { kPending, kWaiting, kRunning, kDone, kFailed, kSkipped };

TaskRecord BaseRecord(const std::vector<Task>& tasks, const Task& t) {
  TaskRecord r;
  r.key = t.key;
  r.stage = t.stage;
  r.label = t.label;
  r.kind = t.kind;
  r.version = t.version;
  r.params = t.lock_params;
  r.inputs = t.InputKeys(tasks);
  return r;
}

// Leftovers of a failed or killed publication of this key: the temporary files of dead
// writers, and a renamed file that was never recorded.
void RemoveLeftovers(const fs::path& cache_dir, const std::string& key) {
  const fs::path final_path = ArtifactPath(cache_dir, key);
  std::error_code ec;
  fs::remove(final_path, ec);
  for (const auto& e : fs::directory_iterator(final_path.parent_path(), ec)) {
    const std::string name = e.path().filename().string();
    if (name.rfind(key + ".h5.", 0) == 0 && name.size() > 4 && name.ends_with(kTemporarySuffix)) {
      const std::string pid_text = name.substr(key.size() + 4, name.size() - key.size() - 4 - 4);
      const long pid = std::strtol(pid_text.c_str(), nullptr, 10);
      if (pid > 0 && kill(static_cast<pid_t>(pid), 0) != 0 && errno == ESRCH) fs::remove(e.path(), ec);
    }
  }
}

}  // namespace

std::string NewRunId() {
  const std::time_t now = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&now, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y%m%dT%H%M%SZ", &tm);
  std::random_device rd;
  char suffix[16];
  std::snprintf(suffix, sizeof suffix, "%06x", rd() & 0xFFFFFF);
  return std::string(buf) + "-" + std::to_string(getpid()) + "-" + suffix;
}

namespace {

// A sub-pipeline evaluation asked for by a running task: its tasks (indices into the run's
// task list, in the fragment's plan order) and their fragment stage names.
struct Evaluation {
  int parent = -1;
  int number = 0;
  Json values;
  std::string invalid;  // the planner's message when the fragment did not plan
  std::vector<int> tasks;
  std::vector<std::string> stages;  // fragment stage names
  // PARENT/eN/LABEL: the task as a child of this evaluation (the task itself may be shared
  // with another evaluation or be a top-level task, and labelled as that).
  std::vector<std::string> labels;
};

}  // namespace

RunResult RunPlan(const Plan& plan, Cache& cache, Executor& executor, const RunOptions& options,
                  RunObserver* observer) {
  using Clock = std::chrono::steady_clock;
  const auto t0 = Clock::now();
  SignalGuard signals;
  // The plan's tasks, then the tasks of sub-pipeline evaluations as tasks ask for them.
  std::vector<Task> tasks = plan.tasks;
  const int top = static_cast<int>(plan.tasks.size());
  auto count = [&] { return static_cast<int>(tasks.size()); };
  RunResult result;
  result.run_id = NewRunId();
  result.tasks.resize(top);
  std::vector<State> state(top, State::kPending);
  std::vector<std::vector<int>> dependents(top);
  for (int i = 0; i < top; ++i)
    for (int d : tasks[i].deps) dependents[d].push_back(i);
  std::map<std::string, int> index_of_key;  // for evaluations: a task already in the run is reused
  for (int i = 0; i < top; ++i) index_of_key.emplace(tasks[i].key, i);

  cache.HoldShared();
  // A cache write that fails (a full disk, a damaged index) ends the run: what it cannot
  // record it must not compute.
  std::string fatal;
  auto guarded = [&](const std::function<void()>& f) {
    if (!fatal.empty()) return false;
    try {
      f();
      return true;
    } catch (const std::exception& e) {
      fatal = e.what();
      return false;
    }
  };
  auto warn = [&](const std::string& message) {
    if (observer) observer->OnWarning(message);
  };
  // A recorded artifact that is not the recorded file: set aside, the task computes again.
  auto usable = [&](const Task& t, const TaskRecord& rec) {
    std::string problem;
    if (!guarded([&] { problem = CheckArtifact(cache, rec, false); })) return false;
    if (problem.empty()) return true;
    fs::path moved;
    guarded([&] { moved = SetAside(cache, rec); });
    warn("the artifact of " + t.label + " " + rec.key.substr(0, 12) + " is not the recorded file (" + problem +
         ")" + (moved.empty() ? "" : ": set aside as " + moved.string()) + "; it is computed again");
    return false;
  };

  RunRecord run;
  run.run_id = result.run_id;
  run.manifest = plan.manifest_path.string();
  run.started = UnixTimeNow();
  run.status = "running";
  guarded([&] { cache.RecordRun(run); });

  int finished = 0;
  auto finish = [&](int i, State s, TaskRunStatus status) {
    state[i] = s;
    result.tasks[i] = std::move(status);
    ++finished;
    if (!observer) return;
    if (i < top)
      observer->OnTaskFinished(i, tasks[i], result.tasks[i]);
    else
      observer->OnChildFinished(tasks[i], result.tasks[i]);
  };
  // Dependents of a failed task are skipped, transitively.
  std::function<void(int)> skip_dependents = [&](int failed) {
    for (int d : dependents[failed]) {
      if (state[d] != State::kPending) continue;
      TaskRunStatus st;
      st.status = "skipped";
      st.error = "input " + tasks[failed].label + " " +
                 (state[failed] == State::kFailed ? "failed" : "was skipped");
      finish(d, State::kSkipped, st);
      skip_dependents(d);
    }
  };

  // Reuse: one read of the index for every key.
  auto reuse = [&](int from) {
    if (options.force) return;
    std::vector<std::string> keys;
    for (int i = from; i < count(); ++i) keys.push_back(tasks[i].key);
    std::map<std::string, TaskRecord> ok;
    for (auto& r : cache.FindOk(keys)) ok.emplace(r.key, std::move(r));
    for (int i = from; i < count(); ++i) {
      auto it = ok.find(tasks[i].key);
      if (it == ok.end() || !usable(tasks[i], it->second)) continue;
      TaskRunStatus st;
      st.status = "cached";
      st.record = it->second;
      finish(i, State::kDone, st);
    }
  };
  guarded([&] { reuse(0); });

  std::vector<int> remaining(top, 0);
  // Ready tasks: those of evaluations first (their parents wait for them, and a parent that
  // waits lends its slot: plan order would start every parent before any evaluation), then
  // in plan order.
  auto later = [top](int a, int b) { return (a >= top) != (b >= top) ? a < top : a > b; };
  std::priority_queue<int, std::vector<int>, decltype(later)> ready(later);
  auto count_remaining = [&](int i) {
    remaining[i] = 0;
    for (int d : tasks[i].deps)
      if (state[d] != State::kDone) ++remaining[i];
    if (remaining[i] == 0) ready.push(i);
  };
  for (int i = 0; i < top; ++i)
    if (state[i] == State::kPending) count_remaining(i);
  auto completed_ok = [&](int i) {
    for (int d : dependents[i])
      if (state[d] == State::kPending && --remaining[d] == 0) ready.push(d);
  };

  std::vector<std::pair<int, Clock::time_point>> waiting;  // claimed elsewhere, next check
  std::vector<std::string> claimed;
  auto make_job = [&](int i) {
    const Task& t = tasks[i];
    TaskJob job;
    job.index = i;
    job.kind = t.stage_kind;
    job.key = t.key;
    job.stage = t.stage;
    job.label = t.label;
    job.params = t.params;
    job.lock_params = t.lock_params;
    job.input_keys = t.InputKeys(tasks);
    job.threads = options.threads_per_task;
    job.cache_dir = cache.dir();
    for (const auto& [role, indices] : t.inputs)
      for (int u : indices) {
        const Task& up = tasks[u];
        const TaskRecord& rec = result.tasks[u].record;
        InputArtifact a;
        a.key = up.key;
        a.stage = up.stage;
        a.label = up.label;
        a.kind = up.kind;
        a.version = up.version;
        a.file = cache.ArtifactFile(rec);
        a.params = up.params;
        a.summary = rec.summary;
        a.file_sha256 = rec.file_sha256;
        a.data_sha256 = rec.data_sha256;
        job.inputs[role].push_back(std::move(a));
      }
    return job;
  };
  // Claims a ready task and starts it, or notes that it is done or busy elsewhere.
  auto try_start = [&](int i) {
    TaskRecord done;
    auto claim = cache.TryClaim(tasks[i].key, options.force ? nullptr : &done);
    if (claim == Cache::Claim::kDone && !usable(tasks[i], done))
      claim = cache.TryClaim(tasks[i].key, &done);  // the record is gone now
    if (claim == Cache::Claim::kDone && !options.force) {
      TaskRunStatus st;
      st.status = "cached";
      st.record = done;
      finish(i, State::kDone, st);
      completed_ok(i);
      return;
    }
    if (claim == Cache::Claim::kBusy) {
      state[i] = State::kWaiting;
      waiting.emplace_back(i, Clock::now() + std::chrono::duration_cast<Clock::duration>(
                                                 std::chrono::duration<double>(options.claim_poll_s)));
      return;
    }
    claimed.push_back(tasks[i].key);
    state[i] = State::kRunning;
    executor.Start(make_job(i));
    if (observer && i < top) observer->OnTaskStarted(i, tasks[i]);
  };

  // An input found bad by the task that was to read it: set aside and recomputed (once per
  // run), the task waits for it again.
  std::vector<int> recomputed(top, 0);
  auto redo_input = [&](int i, const std::string& bad_key) {
    int u = -1;
    for (int d : tasks[i].deps)
      if (tasks[d].key == bad_key) u = d;
    if (u < 0 || state[u] == State::kFailed || state[u] == State::kSkipped) return false;
    if (state[u] != State::kDone) return true;  // already being recomputed
    if (recomputed[u]++ > 0) return false;
    const fs::path moved = SetAside(cache, result.tasks[u].record);
    warn("the artifact of " + tasks[u].label + " " + bad_key.substr(0, 12) +
         " changed after it was recorded" + (moved.empty() ? "" : ": set aside as " + moved.string()) +
         "; it is computed again before " + tasks[i].label);
    state[u] = State::kPending;
    result.tasks[u] = TaskRunStatus{};
    --finished;
    for (int d : dependents[u])
      if (state[d] == State::kPending) ++remaining[d];
    count_remaining(u);
    return true;
  };

  // ---- sub-pipeline evaluations (docs/design.md §7.8)
  std::vector<Evaluation> evaluations;           // every evaluation asked for in this run
  std::vector<std::vector<int>> open_batches;    // indices into evaluations, one list per request
  std::vector<int> batch_parent;
  std::map<int, int> next_evaluation;            // parent task -> its next evaluation number
  const fs::path base_dir = plan.manifest_path.parent_path();
  // A task of an evaluation joins the run: reused when its key is already in the run, else
  // added (taken from the cache when recorded, else ready when its inputs are).
  auto add_child = [&](Task t) {
    if (auto it = index_of_key.find(t.key); it != index_of_key.end()) return it->second;
    const int i = count();
    index_of_key.emplace(t.key, i);
    tasks.push_back(std::move(t));
    state.push_back(State::kPending);
    dependents.emplace_back();
    remaining.push_back(0);
    recomputed.push_back(0);
    result.tasks.emplace_back();
    for (int d : tasks[i].deps) dependents[d].push_back(i);
    return i;
  };
  auto submit = [&](int parent, const Json& request) {
    const Task p = tasks[parent];  // a copy: add_child grows `tasks`
    const int first_new = count();
    std::vector<int> batch;
    std::vector<ChildRecord> rows;
    const bool first_request = !next_evaluation.count(parent);
    const Json& fragment = request.at("fragment");
    for (const Json& values : request.at("values")) {
      Evaluation e;
      e.parent = parent;
      e.number = next_evaluation[parent]++;
      e.values = values;
      const std::string note = "sub-pipeline of task " + p.label + ", evaluation " + std::to_string(e.number);
      Plan sub;
      try {
        if (!options.registry) throw UserError("this run cannot plan sub-pipelines");
        sub = PlanEvaluation(*options.registry, fragment, values, plan.manifest_display, "", note, base_dir);
      } catch (const UserError& x) {
        e.invalid = x.what();
      }
      std::vector<int> global(sub.tasks.size(), -1);
      for (std::size_t j = 0; j < sub.tasks.size(); ++j) {
        Task c = sub.tasks[j];
        for (auto& [role, list] : c.inputs)
          for (int& u : list) u = global[static_cast<std::size_t>(u)];
        for (int& d : c.deps) d = global[static_cast<std::size_t>(d)];
        e.stages.push_back(c.stage);
        MakeChildOf(c, p, e.number);
        e.labels.push_back(c.label);
        rows.push_back({p.key, e.number, c.key, c.label, values});
        global[j] = add_child(std::move(c));
        e.tasks.push_back(global[j]);
      }
      batch.push_back(static_cast<int>(evaluations.size()));
      evaluations.push_back(std::move(e));
    }
    cache.RecordChildren(p.key, rows, first_request);
    reuse(first_new);
    for (int i = first_new; i < count(); ++i)
      if (state[i] == State::kPending) count_remaining(i);
    open_batches.push_back(std::move(batch));
    batch_parent.push_back(parent);
  };
  auto terminal = [&](int i) { return state[i] == State::kDone || state[i] == State::kFailed || state[i] == State::kSkipped; };
  // Answers every request whose evaluations have all finished: one result each, in the order
  // asked for.
  auto answer = [&] {
    for (std::size_t b = 0; b < open_batches.size();) {
      bool done = state[batch_parent[b]] == State::kRunning;
      for (int e : open_batches[b])
        for (int i : evaluations[e].tasks) done = done && terminal(i);
      if (!done) {
        ++b;
        continue;
      }
      Json reply = Json::array();
      for (int ei : open_batches[b]) {
        const Evaluation& e = evaluations[ei];
        EvaluationResult r;
        r.status = e.invalid.empty() ? EvaluationResult::Status::kOk : EvaluationResult::Status::kInvalid;
        r.error = e.invalid;
        std::string skipped;
        for (std::size_t j = 0; j < e.tasks.size(); ++j) {
          const int i = e.tasks[j];
          const TaskRunStatus& st = result.tasks[i];
          if (state[i] != State::kDone) {
            r.status = EvaluationResult::Status::kFailed;
            const std::string why = tasks[i].label + " " + st.status + ": " + st.error;
            if (state[i] == State::kFailed && r.error.empty()) r.error = why;
            if (skipped.empty()) skipped = why;
            continue;
          }
          InputArtifact a;
          a.key = tasks[i].key;
          a.stage = e.stages[j];
          a.label = e.labels[j];
          a.kind = tasks[i].kind;
          a.version = tasks[i].version;
          a.file = cache.ArtifactFile(st.record);
          a.params = tasks[i].params;
          a.summary = st.record.summary;
          a.file_sha256 = st.record.file_sha256;
          a.data_sha256 = st.record.data_sha256;
          r.stages[e.stages[j]].push_back(std::move(a));
        }
        if (r.status == EvaluationResult::Status::kFailed) {
          if (r.error.empty()) r.error = skipped;
          r.stages.clear();
        }
        reply.push_back(EvaluationResultToJson(r));
      }
      executor.Reply(batch_parent[b], reply);
      open_batches.erase(open_batches.begin() + static_cast<std::ptrdiff_t>(b));
      batch_parent.erase(batch_parent.begin() + static_cast<std::ptrdiff_t>(b));
    }
  };

  bool interrupted = false;
  while (finished < count()) {
    if (g_interrupted) {
      interrupted = true;
      break;
    }
    if (!fatal.empty()) break;
    for (const auto& rq : executor.TakeRequests())
      if (state[rq.index] == State::kRunning) guarded([&] { submit(rq.index, rq.request); });
    answer();
    // Re-check tasks other processes are computing.
    const auto now = Clock::now();
    for (auto it = waiting.begin(); it != waiting.end();) {
      if (it->second <= now && executor.active() < executor.slots()) {
        const int i = it->first;
        it = waiting.erase(it);
        state[i] = State::kPending;
        guarded([&] { try_start(i); });
      } else {
        ++it;
      }
    }
    while (!ready.empty() && executor.active() < executor.slots()) {
      const int i = ready.top();
      ready.pop();
      if (state[i] == State::kPending && remaining[i] == 0) guarded([&] { try_start(i); });
      if (!fatal.empty()) break;
    }
    answer();  // evaluations found in the cache, or taken from it when claimed
    if (observer) {
      std::vector<std::string> labels;
      for (int i = 0; i < count(); ++i)
        if (state[i] == State::kRunning) labels.push_back(tasks[i].label);
      observer->OnTick(finished, count(), labels, executor.slots(),
                       std::chrono::duration<double>(Clock::now() - t0).count());
    }
    if (finished == count()) break;
    if (executor.running() == 0) {
      if (waiting.empty() && ready.empty()) {
        MPDEM_ASSERT(false, "scheduler stalled: tasks left but none ready, running or waiting");
      }
      if (ready.empty()) std::this_thread::sleep_for(std::chrono::duration<double>(options.claim_poll_s / 2));
      continue;
    }
    // Nothing can start while every slot is taken or nothing is ready: wait for the executor.
    const bool can_start = !ready.empty() && executor.active() < executor.slots();
    for (auto& o : executor.Wait(can_start ? 0.0 : waiting.empty() ? 0.5 : options.claim_poll_s)) {
      const int i = o.index;
      const Task& t = tasks[i];
      if (!fatal.empty()) {  // the run is stopping: what finished now is not recorded
        RemoveLeftovers(cache.dir(), t.key);
        state[i] = State::kPending;
        continue;
      }
      if (!o.ok && !o.bad_inputs.empty()) {
        bool redone = true;
        if (!guarded([&] {
              for (const auto& k : o.bad_inputs) redone = redo_input(i, k) && redone;
            })) {
          state[i] = State::kPending;
          continue;
        }
        if (redone) {
          state[i] = State::kPending;
          count_remaining(i);
          continue;
        }
        // An input still not its record after it was recomputed: the task fails below.
      }
      TaskRecord rec = BaseRecord(tasks, t);
      rec.seconds = o.seconds;
      rec.recorded_at = UnixTimeNow();
      TaskRunStatus st;
      st.seconds = o.seconds;
      if (o.ok) {
        rec.status = "ok";
        rec.artifact = fs::relative(o.artifact.file, cache.dir()).string();
        rec.file_sha256 = o.artifact.file_sha256;
        rec.data_sha256 = o.artifact.data_sha256;
        if (const auto stat = StatArtifact(o.artifact.file, nullptr)) {
          rec.file_size = stat->size;
          rec.file_identity = stat->identity;
        }
        rec.summary = o.summary;
        rec.provenance = o.provenance;
        if (!guarded([&] { cache.Record(rec); })) {
          RemoveLeftovers(cache.dir(), t.key);
          state[i] = State::kPending;
          continue;
        }
        st.status = "computed";
        st.record = rec;
        finish(i, State::kDone, st);
        completed_ok(i);
      } else {
        RemoveLeftovers(cache.dir(), t.key);
        rec.status = "failed";
        rec.error = o.error;
        if (!guarded([&] { cache.Record(rec); })) {
          state[i] = State::kPending;
          continue;
        }
        st.status = "failed";
        st.error = o.error;
        st.record = rec;
        finish(i, State::kFailed, st);
        skip_dependents(i);
      }
    }
  }

  const int n = count();
  bool any_failed = false;
  if (interrupted || !fatal.empty()) {
    executor.CancelAll();
    for (int i = 0; i < n; ++i)
      if (state[i] == State::kRunning) RemoveLeftovers(cache.dir(), tasks[i].key);
    try {
      cache.ReleaseClaims(claimed);
    } catch (const std::exception&) {
      // The claims stay; they are stale once this process has exited and the next run or gc
      // takes them over.
    }
    for (int i = 0; i < n; ++i)
      if (state[i] == State::kPending || state[i] == State::kWaiting || state[i] == State::kRunning) {
        result.tasks[i].status = "skipped";
        result.tasks[i].error = interrupted ? "interrupted" : "not run: " + fatal;
      }
  }
  // Only the plan's own tasks decide the run: a failed evaluation is its parent's result.
  for (int i = 0; i < top; ++i) any_failed |= result.tasks[i].status == "failed" || result.tasks[i].status == "skipped";
  result.error = fatal;
  result.status = interrupted ? "interrupted" : any_failed || !fatal.empty() ? "failed" : "ok";

  // Children of every task: as this run saw them, or (a parent taken from the cache) as the
  // index recorded them.
  std::map<int, std::vector<int>> by_parent;
  for (int e = 0; e < static_cast<int>(evaluations.size()); ++e) by_parent[evaluations[e].parent].push_back(e);
  std::set<std::string> listed;
  // The recorded children, read once (not one query per task of a large plan). A damaged
  // index only leaves them out of the lock; the run's own outcome stands.
  std::map<std::string, std::vector<ChildRecord>> recorded;
  try {
    for (auto& c : cache.AllChildren()) recorded[c.parent].push_back(std::move(c));
  } catch (const std::exception&) {
  }
  std::function<void(const std::string&, const std::string&, int)> recorded_children =
      [&](const std::string& parent_key, const std::string& parent_label, int depth) {
        if (depth > 64 || !listed.insert(parent_key).second) return;
        auto found = recorded.find(parent_key);
        if (found == recorded.end()) return;
        for (const ChildRecord& row : found->second) {
          ChildTaskStatus c{parent_key, parent_label, row.evaluation, row.values, "missing", 0.0, "", {}};
          std::optional<TaskRecord> rec;
          try {
            rec = cache.Find(row.child);
          } catch (const std::exception&) {
          }
          if (rec) {
            c.status = rec->status == "ok" ? "cached" : "failed";
            c.error = rec->error;
            c.record = *rec;
          }
          c.record.key = row.child;
          c.record.label = row.label;
          result.children.push_back(c);
          if (c.status == "cached") recorded_children(c.record.key, c.record.label, depth + 1);
        }
      };
  std::function<void(int)> children_of = [&](int parent) {
    if (!by_parent.count(parent)) {
      if (state[parent] == State::kDone) recorded_children(tasks[parent].key, tasks[parent].label, 0);
      return;
    }
    if (!listed.insert(tasks[parent].key).second) return;
    for (int e : by_parent[parent])
      for (std::size_t j = 0; j < evaluations[e].tasks.size(); ++j) {
        const int i = evaluations[e].tasks[j];
        const TaskRunStatus& st = result.tasks[i];
        result.children.push_back({tasks[parent].key, tasks[parent].label, evaluations[e].number,
                                   evaluations[e].values, st.status, st.seconds, st.error,
                                   st.record.key.empty() ? BaseRecord(tasks, tasks[i]) : st.record});
        result.children.back().record.label = evaluations[e].labels[j];
        children_of(i);
      }
  };
  for (int i = 0; i < top; ++i) children_of(i);
  result.seconds = std::chrono::duration<double>(Clock::now() - t0).count();

  run.finished = UnixTimeNow();
  run.status = result.status;
  for (int i = 0; i < top; ++i)
    run.tasks.push_back({{"key", tasks[i].key}, {"label", tasks[i].label}, {"status", result.tasks[i].status}});
  // Children too, so that gc keeps what a kept run's tasks evaluated.
  for (const auto& c : result.children)
    run.tasks.push_back(
        {{"key", c.record.key}, {"label", c.record.label}, {"status", c.status}, {"parent", c.parent_key}});
  result.tasks.resize(top);
  try {
    cache.RecordRun(run);
  } catch (const std::exception& e) {
    // `status` shows a run whose process is gone as not running any more.
    if (result.error.empty()) result.error = e.what();
    result.status = "failed";
  }
  return result;
}

}  // namespace mpdem::engine
