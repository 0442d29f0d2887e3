#include "mpi_executor.h"

#include <mpi.h>
#include <netdb.h>
#include <sched.h>
#include <signal.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <mutex>
#include <iostream>
#include <map>
#include <utility>
#include <optional>
#include <thread>

#include "mpdem/engine/error.h"

namespace mpdem::engine {

namespace {

using Clock = std::chrono::steady_clock;

// Message tags. Rank 0 -> worker: kJob, kCancel, kPing, kHello, kDetach, kShutdown, kReply
// (the answer to a task's sub-pipeline request). Worker -> rank 0: kResult, kHeartbeat, kLog,
// kBye (acknowledges a shutdown without MPI_Finalize), kSubmit (a task's sub-pipeline
// request). Job messages carry the job's sequence number ("seq").
enum Tag : int {
  kJob = 1,
  kCancel = 2,
  kPing = 3,
  kHello = 4,
  kDetach = 5,
  kShutdown = 6,
  kReply = 7,
  kResult = 11,
  kHeartbeat = 12,
  kLog = 13,
  kBye = 14,
  kSubmit = 15,
};

double SecondsSince(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

// This process's rank for messages, also before MPI_Init has returned (from the launcher's
// environment).
std::string RankForMessages() {
  for (const char* name : {"OMPI_COMM_WORLD_RANK", "PMIX_RANK", "PMI_RANK"})
    if (const char* v = std::getenv(name)) return v;
  return "?";
}

// Why MPI_Init may not return: the host name check Open MPI's start-up depends on.
std::string StartupHint() {
  char host[256] = {};
  gethostname(host, sizeof host - 1);
  addrinfo* found = nullptr;
  const int rc = getaddrinfo(host, nullptr, nullptr, &found);
  if (found) freeaddrinfo(found);
  if (rc != 0)
    return std::string("the host name '") + host + "' does not resolve (" + gai_strerror(rc) +
           "): add it to /etc/hosts; or another rank ended during start-up";
  return "another rank ended during start-up, or the MPI runtime (PMIx) cannot reach its peers";
}

// Deadlines for blocking calls into MPI, kept by one thread per process: Guard(what, t, call)
// runs call(); if it has not returned after t seconds the process prints what hung, on which
// rank and the hint, and ends with status 1 (_exit: MPI's state is not to be touched).
class MpiWatchdog {
 public:
  static MpiWatchdog& Instance() {
    static MpiWatchdog* w = new MpiWatchdog;  // never destroyed: its thread runs to the end
    return *w;
  }
  template <class Call>
  void Guard(const std::string& what, double timeout_s, const std::function<std::string()>& hint,
             Call&& call) {
    {
      std::lock_guard<std::mutex> lock(mu_);
      what_ = what;
      hint_ = hint;
      timeout_s_ = timeout_s;
      deadline_ = Clock::now() + std::chrono::duration_cast<Clock::duration>(
                                     std::chrono::duration<double>(timeout_s));
      armed_ = true;
    }
    cv_.notify_one();
    call();
    {
      std::lock_guard<std::mutex> lock(mu_);
      armed_ = false;
    }
  }

 private:
  MpiWatchdog() {
    std::thread([this] { Watch(); }).detach();
  }
  void Watch() {
    std::unique_lock<std::mutex> lock(mu_);
    while (true) {
      if (!armed_) {
        cv_.wait(lock);
        continue;
      }
      if (cv_.wait_until(lock, deadline_) == std::cv_status::timeout && armed_ &&
          Clock::now() >= deadline_) {
        const std::string why = hint_ ? hint_() : "";
        std::fprintf(stderr, "mpdem: MPI rank %s: %s did not return within %g s%s%s; exiting\n",
                     RankForMessages().c_str(), what_.c_str(), timeout_s_, why.empty() ? "" : ": ",
                     why.c_str());
        std::fflush(nullptr);
        _exit(1);
      }
    }
  }
  std::mutex mu_;
  std::condition_variable cv_;
  bool armed_ = false;
  std::string what_;
  std::function<std::string()> hint_;
  double timeout_s_ = 0.0;
  Clock::time_point deadline_;
};

// Polling back-off: 20 us after activity, doubling to 2 ms when idle. Keeps the latency of a
// task hand-over well below a millisecond without spinning on a shared core.
class Backoff {
 public:
  void Reset() { us_ = 20; }
  void Sleep() {
    std::this_thread::sleep_for(std::chrono::microseconds(us_));
    us_ = std::min(us_ * 2, 2000);
  }

 private:
  int us_ = 20;
};

struct Message {
  int source = -1;
  int tag = 0;
  std::string text;
};

// A non-blocking receive of one message from `source` (MPI_ANY_SOURCE allowed).
std::optional<Message> TryReceive(int source) {
  int flag = 0;
  MPI_Status status;
  MPI_Iprobe(source, MPI_ANY_TAG, MPI_COMM_WORLD, &flag, &status);
  if (!flag) return std::nullopt;
  int count = 0;
  MPI_Get_count(&status, MPI_CHAR, &count);
  Message m;
  m.source = status.MPI_SOURCE;
  m.tag = status.MPI_TAG;
  m.text.resize(static_cast<std::size_t>(count));
  MPI_Recv(m.text.data(), count, MPI_CHAR, status.MPI_SOURCE, status.MPI_TAG, MPI_COMM_WORLD,
           MPI_STATUS_IGNORE);
  return m;
}

// Blocking send, used by workers (rank 0 is alive while it has work for them) and for the
// small control messages whose eager delivery never blocks.
void Send(int dest, int tag, const std::string& text) {
  MPI_Send(text.data(), static_cast<int>(text.size()), MPI_CHAR, dest, tag, MPI_COMM_WORLD);
}

// Rank 0's sends are non-blocking and never waited for: a message to a dead worker must not
// hang the scheduler. The buffer lives in the returned holder until the request completes.
struct PendingSend {
  std::string buffer;
  MPI_Request request = MPI_REQUEST_NULL;
};

void SendAsync(std::vector<std::unique_ptr<PendingSend>>& pending, int dest, int tag,
               std::string text) {
  auto p = std::make_unique<PendingSend>();
  p->buffer = std::move(text);
  MPI_Isend(p->buffer.data(), static_cast<int>(p->buffer.size()), MPI_CHAR, dest, tag,
            MPI_COMM_WORLD, &p->request);
  pending.push_back(std::move(p));
}

void ReapSends(std::vector<std::unique_ptr<PendingSend>>& pending) {
  for (auto it = pending.begin(); it != pending.end();) {
    int done = 0;
    MPI_Test(&(*it)->request, &done, MPI_STATUS_IGNORE);
    it = done ? pending.erase(it) : it + 1;
  }
}

// For sends that may never complete (to a lost rank): the request is freed and its buffer
// deliberately leaked, since MPI may still read it after MPI_Request_free.
void AbandonSends(std::vector<std::unique_ptr<PendingSend>>& pending) {
  ReapSends(pending);
  for (auto& p : pending) {
    MPI_Request_free(&p->request);
    (void)p.release();
  }
  pending.clear();
}

}  // namespace

// ------------------------------------------------------------------------------ wire format

Json TaskJobToJson(const TaskJob& job) {
  Json inputs = Json::object();
  for (const auto& [role, list] : job.inputs) {
    Json arr = Json::array();
    for (const auto& a : list) arr.push_back(InputArtifactToJson(a));
    inputs[role] = arr;
  }
  return {{"index", job.index},
          {"kind", job.kind->name()},
          {"version", job.kind->version()},
          {"key", job.key},
          {"stage", job.stage},
          {"label", job.label},
          {"params", job.params},
          {"lock_params", job.lock_params},
          {"input_keys", job.input_keys},
          {"inputs", inputs},
          {"threads", job.threads},
          {"cache_dir", job.cache_dir.string()}};
}

TaskJob TaskJobFromJson(const Json& j, const Registry& registry) {
  TaskJob job;
  job.index = j.at("index").get<int>();
  const std::string kind = j.at("kind").get<std::string>();
  job.kind = registry.Find(kind);
  if (!job.kind)
    throw TaskError("MPI worker: stage kind '" + kind +
                    "' is not registered in this executable (ranks run different builds?)");
  if (job.kind->version() != j.at("version").get<int>())
    throw TaskError("MPI worker: stage kind '" + kind + "' has version " +
                    std::to_string(job.kind->version()) + " here but " +
                    std::to_string(j.at("version").get<int>()) +
                    " on rank 0 (ranks run different builds?)");
  job.key = j.at("key").get<std::string>();
  job.stage = j.at("stage").get<std::string>();
  job.label = j.at("label").get<std::string>();
  job.params = j.at("params");
  job.lock_params = j.at("lock_params");
  job.input_keys = j.at("input_keys");
  for (const auto& [role, arr] : j.at("inputs").items())
    for (const auto& a : arr) job.inputs[role].push_back(InputArtifactFromJson(a));
  job.threads = j.at("threads").get<int>();
  job.cache_dir = j.at("cache_dir").get<std::string>();
  return job;
}

// ------------------------------------------------------------------------------ session

MpiSession::MpiSession(double runtime_timeout_s) : runtime_timeout_s_(runtime_timeout_s) {
  int initialized = 0;
  MPI_Initialized(&initialized);
  MPDEM_ASSERT(!initialized, "MpiSession created twice");
  MpiWatchdog::Instance().Guard("MPI_Init (the MPI runtime's start-up)", runtime_timeout_s_,
                                StartupHint, [] { MPI_Init(nullptr, nullptr); });
  // Errors are returned, not fatal: a send to a lost worker must not abort rank 0.
  MPI_Comm_set_errhandler(MPI_COMM_WORLD, MPI_ERRORS_RETURN);
  MPI_Comm_rank(MPI_COMM_WORLD, &rank_);
  MPI_Comm_size(MPI_COMM_WORLD, &size_);
}

void MpiSession::Finalize() {
  MpiWatchdog::Instance().Guard(
      "MPI_Finalize (collective: it waits for every rank)", runtime_timeout_s_,
      [] { return std::string("another rank did not reach the end of the run"); },
      [] { MPI_Finalize(); });
}

void MpiSession::MarkPeerLost(int rank) {
  if (std::find(lost_ranks_.begin(), lost_ranks_.end(), rank) == lost_ranks_.end())
    lost_ranks_.push_back(rank);
}

MpiSession::~MpiSession() {
  if (!peer_lost()) {
    if (rank_ == 0) {
      // Eager, tiny messages; requests are freed, not waited for.
      for (int r = 1; r < size_; ++r) {
        MPI_Request req;
        MPI_Isend(nullptr, 0, MPI_CHAR, r, kShutdown, MPI_COMM_WORLD, &req);
        MPI_Request_free(&req);
      }
    }
    Finalize();
    return;
  }
  // A peer is lost: no MPI_Finalize (see the header). Whatever the process printed must be
  // out before it leaves, in case the job gets aborted below.
  std::cout.flush();
  std::cerr.flush();
  std::fflush(nullptr);
  if (rank_ != 0) return;
  std::vector<int> waiting;
  const std::string text = Json{{"finalize", false}, {"lost_ranks", lost_ranks_}}.dump();
  std::vector<std::unique_ptr<PendingSend>> sends;
  for (int r = 1; r < size_; ++r)
    if (std::find(lost_ranks_.begin(), lost_ranks_.end(), r) == lost_ranks_.end()) {
      SendAsync(sends, r, kShutdown, text);
      waiting.push_back(r);
    }
  // Each survivor acknowledges before it leaves, so none is left waiting for a message.
  const auto start = Clock::now();
  Backoff backoff;
  while (!waiting.empty() && SecondsSince(start) < kShutdownAckTimeoutS) {
    if (auto m = TryReceive(MPI_ANY_SOURCE)) {
      if (m->tag == kBye) std::erase(waiting, m->source);
      backoff.Reset();
    } else {
      backoff.Sleep();
    }
  }
  AbandonSends(sends);
  std::string lost;
  for (int r : lost_ranks_) lost += (lost.empty() ? "" : ", ") + std::to_string(r);
  if (waiting.empty()) {
    std::fprintf(stderr,
                 "mpdem: MPI rank(s) %s lost: the job ends without MPI_Finalize (collective over "
                 "all ranks, it would wait for the lost ones)\n",
                 lost.c_str());
    return;
  }
  std::fprintf(stderr,
               "mpdem: MPI rank(s) %s lost and %zu worker(s) did not confirm the shutdown "
               "within %g s: aborting the job (results are written)\n",
               lost.c_str(), waiting.size(), kShutdownAckTimeoutS);
  std::fflush(stderr);
  MPI_Abort(MPI_COMM_WORLD, 1);
}

// ------------------------------------------------------------------------------ worker

int RunMpiWorker(MpiSession& session, const Registry& registry) {
  MPDEM_ASSERT(session.is_worker(), "RunMpiWorker called on rank 0");
  // Open MPI installs handlers for fatal signals that print a backtrace and notify the
  // runtime. The forked task children inherit them, so a crashing task would report to
  // PMIx as if this rank failed: restore the defaults (the child then just dies, and its
  // signal is the task's error).
  for (int sig : {SIGSEGV, SIGBUS, SIGFPE, SIGILL, SIGABRT}) signal(sig, SIG_DFL);
  // The jobs on this worker (scheduler index -> seq): one computing, and any number that wait
  // for their sub-pipeline evaluations (rank 0 sends a job only while every other one waits).
  std::map<int, long> seq_of;
  // Settings arrive with kHello; until then rank 0 is planning and silence is normal.
  double heartbeat_s = 1.0, root_timeout_s = 0.0, task_timeout_s = 0.0;
  auto last_from_root = Clock::now();
  auto last_heartbeat = Clock::now();
  std::unique_ptr<Executor> local;
  // A blocking send returns once rank 0 has taken the message (at once for small ones); one
  // that does not within the worker timeout means rank 0 is gone.
  auto send_to_root = [&](int tag, const std::string& text) {
    MpiWatchdog::Instance().Guard(
        "a send to rank 0", std::max(root_timeout_s, 60.0),
        [] { return std::string("rank 0 does not receive (lost?)"); }, [&] { Send(0, tag, text); });
  };
  auto seq = [&](int index) {
    auto it = seq_of.find(index);
    return it == seq_of.end() ? -1L : it->second;
  };
  auto make_local = [&] {
    LocalExecutorOptions opts;
    opts.slots = 1 << 20;  // rank 0 decides how many run (see above)
    opts.task_timeout_s = task_timeout_s;
    opts.log = [&](const TaskJob& job, const std::string& level, const std::string& message) {
      send_to_root(kLog, Json{{"seq", seq(job.index)}, {"level", level}, {"message", message}}.dump());
    };
    local = MakeLocalExecutor(opts);
  };
  make_local();
  auto send_result = [&](long job_seq, const TaskOutcome& o) {
    send_to_root(kResult, Json{{"seq", job_seq}, {"outcome", TaskOutcomeToJson(o)}}.dump());
  };
  Backoff backoff;
  while (true) {
    bool activity = false;
    while (auto m = TryReceive(0)) {
      activity = true;
      last_from_root = Clock::now();
      switch (m->tag) {
        case kHello: {
          const Json j = Json::parse(m->text);
          heartbeat_s = j.at("heartbeat_s").get<double>();
          root_timeout_s = j.at("worker_timeout_s").get<double>();
          const double t = j.at("task_timeout_s").get<double>();
          if (t != task_timeout_s) {
            task_timeout_s = t;
            make_local();
          }
          break;
        }
        case kDetach:
          root_timeout_s = 0.0;
          break;
        case kPing:
          break;
        case kCancel:
          local->CancelAll();
          seq_of.clear();
          break;
        case kShutdown: {
          local->CancelAll();
          // Empty: a normal end. Otherwise rank 0 lost a peer and the job ends without
          // MPI_Finalize: acknowledge, so that rank 0 knows this rank is leaving.
          const Json j = Json::parse(m->text.empty() ? "{}" : m->text);
          if (!j.value("finalize", true)) {
            for (int r : j.at("lost_ranks")) session.MarkPeerLost(r);
            send_to_root(kBye, "");
          }
          return 0;
        }
        case kJob: {
          const Json j = Json::parse(m->text);
          const long job_seq = j.at("seq").get<long>();
          try {
            TaskJob job = TaskJobFromJson(j.at("job"), registry);
            seq_of[job.index] = job_seq;
            local->Start(std::move(job));
          } catch (const std::exception& e) {
            TaskOutcome o;
            o.index = j.at("job").value("index", -1);
            o.error = e.what();
            seq_of.erase(o.index);
            send_result(job_seq, o);
          }
          last_heartbeat = Clock::now();
          break;
        }
        case kReply: {
          const Json j = Json::parse(m->text);
          const long job_seq = j.at("seq").get<long>();
          for (const auto& [index, s] : seq_of)
            if (s == job_seq) local->Reply(index, j.at("reply"));
          break;
        }
        default:
          break;
      }
    }
    if (!seq_of.empty()) {
      // Rank 0 pings only idle workers: the silence that means a lost rank 0 is counted from
      // when this worker became idle, not from the job (a task, or one that waits for its
      // evaluations, may run far longer than the timeout).
      last_from_root = Clock::now();
      // Returns as soon as a child finishes or asks for evaluations, so the hand-over adds no
      // latency.
      for (const auto& o : local->Wait(0.02)) {
        send_result(seq(o.index), o);
        seq_of.erase(o.index);
      }
      for (const auto& rq : local->TakeRequests())
        send_to_root(kSubmit, Json{{"seq", seq(rq.index)}, {"request", rq.request}}.dump());
      if (!seq_of.empty() && SecondsSince(last_heartbeat) >= heartbeat_s) {
        send_to_root(kHeartbeat, "");
        last_heartbeat = Clock::now();
      }
      backoff.Reset();
      continue;
    }
    if (root_timeout_s > 0 && SecondsSince(last_from_root) > root_timeout_s) {
      std::fprintf(stderr, "mpdem: MPI worker rank %d: no message from rank 0 for %g s; stopping\n",
                   session.rank(), root_timeout_s);
      session.MarkPeerLost(0);
      return 1;
    }
    if (activity)
      backoff.Reset();
    else
      backoff.Sleep();
  }
}

// ------------------------------------------------------------------------------ rank 0

namespace {

class MpiExecutor final : public Executor {
 public:
  MpiExecutor(MpiSession& session, MpiExecutorOptions options)
      : session_(session), options_(std::move(options)) {
    const int available = session.size() - 1;
    if (available < 1)
      throw UserError(
          "--executor mpi: no worker ranks; start the run with `mpirun -np N mpdem run ...` and N "
          ">= 2 "
          "(rank 0 schedules, ranks 1..N-1 compute)");
    const int n = options_.max_workers > 0 ? std::min(options_.max_workers, available) : available;
    const std::string hello = Json{
        {"heartbeat_s", options_.heartbeat_s},
        {"worker_timeout_s", options_.worker_timeout_s},
        {"task_timeout_s",
         options_.task_timeout_s}}.dump();
    for (int r = 1; r <= n; ++r) {
      Worker w;
      w.rank = r;
      w.last_heard = w.last_sent = Clock::now();
      workers_.push_back(std::move(w));
      SendAsync(sends_, r, kHello, hello);
    }
  }

