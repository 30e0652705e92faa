// Speed of the simulator on the paper's tests (issue 2 targets, one core: rk4 chirp <= 10 ms,
// auto chirp <= 3 ms). Reports time per run and per integration step; asserts nothing.
//
//   build/release/tests/bench/epsqc_bench --benchmark_min_time=2

#include <benchmark/benchmark.h>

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

BENCHMARK(BM_ChirpRk4)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_ChirpAuto)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_PulseRk4)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_PulseAuto)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_ChirpAutoFrictionless)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace epsqc

BENCHMARK_MAIN();
