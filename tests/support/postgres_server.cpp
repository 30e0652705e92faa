#include "tests/support/postgres_server.hpp"

#include <arpa/inet.h>
#include <fcntl.h>
#include <grp.h>
#include <libpq-fe.h>
#include <netinet/in.h>
#include <pwd.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <random>
#include <sstream>
#include <thread>

extern char** environ;

namespace epsqc::testing {
namespace {

namespace fs = std::filesystem;

std::string ReadWholeFile(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream buffer;
  buffer << in.rdbuf();
  return buffer.str();
}

std::string LastLines(const std::string& text, std::size_t lines) {
  std::size_t pos = text.size();
  if (pos > 0 && text[pos - 1] == '\n') --pos;
  for (std::size_t n = 0; n < lines && pos > 0; ++n) {
    const std::size_t nl = text.rfind('\n', pos - 1);
    if (nl == std::string::npos) return text;
    pos = nl;
  }
  return pos == 0 ? text : text.substr(pos + 1);
}

void WriteWholeFile(const fs::path& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << text;
  if (!out.flush())
    throw PostgresError("cannot write " + path.string() + ": " + std::strerror(errno));
}

// Percent-encoding of a URI component (RFC 3986 unreserved characters kept).
std::string PercentEncode(const std::string& s) {
  static const char* hex = "0123456789ABCDEF";
  std::string out;
  for (unsigned char c : s) {
    if (std::isalnum(c) || c == '-' || c == '.' || c == '_' || c == '~') {
      out += static_cast<char>(c);
    } else {
      out += '%';
      out += hex[c >> 4];
      out += hex[c & 15];
    }
  }
  return out;
}

// The account the server runs as: `postgres` when we are root (the server refuses root),
// else none (ourselves).
struct ServerUser {
  bool switch_user = false;
  uid_t uid = 0;
  gid_t gid = 0;
  std::vector<gid_t> groups;
  std::string home;
};

ServerUser ResolveServerUser() {
  ServerUser u;
  if (::geteuid() != 0) return u;
  struct passwd* pw = ::getpwnam("postgres");
  if (pw == nullptr) {
    throw PostgresError(
        "running as root, and PostgreSQL refuses to run as root, but there is no `postgres` "
        "system user to run it as (the Debian package postgresql-15 creates it; "
        "deploy/setup.sh installs it)");
  }
  u.switch_user = true;
  u.uid = pw->pw_uid;
  u.gid = pw->pw_gid;
  u.home = pw->pw_dir;
  int count = 64;
  u.groups.resize(count);
  if (::getgrouplist(pw->pw_name, pw->pw_gid, u.groups.data(), &count) < 0) {
    u.groups.resize(count);
    ::getgrouplist(pw->pw_name, pw->pw_gid, u.groups.data(), &count);
  }
  u.groups.resize(count);
  return u;
}

// The environment of PostgreSQL's programs: ours without the PG* variables (a PGPORT or
// PGDATA of the caller must not change what they do) and with messages in English (the
// harness reads the log), HOME the server user's.
std::vector<std::string> ServerEnvironment(const ServerUser& user) {
  std::vector<std::string> env;
  for (char** e = environ; *e != nullptr; ++e) {
    const std::string var = *e;
    if (var.rfind("PG", 0) == 0 || var.rfind("LC_", 0) == 0 || var.rfind("LANG", 0) == 0) continue;
    if (user.switch_user && var.rfind("HOME=", 0) == 0) continue;
    env.push_back(var);
  }
  env.push_back("LC_ALL=C");
  if (user.switch_user) env.push_back("HOME=" + user.home);
  return env;
}

// fork + exec of `argv` (argv[0] an absolute path) in `cwd`, stdin /dev/null, stdout and stderr
// to `output` (truncated), as `user`; no other descriptor of ours is inherited (a server
// holding one of ctest's pipes would keep ctest waiting). The exit code, 128 + signal.
int RunProgram(const std::vector<std::string>& argv, const fs::path& cwd, const fs::path& output,
               const ServerUser& user) {
  std::vector<char*> args;
  for (const std::string& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  std::vector<std::string> env_strings = ServerEnvironment(user);
  std::vector<char*> env;
  for (std::string& e : env_strings) env.push_back(e.data());
  env.push_back(nullptr);

  const int out = ::open(output.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (out < 0)
    throw PostgresError("cannot create " + output.string() + ": " + std::strerror(errno));
  const int devnull = ::open("/dev/null", O_RDONLY | O_CLOEXEC);
  const pid_t pid = ::fork();
  if (pid < 0) {
    ::close(out);
    ::close(devnull);
    throw PostgresError(std::string("fork failed: ") + std::strerror(errno));
  }
  if (pid == 0) {
    // Only async-signal-safe calls from here to exec.
    ::dup2(devnull, 0);
    ::dup2(out, 1);
    ::dup2(out, 2);
    ::close_range(3, ~0U, 0);
    if (::chdir(cwd.c_str()) != 0) ::_exit(126);
    if (user.switch_user) {
      if (::setgroups(user.groups.size(), user.groups.data()) != 0 || ::setgid(user.gid) != 0 ||
          ::setuid(user.uid) != 0) {
        static const char msg[] = "epsqc test harness: cannot switch to the postgres user\n";
        [[maybe_unused]] auto n = ::write(2, msg, sizeof msg - 1);
        ::_exit(126);
      }
    }
    ::execve(args[0], args.data(), env.data());
    static const char msg[] = "epsqc test harness: exec failed\n";
    [[maybe_unused]] auto n = ::write(2, msg, sizeof msg - 1);
    ::_exit(127);
  }
  ::close(out);
  ::close(devnull);
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0) {
    if (errno != EINTR) throw PostgresError(std::string("waitpid failed: ") + std::strerror(errno));
  }
  if (WIFEXITED(status)) return WEXITSTATUS(status);
  if (WIFSIGNALED(status)) return 128 + WTERMSIG(status);
  return -1;
}

bool PortIsFree(int port) {
  const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return false;
  const int one = 1;  // as the server binds: SO_REUSEADDR, so a TIME_WAIT port counts as free
  ::setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<uint16_t>(port));
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  const bool free = ::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) == 0;
  ::close(fd);
  return free;
}

// A free port of 127.0.0.1 below the kernel's ephemeral range (ip_local_port_range), so that no
// outgoing connection takes it while the server is down between a Stop() and a Start(): tried
// in a random order seeded by pid and clock. Two harnesses picking the same port at once: the
// loser's server fails to bind and Start() picks another.
int PickPort() {
  int ephemeral_low = 32768;
  std::ifstream range("/proc/sys/net/ipv4/ip_local_port_range");
  range >> ephemeral_low;
  constexpr int kLow = 20000;
  const int high = std::min(ephemeral_low, 65536);
  if (high - kLow >= 1000) {
    std::mt19937_64 rng(
        static_cast<uint64_t>(::getpid()) * 0x9E3779B97F4A7C15ull ^
        static_cast<uint64_t>(std::chrono::steady_clock::now().time_since_epoch().count()));
    std::uniform_int_distribution<int> pick(kLow, high - 1);
    for (int i = 0; i < 200; ++i) {
      const int port = pick(rng);
      if (PortIsFree(port)) return port;
    }
  }
  // No room below the ephemeral range: the kernel's choice.
  const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t len = sizeof addr;
  if (fd < 0 || ::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0 ||
      ::getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len) != 0) {
    if (fd >= 0) ::close(fd);
    throw PostgresError(std::string("cannot find a free port on 127.0.0.1: ") +
                        std::strerror(errno));
  }
  ::close(fd);
  return ntohs(addr.sin_port);
}

