#include "server/api/unit_causes.hpp"

#include <algorithm>
#include <vector>

#include "core/common/error.hpp"
#include "core/eol/unit_causes.hpp"
#include "core/eol/unit_verdict.hpp"

namespace epsqc::api {

using nlohmann::json;

std::optional<UnitCauseSearch> SearchUnitCauses(db::Store& store, BenchmarkCache& benchmarks,
                                                const CachedVersion& version,
                                                const std::string& serial, const std::string& test,
                                                Verdict verdict, db::Time measured_at,
                                                const Trace& trace, double guard_seconds,
                                                std::chrono::steady_clock::time_point deadline) {
  const Profile& profile = version.profile;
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

  // The last trace of each required test with its benchmark on its grid (an invalid one
  // measured nothing of the unit and is left out; FindUnitCauses leaves out any other whose
  // T_in does not follow its excitation).
  std::vector<UnitTestTrace> traces;
  json ids = json::array();
  for (const UnitTestState& s : unit.tests) {
    if (!s.required || !s.last_index || s.last == Verdict::kInvalid) continue;
    UnitTestTrace t;
    if (*s.last_index >= 0) {
      const auto m = store.GetMeasurement(*s.last_index);
      if (!m) continue;
      t.measured = m->trace;
      t.source = "measurement " + std::to_string(*s.last_index);
      ids.push_back(*s.last_index);
    } else {
      t.measured = trace;
      t.source = "this measurement";
    }
    if (!t.measured.meta("test")) t.measured.set_meta("test", s.test);
    try {
      t.benchmark = benchmarks.Prepared(version, s.test, t.measured.channel("t"), deadline);
    } catch (const InputError&) {
      continue;  // checked against another version, on a grid this one does not accept
    }
    traces.push_back(std::move(t));
  }
  if (traces.size() < 2) return std::nullopt;  // one trace: its result's own causes say it all
  UnitCauseOptions options;
  options.threads = 1;  // the daemon checks units in parallel; the answer does not depend on it
  options.guard_seconds = guard_seconds;
  json found;
  try {
    found = UnitCausesToJson(FindUnitCauses(profile, traces, options));
  } catch (const InputError&) {
    return std::nullopt;  // a stored trace this version cannot read: the results keep theirs
  }
  UnitCauseSearch out;
  out.probable_causes = found["probable_causes"];
  out.search = found["probable_cause_search"];
  out.search["measurements"] = ids;
  out.search["skipped"] = found["skipped"];
  out.search["message"] = found["message"];
  return out;
}

}  // namespace epsqc::api
