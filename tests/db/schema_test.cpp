/// The one description of the schema (db/schema.cpp) and the SQL dialect layer: what the
/// released SQLite migrations made is still exactly what the description makes on SQLite, the
/// PostgreSQL expansion has none of SQLite's words, and parameters are renumbered for libpq
/// only where they are parameters.

#include "db/schema.hpp"

#include <gtest/gtest.h>

#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "db/connection_impl.hpp"
#include "db/database.hpp"

namespace epsqc::db {
namespace {

// Whitespace runs as one space, `--` comments dropped: SQLite keeps a CREATE statement's text as
// written, comments inside the parentheses included.
std::string Normalized(const std::string& sql) {
  std::string out;
  bool space = false;
  for (std::size_t i = 0; i < sql.size(); ++i) {
    if (sql[i] == '-' && i + 1 < sql.size() && sql[i + 1] == '-') {
      while (i < sql.size() && sql[i] != '\n') ++i;
      space = true;
      continue;
    }
    if (std::isspace(static_cast<unsigned char>(sql[i]))) {
      space = true;
      continue;
    }
    if (space && !out.empty()) out += ' ';
    space = false;
    out += sql[i];
  }
  return out;
}

std::vector<std::string> SchemaRows(Database& db) {
  Statement s(db, "SELECT type, name, tbl_name, sql FROM sqlite_schema ORDER BY type, name");
  std::vector<std::string> rows;
  while (s.Step()) {
    rows.push_back(s.ColumnText(0) + " " + s.ColumnText(1) + " on " + s.ColumnText(2) + ": " +
                   Normalized(s.ColumnText(3)));
  }
  return rows;
}

TEST(SchemaDescription, OnSqliteItMakesExactlyTheReleasedMigrations) {
  std::ifstream in(std::string(EPSQC_TEST_DATA_DIR) + "/schema/sqlite_v1_v3.sql");
  ASSERT_TRUE(in) << "tests/data/schema/sqlite_v1_v3.sql";
  std::stringstream text;
  text << in.rdbuf();
  const std::string released = text.str();
  Database old_db(Database::kMemory);
  old_db.Execute(released);

  Database new_db(Database::kMemory);
  for (int version = 0; version < 3; ++version) {
    new_db.Execute(Expanded(Migrations()[static_cast<std::size_t>(version)], Backend::kSqlite));
  }
  const std::vector<std::string> want = SchemaRows(old_db), got = SchemaRows(new_db);
  ASSERT_GT(want.size(), 15u);  // 7 tables, their indexes and 4 triggers
  EXPECT_EQ(got, want);
}

TEST(SchemaDescription, ThePostgresqlExpansionHasNoSqliteWordsLeft) {
  for (std::size_t i = 0; i < Migrations().size(); ++i) {
    const std::string pg = Expanded(Migrations()[i], Backend::kPostgres);
    const std::string lite = Expanded(Migrations()[i], Backend::kSqlite);
    for (const char* word : {"{{", "}}", "json_valid", "WITHOUT ROWID", "RAISE(ABORT",
                             "INTEGER PRIMARY KEY", " BLOB"}) {
      EXPECT_EQ(pg.find(word), std::string::npos) << "migration " << i + 1 << ": " << word;
    }
    for (const char* word : {"{{", "}}", "BYTEA", "IDENTITY", "plpgsql", "EXECUTE FUNCTION"}) {
      EXPECT_EQ(lite.find(word), std::string::npos) << "migration " << i + 1 << ": " << word;
    }
  }
  EXPECT_THROW(Expanded("CREATE TABLE t (x {{NOPE}})", Backend::kSqlite), Error);
  EXPECT_THROW(Expanded("CREATE TABLE t (x {{INT)", Backend::kPostgres), Error);
}

TEST(PostgresParameters, AreRenumberedOnlyOutsideLiteralsAndComments) {
  std::vector<std::pair<std::string, int>> names;
  int count = 0;
  EXPECT_EQ(detail::ToPostgresParameters("SELECT ?1, ?12 FROM t WHERE a = ?2", names, count),
            "SELECT $1, $12 FROM t WHERE a = $2");
  EXPECT_EQ(count, 12);
  EXPECT_TRUE(names.empty());

  const std::string sql =
      "SELECT ':x', \"?1\", x::text -- ?3 :y\n FROM t WHERE a = :from AND b < :to AND c = :from";
  EXPECT_EQ(detail::ToPostgresParameters(sql, names, count),
            "SELECT ':x', \"?1\", x::text -- ?3 :y\n FROM t WHERE a = $1 AND b < $2 AND c = $1");
  EXPECT_EQ(count, 2);
  ASSERT_EQ(names.size(), 2u);
  EXPECT_EQ(names[0], (std::pair<std::string, int>(":from", 1)));
  EXPECT_EQ(names[1], (std::pair<std::string, int>(":to", 2)));

  // A doubled quote inside a literal stays in it.
  EXPECT_EQ(detail::ToPostgresParameters("SELECT 'it''s ?1' || ?1", names, count),
            "SELECT 'it''s ?1' || $1");
}

TEST(Locators, NameTheBackendAndHideThePassword) {
  EXPECT_EQ(ParseLocator("var/epsqc.db").backend, Backend::kSqlite);
  EXPECT_EQ(ParseLocator("var/epsqc.db").target, "var/epsqc.db");
  EXPECT_EQ(ParseLocator("sqlite:/srv/q.db").target, "/srv/q.db");
  EXPECT_EQ(ParseLocator(":memory:").target, ":memory:");
  const Locator pg =
      ParseLocator("postgresql://epsqc:s3cret@db.plant:5432/quality?sslmode=require");
  EXPECT_EQ(pg.backend, Backend::kPostgres);
  EXPECT_EQ(pg.target, "postgresql://epsqc:s3cret@db.plant:5432/quality?sslmode=require");
  EXPECT_EQ(pg.display.find("s3cret"), std::string::npos) << pg.display;
  EXPECT_NE(pg.display.find("db.plant:5432/quality"), std::string::npos) << pg.display;
  const Locator query = ParseLocator("postgres:///quality?host=/run/pg&password=hunter2&x=1");
  EXPECT_EQ(query.backend, Backend::kPostgres);
  EXPECT_EQ(query.display.find("hunter2"), std::string::npos) << query.display;
  EXPECT_NE(query.display.find("&x=1"), std::string::npos) << query.display;
  EXPECT_THROW(ParseLocator(""), Error);
  EXPECT_THROW(ParseLocator("sqlite:"), Error);
}

TEST(Locators, AnUnreachableServerIsUnavailableAndNamedWithoutItsPassword) {
  // Port 1 on loopback: nothing listens there, the connection is refused at once.
  try {
    Database db("postgresql://epsqc:s3cret@127.0.0.1:1/quality?connect_timeout=2");
    FAIL() << "connected to nothing";
  } catch (const SqlError& e) {
    EXPECT_TRUE(e.is_unavailable()) << e.what();
    EXPECT_EQ(std::string(e.what()).find("s3cret"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("127.0.0.1:1"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace epsqc::db
