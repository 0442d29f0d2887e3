// Test harness for the MPI executor: the scheduler + cache + executor path of `mpdem run`
// (BuildPlan -> Cache -> RunPlan) with --executor local|mpi, printing one JSON object
// {"status", "tasks": [{"label", "key", "status", "data_sha256", "error"}]} on stdout.
// It exercises exactly the seam `mpdem run` uses (MpiRunSupport), independent of how the
// run command prints; the CLI-level test (mpi_cli_test.sh) runs the real executable.
#include <CLI/CLI.hpp>
#include <iostream>

#include "cache.h"
#include "mpdem/calibrate/register.h"
#include "mpdem/engine/cli.h"
#include "mpdem/engine/error.h"
#include "mpdem/validate/register.h"
#include "mpi_executor.h"
#include "plan.h"
#include "scheduler.h"

using namespace mpdem::engine;

int main(int argc, char** argv) {
  Registry registry;
  BenchRegistry benches;
  RegisterEngineStages(registry, benches);
  mpdem::calibrate::RegisterCalibrateStages(registry, benches);
  mpdem::validate::RegisterValidateStages(registry, benches);

  CLI::App app{"MPI executor test driver"};
  std::string manifest, cache_dir;
  int jobs = 1, threads = 1;
  MpiRunSupport mpi;
  app.add_option("manifest", manifest)->required();
  app.add_option("--cache", cache_dir)->required();
  app.add_option("-j", jobs);
  app.add_option("--threads-per-task", threads);
  mpi.AddOptions(&app);
  CLI11_PARSE(app, argc, argv);
  try {
    if (auto st = mpi.StartOrServe(registry)) return *st;
    const Plan plan = BuildPlan(registry, manifest, {});
    Cache cache(cache_dir, true);
    LocalExecutorOptions eo;
    eo.slots = jobs;
    auto executor = mpi.active() ? mpi.MakeExecutor(0.0, nullptr) : MakeLocalExecutor(eo);
    RunOptions ro;
    ro.threads_per_task = threads;
    const RunResult r = RunPlan(plan, cache, *executor, ro, nullptr);
    executor.reset();
    Json tasks = Json::array();
    for (std::size_t i = 0; i < plan.tasks.size(); ++i)
      tasks.push_back({{"label", plan.tasks[i].label},
                       {"key", plan.tasks[i].key},
                       {"status", r.tasks[i].status},
                       {"data_sha256", r.tasks[i].record.data_sha256},
                       {"host_pid", r.tasks[i].record.provenance.value("pid", -1L)},
                       {"error", r.tasks[i].error}});
    std::cout << Json{{"status", r.status},
                      {"scheduler_pid", static_cast<long>(getpid())},
                      {"tasks", tasks}}
                     .dump(1)
              << "\n";
    return r.status == "ok" ? 0 : 1;
  } catch (const mpdem::UserError& e) {
    std::cerr << "driver: " << e.what() << "\n";
    return 2;
  }
}
