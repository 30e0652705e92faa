#pragma once
/// Subcommands of the epsqc CLI. Each AddXCommand registers its options and a callback; the
/// callback runs from RunSelected() after parsing, so exceptions reach main()'s handlers.

#include <CLI/CLI.hpp>
#include <functional>
#include <map>

namespace epsqc::cli {

/// `epsqc simulate`: the benchmark response of a profile's test, as CSV.
void AddSimulateCommand(CLI::App& app);

/// `epsqc compare`: where the model fails on measured traces (text, --json, --html report).
void AddCompareCommand(CLI::App& app);

/// The action of each registered subcommand (filled by the AddXCommand functions).
std::map<const CLI::App*, std::function<int()>>& Actions();

/// Runs the action of the subcommand that was parsed; returns the exit code.
int RunSelected(CLI::App& app);

}  // namespace epsqc::cli
