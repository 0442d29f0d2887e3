// Diagnostic stage kinds used by the engine's tests and benchmarks:
//   util.sleep  sleeps `milliseconds`, returns {"value": value} (+ the `summary` object's
//               entries); optionally writes a point set of `points` points
//   util.fail   fails with `message`
//   util.crash  kills its own process (abort or segfault)
//   util.scan   evaluates a sub-pipeline at listed points, then refines the best one along
//               one variable (a small pattern search): the engine's sub-pipeline API at work
// They accept inputs under any role (role "*"): a single stage name maps task by task, a
// list fans in; the inputs only order the graph, and their keys enter the task key as usual.
#include <cmath>
#include <csignal>
#include <cstdlib>
#include <optional>
#include <thread>

#include "engine_stages.h"
#include "mpdem/engine/cli.h"
#include "mpdem/engine/error.h"
#include "mpdem/engine/param_table.h"

namespace mpdem::engine {

namespace {

InputSpec AnyRole() {
  InputSpec in;
  in.role = "*";
  in.required = false;
  in.many = true;
  in.doc = "any role name; a stage name maps task by task, a list fans in";
  return in;
}

struct SleepParams {
  std::int64_t milliseconds = 0;
  Json value = nullptr;
  Json summary = Json::object();
  std::int64_t points = 0;
  std::optional<std::string> file;
};

const ParamTable<SleepParams>& SleepTable() {
  using O = SleepParams;
  static const auto* table = &(*new ParamTable<O>)
      .Add("milliseconds", &O::milliseconds, {.unit = "ms", .minimum = 0.0, .maximum = 3.6e6, .doc = "how long to sleep"})
      .Add("value", &O::value,
           {.doc = "any JSON value, echoed in the summary (distinguishes tasks of a sweep)", .type = ParamType::kAny,
            .nullable = true})
      .Add("summary", &O::summary,
           {.doc = "extra summary entries, merged in (e.g. \"parameters\" to test lock headlines)",
            .type = ParamType::kObject})
      .Add("points", &O::points,
           {.unit = "1", .minimum = 0.0, .maximum = 1e7,
            .doc = "if > 0, write a point set of this many points (to test XDMF export)"})
      .Add("file", &O::file,
           {.doc = "optional file; its content hash enters the key (to test file parameters)", .type = ParamType::kFile});
  return *table;
}

struct FailParams {
  std::string message = "util.fail: failing on purpose";
};

const ParamTable<FailParams>& FailTable() {
  static const auto* table =
      &(*new ParamTable<FailParams>).Add("message", &FailParams::message, {.doc = "the error message the task fails with"});
  return *table;
}

struct CrashParams {
  std::string mode = "abort";
};

const ParamTable<CrashParams>& CrashTable() {
  static const auto* table = &(*new ParamTable<CrashParams>)
      .Add("mode", &CrashParams::mode, {.choices = {"abort", "segfault"}, .doc = "abort: SIGABRT; segfault: SIGSEGV"});
  return *table;
}

struct ScanParams {
  Json pipeline = Json::object();
  Json points = Json::array();
  std::string objective;
  Json refine = nullptr;
};

const ParamTable<ScanParams>& ScanTable() {
  using O = ScanParams;
  static const auto* table = &(*new ParamTable<O>)
      .Add("pipeline", &O::pipeline,
           {.doc = "the sub-pipeline: {\"stages\": {...}} as in a manifest, with \"${VAR}\" placeholders",
            .required = true, .type = ParamType::kObject})
      .Add("points", &O::points,
           {.doc = "the evaluations to run first, in parallel: [{VAR: value, ...}, ...]", .required = true,
            .type = ParamType::kArray})
      .Add("objective", &O::objective,
           {.doc = "STAGE.MEMBER: the number to minimise, a summary member of a sub-pipeline stage's task",
            .required = true})
      .Add("refine", &O::refine,
           {.doc = "null, or {\"variable\": VAR, \"step\": h, \"rounds\": n}: n rounds evaluating the best "
                   "point with VAR -/+ h / 2^round",
            .type = ParamType::kObject, .nullable = true});
  return *table;
}

class ScanStage final : public StageKind {
 public:
  std::string name() const override { return "util.scan"; }
  int version() const override { return 1; }
  std::string doc() const override {
    return "Evaluates a sub-pipeline at `points` (in parallel), then `refine` rounds around the best point, and "
           "returns every evaluation's objective (or, for a failed point, its error) and the best one; for engine tests of "
           "sub-pipelines.";
  }
  std::vector<ParamSpec> params() const override { return ScanTable().Specs(); }
  std::vector<InputSpec> inputs() const override { return {}; }
  std::optional<std::string> Check(const Json& params) const override {
    const ScanParams p = ScanTable().Read(params);
    if (p.points.empty()) return "points: at least one point";
    for (std::size_t i = 0; i < p.points.size(); ++i)
      if (!p.points[i].is_object())
        return "points[" + std::to_string(i) + "]: expected an object {VAR: value}, got " + p.points[i].dump();
    const auto dot = p.objective.find('.');
    if (dot == std::string::npos || dot == 0 || dot + 1 == p.objective.size())
      return "objective: expected STAGE.MEMBER, got " + Quoted(p.objective);
    if (!p.pipeline.contains("stages") || !p.pipeline["stages"].is_object() ||
        !p.pipeline["stages"].contains(p.objective.substr(0, dot)))
      return "objective: no stage " + Quoted(p.objective.substr(0, dot)) + " in the pipeline";
    if (p.refine.is_null()) return std::nullopt;
    for (auto it = p.refine.begin(); it != p.refine.end(); ++it)
      if (it.key() != "variable" && it.key() != "step" && it.key() != "rounds")
        return "refine." + it.key() + ": unknown key (allowed: variable, step, rounds)";
    if (!p.refine.contains("variable") || !p.refine["variable"].is_string())
      return "refine.variable: expected the name of a placeholder";
    const std::string var = p.refine["variable"];
    for (std::size_t i = 0; i < p.points.size(); ++i)
      if (!p.points[i].contains(var) || !p.points[i][var].is_number())
        return "points[" + std::to_string(i) + "]: needs a number for the refined variable " + var;
    if (!p.refine.contains("step") || !p.refine["step"].is_number() || !(p.refine["step"].get<double>() > 0))
      return "refine.step: expected a number > 0";
    if (!p.refine.contains("rounds") || !p.refine["rounds"].is_number_integer() || p.refine["rounds"] < 1 ||
        p.refine["rounds"] > 30)
      return "refine.rounds: expected an integer in [1, 30]";
    return std::nullopt;
  }
  std::vector<SubpipelineDecl> Subpipelines(const Json& params) const override {
    const ScanParams p = ScanTable().Read(params);
    return {{"pipeline", p.pipeline, std::vector<Json>(p.points.begin(), p.points.end())}};
  }
  Json Run(StageContext& ctx) const override {
    const ScanParams p = ScanTable().Read(ctx.params);
    const auto dot = p.objective.find('.');
    const std::string stage = p.objective.substr(0, dot), member = p.objective.substr(dot + 1);
    Json points = Json::array();
    std::vector<double> objective;
    std::vector<std::int64_t> ok;
    std::optional<std::size_t> best;
    // Evaluations in the order asked for; the best is the first of the smallest objective, so
    // the result depends on neither the thread count nor the order evaluations finished in.
    auto evaluate = [&](const std::vector<Json>& batch) {
      const std::vector<EvaluationResult> results = ctx.Evaluate(p.pipeline, batch);
      for (std::size_t i = 0; i < batch.size(); ++i) {
        const EvaluationResult& r = results[i];
        Json point = {{"values", batch[i]}};
        std::optional<double> value;
        std::string error = r.error;
        if (r.ok()) {
          const InputArtifact* task = r.Task(stage);
          const Json* v = task && task->summary.contains(member) ? &task->summary[member] : nullptr;
          if (v && v->is_number())
            value = v->get<double>();
          else
            error = p.objective + " is not a number in the evaluation's summary";
          Json keys = Json::object();
          for (const auto& [name, list] : r.stages)
            for (const auto& a : list) keys[name] = a.key;
          point["keys"] = keys;
        }
        point["status"] = !r.ok() ? (r.status == EvaluationResult::Status::kInvalid ? "invalid" : "failed")
                          : value ? "ok"
                                  : "failed";
        if (value)
          point["objective"] = *value;
        else
          point["error"] = error;
        if (value && (!best || *value < objective[*best])) best = objective.size();
        objective.push_back(value ? *value : std::nan(""));
        ok.push_back(value ? 1 : 0);
        points.push_back(point);
      }
    };
    evaluate(std::vector<Json>(p.points.begin(), p.points.end()));
    if (!p.refine.is_null()) {
      const std::string var = p.refine["variable"];
      double step = p.refine["step"];
      for (int round = 0; round < p.refine["rounds"].get<int>() && best; ++round, step /= 2) {
        Json lower = points[*best]["values"], upper = lower;
        lower[var] = lower[var].get<double>() - step;
        upper[var] = upper[var].get<double>() + step;
        evaluate({lower, upper});
      }
    }
    ctx.artifact.WriteDoubles("objective", objective);
    ctx.artifact.WriteInts("ok", ok);
    std::int64_t failed = 0;
    for (auto x : ok) failed += 1 - x;
    return {{"evaluations", points.size()},
            {"failed", failed},
            {"best", best ? Json{{"values", points[*best]["values"]}, {"objective", objective[*best]}} : Json(nullptr)},
            {"points", points}};
  }
};

std::vector<std::int64_t> InputCount(const StageContext& ctx) {
  std::int64_t n = 0;
  for (const auto& [role, list] : ctx.inputs) n += static_cast<std::int64_t>(list.size());
  return {n};
}

class SleepStage final : public StageKind {
 public:
  std::string name() const override { return "util.sleep"; }
  int version() const override { return 1; }
  std::string doc() const override {
    return "Sleeps for `milliseconds` and returns {\"value\": value}; for engine tests and benchmarks.";
  }
  std::vector<ParamSpec> params() const override { return SleepTable().Specs(); }
  std::vector<InputSpec> inputs() const override { return {AnyRole()}; }
  Json Run(StageContext& ctx) const override {
    const SleepParams p = SleepTable().Read(ctx.params);
    const std::int64_t ms = p.milliseconds;
    if (ms > 0) std::this_thread::sleep_for(std::chrono::milliseconds(ms));
    const std::vector<double> slept{static_cast<double>(ms) * 1e-3};
    ctx.artifact.WriteDoubles("slept_s", slept);
    ctx.artifact.WriteInts("input_count", InputCount(ctx));
    if (const std::int64_t n = p.points; n > 0) {
      // Points on a helix with their index as a scalar field and the tangent as a vector.
      std::vector<double> xyz, tangent, index;
      for (std::int64_t i = 0; i < n; ++i) {
        const double t = 0.1 * static_cast<double>(i);
        xyz.insert(xyz.end(), {std::cos(t), std::sin(t), 0.01 * t});
        tangent.insert(tangent.end(), {-std::sin(t), std::cos(t), 0.01});
        index.push_back(static_cast<double>(i));
      }
      const auto un = static_cast<std::size_t>(n);
      ctx.artifact.WriteDoubles("points/position_m", xyz, {un, 3});
      ctx.artifact.WriteDoubles("points/tangent", tangent, {un, 3});
      ctx.artifact.WriteDoubles("points/index", index, {un});
      ctx.artifact.DeclarePointSet({"helix", "points/position_m", {"points/index", "points/tangent"}, 0.0});
    }
    Json summary = p.summary;
    summary["value"] = p.value;
    return summary;
  }
};

class FailStage final : public StageKind {
 public:
  std::string name() const override { return "util.fail"; }
  int version() const override { return 1; }
  std::string doc() const override { return "Fails with `message` (a task error); for engine tests."; }
  std::vector<ParamSpec> params() const override { return FailTable().Specs(); }
  std::vector<InputSpec> inputs() const override { return {AnyRole()}; }
  Json Run(StageContext& ctx) const override {
    throw TaskError(FailTable().Read(ctx.params).message);
  }
};

class CrashStage final : public StageKind {
 public:
  std::string name() const override { return "util.crash"; }
  int version() const override { return 1; }
  std::string doc() const override {
    return "Kills its own process (abort or segmentation fault); tests crash isolation.";
  }
  std::vector<ParamSpec> params() const override { return CrashTable().Specs(); }
  std::vector<InputSpec> inputs() const override { return {AnyRole()}; }
  Json Run(StageContext& ctx) const override {
    if (CrashTable().Read(ctx.params).mode == "segfault") std::raise(SIGSEGV);
    std::abort();
  }
};

}  // namespace

void RegisterEngineStages(Registry& registry, BenchRegistry& benches) {
  registry.Register(std::make_unique<SleepStage>());
  registry.Register(std::make_unique<FailStage>());
  registry.Register(std::make_unique<CrashStage>());
  registry.Register(std::make_unique<ScanStage>());
  RegisterEngineBench(registry, benches);
}

}  // namespace mpdem::engine