  ~MpiExecutor() override {
    CancelAll();
    // Rank 0 may now be busy without the executor (writing the lock): workers must not take
    // that silence for a lost rank 0.
    for (const auto& w : workers_)
      if (w.alive) SendAsync(sends_, w.rank, kDetach, "");
    AbandonSends(sends_);
  }

  int slots() const override {
    // At least one, so that the scheduler keeps starting tasks after every worker is lost:
    // Start() then fails them at once instead of the run stalling.
    return std::max(1, Alive());
  }

  int running() const override {
    // The scheduler calls running() in every loop iteration, also while it sleeps on tasks
    // claimed by another process: the one regular hook for telling idle workers that rank 0
    // is alive.
    const_cast<MpiExecutor*>(this)->PingIdle();
    int n = 0;
    for (const auto& w : workers_) n += static_cast<int>(w.jobs.size());
    return n + static_cast<int>(immediate_.size());
  }

  // A worker whose jobs all wait for sub-pipeline evaluations computes nothing: it takes the
  // next job (one of those evaluations, typically).
  int active() const override {
    int n = 0;
    for (const auto& w : workers_) n += w.Computing();
    return n + static_cast<int>(immediate_.size());
  }

  void Start(TaskJob job) override {
    Worker* w = nullptr;
    for (auto& c : workers_)  // an idle worker first, else one whose jobs all wait
      if (c.alive && !c.Computing() && (!w || c.jobs.size() < w->jobs.size())) w = &c;
    if (!w) {
      TaskOutcome o;
      o.index = job.index;
      o.error = "no MPI worker left (all " + std::to_string(workers_.size()) +
                " were lost during the run); rerun to compute this task";
      immediate_.push_back(std::move(o));
      return;
    }
    Job j;
    j.seq = ++seq_;
    j.job = std::move(job);
    j.sent = Clock::now();
    if (w->jobs.empty()) w->last_heard = j.sent;
    w->last_sent = j.sent;
    SendAsync(sends_, w->rank, kJob, Json{{"seq", j.seq}, {"job", TaskJobToJson(j.job)}}.dump());
    w->jobs.push_back(std::move(j));
  }

