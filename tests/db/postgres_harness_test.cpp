// The PostgreSQL test harness (tests/support/postgres_server.hpp, test_postgres.hpp) on a real
// server, with libpq directly: a FreshDatabase on the run's shared server holds a table and is
// gone after its object, and servers of the test's own are stopped, killed and restarted.

#include <gtest/gtest.h>
#include <libpq-fe.h>

#include <chrono>
#include <cstdlib>
#include <memory>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "tests/support/postgres_server.hpp"
#include "tests/support/test_postgres.hpp"

namespace {

using epsqc::testing::FreshDatabase;
using epsqc::testing::PostgresError;
using epsqc::testing::PostgresOptions;
using epsqc::testing::PostgresServer;
using epsqc::testing::StopMode;
using epsqc::testing::TestPostgres;

// A libpq connection closed with its object.
struct HarnessConn {
  PGconn* conn;
  explicit HarnessConn(const std::string& uri) : conn(PQconnectdb(uri.c_str())) {}
  ~HarnessConn() { PQfinish(conn); }
  HarnessConn(const HarnessConn&) = delete;
  HarnessConn& operator=(const HarnessConn&) = delete;
  bool ok() const { return PQstatus(conn) == CONNECTION_OK; }
  std::string error() const { return PQerrorMessage(conn); }

  // Runs `sql` with text parameters; each row's columns, or "ERROR: ..." as the only cell.
  std::vector<std::vector<std::string>> Exec(const std::string& sql,
                                             const std::vector<std::string>& params = {}) {
    std::vector<const char*> values;
    for (const std::string& p : params) values.push_back(p.c_str());
    PGresult* r = PQexecParams(conn, sql.c_str(), static_cast<int>(values.size()), nullptr,
                               values.data(), nullptr, nullptr, 0);
    std::vector<std::vector<std::string>> rows;
    const ExecStatusType status = PQresultStatus(r);
    if (status != PGRES_COMMAND_OK && status != PGRES_TUPLES_OK) {
      rows.push_back({"ERROR: " + std::string(PQresultErrorMessage(r))});
    } else {
      for (int i = 0; i < PQntuples(r); ++i) {
        rows.emplace_back();
        for (int j = 0; j < PQnfields(r); ++j) rows.back().emplace_back(PQgetvalue(r, i, j));
      }
    }
    PQclear(r);
    return rows;
  }
};

using Rows = std::vector<std::vector<std::string>>;

TEST(PostgresHarness, FreshDatabaseHoldsATableOverTcpAndTheSocket) {
  FreshDatabase db;
  EXPECT_EQ(db.uri(), "postgresql://epsqc@127.0.0.1:" + std::to_string(TestPostgres().port) + "/" +
                          db.name());
  HarnessConn c(db.uri());
  ASSERT_TRUE(c.ok()) << db.uri() << ": " << c.error();
  EXPECT_EQ(c.Exec("SELECT current_database(), current_user, inet_server_addr()::text"),
            (Rows{{db.name(), "epsqc", "127.0.0.1/32"}}));
  EXPECT_EQ(c.Exec("CREATE TABLE units (serial text PRIMARY KEY, f_c_newton double precision)"),
            Rows{});
  EXPECT_EQ(c.Exec("INSERT INTO units VALUES ($1, $2), ($3, $4)",
                   {"EPS-0001", "1.0005", "EPS-0002", "2.001"}),
            Rows{});
  EXPECT_EQ(c.Exec("SELECT serial, f_c_newton FROM units ORDER BY serial"),
            (Rows{{"EPS-0001", "1.0005"}, {"EPS-0002", "2.001"}}));
  // The same rows through the unix socket (inet_server_addr() is NULL there: not TCP).
  HarnessConn s(db.socket_uri());
  ASSERT_TRUE(s.ok()) << db.socket_uri() << ": " << s.error();
  EXPECT_EQ(s.Exec("SELECT inet_server_addr() IS NULL, count(*) FROM units"), (Rows{{"t", "2"}}));
  // A duplicate key is the server's error, not a silent success.
  const Rows dup = c.Exec("INSERT INTO units VALUES ('EPS-0001', 0)");
  ASSERT_EQ(dup.size(), 1u);
  EXPECT_NE(dup[0][0].find("duplicate key"), std::string::npos) << dup[0][0];
}

TEST(PostgresHarness, FreshDatabaseIsDroppedWithItsObjectEvenWhileConnected) {
  std::string name, uri;
  std::unique_ptr<HarnessConn> still_open;  // outlives the database object
  {
    FreshDatabase db;
    name = db.name();
    uri = db.uri();
    EXPECT_TRUE(TestPostgres().DatabaseExists(name));
    still_open = std::make_unique<HarnessConn>(uri);
    ASSERT_TRUE(still_open->ok()) << still_open->error();
    EXPECT_EQ(still_open->Exec("CREATE TABLE t (x int)"), Rows{});
  }
  EXPECT_FALSE(TestPostgres().DatabaseExists(name));
  // DROP DATABASE ... WITH (FORCE) ended the session that was still open.
  const Rows ended = still_open->Exec("SELECT 1");
  ASSERT_EQ(ended.size(), 1u);
  EXPECT_EQ(ended[0][0].rfind("ERROR: ", 0), 0u) << ended[0][0];
  HarnessConn c(uri);
  EXPECT_EQ(PQstatus(c.conn), CONNECTION_BAD);
  EXPECT_NE(c.error().find("database \"" + name + "\" does not exist"), std::string::npos)
      << c.error();
}

TEST(PostgresHarness, FreshDatabasesAreSeparate) {
  FreshDatabase a, b;
  EXPECT_NE(a.name(), b.name());
  EXPECT_LE(a.name().size(), 63u);  // PostgreSQL's identifier limit: longer would be cut silently
  EXPECT_EQ(a.name().rfind("epsqc_", 0), 0u) << a.name();
  EXPECT_NE(a.name().find("postgresharness_freshdatabasesareseparate"), std::string::npos)
      << a.name();
  HarnessConn ca(a.uri()), cb(b.uri());
  ASSERT_TRUE(ca.ok() && cb.ok()) << ca.error() << cb.error();
  EXPECT_EQ(ca.Exec("CREATE TABLE only_in_a (x int)"), Rows{});
  const Rows missing = cb.Exec("SELECT * FROM only_in_a");
  ASSERT_EQ(missing.size(), 1u);
  EXPECT_NE(missing[0][0].find("does not exist"), std::string::npos) << missing[0][0];
}

// Several threads making and dropping databases at once (ctest -j2 does the same across
// processes): no "being accessed by other users", no name clash.
TEST(PostgresHarness, DatabasesAreMadeAndDroppedConcurrently) {
  constexpr int kThreads = 4, kEach = 3;
  std::vector<std::string> names[kThreads];
  std::vector<std::string> errors[kThreads];
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([t, &names, &errors] {
      for (int i = 0; i < kEach; ++i) {
        try {
          FreshDatabase db;
          names[t].push_back(db.name());
          HarnessConn c(db.uri());
          if (!c.ok()) errors[t].push_back(c.error());
        } catch (const std::exception& e) {
          errors[t].push_back(e.what());
        }
      }
    });
  }
  for (std::thread& th : threads) th.join();
  std::set<std::string> distinct;
  for (int t = 0; t < kThreads; ++t) {
    EXPECT_TRUE(errors[t].empty()) << errors[t].front();
    distinct.insert(names[t].begin(), names[t].end());
  }
  EXPECT_EQ(distinct.size(), static_cast<std::size_t>(kThreads * kEach));
  for (const std::string& name : distinct)
    EXPECT_FALSE(TestPostgres().DatabaseExists(name)) << name;
}

