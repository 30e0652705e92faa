/// The units search (Store::SearchUnits, GET /api/v1/units) on a real SQLite file and on
/// PostgreSQL: every filter
/// against a brute-force reading of the same seeded rows, serial prefixes whose wildcard
/// characters must stay literal, paging through rows that share one measured_at, a cursor that
/// outlives new rows, cursors that were garbled or made for another search, the query plans
/// (each filter leads by its index, no sort but for the serial prefix), and the migration of a
/// version-2 database.

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdint>
#include <limits>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <random>
#include <set>
#include <string>
#include <tuple>
#include <vector>

#include "db/database.hpp"
#include "db/schema.hpp"
#include "db/store.hpp"
#include "tests/support/process_util.hpp"
#include "tests/support/test_postgres.hpp"

namespace epsqc::db {
namespace {

using nlohmann::json;

Time UnitsAt(std::int64_t ms) { return Time(std::chrono::milliseconds(ms)); }

// 2026-12-14T06:00:00Z.
constexpr std::int64_t kUnitsDayMs = 1797228000000;

// What a test stored, as the search should find it.
struct StoredUnit {
  std::int64_t id = 0;
  std::string serial, station, line, test, profile;
  int profile_version = 0;
  std::int64_t measured_ms = 0;
  Verdict verdict = Verdict::kPass;
  std::optional<std::string> message, top_violation, probable_cause;
};

class UnitsSearch : public ::testing::Test {
 protected:
  void SetUp() override { store_ = std::make_unique<Store>(Locator()); }
  void TearDown() override { store_.reset(); }
  virtual std::string Locator() { return (dir_ / "epsqc.db").string(); }

  Store& store() { return *store_; }

  // A profile with `versions` versions (their content is not what the search reads); returns
  // the version ids in order.
  std::vector<std::int64_t> Profile(const std::string& name, int versions) {
    store().CreateProfile(name, "alice", UnitsAt(kUnitsDayMs - 86400000));
    std::vector<std::int64_t> ids;
    for (int v = 0; v < versions; ++v) {
      NewProfileVersion version;
      version.author = "alice";
      version.comment = "v" + std::to_string(v + 1);
      version.created_at = UnitsAt(kUnitsDayMs - 86400000 + v);
      ids.push_back(store().AddProfileVersion(name, version).id);
    }
    return ids;
  }

  // Stores one measurement and its result; the answer carries a message, and a failed unit a
  // violation and a probable cause.
  StoredUnit Record(const std::string& serial, const std::string& station, const std::string& test,
                    std::int64_t version_id, const std::string& profile, int version,
                    std::int64_t measured_ms, Verdict verdict) {
    Measurement m;
    m.serial = serial;
    m.station = station;
    m.line = station.substr(0, station.find('-'));
    m.test = test;
    m.profile_version_id = version_id;
    m.measured_at = UnitsAt(measured_ms);
    m.received_at = UnitsAt(measured_ms + 1000);
    m.trace.set_channel("t", {0.0, 0.001});
    Result r;
    r.verdict = verdict;
    r.decided_at = m.received_at;
    StoredUnit u{0,       serial,      station, m.line,       test,         profile,
                 version, measured_ms, verdict, std::nullopt, std::nullopt, std::nullopt};
    json causes = json::array();
    if (verdict == Verdict::kFail) {
      u.top_violation = "T_tb leaves its band by " + std::to_string(measured_ms % 97) + " mN*m";
      u.probable_cause = "rack friction F = 40 N";
      r.violations = json::array({json{{"kind", "band"}, {"message", *u.top_violation}},
                                  json{{"kind", "band"}, {"message", "the second"}}});
      causes.push_back(json{{"kind", "effect"}, {"description", *u.probable_cause}});
    }
    // Not the serial: some tests' serials are bytes that are no UTF-8 (JSON refuses them).
    u.message = std::string(VerdictName(verdict)) + " at " + std::to_string(measured_ms);
    const Recorded rec = store().RecordMeasurement(m, r, [&](std::int64_t id) {
      return json{{"id", id}, {"message", *u.message}, {"probable_causes", causes}};
    });
    u.id = rec.measurement_id;
    return u;
  }

