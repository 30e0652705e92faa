#include "core/lab/signatures.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <boost/math/distributions/chi_squared.hpp>
#include <cmath>
#include <numbers>
#include <stdexcept>
#include <string>

namespace epsqc {
namespace {

constexpr double kPi = std::numbers::pi;

void RequireSameSize(std::span<const double> a, std::span<const double> b, const char* what) {
  if (a.size() != b.size()) {
    throw std::invalid_argument(std::string(what) + ": arrays of different length (" +
                                std::to_string(a.size()) + " and " + std::to_string(b.size()) +
                                ")");
  }
}

// Quantile q in [0, 1] of the values (nearest rank); 0 for no values.
double Quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  const auto k = static_cast<std::size_t>(std::clamp(q, 0.0, 1.0) * (v.size() - 1) + 0.5);
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  return v[k];
}

// Running mean and variance (Welford), for bin statistics.
struct Moments {
  std::size_t n = 0;
  double mean = 0, m2 = 0;
  void Add(double x) {
    ++n;
    const double d = x - mean;
    mean += d / static_cast<double>(n);
    m2 += d * (x - mean);
  }
  // Standard error of the mean s / sqrt(n), s the sample standard deviation.
  double StandardError() const {
    return n < 2 ? 0.0 : std::sqrt(m2 / static_cast<double>(n - 1) / static_cast<double>(n));
  }
};

// Wraps an angle to (-pi, pi].
double WrapPi(double a) {
  a = std::remainder(a, 2 * kPi);
  return a <= -kPi ? a + 2 * kPi : a;
}

}  // namespace

// ---------------------------------------------------------------------------------------------

std::vector<ResidualWindow> LargestResidualWindows(std::span<const double> t,
                                                   std::span<const double> residual, double window,
                                                   std::size_t count) {
  RequireSameSize(t, residual, "LargestResidualWindows");
  const std::size_t n = t.size();
  std::vector<ResidualWindow> out;
  if (n < 2 || count == 0) return out;
  const double dt = (t.back() - t.front()) / static_cast<double>(n - 1);
  const std::size_t w =
      std::clamp<std::size_t>(static_cast<std::size_t>(std::llround(window / dt)), 1, n);
  // prefix[k] = sum_{j<k} r_j^2, so a window's mean square is one difference.
  std::vector<double> prefix(n + 1, 0.0);
  for (std::size_t k = 0; k < n; ++k) prefix[k + 1] = prefix[k] + residual[k] * residual[k];
  const std::size_t starts = n - w + 1;
  std::vector<std::size_t> order(starts);
  for (std::size_t k = 0; k < starts; ++k) order[k] = k;
  auto mean_square = [&](std::size_t k) { return (prefix[k + w] - prefix[k]) / w; };
  std::stable_sort(order.begin(), order.end(),
                   [&](std::size_t a, std::size_t b) { return mean_square(a) > mean_square(b); });
  // Greedy: a window is taken unless it overlaps one already taken (starts closer than w).
  std::vector<std::size_t> taken;
  for (std::size_t k : order) {
    if (out.size() == count) break;
    const bool overlaps = std::any_of(taken.begin(), taken.end(),
                                      [&](std::size_t j) { return (k > j ? k - j : j - k) < w; });
    if (overlaps) continue;
    taken.push_back(k);
    out.push_back({t[k], t[k + w - 1], std::sqrt(std::max(0.0, mean_square(k)))});
  }
  return out;
}

// ---------------------------------------------------------------------------------------------

