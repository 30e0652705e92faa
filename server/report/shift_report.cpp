#include "server/report/shift_report.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <array>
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

// The report's definitions over a set of results in measurement order.
struct Tally {
  std::int64_t results = 0;
  std::array<std::int64_t, 3> results_by_verdict{};  // pass, fail, invalid
  std::int64_t tested = 0, passed = 0, failed = 0, invalid = 0, first_pass = 0;
  std::int64_t retested = 0, retest_results = 0, passed_after_retest = 0;
};

std::size_t VerdictIndex(db::Verdict v) {
  switch (v) {
    case db::Verdict::kPass:
      return 0;
    case db::Verdict::kFail:
      return 1;
    case db::Verdict::kInvalid:
      return 2;
  }
  return 2;
}

Tally TallyOf(const std::vector<const db::ResultRow*>& rows) {
  struct Unit {
    db::Verdict first, last;
    std::int64_t results = 0;
  };
  std::unordered_map<std::string, Unit> units;
  Tally t;
  for (const db::ResultRow* row : rows) {
    ++t.results;
    ++t.results_by_verdict[VerdictIndex(row->verdict)];
    Unit& u = units.try_emplace(row->serial, Unit{row->verdict, row->verdict}).first->second;
    u.last = row->verdict;
    ++u.results;
  }
  for (const auto& [serial, u] : units) {
    ++t.tested;
    if (u.last == db::Verdict::kPass) ++t.passed;
    if (u.last == db::Verdict::kFail) ++t.failed;
    if (u.last == db::Verdict::kInvalid) ++t.invalid;
    if (u.first == db::Verdict::kPass) ++t.first_pass;
    if (u.results > 1) {
      ++t.retested;
      t.retest_results += u.results - 1;
    }
    if (u.first != db::Verdict::kPass && u.last == db::Verdict::kPass) ++t.passed_after_retest;
  }
  return t;
}

double Ratio(std::int64_t part, std::int64_t whole) {
  return whole > 0 ? static_cast<double>(part) / static_cast<double>(whole) : 0.0;
}

