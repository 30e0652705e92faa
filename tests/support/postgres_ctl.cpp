// epsqc_test_postgres_ctl start STATEDIR [--set name=value]... | stop STATEDIR: the one PostgreSQL
// server of a ctest run, shared by every test process (ctest fixture Postgres: tests PostgresStart
// and PostgresStop, tests/CMakeLists.txt). gtest_discover_tests runs each test case as a process of
// its own; a cluster each would cost an initdb per test case.
//
// start: removes what an earlier run left (its server, if PostgresStop never ran, and clusters
//   of test processes that died), starts a fresh cluster (PostgresServer) and leaves it running;
//   writes STATEDIR/conninfo (one line: postgresql://epsqc@127.0.0.1:PORT, no database) and
//   STATEDIR/server (key=value lines: host, port, user, socket_dir, cluster) for
//   TestPostgres() (test_postgres.hpp). --set adds a server setting (PostgresOptions::settings;
//   a later one wins, so `--set fsync=off` turns fsync off: it is on by default).
// stop: stops that server (fast) and removes its cluster and both files; names the databases
//   tests left behind (a FreshDatabase whose process crashed). Nothing recorded (PostgresStart
//   failed): nothing to do.

#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <sstream>
#include <string>

#include "tests/support/postgres_server.hpp"

namespace fs = std::filesystem;
using epsqc::testing::PostgresError;
using epsqc::testing::PostgresServer;

namespace {

// key=value lines of STATEDIR/server.
std::map<std::string, std::string> ReadServerState(const fs::path& file) {
  std::map<std::string, std::string> state;
  std::ifstream in(file);
  std::string line;
  while (std::getline(in, line)) {
    const std::size_t eq = line.find('=');
    if (eq != std::string::npos) state[line.substr(0, eq)] = line.substr(eq + 1);
  }
  return state;
}

// Written beside and renamed: a reader sees the whole file or none.
void WriteAtomically(const fs::path& path, const std::string& text) {
  const fs::path tmp = path.string() + ".tmp";
  {
    std::ofstream out(tmp, std::ios::trunc);
    out << text;
    if (!out.flush()) throw PostgresError("cannot write " + tmp.string());
  }
  fs::rename(tmp, path);
}

double Seconds(std::chrono::steady_clock::duration d) {
  return std::chrono::duration<double>(d).count();
}

// The server an earlier `start` left in `state_dir`, stopped and removed (a ctest run that was
// interrupted before PostgresStop).
void StopRecorded(const fs::path& state_dir, bool report_leftovers) {
  const fs::path state_file = state_dir / "server";
  if (!fs::exists(state_file)) return;
  const auto state = ReadServerState(state_file);
  const auto cluster = state.find("cluster");
  if (cluster != state.end() && fs::exists(cluster->second)) {
    auto server = PostgresServer::Attach(cluster->second);
    if (server->running()) {
      if (report_leftovers) {
        try {
          for (const std::string& db : server->address().UserDatabases()) {
            std::cout << "left behind by a test (its process died before its FreshDatabase did): "
                      << db << "\n";
          }
        } catch (const PostgresError& e) {
          std::cout << "cannot list the databases: " << e.what() << "\n";
        }
      }
      server->Stop(epsqc::testing::StopMode::kFast);  // throws with the log's tail
    }
    std::cout << "stopped and removed the PostgreSQL cluster " << cluster->second << "\n";
  }  // ~PostgresServer removes the directory
  fs::remove(state_dir / "conninfo");
  fs::remove(state_file);
}

int Start(const fs::path& state_dir, const epsqc::testing::PostgresOptions& options) {
  fs::create_directories(state_dir);
  StopRecorded(state_dir, false);
  for (const fs::path& dir : epsqc::testing::RemoveOrphanedClusters()) {
    std::cout << "removed the cluster of a test process that died: " << dir.string() << "\n";
  }
  PostgresServer server(options);
  const auto& a = server.address();
  WriteAtomically(state_dir / "server", "host=" + a.host + "\nport=" + std::to_string(a.port) +
                                            "\nuser=" + a.user +
                                            "\nsocket_dir=" + a.socket_dir.string() +
                                            "\ncluster=" + server.dir().string() + "\n");
  WriteAtomically(state_dir / "conninfo", a.BaseUri() + "\n");
  server.Detach();
  std::printf("PostgreSQL at %s (cluster %s, socket %s): initdb %.2f s, start %.2f s\n",
              a.BaseUri().c_str(), server.dir().c_str(), a.socket_dir.c_str(),
              Seconds(server.initdb_time()), Seconds(server.start_time()));
  return 0;
}

int Stop(const fs::path& state_dir) {
  if (!fs::exists(state_dir / "server")) {
    // PostgresStart failed (and says why): nothing to stop, no second failure.
    std::cout << "no PostgreSQL server recorded in " << (state_dir / "server").string() << "\n";
    return 0;
  }
  StopRecorded(state_dir, true);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  const std::string command = argc >= 3 ? argv[1] : "";
  epsqc::testing::PostgresOptions options;
  bool usage = command != "start" && command != "stop";
  for (int i = 3; i < argc && !usage; ++i) {
    if (command == "start" && std::string(argv[i]) == "--set" && i + 1 < argc) {
      options.settings.push_back(argv[++i]);
    } else {
      usage = true;
    }
  }
  if (usage) {
    std::cerr << "usage: " << argv[0] << " start STATEDIR [--set name=value]... | stop STATEDIR\n";
    return 2;
  }
  try {
    return command == "start" ? Start(argv[2], options) : Stop(argv[2]);
  } catch (const std::exception& e) {
    std::cerr << argv[0] << " " << command << " " << argv[2] << ": " << e.what() << "\n";
    return 1;
  }
}
