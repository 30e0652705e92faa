#pragma once
/// The shift report (interface.md, `GET /api/v1/reports/shift` and `/reports/shift`): what a line
/// lead reads at shift handover. Pure functions, no HTTP: the daemon resolves the shift, lists
/// the results of its window from the Store and hands them to BuildShiftReport; the JSON
/// (ShiftReportToJson) and the page (ShiftReportHtml) are both written from that one
/// ShiftReport, so the page and the API always agree.
///
/// Definitions (docs/shift-reports.md, with a worked example). The report counts *units*: a
/// unit is tested in the shift when it has a result measured in [from, to) (of the line, if
/// given). Its verdict is the unit verdict of core/eol/unit_verdict.hpp as of the shift's end:
/// from the last result of each test of its test plan measured before `to`, earlier shifts
/// included (so a signed report does not change when the unit is tested again later):
///   passed / failed / invalid / incomplete
///                     units by that verdict (tested = passed + failed + invalid + incomplete);
///   first_pass_yield  units whose every required test passed at its first attempt / tested,
///                     0..1 (0 when nothing was tested, with a note saying so: never NaN);
///   retests           units with a retest in the shift (a result of a test the unit had a
///                     result of already), and those results.
/// A unit is counted once, at the station and line of its last result in the shift (so the
/// station and line rows add up to the total); the test rows count, per test, the units that
/// ran it in the shift by the last result of that test. The test plan is that of the profile
/// version the unit's most recently stored result was checked against.
///
/// The calendar and the shift windows are shift_calendar.hpp.

#include <cstdint>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/eol/unit_verdict.hpp"
#include "db/store.hpp"
#include "server/report/html.hpp"
#include "server/report/shift_calendar.hpp"

namespace epsqc::report {

/// The Pareto's group of the failed results that have no probable cause.
inline constexpr const char* kNoProbableCause = "no probable cause found";

/// Results counted by their verdict.
struct VerdictCounts {
  std::int64_t pass = 0, fail = 0, invalid = 0;

  std::int64_t& operator[](db::Verdict verdict);
  /// pass + fail + invalid.
  std::int64_t Total() const { return pass + fail + invalid; }
};
/// {"pass", "fail", "invalid"}.
void to_json(nlohmann::json& j, const VerdictCounts& counts);

/// The report's definitions (above) over a set of units: the whole shift's, or one line's or
/// station's; or, for a test's row, the units that ran the test, by that test's results.
struct Tally {
  std::int64_t tested = 0;               ///< units (distinct serials) with a result in the shift
  std::int64_t passed = 0;               ///< units whose unit verdict is pass
  std::int64_t failed = 0;               ///< ... fail
  std::int64_t invalid = 0;              ///< ... invalid
  std::int64_t incomplete = 0;           ///< ... incomplete (a required test has no result)
  std::int64_t first_pass = 0;           ///< units whose every required test passed first time
  std::int64_t passed_after_retest = 0;  ///< passed units that are not first pass
  std::int64_t results = 0;              ///< results in the shift (of any verdict)
  VerdictCounts results_by_verdict;      ///< those results by their verdict
  std::int64_t retested = 0;             ///< units with a retest in the shift
  std::int64_t retest_results = 0;       ///< the retests in the shift

  /// first_pass / tested, 0..1; 0 when nothing was tested (never NaN).
  double FirstPassYield() const;
  /// passed / tested, 0..1; 0 when nothing was tested.
  double FinalYield() const;
};
/// The keys docs/shift-reports.md calls "the counts" (yields included): of the report itself
/// and of each breakdown row.
void to_json(nlohmann::json& j, const Tally& tally);

/// One hour of the shift, counted from its start (the last may be shorter). Written by
/// ShiftReportToJson, which knows the zone of its local time.
struct HourRow {
  db::Time from{};  ///< UTC start of the hour
  /// The local clock at `from` ("06:00"), with the zone's abbreviation where a label would
  /// repeat (the hour the clocks go back: "02:00 CEST", "02:00 CET").
  std::string label;
  VerdictCounts results;           ///< the results measured in the hour
  std::int64_t units_started = 0;  ///< units whose first result in the shift is in the hour
  std::int64_t first_pass = 0;     ///< of those, the units that are first pass

