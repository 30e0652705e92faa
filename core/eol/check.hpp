#pragma once
/// The end-of-line verdict for one measured trace of one unit against the tolerance bands of its
/// profile test (`epsqc check`, and the daemon for every station submission).
///
/// Bands live in the profile, per test (`tests.NAME.bands`, TestBands in core/model/bands.hpp),
/// all SI: envelopes per channel and time window, metric limits, parameter ranges.
///
/// bench = the benchmark response: the profile's model simulated on the test at the trace's
/// sample times, sensor effects applied. The verdict is "pass", "fail" (a band is violated: the
/// unit is out of tolerance) or "invalid" (the station did not apply the test's excitation:
/// reason "input_mismatch"; not a unit failure). Every violation names the channel or metric,
/// the value, the limit and the time range.
///
/// Speed: what does not depend on the unit (the benchmark response, the bands, the parameter
/// sensitivities) is prepared once per profile version x test x sample grid (PrepareBenchmark)
/// and shared; a good unit then costs no simulation at all. Its banded parameters are identified
/// by one weighted linear least-squares step from nominal on the prepared sensitivities; only an
/// estimate near or outside its band, or one the linearisation cannot be trusted for, is
/// confirmed by the full nonlinear fit (FitProfile).

#include <array>
#include <chrono>
#include <cstdint>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "core/common/error.hpp"
#include "core/eol/verdict.hpp"
#include "core/ident/screening.hpp"
#include "core/model/profile.hpp"
#include "core/trace/trace.hpp"

namespace epsqc {

/// Checks that the bands of `test` (parsed with the profile) name only channels a station could
/// measure of the profile's model and continuous parameters of it. Throws InputError naming the
/// field (e.g. "tests.pulse.bands.metrics.rms.T_xx") otherwise; no bands pass.
void CheckBandsAgainstModel(const Profile& profile, const std::string& test,
                            const std::string& source);

/// A banded parameter, prepared for the quick linear identification.
struct BenchmarkParameter {
  std::string name, unit;
  std::size_t index = 0;        ///< in the model's parameter vector
  double nominal = 0;           ///< the profile's value [unit]
  double step = 0;              ///< secant half-step h [unit] (see PrepareBenchmark)
  double lower = 0, upper = 0;  ///< its band [unit]
  /// Secant sensitivity of every compared channel at every sample,
  /// (y(nominal + h) - y(nominal - h)) / 2h [channel unit / parameter unit].
  std::map<std::string, std::vector<double>> sensitivity;
};

/// Everything the check of one unit needs that does not depend on the unit: prepared once per
/// profile version x test x sample grid and shared, read-only, by any number of threads.
struct Benchmark {
  std::string profile;    ///< profile name
  std::string test;       ///< profile test
  double duration = 0;    ///< of the test's excitation [s]
  std::vector<double> t;  ///< the sample grid [s], clamped into [0, duration] as measured traces
  std::uint64_t grid_hash = 0;  ///< SampleGridHash of the grid as given to PrepareBenchmark
  Trace response;  ///< the benchmark response at t, sensor effects applied (all model channels)
  TestBands bands;
  std::vector<BenchmarkParameter> parameters;  ///< the banded parameters, in band order

