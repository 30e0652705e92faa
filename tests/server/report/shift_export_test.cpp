/// Tests of the shift exports (server/report/shift_export.hpp): the CSV and the Q-DAS AQDEF
/// (DFQ) of a shift, written from the rows of a real SQLite store (a file in a temporary
/// directory) filled through Store::RecordMeasurement, and read back by independent parsers
/// (an RFC 4180 reader and an AQDEF reader) written here from the formats' rules.

#include "server/report/shift_export.hpp"

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdint>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "db/store.hpp"
#include "server/report/shift_calendar.hpp"
#include "server/report/shift_report.hpp"
#include "tests/server/report/shift_test_util.hpp"
#include "tests/support/export_readers.hpp"
#include "tests/support/process_util.hpp"

namespace epsqc::report {
namespace {

using nlohmann::json;
namespace chr = std::chrono;
using namespace epsqc::report::shift_testing;
using epsqc::testing::Dfq;
using epsqc::testing::ReadCsv;
using epsqc::testing::ReadDfq;

// ---------------------------------------------------------------------------------------------
// A shift on a real store

// Bands of the paper profile's pulse test (profiles/sp-eps-paper.json), and a tighter second
// version.
json PulseBands(double rms_limit) {
  return json::parse(R"({"envelope": {"T_tb": {"abs": 0.03, "rel": 0.05}},
      "metrics": {"rms": {"T_tb": )" +
                     std::to_string(rms_limit) + R"(, "theta_sw": 0.001},
                  "lag": {"T_tb": 0.003}, "theta_sw_final": [0.29, 0.33]},
      "parameters": {"lugre_worm.F_C": [0.6, 1.6]}})");
}

json ChirpBands() { return json::parse(R"({"metrics": {"T_tb_peak": [1.75, 2.1]}})"); }

// The metrics of a checked pulse as core/eol/check.cpp stores them.
json PulseMetrics(double rms_tb, double lag_tb, double theta_final, std::optional<double> f_c) {
  json m = {{"rms", {{"T_tb", rms_tb}, {"theta_sw", 0.0004}}},
            {"max", {{"T_tb", 3 * rms_tb}, {"theta_sw", 0.0012}}},
            {"lag", {{"T_tb", lag_tb}, {"theta_sw", 0.0}}},
            {"theta_sw_final", theta_final},
            {"T_tb_peak", 1.93},
            {"T_tb_peak_time", 0.41},
            {"envelope", {{"T_tb", {{"samples_outside", 0}}}}}};
  if (f_c) {
    m["parameters"]["lugre_worm.F_C"] = {{"method", "linear"},   {"value", *f_c},
                                         {"nominal", 1.0},       {"std_error", 0.01},
                                         {"identifiable", true}, {"unit", "N"}};
  }
  return m;
}

class ShiftExportStore : public ::testing::Test {
 protected:
  void SetUp() override {
    store_ = std::make_unique<db::Store>((dir_ / "epsqc.db").string());
    store_->CreateProfile("sp-eps-paper", "alice", At(2026, 1, 1));
    db::NewProfileVersion v;
    v.author = "alice";
    v.created_at = At(2026, 1, 1);
    v.tests = {{"pulse", json::object()}, {"chirp", json::object()}};
    v.bands = {{"pulse", PulseBands(0.0075)}, {"chirp", ChirpBands()}};
    v1_ = store_->AddProfileVersion("sp-eps-paper", v).id;
    v.bands = {{"pulse", PulseBands(0.005)}, {"chirp", ChirpBands()}};
    v2_ = store_->AddProfileVersion("sp-eps-paper", v).id;
  }

  // Stores one measurement and its result as the daemon does (the answer carries the attempt).
  void Record(const std::string& serial, db::Time at, const std::string& station,
              db::Verdict verdict, const json& metrics, json violations = json::array(),
              const std::string& test = "pulse", std::int64_t version = 0,
              const json& causes = nullptr, const std::string& message = "") {
    db::Measurement m;
    m.serial = serial;
    m.station = station;
    m.line = station.substr(0, station.find('-'));
    m.test = test;
    m.profile_version_id = version ? version : v1_;
    m.measured_at = at;
    m.received_at = at + chr::seconds(2);
    m.trace.metadata = {{"test", test}, {"serial", serial}, {"station", station}};
    m.trace.set_channel("t", {0.0, 0.001, 0.002});
    m.trace.set_channel("T_in", {0.0, 0.1, 0.2});
    db::Result r;
    r.verdict = verdict;
    r.metrics = metrics;
    r.violations = std::move(violations);
    r.decided_at = at + chr::seconds(3);
    const std::string verdict_name(db::VerdictName(verdict));
    store_->RecordMeasurement(m, r, [&](std::int64_t id) {
      json answer = {{"id", id},
                     {"verdict", verdict_name},
                     {"attempt", store_->CountAttempts(m.serial, m.test)}};
      if (!message.empty()) answer["message"] = message;
      if (!causes.is_null()) answer["probable_causes"] = causes;
      return answer;
    });
  }

