#pragma once
/// Thin RAII wrappers over the SQLite C API: a connection (Database), a prepared statement
/// (Statement) and a write transaction (Transaction). Values only ever reach SQL through bound
/// parameters; the only text executed as-is is SQL written in this repository.

#include <cstdint>
#include <stdexcept>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

struct sqlite3;
struct sqlite3_stmt;

namespace epsqc::db {

/// Base of every error of the db layer (the CLI maps it to exit 2, the server to a 5xx/4xx).
class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// SQLite refused something: what() has sqlite's message and the SQL that failed.
class SqlError : public Error {
 public:
  /// @param code SQLite's extended result code (SQLITE_CONSTRAINT_UNIQUE, SQLITE_BUSY, ...).
  SqlError(std::string sql, const std::string& message, int code)
      : Error(message + " (SQL: " + sql + ")"),
        sql_(std::move(sql)),
        message_(message),
        code_(code) {}
  const std::string& sql() const { return sql_; }
  /// SQLite's message alone, without the SQL.
  const std::string& message() const { return message_; }
  int code() const { return code_; }
  /// A UNIQUE, FOREIGN KEY, CHECK, NOT NULL or trigger RAISE(ABORT) constraint failed.
  bool is_constraint() const;
  /// The storage cannot take the operation now, through no fault of the request: locked past
  /// the busy timeout (SQLITE_BUSY, SQLITE_LOCKED), a full disk (SQLITE_FULL), a read-only
  /// file or file system (SQLITE_READONLY), an I/O error or a file that cannot be opened. The
  /// transaction was rolled back; the same request may succeed once the cause is gone.
  bool is_unavailable() const;

 private:
  std::string sql_, message_;
  int code_;
};

/// SQLite's own check of a database file, on a read-only connection (the file is never
/// written): `PRAGMA quick_check` (or `integrity_check` when `full`). The problems it reports,
/// at most 10; empty when the file is sound or does not exist yet. Throws SqlError if the file
/// is not a database at all.
std::vector<std::string> CheckIntegrity(const std::string& path, bool full);

/// Why the database at `path` cannot be written, in words; empty if it can. SQLite writes the
/// file and its -wal and -shm files beside it, so the file (if it exists), those two (if they
/// exist) and the directory must all be writable (a file is made and removed there to see).
/// A read-only file system (EROFS: the kernel remounts a disk read-only after an error) is
/// named as such, since SQLite itself only says "unable to open database file". A full disk
/// is not a problem here (reads work; writes answer 503 until there is room).
std::string WriteProblem(const std::string& path);

/// One connection to a database file or to a private in-memory database (`:memory:`).
///
/// Opening sets, per connection: foreign_keys=ON (SQLite's default is off); synchronous=FULL,
/// so a committed transaction is on disk before Commit() returns (a station is told a result
/// only after that); busy_timeout, so a writer waits for another instead of failing at once;
/// and for files journal_mode=WAL, so readers (reports) never block the writer (measurements).
/// A connection is not shared between threads; open one per thread.
class Database {
 public:
  static constexpr const char* kMemory = ":memory:";
  /// How long a statement waits for another connection's write lock before SQLITE_BUSY.
  static constexpr int kBusyTimeoutMs = 5000;

  /// Opens (creating if needed) `path`, or a fresh in-memory database for kMemory. Throws
  /// SqlError naming the path if it cannot be opened or is not a SQLite database.
  explicit Database(const std::string& path);
  ~Database();
  Database(Database&& other) noexcept;
  Database& operator=(Database&& other) noexcept;
  Database(const Database&) = delete;
  Database& operator=(const Database&) = delete;

  const std::string& path() const { return path_; }
  bool in_memory() const { return path_ == kMemory; }
  sqlite3* handle() const { return db_; }
  /// Rows inserted, updated or deleted by this connection since it was opened
  /// (sqlite3_total_changes64): a request that raised it and succeeded committed a write.
  std::int64_t TotalChanges() const;

  /// Runs SQL text of this repository (one or more statements, no values). Never pass text
  /// that contains data: use Statement and its Bind functions.
  void Execute(std::string_view sql);
  /// Rowid of the last successful INSERT on this connection.
  std::int64_t LastInsertRowId() const;
  /// Rows changed by the last INSERT, UPDATE or DELETE.
  int Changes() const;
  /// Whether a transaction is open on this connection.
  bool InTransaction() const;

  /// Copies the whole database into `out_path` with SQLite's online backup API while other
  /// connections keep reading and writing; the copy is a consistent snapshot. Writes to
  /// `out_path + ".partial"` and renames it into place, so `out_path` is either the complete
  /// backup or untouched. Throws SqlError (or Error for file-system problems).
  void BackupTo(const std::string& out_path) const;

 private:
  std::string path_;
  sqlite3* db_ = nullptr;
};

/// A prepared statement. Parameters are 1-based (`?1`, `?2`) or named (`:serial`); columns are
/// 0-based. Step() returns true while there is a row to read.
class Statement {
 public:
  Statement(Database& db, std::string_view sql);
  ~Statement();
  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;

  Statement& BindInt(int index, std::int64_t value);
  Statement& BindDouble(int index, double value);
  Statement& BindText(int index, std::string_view value);
  Statement& BindBlob(int index, const void* data, std::size_t size);
  Statement& BindNull(int index);
  /// The same, by parameter name including its prefix (":serial"); throws if the SQL has none.
  Statement& BindInt(std::string_view name, std::int64_t value);
  Statement& BindDouble(std::string_view name, double value);
  Statement& BindText(std::string_view name, std::string_view value);
  Statement& BindBlob(std::string_view name, const void* data, std::size_t size);
  Statement& BindNull(std::string_view name);

  /// Advances to the next row: true if there is one, false when done. Throws SqlError.
  bool Step();
  /// Runs a statement that returns no rows (INSERT, UPDATE, DDL); throws if it returns one.
  void Run();
  /// Makes the statement runnable again and clears its bindings.
  void Reset();

  bool ColumnIsNull(int column) const;
  std::int64_t ColumnInt(int column) const;
  double ColumnDouble(int column) const;
  std::string ColumnText(int column) const;
  std::vector<unsigned char> ColumnBlob(int column) const;

  const std::string& sql() const { return sql_; }

 private:
  int IndexOf(std::string_view name) const;
  void Check(int rc) const;

  sqlite3* db_;
  sqlite3_stmt* stmt_ = nullptr;
  std::string sql_;
};

/// A write transaction: BEGIN IMMEDIATE takes the write lock up front, so two writers never
/// deadlock upgrading read locks (the second waits busy_timeout instead). Rolls back in the
/// destructor unless Commit() was called; the destructor never throws. Opened inside another
/// transaction it is a SAVEPOINT: its rollback undoes only its part, its commit defers to the
/// outer transaction (so Store operations compose into one atomic request).
class Transaction {
 public:
  explicit Transaction(Database& db);
  ~Transaction();
  Transaction(const Transaction&) = delete;
  Transaction& operator=(const Transaction&) = delete;

  /// Commits; throws SqlError if SQLite cannot (then the destructor rolls back).
  void Commit();

 private:
  Database& db_;
  bool done_ = false;
  std::string savepoint_;  ///< set when nested in another transaction
};

}  // namespace epsqc::db