  /// True if a measured trace with sample times `times` (as read, before clamping) is checked
  /// on exactly this grid, i.e. this benchmark may be reused for it.
  bool MatchesGrid(std::span<const double> times) const;
  /// [bytes] its samples take (grid, response, sensitivities): what a cache of them holds.
  std::size_t Bytes() const;
};

/// A hash of sample times (FNV-1a over their bit patterns), for caching benchmarks by grid;
/// equal hashes are confirmed with Benchmark::MatchesGrid.
std::uint64_t SampleGridHash(std::span<const double> times);

/// A measured trace whose sample grid is not its test's: answered before any simulation,
/// cache entry or lag search (an HTTP 422 `grid_mismatch`).
class GridMismatchError : public InputError {
 public:
  using InputError::InputError;
};

/// Checks that sample times `t` are the grid of `spec` as a station samples it, so that the
/// work a trace causes is bounded by the test, not by the trace: at least 2 samples, at most
/// duration x sample_rate + 1 (plus a margin of 2 + 0.1 %), the mean sample interval within
/// 2 % of 1 / sample_rate, and every time within [0, duration] (one rounding of slack).
/// Throws GridMismatchError naming what differs.
void CheckTestGrid(const TestSpec& spec, std::span<const double> t, const std::string& source);

/// The benchmark response of `test` at sample times `t`: the profile's model at its nominal
/// parameters, simulated as the lab does (LabSimulationOptions), sensor effects applied. Throws
/// InputError for an unknown test or a bad grid (empty, not increasing, outside the test's
/// duration), NumericalError if the model diverges.
/// `deadline`: a simulation still running then stops with DeadlineExceeded; `cancel` (not
/// owned): once set, it stops with Cancelled (SimulationOptions::cancel).
Trace BenchmarkResponse(
    const Profile& profile, const std::string& test, const std::vector<double>& t,
    const std::string& source,
    std::chrono::steady_clock::time_point deadline = std::chrono::steady_clock::time_point::max(),
    const std::atomic<bool>* cancel = nullptr);

/// Prepares the check of `test` on sample grid `t`: the benchmark response, the parsed bands
/// and, for each banded parameter, secant sensitivities of every channel from two more
/// simulations at nominal +- h. h is a quarter of the band width, at least 5 % of |nominal|
/// (shrunk to keep nominal +- h within the parameter's bounds); see check.cpp for why a secant
/// and not a derivative. Throws as BenchmarkResponse and CheckBandsAgainstModel, GridMismatchError
/// for a grid that is not the test's (CheckTestGrid), and DeadlineExceeded for a simulation still
/// running at `deadline` (Cancelled once `cancel` is set).
std::shared_ptr<const Benchmark> PrepareBenchmark(
    const Profile& profile, const std::string& test, const std::vector<double>& t,
    const std::string& source,
    std::chrono::steady_clock::time_point deadline = std::chrono::steady_clock::time_point::max(),
    const std::atomic<bool>* cancel = nullptr);

struct Violation {
  ViolationKind kind = ViolationKind::kEnvelope;
  std::string name;  ///< channel, metric ("rms.T_tb", "theta_sw_final") or parameter address
  double value = 0;  ///< the measured value (envelope: the largest |dev| outside the band)
  double limit = 0;  ///< the limit it broke (envelope: the allowed |dev| at the worst sample)
  double t_from = 0, t_to = 0;  ///< time range [s] (the whole trace for a metric)
  std::string message;          ///< in words, with units, e.g. "worm friction F_C = 2.1x nominal"
};

/// How much work the check may spend on a failed unit.
struct CheckOptions {
  /// Search the probable causes of a failed unit (FindProbableCauses). Off where many stored
  /// units are re-checked at once (a draft profile's replay, teach-in): there the verdict and
  /// the bands matter, and a cause search per failed unit would not.
  bool probable_causes = true;
  /// The wall-clock guard of that search [s] (ProbableCauseOptions::guard_seconds): a search
  /// still running then stops and is `partial`. What bounds a normal search is its work,
  /// `probable_causes.max_evaluations` of the profile, so its answer is the same on any machine;
  /// the guard is about 10x what that takes, for a machine far slower or more loaded than the
  /// line's. <= 0: the default.
  double cause_budget_seconds = kDefaultCauseGuardSeconds;
  int cause_threads = 1;  ///< threads of that search (the answer does not depend on them)
  /// The search's work bound in model evaluations; 0: the profile's
  /// (Profile::cause_max_evaluations), else kDefaultCauseEvaluations.
  int cause_max_evaluations = 0;
};

/// The work bound of a cause search of `profile`: `requested` if > 0, else the profile's
/// `probable_causes.max_evaluations`, else kDefaultCauseEvaluations.
int CauseMaxEvaluations(const Profile& profile, int requested = 0);

struct CheckResult {
  Verdict verdict = Verdict::kInvalid;
  std::string reason;   ///< for "invalid": "input_mismatch"; else empty
  std::string message;  ///< one sentence
  std::string test;
  std::vector<Violation> violations;
  /// Every computed metric, SI. metrics.parameters.NAME = {method: "linear" | "fit", value,
  /// nominal, std_error, identifiable, unit}; a "fit" also carries the linear estimate and why
  /// it was not trusted (`linear`, `escalated`).
  nlohmann::json metrics = nlohmann::json::object();
  /// verdict "fail" only (pass and invalid: always empty): the effects or parameter drifts that
  /// best explain the unit's deviation from its benchmark, best first, from a screening of the
  /// model library on the unit's own trace (FindProbableCauses) with the test's banded
  /// parameters as competing candidates. Empty for a failed unit when nothing in the library
  /// explains a material share (>= 25 %) of the deviation, or the search was switched off.
  std::vector<ProbableCause> probable_causes;
  /// How that search went (searched = false: no search, i.e. not a failed unit or switched
  /// off): the evaluations it used of those allowed, and whether its wall-clock guard stopped
  /// it (`partial`: the causes come from what it reached, and the message says so).
  bool causes_searched = false;
  ProbableCauseSearch cause_search;
  double cause_budget_seconds = 0;  ///< the search's guard [s] (CheckOptions)
};

/// Refuses a benchmark prepared for another profile, test or grid than the measurement's (a
/// measurement as CheckMeasurement returns it): std::invalid_argument, a caller's mistake.
void RequireBenchmarkOf(const Profile& profile, const Measurement& m, const Benchmark& b);

/// What a probable cause is in the words of the line ("rack friction", "worm friction Coulomb
/// friction force"): the effect's or parameter's physics, not its type name; "" if there is
/// nothing to add. What CheckUnit puts in ProbableCause::physics.
std::string CausePhysics(const Profile& profile, const ProbableCause& cause);

/// "rack friction rack_coulomb F = 52 N": the physics, the name an engineer types, the values
/// (how a check's message names its top cause).
std::string CauseInWords(const Profile& profile, const ProbableCause& cause);

/// Checks one measured trace (its `# test:` names the profile test) against a benchmark
/// prepared from the same profile for that test and the trace's grid. Safe to call from many
/// threads at once on one Benchmark. Throws InputError for bad input (no test, unknown test,
/// missing channel, too few samples); a T_in that does not follow the excitation is the verdict
/// "invalid", not an error. Throws std::invalid_argument if the benchmark belongs to another
/// profile or test or another grid (MatchesGrid): a caller's mistake, not the unit's.
///
/// A failed unit also gets its probable causes (CheckOptions): the message then leads with the
/// top cause in physical terms, and a parameter violation whose parameter is not the top cause
/// says so (its value comes from a fit that frees only the banded parameters, which soaks up
/// whatever else is wrong with the unit). A passing unit costs no more than without.
CheckResult CheckUnit(const Profile& profile, const Trace& measured, const Benchmark& benchmark,
                      const std::string& source, const CheckOptions& options = {});

/// Convenience: prepares the benchmark for the trace's test and grid, then checks (what
/// `epsqc check` does for one file). Also throws InputError naming the field if the test's bands
/// are malformed.
CheckResult CheckUnit(const Profile& profile, const Trace& measured, const std::string& source,
                      const CheckOptions& options = {});

// ---------------------------------------------------------------------------------------------
// The envelope, sample by sample: what the verdict judged, for a person to look at.

/// The deviation |meas - bench| an envelope band allows at time `t` [s] where the benchmark
/// response is `bench`: abs + rel * |bench|, with the abs/rel of the window holding at t
/// (EnvelopeBand::WindowAt), the band's own where none does [channel unit, SI].
double AllowedDeviation(const EnvelopeBand& band, double t, double bench);

/// One channel's envelope evaluated at every sample: the one evaluation the verdict
/// (metrics.envelope.CH, the channel's violation) and the envelope view share.
struct EnvelopeSamples {
  std::vector<double> allowed;       ///< AllowedDeviation at every sample [channel unit]
  std::vector<std::size_t> outside;  ///< ascending indices k with |y_k - bench_k| > allowed_k
};

/// Evaluates `band` on sample times `t` [s] (the check's grid: clamped into the test), the
/// measured channel `y` and the benchmark response `bench` (all of one length). A sample is
/// outside when |y - bench| > allowed (a deviation exactly at the limit is inside).
EnvelopeSamples EvaluateEnvelope(const EnvelopeBand& band, std::span<const double> t,
                                 std::span<const double> y, std::span<const double> bench);

/// One compared channel of a unit, sample by sample on the check's grid.
struct EnvelopeChannelView {
  std::string channel;
  std::string unit;  ///< its SI unit ("N*m", "rad", ...)
  std::vector<double> measured, bench;
  std::vector<double> residual;  ///< measured - bench
  /// The channel's band; nothing: the test has no envelope on this channel (then lower, upper
  /// and outside are empty).
  std::optional<EnvelopeBand> band;
  std::vector<double> lower, upper;  ///< bench -+ AllowedDeviation
  std::vector<std::size_t> outside;  ///< EvaluateEnvelope's: the samples the verdict counted
};

/// What the envelope check of one trace saw: built by the same steps as CheckUnit (the trace
/// checked and its t clamped by CheckMeasurement, the same benchmark, the same channels, the
/// same EvaluateEnvelope), so outside.size() of a banded channel is exactly the check's
/// metrics.envelope.CH.samples_outside. No lag is compensated: sample k is compared with the
/// benchmark's sample k, as the verdict does (the lag is a metric of its own).
struct EnvelopeView {
  std::string test;
  std::vector<double> t;  ///< the grid [s]
  /// The compared channels (ComparedChannels: those of the trace the model produces, without t
  /// and T_in) in the trace's column order, or the selected ones.
  std::vector<EnvelopeChannelView> channels;
  /// False when T_in does not follow the excitation: the verdict is "invalid" and judged no
  /// envelope; the view then shows what the envelope would have counted, and why it did not.
  bool judged = true;
  std::string input_mismatch;  ///< why not judged (the check's message), else empty
};

/// The envelope view of `measured` against `benchmark` (prepared as for CheckUnit). `only`:
/// the channels to include (each must be a compared channel of the trace; empty: all). Throws
/// as CheckUnit: InputError for bad input (an unselectable channel names field "channels"),
/// std::invalid_argument for a benchmark of another profile, test or grid. Simulates nothing.
EnvelopeView BuildEnvelopeView(const Profile& profile, const Trace& measured,
                               const Benchmark& benchmark, const std::string& source,
                               const std::vector<std::string>& only = {});

/// {"verdict", "test", "message", "reason"?, "violations", "metrics", "probable_causes"}:
/// probable_causes is always an array (ProbableCausesToJson), empty unless the verdict is fail;
/// a searched (failed) unit also has "probable_cause_search" (ProbableCauseSearchToJson: no
/// wall-clock time, so the JSON of a search the guard did not stop is reproducible).
nlohmann::json CheckResultToJson(const CheckResult& r);
std::string CheckResultText(const CheckResult& r);

}  // namespace epsqc
