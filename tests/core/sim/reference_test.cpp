// Agreement with the independent references of shared/reference/ (Radau IIA, rtol 1e-10),
// copied into tests/data/reference/. Bounds from issue 2: auto within 1e-6 rad (theta_sw) and
// 1e-5 N*m (T_tb); the paper's rk4 at 1e-4 s within 2e-5 rad and 3e-4 N*m.

#include <gtest/gtest.h>

#include "core/sim/simulator.hpp"
#include "tests/support/test_util.hpp"

namespace epsqc {
namespace {

using testing::DataPath;
using testing::MaxDeviation;
using testing::PaperProfile;

struct Case {
  std::string test;
  bool friction;
  IntegratorKind integrator;
  double theta_sw_bound;  // [rad]
  double T_tb_bound;      // [N*m]
};

std::string Name(const ::testing::TestParamInfo<Case>& info) {
  const Case& c = info.param;
  return c.test + (c.friction ? "Friction" : "Frictionless") +
         (c.integrator == IntegratorKind::kAuto ? "Auto" : "Rk4");
}

class ReferenceTest : public ::testing::TestWithParam<Case> {};

TEST_P(ReferenceTest, AgreesWithIndependentReference) {
  const Case& c = GetParam();
  const std::string file = DataPath("reference/nominal_" + c.test +
                                    (c.friction ? "_friction" : "_frictionless") + ".csv");
  const Trace reference = ReadTraceCsv(file);
  ASSERT_EQ(reference.meta("test"), c.test);
  ASSERT_EQ(reference.meta("lugre_worm"), c.friction ? "on" : "off");

  const Profile& profile = PaperProfile();
  const TestSpec& test = profile.Test(c.test);
  const Model model = c.friction ? profile.model : profile.model.Without("lugre_worm");
  SimulationOptions options;
  options.integrator = c.integrator;
  options.step = 1e-4;
  const Trace simulated = Simulate(model, test.excitation, test.sample_rate, options);

  const auto theta = MaxDeviation(simulated, reference, "theta_sw");
  const auto torque = MaxDeviation(simulated, reference, "T_tb");
  EXPECT_LE(theta.max_abs, c.theta_sw_bound) << "at t = " << theta.at_time << " s";
  EXPECT_LE(torque.max_abs, c.T_tb_bound) << "at t = " << torque.at_time << " s";
  // The same input, sampled the same way (the reference has 10 significant digits).
  EXPECT_LE(MaxDeviation(simulated, reference, "T_in").max_abs, 1e-10);
  if (c.friction) {
    // The LuGre state itself, relative to its size F_C/sigma0 = 1e-5 m.
    EXPECT_LE(MaxDeviation(simulated, reference, "z").max_abs, 1e-2 * 1e-5);
  }
}

INSTANTIATE_TEST_SUITE_P(AllFour, ReferenceTest,
                         ::testing::Values(Case{"pulse", true, IntegratorKind::kAuto, 1e-6, 1e-5},
                                           Case{"pulse", false, IntegratorKind::kAuto, 1e-6, 1e-5},
                                           Case{"chirp", true, IntegratorKind::kAuto, 1e-6, 1e-5},
                                           Case{"chirp", false, IntegratorKind::kAuto, 1e-6, 1e-5},
                                           Case{"pulse", true, IntegratorKind::kRk4, 2e-5, 3e-4},
                                           Case{"pulse", false, IntegratorKind::kRk4, 2e-5, 3e-4},
                                           Case{"chirp", true, IntegratorKind::kRk4, 2e-5, 3e-4},
                                           Case{"chirp", false, IntegratorKind::kRk4, 2e-5, 3e-4}),
                         Name);

// The paper's own numbers (docs/model.md §8), as a sanity check a person can read.
TEST(PaperNumbers, PulseSettlesWhereThePaperSays) {
  const Profile& profile = PaperProfile();
  const TestSpec& pulse = profile.Test("pulse");
  const Trace with = Simulate(profile.model, pulse.excitation, pulse.sample_rate);
  const Trace without =
      Simulate(profile.model.Without("lugre_worm"), pulse.excitation, pulse.sample_rate);
  EXPECT_NEAR(with.channel("theta_sw").back(), 0.308, 0.0015);
  EXPECT_NEAR(without.channel("theta_sw").back(), 0.369, 0.0015);
}

TEST(PaperNumbers, ChirpResonatesNearTwelveHertz) {
  const Profile& profile = PaperProfile();
  const TestSpec& chirp = profile.Test("chirp");
  for (const bool friction : {true, false}) {
    const Model model = friction ? profile.model : profile.model.Without("lugre_worm");
    const Trace out = Simulate(model, chirp.excitation, chirp.sample_rate);
    const auto& T_tb = out.channel("T_tb");
    const auto peak = std::max_element(
        T_tb.begin(), T_tb.end(), [](double a, double b) { return std::abs(a) < std::abs(b); });
    const double t_peak = out.channel("t")[peak - T_tb.begin()];
    EXPECT_NEAR(t_peak, 6.9, 0.15) << (friction ? "friction" : "frictionless");
    EXPECT_NEAR(std::abs(*peak), friction ? 1.9 : 2.05, 0.06);
    // Instantaneous frequency 2*a*t at the peak: the torsion-bar resonance near 12 Hz.
    EXPECT_NEAR(2 * 0.9 * t_peak, 12.4, 0.4);
  }
}

}  // namespace
}  // namespace epsqc
