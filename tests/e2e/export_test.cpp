// The shift exports as a CAQ import job and a spreadsheet user meet them: `epsqc serve` started
// as a real process with a temporary SQLite file, stations submitting real (synthetic) traces
// over HTTP, and the CSV and the Q-DAS DFQ fetched over HTTP and read back by independent
// readers (tests/support/export_readers.hpp), against the shift report's own counts.

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <map>
#include <string>
#include <vector>

#include "db/database.hpp"
#include "tests/support/daemon_util.hpp"
#include "tests/support/export_readers.hpp"
#include "tests/support/lab_util.hpp"
#include "tests/support/station_util.hpp"

namespace epsqc::testing {
namespace {

using nlohmann::json;

const Trace& GoodChirp() {
  static const Trace t = SyntheticMeasurement(Paper(), Paper().model, "chirp", 41).trace;
  return t;
}

class ExportServerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    daemon_ = std::make_unique<Daemon>(dir_.path());
    ASSERT_GT(daemon_->port(), 0);
    station_ = daemon_->Token("station", "st-l1-03", "L1-EOL-03");
    viewer_ = daemon_->Token("viewer", "caq-import");
  }
  int port() const { return daemon_->port(); }
  void Submit(const json& body, const std::string& token = "") {
    const Reply r =
        Post(port(), "/api/v1/measurements", body.dump(), token.empty() ? station_ : token);
    ASSERT_EQ(r.status, 201) << r.body;
  }

  TempDir dir_{"epsqc_export"};
  std::unique_ptr<Daemon> daemon_;
  std::string station_, viewer_;
};

