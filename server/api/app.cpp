#include "server/api/app.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <iostream>

#include "core/common/bounded_json.hpp"
#include "core/common/error.hpp"
#include "core/common/format.hpp"
#include "core/eol/check.hpp"
#include "core/model/profile.hpp"
#include "db/crypto.hpp"
#include "db/database.hpp"
#include "server/api/benchmark_cache.hpp"
#include "server/api/lab_jobs.hpp"
#include "server/report/html.hpp"
#include "server/report/shift_report.hpp"

namespace epsqc::api {

using nlohmann::json;

// ---------------------------------------------------------------------------------------------
// Context

StoreLease::StoreLease(App& app) : app_(app), store_(app.AcquireStore()) {}
StoreLease::~StoreLease() { app_.ReleaseStore(std::move(store_)); }

db::Store& Context::store() {
  if (!lease_) {
    lease_ = std::make_shared<StoreLease>(app);
    changes_at_lease_ = lease_->store().database().TotalChanges();
  }
  return lease_->store();
}

bool Context::WroteToStore() const {
  return lease_ && lease_->store().database().TotalChanges() > changes_at_lease_;
}

json Context::JsonBody() const {
  const auto type = Header(request, http::field::content_type);
  if (!type.empty() && type.find("json") == std::string_view::npos) {
    throw ApiError(http::status::unsupported_media_type, "unsupported_media_type",
                   "this route takes application/json, not " + std::string(type), "Content-Type");
  }
  try {
    // A profile document (with a measured excitation's samples) is the largest body a JSON
    // route takes; nothing deeper or larger is ever built.
    return ParseBoundedJson(request.body(), kProfileJsonLimits);
  } catch (const JsonLimitError& e) {
    throw ApiError(http::status::bad_request, "json_limit", e.what(),
                   e.field().empty() ? "body" : e.field());
  } catch (const json::parse_error& e) {
    // nlohmann's message names the byte offset and what it expected.
    throw ApiError(http::status::bad_request, "malformed_json",
                   std::string("the body is not valid JSON: ") + e.what(), "body");
  }
}

const std::string& Context::RequiredQuery(const std::string& name) const {
  const auto it = query.find(name);
  if (it == query.end() || it->second.empty()) {
    throw ApiError(http::status::bad_request, "missing_parameter",
                   "query parameter '" + name + "' is required", name);
  }
  return it->second;
}

// ---------------------------------------------------------------------------------------------
// Responses

Response TextResponse(const Request& request, http::status status, std::string content_type,
                      std::string body) {
  Response res{status, request.version()};
  res.set(http::field::server, "epsqc");
  res.set(http::field::content_type, content_type);
  res.set(http::field::cache_control, "no-store");
  res.keep_alive(request.keep_alive());
  res.body() = std::move(body);
  res.prepare_payload();
  return res;
}

Response JsonResponse(const Request& request, http::status status, const json& body) {
  return TextResponse(request, status, "application/json",
                      body.dump(-1, ' ', false, json::error_handler_t::replace) + "\n");
}

Response ErrorResponse(const Request& request, http::status status, const std::string& code,
                       const std::string& message, const std::string& field) {
  json error = {{"code", code}, {"message", message}};
  error["field"] = field.empty() ? json(nullptr) : json(field);
  Response res = JsonResponse(request, status, json{{"error", error}});
  if (status == http::status::unauthorized) {
    res.set(http::field::www_authenticate, "Bearer realm=\"epsqc\"");
  }
  return res;
}

// ---------------------------------------------------------------------------------------------
// Ids

std::int64_t ParseId(const std::string& text, const std::string& field) {
  std::int64_t value = 0;
  if (text.empty() || text.size() > 18) {
    // Never echo more than a few characters of what a client sent.
    throw ApiError(http::status::bad_request, "bad_parameter",
                   text.size() > 18 ? "has " + std::to_string(text.size()) +
                                          " characters; an id has at most 18 digits"
                                    : "is empty; a positive integer is needed",
                   field);
  }
  for (char c : text) {
    if (c < '0' || c > '9') {
      throw ApiError(http::status::bad_request, "bad_parameter",
                     "'" + text + "' is not a positive integer", field);
    }
    value = value * 10 + (c - '0');
  }
  if (value <= 0) {
    throw ApiError(http::status::bad_request, "bad_parameter", "must be a positive integer", field);
  }
  return value;
}

int VersionField(const json& value, const std::string& field) {
  if (!value.is_number_integer() || value.get<std::int64_t>() < 1 ||
      value.get<std::int64_t>() > 1000000) {
    throw ApiError(
        http::status::unprocessable_entity, "invalid_input",
        field + ": a version number (an integer from 1) is required, got " + value.dump(), field);
  }
  return static_cast<int>(value.get<std::int64_t>());
}

// ---------------------------------------------------------------------------------------------
// App

App::App(AppConfig config) : config_(std::move(config)) {
  if (!config_.clock) {
    config_.clock = [] {
      return std::chrono::time_point_cast<std::chrono::milliseconds>(
          std::chrono::system_clock::now());
    };
  }
  if (!config_.log) {
    config_.log = [](const std::string& line) {
      static std::mutex out;
      std::lock_guard lock(out);
      std::cout << line << "\n" << std::flush;
    };
  }
  benchmarks_ = std::make_unique<BenchmarkCache>(metrics_, 32, config_.benchmark_cache_bytes);
  // The calendar is checked before anything is opened: a bad config stops the start.
  calendar_ = std::make_shared<const report::ShiftCalendar>(
      report::ParseShiftCalendar(config_.shift_calendar, "config"));
  AddOperationsRoutes(routes_, config_.metrics_need_token);
  AddMeasurementRoutes(routes_);
  AddProfileRoutes(routes_);
  AddReportRoutes(routes_);
  AddLabRoutes(routes_);
  AddTokenRoutes(routes_);
  AddConsoleRoutes(routes_);
  AddSpcRoutes(routes_);
  // Opening the first connection creates and migrates the database (or refuses a newer one).
  ReleaseStore(AcquireStore());
  SeedDefaultProfile();
  lab_ = std::make_unique<LabJobs>(*this, config_.lab_workers, config_.lab_max_queued);
}

App::~App() { BeginShutdown(); }

void App::BeginShutdown() {
  shutting_down_ = true;
  if (lab_) lab_->Shutdown();
}

std::optional<App::StorageFailure> App::storage_failure() const {
  std::lock_guard lock(storage_mutex_);
  return storage_failure_;
}

void App::Log(const json& line) const {
  config_.log(line.dump(-1, ' ', false, json::error_handler_t::replace));
}

std::unique_ptr<db::Store> App::AcquireStore() {
  for (;;) {
    std::unique_ptr<db::Store> store;
    {
      std::lock_guard lock(pool_mutex_);
      if (pool_.empty()) break;
      store = std::move(pool_.back());
      pool_.pop_back();
    }
    // A PostgreSQL connection the server closed while it was idle (a restart, a failover) is
    // dropped here, so the request gets a working one instead of an error.
    if (store->database().healthy()) return store;
    pool_dropped_.fetch_add(1, std::memory_order_relaxed);
  }
  pool_opened_.fetch_add(1, std::memory_order_relaxed);
  return std::make_unique<db::Store>(config_.db_path);
}

void App::ReleaseStore(std::unique_ptr<db::Store> store) {
  if (!store) return;
  // A connection left in a transaction (an exception between BEGIN and the rollback) or
  // broken is not reused.
  if (!store->database().healthy() || store->database().InTransaction()) {
    pool_dropped_.fetch_add(1, std::memory_order_relaxed);
    return;
  }
  std::lock_guard lock(pool_mutex_);
  if (pool_.size() >= kMaxIdleConnections) return;  // closed: more than a burst needs
  pool_.push_back(std::move(store));
}

App::PoolFigures App::pool_figures() const {
  PoolFigures f;
  {
    std::lock_guard lock(pool_mutex_);
    f.idle = pool_.size();
  }
  f.opened = pool_opened_.load(std::memory_order_relaxed);
  f.dropped = pool_dropped_.load(std::memory_order_relaxed);
  return f;
}

void App::SeedDefaultProfile() {
  if (config_.default_profile.is_null()) return;
  auto store = AcquireStore();
  const std::string name = config_.default_profile.value("name", "");
  // In one transaction: two daemons starting at once on one PostgreSQL both see no profile;
  // the second's CreateProfile waits for the first's commit and then finds the name taken.
  std::optional<db::Transaction> tx;
  tx.emplace(store->database());
  if (store->ListProfiles().empty() && !name.empty()) {
    db::NewProfileVersion v = db::NewProfileVersion::FromDocument(config_.default_profile);
    v.author = "epsqc";
    v.comment = "the default profile shipped with epsqc";
    v.created_at = Now();
    try {
      store->CreateProfile(name, "epsqc", v.created_at);
    } catch (const db::ConflictError&) {
      tx.reset();  // another daemon seeded it meanwhile
      ReleaseStore(std::move(store));
      return;
    }
    const db::ProfileVersion stored = store->AddProfileVersion(name, v);
    store->ActivateVersion(name, stored.version, "epsqc", v.created_at);
    tx->Commit();
    Log({{"ts", times::FormatIsoUtc(Now())},
         {"level", "info"},
         {"event", "default_profile_loaded"},
         {"profile", name},
         {"version", stored.version}});
  }
  tx.reset();  // before the connection goes back: a read-only transaction just ends
  ReleaseStore(std::move(store));
}

namespace {

// Splits a path into its segments ("/a/b" -> {"a", "b"}).
std::vector<std::string_view> Segments(std::string_view path) {
  std::vector<std::string_view> out;
  std::size_t pos = 0;
  while (pos < path.size()) {
    if (path[pos] == '/') {
      ++pos;
      continue;
    }
    const auto end = path.find('/', pos);
    out.push_back(path.substr(pos, end - pos));
    if (end == std::string_view::npos) break;
    pos = end;
  }
  return out;
}

// Whether `path` matches `pattern`; fills the {captures}.
bool Match(std::string_view pattern, const std::vector<std::string_view>& path,
           std::map<std::string, std::string>& captures) {
  const auto parts = Segments(pattern);
  if (parts.size() != path.size()) return false;
  std::map<std::string, std::string> found;
  for (std::size_t i = 0; i < parts.size(); ++i) {
    if (parts[i].size() > 2 && parts[i].front() == '{' && parts[i].back() == '}') {
      const auto value = PercentDecode(path[i], false);
      if (!value || value->empty()) return false;
      found[std::string(parts[i].substr(1, parts[i].size() - 2))] = *value;
    } else if (parts[i] != path[i]) {
      return false;
    }
  }
  captures = std::move(found);
  return true;
}

// The token of a request: `Authorization: Bearer X` (a station, a script), else the
// epsqc_token cookie a browser got from POST /login (the console's pages and its API calls).
struct Credential {
  std::string token;
  bool from_cookie = false;
};

std::optional<Credential> CredentialOf(const Request& request) {
  const auto auth = Header(request, http::field::authorization);
  if (!auth.empty()) {
    constexpr std::string_view kBearer = "Bearer ";
    if (auth.size() > kBearer.size() && auth.substr(0, kBearer.size()) == kBearer) {
      return Credential{std::string(auth.substr(kBearer.size())), false};
    }
    return std::nullopt;
  }
  if (auto token = SessionCookieToken(request)) return Credential{std::move(*token), true};
  return std::nullopt;
}

// Methods that change nothing (RFC 9110 "safe"): a browser may send the cookie with them
// without a CSRF token.
bool SafeMethod(http::verb method) {
  return method == http::verb::get || method == http::verb::head || method == http::verb::options;
}

// Constant-time comparison of two secrets of public length.
bool SameSecret(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  unsigned char diff = 0;
  for (std::size_t i = 0; i < a.size(); ++i) diff |= static_cast<unsigned char>(a[i] ^ b[i]);
  return diff == 0;
}

}  // namespace

std::optional<std::string> SessionCookieToken(const Request& request) {
  const std::string_view cookies = Header(request, http::field::cookie);
  constexpr std::string_view kName = "epsqc_token=";
  std::size_t pos = 0;
  while (pos < cookies.size()) {
    while (pos < cookies.size() && (cookies[pos] == ' ' || cookies[pos] == ';')) ++pos;
    const auto end = cookies.find(';', pos);
    const std::string_view c = cookies.substr(pos, end - pos);
    if (c.substr(0, kName.size()) == kName && c.size() > kName.size()) {
      return std::string(c.substr(kName.size()));
    }
    if (end == std::string_view::npos) break;
    pos = end;
  }
  return std::nullopt;
}

bool SameOrigin(const Request& request) {
  const std::string_view origin = Header(request, http::field::origin);
  const std::string_view fetch_site = Header(request, "Sec-Fetch-Site");
  if (fetch_site == "cross-site") return false;
  if (origin.empty()) return true;  // not a browser, or one that sends no Origin here
  const std::string_view host = Header(request, http::field::host);
  const auto scheme_end = origin.find("://");
  if (host.empty() || scheme_end == std::string_view::npos) return false;
  return origin.substr(scheme_end + 3) == host;
}

std::string CsrfToken(std::string_view session_token) {
  // A hash of the session's secret: only a page that could read the session (this daemon's
  // own, through GET /api/v1/session) knows it; stateless, so every daemon behind one load
  // balancer derives the same one.
  return db::Sha256Hex("epsqc-csrf\n" + std::string(session_token));
}

bool App::Offloaded(const Request& request) const {
  const auto segments = Segments(PathOf(Sv(request.target())));
  for (const Route& route : routes_) {
    std::map<std::string, std::string> captures;
    if (route.method == request.method() && Match(route.pattern, segments, captures)) {
      return route.heavy;
    }
  }
  return false;
}

std::optional<Response> App::Resolve(Context& ctx, std::string& route_name,
                                     const Route*& matched) const {
  const std::string_view path = PathOf(Sv(ctx.request.target()));
  const auto segments = Segments(path);
  matched = nullptr;
  std::vector<std::string> allowed;
  for (const Route& route : routes_) {
    std::map<std::string, std::string> captures;
    if (!Match(route.pattern, segments, captures)) continue;
    if (route.method != ctx.request.method()) {
      allowed.push_back(std::string(Sv(http::to_string(route.method))));
      continue;
    }
    matched = &route;
    ctx.path = std::move(captures);
    break;
  }
  if (!matched) {
    if (!allowed.empty()) {
      route_name = "unmatched";
      std::string allow;
      for (const auto& m : allowed) allow += (allow.empty() ? "" : ", ") + m;
      Response res =
          ErrorResponse(ctx.request, http::status::method_not_allowed, "method_not_allowed",
                        std::string(Sv(ctx.request.method_string())) + " is not allowed on " +
                            std::string(path) + " (allowed: " + allow + ")");
      res.set(http::field::allow, allow);
      return res;
    }
    route_name = "unmatched";
    return ErrorResponse(ctx.request, http::status::not_found, "not_found",
                         "no route " + std::string(path) + " (GET /api/v1 lists them)");
  }
  route_name = std::string(Sv(http::to_string(matched->method))) + " " + matched->pattern;
  ctx.query = ParseQuery(Sv(ctx.request.target()));
  if (matched->role) {
    const auto credential = CredentialOf(ctx.request);
    if (!credential) {
      if (matched->page) {
        // A person in a browser: send them to the page where they paste a token.
        Response res =
            TextResponse(ctx.request, http::status::unauthorized, "text/html",
                         "<!doctype html><meta http-equiv=refresh content=\"0; url=/login?next=" +
                             report::EscapeHtml(path) + "\"><a href=/login>log in</a>");
        res.set(http::field::www_authenticate, "Bearer realm=\"epsqc\"");
        return res;
      }
      return ErrorResponse(ctx.request, http::status::unauthorized, "unauthorized",
                           "this route needs 'Authorization: Bearer TOKEN' (epsqc token create) "
                           "or a console session (POST /login)",
                           "Authorization");
    }
    if (credential->from_cookie && !SafeMethod(ctx.request.method())) {
      // A browser sends its cookie with any request to this host, also one a page of another
      // site makes it send: a change needs proof that this daemon's own page made it — the
      // Origin is ours and the X-CSRF-Token header carries the session's CSRF token, which
      // another site can neither read nor compute (docs/console.md, "Sessions").
      if (!SameOrigin(ctx.request)) {
        return ErrorResponse(ctx.request, http::status::forbidden, "cross_origin",
                             "a change made with the console's session must come from this "
                             "daemon's own page (Origin " +
                                 std::string(Header(ctx.request, http::field::origin)) + ")",
                             "Origin");
      }
      const std::string_view sent = Header(ctx.request, "X-CSRF-Token");
      if (sent.empty() || !SameSecret(sent, CsrfToken(credential->token))) {
        return ErrorResponse(ctx.request, http::status::forbidden, "csrf_token",
                             sent.empty() ? "a change made with the console's session needs the "
                                            "X-CSRF-Token header (GET /api/v1/session gives it)"
                                          : "the X-CSRF-Token header is not this session's",
                             "X-CSRF-Token");
      }
    }
    const std::string& token = credential->token;
    const auto t0 = std::chrono::steady_clock::now();
    ctx.principal = ctx.store().Authenticate(token);
    ctx.app.metrics().ObserveDatabase(
        "authenticate",
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    if (!ctx.principal) {
      return ErrorResponse(ctx.request, http::status::unauthorized, "unauthorized",
                           "the token is unknown or revoked", "Authorization");
    }
    if (!db::AtLeast(ctx.principal->role, *matched->role)) {
      return ErrorResponse(ctx.request, http::status::forbidden, "forbidden",
                           "role '" + std::string(db::RoleName(ctx.principal->role)) +
                               "' may not do this; it needs '" +
                               std::string(db::RoleName(*matched->role)) + "' or higher");
    }
  }
  // No parameter of any route carries a NUL byte (%00), and PostgreSQL can neither keep nor
  // compare a text holding one: refused here, named, before a route reads it. (Other control
  // characters are the routes' to judge: the login page's `next` falls back to the console.)
  for (const auto& [name, value] : ctx.query) {
    if (name.find('\0') != std::string::npos || value.find('\0') != std::string::npos) {
      const std::string shown = name.substr(0, std::min<std::size_t>(name.find('\0'), 64));
      return ErrorResponse(ctx.request, http::status::bad_request, "bad_parameter",
                           "query parameter '" + shown + "' holds a NUL byte (%00)", shown);
    }
  }
  return std::nullopt;
}

Response App::Dispatch(Context& ctx, std::string& route_name) {
  const Route* matched = nullptr;
  if (auto early = Resolve(ctx, route_name, matched)) return std::move(*early);
  return matched->handler(ctx);
}

void App::LogRequest(const Context& ctx, const Response& res, const std::string& route_name,
                     const std::string& peer, std::chrono::steady_clock::time_point start,
                     const std::string& error_detail, bool body_read) {
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  metrics_.ObserveRequest(route_name, static_cast<int>(res.result_int()), seconds);
  const Request& request = ctx.request;
  json line = {{"ts", times::FormatIsoUtc(ctx.now)},
               {"level", res.result_int() >= 500 ? "error" : "info"},
               {"event", "request"},
               {"method", std::string(Sv(request.method_string()))},
               {"path", std::string(PathOf(Sv(request.target())))},
               {"route", route_name},
               {"status", res.result_int()},
               {"ms", std::round(seconds * 1e5) / 100},
               {"bytes_in", body_read ? request.body().size() : 0},
               {"bytes_out", res.body().size()}};
  if (!body_read) line["body"] = "not read";
  if (!peer.empty()) line["peer"] = peer;
  // Behind a proxy `peer` is the proxy; the X-Forwarded-For it sets (the station's address,
  // deploy/haproxy/haproxy.cfg) is logged as received, cut to 200 bytes, and used for nothing
  // else: a station reaching the daemon directly could write anything there.
  if (const auto forwarded = request.find("X-Forwarded-For"); forwarded != request.end()) {
    line["forwarded_for"] = std::string(Sv(forwarded->value()).substr(0, 200));
  }
  if (ctx.principal) {
    line["principal"] = ctx.principal->name;
    line["role"] = std::string(db::RoleName(ctx.principal->role));
  }
  if (!error_detail.empty()) line["error"] = error_detail;
  Log(line);
}

std::optional<Response> App::Screen(const Request& header, const std::string& peer) {
  const auto start = std::chrono::steady_clock::now();
  Context ctx(*this, header);
  ctx.now = Now();
  std::string route_name = "unmatched";
  const Route* matched = nullptr;
  std::optional<Response> res;
  try {
    res = Resolve(ctx, route_name, matched);
  } catch (const ApiError& e) {
    res = ErrorResponse(header, e.status(), e.code(), e.what(), e.field());
  } catch (const std::exception& e) {
    // The database did not answer the token lookup: the full request will say so.
    return std::nullopt;
  }
  if (!res) return std::nullopt;
  // Refused on its header alone: the body is never read, and the connection is closed.
  res->keep_alive(false);
  LogRequest(ctx, *res, route_name, peer, start, "", /*body_read=*/false);
  return res;
}

Response App::Handle(const Request& request, const std::string& peer) {
  const auto start = std::chrono::steady_clock::now();
  Context ctx(*this, request);
  ctx.now = Now();
  ctx.deadline = start + std::chrono::milliseconds(
                             static_cast<long long>(config_.request_deadline_seconds * 1000));
  std::string route_name = "unmatched";
  Response res;
  std::string error_detail;
  try {
    res = Dispatch(ctx, route_name);
  } catch (const ApiError& e) {
    res = ErrorResponse(request, e.status(), e.code(), e.what(), e.field());
    if (e.retry_after() > 0) res.set(http::field::retry_after, std::to_string(e.retry_after()));
  } catch (const GridMismatchError& e) {
    res = ErrorResponse(request, http::status::unprocessable_entity, "grid_mismatch", e.what(),
                        e.location());
  } catch (const InputError& e) {
    std::string field = e.location();
    if (field.rfind("field ", 0) == 0) field = field.substr(6);
    res = ErrorResponse(request, http::status::unprocessable_entity, "invalid_input", e.what(),
                        field);
  } catch (const nlohmann::json::exception& e) {
    // A field of the wrong JSON type that a handler read without checking: the request's
    // fault, named by nlohmann's message ("type must be string, but is number").
    res = ErrorResponse(request, http::status::unprocessable_entity, "invalid_input",
                        std::string("a field has the wrong JSON type: ") + e.what());
  } catch (const db::NotFoundError& e) {
    res = ErrorResponse(request, http::status::not_found, "not_found", e.what());
  } catch (const db::ConflictError& e) {
    res = ErrorResponse(request, http::status::conflict, "conflict", e.what());
  } catch (const DeadlineExceeded& e) {
    res = ErrorResponse(request, http::status::service_unavailable, "deadline_exceeded",
                        std::string("the request's work did not finish within its deadline of ") +
                            FormatNumber(config_.request_deadline_seconds) +
                            " s (serve --request-deadline): " + e.what());
    res.set(http::field::retry_after, "5");
  } catch (const NumericalError& e) {
    res = ErrorResponse(request, http::status::unprocessable_entity, "numerical_failure", e.what());
  } catch (const db::SqlError& e) {
    if (e.is_bad_value()) {
      // A value PostgreSQL cannot keep (a NUL byte in a text): the request's fault, nothing
      // was stored.
      res = ErrorResponse(request, http::status::unprocessable_entity, "invalid_input",
                          "a value cannot be stored: " + e.message());
    } else if (!e.is_unavailable()) {
      error_detail = e.what();
      res = ErrorResponse(request, http::status::internal_server_error, "internal",
                          "internal error; see the daemon's log");
    } else {
      // The storage cannot take it now (disk full, locked past the busy timeout, read-only):
      // the transaction was rolled back, nothing was stored; the same request (with its
      // idempotency_key) can be sent again once the cause is gone.
      error_detail = e.what();
      // A connection to PostgreSQL that failed or was closed (class 08, 57P01..57P03) says
      // nothing about the storage: /healthz's own query sees whether the server answers, and
      // answers 200 as soon as it does again.
      const std::string& state = e.sqlstate();
      const bool connection_lost =
          state.rfind("08", 0) == 0 || state == "57P01" || state == "57P02" || state == "57P03";
      if (!connection_lost) {
        std::lock_guard lock(storage_mutex_);
        storage_failure_ = StorageFailure{ctx.now, e.message()};
      }
      res = ErrorResponse(request, http::status::service_unavailable, "storage_unavailable",
                          "the database cannot store this now: " + e.message() +
                              "; nothing was stored, retry later with the same request");
      res.set(http::field::retry_after, "5");
    }
  } catch (const std::exception& e) {
    // A bug or the database failing otherwise: say so, log it, keep serving. Nothing was
    // stored: every store operation is one transaction.
    error_detail = e.what();
    res = ErrorResponse(request, http::status::internal_server_error, "internal",
                        "internal error; see the daemon's log");
  }
  if (res.result_int() >= 200 && res.result_int() < 300 && ctx.WroteToStore()) {
    // A write went through: whatever kept the storage from taking one is gone. (Not any 2xx
    // POST: a reevaluation or a lab job only queues work in memory, and its 202 says nothing
    // about the storage.)
    std::lock_guard lock(storage_mutex_);
    storage_failure_.reset();
  }
  LogRequest(ctx, res, route_name, peer, start, error_detail, /*body_read=*/true);
  return res;
}

}  // namespace epsqc::api
