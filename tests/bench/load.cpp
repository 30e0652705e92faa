// epsqc_load: a load generator for `epsqc serve`. N keep-alive connections (C++20 coroutines on
// one Boost.Asio thread, so the client takes at most one of the machine's cores) send M station
// submissions in total to `POST /api/v1/measurements` as JSON, each the same trace with its own
// serial. It measures what a plant cares about: submissions per second that got their verdict
// (201), the latency a station sees (p50/p90/p99/max, from the first byte written to the last
// byte read), every answer that was not 201 (by status, with the first error body of each), and
// the daemon's memory (VmRSS every 0.5 s and VmHWM at the end, from /proc/PID/status).
//
//   build/release/epsqc simulate --profile profiles/sp-eps-paper.json --test pulse
//       --channels t,T_in,T_tb,theta_sw --noise T_tb=0.005 --noise theta_sw=0.0005 --seed 1
//       --out /tmp/p.csv
//   build/release/tests/bench/epsqc_load --port 8080 --token TOKEN --trace /tmp/p.csv --pid PID
//
// (deploy/load.sh does all of it against a fresh daemon.)
//
// Prints a table and one JSON line (schema epsqc.load/1). Exit 0 when every measured request got
// 201, 1 when any did not, 2 for a usage or input error.

#include <CLI/CLI.hpp>
#include <algorithm>
#include <atomic>
#include <boost/asio/awaitable.hpp>
#include <boost/asio/co_spawn.hpp>
#include <boost/asio/detached.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/redirect_error.hpp>
#include <boost/asio/use_awaitable.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "core/common/error.hpp"
#include "core/trace/trace.hpp"

namespace {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
using tcp = asio::ip::tcp;
using boost::system::error_code;
using nlohmann::json;
using Clock = std::chrono::steady_clock;

struct Options {
  std::string host = "127.0.0.1";
  unsigned short port = 0;
  std::string token;
  int connections = 8;
  long requests = 10000;
  long warmup = 0;
  std::string trace_path;
  long pid = 0;
  std::string station = "L1-EOL-LOAD";
  std::string profile = "sp-eps-paper";
  std::string test;  // empty: the trace's `# test:`, else pulse
  std::string serial_prefix;
  bool idempotency = false;
  double timeout_s = 60;
};

// The request body around the per-request values (serial, idempotency key), so building a
// request costs a few small string writes and one copy of the samples, formatted once.
struct BodyTemplate {
  std::string head;  // {"serial":"
  std::string tail;  // ,"station":...,"channels":{...}}
  std::size_t size_hint = 0;

  std::string Make(const std::string& serial, const std::optional<std::string>& key) const {
    std::string body;
    body.reserve(size_hint + serial.size() + 64);
    body += head;
    body += serial;
    body += '"';
    if (key) {
      body += ",\"idempotency_key\":\"";
      body += *key;
      body += '"';
    }
    body += tail;
    return body;
  }
};

BodyTemplate MakeTemplate(const epsqc::Trace& trace, const Options& o, const std::string& test) {
  json channels = json::object();
  for (std::size_t i = 0; i < trace.channel_names.size(); ++i) {
    channels[trace.channel_names[i]] = trace.columns[i];  // SI: the daemon's default unit
  }
  BodyTemplate b;
  b.head = "{\"serial\":\"";
  b.tail = ",\"station\":" + json(o.station).dump() + ",\"profile\":" + json(o.profile).dump() +
           ",\"test\":" + json(test).dump() + ",\"channels\":" + channels.dump() + "}";
  b.size_hint = b.head.size() + b.tail.size();
  return b;
}

// Per-run results; touched only on the io_context thread.
struct Stats {
  std::vector<double> latency_ms;         // measured phase, every answered request
  std::map<int, long> status;             // measured phase, by HTTP status
  std::map<int, std::string> example;     // the first body of each non-201 status
  std::map<std::string, long> transport;  // connect/write/read failures, by message
  std::map<std::string, long> verdicts;
  long reconnects = 0;
};

struct Phase {
  long next = 0, limit = 0, offset = 0;  // request numbers [offset, offset + limit)
  bool measured = false;
};

struct Client {
  Options o;
  BodyTemplate body;
  std::string run_id;
  tcp::resolver::results_type endpoints;
  Stats stats;

  std::string Serial(long i) const {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%08ld", i);
    return o.serial_prefix + run_id + "-" + buf;
  }

