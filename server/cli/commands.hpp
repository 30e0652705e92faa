#pragma once
/// Subcommands of the epsqc CLI. Each AddXCommand registers its options and a callback; the
/// callback runs from RunSelected() after parsing, so exceptions reach main()'s handlers.

#include <CLI/CLI.hpp>
#include <functional>
#include <map>

namespace epsqc::cli {

/// What each subcommand does once parsed (registered by its AddXCommand).
std::map<const CLI::App*, std::function<int()>>& Actions();

/// `epsqc simulate`: the benchmark response of a profile's test, as CSV.
void AddSimulateCommand(CLI::App& app);

/// `epsqc diagnose`, `epsqc fit`, `epsqc history`: the model lab (docs/model-lab.md).
void AddDiagnoseCommand(CLI::App& app);
void AddFitCommand(CLI::App& app);
void AddHistoryCommand(CLI::App& app);
/// `epsqc compare`: where the model fails on measured traces (text, --json, --html report).
void AddCompareCommand(CLI::App& app);

/// `epsqc token create|list|revoke`: API tokens in the database (only their hashes are stored).
void AddTokenCommand(CLI::App& app);
/// `epsqc backup`: a consistent copy of a live database (SQLite's online backup API).
void AddBackupCommand(CLI::App& app);
/// `epsqc migrate`: a whole store copied into an empty one on either backend, then verified.
void AddMigrateCommand(CLI::App& app);

/// `epsqc check`: the EOL verdict for one measured file against its profile's bands.
void AddCheckCommand(CLI::App& app);
/// `epsqc teach-in`: a test's bands derived from known-good units, written into a profile.
void AddTeachInCommand(CLI::App& app);

/// `epsqc serve`: the EOL checker daemon (Beast/Asio HTTP, SQLite).
void AddServeCommand(CLI::App& app);

/// Runs the action of the (deepest) subcommand that was parsed; returns the exit code.
int RunSelected(CLI::App& app);

}  // namespace epsqc::cli
