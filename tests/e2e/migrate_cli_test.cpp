/// `epsqc migrate --from A --to B` as a user runs it: the real binary (EPSQC_BINARY) in a child
/// process, between SQLite files and fresh databases on the run's PostgreSQL server; what it
/// copied is checked through the Store and the checksums (db/copy.hpp).

#include <gtest/gtest.h>

#include <filesystem>
#include <sstream>
#include <string>
#include <vector>

#include "db/copy.hpp"
#include "db/schema.hpp"
#include "db/store.hpp"
#include "tests/support/process_util.hpp"
#include "tests/support/test_postgres.hpp"

#ifndef EPSQC_BINARY
#error "EPSQC_BINARY (path of the epsqc executable) must be defined"
#endif

namespace epsqc {
namespace {

namespace fs = std::filesystem;
using testing::ExpectOneLineError;
using testing::RunProgram;
using testing::RunResult;
using testing::TempDir;

RunResult RunEpsqc(const TempDir& dir, const std::vector<std::string>& args) {
  const fs::path io = dir / "io";
  fs::create_directories(io);
  RunResult r = RunProgram(io, EPSQC_BINARY, args);
  fs::remove_all(io);
  return r;
}

db::Time At(std::int64_t ms) { return db::Time(std::chrono::milliseconds(ms)); }

// A small store: a profile with an active version, a measurement with its result, two tokens
// (one revoked) and their audit rows. Returns the live token's secret.
std::string SmallStore(const std::string& locator) {
  db::Store store(locator);
  store.CreateProfile("sp-eps-paper", "alice", At(1000));
  db::NewProfileVersion v;
  v.model = {{"parameters", {{"J_sw", 0.03}}}};
  v.author = "alice";
  v.comment = "paper";
  v.created_at = At(2000);
  const db::ProfileVersion version = store.AddProfileVersion("sp-eps-paper", v);
  store.ActivateVersion("sp-eps-paper", 1, "alice", At(3000));
  db::Measurement m;
  m.serial = "EPS-2026-000123";
  m.station = "L1-EOL-03";
  m.line = "L1";
  m.test = "pulse";
  m.profile_version_id = version.id;
  m.measured_at = At(4000);
  m.received_at = At(4100);
  m.trace.set_channel("t", {0.0, 0.001, 0.002});
  m.trace.set_channel("T_in", {-0.0, 5e-324, 1.5});
  db::Result r;
  r.verdict = db::Verdict::kPass;
  r.decided_at = At(4200);
  store.RecordMeasurement(m, r, [](std::int64_t id) { return nlohmann::json{{"id", id}}; });
  const auto old = store.CreateToken("old", db::Role::kViewer, std::nullopt, "admin", At(5000));
  store.RevokeToken(old.id, "admin", At(5100));
  return store.CreateToken("L1", db::Role::kStation, "L1-EOL-03", "admin", At(6000)).token;
}

// The lines of stdout that report a table: "NAME ROWS SHA256 CHECK".
std::vector<std::vector<std::string>> TableLines(const std::string& out) {
  std::vector<std::vector<std::string>> rows;
  std::istringstream lines(out);
  std::string line;
  while (std::getline(lines, line)) {
    std::istringstream words(line);
    std::vector<std::string> w;
    for (std::string x; words >> x;) w.push_back(x);
    if (w.size() == 4 && w[2].size() == 64) rows.push_back(w);
  }
  return rows;
}

// postgresql://epsqc:PASSWORD@127.0.0.1:PORT/NAME: the test server trusts every local
// connection, so the password is never asked for; it must never be printed either.
std::string WithPassword(const std::string& uri, const std::string& password) {
  const std::string user = "postgresql://epsqc";
  EXPECT_EQ(uri.rfind(user, 0), 0u) << uri;
  return user + ":" + password + uri.substr(user.size());
}

constexpr const char* kPassword = "s3cret-Pa55word";

TEST(MigrateCli, SqliteToPostgresAndBackReportsEveryTableEqual) {
  TempDir dir;
  const std::string a = (dir / "a.db").string(), c = (dir / "c.db").string();
  const std::string secret = SmallStore(a);
  testing::FreshDatabase pg;
  const std::string uri = WithPassword(pg.uri(), kPassword);

  const RunResult there = RunEpsqc(dir, {"migrate", "--from", a, "--to", uri});
  ASSERT_EQ(there.exit_code, 0) << there.out << there.err;
  EXPECT_TRUE(there.err.empty()) << there.err;
  const auto rows = TableLines(there.out);
  ASSERT_EQ(rows.size(), db::StoreTables().size()) << there.out;
  db::Database source(a);
  const auto sums = db::ChecksumStore(source);
  for (std::size_t i = 0; i < rows.size(); ++i) {
    EXPECT_EQ(rows[i][0], sums[i].table);
    EXPECT_EQ(rows[i][1], std::to_string(sums[i].rows)) << rows[i][0];
    EXPECT_EQ(rows[i][2], sums[i].sha256) << rows[i][0];
    EXPECT_EQ(rows[i][3], "equal") << rows[i][0];
  }
  EXPECT_NE(there.out.find("every table has the same rows and checksum"), std::string::npos)
      << there.out;
  EXPECT_NE(there.out.find("copied measurement_channels: 2 rows"), std::string::npos) << there.out;
  EXPECT_NE(there.out.find("postgresql://epsqc:***@"), std::string::npos) << there.out;
  EXPECT_EQ(there.out.find(kPassword), std::string::npos) << there.out;

  const RunResult back = RunEpsqc(dir, {"migrate", "--from", uri, "--to", "sqlite:" + c});
  ASSERT_EQ(back.exit_code, 0) << back.out << back.err;
  EXPECT_EQ(back.out.find(kPassword), std::string::npos) << back.out;
  db::Store copy(c);
  EXPECT_EQ(copy.Authenticate(secret)->station, "L1-EOL-03");
  EXPECT_EQ(copy.ActiveVersion("sp-eps-paper")->version, 1);
  const auto measurement = copy.GetMeasurement(1);
  ASSERT_TRUE(measurement);
  EXPECT_EQ(std::bit_cast<std::uint64_t>(measurement->trace.channel("T_in")[0]),
            std::bit_cast<std::uint64_t>(-0.0));
  EXPECT_EQ(copy.AuditLog().size(), 6u);
  const auto copied = db::ChecksumStore(copy.database());
  for (std::size_t i = 0; i < sums.size(); ++i) EXPECT_EQ(copied[i].sha256, sums[i].sha256);
}

TEST(MigrateCli, ANonEmptyTargetExits2NamingTheTableAndIsLeftAlone) {
  TempDir dir;
  const std::string a = (dir / "a.db").string(), b = (dir / "b.db").string();
  SmallStore(a);
  testing::FreshDatabase pg;
  const std::string uri = WithPassword(pg.uri(), kPassword);
  ASSERT_EQ(RunEpsqc(dir, {"migrate", "--from", a, "--to", uri}).exit_code, 0);
  db::Database target(pg.uri());
  const auto before = db::ChecksumStore(target);

  // Again into the same database: it has the rows now.
  const RunResult again = RunEpsqc(dir, {"migrate", "--from", a, "--to", uri});
  ExpectOneLineError(
      again, 2,
      {"migrate", "not an empty store", "table profiles has 1 row", "postgresql://epsqc:***@"});
  EXPECT_EQ(again.err.find(kPassword), std::string::npos) << again.err;
  const auto after = db::ChecksumStore(target);
  for (std::size_t i = 0; i < before.size(); ++i) {
    EXPECT_EQ(after[i].rows, before[i].rows) << before[i].table;
    EXPECT_EQ(after[i].sha256, before[i].sha256) << before[i].table;
  }

  // A SQLite target with a token of its own.
  {
    db::Store other(b);
    other.CreateToken("mine", db::Role::kViewer, std::nullopt, "admin", At(1));
  }
  ExpectOneLineError(RunEpsqc(dir, {"migrate", "--from", a, "--to", b}), 2,
                     {b, "table tokens has 1 row"});
  EXPECT_EQ(db::Store(b).ListTokens().size(), 1u);
}

TEST(MigrateCli, AMissingSourceExits2AndCreatesNothing) {
  TempDir dir;
  const fs::path missing = dir / "missing.db", target = dir / "t.db";
  ExpectOneLineError(
      RunEpsqc(dir, {"migrate", "--from", missing.string(), "--to", target.string()}), 2,
      {missing.string(), "--from", "no such file"});
  EXPECT_FALSE(fs::exists(missing));
  EXPECT_FALSE(fs::exists(target));
  ExpectOneLineError(RunEpsqc(dir, {"migrate", "--to", target.string()}), 2, {"--from"});
}

TEST(MigrateCli, ACopyOntoItselfExits2) {
  TempDir dir;
  const std::string a = (dir / "a.db").string();
  SmallStore(a);
  ExpectOneLineError(RunEpsqc(dir, {"migrate", "--from", a, "--to", (dir / "." / "a.db").string()}),
                     2, {"same database"});
}

TEST(MigrateCli, AFailedCopyIntoANewFileLeavesNoFile) {
  // A source the copy refuses (a text where SQLite has an integer column): the new target file
  // is removed again.
  TempDir dir;
  const std::string a = (dir / "a.db").string();
  SmallStore(a);
  db::Database(a).Execute("UPDATE tokens SET revoked_at_ms = 'never' WHERE id = 2");
  const fs::path target = dir / "new.db";
  ExpectOneLineError(RunEpsqc(dir, {"migrate", "--from", a, "--to", target.string()}), 2,
                     {"table tokens, row id 2", "revoked_at_ms"});
  EXPECT_FALSE(fs::exists(target));
  EXPECT_FALSE(fs::exists(target.string() + "-wal"));
}

TEST(MigrateCli, ADifferenceFoundAfterTheCopyExits2NamingTheTable) {
  // A target that changes what it is given (a trigger rewriting a token's name): the copy
  // commits, and reading both back finds the difference.
  TempDir dir;
  const std::string a = (dir / "a.db").string(), b = (dir / "b.db").string();
  SmallStore(a);
  {
    db::Store target(b);
    target.database().Execute(
        "CREATE TRIGGER rename_tokens AFTER INSERT ON tokens BEGIN "
        "UPDATE tokens SET name = name || '!' WHERE id = NEW.id; END");
  }
  const RunResult r = RunEpsqc(dir, {"migrate", "--from", a, "--to", b});
  ExpectOneLineError(
      r, 2,
      {"table tokens differs", "2 rows in the source, 2 in the target", "do not use the target"});
  bool saw = false;
  for (const auto& row : TableLines(r.out)) {
    EXPECT_EQ(row[3], row[0] == "tokens" ? "DIFFERENT" : "equal") << row[0];
    saw = saw || row[0] == "tokens";
  }
  EXPECT_TRUE(saw) << r.out;
}

TEST(MigrateCli, AnUnreachableServerExits2WithoutThePassword) {
  TempDir dir;
  const std::string a = (dir / "a.db").string();
  SmallStore(a);
  // Port 1 on the loopback: nothing listens there. And a URI that libpq cannot parse, whose
  // broken part is the password.
  for (const std::string& uri :
       {std::string("postgresql://epsqc:") + kPassword + "@127.0.0.1:1/x",
        std::string("postgresql://epsqc:") + kPassword + "%zz@127.0.0.1:1/x"}) {
    const RunResult r = RunEpsqc(dir, {"migrate", "--from", a, "--to", uri});
    ExpectOneLineError(r, 2, {"migrate"});
    EXPECT_EQ(r.err.find(kPassword), std::string::npos) << r.err;
    EXPECT_EQ(r.out.find(kPassword), std::string::npos) << r.out;
  }
}

}  // namespace
}  // namespace epsqc
