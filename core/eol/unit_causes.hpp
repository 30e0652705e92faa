#pragma once
/// The probable causes of a *unit* (a serial): one search over the traces of all the tests it
/// ran (pulse and chirp of the paper profile's plan), so the unit gets one answer, not one per
/// test that may disagree (docs/check.md, "One screening over all of a unit's traces").
///
/// Every trace is checked as CheckUnit checks it (CheckMeasurement: its test, its channels, its
/// excitation) against the benchmark prepared for its test and grid. The search is
/// FindProbableCauses over all of them together: the candidates are the library effects the
/// profile lacks, its drift parameters, the banded parameters of every test, and the worm gear's
/// friction level; each candidate is simulated on every test at once, and its chi2 is the sum
/// over all traces, each channel weighted by its noise pooled over the traces (EstimateNoise).
/// The work is bounded by the profile's `probable_causes.max_evaluations`, so the answer is the
/// same on any machine and at any thread count; a wall-clock guard only marks a search that
/// overran it `partial`.
///
/// No HTTP, no SQL: the daemon gives it the unit's traces and the benchmarks it has cached.

#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/eol/check.hpp"
#include "core/ident/screening.hpp"
#include "core/model/profile.hpp"
#include "core/trace/trace.hpp"

namespace epsqc {

/// One test of the unit: its measured trace as the station sent it (`# test:` names the test)
/// and the benchmark prepared for that test and the trace's grid (PrepareBenchmark, as CheckUnit
/// takes it).
struct UnitTestTrace {
  Trace measured;
  std::shared_ptr<const Benchmark> benchmark;
  std::string source;  ///< names the trace in errors (a file name, "measurement 42")
};

struct UnitCauseOptions {
  int threads = 1;  ///< threads of the search; the answer does not depend on them
  /// Wall-clock guard [s] (CheckOptions::cause_budget_seconds): a search still running then
  /// stops and is `partial`. It never decides a normal answer; <= 0: the default guard.
  double guard_seconds = kDefaultCauseGuardSeconds;
  /// Model evaluations of the search; 0: the profile's `probable_causes.max_evaluations`
  /// (Profile::cause_max_evaluations), else kDefaultCauseEvaluations.
  int max_evaluations = 0;
};

/// A test given but not searched: its trace's T_in does not follow the test's excitation (a
/// result "invalid", reason input_mismatch), so its samples say nothing about the unit.
struct SkippedTest {
  std::string test, source, reason, message;
};

struct UnitCauses {
  /// Best first, at most 3, each with its `physics` (the line's words, as CheckUnit sets it).
  /// Empty when nothing explains a material share of the unit's deviation over all its traces
  /// (a good unit), or when no trace could be searched.
  std::vector<ProbableCause> causes;
  ProbableCauseSearch search;  ///< evaluations used and allowed, partial, candidates, ...
  std::vector<std::string> tests;     ///< the tests searched together, in the order searched
  std::vector<SkippedTest> skipped;   ///< the traces left out, and why
  std::string message;  ///< one sentence: the top cause in the line's words, or "none"
};

/// One probable-cause search over all of `traces` (see the file comment). The traces are
/// searched in the profile's test_plan order (tests outside the plan after it, by name; a test
/// given twice in the order given), so the answer does not depend on the order the caller lists
/// them in. Throws InputError for bad input (a trace CheckUnit would refuse: no or an unknown
/// test, a missing channel, too few samples), std::invalid_argument for a missing benchmark or
/// one of another profile, test or grid (as CheckUnit). Never throws for numerical trouble or
/// the guard. Meant for a unit whose verdict is fail; a good unit gets no cause (at the cost
/// of a baseline simulation of every test).
UnitCauses FindUnitCauses(const Profile& profile, const std::vector<UnitTestTrace>& traces,
                          const UnitCauseOptions& options = {});

/// {"probable_causes": [...] (ProbableCausesToJson, the shape of a check result's),
///  "probable_cause_search": {"evaluations", "max_evaluations", "partial", "candidates",
///  "screened", "refined", "guard_s", "tests": [...]}, "skipped": [{"test", "source",
///  "reason", "message"}], "message"}. No wall-clock time: the JSON of a search that was not
/// partial is reproducible bit for bit.
nlohmann::json UnitCausesToJson(const UnitCauses& causes);

}  // namespace epsqc