TEST(PostgresHarness, OwnServerRefusesConnectionsWhileStoppedAndKeepsCommittedRows) {
  PostgresServer server;
  std::cout << "initdb " << std::chrono::duration<double>(server.initdb_time()).count()
            << " s, first start " << std::chrono::duration<double>(server.start_time()).count()
            << " s\n";
  EXPECT_NE(server.port(), TestPostgres().port);
  const auto t0 = std::chrono::steady_clock::now();
  server.CreateDatabase("line_7");
  std::cout << "CREATE DATABASE "
            << std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count()
            << " s\n";
  const std::string uri = server.conninfo("line_7");
  {
    HarnessConn c(uri);
    ASSERT_TRUE(c.ok()) << c.error();
    EXPECT_EQ(c.Exec("CREATE TABLE results (serial text, verdict text)"), Rows{});
    EXPECT_EQ(c.Exec("INSERT INTO results VALUES ('EPS-0042', 'fail')"), Rows{});
  }
  server.Stop(StopMode::kFast);
  EXPECT_FALSE(server.running());
  EXPECT_EQ(server.postmaster_pid(), -1);
  {
    HarnessConn down(uri);
    EXPECT_EQ(PQstatus(down.conn), CONNECTION_BAD);
    EXPECT_NE(down.error().find("Connection refused"), std::string::npos) << down.error();
    HarnessConn down_socket(server.socket_conninfo("line_7"));
    EXPECT_EQ(PQstatus(down_socket.conn), CONNECTION_BAD);
  }
  server.Start();
  EXPECT_TRUE(server.running());
  EXPECT_EQ(server.conninfo("line_7"), uri);  // same port after the restart
  HarnessConn up(uri);
  ASSERT_TRUE(up.ok()) << up.error();
  EXPECT_EQ(up.Exec("SELECT serial, verdict FROM results"), (Rows{{"EPS-0042", "fail"}}));
  server.DropDatabase("line_7");
  EXPECT_FALSE(server.address().DatabaseExists("line_7"));
}

