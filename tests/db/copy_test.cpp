/// Tests of copying a store between backends (db/copy.hpp, `epsqc migrate`): a store built with
/// the real Store API on a SQLite file, copied to a fresh database on the run's PostgreSQL server
/// and from there to another SQLite file, and read back through every Store function; the
/// table list against the schemas; refusals; a failure in the middle; the checksums.

#include "db/copy.hpp"

#include <gtest/gtest.h>

#include <bit>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <limits>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <random>
#include <set>
#include <string>
#include <vector>

#include "db/crypto.hpp"
#include "db/database.hpp"
#include "db/schema.hpp"
#include "db/store.hpp"
#include "tests/support/process_util.hpp"
#include "tests/support/test_postgres.hpp"

namespace epsqc::db {
namespace {

using nlohmann::json;
using TempDir = testing::TempDir;

Time At(std::int64_t ms) { return Time(std::chrono::milliseconds(ms)); }
std::int64_t Ms(Time t) { return t.time_since_epoch().count(); }

// 2026-12-14T06:00:00Z: the start of shift A on the interface's example day.
constexpr std::int64_t kStartMs = 1797228000000;

std::int64_t QueryInt(Database& db, const std::string& sql) {
  Statement s(db, sql);
  if (!s.Step()) throw std::runtime_error("no row: " + sql);
  return s.ColumnInt(0);
}

std::string QueryText(Database& db, const std::string& sql) {
  Statement s(db, sql);
  if (!s.Step()) throw std::runtime_error("no row: " + sql);
  return s.ColumnText(0);
}

json ShippedProfile() {
  std::ifstream in(std::string(EPSQC_SOURCE_DIR) + "/profiles/sp-eps-paper.json");
  return json::parse(in);
}

// Rows in every table of the store.
std::map<std::string, std::int64_t> RowCounts(Database& db) {
  std::map<std::string, std::int64_t> rows;
  for (const CopyTable& t : StoreTables())
    rows[t.name] = QueryInt(db, "SELECT count(*) FROM " + t.name);
  return rows;
}

// The samples no CSV would keep, and that a copy through text or a float conversion would lose:
// signed zeros, subnormals, NaNs with payloads (quiet and signalling, both signs), infinities,
// the extremes.
std::vector<double> AwkwardSamples() {
  return {-0.0,
          0.0,
          std::numeric_limits<double>::denorm_min(),
          -std::numeric_limits<double>::denorm_min(),
          std::bit_cast<double>(std::uint64_t{0x000fffffffffffff}),  // largest subnormal
          std::bit_cast<double>(std::uint64_t{0x7ff8000000000123}),  // quiet NaN, payload 0x123
          std::bit_cast<double>(std::uint64_t{0xfff80000deadbeef}),  // negative quiet NaN
          std::bit_cast<double>(std::uint64_t{0x7ff0000000000001}),  // signalling NaN
          std::numeric_limits<double>::infinity(),
          -std::numeric_limits<double>::infinity(),
          std::numeric_limits<double>::max(),
          std::numeric_limits<double>::lowest(),
          std::numeric_limits<double>::min(),
          0.1 + 0.2};
}

// A trace as a station sends it: t and three channels of seeded pseudo-random samples, the
// awkward values at the start of T_in.
Trace CopyTestTrace(std::uint64_t seed, std::size_t samples) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> gauss(0.0, 1.0);
  Trace trace;
  trace.metadata = {{"test", "pulse"},
                    {"serial", "EPS-2026-" + std::to_string(seed)},
                    {"station", "L1-EOL-03"},
                    {"operator", "Jürgen \"JB\" Bäcker ✓"},
                    {"empty", ""}};
  std::vector<double> t(samples), t_in(samples), t_tb(samples), theta(samples);
  for (std::size_t i = 0; i < samples; ++i) {
    t[i] = 1e-3 * static_cast<double>(i);
    t_in[i] = gauss(rng);
    t_tb[i] = 0.01 * gauss(rng);
    theta[i] = std::bit_cast<double>(rng());  // every bit pattern
  }
  const std::vector<double> awkward = AwkwardSamples();
  for (std::size_t i = 0; i < awkward.size() && i < samples; ++i) t_in[i] = awkward[i];
  trace.set_channel("t", t);
  trace.set_channel("T_in", t_in);
  trace.set_channel("T_tb", t_tb);
  trace.set_channel("theta_sw", theta);
  return trace;
}

NewProfileVersion CopyTestVersion(const std::string& author, std::int64_t at_ms,
                                  const std::string& comment, double j_sw) {
  NewProfileVersion v = NewProfileVersion::FromDocument(ShippedProfile());
  v.model["parameters"]["J_sw"] = j_sw;
  v.author = author;
  v.comment = comment;
  v.created_at = At(at_ms);
  v.extra["history"] = json::array({json{{"note", comment}, {"at", at_ms}}});
  return v;
}

// What BuildStore made, to look it up again in the copies.
struct Built {
  std::vector<std::string> token_secrets;
  std::vector<std::int64_t> measurement_ids;
  std::vector<std::pair<std::string, std::string>> idempotency_keys;  // (station, key)
  std::set<std::string> serials;
};

// A store as the daemon and the CLI leave it, through the Store API: three profiles (one with
// three versions, the second active; one with a version never activated; one without versions),
// measurements against versions 1 and 2 with traces and metadata, results of every verdict with
// JSON metrics, violations and answers, tokens (live and revoked, with and without a station),
// and the audit rows all of that writes. One transaction, so the SQLite file fsyncs once.
Built BuildStore(Store& store, int measurements = 24, std::size_t samples = 300) {
  Built built;
  Transaction tx(store.database());
  store.CreateProfile("sp-eps-paper", "alice", At(kStartMs - 9000000));
  std::vector<std::int64_t> versions;
  for (int v = 1; v <= 3; ++v) {
    versions.push_back(
        store
            .AddProfileVersion(
                "sp-eps-paper",
                CopyTestVersion(v == 2 ? "bob" : "alice", kStartMs - 8000000 + v * 1000,
                                "version " + std::to_string(v) + " – Prüfung ✓", 0.03 + 0.001 * v))
            .id);
  }
  store.ActivateVersion("sp-eps-paper", 1, "alice", At(kStartMs - 7000000), "first");
  store.ActivateVersion("sp-eps-paper", 2, "bob", At(kStartMs - 6000000), "J_sw refitted");
  store.CreateProfile("rack-b", "carol", At(kStartMs - 5000000));
  store.AddProfileVersion("rack-b", CopyTestVersion("carol", kStartMs - 4900000, "draft", 0.05));
  store.CreateProfile("empty", "carol", At(kStartMs - 4800000));

  for (const auto& [name, role, station] :
       {std::tuple{"L1-EOL-03", Role::kStation, std::optional<std::string>("L1-EOL-03")},
        std::tuple{"L2-EOL-01", Role::kStation, std::optional<std::string>("L2-EOL-01")},
        std::tuple{"lead", Role::kViewer, std::optional<std::string>()},
        std::tuple{"admin", Role::kAdmin, std::optional<std::string>()}}) {
    built.token_secrets.push_back(
        store.CreateToken(name, role, station, "cli:root", At(kStartMs - 4000000)).token);
  }
  // A revoked token, and a live one that reuses its name.
  const CreatedToken old =
      store.CreateToken("engineer", Role::kEngineer, std::nullopt, "admin", At(kStartMs - 3900000));
  store.RevokeToken(old.id, "admin", At(kStartMs - 3800000));
  built.token_secrets.push_back(
      store.CreateToken("engineer", Role::kEngineer, std::nullopt, "admin", At(kStartMs - 3700000))
          .token);

  const Verdict verdicts[] = {Verdict::kPass, Verdict::kFail, Verdict::kInvalid};
  for (int i = 0; i < measurements; ++i) {
    Measurement m;
    m.serial = "EPS-2026-" + std::to_string(100 + i % (measurements / 2 + 1));  // retests
    m.line = i % 3 == 0 ? "L2" : "L1";
    m.station = m.line + (m.line == "L1" ? "-EOL-03" : "-EOL-01");
    m.test = i % 4 == 3 ? "chirp" : "pulse";
    m.profile_version_id = versions[i % 5 == 0 ? 0 : 1];
    m.measured_at = At(kStartMs + 60000LL * i);
    m.received_at = At(kStartMs + 60000LL * i + 1234);
    if (i % 2 == 0) m.idempotency_key = m.station + "/" + std::to_string(i);
    m.trace = CopyTestTrace(static_cast<std::uint64_t>(1000 + i), samples);
    Result r;
    r.verdict = verdicts[i % 3];
    r.metrics = json{
        {"rms", {{"T_tb", 0.001 * (i + 1)}, {"theta_sw", 1e-5 * i}}},
        {"max", {{"T_tb", 0.01 * i}}},
        {"parameters", {{"lugre_worm.F_C", {{"value", 2.5 + i}, {"identifiable", i % 4 != 1}}}}}};
    if (r.verdict == Verdict::kFail) {
      r.violations = json::array({json{{"kind", "band"},
                                       {"name", "T_tb"},
                                       {"value", 0.2},
                                       {"limit", 0.1},
                                       {"message", "T_tb über dem Band"}}});
    }
    r.decided_at = At(kStartMs + 60000LL * i + 2000);
    const std::string verdict(VerdictName(r.verdict));
    const int attempt = i / (measurements / 2 + 1) + 1;
    const Recorded rec = store.RecordMeasurement(m, r, [&](std::int64_t id) {
      json answer{{"id", id},
                  {"verdict", verdict},
                  {"attempt", attempt},
                  {"message", "unit " + m.serial + ": " + verdict}};
      if (verdict == "fail") {
        answer["probable_causes"] = json::array({json{{"kind", "effect"},
                                                      {"effect", "rack_coulomb"},
                                                      {"explains", 0.93},
                                                      {"description", "rack friction"}}});
      }
      return answer;
    });
    built.measurement_ids.push_back(rec.measurement_id);
    built.serials.insert(m.serial);
    if (m.idempotency_key) built.idempotency_keys.emplace_back(m.station, *m.idempotency_key);
  }
  // A unit whose trace has no samples at all: empty blobs.
  {
    Measurement m;
    m.serial = "EPS-EMPTY";
    m.line = "L1";
    m.station = "L1-EOL-03";
    m.test = "pulse";
    m.profile_version_id = versions[1];
    m.measured_at = At(kStartMs + 5);
    m.received_at = At(kStartMs + 6);
    m.trace.set_channel("t", {});
    m.trace.set_channel("T_in", {});
    Result r;
    r.verdict = Verdict::kInvalid;
    r.decided_at = At(kStartMs + 7);
    built.measurement_ids.push_back(
        store
            .RecordMeasurement(
                m, r,
                [](std::int64_t id) {
                  return json{{"id", id}, {"verdict", "invalid"}, {"message", "no samples"}};
                })
            .measurement_id);
    built.serials.insert(m.serial);
  }
  // Lab jobs in every state that matters: done with a result and artifacts, running (its
  // heartbeat old on the target, so a worker there takes it again), queued.
  {
    NewJob job;
    job.kind = "diagnose";
    job.owner = "eve";
    job.profile = "sp-eps-paper";
    job.profile_version_id = versions[1];
    job.request = json{{"profile_version", 2}, {"measurement_ids", {1, 2}}, {"parameters", true}};
    job.deadline_seconds = 12.5;
    job.created_at = At(kStartMs + 100);
    for (int k = 0; k < 3; ++k) store.EnqueueJob(job, 10);
    const auto done = store.ClaimJob("host:1:2", At(kStartMs + 200), At(0), 3);
    store.FinishJob(done->id, "host:1:2", "done", At(kStartMs + 300),
                    json{{"verdict", "explained"}, {"x", 0.1}},
                    nullptr, json{{"noise", {{"T_tb", 0.005}}}}, "fitting: candidate 3 of 3");
    const auto running = store.ClaimJob("host:1:2", At(kStartMs + 400), At(0), 3);
    store.HeartbeatJob(running->id, "host:1:2", At(kStartMs + 500), 1.0 / 3, "a third");
  }
  tx.Commit();
  return built;
}

// JSON written by hand, as no serializer would: spaces, key order, number spellings. The copy
// must keep the text, not an equivalent document.
constexpr const char* kHandWrittenMetrics =
    "{ \"rms\" : {\"T_tb\":4.0E-3 ,\"theta_sw\":1e-5},  \"z\":[1, 2.50, -0.0, 1E+2, "
    "12345678901234567890],\n"
    "  \"a\":{\"identifiable\":true}, \"unicode\":\"\\u00fc \\ud83d\\ude00 ✓\"}";

void PutHandWrittenJson(Database& db, std::int64_t measurement_id) {
  Statement s(db, "UPDATE results SET metrics = ?1 WHERE measurement_id = ?2");
  s.BindText(1, kHandWrittenMetrics).BindInt(2, measurement_id);
  ASSERT_EQ(s.Run(), 1);
}

// ---------------------------------------------------------------------------------------------
// Everything the Store reads, as JSON: two stores hold the same data when these are equal.

json J(Time t) { return Ms(t); }
template <typename T>
json J(const std::optional<T>& v) {
  return v ? json(*v) : json(nullptr);
}

json Describe(const ProfileSummary& p) {
  return {
      p.id, p.name, J(p.created_at), J(p.active_version_id), J(p.active_version), p.latest_version};
}
json Describe(const ProfileVersion& v) {
  return {v.id,    v.profile_id, v.profile_name, v.version, v.model,         v.tests,
          v.bands, v.extra,      v.author,       v.comment, J(v.created_at), v.Document()};
}
json Describe(const AuditEntry& a) {
  return {a.id, J(a.at), a.actor, a.action, J(a.profile_name), a.details};
}
json Describe(const Result& r) {
  return {r.id,         r.measurement_id, VerdictName(r.verdict), r.metrics,
          r.violations, r.response,       J(r.decided_at)};
}
json Describe(const Recorded& r) { return {r.measurement_id, r.result_id, r.response, r.repeated}; }
json Describe(const MeasurementRow& m) {
  return {m.id,
          m.serial,
          m.station,
          m.line,
          m.test,
          m.profile,
          m.profile_version,
          m.profile_version_id,
          J(m.measured_at),
          VerdictName(m.verdict)};
}
json Describe(const ResultRow& r) {
  return {r.measurement_id, r.serial,
          r.station,        r.line,
          r.test,           VerdictName(r.verdict),
          J(r.measured_at), r.violations,
          r.message,        r.probable_causes,
          r.metrics,        r.profile_version_id,
          J(r.attempt)};
}
json Describe(const MetricPoints& p) {
  json points = json::array();
  for (const MetricPoint& x : p.points) {
    points.push_back({x.measurement_id, x.serial, x.line, x.test, J(x.measured_at),
                      VerdictName(x.verdict), x.value, x.profile_version_id});
  }
  return {points, p.matched, p.invalid, p.without_value, p.excluded};
}
json Describe(const MetricGroup& g) {
  return {g.station,  g.test,    g.profile_version_id, g.results, g.invalid,
          J(g.first), J(g.last), g.newest_metrics};
}
json Describe(const UnitPage& page) {
  json rows = json::array();
  for (const UnitRow& r : page.rows) {
    rows.push_back({Describe(r.measurement), r.attempt, J(r.message), J(r.top_violation),
                    J(r.probable_cause)});
  }
  return {rows, page.next ? json{Ms(page.next->measured_at), page.next->id} : json(nullptr)};
}
json Describe(const TokenInfo& t) {
  return {t.id,         t.name,          RoleName(t.role),
          J(t.station), J(t.created_at), t.revoked_at ? json(Ms(*t.revoked_at)) : json(nullptr)};
}
json Describe(const Principal& p) { return {p.token_id, p.name, RoleName(p.role), J(p.station)}; }
json Describe(const Measurement& m) {
  // The samples are compared bit for bit elsewhere (ExpectSameTraces); here their count.
  return {m.id,
          m.serial,
          m.station,
          m.line,
          m.test,
          m.profile_version_id,
          J(m.measured_at),
          J(m.received_at),
          J(m.idempotency_key),
          m.trace.metadata,
          m.trace.channel_names,
          m.trace.num_samples()};
}
template <typename T>
json Describe(const std::optional<T>& v) {
  return v ? Describe(*v) : json(nullptr);
}
template <typename T>
json Describe(const std::vector<T>& items) {
  json out = json::array();
  for (const T& x : items) out.push_back(Describe(x));
  return out;
}

json ReadEverything(Store& store, const Built& built) {
  json out;
  out["ListProfiles"] = Describe(store.ListProfiles());
  for (const std::string name : {"sp-eps-paper", "rack-b", "empty", "missing"}) {
    out["GetProfile"][name] = Describe(store.GetProfile(name));
    out["ListVersions"][name] = Describe(store.ListVersions(name));
    out["ActiveVersion"][name] = Describe(store.ActiveVersion(name));
    out["AuditLog"][name] = Describe(store.AuditLog(name));
    for (int v = 0; v <= 4; ++v)
      out["GetVersionN"][name].push_back(Describe(store.GetVersion(name, v)));
  }
  for (std::int64_t id = 0; id <= 6; ++id)
    out["GetVersion"].push_back(Describe(store.GetVersion(id)));
  out["AuditLog"]["all"] = Describe(store.AuditLog());
  for (const auto& [station, key] : built.idempotency_keys) {
    out["FindByIdempotencyKey"].push_back(Describe(store.FindByIdempotencyKey(station, key)));
  }
  out["FindByIdempotencyKey"].push_back(Describe(store.FindByIdempotencyKey("L1-EOL-03", "none")));
  for (std::int64_t id : built.measurement_ids) {
    out["GetMeasurement"].push_back(Describe(store.GetMeasurement(id)));
    out["GetResult"].push_back(Describe(store.GetResult(id)));
  }
  for (const std::string& serial : built.serials) {
    for (const std::string test : {"pulse", "chirp"}) {
      out["CountAttempts"].push_back(store.CountAttempts(serial, test));
    }
  }
  MeasurementQuery all;
  out["ListMeasurements"]["all"] = Describe(store.ListMeasurements(all));
  MeasurementQuery newest;
  newest.newest_first = true;
  newest.limit = 5;
  newest.line = "L1";
  out["ListMeasurements"]["newest"] = Describe(store.ListMeasurements(newest));
  MeasurementQuery some;
  some.serials = {"EPS-2026-101", "EPS-2026-104"};
  some.profile = "sp-eps-paper";
  some.test = "pulse";
  some.from = At(kStartMs);
  some.to = At(kStartMs + 3600000);
  out["ListMeasurements"]["some"] = Describe(store.ListMeasurements(some));
  const Time from = At(kStartMs - 1), to = At(kStartMs + 8 * 3600000);
  out["ListResults"]["all"] = Describe(store.ListResults(from, to));
  out["ListResults"]["L2"] = Describe(store.ListResults(from, to, "L2"));
  out["CountResults"] = {store.CountResults(from, to), store.CountResults(from, to, "L1")};
  MetricPointQuery points;
  points.station = "L1-EOL-03";
  points.test = "pulse";
  points.from = from;
  points.to = to;
  points.path = {"rms", "T_tb"};
  points.exclude_if_false = {"parameters", "lugre_worm.F_C", "identifiable"};
  out["ListMetricPoints"] = Describe(store.ListMetricPoints(points));
  out["ListMetricGroups"] =
      Describe(store.ListMetricGroups(from, to, std::nullopt, std::nullopt, 100));
  out["HasStation"] = {store.HasStation("L1-EOL-03"), store.HasStation("L9-EOL-99")};
  UnitQuery units;
  units.limit = 4;
  json pages = json::array();
  for (int page = 0; page < 10; ++page) {
    const UnitPage p = store.SearchUnits(units);
    pages.push_back(Describe(p));
    if (!p.next) break;
    units.after = p.next;
  }
  out["SearchUnits"]["pages"] = pages;
  UnitQuery failed;
  failed.verdict = Verdict::kFail;
  failed.serial_prefix = "EPS-2026-1";
  failed.profile = "sp-eps-paper";
  failed.profile_version = 2;
  out["SearchUnits"]["failed"] = Describe(store.SearchUnits(failed));
  out["ListTokens"] = Describe(store.ListTokens());
  for (const JobRow& listed : store.ListJobs(100)) {
    const JobRow j = *store.GetJob(listed.id, true);
    json d = {j.id, j.kind, j.state, j.owner, j.profile, j.request, j.deadline_seconds,
              j.progress, j.progress_text, j.created_at.time_since_epoch().count(), j.attempts,
              j.result, j.error, j.artifacts};
    d.push_back(j.profile_version_id ? json(*j.profile_version_id) : json());
    d.push_back(j.worker ? json(*j.worker) : json());
    d.push_back(j.heartbeat_at ? json(j.heartbeat_at->time_since_epoch().count()) : json());
    out["Jobs"].push_back(std::move(d));
  }
  for (const std::string& secret : built.token_secrets) {
    out["Authenticate"].push_back(Describe(store.Authenticate(secret)));
  }
  return out;
}

void ExpectSameTraces(Store& a, Store& b, const Built& built) {
  for (std::int64_t id : built.measurement_ids) {
    const auto x = a.GetMeasurement(id);
    const auto y = b.GetMeasurement(id);
    ASSERT_TRUE(x && y) << "measurement " << id;
    ASSERT_EQ(x->trace.channel_names, y->trace.channel_names);
    EXPECT_EQ(x->trace.metadata, y->trace.metadata);
    for (std::size_t c = 0; c < x->trace.columns.size(); ++c) {
      ASSERT_EQ(x->trace.columns[c].size(), y->trace.columns[c].size());
      for (std::size_t i = 0; i < x->trace.columns[c].size(); ++i) {
        ASSERT_EQ(std::bit_cast<std::uint64_t>(x->trace.columns[c][i]),
                  std::bit_cast<std::uint64_t>(y->trace.columns[c][i]))
            << "measurement " << id << ", " << x->trace.channel_names[c] << "[" << i << "]";
      }
    }
  }
}

// ---------------------------------------------------------------------------------------------
// The table list

// The tables and columns of a fresh store with their declared types, read from the database's
// own catalogue (independently of SchemaTables).
std::map<std::string, std::map<std::string, std::string>> CatalogueOf(Database& db) {
  std::map<std::string, std::map<std::string, std::string>> out;
  if (db.is_postgres()) {
    Statement s(db,
                "SELECT c.table_name::text, c.column_name::text, c.data_type::text "
                "FROM information_schema.columns c JOIN information_schema.tables t "
                "ON t.table_schema = c.table_schema AND t.table_name = c.table_name "
                "WHERE c.table_schema = 'public' AND t.table_type = 'BASE TABLE'");
    while (s.Step()) out[s.ColumnText(0)][s.ColumnText(1)] = s.ColumnText(2);
  } else {
    Statement tables(db, "SELECT name FROM sqlite_schema WHERE type = 'table' ORDER BY name");
    std::vector<std::string> names;
    while (tables.Step()) names.push_back(tables.ColumnText(0));
    for (const std::string& t : names) {
      Statement cols(db, "SELECT name, type FROM pragma_table_info(?1)");
      cols.BindText(1, t);
      while (cols.Step()) out[t][cols.ColumnText(0)] = cols.ColumnText(1);
    }
  }
  return out;
}

// The declared type a column of each kind has on each backend.
std::set<std::string> TypesOf(ColumnKind kind, bool postgres) {
  switch (kind) {
    case ColumnKind::kInt:
      return {postgres ? "bigint" : "INTEGER"};
    case ColumnKind::kText:
      return {postgres ? "text" : "TEXT"};
    case ColumnKind::kJson:
      return {postgres ? "json" : "TEXT"};
    case ColumnKind::kBlob:
      return {postgres ? "bytea" : "BLOB"};
    case ColumnKind::kReal:
      return {postgres ? "double precision" : "DOUBLE PRECISION"};
  }
  return {};
}

void ExpectTableListIsTheSchema(Database& db) {
  auto catalogue = CatalogueOf(db);
  // What is not the store's data: the schema version (PostgreSQL; SQLite has PRAGMA
  // user_version).
  catalogue.erase("epsqc_schema");
  std::set<std::string> listed;
  for (const CopyTable& t : StoreTables()) {
    listed.insert(t.name);
    ASSERT_EQ(catalogue.count(t.name), 1u)
        << "StoreTables() lists " << t.name << ", which the schema has not";
    const auto& columns = catalogue.at(t.name);
    std::set<std::string> names;
    for (const CopyColumn& c : t.columns) {
      names.insert(c.name);
      ASSERT_EQ(columns.count(c.name), 1u) << t.name << "." << c.name << " is not in the schema";
      EXPECT_EQ(TypesOf(c.kind, db.is_postgres()).count(columns.at(c.name)), 1u)
          << t.name << "." << c.name << " is declared " << columns.at(c.name);
    }
    for (const auto& [name, type] : columns) {
      EXPECT_EQ(names.count(name), 1u)
          << "the schema's " << t.name << "." << name << " is not in StoreTables()";
    }
    for (const std::string& k : t.key) EXPECT_EQ(names.count(k), 1u) << t.name << " key " << k;
  }
  for (const auto& [table, columns] : catalogue) {
    EXPECT_EQ(listed.count(table), 1u)
        << "the schema's table " << table << " is not in StoreTables(): it would not be copied";
  }
  // SchemaTables (what CopyStore checks at run time) agrees.
  const auto tables = SchemaTables(db);
  EXPECT_EQ(tables.size(), listed.size());
  for (const auto& [table, columns] : tables) EXPECT_EQ(listed.count(table), 1u) << table;
}

TEST(CopyTables, TheListIsEveryTableAndColumnOfTheSchemaOnSqlite) {
  TempDir dir;
  Store store((dir / "epsqc.db").string());
  ExpectTableListIsTheSchema(store.database());
}

TEST(CopyTables, TheListIsEveryTableAndColumnOfTheSchemaOnPostgres) {
  testing::FreshDatabase pg;
  Store store(pg.uri());
  ExpectTableListIsTheSchema(store.database());
}

TEST(CopyTables, TheTablesComeAfterThoseTheyReferTo) {
  // Each foreign key of the SQLite schema points at a table listed earlier, or is a column set
  // after the table it names.
  TempDir dir;
  Store store((dir / "epsqc.db").string());
  std::map<std::string, std::size_t> position;
  for (std::size_t i = 0; i < StoreTables().size(); ++i) position[StoreTables()[i].name] = i;
  for (const CopyTable& t : StoreTables()) {
    // One foreign key may span several columns (profiles' (id, active_version_id)): it is set
    // after its table if one of them is.
    Statement fk(store.database(),
                 "SELECT id, \"table\", \"from\" FROM pragma_foreign_key_list(?1)");
    fk.BindText(1, t.name);
    std::map<std::int64_t, std::pair<std::string, bool>> keys;  // id -> (table, deferred)
    while (fk.Step()) {
      const std::string target = fk.ColumnText(1), column = fk.ColumnText(2);
      auto& [to, deferred] = keys[fk.ColumnInt(0)];
      to = target;
      for (const CopyColumn& c : t.columns) {
        if (c.name == column && c.after_table == target) deferred = true;
      }
    }
    for (const auto& [id, key] : keys) {
      const auto& [target, deferred] = key;
      if (deferred) {
        EXPECT_GT(position.at(target), position.at(t.name));
      } else {
        EXPECT_LT(position.at(target), position.at(t.name))
            << t.name << " refers to " << target << ", listed after it";
      }
    }
  }
  EXPECT_EQ(StoreTables().front().name, "profiles");
}

// ---------------------------------------------------------------------------------------------
// Copies

// SQLite -> PostgreSQL -> SQLite: the stores read the same through every Store function, the
// traces bit for bit, the hand-written JSON text byte for byte, and the checksums agree.
TEST(CopyStore, SqliteToPostgresToSqliteKeepsEveryValue) {
  TempDir dir;
  const std::string a_path = (dir / "a.db").string(), c_path = (dir / "c.db").string();
  testing::FreshDatabase pg;
  Built built;
  {
    Store a(a_path);
    built = BuildStore(a);
    PutHandWrittenJson(a.database(), built.measurement_ids[1]);
  }
  CopyReport first, second;
  {
    Database a(a_path), b(pg.uri());
    std::vector<std::string> seen;
    first = CopyStore(a, b, [&](const CopyProgress& p) {
      if (p.phase == CopyProgress::Phase::kCopy && p.table_done) seen.emplace_back(p.table);
    });
    std::vector<std::string> expected;
    for (const CopyTable& t : StoreTables()) expected.push_back(t.name);
    EXPECT_EQ(seen, expected);
  }
  {
    Database b(pg.uri()), c(c_path);
    second = CopyStore(b, c);
  }
  ASSERT_EQ(first.tables.size(), StoreTables().size());
  EXPECT_TRUE(first.all_equal());
  EXPECT_TRUE(second.all_equal());

  Store a(a_path), b(pg.uri()), c(c_path);
  const auto counts = RowCounts(a.database());
  EXPECT_EQ(counts, RowCounts(b.database()));
  EXPECT_EQ(counts, RowCounts(c.database()));
  EXPECT_EQ(counts.at("profiles"), 3);
  EXPECT_EQ(counts.at("profile_versions"), 4);
  EXPECT_EQ(counts.at("measurements"), 25);
  EXPECT_EQ(counts.at("tokens"), 6);
  for (std::size_t i = 0; i < StoreTables().size(); ++i) {
    EXPECT_EQ(first.tables[i].rows_copied, counts.at(StoreTables()[i].name));
    EXPECT_EQ(second.tables[i].source.sha256, first.tables[i].source.sha256)
        << StoreTables()[i].name;
  }

  const json everything = ReadEverything(a, built);
  EXPECT_EQ(ReadEverything(b, built), everything);
  EXPECT_EQ(ReadEverything(c, built), everything);
  // The reads saw something: the active version is the second, causes and attempts are there.
  EXPECT_EQ(everything["ActiveVersion"]["sp-eps-paper"][3], 2);
  EXPECT_EQ(everything["ListResults"]["all"].size(), 25u);
  EXPECT_GE(everything["SearchUnits"]["pages"].size(), 6u);
  EXPECT_EQ(everything["Authenticate"].size(), 5u);
  for (const json& who : everything["Authenticate"]) EXPECT_FALSE(who.is_null());
  ExpectSameTraces(a, b, built);
  ExpectSameTraces(a, c, built);

  const std::string metrics_sql = "SELECT metrics FROM results WHERE measurement_id = " +
                                  std::to_string(built.measurement_ids[1]);
  EXPECT_EQ(QueryText(b.database(), metrics_sql), kHandWrittenMetrics);
  EXPECT_EQ(QueryText(c.database(), metrics_sql), kHandWrittenMetrics);

  const auto sums = ChecksumStore(a.database());
  EXPECT_EQ(ChecksumStore(b.database())[0].sha256, sums[0].sha256);
  for (std::size_t i = 0; i < sums.size(); ++i) {
    EXPECT_EQ(ChecksumStore(b.database())[i].sha256, sums[i].sha256) << sums[i].table;
    EXPECT_EQ(ChecksumStore(c.database())[i].sha256, sums[i].sha256) << sums[i].table;
    EXPECT_EQ(sums[i].sha256, first.tables[i].target.sha256);
  }
}

// PostgreSQL -> PostgreSQL (a plant moving its record to a new server): the same reads, the
// same traces, the same checksums; the copy's snapshot on the source is a read-only
// REPEATABLE READ transaction, the target's sequences continue after the copied ids.
TEST(CopyStore, PostgresToPostgresKeepsEveryValue) {
  TempDir dir;
  const std::string a_path = (dir / "a.db").string();
  testing::FreshDatabase from, to;
  Built built;
  {
    Store a(a_path);
    built = BuildStore(a);
  }
  {
    Database a(a_path), b(from.uri());
    ASSERT_TRUE(CopyStore(a, b).all_equal());
  }
  CopyReport report;
  {
    Database b(from.uri()), d(to.uri());
    report = CopyStore(b, d);
  }
  EXPECT_TRUE(report.all_equal());
  Store b(from.uri()), d(to.uri());
  EXPECT_EQ(RowCounts(d.database()), RowCounts(b.database()));
  EXPECT_EQ(RowCounts(d.database()).at("measurements"), 25);
  const json everything = ReadEverything(b, built);
  EXPECT_EQ(ReadEverything(d, built), everything);
  ExpectSameTraces(b, d, built);
  const auto sums = ChecksumStore(b.database());
  const auto copied = ChecksumStore(d.database());
  ASSERT_EQ(copied.size(), sums.size());
  for (std::size_t i = 0; i < sums.size(); ++i) {
    EXPECT_EQ(copied[i].sha256, sums[i].sha256) << sums[i].table;
  }
  // A token made on the new server gets an id after the copied ones.
  std::int64_t highest = 0;
  for (const auto& t : b.ListTokens()) highest = std::max(highest, t.id);
  const auto made =
      d.CreateToken("after-the-move", Role::kViewer, std::nullopt, "test", At(kStartMs + 9));
  EXPECT_GT(made.id, highest);
}

enum class Target { kSqlite, kPostgres };
void PrintTo(Target t, std::ostream* out) {
  *out << (t == Target::kSqlite ? "sqlite" : "postgres");
}
std::string TargetName(const ::testing::TestParamInfo<Target>& info) {
  return info.param == Target::kSqlite ? "sqlite" : "postgres";
}

// A SQLite source built once per test, and a target on the backend of the parameter.
class CopyInto : public ::testing::TestWithParam<Target> {
 protected:
  void SetUp() override {
    source_path_ = (dir_ / "source.db").string();
    {
      Store source(source_path_);
      built_ = BuildStore(source, 6, 50);
    }
    if (GetParam() == Target::kPostgres) {
      pg_ = std::make_unique<testing::FreshDatabase>();
      target_ = pg_->uri();
    } else {
      target_ = (dir_ / "target.db").string();
    }
  }
  bool on_postgres() const { return GetParam() == Target::kPostgres; }

