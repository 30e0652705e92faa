#pragma once
/// The repository of epsqc's data: profiles and their immutable versions, measurements with
/// their traces, results, API tokens and the audit log, as typed functions over one connection
/// to SQLite or PostgreSQL (db/database.hpp); the same code and the same guarantees on both. Each
/// function is one logical operation in one transaction: it happens entirely or not at all. Knows
/// nothing of HTTP; the server maps the errors below to status codes.

#include <chrono>
#include <cstdint>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/eol/verdict.hpp"
#include "core/trace/trace.hpp"
#include "db/database.hpp"
#include "db/units.hpp"

namespace epsqc::db {

/// A point in time, UTC, to the millisecond (stored as INTEGER ms since the Unix epoch). Every
/// function takes its times from the caller, so the server decides the clock and tests need none.
/// (Time: db/units.hpp.)

/// Something with that name or key already exists (HTTP 409).
class ConflictError : public Error {
 public:
  using Error::Error;
};

/// No such profile, version or token (HTTP 404).
class NotFoundError : public Error {
 public:
  using Error::Error;
};

/// Roles in increasing power: a role may do what every role below it may.
enum class Role { kViewer = 0, kStation = 1, kEngineer = 2, kAdmin = 3 };
/// "viewer", "station", "engineer", "admin".
std::string_view RoleName(Role role);
/// The role of that name, or nothing.
std::optional<Role> ParseRole(std::string_view name);
/// Whether `role` may do what `needed` may (e.g. AtLeast(kAdmin, kStation) is true).
inline bool AtLeast(Role role, Role needed) { return role >= needed; }

// The end-of-line verdict stored with each result (core/eol/verdict.hpp).
using epsqc::ParseVerdict;
using epsqc::Verdict;
using epsqc::VerdictName;

// ---------------------------------------------------------------------------------------------
// Profiles

struct ProfileSummary {
  std::int64_t id = 0;
  std::string name;
  Time created_at{};
  std::optional<std::int64_t> active_version_id;
  std::optional<int> active_version;  ///< its number within the profile
  int latest_version = 0;             ///< 0: no versions yet
};

/// One immutable version of a profile: what a measurement is checked against.
struct ProfileVersion {
  std::int64_t id = 0;  ///< unique over all profiles (measurements refer to it)
  std::int64_t profile_id = 0;
  std::string profile_name;
  int version = 0;  ///< 1, 2, ... within the profile
  /// The document split by what it is: the model; the tests without their bands; the bands by
  /// test (`{"pulse": {...}}`); every other top-level key (the lab's `history`, ...).
  nlohmann::json model, tests, bands, extra;
  std::string author, comment;
  Time created_at{};

  /// The profile document of this version as epsqc::ParseProfile reads it: `extra` plus
  /// `name`, `model` and `tests` with each test's `bands` back in place.
  nlohmann::json Document() const;
};

struct NewProfileVersion {
  nlohmann::json model = nlohmann::json::object();
  nlohmann::json tests = nlohmann::json::object();
  nlohmann::json bands = nlohmann::json::object();
  nlohmann::json extra = nlohmann::json::object();
  std::string author;  ///< also the actor of the audit row
  std::string comment;
  Time created_at{};

