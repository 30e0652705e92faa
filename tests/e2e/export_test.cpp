// The shift exports as a CAQ import job and a spreadsheet user meet them: `epsqc serve` started
// as a real process with a temporary SQLite file, stations submitting real (synthetic) traces
// over HTTP, and the CSV and the Q-DAS DFQ fetched over HTTP and read back by independent
// readers (tests/support/export_readers.hpp), against the shift report's own counts.

#include <gtest/gtest.h>

#include <algorithm>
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

  // The DFQ holds one profile version and test: with a pulse and a chirp in the shift, the
  // choices are listed.
  const Reply ambiguous = Get(port(), "/api/v1/reports/shift.dfq?date=2026-12-14&shift=A", viewer_);
  ASSERT_EQ(ambiguous.status, 422) << ambiguous.body;
  const json error = ambiguous.Json()["error"];
  EXPECT_EQ(error["code"], "ambiguous_part");
  EXPECT_EQ(error["field"], "test");
  ASSERT_EQ(error["choices"].size(), 2u);
  EXPECT_EQ(error["choices"][0]["test"], "chirp");
  EXPECT_EQ(error["choices"][1]["test"], "pulse");
  EXPECT_EQ(error["choices"][1]["profile"], "sp-eps-paper");
  EXPECT_EQ(error["choices"][1]["version"], 1);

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