  asio::awaitable<void> Worker(Phase& phase) {
    auto executor = co_await asio::this_coro::executor;
    std::optional<beast::tcp_stream> stream;
    beast::flat_buffer buffer;
    const auto timeout = std::chrono::milliseconds(static_cast<long long>(o.timeout_s * 1000));
    const std::string host_header = o.host + ":" + std::to_string(o.port);
    while (phase.next < phase.limit) {
      const long i = phase.offset + phase.next++;
      error_code ec;
      if (!stream) {
        stream.emplace(executor);
        stream->expires_after(timeout);
        co_await stream->async_connect(endpoints, asio::redirect_error(asio::use_awaitable, ec));
        if (ec) {
          if (phase.measured) ++stats.transport["connect: " + ec.message()];
          stream.reset();
          continue;
        }
        stream->socket().set_option(tcp::no_delay(true), ec);
      }
      http::request<http::string_body> req{http::verb::post, "/api/v1/measurements", 11};
      req.set(http::field::host, host_header);
      req.set(http::field::user_agent, "epsqc_load");
      req.set(http::field::authorization, "Bearer " + o.token);
      req.set(http::field::content_type, "application/json");
      req.keep_alive(true);
      const std::string serial = Serial(i);
      req.body() = body.Make(
          serial, o.idempotency ? std::optional<std::string>("load-" + serial) : std::nullopt);
      req.prepare_payload();

      const auto t0 = Clock::now();
      stream->expires_after(timeout);
      co_await http::async_write(*stream, req, asio::redirect_error(asio::use_awaitable, ec));
      http::response<http::string_body> res;
      if (!ec) {
        http::response_parser<http::string_body> parser;
        parser.body_limit(16 * 1024 * 1024);
        co_await http::async_read(*stream, buffer, parser,
                                  asio::redirect_error(asio::use_awaitable, ec));
        if (!ec) res = parser.release();
      }
      const double ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
      if (ec) {
        if (phase.measured) ++stats.transport[std::string("request: ") + ec.message()];
        stream.reset();
        buffer.clear();
        ++stats.reconnects;
        continue;
      }
      if (phase.measured) {
        stats.latency_ms.push_back(ms);
        const int status = res.result_int();
        ++stats.status[status];
        if (status == 201 || status == 200) {
          const json answer = json::parse(res.body(), nullptr, false);
          const std::string verdict =
              answer.is_object() && answer.contains("verdict") && answer["verdict"].is_string()
                  ? answer["verdict"].get<std::string>()
                  : "?";
          ++stats.verdicts[verdict];
        }
        if (status != 201 && !stats.example.contains(status)) {
          stats.example[status] = res.body().substr(0, 400);
        }
      }
      if (!res.keep_alive()) {
        stream.reset();
        buffer.clear();
        ++stats.reconnects;
      }
    }
    if (stream) {
      error_code ignored;
      stream->socket().shutdown(tcp::socket::shutdown_both, ignored);
    }
  }

  // Runs one phase to completion on `ioc`; its wall time [s].
  double Run(asio::io_context& ioc, long offset, long count, bool measured) {
    Phase phase;
    phase.offset = offset;
    phase.limit = count;
    phase.measured = measured;
    const auto t0 = Clock::now();
    const int n = static_cast<int>(std::min<long>(o.connections, std::max<long>(count, 1)));
    for (int c = 0; c < n; ++c) asio::co_spawn(ioc, Worker(phase), asio::detached);
    ioc.restart();
    ioc.run();
    return std::chrono::duration<double>(Clock::now() - t0).count();
  }
};

// /proc/PID/status "VmRSS:   12345 kB" -> 12345; nothing if the process or the key is gone.
std::optional<long> ProcStatusKiB(long pid, const std::string& key) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind(key + ":", 0) == 0) {
      return std::strtol(line.c_str() + key.size() + 1, nullptr, 10);
    }
  }
  return std::nullopt;
}

// Samples the daemon's VmRSS every 0.5 s on its own thread until stopped.
class RssSampler {
 public:
  explicit RssSampler(long pid) : pid_(pid) {
    if (pid_ <= 0) return;
    start_ = ProcStatusKiB(pid_, "VmRSS");
    thread_ = std::thread([this] {
      std::unique_lock lock(mutex_);
      while (!stop_) {
        if (const auto rss = ProcStatusKiB(pid_, "VmRSS")) {
          peak_ = std::max(peak_.value_or(0), *rss);
          ++samples_;
        }
        wake_.wait_for(lock, std::chrono::milliseconds(500), [this] { return stop_; });
      }
    });
  }
  ~RssSampler() { Stop(); }

