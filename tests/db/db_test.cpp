/// Tests of the db layer (db/): the SQLite wrappers, migrations and the Store, each on a
/// private in-memory database and on a real file in a temporary directory (WAL, reopened).

#include <gtest/gtest.h>
#include <unistd.h>

#include <atomic>
#include <bit>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <limits>
#include <memory>
#include <nlohmann/json.hpp>
#include <ostream>
#include <random>
#include <set>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "core/model/profile.hpp"
#include "db/crypto.hpp"
#include "db/database.hpp"
#include "db/schema.hpp"
#include "db/store.hpp"
#include "db/trace_codec.hpp"
#include "tests/support/process_util.hpp"
#include "tests/support/test_postgres.hpp"

namespace epsqc::db {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

// ---------------------------------------------------------------------------------------------
// Helpers

using TempDir = testing::TempDir;

// The single integer a query returns.
std::int64_t QueryInt(Database& db, const std::string& sql) {
  Statement s(db, sql);
  if (!s.Step()) throw std::runtime_error("no row: " + sql);
  return s.ColumnInt(0);
}

Time At(std::int64_t ms) { return Time(std::chrono::milliseconds(ms)); }

// 2026-12-14T06:00:00Z: the start of shift A on the interface's example day.
constexpr std::int64_t kShiftStartMs = 1797228000000;

json ShippedProfile() {
  std::ifstream in(std::string(EPSQC_SOURCE_DIR) + "/profiles/sp-eps-paper.json");
  return json::parse(in);
}

NewProfileVersion VersionOf(const json& profile, const std::string& author, std::int64_t at_ms,
                            const std::string& comment) {
  NewProfileVersion v;
  v.model = profile.at("model");
  v.tests = profile.at("tests");
  v.bands = profile.value("bands", json::object());
  v.author = author;
  v.comment = comment;
  v.created_at = At(at_ms);
  return v;
}

// A trace as a station sends it: t and three channels of seeded pseudo-random samples.
Trace StationTrace(std::uint64_t seed, std::size_t samples) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> gauss(0.0, 1.0);
  Trace trace;
  trace.metadata = {{"test", "pulse"}, {"serial", "EPS-2026-000123"}, {"station", "L1-EOL-03"}};
  std::vector<double> t(samples), t_in(samples), t_tb(samples), theta(samples);
  for (std::size_t i = 0; i < samples; ++i) {
    t[i] = 1e-3 * static_cast<double>(i);
    t_in[i] = gauss(rng);
    t_tb[i] = 0.01 * gauss(rng);
    theta[i] = 1e-3 * gauss(rng);
  }
  trace.set_channel("t", t);
  trace.set_channel("T_in", t_in);
  trace.set_channel("T_tb", t_tb);
  trace.set_channel("theta_sw", theta);
  return trace;
}

// ---------------------------------------------------------------------------------------------
// Fixture: every test runs on `:memory:` and on a file.

enum class Storage { kMemory, kFile, kPostgres };

// Names the backend in test listings (ctest), instead of its bytes.
void PrintTo(Storage storage, std::ostream* out) {
  *out << (storage == Storage::kMemory ? "memory"
           : storage == Storage::kFile ? "file"
                                       : "postgres");
}

class DbTest : public ::testing::TestWithParam<Storage> {
 protected:
  void SetUp() override {
    if (GetParam() == Storage::kPostgres) {
      postgres_ = std::make_unique<testing::FreshDatabase>();
      path_ = postgres_->uri();
    } else {
      path_ = GetParam() == Storage::kMemory ? std::string(Database::kMemory)
                                             : (dir_ / "epsqc.db").string();
    }
    store_ = std::make_unique<Store>(path_);
  }
  void TearDown() override { store_.reset(); }

  bool on_postgres() const { return GetParam() == Storage::kPostgres; }
  bool on_file() const { return GetParam() == Storage::kFile; }
  Store& store() { return *store_; }
  Database& db() { return store_->database(); }

  // A profile with one activated version; returns the version's id.
  std::int64_t ActiveProfileVersion() {
    store().CreateProfile("sp-eps-paper", "alice", At(kShiftStartMs - 3600000));
    const ProfileVersion v = store().AddProfileVersion(
        "sp-eps-paper", VersionOf(ShippedProfile(), "alice", kShiftStartMs - 3500000, "paper"));
    store().ActivateVersion("sp-eps-paper", v.version, "alice", At(kShiftStartMs - 3400000));
    return v.id;
  }

  Measurement UnitMeasurement(std::int64_t version_id, const std::string& serial,
                              std::int64_t measured_ms, const std::string& line = "L1") {
    Measurement m;
    m.serial = serial;
    m.station = line + "-EOL-03";
    m.line = line;
    m.test = "pulse";
    m.profile_version_id = version_id;
    m.measured_at = At(measured_ms);
    m.received_at = At(measured_ms + 1500);
    m.trace = StationTrace(7, 200);
    return m;
  }

  static Result PassResult(std::int64_t decided_ms) {
    Result r;
    r.verdict = Verdict::kPass;
    r.metrics = json{{"T_tb", {{"rms", 0.004}}}};
    r.violations = json::array();
    r.decided_at = At(decided_ms);
    return r;
  }

  static ResponseBuilder Answer(const std::string& verdict) {
    return [verdict](std::int64_t id) {
      return json{{"id", id}, {"verdict", verdict}, {"violations", json::array()}};
    };
  }

  TempDir dir_;
  std::unique_ptr<testing::FreshDatabase> postgres_;  // dropped after the store closes
  std::string path_;
  std::unique_ptr<Store> store_;
};

std::string StorageName(const ::testing::TestParamInfo<Storage>& info) {
  std::ostringstream out;
  PrintTo(info.param, &out);
  return out.str();
}

// Every suite runs on the three: an in-memory SQLite database, a SQLite file, and a fresh
// database on the PostgreSQL server the test run started (tests/support/postgres_server.hpp).
#define EPSQC_DB_SUITE(Suite)                                                                  \
  class Suite : public DbTest {};                                                              \
  INSTANTIATE_TEST_SUITE_P(                                                                    \
      Storage, Suite, ::testing::Values(Storage::kMemory, Storage::kFile, Storage::kPostgres), \
      StorageName)
// SQLite's own wrappers and files (pragmas, the backup API): on the two SQLite storages.
#define EPSQC_SQLITE_SUITE(Suite)                                                               \
  class Suite : public DbTest {};                                                               \
  INSTANTIATE_TEST_SUITE_P(Storage, Suite, ::testing::Values(Storage::kMemory, Storage::kFile), \
                           StorageName)

EPSQC_DB_SUITE(DbWrappers);
EPSQC_SQLITE_SUITE(DbSqlite);
EPSQC_DB_SUITE(DbTransaction);
EPSQC_DB_SUITE(DbMigration);
EPSQC_DB_SUITE(DbProfiles);
EPSQC_DB_SUITE(DbMeasurements);
EPSQC_DB_SUITE(DbTokens);
EPSQC_SQLITE_SUITE(DbBackup);
EPSQC_DB_SUITE(DbJobs);

// ---------------------------------------------------------------------------------------------
// The wrappers

TEST_P(DbSqlite, ConnectionPragmasAreSet) {
  EXPECT_EQ(QueryInt(db(), "PRAGMA foreign_keys"), 1);
  EXPECT_EQ(QueryInt(db(), "PRAGMA synchronous"), 2);  // FULL
  Statement mode(db(), "PRAGMA journal_mode");
  ASSERT_TRUE(mode.Step());
  EXPECT_EQ(mode.ColumnText(0), on_file() ? "wal" : "memory");
}

TEST_P(DbWrappers, BoundValuesRoundTripUnchanged) {
  db().Execute(
      Expanded("CREATE TABLE v (i {{INT}}, d DOUBLE PRECISION, s TEXT, b {{BLOB}}, n TEXT)",
               db().backend()));
  // Text that would break concatenated SQL, and a blob with embedded zero bytes.
  const std::string text = "O'Brien\"; DROP TABLE v; --";
  const std::vector<unsigned char> blob = {0, 1, 0, 255, 39, 0};
  Statement insert(db(), "INSERT INTO v VALUES (?1, ?2, :s, :b, ?5)");
  insert.BindInt(1, std::numeric_limits<std::int64_t>::min())
      .BindDouble(2, 0.1)
      .BindText(":s", text)
      .BindBlob(":b", blob.data(), blob.size())
      .BindNull(5)
      .Run();
  Statement read(db(), "SELECT i, d, s, b, n FROM v");
  ASSERT_TRUE(read.Step());
  EXPECT_EQ(read.ColumnInt(0), std::numeric_limits<std::int64_t>::min());
  EXPECT_EQ(read.ColumnDouble(1), 0.1);
  EXPECT_EQ(read.ColumnText(2), text);
  EXPECT_EQ(read.ColumnBlob(3), blob);
  EXPECT_TRUE(read.ColumnIsNull(4));
  EXPECT_FALSE(read.Step());
  EXPECT_EQ(QueryInt(db(), "SELECT count(*) FROM v"), 1);
}

// SQLite refuses bad SQL when it is prepared; PostgreSQL when it first runs (a statement is
// prepared once its parameters' types are bound): either way, before anything happens, with
// the SQL and the database's own words.
void ExpectRefused(Database& db, const std::string& sql, const std::string& words) {
  try {
    Statement bad(db, sql);
    bad.Step();
    FAIL() << "ran " << sql;
  } catch (const SqlError& e) {
    EXPECT_EQ(e.sql(), sql);
    EXPECT_NE(std::string(e.what()).find(words), std::string::npos) << e.what();
    EXPECT_FALSE(e.is_unavailable()) << e.what();
  }
}

TEST_P(DbWrappers, ErrorsCarryTheSqlAndTheDatabasesMessage) {
  ExpectRefused(db(), "SELECT * FROM no_such_table",
                on_postgres() ? "\"no_such_table\" does not exist" : "no such table");
  ExpectRefused(db(), "SELECT 1; SELECT 2",
                on_postgres() ? "multiple commands" : "more than one statement");
  Statement s(db(), "SELECT ?1");
  EXPECT_THROW(s.BindInt(":missing", 1), SqlError);
  EXPECT_THROW(s.BindInt(2, 1), SqlError);
}

