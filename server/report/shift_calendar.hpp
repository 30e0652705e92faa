#pragma once
/// The shift calendar: the plant's shifts on its local wall clock, and the UTC window of a shift
/// on a date. Pure functions; the shift report (shift_report.hpp) counts the results of a window.
///
/// The calendar: shifts on the plant's local wall clock (start and end in minutes after local
/// midnight; a shift whose end <= start ends the next day and belongs to the date it starts on)
/// in an IANA time zone. A boundary is the first instant the wall clock shows that time, so a
/// night shift on a DST night lasts 7 or 9 hours and consecutive shifts always meet.

#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "db/store.hpp"
#include "server/time/time_zone.hpp"

namespace epsqc::report {

/// One shift of the plant's day.
struct Shift {
  std::string name;      ///< e.g. "A"; letters, digits, '-' and '_'
  int start_minute = 0;  ///< [min] after local midnight, 0..1439
  int end_minute = 0;    ///< [min] after local midnight, 0..1439; <= start: the next day

  /// [min] it lasts on a day without a clock change (end <= start: into the next day).
  int NominalMinutes() const;
};

/// The plant's shifts and time zone. Default: interface.md's A 06:00-14:00, B 14:00-22:00,
/// C 22:00-06:00, in UTC.
struct ShiftCalendar {
  std::vector<Shift> shifts = {{"A", 360, 840}, {"B", 840, 1320}, {"C", 1320, 360}};
  times::TimeZone time_zone = times::TimeZone::Utc();

  /// The shift of that name (exact match), or nullptr.
  const Shift* Find(std::string_view name) const;
  /// "A (06:00-14:00), B (14:00-22:00), C (22:00-06:00)", for error messages.
  std::string Describe() const;
};

/// The calendar of the daemon's config:
///
///     {"time_zone": "Europe/Berlin",
///      "shifts": [{"name": "A", "start": "06:00", "end": "14:00"}, ...]}
///
/// Both keys are optional (defaults as ShiftCalendar). Times are "HH:MM" on the 24-hour clock
/// ("24:00" is allowed as an end). Strict: throws InputError(source, "field <prefix>...", ...)
/// for an unknown key, a bad time, an empty or duplicate name, overlapping shifts, no shifts or
/// an unknown time zone. `prefix` is where the object sits in a larger document (e.g.
/// "shift_calendar."). Shifts are kept in the order of their start in the day.
ShiftCalendar ParseShiftCalendar(const nlohmann::json& config, const std::string& source,
                                 const std::string& prefix = "");

/// The calendar as ParseShiftCalendar reads it.
nlohmann::json ShiftCalendarJson(const ShiftCalendar& calendar);

/// One shift on one date: its window [from, to) in UTC.
struct ShiftWindow {
  std::string date;  ///< YYYY-MM-DD: the local date the shift starts on
  Shift shift;
  db::Time from{}, to{};
};

/// The window of shift `shift` on the local date `date` ("YYYY-MM-DD"). Throws InputError with
/// location "date" for anything but a real calendar date in that form ("2026-02-30",
/// "14.12.2026"), or "shift" for a name the calendar does not have (listing those it has).
ShiftWindow ResolveShift(const ShiftCalendar& calendar, const std::string& date,
                         const std::string& shift);

/// The shift whose window contains `t`, or nothing if `t` falls between shifts.
std::optional<ShiftWindow> ShiftAt(const ShiftCalendar& calendar, db::Time t);

/// The shift before / after `window` in the calendar (possibly on another date).
ShiftWindow PreviousShift(const ShiftCalendar& calendar, const ShiftWindow& window);
ShiftWindow NextShift(const ShiftCalendar& calendar, const ShiftWindow& window);

/// "06:00": `minute` (0..1439) after midnight on the 24-hour clock.
std::string ClockText(int minute);

}  // namespace epsqc::report
