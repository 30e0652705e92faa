#include <fcntl.h>
#include <sqlite3.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <memory>
#include <system_error>
#include <thread>

#include "db/connection_impl.hpp"

namespace epsqc::db {
namespace {

// Text of a connection's last error, or the generic text of a result code without one.
std::string Message(sqlite3* db, int rc) {
  if (db != nullptr && sqlite3_errcode(db) == rc) return sqlite3_errmsg(db);
  return sqlite3_errstr(rc);
}

}  // namespace

std::string WriteProblem(const std::string& path) {
  namespace fs = std::filesystem;
  if (path == Database::kMemory) return {};
  const fs::path file(path);
  const fs::path dir = file.parent_path().empty() ? fs::path(".") : file.parent_path();
  auto problem = [](const fs::path& p, int e) -> std::string {
    if (e == EROFS) {
      return p.string() +
             " is on a read-only file system: epsqc writes the database and its -wal and -shm "
             "files beside it. Check the disk (fsck), mount it read-write and start again";
    }
    if (e == EACCES || e == EPERM) {
      return p.string() + " is not writable by this user (uid " + std::to_string(::getuid()) +
             "): epsqc writes the database and its -wal and -shm files beside it";
    }
    return p.string() + " cannot be written: " + std::strerror(e);
  };
  for (const fs::path& p : {file, fs::path(path + "-wal"), fs::path(path + "-shm")}) {
    if (::access(p.c_str(), W_OK) != 0 && errno != ENOENT) return problem(p, errno);
  }
  // access() does not see every read-only state (ext4's emergency read-only after a disk error
  // keeps the mount flags "rw"), so a file is made and removed in the directory, as SQLite
  // makes the -wal and -shm files. A full disk is no reason to refuse: reads still work, and
  // writes answer 503 until there is room.
  const fs::path probe = dir / (".epsqc-write-probe-" + std::to_string(::getpid()));
  const int fd = ::open(probe.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0600);
  if (fd < 0) {
    const int e = errno;
    if (e == ENOSPC || e == EDQUOT || e == EEXIST) return {};
    return problem(dir, e);
  }
  ::close(fd);
  ::unlink(probe.c_str());
  return {};
}

std::vector<std::string> CheckIntegrity(const std::string& path, bool full) {
  std::error_code ec;
  if (path == Database::kMemory || !std::filesystem::exists(path, ec)) return {};
  sqlite3* raw = nullptr;
  const int rc = sqlite3_open_v2(path.c_str(), &raw, SQLITE_OPEN_READONLY, nullptr);
  struct Close {
    sqlite3* db;
    ~Close() { sqlite3_close(db); }
  } close{raw};
  if (rc != SQLITE_OK) {
    throw SqlError("open", "cannot open database " + path + ": " + Message(raw, rc), rc);
  }
  sqlite3_busy_timeout(raw, Database::kBusyTimeoutMs);
  const std::string sql = full ? "PRAGMA integrity_check(10)" : "PRAGMA quick_check(10)";
  sqlite3_stmt* stmt = nullptr;
  int step = sqlite3_prepare_v2(raw, sql.c_str(), -1, &stmt, nullptr);
  std::vector<std::string> problems;
  if (step == SQLITE_OK) {
    while ((step = sqlite3_step(stmt)) == SQLITE_ROW) {
      const auto* text = reinterpret_cast<const char*>(sqlite3_column_text(stmt, 0));
      const std::string line = text ? text : "";
      if (line != "ok") problems.push_back(line);
    }
  }
  sqlite3_finalize(stmt);
  if (step != SQLITE_DONE) {
    // A file too damaged to be checked (SQLITE_CORRUPT, SQLITE_NOTADB) is a problem too.
    const int code = sqlite3_errcode(raw);
    if ((code & 0xff) == SQLITE_CORRUPT || (code & 0xff) == SQLITE_NOTADB) {
      problems.push_back(Message(raw, code));
    } else {
      throw SqlError(sql, "cannot check database " + path + ": " + Message(raw, code), code);
    }
  }
  return problems;
}

// ---------------------------------------------------------------------------------------------
// The SQLite backend

namespace detail {
namespace {

class SqliteStatement final : public StatementImpl {
 public:
  SqliteStatement(sqlite3* db, const std::string& sql) : db_(db), sql_(sql) {
    const char* tail = nullptr;
    const int rc =
        sqlite3_prepare_v2(db_, sql_.data(), static_cast<int>(sql_.size()), &stmt_, &tail);
    if (rc != SQLITE_OK) throw SqlError(sql_, Message(db_, rc), sqlite3_extended_errcode(db_));
    // One statement per Statement: trailing SQL would silently never run.
    for (; tail != nullptr && *tail != '\0'; ++tail) {
      if (*tail != ' ' && *tail != '\n' && *tail != '\t' && *tail != ';') {
        sqlite3_finalize(stmt_);
        throw SqlError(sql_, "more than one statement", SQLITE_MISUSE);
      }
    }
  }
  ~SqliteStatement() override { sqlite3_finalize(stmt_); }
  SqliteStatement(const SqliteStatement&) = delete;
  SqliteStatement& operator=(const SqliteStatement&) = delete;

