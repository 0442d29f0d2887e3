// Sub-pipeline evaluations (docs/design.md §7.8): placeholder substitution and its errors, the
// keys of an evaluation's tasks (those of the same stage in a manifest), and util.scan run by
// the scheduler: results in the order asked for whatever order the evaluations finish in,
// the parent's data the same at every -j, nested evaluations, a failed evaluation as a failed
// point, and a task that asks outside a scheduler.
#include <gtest/gtest.h>

#include "cache.h"
#include "executor.h"
#include "plan.h"
#include "scheduler.h"
#include "test_stages.h"

namespace mpdem::engine {
namespace {

namespace fs = std::filesystem;

std::string ErrorOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const UserError& e) {
    return e.what();
  }
  return "";
}

TEST(Subpipelines, SubstitutesWholeValues) {
  const Json fragment = {{"stages", {{"a", {{"kind", "util.sleep"}, {"params", {{"value", "${v}"}, {"summary", "${s}"}}}}}}}};
  const Json out = SubstituteFragment(fragment, {{"v", 2.5}, {"s", {{"k", "text ${not a placeholder"}}}});
  EXPECT_EQ(out["stages"]["a"]["params"]["value"], 2.5);
  EXPECT_EQ(out["stages"]["a"]["params"]["summary"]["k"], "text ${not a placeholder");  // values are not scanned
  const Json nested = SubstituteFragment({{"stages", {{"a", {{"params", {{"value", "$${inner}"}}}}}}}}, Json::object());
  EXPECT_EQ(nested["stages"]["a"]["params"]["value"], "${inner}");
}

TEST(Subpipelines, SubstitutionErrorsNameThePath) {
  const Json fragment = {{"stages", {{"a", {{"kind", "util.sleep"}, {"params", {{"value", "${v}"}}}}}}}};
  EXPECT_EQ(ErrorOf([&] { SubstituteFragment(fragment, Json::object()); }),
            "stages.a.params.value: placeholder ${v} has no value (the evaluation gives none)");
  EXPECT_EQ(ErrorOf([&] { SubstituteFragment(fragment, {{"v", 1}, {"w", 2}}); }),
            "(values): value w given, but the fragment has no placeholder ${w}");
  EXPECT_EQ(ErrorOf([&] { SubstituteFragment(fragment, {{"v", 1}, {"9x", 2}}); }),
            "(values): '9x' is not a placeholder name ([A-Za-z_][A-Za-z0-9_]*)");
  Json partial = fragment;
  partial["stages"]["a"]["params"]["value"] = "v=${v}";
  EXPECT_EQ(ErrorOf([&] { SubstituteFragment(partial, {{"v", 1}}); }),
            "stages.a.params.value: 'v=${v}': a placeholder stands for a whole value, written \"${VAR}\"");
  Json in_name = fragment;
  in_name["stages"]["${v}"] = in_name["stages"]["a"];
  EXPECT_NE(ErrorOf([&] { SubstituteFragment(in_name, {{"v", 1}}); }).find("placeholders stand for values, not for names"),
            std::string::npos);
}

TEST(Subpipelines, EvaluationKeysAreManifestKeys) {
  const Json fragment = {{"stages",
                          {{"a", {{"kind", "util.sleep"}, {"params", {{"value", "${v}"}}}}},
                           {"b", {{"kind", "util.sleep"}, {"inputs", {{"in", "a"}}}}}}}};
  const Plan sub = PlanEvaluation(testing::TestRegistry(), fragment, {{"v", 7}}, "m.json", "stages.s.params.p", "", ".");
  const Json manifest = {{"stages",
                          {{"a", {{"kind", "util.sleep"}, {"params", {{"value", 7}}}}},
                           {"b", {{"kind", "util.sleep"}, {"inputs", {{"in", "a"}}}}}}}};
  const Plan top = BuildPlanFromJson(testing::TestRegistry(), manifest, "m.json", ".", {});
  ASSERT_EQ(sub.tasks.size(), 2u);
  for (std::size_t i = 0; i < 2; ++i) EXPECT_EQ(sub.tasks[i].key, top.tasks[i].key) << top.tasks[i].label;
  // An error inside the fragment names the fragment's JSON path in its manifest and the note.
  Json bad = fragment;
  bad["stages"]["a"]["params"]["valeu"] = 1;
  EXPECT_EQ(ErrorOf([&] {
              PlanEvaluation(testing::TestRegistry(), bad, {{"v", 7}}, "m.json", "stages.s.params.p", "evaluation 3", ".");
            }),
            "m.json: stages.s.params.p.stages.a.params.valeu: unknown parameter 'valeu' of util.sleep (did you mean "
            "'value'?) (evaluation 3)");
}

