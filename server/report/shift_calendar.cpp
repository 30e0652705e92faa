#include "server/report/shift_calendar.hpp"

#include <algorithm>
#include <cctype>
#include <chrono>

#include "core/common/error.hpp"
#include "server/time/iso_time.hpp"

namespace epsqc::report {
namespace {

namespace chr = std::chrono;
using nlohmann::json;

constexpr std::int64_t kDaySeconds = 86400;
constexpr int kMinutesPerDay = 1440;

// User input quoted in a message: at most 40 characters, so a message stays one short line.
std::string Quoted(std::string_view text) {
  std::string out = "'";
  out += text.size() > 40 ? std::string(text.substr(0, 40)) + "..." : std::string(text);
  return out + "'";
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

bool ValidShiftName(const std::string& name) {
  if (name.empty() || name.size() > 32) return false;
  return std::all_of(name.begin(), name.end(), [](char c) {
    return std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_';
  });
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
  w.date = times::FormatDate(chr::year_month_day(day));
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

}  // namespace

std::string ClockText(int minute) {
  const char text[] = {
      static_cast<char>('0' + minute / 600), static_cast<char>('0' + minute / 60 % 10), ':',
      static_cast<char>('0' + minute % 60 / 10), static_cast<char>('0' + minute % 10)};
  return std::string(text, sizeof text);
}

int Shift::NominalMinutes() const {
  const int d = end_minute - start_minute;
  return d > 0 ? d : d + kMinutesPerDay;
}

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
    out += s.name + " (" + ClockText(s.start_minute) + "-" + ClockText(s.end_minute) + ")";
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
    calendar.time_zone = times::TimeZone::Load(tz.get<std::string>(), source, field("time_zone"));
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
    for (int m = 0; m < shift.NominalMinutes(); ++m) {
      const int minute = (shift.start_minute + m) % kMinutesPerDay;
      if (owner[minute] >= 0) {
        const Shift& other = calendar.shifts[static_cast<std::size_t>(owner[minute])];
        throw InputError(source, field(at),
                         "shift " + Quoted(shift.name) + " (" + ClockText(shift.start_minute) +
                             "-" + ClockText(shift.end_minute) + ") overlaps shift " +
                             Quoted(other.name) + " (" + ClockText(other.start_minute) + "-" +
                             ClockText(other.end_minute) + ") from " + ClockText(minute));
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
        {{"name", s.name}, {"start", ClockText(s.start_minute)}, {"end", ClockText(s.end_minute)}});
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
  const std::int64_t utc = times::FloorDiv(t.time_since_epoch().count(), 1000);
  const std::int64_t local_day =
      times::FloorDiv(utc + calendar.time_zone.OffsetAt(utc), kDaySeconds);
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

}  // namespace epsqc::report
