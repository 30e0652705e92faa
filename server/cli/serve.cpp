/// `epsqc serve`: the EOL checker daemon. Flags, or a JSON config file with the same keys
/// (flags win), sensible defaults: `epsqc serve --db var/epsqc.db` creates and migrates the
/// database, loads the shipped default profile into an empty one, and listens on
/// 127.0.0.1:8080. Logs one JSON line per request and per event on stdout.

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <set>

#include "core/common/error.hpp"
#include "db/database.hpp"
#include "server/api/app.hpp"
#include "server/cli/commands.hpp"
#include "server/http/server.hpp"

namespace epsqc::cli {

// The default profile (profiles/sp-eps-paper.json), embedded at build time.
extern const char* const kDefaultProfileJson;

namespace {

using nlohmann::json;

struct ServeArgs {
  std::string db, listen, config, tls_cert, tls_key;
  int threads = -1;
  long long body_limit = -1;
  double read_timeout = -1, write_timeout = -1;
  double cause_budget = -1;
  double benchmark_cache_mb = -1;
  double measured_at_past_hours = -1, measured_at_future_seconds = -1;
  double request_deadline = -1;
  int max_connections = -1;
  int workers = -1;
  bool no_default_profile = false;
};

// host:port -> (host, port); InputError naming the option otherwise.
std::pair<std::string, unsigned short> ParseListen(const std::string& text,
                                                   const std::string& where) {
  const auto colon = text.rfind(':');
  if (colon == std::string::npos || colon == 0) {
    throw InputError("", where, "must be HOST:PORT such as 127.0.0.1:8080, got '" + text + "'");
  }
  std::string host = text.substr(0, colon);
  if (host.size() > 2 && host.front() == '[' && host.back() == ']')
    host = host.substr(1, host.size() - 2);
  const std::string port = text.substr(colon + 1);
  char* end = nullptr;
  const long p = std::strtol(port.c_str(), &end, 10);
  if (port.empty() || *end != '\0' || p < 0 || p > 65535) {
    throw InputError("", where, "port must be 0..65535, got '" + port + "'");
  }
  return {host, static_cast<unsigned short>(p)};
}

// Reads the config file: an object with known keys only (a typo must not be ignored).
json ReadConfig(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw InputError(path, "", "cannot open the config file");
  json config;
  try {
    config = json::parse(in);
  } catch (const json::parse_error& e) {
    throw InputError(path, "", std::string("not valid JSON: ") + e.what());
  }
  if (!config.is_object()) throw InputError(path, "", "must be a JSON object");
  // clang-format off
  static const std::set<std::string> known = {
      "db", "listen", "threads", "body_limit", "read_timeout", "write_timeout", "tls_cert",
      "tls_key", "default_profile", "time_zone", "shifts", "lab_workers", "lab_max_queued",
      "workers", "max_queued", "cause_budget", "benchmark_cache_mb", "measured_at_past_hours",
      "measured_at_future_seconds", "request_deadline", "max_connections", "session_hours",
      "metrics_token", "integrity_check"};
  // clang-format on
  for (const auto& [key, value] : config.items()) {
    if (!known.contains(key)) {
      std::string list;
      for (const auto& k : known) list += (list.empty() ? "" : ", ") + k;
      throw InputError(path, "field " + key, "unknown key (known: " + list + ")");
    }
  }
  return config;
}

template <typename T>
T ConfigValue(const json& config, const std::string& key, const std::string& path, T fallback) {
  if (!config.contains(key)) return fallback;
  try {
    return config[key].get<T>();
  } catch (const json::exception&) {
    throw InputError(path, "field " + key, "has the wrong type: " + config[key].dump());
  }
}

// A setting from its flag (given when `flag` >= 0) or else the config file, within [lo, hi]
// ((lo, hi] when `lo_open`); an InputError naming the flag or the config field otherwise. A
// NaN from the file fails the check.
template <typename T>
T Bounded(T flag, const json& config, const std::string& key, const std::string& path, T fallback,
          T lo, T hi, bool lo_open, const std::string& range) {
  const bool from_flag = flag >= 0;
  const T v = from_flag ? flag : ConfigValue<T>(config, key, path, fallback);
  if (!((lo_open ? v > lo : v >= lo) && v <= hi)) {
    std::string dashed = key;
    std::replace(dashed.begin(), dashed.end(), '_', '-');
    throw InputError(from_flag ? "" : path, from_flag ? "--" + dashed : "field " + key,
                     "must be " + range);
  }
  return v;
}

// Before anything opens a SQLite file for writing: its directory exists (created on first
// start, as `--db var/epsqc.db` promises), it can be written, and SQLite's own check finds it
// sound (a corrupt database is refused, never migrated or written over).
void CheckSqliteFile(const std::string& path, const json& config, const std::string& cfg) {
  const auto dir = std::filesystem::path(path).parent_path();
  if (!dir.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(dir, ec);
    if (ec) throw InputError(path, "", "cannot create its directory: " + ec.message());
  }
  // A database that cannot be written (a disk remounted read-only after an error) is refused
  // with that cause before SQLite is asked to open it.
  if (const std::string problem = db::WriteProblem(path); !problem.empty()) {
    throw InputError(path, "", problem);
  }
  const std::string check = ConfigValue<std::string>(config, "integrity_check", cfg, "quick");
  if (check != "quick" && check != "full" && check != "off") {
    throw InputError(cfg, "field integrity_check",
                     "must be quick, full or off, got '" + check + "'");
  }
  if (check == "off") return;
  std::vector<std::string> problems;
  try {
    problems = db::CheckIntegrity(path, check == "full");
  } catch (const db::Error& e) {
    throw InputError(path, "", e.what());
  }
  if (!problems.empty()) {
    std::string list;
    for (const auto& p : problems) list += (list.empty() ? "" : "; ") + p;
    throw InputError(path, "",
                     "the database is corrupt (PRAGMA " +
                         std::string(check == "full" ? "integrity_check" : "quick_check") + ": " +
                         list +
                         "); it was not changed. Restore the last backup (epsqc backup) or "
                         "move it away to start with an empty one");
  }
}

int RunServe(const ServeArgs& a) {
  const json config = a.config.empty() ? json::object() : ReadConfig(a.config);
  const std::string& cfg = a.config;
  api::AppConfig app_config;
  app_config.db_path = !a.db.empty() ? a.db : ConfigValue<std::string>(config, "db", cfg, "");
  if (app_config.db_path.empty())
    throw InputError("", "--db", "is required (a SQLite file or a postgresql:// URI)");
  http_server::ServerOptions options;
  const std::string listen =
      !a.listen.empty() ? a.listen
                        : ConfigValue<std::string>(config, "listen", cfg, "127.0.0.1:8080");
  std::tie(options.address, options.port) =
      ParseListen(listen, a.listen.empty() ? cfg + " listen" : "--listen");
  options.threads = a.threads >= 0 ? a.threads : ConfigValue<int>(config, "threads", cfg, 0);
  const long long limit =
      a.body_limit >= 0 ? a.body_limit
                        : ConfigValue<long long>(config, "body_limit", cfg, 32LL * 1024 * 1024);
  if (limit < 1024) throw InputError("", "--body-limit", "must be at least 1024 bytes");
  options.body_limit = static_cast<std::size_t>(limit);
  app_config.body_limit = options.body_limit;
  auto seconds = [&](double flag, const char* key, double fallback) {
    const double s = flag >= 0 ? flag : ConfigValue<double>(config, key, cfg, fallback);
    if (!(s > 0)) throw InputError("", std::string("--") + key, "must be > 0 seconds");
    return std::chrono::milliseconds(static_cast<long long>(s * 1000));
  };
  options.read_timeout = seconds(a.read_timeout, "read_timeout", 30);
  options.write_timeout = seconds(a.write_timeout, "write_timeout", 30);
  const std::string cert =
      !a.tls_cert.empty() ? a.tls_cert : ConfigValue<std::string>(config, "tls_cert", cfg, "");
  const std::string key =
      !a.tls_key.empty() ? a.tls_key : ConfigValue<std::string>(config, "tls_key", cfg, "");
  if (!cert.empty()) options.tls_cert = cert;
  app_config.tls = !cert.empty();
  if (!key.empty()) options.tls_key = key;
  app_config.lab_workers = ConfigValue<int>(config, "lab_workers", cfg, 1);
  app_config.lab_max_queued = static_cast<std::size_t>(
      Bounded(-1, config, "lab_max_queued", cfg, 16, 1, 10000, false, "1..10000"));
  app_config.session_max_age_seconds =
      std::lround(3600 * Bounded(-1.0, config, "session_hours", cfg, 12.0, 0.0, 744.0, true,
                                 "in (0, 744] hours"));
  app_config.metrics_need_token = ConfigValue<bool>(config, "metrics_token", cfg, false);
  // The probable-cause search is bounded by work (the profile's probable_causes.max_evaluations);
  // this is only the wall-clock guard that marks a search overrunning it partial.
  app_config.cause_budget_seconds =
      Bounded(a.cause_budget, config, "cause_budget", cfg, kDefaultCauseGuardSeconds, 0.0, 60.0,
              false, "0..60 seconds (0: no probable causes)");
  app_config.benchmark_cache_bytes =
      static_cast<std::size_t>(1024 * 1024 *
                               Bounded(a.benchmark_cache_mb, config, "benchmark_cache_mb", cfg,
                                       256.0, 0.0, 1048576.0, false, "0..1048576 MiB"));
  const double past_hours = Bounded(a.measured_at_past_hours, config, "measured_at_past_hours", cfg,
                                    168.0, 0.0, 87840.0, false, "0..87840 hours");
  const double future_s =
      Bounded(a.measured_at_future_seconds, config, "measured_at_future_seconds", cfg, 300.0, 0.0,
              86400.0, false, "0..86400 seconds");
  app_config.request_deadline_seconds = Bounded(a.request_deadline, config, "request_deadline", cfg,
                                                10.0, 0.0, 600.0, true, "in (0, 600] seconds");
  options.max_connections = Bounded(a.max_connections, config, "max_connections", cfg, 256, 1,
                                    100000, false, "1..100000");
  app_config.measured_at_past_seconds = past_hours * 3600;
  app_config.measured_at_future_seconds = future_s;
  if (config.contains("time_zone")) app_config.shift_calendar["time_zone"] = config["time_zone"];
  if (config.contains("shifts")) app_config.shift_calendar["shifts"] = config["shifts"];
  const bool load_default =
      !a.no_default_profile && ConfigValue<bool>(config, "default_profile", cfg, true);
  if (load_default) app_config.default_profile = json::parse(kDefaultProfileJson);

  db::Locator locator;
  try {
    locator = db::ParseLocator(app_config.db_path);
  } catch (const db::Error& e) {
    throw InputError("", "--db", e.what());
  }
  if (locator.backend == db::Backend::kSqlite) CheckSqliteFile(locator.target, config, cfg);
  std::unique_ptr<api::App> app;
  try {
    app = std::make_unique<api::App>(app_config);
  } catch (const db::Error& e) {
    throw InputError(locator.display, "", e.what());
  }
  auto log_event = [&app](const std::string& event, const std::string& detail) {
    app->Log({{"ts", times::FormatIsoUtc(app->Now())},
              {"level", "info"},
              {"event", event},
              {"detail", detail}});
  };
  // A unit's check (~1 s for a failed one: its probable causes) runs on the worker pool.
  options.workers = a.workers >= 0 ? a.workers : ConfigValue<int>(config, "workers", cfg, 0);
  options.max_queued =
      static_cast<std::size_t>(std::max(1, ConfigValue<int>(config, "max_queued", cfg, 32)));
  options.offload = [&app](const api::Request& request) { return app->Offloaded(request); };
  options.screen = [&app](const api::Request& header, const std::string& peer) {
    return app->Screen(header, peer);
  };
  options.at_connection_limit = [&app](bool shed) { app->metrics().CountConnectionAtLimit(shed); };
  std::unique_ptr<http_server::Server> server;
  try {
    server = std::make_unique<http_server::Server>(
        options,
        [&app](const api::Request& request, const std::string& peer) {
          return app->Handle(request, peer);
        },
        log_event);
  } catch (const std::invalid_argument& e) {
    throw InputError("", "--tls-cert/--tls-key", e.what());  // the certificate or key
  } catch (const std::runtime_error& e) {
    throw InputError("", "--listen", e.what());
  }
  app->Log({{"ts", times::FormatIsoUtc(app->Now())},
            {"level", "info"},
            {"event", "listening"},
            {"address", options.address},
            {"port", server->port()},
            {"tls", server->tls()},
            {"db", locator.display},
            {"db_backend", db::BackendName(locator.backend)},
            {"threads", options.threads},
            {"workers", options.workers},
            {"max_queued", options.max_queued},
            {"url", std::string(server->tls() ? "https" : "http") + "://" + options.address + ":" +
                        std::to_string(server->port())}});
  server->Run(/*handle_signals=*/true);
  // Every connection is closed: finish the lab's running jobs, then close the database.
  app->BeginShutdown();
  app->Log({{"ts", times::FormatIsoUtc(app->Now())}, {"level", "info"}, {"event", "stopped"}});
  app.reset();
  return 0;
}

}  // namespace

void AddServeCommand(CLI::App& app) {
  auto args = std::make_shared<ServeArgs>();
  CLI::App* cmd = app.add_subcommand(
      "serve",
      "Run the EOL checker daemon: stations POST measured traces, get a verdict against the\n"
      "active profile's tolerance bands; profiles, shift reports, the model lab over HTTP\n"
      "(docs/http-api.md). Stops gracefully on SIGTERM or SIGINT.");
  cmd->add_option("--db", args->db, "SQLite database file (created and migrated if needed)");
  cmd->add_option("--listen", args->listen,
                  "HOST:PORT to listen on (default 127.0.0.1:8080; "
                  "port 0 picks a free one, logged)");
  cmd->add_option("--config", args->config,
                  "JSON config file with the same keys (db, listen, threads, body_limit,\n"
                  "read_timeout, write_timeout, tls_cert, tls_key, default_profile, time_zone,\n"
                  "shifts, lab_workers, workers, max_queued, cause_budget, benchmark_cache_mb,\n"
                  "measured_at_past_hours, measured_at_future_seconds, request_deadline,\n"
                  "max_connections, lab_max_queued, session_hours, metrics_token,\n"
                  "integrity_check); flags win");
  cmd->add_option("--threads", args->threads, "I/O threads (default: one per core)");
  cmd->add_option("--workers", args->workers,
                  "threads that check submitted units, off the I/O threads (default: one per "
                  "core)");
  // The bounded numbers (Bounded() checks them, naming the flag).
  struct NumberOption {
    const char* flag;
    double* value;
    const char* help;
  };
  for (const NumberOption& o :
       {NumberOption{"--cause-budget", &args->cause_budget,
                     "wall-clock guard [s] of a failed unit's probable-cause search, which is "
                     "bounded by work (the profile's probable_causes.max_evaluations); a search "
                     "past it is marked partial (default 10; 0: no search)"},
        NumberOption{"--benchmark-cache-mb", &args->benchmark_cache_mb,
                     "MiB of prepared benchmarks kept in memory (default 256)"},
        NumberOption{"--measured-at-past-hours", &args->measured_at_past_hours,
                     "how far before its receipt a submission's measured_at may lie (default "
                     "168)"},
        NumberOption{"--measured-at-future-seconds", &args->measured_at_future_seconds,
                     "how far after its receipt (a station clock ahead; default 300)"},
        NumberOption{"--request-deadline", &args->request_deadline,
                     "seconds a heavy request's simulations may take (default 10)"}}) {
    cmd->add_option(o.flag, *o.value, o.help);
  }
  cmd->add_option("--max-connections", args->max_connections,
                  "open connections at once (default 256); at the limit a new one closes the "
                  "connection idle longest, and is answered 503 and closed only when every open "
                  "one is busy with a request");
  cmd->add_option("--body-limit", args->body_limit,
                  "largest request body [bytes] (default 32 MiB)");
  cmd->add_option("--read-timeout", args->read_timeout, "seconds to read a request (default 30)");
  cmd->add_option("--write-timeout", args->write_timeout,
                  "seconds to write a response (default 30)");
  cmd->add_option("--tls-cert", args->tls_cert, "PEM certificate chain: serve HTTPS");
  cmd->add_option("--tls-key", args->tls_key, "PEM private key of --tls-cert");
  cmd->add_flag("--no-default-profile", args->no_default_profile,
                "do not load profiles/sp-eps-paper.json into an empty database");
  Actions()[cmd] = [args] { return RunServe(*args); };
}

}  // namespace epsqc::cli
