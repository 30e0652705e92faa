#pragma once
/// One connection to the store's database, on either of the two backends: SQLite (a file, or a
/// private in-memory database; the embedded default) or PostgreSQL (through libpq, for several
/// daemons sharing one record). Three RAII classes: a connection (Database), a prepared
/// statement (Statement) and a transaction (Transaction), with the same behaviour on both, so
/// the store is written once. Values only ever reach SQL through bound parameters; the only
/// text executed as-is is SQL written in this repository.
///
/// SQL is written once, in the subset both engines read the same way, with parameters as `?N`
/// (1-based) or `:name`; on PostgreSQL they become `$N` before the statement is prepared. The
/// few places where the engines differ (JSON functions, index hints, row locks) ask
/// Database::backend() and use each engine's own text.

#include <cstdint>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace epsqc::db {

/// Base of every error of the db layer (the CLI maps it to exit 2, the server to a 5xx/4xx).
class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

enum class Backend { kSqlite, kPostgres };

/// "sqlite", "postgresql".
std::string_view BackendName(Backend backend);

/// Where a store lives, as given to `--db`: `postgresql://...` or `postgres://...` (a libpq
/// connection URI) is PostgreSQL; `sqlite:PATH` or a bare PATH (or `:memory:`) is SQLite.
struct Locator {
  Backend backend = Backend::kSqlite;
  /// The SQLite path, or the libpq URI as given.
  std::string target;
  /// The locator fit for a log or an error message: a PostgreSQL URI without its password.
  std::string display;
};
/// Throws Error for an empty locator or a `sqlite:` without a path.
Locator ParseLocator(const std::string& text);

/// The database refused something: what() has its message and the SQL that failed.
class SqlError : public Error {
 public:
  /// @param code SQLite's extended result code (SQLITE_CONSTRAINT_UNIQUE, SQLITE_BUSY, ...), or
  ///   0 on PostgreSQL.
  /// @param sqlstate PostgreSQL's five-character SQLSTATE ("23505"), empty on SQLite;
  ///   "08006" when the connection itself failed.
  SqlError(std::string sql, const std::string& message, int code, std::string sqlstate = {})
      : Error(message + " (SQL: " + Excerpt(sql) + ")"),
        sql_(std::move(sql)),
        message_(message),
        code_(code),
        sqlstate_(std::move(sqlstate)) {}
  /// The whole SQL that failed.
  const std::string& sql() const { return sql_; }
  /// `sql` as a one-line message shows it: each run of white space one space, at most its
  /// first 240 characters and how many bytes follow ("... (+8127 bytes)"): a migration script
  /// is hundreds of lines, and the error must stay readable.
  static std::string Excerpt(std::string_view sql);
  /// The database's message alone, without the SQL.
  const std::string& message() const { return message_; }
  int code() const { return code_; }
  const std::string& sqlstate() const { return sqlstate_; }
  /// A UNIQUE, FOREIGN KEY, CHECK, NOT NULL or trigger constraint failed (SQLite
  /// SQLITE_CONSTRAINT; PostgreSQL class 23).
  bool is_constraint() const;
  /// A UNIQUE constraint (or primary key) failed: something with that key exists already.
  bool is_unique_violation() const;
  /// The storage cannot take the operation now, through no fault of the request: on SQLite
  /// locked past the busy timeout (SQLITE_BUSY, SQLITE_LOCKED), a full disk (SQLITE_FULL), a
  /// read-only file or file system (SQLITE_READONLY), an I/O error or a file that cannot be
  /// opened; on PostgreSQL the server cannot be reached or went away (class 08, 57P01..57P03),
  /// is out of resources (class 53: disk full, too many connections), is read-only (25006, a
  /// standby), or gave up on a lock, a deadlock or a serialization conflict (55P03, 40P01,
  /// 40001). The transaction was rolled back; the same request may succeed once the cause is
  /// gone.
  bool is_unavailable() const;
  /// The value cannot be stored as given (PostgreSQL class 22: a NUL byte in a text, a number
  /// out of range); SQLite takes every value.
  bool is_bad_value() const;

 private:
  std::string sql_, message_;
  int code_;
  std::string sqlstate_;
};

/// SQLite's own check of a database file, on a read-only connection (the file is never
/// written): `PRAGMA quick_check` (or `integrity_check` when `full`). The problems it reports,
/// at most 10; empty when the file is sound or does not exist yet. Throws SqlError if the file
/// is not a database at all.
std::vector<std::string> CheckIntegrity(const std::string& path, bool full);

/// Why the SQLite database at `path` cannot be written, in words; empty if it can. SQLite
/// writes the file and its -wal and -shm files beside it, so the file (if it exists), those
/// two (if they exist) and the directory must all be writable (a file is made and removed
/// there to see). A read-only file system (EROFS: the kernel remounts a disk read-only after
/// an error) is named as such, since SQLite itself only says "unable to open database file".
/// A full disk is not a problem here (reads work; writes answer 503 until there is room).
std::string WriteProblem(const std::string& path);

namespace detail {
class ConnectionImpl;
class StatementImpl;
}  // namespace detail