// The process state letter of /proc/PID/stat ('Z' zombie), and its parent; '\0' when gone.
char ProcessState(pid_t pid, pid_t* parent = nullptr) {
  const std::string stat = ReadWholeFile("/proc/" + std::to_string(pid) + "/stat");
  const std::size_t close = stat.rfind(')');  // the command name may hold spaces and ')'
  if (close == std::string::npos || close + 2 >= stat.size()) return '\0';
  std::istringstream rest(stat.substr(close + 2));
  char state = '\0';
  long ppid = 0;
  rest >> state >> ppid;
  if (parent != nullptr) *parent = static_cast<pid_t>(ppid);
  return state;
}

bool Gone(pid_t pid) {
  const char s = ProcessState(pid);
  return s == '\0' || s == 'Z' || s == 'X';
}

std::vector<pid_t> ChildrenOf(pid_t parent) {
  std::vector<pid_t> children;
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator("/proc", ec)) {
    const std::string name = entry.path().filename().string();
    if (name.empty() || !std::all_of(name.begin(), name.end(), ::isdigit)) continue;
    const pid_t pid = std::stoi(name);
    pid_t ppid = 0;
    if (ProcessState(pid, &ppid) != '\0' && ppid == parent) children.push_back(pid);
  }
  return children;
}