  std::vector<SubpipelineRequest> TakeRequests() override { return std::exchange(requests_, {}); }

  void Reply(int index, const Json& reply) override {
    for (auto& w : workers_)
      for (auto& j : w.jobs)
        if (j.job.index == index && j.waiting) {
          j.waiting = false;
          if (w.alive) SendAsync(sends_, w.rank, kReply, Json{{"seq", j.seq}, {"reply", reply}}.dump());
        }
  }

  std::vector<TaskOutcome> Wait(double timeout_s) override {
    std::vector<TaskOutcome> done;
    const auto until = Clock::now() + std::chrono::duration_cast<Clock::duration>(
                                          std::chrono::duration<double>(timeout_s));
    Backoff backoff;
    while (true) {
      for (auto& o : immediate_) done.push_back(std::move(o));
      immediate_.clear();
      bool activity = false;
      while (auto m = TryReceive(MPI_ANY_SOURCE)) {
        activity = true;
        Handle(*m, done);
      }
      ReapSends(sends_);
      CheckLost(done);
      PingIdle();
      if (!done.empty() || !requests_.empty() || Clock::now() >= until || running() == 0) break;
      if (activity)
        backoff.Reset();
      else
        backoff.Sleep();
    }
    return done;
  }

  void CancelAll() override {
    for (auto& w : workers_)
      if (!w.jobs.empty()) {
        if (w.alive) SendAsync(sends_, w.rank, kCancel, "");
        w.jobs.clear();  // a late result carries an old seq and is dropped
      }
    immediate_.clear();
    requests_.clear();
  }

