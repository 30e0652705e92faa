// Statistical process control over real HTTP (docs/spc.md): `epsqc serve` as a child process
// with a temporary SQLite file; a station submits units, a viewer reads the control chart of
// their stored metrics back, and every bad query gets its status, code and field.

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <map>
#include <numeric>

#include "tests/support/daemon_util.hpp"
#include "tests/support/lab_util.hpp"
#include "tests/support/station_util.hpp"

namespace epsqc::testing {
namespace {

using nlohmann::json;

constexpr const char* kSpcDay = "from=2026-12-14T00:00:00Z&to=2026-12-15T00:00:00Z";

// A unit's chirp trace (paper model plus station noise), the second test of the paper's plan.
const Trace& GoodChirp(std::uint64_t seed) {
  static std::map<std::uint64_t, Trace> cache;
  if (!cache.contains(seed)) {
    cache[seed] = SyntheticMeasurement(Paper(), Paper().model, "chirp", seed).trace;
  }
  return cache[seed];
}

std::vector<std::int64_t> PointIds(const json& chart) {
  std::vector<std::int64_t> ids;
  for (const json& p : chart["points"]) ids.push_back(p["measurement_id"]);
  return ids;
}

class SpcServerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    // No probable-cause search: the failed unit's verdict is what matters here.
    daemon_ =
        std::make_unique<Daemon>(dir_.path(), std::vector<std::string>{"--cause-budget", "0"});
    ASSERT_GT(daemon_->port(), 0);
    station_ = daemon_->Token("station", "st-l1-03", "L1-EOL-03");
    viewer_ = daemon_->Token("viewer", "lead");
    engineer_ = daemon_->Token("engineer", "eng");
  }
  int port() const { return daemon_->port(); }
  // Submits `trace` as unit `serial` measured at 2026-12-14 06:MM; its answer.
  json SubmitAt(const Trace& trace, const std::string& serial, int minute) {
    char at[32];
    std::snprintf(at, sizeof at, "2026-12-14T%02d:%02d:00Z", 6 + minute / 60, minute % 60);
    const Reply r = Post(port(), "/api/v1/measurements",
                         MeasuredAt(SubmissionJson(trace, serial), at).dump(), station_);
    EXPECT_EQ(r.status, 201) << r.body;
    return r.Json();
  }
  Reply Spc(const std::string& query) { return Get(port(), "/api/v1/spc?" + query, viewer_); }
  // The error of a reply: status, code and field.
  static void ExpectSpcError(const Reply& r, int status, const std::string& code,
                             const std::string& field) {
    EXPECT_EQ(r.status, status) << r.body;
    const json j = r.Json();
    EXPECT_EQ(j["error"]["code"], code) << r.body;
    EXPECT_EQ(j["error"]["field"], field) << r.body;
    EXPECT_FALSE(j["error"]["message"].get<std::string>().empty());
  }

  TempDir dir_{"epsqc_spc"};
  std::unique_ptr<Daemon> daemon_;
  std::string station_, viewer_, engineer_;
};