/// One connection.
///
/// SQLite: opening sets foreign_keys=ON (SQLite's default is off); synchronous=FULL, so a
/// committed transaction is on disk before Commit() returns (a station is told a result only
/// after that); busy_timeout, so a writer waits for another instead of failing at once; and
/// for files journal_mode=WAL, so readers (reports) never block the writer (measurements).
///
/// PostgreSQL: one libpq session with connect_timeout, TCP keepalives and tcp_user_timeout
/// (a server that went away is noticed in seconds, not minutes), application_name "epsqc",
/// synchronous_commit=on (a commit is durable when it returns), UTC, and a lock_timeout so a
/// request never waits on a lock for longer than a station waits for its answer. Statements
/// are prepared once per connection and reused (keyed by their text and parameter types).
///
/// A connection is not shared between threads; open one per thread (the daemon pools them).
class Database {
 public:
  static constexpr const char* kMemory = ":memory:";
  /// How long a statement waits for another connection's write lock before it gives up
  /// (SQLite SQLITE_BUSY; PostgreSQL lock_timeout, 55P03).
  static constexpr int kBusyTimeoutMs = 5000;
  /// How long opening a PostgreSQL connection may take [s] (libpq connect_timeout).
  static constexpr int kConnectTimeoutSeconds = 5;

  /// Opens the database a locator names (see ParseLocator): a SQLite file (created if needed),
  /// a fresh in-memory database for kMemory, or a PostgreSQL server. Throws SqlError naming
  /// the path or server if it cannot be opened or (SQLite) is not a database.
  explicit Database(const std::string& locator);
  ~Database();
  Database(Database&& other) noexcept;
  Database& operator=(Database&& other) noexcept;
  Database(const Database&) = delete;
  Database& operator=(const Database&) = delete;

  Backend backend() const;
  bool is_postgres() const { return backend() == Backend::kPostgres; }
  /// The SQLite path or the PostgreSQL URI as given.
  const std::string& path() const { return locator_.target; }
  /// For messages: the path, or the URI without its password.
  const std::string& display_name() const { return locator_.display; }
  bool in_memory() const { return !is_postgres() && locator_.target == kMemory; }
  /// Rows inserted, updated or deleted by this connection since it was opened: a request that
  /// raised it and succeeded committed a write.
  std::int64_t TotalChanges() const;
  /// Whether the connection still works. False once PostgreSQL closed it (a server restart, a
  /// network failure): the daemon's pool drops such a connection instead of reusing it.
  bool healthy() const;

  /// Runs SQL text of this repository (one or more statements, no values). Never pass text
  /// that contains data: use Statement and its Bind functions.
  void Execute(std::string_view sql);
  /// Whether a transaction is open on this connection.
  bool InTransaction() const;

  /// SQLite only: copies the whole database into `out_path` with SQLite's online backup API
  /// while other connections keep reading and writing; the copy is a consistent snapshot.
  /// Writes to `out_path + ".partial"` and renames it into place, so `out_path` is either the
  /// complete backup or untouched. Throws SqlError (or Error for file-system problems, or a
  /// PostgreSQL connection: back that up with pg_dump, docs/postgresql.md).
  void BackupTo(const std::string& out_path) const;

  detail::ConnectionImpl& impl() const { return *impl_; }
  const std::shared_ptr<detail::ConnectionImpl>& shared_impl() const { return impl_; }

 private:
  Locator locator_;
  std::shared_ptr<detail::ConnectionImpl> impl_;
};

/// A prepared statement. Parameters are 1-based (`?1`, `?2`) or named (`:serial`); columns are
/// 0-based. Step() returns true while there is a row to read. Unbound parameters are NULL.
class Statement {
 public:
  Statement(Database& db, std::string_view sql);
  ~Statement();
  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;

  Statement& BindInt(int index, std::int64_t value);
  Statement& BindDouble(int index, double value);
  /// A text (SQLite TEXT; PostgreSQL: its type is taken from where it is used, so a JSON
  /// document bound here into a JSON column is stored as JSON).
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
  /// Returns the number of rows it inserted, updated or deleted.
  int Run();
  /// Makes the statement runnable again and clears its bindings.
  void Reset();

  bool ColumnIsNull(int column) const;
  std::int64_t ColumnInt(int column) const;
  double ColumnDouble(int column) const;
  std::string ColumnText(int column) const;
  std::vector<unsigned char> ColumnBlob(int column) const;

  const std::string& sql() const { return sql_; }

 private:
  std::string sql_;
  std::shared_ptr<detail::ConnectionImpl> connection_;
  std::unique_ptr<detail::StatementImpl> impl_;
};

/// A write transaction. SQLite: BEGIN IMMEDIATE takes the write lock up front, so two writers
/// never deadlock upgrading read locks (the second waits busy_timeout instead). PostgreSQL:
/// BEGIN (READ COMMITTED); the store takes the row locks and unique constraints it needs.
/// Rolls back in the destructor unless Commit() was called; the destructor never throws.
/// Opened inside another transaction it is a SAVEPOINT: its rollback undoes only its part, its
/// commit defers to the outer transaction (so Store operations compose into one atomic
/// request).
class Transaction {
 public:
  explicit Transaction(Database& db);
  ~Transaction();
  Transaction(const Transaction&) = delete;
  Transaction& operator=(const Transaction&) = delete;

  /// Commits; throws SqlError if the database cannot (then the destructor rolls back).
  void Commit();

 private:
  Database& db_;
  bool done_ = false;
  std::string savepoint_;  ///< set when nested in another transaction
};

}  // namespace epsqc::db
