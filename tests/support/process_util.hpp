#pragma once
// Running the real epsqc binary from tests: a child process with its stdout and stderr captured.

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

namespace epsqc::testing {

// A fresh directory under the system temp directory, named after the running test, removed with
// its contents.
class TempDir {
 public:
  explicit TempDir(const std::string& prefix = "epsqc_test") {
    static std::atomic<int> counter{0};
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    std::string test = info ? std::string(info->test_suite_name()) + "." + info->name() : "";
    for (char& c : test) {
      if (c == '/') c = '_';  // parameterised tests
    }
    path_ = std::filesystem::temp_directory_path() / (prefix + "_" + std::to_string(::getpid()) +
                                                      "_" + test + "_" + std::to_string(counter++));
    std::filesystem::remove_all(path_);
    std::filesystem::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ignored;
    std::filesystem::remove_all(path_, ignored);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;

  const std::filesystem::path& path() const { return path_; }
  std::filesystem::path operator/(const std::string& name) const { return path_ / name; }

 private:
  std::filesystem::path path_;
};

inline std::string ReadFile(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream buffer;
  buffer << in.rdbuf();
  return buffer.str();
}

inline std::string ShellQuote(const std::string& s) {
  std::string q = "'";
  for (char c : s) {
    if (c == '\'') {
      q += "'\\''";
    } else {
      q += c;
    }
  }
  return q + "'";
}

struct RunResult {
  int exit_code = -1;
  std::string out, err;
};

// Runs `program ARGS` with stdout/stderr captured in files of `dir`.
inline RunResult RunProgram(const std::filesystem::path& dir, const std::string& program,
                            const std::vector<std::string>& args) {
  const std::filesystem::path out = dir / "stdout.txt", err = dir / "stderr.txt";
  std::string command = "exec " + ShellQuote(program);
  for (const std::string& a : args) command.append(" ").append(ShellQuote(a));
  command.append(" </dev/null >").append(ShellQuote(out.string()));
  command.append(" 2>").append(ShellQuote(err.string()));
  const int status = std::system(command.c_str());
  RunResult r;
  if (status != -1 && WIFEXITED(status)) r.exit_code = WEXITSTATUS(status);
  if (status != -1 && WIFSIGNALED(status)) r.exit_code = 128 + WTERMSIG(status);
  r.out = ReadFile(out);
  r.err = ReadFile(err);
  return r;
}

// The run exited with `code` and wrote exactly one non-empty line on stderr (one '\n', at the
// end) that contains every fragment: how every epsqc command reports bad input.
inline void ExpectOneLineError(const RunResult& r, int code,
                               const std::vector<std::string>& fragments) {
  EXPECT_EQ(r.exit_code, code) << "stderr:\n" << r.err;
  ASSERT_FALSE(r.err.empty()) << "nothing on stderr";
  EXPECT_EQ(r.err.back(), '\n') << "stderr does not end with a newline:\n" << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << "not one line:\n" << r.err;
  EXPECT_GT(r.err.size(), 1u) << "empty message";
  for (const std::string& f : fragments) {
    EXPECT_NE(r.err.find(f), std::string::npos) << "'" << f << "' not in: " << r.err;
  }
}

// What a browser test says when chromium is missing: it fails, it never skips.
inline constexpr const char* kNoChromium =
    "chromium is not installed (deploy/setup.sh installs it; a browser test fails, never skips)";

// The DOM of a local HTML file after its scripts ran, from headless Debian chromium (the flags
// keep it off the network and out of any user profile). Sets *installed = false when chromium is
// not installed (the test fails with kNoChromium); when chromium fails, returns "" with its
// stderr in *error.
inline std::string RenderedDom(const std::filesystem::path& dir, const std::filesystem::path& html,
                               bool* installed, std::string* error) {
  const std::string chromium = "/usr/bin/chromium";
  *installed = std::filesystem::exists(chromium);
  if (!*installed) return "";
  const std::filesystem::path profile_dir = dir / "chromium-profile";
  const RunResult b =
      RunProgram(dir, chromium,
                 {"--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync",
                  "--user-data-dir=" + profile_dir.string(), "--virtual-time-budget=5000",
                  "--dump-dom", "file://" + html.string()});
  if (b.exit_code != 0) {
    *error = "chromium exited with " + std::to_string(b.exit_code) + ": " + b.err;
    return "";
  }
  return b.out;
}

}  // namespace epsqc::testing
