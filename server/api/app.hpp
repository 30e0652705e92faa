#pragma once
/// The epsqc API as a pure function from an HTTP request to a response: routing, tokens and
/// roles, the JSON error bodies, one log line and the metrics of every request. Knows no socket
/// (server/http/ does); owns the database connections, the benchmark cache and the lab jobs.
///
/// Routes are in routes_*.cpp; docs/http-api.md and server/openapi.yaml describe them.

#include <atomic>
#include <chrono>
#include <functional>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "core/ident/screening.hpp"
#include "db/store.hpp"
#include "server/api/http_types.hpp"
#include "server/api/metrics.hpp"
#include "server/time/iso_time.hpp"

namespace epsqc {
struct Profile;
namespace report {
struct ShiftCalendar;
}
}  // namespace epsqc

namespace epsqc::api {

struct AppConfig {
  /// The store's locator (db::ParseLocator): a SQLite file (or db::Database::kMemory), or a
  /// `postgresql://` URI.
  std::string db_path;
  std::size_t body_limit = 32u * 1024 * 1024;  ///< [bytes] larger bodies get 413
  /// [bytes] of prepared benchmarks (simulated responses and sensitivities) kept in memory.
  std::size_t benchmark_cache_bytes = 256u * 1024 * 1024;
  /// The shift calendar for shift reports, as ParseShiftCalendar reads it; empty: the default
  /// (A 06-14, B 14-22, C 22-06, UTC).
  nlohmann::json shift_calendar = nlohmann::json::object();
  /// Seeds an empty database with this profile document (version 1, active); null: none.
  nlohmann::json default_profile;
  /// Served over TLS: the login cookie gets the Secure attribute.
  bool tls = false;
  /// [s] a browser keeps its login cookie (its Max-Age).
  long session_max_age_seconds = 12 * 3600;
  /// `/metrics` needs a token (viewer or higher), e.g. Prometheus's bearer token.
  bool metrics_need_token = false;
  /// Threads of the lab job runner (diagnose and fit use both cores themselves).
  int lab_workers = 1;
  /// Lab jobs waiting to run; one more is answered 429 `queue_full` with Retry-After.
  std::size_t lab_max_queued = 16;
  /// Wall-clock guard [s] of the probable-cause search of a failed submission and of a failed
  /// unit's search over all its tests (CheckOptions::cause_budget_seconds; 0: no search). The
  /// search is bounded by work (the profile's probable_causes.max_evaluations), so its answer is
  /// the same on any machine; the guard only marks a search that overran it `partial`. The
  /// submission runs on the server's worker pool, never on an I/O thread.
  double cause_budget_seconds = kDefaultCauseGuardSeconds;
  /// The window around the time a submission is received in which its `measured_at` must
  /// lie [s]: a station clock far off (or a replayed old trace) would put the result in
  /// another shift's report. Default: 7 days back, 5 minutes ahead.
  double measured_at_past_seconds = 7 * 24 * 3600.0;
  double measured_at_future_seconds = 300.0;
  /// Wall-clock budget [s] of one heavy request's simulations (a submission's benchmark, a
  /// profile's validation, a re-evaluation, a teach-in): past it the request is answered 503
  /// `deadline_exceeded` (a profile upload 422), and its core is free again.
  double request_deadline_seconds = 10.0;
  /// The clock (UTC); tests may fix it.
  std::function<db::Time()> clock;
  /// Receives one JSON line per request and per event; default: stdout.
  std::function<void(const std::string&)> log;
};

class App;

/// A connection of the App's pool, returned to the pool when the lease ends (however it ends).
class StoreLease {
 public:
  explicit StoreLease(App& app);
  ~StoreLease();
  StoreLease(const StoreLease&) = delete;
  StoreLease& operator=(const StoreLease&) = delete;
  db::Store& store() { return *store_; }

