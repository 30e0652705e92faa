/// End-to-end tests of the `epsqc` command line: they run the real binary (EPSQC_BINARY) as a
/// child process through /bin/sh, with stdout and stderr redirected into a per-test temporary
/// directory, and check the exit code (interface.md: 0 ok, 2 usage or input error, 3 numerical
/// failure) and the text. Every error must be exactly one line on stderr that names the file,
/// the line or field, and what is wrong, and must leave no --out file behind.

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "tests/support/process_util.hpp"

#ifndef EPSQC_BINARY
#error "EPSQC_BINARY (path of the epsqc executable) must be defined"
#endif
#ifndef EPSQC_TEST_DATA_DIR
#error "EPSQC_TEST_DATA_DIR (path of tests/data) must be defined"
#endif

namespace epsqc {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using testing::ExpectOneLineError;
using testing::ReadFile;
using testing::RunProgram;
using testing::RunResult;

// ---------------------------------------------------------------------------------------------
// Helpers

// The shipped profile: tests/data/../../profiles/sp-eps-paper.json unless given explicitly.
fs::path ShippedProfilePath() {
#ifdef EPSQC_PROFILES_DIR
  return fs::path(EPSQC_PROFILES_DIR) / "sp-eps-paper.json";
#else
  return fs::weakly_canonical(fs::path(EPSQC_TEST_DATA_DIR) / ".." / ".." / "profiles" /
                              "sp-eps-paper.json");
#endif
}

fs::path ReferencePath(const std::string& name) {
  return fs::path(EPSQC_TEST_DATA_DIR) / "reference" / name;
}

void WriteFile(const fs::path& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary);
  out << text;
  ASSERT_TRUE(out.good()) << "cannot write " << path;
}

std::string ShippedProfileText() {
  const std::string text = ReadFile(ShippedProfilePath());
  EXPECT_FALSE(text.empty()) << "cannot read " << ShippedProfilePath();
  return text;
}

json ShippedProfile() { return json::parse(ShippedProfileText()); }

// `text` with the one occurrence of `from` replaced by `to` (fails the test if it is absent).
std::string ReplaceOnce(std::string text, const std::string& from, const std::string& to) {
  const std::size_t at = text.find(from);
  EXPECT_NE(at, std::string::npos) << "'" << from << "' not in the shipped profile";
  if (at != std::string::npos) text.replace(at, from.size(), to);
  return text;
}

// 1-based line and column of the first occurrence of `needle` in `text`.
std::pair<int, int> LineColumnOf(const std::string& text, const std::string& needle) {
  const std::size_t at = text.find(needle);
  int line = 1, column = 1;
  for (std::size_t k = 0; k < at && k < text.size(); ++k) {
    if (text[k] == '\n') {
      ++line;
      column = 1;
    } else {
      ++column;
    }
  }
  return {line, column};
}

// A fresh, empty directory under the system temp directory, removed with its contents.
using TempDir = testing::TempDir;

// Runs `epsqc ARGS` with stdout and stderr captured in files of `dir`.
RunResult RunEpsqc(const TempDir& dir, const std::vector<std::string>& args) {
  RunResult r = RunProgram(dir.path(), EPSQC_BINARY, args);
  fs::remove(dir / "stdout.txt");
  fs::remove(dir / "stderr.txt");
  return r;
}

bool Contains(const std::string& text, const std::string& fragment) {
  return text.find(fragment) != std::string::npos;
}

bool ContainsAny(const std::string& text, const std::vector<std::string>& fragments) {
  for (const std::string& f : fragments) {
    if (Contains(text, f)) return true;
  }
  return false;
}

// Runs `epsqc simulate ARGS --out DIR/out.csv`, expects exit `code` with a one-line message
// containing `fragments`, and checks that no output file was written. Returns the run.
RunResult ExpectSimulateFails(const TempDir& dir, std::vector<std::string> args, int code,
                              const std::vector<std::string>& fragments) {
  const fs::path out = dir / "out.csv";
  args.insert(args.begin(), "simulate");
  args.push_back("--out");
  args.push_back(out.string());
  const RunResult r = RunEpsqc(dir, args);
  ExpectOneLineError(r, code, fragments);
  EXPECT_FALSE(fs::exists(out)) << "an error run wrote " << out;
  return r;
}