TEST_F(ExportServerTest, TheCsvAndTheDfqOfAShiftCountWhatTheShiftReportCounts) {
  // Shift A of 2026-12-14 (06:00-14:00 UTC): a unit fails then passes its retest, one passes,
  // one with a formula for a serial passes, one passes a chirp, one is on line L2; one pulse
  // is measured in shift B.
  Submit(MeasuredAt(SubmissionJson(RackFrictionPulse(), "EPS-X1"), "2026-12-14T06:10:00Z"));
  Submit(MeasuredAt(SubmissionJson(GoodPulse(), "EPS-X1"), "2026-12-14T06:40:00Z"));
  Submit(MeasuredAt(SubmissionJson(GoodPulse(12), "EPS-X2"), "2026-12-14T07:00:00Z"));
  Submit(MeasuredAt(SubmissionJson(GoodPulse(13), "=HYPERLINK(\"http://x\",\"y\")"),
                    "2026-12-14T07:30:00Z"));
  Submit(MeasuredAt(SubmissionJson(GoodChirp(), "EPS-X3"), "2026-12-14T08:00:00Z"));
  const std::string l2 = daemon_->Token("station", "st-l2", "L2-EOL-01");
  Submit(MeasuredAt(SubmissionJson(GoodPulse(14), "EPS-X4", "L2-EOL-01"), "2026-12-14T09:00:00Z"),
         l2);
  Submit(MeasuredAt(SubmissionJson(GoodPulse(15), "EPS-X5"), "2026-12-14T15:00:00Z"));

  const Reply report = Get(port(), "/api/v1/reports/shift?date=2026-12-14&shift=A", viewer_);
  ASSERT_EQ(report.status, 200) << report.body;
  const json r = report.Json();
  ASSERT_EQ(r["results"], 6);

  // The CSV: one record per result of the report, the verdicts it counts, the file to save.
  const Reply csv = Get(port(), "/api/v1/reports/shift.csv?date=2026-12-14&shift=A", viewer_);
  ASSERT_EQ(csv.status, 200) << csv.body;
  EXPECT_EQ(csv.Header("Content-Type"), "text/csv; charset=utf-8");
  EXPECT_EQ(csv.Header("Content-Disposition"),
            "attachment; filename=\"epsqc-shift-2026-12-14-A.csv\"");
  EXPECT_EQ(csv.Header("X-Content-Type-Options"), "nosniff");
  const auto records = ReadCsv(csv.body);
  ASSERT_EQ(records.size(), 1u + r["results"].get<std::size_t>());
  const std::vector<std::string>& header = records[0];
  const auto col = [&](const std::string& name) {
    const auto it = std::find(header.begin(), header.end(), name);
    EXPECT_NE(it, header.end()) << name;
    return static_cast<std::size_t>(it - header.begin());
  };
  std::map<std::string, int> verdicts;
  std::map<std::string, int> by_test;
  for (std::size_t i = 1; i < records.size(); ++i) {
    ASSERT_EQ(records[i].size(), header.size()) << i;
    ++verdicts[records[i][col("verdict")]];
    ++by_test[records[i][col("test")]];
  }
  EXPECT_EQ(verdicts["pass"], r["results_by_verdict"]["pass"]);
  EXPECT_EQ(verdicts["fail"], r["results_by_verdict"]["fail"]);
  EXPECT_EQ(verdicts["invalid"], r["results_by_verdict"]["invalid"]);
  for (const json& t : r["tests"]) EXPECT_EQ(by_test[t["test"]], t["results"]) << t.dump();
  // The retest is attempt 2, the failed first attempt names what failed; numbers are numbers.
  EXPECT_EQ(records[1][col("serial")], "EPS-X1");
  EXPECT_EQ(records[1][col("verdict")], "fail");
  EXPECT_NE(records[1][col("violations")], "0");
  EXPECT_FALSE(records[1][col("violated_bands")].empty());
  EXPECT_EQ(records[2][col("attempt")], "2");
  EXPECT_EQ(records[1][col("profile")], "sp-eps-paper");
  EXPECT_GT(std::stod(records[2][col("rms_T_tb_Nm")]), 0.0);
  // The formula is text, never a formula.
  EXPECT_EQ(records[4][col("serial")], "'=HYPERLINK(\"http://x\",\"y\")");

  // One line's CSV is the line's report.
  const json l1 =
      Get(port(), "/api/v1/reports/shift?date=2026-12-14&shift=A&line=L1", viewer_).Json();
  const Reply csv_l1 =
      Get(port(), "/api/v1/reports/shift.csv?date=2026-12-14&shift=A&line=L1", viewer_);
  ASSERT_EQ(csv_l1.status, 200);
  EXPECT_EQ(ReadCsv(csv_l1.body).size(), 1u + l1["results"].get<std::size_t>());
  EXPECT_EQ(csv_l1.Header("Content-Disposition"),
            "attachment; filename=\"epsqc-shift-2026-12-14-A-L1.csv\"");

  // The shift's DFQ without test=: one part block for the one profile version, one value line
  // per unit (five units tested in A), the characteristics of both tests of the plan with the
  // version's limits (issue 28: it was 422 ambiguous_part as soon as a shift had two tests).
  const Reply units_dfq = Get(port(), "/api/v1/reports/shift.dfq?date=2026-12-14&shift=A", viewer_);
  ASSERT_EQ(units_dfq.status, 200) << units_dfq.body;
  EXPECT_EQ(units_dfq.Header("Content-Disposition"),
            "attachment; filename=\"epsqc-shift-2026-12-14-A.dfq\"");
  {
    const Dfq u = ReadDfq(units_dfq.body);
    ASSERT_EQ(static_cast<std::int64_t>(u.values.size()), r["tested"].get<std::int64_t>());
    const int n = std::stoi(u.fields.at("K0100"));
    std::map<std::string, int> code;
    for (int i = 1; i <= n; ++i) code[u.fields.at("K2001/" + std::to_string(i))] = i;
    ASSERT_TRUE(code.contains("pulse.rms_T_tb")) << units_dfq.body.substr(0, 2000);
    ASSERT_TRUE(code.contains("chirp.rms_T_tb"));
    EXPECT_EQ(u.fields.at("K2111/" + std::to_string(code.at("pulse.rms_T_tb"))), "0.0075");
    EXPECT_EQ(u.fields.at("K1001/1"), "sp-eps-paper");
    // EPS-X1 (its retest's pulse; no chirp: empty fields, attribute 255) comes first.
    EXPECT_EQ(u.value_fields[0].at("K0014/1"), "EPS-X1");
    const auto& x1 = u.values[0];
    EXPECT_EQ(x1[code.at("pulse.rms_T_tb") - 1][1], "0");
    EXPECT_EQ(x1[code.at("chirp.rms_T_tb") - 1][1], "255");
    EXPECT_NE(u.value_fields[0].at("K0009/1").find("unit incomplete"), std::string::npos)
        << u.value_fields[0].at("K0009/1");
  }
  // The CSV carries each result's unit verdict: EPS-X1's failed pulse and its passed retest
  // both say the unit is incomplete (no chirp yet).
  EXPECT_EQ(records[1][col("unit_verdict")], "incomplete");
  EXPECT_EQ(records[2][col("unit_verdict")], "incomplete");

  const Reply dfq =
      Get(port(), "/api/v1/reports/shift.dfq?date=2026-12-14&shift=A&test=pulse", viewer_);
  ASSERT_EQ(dfq.status, 200) << dfq.body;
  EXPECT_EQ(dfq.Header("Content-Disposition"),
            "attachment; filename=\"epsqc-shift-2026-12-14-A-sp-eps-paper-v1-pulse.dfq\"");
  const Dfq d = ReadDfq(dfq.body);
  json pulse;
  for (const json& t : r["tests"]) {
    if (t["test"] == "pulse") pulse = t;
  }
  const int measured = pulse["results_by_verdict"]["pass"].get<int>() +
                       pulse["results_by_verdict"]["fail"].get<int>();
  ASSERT_EQ(static_cast<int>(d.values.size()), measured);
  const int characteristics = std::stoi(d.fields.at("K0100"));
  ASSERT_GT(characteristics, 0);
  std::map<std::string, int> index;  // K2001 -> characteristic number
  for (int i = 1; i <= characteristics; ++i) {
    index[d.fields.at("K2001/" + std::to_string(i))] = i;
    EXPECT_TRUE(d.fields.contains("K2142/" + std::to_string(i))) << i;
  }
  EXPECT_FALSE(d.fields.contains("K2001/" + std::to_string(characteristics + 1)));
  for (std::size_t v = 0; v < d.values.size(); ++v) {
    ASSERT_EQ(static_cast<int>(d.values[v].size()), characteristics) << v;
    for (const auto& portion : d.values[v]) EXPECT_EQ(portion.size(), 3u);
  }
  // The limits are the paper profile's pulse bands.
  EXPECT_EQ(d.fields.at("K1001/1"), "sp-eps-paper");
  EXPECT_EQ(d.fields.at("K2111/" + std::to_string(index.at("rms_T_tb"))), "0.0075");
  EXPECT_EQ(d.fields.at("K2110/" + std::to_string(index.at("lag_T_tb"))), "-0.003");
  EXPECT_EQ(d.fields.at("K2110/" + std::to_string(index.at("theta_sw_final"))), "0.29");
  EXPECT_EQ(d.fields.at("K2111/" + std::to_string(index.at("lugre_worm.F_C"))), "1.6");
  // The units in measurement order, the serial of each; the formula serial is plain ASCII.
  EXPECT_EQ(d.value_fields[0].at("K0014/1"), "EPS-X1");
  EXPECT_EQ(d.value_fields[1].at("K0014/1"), "EPS-X1");
  EXPECT_EQ(d.value_fields[3].at("K0014/1"), "=HYPERLINK(\"http://x\",\"y\")");
  EXPECT_EQ(d.values[0][0][2], "14.12.2026/06:10:00");

  // Narrowed to what does not exist: 404, naming the parameter.
  const Reply none =
      Get(port(), "/api/v1/reports/shift.dfq?date=2026-12-14&shift=A&test=sine", viewer_);
  EXPECT_EQ(none.status, 404) << none.body;
  EXPECT_EQ(none.Json()["error"]["code"], "no_results");
  EXPECT_EQ(none.Json()["error"]["field"], "test");
  const Reply bad_version =
      Get(port(), "/api/v1/reports/shift.dfq?date=2026-12-14&shift=A&version=x", viewer_);
  EXPECT_EQ(bad_version.status, 400);
  EXPECT_EQ(bad_version.Json()["error"]["field"], "version");

  // Tokens and queries as every report route has them.
  for (const std::string path : {"/api/v1/reports/shift.csv", "/api/v1/reports/shift.dfq"}) {
    EXPECT_EQ(Get(port(), path + "?date=2026-12-14&shift=A&test=pulse", "").status, 401) << path;
    const Reply bad_date = Get(port(), path + "?date=2026-02-30&shift=A", viewer_);
    EXPECT_EQ(bad_date.status, 400) << path;
    EXPECT_EQ(bad_date.Json()["error"]["field"], "date") << path;
    const Reply bad_shift = Get(port(), path + "?date=2026-12-14&shift=D", viewer_);
    EXPECT_EQ(bad_shift.status, 400) << path;
    EXPECT_EQ(bad_shift.Json()["error"]["field"], "shift") << path;
  }
  // A station may read the exports too (viewer or higher).
  EXPECT_EQ(Get(port(), "/api/v1/reports/shift.csv?date=2026-12-14&shift=A", station_).status, 200);
}

