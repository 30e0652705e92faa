/// Two daemons on one PostgreSQL behind haproxy (issue 13), with the haproxy configuration of
/// deploy/haproxy/haproxy.cfg as it is shipped: only its `global` section (syslog, chroot,
/// user) and its four addresses are the test's. Four stations send submissions with
/// idempotency keys through haproxy, a fifth without; three times a daemon (seeded) is killed
/// with SIGKILL at a seeded moment under that load and restarted later. Every acknowledged
/// submission must be stored exactly once, every retry through haproxy must get the first
/// answer (or store a submission that had not been acknowledged, once), no submission without
/// a key may be stored twice (haproxy must not re-send one), both daemons must report the same
/// shift, and the stations must have kept being served by the survivor: the only submissions
/// that may fail are those in flight at a kill. How many those are depends on the scheduler
/// (which requests the victim had in hand at the moment it died), so it is reported with the
/// rounds' timeline, never bounded. A second test stops PostgreSQL under
/// the daemons: 503 with Retry-After from the daemons and then from haproxy, and both served
/// again through haproxy once it is back, neither restarted.

#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <random>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "tests/support/daemon_util.hpp"
#include "tests/support/http_client.hpp"
#include "tests/support/postgres_server.hpp"
#include "tests/support/process_util.hpp"
#include "tests/support/station_util.hpp"
#include "tests/support/test_postgres.hpp"

namespace epsqc::testing {
namespace {

using nlohmann::json;
namespace fs = std::filesystem;

const std::string kFailoverSubmit = "/api/v1/measurements";

// Debian's haproxy (deploy/setup.sh installs it); a missing one fails the test.
std::string FindHaproxy() {
  for (const char* path : {"/usr/sbin/haproxy", "/usr/bin/haproxy"}) {
    if (::access(path, X_OK) == 0) return path;
  }
  return "";
}

// The example configuration with the test's addresses: everything from `defaults` on as
// shipped, its `global` section replaced by one for a foreground process of the test (log to
// stdout; no chroot, user switch or admin socket). Each address of the example must be there;
// all are replaced in one pass, so a new port never matches an old address.
std::string FailoverHaproxyConfig(const std::map<std::string, std::string>& addresses) {
  const fs::path example = fs::path(EPSQC_SOURCE_DIR) / "deploy" / "haproxy" / "haproxy.cfg";
  const std::string text = ReadFile(example);
  const std::size_t defaults = text.find("\ndefaults\n");
  if (defaults == std::string::npos) {
    ADD_FAILURE() << example << " has no `defaults` section";
    return "";
  }
  const std::string body = text.substr(defaults + 1);
  std::string out;
  std::map<std::string, int> found;
  for (std::size_t i = 0; i < body.size();) {
    bool replaced = false;
    for (const auto& [from, to] : addresses) {
      if (body.compare(i, from.size(), from) == 0) {
        out += to;
        i += from.size();
        ++found[from];
        replaced = true;
        break;
      }
    }
    if (!replaced) out += body[i++];
  }
  for (const auto& [from, to] : addresses) {
    EXPECT_GE(found[from], 1) << example << " no longer has the address " << from
                              << " that this test replaces";
  }
  return "global\n"
         "    log stdout format raw local0\n"
         "    maxconn 4096\n\n" +
         out;
}

// The example with haproxy on `front`, its daemons on `a` and `b`, its statistics on `stats`.
void WriteFailoverHaproxyConfig(const fs::path& path, int front, int a, int b, int stats) {
  std::ofstream out(path);
  out << FailoverHaproxyConfig({{"0.0.0.0:8080", "127.0.0.1:" + std::to_string(front)},
                                {"127.0.0.1:8081", "127.0.0.1:" + std::to_string(a)},
                                {"127.0.0.1:8082", "127.0.0.1:" + std::to_string(b)},
                                {"127.0.0.1:8404", "127.0.0.1:" + std::to_string(stats)}});
}

// haproxy in the foreground (-db), its log (stdout) and messages (stderr) in one file.
class FailoverHaproxy {
 public:
  FailoverHaproxy(const std::string& binary, const fs::path& config, const fs::path& log)
      : log_(log) {
    // The configuration must be valid as haproxy reads it, before anything runs on it.
    const RunResult check = RunProgram(config.parent_path(), binary, {"-c", "-f", config.string()});
    EXPECT_EQ(check.exit_code, 0) << "haproxy -c refuses the configuration:\n"
                                  << check.out << check.err;
    if (check.exit_code != 0) return;
    pid_ = ::fork();
    if (pid_ == 0) {
      FILE* out = std::freopen(log.c_str(), "a", stdout);
      (void)out;
      ::dup2(::fileno(stdout), STDERR_FILENO);
      ::execl(binary.c_str(), binary.c_str(), "-db", "-f", config.c_str(),
              static_cast<char*>(nullptr));
      std::_Exit(127);
    }
  }
  ~FailoverHaproxy() {
    if (pid_ > 0) {
      ::kill(pid_, SIGTERM);
      int status;
      ::waitpid(pid_, &status, 0);
    }
  }
  FailoverHaproxy(const FailoverHaproxy&) = delete;
  FailoverHaproxy& operator=(const FailoverHaproxy&) = delete;

