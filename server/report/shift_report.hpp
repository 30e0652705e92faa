#pragma once
/// The shift report (interface.md, `GET /api/v1/reports/shift` and `/reports/shift`): what a line
/// lead reads at shift handover. Pure functions, no HTTP: the daemon resolves the shift, lists
/// the results of its window from the Store and hands them to ShiftReportJson; the page is
/// rendered from that JSON, so the page and the API always agree.
///
/// Definitions (over the results of units *measured* in [from, to), of one line or all, in
/// measurement order):
///   tested            distinct serials with at least one result;
///   passed / failed / invalid
///                     serials by their *last* result (so tested = passed + failed + invalid);
///   first_pass_yield  serials whose *first* result passed / tested, in 0..1 (0 when nothing was
///                     tested, with a note saying so: never NaN);
///   retests           serials with more than one result, and the results beyond each first.
/// The same definitions, restricted to a station's, a test's or a line's results, give the
/// breakdowns.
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
#include "server/report/html.hpp"
#include "server/report/time_zone.hpp"

namespace epsqc::report {

/// One shift of the plant's day.
struct Shift {
  std::string name;      ///< e.g. "A"; letters, digits, '-' and '_'
  int start_minute = 0;  ///< [min] after local midnight, 0..1439
  int end_minute = 0;    ///< [min] after local midnight, 0..1439; <= start: the next day
};

/// The plant's shifts and time zone. Default: interface.md's A 06:00-14:00, B 14:00-22:00,
/// C 22:00-06:00, in UTC.
struct ShiftCalendar {
  std::vector<Shift> shifts = {{"A", 360, 840}, {"B", 840, 1320}, {"C", 1320, 360}};
  TimeZone time_zone = TimeZone::Utc();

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

/// The report of one shift (schema "epsqc.shift_report/1"; keys in docs/shift-reports.md).
/// `rows` are Store::ListResults(from, to, line) of ResolveShift(calendar, date, shift); rows
/// outside the window or of another line are ignored. `now`, if given, marks a shift that is
/// still running (`complete: false`). Throws InputError as ResolveShift does.
nlohmann::json ShiftReportJson(const ShiftCalendar& calendar, const std::string& date,
                               const std::string& shift, const std::optional<std::string>& line,
                               const std::vector<db::ResultRow>& rows,
                               std::optional<db::Time> now = std::nullopt);

/// The report as a Document: headline figures, charts of results and first-pass yield per hour,
/// the units that did not pass, failure reasons and the breakdowns. Every string from the data
/// is escaped by RenderHtml. Tolerates missing keys (shown as "-").
Document BuildShiftDocument(const nlohmann::json& report);

/// RenderHtml(BuildShiftDocument(report)): one self-contained page that opens offline and
/// prints on white paper.
std::string ShiftReportHtml(const nlohmann::json& report);

/// "2026-12-14T06:00:00Z" (".123" before the Z when the milliseconds are not 0).
std::string IsoUtc(db::Time t);
/// "2026-12-14T07:00:00+01:00": the wall clock of `zone` at `t`, with its offset.
std::string IsoLocal(const TimeZone& zone, db::Time t);

}  // namespace epsqc::report
