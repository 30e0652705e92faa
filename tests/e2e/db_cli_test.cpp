/// `epsqc token create|list|revoke` and `epsqc backup` as a user runs them: the real binary
/// (EPSQC_BINARY) in a child process, its results checked through the Store.

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <filesystem>
#include <string>
#include <vector>

#include "db/schema.hpp"
#include "db/store.hpp"
#include "tests/support/process_util.hpp"

#ifndef EPSQC_BINARY
#error "EPSQC_BINARY (path of the epsqc executable) must be defined"
#endif

namespace epsqc {
namespace {

namespace fs = std::filesystem;
using testing::ExpectOneLineError;
using testing::RunProgram;
using testing::RunResult;

using TempDir = testing::TempDir;

// Runs `epsqc ARGS` with its output captured in a subdirectory, so it never lands in the
// database's directory.
RunResult RunEpsqc(const TempDir& dir, const std::vector<std::string>& args) {
  const fs::path io = dir / "io";
  fs::create_directories(io);
  RunResult r = RunProgram(io, EPSQC_BINARY, args);
  fs::remove_all(io);
  return r;
}

// The last line of a text (without its '\n').
std::string LastLine(const std::string& text) {
  std::string t = text;
  if (!t.empty() && t.back() == '\n') t.pop_back();
  const std::size_t nl = t.rfind('\n');
  return nl == std::string::npos ? t : t.substr(nl + 1);
}

db::Time Epoch() { return db::Time{}; }

TEST(TokenCli, CreatePrintsATokenThatAuthenticates) {
  TempDir dir;
  const std::string db_path = (dir / "epsqc.db").string();
  const RunResult r = RunEpsqc(dir, {"token", "create", "--db", db_path, "--role", "station",
                                     "--name", "L1-EOL-03", "--station", "L1-EOL-03"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::string token = LastLine(r.out);
  EXPECT_EQ(token.size(), 64u) << r.out;
  EXPECT_EQ(token.find_first_not_of("0123456789abcdef"), std::string::npos) << token;

  db::Store store(db_path);  // the CLI created and migrated the database
  const auto who = store.Authenticate(token);
  ASSERT_TRUE(who);
  EXPECT_EQ(who->name, "L1-EOL-03");
  EXPECT_EQ(who->role, db::Role::kStation);
  EXPECT_EQ(who->station, "L1-EOL-03");
  EXPECT_FALSE(store.Authenticate(token.substr(1) + "0"));
  const auto audit = store.AuditLog();
  ASSERT_EQ(audit.size(), 1u);
  EXPECT_EQ(audit[0].action, "token.create");
  EXPECT_EQ(audit[0].actor.rfind("cli:", 0), 0u) << audit[0].actor;
}

TEST(TokenCli, EveryRoleCanBeCreatedAndTokensDiffer) {
  TempDir dir;
  const std::string db_path = (dir / "epsqc.db").string();
  std::vector<std::string> tokens;
  for (const std::string role : {"admin", "engineer", "station", "viewer"}) {
    std::vector<std::string> args = {"token",  "create", "--db",   db_path,
                                     "--role", role,     "--name", role + "-1"};
    if (role == "station") args.insert(args.end(), {"--station", "L1-EOL-01"});
    const RunResult r = RunEpsqc(dir, args);
    ASSERT_EQ(r.exit_code, 0) << r.err;
    tokens.push_back(LastLine(r.out));
  }
  db::Store store(db_path);
  EXPECT_EQ(store.Authenticate(tokens[0])->role, db::Role::kAdmin);
  EXPECT_EQ(store.Authenticate(tokens[1])->role, db::Role::kEngineer);
  EXPECT_EQ(store.Authenticate(tokens[2])->role, db::Role::kStation);
  EXPECT_EQ(store.Authenticate(tokens[3])->role, db::Role::kViewer);
  std::sort(tokens.begin(), tokens.end());
  EXPECT_EQ(std::unique(tokens.begin(), tokens.end()), tokens.end());
}

TEST(TokenCli, ABadRoleExits2WithOneLineAndCreatesNothing) {
  TempDir dir;
  const fs::path db_path = dir / "epsqc.db";
  const RunResult r =
      RunEpsqc(dir, {"token", "create", "--db", db_path.string(), "--role", "root", "--name", "x"});
  ExpectOneLineError(r, 2, {"--role", "root", "admin, engineer, station or viewer"});
  EXPECT_TRUE(r.out.empty()) << r.out;
  EXPECT_FALSE(fs::exists(db_path));
}

TEST(TokenCli, AMissingNameExits2) {
  TempDir dir;
  const RunResult r =
      RunEpsqc(dir, {"token", "create", "--db", (dir / "epsqc.db").string(), "--role", "viewer"});
  ExpectOneLineError(r, 2, {"--name"});
}

TEST(TokenCli, ADatabaseOfANewerEpsqcExits2) {
  TempDir dir;
  const std::string db_path = (dir / "epsqc.db").string();
  {
    db::Database db(db_path);
    db.Execute("PRAGMA user_version = " + std::to_string(db::LatestSchemaVersion() + 1));
  }
  const RunResult r =
      RunEpsqc(dir, {"token", "create", "--db", db_path, "--role", "viewer", "--name", "x"});
  ExpectOneLineError(r, 2, {db_path, "newer"});
}

TEST(TokenCli, ListShowsNoSecretsAndRevokeEndsAToken) {
  TempDir dir;
  const std::string db_path = (dir / "epsqc.db").string();
  const RunResult created =
      RunEpsqc(dir, {"token", "create", "--db", db_path, "--role", "viewer", "--name", "lead"});
  ASSERT_EQ(created.exit_code, 0) << created.err;
  const std::string token = LastLine(created.out);
  const RunResult list = RunEpsqc(dir, {"token", "list", "--db", db_path});
  ASSERT_EQ(list.exit_code, 0) << list.err;
  EXPECT_NE(list.out.find("lead"), std::string::npos) << list.out;
  EXPECT_EQ(list.out.find(token), std::string::npos) << list.out;

  const std::int64_t id = db::Store(db_path).Authenticate(token)->token_id;
  const RunResult revoked =
      RunEpsqc(dir, {"token", "revoke", "--db", db_path, "--id", std::to_string(id)});
  ASSERT_EQ(revoked.exit_code, 0) << revoked.err;
  EXPECT_FALSE(db::Store(db_path).Authenticate(token));
  ExpectOneLineError(
      RunEpsqc(dir, {"token", "revoke", "--db", db_path, "--id", std::to_string(id)}), 2,
      {db_path, "no live token"});
}

TEST(TokenCli, AStationTokenWithoutItsStationIsRefused) {
  TempDir dir;
  const std::string db_path = (dir / "epsqc.db").string();
  const RunResult r = RunEpsqc(
      dir, {"token", "create", "--db", db_path, "--role", "station", "--name", "L1-EOL-01"});
  ExpectOneLineError(r, 2, {"--station", "bound to its station"});
  db::Store store(db_path);
  EXPECT_TRUE(store.ListTokens().empty());
  EXPECT_THROW(store.CreateToken("x", db::Role::kStation, std::nullopt, "admin", Epoch()),
               db::Error);
  EXPECT_TRUE(store.ListTokens().empty());
}

TEST(BackupCli, TheCopyHasTheRowsOfTheLiveDatabase) {
  TempDir dir;
  const std::string db_path = (dir / "epsqc.db").string();
  const std::string out = (dir / "backup.db").string();
  db::Store live(db_path);  // stays open, as the daemon would
  live.CreateProfile("sp-eps-paper", "alice", Epoch());
  const db::CreatedToken t =
      live.CreateToken("L1", db::Role::kStation, "L1-EOL-01", "admin", Epoch());
  const RunResult r = RunEpsqc(dir, {"backup", "--db", db_path, "--out", out});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  db::Store copy(out);
  EXPECT_TRUE(copy.GetProfile("sp-eps-paper"));
  EXPECT_EQ(copy.Authenticate(t.token)->name, "L1");
}

TEST(BackupCli, BackingUpOntoTheDatabaseItselfExits2) {
  TempDir dir;
  const std::string db_path = (dir / "epsqc.db").string();
  { db::Store create(db_path); }
  ExpectOneLineError(RunEpsqc(dir, {"backup", "--db", db_path, "--out", db_path}), 2,
                     {"--out", "the database itself"});
}

}  // namespace
}  // namespace epsqc
