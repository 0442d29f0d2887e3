// Manifest validation (every error names the manifest, the JSON path and why) and task
// expansion: sweeps, map and fan-in inputs, coordinate joins, --set, --stage.
#include <gtest/gtest.h>

#include <fstream>

#include "mpdem/engine/error.h"
#include "plan.h"
#include "test_stages.h"

namespace mpdem::engine {
namespace {

namespace fs = std::filesystem;

Plan Build(const std::string& text, const PlanOptions& options = {}) {
  return BuildPlanFromJson(testing::TestRegistry(), ParseJsonText(text, "pipelines/x.json"), "pipelines/x.json",
                           fs::temp_directory_path(), options);
}

// The UserError message for a manifest that must be rejected.
std::string Error(const std::string& text, const PlanOptions& options = {}) {
  try {
    Build(text, options);
  } catch (const UserError& e) {
    return e.what();
  }
  ADD_FAILURE() << "manifest accepted: " << text;
  return "";
}

#define EXPECT_CONTAINS(haystack, needle) \
  EXPECT_NE(std::string(haystack).find(needle), std::string::npos) << "in: " << (haystack)


TEST(ManifestErrors, InvalidJsonGivesLineAndColumn) {
  const std::string e = Error("{\n  \"stages\": {\n    \"a\": {\"kind\": \"util.sleep\",}\n  }\n}");
  EXPECT_CONTAINS(e, "pipelines/x.json:3:");
  EXPECT_CONTAINS(e, "invalid JSON");
  const std::string e2 = Error("{\"stages\": ");
  EXPECT_CONTAINS(e2, "pipelines/x.json:1:");
}

TEST(ManifestErrors, UnknownKindSuggestsNearest) {
  const std::string e = Error(R"({"stages": {"s": {"kind": "util.slep"}}})");
  EXPECT_CONTAINS(e, "pipelines/x.json: stages.s.kind: unknown stage kind 'util.slep'");
  EXPECT_CONTAINS(e, "did you mean 'util.sleep'?");
}

TEST(ManifestErrors, UnknownParameterSuggestsNearest) {
  const std::string e = Error(R"({"stages": {"p": {"kind": "test.params", "params": {"seed": 1, "los": "huber"}}}})");
  EXPECT_CONTAINS(e, "pipelines/x.json: stages.p.params.los: unknown parameter 'los'");
  EXPECT_CONTAINS(e, "did you mean 'loss'?");
}

TEST(ManifestErrors, UnknownKeys) {
  EXPECT_CONTAINS(Error(R"({"stages": {"s": {"kind": "util.sleep", "param": {}}}})"), "stages.s.param: unknown key (did you mean 'params'?)");
  EXPECT_CONTAINS(Error(R"({"stage": {}})"), "pipelines/x.json: stage: unknown key (did you mean 'stages'?)");
  EXPECT_CONTAINS(Error(R"({"pipeline": "x"})"), "pipelines/x.json: stages: missing");
}

TEST(ManifestErrors, WrongTypes) {
  EXPECT_CONTAINS(Error(R"({"stages": {"p": {"kind": "test.params", "params": {"seed": 1, "steps": "ten"}}}})"),
                  "stages.p.params.steps: expected an integer, got a string \"ten\"");
  EXPECT_CONTAINS(Error(R"({"stages": {"p": {"kind": "test.params", "params": {"seed": 1.5}}}})"),
                  "stages.p.params.seed: expected an integer, got a number 1.5");
  EXPECT_CONTAINS(Error(R"({"stages": {"p": {"kind": "test.params", "params": {"seed": 1, "hertz": 1}}}})"),
                  "stages.p.params.hertz: expected a boolean");
  EXPECT_CONTAINS(Error(R"({"stages": {"p": {"kind": "test.params", "params": {"seed": 1, "bounds": []}}}})"),
                  "stages.p.params.bounds: expected an object");
  EXPECT_CONTAINS(Error(R"({"stages": {"p": {"kind": "test.params", "params": {"seed": 1, "radius_m": null}}}})"),
                  "stages.p.params.radius_m: must not be null");
}

TEST(ManifestErrors, BoundsAndChoices) {
  EXPECT_CONTAINS(Error(R"({"stages": {"p": {"kind": "test.params", "params": {"seed": 1, "radius_m": 0}}}})"),
                  "stages.p.params.radius_m: value 0 is out of bounds: must be > 0");
  EXPECT_CONTAINS(Error(R"({"stages": {"p": {"kind": "test.params", "params": {"seed": 1, "steps": 1e4}}}})"),
                  "stages.p.params.steps: value 10000 is out of bounds: must be <= 1000");
  const std::string e = Error(R"({"stages": {"p": {"kind": "test.params", "params": {"seed": 1, "loss": "hubr"}}}})");
  EXPECT_CONTAINS(e, "stages.p.params.loss: 'hubr' is not one of: none, huber, soft_l1, cauchy (did you mean 'huber'?)");
}

TEST(ManifestErrors, RequiredNullableAndCheck) {
  EXPECT_CONTAINS(Error(R"({"stages": {"p": {"kind": "test.params"}}})"),
                  "stages.p.params: missing required parameter 'seed'");
  // nullable: null is fine; Check then names the offending parameter.
  EXPECT_CONTAINS(Error(R"({"stages": {"p": {"kind": "test.params", "params": {"seed": 1, "loss": "huber"}}}})"),
                  "pipelines/x.json: stages.p.params.loss_scale_N: is required when loss is not 'none'");
  EXPECT_CONTAINS(Error(R"({"stages": {"p": {"kind": "test.params", "params": {"seed": 1, "bounds": {"A": 1}}}}})"),
                  "stages.p.params.bounds.A: must be [lo, hi]");
  EXPECT_NO_THROW(Build(R"({"stages": {"p": {"kind": "test.params", "params": {"seed": 1, "loss": "huber", "loss_scale_N": 2}}}})"));
}

TEST(ManifestErrors, Inputs) {
  EXPECT_CONTAINS(Error(R"({"stages": {"src": {"kind": "test.source"}, "m": {"kind": "test.map", "inputs": {"curves": "scr"}}}})"),
                  "stages.m.inputs.curves: unknown input stage 'scr' (did you mean 'src'?)");
  EXPECT_CONTAINS(Error(R"({"stages": {"src": {"kind": "test.source"}, "m": {"kind": "test.map"}}})"),
                  "stages.m.inputs: missing required input role 'curves'");
  EXPECT_CONTAINS(Error(R"({"stages": {"src": {"kind": "test.source"}, "m": {"kind": "test.map", "inputs": {"curve": "src"}}}})"),
                  "stages.m.inputs.curve: unknown input role 'curve' of test.map (did you mean 'curves'?)");
  EXPECT_CONTAINS(Error(R"({"stages": {"a": {"kind": "util.sleep"}, "m": {"kind": "test.map", "inputs": {"curves": "a"}}}})"),
                  "stages.m.inputs.curves: stage 'a' is of kind util.sleep, but role 'curves' accepts test.source");
  EXPECT_CONTAINS(Error(R"({"stages": {"a": {"kind": "test.source"}, "b": {"kind": "test.source"},
                                       "m": {"kind": "test.map", "inputs": {"curves": ["a", "b"]}}}})"),
                  "stages.m.inputs.curves: role 'curves' takes exactly one stage (got 2)");
}