// A libpq connection that is closed with its object.
struct PgConn {
  PGconn* conn = nullptr;
  explicit PgConn(const PostgresAddress& a, const std::string& dbname) {
    const std::string port = std::to_string(a.port);
    const char* keys[] = {"host", "port", "user", "dbname", "connect_timeout", nullptr};
    const char* values[] = {a.host.c_str(), port.c_str(), a.user.c_str(),
                            dbname.c_str(), "10",         nullptr};
    conn = PQconnectdbParams(keys, values, 0);
    if (conn == nullptr || PQstatus(conn) != CONNECTION_OK) {
      const std::string msg = conn ? PQerrorMessage(conn) : "out of memory";
      PQfinish(conn);
      conn = nullptr;
      throw PostgresError("cannot connect to " + a.Uri(dbname) + ": " + msg);
    }
  }
  ~PgConn() { PQfinish(conn); }
  PgConn(const PgConn&) = delete;
  PgConn& operator=(const PgConn&) = delete;

  std::string Identifier(const std::string& name) const {
    char* quoted = PQescapeIdentifier(conn, name.c_str(), name.size());
    if (quoted == nullptr)
      throw PostgresError("cannot quote '" + name + "': " + PQerrorMessage(conn));
    std::string s = quoted;
    PQfreemem(quoted);
    return s;
  }

  // Runs `sql` (with text parameters); the rows of its first column.
  std::vector<std::string> Exec(const std::string& sql,
                                const std::vector<std::string>& params = {}) {
    std::vector<const char*> values;
    for (const std::string& p : params) values.push_back(p.c_str());
    PGresult* r = PQexecParams(conn, sql.c_str(), static_cast<int>(values.size()), nullptr,
                               values.data(), nullptr, nullptr, 0);
    const ExecStatusType status = PQresultStatus(r);
    if (status != PGRES_COMMAND_OK && status != PGRES_TUPLES_OK) {
      const std::string msg = PQresultErrorMessage(r);
      PQclear(r);
      throw PostgresError("'" + sql + "' failed on " + std::string(PQhost(conn)) + ":" +
                          PQport(conn) + ": " + msg);
    }
    std::vector<std::string> rows;
    for (int i = 0; i < PQntuples(r); ++i) rows.emplace_back(PQgetvalue(r, i, 0));
    PQclear(r);
    return rows;
  }
};

}  // namespace

int FreePortBelowEphemeralRange() { return PickPort(); }

std::string PostgresAddress::BaseUri() const {
  return "postgresql://" + PercentEncode(user) + "@" + host + ":" + std::to_string(port);
}

std::string PostgresAddress::Uri(const std::string& dbname) const {
  return BaseUri() + "/" + PercentEncode(dbname);
}

std::string PostgresAddress::SocketUri(const std::string& dbname) const {
  return "postgresql://" + PercentEncode(user) + "@/" + PercentEncode(dbname) +
         "?host=" + PercentEncode(socket_dir.string()) + "&port=" + std::to_string(port);
}

void PostgresAddress::CreateDatabase(const std::string& name) const {
  PgConn c(*this, "postgres");
  c.Exec("CREATE DATABASE " + c.Identifier(name));
}

void PostgresAddress::DropDatabase(const std::string& name) const {
  PgConn c(*this, "postgres");
  c.Exec("DROP DATABASE " + c.Identifier(name) + " WITH (FORCE)");
}

bool PostgresAddress::DatabaseExists(const std::string& name) const {
  PgConn c(*this, "postgres");
  return !c.Exec("SELECT 1 FROM pg_database WHERE datname = $1", {name}).empty();
}