  /// Splits a profile document (`{"name", "model", "tests": {T: {..., "bands"}}, ...}`) into
  /// model, tests, bands by test and the other keys; `name` is dropped (the profile names it).
  static NewProfileVersion FromDocument(const nlohmann::json& document);
};

struct AuditEntry {
  std::int64_t id = 0;
  Time at{};
  std::string actor;
  /// "profile.create", "profile.version.add", "profile.activate", "token.create",
  /// "token.revoke".
  std::string action;
  std::optional<std::string> profile_name;
  nlohmann::json details;
};

// ---------------------------------------------------------------------------------------------
// Measurements and results

struct Measurement {
  std::int64_t id = 0;  ///< 0 for a new one; set by the store
  std::string serial, station, line, test;
  std::int64_t profile_version_id = 0;
  Time measured_at{}, received_at{};
  std::optional<std::string> idempotency_key;
  /// Kept losslessly: metadata in order, channels in order, every sample bit for bit.
  Trace trace;
};

struct Result {
  std::int64_t id = 0;  ///< 0 for a new one; set by the store
  std::int64_t measurement_id = 0;
  Verdict verdict = Verdict::kInvalid;
  nlohmann::json metrics = nlohmann::json::object();
  nlohmann::json violations = nlohmann::json::array();
  /// The answer the station was given, returned verbatim to a repeated request.
  nlohmann::json response = nlohmann::json::object();
  Time decided_at{};
  /// The unit's probable causes from all its tests' traces, searched with this result (an array;
  /// empty: none), and how (null: no search ran; else an object whose `measurements` lists the
  /// other measurements read, to which the store adds this one's id). Written to the unit's row
  /// (db/units.hpp).
  nlohmann::json unit_probable_causes = nlohmann::json::array();
  nlohmann::json unit_cause_search = nullptr;
};

/// What RecordMeasurement stored, or found stored under the same idempotency key.
struct Recorded {
  std::int64_t measurement_id = 0;
  std::int64_t result_id = 0;
  nlohmann::json response;
  /// True if the idempotency key was already used: nothing new was stored and `response` is
  /// the first answer.
  bool repeated = false;
  /// The unit after this result (nothing for a repeat).
  std::optional<JudgedUnit> unit;
};

/// Builds the answer to store with a result once the measurement's id is known (the response
/// carries the id).
using ResponseBuilder = std::function<nlohmann::json(std::int64_t measurement_id)>;

/// A stored measurement without its samples, with its verdict: what lists and queries return.
struct MeasurementRow {
  std::int64_t id = 0;
  std::string serial, station, line, test, profile;
  int profile_version = 0;
  std::int64_t profile_version_id = 0;
  Time measured_at{};
  Verdict verdict = Verdict::kInvalid;
};

/// Which measurements to list; every set field narrows the list.
struct MeasurementQuery {
  std::vector<std::int64_t> ids;
  std::vector<std::string> serials;
  std::optional<std::string> profile, test, line, station;
  std::optional<Time> from, to;  ///< measured_at in [from, to)
  std::size_t limit = 1000;
  bool newest_first = false;  ///< order by time descending (the latest `limit` rows)
};

/// One row of a shift report: a unit's result.
struct ResultRow {
  std::int64_t measurement_id = 0;
  std::string serial, station, line, test;
  Verdict verdict = Verdict::kInvalid;
  Time measured_at{};
  /// The result's violations as stored (an array; each normally
  /// `{"kind", "name", "value", "limit", "t_from", "t_to", "message"}`, see core/eol/check.hpp).
  nlohmann::json violations = nlohmann::json::array();
  /// The `message` of the answer the station was given, if it had a string one (for an invalid
  /// result: why it is invalid); else empty.
  std::string message;
  /// The `probable_causes` of that answer if it had an array (each normally
  /// `{"kind", "effect" | "parameter", "params", "units", "explained", ...}`, see
  /// core/ident/screening.hpp), else empty: results stored before causes were searched have none.
  nlohmann::json probable_causes = nlohmann::json::array();
  /// The result's metrics as stored (an object: "rms", "max", "lag" by channel,
  /// "theta_sw_final", "T_tb_peak", "parameters", "envelope"; see core/eol/check.hpp).
  nlohmann::json metrics = nlohmann::json::object();
  std::int64_t profile_version_id = 0;
  /// The `attempt` of that answer if it had an integer one (1 for the serial's first
  /// measurement of this test, 2, 3, ... for retests; see Store::CountAttempts), else nothing.
  std::optional<int> attempt;
};

// ---------------------------------------------------------------------------------------------
// Statistical process control (docs/spc.md): one metric of one station's results over time

/// One numeric value of a result's metrics, with the unit it was measured on.
struct MetricPoint {
  std::int64_t measurement_id = 0;
  std::string serial, line, test;
  Time measured_at{};
  Verdict verdict = Verdict::kPass;  ///< pass or fail: invalid results carry no metric
  double value = 0;                  ///< the number at the query's path (SI)
  std::int64_t profile_version_id = 0;
};

/// Which values to read: results of one station measured in [from, to).
struct MetricPointQuery {
  std::string station;
  std::optional<std::string> test, line;
  Time from{}, to{};
  /// The object keys leading to the value in a result's metrics, e.g. {"rms", "T_tb"}.
  std::vector<std::string> path;
  /// The keys of a value whose `false` excludes the result (a parameter estimate that is not
  /// identifiable: {"parameters", "lugre_worm.F_C", "identifiable"}); empty: none.
  std::vector<std::string> exclude_if_false;
  std::size_t limit = 1000;  ///< the newest `limit` values
};

struct MetricPoints {
  std::vector<MetricPoint> points;  ///< oldest first (time, then id): the newest `limit`
  std::size_t matched = 0;          ///< values in the range (points.size() unless truncated)
  std::size_t invalid = 0;          ///< invalid results in the range: no meaningful metrics
  std::size_t without_value = 0;    ///< pass/fail results without a number at `path`
  std::size_t excluded = 0;         ///< values excluded by `exclude_if_false`
};

/// What the results of one station and test, checked against one profile version, hold in a
/// period: for the pickers of a control chart.
struct MetricGroup {
  std::string station, test;
  std::int64_t profile_version_id = 0;
  std::size_t results = 0;  ///< pass or fail
  std::size_t invalid = 0;
  Time first{}, last{};  ///< measured_at of the first and last pass/fail result
  /// The metrics of its most recently stored pass/fail result (null if it has none).
  nlohmann::json newest_metrics;
};

// ---------------------------------------------------------------------------------------------
// The units search (GET /api/v1/units, the console's units page; docs/http-api.md)

/// The most rows one page of the units search returns.
inline constexpr std::size_t kMaxUnitPageRows = 500;

/// Where a page of the units search ended: its last row's measured_at and id. The next page is
/// the rows after it in the search's order (newest first by measured_at, then id), so rows
/// stored meanwhile never shift a page: a page never repeats a row or skips one stored before
/// the first page was read.
struct UnitCursor {
  Time measured_at{};
  std::int64_t id = 0;
};

/// Which measurements the units search returns, newest first; every set field narrows it.
struct UnitQuery {
  /// Serials that begin with these bytes exactly (case-sensitive; '%', '_', '*' are plain
  /// characters); empty: every serial.
  std::string serial_prefix;
  std::optional<std::string> line, station, test;
  std::optional<Verdict> verdict;  ///< the result's verdict
  /// The unit's verdict over its test plan (db/units.hpp), as it stands now.
  std::optional<UnitVerdict> unit_verdict;
  std::optional<Time> from, to;  ///< measured_at in [from, to)
  /// Measured against any version of this profile, or with `profile_version`, that version of
  /// it (a version without a profile is refused).
  std::optional<std::string> profile;
  std::optional<int> profile_version;
  std::size_t limit = 50;  ///< rows per page, 1 .. kMaxUnitPageRows
  /// The previous page's `next`; nothing: the first page.
  std::optional<UnitCursor> after;
};

/// One row of the units search: a measurement with its verdict and what the console shows
/// beside it.
struct UnitRow {
  MeasurementRow measurement;
  /// Its number among the measurements of its serial and test, in the order they were stored
  /// (1: the first test of the unit; 2, 3, ...: retests), as the station was told.
  int attempt = 1;
  /// From the stored answer and result, if they have a string there: the answer's `message`
  /// (its one-line summary), the first violation's `message`, the first probable cause's
  /// `description`.
  std::optional<std::string> message, top_violation, probable_cause;
  /// The unit's verdict now (nothing for a serial the store has no unit row of).
  std::optional<UnitVerdict> unit_verdict;
};

struct UnitPage {
  std::vector<UnitRow> rows;  ///< at most the query's limit
  /// Where this page ended, if there are more rows (nothing: this is the last page).
  std::optional<UnitCursor> next;
};

/// A cursor as an opaque text for an API: 32 characters of base64url holding measured_at, id
/// and a check over both and the query's filters (not its limit). Not a secret: it only says
/// where a page starts.
std::string EncodeUnitCursor(const UnitCursor& cursor, const UnitQuery& query);
/// The cursor of that text, or nothing if it is not one EncodeUnitCursor wrote for a query with
/// these filters (garbled, cut, edited, or from another search).
std::optional<UnitCursor> DecodeUnitCursor(std::string_view text, const UnitQuery& query);

// ---------------------------------------------------------------------------------------------
// Tokens

/// Who a valid token belongs to.
struct Principal {
  std::int64_t token_id = 0;
  std::string name;
  Role role = Role::kViewer;
  std::optional<std::string> station;  ///< a station token's station (nothing: any)
};

/// A token as listed: never its secret nor its hash.
struct TokenInfo {
  std::int64_t id = 0;
  std::string name;
  Role role = Role::kViewer;
  std::optional<std::string> station;
  Time created_at{};
  std::optional<Time> revoked_at;
};

struct CreatedToken {
  std::int64_t id = 0;
  /// The secret, shown to the user this once; only its SHA-256 is stored.
  std::string token;
};

// ---------------------------------------------------------------------------------------------
// Jobs of the model lab and of re-evaluations (db/jobs.cpp; db/README.md "Jobs")

/// A job as stored: what to run, who works it, how far it is, and what it gave.
struct JobRow {
  std::int64_t id = 0;
  std::string kind;   ///< "compare", "diagnose", "fit", "reevaluate"
  std::string state;  ///< "queued", "running", "done", "failed", "cancelled"
  std::string owner, profile;
  std::optional<std::int64_t> profile_version_id;  ///< nothing: a draft document's re-evaluation
  nlohmann::json request;                          ///< what to run (the server's own format)
  double deadline_seconds = 0;
  double progress = 0;
  std::string progress_text;
  Time created_at{};
  std::optional<Time> started_at, finished_at, heartbeat_at;
  std::optional<std::string> worker, cancel_requested_by;
  int attempts = 0;  ///< how often a worker took it
  /// Null unless read with them (GetJob with_result) and set.
  nlohmann::json result, error, artifacts;
  std::optional<int> applied_version;
};

struct NewJob {
  std::string kind, owner, profile;
  std::optional<std::int64_t> profile_version_id;
  nlohmann::json request = nlohmann::json::object();
  double deadline_seconds = 30;
  Time created_at{};
};

/// What a worker's heartbeat learned.
struct JobBeat {
  bool ours = false;  ///< the job is still this worker's (else another took it: stop, drop it)
  std::optional<std::string> cancel_requested_by;
};

/// What CancelJob did.
struct JobCancel {
  bool found = false;
  std::string state_before;  ///< queued (now cancelled), running (asked to stop), or ended
};

// ---------------------------------------------------------------------------------------------

class Store {
 public:
  /// Opens the database a locator names (a SQLite path, `sqlite:PATH`, Database::kMemory or a
  /// `postgresql://` URI; SQLite files are created if needed) and migrates it to the current
  /// schema. Throws SchemaVersionError for a database of a newer epsqc.
  explicit Store(const std::string& locator);

