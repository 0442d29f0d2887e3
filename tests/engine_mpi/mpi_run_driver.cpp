// Test harness for the MPI executor: the scheduler + cache + executor path of `mpdem run`
// (BuildPlan -> Cache -> RunPlan) with --executor local|mpi, printing one JSON object
// {"status", "tasks": [{"label", "key", "status", "data_sha256", "error"}]} on stdout.
// It exercises exactly the seam `mpdem run` uses (MpiRunSupport), independent of how the
// run command prints; the CLI-level test (mpi_cli_test.sh) runs the real executable. The
// stage kind driver.versioned stands in for ranks of different builds (see below).
#include <CLI/CLI.hpp>
#include <cstdlib>
#include <iostream>
#include <memory>
#include <string>

#include "cache.h"
#include "mpdem/calibrate/register.h"
#include "mpdem/engine/cli.h"
#include "mpdem/engine/error.h"
#include "mpdem/validate/register.h"
#include "mpi_executor.h"
#include "plan.h"
#include "scheduler.h"

using namespace mpdem::engine;

namespace {

// `driver.versioned`: a trivial kind whose version on worker ranks is DRIVER_WORKER_STAGE_VERSION
// (default 1, as on rank 0; 0: not registered on workers), so that a job can stand in for ranks
// built from different versions.
class VersionedStage final : public StageKind {
 public:
  explicit VersionedStage(int version) : version_(version) {}
  std::string name() const override { return "driver.versioned"; }
  int version() const override { return version_; }
  std::string doc() const override { return "Test stage of the MPI driver; writes nothing."; }
  std::vector<ParamSpec> params() const override { return {}; }
  std::vector<InputSpec> inputs() const override { return {}; }
  Json Run(StageContext&) const override { return Json{{"version", version_}}; }

 private:
  int version_;
};

int StageVersionOfThisRank() {
  const char* rank = std::getenv("OMPI_COMM_WORLD_RANK");
  const char* wanted = std::getenv("DRIVER_WORKER_STAGE_VERSION");
  if (rank == nullptr || std::string(rank) == "0" || wanted == nullptr) return 1;
  return std::atoi(wanted);
}

}  // namespace

int main(int argc, char** argv) {
  Registry registry;
  BenchRegistry benches;
  RegisterEngineStages(registry, benches);
  mpdem::calibrate::RegisterCalibrateStages(registry, benches);
  mpdem::validate::RegisterValidateStages(registry, benches);
  if (const int version = StageVersionOfThisRank(); version > 0)
    registry.Register(std::make_unique<VersionedStage>(version));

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
    ro.registry = &registry;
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
