// The shift report's page: a Document built from the report's JSON (shift_report.hpp), so the
// page and the API always agree.
#include <fmt/format.h>

#include <limits>
#include <string>
#include <vector>

#include "server/report/shift_report.hpp"

namespace epsqc::report {

using nlohmann::json;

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
  return fmt::format("{:.1f} %", 100.0 * j.get<double>());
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
  const std::string hours = fmt::format("{:.4g} h", duration_h);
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
      t.rows.push_back(
          {Text(Get(c, "cause")), Text(Get(c, "results")), Text(Get(c, "serials")),
           Percent(Get(c, "share")), Percent(Get(c, "cumulative_share")), bands,
           Get(c, "example").is_string() && !Get(c, "example").get<std::string>().empty()
               ? Text(Get(c, "example"))
               : "-"});
    }
    pareto.blocks.push_back(std::move(t));
    pareto.blocks.push_back(Paragraph{
        "Each failed result counts once, under the top probable cause its check found (the "
        "library effect or parameter drift that explains most of its deviation from the "
        "benchmark); \"" +
        std::string(kNoProbableCause) +
        "\": nothing in the library explains a "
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
