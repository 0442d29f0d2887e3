// `mpdem show`, `status`, `stages`, `export`.
#include <signal.h>

#include <cerrno>
#include <cstring>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <memory>
#include <sstream>

#include "cache.h"
#include "cli_common.h"
#include "integrity.h"
#include "report_files.h"
#include "mpdem/engine/error.h"

namespace mpdem::engine {

namespace fs = std::filesystem;

namespace {

// A recorded task by key, key prefix or label; UserError when none or ambiguous.
TaskRecord FindTask(Cache& cache, const std::string& what) {
  if (what.empty()) throw UserError("give a task key, key prefix or label");
  auto matches = cache.FindPrefix(what);
  if (matches.empty()) {
    auto by_label = cache.FindLabel(what);
    if (by_label.size() > 1) {
      // Several parameter sets ran under one label (e.g. after --set): the label means the
      // record the most recent run used, which is what `run` just printed.
      const std::vector<RunRecord> runs = cache.Runs();  // oldest first
      for (auto run = runs.rbegin(); run != runs.rend(); ++run)
        for (const Json& t : run->tasks)
          if (t.value("label", "") == what)
            for (const TaskRecord& r : by_label)
              if (r.key == t.value("key", "")) return r;
    }
    if (!by_label.empty()) return by_label.front();  // the newest record of that label
    throw UserError("no recorded task matches '" + what + "' in " + cache.dir().string());
  }
  if (matches.size() > 1) {
    std::string list;
    for (std::size_t i = 0; i < matches.size() && i < 5; ++i)
      list += (i ? ", " : "") + ShortKey(matches[i].key) + " " + matches[i].label;
    throw UserError("'" + what + "' is ambiguous: " + std::to_string(matches.size()) + " tasks match (" + list +
                    (matches.size() > 5 ? ", ..." : "") + "); give more digits");
  }
  return matches.front();
}

Json ShowJson(Cache& cache, const TaskRecord& r) {
  Json files = Json::object();
  if (r.status == "ok") {
    const fs::path file = cache.ArtifactFile(r);
    std::string why;
    const bool regular = StatArtifact(file, &why).has_value();  // never opens a link, FIFO or device
    files = {{"artifact", file.string()}, {"file_sha256", r.file_sha256}, {"data_sha256", r.data_sha256},
             {"exists", regular}};
    if (!regular && fs::symlink_status(file).type() != fs::file_type::not_found) files["error"] = why;
    if (regular) {
      try {
        ArtifactReader in(file);
        files["datasets"] = in.DatasetPaths();
        Json sets = Json::array();
        for (const auto& s : in.PointSets()) sets.push_back({{"name", s.name}, {"positions", s.positions},
                                                              {"fields", s.fields}, {"time", s.time}});
        files["point_sets"] = sets;
      } catch (const std::exception& e) {
        files["error"] = e.what();
      }
    }
  }
  Json j = {{"key", r.key}, {"stage", r.stage}, {"label", r.label}, {"kind", r.kind}, {"version", r.version},
            {"status", r.status}, {"params", r.params}, {"inputs", r.inputs}, {"summary", r.summary},
            {"files", files}, {"file_sha256", r.file_sha256}, {"data_sha256", r.data_sha256},
            {"provenance", r.provenance}, {"seconds", r.seconds}};
  if (!r.error.empty()) j["error"] = r.error;
  // Sub-pipeline evaluations (docs/design.md §7.8): the tasks this one evaluated, and the
  // tasks that evaluated this one.
  Json children = Json::array(), parents = Json::array();
  for (const ChildRecord& c : cache.Children(r.key)) {
    const auto rec = cache.Find(c.child);
    children.push_back({{"evaluation", c.evaluation}, {"values", c.values}, {"key", c.child}, {"label", c.label},
                        {"status", rec ? rec->status : "missing"}});
  }
  for (const ChildRecord& c : cache.ParentsOf(r.key)) {
    const auto rec = cache.Find(c.parent);
    parents.push_back({{"evaluation", c.evaluation}, {"key", c.parent}, {"label", rec ? rec->label : "?"}});
  }
  j["children"] = children;
  j["evaluated_by"] = parents;
  return j;
}

int DoShow(const std::string& cache_dir, const std::string& what, bool json) {
  Cache cache(ResolveCacheDir(cache_dir), false);
  const TaskRecord r = FindTask(cache, what);
  const Json j = ShowJson(cache, r);
  if (json) {
    std::cout << j.dump(2) << "\n";
    return 0;
  }
  std::cout << r.label << "  (" << r.kind << " v" << r.version << ", " << r.status << ")\n"
            << "  key          " << r.key << "\n";
  if (r.status == "ok")
    std::cout << "  artifact     " << j["files"]["artifact"].get<std::string>() << "\n"
              << "  file_sha256  " << r.file_sha256 << "\n"
              << "  data_sha256  " << r.data_sha256 << "\n";
  if (!r.error.empty()) std::cout << "  error        " << r.error << "\n";
  std::cout << "  params       " << r.params.dump() << "\n"
            << "  inputs       " << r.inputs.dump() << "\n"
            << "  summary      " << r.summary.dump() << "\n";
  for (const auto& p : j["evaluated_by"])
    std::cout << "  evaluated by " << p["label"].get<std::string>() << " " << ShortKey(p["key"]) << ", evaluation "
              << p["evaluation"] << "\n";
  if (!j["children"].empty()) {
    std::cout << "  children     " << j["children"].size() << " tasks of sub-pipeline evaluations:\n";
    int shown = -1;
    for (const auto& c : j["children"]) {
      if (c["evaluation"].get<int>() != shown) {
        shown = c["evaluation"];
        std::cout << "    evaluation " << shown << " " << c["values"].dump() << "\n";
      }
      std::cout << "      " << c["status"].get<std::string>() << "  " << ShortKey(c["key"]) << "  "
                << c["label"].get<std::string>() << "\n";
    }
  }
  if (r.provenance.contains("code_version"))
    std::cout << "  provenance   " << r.provenance.value("code_version", "") << " on " << r.provenance.value("host", "")
              << ", " << r.provenance.value("start", "") << ", " << FormatSeconds(r.provenance.value("wall_seconds", 0.0))
              << " wall, " << r.provenance.value("threads", 0) << " threads\n";
  return 0;
}

// A run recorded as "running" whose process is gone (killed, or it could not record its end
// on a full disk) is shown as "interrupted". The run id holds the process id (NewRunId).
std::string RunStatusNow(const RunRecord& run) {
  if (run.status != "running") return run.status;
  const auto first = run.run_id.find('-');
  const auto second = first == std::string::npos ? std::string::npos : run.run_id.find('-', first + 1);
  if (second == std::string::npos) return run.status;
  const long pid = std::strtol(run.run_id.substr(first + 1, second - first - 1).c_str(), nullptr, 10);
  if (pid > 0 && ::kill(static_cast<pid_t>(pid), 0) != 0 && errno == ESRCH) return "interrupted (its process is gone)";
  return run.status;
}

int DoStatus(const std::string& cache_dir, bool json) {
  const fs::path dir = ResolveCacheDir(cache_dir);
  if (!fs::exists(dir / "index.sqlite")) {
    if (json)
      std::cout << Json{{"cache", fs::absolute(dir).string()}, {"exists", false}}.dump() << "\n";
    else
      std::cout << "no cache at " << fs::absolute(dir).string() << "\n";
    return 0;
  }
  Cache cache(dir, false);
  std::map<std::string, int> counts;
  std::map<std::string, int> by_stage;
  std::uintmax_t bytes = 0;
  for (const auto& r : cache.All()) {
    ++counts[r.status];
    ++by_stage[r.stage];
    std::error_code ec;
    if (r.status == "ok") bytes += fs::file_size(cache.ArtifactFile(r), ec) * (ec ? 0 : 1);
  }
  Json claims = Json::array();
  for (const auto& c : cache.Claims())
    claims.push_back({{"key", c.key}, {"pid", c.pid}, {"host", c.host}, {"stale", Cache::ClaimIsStale(c)}});
  Json runs = Json::array();
  auto all_runs = cache.Runs();
  for (std::size_t i = all_runs.size() > 10 ? all_runs.size() - 10 : 0; i < all_runs.size(); ++i)
    runs.push_back({{"run_id", all_runs[i].run_id}, {"manifest", all_runs[i].manifest},
                    {"status", RunStatusNow(all_runs[i])}, {"tasks", all_runs[i].tasks.size()}});
  const Json j = {{"cache", cache.dir().string()}, {"exists", true}, {"tasks_ok", counts["ok"]},
                  {"tasks_failed", counts["failed"]}, {"artifact_bytes", bytes}, {"stages", by_stage},
                  {"claims", claims}, {"runs_total", all_runs.size()}, {"recent_runs", runs}};
  if (json) {
    std::cout << j.dump(2) << "\n";
    return 0;
  }
  std::cout << "cache " << cache.dir().string() << ": " << counts["ok"] << " results, " << counts["failed"]
            << " failed records, " << bytes / 1024 << " KiB of artifacts, " << all_runs.size() << " runs\n";
  for (const auto& [stage, n] : by_stage) std::cout << "  stage " << stage << ": " << n << " records\n";
  for (const auto& c : claims)
    std::cout << "  claimed " << ShortKey(c["key"]) << " by pid " << c["pid"] << " on " << c["host"].get<std::string>()
              << (c["stale"].get<bool>() ? " (stale: process gone)" : " (running)") << "\n";
  for (const auto& r : runs)
    std::cout << "  run " << r["run_id"].get<std::string>() << " " << r["status"].get<std::string>() << " ("
              << r["tasks"] << " tasks) " << r["manifest"].get<std::string>() << "\n";
  return 0;
}

std::string BoundText(const Json& p) {
  std::string s;
  if (p.contains("minimum")) s += (p.value("exclusive_minimum", false) ? "> " : ">= ") + p["minimum"].dump();
  if (p.contains("maximum")) s += std::string(s.empty() ? "" : ", ") + (p.value("exclusive_maximum", false) ? "< " : "<= ") + p["maximum"].dump();
  if (p.contains("choices")) {
    std::string c;
    for (const auto& x : p["choices"]) c += (c.empty() ? "" : " | ") + x.get<std::string>();
    s += c;
  }
  return s;
}

std::string MdCell(std::string s) {
  for (std::size_t i = 0; (i = s.find('|', i)) != std::string::npos; i += 2) s.replace(i, 1, "\\|");
  return s;
}

int DoStages(const Registry& registry, bool json, bool markdown) {
  const Json schemas = registry.Schemas();
  if (json) {
    std::cout << schemas.dump(2) << "\n";
    return 0;
  }
  for (auto it = schemas.begin(); it != schemas.end(); ++it) {
    const Json& s = it.value();
    if (markdown) {
      std::cout << "### `" << it.key() << "` (version " << s["version"] << ")\n\n" << s["doc"].get<std::string>() << "\n\n";
      if (!s["params"].empty()) {
        std::cout << "| parameter | type | default | unit | allowed | description |\n|---|---|---|---|---|---|\n";
        for (const auto& p : s["params"])
          std::cout << "| `" << p["name"].get<std::string>() << "` | " << p["type"].get<std::string>()
                    << (p["nullable"].get<bool>() ? " or null" : "") << " | "
                    << (p["required"].get<bool>() ? "required" : "`" + MdCell(p["default"].dump()) + "`") << " | "
                    << p["unit"].get<std::string>() << " | " << MdCell(BoundText(p)) << " | "
                    << MdCell(p["doc"].get<std::string>()) << " |\n";
        std::cout << "\n";
      }
      if (!s["inputs"].empty()) {
        std::cout << "| input role | artifacts | required | kinds | description |\n|---|---|---|---|---|\n";
        for (const auto& in : s["inputs"]) {
          std::string kinds;
          for (const auto& k : in["kinds"]) kinds += (kinds.empty() ? "" : ", ") + k.get<std::string>();
          std::cout << "| `" << in["role"].get<std::string>() << "` | " << (in["many"].get<bool>() ? "many" : "one")
                    << " | " << (in["required"].get<bool>() ? "yes" : "no") << " | " << (kinds.empty() ? "any" : kinds)
                    << " | " << MdCell(in["doc"].get<std::string>()) << " |\n";
        }
        std::cout << "\n";
      }
      continue;
    }
    std::cout << it.key() << " (v" << s["version"] << "): " << s["doc"].get<std::string>() << "\n";
    for (const auto& p : s["params"]) {
      std::cout << "    " << p["name"].get<std::string>() << "  " << p["type"].get<std::string>();
      if (p["required"].get<bool>()) std::cout << ", required"; else std::cout << " = " << p["default"].dump();
      if (!p["unit"].get<std::string>().empty()) std::cout << " [" << p["unit"].get<std::string>() << "]";
      const std::string b = BoundText(p);
      if (!b.empty()) std::cout << " (" << b << ")";
      std::cout << ": " << p["doc"].get<std::string>() << "\n";
    }
    for (const auto& in : s["inputs"])
      std::cout << "    input " << in["role"].get<std::string>() << " (" << (in["many"].get<bool>() ? "many" : "one")
                << (in["required"].get<bool>() ? ", required" : "") << "): " << in["doc"].get<std::string>() << "\n";
  }
  return 0;
}

// ---- export

std::string CsvNumber(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}

std::string CsvString(const std::string& s) {
  std::string out = "\"";
  for (char c : s) {
    if (c == '"') out.push_back('"');
    out.push_back(c);
  }
  return out + "\"";
}

void ExportCsv(const ArtifactReader& in, const std::string& dataset, std::ostream& out) {
  if (!dataset.empty()) {
    if (!in.Has(dataset)) throw UserError(in.file().string() + ": no dataset '" + dataset + "'");
    std::vector<std::size_t> dims;
    std::vector<double> values;
    std::vector<std::string> strings;
    try {
      values = in.ReadDoubles(dataset, &dims);
    } catch (const TaskError&) {
      try {
        auto ints = in.ReadInts(dataset, &dims);
        values.assign(ints.begin(), ints.end());
      } catch (const TaskError&) {
        strings = in.ReadStrings(dataset);
        dims = {strings.size()};
      }
    }
    const std::string base = dataset.substr(dataset.rfind('/') + 1);
    const std::size_t rows = dims.empty() ? 0 : dims[0];
    const std::size_t cols = dims.size() < 2 ? 1 : values.size() / std::max<std::size_t>(rows, 1);
    for (std::size_t c = 0; c < cols; ++c) out << (c ? "," : "") << base << (cols > 1 ? "_" + std::to_string(c) : "");
    out << "\n";
    for (std::size_t r = 0; r < rows; ++r) {
      for (std::size_t c = 0; c < cols; ++c)
        out << (c ? "," : "") << (strings.empty() ? CsvNumber(values[r * cols + c]) : CsvString(strings[r]));
      out << "\n";
    }
    return;
  }
  // Every dataset in long form: one row per element.
  out << "dataset,row,column,value\n";
  for (const auto& path : in.DatasetPaths()) {
    std::vector<std::size_t> dims;
    std::vector<std::string> strings;
    std::vector<double> values;
    try {
      values = in.ReadDoubles(path, &dims);
    } catch (const TaskError&) {
      try {
        auto ints = in.ReadInts(path, &dims);
        values.assign(ints.begin(), ints.end());
      } catch (const TaskError&) {
        strings = in.ReadStrings(path);
      }
    }
    if (!strings.empty()) {
      for (std::size_t r = 0; r < strings.size(); ++r) out << path << "," << r << ",0," << CsvString(strings[r]) << "\n";
      continue;
    }
    const std::size_t rows = dims.empty() ? 0 : dims[0];
    const std::size_t cols = rows ? values.size() / rows : 0;
    for (std::size_t r = 0; r < rows; ++r)
      for (std::size_t c = 0; c < cols; ++c) out << path << "," << r << "," << c << "," << CsvNumber(values[r * cols + c]) << "\n";
  }
}

Json ExportJson(const ArtifactReader& in, const TaskRecord& r) {
  Json datasets = Json::object();
  for (const auto& path : in.DatasetPaths()) {
    std::vector<std::size_t> dims;
    Json d;
    try {
      auto v = in.ReadDoubles(path, &dims);
      Json data = Json::array();
      for (double x : v) data.push_back(std::isfinite(x) ? Json(x) : Json(nullptr));  // JSON has no NaN
      d = {{"type", "float64"}, {"data", data}};
    } catch (const TaskError&) {
      try {
        d = {{"type", "int64"}, {"data", in.ReadInts(path, &dims)}};
      } catch (const TaskError&) {
        auto s = in.ReadStrings(path);
        dims = {s.size()};
        d = {{"type", "string"}, {"data", s}};
      }
    }
    d["dims"] = dims;
    datasets[path] = d;
  }
  return {{"key", r.key}, {"label", r.label}, {"kind", r.kind}, {"summary", in.Summary()}, {"datasets", datasets}};
}

// XDMF 3 beside a copy of the HDF5 file: one Grid per point set; point sets sharing a name
// form a temporal collection (a snapshot series) in time order.
void ExportXdmf(const ArtifactReader& in, const fs::path& xmf) {
  const auto sets = in.PointSets();
  if (sets.empty()) throw UserError(in.file().string() + ": the artifact declares no point sets (nothing to show in ParaView)");
  const fs::path h5 = xmf.parent_path() / (xmf.stem().string() + ".h5");
  std::error_code ec;
  fs::copy_file(in.file(), h5, fs::copy_options::overwrite_existing, ec);
  if (ec) throw UserError(h5.string() + ": cannot write: " + ec.message());
  const std::string h5name = h5.filename().string();
  auto item = [&](const std::string& path, std::ostream& o) {
    std::vector<std::size_t> dims;
    std::string type = "Float";
    try {
      in.ReadDoubles(path, &dims);
    } catch (const TaskError&) {
      in.ReadInts(path, &dims);
      type = "Int";
    }
    std::string d;
    for (auto x : dims) d += (d.empty() ? "" : " ") + std::to_string(x);
    o << "<DataItem Dimensions=\"" << d << "\" NumberType=\"" << type << "\" Precision=\"8\" Format=\"HDF\">" << h5name
      << ":/" << path << "</DataItem>";
    return dims;
  };
  auto grid = [&](const PointSet& s, bool with_time, std::ostream& o) {
    std::ostringstream geometry;
    const auto dims = item(s.positions, geometry);
    o << "      <Grid Name=\"" << s.name << "\" GridType=\"Uniform\">\n";
    if (with_time) o << "        <Time Value=\"" << CsvNumber(s.time) << "\"/>\n";
    o << "        <Topology TopologyType=\"Polyvertex\" NumberOfElements=\"" << dims[0] << "\" NodesPerElement=\"1\"/>\n"
      << "        <Geometry GeometryType=\"XYZ\">" << geometry.str() << "</Geometry>\n";
    for (const auto& f : s.fields) {
      std::ostringstream data;
      const auto fd = item(f, data);
      o << "        <Attribute Name=\"" << f.substr(f.rfind('/') + 1) << "\" AttributeType=\""
        << (fd.size() == 2 ? "Vector" : "Scalar") << "\" Center=\"Node\">" << data.str() << "</Attribute>\n";
    }
    o << "      </Grid>\n";
  };
  std::map<std::string, std::vector<PointSet>> by_name;
  std::vector<std::string> order;
  for (const auto& s : sets) {
    if (!by_name.count(s.name)) order.push_back(s.name);
    by_name[s.name].push_back(s);
  }
  std::ofstream o(xmf);
  if (!o) throw UserError(xmf.string() + ": cannot write: " + std::strerror(errno));
  o << "<?xml version=\"1.0\" ?>\n<Xdmf Version=\"3.0\">\n  <Domain>\n";
  for (const auto& name : order) {
    auto& list = by_name[name];
    if (list.size() == 1) {
      grid(list.front(), false, o);
      continue;
    }
    std::stable_sort(list.begin(), list.end(), [](const PointSet& a, const PointSet& b) { return a.time < b.time; });
    o << "    <Grid Name=\"" << name << "\" GridType=\"Collection\" CollectionType=\"Temporal\">\n";
    for (const auto& s : list) grid(s, true, o);
    o << "    </Grid>\n";
  }
  o << "  </Domain>\n</Xdmf>\n";
}

int DoExport(const std::string& cache_dir, const std::string& what, const std::string& format,
             const std::string& output, const std::string& dataset) {
  Cache cache(ResolveCacheDir(cache_dir), false);
  const TaskRecord r = FindTask(cache, what);
  if (r.status != "ok") throw UserError("task " + r.label + " " + ShortKey(r.key) + " failed; it has no artifact");
  // Exported data is checked against its record first (the full digest).
  if (const std::string problem = CheckArtifact(cache, r, true); !problem.empty()) {
    const fs::path moved = SetAside(cache, r);
    throw std::runtime_error("the artifact of " + r.label + " " + ShortKey(r.key) + " is not the recorded file (" +
                             problem + ")" + (moved.empty() ? "" : "; set aside as " + moved.string()) +
                             "; run its manifest again to recompute it");
  }
  if (format == "files") {  // files a stage stored under files/ (e.g. the report's plots)
    if (output.empty()) throw UserError("export --format files: needs -o DIR");
    for (const auto& f : ExportArtifactFiles(cache.ArtifactFile(r), output)) std::cout << f.string() << "\n";
    return 0;
  }
  ArtifactReader in(cache.ArtifactFile(r));
  if (format == "xdmf") {
    ExportXdmf(in, output.empty() ? fs::path(ShortKey(r.key) + ".xmf") : fs::path(output));
    return 0;
  }
  std::ofstream file;
  if (!output.empty()) {
    file.open(output);
    if (!file) throw UserError(output + ": cannot write: " + std::strerror(errno));
  }
  std::ostream& out = output.empty() ? std::cout : file;
  if (format == "csv")
    ExportCsv(in, dataset, out);
  else
    out << ExportJson(in, r).dump(2) << "\n";
  return 0;
}

}  // namespace

void AddInspectCommands(CLI::App& app, const Registry& registry, CommandTable& table) {
  {
    auto cache = std::make_shared<std::string>(), what = std::make_shared<std::string>();
    auto json = std::make_shared<bool>(false);
    auto* sub = app.add_subcommand("show", "show a recorded task: params, inputs, summary, files, provenance");
    sub->add_option("key", *what, "task key, unique key prefix, or task label")->required();
    sub->add_flag("--json", *json, "print JSON");
    AddCacheOption(sub, *cache);
    table.Add(sub, [=] { return DoShow(*cache, *what, *json); });
  }
  {
    auto cache = std::make_shared<std::string>();
    auto json = std::make_shared<bool>(false);
    auto* sub = app.add_subcommand("status", "summarise the cache: results, failures, running claims, runs");
    sub->add_flag("--json", *json, "print JSON");
    AddCacheOption(sub, *cache);
    table.Add(sub, [=] { return DoStatus(*cache, *json); });
  }
  {
    auto json = std::make_shared<bool>(false), md = std::make_shared<bool>(false);
    auto* sub = app.add_subcommand("stages", "list the registered stage kinds with their parameters and inputs");
    sub->add_flag("--json", *json, "print the schemas as JSON");
    sub->add_flag("--markdown", *md, "print Markdown tables (for the README)");
    table.Add(sub, [=, &registry] { return DoStages(registry, *json, *md); });
  }
  {
    auto cache = std::make_shared<std::string>(), what = std::make_shared<std::string>();
    auto format = std::make_shared<std::string>("json"), output = std::make_shared<std::string>();
    auto dataset = std::make_shared<std::string>();
    auto* sub = app.add_subcommand("export", "export a task's artifact as CSV, JSON or XDMF (ParaView)");
    sub->add_option("key", *what, "task key, unique key prefix, or task label")->required();
    sub->add_option("--format", *format, "csv | json | xdmf | files")->check(CLI::IsMember({"csv", "json", "xdmf", "files"}));
    sub->add_option("-o,--output", *output, "output file (default: stdout; xdmf: <key>.xmf, with the .h5 copied beside it)");
    sub->add_option("--dataset", *dataset, "csv: export this one dataset as a table (default: every dataset, long form)");
    AddCacheOption(sub, *cache);
    table.Add(sub, [=] { return DoExport(*cache, *what, *format, *output, *dataset); });
  }
}

}  // namespace mpdem::engine