  bool Running() const {
    int status;
    return pid_ > 0 && ::waitpid(pid_, &status, WNOHANG) == 0;
  }
  std::string Log() const { return ReadFile(log_); }
  // The last `lines` lines of the log, for failure messages.
  std::string Tail(std::size_t lines = 40) const {
    const std::string all = Log();
    std::size_t at = all.size();
    for (std::size_t n = 0; n <= lines && at > 0; ++n) at = all.rfind('\n', at - 1);
    return at == std::string::npos ? all : all.substr(at + 1);
  }

 private:
  fs::path log_;
  pid_t pid_ = -1;
};

// One row of haproxy's statistics CSV (GET /stats;csv of the stats frontend): column -> value.
std::map<std::string, std::string> HaproxyStatsRow(int stats_port, const std::string& proxy,
                                                   const std::string& server) {
  Reply r;
  try {
    r = Get(stats_port, "/stats;csv");
  } catch (const std::exception&) {
    return {};  // not listening yet
  }
  if (r.status != 200) return {};
  std::istringstream lines(r.body);
  std::string header, line;
  std::getline(lines, header);
  if (header.rfind("# ", 0) != 0) return {};
  const auto split = [](const std::string& s) {
    std::vector<std::string> cells;
    std::string cell;
    std::istringstream in(s);
    while (std::getline(in, cell, ',')) cells.push_back(cell);
    return cells;
  };
  const std::vector<std::string> names = split(header.substr(2));
  while (std::getline(lines, line)) {
    const std::vector<std::string> cells = split(line);
    if (cells.size() >= 2 && cells[0] == proxy && cells[1] == server) {
      std::map<std::string, std::string> row;
      for (std::size_t i = 0; i < names.size() && i < cells.size(); ++i) row[names[i]] = cells[i];
      return row;
    }
  }
  return {};
}

// Waits (a liveness bound of 60 s, not a timing check) until haproxy reports `server` of
// epsqc_daemons in `status` ("UP", "DOWN"); false if it never did.
bool AwaitHaproxyStatus(int stats_port, const std::string& server, const std::string& status) {
  for (int i = 0; i < 3000; ++i) {
    const auto row = HaproxyStatsRow(stats_port, "epsqc_daemons", server);
    if (row.contains("status") && row.at("status") == status) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return false;
}

// haproxy on the shipped configuration in front of the two daemons, both marked up; nothing
// (and a test failure saying why) if it did not come up.
std::unique_ptr<FailoverHaproxy> HaproxyInFront(const std::string& haproxy, const fs::path& dir,
                                                int front, int stats, int a_port, int b_port) {
  const fs::path config = dir / "haproxy.cfg";
  WriteFailoverHaproxyConfig(config, front, a_port, b_port, stats);
  auto proxy = std::make_unique<FailoverHaproxy>(haproxy, config, dir / "haproxy.log");
  if (!proxy->Running()) {
    ADD_FAILURE() << "haproxy did not start:\n" << proxy->Log();
    return nullptr;
  }
  for (const char* server : {"epsqc1", "epsqc2"}) {
    if (!AwaitHaproxyStatus(stats, server, "UP")) {
      ADD_FAILURE() << server << " was not marked up:\n" << proxy->Tail();
      return nullptr;
    }
  }
  return proxy;
}

// The log lines of answered submissions with 201 in `log` from byte `from` on.
int StoredSubmissionsLogged(const std::string& log, std::size_t from) {
  std::istringstream lines(log.substr(std::min(from, log.size())));
  std::string line;
  int n = 0;
  while (std::getline(lines, line)) {
    const json j = json::parse(line, nullptr, false);
    if (j.is_object() && j.value("route", "") == "POST /api/v1/measurements" &&
        j.value("status", 0) == 201) {
      ++n;
    }
  }
  return n;
}

// A station's submission and what it got the first time (status 0: no answer, the connection
// failed or was closed).
struct FailoverSent {
  std::string serial, token, body;
  bool keyed = true;  // sent with an idempotency key
  int status = 0;
  json answer;                  // the 201's body
  int kills_done_at_start = 0;  // kills complete (the victim reaped) before its request began
  int kills_seen_at_start = 0;  // kills haproxy had marked DOWN before its request began
  int kills_begun_at_end = 0;   // kills begun before its answer (or failure) came
  double sent_ms = 0, ended_ms = 0;  // since the load began, for a failure's message
};

TEST(Failover, ADaemonKilledUnderLoadBehindHaproxyLosesNoAcknowledgedSubmissionAndStoresNoneTwice) {
  const std::string haproxy = FindHaproxy();
  ASSERT_FALSE(haproxy.empty())
      << "haproxy is not installed (/usr/sbin/haproxy): deploy/setup.sh installs Debian's";
  TempDir dir("epsqc_failover");
  FreshDatabase database;
  // The seed picks the moments of the kills and the daemons killed.
  std::mt19937 rng(20261214);

  // Fixed ports below the ephemeral range: the killed daemon comes back on its address, which
  // no outgoing connection may take meanwhile.
  std::vector<int> ports;
  while (ports.size() < 4) {
    const int p = FreePortBelowEphemeralRange();
    if (std::find(ports.begin(), ports.end(), p) == ports.end()) ports.push_back(p);
  }
  const auto listen = [](int port) {
    return std::vector<std::string>{"--listen", "127.0.0.1:" + std::to_string(port)};
  };
  Daemon a(dir.path(), listen(ports[0]), database.uri());
  Daemon b(dir.path(), listen(ports[1]), database.uri());
  ASSERT_EQ(a.port(), ports[0]) << a.Log();
  ASSERT_EQ(b.port(), ports[1]) << b.Log();
  const int front = ports[2], stats = ports[3];

  const auto proxy = HaproxyInFront(haproxy, dir.path(), front, stats, a.port(), b.port());
  ASSERT_TRUE(proxy);

  // Four stations send with idempotency keys, as docs/http-api.md asks; a fifth without, whose
  // submissions are never retried: haproxy must not re-send one either, so each is stored once
  // if it reached a daemon before the kill, or not at all.
  constexpr int kStations = 5, kKeyless = 4;
  std::vector<std::string> station_names, tokens;
  for (int s = 0; s < kStations; ++s) {
    station_names.push_back("L1-EOL-0" + std::to_string(s + 1));
    tokens.push_back(a.Token("station", "st" + std::to_string(s), station_names.back()));
  }
  const std::string viewer = b.Token("viewer", "lead");
  const Trace& pulse = GoodPulse();  // made once, before the threads (its cache is not shared)

  // The stations: each sends its units one after the other on a keep-alive connection to
  // haproxy, every unit once (the retries come after the load), until told to stop.
  constexpr int kMaxPerStation = 1500;  // a bound on the load if a phase never ends
  std::mutex m;
  std::vector<FailoverSent> sent;
  std::atomic<int> acknowledged{0}, in_flight{0};
  std::atomic<int> kills_begun{0}, kills_done{0}, kills_seen{0};
  std::atomic<bool> stop{false};
  // The rounds' moments (kill begun, victim reaped, marked down, restarted, marked up), for a
  // failure's message.
  const auto t0 = std::chrono::steady_clock::now();
  const auto ms_now = [&] {
    return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  };
  std::string timeline;
  const auto mark = [&](const std::string& what) {
    std::lock_guard lock(m);
    timeline += " " + what + " " + std::to_string(static_cast<long>(ms_now())) + " ms;";
  };
  std::vector<std::thread> stations;
  for (int s = 0; s < kStations; ++s) {
    stations.emplace_back([&, s] {
      std::unique_ptr<Connection> c;
      for (int i = 0; !stop && i < kMaxPerStation; ++i) {
        const std::string key = station_names[s] + "-" + std::to_string(i);
        FailoverSent e;
        e.serial = "EPS-F-" + key;
        e.token = tokens[s];
        e.keyed = s != kKeyless;
        e.body = SubmissionJson(pulse, e.serial, station_names[s], e.keyed ? key : "").dump();
        ++in_flight;
        e.kills_done_at_start = kills_done;
        e.kills_seen_at_start = kills_seen;
        e.sent_ms = ms_now();
        try {
          if (!c) c = std::make_unique<Connection>(front);
          const Reply r =
              c->Send({"POST", kFailoverSubmit, e.body, "application/json", e.token, {}});
          e.status = r.status;
          if (r.status == 201) e.answer = r.Json();
          if (!r.keep_alive) c.reset();
        } catch (const std::exception&) {
          c.reset();  // no answer: closed or reset; the next unit opens a new connection
        }
        e.kills_begun_at_end = kills_begun;
        e.ended_ms = ms_now();
        --in_flight;
        if (e.status == 201) ++acknowledged;
        std::lock_guard lock(m);
        sent.push_back(std::move(e));
      }
    });
  }
  const auto await_acknowledged = [&](int n) {
    for (int i = 0; i < 6000 && acknowledged < n; ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return acknowledged >= n;
  };
  // Every failure below is reported after the stations stopped: a failed ASSERT here would
  // leave them running.
  bool phases_ok = true;
  std::string phase_failure;
  const auto fail_phase = [&](const std::string& what) {
    phases_ok = false;
    phase_failure = what + "\nhaproxy log:\n" + proxy->Tail();
  };

  // Three rounds: after a seeded number of further acknowledgements, SIGKILL to a seeded
  // daemon; the survivor alone serves 20 submissions; the victim is restarted on its address,
  // haproxy marks it up and sends it submissions again.
  constexpr int kRounds = 3;
  int in_flight_at_kills = 0;
  std::string rounds_text;
  for (int round = 0; round < kRounds && phases_ok; ++round) {
    const int kill_after = acknowledged + std::uniform_int_distribution<int>(10, 60)(rng);
    const bool kill_a = std::bernoulli_distribution(0.5)(rng);
    Daemon& victim = kill_a ? a : b;
    const std::string victim_name = kill_a ? "epsqc1" : "epsqc2";
    const int victim_port = victim.port();
    if (!await_acknowledged(kill_after)) {
      fail_phase("the stations never had " + std::to_string(kill_after) + " acknowledgements");
      break;
    }
    mark("kill " + victim_name);
    ++kills_begun;  // before: a station may see its connection close before Kill() returns
    victim.Kill();
    ++kills_done;
    mark("reaped");
    // For the report only: the stations' requests begun and not ended, read after the kill
    // returned. Not a bound on the failures: a station may have had its failure (and ended
    // its request) between the kill and this read, and a request in flight may well have been
    // on the survivor.
    const int in_flight_now = in_flight;
    in_flight_at_kills += in_flight_now;
    rounds_text += " " + victim_name + " after " + std::to_string(acknowledged.load()) + " (" +
                   std::to_string(in_flight_now) + " in flight);";
    if (!AwaitHaproxyStatus(stats, victim_name, "DOWN")) {
      fail_phase("haproxy never marked " + victim_name + " down");
      break;
    }
    ++kills_seen;
    mark("down");
    if (!await_acknowledged(acknowledged + 20)) {
      fail_phase("the survivor did not serve 20 submissions while " + victim_name + " was down");
      break;
    }
    const std::size_t log_at_restart = victim.Log().size();
    victim.Restart(listen(victim_port));
    mark("restarted");
    if (victim.port() != victim_port) {
      fail_phase("the victim did not come back on its port:\n" + victim.Log());
      break;
    }
    if (!AwaitHaproxyStatus(stats, victim_name, "UP")) {
      fail_phase("haproxy never marked the restarted " + victim_name + " up");
      break;
    }
    mark("up");
    bool served = false;  // haproxy sends it submissions again (liveness bound, 60 s)
    for (int i = 0; i < 6000 && !served; ++i) {
      served = StoredSubmissionsLogged(victim.Log(), log_at_restart) >= 5;
      if (!served) std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    if (!served) fail_phase("haproxy sent the restarted " + victim_name + " no submissions");
  }
  stop = true;
  for (auto& t : stations) t.join();
  ASSERT_TRUE(phases_ok) << phase_failure;

  // What the stations saw the first time. No first send may be a 200: that would be a copy
  // of a request haproxy had already sent, re-sent by haproxy. A failure is the proxy's 502
  // (the daemon closed the connection without an answer), or no answer at all (haproxy
  // closes a reused client connection without a word, so that the client retries), and only
  // for a request in flight at a kill: begun before the kill was complete (the victim reaped),
  // ended after it began. That is an invariant of the shipped configuration, not a matter of
  // timing: haproxy re-sends a request to the other daemon only if its connection to the
  // first could not be made (retry-on conn-failure, redispatch), which is before anything
  // reached the dead daemon, and it opens a connection to a daemon for every request (option
  // http-server-close), so a request begun after the kill meets a refused connection and is
  // served by the survivor. (With kept-alive daemon connections, haproxy once sent a request
  // that came after the kill over an idle connection to the dead daemon, and answered
  // nothing: one of 1061, in the fresh-clone CI run of a1bb2a1.)
  //
  // How many fail is not asserted: it depends on which requests the victim had in hand when
  // it died, which the scheduler decides (the fresh-clone CI of the sanitizer build once had
  // 8 failures where 7 requests were counted in flight just after a kill: a station had its
  // failure before the count was read). What must hold for each of them is checked below: its
  // retry gets one answer, and it is stored once at most.
  int failures = 0, failures_outside_kills = 0, after_kill = 0;
  std::map<int, int> by_status;
  std::string unanswered;  // each failure: its serial, status and moments, for the report
  for (const FailoverSent& e : sent) {
    ++by_status[e.status];
    if (e.kills_done_at_start > 0) ++after_kill;
    if (e.status == 201) continue;
    EXPECT_NE(e.status, 200) << e.serial << ": a first send answered as a repeat";
    EXPECT_TRUE(e.status == 0 || e.status == 502 || e.status == 503 || e.status == 504)
        << e.serial << ": " << e.status;
    ++failures;
    unanswered += " " + e.serial + (e.keyed ? "" : " (no key)") + " " + std::to_string(e.status) +
                  " sent " + std::to_string(static_cast<long>(e.sent_ms)) + " ms, ended " +
                  std::to_string(static_cast<long>(e.ended_ms)) + " ms;";
    if (e.kills_begun_at_end <= e.kills_done_at_start) {
      ++failures_outside_kills;
      ADD_FAILURE() << e.serial << " got " << e.status
                    << " and was not in flight at a kill (kills complete when it was sent: "
                    << e.kills_done_at_start
                    << ", marked down by haproxy: " << e.kills_seen_at_start
                    << ", begun when it ended: " << e.kills_begun_at_end << "); sent at "
                    << e.sent_ms << " ms, failed at " << e.ended_ms
                    << " ms; the rounds:" << timeline;
    }
  }
  EXPECT_EQ(failures_outside_kills, 0) << "haproxy log:\n" << proxy->Tail(80);
  // Reported here, before the checks below may stop the test.
  std::cout << "[ failover ] " << failures << " of " << sent.size()
            << " submissions without an answer (" << in_flight_at_kills
            << " requests counted in flight just after the kills):" << unanswered
            << "\n[ failover ] the rounds:" << timeline << "\n";
  std::string statuses;
  for (const auto& [status, n] : by_status) {
    statuses += " " + std::to_string(status) + ":" + std::to_string(n);
  }

  // Every sent submission with a key again, through haproxy, as a station retries: the first
  // answer for an acknowledged one; stored now (201) or already (200) for one without an
  // answer, and then that answer again for a second retry: one answer per key, whichever
  // daemon gets the retry.
  int stored_by_retry = 0, stored_before_answer = 0;
  for (const FailoverSent& e : sent) {
    if (!e.keyed) continue;
    SCOPED_TRACE(e.serial);
    const Reply retry = Post(front, kFailoverSubmit, e.body, e.token);
    if (e.status == 201) {
      ASSERT_EQ(retry.status, 200) << retry.body.substr(0, 300);
      EXPECT_EQ(retry.Json(), e.answer) << "a repeat got another answer";
    } else {
      ASSERT_TRUE(retry.status == 200 || retry.status == 201) << retry.body.substr(0, 300);
      ++(retry.status == 201 ? stored_by_retry : stored_before_answer);
      const Reply again = Post(front, kFailoverSubmit, e.body, e.token);
      ASSERT_EQ(again.status, 200) << again.body.substr(0, 300);
      EXPECT_EQ(again.Json(), retry.Json()) << "a second retry got another answer";
    }
  }
  // Each stored exactly once, as either daemon reads the shared record; one without a key and
  // without an answer once or not at all.
  int stored = 0, keyless_lost = 0;
  for (std::size_t i = 0; i < sent.size(); ++i) {
    const FailoverSent& e = sent[i];
    const int port = i % 2 == 0 ? a.port() : b.port();
    const Reply units = Get(port, "/api/v1/measurements?serial=" + e.serial, viewer);
    ASSERT_EQ(units.status, 200) << units.body.substr(0, 300);
    const int count = units.Json()["count"];
    if (e.keyed || e.status == 201) {
      EXPECT_EQ(count, 1) << e.serial;
    } else {
      EXPECT_LE(count, 1) << e.serial << ": a submission without a key stored twice";
      if (count == 0) ++keyless_lost;
    }
    stored += count;
  }

  // The shift report is the same from either daemon, and counts every submission once.
  const json ja = ShiftReportOfTheDay(a.port(), viewer);
  EXPECT_EQ(ja, ShiftReportOfTheDay(b.port(), viewer));
  EXPECT_EQ(ja["results"], stored) << ja.dump().substr(0, 400);

  // The daemons log the station's address haproxy forwards, not one the station wrote.
  const Reply spoofed = Send(front, {"GET",
                                     "/api/v1/measurements?serial=EPS-F-none",
                                     "",
                                     "",
                                     viewer,
                                     {{"X-Forwarded-For", "203.0.113.9"}}});
  EXPECT_EQ(spoofed.status, 200);
  const std::string logs = a.Log() + b.Log();
  EXPECT_NE(logs.find("\"forwarded_for\":\"127.0.0.1\""), std::string::npos);
  EXPECT_EQ(logs.find("203.0.113.9"), std::string::npos) << "a station's X-Forwarded-For passed";
  // Lab routes are balanced like the others: jobs live in the database, so either daemon
  // answers about them (a viewer may not list them: 403 from whichever daemon got it).
  const std::size_t lab_log_a = a.Log().size(), lab_log_b = b.Log().size();
  for (int i = 0; i < 6; ++i) EXPECT_EQ(Get(front, "/api/v1/lab/jobs", viewer).status, 403);
  EXPECT_NE(a.Log().find("/api/v1/lab/jobs", lab_log_a), std::string::npos) << "none to a";
  EXPECT_NE(b.Log().find("/api/v1/lab/jobs", lab_log_b), std::string::npos) << "none to b";

  const auto backend = HaproxyStatsRow(stats, "epsqc_daemons", "BACKEND");
  std::cout << "[ failover ] " << sent.size() << " submissions from " << kStations << " stations ("
            << after_kill << " after the first kill), first answers" << statuses << "; killed"
            << rounds_text << " " << failures << " without an answer: with a key "
            << stored_before_answer << " had been stored, " << stored_by_retry
            << " stored by the retry; without a key " << keyless_lost
            << " not stored; haproxy retries "
            << (backend.contains("wretr") ? backend.at("wretr") : "?") << ", redispatches "
            << (backend.contains("wredis") ? backend.at("wredis") : "?") << "\n";
  EXPECT_TRUE(proxy->Running()) << proxy->Tail();
  EXPECT_EQ(a.Stop(), 0);
  EXPECT_EQ(b.Stop(), 0);
}

// PostgreSQL stopped under load behind haproxy: the daemons answer 503 storage_unavailable, their
// health checks fail, haproxy marks both down and answers 503 no_daemon_available itself, every
// 503 with Retry-After and in epsqc's error format; once PostgreSQL is back, haproxy marks the
// daemons up and they serve again, neither restarted.
TEST(Failover, APostgresqlRestartBehindHaproxyIs503WithRetryAfterThenServedWithoutRestarts) {
  const std::string haproxy = FindHaproxy();
  ASSERT_FALSE(haproxy.empty())
      << "haproxy is not installed (/usr/sbin/haproxy): deploy/setup.sh installs Debian's";
  TempDir dir("epsqc_failover");
  PostgresServer server;  // its own: the shared one must not be stopped
  server.CreateDatabase("epsqc");
  Daemon a(dir.path(), {}, server.conninfo("epsqc"));
  Daemon b(dir.path(), {}, server.conninfo("epsqc"));
  ASSERT_GT(a.port(), 0);
  ASSERT_GT(b.port(), 0);
  const pid_t pid_a = a.pid(), pid_b = b.pid();
  int front = FreePortBelowEphemeralRange(), stats = FreePortBelowEphemeralRange();
  while (stats == front) stats = FreePortBelowEphemeralRange();
  const auto proxy = HaproxyInFront(haproxy, dir.path(), front, stats, a.port(), b.port());
  ASSERT_TRUE(proxy);
  const std::string station = a.Token("station", "st", "L1-EOL-03");
  const Trace& pulse = GoodPulse();

  std::mutex m;
  std::map<std::string, json> acknowledged;        // key -> the 201's body
  std::map<std::string, std::string> bodies;       // key -> the body sent
  std::map<std::string, int> unavailable_by_code;  // 503s by error code
  int without_retry_after = 0, other = 0;
  std::atomic<bool> stop{false};
  std::thread load([&] {
    for (int i = 0; !stop; ++i) {
      const std::string key = "pg-" + std::to_string(i);
      const std::string body = SubmissionJson(pulse, "EPS-P-" + key, "L1-EOL-03", key).dump();
      Reply r;
      try {
        r = Post(front, kFailoverSubmit, body, station);
      } catch (const std::exception&) {
        std::lock_guard lock(m);
        ++other;
        ADD_FAILURE() << key << ": no answer from haproxy";
        continue;
      }
      std::lock_guard lock(m);
      bodies[key] = body;
      if (r.status == 201) {
        acknowledged[key] = r.Json();
      } else if (r.status == 503) {
        ++unavailable_by_code[r.ErrorCode()];
        if (r.Header("Retry-After").empty()) ++without_retry_after;
      } else {
        ++other;
        ADD_FAILURE() << key << ": " << r.status << " " << r.body.substr(0, 300);
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
  });
  const auto count = [&](const std::string& code) {
    std::lock_guard lock(m);
    return code.empty() ? static_cast<int>(acknowledged.size()) : unavailable_by_code[code];
  };
  // Liveness bounds (60 s each), not timing checks; the first failure ends the sequence.
  const auto await = [&](const std::function<bool()>& done) {
    for (int i = 0; i < 6000; ++i) {
      if (done()) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return false;
  };
  std::string failure;
  if (!await([&] { return count("") >= 3; })) {
    failure = "no submission acknowledged before the stop";
  } else {
    server.Stop(StopMode::kFast);
    if (!await([&] { return count("storage_unavailable") >= 1; })) {
      failure = "no 503 storage_unavailable from a daemon while PostgreSQL was down";
    } else if (!AwaitHaproxyStatus(stats, "epsqc1", "DOWN") ||
               !AwaitHaproxyStatus(stats, "epsqc2", "DOWN")) {
      failure = "haproxy did not mark both daemons down (their /healthz is 503)";
    } else if (!await([&] { return count("no_daemon_available") >= 3; })) {
      failure = "haproxy did not answer 503 no_daemon_available with both daemons down";
    } else {
      server.Start();
      const int before = count("");
      if (!AwaitHaproxyStatus(stats, "epsqc1", "UP") ||
          !AwaitHaproxyStatus(stats, "epsqc2", "UP")) {
        failure = "haproxy did not mark the daemons up again once PostgreSQL was back";
      } else if (!await([&] { return count("") >= before + 3; })) {
        failure = "not served again after PostgreSQL came back";
      }
    }
  }
  stop = true;
  load.join();
  ASSERT_TRUE(failure.empty()) << failure << "\nhaproxy log:\n" << proxy->Tail() << "\n" << a.Log();
  EXPECT_EQ(without_retry_after, 0) << "a 503 without Retry-After";
  EXPECT_EQ(other, 0);
  for (const auto& [code, n] : unavailable_by_code) {
    EXPECT_TRUE(code == "storage_unavailable" || code == "no_daemon_available")
        << n << " answers 503 " << code;
  }
  // Nothing acknowledged was lost: each retry gets the first answer.
  for (const auto& [key, answer] : acknowledged) {
    const Reply retry = Post(front, kFailoverSubmit, bodies[key], station);
    ASSERT_EQ(retry.status, 200) << key << " " << retry.body.substr(0, 300);
    EXPECT_EQ(retry.Json(), answer) << key;
  }
  // The same two processes served before and after.
  EXPECT_EQ(a.pid(), pid_a);
  EXPECT_EQ(b.pid(), pid_b);
  std::cout << "[ failover pg restart ] " << acknowledged.size() << " acknowledged; 503 "
            << unavailable_by_code["storage_unavailable"] << " storage_unavailable (daemons), "
            << unavailable_by_code["no_daemon_available"] << " no_daemon_available (haproxy)\n";
  EXPECT_TRUE(proxy->Running()) << proxy->Tail();
  EXPECT_EQ(a.Stop(), 0);
  EXPECT_EQ(b.Stop(), 0);
}

}  // namespace
}  // namespace epsqc::testing
