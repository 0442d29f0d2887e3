// `mpdem verify [--repair]` and `mpdem gc [--dry-run]`.
#include <signal.h>

#include <iostream>
#include <memory>
#include <set>

#include "artifact_store.h"
#include "cache.h"
#include "canonical_json.h"
#include "cli_common.h"
#include "integrity.h"
#include "mpdem/engine/error.h"

namespace mpdem::engine {

namespace fs = std::filesystem;

namespace {

// Files under <cache>/artifacts that no ok record owns (temporaries of live writers and files
// of keys a live run has claimed are left alone: they are being published).
struct StrayFile {
  fs::path path;
  std::string why;
};
std::vector<StrayFile> StrayArtifactFiles(Cache& cache, const std::vector<TaskRecord>& records,
                                          const std::set<std::string>& claimed) {
  std::set<std::string> owned;
  for (const auto& r : records)
    if (r.status == "ok") owned.insert(cache.ArtifactFile(r).lexically_normal().string());
  std::vector<StrayFile> out;
  std::error_code ec;
  // The iterator does not descend into symbolic links to directories; entries are judged by
  // their own type (symlink_status), never by what a link points to.
  for (const auto& e : fs::recursive_directory_iterator(cache.dir() / "artifacts", ec)) {
    const auto type = e.symlink_status(ec).type();
    if (type == fs::file_type::directory) continue;
    const std::string name = e.path().filename().string();
    const std::string key = name.substr(0, name.find('.'));
    if (type == fs::file_type::regular && name.ends_with(kTemporarySuffix)) {
      // <key>.h5.<pid>.tmp: only a dead writer's temporary is garbage.
      const auto dot = name.rfind('.', name.size() - 5);
      const long pid = dot == std::string::npos ? 0 : std::strtol(name.substr(dot + 1).c_str(), nullptr, 10);
      if (pid > 0 && kill(static_cast<pid_t>(pid), 0) == 0) continue;
      out.push_back({e.path(), "unfinished temporary"});
    } else if (type != fs::file_type::regular) {
      out.push_back({e.path(), "not a regular file"});
    } else if (!owned.count(e.path().lexically_normal().string()) && !claimed.count(key)) {
      out.push_back({e.path(), "not a recorded result"});
    }
  }
  return out;
}

std::set<std::string> LiveClaims(Cache& cache) {
  std::set<std::string> claimed;
  for (const auto& c : cache.Claims())
    if (!Cache::ClaimIsStale(c)) claimed.insert(c.key);
  return claimed;
}

// Moves index.sqlite (and its WAL files) to quarantine/; returns that directory.
fs::path MoveIndexAside(const fs::path& dir) {
  const fs::path aside = dir / kQuarantineDir;
  std::error_code ec;
  fs::create_directories(aside, ec);
  const std::string stamp = std::to_string(static_cast<long long>(UnixTimeNow() * 1000));
  for (const char* suffix : {"", "-wal", "-shm"}) {
    const fs::path f = dir / (std::string("index.sqlite") + suffix);
    if (fs::exists(f, ec)) fs::rename(f, aside / ("index-" + stamp + ".sqlite" + suffix), ec);
    if (ec) throw std::runtime_error(f.string() + ": cannot move the damaged index aside: " + ec.message());
  }
  return aside;
}

// A damaged index is rebuilt from what can still be read of it: its readable task, run and
// sub-pipeline (children) records go into a new index (each artifact is then verified as usual); the damaged file is
// kept under quarantine/. Returns what was done.
std::string RebuildIndex(std::unique_ptr<Cache>& cache) {
  std::vector<TaskRecord> records;
  std::vector<RunRecord> runs;
  std::map<std::string, std::vector<ChildRecord>> children;  // by parent
  try {
    records = cache->All();
  } catch (const std::exception&) {
  }
  try {
    runs = cache->Runs();
  } catch (const std::exception&) {
  }
  try {
    for (auto& c : cache->AllChildren()) children[c.parent].push_back(std::move(c));
  } catch (const std::exception&) {
  }
  const fs::path dir = cache->dir();
  cache.reset();
  const fs::path aside = MoveIndexAside(dir);
  cache = std::make_unique<Cache>(dir, true);
  cache->HoldExclusive("verify --repair");
  for (const auto& r : records) cache->Record(r);
  for (const auto& r : runs) cache->RecordRun(r);
  for (const auto& [parent, rows] : children) cache->RecordChildren(parent, rows, false);
  return "index rebuilt from " + std::to_string(records.size()) + " readable records (the damaged file is in " +
         aside.string() + ")";
}

// What verify found; its exit status (1 when something is bad and was not repaired).
int PrintVerify(const Json& bad, const std::vector<std::string>& notes, int checked, bool repair, bool json) {
  if (json) {
    std::cout << Json{{"checked", checked}, {"mismatches", bad}, {"repaired", repair && !bad.empty()}, {"notes", notes}}.dump(2) << "\n";
  } else {
    for (const auto& b : bad) {
      const std::string key = b["key"];
      std::cout << (repair ? "removed " : "BAD ")
                << (key.empty() ? b["artifact"].get<std::string>() : ShortKey(key) + " " + b["label"].get<std::string>())
                << ": " << b["problem"].get<std::string>() << "\n";
    }
    for (const auto& n : notes) std::cout << "verify: " << n << "\n";
    std::cout << "verify: " << checked << " artifacts checked, " << bad.size() << " bad"
              << (repair && !bad.empty() ? " (removed: the next run recomputes them)" : "") << "\n";
  }
  return bad.empty() || repair ? 0 : 1;
}

// Checks the index (SQLite's integrity check, artifact files without a record), then every ok
// record: its artifact (path, type, size, both digests) and the data its task consumed (each
// input's data digest recorded in its provenance against the input's record now). Exit 1
// listing what is bad; with --repair bad records are removed and their files set aside under
// quarantine/ (a damaged index is rebuilt first), so that the next run recomputes them, and
// the exit status is 0 once that is done.
int DoVerify(const std::string& cache_dir, bool repair, bool json) {
  const fs::path dir = ResolveCacheDir(cache_dir);
  Json bad = Json::array();
  std::vector<std::string> notes;
  std::unique_ptr<Cache> cache;
  try {
    cache = std::make_unique<Cache>(dir, false);
  } catch (const UserError& e) {
    // An index too damaged to open: --repair starts a new one (every artifact is then without
    // a record and set aside below); without --repair that is the answer.
    if (!fs::exists(dir / "index.sqlite")) throw;
    bad.push_back({{"key", ""}, {"label", "index"}, {"artifact", (dir / "index.sqlite").string()}, {"problem", e.what()}});
    if (!repair) return PrintVerify(bad, notes, 0, false, json);
    notes.push_back("a new index was started (the damaged file is in " + MoveIndexAside(dir).string() + ")");
    cache = std::make_unique<Cache>(dir, true);
  }
  if (repair) cache->HoldExclusive("verify --repair");
  std::string index_problem = cache->IntegrityProblems();
  std::vector<TaskRecord> records;
  try {
    records = cache->All();
  } catch (const std::exception& e) {
    if (index_problem.empty()) index_problem = e.what();
  }
  if (!index_problem.empty()) {
    bad.push_back({{"key", ""}, {"label", "index"}, {"artifact", (cache->dir() / "index.sqlite").string()},
                   {"problem", "index.sqlite: " + index_problem}});
    if (repair) {
      notes.push_back(RebuildIndex(cache));
      records = cache->All();
    }
  }
  std::map<std::string, const TaskRecord*> by_key;
  for (const auto& r : records) by_key[r.key] = &r;
  int checked = 0;
  std::vector<const TaskRecord*> to_remove;
  for (const auto& r : records) {
    if (r.status != "ok") continue;
    ++checked;
    std::string problem = CheckArtifact(*cache, r, true);
    if (problem.empty()) {
      try {
        Json summary;
        const ArtifactWriter data = LoadArtifact(cache->ArtifactFile(r), &summary);
        const std::string data_sha = DataSha256(data, summary);
        if (data_sha != r.data_sha256)
          problem = "data_sha256 mismatch (recorded " + ShortKey(r.data_sha256) + ", found " + ShortKey(data_sha) + ")";
      } catch (const std::exception& e) {
        problem = std::string("unreadable: ") + e.what();
      }
    }
    const Json consumed = r.provenance.is_object() ? r.provenance.value("input_data_sha256", Json::object()) : Json();
    if (problem.empty() && consumed.is_object())
      for (auto it = consumed.begin(); it != consumed.end(); ++it) {
        auto in = by_key.find(it.key());
        if (in == by_key.end() || in->second->status != "ok" || !it.value().is_string()) continue;
        if (in->second->data_sha256 != it.value().get<std::string>()) {
          problem = "computed from input " + in->second->label + " " + ShortKey(it.key()) +
                    " whose data is not what it consumed (consumed " + ShortKey(it.value().get<std::string>()) +
                    ", recorded " + ShortKey(in->second->data_sha256) + ")";
          break;
        }
      }
    if (problem.empty()) continue;
    bad.push_back({{"key", r.key}, {"label", r.label}, {"artifact", cache->ArtifactFile(r).string()}, {"problem", problem}});
    to_remove.push_back(&r);
  }
  // A task recorded without input_data_sha256 (a cache written before it was recorded) cannot
  // show what it consumed: when one of its inputs is bad it may have been computed from the
  // bad data, so it is bad too (transitively).
  std::set<std::string> bad_keys;
  for (const TaskRecord* r : to_remove) bad_keys.insert(r->key);
  for (bool grew = true; grew;) {
    grew = false;
    for (const auto& r : records) {
      if (r.status != "ok" || bad_keys.count(r.key) ||
          (r.provenance.is_object() && r.provenance.contains("input_data_sha256")))
        continue;
      std::string from;
      for (auto it = r.inputs.begin(); it != r.inputs.end() && from.empty(); ++it)
        for (const auto& k : it.value().is_array() ? it.value() : Json::array({it.value()}))
          if (k.is_string() && bad_keys.count(k.get<std::string>())) from = k.get<std::string>();
      if (from.empty()) continue;
      bad.push_back({{"key", r.key}, {"label", r.label}, {"artifact", cache->ArtifactFile(r).string()},
                     {"problem", "computed from input " + ShortKey(from) +
                                     ", which is bad, and its provenance does not say what it consumed"}});
      bad_keys.insert(r.key);
      to_remove.push_back(&r);
      grew = true;
    }
  }
  if (repair)
    for (const TaskRecord* r : to_remove) SetAside(*cache, *r);
  for (const auto& f : StrayArtifactFiles(*cache, records, LiveClaims(*cache))) {
    if (f.why == "unfinished temporary") continue;  // gc's business, not damage
    bad.push_back({{"key", ""}, {"label", "file"}, {"artifact", f.path.string()}, {"problem", f.why}});
    if (repair) {
      std::error_code ec;
      const fs::path aside = cache->dir() / kQuarantineDir;
      fs::create_directories(aside, ec);
      fs::rename(f.path, aside / f.path.filename(), ec);
      if (ec) fs::remove(f.path, ec);
    }
  }
  return PrintVerify(bad, notes, checked, repair, json);
}

// Removes temporaries of dead writers, artifact files no ok record owns, set-aside files,
// stale claims, and (with --keep-runs N) the runs of a manifest beyond its N newest, then
// every result no remaining run references. Holds the cache exclusively: never while a run is
// in progress.
int DoGc(const std::string& cache_dir, bool dry_run, int keep_runs) {
  Cache cache(ResolveCacheDir(cache_dir), false);
  if (!dry_run) cache.HoldExclusive("gc");
  std::uintmax_t freed = 0;
  int files = 0, records = 0;
  auto remove_file = [&](const fs::path& p, const std::string& why) {
    std::error_code ec;
    const auto st = StatArtifact(p, nullptr);  // a link's own size, never its target's
    std::cout << (dry_run ? "would remove " : "removed ") << p.string() << " (" << why << ")\n";
    if (!dry_run) fs::remove(p, ec);
    freed += ec || !st ? 0 : static_cast<std::uintmax_t>(st->size);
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
  const std::set<std::string> claimed = LiveClaims(cache);
  std::vector<TaskRecord> kept;
  for (auto& r : cache.All()) {
    if (r.status == "ok" && !referenced.count(r.key) && !claimed.count(r.key)) {
      std::cout << (dry_run ? "would drop " : "dropped ") << r.label << " " << ShortKey(r.key) << " (no run references it)\n";
      if (!dry_run) cache.Remove(r.key);
      ++records;
      continue;
    }
    kept.push_back(std::move(r));
  }
  for (const auto& f : StrayArtifactFiles(cache, kept, claimed)) remove_file(f.path, f.why);
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(cache.dir() / kQuarantineDir, ec))
    remove_file(e.path(), "set aside as bad");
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