TEST_F(SpcServerTest, TheChartOfAStationsMetricIsItsStoredValuesWithLimitsRulesAndCapability) {
  // 10 good units, one with rack friction (fails), one the station drove wrongly (invalid).
  std::vector<json> answers;
  for (int i = 0; i < 10; ++i) {
    answers.push_back(SubmitAt(GoodPulse(100 + i), "EPS-SPC-" + std::to_string(i), i));
  }
  const json failed = SubmitAt(RackFrictionPulse(), "EPS-SPC-RACK", 10);
  ASSERT_EQ(failed["verdict"], "fail") << failed;
  Trace wrong = GoodPulse(100);
  for (double& v : wrong.channel("T_in")) v *= 2;
  ASSERT_EQ(SubmitAt(wrong, "EPS-SPC-WRONG", 11)["verdict"], "invalid");
  answers.push_back(failed);

  // The pickers: the station, its test and the metrics its results carry.
  const Reply picker = Get(port(), std::string("/api/v1/spc/metrics?") + kSpcDay, viewer_);
  ASSERT_EQ(picker.status, 200) << picker.body;
  const json p = picker.Json();
  ASSERT_EQ(p["stations"].size(), 1u) << picker.body;
  EXPECT_EQ(p["stations"][0]["station"], "L1-EOL-03");
  const json& pulse = p["stations"][0]["tests"][0];
  EXPECT_EQ(pulse["test"], "pulse");
  EXPECT_EQ(pulse["results"], 11);
  EXPECT_EQ(pulse["invalid"], 1);
  const auto metrics = pulse["metrics"].get<std::vector<std::string>>();
  for (const char* m : {"rms.T_tb", "rms.theta_sw", "max.T_tb", "lag.T_tb", "theta_sw_final",
                        "T_tb_peak", "parameters.lugre_worm.F_C"}) {
    EXPECT_NE(std::find(metrics.begin(), metrics.end(), m), metrics.end()) << m << picker.body;
  }
  // Another day has nothing.
  const Reply empty_day =
      Get(port(), "/api/v1/spc/metrics?from=2026-12-10T00:00:00Z&to=2026-12-11T00:00:00Z", viewer_);
  ASSERT_EQ(empty_day.status, 200);
  EXPECT_TRUE(empty_day.Json()["stations"].empty());

  // rms.T_tb: the stored values in time order, a one-sided USL from the band.
  const Reply chart = Spc(std::string("station=L1-EOL-03&metric=rms.T_tb&") + kSpcDay);
  ASSERT_EQ(chart.status, 200) << chart.body;
  const json c = chart.Json();
  EXPECT_EQ(c["test"], "pulse");
  EXPECT_EQ(c["test_default"], true);
  EXPECT_EQ(c["unit"], "N*m");
  EXPECT_EQ(c["n"], 11);
  EXPECT_EQ(c["matched"], 11);
  EXPECT_EQ(c["truncated"], false);
  EXPECT_EQ(c["skipped"]["invalid"], 1);
  EXPECT_EQ(c["skipped"]["without_value"], 0);
  ASSERT_EQ(c["points"].size(), 11u);
  std::vector<double> values;
  for (std::size_t i = 0; i < 11; ++i) {
    const json& point = c["points"][i];
    EXPECT_EQ(point["index"], i);
    EXPECT_EQ(point["measurement_id"], answers[i]["id"]);
    EXPECT_EQ(point["serial"], answers[i]["serial"]);
    EXPECT_EQ(point["measured_at"], answers[i]["measured_at"]);
    EXPECT_EQ(point["verdict"], answers[i]["verdict"]);
    // The value is the metric the station was answered with, bit for bit.
    EXPECT_EQ(point["value"].get<double>(), answers[i]["metrics"]["rms"]["T_tb"].get<double>());
    values.push_back(point["value"]);
  }
  // The chart's lines from those values, computed here independently.
  const double mean = std::accumulate(values.begin(), values.end(), 0.0) / values.size();
  double mr = 0;
  for (std::size_t i = 1; i < values.size(); ++i) mr += std::abs(values[i] - values[i - 1]);
  mr /= static_cast<double>(values.size() - 1);
  const json& ind = c["chart"]["individuals"];
  EXPECT_NEAR(ind["centre"].get<double>(), mean, 1e-12 * std::abs(mean));
  EXPECT_NEAR(ind["sigma"].get<double>(), mr / 1.128, 1e-9 * mr);
  EXPECT_NEAR(ind["ucl"].get<double>(), mean + 3 * mr / 1.128, 1e-9 * mr);
  EXPECT_NEAR(c["chart"]["moving_range"]["ucl"].get<double>(), 3.267 * mr, 1e-9 * mr);
  EXPECT_TRUE(c["points"][0]["moving_range"].is_null());
  // The band: metrics.rms.T_tb = 0.0075 N*m, an upper limit only.
  EXPECT_TRUE(c["spec"]["lsl"].is_null());
  EXPECT_EQ(c["spec"]["usl"], 0.0075);
  EXPECT_EQ(c["spec"]["one_sided"], true);
  EXPECT_EQ(c["spec"]["source"], "tests.pulse.bands.metrics.rms.T_tb");
  EXPECT_EQ(c["spec"]["limits_changed"], false);
  ASSERT_EQ(c["spec"]["versions"].size(), 1u);
  EXPECT_EQ(c["spec"]["versions"][0]["profile"], "sp-eps-paper");
  EXPECT_EQ(c["spec"]["versions"][0]["version"], 1);
  EXPECT_TRUE(c["capability"]["cp"].is_null());
  EXPECT_TRUE(c["capability"]["reasons"]["cp"].is_string());
  EXPECT_NEAR(c["capability"]["cpk"].get<double>(), (0.0075 - mean) / (3 * mr / 1.128), 1e-9);
  EXPECT_EQ(c["rule_set"], "nelson");
  EXPECT_EQ(c["rules"].size(), 8u);
  EXPECT_EQ(c["rules_evaluated"], true);
  EXPECT_TRUE(c["violations"].is_array());
  EXPECT_NE(std::find(c["metrics_available"].begin(), c["metrics_available"].end(),
                      "parameters.lugre_worm.F_C"),
            c["metrics_available"].end());

  // A two-sided band: theta_sw_final in [0.29, 0.33] rad: Cp exists.
  const json angle = Spc(std::string("station=L1-EOL-03&metric=theta_sw_final&") + kSpcDay).Json();
  EXPECT_EQ(angle["unit"], "rad");
  EXPECT_EQ(angle["spec"]["lsl"], 0.29);
  EXPECT_EQ(angle["spec"]["usl"], 0.33);
  EXPECT_TRUE(angle["capability"]["cp"].is_number()) << angle["capability"];
  EXPECT_TRUE(angle["capability"]["ppk"].is_number());
  // A lag |lag| <= 0.003 s: LSL = -USL.
  const json lag = Spc(std::string("station=L1-EOL-03&metric=lag.T_tb&") + kSpcDay).Json();
  EXPECT_EQ(lag["unit"], "s");
  EXPECT_EQ(lag["spec"]["lsl"], -0.003);
  EXPECT_EQ(lag["spec"]["usl"], 0.003);
  // An identified parameter, with its own unit and band.
  const json friction =
      Spc(std::string("station=L1-EOL-03&metric=parameters.lugre_worm.F_C&") + kSpcDay).Json();
  EXPECT_EQ(friction["spec"]["lsl"], 0.6);
  EXPECT_EQ(friction["spec"]["usl"], 1.6);
  EXPECT_TRUE(friction["unit"].is_string()) << friction["unit"];
  EXPECT_EQ(friction["n"].get<int>() + friction["skipped"]["not_identifiable"].get<int>(), 11);

  // The newest 4 only: truncated, still in time order.
  const json newest =
      Spc(std::string("station=L1-EOL-03&metric=rms.T_tb&limit=4&") + kSpcDay).Json();
  EXPECT_EQ(newest["n"], 4);
  EXPECT_EQ(newest["matched"], 11);
  EXPECT_EQ(newest["truncated"], true);
  EXPECT_EQ(newest["points"][0]["measurement_id"], answers[7]["id"]);
  EXPECT_EQ(newest["points"][3]["measurement_id"], answers[10]["id"]);

  // Western Electric rules; a baseline of the first 5 points.
  const json we = Spc(std::string("station=L1-EOL-03&metric=rms.T_tb&rules=western_electric&"
                                  "baseline=5&") +
                      kSpcDay)
                      .Json();
  EXPECT_EQ(we["rule_set"], "western_electric");
  EXPECT_EQ(we["rules"][3]["rule"], "WE4");
  EXPECT_EQ(we["chart"]["baseline"], 5);
  EXPECT_EQ(we["chart"]["from_points"], 5);

  // Version 2 with a wider rms band, active: two more units are checked against it; the chart
  // takes the newest version's limit and says the limits changed.
  std::ifstream in(std::string(EPSQC_SOURCE_DIR) + "/profiles/sp-eps-paper.json");
  json v2 = json::parse(in);
  v2["tests"]["pulse"]["bands"]["metrics"]["rms"]["T_tb"] = 0.009;
  ASSERT_EQ(Post(port(), "/api/v1/profiles/sp-eps-paper/versions", v2.dump(), engineer_).status,
            201);
  ASSERT_EQ(
      Post(port(), "/api/v1/profiles/sp-eps-paper/activate", R"({"version": 2})", engineer_).status,
      200);
  SubmitAt(GoodPulse(200), "EPS-SPC-V2-1", 20);
  SubmitAt(GoodPulse(201), "EPS-SPC-V2-2", 21);
  const json changed = Spc(std::string("station=L1-EOL-03&metric=rms.T_tb&") + kSpcDay).Json();
  EXPECT_EQ(changed["n"], 13);
  EXPECT_EQ(changed["spec"]["usl"], 0.009);
  EXPECT_EQ(changed["spec"]["limits_changed"], true);
  ASSERT_EQ(changed["spec"]["versions"].size(), 2u);
  EXPECT_EQ(changed["spec"]["versions"][0]["usl"], 0.0075);
  EXPECT_EQ(changed["spec"]["versions"][0]["points"], 11);
  EXPECT_EQ(changed["spec"]["versions"][1]["version"], 2);
  EXPECT_EQ(changed["spec"]["versions"][1]["first_index"], 11);
  // The theta_sw_final band did not change.
  EXPECT_EQ(Spc(std::string("station=L1-EOL-03&metric=theta_sw_final&") + kSpcDay)
                .Json()["spec"]["limits_changed"],
            false);
}

