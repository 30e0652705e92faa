// Operations: health, metrics, the route list, the login page for browsers, and tokens.
//
//   GET  /healthz                 public   200 once the database answers
//   GET  /metrics                 public   Prometheus text format
//   GET  /api/v1                  public   the routes and the roles they need
//   GET  /login, POST /login      public   paste a token; sets the epsqc_token cookie for pages
//   GET  /api/v1/tokens           admin    list tokens (never their secrets)
//   POST /api/v1/tokens           admin    {"name", "role", "station"?} -> the token, once
//   DELETE /api/v1/tokens/{id}    admin    revoke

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
  json active = json::array();
  for (const auto& p : profiles) {
    if (p.active_version) active.push_back({{"profile", p.name}, {"version", *p.active_version}});
  }
  return JsonResponse(ctx.request, http::status::ok,
                      {{"status", ctx.app.shutting_down() ? "stopping" : "ok"},
                       {"schema_version", db::SchemaVersion(ctx.store().database())},
                       {"active_profiles", active},
                       {"time", FormatTime(ctx.now)}});
}

Response MetricsText(Context& ctx) {
  return TextResponse(ctx.request, http::status::ok, "text/plain; version=0.0.4; charset=utf-8",
                      ctx.app.metrics().Exposition());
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

// Only a local path may be the page to go to after login (no open redirect to another host).
std::string SafeNext(const std::map<std::string, std::string>& q) {
  const auto it = q.find("next");
  if (it == q.end() || it->second.empty() || it->second[0] != '/' ||
      (it->second.size() > 1 && (it->second[1] == '/' || it->second[1] == '\\'))) {
    return "/reports/shift";
  }
  return it->second;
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

Response Login(Context& ctx) {
  // An HTML form posts application/x-www-form-urlencoded: token=...&next=...
  const auto form = ParseQuery("?" + ctx.request.body());
  const auto token = form.find("token");
  if (token == form.end() || !ctx.store().Authenticate(token->second)) {
    return ErrorResponse(ctx.request, http::status::unauthorized, "unauthorized",
                         "the token is unknown or revoked", "token");
  }
  Response res = TextResponse(ctx.request, http::status::see_other, "text/plain", "");
  res.set(http::field::location, SafeNext(form));
  // HttpOnly: scripts on the page never see it; SameSite=Strict: no other site sends it.
  res.set(http::field::set_cookie, "epsqc_token=" + token->second +
                                       "; Path=/; HttpOnly; SameSite=Strict" +
                                       (ctx.app.config().tls ? "; Secure" : ""));
  return res;
}

json TokenJson(const db::TokenInfo& t) {
  json j = {{"id", t.id},
            {"name", t.name},
            {"role", std::string(db::RoleName(t.role))},
            {"created_at", FormatTime(t.created_at)}};
  j["station"] = t.station ? json(*t.station) : json(nullptr);
  j["revoked_at"] = t.revoked_at ? json(FormatTime(*t.revoked_at)) : json(nullptr);
  return j;
}

Response ListTokens(Context& ctx) {
  json items = json::array();
  for (const auto& t : ctx.store().ListTokens()) items.push_back(TokenJson(t));
  return JsonResponse(ctx.request, http::status::ok, {{"tokens", items}});
}

Response CreateToken(Context& ctx) {
  const json body = ctx.JsonBody();
  if (!body.is_object() || !body.contains("name") || !body["name"].is_string() ||
      body["name"].get<std::string>().empty()) {
    throw ApiError(http::status::unprocessable_entity, "invalid_input",
                   "name: a non-empty string is required", "name");
  }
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

void AddOperationsRoutes(std::vector<Route>& routes) {
  routes.push_back({http::verb::get, "/healthz", std::nullopt, Health, false, "readiness"});
  routes.push_back(
      {http::verb::get, "/metrics", std::nullopt, MetricsText, false, "Prometheus metrics"});
  routes.push_back({http::verb::get, "/api/v1", std::nullopt, RouteList, false, "this list"});
  routes.push_back({http::verb::get, "/login", std::nullopt, LoginPage, false, "log-in page"});
  routes.push_back({http::verb::post, "/login", std::nullopt, Login, false, "log in"});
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
