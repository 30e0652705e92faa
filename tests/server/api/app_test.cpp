// The HTTP API's route logic in-process: a real App (server/api/app.hpp) on a real SQLite file
// in a temporary directory, with the shipped default profile seeded as `epsqc serve` seeds it,
// tokens made by the real db::Store, and requests handed to App::Handle (and App::Screen)
// directly: no socket, no child process, a fixed clock. The daemon over real HTTP stays tested
// in tests/e2e/; this suite covers the routes' answers (status, error code, the field named,
// what got stored) quickly and more exhaustively.

#include "server/api/app.hpp"

#include <gtest/gtest.h>

#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <regex>
#include <string>
#include <vector>

#include "db/store.hpp"
#include "server/time/iso_time.hpp"
#include "tests/support/process_util.hpp"
#include "tests/support/station_util.hpp"
#include "tests/support/test_util.hpp"

namespace epsqc::api {
namespace {

using nlohmann::json;
using testing::GoodPulse;
using testing::MeasuredAt;
using testing::RackFrictionPulse;
using testing::SubmissionCsv;
using testing::SubmissionJson;

// The fixed "now" of every App here: shift A (06:00-14:00 UTC) of 2026-12-14, three hours after
// the fixtures' measured_at (2026-12-14T07:12:00Z).
db::Time Fixed(const std::string& iso) { return *times::ParseIsoTime(iso); }
const db::Time kNow = Fixed("2026-12-14T10:00:00Z");

struct Reply {
  int status = 0;
  std::string body;
  Response raw;
  json Json() const { return json::parse(body, nullptr, false); }
  std::string Code() const {
    const json j = Json();
    return j.is_object() && j.contains("error") ? j["error"].value("code", "") : "";
  }
  // The error's field, "" when it is null.
  std::string Field() const {
    const json j = Json();
    if (!j.is_object() || !j.contains("error") || !j["error"]["field"].is_string()) return "";
    return j["error"]["field"];
  }
  std::string Header(http::field f) const { return std::string(Sv(raw[f])); }
  std::string Header(const std::string& name) const { return std::string(Sv(raw[name])); }
};

Request MakeRequest(http::verb method, const std::string& target, const std::string& token = "",
                    const std::string& body = "", const std::string& type = "application/json") {
  Request r{method, target, 11};
  r.set(http::field::host, "127.0.0.1:8080");
  if (!token.empty()) r.set(http::field::authorization, "Bearer " + token);
  if (!body.empty() || method == http::verb::post) {
    r.set(http::field::content_type, type);
    r.body() = body;
  }
  r.prepare_payload();
  return r;
}

AppConfig Config(const testing::TempDir& dir, std::vector<std::string>* log) {
  AppConfig c;
  c.db_path = (dir / "epsqc.db").string();
  c.default_profile = json::parse(testing::ReadFile(testing::ProfilePath()));
  c.clock = [] { return kNow; };
  c.log = [log](const std::string& line) { log->push_back(line); };
  // A failed unit's probable-cause search is wall-clock bounded; the verdict is not.
  c.cause_budget_seconds = 0;
  return c;
}

class AppTest : public ::testing::Test {
 protected:
  void SetUp() override {
    app_ = std::make_unique<App>(Config(dir_, &log_));
    store_ = std::make_unique<db::Store>(app_->config().db_path);
    station_ = Token("st-l1-03", db::Role::kStation, "L1-EOL-03");
    viewer_ = Token("lead", db::Role::kViewer);
    engineer_ = Token("eng", db::Role::kEngineer);
    admin_ = Token("root", db::Role::kAdmin);
  }

  // A token as `epsqc token create` makes it: the real Store on the same file.
  std::string Token(const std::string& name, db::Role role,
                    const std::optional<std::string>& station = std::nullopt) {
    return store_->CreateToken(name, role, station, "test", kNow).token;
  }

  Reply Send(const Request& request) {
    Reply r;
    r.raw = app_->Handle(request, "127.0.0.1");
    r.status = static_cast<int>(r.raw.result_int());
    r.body = r.raw.body();
    return r;
  }
  Reply Get(const std::string& target, const std::string& token) {
    return Send(MakeRequest(http::verb::get, target, token));
  }
  Reply Post(const std::string& target, const std::string& body, const std::string& token,
             const std::string& type = "application/json") {
    return Send(MakeRequest(http::verb::post, target, token, body, type));
  }
  Reply Submit(const json& body, const std::string& token = "") {
    return Post("/api/v1/measurements", body.dump(), token.empty() ? station_ : token);
  }

  std::size_t Stored(const std::string& serial = "") {
    db::MeasurementQuery q;
    if (!serial.empty()) q.serials = {serial};
    q.limit = 100000;
    return store_->ListMeasurements(q).size();
  }

