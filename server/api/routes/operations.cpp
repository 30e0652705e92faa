// Operations: health, metrics, the route list, the login page for browsers, and tokens.
//
//   GET  /healthz                 public   200 once the database answers
//   GET  /metrics                 public   Prometheus text format (viewer+ with metrics_token)
//   GET  /api/v1                  public   the routes and the roles they need
//   GET  /login, POST /login      public   paste a token; sets the epsqc_token cookie for pages
//   GET|POST /logout              public   forgets the cookie
//   GET  /api/v1/tokens           admin    list tokens (never their secrets)
//   POST /api/v1/tokens           admin    {"name", "role", "station"?} -> the token, once
//   DELETE /api/v1/tokens/{id}    admin    revoke

#include "core/common/text.hpp"
#include "db/schema.hpp"
#include "server/api/app.hpp"
#include "server/report/html.hpp"

namespace epsqc::api {
namespace {

using nlohmann::json;

Response Health(Context& ctx) {
  // Ready means the database answers a query on a pooled connection; if it does not, 503 so a
  // load balancer or a watchdog sees it.
  std::vector<db::ProfileSummary> profiles;
  try {
    profiles = ctx.store().ListProfiles();
  } catch (const std::exception& e) {
    return JsonResponse(ctx.request, http::status::service_unavailable,
                        {{"status", "unavailable"}, {"error", e.what()}});
  }
  if (const auto failure = ctx.app.storage_failure();
      failure && ctx.now - failure->at < App::kStorageFailureHold) {
    // Reads work but the last write failed (disk full, read-only, locked): stations cannot be
    // answered, so a load balancer or watchdog must see it. The next write that succeeds
    // clears it; after kStorageFailureHold the next write tells (app.hpp).
    return JsonResponse(ctx.request, http::status::service_unavailable,
                        {{"status", "unavailable"},
                         {"error", "writes fail: " + failure->error},
                         {"since", times::FormatIsoUtc(failure->at)}});
  }
  json active = json::array();
  for (const auto& p : profiles) {
    if (p.active_version) active.push_back({{"profile", p.name}, {"version", *p.active_version}});
  }
  return JsonResponse(ctx.request, http::status::ok,
                      {{"status", ctx.app.shutting_down() ? "stopping" : "ok"},
                       {"schema_version", db::SchemaVersion(ctx.store().database())},
                       {"active_profiles", active},
                       {"time", times::FormatIsoUtc(ctx.now)}});
}

Response MetricsText(Context& ctx) {
  // The connection pool's figures are read here, not kept by Metrics: they are the pool's.
  const App::PoolFigures pool = ctx.app.pool_figures();
  std::string text = ctx.app.metrics().Exposition();
  text +=
      "# HELP epsqc_db_pool_idle_connections Database connections waiting in the pool.\n"
      "# TYPE epsqc_db_pool_idle_connections gauge\n"
      "epsqc_db_pool_idle_connections " +
      std::to_string(pool.idle) +
      "\n"
      "# HELP epsqc_db_connections_opened_total Database connections opened since start.\n"
      "# TYPE epsqc_db_connections_opened_total counter\n"
      "epsqc_db_connections_opened_total " +
      std::to_string(pool.opened) +
      "\n"
      "# HELP epsqc_db_connections_dropped_total Connections found broken (a PostgreSQL "
      "restart) or left mid-transaction, closed instead of reused.\n"
      "# TYPE epsqc_db_connections_dropped_total counter\n"
      "epsqc_db_connections_dropped_total " +
      std::to_string(pool.dropped) + "\n";
  // The jobs of every daemon on this store, by state: the queue's depth is "queued". Left out
  // when the database does not answer (the scrape itself still succeeds).
  try {
    const auto jobs = ctx.store().CountJobsByState();
    text +=
        "# HELP epsqc_lab_jobs Lab and re-evaluation jobs in the store, by state (all daemons).\n"
        "# TYPE epsqc_lab_jobs gauge\n";
    for (const auto& [state, n] : jobs) {
      text += "epsqc_lab_jobs{state=\"" + state + "\"} " + std::to_string(n) + "\n";
    }
  } catch (const db::SqlError&) {
  }
  return TextResponse(ctx.request, http::status::ok, "text/plain; version=0.0.4; charset=utf-8",
                      text);
}

Response RouteList(Context& ctx) {
  json routes = json::array();
  for (const Route& r : ctx.app.routes()) {
    routes.push_back({{"method", std::string(Sv(http::to_string(r.method)))},
                      {"path", r.pattern},
                      {"role", r.role ? json(std::string(db::RoleName(*r.role))) : json("none")},
                      {"summary", r.summary}});
  }
  return JsonResponse(
      ctx.request, http::status::ok,
      {{"service", "epsqc"}, {"openapi", "server/openapi.yaml"}, {"routes", routes}});
}

// Only a local path may be the page to go to after login (no open redirect to another host):
// `next` as decoded must start with exactly one '/', have no "//" and no backslash anywhere
// (browsers read "/\\x" as "//x"), no control characters (a browser drops a tab or newline,
// turning "/\t/evil" into "//evil"; a CR or LF would split the Location header) and no more
// than 512 bytes. Anything else falls back to the console (`/`).
std::string SafeNext(const std::map<std::string, std::string>& q) {
  static const std::string kDefault = "/";
  const auto it = q.find("next");
  if (it == q.end()) return kDefault;
  const std::string& next = it->second;
  if (next.empty() || next.size() > 512 || next[0] != '/') return kDefault;
  if (next.find("//") != std::string::npos || next.find('\\') != std::string::npos) {
    return kDefault;
  }
  if (FindControlCharacter(next) != std::string::npos) return kDefault;
  return next;
}

Response LoginPage(Context& ctx) {
  const std::string next = SafeNext(ctx.query);
  return TextResponse(
      ctx.request, http::status::ok, "text/html; charset=utf-8",
      "<!doctype html><html lang=en><meta charset=utf-8><title>epsqc - log in</title>"
      "<style>body{font:16px system-ui,sans-serif;max-width:36em;margin:3em auto}"
      "input{width:100%;font:inherit;padding:.4em}button{font:inherit;margin-top:1em}</style>"
      "<h1>epsqc</h1><p>Paste your token (ask an admin: <code>epsqc token create</code>). "
      "It is kept in a cookie for this site only.</p>"
      "<form method=post action=\"/login\"><input type=hidden name=next value=\"" +
          report::EscapeHtml(next) +
          "\"><label>Token <input name=token type=password autocomplete=off "
          "autofocus></label><button>Log in</button></form></html>");
}

// A token as `epsqc token create` makes them: hex digits. Anything else never reaches a header.
bool TokenShaped(const std::string& token) {
  if (token.empty() || token.size() > 256) return false;
  for (const char c : token) {
    if (!std::isxdigit(static_cast<unsigned char>(c))) return false;
  }
  return true;
}

Response Login(Context& ctx) {
  if (!SameOrigin(ctx.request)) {
    return ErrorResponse(ctx.request, http::status::forbidden, "cross_origin",
                         "a log-in must come from this daemon's own page (Origin " +
                             std::string(Header(ctx.request, http::field::origin)) + ")",
                         "Origin");
  }
  // An HTML form posts application/x-www-form-urlencoded: token=...&next=...
  const auto form = ParseQuery("?" + ctx.request.body());
  const auto token = form.find("token");
  if (token == form.end() || !TokenShaped(token->second) ||
      !ctx.store().Authenticate(token->second)) {
    return ErrorResponse(ctx.request, http::status::unauthorized, "unauthorized",
                         "the token is unknown or revoked", "token");
  }
  Response res = TextResponse(ctx.request, http::status::see_other, "text/plain", "");
  res.set(http::field::location, SafeNext(form));
  // HttpOnly: scripts on the page never see it; SameSite=Strict: no other site sends it;
  // Max-Age: a browser left at a line forgets it after a shift or so.
  res.set(http::field::set_cookie,
          "epsqc_token=" + token->second +
              "; Path=/; Max-Age=" + std::to_string(ctx.app.config().session_max_age_seconds) +
              "; HttpOnly; SameSite=Strict" + (ctx.app.config().tls ? "; Secure" : ""));
  return res;
}

// Forgets the browser's token (the cookie expires now) and goes to the log-in page.
Response Logout(Context& ctx) {
  if (!SameOrigin(ctx.request)) {
    return ErrorResponse(ctx.request, http::status::forbidden, "cross_origin",
                         "a log-out must come from this daemon's own page", "Origin");
  }
  Response res = TextResponse(ctx.request, http::status::see_other, "text/plain", "");
  res.set(http::field::location, "/login");
  res.set(http::field::set_cookie, std::string("epsqc_token=; Path=/; Max-Age=0; HttpOnly; "
                                               "SameSite=Strict") +
                                       (ctx.app.config().tls ? "; Secure" : ""));
  return res;
}

json TokenJson(const db::TokenInfo& t) {
  json j = {{"id", t.id},
            {"name", t.name},
            {"role", std::string(db::RoleName(t.role))},
            {"created_at", times::FormatIsoUtc(t.created_at)}};
  j["station"] = t.station ? json(*t.station) : json(nullptr);
  j["revoked_at"] = t.revoked_at ? json(times::FormatIsoUtc(*t.revoked_at)) : json(nullptr);
  return j;
}

Response ListTokens(Context& ctx) {
  json items = json::array();
  for (const auto& t : ctx.store().ListTokens()) items.push_back(TokenJson(t));
  return JsonResponse(ctx.request, http::status::ok, {{"tokens", items}});
}

// A token's name (the actor in the audit log) and its station (compared with a submission's
// station, which is an identifier): at most 128 bytes, no control character, as identifiers.
void CheckTokenText(const std::string& text, const std::string& field) {
  const auto at = FindControlCharacter(text);
  if (text.size() > 128 || at != std::string::npos) {
    throw ApiError(http::status::unprocessable_entity, "invalid_input",
                   field + ": " +
                       (at != std::string::npos
                            ? ControlCharacterProblem(text, at)
                            : "has " + std::to_string(text.size()) + " bytes, at most 128"),
                   field);
  }
}

Response CreateToken(Context& ctx) {
  const json body = ctx.JsonBody();
  if (!body.is_object() || !body.contains("name") || !body["name"].is_string() ||
      body["name"].get<std::string>().empty()) {
    throw ApiError(http::status::unprocessable_entity, "invalid_input",
                   "name: a non-empty string is required", "name");
  }
  CheckTokenText(body["name"].get<std::string>(), "name");
  const auto role = body.contains("role") && body["role"].is_string()
                        ? db::ParseRole(body["role"].get<std::string>())
                        : std::nullopt;
  if (!role) {
    throw ApiError(http::status::unprocessable_entity, "invalid_input",
                   "role: one of admin, engineer, station, viewer", "role");
  }
  std::optional<std::string> station;
  if (body.contains("station") && !body["station"].is_null()) {
    if (!body["station"].is_string() || *role != db::Role::kStation) {
      throw ApiError(http::status::unprocessable_entity, "invalid_input",
                     "station: a string, and only for a station token", "station");
    }
    station = body["station"].get<std::string>();
    CheckTokenText(*station, "station");
  }
  if (*role == db::Role::kStation && (!station || station->empty())) {
    throw ApiError(http::status::unprocessable_entity, "invalid_input",
                   "station: a station token must be bound to its station", "station");
  }
  const auto created = ctx.store().CreateToken(body["name"], *role, station, ctx.actor(), ctx.now);
  return JsonResponse(ctx.request, http::status::created,
                      {{"id", created.id},
                       {"token", created.token},
                       {"note", "shown once; only its SHA-256 is stored"}});
}

Response RevokeToken(Context& ctx) {
  const std::int64_t id = ParseId(ctx.path.at("id"), "id");
  ctx.store().RevokeToken(id, ctx.actor(), ctx.now);
  return JsonResponse(ctx.request, http::status::ok, {{"id", id}, {"revoked", true}});
}

}  // namespace

void AddOperationsRoutes(std::vector<Route>& routes, bool metrics_need_token) {
  routes.push_back({http::verb::get, "/healthz", std::nullopt, Health, false, "readiness"});
  // Plants often expose /metrics only to Prometheus: then it takes a token (viewer or higher).
  routes.push_back({http::verb::get, "/metrics",
                    metrics_need_token ? std::optional<db::Role>(db::Role::kViewer) : std::nullopt,
                    MetricsText, false, "Prometheus metrics"});
  routes.push_back({http::verb::get, "/api/v1", std::nullopt, RouteList, false, "this list"});
  routes.push_back({http::verb::get, "/login", std::nullopt, LoginPage, false, "log-in page"});
  routes.push_back({http::verb::post, "/login", std::nullopt, Login, false, "log in"});
  routes.push_back({http::verb::post, "/logout", std::nullopt, Logout, false, "log out"});
  routes.push_back({http::verb::get, "/logout", std::nullopt, Logout, false, "log out (a link)"});
}

void AddTokenRoutes(std::vector<Route>& routes) {
  routes.push_back(
      {http::verb::get, "/api/v1/tokens", db::Role::kAdmin, ListTokens, false, "list tokens"});
  routes.push_back(
      {http::verb::post, "/api/v1/tokens", db::Role::kAdmin, CreateToken, false, "create a token"});
  routes.push_back({http::verb::delete_, "/api/v1/tokens/{id}", db::Role::kAdmin, RevokeToken,
                    false, "revoke a token"});
}

}  // namespace epsqc::api
