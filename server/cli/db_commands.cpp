/// `epsqc token create|list|revoke` and `epsqc backup`: the database from the command line.
/// Every command opens the database (creating and migrating it on first use).

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <memory>
#include <optional>
#include <string>

#include "core/common/error.hpp"
#include "db/store.hpp"
#include "server/cli/commands.hpp"

namespace epsqc::cli {
namespace {

// The audit log's actor for changes made from the command line: the account that ran it.
std::string CliActor() {
  const char* user = std::getenv("USER");
  return std::string("cli:") + (user != nullptr && *user != '\0' ? user : "unknown");
}

db::Time Now() {
  return std::chrono::time_point_cast<std::chrono::milliseconds>(std::chrono::system_clock::now());
}

// Runs `body` on the store at `path`; database errors become input errors naming the file
// (exit 2 with one line), since the user chose the file.
// A PostgreSQL URI is named without its password.
std::string Shown(const std::string& locator) {
  try {
    return db::ParseLocator(locator).display;
  } catch (const db::Error&) {
    return locator;
  }
}

template <typename Body>
int WithStore(const std::string& path, Body body) {
  try {
    db::Store store(path);
    return body(store);
  } catch (const db::Error& e) {
    throw InputError(Shown(path), "", e.what());
  }
}

struct TokenArgs {
  std::string db, role, name, station;
  std::int64_t id = 0;
};

int RunTokenCreate(const TokenArgs& a) {
  const std::optional<db::Role> role = db::ParseRole(a.role);
  if (!role) {
    throw InputError("", "--role",
                     "must be admin, engineer, station or viewer, got '" + a.role + "'");
  }
  if (a.name.empty()) throw InputError("", "--name", "must not be empty");
  if (!a.station.empty() && *role != db::Role::kStation) {
    throw InputError("", "--station", "only a station token has a station");
  }
  if (a.station.empty() && *role == db::Role::kStation) {
    // A token that could post as any station would let one station's fault (or a leaked
    // token) write results in another's name.
    throw InputError("", "--station",
                     "a station token must be bound to its station (--station L1-EOL-03)");
  }
  return WithStore(a.db, [&](db::Store& store) {
    const std::optional<std::string> station =
        a.station.empty() ? std::nullopt : std::optional<std::string>(a.station);
    const db::CreatedToken created = store.CreateToken(a.name, *role, station, CliActor(), Now());
    std::cout << "token " << created.id << " '" << a.name << "' (" << db::RoleName(*role)
              << (station ? ", station " + *station : std::string()) << ") created in "
              << Shown(a.db) << "; it is shown only this once:\n"
              << created.token << '\n';
    return 0;
  });
}

int RunTokenList(const TokenArgs& a) {
  return WithStore(a.db, [&](db::Store& store) {
    for (const db::TokenInfo& t : store.ListTokens()) {
      std::cout << t.id << '\t' << t.name << '\t' << db::RoleName(t.role) << '\t'
                << t.station.value_or("-") << '\t' << (t.revoked_at ? "revoked" : "live") << '\n';
    }
    return 0;
  });
}

int RunTokenRevoke(const TokenArgs& a) {
  return WithStore(a.db, [&](db::Store& store) {
    store.RevokeToken(a.id, CliActor(), Now());
    std::cout << "token " << a.id << " revoked\n";
    return 0;
  });
}

struct BackupArgs {
  std::string db, out;
};

int RunBackup(const BackupArgs& a) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (fs::exists(a.out) && fs::equivalent(a.db, a.out, ec)) {
    throw InputError(a.out, "--out", "is the database itself");
  }
  return WithStore(a.db, [&](db::Store& store) {
    store.database().BackupTo(a.out);
    std::cout << "backup of " << Shown(a.db) << " written to " << a.out << '\n';
    return 0;
  });
}

}  // namespace

void AddTokenCommand(CLI::App& app) {
  CLI::App* token = app.add_subcommand("token", "Manage API tokens of the daemon's database.");
  token->require_subcommand(1);

  auto create_args = std::make_shared<TokenArgs>();
  CLI::App* create = token->add_subcommand(
      "create",
      "Create an API token and print it alone on the last line of stdout. Only its SHA-256 is\n"
      "stored: it cannot be shown again.");
  create->add_option("--db", create_args->db, "SQLite database file (created if missing)")
      ->required();
  create
      ->add_option("--role", create_args->role,
                   "admin, engineer, station or viewer (each may do what the later ones may)")
      ->required();
  create->add_option("--name", create_args->name, "who or what holds the token, e.g. L1-EOL-03")
      ->required();
  create->add_option("--station", create_args->station,
                     "the station a station token posts as (required for --role station)");
  create->footer(
      "Example:\n  epsqc token create --db epsqc.db --role station --name L1-EOL-03 "
      "--station L1-EOL-03");
  Actions()[create] = [create_args] { return RunTokenCreate(*create_args); };

  auto list_args = std::make_shared<TokenArgs>();
  CLI::App* list = token->add_subcommand("list", "List tokens (id, name, role, station, state).");
  list->add_option("--db", list_args->db, "SQLite database file")->required();
  Actions()[list] = [list_args] { return RunTokenList(*list_args); };

  auto revoke_args = std::make_shared<TokenArgs>();
  CLI::App* revoke = token->add_subcommand("revoke", "Revoke a token for good.");
  revoke->add_option("--db", revoke_args->db, "SQLite database file")->required();
  revoke->add_option("--id", revoke_args->id, "token id (from 'token list')")->required();
  Actions()[revoke] = [revoke_args] { return RunTokenRevoke(*revoke_args); };
}

void AddBackupCommand(CLI::App& app) {
  auto args = std::make_shared<BackupArgs>();
  CLI::App* cmd = app.add_subcommand(
      "backup",
      "Copy the database with SQLite's online backup API while the daemon keeps running; the\n"
      "copy is one consistent snapshot and appears at --out only when complete.");
  cmd->add_option("--db", args->db, "SQLite database file")->required();
  cmd->add_option("--out", args->out, "backup file to write (replaced if it exists)")->required();
  cmd->footer("Example:\n  epsqc backup --db /var/lib/epsqc/epsqc.db --out epsqc-2026-12-14.db");
  Actions()[cmd] = [args] { return RunBackup(*args); };
}

}  // namespace epsqc::cli
