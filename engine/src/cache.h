// The cache index: <cache>/index.sqlite (WAL, busy timeout, BEGIN IMMEDIATE for writes) and
// the artifacts beside it (docs/design.md §7.4). Only the scheduling process writes the
// index; workers only write artifact files.
#pragma once

#include <sqlite3.h>

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "mpdem/engine/artifact.h"

namespace mpdem::engine {

struct TaskRecord {
  std::string key, stage, label, kind;
  int version = 0;
  Json params = Json::object();  // lock form: kFile values as {"path", "sha256"}
  Json inputs = Json::object();  // {role: key | [keys]}
  std::string status;            // "ok" or "failed"
  std::string artifact;          // relative to the cache directory ("" when failed)
  std::string file_sha256, data_sha256;
  // The artifact file as recorded: its size and its identity (inode, modification and change
  // times; see ArtifactIdentity), the cheap check a cached task gets on every run. -1 / "" in
  // records of caches written before they were recorded: those get the full digest check once.
  long long file_size = -1;
  std::string file_identity;
  Json summary = Json::object();
  Json provenance = Json::object();
  std::string error;
  double seconds = 0.0;
  double recorded_at = 0.0;  // Unix time
};

// The wall time of one computed task (for estimates of how long a run will take).
struct TaskWallTime {
  std::string label, kind;
  double seconds = 0.0;
};

struct ClaimInfo {
  std::string key, host;
  long pid = 0;
  double start = 0.0;
};

// A task of a sub-pipeline evaluation, recorded under the task that asked for it.
struct ChildRecord {
  std::string parent;
  int evaluation = 0;
  std::string child, label;
  Json values = Json::object();  // the evaluation's placeholder values
};

struct RunRecord {
  std::string run_id, manifest, status;
  double started = 0.0, finished = 0.0;
  Json tasks = Json::array();  // [{key, label, status}]
};

class Cache {
 public:
  // Opens (creating when create is true) the cache. Throws UserError when the directory
  // cannot be created or written, or (create false) does not exist.
  Cache(const std::filesystem::path& dir, bool create);
  ~Cache();
  Cache(const Cache&) = delete;
  Cache& operator=(const Cache&) = delete;

  const std::filesystem::path& dir() const { return dir_; }
  std::filesystem::path ArtifactFile(const TaskRecord& r) const { return dir_ / r.artifact; }

  // The ok records among keys, read in one transaction.
  std::vector<TaskRecord> FindOk(const std::vector<std::string>& keys);
  std::optional<TaskRecord> Find(const std::string& key);
  std::vector<TaskRecord> FindPrefix(const std::string& prefix);
  std::vector<TaskRecord> FindLabel(const std::string& label);  // newest first
  std::vector<TaskRecord> All();
  // Wall times of every ok record, oldest first (only the columns needed: no JSON parsed).
  std::vector<TaskWallTime> WallTimes();
  // The newest record of a stage other than `key` (for `plan --explain`).
  std::optional<TaskRecord> LastOfStage(const std::string& stage, const std::string& key);

  enum class Claim { kClaimed, kDone, kBusy };
  // BEGIN IMMEDIATE: an ok record -> kDone (filled into *done; done == nullptr never reuses,
  // for --force); a live claim by another
  // process -> kBusy; otherwise (no claim, or a stale one: dead pid on this host) -> kClaimed.
  Claim TryClaim(const std::string& key, TaskRecord* done);
  // Records the result and releases the claim, in one transaction.
  void Record(const TaskRecord& record);
  void ReleaseClaims(const std::vector<std::string>& keys);
  std::vector<ClaimInfo> Claims();
  void RemoveStaleClaims();
  void Remove(const std::string& key);
  // Updates the recorded size and identity of an ok record's artifact (after its digest was
  // found equal to the record, e.g. in a copied cache whose inodes differ).
  void UpdateIdentity(const std::string& key, long long size, const std::string& identity);

  // Runs and gc exclude each other through an advisory lock on <cache>/cache.lock (flock: the
  // kernel releases it when the process dies, so a killed run never leaves it held). A run
  // holds it shared for its whole length (waiting while gc works); gc and `verify --repair`
  // take it exclusively and give up at once, with a UserError, while a run holds it.
  void HoldShared();
  void HoldExclusive(const std::string& command);

  // SQLite's integrity check of the index: "" when it is sound, else what it found (the first
  // lines). Never throws for a damaged index.
  std::string IntegrityProblems();

  // Records children of a parent; `replace` first forgets the parent's earlier ones (a parent
  // computed again records its evaluations anew).
  void RecordChildren(const std::string& parent, const std::vector<ChildRecord>& rows, bool replace);
  // The recorded children of a parent, by evaluation, in the order recorded.
  std::vector<ChildRecord> Children(const std::string& parent);
  // The rows that name `child` (which tasks evaluated it).
  std::vector<ChildRecord> ParentsOf(const std::string& child);
  std::vector<ChildRecord> AllChildren();  // by parent

  void RecordRun(const RunRecord& run);
  std::vector<RunRecord> Runs();
  void DeleteRun(const std::string& run_id);

  static std::string HostName();
  // True when a claim's process is known dead (same host, no such pid).
  static bool ClaimIsStale(const ClaimInfo& claim);

 private:
  // sqlite3_exec: its result code, and SQLite's message in `why` when not SQLITE_OK.
  int TryExec(const std::string& sql, std::string& why);
  void Exec(const std::string& sql);  // TryExec, throwing on failure
  // Exec, retried while SQLite answers SQLITE_BUSY or SQLITE_LOCKED (up to 30 s).
  void RetryWhileBusy(const std::string& sql);
  void Begin(bool immediate);
  void Commit();
  void Rollback();
  std::filesystem::path dir_;
  sqlite3* db_ = nullptr;
  int lock_fd_ = -1;
};

double UnixTimeNow();

// Names the index and says why when an SQLite call failed: "no space left on device" for a
// full disk, "damaged" (with the way to repair it) for a corrupt file, else SQLite's message.
std::string IndexErrorMessage(sqlite3* db, const std::string& what);

}  // namespace mpdem::engine
