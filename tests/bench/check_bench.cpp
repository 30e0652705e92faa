// Speed of the EOL check the daemon runs for every station submission (target: >= 200 checked
// and stored submissions/s on 2 cores): a good 2 s pulse unit at 1 kHz (station noise) checked
// against the shipped profile on a prepared benchmark (the linear parameter path, no
// simulation), a unit with double worm friction (the fit path), the one-call check, and the
// preparation itself (three simulations), and a good chirp unit. Reports time per call; asserts
// nothing. BM_UnitCausesPulseAndChirp: the probable-cause search of a failed unit over its pulse
// and chirp together (FindUnitCauses, one thread; target <= 1 s of CPU, issue 28).
//
//   build/release/tests/bench/epsqc_bench --benchmark_filter='BM_(Check|Prepare|UnitCauses)'

#include <benchmark/benchmark.h>

#include "core/eol/check.hpp"
#include "core/eol/unit_causes.hpp"
#include "tests/support/lab_util.hpp"

namespace epsqc {
namespace {

const Profile& CheckProfile() {
  static const Profile p =
      LoadProfile(std::string(EPSQC_SOURCE_DIR) + "/profiles/sp-eps-paper.json");
  return p;
}

const Measurement& GoodPulseUnit() {
  static const Measurement m =
      testing::SyntheticMeasurement(CheckProfile(), CheckProfile().model, "pulse", 81);
  return m;
}

const Measurement& DoubleFrictionPulseUnit() {
  static const Measurement m = [] {
    Model unit = CheckProfile().model;
    unit.SetParameter(unit.ParameterIndex("lugre_worm.F_S"), 3.0);
    unit.SetParameter(unit.ParameterIndex("lugre_worm.F_C"), 2.0);
    return testing::SyntheticMeasurement(CheckProfile(), unit, "pulse", 82);
  }();
  return m;
}

// One benchmark of the pulse test on the 1 kHz grid, shared by every thread.
const Benchmark& PulseBenchmark() {
  static const std::shared_ptr<const Benchmark> b =
      PrepareBenchmark(CheckProfile(), "pulse", GoodPulseUnit().trace.channel("t"), "bench");
  return *b;
}

void Checked(benchmark::State& state, const Measurement& m, bool causes = false) {
  const Profile& profile = CheckProfile();
  const Benchmark& bench = PulseBenchmark();
  // The verdict's own cost unless asked: a failed unit's probable-cause search (~0.15 s on the
  // pulse) is BM_CheckUnitFailedWithCauses. The work bound's search: a guard it never reaches.
  CheckOptions options;
  options.probable_causes = causes;
  options.cause_budget_seconds = 600;
  std::string method;
  for (auto _ : state) {
    const CheckResult r = CheckUnit(profile, m.trace, bench, m.source, options);
    benchmark::DoNotOptimize(r.verdict);
    method = r.metrics["parameters"]["lugre_worm.F_C"]["method"].get<std::string>();
  }
  state.SetLabel("method " + method);
}

void BM_CheckUnitPrepared(benchmark::State& s) { Checked(s, GoodPulseUnit()); }
void BM_CheckUnitPreparedFitPath(benchmark::State& s) { Checked(s, DoubleFrictionPulseUnit()); }
void BM_CheckUnitFailedWithCauses(benchmark::State& s) {
  Checked(s, DoubleFrictionPulseUnit(), true);
}

// The chirp (10 s at 1 kHz, five times the samples) for comparison.
void BM_CheckUnitPreparedChirp(benchmark::State& state) {
  const Profile& profile = CheckProfile();
  static const Measurement m = testing::SyntheticMeasurement(profile, profile.model, "chirp", 83);
  const std::shared_ptr<const Benchmark> bench =
      PrepareBenchmark(profile, "chirp", m.trace.channel("t"), "bench");
  std::string method;
  for (auto _ : state) {
    const CheckResult r = CheckUnit(profile, m.trace, *bench, m.source);
    benchmark::DoNotOptimize(r.verdict);
    method = r.metrics["parameters"]["lugre_worm.F_C"]["method"].get<std::string>();
  }
  state.SetLabel("method " + method);
}

// Issue 28's unit, worm gear friction doubled (F_C and F_S x2), failed on both tests: its one
// cause search over the pulse and the chirp together, on one thread, at the default work bound.
void BM_UnitCausesPulseAndChirp(benchmark::State& state) {
  const Profile& profile = CheckProfile();
  Model unit = profile.model;
  unit.SetParameter(unit.ParameterIndex("lugre_worm.F_C"), 2.0);
  unit.SetParameter(unit.ParameterIndex("lugre_worm.F_S"), 3.0);
  std::vector<UnitTestTrace> traces;
  std::uint64_t seed = 84;
  for (const char* test : {"pulse", "chirp"}) {
    const Measurement m = testing::SyntheticMeasurement(profile, unit, test, seed++);
    traces.push_back(
        {m.trace, PrepareBenchmark(profile, test, m.trace.channel("t"), "bench"), m.source});
  }
  UnitCauseOptions options;
  options.threads = 1;
  options.guard_seconds = 600;
  UnitCauses c;
  for (auto _ : state) {
    c = FindUnitCauses(profile, traces, options);
    benchmark::DoNotOptimize(c.causes.data());
  }
  state.counters["evaluations"] = c.search.evaluations;
  state.SetLabel((c.causes.empty() ? std::string("no cause") : c.causes.front().label) + ", " +
                 std::to_string(c.search.evaluations) + " of " +
                 std::to_string(c.search.max_evaluations) + " evaluations" +
                 (c.search.partial ? ", partial" : ""));
}

void BM_PrepareBenchmark(benchmark::State& state) {
  const Profile& profile = CheckProfile();
  const std::vector<double>& t = GoodPulseUnit().trace.channel("t");
  for (auto _ : state) {
    const std::shared_ptr<const Benchmark> bench = PrepareBenchmark(profile, "pulse", t, "bench");
    benchmark::DoNotOptimize(bench.get());
  }
}

void BM_CheckUnitOneCall(benchmark::State& state) {
  const Profile& profile = CheckProfile();
  const Measurement& m = GoodPulseUnit();
  for (auto _ : state) {
    const CheckResult r = CheckUnit(profile, m.trace, m.source);
    benchmark::DoNotOptimize(r.verdict);
  }
}

BENCHMARK(BM_CheckUnitPrepared)->Unit(benchmark::kMillisecond);
// Two threads share one benchmark, as the daemon's workers do on 2 cores.
BENCHMARK(BM_CheckUnitPrepared)->Unit(benchmark::kMillisecond)->Threads(2)->UseRealTime();
BENCHMARK(BM_CheckUnitPreparedFitPath)->Unit(benchmark::kMillisecond)->Iterations(5);
BENCHMARK(BM_CheckUnitFailedWithCauses)->Unit(benchmark::kMillisecond)->Iterations(3);
BENCHMARK(BM_CheckUnitPreparedChirp)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_UnitCausesPulseAndChirp)->Unit(benchmark::kMillisecond)->Iterations(3);
BENCHMARK(BM_PrepareBenchmark)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_CheckUnitOneCall)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace epsqc
