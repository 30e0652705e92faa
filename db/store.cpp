#include "db/store.hpp"

#include <array>
#include <bit>
#include <cstring>

#include "db/crypto.hpp"
#include "db/schema.hpp"

namespace epsqc::db {
namespace {

using nlohmann::json;

std::int64_t ToMs(Time t) { return t.time_since_epoch().count(); }
Time FromMs(std::int64_t ms) { return Time(std::chrono::milliseconds(ms)); }

void BindOptionalText(Statement& s, int index, const std::optional<std::string>& value) {
  if (value) {
    s.BindText(index, *value);
  } else {
    s.BindNull(index);
  }
}

std::optional<std::string> OptionalText(const Statement& s, int column) {
  if (s.ColumnIsNull(column)) return std::nullopt;
  return s.ColumnText(column);
}

// Samples as IEEE-754 binary64 little-endian: byte-for-byte the same on every machine, and
// every bit of every double (sign of zero, NaN payloads, subnormals) survives.
std::vector<unsigned char> EncodeSamples(const std::vector<double>& samples) {
  std::vector<unsigned char> bytes(samples.size() * 8);
  for (std::size_t i = 0; i < samples.size(); ++i) {
    const auto bits = std::bit_cast<std::uint64_t>(samples[i]);
    for (int b = 0; b < 8; ++b) bytes[8 * i + b] = static_cast<unsigned char>(bits >> (8 * b));
  }
  return bytes;
}

std::vector<double> DecodeSamples(const std::vector<unsigned char>& bytes) {
  std::vector<double> samples(bytes.size() / 8);
  for (std::size_t i = 0; i < samples.size(); ++i) {
    std::uint64_t bits = 0;
    for (int b = 0; b < 8; ++b) bits |= std::uint64_t{bytes[8 * i + b]} << (8 * b);
    samples[i] = std::bit_cast<double>(bits);
  }
  return samples;
}

constexpr std::array<std::string_view, 4> kRoleNames = {"viewer", "station", "engineer", "admin"};
constexpr std::array<std::string_view, 3> kVerdictNames = {"pass", "fail", "invalid"};

// The columns ProfileVersionFrom reads, in its order. Column lists are constants of this file
// joined into SQL text; values are always bound, never joined.
constexpr std::string_view kVersionColumns =
    "v.id, v.profile_id, p.name, v.version, v.model, v.tests, v.bands, v.author, v.comment, "
    "v.created_at_ms, v.extra";

ProfileVersion ProfileVersionFrom(const Statement& s) {
  ProfileVersion v;
  v.id = s.ColumnInt(0);
  v.profile_id = s.ColumnInt(1);
  v.profile_name = s.ColumnText(2);
  v.version = static_cast<int>(s.ColumnInt(3));
  v.model = json::parse(s.ColumnText(4));
  v.tests = json::parse(s.ColumnText(5));
  v.bands = json::parse(s.ColumnText(6));
  v.author = s.ColumnText(7);
  v.comment = s.ColumnText(8);
  v.created_at = FromMs(s.ColumnInt(9));
  v.extra = json::parse(s.ColumnText(10));
  return v;
}

constexpr std::string_view kSummaryColumns =
    "p.id, p.name, p.created_at_ms, p.active_version_id, "
    "(SELECT version FROM profile_versions WHERE id = p.active_version_id), "
    "(SELECT coalesce(max(version), 0) FROM profile_versions WHERE profile_id = p.id)";

ProfileSummary ProfileSummaryFrom(const Statement& s) {
  ProfileSummary p;
  p.id = s.ColumnInt(0);
  p.name = s.ColumnText(1);
  p.created_at = FromMs(s.ColumnInt(2));
  if (!s.ColumnIsNull(3)) p.active_version_id = s.ColumnInt(3);
  if (!s.ColumnIsNull(4)) p.active_version = static_cast<int>(s.ColumnInt(4));
  p.latest_version = static_cast<int>(s.ColumnInt(5));
  return p;
}

std::optional<std::int64_t> ProfileId(Database& db, const std::string& name) {
  Statement s(db, "SELECT id FROM profiles WHERE name = ?1");
  s.BindText(1, name);
  if (!s.Step()) return std::nullopt;
  return s.ColumnInt(0);
}

}  // namespace

std::string_view RoleName(Role role) { return kRoleNames.at(static_cast<std::size_t>(role)); }

std::optional<Role> ParseRole(std::string_view name) {
  for (std::size_t i = 0; i < kRoleNames.size(); ++i) {
    if (kRoleNames[i] == name) return static_cast<Role>(i);
  }
  return std::nullopt;
}

std::string_view VerdictName(Verdict verdict) {
  return kVerdictNames.at(static_cast<std::size_t>(verdict));
}

std::optional<Verdict> ParseVerdict(std::string_view name) {
  for (std::size_t i = 0; i < kVerdictNames.size(); ++i) {
    if (kVerdictNames[i] == name) return static_cast<Verdict>(i);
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

Store::Store(const std::string& path) : db_(path) { Migrate(db_); }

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
  Statement insert(db_, "INSERT INTO profiles (name, created_at_ms) VALUES (?1, ?2)");
  insert.BindText(1, name).BindInt(2, ToMs(at)).Run();
  const std::int64_t id = db_.LastInsertRowId();
  Audit(at, actor, "profile.create", id, json{{"name", name}});
  tx.Commit();
  return id;
}

ProfileVersion Store::AddProfileVersion(const std::string& profile, const NewProfileVersion& v) {
  Transaction tx(db_);
  const auto profile_id = ProfileId(db_, profile);
  if (!profile_id) throw NotFoundError("no profile '" + profile + "'");
  // The write lock of the transaction makes max + 1 safe against a concurrent writer.
  Statement next(
      db_, "SELECT coalesce(max(version), 0) + 1 FROM profile_versions WHERE profile_id = ?1");
  next.BindInt(1, *profile_id).Step();
  const int number = static_cast<int>(next.ColumnInt(0));
  Statement insert(
      db_,
      "INSERT INTO profile_versions (profile_id, version, model, tests, bands, author, "
      "comment, created_at_ms, extra) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9)");
  insert.BindInt(1, *profile_id)
      .BindInt(2, number)
      .BindText(3, v.model.dump())
      .BindText(4, v.tests.dump())
      .BindText(5, v.bands.dump())
      .BindText(6, v.author)
      .BindText(7, v.comment)
      .BindInt(8, ToMs(v.created_at))
      .BindText(9, v.extra.dump())
      .Run();
  const std::int64_t id = db_.LastInsertRowId();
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
  Statement s(db_, "SELECT " + std::string(kSummaryColumns) + " FROM profiles p ORDER BY p.name");
  std::vector<ProfileSummary> out;
  while (s.Step()) out.push_back(ProfileSummaryFrom(s));
  return out;
}

std::optional<ProfileSummary> Store::GetProfile(const std::string& name) {
  Statement s(db_, "SELECT " + std::string(kSummaryColumns) + " FROM profiles p WHERE p.name = ?1");
  s.BindText(1, name);
  if (!s.Step()) return std::nullopt;
  return ProfileSummaryFrom(s);
}

std::vector<ProfileVersion> Store::ListVersions(const std::string& profile) {
  Statement s(db_, "SELECT " + std::string(kVersionColumns) +
                       " FROM profile_versions v JOIN profiles p ON p.id = v.profile_id "
                       "WHERE p.name = ?1 ORDER BY v.version");
  s.BindText(1, profile);
  std::vector<ProfileVersion> out;
  while (s.Step()) out.push_back(ProfileVersionFrom(s));
  return out;
}

std::optional<ProfileVersion> Store::GetVersion(std::int64_t version_id) {
  Statement s(db_, "SELECT " + std::string(kVersionColumns) +
                       " FROM profile_versions v JOIN profiles p ON p.id = v.profile_id "
                       "WHERE v.id = ?1");
  s.BindInt(1, version_id);
  if (!s.Step()) return std::nullopt;
  return ProfileVersionFrom(s);
}

std::optional<ProfileVersion> Store::GetVersion(const std::string& profile, int version) {
  Statement s(db_, "SELECT " + std::string(kVersionColumns) +
                       " FROM profile_versions v JOIN profiles p ON p.id = v.profile_id "
                       "WHERE p.name = ?1 AND v.version = ?2");
  s.BindText(1, profile).BindInt(2, version);
  if (!s.Step()) return std::nullopt;
  return ProfileVersionFrom(s);
}

void Store::ActivateVersion(const std::string& profile, int version, const std::string& actor,
                            Time at) {
  Transaction tx(db_);
  const auto profile_id = ProfileId(db_, profile);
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
  Audit(at, actor, "profile.activate", profile_id,
        json{{"version", version}, {"version_id", version_id}, {"previous", previous_version}});
  tx.Commit();
}

std::optional<ProfileVersion> Store::ActiveVersion(const std::string& profile) {
  Statement s(db_, "SELECT " + std::string(kVersionColumns) +
                       " FROM profiles p JOIN profile_versions v ON v.id = p.active_version_id "
                       "WHERE p.name = ?1");
  s.BindText(1, profile);
  if (!s.Step()) return std::nullopt;
  return ProfileVersionFrom(s);
}

std::vector<AuditEntry> Store::AuditLog(const std::optional<std::string>& profile) {
  Statement s(db_,
              "SELECT a.id, a.at_ms, a.actor, a.action, p.name, a.details FROM audit_log a "
              "LEFT JOIN profiles p ON p.id = a.profile_id "
              "WHERE ?1 IS NULL OR p.name = ?1 ORDER BY a.id");
  BindOptionalText(s, 1, profile);
  std::vector<AuditEntry> out;
  while (s.Step()) {
    AuditEntry e;
    e.id = s.ColumnInt(0);
    e.at = FromMs(s.ColumnInt(1));
    e.actor = s.ColumnText(2);
    e.action = s.ColumnText(3);
    e.profile_name = OptionalText(s, 4);
    e.details = json::parse(s.ColumnText(5));
    out.push_back(std::move(e));
  }
  return out;
}

// ---------------------------------------------------------------------------------------------
// Measurements and results

Recorded Store::RecordMeasurement(const Measurement& m, const Result& r,
                                  const ResponseBuilder& make_response) {
  Transaction tx(db_);
  // Inside the write transaction, so a concurrent retry with the same key waits for the first
  // to commit and then finds it here instead of failing on the UNIQUE constraint.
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
                   "VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10)");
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
  insert.Run();
  const std::int64_t measurement_id = db_.LastInsertRowId();

  Statement channel(db_,
                    "INSERT INTO measurement_channels (measurement_id, position, name, samples) "
                    "VALUES (?1, ?2, ?3, ?4)");
  for (std::size_t c = 0; c < m.trace.channel_names.size(); ++c) {
    const std::vector<unsigned char> bytes = EncodeSamples(m.trace.columns.at(c));
    channel.BindInt(1, measurement_id)
        .BindInt(2, static_cast<std::int64_t>(c))
        .BindText(3, m.trace.channel_names[c])
        .BindBlob(4, bytes.data(), bytes.size())
        .Run();
    channel.Reset();
  }

  Recorded out;
  out.measurement_id = measurement_id;
  out.response = make_response ? make_response(measurement_id) : json::object();
  Statement result(db_,
                   "INSERT INTO results (measurement_id, verdict, metrics, violations, response, "
                   "decided_at_ms) VALUES (?1, ?2, ?3, ?4, ?5, ?6)");
  result.BindInt(1, measurement_id)
      .BindText(2, VerdictName(r.verdict))
      .BindText(3, r.metrics.dump())
      .BindText(4, r.violations.dump())
      .BindText(5, out.response.dump())
      .BindInt(6, ToMs(r.decided_at))
      .Run();
  out.result_id = db_.LastInsertRowId();
  // With synchronous=FULL the commit is on disk when it returns: only then may the station be
  // told its result.
  tx.Commit();
  return out;
}

std::optional<Recorded> Store::FindByIdempotencyKey(const std::string& station,
                                                    const std::string& key) {
  Statement s(db_,
              "SELECT m.id, r.id, r.response FROM measurements m "
              "JOIN results r ON r.measurement_id = m.id "
              "WHERE m.station = ?1 AND m.idempotency_key = ?2");
  s.BindText(1, station).BindText(2, key);
  if (!s.Step()) return std::nullopt;
  Recorded r;
  r.measurement_id = s.ColumnInt(0);
  r.result_id = s.ColumnInt(1);
  r.response = json::parse(s.ColumnText(2));
  r.repeated = true;
  return r;
}

std::optional<Measurement> Store::GetMeasurement(std::int64_t id) {
  Statement s(db_,
              "SELECT serial, station, line, test, profile_version_id, measured_at_ms, "
              "received_at_ms, idempotency_key, metadata, num_samples FROM measurements "
              "WHERE id = ?1");
  s.BindInt(1, id);
  if (!s.Step()) return std::nullopt;
  Measurement m;
  m.id = id;
  m.serial = s.ColumnText(0);
  m.station = s.ColumnText(1);
  m.line = s.ColumnText(2);
  m.test = s.ColumnText(3);
  m.profile_version_id = s.ColumnInt(4);
  m.measured_at = FromMs(s.ColumnInt(5));
  m.received_at = FromMs(s.ColumnInt(6));
  m.idempotency_key = OptionalText(s, 7);
  for (const json& pair : json::parse(s.ColumnText(8))) {
    m.trace.metadata.emplace_back(pair.at(0).get<std::string>(), pair.at(1).get<std::string>());
  }
  const auto num_samples = static_cast<std::size_t>(s.ColumnInt(9));
  Statement channels(db_,
                     "SELECT name, samples FROM measurement_channels WHERE measurement_id = ?1 "
                     "ORDER BY position");
  channels.BindInt(1, id);
  while (channels.Step()) {
    m.trace.channel_names.push_back(channels.ColumnText(0));
    m.trace.columns.push_back(DecodeSamples(channels.ColumnBlob(1)));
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
  Statement s(db_,
              "SELECT id, verdict, metrics, violations, response, decided_at_ms FROM results "
              "WHERE measurement_id = ?1");
  s.BindInt(1, measurement_id);
  if (!s.Step()) return std::nullopt;
  Result r;
  r.id = s.ColumnInt(0);
  r.measurement_id = measurement_id;
  r.verdict = ParseVerdict(s.ColumnText(1)).value();  // the CHECK constraint admits no other
  r.metrics = json::parse(s.ColumnText(2));
  r.violations = json::parse(s.ColumnText(3));
  r.response = json::parse(s.ColumnText(4));
  r.decided_at = FromMs(s.ColumnInt(5));
  return r;
}

int Store::CountAttempts(const std::string& serial, const std::string& test) {
  Statement s(db_, "SELECT count(*) FROM measurements WHERE serial = ?1 AND test = ?2");
  s.BindText(1, serial).BindText(2, test).Step();
  return static_cast<int>(s.ColumnInt(0));
}

std::vector<MeasurementRow> Store::ListMeasurements(const MeasurementQuery& q) {
  // Lists of ids and serials are bound as one JSON array each and expanded by json_each, so
  // the SQL text never depends on the input.
  json ids = json::array(), serials = json::array();
  for (std::int64_t id : q.ids) ids.push_back(id);
  for (const std::string& serial : q.serials) serials.push_back(serial);
  // Two constant SQL texts, not one built from input: the order is a flag.
  const std::string order = q.newest_first ? "ORDER BY m.measured_at_ms DESC, m.id DESC "
                                           : "ORDER BY m.measured_at_ms, m.id ";
  Statement s(db_,
              "SELECT m.id, m.serial, m.station, m.line, m.test, p.name, v.version, v.id, "
              "m.measured_at_ms, r.verdict FROM measurements m "
              "JOIN results r ON r.measurement_id = m.id "
              "JOIN profile_versions v ON v.id = m.profile_version_id "
              "JOIN profiles p ON p.id = v.profile_id "
              "WHERE (?1 IS NULL OR m.id IN (SELECT value FROM json_each(?1))) "
              "AND (?2 IS NULL OR m.serial IN (SELECT value FROM json_each(?2))) "
              "AND (?3 IS NULL OR p.name = ?3) AND (?4 IS NULL OR m.test = ?4) "
              "AND (?5 IS NULL OR m.line = ?5) AND (?6 IS NULL OR m.station = ?6) "
              "AND (?7 IS NULL OR m.measured_at_ms >= ?7) "
              "AND (?8 IS NULL OR m.measured_at_ms < ?8) " +
                  order + "LIMIT ?9");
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
  while (s.Step()) {
    MeasurementRow row;
    row.id = s.ColumnInt(0);
    row.serial = s.ColumnText(1);
    row.station = s.ColumnText(2);
    row.line = s.ColumnText(3);
    row.test = s.ColumnText(4);
    row.profile = s.ColumnText(5);
    row.profile_version = static_cast<int>(s.ColumnInt(6));
    row.profile_version_id = s.ColumnInt(7);
    row.measured_at = FromMs(s.ColumnInt(8));
    row.verdict = ParseVerdict(s.ColumnText(9)).value();
    out.push_back(std::move(row));
  }
  return out;
}

std::vector<ResultRow> Store::ListResults(Time from, Time to,
                                          const std::optional<std::string>& line) {
  Statement s(db_,
              "SELECT m.id, m.serial, m.station, m.line, m.test, r.verdict, m.measured_at_ms, "
              "r.violations, CASE WHEN json_type(r.response, '$.message') = 'text' "
              "THEN json_extract(r.response, '$.message') END, "
              "CASE WHEN json_type(r.response, '$.probable_causes') = 'array' "
              "THEN json_extract(r.response, '$.probable_causes') END "
              "FROM measurements m JOIN results r ON r.measurement_id = m.id "
              "WHERE m.measured_at_ms >= ?1 AND m.measured_at_ms < ?2 "
              "AND (?3 IS NULL OR m.line = ?3) ORDER BY m.measured_at_ms, m.id");
  s.BindInt(1, ToMs(from)).BindInt(2, ToMs(to));
  BindOptionalText(s, 3, line);
  std::vector<ResultRow> out;
  while (s.Step()) {
    ResultRow row;
    row.measurement_id = s.ColumnInt(0);
    row.serial = s.ColumnText(1);
    row.station = s.ColumnText(2);
    row.line = s.ColumnText(3);
    row.test = s.ColumnText(4);
    row.verdict = ParseVerdict(s.ColumnText(5)).value();
    row.measured_at = FromMs(s.ColumnInt(6));
    row.violations = json::parse(s.ColumnText(7));  // json_valid by the CHECK constraint
    row.message = OptionalText(s, 8).value_or("");
    if (const auto causes = OptionalText(s, 9)) row.probable_causes = json::parse(*causes);
    out.push_back(std::move(row));
  }
  return out;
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
                   "VALUES (?1, ?2, ?3, ?4, ?5)");
  insert.BindText(1, name)
      .BindText(2, RoleName(role))
      .BindText(4, Sha256Hex(created.token))
      .BindInt(5, ToMs(at));
  BindOptionalText(insert, 3, station);
  insert.Run();
  created.id = db_.LastInsertRowId();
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
              "SELECT id, name, role, station FROM tokens "
              "WHERE sha256 = ?1 AND revoked_at_ms IS NULL");
  s.BindText(1, Sha256Hex(token));
  if (!s.Step()) return std::nullopt;
  Principal p;
  p.token_id = s.ColumnInt(0);
  p.name = s.ColumnText(1);
  p.role = ParseRole(s.ColumnText(2)).value();  // the CHECK constraint admits no other
  p.station = OptionalText(s, 3);
  return p;
}

