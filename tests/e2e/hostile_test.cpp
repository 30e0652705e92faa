// The hostile-request catalogue (issue 10): requests a broken or malicious station, script or
// browser could send, each over real HTTP to a real `epsqc serve` with a real SQLite file. For
// every one: the documented status and error code, the field it names, `/healthz` answering
// right after, nothing stored; and at the end the daemon's peak memory.

#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>
#include <functional>
#include <mutex>
#include <random>
#include <sstream>
#include <thread>

#include "core/model/profile.hpp"
#include "db/database.hpp"
#include "tests/support/daemon_util.hpp"
#include "tests/support/proc_stats.hpp"
#include "tests/support/station_util.hpp"

namespace epsqc::testing {
namespace {

using nlohmann::json;

// `{"a": [[[...]]]}` with `depth` nested arrays, built as text (never as a json value).
std::string Nested(int depth) { return std::string(depth, '[') + std::string(depth, ']'); }

// A pulse submission as text with `field` replaced by raw JSON text.
std::string WithRaw(const std::string& serial, const std::string& field, const std::string& raw) {
  json j = SubmissionJson(GoodPulse(), serial);
  j[field] = "@@RAW@@";
  std::string text = j.dump();
  text.replace(text.find("\"@@RAW@@\""), 9, raw);
  return text;
}

// A pulse submission as text with the first sample of `channel` replaced by raw text (a
// literal no JSON value holds, such as 1e400 or NaN).
std::string WithFirstSample(const std::string& serial, const std::string& channel,
                            const std::string& raw) {
  std::string text = SubmissionJson(GoodPulse(), serial).dump();
  const std::string key = "\"" + channel + "\":[";
  const auto at = text.find(key) + key.size();
  text.replace(at, text.find(',', at) - at, raw);
  return text;
}

// A submission of the good pulse with its sample times changed by `edit`.
std::string WithTimes(const std::string& serial, const std::function<void(json&)>& edit) {
  json j = SubmissionJson(GoodPulse(), serial);
  edit(j["channels"]);
  return j.dump();
}

// A pulse submission resampled to `rate` [Hz] (every channel by linear interpolation).
std::string Resampled(const std::string& serial, double rate) {
  const Trace& p = GoodPulse();
  const auto& t = p.channel("t");
  json j = SubmissionJson(p, serial);
  json channels = json::object();
  const std::size_t n = static_cast<std::size_t>(t.back() * rate) + 1;
  for (std::size_t c = 0; c < p.channel_names.size(); ++c) {
    std::vector<double> out(n);
    for (std::size_t k = 0; k < n; ++k) {
      const double tk = k / rate;
      if (c == 0) {
        out[k] = tk;
        continue;
      }
      const auto hi =
          std::min<std::size_t>(t.size() - 1, std::upper_bound(t.begin(), t.end(), tk) - t.begin());
      const std::size_t lo = hi == 0 ? 0 : hi - 1;
      const double w = hi == lo ? 0 : (tk - t[lo]) / (t[hi] - t[lo]);
      out[k] = (1 - w) * p.columns[c][lo] + w * p.columns[c][hi];
    }
    channels[p.channel_names[c]] = out;
  }
  j["channels"] = channels;
  return j.dump();
}

// The paper profile as a document, with `edit` applied: a draft a client could post.
std::string ProfileDraft(const std::function<void(json&)>& edit) {
  json doc = ProfileToJson(Paper());
  doc["name"] = "hostile-draft";
  edit(doc);
  return doc.dump();
}

struct Hostile {
  std::string name;
  std::string target;
  std::string body;
  std::string content_type;
  std::string role;  // whose token: "station", "engineer", "viewer", "admin", "" (none)
  int status;
  std::string code;   // the error code
  std::string field;  // the field named ("" when none)
  std::string method = "POST";
};

class HostileRequests : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir("epsqc_hostile");
    daemon_ = new Daemon(dir_->path());
    station_ = daemon_->Token("station", "st-l1-03", "L1-EOL-03");
    engineer_ = daemon_->Token("engineer", "eng");
    viewer_ = daemon_->Token("viewer", "lead");
    admin_ = daemon_->Token("admin", "root");
  }
  static void TearDownTestSuite() {
    delete daemon_;
    delete dir_;
  }
  static int port() { return daemon_->port(); }
  static std::string TokenOf(const std::string& role) {
    return role == "station"    ? station_
           : role == "engineer" ? engineer_
           : role == "viewer"   ? viewer_
           : role == "admin"    ? admin_
                                : "";
  }
  // Measurements and profiles stored: what a rejected request must leave as it was.
  static std::pair<int, int> Stored() {
    const Reply m = Get(port(), "/api/v1/measurements?limit=100000", viewer_);
    const Reply p = Get(port(), "/api/v1/profiles", viewer_);
    EXPECT_EQ(m.status, 200) << m.body;
    EXPECT_EQ(p.status, 200) << p.body;
    return {m.Json()["count"].get<int>(), static_cast<int>(p.Json()["profiles"].size())};
  }
  // Sends the case and checks what every hostile request must give.
  static void Expect(const Hostile& h) {
    SCOPED_TRACE(h.name);
    const auto before = Stored();
    const auto t0 = std::chrono::steady_clock::now();
    const Reply r = Send(port(), {h.method, h.target, h.body, h.content_type, TokenOf(h.role), {}});
    const double ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    EXPECT_EQ(r.status, h.status) << r.body.substr(0, 400);
    EXPECT_EQ(r.ErrorCode(), h.code) << r.body.substr(0, 400);
    if (!h.field.empty()) {
      const json j = json::parse(r.body, nullptr, false);
      ASSERT_TRUE(j.is_object() && j.contains("error")) << r.body.substr(0, 400);
      EXPECT_EQ(j["error"]["field"], h.field) << r.body.substr(0, 400);
    }
    EXPECT_LT(r.body.size(), 4096u) << "an error copies nothing of size";
    // Answered right after (how fast is measured by the load tool, not asserted here).
    EXPECT_EQ(Get(port(), "/healthz").status, 200);
    EXPECT_EQ(Stored(), before);
    // The daemon's peak memory after this case and all before it in this process (not in the
    // sanitizer build: AddressSanitizer's shadow memory and quarantine multiply it by design).
    const long kib = PeakRssKiB(daemon_->pid());
    EXPECT_GT(kib, 0);
#ifndef EPSQC_SANITIZE_BUILD
    EXPECT_LT(kib, 300L * 1024) << "peak RSS " << kib / 1024 << " MiB";
#endif
    // For whoever reads the test log (measured, not asserted: a noisy machine); the README's
    // figures come from the benchmark, deploy/bombs.sh.
    std::printf("[ hostile ] %-48s %6zu kB  %d %-22s %8.1f ms  peak RSS %ld MiB\n", h.name.c_str(),
                h.body.size() / 1024, r.status, r.ErrorCode().c_str(), ms, kib / 1024);
  }

  static inline TempDir* dir_ = nullptr;
  static inline Daemon* daemon_ = nullptr;
  static inline std::string station_, engineer_, viewer_, admin_;
};

const std::string kMeasurements = "/api/v1/measurements";
const std::string kProfiles = "/api/v1/profiles";
const std::string kJson = "application/json";

TEST_F(HostileRequests, JsonShapesAreBoundedWhileParsing) {
  const std::vector<Hostile> cases = {
      {"units nested 10^6 deep (2 MB)", kMeasurements, WithRaw("EPS-H1", "units", Nested(1000000)),
       kJson, "station", 400, "json_limit", "units"},
      {"channels.t nested 9 deep", kMeasurements,
       WithRaw("EPS-H2", "channels", "{\"t\": " + Nested(7) + "}"), kJson, "station", 400,
       "json_limit", "channels.t"},
      {"a bare array 100 deep", kMeasurements, Nested(100), kJson, "station", 400, "json_limit",
       "body"},
      {"an object nested 33 deep in a profile draft", kProfiles, ProfileDraft([](json& d) {
         json deep = json::object();
         for (int i = 0; i < 33; ++i) deep = json{{"x", deep}};
         d["history"] = deep;
       }),
       // Level 33 is the object under "history" and 31 keys "x".
       kJson, "engineer", 400, "json_limit",
       [] {
         std::string path = "history";
         for (int i = 0; i < 31; ++i) path += ".x";
         return path;
       }()},
      {"1.3 million samples in channels.t", kMeasurements,
       WithTimes("EPS-H3",
                 [](json& c) {
                   std::vector<int> zeros(1300000, 0);
                   c["t"] = zeros;
                 }),
       kJson, "station", 400, "json_limit", "channels.t"},
      {"bad UTF-8 in the serial", kMeasurements,
       [] {
         std::string text = SubmissionJson(GoodPulse(), "EPS-U@@").dump();
         text.replace(text.find("@@"), 2, "\xff\xfe");
         return text;
       }(),
       kJson, "station", 400, "malformed_json", "body"},
      {"a sample of 1e400", kMeasurements, WithFirstSample("EPS-N1", "T_in", "1e400"), kJson,
       "station", 400, "json_limit", "channels.T_in"},
      {"a time of -1e308", kMeasurements, WithTimes("EPS-N2", [](json& c) { c["t"][0] = -1e308; }),
       kJson, "station", 422, "grid_mismatch", "t"},
      {"an empty body", kMeasurements, "", kJson, "station", 400, "malformed_json", "body"},
      {"null", kMeasurements, "null", kJson, "station", 400, "malformed_json", "body"},
      {"channels as an array", kMeasurements, WithRaw("EPS-N3", "channels", "[]"), kJson, "station",
       422, "invalid_trace", "channels"},
      {"a serial that is a number", kMeasurements, WithRaw("EPS-N4", "serial", "5"), kJson,
       "station", 422, "invalid_trace", "serial"},
      {"units as a string", kMeasurements, WithRaw("EPS-N5", "units", "\"deg\""), kJson, "station",
       422, "invalid_trace", "units"},
      {"a unit of the wrong kind", kMeasurements,
       WithRaw("EPS-N6", "units", "{\"theta_sw\": \"mm\"}"), kJson, "station", 422, "invalid_trace",
       "units.theta_sw"},
      {"a channel no model has", kMeasurements,
       WithTimes("EPS-N7", [](json& c) { c["x_magic"] = c["t"]; }), kJson, "station", 422,
       "invalid_trace", "channels.x_magic"},
      {"ragged channels", kMeasurements,
       WithTimes("EPS-N8", [](json& c) { c["T_tb"].erase(c["T_tb"].size() - 1); }), kJson,
       "station", 422, "invalid_trace", "channels.T_tb"},
      {"t going back", kMeasurements, WithTimes("EPS-N9", [](json& c) { c["t"][10] = 0.0; }), kJson,
       "station", 422, "invalid_trace", "channels.t[10]"},
      {"an XML body", kMeasurements, "<unit/>", "application/xml", "station", 415,
       "unsupported_media_type", "Content-Type"},
      {"a serial of 100 kB", kMeasurements,
       [] {
         json j = SubmissionJson(GoodPulse(), std::string(100000, 'S'));
         return j.dump();
       }(),
       kJson, "station", 400, "json_limit", "serial"},
  };
  for (const Hostile& h : cases) Expect(h);
}

