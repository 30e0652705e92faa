// Each effect of the library (docs/model.md §7): zero contribution at rest where physics says so,
// sign conventions, and an analytic case.

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "core/common/error.hpp"
#include "core/effects/registry.hpp"
#include "core/sim/simulator.hpp"
#include "tests/support/test_util.hpp"

namespace epsqc {
namespace {

using nlohmann::json;
using testing::MaxDeviation;
using testing::PaperProfile;

class EffectTest : public ::testing::Test {
 protected:
  EffectTest() {
    std::vector<double> values;
    for (const ParamSpec& s : BaseParamSpecs()) values.push_back(s.default_value);
    base_ = MakeBaseParams(values);
  }

  std::unique_ptr<Effect> Make(const json& j) { return MakeEffect({j, "test", ""}); }

  static std::vector<double> Values(const Effect& e) {
    std::vector<double> v;
    for (const ParamSpec& s : e.params()) v.push_back(s.default_value);
    return v;
  }

  // Kinematics at rest, then modified by the test.
  Kinematics AtRest() const { return {0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1.0, &base_}; }

  GeneralizedForce Forces(const Effect& e, const Kinematics& k, double* x = nullptr,
                          double* xdot = nullptr) {
    GeneralizedForce f;
    const ForceEffect* force = e.force();
    if (force == nullptr) {
      ADD_FAILURE() << e.type() << " is not a force effect";
      return f;
    }
    static const Model paper = Model::Paper();
    auto scratch = force->MakeScratch(paper);
    double x_local[4] = {0, 0, 0, 0}, xdot_local[4] = {0, 0, 0, 0};
    force->AddForces(k, Values(e).data(), x ? x : x_local, xdot ? xdot : xdot_local, f,
                     scratch.get());
    return f;
  }

  static bool IsZero(const GeneralizedForce& f) {
    return f.tau_sw == 0 && f.tau_pg == 0 && f.f_r == 0 && f.tau_em == 0;
  }

