// `mpdem verify [--repair]` and `mpdem gc [--dry-run]`.
#include <signal.h>

#include <iostream>
#include <memory>
#include <set>

#include "artifact_store.h"
#include "cache.h"
#include "canonical_json.h"
#include "cli_common.h"
#include "mpdem/engine/error.h"

namespace mpdem::engine {

namespace fs = std::filesystem;

namespace {

// Recomputes both digests of every recorded artifact. Exit 1 listing mismatches; with
// --repair the bad entries (record and file) are removed so that the next run recomputes
// them, and the exit status is 0 once they are gone.
int DoVerify(const std::string& cache_dir, bool repair, bool json) {
  Cache cache(ResolveCacheDir(cache_dir), false);
  Json bad = Json::array();
  int checked = 0;
  for (const auto& r : cache.All()) {
    if (r.status != "ok") continue;
    ++checked;
    const fs::path file = cache.ArtifactFile(r);
    std::string problem;
    if (!fs::exists(file)) {
      problem = "artifact file missing";
    } else {
      try {
        const std::string file_sha = FileSha256Hex(file);
        if (file_sha != r.file_sha256) problem = "file_sha256 mismatch (recorded " + ShortKey(r.file_sha256) + ", found " + ShortKey(file_sha) + ")";
        Json summary;
        const ArtifactWriter data = LoadArtifact(file, &summary);
        const std::string data_sha = DataSha256(data, summary);
        if (data_sha != r.data_sha256)
          problem += std::string(problem.empty() ? "" : "; ") + "data_sha256 mismatch (recorded " +
                     ShortKey(r.data_sha256) + ", found " + ShortKey(data_sha) + ")";
      } catch (const std::exception& e) {
        problem += std::string(problem.empty() ? "" : "; ") + "unreadable: " + e.what();
      }
    }
    if (problem.empty()) continue;
    bad.push_back({{"key", r.key}, {"label", r.label}, {"artifact", file.string()}, {"problem", problem}});
    if (repair) {
      std::error_code ec;
      fs::remove(file, ec);
      cache.Remove(r.key);
    }
  }
  if (json) {
    std::cout << Json{{"checked", checked}, {"mismatches", bad}, {"repaired", repair && !bad.empty()}}.dump(2) << "\n";
  } else {
    for (const auto& b : bad)
      std::cout << (repair ? "removed " : "BAD ") << ShortKey(b["key"]) << " " << b["label"].get<std::string>() << ": "
                << b["problem"].get<std::string>() << "\n";
    std::cout << "verify: " << checked << " artifacts checked, " << bad.size() << " bad"
              << (repair && !bad.empty() ? " (removed: the next run recomputes them)" : "") << "\n";
  }
  return bad.empty() || repair ? 0 : 1;
}

// Removes temporaries of dead writers, artifact files no ok record owns, stale claims, and
// (with --keep-runs N) the runs of a manifest beyond its N newest, then every result no
// remaining run references.
int DoGc(const std::string& cache_dir, bool dry_run, int keep_runs) {
  Cache cache(ResolveCacheDir(cache_dir), false);
  std::uintmax_t freed = 0;
  int files = 0, records = 0;
  auto remove_file = [&](const fs::path& p, const std::string& why) {
    std::error_code ec;
    const auto size = fs::file_size(p, ec);
    std::cout << (dry_run ? "would remove " : "removed ") << p.string() << " (" << why << ")\n";
    if (!dry_run) fs::remove(p, ec);
    freed += ec ? 0 : size;
    ++files;
  };
  if (keep_runs > 0) {
    std::map<std::string, std::vector<RunRecord>> by_manifest;
    for (auto& r : cache.Runs()) by_manifest[r.manifest].push_back(r);
    for (auto& [m, runs] : by_manifest)
      for (std::size_t i = 0; i + keep_runs < runs.size(); ++i) {  // oldest first
        std::cout << (dry_run ? "would forget run " : "forgot run ") << runs[i].run_id << " of " << m << "\n";
        if (!dry_run) cache.DeleteRun(runs[i].run_id);
      }
  }
  std::set<std::string> referenced;
  for (const auto& run : cache.Runs())
    for (const auto& t : run.tasks) referenced.insert(t.value("key", ""));
  std::set<std::string> claimed;
  for (const auto& c : cache.Claims())
    if (!Cache::ClaimIsStale(c)) claimed.insert(c.key);
  std::set<std::string> owned;
  for (const auto& r : cache.All()) {
    if (r.status == "ok" && !referenced.count(r.key) && !claimed.count(r.key)) {
      std::cout << (dry_run ? "would drop " : "dropped ") << r.label << " " << ShortKey(r.key) << " (no run references it)\n";
      if (!dry_run) cache.Remove(r.key);
      ++records;
      continue;
    }
    if (r.status == "ok") owned.insert(cache.ArtifactFile(r).lexically_normal().string());
  }
  std::error_code ec;
  for (const auto& e : fs::recursive_directory_iterator(cache.dir() / "artifacts", ec)) {
    if (!e.is_regular_file()) continue;
    const std::string name = e.path().filename().string();
    if (name.ends_with(kTemporarySuffix)) {
      // <key>.h5.<pid>.tmp: only a dead writer's temporary is garbage.
      const auto dot = name.rfind('.', name.size() - 5);
      const long pid = std::strtol(name.substr(dot + 1).c_str(), nullptr, 10);
      if (pid > 0 && kill(static_cast<pid_t>(pid), 0) == 0) continue;
      remove_file(e.path(), "unfinished temporary");
    } else if (!owned.count(e.path().lexically_normal().string())) {
      const std::string key = name.substr(0, name.find('.'));
      if (claimed.count(key)) continue;  // being published right now
      remove_file(e.path(), "not a recorded result");
    }
  }
  if (!dry_run) cache.RemoveStaleClaims();
  std::cout << "gc: " << (dry_run ? "would remove " : "removed ") << files << " files (" << freed / 1024 << " KiB), "
            << records << " records\n";
  return 0;
}

}  // namespace

void AddMaintainCommands(CLI::App& app, CommandTable& table) {
  {
    auto cache = std::make_shared<std::string>();
    auto repair = std::make_shared<bool>(false), json = std::make_shared<bool>(false);
    auto* sub = app.add_subcommand("verify", "recompute the digests of every recorded artifact");
    sub->add_flag("--repair", *repair, "remove bad entries so that the next run recomputes them");
    sub->add_flag("--json", *json, "print JSON");
    AddCacheOption(sub, *cache);
    table.Add(sub, [=] { return DoVerify(*cache, *repair, *json); });
  }
  {
    auto cache = std::make_shared<std::string>();
    auto dry = std::make_shared<bool>(false);
    auto keep = std::make_shared<int>(0);
    auto* sub = app.add_subcommand("gc", "remove temporaries, unrecorded files and results no recorded run references");
    sub->add_flag("--dry-run", *dry, "only list what would be removed");
    sub->add_option("--keep-runs", *keep, "first forget all but the N newest runs of each manifest (default: keep all)");
    AddCacheOption(sub, *cache);
    table.Add(sub, [=] { return DoGc(*cache, *dry, *keep); });
  }
}

}  // namespace mpdem::engine