TEST_F(HostileRequests, ATraceOffItsTestsGridIsRefusedBeforeAnySimulation) {
  const std::vector<Hostile> cases = {
      {"sampled at 2 kHz on a 1 kHz test", kMeasurements, Resampled("EPS-G1", 2000), kJson,
       "station", 422, "grid_mismatch", "t"},
      {"sampled at 900 Hz", kMeasurements, Resampled("EPS-G2", 900), kJson, "station", 422,
       "grid_mismatch", "t"},
      {"shifted 1 s past the test's end", kMeasurements,
       WithTimes("EPS-G3",
                 [](json& c) {
                   for (auto& t : c["t"]) t = t.get<double>() + 1.0;
                 }),
       kJson, "station", 422, "grid_mismatch", "t"},
      {"a single sample", kMeasurements,
       WithTimes("EPS-G4",
                 [](json& c) {
                   for (auto& [name, v] : c.items()) v = json::array({v[0]});
                 }),
       kJson, "station", 422, "grid_mismatch", "t"},
      {"t in nanoseconds' steps (2001 samples over 2 us)", kMeasurements,
       WithTimes("EPS-G5",
                 [](json& c) {
                   for (std::size_t k = 0; k < c["t"].size(); ++k) c["t"][k] = 1e-9 * k;
                 }),
       kJson, "station", 422, "grid_mismatch", "t"},
  };
  for (const Hostile& h : cases) Expect(h);
}

TEST_F(HostileRequests, CsvSubmissionsAreBoundedLineByLine) {
  const std::string good = SubmissionCsv(GoodPulse(), "EPS-C1");
  std::string many_meta;
  for (int i = 0; i < 300; ++i) many_meta += "# k" + std::to_string(i) + ": v\n";
  std::string many_comments;
  for (int i = 0; i < 300; ++i) many_comments += "# a comment without a key\n";
  const std::vector<Hostile> cases = {
      {"300 metadata lines", kMeasurements, many_meta + good, "text/csv", "station", 422,
       "invalid_trace", "line 257"},
      {"300 comment lines", kMeasurements, many_comments + good, "text/csv", "station", 422,
       "invalid_trace", "line 257"},
      {"a duplicate metadata key", kMeasurements, "# serial: EPS-C2\n" + good, "text/csv",
       "station", 422, "invalid_trace", "line 3"},
      {"a 10 kB line", kMeasurements, "# note: " + std::string(10000, 'x') + "\n" + good,
       "text/csv", "station", 422, "invalid_trace", "line 1"},
      {"a header and 8 million blank lines", kMeasurements,
       good.substr(0, good.find("t[")) + "t[s],T_in[N*m]\n" + std::string(8000000, '\n'),
       "text/csv", "station", 422, "invalid_trace", "line 6 (header)"},
  };
  for (const Hostile& h : cases) Expect(h);
}

TEST_F(HostileRequests, ProfileDraftsAreBoundedBeforeTheyAreSimulated) {
  const std::vector<Hostile> cases = {
      {"a sample rate of 1 MHz", kProfiles,
       ProfileDraft([](json& d) { d["tests"]["pulse"]["sample_rate"] = 1e6; }), kJson, "engineer",
       422, "invalid_input", "tests.pulse.sample_rate"},
      {"a test of 10^4 s", kProfiles,
       ProfileDraft([](json& d) { d["tests"]["chirp"]["excitation"]["duration"] = 1e4; }), kJson,
       "engineer", 422, "invalid_input", "tests.chirp.excitation.duration"},
      {"300 s at 10 kHz (3 million samples)", kProfiles, ProfileDraft([](json& d) {
         d["tests"]["chirp"]["excitation"]["duration"] = 300;
         d["tests"]["chirp"]["sample_rate"] = 1e4;
       }),
       kJson, "engineer", 422, "invalid_input", "tests.chirp"},
      {"17 tests", kProfiles, ProfileDraft([](json& d) {
         for (int i = 0; i < 15; ++i) d["tests"]["p" + std::to_string(i)] = d["tests"]["pulse"];
       }),
       kJson, "engineer", 422, "invalid_input", "tests"},
      {"17 effects", kProfiles, ProfileDraft([](json& d) {
         for (int i = 0; i < 16; ++i) {
           d["model"]["effects"].push_back({{"type", "expression"},
                                            {"name", "e" + std::to_string(i)},
                                            {"target", "f_r"},
                                            {"expr", "0"}});
         }
       }),
       kJson, "engineer", 422, "invalid_input", "model.effects"},
      {"an expression of 2000 characters", kProfiles, ProfileDraft([](json& d) {
         std::string expr = "0";
         while (expr.size() < 2000) expr += "+x_r";
         d["model"]["effects"].push_back(
             {{"type", "expression"}, {"name", "long"}, {"target", "f_r"}, {"expr", expr}});
       }),
       kJson, "engineer", 422, "invalid_input", "model.effects[1].expr"},
  };
  for (const Hostile& h : cases) Expect(h);
}

TEST_F(HostileRequests, SubmissionFieldsAreCheckedOneByOne) {
  auto with = [](const std::string& serial, const std::function<void(json&)>& edit) {
    json j = SubmissionJson(GoodPulse(), serial);
    edit(j);
    return j.dump();
  };
  const std::vector<Hostile> cases = {
      {"another station's name", kMeasurements,
       with("EPS-F1", [](json& j) { j["station"] = "L9-EOL-99"; }), kJson, "station", 403,
       "wrong_station", "station"},
      {"a measured_at that is no time", kMeasurements,
       with("EPS-F2", [](json& j) { j["measured_at"] = "yesterday"; }), kJson, "station", 422,
       "invalid_trace", "measured_at"},
      {"a measured_at in the year 9999", kMeasurements,
       with("EPS-F3", [](json& j) { j["measured_at"] = "9999-12-31T23:59:59Z"; }), kJson, "station",
       422, "measured_at_out_of_window", "measured_at"},
      {"a profile that does not exist", kMeasurements,
       with("EPS-F4", [](json& j) { j["profile"] = "no-such-variant"; }), kJson, "station", 404,
       "unknown_profile", "profile"},
      {"a test the profile does not have", kMeasurements,
       with("EPS-F5", [](json& j) { j["test"] = "sine"; }), kJson, "station", 404, "unknown_test",
       "test"},
      {"an idempotency key of 5000 characters", kMeasurements,
       with("EPS-F6", [](json& j) { j["idempotency_key"] = std::string(5000, 'k'); }), kJson,
       "station", 400, "json_limit", "idempotency_key"},
      {"samples that are strings", kMeasurements,
       with("EPS-F7",
            [](json& j) {
              for (auto& v : j["channels"]["T_in"]) v = "0.1";
            }),
       kJson, "station", 422, "invalid_trace", "channels.T_in[0]"},
      {"a NaN literal in a channel", kMeasurements, WithFirstSample("EPS-F8", "T_tb", "NaN"), kJson,
       "station", 422, "invalid_trace", "channels.T_tb[0]"},
      {"a station token posting a profile", kProfiles, ProfileDraft([](json&) {}), kJson, "station",
       403, "forbidden", ""},
      {"a submission without a token", kMeasurements, SubmissionJson(GoodPulse(), "EPS-F9").dump(),
       kJson, "", 401, "unauthorized", ""},
  };
  for (const Hostile& h : cases) Expect(h);
}

TEST_F(HostileRequests, PathsAndQueriesAreCheckedBeforeAnyWork) {
  const auto get = "GET";
  const std::vector<Hostile> cases = {
      {"a negative limit", kMeasurements + "?limit=-1", "", kJson, "viewer", 400, "bad_parameter",
       "limit", get},
      {"a limit of 10^30", kMeasurements + "?limit=1000000000000000000000000000000", "", kJson,
       "viewer", 400, "bad_parameter", "limit", get},
      {"measurement id 0", kMeasurements + "/0", "", kJson, "viewer", 400, "bad_parameter", "id",
       get},
      {"a measurement id of 5000 digits", kMeasurements + "/" + std::string(5000, '7'), "", kJson,
       "viewer", 400, "bad_parameter", "id", get},
      {"a broken percent escape", kMeasurements + "?serial=%zz", "", kJson, "viewer", 400,
       "malformed_query", "", get},
      {"a profile name climbing out", kProfiles + "/..%2F..%2Fetc%2Fpasswd", "", kJson, "viewer",
       404, "unknown_profile", "name", get},
      {"a diff to version abc", kProfiles + "/sp-eps-paper/diff?from=1&to=abc", "", kJson, "viewer",
       400, "bad_parameter", "to", get},
      {"a shift report on February 30th", "/api/v1/reports/shift?date=2026-02-30&shift=A", "",
       kJson, "viewer", 400, "bad_parameter", "date", get},
      {"a shift that does not exist", "/api/v1/reports/shift?date=2026-12-14&shift=Z", "", kJson,
       "viewer", 400, "bad_parameter", "shift", get},
      {"a lab job id of letters", "/api/v1/lab/jobs/abc", "", kJson, "engineer", 400,
       "bad_parameter", "id", get},
  };
  for (const Hostile& h : cases) Expect(h);
}