  /// first_pass / units_started, 0..1; nothing when no unit was first tested in the hour.
  std::optional<double> FirstPassYield() const;
};

/// The breakdowns: the Tally of the units counted at a line or station, or of a test's.
struct LineRow {
  std::string line;
  Tally tally;
};
struct StationRow {
  std::string station, line;
  Tally tally;
};
struct TestRow {
  std::string test;
  Tally tally;
};
/// The key(s) and the Tally's keys in one object.
void to_json(nlohmann::json& j, const LineRow& row);
void to_json(nlohmann::json& j, const StationRow& row);
void to_json(nlohmann::json& j, const TestRow& row);

/// One reason failed units failed: a (kind, name) of the violations of their failed required
/// tests' last results, as core/eol/check.hpp writes them ("envelope", "T_tb"); "unspecified"
/// for a failed result without a usable one.
struct FailureReason {
  std::string kind, name;
  std::int64_t units = 0;             ///< failed units with it (one count per unit)
  std::vector<std::string> tests;     ///< the tests whose results had it, sorted
  std::vector<std::string> stations;  ///< the stations of those results, sorted
  std::string example;                ///< the latest non-empty message; may be empty
};
void to_json(nlohmann::json& j, const FailureReason& reason);

/// A band the failed units of a probable cause failed, and how many of them did.
struct FailedBand {
  std::string kind, name;  ///< as FailureReason
  std::int64_t units = 0;  ///< one count per unit and band
};
void to_json(nlohmann::json& j, const FailedBand& band);

/// The failed units whose top probable cause is `cause`: one bar of the Pareto.
struct CauseGroup {
  /// The effect type (a sensor effect with its channel, "sensor_delay@T_tb") or the parameter
  /// address; kNoProbableCause for the units without one.
  std::string cause;
  std::optional<std::string> kind;  ///< "effect", "parameter"; nothing for kNoProbableCause
  std::int64_t units = 0;           ///< failed units in the group
  /// Of those, the units whose cause came from all their tests' traces together (the unit's
  /// cause); the others' from the failed test's own result (the unit's plan was not complete,
  /// or it was checked before unit causes were searched).
  std::int64_t from_all_tests = 0;
  double share = 0;               ///< units / the shift's failed units, 0..1
  double cumulative_share = 0;    ///< the running share down the Pareto, 0..1 (the last is 1)
  std::vector<FailedBand> bands;  ///< most frequent first
  std::string example;            ///< the latest cause's description; may be empty
  /// The cause in the line's words ("rack friction"), from the stored cause; empty for causes
  /// stored before epsqc named them, and for kNoProbableCause.
  std::string physics;
};
void to_json(nlohmann::json& j, const CauseGroup& group);

/// The failed units grouped by their top probable cause, most frequent first.
struct CausePareto {
  std::int64_t failed_units = 0;
  std::vector<CauseGroup> causes;
};
void to_json(nlohmann::json& j, const CausePareto& pareto);

/// A unit to act on: one whose unit verdict is not pass. Written by ShiftReportToJson, which
/// knows the zone of its local time.
struct OpenUnit {
  std::string serial;
  UnitVerdict verdict = UnitVerdict::kFail;  ///< fail, invalid or incomplete
  /// The test that decided a fail or an invalid (the first in plan order whose last result
  /// failed / is invalid); for incomplete the first required test without a result.
  std::string test;
  std::vector<std::string> missing;  ///< required tests without a result
  db::Time at{};                     ///< UTC time of the unit's last result in the shift
  std::string station, line;         ///< of that result
  /// The result that decided (the deciding test's last result); for incomplete the last result.
  std::int64_t measurement_id = 0;
  std::int64_t results = 0;     ///< the unit's results in the shift
  std::int64_t violations = 0;  ///< the deciding result's violations
  /// What a line lead reads: the deciding result's first violation, else its answer's message;
  /// for incomplete which test has no result.
  std::string message;
};

/// What the report knows of units beyond their results: the test plan of each profile version
/// (by its id; a version not listed: the tests the unit ran) and the units' stored probable
/// causes from all their tests' traces (by serial: the `probable_causes` array and the
/// measurement ids it was searched over; used where those are all before the shift's end).
struct UnitCause {
  nlohmann::json probable_causes = nlohmann::json::array();
  std::vector<std::int64_t> measurements;
};
struct UnitContext {
  std::map<std::int64_t, std::vector<std::string>> plans;
  std::map<std::string, UnitCause> causes;
};

/// The report of one shift (keys of its JSON in docs/shift-reports.md).
struct ShiftReport {
  ShiftWindow window;               ///< the date, the shift and its window [from, to) in UTC
  std::optional<std::string> line;  ///< nothing: all lines
  times::TimeZone time_zone = times::TimeZone::Utc();  ///< the calendar's
  std::int64_t duration_s = 0;                         ///< [s] to - from
  std::int64_t nominal_duration_s = 0;                 ///< [s] on a day without a clock change
  /// The `now` the report was made at, if given (a running shift is then marked incomplete).
  std::optional<db::Time> generated_at;
  /// now >= to: the shift is over; nothing without `now`.
  std::optional<bool> complete;

