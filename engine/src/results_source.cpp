#include "results_source.h"

#include "integrity.h"

#include <sched.h>

#include <fstream>
#include <iostream>
#include <sstream>

#include "cache.h"
#include "cli_common.h"
#include "mpdem/engine/error.h"
#include "plan.h"
#include "reproduce.h"
#include "scheduler.h"

namespace mpdem::engine {

namespace fs = std::filesystem;

Results LoadResults(const Registry& registry, const fs::path& path, const ResultsOptions& options) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw UserError(path.string() + ": cannot read");
  std::stringstream ss;
  ss << in.rdbuf();
  const Json doc = ParseJsonText(ss.str(), path.string());
  Results out;
  out.source = path;
  if (doc.is_object() && doc.contains("lock_version")) {
    const LockFile lock = ReadLockFile(path);
    out.from_lock = true;
    out.run_status = lock.doc.value("status", "");
    std::unique_ptr<Cache> cache;
    if (options.need_artifacts) {
      const fs::path dir = ResolveCacheDir(options.cache);
      if (!fs::exists(dir / "index.sqlite"))
        throw UserError("cache " + dir.string() +
                        ": no index.sqlite; give --cache DIR of the run that wrote " +
                        path.string() + " (or `mpdem reproduce` it)");
      cache = std::make_unique<Cache>(dir, false);
    }
    for (const auto& t : lock.doc["tasks"]) {
      TaskResult r;
      r.stage = t["stage"];
      r.label = t["label"];
      r.kind = t["kind"];
      r.key = t["key"];
      r.status = t["status"];
      if (t.contains("summary") && t["summary"].is_object()) r.summary = t["summary"];
      if (cache && (r.status == "computed" || r.status == "cached")) {
        const auto rec = cache->Find(r.key);
        if (rec && rec->status == "ok" && CheckArtifact(*cache, *rec, true).empty())
          r.artifact = cache->ArtifactFile(*rec);
      }
      out.tasks.push_back(std::move(r));
    }
    return out;
  }
  if (!doc.is_object() || !doc.contains("stages"))
    throw UserError(path.string() + ": neither a lock file (lock_version) nor a manifest (stages)");
  const Plan plan = BuildPlan(registry, path, {});
  Cache cache(ResolveCacheDir(options.cache), true);
  LocalExecutorOptions eo;
  eo.slots = std::max(1, options.jobs);
  auto executor = MakeLocalExecutor(eo);
  RunOptions ro;
  ro.registry = &registry;
  cpu_set_t set;
  int cores = 1;
  if (sched_getaffinity(0, sizeof set, &set) == 0) cores = std::max(1, CPU_COUNT(&set));
  ro.threads_per_task = std::max(1, cores / eo.slots);
  const RunResult run = RunPlan(plan, cache, *executor, ro, nullptr);
  out.run_status = run.status;
  int computed = 0;
  for (std::size_t i = 0; i < plan.tasks.size(); ++i) {
    const Task& t = plan.tasks[i];
    const TaskRunStatus& st = run.tasks[i];
    TaskResult r{t.stage, t.label, t.kind, t.key, st.status, Json::object(), {}};
    if (st.status == "computed" || st.status == "cached") {
      r.summary = st.record.summary;
      r.artifact = cache.ArtifactFile(st.record);
    }
    if (st.status == "failed") std::cerr << "mpdem: failed " << t.label << ": " << st.error << "\n";
    computed += st.status == "computed";
    out.tasks.push_back(std::move(r));
  }
  std::cerr << "mpdem: ran " << path.string() << ": " << run.status << ", " << plan.tasks.size()
            << " tasks, " << computed << " computed\n";
  return out;
}

}  // namespace mpdem::engine