TEST_F(HostileRequests, JobRequestsAreBoundedBeforeTheyAreQueued) {
  const std::string jobs = "/api/v1/lab/jobs";
  const std::string reevaluate = kProfiles + "/sp-eps-paper/reevaluate";
  auto job = [](const std::function<void(json&)>& edit) {
    json j = {{"kind", "diagnose"}, {"profile", "sp-eps-paper"}, {"measurement_ids", {1}}};
    edit(j);
    return j.dump();
  };
  const std::vector<Hostile> cases = {
      {"a kind no lab has", jobs, job([](json& j) { j["kind"] = "guess"; }), kJson, "engineer", 422,
       "invalid_input", "kind"},
      {"a deadline of 10^9 s", jobs, job([](json& j) { j["deadline"] = 1e9; }), kJson, "engineer",
       422, "invalid_input", "deadline"},
      {"a negative deadline", jobs, job([](json& j) { j["deadline"] = -1; }), kJson, "engineer",
       422, "invalid_input", "deadline"},
      {"a deadline as a string", jobs, job([](json& j) { j["deadline"] = "30"; }), kJson,
       "engineer", 422, "invalid_input", "deadline"},
      {"a negative measurement id", jobs, job([](json& j) { j["measurement_ids"] = {-1}; }), kJson,
       "engineer", 422, "invalid_input", "measurement_ids"},
      {"a measurement id of 1e20", jobs, job([](json& j) { j["measurement_ids"] = {1e20}; }), kJson,
       "engineer", 422, "invalid_input", "measurement_ids"},
      {"a profile that is a number", jobs, job([](json& j) { j["profile"] = 5; }), kJson,
       "engineer", 422, "invalid_input", "profile"},
      {"a version of 10^12", jobs, job([](json& j) { j["version"] = 1e12; }), kJson, "engineer",
       422, "invalid_input", "version"},
      {"a re-evaluation from 'yesterday'", reevaluate, R"({"version": 1, "from": "yesterday"})",
       kJson, "engineer", 422, "invalid_input", "from"},
      {"a re-evaluation of version \"1\"", reevaluate, R"({"version": "1"})", kJson, "engineer",
       422, "invalid_input", "version"},
      {"a re-evaluation of nothing", reevaluate, "{}", kJson, "engineer", 422, "invalid_input",
       "version"},
      {"a re-evaluation with deadline 0", reevaluate, R"({"version": 1, "deadline": 0})", kJson,
       "engineer", 422, "invalid_input", "deadline"},
      {"a token of role god", "/api/v1/tokens", R"({"name": "x", "role": "god"})", kJson, "admin",
       422, "invalid_input", "role"},
  };
  for (const Hostile& h : cases) Expect(h);
}

TEST_F(HostileRequests, AStationTokenMustBeBoundToItsStation) {
  const Reply admin_made =
      Post(port(), "/api/v1/tokens", json{{"name", "unbound"}, {"role", "station"}}.dump(), admin_);
  EXPECT_EQ(admin_made.status, 422) << admin_made.body;
  EXPECT_EQ(admin_made.Json()["error"]["field"], "station");
}

// Reads one response from a raw socket within `wait`; status 0 if none came.
int RawStatus(Connection& c, std::chrono::seconds wait, std::string* body = nullptr) {
  const std::optional<Reply> reply = c.ReadReply(wait);
  if (!reply) return 0;
  if (body) *body = reply->body;
  return reply->status;
}

// Requests that are broken as HTTP, sent on raw sockets: each answered (or the connection
// dropped) without storing anything, and the daemon answering `/healthz` right after.
TEST(HostileStreams, BrokenAndSlowHttpNeverStoresAnythingOrStopsTheDaemon) {
  TempDir dir("epsqc_hostile");
  Daemon daemon(dir.path(), {"--body-limit", "1048576", "--read-timeout", "1"});
  const std::string station = daemon.Token("station", "st", "L1-EOL-03");
  const std::string viewer = daemon.Token("viewer", "lead");
  const std::string auth = "Authorization: Bearer " + station + "\r\n";
  const std::string post = "POST /api/v1/measurements HTTP/1.1\r\nHost: x\r\n" + auth +
                           "Content-Type: application/json\r\n";
  const std::string unit = SubmissionJson(GoodPulse(), "EPS-S1").dump();
  auto stored = [&] {
    return Get(daemon.port(), "/api/v1/measurements?limit=100000", viewer)
        .Json()["count"]
        .get<int>();
  };
  struct Case {
    std::string name, bytes;
    int status;  // 0: the connection is closed without an answer
  };
  std::string chunked_over = post + "Transfer-Encoding: chunked\r\n\r\n";
  for (int i = 0; i < 20; ++i) chunked_over += "10000\r\n" + std::string(0x10000, ' ') + "\r\n";
  std::string header_flood = "GET /healthz HTTP/1.1\r\nHost: x\r\n";
  for (int i = 0; i < 5000; ++i) header_flood += "X-" + std::to_string(i) + ": flood\r\n";
  const std::vector<Case> cases = {
      {"a truncated body, then close",
       post + "Content-Length: " + std::to_string(unit.size()) + "\r\n\r\n" +
           unit.substr(0, unit.size() / 2),
       0},
      {"a chunked body past the limit", chunked_over, 413},
      {"a Content-Length past the limit", post + "Content-Length: 999999999999\r\n\r\n", 413},
      {"a header flood (5000 headers)", header_flood + "\r\n", 400},
      {"a 100 kB request line", "GET /" + std::string(100000, 'a') + " HTTP/1.1\r\nHost: x\r\n\r\n",
       400},
      {"not HTTP", "HELLO\r\n\r\n", 400},
      {"both Content-Length and chunked",
       post + "Content-Length: 5\r\nTransfer-Encoding: chunked\r\n\r\n0\r\n\r\n", 400},
      {"a bad chunk size", post + "Transfer-Encoding: chunked\r\n\r\nzz\r\n", 400},
      {"a NUL in a header",
       "GET /healthz HTTP/1.1\r\nHost: x\r\nX-A: a" + std::string(1, '\0') + "b\r\n\r\n", 400},
  };
  const int before = stored();
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    Connection raw(daemon.port());
    raw.WriteRaw(c.bytes);  // the daemon may close first
    if (c.status == 0) raw.ShutdownSend();
    EXPECT_EQ(RawStatus(raw, std::chrono::seconds(30)), c.status);
    EXPECT_EQ(Get(daemon.port(), "/healthz").status, 200);
  }
  // A body dripped a byte every 100 ms: the read timeout (1 s) drops it.
  {
    Connection slow(daemon.port());
    slow.WriteRaw(post + "Content-Length: " + std::to_string(unit.size()) + "\r\n\r\n");
    bool dropped = false;
    for (std::size_t i = 0; i < 60 && !dropped; ++i) {
      dropped = !slow.WriteRaw(std::string_view(unit).substr(i, 1));
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    EXPECT_TRUE(dropped || slow.ClosedByServer(std::chrono::seconds(10)));
    EXPECT_EQ(Get(daemon.port(), "/healthz").status, 200);
  }
  // 300 connections at once (the cap is 256): each one over it sheds the one idle longest (or
  // is refused if none is idle), then service goes on.
  {
    std::vector<std::unique_ptr<Connection>> many;
    int refused = 0;
    for (int i = 0; i < 300; ++i) {
      try {
        many.push_back(std::make_unique<Connection>(daemon.port()));
      } catch (const std::exception&) {
        ++refused;
      }
    }
    EXPECT_EQ(refused, 0) << "the kernel's backlog takes them, and the daemon sheds for them";
    many.clear();
    int status = 0;
    for (int attempt = 0; attempt < 1200 && status != 200; ++attempt) {
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
      status = Get(daemon.port(), "/healthz").status;
    }
    EXPECT_EQ(status, 200);
  }
  EXPECT_EQ(stored(), before);
  EXPECT_EQ(daemon.Stop(), 0);
}

TEST(HostileHeaders, ARequestWithoutAValidTokenIsRefusedBeforeItsBodyIsRead) {
  TempDir dir("epsqc_hostile");
  // A read timeout far longer than the wait below: only an answer to the header can come.
  Daemon daemon(dir.path(), {"--read-timeout", "120"});
  const std::string viewer = daemon.Token("viewer", "lead");
  struct Case {
    std::string name, head;
    int status;
  };
  const std::vector<Case> cases = {
      {"no token, 10 MB announced", "POST /api/v1/measurements HTTP/1.1\r\nHost: x\r\n", 401},
      {"an unknown token",
       "POST /api/v1/measurements HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer nope\r\n", 401},
      {"a viewer's token on a station's route",
       "POST /api/v1/measurements HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer " + viewer + "\r\n",
       403},
      {"no such route", "POST /api/v1/nothing HTTP/1.1\r\nHost: x\r\n", 404},
      {"a chunked body without a token",
       "POST /api/v1/profiles HTTP/1.1\r\nHost: x\r\nTransfer-Encoding: chunked\r\n", 401},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    Connection raw(daemon.port());
    const bool chunked = c.head.find("chunked") != std::string::npos;
    raw.WriteRaw(c.head + "Content-Type: application/json\r\n" +
                 (chunked ? "" : "Content-Length: 10000000\r\n") + "\r\n");
    // Not a byte of the body is sent.
    std::string body;
    EXPECT_EQ(RawStatus(raw, std::chrono::seconds(30), &body), c.status) << body;
    EXPECT_TRUE(raw.ClosedByServer(std::chrono::seconds(30)));
  }
  EXPECT_EQ(Get(daemon.port(), "/healthz").status, 200);
  EXPECT_NE(daemon.Log().find("\"body\":\"not read\""), std::string::npos);
  EXPECT_EQ(daemon.Stop(), 0);
}

