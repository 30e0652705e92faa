#pragma once
/// Copying a whole store from one database to another, on either backend (SQLite to PostgreSQL
/// and back, SQLite to SQLite): `epsqc migrate`. Every row of every table keeps its id and every
/// value its exact bytes; the copy is one transaction on the target (all or nothing), read from
/// one consistent snapshot of the source, and checked afterwards by reading both back (row
/// counts and a SHA-256 per table). The target must be an empty store: a copy never merges into
/// or overwrites one. db/README.md, "Migration between backends".

#include <cstdint>
#include <functional>
#include <map>
#include <string>
#include <string_view>
#include <vector>

#include "db/database.hpp"

namespace epsqc::db {

/// How a column's values are copied and checksummed.
enum class ColumnKind {
  kInt,   ///< a 64-bit integer (SQLite INTEGER, PostgreSQL BIGINT)
  kText,  ///< a text, byte for byte (TEXT)
  kJson,  ///< a JSON document as its exact text (SQLite TEXT, PostgreSQL json: both verbatim)
  kBlob,  ///< bytes (BLOB, BYTEA)
  kReal,  ///< a double, bit for bit (SQLite REAL, PostgreSQL DOUBLE PRECISION)
};

struct CopyColumn {
  std::string name;
  ColumnKind kind = ColumnKind::kInt;
  /// Set only after this table was copied, by an UPDATE of the rows (they are inserted with
  /// NULL here): a reference that goes the other way round (profiles.active_version_id names a
  /// row of profile_versions, whose rows name their profile). Empty: inserted with the row.
  std::string after_table;
};

struct CopyTable {
  std::string name;
  std::vector<CopyColumn> columns;
  /// The columns of the primary key (integers): the order rows are read, copied and checksummed.
  std::vector<std::string> key;
  /// Its key is one `id` column that the database numbers (SQLite's rowid, a PostgreSQL
  /// identity): after a copy into PostgreSQL its sequence is set past the highest id copied.
  bool identity = true;
};

/// Every table of the current schema (LatestSchemaVersion()) with every column, in an order the
/// foreign keys accept: the one list CopyStore and ChecksumStore work from. CopyStore compares it
/// with the tables both databases really have and refuses to copy if they differ, so a table or
/// column added by a migration cannot be left behind silently: it must be added here.
const std::vector<CopyTable>& StoreTables();

/// The tables of a database and their columns (sorted by name), as the database itself lists
/// them: SQLite sqlite_schema and pragma_table_info, PostgreSQL information_schema (base tables
/// of the current schema). Leaves out what is not data of the store: SQLite's own tables
/// (sqlite_*) and PostgreSQL's `epsqc_schema` (the schema version; SQLite keeps it in PRAGMA
/// user_version).
std::map<std::string, std::vector<std::string>> SchemaTables(Database& db);

/// The target database is not an empty store: CopyStore copies only into one that has no rows.
class TargetNotEmptyError : public Error {
 public:
  TargetNotEmptyError(const std::string& message, std::string table)
      : Error(message), table_(std::move(table)) {}
  /// The first table of StoreTables() with rows.
  const std::string& table() const { return table_; }

 private:
  std::string table_;
};

/// The row count and checksum of one table.
///
/// The checksum is SHA-256 over the table's rows in key order, each row its values in
/// StoreTables() column order, each value a tag byte and its bytes: NULL 0x00; an integer 0x01
/// and 8 bytes of two's complement, little-endian; a text or JSON 0x02, a blob 0x03, each with
/// its length in 8 bytes little-endian and then its bytes. So any difference in any byte of any
/// value, a NULL for an empty text, or a row more or less gives another checksum.
struct TableChecksum {
  std::string table;
  std::int64_t rows = 0;
  std::string sha256;  ///< 64 hex digits
};

/// What is happening, for a progress display: called after each batch of rows.
struct CopyProgress {
  enum class Phase {
    kCopy,          ///< rows read from the source and written to the target
    kVerifySource,  ///< rows of the source read back for the checksums
    kVerifyTarget,  ///< rows of the target read back for the checksums
  };
  Phase phase = Phase::kCopy;
  std::string_view table;
  std::int64_t rows_done = 0;
  std::int64_t rows_total = 0;  ///< the table's rows in the source snapshot (kCopy), or done so far
  bool table_done = false;      ///< the last call for this table in this phase
};
using CopyProgressCallback = std::function<void(const CopyProgress&)>;

/// One table of a copy: what was copied and what the check found.
struct CopyTableReport {
  std::string table;
  std::int64_t rows_copied = 0;
  std::int64_t bytes_copied = 0;  ///< of the values: texts and blobs by length, integers 8
  TableChecksum source, target;   ///< read back after the commit
  bool equal() const { return source.rows == target.rows && source.sha256 == target.sha256; }
};

struct CopyReport {
  std::vector<CopyTableReport> tables;  ///< in StoreTables() order
  /// Every table has the same rows and checksum on both sides.
  bool all_equal() const;
  std::int64_t rows_copied() const;
  std::int64_t bytes_copied() const;
};

/// Copies every row of every table of `from` into `to`, with the same ids, then reads both back
/// and compares them table by table (CopyReport; the copy is committed whatever the comparison
/// finds: a difference means the target must not be used).
///
/// - `from` must be an epsqc store (schema version >= 1); one of an older schema is migrated
///   first, as every command does. Its rows are read in one snapshot (SQLite BEGIN, which in
///   WAL mode does not block the daemon's writers; PostgreSQL REPEATABLE READ READ ONLY), which
///   stays open until its checksums are computed: what is written to the source meanwhile is
///   neither copied nor compared.
/// - `to` is migrated to the latest schema (a new database gets it) and must have no rows in any
///   table, else TargetNotEmptyError naming the first such table, and nothing is written.
/// - The rows go into `to` in one transaction (PostgreSQL: its tables locked against other
///   writers), in StoreTables() order; profiles' active versions are set once the versions are
///   in. A row the target refuses (a constraint, a trigger, a text PostgreSQL cannot hold)
///   throws Error naming the table, the row's key and the database's message; the transaction
///   rolls back, and the target is left as empty as it was.
/// - On PostgreSQL each identity sequence is set so that the next id is the highest copied + 1.
///
/// Throws Error when the two are the same database, when the tables of either differ from
/// StoreTables() (naming the table or column), and SchemaVersionError for a database of a newer
/// epsqc.
CopyReport CopyStore(Database& from, Database& to, const CopyProgressCallback& progress = {});

/// The row count and checksum of every table of StoreTables() in `db`, read in one snapshot (or
/// in the caller's transaction, if one is open).
std::vector<TableChecksum> ChecksumStore(
    Database& db, const CopyProgressCallback& progress = {},
    CopyProgress::Phase phase = CopyProgress::Phase::kVerifyTarget);

}  // namespace epsqc::db
