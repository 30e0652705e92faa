// The PostgreSQL backend of db::Database: one libpq session per connection, statements prepared
// once per session and run with PQexecPrepared, every value a bound parameter (text format,
// bytea binary), results read in text format (exact for float8, whose output is the shortest
// text that reads back to the same double since PostgreSQL 12).

#include <libpq-fe.h>
#include <poll.h>

#include <charconv>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <optional>
#include <unordered_map>

#include "db/connection_impl.hpp"

namespace epsqc::db::detail {
namespace {

// PostgreSQL type OIDs (src/include/catalog/pg_type.dat; fixed since 7.x).
constexpr Oid kBoolOid = 16, kByteaOid = 17, kInt8Oid = 20, kFloat8Oid = 701;

// The SQLSTATE a failure without one is reported under: the connection itself failed.
constexpr const char* kConnectionFailure = "08006";

std::string Trimmed(std::string s) {
  while (!s.empty() && (s.back() == '\n' || s.back() == ' ')) s.pop_back();
  return s;
}

class PgConnection;

class PgStatement final : public StatementImpl {
 public:
  PgStatement(PgConnection& connection, const std::string& sql);
  ~PgStatement() override { Clear(); }
  PgStatement(const PgStatement&) = delete;
  PgStatement& operator=(const PgStatement&) = delete;

  void BindInt(int index, std::int64_t value) override {
    Set(index, std::to_string(value), kInt8Oid, 0);
  }
  void BindDouble(int index, double value) override {
    std::string text;
    if (std::isnan(value)) {
      text = "NaN";
    } else if (std::isinf(value)) {
      text = value > 0 ? "Infinity" : "-Infinity";
    } else {
      char buffer[64];
      const auto [end, ec] = std::to_chars(buffer, buffer + sizeof buffer, value);
      text.assign(buffer, end);  // shortest text that reads back to the same double
    }
    Set(index, std::move(text), kFloat8Oid, 0);
  }
  void BindText(int index, std::string_view value) override {
    // Text parameters go as C strings: a NUL byte would silently cut the value short, and
    // PostgreSQL cannot store one in a text anyway.
    if (value.find('\0') != std::string_view::npos) {
      throw SqlError(sql_,
                     "parameter " + std::to_string(index) +
                         " holds a NUL byte, which PostgreSQL cannot store in a text",
                     0, "22021");
    }
    Set(index, std::string(value), 0, 0);  // type 0: taken from where it is used
  }
  void BindBlob(int index, const void* data, std::size_t size) override {
    Set(index, std::string(static_cast<const char*>(data), size), kByteaOid, 1);
  }
  void BindNull(int index) override {
    Check(index);
    values_[index - 1].reset();
    types_[index - 1] = 0;
    formats_[index - 1] = 0;
  }
  int IndexOf(std::string_view name) const override {
    for (const auto& [known, index] : names_) {
      if (known == name) return index;
    }
    throw SqlError(sql_, "no parameter named " + std::string(name), 0, "42P02");
  }
  bool Step() override;
  int Changes() const override { return changes_; }
  void Reset() override {
    Clear();
    for (auto& v : values_) v.reset();
    std::fill(types_.begin(), types_.end(), 0);
    std::fill(formats_.begin(), formats_.end(), 0);
  }
  bool ColumnIsNull(int column) const override {
    return !Valid(column) || PQgetisnull(result_, row_, column) != 0;
  }
  std::int64_t ColumnInt(int column) const override {
    if (ColumnIsNull(column)) return 0;
    const char* text = PQgetvalue(result_, row_, column);
    if (PQftype(result_, column) == kBoolOid) return text[0] == 't' ? 1 : 0;
    return std::strtoll(text, nullptr, 10);
  }
  double ColumnDouble(int column) const override {
    if (ColumnIsNull(column)) return 0;
    // strtod reads PostgreSQL's "Infinity", "-Infinity" and "NaN" too.
    return std::strtod(PQgetvalue(result_, row_, column), nullptr);
  }
  std::string ColumnText(int column) const override {
    if (ColumnIsNull(column)) return {};
    return std::string(PQgetvalue(result_, row_, column),
                       static_cast<std::size_t>(PQgetlength(result_, row_, column)));
  }
  std::vector<unsigned char> ColumnBlob(int column) const override;

