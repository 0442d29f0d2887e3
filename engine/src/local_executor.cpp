// LocalExecutor: one forked child process per task. A task that segfaults, aborts, exits or
// exceeds --task-timeout fails alone; the child dies with the scheduler (PR_SET_PDEATHSIG),
// so a killed run leaves no orphans computing. The child reports newline-delimited JSON on a
// pipe ({"log": ...} lines, then one {"result": ...}); its stdout is sent to stderr so that
// `run --json` keeps stdout clean. A task that evaluates sub-pipelines writes {"submit": ...}
// and blocks reading {"reply": ...} from a second pipe; while it waits it does not count as
// active (its slot goes to the evaluations) and its --task-timeout clock stands still.
#include <fcntl.h>
#include <poll.h>
#include <pthread.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstring>
#include <utility>

#include "executor.h"
#include "mpdem/engine/error.h"

namespace mpdem::engine {

namespace {

using Clock = std::chrono::steady_clock;

void WriteAll(int fd, const std::string& s) {
  std::size_t done = 0;
  while (done < s.size()) {
    const ssize_t n = ::write(fd, s.data() + done, s.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      return;
    }
    done += static_cast<std::size_t>(n);
  }
}

bool ReadLine(int fd, std::string& line) {
  line.clear();
  char c;
  while (true) {
    const ssize_t n = ::read(fd, &c, 1);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return false;
    if (c == '\n') return true;
    line.push_back(c);
  }
}

// The task process's side of sub-pipeline evaluations: a request up the result pipe, the
// scheduler's answer down the reply pipe.
class PipeSubpipelines final : public SubpipelineRunner {
 public:
  PipeSubpipelines(int out_fd, int in_fd) : out_(out_fd), in_(in_fd) {}
  std::vector<EvaluationResult> Evaluate(const Json& fragment, const std::vector<Json>& values) override {
    if (values.empty()) return {};
    WriteAll(out_, Json{{"submit", {{"fragment", fragment}, {"values", values}}}}.dump() + "\n");
    std::string line;
    if (!ReadLine(in_, line)) throw TaskError("the run stopped before the sub-pipeline evaluations were done");
    const Json reply = Json::parse(line).at("reply");
    MPDEM_ASSERT(reply.is_array() && reply.size() == values.size(), "sub-pipeline reply of the wrong size");
    std::vector<EvaluationResult> out;
    for (const auto& r : reply) out.push_back(EvaluationResultFromJson(r));
    return out;
  }

 private:
  int out_, in_;
};

struct Child {
  TaskJob job;
  pid_t pid = -1;
  int result_fd = -1, stderr_fd = -1;
  int reply_fd = -1;  // to the task: answers to its sub-pipeline requests
  bool blocked = false;  // waiting for an answer
  Clock::time_point blocked_since;
  Clock::duration paused{};  // time spent waiting for answers
  std::string result_buf, stderr_buf, stderr_tail;
  Clock::time_point start;
  bool timed_out = false;
  std::optional<TaskOutcome> outcome;
};

class LocalExecutor final : public Executor {
 public:
  explicit LocalExecutor(LocalExecutorOptions options) : options_(std::move(options)) {
    MPDEM_ASSERT(options_.slots >= 1, "executor needs at least one slot");
  }
  ~LocalExecutor() override { CancelAll(); }

  int slots() const override { return options_.slots; }
  int running() const override { return static_cast<int>(children_.size()); }
  int active() const override {
    int n = 0;
    for (const auto& c : children_) n += !c.blocked;
    return n;
  }

  std::vector<SubpipelineRequest> TakeRequests() override { return std::exchange(requests_, {}); }

  void Reply(int index, const Json& reply) override {
    for (auto& c : children_)
      if (c.job.index == index && c.blocked && c.reply_fd >= 0) {
        // A task that died meanwhile has closed its end: the write fails with EPIPE, and the
        // SIGPIPE it raises is taken here instead of ending the scheduler.
        sigset_t pipe_set, old;
        sigemptyset(&pipe_set);
        sigaddset(&pipe_set, SIGPIPE);
        pthread_sigmask(SIG_BLOCK, &pipe_set, &old);
        WriteAll(c.reply_fd, Json{{"reply", reply}}.dump() + "\n");
        const timespec no_wait{0, 0};
        sigtimedwait(&pipe_set, nullptr, &no_wait);
        pthread_sigmask(SIG_SETMASK, &old, nullptr);
        c.blocked = false;
        c.paused += Clock::now() - c.blocked_since;  // the wait does not count against --task-timeout
      }
  }