// A migration script is hundreds of lines: its failure names the database's words and the
// script's start on one line, and keeps the whole SQL for whoever needs it.
TEST_P(DbWrappers, AFailingLongScriptIsNamedByItsStartOnOneLine) {
  std::string script = "CREATE TABLE first_of_many (\n  id INTEGER PRIMARY KEY,\n  x TEXT\n);\n";
  for (int i = 0; i < 200; ++i) {
    script += "INSERT INTO first_of_many (id, x) VALUES (" + std::to_string(i) + ", 'row');\n";
  }
  script += "INSERT INTO no_such_table VALUES (1);\n";
  try {
    Transaction tx(db());
    db().Execute(script);
    FAIL() << "ran the script";
  } catch (const SqlError& e) {
    const std::string what = e.what();
    EXPECT_NE(e.sql().find("no_such_table"), std::string::npos);
    EXPECT_NE(what.find(on_postgres() ? "\"no_such_table\" does not exist" : "no such table"),
              std::string::npos)
        << what;
    EXPECT_NE(what.find("CREATE TABLE first_of_many ( id INTEGER PRIMARY KEY, x TEXT );"),
              std::string::npos)
        << what;
    EXPECT_EQ(what.find('\n'), std::string::npos) << what;
    EXPECT_LT(what.size(), 600u) << what;
    EXPECT_NE(what.find(" bytes)"), std::string::npos) << what;
  }
  EXPECT_EQ(QueryInt(db(), on_postgres() ? "SELECT count(*) FROM pg_tables WHERE tablename = "
                                           "'first_of_many'"
                                         : "SELECT count(*) FROM sqlite_master WHERE name = "
                                           "'first_of_many'"),
            0);
  // Short SQL is shown whole, white space runs as one space.
  EXPECT_EQ(SqlError::Excerpt("SELECT 1\n\t FROM  t "), "SELECT 1 FROM t");
  EXPECT_EQ(SqlError::Excerpt(std::string(300, 'x')), std::string(240, 'x') + "... (+60 bytes)");
}

TEST_P(DbWrappers, AValueThatCannotBeStoredIsABadValueNotAnOutage) {
  db().Execute("CREATE TABLE t (s TEXT)");
  const std::string nul("a\0b", 3);
  Statement insert(db(), "INSERT INTO t VALUES (?1)");
  if (on_postgres()) {
    // PostgreSQL keeps no NUL in a text: refused, never cut short at the NUL.
    try {
      insert.BindText(1, nul).Run();
      FAIL() << "stored a NUL byte";
    } catch (const SqlError& e) {
      EXPECT_TRUE(e.is_bad_value()) << e.what();
      EXPECT_FALSE(e.is_unavailable()) << e.what();
    }
    EXPECT_EQ(QueryInt(db(), "SELECT count(*) FROM t"), 0);
  } else {
    insert.BindText(1, nul).Run();
    Statement read(db(), "SELECT s FROM t");
    ASSERT_TRUE(read.Step());
    EXPECT_EQ(read.ColumnText(0), nul);
  }
}

TEST(DbSqliteFile, AFileThatIsNotADatabaseIsRefusedByName) {
  TempDir dir;
  const fs::path path = dir / "not-a-db.db";
  std::ofstream(path) << "t,T_in\n0,0\n this is a CSV file, not SQLite, and long enough to have a "
                         "header SQLite would read ..............................................";
  try {
    Database db(path.string());
    FAIL() << "opened a text file as a database";
  } catch (const SqlError& e) {
    EXPECT_NE(std::string(e.what()).find(path.string()), std::string::npos) << e.what();
  }
}

// ---------------------------------------------------------------------------------------------
// Transactions

TEST_P(DbTransaction, AnExceptionRollsEverythingBack) {
  db().Execute("CREATE TABLE t (x INTEGER)");
  try {
    Transaction tx(db());
    Statement(db(), "INSERT INTO t VALUES (1)").Run();
    Statement(db(), "INSERT INTO t VALUES (2)").Run();
    throw std::runtime_error("the check failed half-way");
  } catch (const std::runtime_error&) {
  }
  EXPECT_FALSE(db().InTransaction());
  EXPECT_EQ(QueryInt(db(), "SELECT count(*) FROM t"), 0);
}

TEST_P(DbTransaction, CommitKeepsAndAnUncommittedScopeDoesNot) {
  db().Execute("CREATE TABLE t (x INTEGER)");
  {
    Transaction tx(db());
    Statement(db(), "INSERT INTO t VALUES (1)").Run();
    tx.Commit();
  }
  {
    Transaction tx(db());
    Statement(db(), "INSERT INTO t VALUES (2)").Run();
  }
  EXPECT_EQ(QueryInt(db(), "SELECT count(*) FROM t"), 1);
  EXPECT_EQ(QueryInt(db(), "SELECT x FROM t"), 1);
}

TEST_P(DbTransaction, ANestedTransactionIsASavepointOfTheOuterOne) {
  db().Execute("CREATE TABLE t (x INTEGER)");
  {
    Transaction outer(db());
    db().Execute("INSERT INTO t VALUES (1)");
    {
      Transaction inner(db());
      db().Execute("INSERT INTO t VALUES (2)");
    }  // rolled back alone
    {
      Transaction inner(db());
      db().Execute("INSERT INTO t VALUES (3)");
      inner.Commit();  // released into the outer transaction
    }
    outer.Commit();
  }
  Statement sum(db(), "SELECT count(*), sum(x) FROM t");
  sum.Step();
  EXPECT_EQ(sum.ColumnInt(0), 2);
  EXPECT_EQ(sum.ColumnInt(1), 4);
  {
    Transaction outer(db());
    Transaction inner(db());
    db().Execute("INSERT INTO t VALUES (5)");
    inner.Commit();
  }  // the outer one rolls back everything, the committed savepoint too
  Statement count(db(), "SELECT count(*) FROM t");
  count.Step();
  EXPECT_EQ(count.ColumnInt(0), 2);
}

TEST_P(DbTransaction, AFailedCommitThrowsAndTheDestructorRollsBackQuietly) {
  // A deferred foreign key is only checked at COMMIT, so Commit() itself fails.
  db().Execute(
      "CREATE TABLE parent (id INTEGER PRIMARY KEY);"
      "CREATE TABLE child (parent_id INTEGER REFERENCES parent (id) DEFERRABLE INITIALLY "
      "DEFERRED)");
  {
    Transaction tx(db());
    Statement(db(), "INSERT INTO child VALUES (42)").Run();
    EXPECT_THROW(tx.Commit(), SqlError);
  }  // must not throw here
  EXPECT_FALSE(db().InTransaction());
  EXPECT_EQ(QueryInt(db(), "SELECT count(*) FROM child"), 0);
}

TEST_P(DbTransaction, AStoreOperationThatThrowsStoresNothing) {
  const std::int64_t version = ActiveProfileVersion();
  Measurement m = UnitMeasurement(version, "EPS-1", kShiftStartMs + 1000);
  m.idempotency_key = "k-1";
  const ResponseBuilder failing = [](std::int64_t) -> json {
    throw std::runtime_error("response could not be built");
  };
  EXPECT_THROW(store().RecordMeasurement(m, PassResult(kShiftStartMs + 2000), failing),
               std::runtime_error);
  EXPECT_EQ(QueryInt(db(), "SELECT count(*) FROM measurements"), 0);
  EXPECT_EQ(QueryInt(db(), "SELECT count(*) FROM measurement_channels"), 0);
  EXPECT_EQ(QueryInt(db(), "SELECT count(*) FROM results"), 0);
  EXPECT_FALSE(store().FindByIdempotencyKey(m.station, "k-1"));
  // The key is still free: the retry is stored as the first.
  const Recorded retry =
      store().RecordMeasurement(m, PassResult(kShiftStartMs + 3000), Answer("pass"));
  EXPECT_FALSE(retry.repeated);
}

// ---------------------------------------------------------------------------------------------
// Migrations

TEST_P(DbMigration, ANewDatabaseIsAtTheLatestVersionAndMigratingAgainDoesNothing) {
  EXPECT_EQ(SchemaVersion(db()), LatestSchemaVersion());
  EXPECT_GE(LatestSchemaVersion(), 1);
  EXPECT_EQ(Migrate(db()), 0);
  EXPECT_EQ(Migrate(db()), 0);
  EXPECT_EQ(SchemaVersion(db()), LatestSchemaVersion());
  for (const char* table : {"profiles", "profile_versions", "measurements", "measurement_channels",
                            "results", "tokens", "audit_log"}) {
    Statement s(db(), on_postgres() ? "SELECT count(*) FROM information_schema.tables "
                                      "WHERE table_schema = current_schema() AND table_name = ?1"
                                    : "SELECT count(*) FROM sqlite_schema WHERE type = 'table' "
                                      "AND name = ?1");
    s.BindText(1, table).Step();
    EXPECT_EQ(s.ColumnInt(0), 1) << table;
  }
}

TEST_P(DbMigration, MigrateAppliesEveryScriptToAnEmptyDatabase) {
  std::unique_ptr<testing::FreshDatabase> empty;
  if (on_postgres()) empty = std::make_unique<testing::FreshDatabase>();
  Database fresh(on_postgres() ? empty->uri()
                 : on_file()   ? (dir_ / "fresh.db").string()
                               : std::string(Database::kMemory));
  EXPECT_EQ(SchemaVersion(fresh), 0);
  EXPECT_EQ(Migrate(fresh), LatestSchemaVersion());
  EXPECT_EQ(SchemaVersion(fresh), LatestSchemaVersion());
  EXPECT_EQ(Migrate(fresh), 0);
}

TEST_P(DbMigration, ADatabaseOfANewerEpsqcIsRefusedAndLeftAlone) {
  const int newer = LatestSchemaVersion() + 1;
  SetSchemaVersion(db(), newer);
  try {
    Migrate(db());
    FAIL() << "migrated a database of a newer epsqc";
  } catch (const SchemaVersionError& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("newer"), std::string::npos) << what;
    EXPECT_NE(what.find(std::to_string(newer)), std::string::npos) << what;
  }
  EXPECT_EQ(SchemaVersion(db()), newer);
  EXPECT_FALSE(db().InTransaction());
  if (on_file() || on_postgres()) {
    store_.reset();
    EXPECT_THROW(Store{path_}, SchemaVersionError);
  }
}

// ---------------------------------------------------------------------------------------------
// Profiles

