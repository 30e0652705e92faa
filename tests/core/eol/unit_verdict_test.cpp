// The unit verdict (core/eol/unit_verdict.hpp): one definition over a unit's test plan.
#include "core/eol/unit_verdict.hpp"

#include <gtest/gtest.h>

#include "core/common/error.hpp"
#include "core/model/profile.hpp"

namespace epsqc {
namespace {

const std::vector<std::string> kPlan = {"pulse", "chirp"};

std::vector<UnitResultRef> Results(
    std::initializer_list<std::pair<const char*, Verdict>> results) {
  std::vector<UnitResultRef> out;
  std::int64_t index = 0;
  for (const auto& [test, verdict] : results) out.push_back({test, verdict, ++index});
  return out;
}

constexpr Verdict P = Verdict::kPass, F = Verdict::kFail, I = Verdict::kInvalid;

TEST(UnitVerdict, PassesOnlyWhenTheLastResultOfEveryRequiredTestPassed) {
  const UnitJudgement j = JudgeUnit(kPlan, Results({{"pulse", P}, {"chirp", P}}));
  EXPECT_EQ(j.verdict, UnitVerdict::kPass);
  EXPECT_TRUE(j.first_pass);
  EXPECT_FALSE(j.retested);
  EXPECT_FALSE(j.deciding_test);
  ASSERT_EQ(j.tests.size(), 2u);
  EXPECT_EQ(j.tests[0].test, "pulse");  // plan order
  EXPECT_EQ(j.tests[1].test, "chirp");
}

TEST(UnitVerdict, AFailedPulseIsNotUndoneByAPassedChirp) {
  // The defect of issue 28: the last result of the unit passed, the unit did not.
  const UnitJudgement j = JudgeUnit(kPlan, Results({{"pulse", F}, {"chirp", P}}));
  EXPECT_EQ(j.verdict, UnitVerdict::kFail);
  EXPECT_EQ(j.deciding_test, "pulse");
  EXPECT_FALSE(j.first_pass);
  EXPECT_FALSE(j.retested);  // two tests once each: no retest
}

TEST(UnitVerdict, ARetestOfTheFailedTestDecidesAndIsCountedAsARetest) {
  const UnitJudgement j =
      JudgeUnit(kPlan, Results({{"pulse", F}, {"chirp", P}, {"pulse", P}}));
  EXPECT_EQ(j.verdict, UnitVerdict::kPass);
  EXPECT_FALSE(j.first_pass);  // the pulse failed at its first attempt
  EXPECT_TRUE(j.retested);
  EXPECT_EQ(j.retest_results, 1);
  EXPECT_EQ(j.Test("pulse")->attempts, 2);
  EXPECT_EQ(j.Test("pulse")->first_index, 1);
  EXPECT_EQ(j.Test("pulse")->last_index, 3);
}

TEST(UnitVerdict, FailOutranksInvalidWhichOutranksIncomplete) {
  EXPECT_EQ(JudgeUnit(kPlan, Results({{"pulse", I}, {"chirp", F}})).verdict, UnitVerdict::kFail);
  const UnitJudgement invalid = JudgeUnit(kPlan, Results({{"pulse", I}}));
  EXPECT_EQ(invalid.verdict, UnitVerdict::kInvalid);
  EXPECT_EQ(invalid.deciding_test, "pulse");
  EXPECT_EQ(invalid.missing, std::vector<std::string>{"chirp"});
  const UnitJudgement incomplete = JudgeUnit(kPlan, Results({{"pulse", P}}));
  EXPECT_EQ(incomplete.verdict, UnitVerdict::kIncomplete);
  EXPECT_EQ(incomplete.missing, std::vector<std::string>{"chirp"});
  EXPECT_FALSE(incomplete.first_pass);
  EXPECT_EQ(JudgeUnit(kPlan, {}).verdict, UnitVerdict::kIncomplete);
}

TEST(UnitVerdict, ATestOutsideThePlanDecidesNothing) {
  const UnitJudgement j =
      JudgeUnit({"pulse"}, Results({{"chirp", F}, {"pulse", P}, {"chirp", F}}));
  EXPECT_EQ(j.verdict, UnitVerdict::kPass);
  EXPECT_TRUE(j.first_pass);
  EXPECT_TRUE(j.retested);  // the chirp ran twice: a retest, though not a required test
  ASSERT_NE(j.Test("chirp"), nullptr);
  EXPECT_FALSE(j.Test("chirp")->required);
}

TEST(UnitVerdict, PassedFirstAndFailedOnARetestIsFailedButFirstPass) {
  // Literally the definition: every required test's first result passed.
  const UnitJudgement j = JudgeUnit(kPlan, Results({{"pulse", P}, {"chirp", P}, {"chirp", F}}));
  EXPECT_EQ(j.verdict, UnitVerdict::kFail);
  EXPECT_EQ(j.deciding_test, "chirp");
  EXPECT_TRUE(j.first_pass);
}

TEST(UnitVerdict, NamesRoundTrip) {
  for (UnitVerdict v : {UnitVerdict::kPass, UnitVerdict::kFail, UnitVerdict::kInvalid,
                        UnitVerdict::kIncomplete}) {
    EXPECT_EQ(ParseUnitVerdict(UnitVerdictName(v)), v);
  }
  EXPECT_FALSE(ParseUnitVerdict("not_passed"));
}

// The profile declares its plan; absent, every test by name.
TEST(TestPlan, IsParsedCheckedAndDefaultsToEveryTest) {
  nlohmann::json doc = {
      {"name", "p"},
      {"model", nlohmann::json::object()},
      {"tests",
       {{"pulse", {{"excitation", {{"type", "pulse"}, {"amplitude", 0.1}, {"t_on", 0.1},
                                   {"width", 0.5}, {"duration", 2.0}}}}},
        {"chirp", {{"excitation", {{"type", "pulse"}, {"amplitude", 0.1}, {"t_on", 0.1},
                                   {"width", 0.5}, {"duration", 2.0}}}}}}}};
  EXPECT_EQ(ParseProfile(doc, "p.json").test_plan, (std::vector<std::string>{"chirp", "pulse"}));
  EXPECT_FALSE(ProfileToJson(ParseProfile(doc, "p.json")).contains("test_plan"));
  doc["test_plan"] = {"pulse", "chirp"};
  const Profile p = ParseProfile(doc, "p.json");
  EXPECT_EQ(p.test_plan, (std::vector<std::string>{"pulse", "chirp"}));
  EXPECT_EQ(ProfileToJson(p)["test_plan"], doc["test_plan"]);
  EXPECT_FALSE(p.extra.contains("test_plan"));
  for (const nlohmann::json& bad : {nlohmann::json::array(), nlohmann::json{"pulse", "pulse"},
                                    nlohmann::json{"pulse", "sine"}, nlohmann::json("pulse"),
                                    nlohmann::json{1}}) {
    doc["test_plan"] = bad;
    try {
      ParseProfile(doc, "p.json");
      ADD_FAILURE() << "accepted test_plan " << bad.dump();
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find("test_plan"), std::string::npos) << e.what();
    }
  }
}

}  // namespace
}  // namespace epsqc
