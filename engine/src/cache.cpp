#include "cache.h"

#include <fcntl.h>
#include <signal.h>
#include <sys/file.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <set>
#include <thread>

#include "mpdem/engine/error.h"

namespace mpdem::engine {

namespace fs = std::filesystem;

double UnixTimeNow() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

namespace {

constexpr const char* kSchema = R"sql(
CREATE TABLE IF NOT EXISTS tasks(
  key TEXT PRIMARY KEY, stage TEXT NOT NULL, label TEXT NOT NULL, kind TEXT NOT NULL,
  version INTEGER NOT NULL, params TEXT NOT NULL, inputs TEXT NOT NULL, status TEXT NOT NULL,
  artifact TEXT, file_sha256 TEXT, data_sha256 TEXT, summary TEXT, provenance TEXT,
  error TEXT, seconds REAL, recorded_at REAL);
CREATE INDEX IF NOT EXISTS tasks_by_stage ON tasks(stage, recorded_at);
CREATE TABLE IF NOT EXISTS claims(key TEXT PRIMARY KEY, pid INTEGER NOT NULL, host TEXT NOT NULL,
  start REAL NOT NULL);
CREATE TABLE IF NOT EXISTS children(parent TEXT NOT NULL, evaluation INTEGER NOT NULL, child TEXT NOT NULL,
  label TEXT NOT NULL, evaluation_values TEXT, PRIMARY KEY(parent, evaluation, child));
CREATE TABLE IF NOT EXISTS runs(run_id TEXT PRIMARY KEY, manifest TEXT, started REAL,
  finished REAL, status TEXT, tasks TEXT);
)sql";

constexpr const char* kTaskColumns =
    "key, stage, label, kind, version, params, inputs, status, artifact, file_sha256, "
    "data_sha256, summary, provenance, error, seconds, recorded_at, file_size, file_identity";

// Columns added after the first schema: an older index gets them (NULL in its records).
constexpr const char* kAddedTaskColumns[][2] = {{"file_size", "INTEGER"}, {"file_identity", "TEXT"}};

// RAII prepared statement.
class Stmt {
 public:
  Stmt(sqlite3* db, const std::string& sql) : db_(db) {
    if (sqlite3_prepare_v2(db, sql.c_str(), -1, &s_, nullptr) != SQLITE_OK)
      throw std::runtime_error(IndexErrorMessage(db, "cache index"));
  }
  ~Stmt() { sqlite3_finalize(s_); }
  Stmt& Bind(int i, const std::string& v) {
    sqlite3_bind_text(s_, i, v.c_str(), static_cast<int>(v.size()), SQLITE_TRANSIENT);
    return *this;
  }
  Stmt& Bind(int i, double v) {
    sqlite3_bind_double(s_, i, v);
    return *this;
  }
  Stmt& Bind(int i, long long v) {
    sqlite3_bind_int64(s_, i, v);
    return *this;
  }
  bool Step() {
    const int rc = sqlite3_step(s_);
    if (rc == SQLITE_ROW) return true;
    if (rc == SQLITE_DONE) return false;
    throw std::runtime_error(IndexErrorMessage(db_, "cache index"));
  }
  void Reset() {
    sqlite3_reset(s_);
    sqlite3_clear_bindings(s_);
  }
  std::string Text(int i) const {
    const auto* p = sqlite3_column_text(s_, i);
    return p ? reinterpret_cast<const char*>(p) : "";
  }
  double Double(int i) const { return sqlite3_column_double(s_, i); }
  bool Null(int i) const { return sqlite3_column_type(s_, i) == SQLITE_NULL; }
  long long Int(int i) const { return sqlite3_column_int64(s_, i); }

