// Statistical process control of the stored results (docs/spc.md).
//
//   GET /api/v1/spc?station=S&metric=M[&test&line&from&to&limit&rules&baseline]   viewer+
//       one metric of one station in one test over a period: the I-MR chart, the run rules
//       broken, Cp/Cpk. Without test: the first test of the test plan of the profile version of
//       the station's newest result (SpcDefaultTestOf), said so in the answer.
//   GET /api/v1/spc/metrics[?from&to&station&line]                                 viewer+
//       the stations, tests and metrics of the period, and each station's default test, for
//       the pickers of a chart
//
// The values are the metrics the EOL check stored with each pass/fail result
// (core/eol/check.cpp); the specification limits are the bands of the profile version the
// result was checked against (core/model/bands.hpp). The statistics are core/spc/.

#include "core/spc/spc.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <set>

#include "core/common/error.hpp"
#include "core/common/format.hpp"
#include "core/model/bands.hpp"
#include "core/model/units.hpp"
#include "server/api/app.hpp"
#include "server/api/benchmark_cache.hpp"

namespace epsqc::api {
namespace {

using nlohmann::json;

constexpr auto kSpcDefaultPeriod = std::chrono::days(7);
constexpr auto kSpcMaxPeriod = std::chrono::days(92);  // a quarter: what one chart may span
constexpr std::size_t kSpcDefaultLimit = 1000;
constexpr std::int64_t kSpcMaxLimit = 5000;  // points of one chart
constexpr std::size_t kSpcMaxGroups = 2000;  // station x test x profile version of one period
constexpr std::size_t kSpcMaxName = 128;     // characters of a station, test, line or metric

// A metric of the stored results, by its name in the API.
struct SpcMetric {
  std::string name;  ///< "rms.T_tb", "theta_sw_final", "parameters.lugre_worm.F_C"
  std::string kind;  ///< "rms", "max", "lag", "scalar", "parameters"
  std::string key;   ///< the channel, the scalar's name or the parameter's address
  /// The keys into results.metrics: of the value, and of what excludes it.
  std::vector<std::string> path, exclude_if_false;
};

bool SpcNameChars(std::string_view s, bool dots) {
  if (s.empty()) return false;
  return std::all_of(s.begin(), s.end(), [&](char c) {
    return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_' ||
           (dots && c == '.');
  });
}

constexpr const char* kSpcMetricGrammar =
    "rms.CHANNEL, max.CHANNEL, lag.CHANNEL, theta_sw_final, T_tb_peak, T_tb_peak_time or "
    "parameters.ADDRESS (GET /api/v1/spc/metrics lists those of a period)";

// The metric of that name, or nothing if it is not of the grammar. Only letters, digits, '_'
// and '.' get into a key.
std::optional<SpcMetric> ParseSpcMetric(std::string_view name) {
  if (name.size() > kSpcMaxName || !SpcNameChars(name, true)) return std::nullopt;
  SpcMetric m;
  m.name = std::string(name);
  const auto dot = name.find('.');
  if (dot == std::string_view::npos) {
    m.kind = "scalar";
    m.key = m.name;
    m.path = {m.key};
    return m;
  }
  const std::string head(name.substr(0, dot)), rest(name.substr(dot + 1));
  if (head == "rms" || head == "max" || head == "lag") {
    if (!SpcNameChars(rest, false)) return std::nullopt;
    m.kind = head;
    m.key = rest;
    m.path = {head, rest};
    return m;
  }
  if (head == "parameters") {
    if (rest.empty() || rest.front() == '.' || rest.back() == '.') return std::nullopt;
    m.kind = "parameters";
    m.key = rest;
    m.path = {"parameters", rest, "value"};
    m.exclude_if_false = {"parameters", rest, "identifiable"};
    return m;
  }
  return std::nullopt;
}

// The names of the metrics a stored result's metrics hold (see core/eol/check.cpp).
void SpcMetricNames(const json& metrics, std::set<std::string>& out) {
  if (!metrics.is_object()) return;
  for (const auto& [key, value] : metrics.items()) {
    if (key == "rms" || key == "max" || key == "lag") {
      if (!value.is_object()) continue;
      for (const auto& [channel, v] : value.items()) {
        if (v.is_number() && SpcNameChars(channel, false)) out.insert(key + "." + channel);
      }
    } else if (key == "parameters") {
      if (!value.is_object()) continue;
      for (const auto& [address, p] : value.items()) {
        const std::string name = "parameters." + address;
        if (p.is_object() && p.contains("value") && p["value"].is_number() &&
            ParseSpcMetric(name)) {
          out.insert(name);
        }
      }
    } else if (value.is_number() && SpcNameChars(key, false)) {
      out.insert(key);
    }
  }
}

// The SI unit of a metric: of its channel (rms, max), seconds (lag, T_tb_peak_time), of the
// physical metric, or as the parameter's estimate says; null if not known.
json SpcUnit(const SpcMetric& m, const json& newest_metrics) {
  if (m.kind == "lag" || m.name == "T_tb_peak_time") return "s";
  if (m.name == "theta_sw_final") return "rad";
  if (m.name == "T_tb_peak") return "N*m";
  if (m.kind == "rms" || m.kind == "max") {
    if (const ChannelInfo* c = FindChannel(m.key)) return std::string(c->si_unit);
    return nullptr;
  }
  if (m.kind == "parameters" && newest_metrics.is_object()) {
    const json& p = newest_metrics.value("parameters", json::object());
    if (p.is_object() && p.contains(m.key) && p[m.key].is_object() &&
        p[m.key].value("unit", json()).is_string()) {
      return p[m.key]["unit"];
    }
  }
  return nullptr;
}

// The specification limits of a metric in the bands of one test, and where they come from.
struct SpcSpec {
  spc::SpecLimits limits;
  std::string source;   ///< "tests.pulse.bands.metrics.rms.T_tb"; empty: no band
  std::string problem;  ///< the bands could not be read (never for a version stored by epsqc)
};

SpcSpec SpcSpecOf(const db::ProfileVersion& version, const std::string& test, const SpcMetric& m) {
  SpcSpec out;
  if (!version.bands.is_object() || !version.bands.contains(test)) return out;
  const std::string field = "tests." + test + ".bands";
  TestBands bands;
  try {
    bands = ParseBands(version.bands[test], "profile version", field);
  } catch (const InputError& e) {
    out.problem = e.what();
    return out;
  }
  if (m.kind == "rms" || m.kind == "max" || m.kind == "lag") {
    const auto kind = bands.limits.find(m.kind);
    if (kind == bands.limits.end()) return out;
    const auto limit = kind->second.find(m.key);
    if (limit == kind->second.end()) return out;
    // rms and max are >= 0 by definition and limited from above only: a one-sided USL (a
    // lower limit of 0 would be no specification, only the metric's range). A lag is signed
    // and limited in size: |lag| <= L is LSL = -L, USL = L.
    out.limits.usl = limit->second;
    if (m.kind == "lag") out.limits.lsl = -limit->second;
    out.source = field + ".metrics." + m.kind + "." + m.key;
  } else if (m.name == "theta_sw_final" || m.name == "T_tb_peak") {
    const auto& range = m.name == "theta_sw_final" ? bands.theta_sw_final : bands.T_tb_peak;
    if (!range) return out;
    out.limits = {(*range)[0], (*range)[1]};
    out.source = field + ".metrics." + m.name;
  } else if (m.kind == "parameters") {
    for (const ParameterBand& p : bands.parameters) {
      if (p.name != m.key) continue;
      out.limits = {p.lower, p.upper};
      out.source = field + ".parameters." + m.key;
    }
  }
  return out;
}

json SpcLimitJson(const std::optional<double>& v) { return v ? json(*v) : json(nullptr); }

bool SameSpec(const spc::SpecLimits& a, const spc::SpecLimits& b) {
  return a.lsl == b.lsl && a.usl == b.usl;
}

// A bounded text query parameter (nothing if absent or empty).
std::optional<std::string> SpcText(const Context& ctx, const std::string& name) {
  const auto it = ctx.query.find(name);
  if (it == ctx.query.end() || it->second.empty()) return std::nullopt;
  if (it->second.size() > kSpcMaxName) {
    throw ApiError(http::status::bad_request, "bad_parameter",
                   "has " + std::to_string(it->second.size()) + " characters; at most " +
                       std::to_string(kSpcMaxName),
                   name);
  }
  return it->second;
}

struct SpcPeriod {
  db::Time from{}, to{};
};

// from and to (ISO-8601 with a zone); default: the 7 days up to now. At most 92 days.
SpcPeriod SpcPeriodOf(const Context& ctx) {
  const auto time_of = [&](const std::string& name) -> std::optional<db::Time> {
    const auto text = SpcText(ctx, name);
    if (!text) return std::nullopt;
    const auto t = times::ParseIsoTime(*text);
    if (!t) {
      throw ApiError(http::status::bad_request, "bad_parameter",
                     "'" + *text + "' is not an ISO-8601 time with a zone", name);
    }
    return *t;
  };
  const auto from = time_of("from"), to = time_of("to");
  SpcPeriod p;
  p.to = to.value_or(ctx.now);
  p.from = from.value_or(p.to - kSpcDefaultPeriod);
  if (!(p.from < p.to)) {
    throw ApiError(
        http::status::unprocessable_entity, "invalid_period",
        "from " + times::FormatIsoUtc(p.from) + " is not before to " + times::FormatIsoUtc(p.to),
        from ? "from" : "to");
  }
  if (p.to - p.from > kSpcMaxPeriod) {
    throw ApiError(http::status::unprocessable_entity, "invalid_period",
                   "the period from " + times::FormatIsoUtc(p.from) + " to " +
                       times::FormatIsoUtc(p.to) + " is longer than " +
                       std::to_string(kSpcMaxPeriod.count()) + " days",
                   from ? "from" : "to");
  }
  return p;
}

json SpcPeriodJson(const SpcPeriod& p) {
  return {{"from", times::FormatIsoUtc(p.from)}, {"to", times::FormatIsoUtc(p.to)}};
}

// A list of names for a message, at most 20.
std::string SpcList(const std::set<std::string>& names) {
  std::string out;
  std::size_t n = 0;
  for (const auto& name : names) {
    if (n++ == 20) return out + ", ... (" + std::to_string(names.size()) + " in all)";
    out += (out.empty() ? "" : ", ") + name;
  }
  return out.empty() ? "none" : out;
}

// The test plan (Profile::test_plan) of the profile version a station's newest result of the
// period was checked against.
struct SpcPlan {
  std::int64_t profile_version_id = 0;
  std::string profile;
  int version = 0;
  std::vector<std::string> tests;
};

json SpcPlanJson(const std::optional<SpcPlan>& plan) {
  if (!plan) return nullptr;
  return {{"profile_version_id", plan->profile_version_id},
          {"profile", plan->profile},
          {"version", plan->version},
          {"tests", plan->tests}};
}

// The group of the newest pass/fail result among `groups` (of one station), or null.
const db::MetricGroup* SpcNewestGroup(const std::vector<const db::MetricGroup*>& groups) {
  const db::MetricGroup* newest = nullptr;
  for (const db::MetricGroup* g : groups) {
    if (g->results > 0 && (!newest || g->last > newest->last)) newest = g;
  }
  return newest;
}

// The plan of that group's version; nothing if the version cannot be read (never for a
// version stored by epsqc: it was parsed when it was stored).
std::optional<SpcPlan> SpcPlanOf(Context& ctx, const db::MetricGroup* newest) {
  if (!newest) return std::nullopt;
  const auto version = ctx.store().GetVersion(newest->profile_version_id);
  if (!version) return std::nullopt;
  try {
    const auto parsed = ctx.app.benchmarks().Version(*version);
    return SpcPlan{version->id, version->profile_name, version->version, parsed->profile.test_plan};
  } catch (const InputError&) {
    return std::nullopt;
  }
}

// The test a chart takes when its query names none, among `candidates` (the tests of the
// station's pass/fail results in the period that carry the metric): the first test of the plan
// that is one of them (the plan's first test, as a rule); if none of the plan's is, the first
// candidate by name. Nothing without a candidate. `reason` says which and why, in words.
struct SpcDefaultTest {
  std::optional<std::string> test;
  std::string reason;
};

SpcDefaultTest SpcDefaultTestOf(const std::optional<SpcPlan>& plan,
                                const std::set<std::string>& candidates, const std::string& what) {
  SpcDefaultTest out;
  if (candidates.empty()) return out;
  const std::string version =
      plan ? plan->profile + " v" + std::to_string(plan->version) : std::string();
  if (plan) {
    for (std::size_t i = 0; i < plan->tests.size(); ++i) {
      if (!candidates.contains(plan->tests[i])) continue;
      out.test = plan->tests[i];
      out.reason = "no test was chosen: '" + *out.test + "' is the " +
                   (i == 0 ? std::string("first test") : "first test with " + what) +
                   " of the test plan of " + version +
                   ", the profile version of the station's newest result in the period";
      return out;
    }
  }
  out.test = *candidates.begin();
  out.reason = "no test was chosen: '" + *out.test + "' is the first by name of the tests with " +
               what +
               (plan ? " (no test of the test plan of " + version + " has it)"
                     : " (the test plan of the station's newest result could not be read)");
  return out;
}

// GET /api/v1/spc/metrics
Response SpcMetrics(Context& ctx) {
  const SpcPeriod period = SpcPeriodOf(ctx);
  const auto station = SpcText(ctx, "station"), line = SpcText(ctx, "line");
  const auto groups =
      ctx.store().ListMetricGroups(period.from, period.to, station, line, kSpcMaxGroups + 1);
  const bool truncated = groups.size() > kSpcMaxGroups;
  // station -> test -> what the results of the period hold
  struct TestEntry {
    std::set<std::string> metrics;
    std::size_t results = 0, invalid = 0;
    std::set<std::int64_t> versions;
    std::optional<db::Time> first, last;
  };
  std::map<std::string, std::map<std::string, TestEntry>> by_station;
  for (std::size_t i = 0; i < groups.size() && i < kSpcMaxGroups; ++i) {
    const db::MetricGroup& g = groups[i];
    TestEntry& e = by_station[g.station][g.test];
    e.results += g.results;
    e.invalid += g.invalid;
    if (g.results == 0) continue;
    e.versions.insert(g.profile_version_id);
    SpcMetricNames(g.newest_metrics, e.metrics);
    if (!e.first || g.first < *e.first) e.first = g.first;
    if (!e.last || g.last > *e.last) e.last = g.last;
  }
  std::map<std::string, std::vector<const db::MetricGroup*>> groups_of;
  for (std::size_t i = 0; i < groups.size() && i < kSpcMaxGroups; ++i) {
    groups_of[groups[i].station].push_back(&groups[i]);
  }
  json stations = json::array();
  for (const auto& [name, tests] : by_station) {
    json tests_json = json::array();
    std::set<std::string> all, with_metrics;
    for (const auto& [test, e] : tests) {
      all.insert(e.metrics.begin(), e.metrics.end());
      if (!e.metrics.empty()) with_metrics.insert(test);
      tests_json.push_back(
          {{"test", test},
           {"results", e.results},
           {"invalid", e.invalid},
           {"profile_version_ids", e.versions},
           {"first_measured_at", e.first ? json(times::FormatIsoUtc(*e.first)) : json(nullptr)},
           {"last_measured_at", e.last ? json(times::FormatIsoUtc(*e.last)) : json(nullptr)},
           {"metrics", e.metrics}});
    }
    const std::optional<SpcPlan> plan = SpcPlanOf(ctx, SpcNewestGroup(groups_of[name]));
    const SpcDefaultTest chosen = SpcDefaultTestOf(plan, with_metrics, "metrics");
    stations.push_back({{"station", name},
                        {"tests", tests_json},
                        {"metrics", all},
                        {"test_plan", SpcPlanJson(plan)},
                        {"default_test", chosen.test ? json(*chosen.test) : json(nullptr)}});
  }
  json out = SpcPeriodJson(period);
  out["line"] = line ? json(*line) : json(nullptr);
  out["stations"] = stations;
  out["truncated"] = truncated;
  return JsonResponse(ctx.request, http::status::ok, out);
}

// GET /api/v1/spc
Response SpcChart(Context& ctx) {
  const std::string station = ctx.RequiredQuery("station");
  const std::string metric_name = ctx.RequiredQuery("metric");
  SpcText(ctx, "station");  // bounded
  const auto metric = ParseSpcMetric(metric_name);
  if (!metric) {
    throw ApiError(http::status::bad_request, "bad_parameter",
                   metric_name.size() > kSpcMaxName
                       ? "has " + std::to_string(metric_name.size()) + " characters; at most " +
                             std::to_string(kSpcMaxName)
                       : "'" + metric_name + "' is not a metric name; one of " + kSpcMetricGrammar,
                   "metric");
  }
  const auto test = SpcText(ctx, "test"), line = SpcText(ctx, "line");
  const SpcPeriod period = SpcPeriodOf(ctx);
  std::size_t limit = kSpcDefaultLimit;
  if (const auto text = SpcText(ctx, "limit")) {
    const std::int64_t n = ParseId(*text, "limit");
    if (n > kSpcMaxLimit) {
      throw ApiError(http::status::bad_request, "bad_parameter",
                     "at most " + std::to_string(kSpcMaxLimit) + " points, got " + *text, "limit");
    }
    limit = static_cast<std::size_t>(n);
  }
  spc::ChartOptions options;
  if (const auto text = SpcText(ctx, "rules")) {
    const auto set = spc::ParseRuleSet(*text);
    if (!set) {
      throw ApiError(http::status::bad_request, "bad_parameter",
                     "'" + *text + "' is not a rule set; nelson or western_electric", "rules");
    }
    options.rules = *set;
  }
  if (const auto text = SpcText(ctx, "baseline")) {
    const std::int64_t k = ParseId(*text, "baseline");
    if (k < 2 || k > kSpcMaxLimit) {
      throw ApiError(http::status::bad_request, "bad_parameter",
                     "a baseline is 2 to " + std::to_string(kSpcMaxLimit) + " points, got " + *text,
                     "baseline");
    }
    options.baseline = static_cast<std::size_t>(k);
  }

  db::Store& store = ctx.store();
  // What the station's results of the period hold: the metrics a picker may offer, the tests.
  const auto groups = store.ListMetricGroups(period.from, period.to, station, line, kSpcMaxGroups);
  std::set<std::string> available, tests_with_metric, tests, all_tests;
  const db::MetricGroup* newest_group = nullptr;
  std::vector<const db::MetricGroup*> station_groups;
  for (const db::MetricGroup& g : groups) {
    station_groups.push_back(&g);
    if (g.results > 0) all_tests.insert(g.test);
    if (g.results == 0 || (test && g.test != *test)) continue;
    tests.insert(g.test);
    std::set<std::string> names;
    SpcMetricNames(g.newest_metrics, names);
    available.insert(names.begin(), names.end());
    if (names.contains(metric->name)) {
      tests_with_metric.insert(g.test);
      if (!newest_group || g.last > newest_group->last) newest_group = &g;
    }
  }
  if (groups.empty() && !store.HasStation(station)) {
    throw ApiError(http::status::unprocessable_entity, "unknown_station",
                   "no measurement of station '" + station +
                       "' is stored (GET /api/v1/spc/metrics lists the stations of a period)",
                   "station");
  }
  if (!available.empty() && !available.contains(metric->name)) {
    throw ApiError(http::status::unprocessable_entity, "unknown_metric",
                   "the results of station '" + station + "'" +
                       (test ? " in test '" + *test + "'" : "") + " of the period carry no '" +
                       metric->name + "'; they carry " + SpcList(available),
                   "metric");
  }
  // Without a test, the station's test plan decides (each test has its own process: one chart
  // is one test, never a mix).
  const std::optional<SpcPlan> plan = SpcPlanOf(ctx, SpcNewestGroup(station_groups));
  // (No test with the metric: its groups' newest results lack it; a test with results then.)
  const SpcDefaultTest chosen =
      test ? SpcDefaultTest{}
      : !tests_with_metric.empty()
          ? SpcDefaultTestOf(plan, tests_with_metric, "'" + metric->name + "'")
          : SpcDefaultTestOf(plan, tests, "results");
  const std::optional<std::string> chart_test = test ? test : chosen.test;

  db::MetricPointQuery q;
  q.station = station;
  q.test = chart_test;
  q.line = line;
  q.from = period.from;
  q.to = period.to;
  q.path = metric->path;
  q.exclude_if_false = metric->exclude_if_false;
  q.limit = limit;
  db::MetricPoints series = store.ListMetricPoints(q);
  std::vector<double> values;
  values.reserve(series.points.size());
  for (const db::MetricPoint& p : series.points) values.push_back(p.value);

  // The limits of the version the newest point was checked against; every version's listed.
  struct VersionEntry {
    std::optional<db::ProfileVersion> version;
    SpcSpec spec;
    std::size_t points = 0;
    std::size_t first = 0, last = 0;  // indices of its first and last point
  };
  std::map<std::int64_t, VersionEntry> versions;
  for (std::size_t i = 0; i < series.points.size(); ++i) {
    const std::int64_t id = series.points[i].profile_version_id;
    auto [it, added] = versions.try_emplace(id);
    VersionEntry& e = it->second;
    if (added) {
      e.version = store.GetVersion(id);
      if (e.version) e.spec = SpcSpecOf(*e.version, series.points[i].test, *metric);
      e.first = i;
    }
    ++e.points;
    e.last = i;
  }
  SpcSpec spec;
  if (!series.points.empty()) spec = versions.at(series.points.back().profile_version_id).spec;
  bool limits_changed = false;
  json versions_json = json::array();
  for (const auto& [id, e] : versions) {
    limits_changed = limits_changed || !SameSpec(e.spec.limits, spec.limits);
    versions_json.push_back(
        {{"profile_version_id", id},
         {"profile", e.version ? json(e.version->profile_name) : json(nullptr)},
         {"version", e.version ? json(e.version->version) : json(nullptr)},
         {"lsl", SpcLimitJson(e.spec.limits.lsl)},
         {"usl", SpcLimitJson(e.spec.limits.usl)},
         {"source", e.spec.source.empty() ? json(nullptr) : json(e.spec.source)},
         {"points", e.points},
         {"first_index", e.first},
         {"last_index", e.last}});
  }

  spc::Analysis analysis;
  try {
    analysis = spc::Analyse(values, spec.limits, options);
  } catch (const InputError& e) {
    if (e.location() == "baseline") {
      throw ApiError(http::status::unprocessable_entity, "invalid_baseline",
                     "a baseline of " + std::to_string(options.baseline) + " points, but the " +
                         "period has " + std::to_string(values.size()) + " points",
                     "baseline");
    }
    throw;
  }
  json out = spc::AnalysisToJson(analysis, values);
  // Each point with the unit it was measured on.
  for (std::size_t i = 0; i < series.points.size(); ++i) {
    const db::MetricPoint& p = series.points[i];
    json& j = out["points"][i];
    j["measurement_id"] = p.measurement_id;
    j["serial"] = p.serial;
    j["line"] = p.line;
    j["measured_at"] = times::FormatIsoUtc(p.measured_at);
    j["verdict"] = std::string(db::VerdictName(p.verdict));
    j["profile_version_id"] = p.profile_version_id;
  }
  out["station"] = station;
  out["metric"] = metric->name;
  out["test"] = chart_test ? json(*chart_test) : json(nullptr);
  out["test_default"] = !test.has_value();
  out["test_default_reason"] = chosen.reason.empty() ? json(nullptr) : json(chosen.reason);
  out["test_plan"] = SpcPlanJson(plan);
  out["line"] = line ? json(*line) : json(nullptr);
  out["unit"] = SpcUnit(*metric, newest_group ? newest_group->newest_metrics : json());
  out["period"] = SpcPeriodJson(period);
  out["limit"] = limit;
  out["matched"] = series.matched;
  out["truncated"] = series.matched > series.points.size();
  out["skipped"] = {{"invalid", series.invalid},
                    {"without_value", series.without_value},
                    {"not_identifiable", series.excluded}};
  out["spec"] = {{"lsl", SpcLimitJson(spec.limits.lsl)},
                 {"usl", SpcLimitJson(spec.limits.usl)},
                 {"one_sided", spec.limits.lsl.has_value() != spec.limits.usl.has_value()},
                 {"source", spec.source.empty() ? json(nullptr) : json(spec.source)},
                 {"problem", spec.problem.empty() ? json(nullptr) : json(spec.problem)},
                 {"limits_changed", limits_changed},
                 {"versions", versions_json}};
  out["metrics_available"] = available;
  out["tests_available"] = tests;
  if (series.points.empty()) {
    out["reason"] = "no pass/fail result of station '" + station + "'" +
                    (chart_test ? " in test '" + *chart_test + "'" : "") + " with a value of '" +
                    metric->name + "' in the period" +
                    (test && !all_tests.empty() && !all_tests.contains(*test)
                         ? " (its tests in the period: " + SpcList(all_tests) + ")"
                         : "");
  } else {
    out["reason"] = nullptr;
  }
  return JsonResponse(ctx.request, http::status::ok, out);
}

}  // namespace

void AddSpcRoutes(std::vector<Route>& routes) {
  routes.push_back({http::verb::get, "/api/v1/spc", db::Role::kViewer, SpcChart, false,
                    "control chart, run rules and capability of one metric of one station",
                    // Heavy: up to 92 days of results' metrics are read and parsed; that must
                    // not hold an I/O thread.
                    true});
  routes.push_back({http::verb::get, "/api/v1/spc/metrics", db::Role::kViewer, SpcMetrics, false,
                    "stations, tests and metrics of a period (for the SPC pickers)", true});
}

}  // namespace epsqc::api