TEST(ManifestErrors, CycleIsListed) {
  const std::string e = Error(R"({"stages": {"a": {"kind": "util.sleep", "inputs": {"x": "c"}},
                                             "b": {"kind": "util.sleep", "inputs": {"x": "a"}},
                                             "c": {"kind": "util.sleep", "inputs": {"x": "b"}}}})");
  EXPECT_CONTAINS(e, "pipelines/x.json: stages: cycle: a -> c -> b -> a");
  EXPECT_CONTAINS(Error(R"({"stages": {"a": {"kind": "util.sleep", "inputs": {"self": "a"}}}})"), "cycle: a -> a");
}

TEST(ManifestErrors, Sweeps) {
  EXPECT_CONTAINS(Error(R"({"stages": {"s": {"kind": "util.sleep", "sweep": {}}}})"), "stages.s.sweep: empty sweep");
  EXPECT_CONTAINS(Error(R"({"stages": {"s": {"kind": "util.sleep", "sweep": {"value": []}}}})"),
                  "stages.s.sweep.value: empty sweep (no values)");
  EXPECT_CONTAINS(Error(R"({"stages": {"s": {"kind": "util.sleep", "sweep": {"valeu": [1]}}}})"),
                  "stages.s.sweep.valeu: unknown parameter 'valeu' of util.sleep (did you mean 'value'?)");
  EXPECT_CONTAINS(Error(R"({"stages": {"s": {"kind": "util.sleep", "sweep": {"milliseconds": [1, -2]}}}})"),
                  "stages.s.sweep.milliseconds[1]: value -2 is out of bounds: must be >= 0");
  EXPECT_CONTAINS(Error(R"({"stages": {"s": {"kind": "util.sleep", "sweep": {"value": [1, 1.0]}}}})"),
                  "stages.s.sweep.value[1]: duplicate sweep value");
  EXPECT_CONTAINS(Error(R"({"stages": {"s": {"kind": "util.sleep", "params": {"value": 1}, "sweep": {"value": [2]}}}})"),
                  "stages.s.sweep.value: also given in params");
}

