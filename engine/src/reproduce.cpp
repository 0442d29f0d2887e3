#include "reproduce.h"

#include <unistd.h>

#include <cmath>
#include <fstream>
#include <iostream>
#include <set>
#include <sstream>

#include "cache.h"
#include "canonical_json.h"
#include "cli_common.h"
#include "mpdem/engine/cli.h"
#include "mpdem/engine/error.h"
#include "plan.h"
#include "scheduler.h"

namespace mpdem::engine {

namespace fs = std::filesystem;

LockFile ReadLockFile(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw UserError(path.string() + ": cannot read the lock file");
  std::stringstream ss;
  ss << in.rdbuf();
  LockFile lock{path, ParseJsonText(ss.str(), path.string())};
  const std::string where = path.string() + ": ";
  if (!lock.doc.is_object() || !lock.doc.contains("lock_version"))
    throw UserError(where + "lock_version: missing (not a lock file written by `mpdem run`)");
  if (lock.doc["lock_version"] != 1)
    throw UserError(where + "lock_version: " + lock.doc["lock_version"].dump() +
                    " is not supported (expected 1)");
  if (!lock.doc.contains("tasks") || !lock.doc["tasks"].is_array())
    throw UserError(where + "tasks: expected an array");
  const auto& tasks = lock.doc["tasks"];
  for (std::size_t i = 0; i < tasks.size(); ++i) {
    const std::string at = where + "tasks[" + std::to_string(i) + "]";
    const Json& t = tasks[i];
    if (!t.is_object()) throw UserError(at + ": expected an object");
    for (const char* f : {"stage", "label", "kind", "key", "status"})
      if (!t.contains(f) || !t[f].is_string())
        throw UserError(at + "." + f + ": expected a string");
    if (!t.contains("version") || !t["version"].is_number_integer())
      throw UserError(at + ".version: expected an integer");
    if (!t.contains("params") || !t["params"].is_object())
      throw UserError(at + ".params: expected an object");
    if (!t.contains("inputs") || !t["inputs"].is_object())
      throw UserError(at + ".inputs: expected an object");
  }
  if (lock.doc.contains("children")) {
    if (!lock.doc["children"].is_array()) throw UserError(where + "children: expected an array");
    const auto& children = lock.doc["children"];
    for (std::size_t i = 0; i < children.size(); ++i) {
      const std::string at = where + "children[" + std::to_string(i) + "]";
      const Json& c = children[i];
      if (!c.is_object()) throw UserError(at + ": expected an object");
      for (const char* f : {"parent", "parent_label", "label", "key", "status"})
        if (!c.contains(f) || !c[f].is_string()) throw UserError(at + "." + f + ": expected a string");
      if (!c.contains("evaluation") || !c["evaluation"].is_number_integer())
        throw UserError(at + ".evaluation: expected an integer");
    }
  }
  return lock;
}

namespace {

struct Row {
  std::string label, lock_key, key, status;  // identical | equivalent | differs | failed
  std::string lock_data, data;
  std::vector<std::string> details;
};

struct Tolerance {
  double relative = 1e-6, absolute = 0.0;
};

// Compares two JSON values leaf by leaf: numbers within tolerance, everything else equal.
// Appends "path: lock X, now Y" for each difference.
void CompareJson(const Json& a, const Json& b, const std::string& path, const Tolerance& tol,
                 std::vector<std::string>& out) {
  if (a.is_number() && b.is_number()) {
    const double x = a.get<double>(), y = b.get<double>();
    if (!(std::fabs(x - y) <= tol.absolute + tol.relative * std::max(std::fabs(x), std::fabs(y))))
      out.push_back(path + ": lock " + FormatNumber(x) + ", now " + FormatNumber(y));
    return;
  }
  if (a.is_object() && b.is_object()) {
    std::set<std::string> keys;
    for (auto it = a.begin(); it != a.end(); ++it) keys.insert(it.key());
    for (auto it = b.begin(); it != b.end(); ++it) keys.insert(it.key());
    for (const auto& k : keys) {
      const std::string p = path.empty() ? k : path + "." + k;
      if (!a.contains(k))
        out.push_back(p + ": absent in the lock");
      else if (!b.contains(k))
        out.push_back(p + ": absent now");
      else
        CompareJson(a[k], b[k], p, tol, out);
    }
    return;
  }
  if (a.is_array() && b.is_array() && a.size() == b.size()) {
    for (std::size_t i = 0; i < a.size(); ++i)
      CompareJson(a[i], b[i], path + "[" + std::to_string(i) + "]", tol, out);
    return;
  }
  if (a != b) {
    std::string x = a.dump(), y = b.dump();
    if (x.size() > 40) x = x.substr(0, 37) + "...";
    if (y.size() > 40) y = y.substr(0, 37) + "...";
    out.push_back((path.empty() ? "value" : path) + ": lock " + x + ", now " + y);
  }
}

// Rebuilds the plan of a lock: tasks in lock order (topological, as `run` wrote them), keys
// recomputed from kind, this build's version, params (kFile contents re-hashed) and the
// recomputed keys of the inputs. Problems that make a task impossible to rerun as recorded
// (unknown kind, changed input file) go into `blocked` (index -> reason).
Plan PlanFromLock(const Registry& registry, const LockFile& lock,
                  std::map<int, std::string>& blocked) {
  Plan plan;
  plan.manifest_path = lock.doc.value("manifest", lock.path.string());
  plan.manifest_display = lock.path.string();
  plan.pipeline = lock.doc.value("pipeline", "");
  std::map<std::string, int> by_lock_key;
  const auto& tasks = lock.doc["tasks"];
  for (std::size_t i = 0; i < tasks.size(); ++i) {
    const Json& lt = tasks[i];
    const std::string at = lock.path.string() + ": tasks[" + std::to_string(i) + "]";
    Task t;
    t.stage = lt["stage"];
    t.label = lt["label"];
    t.kind = lt["kind"];
    t.stage_kind = registry.Find(t.kind);
    t.version = t.stage_kind ? t.stage_kind->version() : lt["version"].get<int>();
    t.params = lt["params"];
    t.lock_params = lt["params"];
    t.coords = Json::object();
    Json key_params = lt["params"];
    const int index = static_cast<int>(i);
    if (!t.stage_kind) blocked[index] = "kind '" + t.kind + "' is not registered in this build";
    if (t.stage_kind) {
      for (const auto& spec : t.stage_kind->params()) {
        if (spec.type != ParamType::kFile || !t.params.contains(spec.name) ||
            t.params[spec.name].is_null())
          continue;
        const Json v = t.params[spec.name];  // a copy: the entry is replaced below
        if (!v.is_object() || !v.contains("path") || !v.contains("sha256"))
          throw UserError(at + ".params." + spec.name +
                          ": expected {\"path\", \"sha256\"} for a file parameter");
        const fs::path file = v["path"].get<std::string>();
        t.params[spec.name] = file.string();
        std::string hash;
        try {
          hash = FileSha256Hex(file);
        } catch (const std::exception&) {
          blocked[index] = "params." + spec.name + ": file " + file.string() + " cannot be read";
          hash = v["sha256"];
        }
        if (hash != v["sha256"] && !blocked.count(index))
          blocked[index] =
              "params." + spec.name + ": content of " + file.string() + " changed since the lock";
        key_params[spec.name] = Json{{"sha256", v["sha256"]}};
      }
    }
    std::set<int> deps;
    for (auto it = lt["inputs"].begin(); it != lt["inputs"].end(); ++it) {
      const bool many = it.value().is_array();
      std::vector<int> indices;
      for (const auto& k : many ? it.value() : Json::array({it.value()})) {
        const auto found =
            k.is_string() ? by_lock_key.find(k.get<std::string>()) : by_lock_key.end();
        if (found == by_lock_key.end())
          throw UserError(at + ".inputs." + it.key() + ": key " + k.dump() +
                          " is not an earlier task of the lock");
        indices.push_back(found->second);
        if (blocked.count(found->second) && !blocked.count(index))
          blocked[index] =
              "input " + tasks[found->second]["label"].get<std::string>() + " cannot be rerun";
      }
      t.inputs[it.key()] = indices;
      t.input_is_many[it.key()] = many;
      deps.insert(indices.begin(), indices.end());
    }
    t.deps.assign(deps.begin(), deps.end());
    t.key = TaskKey(t.kind, t.version, key_params, t.InputKeys(plan.tasks), &t.key_document);
    by_lock_key[lt["key"].get<std::string>()] = index;
    plan.tasks.push_back(std::move(t));
  }
  return plan;
}

Json RowJson(const Row& r) {
  return {{"label", r.label},       {"status", r.status},          {"lock_key", r.lock_key},
          {"key", r.key},           {"lock_data_sha256", r.lock_data}, {"data_sha256", r.data},
          {"details", r.details}};
}

int DoReproduce(const Registry& registry, const std::string& lock_path,
                const std::string& cache_option, int jobs, int threads, bool json) {
  if (jobs < 1) throw UserError("-j " + std::to_string(jobs) + ": must be >= 1");
  const LockFile lock = ReadLockFile(lock_path);
  Tolerance tol;
  if (lock.doc.contains("tolerance") && lock.doc["tolerance"].is_object()) {
    const Json& t = lock.doc["tolerance"];
    if (t.contains("relative")) {
      if (!t["relative"].is_number() || t["relative"].get<double>() < 0)
        throw UserError(lock_path + ": tolerance.relative: expected a number >= 0");
      tol.relative = t["relative"];
    }
    if (t.contains("absolute")) {
      if (!t["absolute"].is_number() || t["absolute"].get<double>() < 0)
        throw UserError(lock_path + ": tolerance.absolute: expected a number >= 0");
      tol.absolute = t["absolute"];
    }
  }
  std::map<int, std::string> blocked;
  Plan plan = PlanFromLock(registry, lock, blocked);

  // A fresh cache: a temporary directory, or --cache naming a new or empty directory.
  fs::path cache_dir;
  bool temporary = false;
  if (cache_option.empty()) {
    cache_dir = MakeTemporaryDirectory("mpdem-reproduce");
    if (cache_dir.empty()) throw UserError("cannot create a temporary cache directory");
    temporary = true;
  } else {
    cache_dir = cache_option;
    std::error_code ec;
    if (fs::exists(cache_dir, ec) && !fs::is_empty(cache_dir, ec))
      throw UserError(
          "--cache " + cache_option +
          ": not empty; reproduce computes in a fresh cache (give a new or empty directory)");
  }

  // Tasks that cannot be rerun are left out of the plan that runs; their dependents too.
  Plan runnable = plan;
  runnable.tasks.clear();
  std::map<int, int> to_runnable;
  for (int i = 0; i < static_cast<int>(plan.tasks.size()); ++i) {
    if (blocked.count(i)) continue;
    Task t = plan.tasks[i];
    for (auto& [role, list] : t.inputs)
      for (int& u : list) u = to_runnable.at(u);
    for (int& d : t.deps) d = to_runnable.at(d);
    to_runnable[i] = static_cast<int>(runnable.tasks.size());
    runnable.tasks.push_back(std::move(t));
  }

  RunResult result;
  {
    Cache cache(cache_dir, true);
    LocalExecutorOptions eo;
    eo.slots = jobs;
    auto executor = MakeLocalExecutor(eo);
    RunOptions ro;
    ro.force = true;
    ro.registry = &registry;
    ro.threads_per_task = threads > 0 ? threads : std::max(1, AvailableCores() / jobs);
    WarnIfOversubscribed(jobs, ro.threads_per_task);
    result = RunPlan(runnable, cache, *executor, ro, nullptr);
  }

  const Json& lock_tasks = lock.doc["tasks"];
  const Json headline = lock.doc.value("headline", Json::object());
  std::vector<Row> rows;
  bool all_ok = true, bitwise = true;
  // One task of the lock against its rerun (now: null when it did not run).
  auto compare = [&](const std::string& label, const Json& lt, const std::string& key, int version,
                     const TaskRunStatus* now, const std::string& not_rerun) {
    Row row;
    row.label = label;
    row.lock_key = lt["key"];
    row.key = key;
    row.lock_data = lt.value("data_sha256", Json(nullptr)).is_string()
                        ? lt["data_sha256"].get<std::string>()
                        : "";
    const bool lock_ok = lt["status"] == "computed" || lt["status"] == "cached";
    if (!key.empty() && row.key != row.lock_key) {
      const int lv = lt.value("version", 0);
      row.details.push_back(
          "key differs: lock " + ShortKey(row.lock_key) + ", now " + ShortKey(row.key) +
          (lv != version ? " (kind version " + std::to_string(lv) + " in the lock, " +
                                 std::to_string(version) + " in this build)"
                           : " (an input key or parameter changed)"));
    }
    if (!now) {
      row.status = "differs";
      row.details.push_back(not_rerun);
    } else {
      const TaskRunStatus& st = *now;
      const bool ok = st.status == "computed" || st.status == "cached";
      row.data = ok ? st.record.data_sha256 : "";
      if (!lock_ok && !ok) {
        row.status = "identical";  // failed in the lock, fails again
        row.details.push_back("not ok in the lock (" + lt["status"].get<std::string>() + "), " +
                              st.status + " now");
      } else if (!ok) {
        row.status = "differs";
        row.details.push_back(st.status + " now: " + st.error);
      } else if (!lock_ok) {
        row.status = "differs";
        row.details.push_back(lt["status"].get<std::string>() + " in the lock, computed now");
      } else if (row.data == row.lock_data) {
        row.status = "identical";
      } else {
        // Not bitwise equal: compare the headline results (or the summary) within tolerance.
        std::vector<std::string> diffs;
        const bool has_headline = headline.contains(label);
        if (has_headline) {
          Json now_headline = Json::object();
          for (const char* f : {"parameters", "metrics"})
            if (st.record.summary.contains(f)) now_headline[f] = st.record.summary[f];
          CompareJson(headline[label], now_headline, "", tol, diffs);
        } else {
          CompareJson(WithoutRunDependentKeys(lt.value("summary", Json::object())),
                      WithoutRunDependentKeys(st.record.summary), "summary", tol, diffs);
        }
        row.status = diffs.empty() ? "equivalent" : "differs";
        row.details.push_back("data_sha256 differs: lock " + ShortKey(row.lock_data) + ", now " +
                              ShortKey(row.data) + "; " + (has_headline ? "headline" : "summary") +
                              (diffs.empty() ? " within tolerance" : " outside tolerance:"));
        row.details.insert(row.details.end(), diffs.begin(), diffs.end());
      }
      if (!key.empty() && row.key != row.lock_key) row.status = "differs";
    }
    all_ok &= row.status != "differs";
    bitwise &= row.status == "identical";
    return row;
  };
  for (int i = 0; i < static_cast<int>(plan.tasks.size()); ++i) {
    const Task& t = plan.tasks[i];
    const bool rerun = !blocked.count(i);
    rows.push_back(compare(t.label, lock_tasks[i], t.key, t.version,
                           rerun ? &result.tasks[to_runnable[i]] : nullptr, rerun ? "" : "not rerun: " + blocked[i]));
  }
  // Sub-pipeline tasks: each child of the lock against the child of the same parent,
  // evaluation and label that the rerun's parent evaluated.
  auto identity = [](const std::string& parent, int evaluation, const std::string& label) {
    return parent + "\n" + std::to_string(evaluation) + "\n" + label;
  };
  std::map<std::string, const ChildTaskStatus*> now_children;
  for (const auto& c : result.children)
    now_children.emplace(identity(c.parent_label, c.evaluation, c.record.label), &c);
  std::vector<Row> child_rows;
  std::set<std::string> in_lock;
  for (const Json& lc : lock.doc.value("children", Json::array())) {
    const std::string id = identity(lc["parent_label"], lc["evaluation"], lc["label"]);
    in_lock.insert(id);
    auto it = now_children.find(id);
    TaskRunStatus st;
    if (it != now_children.end()) st = {it->second->status, it->second->seconds, it->second->error, it->second->record};
    child_rows.push_back(compare(lc["label"], lc, it == now_children.end() ? "" : it->second->record.key,
                                 it == now_children.end() ? 0 : it->second->record.version,
                                 it == now_children.end() ? nullptr : &st,
                                 "not evaluated by the rerun (its parent asked for other evaluations, or was not rerun)"));
  }
  for (const auto& c : result.children)
    if (!in_lock.count(identity(c.parent_label, c.evaluation, c.record.label))) {
      Row row;
      row.label = c.record.label;
      row.key = c.record.key;
      row.status = "differs";
      row.details.push_back("evaluated by the rerun (evaluation " + std::to_string(c.evaluation) + " of " +
                            c.parent_label + "), not in the lock");
      all_ok = bitwise = false;
      child_rows.push_back(std::move(row));
    }
  if (temporary) {
    std::error_code ec;
    fs::remove_all(cache_dir, ec);
  }

  const std::string verdict = !all_ok   ? "differs"
                              : bitwise ? "reproduced"
                                        : "reproduced within tolerance";
  if (json) {
    Json tasks = Json::array();
    for (const auto& r : rows) tasks.push_back(RowJson(r));
    Json children = Json::array();
    for (const auto& r : child_rows) children.push_back(RowJson(r));
    std::cout << Json{{"status", verdict},
                      {"bitwise", bitwise && all_ok},
                      {"lock", fs::absolute(lock.path).string()},
                      {"cache", temporary ? Json(nullptr) : Json(fs::absolute(cache_dir).string())},
                      {"tolerance", {{"relative", tol.relative}, {"absolute", tol.absolute}}},
                      {"tasks", tasks},
                      {"children", children}}
                     .dump(2)
              << "\n";
  } else {
    std::size_t width = 5;
    for (const auto& r : rows) width = std::max(width, r.label.size());
    for (const auto& r : child_rows) width = std::max(width, r.label.size());
    std::cout << "reproduce " << lock_path << ": " << verdict << " (" << rows.size() << " tasks"
              << (child_rows.empty() ? "" : ", " + std::to_string(child_rows.size()) + " sub-pipeline tasks")
              << ", code " << CodeVersion() << ", lock " << lock.doc.value("code_version", "?") << ")\n";
    rows.insert(rows.end(), child_rows.begin(), child_rows.end());
    for (const auto& r : rows) {
      if (all_ok && r.status == "identical" && r.details.empty())
        continue;  // the table lists what is not bitwise equal
      std::cout << "  " << r.label << std::string(width - r.label.size() + 2, ' ') << r.status
                << "\n";
      for (const auto& d : r.details) std::cout << "  " << std::string(width + 2, ' ') << d << "\n";
    }
  }
  return all_ok ? 0 : 1;
}

}  // namespace

void AddReproduceCommand(CLI::App& app, const Registry& registry, CommandTable& table) {
  auto lock = std::make_shared<std::string>(), cache = std::make_shared<std::string>();
  auto jobs = std::make_shared<int>(1), threads = std::make_shared<int>(0);
  auto json = std::make_shared<bool>(false);
  auto* sub = app.add_subcommand("reproduce",
                                 "recompute every task of a lock file in a fresh cache and compare "
                                 "keys, data_sha256 and headline "
                                 "results (exit 0 reproduced, 1 differs)");
  sub->add_option("lock", *lock, "lock file written by `mpdem run` (<manifest stem>.lock.json)")
      ->required();
  sub->add_option("--cache", *cache,
                  "new or empty directory to compute in and keep (default: a temporary one)");
  sub->add_option("-j,--jobs", *jobs, "tasks run in parallel (default 1)");
  sub->add_option("--threads-per-task", *threads, "OpenMP threads per task (default: cores / -j)");
  sub->add_flag("--json", *json, "print one JSON object with every task's comparison on stdout");
  table.Add(
      sub, [=, &registry] { return DoReproduce(registry, *lock, *cache, *jobs, *threads, *json); });
}

}  // namespace mpdem::engine
