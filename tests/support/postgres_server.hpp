#pragma once
// A real PostgreSQL server for the tests: a throw-away cluster (initdb) in a fresh directory under
// the system temp directory, started and stopped with pg_ctl, reachable over TCP on 127.0.0.1
// (a free port) and over a unix socket in that directory. No mocks: the db backend and the
// failover tests talk to this server through libpq.
//
// The binaries are the newest /usr/lib/postgresql/N/bin (Debian's postgresql-15, installed by
// deploy/setup.sh), or $EPSQC_PG_BINDIR. A missing installation throws PostgresError: a test
// that needs PostgreSQL fails, it never skips.
//
// PostgreSQL refuses to run as root (CI runs as root): with euid 0, initdb, pg_ctl and the
// server run as the `postgres` system user (created by the Debian package), the directory is
// chown'ed to it; otherwise they run as the caller.
//
// Library epsqc_test_postgres (libpq); no GoogleTest in it, so epsqc_test_postgres_ctl uses it
// too. test_postgres.hpp has the ctest-wide shared server and FreshDatabase.

#include <sys/types.h>

#include <chrono>
#include <filesystem>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

namespace epsqc::testing {

// What went wrong and where, with the tail of the server log when the server was involved.
class PostgresError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Where a running server is and who to connect as (superuser `epsqc`, trust authentication:
// no password).
struct PostgresAddress {
  std::string host = "127.0.0.1";
  int port = 0;
  std::string user = "epsqc";
  std::filesystem::path socket_dir;  // holds .s.PGSQL.<port>

  // postgresql://epsqc@127.0.0.1:PORT (no database: libpq then takes the user name as database)
  std::string BaseUri() const;
  // postgresql://epsqc@127.0.0.1:PORT/DBNAME over TCP
  std::string Uri(const std::string& dbname = "postgres") const;
  // postgresql://epsqc@/DBNAME?host=%2F...SOCKDIR&port=PORT over the unix socket
  std::string SocketUri(const std::string& dbname = "postgres") const;

  // CREATE DATABASE / DROP DATABASE ... WITH (FORCE) (connections still open to it are
  // terminated), on a libpq connection to the `postgres` database; the name is quoted with
  // PQescapeIdentifier. Throw PostgresError with the server's message.
  void CreateDatabase(const std::string& name) const;
  void DropDatabase(const std::string& name) const;
  bool DatabaseExists(const std::string& name) const;
  // The databases other than postgres, template0 and template1, sorted.
  std::vector<std::string> UserDatabases() const;
};

enum class StopMode {
  kFast,       // pg_ctl -m fast: sessions are ended, a shutdown checkpoint is written
  kImmediate,  // pg_ctl -m immediate: no checkpoint, the next start runs crash recovery
};

struct PostgresOptions {
  // fsync stays on by default: durability across a crash is what the backend's tests check.
  // Off only for tests that measure nothing of it.
  bool fsync = true;
  // More `-c name=value` server settings, e.g. "max_connections=200".
  std::vector<std::string> settings;
  // Parent of the cluster's directory; empty: std::filesystem::temp_directory_path(). Its
  // socket path (dir/sock/.s.PGSQL.PORT) must stay under the 107 bytes of sun_path.
  std::filesystem::path parent_dir;
};

class PostgresServer {
 public:
  // initdb -D DIR/data -A trust -U epsqc -E UTF8 --no-sync --locale=C, then Start() on a free
  // port of 127.0.0.1 (picked by binding port 0; another port if the server could not bind it).
  explicit PostgresServer(const PostgresOptions& options = {});
  // Takes over a cluster made by a PostgresServer that was Detach()ed (possibly in another
  // process, epsqc_test_postgres_ctl): it is stopped and removed when the object dies.
  static std::unique_ptr<PostgresServer> Attach(const std::filesystem::path& dir);
  // Stops the server (fast, then immediate, then SIGKILL) and removes the directory; never
  // throws.
  ~PostgresServer();
  PostgresServer(const PostgresServer&) = delete;
  PostgresServer& operator=(const PostgresServer&) = delete;

  // pg_ctl start -w -t 60 on the same data directory and port as before (a restart after
  // Stop() or Kill(): the server runs crash recovery when it was not stopped fast). Throws
  // PostgresError with the log's tail if the server does not come up.
  void Start();
  // pg_ctl stop -w -t 60 -m fast|immediate. Throws PostgresError if it does not stop.
  void Stop(StopMode mode = StopMode::kFast);
  // SIGKILL to the postmaster and every process it started (a crash of the machine's
  // PostgreSQL), after SIGSTOP so that it starts no other; returns when they are all gone.
  void Kill();
  bool running() const { return running_; }
  // The postmaster's pid (first line of DIR/data/postmaster.pid), -1 when not running.
  pid_t postmaster_pid() const;

  const PostgresAddress& address() const { return address_; }
  int port() const { return address_.port; }
  std::string conninfo(const std::string& dbname = "postgres") const {
    return address_.Uri(dbname);
  }
  std::string socket_conninfo(const std::string& dbname = "postgres") const {
    return address_.SocketUri(dbname);
  }
  void CreateDatabase(const std::string& name) const { address_.CreateDatabase(name); }
  void DropDatabase(const std::string& name) const { address_.DropDatabase(name); }

  // DIR: data/ (the cluster), sock/ (the unix socket), log (the server's log), cmd.log
  // (output of the last initdb/pg_ctl), port.
  const std::filesystem::path& dir() const { return dir_; }
  std::filesystem::path data_dir() const { return dir_ / "data"; }
  std::filesystem::path log_path() const { return dir_ / "log"; }
  // The last `lines` lines of the server log.
  std::string LogTail(std::size_t lines = 30) const;

  // Leaves the server running and its directory in place (the destructor then does nothing);
  // Attach(dir()) takes them over again. (DIR/owner says "detached" instead of the pid of the
  // process that owns the cluster: epsqc_test_postgres_ctl removes clusters of dead owners.)
  void Detach();

  // How long the constructor's initdb and first Start() took (for the README's numbers).
  std::chrono::steady_clock::duration initdb_time() const { return initdb_time_; }
  std::chrono::steady_clock::duration start_time() const { return start_time_; }

 private:
  struct AttachTag {};
  explicit PostgresServer(AttachTag) {}
  // Runs a PostgreSQL program (absolute path) as the server's user, output in DIR/cmd.log;
  // its exit code.
  int RunAsServerUser(const std::vector<std::string>& argv) const;
  std::string Failure(const std::string& what) const;  // what + command output + log tail
  bool TryStart(std::string* output);

  std::filesystem::path bin_dir_;
  std::filesystem::path dir_;
  PostgresAddress address_;
  std::vector<std::string> settings_;  // -c name=value, the fixed ones first
  bool running_ = false;
  bool detached_ = false;
  bool port_fixed_ = false;  // after the first successful start, restarts keep the port
  std::chrono::steady_clock::duration initdb_time_{}, start_time_{};
};

// The directory of initdb/pg_ctl/postgres: $EPSQC_PG_BINDIR, else the newest
// /usr/lib/postgresql/N/bin holding initdb, else the directory of an initdb on PATH. Throws
// PostgresError saying what to install when there is none.
std::filesystem::path FindPostgresBinDir();

// A free TCP port of 127.0.0.1 below the kernel's ephemeral range (ip_local_port_range), tried in
// a random order: no outgoing connection takes it while its server is down between a stop and a
// start (the PostgreSQL servers here, a daemon killed and restarted behind haproxy). Another
// process may still bind it between the check and its own bind: the caller's server fails to
// start, and it picks again.
int FreePortBelowEphemeralRange();

// Stops and removes the clusters under `parent` (empty: the temp directory) whose owning process
// died without its destructor (a test that crashed or was killed by ctest's timeout); leaves
// detached ones and those of live processes alone. The directories it removed.
std::vector<std::filesystem::path> RemoveOrphanedClusters(const std::filesystem::path& parent = {});

}  // namespace epsqc::testing
