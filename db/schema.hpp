#pragma once
/// The database schema as an ordered list of migrations, written once for SQLite and
/// PostgreSQL. Migration i (0-based) brings a database from schema version i to i + 1; a new
/// epsqc appends migrations and never edits a released one (what a released one makes on
/// SQLite is pinned by tests/data/schema/). The tables are described in db/README.md.

#include <string>
#include <string_view>
#include <vector>

#include "db/database.hpp"

namespace epsqc::db {

/// The database was written by a newer epsqc (its schema version is above LatestSchemaVersion()).
class SchemaVersionError : public Error {
 public:
  using Error::Error;
};

/// The migration scripts in order, each written once for both backends with the marks that
/// Expanded() turns into each one's SQL; their count is the schema version this epsqc writes.
const std::vector<std::string_view>& Migrations();
/// A migration script as the backend runs it (the marks are described in db/schema.cpp).
/// Throws Error for an unknown or unclosed mark.
std::string Expanded(std::string_view sql, Backend backend);
int LatestSchemaVersion();

/// The schema version of the database (0 for a new, empty one): SQLite `PRAGMA user_version`,
/// PostgreSQL the row of table `epsqc_schema`.
int SchemaVersion(Database& db);
/// Sets it (in the caller's transaction).
void SetSchemaVersion(Database& db, int version);

/// Applies every migration above the database's schema version, each in its own transaction
/// together with the new version, so a failed migration leaves the previous version
/// intact. Returns the number applied (0 when up to date, so calling it again is harmless).
/// Throws SchemaVersionError for a database of a newer epsqc, which is never touched.
int Migrate(Database& db);

}  // namespace epsqc::db
