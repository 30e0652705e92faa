/// The probable causes of a unit over all its traces (FindUnitCauses): one search over the pulse
/// and the chirp together, on synthetic units with station noise.

#include "core/eol/unit_causes.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <stdexcept>
#include <thread>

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

// The paper model with the worm gear's friction doubled: F_C and F_S both x2 (issue 28).
Model DoubledWormFriction() {
  Model unit = PaperProfile().model;
  unit.SetParameter(unit.ParameterIndex("lugre_worm.F_C"), 2.0);
  unit.SetParameter(unit.ParameterIndex("lugre_worm.F_S"), 3.0);
  return unit;
}

// Two independent defects: a 5 mN*m order-6 cogging torque and a 2 ms delay of the T_tb sensor.
Model CoggingWithSensorDelay() {
  const Model cogging = testing::WithEffect(
      PaperProfile().model,
      {{"type", "motor_cogging"}, {"params", {{"A", 0.005}, {"N", 6}, {"phi", 0.5}}}});
  return testing::WithEffect(
      cogging, {{"type", "sensor_delay"}, {"channel", "T_tb"}, {"params", {{"tau", 0.002}}}});
}

const ProbableCause* Named(const UnitCauses& c, const std::string& label) {
  for (const ProbableCause& cause : c.causes) {
    if (cause.label == label) return &cause;
  }
  return nullptr;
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
  EXPECT_EQ(c.search.evaluations, 1);  // the baseline alone: nothing to explain
}

