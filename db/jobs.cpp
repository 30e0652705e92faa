// The jobs of the model lab and of re-evaluations in the database (schema version 5, table
// lab_jobs): queued by one daemon, claimed by any, their progress, results and cancellation
// requests stored, so a restart loses none and every daemon answers about every job.

#include <string>

#include "db/rows.hpp"
#include "db/store.hpp"

namespace epsqc::db {
namespace {

using nlohmann::json;
using rows::BindOptionalText;
using rows::FromMs;
using rows::Row;
using rows::Select;
using rows::ToMs;

// lab_jobs; the result, error and artifacts follow when read with them.
constexpr std::string_view kJobColumns =
    "id, kind, state, owner, profile, profile_version_id, request, deadline_seconds, progress, "
    "progress_text, created_at_ms, started_at_ms, finished_at_ms, heartbeat_at_ms, worker, "
    "cancel_requested_by, attempts, applied_version, error";
constexpr std::string_view kJobResultColumns = ", result, artifacts";

JobRow ReadJob(const Statement& s, bool with_result) {
  Row r(s);
  JobRow j;
  j.id = r.Int();
  j.kind = r.Text();
  j.state = r.Text();
  j.owner = r.Text();
  j.profile = r.Text();
  j.profile_version_id = r.OptionalInt();
  j.request = r.Json();
  j.deadline_seconds = r.Double();
  j.progress = r.Double();
  j.progress_text = r.Text();
  j.created_at = r.Ms();
  j.started_at = r.OptionalMs();
  j.finished_at = r.OptionalMs();
  j.heartbeat_at = r.OptionalMs();
  j.worker = r.OptionalText();
  j.cancel_requested_by = r.OptionalText();
  j.attempts = static_cast<int>(r.Int());
  if (const auto v = r.OptionalInt()) j.applied_version = static_cast<int>(*v);
  j.error = r.Picked();
  if (with_result) {
    j.result = r.Picked();
    j.artifacts = r.Picked();
  }
  return j;
}

// A JSON value for a nullable JSON column: its text, or NULL for null.
void BindOptionalJson(Statement& s, int index, const json& value) {
  BindOptionalText(s, index, value.is_null() ? std::nullopt : std::optional(value.dump()));
}

}  // namespace

std::optional<std::int64_t> Store::EnqueueJob(const NewJob& job, std::size_t max_queued) {
  Transaction tx(db_);
  Statement queued(db_, "SELECT count(*) FROM lab_jobs WHERE state = 'queued'");
  queued.Step();
  // On PostgreSQL two daemons may both see max_queued - 1: the bound is kept to within the
  // number of daemons, which is what it is for (no unbounded backlog).
  if (static_cast<std::size_t>(queued.ColumnInt(0)) >= max_queued) return std::nullopt;
  Statement insert(db_,
                   "INSERT INTO lab_jobs (kind, state, owner, profile, profile_version_id, "
                   "request, deadline_seconds, created_at_ms) "
                   "VALUES (?1, 'queued', ?2, ?3, ?4, ?5, ?6, ?7) RETURNING id");
  insert.BindText(1, job.kind).BindText(2, job.owner).BindText(3, job.profile);
  if (job.profile_version_id) {
    insert.BindInt(4, *job.profile_version_id);
  } else {
    insert.BindNull(4);
  }
  insert.BindText(5, job.request.dump()).BindDouble(6, job.deadline_seconds);
  insert.BindInt(7, ToMs(job.created_at));
  const std::int64_t id =
      rows::InsertedId(insert, [] { return Error("a job row with a taken key"); });
  tx.Commit();
  return id;
}

std::optional<JobRow> Store::ClaimJob(const std::string& worker, Time now, Time stale_before,
                                      int max_attempts) {
  for (;;) {
    Transaction tx(db_);
    // The oldest job that waits: queued, or running on a worker that stopped beating. On
    // PostgreSQL SKIP LOCKED lets several daemons claim at once, each a different job; on
    // SQLite the write transaction already makes claims take turns.
    Statement pick(db_, std::string("SELECT id, attempts FROM lab_jobs WHERE state = 'queued' "
                                    "OR (state = 'running' AND heartbeat_at_ms < ?1) "
                                    "ORDER BY id LIMIT 1") +
                            (db_.is_postgres() ? " FOR UPDATE SKIP LOCKED" : ""));
    pick.BindInt(1, ToMs(stale_before));
    if (!pick.Step()) return std::nullopt;
    const std::int64_t id = pick.ColumnInt(0);
    const int attempts = static_cast<int>(pick.ColumnInt(1));
    if (attempts >= max_attempts) {
      // Taken that often and never finished: its workers died on it. Failed, not retried.
      Statement fail(db_,
                     "UPDATE lab_jobs SET state = 'failed', finished_at_ms = ?2, worker = NULL, "
                     "error = ?3 WHERE id = ?1");
      fail.BindInt(1, id).BindInt(2, ToMs(now));
      fail.BindText(3, json{{"code", "worker_lost"},
                            {"message", "the job was started " + std::to_string(attempts) +
                                            " times and its worker stopped each time (a daemon "
                                            "killed or restarted); it is not tried again"}}
                           .dump());
      fail.Run();
      tx.Commit();
      continue;
    }
    Statement take(db_,
                   "UPDATE lab_jobs SET state = 'running', worker = ?2, heartbeat_at_ms = ?3, "
                   "started_at_ms = ?3, attempts = attempts + 1, progress = 0, progress_text = '' "
                   "WHERE id = ?1");
    take.BindInt(1, id).BindText(2, worker).BindInt(3, ToMs(now)).Run();
    tx.Commit();
    return GetJob(id, false);
  }
}

JobBeat Store::HeartbeatJob(std::int64_t id, const std::string& worker, Time now, double progress,
                            const std::string& progress_text) {
  Statement beat(db_,
                 "UPDATE lab_jobs SET heartbeat_at_ms = ?3, progress = ?4, progress_text = ?5 "
                 "WHERE id = ?1 AND worker = ?2 AND state = 'running' "
                 "RETURNING cancel_requested_by");
  beat.BindInt(1, id).BindText(2, worker).BindInt(3, ToMs(now));
  beat.BindDouble(4, progress).BindText(5, progress_text);
  JobBeat out;
  if (beat.Step()) {
    out.ours = true;
    if (!beat.ColumnIsNull(0)) out.cancel_requested_by = beat.ColumnText(0);
    beat.Step();
  }
  return out;
}

bool Store::FinishJob(std::int64_t id, const std::string& worker, const std::string& state,
                      Time now, const json& result, const json& error, const json& artifacts,
                      const std::string& progress_text) {
  Transaction tx(db_);
  Statement finish(db_,
                   "UPDATE lab_jobs SET state = ?3, finished_at_ms = ?4, result = ?5, error = ?6, "
                   "artifacts = ?7, progress = CASE WHEN ?3 = 'done' THEN 1 ELSE progress END, "
                   "progress_text = ?8, heartbeat_at_ms = NULL "
                   "WHERE id = ?1 AND worker = ?2 AND state = 'running'");
  finish.BindInt(1, id).BindText(2, worker).BindText(3, state).BindInt(4, ToMs(now));
  BindOptionalJson(finish, 5, result);
  BindOptionalJson(finish, 6, error);
  BindOptionalJson(finish, 7, artifacts);
  finish.BindText(8, progress_text);
  const bool ours = finish.Run() == 1;
  tx.Commit();
  return ours;
}

bool Store::RequeueJob(std::int64_t id, const std::string& worker) {
  Statement requeue(db_,
                    "UPDATE lab_jobs SET state = 'queued', worker = NULL, heartbeat_at_ms = NULL, "
                    "progress = 0, progress_text = '' "
                    "WHERE id = ?1 AND worker = ?2 AND state = 'running'");
  return requeue.BindInt(1, id).BindText(2, worker).Run() == 1;
}

std::optional<JobRow> Store::GetJob(std::int64_t id, bool with_result) {
  Statement s(db_,
              Select(std::string(kJobColumns) + std::string(with_result ? kJobResultColumns : ""),
                     "FROM lab_jobs WHERE id = ?1"));
  s.BindInt(1, id);
  if (!s.Step()) return std::nullopt;
  return ReadJob(s, with_result);
}

std::vector<JobRow> Store::ListJobs(std::size_t limit) {
  Statement s(db_, Select(kJobColumns, "FROM lab_jobs ORDER BY id DESC LIMIT ?1"));
  s.BindInt(1, static_cast<std::int64_t>(limit));
  std::vector<JobRow> out;
  while (s.Step()) out.push_back(ReadJob(s, false));
  return out;
}

JobCancel Store::CancelJob(std::int64_t id, const std::string& by, Time now) {
  Transaction tx(db_);
  Statement find(db_, std::string("SELECT state FROM lab_jobs WHERE id = ?1") +
                          (db_.is_postgres() ? " FOR UPDATE" : ""));
  find.BindInt(1, id);
  JobCancel out;
  if (!find.Step()) return out;
  out.found = true;
  out.state_before = find.ColumnText(0);
  if (out.state_before == "queued") {
    Statement cancel(db_,
                     "UPDATE lab_jobs SET state = 'cancelled', finished_at_ms = ?2, error = ?3 "
                     "WHERE id = ?1");
    cancel.BindInt(1, id).BindInt(2, ToMs(now));
    cancel.BindText(
        3,
        json{{"code", "cancelled"}, {"message", "cancelled by " + by + " before it ran"}}.dump());
    cancel.Run();
  } else if (out.state_before == "running") {
    Statement ask(db_,
                  "UPDATE lab_jobs SET cancel_requested_by = COALESCE(cancel_requested_by, ?2) "
                  "WHERE id = ?1");
    ask.BindInt(1, id).BindText(2, by).Run();
  }
  tx.Commit();
  return out;
}

bool Store::MarkJobApplied(std::int64_t id, int version) {
  Statement mark(db_,
                 "UPDATE lab_jobs SET applied_version = ?2 WHERE id = ?1 AND state = 'done' "
                 "AND applied_version IS NULL");
  return mark.BindInt(1, id).BindInt(2, version).Run() == 1;
}

void Store::PruneJobs(std::size_t keep) {
  Statement prune(db_,
                  "DELETE FROM lab_jobs WHERE state IN ('done', 'failed', 'cancelled') AND id < "
                  "(SELECT COALESCE(MIN(id), 0) FROM (SELECT id FROM lab_jobs WHERE state IN "
                  "('done', 'failed', 'cancelled') ORDER BY id DESC LIMIT ?1) kept)");
  prune.BindInt(1, static_cast<std::int64_t>(keep)).Run();
}

std::map<std::string, std::int64_t> Store::CountJobsByState() {
  std::map<std::string, std::int64_t> out = {
      {"queued", 0}, {"running", 0}, {"done", 0}, {"failed", 0}, {"cancelled", 0}};
  Statement s(db_, "SELECT state, count(*) FROM lab_jobs GROUP BY state");
  while (s.Step()) out[s.ColumnText(0)] = s.ColumnInt(1);
  return out;
}

}  // namespace epsqc::db
