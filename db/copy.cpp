#include "db/copy.hpp"

#include <bit>
#include <algorithm>
#include <filesystem>
#include <optional>
#include <utility>
#include <variant>

#include "db/connection_impl.hpp"
#include "db/crypto.hpp"
#include "db/schema.hpp"

namespace epsqc::db {
namespace {

// Rows read per statement. PostgreSQL (libpq) holds a statement's whole result in memory, so a
// table is read in batches by key (keyset paging); 500 channel rows of a 10 s trace at 1 kHz are
// 500 * 80 kB = 40 MB.
constexpr std::int64_t kCopyBatchRows = 500;

// One value as read: NULL, an integer, a text (or JSON text), or bytes.
using CopyValue =
    std::variant<std::monostate, std::int64_t, std::string, std::vector<unsigned char>, double>;
using CopyRow = std::vector<CopyValue>;

std::string CopyJoined(const std::vector<std::string>& names, std::string_view separator) {
  std::string out;
  for (const std::string& n : names) {
    if (!out.empty()) out += separator;
    out += n;
  }
  return out;
}

std::vector<std::string> CopyColumnNames(const CopyTable& table) {
  std::vector<std::string> names;
  for (const CopyColumn& c : table.columns) names.push_back(c.name);
  return names;
}

std::size_t CopyColumnIndex(const CopyTable& table, const std::string& name) {
  for (std::size_t i = 0; i < table.columns.size(); ++i) {
    if (table.columns[i].name == name) return i;
  }
  throw Error("db/copy.cpp: table " + table.name + " has no column " + name);
}

// "id 17" or "measurement_id 3, position 2": a row named in an error.
std::string CopyKeyText(const CopyTable& table, const CopyRow& row) {
  std::string out;
  for (const std::string& k : table.key) {
    if (!out.empty()) out += ", ";
    const CopyValue& v = row[CopyColumnIndex(table, k)];
    out += k + " " +
           (std::holds_alternative<std::int64_t>(v) ? std::to_string(std::get<std::int64_t>(v))
                                                    : std::string("?"));
  }
  return out;
}

const char* CopyKindName(ColumnKind kind) {
  switch (kind) {
    case ColumnKind::kInt:
      return "an integer";
    case ColumnKind::kText:
      return "a text";
    case ColumnKind::kJson:
      return "a JSON text";
    case ColumnKind::kBlob:
      return "a blob";
    case ColumnKind::kReal:
      return "a double";
  }
  return "?";
}

// SQLite's storage class (typeof) that a column of this kind holds, besides NULL.
std::string_view CopySqliteClass(ColumnKind kind) {
  switch (kind) {
    case ColumnKind::kInt:
      return "integer";
    case ColumnKind::kText:
    case ColumnKind::kJson:
      return "text";
    case ColumnKind::kBlob:
      return "blob";
    case ColumnKind::kReal:
      return "real";
  }
  return "?";
}

// A read snapshot of `db`, unless the caller has a transaction open (then its own is used).
// SQLite: a deferred BEGIN: the snapshot is taken at the first read and, in WAL mode, blocks no
// writer. PostgreSQL: REPEATABLE READ, so every statement sees the same snapshot (READ COMMITTED
// would take a new one per statement), READ ONLY; the session's idle-in-transaction timeout is
// lifted for it, since the snapshot waits while the target is written.
class CopySnapshot {
 public:
  explicit CopySnapshot(Database& db) : db_(db) {
    if (db_.InTransaction()) return;
    db_.Execute(db_.is_postgres() ? "BEGIN ISOLATION LEVEL REPEATABLE READ READ ONLY; "
                                    "SET LOCAL idle_in_transaction_session_timeout = 0"
                                  : "BEGIN");
    own_ = true;
  }
  ~CopySnapshot() {
    if (own_) db_.impl().ExecuteNoThrow("ROLLBACK");
  }
  CopySnapshot(const CopySnapshot&) = delete;
  CopySnapshot& operator=(const CopySnapshot&) = delete;

  // Ends the snapshot (it wrote nothing: ROLLBACK and COMMIT are the same).
  void End() {
    if (!own_) return;
    own_ = false;
    db_.Execute("ROLLBACK");
  }

