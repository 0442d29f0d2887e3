// RunCli: the `mpdem` command line (docs/cli.md). Subcommands live in cli_run.cpp,
// cli_inspect.cpp and cli_maintain.cpp; `bench` dispatches to the BenchRegistry.
#include "mpdem/engine/cli.h"

#include <sched.h>
#include <unistd.h>

#include <algorithm>
#include <cstdlib>
#include <iostream>

#include "cli_common.h"
#include "drift.h"
#include "mpdem/engine/error.h"
#include "report_files.h"
#include "reproduce.h"

namespace mpdem::engine {

namespace fs = std::filesystem;

fs::path ResolveCacheDir(const std::string& option) {
  if (!option.empty()) return option;
  if (const char* env = std::getenv("MPDEM_CACHE"); env && *env) return env;
  return ".mpdem";
}

void AddCacheOption(CLI::App* sub, std::string& cache) {
  sub->add_option("--cache", cache, "cache directory (default: $MPDEM_CACHE, else .mpdem/ here)")
      ->check([](const std::string& dir) { return dir.empty() ? std::string("an empty path is not a cache directory") : std::string(); });
}

int AvailableCores() {
  cpu_set_t set;
  if (sched_getaffinity(0, sizeof set, &set) == 0) return std::max(1, CPU_COUNT(&set));
  return static_cast<int>(std::max(1L, sysconf(_SC_NPROCESSORS_ONLN)));
}

void WarnIfOversubscribed(int jobs, int threads_per_task) {
  const int cores = AvailableCores();
  if (jobs * threads_per_task <= cores) return;
  std::cerr << "mpdem: warning: -j " << jobs << " x --threads-per-task " << threads_per_task
            << " = " << jobs * threads_per_task << " threads on " << cores
            << " cores: tasks running side by side may be many times slower (threads spin at "
               "barriers)\n";
}

std::string ShortKey(const std::string& key) { return key.substr(0, 12); }

std::filesystem::path MakeTemporaryDirectory(const std::string& prefix) {
  std::error_code ec;
  const std::filesystem::path base = std::filesystem::temp_directory_path(ec);
  std::string tmpl = ((ec ? std::filesystem::path("/tmp") : base) / (prefix + "-XXXXXX")).string();
  if (!mkdtemp(tmpl.data())) return {};
  return tmpl;
}

std::string FormatSeconds(double s) {
  char buf[32];
  if (s < 10)
    std::snprintf(buf, sizeof buf, "%.2f s", s);
  else if (s < 600)
    std::snprintf(buf, sizeof buf, "%.0f s", s);
  else
    std::snprintf(buf, sizeof buf, "%.0fm%02.0fs", std::floor(s / 60), std::fmod(s, 60));
  return buf;
}

int RunCli(int argc, char** argv, const Registry& registry, const BenchRegistry& benches) {
  CLI::App app{"mpdem: calibrate a multipoint DEM contact law from peridynamic grain simulations "
               "and validate it by DEM die compaction. Runs pipeline manifests over a cached task graph.",
               "mpdem"};
  app.require_subcommand(1);
  app.set_version_flag("--version", std::string(CodeVersion()));
  CommandTable table;
  AddRunCommands(app, registry, table);
  AddInspectCommands(app, registry, table);
  AddMaintainCommands(app, table);
  AddReproduceCommand(app, registry, table);
  AddDriftCommand(app, registry, table);
  AddReportCommand(app, registry, table);

  auto* bench = app.add_subcommand("bench", "run a registered benchmark: mpdem bench NAME [args...]");
  bench->prefix_command();
  bench->footer("benchmarks: " + [&] {
    std::string s;
    for (const auto& n : benches.Names()) s += (s.empty() ? "" : ", ") + n;
    return s.empty() ? std::string("none") : s;
  }());
  table.Add(bench, [bench, &benches]() {
    std::vector<std::string> args = bench->remaining();
    if (args.empty()) {
      std::cerr << "mpdem bench: name a benchmark (" << benches.Names().size() << " registered: ";
      for (const auto& n : benches.Names()) std::cerr << n << " ";
      std::cerr << ")\n";
      return 2;
    }
    const BenchCommand* cmd = benches.Find(args.front());
    if (!cmd) {
      std::cerr << "mpdem bench: unknown benchmark '" << args.front() << "'";
      std::string s;
      for (const auto& n : benches.Names()) s += (s.empty() ? "" : ", ") + n;
      std::cerr << " (registered: " << (s.empty() ? "none" : s) << ")\n";
      return 2;
    }
    args.erase(args.begin());
    return cmd->run(args, std::cout);
  });

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    if (e.get_exit_code() == 0) return app.exit(e);  // --help, --version
    // A usage error is one line, like every input error.
    std::cerr << "mpdem: " << EscapeControl(e.what()) << " (see mpdem --help)\n";
    return 2;
  }
  try {
    for (auto& [sub, action] : table.commands)
      if (sub->parsed()) return action();
  } catch (const UserError& e) {
    // Messages may quote input: nothing raw reaches the terminal.
    std::cerr << "mpdem: " << EscapeControl(e.what()) << "\n";
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "mpdem: error: " << EscapeControl(e.what()) << "\n";
    return 1;
  }
  std::cerr << "mpdem: no command (see mpdem --help)\n";
  return 2;
}

}  // namespace mpdem::engine
