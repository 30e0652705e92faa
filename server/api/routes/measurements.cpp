// Station submissions and the measurements stored from them.
//
//   POST /api/v1/measurements         station+  check a unit's trace, store it, answer the verdict
//   GET  /api/v1/measurements         viewer+   list, newest first (serial, line, station, test,
//                                               profile, from, to, limit, order=asc)
//   GET  /api/v1/measurements/{id}    viewer+   one measurement with its result (?trace=1: samples)
//   GET  /api/v1/measurements/{id}/envelope
//                                     viewer+   the trace against its benchmark and envelope,
//                                               sample by sample, as its verdict judged it
//   GET  /api/v1/units                viewer+   the units search: one page, newest first
//                                               (serial_prefix, line, station, test, verdict,
//                                               from, to, profile, profile_version, limit,
//                                               cursor)
//   GET  /api/v1/units/{serial}       viewer+   every test of one unit, retests counted

#include <algorithm>
#include <array>
#include <chrono>
#include <optional>
#include <string_view>

#include "core/common/error.hpp"
#include "core/common/format.hpp"
#include "core/common/text.hpp"
#include "core/eol/check.hpp"
#include "server/api/app.hpp"
#include "server/api/benchmark_cache.hpp"
#include "server/api/submission.hpp"
#include "server/api/unit_causes.hpp"