  TempDir dir_;
  std::string source_path_, target_;
  Built built_;
  std::unique_ptr<testing::FreshDatabase> pg_;
};
INSTANTIATE_TEST_SUITE_P(Backend, CopyInto, ::testing::Values(Target::kSqlite, Target::kPostgres),
                         TargetName);

TEST_P(CopyInto, NewRowsAfterTheCopyGetFreshIds) {
  {
    Database from(source_path_), to(target_);
    ASSERT_TRUE(CopyStore(from, to).all_equal());
  }
  Store store(target_);
  std::map<std::string, std::int64_t> max_id;
  for (const CopyTable& t : StoreTables()) {
    if (t.identity) max_id[t.name] = QueryInt(store.database(), "SELECT max(id) FROM " + t.name);
  }
  // Every table with an id gets a new row, through the Store as the daemon would write it.
  const std::int64_t profile = store.CreateProfile("new-profile", "dave", At(kStartMs + 1));
  const ProfileVersion version = store.AddProfileVersion(
      "new-profile", CopyTestVersion("dave", kStartMs + 2, "after the migration", 0.04));
  store.ActivateVersion("new-profile", 1, "dave", At(kStartMs + 3));
  Measurement m;
  m.serial = "EPS-NEW";
  m.station = "L1-EOL-03";
  m.line = "L1";
  m.test = "pulse";
  m.profile_version_id = version.id;
  m.measured_at = At(kStartMs + 4);
  m.received_at = At(kStartMs + 5);
  m.trace = CopyTestTrace(99, 10);
  Result r;
  r.verdict = Verdict::kPass;
  r.decided_at = At(kStartMs + 6);
  const Recorded rec = store.RecordMeasurement(m, r, {});
  const CreatedToken token =
      store.CreateToken("new", Role::kViewer, std::nullopt, "dave", At(kStartMs + 7));
  // Max + 1: SQLite's rowid continues after the highest, and the PostgreSQL sequences were set.
  EXPECT_EQ(profile, max_id.at("profiles") + 1);
  EXPECT_EQ(version.id, max_id.at("profile_versions") + 1);
  EXPECT_EQ(rec.measurement_id, max_id.at("measurements") + 1);
  EXPECT_EQ(rec.result_id, max_id.at("results") + 1);
  EXPECT_EQ(token.id, max_id.at("tokens") + 1);
  const auto audit = store.AuditLog();
  EXPECT_EQ(audit.back().id, max_id.at("audit_log") + 4);  // create, version, activate, token
  EXPECT_EQ(store.GetMeasurement(rec.measurement_id)->serial, "EPS-NEW");
  EXPECT_EQ(store.ActiveVersion("new-profile")->id, version.id);
}

TEST_P(CopyInto, ANonEmptyTargetIsRefusedAndLeftUnchanged) {
  // Each table in turn has the only row: the error names it (the first, the last, one between).
  const std::map<std::string, std::string> rows = {
      {"profiles", "INSERT INTO profiles (name, created_at_ms) VALUES ('local', 0)"},
      {"tokens",
       "INSERT INTO tokens (name, role, sha256, created_at_ms) VALUES ('local', 'viewer', '" +
           std::string(64, 'c') + "', 0)"},
      {"audit_log",
       "INSERT INTO audit_log (at_ms, actor, action, details) VALUES (0, 'erin', 'token.create', "
       "'{}')"}};
  for (const auto& [table, insert] : rows) {
    SCOPED_TRACE(table);
    std::unique_ptr<testing::FreshDatabase> pg;
    std::string target = (dir_ / (table + ".db")).string();
    if (on_postgres()) {
      pg = std::make_unique<testing::FreshDatabase>();
      target = pg->uri();
    }
    {
      Store store(target);
      store.database().Execute(insert);
    }
    Database to(target);
    const auto before = ChecksumStore(to);
    Database from(source_path_);
    try {
      CopyStore(from, to);
      ADD_FAILURE() << "a non-empty target was not refused";
    } catch (const TargetNotEmptyError& e) {
      EXPECT_EQ(e.table(), table);
      const std::string what = e.what();
      EXPECT_NE(what.find("table " + table + " has 1 row"), std::string::npos) << what;
      EXPECT_NE(what.find("not an empty store"), std::string::npos) << what;
      EXPECT_NE(what.find(to.display_name()), std::string::npos) << what;
    }
    const auto after = ChecksumStore(to);
    for (std::size_t i = 0; i < before.size(); ++i) {
      EXPECT_EQ(after[i].rows, before[i].rows) << before[i].table;
      EXPECT_EQ(after[i].sha256, before[i].sha256) << before[i].table;
    }
  }
}

TEST_P(CopyInto, ARowTheTargetRefusesLeavesTheTargetEmpty) {
  const std::int64_t refused = built_.measurement_ids[4];
  {
    // The target refuses one result near the end (results are copied after the profiles,
    // versions, measurements and channels).
    Store target(target_);
    target.database().Execute(
        on_postgres()
            ? "CREATE FUNCTION refuse_one() RETURNS trigger LANGUAGE plpgsql AS $$ BEGIN "
              "IF NEW.measurement_id = " +
                  std::to_string(refused) +
                  " THEN RAISE EXCEPTION 'the test refuses this result'; END IF; RETURN NEW; "
                  "END $$; CREATE TRIGGER refuse_one BEFORE INSERT ON results "
                  "FOR EACH ROW EXECUTE FUNCTION refuse_one()"
            : "CREATE TRIGGER refuse_one BEFORE INSERT ON results WHEN NEW.measurement_id = " +
                  std::to_string(refused) +
                  " BEGIN SELECT RAISE(ABORT, 'the test refuses this result'); END");
  }
  {
    Database from(source_path_), to(target_);
    std::int64_t channels_copied = 0;
    try {
      CopyStore(from, to, [&](const CopyProgress& p) {
        if (p.phase == CopyProgress::Phase::kCopy && p.table == "measurement_channels") {
          channels_copied = p.rows_done;
        }
      });
      ADD_FAILURE() << "the refused row did not stop the copy";
    } catch (const Error& e) {
      const std::string what = e.what();
      EXPECT_NE(what.find("table results"), std::string::npos) << what;
      EXPECT_NE(what.find("the test refuses this result"), std::string::npos) << what;
    }
    EXPECT_GT(channels_copied, 0);  // the copy was in the middle
  }
  Database to(target_);
  for (const auto& [table, rows] : RowCounts(to)) EXPECT_EQ(rows, 0) << table;
  // Once the cause is gone, the same target takes the copy.
  to.Execute(on_postgres() ? "DROP TRIGGER refuse_one ON results" : "DROP TRIGGER refuse_one");
  Database from(source_path_);
  EXPECT_TRUE(CopyStore(from, to).all_equal());
  EXPECT_EQ(RowCounts(to), RowCounts(from));
}

TEST(CopyStore, ATextPostgresCannotHoldStopsTheCopyAndLeavesItEmpty) {
  // SQLite keeps any bytes in a text; PostgreSQL neither a NUL byte (refused as it is bound) nor
  // invalid UTF-8 (refused by the server). The error names the row.
  for (const auto& [name, why] :
       {std::pair{std::string("nul\0byte", 8), std::string("NUL")},
        std::pair{std::string("bad \xff\xfe utf-8"), std::string("invalid byte sequence")}}) {
    SCOPED_TRACE(why);
    TempDir dir;
    const std::string source = (dir / "source.db").string();
    {
      Store store(source);
      BuildStore(store, 4, 20);
      Statement insert(store.database(),
                       "INSERT INTO tokens (id, name, role, sha256, created_at_ms) "
                       "VALUES (42, ?1, 'viewer', ?2, 0)");
      insert.BindText(1, name).BindText(2, std::string(64, 'e')).Run();
    }
    testing::FreshDatabase pg;
    Database from(source), to(pg.uri());
    try {
      CopyStore(from, to);
      ADD_FAILURE() << "PostgreSQL took the text";
    } catch (const Error& e) {
      const std::string what = e.what();
      EXPECT_NE(what.find("table tokens, row id 42"), std::string::npos) << what;
      EXPECT_NE(what.find(why), std::string::npos) << what;
    }
    for (const auto& [table, rows] : RowCounts(to)) EXPECT_EQ(rows, 0) << table;
  }
}

TEST(CopyStore, AValueOfAnotherSqliteStorageClassIsRefused) {
  // SQLite stores a text in an INTEGER column when it is no number: reading it as an integer
  // would copy 0. The copy refuses instead, naming the column.
  TempDir dir;
  const std::string source = (dir / "source.db").string();
  {
    Store store(source);
    BuildStore(store, 2, 10);
    store.database().Execute("UPDATE tokens SET created_at_ms = 'yesterday' WHERE id = 2");
  }
  const std::string target = (dir / "target.db").string();
  Database from(source), to(target);
  try {
    CopyStore(from, to);
    ADD_FAILURE() << "a text in an integer column was copied";
  } catch (const Error& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("table tokens, row id 2: column created_at_ms holds a SQLite text"),
              std::string::npos)
        << what;
  }
  for (const auto& [table, rows] : RowCounts(to)) EXPECT_EQ(rows, 0) << table;
}

