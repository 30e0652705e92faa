// Speed of the simulator on the paper's tests (issue 2 targets, one core: rk4 chirp <= 10 ms,
// auto chirp <= 3 ms). Reports time per run and per integration step; asserts nothing.
//
//   build/release/tests/bench/epsqc_bench --benchmark_min_time=2

#include <benchmark/benchmark.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <string>
#include <vector>

#include "core/model/profile.hpp"
#include "core/sim/simulator.hpp"

namespace epsqc {
namespace {

const Profile& Paper() {
  static const Profile p =
      LoadProfile(std::string(EPSQC_SOURCE_DIR) + "/profiles/sp-eps-paper.json");
  return p;
}

void Run(benchmark::State& state, const char* test, IntegratorKind integrator, bool friction) {
  const Profile& profile = Paper();
  const TestSpec& spec = profile.Test(test);
  const Model model = friction ? profile.model : profile.model.Without("lugre_worm");
  SimulationOptions options;
  options.integrator = integrator;
  const std::vector<double> grid = SampleTimes(spec.excitation.duration(), spec.sample_rate);
  long steps = 0;
  for (auto _ : state) {
    // The whole job: set-up, integration, sampled output with all channels.
    Simulation simulation(model, model.nominal(), spec.excitation, grid, options);
    simulation.Run();
    Trace out = simulation.Output();
    benchmark::DoNotOptimize(out.columns.data());
    steps = simulation.stats().steps;
  }
  state.counters["steps"] = static_cast<double>(steps);
  state.counters["time_per_step"] =
      benchmark::Counter(static_cast<double>(steps), benchmark::Counter::kIsIterationInvariantRate |
                                                         benchmark::Counter::kInvert);
}

void BM_ChirpRk4(benchmark::State& s) { Run(s, "chirp", IntegratorKind::kRk4, true); }
void BM_ChirpAuto(benchmark::State& s) { Run(s, "chirp", IntegratorKind::kAuto, true); }
void BM_PulseRk4(benchmark::State& s) { Run(s, "pulse", IntegratorKind::kRk4, true); }
void BM_PulseAuto(benchmark::State& s) { Run(s, "pulse", IntegratorKind::kAuto, true); }
void BM_ChirpAutoFrictionless(benchmark::State& s) {
  Run(s, "chirp", IntegratorKind::kAuto, false);
}

// The whole process a user runs: `epsqc simulate --profile sp-eps-paper.json --test chirp --out
// FILE` (auto integrator), from exec to exit: dynamic loading, the profile, the integration and
// the CSV of every channel at 1 kHz (10 001 rows) written to a file. Issue 11 target: <= 20 ms.
void BM_SimulateChirpProcess(benchmark::State& state) {
  const std::string out = (std::filesystem::temp_directory_path() /
                           ("epsqc_bench_" + std::to_string(::getpid()) + ".csv"))
                              .string();
  const std::string profile = std::string(EPSQC_SOURCE_DIR) + "/profiles/sp-eps-paper.json";
  std::vector<std::string> args = {EPSQC_BINARY, "simulate", "--profile", profile,
                                   "--test",     "chirp",    "--out",     out};
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  for (auto _ : state) {
    pid_t pid = 0;
    if (posix_spawn(&pid, EPSQC_BINARY, nullptr, nullptr, argv.data(), environ) != 0) {
      state.SkipWithError("cannot start " EPSQC_BINARY);
      break;
    }
    int status = 0;
    waitpid(pid, &status, 0);
    if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) {
      state.SkipWithError("epsqc simulate failed");
      break;
    }
  }
  std::filesystem::remove(out);
}

BENCHMARK(BM_ChirpRk4)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_ChirpAuto)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_PulseRk4)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_PulseAuto)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_ChirpAutoFrictionless)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_SimulateChirpProcess)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
}  // namespace epsqc

BENCHMARK_MAIN();