VelocitySignature BinByVelocity(std::span<const double> t, std::span<const double> velocity,
                                std::span<const double> residual, double noise,
                                const VelocitySignatureOptions& options) {
  RequireSameSize(t, velocity, "BinByVelocity");
  RequireSameSize(t, residual, "BinByVelocity");
  VelocitySignature out;
  const std::size_t n = t.size();
  if (n < 2 || options.bins == 0) return out;
  std::vector<double> abs_v(n);
  for (std::size_t k = 0; k < n; ++k) abs_v[k] = std::abs(velocity[k]);
  // v_max: a high percentile rather than the maximum, so one spike does not squash the bins.
  out.v_max = Quantile(abs_v, 0.98);
  if (!(out.v_max > 0)) return out;

  // Bins of equal width over [-v_max, v_max]; samples beyond go to the outer bins.
  const double width = 2 * out.v_max / static_cast<double>(options.bins);
  std::vector<Moments> bins(options.bins);
  for (std::size_t k = 0; k < n; ++k) {
    const double pos = (velocity[k] + out.v_max) / width;
    const auto b = static_cast<std::size_t>(
        std::clamp(std::floor(pos), 0.0, static_cast<double>(options.bins - 1)));
    bins[b].Add(residual[k]);
  }
  for (std::size_t b = 0; b < options.bins; ++b) {
    const double lo = -out.v_max + width * static_cast<double>(b);
    out.bins.push_back({lo, lo + width, bins[b].n, bins[b].mean, bins[b].StandardError()});
  }

  // Step at v = 0: a Coulomb force -F sign(v) shifts the residual by a constant of opposite
  // sign on each side of zero velocity; near zero the smooth (viscous) part of the residual
  // is small, so the difference of the two one-sided means isolates the jump.
  const double v_near = options.near_zero * out.v_max;
  Moments plus, minus;
  for (std::size_t k = 0; k < n; ++k) {
    if (velocity[k] > 0 && velocity[k] <= v_near) plus.Add(residual[k]);
    if (velocity[k] < 0 && velocity[k] >= -v_near) minus.Add(residual[k]);
  }
  if (plus.n >= 2 && minus.n >= 2) {
    out.step = plus.mean - minus.mean;
    out.step_standard_error = std::hypot(plus.StandardError(), minus.StandardError());
    out.step_in_noise = noise > 0 ? out.step / noise : 0.0;
    out.step_z = out.step_standard_error > 0 ? out.step / out.step_standard_error : 0.0;
  }

  // Reversals: sign changes of v, counted only between samples outside the dead band.
  const double dead = options.dead_band * out.v_max;
  std::vector<bool> in_burst(n, false);
  int last_sign = 0;
  for (std::size_t k = 0; k < n; ++k) {
    if (std::abs(velocity[k]) <= dead) continue;
    const int sign = velocity[k] > 0 ? 1 : -1;
    if (last_sign != 0 && sign != last_sign) {
      ++out.reversals;
      // Mark burst_window seconds from the reversal on.
      for (std::size_t j = k; j < n && t[j] - t[k] < options.burst_window; ++j) in_burst[j] = true;
    }
    last_sign = sign;
  }
  double sum_burst = 0, sum_else = 0;
  std::size_t n_burst = 0;
  for (std::size_t k = 0; k < n; ++k) {
    const double r2 = residual[k] * residual[k];
    if (in_burst[k]) {
      sum_burst += r2;
      ++n_burst;
    } else {
      sum_else += r2;
    }
  }
  const std::size_t n_else = n - n_burst;
  out.burst_fraction = static_cast<double>(n_burst) / static_cast<double>(n);
  if (n_burst > 0) out.burst_rms = std::sqrt(sum_burst / static_cast<double>(n_burst));
  if (n_else > 0) out.elsewhere_rms = std::sqrt(sum_else / static_cast<double>(n_else));
  if (n_burst > 0 && out.elsewhere_rms > 0) out.burst_ratio = out.burst_rms / out.elsewhere_rms;
  return out;
}

// ---------------------------------------------------------------------------------------------