void Store::RevokeToken(std::int64_t id, const std::string& actor, Time at) {
  Transaction tx(db_);
  Statement revoke(db_,
                   "UPDATE tokens SET revoked_at_ms = ?1 WHERE id = ?2 AND revoked_at_ms IS NULL");
  revoke.BindInt(1, ToMs(at)).BindInt(2, id).Run();
  if (db_.Changes() != 1) throw NotFoundError("no live token with id " + std::to_string(id));
  Audit(at, actor, "token.revoke", std::nullopt, json{{"token_id", id}});
  tx.Commit();
}

std::vector<TokenInfo> Store::ListTokens() {
  Statement s(db_,
              "SELECT id, name, role, station, created_at_ms, revoked_at_ms FROM tokens "
              "ORDER BY id");
  std::vector<TokenInfo> out;
  while (s.Step()) {
    TokenInfo t;
    t.id = s.ColumnInt(0);
    t.name = s.ColumnText(1);
    t.role = ParseRole(s.ColumnText(2)).value();
    t.station = OptionalText(s, 3);
    t.created_at = FromMs(s.ColumnInt(4));
    if (!s.ColumnIsNull(5)) t.revoked_at = FromMs(s.ColumnInt(5));
    out.push_back(std::move(t));
  }
  return out;
}

}  // namespace epsqc::db