// A crash: SIGKILL to every server process. Open connections break, new ones are refused, the
// next start recovers from the WAL (fsync on) and the committed row is there.
TEST(PostgresHarness, OwnServerKilledRecoversCommittedRows) {
  PostgresServer server;
  const std::string uri = server.conninfo();
  HarnessConn c(uri);
  ASSERT_TRUE(c.ok()) << c.error();
  EXPECT_EQ(c.Exec("SHOW fsync"), (Rows{{"on"}}));
  EXPECT_EQ(c.Exec("CREATE TABLE results (serial text)"), Rows{});
  EXPECT_EQ(c.Exec("INSERT INTO results VALUES ('EPS-0043')"), Rows{});
  const pid_t postmaster = server.postmaster_pid();
  ASSERT_GT(postmaster, 0);
  server.Kill();
  EXPECT_FALSE(server.running());
  EXPECT_EQ(server.postmaster_pid(), -1);
  const Rows broken = c.Exec("SELECT 1");
  ASSERT_EQ(broken.size(), 1u);
  EXPECT_EQ(broken[0][0].rfind("ERROR: ", 0), 0u) << broken[0][0];
  EXPECT_EQ(PQstatus(HarnessConn(uri).conn), CONNECTION_BAD);
  server.Start();
  EXPECT_NE(server.postmaster_pid(), postmaster);
  EXPECT_NE(server.LogTail(100).find("not properly shut down; automatic recovery in progress"),
            std::string::npos)
      << server.LogTail(100);
  HarnessConn after(uri);
  ASSERT_TRUE(after.ok()) << after.error();
  EXPECT_EQ(after.Exec("SELECT serial FROM results"), (Rows{{"EPS-0043"}}));
}

TEST(PostgresHarness, ImmediateStopNeedsRecoveryAndDestructorRemovesTheCluster) {
  std::filesystem::path dir;
  {
    PostgresOptions options;
    options.settings = {"max_connections=20"};
    PostgresServer server(options);
    dir = server.dir();
    EXPECT_TRUE(std::filesystem::exists(server.data_dir() / "PG_VERSION"));
    {
      HarnessConn c(server.socket_conninfo());
      ASSERT_TRUE(c.ok()) << c.error();
      EXPECT_EQ(c.Exec("SHOW max_connections"), (Rows{{"20"}}));
    }
    server.Stop(StopMode::kImmediate);
    server.Start();
    EXPECT_NE(server.LogTail(100).find("automatic recovery in progress"), std::string::npos)
        << server.LogTail(100);
    HarnessConn c(server.conninfo());
    EXPECT_TRUE(c.ok()) << c.error();
  }
  EXPECT_FALSE(std::filesystem::exists(dir)) << dir;
}

// A server that cannot start says why: the failure carries the server log's tail.
TEST(PostgresHarness, FailedStartNamesTheServerLogsReason) {
  PostgresOptions options;
  options.settings = {"shared_buffers=lots"};
  try {
    PostgresServer server(options);
    ADD_FAILURE() << "a server with shared_buffers = 'lots' started";
  } catch (const PostgresError& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("pg_ctl start failed"), std::string::npos) << what;
    EXPECT_NE(what.find("invalid value for parameter \"shared_buffers\""), std::string::npos)
        << what;
  }
}

TEST(PostgresHarness, BinDirOverrideWithoutInitdbIsAnError) {
  const char* old = std::getenv("EPSQC_PG_BINDIR");
  const std::string saved = old ? old : "";
  ::setenv("EPSQC_PG_BINDIR", "/nonexistent/epsqc/bin", 1);
  try {
    epsqc::testing::FindPostgresBinDir();
    ADD_FAILURE() << "no error for a bin dir without initdb";
  } catch (const PostgresError& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/epsqc/bin holds no initdb"),
              std::string::npos)
        << e.what();
  }
  if (old) {
    ::setenv("EPSQC_PG_BINDIR", saved.c_str(), 1);
  } else {
    ::unsetenv("EPSQC_PG_BINDIR");
  }
  EXPECT_TRUE(std::filesystem::exists(epsqc::testing::FindPostgresBinDir() / "postgres"));
}

}  // namespace
