#include "core/eol/unit_verdict.hpp"

#include <algorithm>

namespace epsqc {
namespace {

UnitTestState NewTest(const std::string& test, bool required) {
  UnitTestState s;
  s.test = test;
  s.required = required;
  return s;
}

}  // namespace

const UnitTestState* UnitJudgement::Test(std::string_view test) const {
  for (const UnitTestState& s : tests) {
    if (s.test == test) return &s;
  }
  return nullptr;
}

UnitJudgement JudgeUnit(const std::vector<std::string>& plan,
                        const std::vector<UnitResultRef>& results) {
  UnitJudgement j;
  // The plan's tests first (in plan order; a name listed twice counts once).
  for (const std::string& test : plan) {
    if (j.Test(test) == nullptr) j.tests.push_back(NewTest(test, true));
  }
  // Every result, in measurement order: the first and the last of each test.
  for (const UnitResultRef& r : results) {
    auto it = std::find_if(j.tests.begin(), j.tests.end(),
                           [&](const UnitTestState& s) { return s.test == r.test; });
    if (it == j.tests.end()) {
      j.tests.push_back(NewTest(r.test, false));
      it = std::prev(j.tests.end());
    }
    if (it->attempts == 0) {
      it->first = r.verdict;
      it->first_index = r.index;
    }
    it->last = r.verdict;
    it->last_index = r.index;
    ++it->attempts;
  }

  bool any_fail = false, any_invalid = false, any_missing = false, all_first = !plan.empty();
  std::optional<std::string> first_failed, first_invalid;
  for (const UnitTestState& s : j.tests) {
    if (s.attempts > 1) {
      j.retested = true;
      j.retest_results += s.attempts - 1;
    }
    if (!s.required) continue;
    if (s.attempts == 0) {
      any_missing = true;
      all_first = false;
      j.missing.push_back(s.test);
      continue;
    }
    if (*s.first != Verdict::kPass) all_first = false;
    if (*s.last == Verdict::kFail) {
      any_fail = true;
      if (!first_failed) first_failed = s.test;
    } else if (*s.last == Verdict::kInvalid) {
      any_invalid = true;
      if (!first_invalid) first_invalid = s.test;
    }
  }
  if (any_fail) {
    j.verdict = UnitVerdict::kFail;
    j.deciding_test = first_failed;
  } else if (any_invalid) {
    j.verdict = UnitVerdict::kInvalid;
    j.deciding_test = first_invalid;
  } else if (any_missing || plan.empty()) {
    j.verdict = UnitVerdict::kIncomplete;
  } else {
    j.verdict = UnitVerdict::kPass;
  }
  // Literally (interface.md): every required test's first result passed. A unit that passed
  // at first and failed a later retest of the same test counts here and is failed.
  j.first_pass = all_first;
  return j;
}

}  // namespace epsqc
