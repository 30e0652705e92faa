#include "server/report/shift_report.hpp"

#include <algorithm>
#include <array>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <set>
#include <unordered_map>
#include <utility>

#include "core/common/error.hpp"

namespace epsqc::report {
namespace {

namespace chr = std::chrono;
using nlohmann::json;

constexpr std::int64_t kDaySeconds = 86400;
constexpr std::int64_t kHourMs = 3600000;
constexpr int kMinutesPerDay = 1440;

// User input quoted in a message: at most 40 characters, so a message stays one short line.
std::string Quoted(std::string_view text) {
  std::string out = "'";
  out += text.size() > 40 ? std::string(text.substr(0, 40)) + "..." : std::string(text);
  return out + "'";
}

std::string Clock(int minute) {
  char buf[16];
  std::snprintf(buf, sizeof buf, "%02d:%02d", minute / 60, minute % 60);
  return buf;
}

// "HH:MM" on the 24-hour clock, 00:00..23:59 (and 24:00 where `allow_24`, as 0).
std::optional<int> ParseClock(std::string_view text, bool allow_24) {
  if (text.size() != 5 || text[2] != ':') return std::nullopt;
  for (std::size_t k : {0, 1, 3, 4}) {
    if (!std::isdigit(static_cast<unsigned char>(text[k]))) return std::nullopt;
  }
  const int hours = (text[0] - '0') * 10 + (text[1] - '0');
  const int minutes = (text[3] - '0') * 10 + (text[4] - '0');
  if (allow_24 && hours == 24 && minutes == 0) return 0;
  if (hours > 23 || minutes > 59) return std::nullopt;
  return hours * 60 + minutes;
}

// Minutes a shift lasts on a day without a clock change (end <= start: into the next day).
int NominalMinutes(const Shift& s) {
  const int d = s.end_minute - s.start_minute;
  return d > 0 ? d : d + kMinutesPerDay;
}

bool ValidShiftName(const std::string& name) {
  if (name.empty() || name.size() > 32) return false;
  return std::all_of(name.begin(), name.end(), [](char c) {
    return std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_';
  });
}

std::string DateString(chr::year_month_day ymd) {
  char buf[16];
  std::snprintf(buf, sizeof buf, "%04d-%02u-%02u", static_cast<int>(ymd.year()),
                static_cast<unsigned>(ymd.month()), static_cast<unsigned>(ymd.day()));
  return buf;
}

chr::sys_days ParseDate(const std::string& text) {
  bool form = text.size() == 10 && text[4] == '-' && text[7] == '-';
  for (std::size_t k = 0; form && k < text.size(); ++k) {
    if (k != 4 && k != 7 && !std::isdigit(static_cast<unsigned char>(text[k]))) form = false;
  }
  if (!form) {
    throw InputError("", "date", "must be a date YYYY-MM-DD, got " + Quoted(text));
  }
  const int y = std::stoi(text.substr(0, 4));
  const unsigned m = static_cast<unsigned>(std::stoi(text.substr(5, 2)));
  const unsigned d = static_cast<unsigned>(std::stoi(text.substr(8, 2)));
  const chr::year_month_day ymd{chr::year{y}, chr::month{m}, chr::day{d}};
  if (!ymd.month().ok()) {
    throw InputError("", "date", Quoted(text) + " is not a date: the month must be 01..12");
  }
  if (!ymd.ok()) {
    const unsigned last = unsigned((ymd.year() / ymd.month() / chr::last).day());
    throw InputError(
        "", "date",
        Quoted(text) + " is not a date: that month has " + std::to_string(last) + " days");
  }
  return chr::sys_days(ymd);
}

// The window of shift `s` on the local date `day`: each boundary is the first instant the wall
// clock shows it (TimeZone::FirstInstantAtOrAfter).
ShiftWindow WindowOf(const ShiftCalendar& calendar, chr::sys_days day, const Shift& s) {
  const std::int64_t midnight = day.time_since_epoch().count() * kDaySeconds;
  const std::int64_t start = midnight + s.start_minute * 60;
  const std::int64_t end = midnight + (s.end_minute <= s.start_minute ? kDaySeconds : 0) +
                           static_cast<std::int64_t>(s.end_minute) * 60;
  ShiftWindow w;
  w.date = DateString(chr::year_month_day(day));
  w.shift = s;
  w.from = db::Time(chr::seconds(calendar.time_zone.FirstInstantAtOrAfter(start)));
  w.to = db::Time(chr::seconds(calendar.time_zone.FirstInstantAtOrAfter(end)));
  return w;
}

std::size_t IndexOf(const ShiftCalendar& calendar, const Shift& s) {
  for (std::size_t k = 0; k < calendar.shifts.size(); ++k) {
    if (calendar.shifts[k].name == s.name) return k;
  }
  throw InputError("", "shift",
                   "unknown shift " + Quoted(s.name) + "; the calendar has " + calendar.Describe());
}

// Civil fields of a count of seconds since 1970-01-01T00:00 (UTC or a wall clock).
std::string FormatSeconds(std::int64_t seconds, std::int64_t ms) {
  const std::int64_t days = FloorDiv(seconds, kDaySeconds);
  const std::int64_t sod = seconds - days * kDaySeconds;
  const chr::year_month_day ymd{chr::sys_days{chr::days{days}}};
  char buf[48];
  std::snprintf(buf, sizeof buf, "%sT%02d:%02d:%02d", DateString(ymd).c_str(),
                static_cast<int>(sod / 3600), static_cast<int>(sod / 60 % 60),
                static_cast<int>(sod % 60));
  std::string out = buf;
  if (ms != 0) {
    std::snprintf(buf, sizeof buf, ".%03d", static_cast<int>(ms));
    out += buf;
  }
  return out;
}

std::int64_t Ms(db::Time t) { return t.time_since_epoch().count(); }

// ---------------------------------------------------------------------------------------------
// Counting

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
// description of the check. A result without one is kNoCause.
constexpr const char* kNoCause = "no probable cause found";
struct TopCause {
  std::string cause = kNoCause, kind, description;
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
// Calendar

const Shift* ShiftCalendar::Find(std::string_view name) const {
  for (const Shift& s : shifts) {
    if (s.name == name) return &s;
  }
  return nullptr;
}

std::string ShiftCalendar::Describe() const {
  std::string out;
  for (const Shift& s : shifts) {
    if (!out.empty()) out += ", ";
    out += s.name + " (" + Clock(s.start_minute) + "-" + Clock(s.end_minute) + ")";
  }
  return out.empty() ? "no shifts" : out;
}

ShiftCalendar ParseShiftCalendar(const json& config, const std::string& source,
                                 const std::string& prefix) {
  const auto field = [&](const std::string& f) { return "field " + prefix + f; };
  if (!config.is_object()) {
    throw InputError(source, prefix.empty() ? "" : field("").substr(0, field("").size() - 1),
                     "the shift calendar must be an object {\"time_zone\": ..., \"shifts\": "
                     "[...]}");
  }
  for (const auto& [key, value] : config.items()) {
    if (key != "time_zone" && key != "shifts") {
      throw InputError(source, field(key), "unknown key; known: shifts, time_zone");
    }
  }
  ShiftCalendar calendar;
  if (config.contains("time_zone")) {
    const json& tz = config["time_zone"];
    if (!tz.is_string()) {
      throw InputError(
          source, field("time_zone"),
          "must be an IANA time zone name such as \"Europe/Berlin\", got " + tz.dump());
    }
    calendar.time_zone = TimeZone::Load(tz.get<std::string>(), source, field("time_zone"));
  }
  if (!config.contains("shifts")) return calendar;

  const json& shifts = config["shifts"];
  if (!shifts.is_array() || shifts.empty()) {
    throw InputError(source, field("shifts"),
                     "must be a non-empty array of {\"name\", \"start\", \"end\"}");
  }
  calendar.shifts.clear();
  // Which shift (by its index in the config) owns each minute of the day: catches overlaps.
  std::array<int, kMinutesPerDay> owner;
  owner.fill(-1);
  for (std::size_t k = 0; k < shifts.size(); ++k) {
    const std::string at = "shifts[" + std::to_string(k) + "]";
    const json& s = shifts[k];
    if (!s.is_object()) {
      throw InputError(source, field(at), "must be an object {\"name\", \"start\", \"end\"}");
    }
    for (const auto& [key, value] : s.items()) {
      if (key != "name" && key != "start" && key != "end") {
        throw InputError(source, field(at + "." + key), "unknown key; known: end, name, start");
      }
    }
    for (const char* key : {"name", "start", "end"}) {
      if (!s.contains(key)) throw InputError(source, field(at + "." + key), "is missing");
    }
    Shift shift;
    if (!s["name"].is_string() || !ValidShiftName(s["name"].get<std::string>())) {
      throw InputError(source, field(at + ".name"),
                       "must be 1 to 32 letters, digits, '-' or '_', got " + s["name"].dump());
    }
    shift.name = s["name"].get<std::string>();
    for (const Shift& other : calendar.shifts) {
      if (other.name == shift.name) {
        throw InputError(source, field(at + ".name"), "duplicate shift name " + Quoted(shift.name));
      }
    }
    for (const char* key : {"start", "end"}) {
      const json& value = s[key];
      const std::optional<int> minute =
          value.is_string() ? ParseClock(value.get<std::string>(), std::string(key) == "end")
                            : std::nullopt;
      if (!minute) {
        throw InputError(source, field(at + "." + key),
                         std::string("must be a time \"HH:MM\" on the 24-hour clock (00:00 to ") +
                             (std::string(key) == "end" ? "24:00" : "23:59") + "), got " +
                             value.dump());
      }
      (std::string(key) == "start" ? shift.start_minute : shift.end_minute) = *minute;
    }
    for (int m = 0; m < NominalMinutes(shift); ++m) {
      const int minute = (shift.start_minute + m) % kMinutesPerDay;
      if (owner[minute] >= 0) {
        const Shift& other = calendar.shifts[static_cast<std::size_t>(owner[minute])];
        throw InputError(source, field(at),
                         "shift " + Quoted(shift.name) + " (" + Clock(shift.start_minute) + "-" +
                             Clock(shift.end_minute) + ") overlaps shift " + Quoted(other.name) +
                             " (" + Clock(other.start_minute) + "-" + Clock(other.end_minute) +
                             ") from " + Clock(minute));
      }
      owner[minute] = static_cast<int>(k);
    }
    calendar.shifts.push_back(shift);
  }
  std::stable_sort(calendar.shifts.begin(), calendar.shifts.end(),
                   [](const Shift& a, const Shift& b) { return a.start_minute < b.start_minute; });
  return calendar;
}

json ShiftCalendarJson(const ShiftCalendar& calendar) {
  json shifts = json::array();
  for (const Shift& s : calendar.shifts) {
    shifts.push_back(
        {{"name", s.name}, {"start", Clock(s.start_minute)}, {"end", Clock(s.end_minute)}});
  }
  return {{"time_zone", calendar.time_zone.name()}, {"shifts", shifts}};
}

ShiftWindow ResolveShift(const ShiftCalendar& calendar, const std::string& date,
                         const std::string& shift) {
  const chr::sys_days day = ParseDate(date);
  const Shift* s = calendar.Find(shift);
  if (!s) {
    throw InputError(
        "", "shift",
        "unknown shift " + Quoted(shift) + "; the calendar has " + calendar.Describe());
  }
  return WindowOf(calendar, day, *s);
}

std::optional<ShiftWindow> ShiftAt(const ShiftCalendar& calendar, db::Time t) {
  const std::int64_t utc = FloorDiv(Ms(t), 1000);
  const std::int64_t local_day = FloorDiv(utc + calendar.time_zone.OffsetAt(utc), kDaySeconds);
  // A shift containing t starts on t's local date or the day before (it lasts < 26 h).
  for (std::int64_t day = local_day - 1; day <= local_day; ++day) {
    for (const Shift& s : calendar.shifts) {
      ShiftWindow w = WindowOf(calendar, chr::sys_days{chr::days{day}}, s);
      if (w.from <= t && t < w.to) return w;
    }
  }
  return std::nullopt;
}

ShiftWindow PreviousShift(const ShiftCalendar& calendar, const ShiftWindow& window) {
  const std::size_t k = IndexOf(calendar, window.shift);
  chr::sys_days day = ParseDate(window.date);
  if (k > 0) return WindowOf(calendar, day, calendar.shifts[k - 1]);
  return WindowOf(calendar, day - chr::days{1}, calendar.shifts.back());
}

ShiftWindow NextShift(const ShiftCalendar& calendar, const ShiftWindow& window) {
  const std::size_t k = IndexOf(calendar, window.shift);
  chr::sys_days day = ParseDate(window.date);
  if (k + 1 < calendar.shifts.size()) return WindowOf(calendar, day, calendar.shifts[k + 1]);
  return WindowOf(calendar, day + chr::days{1}, calendar.shifts.front());
}

std::string IsoUtc(db::Time t) {
  const std::int64_t ms = Ms(t);
  const std::int64_t s = FloorDiv(ms, 1000);
  return FormatSeconds(s, ms - s * 1000) + "Z";
}

std::string IsoLocal(const TimeZone& zone, db::Time t) {
  const std::int64_t ms = Ms(t);
  const std::int64_t s = FloorDiv(ms, 1000);
  const std::int64_t offset = zone.OffsetAt(s);
  const std::int64_t magnitude = std::abs(offset);
  char buf[16];
  std::snprintf(buf, sizeof buf, "%c%02d:%02d", offset < 0 ? '-' : '+',
                static_cast<int>(magnitude / 3600), static_cast<int>(magnitude / 60 % 60));
  std::string out = FormatSeconds(s + offset, ms - s * 1000) + buf;
  if (magnitude % 60 != 0) {  // local mean time before ~1900
    std::snprintf(buf, sizeof buf, ":%02d", static_cast<int>(magnitude % 60));
    out += buf;
  }
  return out;
}

// ---------------------------------------------------------------------------------------------
// The report

json ShiftReportJson(const ShiftCalendar& calendar, const std::string& date,
                     const std::string& shift, const std::optional<std::string>& line,
                     const std::vector<db::ResultRow>& rows, std::optional<db::Time> now) {
  const ShiftWindow w = ResolveShift(calendar, date, shift);
  const TimeZone& zone = calendar.time_zone;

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
  j["shift_start"] = Clock(w.shift.start_minute);
  j["shift_end"] = Clock(w.shift.end_minute);
  j["from"] = IsoUtc(w.from);
  j["to"] = IsoUtc(w.to);
  j["from_local"] = IsoLocal(zone, w.from);
  j["to_local"] = IsoLocal(zone, w.to);
  const std::int64_t duration_s = (Ms(w.to) - Ms(w.from)) / 1000;
  const std::int64_t nominal_s = NominalMinutes(w.shift) * 60LL;
  j["duration_s"] = duration_s;
  j["nominal_duration_s"] = nominal_s;
  j["generated_at"] = now ? json(IsoUtc(*now)) : json(nullptr);
  j["complete"] = now ? json(*now >= w.to) : json(nullptr);

  const Tally total = TallyOf(in);
  PutTally(j, total);
  j["first_result_at"] = in.empty() ? json(nullptr) : json(IsoUtc(in.front()->measured_at));
  j["last_result_at"] = in.empty() ? json(nullptr) : json(IsoUtc(in.back()->measured_at));

  json notes = json::array();
  if (total.tested == 0) {
    notes.push_back(
        "No unit was tested in this shift: every count is 0 and the yields are 0 by definition, "
        "not measured.");
  }
  if (duration_s != nominal_s) {
    char buf[160];
    std::snprintf(buf, sizeof buf,
                  "The clocks changed during this shift (%s): it lasted %.4g h instead of %.4g h.",
                  zone.name().c_str(), duration_s / 3600.0, nominal_s / 3600.0);
    notes.push_back(buf);
  }
  if (now && *now < w.from) {
    notes.push_back("The shift has not started yet.");
  } else if (now && *now < w.to) {
    notes.push_back("The shift is still running (until " + IsoLocal(zone, w.to) +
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
    labels.push_back(IsoLocal(zone, w.from + chr::milliseconds(h * kHourMs)).substr(11, 5));
  }
  for (std::int64_t h = 0; h < hours; ++h) {
    const auto& b = buckets[static_cast<std::size_t>(h)];
    const db::Time start = w.from + chr::milliseconds(h * kHourMs);
    std::string label = labels[static_cast<std::size_t>(h)];
    if (std::count(labels.begin(), labels.end(), label) > 1) {
      label += " " + zone.AbbreviationAt(FloorDiv(Ms(start), 1000));
    }
    hourly.push_back({{"from", IsoUtc(start)},
                      {"from_local", IsoLocal(zone, start)},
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
                          {"at", IsoUtc(row->measured_at)},
                          {"at_local", IsoLocal(zone, row->measured_at)},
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

// ---------------------------------------------------------------------------------------------
// The page

namespace {

const json& Get(const json& j, const char* key) {
  static const json kNull;
  if (!j.is_object()) return kNull;
  const auto it = j.find(key);
  return it == j.end() ? kNull : *it;
}

std::string Text(const json& j) {
  if (j.is_string()) return j.get<std::string>();
  if (j.is_number_integer()) return std::to_string(j.get<std::int64_t>());
  if (j.is_number() || j.is_boolean()) return j.dump();
  return "-";
}

std::string Percent(const json& j) {
  if (!j.is_number()) return "-";
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.1f %%", 100.0 * j.get<double>());
  return buf;
}

double Number(const json& j) {
  return j.is_number() ? j.get<double>() : std::numeric_limits<double>::quiet_NaN();
}

// "07:12" from "2026-12-14T07:12:30+01:00", with month and day ("12-15 01:10") when the date is
// not `date`, and with the UTC offset ("02:24 +01:00") where the clocks change in the shift, so
// that the hour that happens twice reads unambiguously.
std::string LocalClock(const json& iso, const std::string& date, bool with_offset) {
  if (!iso.is_string()) return "-";
  const std::string s = iso.get<std::string>();
  if (s.size() < 20) return s;
  std::string out =
      s.compare(0, 10, date) == 0 ? s.substr(11, 5) : s.substr(5, 5) + " " + s.substr(11, 5);
  const std::size_t offset = s.find_first_of("+-Z", 19);
  if (with_offset && offset != std::string::npos) out += " " + s.substr(offset);
  return out;
}

std::vector<std::string> TallyCells(const json& e) {
  const json& retests = Get(e, "retests");
  return {Text(Get(e, "tested")),
          Text(Get(e, "passed")),
          Text(Get(e, "failed")),
          Text(Get(e, "invalid")),
          Percent(Get(e, "first_pass_yield")),
          Text(Get(e, "results")),
          Text(Get(retests, "serials")) + " (+" + Text(Get(retests, "extra_results")) + ")"};
}

const std::vector<std::string> kTallyHeader = {
    "tested", "passed", "failed", "invalid", "first-pass yield", "results", "retested (+results)"};

Table BreakdownTable(const json& entries, std::vector<std::string> keys,
                     std::vector<std::string> key_header) {
  Table t{"", key_header, {}, std::string(keys.size(), 'l')};
  t.header.insert(t.header.end(), kTallyHeader.begin(), kTallyHeader.end());
  if (!entries.is_array()) return t;
  for (const json& e : entries) {
    std::vector<std::string> row;
    for (const std::string& k : keys) row.push_back(Text(Get(e, k.c_str())));
    const std::vector<std::string> cells = TallyCells(e);
    row.insert(row.end(), cells.begin(), cells.end());
    t.rows.push_back(std::move(row));
  }
  return t;
}

}  // namespace

Document BuildShiftDocument(const json& report) {
  const std::string date = Text(Get(report, "date"));
  const json& line = Get(report, "line");
  Document doc;
  doc.title = "Shift " + Text(Get(report, "shift")) + " on " + date + ", " +
              (line.is_string() ? "line " + line.get<std::string>() : "all lines");
  const double duration_h = Number(Get(report, "duration_s")) / 3600.0;
  char hours[32];
  std::snprintf(hours, sizeof hours, "%.4g h", duration_h);
  doc.subtitle = Text(Get(report, "shift_start")) + "-" + Text(Get(report, "shift_end")) +
                 " local time (" + Text(Get(report, "time_zone")) + "), " + hours + ": " +
                 Text(Get(report, "from_local")) + " to " + Text(Get(report, "to_local")) +
                 " (UTC " + Text(Get(report, "from")) + " to " + Text(Get(report, "to")) + ")";

  // Headline.
  Section summary{"Summary", {}};
  const json& retests = Get(report, "retests");
  summary.blocks.push_back(Figures{{
      {"first-pass yield", Percent(Get(report, "first_pass_yield")), "first_pass_yield"},
      {"units tested", Text(Get(report, "tested")), "tested"},
      {"passed", Text(Get(report, "passed")), "passed"},
      {"failed", Text(Get(report, "failed")), "failed"},
      {"invalid", Text(Get(report, "invalid")), "invalid"},
      {"units retested", Text(Get(retests, "serials")), "retested"},
      {"results", Text(Get(report, "results")), "results"},
  }});
  summary.blocks.push_back(
      Paragraph{"Final yield (passed / tested) " + Percent(Get(report, "final_yield")) + "; " +
                Text(Get(report, "passed_after_retest")) + " unit(s) passed only after a retest; " +
                Text(Get(retests, "extra_results")) + " result(s) were retests."});
  const json& notes = Get(report, "notes");
  if (notes.is_array()) {
    for (const json& n : notes) summary.blocks.push_back(Paragraph{"Note: " + Text(n)});
  }
  doc.sections.push_back(std::move(summary));

  // Hour by hour.
  Section hourly{"Hour by hour", {}};
  const json& hours_json = Get(report, "hourly");
  if (hours_json.is_array() && !hours_json.empty()) {
    Chart results;
    results.title = "results per hour by verdict";
    results.x_axis = {"hour starting (local time)", ""};
    results.y_axis = {"results", ""};
    results.height = 200;
    Chart fpy;
    fpy.title = "first-pass yield of the units first tested in each hour";
    fpy.x_axis = results.x_axis;
    fpy.y_axis = {"first-pass yield", "%"};
    fpy.height = 200;
    Series pass{"pass", {}, {}, "#2ca02c", false, true};
    Series fail{"fail", {}, {}, "#d62728", false, true};
    Series invalid{"invalid", {}, {}, "#ff7f0e", false, true};
    Series yield{"first-pass yield [%]", {}, {}, "#1f77b4", false, true};
    Table table{"",
                {"hour (local)", "results", "pass", "fail", "invalid", "units first tested",
                 "first-pass yield"},
                {}};
    double k = 0;
    for (const json& h : hours_json) {
      const std::string label = Text(Get(h, "label"));
      results.x.push_back(k);
      results.x_labels.push_back(label);
      fpy.x.push_back(k);
      fpy.x_labels.push_back(label);
      k += 1;
      pass.y.push_back(Number(Get(h, "pass")));
      fail.y.push_back(Number(Get(h, "fail")));
      invalid.y.push_back(Number(Get(h, "invalid")));
      yield.y.push_back(100.0 * Number(Get(h, "first_pass_yield")));  // null: a gap
      table.rows.push_back({label, Text(Get(h, "results")), Text(Get(h, "pass")),
                            Text(Get(h, "fail")), Text(Get(h, "invalid")),
                            Text(Get(h, "units_started")), Percent(Get(h, "first_pass_yield"))});
    }
    results.series = {pass, fail, invalid};
    fpy.series = {yield};
    hourly.blocks.push_back(results);
    hourly.blocks.push_back(fpy);
    hourly.blocks.push_back(table);
  } else {
    hourly.blocks.push_back(Paragraph{"The shift has no hours (it lies in a clock change)."});
  }
  doc.sections.push_back(std::move(hourly));

  // The units to act on.
  Section open{"Units that did not pass (by their last result in the shift)", {}};
  const json& not_passed = Get(report, "not_passed");
  const bool clocks_change = Get(report, "duration_s") != Get(report, "nominal_duration_s");
  if (not_passed.is_array() && !not_passed.empty()) {
    Table t{"",
            {"serial", "verdict", "last result (local)", "station", "test", "results",
             "first violation"},
            {},
            "lllllrw"};
    for (const json& u : not_passed) {
      t.rows.push_back({Text(Get(u, "serial")), Text(Get(u, "verdict")),
                        LocalClock(Get(u, "at_local"), date, clocks_change),
                        Text(Get(u, "station")), Text(Get(u, "test")), Text(Get(u, "results")),
                        Text(Get(u, "message"))});
    }
    open.blocks.push_back(std::move(t));
  } else {
    open.blocks.push_back(Paragraph{Number(Get(report, "tested")) > 0
                                        ? "Every unit tested in this shift passed."
                                        : "No unit was tested in this shift."});
  }
  doc.sections.push_back(std::move(open));

  // Failure reasons.
  Section reasons{"Most frequent failure reasons (failed results)", {}};
  const json& reasons_json = Get(report, "failure_reasons");
  if (reasons_json.is_array() && !reasons_json.empty()) {
    Table t{"", {"kind", "what", "results", "units", "stations", "latest message"}, {}, "llrrww"};
    for (const json& r : reasons_json) {
      std::string stations;
      for (const json& s : Get(r, "stations").is_array() ? Get(r, "stations") : json::array()) {
        stations += (stations.empty() ? "" : ", ") + Text(s);
      }
      t.rows.push_back({Text(Get(r, "kind")), Text(Get(r, "name")), Text(Get(r, "results")),
                        Text(Get(r, "serials")), stations, Text(Get(r, "example"))});
    }
    reasons.blocks.push_back(std::move(t));
    if (Number(Get(report, "failure_reasons_omitted")) > 0) {
      reasons.blocks.push_back(Paragraph{Text(Get(report, "failure_reasons_omitted")) +
                                         " less frequent reason(s) not shown."});
    }
  } else {
    reasons.blocks.push_back(Paragraph{"No failed results."});
  }
  doc.sections.push_back(std::move(reasons));

  // The same failed results by their top probable cause: a Pareto.
  Section pareto{"Failed results by probable cause (Pareto)", {}};
  const json& causes = Get(Get(report, "probable_causes"), "causes");
  if (causes.is_array() && !causes.empty()) {
    Table t{"",
            {"probable cause", "results", "units", "share", "cumulative", "bands that failed",
             "latest cause found"},
            {},
            "lrrrrww"};
    for (const json& c : causes) {
      std::string bands;
      for (const json& b : Get(c, "bands").is_array() ? Get(c, "bands") : json::array()) {
        std::string what = Text(Get(b, "kind"));
        if (Get(b, "name").is_string() && !Get(b, "name").get<std::string>().empty()) {
          what += " " + Text(Get(b, "name"));
        }
        bands += (bands.empty() ? "" : ", ") + what + " (" + Text(Get(b, "results")) + ")";
      }
      t.rows.push_back({Text(Get(c, "cause")), Text(Get(c, "results")), Text(Get(c, "serials")),
                        Percent(Get(c, "share")), Percent(Get(c, "cumulative_share")), bands,
                        Get(c, "example").is_string() && !Get(c, "example").get<std::string>().empty()
                            ? Text(Get(c, "example"))
                            : "-"});
    }
    pareto.blocks.push_back(std::move(t));
    pareto.blocks.push_back(Paragraph{
        "Each failed result counts once, under the top probable cause its check found (the "
        "library effect or parameter drift that explains most of its deviation from the "
        "benchmark); \"" + std::string(kNoCause) + "\": nothing in the library explains a "
        "material share, or the result predates the search."});
  } else {
    pareto.blocks.push_back(Paragraph{"No failed results."});
  }
  doc.sections.push_back(std::move(pareto));

  Section by_station{"By station", {}};
  by_station.blocks.push_back(
      BreakdownTable(Get(report, "stations"), {"station", "line"}, {"station", "line"}));
  doc.sections.push_back(std::move(by_station));
  Section by_test{"By test", {}};
  by_test.blocks.push_back(BreakdownTable(Get(report, "tests"), {"test"}, {"test"}));
  doc.sections.push_back(std::move(by_test));
  Section by_line{"By line", {}};
  by_line.blocks.push_back(BreakdownTable(Get(report, "lines"), {"line"}, {"line"}));
  doc.sections.push_back(std::move(by_line));

  Section definitions{"Definitions", {}};
  definitions.blocks.push_back(Paragraph{
      "Counted over the results of units measured in the shift window. Tested: distinct "
      "serials with a result. Passed, failed, invalid: serials by their last result. First-pass "
      "yield: serials whose first result passed, divided by tested (0 when nothing was tested). "
      "Retested: serials with more than one result; +results: the results beyond each first. "
      "Invalid: the station did not apply the test's excitation (not a unit failure). The "
      "breakdowns apply the same definitions to each station's, test's and line's results."});
  doc.sections.push_back(std::move(definitions));
  return doc;
}

std::string ShiftReportHtml(const json& report) { return RenderHtml(BuildShiftDocument(report)); }

}  // namespace epsqc::report