 private:
  Database& db_;
  bool own_ = false;
};

std::int64_t CopyQueryInt(Database& db, const std::string& sql) {
  Statement s(db, sql);
  if (!s.Step()) throw Error("no row from: " + sql);
  return s.ColumnInt(0);
}

// Reads every row of `table` in key order, in batches (keyset paging: each batch starts after
// the last key of the one before), and calls `each` with it. On SQLite each value's storage
// class is checked against its column's kind (SQLite would store a text in an INTEGER column and
// read it back as a number): a value that is not what the schema says is an error, not a
// silent conversion. Returns the rows read.
template <typename Each, typename Batch>
std::int64_t CopyForEachRow(Database& db, const CopyTable& table, Each each, Batch after_batch) {
  const std::size_t n = table.columns.size();
  const bool sqlite = !db.is_postgres();
  std::string select = "SELECT " + CopyJoined(CopyColumnNames(table), ", ");
  if (sqlite) {
    for (const CopyColumn& c : table.columns) select += ", typeof(" + c.name + ")";
  }
  select += " FROM " + table.name;
  const std::string order = " ORDER BY " + CopyJoined(table.key, ", ");
  // Rows after the last key: (k1, k2) > (?1, ?2), a row-value comparison both engines answer
  // from the primary key's index.
  std::string after = " WHERE (" + CopyJoined(table.key, ", ") + ") > (";
  for (std::size_t k = 0; k < table.key.size(); ++k) {
    after += (k == 0 ? "?" : ", ?") + std::to_string(k + 1);
  }
  after += ")";
  const int limit_index = static_cast<int>(table.key.size()) + 1;
  Statement first(db, select + order + " LIMIT ?1");
  Statement next(db, select + after + order + " LIMIT ?" + std::to_string(limit_index));

  std::vector<std::size_t> key_columns;
  for (const std::string& k : table.key) key_columns.push_back(CopyColumnIndex(table, k));
  std::vector<std::int64_t> last_key(table.key.size());
  std::int64_t rows = 0;
  CopyRow row(n);
  for (bool started = false;; started = true) {
    Statement& s = started ? next : first;
    s.Reset();
    if (started) {
      for (std::size_t k = 0; k < last_key.size(); ++k) {
        s.BindInt(static_cast<int>(k + 1), last_key[k]);
      }
      s.BindInt(limit_index, kCopyBatchRows);
    } else {
      s.BindInt(1, kCopyBatchRows);
    }
    std::int64_t in_batch = 0;
    while (s.Step()) {
      for (std::size_t i = 0; i < n; ++i) {
        const CopyColumn& c = table.columns[i];
        if (sqlite) {
          const std::string storage = s.ColumnText(static_cast<int>(n + i));
          if (storage != "null" && storage != CopySqliteClass(c.kind)) {
            row[i] = std::monostate{};
            for (std::size_t k = 0; k < key_columns.size(); ++k) {
              row[key_columns[k]] = s.ColumnInt(static_cast<int>(key_columns[k]));
            }
            throw Error("database " + db.display_name() + ", table " + table.name + ", row " +
                        CopyKeyText(table, row) + ": column " + c.name + " holds a SQLite " +
                        storage + " value where the schema has " + CopyKindName(c.kind) +
                        "; it cannot be copied exactly");
          }
        }
        const int col = static_cast<int>(i);
        if (s.ColumnIsNull(col)) {
          row[i] = std::monostate{};
        } else if (c.kind == ColumnKind::kInt) {
          row[i] = s.ColumnInt(col);
        } else if (c.kind == ColumnKind::kBlob) {
          row[i] = s.ColumnBlob(col);
        } else if (c.kind == ColumnKind::kReal) {
          row[i] = s.ColumnDouble(col);
        } else {
          row[i] = s.ColumnText(col);
        }
      }
      for (std::size_t k = 0; k < key_columns.size(); ++k) {
        const CopyValue& v = row[key_columns[k]];
        if (!std::holds_alternative<std::int64_t>(v)) {
          throw Error("database " + db.display_name() + ", table " + table.name +
                      ": a row whose key column " + table.key[k] + " is not an integer");
        }
        last_key[k] = std::get<std::int64_t>(v);
      }
      each(static_cast<const CopyRow&>(row));
      ++rows;
      ++in_batch;
    }
    const bool done = in_batch < kCopyBatchRows;
    after_batch(rows, done);
    if (done) return rows;
  }
}

void CopyHashValue(Sha256& hash, const CopyValue& value) {
  unsigned char bytes[9];
  const auto put = [&](unsigned char tag, std::uint64_t number) {
    bytes[0] = tag;
    for (int b = 0; b < 8; ++b) bytes[1 + b] = static_cast<unsigned char>(number >> (8 * b));
    hash.Update(bytes, sizeof bytes);
  };
  if (std::holds_alternative<std::monostate>(value)) {
    bytes[0] = 0x00;
    hash.Update(bytes, 1);
  } else if (const auto* i = std::get_if<std::int64_t>(&value)) {
    put(0x01, static_cast<std::uint64_t>(*i));
  } else if (const auto* t = std::get_if<std::string>(&value)) {
    put(0x02, t->size());
    hash.Update(*t);
  } else if (const auto* d = std::get_if<double>(&value)) {
    put(0x04, std::bit_cast<std::uint64_t>(*d));
  } else {
    const auto& b = std::get<std::vector<unsigned char>>(value);
    put(0x03, b.size());
    hash.Update(b.data(), b.size());
  }
}

std::int64_t CopyValueBytes(const CopyValue& value) {
  if (const auto* t = std::get_if<std::string>(&value)) return static_cast<std::int64_t>(t->size());
  if (const auto* b = std::get_if<std::vector<unsigned char>>(&value)) {
    return static_cast<std::int64_t>(b->size());
  }
  return std::holds_alternative<std::int64_t>(value) || std::holds_alternative<double>(value) ? 8
                                                                                             : 0;
}

void CopyBind(Statement& s, int index, const CopyValue& value) {
  if (std::holds_alternative<std::monostate>(value)) {
    s.BindNull(index);
  } else if (const auto* i = std::get_if<std::int64_t>(&value)) {
    s.BindInt(index, *i);
  } else if (const auto* t = std::get_if<std::string>(&value)) {
    s.BindText(index, *t);  // PostgreSQL types it from its column: text, or json verbatim
  } else if (const auto* d = std::get_if<double>(&value)) {
    s.BindDouble(index, *d);
  } else {
    const auto& b = std::get<std::vector<unsigned char>>(value);
    static const unsigned char kNone = 0;
    s.BindBlob(index, b.empty() ? &kNone : b.data(), b.size());
  }
}

// Whether the two connections are one database (a copy onto itself).
bool CopySameDatabase(const Database& a, const Database& b) {
  if (a.backend() != b.backend()) return false;
  if (a.is_postgres()) return a.path() == b.path();
  if (a.in_memory() || b.in_memory()) return false;  // each connection has its own
  std::error_code ec;
  return a.path() == b.path() || std::filesystem::equivalent(a.path(), b.path(), ec);
}

// Refuses a database whose tables are not those of StoreTables(): a table or column it lacks,
// or one it has that the copy would leave behind.
void CopyRequireKnownTables(Database& db, std::string_view role) {
  const auto actual = SchemaTables(db);
  std::map<std::string, std::vector<std::string>> expected;
  for (const CopyTable& t : StoreTables()) {
    auto names = CopyColumnNames(t);
    std::sort(names.begin(), names.end());
    expected[t.name] = names;
  }
  const std::string where = std::string(role) + " " + db.display_name();
  const std::string fix =
      ": epsqc migrate copies the tables of db/copy.cpp StoreTables(), which must list every "
      "table and column of the schema";
  for (const auto& [table, columns] : actual) {
    const auto it = expected.find(table);
    if (it == expected.end()) {
      throw Error("the " + where + " has a table " + table + " that the copy does not know" + fix);
    }
    for (const std::string& c : columns) {
      if (!std::binary_search(it->second.begin(), it->second.end(), c)) {
        throw Error("the " + where + " has a column " + table + "." + c +
                    " that the copy does not know" + fix);
      }
    }
    for (const std::string& c : it->second) {
      if (!std::binary_search(columns.begin(), columns.end(), c)) {
        throw Error("the " + where + " lacks the column " + table + "." + c + fix);
      }
    }
  }
  for (const auto& [table, columns] : expected) {
    if (actual.count(table) == 0) throw Error("the " + where + " lacks the table " + table + fix);
  }
}

// Brings a source to the latest schema, as every command would; refuses a database that is not
// a store at all (an empty file or database: a mistyped --from).
void CopyPrepareSource(Database& from) {
  if (SchemaVersion(from) == 0) {
    throw Error("the source " + from.display_name() +
                " is not an epsqc store (schema version 0: no tables): nothing to copy");
  }
  Migrate(from);
}

void CopyRequireEmpty(Database& to) {
  for (const CopyTable& t : StoreTables()) {
    if (CopyQueryInt(to, "SELECT EXISTS (SELECT 1 FROM " + t.name + ")") == 0) continue;
    const std::int64_t rows = CopyQueryInt(to, "SELECT count(*) FROM " + t.name);
    throw TargetNotEmptyError("the target " + to.display_name() + " is not an empty store: table " +
                                  t.name + " has " + std::to_string(rows) +
                                  (rows == 1 ? " row" : " rows") +
                                  "; migrate copies only into an empty store (a new SQLite file "
                                  "or an empty PostgreSQL database) and never merges into or "
                                  "overwrites one",
                              t.name);
  }
}

}  // namespace

const std::vector<CopyTable>& StoreTables() {
  using K = ColumnKind;
  const auto C = [](std::string name, ColumnKind kind, std::string after_table = "") {
    return CopyColumn{std::move(name), kind, std::move(after_table)};
  };
  const auto T = [](std::string name, std::vector<CopyColumn> columns, std::vector<std::string> key,
                    bool identity = true) {
    return CopyTable{std::move(name), std::move(columns), std::move(key), identity};
  };
  // The schema of db/schema.cpp, version 6 (LatestSchemaVersion()), in the order the foreign
  // keys accept: a table comes after those it refers to. profiles.active_version_id refers to
  // profile_versions (which refer to profiles): it is set after them.
  static const std::vector<CopyTable> tables = {
      T("profiles",
        {C("id", K::kInt), C("name", K::kText), C("created_at_ms", K::kInt),
         C("active_version_id", K::kInt, "profile_versions")},
        {"id"}),
      T("profile_versions",
        {C("id", K::kInt), C("profile_id", K::kInt), C("version", K::kInt), C("model", K::kJson),
         C("tests", K::kJson), C("bands", K::kJson), C("author", K::kText), C("comment", K::kText),
         C("created_at_ms", K::kInt), C("extra", K::kJson)},
        {"id"}),
      T("measurements",
        {C("id", K::kInt), C("serial", K::kText), C("station", K::kText), C("line", K::kText),
         C("test", K::kText), C("profile_version_id", K::kInt), C("measured_at_ms", K::kInt),
         C("received_at_ms", K::kInt), C("idempotency_key", K::kText), C("metadata", K::kJson),
         C("num_samples", K::kInt)},
        {"id"}),
      T("measurement_channels",
        {C("measurement_id", K::kInt), C("position", K::kInt), C("name", K::kText),
         C("encoding", K::kText), C("samples", K::kBlob)},
        {"measurement_id", "position"}, false),
      T("results",
        {C("id", K::kInt), C("measurement_id", K::kInt), C("verdict", K::kText),
         C("metrics", K::kJson), C("violations", K::kJson), C("response", K::kJson),
         C("decided_at_ms", K::kInt)},
        {"id"}),
      T("tokens",
        {C("id", K::kInt), C("name", K::kText), C("role", K::kText), C("station", K::kText),
         C("sha256", K::kText), C("created_at_ms", K::kInt), C("revoked_at_ms", K::kInt)},
        {"id"}),
      T("audit_log",
        {C("id", K::kInt), C("at_ms", K::kInt), C("actor", K::kText), C("action", K::kText),
         C("profile_id", K::kInt), C("details", K::kJson)},
        {"id"}),
      // Jobs are copied as they stand: a running one is taken again by the first worker on the
      // target, its heartbeat being old.
      T("lab_jobs",
        {C("id", K::kInt), C("kind", K::kText), C("state", K::kText), C("owner", K::kText),
         C("profile", K::kText), C("profile_version_id", K::kInt), C("request", K::kJson),
         C("deadline_seconds", K::kReal), C("progress", K::kReal), C("progress_text", K::kText),
         C("created_at_ms", K::kInt), C("started_at_ms", K::kInt), C("finished_at_ms", K::kInt),
         C("worker", K::kText), C("heartbeat_at_ms", K::kInt), C("attempts", K::kInt),
         C("cancel_requested_by", K::kText), C("result", K::kJson), C("error", K::kJson),
         C("artifacts", K::kJson), C("applied_version", K::kInt)},
        {"id"}),
      T("units",
        {C("id", K::kInt), C("serial", K::kText), C("verdict", K::kText),
         C("deciding_test", K::kText),
         C("first_pass", K::kInt), C("plan_version_id", K::kInt),
         C("last_measurement_id", K::kInt), C("updated_at_ms", K::kInt),
         C("probable_causes", K::kJson), C("cause_search", K::kJson)},
        {"id"}),
  };
  return tables;
}

std::map<std::string, std::vector<std::string>> SchemaTables(Database& db) {
  std::map<std::string, std::vector<std::string>> tables;
  if (db.is_postgres()) {
    Statement names(db,
                    "SELECT table_name::text FROM information_schema.tables "
                    "WHERE table_schema = current_schema() AND table_type = 'BASE TABLE'");
    while (names.Step()) tables[names.ColumnText(0)];
    Statement columns(db,
                      "SELECT table_name::text, column_name::text FROM information_schema.columns "
                      "WHERE table_schema = current_schema()");
    while (columns.Step()) {
      const auto it = tables.find(columns.ColumnText(0));
      if (it != tables.end()) it->second.push_back(columns.ColumnText(1));  // not a view's
    }
    tables.erase("epsqc_schema");
  } else {
    Statement names(db,
                    "SELECT name FROM sqlite_schema WHERE type = 'table' "
                    "AND name NOT LIKE 'sqlite!_%' ESCAPE '!'");
    while (names.Step()) tables[names.ColumnText(0)];
    for (auto& [table, columns] : tables) {
      Statement info(db, "SELECT name FROM pragma_table_info(?1)");
      info.BindText(1, table);
      while (info.Step()) columns.push_back(info.ColumnText(0));
    }
  }
  for (auto& [table, columns] : tables) std::sort(columns.begin(), columns.end());
  return tables;
}

bool CopyReport::all_equal() const {
  return std::all_of(tables.begin(), tables.end(),
                     [](const CopyTableReport& t) { return t.equal(); });
}

std::int64_t CopyReport::rows_copied() const {
  std::int64_t sum = 0;
  for (const CopyTableReport& t : tables) sum += t.rows_copied;
  return sum;
}

std::int64_t CopyReport::bytes_copied() const {
  std::int64_t sum = 0;
  for (const CopyTableReport& t : tables) sum += t.bytes_copied;
  return sum;
}

std::vector<TableChecksum> ChecksumStore(Database& db, const CopyProgressCallback& progress,
                                         CopyProgress::Phase phase) {
  CopySnapshot snapshot(db);
  std::vector<TableChecksum> sums;
  for (const CopyTable& table : StoreTables()) {
    Sha256 hash;
    TableChecksum sum;
    sum.table = table.name;
    sum.rows = CopyForEachRow(
        db, table,
        [&](const CopyRow& row) {
          for (const CopyValue& v : row) CopyHashValue(hash, v);
        },
        [&](std::int64_t rows, bool done) {
          if (progress) progress({phase, table.name, rows, rows, done});
        });
    sum.sha256 = hash.HexDigest();
    sums.push_back(std::move(sum));
  }
  snapshot.End();
  return sums;
}

CopyReport CopyStore(Database& from, Database& to, const CopyProgressCallback& progress) {
  if (CopySameDatabase(from, to)) {
    throw Error("the source and the target are the same database (" + from.display_name() + ")");
  }
  if (from.InTransaction() || to.InTransaction()) {
    throw Error("CopyStore needs connections without an open transaction");
  }
  CopyPrepareSource(from);
  Migrate(to);
  CopyRequireKnownTables(from, "source");
  CopyRequireKnownTables(to, "target");

  CopyReport report;
  CopySnapshot snapshot(from);
  {
    Transaction tx(to);
    if (to.is_postgres()) {
      // No other writer while the target fills (a daemon started too early would take ids the
      // copy is about to insert); readers may still read. Our own table names, never input.
      std::vector<std::string> names;
      for (const CopyTable& t : StoreTables()) names.push_back(t.name);
      to.Execute("LOCK TABLE " + CopyJoined(names, ", ") +
                 " IN EXCLUSIVE MODE; SET LOCAL idle_in_transaction_session_timeout = 0");
    }
    CopyRequireEmpty(to);

    // Values of columns set after a later table: (table, column, the row's key values, value).
    struct Deferred {
      const CopyTable* table;
      std::size_t column;
      std::vector<CopyValue> key;
      CopyValue value;
    };
    std::vector<Deferred> deferred;

    for (const CopyTable& table : StoreTables()) {
      CopyTableReport t;
      t.table = table.name;
      const std::int64_t total = CopyQueryInt(from, "SELECT count(*) FROM " + table.name);
      const auto names = CopyColumnNames(table);
      std::string insert =
          "INSERT INTO " + table.name + " (" + CopyJoined(names, ", ") + ") VALUES (";
      for (std::size_t i = 0; i < names.size(); ++i) {
        insert += (i == 0 ? "?" : ", ?") + std::to_string(i + 1);
      }
      insert += ")";
      Statement put(to, insert);
      std::vector<std::size_t> key_columns;
      for (const std::string& k : table.key) key_columns.push_back(CopyColumnIndex(table, k));

      t.rows_copied = CopyForEachRow(
          from, table,
          [&](const CopyRow& row) {
            // A value can be refused as it is bound (PostgreSQL: a NUL byte in a text) or as the
            // row is inserted (a constraint, a trigger, an encoding).
            try {
              put.Reset();
              for (std::size_t i = 0; i < row.size(); ++i) {
                t.bytes_copied += CopyValueBytes(row[i]);
                if (!table.columns[i].after_table.empty() &&
                    !std::holds_alternative<std::monostate>(row[i])) {
                  Deferred d{&table, i, {}, row[i]};
                  for (std::size_t k : key_columns) d.key.push_back(row[k]);
                  deferred.push_back(std::move(d));
                  put.BindNull(static_cast<int>(i + 1));
                } else {
                  CopyBind(put, static_cast<int>(i + 1), row[i]);
                }
              }
              put.Run();
            } catch (const SqlError& e) {
              throw Error("table " + table.name + ", row " + CopyKeyText(table, row) +
                          ": the target " + to.display_name() + " refused it: " + e.message() +
                          "; nothing was copied");
            }
          },
          [&](std::int64_t rows, bool done) {
            if (progress) progress({CopyProgress::Phase::kCopy, table.name, rows, total, done});
          });
      if (t.rows_copied != total) {
        throw Error("table " + table.name + " of the source " + from.display_name() + " had " +
                    std::to_string(total) + " rows in its snapshot but " +
                    std::to_string(t.rows_copied) + " were read; nothing was copied");
      }

      // The references to this table held back until now.
      for (const Deferred& d : deferred) {
        const CopyTable& owner = *d.table;
        if (owner.columns[d.column].after_table != table.name) continue;
        std::string sql =
            "UPDATE " + owner.name + " SET " + owner.columns[d.column].name + " = ?1 WHERE ";
        for (std::size_t k = 0; k < owner.key.size(); ++k) {
          sql += (k == 0 ? "" : " AND ") + owner.key[k] + " = ?" + std::to_string(k + 2);
        }
        Statement set(to, sql);
        CopyBind(set, 1, d.value);
        for (std::size_t k = 0; k < d.key.size(); ++k) {
          CopyBind(set, static_cast<int>(k + 2), d.key[k]);
        }
        try {
          if (set.Run() != 1) throw Error("no such row");
        } catch (const Error& e) {
          throw Error("table " + owner.name + ": setting " + owner.columns[d.column].name +
                      " in the target " + to.display_name() + " failed: " + e.what() +
                      "; nothing was copied");
        }
      }
      report.tables.push_back(std::move(t));
    }

    if (to.is_postgres()) {
      // Inserting explicit ids does not advance an identity's sequence: set it so that the next
      // id is the highest copied + 1 (1 for an empty table), as SQLite's rowid continues.
      for (const CopyTable& table : StoreTables()) {
        if (!table.identity) continue;
        CopyQueryInt(to, "SELECT setval(pg_get_serial_sequence('" + table.name +
                             "', 'id'), COALESCE(max(id), 0) + 1, false) FROM " + table.name);
      }
    }
    tx.Commit();
  }

  // The check: both databases read back. The source in the snapshot the rows came from.
  const auto source = ChecksumStore(from, progress, CopyProgress::Phase::kVerifySource);
  snapshot.End();
  const auto target = ChecksumStore(to, progress, CopyProgress::Phase::kVerifyTarget);
  for (std::size_t i = 0; i < report.tables.size(); ++i) {
    report.tables[i].source = source.at(i);
    report.tables[i].target = target.at(i);
  }
  return report;
}

}  // namespace epsqc::db