 private:
  sqlite3* db_;
  sqlite3_stmt* s_ = nullptr;
};

Json ParseOr(const std::string& text, Json fallback) {
  if (text.empty()) return fallback;
  return Json::parse(text, nullptr, false);
}

TaskRecord ReadTask(const Stmt& s) {
  TaskRecord r;
  r.key = s.Text(0);
  r.stage = s.Text(1);
  r.label = s.Text(2);
  r.kind = s.Text(3);
  r.version = static_cast<int>(s.Int(4));
  r.params = ParseOr(s.Text(5), Json::object());
  r.inputs = ParseOr(s.Text(6), Json::object());
  r.status = s.Text(7);
  r.artifact = s.Text(8);
  r.file_sha256 = s.Text(9);
  r.data_sha256 = s.Text(10);
  r.summary = ParseOr(s.Text(11), Json::object());
  r.provenance = ParseOr(s.Text(12), Json::object());
  r.error = s.Text(13);
  r.seconds = s.Double(14);
  r.recorded_at = s.Double(15);
  r.file_size = s.Null(16) ? -1 : s.Int(16);
  r.file_identity = s.Text(17);
  return r;
}

}  // namespace

std::string IndexErrorMessage(sqlite3* db, const std::string& what) {
  const char* file = db ? sqlite3_db_filename(db, "main") : nullptr;
  const std::string where = what + (file && *file ? " " + std::string(file) : std::string());
  const int code = db ? sqlite3_errcode(db) & 0xFF : SQLITE_ERROR;
  const std::string sqlite = db ? sqlite3_errmsg(db) : "out of memory";
  if (code == SQLITE_FULL) return where + ": no space left on device (" + sqlite + ")";
  if (code == SQLITE_CORRUPT || code == SQLITE_NOTADB)
    return where + ": damaged (" + sqlite + "); `mpdem verify --repair` rebuilds it from its readable records";
  return where + ": " + sqlite;
}

std::string Cache::HostName() {
  char buf[256] = {};
  gethostname(buf, sizeof buf - 1);
  return buf;
}

bool Cache::ClaimIsStale(const ClaimInfo& claim) {
  if (claim.host != HostName()) return false;  // cannot tell for another host
  return kill(static_cast<pid_t>(claim.pid), 0) != 0 && errno == ESRCH;
}

Cache::Cache(const fs::path& dir, bool create) : dir_(fs::absolute(dir).lexically_normal()) {
  std::error_code ec;
  if (create) {
    fs::create_directories(dir_ / "artifacts", ec);
    if (ec) throw UserError("cache directory " + dir_.string() + ": cannot create: " + ec.message());
    if (access(dir_.c_str(), W_OK) != 0 || access((dir_ / "artifacts").c_str(), W_OK) != 0)
      throw UserError("cache directory " + dir_.string() + ": not writable");
  } else if (!fs::exists(dir_ / "index.sqlite")) {
    throw UserError("no cache at " + dir_.string() + " (use --cache DIR or MPDEM_CACHE, or run a manifest first)");
  }
  const int flags = create ? SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE : SQLITE_OPEN_READWRITE;
  if (sqlite3_open_v2((dir_ / "index.sqlite").c_str(), &db_, flags, nullptr) != SQLITE_OK) {
    const std::string why = db_ ? sqlite3_errmsg(db_) : "out of memory";
    sqlite3_close(db_);
    db_ = nullptr;
    throw UserError("cache index " + (dir_ / "index.sqlite").string() + ": cannot open: " + why);
  }
  sqlite3_busy_timeout(db_, 30000);
  try {
    // Runs that open a new cache at the same moment race to set it up. SQLite answers some of
    // those races with SQLITE_BUSY at once instead of waiting (a statement that read the schema
    // and then needs to write after another connection wrote, which would deadlock): so the
    // schema is created in an IMMEDIATE transaction (the write lock first, with the busy wait),
    // and each set-up step is retried while the index stays busy, for as long as the timeout.
    RetryWhileBusy("PRAGMA journal_mode=WAL");
    // NORMAL is durable in WAL mode except for the last transactions on power loss; artifacts
    // are fsynced before they are recorded, so a lost record only means a recomputation.
    RetryWhileBusy("PRAGMA synchronous=NORMAL");
    RetryWhileBusy(std::string("BEGIN IMMEDIATE;") + kSchema + "COMMIT;");
    std::set<std::string> columns;
    {
      Stmt info(db_, "PRAGMA table_info(tasks)");
      while (info.Step()) columns.insert(info.Text(1));
    }
    for (const auto& [name, type] : kAddedTaskColumns)
      if (!columns.count(name)) {
        std::string why;
        const int rc = TryExec(std::string("ALTER TABLE tasks ADD COLUMN ") + name + " " + type, why);
        // Another run that opened the same old index at the same moment may have added it.
        if (rc != SQLITE_OK && why.find("duplicate column") == std::string::npos)
          throw std::runtime_error("cache index: " + why);
      }
  } catch (const std::exception& e) {
    sqlite3_close(db_);
    db_ = nullptr;
    throw UserError("cache index " + (dir_ / "index.sqlite").string() + ": " + e.what());
  }
}