// util.scan over points whose evaluations finish in the reverse order of the points (the
// first sleeps longest); `nested` evaluates a scan (`inner`) that evaluates its own fragment,
// whose placeholder is written "$${y}" so that it is left for the inner scan.
Json ScanManifest() {
  const Json leaf = {{"stages", {{"a", {{"kind", "util.sleep"}, {"params", {{"value", "$${y}"}}}}}}}};
  const Json fragment = {
      {"stages",
       {{"a", {{"kind", "util.sleep"}, {"params", {{"value", "${x}"}, {"milliseconds", "${ms}"}}}}},
        {"f", {{"kind", "${k}"}, {"inputs", {{"in", "a"}}}}},
        {"b", {{"kind", "util.sleep"}, {"inputs", {{"in", "f"}}}, {"params", {{"value", "${x}"}}}}}}}};
  const Json points = Json::array({{{"x", 3}, {"ms", 150}, {"k", "util.sleep"}},
                                   {{"x", 2}, {"ms", 80}, {"k", "util.fail"}},
                                   {{"x", 1}, {"ms", 0}, {"k", "util.sleep"}}});
  return {{"stages",
           {{"scan",
             {{"kind", "util.scan"},
              {"params", {{"pipeline", fragment}, {"points", points}, {"objective", "b.value"}}}}},
            {"nested",
             {{"kind", "util.scan"},
              {"params",
               {{"pipeline",
                 {{"stages",
                   {{"inner",
                     {{"kind", "util.scan"},
                      {"params", {{"pipeline", leaf}, {"points", {{{"y", "${z}"}}}}, {"objective", "a.value"}}}}}}}}},
                {"points", Json::array({{{"z", 5}}, {{"z", 6}}})},
                {"objective", "inner.failed"}}}}}}}};
}

TEST(Subpipelines, ScanResultsDoNotDependOnJobsOrCompletionOrder) {
  const fs::path root = testing::FreshDir("subpipelines");
  std::string scan_data, nested_data;
  for (int jobs : {1, 2, 4}) {
    // (append rather than "j" + to_string(): GCC 12 gives a false -Wrestrict on the latter)
    const fs::path dir = root / std::string("j").append(std::to_string(jobs));
    const Plan plan = BuildPlanFromJson(testing::TestRegistry(), ScanManifest(), "scan.json", dir, {});
    Cache cache(dir, true);
    auto executor = MakeLocalExecutor({jobs, 0.0, nullptr});
    RunOptions options;
    options.registry = &testing::TestRegistry();
    const RunResult r = RunPlan(plan, cache, *executor, options, nullptr);
    ASSERT_EQ(r.status, "ok") << "-j " << jobs;
    ASSERT_EQ(plan.tasks[0].stage, "nested");  // stages in name order
    const TaskRunStatus &nested = r.tasks[0], &scan = r.tasks[1];
    const Json& summary = scan.record.summary;
    ASSERT_EQ(summary["points"].size(), 3u);
    EXPECT_EQ(summary["points"][0]["values"]["x"], 3);  // the order asked for
    EXPECT_EQ(summary["points"][0]["objective"], 3.0);
    EXPECT_EQ(summary["points"][1]["status"], "failed");
    EXPECT_EQ(summary["points"][1]["error"], "scan/e1/f failed: util.fail: failing on purpose");
    EXPECT_EQ(summary["best"]["objective"], 1.0);
    // Nested: the inner scans' own evaluations are children of the children.
    int grandchildren = 0;
    for (const auto& c : r.children) grandchildren += c.parent_label.rfind("nested/", 0) == 0;
    EXPECT_EQ(grandchildren, 2) << "-j " << jobs;
    EXPECT_EQ(nested.record.summary["best"]["objective"], 0.0);  // no inner evaluation failed
    EXPECT_EQ(nested.record.summary["failed"], 0);
    if (jobs == 1) {
      scan_data = scan.record.data_sha256;
      nested_data = nested.record.data_sha256;
    }
    EXPECT_EQ(scan.record.data_sha256, scan_data) << "-j " << jobs;
    EXPECT_EQ(nested.record.data_sha256, nested_data) << "-j " << jobs;
    // The rerun takes the parents from the cache and lists their children from the index.
    const RunResult again = RunPlan(plan, cache, *executor, options, nullptr);
    EXPECT_EQ(again.tasks[0].status, "cached");
    EXPECT_EQ(again.tasks[1].status, "cached");
    // Computed children are cached now, failed ones recorded as failed, skipped ones (never
    // run) missing.
    ASSERT_EQ(again.children.size(), r.children.size());
    const std::map<std::string, std::string> now = {{"computed", "cached"}, {"failed", "failed"}, {"skipped", "missing"}};
    for (std::size_t i = 0; i < r.children.size(); ++i) {
      EXPECT_EQ(again.children[i].record.label, r.children[i].record.label);
      EXPECT_EQ(again.children[i].status, now.at(r.children[i].status)) << r.children[i].record.label;
    }
  }
  fs::remove_all(root);
}

TEST(Subpipelines, OutsideASchedulerATaskCannotEvaluate) {
  const fs::path root = testing::FreshDir("subpipelines-alone");
  const Plan plan = BuildPlanFromJson(testing::TestRegistry(), ScanManifest(), "scan.json", root, {});
  const Task& t = plan.tasks[1];
  ASSERT_EQ(t.stage, "scan");
  TaskJob job;
  job.kind = t.stage_kind;
  job.key = t.key;
  job.label = t.label;
  job.params = t.params;
  job.cache_dir = root;
  const TaskOutcome o = RunTaskJob(job, nullptr);
  EXPECT_FALSE(o.ok);
  EXPECT_EQ(o.error, "scan: sub-pipelines cannot run here (no scheduler)");
  fs::remove_all(root);
}

}  // namespace
}  // namespace mpdem::engine