std::vector<std::string> PostgresAddress::UserDatabases() const {
  PgConn c(*this, "postgres");
  return c.Exec(
      "SELECT datname FROM pg_database WHERE datname NOT IN ('postgres', 'template0', "
      "'template1') ORDER BY datname");
}

fs::path FindPostgresBinDir() {
  if (const char* env = std::getenv("EPSQC_PG_BINDIR"); env != nullptr && *env != '\0') {
    if (!fs::exists(fs::path(env) / "initdb")) {
      throw PostgresError(std::string("EPSQC_PG_BINDIR=") + env + " holds no initdb");
    }
    return env;
  }
  // Debian: /usr/lib/postgresql/<major>/bin, the highest major that has the server programs.
  fs::path best;
  int best_major = -1;
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator("/usr/lib/postgresql", ec)) {
    const std::string name = entry.path().filename().string();
    char* end = nullptr;
    const long major = std::strtol(name.c_str(), &end, 10);
    if (end == name.c_str() || *end != '\0') continue;
    const fs::path bin = entry.path() / "bin";
    if (major > best_major && fs::exists(bin / "initdb") && fs::exists(bin / "pg_ctl") &&
        fs::exists(bin / "postgres")) {
      best = bin;
      best_major = static_cast<int>(major);
    }
  }
  if (best_major >= 0) return best;
  if (const char* path = std::getenv("PATH")) {
    std::istringstream dirs(path);
    std::string dir;
    while (std::getline(dirs, dir, ':')) {
      if (!dir.empty() && ::access((fs::path(dir) / "initdb").c_str(), X_OK) == 0) return dir;
    }
  }
  throw PostgresError(
      "PostgreSQL is not installed: no /usr/lib/postgresql/<N>/bin with initdb, pg_ctl and "
      "postgres, and no initdb on PATH. Install the Debian package postgresql-15 "
      "(deploy/setup.sh does), or set EPSQC_PG_BINDIR. A test that needs PostgreSQL fails, it "
      "never skips.");
}

PostgresServer::PostgresServer(const PostgresOptions& options) {
  bin_dir_ = FindPostgresBinDir();
  const ServerUser user = ResolveServerUser();
  const fs::path parent =
      options.parent_dir.empty() ? fs::temp_directory_path() : options.parent_dir;
  std::string templ = (parent / "epsqc-pg-XXXXXX").string();
  if (::mkdtemp(templ.data()) == nullptr) {
    throw PostgresError("cannot create a directory in " + parent.string() + ": " +
                        std::strerror(errno));
  }
  dir_ = templ;
  address_.socket_dir = dir_ / "sock";
  // From here a failure removes the directory again (the destructor does not run).
  try {
    fs::create_directory(address_.socket_dir);
    WriteWholeFile(dir_ / "owner", std::to_string(::getpid()) + "\n");
    if (user.switch_user) {
      for (const fs::path& p : {dir_, address_.socket_dir}) {
        if (::chown(p.c_str(), user.uid, user.gid) != 0) {
          throw PostgresError("cannot chown " + p.string() +
                              " to postgres: " + std::strerror(errno));
        }
      }
    }
    const auto t0 = std::chrono::steady_clock::now();
    // --no-sync: initdb's own files are not fsync'ed (a crash during initdb is no test case);
    // the server's fsync stays as options.fsync says.
    const int rc =
        RunAsServerUser({(bin_dir_ / "initdb").string(), "-D", data_dir().string(), "-A", "trust",
                         "-U", address_.user, "-E", "UTF8", "--no-sync", "--locale=C"});
    if (rc != 0) throw PostgresError(Failure("initdb exited with " + std::to_string(rc)));
    initdb_time_ = std::chrono::steady_clock::now() - t0;

    // The harness's settings in a file of their own, included by postgresql.conf: a plain
    // `pg_ctl -D DIR/data start` by hand then starts the same server.
    settings_ = {"listen_addresses = '127.0.0.1'",
                 "unix_socket_directories = '" + address_.socket_dir.string() + "'",
                 std::string("fsync = ") + (options.fsync ? "on" : "off"),
                 "log_line_prefix = '%m [%p] %q%u@%d '"};
    for (const std::string& s : options.settings) {
      const std::size_t eq = s.find('=');
      if (eq == std::string::npos) throw PostgresError("server setting '" + s + "' has no '='");
      std::string value;
      for (char c : s.substr(eq + 1)) value += c == '\'' ? std::string("''") : std::string(1, c);
      settings_.push_back(s.substr(0, eq) + " = '" + value + "'");
    }
    {
      std::ofstream conf(data_dir() / "postgresql.conf", std::ios::app);
      conf << "\n# the epsqc test harness (tests/support/postgres_server.cpp)\n"
           << "include_if_exists = 'epsqc_test.conf'\n";
      if (!conf.flush())
        throw PostgresError("cannot append to " + (data_dir() / "postgresql.conf").string());
    }
    const auto t1 = std::chrono::steady_clock::now();
    Start();
    start_time_ = std::chrono::steady_clock::now() - t1;
  } catch (...) {
    std::error_code ignored;
    fs::remove_all(dir_, ignored);
    throw;
  }
}