  void BindInt(int index, std::int64_t value) override {
    Check(sqlite3_bind_int64(stmt_, index, value));
  }
  void BindDouble(int index, double value) override {
    Check(sqlite3_bind_double(stmt_, index, value));
  }
  void BindText(int index, std::string_view value) override {
    // SQLITE_TRANSIENT: SQLite copies the text, so the caller's string may die before Step().
    Check(sqlite3_bind_text64(stmt_, index, value.data(), value.size(), SQLITE_TRANSIENT,
                              SQLITE_UTF8));
  }
  void BindBlob(int index, const void* data, std::size_t size) override {
    // A zero-length blob with a null pointer would bind NULL; "" keeps it an empty blob.
    Check(sqlite3_bind_blob64(stmt_, index, size == 0 ? "" : data, size, SQLITE_TRANSIENT));
  }
  void BindNull(int index) override { Check(sqlite3_bind_null(stmt_, index)); }
  int IndexOf(std::string_view name) const override {
    const int index = sqlite3_bind_parameter_index(stmt_, std::string(name).c_str());
    if (index == 0) throw SqlError(sql_, "no parameter named " + std::string(name), SQLITE_RANGE);
    return index;
  }
  bool Step() override {
    const int rc = sqlite3_step(stmt_);
    if (rc == SQLITE_ROW) return true;
    if (rc == SQLITE_DONE) return false;
    throw SqlError(sql_, Message(db_, rc), sqlite3_extended_errcode(db_));
  }
  int Changes() const override { return sqlite3_changes(db_); }
  void Reset() override {
    sqlite3_reset(stmt_);  // its code repeats the last Step()'s error, already thrown there
    sqlite3_clear_bindings(stmt_);
  }
  bool ColumnIsNull(int column) const override {
    return sqlite3_column_type(stmt_, column) == SQLITE_NULL;
  }
  std::int64_t ColumnInt(int column) const override { return sqlite3_column_int64(stmt_, column); }
  double ColumnDouble(int column) const override { return sqlite3_column_double(stmt_, column); }
  std::string ColumnText(int column) const override {
    const auto* text = sqlite3_column_text(stmt_, column);
    const int size = sqlite3_column_bytes(stmt_, column);  // after _text, as SQLite requires
    return text == nullptr ? std::string() : std::string(reinterpret_cast<const char*>(text), size);
  }
  std::vector<unsigned char> ColumnBlob(int column) const override {
    const auto* data = static_cast<const unsigned char*>(sqlite3_column_blob(stmt_, column));
    const int size = sqlite3_column_bytes(stmt_, column);
    return data == nullptr ? std::vector<unsigned char>()
                           : std::vector<unsigned char>(data, data + size);
  }

 private:
  void Check(int rc) const {
    if (rc != SQLITE_OK) throw SqlError(sql_, Message(db_, rc), sqlite3_extended_errcode(db_));
  }

  sqlite3* db_;
  sqlite3_stmt* stmt_ = nullptr;
  std::string sql_;
};

class SqliteConnection final : public ConnectionImpl {
 public:
  explicit SqliteConnection(const std::string& path) : path_(path) {
    const int rc =
        sqlite3_open_v2(path.c_str(), &db_, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, nullptr);
    if (rc != SQLITE_OK) {
      const std::string message = Message(db_, rc);
      sqlite3_close(db_);  // sqlite3_open_v2 allocates a handle even when it fails
      db_ = nullptr;
      throw SqlError("open", "cannot open database " + path + ": " + message, rc);
    }
    sqlite3_extended_result_codes(db_, 1);
    try {
      // A file that is not a database is only detected at the first read, so read the journal
      // mode first and name the path if that fails.
      if (path != Database::kMemory) {
        SqliteStatement wal(db_, "PRAGMA journal_mode=WAL");
        if (!wal.Step() || wal.ColumnText(0) != "wal") {
          throw SqlError("PRAGMA journal_mode=WAL", "database " + path + " refused WAL mode",
                         SQLITE_ERROR);
        }
      }
      Execute("PRAGMA foreign_keys=ON; PRAGMA synchronous=FULL;");
      sqlite3_busy_timeout(db_, Database::kBusyTimeoutMs);
      // foreign_keys silently does nothing in a build without them: check it took.
      SqliteStatement fk(db_, "PRAGMA foreign_keys");
      if (!fk.Step() || fk.ColumnInt(0) != 1) {
        throw SqlError("PRAGMA foreign_keys=ON", "this SQLite does not enforce foreign keys",
                       SQLITE_ERROR);
      }
    } catch (const SqlError& e) {
      sqlite3_close(db_);
      db_ = nullptr;
      if (e.message().find(path) != std::string::npos) throw;
      throw SqlError(e.sql(), "database " + path + ": " + e.message(), e.code());
    }
  }
  // sqlite3_close_v2 defers the close until the last statement is finalized.
  ~SqliteConnection() override {
    if (db_ != nullptr) sqlite3_close_v2(db_);
  }
  SqliteConnection(const SqliteConnection&) = delete;
  SqliteConnection& operator=(const SqliteConnection&) = delete;