 private:
  struct Job {
    long seq = -1;
    TaskJob job;
    bool waiting = false;  // for its sub-pipeline evaluations
    Clock::time_point sent;
  };
  struct Worker {
    int rank = 0;
    bool alive = true;
    std::vector<Job> jobs;
    Clock::time_point last_heard, last_sent;
    bool Computing() const {
      for (const auto& j : jobs)
        if (!j.waiting) return true;
      return false;
    }
  };

  int Alive() const {
    int n = 0;
    for (const auto& w : workers_) n += w.alive;
    return n;
  }

  Worker* ByRank(int rank) {
    for (auto& w : workers_)
      if (w.rank == rank) return &w;
    return nullptr;
  }

  void Handle(const Message& m, std::vector<TaskOutcome>& done) {
    Worker* w = ByRank(m.source);
    if (!w || !w->alive) return;  // beyond max_workers, or declared lost: ignore
    w->last_heard = Clock::now();
    if (m.tag == kHeartbeat) return;
    const Json j = Json::parse(m.text, nullptr, false);
    if (j.is_discarded()) return;
    const long seq = j.value("seq", -1L);
    auto job = std::find_if(w->jobs.begin(), w->jobs.end(), [seq](const Job& x) { return x.seq == seq; });
    if (job == w->jobs.end()) return;  // stale
    if (m.tag == kLog) {
      if (options_.log)
        options_.log(job->job, j.at("level").get<std::string>(), j.at("message").get<std::string>());
      return;
    }
    if (m.tag == kSubmit) {
      job->waiting = true;
      requests_.push_back({job->job.index, j.at("request")});
      return;
    }
    if (m.tag != kResult) return;
    TaskOutcome o;
    try {
      o = TaskOutcomeFromJson(j.at("outcome"), job->job.index);
    } catch (const std::exception& e) {
      o.index = job->job.index;
      o.error =
          "malformed result from MPI worker rank " + std::to_string(w->rank) + ": " + e.what();
    }
    w->jobs.erase(job);
    done.push_back(std::move(o));
  }

