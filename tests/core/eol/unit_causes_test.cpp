/// The probable causes of a unit over all its traces (FindUnitCauses): one search over the pulse
/// and the chirp together, on synthetic units with station noise.

#include "core/eol/unit_causes.hpp"

#include <gtest/gtest.h>

#include <stdexcept>

#include "core/common/error.hpp"
#include "tests/support/lab_util.hpp"
#include "tests/support/test_util.hpp"

namespace epsqc {
namespace {

using testing::PaperProfile;
using testing::SyntheticMeasurement;

// The benchmark of `test` of the paper profile on the 1 kHz grid of a synthetic trace (shared).
std::shared_ptr<const Benchmark> Prepared(const std::string& test) {
  static const std::shared_ptr<const Benchmark> pulse = [] {
    const TestSpec& spec = PaperProfile().Test("pulse");
    return PrepareBenchmark(PaperProfile(), "pulse",
                            SampleTimes(spec.excitation.duration(), spec.sample_rate), "test");
  }();
  static const std::shared_ptr<const Benchmark> chirp = [] {
    const TestSpec& spec = PaperProfile().Test("chirp");
    return PrepareBenchmark(PaperProfile(), "chirp",
                            SampleTimes(spec.excitation.duration(), spec.sample_rate), "test");
  }();
  return test == "pulse" ? pulse : chirp;
}

UnitTestTrace Traced(const Measurement& m) { return {m.trace, Prepared(m.test), m.source}; }

// The tests of `truth` named, each a synthetic trace (seeds seed, seed + 1, ...).
std::vector<UnitTestTrace> Unit(const Model& truth, std::uint64_t seed,
                                const std::vector<std::string>& tests = {"pulse", "chirp"}) {
  std::vector<UnitTestTrace> out;
  for (const std::string& test : tests) {
    out.push_back(Traced(SyntheticMeasurement(PaperProfile(), truth, test, seed++)));
  }
  return out;
}

// A guard no loaded test machine reaches: the answer is the work bound's.
UnitCauseOptions Options(int threads = 1) {
  UnitCauseOptions o;
  o.threads = threads;
  o.guard_seconds = 600;
  return o;
}

TEST(UnitCausesTest, AGoodUnitHasNoneOverItsPulseAndChirp) {
  const UnitCauses c = FindUnitCauses(PaperProfile(), Unit(PaperProfile().model, 301), Options());
  EXPECT_TRUE(c.causes.empty()) << UnitCausesToJson(c).dump(2);
  EXPECT_FALSE(c.search.partial);
  EXPECT_EQ(c.tests, (std::vector<std::string>{"pulse", "chirp"}));
  EXPECT_TRUE(c.skipped.empty());
  const nlohmann::json j = UnitCausesToJson(c);
  EXPECT_EQ(j.at("probable_causes"), nlohmann::json::array());
  EXPECT_EQ(j.at("probable_cause_search").at("tests"), nlohmann::json({"pulse", "chirp"}));
  EXPECT_EQ(j.at("probable_cause_search").at("partial"), false);
  EXPECT_LE(j.at("probable_cause_search").at("evaluations").get<int>(),
            j.at("probable_cause_search").at("max_evaluations").get<int>());
  EXPECT_EQ(c.message.rfind("no probable cause over pulse and chirp", 0), 0u) << c.message;
}

// A trace whose T_in does not follow its test's excitation says nothing about the unit: it is
// left out, and said so; a missing benchmark or one of another test is the caller's mistake.
TEST(UnitCausesTest, AnInvalidTraceIsSkippedAndAWrongBenchmarkRefused) {
  std::vector<UnitTestTrace> unit = Unit(PaperProfile().model, 311);
  UnitTestTrace wrong = unit[0];
  std::vector<double> T_in = wrong.measured.channel("T_in");
  for (double& v : T_in) v = 0.05;
  wrong.measured.set_channel("T_in", T_in);
  const UnitCauses c = FindUnitCauses(PaperProfile(), {wrong, unit[1]}, Options());
  ASSERT_EQ(c.skipped.size(), 1u);
  EXPECT_EQ(c.skipped[0].test, "pulse");
  EXPECT_EQ(c.skipped[0].reason, "input_mismatch");
  EXPECT_EQ(c.tests, std::vector<std::string>{"chirp"});
  EXPECT_EQ(UnitCausesToJson(c).at("skipped").size(), 1u);

  UnitTestTrace no_bench = unit[0];
  no_bench.benchmark = nullptr;
  EXPECT_THROW(FindUnitCauses(PaperProfile(), {no_bench}, Options()), std::invalid_argument);
  UnitTestTrace other = unit[0];
  other.benchmark = Prepared("chirp");
  EXPECT_THROW(FindUnitCauses(PaperProfile(), {other}, Options()), std::invalid_argument);
  UnitTestTrace untested = unit[0];
  untested.measured.set_meta("test", "");
  EXPECT_THROW(FindUnitCauses(PaperProfile(), {untested}, Options()), InputError);
}

}  // namespace
}  // namespace epsqc
