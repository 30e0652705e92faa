// Speed of the model lab on one synthetic unit (pulse 2 s + chirp 10 s at 1 kHz, station noise):
// a whole diagnosis (every library effect and every base parameter, all cores) and `epsqc fit`
// of one and of three base parameters of a drifted unit. Reports time per run and the model
// evaluations it spent; asserts nothing.
//
//   build/release/tests/bench/epsqc_bench --benchmark_filter='BM_(Diagnose|Fit)'
//       --benchmark_repetitions=3 --benchmark_report_aggregates_only=true   (one line)

#include <benchmark/benchmark.h>

#include "core/ident/fit_profile.hpp"
#include "core/lab/diagnose.hpp"
#include "tests/support/lab_util.hpp"

namespace epsqc {
namespace {

const Profile& LabProfile() {
  static const Profile p =
      LoadProfile(std::string(EPSQC_SOURCE_DIR) + "/profiles/sp-eps-paper.json");
  return p;
}

// A unit with a hidden column Coulomb friction (what a diagnosis is for).
const std::vector<Measurement>& HiddenEffectUnit() {
  static const std::vector<Measurement> runs = testing::SyntheticUnit(
      LabProfile(),
      testing::WithEffect(LabProfile().model,
                          {{"type", "column_coulomb"}, {"params", {{"T", 0.01}}}}),
      71);
  return runs;
}

// A unit whose h_pg drifted from the profile's 0.5 N*m*s/rad.
const std::vector<Measurement>& DriftedHpgUnit() {
  static const std::vector<Measurement> runs = testing::SyntheticUnit(
      LabProfile(), testing::WithParameter(LabProfile().model, "h_pg", 0.6), 72);
  return runs;
}

// A unit whose h_pg, k_r and J_sw drifted from the profile's values.
const std::vector<Measurement>& DriftedUnit() {
  static const std::vector<Measurement> runs = [] {
    Model truth = testing::WithParameter(LabProfile().model, "h_pg", 0.6);
    truth = testing::WithParameter(std::move(truth), "k_r", 4400.0);
    truth = testing::WithParameter(std::move(truth), "J_sw", 0.033);
    return testing::SyntheticUnit(LabProfile(), truth, 73);
  }();
  return runs;
}

void BM_DiagnoseUnit(benchmark::State& state) {
  const Profile& profile = LabProfile();
  const std::vector<Measurement>& runs = HiddenEffectUnit();
  int evaluations = 0;
  std::size_t candidates = 0;
  for (auto _ : state) {
    const Diagnosis d = Diagnose(profile, runs);  // all cores, effects and base parameters
    benchmark::DoNotOptimize(d.verdict);
    evaluations = d.evaluations;
    candidates = d.candidates.size();
  }
  state.counters["evaluations"] = evaluations;
  state.counters["candidates"] = static_cast<double>(candidates);
}

void Fit(benchmark::State& state, const std::vector<Measurement>& runs,
         const std::vector<std::string>& free) {
  const Profile& profile = LabProfile();
  int evaluations = 0;
  bool converged = false;
  for (auto _ : state) {
    const ProfileFit f = FitProfile(profile, runs, free);  // all cores
    benchmark::DoNotOptimize(f.fit.params.data());
    evaluations = f.fit.evaluations;
    converged = f.fit.status == FitStatus::kConverged;
  }
  state.counters["evaluations"] = evaluations;
  state.counters["converged"] = converged;
}

void BM_FitOneParameter(benchmark::State& s) { Fit(s, DriftedHpgUnit(), {"h_pg"}); }
void BM_FitThreeParameters(benchmark::State& s) { Fit(s, DriftedUnit(), {"h_pg", "k_r", "J_sw"}); }

BENCHMARK(BM_DiagnoseUnit)->Unit(benchmark::kSecond)->UseRealTime()->Iterations(2);
BENCHMARK(BM_FitOneParameter)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(3);
BENCHMARK(BM_FitThreeParameters)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(3);

}  // namespace
}  // namespace epsqc