OrderSpectrum ComputeOrderSpectrum(std::span<const double> angle, std::span<const double> residual,
                                   int max_order) {
  RequireSameSize(angle, residual, "ComputeOrderSpectrum");
  OrderSpectrum out;
  const std::size_t n = angle.size();
  if (n < 8 || max_order < 1) return out;
  const auto [lo, hi] = std::minmax_element(angle.begin(), angle.end());
  out.revolutions = (*hi - *lo) / (2 * kPi);
  // Centre the angle so the trend column c1 * phi stays well conditioned.
  const double phi0 = 0.5 * (*hi + *lo);
  // Weight of sample k: the angle it stands for, |phi_{k+1} - phi_{k-1}| / 2, so that the sums
  // approximate integrals over the angle travelled (an order analysis in the angle domain);
  // samples at rest carry no information about angle and get (almost) none.
  std::vector<double> weight(n);
  double total = 0;
  for (std::size_t k = 0; k < n; ++k) {
    weight[k] = 0.5 * std::abs(angle[std::min(k + 1, n - 1)] - angle[k > 0 ? k - 1 : 0]);
    total += weight[k];
  }
  if (!(total > 0)) return out;
  for (double& w : weight) w = w / total * static_cast<double>(n) + 1e-9;
  for (int order = 1; order <= max_order; ++order) {
    // Normal equations of r ~ c0 + c1 (phi - phi0) + a cos(N phi) + b sin(N phi).
    Eigen::Matrix4d ata = Eigen::Matrix4d::Zero();
    Eigen::Vector4d atr = Eigen::Vector4d::Zero();
    for (std::size_t k = 0; k < n; ++k) {
      const double np = order * angle[k];
      const Eigen::Vector4d row(1.0, angle[k] - phi0, std::cos(np), std::sin(np));
      const double w = weight[k];
      ata.noalias() += w * row * row.transpose();
      atr.noalias() += w * row * residual[k];
    }
    // A travel too short for this order makes cos/sin nearly collinear with the trend: the
    // decomposition then reports it and the order is given amplitude 0 rather than a blow-up.
    const Eigen::LDLT<Eigen::Matrix4d> ldlt(ata);
    const Eigen::Vector4d c = ldlt.solve(atr);
    const bool ok = ldlt.info() == Eigen::Success && c.allFinite() &&
                    ldlt.vectorD().cwiseAbs().minCoeff() > 1e-9 * ata.diagonal().maxCoeff();
    out.orders.push_back(order);
    out.amplitude.push_back(ok ? std::hypot(c[2], c[3]) : 0.0);
    out.phase.push_back(ok ? std::atan2(c[2], c[3]) : 0.0);
  }
  const auto peak = std::max_element(out.amplitude.begin(), out.amplitude.end());
  if (*peak > 0) {
    const std::size_t p = static_cast<std::size_t>(peak - out.amplitude.begin());
    out.peak_order = out.orders[p];
    out.peak_amplitude = *peak;
    std::vector<double> others;
    for (std::size_t k = 0; k < out.amplitude.size(); ++k) {
      if (k != p) others.push_back(out.amplitude[k]);
    }
    const double median = Quantile(others, 0.5);
    out.peak_prominence = median > 0 ? *peak / median : 0.0;
  }
  return out;
}

// ---------------------------------------------------------------------------------------------

namespace {

struct Demodulated {
  double amplitude = 0, phase = 0;
  bool ok = false;
};

// Least squares y ~ c + p cos(theta) + q sin(theta) on samples [begin, end): amplitude and
// phase of y ~ amp sin(theta + phase).
Demodulated Demodulate(std::span<const double> theta, std::span<const double> y, std::size_t begin,
                       std::size_t end) {
  Eigen::Matrix3d ata = Eigen::Matrix3d::Zero();
  Eigen::Vector3d aty = Eigen::Vector3d::Zero();
  for (std::size_t k = begin; k < end; ++k) {
    const Eigen::Vector3d row(1.0, std::cos(theta[k]), std::sin(theta[k]));
    ata.noalias() += row * row.transpose();
    aty.noalias() += row * y[k];
  }
  const Eigen::LDLT<Eigen::Matrix3d> ldlt(ata);
  const Eigen::Vector3d c = ldlt.solve(aty);
  Demodulated d;
  d.ok = ldlt.info() == Eigen::Success && c.allFinite();
  if (d.ok) {
    d.amplitude = std::hypot(c[1], c[2]);
    d.phase = std::atan2(c[1], c[2]);
  }
  return d;
}

}  // namespace

