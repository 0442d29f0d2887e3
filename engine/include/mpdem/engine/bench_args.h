// Argument parsing shared by the `mpdem bench NAME [args...]` commands, so that every bench
// answers --help with its options (exit 0) and a bad argument with what is wrong and the
// usage (exit 2), the way the other subcommands do.
#pragma once

#include <CLI/CLI.hpp>

#include <iostream>
#include <optional>
#include <string>
#include <vector>

namespace mpdem::engine {

// Parses args into app. Returns the exit status when the command must end now (help printed:
// 0; bad arguments: 2), std::nullopt when the bench should run.
inline std::optional<int> ParseBenchArgs(CLI::App& app, const std::vector<std::string>& args,
                                         std::ostream& out) {
  std::vector<std::string> reversed(args.rbegin(), args.rend());  // CLI11 pops from the back
  try {
    app.parse(reversed);
  } catch (const CLI::CallForHelp&) {
    out << app.help();
    return 0;
  } catch (const CLI::ParseError& e) {
    std::cerr << app.get_name() << ": " << e.what() << "\n" << app.help();
    return 2;
  }
  return std::nullopt;
}

}  // namespace mpdem::engine
