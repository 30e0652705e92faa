// Shift reports (interface.md): what a line lead reads at handover, and the shift's results as
// files for other programs (docs/exports.md).
//
//   GET /api/v1/reports/shift?date=YYYY-MM-DD&shift=NAME[&line=L]   viewer+  JSON
//   GET /reports/shift?date=...&shift=...[&line=L]                  viewer+  the printable page
//   GET /api/v1/reports/shift.csv?date=...&shift=...[&line=L]       viewer+  every result, CSV
//   GET /api/v1/reports/shift.dfq?date=...&shift=...[&line=L][&profile=P][&test=T][&version=N]
//                                                                   viewer+  Q-DAS AQDEF (DFQ)
//
// Without date and shift: the shift running now (the calendar of the config, UTC by default).

#include <algorithm>
#include <set>
#include <stdexcept>

#include "core/common/error.hpp"
#include "server/api/app.hpp"
#include "server/report/shift_export.hpp"
#include "server/report/shift_report.hpp"

namespace epsqc::api {
namespace {

using nlohmann::json;

// The shift and line a query names: date and shift, or the shift running now.
struct ShiftQuery {
  std::string date, shift;
  std::optional<std::string> line;
};

ShiftQuery ResolveShiftQuery(Context& ctx) {
  const report::ShiftCalendar& calendar = ctx.app.calendar();
  ShiftQuery q;
  const bool has_date = ctx.query.contains("date"), has_shift = ctx.query.contains("shift");
  if (!has_date && !has_shift) {
    const auto now = report::ShiftAt(calendar, ctx.now);
    if (!now) {
      throw ApiError(http::status::bad_request, "missing_parameter",
                     "no shift is running now; give date=YYYY-MM-DD and shift=NAME", "date");
    }
    q.date = now->date;
    q.shift = now->shift.name;
  } else {
    q.date = ctx.RequiredQuery("date");
    q.shift = ctx.RequiredQuery("shift");
  }
  if (ctx.query.contains("line") && !ctx.query.at("line").empty()) q.line = ctx.query.at("line");
  return q;
}

// The window of the query's shift; a bad date or shift name is a bad query (400), named as the
// query parameter.
report::ShiftWindow WindowOf(Context& ctx, const ShiftQuery& q) {
  try {
    return report::ResolveShift(ctx.app.calendar(), q.date, q.shift);
  } catch (const InputError& e) {
    throw ApiError(http::status::bad_request, "bad_parameter", e.what(), e.location());
  }
}

// What the report knows of the rows' units beyond their results: the plans of their versions and
// their stored causes from all their tests' traces.
report::UnitContext UnitContextOf(db::Store& store, const std::vector<db::ResultRow>& rows) {
  report::UnitContext context;
  std::set<std::int64_t> versions;
  std::set<std::string> serials;
  for (const db::ResultRow& row : rows) {
    versions.insert(row.profile_version_id);
    serials.insert(row.serial);
  }
  for (const std::int64_t id : versions) context.plans[id] = store.TestPlanOfVersion(id);
  for (const std::string& serial : serials) {
    const auto unit = store.GetUnit(serial);
    if (!unit || !unit->cause_search.is_object()) continue;
    report::UnitCause cause;
    cause.probable_causes = unit->probable_causes;
    const auto ids = unit->cause_search.find("measurements");
    if (ids != unit->cause_search.end() && ids->is_array()) {
      for (const auto& id : *ids) {
        if (id.is_number_integer()) cause.measurements.push_back(id.get<std::int64_t>());
      }
    }
    context.causes.emplace(serial, std::move(cause));
  }
  return context;
}

// The one report both routes answer with: the JSON and the page are written from it. The rows
// are the units' (their results before the shift's end), so each unit is judged over its plan.
report::ShiftReport Report(Context& ctx) {
  const ShiftQuery q = ResolveShiftQuery(ctx);
  const report::ShiftWindow window = WindowOf(ctx, q);
  const auto rows = ctx.store().ListUnitResults(window.from, window.to, q.line);
  return report::BuildShiftReport(ctx.app.calendar(), q.date, q.shift, q.line, rows,
                                  UnitContextOf(ctx.store(), rows), ctx.now);
}

Response ShiftJson(Context& ctx) {
  return JsonResponse(ctx.request, http::status::ok, report::ShiftReportToJson(Report(ctx)));
}

Response ShiftPage(Context& ctx) {
  return TextResponse(ctx.request, http::status::ok, "text/html; charset=utf-8",
                      report::ShiftReportHtml(Report(ctx)));
}

// ---------------------------------------------------------------------------------------------
// Exports

// The rows of the query's shift, refused (before any is loaded) beyond the export's bound.
std::vector<db::ResultRow> LoadExportRows(Context& ctx, const report::ShiftWindow& w,
                                          const ShiftQuery& q, bool with_units = true) {
  const std::int64_t n = ctx.store().CountResults(w.from, w.to, q.line);
  if (n > report::kMaxExportResults) {
    throw ApiError(http::status::unprocessable_entity, "too_many_results",
                   "shift " + q.shift + " of " + q.date + (q.line ? " on line " + *q.line : "") +
                       " has " + std::to_string(n) + " results, more than an export takes (" +
                       std::to_string(report::kMaxExportResults) + "); " +
                       (q.line ? "ask the database administrator for a dump"
                               : "export one line at a time (line=...)"),
                   q.line ? "" : "line");
  }
  // The units' results (their earlier tests too, for their verdicts), or the window's alone.
  return with_units ? ctx.store().ListUnitResults(w.from, w.to, q.line)
                    : ctx.store().ListResults(w.from, w.to, q.line);
}

// The profile versions the rows were checked against.
report::ExportVersions VersionsOf(Context& ctx, const std::vector<const db::ResultRow*>& rows) {
  std::set<std::int64_t> ids;
  for (const db::ResultRow* row : rows) ids.insert(row->profile_version_id);
  report::ExportVersions versions;
  for (const std::int64_t id : ids) {
    if (const auto v = ctx.store().GetVersion(id)) {
      versions[id] = {v->profile_name, v->version, v->bands};
    }
  }
  return versions;
}

// A file to save: its type, `attachment` with a name of safe characters only, and no sniffing.
Response FileResponse(Context& ctx, const std::string& content_type, std::string body,
                      const std::string& file_name) {
  Response res = TextResponse(ctx.request, http::status::ok, content_type, std::move(body));
  res.set(http::field::content_disposition, "attachment; filename=\"" + file_name + "\"");
  res.set("X-Content-Type-Options", "nosniff");
  return res;
}

Response ShiftCsv(Context& ctx) {
  const ShiftQuery q = ResolveShiftQuery(ctx);
  const report::ShiftWindow w = WindowOf(ctx, q);
  const std::vector<db::ResultRow> rows = LoadExportRows(ctx, w, q);
  const std::vector<const db::ResultRow*> in = report::RowsInShift(w, q.line, rows);
  const std::vector<report::ShiftUnit> units =
      report::UnitsInShift(w, q.line, rows, UnitContextOf(ctx.store(), rows));
  return FileResponse(ctx, "text/csv; charset=utf-8",
                      report::ShiftCsv(in, VersionsOf(ctx, in), units),
                      report::ExportFileName(w, q.line, {}, "csv"));
}

std::string PartText(const report::DfqPart& p) {
  return "profile=" + p.profile + " version=" + std::to_string(p.version) + " test=" + p.test +
         " (" + std::to_string(p.results) + " results)";
}

// The shift's units as one DFQ: a part block per profile version (of `profile` and `version`,
// if given), one value line per unit with every test of its plan.
Response UnitsDfq(Context& ctx, const ShiftQuery& q, const report::ShiftWindow& w,
                  const std::optional<std::string>& profile, const std::optional<int>& version) {
  const std::vector<db::ResultRow> rows = LoadExportRows(ctx, w, q);
  const std::vector<report::ShiftUnit> units =
      report::UnitsInShift(w, q.line, rows, UnitContextOf(ctx.store(), rows));
  std::vector<const db::ResultRow*> all;
  for (const db::ResultRow& row : rows) all.push_back(&row);
  const report::ExportVersions versions = VersionsOf(ctx, all);
  std::vector<std::int64_t> blocks;
  for (const std::int64_t id : report::DfqUnitBlocks(units)) {
    const auto v = versions.find(id);
    if (v == versions.end()) continue;
    if ((profile && v->second.profile != *profile) || (version && v->second.version != *version)) {
      continue;
    }
    blocks.push_back(id);
  }
  const std::string where =
      "shift " + q.shift + " of " + q.date + (q.line ? " on line " + *q.line : std::string());
  if (blocks.empty()) {
    std::string of;
    if (profile) of += " of profile '" + *profile + "'";
    if (version) of += " version " + std::to_string(*version);
    throw ApiError(http::status::not_found, "no_results",
                   "no unit" + of + " was tested in " + where, version ? "version"
                                                               : profile ? "profile"
                                                                         : "");
  }
  std::string body;
  try {
    body = report::ShiftUnitsDfq(units, versions, blocks, {w, q.line, ctx.app.calendar().time_zone});
  } catch (const InputError& e) {
    // Stored bands were validated when the version was added: this is not the query's fault.
    throw std::runtime_error(std::string("stored bands do not parse: ") + e.what());
  }
  std::vector<std::string> name_parts;
  if (profile) name_parts.push_back(*profile);
  if (version) name_parts.push_back("v" + std::to_string(*version));
  return FileResponse(ctx, "text/plain; charset=us-ascii", std::move(body),
                      report::ExportFileName(w, q.line, name_parts, "dfq"));
}

Response ShiftDfq(Context& ctx) {
  const ShiftQuery q = ResolveShiftQuery(ctx);
  const report::ShiftWindow w = WindowOf(ctx, q);
  std::optional<std::string> profile, test;
  std::optional<int> version;
  if (ctx.query.contains("profile") && !ctx.query.at("profile").empty()) {
    profile = ctx.query.at("profile");
  }
  if (ctx.query.contains("test") && !ctx.query.at("test").empty()) test = ctx.query.at("test");
  if (ctx.query.contains("version") && !ctx.query.at("version").empty()) {
    const std::int64_t n = ParseId(ctx.query.at("version"), "version");
    if (n > 1000000) {
      throw ApiError(http::status::bad_request, "bad_parameter",
                     "must be a version number from 1 to 1000000", "version");
    }
    version = static_cast<int>(n);
  }
  if (!test) return UnitsDfq(ctx, q, w, profile, version);
  const std::vector<db::ResultRow> rows = LoadExportRows(ctx, w, q, false);
  const std::vector<const db::ResultRow*> in = report::RowsInShift(w, q.line, rows);
  const report::ExportVersions versions = VersionsOf(ctx, in);
  std::vector<report::DfqPart> parts;
  for (const report::DfqPart& p : report::DfqParts(in, versions)) {
    if ((profile && p.profile != *profile) || (test && p.test != *test) ||
        (version && p.version != *version)) {
      continue;
    }
    parts.push_back(p);
  }
  const std::string where =
      "shift " + q.shift + " of " + q.date + (q.line ? " on line " + *q.line : std::string());
  if (parts.empty()) {
    std::string of;
    if (profile) of += " of profile '" + *profile + "'";
    if (version) of += " version " + std::to_string(*version);
    if (test) of += " in test '" + *test + "'";
    throw ApiError(http::status::not_found, "no_results",
                   "no passed or failed result" + of + " in " + where +
                       " (invalid results are not exported to a DFQ)",
                   test      ? "test"
                   : version ? "version"
                   : profile ? "profile"
                             : "");
  }
  if (parts.size() > 1) {
    // One part per file: the characteristics and their limits differ per test and version.
    // The parameter to add: the first whose value differs among the choices.
    std::string field = "version";
    if (!profile && std::any_of(parts.begin(), parts.end(),
                                [&](const auto& p) { return p.profile != parts[0].profile; })) {
      field = "profile";
    } else if (!test && std::any_of(parts.begin(), parts.end(),
                                    [&](const auto& p) { return p.test != parts[0].test; })) {
      field = "test";
    }
    std::string list;
    json choices = json::array();
    for (const report::DfqPart& p : parts) {
      list += (list.empty() ? "" : "; ") + PartText(p);
      choices.push_back({{"profile", p.profile},
                         {"version", p.version},
                         {"test", p.test},
                         {"results", p.results}});
    }
    json error = {{"code", "ambiguous_part"},
                  {"message", where + " has results of " + std::to_string(parts.size()) +
                                  " profile versions and tests, and a DFQ holds one: give " +
                                  field + " (and profile, test, version as needed): " + list},
                  {"field", field},
                  {"choices", choices}};
    return JsonResponse(ctx.request, http::status::unprocessable_entity, json{{"error", error}});
  }
  const report::DfqPart& part = parts.front();
  const auto v = versions.find(part.version_id);
  const report::ExportVersion part_version =
      v != versions.end() ? v->second : report::ExportVersion{};
  std::string body;
  try {
    body = report::ShiftDfq(in, part, part_version, {w, q.line, ctx.app.calendar().time_zone});
  } catch (const InputError& e) {
    // Stored bands were validated when the version was added: this is not the query's fault.
    throw std::runtime_error(std::string("stored bands do not parse: ") + e.what());
  }
  return FileResponse(
      ctx, "text/plain; charset=us-ascii", std::move(body),
      report::ExportFileName(w, q.line,
                             {part.profile, "v" + std::to_string(part.version), part.test}, "dfq"));
}

}  // namespace

void AddReportRoutes(std::vector<Route>& routes) {
  routes.push_back({http::verb::get, "/api/v1/reports/shift", db::Role::kViewer, ShiftJson, false,
                    "shift report (JSON)"});
  routes.push_back({http::verb::get, "/reports/shift", db::Role::kViewer, ShiftPage, true,
                    "shift report (printable page)"});
  routes.push_back({http::verb::get, "/api/v1/reports/shift.csv", db::Role::kViewer, ShiftCsv,
                    false, "a shift's results as CSV"});
  routes.push_back({http::verb::get, "/api/v1/reports/shift.dfq", db::Role::kViewer, ShiftDfq,
                    false, "a shift's characteristic values as a Q-DAS AQDEF file (DFQ)"});
}

}  // namespace epsqc::api