Cache::~Cache() {
  if (db_) sqlite3_close(db_);
  if (lock_fd_ >= 0) ::close(lock_fd_);
}

namespace {
int OpenLockFile(const fs::path& dir) {
  const fs::path path = dir / "cache.lock";
  const int fd = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC | O_NOFOLLOW, 0644);
  if (fd < 0) throw UserError(path.string() + ": cannot open the cache lock: " + std::strerror(errno));
  return fd;
}
}  // namespace

void Cache::HoldShared() {
  if (lock_fd_ < 0) lock_fd_ = OpenLockFile(dir_);
  while (::flock(lock_fd_, LOCK_SH) != 0)
    if (errno != EINTR) throw std::runtime_error((dir_ / "cache.lock").string() + ": " + std::strerror(errno));
}

void Cache::HoldExclusive(const std::string& command) {
  if (lock_fd_ < 0) lock_fd_ = OpenLockFile(dir_);
  if (::flock(lock_fd_, LOCK_EX | LOCK_NB) == 0) return;
  if (errno == EWOULDBLOCK)
    throw UserError(command + ": the cache " + dir_.string() +
                    " is in use by a run in progress; nothing was changed (try again when it has finished)");
  throw std::runtime_error((dir_ / "cache.lock").string() + ": " + std::strerror(errno));
}

std::string Cache::IntegrityProblems() {
  sqlite3_stmt* s = nullptr;
  if (sqlite3_prepare_v2(db_, "PRAGMA integrity_check(20)", -1, &s, nullptr) != SQLITE_OK)
    return sqlite3_errmsg(db_);
  std::string out;
  int rc;
  while ((rc = sqlite3_step(s)) == SQLITE_ROW) {
    const auto* p = sqlite3_column_text(s, 0);
    const std::string line = p ? reinterpret_cast<const char*>(p) : "";
    if (line != "ok") out += (out.empty() ? "" : "; ") + line;
  }
  if (rc != SQLITE_DONE) out += (out.empty() ? "" : "; ") + std::string(sqlite3_errmsg(db_));
  sqlite3_finalize(s);
  if (out.size() > 300) out = out.substr(0, 297) + "...";
  return out;
}

int Cache::TryExec(const std::string& sql, std::string& why) {
  char* err = nullptr;
  const int rc = sqlite3_exec(db_, sql.c_str(), nullptr, nullptr, &err);
  if (rc != SQLITE_OK) why = err ? err : sqlite3_errstr(rc);
  sqlite3_free(err);
  return rc;
}

void Cache::Exec(const std::string& sql) {
  std::string why;
  if (TryExec(sql, why) != SQLITE_OK) throw std::runtime_error(IndexErrorMessage(db_, "cache index"));
}