 private:
  App& app_;
  std::unique_ptr<db::Store> store_;
};

/// Everything a route handler sees.
class Context {
 public:
  Context(App& app, const Request& request) : app(app), request(request) {}
  App& app;
  const Request& request;
  std::map<std::string, std::string> path;   ///< {captures} of the route pattern, decoded
  std::map<std::string, std::string> query;  ///< decoded query parameters
  std::optional<db::Principal> principal;    ///< who sent it (routes that need a role)
  db::Time now{};
  /// When this request's heavy work must have finished (AppConfig::request_deadline_seconds
  /// from the time it was dispatched).
  std::chrono::steady_clock::time_point deadline = std::chrono::steady_clock::time_point::max();
  /// A database connection of the pool, held until the request is answered.
  db::Store& store();
  /// Whether this request changed rows in the database (and so, if it succeeded, committed a
  /// write the storage took). Routes that only queue work in memory write nothing.
  bool WroteToStore() const;
  /// The principal's name, the actor of audit rows.
  std::string actor() const { return principal ? principal->name : "anonymous"; }

  /// The body as JSON; ApiError 400 naming the line/column if it does not parse, 415 if the
  /// content type is not JSON.
  nlohmann::json JsonBody() const;
  /// A query parameter; ApiError 400 naming it if it is missing.
  const std::string& RequiredQuery(const std::string& name) const;

 private:
  std::shared_ptr<StoreLease> lease_;
  std::int64_t changes_at_lease_ = 0;  // the connection's TotalChanges() when it was leased
};

using Handler = std::function<Response(Context&)>;

/// A route: method, pattern with {captures} ("/api/v1/profiles/{name}"), the role it needs
/// (nothing: public), and the handler. Every route takes the token from the Bearer header or
/// from the `epsqc_token` cookie of a console session; with the cookie, a change (any method
/// but GET/HEAD/OPTIONS) must come from this daemon's own page with the session's
/// X-CSRF-Token. `page` routes answer a missing token with a redirect to the log-in page.
struct Route {
  http::verb method;
  std::string pattern;
  std::optional<db::Role> role;
  Handler handler;
  bool page = false;
  std::string summary;  ///< one line, for the route list
  /// Simulates (a unit's check with its probable causes, a replay, a teach-in): the server
  /// runs it on its worker pool, never on an I/O thread (App::Offloaded).
  bool heavy = false;
};

/// A JSON response with `status`.
Response JsonResponse(const Request& request, http::status status, const nlohmann::json& body);
/// `{"error": {"code", "message", "field"}}` with `status`.
Response ErrorResponse(const Request& request, http::status status, const std::string& code,
                       const std::string& message, const std::string& field = "");
/// A response with any content type.
Response TextResponse(const Request& request, http::status status, std::string content_type,
                      std::string body);

class BenchmarkCache;
class LabJobs;

class App {
 public:
  explicit App(AppConfig config);
  ~App();
  App(const App&) = delete;
  App& operator=(const App&) = delete;

  /// Answers one request. Never throws: every failure is a JSON error response (500 only for
  /// a bug, logged with its message). `peer` is the client's address, for the log.
  Response Handle(const Request& request, const std::string& peer = "");
  /// The answer to a request known from its header alone, before its body is read: 404 or
  /// 405 for no route, 401 for a missing, unknown or revoked token, 403 for a role too low.
  /// Nothing when the request may go on (then Handle answers it once its body is read). So a
  /// request without a valid token never gets its body buffered. Logged and counted like any.
  std::optional<Response> Screen(const Request& header, const std::string& peer = "");
  /// Whether the request's route is `heavy` (by method and path only: cheap, no database):
  /// the server's ServerOptions::offload.
  bool Offloaded(const Request& request) const;

  /// Stops accepting lab jobs and cancels queued ones; running ones finish.
  void BeginShutdown();
  bool shutting_down() const { return shutting_down_; }

  /// The last time a database write failed for want of storage (locked, full, read-only,
  /// I/O), and why; cleared by the next write that succeeds. `/healthz` reports it for
  /// kStorageFailureHold after it happened. (A connection to PostgreSQL that failed is not
  /// recorded: /healthz's own query finds out whether the server answers.)
  struct StorageFailure {
    db::Time at{};
    std::string error;
  };
  std::optional<StorageFailure> storage_failure() const;
  /// How long a failed write keeps /healthz at 503 unless a write succeeds first. Bounded,
  /// because a load balancer stops sending requests to a daemon whose health check fails:
  /// without a bound, no write would come to clear it, and daemons that all met the same
  /// passing trouble (a lock held too long, a disk filled and emptied) would stay out for
  /// good. After it the next write shows whether the trouble is still there.
  static constexpr std::chrono::seconds kStorageFailureHold{10};

