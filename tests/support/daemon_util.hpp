#pragma once
// The real daemon in tests: `epsqc serve` as a child process on 127.0.0.1 (a free port picked
// by the kernel, read back from its JSON "listening" log line) with a temporary database, and
// a real HTTP client (http_client.hpp, Boost.Beast) to talk to it. No mocks.

#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "tests/support/http_client.hpp"
#include "tests/support/process_util.hpp"

namespace epsqc::testing {

// Polls a background job (`url`: /api/v1/lab/jobs/{id}) until it has left queued and running;
// its last status. A liveness bound (10 min), far past any job a test runs, not a timing check.
inline nlohmann::json AwaitJob(int port, const std::string& url, const std::string& token) {
  nlohmann::json status;
  for (int i = 0; i < 6000; ++i) {
    status = Get(port, url, token).Json();
    if (status["state"] != "queued" && status["state"] != "running") return status;
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  ADD_FAILURE() << url << " did not end: " << status.dump();
  return status;
}

// `epsqc serve` in a child process.
class Daemon {
 public:
  /// On `db` (a SQLite path or a postgresql:// URI), or on DIR/var/epsqc.db if empty.
  Daemon(const std::filesystem::path& dir, const std::vector<std::string>& extra = {},
         const std::string& db = "")
      : dir_(dir), log_(dir / ("daemon-" + std::to_string(counter_++) + ".log")) {
    db_ = db.empty() ? (dir / "var" / "epsqc.db").string() : db;
    Start(extra);
  }
  /// Starts it again after Kill() or Stop(), on the same database; its new port.
  int Restart(const std::vector<std::string>& extra = {}) {
    Start(extra);
    return port_;
  }
  ~Daemon() {
    if (pid_ > 0) {
      ::kill(pid_, SIGKILL);
      int status;
      ::waitpid(pid_, &status, 0);
    }
  }
  Daemon(const Daemon&) = delete;
  Daemon& operator=(const Daemon&) = delete;

  int port() const { return port_; }
  pid_t pid() const { return pid_; }
  const std::string& db() const { return db_; }
  std::string Log() const { return ReadFile(log_); }

  // SIGKILL at once (a power cut, an OOM kill), reaped.
  void Kill() {
    if (pid_ <= 0) return;
    ::kill(pid_, SIGKILL);
    int status;
    ::waitpid(pid_, &status, 0);
    pid_ = -1;
  }

  // SIGTERM, then waits (up to `patience`); the exit code, or -1 if it had to be killed.
  int Stop(std::chrono::seconds patience = std::chrono::seconds(60)) {
    if (pid_ <= 0) return -1;
    ::kill(pid_, SIGTERM);
    const auto deadline = std::chrono::steady_clock::now() + patience;
    int status = 0;
    while (std::chrono::steady_clock::now() < deadline) {
      if (::waitpid(pid_, &status, WNOHANG) == pid_) {
        pid_ = -1;
        return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    ::kill(pid_, SIGKILL);
    ::waitpid(pid_, &status, 0);
    pid_ = -1;
    return -1;
  }

  // A token made with the real CLI (`epsqc token create`, last line of stdout).
  std::string Token(const std::string& role, const std::string& name,
                    const std::string& station = "") const {
    std::vector<std::string> args = {"token",  "create", "--db",   db_,
                                     "--role", role,     "--name", name};
    if (!station.empty()) {
      args.push_back("--station");
      args.push_back(station);
    }
    const RunResult r = RunProgram(dir_, EPSQC_BINARY, args);
    EXPECT_EQ(r.exit_code, 0) << r.err;
    const auto nl = r.out.find_last_of('\n', r.out.size() - 2);
    std::string token = r.out.substr(nl == std::string::npos ? 0 : nl + 1);
    while (!token.empty() && token.back() == '\n') token.pop_back();
    return token;
  }

 private:
  void Start(const std::vector<std::string>& extra) {
    std::vector<std::string> args = {EPSQC_BINARY, "serve", "--db", db_};
    // A free port picked by the kernel, unless the test gives its own (a daemon that must come
    // back on the same address after Kill(), behind a load balancer).
    if (std::find(extra.begin(), extra.end(), "--listen") == extra.end()) {
      args.insert(args.end(), {"--listen", "127.0.0.1:0"});
    }
    // The fixtures' traces carry fixed times (December 2026): accept them whatever today is,
    // unless the test sets its own window.
    if (std::find(extra.begin(), extra.end(), "--measured-at-past-hours") == extra.end()) {
      args.insert(args.end(), {"--measured-at-past-hours", "87840"});
    }
    args.insert(args.end(), extra.begin(), extra.end());
    const std::size_t log_start =
        std::filesystem::exists(log_) ? std::filesystem::file_size(log_) : 0;
    pid_ = ::fork();
    if (pid_ == 0) {
      FILE* out = std::freopen(log_.c_str(), "a", stdout);
      (void)out;
      ::dup2(::fileno(stdout), STDERR_FILENO);
      std::vector<char*> argv;
      for (auto& a : args) argv.push_back(a.data());
      argv.push_back(nullptr);
      ::execv(argv[0], argv.data());
      std::_Exit(127);
    }
    // The sanitizer build starts slowly: wait up to 60 s for the "listening" line.
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
    while (std::chrono::steady_clock::now() < deadline) {
      const std::string log = ReadFile(log_).substr(log_start);
      std::istringstream lines(log);
      std::string line;
      while (std::getline(lines, line)) {
        const auto j = nlohmann::json::parse(line, nullptr, false);
        if (j.is_object() && j.value("event", "") == "listening") {
          port_ = j["port"];
          return;
        }
      }
      int status;
      if (::waitpid(pid_, &status, WNOHANG) == pid_) {
        pid_ = -1;
        ADD_FAILURE() << "the daemon exited at start:\n" << log;
        return;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    ADD_FAILURE() << "the daemon did not log 'listening' within 60 s:\n" << Log();
  }

  static inline int counter_ = 0;
  std::filesystem::path dir_, log_;
  std::string db_;
  pid_t pid_ = -1;
  int port_ = 0;
};

// The shift report (JSON) of line L1's shift A on 2026-12-14, the day of the fixtures'
// traces, without its generated_at: what two daemons on one store must answer alike.
inline nlohmann::json ShiftReportOfTheDay(int port, const std::string& token) {
  const Reply r = Get(port, "/api/v1/reports/shift?date=2026-12-14&shift=A&line=L1", token);
  EXPECT_EQ(r.status, 200) << r.body.substr(0, 300);
  nlohmann::json j = r.status == 200 ? r.Json() : nlohmann::json();
  if (j.is_object()) j.erase("generated_at");
  return j;
}

}  // namespace epsqc::testing