 private:
  void Check(int index) const {
    if (index < 1 || index > count_) {
      throw SqlError(sql_,
                     "parameter index " + std::to_string(index) +
                         " out of range (the statement has " + std::to_string(count_) + ")",
                     0, "42P02");
    }
  }
  void Set(int index, std::string value, Oid type, int format) {
    Check(index);
    values_[index - 1] = std::move(value);
    types_[index - 1] = type;
    formats_[index - 1] = format;
  }
  bool Valid(int column) const {
    return result_ != nullptr && row_ >= 0 && row_ < PQntuples(result_) && column >= 0 &&
           column < PQnfields(result_);
  }
  void Clear() {
    if (result_ != nullptr) PQclear(result_);
    result_ = nullptr;
    row_ = -1;
    executed_ = false;
  }

  PgConnection& connection_;
  std::string sql_;   ///< as written (for errors)
  std::string text_;  ///< with $N parameters
  std::vector<std::pair<std::string, int>> names_;
  int count_ = 0;
  std::vector<std::optional<std::string>> values_;
  std::vector<Oid> types_;
  std::vector<int> formats_;
  PGresult* result_ = nullptr;
  int row_ = -1;
  bool executed_ = false;
  int changes_ = 0;
};

class PgConnection final : public ConnectionImpl {
 public:
  explicit PgConnection(const Locator& locator) : display_(locator.display) {
    // Our defaults first: the URI's own settings (expanded from dbname) override them.
    const char* keys[] = {"connect_timeout",
                          "application_name",
                          "keepalives",
                          "keepalives_idle",
                          "keepalives_interval",
                          "keepalives_count",
                          "tcp_user_timeout",
                          "dbname",
                          nullptr};
    const std::string timeout = std::to_string(Database::kConnectTimeoutSeconds);
    const char* values[] = {timeout.c_str(),        "epsqc", "1", "10", "5", "3", "15000",
                            locator.target.c_str(), nullptr};
    conn_ = PQconnectdbParams(keys, values, 1);
    if (conn_ == nullptr || PQstatus(conn_) != CONNECTION_OK) {
      const std::string message =
          conn_ != nullptr ? Trimmed(PQerrorMessage(conn_)) : std::string("out of memory");
      if (conn_ != nullptr) PQfinish(conn_);
      conn_ = nullptr;
      throw SqlError("connect", "cannot connect to PostgreSQL at " + display_ + ": " + message, 0,
                     kConnectionFailure);
    }
    // Notices (e.g. "relation already exists, skipping") are not errors: not on stderr.
    PQsetNoticeProcessor(
        conn_, [](void*, const char*) {}, nullptr);
    // A commit is durable when it returns (the station is told only then); times are UTC;
    // no lock is waited on longer than SQLite's busy timeout; a session left idle inside a
    // transaction (a daemon stopped in a debugger) frees its locks after a minute.
    Execute("SET synchronous_commit = on; SET TIME ZONE 'UTC'; SET lock_timeout = " +
            std::to_string(Database::kBusyTimeoutMs) +
            "; SET idle_in_transaction_session_timeout = 60000; "
            "SET client_min_messages = warning");
  }
  ~PgConnection() override {
    if (conn_ != nullptr) PQfinish(conn_);
  }
  PgConnection(const PgConnection&) = delete;
  PgConnection& operator=(const PgConnection&) = delete;

  Backend backend() const override { return Backend::kPostgres; }

