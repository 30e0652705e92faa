// The daemon as a line station, an engineer and an operator meet it: `epsqc serve` started as a
// real process on 127.0.0.1 with a temporary SQLite file, spoken to over real HTTP (Beast).

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <iostream>
#include <sstream>

#include "core/model/profile.hpp"
#include "tests/support/daemon_util.hpp"
#include "tests/support/lab_util.hpp"
#include "tests/support/station_util.hpp"

namespace epsqc::testing {
namespace {

using nlohmann::json;

class ServerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    daemon_ = std::make_unique<Daemon>(dir_.path());
    ASSERT_GT(daemon_->port(), 0);
    station_ = daemon_->Token("station", "st-l1-03", "L1-EOL-03");
    viewer_ = daemon_->Token("viewer", "lead");
    engineer_ = daemon_->Token("engineer", "eng");
    admin_ = daemon_->Token("admin", "root");
  }
  int port() const { return daemon_->port(); }
  Reply Submit(const json& body, const std::string& token = "") {
    return Post(port(), "/api/v1/measurements", body.dump(), token.empty() ? station_ : token);
  }
  int CountMeasurements(const std::string& serial) {
    const Reply r = Get(port(), "/api/v1/measurements?serial=" + serial, viewer_);
    EXPECT_EQ(r.status, 200) << r.body;
    return r.Json()["count"];
  }

  TempDir dir_{"epsqc_server"};
  std::unique_ptr<Daemon> daemon_;
  std::string station_, viewer_, engineer_, admin_;
};

// ---------------------------------------------------------------------------------------------
// Station submissions

TEST_F(ServerTest, HealthzAnswersWithoutATokenOnceReady) {
  const Reply r = Get(port(), "/healthz");
  ASSERT_EQ(r.status, 200) << r.body;
  EXPECT_EQ(r.Json()["status"], "ok");
  EXPECT_EQ(r.Json()["active_profiles"][0]["profile"], "sp-eps-paper");
}

TEST_F(ServerTest, AGoodUnitPassesAndADefectiveOneFailsSayingWhatIsWrong) {
  const Reply good = Submit(SubmissionJson(GoodPulse(), "EPS-GOOD-1"));
  ASSERT_EQ(good.status, 201) << good.body;
  const json g = good.Json();
  EXPECT_EQ(g["verdict"], "pass") << good.body;
  EXPECT_TRUE(g["violations"].empty());
  EXPECT_GT(g["id"].get<int>(), 0);
  EXPECT_EQ(g["attempt"], 1);
  EXPECT_EQ(g["line"], "L1");
  EXPECT_EQ(good.Header("Location"), "/api/v1/measurements/" + std::to_string(g["id"].get<int>()));

  const Reply bad = Submit(SubmissionJson(DoubleWormFrictionPulse(), "EPS-BAD-1"));
  ASSERT_EQ(bad.status, 201) << bad.body;
  const json b = bad.Json();
  EXPECT_EQ(b["verdict"], "fail");
  ASSERT_FALSE(b["violations"].empty());
  bool names_friction = false;
  for (const json& v : b["violations"]) {
    EXPECT_TRUE(v.contains("value") && v.contains("limit") && v.contains("t_from") &&
                v.contains("t_to") && v.contains("message"))
        << v;
    if (v["kind"] == "parameter" && v["name"] == "lugre_worm.F_C") {
      names_friction = true;
      EXPECT_NE(v["message"].get<std::string>().find("x nominal"), std::string::npos) << v;
    }
  }
  EXPECT_TRUE(names_friction) << bad.body;

  const Reply rack = Submit(SubmissionJson(RackFrictionPulse(), "EPS-BAD-2"));
  ASSERT_EQ(rack.status, 201) << rack.body;
  EXPECT_EQ(rack.Json()["verdict"], "fail");

  // Stored with the result: the measurement reads back with the first answer.
  const Reply stored = Get(
      port(), "/api/v1/measurements/" + std::to_string(g["id"].get<int>()) + "?trace=1", viewer_);
  ASSERT_EQ(stored.status, 200) << stored.body;
  EXPECT_EQ(stored.Json()["result"], g);
  EXPECT_EQ(stored.Json()["channels"]["T_tb"].get<std::vector<double>>(),
            GoodPulse().channel("T_tb"));
}

// A failed unit's answer names its probable cause (the search runs on the daemon's worker
// pool, off the I/O threads), and the stored result returns it. The daemon gets a generous
// budget so that a loaded test machine gives the complete search's answer.
TEST(ServerCauses, AFailedUnitsAnswerAndItsStoredResultCarryItsProbableCauses) {
  TempDir dir("epsqc_server_causes");
  Daemon daemon(dir.path(), {"--cause-budget", "60", "--workers", "2"});
  ASSERT_GT(daemon.port(), 0);
  const std::string station = daemon.Token("station", "st-l1-03", "L1-EOL-03");
  const std::string viewer = daemon.Token("viewer", "lead");
  auto submit = [&](const Trace& t, const std::string& serial) {
    return Post(daemon.port(), "/api/v1/measurements", SubmissionJson(t, serial).dump(), station);
  };
  const Reply rack = submit(RackFrictionPulse(), "EPS-CAUSE-1");
  ASSERT_EQ(rack.status, 201) << rack.body;
  const json r = rack.Json();
  ASSERT_EQ(r["verdict"], "fail");
  ASSERT_TRUE(r["probable_causes"].is_array() && !r["probable_causes"].empty()) << rack.body;
  const json& top = r["probable_causes"][0];
  EXPECT_EQ(top["kind"], "effect") << top;
  EXPECT_EQ(top["effect"], "rack_coulomb") << top;
  EXPECT_NEAR(top["params"]["F"].get<double>(), 40.0, 12.0) << top;
  EXPECT_EQ(top["units"]["F"], "N");
  EXPECT_EQ(top["physics"], "rack friction") << top;
  EXPECT_GT(top["explained"].get<double>(), 0.9);
  EXPECT_EQ(r["message"].get<std::string>().rfind("probable cause: rack friction", 0), 0u)
      << r["message"];
  EXPECT_EQ(r["probable_cause_search"]["partial"], false) << r["probable_cause_search"];

  // GET returns the stored answer, causes included, verbatim.
  const Reply stored =
      Get(daemon.port(), "/api/v1/measurements/" + std::to_string(r["id"].get<int>()), viewer);
  ASSERT_EQ(stored.status, 200) << stored.body;
  EXPECT_EQ(stored.Json()["result"]["probable_causes"], r["probable_causes"]);
  EXPECT_EQ(stored.Json()["result"], r);

  // A passing unit carries an empty list and was not searched.
  const Reply good = submit(GoodPulse(), "EPS-CAUSE-2");
  ASSERT_EQ(good.status, 201) << good.body;
  EXPECT_EQ(good.Json()["probable_causes"], json::array());
  EXPECT_FALSE(good.Json().contains("probable_cause_search"));

  // The search is counted in the metrics.
  const Reply metrics = Get(daemon.port(), "/metrics", viewer);
  ASSERT_EQ(metrics.status, 200);
  EXPECT_NE(metrics.body.find("epsqc_cause_search_seconds_count 1"), std::string::npos)
      << metrics.body.substr(0, 2000);
}

TEST_F(ServerTest, ACsvTraceGetsTheSameVerdictAsItsJson) {
  const Reply csv = Post(port(), "/api/v1/measurements",
                         SubmissionCsv(DoubleWormFrictionPulse(), "EPS-CSV"), station_, "text/csv");
  ASSERT_EQ(csv.status, 201) << csv.body;
  const Reply js = Submit(SubmissionJson(DoubleWormFrictionPulse(), "EPS-JSON"));
  ASSERT_EQ(js.status, 201);
  EXPECT_EQ(csv.Json()["verdict"], js.Json()["verdict"]);
  EXPECT_EQ(csv.Json()["violations"].size(), js.Json()["violations"].size());
  EXPECT_EQ(csv.Json()["measured_at"], "2026-12-14T07:13:00.000Z");
}

TEST_F(ServerTest, ARetryWithTheSameKeyGetsTheFirstAnswerAndStoresNothing) {
  const json body = SubmissionJson(GoodPulse(), "EPS-RETRY", "L1-EOL-03", "key-0001");
  const Reply first = Submit(body);
  ASSERT_EQ(first.status, 201) << first.body;
  const Reply again = Submit(body);
  EXPECT_EQ(again.status, 200) << again.body;
  EXPECT_EQ(again.Json(), first.Json());
  EXPECT_EQ(CountMeasurements("EPS-RETRY"), 1);

  // The same key for another trace is a station bug: 409, nothing stored.
  const Reply conflict =
      Submit(SubmissionJson(RackFrictionPulse(), "EPS-RETRY", "L1-EOL-03", "key-0001"));
  EXPECT_EQ(conflict.status, 409) << conflict.body;
  EXPECT_EQ(conflict.ErrorCode(), "idempotency_conflict");
  EXPECT_EQ(conflict.Json()["error"]["field"], "idempotency_key");
  EXPECT_EQ(CountMeasurements("EPS-RETRY"), 1);
}

