#pragma once
/// The backends behind db::Database and db::Statement (private to db/): sqlite.cpp and
/// postgres.cpp each implement these two interfaces; database.cpp holds what both share.

#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "db/database.hpp"

namespace epsqc::db::detail {

class StatementImpl {
 public:
  virtual ~StatementImpl() = default;
  virtual void BindInt(int index, std::int64_t value) = 0;
  virtual void BindDouble(int index, double value) = 0;
  virtual void BindText(int index, std::string_view value) = 0;
  virtual void BindBlob(int index, const void* data, std::size_t size) = 0;
  virtual void BindNull(int index) = 0;
  /// The 1-based index of a named parameter (":serial"); throws SqlError if there is none.
  virtual int IndexOf(std::string_view name) const = 0;
  virtual bool Step() = 0;
  /// Rows changed by the last run of the statement.
  virtual int Changes() const = 0;
  virtual void Reset() = 0;
  virtual bool ColumnIsNull(int column) const = 0;
  virtual std::int64_t ColumnInt(int column) const = 0;
  virtual double ColumnDouble(int column) const = 0;
  virtual std::string ColumnText(int column) const = 0;
  virtual std::vector<unsigned char> ColumnBlob(int column) const = 0;
};

class ConnectionImpl {
 public:
  virtual ~ConnectionImpl() = default;
  virtual Backend backend() const = 0;
  virtual void Execute(std::string_view sql) = 0;
  virtual std::unique_ptr<StatementImpl> Prepare(const std::string& sql) = 0;
  virtual std::int64_t TotalChanges() const = 0;
  virtual bool InTransaction() const = 0;
  virtual bool Healthy() const = 0;
  /// Opens a top-level transaction (BEGIN IMMEDIATE / BEGIN).
  virtual void Begin() = 0;
  /// Runs SQL, ignoring any failure (a destructor's rollback).
  virtual void ExecuteNoThrow(const std::string& sql) noexcept = 0;
  virtual void BackupTo(const std::string& out_path) = 0;
};

std::shared_ptr<ConnectionImpl> OpenSqlite(const std::string& path);
std::shared_ptr<ConnectionImpl> OpenPostgres(const Locator& locator);

/// `?N` and `:name` parameters of SQL in our subset as PostgreSQL's `$N`, outside string
/// literals, quoted identifiers and comments (`::` casts are left alone). `names` receives
/// each named parameter's name (with its ':') and index, numbered after the highest `?N`, as
/// SQLite numbers them; `count` the highest index.
std::string ToPostgresParameters(std::string_view sql,
                                 std::vector<std::pair<std::string, int>>& names, int& count);

}  // namespace epsqc::db::detail
