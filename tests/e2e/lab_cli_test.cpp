/// The model lab as a user runs it: `epsqc diagnose`, `epsqc fit` and `epsqc history` — the real
/// binary (EPSQC_BINARY) in a child process, on synthetic station files
/// (tests/support/lab_util.hpp) written into a per-test temporary directory. Checks the JSON of
/// interface.md, the profile written by --apply-best / --out-profile and its model history, the
/// HTML reports in a headless browser, and the one-line input errors (exit 2) after which nothing
/// may have been written.

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <regex>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "tests/support/lab_util.hpp"
#include "tests/support/process_util.hpp"

namespace epsqc {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using testing::ReadFile;
using testing::RunProgram;
using testing::RunResult;

const std::string kProfile = std::string(EPSQC_SOURCE_DIR) + "/profiles/sp-eps-paper.json";

const Profile& Paper() {
  static const Profile p = LoadProfile(kProfile);
  return p;
}

json Effect(const std::string& type, json params) {
  return {{"type", type}, {"params", std::move(params)}};
}

// A rack-to-ground spring: in no library effect, so the user writes it as an expression.
json GroundSpring(double k) {
  json e = {{"type", "expression"},
            {"name", "ground_spring"},
            {"target", "f_r"},
            {"expr", "-k * x_r"},
            {"params", {{"k", k}}}};
  if (k == 0) e["bounds"] = {{"k", {0.0, 1e8}}};
  return e;
}

class LabCliTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = fs::temp_directory_path() /
           ("epsqc_lab_cli_" + std::to_string(::getpid()) + "_" + info->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override {
    std::error_code ignored;
    if (!HasFailure()) fs::remove_all(dir_, ignored);  // kept for a look when a test failed
  }

  // Pulse and chirp of one synthetic unit whose truth is `truth`, as station CSV files.
  std::vector<std::string> Unit(const Model& truth, std::uint64_t seed) {
    return testing::WriteMeasurements(testing::SyntheticUnit(Paper(), truth, seed), dir_);
  }

  RunResult Run(const std::vector<std::string>& args) {
    return RunProgram(dir_, EPSQC_BINARY, args);
  }

  // "--measured F" for each file.
  static std::vector<std::string> Measured(const std::vector<std::string>& files) {
    std::vector<std::string> out;
    for (const std::string& f : files) {
      out.push_back("--measured");
      out.push_back(f);
    }
    return out;
  }
  // A diagnosis's fits stop at work budgets, not at shares of the wall clock: with the longest
  // deadline no share of it cuts them on a loaded test machine, and the answer is the one an
  // idle machine gives at the default (the deadline has tests of its own).
  static constexpr const char* kToTheEnd = "--deadline=600";
  static std::vector<std::string> Cat(std::vector<std::string> a,
                                      const std::vector<std::string>& b) {
    a.insert(a.end(), b.begin(), b.end());
    return a;
  }

  // The paper profile with `effects` appended to its model, written as `name` in the test dir.
  std::string ProfileWith(const std::vector<json>& effects, const std::string& name) {
    json j = json::parse(ReadFile(kProfile));
    for (const json& e : effects) j["model"]["effects"].push_back(e);
    const fs::path path = dir_ / name;
    std::ofstream(path) << j.dump(2);
    return path.string();
  }

  // A copy of `file` with the first `from` replaced by `to`.
  std::string Edited(const std::string& file, const std::string& from, const std::string& to,
                     const std::string& name) {
    std::string text = ReadFile(file);
    const std::size_t at = text.find(from);
    EXPECT_NE(at, std::string::npos) << from << " not in " << file;
    if (at != std::string::npos) text.replace(at, from.size(), to);
    const fs::path path = dir_ / name;
    std::ofstream(path, std::ios::binary) << text;
    return path.string();
  }

  // Names of the files in the test dir, except the captured stdout/stderr of the last run.
  std::set<std::string> Files() const {
    std::set<std::string> out;
    for (const auto& e : fs::directory_iterator(dir_)) {
      const std::string name = e.path().filename().string();
      if (name != "stdout.txt" && name != "stderr.txt") out.insert(name);
    }
    return out;
  }

  // Runs `args`, which must fail as an input error: exit 2, nothing on stdout, exactly one
  // non-empty line on stderr containing every fragment, and no file written.
  void ExpectInputError(const std::vector<std::string>& args,
                        const std::vector<std::string>& fragments) {
    const std::set<std::string> before = Files();
    const RunResult r = Run(args);
    std::string command;
    for (const std::string& a : args) command += " " + a;
    SCOPED_TRACE("epsqc" + command);
    testing::ExpectOneLineError(r, 2, fragments);
    EXPECT_TRUE(r.out.empty()) << r.out.substr(0, 400);
    EXPECT_EQ(Files(), before) << "an input error must not write anything";
  }

  // Renders `html` in headless chromium; expects the body to report `charts` drawn charts and no
  // script error. Returns false when chromium is not installed (the caller fails).
  bool ExpectRenders(const fs::path& html, int charts) {
    bool installed = false;
    std::string error;
    const std::string dom = testing::RenderedDom(dir_, html, &installed, &error);
    if (!installed) return false;
    EXPECT_TRUE(error.empty()) << error;
    std::smatch body;
    EXPECT_TRUE(std::regex_search(dom, body, std::regex("<body[^>]*>"))) << dom.substr(0, 500);
    const std::string tag = body.str();
    EXPECT_EQ(tag.find("data-error"), std::string::npos) << tag;
    EXPECT_NE(tag.find("data-rendered=\"" + std::to_string(charts) + "\""), std::string::npos)
        << tag;
    std::size_t canvases = 0;
    for (std::size_t at = 0; (at = dom.find("<canvas", at)) != std::string::npos; ++at) {
      ++canvases;
    }
    EXPECT_EQ(canvases, static_cast<std::size_t>(charts));
    return true;
  }

  fs::path dir_;
};

// Sum over tests and channels of residual RMS / noise of a history version (JSON).
double TotalRatio(const json& version) {
  double sum = 0;
  for (const auto& [test, channels] : version.at("error").items()) {
    for (const auto& [c, rms] : channels.items()) {
      sum += rms.get<double>() / version.at("noise").at(c).get<double>();
    }
  }
  return sum;
}

// The effect of type `type` in a profile document's model, or null.
json FindEffect(const json& profile, const std::string& type) {
  for (const json& e : profile.at("model").at("effects")) {
    if (e.value("type", "") == type) return e;
  }
  return nullptr;
}

TEST_F(LabCliTest, DiagnoseJsonFindsAHiddenColumnCoulomb) {
  const auto files =
      Unit(testing::WithEffect(Paper().model, Effect("column_coulomb", {{"T", 0.01}})), 61);
  // The full diagnosis: every library effect and every base parameter.
  const RunResult r =
      Run(Cat({"diagnose", kToTheEnd, "--profile", kProfile, "--json"}, Measured(files)));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(r.err.empty()) << "no progress output when stderr is not a terminal: " << r.err;
  const json j = json::parse(r.out);  // one JSON object, nothing else (parse rejects the rest)
  ASSERT_TRUE(j.is_object());
  EXPECT_EQ(j["verdict"], "explained") << j.value("summary", "");
  for (const char* c : {"T_tb", "theta_sw"}) {
    ASSERT_TRUE(j["noise"][c].is_number()) << c;
    ASSERT_TRUE(j["baseline"][c]["rms"].is_number()) << c;
  }
  EXPECT_NEAR(j["noise"]["T_tb"].get<double>(), 0.005, 0.0005);
  EXPECT_NEAR(j["noise"]["theta_sw"].get<double>(), 0.0005, 0.00005);
  // The hidden effect shows: the profile model's T_tb residual is well above the noise.
  EXPECT_GT(j["baseline"]["T_tb"]["rms"].get<double>(), 1.5 * j["noise"]["T_tb"].get<double>());

  ASSERT_TRUE(j["candidates"].is_array());
  ASSERT_FALSE(j["candidates"].empty());
  // Base parameters were candidates too (no --no-parameters).
  bool any_parameter = false;
  for (const json& c : j["candidates"]) any_parameter |= c["kind"] == "parameter";
  EXPECT_TRUE(any_parameter);
  const json& best = j["candidates"][0];
  EXPECT_EQ(best["kind"], "effect");
  EXPECT_EQ(best["effect"], "column_coulomb");
  ASSERT_TRUE(best["params"]["T"].is_number()) << best.dump();
  EXPECT_NEAR(best["params"]["T"].get<double>(), 0.01, 0.002);
  for (const char* c : {"T_tb", "theta_sw"}) {
    ASSERT_TRUE(best["after"][c]["rms"].is_number()) << c;
    EXPECT_LE(best["after"][c]["rms"].get<double>(), j["baseline"][c]["rms"].get<double>()) << c;
  }
  // The best candidate brings T_tb down to the noise.
  EXPECT_LT(best["after"]["T_tb"]["rms"].get<double>(), 1.25 * j["noise"]["T_tb"].get<double>());
  ASSERT_TRUE(best["evidence"].is_string());
  const std::string evidence = best["evidence"];
  EXPECT_GT(evidence.size(), 20u) << evidence;
  EXPECT_NE(evidence.find(' '), std::string::npos) << evidence;
  EXPECT_EQ(evidence.find('\n'), std::string::npos) << evidence;
}

TEST_F(LabCliTest, ApplyBestWritesAProfileWhoseHistoryShowsTheErrorFalling) {
  const auto files =
      Unit(testing::WithEffect(Paper().model, Effect("column_coulomb", {{"T", 0.01}})), 62);
  const fs::path p2 = dir_ / "P2.json";
  const RunResult r = Run(Cat({"diagnose", kToTheEnd, "--profile", kProfile, "--no-parameters",
                               "--json", "--apply-best", "--out-profile", p2.string()},
                              Measured(files)));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json d = json::parse(r.out);  // --apply-best keeps stdout one JSON object
  EXPECT_EQ(d["verdict"], "explained");
  ASSERT_TRUE(fs::exists(p2));
  const json written = json::parse(ReadFile(p2));
  EXPECT_EQ(written["name"], "sp-eps-paper");
  const json coulomb = FindEffect(written, "column_coulomb");
  ASSERT_FALSE(coulomb.is_null()) << written["model"].dump();
  EXPECT_NEAR(coulomb["params"]["T"].get<double>(), 0.01, 0.002);
  EXPECT_TRUE(FindEffect(written, "lugre_worm").is_object()) << "the profile's effects stay";
  EXPECT_EQ(written["tests"].size(), 2u);

  // history --json: version 1 (the profile's model) and 2 (with the effect), error falling.
  const RunResult h = Run({"history", "--profile", p2.string(), "--json"});
  ASSERT_EQ(h.exit_code, 0) << h.err;
  const json history = json::parse(h.out);
  ASSERT_TRUE(history.is_array());
  ASSERT_EQ(history.size(), 2u) << history.dump(1);
  EXPECT_EQ(history[0]["version"], 1);
  EXPECT_EQ(history[1]["version"], 2);
  EXPECT_EQ(history[0]["change"], "initial model");
  EXPECT_NE(history[1]["change"].get<std::string>().find("column_coulomb"), std::string::npos);
  EXPECT_LT(TotalRatio(history[1]), TotalRatio(history[0]));
  for (const char* test : {"pulse", "chirp"}) {
    EXPECT_LT(history[1]["error"][test]["T_tb"].get<double>(),
              history[0]["error"][test]["T_tb"].get<double>())
        << test;
  }
  EXPECT_EQ(history[1]["model"], written["model"]);

  // The text form lists both versions.
  const RunResult text = Run({"history", "--profile", p2.string()});
  ASSERT_EQ(text.exit_code, 0) << text.err;
  EXPECT_TRUE(std::regex_search(text.out, std::regex(R"((^|\n)\s*1\s[^\n]*initial model)")))
      << text.out;
  EXPECT_TRUE(std::regex_search(text.out, std::regex(R"((^|\n)\s*2\s[^\n]*column_coulomb)")))
      << text.out;
  EXPECT_FALSE(json::accept(text.out));

  // The improved profile explains the data: a second diagnosis finds it adequate.
  const RunResult again =
      Run(Cat({"diagnose", kToTheEnd, "--profile", p2.string(), "--no-parameters", "--json"},
              Measured(files)));
  ASSERT_EQ(again.exit_code, 0) << again.err;
  const json d2 = json::parse(again.out);
  EXPECT_EQ(d2["verdict"], "adequate") << d2.value("summary", "");

  // history --html: one chart (error against version), drawn without a script error.
  const fs::path html = dir_ / "H.html";
  const RunResult hh = Run({"history", "--profile", p2.string(), "--html", html.string()});
  ASSERT_EQ(hh.exit_code, 0) << hh.err;
  const std::string page = ReadFile(html);
  ASSERT_FALSE(page.empty());
  EXPECT_FALSE(std::regex_search(page, std::regex(R"((src|href)\s*=\s*["']?(https?:)?//)")))
      << "the report must be self-contained";
  if (!ExpectRenders(html, 1)) FAIL() << testing::kNoChromium;
}

TEST_F(LabCliTest, DiagnoseHtmlReportRendersInAHeadlessBrowser) {
  const auto files =
      Unit(testing::WithEffect(Paper().model, Effect("column_coulomb", {{"T", 0.01}})), 63);
  const fs::path html = dir_ / "R.html";
  const RunResult r = Run(Cat(
      {"diagnose", kToTheEnd, "--profile", kProfile, "--no-parameters", "--html", html.string()},
      Measured(files)));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("column_coulomb"), std::string::npos) << r.out;  // the text summary
  EXPECT_FALSE(json::accept(r.out));
  const std::string page = ReadFile(html);
  ASSERT_FALSE(page.empty());
  EXPECT_NE(page.find("column_coulomb"), std::string::npos);
  EXPECT_FALSE(std::regex_search(page, std::regex(R"((src|href)\s*=\s*["']?(https?:)?//)")))
      << "the report must be self-contained";
  // No history in the paper profile: the candidates chart only.
  if (!ExpectRenders(html, 1)) FAIL() << testing::kNoChromium;
}

TEST_F(LabCliTest, FitFindsAnExpressionEffectsParameter) {
  const auto files = Unit(testing::WithEffect(Paper().model, GroundSpring(1000.0)), 64);
  const std::string user = ProfileWith({GroundSpring(0.0)}, "user.json");
  const fs::path p2 = dir_ / "P2.json";
  const RunResult r = Run(Cat({"fit", "--profile", user, "--free", "ground_spring.k", "--json",
                               "--out-profile", p2.string()},
                              Measured(files)));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json j = json::parse(r.out);
  EXPECT_EQ(j["converged"], true) << j.value("status", "");
  const json& k = j["params"]["ground_spring.k"];
  ASSERT_TRUE(k["value"].is_number()) << j["params"].dump();
  EXPECT_NEAR(k["value"].get<double>(), 1000.0, 200.0);
  ASSERT_TRUE(k["std_error"].is_number()) << k.dump();
  EXPECT_GT(k["std_error"].get<double>(), 0.0);
  EXPECT_LT(k["std_error"].get<double>(), 0.2 * k["value"].get<double>());
  for (const char* c : {"T_tb", "theta_sw"}) {
    ASSERT_TRUE(j["after"][c]["ratio"].is_number()) << c;
    EXPECT_LT(j["after"][c]["ratio"].get<double>(), 1.3) << c;
    EXPECT_LT(j["after"][c]["ratio"].get<double>(), j["before"][c]["ratio"].get<double>()) << c;
  }

  // --out-profile: the fitted value in the model, and the change as version 2 of the history.
  ASSERT_TRUE(fs::exists(p2));
  const json written = json::parse(ReadFile(p2));
  const json spring = FindEffect(written, "expression");
  ASSERT_FALSE(spring.is_null());
  EXPECT_EQ(spring["params"]["k"].get<double>(), k["value"].get<double>());
  ASSERT_TRUE(written["history"].is_array());
  ASSERT_EQ(written["history"].size(), 2u);
  EXPECT_EQ(written["history"][0]["version"], 1);
  EXPECT_EQ(written["history"][1]["version"], 2);
  EXPECT_LT(TotalRatio(written["history"][1]), TotalRatio(written["history"][0]));
}

// --until-adequate runs the rounds itself: two hidden effects (column friction, then rack
// friction) are applied one per round, the rounds are in the JSON, and the history shows each.
TEST_F(LabCliTest, UntilAdequateRunsTheRoundsAndTheHistoryShowsEach) {
  const auto files =
      Unit(testing::WithEffect(
               testing::WithEffect(Paper().model, Effect("column_coulomb", {{"T", 0.01}})),
               Effect("rack_coulomb", {{"F", 40.0}})),
           66);
  const fs::path p2 = dir_ / "P2.json";
  const RunResult r =
      Run(Cat({"diagnose", kToTheEnd, "--profile", kProfile, "--no-parameters", "--json",
               "--apply-best", "--until-adequate", "--out-profile", p2.string()},
              Measured(files)));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json d = json::parse(r.out);
  ASSERT_TRUE(d["rounds"].is_array()) << r.out.substr(0, 400);
  ASSERT_GE(d["rounds"].size(), 2u);
  EXPECT_EQ(d["rounds"][0]["diagnosis"]["verdict"], "partly_explained");
  EXPECT_TRUE(d["rounds"][0]["applied"].is_string());
  EXPECT_TRUE(d["rounds"][1]["applied"].is_string());
  for (const json& round : d["rounds"]) {
    EXPECT_FALSE(round["diagnosis"]["partial"].get<bool>()) << round["diagnosis"]["not_tried"];
  }
  const json& last = d["rounds"].back();
  const std::string final_verdict = last["diagnosis"]["verdict"];
  EXPECT_TRUE(final_verdict == "adequate" || final_verdict == "explained") << final_verdict;
  const json written = json::parse(ReadFile(p2));
  EXPECT_TRUE(FindEffect(written, "column_coulomb").is_object()) << written["model"].dump();
  EXPECT_TRUE(FindEffect(written, "rack_coulomb").is_object()) << written["model"].dump();
  const RunResult h = Run({"history", "--profile", p2.string(), "--json"});
  ASSERT_EQ(h.exit_code, 0) << h.err;
  const json history = json::parse(h.out);
  ASSERT_EQ(history.size(), 3u) << history.dump(1);
  EXPECT_LT(TotalRatio(history[1]), TotalRatio(history[0]));
  EXPECT_LT(TotalRatio(history[2]), TotalRatio(history[1]));
}

TEST_F(LabCliTest, BadInputExitsTwoWithOneLineAndWritesNothing) {
  const auto files = Unit(Paper().model, 65);  // pulse, chirp
  const std::string out = (dir_ / "out.json").string();
  // Every diagnose case asks for a written profile: none may appear.
  auto diagnose = [&](const std::string& file) {
    return std::vector<std::string>{
        "diagnose",   "--profile", kProfile,       "--measured",    file,
        "--measured", files[1],    "--apply-best", "--out-profile", out};
  };

  // Mixed-up files: a pulse recording claimed to be the chirp.
  ExpectInputError(diagnose(Edited(files[0], "# test: pulse", "# test: chirp", "mixed.csv")),
                   {"mixed.csv", "T_in does not follow"});
  ExpectInputError(diagnose(Edited(files[0], "# test: pulse", "# test: ramp", "ramp.csv")),
                   {"ramp.csv", "'ramp' is not in profile"});
  ExpectInputError(
      diagnose(Edited(files[0], "# profile: sp-eps-paper", "# profile: other-eps", "other.csv")),
      {"other.csv", "profile", "other-eps"});
  {
    // Header, metadata and 50 data rows.
    std::istringstream in(ReadFile(files[0]));
    std::string line, text;
    int rows = 0;
    while (rows < 50 && std::getline(in, line)) {
      text += line + "\n";
      if (!line.empty() && line[0] != '#' && line[0] != 't') ++rows;
    }
    std::ofstream(dir_ / "short.csv") << text;
  }
  ExpectInputError(diagnose((dir_ / "short.csv").string()), {"short.csv", "too few samples"});
  {
    // The theta_sw column (the last) removed from the header and every row.
    std::istringstream in(ReadFile(files[0]));
    std::string line, text;
    bool header_seen = false;
    while (std::getline(in, line)) {
      if (!line.empty() && line[0] != '#') {
        const std::size_t comma = line.rfind(',');
        if (!header_seen) {
          EXPECT_EQ(line.substr(comma + 1).rfind("theta_sw", 0), 0u) << line;
          header_seen = true;
        }
        line.resize(comma);
      }
      text += line + "\n";
    }
    std::ofstream(dir_ / "no_theta.csv") << text;
  }
  ExpectInputError(diagnose((dir_ / "no_theta.csv").string()), {"no_theta.csv", "theta_sw"});
  ExpectInputError(diagnose((dir_ / "missing.csv").string()), {"missing.csv"});
  ExpectInputError(Cat({"diagnose", "--profile", kProfile, "--apply-best"}, Measured(files)),
                   {"--apply-best", "--out-profile"});
  ExpectInputError(Cat({"diagnose", "--profile", kProfile, "--rounds", "3"}, Measured(files)),
                   {"--rounds", "--apply-best"});

  // fit: an unknown parameter, and a discrete one.
  ExpectInputError(
      Cat({"fit", "--profile", kProfile, "--free", "no_such_param", "--out-profile", out},
          Measured(files)),
      {"no_such_param"});
  const std::string cogging = ProfileWith(
      {Effect("motor_cogging", {{"A", 0.003}, {"N", 6}, {"phi", 0.5}})}, "cogging.json");
  ExpectInputError(
      Cat({"fit", "--profile", cogging, "--free", "motor_cogging.N", "--out-profile", out},
          Measured(files)),
      {"motor_cogging.N", "discrete"});

  // history: a profile whose history is not an array.
  json bad = json::parse(ReadFile(kProfile));
  bad["history"] = {{"version", 1}, {"change", "initial model"}};
  std::ofstream(dir_ / "bad_history.json") << bad.dump(2);
  ExpectInputError({"history", "--profile", (dir_ / "bad_history.json").string(), "--html",
                    (dir_ / "H.html").string()},
                   {"bad_history.json", "history", "array"});
  ExpectInputError({"history", "--profile", (dir_ / "bad_history.json").string(), "--json"},
                   {"bad_history.json", "history"});

  EXPECT_FALSE(fs::exists(out));
  EXPECT_FALSE(fs::exists(dir_ / "H.html"));
}

TEST_F(LabCliTest, HelpNamesTheOptions) {
  const RunResult top = Run({"--help"});
  EXPECT_EQ(top.exit_code, 0) << top.err;
  for (const char* s : {"diagnose", "fit", "history", "--apply-best", "--free"}) {
    EXPECT_NE(top.out.find(s), std::string::npos) << s << " not in:\n" << top.out;
  }
  const std::vector<std::pair<std::string, std::vector<std::string>>> commands = {
      {"diagnose",
       {"--profile", "--measured", "--json", "--html", "--apply-best", "--out-profile",
        "--no-parameters"}},
      {"fit", {"--profile", "--measured", "--free", "--json", "--out-profile"}},
      {"history", {"--profile", "--json", "--html"}}};
  for (const auto& [command, options] : commands) {
    const RunResult r = Run({command, "--help"});
    EXPECT_EQ(r.exit_code, 0) << command << ": " << r.err;
    for (const std::string& o : options) {
      EXPECT_NE(r.out.find(o), std::string::npos) << o << " not in " << command << " --help:\n"
                                                  << r.out;
    }
  }
}

}  // namespace
}  // namespace epsqc

namespace epsqc {
namespace {

// `epsqc check` exit codes (interface.md): 0 pass, 1 fail or invalid, 2 bad input.
TEST_F(LabCliTest, CheckExitCodesAndJsonVerdicts) {
  const std::vector<std::string> good = Unit(Paper().model, 81);
  const RunResult pass = Run({"check", "--profile", kProfile, "--measured", good[0], "--json"});
  EXPECT_EQ(pass.exit_code, 0) << pass.err << pass.out;
  EXPECT_EQ(json::parse(pass.out).at("verdict"), "pass");

  const Model defect =
      testing::WithEffect(Paper().model, {{"type", "rack_coulomb"}, {"params", {{"F", 40.0}}}});
  const std::vector<std::string> bad_unit = Unit(defect, 82);
  const RunResult fail = Run({"check", "--profile", kProfile, "--measured", bad_unit[1], "--json"});
  EXPECT_EQ(fail.exit_code, 1) << fail.err;
  const json f = json::parse(fail.out);
  EXPECT_EQ(f.at("verdict"), "fail");
  ASSERT_FALSE(f.at("violations").empty());
  for (const json& v : f.at("violations")) {
    for (const char* key : {"kind", "name", "value", "limit", "t_from", "t_to", "message"}) {
      EXPECT_TRUE(v.contains(key)) << key;
    }
  }
  // A pulse recording filed as the chirp: invalid (input_mismatch), exit 1.
  std::string text = ReadFile(good[0]);
  text.replace(text.find("# test: pulse"), 13, "# test: chirp");
  const std::string mixed = (dir_ / "mixed.csv").string();
  std::ofstream(mixed) << text;
  const RunResult invalid = Run({"check", "--profile", kProfile, "--measured", mixed, "--json"});
  EXPECT_EQ(invalid.exit_code, 1) << invalid.err;
  EXPECT_EQ(json::parse(invalid.out).at("verdict"), "invalid");
  EXPECT_EQ(json::parse(invalid.out).at("reason"), "input_mismatch");
  // Bad input: exit 2, one line.
  const RunResult missing =
      Run({"check", "--profile", kProfile, "--measured", (dir_ / "nope.csv").string()});
  EXPECT_EQ(missing.exit_code, 2);
  EXPECT_EQ(std::count(missing.err.begin(), missing.err.end(), '\n'), 1) << missing.err;
}

}  // namespace
}  // namespace epsqc

namespace epsqc {
namespace {

// `epsqc teach-in` (interface: exit 0 written, 2 bad input with nothing written): bands taught
// from 6 good pulse files (F_C and J_pg within +-3 %), then `epsqc check` with them.
TEST_F(LabCliTest, TeachInWritesBandsThatCheckUses) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> spread(0.97, 1.03);
  std::vector<Measurement> good;
  for (std::uint64_t seed = 700; seed < 707; ++seed) {
    Model unit = testing::WithParameter(Paper().model, "lugre_worm.F_C", spread(rng));
    unit = testing::WithParameter(std::move(unit), "J_pg", 0.5 * spread(rng));
    good.push_back(testing::SyntheticMeasurement(Paper(), unit, "pulse", seed));
  }
  const std::vector<std::string> files = testing::WriteMeasurements(good, dir_);
  const std::vector<std::string> teach(files.begin(), files.begin() + 6);  // the 7th is held out
  const std::string taught = (dir_ / "taught.json").string();

  const RunResult r = Run(Cat({"teach-in", "--profile", kProfile, "--k", "4", "--out-profile",
                               taught, "--json", "--threads", "2"},
                              Measured(teach)));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json j = json::parse(r.out);
  EXPECT_EQ(j.at("test"), "pulse");
  EXPECT_EQ(j.at("units"), 6);
  EXPECT_FALSE(j.at("limits").empty());
  const json written = json::parse(ReadFile(taught));
  EXPECT_EQ(written.at("tests").at("pulse").at("bands"), j.at("bands"));
  EXPECT_EQ(
      written.at("tests").at("pulse").at("bands").at("envelope").at("T_tb").at("windows").size(),
      21u);
  // The other test's bands and the model are untouched.
  const json original = json::parse(ReadFile(kProfile));
  EXPECT_EQ(written.at("tests").at("chirp"), original.at("tests").at("chirp"));
  EXPECT_EQ(written.at("model"), original.at("model"));

  // The held-out good unit passes the taught bands; a rack friction of 40 N fails them.
  const RunResult pass = Run({"check", "--profile", taught, "--measured", files[6], "--json"});
  EXPECT_EQ(pass.exit_code, 0) << pass.out;
  const std::vector<std::string> bad = testing::WriteMeasurements(
      {testing::SyntheticMeasurement(
          Paper(), testing::WithEffect(Paper().model, Effect("rack_coulomb", {{"F", 40.0}})),
          "pulse", 710)},
      dir_);
  const RunResult fail = Run({"check", "--profile", taught, "--measured", bad[0]});
  EXPECT_EQ(fail.exit_code, 1) << fail.out;

  // Text output names the items and the file written.
  const RunResult text = Run(Cat(
      {"teach-in", "--profile", kProfile, "--out-profile", (dir_ / "taught-text.json").string()},
      Measured(teach)));
  EXPECT_EQ(text.exit_code, 0) << text.err;
  EXPECT_NE(text.out.find("parameters.lugre_worm.F_C"), std::string::npos) << text.out;
  EXPECT_NE(text.out.find("wrote "), std::string::npos) << text.out;
}

TEST_F(LabCliTest, TeachInBadInputIsOneLineAndWritesNothing) {
  std::vector<Measurement> units;
  for (std::uint64_t seed = 720; seed < 725; ++seed) {
    units.push_back(testing::SyntheticMeasurement(Paper(), Paper().model, "pulse", seed));
  }
  units.push_back(testing::SyntheticMeasurement(Paper(), Paper().model, "chirp", 725));
  const std::vector<std::string> files = testing::WriteMeasurements(units, dir_);
  const std::string out = (dir_ / "taught.json").string();
  // Four units.
  ExpectInputError(Cat({"teach-in", "--profile", kProfile, "--out-profile", out},
                       Measured({files.begin(), files.begin() + 4})),
                   {"at least 5"});
  // A chirp file among the pulse files: named.
  ExpectInputError(Cat({"teach-in", "--profile", kProfile, "--out-profile", out}, Measured(files)),
                   {files[5], "chirp"});
  // A bad k.
  ExpectInputError(Cat({"teach-in", "--profile", kProfile, "--k", "-1", "--out-profile", out},
                       Measured({files.begin(), files.begin() + 5})),
                   {"k"});
  // No --out-profile: a usage error.
  const RunResult usage = Run(Cat({"teach-in", "--profile", kProfile}, Measured(files)));
  EXPECT_EQ(usage.exit_code, 2);
  EXPECT_FALSE(fs::exists(out));
  const RunResult help = Run({"teach-in", "--help"});
  EXPECT_EQ(help.exit_code, 0);
  for (const char* o : {"--profile", "--measured", "--out-profile", "--k", "--window", "--json"}) {
    EXPECT_NE(help.out.find(o), std::string::npos) << o;
  }
}

}  // namespace
}  // namespace epsqc