TEST_F(ServerTest, RetestsOfASerialAreKeptAndCounted) {
  ASSERT_EQ(Submit(SubmissionJson(RackFrictionPulse(), "EPS-RT")).Json()["verdict"], "fail");
  const Reply second = Submit(SubmissionJson(GoodPulse(), "EPS-RT"));
  ASSERT_EQ(second.status, 201);
  EXPECT_EQ(second.Json()["attempt"], 2);
  EXPECT_EQ(second.Json()["retest"], true);
  const Reply unit = Get(port(), "/api/v1/units/EPS-RT", viewer_);
  ASSERT_EQ(unit.status, 200) << unit.body;
  EXPECT_EQ(unit.Json()["tests"]["pulse"]["attempts"], 2);
  EXPECT_EQ(unit.Json()["tests"]["pulse"]["last"]["verdict"], "pass");
  EXPECT_EQ(unit.Json()["measurements"].size(), 2u);
}

TEST_F(ServerTest, ATorqueThatIsNotTheExcitationIsAnInvalidRunNotAFailedUnit) {
  Trace wrong = GoodPulse();
  for (double& v : wrong.channel("T_in")) v *= 2;
  const Reply r = Submit(SubmissionJson(wrong, "EPS-MISMATCH"));
  ASSERT_EQ(r.status, 201) << r.body;
  EXPECT_EQ(r.Json()["verdict"], "invalid");
  EXPECT_EQ(r.Json()["reason"], "input_mismatch");
}

// ---------------------------------------------------------------------------------------------
// Bad input: a clear error, nothing stored, the daemon keeps serving

TEST_F(ServerTest, EveryKindOfBadInputGetsItsStatusAndChangesNothing) {
  ASSERT_EQ(Submit(SubmissionJson(GoodPulse(), "EPS-KEEP")).status, 201);
  const json good = SubmissionJson(GoodPulse(), "EPS-X");
  struct Case {
    std::string name;
    std::string body;
    std::string type;
    std::string token;
    int status;
    std::string field;
  };
  auto with = [&](auto change) {
    json j = good;
    change(j);
    return j.dump();
  };
  std::string nan_body = good.dump();
  {
    // A bare NaN as many JSON writers emit it.
    json j = good;
    j["channels"]["T_tb"][17] = 123456.0;
    nan_body = j.dump();
    const auto pos = nan_body.find("123456.0");
    ASSERT_NE(pos, std::string::npos);
    nan_body.replace(pos, 8, "NaN");
  }
  std::string csv_nan = SubmissionCsv(GoodPulse(), "EPS-X");
  {
    const auto line = csv_nan.find('\n', csv_nan.find("t[s]") + 1);
    const auto end = csv_nan.find('\n', line + 1);
    const std::string row = csv_nan.substr(line + 1, end - line - 1);
    csv_nan.replace(line + 1, end - line - 1, row.substr(0, row.rfind(',')) + ",nan");
  }
  const std::vector<Case> cases = {
      {"malformed JSON", "{\"serial\": ", "application/json", station_, 400, "body"},
      {"no token", good.dump(), "application/json", "-", 401, "Authorization"},
      {"unknown token", good.dump(), "application/json", "0123456789abcdef", 401, "Authorization"},
      {"viewer may not submit", good.dump(), "application/json", viewer_, 403, ""},
      {"another station's token", with([](json& j) { j["station"] = "L2-EOL-01"; }),
       "application/json", station_, 403, "station"},
      {"unknown profile", with([](json& j) { j["profile"] = "no-such"; }), "application/json",
       station_, 404, "profile"},
      {"unknown test", with([](json& j) { j["test"] = "sine"; }), "application/json", station_, 404,
       "test"},
      {"text/plain", good.dump(), "text/plain", station_, 415, "Content-Type"},
      {"NaN sample", nan_body, "application/json", station_, 422, "channels.T_tb[17]"},
      {"null sample", with([](json& j) { j["channels"]["T_tb"][5] = nullptr; }), "application/json",
       station_, 422, "channels.T_tb[5]"},
      {"NaN in CSV", csv_nan, "text/csv", station_, 422, ""},
      {"ragged channels", with([](json& j) { j["channels"]["theta_sw"].erase(10); }),
       "application/json", station_, 422, "channels.theta_sw"},
      {"t not increasing", with([](json& j) { j["channels"]["t"][100] = 0.05; }),
       "application/json", station_, 422, "channels.t[100]"},
      {"too short", with([](json& j) {
         for (auto& [name, samples] : j["channels"].items())
           samples.erase(samples.begin() + 50, samples.end());
       }),
       "application/json", station_, 422, ""},
      {"wrong unit", with([](json& j) {
         j["units"] = {{"theta_sw", "mm"}};
       }),
       "application/json", station_, 422, "units.theta_sw"},
      {"missing serial", with([](json& j) { j.erase("serial"); }), "application/json", station_,
       422, "serial"},
      {"bad time", with([](json& j) { j["measured_at"] = "14.12.2026 07:12"; }), "application/json",
       station_, 422, "measured_at"},
  };
  for (const Case& c : cases) {
    const Reply r =
        Post(port(), "/api/v1/measurements", c.body, c.token == "-" ? "" : c.token, c.type);
    EXPECT_EQ(r.status, c.status) << c.name << ": " << r.body;
    const json j = r.Json();
    ASSERT_TRUE(j.contains("error")) << c.name << ": " << r.body;
    EXPECT_FALSE(j["error"]["code"].get<std::string>().empty()) << c.name;
    EXPECT_FALSE(j["error"]["message"].get<std::string>().empty()) << c.name;
    if (!c.field.empty()) {
      EXPECT_EQ(j["error"]["field"], c.field) << c.name << ": " << r.body;
    }
  }
  // The conflicting idempotency key (409) has its own test; nothing of the above was stored.
  EXPECT_EQ(CountMeasurements("EPS-X"), 0);
  EXPECT_EQ(CountMeasurements("EPS-KEEP"), 1);
  EXPECT_EQ(Get(port(), "/healthz").status, 200);
  EXPECT_EQ(Send(port(), {"DELETE", "/api/v1/measurements", "", "", station_, {}}).status, 405);
  EXPECT_EQ(Get(port(), "/api/v1/nothing-here", viewer_).status, 404);
}

TEST(ServerLimits, ABodyOverTheLimitIs413AndTheDaemonKeepsServing) {
  TempDir dir("epsqc_server");
  Daemon daemon(dir.path(), {"--body-limit", "65536"});
  const std::string token = daemon.Token("station", "s", "L1-EOL-03");
  const Reply r = Post(daemon.port(), "/api/v1/measurements",
                       SubmissionJson(GoodPulse(), "EPS-BIG").dump(), token);
  EXPECT_EQ(r.status, 413) << r.body;
  EXPECT_EQ(r.ErrorCode(), "body_too_large");
  EXPECT_EQ(Get(daemon.port(), "/healthz").status, 200);
  EXPECT_EQ(daemon.Stop(), 0);
}

TEST(ServerLimits, AConnectionThatSendsNothingIsClosedAfterTheReadTimeout) {
  TempDir dir("epsqc_server");
  Daemon daemon(dir.path(), {"--read-timeout", "0.5"});
  Connection silent(daemon.port());
  EXPECT_TRUE(silent.ClosedByServer(std::chrono::seconds(20)));
  // A half-sent request is dropped the same way; the daemon serves the next client.
  Connection half(daemon.port());
  half.WriteRaw(std::string("POST /api/v1/measurements HTTP/1.1\r\nHost: x\r\n"));
  EXPECT_TRUE(half.ClosedByServer(std::chrono::seconds(20)));
  EXPECT_EQ(Get(daemon.port(), "/healthz").status, 200);
  EXPECT_EQ(daemon.Stop(), 0);
}

TEST(ServerConfig, AConfigFileSetsTheListenAddressAndABadOneStopsTheStartWithItsField) {
  TempDir dir("epsqc_server");
  std::ofstream(dir / "good.json") << R"({"body_limit": 65536, "time_zone": "Europe/Berlin"})";
  Daemon daemon(dir.path(), {"--config", (dir / "good.json").string()});
  const std::string token = daemon.Token("station", "s", "L1-EOL-03");
  EXPECT_EQ(Post(daemon.port(), "/api/v1/measurements", SubmissionJson(GoodPulse(), "EPS-C").dump(),
                 token)
                .status,
            413);
  const std::string viewer = daemon.Token("viewer", "v");
  const Reply report = Get(daemon.port(), "/api/v1/reports/shift?date=2026-03-29&shift=C", viewer);
  ASSERT_EQ(report.status, 200) << report.body;
  EXPECT_EQ(report.Json()["time_zone"], "Europe/Berlin");
  EXPECT_EQ(daemon.Stop(), 0);

  std::ofstream(dir / "bad.json") << R"({"listen": "127.0.0.1:0", "bodylimit": 1})";
  const RunResult bad = RunProgram(
      dir.path(), EPSQC_BINARY,
      {"serve", "--db", (dir / "x.db").string(), "--config", (dir / "bad.json").string()});
  EXPECT_EQ(bad.exit_code, 2);
  EXPECT_NE(bad.err.find("bodylimit"), std::string::npos) << bad.err;
  std::ofstream(dir / "zone.json") << R"({"listen": "127.0.0.1:0", "time_zone": "Mars/Olympus"})";
  const RunResult zone = RunProgram(
      dir.path(), EPSQC_BINARY,
      {"serve", "--db", (dir / "y.db").string(), "--config", (dir / "zone.json").string()});
  EXPECT_EQ(zone.exit_code, 2);
  EXPECT_NE(zone.err.find("time_zone"), std::string::npos) << zone.err;
}

// ---------------------------------------------------------------------------------------------
// Access: every route x every role

