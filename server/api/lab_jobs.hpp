#pragma once
/// The model lab over HTTP: compare, diagnose and fit on stored measurements as background
/// jobs (a diagnosis takes seconds), with progress, and applying a result as a new profile
/// version; and the re-evaluation of stored units against a draft profile.
///
/// Jobs live in the database (db::Store's jobs, table lab_jobs), not in a daemon: a job queued
/// through one daemon is worked by whichever daemon's worker claims it first, its progress and
/// result are stored, every daemon answers about every job, and a restart loses none. A worker
/// renews its running job's heartbeat every kJobHeartbeat; a job whose heartbeat is older than
/// kJobLease (its daemon was killed) is claimed again by another worker and run from the start.
/// A daemon that stops gives its running jobs back to the queue. What applying a result or
/// drawing its overlay needs (each candidate's model, its change in words, the noise) is
/// stored with the result as the job's artifacts, so any daemon can apply it.

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "core/lab/diagnose.hpp"
#include "db/store.hpp"

namespace epsqc::api {

class App;

/// The lab's three, and the re-evaluation of stored units against a draft profile.
enum class JobKind { kCompare, kDiagnose, kFit, kReevaluate };

std::string_view JobKindName(JobKind kind);
/// The kind of that name, or nothing.
std::optional<JobKind> ParseJobKind(std::string_view name);

/// Longest deadline a job may ask for [s]: no request holds a core longer.
inline constexpr double kMaxJobDeadline = kMaxDiagnoseDeadline;

/// A job's wall-clock limit when its request names none [s]: a diagnosis's default search time;
/// a compare is one simulation a run; a fit of several parameters over many runs takes longer;
/// a re-evaluation of up to 5000 units (a check each, ~10-50 ms) longest.
double DefaultJobDeadline(JobKind kind);

/// A request's "deadline" [s]: a number in (0, kMaxJobDeadline]; ApiError 422 naming the
/// field `deadline` otherwise.
double JobDeadlineField(const nlohmann::json& value);

/// How often a worker renews its running job's heartbeat (and stores its progress, and reads
/// whether someone asked to cancel it).
inline constexpr std::chrono::milliseconds kJobHeartbeat{1000};
/// A running job whose heartbeat is older than this has lost its worker: another takes it.
inline constexpr std::chrono::milliseconds kJobLease{10000};
/// How often a job is taken before it is failed instead (a job that kills daemons must not
/// kill them all).
inline constexpr int kJobMaxAttempts = 3;
/// Ended jobs kept for their results (the oldest go first).
inline constexpr std::size_t kKeptJobs = 200;

class LabJobs {
 public:
  /// `workers` threads claim jobs; `max_queued`: jobs waiting at once (over all daemons).
  LabJobs(App& app, int workers, std::size_t max_queued = 16);
  ~LabJobs();

  /// Stores a job as queued and wakes a worker; its id. ApiError 429 `queue_full` when
  /// max_queued jobs wait already, 503 once the daemon is stopping.
  std::int64_t Submit(db::NewJob job);
  /// Cancels a job. A queued one never runs and is `cancelled` at once; a running one is told
  /// to stop (at once on this daemon, within kJobHeartbeat on another) and ends `cancelled`,
  /// its partial result thrown away. Returns its status and whether it has ended already.
  /// ApiError 404 for an unknown job, 409 `job_finished` for one that has ended.
  std::pair<nlohmann::json, bool> Cancel(std::int64_t id, const std::string& by);
  /// A job's state and (when done) its result, as the API returns it; nothing if unknown.
  std::optional<nlohmann::json> Status(std::int64_t id, bool with_result);
  /// Summaries of the newest kKeptJobs jobs, newest first.
  nlohmann::json List();
  /// The stored job (with its result and artifacts), to apply or overlay; nothing if unknown.
  std::optional<db::JobRow> Find(std::int64_t id);
  /// Stops claiming, tells running jobs to stop and gives them back to the queue, waits for
  /// the workers. Queued jobs stay queued.
  void Shutdown();
  /// This daemon's name as a worker (host, pid, start time).
  const std::string& worker() const { return worker_; }

  /// The last few overlays answered (GET /api/v1/lab/jobs/{id}/overlay), by a key naming the
  /// job and the query: a done job's overlay never changes, and simulating it again costs
  /// seconds. Bounded to kKeptOverlays answers (a few MB each) over all jobs, the oldest
  /// dropped first; nothing if not kept.
  std::shared_ptr<const nlohmann::json> CachedOverlay(const std::string& key);
  void KeepOverlay(const std::string& key, std::shared_ptr<const nlohmann::json> overlay);
  static constexpr std::size_t kKeptOverlays = 4;

  /// A job on this daemon's workers now.
  struct Running {
    std::int64_t id = 0;
    /// Set to stop its simulations at their next deadline check (SimulationOptions::cancel).
    std::atomic<bool> cancel{false};
    std::mutex mutex;  ///< guards what follows
    double progress = 0;
    std::string progress_text, cancelled_by;
    bool requeue = false;  ///< stopped by Shutdown: back to the queue, not cancelled
    bool lost = false;     ///< another worker took it (this one missed its lease)
  };

 private:
  void Work();
  void Beat();
  void Run(const db::JobRow& row);

  App& app_;
  std::string worker_;
  std::size_t max_queued_;
  std::mutex mutex_;
  std::condition_variable wake_, beat_wake_;
  bool stopping_ = false;
  std::map<std::int64_t, std::shared_ptr<Running>> running_;  // guarded by mutex_
  std::vector<std::thread> workers_;
  std::thread beater_;
  // Newest last; guarded by mutex_.
  std::deque<std::pair<std::string, std::shared_ptr<const nlohmann::json>>> overlays_;
};

/// A job's status as the API returns it (docs/http-api.md "Lab jobs").
nlohmann::json JobStatusJson(const db::JobRow& job, bool with_result);

}  // namespace epsqc::api
