/// The daemon on PostgreSQL (issue 13): two `epsqc serve` processes on one database share one
/// record. The same idempotency key sent to both at once is stored once and every sender gets
/// the first answer; what one stores the other reports; and a PostgreSQL restart under load is
/// 503 with Retry-After while it is down, then served again without restarting the daemon.

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "tests/support/daemon_util.hpp"
#include "tests/support/http_client.hpp"
#include "tests/support/postgres_server.hpp"
#include "tests/support/process_util.hpp"
#include "tests/support/station_util.hpp"
#include "tests/support/test_postgres.hpp"

namespace epsqc::testing {
namespace {

using nlohmann::json;

const std::string kSubmit = "/api/v1/measurements";

// Two daemons on one fresh database of the run's PostgreSQL server, and a station token.
class PostgresTwoDaemons : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_GT(a.port(), 0);
    ASSERT_GT(b.port(), 0);
    // Made on one daemon's database, valid on both: tokens live in the shared store.
    station = a.Token("station", "st", "L1-EOL-03");
  }
  TempDir dir{"epsqc_pg_e2e"};
  FreshDatabase database;
  Daemon a{dir.path(), {}, database.uri()};
  Daemon b{dir.path(), {}, database.uri()};
  std::string station;
};

TEST_F(PostgresTwoDaemons, TwoDaemonsOnOneDatabaseStoreEachKeyOnceAndAnswerAlike) {
  const std::string viewer = b.Token("viewer", "lead");

  // Each key is sent four times at the same moment, twice to each daemon.
  constexpr int kKeys = 12, kSenders = 4;
  const Trace& pulse = GoodPulse();
  std::map<std::string, std::vector<Reply>> replies;
  std::mutex m;
  for (int k = 0; k < kKeys; ++k) {
    const std::string key = "race-" + std::to_string(k);
    const std::string body = SubmissionJson(pulse, "EPS-R-" + key, "L1-EOL-03", key).dump();
    std::atomic<int> ready{0};
    std::vector<std::thread> senders;
    for (int s = 0; s < kSenders; ++s) {
      senders.emplace_back([&, s] {
        Connection c(s % 2 == 0 ? a.port() : b.port());
        ++ready;
        while (ready < kSenders) std::this_thread::yield();
        const Reply r = c.Send({"POST", kSubmit, body, "application/json", station, {}});
        std::lock_guard lock(m);
        replies[key].push_back(r);
      });
    }
    for (auto& t : senders) t.join();
  }
  std::set<std::int64_t> ids;
  for (const auto& [key, rs] : replies) {
    SCOPED_TRACE(key);
    ASSERT_EQ(rs.size(), static_cast<std::size_t>(kSenders));
    int created = 0;
    json first;
    for (const Reply& r : rs) {
      ASSERT_TRUE(r.status == 201 || r.status == 200) << r.status << " " << r.body.substr(0, 300);
      if (r.status == 201) {
        ++created;
        first = r.Json();
      }
    }
    ASSERT_EQ(created, 1) << "a key was stored " << created << " times";
    for (const Reply& r : rs) EXPECT_EQ(r.Json(), first) << "a repeat got another answer";
    ids.insert(first["id"].get<std::int64_t>());
    // Stored once, and seen from both daemons.
    for (int port : {a.port(), b.port()}) {
      const Reply units = Get(port, "/api/v1/measurements?serial=EPS-R-" + key, viewer);
      ASSERT_EQ(units.status, 200) << units.body.substr(0, 300);
      EXPECT_EQ(units.Json()["count"], 1);
    }
  }
  EXPECT_EQ(ids.size(), static_cast<std::size_t>(kKeys));
  std::cout << "[ pg race ] " << kKeys << " keys, each sent " << kSenders
            << " times at once to two daemons: each stored once\n";

  // The shift report is the same from either daemon.
  const json ja = ShiftReportOfTheDay(a.port(), viewer);
  EXPECT_EQ(ja, ShiftReportOfTheDay(b.port(), viewer));
  EXPECT_EQ(ja["results"], kKeys) << ja.dump().substr(0, 400);
  EXPECT_EQ(a.Stop(), 0);
  EXPECT_EQ(b.Stop(), 0);
}

