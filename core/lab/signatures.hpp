#pragma once
/// Residual signatures: pure numerics on sample arrays (no I/O, no model) that show *where* a
/// model fails and so point to the physics it lacks. residual r = measured - model on one
/// channel, SI units of that channel (N*m for T_tb, rad for theta_sw). Every function validates
/// its inputs (equal lengths, enough samples) and throws std::invalid_argument with the sizes
/// otherwise; callers in the lab pass checked traces, so that is a programming error.
///
///   LargestResidualWindows  where in time: the worst short windows          (any effect)
///   BinByVelocity           residual vs a velocity; step at v = 0            (Coulomb friction)
///                           residual bursts after velocity reversals         (backlash)
///   ComputeOrderSpectrum    residual vs motor angle, integer orders          (motor cogging)
///   ComputeChirpResponse    gain and phase vs frequency; equivalent delay    (sensor delay, gain)
///   ComputeWhiteness        autocorrelation, Ljung-Box, cross-corr. with T_in (anything
///   unmodelled) ComputeLoop             T_tb-theta_sw hysteresis loop and its area (dissipation)

#include <cstddef>
#include <span>
#include <vector>

namespace epsqc {

// ---------------------------------------------------------------------------------------------
// Time windows

/// One window [t_start, t_end] of the residual and its RMS sqrt(mean(r^2)) [channel unit].
struct ResidualWindow {
  double t_start = 0;  ///< time of the window's first sample [s]
  double t_end = 0;    ///< time of its last sample [s]
  double rms = 0;      ///< [channel unit]
};

/// The `count` non-overlapping windows of `window` seconds with the largest residual RMS, largest
/// first. A window holds w = max(1, round(window / dt)) samples, dt = (t_n - t_0) / (n - 1); the
/// candidates are every sample offset, picked greedily (the largest, then the largest that does
/// not overlap one already picked). Fewer than `count` if the trace is too short.
std::vector<ResidualWindow> LargestResidualWindows(std::span<const double> t,
                                                   std::span<const double> residual,
                                                   double window = 0.05, std::size_t count = 5);

// ---------------------------------------------------------------------------------------------
// Residual against a velocity

/// Residual samples with the velocity in [v_lo, v_hi).
struct VelocityBin {
  double v_lo = 0, v_hi = 0;  ///< [velocity unit: rad/s or m/s]
  std::size_t count = 0;
  double mean = 0;            ///< mean residual [channel unit]
  double standard_error = 0;  ///< s / sqrt(count), s the sample standard deviation; 0 if < 2
};

struct VelocitySignatureOptions {
  std::size_t bins = 20;  ///< bins over [-v_max, v_max]; v_max = 98th percentile of |v|
  /// "Near zero velocity" is |v| <= near_zero * v_max (for the step at v = 0).
  double near_zero = 0.2;
  /// A reversal is a sign change of v between two samples with |v| > dead_band * v_max (so
  /// that a velocity resting at zero does not count); the burst window follows each one.
  double dead_band = 0.01;
  double burst_window = 0.02;  ///< [s] window after each reversal
};

/// Residual against a velocity: Coulomb friction (a force -F sign(v) missing from the model)
/// makes the residual jump at v = 0; backlash (a dead zone crossed after every reversal) makes
/// it burst just after the velocity changes sign.
struct VelocitySignature {
  double v_max = 0;               ///< [velocity unit] range of the bins
  std::vector<VelocityBin> bins;  ///< ascending v
  /// step = mean(r | 0 < v <= v_near) - mean(r | -v_near <= v < 0) [channel unit]
  double step = 0;
  double step_standard_error = 0;  ///< sqrt(se+^2 + se-^2) of that difference
  double step_in_noise = 0;        ///< step / noise (noise = channel's white-noise sigma)
  double step_z = 0;               ///< step / step_standard_error: significance
  std::size_t reversals = 0;       ///< velocity sign changes found
  double burst_rms = 0;            ///< RMS of r within burst_window after the reversals [ch. unit]
  double elsewhere_rms = 0;        ///< RMS of r on the other samples
  double burst_ratio = 0;          ///< burst_rms / elsewhere_rms (1: no burst); 0 if undefined
  double burst_fraction = 0;  ///< share of samples in burst windows (near 1: ratio meaningless)
};

/// Bins the residual against velocity v (same sample times t) and computes the step at v = 0
/// and the reversal-burst ratio. `noise` [channel unit] scales step_in_noise (0: left 0).
VelocitySignature BinByVelocity(std::span<const double> t, std::span<const double> velocity,
                                std::span<const double> residual, double noise,
                                const VelocitySignatureOptions& options = {});

// ---------------------------------------------------------------------------------------------
// Residual against motor angle

/// Least-squares amplitude of the residual at each integer order N of an angle phi [rad]:
/// for each N, r ~ c0 + c1 phi + a cos(N phi) + b sin(N phi) is fitted (the offset and slope
/// absorb a residual trend over a travel that is monotonic), amplitude = sqrt(a^2 + b^2)
/// [channel unit], phase = atan2(a, b) so that r ~ amplitude sin(N phi + phase). A projection per
/// integer order rather than an FFT, because the travel may be about one revolution: an FFT over
/// one revolution has a resolution of one order and leaks; the projection does not need
/// whole periods or uniform angle sampling.
struct OrderSpectrum {
  std::vector<int> orders;        ///< 1..max_order
  std::vector<double> amplitude;  ///< [channel unit]
  std::vector<double> phase;      ///< [rad]
  int peak_order = 0;             ///< order of the largest amplitude (0 if none could be fitted)
  double peak_amplitude = 0;
  double revolutions = 0;  ///< (max phi - min phi) / 2 pi: angle travel
  /// peak amplitude / median amplitude of the other orders: how much the peak stands out.
  double peak_prominence = 0;
};

OrderSpectrum ComputeOrderSpectrum(std::span<const double> angle, std::span<const double> residual,
                                   int max_order = 30);

// ---------------------------------------------------------------------------------------------
// Chirp frequency response

/// For a chirp input T_in = A sin(theta(t)), theta = 2 pi a t^2 (instantaneous frequency
/// f = 2 a t [Hz]), the measured and the model response are each demodulated in short windows by
/// least squares y ~ c + p cos(theta) + q sin(theta): amplitude sqrt(p^2 + q^2), phase
/// atan2(p, q) (y ~ amp sin(theta + phase)). The ratio measured/model amplitude is a gain error
/// (sensor_gain, a stiffness); the phase difference measured - model (unwrapped along f) against
/// f has slope -2 pi tau for a pure delay tau (sensor_delay). Because a delay also shifts the
/// model's own phase along the sweep, tau is found by weighted least squares
/// dphi = c - tau (2 pi f + dphi_model/dt), weights (model amplitude)^2 (phase noise ~ 1 / amp):
/// without the dphi_model/dt term a sharp resonance (the wheel's, near 11 Hz) biases tau by ~15 %.
struct ChirpResponse {
  std::vector<double> frequency;  ///< window centre frequency 2 a t_c [Hz]
  std::vector<double> measured_amplitude, model_amplitude;  ///< [channel unit]
  std::vector<double> amplitude_ratio;                      ///< measured / model [-]
  std::vector<double> phase_difference;                     ///< measured - model, unwrapped [rad]
  double delay = 0;                 ///< equivalent delay tau [s] (+: measured lags)
  double delay_standard_error = 0;  ///< [s] from the fit's residual scatter
  double mean_amplitude_ratio = 0;  ///< weighted (model amplitude^2) mean of the ratio
};

struct ChirpOptions {
  double cycles = 4;         ///< window length = cycles / f_c, clamped to [min, max] window
  double min_window = 0.15;  ///< [s]
  double max_window = 1.0;   ///< [s]
  double hop = 0.1;          ///< [s] between window centres
  double min_cycles = 2;     ///< windows holding fewer input cycles are skipped (ill-posed fit)
};

/// `a` [Hz/s] is the chirp rate of the excitation; t [s], measured and model on the same samples.
ChirpResponse ComputeChirpResponse(std::span<const double> t, std::span<const double> measured,
                                   std::span<const double> model, double a,
                                   const ChirpOptions& options = {});

// ---------------------------------------------------------------------------------------------
// Whiteness

/// If the model explains the data, the residual is the sensor noise: white and independent of
/// the input. rho_k = sum_t (r_t - m)(r_{t+k} - m) / sum_t (r_t - m)^2 for k = 0..L (rho_0 = 1);
/// Ljung-Box Q = n (n + 2) sum_{k=1..L} rho_k^2 / (n - k), chi-square with L degrees of freedom
/// under whiteness, p = P(chi2_L >= Q) (small p: the residual has structure). Cross-correlation
/// with the input u: c_k = sum_t (r_t - m_r)(u_{t-k} - m_u) / sqrt(sum (r - m_r)^2 sum (u - m_u)^2)
/// for k = -L..L (k > 0: the input leads the residual); |c_k| > 1.96 / sqrt(n) is significant at
/// 5 % for a white residual.
struct Whiteness {
  std::vector<double> autocorrelation;  ///< rho_0..rho_L
  double ljung_box_q = 0;
  std::size_t dof = 0;  ///< L
  double p_value = 1;
  std::vector<int> cross_lags;            ///< -L..L [samples]
  std::vector<double> cross_correlation;  ///< c_k
  double significance_bound = 0;          ///< 1.96 / sqrt(n)
  double max_abs_cross = 0;               ///< max_k |c_k|
};

Whiteness ComputeWhiteness(std::span<const double> residual, std::span<const double> input,
                           std::size_t max_lag = 20);

// ---------------------------------------------------------------------------------------------
// Hysteresis loop

/// Signed area enclosed by the polygon (x_k, y_k), closed back to the first point (shoelace):
/// A = 1/2 sum_k (x_k y_{k+1} - x_{k+1} y_k). Positive counter-clockwise. For T_tb [N*m] against
/// theta_sw [rad] the unit is N*m*rad = J: the net work the torsion bar does over the closed path.
double ShoelaceArea(std::span<const double> x, std::span<const double> y);

/// A loop for plotting: points decimated to at most max_points by a uniform stride (the area is
/// always computed on all samples).
struct HysteresisLoop {
  std::vector<double> x, y;  ///< decimated points
  double area = 0;           ///< ShoelaceArea over all samples
};

HysteresisLoop ComputeLoop(std::span<const double> x, std::span<const double> y,
                           std::size_t max_points = 2000);

}  // namespace epsqc