void Cache::RetryWhileBusy(const std::string& sql) {
  const auto give_up = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  for (int attempt = 0;; ++attempt) {
    std::string why;
    const int rc = TryExec(sql, why);
    if (rc == SQLITE_OK) return;
    if (!sqlite3_get_autocommit(db_)) Rollback();  // a transaction left open by the failure
    const int primary = rc & 0xFF;
    if ((primary != SQLITE_BUSY && primary != SQLITE_LOCKED) ||
        std::chrono::steady_clock::now() > give_up)
      throw std::runtime_error("cache index: " + why);
    // Back off 1, 2, 4 ... 64 ms (then 64 ms each time): the other run's set-up takes a few ms.
    std::this_thread::sleep_for(std::chrono::milliseconds(1 << std::min(attempt, 6)));
  }
}

void Cache::Begin(bool immediate) { Exec(immediate ? "BEGIN IMMEDIATE" : "BEGIN"); }
void Cache::Commit() { Exec("COMMIT"); }
void Cache::Rollback() { sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr); }

std::vector<TaskRecord> Cache::FindOk(const std::vector<std::string>& keys) {
  std::vector<TaskRecord> out;
  Begin(false);
  try {
    Stmt s(db_, std::string("SELECT ") + kTaskColumns + " FROM tasks WHERE key = ? AND status = 'ok'");
    for (const auto& k : keys) {
      s.Bind(1, k);
      if (s.Step()) out.push_back(ReadTask(s));
      s.Reset();
    }
    Commit();
  } catch (...) {
    Rollback();
    throw;
  }
  return out;
}

std::optional<TaskRecord> Cache::Find(const std::string& key) {
  Stmt s(db_, std::string("SELECT ") + kTaskColumns + " FROM tasks WHERE key = ?");
  s.Bind(1, key);
  if (s.Step()) return ReadTask(s);
  return std::nullopt;
}

std::vector<TaskRecord> Cache::FindPrefix(const std::string& prefix) {
  Stmt s(db_, std::string("SELECT ") + kTaskColumns + " FROM tasks WHERE substr(key, 1, ?) = ?");
  s.Bind(1, static_cast<long long>(prefix.size())).Bind(2, prefix);
  std::vector<TaskRecord> out;
  while (s.Step()) out.push_back(ReadTask(s));
  return out;
}

std::vector<TaskRecord> Cache::FindLabel(const std::string& label) {
  Stmt s(db_, std::string("SELECT ") + kTaskColumns +
                  " FROM tasks WHERE label = ? ORDER BY recorded_at DESC");
  s.Bind(1, label);
  std::vector<TaskRecord> out;
  while (s.Step()) out.push_back(ReadTask(s));
  return out;
}

std::vector<TaskRecord> Cache::All() {
  Stmt s(db_, std::string("SELECT ") + kTaskColumns + " FROM tasks ORDER BY recorded_at");
  std::vector<TaskRecord> out;
  while (s.Step()) out.push_back(ReadTask(s));
  return out;
}

std::vector<TaskWallTime> Cache::WallTimes() {
  Stmt s(db_, "SELECT label, kind, seconds FROM tasks WHERE status = 'ok' AND seconds > 0 ORDER BY recorded_at");
  std::vector<TaskWallTime> out;
  while (s.Step()) out.push_back({s.Text(0), s.Text(1), s.Double(2)});
  return out;
}

std::optional<TaskRecord> Cache::LastOfStage(const std::string& stage, const std::string& key) {
  Stmt s(db_, std::string("SELECT ") + kTaskColumns +
                  " FROM tasks WHERE stage = ? AND key != ? ORDER BY recorded_at DESC LIMIT 1");
  s.Bind(1, stage).Bind(2, key);
  if (s.Step()) return ReadTask(s);
  return std::nullopt;
}