namespace epsqc::api {
namespace {

using nlohmann::json;

double Seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

// Whether a retried request carries the same unit and the same samples as the stored one.
bool SameMeasurement(const db::Measurement& stored, const Submission& s) {
  return stored.serial == s.serial && stored.test == s.test &&
         stored.trace.meta("profile") == s.trace.meta("profile") &&
         stored.trace.channel_names == s.trace.channel_names &&
         stored.trace.columns == s.trace.columns;
}

Response Repeat(Context& ctx, const db::Recorded& first, const Submission& s) {
  const auto stored = ctx.store().GetMeasurement(first.measurement_id);
  if (!stored || !SameMeasurement(*stored, s)) {
    throw ApiError(http::status::conflict, "idempotency_conflict",
                   "idempotency_key '" + *s.idempotency_key + "' of station '" + s.station +
                       "' was used for measurement " + std::to_string(first.measurement_id) +
                       " with a different serial, profile, test or trace; use a new key for a new "
                       "measurement",
                   "idempotency_key");
  }
  Response res = JsonResponse(ctx.request, http::status::ok, first.response);
  res.set(http::field::location, "/api/v1/measurements/" + std::to_string(first.measurement_id));
  return res;
}

// A unit's verdict over its plan and how it came about: {"verdict", "test_plan", "missing",
// "deciding_test", "first_pass", "retested", "tests": [{"test", "required", "attempts",
// "last_verdict", "last_measurement_id"}]}.
json UnitSummaryJson(const db::JudgedUnit& unit) {
  const UnitJudgement& j = unit.judgement;
  json tests = json::array();
  for (const UnitTestState& t : j.tests) {
    json row = {{"test", t.test}, {"required", t.required}, {"attempts", t.attempts}};
    row["last_verdict"] = t.last ? json(std::string(VerdictName(*t.last))) : json(nullptr);
    row["first_verdict"] = t.first ? json(std::string(VerdictName(*t.first))) : json(nullptr);
    row["last_measurement_id"] = t.last_index ? json(*t.last_index) : json(nullptr);
    tests.push_back(std::move(row));
  }
  return {{"verdict", std::string(UnitVerdictName(j.verdict))},
          {"test_plan", unit.plan},
          {"missing", j.missing},
          {"deciding_test", j.deciding_test ? json(*j.deciding_test) : json(nullptr)},
          {"first_pass", j.first_pass},
          {"retested", j.retested},
          {"tests", tests}};
}

Response Submit(Context& ctx) {
  Submission s = ParseSubmission(ctx.request);
  const db::Principal& who = *ctx.principal;
  if (who.role == db::Role::kStation && !who.station) {
    // Made before tokens had to be bound (an older database): it may not post at all.
    throw ApiError(http::status::forbidden, "unbound_station_token",
                   "this station token is bound to no station; create one with --station and "
                   "revoke this one",
                   "Authorization");
  }
  if (who.role == db::Role::kStation && *who.station != s.station) {
    throw ApiError(http::status::forbidden, "wrong_station",
                   "the token of station '" + *who.station + "' may not submit for station '" +
                       s.station + "'",
                   "station");
  }
  if (s.measured_at) {
    // The shift a result counts in is the one its measured_at falls in (docs/shift-reports.md);
    // a time outside the window is a station clock to fix, not a unit to count.
    const auto past = std::chrono::milliseconds(
        static_cast<long long>(ctx.app.config().measured_at_past_seconds * 1000));
    const auto future = std::chrono::milliseconds(
        static_cast<long long>(ctx.app.config().measured_at_future_seconds * 1000));
    if (*s.measured_at < ctx.now - past || *s.measured_at > ctx.now + future) {
      throw ApiError(http::status::unprocessable_entity, "measured_at_out_of_window",
                     "measured_at: " + times::FormatIsoUtc(*s.measured_at) + " is not within " +
                         FormatNumber(ctx.app.config().measured_at_past_seconds / 3600, 4) +
                         " h before and " +
                         FormatNumber(ctx.app.config().measured_at_future_seconds, 4) +
                         " s after the time it was received, " + times::FormatIsoUtc(ctx.now) +
                         " (check the station's clock)",
                     "measured_at");
    }
  }
  db::Store& store = ctx.store();
  // A retry usually arrives after the first answer was stored: answer it before any work.
  if (s.idempotency_key) {
    if (auto first = store.FindByIdempotencyKey(s.station, *s.idempotency_key)) {
      return Repeat(ctx, *first, s);
    }
  }
  const auto summary = store.GetProfile(s.profile);
  if (!summary) {
    throw ApiError(http::status::not_found, "unknown_profile",
                   "no profile '" + s.profile + "' (GET /api/v1/profiles lists them)", "profile");
  }
  const auto active = store.ActiveVersion(s.profile);
  if (!active) {
    throw ApiError(http::status::conflict, "no_active_version",
                   "profile '" + s.profile + "' has no active version to check against", "profile");
  }
  const auto cached = ctx.app.benchmarks().Version(*active);
  if (!cached->profile.tests.contains(s.test)) {
    std::string tests;
    for (const auto& [name, spec] : cached->profile.tests)
      tests += (tests.empty() ? "" : ", ") + name;
    throw ApiError(http::status::not_found, "unknown_test",
                   "profile '" + s.profile + "' version " + std::to_string(active->version) +
                       " has no test '" + s.test + "' (its tests: " + tests + ")",
                   "test");
  }
  // The trace must be sampled on the test's grid (rate, span, count) before anything is
  // simulated or cached for it: 422 grid_mismatch naming what differs.
  CheckTestGrid(cached->profile.Test(s.test), s.trace.channel("t"), "measurement");
  // The benchmark of this version, test and sample grid is simulated once and shared.
  const auto benchmark =
      ctx.app.benchmarks().Prepared(*cached, s.test, s.trace.channel("t"), ctx.deadline);
  // A failed unit also gets its probable causes, within the configured budget (~1 s, one
  // thread: the daemon checks units in parallel). This route is `heavy`: the server runs it on
  // its worker pool with a bounded queue, so the search never holds an I/O thread.
  CheckOptions options;
  options.cause_budget_seconds = ctx.app.config().cause_budget_seconds;
  options.probable_causes = options.cause_budget_seconds > 0;
  const CheckResult check = CheckUnit(cached->profile, s.trace, *benchmark, "measurement", options);
  if (check.causes_searched) {
    ctx.app.metrics().ObserveCauseSearch(check.cause_search.seconds, check.cause_search.partial);
  }

  db::Measurement m;
  m.serial = s.serial;
  m.station = s.station;
  m.line = s.line;
  m.test = s.test;
  m.profile_version_id = active->id;
  m.received_at = ctx.now;
  m.measured_at = s.measured_at.value_or(ctx.now);
  m.idempotency_key = s.idempotency_key;
  m.trace = std::move(s.trace);
  db::Result result;
  result.verdict = check.verdict;
  result.metrics = check.metrics;
  const json check_json = CheckResultToJson(check);
  result.violations = check_json["violations"];
  result.decided_at = ctx.now;
  // The unit's probable causes from all its tests' traces, when this result completes the plan
  // of a failed unit (stored with the unit; the result keeps its own).
  if (options.probable_causes) {
    if (auto unit = SearchUnitCauses(store, ctx.app.benchmarks(), *cached, m.serial, m.test,
                                     check.verdict, m.measured_at, m.trace,
                                     options.cause_budget_seconds, ctx.deadline)) {
      result.unit_probable_causes = std::move(unit->probable_causes);
      result.unit_cause_search = std::move(unit->search);
    }
  }

  const auto t0 = std::chrono::steady_clock::now();
  const db::Recorded rec = store.RecordMeasurement(m, result, [&](std::int64_t id) {
    const int attempt = store.CountAttempts(m.serial, m.test);
    json r = check_json;
    r["id"] = id;
    r["serial"] = m.serial;
    r["station"] = m.station;
    r["line"] = m.line;
    r["profile"] = active->profile_name;
    r["profile_version"] = active->version;
    r["measured_at"] = times::FormatIsoUtc(m.measured_at);
    r["received_at"] = times::FormatIsoUtc(m.received_at);
    r["attempt"] = attempt;
    r["retest"] = attempt > 1;
    // The unit with this result (core/eol/unit_verdict.hpp): what the line ships or rejects.
    if (const auto unit = store.JudgePending(m.serial, id, result.verdict)) {
      r["unit"] = UnitSummaryJson(*unit);
    }
    return r;
  });
  ctx.app.metrics().ObserveDatabase("record_measurement", Seconds(t0));
  if (rec.repeated) {
    // A concurrent retry committed first: answer as a repeat.
    s.trace = m.trace;
    return Repeat(ctx, rec, s);
  }
  ctx.app.metrics().CountVerdict(check.verdict);
  if (rec.unit && rec.unit->judgement.missing.empty()) {
    ctx.app.metrics().CountUnitVerdict(rec.unit->judgement.verdict);
  }
  Response res = JsonResponse(ctx.request, http::status::created, rec.response);
  res.set(http::field::location, "/api/v1/measurements/" + std::to_string(rec.measurement_id));
  return res;
}

json RowJson(const db::MeasurementRow& row) {
  return {{"id", row.id},
          {"serial", row.serial},
          {"station", row.station},
          {"line", row.line},
          {"test", row.test},
          {"profile", row.profile},
          {"profile_version", row.profile_version},
          {"measured_at", times::FormatIsoUtc(row.measured_at)},
          {"verdict", std::string(db::VerdictName(row.verdict))}};
}

db::Time QueryTime(const Context& ctx, const std::string& name) {
  const auto t = times::ParseIsoTime(ctx.query.at(name));
  if (!t) {
    throw ApiError(http::status::bad_request, "bad_parameter",
                   "'" + ctx.query.at(name) + "' is not an ISO-8601 time with a zone", name);
  }
  return *t;
}

Response List(Context& ctx) {
  db::MeasurementQuery q;
  for (const char* key : {"serial", "line", "station", "test", "profile"}) {
    if (!ctx.query.contains(key)) continue;
    const std::string& v = ctx.query.at(key);
    if (std::string(key) == "serial") q.serials = {v};
    if (std::string(key) == "line") q.line = v;
    if (std::string(key) == "station") q.station = v;
    if (std::string(key) == "test") q.test = v;
    if (std::string(key) == "profile") q.profile = v;
  }
  if (ctx.query.contains("from")) q.from = QueryTime(ctx, "from");
  if (ctx.query.contains("to")) q.to = QueryTime(ctx, "to");
  q.limit = 1000;
  // Newest first by default (what a person looking at a line wants); order=asc for a replay.
  q.newest_first = !(ctx.query.contains("order") && ctx.query.at("order") == "asc");
  if (ctx.query.contains("limit")) {
    q.limit = static_cast<std::size_t>(
        std::min<std::int64_t>(ParseId(ctx.query.at("limit"), "limit"), 100000));
  }
  json items = json::array();
  for (const auto& row : ctx.store().ListMeasurements(q)) items.push_back(RowJson(row));
  return JsonResponse(ctx.request, http::status::ok,
                      {{"measurements", items}, {"count", items.size()}, {"limit", q.limit}});
}

// ---------------------------------------------------------------------------------------------
// The units search

// Its query parameters. Any other is refused: a misspelt filter ("serial=" for
// "serial_prefix=") would otherwise widen the search without a word.
constexpr std::array<std::string_view, 12> kUnitSearchParameters = {
    "serial_prefix", "line", "station", "test",  "verdict", "unit_verdict", "from",
    "to",            "profile", "profile_version", "limit", "cursor"};

constexpr std::size_t kDefaultUnitPageRows = 50;

[[noreturn]] void BadUnitSearch(const std::string& field, const std::string& message) {
  throw ApiError(http::status::bad_request, "bad_parameter", field + ": " + message, field);
}

// A set parameter (an empty value is not set: what an empty form field sends).
std::optional<std::string> UnitSearchParameter(const Context& ctx, const std::string& name) {
  const auto it = ctx.query.find(name);
  if (it == ctx.query.end() || it->second.empty()) return std::nullopt;
  return it->second;
}

// A filter on an identifier: what a submission may carry (at most 128 bytes, no control
// character), so that the search never does work for a value no unit can have.
std::optional<std::string> UnitSearchIdentifier(const Context& ctx, const std::string& name) {
  auto value = UnitSearchParameter(ctx, name);
  if (!value) return value;
  if (value->size() > 128) {
    BadUnitSearch(name,
                  "has " + std::to_string(value->size()) +
                      " bytes; serials, lines, stations, tests and profiles have at most 128");
  }
  if (const auto at = FindControlCharacter(*value); at != std::string::npos) {
    BadUnitSearch(name, ControlCharacterProblem(*value, at));
  }
  return value;
}

// An integer parameter in [1, max].
std::optional<std::int64_t> UnitSearchCount(const Context& ctx, const std::string& name,
                                            std::int64_t max) {
  const auto text = UnitSearchParameter(ctx, name);
  if (!text) return std::nullopt;
  const std::int64_t value = ParseId(*text, name);  // 400 naming it unless 1 .. 10^18
  if (value > max) {
    BadUnitSearch(name,
                  std::to_string(value) + " is above the most allowed, " + std::to_string(max));
  }
  return value;
}

// The query of GET /api/v1/units, every parameter checked: 400 naming the first bad one.
db::UnitQuery UnitSearchQuery(const Context& ctx) {
  for (const auto& [key, value] : ctx.query) {
    if (std::find(kUnitSearchParameters.begin(), kUnitSearchParameters.end(), key) ==
        kUnitSearchParameters.end()) {
      std::string known;
      for (std::string_view k : kUnitSearchParameters)
        known.append(known.empty() ? "" : ", ").append(k);
      BadUnitSearch(key.size() > 40 ? key.substr(0, 40) + "..." : key,
                    "is no parameter of the units search (they are: " + known + ")");
    }
  }
  db::UnitQuery q;
  q.serial_prefix = UnitSearchIdentifier(ctx, "serial_prefix").value_or("");
  q.line = UnitSearchIdentifier(ctx, "line");
  q.station = UnitSearchIdentifier(ctx, "station");
  q.test = UnitSearchIdentifier(ctx, "test");
  q.profile = UnitSearchIdentifier(ctx, "profile");
  if (const auto verdict = UnitSearchParameter(ctx, "verdict")) {
    q.verdict = ParseVerdict(*verdict);
    if (!q.verdict) BadUnitSearch("verdict", "must be pass, fail or invalid");
  }
  if (const auto unit_verdict = UnitSearchParameter(ctx, "unit_verdict")) {
    q.unit_verdict = ParseUnitVerdict(*unit_verdict);
    if (!q.unit_verdict) {
      BadUnitSearch("unit_verdict", "must be pass, fail, invalid or incomplete");
    }
  }
  if (UnitSearchParameter(ctx, "from")) q.from = QueryTime(ctx, "from");
  if (UnitSearchParameter(ctx, "to")) q.to = QueryTime(ctx, "to");
  if (q.from && q.to && *q.to <= *q.from) {
    BadUnitSearch("to", times::FormatIsoUtc(*q.to) + " is not after from, " +
                            times::FormatIsoUtc(*q.from) + " (measured_at is in [from, to))");
  }
  if (const auto version = UnitSearchCount(ctx, "profile_version", 1000000)) {
    if (!q.profile) {
      BadUnitSearch("profile_version", "needs profile (a version number is per profile)");
    }
    q.profile_version = static_cast<int>(*version);
  }
  q.limit = static_cast<std::size_t>(
      UnitSearchCount(ctx, "limit", static_cast<std::int64_t>(db::kMaxUnitPageRows))
          .value_or(static_cast<std::int64_t>(kDefaultUnitPageRows)));
  // Decoded last: the cursor's check covers the filters.
  if (const auto cursor = UnitSearchParameter(ctx, "cursor")) {
    q.after = db::DecodeUnitCursor(*cursor, q);
    if (!q.after) {
      BadUnitSearch("cursor",
                    "is not a cursor of this search (garbled, cut, or made for other filters); "
                    "start again without it");
    }
  }
  return q;
}

json UnitTextOrNull(const std::optional<std::string>& text) { return text ? json(*text) : json(); }

Response SearchUnits(Context& ctx) {
  const db::UnitQuery q = UnitSearchQuery(ctx);
  const auto t0 = std::chrono::steady_clock::now();
  const db::UnitPage page = ctx.store().SearchUnits(q);
  ctx.app.metrics().ObserveDatabase("search_units", Seconds(t0));
  json units = json::array();
  for (const db::UnitRow& row : page.rows) {
    json item = RowJson(row.measurement);
    item["attempt"] = row.attempt;
    item["retest"] = row.attempt > 1;
    item["message"] = UnitTextOrNull(row.message);
    item["top_violation"] = UnitTextOrNull(row.top_violation);
    item["probable_cause"] = UnitTextOrNull(row.probable_cause);
    // The unit's verdict over its plan, beside this result's.
    item["unit_verdict"] =
        row.unit_verdict ? json(std::string(UnitVerdictName(*row.unit_verdict))) : json(nullptr);
    units.push_back(std::move(item));
  }
  return JsonResponse(
      ctx.request, http::status::ok,
      {{"units", units},
       {"next_cursor", page.next ? json(db::EncodeUnitCursor(*page.next, q)) : json()},
       {"limit", q.limit}});
}

// ---------------------------------------------------------------------------------------------

Response Get(Context& ctx) {
  const std::int64_t id = ParseId(ctx.path.at("id"), "id");
  db::MeasurementQuery q;
  q.ids = {id};
  const auto rows = ctx.store().ListMeasurements(q);
  if (rows.empty()) {
    throw ApiError(http::status::not_found, "unknown_measurement",
                   "no measurement " + std::to_string(id), "id");
  }
  json out = RowJson(rows.front());
  const auto result = ctx.store().GetResult(id);
  out["result"] = result ? result->response : json(nullptr);
  if (ctx.query.contains("trace") && ctx.query.at("trace") != "0") {
    const auto m = ctx.store().GetMeasurement(id);
    json channels = json::object();
    for (std::size_t i = 0; i < m->trace.channel_names.size(); ++i) {
      channels[m->trace.channel_names[i]] = m->trace.columns[i];
    }
    out["channels"] = channels;
    out["units"] = "SI";
  }
  return JsonResponse(ctx.request, http::status::ok, out);
}

// The numbers one envelope answer may carry: t and, per channel, measured, bench, lower,
// upper, residual and at most one outside index per sample. 1.5 M numbers are ~30 MB of JSON;
// the paper's 10 s chirp at 1 kHz with its two channels is 130 k. A trace is bounded by its
// test's grid (CheckTestGrid at submission; kMaxSamplesPerTest), so one channel of the largest
// test a profile may define (200 001 samples) still fits; all of its channels may not.
constexpr std::size_t kMaxEnvelopeNumbers = 1'500'000;

// `channels=T_tb,theta_sw`: the selected channels, in the order given (empty: all compared).
std::vector<std::string> EnvelopeChannelsQuery(const Context& ctx,
                                               const std::vector<std::string>& compared) {
  std::vector<std::string> out;
  if (!ctx.query.contains("channels")) return out;
  const std::string& text = ctx.query.at("channels");
  std::size_t from = 0;
  while (from <= text.size()) {
    const std::size_t comma = std::min(text.find(',', from), text.size());
    const std::string name = text.substr(from, comma - from);
    from = comma + 1;
    if (name.empty()) continue;
    if (std::find(compared.begin(), compared.end(), name) == compared.end()) {
      std::string list;
      for (const std::string& c : compared) list += (list.empty() ? "" : ", ") + c;
      throw ApiError(
          http::status::unprocessable_entity, "unknown_channel",
          (name.size() > 32 ? "a channel name of " + std::to_string(name.size()) + " characters"
                            : "'" + name + "'") +
              " is not a compared channel of this measurement (it has: " + list + ")",
          "channels");
    }
    if (std::find(out.begin(), out.end(), name) == out.end()) out.push_back(name);
  }
  return out;
}

json EnvelopeBandJson(const EnvelopeBand& band) {
  json windows = json::array();
  for (const EnvelopeWindow& w : band.windows) {
    windows.push_back({{"from", w.from}, {"to", w.to}, {"abs", w.abs}, {"rel", w.rel}});
  }
  return {{"abs", band.abs}, {"rel", band.rel}, {"windows", windows}};
}

// The banded parameters as the stored result identified them, against their limits.
json EnvelopeParametersJson(const Benchmark& b, const db::Result& result) {
  json out = json::object();
  const json* stored =
      result.metrics.contains("parameters") && result.metrics["parameters"].is_object()
          ? &result.metrics["parameters"]
          : nullptr;
  for (const BenchmarkParameter& p : b.parameters) {
    json entry = stored && stored->contains(p.name) ? (*stored)[p.name] : json::object();
    entry["lower"] = p.lower;
    entry["upper"] = p.upper;
    entry["nominal"] = p.nominal;
    entry["unit"] = p.unit;
    if (entry.contains("value") && entry["value"].is_number()) {
      const double v = entry["value"].get<double>();
      entry["inside"] = v >= p.lower && v <= p.upper;
    } else {
      entry["value"] = nullptr;  // not identified: an invalid unit's check stops before it
      entry["inside"] = nullptr;
    }
    out[p.name] = entry;
  }
  return out;
}

Response Envelope(Context& ctx) {
  const std::int64_t id = ParseId(ctx.path.at("id"), "id");
  db::Store& store = ctx.store();
  const auto m = store.GetMeasurement(id);
  if (!m) {
    throw ApiError(http::status::not_found, "unknown_measurement",
                   "no measurement " + std::to_string(id), "id");
  }
  // Bound the answer before any work: its size follows from the stored trace alone.
  const std::vector<std::string> compared = ComparedChannels(m->trace);
  const std::vector<std::string> only = EnvelopeChannelsQuery(ctx, compared);
  const std::size_t shown = only.empty() ? compared.size() : only.size();
  const std::size_t n = m->trace.num_samples();
  const std::size_t numbers = n * (1 + 6 * shown);
  if (numbers > kMaxEnvelopeNumbers) {
    throw ApiError(http::status::unprocessable_entity, "envelope_too_large",
                   "the envelope of " + std::to_string(shown) + " channel(s) at " +
                       std::to_string(n) + " samples would be " + std::to_string(numbers) +
                       " numbers; at most " + std::to_string(kMaxEnvelopeNumbers) +
                       " are answered: select fewer with channels=NAME,...",
                   "channels");
  }
  const auto result = store.GetResult(id);
  if (!result) {
    throw ApiError(http::status::conflict, "no_result",
                   "measurement " + std::to_string(id) + " has no stored result to show", "id");
  }
  const auto version = store.GetVersion(m->profile_version_id);
  if (!version) {
    throw ApiError(http::status::conflict, "envelope_unavailable",
                   "the profile version measurement " + std::to_string(id) +
                       " was checked against (id " + std::to_string(m->profile_version_id) +
                       ") is not in the database",
                   "id");
  }
  const std::string source = "measurement " + std::to_string(id);
  const std::string of_version =
      " (profile '" + version->profile_name + "' version " + std::to_string(version->version) + ")";
  std::shared_ptr<const CachedVersion> cached;
  std::shared_ptr<const Benchmark> benchmark;
  EnvelopeView view;
  try {
    cached = ctx.app.benchmarks().Version(*version);
    // The benchmark of that version on the measurement's own grid, as its check had it
    // (usually still cached from the submission).
    benchmark =
        ctx.app.benchmarks().Prepared(*cached, m->test, m->trace.channel("t"), ctx.deadline);
    view = BuildEnvelopeView(cached->profile, m->trace, *benchmark, source, only);
  } catch (const InputError& e) {
    // A stored trace or version this epsqc cannot show (stored by an older one with other
    // rules): not the request's fault, and nothing to retry.
    throw ApiError(http::status::conflict, "envelope_unavailable",
                   "the envelope of measurement " + std::to_string(id) + " cannot be computed" +
                       of_version + ": " + e.what(),
                   "id");
  }

  json channels = json::object();
  const json& stored_envelope =
      result->metrics.contains("envelope") ? result->metrics["envelope"] : json::object();
  std::string inconsistency;
  for (const EnvelopeChannelView& c : view.channels) {
    json ch = {{"unit", c.unit},
               {"measured", c.measured},
               {"bench", c.bench},
               {"residual", c.residual},
               {"band", c.band ? EnvelopeBandJson(*c.band) : json(nullptr)},
               {"lower", c.band ? json(c.lower) : json(nullptr)},
               {"upper", c.band ? json(c.upper) : json(nullptr)},
               {"outside", c.outside},
               {"samples_outside", c.outside.size()}};
    channels[c.channel] = std::move(ch);
    // What the stored result counted for this channel: nothing unless it judged the envelope.
    const bool judged_now = view.judged && c.band.has_value();
    const bool judged_then = stored_envelope.is_object() && stored_envelope.contains(c.channel);
    const json stored_count =
        judged_then ? stored_envelope[c.channel].value("samples_outside", json(nullptr))
                    : json(nullptr);
    if (judged_now != judged_then || (judged_now && stored_count != json(c.outside.size()))) {
      inconsistency +=
          (inconsistency.empty() ? "" : "; ") + c.channel + ": stored " +
          (judged_then ? stored_count.dump() + " samples outside" : "not judged") +
          ", recomputed " +
          (judged_now ? std::to_string(c.outside.size()) + " samples outside" : "not judged");
    }
  }
  json out = {{"id", id},
              {"serial", m->serial},
              {"station", m->station},
              {"line", m->line},
              {"test", m->test},
              {"profile", version->profile_name},
              {"profile_version", version->version},
              {"measured_at", times::FormatIsoUtc(m->measured_at)},
              {"units", "SI"},
              {"t", view.t},
              {"channels", channels},
              {"judged", view.judged},
              {"verdict", std::string(db::VerdictName(result->verdict))},
              {"message", result->response.value("message", "")},
              {"violations", result->violations},
              {"parameters", EnvelopeParametersJson(*benchmark, *result)},
              {"consistent", inconsistency.empty()}};
  if (!view.judged) out["input_mismatch"] = view.input_mismatch;
  if (!inconsistency.empty()) {
    // A profile version is immutable, so this means the check itself changed since the result
    // was stored (another epsqc): the verdict stands as stored; the view is today's.
    out["inconsistency"] = inconsistency;
  }
  return JsonResponse(ctx.request, http::status::ok, out);
}

Response Unit(Context& ctx) {
  db::MeasurementQuery q;
  q.serials = {ctx.path.at("serial")};
  q.limit = 10000;
  const auto rows = ctx.store().ListMeasurements(q);
  if (rows.empty()) {
    throw ApiError(http::status::not_found, "unknown_unit",
                   "no measurement of serial '" + q.serials.front() + "'", "serial");
  }
  json items = json::array();
  std::map<std::string, const db::MeasurementRow*> last_by_test;
  std::map<std::string, int> attempts;
  for (const auto& row : rows) {
    items.push_back(RowJson(row));
    last_by_test[row.test] = &row;
    ++attempts[row.test];
  }
  // The unit verdict over the plan (one definition: core/eol/unit_verdict.hpp), and the unit's
  // probable causes from all its tests' traces.
  const auto unit = ctx.store().GetUnit(q.serials.front());
  json tests = json::object();
  for (const auto& [test, last] : last_by_test) {
    tests[test] = {{"attempts", attempts[test]}, {"last", RowJson(*last)}};
  }
  json out = {{"serial", q.serials.front()},
              {"verdict", "incomplete"},
              {"tests", tests},
              {"probable_causes", json::array()},
              {"cause_search", nullptr},
              {"measurements", items}};
  if (unit) {
    const json summary = UnitSummaryJson(unit->unit);
    out["verdict"] = summary["verdict"];
    out["unit"] = summary;
    for (const UnitTestState& t : unit->unit.judgement.tests) {
      if (out["tests"].contains(t.test)) {
        out["tests"][t.test]["required"] = t.required;
      } else {
        out["tests"][t.test] = {{"attempts", 0}, {"required", t.required}, {"last", nullptr}};
      }
    }
    out["probable_causes"] = unit->probable_causes;
    out["cause_search"] = unit->cause_search;
  }
  return JsonResponse(ctx.request, http::status::ok, out);
}

}  // namespace

void AddMeasurementRoutes(std::vector<Route>& routes) {
  routes.push_back({http::verb::post, "/api/v1/measurements", db::Role::kStation, Submit, false,
                    "submit a unit's trace; answers the verdict", true});
  routes.push_back({http::verb::get, "/api/v1/measurements", db::Role::kViewer, List, false,
                    "list measurements"});
  routes.push_back({http::verb::get, "/api/v1/measurements/{id}", db::Role::kViewer, Get, false,
                    "one measurement and its result"});
  routes.push_back({http::verb::get, "/api/v1/units", db::Role::kViewer, SearchUnits, false,
                    "search units: one page, newest first"});
  // Heavy: it may prepare the version's benchmark (simulations) and writes a large answer.
  routes.push_back({http::verb::get, "/api/v1/measurements/{id}/envelope", db::Role::kViewer,
                    Envelope, false, "a measurement against its benchmark and envelope", true});
  routes.push_back({http::verb::get, "/api/v1/units/{serial}", db::Role::kViewer, Unit, false,
                    "every result of one unit"});
}

}  // namespace epsqc::api
