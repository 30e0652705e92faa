#pragma once
/// Subcommands of the epsqc CLI. Each AddXCommand registers its options and a callback; the
/// callback runs from RunSelected() after parsing, so exceptions reach main()'s handlers.

#include <CLI/CLI.hpp>

namespace epsqc::cli {

/// `epsqc simulate`: the benchmark response of a profile's test, as CSV.
void AddSimulateCommand(CLI::App& app);

/// Runs the action of the subcommand that was parsed; returns the exit code.
int RunSelected(CLI::App& app);

}  // namespace epsqc::cli
