#include "server/report/shift_report.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <map>
#include <set>
#include <unordered_map>
#include <utility>

#include "core/common/error.hpp"
#include "server/time/iso_time.hpp"

namespace epsqc::report {
namespace {

namespace chr = std::chrono;
using nlohmann::json;

constexpr std::int64_t kHourMs = 3600000;

std::int64_t Ms(db::Time t) { return t.time_since_epoch().count(); }

double Ratio(std::int64_t part, std::int64_t whole) {
  return whole > 0 ? static_cast<double>(part) / static_cast<double>(whole) : 0.0;
}

// Whether a result is a retest: its unit had a result of the same test before it.
bool IsRetest(const ShiftUnit& u, const db::ResultRow* row) {
  for (const db::ResultRow* r : u.all) {
    if (r == row) return false;
    if (r->test == row->test) return true;
  }
  return false;
}

// The report's definitions (shift_report.hpp) over a set of units.
Tally TallyOf(const std::vector<const ShiftUnit*>& units) {
  Tally t;
  for (const ShiftUnit* u : units) {
    ++t.tested;
    switch (u->judgement.verdict) {
      case UnitVerdict::kPass:
        ++t.passed;
        if (!u->judgement.first_pass) ++t.passed_after_retest;
        break;
      case UnitVerdict::kFail:
        ++t.failed;
        break;
      case UnitVerdict::kInvalid:
        ++t.invalid;
        break;
      case UnitVerdict::kIncomplete:
        ++t.incomplete;
        break;
    }
    if (u->judgement.first_pass) ++t.first_pass;
    std::int64_t retests = 0;
    for (const db::ResultRow* row : u->in_shift) {
      ++t.results;
      ++t.results_by_verdict[row->verdict];
      if (IsRetest(*u, row)) ++retests;
    }
    if (retests > 0) ++t.retested;
    t.retest_results += retests;
  }
  return t;
}

// A test's row: the units that ran it in the shift, judged by that test alone (its last result
// before the shift's end; first pass: its first result passed).
Tally TestTallyOf(const std::string& test, const std::vector<const ShiftUnit*>& units) {
  Tally t;
  for (const ShiftUnit* u : units) {
    const UnitTestState* s = u->judgement.Test(test);
    if (s == nullptr || s->attempts == 0) continue;
    std::int64_t results = 0, retests = 0;
    for (const db::ResultRow* row : u->in_shift) {
      if (row->test != test) continue;
      ++results;
      ++t.results_by_verdict[row->verdict];
      if (IsRetest(*u, row)) ++retests;
    }
    if (results == 0) continue;
    ++t.tested;
    t.results += results;
    if (*s->last == db::Verdict::kPass) ++t.passed;
    if (*s->last == db::Verdict::kFail) ++t.failed;
    if (*s->last == db::Verdict::kInvalid) ++t.invalid;
    if (*s->first == db::Verdict::kPass) ++t.first_pass;
    if (*s->last == db::Verdict::kPass && *s->first != db::Verdict::kPass) ++t.passed_after_retest;
    if (retests > 0) ++t.retested;
    t.retest_results += retests;
  }
  return t;
}

// A string member of a stored JSON object, or "" (violations are stored as sent; never trust
// their shape).
std::string StringField(const json& j, const char* key) {
  if (!j.is_object()) return "";
  const auto it = j.find(key);
  return it != j.end() && it->is_string() ? it->get<std::string>() : "";
}

// What a line lead reads about a result: its first violation's message, else the answer's.
std::string FirstReason(const db::ResultRow& row) {
  if (row.violations.is_array() && !row.violations.empty()) {
    const json& v = row.violations.front();
    std::string message = StringField(v, "message");
    if (message.empty()) message = StringField(v, "kind") + " " + StringField(v, "name");
    if (!message.empty() && message != " ") return message;
  }
  return row.message;
}

// The last results of a failed unit's required tests that failed: what it failed on.
std::vector<const db::ResultRow*> FailedResults(const ShiftUnit& u) {
  std::vector<const db::ResultRow*> out;
  for (const UnitTestState& s : u.judgement.tests) {
    if (s.required && s.last == db::Verdict::kFail) {
      out.push_back(u.all[static_cast<std::size_t>(*s.last_index)]);
    }
  }
  return out;
}

// The (kind, name) of a result's violations, each once, with a message of each.
std::map<std::pair<std::string, std::string>, std::string> BandsOf(const db::ResultRow& row) {
  std::map<std::pair<std::string, std::string>, std::string> found;
  if (row.violations.is_array()) {
    for (const json& v : row.violations) {
      std::pair<std::string, std::string> key{StringField(v, "kind"), StringField(v, "name")};
      if (key.first.empty() && key.second.empty()) key.first = "unspecified";
      found.try_emplace(key, StringField(v, "message"));
    }
  }
  if (found.empty()) found.try_emplace({"unspecified", ""}, row.message);
  return found;
}

std::vector<FailureReason> FailureReasons(const std::vector<const ShiftUnit*>& failed,
                                          std::int64_t* omitted) {
  struct Reason {
    std::int64_t units = 0;
    std::set<std::string> tests, stations;
    std::string example;
  };
  std::map<std::pair<std::string, std::string>, Reason> reasons;
  for (const ShiftUnit* u : failed) {
    // One count per unit and reason, however many of its tests and violations have it.
    std::set<std::pair<std::string, std::string>> counted;
    for (const db::ResultRow* row : FailedResults(*u)) {
      for (const auto& [key, message] : BandsOf(*row)) {
        Reason& r = reasons[key];
        if (counted.insert(key).second) ++r.units;
        r.tests.insert(row->test);
        r.stations.insert(row->station);
        if (!message.empty()) r.example = message;  // the latest
      }
    }
  }
  std::vector<std::pair<std::pair<std::string, std::string>, Reason>> sorted(reasons.begin(),
                                                                             reasons.end());
  std::stable_sort(sorted.begin(), sorted.end(),
                   [](const auto& a, const auto& b) { return a.second.units > b.second.units; });
  constexpr std::size_t kTop = 10;
  *omitted = sorted.size() > kTop ? static_cast<std::int64_t>(sorted.size() - kTop) : 0;
  std::vector<FailureReason> out;
  for (std::size_t k = 0; k < sorted.size() && k < kTop; ++k) {
    const auto& [key, r] = sorted[k];
    out.push_back({key.first, key.second, r.units,
                   std::vector<std::string>(r.tests.begin(), r.tests.end()),
                   std::vector<std::string>(r.stations.begin(), r.stations.end()), r.example});
  }
  return out;
}

// The top probable cause of a failed result as the Pareto groups it: the effect type (with its
// channel for a sensor effect, "sensor_delay@T_tb") or the parameter address; its kind and the
// description of the check. A result without one is kNoProbableCause.
struct TopCause {
  std::string cause = kNoProbableCause, kind, description, physics;
};
TopCause TopCauseOf(const json& causes) {
  TopCause top;
  if (!causes.is_array() || causes.empty()) return top;
  const json& c = causes.front();
  top.kind = StringField(c, "kind");
  std::string label = StringField(c, top.kind == "parameter" ? "parameter" : "effect");
  if (label.empty()) return TopCause{};
  const std::string channel = StringField(c, "channel");
  top.cause = label + (channel.empty() ? "" : "@" + channel);
  top.description = StringField(c, "description");
  top.physics = StringField(c, "physics");
  return top;
}

// A failed unit's probable causes: the unit's, from all its tests' traces together, when they
// were searched over results it had before the shift's end; else its deciding result's own.
const json& UnitCausesOf(const ShiftUnit& u, const UnitContext& context, bool* from_all_tests) {
  *from_all_tests = false;
  const auto it = context.causes.find(u.serial);
  if (it != context.causes.end() && !it->second.measurements.empty()) {
    const bool all_before = std::all_of(
        it->second.measurements.begin(), it->second.measurements.end(), [&](std::int64_t id) {
          return std::any_of(u.all.begin(), u.all.end(),
                             [&](const db::ResultRow* r) { return r->measurement_id == id; });
        });
    if (all_before) {
      *from_all_tests = true;
      return it->second.probable_causes;
    }
  }
  static const json kNone = json::array();
  const db::ResultRow* deciding = u.Deciding();
  return deciding ? deciding->probable_causes : kNone;
}

// Failed units grouped by their top probable cause, most frequent first, with the share of the
// failed units each group is and the running (cumulative) share: the Pareto a quality engineer
// works down. Each cause lists the bands its units failed (one count per unit and band), so
// "rack_coulomb: theta_sw envelope and lugre_worm.F_C" reads at a glance.
CausePareto ProbableCausePareto(const std::vector<const ShiftUnit*>& failed,
                                const UnitContext& context) {
  struct Group {
    std::string kind, example, physics;
    std::int64_t units = 0, from_all_tests = 0;
    std::map<std::pair<std::string, std::string>, std::int64_t> bands;
  };
  std::map<std::string, Group> groups;
  for (const ShiftUnit* u : failed) {
    bool from_all_tests = false;
    const TopCause top = TopCauseOf(UnitCausesOf(*u, context, &from_all_tests));
    Group& g = groups[top.cause];
    g.kind = top.kind;
    if (!top.description.empty()) g.example = top.description;  // the latest
    if (!top.physics.empty()) g.physics = top.physics;
    ++g.units;
    if (from_all_tests) ++g.from_all_tests;
    std::set<std::pair<std::string, std::string>> seen;
    for (const db::ResultRow* row : FailedResults(*u)) {
      for (const auto& [key, message] : BandsOf(*row)) {
        if (seen.insert(key).second) ++g.bands[key];
      }
    }
  }
  std::vector<std::pair<std::string, Group>> sorted(groups.begin(), groups.end());
  std::stable_sort(sorted.begin(), sorted.end(),
                   [](const auto& a, const auto& b) { return a.second.units > b.second.units; });
  CausePareto pareto;
  pareto.failed_units = static_cast<std::int64_t>(failed.size());
  std::int64_t running = 0;
  for (const auto& [cause, g] : sorted) {
    running += g.units;
    std::vector<std::pair<std::pair<std::string, std::string>, std::int64_t>> bands(g.bands.begin(),
                                                                                    g.bands.end());
    std::stable_sort(bands.begin(), bands.end(),
                     [](const auto& a, const auto& b) { return a.second > b.second; });
    CauseGroup group;
    group.cause = cause;
    if (!g.kind.empty()) group.kind = g.kind;
    group.units = g.units;
    group.from_all_tests = g.from_all_tests;
    group.share = Ratio(g.units, pareto.failed_units);
    group.cumulative_share = Ratio(running, pareto.failed_units);
    for (const auto& [key, n] : bands) group.bands.push_back({key.first, key.second, n});
    group.example = g.example;
    group.physics = g.physics;
    pareto.causes.push_back(std::move(group));
  }
  return pareto;
}

// The units grouped by a key of their last result in the shift (its line, its station).
template <typename Key>
std::map<Key, std::vector<const ShiftUnit*>> GroupUnits(const std::vector<ShiftUnit>& units,
                                                        Key (*key)(const db::ResultRow&)) {
  std::map<Key, std::vector<const ShiftUnit*>> groups;
  for (const ShiftUnit& u : units) groups[key(*u.in_shift.back())].push_back(&u);
  return groups;
}
std::string LineKey(const db::ResultRow& r) { return r.line; }
std::pair<std::string, std::string> StationKey(const db::ResultRow& r) {
  return {r.station, r.line};
}

}  // namespace

std::string ReportUtcText(db::Time t) { return times::FormatIsoUtc(t, times::Millis::kIfNotZero); }

// ---------------------------------------------------------------------------------------------
// The types

std::int64_t& VerdictCounts::operator[](db::Verdict verdict) {
  switch (verdict) {
    case db::Verdict::kPass:
      return pass;
    case db::Verdict::kFail:
      return fail;
    case db::Verdict::kInvalid:
      return invalid;
  }
  return invalid;
}

double Tally::FirstPassYield() const { return Ratio(first_pass, tested); }
double Tally::FinalYield() const { return Ratio(passed, tested); }

std::optional<double> HourRow::FirstPassYield() const {
  if (units_started <= 0) return std::nullopt;
  return Ratio(first_pass, units_started);
}

// ---------------------------------------------------------------------------------------------
// The report

std::vector<const db::ResultRow*> RowsInShift(const ShiftWindow& w,
                                              const std::optional<std::string>& line,
                                              const std::vector<db::ResultRow>& rows) {
  std::vector<const db::ResultRow*> in;
  for (const db::ResultRow& row : rows) {
    if (row.measured_at < w.from || row.measured_at >= w.to) continue;
    if (line && row.line != *line) continue;
    in.push_back(&row);
  }
  std::stable_sort(in.begin(), in.end(), [](const db::ResultRow* a, const db::ResultRow* b) {
    return a->measured_at != b->measured_at ? a->measured_at < b->measured_at
                                            : a->measurement_id < b->measurement_id;
  });
  return in;
}

const db::ResultRow* ShiftUnit::Deciding() const {
  if (!judgement.deciding_test) return nullptr;
  const UnitTestState* s = judgement.Test(*judgement.deciding_test);
  return s && s->last_index ? all[static_cast<std::size_t>(*s->last_index)] : nullptr;
}

std::vector<ShiftUnit> UnitsInShift(const ShiftWindow& w, const std::optional<std::string>& line,
                                    const std::vector<db::ResultRow>& rows,
                                    const UnitContext& context) {
  // Every result before the shift's end, in measurement order (time, then id).
  std::vector<const db::ResultRow*> before;
  for (const db::ResultRow& row : rows) {
    if (row.measured_at < w.to) before.push_back(&row);
  }
  std::stable_sort(before.begin(), before.end(), [](const db::ResultRow* a, const db::ResultRow* b) {
    return a->measured_at != b->measured_at ? a->measured_at < b->measured_at
                                            : a->measurement_id < b->measurement_id;
  });
  // The units in the order of their first result in the window.
  std::vector<ShiftUnit> units;
  std::unordered_map<std::string, std::size_t> index;
  for (const db::ResultRow* row : before) {
    const bool in = row->measured_at >= w.from && (!line || row->line == *line);
    if (in && !index.contains(row->serial)) {
      index.emplace(row->serial, units.size());
      ShiftUnit u;
      u.serial = row->serial;
      units.push_back(std::move(u));
    }
  }
  for (const db::ResultRow* row : before) {
    const auto it = index.find(row->serial);
    if (it == index.end()) continue;
    ShiftUnit& u = units[it->second];
    u.all.push_back(row);
    if (row->measured_at >= w.from && (!line || row->line == *line)) u.in_shift.push_back(row);
  }
  for (ShiftUnit& u : units) {
    // The plan of the version its most recently stored result was checked against; a version
    // the context does not know: the tests the unit ran.
    const db::ResultRow* newest = *std::max_element(
        u.all.begin(), u.all.end(), [](const db::ResultRow* a, const db::ResultRow* b) {
          return a->measurement_id < b->measurement_id;
        });
    const auto plan = context.plans.find(newest->profile_version_id);
    if (plan != context.plans.end() && !plan->second.empty()) {
      u.plan = plan->second;
    } else {
      for (const db::ResultRow* row : u.all) {
        if (std::find(u.plan.begin(), u.plan.end(), row->test) == u.plan.end()) {
          u.plan.push_back(row->test);
        }
      }
    }
    std::vector<UnitResultRef> refs;
    for (std::size_t k = 0; k < u.all.size(); ++k) {
      refs.push_back({u.all[k]->test, u.all[k]->verdict, static_cast<std::int64_t>(k)});
    }
    u.judgement = JudgeUnit(u.plan, refs);
    if (u.judgement.verdict == UnitVerdict::kFail) {
      u.top_cause = TopCauseOf(UnitCausesOf(u, context, &u.cause_from_all_tests)).cause;
    }
  }
  return units;
}

namespace {

// The units to act on: not passed, in the order of their last result in the shift.
std::vector<OpenUnit> NotPassed(const std::vector<ShiftUnit>& units) {
  std::vector<const ShiftUnit*> open;
  for (const ShiftUnit& u : units) {
    if (u.judgement.verdict != UnitVerdict::kPass) open.push_back(&u);
  }
  const auto last = [](const ShiftUnit* u) { return u->in_shift.back(); };
  std::sort(open.begin(), open.end(), [&](const ShiftUnit* a, const ShiftUnit* b) {
    return last(a)->measured_at != last(b)->measured_at
               ? last(a)->measured_at < last(b)->measured_at
               : last(a)->measurement_id < last(b)->measurement_id;
  });
  std::vector<OpenUnit> out;
  for (const ShiftUnit* u : open) {
    OpenUnit o;
    o.serial = u->serial;
    o.verdict = u->judgement.verdict;
    o.missing = u->judgement.missing;
    o.at = last(u)->measured_at;
    o.station = last(u)->station;
    o.line = last(u)->line;
    o.results = static_cast<std::int64_t>(u->in_shift.size());
    if (const db::ResultRow* d = u->Deciding()) {
      o.test = d->test;
      o.measurement_id = d->measurement_id;
      o.violations = d->violations.is_array() ? static_cast<std::int64_t>(d->violations.size()) : 0;
      o.message = FirstReason(*d);
    } else {
      o.test = o.missing.empty() ? "" : o.missing.front();
      o.measurement_id = last(u)->measurement_id;
      std::string missing;
      for (const std::string& t : o.missing) missing += (missing.empty() ? "" : ", ") + t;
      o.message = "no result yet of " + missing + " (test plan: " +
                  [&] {
                    std::string plan;
                    for (const std::string& t : u->plan) plan += (plan.empty() ? "" : ", ") + t;
                    return plan;
                  }() +
                  ")";
    }
    out.push_back(std::move(o));
  }
  return out;
}

}  // namespace

ShiftReport BuildShiftReport(const ShiftCalendar& calendar, const std::string& date,
                             const std::string& shift, const std::optional<std::string>& line,
                             const std::vector<db::ResultRow>& rows, const UnitContext& context,
                             std::optional<db::Time> now) {
  const ShiftWindow w = ResolveShift(calendar, date, shift);
  const times::TimeZone& zone = calendar.time_zone;

  // The units this report is about and the results of the window, in measurement order.
  const std::vector<ShiftUnit> units = UnitsInShift(w, line, rows, context);
  const std::vector<const db::ResultRow*> in = RowsInShift(w, line, rows);
  std::vector<const ShiftUnit*> all_units, failed;
  for (const ShiftUnit& u : units) {
    all_units.push_back(&u);
    if (u.judgement.verdict == UnitVerdict::kFail) failed.push_back(&u);
  }

  ShiftReport r;
  r.window = w;
  r.line = line;
  r.time_zone = zone;
  const std::int64_t duration_s = (Ms(w.to) - Ms(w.from)) / 1000;
  const std::int64_t nominal_s = w.shift.NominalMinutes() * 60LL;
  r.duration_s = duration_s;
  r.nominal_duration_s = nominal_s;
  r.generated_at = now;
  if (now) r.complete = *now >= w.to;

  r.total = TallyOf(all_units);
  if (!in.empty()) {
    r.first_result_at = in.front()->measured_at;
    r.last_result_at = in.back()->measured_at;
  }
  for (const ShiftUnit& u : units) {
    for (const std::string& t : u.plan) {
      if (std::find(r.test_plan.begin(), r.test_plan.end(), t) == r.test_plan.end()) {
        r.test_plan.push_back(t);
      }
    }
  }

  if (r.total.tested == 0) {
    r.notes.push_back(
        "No unit was tested in this shift: every count is 0 and the yields are 0 by definition, "
        "not measured.");
  }
  if (r.total.incomplete > 0) {
    r.notes.push_back(std::to_string(r.total.incomplete) +
                      " unit(s) have not run every test of their plan by the shift's end: they "
                      "count as tested, not as passed.");
  }
  if (duration_s != nominal_s) {
    r.notes.push_back(fmt::format(
        "The clocks changed during this shift ({}): it lasted {:.4g} h instead of {:.4g} h.",
        zone.name(), duration_s / 3600.0, nominal_s / 3600.0));
  }
  if (now && *now < w.from) {
    r.notes.push_back("The shift has not started yet.");
  } else if (now && *now < w.to) {
    r.notes.push_back("The shift is still running (until " + times::FormatIsoLocal(zone, w.to) +
                      "): the counts are those so far.");
  }

  // Hour by hour from the start of the shift, labelled by the local clock.
  const std::int64_t hours = (Ms(w.to) - Ms(w.from) + kHourMs - 1) / kHourMs;
  r.hourly.resize(static_cast<std::size_t>(hours));
  const auto hour_of = [&](const db::ResultRow* row) -> HourRow& {
    return r.hourly[static_cast<std::size_t>((Ms(row->measured_at) - Ms(w.from)) / kHourMs)];
  };
  for (const db::ResultRow* row : in) ++hour_of(row).results[row->verdict];
  for (const ShiftUnit& u : units) {
    HourRow& b = hour_of(u.in_shift.front());
    ++b.units_started;
    if (u.judgement.first_pass) ++b.first_pass;
  }
  // Labels: the local clock, with the zone's abbreviation where a label would repeat (the hour
  // the clocks go back).
  std::vector<std::string> labels;
  for (std::int64_t h = 0; h < hours; ++h) {
    labels.push_back(
        times::FormatIsoLocal(zone, w.from + chr::milliseconds(h * kHourMs)).substr(11, 5));
  }
  for (std::int64_t h = 0; h < hours; ++h) {
    HourRow& b = r.hourly[static_cast<std::size_t>(h)];
    const db::Time start = w.from + chr::milliseconds(h * kHourMs);
    std::string label = labels[static_cast<std::size_t>(h)];
    if (std::count(labels.begin(), labels.end(), label) > 1) {
      label += " " + zone.AbbreviationAt(times::FloorDiv(Ms(start), 1000));
    }
    b.from = start;
    b.label = std::move(label);
  }

  // Breakdowns: each unit once, at the line and station of its last result in the shift; each
  // test: the units that ran it.
  for (const auto& [name, group] : GroupUnits<std::string>(units, LineKey)) {
    r.lines.push_back({name, TallyOf(group)});
  }
  for (const auto& [key, group] : GroupUnits<std::pair<std::string, std::string>>(units, StationKey)) {
    r.stations.push_back({key.first, key.second, TallyOf(group)});
  }
  std::set<std::string> tests;
  for (const db::ResultRow* row : in) tests.insert(row->test);
  // The plan's tests in plan order, then any other.
  std::vector<std::string> test_order = r.test_plan;
  for (const std::string& t : tests) {
    if (std::find(test_order.begin(), test_order.end(), t) == test_order.end()) test_order.push_back(t);
  }
  for (const std::string& t : test_order) {
    if (tests.contains(t)) r.tests.push_back({t, TestTallyOf(t, all_units)});
  }

  r.failure_reasons = FailureReasons(failed, &r.failure_reasons_omitted);
  r.probable_causes = ProbableCausePareto(failed, context);
  r.not_passed = NotPassed(units);

  r.previous = PreviousShift(calendar, w);
  r.next = NextShift(calendar, w);
  return r;
}

ShiftReport BuildShiftReport(const ShiftCalendar& calendar, const std::string& date,
                             const std::string& shift, const std::optional<std::string>& line,
                             const std::vector<db::ResultRow>& rows, std::optional<db::Time> now) {
  return BuildShiftReport(calendar, date, shift, line, rows, UnitContext{}, now);
}

// ---------------------------------------------------------------------------------------------
// The JSON

void to_json(json& j, const VerdictCounts& counts) {
  j = {{"pass", counts.pass}, {"fail", counts.fail}, {"invalid", counts.invalid}};
}

void to_json(json& j, const Tally& t) {
  j = json::object();
  j["tested"] = t.tested;
  j["passed"] = t.passed;
  j["failed"] = t.failed;
  j["invalid"] = t.invalid;
  j["incomplete"] = t.incomplete;
  j["first_pass"] = t.first_pass;
  j["first_pass_yield"] = t.FirstPassYield();
  j["final_yield"] = t.FinalYield();
  j["passed_after_retest"] = t.passed_after_retest;
  j["results"] = t.results;
  j["results_by_verdict"] = t.results_by_verdict;
  j["retests"] = {{"serials", t.retested}, {"extra_results", t.retest_results}};
}

void to_json(json& j, const LineRow& row) {
  j = row.tally;
  j["line"] = row.line;
}

void to_json(json& j, const StationRow& row) {
  j = row.tally;
  j["station"] = row.station;
  j["line"] = row.line;
}

void to_json(json& j, const TestRow& row) {
  j = row.tally;
  j["test"] = row.test;
}

void to_json(json& j, const FailureReason& r) {
  j = json::object();
  j["kind"] = r.kind;
  j["name"] = r.name;
  j["units"] = r.units;
  j["tests"] = r.tests;
  j["stations"] = r.stations;
  j["example"] = r.example;
}

void to_json(json& j, const FailedBand& b) {
  j = {{"kind", b.kind}, {"name", b.name}, {"units", b.units}};
}

void to_json(json& j, const CauseGroup& g) {
  j = json::object();
  j["cause"] = g.cause;
  j["physics"] = g.physics;
  j["kind"] = g.kind ? json(*g.kind) : json(nullptr);
  j["units"] = g.units;
  j["from_all_tests"] = g.from_all_tests;
  j["share"] = g.share;
  j["cumulative_share"] = g.cumulative_share;
  j["bands"] = g.bands;
  j["example"] = g.example;
}

void to_json(json& j, const CausePareto& p) {
  j = {{"failed_units", p.failed_units}, {"causes", p.causes}};
}

json ShiftReportToJson(const ShiftReport& r) {
  const ShiftWindow& w = r.window;
  const times::TimeZone& zone = r.time_zone;
  json j;
  j["schema"] = "epsqc.shift_report/2";
  j["date"] = w.date;
  j["shift"] = w.shift.name;
  j["line"] = r.line ? json(*r.line) : json(nullptr);
  j["time_zone"] = zone.name();
  j["shift_start"] = ClockText(w.shift.start_minute);
  j["shift_end"] = ClockText(w.shift.end_minute);
  j["from"] = ReportUtcText(w.from);
  j["to"] = ReportUtcText(w.to);
  j["from_local"] = times::FormatIsoLocal(zone, w.from);
  j["to_local"] = times::FormatIsoLocal(zone, w.to);
  j["duration_s"] = r.duration_s;
  j["nominal_duration_s"] = r.nominal_duration_s;
  j["generated_at"] = r.generated_at ? json(ReportUtcText(*r.generated_at)) : json(nullptr);
  j["complete"] = r.complete ? json(*r.complete) : json(nullptr);
  j.update(json(r.total));
  j["first_result_at"] =
      r.first_result_at ? json(ReportUtcText(*r.first_result_at)) : json(nullptr);
  j["last_result_at"] = r.last_result_at ? json(ReportUtcText(*r.last_result_at)) : json(nullptr);

  json hourly = json::array();
  for (const HourRow& h : r.hourly) {
    const std::optional<double> yield = h.FirstPassYield();
    hourly.push_back({{"from", ReportUtcText(h.from)},
                      {"from_local", times::FormatIsoLocal(zone, h.from)},
                      {"label", h.label},
                      {"results", h.results.Total()},
                      {"results_by_verdict", h.results},
                      {"units_started", h.units_started},
                      {"first_pass", h.first_pass},
                      {"first_pass_yield", yield ? json(*yield) : json(nullptr)}});
  }
  j["hourly"] = hourly;

  j["lines"] = r.lines;
  j["stations"] = r.stations;
  j["tests"] = r.tests;
  j["test_plan"] = r.test_plan;

  j["failure_reasons"] = r.failure_reasons;
  j["failure_reasons_omitted"] = r.failure_reasons_omitted;
  j["probable_causes"] = r.probable_causes;

  json not_passed = json::array();
  for (const OpenUnit& u : r.not_passed) {
    not_passed.push_back({{"serial", u.serial},
                          {"verdict", UnitVerdictName(u.verdict)},
                          {"missing", u.missing},
                          {"at", ReportUtcText(u.at)},
                          {"at_local", times::FormatIsoLocal(zone, u.at)},
                          {"station", u.station},
                          {"line", u.line},
                          {"test", u.test},
                          {"measurement_id", u.measurement_id},
                          {"results", u.results},
                          {"violations", u.violations},
                          {"message", u.message}});
  }
  j["not_passed"] = not_passed;

  j["previous"] = {{"date", r.previous.date}, {"shift", r.previous.shift.name}};
  j["next"] = {{"date", r.next.date}, {"shift", r.next.shift.name}};
  j["notes"] = r.notes;
  return j;
}

}  // namespace epsqc::report
