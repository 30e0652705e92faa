/// The EOL verdict (`epsqc check`) with the shipped profile's bands: the paper model plus sensor
/// noise passes; units with a clear defect fail with violations that say what is wrong; a
/// station that applied the wrong excitation gets "invalid", not "fail".

#include "core/check.hpp"

#include <gtest/gtest.h>

#include "core/error.hpp"
#include "tests/lab_util.hpp"
#include "tests/test_util.hpp"

namespace epsqc {
namespace {

using testing::PaperProfile;
using testing::SyntheticMeasurement;

bool HasViolation(const CheckResult& r, const std::string& kind, const std::string& name) {
  for (const Violation& v : r.violations) {
    if (v.kind == kind && v.name == name) return true;
  }
  return false;
}

TEST(CheckTest, ThePaperModelWithSensorNoisePassesBothTests) {
  const Profile& profile = PaperProfile();
  for (std::uint64_t seed : {71u, 72u, 73u}) {
    for (const char* test : {"pulse", "chirp"}) {
      const Measurement m = SyntheticMeasurement(profile, profile.model, test, seed);
      const CheckResult r = CheckUnit(profile, m.trace, m.source);
      EXPECT_EQ(r.verdict, "pass") << test << " seed " << seed << "\n" << CheckResultText(r);
      EXPECT_TRUE(r.violations.empty());
      EXPECT_TRUE(r.metrics.contains("rms"));
    }
  }
}

TEST(CheckTest, RackFrictionOf40NFailsWithEnvelopeAndTimeRange) {
  const Profile& profile = PaperProfile();
  const Model unit =
      testing::WithEffect(profile.model, {{"type", "rack_coulomb"}, {"params", {{"F", 40.0}}}});
  for (const char* test : {"pulse", "chirp"}) {
    const Measurement m = SyntheticMeasurement(profile, unit, test, 74);
    const CheckResult r = CheckUnit(profile, m.trace, m.source);
    EXPECT_EQ(r.verdict, "fail") << test;
    ASSERT_TRUE(HasViolation(r, "envelope", "theta_sw")) << CheckResultText(r);
    for (const Violation& v : r.violations) {
      EXPECT_LE(v.t_from, v.t_to);
      EXPECT_FALSE(v.message.empty());
      if (v.kind == "envelope") {
        EXPECT_GT(v.value, v.limit);
      }
    }
  }
}

TEST(CheckTest, BacklashOfHalfADegreeFails) {
  const Profile& profile = PaperProfile();
  const Model unit = testing::WithEffect(
      profile.model,
      {{"type", "rack_backlash"}, {"params", {{"b", 0.5 * 3.141592653589793 / 180}}}});
  for (const char* test : {"pulse", "chirp"}) {
    const Measurement m = SyntheticMeasurement(profile, unit, test, 75);
    const CheckResult r = CheckUnit(profile, m.trace, m.source);
    EXPECT_EQ(r.verdict, "fail") << test;
    EXPECT_TRUE(HasViolation(r, "metric", "rms.T_tb")) << CheckResultText(r);
  }
}

TEST(CheckTest, DoubleWormFrictionIsNamedInPhysicalTerms) {
  const Profile& profile = PaperProfile();
  Model unit = profile.model;
  unit.SetParameter(unit.ParameterIndex("lugre_worm.F_S"), 3.0);
  unit.SetParameter(unit.ParameterIndex("lugre_worm.F_C"), 2.0);
  const Measurement m = SyntheticMeasurement(profile, unit, "pulse", 76);
  const CheckResult r = CheckUnit(profile, m.trace, m.source);
  EXPECT_EQ(r.verdict, "fail");
  ASSERT_TRUE(HasViolation(r, "parameter", "lugre_worm.F_C")) << CheckResultText(r);
  for (const Violation& v : r.violations) {
    if (v.kind != "parameter") continue;
    EXPECT_NEAR(v.value, 2.0, 0.2);
    EXPECT_DOUBLE_EQ(v.limit, 1.6);
    EXPECT_NE(v.message.find("nominal"), std::string::npos) << v.message;
  }
}

TEST(CheckTest, TheWrongExcitationIsInvalidNotAFailure) {
  const Profile& profile = PaperProfile();
  Measurement m = SyntheticMeasurement(profile, profile.model, "pulse", 77);
  m.trace.set_meta("test", "chirp");  // a pulse recording filed as the chirp
  const CheckResult r = CheckUnit(profile, m.trace, m.source);
  EXPECT_EQ(r.verdict, "invalid");
  EXPECT_EQ(r.reason, "input_mismatch");
  EXPECT_TRUE(r.violations.empty());
}

TEST(CheckTest, MalformedBandsAreInputErrorsNamingTheField) {
  Profile profile = PaperProfile();
  profile.tests.at("pulse").extra["bands"]["metrics"]["theta_sw_final"] = {0.4, 0.3};
  const Measurement m = SyntheticMeasurement(profile, profile.model, "pulse", 78);
  try {
    CheckUnit(profile, m.trace, "unit.csv");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("tests.pulse.bands.metrics.theta_sw_final"),
              std::string::npos)
        << e.what();
  }
  profile.tests.at("pulse").extra["bands"] = {{"envelope", {{"T_tb", 0.03}}}};
  EXPECT_THROW(CheckUnit(profile, m.trace, "unit.csv"), InputError);
}

}  // namespace
}  // namespace epsqc
