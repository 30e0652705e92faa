#include <chrono>
#include <cmath>
#include <functional>
#include <iostream>
#include <map>
#include <memory>
#include <random>

#include "core/common/error.hpp"
#include "core/model/profile.hpp"
#include "core/sim/simulator.hpp"
#include "core/trace/trace.hpp"
#include "server/cli/commands.hpp"
#include "server/cli/options.hpp"

namespace epsqc::cli {
std::map<const CLI::App*, std::function<int()>>& Actions() {
  static std::map<const CLI::App*, std::function<int()>> actions;
  return actions;
}

namespace {

struct SimulateArgs {
  std::string profile, test, integrator = "auto", out, measured;
  std::vector<std::string> without, noise, channels;
  std::uint64_t seed = 1;
  double step = 1e-4;
  double tolerance = SimulationOptions{}.tolerance;
  bool stats = false;
};

int RunSimulate(const SimulateArgs& a) {
  const Profile profile = LoadProfile(a.profile);
  // The excitation: the test's own, or the T_in a station recorded (--measured).
  std::string test_name = a.test;
  Excitation excitation;
  std::vector<double> sample_times;
  if (!a.measured.empty()) {
    const Trace measured = ReadTraceCsv(a.measured);
    RequireChannels(measured, {"t", "T_in"}, a.measured);
    if (measured.num_samples() < 2) {
      throw InputError(a.measured, "", "at least 2 samples are needed, found 1");
    }
    const auto file_test = measured.meta("test");
    if (test_name.empty()) test_name = file_test.value_or("");
    if (test_name.empty()) {
      throw InputError(a.measured, "metadata", "no '# test:' line and no --test given");
    }
    if (file_test && *file_test != test_name) {
      throw InputError(a.measured, "metadata test",
                       "file is for test '" + *file_test + "', but --test is '" + test_name + "'");
    }
    profile.Test(test_name, a.profile);  // the test must exist in the profile
    excitation = Excitation::Measured(measured.channel("t"), measured.channel("T_in"));
    const double t0 = measured.channel("t").front();
    for (double t : measured.channel("t")) sample_times.push_back(t - t0);
  } else {
    if (test_name.empty()) throw InputError("", "--test", "give --test NAME (or --measured F.csv)");
    const TestSpec& test = profile.Test(test_name, a.profile);
    if (test.excitation.type() == Excitation::Type::kMeasured) {
      throw InputError(a.profile, "field tests." + test_name + ".excitation",
                       "this test's excitation is measured: give the trace with --measured F.csv");
    }
    excitation = test.excitation;
    sample_times = SampleTimes(excitation.duration(), test.sample_rate);
  }
  Model model = profile.model;
  for (const std::string& name : a.without) model = model.Without(name);
  SimulationOptions options;
  options.integrator = ParseIntegrator(a.integrator);
  options.step = a.step;
  options.tolerance = a.tolerance;
  const auto start = std::chrono::steady_clock::now();
  Simulation simulation(model, model.nominal(), excitation, sample_times, options);
  simulation.Run();
  const SimulationStats& stats = simulation.stats();
  Trace trace = simulation.Output();
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  trace.metadata = {{"test", test_name},
                    {"profile", profile.name},
                    {"source", "epsqc simulate"},
                    {"integrator", a.integrator}};
  if (options.integrator == IntegratorKind::kRk4) {
    trace.metadata.emplace_back("step", std::to_string(a.step));
  }
  std::string effects;
  for (const auto& e : model.effects()) effects += (effects.empty() ? "" : " ") + e->name();
  trace.metadata.emplace_back("effects", effects.empty() ? "none" : effects);
  // A station's view: only the channels it records, with its sensor noise (synthetic data).
  if (!a.channels.empty()) {
    Trace kept;
    kept.metadata = trace.metadata;
    for (const std::string& c : a.channels) {
      if (!trace.has_channel(c)) {
        throw InputError("", "--channels " + c, "the simulation has no channel of that name");
      }
      kept.set_channel(c, trace.channel(c));
    }
    if (!kept.has_channel("t")) throw InputError("", "--channels", "must include t");
    trace = std::move(kept);
  }
  if (!a.noise.empty()) {
    std::mt19937_64 rng(a.seed);
    std::normal_distribution<double> gauss(0.0, 1.0);
    std::string described;
    for (const std::string& spec : a.noise) {
      const std::size_t eq = spec.find('=');
      const std::string name = spec.substr(0, eq);
      double sigma = -1;
      try {
        std::size_t used = 0;
        if (eq != std::string::npos) sigma = std::stod(spec.substr(eq + 1), &used);
        if (used != spec.size() - eq - 1) sigma = -1;
      } catch (const std::exception&) {
      }
      if (eq == std::string::npos || !(sigma >= 0) || !std::isfinite(sigma)) {
        throw InputError("", "--noise " + spec, "expected CHANNEL=SIGMA (SI units), e.g. T_tb=0.005");
      }
      if (!trace.has_channel(name) || name == "t") {
        throw InputError("", "--noise " + spec, "the output has no channel '" + name + "'");
      }
      for (double& v : trace.channel(name)) v += sigma * gauss(rng);
      described += (described.empty() ? "" : " ") + spec;
    }
    trace.metadata.emplace_back("noise", described + " seed=" + std::to_string(a.seed));
  }
  if (a.out.empty()) {
    WriteTraceCsv(trace, std::cout);
  } else {
    WriteTraceCsvFile(trace, a.out);
  }
  if (a.stats) {
    std::cerr << "steps " << stats.steps << " (" << stats.jacobians << " implicit), rejected "
              << stats.rejected_steps << ", rhs evaluations " << stats.rhs_evaluations << ", "
              << seconds * 1e3 << " ms\n";
  }
  return 0;
}

}  // namespace

void AddSimulateCommand(CLI::App& app) {
  auto args = std::make_shared<SimulateArgs>();
  CLI::App* cmd = app.add_subcommand(
      "simulate",
      "Simulate a profile's benchmark test and write the response as CSV (SI units, unit in\n"
      "the header; sensor effects applied, i.e. what a station would measure).");
  AddProfileOption(cmd, args->profile);
  cmd->add_option("--test", args->test,
                  "test of the profile to run (e.g. pulse, chirp); with --measured, defaults to\n"
                  "the file's '# test:' metadata");
  cmd->add_option("--measured", args->measured,
                  "drive the model with the T_in channel of this trace CSV (a station's\n"
                  "recording) instead of the test's excitation; output at the trace's times");
  cmd->add_option("--without", args->without,
                  "remove this effect (by name or type) before simulating; repeatable, e.g.\n"
                  "--without lugre_worm for the frictionless model");
  cmd->add_option("--integrator", args->integrator,
                  "auto (default): error-controlled, stiffness-switching (Dormand-Prince 5(4) /\n"
                  "Rosenbrock RODAS4), accurate and stable at any sliding speed;\n"
                  "rk4: fixed-step classic Runge-Kutta, the paper's method")
      ->check(CLI::IsMember({"auto", "rk4"}));
  cmd->add_option("--step", args->step, "rk4 step [s] (default 1e-4, the paper's)")
      ->check(CLI::Validator(
          [](std::string& text) -> std::string {
            try {
              std::size_t used = 0;
              const double h = std::stod(text, &used);
              if (used == text.size() && h > 0 && h < 1) return {};
            } catch (const std::exception&) {
            }
            return "must be a positive step in seconds (0 < h < 1), got " + text;
          },
          "SECONDS"));
  cmd->add_option("--tolerance", args->tolerance,
                  "auto: local error tolerance relative to 1 rad (default 3e-9)")
      ->check(CLI::Range(1e-14, 1e-2));
  cmd->add_option("--out", args->out, "output CSV file (default: standard output)");
  cmd->add_option("--channels", args->channels,
                  "write only these channels, comma-separated (e.g. t,T_in,T_tb,theta_sw: what a\n"
                  "station records)")
      ->delimiter(',');
  cmd->add_option("--noise", args->noise,
                  "add white Gaussian noise CHANNEL=SIGMA (SI) to a channel; repeatable. With\n"
                  "--seed, makes reproducible synthetic measurements")
      ->delimiter(',');
  cmd->add_option("--seed", args->seed, "seed of the --noise generator (default 1)");
  cmd->add_flag("--stats", args->stats, "print step counts and run time on stderr");
  cmd->footer(
      "Examples:\n"
      "  epsqc simulate --profile profiles/sp-eps-paper.json --test pulse --out pulse.csv\n"
      "  epsqc simulate --profile profiles/sp-eps-paper.json --test chirp --integrator rk4 "
      "--step 1e-4\n"
      "Exit codes: 0 ok; 2 bad input (message names file and field); 3 numerical failure\n"
      "(divergence: the message names the time and the state).");
  Actions()[cmd] = [args] { return RunSimulate(*args); };
}

int RunSelected(CLI::App& app) {
  for (CLI::App* sub : app.get_subcommands()) {
    // A command with subcommands of its own (`token create`) runs the one that was parsed.
    if (!sub->get_subcommands().empty()) return RunSelected(*sub);
    const auto it = Actions().find(sub);
    if (it != Actions().end()) return it->second();
  }
  return 2;
}

}  // namespace epsqc::cli