  static json Violation(const std::string& kind, const std::string& name) {
    return {{"kind", kind}, {"name", name}, {"value", 1.0}, {"limit", 0.5}, {"message", "m"}};
  }

  // Shift A of 2026-12-14 (UTC 06:00-14:00): pulses of version 1 (one unit retested), one
  // invalid run, a chirp, a pulse of version 2, and one result in shift B.
  void FillShift() {
    using db::Verdict;
    Record("EPS-0", At(2026, 12, 14, 5, 59), "L1-EOL-01", Verdict::kPass,
           PulseMetrics(0.002, 0.0, 0.31, 1.0));  // shift C
    Record("EPS-1", At(2026, 12, 14, 6, 10), "L1-EOL-01", Verdict::kPass,
           PulseMetrics(0.002, -0.0005, 0.31, 1.02));
    Record("EPS-2", At(2026, 12, 14, 6, 20), "L1-EOL-01", Verdict::kFail,
           PulseMetrics(0.02, 0.004, 0.35, 2.1),
           json::array({Violation("metric", "rms.T_tb"), Violation("metric", "rms.T_tb"),
                        Violation("parameter", "lugre_worm.F_C")}),
           "pulse", 0,
           json::array({{{"kind", "parameter"}, {"parameter", "lugre_worm.F_C"}},
                        {{"kind", "effect"}, {"effect", "rack_coulomb"}}}));
    Record("EPS-2", At(2026, 12, 14, 7, 5), "L1-EOL-02", Verdict::kPass,
           PulseMetrics(0.003, 0.0001, 0.30, std::nullopt));
    Record("EPS-3", At(2026, 12, 14, 8, 0), "L2-EOL-01", Verdict::kInvalid, json::object(),
           json::array(), "pulse", 0, nullptr, "T_in does not follow the excitation");
    Record("EPS-4", At(2026, 12, 14, 9, 0), "L1-EOL-01", Verdict::kPass,
           {{"rms", {{"T_tb", 0.001}}}, {"T_tb_peak", 1.9}}, json::array(), "chirp");
    Record("EPS-5", At(2026, 12, 14, 10, 0), "L2-EOL-01", Verdict::kFail,
           PulseMetrics(0.006, 0.0, 0.31, 1.0), json::array({Violation("metric", "rms.T_tb")}),
           "pulse", v2_,
           json::array({{{"kind", "effect"}, {"effect", "sensor_delay"}, {"channel", "T_tb"}}}));
    Record("EPS-6", At(2026, 12, 14, 14, 0), "L1-EOL-01", Verdict::kPass,
           PulseMetrics(0.002, 0.0, 0.31, 1.0));  // shift B
  }

  std::vector<db::ResultRow> Rows(const std::optional<std::string>& line = std::nullopt) {
    const ShiftWindow w = ResolveShift(ShiftCalendar(), "2026-12-14", "A");
    return store_->ListResults(w.from, w.to, line);
  }

  ExportVersions Versions() {
    ExportVersions out;
    for (const std::int64_t id : {v1_, v2_}) {
      const db::ProfileVersion v = *store_->GetVersion(id);
      out[id] = {v.profile_name, v.version, v.bands};
    }
    return out;
  }