TEST_P(DbProfiles, VersionsAreNumberedPerProfileAndKeepTheirContent) {
  const json paper = ShippedProfile();
  store().CreateProfile("sp-eps-paper", "alice", At(1000));
  store().CreateProfile("other", "bob", At(1100));
  const ProfileVersion v1 =
      store().AddProfileVersion("sp-eps-paper", VersionOf(paper, "alice", 2000, "paper"));
  json changed = paper;
  changed["model"]["parameters"]["J_sw"] = 0.031;
  changed["bands"] = json{{"T_tb", {{"rms", 0.01}}}};
  const ProfileVersion v2 =
      store().AddProfileVersion("sp-eps-paper", VersionOf(changed, "bob", 3000, "stiffer"));
  const ProfileVersion o1 = store().AddProfileVersion("other", VersionOf(paper, "bob", 3100, ""));
  EXPECT_EQ(v1.version, 1);
  EXPECT_EQ(v2.version, 2);
  EXPECT_EQ(o1.version, 1);

  const auto got = store().GetVersion(v2.id);
  ASSERT_TRUE(got);
  EXPECT_EQ(got->profile_name, "sp-eps-paper");
  EXPECT_EQ(got->version, 2);
  EXPECT_EQ(got->model, changed["model"]);
  EXPECT_EQ(got->tests, paper["tests"]);
  EXPECT_EQ(got->bands, changed["bands"]);
  EXPECT_EQ(got->author, "bob");
  EXPECT_EQ(got->comment, "stiffer");
  EXPECT_EQ(got->created_at, At(3000));
  EXPECT_EQ(store().GetVersion("sp-eps-paper", 1)->model, paper["model"]);
  EXPECT_FALSE(store().GetVersion("sp-eps-paper", 3));
  ASSERT_EQ(store().ListVersions("sp-eps-paper").size(), 2u);
  EXPECT_EQ(store().ListVersions("sp-eps-paper")[1].id, v2.id);

  // The stored document is a profile epsqc can run.
  const Profile parsed = ParseProfile(got->Document(), "db");
  EXPECT_EQ(parsed.name, "sp-eps-paper");
  EXPECT_EQ(parsed.tests.count("pulse"), 1u);

  const auto profiles = store().ListProfiles();
  ASSERT_EQ(profiles.size(), 2u);
  EXPECT_EQ(profiles[1].name, "sp-eps-paper");
  EXPECT_EQ(profiles[1].latest_version, 2);
  EXPECT_FALSE(profiles[1].active_version);
}

TEST_P(DbProfiles, ADocumentIsStoredSplitAndExportedAsImported) {
  json doc = ShippedProfile();
  doc["history"] = json::array({json{{"version", 1}, {"change", "initial"}}});
  doc["description"] = "the paper's unit";
  store().CreateProfile("sp-eps-paper", "alice", At(1000));
  NewProfileVersion v = NewProfileVersion::FromDocument(doc);
  EXPECT_FALSE(v.tests["pulse"].contains("bands"));
  EXPECT_EQ(v.bands["pulse"], doc["tests"]["pulse"]["bands"]);
  EXPECT_EQ(v.extra["description"], "the paper's unit");
  EXPECT_FALSE(v.extra.contains("name"));
  v.author = "alice";
  v.created_at = At(2000);
  const ProfileVersion stored = store().AddProfileVersion("sp-eps-paper", v);
  const auto got = store().GetVersion(stored.id);
  ASSERT_TRUE(got);
  EXPECT_EQ(got->Document(), doc);
}

TEST_P(DbProfiles, AVersionCannotBeChangedOrDeleted) {
  store().CreateProfile("sp-eps-paper", "alice", At(1000));
  const ProfileVersion v1 = store().AddProfileVersion(
      "sp-eps-paper", VersionOf(ShippedProfile(), "alice", 2000, "paper"));
  Statement update(db(), "UPDATE profile_versions SET comment = ?1 WHERE id = ?2");
  update.BindText(1, "rewritten").BindInt(2, v1.id);
  try {
    update.Run();
    FAIL() << "a profile version was updated";
  } catch (const SqlError& e) {
    EXPECT_TRUE(e.is_constraint()) << e.what();
    EXPECT_NE(std::string(e.what()).find("immutable"), std::string::npos) << e.what();
  }
  Statement remove(db(), "DELETE FROM profile_versions WHERE id = ?1");
  remove.BindInt(1, v1.id);
  EXPECT_THROW(remove.Run(), SqlError);
  EXPECT_EQ(store().GetVersion(v1.id)->comment, "paper");
}

TEST_P(DbProfiles, ActivationSwitchesAndIsAudited) {
  const json paper = ShippedProfile();
  store().CreateProfile("sp-eps-paper", "alice", At(1000));
  EXPECT_FALSE(store().ActiveVersion("sp-eps-paper"));
  const ProfileVersion v1 =
      store().AddProfileVersion("sp-eps-paper", VersionOf(paper, "alice", 2000, "a"));
  const ProfileVersion v2 =
      store().AddProfileVersion("sp-eps-paper", VersionOf(paper, "bob", 3000, "b"));
  EXPECT_FALSE(store().ActiveVersion("sp-eps-paper"));  // adding does not activate

  store().ActivateVersion("sp-eps-paper", 1, "carol", At(4000));
  EXPECT_EQ(store().ActiveVersion("sp-eps-paper")->id, v1.id);
  store().ActivateVersion("sp-eps-paper", 2, "carol", At(5000));
  EXPECT_EQ(store().ActiveVersion("sp-eps-paper")->id, v2.id);
  EXPECT_EQ(store().GetProfile("sp-eps-paper")->active_version, 2);

  EXPECT_THROW(store().ActivateVersion("sp-eps-paper", 3, "carol", At(6000)), NotFoundError);
  EXPECT_THROW(store().ActivateVersion("nope", 1, "carol", At(6000)), NotFoundError);
  EXPECT_EQ(store().ActiveVersion("sp-eps-paper")->id, v2.id);

  const auto log = store().AuditLog("sp-eps-paper");
  ASSERT_EQ(log.size(), 5u);  // create, add, add, activate, activate
  EXPECT_EQ(log[0].action, "profile.create");
  EXPECT_EQ(log[0].actor, "alice");
  EXPECT_EQ(log[2].action, "profile.version.add");
  EXPECT_EQ(log[2].actor, "bob");
  EXPECT_EQ(log[2].details.at("version"), 2);
  EXPECT_EQ(log[4].action, "profile.activate");
  EXPECT_EQ(log[4].actor, "carol");
  EXPECT_EQ(log[4].at, At(5000));
  EXPECT_EQ(log[4].details.at("version"), 2);
  EXPECT_EQ(log[4].details.at("previous"), 1);
  EXPECT_EQ(log[4].profile_name, "sp-eps-paper");
}

// Every field of a summary, a version and an audit row, each with its own value, so a column
// read into the wrong field fails here.
TEST_P(DbProfiles, SummariesVersionsAndAuditRowsCarryEveryField) {
  const std::int64_t other_id = store().CreateProfile("aaa-other", "zed", At(500));
  const std::int64_t id = store().CreateProfile("sp-eps-paper", "alice", At(1000));
  NewProfileVersion first = NewProfileVersion::FromDocument(ShippedProfile());
  first.extra = json{{"description", "the paper's unit"}};
  first.author = "bob";
  first.comment = "first";
  first.created_at = At(2000);
  const ProfileVersion v1 = store().AddProfileVersion("sp-eps-paper", first);
  NewProfileVersion second = first;
  second.author = "carol";
  second.comment = "second";
  second.created_at = At(3000);
  second.bands = json{{"pulse", {{"T_tb", {{"rms", 0.02}}}}}};
  store().AddProfileVersion("sp-eps-paper", second);
  store().ActivateVersion("sp-eps-paper", 1, "dave", At(4000));
  store().CreateToken("ci", Role::kViewer, {}, "erin", At(6000));

  const auto p = store().GetProfile("sp-eps-paper");
  ASSERT_TRUE(p);
  EXPECT_EQ(p->id, id);
  EXPECT_EQ(p->name, "sp-eps-paper");
  EXPECT_EQ(p->created_at, At(1000));
  EXPECT_EQ(p->active_version_id, v1.id);
  EXPECT_EQ(p->active_version, 1);
  EXPECT_EQ(p->latest_version, 2);
  const auto all = store().ListProfiles();
  ASSERT_EQ(all.size(), 2u);
  EXPECT_EQ(all[0].id, other_id);
  EXPECT_EQ(all[0].name, "aaa-other");
  EXPECT_EQ(all[0].created_at, At(500));
  EXPECT_FALSE(all[0].active_version_id);
  EXPECT_FALSE(all[0].active_version);
  EXPECT_EQ(all[0].latest_version, 0);

  const auto versions = store().ListVersions("sp-eps-paper");
  ASSERT_EQ(versions.size(), 2u);
  for (const ProfileVersion& got : {versions[0], *store().ActiveVersion("sp-eps-paper")}) {
    EXPECT_EQ(got.id, v1.id);
    EXPECT_EQ(got.profile_id, id);
    EXPECT_EQ(got.profile_name, "sp-eps-paper");
    EXPECT_EQ(got.version, 1);
    EXPECT_EQ(got.model, first.model);
    EXPECT_EQ(got.tests, first.tests);
    EXPECT_EQ(got.bands, first.bands);
    EXPECT_EQ(got.extra, first.extra);
    EXPECT_EQ(got.author, "bob");
    EXPECT_EQ(got.comment, "first");
    EXPECT_EQ(got.created_at, At(2000));
  }
  EXPECT_EQ(versions[1].bands, second.bands);
  EXPECT_EQ(versions[1].author, "carol");

  const auto log = store().AuditLog();
  ASSERT_EQ(log.size(), 6u);  // create, create, add, add, activate, token.create
  EXPECT_EQ(log[1].at, At(1000));
  EXPECT_EQ(log[1].actor, "alice");
  EXPECT_EQ(log[1].action, "profile.create");
  EXPECT_EQ(log[1].profile_name, "sp-eps-paper");
  EXPECT_EQ(log[1].details, (json{{"name", "sp-eps-paper"}}));
  EXPECT_EQ(log[0].profile_name, "aaa-other");
  EXPECT_LT(log[4].id, log[5].id);
  EXPECT_EQ(log[5].at, At(6000));
  EXPECT_EQ(log[5].actor, "erin");
  EXPECT_EQ(log[5].action, "token.create");
  EXPECT_FALSE(log[5].profile_name);
  EXPECT_EQ(log[5].details.at("name"), "ci");
}