  void CheckLost(std::vector<TaskOutcome>& done) {
    for (auto& w : workers_) {
      if (!w.alive || w.jobs.empty() || SecondsSince(w.last_heard) <= options_.worker_timeout_s) continue;
      w.alive = false;
      session_.MarkPeerLost(w.rank);
      char buf[64];
      std::snprintf(buf, sizeof buf, "%g", options_.worker_timeout_s);
      for (const Job& j : w.jobs) {
        TaskOutcome o;
        o.index = j.job.index;
        o.error = "MPI worker rank " + std::to_string(w.rank) + " lost (no heartbeat for " + buf +
                  " s); rerun to compute this task";
        o.seconds = SecondsSince(j.sent);
        std::fprintf(stderr, "mpdem: %s: %s\n", j.job.label.c_str(), o.error.c_str());
        done.push_back(std::move(o));
      }
      w.jobs.clear();
    }
  }

  void PingIdle() {
    for (auto& w : workers_)
      if (w.alive && w.jobs.empty() && SecondsSince(w.last_sent) >= options_.heartbeat_s) {
        SendAsync(sends_, w.rank, kPing, "");
        w.last_sent = Clock::now();
      }
  }

  MpiSession& session_;
  MpiExecutorOptions options_;
  std::vector<Worker> workers_;
  std::vector<std::unique_ptr<PendingSend>> sends_;
  std::vector<TaskOutcome> immediate_;
  std::vector<SubpipelineRequest> requests_;
  long seq_ = 0;
};

}  // namespace

std::unique_ptr<Executor> MakeMpiExecutor(MpiSession& session, MpiExecutorOptions options) {
  MPDEM_ASSERT(!session.is_worker(), "MakeMpiExecutor called on a worker rank");
  MPDEM_ASSERT(options.heartbeat_s > 0 && options.worker_timeout_s > options.heartbeat_s,
               "worker timeout must exceed the heartbeat interval");
  return std::make_unique<MpiExecutor>(session, std::move(options));
}

// ------------------------------------------------------------------------------ run seam

void MpiRunSupport::AddOptions(CLI::App* run) {
  run->add_option("--executor", executor,
                  "where tasks run: local (forked processes on this machine, default) or mpi "
                  "(start with mpirun -np N: rank 0 schedules, ranks 1..N-1 compute)")
      ->check(CLI::IsMember({"local", "mpi"}));
  run->add_option("--mpi-start-timeout", runtime_timeout_s,
                  "seconds MPI_Init and MPI_Finalize may take before the rank gives up with an "
                  "error (default 30; they wait forever when a rank ended during start-up)")
      ->check(CLI::Range(1.0, 1e7));
  run->add_option(
         "--mpi-worker-timeout", worker_timeout_s,
         "seconds without a heartbeat after which an MPI worker counts as lost and its task fails "
         "(default 60)")
      ->check(CLI::Range(2.0, 1e7));
}

std::optional<int> MpiRunSupport::StartOrServe(const Registry& registry) {
  if (executor != "mpi") return std::nullopt;
  session = std::make_unique<MpiSession>(runtime_timeout_s);
  if (session->is_worker()) {
    const int status = RunMpiWorker(*session, registry);
    session.reset();  // MPI_Finalize before the process returns
    return status;
  }
  return std::nullopt;
}

std::unique_ptr<Executor> MpiRunSupport::MakeExecutor(double task_timeout_s, TaskLogSink log) {
  MPDEM_ASSERT(session != nullptr, "MakeExecutor without StartOrServe");
  MpiExecutorOptions o;
  o.worker_timeout_s = worker_timeout_s;
  o.heartbeat_s = std::min(1.0, worker_timeout_s / 4);
  o.task_timeout_s = task_timeout_s;
  o.log = std::move(log);
  return MakeMpiExecutor(*session, std::move(o));
}

int MpiRunSupport::DefaultThreadsPerTask() const {
  cpu_set_t set;
  int cores = 1;
  if (sched_getaffinity(0, sizeof set, &set) == 0) cores = std::max(1, CPU_COUNT(&set));
  int local = 1;
  if (const char* env = std::getenv("OMPI_COMM_WORLD_LOCAL_SIZE"))
    local = std::max(1, std::atoi(env));
  return std::max(1, cores / local);
}

}  // namespace mpdem::engine
