// Internal: the pieces the CLI commands share. Each command file adds its subcommands to
// the CLI11 app and registers the action that runs when that subcommand was parsed; the
// action returns the exit status (0 ok, 1 a task or check failed, 2 usage or input error).
#pragma once

#include <CLI/CLI.hpp>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "mpdem/engine/stage.h"

namespace mpdem::engine {

using CommandAction = std::function<int()>;

struct CommandTable {
  std::vector<std::pair<CLI::App*, CommandAction>> commands;
  void Add(CLI::App* sub, CommandAction action) { commands.emplace_back(sub, std::move(action)); }
};

// --cache DIR, else $MPDEM_CACHE, else .mpdem/ in the working directory.
std::filesystem::path ResolveCacheDir(const std::string& option);
// Adds the --cache option to a subcommand.
void AddCacheOption(CLI::App* sub, std::string& cache);

void AddRunCommands(CLI::App& app, const Registry& registry, CommandTable& table);      // run, plan
void AddInspectCommands(CLI::App& app, const Registry& registry, CommandTable& table);  // show, status, stages, export
void AddMaintainCommands(CLI::App& app, CommandTable& table);                            // verify, gc

// Text helpers.
std::string ShortKey(const std::string& key);  // first 12 hex digits
std::string FormatSeconds(double s);

}  // namespace mpdem::engine
