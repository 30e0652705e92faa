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
/// The calendar and the shift windows are shift_calendar.hpp.

#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "db/store.hpp"
#include "server/report/html.hpp"
#include "server/report/shift_calendar.hpp"

namespace epsqc::report {

/// The Pareto's group of the failed results that have no probable cause.
inline constexpr const char* kNoProbableCause = "no probable cause found";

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

}  // namespace epsqc::report