ChirpResponse ComputeChirpResponse(std::span<const double> t, std::span<const double> measured,
                                   std::span<const double> model, double a,
                                   const ChirpOptions& options) {
  RequireSameSize(t, measured, "ComputeChirpResponse");
  RequireSameSize(t, model, "ComputeChirpResponse");
  ChirpResponse out;
  const std::size_t n = t.size();
  if (n < 8 || !(a > 0) || !(options.hop > 0)) return out;
  // The input's phase theta = 2 pi a t^2 is the demodulation reference: it follows the sweep
  // exactly, so a window may hold a changing frequency.
  std::vector<double> theta(n);
  for (std::size_t k = 0; k < n; ++k) theta[k] = 2 * kPi * a * t[k] * t[k];
  double previous = 0, previous_model = 0;
  std::vector<double> model_phase;  // unwrapped phase of the model against the input [rad]
  for (double tc = t.front() + options.hop; tc < t.back(); tc += options.hop) {
    const double f = 2 * a * tc;
    const double w = std::clamp(options.cycles / f, options.min_window, options.max_window);
    if (f * w < options.min_cycles || tc - w / 2 < t.front() || tc + w / 2 > t.back()) continue;
    const auto begin =
        static_cast<std::size_t>(std::lower_bound(t.begin(), t.end(), tc - w / 2) - t.begin());
    const auto end =
        static_cast<std::size_t>(std::upper_bound(t.begin(), t.end(), tc + w / 2) - t.begin());
    if (end < begin + 8) continue;
    const Demodulated dm = Demodulate(theta, measured, begin, end);
    const Demodulated dp = Demodulate(theta, model, begin, end);
    if (!dm.ok || !dp.ok || !(dp.amplitude > 0)) continue;
    // Unwrap: the difference moves less than pi between neighbouring windows.
    double dphi = WrapPi(dm.phase - dp.phase);
    if (!out.phase_difference.empty()) dphi = previous + WrapPi(dphi - previous);
    previous = dphi;
    const double pm =
        model_phase.empty() ? dp.phase : previous_model + WrapPi(dp.phase - previous_model);
    previous_model = pm;
    model_phase.push_back(pm);
    out.frequency.push_back(f);
    out.measured_amplitude.push_back(dm.amplitude);
    out.model_amplitude.push_back(dp.amplitude);
    out.amplitude_ratio.push_back(dm.amplitude / dp.amplitude);
    out.phase_difference.push_back(dphi);
  }
  // A delay tau shifts the whole response in time: measured(t) = model(t - tau), so at a window
  // centre dphi = phi_model(t - tau) - phi_model(t) + theta(t - tau) - theta(t)
  //             ~ -tau (2 pi f + dphi_model/dt),
  // where phi_model is the model's phase against the input. Near a sharp resonance
  // dphi_model/dt is not small against 2 pi f (the phase turns by pi within a fraction of a
  // second of the sweep), so it is kept: the regressor is g = 2 pi f + dphi_model/dt (central
  // differences over the windows), and dphi = c - tau g is fitted by weighted least squares,
  // weight (model amplitude)^2 because the phase of a sinusoid of amplitude A in noise sigma
  // scatters by ~ sigma / (A sqrt(n)).
  const std::size_t m = out.frequency.size();
  if (m < 3) return out;
  std::vector<double> g(m);
  for (std::size_t k = 0; k < m; ++k) {
    const std::size_t lo = k > 0 ? k - 1 : 0, hi = std::min(k + 1, m - 1);
    const double dt_c = (out.frequency[hi] - out.frequency[lo]) / (2 * a);
    const double rate = dt_c > 0 ? (model_phase[hi] - model_phase[lo]) / dt_c : 0.0;
    g[k] = 2 * kPi * out.frequency[k] + rate;
  }
  double sw = 0, sg = 0, sp = 0, sgg = 0, sgp = 0, sr = 0;
  for (std::size_t k = 0; k < m; ++k) {
    const double w = out.model_amplitude[k] * out.model_amplitude[k];
    sw += w;
    sg += w * g[k];
    sp += w * out.phase_difference[k];
    sgg += w * g[k] * g[k];
    sgp += w * g[k] * out.phase_difference[k];
    sr += w * out.amplitude_ratio[k];
  }
  out.mean_amplitude_ratio = sr / sw;
  const double det = sw * sgg - sg * sg;
  if (!(det > 0)) return out;
  const double slope = (sw * sgp - sg * sp) / det;
  const double intercept = (sp - slope * sg) / sw;
  out.delay = -slope;
  // Standard error of the slope from the weighted residual scatter (m - 2 dof).
  double chi2 = 0;
  for (std::size_t k = 0; k < m; ++k) {
    const double e = out.phase_difference[k] - intercept - slope * g[k];
    chi2 += out.model_amplitude[k] * out.model_amplitude[k] * e * e;
  }
  out.delay_standard_error = std::sqrt(std::max(0.0, chi2 / static_cast<double>(m - 2) * sw / det));
  return out;
}