  void Start(TaskJob job) override {
    int result_pipe[2], err_pipe[2], reply_pipe[2];
    MPDEM_ASSERT(pipe2(result_pipe, O_CLOEXEC) == 0 && pipe2(err_pipe, O_CLOEXEC) == 0 &&
                     pipe2(reply_pipe, O_CLOEXEC) == 0,
                 std::string("pipe failed: ") + std::strerror(errno));
    std::fflush(nullptr);
    const pid_t parent = getpid();
    const pid_t pid = fork();
    MPDEM_ASSERT(pid >= 0, std::string("fork failed: ") + std::strerror(errno));
    if (pid == 0) RunChild(job, parent, result_pipe, err_pipe, reply_pipe);  // never returns
    ::close(result_pipe[1]);
    ::close(err_pipe[1]);
    ::close(reply_pipe[0]);
    Child c;
    c.job = std::move(job);
    c.pid = pid;
    c.result_fd = result_pipe[0];
    c.stderr_fd = err_pipe[0];
    c.reply_fd = reply_pipe[1];
    fcntl(c.result_fd, F_SETFL, fcntl(c.result_fd, F_GETFL) | O_NONBLOCK);
    fcntl(c.stderr_fd, F_SETFL, fcntl(c.stderr_fd, F_GETFL) | O_NONBLOCK);
    c.start = Clock::now();
    children_.push_back(std::move(c));
  }

  std::vector<TaskOutcome> Wait(double timeout_s) override {
    std::vector<TaskOutcome> done;
    const auto until = Clock::now() + std::chrono::duration_cast<Clock::duration>(
                                          std::chrono::duration<double>(timeout_s));
    while (done.empty() && requests_.empty() && !children_.empty()) {
      auto now = Clock::now();
      auto wake = until;
      if (options_.task_timeout_s > 0)
        for (const auto& c : children_)
          if (!c.timed_out && !c.blocked) wake = std::min(wake, c.start + c.paused + Deadline());
      std::vector<pollfd> fds;
      for (const auto& c : children_) {
        if (c.result_fd >= 0) fds.push_back({c.result_fd, POLLIN, 0});
        if (c.stderr_fd >= 0) fds.push_back({c.stderr_fd, POLLIN, 0});
      }
      const int ms = static_cast<int>(std::max<long long>(
          0, std::chrono::duration_cast<std::chrono::milliseconds>(wake - now).count() + 1));
      if (!fds.empty()) {
        const int rc = ::poll(fds.data(), fds.size(), ms);
        if (rc < 0 && errno != EINTR) MPDEM_ASSERT(false, std::string("poll: ") + std::strerror(errno));
      }
      for (auto& c : children_) {
        Drain(c.result_fd, c.result_buf, c);
        Drain(c.stderr_fd, c.stderr_buf, c);
        ForwardLines(c);
        if (options_.task_timeout_s > 0 && !c.timed_out && !c.blocked &&
            Clock::now() - c.start - c.paused >= Deadline()) {
          c.timed_out = true;
          ::kill(-c.pid, SIGKILL);
          ::kill(c.pid, SIGKILL);
        }
      }
      for (auto it = children_.begin(); it != children_.end();) {
        if (it->result_fd < 0 && it->stderr_fd < 0) {
          done.push_back(Reap(*it));
          it = children_.erase(it);
        } else {
          ++it;
        }
      }
      if (Clock::now() >= until) break;
    }
    return done;
  }

  void CancelAll() override {
    for (auto& c : children_) {
      ::kill(-c.pid, SIGKILL);
      ::kill(c.pid, SIGKILL);
      int status;
      ::waitpid(c.pid, &status, 0);
      if (c.result_fd >= 0) ::close(c.result_fd);
      if (c.stderr_fd >= 0) ::close(c.stderr_fd);
      if (c.reply_fd >= 0) ::close(c.reply_fd);
    }
    children_.clear();
    requests_.clear();
  }

 private:
  Clock::duration Deadline() const {
    return std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(options_.task_timeout_s));
  }

