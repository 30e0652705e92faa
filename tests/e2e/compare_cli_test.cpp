/// `epsqc compare` as a user runs it: the real binary (EPSQC_BINARY) on synthetic station files
/// (tests/support/lab_util.hpp), its --json output, its one-line input errors (exit 2), and its
/// HTML report opened in a real headless browser (Debian chromium), which must draw every chart
/// without a script error.

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <regex>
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

class CompareCliTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = fs::temp_directory_path() /
           ("epsqc_compare_cli_" + std::to_string(::getpid()) + "_" + info->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    const Profile profile = LoadProfile(kProfile);
    files_ = testing::WriteMeasurements(testing::SyntheticUnit(profile, profile.model, 21), dir_);
  }
  void TearDown() override {
    std::error_code ignored;
    fs::remove_all(dir_, ignored);
  }
  RunResult Compare(std::vector<std::string> args) {
    args.insert(args.begin(), "compare");
    return RunProgram(dir_, EPSQC_BINARY, args);
  }
  // Expects exit 2 and exactly one non-empty line on stderr containing every fragment.
  static void ExpectInputError(const RunResult& r, const std::vector<std::string>& fragments) {
    testing::ExpectOneLineError(r, 2, fragments);
  }
  // A copy of file `k` with `from` replaced by `to` in its text.
  std::string Edited(std::size_t k, const std::string& from, const std::string& to,
                     const std::string& name) {
    std::string text = ReadFile(files_[k]);
    const std::size_t at = text.find(from);
    EXPECT_NE(at, std::string::npos) << from;
    if (at != std::string::npos) text.replace(at, from.size(), to);
    const fs::path path = dir_ / name;
    std::ofstream(path, std::ios::binary) << text;
    return path.string();
  }

  fs::path dir_;
  std::vector<std::string> files_;  // pulse, chirp
};

TEST_F(CompareCliTest, JsonOnACleanUnit) {
  const RunResult r =
      Compare({"--profile", kProfile, "--measured", files_[0], "--measured", files_[1], "--json"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(r.err.empty()) << r.err;
  const json j = json::parse(r.out);
  EXPECT_EQ(j["schema"], "epsqc.compare/1");
  ASSERT_EQ(j["traces"].size(), 2u);
  EXPECT_EQ(j["traces"][0]["test"], "pulse");
  EXPECT_EQ(j["traces"][1]["test"], "chirp");
  for (const char* c : {"T_tb", "theta_sw"}) {
    EXPECT_NEAR(j["pooled"][c]["ratio"].get<double>(), 1.0, 0.1) << c;
    EXPECT_GT(j["traces"][1]["channels"][c]["whiteness"]["p_value"].get<double>(), 1e-3) << c;
  }
  EXPECT_NEAR(j["traces"][1]["channels"]["T_tb"]["chirp"]["delay"].get<double>(), 0.0, 2e-4);
}

TEST_F(CompareCliTest, TextTableWithoutJson) {
  const RunResult r = Compare({"--profile", kProfile, "--measured", files_[0]});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("rms/noise"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("T_tb"), std::string::npos);
  EXPECT_FALSE(json::accept(r.out));
}

TEST_F(CompareCliTest, InputErrorsExitTwoWithOneLine) {
  ExpectInputError(Compare({"--profile", kProfile, "--measured", (dir_ / "nope.csv").string()}),
                   {"nope.csv"});
  ExpectInputError(Compare({"--profile", kProfile, "--measured",
                            Edited(0, "# test: pulse", "# test: ramp", "ramp.csv")}),
                   {"ramp.csv", "'ramp' is not in profile"});
  // A pulse recording claimed to be the chirp: T_in does not follow the chirp.
  ExpectInputError(Compare({"--profile", kProfile, "--measured",
                            Edited(0, "# test: pulse", "# test: chirp", "wrong.csv")}),
                   {"wrong.csv", "T_in does not follow"});
  ExpectInputError(Compare({"--profile", kProfile, "--measured",
                            Edited(0, "theta_sw[rad]", "theta_pg[rad]", "nochannel.csv")}),
                   {"nochannel.csv", "theta_sw"});
  ExpectInputError(Compare({"--profile", (dir_ / "none.json").string(), "--measured", files_[0]}),
                   {"none.json"});
  // Too few samples: only the header and the first 50 rows.
  std::istringstream in(ReadFile(files_[0]));
  std::string line, text;
  for (int k = 0; k < 60 && std::getline(in, line); ++k) text += line + "\n";
  std::ofstream(dir_ / "short.csv") << text;
  ExpectInputError(Compare({"--profile", kProfile, "--measured", (dir_ / "short.csv").string()}),
                   {"short.csv", "too few samples"});
  const RunResult usage = Compare({"--profile", kProfile});
  EXPECT_EQ(usage.exit_code, 2);
}

TEST_F(CompareCliTest, HtmlReportRendersInAHeadlessBrowser) {
  const fs::path html = dir_ / "report.html";
  const RunResult r = Compare({"--profile", kProfile, "--measured", files_[0], "--measured",
                               files_[1], "--html", html.string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::string page = ReadFile(html);
  ASSERT_FALSE(page.empty());
  EXPECT_LT(page.size(), 5u << 20) << "report larger than 5 MB";
  // Self-contained: no external script, stylesheet or image.
  EXPECT_FALSE(std::regex_search(page, std::regex(R"((src|href)\s*=\s*["']?(https?:)?//)")));
  EXPECT_NE(page.find("<script type=\"application/json\" id=\"chart-data\">"), std::string::npos);
  std::size_t charts = 0;
  for (std::size_t at = 0; (at = page.find("<div class=\"chart\"", at)) != std::string::npos;
       ++at) {
    ++charts;
  }
  // Per trace and channel: overlay, residual, 2 velocity plots, orders, autocorrelation and
  // cross-correlation (+2 chirp plots on the chirp), and one loop per trace.
  EXPECT_EQ(charts, 2u * 7 + 2u * 9 + 2);

  bool installed = false;
  std::string error;
  const std::string dom = testing::RenderedDom(dir_, html, &installed, &error);
  if (!installed) FAIL() << testing::kNoChromium;
  ASSERT_TRUE(error.empty()) << error;
  std::smatch body;
  ASSERT_TRUE(std::regex_search(dom, body, std::regex("<body[^>]*>"))) << dom.substr(0, 500);
  EXPECT_EQ(body.str().find("data-error"), std::string::npos) << body.str();
  EXPECT_NE(body.str().find("data-rendered=\"" + std::to_string(charts) + "\""), std::string::npos)
      << body.str();
  std::size_t uplots = 0, canvases = 0;
  for (std::size_t at = 0; (at = dom.find("class=\"uplot", at)) != std::string::npos; ++at)
    ++uplots;
  for (std::size_t at = 0; (at = dom.find("<canvas", at)) != std::string::npos; ++at) ++canvases;
  EXPECT_EQ(uplots, charts);
  EXPECT_EQ(canvases, charts);
}

}  // namespace
}  // namespace epsqc
