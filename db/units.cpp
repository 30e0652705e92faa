#include "db/units.hpp"

#include <algorithm>

#include "core/common/error.hpp"
#include "core/model/profile.hpp"
#include "db/rows.hpp"

namespace epsqc::db::units {

using nlohmann::json;
using rows::FromMs;
using rows::Row;
using rows::ToMs;

std::vector<std::string> PlanOfVersion(Database& db, std::int64_t version_id) {
  Statement s(db, "SELECT tests, extra FROM profile_versions WHERE id = ?1");
  s.BindInt(1, version_id);
  if (!s.Step()) return {};
  Row r(s);
  json doc = json::object();
  doc["tests"] = r.Json();
  const json extra = r.Json();
  if (!doc["tests"].is_object()) return {};
  if (extra.is_object() && extra.contains("test_plan")) doc["test_plan"] = extra["test_plan"];
  try {
    return TestPlanOfDocument(doc, "profile version " + std::to_string(version_id));
  } catch (const InputError&) {
    // A version stored before plans were checked, with a plan naming no test of it: every test.
    doc.erase("test_plan");
    return TestPlanOfDocument(doc, "profile version " + std::to_string(version_id));
  }
}

std::optional<JudgedUnit> Judge(Database& db, const std::string& serial,
                                std::optional<std::pair<std::int64_t, Verdict>> pending) {
  // Measurement order (time, then id); a measurement of this transaction without its result yet
  // is `pending`.
  Statement s(db,
              "SELECT m.id, m.test, r.verdict, m.profile_version_id FROM measurements m "
              "LEFT JOIN results r ON r.measurement_id = m.id WHERE m.serial = ?1 "
              "ORDER BY m.measured_at_ms, m.id");
  s.BindText(1, serial);
  std::vector<UnitResultRef> results;
  std::int64_t last_id = 0, last_version = 0;
  while (s.Step()) {
    Row r(s);
    const std::int64_t id = r.Int();
    const std::string test = r.Text();
    const std::optional<std::string> verdict_name = r.OptionalText();
    const std::int64_t version_id = r.Int();
    std::optional<Verdict> verdict;
    if (verdict_name) verdict = ParseVerdict(*verdict_name);
    if (!verdict && pending && pending->first == id) verdict = pending->second;
    if (!verdict) continue;
    results.push_back({test, *verdict, id});
    if (id > last_id) {
      last_id = id;
      last_version = version_id;
    }
  }
  if (results.empty()) return std::nullopt;
  JudgedUnit u;
  u.serial = serial;
  u.plan = PlanOfVersion(db, last_version);
  u.plan_version_id = last_version;
  u.last_measurement_id = last_id;
  u.judgement = JudgeUnit(u.plan, results);
  return u;
}

void Write(Database& db, const JudgedUnit& u, Time at, const json& probable_causes,
           const json& cause_search) {
  const UnitJudgement& j = u.judgement;
  Statement s(db,
              "INSERT INTO units (serial, verdict, deciding_test, first_pass, plan_version_id, "
              "last_measurement_id, updated_at_ms, probable_causes, cause_search) "
              "VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9) ON CONFLICT (serial) DO UPDATE SET "
              "verdict = excluded.verdict, deciding_test = excluded.deciding_test, "
              "first_pass = excluded.first_pass, plan_version_id = excluded.plan_version_id, "
              "last_measurement_id = excluded.last_measurement_id, "
              "updated_at_ms = excluded.updated_at_ms, probable_causes = excluded.probable_causes, "
              "cause_search = excluded.cause_search");
  s.BindText(1, u.serial).BindText(2, UnitVerdictName(j.verdict));
  if (j.deciding_test) {
    s.BindText(3, *j.deciding_test);
  } else {
    s.BindNull(3);
  }
  s.BindInt(4, j.first_pass ? 1 : 0)
      .BindInt(5, u.plan_version_id)
      .BindInt(6, u.last_measurement_id)
      .BindInt(7, ToMs(at))
      .BindText(8, (probable_causes.is_array() ? probable_causes : json::array()).dump());
  if (cause_search.is_null()) {
    s.BindNull(9);
  } else {
    s.BindText(9, cause_search.dump());
  }
  s.Run();
}

std::optional<UnitRecord> Read(Database& db, const std::string& serial) {
  Statement s(db,
              "SELECT updated_at_ms, probable_causes, cause_search FROM units WHERE serial = ?1");
  s.BindText(1, serial);
  if (!s.Step()) return std::nullopt;
  Row r(s);
  UnitRecord rec;
  rec.updated_at = r.Ms();
  rec.probable_causes = r.Json();
  const auto search = r.OptionalText();
  rec.cause_search = search ? json::parse(*search) : json(nullptr);
  s.Step();
  // The verdict as JudgeUnit gives it now over the stored results (the row's verdict is the
  // same by construction; it is there for the search's filter).
  auto judged = Judge(db, serial);
  if (!judged) return std::nullopt;
  rec.unit = std::move(*judged);
  return rec;
}

void Backfill(Database& db) {
  // Each serial as of its last received measurement; no causes (none were searched per unit).
  std::vector<std::pair<std::string, std::int64_t>> serials;
  {
    Statement s(db,
                "SELECT serial, MAX(received_at_ms) FROM measurements GROUP BY serial "
                "ORDER BY serial");
    while (s.Step()) serials.emplace_back(s.ColumnText(0), s.ColumnInt(1));
  }
  for (const auto& [serial, received_ms] : serials) {
    if (const auto u = Judge(db, serial)) Write(db, *u, FromMs(received_ms), json::array(), nullptr);
  }
}

}  // namespace epsqc::db::units