// Writes `profile` (pretty-printed) as DIR/name and returns its path.
std::string WriteProfile(const TempDir& dir, const std::string& name, const json& profile) {
  const fs::path path = dir / name;
  WriteFile(path, profile.dump(2) + "\n");
  return path.string();
}

// Runs `epsqc simulate --profile PROFILE --test pulse` and expects an input error.
RunResult ExpectProfileRejected(const TempDir& dir, const std::string& profile,
                                const std::vector<std::string>& fragments) {
  std::vector<std::string> expected = fragments;
  expected.insert(expected.begin(), profile);
  return ExpectSimulateFails(dir, {"--profile", profile, "--test", "pulse"}, 2, expected);
}

// Writes `csv` as DIR/name, runs `epsqc simulate --profile SHIPPED --measured FILE [EXTRA...]`
// and expects an input error whose message names the file and contains `fragments`.
RunResult ExpectTraceRejected(const TempDir& dir, const std::string& name, const std::string& csv,
                              const std::vector<std::string>& fragments,
                              const std::vector<std::string>& extra = {}) {
  const fs::path path = dir / name;
  WriteFile(path, csv);
  std::vector<std::string> args = {"--profile", ShippedProfilePath().string(), "--measured",
                                   path.string()};
  args.insert(args.end(), extra.begin(), extra.end());
  std::vector<std::string> expected = fragments;
  expected.insert(expected.begin(), path.string());
  return ExpectSimulateFails(dir, args, 2, expected);
}

// A CSV file as header (first line that is not '#' metadata) and data rows.
struct CsvTable {
  std::vector<std::string> metadata;
  std::string header;
  std::vector<std::vector<std::string>> rows;
};

std::vector<std::string> SplitFields(const std::string& line) {
  std::vector<std::string> fields;
  std::stringstream in(line);
  std::string field;
  while (std::getline(in, field, ',')) fields.push_back(field);
  return fields;
}

CsvTable ReadCsvTable(const fs::path& path) {
  CsvTable table;
  std::ifstream in(path);
  std::string line;
  while (std::getline(in, line)) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty()) continue;
    if (table.header.empty() && line.starts_with("#")) {
      table.metadata.push_back(line);
    } else if (table.header.empty()) {
      table.header = line;
    } else {
      table.rows.push_back(SplitFields(line));
    }
  }
  return table;
}

// The CSV at `path` is a simulate output: the required SI channels, `rows` data rows, each as
// wide as the header, ending at `t_end`.
void ExpectSimulationCsv(const fs::path& path, std::size_t rows, double t_end) {
  ASSERT_TRUE(fs::exists(path)) << path << " was not written";
  const CsvTable table = ReadCsvTable(path);
  EXPECT_TRUE(table.header.starts_with("t[s],T_in[N*m]")) << table.header;
  const std::vector<std::string> header = SplitFields(table.header);
  for (const char* channel : {"theta_sw[rad]", "theta_pg[rad]", "x_r[m]", "T_tb[N*m]"}) {
    EXPECT_NE(std::find(header.begin(), header.end(), channel), header.end())
        << channel << " not in header: " << table.header;
  }
  ASSERT_EQ(table.rows.size(), rows);
  for (std::size_t k = 0; k < table.rows.size(); ++k) {
    ASSERT_EQ(table.rows[k].size(), header.size()) << "data row " << k + 1;
  }
  EXPECT_DOUBLE_EQ(std::stod(table.rows.front()[0]), 0.0);
  EXPECT_NEAR(std::stod(table.rows.back()[0]), t_end, 1e-9);
}

