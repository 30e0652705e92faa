/// `epsqc teach-in`: a test's tolerance bands derived from known-good units' measured files,
/// written into a copy of the profile.

#include "core/eol/teach_in.hpp"

#include <iostream>
#include <memory>

#include "core/common/error.hpp"
#include "core/model/profile.hpp"
#include "core/trace/trace.hpp"
#include "server/cli/commands.hpp"
#include "server/cli/options.hpp"

namespace epsqc::cli {
namespace {

struct TeachInArgs {
  std::string profile, out_profile, test;
  std::vector<std::string> measured;
  double k = 4.0, window = 0.1;
  bool json = false;
  int threads = 0;
};

int RunTeachIn(const TeachInArgs& a) {
  Profile profile = LoadProfile(a.profile);
  std::vector<Trace> traces;
  for (const std::string& path : a.measured) traces.push_back(ReadTraceCsv(path));
  // The test: --test, else the first file's `# test:` (every file must then be of it).
  std::string test = a.test;
  if (test.empty()) {
    const auto first = traces.front().meta("test");
    if (!first || first->empty()) {
      throw InputError(a.measured.front(), "metadata",
                       "no '# test: NAME' line; name the test with --test");
    }
    test = *first;
  }
  TeachInOptions options;
  options.k = a.k;
  options.window = a.window;
  options.threads = a.threads;
  if (traces.size() < kMinTeachInUnits) {
    throw InputError("", "--measured",
                     "teach-in needs at least " + std::to_string(kMinTeachInUnits) +
                         " known-good units, got " + std::to_string(traces.size()));
  }
  const TeachInResult r = TeachIn(profile, test, traces, a.measured, options);
  profile.tests.at(test).bands = r.bands;
  SaveProfile(profile, a.out_profile);  // only now: nothing is written on an error
  if (a.json) {
    std::cout << TeachInToJson(r).dump(2) << "\n";
  } else {
    std::cout << TeachInText(r) << "\nwrote " << a.out_profile << " (bands of test '" << test
              << "' replaced)\n";
  }
  return 0;
}

}  // namespace

void AddTeachInCommand(CLI::App& app) {
  auto args = std::make_shared<TeachInArgs>();
  CLI::App* cmd = app.add_subcommand(
      "teach-in",
      "Derive a test's tolerance bands from known-good units: envelope per time window, metric\n"
      "and parameter limits at mean + k sigma of the units, never narrower than a minimum width;\n"
      "writes the profile with that test's bands replaced.");
  AddProfileOption(cmd, args->profile);
  AddMeasuredOption(cmd, args->measured,
                    "measured trace CSV of one known-good unit, all of one test; at least 5");
  cmd->add_option("--out-profile", args->out_profile, "where to write the taught profile")
      ->required();
  cmd->add_option("--test", args->test, "the test (default: the first file's '# test:')");
  cmd->add_option("--k", args->k, "band width in standard deviations of the good units")
      ->capture_default_str();
  cmd->add_option("--window", args->window, "envelope time window [s]")->capture_default_str();
  AddThreadsOption(cmd, args->threads, "worker threads for the per-unit fits");
  AddJsonFlag(cmd, args->json, "print the bands and how each was chosen as JSON");
  cmd->footer(
      "Example:\n"
      "  epsqc teach-in --profile profiles/sp-eps-paper.json --measured good1.csv ... "
      "--measured good10.csv --out-profile taught.json\n"
      "Exit codes: 0 written; 2 bad input (nothing written).");
  Actions()[cmd] = [args] { return RunTeachIn(*args); };
}

}  // namespace epsqc::cli
