/// The model lab's subcommands: diagnose, fit, history (docs/model-lab.md).

#include <unistd.h>

#include <iostream>
#include <memory>
#include <sstream>

#include "core/common/error.hpp"
#include "core/ident/fit_profile.hpp"
#include "core/ident/measurements.hpp"
#include "core/lab/diagnose.hpp"
#include "core/lab/history.hpp"
#include "core/model/profile.hpp"
#include "server/cli/commands.hpp"
#include "server/cli/options.hpp"
#include "server/report/lab_report.hpp"

namespace epsqc::cli {
namespace {

// Comma-separated names, as in --free h_pg,centering.k (repeatable too).
std::vector<std::string> SplitNames(const std::vector<std::string>& args) {
  std::vector<std::string> out;
  for (const std::string& a : args) {
    std::stringstream s(a);
    std::string item;
    while (std::getline(s, item, ',')) {
      if (!item.empty()) out.push_back(item);
    }
  }
  return out;
}

struct DiagnoseArgs {
  std::string profile, out_profile, html;
  std::vector<std::string> measured;
  bool json = false, apply_best = false, no_parameters = false, until_adequate = false;
  int threads = 0;
  int rounds = 1;
  double deadline = 30.0;
};

// Most rounds --until-adequate runs: every round adds one effect, and a unit missing more than
// this many is better modelled by hand.
constexpr int kMaxRounds = 6;

int RunDiagnose(const DiagnoseArgs& a) {
  if (a.apply_best && a.out_profile.empty()) {
    throw InputError("", "--apply-best",
                     "needs --out-profile P2.json (where to write the profile)");
  }
  if (!a.out_profile.empty() && !a.apply_best) {
    throw InputError("", "--out-profile", "is written only with --apply-best");
  }
  if ((a.rounds > 1 || a.until_adequate) && !a.apply_best) {
    throw InputError("", a.until_adequate ? "--until-adequate" : "--rounds",
                     "runs rounds of diagnose-and-apply: needs --apply-best");
  }
  if (a.rounds > 1 && a.until_adequate) {
    throw InputError("", "--until-adequate", "and --rounds exclude each other");
  }
  Profile profile = LoadProfile(a.profile);
  const std::vector<Measurement> runs = LoadMeasurements(profile, a.measured);
  DiagnoseOptions options;
  options.threads = a.threads;
  options.parameters = !a.no_parameters;
  options.deadline_seconds = a.deadline;
  // Progress on a terminal only: scripts and --json pipelines stay quiet.
  if (isatty(STDERR_FILENO)) {
    options.progress = [](const DiagnoseProgress& p) {
      std::cerr << "\r" << p.stage << ": " << p.done << " of " << p.total << " (" << p.last
                << ")" << (p.best.empty() ? "" : ", best so far: " + p.best) << "\x1b[K"
                << std::flush;
    };
  }
  const int rounds = a.until_adequate ? kMaxRounds : a.rounds;
  nlohmann::json all = nlohmann::json::array();
  bool wrote = false;
  for (int round = 1; round <= rounds; ++round) {
    const Diagnosis d = Diagnose(profile, runs, options);
    if (isatty(STDERR_FILENO)) std::cerr << "\r\x1b[K" << std::flush;
    if (!a.html.empty()) {  // the last round's report (with the history of the rounds before)
      report::WriteHtmlFile(report::BuildDiagnosisDocument(profile.name, d, profile.history),
                            a.html);
    }
    nlohmann::json entry = {{"round", round}, {"diagnosis", DiagnosisToJson(d)},
                            {"applied", nullptr}};
    if (!a.json) {
      if (rounds > 1) std::cout << (round > 1 ? "\n" : "") << "== round " << round << "\n";
      std::cout << DiagnosisText(d);
    }
    // Only a decisive candidate of a verdict that trusts it is applied: the best library fit of
    // an unexplained misfit would put the wrong physics into the profile.
    const bool applicable = !d.candidates.empty() && IsDecisive(d, d.candidates.front()) &&
                            (d.verdict == DiagnosisVerdict::kExplained ||
                             d.verdict == DiagnosisVerdict::kPartlyExplained);
    if (a.apply_best && applicable) {
      ApplyCandidate(profile, d, d.candidates.front(), runs);
      SaveProfile(profile, a.out_profile);
      wrote = true;
      entry["applied"] = CandidateChange(d.candidates.front());
      if (!a.json) {
        std::cout << "\napplied: " << CandidateChange(d.candidates.front()) << "\nwrote "
                  << a.out_profile << "\n";
      }
    }
    all.push_back(std::move(entry));
    const bool more =
        a.apply_best && applicable &&
        (a.until_adequate || d.verdict == DiagnosisVerdict::kPartlyExplained || round < rounds);
    if (!more || round == rounds) {
      if (a.apply_best && !applicable && !a.json) {
        std::cerr << "epsqc: diagnose: " << (wrote ? "round " + std::to_string(round) + ": " : "")
                  << "no candidate to apply (verdict " << d.verdict << ")"
                  << (wrote ? "" : "; " + a.out_profile + " not written") << "\n";
      }
      break;
    }
  }
  if (a.json) {
    if (rounds == 1) {
      std::cout << all.front()["diagnosis"].dump(2) << "\n";
    } else {
      std::cout << nlohmann::json{{"rounds", all}}.dump(2) << "\n";
    }
  }
  return 0;
}

struct FitArgs {
  std::string profile, out_profile;
  std::vector<std::string> measured, free;
  bool json = false;
  int threads = 0;
};

int RunFit(const FitArgs& a) {
  Profile profile = LoadProfile(a.profile);
  const std::vector<Measurement> runs = LoadMeasurements(profile, a.measured);
  const ProfileFit f = FitProfile(profile, runs, SplitNames(a.free), a.threads);
  if (a.json) {
    std::cout << ProfileFitToJson(f).dump(2) << "\n";
  } else {
    std::cout << ProfileFitText(f);
  }
  if (!a.out_profile.empty()) {
    RecordModelChange(profile, f.model, FitChange(f), runs, f.noise, f.before, f.after);
    SaveProfile(profile, a.out_profile);
    if (!a.json) std::cout << "wrote " << a.out_profile << "\n";
  }
  return 0;
}

struct HistoryArgs {
  std::string profile, html;
  bool json = false;
};

int RunHistory(const HistoryArgs& a) {
  const Profile profile = LoadProfile(a.profile);
  const std::vector<HistoryEntry>& history = profile.history;
  if (!a.html.empty()) {
    report::WriteHtmlFile(report::BuildHistoryDocument(profile.name, history), a.html);
  }
  if (a.json) {
    std::cout << HistoryToJson(history).dump(2) << "\n";
  } else {
    std::cout << HistoryText(history);
  }
  return 0;
}

}  // namespace

void AddDiagnoseCommand(CLI::App& app) {
  auto args = std::make_shared<DiagnoseArgs>();
  CLI::App* cmd = app.add_subcommand(
      "diagnose",
      "Find which physical effect (or drifted base parameter) the model is missing: fit every\n"
      "library effect not in the profile and every base parameter to the measurements, rank\n"
      "them by BIC and say whether the model is adequate, the misfit explained, partly explained\n"
      "(apply the best and diagnose again) or unexplained (write an expression effect).");
  AddProfileOption(cmd, args->profile);
  AddMeasuredOption(cmd, args->measured,
                    "measured trace CSV (its '# test:' names the profile test), e.g. both tests\n"
                    "of one unit");
  AddJsonFlag(cmd, args->json, "print one JSON object (interface.md) instead of text");
  cmd->add_option("--html", args->html,
                  "also write a self-contained HTML report (candidates ranked, model history)");
  cmd->add_flag("--apply-best", args->apply_best,
                "write the profile with the best candidate applied (needs --out-profile)");
  cmd->add_option("--out-profile", args->out_profile,
                  "where --apply-best writes the improved profile (with its model history)");
  cmd->add_option("--deadline", args->deadline,
                  "wall-clock limit of each diagnosis in seconds (default 30, at most 600); when\n"
                  "it is reached the answer is the best so far, marked partial")
      ->check(CLI::Range(0.1, kMaxDiagnoseDeadline));
  cmd->add_option("--rounds", args->rounds,
                  "with --apply-best: up to N rounds of diagnose and apply (each round's change\n"
                  "joins the model history); stops early when nothing more is to be applied")
      ->check(CLI::Range(1, kMaxRounds));
  cmd->add_flag("--until-adequate", args->until_adequate,
                "with --apply-best: rounds until the model is adequate or nothing more is to be\n"
                "applied (at most " + std::to_string(kMaxRounds) + ")");
  cmd->add_flag("--no-parameters", args->no_parameters,
                "try the library effects only, not the base parameters");
  AddThreadsOption(cmd, args->threads, "worker threads");
  cmd->footer(
      "Examples:\n"
      "  epsqc diagnose --profile profiles/sp-eps-paper.json --measured pulse.csv --measured "
      "chirp.csv\n"
      "  epsqc diagnose --profile P.json --measured pulse.csv --measured chirp.csv --apply-best "
      "--out-profile P2.json --until-adequate\n"
      "With --json and more than one round the output is {\"rounds\": [{round, diagnosis,\n"
      "applied}, ...]}.\n"
      "Exit codes: 0 a diagnosis was made (whatever the verdict); 2 bad input.");
  Actions()[cmd] = [args] { return RunDiagnose(*args); };
}

void AddFitCommand(CLI::App& app) {
  auto args = std::make_shared<FitArgs>();
  CLI::App* cmd = app.add_subcommand(
      "fit",
      "Fit named parameters of the profile's model (base, effect or expression parameters) to\n"
      "the measurements: values, standard errors, correlations, error before and after.");
  AddProfileOption(cmd, args->profile);
  AddMeasuredOption(cmd, args->measured, "measured trace CSV");
  cmd->add_option("--free", args->free,
                  "parameters to fit, comma-separated: h_pg, rack_backlash.b, centering.k")
      ->required();
  AddJsonFlag(cmd, args->json, "print one JSON object instead of text");
  cmd->add_option("--out-profile", args->out_profile,
                  "write the profile with the fitted values (the change joins its history)");
  AddThreadsOption(cmd, args->threads, "worker threads");
  cmd->footer(
      "Example:\n"
      "  epsqc fit --profile P.json --measured pulse.csv --measured chirp.csv --free "
      "centering.k --out-profile P2.json\n"
      "A fit that does not converge, a parameter at a bound or one the data do not determine is\n"
      "reported in the output (exit 0); bad input exits 2.");
  Actions()[cmd] = [args] { return RunFit(*args); };
}

void AddHistoryCommand(CLI::App& app) {
  auto args = std::make_shared<HistoryArgs>();
  CLI::App* cmd = app.add_subcommand(
      "history",
      "Show a profile's model history: each version's change and its error per test "
      "and channel.");
  AddProfileOption(cmd, args->profile);
  AddJsonFlag(cmd, args->json, "print the history as JSON");
  cmd->add_option(
      "--html", args->html,
      "also write a self-contained HTML report: error against version, chart and table");
  Actions()[cmd] = [args] { return RunHistory(*args); };
}

}  // namespace epsqc::cli