// The traces of one unit are weighed by one noise level per channel, pooled over them (the
// same sensors measured both tests): sample for sample, whatever a test's length, so the 10 s
// chirp counts five times the 2 s pulse, as a joint likelihood does. The pooled level is the
// sensor's, and the true model sits at the noise over both.
TEST(UnitCausesTest, TheNoiseIsPooledOverTestsOfDifferentLengths) {
  const std::vector<Measurement> runs = testing::SyntheticUnit(PaperProfile(), PaperProfile().model, 371);
  ASSERT_EQ(runs[0].trace.num_samples() * 5 - 4, runs[1].trace.num_samples());
  const std::map<std::string, double> noise = EstimateNoise(runs);
  const testing::StationNoise station;
  EXPECT_NEAR(noise.at("T_tb"), station.T_tb, 0.05 * station.T_tb);
  EXPECT_NEAR(noise.at("theta_sw"), station.theta_sw, 0.05 * station.theta_sw);
  const Evaluator evaluator(PaperProfile().model, PaperProfile(), runs, ScreeningSimulationOptions());
  const ResidualFunction f(evaluator, noise);
  EXPECT_EQ(f.size(), 2 * (runs[0].trace.num_samples() + runs[1].trace.num_samples()));
  EXPECT_NEAR(ChiSquare(f, PaperProfile().model.nominal()) / static_cast<double>(f.size()), 1.0,
              0.05);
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

// The unit: its worm gear's friction doubled is named as such (the factor and the forces
// it gives), on the pulse alone, on the chirp alone and on both together, not as a rack friction.
TEST(UnitCausesTest, DoubledWormFrictionIsTheWormGearFrictionLevelOnEitherTestAndBoth) {
  for (const std::vector<std::string>& tests :
       {std::vector<std::string>{"pulse"}, std::vector<std::string>{"chirp"},
        std::vector<std::string>{"pulse", "chirp"}}) {
    const UnitCauses c = FindUnitCauses(PaperProfile(), Unit(DoubledWormFriction(), 321, tests),
                                        Options());
    const std::string json = UnitCausesToJson(c).dump(2);
    ASSERT_FALSE(c.causes.empty()) << json;
    EXPECT_FALSE(c.search.partial);
    EXPECT_EQ(c.tests, tests);
    const ProbableCause& top = c.causes.front();
    EXPECT_TRUE(IsFrictionLevel(top)) << json;
    EXPECT_EQ(top.label, "lugre_worm.friction_level");
    EXPECT_EQ(top.kind, CandidateKind::kParameter);
    EXPECT_EQ(top.physics, "worm gear friction level");
    ASSERT_TRUE(top.params.contains("factor") && top.params.contains("F_C") &&
                top.params.contains("F_S"))
        << json;
    EXPECT_NEAR(top.params.at("factor"), 2.0, 0.04) << json;
    EXPECT_DOUBLE_EQ(top.params.at("F_C"), 1.0 * top.params.at("factor"));
    EXPECT_DOUBLE_EQ(top.params.at("F_S"), 1.5 * top.params.at("factor"));
    EXPECT_EQ(top.units.at("F_C"), "N");
    EXPECT_EQ(top.units.at("F_S"), "N");
    EXPECT_GT(top.explained, 0.99);
    EXPECT_LT(top.residual_ratio, 1.1);
    EXPECT_EQ(Named(c, "rack_coulomb"), nullptr) << json;
    EXPECT_EQ(c.message.rfind("probable cause over", 0), 0u) << c.message;
    EXPECT_NE(c.message.find(": worm gear friction level lugre_worm.friction_level factor = 2"),
              std::string::npos)
        << c.message;
    EXPECT_NE(c.message.find("F_C = 2 N, F_S = 3 N"), std::string::npos) << c.message;
  }
}

// Independent data: a cogging torque with a sensor delay. The tests alone disagree (the pulse
// sees the cogging, the chirp mostly the delay); the unit's one search over both names both,
// with the cogging's order, and no parameter drift.
TEST(UnitCausesTest, CoggingWithASensorDelayGivesOneCauseSetOverPulseAndChirp) {
  const UnitCauses c =
      FindUnitCauses(PaperProfile(), Unit(CoggingWithSensorDelay(), 331), Options());
  const std::string json = UnitCausesToJson(c).dump(2);
  EXPECT_FALSE(c.search.partial);
  const ProbableCause* cogging = Named(c, "motor_cogging");
  const ProbableCause* delay = Named(c, "sensor_delay");
  ASSERT_NE(cogging, nullptr) << json;
  ASSERT_NE(delay, nullptr) << json;
  EXPECT_EQ(cogging->params.at("N"), 6.0) << json;
  EXPECT_EQ(cogging->physics, "motor cogging");
  EXPECT_EQ(delay->channel, "T_tb");
  EXPECT_NEAR(delay->params.at("tau"), 0.002, 0.0002) << json;
  EXPECT_EQ(delay->physics, "sensor delay");
  for (const ProbableCause& cause : c.causes) {
    EXPECT_EQ(cause.kind, CandidateKind::kEffect) << json;
  }
  const nlohmann::json j = UnitCausesToJson(c);
  EXPECT_EQ(j.at("probable_causes").size(), c.causes.size());
  EXPECT_EQ(j.at("probable_causes")[0].at("physics"), c.causes[0].physics);
}

// The traces' order does not matter: they are searched in the plan's order.
TEST(UnitCausesTest, TheTracesAreSearchedInThePlansOrder) {
  std::vector<UnitTestTrace> unit = Unit(CoggingWithSensorDelay(), 331);
  const nlohmann::json given = UnitCausesToJson(FindUnitCauses(PaperProfile(), unit, Options()));
  std::swap(unit[0], unit[1]);
  const nlohmann::json swapped = UnitCausesToJson(FindUnitCauses(PaperProfile(), unit, Options()));
  EXPECT_EQ(swapped.dump(), given.dump());
  EXPECT_EQ(swapped.at("probable_cause_search").at("tests"), nlohmann::json({"pulse", "chirp"}));
}

// The answer is decided by the work bound, not by the clock: the same causes, bit for bit, and
// the same evaluations on one thread, on two, and while other threads of the process burn CPU.
TEST(UnitCausesTest, TheSameCausesAtAnyThreadCountAndLoad) {
  const std::vector<UnitTestTrace> unit = Unit(DoubledWormFriction(), 341);
  const UnitCauses one = FindUnitCauses(PaperProfile(), unit, Options(1));
  const UnitCauses two = FindUnitCauses(PaperProfile(), unit, Options(2));
  std::atomic<bool> stop{false};
  std::vector<std::thread> burners;
  for (int k = 0; k < 3; ++k) {
    burners.emplace_back([&stop] {
      volatile double x = 1;
      while (!stop.load(std::memory_order_relaxed)) x = x * 1.0000001 + 1e-9;
    });
  }
  const UnitCauses loaded = FindUnitCauses(PaperProfile(), unit, Options(1));
  stop = true;
  for (std::thread& t : burners) t.join();
  ASSERT_FALSE(one.causes.empty());
  for (const UnitCauses* other : {&two, &loaded}) {
    EXPECT_FALSE(other->search.partial);
    EXPECT_EQ(other->search.evaluations, one.search.evaluations);
    EXPECT_EQ(other->search.screened, one.search.screened);
    EXPECT_EQ(other->search.refined, one.search.refined);
    ASSERT_EQ(other->causes.size(), one.causes.size());
    for (std::size_t k = 0; k < one.causes.size(); ++k) {
      EXPECT_EQ(other->causes[k].label, one.causes[k].label);
      EXPECT_EQ(other->causes[k].params, one.causes[k].params);  // bit for bit
      EXPECT_EQ(other->causes[k].explained, one.causes[k].explained);
      EXPECT_EQ(other->causes[k].residual_ratio, one.causes[k].residual_ratio);
    }
    EXPECT_EQ(UnitCausesToJson(*other).dump(), UnitCausesToJson(one).dump());
  }
}

// The profile's bound decides how much is searched: a small one screens what fits in priority
// order (the banded parameter and the worm gear's friction level first) and says so; the
// search is not partial, since no clock stopped it.
TEST(UnitCausesTest, TheProfilesBoundLimitsTheWorkAndTheMessageSaysSo) {
  nlohmann::json doc = ProfileToJson(PaperProfile());
  doc["probable_causes"] = {{"max_evaluations", 80}};
  const Profile bounded = ParseProfile(doc, "bounded.json");
  ASSERT_EQ(bounded.cause_max_evaluations, 80);
  std::vector<UnitTestTrace> unit = Unit(DoubledWormFriction(), 351);
  const UnitCauses c = FindUnitCauses(bounded, unit, Options());
  const std::string json = UnitCausesToJson(c).dump(2);
  EXPECT_EQ(c.search.max_evaluations, 80);
  EXPECT_LE(c.search.evaluations, 80);
  EXPECT_GT(c.search.evaluations, 0);
  EXPECT_LT(c.search.screened, c.search.candidates) << json;
  EXPECT_FALSE(c.search.partial);
  ASSERT_FALSE(c.causes.empty()) << json;
  EXPECT_TRUE(IsFrictionLevel(c.causes.front())) << json;
  EXPECT_NE(c.message.find("of 80 model evaluations: "), std::string::npos) << c.message;
  EXPECT_EQ(c.message.find("time guard"), std::string::npos) << c.message;
  // The default bound screens every candidate of the paper profile.
  const UnitCauses full = FindUnitCauses(PaperProfile(), unit, Options());
  EXPECT_EQ(full.search.max_evaluations, kDefaultCauseEvaluations);
  EXPECT_EQ(full.search.screened, full.search.candidates);
  EXPECT_LE(full.search.evaluations, kDefaultCauseEvaluations);
  // An option overrides the profile's bound.
  UnitCauseOptions more = Options();
  more.max_evaluations = 90;
  EXPECT_EQ(FindUnitCauses(bounded, unit, more).search.max_evaluations, 90);
}

// Only the guard depends on the clock: when it fires, the search is partial and says so.
TEST(UnitCausesTest, AGuardThatFiresMarksTheSearchPartial) {
  UnitCauseOptions o;
  o.guard_seconds = 1e-9;
  const UnitCauses c = FindUnitCauses(PaperProfile(), Unit(DoubledWormFriction(), 361), o);
  EXPECT_TRUE(c.search.partial);
  EXPECT_TRUE(UnitCausesToJson(c).at("probable_cause_search").at("partial").get<bool>());
  EXPECT_NE(c.message.find("[search stopped by its 1e-09 s time guard after "), std::string::npos)
      << c.message;
}

TEST(CauseBound, IsParsedCheckedAndWrittenBack) {
  nlohmann::json doc = ProfileToJson(PaperProfile());
  EXPECT_EQ(ParseProfile(doc, "p.json").cause_max_evaluations, 0);
  EXPECT_FALSE(ProfileToJson(ParseProfile(doc, "p.json")).contains("probable_causes"));
  doc["probable_causes"] = {{"max_evaluations", 300}};
  const Profile p = ParseProfile(doc, "p.json");
  EXPECT_EQ(p.cause_max_evaluations, 300);
  EXPECT_EQ(CauseMaxEvaluations(p), 300);
  EXPECT_EQ(CauseMaxEvaluations(p, 40), 40);
  EXPECT_EQ(CauseMaxEvaluations(PaperProfile()), kDefaultCauseEvaluations);
  EXPECT_FALSE(p.extra.contains("probable_causes"));
  EXPECT_EQ(ProfileToJson(p)["probable_causes"], doc["probable_causes"]);
  const std::vector<std::pair<nlohmann::json, std::string>> bad = {
      {nlohmann::json(300), "field probable_causes"},
      {nlohmann::json::object(), "field probable_causes.max_evaluations"},
      {{{"max_evaluations", 300}, {"budget", 1}}, "field probable_causes.budget"},
      {{{"max_evaluations", "300"}}, "field probable_causes.max_evaluations"},
      {{{"max_evaluations", 300.5}}, "field probable_causes.max_evaluations"},
      {{{"max_evaluations", 9}}, "field probable_causes.max_evaluations"},
      {{{"max_evaluations", 10001}}, "field probable_causes.max_evaluations"},
      {{{"max_evaluations", -250}}, "field probable_causes.max_evaluations"}};
  for (const auto& [value, field] : bad) {
    doc["probable_causes"] = value;
    try {
      ParseProfile(doc, "p.json");
      ADD_FAILURE() << "accepted " << value;
    } catch (const InputError& e) {
      EXPECT_EQ(e.location(), field) << e.what();
    }
  }
}

}  // namespace
}  // namespace epsqc