  void Execute(std::string_view sql) override {
    const std::string text(sql);
    PGresult* result = PQexec(conn_, text.c_str());
    const ExecStatusType status = PQresultStatus(result);
    if (status != PGRES_COMMAND_OK && status != PGRES_TUPLES_OK) Fail(text, result);
    PQclear(result);
  }
  std::unique_ptr<StatementImpl> Prepare(const std::string& sql) override {
    return std::make_unique<PgStatement>(*this, sql);
  }
  std::int64_t TotalChanges() const override { return total_changes_; }
  bool InTransaction() const override {
    const PGTransactionStatusType s = PQtransactionStatus(conn_);
    return s == PQTRANS_INTRANS || s == PQTRANS_INERROR || s == PQTRANS_ACTIVE;
  }
  bool Healthy() const override {
    if (PQstatus(conn_) != CONNECTION_OK) return false;
    if (PQtransactionStatus(conn_) != PQTRANS_IDLE) return true;
    // An idle session: a server that shut down or restarted has sent its "terminating
    // connection" message or closed the socket; reading it now marks the connection bad,
    // so the pool opens a new one instead of failing the next request.
    pollfd p{PQsocket(conn_), POLLIN, 0};
    if (::poll(&p, 1, 0) > 0) {
      if (PQconsumeInput(conn_) == 0) return false;
      while (PGnotify* n = PQnotifies(conn_)) PQfreemem(n);
    }
    return PQstatus(conn_) == CONNECTION_OK;
  }
  void Begin() override { Execute("BEGIN ISOLATION LEVEL READ COMMITTED"); }
  void ExecuteNoThrow(const std::string& sql) noexcept override {
    if (PQstatus(conn_) != CONNECTION_OK) return;
    PQclear(PQexec(conn_, sql.c_str()));
  }
  void BackupTo(const std::string&) override {
    throw Error(
        "epsqc backup copies a SQLite file; back a PostgreSQL store up with pg_dump "
        "(docs/postgresql.md)");
  }

  PGconn* conn() const { return conn_; }
  const std::string& display() const { return display_; }
  void CountChanges(PGresult* result, int changed) {
    const char* status = PQcmdStatus(result);
    if (std::strncmp(status, "INSERT", 6) == 0 || std::strncmp(status, "UPDATE", 6) == 0 ||
        std::strncmp(status, "DELETE", 6) == 0) {
      total_changes_ += changed;
    }
  }

  /// The name of the prepared statement for this text and these parameter types, preparing
  /// it on first use. Bounded: past kMaxPrepared texts the session's statements are dropped.
  const std::string& Prepared(const std::string& sql, const std::string& text,
                              const std::vector<Oid>& types) {
    std::string key = text;
    key += '\x1f';
    for (Oid t : types) key += std::to_string(t) + ",";
    if (const auto it = prepared_.find(key); it != prepared_.end()) return it->second;
    if (prepared_.size() >= kMaxPrepared) {
      Execute("DEALLOCATE ALL");
      prepared_.clear();
    }
    std::string name = "epsqc_" + std::to_string(next_name_++);
    PGresult* result = PQprepare(conn_, name.c_str(), text.c_str(), static_cast<int>(types.size()),
                                 types.empty() ? nullptr : types.data());
    if (PQresultStatus(result) != PGRES_COMMAND_OK) Fail(sql, result);
    PQclear(result);
    return prepared_.emplace(std::move(key), std::move(name)).first->second;
  }

  /// Throws the SqlError of a failed result (or of the connection, if there is no result),
  /// clearing the result.
  [[noreturn]] void Fail(const std::string& sql, PGresult* result) const {
    std::string state, message;
    if (result != nullptr) {
      if (const char* s = PQresultErrorField(result, PG_DIAG_SQLSTATE)) state = s;
      if (const char* m = PQresultErrorField(result, PG_DIAG_MESSAGE_PRIMARY)) message = m;
      if (const char* d = PQresultErrorField(result, PG_DIAG_MESSAGE_DETAIL)) {
        message += std::string(" (") + d + ")";
      }
      PQclear(result);
    }
    if (message.empty()) message = Trimmed(PQerrorMessage(conn_));
    if (state.empty()) state = PQstatus(conn_) == CONNECTION_OK ? "XX000" : kConnectionFailure;
    if (state == kConnectionFailure || state.compare(0, 2, "08") == 0 || state == "57P01") {
      message = "PostgreSQL at " + display_ + ": " + message;
    }
    throw SqlError(sql, message, 0, state);
  }

