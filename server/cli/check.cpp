/// `epsqc check`: the EOL verdict for one measured file, offline, from a profile file.

#include "core/eol/check.hpp"

#include <iostream>
#include <memory>

#include "core/model/profile.hpp"
#include "core/trace/trace.hpp"
#include "server/cli/commands.hpp"
#include "server/cli/options.hpp"

namespace epsqc::cli {
namespace {

struct CheckArgs {
  std::string profile, measured;
  bool json = false;
};

int RunCheck(const CheckArgs& a) {
  const Profile profile = LoadProfile(a.profile);
  const CheckResult r = CheckUnit(profile, ReadTraceCsv(a.measured), a.measured);
  if (a.json) {
    std::cout << CheckResultToJson(r).dump(2) << "\n";
  } else {
    std::cout << CheckResultText(r);
  }
  return r.verdict == Verdict::kPass ? 0 : 1;
}

}  // namespace

void AddCheckCommand(CLI::App& app) {
  auto args = std::make_shared<CheckArgs>();
  CLI::App* cmd = app.add_subcommand(
      "check",
      "The end-of-line verdict for one unit: its measured trace against the tolerance bands of\n"
      "its profile test (envelope, deviation metrics, physical parameters fitted on the trace).");
  AddProfileOption(cmd, args->profile);
  AddMeasuredOption(cmd, args->measured,
                    "measured trace CSV; its '# test:' names the profile test");
  AddJsonFlag(cmd, args->json, "print the verdict and violations as JSON");
  cmd->footer(
      "Example:\n"
      "  epsqc check --profile profiles/sp-eps-paper.json --measured unit-pulse.csv\n"
      "Exit codes: 0 pass; 1 fail or invalid (the station did not apply the test's excitation);\n"
      "2 bad input.");
  Actions()[cmd] = [args] { return RunCheck(*args); };
}

}  // namespace epsqc::cli
