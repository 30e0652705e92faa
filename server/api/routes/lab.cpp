// The model lab on stored measurements, as background jobs.
//
//   POST /api/v1/lab/jobs              engineer+ {"kind": "compare"|"diagnose"|"fit", "profile",
//                                                 "version"?, "measurement_ids"? | "serials"?,
//                                                 "free"? (fit), "parameters"? (diagnose),
//                                                 "deadline"? [s]}
//   DELETE /api/v1/lab/jobs/{id}       engineer+ cancel it, queued or running
//   GET  /api/v1/lab/jobs              engineer+ all jobs, newest first
//   GET  /api/v1/lab/jobs/{id}         engineer+ state, progress, and the result when done
//   POST /api/v1/lab/jobs/{id}/apply   engineer+ {"candidate"?: 0, "activate"?: false,
//                                                 "force"?: false}: a new profile version
//   GET  /api/v1/lab/jobs/{id}/overlay engineer+ ?candidate=K&measurement=ID: measured, the
//                                                 model before and after, as time series

#include "core/common/error.hpp"
#include "core/ident/measurements.hpp"
#include "core/lab/history.hpp"
#include "core/lab/overlay.hpp"
#include "server/api/app.hpp"
#include "server/api/benchmark_cache.hpp"
#include "server/api/lab_jobs.hpp"