TEST(ManifestErrors, SetAndStageOptions) {
  const char* m = R"({"stages": {"s": {"kind": "util.sleep"}}})";
  EXPECT_CONTAINS(Error(m, {{"s.milliseconds"}, {}}), "--set 's.milliseconds': expected STAGE.PARAM=VALUE");
  EXPECT_CONTAINS(Error(m, {{"milliseconds=3"}, {}}), "expected STAGE.PARAM=VALUE");
  EXPECT_CONTAINS(Error(m, {{"t.milliseconds=3"}, {}}), "--set 't.milliseconds=3': unknown stage 't' (did you mean 's'?)");
  EXPECT_CONTAINS(Error(m, {{"s.milisecond=3"}, {}}),
                  "stages.s.params.milisecond (from --set s.milisecond): unknown parameter 'milisecond' of util.sleep (did you mean 'milliseconds'?)");
  EXPECT_CONTAINS(Error(m, {{"s.milliseconds=-1"}, {}}), "(from --set s.milliseconds): value -1 is out of bounds");
  EXPECT_CONTAINS(Error(m, {{}, {"z"}}), "--stage 'z': unknown stage");
}

TEST(ManifestErrors, MissingFile) {
  const std::string e = Error(R"({"stages": {"p": {"kind": "test.params", "params": {"seed": 1, "file": "no/such.csv"}}}})");
  EXPECT_CONTAINS(e, "stages.p.params.file: file not found: ");
  EXPECT_CONTAINS(e, "no/such.csv");
}

TEST(ManifestErrors, DocumentsAManifestMustNotHold) {
  EXPECT_EQ(Error(R"({"stages": {"a": {"kind": "util.sleep"}, "a": {"kind": "util.fail"}}})"),
            "pipelines/x.json: stages.a: duplicate key (a key may appear once in an object)");
  EXPECT_EQ(Error(R"({"stages": {"a": {"kind": "util.sleep", "params": {"value": [1, {"b": 1, "b": 2}]}}}})"),
            "pipelines/x.json: stages.a.params.value[1].b: duplicate key (a key may appear once in an object)");
  EXPECT_EQ(Error(R"({"stages": {"a": {"kind": "util.sleep", "params": {"value": 1e999}}}})"),
            "pipelines/x.json: stages.a.params.value: number out of range (too large for a double)");
  EXPECT_EQ(Error(R"({"stages": {"a": {"kind": "util.sleep", "sweep": {"value": [0, 1e-320]}}}})"),
            "pipelines/x.json: stages.a.sweep.value[1]: number 1e-320 is subnormal (below 2.2e-308, the smallest "
            "normal double)");
  const std::string deep = std::string(R"({"stages": {"a": {"kind": "util.sleep", "params": {"value": )") +
                           std::string(100000, '[');
  EXPECT_CONTAINS(Error(deep), "pipelines/x.json: stages.a.params.value");
  EXPECT_CONTAINS(Error(deep), "nested deeper than 64 levels of arrays and objects (the limit)");
  std::string ok = std::string(R"({"stages": {"a": {"kind": "util.sleep", "params": {"value": )") + std::string(60, '[') +
                   std::string(60, ']') + "}}}}";
  EXPECT_EQ(Build(ok).tasks.size(), 1u);
  EXPECT_CONTAINS(Error(R"({"stages": {"a": {"kind": "util.sleep", "params": {"milliseconds": 18446744073709551615}}}})"),
                  "stages.a.params.milliseconds: value 18446744073709551615 does not fit a 64-bit signed integer");
  EXPECT_CONTAINS(Error(R"({"stages": {"a\u0000b": {"kind": "util.sleep"}}})"),
                  "stages.a\\x00b: stage names may not be empty");
  EXPECT_CONTAINS(Error(R"({"stages": {"a": {"kind": "util.sleep"}}})", {.sets = {"a.value=1e999"}}),
                  "--set 'a.value=1e999': (root): number out of range");
}