  // Every row of the search, page after page of `limit` rows; fails the test if a page is
  // longer than the limit or a cursor does not decode.
  std::vector<UnitRow> AllPages(UnitQuery q, std::size_t limit, int* pages = nullptr) {
    q.limit = limit;
    q.after.reset();
    std::vector<UnitRow> all;
    for (int page = 1; page < 10000; ++page) {
      const UnitPage p = store().SearchUnits(q);
      EXPECT_LE(p.rows.size(), limit);
      all.insert(all.end(), p.rows.begin(), p.rows.end());
      if (!p.next) {
        if (pages) *pages = page;
        return all;
      }
      EXPECT_EQ(p.rows.size(), limit) << "a page before the last is full";
      EXPECT_EQ(p.next->id, p.rows.back().measurement.id);
      const std::string text = EncodeUnitCursor(*p.next, q);
      q.after = DecodeUnitCursor(text, q);
      EXPECT_TRUE(q.after) << text;
      if (!q.after) return all;
    }
    ADD_FAILURE() << "the pages did not end";
    return all;
  }

  testing::TempDir dir_{"epsqc_units"};
  std::unique_ptr<Store> store_;
};

// The same search on PostgreSQL, in a database whose default collation is ICU's en-US (where
// "a" < "B" < "b"): serial prefixes and orders must still be bytewise, as on SQLite, since the
// schema gives every text column COLLATE "C".
class UnitsSearchOn : public UnitsSearch, public ::testing::WithParamInterface<std::string> {
 protected:
  std::string Locator() override {
    if (GetParam() == "sqlite") return UnitsSearch::Locator();
    const testing::PostgresAddress& server = testing::TestPostgres();
    name_ = "epsqc_units_" + std::to_string(::getpid()) + "_" +
            std::to_string(std::random_device{}() % 1000000);
    Database(server.Uri("postgres"))
        .Execute("CREATE DATABASE " + name_ +
                 " TEMPLATE template0 LOCALE_PROVIDER icu ICU_LOCALE 'en-US' LOCALE 'C'");
    return server.Uri(name_);
  }
  void TearDown() override {
    UnitsSearch::TearDown();
    if (!name_.empty()) {
      Database(testing::TestPostgres().Uri("postgres"))
          .Execute("DROP DATABASE IF EXISTS " + name_ + " WITH (FORCE)");
    }
  }
  std::string name_;
};

INSTANTIATE_TEST_SUITE_P(Storage, UnitsSearchOn, ::testing::Values("sqlite", "postgres"),
                         [](const auto& info) { return info.param; });

// The rows a query should return, newest first by (measured_at, id): read off the stored list.
std::vector<StoredUnit> Expected(const std::vector<StoredUnit>& stored, const UnitQuery& q) {
  std::vector<StoredUnit> out;
  for (const StoredUnit& u : stored) {
    if (u.serial.rfind(q.serial_prefix, 0) != 0) continue;
    if (q.line && u.line != *q.line) continue;
    if (q.station && u.station != *q.station) continue;
    if (q.test && u.test != *q.test) continue;
    if (q.verdict && u.verdict != *q.verdict) continue;
    if (q.from && u.measured_ms < q.from->time_since_epoch().count()) continue;
    if (q.to && u.measured_ms >= q.to->time_since_epoch().count()) continue;
    if (q.profile && u.profile != *q.profile) continue;
    if (q.profile_version && u.profile_version != *q.profile_version) continue;
    out.push_back(u);
  }
  std::sort(out.begin(), out.end(), [](const StoredUnit& a, const StoredUnit& b) {
    return std::tie(a.measured_ms, a.id) > std::tie(b.measured_ms, b.id);
  });
  return out;
}

// The attempt of each stored row: its rank among its serial's rows of that test by id.
std::map<std::int64_t, int> Attempts(const std::vector<StoredUnit>& stored) {
  std::map<std::pair<std::string, std::string>, int> count;
  std::map<std::int64_t, int> out;
  std::vector<StoredUnit> by_id = stored;
  std::sort(by_id.begin(), by_id.end(),
            [](const StoredUnit& a, const StoredUnit& b) { return a.id < b.id; });
  for (const StoredUnit& u : by_id) out[u.id] = ++count[{u.serial, u.test}];
  return out;
}

std::vector<std::int64_t> Ids(const std::vector<UnitRow>& rows) {
  std::vector<std::int64_t> ids;
  for (const UnitRow& r : rows) ids.push_back(r.measurement.id);
  return ids;
}

std::vector<std::int64_t> Ids(const std::vector<StoredUnit>& units) {
  std::vector<std::int64_t> ids;
  for (const StoredUnit& u : units) ids.push_back(u.id);
  return ids;
}

std::string Describe(const UnitQuery& q) {
  std::string d = "prefix '" + q.serial_prefix + "'";
  if (q.line) d += " line " + *q.line;
  if (q.station) d += " station " + *q.station;
  if (q.test) d += " test " + *q.test;
  if (q.verdict) d += " verdict " + std::string(VerdictName(*q.verdict));
  if (q.from) d += " from " + std::to_string(q.from->time_since_epoch().count());
  if (q.to) d += " to " + std::to_string(q.to->time_since_epoch().count());
  if (q.profile) d += " profile " + *q.profile;
  if (q.profile_version) d += " v" + std::to_string(*q.profile_version);
  return d;
}

// ---------------------------------------------------------------------------------------------

// 400 seeded units on two lines, four stations, two tests, two profiles (three versions), a
// third of the times shared with another row, retests of failed units; each filter alone and
// in pairs, paged 7 rows at a time, must give exactly the rows a plain reading of the list
// gives, in order, with their attempt and texts.
TEST_P(UnitsSearchOn, EveryFilterAndPairOfFiltersFindsExactlyTheMatchingRowsInOrder) {
  const std::vector<std::int64_t> paper = Profile("sp-eps-paper", 2);
  const std::vector<std::int64_t> heavy = Profile("sp-eps-heavy", 1);
  const std::vector<std::string> stations = {"L1-EOL-01", "L1-EOL-02", "L2-EOL-01", "L2-EOL-02"};
  std::mt19937_64 rng(20261214);
  std::vector<StoredUnit> stored;
  std::int64_t at = kUnitsDayMs;
  for (int u = 0; u < 400; ++u) {
    const std::string serial = "EPS-" + std::to_string(100 + u % 170);  // some serials twice
    const std::string& station = stations[rng() % stations.size()];
    const bool is_heavy = rng() % 5 == 0;
    const int version = is_heavy ? 1 : 1 + static_cast<int>(rng() % 2);
    const std::int64_t version_id = is_heavy ? heavy[0] : paper[version - 1];
    const std::uint64_t roll = rng() % 100;
    const Verdict verdict = roll < 75   ? Verdict::kPass
                            : roll < 93 ? Verdict::kFail
                                        : Verdict::kInvalid;
    if (rng() % 3 != 0) at += 1000 * static_cast<std::int64_t>(1 + rng() % 90);  // else: same time
    const std::string test = rng() % 2 ? "pulse" : "chirp";
    stored.push_back(Record(serial, station, test, version_id,
                            is_heavy ? "sp-eps-heavy" : "sp-eps-paper", version, at, verdict));
    if (verdict == Verdict::kFail && rng() % 2) {  // the retest, a minute later
      stored.push_back(Record(serial, station, test, version_id,
                              is_heavy ? "sp-eps-heavy" : "sp-eps-paper", version, at + 60000,
                              Verdict::kPass));
    }
  }
  const std::map<std::int64_t, int> attempts = Attempts(stored);
  const std::int64_t mid = stored[stored.size() / 3].measured_ms;
  const std::int64_t late = stored[2 * stored.size() / 3].measured_ms;

  std::vector<UnitQuery> single(13);
  single[1].serial_prefix = "EPS-1";
  single[2].serial_prefix = "EPS-12";
  single[3].line = "L2";
  single[4].station = "L1-EOL-02";
  single[5].test = "chirp";
  single[6].verdict = Verdict::kFail;
  single[7].verdict = Verdict::kInvalid;
  single[8].from = UnitsAt(mid);
  single[9].to = UnitsAt(late);
  single[10].profile = "sp-eps-heavy";
  single[11].profile = "sp-eps-paper";
  single[11].profile_version = 2;
  single[12].from = UnitsAt(mid);
  single[12].to = UnitsAt(late);
  // Each filter alone, then every pair of two (the second's filters laid over the first's).
  std::vector<UnitQuery> queries = single;
  const auto overlay = [](UnitQuery a, const UnitQuery& b) {
    if (!b.serial_prefix.empty()) a.serial_prefix = b.serial_prefix;
    if (b.line) a.line = b.line;
    if (b.station) a.station = b.station;
    if (b.test) a.test = b.test;
    if (b.verdict) a.verdict = b.verdict;
    if (b.from) a.from = b.from;
    if (b.to) a.to = b.to;
    if (b.profile) a.profile = b.profile;
    if (b.profile_version) a.profile_version = b.profile_version;
    return a;
  };
  for (std::size_t i = 1; i < single.size(); ++i) {
    for (std::size_t j = i + 1; j < single.size(); ++j) {
      queries.push_back(overlay(single[i], single[j]));
    }
  }
  // A query matching nothing, and one whose profile version does not exist.
  UnitQuery none;
  none.station = "L9-EOL-01";
  queries.push_back(none);
  UnitQuery no_version;
  no_version.profile = "sp-eps-paper";
  no_version.profile_version = 7;
  queries.push_back(no_version);

  std::size_t nonempty = 0;
  for (const UnitQuery& q : queries) {
    const std::vector<StoredUnit> want = Expected(stored, q);
    const std::vector<UnitRow> got = AllPages(q, 7);
    ASSERT_EQ(Ids(got), Ids(want)) << Describe(q);
    nonempty += want.empty() ? 0 : 1;
    for (std::size_t k = 0; k < got.size(); ++k) {
      const UnitRow& row = got[k];
      const StoredUnit& u = want[k];
      EXPECT_EQ(row.measurement.serial, u.serial);
      EXPECT_EQ(row.measurement.station, u.station);
      EXPECT_EQ(row.measurement.line, u.line);
      EXPECT_EQ(row.measurement.test, u.test);
      EXPECT_EQ(row.measurement.profile, u.profile);
      EXPECT_EQ(row.measurement.profile_version, u.profile_version);
      EXPECT_EQ(row.measurement.measured_at, UnitsAt(u.measured_ms));
      EXPECT_EQ(row.measurement.verdict, u.verdict);
      EXPECT_EQ(row.attempt, attempts.at(u.id)) << u.serial << " " << u.test;
      EXPECT_EQ(row.message, u.message);
      EXPECT_EQ(row.top_violation, u.top_violation);
      EXPECT_EQ(row.probable_cause, u.probable_cause);
    }
  }
  // The filters were not all vacuous: most queries found rows, and some were retests.
  EXPECT_GT(nonempty, queries.size() * 3 / 4);
  EXPECT_TRUE(std::any_of(attempts.begin(), attempts.end(), [](auto& a) { return a.second > 1; }));
}

TEST_P(UnitsSearchOn, TheSerialPrefixIsCaseSensitiveAndItsWildcardCharactersAreLiteral) {
  const std::int64_t v = Profile("sp-eps-paper", 1)[0];
  std::vector<std::string> serials = {
      "A%B", "A_B", "A*B", "AxB", "a%b", "A%", "A", "AB", "A[B", "A?B", "A\\B", "B",
      // The ends of UTF-8 ranges: U+00BF, U+D7FF (after it come the surrogates, never stored),
      // U+10FFFF (the last code point: the end carries over).
      "A\u00bf", "A\u00bf\u0001", "A\u00c0", "\ud7ff", "\ue000", "A\U0010FFFF", "A\U0010FFFF\u0001",
      "\U0010FFFF", "\U0010FFFF\U0010FFFF"};
  // Bytes that are no UTF-8: SQLite keeps any bytes; PostgreSQL refuses them (the API hands it
  // only parsed JSON text, which is UTF-8).
  if (GetParam() == "sqlite") {
    for (const char* bytes : {"A\xff", "A\xff\x01", "A\xff\xff", "\xff\xff", "\xff", "\xfe\xff"}) {
      serials.emplace_back(bytes);
    }
  }
  std::vector<StoredUnit> stored;
  for (std::size_t i = 0; i < serials.size(); ++i) {
    stored.push_back(Record(serials[i], "L1-EOL-01", "pulse", v, "sp-eps-paper", 1,
                            kUnitsDayMs + static_cast<std::int64_t>(i), Verdict::kPass));
  }
  std::map<std::string, std::set<std::string>> cases = {
      {"A%", {"A%B", "A%"}},
      {"A_", {"A_B"}},
      {"A*", {"A*B"}},
      {"A[", {"A[B"}},
      {"A?", {"A?B"}},
      {"A\\", {"A\\B"}},
      {"a", {"a%b"}},
      {"%", {}},
      {"_", {}},
      {"*", {}},
      {"A%B", {"A%B"}},
      {"A%BC", {}},
      {"A\u00bf", {"A\u00bf", "A\u00bf\u0001"}},
      {"\ud7ff", {"\ud7ff"}},
      {"A\U0010FFFF", {"A\U0010FFFF", "A\U0010FFFF\u0001"}},   // the end carries into 'B'
      {"\U0010FFFF", {"\U0010FFFF", "\U0010FFFF\U0010FFFF"}},  // no end at all
  };
  if (GetParam() == "sqlite") {
    cases["A\xff"] = {"A\xff", "A\xff\x01", "A\xff\xff"};  // the range's end carries into 'B'
    cases["\xff"] = {"\xff\xff", "\xff"};                  // no end at all
    cases["\xfe"] = {"\xfe\xff"};
  } else {
    cases["A\xff"] = {};  // not UTF-8: nothing begins with it, and no error
  }
  for (const auto& [prefix, want] : cases) {
    UnitQuery q;
    q.serial_prefix = prefix;
    std::set<std::string> got;
    for (const UnitRow& r : AllPages(q, 2)) got.insert(r.measurement.serial);
    EXPECT_EQ(got, want) << "prefix '" << prefix << "'";
  }
  UnitQuery all;
  EXPECT_EQ(AllPages(all, 500).size(), serials.size());
}

TEST_P(UnitsSearchOn, PagesOfRowsThatShareOneTimeReturnEveryRowOnceNewestFirst) {
  const std::int64_t v = Profile("sp-eps-paper", 1)[0];
  std::vector<StoredUnit> stored;
  // 60 rows at one instant between 20 before and 20 after it, stored out of time order.
  for (int i = 0; i < 100; ++i) {
    const std::int64_t at = i % 5 == 0   ? kUnitsDayMs - 1 - i
                            : i % 5 == 1 ? kUnitsDayMs + 1 + i
                                         : kUnitsDayMs;
    stored.push_back(Record("EPS-" + std::to_string(i), "L1-EOL-01", "pulse", v, "sp-eps-paper", 1,
                            at, i % 7 == 0 ? Verdict::kFail : Verdict::kPass));
  }
  const std::vector<StoredUnit> want = Expected(stored, UnitQuery{});
  for (std::size_t limit : {1u, 3u, 7u, 60u, 99u, 100u, 101u}) {
    int pages = 0;
    const std::vector<std::int64_t> got = Ids(AllPages(UnitQuery{}, limit, &pages));
    EXPECT_EQ(got, Ids(want)) << "limit " << limit;
    EXPECT_EQ(std::set<std::int64_t>(got.begin(), got.end()).size(), got.size()) << "duplicates";
    // ceil(rows / limit): a last page that is exactly full says there is no next one.
    EXPECT_EQ(pages, static_cast<int>((want.size() + limit - 1) / limit)) << "limit " << limit;
  }
  // The same through the station's index and with a verdict.
  UnitQuery station;
  station.station = "L1-EOL-01";
  station.verdict = Verdict::kPass;
  EXPECT_EQ(Ids(AllPages(station, 4)), Ids(Expected(stored, station)));
}

TEST_P(UnitsSearchOn, ACursorOutlivesRowsStoredAfterItWithoutRepeatingOrSkipping) {
  const std::int64_t v = Profile("sp-eps-paper", 1)[0];
  std::vector<StoredUnit> stored;
  for (int i = 0; i < 30; ++i) {
    stored.push_back(Record("EPS-" + std::to_string(i), "L1-EOL-01", "pulse", v, "sp-eps-paper", 1,
                            kUnitsDayMs + 1000 * (i / 3), Verdict::kPass));
  }
  UnitQuery q;
  q.limit = 10;
  const UnitPage first = store().SearchUnits(q);
  ASSERT_EQ(first.rows.size(), 10u);
  ASSERT_TRUE(first.next);
  const std::int64_t cursor_ms = first.next->measured_at.time_since_epoch().count();
  // New rows: newer than all, at the cursor's own instant (a higher id: before the cursor in
  // the order, so not on the next pages), and older than the cursor (after it: on them once).
  const StoredUnit newer = Record("EPS-NEW", "L1-EOL-01", "pulse", v, "sp-eps-paper", 1,
                                  kUnitsDayMs + 99000, Verdict::kPass);
  const StoredUnit same =
      Record("EPS-SAME", "L1-EOL-01", "pulse", v, "sp-eps-paper", 1, cursor_ms, Verdict::kPass);
  const StoredUnit older = Record("EPS-OLD", "L1-EOL-01", "pulse", v, "sp-eps-paper", 1,
                                  kUnitsDayMs + 500, Verdict::kFail);

  const std::vector<std::int64_t> first_ids = Ids(first.rows);
  std::vector<std::int64_t> rest;
  q.after = DecodeUnitCursor(EncodeUnitCursor(*first.next, q), q);
  ASSERT_TRUE(q.after);
  for (;;) {
    const UnitPage p = store().SearchUnits(q);
    for (const UnitRow& r : p.rows) rest.push_back(r.measurement.id);
    if (!p.next) break;
    q.after = p.next;
  }
  std::vector<StoredUnit> before = stored;
  before.push_back(older);
  std::vector<std::int64_t> want;
  for (const StoredUnit& u : Expected(before, UnitQuery{})) {
    if (std::find(first_ids.begin(), first_ids.end(), u.id) == first_ids.end()) {
      want.push_back(u.id);
    }
  }
  EXPECT_EQ(rest, want);
  EXPECT_EQ(std::count(rest.begin(), rest.end(), older.id), 1);
  EXPECT_EQ(std::count(rest.begin(), rest.end(), newer.id), 0);
  EXPECT_EQ(std::count(rest.begin(), rest.end(), same.id), 0);
  for (std::int64_t id : first_ids) EXPECT_EQ(std::count(rest.begin(), rest.end(), id), 0);
}

TEST_P(UnitsSearchOn, ACursorThatWasGarbledEditedOrMadeForOtherFiltersIsRefused) {
  UnitQuery q;
  q.station = "L1-EOL-01";
  q.verdict = Verdict::kFail;
  const UnitCursor c{UnitsAt(kUnitsDayMs + 123), 4567};
  const std::string text = EncodeUnitCursor(c, q);
  EXPECT_EQ(text.size(), 32u);
  const auto back = DecodeUnitCursor(text, q);
  ASSERT_TRUE(back);
  EXPECT_EQ(back->measured_at, c.measured_at);
  EXPECT_EQ(back->id, c.id);
  // The limit is no filter: the same cursor serves another page size.
  UnitQuery bigger = q;
  bigger.limit = 500;
  EXPECT_TRUE(DecodeUnitCursor(text, bigger));
  // Every edit of one character, to every other character of the alphabet.
  const std::string alphabet = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789-_";
  int edits = 0;
  for (std::size_t i = 0; i < text.size(); ++i) {
    for (char ch : alphabet) {
      if (ch == text[i]) continue;
      std::string edited = text;
      edited[i] = ch;
      EXPECT_FALSE(DecodeUnitCursor(edited, q)) << edited;
      ++edits;
    }
  }
  EXPECT_EQ(edits, 32 * 63);
  for (const std::string& bad :
       {std::string(), text.substr(1), text + "A", std::string(32, '='), text.substr(0, 31) + "+",
        text.substr(0, 31) + "/", std::string(32, '\0'), std::string("not a cursor at all, no")}) {
    EXPECT_FALSE(DecodeUnitCursor(bad, q)) << bad;
  }
  // Another search: each filter changed alone.
  std::vector<UnitQuery> others(9, q);
  others[0].station = "L1-EOL-02";
  others[1].verdict = Verdict::kPass;
  others[2].serial_prefix = "E";
  others[3].line = "L1";
  others[4].test = "pulse";
  others[5].from = UnitsAt(0);
  others[6].to = UnitsAt(kUnitsDayMs);
  others[7].profile = "sp-eps-paper";
  others[8].station.reset();
  for (const UnitQuery& other : others)
    EXPECT_FALSE(DecodeUnitCursor(text, other)) << Describe(other);
  // A cursor with id 0 is never written by a page, and is refused even with its check right.
  EXPECT_FALSE(DecodeUnitCursor(EncodeUnitCursor(UnitCursor{c.measured_at, 0}, q), q));
  // The extremes of the time round-trip.
  for (std::int64_t ms : {std::numeric_limits<std::int64_t>::min(), std::int64_t{-1},
                          std::int64_t{0}, std::numeric_limits<std::int64_t>::max()}) {
    const auto r = DecodeUnitCursor(EncodeUnitCursor(UnitCursor{UnitsAt(ms), 1}, q), q);
    ASSERT_TRUE(r);
    EXPECT_EQ(r->measured_at, UnitsAt(ms));
  }
}

TEST_P(UnitsSearchOn, ALimitOutOfRangeOrAVersionWithoutItsProfileIsRefused) {
  UnitQuery q;
  q.limit = 0;
  EXPECT_THROW(store().SearchUnits(q), Error);
  q.limit = kMaxUnitPageRows + 1;
  EXPECT_THROW(store().SearchUnits(q), Error);
  q.limit = kMaxUnitPageRows;
  EXPECT_NO_THROW(store().SearchUnits(q));
  q.profile_version = 1;
  EXPECT_THROW(store().SearchUnits(q), Error);
}

// What SQLite plans for each filter: the leading filter's index, read in order (no sort of
// the page's candidates) except for the serial prefix's range; the verdict from the covering
// index, never from the result's row. The one top-level sort is of the page's own rows.
TEST_F(UnitsSearch, EachFilterLeadsByItsIndexAndOnlyTheSerialPrefixSorts) {
  Profile("sp-eps-paper", 2);
  struct Case {
    UnitQuery q;
    std::string index;
  };
  std::vector<Case> cases(9);
  cases[0].index = "measurements_by_time";
  cases[1].q.serial_prefix = "EPS-1";
  cases[1].q.station = "L1-EOL-01";
  cases[1].index = "measurements_by_serial_time";
  cases[2].q.station = "L1-EOL-01";
  cases[2].q.line = "L1";
  cases[2].q.test = "pulse";
  cases[2].q.profile = "sp-eps-paper";
  cases[2].q.profile_version = 2;
  cases[2].index = "measurements_by_station_time";
  cases[3].q.profile = "sp-eps-paper";
  cases[3].q.profile_version = 2;
  cases[3].q.line = "L1";
  cases[3].index = "measurements_by_version_time";
  cases[4].q.line = "L2";
  cases[4].q.test = "chirp";
  cases[4].index = "measurements_by_line_time";
  cases[5].q.test = "chirp";
  cases[5].q.profile = "sp-eps-paper";
  cases[5].index = "measurements_by_test_time";
  cases[6].q.verdict = Verdict::kInvalid;
  cases[6].index = "measurements_by_time";
  cases[7].q.from = UnitsAt(kUnitsDayMs);
  cases[7].q.to = UnitsAt(kUnitsDayMs + 3600000);
  cases[7].q.station = "L1-EOL-02";
  cases[7].q.verdict = Verdict::kFail;
  cases[7].index = "measurements_by_station_time";
  cases[8].q.after = UnitCursor{UnitsAt(kUnitsDayMs), 77};
  cases[8].index = "measurements_by_time";
  for (const Case& c : cases) {
    const std::vector<std::string> plan = store().ExplainUnitSearch(c.q);
    std::string text;
    for (const std::string& line : plan) text += line + "\n";
    const bool sorted_page = c.index == "measurements_by_serial_time";
    // The page's steps are indented under its co-routine; the top-level lines are the lookups
    // of its rows and their one sort.
    bool leads = false, inner_sort = false, verdict_row = false;
    for (const std::string& line : plan) {
      const bool nested = line.rfind("  ", 0) == 0;
      const auto at = line.find("INDEX " + c.index);
      const auto after = at + 6 + c.index.size();
      if (nested && line.find(" m USING ") != std::string::npos && at != std::string::npos &&
          (after == line.size() || line[after] == ' ')) {
        leads = true;
      }
      if (nested && line.find("TEMP B-TREE") != std::string::npos) inner_sort = true;
      if (line.find("rv USING") != std::string::npos &&
          line.find("COVERING INDEX results_by_measurement_verdict") == std::string::npos) {
        verdict_row = true;
      }
    }
    EXPECT_TRUE(leads) << Describe(c.q) << "\n" << text;
    EXPECT_EQ(inner_sort, sorted_page) << Describe(c.q) << "\n" << text;
    EXPECT_FALSE(verdict_row) << text;
    if (c.q.verdict) {
      EXPECT_NE(text.find("COVERING INDEX results_by_measurement_verdict"), std::string::npos)
          << text;
    }
    EXPECT_NE(text.find("measurements_by_serial_test"), std::string::npos) << "attempt: " << text;
  }
}

// A database written by an epsqc of schema version 2 (before the search's indexes) opens,
// gains them, and its rows are found with their attempts.
TEST_F(UnitsSearch, AVersion2DatabaseIsMigratedAndItsRowsAreFound) {
  const std::string path = (dir_ / "v2.db").string();
  {
    Database db(path);
    for (int version = 0; version < 2; ++version) {
      db.Execute(Expanded(Migrations()[version], Backend::kSqlite));
      db.Execute("PRAGMA user_version = " + std::to_string(version + 1));
    }
    db.Execute(
        "INSERT INTO profiles (id, name, created_at_ms) VALUES (1, 'sp-eps-paper', 0);"
        "INSERT INTO profile_versions (id, profile_id, version, model, tests, bands, author, "
        "comment, created_at_ms) VALUES (1, 1, 1, '{}', '{}', '{}', 'alice', 'v1', 0);");
    Statement m(db,
                "INSERT INTO measurements (id, serial, station, line, test, profile_version_id, "
                "measured_at_ms, received_at_ms, metadata, num_samples) "
                "VALUES (?1, ?2, 'L1-EOL-01', 'L1', 'pulse', 1, ?3, ?3, '[]', 0)");
    Statement r(db,
                "INSERT INTO results (measurement_id, verdict, metrics, violations, response, "
                "decided_at_ms) VALUES (?1, ?2, '{}', '[]', '{\"message\": \"old\"}', 0)");
    for (int i = 1; i <= 3; ++i) {
      m.BindInt(1, i)
          .BindText(2, i < 3 ? "EPS-OLD" : "EPS-OTHER")
          .BindInt(3, kUnitsDayMs + i)
          .Run();
      m.Reset();
      r.BindInt(1, i).BindText(2, i == 1 ? "fail" : "pass").Run();
      r.Reset();
    }
    ASSERT_EQ(SchemaVersion(db), 2);
  }
  Store migrated(path);
  EXPECT_EQ(SchemaVersion(migrated.database()), LatestSchemaVersion());
  EXPECT_GE(LatestSchemaVersion(), 3);
  for (const char* index :
       {"measurements_by_station_time", "measurements_by_test_time", "measurements_by_version_time",
        "measurements_by_serial_time", "results_by_measurement_verdict"}) {
    Statement s(migrated.database(),
                "SELECT count(*) FROM sqlite_schema WHERE type = 'index' AND name = ?1");
    s.BindText(1, index).Step();
    EXPECT_EQ(s.ColumnInt(0), 1) << index;
  }
  UnitQuery q;
  q.serial_prefix = "EPS-OLD";
  const UnitPage page = migrated.SearchUnits(q);
  ASSERT_EQ(page.rows.size(), 2u);
  EXPECT_FALSE(page.next);
  EXPECT_EQ(page.rows[0].measurement.id, 2);
  EXPECT_EQ(page.rows[0].attempt, 2);
  EXPECT_EQ(page.rows[0].measurement.verdict, Verdict::kPass);
  EXPECT_EQ(page.rows[0].message, "old");
  EXPECT_EQ(page.rows[1].attempt, 1);
  EXPECT_EQ(page.rows[1].measurement.verdict, Verdict::kFail);
  q = UnitQuery{};
  q.verdict = Verdict::kFail;
  EXPECT_EQ(Ids(migrated.SearchUnits(q).rows), (std::vector<std::int64_t>{1}));
}

}  // namespace
}  // namespace epsqc::db
