// RunTaskJob: what a worker does with one task, wherever it runs; the outcome's wire form.
#include <H5Cpp.h>
#include <omp.h>
#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <ctime>

#include "canonical_json.h"
#include "executor.h"
#include "mpdem/engine/cli.h"
#include "mpdem/engine/error.h"

namespace mpdem::engine {

namespace {
std::string IsoTime(std::chrono::system_clock::time_point t) {
  const std::time_t tt = std::chrono::system_clock::to_time_t(t);
  std::tm tm{};
  gmtime_r(&tt, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

double CpuSeconds() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_utime.tv_sec + u.ru_stime.tv_sec) +
         1e-6 * static_cast<double>(u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}
// Appends the logged warnings that the summary's own "warnings" list does not hold yet.
void MergeWarnings(Json& summary, const std::vector<std::string>& warnings) {
  if (warnings.empty() || !summary.is_object()) return;
  Json& list = summary["warnings"];
  if (!list.is_array()) list = Json::array();
  for (const std::string& w : warnings)
    if (std::find(list.begin(), list.end(), Json(w)) == list.end()) list.push_back(w);
}
}  // namespace

Json TaskOutcomeToJson(const TaskOutcome& o) {
  return {{"ok", o.ok},
          {"error", o.error},
          {"file", o.artifact.file.string()},
          {"file_sha256", o.artifact.file_sha256},
          {"data_sha256", o.artifact.data_sha256},
          {"summary", o.summary},
          {"provenance", o.provenance},
          {"seconds", o.seconds},
          {"bad_inputs", o.bad_inputs}};
}

TaskOutcome TaskOutcomeFromJson(const Json& j, int index) {
  TaskOutcome o;
  o.index = index;
  o.ok = j.at("ok").get<bool>();
  o.error = j.at("error").get<std::string>();
  o.artifact.file = j.at("file").get<std::string>();
  o.artifact.file_sha256 = j.at("file_sha256").get<std::string>();
  o.artifact.data_sha256 = j.at("data_sha256").get<std::string>();
  o.summary = j.at("summary");
  o.provenance = j.at("provenance");
  o.seconds = j.at("seconds").get<double>();
  o.bad_inputs = j.value("bad_inputs", std::vector<std::string>{});
  return o;
}

Json InputArtifactToJson(const InputArtifact& a) {
  return {{"key", a.key},       {"stage", a.stage},     {"label", a.label},
          {"kind", a.kind},     {"version", a.version}, {"file", a.file.string()},
          {"params", a.params}, {"summary", a.summary}, {"file_sha256", a.file_sha256},
          {"data_sha256", a.data_sha256}};
}

InputArtifact InputArtifactFromJson(const Json& j) {
  InputArtifact a;
  a.key = j.at("key").get<std::string>();
  a.stage = j.at("stage").get<std::string>();
  a.label = j.at("label").get<std::string>();
  a.kind = j.at("kind").get<std::string>();
  a.version = j.at("version").get<int>();
  a.file = j.at("file").get<std::string>();
  a.params = j.at("params");
  a.summary = j.at("summary");
  a.file_sha256 = j.at("file_sha256").get<std::string>();
  a.data_sha256 = j.at("data_sha256").get<std::string>();
  return a;
}

namespace {
constexpr std::pair<EvaluationResult::Status, const char*> kEvaluationStatusNames[] = {
    {EvaluationResult::Status::kOk, "ok"},
    {EvaluationResult::Status::kFailed, "failed"},
    {EvaluationResult::Status::kInvalid, "invalid"}};
}  // namespace

Json EvaluationResultToJson(const EvaluationResult& r) {
  Json stages = Json::object();
  for (const auto& [stage, list] : r.stages) {
    Json arr = Json::array();
    for (const auto& a : list) arr.push_back(InputArtifactToJson(a));
    stages[stage] = arr;
  }
  std::string status;
  for (const auto& [s, name] : kEvaluationStatusNames)
    if (s == r.status) status = name;
  return {{"status", status}, {"error", r.error}, {"stages", stages}};
}

EvaluationResult EvaluationResultFromJson(const Json& j) {
  EvaluationResult r;
  const std::string status = j.at("status").get<std::string>();
  for (const auto& [s, name] : kEvaluationStatusNames)
    if (status == name) r.status = s;
  r.error = j.at("error").get<std::string>();
  for (auto it = j.at("stages").begin(); it != j.at("stages").end(); ++it)
    for (const auto& a : it.value()) r.stages[it.key()].push_back(InputArtifactFromJson(a));
  return r;
}

void Logger::Progress(double fraction) const {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", fraction);
  sink_("progress", buf);
}

TaskOutcome RunTaskJob(const TaskJob& job, const TaskLogSink& log, SubpipelineRunner* subpipelines) {
  TaskOutcome out;
  out.index = job.index;
  const auto start_wall = std::chrono::system_clock::now();
  const auto start = std::chrono::steady_clock::now();
  const double start_cpu = CpuSeconds();
  try {
    // The inputs as consumed: each file must be the recorded one (its digest), else the task
    // does not run and the scheduler recomputes the input.
    Json consumed = Json::object();
    std::string bad;
    for (const auto& [role, list] : job.inputs)
      for (const InputArtifact& a : list) {
        std::string found;
        try {
          found = FileSha256Hex(a.file, false);
        } catch (const std::exception& e) {
          found = std::string("unreadable: ") + e.what();
        }
        if (found != a.file_sha256) {
          out.bad_inputs.push_back(a.key);
          if (bad.empty())
            bad = "input " + role + " " + a.label + ": " + a.file.string() +
                  " is not the recorded artifact (file_sha256 recorded " + a.file_sha256.substr(0, 12) +
                  ", found " + found.substr(0, 12) + ")";
        }
        consumed[a.key] = a.data_sha256;
      }
    if (!bad.empty()) throw TaskError(bad);
    omp_set_num_threads(job.threads);
    // Every warning a task logs also goes into its summary ("warnings"), so that the report
    // and `mpdem show` carry it, not only the terminal. Progress reports are sent at most
    // every 0.2 s (they only feed the ETA).
    std::vector<std::string> warnings;
    auto last_progress = std::chrono::steady_clock::time_point{};
    Logger logger([&](const std::string& level, const std::string& message) {
      if (level == "warning") warnings.push_back(message);
      if (level == "progress") {
        const auto now = std::chrono::steady_clock::now();
        if (now - last_progress < std::chrono::milliseconds(200)) return;
        last_progress = now;
      }
      if (log) log(job, level, message);
    });
    ArtifactWriter artifact;
    StageContext ctx{job.params, job.inputs, job.threads, job.key, job.label, logger, artifact, subpipelines};
    Json summary = job.kind->Run(ctx);
    if (summary.is_null()) summary = Json::object();
    MergeWarnings(summary, warnings);
    const auto end_wall = std::chrono::system_clock::now();
    const double wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    char host[256] = {};
    gethostname(host, sizeof host - 1);
    Json provenance = {{"key", job.key},
                       {"stage", job.stage},
                       {"label", job.label},
                       {"kind", job.kind->name()},
                       {"version", job.kind->version()},
                       {"params", job.lock_params},
                       {"inputs", job.input_keys},
                       {"input_data_sha256", consumed},
                       {"code_version", CodeVersion()},
                       {"host", host},
                       {"pid", static_cast<long>(getpid())},
                       {"start", IsoTime(start_wall)},
                       {"end", IsoTime(end_wall)},
                       {"start_unix_s", std::chrono::duration<double>(start_wall.time_since_epoch()).count()},
                       {"end_unix_s", std::chrono::duration<double>(end_wall.time_since_epoch()).count()},
                       {"wall_seconds", wall_s},
                       {"cpu_seconds", CpuSeconds() - start_cpu},
                       {"threads", job.threads}};
    out.artifact = PublishArtifact(artifact, summary, provenance, job.cache_dir, job.key);
    out.summary = std::move(summary);
    out.provenance = std::move(provenance);
    out.ok = true;
  } catch (const std::exception& e) {
    out.ok = false;
    out.error = e.what();
  } catch (const H5::Exception& e) {
    out.ok = false;
    out.error = "HDF5 error in " + e.getFuncName() + ": " + e.getDetailMsg();
  } catch (...) {
    out.ok = false;
    out.error = "unknown exception";
  }
  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return out;
}

}  // namespace mpdem::engine
