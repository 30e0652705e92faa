// Benchmark profiles: one per product variant, with immutable versions.
//
//   GET  /api/v1/profiles                               viewer+   list
//   POST /api/v1/profiles[?activate=1&comment=...]      engineer+ import a document as a new
//                                                                 profile (version 1)
//   GET  /api/v1/profiles/{name}                        viewer+   summary and versions
//   POST /api/v1/profiles/{name}/versions[?activate=1]  engineer+ a new version from a document
//   GET  /api/v1/profiles/{name}/versions/{version}     viewer+   export one version's document
//   GET  /api/v1/profiles/{name}/active                 viewer+   the active version's document
//   POST /api/v1/profiles/{name}/activate               engineer+ {"version": N}
//   GET  /api/v1/profiles/{name}/diff?from=A&to=B       viewer+   what changed between versions
//   GET  /api/v1/profiles/{name}/audit                  viewer+   who changed what, when
//   POST /api/v1/profiles/{name}/reevaluate             engineer+ stored measurements against a
//                                                                 draft: {"version": N} or
//                                                                 {"document": {...}}, filters,
//                                                                 "deadline"?: a job (202)
//   POST /api/v1/profiles/{name}/teach-in               engineer+ {"test", "measurement_ids" |
//                                                                 "serials", "k"?, "window"?,
//                                                                 "version"?, "activate"?}:
//                                                                 bands from known-good units

#include <algorithm>
#include <cmath>
#include <map>

#include "core/common/error.hpp"
#include "core/common/text.hpp"
#include "core/eol/check.hpp"
#include "core/eol/teach_in.hpp"
#include "core/model/profile.hpp"
#include "server/api/app.hpp"
#include "server/api/benchmark_cache.hpp"
#include "server/api/lab_jobs.hpp"
#include "server/api/reevaluation.hpp"

