/// Teach-in: bands derived from 10 noisy known-good units with small unit-to-unit variation
/// (worm friction F_C and pinion inertia J_pg within +-3 %) pass 10 held-out good units and
/// still fail the defects the shipped bands catch; bad teach-in input is an InputError naming
/// the unit.

#include "core/eol/teach_in.hpp"

#include <gtest/gtest.h>

#include <iostream>
#include <numbers>
#include <random>

#include "core/common/error.hpp"
#include "core/eol/check.hpp"
#include "tests/support/lab_util.hpp"
#include "tests/support/test_util.hpp"

namespace epsqc {
namespace {

using testing::HasViolation;
using testing::PaperProfile;
using testing::SyntheticMeasurement;

// A good unit: the paper model with F_C and J_pg drawn uniformly within +-3 % of nominal.
// (J_pg, not the motor's J_em: on the isolated bench the motor stays at rest, so J_em is
// invisible; it serves below as the parameter no trace identifies.)
Measurement GoodUnit(std::uint64_t seed) {
  const Profile& profile = PaperProfile();
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> spread(0.97, 1.03);
  Model unit = profile.model;
  for (const char* name : {"lugre_worm.F_C", "J_pg"}) {
    const std::size_t i = unit.ParameterIndex(name);
    unit.SetParameter(i, unit.nominal()[i] * spread(rng));
  }
  return SyntheticMeasurement(profile, unit, "pulse", seed);
}

std::vector<Trace> Traces(std::uint64_t first, int count) {
  std::vector<Trace> out;
  for (int u = 0; u < count; ++u) out.push_back(GoodUnit(first + u).trace);
  return out;
}

class TeachInTest : public ::testing::Test {
 protected:
  // Taught once for the suite: 10 good units, seeds 300..309.
  static void SetUpTestSuite() {
    taught_ = new TeachInResult(TeachIn(PaperProfile(), "pulse", Traces(300, 10), {}, "good"));
    profile_ = new Profile(PaperProfile());
    profile_->tests.at("pulse").bands = taught_->bands;
  }
  static void TearDownTestSuite() {
    delete taught_;
    delete profile_;
  }
  static const TaughtLimit* Limit(const std::string& item) {
    for (const TaughtLimit& l : taught_->limits) {
      if (l.item == item) return &l;
    }
    return nullptr;
  }
  static CheckResult Check(const Measurement& m) {
    static const std::shared_ptr<const Benchmark> bench =
        PrepareBenchmark(*profile_, "pulse", m.trace.channel("t"), "taught");
    return CheckUnit(*profile_, m.trace, *bench, m.source);
  }
  static TeachInResult* taught_;
  static Profile* profile_;
};
TeachInResult* TeachInTest::taught_ = nullptr;
Profile* TeachInTest::profile_ = nullptr;

TEST_F(TeachInTest, BandsHaveEveryItemInTheShapeTheCheckReads) {
  EXPECT_EQ(taught_->units, 10u);
  CheckBandsAgainstModel(*profile_, "pulse", "taught");
  // What a profile file holds reads back as the same bands.
  const TestBands bands = ParseBands(nlohmann::json(taught_->bands), "taught", "tests.pulse.bands");
  EXPECT_EQ(nlohmann::json(bands), nlohmann::json(taught_->bands));
  ASSERT_EQ(bands.envelope.size(), 2u);  // T_tb and theta_sw, the compared channels
  for (const EnvelopeBand& e : bands.envelope) {
    ASSERT_EQ(e.windows.size(), 21u) << e.channel;  // [0, 0.1) ... [2.0, 2.1): t = 2 s included
    EXPECT_EQ(e.rel, 0.0);
    const double minimum = e.channel == "T_tb" ? 0.01 : 0.001;
    for (const EnvelopeWindow& w : e.windows) {
      EXPECT_GE(w.abs, minimum) << e.channel;
      EXPECT_EQ(w.rel, 0.0);
      EXPECT_LE(w.abs, e.abs);
    }
  }
  for (const char* kind : {"rms", "max", "lag"}) {
    EXPECT_EQ(bands.limits.at(kind).size(), 2u) << kind;
  }
  ASSERT_TRUE(bands.theta_sw_final && bands.T_tb_peak);
  ASSERT_EQ(bands.parameters.size(), 1u);
  const ParameterBand& fc = bands.parameters[0];
  EXPECT_EQ(fc.name, "lugre_worm.F_C");
  EXPECT_LT(fc.lower, 0.97);
  EXPECT_GT(fc.upper, 1.03);
  // At least +-10 % of nominal, and centred on the units' mean.
  EXPECT_GE(fc.upper - fc.lower, 0.2 - 1e-12);
  const TaughtLimit* l = Limit("parameters.lugre_worm.F_C");
  ASSERT_NE(l, nullptr);
  EXPECT_NEAR(l->mean, 1.0, 0.02);
  EXPECT_GT(l->sigma, 0.0);
  EXPECT_NEAR(0.5 * (fc.lower + fc.upper), l->mean, 1e-12);
  EXPECT_EQ(l->minimum_governed, 4 * l->sigma < 0.1);
  // The summary has one item per band item.
  EXPECT_EQ(taught_->limits.size(), 2u * 21 + 3 * 2 + 2 + 1);
  for (const TaughtLimit& item : taught_->limits) {
    EXPECT_GE(item.sigma, 0.0) << item.item;
    EXPECT_TRUE(std::isfinite(item.upper)) << item.item;
  }
  EXPECT_TRUE(TeachInToJson(*taught_).at("bands").is_object());
  EXPECT_NE(TeachInText(*taught_).find("metrics.rms.T_tb"), std::string::npos);
}

TEST_F(TeachInTest, TaughtBandsPassTenHeldOutGoodUnits) {
  for (std::uint64_t seed = 400; seed < 410; ++seed) {
    const CheckResult r = Check(GoodUnit(seed));
    EXPECT_EQ(r.verdict, Verdict::kPass) << "seed " << seed << "\n" << CheckResultText(r);
  }
}

TEST_F(TeachInTest, TaughtBandsFailTheDefectsOfTheShippedBands) {
  const Model& nominal = PaperProfile().model;
  const Model rack =
      testing::WithEffect(nominal, {{"type", "rack_coulomb"}, {"params", {{"F", 40.0}}}});
  const Model backlash = testing::WithEffect(
      nominal, {{"type", "rack_backlash"}, {"params", {{"b", 0.5 * std::numbers::pi / 180}}}});
  Model friction = nominal;
  friction.SetParameter(friction.ParameterIndex("lugre_worm.F_S"), 3.0);
  friction.SetParameter(friction.ParameterIndex("lugre_worm.F_C"), 2.0);

  const CheckResult r_rack = Check(SyntheticMeasurement(PaperProfile(), rack, "pulse", 501));
  EXPECT_EQ(r_rack.verdict, Verdict::kFail);
  EXPECT_TRUE(HasViolation(r_rack, ViolationKind::kEnvelope, "theta_sw"))
      << CheckResultText(r_rack);

  const CheckResult r_back = Check(SyntheticMeasurement(PaperProfile(), backlash, "pulse", 502));
  EXPECT_EQ(r_back.verdict, Verdict::kFail);
  EXPECT_TRUE(HasViolation(r_back, ViolationKind::kMetric, "rms.T_tb")) << CheckResultText(r_back);

  const CheckResult r_fc = Check(SyntheticMeasurement(PaperProfile(), friction, "pulse", 503));
  EXPECT_EQ(r_fc.verdict, Verdict::kFail);
  ASSERT_TRUE(HasViolation(r_fc, ViolationKind::kParameter, "lugre_worm.F_C"))
      << CheckResultText(r_fc);
  EXPECT_EQ(r_fc.metrics.at("parameters").at("lugre_worm.F_C").at("method"), "fit");
}

TEST(TeachInErrorTest, FewerThanFiveUnitsAreAnInputError) {
  try {
    TeachIn(PaperProfile(), "pulse", Traces(300, 4), {}, "good");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("at least 5"), std::string::npos) << e.what();
  }
}

TEST(TeachInErrorTest, AUnitOfAnotherTestOrInputIsNamed) {
  std::vector<Trace> good = Traces(300, 5);
  good[2] = SyntheticMeasurement(PaperProfile(), PaperProfile().model, "chirp", 310).trace;
  try {
    TeachIn(PaperProfile(), "pulse", good, {}, "good");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("unit 3 (serial SYN-310)"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("chirp"), std::string::npos) << e.what();
  }
  // A station that applied half the torque.
  good = Traces(300, 6);
  for (double& v : good[4].channel("T_in")) v *= 0.5;
  try {
    TeachIn(PaperProfile(), "pulse", good, {}, "good");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("unit 5"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("T_in"), std::string::npos) << e.what();
  }
  // Per-file sources name the file.
  good = Traces(300, 5);
  good[1].channel("t")[100] += 1e-4;
  const std::vector<std::string> files = {"a.csv", "b.csv", "c.csv", "d.csv", "e.csv"};
  try {
    TeachIn(PaperProfile(), "pulse", good, files, {});
    FAIL();
  } catch (const InputError& e) {
    EXPECT_EQ(e.source(), "b.csv") << e.what();
  }
}

TEST(TeachInErrorTest, AParameterNoTraceIdentifiesIsAnInputError) {
  TeachInOptions options;
  options.parameters = {"J_em"};  // the motor rests on the isolated bench
  try {
    TeachIn(PaperProfile(), "pulse", Traces(300, 5), options, "good");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("J_em"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("unit 1"), std::string::npos) << e.what();
  }
  options.parameters = {"no_such.p"};
  EXPECT_THROW(TeachIn(PaperProfile(), "pulse", Traces(300, 5), options, "good"), InputError);
  options = {};
  options.k = 0;
  EXPECT_THROW(TeachIn(PaperProfile(), "pulse", Traces(300, 5), options, "good"), InputError);
  options = {};
  options.window = 1e-4;  // shorter than the 1 ms sample interval: windows without samples
  EXPECT_THROW(TeachIn(PaperProfile(), "pulse", Traces(300, 5), options, "good"), InputError);
}

// How often a good unit of the same population fails bands taught from 10 units with k = 4:
// 20 teach sets x 40 held-out units (~10 s, so not in the default run). Measured: 9 of 800
// (1.1 %), from the rms and max items, whose spread 10 units estimate poorly; with 20 units or
// k = 5, 0.25 %. Run with --gtest_also_run_disabled_tests --gtest_filter='*FalseReject*'.
TEST(TeachInStatisticsTest, DISABLED_FalseRejectRateOfTenUnitsAtFourSigma) {
  int rejected = 0, checked = 0;
  for (std::uint64_t set = 1; set <= 20; ++set) {
    const TeachInResult r = TeachIn(PaperProfile(), "pulse", Traces(1000 * set, 10), {}, "mc");
    Profile profile = PaperProfile();
    profile.tests.at("pulse").bands = r.bands;
    const Measurement first = GoodUnit(1000 * set + 500);
    const auto bench = PrepareBenchmark(profile, "pulse", first.trace.channel("t"), "mc");
    for (std::uint64_t h = 0; h < 40; ++h) {
      const Measurement m = GoodUnit(1000 * set + 500 + h);
      const CheckResult c = CheckUnit(profile, m.trace, *bench, m.source);
      ++checked;
      if (c.verdict == Verdict::kPass) continue;
      ++rejected;
      for (const Violation& v : c.violations) std::cout << "  " << v.message << "\n";
    }
  }
  std::cout << rejected << " of " << checked << " good units rejected\n";
  EXPECT_LE(rejected, checked / 50);  // 2 %
}

}  // namespace
}  // namespace epsqc