TEST_F(SpcServerTest, WithoutATestTheChartIsTheFirstTestOfThePlanOfTheStationsNewestResult) {
  // Four units, each with both tests of the paper's plan (pulse, then chirp).
  std::vector<std::int64_t> pulse_ids, chirp_ids;
  for (int i = 0; i < 4; ++i) {
    const std::string serial = "EPS-SPC-T" + std::to_string(i);
    const json pulse = SubmitAt(GoodPulse(300 + i), serial, 2 * i);
    const json chirp = SubmitAt(GoodChirp(400 + i), serial, 2 * i + 1);
    ASSERT_EQ(pulse["verdict"], "pass") << pulse.dump().substr(0, 400);
    ASSERT_EQ(chirp["verdict"], "pass") << chirp.dump().substr(0, 400);
    pulse_ids.push_back(pulse["id"]);
    chirp_ids.push_back(chirp["id"]);
  }
  const std::string day = kSpcDay;

  // The pickers: both tests, the plan and the default test.
  const json p = Get(port(), "/api/v1/spc/metrics?" + day, viewer_).Json();
  ASSERT_EQ(p["stations"].size(), 1u) << p;
  const json& st = p["stations"][0];
  ASSERT_EQ(st["tests"].size(), 2u) << st;
  EXPECT_EQ(st["default_test"], "pulse") << st;
  EXPECT_EQ(st["test_plan"]["profile"], "sp-eps-paper");
  EXPECT_EQ(st["test_plan"]["version"], 1);
  EXPECT_EQ(st["test_plan"]["tests"], json::parse(R"(["pulse", "chirp"])"));

  // No test: a chart of the plan's first test, said to be a default and why (no 422).
  const Reply by_default = Spc("station=L1-EOL-03&metric=rms.T_tb&" + day);
  ASSERT_EQ(by_default.status, 200) << by_default.body;
  const json d = by_default.Json();
  EXPECT_EQ(d["test"], "pulse");
  EXPECT_EQ(d["test_default"], true);
  ASSERT_TRUE(d["test_default_reason"].is_string()) << d["test_default_reason"];
  const std::string why = d["test_default_reason"];
  EXPECT_NE(why.find("first test of the test plan of sp-eps-paper v1"), std::string::npos) << why;
  EXPECT_EQ(d["test_plan"]["tests"], st["test_plan"]["tests"]);
  EXPECT_EQ(d["n"], 4);
  EXPECT_EQ(PointIds(d), pulse_ids);
  EXPECT_EQ(d["spec"]["source"], "tests.pulse.bands.metrics.rms.T_tb");
  EXPECT_EQ(d["tests_available"], json::parse(R"(["chirp", "pulse"])"));

  // The same test chosen explicitly: the same chart, not a default.
  const json pulse = Spc("station=L1-EOL-03&metric=rms.T_tb&test=pulse&" + day).Json();
  EXPECT_EQ(pulse["test"], "pulse");
  EXPECT_EQ(pulse["test_default"], false);
  EXPECT_TRUE(pulse["test_default_reason"].is_null());
  EXPECT_EQ(PointIds(pulse), pulse_ids);
  EXPECT_EQ(pulse["chart"], d["chart"]);
  // The other test chosen: its own results and band.
  const Reply chirp_reply = Spc("station=L1-EOL-03&metric=rms.T_tb&test=chirp&" + day);
  ASSERT_EQ(chirp_reply.status, 200) << chirp_reply.body;
  const json chirp = chirp_reply.Json();
  EXPECT_EQ(chirp["test"], "chirp");
  EXPECT_EQ(chirp["test_default"], false);
  EXPECT_EQ(chirp["n"], 4);
  EXPECT_EQ(PointIds(chirp), chirp_ids);
  EXPECT_EQ(chirp["spec"]["source"], "tests.chirp.bands.metrics.rms.T_tb");
  EXPECT_NE(chirp["points"][0]["value"], d["points"][0]["value"]);

  // Every test carries T_tb_peak, only chirp's bands limit it: the default (pulse) charts it
  // without limits, the chart of chirp with chirp's band.
  const json peak = Spc("station=L1-EOL-03&metric=T_tb_peak&" + day).Json();
  EXPECT_EQ(peak["test"], "pulse");
  EXPECT_EQ(peak["test_default"], true);
  EXPECT_TRUE(peak["spec"]["source"].is_null()) << peak["spec"];
  const json chirp_peak = Spc("station=L1-EOL-03&metric=T_tb_peak&test=chirp&" + day).Json();
  EXPECT_EQ(chirp_peak["spec"]["source"], "tests.chirp.bands.metrics.T_tb_peak");
  EXPECT_EQ(chirp_peak["spec"]["lsl"], 1.75);
  EXPECT_EQ(PointIds(chirp_peak), chirp_ids);
  // A metric the chosen test does not carry: 422 naming what it has; a test the station did not
  // run in the period: an empty chart that says which tests it ran.
  const Reply no_metric = Spc("station=L1-EOL-03&metric=rms.T_xx&test=chirp&" + day);
  ExpectSpcError(no_metric, 422, "unknown_metric", "metric");
  EXPECT_NE(no_metric.Json()["error"]["message"].get<std::string>().find("in test 'chirp'"),
            std::string::npos);
  const json other = Spc("station=L1-EOL-03&metric=rms.T_tb&test=step&" + day).Json();
  EXPECT_EQ(other["n"], 0);
  EXPECT_NE(other["reason"].get<std::string>().find("its tests in the period: chirp, pulse"),
            std::string::npos)
      << other["reason"];

  // Version 2 runs chirp first; once the station's newest result was checked against it, the
  // default follows its plan.
  std::ifstream in(std::string(EPSQC_SOURCE_DIR) + "/profiles/sp-eps-paper.json");
  json v2 = json::parse(in);
  v2["test_plan"] = json::array({"chirp", "pulse"});
  ASSERT_EQ(Post(port(), "/api/v1/profiles/sp-eps-paper/versions", v2.dump(), engineer_).status,
            201);
  ASSERT_EQ(
      Post(port(), "/api/v1/profiles/sp-eps-paper/activate", R"({"version": 2})", engineer_).status,
      200);
  chirp_ids.push_back(SubmitAt(GoodChirp(410), "EPS-SPC-T9", 30)["id"]);
  const json v2_default = Spc("station=L1-EOL-03&metric=rms.T_tb&" + day).Json();
  EXPECT_EQ(v2_default["test"], "chirp");
  EXPECT_EQ(v2_default["test_default"], true);
  EXPECT_NE(v2_default["test_default_reason"].get<std::string>().find("sp-eps-paper v2"),
            std::string::npos)
      << v2_default["test_default_reason"];
  EXPECT_EQ(PointIds(v2_default), chirp_ids);
  const json p2 = Get(port(), "/api/v1/spc/metrics?" + day, viewer_).Json();
  EXPECT_EQ(p2["stations"][0]["default_test"], "chirp");
  EXPECT_EQ(p2["stations"][0]["test_plan"]["version"], 2);
}

