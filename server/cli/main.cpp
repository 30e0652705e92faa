/// epsqc: the command-line entry point. Subcommands like git; exit codes of interface.md:
/// 0 success, 1 a checked unit failed, 2 usage or input error (one line on stderr naming the
/// file, the line or field, and what is wrong).

#include <CLI/CLI.hpp>
#include <iostream>

#include "core/common/error.hpp"
#include "server/cli/commands.hpp"

int main(int argc, char** argv) {
  CLI::App app{
      "epsqc - end-of-line quality checker for electric power steering units.\n"
      "Simulates the benchmark response of the 4-DOF single-pinion EPS model with LuGre\n"
      "friction in the worm gear and compares it with what a test station measured.",
      "epsqc"};
  app.require_subcommand(1);
  app.footer(
      "simulate: --profile P.json --test NAME [--without EFFECT]... [--integrator rk4|auto]\n"
      "          [--step H] [--tolerance TOL] [--measured F.csv] [--out F.csv]\n"
      "compare:  --profile P.json --measured F.csv [--measured F2.csv]... [--json] [--html "
      "R.html]\n"
      "check:    --profile P.json --measured F.csv [--json]   (exit 0 pass, 1 fail/invalid)\n"
      "teach-in: --profile P.json --measured F.csv... [--k 4] [--window 0.1] [--test NAME]\n"
      "          --out-profile P2.json [--json]\n"
      "diagnose: --profile P.json --measured F.csv... [--json] [--html R.html] [--no-parameters]\n"
      "          [--apply-best --out-profile P2.json]\n"
      "fit:      --profile P.json --measured F.csv... --free NAME[,NAME...] [--json]\n"
      "          [--out-profile P2.json]\n"
      "history:  --profile P.json [--json] [--html R.html]\n"
      "token:    create --db PATH --role admin|engineer|station|viewer --name NAME\n"
      "          [--station STATION]; list --db PATH; revoke --db PATH --id ID\n"
      "backup:   --db PATH --out FILE\n"
      "migrate:  --from PATH|postgresql://... --to PATH|postgresql://...  (into an empty store)\n"
      "serve:    --db PATH [--listen 127.0.0.1:8080] [--config FILE] [--tls-cert C --tls-key K]\n"
      "Examples:\n"
      "  epsqc simulate --profile profiles/sp-eps-paper.json --test pulse --out pulse.csv\n"
      "  epsqc simulate --profile profiles/sp-eps-paper.json --test chirp --without lugre_worm\n"
      "  epsqc compare --profile profiles/sp-eps-paper.json --measured pulse.csv --html r.html\n"
      "Run 'epsqc SUBCOMMAND --help' for the options of one subcommand.");
  epsqc::cli::AddSimulateCommand(app);
  epsqc::cli::AddCompareCommand(app);
  epsqc::cli::AddCheckCommand(app);
  epsqc::cli::AddServeCommand(app);
  epsqc::cli::AddTeachInCommand(app);
  epsqc::cli::AddDiagnoseCommand(app);
  epsqc::cli::AddFitCommand(app);
  epsqc::cli::AddHistoryCommand(app);
  epsqc::cli::AddTokenCommand(app);
  epsqc::cli::AddBackupCommand(app);
  epsqc::cli::AddMigrateCommand(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    std::cerr << "epsqc: " << e.what() << " (see 'epsqc --help')\n";
    return 2;
  }
  try {
    return epsqc::cli::RunSelected(app);
  } catch (const epsqc::InputError& e) {
    std::cerr << "epsqc: " << e.what() << '\n';
    return 2;
  } catch (const epsqc::NumericalError& e) {
    std::cerr << "epsqc: " << e.what() << '\n';
    return 3;
  } catch (const std::exception& e) {
    // A bug, not bad input: still one line and an exit code rather than an abort.
    std::cerr << "epsqc: internal error (please report it): " << e.what() << '\n';
    return 4;
  }
}