 private:
  static constexpr std::size_t kMaxPrepared = 512;

  PGconn* conn_ = nullptr;
  std::string display_;
  std::unordered_map<std::string, std::string> prepared_;
  int next_name_ = 0;
  std::int64_t total_changes_ = 0;
};

PgStatement::PgStatement(PgConnection& connection, const std::string& sql)
    : connection_(connection), sql_(sql) {
  text_ = ToPostgresParameters(sql, names_, count_);
  values_.resize(static_cast<std::size_t>(count_));
  types_.assign(static_cast<std::size_t>(count_), 0);
  formats_.assign(static_cast<std::size_t>(count_), 0);
}

bool PgStatement::Step() {
  if (!executed_) {
    const std::string& name = connection_.Prepared(sql_, text_, types_);
    std::vector<const char*> values(values_.size());
    std::vector<int> lengths(values_.size());
    for (std::size_t i = 0; i < values_.size(); ++i) {
      values[i] = values_[i] ? values_[i]->data() : nullptr;
      lengths[i] = values_[i] ? static_cast<int>(values_[i]->size()) : 0;
    }
    result_ = PQexecPrepared(connection_.conn(), name.c_str(), count_,
                             values.empty() ? nullptr : values.data(),
                             lengths.empty() ? nullptr : lengths.data(),
                             formats_.empty() ? nullptr : formats_.data(), 0);
    const ExecStatusType status = PQresultStatus(result_);
    if (status != PGRES_TUPLES_OK && status != PGRES_COMMAND_OK) {
      PGresult* failed = std::exchange(result_, nullptr);
      connection_.Fail(sql_, failed);
    }
    executed_ = true;
    changes_ = std::atoi(PQcmdTuples(result_));
    connection_.CountChanges(result_, changes_);
    row_ = 0;
  } else if (row_ < PQntuples(result_)) {
    ++row_;
  }
  return row_ < PQntuples(result_);
}

std::vector<unsigned char> PgStatement::ColumnBlob(int column) const {
  if (ColumnIsNull(column)) return {};
  const char* text = PQgetvalue(result_, row_, column);
  const auto length = static_cast<std::size_t>(PQgetlength(result_, row_, column));
  if (PQftype(result_, column) != kByteaOid) {
    return std::vector<unsigned char>(text, text + length);
  }
  // bytea in text format is hex ("\x" and two digits a byte; bytea_output = hex, the default
  // since 9.0).
  if (length < 2 || text[0] != '\\' || text[1] != 'x' || length % 2 != 0) {
    throw SqlError(sql_, "bytea column " + std::to_string(column) + " is not in hex format", 0,
                   "XX000");
  }
  const auto nibble = [&](char c) -> unsigned {
    if (c >= '0' && c <= '9') return static_cast<unsigned>(c - '0');
    if (c >= 'a' && c <= 'f') return static_cast<unsigned>(c - 'a' + 10);
    if (c >= 'A' && c <= 'F') return static_cast<unsigned>(c - 'A' + 10);
    throw SqlError(sql_, "bytea column holds a non-hex digit", 0, "XX000");
  };
  std::vector<unsigned char> bytes((length - 2) / 2);
  for (std::size_t i = 0; i < bytes.size(); ++i) {
    bytes[i] = static_cast<unsigned char>((nibble(text[2 + 2 * i]) << 4) | nibble(text[3 + 2 * i]));
  }
  return bytes;
}

}  // namespace

std::shared_ptr<ConnectionImpl> OpenPostgres(const Locator& locator) {
  return std::make_shared<PgConnection>(locator);
}

}  // namespace epsqc::db::detail