// The first two lines of most bad traces: line 1 the test metadata, line 2 the header.
std::string TraceHead() { return "# test: pulse\nt[s],T_in[N*m],theta_sw[rad]\n"; }

// ---------------------------------------------------------------------------------------------
// Help and successful runs

TEST(CliHelp, TopLevelHelpMentionsTheSimulateOptions) {
  TempDir dir;
  const RunResult r = RunEpsqc(dir, {"--help"});
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(r.err, "");
  EXPECT_TRUE(Contains(r.out, "simulate")) << r.out;
  for (const char* option :
       {"--profile", "--test", "--integrator", "--step", "--without", "--out"}) {
    EXPECT_TRUE(Contains(r.out, option)) << "'" << option << "' not in epsqc --help:\n" << r.out;
  }
}

TEST(CliHelp, SimulateHelpListsItsOptions) {
  TempDir dir;
  const RunResult r = RunEpsqc(dir, {"simulate", "--help"});
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(r.err, "");
  for (const char* option :
       {"--profile", "--test", "--integrator", "--step", "--without", "--out"}) {
    EXPECT_TRUE(Contains(r.out, option)) << "'" << option << "' not in simulate --help:\n" << r.out;
  }
}

TEST(CliSimulate, PulseWritesTheResponseCsv) {
  TempDir dir;
  const fs::path out = dir / "pulse.csv";
  const RunResult r = RunEpsqc(dir, {"simulate", "--profile", ShippedProfilePath().string(),
                                     "--test", "pulse", "--out", out.string()});
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(r.err, "");
  ExpectSimulationCsv(out, 2001, 2.0);
}

TEST(CliSimulate, MeasuredReferenceTraceDrivesTheModel) {
  TempDir dir;
  const fs::path out = dir / "measured.csv";
  const RunResult r =
      RunEpsqc(dir, {"simulate", "--profile", ShippedProfilePath().string(), "--measured",
                     ReferencePath("nominal_pulse_friction.csv").string(), "--out", out.string()});
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(r.err, "");
  ExpectSimulationCsv(out, 2001, 2.0);
}

// ---------------------------------------------------------------------------------------------
// Divergence: the paper's fixed-step RK4 on the stiff LuGre bristle state (docs/model.md §4: stable
// only while the sliding speed stays below ~0.28 m/s). Amplitude 0.5 N*m drives it to ~0.39 m/s.
// (At 0.25 N*m, ~0.335 m/s, RK4 does not diverge: z sits exactly on its fixed point g(v) before
// the speed crosses the threshold, so there is no perturbation to amplify; an independent RK4
// implementation agrees.)

json LargePulseProfile() {
  json p = ShippedProfile();
  p["tests"]["pulse"]["excitation"]["amplitude"] = 0.5;
  return p;
}

TEST(CliDivergence, Rk4OnALargePulseFailsWithTimeAndState) {
  TempDir dir;
  const std::string profile = WriteProfile(dir, "large_pulse.json", LargePulseProfile());
  const RunResult r = ExpectSimulateFails(
      dir, {"--profile", profile, "--test", "pulse", "--integrator", "rk4", "--step", "1e-4"}, 3,
      {"diverged", "t = "});
  EXPECT_TRUE(ContainsAny(r.err, {"lugre_worm", "z ="})) << "no state named: " << r.err;
}

TEST(CliDivergence, AutoOnTheSameLargePulseSucceeds) {
  TempDir dir;
  const std::string profile = WriteProfile(dir, "large_pulse.json", LargePulseProfile());
  const fs::path out = dir / "out.csv";
  const RunResult r = RunEpsqc(dir, {"simulate", "--profile", profile, "--test", "pulse",
                                     "--integrator", "auto", "--out", out.string()});
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(r.err, "");
  ExpectSimulationCsv(out, 2001, 2.0);
}

// ---------------------------------------------------------------------------------------------
// Bad profiles