// ---------------------------------------------------------------------------------------------

Whiteness ComputeWhiteness(std::span<const double> residual, std::span<const double> input,
                           std::size_t max_lag) {
  RequireSameSize(residual, input, "ComputeWhiteness");
  Whiteness out;
  const std::size_t n = residual.size();
  if (n < 2 * max_lag + 2) return out;
  double mr = 0, mu = 0;
  for (std::size_t k = 0; k < n; ++k) {
    mr += residual[k];
    mu += input[k];
  }
  mr /= static_cast<double>(n);
  mu /= static_cast<double>(n);
  double srr = 0, suu = 0;
  for (std::size_t k = 0; k < n; ++k) {
    srr += (residual[k] - mr) * (residual[k] - mr);
    suu += (input[k] - mu) * (input[k] - mu);
  }
  out.dof = max_lag;
  out.significance_bound = 1.96 / std::sqrt(static_cast<double>(n));
  // Autocorrelation and Ljung-Box.
  out.autocorrelation.assign(max_lag + 1, 0.0);
  if (srr > 0) {
    for (std::size_t lag = 0; lag <= max_lag; ++lag) {
      double s = 0;
      for (std::size_t k = 0; k + lag < n; ++k) s += (residual[k] - mr) * (residual[k + lag] - mr);
      out.autocorrelation[lag] = s / srr;
    }
    const double nn = static_cast<double>(n);
    for (std::size_t lag = 1; lag <= max_lag; ++lag) {
      const double rho = out.autocorrelation[lag];
      out.ljung_box_q += rho * rho / (nn - static_cast<double>(lag));
    }
    out.ljung_box_q *= nn * (nn + 2);
    if (max_lag > 0) {
      const boost::math::chi_squared chi2(static_cast<double>(max_lag));
      out.p_value = boost::math::cdf(boost::math::complement(chi2, out.ljung_box_q));
    }
  }
  // Cross-correlation: c_k pairs r_t with u_{t-k}.
  const double norm = std::sqrt(srr * suu);
  const auto L = static_cast<long>(max_lag);
  for (long lag = -L; lag <= L; ++lag) {
    double s = 0;
    for (long k = std::max(0L, lag); k < static_cast<long>(n) + std::min(0L, lag); ++k) {
      s += (residual[static_cast<std::size_t>(k)] - mr) *
           (input[static_cast<std::size_t>(k - lag)] - mu);
    }
    const double c = norm > 0 ? s / norm : 0.0;
    out.cross_lags.push_back(static_cast<int>(lag));
    out.cross_correlation.push_back(c);
    out.max_abs_cross = std::max(out.max_abs_cross, std::abs(c));
  }
  return out;
}

// ---------------------------------------------------------------------------------------------

double ShoelaceArea(std::span<const double> x, std::span<const double> y) {
  RequireSameSize(x, y, "ShoelaceArea");
  const std::size_t n = x.size();
  if (n < 3) return 0.0;
  // Coordinates relative to the first point: the same area, less cancellation.
  double twice = 0;
  for (std::size_t k = 1; k + 1 < n; ++k) {
    twice += (x[k] - x[0]) * (y[k + 1] - y[0]) - (x[k + 1] - x[0]) * (y[k] - y[0]);
  }
  return 0.5 * twice;
}

HysteresisLoop ComputeLoop(std::span<const double> x, std::span<const double> y,
                           std::size_t max_points) {
  RequireSameSize(x, y, "ComputeLoop");
  HysteresisLoop out;
  out.area = ShoelaceArea(x, y);
  const std::size_t n = x.size();
  const std::size_t stride =
      max_points == 0 ? 1 : std::max<std::size_t>(1, (n + max_points - 1) / max_points);
  for (std::size_t k = 0; k < n; k += stride) {
    out.x.push_back(x[k]);
    out.y.push_back(y[k]);
  }
  return out;
}

}  // namespace epsqc