std::unique_ptr<PostgresServer> PostgresServer::Attach(const fs::path& dir) {
  std::unique_ptr<PostgresServer> s(new PostgresServer(AttachTag{}));
  s->bin_dir_ = FindPostgresBinDir();
  s->dir_ = dir;
  s->address_.socket_dir = dir / "sock";
  std::istringstream port(ReadWholeFile(dir / "port"));
  if (!(port >> s->address_.port)) {
    throw PostgresError(dir.string() + " is not a cluster of the test harness (no port file)");
  }
  s->port_fixed_ = true;
  s->running_ = s->postmaster_pid() > 0;
  WriteWholeFile(dir / "owner", std::to_string(::getpid()) + "\n");
  return s;
}

void PostgresServer::Detach() {
  detached_ = true;
  WriteWholeFile(dir_ / "owner", "detached\n");
}

PostgresServer::~PostgresServer() {
  if (detached_ || dir_.empty()) return;
  if (running_) {
    try {
      Stop(StopMode::kFast);
    } catch (const std::exception&) {
      try {
        Stop(StopMode::kImmediate);
      } catch (const std::exception&) {
        try {
          Kill();
        } catch (const std::exception&) {
        }
      }
    }
  }
  std::error_code ignored;
  fs::remove_all(dir_, ignored);
}

int PostgresServer::RunAsServerUser(const std::vector<std::string>& argv) const {
  return RunProgram(argv, dir_, dir_ / "cmd.log", ResolveServerUser());
}

std::string PostgresServer::LogTail(std::size_t lines) const {
  return LastLines(ReadWholeFile(log_path()), lines);
}

std::string PostgresServer::Failure(const std::string& what) const {
  std::string msg =
      what + " (cluster " + dir_.string() + ", port " + std::to_string(address_.port) + ")";
  const std::string output = LastLines(ReadWholeFile(dir_ / "cmd.log"), 15);
  if (!output.empty()) msg += "\n--- its output:\n" + output;
  const std::string log = LogTail();
  if (!log.empty()) msg += "\n--- the end of the server log " + log_path().string() + ":\n" + log;
  return msg;
}

pid_t PostgresServer::postmaster_pid() const {
  std::istringstream pidfile(ReadWholeFile(data_dir() / "postmaster.pid"));
  long pid = -1;
  if (!(pidfile >> pid) || pid <= 0 || Gone(static_cast<pid_t>(pid))) return -1;
  return static_cast<pid_t>(pid);
}

bool PostgresServer::TryStart(std::string* new_log) {
  const std::size_t log_before = ReadWholeFile(log_path()).size();
  if (!port_fixed_) {
    address_.port = PickPort();
    std::string text;
    for (const std::string& s : settings_) text += s + "\n";
    text += "port = " + std::to_string(address_.port) + "\n";
    WriteWholeFile(data_dir() / "epsqc_test.conf", text);
  }
  const int rc = RunAsServerUser({(bin_dir_ / "pg_ctl").string(), "-D", data_dir().string(), "-w",
                                  "-t", "60", "-l", log_path().string(), "start"});
  const std::string log = ReadWholeFile(log_path());
  *new_log = log.size() > log_before ? log.substr(log_before) : "";
  return rc == 0;
}