// Profile activation is read from the shared store on every submission, so a version activated
// through one daemon is the one the other checks against at once, although the other has the
// old version's benchmark in its cache; and switching back is seen as quickly.
TEST_F(PostgresTwoDaemons, AVersionActivatedThroughOneDaemonIsCheckedAgainstByTheOtherAtOnce) {
  const std::string engineer = a.Token("engineer", "eng");
  // A unit checked through `port`: against `version`, with `verdict`.
  const auto check = [&](int port, const std::string& serial, int version,
                         const std::string& verdict) {
    const Reply r = Post(port, kSubmit, SubmissionJson(GoodPulse(), serial).dump(), station);
    ASSERT_EQ(r.status, 201) << r.body.substr(0, 300);
    EXPECT_EQ(r.Json()["profile_version"], version) << serial;
    EXPECT_EQ(r.Json()["verdict"], verdict) << serial << ": " << r.body.substr(0, 300);
  };
  const auto activate = [&](int port, int version) {
    const Reply r = Post(port, "/api/v1/profiles/sp-eps-paper/activate",
                         json{{"version", version}}.dump(), engineer);
    ASSERT_EQ(r.status, 200) << r.body.substr(0, 300);
  };
  // Both daemons have checked a unit against version 1 (and cached its benchmark).
  for (int port : {a.port(), b.port()}) check(port, "EPS-ACT-1-" + std::to_string(port), 1, "pass");
  // Version 2 with an rms band on T_tb far below what a good unit shows, added and activated
  // through daemon a.
  const Reply v1 = Get(a.port(), "/api/v1/profiles/sp-eps-paper/versions/1", engineer);
  ASSERT_EQ(v1.status, 200) << v1.body.substr(0, 300);
  json v2 = v1.Json();
  v2["tests"]["pulse"]["bands"]["metrics"]["rms"]["T_tb"] = 1e-6;
  ASSERT_EQ(Post(a.port(), "/api/v1/profiles/sp-eps-paper/versions", v2.dump(), engineer).status,
            201);
  activate(a.port(), 2);
  // Daemon b's next submission, with no pause, is checked against version 2.
  check(b.port(), "EPS-ACT-2-B", 2, "fail");
  EXPECT_EQ(Get(b.port(), "/api/v1/profiles/sp-eps-paper/active", engineer).Json(), v2);
  // Back to version 1 through daemon b: daemon a checks against it at once.
  activate(b.port(), 1);
  check(a.port(), "EPS-ACT-3-A", 1, "pass");
  EXPECT_EQ(a.Stop(), 0);
  EXPECT_EQ(b.Stop(), 0);
}