const Trace& RackFrictionChirp() {
  static const Trace t =
      SyntheticMeasurement(
          Paper(), WithEffect(Paper().model, {{"type", "rack_coulomb"}, {"params", {{"F", 40.0}}}}),
          "chirp", 43)
          .trace;
  return t;
}

std::string At(int minute) {  // shift A of 2026-12-14, 06:00 + minute
  char text[32];
  std::snprintf(text, sizeof text, "2026-12-14T%02d:%02d:00Z", 6 + minute / 60, minute % 60);
  return text;
}

// Issue 28 as a line lead met it: stations send the pulse then the chirp of each serial.
TEST_F(ExportServerTest, EveryReportAndExportSumsUpUnitsByOneUnitVerdict) {
  // 25 good units, each test once: none is a retest.
  for (int k = 0; k < 25; ++k) {
    const std::string serial = "K" + std::to_string(1000 + k);
    Submit(MeasuredAt(SubmissionJson(GoodPulse(100 + k), serial), At(2 * k)));
    Submit(MeasuredAt(SubmissionJson(GoodChirp(), serial), At(2 * k + 1)));
  }
  // A unit whose pulse fails and whose chirp then passes is a failed unit.
  Submit(MeasuredAt(SubmissionJson(RackFrictionPulse(), "K2000"), At(60)));
  {
    const Reply chirp = Post(port(), "/api/v1/measurements",
                             MeasuredAt(SubmissionJson(GoodChirp(), "K2000"), At(61)).dump(), station_);
    ASSERT_EQ(chirp.status, 201) << chirp.body;
    EXPECT_EQ(chirp.Json()["verdict"], "pass");
    EXPECT_EQ(chirp.Json()["unit"]["verdict"], "fail");  // the station is told the unit's
    EXPECT_EQ(chirp.Json()["unit"]["deciding_test"], "pulse");
  }
  // A unit with rack friction fails both tests: one cause from both traces together.
  Submit(MeasuredAt(SubmissionJson(RackFrictionPulse(), "K3000"), At(70)));
  Submit(MeasuredAt(SubmissionJson(RackFrictionChirp(), "K3000"), At(71)));

  const json r =
      Get(port(), "/api/v1/reports/shift?date=2026-12-14&shift=A", viewer_).Json();
  EXPECT_EQ(r["tested"], 27);
  EXPECT_EQ(r["passed"], 25);
  EXPECT_EQ(r["failed"], 2);
  EXPECT_EQ(r["incomplete"], 0);
  EXPECT_EQ(r["retests"]["serials"], 0);
  EXPECT_DOUBLE_EQ(r["first_pass_yield"].get<double>(), 25.0 / 27.0);
  ASSERT_EQ(r["not_passed"].size(), 2u);
  EXPECT_EQ(r["not_passed"][0]["serial"], "K2000");
  EXPECT_EQ(r["not_passed"][0]["test"], "pulse");
  EXPECT_EQ(r["probable_causes"]["failed_units"], 2);
  std::int64_t from_all_tests = 0;
  for (const json& c : r["probable_causes"]["causes"]) from_all_tests += c["from_all_tests"].get<std::int64_t>();
  EXPECT_EQ(from_all_tests, 2);

  // The unit page says the same as the report.
  const json k2000 = Get(port(), "/api/v1/units/K2000", viewer_).Json();
  EXPECT_EQ(k2000["verdict"], "fail");
  EXPECT_EQ(k2000["tests"]["pulse"]["required"], true);
  const json k3000 = Get(port(), "/api/v1/units/K3000", viewer_).Json();
  EXPECT_EQ(k3000["verdict"], "fail");
  ASSERT_FALSE(k3000["probable_causes"].empty()) << k3000.dump();
  EXPECT_EQ(k3000["probable_causes"][0]["effect"], "rack_coulomb") << k3000["probable_causes"].dump();
  EXPECT_EQ(k3000["cause_search"]["measurements"].size(), 2u);
  EXPECT_EQ(Get(port(), "/api/v1/units/K1000", viewer_).Json()["verdict"], "pass");

  // The units search filters by the unit verdict: K2000's two results and K3000's two.
  const json failed = Get(port(), "/api/v1/units?unit_verdict=fail", viewer_).Json();
  ASSERT_EQ(failed["units"].size(), 4u) << failed.dump();
  for (const json& u : failed["units"]) EXPECT_EQ(u["unit_verdict"], "fail");
  EXPECT_EQ(Get(port(), "/api/v1/units?unit_verdict=not_passed", viewer_).status, 400);

  // The CSV: K2000's passed chirp says its unit failed.
  const auto records =
      ReadCsv(Get(port(), "/api/v1/reports/shift.csv?date=2026-12-14&shift=A", viewer_).body);
  const auto col = [&](const std::string& name) {
    return static_cast<std::size_t>(
        std::find(records[0].begin(), records[0].end(), name) - records[0].begin());
  };
  int k2000_rows = 0;
  for (std::size_t i = 1; i < records.size(); ++i) {
    if (records[i][col("serial")] != "K2000") continue;
    ++k2000_rows;
    EXPECT_EQ(records[i][col("unit_verdict")], "fail");
    EXPECT_EQ(records[i][col("unit_deciding_test")], "pulse");
  }
  EXPECT_EQ(k2000_rows, 2);
  // K3000's rows carry its unit's cause from both traces.
  for (std::size_t i = 1; i < records.size(); ++i) {
    if (records[i][col("serial")] == "K3000") {
      EXPECT_EQ(records[i][col("unit_probable_cause")], "rack_coulomb");
    }
  }

  // /metrics counts units judged over their whole plan.
  const std::string metrics = Get(port(), "/metrics").body;
  EXPECT_NE(metrics.find("epsqc_unit_verdicts_total{verdict=\"fail\"} 2"), std::string::npos);
  EXPECT_NE(metrics.find("epsqc_unit_verdicts_total{verdict=\"pass\"} 25"), std::string::npos);

  // A second version activated mid-shift: the DFQ has one part block per version.
  const std::string engineer = daemon_->Token("engineer", "qe");
  json doc = Get(port(), "/api/v1/profiles/sp-eps-paper/active", viewer_).Json();
  ASSERT_EQ(doc["test_plan"], json({"pulse", "chirp"}));
  doc["description"] = "the same model, a second version";
  ASSERT_EQ(Post(port(), "/api/v1/profiles/sp-eps-paper/versions?comment=v2", doc.dump(), engineer)
                .status,
            201);
  ASSERT_EQ(Post(port(), "/api/v1/profiles/sp-eps-paper/activate", R"({"version": 2})", engineer)
                .status,
            200);
  Submit(MeasuredAt(SubmissionJson(GoodPulse(300), "K4000"), At(80)));
  Submit(MeasuredAt(SubmissionJson(GoodChirp(), "K4000"), At(81)));
  const Reply dfq = Get(port(), "/api/v1/reports/shift.dfq?date=2026-12-14&shift=A", viewer_);
  ASSERT_EQ(dfq.status, 200) << dfq.body;
  const std::vector<Dfq> blocks = ReadDfqBlocks(dfq.body);
  ASSERT_EQ(blocks.size(), 2u);
  EXPECT_EQ(blocks[0].values.size(), 27u);
  EXPECT_EQ(blocks[1].values.size(), 1u);
  EXPECT_NE(blocks[0].fields.at("K1002/1").find("version 1"), std::string::npos);
  EXPECT_NE(blocks[1].fields.at("K1002/1").find("version 2"), std::string::npos);
  EXPECT_EQ(blocks[1].value_fields[0].at("K0014/1"), "K4000");
  const Reply only_v2 =
      Get(port(), "/api/v1/reports/shift.dfq?date=2026-12-14&shift=A&version=2", viewer_);
  ASSERT_EQ(only_v2.status, 200);
  EXPECT_EQ(ReadDfqBlocks(only_v2.body).size(), 1u);
}