  const AppConfig& config() const { return config_; }
  Metrics& metrics() { return metrics_; }
  BenchmarkCache& benchmarks() { return *benchmarks_; }
  LabJobs& lab() { return *lab_; }
  const report::ShiftCalendar& calendar() const { return *calendar_; }
  const std::vector<Route>& routes() const { return routes_; }
  db::Time Now() const { return config_.clock(); }
  void Log(const nlohmann::json& line) const;

  /// Opens a connection of the pool (kept for reuse when the lease ends). A connection found
  /// broken (PostgreSQL restarted) is dropped and another taken or opened. Throws db::SqlError
  /// (is_unavailable) when the database cannot be reached.
  std::unique_ptr<db::Store> AcquireStore();
  void ReleaseStore(std::unique_ptr<db::Store> store);
  /// Idle connections kept for reuse at most: more than the HTTP threads and lab workers use at
  /// once, far below PostgreSQL's max_connections (100) for two or three daemons.
  static constexpr std::size_t kMaxIdleConnections = 16;
  struct PoolFigures {
    std::size_t idle = 0;       ///< connections waiting in the pool now
    std::uint64_t opened = 0;   ///< connections opened since start
    std::uint64_t dropped = 0;  ///< connections found broken (or left mid-transaction) and closed
  };
  PoolFigures pool_figures() const;

 private:
  Response Dispatch(Context& ctx, std::string& route_name);
  // One log line and the request metric of an answered request (Handle, and Screen with
  // `body_read` false).
  void LogRequest(const Context& ctx, const Response& res, const std::string& route_name,
                  const std::string& peer, std::chrono::steady_clock::time_point start,
                  const std::string& error_detail, bool body_read);
  // Finds the route and checks the token and role: an early answer, or nothing with `matched`.
  std::optional<Response> Resolve(Context& ctx, std::string& route_name,
                                  const Route*& matched) const;
  void SeedDefaultProfile();

  AppConfig config_;
  Metrics metrics_;
  std::vector<Route> routes_;
  mutable std::mutex pool_mutex_;
  std::vector<std::unique_ptr<db::Store>> pool_;
  std::atomic<std::uint64_t> pool_opened_{0}, pool_dropped_{0};
  std::unique_ptr<BenchmarkCache> benchmarks_;
  std::unique_ptr<LabJobs> lab_;
  std::shared_ptr<const report::ShiftCalendar> calendar_;
  std::atomic<bool> shutting_down_{false};
  mutable std::mutex storage_mutex_;
  std::optional<StorageFailure> storage_failure_;
};

// Route tables, one per area (routes_*.cpp).
void AddOperationsRoutes(std::vector<Route>& routes, bool metrics_need_token);
void AddMeasurementRoutes(std::vector<Route>& routes);
void AddProfileRoutes(std::vector<Route>& routes);
void AddReportRoutes(std::vector<Route>& routes);
void AddLabRoutes(std::vector<Route>& routes);
void AddTokenRoutes(std::vector<Route>& routes);
void AddConsoleRoutes(std::vector<Route>& routes);

/// The token in the request's `epsqc_token` cookie (a console session), or nothing.
std::optional<std::string> SessionCookieToken(const Request& request);
/// Whether a browser's request comes from a page of this daemon: it is not marked cross-site
/// (Sec-Fetch-Site) and its Origin, when it sends one, names the host it was sent to.
bool SameOrigin(const Request& request);
/// The CSRF token of a console session (its token's cookie): the X-CSRF-Token header every
/// change made with that cookie must carry. SHA-256 of the session token, hex.
std::string CsrfToken(std::string_view session_token);
void AddSpcRoutes(std::vector<Route>& routes);

/// A positive integer path or query value; ApiError 400 naming `field` otherwise.
std::int64_t ParseId(const std::string& text, const std::string& field);
/// A profile version number from a JSON body: an integer 1..1000000; ApiError 422 naming
/// `field` otherwise (never a silent wrap-around of a huge number).
int VersionField(const nlohmann::json& value, const std::string& field);

}  // namespace epsqc::api