  Tally total;                              ///< the whole shift (of the line)
  std::optional<db::Time> first_result_at;  ///< nothing without results
  std::optional<db::Time> last_result_at;

  std::vector<HourRow> hourly;
  std::vector<LineRow> lines;                  ///< by line name
  std::vector<StationRow> stations;            ///< by station, then line
  std::vector<TestRow> tests;                  ///< by test name
  std::vector<std::string> test_plan;          ///< the plan(s) of the units, tests in order
  std::vector<FailureReason> failure_reasons;  ///< the top 10, most frequent first
  std::int64_t failure_reasons_omitted = 0;    ///< the reasons beyond the top 10
  CausePareto probable_causes;
  std::vector<OpenUnit> not_passed;  ///< in the order of their last result
  ShiftWindow previous, next;        ///< the neighbouring shifts in the calendar
  std::vector<std::string> notes;    ///< sentences for the reader: empty shift, DST, running
};

/// The rows of `window` (and of `line`, if given) in measurement order (time, then id): the
/// results the shift report counts and its exports list; rows outside are dropped.
std::vector<const db::ResultRow*> RowsInShift(const ShiftWindow& window,
                                              const std::optional<std::string>& line,
                                              const std::vector<db::ResultRow>& rows);

/// The report of one shift. `rows` are Store::ListUnitResults(from, to, line) of
/// ResolveShift(calendar, date, shift): the results of the units tested in the window, with
/// their earlier results; rows at or after the window's end are ignored. `now`, if given, marks
/// a shift that is still running (`complete: false`). Throws InputError as ResolveShift does.
ShiftReport BuildShiftReport(const ShiftCalendar& calendar, const std::string& date,
                             const std::string& shift, const std::optional<std::string>& line,
                             const std::vector<db::ResultRow>& rows, const UnitContext& units,
                             std::optional<db::Time> now);

/// The same without a UnitContext: each unit's plan is the tests it ran, no stored unit causes.
ShiftReport BuildShiftReport(const ShiftCalendar& calendar, const std::string& date,
                             const std::string& shift, const std::optional<std::string>& line,
                             const std::vector<db::ResultRow>& rows,
                             std::optional<db::Time> now = std::nullopt);

/// One unit of a shift as the report and the exports see it.
struct ShiftUnit {
  std::string serial;
  std::vector<const db::ResultRow*> all;       ///< its results before the shift's end, in order
  std::vector<const db::ResultRow*> in_shift;  ///< those in the window (and line)
  std::vector<std::string> plan;
  UnitJudgement judgement;  ///< UnitResultRef::index: the position in `all`
  /// A failed unit's top probable cause as the Pareto groups it ("rack_coulomb",
  /// kNoProbableCause), and whether it came from all its tests' traces; empty if not failed.
  std::string top_cause;
  bool cause_from_all_tests = false;
  /// The deciding result (the deciding test's last), or nothing (pass, incomplete).
  const db::ResultRow* Deciding() const;
};
/// The units tested in the window (and line), in the order of their first result there.
std::vector<ShiftUnit> UnitsInShift(const ShiftWindow& window,
                                    const std::optional<std::string>& line,
                                    const std::vector<db::ResultRow>& rows,
                                    const UnitContext& units);

/// The report as JSON, schema "epsqc.shift_report/2" (keys in docs/shift-reports.md).
nlohmann::json ShiftReportToJson(const ShiftReport& report);

/// The report as a Document: headline figures, charts of results and first-pass yield per hour,
/// the units that did not pass, failure reasons and the breakdowns. Every string from the data
/// is escaped by RenderHtml.
Document BuildShiftDocument(const ShiftReport& report);

/// How the report writes an instant in UTC, in the JSON and on the page alike: ISO 8601 with 'Z',
/// milliseconds only when not zero ("2026-12-14T06:00:00Z").
std::string ReportUtcText(db::Time t);

/// RenderHtml(BuildShiftDocument(report)): one self-contained page that opens offline and
/// prints on white paper.
std::string ShiftReportHtml(const ShiftReport& report);

}  // namespace epsqc::report
