// The HTTP request path without a socket: arbitrary bytes parsed as an HTTP/1.1 request by
// Beast with the server's limits, screened and answered by App::Handle on an in-memory
// database. The first byte picks whose token is added (none, viewer, station, engineer, admin).
// Every request must be answered (Handle never throws) and never with a 500.
#include <unistd.h>

#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <cstddef>
#include <cstdint>
#include <fstream>
#include <memory>
#include <optional>
#include <string>

#include "db/database.hpp"
#include "db/store.hpp"
#include "server/api/app.hpp"

namespace {

struct World {
  std::unique_ptr<epsqc::api::App> app;
  std::string tokens[5];
  World() {
    epsqc::api::AppConfig config;
    // One file shared by the pool's connections (an in-memory database is private to one).
    config.db_path = "/tmp/epsqc_fuzz_http_" + std::to_string(::getpid()) + ".db";
    config.cause_budget_seconds = 0;
    config.request_deadline_seconds = 1;
    config.log = [](const std::string&) {};
    std::ifstream profile(std::string(EPSQC_SOURCE_DIR) + "/profiles/sp-eps-paper.json");
    config.default_profile = nlohmann::json::parse(profile);
    app = std::make_unique<epsqc::api::App>(config);
    auto store = app->AcquireStore();
    const epsqc::db::Role roles[] = {epsqc::db::Role::kViewer, epsqc::db::Role::kStation,
                                     epsqc::db::Role::kEngineer, epsqc::db::Role::kAdmin};
    const char* names[] = {"viewer", "station", "engineer", "admin"};
    for (int i = 0; i < 4; ++i) {
      tokens[i + 1] =
          store
              ->CreateToken(names[i], roles[i],
                            i == 1 ? std::optional<std::string>("L1-EOL-03") : std::nullopt, "fuzz",
                            app->Now())
              .token;
    }
    app->ReleaseStore(std::move(store));
  }
};

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static World world;
  if (size == 0) return 0;
  namespace http = boost::beast::http;
  http::request_parser<http::string_body> parser;
  parser.eager(true);
  parser.body_limit(1u << 20);
  parser.header_limit(64 * 1024);
  boost::beast::error_code ec;
  parser.put(boost::asio::buffer(data + 1, size - 1), ec);
  if (ec || !parser.is_header_done()) return 0;  // Beast answers these (400) in the server
  epsqc::api::Request request = parser.release();
  // Lab jobs run for seconds in the background: not this harness's business.
  if (request.method() == http::verb::post && request.target().starts_with("/api/v1/lab/jobs"))
    return 0;
  const int who = data[0] % 5;
  if (who > 0) request.set(http::field::authorization, "Bearer " + world.tokens[who]);
  if (auto early = world.app->Screen(request, "fuzz")) {
    if (early->result_int() >= 500) __builtin_trap();
    return 0;
  }
  const epsqc::api::Response res = world.app->Handle(request, "fuzz");
  // 503 is a storage or deadline answer; 500 would be a bug.
  if (res.result_int() == 500) __builtin_trap();
  return 0;
}
