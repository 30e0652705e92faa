// Shift reports (interface.md): what a line lead reads at handover.
//
//   GET /api/v1/reports/shift?date=YYYY-MM-DD&shift=NAME[&line=L]   viewer+  JSON
//   GET /reports/shift?date=...&shift=...[&line=L]                  viewer+  the printable page
//
// Without date and shift: the shift running now (the calendar of the config, UTC by default).

#include "core/common/error.hpp"
#include "server/api/app.hpp"
#include "server/report/shift_report.hpp"

namespace epsqc::api {
namespace {

// The one report both routes answer with: the JSON and the page are written from it.
report::ShiftReport Report(Context& ctx) {
  const report::ShiftCalendar& calendar = ctx.app.calendar();
  std::string date, shift;
  const bool has_date = ctx.query.contains("date"), has_shift = ctx.query.contains("shift");
  if (!has_date && !has_shift) {
    const auto now = report::ShiftAt(calendar, ctx.now);
    if (!now) {
      throw ApiError(http::status::bad_request, "missing_parameter",
                     "no shift is running now; give date=YYYY-MM-DD and shift=NAME", "date");
    }
    date = now->date;
    shift = now->shift.name;
  } else {
    date = ctx.RequiredQuery("date");
    shift = ctx.RequiredQuery("shift");
  }
  std::optional<std::string> line;
  if (ctx.query.contains("line") && !ctx.query.at("line").empty()) line = ctx.query.at("line");
  try {
    const report::ShiftWindow window = report::ResolveShift(calendar, date, shift);
    const auto rows = ctx.store().ListResults(window.from, window.to, line);
    return report::BuildShiftReport(calendar, date, shift, line, rows, ctx.now);
  } catch (const InputError& e) {
    // A bad date or shift name is a bad query (400), named as the query parameter.
    throw ApiError(http::status::bad_request, "bad_parameter", e.what(), e.location());
  }
}

Response ShiftJson(Context& ctx) {
  return JsonResponse(ctx.request, http::status::ok, report::ShiftReportToJson(Report(ctx)));
}

Response ShiftPage(Context& ctx) {
  return TextResponse(ctx.request, http::status::ok, "text/html; charset=utf-8",
                      report::ShiftReportHtml(Report(ctx)));
}

}  // namespace

void AddReportRoutes(std::vector<Route>& routes) {
  routes.push_back({http::verb::get, "/api/v1/reports/shift", db::Role::kViewer, ShiftJson, false,
                    "shift report (JSON)"});
  routes.push_back({http::verb::get, "/reports/shift", db::Role::kViewer, ShiftPage, true,
                    "shift report (printable page)"});
}

}  // namespace epsqc::api