TEST(PostgresDaemons, APostgresqlRestartUnderLoadIs503ThenServedWithoutRestartingTheDaemon) {
  TempDir dir("epsqc_pg_e2e");
  PostgresServer server;  // its own: the shared one must not be stopped
  server.CreateDatabase("epsqc");
  Daemon daemon(dir.path(), {}, server.conninfo("epsqc"));
  ASSERT_GT(daemon.port(), 0);
  const std::string station = daemon.Token("station", "st", "L1-EOL-03");
  const Trace& pulse = GoodPulse();

  std::atomic<bool> stop{false};
  std::mutex m;
  std::map<std::string, json> acknowledged;  // key -> the 201's body
  std::map<std::string, std::string> bodies;
  int unavailable = 0, with_retry_after = 0, other = 0;
  std::thread load([&] {
    for (int i = 0; !stop; ++i) {
      const std::string key = "load-" + std::to_string(i);
      const std::string body = SubmissionJson(pulse, "EPS-L-" + key, "L1-EOL-03", key).dump();
      Reply r;
      try {
        r = Post(daemon.port(), kSubmit, body, station);
      } catch (const std::exception&) {
        continue;
      }
      std::lock_guard lock(m);
      bodies[key] = body;
      if (r.status == 201) {
        acknowledged[key] = r.Json();
      } else if (r.status == 503) {
        ++unavailable;
        if (!r.Header("Retry-After").empty() && r.ErrorCode() == "storage_unavailable") {
          ++with_retry_after;
        }
      } else {
        ++other;
        ADD_FAILURE() << r.status << " " << r.body.substr(0, 300);
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
  });
  const auto count = [&] {
    std::lock_guard lock(m);
    return acknowledged.size();
  };
  for (int wait = 0; wait < 3000 && count() < 3; ++wait) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ASSERT_GE(count(), 3u) << daemon.Log();
  server.Stop(StopMode::kFast);
  for (int wait = 0; wait < 3000; ++wait) {
    {
      std::lock_guard lock(m);
      if (unavailable >= 5) break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  const std::size_t before_restart = count();
  server.Start();
  for (int wait = 0; wait < 3000 && count() < before_restart + 3; ++wait) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  stop = true;
  load.join();
  EXPECT_GE(unavailable, 5) << "no 503 while PostgreSQL was down";
  EXPECT_EQ(with_retry_after, unavailable) << "a 503 without Retry-After or its code";
  EXPECT_EQ(other, 0);
  EXPECT_GE(count(), before_restart + 3) << "not served again after PostgreSQL came back\n"
                                         << daemon.Log().substr(0, 3000);

  // Every acknowledged submission is stored once: its retry gets the first answer.
  for (const auto& [key, answer] : acknowledged) {
    const Reply retry = Post(daemon.port(), kSubmit, bodies[key], station);
    ASSERT_EQ(retry.status, 200) << key << " " << retry.body.substr(0, 300);
    EXPECT_EQ(retry.Json(), answer) << key;
  }
  // The restart shows in the pool's figures: the connections PostgreSQL closed were dropped.
  const Reply metrics = Get(daemon.port(), "/metrics");
  ASSERT_EQ(metrics.status, 200);
  const auto figure = [&](const std::string& name) {
    const auto at = metrics.body.find("\n" + name + " ");
    return at == std::string::npos ? -1.0 : std::stod(metrics.body.substr(at + name.size() + 2));
  };
  EXPECT_GE(figure("epsqc_db_connections_dropped_total"), 1) << metrics.body;
  EXPECT_GE(figure("epsqc_db_connections_opened_total"), 2) << metrics.body;
  EXPECT_GE(figure("epsqc_db_pool_idle_connections"), 0) << metrics.body;
  std::cout << "[ pg restart ] " << acknowledged.size() << " acknowledged, " << unavailable
            << " answered 503 while PostgreSQL was down\n";
  EXPECT_EQ(daemon.Stop(), 0);
}

// A diagnosis started through one daemon, whose daemon is killed while it runs, is taken by the
// other daemon once its heartbeat is older than the lease, finishes there, and is applied and
// overlaid through it: the job lives in the database, not in the daemon that took it first.
TEST(PostgresDaemons, ADiagnosisWhoseDaemonIsKilledFinishesOnTheOther) {
  TempDir dir("epsqc_pg_e2e");
  FreshDatabase database;
  Daemon a(dir.path(), {}, database.uri());
  ASSERT_GT(a.port(), 0);
  const std::string station = a.Token("station", "st", "L1-EOL-03");
  const std::string engineer = a.Token("engineer", "eng");
  for (const char* serial : {"EPS-RF-1", "EPS-RF-2"}) {
    const Reply r =
        Post(a.port(), kSubmit, SubmissionJson(RackFrictionPulse(), serial).dump(), station);
    ASSERT_EQ(r.status, 201) << r.body;
  }
  const Reply started = Post(a.port(), "/api/v1/lab/jobs",
                             json{{"kind", "diagnose"},
                                  {"profile", "sp-eps-paper"},
                                  {"serials", {"EPS-RF-1", "EPS-RF-2"}},
                                  {"deadline", 120}}
                                 .dump(),
                             engineer);
  ASSERT_EQ(started.status, 202) << started.body;
  const std::string url = "/api/v1/lab/jobs/" + std::to_string(started.Json()["id"].get<int>());
  json status;
  for (int i = 0; i < 3000; ++i) {
    status = Get(a.port(), url, engineer).Json();
    if (status["state"] == "running") break;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ASSERT_EQ(status["state"], "running") << status.dump();
  // The second daemon starts only now, so the first one's worker took the job.
  Daemon b(dir.path(), {}, database.uri());
  ASSERT_GT(b.port(), 0);
  EXPECT_EQ(Get(b.port(), url, engineer).Json()["state"], "running") << "b sees a's job";
  a.Kill();
  json done;
  for (int i = 0; i < 12000; ++i) {
    done = Get(b.port(), url, engineer).Json();
    if (done["state"] == "done" || done["state"] == "failed") break;
    std::this_thread::sleep_for(std::chrono::milliseconds(25));
  }
  ASSERT_EQ(done["state"], "done") << done.dump().substr(0, 600) << "\n" << b.Log().substr(0, 2000);
  EXPECT_EQ(done["attempts"], 2) << "run again from the start by the second daemon";
  ASSERT_TRUE(done["result"].contains("candidates")) << done.dump().substr(0, 300);
  EXPECT_FALSE(done["result"]["candidates"].empty());

  const Reply overlay = Get(b.port(), url + "/overlay", engineer);
  EXPECT_EQ(overlay.status, 200) << overlay.body.substr(0, 300);
  const Reply applied = Post(b.port(), url + "/apply", R"({"force": true})", engineer);
  ASSERT_EQ(applied.status, 201) << applied.body;
  EXPECT_EQ(applied.Json()["version"], 2);
  const Reply twice = Post(b.port(), url + "/apply", R"({"force": true})", engineer);
  EXPECT_EQ(twice.status, 409) << twice.body;
  EXPECT_EQ(twice.ErrorCode(), "already_applied");
  const Reply metrics = Get(b.port(), "/metrics");
  EXPECT_NE(metrics.body.find("epsqc_lab_jobs{state=\"done\"} 1\n"), std::string::npos)
      << metrics.body;
  EXPECT_NE(metrics.body.find("epsqc_lab_jobs{state=\"queued\"} 0\n"), std::string::npos);
  // Restarted, the first daemon answers about the job too.
  ASSERT_GT(a.Restart(), 0);
  EXPECT_EQ(Get(a.port(), url, engineer).Json()["applied_version"], 2);
  EXPECT_EQ(a.Stop(), 0);
  EXPECT_EQ(b.Stop(), 0);
}

}  // namespace
}  // namespace epsqc::testing