namespace epsqc::api {
namespace {

using nlohmann::json;

constexpr std::size_t kMaxRuns = 50;

[[noreturn]] void Invalid(const std::string& field, const std::string& message) {
  throw ApiError(http::status::unprocessable_entity, "invalid_input", field + ": " + message,
                 field);
}

std::vector<std::string> StringList(const json& body, const std::string& key) {
  std::vector<std::string> out;
  if (!body.contains(key)) return out;
  if (!body[key].is_array()) Invalid(key, "must be an array of strings");
  for (const json& v : body[key]) {
    if (!v.is_string() || v.get<std::string>().empty()) Invalid(key, "must be an array of strings");
    out.push_back(v);
  }
  return out;
}

// A lab job's request as the route checks it; stored as a db::NewJob (what it runs on), and
// run by whichever daemon's worker claims it (server/api/lab_jobs.hpp).
struct LabRequest {
  JobKind kind = JobKind::kCompare;
  std::string owner;
  db::ProfileVersion version;
  Profile profile;
  std::vector<std::int64_t> measurement_ids;
  std::vector<Measurement> runs;  // checked here, so a bad request fails now, not in the job
  std::vector<std::string> free;
  bool parameters = true;
  double deadline_seconds = 30;
};

Response Submit(Context& ctx) {
  const json body = ctx.JsonBody();
  if (!body.is_object()) Invalid("body", "must be an object");
  auto job = std::make_shared<LabRequest>();
  const std::string kind = body.value("kind", "");
  if (kind == "compare") {
    job->kind = JobKind::kCompare;
  } else if (kind == "diagnose") {
    job->kind = JobKind::kDiagnose;
  } else if (kind == "fit") {
    job->kind = JobKind::kFit;
  } else {
    Invalid("kind", "must be compare, diagnose or fit");
  }
  // The body's own bounds first, before any lookup in the store.
  if (body.contains("deadline")) {  // seconds; bounded so no request can hold a core longer
    job->deadline_seconds = JobDeadlineField(body["deadline"]);
  } else {
    job->deadline_seconds = DefaultJobDeadline(job->kind);
  }
  if (body.contains("parameters")) {
    if (!body["parameters"].is_boolean()) Invalid("parameters", "must be true or false");
    job->parameters = body["parameters"];
  }
  if (!body.contains("profile") || !body["profile"].is_string()) {
    Invalid("profile", "is required (a profile name)");
  }
  const std::string profile = body["profile"];
  db::Store& store = ctx.store();
  if (!store.GetProfile(profile)) {
    throw ApiError(http::status::not_found, "unknown_profile", "no profile '" + profile + "'",
                   "profile");
  }
  std::optional<db::ProfileVersion> version;
  if (body.contains("version")) {
    version = store.GetVersion(profile, VersionField(body["version"], "version"));
    if (!version) {
      throw ApiError(http::status::not_found, "unknown_version",
                     "profile '" + profile + "' has no version " + body["version"].dump(),
                     "version");
    }
  } else {
    version = store.ActiveVersion(profile);
    if (!version) {
      throw ApiError(http::status::conflict, "no_active_version",
                     "profile '" + profile + "' has no active version; name one", "version");
    }
  }
  job->version = *version;
  job->profile = ctx.app.benchmarks().Version(*version)->profile;
  job->owner = ctx.actor();

  db::MeasurementQuery q;
  q.profile = profile;
  q.limit = kMaxRuns + 1;
  if (body.contains("measurement_ids")) {
    if (!body["measurement_ids"].is_array()) Invalid("measurement_ids", "must be an array of ids");
    for (const json& id : body["measurement_ids"]) {
      if (!id.is_number_integer() || id.get<std::int64_t>() <= 0) {
        Invalid("measurement_ids", "must be an array of positive integers");
      }
      q.ids.push_back(id);
    }
  }
  q.serials = StringList(body, "serials");
  if (q.ids.empty() && q.serials.empty()) {
    Invalid("measurement_ids", "name the measurements: measurement_ids or serials");
  }
  const auto rows = store.ListMeasurements(q);
  if (rows.size() > kMaxRuns) {
    Invalid(q.ids.empty() ? "serials" : "measurement_ids",
            "more than " + std::to_string(kMaxRuns) + " measurements; pick fewer");
  }
  for (std::int64_t id : q.ids) {
    const bool found = std::any_of(rows.begin(), rows.end(), [&](auto& r) { return r.id == id; });
    if (!found) {
      throw ApiError(http::status::not_found, "unknown_measurement",
                     "no measurement " + std::to_string(id) + " of profile '" + profile + "'",
                     "measurement_ids");
    }
  }
  if (rows.empty()) {
    throw ApiError(http::status::not_found, "unknown_measurement",
                   "no measurement of these serials in profile '" + profile + "'", "serials");
  }
  for (const auto& row : rows) {
    const auto m = store.GetMeasurement(row.id);
    job->measurement_ids.push_back(row.id);
    // Checked against the job's profile version: the test must exist in it.
    job->runs.push_back(
        CheckMeasurement(job->profile, m->trace, "measurement " + std::to_string(row.id)));
  }
  if (job->kind == JobKind::kFit) {
    job->free = StringList(body, "free");
    if (job->free.empty()) Invalid("free", "name the parameters to fit, e.g. [\"lugre_worm.F_C\"]");
    for (const std::string& name : job->free) {
      job->profile.model.ParameterIndex(name, "request", "field free");
    }
  }
  db::NewJob stored;
  stored.kind = std::string(JobKindName(job->kind));
  stored.owner = job->owner;
  stored.profile = job->version.profile_name;
  stored.profile_version_id = job->version.id;
  stored.deadline_seconds = job->deadline_seconds;
  stored.request = {{"profile_version", job->version.version},
                    {"measurement_ids", job->measurement_ids}};
  if (job->kind == JobKind::kFit) stored.request["free"] = job->free;
  if (job->kind == JobKind::kDiagnose) stored.request["parameters"] = job->parameters;
  const std::int64_t id = ctx.app.lab().Submit(std::move(stored));
  Response res =
      JsonResponse(ctx.request, http::status::accepted, *ctx.app.lab().Status(id, false));
  res.set(http::field::location, "/api/v1/lab/jobs/" + std::to_string(id));
  return res;
}

Response List(Context& ctx) {
  return JsonResponse(ctx.request, http::status::ok, {{"jobs", ctx.app.lab().List()}});
}

Response Status(Context& ctx) {
  const std::int64_t id = ParseId(ctx.path.at("id"), "id");
  const auto status = ctx.app.lab().Status(id, true);
  if (!status) {
    throw ApiError(http::status::not_found, "unknown_job",
                   "no lab job " + std::to_string(id) + " (the oldest ended jobs past " +
                       std::to_string(kKeptJobs) + " are forgotten)",
                   "id");
  }
  return JsonResponse(ctx.request, http::status::ok, *status);
}

// 200 with the job `cancelled` when it was queued; 202 with it still `running` (and
// `cancel_requested_by`) when it was running: it ends `cancelled` within moments.
Response Cancel(Context& ctx) {
  const std::int64_t id = ParseId(ctx.path.at("id"), "id");
  const auto [status, ended] = ctx.app.lab().Cancel(id, ctx.actor());
  return JsonResponse(ctx.request, ended ? http::status::ok : http::status::accepted, status);
}

// The stored job and its version, for apply and overlay: 404 for an unknown job, 409 unless it
// is done and of a kind that simulates a lab model.
struct DoneJob {
  db::JobRow row;
  JobKind kind = JobKind::kCompare;
  db::ProfileVersion version;
  Profile profile;
};

DoneJob RequireDoneJob(Context& ctx, std::int64_t id, const std::string& what) {
  auto row = ctx.app.lab().Find(id);
  if (!row) {
    throw ApiError(http::status::not_found, "unknown_job",
                   "no lab job " + std::to_string(id) + " (the oldest ended jobs past " +
                       std::to_string(kKeptJobs) + " are forgotten)",
                   "id");
  }
  DoneJob job;
  job.kind = ParseJobKind(row->kind).value();
  if (job.kind == JobKind::kReevaluate) {
    throw ApiError(http::status::conflict,
                   what == "apply" ? "nothing_to_apply" : "nothing_to_overlay",
                   "a reevaluate job checks units against a draft; it changes and simulates no "
                   "lab model");
  }
  if (row->state != "done") {
    throw ApiError(http::status::conflict, "job_not_done",
                   "job " + std::to_string(id) + " is " + row->state + "; only a done job can " +
                       (what == "apply" ? "be applied" : "be overlaid"),
                   "id");
  }
  if (!row->artifacts.is_object() || !row->profile_version_id) {
    throw ApiError(http::status::conflict, "nothing_to_" + what,
                   "job " + std::to_string(id) + " kept no result to " + what, "id");
  }
  const auto version = ctx.store().GetVersion(*row->profile_version_id);
  if (!version) throw std::runtime_error("job " + std::to_string(id) + ": its version is gone");
  job.version = *version;
  job.profile = ctx.app.benchmarks().Version(*version)->profile;
  job.row = std::move(*row);
  return job;
}

// A model stored in a job's artifacts, as a model of the job's profile (parsed and checked as
// any profile document).
Model ArtifactModel(const DoneJob& job, const json& model, const std::string& source) {
  json doc = job.version.Document();
  doc["model"] = model;
  return ParseProfile(doc, source).model;
}

// The job's stored traces (all its runs, or those named), checked against its profile.
std::vector<Measurement> JobRuns(Context& ctx, const DoneJob& job,
                                 const std::vector<std::int64_t>& ids) {
  std::vector<Measurement> runs;
  for (std::int64_t id : ids) {
    const auto m = ctx.store().GetMeasurement(id);
    if (!m) throw std::runtime_error("measurement " + std::to_string(id) + " is gone");
    runs.push_back(CheckMeasurement(job.profile, m->trace, "measurement " + std::to_string(id)));
  }
  return runs;
}

std::map<std::string, double> ArtifactNoise(const DoneJob& job) {
  return job.row.artifacts.value("noise", std::map<std::string, double>{});
}

// A done diagnose or fit job's result as a new version of its profile. From the stored
// artifacts (the candidate's fitted model, its change), so any daemon applies a job any daemon
// ran; the history's errors before and after are computed on the job's runs. A result becomes
// a version once: the mark and the version commit together.
Response Apply(Context& ctx) {
  const std::int64_t id = ParseId(ctx.path.at("id"), "id");
  const json body = ctx.request.body().empty() ? json::object() : ctx.JsonBody();
  if (!body.is_object()) Invalid("body", "must be an object");
  const DoneJob job = RequireDoneJob(ctx, id, "apply");
  if (job.kind == JobKind::kCompare) {
    throw ApiError(http::status::conflict, "nothing_to_apply",
                   "a compare job changes no model; run diagnose or fit");
  }
  if (job.row.applied_version) {
    throw ApiError(http::status::conflict, "already_applied",
                   "job " + std::to_string(id) + " is applied already (version " +
                       std::to_string(*job.row.applied_version) + ")");
  }
  json artifact;
  if (job.kind == JobKind::kDiagnose) {
    const json& candidates = job.row.artifacts.at("candidates");
    const int index = body.value("candidate", 0);
    if (index < 0 || index >= static_cast<int>(candidates.size())) {
      Invalid("candidate", "no candidate " + std::to_string(index) + " (there are " +
                               std::to_string(candidates.size()) + ")");
    }
    artifact = candidates[static_cast<std::size_t>(index)];
    if (!artifact.value("decisive", false) && !body.value("force", false)) {
      throw ApiError(http::status::unprocessable_entity, "not_decisive",
                     "candidate " + std::to_string(index) + " (" +
                         artifact.value("change", std::string()) +
                         ") does not improve the model decisively; \"force\": true applies it "
                         "anyway",
                     "candidate");
    }
  } else {
    artifact = job.row.artifacts.at("fit");
  }
  const std::string change = artifact.value("change", std::string());
  Profile profile = job.profile;
  const Model model = ArtifactModel(job, artifact.at("model"), "lab job " + std::to_string(id));
  ApplyModel(
      profile, model, change,
      JobRuns(ctx, job, job.row.request.value("measurement_ids", std::vector<std::int64_t>{})),
      ArtifactNoise(job));
  db::NewProfileVersion v = db::NewProfileVersion::FromDocument(ProfileToJson(profile));
  v.author = ctx.actor();
  v.comment = "lab job " + std::to_string(id) + ": " + change;
  v.created_at = ctx.now;
  db::Store& store = ctx.store();
  db::Transaction tx(store.database());
  const db::ProfileVersion stored = store.AddProfileVersion(job.version.profile_name, v);
  if (!store.MarkJobApplied(id, stored.version)) {
    // Applied meanwhile (another request, maybe through another daemon): this version is not
    // kept, the transaction rolls back.
    throw ApiError(http::status::conflict, "already_applied",
                   "job " + std::to_string(id) + " is applied already");
  }
  const bool activate = body.value("activate", false);
  if (activate) store.ActivateVersion(stored.profile_name, stored.version, ctx.actor(), ctx.now);
  tx.Commit();
  Response res = JsonResponse(ctx.request, http::status::created,
                              {{"profile", stored.profile_name},
                               {"version", stored.version},
                               {"active", activate},
                               {"change", change}});
  res.set(http::field::location, "/api/v1/profiles/" + stored.profile_name + "/versions/" +
                                     std::to_string(stored.version));
  return res;
}

// Most runs one overlay shows: its answer stays a few MB (8 runs x 4000 points x 7 series of
// two channels).
constexpr std::size_t kMaxOverlayRuns = 8;

// `candidate` of the query: an index 0..999999 (digits only); ApiError 400 naming it otherwise.
// Whether the job has that candidate is the caller's check (422).
int OverlayCandidateParam(const std::string& text) {
  const bool digits =
      !text.empty() && text.size() <= 6 &&
      std::all_of(text.begin(), text.end(), [](char c) { return c >= '0' && c <= '9'; });
  if (!digits) {
    throw ApiError(http::status::bad_request, "bad_parameter",
                   text.size() > 6 ? "candidate: has " + std::to_string(text.size()) +
                                         " characters; an index has at most 6 digits"
                                   : "candidate: '" + text + "' is not an index 0, 1, 2, ...",
                   "candidate");
  }
  return std::stoi(text);
}

// The measured channels of a done job's runs with the profile's model before and the changed
// model after, as time series (core/lab/overlay.hpp); docs/http-api.md "Lab jobs".
Response OverlayRoute(Context& ctx) {
  const std::int64_t id = ParseId(ctx.path.at("id"), "id");
  std::optional<int> candidate;
  if (ctx.query.contains("candidate")) candidate = OverlayCandidateParam(ctx.query.at("candidate"));
  std::optional<std::int64_t> measurement;
  if (ctx.query.contains("measurement")) {
    measurement = ParseId(ctx.query.at("measurement"), "measurement");
  }
  const DoneJob job = RequireDoneJob(ctx, id, "overlay");
  const std::vector<std::int64_t> job_ids =
      job.row.request.value("measurement_ids", std::vector<std::int64_t>{});

  // The model after, and the noise the lab scaled its deviations by.
  std::optional<Model> after;
  json after_model = nullptr;
  const std::map<std::string, double> noise = ArtifactNoise(job);
  if (job.kind == JobKind::kDiagnose) {
    const json& candidates = job.row.artifacts.at("candidates");
    const int count = static_cast<int>(candidates.size());
    if (candidate && *candidate >= count) {
      Invalid("candidate", "no candidate " + std::to_string(*candidate) + " (there are " +
                               std::to_string(count) + ")");
    }
    if (!candidate && count > 0) candidate = 0;
    if (candidate) {
      // The candidate's fitted model: what applying it stores as the profile's model.
      const json& o = candidates[static_cast<std::size_t>(*candidate)];
      after = ArtifactModel(job, o.at("model"), "lab job " + std::to_string(id));
      after_model = {{"candidate", *candidate},
                     {"change", o.value("change", std::string())},
                     {"stage", o.value("stage", json())},
                     {"decisive", o.value("decisive", false)}};
    }
  } else if (job.kind == JobKind::kFit) {
    if (candidate) Invalid("candidate", "a fit job has no candidates; its after is the fit");
    // The profile's model with the fitted values: what the apply route stores.
    const json& fit = job.row.artifacts.at("fit");
    after = ArtifactModel(job, fit.at("model"), "lab job " + std::to_string(id));
    after_model = {{"candidate", nullptr},
                   {"change", fit.value("change", std::string())},
                   {"stage", nullptr},
                   {"decisive", nullptr}};
  } else {
    if (candidate) Invalid("candidate", "a compare job has no candidates and no after");
  }

  // The runs shown: the one named, else the first kMaxOverlayRuns.
  std::vector<std::size_t> shown;
  if (measurement) {
    const auto it = std::find(job_ids.begin(), job_ids.end(), *measurement);
    if (it == job_ids.end()) {
      Invalid("measurement", "job " + std::to_string(id) + " did not run on measurement " +
                                 std::to_string(*measurement) + " (see its measurement_ids)");
    }
    shown.push_back(static_cast<std::size_t>(it - job_ids.begin()));
  } else {
    for (std::size_t r = 0; r < job_ids.size() && r < kMaxOverlayRuns; ++r) shown.push_back(r);
  }

  const std::string key = std::to_string(id) + "/" +
                          (candidate ? std::to_string(*candidate) : std::string("-")) + "/" +
                          (measurement ? std::to_string(*measurement) : std::string("-"));
  if (const auto cached = ctx.app.lab().CachedOverlay(key)) {
    return JsonResponse(ctx.request, http::status::ok, *cached);
  }

  std::vector<std::int64_t> shown_ids, left_out;
  for (std::size_t r : shown) shown_ids.push_back(job_ids[r]);
  const std::vector<Measurement> runs = JobRuns(ctx, job, shown_ids);
  for (std::int64_t m : job_ids) {
    if (std::find(shown_ids.begin(), shown_ids.end(), m) == shown_ids.end()) left_out.push_back(m);
  }
  db::MeasurementQuery q;
  q.ids = shown_ids;
  q.limit = shown_ids.size();
  std::map<std::int64_t, std::string> serials;
  for (const auto& row : ctx.store().ListMeasurements(q)) serials[row.id] = row.serial;

  // Within the request's deadline (DeadlineExceeded: 503); the job is done, nothing cancels it.
  OverlayOptions options;
  options.simulation.deadline = ctx.deadline;
  const epsqc::Overlay overlay =
      ComputeOverlay(job.profile, runs, after ? &*after : nullptr, noise, options);
  json out_runs = json::array();
  for (std::size_t k = 0; k < overlay.runs.size(); ++k) {
    json run = RunOverlayToJson(overlay.runs[k]);
    run["measurement_id"] = shown_ids[k];
    const auto it = serials.find(shown_ids[k]);
    run["serial"] = it == serials.end() ? json(nullptr) : json(it->second);
    out_runs.push_back(std::move(run));
  }
  auto body = std::make_shared<const json>(
      json{{"job", id},
           {"kind", job.row.kind},
           {"profile", job.version.profile_name},
           {"profile_version", job.version.version},
           {"after_model", after_model},
           {"after_error", overlay.after_error.empty() ? json(nullptr) : json(overlay.after_error)},
           {"max_points", options.max_points},
           {"decimation", "uniform"},
           {"measurement_ids", shown_ids},
           {"left_out", left_out},
           {"runs", std::move(out_runs)}});
  ctx.app.lab().KeepOverlay(key, body);
  return JsonResponse(ctx.request, http::status::ok, *body);
}

}  // namespace

void AddLabRoutes(std::vector<Route>& routes) {
  using db::Role;
  routes.push_back({http::verb::post, "/api/v1/lab/jobs", Role::kEngineer, Submit, false,
                    "start a compare, diagnose or fit job"});
  routes.push_back(
      {http::verb::get, "/api/v1/lab/jobs", Role::kEngineer, List, false, "list lab jobs"});
  routes.push_back({http::verb::get, "/api/v1/lab/jobs/{id}", Role::kEngineer, Status, false,
                    "a job's progress and result"});
  routes.push_back({http::verb::delete_, "/api/v1/lab/jobs/{id}", Role::kEngineer, Cancel, false,
                    "cancel a queued or running job"});
  routes.push_back({http::verb::post, "/api/v1/lab/jobs/{id}/apply", Role::kEngineer, Apply, false,
                    "apply a job's result as a new profile version", true});
  routes.push_back({http::verb::get, "/api/v1/lab/jobs/{id}/overlay", Role::kEngineer, OverlayRoute,
                    false, "a done job's runs: measured and the model before and after", true});
}

}  // namespace epsqc::api
