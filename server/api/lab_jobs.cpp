#include "server/api/lab_jobs.hpp"

#include <unistd.h>

#include "core/common/error.hpp"
#include "core/common/format.hpp"
#include "core/ident/fit_profile.hpp"
#include "core/ident/measurements.hpp"
#include "core/lab/compare.hpp"
#include "core/lab/history.hpp"
#include "server/api/app.hpp"
#include "server/api/benchmark_cache.hpp"
#include "server/api/reevaluation.hpp"

namespace epsqc::api {

using nlohmann::json;

namespace {

bool Ended(const std::string& state) {
  return state == "done" || state == "failed" || state == "cancelled";
}

// This daemon as a worker: host, pid and start time, so a restarted daemon (same host and
// pid, after a container restart) is another worker than the one that died.
std::string WorkerName(db::Time now) {
  char host[256] = {};
  if (::gethostname(host, sizeof host - 1) != 0) host[0] = '\0';
  return std::string(host) + ":" + std::to_string(::getpid()) + ":" +
         std::to_string(now.time_since_epoch().count());
}

// The model of a profile as its document writes it (ProfileToJson), for a job's artifacts.
json ModelJson(const Profile& profile, const Model& model) {
  Profile copy = profile;
  copy.model = model;
  return ProfileToJson(copy).at("model");
}

}  // namespace

std::string_view JobKindName(JobKind kind) {
  switch (kind) {
    case JobKind::kCompare:
      return "compare";
    case JobKind::kDiagnose:
      return "diagnose";
    case JobKind::kFit:
      return "fit";
    case JobKind::kReevaluate:
      return "reevaluate";
  }
  return "?";
}

std::optional<JobKind> ParseJobKind(std::string_view name) {
  for (JobKind k : {JobKind::kCompare, JobKind::kDiagnose, JobKind::kFit, JobKind::kReevaluate}) {
    if (JobKindName(k) == name) return k;
  }
  return std::nullopt;
}

double DefaultJobDeadline(JobKind kind) {
  switch (kind) {
    case JobKind::kCompare:
      return 60;
    case JobKind::kDiagnose:
      return DiagnoseOptions{}.deadline_seconds;
    case JobKind::kFit:
      return 120;
    case JobKind::kReevaluate:
      return 300;
  }
  return 30;
}

double JobDeadlineField(const json& value) {
  if (!value.is_number() || !(value.get<double>() > 0) ||
      !(value.get<double>() <= kMaxJobDeadline)) {
    throw ApiError(http::status::unprocessable_entity, "invalid_input",
                   "deadline: must be a number of seconds in (0, " +
                       std::to_string(static_cast<int>(kMaxJobDeadline)) + "]",
                   "deadline");
  }
  return value.get<double>();
}

json JobStatusJson(const db::JobRow& job, bool with_result) {
  const json& request = job.request;
  json j = {{"id", job.id},
            {"kind", job.kind},
            {"state", job.state},
            {"progress", job.progress},
            {"progress_text", job.progress_text},
            {"owner", job.owner},
            {"profile", job.profile},
            // A re-evaluation of a document draft runs on no stored version.
            {"profile_version", request.value("profile_version", json())},
            {"created_at", times::FormatIsoUtc(job.created_at)}};
  const json ids = request.value("measurement_ids", json::array());
  if (job.kind == "reevaluate") {
    j["draft"] = request.value("draft", json());
    j["measurements"] = ids.size();  // thousands of ids: not listed
  } else {
    j["measurement_ids"] = ids;
  }
  if (job.state != "queued" && job.started_at)
    j["started_at"] = times::FormatIsoUtc(*job.started_at);
  if (Ended(job.state) && job.finished_at) j["finished_at"] = times::FormatIsoUtc(*job.finished_at);
  j["deadline_seconds"] = job.deadline_seconds;
  if (job.state == "running" && job.cancel_requested_by) {
    j["cancel_requested_by"] = *job.cancel_requested_by;
  }
  if (const json free = request.value("free", json::array()); !free.empty()) j["free"] = free;
  if (!job.error.is_null()) j["error"] = job.error;
  j["applied_version"] = job.applied_version ? json(*job.applied_version) : json(nullptr);
  j["attempts"] = job.attempts;  // > 1: its first worker stopped and another ran it again
  if (with_result && job.state == "done") j["result"] = job.result;
  return j;
}

LabJobs::LabJobs(App& app, int workers, std::size_t max_queued)
    : app_(app), worker_(WorkerName(app.Now())), max_queued_(std::max<std::size_t>(1, max_queued)) {
  for (int i = 0; i < std::max(1, workers); ++i) workers_.emplace_back([this] { Work(); });
  beater_ = std::thread([this] { Beat(); });
}

LabJobs::~LabJobs() { Shutdown(); }

void LabJobs::Shutdown() {
  {
    std::lock_guard lock(mutex_);
    if (stopping_ && workers_.empty()) return;
    stopping_ = true;
    for (auto& [id, job] : running_) {
      std::lock_guard job_lock(job->mutex);
      job->requeue = true;
      job->cancel = true;
    }
  }
  wake_.notify_all();
  beat_wake_.notify_all();
  for (auto& t : workers_) {
    if (t.joinable()) t.join();
  }
  workers_.clear();
  if (beater_.joinable()) beater_.join();
}

std::int64_t LabJobs::Submit(db::NewJob job) {
  {
    std::lock_guard lock(mutex_);
    if (stopping_) {
      throw ApiError(http::status::service_unavailable, "stopping",
                     "the daemon is stopping; submit the job again after it restarts");
    }
  }
  job.created_at = app_.Now();
  StoreLease lease(app_);
  const auto id = lease.store().EnqueueJob(job, max_queued_);
  if (!id) {
    throw ApiError(http::status::too_many_requests, "queue_full",
                   std::to_string(max_queued_) +
                       " lab jobs are waiting already (the limit); retry later, or cancel one "
                       "(DELETE /api/v1/lab/jobs/{id})")
        .RetryAfter(5);
  }
  lease.store().PruneJobs(kKeptJobs);
  app_.metrics().CountJob("queued");
  wake_.notify_one();
  return *id;
}

std::pair<json, bool> LabJobs::Cancel(std::int64_t id, const std::string& by) {
  db::JobCancel c;
  {
    StoreLease lease(app_);
    c = lease.store().CancelJob(id, by, app_.Now());
  }
  if (!c.found) {
    throw ApiError(http::status::not_found, "unknown_job", "no lab job " + std::to_string(id),
                   "id");
  }
  if (c.state_before == "running") {
    // On this daemon: stop it now rather than at the next heartbeat.
    std::lock_guard lock(mutex_);
    if (const auto it = running_.find(id); it != running_.end()) {
      std::lock_guard job_lock(it->second->mutex);
      if (it->second->cancelled_by.empty()) it->second->cancelled_by = by;
      it->second->cancel = true;
    }
    return {*Status(id, false), false};
  }
  if (c.state_before != "queued") {
    throw ApiError(http::status::conflict, "job_finished",
                   "job " + std::to_string(id) + " is " + c.state_before + " already", "id");
  }
  app_.metrics().CountJob("cancelled");
  return {*Status(id, false), true};
}

std::optional<json> LabJobs::Status(std::int64_t id, bool with_result) {
  StoreLease lease(app_);
  const auto job = lease.store().GetJob(id, with_result);
  if (!job) return std::nullopt;
  return JobStatusJson(*job, with_result);
}

json LabJobs::List() {
  StoreLease lease(app_);
  json out = json::array();
  for (const db::JobRow& job : lease.store().ListJobs(kKeptJobs)) {
    out.push_back(JobStatusJson(job, false));
  }
  return out;
}

std::optional<db::JobRow> LabJobs::Find(std::int64_t id) {
  StoreLease lease(app_);
  return lease.store().GetJob(id, true);
}

void LabJobs::Work() {
  for (;;) {
    {
      std::lock_guard lock(mutex_);
      if (stopping_) return;
    }
    std::optional<db::JobRow> row;
    try {
      StoreLease lease(app_);
      const db::Time now = app_.Now();
      row = lease.store().ClaimJob(worker_, now, now - kJobLease, kJobMaxAttempts);
    } catch (const std::exception&) {
      // The database cannot be reached now (a PostgreSQL restart): try again at the next poll.
    }
    if (row) {
      app_.metrics().CountJob("running");
      Run(*row);
      continue;
    }
    // Nothing to do: wait for a job submitted here, or poll for one submitted elsewhere or
    // left by a worker that died.
    std::unique_lock lock(mutex_);
    if (!stopping_) wake_.wait_for(lock, kJobHeartbeat);  // a Submit here wakes it at once
  }
}

void LabJobs::Beat() {
  for (;;) {
    std::vector<std::shared_ptr<Running>> jobs;
    {
      std::unique_lock lock(mutex_);
      beat_wake_.wait_for(lock, kJobHeartbeat, [&] { return stopping_; });
      // Stopping: the running jobs go back to the queue, nothing more to renew.
      if (stopping_) return;
      for (const auto& [id, job] : running_) jobs.push_back(job);
    }
    if (jobs.empty()) continue;
    try {
      StoreLease lease(app_);
      for (const auto& job : jobs) {
        double progress;
        std::string text;
        {
          std::lock_guard lock(job->mutex);
          progress = job->progress;
          text = job->progress_text;
        }
        const db::JobBeat beat =
            lease.store().HeartbeatJob(job->id, worker_, app_.Now(), progress, text);
        std::lock_guard lock(job->mutex);
        if (!beat.ours) {
          // Another worker took it (this daemon missed its lease): its work no longer counts.
          job->lost = true;
          job->cancel = true;
        } else if (beat.cancel_requested_by && !job->cancel) {
          job->cancelled_by = *beat.cancel_requested_by;
          job->cancel = true;
        }
      }
    } catch (const std::exception&) {
      // Not written this time; a job unbeaten for kJobLease is taken by another worker.
    }
  }
}

void LabJobs::Run(const db::JobRow& row) {
  auto running = std::make_shared<Running>();
  running->id = row.id;
  {
    std::lock_guard lock(mutex_);
    running_[row.id] = running;
  }
  const auto started = std::chrono::steady_clock::now();
  json result, error, artifacts;
  // Compare and fit stop at the job's deadline with DeadlineExceeded (a diagnosis stops its
  // search there and answers partial); every kind stops at once when cancelled.
  SimulationOptions simulation = LabSimulationOptions();
  simulation.deadline = started + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                                      std::chrono::duration<double>(row.deadline_seconds));
  simulation.cancel = &running->cancel;
  const auto progress = [&](double share, std::string text) {
    std::lock_guard lock(running->mutex);
    running->progress = share;
    running->progress_text = std::move(text);
  };
  try {
    StoreLease lease(app_);  // the job's reads, on a connection of the daemon's pool
    db::Store& store = lease.store();
    const JobKind kind = ParseJobKind(row.kind).value();
    const json& request = row.request;
    std::optional<db::ProfileVersion> version;
    if (row.profile_version_id) {
      version = store.GetVersion(*row.profile_version_id);
      if (!version) throw InputError("", "job", "its profile version is gone");
    }
    std::vector<std::int64_t> ids = request.value("measurement_ids", std::vector<std::int64_t>{});
    if (kind == JobKind::kReevaluate) {
      ReevaluationInput input;
      input.draft_label = request.value("draft", json());
      input.draft = request.contains("document")
                        ? ParseProfile(request["document"], "job " + std::to_string(row.id))
                        : app_.benchmarks().Version(version.value())->profile;
      db::MeasurementQuery q;
      q.ids = ids;
      q.limit = ids.size() + 1;
      input.rows = ids.empty() ? std::vector<db::MeasurementRow>{} : store.ListMeasurements(q);
      const std::size_t total = input.rows.size();
      result = Reevaluate(row.profile, input, store, simulation.deadline, running->cancel,
                          [&](std::size_t done) {
                            progress(total > 0 ? static_cast<double>(done) / total : 1,
                                     "re-evaluated " + std::to_string(done) + " of " +
                                         std::to_string(total) + " measurements");
                          });
    } else {
      const Profile profile = app_.benchmarks().Version(version.value())->profile;
      // The stored traces, checked against the job's profile version as at submission.
      std::vector<Measurement> runs;
      for (std::int64_t id : ids) {
        const auto m = store.GetMeasurement(id);
        if (!m) throw InputError("", "job", "measurement " + std::to_string(id) + " is gone");
        runs.push_back(CheckMeasurement(profile, m->trace, "measurement " + std::to_string(id)));
      }
      switch (kind) {
        case JobKind::kCompare: {
          CompareOptions options;
          options.simulation = simulation;
          result = CompareToJson(RunCompare(profile, runs, options));
          artifacts = {{"noise", EstimateNoise(runs)}};
          break;
        }
        case JobKind::kDiagnose: {
          DiagnoseOptions options;
          options.parameters = request.value("parameters", true);
          options.deadline_seconds = row.deadline_seconds;
          options.cancel = &running->cancel;
          options.progress = [&](const DiagnoseProgress& p) {
            progress(p.total > 0 ? static_cast<double>(p.done) / p.total : 0,
                     p.stage + ": candidate " + std::to_string(p.done) + " of " +
                         std::to_string(p.total) + " (" + p.last + ")" +
                         (p.best.empty() ? "" : ", best so far: " + p.best));
          };
          const Diagnosis d = Diagnose(profile, runs, options);
          result = DiagnosisToJson(d);
          // What applying or overlaying a candidate needs, from any daemon.
          json candidates = json::array();
          for (const CandidateOutcome& o : d.candidates) {
            candidates.push_back({{"model", ModelJson(profile, o.model)},
                                  {"change", CandidateChange(o)},
                                  {"stage", o.stage},
                                  {"decisive", IsDecisive(d, o)}});
          }
          artifacts = {{"noise", d.noise}, {"candidates", std::move(candidates)}};
          break;
        }
        case JobKind::kFit: {
          const ProfileFit f = FitProfile(
              profile, runs, request.value("free", std::vector<std::string>{}), 0, simulation);
          result = ProfileFitToJson(f);
          artifacts = {{"noise", f.noise},
                       {"fit", {{"model", ModelJson(profile, f.model)}, {"change", FitChange(f)}}}};
          break;
        }
        case JobKind::kReevaluate:
          break;
      }
    }
  } catch (const Cancelled&) {
    // Its error is set below, from who cancelled it.
  } catch (const DeadlineExceeded& e) {
    error = {{"code", "deadline_exceeded"},
             {"message", "the job's deadline of " + FormatNumber(row.deadline_seconds, 4) +
                             " s came first (" + e.what() +
                             "); give it a longer \"deadline\" (at most " +
                             std::to_string(static_cast<int>(kMaxJobDeadline)) +
                             " s), fewer measurements or fewer free parameters"}};
  } catch (const db::SqlError& e) {
    error = {{"code", e.is_unavailable() ? "storage_unavailable" : "internal"},
             {"message", e.message()}};
  } catch (const InputError& e) {
    error = {{"code", "invalid_input"}, {"message", e.what()}};
  } catch (const NumericalError& e) {
    error = {{"code", "numerical_failure"}, {"message", e.what()}};
  } catch (const std::exception& e) {
    error = {{"code", "internal"}, {"message", e.what()}};
  }
  {
    std::lock_guard lock(mutex_);
    running_.erase(row.id);
  }
  const double ran =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  std::string state;
  bool requeue, lost;
  std::string cancelled_by, progress_text;
  {
    std::lock_guard lock(running->mutex);
    requeue = running->requeue;
    lost = running->lost;
    cancelled_by = running->cancelled_by;
    progress_text = running->progress_text;
  }
  try {
    StoreLease lease(app_);
    if (requeue) {
      lease.store().RequeueJob(row.id, worker_);
      state = "requeued";
    } else if (lost) {
      state = "lost";
    } else {
      if (running->cancel) {
        // Whatever it finished is thrown away: a cancelled job has no result to apply.
        result = nullptr;
        artifacts = nullptr;
        error = {{"code", "cancelled"},
                 {"message", "cancelled by " + cancelled_by + " while running (after " +
                                 FormatNumber(ran, 3) + " s)"}};
        state = "cancelled";
      } else {
        state = error.is_null() ? "done" : "failed";
      }
      if (!lease.store().FinishJob(row.id, worker_, state, app_.Now(), result, error, artifacts,
                                   progress_text)) {
        state = "lost";
      }
    }
  } catch (const std::exception& e) {
    // Not stored: the job stays running until its lease runs out, then runs again elsewhere.
    error = {{"code", "storage_unavailable"}, {"message", e.what()}};
    state = "unrecorded";
  }
  if (state == "done" || state == "failed" || state == "cancelled") app_.metrics().CountJob(state);
  json line = {{"ts", times::FormatIsoUtc(app_.Now())},
               {"level", state == "done" ? "info" : "warning"},
               {"event", "lab_job"},
               {"job", row.id},
               {"kind", row.kind},
               {"state", state},
               {"attempt", row.attempts},
               {"seconds", ran}};
  if (!error.is_null()) line["error"] = error;
  app_.Log(line);
}

std::shared_ptr<const json> LabJobs::CachedOverlay(const std::string& key) {
  std::lock_guard lock(mutex_);
  for (const auto& [k, overlay] : overlays_) {
    if (k == key) return overlay;
  }
  return nullptr;
}

void LabJobs::KeepOverlay(const std::string& key, std::shared_ptr<const json> overlay) {
  std::lock_guard lock(mutex_);
  std::erase_if(overlays_, [&](const auto& entry) { return entry.first == key; });
  overlays_.emplace_back(key, std::move(overlay));
  while (overlays_.size() > kKeptOverlays) overlays_.pop_front();
}

}  // namespace epsqc::api
