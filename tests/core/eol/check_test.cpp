/// The EOL verdict (`epsqc check`) with the shipped profile's bands: the paper model plus sensor
/// noise passes; units with a clear defect fail with violations that say what is wrong; a
/// station that applied the wrong excitation gets "invalid", not "fail". A prepared benchmark
/// is shared by threads and gives the verdict of the one-call check; a good unit's parameters
/// come from the linear path, a defective one's from the fit; envelope windows.

#include "core/eol/check.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <regex>
#include <stdexcept>
#include <thread>

#include "core/common/error.hpp"
#include "tests/support/lab_util.hpp"
#include "tests/support/test_util.hpp"

namespace epsqc {
namespace {

using testing::HasViolation;
using testing::PaperProfile;
using testing::SyntheticMeasurement;

// The benchmark of `test` of `profile` on the grid of a synthetic trace.
std::shared_ptr<const Benchmark> Prepared(const Profile& profile, const std::string& test) {
  const TestSpec& spec = profile.Test(test);
  return PrepareBenchmark(profile, test, SampleTimes(spec.excitation.duration(), spec.sample_rate),
                          "test");
}

// A guard no loaded test machine reaches, so that the causes (and the JSON compared below) are
// those of the work bound alone; the line's guard is the default (CheckOptions).
CheckOptions Complete() {
  CheckOptions o;
  o.cause_budget_seconds = 600;
  return o;
}

// `profile` with the bands of its test `test` edited as JSON, parsed as a profile file is.
Profile WithBands(const Profile& profile, const std::string& test,
                  const std::function<void(nlohmann::json&)>& edit) {
  nlohmann::json j = ProfileToJson(profile);
  edit(j["tests"][test]["bands"]);
  return ParseProfile(j, "p.json");
}

const nlohmann::json& Parameter(const CheckResult& r, const std::string& name) {
  return r.metrics.at("parameters").at(name);
}

TEST(CheckTest, ThePaperModelWithSensorNoisePassesBothTestsOnTheLinearPath) {
  const Profile& profile = PaperProfile();
  for (const char* test : {"pulse", "chirp"}) {
    const auto bench = Prepared(profile, test);
    for (std::uint64_t seed : {71u, 72u, 73u}) {
      const Measurement m = SyntheticMeasurement(profile, profile.model, test, seed);
      const CheckResult r = CheckUnit(profile, m.trace, *bench, m.source);
      EXPECT_EQ(r.verdict, Verdict::kPass) << test << " seed " << seed << "\n"
                                           << CheckResultText(r);
      EXPECT_TRUE(r.violations.empty());
      EXPECT_TRUE(r.metrics.contains("rms"));
      const nlohmann::json& p = Parameter(r, "lugre_worm.F_C");
      EXPECT_EQ(p.at("method"), "linear") << p.dump();
      EXPECT_NEAR(p.at("value").get<double>(), 1.0, 0.05) << p.dump();
      EXPECT_DOUBLE_EQ(p.at("nominal").get<double>(), 1.0);
      EXPECT_GT(p.at("std_error").get<double>(), 0.0);
      EXPECT_LT(p.at("std_error").get<double>(), 0.05);
    }
  }
}

TEST(CheckTest, TenPercentMoreWormFrictionIsEstimatedByTheLinearPath) {
  const Profile& profile = PaperProfile();
  const Model unit = testing::WithParameter(profile.model, "lugre_worm.F_C", 1.1);
  for (const char* test : {"pulse", "chirp"}) {
    const auto bench = Prepared(profile, test);
    for (std::uint64_t seed : {91u, 92u}) {
      const Measurement m = SyntheticMeasurement(profile, unit, test, seed);
      const CheckResult r = CheckUnit(profile, m.trace, *bench, m.source);
      // (Not a verdict test: the shipped 1 mrad rms band on theta_sw already fails this unit.)
      const nlohmann::json& p = Parameter(r, "lugre_worm.F_C");
      EXPECT_EQ(p.at("method"), "linear") << test << " " << p.dump();
      // Within 3 % of the truth, and the truth within 4 standard errors of the estimate.
      EXPECT_NEAR(p.at("value").get<double>(), 1.1, 0.033) << test << " " << p.dump();
      EXPECT_LT(std::abs(p.at("value").get<double>() - 1.1),
                4 * p.at("std_error").get<double>() + 0.01)
          << test << " " << p.dump();
    }
  }
}

// The secant half-step: a quarter of the shipped band [0.6, 1.6] N, and its sensitivities are
// physical: more worm friction holds the wheel back, so theta_sw falls after the pulse.
TEST(CheckTest, PreparedBenchmarkHoldsTheResponseBandsAndSecantSensitivities) {
  const Profile& profile = PaperProfile();
  const auto bench = Prepared(profile, "pulse");
  EXPECT_EQ(bench->test, "pulse");
  EXPECT_EQ(bench->t.size(), 2001u);
  ASSERT_EQ(bench->parameters.size(), 1u);
  const BenchmarkParameter& p = bench->parameters[0];
  EXPECT_EQ(p.name, "lugre_worm.F_C");
  EXPECT_DOUBLE_EQ(p.step, 0.25);
  EXPECT_DOUBLE_EQ(p.lower, 0.6);
  EXPECT_DOUBLE_EQ(p.upper, 1.6);
  ASSERT_TRUE(p.sensitivity.contains("theta_sw"));
  ASSERT_TRUE(p.sensitivity.contains("T_tb"));
  EXPECT_LT(p.sensitivity.at("theta_sw").back(), 0.0);
  EXPECT_EQ(bench->bands.envelope.size(), 2u);
  EXPECT_TRUE(bench->bands.theta_sw_final.has_value());
}

TEST(CheckTest, PreparedAndOneCallChecksAgreeAndTheGridDecidesReuse) {
  const Profile& profile = PaperProfile();
  const auto bench = Prepared(profile, "pulse");
  const Model defect =
      testing::WithEffect(profile.model, {{"type", "rack_coulomb"}, {"params", {{"F", 40.0}}}});
  for (const Model* unit : {&profile.model, &defect}) {
    const Measurement m = SyntheticMeasurement(profile, *unit, "pulse", 93);
    EXPECT_TRUE(bench->MatchesGrid(m.trace.channel("t")));
    EXPECT_EQ(bench->grid_hash, SampleGridHash(m.trace.channel("t")));
    EXPECT_EQ(CheckResultToJson(CheckUnit(profile, m.trace, *bench, m.source, Complete())).dump(),
              CheckResultToJson(CheckUnit(profile, m.trace, m.source, Complete())).dump());
  }
  // Another grid (500 Hz) does not match, and checking on the wrong benchmark is refused.
  const std::vector<double> coarse = SampleTimes(2.0, 500.0);
  EXPECT_FALSE(bench->MatchesGrid(coarse));
  EXPECT_NE(bench->grid_hash, SampleGridHash(coarse));
  std::vector<double> shifted = bench->t;
  shifted[1000] += 1e-6;
  EXPECT_FALSE(bench->MatchesGrid(shifted));
  Trace other = SyntheticMeasurement(profile, profile.model, "pulse", 94).trace;
  other.channel("t")[1000] += 1e-6;
  EXPECT_THROW(CheckUnit(profile, other, *bench, "unit.csv"), std::invalid_argument);
  const Measurement chirp = SyntheticMeasurement(profile, profile.model, "chirp", 95);
  EXPECT_THROW(CheckUnit(profile, chirp.trace, *bench, chirp.source), std::invalid_argument);
}

// The daemon checks on many threads with one shared benchmark: the same verdicts as one thread.
TEST(CheckTest, OneBenchmarkServesManyThreadsAtOnce) {
  const Profile& profile = PaperProfile();
  const auto bench = Prepared(profile, "pulse");
  Model friction = profile.model;
  friction.SetParameter(friction.ParameterIndex("lugre_worm.F_S"), 3.0);
  friction.SetParameter(friction.ParameterIndex("lugre_worm.F_C"), 2.0);
  std::vector<Measurement> units;
  for (std::uint64_t seed = 0; seed < 6; ++seed) {
    units.push_back(
        SyntheticMeasurement(profile, seed == 2 ? friction : profile.model, "pulse", 100 + seed));
  }
  std::vector<std::string> serial, parallel(units.size());
  for (const Measurement& m : units) {
    serial.push_back(
        CheckResultToJson(CheckUnit(profile, m.trace, *bench, "x", Complete())).dump());
  }
  std::vector<std::thread> threads;
  for (int w = 0; w < 3; ++w) {
    threads.emplace_back([&, w] {
      for (std::size_t u = w; u < units.size(); u += 3) {
        parallel[u] =
            CheckResultToJson(CheckUnit(profile, units[u].trace, *bench, "x", Complete())).dump();
      }
    });
  }
  for (std::thread& t : threads) t.join();
  for (std::size_t u = 0; u < units.size(); ++u) {
    EXPECT_EQ(parallel[u], serial[u]) << "unit " << u;
  }
  EXPECT_NE(serial[2].find("\"fail\""), std::string::npos);
}

TEST(CheckTest, RackFrictionOf40NFailsWithEnvelopeAndTimeRange) {
  const Profile& profile = PaperProfile();
  const Model unit =
      testing::WithEffect(profile.model, {{"type", "rack_coulomb"}, {"params", {{"F", 40.0}}}});
  for (const char* test : {"pulse", "chirp"}) {
    const Measurement m = SyntheticMeasurement(profile, unit, test, 74);
    const CheckResult r = CheckUnit(profile, m.trace, m.source);
    EXPECT_EQ(r.verdict, Verdict::kFail) << test;
    ASSERT_TRUE(HasViolation(r, ViolationKind::kEnvelope, "theta_sw")) << CheckResultText(r);
    for (const Violation& v : r.violations) {
      EXPECT_LE(v.t_from, v.t_to);
      EXPECT_FALSE(v.message.empty());
      if (v.kind == ViolationKind::kEnvelope) {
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
    EXPECT_EQ(r.verdict, Verdict::kFail) << test;
    EXPECT_TRUE(HasViolation(r, ViolationKind::kMetric, "rms.T_tb")) << CheckResultText(r);
  }
}

TEST(CheckTest, DoubleWormFrictionIsNamedInPhysicalTerms) {
  const Profile& profile = PaperProfile();
  Model unit = profile.model;
  unit.SetParameter(unit.ParameterIndex("lugre_worm.F_S"), 3.0);
  unit.SetParameter(unit.ParameterIndex("lugre_worm.F_C"), 2.0);
  const Measurement m = SyntheticMeasurement(profile, unit, "pulse", 76);
  const CheckResult r = CheckUnit(profile, m.trace, m.source);
  EXPECT_EQ(r.verdict, Verdict::kFail);
  ASSERT_TRUE(HasViolation(r, ViolationKind::kParameter, "lugre_worm.F_C")) << CheckResultText(r);
  for (const Violation& v : r.violations) {
    if (v.kind != ViolationKind::kParameter) continue;
    EXPECT_NEAR(v.value, 2.0, 0.2);
    EXPECT_DOUBLE_EQ(v.limit, 1.6);
    EXPECT_TRUE(std::regex_search(
        v.message,
        std::regex(
            R"(^lugre_worm\.F_C = [12](\.\d+)? N \([12](\.\d+)?x nominal\), outside \[0\.6, 1\.6\])")))
        << v.message;
  }
  // Far outside the band: the linear estimate is confirmed by the full fit, which is reported.
  const nlohmann::json& p = Parameter(r, "lugre_worm.F_C");
  EXPECT_EQ(p.at("method"), "fit") << p.dump();
  EXPECT_TRUE(p.contains("linear") && p.contains("escalated")) << p.dump();
}

TEST(CheckTest, TheWrongExcitationIsInvalidNotAFailure) {
  const Profile& profile = PaperProfile();
  Measurement m = SyntheticMeasurement(profile, profile.model, "pulse", 77);
  m.trace.set_meta("test", "chirp");  // a pulse recording filed as the chirp
  const CheckResult r = CheckUnit(profile, m.trace, m.source);
  EXPECT_EQ(r.verdict, Verdict::kInvalid);
  EXPECT_EQ(r.reason, "input_mismatch");
  EXPECT_TRUE(r.violations.empty());
}

// Malformed bands fail loading the profile; channels and parameters the model does not have
// fail preparing the check.
TEST(CheckTest, MalformedBandsAreInputErrorsNamingTheField) {
  try {
    WithBands(PaperProfile(), "pulse", [](nlohmann::json& b) {
      b["metrics"]["theta_sw_final"] = {0.4, 0.3};
    });
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("tests.pulse.bands.metrics.theta_sw_final"),
              std::string::npos)
        << e.what();
  }
  EXPECT_THROW(WithBands(PaperProfile(), "pulse",
                         [](nlohmann::json& b) {
                           b = {{"envelope", {{"T_tb", 0.03}}}};
                         }),
               InputError);

  const Measurement m = SyntheticMeasurement(PaperProfile(), PaperProfile().model, "pulse", 78);
  const std::vector<std::pair<std::function<void(nlohmann::json&)>, std::string>> cases = {
      {[](nlohmann::json& b) { b["metrics"]["rms"]["T_xx"] = 0.1; },
       "field tests.pulse.bands.metrics.rms.T_xx"},
      {[](nlohmann::json& b) {
         b["envelope"]["T_xx"] = {{"abs", 0.1}};
       },
       "field tests.pulse.bands.envelope.T_xx"},
      {[](nlohmann::json& b) {
         b["parameters"]["no_such.F"] = {0.5, 1.0};
       },
       "field tests.pulse.bands.parameters.no_such.F"},
  };
  for (const auto& [edit, location] : cases) {
    const Profile profile = WithBands(PaperProfile(), "pulse", edit);
    try {
      CheckUnit(profile, m.trace, "unit.csv");
      ADD_FAILURE() << location << " was accepted";
    } catch (const InputError& e) {
      EXPECT_EQ(e.location(), location) << e.what();
    }
  }
}

// A window overrides the band's abs/rel for from <= t < to, in both directions: tighter where
// the unit must be exact, looser where the benchmark is known to be rough.
TEST(CheckTest, EnvelopeWindowsOverrideTheBandAndNameTheirTimeRange) {
  // 1e-3 N*m is a fifth of the station noise: the window must be violated, the rest not.
  const Profile profile = WithBands(PaperProfile(), "pulse", [](nlohmann::json& b) {
    b["envelope"]["T_tb"]["windows"] = {{{"from", 0.1}, {"to", 0.2}, {"abs", 0.001}, {"rel", 0.0}}};
  });
  const Measurement m = SyntheticMeasurement(profile, profile.model, "pulse", 96);
  const CheckResult tight = CheckUnit(profile, m.trace, m.source);
  EXPECT_EQ(tight.verdict, Verdict::kFail);
  int in_window = 0;
  for (const Violation& v : tight.violations) {
    if (v.kind != ViolationKind::kEnvelope) continue;
    EXPECT_EQ(v.name, "T_tb") << v.message;
    EXPECT_GE(v.t_from, 0.1);
    EXPECT_LT(v.t_to, 0.2);
    EXPECT_NEAR(v.limit, 0.001, 1e-12);
    EXPECT_NE(v.message.find("in the window [0.1, 0.2) s"), std::string::npos) << v.message;
    EXPECT_NE(v.message.find("(in 1 of its 1 windows)"), std::string::npos) << v.message;
    ++in_window;
  }
  EXPECT_EQ(in_window, 1) << CheckResultText(tight);
  const nlohmann::json& windows = tight.metrics.at("envelope").at("T_tb").at("windows");
  ASSERT_EQ(windows.size(), 1u);
  EXPECT_GT(windows[0].at("samples_outside").get<int>(), 10);

  // A rack friction of 40 N leaves the theta_sw envelope; a window of 1 rad over the whole
  // trace forgives it (the metric bands still fail the unit).
  Profile loose = PaperProfile();
  const Model defect =
      testing::WithEffect(loose.model, {{"type", "rack_coulomb"}, {"params", {{"F", 40.0}}}});
  const Measurement bad = SyntheticMeasurement(loose, defect, "pulse", 97);
  ASSERT_TRUE(
      HasViolation(CheckUnit(loose, bad.trace, bad.source), ViolationKind::kEnvelope, "theta_sw"));
  loose = WithBands(loose, "pulse", [](nlohmann::json& b) {
    b["envelope"]["theta_sw"]["windows"] = {{{"from", 0.0}, {"to", 2.5}, {"abs", 1.0}}};
  });
  const CheckResult forgiven = CheckUnit(loose, bad.trace, bad.source);
  EXPECT_FALSE(HasViolation(forgiven, ViolationKind::kEnvelope, "theta_sw"))
      << CheckResultText(forgiven);
}

TEST(CheckTest, MalformedWindowsAreInputErrorsNamingTheField) {
  const std::string at = "tests.pulse.bands.envelope.T_tb.";
  const std::vector<std::pair<nlohmann::json, std::string>> cases = {
      {{{{"from", 0.5}, {"to", 0.5}}}, at + "windows[0].to"},
      {{{{"from", 0.6}, {"to", 0.5}}}, at + "windows[0].to"},
      {{{{"from", -0.1}, {"to", 0.5}}}, at + "windows[0].from"},
      {{{{"from", 0.0}, {"to", 0.5}, {"abs", -1.0}}}, at + "windows[0].abs"},
      {{{{"from", 0.0}, {"to", 0.5}, {"rel", "big"}}}, at + "windows[0].rel"},
      {{{{"from", 0.0}}}, at + "windows[0].to"},
      {{{{"from", 0.0}, {"to", 0.5}, {"abss", 0.1}}}, at + "windows[0].abss"},
      {{{{"from", 0.0}, {"to", 0.5}}, {{"from", 0.4}, {"to", 1.0}}}, at + "windows[1]"},
      {{{{"from", 1.0}, {"to", 2.0}}, {{"from", 0.0}, {"to", 1.5}}}, at + "windows[0]"},
      {{{"from", 0.0}, {"to", 0.5}}, at + "windows"},  // an object, not an array
      {{1, 2}, at + "windows[0]"},
  };
  for (const auto& [windows, field] : cases) {
    // Raised when the profile is parsed, before any check.
    try {
      WithBands(PaperProfile(), "pulse",
                [&](nlohmann::json& b) { b["envelope"]["T_tb"]["windows"] = windows; });
      ADD_FAILURE() << windows.dump() << " was accepted";
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(field), std::string::npos)
          << windows.dump() << ": " << e.what();
    }
  }
  // Windows that touch are fine.
  const Measurement m = SyntheticMeasurement(PaperProfile(), PaperProfile().model, "pulse", 98);
  const Profile touching = WithBands(PaperProfile(), "pulse", [](nlohmann::json& b) {
    b["envelope"]["T_tb"]["windows"] = {{{"from", 0.0}, {"to", 0.5}}, {{"from", 0.5}, {"to", 2.1}}};
  });
  EXPECT_EQ(CheckUnit(touching, m.trace, m.source).verdict, Verdict::kPass);
}

TEST(CheckTest, WindowLookupIsHalfOpen) {
  EnvelopeBand band;
  band.windows = {{0.0, 0.5, 1, 0}, {0.5, 1.0, 2, 0}, {1.5, 2.0, 3, 0}};
  EXPECT_EQ(band.WindowAt(0.0), 0);
  EXPECT_EQ(band.WindowAt(0.4999), 0);
  EXPECT_EQ(band.WindowAt(0.5), 1);
  EXPECT_EQ(band.WindowAt(1.0), -1);
  EXPECT_EQ(band.WindowAt(1.2), -1);
  EXPECT_EQ(band.WindowAt(1.5), 2);
  EXPECT_EQ(band.WindowAt(2.0), -1);
}

// --- Probable causes of a failed unit (FindProbableCauses through the check) ---------------

const ProbableCause& TopCause(const CheckResult& r) {
  static const ProbableCause kNone;
  return r.probable_causes.empty() ? kNone : r.probable_causes.front();
}

// The issue's case: high rack friction fails the shipped profile's F_C band, because the unit's
// fit frees only F_C, the one friction it may move. The causes put the rack first, with its
// force, and the F_C violation says it was fitted alone.
TEST(ProbableCauseTest, HighRackFrictionIsBlamedOnTheRackNotOnWormFriction) {
  const Profile& profile = PaperProfile();
  const Model unit =
      testing::WithEffect(profile.model, {{"type", "rack_coulomb"}, {"params", {{"F", 52.0}}}});
  const Measurement m = SyntheticMeasurement(profile, unit, "pulse", 74);
  const CheckResult r = CheckUnit(profile, m.trace, m.source, Complete());
  ASSERT_EQ(r.verdict, Verdict::kFail);
  ASSERT_TRUE(HasViolation(r, ViolationKind::kParameter, "lugre_worm.F_C")) << CheckResultText(r);
  ASSERT_FALSE(r.probable_causes.empty()) << CheckResultText(r);
  const ProbableCause& top = TopCause(r);
  EXPECT_EQ(top.kind, CandidateKind::kEffect) << CheckResultText(r);
  EXPECT_EQ(top.label, "rack_coulomb") << CheckResultText(r);
  EXPECT_NEAR(top.params.at("F"), 52.0, 0.3 * 52.0);
  EXPECT_EQ(top.units.at("F"), "N");
  EXPECT_GT(top.explained, 0.9);
  EXPECT_LT(top.residual_ratio, 1.3);  // the unit at the noise once the cause is applied
  for (const ProbableCause& c : r.probable_causes)
    EXPECT_NE(c.label, "lugre_worm.F_C") << CheckResultText(r);
  EXPECT_EQ(r.message.rfind("probable cause: rack friction rack_coulomb F = ", 0), 0u) << r.message;
  EXPECT_NE(r.message.find("% of the deviation"), std::string::npos) << r.message;
  for (const Violation& v : r.violations) {
    if (v.kind != ViolationKind::kParameter) continue;
    EXPECT_NE(v.message.find("(fitted alone; the top probable cause is rack_coulomb)"),
              std::string::npos)
        << v.message;
  }
  const nlohmann::json j = CheckResultToJson(r);
  ASSERT_TRUE(j.at("probable_causes").is_array());
  EXPECT_EQ(j.at("probable_causes")[0].at("effect"), "rack_coulomb");
  EXPECT_EQ(j.at("probable_cause_search").at("partial"), false);
  EXPECT_EQ(j.at("probable_cause_search").at("max_evaluations"), kDefaultCauseEvaluations);
  EXPECT_GT(j.at("probable_cause_search").at("evaluations").get<int>(), 0);
  EXPECT_LE(j.at("probable_cause_search").at("evaluations").get<int>(), kDefaultCauseEvaluations);
  EXPECT_EQ(j.at("probable_cause_search").at("screened"),
            j.at("probable_cause_search").at("candidates"));
  EXPECT_EQ(j.at("probable_cause_search").at("guard_s"), 600.0);
  EXPECT_NE(CheckResultText(r).find("probable causes"), std::string::npos);
}

// Issue 28: a unit whose worm gear friction is doubled (F_C and F_S both x2) is named as the
// worm gear's friction level, on the pulse and on the chirp, not as a rack friction; its F_C
// violation agrees with the cause (no "fitted alone").
TEST(ProbableCauseTest, DoubledWormFrictionAndStictionIsTheWormGearFrictionLevel) {
  const Profile& profile = PaperProfile();
  Model unit = profile.model;
  unit.SetParameter(unit.ParameterIndex("lugre_worm.F_C"), 2.0);
  unit.SetParameter(unit.ParameterIndex("lugre_worm.F_S"), 3.0);
  for (const char* test : {"pulse", "chirp"}) {
    const Measurement m = SyntheticMeasurement(profile, unit, test, 77);
    const CheckResult r = CheckUnit(profile, m.trace, m.source, Complete());
    ASSERT_EQ(r.verdict, Verdict::kFail);
    ASSERT_FALSE(r.probable_causes.empty()) << CheckResultText(r);
    const ProbableCause& top = TopCause(r);
    EXPECT_EQ(top.label, "lugre_worm.friction_level") << CheckResultText(r);
    EXPECT_EQ(top.physics, "worm gear friction level");
    EXPECT_NEAR(top.params.at("factor"), 2.0, 0.04) << CheckResultText(r);
    EXPECT_NEAR(top.params.at("F_C"), 2.0, 0.04);
    EXPECT_NEAR(top.params.at("F_S"), 3.0, 0.06);
    for (const ProbableCause& c : r.probable_causes) EXPECT_NE(c.label, "rack_coulomb");
    EXPECT_EQ(r.message.rfind("probable cause: worm gear friction level "
                              "lugre_worm.friction_level factor = 2, F_C = 2 N, F_S = 3 N",
                              0),
              0u)
        << r.message;
    for (const Violation& v : r.violations) {
      EXPECT_EQ(v.message.find("fitted alone"), std::string::npos) << v.message;
    }
    EXPECT_FALSE(r.cause_search.partial);
  }
}

TEST(ProbableCauseTest, DoubleWormFrictionIsBlamedOnWormFriction) {
  const Profile& profile = PaperProfile();
  Model unit = profile.model;
  unit.SetParameter(unit.ParameterIndex("lugre_worm.F_C"), 2.0);
  const Measurement m = SyntheticMeasurement(profile, unit, "pulse", 76);
  const CheckResult r = CheckUnit(profile, m.trace, m.source, Complete());
  ASSERT_EQ(r.verdict, Verdict::kFail);
  const ProbableCause& top = TopCause(r);
  const bool worm = (top.kind == CandidateKind::kParameter && top.label == "lugre_worm.F_C") ||
                    top.label == "load_dependent_friction";
  EXPECT_TRUE(worm) << CheckResultText(r);
  if (top.label == "lugre_worm.F_C") {
    EXPECT_NEAR(top.params.at("lugre_worm.F_C"), 2.0, 0.2);
    EXPECT_EQ(r.message.rfind("probable cause: worm friction", 0), 0u) << r.message;
    // The band's finding and the cause agree: no "fitted alone" note.
    for (const Violation& v : r.violations) {
      EXPECT_EQ(v.message.find("fitted alone"), std::string::npos) << v.message;
    }
  }
}

TEST(ProbableCauseTest, MotorCoggingIsBlamedOnCoggingWithItsOrder) {
  const Profile& profile = PaperProfile();
  const Model unit = testing::WithEffect(
      profile.model,
      {{"type", "motor_cogging"}, {"params", {{"A", 0.005}, {"N", 6}, {"phi", 0.5}}}});
  const Measurement m = SyntheticMeasurement(profile, unit, "pulse", 79);
  const CheckResult r = CheckUnit(profile, m.trace, m.source, Complete());
  ASSERT_EQ(r.verdict, Verdict::kFail);
  const ProbableCause& top = TopCause(r);
  EXPECT_EQ(top.label, "motor_cogging") << CheckResultText(r);
  ASSERT_TRUE(top.params.contains("N")) << CheckResultText(r);
  EXPECT_EQ(top.params.at("N"), 6.0);
  EXPECT_NEAR(std::abs(top.params.at("A")), 0.005, 0.3 * 0.005);
  EXPECT_EQ(r.message.rfind("probable cause: motor cogging motor_cogging", 0), 0u) << r.message;
}

// Passing and invalid units carry none, and a passing unit is not searched at all (the pass
// path stays free of simulations).
TEST(ProbableCauseTest, PassingAndInvalidUnitsCarryNone) {
  const Profile& profile = PaperProfile();
  const Measurement good = SyntheticMeasurement(profile, profile.model, "pulse", 71);
  const CheckResult pass = CheckUnit(profile, good.trace, good.source);
  ASSERT_EQ(pass.verdict, Verdict::kPass);
  EXPECT_TRUE(pass.probable_causes.empty());
  EXPECT_FALSE(pass.causes_searched);
  const nlohmann::json j = CheckResultToJson(pass);
  EXPECT_EQ(j.at("probable_causes"), nlohmann::json::array());
  EXPECT_FALSE(j.contains("probable_cause_search"));

  Measurement wrong = good;
  wrong.trace.set_meta("test", "chirp");
  const CheckResult invalid = CheckUnit(profile, wrong.trace, wrong.source);
  ASSERT_EQ(invalid.verdict, Verdict::kInvalid);
  EXPECT_EQ(CheckResultToJson(invalid).at("probable_causes"), nlohmann::json::array());
}

// Switched off (a replay of stored units): the verdict and violations as before, no search.
TEST(ProbableCauseTest, TheSearchCanBeSwitchedOff) {
  const Profile& profile = PaperProfile();
  const Model unit =
      testing::WithEffect(profile.model, {{"type", "rack_coulomb"}, {"params", {{"F", 52.0}}}});
  const Measurement m = SyntheticMeasurement(profile, unit, "pulse", 74);
  CheckOptions off;
  off.probable_causes = false;
  const CheckResult r = CheckUnit(profile, m.trace, m.source, off);
  EXPECT_EQ(r.verdict, Verdict::kFail);
  EXPECT_TRUE(r.probable_causes.empty());
  EXPECT_EQ(r.message.rfind("probable cause", 0), std::string::npos);
  EXPECT_FALSE(CheckResultToJson(r).contains("probable_cause_search"));
}

// The line's defaults (the default work bound, the 10 s guard): whatever the machine's load, the
// answer is well formed, and a search the guard did not stop names the rack (no wall-clock
// assertion: only what was reached).
TEST(ProbableCauseTest, TheDefaultBoundAndGuardGiveAWellFormedAnswer) {
  const Profile& profile = PaperProfile();
  const Model unit =
      testing::WithEffect(profile.model, {{"type", "rack_coulomb"}, {"params", {{"F", 52.0}}}});
  const Measurement m = SyntheticMeasurement(profile, unit, "pulse", 74);
  const CheckResult r = CheckUnit(profile, m.trace, m.source);
  ASSERT_EQ(r.verdict, Verdict::kFail);
  EXPECT_TRUE(r.causes_searched);
  EXPECT_LE(r.cause_search.screened, r.cause_search.candidates);
  EXPECT_LE(r.cause_search.evaluations, r.cause_search.max_evaluations);
  EXPECT_EQ(r.cause_budget_seconds, kDefaultCauseGuardSeconds);
  if (!r.cause_search.partial) {
    EXPECT_EQ(TopCause(r).label, "rack_coulomb") << CheckResultText(r);
    EXPECT_EQ(r.message.find("time guard"), std::string::npos) << r.message;
  } else {
    EXPECT_NE(r.message.find("time guard after"), std::string::npos) << r.message;
  }
}

TEST(Verdict, NamesAndJsonAgreeBothWays) {
  for (const Verdict v : {Verdict::kPass, Verdict::kFail, Verdict::kInvalid}) {
    EXPECT_EQ(ParseVerdict(VerdictName(v)), v);
    EXPECT_EQ(nlohmann::json(v), std::string(VerdictName(v)));
    EXPECT_EQ(nlohmann::json(VerdictName(v)).get<Verdict>(), v);
  }
  EXPECT_EQ(ParseVerdict("PASS"), std::nullopt);
  EXPECT_EQ(ParseVerdict("not_passed"), std::nullopt);
  for (const ViolationKind k :
       {ViolationKind::kEnvelope, ViolationKind::kMetric, ViolationKind::kParameter}) {
    EXPECT_EQ(nlohmann::json(k), std::string(ViolationKindName(k)));
  }
}

}  // namespace
}  // namespace epsqc