Cache::Claim Cache::TryClaim(const std::string& key, TaskRecord* done) {
  Begin(true);
  try {
    if (done) {  // null: --force, an existing result is not reused
      Stmt s(db_, std::string("SELECT ") + kTaskColumns + " FROM tasks WHERE key = ? AND status = 'ok'");
      s.Bind(1, key);
      if (s.Step()) {
        TaskRecord r = ReadTask(s);
        if (fs::exists(ArtifactFile(r))) {
          *done = std::move(r);
          Commit();
          return Claim::kDone;
        }
      }
    }
    {
      Stmt s(db_, "SELECT key, pid, host, start FROM claims WHERE key = ?");
      s.Bind(1, key);
      if (s.Step()) {
        ClaimInfo c{s.Text(0), s.Text(2), static_cast<long>(s.Int(1)), s.Double(3)};
        const bool mine = c.host == HostName() && c.pid == static_cast<long>(getpid());
        if (!mine && !ClaimIsStale(c)) {
          Commit();
          return Claim::kBusy;
        }
      }
    }
    Stmt ins(db_, "INSERT OR REPLACE INTO claims(key, pid, host, start) VALUES (?, ?, ?, ?)");
    ins.Bind(1, key).Bind(2, static_cast<long long>(getpid())).Bind(3, HostName()).Bind(4, UnixTimeNow());
    ins.Step();
    Commit();
    return Claim::kClaimed;
  } catch (...) {
    Rollback();
    throw;
  }
}

void Cache::Record(const TaskRecord& r) {
  Begin(true);
  try {
    Stmt s(db_, std::string("INSERT OR REPLACE INTO tasks(") + kTaskColumns +
                    ") VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)");
    s.Bind(1, r.key).Bind(2, r.stage).Bind(3, r.label).Bind(4, r.kind);
    s.Bind(5, static_cast<long long>(r.version)).Bind(6, r.params.dump()).Bind(7, r.inputs.dump());
    s.Bind(8, r.status).Bind(9, r.artifact).Bind(10, r.file_sha256).Bind(11, r.data_sha256);
    s.Bind(12, r.summary.dump()).Bind(13, r.provenance.dump()).Bind(14, r.error);
    s.Bind(15, r.seconds).Bind(16, r.recorded_at > 0 ? r.recorded_at : UnixTimeNow());
    s.Bind(17, r.file_size).Bind(18, r.file_identity);
    s.Step();
    Stmt d(db_, "DELETE FROM claims WHERE key = ?");
    d.Bind(1, r.key);
    d.Step();
    Commit();
  } catch (...) {
    Rollback();
    throw;
  }
}

void Cache::ReleaseClaims(const std::vector<std::string>& keys) {
  if (keys.empty()) return;
  Begin(true);
  try {
    Stmt d(db_, "DELETE FROM claims WHERE key = ? AND pid = ? AND host = ?");
    for (const auto& k : keys) {
      d.Bind(1, k).Bind(2, static_cast<long long>(getpid())).Bind(3, HostName());
      d.Step();
      d.Reset();
    }
    Commit();
  } catch (...) {
    Rollback();
    throw;
  }
}

std::vector<ClaimInfo> Cache::Claims() {
  Stmt s(db_, "SELECT key, pid, host, start FROM claims ORDER BY start");
  std::vector<ClaimInfo> out;
  while (s.Step()) out.push_back({s.Text(0), s.Text(2), static_cast<long>(s.Int(1)), s.Double(3)});
  return out;
}

void Cache::RemoveStaleClaims() {
  const auto claims = Claims();
  Begin(true);
  try {
    Stmt d(db_, "DELETE FROM claims WHERE key = ? AND pid = ? AND host = ?");
    for (const auto& c : claims)
      if (ClaimIsStale(c)) {
        d.Bind(1, c.key).Bind(2, static_cast<long long>(c.pid)).Bind(3, c.host);
        d.Step();
        d.Reset();
      }
    Commit();
  } catch (...) {
    Rollback();
    throw;
  }
}

void Cache::Remove(const std::string& key) {
  Begin(true);
  try {
    Stmt d(db_, "DELETE FROM tasks WHERE key = ?");
    d.Bind(1, key);
    d.Step();
    Commit();
  } catch (...) {
    Rollback();
    throw;
  }
}