TEST(CopyStore, ATableOrColumnTheCopyDoesNotKnowIsRefused) {
  TempDir dir;
  for (const std::string change : {"CREATE TABLE notes (id INTEGER PRIMARY KEY, text TEXT)",
                                   "ALTER TABLE tokens ADD COLUMN comment TEXT"}) {
    SCOPED_TRACE(change);
    const std::string source = (dir / "source.db").string(), target = (dir / "target.db").string();
    std::filesystem::remove(source);
    std::filesystem::remove(target);
    {
      Store store(source);
      BuildStore(store, 2, 10);
      store.database().Execute(change);
    }
    Database from(source), to(target);
    try {
      CopyStore(from, to);
      ADD_FAILURE() << "copied without the new table or column";
    } catch (const Error& e) {
      const std::string what = e.what();
      EXPECT_NE(what.find(change[0] == 'C' ? "a table notes" : "a column tokens.comment"),
                std::string::npos)
          << what;
      EXPECT_NE(what.find("StoreTables()"), std::string::npos) << what;
    }
    for (const auto& [table, rows] : RowCounts(to)) EXPECT_EQ(rows, 0) << table;
  }
}

TEST(CopyStore, ASourceThatIsNoStoreAndTheSameDatabaseAreRefused) {
  testing::FreshDatabase empty;  // no schema at all
  TempDir dir;
  const std::string path = (dir / "a.db").string();
  {
    Store store(path);
    BuildStore(store, 2, 10);
  }
  {
    Database from(empty.uri()), to((dir / "b.db").string());
    try {
      CopyStore(from, to);
      ADD_FAILURE() << "copied from an empty database";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("is not an epsqc store"), std::string::npos) << e.what();
    }
    EXPECT_EQ(SchemaVersion(from), 0);  // not migrated by the attempt
  }
  Database a(path), same(path), also((dir / "." / "a.db").string());
  EXPECT_THROW(CopyStore(a, same), Error);
  try {
    CopyStore(a, also);
    ADD_FAILURE() << "copied onto itself";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("same database"), std::string::npos) << e.what();
  }
}