  json Stop() {
    if (pid_ <= 0) return nullptr;
    {
      std::lock_guard lock(mutex_);
      stop_ = true;
    }
    wake_.notify_all();
    if (thread_.joinable()) thread_.join();
    auto value = [](std::optional<long> v) { return v ? json(*v) : json(nullptr); };
    return {{"pid", pid_},
            {"samples", samples_},
            {"start_kib", value(start_)},
            {"peak_kib", value(peak_)},
            {"end_kib", value(ProcStatusKiB(pid_, "VmRSS"))},
            {"hwm_kib", value(ProcStatusKiB(pid_, "VmHWM"))}};
  }

 private:
  long pid_;
  std::optional<long> start_, peak_;
  long samples_ = 0;
  bool stop_ = false;
  std::mutex mutex_;
  std::condition_variable wake_;
  std::thread thread_;
};

// Nearest-rank percentile of sorted values.
double Percentile(const std::vector<double>& sorted, double q) {
  if (sorted.empty()) return 0;
  const auto rank = static_cast<std::size_t>(std::ceil(q * static_cast<double>(sorted.size())));
  return sorted[std::clamp<std::size_t>(rank, 1, sorted.size()) - 1];
}

double Round(double v, int digits) {
  const double f = std::pow(10.0, digits);
  return std::round(v * f) / f;
}

std::string MiB(const json& kib) {
  if (!kib.is_number()) return "?";
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.1f MiB", kib.get<double>() / 1024.0);
  return buf;
}

