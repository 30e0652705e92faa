#pragma once
/// The verdict on a *unit* (a serial) over the tests of its test plan: what the line ships or
/// rejects. One definition, used by everything that sums up units (the unit page, the shift
/// report, the units search, the exports, the metrics, SPC's unit counts; docs/shift-reports.md):
///
///   the last result of each required test decides (results in measurement order: measured_at,
///   then the order they were stored in);
///   pass        every required test's last result passed;
///   fail        some required test's last result failed;
///   invalid     none failed, and some required test's last result is invalid (the station did
///               not apply the excitation: the unit must be tested again, it did not fail);
///   incomplete  none failed or is invalid, and some required test has no result yet (a unit
///               still at the station, or one that skipped a test).
///
/// A *retest* is another result of the same test for the same serial. A unit passed at *first
/// pass* when every required test passed at its first attempt. Results of a test outside the
/// plan are listed but decide nothing.

#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/eol/verdict.hpp"

namespace epsqc {

/// A unit's verdict over its test plan (see the file comment).
enum class UnitVerdict { kPass, kFail, kInvalid, kIncomplete };
inline constexpr std::array<std::string_view, 4> kUnitVerdictNames = {"pass", "fail", "invalid",
                                                                      "incomplete"};

/// "pass", "fail", "invalid", "incomplete".
constexpr std::string_view UnitVerdictName(UnitVerdict verdict) {
  return kUnitVerdictNames[static_cast<std::size_t>(verdict)];
}
/// The unit verdict of that name, or nothing.
constexpr std::optional<UnitVerdict> ParseUnitVerdict(std::string_view name) {
  for (std::size_t i = 0; i < kUnitVerdictNames.size(); ++i) {
    if (kUnitVerdictNames[i] == name) return static_cast<UnitVerdict>(i);
  }
  return std::nullopt;
}

/// One result of the unit, as the verdict needs it. `index` is the caller's: it comes back in
/// UnitTestState so the caller finds its rows (a measurement id, a position in a vector).
struct UnitResultRef {
  std::string test;
  Verdict verdict = Verdict::kInvalid;
  std::int64_t index = 0;
};

/// What the unit did in one test.
struct UnitTestState {
  std::string test;
  bool required = false;  ///< in the test plan
  int attempts = 0;       ///< results of this test (0: not run yet)
  std::optional<Verdict> first, last;
  std::optional<std::int64_t> first_index, last_index;  ///< the caller's `index` of those
};

/// The unit verdict and how it came about.
struct UnitJudgement {
  UnitVerdict verdict = UnitVerdict::kIncomplete;
  /// The plan's tests in plan order, then the tests outside the plan in the order first run.
  std::vector<UnitTestState> tests;
  /// Every required test passed at its first attempt.
  bool first_pass = false;
  /// Some test (of the plan or not) has more than one result.
  bool retested = false;
  /// Results beyond each test's first.
  int retest_results = 0;
  /// The required test that decided a fail or an invalid: the first in plan order whose last
  /// result failed (fail) or is invalid (invalid); nothing for pass and incomplete.
  std::optional<std::string> deciding_test;
  /// Required tests with no result, in plan order.
  std::vector<std::string> missing;

  /// The state of `test`, or nullptr if the unit has neither run it nor is it required.
  const UnitTestState* Test(std::string_view test) const;
};

/// The unit verdict of a serial whose results are `results`, in measurement order, under the
/// test plan `plan` (its required tests; an empty plan judges nothing: incomplete).
UnitJudgement JudgeUnit(const std::vector<std::string>& plan,
                        const std::vector<UnitResultRef>& results);

}  // namespace epsqc