TEST_P(DbProfiles, TheActiveVersionMustBeTheProfilesOwn) {
  store().CreateProfile("a", "alice", At(1000));
  store().CreateProfile("b", "alice", At(1000));
  const ProfileVersion b1 =
      store().AddProfileVersion("b", VersionOf(ShippedProfile(), "alice", 2000, ""));
  Statement cross(db(), "UPDATE profiles SET active_version_id = ?1 WHERE name = 'a'");
  cross.BindInt(1, b1.id);
  EXPECT_THROW(cross.Run(), SqlError);
  EXPECT_FALSE(store().ActiveVersion("a"));
}

TEST_P(DbProfiles, NamesAreUniqueAndVersionsNeedAProfile) {
  store().CreateProfile("sp-eps-paper", "alice", At(1000));
  EXPECT_THROW(store().CreateProfile("sp-eps-paper", "bob", At(2000)), ConflictError);
  EXPECT_THROW(store().AddProfileVersion("missing", VersionOf(ShippedProfile(), "bob", 2000, "")),
               NotFoundError);
  EXPECT_EQ(store().ListProfiles().size(), 1u);
  EXPECT_EQ(store().AuditLog().size(), 1u);  // the failed operations left no audit rows
}

// ---------------------------------------------------------------------------------------------
// Measurements and results

TEST_P(DbMeasurements, TheTraceRoundTripsBitForBit) {
  const std::int64_t version = ActiveProfileVersion();
  Measurement m = UnitMeasurement(version, "EPS-2026-000123", kShiftStartMs + 42);
  // Beyond what a CSV would keep: every bit pattern, from a seeded generator, plus the
  // awkward values (signed zero, subnormals, extremes, a NaN payload).
  std::mt19937_64 rng(20261214);
  std::vector<double> raw(1000);
  for (double& x : raw) x = std::bit_cast<double>(rng());
  raw[0] = -0.0;
  raw[1] = std::numeric_limits<double>::denorm_min();
  raw[2] = std::numeric_limits<double>::max();
  raw[3] = -std::numeric_limits<double>::infinity();
  raw[4] = std::bit_cast<double>(std::uint64_t{0x7ff8000000000123});
  raw[5] = 0.1 + 0.2;
  m.trace = StationTrace(11, raw.size());
  m.trace.set_channel("T_in", raw);
  m.trace.set_meta("units", "theta_sw=deg");
  m.idempotency_key = "station-retry-1";
  const Recorded rec = store().RecordMeasurement(m, PassResult(kShiftStartMs + 50), Answer("pass"));

  const auto got = store().GetMeasurement(rec.measurement_id);
  ASSERT_TRUE(got);
  EXPECT_EQ(got->serial, m.serial);
  EXPECT_EQ(got->station, m.station);
  EXPECT_EQ(got->line, m.line);
  EXPECT_EQ(got->test, m.test);
  EXPECT_EQ(got->profile_version_id, version);
  EXPECT_EQ(got->measured_at, m.measured_at);
  EXPECT_EQ(got->received_at, m.received_at);
  EXPECT_EQ(got->idempotency_key, m.idempotency_key);
  EXPECT_EQ(got->trace.metadata, m.trace.metadata);
  ASSERT_EQ(got->trace.channel_names, m.trace.channel_names);
  ASSERT_EQ(got->trace.columns.size(), m.trace.columns.size());
  for (std::size_t c = 0; c < m.trace.columns.size(); ++c) {
    ASSERT_EQ(got->trace.columns[c].size(), m.trace.columns[c].size());
    for (std::size_t i = 0; i < m.trace.columns[c].size(); ++i) {
      ASSERT_EQ(std::bit_cast<std::uint64_t>(got->trace.columns[c][i]),
                std::bit_cast<std::uint64_t>(m.trace.columns[c][i]))
          << m.trace.channel_names[c] << "[" << i << "]";
    }
  }
  // The documented encoding (db/README.md "Trace encoding"), readable without the store.
  Statement blob(db(),
                 "SELECT encoding, samples FROM measurement_channels WHERE measurement_id = ?1 "
                 "AND name = 'T_in'");
  blob.BindInt(1, rec.measurement_id);
  ASSERT_TRUE(blob.Step());
  EXPECT_EQ(blob.ColumnText(0), "f64le-shuffle-deflate");
  const std::vector<double> decoded =
      DecodeSamples(blob.ColumnBlob(1), SampleEncoding::kShuffleDeflate, raw.size());
  ASSERT_EQ(decoded.size(), raw.size());
  for (std::size_t i = 0; i < raw.size(); ++i) {
    ASSERT_EQ(std::bit_cast<std::uint64_t>(decoded[i]), std::bit_cast<std::uint64_t>(raw[i])) << i;
  }
}

// A database of schema version 5 gets its units (version 6) from the results it holds, by the
// one unit verdict: a pulse that failed and a chirp that passed make a failed unit.
TEST(DbUnits, MigratingToVersion6JudgesEveryStoredUnitOverItsPlan) {
  TempDir dir;
  const std::string path = (dir / "v5.db").string();
  {
    Database db(path);
    for (int version = 0; version < 5; ++version) {
      db.Execute(Expanded(Migrations()[static_cast<std::size_t>(version)], Backend::kSqlite));
    }
    SetSchemaVersion(db, 5);
    db.Execute(
        "INSERT INTO profiles (id, name, created_at_ms) VALUES (1, 'p', 0);"
        "INSERT INTO profile_versions (id, profile_id, version, model, tests, bands, author, "
        "comment, created_at_ms, extra) VALUES (1, 1, 1, '{}', '{\"pulse\": {}, \"chirp\": {}}', "
        "'{}', 'a', '', 0, '{\"test_plan\": [\"pulse\", \"chirp\"]}');"
        "INSERT INTO measurements (id, serial, station, line, test, profile_version_id, "
        "measured_at_ms, received_at_ms, metadata, num_samples) VALUES "
        "(1, 'K1', 'S', 'L1', 'pulse', 1, 1000, 1000, '[]', 0),"
        "(2, 'K1', 'S', 'L1', 'chirp', 1, 2000, 2000, '[]', 0),"
        "(3, 'K2', 'S', 'L1', 'pulse', 1, 3000, 3500, '[]', 0);"
        "INSERT INTO results (measurement_id, verdict, metrics, violations, response, "
        "decided_at_ms) VALUES (1, 'fail', '{}', '[]', '{}', 1000), (2, 'pass', '{}', '[]', '{}', "
        "2000), (3, 'pass', '{}', '[]', '{}', 3000);");
  }
  Store store(path);
  EXPECT_EQ(SchemaVersion(store.database()), LatestSchemaVersion());
  const auto k1 = store.GetUnit("K1");
  ASSERT_TRUE(k1);
  EXPECT_EQ(k1->unit.judgement.verdict, UnitVerdict::kFail);
  EXPECT_EQ(k1->unit.judgement.deciding_test, "pulse");
  EXPECT_EQ(k1->unit.plan, (std::vector<std::string>{"pulse", "chirp"}));
  EXPECT_TRUE(k1->probable_causes.empty());
  EXPECT_TRUE(k1->cause_search.is_null());
  const auto k2 = store.GetUnit("K2");
  ASSERT_TRUE(k2);
  EXPECT_EQ(k2->unit.judgement.verdict, UnitVerdict::kIncomplete);
  EXPECT_EQ(k2->unit.judgement.missing, std::vector<std::string>{"chirp"});
  EXPECT_EQ(k2->updated_at, Time(std::chrono::milliseconds(3500)));  // as of its last received measurement
  UnitQuery q;
  q.unit_verdict = UnitVerdict::kFail;
  EXPECT_EQ(store.SearchUnits(q).rows.size(), 2u);
}

// A database of schema version 3 keeps its traces as they were written (raw binary64, 8 bytes a
// sample): migrating to version 4 copies them as they are, and they read back bit for bit.
TEST(DbTraceEncoding, TracesStoredBeforeVersion4ReadBackBitForBit) {
  TempDir dir;
  const std::string path = (dir / "v3.db").string();
  std::vector<double> samples = {-0.0, std::numeric_limits<double>::denorm_min(), 1.5,
                                 std::bit_cast<double>(std::uint64_t{0x7ff8000000000123})};
  {
    Database db(path);
    for (int version = 0; version < 3; ++version) {
      db.Execute(Expanded(Migrations()[static_cast<std::size_t>(version)], Backend::kSqlite));
    }
    SetSchemaVersion(db, 3);
    db.Execute(
        "INSERT INTO profiles (id, name, created_at_ms) VALUES (1, 'p', 0);"
        "INSERT INTO profile_versions (id, profile_id, version, model, tests, bands, author, "
        "comment, created_at_ms) VALUES (1, 1, 1, '{}', '{}', '{}', 'a', '', 0);"
        "INSERT INTO measurements (id, serial, station, line, test, profile_version_id, "
        "measured_at_ms, received_at_ms, metadata, num_samples) VALUES "
        "(1, 'EPS-1', 'S', 'L1', 'pulse', 1, 0, 0, '[]', 4);");
    const std::vector<unsigned char> raw = EncodeSamples(samples, SampleEncoding::kFloat64Le);
    Statement channel(db,
                      "INSERT INTO measurement_channels (measurement_id, position, name, samples) "
                      "VALUES (1, 0, 'T_in', ?1)");
    channel.BindBlob(1, raw.data(), raw.size()).Run();
  }
  Store store(path);
  EXPECT_EQ(SchemaVersion(store.database()), LatestSchemaVersion());
  const auto m = store.GetMeasurement(1);
  ASSERT_TRUE(m);
  ASSERT_EQ(m->trace.columns.size(), 1u);
  ASSERT_EQ(m->trace.columns[0].size(), samples.size());
  for (std::size_t i = 0; i < samples.size(); ++i) {
    EXPECT_EQ(std::bit_cast<std::uint64_t>(m->trace.columns[0][i]),
              std::bit_cast<std::uint64_t>(samples[i]));
  }
  Statement encoding(store.database(), "SELECT encoding FROM measurement_channels");
  ASSERT_TRUE(encoding.Step());
  EXPECT_EQ(encoding.ColumnText(0), "f64le");
}