int Main(int argc, char** argv) {
  Options o;
  CLI::App cli{"epsqc_load: concurrent station submissions against `epsqc serve`"};
  cli.add_option("--host", o.host, "daemon address (default 127.0.0.1)");
  cli.add_option("--port", o.port, "daemon port")->required();
  cli.add_option("--token", o.token, "station (or higher) token; default $EPSQC_TOKEN");
  cli.add_option("--connections", o.connections, "concurrent keep-alive connections (default 8)")
      ->check(CLI::Range(1, 1024));
  cli.add_option("--requests", o.requests, "submissions measured, in total (default 10000)")
      ->check(CLI::Range(1L, 100000000L));
  cli.add_option("--warmup", o.warmup, "submissions sent first and not measured (default 0)")
      ->check(CLI::Range(0L, 100000000L));
  cli.add_option("--trace", o.trace_path, "trace CSV (epsqc simulate --channels ... --noise ...)")
      ->required();
  cli.add_option("--pid", o.pid, "the daemon's pid: sample its VmRSS every 0.5 s, VmHWM at end");
  cli.add_option("--station", o.station, "station of every submission (default L1-EOL-LOAD)");
  cli.add_option("--profile", o.profile, "profile of every submission (default sp-eps-paper)");
  cli.add_option("--test", o.test, "test (default: the trace's '# test:', else pulse)");
  cli.add_option("--serial-prefix", o.serial_prefix,
                 "prefix of the generated serials (default none: LOAD<time>-<n>)");
  cli.add_flag("--idempotency", o.idempotency, "send an idempotency_key (load-SERIAL) with each");
  cli.add_option("--timeout", o.timeout_s, "seconds per request before it counts as failed (60)");
  try {
    cli.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return cli.exit(e) == 0 ? 0 : 2;
  }
  if (o.token.empty()) {
    if (const char* env = std::getenv("EPSQC_TOKEN")) o.token = env;
  }
  if (o.token.empty()) {
    std::cerr << "epsqc_load: --token (or $EPSQC_TOKEN) is required\n";
    return 2;
  }

  epsqc::Trace trace;
  try {
    trace = epsqc::ReadTraceCsv(o.trace_path);
  } catch (const std::exception& e) {
    std::cerr << "epsqc_load: " << e.what() << "\n";
    return 2;
  }
  const std::string test = !o.test.empty() ? o.test : trace.meta("test").value_or("pulse");

  Client client;
  client.o = o;
  client.body = MakeTemplate(trace, o, test);
  // Serials unique per run, so runs against one database do not count as retests of each other.
  client.run_id = "LOAD" + std::to_string(std::chrono::duration_cast<std::chrono::seconds>(
                                              std::chrono::system_clock::now().time_since_epoch())
                                              .count());
  asio::io_context ioc(1);
  try {
    tcp::resolver resolver(ioc);
    client.endpoints = resolver.resolve(o.host, std::to_string(o.port));
  } catch (const std::exception& e) {
    std::cerr << "epsqc_load: cannot resolve " << o.host << ": " << e.what() << "\n";
    return 2;
  }
  const std::size_t body_bytes = client.body.Make(client.Serial(0), std::nullopt).size();

  RssSampler rss(o.pid);
  double warmup_s = 0;
  if (o.warmup > 0) warmup_s = client.Run(ioc, 0, o.warmup, false);
  client.stats = Stats{};
  const double seconds = client.Run(ioc, o.warmup, o.requests, true);
  const json memory = rss.Stop();

  Stats& s = client.stats;
  std::sort(s.latency_ms.begin(), s.latency_ms.end());
  const long created = s.status.contains(201) ? s.status.at(201) : 0;
  long failed = 0;
  json failures = json::object();
  for (const auto& [status, n] : s.status) {
    if (status == 201) continue;
    failed += n;
    failures[std::to_string(status)] = n;
  }
  for (const auto& [what, n] : s.transport) {
    failed += n;
    failures[what] = n;
  }
  double mean = 0;
  for (double v : s.latency_ms) mean += v;
  if (!s.latency_ms.empty()) mean /= static_cast<double>(s.latency_ms.size());
  const double throughput = seconds > 0 ? created / seconds : 0;
  json latency = {{"p50", Round(Percentile(s.latency_ms, 0.50), 2)},
                  {"p90", Round(Percentile(s.latency_ms, 0.90), 2)},
                  {"p99", Round(Percentile(s.latency_ms, 0.99), 2)},
                  {"max", Round(s.latency_ms.empty() ? 0 : s.latency_ms.back(), 2)},
                  {"mean", Round(mean, 2)}};

  std::printf("epsqc_load: %ld submissions (+%ld warm-up) over %d connections to %s:%u\n",
              o.requests, o.warmup, o.connections, o.host.c_str(), o.port);
  std::printf("  trace              %s: %zu samples x %zu channels, %zu-byte JSON body\n",
              o.trace_path.c_str(), trace.num_samples(), trace.channel_names.size(), body_bytes);
  std::printf("  201 created        %ld\n", created);
  std::printf("  not 201 (failed)   %ld\n", failed);
  for (const auto& [key, n] : failures.items()) {
    std::printf("    %-16s %ld\n", key.c_str(), n.get<long>());
  }
  for (const auto& [status, body] : s.example) {
    std::printf("    first %d body: %s\n", status, body.c_str());
  }
  std::printf("  wall time          %.2f s (warm-up %.2f s)\n", seconds, warmup_s);
  std::printf("  throughput         %.1f submissions/s with 201\n", throughput);
  std::printf("  latency [ms]       p50 %.1f  p90 %.1f  p99 %.1f  max %.1f  mean %.1f\n",
              latency["p50"].get<double>(), latency["p90"].get<double>(),
              latency["p99"].get<double>(), latency["max"].get<double>(),
              latency["mean"].get<double>());
  std::string verdicts;
  for (const auto& [v, n] : s.verdicts) verdicts += " " + v + " " + std::to_string(n);
  std::printf("  verdicts          %s\n", verdicts.empty() ? " none" : verdicts.c_str());
  if (memory.is_object()) {
    std::printf("  daemon RSS         start %s, peak %s (%ld samples), end %s, VmHWM %s\n",
                MiB(memory["start_kib"]).c_str(), MiB(memory["peak_kib"]).c_str(),
                memory["samples"].get<long>(), MiB(memory["end_kib"]).c_str(),
                MiB(memory["hwm_kib"]).c_str());
  }
  if (s.reconnects > 0) std::printf("  reconnects         %ld\n", s.reconnects);

  json line = {{"schema", "epsqc.load/1"},
               {"requests", o.requests},
               {"warmup", o.warmup},
               {"connections", o.connections},
               {"body_bytes", body_bytes},
               {"idempotency", o.idempotency},
               {"created", created},
               {"failed", failed},
               {"failures", failures},
               {"seconds", Round(seconds, 3)},
               {"throughput_per_s", Round(throughput, 2)},
               {"latency_ms", latency},
               {"verdicts", s.verdicts},
               {"reconnects", s.reconnects},
               {"memory", memory}};
  std::cout << line.dump() << std::endl;
  return failed == 0 ? 0 : 1;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    return Main(argc, argv);
  } catch (const std::exception& e) {
    std::cerr << "epsqc_load: " << e.what() << "\n";
    return 2;
  }
}