  Database& database() { return db_; }

  // Profiles. `actor` and the time go into the audit log with each change.

  /// Creates an empty profile (no versions); ConflictError if the name is taken.
  std::int64_t CreateProfile(const std::string& name, const std::string& actor, Time at);
  /// Appends version N+1 to the profile; it can never be changed afterwards. NotFoundError if
  /// there is no such profile. Returns the stored version.
  ProfileVersion AddProfileVersion(const std::string& profile, const NewProfileVersion& v);
  std::vector<ProfileSummary> ListProfiles();
  std::optional<ProfileSummary> GetProfile(const std::string& name);
  /// The versions of a profile, oldest first (empty if there is no such profile).
  std::vector<ProfileVersion> ListVersions(const std::string& profile);
  std::optional<ProfileVersion> GetVersion(std::int64_t version_id);
  std::optional<ProfileVersion> GetVersion(const std::string& profile, int version);
  /// Makes version `version` of the profile the one new measurements are checked against.
  /// NotFoundError if the profile or the version does not exist. `reason` (why, in a person's
  /// words; may be empty) goes into the audit row.
  void ActivateVersion(const std::string& profile, int version, const std::string& actor, Time at,
                       const std::string& reason = "");
  /// The active version of a profile, or nothing (no such profile, or none activated yet).
  std::optional<ProfileVersion> ActiveVersion(const std::string& profile);
  /// Audit rows, oldest first: all, or those of one profile.
  std::vector<AuditEntry> AuditLog(const std::optional<std::string>& profile = std::nullopt);