TEST(ManifestErrors, SweepSizeIsLimited) {
  std::string values;
  for (int i = 0; i < 400; ++i) {
    if (i) values += ',';
    values += std::to_string(i);
  }
  const std::string e = Error(R"({"stages": {"a": {"kind": "util.sleep", "sweep": {"value": [)" + values +
                              R"(], "milliseconds": [)" + values + "]}}}}");
  EXPECT_CONTAINS(e, "stages.a.sweep: the sweep gives 160000 tasks (400 x 400); a plan may hold at most 100000 tasks");
}

TEST(ManifestExpansion, DefaultsAndSetValues) {
  const Plan p = Build(R"({"stages": {"s": {"kind": "util.sleep", "params": {"value": "x"}}}})",
                       {{"s.milliseconds=5", "s.value=[1,2]"}, {}});
  ASSERT_EQ(p.tasks.size(), 1u);
  EXPECT_EQ(p.tasks[0].params["milliseconds"], 5);
  EXPECT_EQ(p.tasks[0].params["value"], Json::array({1, 2}));  // JSON value
  EXPECT_EQ(p.tasks[0].label, "s");
  // "not json" is a string, which a kObject parameter rejects with the --set origin.
  EXPECT_CONTAINS(Error(R"({"stages": {"s": {"kind": "util.sleep"}}})", {{"s.summary=not json"}, {}}),
                  "stages.s.params.summary (from --set s.summary): expected an object, got a string \"not json\"");
  EXPECT_EQ(Build(R"({"stages": {"s": {"kind": "util.sleep"}}})", {{"s.value=hello"}, {}}).tasks[0].params["value"], "hello");
}

TEST(ManifestExpansion, SweepIsACartesianProduct) {
  const Plan p = Build(R"({"stages": {"s": {"kind": "util.sleep", "sweep": {"value": ["a", "b", "c"], "milliseconds": [0, 1]}}}})");
  ASSERT_EQ(p.tasks.size(), 6u);
  std::set<std::string> labels, keys;
  for (const auto& t : p.tasks) {
    labels.insert(t.label);
    keys.insert(t.key);
  }
  EXPECT_EQ(keys.size(), 6u);
  EXPECT_TRUE(labels.count("s[milliseconds=1,value=b]"));
  // --set on a swept parameter replaces the sweep.
  const Plan q = Build(R"({"stages": {"s": {"kind": "util.sleep", "sweep": {"value": ["a", "b"]}}}})", {{"s.value=z"}, {}});
  ASSERT_EQ(q.tasks.size(), 1u);
  EXPECT_EQ(q.tasks[0].params["value"], "z");
}

