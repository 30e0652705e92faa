/// Tests of the shift report (server/report/shift_report.hpp): the report's counts on a real
/// SQLite store (a file in a temporary directory) filled through
/// Store::RecordMeasurement, the page in headless chromium, and the JSON and the page of a
/// seeded set of rows against golden files (tests/data/shift_report_golden.*).

#include "server/report/shift_report.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <random>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include "core/common/error.hpp"
#include "db/store.hpp"
#include "tests/server/report/shift_test_util.hpp"
#include "tests/support/process_util.hpp"

namespace epsqc::report {
namespace {

using nlohmann::json;
namespace chr = std::chrono;
using namespace epsqc::report::shift_testing;

// ---------------------------------------------------------------------------------------------
// The report on a real store

class ShiftReportStore : public ::testing::Test {
 protected:
  void SetUp() override {
    store_ = std::make_unique<db::Store>((dir_ / "epsqc.db").string());
    store_->CreateProfile("sp-eps-paper", "alice", At(2026, 1, 1));
    db::NewProfileVersion v;
    v.author = "alice";
    v.created_at = At(2026, 1, 1);
    version_ = store_->AddProfileVersion("sp-eps-paper", v).id;
  }

  // Stores one measurement and its result as the daemon does.
  void Record(const std::string& serial, db::Time at, const std::string& station,
              db::Verdict verdict, json violations = json::array(),
              const std::string& test = "pulse", const std::string& message = "",
              const json& causes = nullptr) {
    db::Measurement m;
    m.serial = serial;
    m.station = station;
    m.line = station.substr(0, station.find('-'));
    m.test = test;
    m.profile_version_id = version_;
    m.measured_at = at;
    m.received_at = at + chr::seconds(2);
    m.trace.metadata = {{"test", test}, {"serial", serial}, {"station", station}};
    m.trace.set_channel("t", {0.0, 0.001, 0.002});
    m.trace.set_channel("T_in", {0.0, 0.1, 0.2});
    db::Result r;
    r.verdict = verdict;
    r.violations = std::move(violations);
    r.decided_at = at + chr::seconds(3);
    const std::string verdict_name(db::VerdictName(verdict));
    store_->RecordMeasurement(m, r, [&](std::int64_t id) {
      json answer = {{"id", id}, {"verdict", verdict_name}};
      if (!message.empty()) answer["message"] = message;
      if (!causes.is_null()) answer["probable_causes"] = causes;  // as CheckResultToJson
      return answer;
    });
  }

  static json Violation(const std::string& kind, const std::string& name,
                        const std::string& message) {
    return json::array({{{"kind", kind},
                         {"name", name},
                         {"value", 1.0},
                         {"limit", 0.5},
                         {"t_from", 0.0},
                         {"t_to", 1.0},
                         {"message", message}}});
  }

  // The shift A of 2026-12-14 (06:00-14:00 UTC) as the interface's examples use it, and its
  // neighbours. Hand-counted below.
  void FillShiftA() {
    using db::Verdict;
    Record("EPS-0", At(2026, 12, 14, 5, 59, 59, 999), "L1-EOL-01", Verdict::kPass);  // shift C
    Record("EPS-1", At(2026, 12, 14, 6, 10), "L1-EOL-01", Verdict::kPass);
    Record("EPS-2", At(2026, 12, 14, 6, 20), "L1-EOL-01", Verdict::kFail,
           Violation("envelope", "T_tb", "T_tb leaves its envelope at 12 samples"));
    Record("EPS-2", At(2026, 12, 14, 7, 5), "L1-EOL-02", Verdict::kPass);  // retest: passed
    Record("EPS-3", At(2026, 12, 14, 8, 0), "L1-EOL-01", Verdict::kFail,
           Violation("metric", "rms.T_tb", "rms deviation of T_tb is 0.02 N*m, limit 0.012"));
    Record("EPS-3", At(2026, 12, 14, 8, 30), "L1-EOL-02", Verdict::kFail,
           Violation("metric", "rms.T_tb", "rms deviation of T_tb is 0.03 N*m, limit 0.012"));
    Record("EPS-4", At(2026, 12, 14, 9, 0), "L1-EOL-01", Verdict::kInvalid, json::array(), "pulse",
           "T_in does not follow the excitation");
    Record("EPS-5", At(2026, 12, 14, 9, 30), "L1-EOL-01", Verdict::kPass);
    Record("EPS-5", At(2026, 12, 14, 10, 0), "L1-EOL-02", Verdict::kFail,
           Violation("parameter", "lugre_worm.F_C", "lugre_worm.F_C = 2.0 N (2x nominal)"),
           "chirp");
    Record("EPS-6", At(2026, 12, 14, 11, 0), "L2-EOL-01", Verdict::kPass);
    Record("EPS-9", At(2026, 12, 14, 12, 10), "L1-EOL-01", Verdict::kFail,
           Violation("metric", "max.theta_sw", "max deviation of theta_sw is 0.01 rad"));
    Record("EPS-9", At(2026, 12, 14, 12, 40), "L1-EOL-02", Verdict::kPass);  // retest: passed
    Record("EPS-7", At(2026, 12, 14, 13, 59, 59, 999), "L2-EOL-01", Verdict::kFail,
           Violation("envelope", "T_tb", "T_tb leaves its envelope at 3 samples"));
    Record("EPS-8", At(2026, 12, 14, 14, 0), "L1-EOL-01", Verdict::kPass);   // shift B
    Record("EPS-3", At(2026, 12, 14, 14, 30), "L1-EOL-01", Verdict::kPass);  // B: not A's
  }

  ShiftReport Typed(const ShiftCalendar& c, const std::string& date, const std::string& shift,
                    const std::optional<std::string>& line = std::nullopt,
                    std::optional<db::Time> now = std::nullopt) {
    // As the daemon builds it: the units' results and the plans of their versions.
    const ShiftWindow w = ResolveShift(c, date, shift);
    const auto rows = store_->ListUnitResults(w.from, w.to, line);
    UnitContext context;
    for (const db::ResultRow& row : rows) {
      context.plans[row.profile_version_id] = store_->TestPlanOfVersion(row.profile_version_id);
    }
    return BuildShiftReport(c, date, shift, line, rows, context, now);
  }

  // A version whose document has a pulse and a chirp and the plan pulse, then chirp.
  std::int64_t PlanVersion() {
    db::NewProfileVersion v;
    v.author = "alice";
    v.created_at = At(2026, 1, 2);
    v.tests = {{"pulse", json::object()}, {"chirp", json::object()}};
    v.extra = {{"test_plan", {"pulse", "chirp"}}};
    return store_->AddProfileVersion("sp-eps-paper", v).id;
  }

  json Report(const ShiftCalendar& c, const std::string& date, const std::string& shift,
              const std::optional<std::string>& line = std::nullopt,
              std::optional<db::Time> now = std::nullopt) {
    return ShiftReportToJson(Typed(c, date, shift, line, now));
  }