TEST_P(DbMeasurements, TheResultIsStoredWithTheFirstAnswer) {
  const std::int64_t version = ActiveProfileVersion();
  Result r;
  r.verdict = Verdict::kFail;
  r.metrics = json{{"T_tb", {{"rms", 0.2}}}};
  r.violations = json::array({json{{"channel", "T_tb"}, {"band", "rms"}, {"value", 0.2}}});
  r.decided_at = At(kShiftStartMs + 10);
  const Recorded rec = store().RecordMeasurement(UnitMeasurement(version, "EPS-9", kShiftStartMs),
                                                 r, Answer("fail"));
  EXPECT_FALSE(rec.repeated);
  EXPECT_EQ(rec.response.at("id"), rec.measurement_id);
  const auto got = store().GetResult(rec.measurement_id);
  ASSERT_TRUE(got);
  EXPECT_EQ(got->id, rec.result_id);
  EXPECT_EQ(got->verdict, Verdict::kFail);
  EXPECT_EQ(got->metrics, r.metrics);
  EXPECT_EQ(got->violations, r.violations);
  EXPECT_EQ(got->response, rec.response);
  EXPECT_EQ(got->decided_at, r.decided_at);
  EXPECT_FALSE(store().GetResult(rec.measurement_id + 1));
  EXPECT_FALSE(store().GetMeasurement(rec.measurement_id + 1));
}

TEST_P(DbMeasurements, ARepeatedIdempotencyKeyReturnsTheFirstAnswerAndStoresNothing) {
  const std::int64_t version = ActiveProfileVersion();
  Measurement m = UnitMeasurement(version, "EPS-1", kShiftStartMs + 1000);
  m.idempotency_key = "L1-EOL-03/000123/1";
  const Recorded first =
      store().RecordMeasurement(m, PassResult(kShiftStartMs + 1100), Answer("pass"));
  EXPECT_FALSE(first.repeated);

  // The retry may even come out differently (a new profile version meanwhile): the station
  // still gets the answer it was first given.
  Result other = PassResult(kShiftStartMs + 9000);
  other.verdict = Verdict::kFail;
  const Recorded again = store().RecordMeasurement(m, other, Answer("fail"));
  EXPECT_TRUE(again.repeated);
  EXPECT_EQ(again.measurement_id, first.measurement_id);
  EXPECT_EQ(again.result_id, first.result_id);
  EXPECT_EQ(again.response, first.response);
  EXPECT_EQ(again.response.at("verdict"), "pass");
  EXPECT_EQ(QueryInt(db(), "SELECT count(*) FROM measurements"), 1);
  EXPECT_EQ(QueryInt(db(), "SELECT count(*) FROM results"), 1);

  const auto found = store().FindByIdempotencyKey(m.station, *m.idempotency_key);
  ASSERT_TRUE(found);
  EXPECT_EQ(found->measurement_id, first.measurement_id);
  EXPECT_EQ(found->response, first.response);
  EXPECT_FALSE(store().FindByIdempotencyKey(m.station, "another key"));

  // The key is unique per station only; and requests without a key never collide.
  Measurement elsewhere = m;
  elsewhere.station = "L2-EOL-01";
  EXPECT_FALSE(store().RecordMeasurement(elsewhere, PassResult(0), Answer("pass")).repeated);
  Measurement keyless = m;
  keyless.idempotency_key.reset();
  EXPECT_FALSE(store().RecordMeasurement(keyless, PassResult(0), Answer("pass")).repeated);
  EXPECT_FALSE(store().RecordMeasurement(keyless, PassResult(0), Answer("pass")).repeated);
  EXPECT_EQ(QueryInt(db(), "SELECT count(*) FROM measurements"), 4);
}

TEST_P(DbMeasurements, AnUnknownProfileVersionIsRefused) {
  ActiveProfileVersion();
  EXPECT_THROW(store().RecordMeasurement(UnitMeasurement(999, "EPS-1", kShiftStartMs),
                                         PassResult(kShiftStartMs), Answer("pass")),
               NotFoundError);
  EXPECT_EQ(QueryInt(db(), "SELECT count(*) FROM measurements"), 0);
}

TEST_P(DbMeasurements, ResultsAreListedByTimeRangeAndLine) {
  const std::int64_t version = ActiveProfileVersion();
  const std::int64_t hour = 3600000;
  struct Unit {
    const char* serial;
    std::int64_t at_ms;
    const char* line;
    Verdict verdict;
  };
  const std::vector<Unit> units = {
      {"EPS-0", kShiftStartMs - 1, "L1", Verdict::kPass},     // the shift before
      {"EPS-1", kShiftStartMs, "L1", Verdict::kFail},         // first instant: inside
      {"EPS-1", kShiftStartMs + hour, "L1", Verdict::kPass},  // retested
      {"EPS-2", kShiftStartMs + 2 * hour, "L2", Verdict::kInvalid},
      {"EPS-3", kShiftStartMs + 8 * hour - 1, "L1", Verdict::kPass},  // last instant
      {"EPS-4", kShiftStartMs + 8 * hour, "L1", Verdict::kPass},      // the next shift
  };
  for (const Unit& u : units) {
    Result r = PassResult(u.at_ms);
    r.verdict = u.verdict;
    store().RecordMeasurement(UnitMeasurement(version, u.serial, u.at_ms, u.line), r,
                              Answer(std::string(VerdictName(u.verdict))));
  }
  const auto shift = store().ListResults(At(kShiftStartMs), At(kShiftStartMs + 8 * hour));
  ASSERT_EQ(shift.size(), 4u);
  EXPECT_EQ(shift[0].serial, "EPS-1");
  EXPECT_EQ(shift[0].verdict, Verdict::kFail);
  EXPECT_EQ(shift[0].measured_at, At(kShiftStartMs));
  EXPECT_EQ(shift[1].serial, "EPS-1");
  EXPECT_EQ(shift[1].verdict, Verdict::kPass);
  EXPECT_EQ(shift[2].serial, "EPS-2");
  EXPECT_EQ(shift[2].line, "L2");
  EXPECT_EQ(shift[3].serial, "EPS-3");

  const auto line1 = store().ListResults(At(kShiftStartMs), At(kShiftStartMs + 8 * hour), "L1");
  ASSERT_EQ(line1.size(), 3u);
  for (const ResultRow& row : line1) EXPECT_EQ(row.line, "L1");
  EXPECT_TRUE(store().ListResults(At(kShiftStartMs), At(kShiftStartMs + 8 * hour), "L9").empty());
}

TEST_P(DbMeasurements, MeasurementsAreListedByQueryAndRetestsCounted) {
  const std::int64_t version = ActiveProfileVersion();
  std::vector<std::int64_t> ids;
  for (int k = 0; k < 4; ++k) {
    const std::string serial = k < 3 ? "EPS-7" : "EPS-8";
    ids.push_back(store()
                      .RecordMeasurement(
                          UnitMeasurement(version, serial, kShiftStartMs + k, k == 1 ? "L2" : "L1"),
                          PassResult(kShiftStartMs + k), Answer("pass"))
                      .measurement_id);
  }
  EXPECT_EQ(store().CountAttempts("EPS-7", "pulse"), 3);
  EXPECT_EQ(store().CountAttempts("EPS-8", "pulse"), 1);
  EXPECT_EQ(store().CountAttempts("EPS-7", "chirp"), 0);
  EXPECT_EQ(store().CountAttempts("nobody", "pulse"), 0);

  MeasurementQuery by_serial;
  by_serial.serials = {"EPS-7"};
  const auto rows = store().ListMeasurements(by_serial);
  ASSERT_EQ(rows.size(), 3u);
  EXPECT_EQ(rows[0].id, ids[0]);
  EXPECT_EQ(rows[2].id, ids[2]);
  EXPECT_EQ(rows[0].profile, "sp-eps-paper");
  EXPECT_EQ(rows[0].profile_version, 1);
  EXPECT_EQ(rows[0].verdict, Verdict::kPass);

  MeasurementQuery by_ids;
  by_ids.ids = {ids[3], ids[1]};
  const auto picked = store().ListMeasurements(by_ids);
  ASSERT_EQ(picked.size(), 2u);
  EXPECT_EQ(picked[0].id, ids[1]);
  EXPECT_EQ(picked[1].serial, "EPS-8");

  MeasurementQuery narrow;
  narrow.line = "L1";
  narrow.from = At(kShiftStartMs + 1);
  narrow.limit = 1;
  const auto first_l1 = store().ListMeasurements(narrow);
  ASSERT_EQ(first_l1.size(), 1u);
  EXPECT_EQ(first_l1[0].id, ids[2]);
  MeasurementQuery none;
  none.serials = {"x'); DROP TABLE measurements; --"};
  EXPECT_TRUE(store().ListMeasurements(none).empty());
  EXPECT_EQ(store().CountAttempts("EPS-7", "pulse"), 3);
}

TEST_P(DbMeasurements, ListedResultsCarryTheirViolationsAndTheAnswersMessage) {
  const std::int64_t version = ActiveProfileVersion();
  const json violation = {{"kind", "envelope"},
                          {"name", "T_tb"},
                          {"value", 0.05},
                          {"limit", 0.03},
                          {"t_from", 0.1},
                          {"t_to", 0.4},
                          {"message", "T_tb leaves its envelope"}};
  Result failed = PassResult(kShiftStartMs);
  failed.verdict = Verdict::kFail;
  failed.violations = json::array({violation});
  store().RecordMeasurement(
      UnitMeasurement(version, "EPS-1", kShiftStartMs), failed, [](std::int64_t id) {
        return json{{"id", id}, {"verdict", "fail"}, {"message", "1 band(s) violated"}};
      });
  Result invalid = PassResult(kShiftStartMs + 1);
  invalid.verdict = Verdict::kInvalid;
  store().RecordMeasurement(UnitMeasurement(version, "EPS-2", kShiftStartMs + 1), invalid,
                            [](std::int64_t id) {
                              return json{{"id", id}, {"verdict", "invalid"}, {"message", 42}};
                            });
  store().RecordMeasurement(UnitMeasurement(version, "EPS-3", kShiftStartMs + 2),
                            PassResult(kShiftStartMs + 2), Answer("pass"));

  const auto rows = store().ListResults(At(kShiftStartMs), At(kShiftStartMs + 3));
  ASSERT_EQ(rows.size(), 3u);
  EXPECT_EQ(rows[0].violations, json::array({violation}));
  EXPECT_EQ(rows[0].message, "1 band(s) violated");
  EXPECT_EQ(rows[1].violations, json::array());
  EXPECT_EQ(rows[1].message, "");  // not a string: no message
  EXPECT_EQ(rows[2].violations, json::array());
  EXPECT_EQ(rows[2].message, "");  // the answer has none
}