void PostgresServer::Start() {
  if (running_)
    throw PostgresError("Start(): the server of " + dir_.string() + " is already running");
  // A port another process took between the check and the server's bind: another port, as long
  // as no client knows this one yet (the first start).
  const int attempts = port_fixed_ ? 1 : 5;
  for (int attempt = 1;; ++attempt) {
    std::string new_log;
    if (TryStart(&new_log)) break;
    // Whatever came up half-way (pg_ctl's -t ran out) goes down again.
    if (postmaster_pid() > 0) {
      RunAsServerUser({(bin_dir_ / "pg_ctl").string(), "-D", data_dir().string(), "-w", "-t", "60",
                       "-m", "immediate", "stop"});
    }
    const bool bind_failed =
        new_log.find("could not bind") != std::string::npos ||
        new_log.find("could not create any TCP/IP sockets") != std::string::npos;
    if (!bind_failed || attempt >= attempts) {
      throw PostgresError(Failure("pg_ctl start failed"));
    }
  }
  running_ = true;
  port_fixed_ = true;
  WriteWholeFile(dir_ / "port", std::to_string(address_.port) + "\n");
}

void PostgresServer::Stop(StopMode mode) {
  const int rc =
      RunAsServerUser({(bin_dir_ / "pg_ctl").string(), "-D", data_dir().string(), "-w", "-t", "60",
                       "-m", mode == StopMode::kFast ? "fast" : "immediate", "stop"});
  if (rc != 0) {
    if (postmaster_pid() <= 0) {
      running_ = false;  // it was not running (pg_ctl: "Is server running?")
    }
    throw PostgresError(Failure("pg_ctl stop -m " +
                                std::string(mode == StopMode::kFast ? "fast" : "immediate") +
                                " exited with " + std::to_string(rc)));
  }
  running_ = false;
}

void PostgresServer::Kill() {
  const pid_t postmaster = postmaster_pid();
  if (postmaster <= 0) {
    running_ = false;
    return;
  }
  // Stopped, the postmaster forks no new backend while its children are collected.
  ::kill(postmaster, SIGSTOP);
  std::vector<pid_t> all = ChildrenOf(postmaster);
  all.push_back(postmaster);
  for (pid_t pid : all) ::kill(pid, SIGKILL);
  // A liveness bound, not a timing check: SIGKILL'ed processes are gone within milliseconds.
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  for (pid_t pid : all) {
    while (!Gone(pid)) {
      if (std::chrono::steady_clock::now() > deadline) {
        throw PostgresError(Failure("Kill(): process " + std::to_string(pid) +
                                    " of the server survived SIGKILL for 30 s"));
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
  }
  // If nobody reaps the dead postmaster (a container whose init does not), its zombie keeps its
  // pid alive for kill(pid, 0), and the next postmaster would take the stale postmaster.pid and
  // socket lock file for a live server. Only then they go; otherwise the server deals with them,
  // as after a real crash.
  if (ProcessState(postmaster) == 'Z') {
    std::error_code ignored;
    fs::remove(data_dir() / "postmaster.pid", ignored);
    fs::remove(address_.socket_dir / (".s.PGSQL." + std::to_string(address_.port) + ".lock"),
               ignored);
  }
  running_ = false;
}

std::vector<fs::path> RemoveOrphanedClusters(const fs::path& parent_dir) {
  const fs::path parent = parent_dir.empty() ? fs::temp_directory_path() : parent_dir;
  std::vector<fs::path> removed;
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(parent, ec)) {
    if (entry.path().filename().string().rfind("epsqc-pg-", 0) != 0) continue;
    std::istringstream owner(ReadWholeFile(entry.path() / "owner"));
    long pid = 0;
    if (!(owner >> pid) || pid <= 0 || !Gone(static_cast<pid_t>(pid))) continue;
    try {
      PostgresServer::Attach(entry.path());  // dies at once: stopped and removed
    } catch (const PostgresError&) {
      // No port file: its owner died before the first start. Without a postmaster it is just a
      // directory.
      if (fs::exists(entry.path() / "data" / "postmaster.pid")) continue;
      fs::remove_all(entry.path(), ec);
    }
    removed.push_back(entry.path());
  }
  return removed;
}

}  // namespace epsqc::testing
