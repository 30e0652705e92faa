// epsqc_bombs: the worst request of each class the daemon must survive (issue 10), sent to a
// running `epsqc serve`, as a benchmark: it reports, never asserts (the hostile-request tests
// assert the answers). For each class, the request is sent --repeat times, one at a time, while
// a second thread probes `GET /healthz` every 20 ms; it prints the answer (status and error
// code), the answer time (median and worst of the repeats), the worst /healthz time during them
// and the daemon's peak RSS (VmHWM of /proc/PID/status) after them.
//
//   deploy/bombs.sh [--repeat 3] [--no-build]      (starts a fresh daemon and runs this)
//
// Prints a table and one JSON line (schema epsqc.bombs/1). Exit 0 when the daemon answered
// /healthz after every class, 1 otherwise, 2 for a usage error.

#include <CLI/CLI.hpp>
#include <algorithm>
#include <atomic>
#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <functional>
#include <iostream>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <vector>

#include "core/model/profile.hpp"
#include "tests/support/proc_stats.hpp"
#include "tests/support/station_util.hpp"

namespace {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
using tcp = asio::ip::tcp;
using nlohmann::json;
using Clock = std::chrono::steady_clock;
using epsqc::testing::GoodPulse;
using epsqc::testing::PeakRssKiB;
using epsqc::testing::RackFrictionPulse;
using epsqc::testing::SubmissionJson;

struct Answer {
  int status = 0;  // 0: no answer (the connection closed or timed out)
  std::string body;
  double ms = 0;
};

struct Target {
  std::string host = "127.0.0.1";
  unsigned short port = 0;
};

// One request on a fresh connection, with a 700 s limit (past any deadline the daemon allows).
Answer Send(const Target& to, http::verb method, const std::string& path, const std::string& body,
            const std::string& type, const std::string& token) {
  Answer a;
  const auto t0 = Clock::now();
  try {
    asio::io_context ioc;
    beast::tcp_stream stream(ioc);
    stream.expires_after(std::chrono::seconds(700));
    stream.connect(tcp::resolver(ioc).resolve(to.host, std::to_string(to.port)));
    http::request<http::string_body> req(method, path, 11);
    req.set(http::field::host, to.host);
    if (!token.empty()) req.set(http::field::authorization, "Bearer " + token);
    if (!type.empty()) req.set(http::field::content_type, type);
    req.body() = body;
    req.prepare_payload();
    http::write(stream, req);
    beast::flat_buffer buffer;
    http::response_parser<http::string_body> parser;
    parser.body_limit(64u << 20);
    http::read(stream, buffer, parser);
    a.status = static_cast<int>(parser.get().result_int());
    a.body = parser.get().body();
  } catch (const std::exception& e) {
    a.body = e.what();
  }
  a.ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
  return a;
}

std::string ErrorCode(const Answer& a) {
  const json j = json::parse(a.body, nullptr, false);
  if (j.is_object() && j.contains("error") && j["error"].is_object())
    return j["error"].value("code", "");
  if (j.is_object() && j.contains("state")) return j["state"].get<std::string>();
  return "";
}

// Polls GET `url` every 10 ms until the job's state is not one of `waiting`, at most 700 s;
// the last answer.
Answer PollJob(const Target& to, const std::string& url, const std::string& token,
               const std::vector<std::string>& waiting) {
  Answer last;
  const auto until = Clock::now() + std::chrono::seconds(700);
  while (Clock::now() < until) {
    last = Send(to, http::verb::get, url, "", "", token);
    const json s = json::parse(last.body, nullptr, false);
    const std::string state = s.is_object() ? s.value("state", "") : "";
    if (std::find(waiting.begin(), waiting.end(), state) == waiting.end()) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return last;
}

struct Bomb {
  std::string klass, name;
  std::function<Answer()> send;  // sends it once; the answer that counts
  std::size_t bytes = 0;         // of the body, for the table
};

std::string Nested(int depth) { return std::string(depth, '[') + std::string(depth, ']'); }

}  // namespace

int main(int argc, char** argv) {
  CLI::App cli{"epsqc_bombs: the worst request of each class, against a running epsqc serve"};
  Target to;
  std::string station, engineer;
  long pid = 0;
  int repeat = 3;
  cli.add_option("--host", to.host, "daemon address");
  cli.add_option("--port", to.port, "daemon port")->required();
  cli.add_option("--station-token", station, "a station token bound to L1-EOL-03")->required();
  cli.add_option("--engineer-token", engineer, "an engineer token")->required();
  cli.add_option("--pid", pid, "the daemon's pid (for its peak RSS)")->required();
  cli.add_option("--repeat", repeat, "times each request is sent")->check(CLI::Range(1, 100));
  CLI11_PARSE(cli, argc, argv);

  const std::string json_type = "application/json";
  auto post = [&](const std::string& path, const std::string& body, const std::string& token,
                  const std::string& type = "application/json") {
    return [=, &to] { return Send(to, http::verb::post, path, body, type, token); };
  };
  const std::string measurements = "/api/v1/measurements";
  int serial = 0;
  auto unit = [&](const epsqc::Trace& trace) {
    return SubmissionJson(trace, "EPS-BOMB-" + std::to_string(++serial)).dump();
  };

  std::vector<Bomb> bombs;
  auto add = [&](std::string klass, std::string name, std::string path, std::string body,
                 const std::string& token, std::string type = "application/json") {
    const std::size_t bytes = body.size();
    bombs.push_back({std::move(klass), std::move(name), post(path, body, token, type), bytes});
  };
  // JSON shape: refused while parsing.
  {
    json j = SubmissionJson(GoodPulse(), "EPS-BOMB-DEEP");
    j["units"] = "@@";
    std::string text = j.dump();
    text.replace(text.find("\"@@\""), 4, Nested(1000000));
    add("json shape", "units nested 10^6 deep", measurements, text, station);
    json wide = SubmissionJson(GoodPulse(), "EPS-BOMB-WIDE");
    wide["channels"]["t"] = std::vector<int>(1300000, 0);
    add("json shape", "1.3 million samples in channels.t", measurements, wide.dump(), station);
  }
  // CSV: refused line by line.
  {
    const std::string good = epsqc::testing::SubmissionCsv(GoodPulse(), "EPS-BOMB-CSV");
    add("csv", "a header and 8 million blank lines", measurements,
        good.substr(0, good.find("t[")) + "t[s],T_in[N*m]\n" + std::string(8000000, '\n'), station,
        "text/csv");
  }
  // Trace grid: refused before any simulation.
  {
    json j = SubmissionJson(GoodPulse(), "EPS-BOMB-GRID");
    for (std::size_t k = 0; k < j["channels"]["t"].size(); ++k) j["channels"]["t"][k] = 1e-9 * k;
    add("trace grid", "2001 samples over 2 us", measurements, j.dump(), station);
  }
  // The heaviest accepted submission: a failed unit, with its probable-cause search.
  bombs.push_back({"accepted work", "a failed unit (probable-cause search)",
                   [&] {
                     return Send(to, http::verb::post, measurements, unit(RackFrictionPulse()),
                                 json_type, station);
                   },
                   unit(RackFrictionPulse()).size()});
  // Profile drafts: past the bounds, and the largest within them (its benchmarks simulated
  // within the request deadline, or refused too_slow).
  {
    json over = epsqc::ProfileToJson(epsqc::testing::Paper());
    over["name"] = "bomb-over";
    over["tests"]["chirp"]["excitation"]["duration"] = 300;
    over["tests"]["chirp"]["sample_rate"] = 1e4;
    add("profile", "300 s at 10 kHz (past the bounds)", "/api/v1/profiles", over.dump(), engineer);
    // Each repeat a new profile name (an import of an existing name is 409).
    json big = epsqc::ProfileToJson(epsqc::testing::Paper());
    big["tests"]["chirp"]["excitation"]["duration"] = 600;
    big["tests"]["chirp"]["sample_rate"] = 333;
    const std::size_t big_bytes = big.dump().size();
    bombs.push_back({"profile", "600 s chirp at 333 Hz (the largest allowed)",
                     [&, big]() mutable {
                       big["name"] = "bomb-big-" + std::to_string(++serial);
                       return Send(to, http::verb::post, "/api/v1/profiles", big.dump(), json_type,
                                   engineer);
                     },
                     big_bytes});
  }
  // A diagnosis with the longest deadline there is, cancelled once it runs: how long until
  // the job has stopped (the answer time here).
  bombs.push_back(
      {"lab job", "a 600 s diagnosis, cancelled while running",
       [&] {
         const Answer stored = Send(to, http::verb::post, measurements, unit(RackFrictionPulse()),
                                    json_type, station);
         const json m = json::parse(stored.body, nullptr, false);
         if (!m.is_object() || !m.contains("id")) return stored;
         const json job = {{"kind", "diagnose"},
                           {"profile", "sp-eps-paper"},
                           {"measurement_ids", {m["id"]}},
                           {"deadline", 600}};
         const Answer queued =
             Send(to, http::verb::post, "/api/v1/lab/jobs", job.dump(), json_type, engineer);
         const json q = json::parse(queued.body, nullptr, false);
         if (!q.is_object() || !q.contains("id")) return queued;
         const std::string url = "/api/v1/lab/jobs/" + std::to_string(q["id"].get<int>());
         PollJob(to, url, engineer, {"queued"});
         const auto t0 = Clock::now();
         Send(to, http::verb::delete_, url, "", "", engineer);
         Answer last = PollJob(to, url, engineer, {"running"});
         last.ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
         return last;
       },
       0});
  // Every unit stored so far re-checked against the active version: a background job; the
  // answer time is until it is done.
  bombs.push_back({"job", "a re-evaluation of every stored unit",
                   [&] {
                     const auto t0 = Clock::now();
                     const Answer queued =
                         Send(to, http::verb::post, "/api/v1/profiles/sp-eps-paper/reevaluate",
                              R"({"version": 1})", json_type, engineer);
                     const json q = json::parse(queued.body, nullptr, false);
                     if (!q.is_object() || !q.contains("id")) return queued;
                     const std::string url =
                         "/api/v1/lab/jobs/" + std::to_string(q["id"].get<int>());
                     Answer last = PollJob(to, url, engineer, {"queued", "running"});
                     last.ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
                     return last;
                   },
                   0});

  std::printf("%-14s %-46s %8s  %-28s %10s %10s %12s %9s\n", "class", "request", "body kB",
              "answer", "median ms", "worst ms", "healthz ms", "peak MiB");
  json out = {{"schema", "epsqc.bombs/1"}, {"repeat", repeat}, {"bombs", json::array()}};
  bool healthy = true;
  for (Bomb& b : bombs) {
    std::atomic<bool> done{false};
    double worst_healthz = 0;
    int failed_probes = 0;
    std::thread prober([&] {
      while (!done) {
        const Answer h = Send(to, http::verb::get, "/healthz", "", "", "");
        if (h.status != 200) ++failed_probes;
        worst_healthz = std::max(worst_healthz, h.ms);
        std::this_thread::sleep_for(std::chrono::milliseconds(20));
      }
    });
    std::vector<double> ms;
    Answer a;
    for (int r = 0; r < repeat; ++r) {
      a = b.send();
      ms.push_back(a.ms);
    }
    done = true;
    prober.join();
    std::sort(ms.begin(), ms.end());
    const Answer after = Send(to, http::verb::get, "/healthz", "", "", "");
    healthy = healthy && after.status == 200;
    const long kib = PeakRssKiB(pid);
    const std::string answer = std::to_string(a.status) + " " + ErrorCode(a);
    std::printf("%-14s %-46s %8zu  %-28s %10.1f %10.1f %12.1f %9ld\n", b.klass.c_str(),
                b.name.c_str(), b.bytes / 1024, answer.c_str(), ms[ms.size() / 2], ms.back(),
                worst_healthz, kib / 1024);
    out["bombs"].push_back({{"class", b.klass},
                            {"request", b.name},
                            {"body_bytes", b.bytes},
                            {"status", a.status},
                            {"code", ErrorCode(a)},
                            {"median_ms", ms[ms.size() / 2]},
                            {"worst_ms", ms.back()},
                            {"healthz_worst_ms", worst_healthz},
                            {"healthz_failed", failed_probes},
                            {"healthz_after", after.status},
                            {"peak_rss_kib", kib}});
  }
  std::cout << out.dump() << "\n";
  return healthy ? 0 : 1;
}
