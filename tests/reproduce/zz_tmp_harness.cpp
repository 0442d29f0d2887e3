// TEMPORARY (not in the tree): RunCli plus the commands of engine2, to test before wiring.
#include <iostream>
#include "cli_common.h"
#include "drift.h"
#include "mpdem/calibrate/register.h"
#include "mpdem/engine/cli.h"
#include "mpdem/engine/error.h"
#include "mpdem/validate/register.h"
#include "report_files.h"
#include "reproduce.h"
#include "mpi_executor.h"
using namespace mpdem::engine;
int main(int argc, char** argv) {
  if (argc > 3 && std::string(argv[1]) == "bench" && std::string(argv[2]) == "engine") {
    std::vector<std::string> a(argv + 3, argv + argc); return RunMpiEngineBench(a, std::cout); }
  Registry registry; BenchRegistry benches;
  RegisterEngineStages(registry, benches);
  mpdem::calibrate::RegisterCalibrateStages(registry, benches);
  mpdem::validate::RegisterValidateStages(registry, benches);
  CLI::App app{"h", "mpdem"}; app.require_subcommand(1);
  CommandTable table;
  AddRunCommands(app, registry, table); AddInspectCommands(app, registry, table); AddMaintainCommands(app, table);
  AddReproduceCommand(app, registry, table); AddDriftCommand(app, registry, table); AddReportCommand(app, registry, table);
  try { app.parse(argc, argv); } catch (const CLI::ParseError& e) { int c = app.exit(e); return c == 0 ? 0 : 2; }
  try { for (auto& [sub, action] : table.commands) if (sub->parsed()) return action(); }
  catch (const mpdem::UserError& e) { std::cerr << "mpdem: " << e.what() << "\n"; return 2; }
  catch (const std::exception& e) { std::cerr << "mpdem: error: " << e.what() << "\n"; return 1; }
  return 2;
}