TEST_F(ServerTest, EveryRouteAnswersEveryRoleAsItsRoleRequires) {
  // A measurement exists so the paths with ids name real things.
  ASSERT_EQ(Submit(SubmissionJson(GoodPulse(), "EPS-ROLE")).status, 201);
  const Reply reply = Get(port(), "/api/v1");
  ASSERT_EQ(reply.status, 200);
  const json routes = reply.Json()["routes"];
  const std::map<std::string, int> rank = {
      {"none", -1}, {"viewer", 0}, {"station", 1}, {"engineer", 2}, {"admin", 3}};
  const std::vector<std::pair<std::string, std::string>> callers = {{"none", ""},
                                                                    {"viewer", viewer_},
                                                                    {"station", station_},
                                                                    {"engineer", engineer_},
                                                                    {"admin", admin_}};
  int checked = 0;
  for (const json& route : routes) {
    std::string path = route["path"];
    for (const auto& [from, to] :
         std::vector<std::pair<std::string, std::string>>{{"{name}", "sp-eps-paper"},
                                                          {"{version}", "1"},
                                                          {"{id}", "1"},
                                                          {"{serial}", "EPS-ROLE"}}) {
      if (auto p = path.find(from); p != std::string::npos) path.replace(p, from.size(), to);
    }
    const std::string needed = route["role"];
    for (const auto& [who, token] : callers) {
      RequestSpec spec;
      spec.method = route["method"].get<std::string>();
      spec.target = path;
      spec.token = token;
      // An empty object: a handler that runs answers 4xx for it, never 401/403.
      if (spec.method == "POST") spec.body = "{}";
      if (path == "/login" && spec.method == "POST") {
        // The log-in form carries the token in its body, and answers 303 or 401 by it.
        spec.content_type = "application/x-www-form-urlencoded";
        spec.body = "token=" + token;
        spec.token.clear();
        EXPECT_EQ(Send(port(), spec).status, who == "none" ? 401 : 303) << "POST /login as " << who;
        ++checked;
        continue;
      }
      if (path == "/api/v1/tokens/1" || (path == "/api/v1/tokens" && spec.method == "POST")) {
        continue;  // would revoke or mint tokens this test uses; covered by TokensOverHttp
      }
      const Reply r = Send(port(), spec);
      const std::string what = route["method"].get<std::string>() + " " + path + " as " + who;
      EXPECT_LT(r.status, 500) << what << ": " << r.body;
      if (needed == "none") {
        EXPECT_NE(r.status, 401) << what;
        EXPECT_NE(r.status, 403) << what;
      } else if (who == "none") {
        EXPECT_EQ(r.status, 401) << what;
      } else if (rank.at(who) < rank.at(needed)) {
        EXPECT_EQ(r.status, 403) << what << ": " << r.body;
      } else {
        EXPECT_NE(r.status, 401) << what << ": " << r.body;
        EXPECT_NE(r.status, 403) << what << ": " << r.body;
      }
      ++checked;
    }
  }
  EXPECT_GE(checked, 5 * 22);
}

TEST_F(ServerTest, TokensOverHttpAreAdminOnlyAndRevocationTakesEffect) {
  const Reply made =
      Post(port(), "/api/v1/tokens",
           json{{"name", "st-l2"}, {"role", "station"}, {"station", "L2-EOL-01"}}.dump(), admin_);
  ASSERT_EQ(made.status, 201) << made.body;
  const std::string token = made.Json()["token"];
  EXPECT_EQ(Submit(SubmissionJson(GoodPulse(), "EPS-L2", "L2-EOL-01"), token).status, 201);
  EXPECT_EQ(Post(port(), "/api/v1/tokens", json{{"name", "x"}, {"role", "admin"}}.dump(), engineer_)
                .status,
            403);
  const Reply listed = Get(port(), "/api/v1/tokens", admin_);
  ASSERT_EQ(listed.status, 200);
  EXPECT_EQ(listed.body.find(token), std::string::npos) << "a token list never shows secrets";
  const int id = made.Json()["id"];
  EXPECT_EQ(
      Send(port(), {"DELETE", "/api/v1/tokens/" + std::to_string(id), "", "", admin_, {}}).status,
      200);
  EXPECT_EQ(Submit(SubmissionJson(GoodPulse(), "EPS-L2b", "L2-EOL-01"), token).status, 401);
}

// ---------------------------------------------------------------------------------------------
// Operations

TEST_F(ServerTest, MetricsCountRequestsVerdictsAndDatabaseTime) {
  ASSERT_EQ(Submit(SubmissionJson(GoodPulse(), "EPS-M1")).status, 201);
  ASSERT_EQ(Submit(SubmissionJson(RackFrictionPulse(), "EPS-M2")).status, 201);
  const Reply m = Get(port(), "/metrics");
  ASSERT_EQ(m.status, 200);
  EXPECT_NE(m.Header("Content-Type").find("text/plain"), std::string::npos);
  EXPECT_NE(m.body.find(
                "epsqc_http_requests_total{route=\"POST /api/v1/measurements\",status=\"201\"} 2"),
            std::string::npos)
      << m.body;
  EXPECT_NE(m.body.find("epsqc_verdicts_total{verdict=\"pass\"} 1"), std::string::npos);
  EXPECT_NE(m.body.find("epsqc_verdicts_total{verdict=\"fail\"} 1"), std::string::npos);
  EXPECT_NE(m.body.find("epsqc_http_request_duration_seconds_bucket{route=\"POST "
                        "/api/v1/measurements\",le=\"+Inf\"} 2"),
            std::string::npos);
  EXPECT_NE(m.body.find("epsqc_db_duration_seconds_count{operation=\"record_measurement\"} 2"),
            std::string::npos);
}

TEST_F(ServerTest, EveryRequestIsOneJsonLogLineWithoutTheToken) {
  ASSERT_EQ(Submit(SubmissionJson(GoodPulse(), "EPS-LOG")).status, 201);
  ASSERT_EQ(Get(port(), "/api/v1/profiles", "bad-token").status, 401);
  const std::string log = daemon_->Log();
  EXPECT_EQ(log.find(station_), std::string::npos);
  std::istringstream lines(log);
  std::string line;
  int requests = 0;
  bool saw_submission = false, saw_401 = false;
  while (std::getline(lines, line)) {
    const json j = json::parse(line, nullptr, false);
    ASSERT_TRUE(j.is_object()) << "not a JSON line: " << line;
    EXPECT_TRUE(j.contains("ts") && j.contains("level") && j.contains("event")) << line;
    if (j["event"] != "request") continue;
    ++requests;
    if (j["route"] == "POST /api/v1/measurements" && j["status"] == 201) {
      saw_submission = true;
      EXPECT_EQ(j["principal"], "st-l1-03");
      EXPECT_GT(j["ms"].get<double>(), 0);
    }
    if (j["status"] == 401) saw_401 = true;
  }
  EXPECT_TRUE(saw_submission);
  EXPECT_TRUE(saw_401);
  EXPECT_GE(requests, 2);
}

TEST_F(ServerTest, ARestartKeepsMeasurementsResultsProfilesAndTokens) {
  const Reply first =
      Submit(SubmissionJson(RackFrictionPulse(), "EPS-RESTART", "L1-EOL-03", "k-r1"));
  ASSERT_EQ(first.status, 201);
  const int id = first.Json()["id"];
  EXPECT_EQ(daemon_->Stop(), 0) << daemon_->Log();
  daemon_ = std::make_unique<Daemon>(dir_.path());
  const Reply stored = Get(port(), "/api/v1/measurements/" + std::to_string(id), viewer_);
  ASSERT_EQ(stored.status, 200) << stored.body;
  EXPECT_EQ(stored.Json()["result"], first.Json());
  // The retry after the restart is still recognised; the default profile was not seeded twice.
  const Reply again =
      Submit(SubmissionJson(RackFrictionPulse(), "EPS-RESTART", "L1-EOL-03", "k-r1"));
  EXPECT_EQ(again.status, 200);
  EXPECT_EQ(again.Json(), first.Json());
  const Reply profile = Get(port(), "/api/v1/profiles/sp-eps-paper", viewer_);
  EXPECT_EQ(profile.Json()["versions"].size(), 1u);
}

