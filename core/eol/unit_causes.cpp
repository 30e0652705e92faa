#include "core/eol/unit_causes.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "core/common/error.hpp"
#include "core/common/format.hpp"
#include "core/ident/measurements.hpp"

namespace epsqc {
namespace {

// Where a test comes in the search: its place in the plan, then the tests outside it by name.
struct TestOrder {
  std::size_t plan_position;
  std::string test;
  std::size_t given;  // the caller's index: a test given twice keeps the caller's order
  auto operator<=>(const TestOrder&) const = default;
};

}  // namespace

UnitCauses FindUnitCauses(const Profile& profile, const std::vector<UnitTestTrace>& traces,
                          const UnitCauseOptions& options) {
  UnitCauses out;
  std::vector<std::pair<TestOrder, Measurement>> checked;
  std::vector<std::string> banded;
  for (std::size_t k = 0; k < traces.size(); ++k) {
    const UnitTestTrace& u = traces[k];
    std::string mismatch;
    Measurement m = CheckMeasurement(profile, u.measured, u.source, &mismatch);
    if (u.benchmark == nullptr) {
      throw std::invalid_argument("FindUnitCauses: no benchmark for " + u.source + " (test '" +
                                  m.test + "')");
    }
    RequireBenchmarkOf(profile, m, *u.benchmark);
    if (!mismatch.empty()) {
      out.skipped.push_back({m.test, u.source, "input_mismatch", mismatch});
      continue;
    }
    for (const ParameterBand& p : u.benchmark->bands.parameters) {
      if (std::find(banded.begin(), banded.end(), p.name) == banded.end()) banded.push_back(p.name);
    }
    const auto in_plan = std::find(profile.test_plan.begin(), profile.test_plan.end(), m.test);
    TestOrder order{static_cast<std::size_t>(in_plan - profile.test_plan.begin()), m.test, k};
    if (in_plan != profile.test_plan.end()) order.test.clear();  // the plan's order decides
    checked.emplace_back(std::move(order), std::move(m));
  }
  std::stable_sort(checked.begin(), checked.end(),
                   [](const auto& a, const auto& b) { return a.first < b.first; });
  std::vector<Measurement> runs;
  for (auto& [order, m] : checked) {
    out.tests.push_back(m.test);
    runs.push_back(std::move(m));
  }
  std::sort(banded.begin(), banded.end());  // independent of the traces' order too
  ProbableCauseOptions po;
  po.guard_seconds = options.guard_seconds > 0 ? options.guard_seconds : kDefaultCauseGuardSeconds;
  po.max_evaluations = CauseMaxEvaluations(profile, options.max_evaluations);
  po.threads = std::max(1, options.threads);
  po.extra_parameters = banded;
  if (!runs.empty()) {
    out.causes = FindProbableCauses(profile, runs, po, &out.search);
    for (ProbableCause& c : out.causes) c.physics = CausePhysics(profile, c);
  }
  std::string over;
  for (std::size_t k = 0; k < out.tests.size(); ++k) {
    over += (k == 0 ? "" : k + 1 == out.tests.size() ? " and " : ", ") + out.tests[k];
  }
  if (runs.empty()) {
    out.message = "no probable cause searched: no trace of the unit follows its test's excitation";
  } else if (!out.causes.empty()) {
    const ProbableCause& top = out.causes.front();
    out.message = "probable cause over " + over + ": " + CauseInWords(profile, top) +
                  " (explains " + std::to_string(std::lround(100 * top.explained)) +
                  " % of the deviation)";
  } else {
    out.message = "no probable cause over " + over +
                  ": no library effect or parameter explains a material share of the deviation";
  }
  if (const std::string note = ProbableCauseSearchNote(out.search); !note.empty()) {
    out.message += " " + note;
  }
  return out;
}

nlohmann::json UnitCausesToJson(const UnitCauses& c) {
  nlohmann::json skipped = nlohmann::json::array();
  for (const SkippedTest& s : c.skipped) {
    skipped.push_back(
        {{"test", s.test}, {"source", s.source}, {"reason", s.reason}, {"message", s.message}});
  }
  nlohmann::json search = ProbableCauseSearchToJson(c.search);
  search["tests"] = c.tests;
  return {{"probable_causes", ProbableCausesToJson(c.causes)},
          {"probable_cause_search", std::move(search)},
          {"skipped", std::move(skipped)},
          {"message", c.message}};
}

}  // namespace epsqc