TEST_F(SpcServerTest, EveryBadQueryGetsItsStatusCodeAndField) {
  SubmitAt(GoodPulse(100), "EPS-SPC-E1", 0);
  SubmitAt(GoodPulse(101), "EPS-SPC-E2", 1);
  const std::string day = kSpcDay;
  ASSERT_EQ(Spc("station=L1-EOL-03&metric=rms.T_tb&" + day).status, 200);

  EXPECT_EQ(Get(port(), "/api/v1/spc?station=L1-EOL-03&metric=rms.T_tb&" + day).status, 401);
  EXPECT_EQ(Get(port(), "/api/v1/spc/metrics?" + day).status, 401);
  ExpectSpcError(Spc("metric=rms.T_tb&" + day), 400, "missing_parameter", "station");
  ExpectSpcError(Spc("station=L1-EOL-03&" + day), 400, "missing_parameter", "metric");
  // Not a metric name at all, and a name the station's results do not carry.
  ExpectSpcError(Spc("station=L1-EOL-03&metric=envelope.T_tb&" + day), 400, "bad_parameter",
                 "metric");
  ExpectSpcError(Spc("station=L1-EOL-03&metric=rms.&" + day), 400, "bad_parameter", "metric");
  ExpectSpcError(Spc("station=L1-EOL-03&metric=rms.T_tb%22%29&" + day), 400, "bad_parameter",
                 "metric");
  ExpectSpcError(Spc("station=L1-EOL-03&metric=" + std::string(200, 'x') + "&" + day), 400,
                 "bad_parameter", "metric");
  const Reply unknown_metric = Spc("station=L1-EOL-03&metric=rms.T_xx&" + day);
  ExpectSpcError(unknown_metric, 422, "unknown_metric", "metric");
  EXPECT_NE(unknown_metric.Json()["error"]["message"].get<std::string>().find("rms.T_tb"),
            std::string::npos);
  ExpectSpcError(Spc("station=L9-NOPE&metric=rms.T_tb&" + day), 422, "unknown_station", "station");
  ExpectSpcError(Spc("station=L1-EOL-03&metric=rms.T_tb&test=chirp%27--&" + day + "&limit=0"), 400,
                 "bad_parameter", "limit");
  // The period.
  ExpectSpcError(Spc("station=L1-EOL-03&metric=rms.T_tb&from=2026-12-15T00:00:00Z&"
                     "to=2026-12-14T00:00:00Z"),
                 422, "invalid_period", "from");
  ExpectSpcError(Spc("station=L1-EOL-03&metric=rms.T_tb&from=2026-09-01T00:00:00Z&"
                     "to=2026-12-15T00:00:00Z"),
                 422, "invalid_period", "from");
  ExpectSpcError(Spc("station=L1-EOL-03&metric=rms.T_tb&from=2026-12-14&to=2026-12-15T00:00:00Z"),
                 400, "bad_parameter", "from");
  ExpectSpcError(
      Get(port(), "/api/v1/spc/metrics?from=2026-12-15T00:00:00Z&to=2026-12-14T00:00:00Z", viewer_),
      422, "invalid_period", "from");
  // Bounds of the other parameters.
  ExpectSpcError(Spc("station=L1-EOL-03&metric=rms.T_tb&limit=5001&" + day), 400, "bad_parameter",
                 "limit");
  ExpectSpcError(Spc("station=L1-EOL-03&metric=rms.T_tb&rules=shewhart&" + day), 400,
                 "bad_parameter", "rules");
  ExpectSpcError(Spc("station=L1-EOL-03&metric=rms.T_tb&baseline=1&" + day), 400, "bad_parameter",
                 "baseline");
  ExpectSpcError(Spc("station=L1-EOL-03&metric=rms.T_tb&baseline=3&" + day), 422,
                 "invalid_baseline", "baseline");

  // A known station in a quiet period: 200, no points, and why.
  const Reply quiet =
      Spc("station=L1-EOL-03&metric=rms.T_tb&from=2026-12-10T00:00:00Z&to=2026-12-11T00:00:00Z");
  ASSERT_EQ(quiet.status, 200) << quiet.body;
  EXPECT_EQ(quiet.Json()["n"], 0);
  EXPECT_TRUE(quiet.Json()["reason"].is_string());
  EXPECT_TRUE(quiet.Json()["chart"]["individuals"].is_null());
  EXPECT_TRUE(quiet.Json()["capability"]["cpk"].is_null());
  // One point: no limits, no capability, said so; never inf or NaN.
  const Reply one = Spc("station=L1-EOL-03&metric=rms.T_tb&limit=1&" + day);
  ASSERT_EQ(one.status, 200) << one.body;
  EXPECT_EQ(one.Json()["n"], 1);
  EXPECT_TRUE(one.Json()["chart"]["reason"].is_string());
  EXPECT_TRUE(one.Json()["capability"]["cpk"].is_null());
  EXPECT_EQ(one.body.find("inf"), std::string::npos);
  EXPECT_EQ(one.body.find("nan"), std::string::npos);
}

}  // namespace
}  // namespace epsqc::testing
