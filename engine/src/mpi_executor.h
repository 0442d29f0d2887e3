// The MPI executor (docs/design.md §7.5): `mpirun -np N mpdem run MANIFEST --executor mpi`.
//
// Rank 0 plans, runs the ordinary scheduler (RunPlan) and alone writes index.sqlite; its
// Executor sends each ready task to an idle worker rank as workers free up. Ranks 1..N-1 are
// workers: each runs its task through the engine's LocalExecutor, i.e. in a forked child
// process that calls RunTaskJob and publishes the artifact into the shared cache directory
// exactly as a local run does (temporary name, fsync, rename, digests). A crash therefore
// fails that task only. Same keys and data_sha256 as a local run. A task that evaluates
// sub-pipelines (docs/design.md §7.8) sends its request through its worker to rank 0
// (kSubmit) and waits for the answer (kReply); a worker whose tasks all wait counts as idle
// and gets the next task, so a worker computes one task at a time but may hold several.
//
// Lost workers: a busy worker sends a heartbeat every heartbeat_s; one that stays silent for
// worker_timeout_s (killed, node lost) has its task recorded as failed ("rerun to
// recompute") and is never used again, so no task is computed twice within a run. Open MPI
// aborts the whole job when a rank dies unless mpirun is given --enable-recovery; with it the
// run goes on, ends with the usual summary, and the job ends without MPI_Finalize (see
// MpiSession). Without --enable-recovery mpirun sends SIGTERM to rank 0,
// whose scheduler stops cleanly (claims released, run recorded as interrupted), and a rerun
// resumes from what was published.
//
// Messages are JSON text (MPI_CHAR) with the tags below; receives are non-blocking probes
// with a short sleep so that idle ranks do not spin (Open MPI's blocking receive busy-polls
// and would steal the cores the tasks need).
#pragma once

#include <CLI/CLI.hpp>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "executor.h"
#include "mpdem/engine/stage.h"

namespace mpdem::engine {

struct MpiExecutorOptions {
  int max_workers = 0;             // use at most this many worker ranks (0: all)
  double heartbeat_s = 1.0;        // busy workers report this often; rank 0 pings idle ones
  double worker_timeout_s = 60.0;  // silence after which a worker (or, seen from a worker,
                                   // rank 0) counts as lost
  double task_timeout_s = 0.0;     // per-task limit enforced on the worker (0: none)
  TaskLogSink log;                 // log lines of running tasks, forwarded to rank 0
};

// MPI_Init on construction, MPI_Finalize on destruction. On rank 0 the destructor first tells
// every worker to stop, so that any return from `mpdem run` (also a user error while
// planning) ends the job instead of leaving workers waiting.
//
// After a lost rank the job must NOT call MPI_Finalize: it is collective over every rank of
// MPI_COMM_WORLD (MPI-3.1 §8.7; in Open MPI a PMIx fence), and under `mpirun
// --enable-recovery` the fence waits for the dead rank forever, or not, depending on how
// the runtime's handling of the death interleaves with the fence (observed: 5 of 8 runs hung
// with rank 0 and the surviving worker in ompi_mpi_finalize). So once a peer is marked lost,
// rank 0's destructor tells the remaining workers to stop without finalizing, waits for
// their acknowledgement, and every survivor leaves without MPI_Finalize; a worker that does
// not acknowledge within shutdown_ack_timeout_s gets MPI_Abort (the run's outputs are
// written and flushed by then).
//
// MPI has no timeouts of its own: a rank that ends inside MPI_Init (killed, or a runtime that
// cannot start, e.g. a host name that does not resolve makes Open MPI's start-up slow) leaves
// the others waiting in MPI_Init forever, and MPI_Finalize waits for every rank. Both calls
// therefore run under a deadline (runtime_timeout_s): past it the rank says which call and
// which rank, and why that is likely, and ends with status 1.
class MpiSession {
 public:
  explicit MpiSession(double runtime_timeout_s = kDefaultRuntimeTimeoutS);
  ~MpiSession();
  MpiSession(const MpiSession&) = delete;
  MpiSession& operator=(const MpiSession&) = delete;

  int rank() const { return rank_; }
  int size() const { return size_; }
  bool is_worker() const { return rank_ > 0; }

  // `rank` died or stopped answering: from now on the session ends without MPI_Finalize.
  void MarkPeerLost(int rank);
  bool peer_lost() const { return !lost_ranks_.empty(); }

  static constexpr double kShutdownAckTimeoutS = 10.0;
  static constexpr double kDefaultRuntimeTimeoutS = 30.0;

 private:
  void Finalize();  // MPI_Finalize under the runtime deadline
  double runtime_timeout_s_;
  int rank_ = 0, size_ = 1;
  std::vector<int> lost_ranks_;  // known lost (on a worker also those rank 0 reported)
};

// The worker loop of ranks > 0: runs the jobs rank 0 sends until told to stop. Returns the
// process exit status (0 after a normal shutdown, 1 when rank 0 was lost).
int RunMpiWorker(MpiSession& session, const Registry& registry);

// Rank 0's executor. Throws UserError when the job has no worker rank (run under
// `mpirun -np N` with N >= 2).
std::unique_ptr<Executor> MakeMpiExecutor(MpiSession& session, MpiExecutorOptions options);

// Job <-> JSON for the wire (the worker resolves the kind by name in its own registry and
// refuses a version that differs from rank 0's: binaries of different builds).
Json TaskJobToJson(const TaskJob& job);
TaskJob TaskJobFromJson(const Json& j, const Registry& registry);

// The MPI part of `mpdem run`, as one object the run command holds (the seam the run
// command needs: options, the worker branch before planning, and the executor):
//   MpiRunSupport mpi;  mpi.AddOptions(sub);                  // when the command is built
//   if (auto st = mpi.StartOrServe(registry)) return *st;     // first thing in the action
//   auto executor = mpi.active() ? mpi.MakeExecutor(timeout_s, log) : MakeLocalExecutor(eo);
//   threads default: mpi.active() ? mpi.DefaultThreadsPerTask() : cores / -j
struct MpiRunSupport {
  std::string executor = "local";  // --executor local|mpi
  double worker_timeout_s = 60.0;  // --mpi-worker-timeout
  double runtime_timeout_s = MpiSession::kDefaultRuntimeTimeoutS;  // --mpi-start-timeout
  std::unique_ptr<MpiSession> session;

  void AddOptions(CLI::App* run);
  // With --executor mpi: starts MPI; on a worker rank serves tasks until rank 0 is done and
  // returns the worker's exit status, which the run command returns. nullopt on rank 0 and
  // with the local executor.
  std::optional<int> StartOrServe(const Registry& registry);
  bool active() const { return session != nullptr; }
  std::unique_ptr<Executor> MakeExecutor(double task_timeout_s, TaskLogSink log);
  // Cores of this node divided by the ranks on it (OMPI_COMM_WORLD_LOCAL_SIZE), at least 1,
  // so that ranks x threads fit a node when the user gives no --threads-per-task.
  int DefaultThreadsPerTask() const;
};

// `mpirun -np N mpdem bench engine --executor mpi [--tasks N] [--cpu-tasks M]
// [--cpu-seconds S] [--json]`: per-task scheduling overhead of util.sleep (0 ms) tasks on MPI
// and on the local executor, and the speed-up of a sweep of CPU-bound tasks from 1 to 2
// workers. Every rank must call it (workers serve, rank 0 measures and prints).
int RunMpiEngineBench(const std::vector<std::string>& args, std::ostream& out);

}  // namespace mpdem::engine