TEST(CliProfile, UnknownEffectType) {
  TempDir dir;
  json p = ShippedProfile();
  p["model"]["effects"][0]["type"] = "rack_backlashh";
  const std::string profile = WriteProfile(dir, "bad_effect.json", p);
  ExpectProfileRejected(dir, profile,
                        {"model.effects[0].type", "unknown effect", "rack_backlashh"});
}

TEST(CliProfile, UnknownEffectParameter) {
  TempDir dir;
  json p = ShippedProfile();
  p["model"]["effects"][0]["params"] = {{"sigma9", 1}};
  const std::string profile = WriteProfile(dir, "bad_effect_param.json", p);
  ExpectProfileRejected(dir, profile, {"model.effects[0].params.sigma9", "unknown parameter"});
}

TEST(CliProfile, UnknownBaseParameter) {
  TempDir dir;
  json p = ShippedProfile();
  p["model"]["parameters"]["J_xx"] = 0.03;
  const std::string profile = WriteProfile(dir, "bad_base_param.json", p);
  ExpectProfileRejected(dir, profile, {"model.parameters.J_xx", "unknown"});
}

TEST(CliProfile, NegativeInertia) {
  TempDir dir;
  json p = ShippedProfile();
  p["model"]["parameters"]["J_sw"] = -0.03;
  const std::string profile = WriteProfile(dir, "negative_inertia.json", p);
  ExpectProfileRejected(dir, profile, {"model.parameters.J_sw", "must be > 0", "-0.03"});
}

TEST(CliProfile, ZeroInertia) {
  TempDir dir;
  json p = ShippedProfile();
  p["model"]["parameters"]["J_pg"] = 0;
  const std::string profile = WriteProfile(dir, "zero_inertia.json", p);
  ExpectProfileRejected(dir, profile, {"model.parameters.J_pg", "must be > 0"});
}

TEST(CliProfile, NanLiteralIsInvalidJson) {
  TempDir dir;
  const std::string text = ReplaceOnce(ShippedProfileText(), "\"J_sw\": 0.03", "\"J_sw\": NaN");
  const auto [line, column] = LineColumnOf(text, "NaN");
  const fs::path path = dir / "nan.json";
  WriteFile(path, text);
  ExpectProfileRejected(dir, path.string(),
                        {"line " + std::to_string(line), "column " + std::to_string(column)});
}

TEST(CliProfile, OverflowingNumberIsRejected) {
  TempDir dir;
  const std::string text = ReplaceOnce(ShippedProfileText(), "\"J_sw\": 0.03", "\"J_sw\": 1e999");
  const auto [line, column] = LineColumnOf(text, "1e999");
  const fs::path path = dir / "inf.json";
  WriteFile(path, text);
  const RunResult r = ExpectProfileRejected(dir, path.string(), {});
  // Names the field (or the place of the value) and says what is wrong with it.
  EXPECT_TRUE(ContainsAny(r.err, {"J_sw", "line " + std::to_string(line)})) << r.err;
  EXPECT_TRUE(ContainsAny(r.err, {"1e999", "overflow", "out of range", "finite"})) << r.err;
}

TEST(CliProfile, MissingProfileFile) {
  TempDir dir;
  const std::string missing = (dir / "no_such_profile.json").string();
  const RunResult r = ExpectProfileRejected(dir, missing, {});
  EXPECT_TRUE(ContainsAny(r.err, {"cannot open", "No such file", "not found", "does not exist"}))
      << r.err;
}

// ---------------------------------------------------------------------------------------------
// Bad options

TEST(CliOptions, UnknownTestListsTheProfilesTests) {
  TempDir dir;
  ExpectSimulateFails(dir, {"--profile", ShippedProfilePath().string(), "--test", "nosuchtest"}, 2,
                      {ShippedProfilePath().string(), "nosuchtest", "pulse", "chirp"});
}

TEST(CliOptions, WithoutAnEffectTheModelDoesNotHave) {
  TempDir dir;
  ExpectSimulateFails(
      dir,
      {"--profile", ShippedProfilePath().string(), "--test", "pulse", "--without", "rack_backlash"},
      2, {"--without", "rack_backlash"});
}

