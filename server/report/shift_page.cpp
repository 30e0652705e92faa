// The shift report's page: a Document built from the ShiftReport (shift_report.hpp), the same
// report the JSON is written from, so the page and the API always agree.
#include <fmt/format.h>

#include <limits>
#include <optional>
#include <string>
#include <vector>

#include "server/report/shift_report.hpp"
#include "server/time/iso_time.hpp"

namespace epsqc::report {

namespace {

std::string Text(std::int64_t n) { return std::to_string(n); }

// "37.5 %" from 0.375.
std::string Percent(double ratio) { return fmt::format("{:.1f} %", 100.0 * ratio); }
// "-" for nothing.
std::string Percent(const std::optional<double>& ratio) { return ratio ? Percent(*ratio) : "-"; }

// "07:12" for 2026-12-14T07:12:30+01:00 on the local clock, with month and day ("12-15 01:10")
// when the local date is not `date`, and with the UTC offset ("02:24 +01:00") where the clocks
// change in the shift, so that the hour that happens twice reads unambiguously.
std::string LocalClock(const times::TimeZone& zone, db::Time t, const std::string& date,
                       bool with_offset) {
  const std::string s = times::FormatIsoLocal(zone, t);
  if (s.size() < 20) return s;
  std::string out =
      s.compare(0, 10, date) == 0 ? s.substr(11, 5) : s.substr(5, 5) + " " + s.substr(11, 5);
  const std::size_t offset = s.find_first_of("+-Z", 19);
  if (with_offset && offset != std::string::npos) out += " " + s.substr(offset);
  return out;
}

std::vector<std::string> TallyCells(const Tally& t) {
  return {Text(t.tested),
          Text(t.passed),
          Text(t.failed),
          Text(t.invalid),
          Text(t.incomplete),
          Percent(t.FirstPassYield()),
          Text(t.results),
          Text(t.retested) + " (" + Text(t.retest_results) + ")"};
}

const std::vector<std::string> kTallyHeader = {
    "units", "passed", "failed", "invalid", "incomplete", "first-pass yield", "results",
    "retested (retests)"};

// A breakdown: the key columns, then the tally's. `key_of` gives a row's key cells.
template <typename Row, typename KeyOf>
Table BreakdownTable(const std::vector<Row>& entries, std::vector<std::string> key_header,
                     KeyOf key_of) {
  Table t{"", key_header, {}, std::string(key_header.size(), 'l')};
  t.header.insert(t.header.end(), kTallyHeader.begin(), kTallyHeader.end());
  for (const Row& e : entries) {
    std::vector<std::string> row = key_of(e);
    const std::vector<std::string> cells = TallyCells(e.tally);
    row.insert(row.end(), cells.begin(), cells.end());
    t.rows.push_back(std::move(row));
  }
  return t;
}

}  // namespace

Document BuildShiftDocument(const ShiftReport& report) {
  const ShiftWindow& w = report.window;
  const times::TimeZone& zone = report.time_zone;
  const Tally& total = report.total;
  const std::string& date = w.date;
  Document doc;
  doc.title = "Shift " + w.shift.name + " on " + date + ", " +
              (report.line ? "line " + *report.line : "all lines");
  const double duration_h = static_cast<double>(report.duration_s) / 3600.0;
  const std::string hours = fmt::format("{:.4g} h", duration_h);
  doc.subtitle = ClockText(w.shift.start_minute) + "-" + ClockText(w.shift.end_minute) +
                 " local time (" + zone.name() + "), " + hours + ": " +
                 times::FormatIsoLocal(zone, w.from) + " to " + times::FormatIsoLocal(zone, w.to) +
                 " (UTC " + ReportUtcText(w.from) + " to " + ReportUtcText(w.to) + ")";

  // Headline.
  Section summary{"Summary", {}};
  summary.blocks.push_back(Figures{{
      {"first-pass yield", Percent(total.FirstPassYield()), "first_pass_yield"},
      {"units tested", Text(total.tested), "tested"},
      {"passed", Text(total.passed), "passed"},
      {"failed", Text(total.failed), "failed"},
      {"invalid", Text(total.invalid), "invalid"},
      {"incomplete", Text(total.incomplete), "incomplete"},
      {"units retested", Text(total.retested), "retested"},
      {"results", Text(total.results), "results"},
  }});
  std::string plan;
  for (const std::string& t : report.test_plan) plan += (plan.empty() ? "" : ", then ") + t;
  summary.blocks.push_back(
      Paragraph{"Final yield (passed / tested) " + Percent(total.FinalYield()) + "; " +
                Text(total.passed_after_retest) + " unit(s) passed only after a retest; " +
                Text(total.retest_results) + " result(s) were retests." +
                (plan.empty() ? "" : " Test plan: " + plan + ".")});
  for (const std::string& n : report.notes) summary.blocks.push_back(Paragraph{"Note: " + n});
  doc.sections.push_back(std::move(summary));

  // Hour by hour.
  Section hourly{"Hour by hour", {}};
  if (!report.hourly.empty()) {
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
    for (const HourRow& h : report.hourly) {
      const std::string& label = h.label;
      results.x.push_back(k);
      results.x_labels.push_back(label);
      fpy.x.push_back(k);
      fpy.x_labels.push_back(label);
      k += 1;
      pass.y.push_back(static_cast<double>(h.results.pass));
      fail.y.push_back(static_cast<double>(h.results.fail));
      invalid.y.push_back(static_cast<double>(h.results.invalid));
      const std::optional<double> first_pass_yield = h.FirstPassYield();
      yield.y.push_back(first_pass_yield ? 100.0 * *first_pass_yield
                                         : std::numeric_limits<double>::quiet_NaN());  // a gap
      table.rows.push_back({label, Text(h.results.Total()), Text(h.results.pass),
                            Text(h.results.fail), Text(h.results.invalid), Text(h.units_started),
                            Percent(first_pass_yield)});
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
  Section open{"Units that did not pass (failed, invalid or incomplete)", {}};
  const bool clocks_change = report.duration_s != report.nominal_duration_s;
  if (!report.not_passed.empty()) {
    Table t{"",
            {"serial", "unit verdict", "last result (local)", "station", "test", "results",
             "first violation"},
            {},
            "lllllrw"};
    for (const OpenUnit& u : report.not_passed) {
      t.rows.push_back({u.serial, std::string(UnitVerdictName(u.verdict)),
                        LocalClock(zone, u.at, date, clocks_change), u.station, u.test,
                        Text(u.results), u.message});
    }
    open.blocks.push_back(std::move(t));
  } else {
    open.blocks.push_back(Paragraph{total.tested > 0 ? "Every unit tested in this shift passed."
                                                     : "No unit was tested in this shift."});
  }
  doc.sections.push_back(std::move(open));

  // Failure reasons.
  Section reasons{"Most frequent failure reasons (failed units)", {}};
  if (!report.failure_reasons.empty()) {
    Table t{"", {"kind", "what", "units", "tests", "stations", "latest message"}, {}, "llrwww"};
    for (const FailureReason& r : report.failure_reasons) {
      std::string stations, tests;
      for (const std::string& s : r.stations) stations += (stations.empty() ? "" : ", ") + s;
      for (const std::string& s : r.tests) tests += (tests.empty() ? "" : ", ") + s;
      t.rows.push_back({r.kind, r.name, Text(r.units), tests, stations, r.example});
    }
    reasons.blocks.push_back(std::move(t));
    if (report.failure_reasons_omitted > 0) {
      reasons.blocks.push_back(
          Paragraph{Text(report.failure_reasons_omitted) + " less frequent reason(s) not shown."});
    }
  } else {
    reasons.blocks.push_back(Paragraph{"No failed units."});
  }
  doc.sections.push_back(std::move(reasons));

  // The same failed results by their top probable cause: a Pareto.
  Section pareto{"Failed units by probable cause (Pareto)", {}};
  if (!report.probable_causes.causes.empty()) {
    Table t{"",
            {"probable cause", "units", "from all tests", "share", "cumulative",
             "bands that failed", "latest cause found"},
            {},
            "lrrrrww"};
    for (const CauseGroup& c : report.probable_causes.causes) {
      std::string bands;
      for (const FailedBand& b : c.bands) {
        std::string what = b.kind;
        if (!b.name.empty()) what += " " + b.name;
        bands += (bands.empty() ? "" : ", ") + what + " (" + Text(b.units) + ")";
      }
      t.rows.push_back({c.physics.empty() ? c.cause : c.physics + " (" + c.cause + ")",
                        Text(c.units), Text(c.from_all_tests), Percent(c.share),
                        Percent(c.cumulative_share), bands, c.example.empty() ? "-" : c.example});
    }
    pareto.blocks.push_back(std::move(t));
    pareto.blocks.push_back(Paragraph{
        "Each failed unit counts once, under its top probable cause: the library effect or "
        "parameter drift that explains most of its deviation from the benchmark, searched over "
        "all its tests' traces together once its plan is complete (\"from all tests\"), else "
        "over its failed test's trace; \"" +
        std::string(kNoProbableCause) +
        "\": nothing in the library explains a material share, or the result predates the "
        "search."});
  } else {
    pareto.blocks.push_back(Paragraph{"No failed units."});
  }
  doc.sections.push_back(std::move(pareto));

  Section by_station{"By station", {}};
  by_station.blocks.push_back(
      BreakdownTable(report.stations, {"station", "line"}, [](const StationRow& e) {
        return std::vector<std::string>{e.station, e.line};
      }));
  doc.sections.push_back(std::move(by_station));
  Section by_test{"By test", {}};
  by_test.blocks.push_back(BreakdownTable(
      report.tests, {"test"}, [](const TestRow& e) { return std::vector<std::string>{e.test}; }));
  doc.sections.push_back(std::move(by_test));
  Section by_line{"By line", {}};
  by_line.blocks.push_back(BreakdownTable(
      report.lines, {"line"}, [](const LineRow& e) { return std::vector<std::string>{e.line}; }));
  doc.sections.push_back(std::move(by_line));

  Section definitions{"Definitions", {}};
  definitions.blocks.push_back(Paragraph{
      "Counted over units. Tested: distinct serials with a result in the shift window. Each "
      "unit's verdict is taken at the shift's end from the last result of each test of its "
      "test plan (earlier shifts included): passed when every required test's last result "
      "passed, failed when any failed, invalid when none failed and any is invalid (the "
      "station did not apply the excitation), incomplete when a required test has no result "
      "yet. First-pass yield: units whose every required test passed at its first attempt, "
      "divided by tested (0 when nothing was tested). Retested: units with a retest in the "
      "shift (another result of a test they had run); in brackets the retests. A unit counts "
      "at the station and line of its last result in the shift; a test's row counts the "
      "units that ran that test, by that test's last result."});
  doc.sections.push_back(std::move(definitions));
  return doc;
}

std::string ShiftReportHtml(const ShiftReport& report) {
  return RenderHtml(BuildShiftDocument(report));
}

}  // namespace epsqc::report