// A self-signed certificate for 127.0.0.1 (openssl): {cert, key} in `dir`.
std::pair<std::string, std::string> TestCertificate(const std::filesystem::path& dir) {
  const std::string cert = (dir / "cert.pem").string(), key = (dir / "key.pem").string();
  const RunResult made = RunProgram(
      dir, "/usr/bin/openssl",
      {"req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", key, "-out", cert, "-days", "2",
       "-subj", "/CN=127.0.0.1", "-addext", "subjectAltName=IP:127.0.0.1"});
  EXPECT_EQ(made.exit_code, 0) << made.err;
  return {cert, key};
}

// A request refused on its header while its body is still coming: the client, which writes its
// whole body before it reads (as a simple station client does), must be able to send it to
// the end and then read the complete answer and a clean end of the connection, not a TCP
// reset. The body sent here (1 MiB) is within what the daemon drains after such an answer (4
// MiB, 2 s; server/http/server.cpp, kLingerBytes).
//
// Against a daemon that closes its socket right after the answer, this fails: the writes
// after the answer meet a reset. To make that certain rather than a matter of timing, the
// rest of the body is sent only once the answer is there (plain TCP: bytes to read; over TLS,
// where a session ticket would count as bytes too, the daemon's log line of the refusal, which
// comes just before its answer).
void ExpectTheRefusalReadWhileTheBodyIsStillSent(Daemon& daemon, const std::string& tls_cert) {
  const std::string viewer = daemon.Token("viewer", "lead");
  struct Case {
    std::string name, head;
    int status;
    std::string code;
    bool logged;  // refused by the API's screen, which logs it ("body": "not read")
  };
  const std::string post = "POST /api/v1/measurements HTTP/1.1\r\nHost: x\r\n";
  const std::string type = "Content-Type: application/json\r\n";
  const std::vector<Case> cases = {
      {"no token", post + type + "Content-Length: 4000000\r\n\r\n", 401, "unauthorized", true},
      {"an unknown token",
       post + "Authorization: Bearer nope\r\n" + type + "Content-Length: 4000000\r\n\r\n", 401,
       "unauthorized", true},
      {"a viewer's token on a station's route",
       post + "Authorization: Bearer " + viewer + "\r\n" + type + "Content-Length: 4000000\r\n\r\n",
       403, "forbidden", true},
      {"a chunked body without a token", post + type + "Transfer-Encoding: chunked\r\n\r\n", 401,
       "unauthorized", true},
      {"a Content-Length past the body limit", post + type + "Content-Length: 100000000\r\n\r\n",
       413, "body_too_large", false},
  };
  const bool tls = !tls_cert.empty();
  constexpr std::size_t kChunk = 64 * 1024, kChunks = 16;  // 1 MiB
  for (const Case& c : cases) {
    if (tls && !c.logged) continue;  // over TLS only an answer that is logged can be waited for
    SCOPED_TRACE(c.name + (tls ? " (TLS)" : ""));
    auto raw = tls ? std::make_unique<Connection>(daemon.port(), tls_cert)
                   : std::make_unique<Connection>(daemon.port());
    const bool chunked = c.head.find("chunked") != std::string::npos;
    const std::string chunk =
        chunked ? "ffff\r\n" + std::string(0xffff, ' ') + "\r\n" : std::string(kChunk, ' ');
    const auto refusals = [&] {
      const std::string log = daemon.Log();
      std::size_t n = 0;
      for (auto at = log.find("\"body\":\"not read\""); at != std::string::npos;
           at = log.find("\"body\":\"not read\"", at + 1)) {
        ++n;
      }
      return n;
    };
    const std::size_t refused_before = refusals();
    std::string error;
    ASSERT_TRUE(raw->WriteRaw(c.head + chunk, &error)) << error;
    if (tls) {
      bool logged = false;  // a liveness bound (60 s), not a timing check
      for (int i = 0; i < 3000 && !logged; ++i) {
        logged = refusals() > refused_before;
        if (!logged) std::this_thread::sleep_for(std::chrono::milliseconds(20));
      }
      ASSERT_TRUE(logged) << daemon.Log();
    } else {
      ASSERT_TRUE(raw->AwaitReadable(std::chrono::seconds(60))) << "no answer came";
    }
    std::size_t sent = 1;
    for (; sent < kChunks; ++sent) {
      if (!raw->WriteRaw(chunk, &error)) break;
    }
    EXPECT_EQ(sent, kChunks) << "the write of body chunk " << sent << " failed: " << error;
    const std::optional<Reply> answer = raw->ReadReply(std::chrono::seconds(60), &error);
    ASSERT_TRUE(answer) << "the answer could not be read: " << error;
    EXPECT_EQ(answer->status, c.status) << answer->body;
    EXPECT_EQ(answer->ErrorCode(), c.code) << answer->body;
    EXPECT_FALSE(answer->keep_alive) << "Connection: close";
    EXPECT_EQ(answer->Header("Content-Length"), std::to_string(answer->body.size()));
    EXPECT_EQ(raw->AwaitClose(std::chrono::seconds(60)), "eof") << "not a clean close";
    const RequestSpec healthz{"GET", "/healthz", "", "", "", {}};
    EXPECT_EQ(
        (tls ? SendTls(daemon.port(), tls_cert, healthz) : Send(daemon.port(), healthz)).status,
        200);
  }
}

TEST(HostileHeaders, ARefusalOnTheHeaderIsReadInFullWhileTheBodyIsStillSentNotReset) {
  TempDir dir("epsqc_hostile");
  Daemon daemon(dir.path(), {"--body-limit", "8388608", "--read-timeout", "120"});
  ExpectTheRefusalReadWhileTheBodyIsStillSent(daemon, "");
  EXPECT_EQ(daemon.Stop(), 0);
}

TEST(HostileHeaders, ARefusalOnTheHeaderOverTlsIsReadInFullWhileTheBodyIsStillSentNotReset) {
  TempDir dir("epsqc_hostile");
  const auto [cert, key] = TestCertificate(dir.path());
  Daemon daemon(dir.path(), {"--body-limit", "8388608", "--read-timeout", "120", "--tls-cert", cert,
                             "--tls-key", key});
  ExpectTheRefusalReadWhileTheBodyIsStillSent(daemon, cert);
  EXPECT_EQ(daemon.Stop(), 0);
}

// A submission begun on `c`: its header (with Expect: 100-continue) and half its body, once the
// daemon has answered 100 Continue, so that it is surely reading the body: a connection busy
// with a request. The rest of the body: SubmissionRest.
std::string BeginSubmission(Connection& c, const std::string& token, const std::string& serial) {
  const std::string body = SubmissionJson(GoodPulse(), serial).dump();
  EXPECT_TRUE(c.WriteRaw("POST /api/v1/measurements HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer " +
                         token +
                         "\r\nContent-Type: application/json\r\nExpect: 100-continue\r\n"
                         "Content-Length: " +
                         std::to_string(body.size()) + "\r\n\r\n"));
  std::string error;
  const std::optional<Reply> go_on = c.ReadReply(std::chrono::seconds(60), &error);
  EXPECT_TRUE(go_on && go_on->status == 100) << "no 100 Continue: " << error;
  EXPECT_TRUE(c.WriteRaw(body.substr(0, body.size() / 2)));
  return body.substr(body.size() / 2);
}

// At --max-connections a new connection closes the connection idle longest (new, between two
// keep-alive requests, or with its header only half sent) to make room, and never one busy with
// a request; stations keep being served.
TEST(HostileConnections, AtTheCapTheConnectionIdleLongestIsShedAndABusyOneNever) {
  TempDir dir("epsqc_hostile");
  constexpr int kCap = 64, kBusy = 4, kKeptAlive = 20, kHalfHeader = 20, kSilent = 20;
  constexpr int kNew = 200;  // connections opened at the cap, each with one request
  static_assert(kBusy + kKeptAlive + kHalfHeader + kSilent == kCap);
  // A read timeout far past the test: no connection is closed for being idle too long.
  Daemon daemon(dir.path(), {"--max-connections", std::to_string(kCap), "--read-timeout", "600"});
  const std::string station = daemon.Token("station", "st", "L1-EOL-03");
  // Idle in this order (the daemon accepts in the order of connect): after one keep-alive
  // request each, then with half a header, then without a byte sent.
  std::vector<std::unique_ptr<Connection>> idle;
  for (int i = 0; i < kKeptAlive; ++i) {
    idle.push_back(std::make_unique<Connection>(daemon.port()));
    ASSERT_EQ(idle.back()->Send({"GET", "/healthz", "", "", "", {}}).status, 200);
  }
  for (int i = 0; i < kHalfHeader; ++i) {
    idle.push_back(std::make_unique<Connection>(daemon.port()));
    ASSERT_TRUE(idle.back()->WriteRaw("POST /api/v1/measurements HTTP/1.1\r\nHost: x\r\nCont"));
  }
  for (int i = 0; i < kSilent; ++i) idle.push_back(std::make_unique<Connection>(daemon.port()));
  // The newest: busy, each reading a submission's body.
  std::vector<std::unique_ptr<Connection>> busy;
  std::vector<std::string> rest;
  for (int i = 0; i < kBusy; ++i) {
    busy.push_back(std::make_unique<Connection>(daemon.port()));
    rest.push_back(BeginSubmission(*busy.back(), station, "EPS-BUSY-" + std::to_string(i)));
  }
  // Each new connection sheds the one idle longest: the idle ones above in their order, then
  // the new ones in theirs (each idle after its answer).
  for (int k = 0; k < kNew; ++k) {
    SCOPED_TRACE("new connection " + std::to_string(k));
    idle.push_back(std::make_unique<Connection>(daemon.port()));
    if (k == kNew / 2) {
      const Reply r = idle.back()->Send({"POST",
                                         "/api/v1/measurements",
                                         SubmissionJson(GoodPulse(), "EPS-AT-CAP").dump(),
                                         "application/json",
                                         station,
                                         {}});
      EXPECT_EQ(r.status, 201) << r.body;
    } else {
      const Reply r = idle.back()->Send({"GET", "/healthz", "", "", "", {}});
      EXPECT_EQ(r.status, 200) << r.body;
    }
    // The one shed for it: read EOF (a liveness bound, not a timing check).
    EXPECT_EQ(idle[k]->AwaitClose(std::chrono::seconds(60)), "eof");
  }
  // The busy ones were never shed: their submissions finish.
  for (int i = 0; i < kBusy; ++i) {
    EXPECT_TRUE(busy[i]->WriteRaw(rest[i]));
    const std::optional<Reply> r = busy[i]->ReadReply(std::chrono::seconds(60));
    ASSERT_TRUE(r) << "busy connection " << i << " was closed";
    EXPECT_EQ(r->status, 201) << r->body;
  }
  // Neither were the ones idle a shorter time: each serves one more request.
  for (int k = kNew; k < kNew + kCap - kBusy; ++k) {
    EXPECT_EQ(idle[k]->Send({"GET", "/healthz", "", "", "", {}}).status, 200) << k;
  }
  const Reply metrics = idle.back()->Send({"GET", "/metrics", "", "", "", {}});
  EXPECT_NE(metrics.body.find("\nepsqc_http_connections_shed_total " + std::to_string(kNew) + "\n"),
            std::string::npos)
      << metrics.body.substr(0, 1500);
  EXPECT_NE(metrics.body.find("\nepsqc_http_connections_refused_total 0\n"), std::string::npos);
  EXPECT_NE(daemon.Log().find("\"event\":\"shed\""), std::string::npos);
  idle.clear();
  busy.clear();
  EXPECT_EQ(daemon.Stop(), 0);
}