TEST_F(ServerTest, StopFinishesTheRequestInFlightAndClosesIdleConnections) {
  Connection idle(port());
  ASSERT_EQ(idle.Send({"GET", "/healthz", "", "", "", {}}).status, 200);

  // A submission whose body is still arriving when SIGTERM comes. Its header is surely read
  // before the signal (the daemon answered it with 100 Continue; a fixed sleep would not be
  // sure on a loaded machine), and the rest of its body is sent only once the stop has begun
  // (logged), so its answer is the one a stop gives: Connection: close.
  const std::string body = SubmissionJson(GoodPulse(), "EPS-INFLIGHT").dump();
  Connection busy(port());
  const std::string head =
      "POST /api/v1/measurements HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer " + station_ +
      "\r\nContent-Type: application/json\r\nExpect: 100-continue\r\nContent-Length: " +
      std::to_string(body.size()) + "\r\n\r\n";
  ASSERT_TRUE(busy.WriteRaw(head));
  std::string error;
  const std::optional<Reply> go_on = busy.ReadReply(std::chrono::seconds(60), &error);
  ASSERT_TRUE(go_on) << "no 100 Continue: " << error;
  ASSERT_EQ(go_on->status, 100);
  ASSERT_TRUE(busy.WriteRaw(body.substr(0, body.size() / 2)));
  const std::size_t log_at = daemon_->Log().size();
  ::kill(daemon_->pid(), SIGTERM);
  bool stopping = false;  // a liveness bound (60 s), not a timing check
  for (int i = 0; i < 3000 && !stopping; ++i) {
    stopping = daemon_->Log().find("\"event\":\"stopping\"", log_at) != std::string::npos;
    if (!stopping) std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  ASSERT_TRUE(stopping) << daemon_->Log();
  ASSERT_TRUE(busy.WriteRaw(body.substr(body.size() / 2)));
  const std::optional<Reply> res = busy.ReadReply(std::chrono::seconds(60), &error);
  ASSERT_TRUE(res) << "no answer to the submission in flight: " << error;
  EXPECT_EQ(res->status, 201) << res->body;
  EXPECT_FALSE(res->keep_alive);
  EXPECT_TRUE(idle.ClosedByServer(std::chrono::seconds(60)));
  EXPECT_EQ(daemon_->Stop(), 0) << daemon_->Log();

  daemon_ = std::make_unique<Daemon>(dir_.path());
  EXPECT_EQ(CountMeasurements("EPS-INFLIGHT"), 1);
}

TEST_F(ServerTest, KeepAliveServesManyRequestsOnOneConnection) {
  Connection c(port());
  for (int i = 0; i < 5; ++i) {
    const Reply r = c.Send({"POST",
                            "/api/v1/measurements",
                            SubmissionJson(GoodPulse(), "EPS-KA-" + std::to_string(i)).dump(),
                            "application/json",
                            station_,
                            {}});
    EXPECT_EQ(r.status, 201) << r.body;
  }
  EXPECT_EQ(CountMeasurements("EPS-KA-4"), 1);
}

// ---------------------------------------------------------------------------------------------
// Profiles

json ShippedDocument() {
  std::ifstream in(std::string(EPSQC_SOURCE_DIR) + "/profiles/sp-eps-paper.json");
  return json::parse(in);
}

TEST_F(ServerTest, ProfilesAreImportedVersionedExportedActivatedDiffedAndAudited) {
  json doc = ShippedDocument();
  doc["name"] = "variant-b";
  EXPECT_EQ(Post(port(), "/api/v1/profiles", doc.dump(), viewer_).status, 403);
  const Reply created = Post(port(), "/api/v1/profiles?comment=imported", doc.dump(), engineer_);
  ASSERT_EQ(created.status, 201) << created.body;
  EXPECT_EQ(created.Json()["version"]["version"], 1);
  EXPECT_EQ(Post(port(), "/api/v1/profiles", doc.dump(), engineer_).status, 409);

  // Export is the import.
  const Reply exported = Get(port(), "/api/v1/profiles/variant-b/versions/1", viewer_);
  ASSERT_EQ(exported.status, 200);
  EXPECT_EQ(exported.Json(), doc);

  // Version 2 with a stiffer torsion bar; not active until activated.
  json v2 = doc;
  v2["model"]["parameters"]["k_tb"] = 1.1 * doc["model"]["parameters"]["k_tb"].get<double>();
  const Reply added =
      Post(port(), "/api/v1/profiles/variant-b/versions?comment=stiffer", v2.dump(), engineer_);
  ASSERT_EQ(added.status, 201) << added.body;
  EXPECT_EQ(added.Json()["version"]["version"], 2);
  EXPECT_TRUE(
      Get(port(), "/api/v1/profiles/variant-b", viewer_).Json()["active_version"].is_null());
  EXPECT_EQ(Get(port(), "/api/v1/profiles/variant-b/active", viewer_).status, 404);
  // A station cannot submit against a profile without an active version.
  json sub = SubmissionJson(GoodPulse(), "EPS-VB");
  sub["profile"] = "variant-b";
  EXPECT_EQ(Submit(sub).status, 409);
  ASSERT_EQ(
      Post(port(), "/api/v1/profiles/variant-b/activate", R"({"version": 2})", engineer_).status,
      200);
  EXPECT_EQ(Get(port(), "/api/v1/profiles/variant-b/active", viewer_).Json(), v2);
  const Reply submitted = Submit(sub);
  ASSERT_EQ(submitted.status, 201) << submitted.body;
  EXPECT_EQ(submitted.Json()["profile_version"], 2);

  const Reply diff = Get(port(), "/api/v1/profiles/variant-b/diff?from=1&to=2", viewer_);
  ASSERT_EQ(diff.status, 200) << diff.body;
  ASSERT_EQ(diff.Json()["changes"].size(), 1u) << diff.body;
  EXPECT_EQ(diff.Json()["changes"][0]["path"], "/model/parameters/k_tb");

  const json audit = Get(port(), "/api/v1/profiles/variant-b/audit", viewer_).Json()["audit"];
  std::vector<std::string> actions;
  for (const json& e : audit) actions.push_back(e["action"]);
  EXPECT_EQ(actions, (std::vector<std::string>{"profile.create", "profile.version.add",
                                               "profile.version.add", "profile.activate"}));
  EXPECT_EQ(audit[0]["actor"], "eng");

  // Bad documents: named field, nothing stored.
  json broken = doc;
  broken["model"]["parameters"]["J_sw"] = -1;
  const Reply bad = Post(port(), "/api/v1/profiles/variant-b/versions", broken.dump(), engineer_);
  EXPECT_EQ(bad.status, 422) << bad.body;
  EXPECT_NE(bad.Json()["error"]["field"].get<std::string>().find("J_sw"), std::string::npos)
      << bad.body;
  EXPECT_EQ(Post(port(), "/api/v1/profiles/variant-b/versions", "{nope", engineer_).status, 400);
  EXPECT_EQ(Get(port(), "/api/v1/profiles/variant-b", viewer_).Json()["latest_version"], 2);
  EXPECT_EQ(Get(port(), "/api/v1/profiles/nope", viewer_).status, 404);
  EXPECT_EQ(Get(port(), "/api/v1/profiles/variant-b/versions/9", viewer_).status, 404);
}

TEST_F(ServerTest, ReevaluationTellsHowManyStoredUnitsADraftWouldFailAndChangesNothing) {
  for (std::uint64_t seed : {41, 42, 43}) {
    ASSERT_EQ(
        Submit(SubmissionJson(GoodPulse(seed), "EPS-RE-" + std::to_string(seed))).Json()["verdict"],
        "pass");
  }
  ASSERT_EQ(Submit(SubmissionJson(RackFrictionPulse(), "EPS-RE-BAD")).Json()["verdict"], "fail");
  // A draft with an RMS band on T_tb below the station noise (0.005 N*m): every unit fails it.
  json draft = ShippedDocument();
  draft["tests"]["pulse"]["bands"]["metrics"]["rms"]["T_tb"] = 0.001;
  const Reply added =
      Post(port(), "/api/v1/profiles/sp-eps-paper/versions?comment=tight", draft.dump(), engineer_);
  ASSERT_EQ(added.status, 201);
  // A background job: 202 and where to follow it.
  const Reply re = Post(
      port(), "/api/v1/profiles/sp-eps-paper/reevaluate",
      R"({"version": 2, "from": "2026-12-14T00:00:00Z", "to": "2026-12-15T00:00:00Z"})", engineer_);
  ASSERT_EQ(re.status, 202) << re.body;
  EXPECT_EQ(re.Json()["kind"], "reevaluate");
  EXPECT_EQ(re.Json()["measurements"], 4);
  EXPECT_EQ(re.Json()["draft"], 2);
  const std::string location = re.Header("Location");
  ASSERT_EQ(location, "/api/v1/lab/jobs/" + std::to_string(re.Json()["id"].get<int>()));
  const json done = AwaitJob(port(), location, engineer_);
  ASSERT_EQ(done["state"], "done") << done.dump();
  EXPECT_EQ(done["progress"], 1);
  EXPECT_EQ(done["progress_text"], "re-evaluated 4 of 4 measurements");
  const json& r = done["result"];
  EXPECT_EQ(r["measurements"], 4);
  EXPECT_EQ(r["stored"]["pass"], 3);
  EXPECT_EQ(r["stored"]["fail"], 1);
  EXPECT_EQ(r["with_draft"]["fail"], 4);
  EXPECT_EQ(r["changed"].size(), 3u);
  EXPECT_EQ(r["changed"][0]["draft"], "fail");
  EXPECT_GE(r["violations_by_band"]["metric:rms.T_tb"].get<int>(), 4);
  // Nothing to apply: a re-evaluation changes no model.
  EXPECT_EQ(Post(port(), location + "/apply", "{}", engineer_).ErrorCode(), "nothing_to_apply");
  // The same from a document not stored at all.
  const Reply doc = Post(port(), "/api/v1/profiles/sp-eps-paper/reevaluate",
                         json{{"document", draft}}.dump(), engineer_);
  ASSERT_EQ(doc.status, 202) << doc.body;
  EXPECT_TRUE(doc.Json()["profile_version"].is_null());
  EXPECT_EQ(doc.Json()["draft"], "document");
  const json from_doc = AwaitJob(port(), doc.Header("Location"), engineer_);
  ASSERT_EQ(from_doc["state"], "done") << from_doc.dump();
  EXPECT_EQ(from_doc["result"]["with_draft"], r["with_draft"]);
  // Nothing changed: version 1 is still active and the stored verdicts stand.
  EXPECT_EQ(Get(port(), "/api/v1/profiles/sp-eps-paper", viewer_).Json()["active_version"], 1);
  EXPECT_EQ(Get(port(), "/api/v1/measurements?serial=EPS-RE-41", viewer_)
                .Json()["measurements"][0]["verdict"],
            "pass");
  // Refused at once, before any job: an unknown version, a bad deadline, a bad filter.
  EXPECT_EQ(Post(port(), "/api/v1/profiles/sp-eps-paper/reevaluate", R"({"version": 7})", engineer_)
                .status,
            404);
  const Reply slow = Post(port(), "/api/v1/profiles/sp-eps-paper/reevaluate",
                          R"({"version": 2, "deadline": 601})", engineer_);
  EXPECT_EQ(slow.status, 422) << slow.body;
  EXPECT_EQ(slow.Json()["error"]["field"], "deadline");
  const Reply filter = Post(port(), "/api/v1/profiles/sp-eps-paper/reevaluate",
                            R"({"version": 2, "line": 5})", engineer_);
  EXPECT_EQ(filter.status, 422) << filter.body;
  EXPECT_EQ(filter.Json()["error"]["field"], "line");
}

TEST_F(ServerTest, TeachInDerivesBandsFromKnownGoodUnitsThatPassGoodAndFailDefectiveOnes) {
  // Ten good units with a little unit-to-unit spread in worm friction.
  std::vector<int> ids;
  const double fc = Paper().model.nominal()[Paper().model.ParameterIndex("lugre_worm.F_C")];
  for (int u = 0; u < 10; ++u) {
    const Model truth = WithParameter(Paper().model, "lugre_worm.F_C", fc * (0.98 + 0.004 * u));
    const Trace t = SyntheticMeasurement(Paper(), truth, "pulse", 500 + u).trace;
    const Reply r = Submit(SubmissionJson(t, "EPS-GOLD-" + std::to_string(u)));
    ASSERT_EQ(r.status, 201) << r.body;
    ids.push_back(r.Json()["id"]);
  }
  EXPECT_EQ(Post(port(), "/api/v1/profiles/sp-eps-paper/teach-in",
                 json{{"test", "pulse"}, {"measurement_ids", {ids[0], ids[1]}}}.dump(), engineer_)
                .status,
            422);  // too few units
  EXPECT_EQ(Post(port(), "/api/v1/profiles/sp-eps-paper/teach-in",
                 json{{"test", "pulse"}, {"measurement_ids", ids}}.dump(), viewer_)
                .status,
            403);
  const Reply taught =
      Post(port(), "/api/v1/profiles/sp-eps-paper/teach-in",
           json{{"test", "pulse"}, {"measurement_ids", ids}, {"activate", true}}.dump(), engineer_);
  ASSERT_EQ(taught.status, 201) << taught.body;
  EXPECT_EQ(taught.Json()["version"], 2);
  EXPECT_EQ(taught.Json()["units"], 10);
  const json bands = Get(port(), "/api/v1/profiles/sp-eps-paper/active", viewer_)
                         .Json()["tests"]["pulse"]["bands"];
  EXPECT_TRUE(bands["envelope"]["T_tb"].contains("windows")) << bands.dump().substr(0, 300);

  // Held-out units: a good one passes against version 2, defective ones fail.
  const Reply good = Submit(SubmissionJson(GoodPulse(77), "EPS-HELD-GOOD"));
  ASSERT_EQ(good.status, 201);
  EXPECT_EQ(good.Json()["profile_version"], 2);
  EXPECT_EQ(good.Json()["verdict"], "pass") << good.body;
  EXPECT_EQ(Submit(SubmissionJson(RackFrictionPulse(), "EPS-HELD-RACK")).Json()["verdict"], "fail");
  EXPECT_EQ(Submit(SubmissionJson(DoubleWormFrictionPulse(), "EPS-HELD-WORM")).Json()["verdict"],
            "fail");
}

// ---------------------------------------------------------------------------------------------
// The model lab over HTTP

json WaitForJob(int port, const std::string& token, int id) {
  return AwaitJob(port, "/api/v1/lab/jobs/" + std::to_string(id), token);
}

TEST_F(ServerTest, ALabFitRunsAsAJobAndApplyingItMakesAVersionWithItsHistory) {
  const Reply unit = Submit(SubmissionJson(DoubleWormFrictionPulse(), "EPS-LAB"));
  ASSERT_EQ(unit.status, 201);
  const int id = unit.Json()["id"];

  const Reply compare =
      Post(port(), "/api/v1/lab/jobs",
           json{{"kind", "compare"}, {"profile", "sp-eps-paper"}, {"measurement_ids", {id}}}.dump(),
           engineer_);
  ASSERT_EQ(compare.status, 202) << compare.body;
  const json compared = WaitForJob(port(), engineer_, compare.Json()["id"]);
  ASSERT_EQ(compared["state"], "done") << compared;
  EXPECT_EQ(compared["result"]["schema"], "epsqc.compare/1");

  const Reply fit = Post(port(), "/api/v1/lab/jobs",
                         json{{"kind", "fit"},
                              {"profile", "sp-eps-paper"},
                              {"serials", {"EPS-LAB"}},
                              {"free", {"lugre_worm.F_C"}}}
                             .dump(),
                         engineer_);
  ASSERT_EQ(fit.status, 202) << fit.body;
  EXPECT_EQ(fit.Header("Location"),
            "/api/v1/lab/jobs/" + std::to_string(fit.Json()["id"].get<int>()));
  const json done = WaitForJob(port(), engineer_, fit.Json()["id"]);
  ASSERT_EQ(done["state"], "done") << done;
  EXPECT_EQ(done["progress"], 1.0);
  const double nominal = Paper().model.nominal()[Paper().model.ParameterIndex("lugre_worm.F_C")];
  const json fitted = done["result"];
  ASSERT_TRUE(fitted["params"].contains("lugre_worm.F_C")) << fitted.dump().substr(0, 500);
  EXPECT_NEAR(fitted["params"]["lugre_worm.F_C"]["value"].get<double>() / nominal, 2.0, 0.1)
      << fitted["params"];

  const std::string apply_target =
      "/api/v1/lab/jobs/" + std::to_string(done["id"].get<int>()) + "/apply";
  EXPECT_EQ(Post(port(), apply_target, "{}", viewer_).status, 403);
  const Reply applied = Post(port(), apply_target, "{}", engineer_);
  ASSERT_EQ(applied.status, 201) << applied.body;
  EXPECT_EQ(applied.Json()["version"], 2);
  EXPECT_EQ(Post(port(), apply_target, "{}", engineer_).status, 409);
  const json v2 = Get(port(), "/api/v1/profiles/sp-eps-paper/versions/2", viewer_).Json();
  ASSERT_TRUE(v2.contains("history")) << v2.dump().substr(0, 300);
  EXPECT_EQ(v2["history"].size(), 2u);
  EXPECT_EQ(Get(port(), "/api/v1/profiles/sp-eps-paper", viewer_).Json()["active_version"], 1);

  // Bad lab requests: named fields.
  EXPECT_EQ(
      Post(port(), "/api/v1/lab/jobs", R"({"kind": "guess", "profile": "sp-eps-paper"})", engineer_)
          .status,
      422);
  EXPECT_EQ(Post(port(), "/api/v1/lab/jobs",
                 json{{"kind", "fit"},
                      {"profile", "sp-eps-paper"},
                      {"measurement_ids", {id}},
                      {"free", {"nope.x"}}}
                     .dump(),
                 engineer_)
                .status,
            422);
  EXPECT_EQ(
      Post(
          port(), "/api/v1/lab/jobs",
          json{{"kind", "compare"}, {"profile", "sp-eps-paper"}, {"measurement_ids", {999}}}.dump(),
          engineer_)
          .status,
      404);
  EXPECT_EQ(Get(port(), "/api/v1/lab/jobs/999", engineer_).status, 404);
}

// A diagnosis takes seconds in release and minutes under the sanitizers: release only (see
// tests/CMakeLists.txt).
TEST_F(ServerTest, ADiagnoseJobReportsProgressFindsTheMissingEffectAndAppliesIt) {
  const Model truth =
      WithEffect(Paper().model, {{"type", "column_coulomb"}, {"params", {{"T", 0.02}}}});
  std::vector<int> ids;
  for (const Measurement& m : SyntheticUnit(Paper(), truth, 900)) {
    const Reply r = Submit(SubmissionJson(m.trace, "EPS-DIAG"));
    ASSERT_EQ(r.status, 201) << r.body;
    ids.push_back(r.Json()["id"]);
  }
  // The deadline is bounded: no request can make a diagnosis hold the cores longer than 600 s.
  for (const json& bad : {json(0), json(-5), json(601), json("30")}) {
    const Reply refused = Post(port(), "/api/v1/lab/jobs",
                               json{{"kind", "diagnose"},
                                    {"profile", "sp-eps-paper"},
                                    {"serials", {"EPS-DIAG"}},
                                    {"deadline", bad}}
                                   .dump(),
                               engineer_);
    EXPECT_EQ(refused.status, 422) << bad.dump() << " " << refused.body;
    EXPECT_EQ(refused.Json()["error"]["field"], "deadline") << refused.body;
  }
  const Reply started = Post(port(), "/api/v1/lab/jobs",
                             json{{"kind", "diagnose"},
                                  {"profile", "sp-eps-paper"},
                                  {"serials", {"EPS-DIAG"}},
                                  {"deadline", 120}}
                                 .dump(),
                             engineer_);
  ASSERT_EQ(started.status, 202) << started.body;
  const int id = started.Json()["id"];
  bool saw_progress = false;
  json done;
  for (int i = 0; i < 12000; ++i) {
    done = Get(port(), "/api/v1/lab/jobs/" + std::to_string(id), engineer_).Json();
    if (done["state"] == "running" && done["progress"].get<double>() > 0 &&
        done["progress"].get<double>() < 1) {
      saw_progress = true;
      EXPECT_NE(done["progress_text"].get<std::string>().find("candidate"), std::string::npos);
    }
    if (done["state"] == "done" || done["state"] == "failed") break;
    std::this_thread::sleep_for(std::chrono::milliseconds(25));
  }
  ASSERT_EQ(done["state"], "done") << done.dump().substr(0, 500);
  EXPECT_TRUE(saw_progress);
  EXPECT_EQ(done["measurement_ids"].size(), 2u);
  const json& d = done["result"];
  EXPECT_EQ(d["verdict"], "explained") << d.dump().substr(0, 800);
  EXPECT_EQ(d["deadline_seconds"], 120);
  EXPECT_FALSE(d["partial"].get<bool>());
  EXPECT_EQ(d["candidates"][0]["effect"], "column_coulomb");
  const Reply applied = Post(port(), "/api/v1/lab/jobs/" + std::to_string(id) + "/apply",
                             R"({"activate": true})", engineer_);
  ASSERT_EQ(applied.status, 201) << applied.body;
  const json v2 = Get(port(), "/api/v1/profiles/sp-eps-paper/active", viewer_).Json();
  bool has_effect = false;
  for (const json& e : v2["model"]["effects"]) has_effect |= e["type"] == "column_coulomb";
  EXPECT_TRUE(has_effect);
  EXPECT_EQ(v2["history"].size(), 2u);
}

// RMS of measured - model over two series of equal length (the overlay test's own
// recomputation of the daemon's rms_before / rms_after).
double OverlayRms(const json& measured, const json& model) {
  EXPECT_EQ(measured.size(), model.size());
  double sum = 0;
  for (std::size_t k = 0; k < measured.size(); ++k) {
    const double r = measured[k].get<double>() - model[k].get<double>();
    sum += r * r;
  }
  return std::sqrt(sum / static_cast<double>(measured.size()));
}

// The lab page's chart data: a diagnosis of a unit with hidden rack friction, then its overlay
// of measured, the profile's model before and the best candidate's model after. A diagnosis:
// release only, like the test above (tests/e2e/CMakeLists.txt filters ADiagnoseJob*).
TEST_F(ServerTest, ADiagnoseJobsOverlayShowsTheCandidateFollowingTheMeasurement) {
  const Reply unit = Submit(SubmissionJson(RackFrictionPulse(), "EPS-OVERLAY"));
  ASSERT_EQ(unit.status, 201) << unit.body;
  const int mid = unit.Json()["id"];
  const Reply started = Post(port(), "/api/v1/lab/jobs",
                             json{{"kind", "diagnose"},
                                  {"profile", "sp-eps-paper"},
                                  {"measurement_ids", {mid}},
                                  {"parameters", false},
                                  {"deadline", 120}}
                                 .dump(),
                             engineer_);
  ASSERT_EQ(started.status, 202) << started.body;
  const int id = started.Json()["id"];
  const std::string job_url = "/api/v1/lab/jobs/" + std::to_string(id);
  const std::string overlay_url = job_url + "/overlay";
  // Not done yet: 409. The job's state only moves forward, so if it is still queued or
  // running after the overlay was answered, it was so while the overlay was asked.
  const Reply early = Get(port(), overlay_url, engineer_);
  const std::string state_after = Get(port(), job_url, engineer_).Json()["state"];
  if (state_after == "queued" || state_after == "running") {
    EXPECT_EQ(early.status, 409) << early.body;
    EXPECT_EQ(early.ErrorCode(), "job_not_done") << early.body;
  } else {
    // Never seen (a diagnosis takes seconds); not the route's fault, so only noted.
    std::cout << "note: the diagnosis ended before the first overlay request (" << state_after
              << "); job_not_done was not checked\n";
  }
  const json done = WaitForJob(port(), engineer_, id);
  ASSERT_EQ(done["state"], "done") << done.dump().substr(0, 500);
  const json& result = done["result"];
  ASSERT_FALSE(result["candidates"].empty()) << result.dump().substr(0, 500);

  const Reply stored =
      Get(port(), "/api/v1/measurements/" + std::to_string(mid) + "?trace=1", viewer_);
  ASSERT_EQ(stored.status, 200) << stored.body;
  const json trace = stored.Json()["channels"];

  const Reply reply = Get(port(), overlay_url, engineer_);
  ASSERT_EQ(reply.status, 200) << reply.body.substr(0, 500);
  const json o = reply.Json();
  EXPECT_EQ(o["job"], id);
  EXPECT_EQ(o["kind"], "diagnose");
  EXPECT_EQ(o["profile"], "sp-eps-paper");
  EXPECT_EQ(o["profile_version"], 1);
  EXPECT_EQ(o["after_model"]["candidate"], 0);
  EXPECT_EQ(o["after_model"]["change"].get<std::string>().rfind("added ", 0), 0u)
      << o["after_model"];
  EXPECT_TRUE(o["after_error"].is_null());
  EXPECT_EQ(o["max_points"], 4000);
  EXPECT_EQ(o["measurement_ids"], json::array({mid}));
  EXPECT_EQ(o["left_out"], json::array());
  ASSERT_EQ(o["runs"].size(), 1u);
  const json& run = o["runs"][0];
  EXPECT_EQ(run["measurement_id"], mid);
  EXPECT_EQ(run["serial"], "EPS-OVERLAY");
  EXPECT_EQ(run["test"], "pulse");
  const std::size_t n = RackFrictionPulse().num_samples();
  ASSERT_LE(n, 4000u);  // a pulse is short: nothing is thinned
  EXPECT_EQ(run["samples"], n);
  EXPECT_EQ(run["points"], n);
  EXPECT_EQ(run["t"], trace["t"]);
  const std::map<std::string, std::string> units = {{"T_tb", "N*m"}, {"theta_sw", "rad"}};
  for (const auto& [c, unit_name] : units) {
    SCOPED_TRACE(c);
    ASSERT_TRUE(run["channels"].contains(c)) << run["channels"].dump().substr(0, 300);
    const json& ch = run["channels"][c];
    EXPECT_EQ(ch["unit"], unit_name);
    // `measured` is the stored trace; every series has t's length.
    EXPECT_EQ(ch["measured"], trace[c]);
    ASSERT_EQ(ch["before"].size(), run["t"].size());
    ASSERT_EQ(ch["after"].size(), run["t"].size());
    const double before = OverlayRms(ch["measured"], ch["before"]);
    const double after = OverlayRms(ch["measured"], ch["after"]);
    // The reported RMS is that of the arrays, and the lab's own: the diagnosis's baseline and
    // its best candidate's residual (one run: pooled = this run).
    EXPECT_NEAR(ch["rms_before"].get<double>(), before, 1e-9 * before);
    EXPECT_NEAR(ch["rms_after"].get<double>(), after, 1e-9 * after);
    EXPECT_NEAR(ch["rms_before"].get<double>(), result["baseline"][c]["rms"].get<double>(),
                1e-6 * before);
    EXPECT_NEAR(ch["rms_after"].get<double>(),
                result["candidates"][0]["after"][c]["rms"].get<double>(), 1e-6 * after);
    EXPECT_EQ(ch["noise"], result["noise"][c]);
    // The candidate follows the measurement; the profile's model does not.
    EXPECT_LT(after, 0.5 * before);
  }
  // Asked again: the same answer (kept, or simulated again alike).
  EXPECT_EQ(Get(port(), overlay_url, engineer_).Json(), o);
  // The run named: the same run.
  const Reply named =
      Get(port(), overlay_url + "?candidate=0&measurement=" + std::to_string(mid), engineer_);
  ASSERT_EQ(named.status, 200) << named.body.substr(0, 300);
  EXPECT_EQ(named.Json()["runs"], o["runs"]);

  // Refusals, each naming its field.
  const Reply no_candidate = Get(port(), overlay_url + "?candidate=999", engineer_);
  EXPECT_EQ(no_candidate.status, 422) << no_candidate.body;
  EXPECT_EQ(no_candidate.Json()["error"]["field"], "candidate") << no_candidate.body;
  const Reply bad_candidate = Get(port(), overlay_url + "?candidate=-1", engineer_);
  EXPECT_EQ(bad_candidate.status, 400) << bad_candidate.body;
  EXPECT_EQ(bad_candidate.Json()["error"]["field"], "candidate") << bad_candidate.body;
  const Reply other_run = Get(port(), overlay_url + "?measurement=999999", engineer_);
  EXPECT_EQ(other_run.status, 422) << other_run.body;
  EXPECT_EQ(other_run.Json()["error"]["field"], "measurement") << other_run.body;
  EXPECT_EQ(Get(port(), overlay_url, viewer_).status, 403);
  EXPECT_EQ(Get(port(), overlay_url, station_).status, 403);
  EXPECT_EQ(Get(port(), overlay_url).status, 401);
  const Reply unknown = Get(port(), "/api/v1/lab/jobs/999/overlay", engineer_);
  EXPECT_EQ(unknown.status, 404) << unknown.body;
  EXPECT_EQ(unknown.ErrorCode(), "unknown_job");

  // A compare job has no after; a re-evaluation nothing to overlay.
  const Reply compare = Post(
      port(), "/api/v1/lab/jobs",
      json{{"kind", "compare"}, {"profile", "sp-eps-paper"}, {"measurement_ids", {mid}}}.dump(),
      engineer_);
  ASSERT_EQ(compare.status, 202) << compare.body;
  const json compared = WaitForJob(port(), engineer_, compare.Json()["id"]);
  ASSERT_EQ(compared["state"], "done") << compared.dump().substr(0, 300);
  const Reply plain =
      Get(port(), "/api/v1/lab/jobs/" + std::to_string(compared["id"].get<int>()) + "/overlay",
          engineer_);
  ASSERT_EQ(plain.status, 200) << plain.body.substr(0, 300);
  const json p = plain.Json();
  EXPECT_EQ(p["kind"], "compare");
  EXPECT_TRUE(p["after_model"].is_null());
  for (const auto& [c, unit_name] : units) {
    const json& ch = p["runs"][0]["channels"][c];
    EXPECT_TRUE(ch["after"].is_null()) << c;
    EXPECT_TRUE(ch["rms_after"].is_null()) << c;
    EXPECT_EQ(ch["before"], run["channels"][c]["before"]) << c;  // the same profile model
    EXPECT_EQ(ch["rms_before"], compared["result"]["traces"][0]["channels"][c]["rms"]) << c;
  }
  EXPECT_EQ(
      Get(port(),
          "/api/v1/lab/jobs/" + std::to_string(compared["id"].get<int>()) + "/overlay?candidate=0",
          engineer_)
          .status,
      422);
  const Reply reevaluation =
      Post(port(), "/api/v1/profiles/sp-eps-paper/reevaluate", R"({"version": 1})", engineer_);
  ASSERT_EQ(reevaluation.status, 202) << reevaluation.body;
  const Reply nothing =
      Get(port(),
          "/api/v1/lab/jobs/" + std::to_string(reevaluation.Json()["id"].get<int>()) + "/overlay",
          engineer_);
  EXPECT_EQ(nothing.status, 409) << nothing.body;
  EXPECT_EQ(nothing.ErrorCode(), "nothing_to_overlay") << nothing.body;
}

// A fit job's overlay: after is the profile's model with the fitted values.
TEST_F(ServerTest, AFitJobsOverlayShowsTheFittedModel) {
  const Reply unit = Submit(SubmissionJson(DoubleWormFrictionPulse(), "EPS-OVERLAY-FIT"));
  ASSERT_EQ(unit.status, 201) << unit.body;
  const int mid = unit.Json()["id"];
  const Reply fit = Post(port(), "/api/v1/lab/jobs",
                         json{{"kind", "fit"},
                              {"profile", "sp-eps-paper"},
                              {"measurement_ids", {mid}},
                              {"free", {"lugre_worm.F_C"}}}
                             .dump(),
                         engineer_);
  ASSERT_EQ(fit.status, 202) << fit.body;
  const json done = WaitForJob(port(), engineer_, fit.Json()["id"]);
  ASSERT_EQ(done["state"], "done") << done.dump().substr(0, 300);
  const Reply reply = Get(
      port(), "/api/v1/lab/jobs/" + std::to_string(done["id"].get<int>()) + "/overlay", engineer_);
  ASSERT_EQ(reply.status, 200) << reply.body.substr(0, 300);
  const json o = reply.Json();
  EXPECT_EQ(o["kind"], "fit");
  EXPECT_TRUE(o["after_model"]["candidate"].is_null());
  EXPECT_EQ(o["after_model"]["change"].get<std::string>().rfind("fitted lugre_worm.F_C", 0), 0u)
      << o["after_model"];
  for (const std::string c : {"T_tb", "theta_sw"}) {
    const json& ch = o["runs"][0]["channels"][c];
    const double before = OverlayRms(ch["measured"], ch["before"]);
    const double after = OverlayRms(ch["measured"], ch["after"]);
    EXPECT_NEAR(ch["rms_after"].get<double>(), after, 1e-9 * after) << c;
    EXPECT_LT(after, 0.5 * before) << c;
  }
  const Reply candidate = Get(
      port(), "/api/v1/lab/jobs/" + std::to_string(done["id"].get<int>()) + "/overlay?candidate=0",
      engineer_);
  EXPECT_EQ(candidate.status, 422) << candidate.body;
  EXPECT_EQ(candidate.Json()["error"]["field"], "candidate");
}

// ---------------------------------------------------------------------------------------------
// Shift reports

TEST_F(ServerTest, TheShiftReportCountsUnitsByTheirUnitVerdictAndPrintsAsAPage) {
  // Shift A of 2026-12-14 (06:00-14:00 UTC): one unit fails then passes its pulse, one passes
  // its pulse, one fails it; one unit is on another line; one is measured in shift B. The
  // paper profile's plan is the pulse, then the chirp: only EPS-S2 runs its chirp too.
  ASSERT_EQ(
      Submit(MeasuredAt(SubmissionJson(RackFrictionPulse(), "EPS-S1"), "2026-12-14T06:10:00Z"))
          .status,
      201);
  ASSERT_EQ(
      Submit(MeasuredAt(SubmissionJson(GoodPulse(), "EPS-S1"), "2026-12-14T06:40:00Z")).status,
      201);
  ASSERT_EQ(
      Submit(MeasuredAt(SubmissionJson(GoodPulse(), "EPS-S2"), "2026-12-14T07:00:00Z")).status,
      201);
  ASSERT_EQ(Submit(MeasuredAt(SubmissionJson(SyntheticMeasurement(Paper(), Paper().model, "chirp",
                                                                  41)
                                                 .trace,
                                             "EPS-S2"),
                              "2026-12-14T07:01:00Z"))
                .status,
            201);
  ASSERT_EQ(Submit(MeasuredAt(SubmissionJson(RackFrictionPulse(), "<script>alert(1)</script>"),
                              "2026-12-14T08:00:00Z"))
                .status,
            201);
  const std::string l2 = daemon_->Token("station", "st-l2", "L2-EOL-01");
  ASSERT_EQ(
      Submit(MeasuredAt(SubmissionJson(GoodPulse(), "EPS-S4", "L2-EOL-01"), "2026-12-14T09:00:00Z"),
             l2)
          .status,
      201);
  ASSERT_EQ(
      Submit(MeasuredAt(SubmissionJson(GoodPulse(), "EPS-S5"), "2026-12-14T15:00:00Z")).status,
      201);

  const Reply all = Get(port(), "/api/v1/reports/shift?date=2026-12-14&shift=A", viewer_);
  ASSERT_EQ(all.status, 200) << all.body;
  const json r = all.Json();
  EXPECT_EQ(r["tested"], 4);
  EXPECT_EQ(r["passed"], 1);      // EPS-S2: pulse and chirp passed
  EXPECT_EQ(r["failed"], 1);      // the <script> unit's pulse failed
  EXPECT_EQ(r["incomplete"], 2);  // EPS-S1 and EPS-S4 have no chirp
  EXPECT_EQ(r["invalid"], 0);
  EXPECT_DOUBLE_EQ(r["first_pass_yield"].get<double>(), 1.0 / 4.0);
  EXPECT_EQ(r["retests"]["serials"], 1);  // EPS-S1's second pulse; EPS-S2's chirp is none
  const json l1 =
      Get(port(), "/api/v1/reports/shift?date=2026-12-14&shift=A&line=L1", viewer_).Json();
  EXPECT_EQ(l1["tested"], 3);
  EXPECT_EQ(Get(port(), "/api/v1/reports/shift?date=2026-12-14&shift=B", viewer_).Json()["tested"],
            1);

  EXPECT_EQ(Get(port(), "/api/v1/reports/shift?date=2026-12-14&shift=A", "").status, 401);
  const Reply bad_date = Get(port(), "/api/v1/reports/shift?date=2026-02-30&shift=A", viewer_);
  EXPECT_EQ(bad_date.status, 400);
  EXPECT_EQ(bad_date.Json()["error"]["field"], "date");
  const Reply bad_shift = Get(port(), "/api/v1/reports/shift?date=2026-12-14&shift=D", viewer_);
  EXPECT_EQ(bad_shift.status, 400);
  EXPECT_EQ(bad_shift.Json()["error"]["field"], "shift");

  // The page, as a browser gets it: without a token it is sent to /login; with the cookie it
  // renders in headless chromium with the numbers, and the hostile serial stays text.
  const Reply anonymous = Get(port(), "/reports/shift?date=2026-12-14&shift=A");
  EXPECT_EQ(anonymous.status, 401);
  EXPECT_NE(anonymous.body.find("/login"), std::string::npos);
  const Reply login = Post(port(), "/login", "token=" + viewer_ + "&next=%2Freports%2Fshift", "",
                           "application/x-www-form-urlencoded");
  ASSERT_EQ(login.status, 303) << login.body;
  EXPECT_EQ(login.Header("Location"), "/reports/shift");
  const std::string cookie = login.Header("Set-Cookie");
  ASSERT_NE(cookie.find("HttpOnly"), std::string::npos);
  const Reply page = Send(port(), {"GET",
                                   "/reports/shift?date=2026-12-14&shift=A",
                                   "",
                                   "",
                                   "",
                                   {{"Cookie", cookie.substr(0, cookie.find(';'))}}});
  ASSERT_EQ(page.status, 200) << page.body.substr(0, 300);
  EXPECT_NE(page.Header("Content-Type").find("text/html"), std::string::npos);
  const auto html = dir_ / "shift.html";
  std::ofstream(html) << page.body;
  bool installed = true;
  std::string error;
  const std::string dom = RenderedDom(dir_.path(), html, &installed, &error);
  if (!installed) FAIL() << testing::kNoChromium;
  ASSERT_FALSE(dom.empty()) << error;
  EXPECT_EQ(dom.find("data-error"), std::string::npos) << dom.substr(0, 2000);
  EXPECT_NE(dom.find("units tested"), std::string::npos);
  EXPECT_NE(dom.find("&lt;script&gt;alert(1)&lt;/script&gt;"), std::string::npos);
  EXPECT_EQ(dom.find("<script>alert(1)</script>"), std::string::npos);
}

// The units search as the console's units page asks it: filters, pages by cursor, and every
// bad parameter a 400 that names it.
TEST_F(ServerTest, TheUnitsSearchFiltersPagesByCursorAndNamesEveryBadParameter) {
  struct Unit {
    const Trace& trace;
    std::string serial, at;
  };
  const std::vector<Unit> units = {{GoodPulse(), "EPS-U1", "2026-12-14T06:10:00Z"},
                                   {RackFrictionPulse(), "EPS-U2", "2026-12-14T06:20:00Z"},
                                   {GoodPulse(), "EPS-U2", "2026-12-14T06:30:00Z"},
                                   {GoodPulse(), "EPS-U%3", "2026-12-14T06:40:00Z"}};
  std::vector<int> ids;
  for (const Unit& u : units) {
    const Reply r = Submit(MeasuredAt(SubmissionJson(u.trace, u.serial), u.at));
    ASSERT_EQ(r.status, 201) << r.body;
    ids.push_back(r.Json()["id"]);
  }
  const auto search = [&](const std::string& query) {
    return Get(port(), "/api/v1/units" + query, viewer_);
  };

  // Everything, newest first, on one page of the default 50.
  const Reply all = search("");
  ASSERT_EQ(all.status, 200) << all.body;
  const json a = all.Json();
  EXPECT_EQ(a["limit"], 50);
  EXPECT_TRUE(a["next_cursor"].is_null());
  ASSERT_EQ(a["units"].size(), 4u) << all.body;
  for (std::size_t k = 0; k < 4; ++k) EXPECT_EQ(a["units"][k]["id"], ids[3 - k]);
  const json& retest = a["units"][1];
  EXPECT_EQ(retest["serial"], "EPS-U2");
  EXPECT_EQ(retest["attempt"], 2);
  EXPECT_EQ(retest["retest"], true);
  EXPECT_EQ(retest["verdict"], "pass");
  EXPECT_TRUE(retest["top_violation"].is_null());
  EXPECT_EQ(retest["station"], "L1-EOL-03");
  EXPECT_EQ(retest["line"], "L1");
  EXPECT_EQ(retest["test"], "pulse");
  EXPECT_EQ(retest["profile"], "sp-eps-paper");
  EXPECT_EQ(retest["profile_version"], 1);
  EXPECT_EQ(retest["measured_at"], "2026-12-14T06:30:00.000Z");
  // The failed first attempt carries the stored answer's texts.
  const json& failed = a["units"][2];
  EXPECT_EQ(failed["verdict"], "fail");
  EXPECT_EQ(failed["attempt"], 1);
  EXPECT_EQ(failed["retest"], false);
  ASSERT_TRUE(failed["message"].is_string()) << failed;
  ASSERT_TRUE(failed["top_violation"].is_string()) << failed;
  const json stored = Get(port(), "/api/v1/measurements/" + std::to_string(ids[1]), viewer_).Json();
  EXPECT_EQ(failed["message"], stored["result"]["message"]);
  EXPECT_EQ(failed["top_violation"], stored["result"]["violations"][0]["message"]);

  // Pages of 3 then 1, by the cursor.
  const json first = search("?limit=3").Json();
  ASSERT_EQ(first["units"].size(), 3u);
  ASSERT_TRUE(first["next_cursor"].is_string()) << first;
  const std::string cursor = first["next_cursor"];
  const Reply second = search("?limit=3&cursor=" + cursor);
  ASSERT_EQ(second.status, 200) << second.body;
  ASSERT_EQ(second.Json()["units"].size(), 1u);
  EXPECT_EQ(second.Json()["units"][0]["id"], ids[0]);
  EXPECT_TRUE(second.Json()["next_cursor"].is_null());

  const auto count = [&](const std::string& query) {
    const Reply r = search(query);
    EXPECT_EQ(r.status, 200) << query << ": " << r.body;
    return r.Json()["units"].size();
  };
  EXPECT_EQ(count("?verdict=fail"), 1u);
  EXPECT_EQ(count("?verdict=pass&serial_prefix=EPS-U2"), 1u);
  EXPECT_EQ(count("?serial_prefix=EPS-U%25"), 1u);  // '%' is a plain character
  EXPECT_EQ(count("?serial_prefix=EPS-U_"), 0u);    // and so is '_'
  EXPECT_EQ(count("?serial_prefix=eps-u"), 0u);     // case-sensitive
  EXPECT_EQ(count("?station=L1-EOL-03&line=L1&test=pulse"), 4u);
  EXPECT_EQ(count("?station=L2-EOL-01"), 0u);
  EXPECT_EQ(count("?from=2026-12-14T06:20:00Z&to=2026-12-14T06:40:00Z"), 2u);
  EXPECT_EQ(count("?profile=sp-eps-paper&profile_version=1"), 4u);
  EXPECT_EQ(count("?profile=sp-eps-paper&profile_version=2"), 0u);
  EXPECT_EQ(count("?serial_prefix=&station=&limit="), 4u);  // empty: not given

  // Every bad parameter: 400 bad_parameter with its field.
  std::string edited = cursor;
  edited[10] = edited[10] == 'A' ? 'B' : 'A';
  const std::vector<std::pair<std::string, std::string>> bad = {
      {"?verdict=maybe", "verdict"},
      {"?verdict=FAIL", "verdict"},
      {"?from=yesterday", "from"},
      {"?to=2026-12-14T06:00:00", "to"},  // no zone
      {"?from=2026-12-14T07:00:00Z&to=2026-12-14T06:00:00Z", "to"},
      {"?limit=0", "limit"},
      {"?limit=501", "limit"},
      {"?limit=-1", "limit"},
      {"?limit=ten", "limit"},
      {"?limit=99999999999999999999", "limit"},
      {"?profile_version=1", "profile_version"},
      {"?profile=sp-eps-paper&profile_version=0", "profile_version"},
      {"?profile=sp-eps-paper&profile_version=1.5", "profile_version"},
      {"?cursor=garbage", "cursor"},
      {"?limit=3&cursor=" + edited, "cursor"},
      {"?limit=3&cursor=" + cursor + "A", "cursor"},
      {"?verdict=fail&cursor=" + cursor, "cursor"},  // made for another search
      {"?serial=EPS-U1", "serial"},
      {"?station=" + std::string(129, 'S'), "station"},
      {"?test=pu%01lse", "test"},
  };
  for (const auto& [query, field] : bad) {
    const Reply r = search(query);
    EXPECT_EQ(r.status, 400) << query << ": " << r.body;
    EXPECT_EQ(r.ErrorCode(), "bad_parameter") << query << ": " << r.body;
    EXPECT_EQ(r.Json()["error"]["field"], field) << query << ": " << r.body;
  }
  // The same cursor with another page size is fine.
  EXPECT_EQ(search("?limit=1&cursor=" + cursor).status, 200);

  // A token is needed; a station's is enough (viewer or higher).
  EXPECT_EQ(Get(port(), "/api/v1/units", "").status, 401);
  EXPECT_EQ(Get(port(), "/api/v1/units", "not-a-token").status, 401);
  EXPECT_EQ(Get(port(), "/api/v1/units", station_).status, 200);

  // Each search that reached the store is timed; the refused ones never did.
  const Reply metrics = Get(port(), "/metrics", viewer_);
  ASSERT_EQ(metrics.status, 200);
  EXPECT_NE(metrics.body.find("epsqc_db_duration_seconds_count{operation=\"search_units\"} 16"),
            std::string::npos)
      << metrics.body.substr(0, 3000);
}

// ---------------------------------------------------------------------------------------------
// TLS

TEST(ServerTls, ServesHttpsWithTheGivenCertificate) {
  TempDir dir("epsqc_tls");
  const std::string cert = (dir / "cert.pem").string(), key = (dir / "key.pem").string();
  const RunResult made = RunProgram(
      dir.path(), "/usr/bin/openssl",
      {"req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", key, "-out", cert, "-days", "2",
       "-subj", "/CN=127.0.0.1", "-addext", "subjectAltName=IP:127.0.0.1"});
  ASSERT_EQ(made.exit_code, 0) << made.err;
  Daemon daemon(dir.path(), {"--tls-cert", cert, "--tls-key", key});
  ASSERT_GT(daemon.port(), 0);

  const Reply res = SendTls(daemon.port(), cert, {"GET", "/healthz", "", "", "", {}});
  EXPECT_EQ(res.status, 200);
  EXPECT_NE(res.body.find("\"ok\""), std::string::npos);

  // Plain HTTP to the TLS port gets no HTTP answer.
  Connection plain(daemon.port());
  EXPECT_THROW(plain.Send({"GET", "/healthz", "", "", "", {}}), std::exception);
  EXPECT_EQ(daemon.Stop(), 0);
}

}  // namespace
}  // namespace epsqc::testing
