#include "lock_file.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <ctime>
#include <fstream>

#include "mpdem/engine/cli.h"
#include "mpdem/engine/error.h"

namespace mpdem::engine {

namespace fs = std::filesystem;

fs::path DefaultLockPath(const fs::path& manifest) {
  return manifest.parent_path() / (manifest.stem().string() + ".lock.json");
}

namespace {
// A task of the lock: what identifies it, its status, and its digests and summary when it has
// a result.
Json LockEntry(const std::string& stage, const std::string& label, const std::string& kind, int version,
               const std::string& key, const Json& params, const Json& inputs, const std::string& status,
               const TaskRecord& record) {
  const bool have = status == "computed" || status == "cached";
  return {{"stage", stage},
          {"label", label},
          {"kind", kind},
          {"version", version},
          {"key", key},
          {"params", params},
          {"inputs", inputs},
          {"status", status},
          {"file_sha256", have ? Json(record.file_sha256) : Json(nullptr)},
          {"data_sha256", have ? Json(record.data_sha256) : Json(nullptr)},
          {"summary", have ? record.summary : Json(nullptr)}};
}
}  // namespace

Json BuildLock(const Plan& plan, const RunResult& result) {
  Json tasks = Json::array();
  Json headline = Json::object();
  for (std::size_t i = 0; i < plan.tasks.size(); ++i) {
    const Task& t = plan.tasks[i];
    const TaskRunStatus& st = result.tasks[i];
    tasks.push_back(LockEntry(t.stage, t.label, t.kind, t.version, t.key, t.lock_params, t.InputKeys(plan.tasks),
                              st.status, st.record));
    const Json& summary = tasks.back()["summary"];
    if (summary.is_object()) {
      Json h = Json::object();
      if (summary.contains("parameters")) h["parameters"] = summary["parameters"];
      if (summary.contains("metrics")) h["metrics"] = summary["metrics"];
      if (!h.empty()) headline[t.label] = h;
    }
  }
  Json children = Json::array();
  for (const ChildTaskStatus& c : result.children) {
    const TaskRecord& r = c.record;
    Json entry = LockEntry(r.stage, r.label, r.kind, r.version, r.key, r.params, r.inputs, c.status, r);
    entry["parent"] = c.parent_key;
    entry["parent_label"] = c.parent_label;
    entry["evaluation"] = c.evaluation;
    entry["values"] = c.values;
    children.push_back(entry);
  }
  const std::time_t now = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&now, &tm);
  char created[32];
  std::strftime(created, sizeof created, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return {{"lock_version", 1},
          {"manifest", plan.manifest_path.string()},
          {"manifest_sha256", plan.manifest_sha256},
          {"pipeline", plan.pipeline},
          {"code_version", CodeVersion()},
          {"run_id", result.run_id},
          {"status", result.status},
          {"created", created},
          {"options", {{"set", plan.options.sets}, {"stage", plan.options.stages}}},
          {"tasks", tasks},
          {"children", children},
          {"headline", headline},
          {"tolerance", {{"relative", kDefaultLockRelativeTolerance}}}};
}

namespace {
// "" when path is absent or a regular file, else what it is.
std::string ExistingKind(const fs::path& path) {
  struct stat st {};
  if (::lstat(path.c_str(), &st) != 0) return "";
  if (S_ISREG(st.st_mode)) return "";
  if (S_ISLNK(st.st_mode)) return "a symbolic link";
  if (S_ISDIR(st.st_mode)) return "a directory";
  if (S_ISCHR(st.st_mode) || S_ISBLK(st.st_mode)) return "a device";
  if (S_ISFIFO(st.st_mode)) return "a FIFO";
  return "not a regular file";
}
}  // namespace

void CheckOutputPath(const fs::path& path, const std::vector<fs::path>& inputs, const std::string& what) {
  const std::string name = what + " " + path.string();
  if (path.empty()) throw UserError(what + ": an empty path");
  if (const std::string kind = ExistingKind(path); !kind.empty())
    throw UserError(name + ": is " + kind + "; the tool writes only regular files of its own");
  std::error_code ec;
  for (const auto& in : inputs)
    if (fs::equivalent(path, in, ec) && !ec)
      throw UserError(name + ": is the manifest " + in.string() + "; it would be overwritten");
  fs::path dir = path.parent_path();
  if (dir.empty()) dir = ".";
  if (!fs::is_directory(dir, ec)) throw UserError(name + ": directory " + dir.string() + " does not exist");
  if (::access(dir.c_str(), W_OK | X_OK) != 0)
    throw UserError(name + ": directory " + dir.string() + " is not writable (" + std::strerror(errno) + ")");
}

void WriteJsonFile(const fs::path& path, const Json& value) {
  if (const std::string kind = ExistingKind(path); !kind.empty())
    throw UserError(path.string() + ": is " + kind + "; not written");
  std::string tmpl = path.string() + ".XXXXXX";
  const int fd = ::mkstemp(tmpl.data());  // O_CREAT | O_EXCL: never an existing file or link
  if (fd < 0) throw UserError(path.string() + ": cannot write: " + std::strerror(errno));
  const fs::path tmp = tmpl;
  const std::string text = value.dump(2) + "\n";
  std::size_t done = 0;
  int err = 0;
  while (done < text.size()) {
    const ssize_t n = ::write(fd, text.data() + done, text.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) {
      err = errno;
      break;
    }
    done += static_cast<std::size_t>(n);
  }
  if (err == 0 && ::fsync(fd) != 0) err = errno;
  const mode_t mask = ::umask(0);  // mkstemp makes 0600; the file gets what a new file would
  ::umask(mask);
  if (::fchmod(fd, 0666 & ~mask) != 0 && err == 0) err = errno;
  if (::close(fd) != 0 && err == 0) err = errno;
  std::error_code ec;
  if (err != 0) {
    fs::remove(tmp, ec);
    throw UserError(path.string() + ": write failed: " + std::strerror(err));
  }
  fs::rename(tmp, path, ec);
  if (ec) {
    fs::remove(tmp, ec);
    throw UserError(path.string() + ": cannot rename into place: " + ec.message());
  }
}

}  // namespace mpdem::engine
