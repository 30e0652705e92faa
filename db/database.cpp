#include <sqlite3.h>

#include <atomic>
#include <cctype>

#include "db/connection_impl.hpp"

namespace epsqc::db {

std::string_view BackendName(Backend backend) {
  return backend == Backend::kPostgres ? "postgresql" : "sqlite";
}

namespace {

bool StartsWith(std::string_view s, std::string_view prefix) {
  return s.substr(0, prefix.size()) == prefix;
}

// A libpq URI without the password of its user info (`postgresql://user:secret@host/db` ->
// `postgresql://user:***@host/db`) and without a `password=` query parameter's value.
std::string WithoutPassword(std::string uri) {
  const auto scheme = uri.find("://");
  if (scheme != std::string::npos) {
    const auto start = scheme + 3;
    const auto at = uri.find('@', start);
    const auto slash = uri.find('/', start);
    if (at != std::string::npos && (slash == std::string::npos || at < slash)) {
      const auto colon = uri.find(':', start);
      if (colon != std::string::npos && colon < at) uri.replace(colon + 1, at - colon - 1, "***");
    }
  }
  for (std::size_t p = uri.find("password="); p != std::string::npos;
       p = uri.find("password=", p + 1)) {
    const auto end = uri.find('&', p);
    const auto value = p + 9;
    uri.replace(value, (end == std::string::npos ? uri.size() : end) - value, "***");
  }
  return uri;
}

}  // namespace

Locator ParseLocator(const std::string& text) {
  if (text.empty()) throw Error("no database given (a SQLite path or a postgresql:// URI)");
  Locator l;
  if (StartsWith(text, "postgresql://") || StartsWith(text, "postgres://")) {
    l.backend = Backend::kPostgres;
    l.target = text;
    l.display = WithoutPassword(text);
    return l;
  }
  l.target = StartsWith(text, "sqlite:") ? text.substr(7) : text;
  if (l.target.empty()) throw Error("'sqlite:' needs a path after it");
  l.display = l.target;
  return l;
}

// ---------------------------------------------------------------------------------------------
// Errors

std::string SqlError::Excerpt(std::string_view sql) {
  constexpr std::size_t kShown = 240;
  std::string out;
  std::size_t i = 0;
  for (; i < sql.size() && out.size() < kShown; ++i) {
    const bool space = std::isspace(static_cast<unsigned char>(sql[i])) != 0;
    if (!space) {
      out += sql[i];
    } else if (!out.empty() && out.back() != ' ') {
      out += ' ';
    }
  }
  while (i < sql.size() && std::isspace(static_cast<unsigned char>(sql[i]))) ++i;
  while (!out.empty() && out.back() == ' ') out.pop_back();
  if (i < sql.size()) out += "... (+" + std::to_string(sql.size() - i) + " bytes)";
  return out;
}

bool SqlError::is_constraint() const {
  if (!sqlstate_.empty()) return sqlstate_.compare(0, 2, "23") == 0;
  return (code_ & 0xff) == SQLITE_CONSTRAINT;
}

bool SqlError::is_unique_violation() const {
  if (!sqlstate_.empty()) return sqlstate_ == "23505";
  return code_ == SQLITE_CONSTRAINT_UNIQUE || code_ == SQLITE_CONSTRAINT_PRIMARYKEY;
}

bool SqlError::is_unavailable() const {
  if (!sqlstate_.empty()) {
    const std::string_view cls = std::string_view(sqlstate_).substr(0, 2);
    return cls == "08" || cls == "53" || cls == "58" || sqlstate_ == "57P01" ||
           sqlstate_ == "57P02" || sqlstate_ == "57P03" || sqlstate_ == "25006" ||
           sqlstate_ == "55P03" || sqlstate_ == "40P01" || sqlstate_ == "40001" ||
           sqlstate_ == "57014";  // 57014: statement_timeout (a server overloaded)
  }
  switch (code_ & 0xff) {
    case SQLITE_BUSY:
    case SQLITE_LOCKED:
    case SQLITE_FULL:
    case SQLITE_READONLY:
    case SQLITE_IOERR:
    case SQLITE_CANTOPEN:
    case SQLITE_PROTOCOL:
      return true;
    default:
      return false;
  }
}

bool SqlError::is_bad_value() const { return sqlstate_.compare(0, 2, "22") == 0; }

// ---------------------------------------------------------------------------------------------
// Parameters for PostgreSQL

namespace detail {

std::string ToPostgresParameters(std::string_view sql,
                                 std::vector<std::pair<std::string, int>>& names, int& count) {
  std::string out;
  out.reserve(sql.size() + 8);
  count = 0;
  names.clear();
  const auto ident = [](char c) { return std::isalnum(static_cast<unsigned char>(c)) || c == '_'; };
  std::size_t i = 0;
  while (i < sql.size()) {
    const char c = sql[i];
    if (c == '\'' || c == '"') {  // a literal or quoted identifier; a doubled quote stays in
      const std::size_t end = sql.find(c, i + 1);
      const std::size_t stop = end == std::string_view::npos ? sql.size() : end + 1;
      out.append(sql.substr(i, stop - i));
      i = stop;
    } else if (c == '-' && i + 1 < sql.size() && sql[i + 1] == '-') {
      const std::size_t end = sql.find('\n', i);
      const std::size_t stop = end == std::string_view::npos ? sql.size() : end;
      out.append(sql.substr(i, stop - i));
      i = stop;
    } else if (c == '?' && i + 1 < sql.size() &&
               std::isdigit(static_cast<unsigned char>(sql[i + 1]))) {
      std::size_t j = i + 1;
      int n = 0;
      while (j < sql.size() && std::isdigit(static_cast<unsigned char>(sql[j])) && n < 100000) {
        n = n * 10 + (sql[j] - '0');
        ++j;
      }
      count = std::max(count, n);
      out += '$';
      out += std::to_string(n);
      i = j;
    } else if (c == ':' && i + 1 < sql.size() && sql[i + 1] == ':') {
      out.append("::");
      i += 2;
    } else if (c == ':' && i + 1 < sql.size() &&
               (std::isalpha(static_cast<unsigned char>(sql[i + 1])) || sql[i + 1] == '_')) {
      std::size_t j = i + 1;
      while (j < sql.size() && ident(sql[j])) ++j;
      const std::string name(sql.substr(i, j - i));
      int index = 0;
      for (const auto& [known, k] : names) {
        if (known == name) index = k;
      }
      if (index == 0) {
        index = ++count;
        names.emplace_back(name, index);
      }
      out += '$';
      out += std::to_string(index);
      i = j;
    } else {
      out += c;
      ++i;
    }
  }
  return out;
}

}  // namespace detail

// ---------------------------------------------------------------------------------------------
// Database

Database::Database(const std::string& locator) : locator_(ParseLocator(locator)) {
  impl_ = locator_.backend == Backend::kPostgres ? detail::OpenPostgres(locator_)
                                                 : detail::OpenSqlite(locator_.target);
}

Database::~Database() = default;
Database::Database(Database&& other) noexcept = default;
Database& Database::operator=(Database&& other) noexcept = default;

Backend Database::backend() const { return locator_.backend; }
std::int64_t Database::TotalChanges() const { return impl_->TotalChanges(); }
bool Database::healthy() const { return impl_->Healthy(); }
void Database::Execute(std::string_view sql) { impl_->Execute(sql); }
bool Database::InTransaction() const { return impl_->InTransaction(); }
void Database::BackupTo(const std::string& out_path) const { impl_->BackupTo(out_path); }

// ---------------------------------------------------------------------------------------------
// Statement

// The statement keeps its connection alive: a Statement outliving its Database crashes nothing.
Statement::Statement(Database& db, std::string_view sql)
    : sql_(sql), connection_(db.shared_impl()), impl_(db.impl().Prepare(sql_)) {}

Statement::~Statement() = default;

Statement& Statement::BindInt(int index, std::int64_t value) {
  impl_->BindInt(index, value);
  return *this;
}
Statement& Statement::BindDouble(int index, double value) {
  impl_->BindDouble(index, value);
  return *this;
}
Statement& Statement::BindText(int index, std::string_view value) {
  impl_->BindText(index, value);
  return *this;
}
Statement& Statement::BindBlob(int index, const void* data, std::size_t size) {
  impl_->BindBlob(index, data, size);
  return *this;
}
Statement& Statement::BindNull(int index) {
  impl_->BindNull(index);
  return *this;
}
Statement& Statement::BindInt(std::string_view name, std::int64_t value) {
  return BindInt(impl_->IndexOf(name), value);
}
Statement& Statement::BindDouble(std::string_view name, double value) {
  return BindDouble(impl_->IndexOf(name), value);
}
Statement& Statement::BindText(std::string_view name, std::string_view value) {
  return BindText(impl_->IndexOf(name), value);
}
Statement& Statement::BindBlob(std::string_view name, const void* data, std::size_t size) {
  return BindBlob(impl_->IndexOf(name), data, size);
}
Statement& Statement::BindNull(std::string_view name) { return BindNull(impl_->IndexOf(name)); }

bool Statement::Step() { return impl_->Step(); }

int Statement::Run() {
  if (Step()) throw SqlError(sql_, "returned a row where none was expected", SQLITE_MISUSE);
  return impl_->Changes();
}

void Statement::Reset() { impl_->Reset(); }
bool Statement::ColumnIsNull(int column) const { return impl_->ColumnIsNull(column); }
std::int64_t Statement::ColumnInt(int column) const { return impl_->ColumnInt(column); }
double Statement::ColumnDouble(int column) const { return impl_->ColumnDouble(column); }
std::string Statement::ColumnText(int column) const { return impl_->ColumnText(column); }
std::vector<unsigned char> Statement::ColumnBlob(int column) const {
  return impl_->ColumnBlob(column);
}

// ---------------------------------------------------------------------------------------------
// Transaction

Transaction::Transaction(Database& db) : db_(db) {
  if (db_.InTransaction()) {
    // Inside another transaction (a Store operation composed into a larger one): a savepoint,
    // so this part can still roll back alone while the outer transaction decides the commit.
    static std::atomic<unsigned long> counter{0};
    savepoint_ = "epsqc_sp_" + std::to_string(counter++);
    db_.Execute("SAVEPOINT " + savepoint_);  // our own counter, never input
  } else {
    db_.impl().Begin();
  }
}

Transaction::~Transaction() {
  if (done_) return;
  // Failures are ignored: a destructor must not throw, and a failed ROLLBACK (the transaction
  // already rolled back after an I/O error, or the connection gone) leaves nothing to undo.
  if (savepoint_.empty()) {
    db_.impl().ExecuteNoThrow("ROLLBACK");
  } else {
    db_.impl().ExecuteNoThrow("ROLLBACK TO " + savepoint_ + "; RELEASE " + savepoint_);
  }
}

void Transaction::Commit() {
  db_.Execute(savepoint_.empty() ? std::string("COMMIT") : "RELEASE " + savepoint_);
  done_ = true;
}

}  // namespace epsqc::db