TEST(CopyStore, ASourceOfAnOlderSchemaIsMigratedFirst) {
  // A store of schema version 1 (before profile_versions.extra), with a token and its audit
  // row: migrated like every command would, then copied.
  TempDir dir;
  const std::string source = (dir / "v1.db").string();
  {
    Database db(source);
    Transaction tx(db);
    db.Execute(Expanded(Migrations()[0], db.backend()));
    SetSchemaVersion(db, 1);
    db.Execute(
        "INSERT INTO tokens (id, name, role, sha256, created_at_ms) VALUES (5, 'lead', "
        "'viewer', '" +
        std::string(64, 'd') + "', 7)");
    tx.Commit();
  }
  testing::FreshDatabase pg;
  Database from(source), to(pg.uri());
  const CopyReport report = CopyStore(from, to);
  EXPECT_TRUE(report.all_equal());
  EXPECT_EQ(SchemaVersion(from), LatestSchemaVersion());
  EXPECT_EQ(SchemaVersion(to), LatestSchemaVersion());
  EXPECT_EQ(QueryText(to, "SELECT name FROM tokens WHERE id = 5"), "lead");
}

// ---------------------------------------------------------------------------------------------
// The checksum

TEST(CopyChecksum, OneByteOneNullOrOneRowMoreIsAnotherChecksum) {
  TempDir dir;
  const std::string source = (dir / "a.db").string(), copy = (dir / "b.db").string();
  Built built;
  {
    Store store(source);
    built = BuildStore(store, 4, 30);
  }
  {
    Database from(source), to(copy);
    ASSERT_TRUE(CopyStore(from, to).all_equal());
  }
  Database a(source), b(copy);
  const auto original = ChecksumStore(a);
  ASSERT_EQ(original.size(), StoreTables().size());
  const auto differing = [&](Database& db) {
    std::vector<std::string> tables;
    const auto now = ChecksumStore(db);
    for (std::size_t i = 0; i < now.size(); ++i) {
      EXPECT_EQ(now[i].table, original[i].table);
      if (now[i].sha256 != original[i].sha256 || now[i].rows != original[i].rows) {
        tables.push_back(now[i].table);
      }
    }
    return tables;
  };
  EXPECT_TRUE(differing(b).empty());

  // One bit of one stored channel (its last byte: the deflate stream's check, or a sample's).
  Statement read(b,
                 "SELECT samples FROM measurement_channels WHERE measurement_id = ?1 AND "
                 "name = 'T_in'");
  read.BindInt(1, built.measurement_ids[2]);
  ASSERT_TRUE(read.Step());
  std::vector<unsigned char> bytes = read.ColumnBlob(0);
  read.Reset();
  ASSERT_FALSE(bytes.empty());
  bytes.back() ^= 0x01;
  Statement write(b,
                  "UPDATE measurement_channels SET samples = ?1 WHERE measurement_id = ?2 AND "
                  "name = 'T_in'");
  write.BindBlob(1, bytes.data(), bytes.size()).BindInt(2, built.measurement_ids[2]);
  ASSERT_EQ(write.Run(), 1);
  EXPECT_EQ(differing(b), std::vector<std::string>{"measurement_channels"});
  bytes.back() ^= 0x01;  // back as it was
  write.Reset();
  write.BindBlob(1, bytes.data(), bytes.size()).BindInt(2, built.measurement_ids[2]);
  write.Run();
  EXPECT_TRUE(differing(b).empty());

  // The same JSON document in other words is another text.
  b.Execute("UPDATE results SET metrics = ' ' || metrics WHERE id = 1");
  EXPECT_EQ(differing(b), std::vector<std::string>{"results"});
  b.Execute("UPDATE results SET metrics = substr(metrics, 2) WHERE id = 1");
  // An empty station instead of none.
  b.Execute("UPDATE tokens SET station = '' WHERE station IS NULL AND id = 3");
  EXPECT_EQ(differing(b), std::vector<std::string>{"tokens"});
  b.Execute("UPDATE tokens SET station = NULL WHERE id = 3");
  // A row more.
  b.Execute("INSERT INTO tokens (name, role, sha256, created_at_ms) VALUES ('x', 'viewer', '" +
            std::string(64, 'a') + "', 0)");
  EXPECT_EQ(differing(b), std::vector<std::string>{"tokens"});
}