  BaseParams base_;
};

TEST_F(EffectTest, RegistryIsAlphabeticalAndBuildsEveryTypesExample) {
  const auto& types = EffectTypes();
  ASSERT_FALSE(types.empty());
  for (std::size_t k = 1; k < types.size(); ++k) EXPECT_LT(types[k - 1].name, types[k].name);
  for (const EffectType& t : types) {
    EXPECT_FALSE(t.summary.empty()) << t.name;
    const json example = ExampleJson(t);
    EXPECT_FALSE(example.contains("name")) << t.name << ": the example's instance is named by type";
    const auto e = Make(example);
    EXPECT_EQ(e->type(), t.name);
    EXPECT_EQ(e->name(), t.name);
    // Exactly one role; only sensors name a channel, only force effects have states or outputs.
    const int roles =
        (e->force() != nullptr) + (e->friction_modifier() != nullptr) + (e->sensor() != nullptr);
    EXPECT_EQ(roles, 1) << t.name;
    EXPECT_EQ(e->sensor() != nullptr, !SensedChannel(*e).empty()) << t.name;
    if (e->force() == nullptr) {
      EXPECT_TRUE(EffectStates(*e).empty()) << t.name;
      EXPECT_TRUE(EffectOutputChannels(*e).empty()) << t.name;
    }
    // Its JSON description round-trips through the registry with the example's values.
    const std::vector<double> values = Values(*e);
    const json described = e->ToJson(values.data());
    const auto again = Make(described);
    EXPECT_EQ(again->ToJson(Values(*again).data()), described) << t.name;
    const json params = example.value("params", json::object());
    for (const auto& [param, value] : params.items()) {
      EXPECT_EQ(described["params"][param], value) << t.name << "." << param;
    }
  }
}

TEST_F(EffectTest, UnknownTypeAndParameterNameTheField) {
  try {
    Make({{"type", "backlash"}});
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("unknown effect 'backlash'"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("rack_backlash"), std::string::npos);  // known list
  }
  try {
    Make({{"type", "rack_backlash"}, {"params", {{"width", 0.01}}}});
    FAIL();
  } catch (const InputError& e) {
    EXPECT_EQ(e.location(), "field test.params.width");
    EXPECT_NE(e.problem().find("unknown parameter 'width'"), std::string::npos);
  }
  EXPECT_THROW(Make({{"type", "rack_backlash"}, {"params", {{"b", -0.01}}}}), InputError);
  EXPECT_THROW(Make({{"type", "motor_cogging"}, {"params", {{"N", 2.5}}}}), InputError);
  EXPECT_THROW(Make({{"type", "sensor_delay"}, {"channel", "T_xx"}}), InputError);
  EXPECT_THROW(Make({{"type", "expression"}, {"target", "f_r"}, {"expr", "-k * "}}), InputError);
  EXPECT_THROW(Make({{"type", "expression"}, {"target", "f_x"}, {"expr", "1"}}), InputError);
  // q is neither a variable, a parameter nor a state of the model: known when the model is.
  try {
    Model::Paper().With(Make({{"type", "expression"}, {"target", "f_r"}, {"expr", "-q * x_r"}}));
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("unknown variable 'q'"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("lugre_worm_z"), std::string::npos) << e.what();
  }
}

TEST_F(EffectTest, LugreIsZeroAtRestAndOpposesSliding) {
  const auto lugre = Make({{"type", "lugre_worm"}});
  double z = 0, z_dot = 1;
  EXPECT_TRUE(IsZero(Forces(*lugre, AtRest(), &z, &z_dot)));
  EXPECT_EQ(z_dot, 0.0);
  // Steady sliding at v >> v_S: z = g(v) = F_C/sigma0, F_f = F_C + sigma2*v.
  Kinematics k = AtRest();
  k.omega_pg = 0.5;
  const double v = base_.r_worm * base_.i * k.omega_pg / base_.cos_gamma;
  z = 1.0 / 1e5;
  const GeneralizedForce f = Forces(*lugre, k, &z, &z_dot);
  EXPECT_NEAR(z_dot, 0.0, 1e-12);
  const double F_f = 1.0 + 0.4 * v;
  EXPECT_NEAR(f.tau_pg, -base_.i * F_f * base_.r_worm / base_.cos_gamma, 1e-12);
  EXPECT_LT(f.tau_pg, 0.0);  // opposes positive pinion velocity
  // Bristles deflect in the direction of sliding, either way.
  z = 0;
  Forces(*lugre, k, &z, &z_dot);
  EXPECT_GT(z_dot, 0.0);
  k.omega_pg = -0.5;
  Forces(*lugre, k, &z, &z_dot);
  EXPECT_LT(z_dot, 0.0);
}

TEST_F(EffectTest, LoadDependentFrictionScalesCoulombLevel) {
  const auto ldf = Make({{"type", "load_dependent_friction"}, {"params", {{"kappa", 2.0}}}});
  Kinematics k = AtRest();
  EXPECT_DOUBLE_EQ(ldf->friction_modifier()->WormFrictionFactor(k, Values(*ldf).data()), 1.0);
  k.T_in = -0.25;
  EXPECT_DOUBLE_EQ(ldf->friction_modifier()->WormFrictionFactor(k, Values(*ldf).data()), 1.5);
  // In steady sliding the LuGre force follows: z_ss = 1.5*F_C/sigma0.
  const auto lugre = Make({{"type", "lugre_worm"}});
  k.omega_pg = 1.0;
  k.worm_friction_factor = 1.5;
  double z = 1.5 / 1e5, z_dot = 1;
  Forces(*lugre, k, &z, &z_dot);
  EXPECT_NEAR(z_dot, 0.0, 1e-12);
  // Without lugre_worm in the model it is an input error.
  const json model = {{"effects", {{{"type", "load_dependent_friction"}}}}};
  EXPECT_THROW(Model::FromJson(model, "p.json"), InputError);
}

TEST_F(EffectTest, BacklashHasNoForceInsideTheDeadZone) {
  const auto backlash = Make({{"type", "rack_backlash"}, {"params", {{"b", 0.01}}}});
  Kinematics k = AtRest();
  EXPECT_TRUE(IsZero(Forces(*backlash, k)));
  // Inside the gap (|delta| < b/2) the effect cancels the nominal spring -k_r*delta exactly.
  for (double delta : {-0.0049, -0.002, 0.001, 0.0049}) {
    k.theta_pg = 0.3 + delta;
    k.x_r = 0.3 * base_.r;
    const GeneralizedForce f = Forces(*backlash, k);
    EXPECT_NEAR(f.tau_pg - base_.k_r * delta, 0.0, 1e-9) << delta;
    EXPECT_NEAR(f.f_r + base_.k_r / base_.r * delta, 0.0, 1e-6) << delta;
  }
  // Outside it, the spring acts on delta - b/2: the effect removes k_r*b/2.
  k.theta_pg = 0.3 + 0.02;
  const GeneralizedForce f = Forces(*backlash, k);
  EXPECT_NEAR(f.tau_pg, base_.k_r * 0.005, 1e-9);
  EXPECT_NEAR(f.f_r, -base_.k_r / base_.r * 0.005, 1e-6);
}

TEST_F(EffectTest, CoulombForcesHaveMagnitudeFWhenSlidingAndOpposeMotion) {
  const auto rack = Make({{"type", "rack_coulomb"}, {"params", {{"F", 40.0}}}});
  const auto column = Make({{"type", "column_coulomb"}, {"params", {{"T", 0.2}}}});
  Kinematics k = AtRest();
  EXPECT_TRUE(IsZero(Forces(*rack, k)));
  EXPECT_TRUE(IsZero(Forces(*column, k)));
  k.v_r = 0.01;       // 100 * v_eps
  k.omega_sw = -0.1;  // -100 * w_eps
  EXPECT_NEAR(Forces(*rack, k).f_r, -40.0, 1e-9);
  EXPECT_NEAR(Forces(*column, k).tau_sw, 0.2, 1e-9);
}

TEST_F(EffectTest, CoggingHasNCyclesPerMotorRevolution) {
  const auto cogging =
      Make({{"type", "motor_cogging"}, {"params", {{"A", 0.01}, {"N", 6}, {"phi", 0.0}}}});
  Kinematics k = AtRest();
  EXPECT_NEAR(Forces(*cogging, k).tau_pg, 0.0, 1e-15);  // phi = 0: no torque at angle 0
  // One motor revolution is 2*pi/i of pinion angle: count the sign changes.
  const int samples = 6000;
  int crossings = 0;
  double previous = 0;
  for (int s = 0; s < samples; ++s) {
    k.theta_pg = (s + 0.5) * (2 * std::numbers::pi / base_.i) / samples;
    const double tau = Forces(*cogging, k).tau_pg;
    if (s > 0 && (tau > 0) != (previous > 0)) ++crossings;
    previous = tau;
    EXPECT_LE(std::abs(tau), base_.i * 0.01 + 1e-12);
  }
  EXPECT_EQ(crossings, 2 * 6 - 1);  // 12 half-cycles, 11 interior sign changes
  // With a phase the cogging torque exists at rest: physics says so.
  const auto shifted =
      Make({{"type", "motor_cogging"}, {"params", {{"A", 0.01}, {"N", 6}, {"phi", 0.5}}}});
  EXPECT_NEAR(Forces(*shifted, AtRest()).tau_pg, base_.i * 0.01 * std::sin(0.5), 1e-15);
}

TEST_F(EffectTest, ExpressionMatchesTheEquivalentBuiltIn) {
  // The column_coulomb law written by hand must give the same response as the built-in.
  const Profile& profile = PaperProfile();
  const TestSpec& pulse = profile.Test("pulse");
  auto builtin = Make({{"type", "column_coulomb"}, {"params", {{"T", 0.02}}}});
  auto written = Make({{"type", "expression"},
                       {"name", "column_friction"},
                       {"target", "tau_sw"},
                       {"expr", "-T * tanh(omega_sw / w)"},
                       {"params", {{"T", 0.02}, {"w", 1e-3}}}});
  const Trace a = Simulate(profile.model.With(std::move(builtin)), pulse.excitation, 1000);
  const Trace b = Simulate(profile.model.With(std::move(written)), pulse.excitation, 1000);
  EXPECT_LE(MaxDeviation(a, b, "theta_sw").max_abs, 1e-12);
  EXPECT_LE(MaxDeviation(a, b, "T_tb").max_abs, 1e-10);
  // And the friction changed the response (the test is not vacuous).
  const Trace nominal = Simulate(profile.model, pulse.excitation, 1000);
  EXPECT_GT(MaxDeviation(a, nominal, "theta_sw").max_abs, 1e-3);
}

TEST_F(EffectTest, ExpressionReadsOtherEffectsStates) {
  // A torque on the (otherwise idle) motor DOF proportional to the LuGre bristle deflection:
  // theta_em then integrates z twice, so it moves exactly when and where z does.
  const Profile& profile = PaperProfile();
  const TestSpec& pulse = profile.Test("pulse");
  const auto make = [&](const char* expr) {
    return Make({{"type", "expression"},
                 {"name", "probe"},
                 {"target", "tau_em"},
                 {"expr", expr},
                 {"params", {{"k", 1e3}}}});
  };
  const Trace by_short = Simulate(profile.model.With(make("k * z")), pulse.excitation, 1000);
  const Trace by_full =
      Simulate(profile.model.With(make("k * lugre_worm_z")), pulse.excitation, 1000);
  EXPECT_EQ(by_short.channel("theta_em"), by_full.channel("theta_em"));
  // z > 0 while the pinion slides forward, so the motor turns forward; before the pulse, not.
  EXPECT_EQ(by_short.channel("theta_em")[50], 0.0);
  EXPECT_GT(by_short.channel("theta_em")[500], 1e-6);
  // The mechanics are untouched (the motor DOF is decoupled on the isolated bench), to the
  // integrator's accuracy: the extra state changes the step sequence.
  const Trace nominal = Simulate(profile.model, pulse.excitation, 1000);
  EXPECT_LE(MaxDeviation(by_short, nominal, "theta_sw").max_abs, 1e-6);
  // Without lugre_worm there is no z to read.
  EXPECT_THROW(profile.model.Without("lugre_worm").With(make("k * z")), InputError);
}

TEST_F(EffectTest, SensorDelayShiftsTheChannel) {
  const Profile& profile = PaperProfile();
  const TestSpec& chirp = profile.Test("chirp");
  const double tau = 0.0137;  // not a multiple of the 1 ms sample period
  const Model delayed = profile.model.With(
      Make({{"type", "sensor_delay"}, {"params", {{"tau", tau}}}, {"channel", "T_tb"}}));
  const Trace out = Simulate(delayed, chirp.excitation, 1000);
  // The undelayed model sampled at t - tau, directly.
  const std::vector<double> grid = SampleTimes(chirp.excitation.duration(), 1000);
  std::vector<double> shifted;
  for (double t : grid) {
    if (t >= tau) shifted.push_back(t - tau);
  }
  Simulation reference(profile.model, profile.model.nominal(), chirp.excitation, shifted, {});
  reference.Run();
  const Trace ref = reference.Output();
  const auto& measured = out.channel("T_tb");
  const std::size_t first = grid.size() - shifted.size();
  for (std::size_t k = 0; k < first; ++k) EXPECT_EQ(measured[k], 0.0);
  double worst = 0;
  for (std::size_t k = first; k < grid.size(); ++k) {
    worst = std::max(worst, std::abs(measured[k] - ref.channel("T_tb")[k - first]));
  }
  EXPECT_LE(worst, 2e-5);  // both within the integrator's accuracy of the exact shift
  // Other channels are not delayed.
  const Trace nominal = Simulate(profile.model, chirp.excitation, 1000);
  EXPECT_LE(MaxDeviation(out, nominal, "theta_sw").max_abs, 1e-12);
}

TEST_F(EffectTest, SensorGainScalesAndOffsets) {
  const Profile& profile = PaperProfile();
  const TestSpec& pulse = profile.Test("pulse");
  const Model gained = profile.model.With(Make({{"type", "sensor_gain"},
                                                {"params", {{"gain", 0.05}, {"offset", 0.01}}},
                                                {"channel", "T_tb"}}));
  const Trace a = Simulate(gained, pulse.excitation, 1000);
  const Trace b = Simulate(profile.model, pulse.excitation, 1000);
  for (std::size_t k = 0; k < a.num_samples(); k += 97) {
    EXPECT_NEAR(a.channel("T_tb")[k], 1.05 * b.channel("T_tb")[k] + 0.01, 1e-12);
  }
}

// A built-in effect's default parameters mean "absent" (the lab adds candidates at their
// defaults): every registered type, with its example's options but default parameters, leaves
// the response unchanged. Not lugre_worm, which the paper model already has, nor expression,
// whose parameters are the user's.
TEST_F(EffectTest, EffectsAtTheirDefaultsLeaveTheResponseUnchanged) {
  const Profile& profile = PaperProfile();
  const TestSpec& pulse = profile.Test("pulse");
  const Trace nominal = Simulate(profile.model, pulse.excitation, 1000);
  int tested = 0;
  for (const EffectType& t : EffectTypes()) {
    if (t.name == "lugre_worm" || t.name == "expression") continue;
    json j = ExampleJson(t);
    j.erase("params");
    const Trace with = Simulate(profile.model.With(Make(j)), pulse.excitation, 1000);
    EXPECT_LE(MaxDeviation(with, nominal, "theta_sw").max_abs, 1e-12) << t.name;
    EXPECT_LE(MaxDeviation(with, nominal, "T_tb").max_abs, 1e-10) << t.name;
    ++tested;
  }
  EXPECT_EQ(tested, static_cast<int>(EffectTypes().size()) - 2);
}

}  // namespace
}  // namespace epsqc
