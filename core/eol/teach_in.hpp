#pragma once
/// Teach-in: a test's tolerance bands derived from N known-good units instead of written by
/// hand (`epsqc teach-in`). Each band item is the spread of the good units around the benchmark
/// response, mean + k sigma, never narrower than a minimum width that keeps it sane against
/// sensor noise (and against a batch of units that happen to be alike).
///
///   envelope, per channel and time window W (default 0.1 s), of dev_u(t) = y_u(t) - bench(t):
///     abs_W = max over the samples t in W of ( |mean_u dev_u(t)| + k * sigma_u dev_u(t) ),
///     at least min_envelope[channel]; rel = 0
///   max, lag of each channel (as the check computes them): |mean| + k sigma, at least the
///     channel's minimum
///   rms of each channel: sqrt(noise^2 + (mean + k sigma)^2) of excess_u = sqrt(rms_u^2 -
///     noise_u^2), the deviation beyond the sensor noise (which adds in quadrature and would
///     hide the units' spread), at least the channel's minimum
///   theta_sw_final, T_tb_peak: mean +- max(k sigma, minimum half-width)
///   parameters (the profile's banded ones, or options.parameters), fitted on each unit alone
///     (FitProfile): mean +- max(k sigma, min_parameter_relative_half_width * |nominal|),
///     clipped to the parameter's bounds
///
/// sigma is the sample standard deviation over the units (N - 1). With N = 10 and k = 4 a
/// good unit's chance to fall outside one band item is far below 1e-3 when the spread is
/// Gaussian; the minimum widths decide for items where the good units barely differ.

#include <chrono>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "core/model/profile.hpp"
#include "core/trace/trace.hpp"

namespace epsqc {

/// Fewest known-good units a teach-in accepts: below 5 a standard deviation means little.
inline constexpr std::size_t kMinTeachInUnits = 5;

struct TeachInOptions {
  double k = 4.0;       ///< band = mean + k sigma of the good units [-]
  double window = 0.1;  ///< envelope time window [s]
  /// Narrowest envelope abs per channel [channel unit, SI]: a few times a station's sensor noise
  /// (~0.005 N*m, ~0.0005 rad). A channel not listed has no minimum.
  std::map<std::string, double> min_envelope = {{"T_tb", 0.01}, {"theta_sw", 0.001}};
  /// Narrowest rms limit per channel: about the sensor noise itself, the rms of a perfect unit.
  std::map<std::string, double> min_rms = {{"T_tb", 0.005}, {"theta_sw", 0.0005}};
  /// Narrowest max limit per channel: as the envelope.
  std::map<std::string, double> min_max = {{"T_tb", 0.01}, {"theta_sw", 0.001}};
  double min_lag = 0.002;               ///< narrowest |lag| limit [s]: two samples at 1 kHz
  double min_final_half_width = 0.005;  ///< theta_sw_final [rad]: ~10 x the noise of its mean
  double min_peak_half_width = 0.02;    ///< T_tb_peak [N*m]: ~4 x the noise of one sample
  double min_parameter_relative_half_width = 0.10;  ///< of |nominal| [-]
  std::vector<std::string> parameters;  ///< to band; empty: the test's banded parameters
  int threads = 0;                      ///< for the per-unit fits; 0: all cores
  /// Past it the benchmark simulation stops and no further unit's fit starts: DeadlineExceeded.
  std::chrono::steady_clock::time_point deadline = std::chrono::steady_clock::time_point::max();
};

/// How one band item was chosen.
struct TaughtLimit {
  /// "envelope.T_tb.windows[3]", "metrics.rms.T_tb", "parameters.lugre_worm.F_C"
  std::string item;
  std::string unit;
  /// Mean and sigma over the units of what the limit is taught from: the metric itself; for an
  /// envelope window the |mean deviation| and sigma at its governing sample; for rms the
  /// excess over the noise, sqrt(rms^2 - noise^2).
  double mean = 0;
  double sigma = 0;
  std::optional<double> lower;    ///< two-sided items only
  double upper = 0;               ///< the limit (envelope: abs)
  bool minimum_governed = false;  ///< the minimum width, not the spread, set the limit
  std::optional<double> noise;    ///< rms only: the sensor noise added in quadrature
};

struct TeachInResult {
  std::string test;
  std::size_t units = 0;
  TestBands bands;  ///< the new tests.TEST.bands
  std::vector<TaughtLimit> limits;
  std::vector<std::string> warnings;  ///< e.g. a per-unit fit that did not converge
};

/// Derives the bands of `test` from known-good units; unit u is named "SOURCE unit U+1 (serial
/// S)" in errors. Throws InputError (naming the unit where one is at fault) for: fewer than
/// kMinTeachInUnits units; a unit of another test, without a test, or whose T_in does not
/// follow the excitation; units on different sample grids or with different channels; an
/// unknown or discrete parameter; a parameter the fit cannot identify on a unit; bad options.
TeachInResult TeachIn(const Profile& profile, const std::string& test,
                      const std::vector<Trace>& good, const TeachInOptions& options,
                      const std::string& source);

/// The same with one source (file name) per unit.
TeachInResult TeachIn(const Profile& profile, const std::string& test,
                      const std::vector<Trace>& good, const std::vector<std::string>& unit_sources,
                      const TeachInOptions& options);

nlohmann::json TeachInToJson(const TeachInResult& r);
std::string TeachInText(const TeachInResult& r);

}  // namespace epsqc