namespace epsqc::api {
namespace {

using nlohmann::json;

json SummaryJson(const db::ProfileSummary& p) {
  json j = {{"name", p.name},
            {"created_at", times::FormatIsoUtc(p.created_at)},
            {"latest_version", p.latest_version}};
  j["active_version"] = p.active_version ? json(*p.active_version) : json(nullptr);
  return j;
}

json VersionJson(const db::ProfileVersion& v, std::optional<int> active) {
  return {{"version", v.version},
          {"author", v.author},
          {"comment", v.comment},
          {"created_at", times::FormatIsoUtc(v.created_at)},
          {"active", active && *active == v.version}};
}

bool Flag(const Context& ctx, const std::string& name) {
  const auto it = ctx.query.find(name);
  return it != ctx.query.end() && it->second != "0" && it->second != "false";
}

int VersionNumber(const std::string& text, const std::string& field) {
  const std::int64_t v = ParseId(text, field);
  if (v > 1000000) {
    throw ApiError(http::status::bad_request, "bad_parameter", "no such version number", field);
  }
  return static_cast<int>(v);
}

// Validates a profile document as the daemon will run it: it parses (model, parameters,
// effects, tests), and names the profile it claims to be. InputError -> 422 naming the field.
void ValidateDocument(const json& doc, const std::string& name,
                      std::chrono::steady_clock::time_point deadline) {
  if (!doc.is_object()) {
    throw ApiError(http::status::unprocessable_entity, "invalid_profile",
                   "a profile document is a JSON object", "body");
  }
  if (doc.contains("name") && (!doc["name"].is_string() || doc["name"] != name)) {
    throw ApiError(http::status::unprocessable_entity, "invalid_profile",
                   "the document names profile " + doc["name"].dump() + ", not '" + name + "'",
                   "name");
  }
  json named = doc;
  named["name"] = name;
  const Profile profile = ParseProfile(named, "profile '" + name + "'");
  // Each test's benchmark is simulated once on its nominal grid, with its bands parsed and its
  // banded parameters' sensitivities: a version that cannot check a unit (malformed bands, a
  // model that diverges) is refused at upload, not at the first station submission.
  for (const auto& [test, spec] : profile.tests) {
    const double rate = spec.sample_rate, duration = spec.excitation.duration();
    std::vector<double> grid;
    for (long k = 0; k <= std::lround(duration * rate); ++k) grid.push_back(k / rate);
    if (grid.size() < 2) continue;
    try {
      PrepareBenchmark(profile, test, grid, "profile '" + name + "'", deadline);
    } catch (const DeadlineExceeded& e) {
      // The document's own cost: a unit of this test could never be checked in time.
      throw ApiError(http::status::unprocessable_entity, "too_slow",
                     "the benchmark of test '" + test +
                         "' did not finish within the request deadline (serve "
                         "--request-deadline): " +
                         e.what(),
                     "tests." + test);
    }
  }
}

// A comment or a reason, kept in the audit log and shown in the console: at most 1000 bytes on
// one line (a tab is allowed), `what` saying what it is for in the message.
std::string OneLineNote(const std::string& text, const std::string& field,
                        const std::string& what) {
  const auto at = FindControlCharacter(text, /*tab_allowed=*/true);
  if (text.size() > 1000 || at != std::string::npos) {
    throw ApiError(http::status::unprocessable_entity, "invalid_input",
                   field + ": " + what + ", at most 1000 characters on one line (" +
                       (at != std::string::npos ? ControlCharacterProblem(text, at)
                                                : std::to_string(text.size()) + " bytes") +
                       ")",
                   field);
  }
  return text;
}

db::NewProfileVersion NewVersion(const Context& ctx, const json& doc) {
  db::NewProfileVersion v = db::NewProfileVersion::FromDocument(doc);
  v.author = ctx.actor();
  v.comment = ctx.query.contains("comment")
                  ? OneLineNote(ctx.query.at("comment"), "comment", "what the version changes")
                  : "";
  v.created_at = ctx.now;
  return v;
}

Response CreatedVersion(Context& ctx, const std::string& name, const db::ProfileVersion& v,
                        bool activate) {
  if (activate) ctx.store().ActivateVersion(name, v.version, ctx.actor(), ctx.now);
  const auto summary = ctx.store().GetProfile(name);
  Response res = JsonResponse(
      ctx.request, http::status::created,
      {{"profile", SummaryJson(*summary)}, {"version", VersionJson(v, summary->active_version)}});
  res.set(http::field::location,
          "/api/v1/profiles/" + name + "/versions/" + std::to_string(v.version));
  return res;
}

Response List(Context& ctx) {
  json items = json::array();
  for (const auto& p : ctx.store().ListProfiles()) items.push_back(SummaryJson(p));
  return JsonResponse(ctx.request, http::status::ok, {{"profiles", items}});
}

Response Create(Context& ctx) {
  const json doc = ctx.JsonBody();
  if (!doc.is_object() || !doc.contains("name") || !doc["name"].is_string() ||
      doc["name"].get<std::string>().empty()) {
    throw ApiError(http::status::unprocessable_entity, "invalid_profile",
                   "the document needs a \"name\"", "name");
  }
  const std::string name = doc["name"];
  // The name is a path segment of every profile URL: "." and ".." (and any name starting with
  // a dot) would be normalised away by clients.
  bool valid = name.front() != '.' && name.size() <= 128;
  for (unsigned char c : name)
    valid = valid && (std::isalnum(c) || c == '-' || c == '_' || c == '.');
  if (!valid) {
    throw ApiError(http::status::unprocessable_entity, "invalid_profile",
                   "a profile name has at most 128 letters, digits, '-', '_' and '.', and does "
                   "not start with '.'",
                   "name");
  }
  ValidateDocument(doc, name, ctx.deadline);
  db::Store& store = ctx.store();
  if (store.GetProfile(name)) {
    throw ApiError(http::status::conflict, "profile_exists",
                   "profile '" + name + "' exists; POST a new version to /api/v1/profiles/" + name +
                       "/versions",
                   "name");
  }
  // Profile and version 1 together: a failure between them must not leave an empty profile.
  db::Transaction tx(store.database());
  store.CreateProfile(name, ctx.actor(), ctx.now);
  const db::ProfileVersion v = store.AddProfileVersion(name, NewVersion(ctx, doc));
  if (Flag(ctx, "activate")) store.ActivateVersion(name, v.version, ctx.actor(), ctx.now);
  tx.Commit();
  return CreatedVersion(ctx, name, v, false);
}

db::ProfileSummary RequireProfile(Context& ctx) {
  const std::string& name = ctx.path.at("name");
  const auto p = ctx.store().GetProfile(name);
  if (!p) {
    throw ApiError(http::status::not_found, "unknown_profile", "no profile '" + name + "'", "name");
  }
  return *p;
}

db::ProfileVersion RequireVersion(Context& ctx, int version, const std::string& field) {
  const std::string& name = ctx.path.at("name");
  const auto v = ctx.store().GetVersion(name, version);
  if (!v) {
    throw ApiError(http::status::not_found, "unknown_version",
                   "profile '" + name + "' has no version " + std::to_string(version), field);
  }
  return *v;
}

Response Get(Context& ctx) {
  const db::ProfileSummary p = RequireProfile(ctx);
  json versions = json::array();
  for (const auto& v : ctx.store().ListVersions(p.name)) {
    versions.push_back(VersionJson(v, p.active_version));
  }
  json out = SummaryJson(p);
  out["versions"] = versions;
  return JsonResponse(ctx.request, http::status::ok, out);
}

Response AddVersion(Context& ctx) {
  const db::ProfileSummary p = RequireProfile(ctx);
  const json doc = ctx.JsonBody();
  ValidateDocument(doc, p.name, ctx.deadline);
  db::Store& store = ctx.store();
  db::Transaction tx(store.database());
  const db::ProfileVersion v = store.AddProfileVersion(p.name, NewVersion(ctx, doc));
  if (Flag(ctx, "activate")) store.ActivateVersion(p.name, v.version, ctx.actor(), ctx.now);
  tx.Commit();
  return CreatedVersion(ctx, p.name, v, false);
}

Response Export(Context& ctx, const db::ProfileVersion& v) {
  Response res = JsonResponse(ctx.request, http::status::ok, v.Document());
  res.set("X-Profile-Version", std::to_string(v.version));
  if (Flag(ctx, "download")) {
    res.set(http::field::content_disposition, "attachment; filename=\"" + v.profile_name + "-v" +
                                                  std::to_string(v.version) + ".json\"");
  }
  return res;
}

Response GetVersion(Context& ctx) {
  RequireProfile(ctx);
  return Export(ctx,
                RequireVersion(ctx, VersionNumber(ctx.path.at("version"), "version"), "version"));
}

Response GetActive(Context& ctx) {
  const db::ProfileSummary p = RequireProfile(ctx);
  const auto v = ctx.store().ActiveVersion(p.name);
  if (!v) {
    throw ApiError(http::status::not_found, "no_active_version",
                   "profile '" + p.name + "' has no active version", "name");
  }
  return Export(ctx, *v);
}

Response Activate(Context& ctx) {
  const db::ProfileSummary p = RequireProfile(ctx);
  const json body = ctx.JsonBody();
  if (!body.is_object()) {
    throw ApiError(http::status::unprocessable_entity, "invalid_input",
                   "the body is {\"version\": N}", "version");
  }
  const int version = VersionField(body.value("version", json()), "version");
  // Why it is activated, kept in the audit log (the console asks for it): a string of at most
  // 1000 characters, without control characters.
  std::string reason;
  if (body.contains("reason") && !body["reason"].is_null()) {
    if (!body["reason"].is_string()) {
      throw ApiError(http::status::unprocessable_entity, "invalid_input",
                     "reason: a string (why this version is activated)", "reason");
    }
    reason =
        OneLineNote(body["reason"].get<std::string>(), "reason", "why this version is activated");
  }
  RequireVersion(ctx, version, "version");
  ctx.store().ActivateVersion(p.name, version, ctx.actor(), ctx.now, reason);
  return JsonResponse(ctx.request, http::status::ok, SummaryJson(*ctx.store().GetProfile(p.name)));
}

// The changes between two documents as a list a person reads: one entry per changed leaf
// (a parameter, a band limit, an effect), with both values.
void Changes(const json& a, const json& b, const std::string& path, json& out) {
  if (a.is_object() && b.is_object()) {
    for (const auto& [k, v] : a.items()) {
      Changes(v, b.contains(k) ? b[k] : json(), path + "/" + k, out);
    }
    for (const auto& [k, v] : b.items()) {
      if (!a.contains(k)) out.push_back({{"path", path + "/" + k}, {"from", nullptr}, {"to", v}});
    }
    return;
  }
  if (a != b) {
    out.push_back({{"path", path},
                   {"from", a.is_null() ? json(nullptr) : a},
                   {"to", b.is_null() ? json(nullptr) : b}});
  }
}

Response Diff(Context& ctx) {
  RequireProfile(ctx);
  const db::ProfileVersion a =
      RequireVersion(ctx, VersionNumber(ctx.RequiredQuery("from"), "from"), "from");
  const db::ProfileVersion b =
      RequireVersion(ctx, VersionNumber(ctx.RequiredQuery("to"), "to"), "to");
  json changes = json::array();
  Changes(a.Document(), b.Document(), "", changes);
  return JsonResponse(ctx.request, http::status::ok,
                      {{"profile", a.profile_name},
                       {"from", a.version},
                       {"to", b.version},
                       {"changes", changes},
                       {"patch", json::diff(a.Document(), b.Document())}});
}

Response Audit(Context& ctx) {
  const db::ProfileSummary p = RequireProfile(ctx);
  json items = json::array();
  for (const auto& e : ctx.store().AuditLog(p.name)) {
    items.push_back({{"at", times::FormatIsoUtc(e.at)},
                     {"actor", e.actor},
                     {"action", e.action},
                     {"details", e.details}});
  }
  return JsonResponse(ctx.request, http::status::ok, {{"profile", p.name}, {"audit", items}});
}

// Queues the re-check of stored measurements of this profile against a draft (a stored version
// that need not be active, or a document not stored at all): a job whose result tells how the
// verdicts would change (server/api/reevaluation.hpp).
Response ReevaluateRoute(Context& ctx) {
  const db::ProfileSummary p = RequireProfile(ctx);
  const json body = ctx.JsonBody();
  if (!body.is_object()) {
    throw ApiError(http::status::unprocessable_entity, "invalid_input",
                   "the body is an object with \"version\" or \"document\" and filters", "body");
  }
  const double deadline_seconds = body.contains("deadline")
                                      ? JobDeadlineField(body["deadline"])
                                      : DefaultJobDeadline(JobKind::kReevaluate);
  // What the job runs on: a draft document (kept in the job, checked now), or a stored version.
  db::NewJob job;
  job.kind = "reevaluate";
  job.owner = ctx.actor();
  job.profile = p.name;
  job.deadline_seconds = deadline_seconds;
  if (body.contains("document")) {
    ValidateDocument(body["document"], p.name, ctx.deadline);
    json doc = body["document"];
    doc["name"] = p.name;
    ParseProfile(doc, "document");
    job.request = {{"draft", "document"}, {"profile_version", nullptr}, {"document", doc}};
  } else if (body.contains("version")) {
    const db::ProfileVersion v =
        RequireVersion(ctx, VersionField(body["version"], "version"), "version");
    job.profile_version_id = v.id;
    job.request = {{"draft", v.version}, {"profile_version", v.version}};
  } else {
    throw ApiError(http::status::unprocessable_entity, "invalid_input",
                   "give \"version\": N (a stored version) or \"document\": {...} (a draft)",
                   "version");
  }
  db::MeasurementQuery q;
  q.profile = p.name;
  auto time_field = [&](const char* key) -> std::optional<db::Time> {
    if (!body.contains(key)) return std::nullopt;
    const auto t =
        body[key].is_string() ? times::ParseIsoTime(body[key].get<std::string>()) : std::nullopt;
    if (!t) {
      throw ApiError(http::status::unprocessable_entity, "invalid_input",
                     std::string(key) + ": an ISO-8601 time with a zone", key);
    }
    return t;
  };
  q.from = time_field("from");
  q.to = time_field("to");
  for (const std::string key : {"line", "test"}) {
    if (!body.contains(key)) continue;
    if (!body[key].is_string()) {
      throw ApiError(http::status::unprocessable_entity, "invalid_input",
                     key + ": must be a string", key);
    }
    (key == "line" ? q.line : q.test) = body[key].get<std::string>();
  }
  q.limit = kMaxReevaluated + 1;
  const std::vector<db::MeasurementRow> rows = ctx.store().ListMeasurements(q);
  if (rows.size() > kMaxReevaluated) {
    throw ApiError(http::status::unprocessable_entity, "too_many_measurements",
                   "more than " + std::to_string(kMaxReevaluated) +
                       " measurements match; narrow from/to, line or test",
                   "from");
  }
  // The units it re-checks are fixed now: units stored while it waits are not among them.
  json ids = json::array();
  for (const db::MeasurementRow& row : rows) ids.push_back(row.id);
  job.request["measurement_ids"] = std::move(ids);
  const std::int64_t id = ctx.app.lab().Submit(std::move(job));
  Response res =
      JsonResponse(ctx.request, http::status::accepted, *ctx.app.lab().Status(id, false));
  res.set(http::field::location, "/api/v1/lab/jobs/" + std::to_string(id));
  return res;
}

// Teach-in: the bands of one test derived from known-good stored units, as a new version of
// the profile (not active unless asked).
Response TeachInRoute(Context& ctx) {
  const db::ProfileSummary p = RequireProfile(ctx);
  const json body = ctx.JsonBody();
  auto invalid = [](const std::string& field, const std::string& message) {
    return ApiError(http::status::unprocessable_entity, "invalid_input", field + ": " + message,
                    field);
  };
  if (!body.is_object()) throw invalid("body", "must be an object");
  if (!body.contains("test") || !body["test"].is_string()) throw invalid("test", "is required");
  const std::string test = body["test"];
  // Checked before the work, so a bad comment costs nothing.
  std::string comment;
  if (body.contains("comment") && !body["comment"].is_null()) {
    if (!body["comment"].is_string()) throw invalid("comment", "must be a string");
    comment = OneLineNote(body["comment"], "comment", "what the version changes");
  }
  db::ProfileVersion base;
  if (body.contains("version")) {
    base = RequireVersion(ctx, VersionField(body["version"], "version"), "version");
  } else {
    const auto active = ctx.store().ActiveVersion(p.name);
    if (!active) {
      throw ApiError(http::status::conflict, "no_active_version",
                     "profile '" + p.name + "' has no active version; give \"version\"", "version");
    }
    base = *active;
  }
  Profile profile = ctx.app.benchmarks().Version(base)->profile;
  if (!profile.tests.contains(test)) {
    throw ApiError(http::status::not_found, "unknown_test",
                   "version " + std::to_string(base.version) + " has no test '" + test + "'",
                   "test");
  }
  db::MeasurementQuery q;
  q.profile = p.name;
  q.test = test;
  q.limit = 1001;
  if (body.contains("measurement_ids")) {
    if (!body["measurement_ids"].is_array()) throw invalid("measurement_ids", "must be an array");
    for (const json& id : body["measurement_ids"]) {
      if (!id.is_number_integer()) throw invalid("measurement_ids", "must be integers");
      q.ids.push_back(id);
    }
  }
  if (body.contains("serials")) {
    if (!body["serials"].is_array()) throw invalid("serials", "must be an array of strings");
    for (const json& serial : body["serials"]) {
      if (!serial.is_string()) throw invalid("serials", "must be an array of strings");
      q.serials.push_back(serial);
    }
  }
  if (q.ids.empty() && q.serials.empty()) {
    throw invalid("measurement_ids", "name the known-good units: measurement_ids or serials");
  }
  const auto rows = ctx.store().ListMeasurements(q);
  if (rows.size() > 1000) throw invalid("measurement_ids", "at most 1000 units");
  std::vector<Trace> good;
  std::vector<std::string> sources;
  for (const auto& row : rows) {
    good.push_back(ctx.store().GetMeasurement(row.id)->trace);
    sources.push_back("measurement " + std::to_string(row.id) + " (" + row.serial + ")");
  }
  TeachInOptions options;
  if (body.contains("k")) {
    if (!body["k"].is_number() || !(body["k"].get<double>() > 0)) throw invalid("k", "must be > 0");
    options.k = body["k"];
  }
  if (body.contains("window")) {
    if (!body["window"].is_number() || !(body["window"].get<double>() > 0)) {
      throw invalid("window", "must be > 0 seconds");
    }
    options.window = body["window"];
  }
  // Fewer than kMinTeachInUnits units, a unit of another grid or one that is not good input:
  // InputError naming the unit, answered 422.
  // One core, within the request's deadline: the worker pool, not this request, decides how
  // many heavy requests run at once.
  options.threads = 1;
  options.deadline = ctx.deadline;
  const TeachInResult taught = TeachIn(profile, test, good, sources, options);
  profile.tests.at(test).bands = taught.bands;
  db::NewProfileVersion v = db::NewProfileVersion::FromDocument(ProfileToJson(profile));
  v.author = ctx.actor();
  v.comment = !comment.empty() ? comment
                               : "teach-in of test '" + test + "' from " +
                                     std::to_string(rows.size()) + " units";
  v.created_at = ctx.now;
  db::Store& store = ctx.store();
  db::Transaction tx(store.database());
  const db::ProfileVersion stored = store.AddProfileVersion(p.name, v);
  const bool activate = body.value("activate", false);
  if (activate) store.ActivateVersion(p.name, stored.version, ctx.actor(), ctx.now);
  tx.Commit();
  Response res = JsonResponse(ctx.request, http::status::created,
                              {{"profile", p.name},
                               {"version", stored.version},
                               {"based_on", base.version},
                               {"active", activate},
                               {"units", rows.size()},
                               {"teach_in", TeachInToJson(taught)}});
  res.set(http::field::location,
          "/api/v1/profiles/" + p.name + "/versions/" + std::to_string(stored.version));
  return res;
}

}  // namespace

void AddProfileRoutes(std::vector<Route>& routes) {
  using db::Role;
  const auto get = http::verb::get, post = http::verb::post;
  routes.push_back({get, "/api/v1/profiles", Role::kViewer, List, false, "list profiles"});
  // Heavy: an import or a new version simulates every test's benchmark (ValidateDocument).
  routes.push_back({post, "/api/v1/profiles", Role::kEngineer, Create, false,
                    "import a document as a new profile", true});
  routes.push_back(
      {get, "/api/v1/profiles/{name}", Role::kViewer, Get, false, "a profile and its versions"});
  routes.push_back({post, "/api/v1/profiles/{name}/versions", Role::kEngineer, AddVersion, false,
                    "add a version", true});
  routes.push_back({get, "/api/v1/profiles/{name}/versions/{version}", Role::kViewer, GetVersion,
                    false, "export a version"});
  routes.push_back({get, "/api/v1/profiles/{name}/active", Role::kViewer, GetActive, false,
                    "export the active version"});
  routes.push_back({post, "/api/v1/profiles/{name}/activate", Role::kEngineer, Activate, false,
                    "activate a version"});
  routes.push_back(
      {get, "/api/v1/profiles/{name}/diff", Role::kViewer, Diff, false, "diff two versions"});
  routes.push_back(
      {get, "/api/v1/profiles/{name}/audit", Role::kViewer, Audit, false, "the audit log"});
  routes.push_back({post, "/api/v1/profiles/{name}/reevaluate", Role::kEngineer, ReevaluateRoute,
                    false, "re-check stored measurements against a draft (a background job)",
                    true});
  routes.push_back({post, "/api/v1/profiles/{name}/teach-in", Role::kEngineer, TeachInRoute, false,
                    "derive a test's bands from known-good units (a new version)", true});
}

}  // namespace epsqc::api
