#pragma once
/// What the store's .cpp files share (private to db/): times as milliseconds, optional
/// parameters, and reading a row column after column.

#include <chrono>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>

#include "db/database.hpp"
#include "db/store.hpp"

namespace epsqc::db::rows {

using nlohmann::json;

inline std::int64_t ToMs(Time t) { return t.time_since_epoch().count(); }
inline Time FromMs(std::int64_t ms) { return Time(std::chrono::milliseconds(ms)); }

// An optional filter is `(CAST(?N AS TEXT) IS NULL OR column = ?N)`: the CAST gives the
// parameter its type on PostgreSQL, which cannot tell the type of a bare `?N IS NULL`.
inline void BindOptionalText(Statement& s, int index, const std::optional<std::string>& value) {
  if (value) {
    s.BindText(index, *value);
  } else {
    s.BindNull(index);
  }
}

// The current row of a statement, read column after column: a Read function is its column
// list in order and no index is numbered by hand. One read per statement (the order of two
// reads within one expression is unspecified).
class Row {
 public:
  explicit Row(const Statement& s) : s_(s) {}

  std::int64_t Int() { return s_.ColumnInt(next_++); }
  double Double() { return s_.ColumnDouble(next_++); }
  std::string Text() { return s_.ColumnText(next_++); }
  /// A JSON column (TEXT, json_valid by the CHECK constraints).
  json Json() { return json::parse(Text()); }
  /// A time column (INTEGER ms since the Unix epoch).
  Time Ms() { return FromMs(Int()); }
  /// The CHECK constraints admit no other names.
  Verdict AsVerdict() { return ParseVerdict(Text()).value(); }
  Role AsRole() { return ParseRole(Text()).value(); }
  // A NULL column is nothing.
  std::optional<std::int64_t> OptionalInt() { return Null() ? std::nullopt : std::optional(Int()); }
  std::optional<std::string> OptionalText() {
    return Null() ? std::nullopt : std::optional(Text());
  }
  std::optional<Time> OptionalMs() { return Null() ? std::nullopt : std::optional(Ms()); }
  /// A JSON value picked out of a document by `->` (its JSON text; NULL where the document
  /// has nothing there): the value, or null.
  json Picked() {
    const auto text = OptionalText();
    return text ? json::parse(*text) : json(nullptr);
  }

 private:
  // Whether the next column is NULL; if so, steps over it.
  bool Null() {
    if (!s_.ColumnIsNull(next_)) return false;
    ++next_;
    return true;
  }

  const Statement& s_;
  int next_ = 0;
};

// "SELECT <columns> <rest>": a column list below and the rest of a query.
inline std::string Select(std::string_view columns, std::string_view rest) {
  std::string sql = "SELECT ";
  sql.append(columns).append(" ").append(rest);
  return sql;
}

// Runs an INSERT ... RETURNING id and returns the id. A UNIQUE constraint that fails (a row
// with that key committed meanwhile by another connection, which only PostgreSQL lets happen:
// SQLite's writers take turns) is `conflict()`, thrown.
template <typename MakeConflict>
inline std::int64_t InsertedId(Statement& insert, MakeConflict conflict) {
  try {
    if (!insert.Step()) throw Error("INSERT returned no id: " + insert.sql());
    const std::int64_t id = insert.ColumnInt(0);
    insert.Step();  // finish the statement
    return id;
  } catch (const SqlError& e) {
    if (e.is_unique_violation()) throw conflict();
    throw;
  }
}

}  // namespace epsqc::db::rows