  [[noreturn]] void RunChild(const TaskJob& job, pid_t parent, int result_pipe[2], int err_pipe[2],
                             int reply_pipe[2]) {
    // Die with the scheduler; own process group so a timeout kills whatever the task forked.
    prctl(PR_SET_PDEATHSIG, SIGKILL);
    if (getppid() != parent) _exit(127);
    setpgid(0, 0);
    for (int sig : {SIGINT, SIGTERM, SIGPIPE, SIGHUP}) signal(sig, SIG_DFL);
    ::close(result_pipe[0]);
    ::close(err_pipe[0]);
    ::close(reply_pipe[1]);
    dup2(err_pipe[1], STDERR_FILENO);
    dup2(err_pipe[1], STDOUT_FILENO);
    const int fd = result_pipe[1];
    PipeSubpipelines subpipelines(fd, reply_pipe[0]);
    TaskOutcome o = RunTaskJob(
        job,
        [fd](const TaskJob&, const std::string& level, const std::string& message) {
          WriteAll(fd, Json{{"log", level}, {"message", message}}.dump() + "\n");
        },
        &subpipelines);
    std::fflush(nullptr);
    WriteAll(fd, Json{{"result", TaskOutcomeToJson(o)}}.dump() + "\n");
    // _exit: the parent's SQLite connection and HDF5 state must not be touched by atexit
    // handlers or destructors in the child.
    _exit(o.ok ? 0 : 3);
  }

  // Reads what is available (the parent's ends are non-blocking); closes the fd at EOF.
  static void Drain(int& fd, std::string& buf, Child&) {
    if (fd < 0) return;
    char tmp[65536];
    while (true) {
      const ssize_t n = ::read(fd, tmp, sizeof tmp);
      if (n > 0) {
        buf.append(tmp, static_cast<std::size_t>(n));
      } else if (n == 0) {
        ::close(fd);
        fd = -1;
        return;
      } else if (errno != EINTR) {
        return;  // EAGAIN: nothing more for now
      }
    }
  }

  void ForwardLines(Child& c) {
    for (std::size_t nl; (nl = c.result_buf.find('\n')) != std::string::npos;) {
      const std::string line = c.result_buf.substr(0, nl);
      c.result_buf.erase(0, nl + 1);
      Json j = Json::parse(line, nullptr, false);
      if (j.is_discarded()) continue;
      if (j.contains("submit")) {
        c.blocked = true;
        c.blocked_since = Clock::now();
        requests_.push_back({c.job.index, j["submit"]});
      } else if (j.contains("log")) {
        if (options_.log) options_.log(c.job, j["log"].get<std::string>(), j["message"].get<std::string>());
      } else if (j.contains("result")) {
        try {
          c.outcome = TaskOutcomeFromJson(j["result"], c.job.index);
        } catch (const std::exception& e) {
          TaskOutcome o;
          o.index = c.job.index;
          o.error = std::string("malformed worker result: ") + e.what();
          c.outcome = o;
        }
      }
    }
    for (std::size_t nl; (nl = c.stderr_buf.find('\n')) != std::string::npos;) {
      const std::string line = c.stderr_buf.substr(0, nl);
      c.stderr_buf.erase(0, nl + 1);
      if (!line.empty()) c.stderr_tail = line;
      if (options_.log) options_.log(c.job, "output", line);
    }
  }

  TaskOutcome Reap(Child& c) {
    if (c.reply_fd >= 0) ::close(c.reply_fd);
    c.reply_fd = -1;
    int status = 0;
    while (::waitpid(c.pid, &status, 0) < 0 && errno == EINTR) {
    }
    if (!c.stderr_buf.empty()) c.stderr_tail = c.stderr_buf;
    const double seconds = std::chrono::duration<double>(Clock::now() - c.start).count();
    TaskOutcome o;
    if (c.outcome && !c.timed_out && WIFEXITED(status)) {
      o = *c.outcome;
    } else {
      o.index = c.job.index;
      o.ok = false;
      if (c.timed_out) {
        char buf[64];
        std::snprintf(buf, sizeof buf, "%g", options_.task_timeout_s);
        o.error = std::string("timed out after ") + buf + " s (--task-timeout)";
      } else if (WIFSIGNALED(status)) {
        o.error = "crashed: signal " + std::to_string(WTERMSIG(status)) + " (" + strsignal(WTERMSIG(status)) + ")";
      } else {
        o.error = "worker exited with status " + std::to_string(WEXITSTATUS(status)) + " without a result";
      }
      if (!c.stderr_tail.empty() && !c.timed_out) o.error += "; last output: " + c.stderr_tail;
    }
    o.seconds = seconds;
    return o;
  }

  LocalExecutorOptions options_;
  std::vector<Child> children_;
  std::vector<SubpipelineRequest> requests_;
};

}  // namespace

std::unique_ptr<Executor> MakeLocalExecutor(LocalExecutorOptions options) {
  return std::make_unique<LocalExecutor>(std::move(options));
}

}  // namespace mpdem::engine
