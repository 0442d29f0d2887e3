#include "lock_file.h"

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

Json BuildLock(const Plan& plan, const RunResult& result) {
  Json tasks = Json::array();
  Json headline = Json::object();
  for (std::size_t i = 0; i < plan.tasks.size(); ++i) {
    const Task& t = plan.tasks[i];
    const TaskRunStatus& st = result.tasks[i];
    const bool have = st.status == "computed" || st.status == "cached";
    Json summary = have ? st.record.summary : Json(nullptr);
    tasks.push_back({{"stage", t.stage},
                     {"label", t.label},
                     {"kind", t.kind},
                     {"version", t.version},
                     {"key", t.key},
                     {"params", t.lock_params},
                     {"inputs", t.InputKeys(plan.tasks)},
                     {"status", st.status},
                     {"file_sha256", have ? Json(st.record.file_sha256) : Json(nullptr)},
                     {"data_sha256", have ? Json(st.record.data_sha256) : Json(nullptr)},
                     {"summary", summary}});
    if (summary.is_object()) {
      Json h = Json::object();
      if (summary.contains("parameters")) h["parameters"] = summary["parameters"];
      if (summary.contains("metrics")) h["metrics"] = summary["metrics"];
      if (!h.empty()) headline[t.label] = h;
    }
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
          {"headline", headline},
          {"tolerance", {{"relative", kDefaultLockRelativeTolerance}}}};
}

void WriteJsonFile(const fs::path& path, const Json& value) {
  const fs::path tmp = path.string() + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) throw UserError(path.string() + ": cannot write: " + std::strerror(errno));
    out << value.dump(2) << "\n";
    if (!out) throw UserError(path.string() + ": write failed");
  }
  std::error_code ec;
  fs::rename(tmp, path, ec);
  if (ec) throw UserError(path.string() + ": cannot rename into place: " + ec.message());
}

}  // namespace mpdem::engine