TEST(CliOptions, UnknownIntegrator) {
  TempDir dir;
  ExpectSimulateFails(
      dir, {"--profile", ShippedProfilePath().string(), "--test", "pulse", "--integrator", "foo"},
      2, {"--integrator", "foo"});
}

TEST(CliOptions, ZeroStep) {
  TempDir dir;
  const RunResult r = ExpectSimulateFails(dir,
                                          {"--profile", ShippedProfilePath().string(), "--test",
                                           "pulse", "--integrator", "rk4", "--step", "0"},
                                          2, {"--step"});
  EXPECT_TRUE(ContainsAny(r.err, {"positive", "> 0", "range"})) << r.err;
}

TEST(CliOptions, NegativeStep) {
  TempDir dir;
  const RunResult r = ExpectSimulateFails(dir,
                                          {"--profile", ShippedProfilePath().string(), "--test",
                                           "pulse", "--integrator", "rk4", "--step", "-1"},
                                          2, {"--step", "-1"});
  EXPECT_TRUE(ContainsAny(r.err, {"positive", "> 0", "range"})) << r.err;
}

// ---------------------------------------------------------------------------------------------
// Bad traces given with --measured

TEST(CliMeasured, NonMonotonicTime) {
  TempDir dir;
  ExpectTraceRejected(dir, "non_monotonic.csv", TraceHead() + "0,0,0\n0.002,0,0\n0.001,0,0\n",
                      {"line 5", "column 1", "strictly increasing", "0.001"});
}

TEST(CliMeasured, RepeatedTime) {
  TempDir dir;
  ExpectTraceRejected(dir, "repeated_t.csv", TraceHead() + "0,0,0\n0.001,0,0\n0.001,0,0\n",
                      {"line 5", "column 1", "strictly increasing", "0.001"});
}

TEST(CliMeasured, RaggedRow) {
  TempDir dir;
  const RunResult r = ExpectTraceRejected(dir, "ragged.csv",
                                          TraceHead() + "0,0,0\n0.001,0\n0.002,0,0\n", {"line 4"});
  EXPECT_TRUE(ContainsAny(r.err, {"expected 3", "found 2", "missing", "too few"})) << r.err;
  // The row lacks its third value: the message says which column (theta_sw) is missing.
  EXPECT_TRUE(ContainsAny(r.err, {"column 3", "theta_sw"})) << "no column named: " << r.err;
}

TEST(CliMeasured, UnknownUnit) {
  TempDir dir;
  ExpectTraceRejected(dir, "furlong.csv",
                      "# test: pulse\nt[s],T_in[N*m],theta_sw[furlong]\n0,0,0\n0.001,0,0\n",
                      {"line 2", "theta_sw", "unknown unit", "furlong"});
}

TEST(CliMeasured, EmptyFile) {
  TempDir dir;
  ExpectTraceRejected(dir, "empty.csv", "", {"empty"});
}

TEST(CliMeasured, MissingInputTorqueChannel) {
  TempDir dir;
  ExpectTraceRejected(dir, "no_t_in.csv", "# test: pulse\nt[s],theta_sw[rad]\n0,0\n0.001,0\n",
                      {"T_in", "missing"});
}

TEST(CliMeasured, NanValue) {
  TempDir dir;
  ExpectTraceRejected(dir, "nan.csv", TraceHead() + "0,0,0\n0.001,NaN,0\n0.002,0,0\n",
                      {"line 4", "T_in", "NaN"});
}

TEST(CliMeasured, TestMetadataDisagreesWithTestOption) {
  TempDir dir;
  ExpectTraceRejected(dir, "chirp.csv",
                      "# test: chirp\nt[s],T_in[N*m],theta_sw[rad]\n0,0,0\n0.001,0,0\n",
                      {"test", "chirp", "pulse"}, {"--test", "pulse"});
}

}  // namespace
}  // namespace epsqc
