#include "server/api/reevaluation.hpp"

#include <map>

#include "core/common/error.hpp"
#include "core/eol/check.hpp"
#include "server/api/app.hpp"

namespace epsqc::api {

using nlohmann::json;

json Reevaluate(const std::string& profile, const ReevaluationInput& input, db::Store& store,
                std::chrono::steady_clock::time_point deadline, const std::atomic<bool>& cancel,
                const std::function<void(std::size_t done)>& progress) {
  const Profile& draft = input.draft;
  json counts_now = {{"pass", 0}, {"fail", 0}, {"invalid", 0}};
  json counts_draft = counts_now;
  json changed = json::array();
  json reasons = json::object();
  // Benchmarks of the draft by test and grid, for this job only (a draft is not cached).
  std::map<std::pair<std::string, std::uint64_t>, std::shared_ptr<const Benchmark>> prepared;
  std::size_t done = 0;
  for (const db::MeasurementRow& row : input.rows) {
    if (cancel) throw Cancelled("re-evaluated " + std::to_string(done) + " measurements");
    if (std::chrono::steady_clock::now() > deadline) {
      throw DeadlineExceeded("re-evaluated " + std::to_string(done) + " of " +
                             std::to_string(input.rows.size()) +
                             " measurements; narrow from/to, line or test");
    }
    Verdict verdict = Verdict::kInvalid;
    std::string first;
    const auto m = store.GetMeasurement(row.id);
    if (!m) {
      // Gone since the job was queued: invalid with the draft, and said why.
      first = "measurement " + std::to_string(row.id) + " is no longer stored";
    } else if (!draft.tests.contains(row.test)) {
      first = "the draft has no test '" + row.test + "'";
    } else {
      const std::string source = "measurement " + std::to_string(row.id);
      const std::vector<double>& t = m->trace.channel("t");
      auto& benchmark = prepared[{row.test, SampleGridHash(t)}];
      try {
        if (!benchmark || !benchmark->MatchesGrid(t)) {
          benchmark = PrepareBenchmark(draft, row.test, t, source, deadline, &cancel);
        }
        CheckOptions verdict_only;
        verdict_only.probable_causes = false;
        const CheckResult r = CheckUnit(draft, m->trace, *benchmark, source, verdict_only);
        verdict = r.verdict;
        if (!r.violations.empty()) {
          first = r.violations.front().message;
          for (const auto& v : r.violations) {
            const std::string key = std::string(ViolationKindName(v.kind)) + ":" + v.name;
            reasons[key] = reasons.value(key, 0) + 1;
          }
        } else if (!r.reason.empty()) {
          first = r.reason;
        }
      } catch (const InputError& e) {
        // A stored trace the draft cannot check (another grid, a channel it lacks): invalid
        // with the draft, which is what the engineer needs to know.
        verdict = Verdict::kInvalid;
        first = e.what();
      }
    }
    const std::string before(VerdictName(row.verdict)), after(VerdictName(verdict));
    counts_now[before] = counts_now[before].get<int>() + 1;
    counts_draft[after] = counts_draft[after].get<int>() + 1;
    if (verdict != row.verdict) {
      changed.push_back({{"id", row.id},
                         {"serial", row.serial},
                         {"test", row.test},
                         {"measured_at", times::FormatIsoUtc(row.measured_at)},
                         {"stored", before},
                         {"draft", after},
                         {"first_violation", first}});
    }
    progress(++done);
  }
  return {{"profile", profile},
          {"draft", input.draft_label},
          {"measurements", input.rows.size()},
          {"stored", counts_now},
          {"with_draft", counts_draft},
          {"changed", changed},
          {"violations_by_band", reasons}};
}

}  // namespace epsqc::api