  testing::TempDir dir_{"epsqc_app"};
  std::vector<std::string> log_;
  std::unique_ptr<App> app_;
  std::unique_ptr<db::Store> store_;
  std::string station_, viewer_, engineer_, admin_;
};

void ExpectError(const Reply& r, int status, const std::string& code, const std::string& field,
                 const std::string& what) {
  EXPECT_EQ(r.status, status) << what << ": " << r.body;
  EXPECT_EQ(r.Code(), code) << what << ": " << r.body;
  EXPECT_EQ(r.Field(), field) << what << ": " << r.body;
  const json j = r.Json();
  ASSERT_TRUE(j.is_object() && j.contains("error")) << what << ": " << r.body;
  EXPECT_FALSE(j["error"].value("message", "").empty()) << what;
  EXPECT_EQ(r.Header(http::field::content_type), "application/json") << what;
}

// ---------------------------------------------------------------------------------------------
// Routes and roles

// "METHOD /path" -> x-epsqc-role of every operation of server/openapi.yaml.
std::map<std::string, std::string> OpenApiRoles() {
  std::ifstream in(std::string(EPSQC_SOURCE_DIR) + "/server/openapi.yaml");
  const std::regex path_line(R"(^  (/[^:\s]*):\s*$)");
  const std::regex method_line(R"(^    (get|post|put|patch|delete):\s*$)");
  const std::regex role_line(R"(^\s+x-epsqc-role:\s*(\w+)\s*$)");
  std::map<std::string, std::string> roles;
  std::string path, op, line;
  std::smatch m;
  while (std::getline(in, line)) {
    if (std::regex_match(line, m, path_line)) {
      path = m[1];
      op.clear();
    } else if (!path.empty() && std::regex_match(line, m, method_line)) {
      op = m[1].str();
      for (char& c : op) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
      op += " " + path;
    } else if (!op.empty() && std::regex_match(line, m, role_line)) {
      roles[op] = m[1];
    } else if (!line.empty() && line[0] != ' ') {
      path.clear();  // past `paths:`
      op.clear();
    }
  }
  return roles;
}

std::string RoleOf(const Route& r) { return r.role ? std::string(db::RoleName(*r.role)) : "none"; }

TEST_F(AppTest, TheRouteTableIsTheOneOpenApiDocumentsRoleForRole) {
  const auto documented = OpenApiRoles();
  ASSERT_GE(documented.size(), 20u);
  std::map<std::string, std::string> served;
  for (const Route& r : app_->routes()) {
    served[std::string(Sv(http::to_string(r.method))) + " " + r.pattern] = RoleOf(r);
  }
  EXPECT_EQ(served, documented);
  // The route list says the same.
  const Reply list = Get("/api/v1", "");
  ASSERT_EQ(list.status, 200) << list.body;
  std::map<std::string, std::string> listed;
  const json routes = list.Json()["routes"];
  for (const json& r : routes) {
    listed[r["method"].get<std::string>() + " " + r["path"].get<std::string>()] = r["role"];
  }
  EXPECT_EQ(listed, served);
}

TEST_F(AppTest, EveryRouteAnswersEveryRoleAsItsRoleRequiresAndScreenAgrees) {
  // A measurement and a lab job id exist so the paths with ids name real things.
  ASSERT_EQ(Submit(SubmissionJson(GoodPulse(), "EPS-ROLE")).status, 201);
  const std::string revoked = Token("gone", db::Role::kAdmin);
  store_->RevokeToken(store_->Authenticate(revoked)->token_id, "test", kNow);
  const std::map<std::string, int> rank = {
      {"none", -1}, {"viewer", 0}, {"station", 1}, {"engineer", 2}, {"admin", 3}};
  struct Caller {
    std::string who, token, authorization;
  };
  const std::vector<Caller> callers = {
      {"none", "", ""},
      {"revoked", revoked, ""},
      {"unknown", "0123456789abcdef0123456789abcdef", ""},
      {"basic", "", "Basic cm9vdDpyb290"},
      {"viewer", viewer_, ""},
      {"station", station_, ""},
      {"engineer", engineer_, ""},
      {"admin", admin_, ""},
  };
  int checked = 0;
  for (const Route& route : app_->routes()) {
    std::string path = route.pattern;
    for (const auto& [from, to] : std::vector<std::pair<std::string, std::string>>{
             {"{name}", "sp-eps-paper"}, {"{version}", "1"}, {"{serial}", "EPS-ROLE"}}) {
      if (auto p = path.find(from); p != std::string::npos) path.replace(p, from.size(), to);
    }
    // Token 999 does not exist: an admin's DELETE is a 404, never a revocation of a token
    // this test uses. Measurement and lab job 1.
    if (auto p = path.find("{id}"); p != std::string::npos) {
      path.replace(p, 4, route.pattern.starts_with("/api/v1/tokens") ? "999" : "1");
    }
    const std::string needed = RoleOf(route);
    for (const Caller& c : callers) {
      const std::string what =
          std::string(Sv(http::to_string(route.method))) + " " + path + " as " + c.who;
      // An empty object: a handler that runs answers 4xx for it, never 401/403 (and POST
      // /api/v1/tokens mints nothing from it).
      Request req =
          MakeRequest(route.method, path, c.token, route.method == http::verb::post ? "{}" : "");
      if (!c.authorization.empty()) req.set(http::field::authorization, c.authorization);
      if (path == "/login" && route.method == http::verb::post) {
        // The log-in form carries the token in its body and answers 303 or 401 by it.
        req = MakeRequest(route.method, path, "", "token=" + c.token,
                          "application/x-www-form-urlencoded");
        const Reply r = Send(req);
        EXPECT_EQ(r.status, rank.contains(c.who) && c.who != "none" ? 303 : 401) << what;
        ++checked;
        continue;
      }
      const std::optional<Response> screened = app_->Screen(req, "127.0.0.1");
      const Reply r = Send(req);
      EXPECT_LT(r.status, 500) << what << ": " << r.body;
      const bool authenticated = rank.contains(c.who) && c.who != "none";
      if (needed == "none") {
        EXPECT_NE(r.status, 401) << what;
        EXPECT_NE(r.status, 403) << what;
        EXPECT_FALSE(screened) << what;
      } else if (!authenticated) {
        EXPECT_EQ(r.status, 401) << what << ": " << r.body;
        EXPECT_EQ(r.Header(http::field::www_authenticate), "Bearer realm=\"epsqc\"") << what;
        if (route.page && c.token.empty()) {
          // A browser without the cookie is sent to the log-in page, back here after it.
          EXPECT_EQ(r.Header(http::field::content_type), "text/html") << what;
          EXPECT_NE(r.body.find("/login?next=" + path), std::string::npos) << what << r.body;
        } else {
          EXPECT_EQ(r.Code(), "unauthorized") << what;
          EXPECT_EQ(r.Field(), "Authorization") << what;
        }
        ASSERT_TRUE(screened) << what;
        EXPECT_EQ(screened->result_int(), 401u) << what;
        EXPECT_FALSE(screened->keep_alive()) << what << ": refused on its header, closed";
      } else if (rank.at(c.who) < rank.at(needed)) {
        EXPECT_EQ(r.status, 403) << what << ": " << r.body;
        EXPECT_EQ(r.Code(), "forbidden") << what;
        EXPECT_NE(r.Json()["error"]["message"].get<std::string>().find("'" + needed + "'"),
                  std::string::npos)
            << what << ": names the role needed: " << r.body;
        ASSERT_TRUE(screened) << what;
        EXPECT_EQ(screened->result_int(), 403u) << what;
      } else {
        EXPECT_NE(r.status, 401) << what << ": " << r.body;
        EXPECT_NE(r.status, 403) << what << ": " << r.body;
        EXPECT_FALSE(screened) << what << ": " << (screened ? screened->body() : "");
      }
      ++checked;
    }
  }
  EXPECT_EQ(checked, static_cast<int>(app_->routes().size() * callers.size()));
  // Nothing of the above stored a measurement or a token, or changed a profile.
  EXPECT_EQ(Stored(), 1u);
  EXPECT_EQ(store_->ListTokens().size(), 5u);
  EXPECT_EQ(store_->ListVersions("sp-eps-paper").size(), 1u);
}

TEST_F(AppTest, ARevokedTokenIs401AtOnceAndTokensOverTheApiAreAdminsOnly) {
  const Reply made =
      Post("/api/v1/tokens",
           json{{"name", "st-l2"}, {"role", "station"}, {"station", "L2-EOL-01"}}.dump(), admin_);
  ASSERT_EQ(made.status, 201) << made.body;
  const std::string token = made.Json()["token"];
  const std::int64_t id = made.Json()["id"];
  ASSERT_EQ(Submit(SubmissionJson(GoodPulse(), "EPS-L2", "L2-EOL-01"), token).status, 201);
  // Stored with its station and the line its name implies.
  db::MeasurementQuery l2;
  l2.serials = {"EPS-L2"};
  EXPECT_EQ(store_->ListMeasurements(l2).at(0).line, "L2");

  const Reply listed = Get("/api/v1/tokens", admin_);
  ASSERT_EQ(listed.status, 200);
  EXPECT_EQ(listed.body.find(token), std::string::npos) << "a token list never shows secrets";

  const Reply revoke =
      Send(MakeRequest(http::verb::delete_, "/api/v1/tokens/" + std::to_string(id), admin_));
  ASSERT_EQ(revoke.status, 200) << revoke.body;
  EXPECT_EQ(revoke.Json()["revoked"], true);
  const Reply refused = Submit(SubmissionJson(GoodPulse(), "EPS-L2b", "L2-EOL-01"), token);
  ExpectError(refused, 401, "unauthorized", "Authorization", "a revoked token");
  EXPECT_EQ(refused.Header(http::field::www_authenticate), "Bearer realm=\"epsqc\"");
  EXPECT_NE(refused.body.find("revoked"), std::string::npos);
  EXPECT_EQ(Stored("EPS-L2b"), 0u);
  // Revoking it again, or a token that never was: 404; an id that is no id: 400 naming it.
  ExpectError(
      Send(MakeRequest(http::verb::delete_, "/api/v1/tokens/" + std::to_string(id), admin_)), 404,
      "not_found", "", "a second revocation");
  ExpectError(Send(MakeRequest(http::verb::delete_, "/api/v1/tokens/x1", admin_)), 400,
              "bad_parameter", "id", "a token id of letters");
  // A revoked token's name may be used again; a live one's not.
  EXPECT_EQ(
      Post("/api/v1/tokens", json{{"name", "st-l2"}, {"role", "viewer"}}.dump(), admin_).status,
      201);
  ExpectError(Post("/api/v1/tokens", json{{"name", "st-l2"}, {"role", "viewer"}}.dump(), admin_),
              409, "conflict", "", "a live token's name");
  struct Case {
    std::string name;
    json body;
    std::string field;
  };
  for (const Case& c : std::vector<Case>{
           {"no name", {{"role", "viewer"}}, "name"},
           {"an empty name", {{"name", ""}, {"role", "viewer"}}, "name"},
           {"a role no one has", {{"name", "x"}, {"role", "god"}}, "role"},
           {"a role that is a number", {{"name", "x"}, {"role", 3}}, "role"},
           {"an unbound station token", {{"name", "x"}, {"role", "station"}}, "station"},
           {"a viewer bound to a station",
            {{"name", "x"}, {"role", "viewer"}, {"station", "L1-EOL-03"}},
            "station"},
           // PostgreSQL keeps no NUL in a text; a name or station goes into logs and headers.
           {"a name with a NUL byte",
            {{"name", std::string("a\0b", 3)}, {"role", "viewer"}},
            "name"},
           {"a name on two lines", {{"name", "a\nb"}, {"role", "viewer"}}, "name"},
           {"a name of 129 bytes", {{"name", std::string(129, 'n')}, {"role", "viewer"}}, "name"},
           {"a station with a NUL byte",
            {{"name", "x"}, {"role", "station"}, {"station", std::string("L1\0", 3)}},
            "station"},
       }) {
    ExpectError(Post("/api/v1/tokens", c.body.dump(), admin_), 422, "invalid_input", c.field,
                c.name);
  }
  EXPECT_EQ(store_->ListTokens().size(), 6u);  // 4 of SetUp, st-l2 revoked, st-l2 again
  ExpectError(Post("/api/v1/tokens", json{{"name", "y"}, {"role", "admin"}}.dump(), engineer_), 403,
              "forbidden", "", "an engineer minting an admin");
}

TEST_F(AppTest, TheLoginCookieOpensPagesAndTheApiAndAChangeWithItNeedsTheCsrfTokenAndOurOrigin) {
  const std::string cookie = "theme=dark; epsqc_token=" + engineer_;
  Request page = MakeRequest(http::verb::get, "/reports/shift?date=2026-12-14&shift=A");
  page.set(http::field::cookie, cookie);
  const Reply html = Send(page);
  EXPECT_EQ(html.status, 200) << html.body.substr(0, 300);
  EXPECT_NE(html.Header(http::field::content_type).find("text/html"), std::string::npos);
  // The console reads the API with the cookie alone.
  Request api = MakeRequest(http::verb::get, "/api/v1/reports/shift?date=2026-12-14&shift=A");
  api.set(http::field::cookie, cookie);
  EXPECT_EQ(Send(api).status, 200);
  // Its session answer carries the CSRF token, derived from the cookie's token.
  Request session = MakeRequest(http::verb::get, "/api/v1/session");
  session.set(http::field::cookie, cookie);
  const Reply who = Send(session);
  ASSERT_EQ(who.status, 200) << who.body;
  EXPECT_EQ(who.Json()["role"], "engineer");
  const std::string csrf = who.Json()["csrf_token"];
  EXPECT_EQ(csrf.size(), 64u);
  EXPECT_EQ(csrf, CsrfToken(engineer_));
  EXPECT_NE(csrf, CsrfToken(viewer_));
  // With a Bearer token there is no cookie session, so no CSRF token either.
  EXPECT_TRUE(Get("/api/v1/session", engineer_).Json()["csrf_token"].is_null());

  // A change made with the cookie: refused without the CSRF token, with another session's,
  // and from another site's page even with the right one; accepted from our page with it.
  auto activate = [&](const std::string& csrf_header, const std::string& origin,
                      const std::string& fetch_site) {
    Request r = MakeRequest(http::verb::post, "/api/v1/profiles/sp-eps-paper/activate", "",
                            R"({"version": 1, "reason": "re-activated in a test"})");
    r.set(http::field::cookie, cookie);
    r.set(http::field::host, "eol-qc.plant.local:8080");
    if (!csrf_header.empty()) r.set("X-CSRF-Token", csrf_header);
    if (!origin.empty()) r.set(http::field::origin, origin);
    if (!fetch_site.empty()) r.set("Sec-Fetch-Site", fetch_site);
    return Send(r);
  };
  ExpectError(activate("", "", ""), 403, "csrf_token", "X-CSRF-Token", "no CSRF token");
  ExpectError(activate(CsrfToken(viewer_), "", ""), 403, "csrf_token", "X-CSRF-Token",
              "another session's CSRF token");
  // The last hex digit changed (the token is random: never "changed" to the digit it has).
  const std::string one_off = csrf.substr(0, 63) + (csrf.back() == '0' ? "1" : "0");
  ExpectError(activate(one_off, "", ""), 403, "csrf_token", "X-CSRF-Token",
              "a CSRF token one digit off");
  ExpectError(activate(csrf, "https://evil.example", ""), 403, "cross_origin", "Origin",
              "another site's Origin");
  ExpectError(activate(csrf, "", "cross-site"), 403, "cross_origin", "Origin",
              "Sec-Fetch-Site: cross-site");
  const auto audit_rows = [&] { return store_->AuditLog("sp-eps-paper").size(); };
  const std::size_t before = audit_rows();
  const Reply ok = activate(csrf, "http://eol-qc.plant.local:8080", "same-origin");
  EXPECT_EQ(ok.status, 200) << ok.body;
  ASSERT_EQ(audit_rows(), before + 1) << "each refused change stored nothing";
  EXPECT_EQ(store_->AuditLog("sp-eps-paper").back().details["reason"], "re-activated in a test");
  // A Bearer client (a station, a script) needs no CSRF token: no browser sends its header.
  EXPECT_EQ(Post("/api/v1/profiles/sp-eps-paper/activate", R"({"version": 1})", engineer_).status,
            200);

  // Log-in sets that cookie (no Secure without TLS), only for a live token, only same-origin.
  const Reply login = Post("/login", "token=" + viewer_ + "&next=%2Freports%2Fshift%3Fshift%3DB",
                           "", "application/x-www-form-urlencoded");
  ASSERT_EQ(login.status, 303) << login.body;
  EXPECT_EQ(login.Header(http::field::location), "/reports/shift?shift=B");
  EXPECT_EQ(login.Header(http::field::set_cookie),
            "epsqc_token=" + viewer_ + "; Path=/; Max-Age=43200; HttpOnly; SameSite=Strict");
  Request cross = MakeRequest(http::verb::post, "/login", "", "token=" + viewer_,
                              "application/x-www-form-urlencoded");
  cross.set(http::field::origin, "https://evil.example");
  ExpectError(Send(cross), 403, "cross_origin", "Origin", "a cross-origin log-in");
  ExpectError(Post("/login", "token=not-hex", "", "application/x-www-form-urlencoded"), 401,
              "unauthorized", "token", "a log-in with no token's shape");
}

TEST(AppConfigTest, MetricsTakeAViewerTokenWhenConfiguredAndTlsMakesTheCookieSecure) {
  testing::TempDir dir("epsqc_app");
  std::vector<std::string> log;
  AppConfig config = Config(dir, &log);
  config.metrics_need_token = true;
  config.tls = true;
  config.session_max_age_seconds = 600;
  App app(config);
  db::Store store(config.db_path);
  const std::string viewer = store.CreateToken("prom", db::Role::kViewer, {}, "test", kNow).token;
  const Response anonymous = app.Handle(MakeRequest(http::verb::get, "/metrics"));
  EXPECT_EQ(anonymous.result_int(), 401u);
  const Response metrics = app.Handle(MakeRequest(http::verb::get, "/metrics", viewer));
  EXPECT_EQ(metrics.result_int(), 200u);
  EXPECT_NE(metrics.body().find("epsqc_"), std::string::npos);
  const Response login = app.Handle(MakeRequest(http::verb::post, "/login", "", "token=" + viewer,
                                                "application/x-www-form-urlencoded"));
  ASSERT_EQ(login.result_int(), 303u);
  EXPECT_EQ(std::string(Sv(login[http::field::set_cookie])),
            "epsqc_token=" + viewer + "; Path=/; Max-Age=600; HttpOnly; SameSite=Strict; Secure");
}

// ---------------------------------------------------------------------------------------------
// Station submissions

TEST_F(AppTest, ASubmissionIsAnswered201WithItsVerdictAndStoredOnce) {
  const json body = SubmissionJson(GoodPulse(), "EPS-0001", "L1-EOL-03", "key-0001");
  const Reply first = Submit(body);
  ASSERT_EQ(first.status, 201) << first.body;
  const json answer = first.Json();
  EXPECT_EQ(answer["verdict"], "pass");
  EXPECT_EQ(answer["serial"], "EPS-0001");
  EXPECT_EQ(answer["station"], "L1-EOL-03");
  EXPECT_EQ(answer["line"], "L1");
  EXPECT_EQ(answer["profile"], "sp-eps-paper");
  EXPECT_EQ(answer["profile_version"], 1);
  EXPECT_EQ(answer["attempt"], 1);
  EXPECT_EQ(answer["retest"], false);
  EXPECT_EQ(answer["measured_at"], "2026-12-14T07:12:00.000Z");
  EXPECT_EQ(answer["received_at"], "2026-12-14T10:00:00.000Z");  // the App's clock
  const std::int64_t id = answer["id"];
  EXPECT_EQ(first.Header(http::field::location), "/api/v1/measurements/" + std::to_string(id));

  // What got stored: one measurement, its samples bit for bit, its result the answer given.
  ASSERT_EQ(Stored("EPS-0001"), 1u);
  const auto m = store_->GetMeasurement(id);
  ASSERT_TRUE(m);
  EXPECT_EQ(m->station, "L1-EOL-03");
  EXPECT_EQ(m->test, "pulse");
  EXPECT_EQ(m->received_at, kNow);
  EXPECT_EQ(m->measured_at, Fixed("2026-12-14T07:12:00Z"));
  EXPECT_EQ(m->idempotency_key, "key-0001");
  EXPECT_EQ(m->trace.columns, GoodPulse().columns);
  const auto result = store_->GetResult(id);
  ASSERT_TRUE(result);
  EXPECT_EQ(result->verdict, db::Verdict::kPass);
  EXPECT_EQ(result->response, answer);

  // The same key again: the first answer (200, same Location), nothing more stored.
  const Reply again = Submit(body);
  EXPECT_EQ(again.status, 200) << again.body;
  EXPECT_EQ(again.Json(), answer);
  EXPECT_EQ(again.Header(http::field::location), first.Header(http::field::location));
  EXPECT_EQ(Stored("EPS-0001"), 1u);
  // The same key for another trace, serial or test: 409 naming the key, nothing stored.
  json other_trace = SubmissionJson(RackFrictionPulse(), "EPS-0001", "L1-EOL-03", "key-0001");
  json other_serial = body;
  other_serial["serial"] = "EPS-0002";
  for (const json& b : {other_trace, other_serial}) {
    ExpectError(Submit(b), 409, "idempotency_conflict", "idempotency_key", "a reused key");
  }
  EXPECT_EQ(Stored(), 1u);
  // A key is a station's own: another station may use the same one for its own unit.
  const std::string l2 = Token("st-l2", db::Role::kStation, "L2-EOL-01");
  const Reply l2_reply =
      Submit(SubmissionJson(GoodPulse(), "EPS-0002", "L2-EOL-01", "key-0001"), l2);
  EXPECT_EQ(l2_reply.status, 201) << l2_reply.body;
  EXPECT_EQ(Stored(), 2u);
}

// A lock held past the busy timeout (5 s) makes a submission 503 and /healthz say so; only a
// request that then writes to the store clears it, not a read that succeeds. Jobs are queued in
// the store too: a re-evaluation cannot be queued while it is locked.
TEST_F(AppTest, OnlyAWriteThatReachedTheStoreClearsAStorageFailure) {
  db::Database holder(app_->config().db_path);
  holder.Execute("BEGIN EXCLUSIVE");
  const json unit = SubmissionJson(GoodPulse(), "EPS-LOCKED");
  ExpectError(Submit(unit), 503, "storage_unavailable", "", "the lock is held");
  EXPECT_EQ(Get("/healthz", "").status, 503);
  const Reply queued =
      Post("/api/v1/profiles/sp-eps-paper/reevaluate", R"({"version": 1})", engineer_);
  EXPECT_EQ(queued.status, 503) << queued.body;
  EXPECT_NE(queued.body.find("storage_unavailable"), std::string::npos) << queued.body;
  EXPECT_EQ(Get("/healthz", "").status, 503) << "a refused job is no proof the storage is back";
  holder.Execute("ROLLBACK");
  EXPECT_EQ(Submit(unit).status, 201);
  EXPECT_EQ(Get("/healthz", "").status, 200);
  EXPECT_EQ(Stored("EPS-LOCKED"), 1u);
}

TEST_F(AppTest, ARetestIsStoredAgainAndCountedAndAFailedUnitSaysWhy) {
  const Reply fail = Submit(SubmissionJson(RackFrictionPulse(), "EPS-RT"));
  ASSERT_EQ(fail.status, 201) << fail.body;
  EXPECT_EQ(fail.Json()["verdict"], "fail");
  EXPECT_FALSE(fail.Json()["violations"].empty()) << fail.body;
  const Reply pass = Submit(SubmissionJson(GoodPulse(), "EPS-RT"));
  ASSERT_EQ(pass.status, 201) << pass.body;
  EXPECT_EQ(pass.Json()["attempt"], 2);
  EXPECT_EQ(pass.Json()["retest"], true);
  EXPECT_EQ(Stored("EPS-RT"), 2u);
  // The pulse passed on its retest; the plan's chirp has not run: the unit is incomplete.
  EXPECT_EQ(pass.Json()["unit"]["verdict"], "incomplete");
  EXPECT_EQ(pass.Json()["unit"]["missing"], json({"chirp"}));
  const Reply unit = Get("/api/v1/units/EPS-RT", viewer_);
  ASSERT_EQ(unit.status, 200) << unit.body;
  EXPECT_EQ(unit.Json()["verdict"], "incomplete");
  EXPECT_EQ(unit.Json()["tests"]["pulse"]["attempts"], 2);
  EXPECT_TRUE(unit.Json()["tests"]["chirp"]["last"].is_null());
  EXPECT_EQ(unit.Json()["tests"]["chirp"]["required"], true);
  const Reply chirp =
      Submit(SubmissionJson(testing::SyntheticMeasurement(testing::Paper(), testing::Paper().model, "chirp", 41).trace, "EPS-RT"));
  ASSERT_EQ(chirp.status, 201) << chirp.body;
  EXPECT_EQ(chirp.Json()["attempt"], 1);  // another test is no retest
  EXPECT_EQ(Get("/api/v1/units/EPS-RT", viewer_).Json()["verdict"], "pass");
  // The CSV form of the same trace gets the same verdict.
  const Reply csv =
      Post("/api/v1/measurements", SubmissionCsv(GoodPulse(), "EPS-CSV"), station_, "text/csv");
  ASSERT_EQ(csv.status, 201) << csv.body;
  EXPECT_EQ(csv.Json()["verdict"], "pass");
  EXPECT_EQ(csv.Json()["measured_at"], "2026-12-14T07:13:00.000Z");
}

TEST_F(AppTest, AMalformedSubmissionNamesItsFieldAndStoresNothing) {
  ASSERT_EQ(Submit(SubmissionJson(GoodPulse(), "EPS-KEEP")).status, 201);
  const json good = SubmissionJson(GoodPulse(), "EPS-X");
  auto with = [&](auto change) {
    json j = good;
    change(j);
    return j.dump();
  };
  std::string nan_body;
  {
    json j = good;
    j["channels"]["T_tb"][17] = 123456.0;
    nan_body = j.dump();
    nan_body.replace(nan_body.find("123456.0"), 8, "NaN");
  }
  const std::string l2 = Token("st-l2", db::Role::kStation, "L2-EOL-01");
  struct Case {
    std::string name, body, type;
    int status;
    std::string code, field;
    std::string token = "";
  };
  const std::vector<Case> cases = {
      {"malformed JSON", "{\"serial\": ", "application/json", 400, "malformed_json", "body"},
      {"not an object", "[1, 2]", "application/json", 400, "malformed_json", "body"},
      {"text/plain", good.dump(), "text/plain", 415, "unsupported_media_type", "Content-Type"},
      {"another station's token", good.dump(), "application/json", 403, "wrong_station", "station",
       l2},
      {"unknown profile", with([](json& j) { j["profile"] = "no-such"; }), "application/json", 404,
       "unknown_profile", "profile"},
      {"unknown test", with([](json& j) { j["test"] = "sine"; }), "application/json", 404,
       "unknown_test", "test"},
      {"NaN sample", nan_body, "application/json", 422, "invalid_trace", "channels.T_tb[17]"},
      {"null sample", with([](json& j) { j["channels"]["T_tb"][5] = nullptr; }), "application/json",
       422, "invalid_trace", "channels.T_tb[5]"},
      {"a string sample", with([](json& j) { j["channels"]["T_in"][0] = "0.1"; }),
       "application/json", 422, "invalid_trace", "channels.T_in[0]"},
      {"ragged channels", with([](json& j) { j["channels"]["theta_sw"].erase(10); }),
       "application/json", 422, "invalid_trace", "channels.theta_sw"},
      {"t not increasing", with([](json& j) { j["channels"]["t"][100] = 0.05; }),
       "application/json", 422, "invalid_trace", "channels.t[100]"},
      {"wrong unit", with([](json& j) {
         j["units"] = {{"theta_sw", "mm"}};
       }),
       "application/json", 422, "invalid_trace", "units.theta_sw"},
      {"missing serial", with([](json& j) { j.erase("serial"); }), "application/json", 422,
       "invalid_trace", "serial"},
      {"a serial that is a number", with([](json& j) { j["serial"] = 17; }), "application/json",
       422, "invalid_trace", "serial"},
      {"missing station", with([](json& j) { j.erase("station"); }), "application/json", 422,
       "invalid_trace", "station"},
      {"missing channels", with([](json& j) { j.erase("channels"); }), "application/json", 422,
       "invalid_trace", "channels"},
      {"bad time", with([](json& j) { j["measured_at"] = "14.12.2026 07:12"; }), "application/json",
       422, "invalid_trace", "measured_at"},
      {"a key of 5000 characters",
       with([](json& j) { j["idempotency_key"] = std::string(5000, 'k'); }), "application/json",
       400, "json_limit", "idempotency_key"},
  };
  for (const Case& c : cases) {
    const Reply r =
        Post("/api/v1/measurements", c.body, c.token.empty() ? station_ : c.token, c.type);
    ExpectError(r, c.status, c.code, c.field, c.name);
  }
  EXPECT_EQ(Stored("EPS-X"), 0u);
  EXPECT_EQ(Stored(), 1u);
}

TEST_F(AppTest, MeasuredAtMustLieInTheWindowAroundTheAppsClockToTheMillisecond) {
  // Default window: 7 days back, 300 s ahead of the fixed now (10:00:00Z).
  struct Case {
    std::string at;
    bool accepted;
  };
  int n = 0;
  for (const Case& c : std::vector<Case>{{"2026-12-14T10:05:00.000Z", true},
                                         {"2026-12-14T10:05:00.001Z", false},
                                         {"2026-12-07T10:00:00.000Z", true},
                                         {"2026-12-07T09:59:59.999Z", false},
                                         {"9999-12-31T23:59:59Z", false}}) {
    json body = SubmissionJson(GoodPulse(), "EPS-W" + std::to_string(n++));
    body["measured_at"] = c.at;
    const Reply r = Submit(body);
    if (c.accepted) {
      EXPECT_EQ(r.status, 201) << c.at << ": " << r.body;
    } else {
      ExpectError(r, 422, "measured_at_out_of_window", "measured_at", c.at);
      EXPECT_NE(r.body.find("2026-12-14T10:00:00.000Z"), std::string::npos)
          << "names the time it was received: " << r.body;
    }
  }
  EXPECT_EQ(Stored(), 2u);
  // Without measured_at, the unit counts at the time it was received.
  json body = SubmissionJson(GoodPulse(), "EPS-NOW");
  body.erase("measured_at");
  const Reply r = Submit(body);
  ASSERT_EQ(r.status, 201) << r.body;
  EXPECT_EQ(r.Json()["measured_at"], "2026-12-14T10:00:00.000Z");
}

TEST_F(AppTest, AnEngineerMaySubmitForAnyStation) {
  // Only a station token is bound to its station; a higher role may post for any.
  const Reply r = Submit(SubmissionJson(GoodPulse(), "EPS-ENG", "L7-EOL-01"), engineer_);
  ASSERT_EQ(r.status, 201) << r.body;
  EXPECT_EQ(r.Json()["line"], "L7");
  EXPECT_EQ(Stored("EPS-ENG"), 1u);
}

// ---------------------------------------------------------------------------------------------
// Queries

TEST_F(AppTest, MeasurementQueriesCheckIdsTimesAndLimitsNamingTheParameter) {
  for (const char* at : {"2026-12-14T07:00:00Z", "2026-12-14T08:00:00Z", "2026-12-14T09:00:00Z"}) {
    json body = SubmissionJson(GoodPulse(), "EPS-Q");
    body["measured_at"] = at;
    ASSERT_EQ(Submit(body).status, 201);
  }
  const std::string list = "/api/v1/measurements";
  const json all = Get(list, viewer_).Json();
  ASSERT_EQ(all["count"], 3);
  EXPECT_EQ(all["limit"], 1000);
  EXPECT_EQ(all["measurements"][0]["measured_at"], "2026-12-14T09:00:00.000Z") << "newest first";
  EXPECT_EQ(Get(list + "?order=asc", viewer_).Json()["measurements"][0]["measured_at"],
            "2026-12-14T07:00:00.000Z");
  const json one = Get(list + "?limit=1", viewer_).Json();
  EXPECT_EQ(one["count"], 1);
  EXPECT_EQ(one["measurements"][0]["measured_at"], "2026-12-14T09:00:00.000Z");
  EXPECT_EQ(Get(list + "?limit=999999999", viewer_).Json()["limit"], 100000) << "capped";
  // [from, to): the 08:00 unit is in, the 09:00 one is not; a zone offset is a time too.
  const json window =
      Get(list + "?from=2026-12-14T08:00:00Z&to=2026-12-14T10:00:00%2B01:00", viewer_).Json();
  ASSERT_EQ(window["count"], 1) << window.dump();
  EXPECT_EQ(window["measurements"][0]["measured_at"], "2026-12-14T08:00:00.000Z");
  EXPECT_EQ(Get(list + "?serial=EPS-NONE", viewer_).Json()["count"], 0);
  EXPECT_EQ(Get(list + "?line=L1&station=L1-EOL-03&test=pulse&profile=sp-eps-paper", viewer_)
                .Json()["count"],
            3);

  struct Case {
    std::string name, target;
    int status;
    std::string code, field;
  };
  const std::string big(5000, '7');
  for (const Case& c : std::vector<Case>{
           {"limit 0", list + "?limit=0", 400, "bad_parameter", "limit"},
           {"a negative limit", list + "?limit=-1", 400, "bad_parameter", "limit"},
           {"a limit of letters", list + "?limit=ten", 400, "bad_parameter", "limit"},
           {"an empty limit", list + "?limit=", 400, "bad_parameter", "limit"},
           {"a limit of 10^30", list + "?limit=1000000000000000000000000000000", 400,
            "bad_parameter", "limit"},
           {"from is no time", list + "?from=yesterday", 400, "bad_parameter", "from"},
           {"to without a zone", list + "?to=2026-12-14T08:00:00", 400, "bad_parameter", "to"},
           {"a date is no time", list + "?from=2026-12-14", 400, "bad_parameter", "from"},
           // The field is the raw `key=value` pair, not the parameter's name.
           {"a broken escape", list + "?serial=%zz", 400, "malformed_query", "serial=%zz"},
           {"id 0", list + "/0", 400, "bad_parameter", "id"},
           {"id -1", list + "/-1", 400, "bad_parameter", "id"},
           {"id 1.5", list + "/1.5", 400, "bad_parameter", "id"},
           {"an id of 5000 digits", list + "/" + big, 400, "bad_parameter", "id"},
           {"an id that is not there", list + "/999", 404, "unknown_measurement", "id"},
           {"a unit never measured", "/api/v1/units/EPS-NONE", 404, "unknown_unit", "serial"},
       }) {
    ExpectError(Get(c.target, viewer_), c.status, c.code, c.field, c.name);
  }
  // An id of 5000 digits is never echoed back.
  EXPECT_EQ(Get(list + "/" + big, viewer_).body.find(big.substr(0, 100)), std::string::npos);

  // One measurement: its result, and its samples only when asked.
  const std::int64_t id = all["measurements"][0]["id"];
  const json got = Get(list + "/" + std::to_string(id), viewer_).Json();
  EXPECT_EQ(got["result"]["verdict"], "pass");
  EXPECT_FALSE(got.contains("channels"));
  const json traced = Get(list + "/" + std::to_string(id) + "?trace=1", viewer_).Json();
  EXPECT_EQ(traced["channels"]["t"].size(), GoodPulse().channel("t").size());
  EXPECT_EQ(traced["units"], "SI");
}

// ---------------------------------------------------------------------------------------------
// Profiles

TEST_F(AppTest, ProfilesAreListedExportedVersionedAndActivatedByTheirRoutes) {
  const std::string base = "/api/v1/profiles/sp-eps-paper";
  const json list = Get("/api/v1/profiles", viewer_).Json();
  ASSERT_EQ(list["profiles"].size(), 1u) << list.dump();
  EXPECT_EQ(list["profiles"][0]["name"], "sp-eps-paper");
  EXPECT_EQ(list["profiles"][0]["active_version"], 1);
  EXPECT_EQ(list["profiles"][0]["created_at"], "2026-12-14T10:00:00.000Z");  // seeded "now"
  const json one = Get(base, viewer_).Json();
  ASSERT_EQ(one["versions"].size(), 1u);
  EXPECT_EQ(one["versions"][0]["author"], "epsqc");
  EXPECT_EQ(one["versions"][0]["active"], true);

  const Reply v1 = Get(base + "/versions/1", viewer_);
  ASSERT_EQ(v1.status, 200);
  EXPECT_EQ(v1.Header("X-Profile-Version"), "1");
  const json doc = v1.Json();
  EXPECT_EQ(doc["name"], "sp-eps-paper");
  EXPECT_EQ(doc["tests"], json::parse(testing::ReadFile(testing::ProfilePath()))["tests"]);
  EXPECT_EQ(Get(base + "/active", viewer_).Json(), doc);
  const Reply download = Get(base + "/versions/1?download=1", viewer_);
  EXPECT_EQ(download.Header(http::field::content_disposition),
            "attachment; filename=\"sp-eps-paper-v1.json\"");

  // Version 2: the same document with another description, not active until asked.
  json v2doc = doc;
  v2doc["description"] = "version two";
  const Reply added = Post(base + "/versions?comment=wider", v2doc.dump(), engineer_);
  ASSERT_EQ(added.status, 201) << added.body;
  EXPECT_EQ(added.Json()["version"]["version"], 2);
  EXPECT_EQ(added.Json()["version"]["author"], "eng");
  EXPECT_EQ(added.Json()["version"]["comment"], "wider");
  EXPECT_EQ(added.Json()["version"]["active"], false);
  EXPECT_EQ(added.Header(http::field::location), base + "/versions/2");
  EXPECT_EQ(store_->ActiveVersion("sp-eps-paper")->version, 1);
  const json diff = Get(base + "/diff?from=1&to=2", viewer_).Json();
  ASSERT_EQ(diff["changes"].size(), 1u) << diff.dump();
  EXPECT_EQ(diff["changes"][0]["path"], "/description");
  EXPECT_EQ(diff["changes"][0]["to"], "version two");

  const Reply activated = Post(base + "/activate", R"({"version": 2})", engineer_);
  ASSERT_EQ(activated.status, 200) << activated.body;
  EXPECT_EQ(activated.Json()["active_version"], 2);
  EXPECT_EQ(store_->ActiveVersion("sp-eps-paper")->version, 2);
  EXPECT_EQ(Get(base + "/active", viewer_).Header("X-Profile-Version"), "2");
  // A submission is now checked against version 2.
  const Reply r = Submit(SubmissionJson(GoodPulse(), "EPS-V2"));
  ASSERT_EQ(r.status, 201) << r.body;
  EXPECT_EQ(r.Json()["profile_version"], 2);

  // The audit log names who did what.
  const json audit = Get(base + "/audit", viewer_).Json()["audit"];
  ASSERT_GE(audit.size(), 4u) << audit.dump();
  EXPECT_EQ(audit.back()["action"], "profile.activate");
  EXPECT_EQ(audit.back()["actor"], "eng");
  EXPECT_EQ(audit.back()["at"], "2026-12-14T10:00:00.000Z");

  // A new profile from a document, activated at once.
  json other = doc;
  other["name"] = "sp-eps-b";
  const Reply created = Post("/api/v1/profiles?activate=1", other.dump(), engineer_);
  ASSERT_EQ(created.status, 201) << created.body;
  EXPECT_EQ(created.Json()["profile"]["active_version"], 1);
  EXPECT_EQ(store_->ListProfiles().size(), 2u);
}

TEST_F(AppTest, ABadProfileRequestNamesItsFieldAndChangesNothingStored) {
  const std::string base = "/api/v1/profiles/sp-eps-paper";
  const json doc = json::parse(testing::ReadFile(testing::ProfilePath()));
  auto with = [&](auto change) {
    json j = doc;
    change(j);
    return j.dump();
  };
  const auto audit_before = store_->AuditLog().size();
  struct Case {
    std::string name, target, body;
    int status;
    std::string code, field;
    std::string type = "application/json";
  };
  const std::vector<Case> cases = {
      {"a new profile without a name", "/api/v1/profiles", with([](json& j) { j.erase("name"); }),
       422, "invalid_profile", "name"},
      {"a name that climbs out", "/api/v1/profiles",
       with([](json& j) { j["name"] = "../etc/passwd"; }), 422, "invalid_profile", "name"},
      {"a name that is a dot-dot segment", "/api/v1/profiles",
       with([](json& j) { j["name"] = ".."; }), 422, "invalid_profile", "name"},
      {"a name that is a dot segment", "/api/v1/profiles", with([](json& j) { j["name"] = "."; }),
       422, "invalid_profile", "name"},
      {"a hidden name", "/api/v1/profiles", with([](json& j) { j["name"] = ".eps"; }), 422,
       "invalid_profile", "name"},
      {"a name that is taken", "/api/v1/profiles", doc.dump(), 409, "profile_exists", "name"},
      {"a new profile that is an array", "/api/v1/profiles", "[]", 422, "invalid_profile", "name"},
      {"a version naming another profile", base + "/versions",
       with([](json& j) { j["name"] = "sp-eps-other"; }), 422, "invalid_profile", "name"},
      {"a version that is an array", base + "/versions", "[1]", 422, "invalid_profile", "body"},
      {"a version that is no JSON", base + "/versions", "{\"model\": ", 400, "malformed_json",
       "body"},
      {"a version as text/plain", base + "/versions", doc.dump(), 415, "unsupported_media_type",
       "Content-Type", "text/plain"},
      {"a version of a profile that is not there", "/api/v1/profiles/no-such/versions", doc.dump(),
       404, "unknown_profile", "name"},
      {"a parameter that is a string", base + "/versions",
       with([](json& j) { j["model"]["parameters"]["J_sw"] = "heavy"; }), 422, "invalid_input",
       "model.parameters.J_sw"},
      {"a negative sample rate", base + "/versions",
       with([](json& j) { j["tests"]["pulse"]["sample_rate"] = -1000; }), 422, "invalid_input",
       "tests.pulse.sample_rate"},
      {"activate version 0", base + "/activate", R"({"version": 0})", 422, "invalid_input",
       "version"},
      {"activate version \"1\"", base + "/activate", R"({"version": "1"})", 422, "invalid_input",
       "version"},
      {"activate version 1.5", base + "/activate", R"({"version": 1.5})", 422, "invalid_input",
       "version"},
      {"activate version 10^12", base + "/activate", R"({"version": 1000000000000})", 422,
       "invalid_input", "version"},
      {"activate a version that is not there", base + "/activate", R"({"version": 7})", 404,
       "unknown_version", "version"},
      {"activate with no body", base + "/activate", "[]", 422, "invalid_input", "version"},
      {"a name of 129 characters", "/api/v1/profiles",
       with([](json& j) { j["name"] = std::string(129, 'p'); }), 422, "invalid_profile", "name"},
      {"a comment on two lines", base + "/versions?comment=first%0Asecond", doc.dump(), 422,
       "invalid_input", "comment"},
      {"a comment of 1001 characters", base + "/versions?comment=" + std::string(1001, 'c'),
       doc.dump(), 422, "invalid_input", "comment"},
      {"a comment with a NUL byte", base + "/versions?comment=a%00b", doc.dump(), 400,
       "bad_parameter", "comment"},
      {"a teach-in comment on two lines", base + "/teach-in",
       R"({"test": "pulse", "serials": ["A", "B", "C", "D", "E"], "comment": "a\nb"})", 422,
       "invalid_input", "comment"},
      {"a teach-in comment that is a number", base + "/teach-in",
       R"({"test": "pulse", "serials": ["A", "B", "C", "D", "E"], "comment": 7})", 422,
       "invalid_input", "comment"},
  };
  for (const Case& c : cases) {
    ExpectError(Post(c.target, c.body, engineer_, c.type), c.status, c.code, c.field, c.name);
  }
  struct GetCase {
    std::string name, target;
    int status;
    std::string code, field;
  };
  for (const GetCase& c : std::vector<GetCase>{
           {"a profile that is not there", "/api/v1/profiles/no-such", 404, "unknown_profile",
            "name"},
           {"its active version", "/api/v1/profiles/no-such/active", 404, "unknown_profile",
            "name"},
           {"version 2 of 1", base + "/versions/2", 404, "unknown_version", "version"},
           {"version 0", base + "/versions/0", 400, "bad_parameter", "version"},
           {"version abc", base + "/versions/abc", 400, "bad_parameter", "version"},
           {"version 10^7", base + "/versions/10000000", 400, "bad_parameter", "version"},
           {"a diff without from", base + "/diff?to=1", 400, "missing_parameter", "from"},
           {"a diff without to", base + "/diff?from=1", 400, "missing_parameter", "to"},
           {"a diff to abc", base + "/diff?from=1&to=abc", 400, "bad_parameter", "to"},
           {"a diff to version 9", base + "/diff?from=1&to=9", 404, "unknown_version", "to"},
           {"a NUL byte in a query value", "/api/v1/units?serial=EPS%00", 400, "bad_parameter",
            "serial"},
           {"a NUL byte in a query name", "/api/v1/units?se%00rial=EPS", 400, "bad_parameter",
            "se"},
       }) {
    ExpectError(Get(c.target, viewer_), c.status, c.code, c.field, c.name);
  }
  // Nothing was stored: one profile, one version, active; no audit row more.
  ASSERT_EQ(store_->ListProfiles().size(), 1u);
  EXPECT_EQ(store_->ListVersions("sp-eps-paper").size(), 1u);
  EXPECT_EQ(store_->ActiveVersion("sp-eps-paper")->version, 1);
  EXPECT_EQ(store_->AuditLog().size(), audit_before);
}

// ---------------------------------------------------------------------------------------------
// Shift reports

TEST_F(AppTest, TheShiftReportCountsTheShiftAskedForOrTheOneRunningByTheAppsClock) {
  ASSERT_EQ(
      Submit(MeasuredAt(SubmissionJson(RackFrictionPulse(), "EPS-S1"), "2026-12-14T06:10:00Z"))
          .status,
      201);
  ASSERT_EQ(
      Submit(MeasuredAt(SubmissionJson(GoodPulse(), "EPS-S1"), "2026-12-14T06:40:00Z")).status,
      201);
  ASSERT_EQ(
      Submit(MeasuredAt(SubmissionJson(GoodPulse(), "EPS-S2"), "2026-12-14T07:00:00Z")).status,
      201);
  ASSERT_EQ(
      Submit(MeasuredAt(SubmissionJson(GoodPulse(), "EPS-S3"), "2026-12-14T05:59:59.999Z")).status,
      201);
  const json a = Get("/api/v1/reports/shift?date=2026-12-14&shift=A", viewer_).Json();
  EXPECT_EQ(a["tested"], 2) << a.dump();
  EXPECT_EQ(a["passed"], 0);      // the plan is pulse then chirp: no chirp yet
  EXPECT_EQ(a["incomplete"], 2);
  EXPECT_EQ(a["failed"], 0);      // EPS-S1's failed pulse was retested and passed
  EXPECT_DOUBLE_EQ(a["first_pass_yield"].get<double>(), 0.0);
  // Without date and shift: the shift running at the App's now (10:00 UTC: A of 2026-12-14).
  EXPECT_EQ(Get("/api/v1/reports/shift", viewer_).Json(), a);
  // 05:59:59.999 is the night shift C that began on the 13th.
  EXPECT_EQ(Get("/api/v1/reports/shift?date=2026-12-13&shift=C", viewer_).Json()["tested"], 1);
  EXPECT_EQ(Get("/api/v1/reports/shift?date=2026-12-14&shift=A&line=L2", viewer_).Json()["tested"],
            0);
  struct Case {
    std::string name, query;
    std::string code, field;
  };
  for (const Case& c : std::vector<Case>{
           {"February 30th", "date=2026-02-30&shift=A", "bad_parameter", "date"},
           {"a date of words", "date=today&shift=A", "bad_parameter", "date"},
           {"a date with a time", "date=2026-12-14T06:00:00Z&shift=A", "bad_parameter", "date"},
           {"a shift not in the calendar", "date=2026-12-14&shift=Z", "bad_parameter", "shift"},
           {"a date without a shift", "date=2026-12-14", "missing_parameter", "shift"},
           {"a shift without a date", "shift=A", "missing_parameter", "date"},
           {"an empty date", "date=&shift=A", "missing_parameter", "date"},
       }) {
    ExpectError(Get("/api/v1/reports/shift?" + c.query, viewer_), 400, c.code, c.field, c.name);
    // The printable page refuses the same query the same way.
    ExpectError(Get("/reports/shift?" + c.query, viewer_), 400, c.code, c.field,
                c.name + " (page)");
  }
}

// ---------------------------------------------------------------------------------------------
// Routing

TEST_F(AppTest, AnUnknownRouteIs404AndAWrongMethod405WithAllowBeforeAnyToken) {
  const Reply wrong = Send(MakeRequest(http::verb::delete_, "/api/v1/measurements"));
  ExpectError(wrong, 405, "method_not_allowed", "", "DELETE /api/v1/measurements");
  EXPECT_EQ(wrong.Header(http::field::allow), "POST, GET");
  const Reply put = Send(MakeRequest(http::verb::put, "/api/v1/profiles/sp-eps-paper", admin_));
  ExpectError(put, 405, "method_not_allowed", "", "PUT a profile");
  EXPECT_EQ(put.Header(http::field::allow), "GET");
  ExpectError(Send(MakeRequest(http::verb::post, "/healthz", "", "{}")), 405, "method_not_allowed",
              "", "POST /healthz");
  for (const char* target :
       {"/api/v1/nothing-here", "/api/v2/measurements", "/api/v1/measurements/1/2", "/console",
        "/api/v1/profiles/sp-eps-paper/versions/1/x"}) {
    const Reply r = Get(target, viewer_);
    ExpectError(r, 404, "not_found", "", target);
    EXPECT_EQ(r.Header(http::field::www_authenticate), "") << target;
  }
  // Screen answers the same from the header alone.
  const auto screened = app_->Screen(MakeRequest(http::verb::delete_, "/api/v1/measurements"));
  ASSERT_TRUE(screened);
  EXPECT_EQ(screened->result_int(), 405u);
  // The trailing slash and the query string do not change the route.
  EXPECT_EQ(Get("/api/v1/profiles/?x=1", viewer_).status, 200);
  EXPECT_EQ(Get("/healthz", "").Json()["status"], "ok");
}

TEST_F(AppTest, EveryRequestIsOneLogLineWithItsRouteAndNeverItsToken) {
  log_.clear();
  Get("/api/v1/measurements?limit=0", viewer_);
  Get("/api/v1/profiles", "0123456789abcdef0123456789abcdef");
  Submit(SubmissionJson(GoodPulse(), "EPS-LOG"));
  ASSERT_EQ(log_.size(), 3u);
  const json first = json::parse(log_[0]);
  EXPECT_EQ(first["event"], "request");
  EXPECT_EQ(first["route"], "GET /api/v1/measurements");
  EXPECT_EQ(first["status"], 400);
  EXPECT_EQ(first["principal"], "lead");
  EXPECT_EQ(first["ts"], "2026-12-14T10:00:00.000Z");
  EXPECT_EQ(json::parse(log_[1])["status"], 401);
  EXPECT_EQ(json::parse(log_[2])["route"], "POST /api/v1/measurements");
  for (const std::string& line : log_) {
    for (const std::string& token :
         {viewer_, station_, std::string("0123456789abcdef0123456789abcdef")}) {
      EXPECT_EQ(line.find(token), std::string::npos) << line;
    }
  }
}

// The console: its page needs a session (a person without one goes to the log-in page), its
// files are public and embedded, and both carry a policy that lets only this daemon's own
// script, style and API run.
TEST_F(AppTest, TheConsolePageNeedsASessionAndItsFilesComeFromTheBinaryUnderAStrictPolicy) {
  const Reply anonymous = Get("/", "");
  EXPECT_EQ(anonymous.status, 401);
  EXPECT_NE(anonymous.body.find("url=/login?next=/"), std::string::npos) << anonymous.body;
  Request with_cookie = MakeRequest(http::verb::get, "/");
  with_cookie.set(http::field::cookie, "epsqc_token=" + viewer_);
  const Reply page = Send(with_cookie);
  ASSERT_EQ(page.status, 200) << page.body;
  EXPECT_NE(page.body.find("<script src=\"/console/app.js\"></script>"), std::string::npos);
  EXPECT_EQ(page.Header(http::field::cache_control), "no-store");
  const std::string policy = page.Header("Content-Security-Policy");
  EXPECT_NE(policy.find("script-src 'self'"), std::string::npos) << policy;
  EXPECT_EQ(policy.find("unsafe"), std::string::npos) << policy;
  EXPECT_NE(policy.find("frame-ancestors 'none'"), std::string::npos) << policy;
  for (const auto& [file, type] : std::vector<std::pair<std::string, std::string>>{
           {"app.js", "text/javascript; charset=utf-8"},
           {"app.css", "text/css; charset=utf-8"},
           {"uplot.js", "text/javascript; charset=utf-8"},
           {"uplot.css", "text/css; charset=utf-8"}}) {
    const Reply r = Get("/console/" + file, "");
    EXPECT_EQ(r.status, 200) << file;
    EXPECT_EQ(r.Header(http::field::content_type), type) << file;
    EXPECT_GT(r.body.size(), 1000u) << file;
    EXPECT_EQ(r.Header("X-Content-Type-Options"), "nosniff") << file;
  }
  EXPECT_NE(Get("/console/uplot.js", "").body.find("uPlot"), std::string::npos);
  for (const char* missing :
       {"/console/index.html", "/console/nothing.js", "/console/..%2Fapp.js"}) {
    ExpectError(Get(missing, ""), 404, "not_found", "file", missing);
  }
  // The session answer: who, the role; a viewer's session is a viewer's.
  Request session = MakeRequest(http::verb::get, "/api/v1/session");
  session.set(http::field::cookie, "epsqc_token=" + viewer_);
  const json who = Send(session).Json();
  EXPECT_EQ(who["role"], "viewer");
  EXPECT_EQ(who["csrf_token"], CsrfToken(viewer_));
  ExpectError(Get("/api/v1/session", ""), 401, "unauthorized", "Authorization", "no session");
}

// An activation's reason goes into the audit log; a reason that is not one line of text is
// refused and changes nothing.
TEST_F(AppTest, AnActivationKeepsItsReasonInTheAuditLogAndRefusesABadOne) {
  const std::size_t before = store_->AuditLog("sp-eps-paper").size();
  for (const char* body :
       {R"({"version": 1, "reason": 42})", R"({"version": 1, "reason": "two\nlines"})"}) {
    ExpectError(Post("/api/v1/profiles/sp-eps-paper/activate", body, engineer_), 422,
                "invalid_input", "reason", body);
  }
  const json long_reason = {{"version", 1}, {"reason", std::string(1001, 'x')}};
  ExpectError(Post("/api/v1/profiles/sp-eps-paper/activate", long_reason.dump(), engineer_), 422,
              "invalid_input", "reason", "1001 characters");
  EXPECT_EQ(store_->AuditLog("sp-eps-paper").size(), before);
  const json good = {{"version", 1}, {"reason", "<b>the</b> band was too wide"}};
  ASSERT_EQ(Post("/api/v1/profiles/sp-eps-paper/activate", good.dump(), engineer_).status, 200);
  const auto audit = Get("/api/v1/profiles/sp-eps-paper/audit", viewer_).Json()["audit"];
  EXPECT_EQ(audit.back()["details"]["reason"], "<b>the</b> band was too wide");
}

}  // namespace
}  // namespace epsqc::api
