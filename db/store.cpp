#include "db/store.hpp"

#include <algorithm>
#include <array>
#include <bit>
#include <cstring>
#include <map>
#include <memory>

#include "core/common/utf8.hpp"
#include "db/crypto.hpp"
#include "db/rows.hpp"
#include "db/schema.hpp"
#include "db/trace_codec.hpp"

namespace epsqc::db {
namespace {

using nlohmann::json;
using rows::BindOptionalText;
using rows::FromMs;
using rows::InsertedId;
using rows::Row;
using rows::Select;
using rows::ToMs;

// The ListMeasurements filter on ids (?1) and serials (?2), each bound as a JSON array or NULL.
std::string_view IdsAndSerials(const Database& db) {
  if (db.is_postgres()) {
    return "(CAST(?1 AS TEXT) IS NULL OR m.id IN "
           "(SELECT CAST(value AS BIGINT) FROM json_array_elements_text(CAST(?1 AS JSON)))) "
           "AND (CAST(?2 AS TEXT) IS NULL OR m.serial IN "
           "(SELECT value FROM json_array_elements_text(CAST(?2 AS JSON)))) ";
  }
  return "(?1 IS NULL OR m.id IN (SELECT value FROM json_each(?1))) "
         "AND (?2 IS NULL OR m.serial IN (SELECT value FROM json_each(?2))) ";
}

// How new traces are stored: losslessly and about half the size (db/trace_codec.hpp).
constexpr SampleEncoding kStoredEncoding = SampleEncoding::kShuffleDeflate;

constexpr std::array<std::string_view, 4> kRoleNames = {"viewer", "station", "engineer", "admin"};

// ---------------------------------------------------------------------------------------------
// Rows to structs. Each struct read from the database has one column list (a constant of this
// file, joined into the SELECT text of every query of that struct; values are always bound,
// never joined) and one Read function that takes the columns in the list's order. A column is
// added by adding it to both, side by side.

// profile_versions v JOIN profiles p
constexpr std::string_view kVersionColumns =
    "v.id, v.profile_id, p.name, v.version, v.model, v.tests, v.bands, v.author, v.comment, "
    "v.created_at_ms, v.extra";

ProfileVersion ReadVersion(const Statement& s) {
  Row r(s);
  ProfileVersion v;
  v.id = r.Int();
  v.profile_id = r.Int();
  v.profile_name = r.Text();
  v.version = static_cast<int>(r.Int());
  v.model = r.Json();
  v.tests = r.Json();
  v.bands = r.Json();
  v.author = r.Text();
  v.comment = r.Text();
  v.created_at = r.Ms();
  v.extra = r.Json();
  return v;
}

// profiles p
constexpr std::string_view kSummaryColumns =
    "p.id, p.name, p.created_at_ms, p.active_version_id, "
    "(SELECT version FROM profile_versions WHERE id = p.active_version_id), "
    "(SELECT coalesce(max(version), 0) FROM profile_versions WHERE profile_id = p.id)";

ProfileSummary ReadSummary(const Statement& s) {
  Row r(s);
  ProfileSummary p;
  p.id = r.Int();
  p.name = r.Text();
  p.created_at = r.Ms();
  p.active_version_id = r.OptionalInt();
  if (const auto version = r.OptionalInt()) p.active_version = static_cast<int>(*version);
  p.latest_version = static_cast<int>(r.Int());
  return p;
}

// audit_log a LEFT JOIN profiles p
constexpr std::string_view kAuditColumns = "a.id, a.at_ms, a.actor, a.action, p.name, a.details";

AuditEntry ReadAudit(const Statement& s) {
  Row r(s);
  AuditEntry e;
  e.id = r.Int();
  e.at = r.Ms();
  e.actor = r.Text();
  e.action = r.Text();
  e.profile_name = r.OptionalText();
  e.details = r.Json();
  return e;
}

// measurements; the last column is no field of Measurement: the sample count every channel
// must have, returned in `num_samples`. The channels are read by their own query.
constexpr std::string_view kMeasurementColumns =
    "id, serial, station, line, test, profile_version_id, measured_at_ms, received_at_ms, "
    "idempotency_key, metadata, num_samples";

Measurement ReadMeasurement(const Statement& s, std::size_t& num_samples) {
  Row r(s);
  Measurement m;
  m.id = r.Int();
  m.serial = r.Text();
  m.station = r.Text();
  m.line = r.Text();
  m.test = r.Text();
  m.profile_version_id = r.Int();
  m.measured_at = r.Ms();
  m.received_at = r.Ms();
  m.idempotency_key = r.OptionalText();
  for (const json& pair : r.Json()) {
    m.trace.metadata.emplace_back(pair.at(0).get<std::string>(), pair.at(1).get<std::string>());
  }
  num_samples = static_cast<std::size_t>(r.Int());
  return m;
}

// results
constexpr std::string_view kResultColumns =
    "id, measurement_id, verdict, metrics, violations, response, decided_at_ms";

Result ReadResult(const Statement& s) {
  Row r(s);
  Result result;
  result.id = r.Int();
  result.measurement_id = r.Int();
  result.verdict = r.AsVerdict();
  result.metrics = r.Json();
  result.violations = r.Json();
  result.response = r.Json();
  result.decided_at = r.Ms();
  return result;
}

// measurements m JOIN results r
constexpr std::string_view kRecordedColumns = "m.id, r.id, r.response";

// `repeated`: what is read is always an earlier request's.
Recorded ReadRecorded(const Statement& s) {
  Row r(s);
  Recorded recorded;
  recorded.measurement_id = r.Int();
  recorded.result_id = r.Int();
  recorded.response = r.Json();
  recorded.repeated = true;
  return recorded;
}

// measurements m JOIN results r JOIN profile_versions v JOIN profiles p
constexpr std::string_view kMeasurementRowColumns =
    "m.id, m.serial, m.station, m.line, m.test, p.name, v.version, v.id, m.measured_at_ms, "
    "r.verdict";

// Reads on from `r` (the units search reads its own columns after these).
MeasurementRow ReadMeasurementRow(Row& r) {
  MeasurementRow row;
  row.id = r.Int();
  row.serial = r.Text();
  row.station = r.Text();
  row.line = r.Text();
  row.test = r.Text();
  row.profile = r.Text();
  row.profile_version = static_cast<int>(r.Int());
  row.profile_version_id = r.Int();
  row.measured_at = r.Ms();
  row.verdict = r.AsVerdict();
  return row;
}

MeasurementRow ReadMeasurementRow(const Statement& s) {
  Row r(s);
  return ReadMeasurementRow(r);
}

// After kMeasurementRowColumns, for a UnitRow: the attempt (the measurement's rank among its
// serial's measurements of that test by id, counted on measurements_by_serial_test), the
// answer's message, the first violation's message and the first probable cause's description.
// `->` gives a value's JSON text on both engines (SQLite 3.38+, PostgreSQL), so a string is
// told from an object here, not in SQL.
constexpr std::string_view kUnitRowExtraColumns =
    "(SELECT count(*) FROM measurements a WHERE a.serial = m.serial AND a.test = m.test "
    "AND a.id <= m.id), "
    "r.response -> 'message', r.violations -> 0 -> 'message', "
    "r.response -> 'probable_causes' -> 0 -> 'description', u.verdict";

std::optional<std::string> UnitRowText(const json& j) {
  return j.is_string() ? std::optional(j.get<std::string>()) : std::nullopt;
}

UnitRow ReadUnitRow(const Statement& s) {
  Row r(s);
  UnitRow row;
  row.measurement = ReadMeasurementRow(r);
  row.attempt = static_cast<int>(r.Int());
  row.message = UnitRowText(r.Picked());
  row.top_violation = UnitRowText(r.Picked());
  row.probable_cause = UnitRowText(r.Picked());
  if (const auto unit = r.OptionalText()) row.unit_verdict = ParseUnitVerdict(*unit);
  return row;
}

// measurements m JOIN results r. The answer's message, probable causes and attempt as JSON
// text (`->`), used only if they have the documented type.
constexpr std::string_view kResultRowColumns =
    "m.id, m.serial, m.station, m.line, m.test, r.verdict, m.measured_at_ms, r.violations, "
    "r.response -> 'message', r.response -> 'probable_causes', r.metrics, "
    "m.profile_version_id, r.response -> 'attempt'";

ResultRow ReadResultRow(const Statement& s) {
  Row r(s);
  ResultRow row;
  row.measurement_id = r.Int();
  row.serial = r.Text();
  row.station = r.Text();
  row.line = r.Text();
  row.test = r.Text();
  row.verdict = r.AsVerdict();
  row.measured_at = r.Ms();
  row.violations = r.Json();
  if (const json message = r.Picked(); message.is_string()) row.message = message;
  if (json causes = r.Picked(); causes.is_array()) row.probable_causes = std::move(causes);
  row.metrics = r.Json();
  row.profile_version_id = r.Int();
  const json attempt = r.Picked();
  if (attempt.is_number_integer() && attempt >= 1 && attempt <= 1'000'000'000) {
    row.attempt = attempt.get<int>();
  }
  return row;
}

// tokens
constexpr std::string_view kPrincipalColumns = "id, name, role, station";

Principal ReadPrincipal(const Statement& s) {
  Row r(s);
  Principal p;
  p.token_id = r.Int();
  p.name = r.Text();
  p.role = r.AsRole();
  p.station = r.OptionalText();
  return p;
}

// tokens
constexpr std::string_view kTokenColumns = "id, name, role, station, created_at_ms, revoked_at_ms";

TokenInfo ReadToken(const Statement& s) {
  Row r(s);
  TokenInfo t;
  t.id = r.Int();
  t.name = r.Text();
  t.role = r.AsRole();
  t.station = r.OptionalText();
  t.created_at = r.Ms();
  t.revoked_at = r.OptionalMs();
  return t;
}

// The profile's id. `lock`: also lock its row for the transaction (PostgreSQL FOR UPDATE), so
// concurrent changes of one profile on several daemons take turns; SQLite's BEGIN IMMEDIATE
// already serialises every writer.
std::optional<std::int64_t> ProfileId(Database& db, const std::string& name, bool lock = false) {
  Statement s(db, lock && db.is_postgres() ? "SELECT id FROM profiles WHERE name = ?1 FOR UPDATE"
                                           : "SELECT id FROM profiles WHERE name = ?1");
  s.BindText(1, name);
  if (!s.Step()) return std::nullopt;
  return s.ColumnInt(0);
}

// ---------------------------------------------------------------------------------------------
// The units search

// What a cursor's check covers besides its position: the query's filters, each as a tag and
// either '-' (not set) or its length and bytes, so no two filter sets read alike.
std::string UnitFilterKey(const UnitQuery& q) {
  std::string key = "epsqc.units.v1";
  const auto text = [&key](char tag, const std::optional<std::string>& value) {
    key += tag;
    if (value) {
      key += std::to_string(value->size()) + ":" + *value;
    } else {
      key += '-';
    }
  };
  const auto number = [&](char tag, const std::optional<std::int64_t>& value) {
    text(tag, value ? std::optional(std::to_string(*value)) : std::nullopt);
  };
  text('s', q.serial_prefix);
  text('l', q.line);
  text('t', q.station);
  text('e', q.test);
  text('v', q.verdict ? std::optional(std::string(VerdictName(*q.verdict))) : std::nullopt);
  if (q.unit_verdict) text('w', std::string(UnitVerdictName(*q.unit_verdict)));
  number('f', q.from ? std::optional(ToMs(*q.from)) : std::nullopt);
  number('u', q.to ? std::optional(ToMs(*q.to)) : std::nullopt);
  text('p', q.profile);
  number('n', q.profile_version ? std::optional<std::int64_t>(*q.profile_version) : std::nullopt);
  return key;
}

// FNV-1a, 64 bit: a check against garbled and edited cursors, not a secret (a forged cursor
// only moves where a page starts).
std::uint64_t CursorCheck(std::string_view key, std::int64_t ms, std::int64_t id) {
  std::uint64_t h = 14695981039346656037ull;
  const auto mix = [&h](unsigned char byte) {
    h ^= byte;
    h *= 1099511628211ull;
  };
  for (char c : key) mix(static_cast<unsigned char>(c));
  for (std::int64_t v : {ms, id}) {
    for (int b = 0; b < 8; ++b)
      mix(static_cast<unsigned char>(static_cast<std::uint64_t>(v) >> (8 * b)));
  }
  return h;
}

constexpr std::string_view kCursorAlphabet =
    "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789-_";  // base64url
constexpr std::size_t kCursorBytes = 24;  // measured_at ms, id, check: 8 bytes each
constexpr std::size_t kCursorChars = kCursorBytes / 3 * 4;

// The least byte string above every string that begins with `prefix` (BINARY collation is
// memcmp): the prefix with its last byte below 0xFF raised by one and what follows dropped.
// Nothing if there is none (only 0xFF bytes): then the range has no upper end.
std::optional<std::string> SerialPrefixEnd(std::string prefix) {
  while (!prefix.empty() && static_cast<unsigned char>(prefix.back()) == 0xFF) prefix.pop_back();
  if (prefix.empty()) return std::nullopt;
  prefix.back() = static_cast<char>(static_cast<unsigned char>(prefix.back()) + 1);
  return prefix;
}

// The same end for PostgreSQL, which keeps only valid UTF-8 (and is handed only that as a
// parameter): the prefix with its last code point below U+10FFFF raised by one (over the
// surrogates) and what follows dropped. In UTF-8, byte order is code point order, so under
// COLLATE "C" this is the least valid text above every text that begins with the prefix.
std::optional<std::string> Utf8PrefixEnd(std::vector<char32_t> cps) {
  while (!cps.empty() && cps.back() == 0x10FFFF) cps.pop_back();
  if (cps.empty()) return std::nullopt;
  cps.back() = cps.back() == 0xD7FF ? 0xE000 : cps.back() + 1;
  return EncodeUtf8(cps);
}

// The index that leads the search: the first set filter of serial prefix, station, profile
// version, line, test, else time. Each is (filter, measured_at_ms, id), so an equality on the
// filter reads the rows newest first and the scan stops at the page's end; the serial prefix
// is a range, whose rows are sorted (read from the index alone). The order is by what usually
// narrows most: a serial prefix names a few units, a station is one of a line's few.
std::string_view UnitSearchIndex(const UnitQuery& q) {
  if (!q.serial_prefix.empty()) return "measurements_by_serial_time";
  if (q.station) return "measurements_by_station_time";
  if (q.profile_version) return "measurements_by_version_time";
  if (q.line) return "measurements_by_line_time";
  if (q.test) return "measurements_by_test_time";
  return "measurements_by_time";
}

// Thrown by UnitSearchStatement when the search cannot find anything (a serial prefix that is
// not UTF-8, on PostgreSQL): the page is empty, and no statement is made.
struct NoSuchText {};

// The search as one statement, `lead` ("" or "EXPLAIN QUERY PLAN ") before it, every value
// bound. The text is made of the constant fragments below, one per set filter; INDEXED BY
// pins the leading index, since SQLite without statistics cannot tell which filter narrows
// most. The inner query picks the page's ids (limit + 1, to know whether there is a next
// page); only those rows are joined with their result, version and attempt count.
std::unique_ptr<Statement> UnitSearchStatement(Database& db, const UnitQuery& q,
                                               std::string_view lead) {
  if (q.limit < 1 || q.limit > kMaxUnitPageRows) {
    throw Error("a units page has 1 to " + std::to_string(kMaxUnitPageRows) + " rows, not " +
                std::to_string(q.limit));
  }
  if (q.profile_version && !q.profile) throw Error("a profile version needs its profile");
  const bool pg = db.is_postgres();
  std::optional<std::string> serial_end;
  if (!q.serial_prefix.empty()) {
    if (!pg) {
      serial_end = SerialPrefixEnd(q.serial_prefix);
    } else {
      bool valid = false;
      const std::vector<char32_t> cps = DecodeUtf8(q.serial_prefix, &valid);
      // Not UTF-8: no stored serial begins with it. The same search with nothing to find.
      if (!valid) throw NoSuchText{};
      serial_end = Utf8PrefixEnd(cps);
    }
  }
  // PostgreSQL plans from its statistics and takes no index hints.
  std::string inner = "SELECT m.id FROM measurements m";
  if (!pg) inner.append(" INDEXED BY ").append(UnitSearchIndex(q));
  inner += " WHERE 1 = 1";
  if (!q.serial_prefix.empty()) inner += " AND m.serial >= :serial_from";
  if (serial_end) inner += " AND m.serial < :serial_to";
  if (q.station) inner += " AND m.station = :station";
  if (q.line) inner += " AND m.line = :line";
  if (q.test) inner += " AND m.test = :test";
  if (q.profile && q.profile_version) {
    inner +=
        " AND m.profile_version_id = (SELECT pv.id FROM profile_versions pv JOIN profiles pp "
        "ON pp.id = pv.profile_id WHERE pp.name = :profile AND pv.version = :version)";
  } else if (q.profile) {
    inner +=
        " AND m.profile_version_id IN (SELECT pv.id FROM profile_versions pv JOIN profiles pp "
        "ON pp.id = pv.profile_id WHERE pp.name = :profile)";
  }
  if (q.verdict) {
    inner += std::string(" AND EXISTS (SELECT 1 FROM results rv") +
             (pg ? "" : " INDEXED BY results_by_measurement_verdict") +
             " WHERE rv.measurement_id = m.id AND rv.verdict = :verdict)";
  }
  if (q.unit_verdict) {
    inner += " AND EXISTS (SELECT 1 FROM units uv WHERE uv.serial = m.serial AND "
             "uv.verdict = :unit_verdict)";
  }
  if (q.from) inner += " AND m.measured_at_ms >= :from";
  if (q.to) inner += " AND m.measured_at_ms < :to";
  if (q.after) inner += " AND (m.measured_at_ms, m.id) < (:after_ms, :after_id)";
  inner += " ORDER BY m.measured_at_ms DESC, m.id DESC LIMIT :limit";

  // CROSS JOIN keeps SQLite's join order: the page first, then one lookup per row (PostgreSQL
  // has no CROSS JOIN ... ON, and finds that order itself).
  const std::string join = pg ? " JOIN " : " CROSS JOIN ";
  std::string sql(lead);
  sql += Select(std::string(kMeasurementRowColumns) + ", " + std::string(kUnitRowExtraColumns),
                "FROM (" + inner + ") page" + join + "measurements m ON m.id = page.id" + join +
                    "results r ON r.measurement_id = m.id" + join +
                    "profile_versions v ON v.id = m.profile_version_id" + join +
                    "profiles p ON p.id = v.profile_id "
                    "LEFT JOIN units u ON u.serial = m.serial "
                    "ORDER BY m.measured_at_ms DESC, m.id DESC");
  auto s = std::make_unique<Statement>(db, sql);
  if (!q.serial_prefix.empty()) s->BindText(":serial_from", q.serial_prefix);
  if (serial_end) s->BindText(":serial_to", *serial_end);
  if (q.station) s->BindText(":station", *q.station);
  if (q.line) s->BindText(":line", *q.line);
  if (q.test) s->BindText(":test", *q.test);
  if (q.profile) s->BindText(":profile", *q.profile);
  if (q.profile && q.profile_version) s->BindInt(":version", *q.profile_version);
  if (q.verdict) s->BindText(":verdict", VerdictName(*q.verdict));
  if (q.unit_verdict) s->BindText(":unit_verdict", UnitVerdictName(*q.unit_verdict));
  if (q.from) s->BindInt(":from", ToMs(*q.from));
  if (q.to) s->BindInt(":to", ToMs(*q.to));
  if (q.after)
    s->BindInt(":after_ms", ToMs(q.after->measured_at)).BindInt(":after_id", q.after->id);
  s->BindInt(":limit", static_cast<std::int64_t>(q.limit) + 1);
  return s;
}

}  // namespace

std::string EncodeUnitCursor(const UnitCursor& cursor, const UnitQuery& query) {
  const std::int64_t ms = ToMs(cursor.measured_at);
  const std::array<std::uint64_t, 3> words = {static_cast<std::uint64_t>(ms),
                                              static_cast<std::uint64_t>(cursor.id),
                                              CursorCheck(UnitFilterKey(query), ms, cursor.id)};
  std::array<unsigned char, kCursorBytes> bytes{};
  for (std::size_t w = 0; w < words.size(); ++w) {
    for (int b = 0; b < 8; ++b)
      bytes[8 * w + b] = static_cast<unsigned char>(words[w] >> (56 - 8 * b));
  }
  std::string text;
  for (std::size_t i = 0; i < bytes.size(); i += 3) {
    const std::uint32_t group = (std::uint32_t{bytes[i]} << 16) |
                                (std::uint32_t{bytes[i + 1]} << 8) | std::uint32_t{bytes[i + 2]};
    for (int k = 3; k >= 0; --k) text += kCursorAlphabet[(group >> (6 * k)) & 63];
  }
  return text;
}

std::optional<UnitCursor> DecodeUnitCursor(std::string_view text, const UnitQuery& query) {
  if (text.size() != kCursorChars) return std::nullopt;
  std::array<unsigned char, kCursorBytes> bytes{};
  for (std::size_t i = 0; i < text.size(); i += 4) {
    std::uint32_t group = 0;
    for (std::size_t k = 0; k < 4; ++k) {
      const auto digit = kCursorAlphabet.find(text[i + k]);
      if (digit == std::string_view::npos) return std::nullopt;
      group = (group << 6) | static_cast<std::uint32_t>(digit);
    }
    for (std::size_t k = 0; k < 3; ++k)
      bytes[i / 4 * 3 + k] = static_cast<unsigned char>(group >> (16 - 8 * k));
  }
  std::array<std::uint64_t, 3> words{};
  for (std::size_t w = 0; w < words.size(); ++w) {
    for (int b = 0; b < 8; ++b) words[w] = (words[w] << 8) | bytes[8 * w + b];
  }
  const auto ms = static_cast<std::int64_t>(words[0]);
  const auto id = static_cast<std::int64_t>(words[1]);
  if (id < 1 || words[2] != CursorCheck(UnitFilterKey(query), ms, id)) return std::nullopt;
  return UnitCursor{FromMs(ms), id};
}

std::string_view RoleName(Role role) { return kRoleNames.at(static_cast<std::size_t>(role)); }

std::optional<Role> ParseRole(std::string_view name) {
  for (std::size_t i = 0; i < kRoleNames.size(); ++i) {
    if (kRoleNames[i] == name) return static_cast<Role>(i);
  }
  return std::nullopt;
}

json ProfileVersion::Document() const {
  json doc = extra.is_object() ? extra : json::object();
  doc["name"] = profile_name;
  doc["model"] = model;
  doc["tests"] = tests;
  for (const auto& [test, test_bands] : bands.items()) {
    if (doc["tests"].contains(test)) doc["tests"][test]["bands"] = test_bands;
  }
  return doc;
}

NewProfileVersion NewProfileVersion::FromDocument(const json& document) {
  NewProfileVersion v;
  if (!document.is_object()) return v;
  for (const auto& [key, value] : document.items()) {
    if (key == "name") continue;
    if (key == "model") {
      v.model = value;
    } else if (key == "tests") {
      v.tests = value;
    } else {
      v.extra[key] = value;
    }
  }
  if (v.tests.is_object()) {
    for (auto& [test, spec] : v.tests.items()) {
      if (spec.is_object() && spec.contains("bands")) {
        v.bands[test] = spec["bands"];
        spec.erase("bands");
      }
    }
  }
  return v;
}

Store::Store(const std::string& locator) : db_(locator) { Migrate(db_); }

void Store::Audit(Time at, const std::string& actor, const std::string& action,
                  std::optional<std::int64_t> profile_id, const json& details) {
  Statement s(db_,
              "INSERT INTO audit_log (at_ms, actor, action, profile_id, details) "
              "VALUES (?1, ?2, ?3, ?4, ?5)");
  s.BindInt(1, ToMs(at)).BindText(2, actor).BindText(3, action).BindText(5, details.dump());
  if (profile_id) {
    s.BindInt(4, *profile_id);
  } else {
    s.BindNull(4);
  }
  s.Run();
}

// ---------------------------------------------------------------------------------------------
// Profiles

std::int64_t Store::CreateProfile(const std::string& name, const std::string& actor, Time at) {
  if (name.empty()) throw Error("a profile needs a name");
  Transaction tx(db_);
  // Checked first rather than caught from the UNIQUE constraint, for a message that names it.
  if (ProfileId(db_, name)) throw ConflictError("profile '" + name + "' already exists");
  Statement insert(db_, "INSERT INTO profiles (name, created_at_ms) VALUES (?1, ?2) RETURNING id");
  insert.BindText(1, name).BindInt(2, ToMs(at));
  const std::int64_t id = InsertedId(insert, [&] {
    return ConflictError("profile '" + name + "' already exists");  // made meanwhile elsewhere
  });
  Audit(at, actor, "profile.create", id, json{{"name", name}});
  tx.Commit();
  return id;
}

ProfileVersion Store::AddProfileVersion(const std::string& profile, const NewProfileVersion& v) {
  Transaction tx(db_);
  const auto profile_id = ProfileId(db_, profile, /*lock=*/true);
  if (!profile_id) throw NotFoundError("no profile '" + profile + "'");
  // The write lock of the transaction (SQLite) or of the profile's row (PostgreSQL) makes
  // max + 1 safe against a concurrent writer.
  Statement next(
      db_, "SELECT coalesce(max(version), 0) + 1 FROM profile_versions WHERE profile_id = ?1");
  next.BindInt(1, *profile_id).Step();
  const int number = static_cast<int>(next.ColumnInt(0));
  Statement insert(
      db_,
      "INSERT INTO profile_versions (profile_id, version, model, tests, bands, author, "
      "comment, created_at_ms, extra) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9) RETURNING id");
  insert.BindInt(1, *profile_id)
      .BindInt(2, number)
      .BindText(3, v.model.dump())
      .BindText(4, v.tests.dump())
      .BindText(5, v.bands.dump())
      .BindText(6, v.author)
      .BindText(7, v.comment)
      .BindInt(8, ToMs(v.created_at))
      .BindText(9, v.extra.dump());
  const std::int64_t id = InsertedId(insert, [&] {
    return ConflictError("profile '" + profile + "' got version " + std::to_string(number) +
                         " meanwhile");
  });
  Audit(v.created_at, v.author, "profile.version.add", profile_id,
        json{{"version", number}, {"version_id", id}, {"comment", v.comment}});
  tx.Commit();
  ProfileVersion stored;
  stored.id = id;
  stored.profile_id = *profile_id;
  stored.profile_name = profile;
  stored.version = number;
  stored.model = v.model;
  stored.tests = v.tests;
  stored.bands = v.bands;
  stored.extra = v.extra;
  stored.author = v.author;
  stored.comment = v.comment;
  stored.created_at = v.created_at;
  return stored;
}

std::vector<ProfileSummary> Store::ListProfiles() {
  Statement s(db_, Select(kSummaryColumns, "FROM profiles p ORDER BY p.name"));
  std::vector<ProfileSummary> out;
  while (s.Step()) out.push_back(ReadSummary(s));
  return out;
}

std::optional<ProfileSummary> Store::GetProfile(const std::string& name) {
  Statement s(db_, Select(kSummaryColumns, "FROM profiles p WHERE p.name = ?1"));
  s.BindText(1, name);
  if (!s.Step()) return std::nullopt;
  return ReadSummary(s);
}

std::vector<ProfileVersion> Store::ListVersions(const std::string& profile) {
  Statement s(db_, Select(kVersionColumns,
                          "FROM profile_versions v JOIN profiles p ON p.id = v.profile_id "
                          "WHERE p.name = ?1 ORDER BY v.version"));
  s.BindText(1, profile);
  std::vector<ProfileVersion> out;
  while (s.Step()) out.push_back(ReadVersion(s));
  return out;
}

std::optional<ProfileVersion> Store::GetVersion(std::int64_t version_id) {
  Statement s(db_, Select(kVersionColumns,
                          "FROM profile_versions v JOIN profiles p ON p.id = v.profile_id "
                          "WHERE v.id = ?1"));
  s.BindInt(1, version_id);
  if (!s.Step()) return std::nullopt;
  return ReadVersion(s);
}

std::optional<ProfileVersion> Store::GetVersion(const std::string& profile, int version) {
  Statement s(db_, Select(kVersionColumns,
                          "FROM profile_versions v JOIN profiles p ON p.id = v.profile_id "
                          "WHERE p.name = ?1 AND v.version = ?2"));
  s.BindText(1, profile).BindInt(2, version);
  if (!s.Step()) return std::nullopt;
  return ReadVersion(s);
}

void Store::ActivateVersion(const std::string& profile, int version, const std::string& actor,
                            Time at, const std::string& reason) {
  Transaction tx(db_);
  const auto profile_id = ProfileId(db_, profile, /*lock=*/true);
  if (!profile_id) throw NotFoundError("no profile '" + profile + "'");
  Statement find(db_, "SELECT id FROM profile_versions WHERE profile_id = ?1 AND version = ?2");
  find.BindInt(1, *profile_id).BindInt(2, version);
  if (!find.Step()) {
    throw NotFoundError("profile '" + profile + "' has no version " + std::to_string(version));
  }
  const std::int64_t version_id = find.ColumnInt(0);
  Statement previous(db_,
                     "SELECT v.version FROM profiles p JOIN profile_versions v "
                     "ON v.id = p.active_version_id WHERE p.id = ?1");
  previous.BindInt(1, *profile_id);
  const json previous_version = previous.Step() ? json(previous.ColumnInt(0)) : json(nullptr);
  Statement update(db_, "UPDATE profiles SET active_version_id = ?1 WHERE id = ?2");
  update.BindInt(1, version_id).BindInt(2, *profile_id).Run();
  json details = {{"version", version}, {"version_id", version_id}, {"previous", previous_version}};
  if (!reason.empty()) details["reason"] = reason;
  Audit(at, actor, "profile.activate", profile_id, details);
  tx.Commit();
}

std::optional<ProfileVersion> Store::ActiveVersion(const std::string& profile) {
  Statement s(db_, Select(kVersionColumns,
                          "FROM profiles p JOIN profile_versions v ON v.id = p.active_version_id "
                          "WHERE p.name = ?1"));
  s.BindText(1, profile);
  if (!s.Step()) return std::nullopt;
  return ReadVersion(s);
}

std::vector<AuditEntry> Store::AuditLog(const std::optional<std::string>& profile) {
  Statement s(db_, Select(kAuditColumns,
                          "FROM audit_log a LEFT JOIN profiles p ON p.id = a.profile_id "
                          "WHERE CAST(?1 AS TEXT) IS NULL OR p.name = ?1 ORDER BY a.id"));
  BindOptionalText(s, 1, profile);
  std::vector<AuditEntry> out;
  while (s.Step()) out.push_back(ReadAudit(s));
  return out;
}

// ---------------------------------------------------------------------------------------------
// Measurements and results

Recorded Store::RecordMeasurement(const Measurement& m, const Result& r,
                                  const ResponseBuilder& make_response) {
  Transaction tx(db_);
  // Inside the write transaction: on SQLite a concurrent retry with the same key waits for the
  // first to commit and then finds it here. On PostgreSQL two daemons can both get past this
  // look-up; the insert below settles it (ON CONFLICT DO NOTHING waits for the other
  // transaction, and inserts nothing if it committed).
  if (m.idempotency_key) {
    if (auto first = FindByIdempotencyKey(m.station, *m.idempotency_key)) return *first;
  }
  {
    Statement version(db_, "SELECT 1 FROM profile_versions WHERE id = ?1");
    version.BindInt(1, m.profile_version_id);
    if (!version.Step()) {
      throw NotFoundError("no profile version " + std::to_string(m.profile_version_id));
    }
  }
  json metadata = json::array();
  for (const auto& [key, value] : m.trace.metadata) metadata.push_back(json::array({key, value}));
  Statement insert(db_,
                   "INSERT INTO measurements (serial, station, line, test, profile_version_id, "
                   "measured_at_ms, received_at_ms, idempotency_key, metadata, num_samples) "
                   "VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10) "
                   "ON CONFLICT (station, idempotency_key) DO NOTHING RETURNING id");
  insert.BindText(1, m.serial)
      .BindText(2, m.station)
      .BindText(3, m.line)
      .BindText(4, m.test)
      .BindInt(5, m.profile_version_id)
      .BindInt(6, ToMs(m.measured_at))
      .BindInt(7, ToMs(m.received_at))
      .BindText(9, metadata.dump())
      .BindInt(10, static_cast<std::int64_t>(m.trace.num_samples()));
  BindOptionalText(insert, 8, m.idempotency_key);
  if (!insert.Step()) {
    // Nothing inserted: another daemon stored this key between the look-up and the insert,
    // and has committed (READ COMMITTED: this statement sees it). Its answer is the answer.
    if (m.idempotency_key) {
      if (auto first = FindByIdempotencyKey(m.station, *m.idempotency_key)) return *first;
    }
    throw Error("measurement of " + m.serial + " was neither stored nor found");
  }
  const std::int64_t measurement_id = insert.ColumnInt(0);
  insert.Step();  // finish the statement

  Statement channel(db_,
                    "INSERT INTO measurement_channels (measurement_id, position, name, encoding, "
                    "samples) VALUES (?1, ?2, ?3, ?4, ?5)");
  for (std::size_t c = 0; c < m.trace.channel_names.size(); ++c) {
    const std::vector<unsigned char> bytes = EncodeSamples(m.trace.columns.at(c), kStoredEncoding);
    channel.BindInt(1, measurement_id)
        .BindInt(2, static_cast<std::int64_t>(c))
        .BindText(3, m.trace.channel_names[c])
        .BindText(4, SampleEncodingName(kStoredEncoding))
        .BindBlob(5, bytes.data(), bytes.size())
        .Run();
    channel.Reset();
  }

  Recorded out;
  out.measurement_id = measurement_id;
  out.response = make_response ? make_response(measurement_id) : json::object();
  Statement result(db_,
                   "INSERT INTO results (measurement_id, verdict, metrics, violations, response, "
                   "decided_at_ms) VALUES (?1, ?2, ?3, ?4, ?5, ?6) RETURNING id");
  result.BindInt(1, measurement_id)
      .BindText(2, VerdictName(r.verdict))
      .BindText(3, r.metrics.dump())
      .BindText(4, r.violations.dump())
      .BindText(5, out.response.dump())
      .BindInt(6, ToMs(r.decided_at));
  out.result_id = InsertedId(result, [&] {
    return ConflictError("measurement " + std::to_string(measurement_id) + " has a result");
  });
  // The unit's row, in the same transaction: its verdict over the plan with this result, and
  // the causes searched with it.
  out.unit = units::Judge(db_, m.serial);
  if (out.unit) {
    // The causes' search lists the measurements it read; this one's id is known only now.
    json search = r.unit_cause_search;
    if (search.is_object()) {
      if (!search["measurements"].is_array()) search["measurements"] = json::array();
      search["measurements"].push_back(measurement_id);
    }
    units::Write(db_, *out.unit, r.decided_at, r.unit_probable_causes, search);
  }
  // With synchronous=FULL (SQLite) or synchronous_commit=on (PostgreSQL) the commit is on disk
  // when it returns: only then may the station be told its result.
  tx.Commit();
  return out;
}

std::optional<Recorded> Store::FindByIdempotencyKey(const std::string& station,
                                                    const std::string& key) {
  Statement s(db_, Select(kRecordedColumns,
                          "FROM measurements m JOIN results r ON r.measurement_id = m.id "
                          "WHERE m.station = ?1 AND m.idempotency_key = ?2"));
  s.BindText(1, station).BindText(2, key);
  if (!s.Step()) return std::nullopt;
  return ReadRecorded(s);
}

std::optional<Measurement> Store::GetMeasurement(std::int64_t id) {
  Statement s(db_, Select(kMeasurementColumns, "FROM measurements WHERE id = ?1"));
  s.BindInt(1, id);
  if (!s.Step()) return std::nullopt;
  std::size_t num_samples = 0;
  Measurement m = ReadMeasurement(s, num_samples);
  Statement channels(db_,
                     "SELECT name, encoding, samples FROM measurement_channels "
                     "WHERE measurement_id = ?1 ORDER BY position");
  channels.BindInt(1, id);
  while (channels.Step()) {
    m.trace.channel_names.push_back(channels.ColumnText(0));
    const std::vector<unsigned char> bytes = channels.ColumnBlob(2);
    try {
      m.trace.columns.push_back(
          DecodeSamples(bytes, ParseSampleEncoding(channels.ColumnText(1)), num_samples));
    } catch (const Error& e) {
      throw Error("measurement " + std::to_string(id) + ": channel " +
                  m.trace.channel_names.back() + ": " + e.what());
    }
    if (m.trace.columns.back().size() != num_samples) {
      throw Error("measurement " + std::to_string(id) + ": channel " +
                  m.trace.channel_names.back() + " has " +
                  std::to_string(m.trace.columns.back().size()) + " samples, expected " +
                  std::to_string(num_samples));
    }
  }
  return m;
}

std::optional<Result> Store::GetResult(std::int64_t measurement_id) {
  Statement s(db_, Select(kResultColumns, "FROM results WHERE measurement_id = ?1"));
  s.BindInt(1, measurement_id);
  if (!s.Step()) return std::nullopt;
  return ReadResult(s);
}

int Store::CountAttempts(const std::string& serial, const std::string& test) {
  Statement s(db_, "SELECT count(*) FROM measurements WHERE serial = ?1 AND test = ?2");
  s.BindText(1, serial).BindText(2, test).Step();
  return static_cast<int>(s.ColumnInt(0));
}

std::vector<MeasurementRow> Store::ListMeasurements(const MeasurementQuery& q) {
  // Lists of ids and serials are bound as one JSON array each and expanded by json_each
  // (SQLite) or json_array_elements_text (PostgreSQL), so the SQL text never depends on the
  // input.
  json ids = json::array(), serials = json::array();
  for (std::int64_t id : q.ids) ids.push_back(id);
  for (const std::string& serial : q.serials) serials.push_back(serial);
  // Two constant SQL texts, not one built from input: the order is a flag.
  const std::string order = q.newest_first ? "ORDER BY m.measured_at_ms DESC, m.id DESC "
                                           : "ORDER BY m.measured_at_ms, m.id ";
  Statement s(db_, Select(kMeasurementRowColumns,
                          "FROM measurements m JOIN results r ON r.measurement_id = m.id "
                          "JOIN profile_versions v ON v.id = m.profile_version_id "
                          "JOIN profiles p ON p.id = v.profile_id "
                          "WHERE " +
                              std::string(IdsAndSerials(db_)) +
                              "AND (CAST(?3 AS TEXT) IS NULL OR p.name = ?3) AND (CAST(?4 AS TEXT) "
                              "IS NULL OR m.test = ?4) "
                              "AND (CAST(?5 AS TEXT) IS NULL OR m.line = ?5) AND (CAST(?6 AS TEXT) "
                              "IS NULL OR m.station = ?6) "
                              "AND (CAST(?7 AS BIGINT) IS NULL OR m.measured_at_ms >= ?7) "
                              "AND (CAST(?8 AS BIGINT) IS NULL OR m.measured_at_ms < ?8) " +
                              order + "LIMIT ?9"));
  BindOptionalText(s, 1, q.ids.empty() ? std::nullopt : std::optional(ids.dump()));
  BindOptionalText(s, 2, q.serials.empty() ? std::nullopt : std::optional(serials.dump()));
  BindOptionalText(s, 3, q.profile);
  BindOptionalText(s, 4, q.test);
  BindOptionalText(s, 5, q.line);
  BindOptionalText(s, 6, q.station);
  if (q.from) {
    s.BindInt(7, ToMs(*q.from));
  } else {
    s.BindNull(7);
  }
  if (q.to) {
    s.BindInt(8, ToMs(*q.to));
  } else {
    s.BindNull(8);
  }
  s.BindInt(9, static_cast<std::int64_t>(q.limit));
  std::vector<MeasurementRow> out;
  while (s.Step()) out.push_back(ReadMeasurementRow(s));
  return out;
}

namespace {

// measurements m JOIN results r rows WHERE `where` (?1 from, ?2 to, ?3 the line or NULL), in
// measurement order.
std::vector<ResultRow> ResultRowsWhere(Database& db, std::string_view where, Time from, Time to,
                                       const std::optional<std::string>& line) {
  Statement s(db, Select(kResultRowColumns,
                         "FROM measurements m JOIN results r ON r.measurement_id = m.id WHERE " +
                             std::string(where) + " ORDER BY m.measured_at_ms, m.id"));
  s.BindInt(1, ToMs(from)).BindInt(2, ToMs(to));
  BindOptionalText(s, 3, line);
  std::vector<ResultRow> out;
  while (s.Step()) out.push_back(ReadResultRow(s));
  return out;
}

}  // namespace

std::vector<ResultRow> Store::ListResults(Time from, Time to,
                                          const std::optional<std::string>& line) {
  return ResultRowsWhere(db_,
                         "m.measured_at_ms >= ?1 AND m.measured_at_ms < ?2 "
                         "AND (CAST(?3 AS TEXT) IS NULL OR m.line = ?3)",
                         from, to, line);
}

std::vector<ResultRow> Store::ListUnitResults(Time from, Time to,
                                              const std::optional<std::string>& line) {
  // Every result before `to` of the serials with a result in [from, to) (of the line).
  return ResultRowsWhere(db_,
                         "m.measured_at_ms < ?2 AND m.serial IN (SELECT w.serial FROM "
                         "measurements w WHERE w.measured_at_ms >= ?1 AND w.measured_at_ms < ?2 "
                         "AND (CAST(?3 AS TEXT) IS NULL OR w.line = ?3))",
                         from, to, line);
}

std::vector<std::string> Store::TestPlanOfVersion(std::int64_t version_id) {
  return units::PlanOfVersion(db_, version_id);
}

std::optional<UnitRecord> Store::GetUnit(const std::string& serial) {
  return units::Read(db_, serial);
}

std::optional<JudgedUnit> Store::JudgePending(const std::string& serial,
                                              std::int64_t measurement_id, Verdict verdict) {
  return units::Judge(db_, serial, std::pair{measurement_id, verdict});
}

std::int64_t Store::CountResults(Time from, Time to, const std::optional<std::string>& line) {
  Statement s(db_,
              "SELECT count(*) FROM measurements m JOIN results r ON r.measurement_id = m.id "
              "WHERE m.measured_at_ms >= ?1 AND m.measured_at_ms < ?2 "
              "AND (CAST(?3 AS TEXT) IS NULL OR m.line = ?3)");
  s.BindInt(1, ToMs(from)).BindInt(2, ToMs(to));
  BindOptionalText(s, 3, line);
  s.Step();
  return s.ColumnInt(0);
}

// ---------------------------------------------------------------------------------------------
// Statistical process control

namespace {

// The SPC statements, in each engine's JSON functions: ?5 is the path to the value, ?7 the path
// whose `false` excludes it (or NULL), bound as MetricPath() makes them.
struct SpcSql {
  std::string point_columns;   ///< measurements m JOIN results r: a point and how many match
  std::string station_filter;  ///< the results of station ?6 in [?1, ?2), of test ?3, line ?4
  std::string has_value;       ///< a pass/fail result with a number at ?5
  std::string excluded;        ///< ?7 given and `false` there
};

SpcSql MakeSpcSql(const Database& db) {
  SpcSql q;
  const bool pg = db.is_postgres();
  // PostgreSQL: the path is a text[] ('{"rms","T_tb"}'), `#>` picks the value as JSON, whose
  // text a double is read from; SQLite: a JSON path ('$."rms"."T_tb"') for json_extract.
  const std::string value = pg ? "r.metrics #> CAST(?5 AS TEXT[])" : "json_extract(r.metrics, ?5)";
  q.point_columns = "m.id, m.serial, m.line, m.test, m.measured_at_ms, r.verdict, " + value +
                    ", m.profile_version_id, COUNT(*) OVER ()";
  q.station_filter =
      "FROM measurements m JOIN results r ON r.measurement_id = m.id "
      "WHERE m.measured_at_ms >= ?1 AND m.measured_at_ms < ?2 AND m.station = ?6 "
      "AND (CAST(?3 AS TEXT) IS NULL OR m.test = ?3) AND (CAST(?4 AS TEXT) IS NULL OR m.line = "
      "?4) ";
  q.has_value = pg ? "r.verdict <> 'invalid' AND "
                     "COALESCE(json_typeof(r.metrics #> CAST(?5 AS TEXT[])), '') = 'number'"
                   : "r.verdict <> 'invalid' AND "
                     "COALESCE(json_type(r.metrics, ?5), '') IN ('integer', 'real')";
  q.excluded = pg ? "CAST(?7 AS TEXT) IS NOT NULL AND "
                    "COALESCE(CAST(r.metrics #> CAST(?7 AS TEXT[]) AS TEXT), '') = 'false'"
                  : "?7 IS NOT NULL AND COALESCE(json_type(r.metrics, ?7), '') = 'false'";
  return q;
}

// A path of object keys as the engine's path parameter: SQLite `$."a"."b"`, PostgreSQL the
// text[] literal `{"a","b"}`. Empty: NULL (no path).
std::optional<std::string> MetricPath(const Database& db, const std::vector<std::string>& keys) {
  if (keys.empty()) return std::nullopt;
  std::string path = db.is_postgres() ? "{" : "$";
  for (std::size_t i = 0; i < keys.size(); ++i) {
    const std::string& key = keys[i];
    if (key.empty()) throw Error("an empty key in a metric path");
    if (db.is_postgres()) {
      if (i > 0) path += ',';
      path += '"';
      for (char c : key) {
        if (c == '"' || c == '\\') path += '\\';
        path += c;
      }
      path += '"';
    } else {
      // SQLite's JSON path has no escape inside a quoted label.
      if (key.find('"') != std::string::npos) throw Error("a '\"' in a metric path key");
      path += ".\"" + key + "\"";
    }
  }
  if (db.is_postgres()) path += '}';
  return path;
}

void BindSpcQuery(Statement& s, const Database& db, const MetricPointQuery& q) {
  s.BindInt(1, ToMs(q.from)).BindInt(2, ToMs(q.to));
  BindOptionalText(s, 3, q.test);
  BindOptionalText(s, 4, q.line);
  const auto path = MetricPath(db, q.path);
  if (!path) throw Error("a metric query needs a path");
  s.BindText(5, *path).BindText(6, q.station);
  BindOptionalText(s, 7, MetricPath(db, q.exclude_if_false));
}

}  // namespace

MetricPoints Store::ListMetricPoints(const MetricPointQuery& q) {
  MetricPoints out;
  const SpcSql sql = MakeSpcSql(db_);
  Statement s(db_, Select(sql.point_columns, sql.station_filter + "AND " + sql.has_value +
                                                 " AND NOT (" + sql.excluded +
                                                 ") ORDER BY m.measured_at_ms DESC, m.id DESC "
                                                 "LIMIT ?8"));
  BindSpcQuery(s, db_, q);
  s.BindInt(8, static_cast<std::int64_t>(q.limit));
  while (s.Step()) {
    Row r(s);
    MetricPoint p;
    p.measurement_id = r.Int();
    p.serial = r.Text();
    p.line = r.Text();
    p.test = r.Text();
    p.measured_at = r.Ms();
    p.verdict = r.AsVerdict();
    p.value = r.Double();
    p.profile_version_id = r.Int();
    out.matched = static_cast<std::size_t>(r.Int());
    out.points.push_back(std::move(p));
  }
  std::reverse(out.points.begin(), out.points.end());
  // Counts as SUM(CASE ... 1 ELSE 0): PostgreSQL sums no booleans.
  Statement c(db_,
              "SELECT COALESCE(SUM(CASE WHEN r.verdict = 'invalid' THEN 1 ELSE 0 END), 0), "
              "COALESCE(SUM(CASE WHEN r.verdict <> 'invalid' AND NOT (" +
                  sql.has_value + ") THEN 1 ELSE 0 END), 0), COALESCE(SUM(CASE WHEN " +
                  sql.has_value + " AND (" + sql.excluded + ") THEN 1 ELSE 0 END), 0) " +
                  sql.station_filter);
  BindSpcQuery(c, db_, q);
  if (c.Step()) {
    out.invalid = static_cast<std::size_t>(c.ColumnInt(0));
    out.without_value = static_cast<std::size_t>(c.ColumnInt(1));
    out.excluded = static_cast<std::size_t>(c.ColumnInt(2));
  }
  return out;
}

std::vector<MetricGroup> Store::ListMetricGroups(Time from, Time to,
                                                 const std::optional<std::string>& station,
                                                 const std::optional<std::string>& line,
                                                 std::size_t limit) {
  Statement s(db_,
              "SELECT g.station, g.test, g.version_id, g.results, g.invalid, g.first_ms, "
              "g.last_ms, (SELECT metrics FROM results WHERE measurement_id = g.newest) FROM ("
              "SELECT m.station AS station, m.test AS test, m.profile_version_id AS version_id, "
              "SUM(CASE WHEN r.verdict <> 'invalid' THEN 1 ELSE 0 END) AS results, "
              "SUM(CASE WHEN r.verdict = 'invalid' THEN 1 ELSE 0 END) AS invalid, "
              "MIN(CASE WHEN r.verdict <> 'invalid' THEN m.measured_at_ms END) AS first_ms, "
              "MAX(CASE WHEN r.verdict <> 'invalid' THEN m.measured_at_ms END) AS last_ms, "
              "MAX(CASE WHEN r.verdict <> 'invalid' THEN m.id END) AS newest "
              "FROM measurements m JOIN results r ON r.measurement_id = m.id "
              "WHERE m.measured_at_ms >= ?1 AND m.measured_at_ms < ?2 "
              "AND (CAST(?3 AS TEXT) IS NULL OR m.station = ?3) AND (CAST(?4 AS TEXT) IS NULL OR "
              "m.line = ?4) "
              "GROUP BY m.station, m.test, m.profile_version_id) g "
              "ORDER BY g.station, g.test, g.version_id LIMIT ?5");
  s.BindInt(1, ToMs(from)).BindInt(2, ToMs(to));
  BindOptionalText(s, 3, station);
  BindOptionalText(s, 4, line);
  s.BindInt(5, static_cast<std::int64_t>(limit));
  std::vector<MetricGroup> out;
  while (s.Step()) {
    Row r(s);
    MetricGroup g;
    g.station = r.Text();
    g.test = r.Text();
    g.profile_version_id = r.Int();
    g.results = static_cast<std::size_t>(r.Int());
    g.invalid = static_cast<std::size_t>(r.Int());
    g.first = r.OptionalMs().value_or(Time{});
    g.last = r.OptionalMs().value_or(Time{});
    const auto metrics = r.OptionalText();
    g.newest_metrics = metrics ? json::parse(*metrics) : json(nullptr);
    out.push_back(std::move(g));
  }
  return out;
}

bool Store::HasStation(const std::string& station) {
  Statement s(db_, "SELECT 1 FROM measurements WHERE station = ?1 LIMIT 1");
  s.BindText(1, station);
  return s.Step();
}

UnitPage Store::SearchUnits(const UnitQuery& query) {
  std::unique_ptr<Statement> s;
  try {
    s = UnitSearchStatement(db_, query, "");
  } catch (const NoSuchText&) {
    return {};
  }
  UnitPage page;
  while (s->Step()) page.rows.push_back(ReadUnitRow(*s));
  if (page.rows.size() > query.limit) {
    // The extra row only says there is a next page; it starts after the last row shown.
    page.rows.resize(query.limit);
    page.next =
        UnitCursor{page.rows.back().measurement.measured_at, page.rows.back().measurement.id};
  }
  return page;
}

std::vector<std::string> Store::ExplainUnitSearch(const UnitQuery& query) {
  if (db_.is_postgres()) {
    // PostgreSQL's EXPLAIN: one text row a line, already indented.
    std::unique_ptr<Statement> s;
    try {
      s = UnitSearchStatement(db_, query, "EXPLAIN ");
    } catch (const NoSuchText&) {
      return {"no statement: the serial prefix is not UTF-8, so nothing stored begins with it"};
    }
    std::vector<std::string> lines;
    while (s->Step()) lines.push_back(s->ColumnText(0));
    return lines;
  }
  const auto s = UnitSearchStatement(db_, query, "EXPLAIN QUERY PLAN ");
  // Columns: id, parent, notused, detail; a step's parent comes before it.
  std::map<std::int64_t, std::size_t> depth = {{0, 0}};
  std::vector<std::string> lines;
  while (s->Step()) {
    const std::size_t d = depth[s->ColumnInt(1)] + 1;
    depth[s->ColumnInt(0)] = d;
    lines.push_back(std::string(2 * (d - 1), ' ') + s->ColumnText(3));
  }
  return lines;
}

// ---------------------------------------------------------------------------------------------
// Tokens

CreatedToken Store::CreateToken(const std::string& name, Role role,
                                const std::optional<std::string>& station, const std::string& actor,
                                Time at) {
  if (name.empty()) throw Error("a token needs a name");
  if (role == Role::kStation && (!station || station->empty())) {
    throw Error("a station token must be bound to a station");
  }
  Transaction tx(db_);
  Statement live(db_, "SELECT 1 FROM tokens WHERE name = ?1 AND revoked_at_ms IS NULL");
  live.BindText(1, name);
  if (live.Step()) throw ConflictError("a live token named '" + name + "' already exists");
  CreatedToken created;
  created.token = NewTokenSecret();
  Statement insert(db_,
                   "INSERT INTO tokens (name, role, station, sha256, created_at_ms) "
                   "VALUES (?1, ?2, ?3, ?4, ?5) RETURNING id");
  insert.BindText(1, name)
      .BindText(2, RoleName(role))
      .BindText(4, Sha256Hex(created.token))
      .BindInt(5, ToMs(at));
  BindOptionalText(insert, 3, station);
  created.id = InsertedId(insert, [&] {
    return ConflictError("a live token named '" + name + "' already exists");  // made meanwhile
  });
  Audit(at, actor, "token.create", std::nullopt,
        json{{"token_id", created.id},
             {"name", name},
             {"role", RoleName(role)},
             {"station", station ? json(*station) : json(nullptr)}});
  tx.Commit();
  return created;
}

std::optional<Principal> Store::Authenticate(std::string_view token) {
  // Looked up by hash: the comparison runs on the SHA-256, so its timing tells an attacker
  // nothing about the token, and a stolen database holds no usable secret.
  Statement s(db_,
              Select(kPrincipalColumns, "FROM tokens WHERE sha256 = ?1 AND revoked_at_ms IS NULL"));
  s.BindText(1, Sha256Hex(token));
  if (!s.Step()) return std::nullopt;
  return ReadPrincipal(s);
}

void Store::RevokeToken(std::int64_t id, const std::string& actor, Time at) {
  Transaction tx(db_);
  Statement revoke(db_,
                   "UPDATE tokens SET revoked_at_ms = ?1 WHERE id = ?2 AND revoked_at_ms IS NULL");
  if (revoke.BindInt(1, ToMs(at)).BindInt(2, id).Run() != 1) {
    throw NotFoundError("no live token with id " + std::to_string(id));
  }
  Audit(at, actor, "token.revoke", std::nullopt, json{{"token_id", id}});
  tx.Commit();
}

std::vector<TokenInfo> Store::ListTokens() {
  Statement s(db_, Select(kTokenColumns, "FROM tokens ORDER BY id"));
  std::vector<TokenInfo> out;
  while (s.Step()) out.push_back(ReadToken(s));
  return out;
}

}  // namespace epsqc::db
