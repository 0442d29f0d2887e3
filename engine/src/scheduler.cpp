#include "scheduler.h"

#include <signal.h>
#include <unistd.h>

#include <chrono>
#include <ctime>
#include <queue>
#include <random>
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

TaskRecord BaseRecord(const Plan& plan, const Task& t) {
  TaskRecord r;
  r.key = t.key;
  r.stage = t.stage;
  r.label = t.label;
  r.kind = t.kind;
  r.version = t.version;
  r.params = t.lock_params;
  r.inputs = t.InputKeys(plan.tasks);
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

RunResult RunPlan(const Plan& plan, Cache& cache, Executor& executor, const RunOptions& options,
                  RunObserver* observer) {
  using Clock = std::chrono::steady_clock;
  const auto t0 = Clock::now();
  SignalGuard signals;
  const int n = static_cast<int>(plan.tasks.size());
  RunResult result;
  result.run_id = NewRunId();
  result.tasks.resize(n);
  std::vector<State> state(n, State::kPending);
  std::vector<std::vector<int>> dependents(n);
  for (int i = 0; i < n; ++i)
    for (int d : plan.tasks[i].deps) dependents[d].push_back(i);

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
    if (observer) observer->OnTaskFinished(i, plan.tasks[i], result.tasks[i]);
  };
  // Dependents of a failed task are skipped, transitively.
  std::function<void(int)> skip_dependents = [&](int failed) {
    for (int d : dependents[failed]) {
      if (state[d] != State::kPending) continue;
      TaskRunStatus st;
      st.status = "skipped";
      st.error = "input " + plan.tasks[failed].label + " " +
                 (state[failed] == State::kFailed ? "failed" : "was skipped");
      finish(d, State::kSkipped, st);
      skip_dependents(d);
    }
  };

  // Reuse: one read of the index for every key.
  if (!options.force) {
    std::vector<std::string> keys;
    for (const auto& t : plan.tasks) keys.push_back(t.key);
    std::map<std::string, TaskRecord> ok;
    for (auto& r : cache.FindOk(keys)) ok.emplace(r.key, std::move(r));
    for (int i = 0; i < n; ++i) {
      auto it = ok.find(plan.tasks[i].key);
      if (it == ok.end() || !usable(plan.tasks[i], it->second)) continue;
      TaskRunStatus st;
      st.status = "cached";
      st.record = it->second;
      finish(i, State::kDone, st);
    }
  }

  std::vector<int> remaining(n, 0);
  std::priority_queue<int, std::vector<int>, std::greater<>> ready;  // plan order
  for (int i = 0; i < n; ++i) {
    if (state[i] != State::kPending) continue;
    for (int d : plan.tasks[i].deps)
      if (state[d] != State::kDone) ++remaining[i];
    if (remaining[i] == 0) ready.push(i);
  }
  auto completed_ok = [&](int i) {
    for (int d : dependents[i])
      if (state[d] == State::kPending && --remaining[d] == 0) ready.push(d);
  };

  std::vector<std::pair<int, Clock::time_point>> waiting;  // claimed elsewhere, next check
  std::vector<std::string> claimed;
  auto make_job = [&](int i) {
    const Task& t = plan.tasks[i];
    TaskJob job;
    job.index = i;
    job.kind = t.stage_kind;
    job.key = t.key;
    job.stage = t.stage;
    job.label = t.label;
    job.params = t.params;
    job.lock_params = t.lock_params;
    job.input_keys = t.InputKeys(plan.tasks);
    job.threads = options.threads_per_task;
    job.cache_dir = cache.dir();
    for (const auto& [role, indices] : t.inputs)
      for (int u : indices) {
        const Task& up = plan.tasks[u];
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
    auto claim = cache.TryClaim(plan.tasks[i].key, options.force ? nullptr : &done);
    if (claim == Cache::Claim::kDone && !usable(plan.tasks[i], done))
      claim = cache.TryClaim(plan.tasks[i].key, &done);  // the record is gone now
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
    claimed.push_back(plan.tasks[i].key);
    state[i] = State::kRunning;
    executor.Start(make_job(i));
    if (observer) observer->OnTaskStarted(i, plan.tasks[i]);
  };

  // An input found bad by the task that was to read it: set aside and recomputed (once per
  // run), the task waits for it again.
  std::vector<int> recomputed(n, 0);
  auto redo_input = [&](int i, const std::string& bad_key) {
    int u = -1;
    for (int d : plan.tasks[i].deps)
      if (plan.tasks[d].key == bad_key) u = d;
    if (u < 0 || state[u] == State::kFailed || state[u] == State::kSkipped) return false;
    if (state[u] != State::kDone) return true;  // already being recomputed
    if (recomputed[u]++ > 0) return false;
    const fs::path moved = SetAside(cache, result.tasks[u].record);
    warn("the artifact of " + plan.tasks[u].label + " " + bad_key.substr(0, 12) +
         " changed after it was recorded" + (moved.empty() ? "" : ": set aside as " + moved.string()) +
         "; it is computed again before " + plan.tasks[i].label);
    state[u] = State::kPending;
    result.tasks[u] = TaskRunStatus{};
    --finished;
    remaining[u] = 0;
    for (int d : plan.tasks[u].deps)
      if (state[d] != State::kDone) ++remaining[u];
    for (int d : dependents[u])
      if (state[d] == State::kPending) ++remaining[d];
    if (remaining[u] == 0) ready.push(u);
    return true;
  };

  bool interrupted = false;
  while (finished < n) {
    if (g_interrupted) {
      interrupted = true;
      break;
    }
    if (!fatal.empty()) break;
    // Re-check tasks other processes are computing.
    const auto now = Clock::now();
    for (auto it = waiting.begin(); it != waiting.end();) {
      if (it->second <= now && executor.running() < executor.slots()) {
        const int i = it->first;
        it = waiting.erase(it);
        state[i] = State::kPending;
        guarded([&] { try_start(i); });
      } else {
        ++it;
      }
    }
    while (!ready.empty() && executor.running() < executor.slots()) {
      const int i = ready.top();
      ready.pop();
      if (state[i] == State::kPending && remaining[i] == 0) guarded([&] { try_start(i); });
      if (!fatal.empty()) break;
    }
    if (observer) {
      std::vector<std::string> labels;
      for (int i = 0; i < n; ++i)
        if (state[i] == State::kRunning) labels.push_back(plan.tasks[i].label);
      observer->OnTick(finished, n, labels, executor.slots(),
                       std::chrono::duration<double>(Clock::now() - t0).count());
    }
    if (finished == n) break;
    if (executor.running() == 0) {
      if (waiting.empty() && ready.empty()) {
        MPDEM_ASSERT(false, "scheduler stalled: tasks left but none ready, running or waiting");
      }
      if (ready.empty()) std::this_thread::sleep_for(std::chrono::duration<double>(options.claim_poll_s / 2));
      continue;
    }
    for (auto& o : executor.Wait(waiting.empty() ? 0.5 : options.claim_poll_s)) {
      const int i = o.index;
      const Task& t = plan.tasks[i];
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
          remaining[i] = 0;
          for (int d : t.deps)
            if (state[d] != State::kDone) ++remaining[i];
          if (remaining[i] == 0) ready.push(i);
          continue;
        }
        // An input still not its record after it was recomputed: the task fails below.
      }
      TaskRecord rec = BaseRecord(plan, t);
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

  bool any_failed = false;
  if (interrupted || !fatal.empty()) {
    executor.CancelAll();
    for (int i = 0; i < n; ++i)
      if (state[i] == State::kRunning) RemoveLeftovers(cache.dir(), plan.tasks[i].key);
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
  for (const auto& st : result.tasks) any_failed |= st.status == "failed" || st.status == "skipped";
  result.error = fatal;
  result.status = interrupted ? "interrupted" : any_failed || !fatal.empty() ? "failed" : "ok";
  result.seconds = std::chrono::duration<double>(Clock::now() - t0).count();

  run.finished = UnixTimeNow();
  run.status = result.status;
  for (int i = 0; i < n; ++i)
    run.tasks.push_back({{"key", plan.tasks[i].key}, {"label", plan.tasks[i].label},
                         {"status", result.tasks[i].status}});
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