// Over the cap with every connection busy with a request, a new one is refused with a short
// 503 and closed; the busy ones go on, and once they are idle a new connection is served.
TEST(HostileConnections, OverTheCapWithEveryConnectionBusyANewOneIsRefusedCleanly) {
  TempDir dir("epsqc_hostile");
  Daemon daemon(dir.path(), {"--max-connections", "4", "--read-timeout", "120"});
  const std::string station = daemon.Token("station", "st", "L1-EOL-03");
  std::vector<std::unique_ptr<Connection>> busy;
  std::vector<std::string> rest;
  for (int i = 0; i < 4; ++i) {
    busy.push_back(std::make_unique<Connection>(daemon.port()));
    rest.push_back(BeginSubmission(*busy.back(), station, "EPS-CAP-" + std::to_string(i)));
  }
  for (int i = 0; i < 3; ++i) {
    Connection over(daemon.port());
    std::string body;
    EXPECT_EQ(RawStatus(over, std::chrono::seconds(30), &body), 503);
    EXPECT_NE(body.find("\"busy\""), std::string::npos) << body;
  }
  for (int i = 0; i < 4; ++i) {
    EXPECT_TRUE(busy[i]->WriteRaw(rest[i]));
    const std::optional<Reply> r = busy[i]->ReadReply(std::chrono::seconds(60));
    ASSERT_TRUE(r) << "busy connection " << i << " was closed";
    EXPECT_EQ(r->status, 201) << r->body;
  }
  // The four are idle now (kept alive): a new connection sheds one and is served.
  Connection next(daemon.port());
  EXPECT_EQ(next.Send({"GET", "/healthz", "", "", "", {}}).status, 200);
  const Reply metrics = next.Send({"GET", "/metrics", "", "", "", {}});
  EXPECT_NE(metrics.body.find("\nepsqc_http_connections_refused_total 3\n"), std::string::npos)
      << metrics.body.substr(0, 1500);
  EXPECT_NE(metrics.body.find("\nepsqc_http_connections_shed_total 1\n"), std::string::npos);
  EXPECT_EQ(daemon.Stop(), 0);
}

