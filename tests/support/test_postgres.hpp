#pragma once
// The PostgreSQL server of the whole ctest run, and a fresh database on it per test.
//
// ctest's fixture Postgres starts one server before the first test that needs it
// (PostgresStart: epsqc_test_postgres_ctl start STATEDIR) and stops it after the last
// (PostgresStop). A test declares the need with epsqc_add_test(... POSTGRES)
// (tests/CMakeLists.txt), which links epsqc_test_postgres and sets FIXTURES_REQUIRED Postgres on
// each of its test cases.
//
//   epsqc::testing::FreshDatabase db;           // CREATE DATABASE epsqc_<pid>_<n>_<rand>_<test>
//   PGconn* c = PQconnectdb(db.uri().c_str());  // postgresql://epsqc@127.0.0.1:PORT/<name>
//   ...                                         // ~FreshDatabase: DROP DATABASE ... WITH (FORCE)
//
// STATEDIR is the build's tests/postgres (compile definition EPSQC_TEST_POSTGRES_STATE), or
// $EPSQC_TEST_POSTGRES when set (a server started by hand, db/README.md).

#include <gtest/gtest.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <random>
#include <string>

#include "tests/support/postgres_server.hpp"

namespace epsqc::testing {

inline std::filesystem::path TestPostgresStateDir() {
  if (const char* env = std::getenv("EPSQC_TEST_POSTGRES"); env != nullptr && *env != '\0') {
    return env;
  }
  return EPSQC_TEST_POSTGRES_STATE;
}

// The shared server, read from STATEDIR/server. Throws PostgresError (the test fails) when
// there is none: the test was run without its fixture.
inline const PostgresAddress& TestPostgres() {
  static const PostgresAddress address = [] {
    const std::filesystem::path file = TestPostgresStateDir() / "server";
    std::ifstream in(file);
    if (!in) {
      throw PostgresError(
          "no shared PostgreSQL server: " + file.string() +
          " does not exist. Run the test through ctest (it starts the fixture PostgresStart), "
          "or start one by hand: epsqc_test_postgres_ctl start " +
          TestPostgresStateDir().string() + " (db/README.md, \"Tests on PostgreSQL\")");
    }
    std::map<std::string, std::string> state;
    std::string line;
    while (std::getline(in, line)) {
      const std::size_t eq = line.find('=');
      if (eq != std::string::npos) state[line.substr(0, eq)] = line.substr(eq + 1);
    }
    PostgresAddress a;
    a.host = state["host"];
    a.user = state["user"];
    a.socket_dir = state["socket_dir"];
    a.port = std::atoi(state["port"].c_str());
    if (a.host.empty() || a.user.empty() || a.port <= 0) {
      throw PostgresError(file.string() + " lacks host, user or port");
    }
    return a;
  }();
  return address;
}

// A database of its own for one test: created on the server (the shared one by default), dropped
// when the object dies, even with connections still open to it. Its name is unique across the
// processes of a ctest run (pid, a counter, a random suffix) and says which test made it.
class FreshDatabase {
 public:
  FreshDatabase() : FreshDatabase(TestPostgres()) {}
  explicit FreshDatabase(const PostgresAddress& server) : server_(server), name_(NewName()) {
    server_.CreateDatabase(name_);
  }
  ~FreshDatabase() {
    try {
      server_.DropDatabase(name_);
    } catch (const std::exception& e) {
      ADD_FAILURE() << "cannot drop the test database " << name_ << ": " << e.what();
    }
  }
  FreshDatabase(const FreshDatabase&) = delete;
  FreshDatabase& operator=(const FreshDatabase&) = delete;

  const std::string& name() const { return name_; }
  // postgresql://epsqc@127.0.0.1:PORT/NAME (TCP)
  std::string uri() const { return server_.Uri(name_); }
  // postgresql://epsqc@/NAME?host=SOCKDIR&port=PORT (unix socket)
  std::string socket_uri() const { return server_.SocketUri(name_); }
  const PostgresAddress& server() const { return server_; }

 private:
  // epsqc_<pid>_<n>_<6 hex>_<suite_test>, lower case, cut to PostgreSQL's 63 bytes.
  static std::string NewName() {
    static std::atomic<unsigned> counter{0};
    static std::mutex rng_mutex;
    static std::mt19937_64 rng(
        static_cast<uint64_t>(::getpid()) << 32 ^
        static_cast<uint64_t>(std::chrono::steady_clock::now().time_since_epoch().count()));
    uint64_t suffix;
    {
      std::lock_guard<std::mutex> lock(rng_mutex);
      suffix = rng() & 0xFFFFFF;
    }
    char head[64];
    std::snprintf(head, sizeof head, "epsqc_%d_%u_%06llx", static_cast<int>(::getpid()), counter++,
                  static_cast<unsigned long long>(suffix));
    std::string name = head;
    if (const auto* info = ::testing::UnitTest::GetInstance()->current_test_info()) {
      name += "_";
      for (char c : std::string(info->test_suite_name()) + "_" + info->name()) {
        const bool keep = (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9');
        name += keep ? c : (c >= 'A' && c <= 'Z') ? static_cast<char>(c - 'A' + 'a') : '_';
      }
    }
    return name.substr(0, 63);
  }

  PostgresAddress server_;
  std::string name_;
};

}  // namespace epsqc::testing
