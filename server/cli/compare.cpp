/// `epsqc compare`: the profile's model against measured traces; where it fails, as a text
/// table, one JSON object (--json) and/or a self-contained HTML report (--html).

#include "core/lab/compare.hpp"

#include <iostream>
#include <memory>

#include "core/ident/measurements.hpp"
#include "core/model/profile.hpp"
#include "server/cli/commands.hpp"
#include "server/cli/options.hpp"
#include "server/report/compare_report.hpp"

namespace epsqc::cli {
namespace {

struct CompareArgs {
  std::string profile, html;
  std::vector<std::string> measured;
  bool json = false;
};

int RunCompareCommand(const CompareArgs& a) {
  const Profile profile = LoadProfile(a.profile);
  // Every file is checked against the profile (test, channels, T_in) before anything runs.
  const std::vector<Measurement> runs = LoadMeasurements(profile, a.measured);
  const CompareReport report = RunCompare(profile, runs);
  if (!a.html.empty()) report::WriteHtmlFile(report::BuildCompareDocument(report), a.html);
  if (a.json) {
    std::cout << CompareToJson(report).dump() << '\n';
  } else {
    std::cout << CompareToText(report);
    if (!a.html.empty()) std::cout << "\nreport written to " << a.html << '\n';
  }
  return 0;
}

}  // namespace

void AddCompareCommand(CLI::App& app) {
  auto args = std::make_shared<CompareArgs>();
  CLI::App* cmd = app.add_subcommand(
      "compare",
      "Compare the profile's model (nominal parameters) with measured traces: deviation per\n"
      "channel and the residual signatures that show where the model fails (worst windows,\n"
      "residual vs pinion/rack velocity, motor order spectrum, chirp gain/phase/delay,\n"
      "whiteness, T_tb-theta_sw loop). See docs/model-lab.md.");
  AddProfileOption(cmd, args->profile);
  AddMeasuredOption(cmd, args->measured,
                    "measured trace CSV (its '# test:' names the profile test)");
  AddJsonFlag(cmd, args->json, "print one JSON object (schema epsqc.compare/1) instead of text");
  cmd->add_option("--html", args->html, "also write a self-contained HTML report (opens offline)");
  cmd->footer(
      "Examples:\n"
      "  epsqc compare --profile profiles/sp-eps-paper.json --measured pulse.csv --measured "
      "chirp.csv\n"
      "  epsqc compare --profile profiles/sp-eps-paper.json --measured chirp.csv --json\n"
      "  epsqc compare --profile profiles/sp-eps-paper.json --measured pulse.csv --measured "
      "chirp.csv --html report.html\n"
      "Exit codes: 0 ok (a model that does not fit is a result); 2 bad input (missing file, test\n"
      "not in the profile, missing channel, too few samples, T_in not the test's excitation);\n"
      "3 numerical failure.");
  Actions()[cmd] = [args] { return RunCompareCommand(*args); };
}

}  // namespace epsqc::cli
