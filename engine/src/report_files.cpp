#include "report_files.h"

#include <cerrno>
#include <cstring>
#include <fstream>
#include <iostream>
#include <stdexcept>

#include "mpdem/engine/artifact.h"
#include "mpdem/engine/error.h"
#include "mpdem/engine/stored_files.h"
#include "results_source.h"

namespace mpdem::engine {

namespace fs = std::filesystem;

std::vector<fs::path> ExportArtifactFiles(const fs::path& artifact, const fs::path& dir) {
  const ArtifactReader reader(artifact);
  std::vector<fs::path> written;
  for (const auto& path : reader.DatasetPaths()) {
    if (path.rfind(kFilesGroup, 0) != 0) continue;
    const std::string where = artifact.string() + ": dataset " + path;
    const fs::path name = fs::path(path.substr(6)).lexically_normal();
    if (name.empty() || name.is_absolute() || *name.begin() == "..")
      throw TaskError(where + ": file name must be relative and stay inside the output directory");
    const auto content = reader.ReadStrings(path);
    if (content.size() != 1)
      throw TaskError(where + ": expected one string (the file's content), found " +
                      std::to_string(content.size()));
    const std::string encoding =
        reader.HasAttribute(path, kEncodingAttribute) ? reader.ReadAttributeString(path, kEncodingAttribute) : "";
    std::string bytes;
    if (encoding == "utf-8") {
      bytes = content[0];
    } else if (encoding == "base64") {
      try {
        bytes = Base64Decode(content[0]);
      } catch (const std::invalid_argument& e) {
        throw TaskError(where + ": " + e.what());
      }
    } else {
      throw TaskError(where + ": attribute encoding is '" + encoding +
                      "' (expected \"utf-8\" or \"base64\")");
    }
    const fs::path out = dir / name;
    std::error_code ec;
    fs::create_directories(out.parent_path(), ec);
    std::ofstream f(out, std::ios::binary | std::ios::trunc);
    if (!f) throw UserError(out.string() + ": cannot write: " + std::strerror(errno));
    f.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    if (!f) throw UserError(out.string() + ": write failed");
    written.push_back(out);
  }
  return written;
}

namespace {

std::string SafeDirName(const std::string& label) {
  std::string s;
  for (char c : label)
    s.push_back(
        std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_' || c == '.' ? c : '_');
  return s;
}

int DoReport(const Registry& registry, const std::string& source, const std::string& out_dir,
             const std::string& cache, int jobs) {
  ResultsOptions ro;
  ro.cache = cache;
  ro.jobs = jobs;
  ro.need_artifacts = true;
  const Results results = LoadResults(registry, source, ro);
  std::vector<const TaskResult*> reports;
  for (const auto& t : results.tasks)
    if (t.kind == "report") reports.push_back(&t);
  if (reports.empty()) throw UserError(source + ": no task of kind `report`");
  int status = 0;
  for (const TaskResult* t : reports) {
    if (t->artifact.empty()) {
      std::cerr << "mpdem report: " << t->label << ": " << t->status
                << (results.from_lock && (t->status == "computed" || t->status == "cached")
                        ? ", but its artifact is not in the cache (run the manifest or `mpdem "
                          "reproduce --cache DIR` the lock)"
                        : ": no artifact")
                << "\n";
      status = 1;
      continue;
    }
    const fs::path dir =
        reports.size() == 1 ? fs::path(out_dir) : fs::path(out_dir) / SafeDirName(t->label);
    const auto files = ExportArtifactFiles(t->artifact, dir);
    std::cout << t->label << ": " << files.size() << " files in " << dir.string() << "\n";
    for (const auto& f : files) std::cout << "  " << f.string() << "\n";
  }
  return status;
}

}  // namespace

void AddReportCommand(CLI::App& app, const Registry& registry, CommandTable& table) {
  auto source = std::make_shared<std::string>(), out = std::make_shared<std::string>();
  auto cache = std::make_shared<std::string>();
  auto jobs = std::make_shared<int>(1);
  auto* sub = app.add_subcommand(
      "report",
      "write the files (plots, index.html, summary.md) of every `report` task of a manifest "
      "(run first, cached) or a lock into a directory");
  sub->add_option("source", *source, "manifest, or a lock file written by `mpdem run`")->required();
  sub->add_option("-o,--output", *out,
                  "output directory (with several report tasks: one subdirectory each)")
      ->required();
  AddCacheOption(sub, *cache);
  sub->add_option("-j,--jobs", *jobs,
                  "tasks run in parallel when the manifest has work left (default 1)");
  table.Add(sub, [=, &registry] { return DoReport(registry, *source, *out, *cache, *jobs); });
}

}  // namespace mpdem::engine
