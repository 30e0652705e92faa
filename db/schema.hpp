#pragma once
/// The database schema as an ordered list of migrations. Migration i (0-based) brings a
/// database from `PRAGMA user_version` i to i + 1; a new epsqc appends migrations and never
/// edits a released one. The tables are described in db/README.md.

#include <string_view>
#include <vector>

#include "db/sqlite.hpp"

namespace epsqc::db {

/// The database was written by a newer epsqc (its user_version is above LatestSchemaVersion()).
class SchemaVersionError : public Error {
 public:
  using Error::Error;
};

/// The migration scripts in order; their count is the schema version this epsqc writes.
const std::vector<std::string_view>& Migrations();
int LatestSchemaVersion();

/// `PRAGMA user_version` of the database (0 for a new, empty one).
int SchemaVersion(Database& db);

/// Applies every migration above the database's user_version, each in its own transaction
/// together with the new user_version, so a failed migration leaves the previous version
/// intact. Returns the number applied (0 when up to date, so calling it again is harmless).
/// Throws SchemaVersionError for a database of a newer epsqc, which is never touched.
int Migrate(Database& db);

}  // namespace epsqc::db