// The exports' numbers: the attempt the station was answered, and the count an export checks
// its bound with before it reads a row.
TEST_P(DbMeasurements, ListedResultsCarryTheAnswersAttemptAndAreCountedWithoutReadingThem) {
  const std::int64_t version = ActiveProfileVersion();
  const auto answer = [](json attempt) {
    return [attempt](std::int64_t id) {
      json r = {{"id", id}, {"verdict", "pass"}};
      if (!attempt.is_null()) r["attempt"] = attempt;
      return r;
    };
  };
  store().RecordMeasurement(UnitMeasurement(version, "EPS-1", kShiftStartMs, "L1"),
                            PassResult(kShiftStartMs), answer(3));
  store().RecordMeasurement(UnitMeasurement(version, "EPS-2", kShiftStartMs + 1, "L2"),
                            PassResult(kShiftStartMs + 1), answer("3"));  // not an integer
  store().RecordMeasurement(UnitMeasurement(version, "EPS-3", kShiftStartMs + 2, "L1"),
                            PassResult(kShiftStartMs + 2), answer(nullptr));
  const auto rows = store().ListResults(At(kShiftStartMs), At(kShiftStartMs + 3));
  ASSERT_EQ(rows.size(), 3u);
  EXPECT_EQ(rows[0].attempt, 3);
  EXPECT_FALSE(rows[1].attempt);
  EXPECT_FALSE(rows[2].attempt);
  EXPECT_EQ(store().CountResults(At(kShiftStartMs), At(kShiftStartMs + 3)), 3);
  EXPECT_EQ(store().CountResults(At(kShiftStartMs), At(kShiftStartMs + 3), "L1"), 2);
  EXPECT_EQ(store().CountResults(At(kShiftStartMs + 1), At(kShiftStartMs + 2)), 1);
  EXPECT_EQ(store().CountResults(At(kShiftStartMs), At(kShiftStartMs + 3), "L9"), 0);
}

// Every field of every row a measurement is read back as, each with its own value, so a
// column read into the wrong field fails here.
TEST_P(DbMeasurements, StoredAndListedRowsCarryEveryField) {
  const std::int64_t version = ActiveProfileVersion();
  Measurement m;
  m.serial = "EPS-S";
  m.station = "ST-A";
  m.line = "LN-B";
  m.test = "chirp";
  m.profile_version_id = version;
  m.measured_at = At(kShiftStartMs + 5);
  m.received_at = At(kShiftStartMs + 7);
  m.idempotency_key = "key-1";
  m.trace = StationTrace(1, 10);
  Result r;
  r.verdict = Verdict::kFail;
  r.metrics = json{{"T_tb", {{"rms", 0.2}}}};
  r.violations = json::array({json{{"kind", "band"}, {"name", "T_tb"}, {"value", 0.2}}});
  r.decided_at = At(kShiftStartMs + 9);
  const json causes = json::array({json{{"kind", "parameter"}, {"parameter", "J_sw"}}});
  const Recorded rec = store().RecordMeasurement(m, r, [&](std::int64_t id) {
    return json{{"id", id}, {"message", "why"}, {"probable_causes", causes}};
  });
  // A second unit whose answer has causes of another type: none are listed.
  store().RecordMeasurement(UnitMeasurement(version, "EPS-T", kShiftStartMs + 6),
                            PassResult(kShiftStartMs + 8), [](std::int64_t id) {
                              return json{{"id", id}, {"probable_causes", "none"}};
                            });

  const auto got = store().GetMeasurement(rec.measurement_id);
  ASSERT_TRUE(got);
  EXPECT_EQ(got->id, rec.measurement_id);
  EXPECT_EQ(got->serial, "EPS-S");
  EXPECT_EQ(got->station, "ST-A");
  EXPECT_EQ(got->line, "LN-B");
  EXPECT_EQ(got->test, "chirp");
  EXPECT_EQ(got->measured_at, m.measured_at);
  EXPECT_EQ(got->received_at, m.received_at);

  const auto result = store().GetResult(rec.measurement_id);
  ASSERT_TRUE(result);
  EXPECT_EQ(result->id, rec.result_id);
  EXPECT_EQ(result->measurement_id, rec.measurement_id);
  EXPECT_EQ(result->metrics, r.metrics);
  EXPECT_EQ(result->violations, r.violations);
  EXPECT_EQ(result->decided_at, r.decided_at);

  const auto found = store().FindByIdempotencyKey("ST-A", "key-1");
  ASSERT_TRUE(found);
  EXPECT_EQ(found->measurement_id, rec.measurement_id);
  EXPECT_EQ(found->result_id, rec.result_id);
  EXPECT_EQ(found->response, rec.response);
  EXPECT_TRUE(found->repeated);

  MeasurementQuery by_serial;
  by_serial.serials = {"EPS-S"};
  const auto rows = store().ListMeasurements(by_serial);
  ASSERT_EQ(rows.size(), 1u);
  EXPECT_EQ(rows[0].id, rec.measurement_id);
  EXPECT_EQ(rows[0].serial, "EPS-S");
  EXPECT_EQ(rows[0].station, "ST-A");
  EXPECT_EQ(rows[0].line, "LN-B");
  EXPECT_EQ(rows[0].test, "chirp");
  EXPECT_EQ(rows[0].profile, "sp-eps-paper");
  EXPECT_EQ(rows[0].profile_version, 1);
  EXPECT_EQ(rows[0].profile_version_id, version);
  EXPECT_EQ(rows[0].measured_at, m.measured_at);
  EXPECT_EQ(rows[0].verdict, Verdict::kFail);

  const auto results = store().ListResults(At(kShiftStartMs), At(kShiftStartMs + 10));
  ASSERT_EQ(results.size(), 2u);
  EXPECT_EQ(results[0].measurement_id, rec.measurement_id);
  EXPECT_EQ(results[0].serial, "EPS-S");
  EXPECT_EQ(results[0].station, "ST-A");
  EXPECT_EQ(results[0].line, "LN-B");
  EXPECT_EQ(results[0].test, "chirp");
  EXPECT_EQ(results[0].verdict, Verdict::kFail);
  EXPECT_EQ(results[0].measured_at, m.measured_at);
  EXPECT_EQ(results[0].violations, r.violations);
  EXPECT_EQ(results[0].message, "why");
  EXPECT_EQ(results[0].probable_causes, causes);
  EXPECT_EQ(results[1].serial, "EPS-T");
  EXPECT_EQ(results[1].verdict, Verdict::kPass);
  EXPECT_EQ(results[1].probable_causes, json::array());
}

// ---------------------------------------------------------------------------------------------
// Tokens

