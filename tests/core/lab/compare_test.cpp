// `RunCompare` on the real pipeline: synthetic units (tests/support/lab_util.hpp) whose truth is
// the paper model plus one hidden effect, with seeded station noise. Each signature must point to
// the effect it is built for, and stay quiet when the model is the truth.

#include "core/lab/compare.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "tests/support/lab_util.hpp"

namespace epsqc {
namespace {

using testing::SyntheticUnit;
using testing::WithEffect;

const Profile& Paper() {
  static const Profile p =
      LoadProfile(std::string(EPSQC_SOURCE_DIR) + "/profiles/sp-eps-paper.json");
  return p;
}

CompareReport CompareWithHidden(const nlohmann::json& effect, std::uint64_t seed) {
  return RunCompare(Paper(), SyntheticUnit(Paper(), WithEffect(Paper().model, effect), seed));
}

const ChannelComparison& Channel(const CompareReport& r, const std::string& test,
                                 const std::string& channel) {
  for (const TraceComparison& tc : r.traces) {
    if (tc.test != test) continue;
    for (const ChannelComparison& cc : tc.channels) {
      if (cc.channel == channel) return cc;
    }
  }
  throw std::out_of_range(test + "/" + channel);
}

class CompareTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    clean_ = new CompareReport(RunCompare(Paper(), SyntheticUnit(Paper(), Paper().model, 1)));
  }
  static void TearDownTestSuite() {
    delete clean_;
    clean_ = nullptr;
  }
  static const CompareReport& Clean() { return *clean_; }
  static inline CompareReport* clean_ = nullptr;
};

TEST_F(CompareTest, ModelPlusNoiseIsDownToTheNoiseAndWhite) {
  const CompareReport& r = Clean();
  EXPECT_EQ(r.profile, "sp-eps-paper");
  EXPECT_DOUBLE_EQ(r.gear_ratio, 24.0);
  EXPECT_NEAR(r.noise.at("T_tb"), 0.005, 0.0005);
  EXPECT_NEAR(r.noise.at("theta_sw"), 0.0005, 0.00005);
  ASSERT_EQ(r.traces.size(), 2u);
  for (const TraceComparison& tc : r.traces) {
    ASSERT_EQ(tc.channels.size(), 2u);
    for (const ChannelComparison& cc : tc.channels) {
      SCOPED_TRACE(tc.test + " " + cc.channel);
      EXPECT_NEAR(cc.deviation.ratio, 1.0, 0.1);
      EXPECT_GT(cc.whiteness.p_value, 0.001);
      EXPECT_LT(std::abs(cc.vs_omega_pg.step_z), 4.0);
      EXPECT_EQ(cc.worst_windows.size(), 5u);
      if (cc.chirp) {
        EXPECT_NEAR(cc.chirp->mean_amplitude_ratio, 1.0, 0.01);
        EXPECT_LT(std::abs(cc.chirp->delay), 2e-4);
      }
    }
    EXPECT_EQ(tc.channels[0].chirp.has_value(), tc.test == "chirp");
  }
}

TEST_F(CompareTest, CoggingShowsItsOrder) {
  // The residual sees the cogging torque through the wheel's ~11 Hz resonance; low orders keep
  // N * motor speed away from it (docs/model-lab.md), and are found in both tests.
  const CompareReport r = CompareWithHidden(
      {{"type", "motor_cogging"}, {"params", {{"A", 0.002}, {"N", 3}, {"phi", 0.3}}}}, 3);
  for (const char* test : {"pulse", "chirp"}) {
    const OrderSpectrum& o = Channel(r, test, "T_tb").motor_orders;
    EXPECT_EQ(o.peak_order, 3) << test;
    EXPECT_GT(o.peak_prominence, 2 * Channel(Clean(), test, "T_tb").motor_orders.peak_prominence)
        << test;
  }
  const CompareReport r6 = CompareWithHidden(
      {{"type", "motor_cogging"}, {"params", {{"A", 0.002}, {"N", 6}, {"phi", 0.3}}}}, 5);
  EXPECT_EQ(Channel(r6, "chirp", "T_tb").motor_orders.peak_order, 6);
}

TEST_F(CompareTest, SensorDelayGivesTheEquivalentDelay) {
  const CompareReport r = CompareWithHidden(
      {{"type", "sensor_delay"}, {"channel", "T_tb"}, {"params", {{"tau", 0.005}}}}, 7);
  const ChirpResponse& c = *Channel(r, "chirp", "T_tb").chirp;
  EXPECT_NEAR(c.delay, 0.005, 0.0005);
  EXPECT_NEAR(c.mean_amplitude_ratio, 1.0, 0.02);
  // theta_sw is not delayed.
  EXPECT_LT(std::abs(Channel(r, "chirp", "theta_sw").chirp->delay), 3e-4);
}

TEST_F(CompareTest, ColumnCoulombIsAStepAtZeroVelocity) {
  const CompareReport r =
      CompareWithHidden({{"type", "column_coulomb"}, {"params", {{"T", 0.02}}}}, 9);
  const VelocitySignature& s = Channel(r, "pulse", "T_tb").vs_omega_pg;
  const VelocitySignature& clean = Channel(Clean(), "pulse", "T_tb").vs_omega_pg;
  // A missing friction torque -T sign(omega) on the wheel: T_tb measured is below the model's
  // when the column turns forward, above it backward.
  EXPECT_LT(s.step_in_noise, -2.0);
  EXPECT_LT(s.step_z, -8.0);
  EXPECT_GT(std::abs(s.step_z), 5 * std::abs(clean.step_z));
}

TEST_F(CompareTest, RackBacklashBurstsAfterReversals) {
  const CompareReport r =
      CompareWithHidden({{"type", "rack_backlash"}, {"params", {{"b", 0.0087}}}}, 11);
  const VelocitySignature& s = Channel(r, "chirp", "T_tb").vs_v_r;
  const VelocitySignature& clean = Channel(Clean(), "chirp", "T_tb").vs_v_r;
  EXPECT_GT(s.reversals, 100u);
  EXPECT_GT(s.burst_ratio, clean.burst_ratio + 0.08);
  EXPECT_NEAR(clean.burst_ratio, 1.0, 0.05);
  EXPECT_LT(Channel(r, "chirp", "T_tb").whiteness.p_value, 1e-6);
}

TEST_F(CompareTest, JsonHasTheDocumentedKeys) {
  const nlohmann::json j = CompareToJson(Clean());
  EXPECT_EQ(j["schema"], "epsqc.compare/1");
  EXPECT_EQ(j["traces"].size(), 2u);
  const auto& ch = j["traces"][1]["channels"]["T_tb"];
  for (const char* key : {"rms", "max_abs", "t_max", "fit_percent", "noise", "ratio",
                          "worst_windows", "velocity", "motor_orders", "whiteness", "chirp"}) {
    EXPECT_TRUE(ch.contains(key)) << key;
  }
  EXPECT_TRUE(ch["chirp"].contains("delay"));
  EXPECT_TRUE(j["traces"][0]["channels"]["T_tb"]["chirp"].is_null());
  EXPECT_EQ(ch["motor_orders"]["orders"].size(), 30u);
  EXPECT_TRUE(j["traces"][0]["hysteresis"].contains("area_measured"));
  const std::string text = CompareToText(Clean());
  EXPECT_NE(text.find("Ljung-Box"), std::string::npos);
  EXPECT_NE(text.find("chirp-2.csv"), std::string::npos);
}

}  // namespace
}  // namespace epsqc
