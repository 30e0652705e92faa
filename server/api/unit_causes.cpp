#include "server/api/unit_causes.hpp"

#include <algorithm>
#include <vector>

#include "core/eol/unit_verdict.hpp"
#include "core/ident/screening.hpp"

namespace epsqc::api {

using nlohmann::json;

std::optional<UnitCauseSearch> SearchUnitCauses(db::Store& store, const Profile& profile,
                                                const std::string& serial,
                                                const std::string& test, Verdict verdict,
                                                db::Time measured_at, const Trace& trace,
                                                double guard_seconds) {
  // The unit's results in measurement order, this one among them (index -1: not stored yet).
  db::MeasurementQuery q;
  q.serials = {serial};
  q.limit = 10000;
  std::vector<db::MeasurementRow> rows = store.ListMeasurements(q);
  std::stable_sort(rows.begin(), rows.end(), [](const auto& a, const auto& b) {
    return a.measured_at != b.measured_at ? a.measured_at < b.measured_at : a.id < b.id;
  });
  std::vector<UnitResultRef> refs;
  bool placed = false;
  for (const db::MeasurementRow& row : rows) {
    if (!placed && row.measured_at > measured_at) {
      refs.push_back({test, verdict, -1});
      placed = true;
    }
    refs.push_back({row.test, row.verdict, row.id});
  }
  if (!placed) refs.push_back({test, verdict, -1});
  const UnitJudgement unit = JudgeUnit(profile.test_plan, refs);
  if (unit.verdict != UnitVerdict::kFail || !unit.missing.empty()) return std::nullopt;

  // The last trace of each required test, as the check reads it (an invalid one measured
  // nothing of the unit and is left out).
  std::vector<Measurement> runs;
  json ids = json::array(), tests = json::array();
  ProbableCauseOptions options;
  options.budget_seconds = guard_seconds;
  options.threads = 1;  // the daemon checks units in parallel
  for (const UnitTestState& s : unit.tests) {
    if (!s.required || !s.last_index || s.last == Verdict::kInvalid) continue;
    Trace stored;
    if (*s.last_index >= 0) {
      const auto m = store.GetMeasurement(*s.last_index);
      if (!m) continue;
      stored = m->trace;
      ids.push_back(*s.last_index);
    }
    const Trace& t = *s.last_index >= 0 ? stored : trace;
    try {
      runs.push_back(CheckMeasurement(profile, t, "measurement of " + s.test));
    } catch (const InputError&) {
      continue;  // checked against another version whose grid or excitation this one lacks
    }
    tests.push_back(s.test);
    const TestSpec& spec = profile.Test(s.test);
    if (spec.bands) {
      for (const ParameterBand& p : spec.bands->parameters) {
        if (std::find(options.extra_parameters.begin(), options.extra_parameters.end(), p.name) ==
            options.extra_parameters.end()) {
          options.extra_parameters.push_back(p.name);
        }
      }
    }
  }
  if (runs.size() < 2) return std::nullopt;  // one trace: its result's own causes say it all
  ProbableCauseSearch how;
  UnitCauseSearch out;
  out.probable_causes = ProbableCausesToJson(FindProbableCauses(profile, runs, options, &how));
  out.search = {{"measurements", ids},
                {"tests", tests},
                {"partial", how.partial},
                {"candidates", how.candidates},
                {"screened", how.screened},
                {"refined", how.refined}};
  return out;
}

}  // namespace epsqc::api