TEST(DbCrypto, Sha256MatchesTheStandardVectors) {
  EXPECT_EQ(Sha256Hex(""), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  EXPECT_EQ(Sha256Hex("abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
}

TEST(DbCrypto, NewTokensAre256BitHexAndDistinct) {
  const std::string a = NewTokenSecret(), b = NewTokenSecret();
  EXPECT_EQ(a.size(), 64u);
  EXPECT_EQ(a.find_first_not_of("0123456789abcdef"), std::string::npos) << a;
  EXPECT_NE(a, b);
}

TEST_P(DbTokens, OnlyTheHashIsStored) {
  const CreatedToken t =
      store().CreateToken("L1-EOL-03", Role::kStation, "L1-EOL-03", "admin", At(1000));
  Statement row(db(), "SELECT name, role, station, sha256 FROM tokens WHERE id = ?1");
  row.BindInt(1, t.id);
  ASSERT_TRUE(row.Step());
  EXPECT_EQ(row.ColumnText(3), Sha256Hex(t.token));
  EXPECT_NE(row.ColumnText(3), t.token);
  for (int c = 0; c < 4; ++c) {
    EXPECT_EQ(row.ColumnText(c).find(t.token), std::string::npos) << "column " << c;
  }
  // Nor anywhere else, e.g. in the audit log.
  Statement audit(
      db(), "SELECT count(*) FROM audit_log WHERE CAST(details AS TEXT) LIKE '%' || ?1 || '%'");
  audit.BindText(1, t.token).Step();
  EXPECT_EQ(audit.ColumnInt(0), 0);
}

TEST_P(DbTokens, AuthenticateAcceptsTheTokenOnlyUntilRevoked) {
  const CreatedToken station =
      store().CreateToken("L1-EOL-03", Role::kStation, "L1-EOL-03", "admin", At(1000));
  const CreatedToken viewer =
      store().CreateToken("shift-lead", Role::kViewer, {}, "admin", At(1000));

  const auto p = store().Authenticate(station.token);
  ASSERT_TRUE(p);
  EXPECT_EQ(p->token_id, station.id);
  EXPECT_EQ(p->name, "L1-EOL-03");
  EXPECT_EQ(p->role, Role::kStation);
  EXPECT_EQ(p->station, "L1-EOL-03");
  EXPECT_EQ(store().Authenticate(viewer.token)->role, Role::kViewer);
  EXPECT_FALSE(store().Authenticate(viewer.token)->station);

  // Wrong: another secret, a changed character, the stored hash itself, nothing.
  std::string altered = station.token;
  altered[10] = altered[10] == 'a' ? 'b' : 'a';
  EXPECT_FALSE(store().Authenticate(altered));
  EXPECT_FALSE(store().Authenticate(Sha256Hex(station.token)));
  EXPECT_FALSE(store().Authenticate(""));

  store().RevokeToken(station.id, "admin", At(2000));
  EXPECT_FALSE(store().Authenticate(station.token));
  EXPECT_TRUE(store().Authenticate(viewer.token));
  EXPECT_THROW(store().RevokeToken(station.id, "admin", At(3000)), NotFoundError);

  const auto tokens = store().ListTokens();
  ASSERT_EQ(tokens.size(), 2u);
  EXPECT_EQ(tokens[0].revoked_at, At(2000));
  EXPECT_FALSE(tokens[1].revoked_at);
}

TEST_P(DbTokens, ListedTokensCarryEveryField) {
  const CreatedToken a =
      store().CreateToken("line-1", Role::kStation, "L1-EOL-03", "admin", At(1000));
  const CreatedToken b = store().CreateToken("lead", Role::kEngineer, {}, "admin", At(2000));
  store().RevokeToken(b.id, "admin", At(3000));
  const auto tokens = store().ListTokens();
  ASSERT_EQ(tokens.size(), 2u);
  EXPECT_EQ(tokens[0].id, a.id);
  EXPECT_EQ(tokens[0].name, "line-1");
  EXPECT_EQ(tokens[0].role, Role::kStation);
  EXPECT_EQ(tokens[0].station, "L1-EOL-03");
  EXPECT_EQ(tokens[0].created_at, At(1000));
  EXPECT_FALSE(tokens[0].revoked_at);
  EXPECT_EQ(tokens[1].id, b.id);
  EXPECT_EQ(tokens[1].name, "lead");
  EXPECT_EQ(tokens[1].role, Role::kEngineer);
  EXPECT_FALSE(tokens[1].station);
  EXPECT_EQ(tokens[1].created_at, At(2000));
  EXPECT_EQ(tokens[1].revoked_at, At(3000));
}

TEST_P(DbTokens, ALiveNameIsUniqueAndFreeAgainAfterRevocation) {
  const CreatedToken first = store().CreateToken("ci", Role::kEngineer, {}, "admin", At(1000));
  EXPECT_THROW(store().CreateToken("ci", Role::kAdmin, {}, "admin", At(1100)), ConflictError);
  store().RevokeToken(first.id, "admin", At(1200));
  const CreatedToken second = store().CreateToken("ci", Role::kAdmin, {}, "admin", At(1300));
  EXPECT_EQ(store().Authenticate(second.token)->role, Role::kAdmin);
}

TEST(DbRoles, NamesAndOrder) {
  for (Role r : {Role::kViewer, Role::kStation, Role::kEngineer, Role::kAdmin}) {
    EXPECT_EQ(ParseRole(RoleName(r)), r);
  }
  EXPECT_FALSE(ParseRole("root"));
  EXPECT_TRUE(AtLeast(Role::kAdmin, Role::kStation));
  EXPECT_TRUE(AtLeast(Role::kStation, Role::kStation));
  EXPECT_FALSE(AtLeast(Role::kViewer, Role::kStation));
}

// ---------------------------------------------------------------------------------------------
// Backup and restart

// Fills a store with one of everything; returns the token and the measurement id.
std::pair<std::string, std::int64_t> Fill(Store& store) {
  store.CreateProfile("sp-eps-paper", "alice", At(1000));
  const ProfileVersion v =
      store.AddProfileVersion("sp-eps-paper", VersionOf(ShippedProfile(), "alice", 2000, "paper"));
  store.ActivateVersion("sp-eps-paper", 1, "alice", At(3000));
  Measurement m;
  m.serial = "EPS-2026-000123";
  m.station = "L1-EOL-03";
  m.line = "L1";
  m.test = "pulse";
  m.profile_version_id = v.id;
  m.measured_at = At(kShiftStartMs);
  m.received_at = At(kShiftStartMs + 10);
  m.idempotency_key = "k";
  m.trace = StationTrace(3, 500);
  Result r;
  r.verdict = Verdict::kPass;
  r.decided_at = At(kShiftStartMs + 20);
  const Recorded rec = store.RecordMeasurement(m, r, [](std::int64_t id) {
    return json{{"id", id}, {"verdict", "pass"}};
  });
  const CreatedToken t = store.CreateToken("L1-EOL-03", Role::kStation, "L1-EOL-03", "a", At(5));
  return {t.token, rec.measurement_id};
}

// Everything Fill stored is in `store`.
void ExpectFilled(Store& store, const std::string& token, std::int64_t measurement_id) {
  EXPECT_EQ(SchemaVersion(store.database()), LatestSchemaVersion());
  ASSERT_TRUE(store.ActiveVersion("sp-eps-paper"));
  EXPECT_EQ(store.ActiveVersion("sp-eps-paper")->model, ShippedProfile()["model"]);
  EXPECT_EQ(store.AuditLog("sp-eps-paper").size(), 3u);  // create, add, activate
  const auto m = store.GetMeasurement(measurement_id);
  ASSERT_TRUE(m);
  EXPECT_EQ(m->trace.columns, StationTrace(3, 500).columns);
  EXPECT_EQ(store.GetResult(measurement_id)->verdict, Verdict::kPass);
  EXPECT_EQ(store.FindByIdempotencyKey("L1-EOL-03", "k")->measurement_id, measurement_id);
  EXPECT_EQ(store.ListResults(At(kShiftStartMs), At(kShiftStartMs + 1)).size(), 1u);
  ASSERT_TRUE(store.Authenticate(token));
  EXPECT_EQ(store.Authenticate(token)->role, Role::kStation);
}

TEST_P(DbBackup, TheBackupOpensWithTheSameRows) {
  const auto [token, measurement_id] = Fill(store());
  const fs::path out = dir_ / "backup.db";
  store().database().BackupTo(out.string());
  EXPECT_TRUE(fs::exists(out));
  EXPECT_FALSE(fs::exists(out.string() + ".partial"));
  // The source keeps working after the backup.
  store().CreateProfile("after-backup", "alice", At(9000));

  Store copy(out.string());
  ExpectFilled(copy, token, measurement_id);
  EXPECT_FALSE(copy.GetProfile("after-backup"));
}

TEST_P(DbBackup, ABackupReplacesAnOlderOne) {
  const fs::path out = dir_ / "backup.db";
  store().database().BackupTo(out.string());
  const auto [token, measurement_id] = Fill(store());
  store().database().BackupTo(out.string());
  Store copy(out.string());
  ExpectFilled(copy, token, measurement_id);
}

TEST(DbRestart, AReopenedFileKeepsEverything) {
  TempDir dir;
  const std::string path = (dir / "epsqc.db").string();
  std::pair<std::string, std::int64_t> filled;
  {
    Store store(path);
    filled = Fill(store);
  }
  Store reopened(path);
  EXPECT_EQ(Migrate(reopened.database()), 0);
  ExpectFilled(reopened, filled.first, filled.second);
}

// ---------------------------------------------------------------------------------------------
// Statistical process control: one metric of one station's results

TEST_P(DbMeasurements, AMetricsValuesAreListedNewestLastWithWhatWasLeftOutCounted) {
  const std::int64_t version = ActiveProfileVersion();
  const auto record = [&](const std::string& serial, std::int64_t at_ms, Verdict verdict,
                          const json& metrics, const std::string& line = "L1",
                          const std::string& test = "pulse") {
    Measurement m = UnitMeasurement(version, serial, at_ms, line);
    m.station = "L1-EOL-03";
    m.test = test;
    Result r = PassResult(at_ms);
    r.verdict = verdict;
    r.metrics = metrics;
    return store()
        .RecordMeasurement(m, r, Answer(std::string(VerdictName(verdict))))
        .measurement_id;
  };
  const auto with = [](double rms, bool identifiable) {
    return json{{"rms", {{"T_tb", rms}}},
                {"parameters",
                 {{"lugre_worm.F_C", {{"value", 10 * rms}, {"identifiable", identifiable}}}}}};
  };
  const std::int64_t a = record("EPS-A", kShiftStartMs + 3, Verdict::kPass, with(0.003, true));
  const std::int64_t b = record("EPS-B", kShiftStartMs + 1, Verdict::kFail, with(0.009, false));
  record("EPS-C", kShiftStartMs + 2, Verdict::kInvalid, with(0.5, true));  // invalid: no point
  record("EPS-D", kShiftStartMs + 4, Verdict::kPass, json{{"rms", {{"theta_sw", 1e-4}}}});
  record("EPS-E", kShiftStartMs + 5, Verdict::kPass, json{{"rms", {{"T_tb", nullptr}}}});
  record("EPS-F", kShiftStartMs + 6, Verdict::kPass, with(0.004, true), "L2");
  record("EPS-G", kShiftStartMs + 7, Verdict::kPass, with(0.004, true), "L1", "chirp");
  record("EPS-H", kShiftStartMs - 1, Verdict::kPass, with(0.004, true));  // before the period
  const std::int64_t i =
      record("EPS-I", kShiftStartMs + 8, Verdict::kPass, json{{"rms", {{"T_tb", 2}}}});

  MetricPointQuery q;
  q.station = "L1-EOL-03";
  q.test = "pulse";
  q.line = "L1";
  q.from = At(kShiftStartMs);
  q.to = At(kShiftStartMs + 100);
  q.path = {"rms", "T_tb"};
  const MetricPoints rms = store().ListMetricPoints(q);
  ASSERT_EQ(rms.points.size(), 3u);  // in time order, the fail included, an integer as a number
  EXPECT_EQ(rms.points[0].measurement_id, b);
  EXPECT_EQ(rms.points[0].verdict, Verdict::kFail);
  EXPECT_EQ(rms.points[0].value, 0.009);
  EXPECT_EQ(rms.points[0].serial, "EPS-B");
  EXPECT_EQ(rms.points[0].test, "pulse");
  EXPECT_EQ(rms.points[0].line, "L1");
  EXPECT_EQ(rms.points[0].profile_version_id, version);
  EXPECT_EQ(rms.points[0].measured_at, At(kShiftStartMs + 1));
  EXPECT_EQ(rms.points[1].measurement_id, a);
  EXPECT_EQ(rms.points[2].measurement_id, i);
  EXPECT_EQ(rms.points[2].value, 2.0);
  EXPECT_EQ(rms.matched, 3u);
  EXPECT_EQ(rms.invalid, 1u);
  EXPECT_EQ(rms.without_value, 2u);  // EPS-D has no T_tb, EPS-E a null
  EXPECT_EQ(rms.excluded, 0u);

  // The newest 2 of 3; without a line and test, EPS-F (L2) and EPS-G (chirp) are in.
  q.limit = 2;
  const MetricPoints newest = store().ListMetricPoints(q);
  ASSERT_EQ(newest.points.size(), 2u);
  EXPECT_EQ(newest.points[0].measurement_id, a);
  EXPECT_EQ(newest.matched, 3u);
  q.limit = 100;
  q.line.reset();
  q.test.reset();
  EXPECT_EQ(store().ListMetricPoints(q).points.size(), 5u);

  // A parameter estimate that is not identifiable is left out and counted.
  q.path = {"parameters", "lugre_worm.F_C", "value"};
  q.exclude_if_false = {"parameters", "lugre_worm.F_C", "identifiable"};
  const MetricPoints friction = store().ListMetricPoints(q);
  EXPECT_EQ(friction.points.size(), 3u);  // A, F, G
  EXPECT_EQ(friction.excluded, 1u);       // B
  EXPECT_EQ(friction.points[0].value, 0.03);

  // Another station, a hostile name: nothing.
  q.station = "x'); DROP TABLE results; --";
  EXPECT_TRUE(store().ListMetricPoints(q).points.empty());

  // The groups of the period: one per station, test and version, with the newest metrics.
  const auto groups = store().ListMetricGroups(At(kShiftStartMs), At(kShiftStartMs + 100),
                                               std::nullopt, std::nullopt, 100);
  ASSERT_EQ(groups.size(), 2u);
  EXPECT_EQ(groups[0].test, "chirp");
  EXPECT_EQ(groups[1].test, "pulse");
  EXPECT_EQ(groups[1].station, "L1-EOL-03");
  EXPECT_EQ(groups[1].profile_version_id, version);
  EXPECT_EQ(groups[1].results, 6u);  // A, B, D, E, F, I
  EXPECT_EQ(groups[1].invalid, 1u);
  EXPECT_EQ(groups[1].first, At(kShiftStartMs + 1));
  EXPECT_EQ(groups[1].last, At(kShiftStartMs + 8));
  EXPECT_EQ(groups[1].newest_metrics, (json{{"rms", {{"T_tb", 2}}}}));
  EXPECT_EQ(store()
                .ListMetricGroups(At(kShiftStartMs), At(kShiftStartMs + 100), std::nullopt,
                                  std::string("L2"), 100)
                .size(),
            1u);
  EXPECT_EQ(store()
                .ListMetricGroups(At(kShiftStartMs), At(kShiftStartMs + 100), std::nullopt,
                                  std::nullopt, 1)
                .size(),
            1u);
  EXPECT_TRUE(store()
                  .ListMetricGroups(At(kShiftStartMs), At(kShiftStartMs + 100),
                                    std::string("L9-EOL-01"), std::nullopt, 100)
                  .empty());
  EXPECT_TRUE(store().HasStation("L1-EOL-03"));
  EXPECT_FALSE(store().HasStation("L9-EOL-01"));
}

TEST(DbRestart, TwoConnectionsToOneFileSeeEachOthersCommits) {
  // The daemon and `epsqc token create` (or a backup) share the file: WAL lets both work.
  TempDir dir;
  const std::string path = (dir / "epsqc.db").string();
  Store daemon(path);
  Store cli(path);
  const CreatedToken t = cli.CreateToken("late", Role::kViewer, {}, "cli", At(1));
  EXPECT_TRUE(daemon.Authenticate(t.token));
  const auto [token, measurement_id] = Fill(daemon);
  ExpectFilled(cli, token, measurement_id);
}

// ---------------------------------------------------------------------------------------------
// Jobs

NewJob DiagnoseJob(std::int64_t created_ms) {
  NewJob j;
  j.kind = "diagnose";
  j.owner = "eve";
  j.profile = "sp-eps-paper";
  j.request = json{{"measurement_ids", {1, 2, 3}}, {"parameters", true}};
  j.deadline_seconds = 30;
  j.created_at = At(created_ms);
  return j;
}

TEST_P(DbJobs, AJobIsQueuedClaimedOnceBeatAndFinished) {
  const auto id = store().EnqueueJob(DiagnoseJob(1000), 4);
  ASSERT_TRUE(id);
  const auto queued = store().GetJob(*id, true);
  ASSERT_TRUE(queued);
  EXPECT_EQ(queued->state, "queued");
  EXPECT_EQ(queued->request["measurement_ids"], json({1, 2, 3}));
  EXPECT_TRUE(queued->result.is_null());

  const auto claimed = store().ClaimJob("daemon-a", At(2000), At(0), 3);
  ASSERT_TRUE(claimed);
  EXPECT_EQ(claimed->id, *id);
  EXPECT_EQ(claimed->state, "running");
  EXPECT_EQ(claimed->worker, "daemon-a");
  EXPECT_EQ(claimed->attempts, 1);
  EXPECT_FALSE(store().ClaimJob("daemon-b", At(2001), At(0), 3)) << "claimed twice";

  const JobBeat beat = store().HeartbeatJob(*id, "daemon-a", At(3000), 0.5, "half");
  EXPECT_TRUE(beat.ours);
  EXPECT_FALSE(beat.cancel_requested_by);
  EXPECT_FALSE(store().HeartbeatJob(*id, "daemon-b", At(3000), 0.9, "not mine").ours);
  EXPECT_EQ(store().GetJob(*id, false)->progress_text, "half");

  const json result = {{"verdict", "explained"}, {"candidates", json::array({1.5, -0.0})}};
  EXPECT_FALSE(store().FinishJob(*id, "daemon-b", "done", At(4000), result, nullptr, nullptr));
  EXPECT_TRUE(store().FinishJob(*id, "daemon-a", "done", At(4000), result, nullptr,
                                json{{"noise", {{"T_tb", 0.005}}}}));
  const auto done = store().GetJob(*id, true);
  EXPECT_EQ(done->state, "done");
  EXPECT_EQ(done->progress, 1);
  EXPECT_EQ(done->result, result);
  EXPECT_EQ(done->artifacts["noise"]["T_tb"], 0.005);
  EXPECT_EQ(done->finished_at, At(4000));
  EXPECT_FALSE(store().GetJob(*id, false)->artifacts.is_object()) << "read without results";

  EXPECT_TRUE(store().MarkJobApplied(*id, 7));
  EXPECT_FALSE(store().MarkJobApplied(*id, 8)) << "applied twice";
  EXPECT_EQ(store().GetJob(*id, false)->applied_version, 7);
}

TEST_P(DbJobs, AJobWhoseWorkerStoppedBeatingIsTakenAgainAndAtLastFailed) {
  const auto id = store().EnqueueJob(DiagnoseJob(1000), 4);
  ASSERT_TRUE(store().ClaimJob("daemon-a", At(2000), At(0), 2));
  // Still fresh: nothing to take.
  EXPECT_FALSE(store().ClaimJob("daemon-b", At(3000), At(1000), 2));
  // Daemon a's last beat (2000) is older than the lease: b takes it, a's work no longer counts.
  const auto again = store().ClaimJob("daemon-b", At(20000), At(5000), 2);
  ASSERT_TRUE(again);
  EXPECT_EQ(again->id, *id);
  EXPECT_EQ(again->worker, "daemon-b");
  EXPECT_EQ(again->attempts, 2);
  EXPECT_FALSE(store().HeartbeatJob(*id, "daemon-a", At(20001), 0.9, "").ours);
  EXPECT_FALSE(store().FinishJob(*id, "daemon-a", "done", At(20002), json(1), nullptr, nullptr));
  // b dies too: taken twice, it is failed rather than tried a third time.
  EXPECT_FALSE(store().ClaimJob("daemon-c", At(40000), At(30000), 2));
  const auto failed = store().GetJob(*id, true);
  EXPECT_EQ(failed->state, "failed");
  EXPECT_EQ(failed->error["code"], "worker_lost");
}

TEST_P(DbJobs, CancellingAQueuedJobEndsItARunningOneAsksItsWorker) {
  const auto first = store().EnqueueJob(DiagnoseJob(1000), 4);
  const auto second = store().EnqueueJob(DiagnoseJob(1001), 4);
  ASSERT_TRUE(store().ClaimJob("daemon-a", At(2000), At(0), 3));  // the first
  const JobCancel queued = store().CancelJob(*second, "eve", At(2500));
  EXPECT_TRUE(queued.found);
  EXPECT_EQ(queued.state_before, "queued");
  EXPECT_EQ(store().GetJob(*second, true)->state, "cancelled");
  EXPECT_FALSE(store().ClaimJob("daemon-b", At(2600), At(0), 3)) << "a cancelled job ran";

  const JobCancel running = store().CancelJob(*first, "eve", At(2700));
  EXPECT_EQ(running.state_before, "running");
  const JobBeat beat = store().HeartbeatJob(*first, "daemon-a", At(2800), 0.2, "");
  EXPECT_TRUE(beat.ours);
  EXPECT_EQ(beat.cancel_requested_by, "eve");
  EXPECT_FALSE(store().CancelJob(424242, "eve", At(2900)).found);
}

TEST_P(DbJobs, TheQueueIsBoundedARequeuedJobRunsAgainAndOldEndedJobsArePruned) {
  ASSERT_TRUE(store().EnqueueJob(DiagnoseJob(1), 2));
  ASSERT_TRUE(store().EnqueueJob(DiagnoseJob(2), 2));
  EXPECT_FALSE(store().EnqueueJob(DiagnoseJob(3), 2)) << "past the bound";
  const auto running = store().ClaimJob("daemon-a", At(10), At(0), 3);
  ASSERT_TRUE(running);
  EXPECT_TRUE(store().RequeueJob(running->id, "daemon-a"));
  const auto again = store().ClaimJob("daemon-b", At(20), At(0), 3);
  ASSERT_TRUE(again);
  EXPECT_EQ(again->id, running->id) << "the requeued job is the oldest again";
  std::vector<std::int64_t> ended;
  for (int i = 0; i < 5; ++i) {
    const auto id = store().EnqueueJob(DiagnoseJob(100 + i), 10);
    store().CancelJob(*id, "eve", At(200 + i));
    ended.push_back(*id);
  }
  store().PruneJobs(2);
  for (std::size_t i = 0; i < ended.size(); ++i) {
    EXPECT_EQ(store().GetJob(ended[i], false).has_value(), i >= 3) << i;
  }
  EXPECT_TRUE(store().GetJob(again->id, false)) << "a running job is never pruned";
  EXPECT_EQ(store().ListJobs(100).front().id, ended.back()) << "newest first";
}

// Several connections claiming at once (several daemons, each with several workers) never get
// the same job: each is taken exactly once.
TEST_P(DbJobs, WorkersClaimingAtOnceEachGetADifferentJob) {
  if (GetParam() == Storage::kMemory) GTEST_SKIP() << "an in-memory database has one connection";
  constexpr int kJobs = 40, kWorkers = 4;
  for (int i = 0; i < kJobs; ++i) ASSERT_TRUE(store().EnqueueJob(DiagnoseJob(i), kJobs));
  std::vector<std::vector<std::int64_t>> taken(kWorkers);
  std::vector<std::thread> workers;
  for (int w = 0; w < kWorkers; ++w) {
    workers.emplace_back([&, w] {
      Store own(path_);
      while (const auto job = own.ClaimJob("worker-" + std::to_string(w), At(1000), At(0), 3)) {
        taken[static_cast<std::size_t>(w)].push_back(job->id);
      }
    });
  }
  for (auto& t : workers) t.join();
  std::set<std::int64_t> all;
  std::size_t count = 0;
  for (const auto& ids : taken) {
    count += ids.size();
    all.insert(ids.begin(), ids.end());
  }
  EXPECT_EQ(count, static_cast<std::size_t>(kJobs));
  EXPECT_EQ(all.size(), static_cast<std::size_t>(kJobs)) << "a job was claimed twice";
}

}  // namespace
}  // namespace epsqc::db