  // Measurements and results.

  /// Stores a measurement and its result in one transaction. If the measurement has an
  /// idempotency key that this station already used, stores nothing and returns the first
  /// answer with `repeated` set (the check and the insert are atomic: a concurrent retry waits
  /// for the first and then sees it). `make_response` is called inside the transaction.
  /// NotFoundError if the profile version does not exist.
  Recorded RecordMeasurement(const Measurement& measurement, const Result& result,
                             const ResponseBuilder& make_response);
  /// What was stored under a station's idempotency key, or nothing.
  std::optional<Recorded> FindByIdempotencyKey(const std::string& station, const std::string& key);
  std::optional<Measurement> GetMeasurement(std::int64_t id);
  /// The result of a measurement, or nothing.
  std::optional<Result> GetResult(std::int64_t measurement_id);
  /// How many measurements of this serial and test are stored: a retest is number 2, 3, ...
  int CountAttempts(const std::string& serial, const std::string& test);
  /// Measurements matching the query, oldest first (time, then id) or newest first, at most
  /// `limit`.
  std::vector<MeasurementRow> ListMeasurements(const MeasurementQuery& query);

  /// Results of units measured in [from, to), of one line or of all, in measurement order
  /// (time, then id): what a shift report counts.
  std::vector<ResultRow> ListResults(Time from, Time to,
                                     const std::optional<std::string>& line = std::nullopt);
  /// The results of every serial with a result in [from, to) (of `line`, if given) measured
  /// before `to`, in measurement order: what the unit verdicts of a shift are judged from (a
  /// unit's earlier tests count, later ones not yet).
  std::vector<ResultRow> ListUnitResults(Time from, Time to,
                                         const std::optional<std::string>& line = std::nullopt);
  /// The test plan of a stored profile version (db/units.hpp).
  std::vector<std::string> TestPlanOfVersion(std::int64_t version_id);
  /// The unit's stored row: its verdict over the plan and its probable causes; nothing for a
  /// serial with no result.
  std::optional<UnitRecord> GetUnit(const std::string& serial);
  /// The unit as it will stand once the measurement `measurement_id` of this transaction has
  /// `verdict` (for the answer RecordMeasurement's builder writes); nothing outside one.
  std::optional<JudgedUnit> JudgePending(const std::string& serial, std::int64_t measurement_id,
                                         Verdict verdict);
  /// How many results ListResults(from, to, line) would return, without reading them (an
  /// export checks its bound before it loads the rows).
  std::int64_t CountResults(Time from, Time to,
                            const std::optional<std::string>& line = std::nullopt);