TEST_F(ExportServerTest, AnExportOfMoreResultsThanItsBoundIsRefusedNotCutShort) {
  // 50001 results in shift A, written straight into the daemon's database in one transaction
  // (as many submissions would take minutes); the daemon reads it through its own connections.
  Submit(MeasuredAt(SubmissionJson(GoodPulse(), "EPS-B0"), "2026-12-14T06:00:00Z"));
  {
    db::Database db(daemon_->db());
    db.Execute(R"(BEGIN;
      WITH RECURSIVE n(k) AS (SELECT 1 UNION ALL SELECT k + 1 FROM n WHERE k < 50000)
      INSERT INTO measurements (serial, station, line, test, profile_version_id, measured_at_ms,
                                received_at_ms, metadata, num_samples)
      SELECT 'EPS-B' || k, 'L1-EOL-03', 'L1', 'pulse', m.profile_version_id,
             m.measured_at_ms + k, m.received_at_ms, '[]', 0
      FROM n, (SELECT * FROM measurements LIMIT 1) m;
      INSERT INTO results (measurement_id, verdict, metrics, violations, response, decided_at_ms)
      SELECT id, 'pass', '{}', '[]', '{}', received_at_ms FROM measurements
      WHERE id NOT IN (SELECT measurement_id FROM results);
      COMMIT;)");
  }
  for (const std::string path : {"/api/v1/reports/shift.csv", "/api/v1/reports/shift.dfq"}) {
    const Reply all = Get(port(), path + "?date=2026-12-14&shift=A", viewer_);
    EXPECT_EQ(all.status, 422) << path << ": " << all.body.substr(0, 300);
    EXPECT_EQ(all.Json()["error"]["code"], "too_many_results") << path;
    EXPECT_EQ(all.Json()["error"]["field"], "line") << path;
    EXPECT_NE(all.Json()["error"]["message"].get<std::string>().find("50001 results"),
              std::string::npos)
        << all.body;
    const Reply line = Get(port(), path + "?date=2026-12-14&shift=A&line=L1", viewer_);
    EXPECT_EQ(line.status, 422) << path;
    EXPECT_TRUE(line.Json()["error"]["field"].is_null()) << path;
    // Another line's export is not affected.
    EXPECT_NE(Get(port(), path + "?date=2026-12-14&shift=A&line=L2", viewer_).status, 422) << path;
  }
}

}  // namespace
}  // namespace epsqc::testing
