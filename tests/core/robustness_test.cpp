// Bad input never crashes and never escapes as anything but InputError: seeded random
// mutations of valid trace CSV and profile JSON text (the sanitizer build runs these too).

#include <gtest/gtest.h>

#include <fstream>
#include <random>
#include <sstream>

#include "core/common/bounded_json.hpp"
#include "core/common/error.hpp"
#include "core/eol/check.hpp"
#include "core/model/profile.hpp"
#include "core/trace/trace.hpp"
#include "tests/support/test_util.hpp"

namespace epsqc {
namespace {

std::string ReadFile(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// Applies 1-4 random edits: delete a span, duplicate a span, or insert a nasty token.
std::string Mutate(const std::string& text, std::mt19937& rng) {
  static const char* kTokens[] = {",",    "\n", "nan", "inf", "-",       "1e999", "#",
                                  "[",    "]",  "\"",  "{",   "}",       ":",     "0",
                                  "\r\n", " ",  "deg", "]]",  "\xc3\x28"};
  std::string out = text;
  const int edits = std::uniform_int_distribution<int>(1, 4)(rng);
  for (int e = 0; e < edits && !out.empty(); ++e) {
    const std::size_t at = std::uniform_int_distribution<std::size_t>(0, out.size() - 1)(rng);
    const std::size_t len = std::uniform_int_distribution<std::size_t>(1, 12)(rng);
    switch (std::uniform_int_distribution<int>(0, 2)(rng)) {
      case 0:
        out.erase(at, len);
        break;
      case 1:
        out.insert(at, out.substr(at, len));
        break;
      default:
        out.insert(at, kTokens[std::uniform_int_distribution<int>(0, 18)(rng)]);
        break;
    }
  }
  return out;
}

TEST(Robustness, MutatedTracesAreReadOrRejectedCleanly) {
  // A short valid trace: the first 40 lines of a reference file.
  std::istringstream full(ReadFile(testing::DataPath("reference/nominal_pulse_friction.csv")));
  std::string valid, line;
  for (int k = 0; k < 40 && std::getline(full, line); ++k) valid += line + "\n";
  ASSERT_NO_THROW(ParseTraceCsv(valid, "valid.csv"));
  std::mt19937 rng(20261214);
  int rejected = 0;
  for (int trial = 0; trial < 3000; ++trial) {
    const std::string text = Mutate(valid, rng);
    try {
      const Trace t = ParseTraceCsv(text, "mutated.csv");
      // Whatever was accepted is a consistent trace.
      for (const auto& c : t.columns) ASSERT_EQ(c.size(), t.num_samples());
      const auto& time = t.channel("t");
      for (std::size_t k = 1; k < time.size(); ++k) ASSERT_LT(time[k - 1], time[k]);
      for (const auto& c : t.columns) {
        for (double v : c) ASSERT_TRUE(std::isfinite(v));
      }
    } catch (const InputError& e) {
      ++rejected;
      const std::string what = e.what();
      ASSERT_EQ(what.find('\n'), std::string::npos) << what;
      ASSERT_EQ(what.rfind("mutated.csv: ", 0), 0u) << what;
    }
  }
  EXPECT_GT(rejected, 1000);  // the mutations are mostly harmful: the test exercises errors
}

TEST(Robustness, MutatedProfilesAreLoadedOrRejectedCleanly) {
  const std::string valid = ReadFile(testing::ProfilePath());
  const std::string path = ::testing::TempDir() + "/mutated_profile.json";
  std::mt19937 rng(42);
  int rejected = 0;
  for (int trial = 0; trial < 1500; ++trial) {
    {
      std::ofstream out(path);
      out << Mutate(valid, rng);
    }
    try {
      const Profile p = LoadProfile(path);
      // Whatever was accepted has a valid model: every parameter within its bounds.
      for (std::size_t k = 0; k < p.model.num_parameters(); ++k) {
        ASSERT_EQ(CheckParamValue(p.model.ParameterSpec(k), p.model.nominal()[k]), "");
      }
    } catch (const InputError& e) {
      ++rejected;
      const std::string what = e.what();
      ASSERT_EQ(what.find('\n'), std::string::npos) << what;
      ASSERT_EQ(what.rfind(path + ": ", 0), 0u) << what;
    }
  }
  EXPECT_GT(rejected, 500);
}

}  // namespace
}  // namespace epsqc

namespace epsqc {
namespace {

TEST(BoundedJson, DepthIsCheckedWhileParsingAndNamesTheField) {
  const std::string ok = "{\"a\": " + std::string(31, '[') + std::string(31, ']') + "}";
  EXPECT_NO_THROW(ParseBoundedJson(ok));  // 32 levels: the object and 31 arrays
  const std::string deep = "{\"a\": {\"b\": " + std::string(31, '[') + std::string(31, ']') + "}}";
  try {
    ParseBoundedJson(deep);
    ADD_FAILURE() << "33 levels were accepted";
  } catch (const JsonLimitError& e) {
    EXPECT_EQ(e.field(), "a.b");
    EXPECT_NE(std::string(e.what()).find("deeper than 32"), std::string::npos) << e.what();
  }
  // 10^6 levels (what crashed the daemon): refused at level 33, having built 32.
  const std::string bomb = std::string(1000000, '[') + std::string(1000000, ']');
  EXPECT_THROW(ParseBoundedJson(bomb), JsonLimitError);
  // A number no double holds is refused where it stands.
  try {
    ParseBoundedJson("{\"channels\": {\"T_in\": [1, 1e400]}}");
    ADD_FAILURE() << "1e400 was accepted";
  } catch (const JsonLimitError& e) {
    EXPECT_EQ(e.field(), "channels.T_in");
  }
  // Malformed text is still nlohmann's parse error, with its offset.
  EXPECT_THROW(ParseBoundedJson("{\"a\": [1, 2"), nlohmann::json::parse_error);
}

TEST(BoundedJson, ValuesAndStringsAreCounted) {
  JsonLimits limits;
  limits.max_values = 10;
  EXPECT_NO_THROW(ParseBoundedJson("{\"t\": [1, 2, 3, 4, 5, 6, 7, 8]}", limits));  // 10 values
  try {
    ParseBoundedJson("{\"t\": [1, 2, 3, 4, 5, 6, 7, 8, 9]}", limits);
    ADD_FAILURE() << "11 values were accepted";
  } catch (const JsonLimitError& e) {
    EXPECT_EQ(e.field(), "t");
  }
  limits = JsonLimits{};
  limits.max_string = 8;
  EXPECT_NO_THROW(ParseBoundedJson("{\"serial\": \"12345678\"}", limits));
  EXPECT_THROW(ParseBoundedJson("{\"serial\": \"123456789\"}", limits), JsonLimitError);
  EXPECT_THROW(ParseBoundedJson("{\"123456789\": 1}", limits), JsonLimitError);
}

TEST(TestGrid, OnlyTheTestsOwnGridIsAccepted) {
  const TestSpec& pulse = testing::PaperProfile().Test("pulse");  // 2 s at 1 kHz: 2001 samples
  auto grid = [](std::size_t n, double dt, double t0 = 0) {
    std::vector<double> t(n);
    for (std::size_t k = 0; k < n; ++k) t[k] = t0 + dt * k;
    return t;
  };
  EXPECT_NO_THROW(CheckTestGrid(pulse, grid(2001, 1e-3), "m"));
  EXPECT_NO_THROW(CheckTestGrid(pulse, grid(1001, 1e-3), "m"));     // a shorter trace
  EXPECT_NO_THROW(CheckTestGrid(pulse, grid(2001, 0.99e-3), "m"));  // a clock 1 % fast
  const auto refused = [&](const std::vector<double>& t, const std::string& words) {
    try {
      CheckTestGrid(pulse, t, "m");
      ADD_FAILURE() << "accepted: " << words;
    } catch (const GridMismatchError& e) {
      EXPECT_EQ(e.location(), "t");
      EXPECT_NE(std::string(e.what()).find(words), std::string::npos) << e.what();
    }
  };
  refused(grid(1, 1e-3), "at least 2");
  refused(grid(4001, 0.5e-3), "4001 samples");
  refused(grid(2001, 0.97e-3), "sampled at");
  refused(grid(1001, 1e-3, 1.5), "outside [0, 2] s");
  refused(grid(2001, 1e-9), "sampled at");
}

}  // namespace
}  // namespace epsqc
