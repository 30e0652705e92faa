// Integrators: divergence is reported, auto stays accurate where rk4 cannot, runs are
// deterministic, and the measured excitation reproduces the pulse it was sampled from.

#include "core/sim/simulator.hpp"

#include <gtest/gtest.h>

#include "core/common/error.hpp"
#include "tests/support/test_util.hpp"

namespace epsqc {
namespace {

using testing::MaxDeviation;
using testing::PaperProfile;

// A pulse of 0.25 N*m drives the pinion to ~1.8 rad/s, sliding speed |v| ~ 0.37 m/s, beyond
// the ~0.28 m/s where fixed-step RK4 at 1e-4 s goes unstable on the bristle state (spec §4).
Excitation LargePulse() { return Excitation::Pulse(0.25, 0.1, 0.5, 1.0); }

TEST(Divergence, Rk4AtPaperStepReportsDivergenceOnLargePulse) {
  SimulationOptions rk4;
  rk4.integrator = IntegratorKind::kRk4;
  rk4.step = 1e-4;
  try {
    Simulate(PaperProfile().model, LargePulse(), 1000, rk4);
    FAIL() << "rk4 at 1e-4 s should diverge";
  } catch (const NumericalError& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("diverged at t = "), std::string::npos) << what;
    EXPECT_GT(e.time(), 0.1);  // after the pulse starts
    EXPECT_LT(e.time(), 0.6);
    EXPECT_NE(e.state().find("lugre_worm"), std::string::npos) << e.state();
    EXPECT_NE(what.find("--integrator auto"), std::string::npos) << what;
  }
}

TEST(Divergence, AutoStaysAccurateOnLargePulse) {
  const Model& model = PaperProfile().model;
  const Trace out = Simulate(model, LargePulse(), 1000);
  // Sliding speed really exceeds 0.3 m/s.
  const auto& w = out.channel("omega_pg");
  const double w_max = *std::max_element(w.begin(), w.end());
  const BaseParams b = MakeBaseParams(model.nominal());
  EXPECT_GT(b.r_worm * b.i * w_max / b.cos_gamma, 0.3);
  // Check against rk4 at a step 100x smaller, well inside its stability limit (its O(h) error
  // at the pulse edges is then ~1e-7 rad).
  SimulationOptions fine;
  fine.integrator = IntegratorKind::kRk4;
  fine.step = 1e-6;
  const Trace ref = Simulate(model, LargePulse(), 1000, fine);
  EXPECT_LE(MaxDeviation(out, ref, "theta_sw").max_abs, 1e-6);
  EXPECT_LE(MaxDeviation(out, ref, "T_tb").max_abs, 1e-5);
}

TEST(Simulation, RunsAreDeterministic) {
  const TestSpec& chirp = PaperProfile().Test("chirp");
  const Trace a = Simulate(PaperProfile().model, chirp.excitation, 1000);
  const Trace b = Simulate(PaperProfile().model, chirp.excitation, 1000);
  EXPECT_EQ(a.columns, b.columns);
}

TEST(Simulation, OutputHasTheInterfaceChannelsInSi) {
  const TestSpec& pulse = PaperProfile().Test("pulse");
  const Trace out = Simulate(PaperProfile().model, pulse.excitation, pulse.sample_rate);
  for (const char* c : {"t", "T_in", "theta_sw", "theta_pg", "x_r", "T_tb", "alpha_sw", "z"}) {
    EXPECT_TRUE(out.has_channel(c)) << c;
  }
  EXPECT_EQ(out.channel_names.front(), "t");
  EXPECT_EQ(out.num_samples(), 2001u);
  // T_tb is k_tb * (theta_sw - theta_pg) at every sample.
  const double k_tb = PaperProfile().model.nominal()[2];
  for (std::size_t k = 0; k < out.num_samples(); k += 50) {
    EXPECT_NEAR(out.channel("T_tb")[k],
                k_tb * (out.channel("theta_sw")[k] - out.channel("theta_pg")[k]), 1e-12);
  }
}

TEST(Simulation, MeasuredExcitationReproducesTheSampledPulse) {
  // A measured T_in is interpolated linearly: a 1 kHz pulse becomes ramps of 1 ms at its edges,
  // so the response differs from the ideal pulse by a little. With a trace sampled at 100 kHz
  // the ramps are 10 us and the responses agree closely.
  const TestSpec& pulse = PaperProfile().Test("pulse");
  const double rate = 1e5;
  const std::vector<double> t = SampleTimes(pulse.excitation.duration(), rate);
  std::vector<double> T_in;
  for (double x : t) T_in.push_back(pulse.excitation.Torque(x));
  const Excitation measured = Excitation::Measured(t, T_in);
  EXPECT_EQ(measured.num_segments(), t.size() - 1);
  const std::vector<double> grid = SampleTimes(pulse.excitation.duration(), 1000);
  Simulation a(PaperProfile().model, {}, measured, grid, {});
  a.Run();
  const Trace ideal = Simulate(PaperProfile().model, pulse.excitation, 1000);
  const Trace driven = a.Output();
  EXPECT_LE(MaxDeviation(driven, ideal, "theta_sw").max_abs, 2e-5);
  // Both integrators agree on the same measured input.
  SimulationOptions rk4;
  rk4.integrator = IntegratorKind::kRk4;
  rk4.step = 1e-5;
  Simulation b(PaperProfile().model, {}, measured, grid, rk4);
  b.Run();
  EXPECT_LE(MaxDeviation(driven, b.Output(), "theta_sw").max_abs, 1e-7);
}

TEST(Simulation, AutoStepsExactlyOntoPulseEdges) {
  // Moving the pulse edge by a tiny amount moves the response by a tiny amount: a stepper that
  // smeared the edge over a step would not show this continuity at 1e-9.
  const Model& model = PaperProfile().model;
  const Trace a = Simulate(model, Excitation::Pulse(0.1, 0.1, 0.5, 2.0), 1000);
  const Trace b = Simulate(model, Excitation::Pulse(0.1, 0.1 + 1e-9, 0.5, 2.0), 1000);
  // An input shorter by 1e-9 s changes theta_sw by ~omega * 1e-9 ~ 1e-9 rad.
  EXPECT_LE(MaxDeviation(a, b, "theta_sw").max_abs, 5e-8);
}

TEST(Simulation, RejectsSampleTimesOutsideTheTest) {
  const TestSpec& pulse = PaperProfile().Test("pulse");
  EXPECT_THROW(Simulation(PaperProfile().model, {}, pulse.excitation, {0.0, 2.5}, {}), InputError);
}

TEST(Simulation, StatsCountTheWork) {
  const TestSpec& chirp = PaperProfile().Test("chirp");
  SimulationStats stats;
  Simulate(PaperProfile().model, chirp.excitation, 1000, {}, {}, &stats);
  EXPECT_GT(stats.steps, 100);
  EXPECT_GT(stats.rhs_evaluations, 6 * stats.steps);
  SimulationOptions rk4;
  rk4.integrator = IntegratorKind::kRk4;
  Simulate(PaperProfile().model, chirp.excitation, 1000, rk4, {}, &stats);
  EXPECT_EQ(stats.steps, 100000);
}

// A work budget stops a run at the same step on any machine: the meter charges attempted steps
// (a RODAS4 step counts kRosenbrockStepWork), a run past the limit throws WorkBudgetExceeded
// (a DeadlineExceeded), and a meter that does not stop the run leaves its output untouched.
TEST(Simulation, AWorkBudgetStopsTheRunAtTheSameStepEveryTime) {
  const Model& model = PaperProfile().model;
  const TestSpec& chirp = PaperProfile().Test("chirp");
  const std::vector<double> times = SampleTimes(chirp.excitation.duration(), 1000);
  auto run = [&](WorkMeter* meter) {
    SimulationOptions o;
    o.work = meter;
    Simulation sim(model, model.nominal(), chirp.excitation, times, o);
    sim.Run();
    return std::pair{sim.Output(), sim.stats()};
  };
  WorkMeter unlimited;
  const auto [metered, stats] = run(&unlimited);
  const auto [plain, plain_stats] = run(nullptr);
  EXPECT_EQ(metered.columns, plain.columns);
  EXPECT_GT(stats.jacobians, 0);  // the friction makes it switch to RODAS4 at low speed
  EXPECT_EQ(unlimited.used.load(),
            stats.steps + stats.rejected_steps + (kRosenbrockStepWork - 1) * stats.jacobians);
  // Half the work: stopped, at a point that does not change from one run to the next.
  std::vector<long> stopped_at;
  for (int k = 0; k < 2; ++k) {
    WorkMeter half(unlimited.used / 2);
    EXPECT_THROW(run(&half), WorkBudgetExceeded);
    EXPECT_GT(half.used.load(), half.limit);
    // checked every 64 attempted steps (the steps rejected on the way count too)
    EXPECT_LE(half.used.load(), half.limit + 2 * 64 * kRosenbrockStepWork);
    stopped_at.push_back(half.used);
  }
  EXPECT_EQ(stopped_at[0], stopped_at[1]);
  // Several runs share one meter: the second starts with what the first used.
  WorkMeter shared(unlimited.used + unlimited.used / 2);
  run(&shared);
  EXPECT_THROW(run(&shared), DeadlineExceeded);
}

}  // namespace
}  // namespace epsqc