void PutTally(json& j, const Tally& t) {
  j["tested"] = t.tested;
  j["passed"] = t.passed;
  j["failed"] = t.failed;
  j["invalid"] = t.invalid;
  j["first_pass"] = t.first_pass;
  j["first_pass_yield"] = Ratio(t.first_pass, t.tested);
  j["final_yield"] = Ratio(t.passed, t.tested);
  j["passed_after_retest"] = t.passed_after_retest;
  j["results"] = t.results;
  j["results_by_verdict"] = {{"pass", t.results_by_verdict[0]},
                             {"fail", t.results_by_verdict[1]},
                             {"invalid", t.results_by_verdict[2]}};
  j["retests"] = {{"serials", t.retested}, {"extra_results", t.retest_results}};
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

// Groups rows by a key, keeping measurement order within each group; groups in key order.
template <typename Key>
std::map<Key, std::vector<const db::ResultRow*>> GroupBy(
    const std::vector<const db::ResultRow*>& rows, Key (*key)(const db::ResultRow&)) {
  std::map<Key, std::vector<const db::ResultRow*>> groups;
  for (const db::ResultRow* row : rows) groups[key(*row)].push_back(row);
  return groups;
}

json FailureReasons(const std::vector<const db::ResultRow*>& rows, std::int64_t* omitted) {
  struct Reason {
    std::int64_t results = 0;
    std::set<std::string> serials, stations;
    std::string example;
  };
  std::map<std::pair<std::string, std::string>, Reason> reasons;
  for (const db::ResultRow* row : rows) {
    if (row->verdict != db::Verdict::kFail) continue;
    // One count per result and reason, however many violations of that kind it has.
    std::map<std::pair<std::string, std::string>, std::string> found;
    if (row->violations.is_array()) {
      for (const json& v : row->violations) {
        std::pair<std::string, std::string> key{StringField(v, "kind"), StringField(v, "name")};
        if (key.first.empty() && key.second.empty()) key.first = "unspecified";
        found.try_emplace(key, StringField(v, "message"));
      }
    }
    if (found.empty()) found.try_emplace({"unspecified", ""}, row->message);
    for (const auto& [key, message] : found) {
      Reason& r = reasons[key];
      ++r.results;
      r.serials.insert(row->serial);
      r.stations.insert(row->station);
      if (!message.empty()) r.example = message;  // the latest
    }
  }
  std::vector<std::pair<std::pair<std::string, std::string>, Reason>> sorted(reasons.begin(),
                                                                             reasons.end());
  std::stable_sort(sorted.begin(), sorted.end(), [](const auto& a, const auto& b) {
    if (a.second.results != b.second.results) return a.second.results > b.second.results;
    return a.second.serials.size() > b.second.serials.size();
  });
  constexpr std::size_t kTop = 10;
  *omitted = sorted.size() > kTop ? static_cast<std::int64_t>(sorted.size() - kTop) : 0;
  json out = json::array();
  for (std::size_t k = 0; k < sorted.size() && k < kTop; ++k) {
    const auto& [key, r] = sorted[k];
    out.push_back(
        {{"kind", key.first},
         {"name", key.second},
         {"results", r.results},
         {"serials", r.serials.size()},
         {"stations", json(std::vector<std::string>(r.stations.begin(), r.stations.end()))},
         {"example", r.example}});
  }
  return out;
}

// The top probable cause of a failed result as the Pareto groups it: the effect type (with its
// channel for a sensor effect, "sensor_delay@T_tb") or the parameter address; its kind and the
// description of the check. A result without one is kNoProbableCause.
struct TopCause {
  std::string cause = kNoProbableCause, kind, description;
};
TopCause TopCauseOf(const db::ResultRow& row) {
  TopCause top;
  if (!row.probable_causes.is_array() || row.probable_causes.empty()) return top;
  const json& c = row.probable_causes.front();
  top.kind = StringField(c, "kind");
  std::string label = StringField(c, top.kind == "parameter" ? "parameter" : "effect");
  if (label.empty()) return TopCause{};
  const std::string channel = StringField(c, "channel");
  top.cause = label + (channel.empty() ? "" : "@" + channel);
  top.description = StringField(c, "description");
  return top;
}

// Failed results grouped by their top probable cause, most frequent first, with the share of
// the failed results each group is and the running (cumulative) share: the Pareto a quality
// engineer works down. Each cause lists the bands its results failed (one count per result and
// band), so "rack_coulomb: theta_sw envelope and lugre_worm.F_C" reads at a glance.
json ProbableCausePareto(const std::vector<const db::ResultRow*>& rows) {
  struct Group {
    std::string kind, example;
    std::int64_t results = 0;
    std::set<std::string> serials;
    std::map<std::pair<std::string, std::string>, std::int64_t> bands;
  };
  std::map<std::string, Group> groups;
  std::int64_t failed = 0;
  for (const db::ResultRow* row : rows) {
    if (row->verdict != db::Verdict::kFail) continue;
    ++failed;
    const TopCause top = TopCauseOf(*row);
    Group& g = groups[top.cause];
    g.kind = top.kind;
    if (!top.description.empty()) g.example = top.description;  // the latest
    ++g.results;
    g.serials.insert(row->serial);
    std::set<std::pair<std::string, std::string>> seen;
    if (row->violations.is_array()) {
      for (const json& v : row->violations) {
        std::pair<std::string, std::string> key{StringField(v, "kind"), StringField(v, "name")};
        if (key.first.empty() && key.second.empty()) key.first = "unspecified";
        if (seen.insert(key).second) ++g.bands[key];
      }
    }
    if (seen.empty()) ++g.bands[{"unspecified", ""}];
  }
  std::vector<std::pair<std::string, Group>> sorted(groups.begin(), groups.end());
  std::stable_sort(sorted.begin(), sorted.end(), [](const auto& a, const auto& b) {
    if (a.second.results != b.second.results) return a.second.results > b.second.results;
    return a.second.serials.size() > b.second.serials.size();
  });
  json causes = json::array();
  std::int64_t running = 0;
  for (const auto& [cause, g] : sorted) {
    running += g.results;
    std::vector<std::pair<std::pair<std::string, std::string>, std::int64_t>> bands(g.bands.begin(),
                                                                                    g.bands.end());
    std::stable_sort(bands.begin(), bands.end(),
                     [](const auto& a, const auto& b) { return a.second > b.second; });
    json band_list = json::array();
    for (const auto& [key, n] : bands) {
      band_list.push_back({{"kind", key.first}, {"name", key.second}, {"results", n}});
    }
    causes.push_back({{"cause", cause},
                      {"kind", g.kind.empty() ? json(nullptr) : json(g.kind)},
                      {"results", g.results},
                      {"serials", g.serials.size()},
                      {"share", Ratio(g.results, failed)},
                      {"cumulative_share", Ratio(running, failed)},
                      {"bands", band_list},
                      {"example", g.example}});
  }
  return {{"failed_results", failed}, {"causes", causes}};
}

std::string LineKey(const db::ResultRow& r) { return r.line; }
std::string TestKey(const db::ResultRow& r) { return r.test; }
std::pair<std::string, std::string> StationKey(const db::ResultRow& r) {
  return {r.station, r.line};
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// The report

json ShiftReportJson(const ShiftCalendar& calendar, const std::string& date,
                     const std::string& shift, const std::optional<std::string>& line,
                     const std::vector<db::ResultRow>& rows, std::optional<db::Time> now) {
  const ShiftWindow w = ResolveShift(calendar, date, shift);
  const times::TimeZone& zone = calendar.time_zone;

  // The rows this report is about, in measurement order (time, then id), as ListResults gives.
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

  json j;
  j["schema"] = "epsqc.shift_report/1";
  j["date"] = w.date;
  j["shift"] = w.shift.name;
  j["line"] = line ? json(*line) : json(nullptr);
  j["time_zone"] = zone.name();
  j["shift_start"] = ClockText(w.shift.start_minute);
  j["shift_end"] = ClockText(w.shift.end_minute);
  j["from"] = times::FormatIsoUtc(w.from, times::Millis::kIfNotZero);
  j["to"] = times::FormatIsoUtc(w.to, times::Millis::kIfNotZero);
  j["from_local"] = times::FormatIsoLocal(zone, w.from);
  j["to_local"] = times::FormatIsoLocal(zone, w.to);
  const std::int64_t duration_s = (Ms(w.to) - Ms(w.from)) / 1000;
  const std::int64_t nominal_s = w.shift.NominalMinutes() * 60LL;
  j["duration_s"] = duration_s;
  j["nominal_duration_s"] = nominal_s;
  j["generated_at"] =
      now ? json(times::FormatIsoUtc(*now, times::Millis::kIfNotZero)) : json(nullptr);
  j["complete"] = now ? json(*now >= w.to) : json(nullptr);

  const Tally total = TallyOf(in);
  PutTally(j, total);
  j["first_result_at"] =
      in.empty() ? json(nullptr)
                 : json(times::FormatIsoUtc(in.front()->measured_at, times::Millis::kIfNotZero));
  j["last_result_at"] =
      in.empty() ? json(nullptr)
                 : json(times::FormatIsoUtc(in.back()->measured_at, times::Millis::kIfNotZero));

  json notes = json::array();
  if (total.tested == 0) {
    notes.push_back(
        "No unit was tested in this shift: every count is 0 and the yields are 0 by definition, "
        "not measured.");
  }
  if (duration_s != nominal_s) {
    notes.push_back(fmt::format(
        "The clocks changed during this shift ({}): it lasted {:.4g} h instead of {:.4g} h.",
        zone.name(), duration_s / 3600.0, nominal_s / 3600.0));
  }
  if (now && *now < w.from) {
    notes.push_back("The shift has not started yet.");
  } else if (now && *now < w.to) {
    notes.push_back("The shift is still running (until " + times::FormatIsoLocal(zone, w.to) +
                    "): the counts are those so far.");
  }

  // Each serial's first and last result in the window.
  std::unordered_map<std::string, std::pair<const db::ResultRow*, const db::ResultRow*>> ends;
  std::unordered_map<std::string, std::int64_t> results_of;
  for (const db::ResultRow* row : in) {
    auto [it, inserted] = ends.try_emplace(row->serial, row, row);
    it->second.second = row;
    ++results_of[row->serial];
  }

  // Hour by hour from the start of the shift, labelled by the local clock.
  json hourly = json::array();
  const std::int64_t hours = (Ms(w.to) - Ms(w.from) + kHourMs - 1) / kHourMs;
  std::vector<std::array<std::int64_t, 5>> buckets(static_cast<std::size_t>(hours));
  for (const db::ResultRow* row : in) {
    auto& b = buckets[static_cast<std::size_t>((Ms(row->measured_at) - Ms(w.from)) / kHourMs)];
    ++b[VerdictIndex(row->verdict)];
    if (ends.at(row->serial).first == row) {
      ++b[3];                                          // units started
      if (row->verdict == db::Verdict::kPass) ++b[4];  // of which passed first time
    }
  }
  // Labels: the local clock, with the zone's abbreviation where a label would repeat (the hour
  // the clocks go back).
  std::vector<std::string> labels;
  for (std::int64_t h = 0; h < hours; ++h) {
    labels.push_back(
        times::FormatIsoLocal(zone, w.from + chr::milliseconds(h * kHourMs)).substr(11, 5));
  }
  for (std::int64_t h = 0; h < hours; ++h) {
    const auto& b = buckets[static_cast<std::size_t>(h)];
    const db::Time start = w.from + chr::milliseconds(h * kHourMs);
    std::string label = labels[static_cast<std::size_t>(h)];
    if (std::count(labels.begin(), labels.end(), label) > 1) {
      label += " " + zone.AbbreviationAt(times::FloorDiv(Ms(start), 1000));
    }
    hourly.push_back({{"from", times::FormatIsoUtc(start, times::Millis::kIfNotZero)},
                      {"from_local", times::FormatIsoLocal(zone, start)},
                      {"label", label},
                      {"results", b[0] + b[1] + b[2]},
                      {"pass", b[0]},
                      {"fail", b[1]},
                      {"invalid", b[2]},
                      {"units_started", b[3]},
                      {"first_pass", b[4]},
                      {"first_pass_yield", b[3] > 0 ? json(Ratio(b[4], b[3])) : json(nullptr)}});
  }
  j["hourly"] = hourly;

  // Breakdowns: the same definitions on each line's, station's and test's results.
  json lines = json::array(), stations = json::array(), tests = json::array();
  for (const auto& [name, group] : GroupBy<std::string>(in, LineKey)) {
    json e = {{"line", name}};
    PutTally(e, TallyOf(group));
    lines.push_back(e);
  }
  for (const auto& [key, group] : GroupBy<std::pair<std::string, std::string>>(in, StationKey)) {
    json e = {{"station", key.first}, {"line", key.second}};
    PutTally(e, TallyOf(group));
    stations.push_back(e);
  }
  for (const auto& [name, group] : GroupBy<std::string>(in, TestKey)) {
    json e = {{"test", name}};
    PutTally(e, TallyOf(group));
    tests.push_back(e);
  }
  j["lines"] = lines;
  j["stations"] = stations;
  j["tests"] = tests;

  std::int64_t omitted = 0;
  j["failure_reasons"] = FailureReasons(in, &omitted);
  j["failure_reasons_omitted"] = omitted;
  j["probable_causes"] = ProbableCausePareto(in);

  // The units to act on: not passed by their last result, in the order of that result.
  std::vector<const db::ResultRow*> open;
  for (const auto& [serial, first_last] : ends) {
    if (first_last.second->verdict != db::Verdict::kPass) open.push_back(first_last.second);
  }
  std::sort(open.begin(), open.end(), [](const db::ResultRow* a, const db::ResultRow* b) {
    return a->measured_at != b->measured_at ? a->measured_at < b->measured_at
                                            : a->measurement_id < b->measurement_id;
  });
  json not_passed = json::array();
  for (const db::ResultRow* row : open) {
    not_passed.push_back({{"serial", row->serial},
                          {"verdict", db::VerdictName(row->verdict)},
                          {"at", times::FormatIsoUtc(row->measured_at, times::Millis::kIfNotZero)},
                          {"at_local", times::FormatIsoLocal(zone, row->measured_at)},
                          {"station", row->station},
                          {"line", row->line},
                          {"test", row->test},
                          {"measurement_id", row->measurement_id},
                          {"results", results_of.at(row->serial)},
                          {"violations", row->violations.is_array() ? row->violations.size() : 0},
                          {"message", FirstReason(*row)}});
  }
  j["not_passed"] = not_passed;

  const ShiftWindow previous = PreviousShift(calendar, w), next = NextShift(calendar, w);
  j["previous"] = {{"date", previous.date}, {"shift", previous.shift.name}};
  j["next"] = {{"date", next.date}, {"shift", next.shift.name}};
  j["notes"] = notes;
  return j;
}

}  // namespace epsqc::report