  // Statistical process control (docs/spc.md).

  /// The values of one metric of one station's pass/fail results in [from, to), with counts of
  /// what was left out. One statement for the points and their count (a consistent snapshot);
  /// the counts of what was left out are a second.
  MetricPoints ListMetricPoints(const MetricPointQuery& query);
  /// The stations, tests and profile versions of the results measured in [from, to) (of one
  /// station and one line, if given), ordered by station, test, version id; at most `limit`.
  std::vector<MetricGroup> ListMetricGroups(Time from, Time to,
                                            const std::optional<std::string>& station,
                                            const std::optional<std::string>& line,
                                            std::size_t limit);
  /// Whether any measurement of this station is stored (at any time).
  bool HasStation(const std::string& station);

  /// One page of the units search. The filter that leads the search is chosen by which filters
  /// are set (serial prefix, station, profile version, line, test, else time), and its index
  /// delivers the rows in order; the others are checked on the way. Throws Error for a limit
  /// outside 1 .. kMaxUnitPageRows or a profile_version without a profile.
  UnitPage SearchUnits(const UnitQuery& query);
  /// The engine's plan of that search (SQLite EXPLAIN QUERY PLAN, PostgreSQL EXPLAIN), one line
  /// per step, indented by depth: for the tests and for whoever tunes the indexes.
  std::vector<std::string> ExplainUnitSearch(const UnitQuery& query);