TEST(ManifestExpansion, MapFanInAndCoordinateJoin) {
  const Plan p = Build(R"({"stages": {
      "pd": {"kind": "test.source", "sweep": {"case": ["uniaxial", "triaxial"]}},
      "res": {"kind": "test.source", "sweep": {"n": [12, 16, 20]}},
      "fit": {"kind": "test.fanin", "inputs": {"curves": "pd"}},
      "each": {"kind": "test.map", "inputs": {"curves": "pd"}},
      "grid": {"kind": "util.sleep", "inputs": {"a": "pd", "b": "res"}},
      "join": {"kind": "util.sleep", "inputs": {"a": "each", "b": "pd"}},
      "all": {"kind": "util.sleep", "inputs": {"x": ["pd", "res"]}}}})");
  std::map<std::string, std::vector<const Task*>> by_stage;
  for (const auto& t : p.tasks) by_stage[t.stage].push_back(&t);
  // Fan-in: one fit task with both PD tasks under "curves".
  ASSERT_EQ(by_stage["fit"].size(), 1u);
  EXPECT_EQ(by_stage["fit"][0]->inputs.at("curves").size(), 2u);
  EXPECT_TRUE(by_stage["fit"][0]->InputKeys(p.tasks)["curves"].is_array());
  // Map: one task per upstream task, inheriting its coordinates.
  ASSERT_EQ(by_stage["each"].size(), 2u);
  EXPECT_EQ(by_stage["each"][0]->label, "each[case=uniaxial]");
  EXPECT_EQ(by_stage["each"][1]->coords, Json({{"case", "triaxial"}}));
  EXPECT_TRUE(by_stage["each"][0]->InputKeys(p.tasks)["curves"].is_string());
  // Two map roles without shared coordinates: the product.
  EXPECT_EQ(by_stage["grid"].size(), 6u);
  // Two map roles sharing "case": joined, not multiplied.
  ASSERT_EQ(by_stage["join"].size(), 2u);
  for (const Task* t : by_stage["join"])
    EXPECT_EQ(p.tasks[t->inputs.at("a")[0]].coords["case"], p.tasks[t->inputs.at("b")[0]].coords["case"]);
  // A list under a wildcard role fans in every task of every listed stage.
  ASSERT_EQ(by_stage["all"].size(), 1u);
  EXPECT_EQ(by_stage["all"][0]->inputs.at("x").size(), 5u);
  // Topological order: every input comes earlier.
  for (std::size_t i = 0; i < p.tasks.size(); ++i)
    for (int d : p.tasks[i].deps) EXPECT_LT(static_cast<std::size_t>(d), i);
}

TEST(ManifestExpansion, StageSelectionTakesDependencies) {
  const char* m = R"({"stages": {"a": {"kind": "util.sleep"}, "b": {"kind": "util.sleep", "inputs": {"x": "a"}},
                                 "c": {"kind": "util.sleep", "inputs": {"x": "b"}}, "d": {"kind": "util.sleep"}}})";
  const Plan p = Build(m, {{}, {"b"}});
  std::set<std::string> stages;
  for (const auto& t : p.tasks) stages.insert(t.stage);
  EXPECT_EQ(stages, (std::set<std::string>{"a", "b"}));
  EXPECT_EQ(Build(m).tasks.size(), 4u);
}

TEST(ManifestExpansion, FileParamsResolveAgainstTheManifestDirectory) {
  const fs::path dir = testing::FreshDir("manifest-file");
  fs::create_directories(dir / "pipelines" / "data");
  { std::ofstream(dir / "pipelines" / "data" / "c.csv") << "case,step\n"; }
  { std::ofstream(dir / "pipelines" / "m.json") << R"({"stages": {"p": {"kind": "test.params", "params": {"seed": 1, "file": "data/c.csv"}}}})"; }
  const Plan p = BuildPlan(testing::TestRegistry(), dir / "pipelines" / "m.json", {});
  EXPECT_EQ(p.tasks[0].params["file"], (dir / "pipelines" / "data" / "c.csv").string());
  EXPECT_EQ(p.tasks[0].lock_params["file"]["path"], (dir / "pipelines" / "data" / "c.csv").string());
  EXPECT_EQ(p.tasks[0].lock_params["file"]["sha256"].get<std::string>().size(), 64u);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace mpdem::engine