void Cache::UpdateIdentity(const std::string& key, long long size, const std::string& identity) {
  Begin(true);
  try {
    Stmt u(db_, "UPDATE tasks SET file_size = ?, file_identity = ? WHERE key = ? AND status = 'ok'");
    u.Bind(1, size).Bind(2, identity).Bind(3, key);
    u.Step();
    Commit();
  } catch (...) {
    Rollback();
    throw;
  }
}

void Cache::RecordChildren(const std::string& parent, const std::vector<ChildRecord>& rows, bool replace) {
  Begin(true);
  try {
    if (replace) {
      Stmt d(db_, "DELETE FROM children WHERE parent = ?");
      d.Bind(1, parent);
      d.Step();
    }
    Stmt s(db_, "INSERT OR REPLACE INTO children(parent, evaluation, child, label, evaluation_values) VALUES (?, ?, ?, ?, ?)");
    for (const auto& r : rows) {
      s.Bind(1, parent).Bind(2, static_cast<long long>(r.evaluation)).Bind(3, r.child).Bind(4, r.label);
      s.Bind(5, r.values.dump());
      s.Step();
      s.Reset();
    }
    Commit();
  } catch (...) {
    Rollback();
    throw;
  }
}

namespace {
// The rows whose column `where` is `value` (every row when `where` is empty).
std::vector<ChildRecord> ReadChildren(sqlite3* db, const std::string& where, const std::string& value) {
  Stmt s(db, "SELECT parent, evaluation, child, label, evaluation_values FROM children" +
                 (where.empty() ? std::string() : " WHERE " + where + " = ?") + " ORDER BY parent, evaluation, rowid");
  if (!where.empty()) s.Bind(1, value);
  std::vector<ChildRecord> out;
  while (s.Step()) {
    ChildRecord r;
    r.parent = s.Text(0);
    r.evaluation = static_cast<int>(s.Int(1));
    r.child = s.Text(2);
    r.label = s.Text(3);
    r.values = ParseOr(s.Text(4), Json::object());
    out.push_back(std::move(r));
  }
  return out;
}
}  // namespace

std::vector<ChildRecord> Cache::Children(const std::string& parent) { return ReadChildren(db_, "parent", parent); }
std::vector<ChildRecord> Cache::ParentsOf(const std::string& child) { return ReadChildren(db_, "child", child); }
std::vector<ChildRecord> Cache::AllChildren() { return ReadChildren(db_, "", ""); }

void Cache::RecordRun(const RunRecord& run) {
  Begin(true);
  try {
    Stmt s(db_, "INSERT OR REPLACE INTO runs(run_id, manifest, started, finished, status, tasks) VALUES (?, ?, ?, ?, ?, ?)");
    s.Bind(1, run.run_id).Bind(2, run.manifest).Bind(3, run.started).Bind(4, run.finished);
    s.Bind(5, run.status).Bind(6, run.tasks.dump());
    s.Step();
    Commit();
  } catch (...) {
    Rollback();
    throw;
  }
}

std::vector<RunRecord> Cache::Runs() {
  Stmt s(db_, "SELECT run_id, manifest, started, finished, status, tasks FROM runs ORDER BY started");
  std::vector<RunRecord> out;
  while (s.Step()) {
    RunRecord r;
    r.run_id = s.Text(0);
    r.manifest = s.Text(1);
    r.started = s.Double(2);
    r.finished = s.Double(3);
    r.status = s.Text(4);
    r.tasks = ParseOr(s.Text(5), Json::array());
    out.push_back(std::move(r));
  }
  return out;
}

void Cache::DeleteRun(const std::string& run_id) {
  Begin(true);
  try {
    Stmt d(db_, "DELETE FROM runs WHERE run_id = ?");
    d.Bind(1, run_id);
    d.Step();
    Commit();
  } catch (...) {
    Rollback();
    throw;
  }
}

}  // namespace mpdem::engine