TEST(HostileWork, HealthzAnswersWhileEveryWorkerChecksFailedUnits) {
  TempDir dir("epsqc_hostile");
  // One worker, and each failed unit's probable-cause search takes its whole second.
  Daemon daemon(dir.path(), {"--workers", "1", "--cause-budget", "1"});
  const std::string station = daemon.Token("station", "st", "L1-EOL-03");
  const std::string unit = SubmissionJson(RackFrictionPulse(), "EPS-W").dump();
  std::vector<std::thread> stations;
  std::atomic<int> answered{0}, pending{6};
  for (int i = 0; i < 6; ++i) {
    stations.emplace_back([&] {
      const Reply r = Post(daemon.port(), kMeasurements, unit, station);
      if (r.status == 201 || r.status == 503) ++answered;
      --pending;
    });
  }
  // Probe while any unit is still being checked (each is a failed unit with a cause search).
  double worst_ms = 0;
  int probes = 0, healthy = 0;
  while (pending > 0) {
    const auto t0 = std::chrono::steady_clock::now();
    const bool ok = Get(daemon.port(), "/healthz").status == 200;
    const double ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    if (pending > 0) {  // still busy when it was answered
      ++probes;
      healthy += ok;
      worst_ms = std::max(worst_ms, ms);
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  for (auto& t : stations) t.join();
  EXPECT_GE(probes, 10) << "the probes did not overlap the checks";
  EXPECT_EQ(healthy, probes);
  EXPECT_EQ(answered, 6);
  // How fast is for the README's load figures, not an assertion (a noisy machine).
  std::cout << "[ healthz ] worst " << worst_ms << " ms of " << probes
            << " probes while the worker was busy\n";
  EXPECT_EQ(daemon.Stop(), 0);
}

TEST(HostileWork, AProfileTooSlowToCheckIsRefusedAtItsDeadline) {
  TempDir dir("epsqc_hostile");
  Daemon daemon(dir.path(), {"--request-deadline", "0.05"});
  const std::string engineer = daemon.Token("engineer", "eng");
  // Within every bound (200 s at 1 kHz is 200 001 samples), but its three benchmark
  // simulations take far longer than 50 ms.
  const std::string draft =
      ProfileDraft([](json& d) { d["tests"]["chirp"]["excitation"]["duration"] = 200; });
  const Reply r = Post(daemon.port(), kProfiles, draft, engineer);
  EXPECT_EQ(r.status, 422) << r.body;
  EXPECT_EQ(r.ErrorCode(), "too_slow");
  EXPECT_EQ(r.Json()["error"]["field"], "tests.chirp");
  EXPECT_EQ(Get(daemon.port(), "/healthz").status, 200);
  const Reply profiles = Get(daemon.port(), kProfiles, engineer);
  EXPECT_EQ(profiles.Json()["profiles"].size(), 1u) << profiles.body;  // only the default
  EXPECT_EQ(daemon.Stop(), 0);
}

TEST(HostileLogin, NextIsOnlyEverALocalPathAndCrossOriginPostsAreRefused) {
  TempDir dir("epsqc_hostile");
  std::ofstream(dir / "epsqc.json") << R"({"metrics_token": true, "session_hours": 8})";
  Daemon daemon(dir.path(), {"--config", (dir / "epsqc.json").string()});
  const std::string viewer = daemon.Token("viewer", "lead");
  const std::string form = "application/x-www-form-urlencoded";
  auto login = [&](const std::string& next, std::map<std::string, std::string> headers = {}) {
    return Send(daemon.port(), {"POST", "/login", "token=" + viewer + "&next=" + next, form, "",
                                std::move(headers)});
  };
  const std::vector<std::pair<std::string, std::string>> nexts = {
      {"%2Freports%2Fshift%3Fdate%3D2026-12-14", "/reports/shift?date=2026-12-14"},
      {"%2F%2Fevil.example%2F", "/"},
      {"https%3A%2F%2Fevil.example", "/"},
      {"%2F%5Cevil.example", "/"},
      {"%2F%09%2Fevil.example", "/"},
      {"%2Fok%0D%0ASet-Cookie%3A%20a%3Db", "/"},
      {"%2Fa%2F%2Fb", "/"},
      {"evil", "/"},
      {"", "/"},
  };
  for (const auto& [next, location] : nexts) {
    SCOPED_TRACE(next);
    const Reply r = login(next);
    ASSERT_EQ(r.status, 303) << r.body;
    EXPECT_EQ(r.Header("Location"), location);
    EXPECT_EQ(r.headers.count("a"), 0u);
    EXPECT_NE(r.Header("Set-Cookie").find("Max-Age=28800"), std::string::npos)
        << r.Header("Set-Cookie");
  }
  const std::string host = "127.0.0.1:" + std::to_string(daemon.port());
  EXPECT_EQ(login("%2F", {{"Origin", "http://" + host}}).status, 303);
  const Reply foreign = login("%2F", {{"Origin", "http://evil.example"}});
  EXPECT_EQ(foreign.status, 403);
  EXPECT_EQ(foreign.ErrorCode(), "cross_origin");
  EXPECT_TRUE(foreign.Header("Set-Cookie").empty());
  EXPECT_EQ(login("%2F", {{"Sec-Fetch-Site", "cross-site"}}).status, 403);
  // A token that is not one never reaches a header.
  const Reply odd =
      Send(daemon.port(), {"POST", "/login", "token=ab%0D%0ASet-Cookie%3A%20x%3Dy", form, "", {}});
  EXPECT_EQ(odd.status, 401);

  const Reply out = Get(daemon.port(), "/logout");
  EXPECT_EQ(out.status, 303);
  EXPECT_EQ(out.Header("Location"), "/login");
  EXPECT_NE(out.Header("Set-Cookie").find("Max-Age=0"), std::string::npos);

  // metrics_token: /metrics takes a token.
  EXPECT_EQ(Get(daemon.port(), "/metrics").status, 401);
  const Reply metrics = Get(daemon.port(), "/metrics", viewer);
  EXPECT_EQ(metrics.status, 200);
  EXPECT_NE(metrics.body.find("epsqc_benchmark_cache_bytes"), std::string::npos);
  EXPECT_EQ(daemon.Stop(), 0);
}

TEST(HostileWork, TheLabQueueIsBoundedAndAJobQueuedOrRunningCanBeCancelled) {
  TempDir dir("epsqc_hostile");
  std::ofstream(dir / "epsqc.json") << R"({"lab_workers": 1, "lab_max_queued": 1})";
  Daemon daemon(dir.path(), {"--config", (dir / "epsqc.json").string()});
  const std::string station = daemon.Token("station", "st", "L1-EOL-03");
  const std::string engineer = daemon.Token("engineer", "eng");
  const Reply unit = Post(daemon.port(), kMeasurements,
                          SubmissionJson(RackFrictionPulse(), "EPS-Q").dump(), station);
  ASSERT_EQ(unit.status, 201) << unit.body;
  const json job = {{"kind", "diagnose"},
                    {"profile", "sp-eps-paper"},
                    {"measurement_ids", {unit.Json()["id"]}},
                    {"deadline", 20}};
  // The longest deadline there is: only a cancel can end it before the poll below gives up.
  json longest = job;
  longest["deadline"] = 600;
  const Reply running = Post(daemon.port(), "/api/v1/lab/jobs", longest.dump(), engineer);
  ASSERT_EQ(running.status, 202) << running.body;
  const std::string running_url =
      "/api/v1/lab/jobs/" + std::to_string(running.Json()["id"].get<int>());
  // Wait until the first runs, so the second surely waits in the queue (a liveness bound of
  // 60 s: a loaded machine may take its time to start the job).
  json first_state;
  for (int i = 0; i < 3000; ++i) {
    first_state = Get(daemon.port(), running_url, engineer).Json();
    if (first_state["state"] == "running") break;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  ASSERT_EQ(first_state["state"], "running") << first_state.dump();
  const Reply queued = Post(daemon.port(), "/api/v1/lab/jobs", job.dump(), engineer);
  ASSERT_EQ(queued.status, 202) << queued.body;
  const Reply full = Post(daemon.port(), "/api/v1/lab/jobs", job.dump(), engineer);
  EXPECT_EQ(full.status, 429) << full.body;
  EXPECT_EQ(full.ErrorCode(), "queue_full");
  EXPECT_FALSE(full.Header("Retry-After").empty());

  const std::string queued_url =
      "/api/v1/lab/jobs/" + std::to_string(queued.Json()["id"].get<int>());
  const Reply cancel = Send(daemon.port(), {"DELETE", queued_url, "", "", engineer, {}});
  ASSERT_EQ(cancel.status, 200) << cancel.body;
  EXPECT_EQ(cancel.Json()["state"], "cancelled");
  EXPECT_EQ(Get(daemon.port(), queued_url, engineer).Json()["state"], "cancelled");
  const Reply again = Send(daemon.port(), {"DELETE", queued_url, "", "", engineer, {}});
  EXPECT_EQ(again.status, 409);
  EXPECT_EQ(again.ErrorCode(), "job_finished");
  // The running one is told to stop: 202, still running, then cancelled with nothing to apply.
  const Reply stop = Send(daemon.port(), {"DELETE", running_url, "", "", engineer, {}});
  ASSERT_EQ(stop.status, 202) << stop.body;
  EXPECT_EQ(stop.Json()["state"], "running");
  EXPECT_EQ(stop.Json()["cancel_requested_by"], "eng");
  const json stopped = AwaitJob(daemon.port(), running_url, engineer);
  EXPECT_EQ(stopped["state"], "cancelled") << stopped.dump();
  EXPECT_EQ(stopped["error"]["code"], "cancelled") << stopped.dump();
  EXPECT_FALSE(stopped.contains("result"));
  const Reply apply = Post(daemon.port(), running_url + "/apply", "{}", engineer);
  EXPECT_EQ(apply.status, 409) << apply.body;
  EXPECT_EQ(apply.ErrorCode(), "job_not_done");
  const Reply none = Send(daemon.port(), {"DELETE", "/api/v1/lab/jobs/999", "", "", engineer, {}});
  EXPECT_EQ(none.status, 404);
  // The queue has room again. A fit with a deadline far too short for it stops there and says so.
  const json fit = {{"kind", "fit"},
                    {"profile", "sp-eps-paper"},
                    {"measurement_ids", {unit.Json()["id"]}},
                    {"free", {"lugre_worm.F_C", "k_r"}},
                    {"deadline", 0.01}};
  const Reply room = Post(daemon.port(), "/api/v1/lab/jobs", fit.dump(), engineer);
  ASSERT_EQ(room.status, 202) << room.body;
  const json cut = AwaitJob(
      daemon.port(), "/api/v1/lab/jobs/" + std::to_string(room.Json()["id"].get<int>()), engineer);
  EXPECT_EQ(cut["state"], "failed") << cut.dump();
  EXPECT_EQ(cut["error"]["code"], "deadline_exceeded") << cut.dump();
  // A running job does not hold the daemon's stop: it is stopped and given back to the queue
  // (jobs live in the database), and the restarted daemon runs it again from the start.
  const Reply last = Post(daemon.port(), "/api/v1/lab/jobs", longest.dump(), engineer);
  ASSERT_EQ(last.status, 202) << last.body;
  const std::string last_url = "/api/v1/lab/jobs/" + std::to_string(last.Json()["id"].get<int>());
  const auto await_running = [&] {  // a liveness bound of 60 s
    json status;
    for (int i = 0; i < 3000; ++i) {
      status = Get(daemon.port(), last_url, engineer).Json();
      if (status["state"] == "running") break;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return status;
  };
  EXPECT_EQ(await_running()["attempts"], 1);
  EXPECT_EQ(daemon.Stop(), 0);
  EXPECT_NE(daemon.Log().find(R"("state":"requeued")"), std::string::npos) << daemon.Log();
  ASSERT_GT(daemon.Restart(), 0);
  const json rerun = await_running();
  EXPECT_EQ(rerun["state"], "running") << rerun.dump();
  EXPECT_EQ(rerun["attempts"], 2) << rerun.dump();
  const Reply end = Send(daemon.port(), {"DELETE", last_url, "", "", engineer, {}});
  EXPECT_EQ(end.status, 202) << end.body;
  EXPECT_EQ(AwaitJob(daemon.port(), last_url, engineer)["state"], "cancelled");
  EXPECT_EQ(daemon.Stop(), 0);
}

// deploy/epsqc.json has every key: the daemon starts with it (db and listen from flags).
TEST(HostileConfig, TheShippedConfigWithEveryKeyStarts) {
  TempDir dir("epsqc_hostile");
  Daemon daemon(dir.path(), {"--config", std::string(EPSQC_SOURCE_DIR) + "/deploy/epsqc.json"});
  ASSERT_GT(daemon.port(), 0);
  EXPECT_EQ(Get(daemon.port(), "/healthz").status, 200);
  EXPECT_EQ(daemon.Stop(), 0);
  // A bound out of range stops the start, naming the field or the flag.
  std::ofstream(dir / "bad.json") << R"({"request_deadline": 0})";
  const RunResult file = RunProgram(
      dir.path(), EPSQC_BINARY,
      {"serve", "--db", (dir / "x.db").string(), "--config", (dir / "bad.json").string()});
  EXPECT_EQ(file.exit_code, 2);
  EXPECT_NE(file.err.find("field request_deadline: must be in (0, 600] seconds"), std::string::npos)
      << file.err;
  const RunResult flag =
      RunProgram(dir.path(), EPSQC_BINARY,
                 {"serve", "--db", (dir / "x.db").string(), "--max-connections", "0"});
  EXPECT_EQ(flag.exit_code, 2);
  EXPECT_NE(flag.err.find("--max-connections: must be 1..100000"), std::string::npos) << flag.err;
}

// A small tmpfs mounted by the test (the tests run as root, as CI does): a real full disk under
// the daemon's database. Unmounted at the end.
class SmallFileSystem {
 public:
  SmallFileSystem(const std::filesystem::path& dir, const std::filesystem::path& at)
      : dir_(dir), at_(at) {
    std::filesystem::create_directories(at);
    const RunResult r =
        RunProgram(dir, "/bin/mount", {"-t", "tmpfs", "-o", "size=1m", "tmpfs", at});
    mounted_ = r.exit_code == 0;
    EXPECT_TRUE(mounted_) << "mounting a tmpfs needs root: " << r.err;
  }
  ~SmallFileSystem() {
    if (mounted_) RunProgram(dir_, "/bin/umount", {"-l", at_});
  }
  bool mounted() const { return mounted_; }
  void Remount(const std::string& options) {
    const RunResult r = RunProgram(dir_, "/bin/mount", {"-o", "remount," + options, at_});
    EXPECT_EQ(r.exit_code, 0) << r.err;
  }

 private:
  std::filesystem::path dir_, at_;
  bool mounted_ = false;
};

TEST(HostileFaults, AFullDiskIs503NothingHalfWrittenAndTheServiceRecovers) {
  TempDir dir("epsqc_hostile");
  SmallFileSystem disk(dir.path(), dir / "var");
  ASSERT_TRUE(disk.mounted());
  Daemon daemon(dir.path());  // its database: var/epsqc.db, on the 1 MiB tmpfs
  const std::string station = daemon.Token("station", "st", "L1-EOL-03");
  const std::string viewer = daemon.Token("viewer", "lead");
  auto count = [&] {
    const Reply r = Get(daemon.port(), "/api/v1/measurements?limit=100000", viewer);
    EXPECT_EQ(r.status, 200) << r.body;
    return r.Json()["count"].get<int>();
  };
  auto submit = [&](int i) {
    return Post(daemon.port(), kMeasurements,
                SubmissionJson(GoodPulse(), "EPS-D" + std::to_string(i), "L1-EOL-03",
                               "key-" + std::to_string(i))
                    .dump(),
                station);
  };
  // Each pulse trace is ~64 KB of samples: the disk is full after a dozen or so.
  int accepted = 0, full_at = -1;
  for (int i = 0; i < 60 && full_at < 0; ++i) {
    const Reply r = submit(i);
    if (r.status == 201) {
      ++accepted;
    } else {
      EXPECT_EQ(r.status, 503) << r.body;
      EXPECT_EQ(r.ErrorCode(), "storage_unavailable") << r.body;
      EXPECT_NE(r.body.find("full"), std::string::npos) << r.body;
      EXPECT_EQ(r.Header("Retry-After"), "5");
      full_at = i;
    }
  }
  ASSERT_GE(full_at, 0) << "1 MiB never filled";
  EXPECT_GT(accepted, 0);
  const Reply sick = Get(daemon.port(), "/healthz");
  EXPECT_EQ(sick.status, 503) << sick.body;
  EXPECT_NE(sick.body.find("writes fail"), std::string::npos) << sick.body;
  EXPECT_EQ(count(), accepted);  // nothing half-written

  // Room again: the same request goes through, and health is back.
  disk.Remount("size=64m");
  const Reply retried = submit(full_at);
  EXPECT_EQ(retried.status, 201) << retried.body;
  EXPECT_EQ(Get(daemon.port(), "/healthz").status, 200);
  EXPECT_EQ(count(), accepted + 1);

  EXPECT_EQ(daemon.Stop(), 0);
  EXPECT_TRUE(db::CheckIntegrity(daemon.db(), true).empty());
}

// An ext4 file system in an image file on a loop device, mounted by the test with
// errors=remount-ro (as plants mount their data disks): Fail() raises a real ext4 error through
// the kernel's own test hook (/sys/fs/ext4/DEV/trigger_fs_error), so the kernel remounts it
// read-only under the running daemon exactly as after a disk error; Repair() is what the
// maintenance does then: unmount, e2fsck, mount again.
class Ext4Image {
 public:
  Ext4Image(const std::filesystem::path& dir, const std::filesystem::path& at)
      : dir_(dir), at_(at), image_(dir / "disk.img") {
    std::filesystem::create_directories(at);
    { std::ofstream(image_).close(); }
    std::filesystem::resize_file(image_, 64u << 20);
    const RunResult mkfs = RunProgram(dir, "/sbin/mkfs.ext4", {"-q", "-F", image_});
    EXPECT_EQ(mkfs.exit_code, 0) << "mkfs.ext4 (e2fsprogs): " << mkfs.err;
    mounted_ = mkfs.exit_code == 0 && Mount();
  }
  ~Ext4Image() {
    if (mounted_) RunProgram(dir_, "/bin/umount", {"-l", at_});
  }
  bool mounted() const { return mounted_; }
  void Fail() {
    const RunResult dev = RunProgram(dir_, "/bin/findmnt", {"-n", "-o", "SOURCE", at_});
    ASSERT_EQ(dev.exit_code, 0) << dev.err;
    const std::string name =
        std::filesystem::path(dev.out.substr(0, dev.out.find('\n'))).filename().string();  // loop0
    std::ofstream hook("/sys/fs/ext4/" + name + "/trigger_fs_error");
    ASSERT_TRUE(hook) << "no ext4 error hook for " << name;
    hook << "epsqc test: the disk under the database failed";
  }
  void Repair() {
    const RunResult off = RunProgram(dir_, "/bin/umount", {at_});
    ASSERT_EQ(off.exit_code, 0) << off.err;
    mounted_ = false;
    // 0: clean, 1: errors corrected (the error flag the failure left).
    const RunResult fsck = RunProgram(dir_, "/sbin/e2fsck", {"-f", "-y", image_});
    EXPECT_LE(fsck.exit_code, 1) << fsck.out << fsck.err;
    mounted_ = Mount();
    ASSERT_TRUE(mounted_);
  }

 private:
  bool Mount() {
    const RunResult r =
        RunProgram(dir_, "/bin/mount", {"-o", "loop,errors=remount-ro", image_, at_});
    EXPECT_EQ(r.exit_code, 0) << "mounting a loop device needs root: " << r.err;
    return r.exit_code == 0;
  }
  std::filesystem::path dir_, at_, image_;
  bool mounted_ = false;
};

TEST(HostileFaults, ADiskGoneReadOnlyIs503NothingHalfWrittenAndARepairedRestartHasEveryUnit) {
  TempDir dir("epsqc_hostile");
  Ext4Image disk(dir.path(), dir / "var");
  ASSERT_TRUE(disk.mounted());
  auto unit = [](int i) {
    return SubmissionJson(GoodPulse(), "EPS-RO" + std::to_string(i), "L1-EOL-03",
                          "ro-key-" + std::to_string(i))
        .dump();
  };
  std::string station, viewer;
  std::vector<json> stored;  // each acknowledged unit as the daemon returns it, with its trace
  {
    Daemon daemon(dir.path());  // its database: var/epsqc.db, on the ext4 image
    station = daemon.Token("station", "st", "L1-EOL-03");
    viewer = daemon.Token("viewer", "lead");
    for (int i = 0; i < 3; ++i) {
      const Reply r = Post(daemon.port(), kMeasurements, unit(i), station);
      ASSERT_EQ(r.status, 201) << r.body;
      stored.push_back(
          Get(daemon.port(),
              "/api/v1/measurements/" + std::to_string(r.Json()["id"].get<int>()) + "?trace=1",
              viewer)
              .Json());
    }
    disk.Fail();
    // Every write is refused as storage trouble, with a retry hint; reads go on.
    for (int i = 3; i < 5; ++i) {
      const Reply r = Post(daemon.port(), kMeasurements, unit(i), station);
      EXPECT_EQ(r.status, 503) << r.body;
      EXPECT_EQ(r.ErrorCode(), "storage_unavailable") << r.body;
      EXPECT_EQ(r.Header("Retry-After"), "5");
    }
    const Reply sick = Get(daemon.port(), "/healthz");
    EXPECT_EQ(sick.status, 503) << sick.body;
    EXPECT_NE(sick.body.find("writes fail"), std::string::npos) << sick.body;
    const Reply list = Get(daemon.port(), "/api/v1/measurements?limit=100", viewer);
    EXPECT_EQ(list.status, 200) << list.body;
    EXPECT_EQ(list.Json()["count"], 3);
    EXPECT_EQ(daemon.Stop(), 0) << daemon.Log();
  }
  // While the disk is read-only, a start is refused with the cause.
  {
    const RunResult r = RunProgram(
        dir.path(), EPSQC_BINARY,
        {"serve", "--db", (dir / "var" / "epsqc.db").string(), "--listen", "127.0.0.1:0"});
    EXPECT_EQ(r.exit_code, 2) << r.out << r.err;
    EXPECT_NE(r.err.find("read-only file system"), std::string::npos) << r.err;
  }
  disk.Repair();
  Daemon daemon(dir.path());
  for (const json& before : stored) {
    const Reply now =
        Get(daemon.port(),
            "/api/v1/measurements/" + std::to_string(before["id"].get<int>()) + "?trace=1", viewer);
    ASSERT_EQ(now.status, 200) << now.body;
    EXPECT_EQ(now.Json(), before) << "an acknowledged unit changed";
  }
  // The refused ones were never stored: their retry is a first submission.
  for (int i = 3; i < 5; ++i) {
    const Reply r = Post(daemon.port(), kMeasurements, unit(i), station);
    EXPECT_EQ(r.status, 201) << r.body;
  }
  EXPECT_EQ(Get(daemon.port(), "/healthz").status, 200);
  EXPECT_EQ(Get(daemon.port(), "/api/v1/measurements?limit=100", viewer).Json()["count"], 5);
  EXPECT_EQ(daemon.Stop(), 0);
  EXPECT_TRUE(db::CheckIntegrity(daemon.db(), true).empty());
}

// Another process (a backup tool, a DBA's shell) holds the write lock past the daemon's busy
// timeout (5 s): the submission is 503 with a retry hint and nothing is stored; once the lock
// goes, the same request goes through.
TEST(HostileFaults, AWriteLockHeldPastTheBusyTimeoutIs503AndTheRetryGoesThrough) {
  TempDir dir("epsqc_hostile");
  Daemon daemon(dir.path());
  const std::string station = daemon.Token("station", "st", "L1-EOL-03");
  const std::string viewer = daemon.Token("viewer", "lead");
  const std::string unit = SubmissionJson(GoodPulse(), "EPS-LOCK", "L1-EOL-03", "lock-key").dump();
  {
    db::Database other(daemon.db());
    other.Execute("BEGIN EXCLUSIVE");
    const Reply r = Post(daemon.port(), kMeasurements, unit, station);
    EXPECT_EQ(r.status, 503) << r.body;
    EXPECT_EQ(r.ErrorCode(), "storage_unavailable") << r.body;
    EXPECT_EQ(r.Header("Retry-After"), "5");
    EXPECT_NE(r.body.find("locked"), std::string::npos) << r.body;
    EXPECT_EQ(Get(daemon.port(), "/healthz").status, 503);
    other.Execute("ROLLBACK");
  }
  const Reply retried = Post(daemon.port(), kMeasurements, unit, station);
  EXPECT_EQ(retried.status, 201) << retried.body;
  EXPECT_EQ(Get(daemon.port(), "/healthz").status, 200);
  EXPECT_EQ(Get(daemon.port(), "/api/v1/measurements", viewer).Json()["count"], 1);
  EXPECT_EQ(daemon.Stop(), 0);
}

// Out of file descriptors (its limit lowered under it with prlimit, as a leak elsewhere or a
// low ulimit would): the daemon backs off instead of spinning on accept, and serves again once
// descriptors are free.
TEST(HostileConnections, OutOfFileDescriptorsTheDaemonBacksOffAndRecovers) {
  TempDir dir("epsqc_hostile");
  Daemon daemon(dir.path());
  ASSERT_EQ(Get(daemon.port(), "/healthz").status, 200);
  const std::string fds = "/proc/" + std::to_string(daemon.pid()) + "/fd";
  const auto open_fds = std::distance(std::filesystem::directory_iterator(fds),
                                      std::filesystem::directory_iterator());
  const std::string limit = std::to_string(open_fds + 8);
  const RunResult lowered =
      RunProgram(dir.path(), "/usr/bin/prlimit",
                 {"--pid", std::to_string(daemon.pid()), "--nofile=" + limit + ":" + limit});
  ASSERT_EQ(lowered.exit_code, 0) << lowered.err;
  // More connections than descriptors left: the kernel's backlog holds the rest. The CPU is
  // measured once the daemon has run out (it logs its first accept failure at once), not
  // after a fixed sleep that a loaded machine may not have used to get there.
  const std::size_t log_at = daemon.Log().size();
  std::vector<std::unique_ptr<Connection>> many;
  for (int i = 0; i < 40; ++i) many.push_back(std::make_unique<Connection>(daemon.port()));
  bool out_of_fds = false;  // a liveness bound (60 s), not a timing check
  for (int i = 0; i < 3000 && !out_of_fds; ++i) {
    out_of_fds = daemon.Log().find("\"event\":\"accept_error\"", log_at) != std::string::npos;
    if (!out_of_fds) std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  ASSERT_TRUE(out_of_fds) << "the daemon never ran out of descriptors:\n" << daemon.Log();
  const double cpu_before = CpuSeconds(daemon.pid());
  std::this_thread::sleep_for(std::chrono::seconds(2));
  const double cpu = CpuSeconds(daemon.pid()) - cpu_before;
  // A spinning accept loop would burn about the whole 2 s; backing off 100 ms, nearly nothing.
  EXPECT_LT(cpu, 0.5) << "the daemon spun on accept while out of descriptors";
  many.clear();
  int status = 0;
  for (int attempt = 0; attempt < 1200 && status != 200; ++attempt) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    try {
      Connection next(daemon.port());
      next.WriteRaw(std::string("GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n"));
      status = RawStatus(next, std::chrono::seconds(5));
    } catch (const std::exception&) {
    }
  }
  EXPECT_EQ(status, 200);
  EXPECT_EQ(daemon.Stop(), 0);
}

TEST(HostileFaults, ACorruptDatabaseIsRefusedAtStartAndNeverWritten) {
  TempDir dir("epsqc_hostile");
  std::string db_path;
  {
    Daemon daemon(dir.path());
    db_path = daemon.db();
    const std::string station = daemon.Token("station", "st", "L1-EOL-03");
    for (int i = 0; i < 3; ++i) {
      ASSERT_EQ(Post(daemon.port(), kMeasurements,
                     SubmissionJson(GoodPulse(), "EPS-X" + std::to_string(i)).dump(), station)
                    .status,
                201);
    }
    ASSERT_EQ(daemon.Stop(), 0);
  }
  ASSERT_TRUE(db::CheckIntegrity(db_path, false).empty());
  // Garbage over the middle of the file (a table's pages), as a failing disk leaves it.
  const auto size = std::filesystem::file_size(db_path);
  ASSERT_GT(size, 8u * 4096);
  {
    std::fstream f(db_path, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(static_cast<std::streamoff>(size / 2 / 4096 * 4096));
    const std::string garbage(3 * 4096, '\xA5');
    f.write(garbage.data(), static_cast<std::streamsize>(garbage.size()));
  }
  const std::string before = ReadFile(db_path);
  const RunResult r =
      RunProgram(dir.path(), EPSQC_BINARY, {"serve", "--db", db_path, "--listen", "127.0.0.1:0"});
  EXPECT_EQ(r.exit_code, 2) << r.out << r.err;
  EXPECT_NE(r.err.find("corrupt"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find(db_path), std::string::npos) << r.err;
  EXPECT_EQ(ReadFile(db_path), before) << "the corrupt file was changed";
}

// SIGKILL at random moments while stations submit: every acknowledged submission is there
// after the restart with the very samples sent, a retry with its idempotency key gets the first
// answer (and never a second measurement), and SQLite's integrity check is clean.
TEST(HostileKill, EveryAcknowledgedSubmissionSurvivesSigkillAndRetriesGetTheFirstAnswer) {
  TempDir dir("epsqc_hostile");
  std::mt19937 rng(20261217);
  struct Sent {
    json body;
    json answer;  // the 201's body; null if none came
  };
  std::map<std::string, Sent> sent;  // by idempotency key
  const Trace& pulse = GoodPulse();
  std::string station_token;
  int acknowledged = 0;
  for (int round = 0; round < 20; ++round) {
    Daemon daemon(dir.path());
    ASSERT_GT(daemon.port(), 0) << "round " << round;
    if (station_token.empty()) station_token = daemon.Token("station", "st", "L1-EOL-03");
    std::atomic<bool> stop{false};
    std::vector<std::pair<std::string, json>> round_sent;
    std::map<std::string, json> round_answers;
    std::mutex m;
    // Two stations, each with its own keep-alive connection, sending until the daemon dies.
    std::vector<std::thread> stations;
    for (int s = 0; s < 2; ++s) {
      stations.emplace_back([&, s] {
        try {
          Connection c(daemon.port());
          for (int i = 0; !stop; ++i) {
            const std::string key =
                "r" + std::to_string(round) + "-s" + std::to_string(s) + "-" + std::to_string(i);
            json body = SubmissionJson(pulse, "EPS-K-" + key, "L1-EOL-03", key);
            {
              std::lock_guard lock(m);
              round_sent.emplace_back(key, body);
            }
            const Reply r = c.Send({"POST", kMeasurements, body.dump(), kJson, station_token, {}});
            if (r.status == 201) {
              std::lock_guard lock(m);
              round_answers[key] = r.Json();
            }
          }
        } catch (const std::exception&) {
          // The daemon was killed mid-request: what was acknowledged is what counts.
        }
      });
    }
    // Once the round has its first acknowledgement (a slow sanitizer build under load may take
    // a while), kill at a seeded random moment.
    for (int wait = 0; wait < 3000; ++wait) {
      {
        std::lock_guard lock(m);
        if (!round_answers.empty()) break;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    std::this_thread::sleep_for(
        std::chrono::milliseconds(std::uniform_int_distribution<int>(0, 400)(rng)));
    daemon.Kill();
    stop = true;
    for (auto& t : stations) t.join();
    for (auto& [key, body] : round_sent) {
      Sent& e = sent[key];
      e.body = body;
      if (round_answers.contains(key)) {
        e.answer = round_answers[key];
        ++acknowledged;
      }
    }
  }
  ASSERT_GE(acknowledged, 20) << "every round should have had an acknowledgement";

  Daemon daemon(dir.path());
  const std::string viewer = daemon.Token("viewer", "lead");
  for (const auto& [key, e] : sent) {
    SCOPED_TRACE(key);
    const Reply retry = Post(daemon.port(), kMeasurements, e.body.dump(), station_token);
    if (!e.answer.is_null()) {
      ASSERT_EQ(retry.status, 200) << retry.body.substr(0, 300);
      EXPECT_EQ(retry.Json(), e.answer);
      const Reply stored = Get(
          daemon.port(),
          "/api/v1/measurements/" + std::to_string(e.answer["id"].get<int>()) + "?trace=1", viewer);
      ASSERT_EQ(stored.status, 200);
      EXPECT_EQ(stored.Json()["channels"], e.body["channels"]) << "samples changed";
    } else {
      // Not acknowledged: stored once (200) or not at all (201 now), never twice.
      EXPECT_TRUE(retry.status == 200 || retry.status == 201) << retry.body.substr(0, 300);
    }
    const Reply units = Get(daemon.port(), "/api/v1/measurements?serial=EPS-K-" + key, viewer);
    EXPECT_EQ(units.Json()["count"], 1);
  }
  std::cout << "[ sigkill ] 20 rounds, " << sent.size() << " submissions sent, " << acknowledged
            << " acknowledged\n";
  EXPECT_EQ(daemon.Stop(), 0);
  EXPECT_TRUE(db::CheckIntegrity(daemon.db(), true).empty());
}

// measured_at must lie in the window around its receipt (default 7 days back, 5 min ahead).
TEST(HostileTimes, AMeasuredAtOutsideTheWindowIsRefusedAndNowIsAccepted) {
  TempDir dir("epsqc_hostile");
  Daemon daemon(dir.path(), {"--measured-at-past-hours", "168"});
  const std::string station = daemon.Token("station", "st", "L1-EOL-03");
  const auto now =
      std::chrono::time_point_cast<std::chrono::milliseconds>(std::chrono::system_clock::now());
  auto at = [&](std::chrono::milliseconds offset) {
    json j = SubmissionJson(GoodPulse(), "EPS-T");
    const auto t = now + offset;
    const auto day = std::chrono::floor<std::chrono::days>(t);
    const std::chrono::year_month_day ymd{day};
    const std::chrono::hh_mm_ss hms{t - day};
    char buf[40];
    std::snprintf(buf, sizeof buf, "%04d-%02u-%02uT%02ld:%02ld:%02ldZ",
                  static_cast<int>(ymd.year()), static_cast<unsigned>(ymd.month()),
                  static_cast<unsigned>(ymd.day()), static_cast<long>(hms.hours().count()),
                  static_cast<long>(hms.minutes().count()),
                  static_cast<long>(hms.seconds().count()));
    j["measured_at"] = buf;
    return Post(daemon.port(), kMeasurements, j.dump(), station);
  };
  using std::chrono::hours;
  using std::chrono::minutes;
  for (const std::chrono::milliseconds offset :
       {std::chrono::milliseconds(-hours(24 * 30)), std::chrono::milliseconds(-hours(24 * 8)),
        std::chrono::milliseconds(minutes(60)), std::chrono::milliseconds(hours(24 * 365))}) {
    const Reply r = at(offset);
    EXPECT_EQ(r.status, 422) << r.body;
    EXPECT_EQ(r.ErrorCode(), "measured_at_out_of_window");
    EXPECT_EQ(r.Json()["error"]["field"], "measured_at");
  }
  EXPECT_EQ(at(std::chrono::milliseconds(-hours(24 * 6))).status, 201);
  EXPECT_EQ(at(std::chrono::milliseconds(minutes(2))).status, 201);
  EXPECT_EQ(at(std::chrono::milliseconds(0)).status, 201);
  EXPECT_EQ(daemon.Stop(), 0);
}

}  // namespace
}  // namespace epsqc::testing