  // Jobs. A job is queued by one daemon and worked by any: ClaimJob takes the oldest queued one
  // (or one whose worker stopped beating), atomically across daemons (PostgreSQL `FOR UPDATE
  // SKIP LOCKED`; SQLite's single writer). Every function but the reads is one transaction.

  /// Queues a job; its id, or nothing if `max_queued` jobs are queued already (over all daemons).
  std::optional<std::int64_t> EnqueueJob(const NewJob& job, std::size_t max_queued);
  /// Takes a job for `worker`: the oldest queued one, or a running one whose heartbeat is older
  /// than `stale_before` (its worker died). A job taken `max_attempts` times already is failed
  /// instead (a job that kills its worker must not kill them all). Marks it running with a
  /// heartbeat at `now`; nothing if there is none.
  std::optional<JobRow> ClaimJob(const std::string& worker, Time now, Time stale_before,
                                 int max_attempts);
  /// Renews a running job's heartbeat and progress, if it is still `worker`'s.
  JobBeat HeartbeatJob(std::int64_t id, const std::string& worker, Time now, double progress,
                       const std::string& progress_text);
  /// Ends a job of `worker` as done, failed or cancelled with what it gave (nulls: nothing) and
  /// its last progress text (a done job's progress becomes 1);
  /// false (and nothing written) if the job is no longer that worker's.
  bool FinishJob(std::int64_t id, const std::string& worker, const std::string& state, Time now,
                 const nlohmann::json& result, const nlohmann::json& error,
                 const nlohmann::json& artifacts, const std::string& progress_text = "");
  /// Gives a running job of `worker` back to the queue (a daemon stopping): another worker, or
  /// this daemon after its restart, runs it again from the start.
  bool RequeueJob(std::int64_t id, const std::string& worker);
  /// A job; with its result, error and artifacts if `with_result` (they may be megabytes).
  std::optional<JobRow> GetJob(std::int64_t id, bool with_result);
  /// The newest `limit` jobs, newest first, with their errors but without results and artifacts.
  std::vector<JobRow> ListJobs(std::size_t limit);
  /// A queued job is cancelled at once; a running one gets cancel_requested_by (its worker
  /// stops at its next heartbeat); an ended one is left as it is.
  JobCancel CancelJob(std::int64_t id, const std::string& by, Time now);
  /// Records that a done job's result became `version` of its profile: false if it was applied
  /// already. In the caller's transaction with the new version, so a result is applied once.
  bool MarkJobApplied(std::int64_t id, int version);
  /// Deletes the oldest ended jobs past the newest `keep` ended ones.
  void PruneJobs(std::size_t keep);
  /// How many jobs are in each state (over all daemons), for /metrics.
  std::map<std::string, std::int64_t> CountJobsByState();

  // Tokens.

  /// Creates a token; its secret is in the return value only. ConflictError if a live token
  /// already has that name.
  CreatedToken CreateToken(const std::string& name, Role role,
                           const std::optional<std::string>& station, const std::string& actor,
                           Time at);
  /// Who the token belongs to, or nothing if it is unknown or revoked.
  std::optional<Principal> Authenticate(std::string_view token);
  /// Revokes a token for good; NotFoundError if there is no live token with that id.
  void RevokeToken(std::int64_t id, const std::string& actor, Time at);
  /// All tokens, revoked ones included, oldest first, without secrets.
  std::vector<TokenInfo> ListTokens();

 private:
  void Audit(Time at, const std::string& actor, const std::string& action,
             std::optional<std::int64_t> profile_id, const nlohmann::json& details);

  Database db_;
};

}  // namespace epsqc::db
