/// `epsqc migrate --from LOCATOR --to LOCATOR`: a whole store copied from one database to
/// another (SQLite to PostgreSQL and back, SQLite to SQLite) and checked by reading both back
/// (db/copy.hpp; db/README.md "Migration between backends").

#include <cctype>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/common/error.hpp"
#include "db/copy.hpp"
#include "db/schema.hpp"
#include "server/cli/commands.hpp"

namespace epsqc::cli {
namespace {

namespace fs = std::filesystem;

struct MigrateArgs {
  std::string from, to;
};

// A percent-encoded URI part decoded ("p%40ss" -> "p@ss"); undecodable escapes kept as written.
std::string MigratePercentDecoded(const std::string& s) {
  std::string out;
  for (std::size_t i = 0; i < s.size(); ++i) {
    if (s[i] == '%' && i + 2 < s.size() && std::isxdigit(static_cast<unsigned char>(s[i + 1])) &&
        std::isxdigit(static_cast<unsigned char>(s[i + 2]))) {
      out += static_cast<char>(std::stoi(s.substr(i + 1, 2), nullptr, 16));
      i += 2;
    } else {
      out += s[i];
    }
  }
  return out;
}

// The passwords a PostgreSQL URI holds (`user:PASSWORD@host`, `password=PASSWORD`), as written
// and decoded: whatever a message might repeat of them (libpq quotes a malformed part of a URI
// in its error) is taken out before it is printed.
std::vector<std::string> MigratePasswords(const std::string& locator) {
  std::vector<std::string> out;
  if (db::ParseLocator(locator).backend != db::Backend::kPostgres) return out;
  const auto add = [&](const std::string& p) {
    if (p.empty()) return;
    out.push_back(p);
    const std::string decoded = MigratePercentDecoded(p);
    if (decoded != p && !decoded.empty()) out.push_back(decoded);
  };
  const std::size_t start = locator.find("://") + 3;
  const std::size_t at = locator.find('@', start);
  const std::size_t slash = locator.find('/', start);
  if (at != std::string::npos && (slash == std::string::npos || at < slash)) {
    const std::size_t colon = locator.find(':', start);
    if (colon != std::string::npos && colon < at) add(locator.substr(colon + 1, at - colon - 1));
  }
  for (std::size_t p = locator.find("password="); p != std::string::npos;
       p = locator.find("password=", p + 1)) {
    const std::size_t end = locator.find('&', p);
    add(locator.substr(p + 9, (end == std::string::npos ? locator.size() : end) - p - 9));
  }
  return out;
}

// A message fit for the terminal: one line, without any of the passwords.
std::string MigrateSafe(std::string message, const std::vector<std::string>& passwords) {
  for (const std::string& p : passwords) {
    for (std::size_t at = message.find(p); at != std::string::npos; at = message.find(p, at + 3)) {
      message.replace(at, p.size(), "***");
    }
  }
  for (char& c : message) {
    if (c == '\n' || c == '\r' || c == '\t') c = ' ';
  }
  return message;
}

std::string MigrateSeconds(std::chrono::steady_clock::duration d) {
  char text[32];
  std::snprintf(text, sizeof text, "%.2f s", std::chrono::duration<double>(d).count());
  return text;
}

std::string MigrateMegabytes(std::int64_t bytes) {
  char text[32];
  std::snprintf(text, sizeof text, "%.1f MB", static_cast<double>(bytes) / 1e6);
  return text;
}

// Removes a SQLite file this command created (and the -wal/-shm/-journal beside it), after a
// failed copy: the target is then as it was, absent.
void MigrateRemoveCreated(const std::string& path) {
  std::error_code ignored;
  for (const char* suffix : {"", "-wal", "-shm", "-journal"}) fs::remove(path + suffix, ignored);
}

int RunMigrate(const MigrateArgs& a) {
  std::vector<std::string> passwords;
  db::Locator from, to;
  try {
    from = db::ParseLocator(a.from);
    to = db::ParseLocator(a.to);
    passwords = MigratePasswords(a.from);
    for (std::string& p : MigratePasswords(a.to)) passwords.push_back(std::move(p));
  } catch (const db::Error& e) {
    throw InputError("", a.from.empty() ? "--from" : "--to", e.what());
  }
  const bool from_file =
      from.backend == db::Backend::kSqlite && from.target != db::Database::kMemory;
  if (from_file && !fs::exists(from.target)) {
    // Opening it would create an empty file.
    throw InputError(from.display, "--from", "no such file: the source must be an epsqc store");
  }
  if (from.backend == db::Backend::kSqlite && from.target == db::Database::kMemory) {
    throw InputError(from.display, "--from", "an in-memory database holds no store to copy");
  }
  if (to.backend == db::Backend::kSqlite && to.target == db::Database::kMemory) {
    throw InputError(to.display, "--to", "an in-memory database would be lost when epsqc exits");
  }
  const bool target_created = to.backend == db::Backend::kSqlite && !fs::exists(to.target);

  std::cout << "migrating " << db::BackendName(from.backend) << ' ' << from.display << " to "
            << db::BackendName(to.backend) << ' ' << to.display << std::endl;
  const auto start = std::chrono::steady_clock::now();
  auto committed = start;
  bool verifying = false;
  db::CopyReport report;
  try {
    std::optional<db::Database> source, target;
    try {
      source.emplace(a.from);
      target.emplace(a.to);
      report = db::CopyStore(*source, *target, [&](const db::CopyProgress& p) {
        if (p.phase != db::CopyProgress::Phase::kCopy) {
          // The first row read back comes after the commit.
          if (!verifying) committed = std::chrono::steady_clock::now();
          verifying = true;
          return;
        }
        // Big tables say where they are every 20000 rows; each table when it is done.
        constexpr std::int64_t kEvery = 20000;
        if (p.table_done) {
          std::cout << "copied " << p.table << ": " << p.rows_done
                    << (p.rows_done == 1 ? " row" : " rows") << std::endl;
        } else if (p.rows_done % kEvery < 500) {  // the batch that crossed a multiple
          std::cout << "copying " << p.table << ": " << p.rows_done << " of " << p.rows_total
                    << " rows" << std::endl;
        }
      });
    } catch (...) {
      source.reset();
      target.reset();
      if (target_created) MigrateRemoveCreated(to.target);
      throw;
    }
  } catch (const db::Error& e) {
    throw InputError("migrate", "", MigrateSafe(e.what(), passwords));
  }
  const auto end = std::chrono::steady_clock::now();

  std::cout << "committed " << report.rows_copied() << " rows ("
            << MigrateMegabytes(report.bytes_copied()) << ") in "
            << MigrateSeconds(committed - start) << "; read both back in "
            << MigrateSeconds(end - committed) << ":\n";
  char line[256];
  std::snprintf(line, sizeof line, "%-22s %10s  %-64s  %s\n", "table", "rows", "sha256", "check");
  std::cout << line;
  for (const db::CopyTableReport& t : report.tables) {
    std::snprintf(line, sizeof line, "%-22s %10lld  %-64s  %s\n", t.table.c_str(),
                  static_cast<long long>(t.source.rows), t.source.sha256.c_str(),
                  t.equal() ? "equal" : "DIFFERENT");
    std::cout << line;
    if (!t.equal()) {
      std::snprintf(line, sizeof line, "%-22s %10lld  %-64s  (the target)\n", "",
                    static_cast<long long>(t.target.rows), t.target.sha256.c_str());
      std::cout << line;
    }
  }
  std::cout << std::flush;
  for (const db::CopyTableReport& t : report.tables) {
    if (t.equal()) continue;
    std::size_t others = 0;
    for (const db::CopyTableReport& o : report.tables) others += o.equal() ? 0 : 1;
    throw InputError(
        "migrate", "",
        "table " + t.table + " differs between the source and the target after the copy (" +
            std::to_string(t.source.rows) + " rows in the source, " +
            std::to_string(t.target.rows) + " in the target" +
            (t.source.rows == t.target.rows ? ", other values" : "") + ")" +
            (others > 1 ? " and " + std::to_string(others - 1) + " more table(s)" : "") +
            ": do not use the target " + to.display + "; start again with an empty one");
  }
  std::cout << "every table has the same rows and checksum in both databases\n";
  return 0;
}

}  // namespace

void AddMigrateCommand(CLI::App& app) {
  auto args = std::make_shared<MigrateArgs>();
  CLI::App* cmd = app.add_subcommand(
      "migrate",
      "Copy a whole store into an empty one, SQLite to PostgreSQL and back (or SQLite to\n"
      "SQLite), with every id and every byte kept, in one transaction on the target; then read\n"
      "both back and compare each table's rows and SHA-256. Exit 0 only if all are equal.");
  cmd->add_option("--from", args->from,
                  "the store to copy: a SQLite file or postgresql://USER@HOST:PORT/DB")
      ->required();
  cmd->add_option("--to", args->to,
                  "an empty store to copy into: a new SQLite file or an empty PostgreSQL "
                  "database (migrated first)")
      ->required();
  cmd->footer(
      "Stop the daemons writing to the source first: rows written to it during the copy are\n"
      "not copied.\n"
      "Example:\n"
      "  epsqc migrate --from /var/lib/epsqc/epsqc.db --to postgresql://epsqc@db1:5432/epsqc");
  Actions()[cmd] = [args] { return RunMigrate(*args); };
}

}  // namespace epsqc::cli
