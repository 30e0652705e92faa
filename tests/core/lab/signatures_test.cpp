// Residual signatures (core/lab/signatures.hpp) against analytic cases: each signature on a
// residual built to contain exactly the pattern it looks for, and on one that does not.

#include "core/lab/signatures.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <random>
#include <stdexcept>
#include <vector>

namespace epsqc {
namespace {

constexpr double kPi = std::numbers::pi;

// Sample times 0, dt, ..., (n-1) dt.
std::vector<double> Times(std::size_t n, double dt = 1e-3) {
  std::vector<double> t(n);
  for (std::size_t k = 0; k < n; ++k) t[k] = static_cast<double>(k) * dt;
  return t;
}

std::vector<double> Gaussian(std::size_t n, double sigma, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> g(0.0, sigma);
  std::vector<double> v(n);
  for (double& x : v) x = g(rng);
  return v;
}

// ---------------------------------------------------------------------------------------------

TEST(LargestResidualWindowsTest, FindsTheBurstsLargestFirstWithoutOverlap) {
  const std::vector<double> t = Times(10000);
  std::vector<double> r(t.size(), 0.0);
  for (std::size_t k = 2000; k < 2050; ++k) r[k] = 1.0;  // RMS 1 over [2.000, 2.049]
  for (std::size_t k = 5000; k < 5050; ++k) r[k] = 0.5;  // RMS 0.5 over [5.000, 5.049]
  const auto w = LargestResidualWindows(t, r, 0.05, 5);
  ASSERT_EQ(w.size(), 5u);
  EXPECT_NEAR(w[0].t_start, 2.0, 1e-9);
  EXPECT_NEAR(w[0].t_end, 2.049, 1e-9);
  EXPECT_NEAR(w[0].rms, 1.0, 1e-12);
  EXPECT_NEAR(w[1].t_start, 5.0, 1e-9);
  EXPECT_NEAR(w[1].rms, 0.5, 1e-12);
  for (std::size_t i = 0; i < w.size(); ++i) {
    for (std::size_t j = i + 1; j < w.size(); ++j) {
      EXPECT_TRUE(w[i].t_end < w[j].t_start || w[j].t_end < w[i].t_start)
          << "windows " << i << " and " << j << " overlap";
    }
    if (i > 0) {
      EXPECT_LE(w[i].rms, w[i - 1].rms);
    }
  }
}

TEST(LargestResidualWindowsTest, RejectsArraysOfDifferentLength) {
  EXPECT_THROW(LargestResidualWindows(Times(10), std::vector<double>(9)), std::invalid_argument);
}

// ---------------------------------------------------------------------------------------------

TEST(BinByVelocityTest, CoulombStepAtZeroVelocity) {
  // r = -F sign(v) + noise: the residual of a model that lacks a Coulomb force F.
  const std::vector<double> t = Times(20000);
  const double F = 0.03, sigma = 0.005;
  std::vector<double> v(t.size()), r = Gaussian(t.size(), sigma, 1);
  for (std::size_t k = 0; k < t.size(); ++k) {
    v[k] = std::sin(2 * kPi * 0.5 * t[k] + 0.1);
    r[k] += v[k] > 0 ? -F : F;
  }
  const VelocitySignature s = BinByVelocity(t, v, r, sigma);
  EXPECT_NEAR(s.step, -2 * F, 5 * s.step_standard_error);
  EXPECT_NEAR(s.step_in_noise, -2 * F / sigma, 0.5);
  EXPECT_LT(s.step_z, -20);
  ASSERT_EQ(s.bins.size(), 20u);
  EXPECT_NEAR(s.bins.front().mean, F, 3 * s.bins.front().standard_error + 1e-4);
  EXPECT_NEAR(s.bins.back().mean, -F, 3 * s.bins.back().standard_error + 1e-4);
  // 0.5 Hz for 20 s: 20 reversals.
  EXPECT_EQ(s.reversals, 20u);
}

TEST(BinByVelocityTest, NoStepWithoutCoulombForce) {
  const std::vector<double> t = Times(20000);
  std::vector<double> v(t.size()), r = Gaussian(t.size(), 0.005, 2);
  for (std::size_t k = 0; k < t.size(); ++k) v[k] = std::sin(2 * kPi * 0.5 * t[k] + 0.1);
  const VelocitySignature s = BinByVelocity(t, v, r, 0.005);
  EXPECT_LT(std::abs(s.step_z), 4);
  EXPECT_LT(std::abs(s.step_in_noise), 0.2);
  EXPECT_NEAR(s.burst_ratio, 1.0, 0.1);
}

TEST(BinByVelocityTest, BurstAfterReversals) {
  // Backlash-like: the residual jumps for 10 ms after each velocity reversal.
  const std::vector<double> t = Times(20000);
  std::vector<double> v(t.size()), r = Gaussian(t.size(), 0.005, 3);
  double last_reversal = -1;
  for (std::size_t k = 0; k < t.size(); ++k) {
    v[k] = std::sin(2 * kPi * 1.0 * t[k] + 0.1);
    if (k > 0 && (v[k] > 0) != (v[k - 1] > 0)) last_reversal = t[k];
    if (last_reversal >= 0 && t[k] - last_reversal < 0.01) r[k] += 0.05;
  }
  const VelocitySignature s = BinByVelocity(t, v, r, 0.005);
  EXPECT_EQ(s.reversals, 40u);
  EXPECT_GT(s.burst_ratio, 3.0);
  EXPECT_NEAR(s.burst_fraction, 40 * 0.02 / 20.0, 0.005);
}

// ---------------------------------------------------------------------------------------------

TEST(OrderSpectrumTest, PureOrderInMotorAngle) {
  // A motor turning 1.2 revolutions (not a whole number, not uniformly in time), residual
  // A sin(7 phi + 0.4) on a slow trend, plus noise.
  const std::size_t n = 5000;
  std::vector<double> phi(n), r = Gaussian(n, 0.002, 4);
  for (std::size_t k = 0; k < n; ++k) {
    const double s = static_cast<double>(k) / (n - 1);
    phi[k] = 2 * kPi * 1.2 * s * s;
    r[k] += 0.02 * std::sin(7 * phi[k] + 0.4) + 0.003 * phi[k];
  }
  const OrderSpectrum o = ComputeOrderSpectrum(phi, r, 30);
  ASSERT_EQ(o.orders.size(), 30u);
  EXPECT_EQ(o.peak_order, 7);
  EXPECT_NEAR(o.peak_amplitude, 0.02, 1e-3);
  EXPECT_NEAR(o.phase[6], 0.4, 0.05);
  EXPECT_NEAR(o.revolutions, 1.2, 1e-9);
  EXPECT_GT(o.peak_prominence, 10);
}

TEST(OrderSpectrumTest, NoiseHasNoProminentOrder) {
  const std::size_t n = 5000;
  std::vector<double> phi(n), r = Gaussian(n, 0.002, 5);
  for (std::size_t k = 0; k < n; ++k) phi[k] = 2 * kPi * 1.2 * static_cast<double>(k) / (n - 1);
  const OrderSpectrum o = ComputeOrderSpectrum(phi, r, 30);
  EXPECT_LT(o.peak_amplitude, 0.0005);
  EXPECT_LT(o.peak_prominence, 4);
}

// ---------------------------------------------------------------------------------------------

TEST(ChirpResponseTest, DelayedAndScaledChirpGivesDelayAndRatio) {
  // model = sin(2 pi a t^2); measured = 1.1 * model(t - tau): ratio 1.1, delay tau.
  const double a = 0.9, tau = 0.005;
  const std::vector<double> t = Times(10001);
  std::vector<double> model(t.size()), measured = Gaussian(t.size(), 0.005, 6);
  for (std::size_t k = 0; k < t.size(); ++k) {
    model[k] = std::sin(2 * kPi * a * t[k] * t[k]);
    const double td = std::max(0.0, t[k] - tau);
    measured[k] += 1.1 * std::sin(2 * kPi * a * td * td);
  }
  const ChirpResponse c = ComputeChirpResponse(t, measured, model, a);
  ASSERT_GT(c.frequency.size(), 50u);
  EXPECT_NEAR(c.delay, tau, 1e-4);
  EXPECT_LT(c.delay_standard_error, 1e-4);
  EXPECT_NEAR(c.mean_amplitude_ratio, 1.1, 0.01);
  // Phase difference at the highest frequency is -2 pi f tau.
  EXPECT_NEAR(c.phase_difference.back(), -2 * kPi * c.frequency.back() * tau, 0.05);
  EXPECT_GT(c.frequency.back(), 15.0);
}

TEST(ChirpResponseTest, IdenticalSignalsHaveNoDelay) {
  const double a = 0.9;
  const std::vector<double> t = Times(10001);
  std::vector<double> y(t.size());
  for (std::size_t k = 0; k < t.size(); ++k) y[k] = 0.3 * std::sin(2 * kPi * a * t[k] * t[k]);
  const ChirpResponse c = ComputeChirpResponse(t, y, y, a);
  EXPECT_NEAR(c.delay, 0.0, 1e-9);
  EXPECT_NEAR(c.mean_amplitude_ratio, 1.0, 1e-9);
}

// ---------------------------------------------------------------------------------------------

TEST(WhitenessTest, WhiteNoiseIsNotRejected) {
  const std::vector<double> r = Gaussian(5000, 1.0, 7), u = Gaussian(5000, 1.0, 8);
  const Whiteness w = ComputeWhiteness(r, u, 20);
  ASSERT_EQ(w.autocorrelation.size(), 21u);
  EXPECT_DOUBLE_EQ(w.autocorrelation[0], 1.0);
  EXPECT_EQ(w.dof, 20u);
  EXPECT_GT(w.p_value, 0.01);
  EXPECT_LT(w.max_abs_cross, 4 * w.significance_bound);
}

TEST(WhitenessTest, Ar1ResidualIsRejected) {
  // r_t = 0.5 r_{t-1} + e_t: rho_1 = 0.5, Q ~ n * 0.33, p ~ 0.
  std::vector<double> r = Gaussian(5000, 1.0, 9);
  for (std::size_t k = 1; k < r.size(); ++k) r[k] += 0.5 * r[k - 1];
  const Whiteness w = ComputeWhiteness(r, Gaussian(5000, 1.0, 10), 20);
  EXPECT_NEAR(w.autocorrelation[1], 0.5, 0.05);
  EXPECT_NEAR(w.autocorrelation[2], 0.25, 0.05);
  EXPECT_LT(w.p_value, 1e-10);
}

TEST(WhitenessTest, CrossCorrelationPeaksAtTheLagOfTheInput) {
  // r_t = u_{t-3} + noise: c_k peaks at k = +3 (the input leads the residual).
  const std::vector<double> u = Gaussian(5000, 1.0, 11);
  std::vector<double> r = Gaussian(5000, 0.5, 12);
  for (std::size_t k = 3; k < r.size(); ++k) r[k] += u[k - 3];
  const Whiteness w = ComputeWhiteness(r, u, 10);
  ASSERT_EQ(w.cross_lags.size(), 21u);
  std::size_t best = 0;
  for (std::size_t k = 0; k < w.cross_correlation.size(); ++k) {
    if (std::abs(w.cross_correlation[k]) > std::abs(w.cross_correlation[best])) best = k;
  }
  EXPECT_EQ(w.cross_lags[best], 3);
  EXPECT_NEAR(w.cross_correlation[best], 1 / std::sqrt(1.25), 0.03);
}

// ---------------------------------------------------------------------------------------------

TEST(ShoelaceTest, CircleAndSquare) {
  const double R = 0.3;
  std::vector<double> x, y;
  for (int k = 0; k < 2000; ++k) {
    x.push_back(1 + R * std::cos(2 * kPi * k / 2000));
    y.push_back(-2 + R * std::sin(2 * kPi * k / 2000));
  }
  EXPECT_NEAR(ShoelaceArea(x, y), kPi * R * R, 1e-5);  // counter-clockwise: positive
  std::reverse(x.begin(), x.end());
  std::reverse(y.begin(), y.end());
  EXPECT_NEAR(ShoelaceArea(x, y), -kPi * R * R, 1e-5);
  EXPECT_DOUBLE_EQ(ShoelaceArea(std::vector<double>{0, 2, 2, 0}, std::vector<double>{0, 0, 3, 3}),
                   6.0);
}

TEST(ShoelaceTest, LoopIsDecimatedButAreaUsesAllSamples) {
  std::vector<double> x, y;
  for (int k = 0; k < 10000; ++k) {
    x.push_back(std::cos(2 * kPi * k / 10000));
    y.push_back(std::sin(2 * kPi * k / 10000));
  }
  const HysteresisLoop loop = ComputeLoop(x, y, 2000);
  EXPECT_LE(loop.x.size(), 2000u);
  EXPECT_GE(loop.x.size(), 1000u);
  EXPECT_NEAR(loop.area, kPi, 1e-6);
}

}  // namespace
}  // namespace epsqc