  testing::TempDir dir_;
  std::unique_ptr<db::Store> store_;
  std::int64_t version_ = 0;
};

TEST_F(ShiftReportStore, CountsUnitsByTheirUnitVerdict) {
  // The fixture's version has no plan of its own: each unit's plan is the tests it ran.
  FillShiftA();
  const json r = Report(ShiftCalendar(), "2026-12-14", "A");
  EXPECT_EQ(r["schema"], "epsqc.shift_report/2");
  EXPECT_EQ(r["date"], "2026-12-14");
  EXPECT_EQ(r["shift"], "A");
  EXPECT_TRUE(r["line"].is_null());
  EXPECT_EQ(r["from"], "2026-12-14T06:00:00Z");
  EXPECT_EQ(r["to"], "2026-12-14T14:00:00Z");
  EXPECT_EQ(r["from_local"], "2026-12-14T06:00:00+00:00");
  EXPECT_EQ(r["duration_s"], 8 * 3600);
  // EPS-1..7 and 9. Passed: 1, 2 and 9 (after failing their pulse), 6. Failed: 3, 5 (its pulse
  // passed, its chirp failed), 7. Invalid: 4. First pass: 1, 6 (5's chirp failed first).
  EXPECT_EQ(r["tested"], 8);
  EXPECT_EQ(r["passed"], 4);
  EXPECT_EQ(r["failed"], 3);
  EXPECT_EQ(r["invalid"], 1);
  EXPECT_EQ(r["incomplete"], 0);
  EXPECT_EQ(r["first_pass"], 2);
  EXPECT_DOUBLE_EQ(r["first_pass_yield"].get<double>(), 2.0 / 8.0);
  EXPECT_DOUBLE_EQ(r["final_yield"].get<double>(), 4.0 / 8.0);
  EXPECT_EQ(r["passed_after_retest"], 2);
  EXPECT_EQ(r["results"], 12);
  EXPECT_EQ(r["results_by_verdict"], json({{"pass", 5}, {"fail", 6}, {"invalid", 1}}));
  // EPS-2, 3 and 9 ran their pulse twice; EPS-5's chirp after its pulse is no retest.
  EXPECT_EQ(r["retests"], json({{"serials", 3}, {"extra_results", 3}}));
  EXPECT_EQ(r["first_result_at"], "2026-12-14T06:10:00Z");
  EXPECT_EQ(r["last_result_at"], "2026-12-14T13:59:59.999Z");
  EXPECT_EQ(r["notes"], json::array());
  EXPECT_EQ(r["previous"], json({{"date", "2026-12-13"}, {"shift", "C"}}));
  EXPECT_EQ(r["next"], json({{"date", "2026-12-14"}, {"shift", "B"}}));

  // The units to act on, in the order of their last result, with the deciding result's first
  // violation.
  const json& open = r["not_passed"];
  ASSERT_EQ(open.size(), 4u);
  EXPECT_EQ(open[0]["serial"], "EPS-3");
  EXPECT_EQ(open[0]["verdict"], "fail");
  EXPECT_EQ(open[0]["at"], "2026-12-14T08:30:00Z");
  EXPECT_EQ(open[0]["station"], "L1-EOL-02");
  EXPECT_EQ(open[0]["results"], 2);
  EXPECT_EQ(open[0]["message"], "rms deviation of T_tb is 0.03 N*m, limit 0.012");
  EXPECT_EQ(open[1]["serial"], "EPS-4");
  EXPECT_EQ(open[1]["verdict"], "invalid");
  EXPECT_EQ(open[1]["message"], "T_in does not follow the excitation");
  EXPECT_EQ(open[2]["serial"], "EPS-5");
  EXPECT_EQ(open[2]["test"], "chirp");
  EXPECT_EQ(open[3]["serial"], "EPS-7");
  EXPECT_EQ(open[3]["line"], "L2");

  // Failure reasons of the failed units, one count per unit: EPS-2's and 9's failed pulses
  // were retested and passed, so their bands are no reason of a failed unit.
  const json& reasons = r["failure_reasons"];
  ASSERT_EQ(reasons.size(), 3u);
  EXPECT_EQ(reasons[0]["kind"], "envelope");
  EXPECT_EQ(reasons[0]["name"], "T_tb");
  EXPECT_EQ(reasons[0]["units"], 1);
  EXPECT_EQ(reasons[0]["tests"], json({"pulse"}));
  EXPECT_EQ(reasons[0]["stations"], json({"L2-EOL-01"}));
  EXPECT_EQ(reasons[0]["example"], "T_tb leaves its envelope at 3 samples");
  EXPECT_EQ(reasons[1]["name"], "rms.T_tb");
  EXPECT_EQ(reasons[1]["units"], 1);
  EXPECT_EQ(reasons[2]["name"], "lugre_worm.F_C");
  EXPECT_EQ(reasons[2]["kind"], "parameter");
  EXPECT_EQ(reasons[2]["tests"], json({"chirp"}));
  EXPECT_EQ(r["failure_reasons_omitted"], 0);

  // Breakdowns: each unit once, at the line and station of its last result in the shift.
  ASSERT_EQ(r["lines"].size(), 2u);
  EXPECT_EQ(r["lines"][0]["line"], "L1");
  EXPECT_EQ(r["lines"][0]["tested"], 6);
  EXPECT_EQ(r["lines"][0]["passed"], 3);
  EXPECT_EQ(r["lines"][0]["failed"], 2);
  EXPECT_EQ(r["lines"][0]["invalid"], 1);
  EXPECT_DOUBLE_EQ(r["lines"][0]["first_pass_yield"].get<double>(), 1.0 / 6.0);
  EXPECT_EQ(r["lines"][1]["tested"], 2);
  EXPECT_DOUBLE_EQ(r["lines"][1]["first_pass_yield"].get<double>(), 0.5);
  ASSERT_EQ(r["stations"].size(), 3u);
  std::int64_t tested_at_stations = 0;
  for (const json& s : r["stations"]) tested_at_stations += s["tested"].get<std::int64_t>();
  EXPECT_EQ(tested_at_stations, r["tested"]);  // the rows add up
  const json& s1 = r["stations"][0];
  EXPECT_EQ(s1["station"], "L1-EOL-01");
  EXPECT_EQ(s1["tested"], 2);  // EPS-1, 4: the others' last results were at L1-EOL-02
  EXPECT_EQ(s1["passed"], 1);
  EXPECT_EQ(s1["invalid"], 1);
  const json& s2 = r["stations"][1];
  EXPECT_EQ(s2["station"], "L1-EOL-02");
  EXPECT_EQ(s2["line"], "L1");
  EXPECT_EQ(s2["tested"], 4);  // EPS-2, 3, 5, 9
  EXPECT_EQ(s2["passed"], 2);
  EXPECT_EQ(s2["failed"], 2);
  EXPECT_DOUBLE_EQ(s2["first_pass_yield"].get<double>(), 0.0);
  // The tests' rows, in plan order: per test the units that ran it, by that test's last result.
  ASSERT_EQ(r["tests"].size(), 2u);
  EXPECT_EQ(r["test_plan"], json({"pulse", "chirp"}));
  EXPECT_EQ(r["tests"][0]["test"], "pulse");
  EXPECT_EQ(r["tests"][0]["tested"], 8);
  EXPECT_EQ(r["tests"][0]["passed"], 5);  // EPS-5's pulse passed
  EXPECT_EQ(r["tests"][0]["failed"], 2);
  EXPECT_EQ(r["tests"][1]["test"], "chirp");
  EXPECT_EQ(r["tests"][1]["tested"], 1);
  EXPECT_EQ(r["tests"][1]["failed"], 1);

  // Hour by hour: 8 hours; FPY of the units first tested in each hour, null without any.
  const json& hourly = r["hourly"];
  ASSERT_EQ(hourly.size(), 8u);
  EXPECT_EQ(hourly[0]["from_local"], "2026-12-14T06:00:00+00:00");
  EXPECT_EQ(hourly[0]["results_by_verdict"], json({{"pass", 1}, {"fail", 1}, {"invalid", 0}}));
  EXPECT_EQ(hourly[0]["units_started"], 2);
  EXPECT_DOUBLE_EQ(hourly[0]["first_pass_yield"].get<double>(), 0.5);
  EXPECT_EQ(hourly[1]["units_started"], 0);  // EPS-2's retest
  EXPECT_TRUE(hourly[1]["first_pass_yield"].is_null());
  EXPECT_EQ(hourly[2]["results_by_verdict"]["fail"], 2);
  EXPECT_DOUBLE_EQ(hourly[2]["first_pass_yield"].get<double>(), 0.0);
  EXPECT_EQ(hourly[3]["results_by_verdict"]["invalid"], 1);
  EXPECT_EQ(hourly[3]["units_started"], 2);  // EPS-4 and 5
  EXPECT_EQ(hourly[5]["first_pass_yield"], 1.0);
  EXPECT_EQ(hourly[6]["results"], 2);  // EPS-9 failed and passed
  EXPECT_EQ(hourly[6]["units_started"], 1);
  EXPECT_DOUBLE_EQ(hourly[6]["first_pass_yield"].get<double>(), 0.0);
  EXPECT_EQ(hourly[7]["results_by_verdict"]["fail"], 1);  // 13:59:59.999
  std::int64_t total = 0;
  for (const json& h : hourly) total += h["results"].get<std::int64_t>();
  EXPECT_EQ(total, 12);
}

TEST_F(ShiftReportStore, OneLineOnly) {
  FillShiftA();
  const json r = Report(ShiftCalendar(), "2026-12-14", "A", "L2");
  EXPECT_EQ(r["line"], "L2");
  EXPECT_EQ(r["tested"], 2);
  EXPECT_EQ(r["passed"], 1);
  EXPECT_EQ(r["failed"], 1);
  EXPECT_EQ(r["invalid"], 0);
  EXPECT_DOUBLE_EQ(r["first_pass_yield"].get<double>(), 0.5);
  ASSERT_EQ(r["not_passed"].size(), 1u);
  EXPECT_EQ(r["not_passed"][0]["serial"], "EPS-7");
  ASSERT_EQ(r["lines"].size(), 1u);
  // Rows of other lines or outside the window handed in by mistake are ignored.
  const ShiftWindow w = ResolveShift(ShiftCalendar(), "2026-12-14", "A");
  const json all_rows = ShiftReportToJson(
      BuildShiftReport(ShiftCalendar(), "2026-12-14", "A", "L2",
                       store_->ListResults(w.from - chr::hours(24), w.to + chr::hours(24))));
  EXPECT_EQ(all_rows, r);
}

TEST_F(ShiftReportStore, TheNextShiftDoesNotChangeThisOne) {
  FillShiftA();
  const json b = Report(ShiftCalendar(), "2026-12-14", "B");
  EXPECT_EQ(b["tested"], 2);  // EPS-8 and EPS-3's pass at 14:30
  EXPECT_EQ(b["passed"], 2);
  // EPS-3 passed in B, but its pulse had failed in A: a unit is first pass only when every
  // required test passed at its first attempt, in whatever shift that was.
  EXPECT_DOUBLE_EQ(b["first_pass_yield"].get<double>(), 0.5);
  EXPECT_EQ(b["passed_after_retest"], 1);
  const json c = Report(ShiftCalendar(), "2026-12-13", "C");
  EXPECT_EQ(c["tested"], 1);  // EPS-0 at 05:59:59.999
  EXPECT_EQ(c["to"], "2026-12-14T06:00:00Z");
}

TEST_F(ShiftReportStore, AnEmptyShiftIsZeroAndSaysSo) {
  FillShiftA();
  const json r = Report(ShiftCalendar(), "2026-12-20", "C");
  EXPECT_EQ(r["tested"], 0);
  EXPECT_EQ(r["passed"], 0);
  EXPECT_EQ(r["results"], 0);
  ASSERT_TRUE(r["first_pass_yield"].is_number());
  EXPECT_EQ(r["first_pass_yield"].get<double>(), 0.0);
  EXPECT_EQ(r["final_yield"].get<double>(), 0.0);
  ASSERT_EQ(r["notes"].size(), 1u);
  EXPECT_NE(r["notes"][0].get<std::string>().find("No unit was tested"), std::string::npos);
  EXPECT_TRUE(r["not_passed"].empty());
  EXPECT_TRUE(r["first_result_at"].is_null());
  EXPECT_EQ(r["hourly"].size(), 8u);
  EXPECT_EQ(r.dump().find("NaN"), std::string::npos);
  EXPECT_EQ(json::parse(r.dump()), r);  // valid JSON throughout
}

TEST_F(ShiftReportStore, ARunningShiftIsMarkedIncomplete) {
  FillShiftA();
  const json running =
      Report(ShiftCalendar(), "2026-12-14", "A", std::nullopt, At(2026, 12, 14, 9, 15));
  EXPECT_EQ(running["complete"], false);
  EXPECT_EQ(running["generated_at"], "2026-12-14T09:15:00Z");
  ASSERT_EQ(running["notes"].size(), 1u);
  EXPECT_NE(running["notes"][0].get<std::string>().find("still running"), std::string::npos);
  EXPECT_EQ(
      Report(ShiftCalendar(), "2026-12-14", "A", std::nullopt, At(2026, 12, 14, 14))["complete"],
      true);
  EXPECT_TRUE(Report(ShiftCalendar(), "2026-12-14", "A")["complete"].is_null());
}

TEST_F(ShiftReportStore, BerlinsSpringNightHasSevenHours) {
  const ShiftCalendar c = ParseShiftCalendar(BerlinConfig(), "plant.json");
  Record("EPS-1", At(2026, 3, 29, 0, 59, 59), "L1-EOL-01", db::Verdict::kPass);  // 01:59:59 CET
  Record("EPS-2", At(2026, 3, 29, 1, 0, 0), "L1-EOL-01", db::Verdict::kPass);    // 03:00 CEST
  Record("EPS-3", At(2026, 3, 29, 4, 0, 0), "L1-EOL-01", db::Verdict::kPass);    // A's
  const json r = Report(c, "2026-03-28", "C");
  EXPECT_EQ(r["time_zone"], "Europe/Berlin");
  EXPECT_EQ(r["from_local"], "2026-03-28T22:00:00+01:00");
  EXPECT_EQ(r["to_local"], "2026-03-29T06:00:00+02:00");
  EXPECT_EQ(r["duration_s"], 7 * 3600);
  EXPECT_EQ(r["nominal_duration_s"], 8 * 3600);
  EXPECT_EQ(r["tested"], 2);
  ASSERT_EQ(r["notes"].size(), 1u);
  EXPECT_NE(r["notes"][0].get<std::string>().find("lasted 7 h instead of 8 h"), std::string::npos);
  std::vector<std::string> hours;
  for (const json& h : r["hourly"])
    hours.push_back(h["from_local"].get<std::string>().substr(11, 5));
  EXPECT_EQ(hours, std::vector<std::string>(
                       {"22:00", "23:00", "00:00", "01:00", "03:00", "04:00", "05:00"}));
  EXPECT_EQ(r["hourly"][3]["results"], 1);
  EXPECT_EQ(r["hourly"][4]["results"], 1);
  const json autumn = Report(c, "2026-10-24", "C");
  EXPECT_EQ(autumn["duration_s"], 9 * 3600);
  std::vector<std::string> labels;
  for (const json& h : autumn["hourly"]) labels.push_back(h["label"].get<std::string>());
  EXPECT_EQ(labels, std::vector<std::string>({"22:00", "23:00", "00:00", "01:00", "02:00 CEST",
                                              "02:00 CET", "03:00", "04:00", "05:00"}));
}

TEST_F(ShiftReportStore, ViolationsOfAnyShapeDoNotBreakTheReport) {
  Record("EPS-1", At(2026, 12, 14, 7), "L1-EOL-01", db::Verdict::kFail,
         json::array({"just a string", 42, json::object(), {{"message", 7}}}));
  Record("EPS-2", At(2026, 12, 14, 8), "L1-EOL-01", db::Verdict::kFail, json::array(), "pulse",
         "1 band(s) violated");
  const json r = Report(ShiftCalendar(), "2026-12-14", "A");
  EXPECT_EQ(r["failed"], 2);
  ASSERT_EQ(r["failure_reasons"].size(), 1u);
  EXPECT_EQ(r["failure_reasons"][0]["kind"], "unspecified");
  EXPECT_EQ(r["failure_reasons"][0]["units"], 2);
  EXPECT_EQ(r["not_passed"][1]["message"], "1 band(s) violated");
  EXPECT_FALSE(ShiftReportHtml(Typed(ShiftCalendar(), "2026-12-14", "A")).empty());
}

// A probable cause as the check stores it (core/ident/screening.hpp ProbableCausesToJson).
json Cause(const std::string& kind, const std::string& label, const json& params,
           const std::string& channel = "") {
  json c = {{"kind", kind},
            {kind == "parameter" ? "parameter" : "effect", label},
            {"params", params},
            {"units", json::object()},
            {"explained", 0.97},
            {"residual_ratio", 1.05},
            {"description", label + " explains 97 % of the deviation"}};
  if (!channel.empty()) c["channel"] = channel;
  return json::array({c});
}

// The failed results of the shift by their top probable cause, most frequent first, with share
// and cumulative share over the failed results, and the bands each cause's results failed.
TEST_F(ShiftReportStore, FailuresAreGroupedByProbableCauseInAPareto) {
  const json rack = Cause("effect", "rack_coulomb", {{"F", 52.0}});
  json both = Violation("envelope", "theta_sw", "theta_sw leaves its envelope");
  both.push_back(Violation("parameter", "lugre_worm.F_C", "F_C high (fitted alone)")[0]);
  Record("EPS-10", At(2026, 12, 14, 7, 0), "L1-EOL-01", db::Verdict::kFail, both, "pulse", "",
         rack);
  Record("EPS-11", At(2026, 12, 14, 7, 10), "L1-EOL-01", db::Verdict::kFail,
         Violation("envelope", "theta_sw", "x"), "pulse", "", rack);
  Record("EPS-12", At(2026, 12, 14, 7, 20), "L1-EOL-02", db::Verdict::kFail,
         Violation("envelope", "theta_sw", "x"), "pulse", "", rack);
  Record("EPS-13", At(2026, 12, 14, 7, 30), "L1-EOL-01", db::Verdict::kFail,
         Violation("metric", "rms.T_tb", "x"), "pulse", "",
         Cause("effect", "motor_cogging", {{"A", 0.005}, {"N", 6}, {"phi", 0.5}}));
  // A result stored before causes were searched, and one whose search found nothing.
  Record("EPS-14", At(2026, 12, 14, 7, 40), "L1-EOL-01", db::Verdict::kFail,
         Violation("metric", "rms.T_tb", "x"));
  Record("EPS-15", At(2026, 12, 14, 7, 50), "L1-EOL-01", db::Verdict::kFail,
         Violation("metric", "rms.T_tb", "x"), "pulse", "", json::array());
  Record("EPS-16", At(2026, 12, 14, 8, 0), "L1-EOL-01", db::Verdict::kFail,
         Violation("metric", "lag.T_tb", "x"), "pulse", "",
         Cause("effect", "sensor_delay", {{"tau", 0.004}}, "T_tb"));
  Record("EPS-17", At(2026, 12, 14, 8, 10), "L1-EOL-01", db::Verdict::kPass, json::array(), "pulse",
         "", json::array());
  const json r = Report(ShiftCalendar(), "2026-12-14", "A");
  const json& p = r["probable_causes"];
  EXPECT_EQ(p["failed_units"], 7);
  ASSERT_EQ(p["causes"].size(), 4u) << p.dump(1);
  const json& c = p["causes"];
  EXPECT_EQ(c[0]["cause"], "rack_coulomb");
  EXPECT_EQ(c[0]["kind"], "effect");
  EXPECT_EQ(c[0]["units"], 3);
  EXPECT_EQ(c[0]["from_all_tests"], 0);  // no unit cause stored: each failed test's own
  EXPECT_DOUBLE_EQ(c[0]["share"].get<double>(), 3.0 / 7.0);
  EXPECT_DOUBLE_EQ(c[0]["cumulative_share"].get<double>(), 3.0 / 7.0);
  ASSERT_EQ(c[0]["bands"].size(), 2u);
  EXPECT_EQ(c[0]["bands"][0], json({{"kind", "envelope"}, {"name", "theta_sw"}, {"units", 3}}));
  EXPECT_EQ(c[0]["bands"][1],
            json({{"kind", "parameter"}, {"name", "lugre_worm.F_C"}, {"units", 1}}));
  EXPECT_EQ(c[0]["example"], "rack_coulomb explains 97 % of the deviation");
  EXPECT_EQ(c[1]["cause"], "no probable cause found");
  EXPECT_TRUE(c[1]["kind"].is_null());
  EXPECT_EQ(c[1]["units"], 2);
  EXPECT_DOUBLE_EQ(c[1]["cumulative_share"].get<double>(), 5.0 / 7.0);
  EXPECT_EQ(c[2]["cause"], "motor_cogging");
  EXPECT_EQ(c[3]["cause"], "sensor_delay@T_tb");
  EXPECT_DOUBLE_EQ(c[3]["cumulative_share"].get<double>(), 1.0);
  // Next to the failure reasons by band, which are unchanged.
  EXPECT_EQ(r["failure_reasons"][0]["name"], "theta_sw");
  const std::string html = ShiftReportHtml(Typed(ShiftCalendar(), "2026-12-14", "A"));
  EXPECT_NE(html.find("Failed units by probable cause (Pareto)"), std::string::npos);
  EXPECT_NE(html.find("sensor_delay@T_tb"), std::string::npos);
  EXPECT_NE(html.find("envelope theta_sw (3), parameter lugre_worm.F_C (1)"), std::string::npos);
}

TEST_F(ShiftReportStore, AShiftWithoutFailuresHasAnEmptyPareto) {
  Record("EPS-1", At(2026, 12, 14, 7), "L1-EOL-01", db::Verdict::kPass);
  const json r = Report(ShiftCalendar(), "2026-12-14", "A");
  EXPECT_EQ(r["probable_causes"], json({{"failed_units", 0}, {"causes", json::array()}}));
}

// ---------------------------------------------------------------------------------------------
// Golden files: the JSON and the page of a fixed, seeded set of rows, byte for byte. The files
// were written by the code before the report became a type (ShiftReport); the refactored code
// must reproduce them. Regenerate (EPSQC_UPDATE_GOLDEN=1) only for an intended change of the
// report, and review the diff.

// A mix of everything the report counts, for Berlin's autumn night (9 h, 02:00-03:00 twice):
// retests, several lines, stations and tests, more than ten failure reasons, violations and
// causes of odd shapes, hostile strings, equal times, rows outside the window.
std::vector<db::ResultRow> GoldenRows() {
  const ShiftWindow w =
      ResolveShift(ParseShiftCalendar(BerlinConfig(), "plant.json"), "2026-10-24", "C");
  std::mt19937 random(20261024);  // the raw engine: the same numbers on every platform
  const auto pick = [&](std::uint32_t n) { return static_cast<std::size_t>(random() % n); };
  const std::vector<std::string> stations = {"L1-EOL-01", "L1-EOL-02", "L2-EOL-01", "L3-EOL-01"};
  const std::vector<std::string> tests = {"pulse", "chirp", "step"};
  const std::vector<json> violations = {
      {{"kind", "envelope"}, {"name", "T_tb"}, {"message", "T_tb leaves its envelope"}},
      {{"kind", "envelope"}, {"name", "theta_sw"}, {"message", "theta_sw leaves its envelope"}},
      {{"kind", "metric"}, {"name", "rms.T_tb"}, {"message", "rms deviation of T_tb is 0.02 N*m"}},
      {{"kind", "metric"}, {"name", "max.theta_sw"}, {"message", "max deviation 0.01 rad"}},
      {{"kind", "metric"}, {"name", "lag.T_tb"}, {"message", "T_tb lags by 4 ms"}},
      {{"kind", "parameter"}, {"name", "lugre_worm.F_C"}, {"message", "F_C = 2.0 N"}},
      {{"kind", "parameter"}, {"name", "rack.m"}, {"message", "rack mass 1.4 kg"}},
      {{"kind", "parameter"}, {"name", "motor.k_t"}, {"message", ""}},
      {{"kind", "envelope"}, {"name", "i_q"}, {"message", "i_q leaves its envelope"}},
      {{"kind", "metric"}, {"name", "rms.i_q"}, {"message", "rms deviation of i_q is 0.4 A"}},
      {{"kind", "envelope"}, {"name", "<img src=x onerror=alert(1)>"}, {"message", "<b>x</b>"}},
      {{"kind", "metric"}, {"name", "max.T_tb"}},
      {{"name", "only_a_name"}},
      {{"kind", "only_a_kind"}, {"message", 7}},
      "just a string",
      json::object()};
  const std::vector<json> causes = {
      json::array({{{"kind", "effect"},
                    {"effect", "rack_coulomb"},
                    {"physics", "rack friction"},
                    {"description", "rack_coulomb (F = 52.2 N) explains 97 % of the deviation"}}}),
      json::array({{{"kind", "effect"},
                    {"effect", "sensor_delay"},
                    {"channel", "T_tb"},
                    {"description", "sensor_delay on T_tb explains 91 %"}}}),
      json::array({{{"kind", "parameter"},
                    {"parameter", "lugre_worm.F_C"},
                    {"description", "F_C drifted to 2x nominal"}}}),
      json::array({{{"kind", "effect"}, {"effect", "motor_cogging"}}}),
      json::array({{{"kind", "effect"}}}),  // no label: no cause
      json::array(),
      nullptr};
  std::vector<db::ResultRow> rows;
  const std::int64_t from = w.from.time_since_epoch().count();
  const std::int64_t span = w.to.time_since_epoch().count() - from;
  for (std::int64_t id = 1; id <= 160; ++id) {
    db::ResultRow r;
    r.measurement_id = id;
    r.serial = "EPS-" + std::to_string(100 + pick(45));
    r.station = stations[pick(4)];
    r.line = r.station.substr(0, 2);
    r.test = tests[pick(3)];
    const std::size_t v = pick(10);
    r.verdict = v < 6 ? db::Verdict::kPass : v < 9 ? db::Verdict::kFail : db::Verdict::kInvalid;
    // Every 16th row at the time of the one before (equal times: ordered by id); a few before or
    // after the window.
    const std::int64_t at =
        id % 16 == 0 && !rows.empty()
            ? rows.back().measured_at.time_since_epoch().count()
            : from - 600000 + static_cast<std::int64_t>(random() % (span + 1200000));
    r.measured_at = db::Time(chr::milliseconds(at - at % (id % 5 == 0 ? 1 : 1000)));
    r.violations = json::array();
    if (r.verdict == db::Verdict::kFail) {
      const std::size_t n = pick(4);
      for (std::size_t k = 0; k < n; ++k) r.violations.push_back(violations[pick(16)]);
      r.probable_causes = causes[pick(7)];
      if (r.probable_causes.is_null()) r.probable_causes = json::array();
      if (pick(3) == 0) r.message = std::to_string(n) + " band(s) violated";
    } else if (r.verdict == db::Verdict::kInvalid) {
      r.message = pick(2) == 0 ? "T_in does not follow the excitation" : "";
    }
    if (id == 77) r.violations = json("not an array");
    rows.push_back(std::move(r));
  }
  // A unit that did not pass, whose strings are hostile.
  db::ResultRow hostile;
  hostile.measurement_id = 161;
  hostile.serial = "<script>alert('EPS')</script>&\"";
  hostile.station = "L2-EOL-01";
  hostile.line = "L2";
  hostile.test = "pulse";
  hostile.verdict = db::Verdict::kFail;
  hostile.measured_at = w.from + chr::minutes(200);
  hostile.violations = json::array({violations[10]});
  hostile.probable_causes = json::array(
      {{{"kind", "effect"}, {"effect", "<i>x</i>"}, {"description", "<u>explains</u> it"}}});
  rows.push_back(std::move(hostile));
  return rows;
}

std::string ReadGolden(const std::string& name) {
  std::ifstream in(std::string(EPSQC_TEST_DATA_DIR) + "/" + name, std::ios::binary);
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

// Compares `actual` with the golden file, or writes it with EPSQC_UPDATE_GOLDEN=1.
void ExpectGolden(const std::string& name, const std::string& actual) {
  if (std::getenv("EPSQC_UPDATE_GOLDEN") != nullptr) {
    std::ofstream(std::string(EPSQC_TEST_DATA_DIR) + "/" + name, std::ios::binary) << actual;
    return;
  }
  const std::string golden = ReadGolden(name);
  ASSERT_FALSE(golden.empty()) << "no tests/data/" << name;
  if (actual == golden) return;
  const std::size_t at =
      std::mismatch(actual.begin(), actual.end(), golden.begin(), golden.end()).first -
      actual.begin();
  const std::size_t from = at < 80 ? 0 : at - 80;
  ADD_FAILURE() << "differs from tests/data/" << name << " (" << actual.size() << " against "
                << golden.size() << " bytes) at byte " << at << ":\n  actual: ..."
                << actual.substr(from, 160) << "\n  golden: ..." << golden.substr(from, 160);
}

ShiftReport GoldenReport() {
  const ShiftCalendar c = ParseShiftCalendar(BerlinConfig(), "plant.json");
  return BuildShiftReport(c, "2026-10-24", "C", std::nullopt, GoldenRows(),
                          At(2026, 10, 25, 3, 30));
}

TEST(ShiftReportGolden, TheJsonIsByteForByteTheGoldenFile) {
  const json r = ShiftReportToJson(GoldenReport());
  ExpectGolden("shift_report_golden.json", r.dump(1) + "\n");
  // The same in one line, as the daemon sends it.
  EXPECT_TRUE(r.dump() == json::parse(ReadGolden("shift_report_golden.json")).dump());
}

TEST(ShiftReportGolden, ThePageIsByteForByteTheGoldenFile) {
  ExpectGolden("shift_report_golden.html", ShiftReportHtml(GoldenReport()));
}

TEST(BuildShiftReport, RefusesABadQueryLikeResolveShift) {
  ExpectInputError([] { BuildShiftReport(ShiftCalendar(), "2026-02-30", "A", std::nullopt, {}); },
                   "date", {"28 days"});
  ExpectInputError([] { BuildShiftReport(ShiftCalendar(), "2026-02-03", "Z", std::nullopt, {}); },
                   "shift", {"unknown shift 'Z'"});
}

// ---------------------------------------------------------------------------------------------
// The page

// The text of the element `<div class="figure" data-key="KEY">`'s value, from a DOM dump.
std::string FigureValue(const std::string& dom, const std::string& key) {
  std::smatch m;
  const std::regex re("data-key=\"" + key + "\"><div class=\"value\">([^<]*)</div>");
  return std::regex_search(dom, m, re) ? m[1].str() : "<no figure " + key + ">";
}

TEST_F(ShiftReportStore, ThePageShowsTheNumbersAndEscapesHostileSerials) {
  FillShiftA();
  const std::string hostile = "<script>document.body.dataset.pwned='1'</script>&\"'";
  Record(hostile, At(2026, 12, 14, 12, 0), "L1-EOL-01", db::Verdict::kFail,
         Violation("envelope", "<img src=x onerror=alert(1)>", "<b>bold</b> claim"));
  const std::string html = ShiftReportHtml(Typed(ShiftCalendar(), "2026-12-14", "A"));

  // Offline and printable: nothing is fetched, and there is a print stylesheet.
  for (const std::string external :
       {"src=\"http", "href=\"http", "<link", "@import", "url(http", "src=\"//", "<iframe"}) {
    EXPECT_EQ(html.find(external), std::string::npos) << external;
  }
  EXPECT_NE(html.find("@media print"), std::string::npos);
  // The hostile strings appear only escaped.
  EXPECT_EQ(html.find("<script>document"), std::string::npos);
  EXPECT_EQ(html.find("<img src=x"), std::string::npos);
  EXPECT_EQ(html.find("<b>bold"), std::string::npos);
  EXPECT_NE(html.find("&lt;script&gt;document.body.dataset.pwned=&#39;1&#39;&lt;/script&gt;"
                      "&amp;&quot;&#39;"),
            std::string::npos);

  const std::filesystem::path file = dir_ / "shift.html";
  std::ofstream(file, std::ios::binary) << html;
  bool installed = false;
  std::string error;
  const std::string dom = testing::RenderedDom(dir_.path(), file, &installed, &error);
  if (!installed) FAIL() << testing::kNoChromium;
  ASSERT_TRUE(error.empty()) << error;
  std::smatch body;
  ASSERT_TRUE(std::regex_search(dom, body, std::regex("<body[^>]*>"))) << dom.substr(0, 500);
  EXPECT_EQ(body.str().find("data-error"), std::string::npos) << body.str();
  EXPECT_EQ(body.str().find("pwned"), std::string::npos) << body.str();  // never ran
  EXPECT_NE(body.str().find("data-rendered=\"2\""), std::string::npos) << body.str();
  // Nine units now: 4 passed, 4 failed, 1 invalid; first pass 2 of 9 (EPS-1, 6).
  EXPECT_EQ(FigureValue(dom, "first_pass_yield"), "22.2 %");
  EXPECT_EQ(FigureValue(dom, "tested"), "9");
  EXPECT_EQ(FigureValue(dom, "passed"), "4");
  EXPECT_EQ(FigureValue(dom, "failed"), "4");
  EXPECT_EQ(FigureValue(dom, "invalid"), "1");
  EXPECT_EQ(FigureValue(dom, "retested"), "3");  // EPS-2, 3, 9 ran their pulse twice
  EXPECT_EQ(FigureValue(dom, "results"), "13");
  EXPECT_NE(dom.find("Final yield (passed / tested) 44.4 %"), std::string::npos);
  // The table of units that did not pass, with the time of their last result (cells without
  // their alignment classes).
  const std::string cells = std::regex_replace(dom, std::regex("<td[^>]*>"), "<td>");
  EXPECT_NE(cells.find("<td>EPS-3</td><td>fail</td><td>08:30</td><td>L1-EOL-02</td>"),
            std::string::npos);
  EXPECT_NE(cells.find("<td>EPS-4</td><td>invalid</td><td>09:00</td>"), std::string::npos);
  EXPECT_NE(dom.find("&lt;script&gt;document.body"), std::string::npos);
  // The hour axis is labelled by the local clock.
  EXPECT_NE(html.find("\"x_labels\":[\"06:00\",\"07:00\""), std::string::npos);
}

TEST_F(ShiftReportStore, AnEmptyShiftsPageRendersToo) {
  const std::filesystem::path file = dir_ / "empty.html";
  std::ofstream(file, std::ios::binary)
      << ShiftReportHtml(Typed(ShiftCalendar(), "2026-12-20", "B"));
  bool installed = false;
  std::string error;
  const std::string dom = testing::RenderedDom(dir_.path(), file, &installed, &error);
  if (!installed) FAIL() << testing::kNoChromium;
  ASSERT_TRUE(error.empty()) << error;
  std::smatch body;
  ASSERT_TRUE(std::regex_search(dom, body, std::regex("<body[^>]*>")));
  EXPECT_EQ(body.str().find("data-error"), std::string::npos) << body.str();
  EXPECT_NE(body.str().find("data-rendered=\"2\""), std::string::npos) << body.str();
  EXPECT_EQ(FigureValue(dom, "first_pass_yield"), "0.0 %");
  EXPECT_EQ(FigureValue(dom, "tested"), "0");
  EXPECT_NE(dom.find("No unit was tested in this shift"), std::string::npos);
}

// The page from a typed report, without a store.
TEST(ShiftReportHtml, AnEmptyShiftSaysSoAndAFailedUnitIsListedEscaped) {
  const ShiftCalendar c;
  const ShiftReport none = BuildShiftReport(c, "2026-12-14", "A", "L1", {});
  // Its lists are empty arrays in the JSON, never null.
  const json j = ShiftReportToJson(none);
  for (const char* key : {"lines", "stations", "tests", "failure_reasons", "not_passed"}) {
    EXPECT_EQ(j[key], json::array()) << key;
  }
  EXPECT_EQ(j["probable_causes"], json({{"failed_units", 0}, {"causes", json::array()}}));
  EXPECT_EQ(j["hourly"].size(), 8u);
  const std::string empty = ShiftReportHtml(none);
  EXPECT_NE(empty.find("No unit was tested in this shift."), std::string::npos);
  EXPECT_NE(empty.find("No failed units."), std::string::npos);
  EXPECT_NE(empty.find("</html>"), std::string::npos);

  db::ResultRow row;
  row.measurement_id = 7;
  row.serial = "<EPS-1 & \"co\">";
  row.station = "L1-EOL-01";
  row.line = "L1";
  row.test = "pulse";
  row.verdict = db::Verdict::kFail;
  row.measured_at = At(2026, 12, 14, 7, 12, 30);
  row.violations = json::array(
      {{{"kind", "envelope"}, {"name", "T_tb"}, {"message", "T_tb <leaves> its envelope"}}});
  const ShiftReport r = BuildShiftReport(c, "2026-12-14", "A", "L1", {row});
  ASSERT_EQ(r.not_passed.size(), 1u);
  EXPECT_EQ(r.not_passed[0].verdict, UnitVerdict::kFail);
  EXPECT_EQ(r.not_passed[0].message, "T_tb <leaves> its envelope");
  EXPECT_EQ(r.total.tested, 1);
  EXPECT_EQ(r.total.FirstPassYield(), 0.0);
  const std::string html = ShiftReportHtml(r);
  EXPECT_EQ(html.find("No unit was tested in this shift."), std::string::npos);
  EXPECT_EQ(html.find("<EPS-1"), std::string::npos);
  EXPECT_EQ(html.find("<leaves>"), std::string::npos);
  const std::string cells = std::regex_replace(html, std::regex("<td[^>]*>"), "<td>");
  EXPECT_NE(cells.find("<td>&lt;EPS-1 &amp; &quot;co&quot;&gt;</td><td>fail</td><td>07:12</td>"
                       "<td>L1-EOL-01</td><td>pulse</td><td>1</td>"
                       "<td>T_tb &lt;leaves&gt; its envelope</td>"),
            std::string::npos)
      << cells.substr(cells.find("did not pass"), 800);
}

// ---------------------------------------------------------------------------------------------
// The unit is the unit of quality (issue 28): one verdict per serial over its test plan

TEST_F(ShiftReportStore, TheWorkedExampleOfTheDocs) {
  // docs/shift-reports.md, "Worked example": four units, plan pulse then chirp.
  version_ = PlanVersion();
  using db::Verdict;
  const json bad = Violation("envelope", "T_tb", "T_tb leaves its envelope at 9 samples");
  Record("K1", At(2026, 12, 14, 6, 10), "L1-EOL-01", Verdict::kPass, json::array(), "pulse");
  Record("K1", At(2026, 12, 14, 6, 11), "L1-EOL-01", Verdict::kPass, json::array(), "chirp");
  Record("K2", At(2026, 12, 14, 6, 20), "L1-EOL-01", Verdict::kFail, bad, "pulse");
  Record("K2", At(2026, 12, 14, 6, 21), "L1-EOL-01", Verdict::kPass, json::array(), "chirp");
  Record("K3", At(2026, 12, 14, 6, 30), "L1-EOL-01", Verdict::kFail, bad, "pulse");
  Record("K3", At(2026, 12, 14, 6, 31), "L1-EOL-01", Verdict::kPass, json::array(), "chirp");
  Record("K3", At(2026, 12, 14, 6, 40), "L1-EOL-02", Verdict::kPass, json::array(), "pulse");
  Record("K4", At(2026, 12, 14, 6, 50), "L1-EOL-01", Verdict::kPass, json::array(), "pulse");
  const json r = Report(ShiftCalendar(), "2026-12-14", "A");
  EXPECT_EQ(r["schema"], "epsqc.shift_report/2");
  EXPECT_EQ(r["test_plan"], json({"pulse", "chirp"}));
  EXPECT_EQ(r["tested"], 4);
  EXPECT_EQ(r["passed"], 2);
  EXPECT_EQ(r["failed"], 1);  // K2: its pulse failed, whatever its chirp did after
  EXPECT_EQ(r["invalid"], 0);
  EXPECT_EQ(r["incomplete"], 1);  // K4: no chirp
  EXPECT_EQ(r["first_pass"], 1);
  EXPECT_DOUBLE_EQ(r["first_pass_yield"].get<double>(), 0.25);
  EXPECT_EQ(r["passed_after_retest"], 1);
  EXPECT_EQ(r["retests"], json({{"serials", 1}, {"extra_results", 1}}));  // two tests are no retest
  EXPECT_EQ(r["results"], 8);
  ASSERT_EQ(r["not_passed"].size(), 2u);
  EXPECT_EQ(r["not_passed"][0]["serial"], "K2");
  EXPECT_EQ(r["not_passed"][0]["verdict"], "fail");
  EXPECT_EQ(r["not_passed"][0]["test"], "pulse");
  EXPECT_EQ(r["not_passed"][0]["message"], "T_tb leaves its envelope at 9 samples");
  EXPECT_EQ(r["not_passed"][1]["serial"], "K4");
  EXPECT_EQ(r["not_passed"][1]["verdict"], "incomplete");
  EXPECT_EQ(r["not_passed"][1]["test"], "chirp");
  EXPECT_EQ(r["not_passed"][1]["missing"], json({"chirp"}));
  EXPECT_EQ(r["not_passed"][1]["message"], "no result yet of chirp (test plan: pulse, chirp)");
  // Failure reasons and the Pareto count units.
  ASSERT_EQ(r["failure_reasons"].size(), 1u);
  EXPECT_EQ(r["failure_reasons"][0]["units"], 1);
  EXPECT_EQ(r["failure_reasons"][0]["tests"], json({"pulse"}));
  EXPECT_EQ(r["probable_causes"]["failed_units"], 1);
  // Each unit once, at the station of its last result in the shift: K3 at L1-EOL-02.
  std::int64_t by_station = 0;
  for (const json& s : r["stations"]) {
    by_station += s["tested"].get<std::int64_t>();
    if (s["station"] == "L1-EOL-02") {
      EXPECT_EQ(s["passed"], 1);
    }
  }
  EXPECT_EQ(by_station, 4);
  // The tests' rows: per test, the units that ran it, by that test's last result.
  ASSERT_EQ(r["tests"].size(), 2u);
  EXPECT_EQ(r["tests"][0]["test"], "pulse");  // plan order
  EXPECT_EQ(r["tests"][0]["tested"], 4);
  EXPECT_EQ(r["tests"][0]["failed"], 1);
  EXPECT_EQ(r["tests"][0]["passed"], 3);
  EXPECT_EQ(r["tests"][1]["tested"], 3);
  EXPECT_EQ(r["tests"][1]["passed"], 3);
  // The page says the same.
  const std::string page = ShiftReportHtml(Typed(ShiftCalendar(), "2026-12-14", "A"));
  EXPECT_NE(page.find("incomplete"), std::string::npos);
  EXPECT_NE(page.find("Test plan: pulse, then chirp."), std::string::npos);
}

TEST_F(ShiftReportStore, AUnitAcrossTwoShiftsIsIncompleteInTheFirstAndJudgedWholeInTheSecond) {
  version_ = PlanVersion();
  using db::Verdict;
  Record("K9", At(2026, 12, 14, 13, 58), "L1-EOL-01", Verdict::kFail,
         Violation("envelope", "T_tb", "T_tb leaves"), "pulse");
  Record("K9", At(2026, 12, 14, 14, 3), "L1-EOL-01", Verdict::kPass, json::array(), "chirp");
  const json a = Report(ShiftCalendar(), "2026-12-14", "A");
  // In A the failed pulse already fails the unit (fail outranks a missing test).
  EXPECT_EQ(a["failed"], 1);
  EXPECT_EQ(a["not_passed"][0]["missing"], json({"chirp"}));
  const json b = Report(ShiftCalendar(), "2026-12-14", "B");
  EXPECT_EQ(b["tested"], 1);
  EXPECT_EQ(b["failed"], 1);  // judged from A's pulse and B's chirp
  EXPECT_EQ(b["results"], 1);
  EXPECT_EQ(b["not_passed"][0]["test"], "pulse");
  // A passed pulse in A and the chirp in B: incomplete in A, passed in B; A does not change
  // when B's results arrive (judged as of A's end).
  Record("K8", At(2026, 12, 14, 13, 59), "L1-EOL-01", Verdict::kPass, json::array(), "pulse");
  const json a_before = Report(ShiftCalendar(), "2026-12-14", "A");
  Record("K8", At(2026, 12, 14, 14, 1), "L1-EOL-01", Verdict::kPass, json::array(), "chirp");
  const json a_after = Report(ShiftCalendar(), "2026-12-14", "A");
  EXPECT_EQ(a_after["incomplete"], 1);
  EXPECT_EQ(a_before["incomplete"], a_after["incomplete"]);
  EXPECT_EQ(a_before["not_passed"], a_after["not_passed"]);
  const json b2 = Report(ShiftCalendar(), "2026-12-14", "B");
  EXPECT_EQ(b2["passed"], 1);
  EXPECT_EQ(b2["first_pass"], 1);  // every required test passed at its first attempt
}

TEST_F(ShiftReportStore, AUnitCheckedAgainstTwoVersionsIsJudgedOverThePlanOfTheNewest) {
  using db::Verdict;
  // Version 2's plan is the pulse alone: a passed pulse passes the unit.
  db::NewProfileVersion v;
  v.author = "alice";
  v.created_at = At(2026, 1, 2);
  v.tests = {{"pulse", json::object()}, {"chirp", json::object()}};
  v.extra = {{"test_plan", {"pulse"}}};
  version_ = store_->AddProfileVersion("sp-eps-paper", v).id;
  Record("K7", At(2026, 12, 14, 7, 0), "L1-EOL-01", Verdict::kPass, json::array(), "pulse");
  EXPECT_EQ(Report(ShiftCalendar(), "2026-12-14", "A")["passed"], 1);
  EXPECT_EQ(store_->GetUnit("K7")->unit.judgement.verdict, UnitVerdict::kPass);
  // Version 3 asks for the chirp too; the unit's pulse retested against it: its plan is now
  // version 3's, and the unit is incomplete until its chirp comes (each result keeps its own).
  version_ = PlanVersion();
  Record("K7", At(2026, 12, 14, 7, 30), "L1-EOL-01", Verdict::kPass, json::array(), "pulse");
  const json r = Report(ShiftCalendar(), "2026-12-14", "A");
  EXPECT_EQ(r["incomplete"], 1);
  EXPECT_EQ(r["test_plan"], json({"pulse", "chirp"}));
  EXPECT_EQ(store_->GetUnit("K7")->unit.judgement.verdict, UnitVerdict::kIncomplete);
  EXPECT_EQ(store_->GetUnit("K7")->unit.plan, (std::vector<std::string>{"pulse", "chirp"}));
}

TEST_F(ShiftReportStore, TheStoredUnitVerdictIsTheReportsAndIsFoundByTheUnitsSearch) {
  version_ = PlanVersion();
  using db::Verdict;
  Record("K5", At(2026, 12, 14, 7, 0), "L1-EOL-01", Verdict::kFail,
         Violation("envelope", "T_tb", "T_tb leaves"), "pulse");
  Record("K5", At(2026, 12, 14, 7, 1), "L1-EOL-01", Verdict::kPass, json::array(), "chirp");
  Record("K6", At(2026, 12, 14, 7, 2), "L1-EOL-01", Verdict::kPass, json::array(), "pulse");
  const auto k5 = store_->GetUnit("K5");
  ASSERT_TRUE(k5);
  EXPECT_EQ(k5->unit.judgement.verdict, UnitVerdict::kFail);
  EXPECT_EQ(k5->unit.judgement.deciding_test, "pulse");
  EXPECT_EQ(store_->GetUnit("K6")->unit.judgement.verdict, UnitVerdict::kIncomplete);
  EXPECT_FALSE(store_->GetUnit("K7"));
  db::UnitQuery q;
  q.unit_verdict = UnitVerdict::kFail;
  const db::UnitPage failed = store_->SearchUnits(q);
  ASSERT_EQ(failed.rows.size(), 2u);  // both of K5's results
  for (const db::UnitRow& row : failed.rows) {
    EXPECT_EQ(row.measurement.serial, "K5");
    EXPECT_EQ(row.unit_verdict, UnitVerdict::kFail);
  }
  q.unit_verdict = UnitVerdict::kIncomplete;
  ASSERT_EQ(store_->SearchUnits(q).rows.size(), 1u);
  // A retest of the pulse that passes makes the unit pass, in the store as in the report.
  Record("K5", At(2026, 12, 14, 7, 30), "L1-EOL-02", Verdict::kPass, json::array(), "pulse");
  EXPECT_EQ(store_->GetUnit("K5")->unit.judgement.verdict, UnitVerdict::kPass);
  EXPECT_EQ(Report(ShiftCalendar(), "2026-12-14", "A")["passed"], 1);
}

}  // namespace
}  // namespace epsqc::report