  testing::TempDir dir_;
  std::unique_ptr<db::Store> store_;
  std::int64_t v1_ = 0, v2_ = 0;
};

TEST_F(ShiftExportStore, TheCsvHasOneRowPerResultInMeasurementOrderWithItsCharacteristics) {
  FillShift();
  const ShiftWindow w = ResolveShift(ShiftCalendar(), "2026-12-14", "A");
  const std::vector<db::ResultRow> rows = Rows();
  const std::vector<const db::ResultRow*> in = RowsInShift(w, std::nullopt, rows);
  ASSERT_EQ(in.size(), 6u);  // EPS-1, 2, 2, 3, 4, 5: not EPS-0 (shift C) nor EPS-6 (shift B)
  const auto csv = ReadCsv(ShiftCsv(in, Versions(), UnitsInShift(w, std::nullopt, rows, {})));
  ASSERT_EQ(csv.size(), 7u);
  const std::vector<std::string>& header = csv[0];
  const std::vector<std::string> expected = {"measurement_id",
                                             "serial",
                                             "station",
                                             "line",
                                             "test",
                                             "profile",
                                             "profile_version",
                                             "measured_at",
                                             "attempt",
                                             "verdict",
                                             "unit_verdict",
                                             "unit_deciding_test",
                                             "unit_probable_cause",
                                             "rms_T_tb_Nm",
                                             "rms_theta_sw_rad",
                                             "max_T_tb_Nm",
                                             "max_theta_sw_rad",
                                             "lag_T_tb_s",
                                             "lag_theta_sw_s",
                                             "theta_sw_final_rad",
                                             "T_tb_peak_Nm",
                                             "param_lugre_worm_F_C_N",
                                             "violations",
                                             "violated_bands",
                                             "probable_cause",
                                             "message"};
  EXPECT_EQ(header, expected);
  std::map<std::string, std::size_t> col;
  for (std::size_t i = 0; i < header.size(); ++i) col[header[i]] = i;
  for (std::size_t r = 1; r < csv.size(); ++r) {
    EXPECT_EQ(csv[r].size(), header.size()) << "record " << r;
  }
  const auto cell = [&](std::size_t r, const std::string& name) { return csv[r].at(col.at(name)); };

  EXPECT_EQ(cell(1, "serial"), "EPS-1");
  EXPECT_EQ(cell(1, "measurement_id"), std::to_string(in[0]->measurement_id));
  EXPECT_EQ(cell(1, "station"), "L1-EOL-01");
  EXPECT_EQ(cell(1, "line"), "L1");
  EXPECT_EQ(cell(1, "profile"), "sp-eps-paper");
  EXPECT_EQ(cell(1, "profile_version"), "1");
  EXPECT_EQ(cell(1, "measured_at"), "2026-12-14T06:10:00Z");
  EXPECT_EQ(cell(1, "attempt"), "1");
  // Every row says its unit's verdict; both of EPS-2's rows the same one.
  for (std::size_t r = 1; r < csv.size(); ++r) EXPECT_FALSE(cell(r, "unit_verdict").empty()) << r;
  EXPECT_EQ(cell(2, "unit_verdict"), cell(3, "unit_verdict"));
  EXPECT_EQ(cell(1, "verdict"), "pass");
  EXPECT_EQ(cell(1, "rms_T_tb_Nm"), "0.002");
  EXPECT_EQ(cell(1, "lag_T_tb_s"), "-0.0005");  // a negative number stays a number
  EXPECT_EQ(std::stod(cell(1, "param_lugre_worm_F_C_N")), 1.02);
  EXPECT_EQ(cell(1, "violations"), "0");
  EXPECT_EQ(cell(1, "violated_bands"), "");

  // The failed first attempt of EPS-2: its violations (two of the same band count twice, name
  // it once) and its top probable cause.
  EXPECT_EQ(cell(2, "serial"), "EPS-2");
  EXPECT_EQ(cell(2, "verdict"), "fail");
  EXPECT_EQ(cell(2, "violations"), "3");
  EXPECT_EQ(cell(2, "violated_bands"), "metric rms.T_tb; parameter lugre_worm.F_C");
  EXPECT_EQ(cell(2, "probable_cause"), "lugre_worm.F_C");
  // Its retest: attempt 2, the friction was not identified (empty cell).
  EXPECT_EQ(cell(3, "serial"), "EPS-2");
  EXPECT_EQ(cell(3, "attempt"), "2");
  EXPECT_EQ(cell(3, "param_lugre_worm_F_C_N"), "");
  // The invalid run has no characteristic values but says why.
  EXPECT_EQ(cell(4, "verdict"), "invalid");
  EXPECT_EQ(cell(4, "rms_T_tb_Nm"), "");
  EXPECT_EQ(cell(4, "message"), "T_in does not follow the excitation");
  // The chirp has only what it measured; EPS-5 was checked against version 2.
  EXPECT_EQ(cell(5, "test"), "chirp");
  EXPECT_EQ(cell(5, "T_tb_peak_Nm"), "1.9");
  EXPECT_EQ(cell(5, "theta_sw_final_rad"), "");
  EXPECT_EQ(cell(6, "profile_version"), "2");
  EXPECT_EQ(cell(6, "probable_cause"), "sensor_delay@T_tb");

  // One line: only its rows.
  const std::vector<db::ResultRow> l2 = Rows("L2");
  const auto csv_l2 = ReadCsv(ShiftCsv(RowsInShift(w, "L2", l2), Versions()));
  ASSERT_EQ(csv_l2.size(), 3u);
  EXPECT_EQ(csv_l2[1][1], "EPS-3");
  EXPECT_EQ(csv_l2[2][1], "EPS-5");
}

TEST_F(ShiftExportStore, HostileSerialsStayOneTextCellAndNeverAFormula) {
  const std::vector<std::string> serials = {"=cmd|' /C calc'!A0",
                                            "+SUM(1,2)",
                                            "-2+3",
                                            "@SUM(A1)",
                                            "\tTAB",
                                            "\rCR",
                                            "  =HYPERLINK(\"http://x\")",
                                            "\xEF\xBC\x9D"
                                            "1+1",
                                            "a,b",
                                            "say \"hi\"",
                                            "two\r\nlines",
                                            "nul\x01"
                                            "ctl",
                                            "EPS-ok"};
  for (std::size_t i = 0; i < serials.size(); ++i) {
    Record(serials[i], At(2026, 12, 14, 6, 0, static_cast<int>(i)), "L1-EOL-01", db::Verdict::kPass,
           PulseMetrics(0.002, -0.001, 0.31, 1.0));
  }
  const ShiftWindow w = ResolveShift(ShiftCalendar(), "2026-12-14", "A");
  const std::vector<db::ResultRow> rows = Rows();
  const auto csv = ReadCsv(ShiftCsv(RowsInShift(w, std::nullopt, rows), Versions()));
  ASSERT_EQ(csv.size(), serials.size() + 1);
  const std::vector<std::string> expected = {"'=cmd|' /C calc'!A0",
                                             "'+SUM(1,2)",
                                             "'-2+3",
                                             "'@SUM(A1)",
                                             "'\tTAB",
                                             "'\rCR",
                                             "'  =HYPERLINK(\"http://x\")",
                                             "'\xEF\xBC\x9D"
                                             "1+1",
                                             "a,b",
                                             "say \"hi\"",
                                             "two\r\nlines",
                                             "nul?ctl",
                                             "EPS-ok"};
  for (std::size_t i = 0; i < serials.size(); ++i) {
    EXPECT_EQ(csv[i + 1].size(), csv[0].size()) << serials[i];
    EXPECT_EQ(csv[i + 1][1], expected[i]) << serials[i];
    // Numbers are never guarded: the negative lag is a number.
    EXPECT_EQ(csv[i + 1][17], "-0.001") << csv[0][17];
  }
}

TEST(ShiftExportCsv, TextCellsAreQuotedAsRfc4180SaysAndGuardedAsOwaspSays) {
  EXPECT_EQ(CsvTextCell("EPS-0001"), "EPS-0001");
  EXPECT_EQ(CsvTextCell(""), "");
  EXPECT_EQ(CsvTextCell("a,b"), "\"a,b\"");
  EXPECT_EQ(CsvTextCell("a\"b"), "\"a\"\"b\"");
  EXPECT_EQ(CsvTextCell("a\nb"), "\"a\nb\"");
  EXPECT_EQ(CsvTextCell("=1+1"), "\"'=1+1\"");
  EXPECT_EQ(CsvTextCell("-1"), "\"'-1\"");  // a text cell that looks like a number
  EXPECT_EQ(CsvTextCell("   "), "   ");
  EXPECT_EQ(CsvTextCell("x=1"), "x=1");  // only the start of a cell is a formula
  EXPECT_EQ(CsvTextCell("\xEF\xBC\xA0"
                        "a"),
            "\"'\xEF\xBC\xA0"
            "a\"");                                                // full-width @
  EXPECT_EQ(CsvTextCell("\xC3\xBC"), "\xC3\xBC");                  // ü stays
  EXPECT_EQ(CsvTextCell("\xC0\xAF"), "\xEF\xBF\xBD\xEF\xBF\xBD");  // overlong '/'
  EXPECT_EQ(CsvTextCell("bad\xFFutf8"), "bad\xEF\xBF\xBDutf8");
  EXPECT_EQ(CsvTextCell(std::string("a\0b", 3)), "a?b");
}

TEST_F(ShiftExportStore, TheDfqHasOnePartItsLimitsAndOneValueLinePerMeasuredUnit) {
  FillShift();
  const ShiftWindow w = ResolveShift(ShiftCalendar(), "2026-12-14", "A");
  const std::vector<db::ResultRow> rows = Rows();
  const std::vector<const db::ResultRow*> in = RowsInShift(w, std::nullopt, rows);
  const ExportVersions versions = Versions();

  // The parts: pulse of version 1 (3 results: the invalid one is not a measurement), chirp of
  // version 1, pulse of version 2.
  const std::vector<DfqPart> parts = DfqParts(in, versions);
  ASSERT_EQ(parts.size(), 3u);
  EXPECT_EQ(parts[0].test, "chirp");
  EXPECT_EQ(parts[0].version, 1);
  EXPECT_EQ(parts[0].results, 1);
  EXPECT_EQ(parts[1].test, "pulse");
  EXPECT_EQ(parts[1].version, 1);
  EXPECT_EQ(parts[1].results, 3);
  EXPECT_EQ(parts[2].test, "pulse");
  EXPECT_EQ(parts[2].version, 2);
  EXPECT_EQ(parts[2].results, 1);

  const Dfq d = ReadDfq(ShiftDfq(in, parts[1], versions.at(v1_), {w, std::nullopt}));
  // 9 characteristics: rms, max and lag of T_tb and theta_sw, the final angle, the peak
  // torque, the friction.
  ASSERT_EQ(d.fields.at("K0100"), "9");
  EXPECT_EQ(d.fields.at("K1001/1"), "sp-eps-paper");
  EXPECT_EQ(d.fields.at("K1002/1"), "sp-eps-paper, test pulse");
  EXPECT_NE(d.fields.at("K1900/1").find("2026-12-14 shift A"), std::string::npos);
  const std::vector<std::string> codes = {"rms_T_tb",       "rms_theta_sw", "max_T_tb",
                                          "max_theta_sw",   "lag_T_tb",     "lag_theta_sw",
                                          "theta_sw_final", "T_tb_peak",    "lugre_worm.F_C"};
  const std::vector<std::string> units = {"N*m", "rad", "N*m", "rad", "s", "s", "rad", "N*m", "N"};
  for (std::size_t i = 0; i < codes.size(); ++i) {
    const std::string k = "/" + std::to_string(i + 1);
    EXPECT_EQ(d.fields.at("K2001" + k), codes[i]);
    EXPECT_FALSE(d.fields.at("K2002" + k).empty());
    EXPECT_EQ(d.fields.at("K2142" + k), units[i]);
    EXPECT_TRUE(d.fields.contains("K2022" + k));
  }
  // The limits are the bands of version 1: rms upper only, |lag| both ways, ranges.
  EXPECT_FALSE(d.fields.contains("K2110/1"));
  EXPECT_EQ(d.fields.at("K2111/1"), "0.0075");
  EXPECT_EQ(d.fields.at("K2111/2"), "0.001");
  EXPECT_FALSE(d.fields.contains("K2111/3"));  // max of T_tb: no band
  EXPECT_EQ(d.fields.at("K2110/5"), "-0.003");
  EXPECT_EQ(d.fields.at("K2111/5"), "0.003");
  EXPECT_EQ(d.fields.at("K2110/7"), "0.29");
  EXPECT_EQ(d.fields.at("K2111/7"), "0.33");
  EXPECT_FALSE(d.fields.contains("K2111/8"));  // the peak torque is banded in chirp only
  EXPECT_EQ(d.fields.at("K2110/9"), "0.6");
  EXPECT_EQ(d.fields.at("K2111/9"), "1.6");
  EXPECT_EQ(d.fields.at("K2101/9"), "1");  // the friction's nominal
  EXPECT_EQ(d.fields.at("K2022/1"), "8");  // 0.0075: six significant digits
  EXPECT_EQ(d.fields.at("K2022/7"), "6");

  // One value line per passed or failed result, in measurement order, every line with all 9
  // portions of value, attribute and date/time, and the serial and note of each.
  ASSERT_EQ(d.values.size(), 3u);
  const std::vector<std::string> serials = {"EPS-1", "EPS-2", "EPS-2"};
  const std::vector<std::string> times = {"14.12.2026/06:10:00", "14.12.2026/06:20:00",
                                          "14.12.2026/07:05:00"};
  for (std::size_t r = 0; r < d.values.size(); ++r) {
    ASSERT_EQ(d.values[r].size(), 9u) << r;
    for (const std::vector<std::string>& portion : d.values[r]) {
      ASSERT_EQ(portion.size(), 3u) << r;
      EXPECT_EQ(portion[2], times[r]);
      EXPECT_TRUE(portion[1] == "0" || portion[1] == "255");
      EXPECT_EQ(portion[0].empty(), portion[1] == "255");
    }
    for (std::size_t i = 1; i <= 9; ++i) {
      EXPECT_EQ(d.value_fields[r].at("K0014/" + std::to_string(i)), serials[r]);
      EXPECT_NE(d.value_fields[r].at("K0009/" + std::to_string(i)).find("station L1-EOL-0"),
                std::string::npos);
    }
  }
  EXPECT_EQ(d.values[0][0][0], "0.00200000");  // rms of T_tb, 8 decimals
  EXPECT_EQ(d.values[0][4][0], "-0.00050000");
  EXPECT_EQ(std::stod(d.values[1][8][0]), 2.1);
  EXPECT_NE(d.value_fields[1].at("K0009/1").find("attempt 1"), std::string::npos);
  EXPECT_NE(d.value_fields[1].at("K0009/1").find(", fail"), std::string::npos);
  EXPECT_NE(d.value_fields[2].at("K0009/1").find("attempt 2"), std::string::npos);
  // The retest's friction was not identified: an empty field (attribute 255).
  EXPECT_EQ(d.values[2][8][0], "");
  EXPECT_EQ(d.values[2][8][1], "255");

  // Version 2's limits are its own.
  const Dfq d2 = ReadDfq(ShiftDfq(in, parts[2], versions.at(v2_), {w, std::nullopt}));
  EXPECT_EQ(d2.fields.at("K2111/1"), "0.005");
  ASSERT_EQ(d2.values.size(), 1u);
  EXPECT_EQ(d2.value_fields[0].at("K0014/1"), "EPS-5");
  // The chirp: what it measured and the peak-torque band.
  const Dfq chirp = ReadDfq(ShiftDfq(in, parts[0], versions.at(v1_), {w, std::nullopt}));
  EXPECT_EQ(chirp.fields.at("K0100"), "2");
  EXPECT_EQ(chirp.fields.at("K2001/2"), "T_tb_peak");
  EXPECT_EQ(chirp.fields.at("K2110/2"), "1.75");
  EXPECT_EQ(chirp.fields.at("K2111/2"), "2.1");
}

TEST_F(ShiftExportStore, DfqTimesAreThePlantsWallClockAndHostileTextCannotBreakALine) {
  // Berlin: the night shift C of 2026-10-24 ends after the clocks went back (03:00 CEST ->
  // 02:00 CET on 2026-10-25).
  const ShiftCalendar berlin = ParseShiftCalendar(BerlinConfig(), "test");
  const std::string hostile = "EPS\r\nK0100 999\x0F\x14\x7F\xC3\xBC-end";
  Record(hostile, At(2026, 10, 24, 21, 30), "L1-EOL-01\nK1001/1 x", db::Verdict::kPass,
         PulseMetrics(0.002, 0.0, 0.31, 1.0));
  Record("EPS-2", At(2026, 10, 25, 0, 30), "L1-EOL-01", db::Verdict::kPass,
         PulseMetrics(0.002, 0.0, 0.31, 1.0));  // 02:30 CEST
  Record("EPS-3", At(2026, 10, 25, 1, 30), "L1-EOL-01", db::Verdict::kPass,
         PulseMetrics(0.002, 0.0, 0.31, 1.0));  // 02:30 CET
  const ShiftWindow w = ResolveShift(berlin, "2026-10-24", "C");
  const std::vector<db::ResultRow> rows = store_->ListResults(w.from, w.to);
  const std::vector<const db::ResultRow*> in = RowsInShift(w, std::nullopt, rows);
  const ExportVersions versions = Versions();
  const std::vector<DfqPart> parts = DfqParts(in, versions);
  ASSERT_EQ(parts.size(), 1u);
  const std::string text =
      ShiftDfq(in, parts[0], versions.at(v1_), {w, std::nullopt, berlin.time_zone});
  const Dfq d = ReadDfq(text);  // checks every byte and line end
  EXPECT_EQ(d.fields.at("K0100"), "9");
  ASSERT_EQ(d.values.size(), 3u);
  EXPECT_EQ(d.value_fields[0].at("K0014/1"),
            "EPS?"
            "?K0100 999?"
            "?"
            "?"
            "?-end");
  EXPECT_EQ(d.value_fields[0].at("K0009/1").find("station L1-EOL-01?K1001/1 x"), 0u);
  EXPECT_EQ(d.values[0][0][2], "24.10.2026/23:30:00");
  EXPECT_EQ(d.values[1][0][2], "25.10.2026/02:30:00");
  EXPECT_EQ(d.values[2][0][2], "25.10.2026/02:30:00");  // the same wall clock, an hour later
  EXPECT_NE(d.fields.at("K1900/1").find("Europe/Berlin"), std::string::npos);
}

TEST(ShiftExportDfq, TextNumbersAndFileNames) {
  EXPECT_EQ(DfqText("EPS-0001", 40), "EPS-0001");
  EXPECT_EQ(DfqText("  a b  ", 40), "a b");
  EXPECT_EQ(DfqText("M\xC3\xBCller", 40), "M?ller");  // one '?' per character
  EXPECT_EQ(DfqText("a\x0F"
                    "b\x14"
                    "c\r\nd",
                    40),
            "a?b?c??d");
  EXPECT_EQ(DfqText(std::string(50, 'x'), 40), std::string(40, 'x'));

  EXPECT_EQ(FixedShortest(0.0075), "0.0075");
  EXPECT_EQ(FixedShortest(-0.003), "-0.003");
  EXPECT_EQ(FixedShortest(1.6), "1.6");
  EXPECT_EQ(FixedShortest(200000), "200000");
  EXPECT_EQ(FixedShortest(0.1 + 0.2), "0.30000000000000004");
  EXPECT_EQ(std::stod(FixedShortest(1e-14)), 1e-14);

  Characteristic c;
  c.upper = 0.0075;
  EXPECT_EQ(DfqDecimals(c, {}), 8);
  c.lower = 0.29;
  c.upper = 0.33;
  EXPECT_EQ(DfqDecimals(c, {}), 6);
  EXPECT_EQ(DfqDecimals(Characteristic{}, {2e5, -3e5}), 0);
  EXPECT_EQ(DfqDecimals(Characteristic{}, {}), 6);
  EXPECT_EQ(DfqDecimals(Characteristic{}, {1e-30}), 15);

  const ShiftWindow w = ResolveShift(ShiftCalendar(), "2026-12-14", "A");
  EXPECT_EQ(ExportFileName(w, std::nullopt, {}, "csv"), "epsqc-shift-2026-12-14-A.csv");
  EXPECT_EQ(ExportFileName(w, "L1/../\"x\"", {"sp-eps-paper", "v2", "pulse"}, "dfq"),
            "epsqc-shift-2026-12-14-A-L1_..__x_-sp-eps-paper-v2-pulse.dfq");
}

TEST_F(ShiftExportStore, ABandOnAParameterNoUnitIdentifiedIsStillACharacteristic) {
  Record("EPS-1", At(2026, 12, 14, 6, 10), "L1-EOL-01", db::Verdict::kPass,
         PulseMetrics(0.002, 0.0, 0.31, std::nullopt));
  const ShiftWindow w = ResolveShift(ShiftCalendar(), "2026-12-14", "A");
  const std::vector<db::ResultRow> rows = Rows();
  const std::vector<const db::ResultRow*> in = RowsInShift(w, std::nullopt, rows);
  std::vector<Characteristic> cs = CharacteristicsOf(in);
  ASSERT_EQ(cs.size(), 8u);
  ApplyBands(cs, PulseBands(0.0075), in);
  ASSERT_EQ(cs.size(), 9u);
  EXPECT_EQ(cs.back().Key(), "lugre_worm.F_C");
  EXPECT_EQ(cs.back().lower, 0.6);
  EXPECT_FALSE(CharacteristicValue(*in[0], cs.back()));
  EXPECT_EQ(cs[4].Key(), "lag.T_tb");
  EXPECT_EQ(cs[4].lower, -0.003);
}

}  // namespace
}  // namespace epsqc::report
