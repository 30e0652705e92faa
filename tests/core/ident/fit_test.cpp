/// epsqc fit on the real pipeline: recovering drifted parameters with their uncertainty, and the
/// readable outcomes of fit trouble (a parameter the data do not see, a bound, a discrete or
/// unknown name).

#include "core/ident/fit.hpp"

#include <gtest/gtest.h>

#include <Eigen/Core>
#include <cmath>
#include <map>

#include "core/common/error.hpp"
#include "core/ident/evaluation.hpp"
#include "core/ident/fit_profile.hpp"
#include "tests/support/lab_util.hpp"
#include "tests/support/test_util.hpp"

namespace epsqc {
namespace {

using testing::PaperProfile;
using testing::SyntheticUnit;

const FittedParameter& Get(const ProfileFit& f, const std::string& name) {
  for (const FittedParameter& p : f.fit.fitted) {
    if (p.name == name) return p;
  }
  throw std::out_of_range(name);
}

TEST(FitTest, RecoversTwoDriftedParametersWithStandardErrorsAndCorrelation) {
  const Profile& profile = PaperProfile();
  const Model truth =
      testing::WithParameter(testing::WithParameter(profile.model, "h_pg", 0.62), "k_r", 5000.0);
  const std::vector<Measurement> runs = SyntheticUnit(profile, truth, 61);
  const ProfileFit f = FitProfile(profile, runs, {"h_pg", "k_r"});
  EXPECT_EQ(f.fit.status, FitStatus::kConverged) << f.fit.message;
  const FittedParameter& h = Get(f, "h_pg");
  const FittedParameter& k = Get(f, "k_r");
  // Within 4 standard errors of the truth, and the standard errors are small against it.
  EXPECT_NEAR(h.value, 0.62, 4 * h.std_error);
  EXPECT_NEAR(k.value, 5000.0, std::max(4 * k.std_error, 0.02 * 5000.0));
  EXPECT_GT(h.std_error, 0);
  EXPECT_LT(h.std_error, 0.05 * 0.62);
  ASSERT_EQ(f.fit.correlation.size(), 2u);
  EXPECT_DOUBLE_EQ(f.fit.correlation[0][0], 1.0);
  EXPECT_NEAR(f.fit.correlation[0][1], f.fit.correlation[1][0], 1e-12);
  EXPECT_LT(std::abs(f.fit.correlation[0][1]), 1.0);
  // The error falls to the noise.
  for (const auto& [c, after] : f.after.pooled) {
    EXPECT_LT(after.ratio, 1.1) << c;
    EXPECT_GT(f.before.pooled.at(c).rms, after.rms * 0.999) << c;
  }
  EXPECT_GT(f.before.pooled.at("theta_sw").ratio, 2.0);
}

// FitWithin with a basis: the residual projected off a held parameter's sensitivity is what is
// left after that parameter's best linear readjustment (the screening's joint parameters). A
// theta_sw gain error and h_pg bend the pulse alike, so on a unit with both h_pg fitted alone
// stands in for part of the gain; fitted off the gain's sensitivity it lands near its own
// value (to first order in the gain).
TEST(FitTest, FitWithinOffABasisFitsAsIfTheHeldParameterWereReadjusted) {
  const Profile& profile = PaperProfile();
  auto gain_effect = [](double gain) {
    return nlohmann::json{{"type", "sensor_gain"},
                          {"channel", "theta_sw"},
                          {"params", {{"gain", gain}, {"offset", 0.0}}}};
  };
  const nlohmann::json gain_error = gain_effect(0.03);
  const Model truth =
      testing::WithParameter(testing::WithEffect(profile.model, gain_error), "h_pg", 0.55);
  const std::vector<Measurement> runs = SyntheticUnit(profile, truth, 71);
  const std::map<std::string, double> noise = EstimateNoise(runs);
  // The model fitted: the profile's, with the gain effect at zero (held there).
  const Model model = testing::WithEffect(profile.model, gain_effect(0.0));
  const Evaluator evaluator(model, profile, runs, LabSimulationOptions());
  const ResidualFunction f(evaluator, noise);
  const std::vector<double> start = model.nominal();
  const std::size_t i_h = model.ParameterIndex("h_pg");
  std::size_t i_gain = model.num_parameters();
  for (std::size_t j = 0; j < model.num_parameters(); ++j) {
    if (model.ParameterName(j).ends_with(".gain")) i_gain = j;
  }
  ASSERT_LT(i_gain, model.num_parameters());
  // the gain's sensitivity at the start: a forward difference of 0.01, normalised
  std::vector<double> r0, r1;
  f.Evaluate(start, r0);
  std::vector<double> bumped = start;
  bumped[i_gain] += 0.01;
  f.Evaluate(bumped, r1);
  Eigen::MatrixXd basis(static_cast<Eigen::Index>(r0.size()), 1);
  for (std::size_t k = 0; k < r0.size(); ++k)
    basis(static_cast<Eigen::Index>(k), 0) = r1[k] - r0[k];
  ASSERT_GT(basis.norm(), 0);
  basis /= basis.norm();
  const std::vector<FreeParameter> free = {{i_h, 0.5}};
  int evaluations = 0;
  const std::vector<double> alone = FitWithin(f, start, free, 1.0, 40, evaluations);
  const std::vector<double> readjusted = FitWithin(f, start, free, 1.0, 40, evaluations, &basis);
  const double error_alone = std::abs(alone[i_h] - 0.55);
  const double error_readjusted = std::abs(readjusted[i_h] - 0.55);
  EXPECT_GT(error_alone, 0.01) << "h_pg alone " << alone[i_h] << " does not stand in for the gain";
  EXPECT_LT(error_readjusted, 0.25 * error_alone)
      << "alone " << alone[i_h] << ", readjusted " << readjusted[i_h];
  EXPECT_DOUBLE_EQ(readjusted[i_gain], 0.0);  // held, not fitted
}

// A user's expression effect in two parts that act together, both parameters at 0: a stiffness
// in parallel with the torsion bar, one end on the steering wheel and the reaction on the
// pinion. Started one at a time, one end alone (a torque with no reaction) picks a decade
// that says nothing of the pair, and the fit stalls there; the common decade starts it right.
TEST(FitTest, TwoEndsOfOneSpringAtZeroAreStartedTogetherAndFound) {
  const Profile& profile = PaperProfile();
  auto end = [](const std::string& name, const std::string& target, const std::string& expr,
                double dk) {
    return nlohmann::json{{"type", "expression"},   {"name", name},
                          {"target", target},       {"expr", expr},
                          {"params", {{"dk", dk}}}, {"bounds", {{"dk", {-140.0, 1e4}}}}};
  };
  const double dk = 25.0;  // N*m/rad, against k_tb = 149
  const auto sw = [&](double v) {
    return end("stiff_sw", "tau_sw", "-dk * (theta_sw - theta_pg)", v);
  };
  const auto pg = [&](double v) {
    return end("stiff_pg", "tau_pg", "dk * (theta_sw - theta_pg)", v);
  };
  const Model truth = testing::WithEffect(testing::WithEffect(profile.model, sw(dk)), pg(dk));
  const std::vector<Measurement> runs = SyntheticUnit(profile, truth, 67);
  Profile user = profile;
  user.model = testing::WithEffect(testing::WithEffect(profile.model, sw(0.0)), pg(0.0));
  const ProfileFit f = FitProfile(user, runs, {"stiff_sw.dk", "stiff_pg.dk"});
  EXPECT_NEAR(Get(f, "stiff_sw.dk").value, dk, 0.05 * dk) << ProfileFitText(f);
  // The reaction end is seen mainly through its sum with the other (correlation ~ -0.98).
  EXPECT_NEAR(Get(f, "stiff_pg.dk").value, dk, 0.2 * dk) << ProfileFitText(f);
  for (const auto& [c, after] : f.after.pooled) EXPECT_LT(after.ratio, 1.1) << c;
}

TEST(FitTest, AParameterTheDataDoNotSeeIsReportedNotIdentifiable) {
  // The motor DOF (J_em, h_em) is not coupled to T_tb or theta_sw in the isolated bench model.
  const Profile& profile = PaperProfile();
  const std::vector<Measurement> runs = SyntheticUnit(profile, profile.model, 62);
  const ProfileFit f = FitProfile(profile, runs, {"J_em", "h_pg"});
  const FittedParameter& j = Get(f, "J_em");
  EXPECT_FALSE(j.identifiable);
  EXPECT_TRUE(std::isnan(j.std_error));
  EXPECT_NE(j.problem.find("not identifiable"), std::string::npos) << j.problem;
  // The other parameter keeps its own, finite uncertainty.
  EXPECT_TRUE(Get(f, "h_pg").identifiable);
  EXPECT_TRUE(std::isfinite(Get(f, "h_pg").std_error));
  bool warned = false;
  for (const std::string& w : f.fit.warnings) warned |= w.find("J_em") != std::string::npos;
  EXPECT_TRUE(warned);
}

TEST(FitTest, AFitThatEndsOnABoundSaysSo) {
  const Profile& profile = PaperProfile();
  const Model truth =
      testing::WithEffect(profile.model, {{"type", "column_coulomb"}, {"params", {{"T", 0.02}}}});
  const std::vector<Measurement> runs = SyntheticUnit(profile, truth, 63);
  Profile narrow = profile;
  narrow.model = testing::WithEffect(
      profile.model,
      {{"type", "column_coulomb"}, {"params", {{"T", 0.005}}}, {"bounds", {{"T", {0.0, 0.01}}}}});
  const ProfileFit f = FitProfile(narrow, runs, {"column_coulomb.T"});
  const FittedParameter& t = Get(f, "column_coulomb.T");
  EXPECT_EQ(t.at_bound, "upper");
  EXPECT_NEAR(t.value, 0.01, 1e-5);
  bool warned = false;
  for (const std::string& w : f.fit.warnings) warned |= w.find("upper bound") != std::string::npos;
  EXPECT_TRUE(warned);
}

TEST(FitTest, AFitOutOfBudgetIsReportedAsNotConverged) {
  const Profile& profile = PaperProfile();
  const std::vector<Measurement> runs =
      SyntheticUnit(profile, testing::WithParameter(profile.model, "h_pg", 0.7), 64);
  const Evaluator evaluator(profile.model, profile, runs);
  const ResidualFunction f(evaluator, EstimateNoise(runs));
  FitOptions options;
  options.max_evaluations = 2;
  const FitResult r = FitParameters(f, profile.model.nominal(),
                                    {{profile.model.ParameterIndex("h_pg"), 0.5}}, options);
  EXPECT_EQ(r.status, FitStatus::kMaxEvaluations);
  EXPECT_NE(r.message.find("without converging"), std::string::npos) << r.message;
  EXPECT_LE(r.chi2, r.chi2_start);  // never worse than the start
}

TEST(FitTest, BadParameterNamesAreInputErrors) {
  const Profile& profile = PaperProfile();
  const std::vector<Measurement> runs = SyntheticUnit(profile, profile.model, 65);
  EXPECT_THROW(FitProfile(profile, runs, {"no_such_param"}), InputError);
  EXPECT_THROW(FitProfile(profile, runs, {"h_pg", "h_pg"}), InputError);
  EXPECT_THROW(FitProfile(profile, runs, {}), InputError);
  Profile with_cogging = profile;
  with_cogging.model = testing::WithEffect(profile.model, {{"type", "motor_cogging"}});
  try {
    FitProfile(with_cogging, runs, {"motor_cogging.N"});
    FAIL() << "a discrete parameter was fitted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("discrete"), std::string::npos) << e.what();
  }
}

TEST(MeasurementTest, MixedUpFilesAreInputErrorsNamingTheProblem) {
  const Profile& profile = PaperProfile();
  std::vector<Measurement> runs = SyntheticUnit(profile, profile.model, 66);
  // A pulse file labelled as the chirp: its T_in does not follow the chirp.
  Trace relabelled = runs[0].trace;
  relabelled.set_meta("test", "chirp");
  try {
    CheckMeasurement(profile, relabelled, "unit.csv");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("does not follow the excitation"), std::string::npos)
        << e.what();
  }
  Trace other_profile = runs[0].trace;
  other_profile.set_meta("profile", "sp-eps-variant-b");
  EXPECT_THROW(CheckMeasurement(profile, other_profile, "unit.csv"), InputError);
  Trace unknown_test = runs[0].trace;
  unknown_test.set_meta("test", "step");
  EXPECT_THROW(CheckMeasurement(profile, unknown_test, "unit.csv"), InputError);
  Trace short_trace;
  short_trace.set_meta("test", "pulse");
  for (const std::string& c : kStationChannels) {
    std::vector<double> v(runs[0].trace.channel(c).begin(), runs[0].trace.channel(c).begin() + 50);
    short_trace.set_channel(c, v);
  }
  try {
    CheckMeasurement(profile, short_trace, "short.csv");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("too few samples"), std::string::npos) << e.what();
  }
  Trace no_theta;
  no_theta.metadata = runs[0].trace.metadata;
  for (const char* c : {"t", "T_in", "T_tb"}) no_theta.set_channel(c, runs[0].trace.channel(c));
  try {
    CheckMeasurement(profile, no_theta, "no_theta.csv");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("theta_sw"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace epsqc
