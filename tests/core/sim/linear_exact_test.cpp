// The frictionless model is linear: x' = A x + B T_in. On the pulse test T_in is piecewise
// constant, so the exact solution over each sample interval is the matrix exponential of the
// augmented system [[A, B u], [0, 0]]. A and B are built here from docs/model.md §2-3 directly,
// independently of the simulator's code.
//
// Also: energy balance on the frictionless pulse, input work = kinetic + potential + dissipated.

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <unsupported/Eigen/MatrixFunctions>

#include "core/sim/simulator.hpp"
#include "tests/support/test_util.hpp"

namespace epsqc {
namespace {

using testing::PaperProfile;

// Paper parameters, straight from the profile JSON (SI).
struct Params {
  double J_sw, h_sw, k_tb, J_pg, h_pg, i, J_em, h_em, m_r, k_r, h_r, r;
};

Params ReadParams() {
  const auto j = ProfileToJson(PaperProfile())["model"]["parameters"];
  return {j["J_sw"], j["h_sw"], j["k_tb"], j["J_pg"], j["h_pg"], j["i"],
          j["J_em"], j["h_em"], j["m_r"],  j["k_r"],  j["h_r"],  j["r"]};
}

TEST(LinearExact, FrictionlessPulseMatchesMatrixExponential) {
  const Params p = ReadParams();
  // M q'' + D q' + K q = Q with Q = (0, i*T_in, 0, 0) on the isolated bench.
  Eigen::Matrix4d M = Eigen::Vector4d(p.J_sw, p.J_pg, p.m_r, p.J_em).asDiagonal();
  Eigen::Matrix4d D = Eigen::Vector4d(p.h_sw, p.h_pg, p.h_r, p.h_em).asDiagonal();
  Eigen::Matrix4d K;
  K << p.k_tb, -p.k_tb, 0, 0,                    //
      -p.k_tb, p.k_tb + p.k_r, -p.k_r / p.r, 0,  //
      0, -p.k_r / p.r, p.k_r / (p.r * p.r), 0,   //
      0, 0, 0, 0;
  Eigen::Matrix<double, 8, 8> A = Eigen::Matrix<double, 8, 8>::Zero();
  A.block<4, 4>(0, 4).setIdentity();
  A.block<4, 4>(4, 0) = -M.inverse() * K;
  A.block<4, 4>(4, 4) = -M.inverse() * D;
  Eigen::Matrix<double, 8, 1> B = Eigen::Matrix<double, 8, 1>::Zero();
  B(5) = p.i / p.J_pg;

  const TestSpec& pulse = PaperProfile().Test("pulse");
  const double dt = 1.0 / pulse.sample_rate;
  SimulationOptions tight;
  tight.tolerance = 1e-11;
  const Trace sim = Simulate(PaperProfile().model.Without("lugre_worm"), pulse.excitation,
                             pulse.sample_rate, tight);
  const Trace sim_default =
      Simulate(PaperProfile().model.Without("lugre_worm"), pulse.excitation, pulse.sample_rate);

  Eigen::Matrix<double, 9, 1> x = Eigen::Matrix<double, 9, 1>::Zero();
  x(8) = 1.0;
  double worst = 0.0, worst_default = 0.0, worst_T_tb = 0.0;
  const auto& t = sim.channel("t");
  for (std::size_t k = 0; k + 1 < t.size(); ++k) {
    // T_in on [t_k, t_k+1): pulse edges (0.1 s, 0.6 s) fall on sample times.
    const double u = pulse.excitation.Torque(t[k]);
    Eigen::Matrix<double, 9, 9> aug = Eigen::Matrix<double, 9, 9>::Zero();
    aug.block<8, 8>(0, 0) = A;
    aug.block<8, 1>(0, 8) = B * u;
    x = (aug * dt).exp() * x;
    const std::size_t n = k + 1;
    for (const auto& [channel, index] :
         {std::pair<const char*, int>{"theta_sw", 0}, {"theta_pg", 1}, {"theta_em", 3}}) {
      worst = std::max(worst, std::abs(sim.channel(channel)[n] - x(index)));
      worst_default = std::max(worst_default, std::abs(sim_default.channel(channel)[n] - x(index)));
    }
    // Rack travel in pinion radians (x_r / r), so that 1e-8 means the same as for angles.
    worst = std::max(worst, std::abs(sim.channel("x_r")[n] - x(2)) / p.r);
    worst_T_tb = std::max(worst_T_tb, std::abs(sim.channel("T_tb")[n] - p.k_tb * (x(0) - x(1))));
  }
  EXPECT_LE(worst, 1e-8);
  EXPECT_LE(worst_T_tb, 1e-8 * p.k_tb);
  // The default tolerance stays within the accuracy promised for the references.
  EXPECT_LE(worst_default, 1e-6);
  // Sanity: the solution is not trivially zero.
  EXPECT_GT(x(0), 0.3);
}

// Composite Simpson rule over samples t0..tn with an even number of equal intervals.
double Simpson(const std::vector<double>& f, std::size_t begin, std::size_t end, double h) {
  double sum = f[begin] + f[end];
  for (std::size_t k = begin + 1; k < end; ++k) sum += ((k - begin) % 2 == 1 ? 4.0 : 2.0) * f[k];
  return sum * h / 3.0;
}

TEST(EnergyBalance, FrictionlessPulseConservesEnergy) {
  const Params p = ReadParams();
  const TestSpec& pulse = PaperProfile().Test("pulse");
  const Model model = PaperProfile().model.Without("lugre_worm");
  // Sampled at 20 kHz so that Simpson's rule is exact to ~1e-10; the pulse edges (0.1 s, 0.6 s)
  // fall on samples, and each smooth piece has an even number of intervals.
  const double rate = 20000.0;
  const double h = 1.0 / rate;
  SimulationOptions options;
  options.tolerance = 1e-9;
  const Trace s = Simulate(model, pulse.excitation, rate, options);
  const auto& w_sw = s.channel("omega_sw");
  const auto& w_pg = s.channel("omega_pg");
  const auto& v_r = s.channel("v_r");
  const auto& w_em = s.channel("omega_em");
  const auto& T_in = s.channel("T_in");
  const std::size_t n = w_sw.size();
  std::vector<double> input_power(n), dissipation(n);
  for (std::size_t k = 0; k < n; ++k) {
    // Power into the pinion: i*T_in*omega_pg [W]. T_in is right-continuous at the samples, so
    // the "on" piece [0.1, 0.6] is integrated with its own value at both ends below.
    input_power[k] = p.i * T_in[k] * w_pg[k];
    dissipation[k] = p.h_sw * w_sw[k] * w_sw[k] + p.h_pg * w_pg[k] * w_pg[k] +
                     p.h_r * v_r[k] * v_r[k] + p.h_em * w_em[k] * w_em[k];
  }
  const std::size_t on = 2000, off = 12000;  // samples at 0.1 s and 0.6 s
  ASSERT_NEAR(s.channel("t")[on], 0.1, 1e-12);
  ASSERT_NEAR(s.channel("t")[off], 0.6, 1e-12);
  input_power[off] = p.i * pulse.excitation.amplitude() * w_pg[off];  // left limit at 0.6 s
  const double work = Simpson(input_power, on, off, h);
  const double dissipated = Simpson(dissipation, 0, n - 1, h);
  const std::size_t e = n - 1;
  const double kinetic = 0.5 * (p.J_sw * w_sw[e] * w_sw[e] + p.J_pg * w_pg[e] * w_pg[e] +
                                p.m_r * v_r[e] * v_r[e] + p.J_em * w_em[e] * w_em[e]);
  const double twist = s.channel("theta_sw")[e] - s.channel("theta_pg")[e];
  const double delta = s.channel("theta_pg")[e] - s.channel("x_r")[e] / p.r;
  const double potential = 0.5 * p.k_tb * twist * twist + 0.5 * p.k_r * delta * delta;
  ASSERT_GT(work, 0.0);
  EXPECT_NEAR((kinetic + potential + dissipated) / work, 1.0, 1e-6)
      << "work " << work << " J, kinetic " << kinetic << ", potential " << potential
      << ", dissipated " << dissipated;
}

}  // namespace
}  // namespace epsqc