TEST(CopyChecksum, TheEncodingIsTheDocumentedOne) {
  // An empty table's checksum is SHA-256 of nothing; one row of tokens is its values, each a tag
  // and 8 little-endian bytes (then the bytes of a text).
  TempDir dir;
  Store store((dir / "a.db").string());
  const auto empty = ChecksumStore(store.database());
  for (const TableChecksum& t : empty) {
    EXPECT_EQ(t.rows, 0);
    EXPECT_EQ(t.sha256, "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  }
  const std::string hash(64, 'b');
  store.database().Execute(
      "INSERT INTO tokens (id, name, role, station, sha256, created_at_ms, revoked_at_ms) "
      "VALUES (7, 'lead', 'viewer', NULL, '" +
      hash + "', -2, NULL)");
  std::string expected;
  const auto integer = [&](std::uint64_t v) {
    expected += '\x01';
    for (int b = 0; b < 8; ++b) expected += static_cast<char>(v >> (8 * b));
  };
  const auto text = [&](const std::string& s) {
    expected += '\x02';
    for (int b = 0; b < 8; ++b)
      expected += static_cast<char>(static_cast<std::uint64_t>(s.size()) >> (8 * b));
    expected += s;
  };
  integer(7);
  text("lead");
  text("viewer");
  expected += '\x00';
  text(hash);
  integer(static_cast<std::uint64_t>(std::int64_t{-2}));
  expected += '\x00';
  for (const TableChecksum& t : ChecksumStore(store.database())) {
    if (t.table != "tokens") continue;
    EXPECT_EQ(t.rows, 1);
    EXPECT_EQ(t.sha256, Sha256Hex(expected));
  }
}

// ---------------------------------------------------------------------------------------------
// At scale: 1000 measurements (4 channels of 1000 samples: 32 MB of samples), so every table
// is read in several batches. Prints the times (not asserted).

TEST(CopyStore, AThousandMeasurementsSqliteToPostgresAndBack) {
  TempDir dir;
  const std::string a_path = (dir / "a.db").string(), c_path = (dir / "c.db").string();
  testing::FreshDatabase pg;
  Built built;
  {
    Store a(a_path);
    built = BuildStore(a, 1000, 1000);
  }
  using Clock = std::chrono::steady_clock;
  const auto seconds = [](Clock::duration d) { return std::chrono::duration<double>(d).count(); };
  CopyReport there, back;
  const auto t0 = Clock::now();
  {
    Database a(a_path), b(pg.uri());
    there = CopyStore(a, b);
  }
  const auto t1 = Clock::now();
  {
    Database b(pg.uri()), c(c_path);
    back = CopyStore(b, c);
  }
  const auto t2 = Clock::now();
  EXPECT_TRUE(there.all_equal());
  EXPECT_TRUE(back.all_equal());
  EXPECT_EQ(there.tables[3].rows_copied, 4 * 1001 - 2);  // + the empty unit's 2 channels
  for (std::size_t i = 0; i < there.tables.size(); ++i) {
    EXPECT_EQ(back.tables[i].target.sha256, there.tables[i].source.sha256) << there.tables[i].table;
  }
  std::cout << "copy of " << there.rows_copied() << " rows ("
            << static_cast<double>(there.bytes_copied()) / 1e6
            << " MB) with checks: SQLite -> PostgreSQL " << seconds(t1 - t0)
            << " s, PostgreSQL -> SQLite " << seconds(t2 - t1) << " s\n";
  ::testing::Test::RecordProperty("sqlite_to_postgres_ms",
                                  static_cast<int>(1000 * seconds(t1 - t0)));
  ::testing::Test::RecordProperty("postgres_to_sqlite_ms",
                                  static_cast<int>(1000 * seconds(t2 - t1)));
  Store a(a_path), c(c_path);
  ExpectSameTraces(a, c, built);
}

}  // namespace
}  // namespace epsqc::db