  Backend backend() const override { return Backend::kSqlite; }

  void Execute(std::string_view sql) override {
    const std::string text(sql);
    char* error = nullptr;
    const int rc = sqlite3_exec(db_, text.c_str(), nullptr, nullptr, &error);
    if (rc != SQLITE_OK) {
      const std::string message = error != nullptr ? error : sqlite3_errstr(rc);
      sqlite3_free(error);
      throw SqlError(text, message, sqlite3_extended_errcode(db_));
    }
  }
  std::unique_ptr<StatementImpl> Prepare(const std::string& sql) override {
    return std::make_unique<SqliteStatement>(db_, sql);
  }
  std::int64_t TotalChanges() const override { return sqlite3_total_changes64(db_); }
  bool InTransaction() const override { return sqlite3_get_autocommit(db_) == 0; }
  bool Healthy() const override { return true; }
  void Begin() override { Execute("BEGIN IMMEDIATE"); }
  void ExecuteNoThrow(const std::string& sql) noexcept override {
    sqlite3_exec(db_, sql.c_str(), nullptr, nullptr, nullptr);
  }
  void BackupTo(const std::string& out_path) override;

 private:
  std::string path_;
  sqlite3* db_ = nullptr;
};

void SqliteConnection::BackupTo(const std::string& out_path) {
  namespace fs = std::filesystem;
  const std::string partial = out_path + ".partial";
  std::error_code ignored;
  fs::remove(partial, ignored);
  {
    // A bare connection, not a Database: the copy takes the source's page size and journal
    // mode from the pages themselves, and a WAL destination would refuse a page-size change.
    sqlite3* raw = nullptr;
    int rc =
        sqlite3_open_v2(partial.c_str(), &raw, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, nullptr);
    const std::unique_ptr<sqlite3, int (*)(sqlite3*)> out(raw, sqlite3_close_v2);
    if (rc != SQLITE_OK) {
      throw SqlError("backup", "cannot create backup " + partial + ": " + Message(raw, rc), rc);
    }
    sqlite3_backup* backup = sqlite3_backup_init(out.get(), "main", db_, "main");
    if (backup == nullptr) {
      const int code = sqlite3_extended_errcode(out.get());
      throw SqlError("backup",
                     "cannot start backup to " + out_path + ": " + sqlite3_errmsg(out.get()), code);
    }
    // Copy all pages in one step: it holds a read transaction on the source for the duration,
    // so the copy is one consistent snapshot; in WAL mode that does not block the writer.
    // BUSY/LOCKED only mean another connection holds a lock for a moment: retry.
    for (int attempt = 0; attempt < 100; ++attempt) {
      rc = sqlite3_backup_step(backup, -1);
      if (rc != SQLITE_BUSY && rc != SQLITE_LOCKED) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    sqlite3_backup_finish(backup);
    if (rc != SQLITE_DONE) {
      const std::string message = Message(out.get(), rc);
      fs::remove(partial, ignored);
      throw SqlError("backup", "backup to " + out_path + " failed: " + message, rc);
    }
  }  // closing the copy checkpoints its WAL into the file and removes -wal and -shm
  std::error_code ec;
  fs::rename(partial, out_path, ec);
  if (ec) {
    fs::remove(partial, ignored);
    throw Error("cannot write backup " + out_path + ": " + ec.message());
  }
}

}  // namespace

std::shared_ptr<ConnectionImpl> OpenSqlite(const std::string& path) {
  return std::make_shared<SqliteConnection>(path);
}

}  // namespace detail
}  // namespace epsqc::db
